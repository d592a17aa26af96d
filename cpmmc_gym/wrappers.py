"""Gymnasium wrappers for RL on the CPMMC.

* :class:`ResidualActionWrapper` -- action space [-1, 1]^dof, the env gets
  tau = base controller + scale * action.
* :class:`ObservationScaler` and :class:`ScaledObservation` -- a fixed,
  physically scaled observation normalisation (no running statistics, so
  nothing to learn, to save or to drift; the same numbers at training and at
  evaluation).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from .controllers.base import Controller
from .controllers.residual import residual_scale, residual_torque

__all__ = ["ResidualActionWrapper", "ObservationScaler", "ScaledObservation", "OBSERVATION_SCALES"]

#: Typical sizes used by :class:`ObservationScaler` (slewing, cable) for the
#: error slices: about the plant-scaled PD's worst errors on the paper's trial.
OBSERVATION_SCALES = {
    "joint_error": (0.05, 0.25),  # rad, m
    "joint_velocity_error": (0.1, 0.5),  # rad/s, m/s
    "load_error": 0.25,  # m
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
    | ``load_error`` | 0 | 0.25 m |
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
        u = env.unwrapped
        lay = u.observation_structure
        ref = u.reference
        dof = u.model.dof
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
        sc[lay["load_error"]] = S["load_error"]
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
    """Action space [-1, 1]^dof; the env receives tau = base(obs, info) + scale * action.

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
    scale : None, "default", "plant" or (dof,) array
        Physical size of a unit action:
        :func:`~cpmmc_gym.controllers.residual.default_residual_scale` (None,
        "default") or :func:`~cpmmc_gym.controllers.residual.plant_residual_scale`
        for the env's load ("plant").
    freeze_base : bool
        Do not call the base's ``end_trial`` (an ILC memory stays fixed).  A
        base with a ``frozen`` attribute (``RobustILC``) is switched to it, so
        that it replays its memory whatever trial index the env reports.
    """

    def __init__(self, env: gym.Env, base: Controller | None, scale=None, freeze_base: bool = False):
        gym.utils.RecordConstructorArgs.__init__(self, base=base, scale=scale, freeze_base=freeze_base)
        gym.Wrapper.__init__(self, env)
        dof = env.unwrapped.model.dof
        self.base = base
        self.scale = residual_scale(scale, env.unwrapped.model)
        self.freeze_base = freeze_base
        if freeze_base and hasattr(base, "frozen"):
            base.frozen = True  # else a new experiment's trial 0 would clear the ILC's memory
        self.action_space = spaces.Box(-1.0, 1.0, (dof,), dtype=np.float32)
        self._obs = None
        self._info = None

    def reset(self, *, seed=None, options=None):
        obs, info = self.env.reset(seed=seed, options=options)
        if self.base is not None:
            self.base.begin_trial(int(info["trial"]))
        self._obs, self._info = obs, info
        return obs, info

    def base_torque(self) -> np.ndarray:
        """The base controller's tau for the current observation (zeros without a base)."""
        if self.base is None:
            return np.zeros(self.scale.shape)
        if self._obs is None:
            raise RuntimeError("call reset() before step()")
        return self.base.act(self._obs, self._info)

    def step(self, action):
        tau = residual_torque(self.base_torque(), action, self.scale)
        obs, reward, terminated, truncated, info = self.env.step(tau)
        self._obs, self._info = obs, info
        info["residual_action"] = np.asarray(action, dtype=np.float64).copy()
        if (terminated or truncated) and self.base is not None and not self.freeze_base and "trial_log" in info:
            self.base.end_trial(info["trial_log"])
        return obs, reward, terminated, truncated, info
