"""A stable-baselines3 ``VecEnv`` over the native batched CPMMC env, with the residual base applied batched.

:class:`ResidualVecEnv` drives :class:`cpmmc_gym.envs.CPMMCVectorEnv` (one
threaded numba call steps all N envs) and presents it to SB3 as a residual
task: actions in [-1, 1]^dof, and every env receives

    tau_i = base_i(obs_i, k_i) + scale(m_i) * a_i

where ``base`` is the plant-scaled PD (computed for the whole batch at once
from the batched observation and the gravity feedforward of each env's load,
:class:`BatchedPD`), nothing (:class:`NoBase`), or any
:class:`~cpmmc_gym.controllers.Controller` run once per env
(:class:`PerEnvBase`, e.g. a frozen ILC).

SB3 expects the *same-step* autoreset convention (the step that ends an
episode returns the first observation of the next one and puts the last one
in ``infos[i]["terminal_observation"]``), while ``CPMMCVectorEnv`` uses
Gymnasium's ``NEXT_STEP`` mode.  The adapter resets the finished envs at once
through :meth:`CPMMCVectorEnv.reset_envs` (the env's own per-env reset, which
also draws the next load mass), so no transition is lost or invented.
"""

from __future__ import annotations

from typing import Any, Callable, Sequence

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

import cpmmc_gym  # noqa: F401  (registers CPMMC-v0)
from cpmmc_gym import CPMMCModel
from cpmmc_gym.params import CPMMCParams
from cpmmc_gym.controllers.tables import PDTables
from cpmmc_gym.controllers.residual import is_plant_scale, residual_scale
from cpmmc_gym.wrappers import ObservationScaler

__all__ = ["ResidualVecEnv", "BatchedPD", "NoBase", "PerEnvBase", "shaping_penalty"]


def shaping_penalty(cost, min_tension, payload_mass, slack_penalty: float, margin_penalty: float,
                    tension_margin: float, g: float | None = None):
    """Training-only reward penalty: slack_penalty * cost + margin_penalty * clip(1 - T_min / T_0, 0, 1).

    T_0 = ``tension_margin`` * m g / 3 [N], g the env's ``params.gravity``
    (default: the :class:`~cpmmc_gym.params.CPMMCParams` default).  Works on
    scalars or (N,) arrays.
    """
    if g is None:
        g = CPMMCParams.gravity
    pen = slack_penalty * np.asarray(cost, dtype=float)
    if margin_penalty:
        t0 = tension_margin * np.asarray(payload_mass, dtype=float) * g / 3.0
        pen = pen + margin_penalty * np.clip(1.0 - np.asarray(min_tension, dtype=float) / t0, 0.0, 1.0)
    return pen


# --------------------------------------------------------------- batched bases
class NoBase:
    """tau_base = 0 (the policy acts alone)."""

    def __init__(self, num_envs: int, dof: int):
        self._zeros = np.zeros((num_envs, dof))

    def reset(self, idx: np.ndarray, masses: np.ndarray, trials: np.ndarray) -> None:
        pass

    def __call__(self, obs: np.ndarray, k: np.ndarray) -> np.ndarray:
        return self._zeros


