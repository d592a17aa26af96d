"""The controller protocol that the trial runner drives (PD, robust ILC, residual policies).

A controller sees only what the env gives it: the observation, ``info`` and
the model the env exposes (``env.unwrapped.model``).  It never reads the
simulator's private state.
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

__all__ = ["Controller", "joint_errors"]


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
