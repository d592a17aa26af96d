"""Controllers with one protocol for one env or N envs: PD, computed torque, robust ILC, residual policies."""

from .base import Controller, EnvContext, env_info, joint_errors
from .feedforward import FEEDFORWARD_KINDS, Feedforward
from .features import POLICY_FEATURES, PolicyFeatures
from .ilc import RobustILC, default_robust_gain, linear_beta
from .pd import PDController, PlantGainSchedule, paper_gains, plant_scaled_gains
from .registry import controller_names, make_controller, register_controller
from . import policy  # noqa: F401,E402  (registers policy:DIR; stable-baselines3 loads only with a policy)
from .residual import (
    ResidualController,
    ResidualRule,
    default_residual_scale,
    plant_residual_scale,
    residual_scale,
    residual_torque,
)

__all__ = [
    "Controller",
    "EnvContext",
    "env_info",
    "joint_errors",
    "Feedforward",
    "FEEDFORWARD_KINDS",
    "POLICY_FEATURES",
    "PolicyFeatures",
    "RobustILC",
    "default_robust_gain",
    "linear_beta",
    "PDController",
    "PlantGainSchedule",
    "paper_gains",
    "plant_scaled_gains",
    "ResidualController",
    "ResidualRule",
    "default_residual_scale",
    "plant_residual_scale",
    "residual_scale",
    "residual_torque",
    "controller_names",
    "make_controller",
    "register_controller",
]
