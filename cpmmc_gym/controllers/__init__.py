"""Controllers with one interface: PD, robust ILC, residual policies."""

from .base import Controller, joint_errors
from .feedforward import Feedforward
from .pd import PDController, paper_gains, plant_scaled_gains
from .residual import ResidualController, default_residual_scale, residual_torque

__all__ = [
    "Controller",
    "joint_errors",
    "Feedforward",
    "PDController",
    "paper_gains",
    "plant_scaled_gains",
    "ResidualController",
    "default_residual_scale",
    "residual_torque",
]
