"""Run controllers on a task suite: one row per task and trial (docs/model.md s. 12.6).

The one evaluation on suites, used by ``training.evaluate --suite``,
``baselines.benchmark --suite``, the training's model selection (on
``validation``) and ``baselines.generalisation``.

A suite of n tasks runs in one native vector env of n envs built with
``task=suite``: env i takes task i at every trial (the stride rule of
:class:`~cpmmc_gym.envs.task_source.TaskSource` with N = n), so a learning
controller (the robust ILC) re-learns each task on its own env index over
``trials`` trials, and a zero-shot controller (PD, computed torque, a policy)
is run for one.  Trial j of a task draws the task's seeded noise of trial j,
so the numbers do not depend on how many envs run side by side.
"""

from __future__ import annotations

from typing import Any, Callable

import numpy as np

from .metrics import headline

__all__ = ["EVAL_DEFAULTS", "task_descriptors", "run_suite"]

#: env arguments of every suite evaluation: run each trial to its end even when a cable goes slack, so that
#: slack steps are counted, not hidden
EVAL_DEFAULTS: dict[str, Any] = {"terminate_on_slack": False}


def task_descriptors(task) -> dict:
    """Scalars that describe a task in a results table: its family and the values that set its difficulty."""
    me = task.model_error
    return {
        "family": task.path.family,
        "duration": task.duration,
        "payload_mass": task.payload_mass,
        "payload_mass_ratio": me.payload_mass_ratio,
        "boom_mass_ratio": me.boom_mass_ratio,
        "turret_inertia_ratio": me.turret_inertia_ratio,
        "winch_lag": me.winch_lag,
        "amplitude_scale": task.disturbance.amplitude_scale,
    }


def run_suite(controller: str | Callable, suite, trials: int = 1, env_kwargs: dict | None = None,
              name: str | None = None, seed: int = 0, trial_filter=None) -> list[dict]:
    """Rows of ``controller`` on every task of ``suite`` over ``trials`` trials.

    Parameters
    ----------
    controller : str or callable
        A registry spec (:func:`cpmmc_gym.controllers.make_controller`) or
        ``f(env) -> Controller``, built once for the suite's vector env.
    suite : str, TaskSuite or sequence of Task
        ``"validation"``, ``"test"``, ``"paper"``, a ``.json`` file, or tasks.
    trials : int
        Trials per task (1 for zero-shot controllers; the ILC's learning trials).
    env_kwargs : dict
        Further env arguments (:data:`EVAL_DEFAULTS` first), e.g. a policy's ``reference_preview``.
    name : str
        The ``controller`` column (default: the spec).
    seed : int
        Seed of the vector env's reset (its observation noise).
    trial_filter : container of int, optional
        Keep only these trial indices (e.g. ILC trials 1, 3, 6).

    Returns
    -------
    list of dict
        One per task and kept trial: ``controller``, ``task_index``, ``trial``,
        the :func:`~cpmmc_gym.metrics.headline` metrics, ``termination_reason``,
        the :func:`task_descriptors`.
    """
    from .controllers import make_controller
    from .envs import CPMMCVectorEnv
    from .runner import run_vector_trials
    from .tasks import Task, TaskSuite, load_suite

    if isinstance(suite, str):
        suite = load_suite(suite)
    elif not isinstance(suite, TaskSuite):
        tasks = tuple(suite)
        if not tasks or not all(isinstance(t, Task) for t in tasks):
            raise ValueError("suite must be a suite name, a .json file, a TaskSuite or a non-empty list of Tasks")
        suite = TaskSuite("tasks", tasks)
    if not suite.is_fixed:
        raise ValueError(f"suite {suite.name!r} is a distribution: evaluate on a fixed suite "
                         "('validation', 'test', 'paper' or a file)")
    kw = dict(EVAL_DEFAULTS)
    kw.update(_policy_kwargs(controller))
    kw.update(env_kwargs or {})
    env = CPMMCVectorEnv(num_envs=len(suite), task=suite, **kw)
    ctrl = make_controller(controller, env) if isinstance(controller, str) else controller(env)
    label = name or (controller if isinstance(controller, str) else getattr(ctrl, "name", type(ctrl).__name__))
    results = run_vector_trials(env, ctrl, trials, seed=seed)
    rows = []
    for per_env in results:
        for res in per_env:
            if trial_filter is not None and res.trial not in trial_filter:
                continue
            index = int(res.log["task_index"])
            row = {"controller": label, "task_index": index, "trial": int(res.trial)}
            row.update(headline(res.metrics))
            row["termination_reason"] = res.termination_reason
            row.update(task_descriptors(suite.tasks[index]))
            rows.append(row)
    env.close()
    rows.sort(key=lambda r: (r["task_index"], r["trial"]))
    return rows


def _policy_kwargs(controller) -> dict:
    """The env arguments a ``policy:DIR`` (or ``DIR``) spec was trained with; {} for any other controller."""
    if not isinstance(controller, str):
        return {}
    import json
    from pathlib import Path

    path = Path(controller[len("policy:"):] if controller.startswith("policy:") else controller)
    cfg_file = path / "policy.json"
    if not cfg_file.is_file():
        return {}
    from .controllers.policy import policy_env_kwargs

    return policy_env_kwargs(json.loads(cfg_file.read_text()))
