"""Gymnasium wrappers for RL on the CPMMC.

* :class:`ResidualActionWrapper` -- action space [-1, 1]^dof, the env gets
  tau = base controller + scale * action;
* :class:`ResidualVectorWrapper` -- the same on a vector env (the native
  ``CPMMCVectorEnv`` or Gymnasium's sync/async vector envs), so that a
  CleanRL-style loop trains a residual without SB3.  Both combine through
  :class:`cpmmc_gym.controllers.residual.ResidualRule`.
* :class:`ObservationScaler` and :class:`ScaledObservation` -- a fixed,
  physically scaled observation normalisation (no running statistics, so
  nothing to learn, to save or to drift; the same numbers at training and at
  evaluation).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from gymnasium.vector import VectorWrapper

from .controllers.base import Controller, EnvContext, env_info
from .controllers.residual import ResidualRule

__all__ = ["ResidualActionWrapper", "ResidualVectorWrapper", "ObservationScaler", "ScaledObservation", "OBSERVATION_SCALES"]

#: Typical sizes used by :class:`ObservationScaler` (slewing, cable) for the
#: error slices: about the plant-scaled PD's worst errors on the paper's trial.
OBSERVATION_SCALES = {
    "joint_error": (0.05, 0.25),  # rad, m
    "joint_velocity_error": (0.1, 0.5),  # rad/s, m/s
    "load_position_error": 0.25,  # m
    "load_velocity_error": 0.5,  # m/s
    "cylinder_error": 0.05,  # m (9-input model)
    "cylinder_velocity_error": 0.1,  # m/s
}


class ObservationScaler:
    """Fixed affine normalisation x = clip((obs - offset) / scale, -clip, clip).

    Built from an env's reference (:meth:`from_env`), never from data:

    | slice | offset | scale |
    |---|---|---|
    | ``joint_error`` e | 0 | 0.05 rad (slewing), 0.25 m (cables), 0.05 m (cylinders) |
    | ``joint_velocity_error`` | 0 | 0.1 rad/s, 0.5 m/s, 0.1 m/s |
    | ``q`` | middle of the reference q_d's range | half that range (at least 0.05 rad / 0.5 m) |
    | ``qdot`` | middle of q_d_dot's range | half that range (at least 0.05 rad/s / 0.5 m/s) |
    | ``load_position_error`` | 0 | 0.25 m |
    | ``load_velocity_error`` | 0 | 0.5 m/s |
    | ``phase`` t/T | 0.5 | 0.5 (so it spans [-1, 1]) |

    so that the plant-scaled PD's trial gives entries of order one.  It is
    plain numpy: ``to_dict`` / ``from_dict`` store it as JSON next to a model.

    Parameters
    ----------
    offset, scale : (n_obs,) arrays
    clip : float
        Bound on the normalised entries.
    """

    def __init__(self, offset, scale, clip: float = 10.0):
        self.offset = np.asarray(offset, dtype=np.float64).copy()
        self.scale = np.asarray(scale, dtype=np.float64).copy()
        if self.offset.shape != self.scale.shape or self.offset.ndim != 1:
            raise ValueError("offset and scale must be 1-D arrays of one shape")
        if not (np.isfinite(self.scale).all() and (self.scale > 0).all() and np.isfinite(self.offset).all()):
            raise ValueError("scale must be finite and > 0, offset finite")
        self.clip = float(clip)

    @classmethod
    def from_env(cls, env, clip: float = 10.0) -> "ObservationScaler":
        ctx = EnvContext(env)
        u = env.unwrapped if hasattr(env.unwrapped, "model") else env.unwrapped.envs[0].unwrapped
        lay = ctx.layout
        ref = u.joint_reference
        dof = ctx.dof
        n = lay["phase"].stop
        off = np.zeros(n)
        sc = np.ones(n)
        S = OBSERVATION_SCALES

        def per_joint(pair, cyl):
            return np.array([pair[0]] * 3 + [pair[1]] * 3 + [cyl] * (dof - 6))

        sc[lay["joint_error"]] = per_joint(S["joint_error"], S["cylinder_error"])
        sc[lay["joint_velocity_error"]] = per_joint(S["joint_velocity_error"], S["cylinder_velocity_error"])
        floor_q = per_joint((0.05, 0.5), 0.05)
        floor_qd = per_joint((0.05, 0.5), 0.05)
        for key, arr, floor in (("q", ref.q, floor_q), ("qdot", ref.q_dot, floor_qd)):
            lo, hi = arr.min(axis=0), arr.max(axis=0)
            off[lay[key]] = 0.5 * (lo + hi)
            sc[lay[key]] = np.maximum(0.5 * (hi - lo), floor)
        sc[lay["load_position_error"]] = S["load_position_error"]
        sc[lay["load_velocity_error"]] = S["load_velocity_error"]
        off[lay["phase"]] = 0.5
        sc[lay["phase"]] = 0.5
        return cls(off, sc, clip)

    def __call__(self, obs) -> np.ndarray:
        x = (np.asarray(obs, dtype=np.float64) - self.offset) / self.scale
        return np.clip(x, -self.clip, self.clip).astype(np.float32)

    def to_dict(self) -> dict:
        return {"offset": self.offset.tolist(), "scale": self.scale.tolist(), "clip": self.clip}

    @classmethod
    def from_dict(cls, d: dict) -> "ObservationScaler":
        return cls(d["offset"], d["scale"], d.get("clip", 10.0))


class ScaledObservation(gym.ObservationWrapper, gym.utils.RecordConstructorArgs):
    """Observation normalised by an :class:`ObservationScaler` (``info`` untouched)."""

    def __init__(self, env: gym.Env, scaler: ObservationScaler | None = None):
        gym.utils.RecordConstructorArgs.__init__(self, scaler=scaler)
        gym.ObservationWrapper.__init__(self, env)
        self.scaler = ObservationScaler.from_env(env) if scaler is None else scaler
        c = self.scaler.clip
        self.observation_space = spaces.Box(-c, c, env.observation_space.shape, dtype=np.float32)

    def observation(self, observation):
        return self.scaler(observation)


class ResidualActionWrapper(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Action space [-1, 1]^dof; the env receives tau = base(obs, info) + scale * action (:class:`ResidualRule`).

    The base controller is driven exactly as by :func:`cpmmc_gym.runner.run_trial`
    (``begin_trial`` on reset, ``end_trial`` with the trial log), so an ILC
    base keeps learning across episodes unless ``freeze_base=True``.  Put this
    wrapper directly on the ``CPMMC-v0`` env (the base reads the raw
    observation); normalise observations outside it.

    Parameters
    ----------
    env : gym.Env
        A ``CPMMC-v0`` env (possibly wrapped).
    base : Controller or None
        None: the policy acts alone on ``scale * action``.
    scale : None, "default", "plant", plant dict or (dof,) array
        Physical size of a unit action
        (:func:`~cpmmc_gym.controllers.residual.residual_scale`); ``"plant"``
        follows the env's load at every reset.
    freeze_base : bool
        Do not call the base's ``end_trial`` (an ILC memory stays fixed).  A
        base with a ``frozen`` attribute (``RobustILC``) is switched to it, so
        that it replays its memory whatever trial index the env reports.
    """

    def __init__(self, env: gym.Env, base: Controller | None, scale=None, freeze_base: bool = False):
        gym.utils.RecordConstructorArgs.__init__(self, base=base, scale=scale, freeze_base=freeze_base)
        gym.Wrapper.__init__(self, env)
        self.rule = ResidualRule(base, scale, model=env.unwrapped.model, freeze_base=freeze_base)
        self.base = base
        self.scale = self.rule.scale
        self.freeze_base = self.rule.freeze_base
        self.action_space = spaces.Box(-1.0, 1.0, (self.rule.dof,), dtype=np.float32)
        self._obs = None
        self._info = None

    def reset(self, *, seed=None, options=None):
        obs, info = self.env.reset(seed=seed, options=options)
        self.rule.begin_trial(int(info["trial"]), info, 0)
        self._obs, self._info = obs, info
        return obs, info

    def base_torque(self) -> np.ndarray:
        """The base controller's tau for the current observation (zeros without a base)."""
        if self._obs is None:
            raise RuntimeError("call reset() before step()")
        return self.rule.base_torque(self._obs, self._info, 0)

    def step(self, action):
        tau = self.rule.torque(self.base_torque(), action, 0)
        obs, reward, terminated, truncated, info = self.env.step(tau)
        self._obs, self._info = obs, info
        info["residual_action"] = np.asarray(action, dtype=np.float64).copy()
        if (terminated or truncated) and "trial_log" in info:
            self.rule.end_trial(info["trial_log"], 0)
        return obs, reward, terminated, truncated, info


