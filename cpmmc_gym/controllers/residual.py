"""Residual policies: tau = base controller's tau + scale * policy(obs)."""

from __future__ import annotations

import numpy as np

from .base import Controller

__all__ = ["ResidualController", "default_residual_scale", "residual_torque"]


def default_residual_scale(dof: int) -> np.ndarray:
    """Physical size of a unit residual action: 2e4 N m (slewing), 1e4 N (winch), 5e4 N (cylinder).

    Choice: about a tenth of the slewing and a cable's static load for 10 t,
    enough to cancel the PD's tracking errors, small against the limits.
    """
    return np.array([2.0e4] * 3 + [1.0e4] * 3 + [5.0e4] * (dof - 6))


def residual_torque(base_tau: np.ndarray, action: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """tau = base_tau + scale * clip(action, -1, 1) (the one residual combination rule)."""
    a = np.asarray(action, dtype=np.float64)
    if a.shape != scale.shape:
        raise ValueError(f"residual action must have shape {scale.shape}, got {a.shape}")
    if not np.isfinite(a).all():
        raise ValueError("residual action must be finite")
    return base_tau + scale * np.clip(a, -1.0, 1.0)


class ResidualController(Controller):
    """A base controller plus a learned residual.

    Parameters
    ----------
    base : Controller or None
        PD, ILC, ... (None: the policy acts alone, tau = scale * action).
    policy : object with ``predict(obs, deterministic=True) -> (action, state)``
        e.g. a stable-baselines3 model; actions in [-1, 1]^dof.
    scale : (dof,) array, optional
        Physical size of a unit action (:func:`default_residual_scale`).
    obs_transform : callable, optional
        Applied to the env's observation before ``policy.predict`` (e.g. the
        training run's observation normalisation).
    """

    def __init__(self, base: Controller | None, policy, dof: int, scale=None, obs_transform=None, deterministic=True):
        self.base = base
        self.policy = policy
        self.dof = dof
        self.scale = default_residual_scale(dof) if scale is None else np.broadcast_to(np.asarray(scale, float), (dof,)).copy()
        self.obs_transform = obs_transform
        self.deterministic = deterministic

    def begin_trial(self, trial: int) -> None:
        if self.base is not None:
            self.base.begin_trial(trial)

    def act(self, obs, info) -> np.ndarray:
        base_tau = self.base.act(obs, info) if self.base is not None else np.zeros(self.dof)
        x = obs if self.obs_transform is None else self.obs_transform(obs)
        action, _ = self.policy.predict(x, deterministic=self.deterministic)
        return residual_torque(base_tau, np.asarray(action, dtype=float).reshape(self.dof), self.scale)

    def end_trial(self, trial_log: dict) -> None:
        if self.base is not None:
            self.base.end_trial(trial_log)
