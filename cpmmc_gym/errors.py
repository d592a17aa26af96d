"""Exceptions raised by the model (both are ValueErrors: the input was invalid)."""

from __future__ import annotations


class InfeasibleConfigurationError(ValueError):
    """The generalized coordinates give no valid hanging-load configuration.

    Attributes
    ----------
    status : int
        Kernel status code (see ``cpmmc_gym.status``).
    index : int or None
        Index in the batch of the first failing state, None for a single state.
    """

    def __init__(self, message: str, status: int, index: int | None = None):
        super().__init__(message)
        self.status = status
        self.index = index


class WorkspaceError(InfeasibleConfigurationError):
    """A load position outside the CPMMC's workspace (inverse kinematics)."""
