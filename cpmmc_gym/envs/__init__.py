"""Gymnasium environments of the CPMMC."""

from .cpmmc_env import CPMMCEnv
from .vector_env import CPMMCVectorEnv

__all__ = ["CPMMCEnv", "CPMMCVectorEnv"]