class BatchedPD:
    """:class:`~cpmmc_gym.controllers.PDController` for N envs with N load masses, in one numpy expression.

    tau = G_m(q_d[k]) + K_p(m) e + K_d(m) e_dot, the gains and the gravity
    table of each env's load taken at its reset from one
    :class:`~cpmmc_gym.controllers.tables.PDTables` (affine in the mass, so a
    new load costs a few vector ops), equal to ``PDController.from_env`` for
    a single env of that load (tested).

    Parameters
    ----------
    params : CPMMCParams
        The vector env's parameters (the mass is replaced per env).
    reference : JointReference
        The vector env's reference (``q`` (K+1, dof)); the plant gains are
        taken at ``reference.q[0]``.
    layout : dict
        ``observation_structure``.
    gains : {"plant", "paper"}
    feedforward : {"gravity", "none"}
    """

    def __init__(self, num_envs: int, params, reference, layout: dict, gains: str = "plant", feedforward: str = "gravity"):
        q_ref = np.asarray(reference.q, dtype=np.float64)
        self.tables = PDTables(CPMMCModel(params), q_ref, gains=gains, feedforward=feedforward)
        self.gains = gains
        self.feedforward = feedforward
        d = q_ref.shape[1]
        self._e = layout["joint_error"]
        self._ed = layout["joint_velocity_error"]
        self.kp = np.zeros((num_envs, d))
        self.kd = np.zeros((num_envs, d))
        self.G = np.zeros((num_envs,) + q_ref.shape)
        self._rows = np.arange(num_envs)

    def reset(self, idx: np.ndarray, masses: np.ndarray, trials: np.ndarray) -> None:
        idx = np.asarray(idx)
        if idx.size:
            self.kp[idx], self.kd[idx], self.G[idx] = self.tables(np.asarray(masses, dtype=float)[idx])

    def __call__(self, obs: np.ndarray, k: np.ndarray) -> np.ndarray:
        o = obs.astype(np.float64)
        return self.G[self._rows, k] + self.kp * o[:, self._e] + self.kd * o[:, self._ed]


class PerEnvBase:
    """Any :class:`~cpmmc_gym.controllers.Controller`, one instance per env (e.g. a frozen ILC).

    ``factory(mass) -> Controller`` builds the controller of one env (called
    at every reset, with that episode's load mass [kg]).  Its ``act`` gets an
    ``info`` with the keys a reference-tracking controller reads: ``k``,
    ``t``, ``trial``, ``q_desired``, ``qdot_desired``, ``qddot_desired``,
    ``load_reference``, ``payload_mass``.  ``end_trial`` is not called (the
    base is frozen during training).
    """

    def __init__(self, num_envs: int, factory: Callable[[float], Any], reference, dt: float, reuse: bool = True):
        self.factory = factory
        self.ref = reference
        self.dt = dt
        self.reuse = reuse
        self.controllers: list[Any] = [None] * num_envs
        self._masses = np.full(num_envs, np.nan)
        self._trials = np.zeros(num_envs, dtype=int)

    def reset(self, idx: np.ndarray, masses: np.ndarray, trials: np.ndarray) -> None:
        for i in idx:
            m = float(masses[i])
            if self.controllers[i] is None or not (self.reuse and m == self._masses[i]):
                self.controllers[i] = self.factory(m)
                self._masses[i] = m
            self._trials[i] = int(trials[i])
            self.controllers[i].begin_trial(int(trials[i]))

    def __call__(self, obs: np.ndarray, k: np.ndarray) -> np.ndarray:
        ref = self.ref
        out = np.empty((obs.shape[0], ref.q.shape[1]))
        for i, c in enumerate(self.controllers):
            kk = int(k[i])
            info = {
                "k": kk, "t": kk * self.dt, "trial": int(self._trials[i]), "payload_mass": float(self._masses[i]),
                "q_desired": ref.q[kk], "qdot_desired": ref.q_dot[kk], "qddot_desired": ref.q_ddot[kk],
                "load_reference": ref.P[kk],
            }
            out[i] = c.act(obs[i], info)
        return out


