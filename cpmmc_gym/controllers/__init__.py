"""Controllers with one interface: PD, robust ILC, residual policies."""

from .base import Controller, joint_errors
from .feedforward import FEEDFORWARD_KINDS, Feedforward
from .ilc import RobustILC, default_robust_gain, linear_beta
from .pd import PDController, paper_gains, plant_scaled_gains
from .residual import ResidualController, default_residual_scale, plant_residual_scale, residual_scale, residual_torque
from .tables import PDTables, pd_tables

__all__ = [
    "Controller",
    "joint_errors",
    "Feedforward",
    "FEEDFORWARD_KINDS",
    "RobustILC",
    "default_robust_gain",
    "linear_beta",
    "PDController",
    "paper_gains",
    "plant_scaled_gains",
    "ResidualController",
    "default_residual_scale",
    "plant_residual_scale",
    "residual_scale",
    "residual_torque",
    "PDTables",
    "pd_tables",
]
