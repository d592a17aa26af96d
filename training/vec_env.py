"""A stable-baselines3 ``VecEnv`` over the native batched CPMMC env: the residual task for SB3.

:class:`ResidualVecEnv` is an adapter only.  The residual itself is
:class:`cpmmc_gym.wrappers.ResidualVectorWrapper` (the one
:class:`~cpmmc_gym.controllers.residual.ResidualRule`): every env receives

    tau_i = base_i(obs_i, info_i) + scale(m_i) * a_i

(a load scale: tau_i = base_i + B_i(info_i) (s a_i), a_i a load acceleration)

with the base any controller of the registry (``pd``, ``ct``, ``ilc:PATH``,
``none``, ``package.module:Class``...), acting for all N envs in one
``act_batch`` call.  The adapter adds what SB3 needs and the native env does
not do: SB3's *same-step* autoreset (the step that ends an episode returns
the next episode's first observation and puts the last one in
``infos[i]["terminal_observation"]``; done through
:meth:`CPMMCVectorEnv.reset_envs`, so no transition is lost or invented),
list-of-dict infos, the agent's observation scaling and the training-only
reward shaping.  Episode statistics come from SB3's ``VecMonitor``
(:func:`monitored`), which reads ``max_load_error`` and ``slack_steps`` from
the final info of each episode.
"""

from __future__ import annotations

from typing import Any, Sequence

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env import VecMonitor
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

import cpmmc_gym  # noqa: F401  (registers CPMMC-v0)
from cpmmc_gym.controllers import Controller, PolicyFeatures, make_controller
from cpmmc_gym.params import CPMMCParams
from cpmmc_gym.wrappers import ObservationScaler, ResidualVectorWrapper

__all__ = ["ResidualVecEnv", "shaping_penalty", "monitored", "EPISODE_INFO_KEYS"]

#: Final-step info entries that :func:`monitored`'s ``VecMonitor`` copies into ``info["episode"]``.
EPISODE_INFO_KEYS = ("max_load_error", "slack_steps", "payload_mass", "termination_reason")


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


def monitored(venv: VecEnv, filename: str | None = None) -> VecMonitor:
    """SB3's ``VecMonitor`` over ``venv``, keeping the episode's max load error, slack steps and load."""
    return VecMonitor(venv, filename=filename, info_keywords=EPISODE_INFO_KEYS)