# ------------------------------------------------------------------ the VecEnv
class ResidualVecEnv(VecEnv):
    """SB3 VecEnv: N residual CPMMC tasks stepped by the native batched env.

    Parameters
    ----------
    num_envs : int
        N.
    base : {"pd", "none"} or callable
        ``"pd"``: :class:`BatchedPD` (plant-scaled gains, gravity
        feedforward, for each env's load); ``"none"``: :class:`NoBase`; a
        callable ``factory(mass) -> Controller``: :class:`PerEnvBase`.
    scale : {"plant", "default"}, dict or (dof,) array
        Size of a unit residual action; ``"plant"`` is
        :func:`~cpmmc_gym.controllers.residual.plant_residual_scale` of each
        env's current load, a dict ``{"kind": "plant", "slewing": ...,
        "winch_fraction": ...}`` the same with other entries; resolved (and
        validated) by :func:`~cpmmc_gym.controllers.residual.residual_scale`,
        the resolver of ``ResidualActionWrapper`` and ``ResidualController``.
    obs_scaler : ObservationScaler, "physical" or None
        Normalisation of the observations handed to the agent (``"physical"``:
        :meth:`ObservationScaler.from_env`); the base always sees raw ones.
    slack_penalty : float
        Subtracted from the reward on every step with a slack cable
        (``info["cost"]``), on top of the env's termination on slack.
    margin_penalty, tension_margin : float
        Subtracted from the reward: ``margin_penalty`` * clip(1 - T_min / T_0,
        0, 1), T_min the smallest cable tension of the step and
        T_0 = ``tension_margin`` * m g / 3 (a fraction of a cable's static
        share of the load): a smooth warning before a cable goes slack.
    seed : int, optional
        Seed of the first reset (mass draws).
    env_kwargs
        ``CPMMC-v0`` / ``CPMMCVectorEnv`` arguments (``payload_mass``,
        ``payload_mass_range``, ``terminate_on_slack``, ``reward_weights``...).

    ``infos[i]`` carries ``payload_mass``, ``load_error``, ``cost``,
    ``termination_reason``, ``TimeLimit.truncated`` and, at the end of an
    episode, ``terminal_observation`` and ``episode`` = {"r", "l",
    "max_load_error", "slack_steps", "payload_mass"}.
    """

    def __init__(
        self,
        num_envs: int = 8,
        base: str | Callable = "pd",
        scale="plant",
        obs_scaler: ObservationScaler | str | None = "physical",
        slack_penalty: float = 0.0,
        margin_penalty: float = 0.0,
        tension_margin: float = 0.1,
        seed: int | None = None,
        **env_kwargs: Any,
    ):
        venv = gym.make_vec("CPMMC-v0", num_envs=num_envs, vectorization_mode="vector_entry_point", **env_kwargs)
        self.venv = venv
        u = venv.unwrapped
        self._u = u
        self.dof = u.dof
        self.layout = u.observation_structure
        self.reference = u.reference
        self.dt = u.setup.dt
        N, d = num_envs, self.dof
        if isinstance(base, str):
            if base == "pd":
                self.base = BatchedPD(N, u.setup.params, u.reference, self.layout)
            elif base == "none":
                self.base = NoBase(N, d)
            else:
                raise ValueError(f"base must be 'pd', 'none' or a factory(mass) -> Controller, got {base!r}")
        elif callable(base):
            self.base = PerEnvBase(N, base, u.reference, self.dt)
        else:
            raise ValueError(f"base must be 'pd', 'none' or a factory(mass) -> Controller, got {base!r}")
        self.model = u.model
        self._scale_spec = scale
        self._plant_scale = is_plant_scale(scale)
        # validated once here (same resolver as ResidualActionWrapper / ResidualController)
        self.scale = np.tile(residual_scale(scale, self.model), (N, 1))
        if isinstance(obs_scaler, str):
            if obs_scaler != "physical":
                raise ValueError(f"obs_scaler must be 'physical', an ObservationScaler or None, got {obs_scaler!r}")
            obs_scaler = ObservationScaler.from_env(_SpecView(u))
        self.obs_scaler = obs_scaler
        self.slack_penalty = float(slack_penalty)
        self.margin_penalty = float(margin_penalty)
        self.tension_margin = float(tension_margin)
        n_obs = u.single_observation_space.shape[0]
        if obs_scaler is None:
            obs_space = u.single_observation_space
        else:
            obs_space = spaces.Box(-obs_scaler.clip, obs_scaler.clip, (n_obs,), dtype=np.float32)
        act_space = spaces.Box(-1.0, 1.0, (d,), dtype=np.float32)
        self.render_mode = None
        super().__init__(N, obs_space, act_space)
        self._seed = seed
        self._actions = np.zeros((N, d), dtype=np.float32)
        self._raw_obs = np.zeros((N, n_obs), dtype=np.float32)
        self._ep_ret = np.zeros(N)
        self._ep_len = np.zeros(N, dtype=int)
        self._ep_slack = np.zeros(N, dtype=int)

    # -------------------------------------------------------------- helpers
    def _after_reset(self, idx: np.ndarray) -> None:
        u = self._u
        masses = u.payload_masses
        self.base.reset(idx, masses, u.trial_index)
        if self._plant_scale:
            self.scale[idx] = residual_scale(self._scale_spec, self.model, payload_mass=masses[idx])
        self._ep_ret[idx] = 0.0
        self._ep_len[idx] = 0
        self._ep_slack[idx] = 0

    def _agent_obs(self, raw: np.ndarray) -> np.ndarray:
        return raw if self.obs_scaler is None else self.obs_scaler(raw)

    # ------------------------------------------------------------- VecEnv API
    def reset(self) -> np.ndarray:
        seed = self._seeds[0] if self._seeds[0] is not None else self._seed
        self._seed = None
        obs, _ = self.venv.reset(seed=seed)
        self._reset_seeds()
        self._raw_obs[:] = obs
        self._after_reset(np.arange(self.num_envs))
        return self._agent_obs(self._raw_obs)

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions, dtype=np.float64).reshape(self.num_envs, self.dof)

    def step_wait(self):
        u = self._u
        k = u.step_index
        a = np.clip(self._actions, -1.0, 1.0)
        tau = self.base(self._raw_obs, k) + self.scale * a
        obs, rew, term, trunc, infos = self.venv.step(tau)
        rew = np.asarray(rew, dtype=np.float64)
        cost = infos["cost"]
        rew = rew - shaping_penalty(cost, infos["cable_tensions"].min(axis=1), infos["payload_mass"],
                                    self.slack_penalty, self.margin_penalty, self.tension_margin,
                                    g=self.model.params.gravity)
        self._ep_ret += rew
        self._ep_len += 1
        self._ep_slack += cost > 0
        done = term | trunc
        raw = np.asarray(obs, dtype=np.float32).copy()
        out = []
        for i in range(self.num_envs):
            info = {
                "payload_mass": float(infos["payload_mass"][i]),
                "load_error": float(infos["load_error"][i]),
                "cost": float(cost[i]),
                "termination_reason": infos["termination_reason"][i],
                "TimeLimit.truncated": bool(trunc[i] and not term[i]),
            }
            out.append(info)
        idx = np.flatnonzero(done)
        if idx.size:
            agent_terminal = self._agent_obs(raw[idx])
            for j, i in enumerate(idx):
                out[i]["terminal_observation"] = agent_terminal[j]
                out[i]["episode"] = {
                    "r": float(self._ep_ret[i]),
                    "l": int(self._ep_len[i]),
                    "max_load_error": float(infos["episode_max_load_error"][i]),
                    "slack_steps": int(self._ep_slack[i]),
                    "payload_mass": float(infos["payload_mass"][i]),
                    "termination_reason": infos["termination_reason"][i],
                }
            # same-step autoreset (SB3's convention): reset the finished envs now
            mask = np.zeros(self.num_envs, dtype=bool)
            mask[idx] = True
            raw[idx] = u.reset_envs(mask)[idx]
            self._after_reset(idx)
        self._raw_obs[:] = raw
        return self._agent_obs(raw), rew.astype(np.float32), done, out

    def close(self) -> None:
        self.venv.close()

    def get_attr(self, attr_name: str, indices=None) -> list:
        value = getattr(self, attr_name) if hasattr(self, attr_name) else getattr(self._u, attr_name)
        return [value for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        setattr(self, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list:
        fn = getattr(self._u, method_name)
        return [fn(*method_args, **method_kwargs) for _ in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]

    def _get_indices(self, indices) -> Sequence[int]:
        if indices is None:
            return range(self.num_envs)
        if isinstance(indices, int):
            return [indices]
        return indices


class _SpecView:
    """Lets :meth:`ObservationScaler.from_env` read a vector env (``unwrapped``, ``model``, ``reference``...)."""

    def __init__(self, u):
        self.unwrapped = u
