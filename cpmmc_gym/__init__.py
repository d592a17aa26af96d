"""cpmmc-gym: cooperative multiple mobile cranes as a validated Gymnasium benchmark.

``import cpmmc_gym`` registers ``CPMMC-v0`` and stays light (numpy, numba,
gymnasium; no torch, no matplotlib).
"""

from .errors import InfeasibleConfigurationError, WorkspaceError
from .model import CPMMCModel, status_message
from .elastic_model import ElasticCPMMCModel, ElasticState
from .params import CPMMCParams

__all__ = [
    "CPMMCParams",
    "CPMMCModel",
    "ElasticCPMMCModel",
    "ElasticState",
    "InfeasibleConfigurationError",
    "WorkspaceError",
    "status_message",
]
__version__ = "0.1.0"

from gymnasium.envs.registration import register as _register

_register(
    id="CPMMC-v0",
    entry_point="cpmmc_gym.envs.cpmmc_env:CPMMCEnv",
    vector_entry_point="cpmmc_gym.envs.vector_env:CPMMCVectorEnv",
    max_episode_steps=None,
)