class ResidualVecEnv(VecEnv):
    """SB3 VecEnv: N residual CPMMC tasks stepped by the native batched env.

    Parameters
    ----------
    num_envs : int
        N.
    base : str, Controller or None
        A registry spec (:func:`cpmmc_gym.controllers.make_controller`:
        ``"pd"``, ``"ct"``, ``"ilc:PATH"``, ``"none"``,
        ``"package.module:Class"``...) built for the vector env, a
        controller instance, or None.  The base is frozen (an ILC replays
        its memory; it does not learn during training).
    scale : {"plant", "default"}, dict or (dof,) array
        Size of a unit residual action, resolved per env by
        :func:`~cpmmc_gym.controllers.residual.residual_scale`; a load dict
        ``{"kind": "load"}`` makes the action a load acceleration (3,)
        (:func:`~cpmmc_gym.controllers.residual.load_residual_map`).
    obs_scaler : ObservationScaler, "physical" or None
        Normalisation of the observations handed to the agent (``"physical"``:
        :meth:`ObservationScaler.from_env`); the base always sees raw ones.
    slack_penalty, margin_penalty, tension_margin : float
        The training-only :func:`shaping_penalty`.
    seed : int, optional
        Seed of the first reset (mass draws).
    base_options : dict, optional
        Keyword arguments of the base's registry factory.
    policy_features : sequence of str
        :class:`~cpmmc_gym.controllers.features.PolicyFeatures` appended to
        the agent's (scaled) observation, as the deployed
        :class:`~cpmmc_gym.controllers.residual.ResidualController` does.
    env_kwargs
        ``CPMMCVectorEnv`` arguments (``payload_mass``, ``payload_mass_range``,
        ``terminate_on_slack``, ``reward_weights``...).

    ``infos[i]`` carries ``payload_mass``, ``load_error``, ``cost``,
    ``termination_reason``, ``TimeLimit.truncated``, the episode's running
    ``max_load_error`` and ``slack_steps``, and at the end of an episode
    ``terminal_observation``.
    """

    def __init__(
        self,
        num_envs: int = 8,
        base: str | Controller | None = "pd",
        scale="plant",
        obs_scaler: ObservationScaler | str | None = "physical",
        slack_penalty: float = 0.0,
        margin_penalty: float = 0.0,
        tension_margin: float = 0.1,
        seed: int | None = None,
        base_options: dict | None = None,
        policy_features: Sequence[str] = (),
        **env_kwargs: Any,
    ):
        venv = gym.make_vec("CPMMC-v0", num_envs=num_envs, vectorization_mode="vector_entry_point", **env_kwargs)
        u = venv.unwrapped
        self._u = u
        self.dof = u.dof
        self.model = u.model
        if isinstance(base, str):
            base = make_controller(base, venv, **(base_options or {}))
        self.residual = ResidualVectorWrapper(venv, base, scale=scale, freeze_base=True)
        self.base = base
        if isinstance(obs_scaler, str):
            if obs_scaler != "physical":
                raise ValueError(f"obs_scaler must be 'physical', an ObservationScaler or None, got {obs_scaler!r}")
            obs_scaler = ObservationScaler.from_env(venv)
        self.obs_scaler = obs_scaler
        self.slack_penalty = float(slack_penalty)
        self.margin_penalty = float(margin_penalty)
        self.tension_margin = float(tension_margin)
        self.features = PolicyFeatures(policy_features, self.model) if policy_features else None
        self.residual.rule.check_features(self.features)
        n_obs = u.single_observation_space.shape[0]
        if self.features is not None:
            if obs_scaler is None:
                raise ValueError("policy_features need an obs_scaler: they are appended to the scaled observation")
            n_obs += self.features.size
        if obs_scaler is None:
            obs_space = u.single_observation_space
        else:
            obs_space = spaces.Box(-obs_scaler.clip, obs_scaler.clip, (n_obs,), dtype=np.float32)
        self.action_dim = self.residual.rule.action_dim  # dof, or 3 for a load-space residual
        act_space = spaces.Box(-1.0, 1.0, (self.action_dim,), dtype=np.float32)
        self.render_mode = None
        super().__init__(num_envs, obs_space, act_space)
        self._seed = seed
        self._actions = np.zeros((num_envs, self.action_dim))
        self._ep_slack = np.zeros(num_envs, dtype=np.int64)

    @property
    def scale(self) -> np.ndarray:
        """Each env's size of a unit residual action now, (N, action_dim) [N m, N; m/s^2 for a load scale]."""
        return self.residual.rule.scales(np.arange(self.num_envs))

    @property
    def payload_masses(self) -> np.ndarray:
        """Each env's load now [kg]."""
        return self._u.payload_masses

    def _agent_obs(self, raw: np.ndarray, info=None, indices=None) -> np.ndarray:
        """What the agent sees: the scaled raw observations of the envs ``indices`` (default all), then the
        policy features from their ``info`` (rows of ``indices``)."""
        x = raw if self.obs_scaler is None else self.obs_scaler(raw)
        if self.features is None:
            return x
        idx = np.arange(self.num_envs) if indices is None else indices
        return self.features.observe(x, info, idx, self.residual.rule.scales(idx)).astype(np.float32)

    # ------------------------------------------------------------- VecEnv API
    def reset(self) -> np.ndarray:
        seed = self._seeds[0] if self._seeds[0] is not None else self._seed
        self._seed = None
        obs, info = self.residual.reset(seed=seed)
        self._reset_seeds()
        self._ep_slack[:] = 0
        return self._agent_obs(np.asarray(obs, dtype=np.float32), info)

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions, dtype=np.float64).reshape(self.num_envs, self.action_dim)

    def step_wait(self):
        obs, rew, term, trunc, infos = self.residual.step(self._actions)
        cost = infos["cost"]
        rew = np.asarray(rew, dtype=np.float64) - shaping_penalty(
            cost, infos["cable_tensions"].min(axis=1), infos["payload_mass"], self.slack_penalty,
            self.margin_penalty, self.tension_margin, g=self.model.params.gravity)
        self._ep_slack += cost > 0
        done = term | trunc
        raw = np.asarray(obs, dtype=np.float32).copy()
        out = [{
            "payload_mass": float(infos["payload_mass"][i]),
            "load_error": float(infos["load_error"][i]),
            "cost": float(cost[i]),
            "max_load_error": float(infos["episode_max_load_error"][i]),
            "slack_steps": int(self._ep_slack[i]),
            "termination_reason": infos["termination_reason"][i],
            "TimeLimit.truncated": bool(trunc[i] and not term[i]),
        } for i in range(self.num_envs)]
        idx = np.flatnonzero(done)
        if idx.size:
            agent_terminal = self._agent_obs(raw[idx], None if self.features is None else
                                             {key: np.asarray(infos[key])[idx] for key in PolicyFeatures.INFO_KEYS
                                              if key in infos}, idx)
            for j, i in enumerate(idx):
                out[i]["terminal_observation"] = agent_terminal[j]
            # same-step autoreset (SB3's convention): restart the finished envs now
            new_obs, infos = self.residual.reset_envs(done)
            raw[idx] = new_obs[idx]
            self._ep_slack[idx] = 0
        return self._agent_obs(raw, infos), rew.astype(np.float32), done, out

    def close(self) -> None:
        self.residual.close()

    def get_attr(self, attr_name: str, indices=None) -> list:
        value = getattr(self, attr_name) if hasattr(self, attr_name) else getattr(self._u, attr_name)
        return [value for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value, indices=None) -> None:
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
