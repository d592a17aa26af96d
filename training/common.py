"""Shared pieces of the training and evaluation scripts.

* :data:`TRAIN_ENV_DEFAULTS`, :data:`EVAL_ENV_DEFAULTS` -- env arguments;
* :func:`make_train_env` -- the vectorised training env (the base is any
  controller of the registry, :func:`cpmmc_gym.controllers.make_controller`);
* :func:`save_policy` / :func:`load_policy` / :func:`load_controller`
  (:func:`build_residual_controller`) -- a trained policy is a directory
  ``model.zip`` + ``policy.json``;
* :func:`evaluate_controller` -- one deterministic trial, its metrics.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import cpmmc_gym  # noqa: F401  (registers CPMMC-v0)
from cpmmc_gym.controllers.policy import (  # noqa: F401  (re-exported: the training scripts' one source)
    ALGORITHMS,
    _algo_class,
    base_spec,
    build_residual_controller,
    load_controller,
    load_policy,
    load_residual_controller,
    save_policy,
)
from cpmmc_gym.runner import run_trial
from cpmmc_gym.wrappers import ObservationScaler

__all__ = [
    "ALGORITHMS",
    "TRAIN_ENV_DEFAULTS",
    "EVAL_ENV_DEFAULTS",
    "PAPER_MASSES",
    "base_spec",
    "make_train_env",
    "save_policy",
    "load_policy",
    "load_controller",
    "load_residual_controller",
    "build_residual_controller",
    "training_obs_scaler",
    "make_eval_env",
    "make_eval_vector_env",
    "evaluate_controller",
    "set_threads",
]


#: Env arguments during training.  Slack ends the episode (the lost future
#: reward is the signal not to let a cable go slack), and so does a load error
#: above 1 m (a diverging episode teaches nothing after that).
TRAIN_ENV_DEFAULTS: dict[str, Any] = {"terminate_on_slack": True, "max_load_error": 1.0}

#: Env arguments of every evaluation: the paper's trial, run to its end even
#: when a cable goes slack, so that slack steps are counted, not hidden.
EVAL_ENV_DEFAULTS: dict[str, Any] = {"terminate_on_slack": False}

#: Payloads of the evaluation sweep [kg] (docs/model.md s. 2, 8 and a 5 t midpoint).
PAPER_MASSES = (3000.0, 5000.0, 7000.0, 10000.0)


def set_threads(torch_threads: int | None = 1, numba_threads: int | None = 1) -> None:
    """Pin torch's and numba's thread pools.

    On a small shared machine one thread each is fastest: the batched numba
    kernel with 2 threads on 2 busy cores ran 5-10x *slower* than with one
    (measured, see ``results/training/README.md``), and torch's intra-op
    threads compete with it.
    """
    if numba_threads:
        import numba

        numba.set_num_threads(min(int(numba_threads), numba.config.NUMBA_NUM_THREADS))
    if torch_threads:
        import torch

        torch.set_num_threads(int(torch_threads))


# ------------------------------------------------------------------ bases
def make_train_env(
    n_envs: int = 8,
    base: str = "pd",
    scale="plant",
    payload_mass: float = 3000.0,
    payload_mass_range: tuple[float, float] | None = None,
    seed: int | None = 0,
    slack_penalty: float = 0.0,
    env_kwargs: dict | None = None,
    margin_penalty: float = 0.0,
    tension_margin: float = 0.1,
    base_options: dict | None = None,
    policy_features=(),
):
    """The residual training env: :class:`training.vec_env.ResidualVecEnv` in SB3's ``VecMonitor``.

    ``base`` is any controller spec of the registry
    (:func:`cpmmc_gym.controllers.make_controller`); observations are
    normalised by :class:`ObservationScaler`, then ``policy_features``
    appended (:class:`~cpmmc_gym.controllers.features.PolicyFeatures`); the
    load is redrawn from ``payload_mass_range`` at every reset.
    """
    from .vec_env import ResidualVecEnv, monitored

    kw = dict(TRAIN_ENV_DEFAULTS)
    kw.update(env_kwargs or {})
    if kw.get("task") is not None:  # the tasks set the loads
        mass_kw = {}
    else:
        mass_kw = {"payload_mass": payload_mass}
        if payload_mass_range:
            mass_kw["payload_mass_range"] = tuple(payload_mass_range)
    venv = ResidualVecEnv(n_envs, base=base, scale=scale, obs_scaler="physical", slack_penalty=slack_penalty,
                          margin_penalty=margin_penalty, tension_margin=tension_margin, seed=seed,
                          base_options=base_options, policy_features=tuple(policy_features), **mass_kw, **kw)
    return monitored(venv)


# --------------------------------------------------------- policy files
def training_obs_scaler(venv) -> ObservationScaler:
    """The :class:`ObservationScaler` the agent of :func:`make_train_env`'s ``venv`` sees (saved in ``policy.json``)."""
    scaler = venv.get_attr("obs_scaler", [0])[0]
    if not isinstance(scaler, ObservationScaler):
        raise TypeError(f"the training env has no ObservationScaler (got {type(scaler).__name__})")
    return scaler


# ------------------------------------------------------------ evaluation
def make_eval_env(payload_mass: float = 3000.0, env_kwargs: dict | None = None):
    """A ``CPMMC-v0`` env with :data:`EVAL_ENV_DEFAULTS` (updated by ``env_kwargs``)."""
    kw = dict(EVAL_ENV_DEFAULTS)
    kw.update(env_kwargs or {})
    return gym.make("CPMMC-v0", payload_mass=payload_mass, **kw)


def make_eval_vector_env(masses, env_kwargs: dict | None = None):
    """A ``CPMMCVectorEnv`` with one env per load of ``masses`` [kg] and :data:`EVAL_ENV_DEFAULTS`."""
    kw = dict(EVAL_ENV_DEFAULTS)
    kw.update(env_kwargs or {})
    masses = [float(m) for m in masses]
    return gym.make_vec("CPMMC-v0", num_envs=len(masses), vectorization_mode="vector_entry_point",
                        payload_masses=masses, **kw)


def evaluate_controller(controller, payload_mass: float = 3000.0, seed: int = 0, env_kwargs: dict | None = None,
                        options: dict | None = None, env=None):
    """One deterministic trial (the paper's, by default) of ``controller``; the :class:`~cpmmc_gym.runner.TrialResult`.

    ``env``: run on this env (the one ``controller`` was built for; left
    open) instead of a fresh :func:`make_eval_env` (``payload_mass``,
    ``env_kwargs``; closed after the trial).
    """
    if env is not None:
        return run_trial(env, controller, seed=seed, options=options)
    env = make_eval_env(payload_mass, env_kwargs)
    try:
        return run_trial(env, controller, seed=seed, options=options)
    finally:
        env.close()

