"""The controller protocol that the trial runner drives (PD, robust ILC, residual policies).

A controller sees only what the env gives it: the observation, ``info`` and
the model the env exposes (``env.unwrapped.model``).  It never reads the
simulator's private state.
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

__all__ = ["Controller", "gain_vector", "joint_errors", "check_layout"]


class Controller(ABC):
    """A trial-by-trial controller.

    The runner calls ``begin_trial(j)`` after each reset, ``act(obs, info)``
    at every control step (``info["k"]`` is the step index, ``info["t"]``
    the time), and ``end_trial(trial_log)`` when the episode ends, with the
    env's ``info["trial_log"]``.
    """

    #: number of generalized forces the controller returns
    dof: int

    def begin_trial(self, trial: int) -> None:
        """Called after ``env.reset``, with the trial index ``info["trial"]``."""

    @abstractmethod
    def act(self, obs: np.ndarray, info: dict) -> np.ndarray:
        """Generalized forces tau, shape (dof,) [N m, N]."""

    def end_trial(self, trial_log: dict) -> None:
        """Called once the episode is over, with the env's trial log."""


def joint_errors(obs: np.ndarray, layout: dict) -> tuple[np.ndarray, np.ndarray]:
    """(e, e_dot) = (q_d - q, q_d_dot - q_dot) read from an observation by name."""
    obs = np.asarray(obs, dtype=np.float64)
    return obs[layout["joint_error"]], obs[layout["joint_velocity_error"]]


def gain_vector(name: str, value, dof: int, allow_zero: bool = True) -> np.ndarray:
    """A scalar or (dof,) gain as a validated (dof,) float array (finite, >= 0 or > 0)."""
    try:
        v = np.broadcast_to(np.asarray(value, dtype=float), (dof,)).copy()
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a scalar or an array of shape ({dof},), got {value!r}") from None
    ok = np.isfinite(v).all() and ((v >= 0).all() if allow_zero else (v > 0).all())
    if not ok:
        raise ValueError(f"{name} must be finite and {'>= 0' if allow_zero else '> 0'}, got {v.tolist()}")
    return v


def check_layout(layout: dict) -> dict:
    """The env's ``observation_structure``, checked for the fields controllers read."""
    for key in ("joint_error", "joint_velocity_error"):
        if not isinstance(layout, dict) or key not in layout:
            raise ValueError(f"layout must be the env's observation_structure with {key!r}")
    return layout