class ResidualVectorWrapper(VectorWrapper):
    """Action space [-1, 1]^(N, dof) on a vector env; env i receives tau_i = base_i + scale_i * a_i (:class:`ResidualRule`).

    Works on the native ``CPMMCVectorEnv`` and on Gymnasium's sync/async
    vector envs of ``CPMMC-v0`` (``NEXT_STEP`` autoreset): the base's
    ``begin_trial`` runs on every env's reset with that env's reset ``info``,
    its ``end_trial`` with the env's ``trial_log`` when the episode ends, and
    on the autoreset step (whose action the env ignores) the base is not
    asked to act.  One controller serves all N envs, by env index.

    Parameters
    ----------
    env : VectorEnv
        A vector env of ``CPMMC-v0``.
    base : Controller or None
    scale, freeze_base
        As :class:`ResidualActionWrapper`.
    """

    def __init__(self, env, base: Controller | None, scale=None, freeze_base: bool = False):
        super().__init__(env)
        ctx = EnvContext(env)
        self.rule = ResidualRule(base, scale, model=ctx.model, freeze_base=freeze_base)
        self.base = base
        n = self.num_envs
        self.single_action_space = spaces.Box(-1.0, 1.0, (ctx.dof,), dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (n, ctx.dof), dtype=np.float32)
        self._obs = None
        self._info = None
        self._pending = np.zeros(n, dtype=bool)  # envs the next step autoresets
        self._all = np.arange(n)

    def reset(self, *, seed=None, options=None):
        obs, info = self.env.reset(seed=seed, options=options)
        self.rule.begin_trials(info, self._all)
        self._obs, self._info = obs, info
        self._pending[:] = False
        return obs, info

    def base_torque(self) -> np.ndarray:
        """The base's tau (N, dof) for the current observations; zeros for envs the next step autoresets."""
        if self._obs is None:
            raise RuntimeError("call reset() before step()")
        if not self._pending.any():
            return self.rule.base_torque_batch(self._obs, self._info, self._all)
        tau = np.zeros((self.num_envs, self.rule.dof))
        run = np.flatnonzero(~self._pending)
        if run.size:
            sub = {key: value[run] for key, value in self._info.items()}
            tau[run] = self.rule.base_torque_batch(self._obs[run], sub, run)
        return tau

    def step(self, actions):
        tau = self.rule.torque(self.base_torque(), actions, self._all)
        obs, reward, terminated, truncated, info = self.env.step(tau)
        self._after_step(info, terminated | truncated)
        self._obs, self._info = obs, info
        return obs, reward, terminated, truncated, info

    def _after_step(self, info, done) -> None:
        """end_trial for the envs that just ended, begin_trial for those the step reset."""
        restarted = np.flatnonzero(self._pending)
        if restarted.size:
            self.rule.begin_trials(info, restarted)
        logs = info.get("trial_log")
        for i in np.flatnonzero(done):
            has_log = logs is not None and bool(info.get("_trial_log", np.ones(self.num_envs, bool))[i])
            self.rule.end_trial(logs[i] if has_log else None, int(i))
        self._pending = np.asarray(done, dtype=bool).copy()

    def reset_envs(self, mask) -> tuple[np.ndarray, dict]:
        """Same-step reset of the envs of ``mask`` (``CPMMCVectorEnv.reset_envs``), for SB3's convention."""
        obs, info = self.env.unwrapped.reset_envs(mask)
        idx = np.flatnonzero(mask)
        self.rule.begin_trials(info, idx)
        self._pending[idx] = False
        self._obs, self._info = obs, info
        return obs, info

    def record(self, obs, info) -> None:
        """Set the observation and info the base acts on next (after an adapter changed them)."""
        self._obs, self._info = obs, info
