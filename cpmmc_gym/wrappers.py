"""Gymnasium wrappers for RL on the CPMMC."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from .controllers.base import Controller
from .controllers.residual import default_residual_scale, residual_torque

__all__ = ["ResidualActionWrapper"]


class ResidualActionWrapper(gym.Wrapper):
    """Action space [-1, 1]^dof; the env receives tau = base(obs, info) + scale * action.

    The base controller is driven exactly as by :func:`cpmmc_gym.runner.run_trial`
    (``begin_trial`` on reset, ``end_trial`` with the trial log), so an ILC
    base keeps learning across episodes unless ``freeze_base=True``.

    Parameters
    ----------
    env : gym.Env
        A ``CPMMC-v0`` env (possibly wrapped).
    base : Controller or None
        None: the policy acts alone on ``scale * action``.
    scale : (dof,) array, optional
        Physical size of a unit action (:func:`default_residual_scale`).
    freeze_base : bool
        Do not call the base's ``end_trial`` (an ILC memory stays fixed).
    """

    def __init__(self, env: gym.Env, base: Controller | None, scale=None, freeze_base: bool = False):
        super().__init__(env)
        dof = env.unwrapped.model.dof
        self.base = base
        self.scale = default_residual_scale(dof) if scale is None else np.broadcast_to(np.asarray(scale, float), (dof,)).copy()
        self.freeze_base = freeze_base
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
        if self.base is None:
            return np.zeros(self.scale.shape)
        return self.base.act(self._obs, self._info)

    def step(self, action):
        tau = residual_torque(self.base_torque(), action, self.scale)
        obs, reward, terminated, truncated, info = self.env.step(tau)
        self._obs, self._info = obs, info
        if (terminated or truncated) and self.base is not None and not self.freeze_base and "trial_log" in info:
            self.base.end_trial(info["trial_log"])
        return obs, reward, terminated, truncated, info
