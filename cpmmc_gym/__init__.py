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

from .envs.layouts import DEFAULT_PREVIEW_STEPS as _DEFAULT_PREVIEW_STEPS

_register(
    id="CPMMC-v0",
    entry_point="cpmmc_gym.envs.cpmmc_env:CPMMCEnv",
    vector_entry_point="cpmmc_gym.envs.vector_env:CPMMCVectorEnv",
    max_episode_steps=None,
)

# the benchmark beyond the paper trial (issue 9, docs/model.md s. 12.6): a task per trial, sampled from the
# training distribution (task="validation"/"test"/"paper"/FILE for a frozen suite), with model error, and the
# observation extended by a reference preview and the nominal load; the plant and the actions are CPMMC-v0's
_register(
    id="CPMMCTasks-v0",
    entry_point="cpmmc_gym.envs.cpmmc_env:CPMMCEnv",
    vector_entry_point="cpmmc_gym.envs.vector_env:CPMMCVectorEnv",
    max_episode_steps=None,
    kwargs={"task": "train", "reference_preview": _DEFAULT_PREVIEW_STEPS},
)
