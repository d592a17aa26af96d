"""Run a controller on an env trial after trial."""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

__all__ = ["TrialResult", "run_trial", "run_trials"]


@dataclass
class TrialResult:
    """One trial: its index, the env's log and metrics, how it ended, and its cost in wall time."""

    trial: int
    log: dict
    metrics: dict
    termination_reason: str | None
    total_reward: float
    wall_time: float


def run_trial(env, controller, seed: int | None = None, options: dict | None = None) -> TrialResult:
    """Reset ``env``, run ``controller`` to the end of the episode, and return the trial."""
    start = time.perf_counter()
    obs, info = env.reset(seed=seed, options=options)
    controller.begin_trial(int(info["trial"]))
    total = 0.0
    while True:
        tau = controller.act(obs, info)
        obs, reward, terminated, truncated, info = env.step(tau)
        total += float(reward)
        if terminated or truncated:
            break
    if "trial_log" not in info:
        raise RuntimeError("the env returned no trial_log: create it with record_log=True")
    log = info["trial_log"]
    controller.end_trial(log)
    return TrialResult(
        trial=int(log["trial"]),
        log=log,
        metrics=info["trial_metrics"],
        termination_reason=info["termination_reason"],
        total_reward=total,
        wall_time=time.perf_counter() - start,
    )


def run_trials(
    env, controller, n_trials: int, seed: int | None = None, progress=None, start_trial: int | None = None
) -> list[TrialResult]:
    """``n_trials`` consecutive trials; ``seed`` seeds the first reset only.

    The env numbers the trials (``info["trial"]``, passed to
    ``controller.begin_trial``): a seeded first reset starts at trial 0, an
    unseeded one continues the env's count.  ``start_trial`` sets the first
    trial's index explicitly (``reset(options={"trial": start_trial})``), e.g.
    to continue a learning controller loaded from disk at ``ilc.trial``.

    ``progress`` is an optional callable ``f(result)`` called after each trial.
    """
    if not (isinstance(n_trials, (int, np.integer)) and not isinstance(n_trials, bool) and n_trials >= 1):
        raise ValueError(f"n_trials must be an integer >= 1, got {n_trials!r}")
    if start_trial is not None and not (
        isinstance(start_trial, (int, np.integer)) and not isinstance(start_trial, bool) and start_trial >= 0
    ):
        raise ValueError(f"start_trial must be None or an integer >= 0, got {start_trial!r}")
    results = []
    for j in range(n_trials):
        first = j == 0
        options = {"trial": int(start_trial)} if first and start_trial is not None else None
        res = run_trial(env, controller, seed=seed if first else None, options=options)
        results.append(res)
        if progress is not None:
            progress(res)
    return results
