"""Gymnasium wrappers for RL on the CPMMC.

* :class:`ResidualActionWrapper` -- action space [-1, 1]^dof, the env gets
  tau = base controller + scale * action (a load scale: [-1, 1]^3, a load
  acceleration mapped to joint forces);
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

from .controllers.base import Controller, EnvContext, info_rows
from .controllers.observation import OBSERVATION_SCALES, ObservationScaler
from .controllers.residual import ResidualRule

__all__ = ["ResidualActionWrapper", "ResidualVectorWrapper", "ObservationScaler", "ScaledObservation", "OBSERVATION_SCALES"]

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

    With a load scale (``{"kind": "load"}``) the action space is [-1, 1]^3, a load acceleration
    (:func:`~cpmmc_gym.controllers.residual.load_residual_map`).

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
    scale : None, "default", "plant", plant dict, load dict or (dof,) array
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
        self.action_space = spaces.Box(-1.0, 1.0, (self.rule.action_dim,), dtype=np.float32)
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
        tau = self.rule.torque(self.base_torque(), action, 0, self._info)
        obs, reward, terminated, truncated, info = self.env.step(tau)
        self._obs, self._info = obs, info
        info["residual_action"] = np.asarray(action, dtype=np.float64).copy()
        if (terminated or truncated) and "trial_log" in info:
            self.rule.end_trial(info["trial_log"], 0)
        return obs, reward, terminated, truncated, info


class ResidualVectorWrapper(VectorWrapper):
    """Action space [-1, 1]^(N, dof) on a vector env; env i receives tau_i = base_i + scale_i * a_i (:class:`ResidualRule`).

    With a load scale (``{"kind": "load"}``) the action space is [-1, 1]^(N, 3) and
    tau_i = base_i + B_i (s a_i), B_i the :func:`~cpmmc_gym.controllers.residual.load_residual_map` of env i's step.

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
        self.single_action_space = spaces.Box(-1.0, 1.0, (self.rule.action_dim,), dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (n, self.rule.action_dim), dtype=np.float32)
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
            sub = info_rows(self._info, run)
            tau[run] = self.rule.base_torque_batch(self._obs[run], sub, run)
        return tau

    def step(self, actions):
        tau = self.rule.torque(self.base_torque(), actions, self._all, self._info)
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
