"""Run a controller on an env trial after trial: one env (:func:`run_trial`, :func:`run_trials`) or N envs in
parallel (:func:`run_vector_trials`; :func:`run_trials` dispatches to it for a vector env).

Every runner drives the controller through the one protocol of
:class:`cpmmc_gym.controllers.Controller`: ``begin_trial(trial, info, index)``
after each reset, ``act``/``act_batch`` at every step, ``end_trial(log, index)``
when the episode is over.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from .controllers.base import env_info, info_rows

__all__ = ["TrialResult", "run_trial", "run_trials", "run_vector_trials"]


@dataclass
class TrialResult:
    """One trial: its index, the env's log and metrics, how it ended, and its cost in wall time.

    ``env_index`` is the env's index in a vector env (0 for a single env).
    """

    trial: int
    log: dict
    metrics: dict
    termination_reason: str | None
    total_reward: float
    wall_time: float
    env_index: int = 0


def _check_count(name: str, value, minimum: int, allow_none: bool = False) -> None:
    if value is None and allow_none:
        return
    if not (isinstance(value, (int, np.integer)) and not isinstance(value, bool) and value >= minimum):
        raise ValueError(f"{name} must be {'None or ' if allow_none else ''}an integer >= {minimum}, got {value!r}")


def _is_vector_env(env) -> bool:
    from gymnasium.vector import VectorEnv

    return isinstance(env, VectorEnv) or isinstance(getattr(env, "unwrapped", None), VectorEnv)


def run_trial(env, controller, seed: int | None = None, options: dict | None = None) -> TrialResult:
    """Reset ``env`` (a single env), run ``controller`` to the end of the episode, and return the trial."""
    start = time.perf_counter()
    obs, info = env.reset(seed=seed, options=options)
    controller.begin_trial(int(info["trial"]), info, 0)
    total = 0.0
    while True:
        tau = controller.act(obs, info, 0)
        obs, reward, terminated, truncated, info = env.step(tau)
        total += float(reward)
        if terminated or truncated:
            break
    if "trial_log" not in info:
        raise RuntimeError("the env returned no trial_log: create it with record_log=True")
    log = info["trial_log"]
    controller.end_trial(log, 0)
    return TrialResult(
        trial=int(log["trial"]),
        log=log,
        metrics=info["trial_metrics"],
        termination_reason=info["termination_reason"],
        total_reward=total,
        wall_time=time.perf_counter() - start,
    )


def run_trials(env, controller, n_trials: int, seed: int | None = None, progress=None,
               start_trial: int | None = None):
    """``n_trials`` consecutive trials; ``seed`` seeds the first reset only.

    The env numbers the trials (``info["trial"]``, passed to
    ``controller.begin_trial``): a seeded first reset starts at trial 0, an
    unseeded one continues the env's count.  ``start_trial`` sets the first
    trial's index explicitly (``reset(options={"trial": start_trial})``), e.g.
    to continue a learning controller loaded from disk at ``ilc.trial``.

    ``progress`` is an optional callable ``f(result)`` called after each trial.

    Returns a list of :class:`TrialResult` for a single env; for a vector env
    (native or Gymnasium's), :func:`run_vector_trials`'s list per env.
    """
    _check_count("n_trials", n_trials, 1)
    _check_count("start_trial", start_trial, 0, allow_none=True)
    if _is_vector_env(env):
        return run_vector_trials(env, controller, n_trials, seed=seed, progress=progress, start_trial=start_trial)
    results = []
    for j in range(n_trials):
        first = j == 0
        options = {"trial": int(start_trial)} if first and start_trial is not None else None
        res = run_trial(env, controller, seed=seed if first else None, options=options)
        results.append(res)
        if progress is not None:
            progress(res)
    return results


def run_vector_trials(env, controller, n_trials: int, seed: int | None = None, progress=None,
                      start_trial: int | None = None) -> list[list[TrialResult]]:
    """Every env of a vector env runs ``n_trials`` consecutive trials of ``controller``, all in parallel.

    The controller acts for all running envs in one ``act_batch`` call per
    step; env i is index i of the protocol (a learning controller keeps one
    memory per env).  The vector env must use Gymnasium's ``NEXT_STEP``
    autoreset (the native ``CPMMCVectorEnv`` and ``gym.make_vec``'s sync and
    async modes do) and report ``trial_log`` at the end of each episode.  On
    an env's autoreset step (its action ignored) the controller is not asked
    to act for it; envs that have finished their trials keep stepping with
    zero force until the others are done, and their extra trials are not
    reported.

    Returns
    -------
    list of lists
        ``results[i][j]``: env i's j-th trial (:class:`TrialResult`, ``env_index`` i).
    """
    _check_count("n_trials", n_trials, 1)
    _check_count("start_trial", start_trial, 0, allow_none=True)
    options = {"trial": int(start_trial)} if start_trial is not None else None
    start = time.perf_counter()
    obs, info = env.reset(seed=seed, options=options)
    n = int(env.num_envs)
    results: list[list[TrialResult]] = [[] for _ in range(n)]
    running = np.ones(n, dtype=bool)  # in a trial the runner reports
    pending = np.zeros(n, dtype=bool)  # autoreset on the next step
    totals = np.zeros(n)
    started = np.full(n, start)
    for i in range(n):
        controller.begin_trial(int(info["trial"][i]), env_info(info, i), i)
    dof = env.single_action_space.shape[0]
    all_envs = np.arange(n)
    while running.any():
        acting = running & ~pending
        tau = np.zeros((n, dof))
        if acting.all():
            tau[:] = controller.act_batch(obs, info, all_envs)
        elif acting.any():
            idx = np.flatnonzero(acting)
            sub = info_rows(info, idx)
            tau[idx] = controller.act_batch(obs[idx], sub, idx)
        obs, reward, terminated, truncated, info = env.step(tau)
        totals += np.where(acting, np.asarray(reward, dtype=np.float64), 0.0)
        now = time.perf_counter()
        for i in np.flatnonzero(pending & running):  # reset by this step: a new trial starts
            controller.begin_trial(int(info["trial"][i]), env_info(info, i), int(i))
            totals[i] = 0.0
            started[i] = now
        done = np.asarray(terminated | truncated, dtype=bool)
        for i in np.flatnonzero(done & acting):
            _finish(controller, info, int(i), totals[i], now - started[i], results, progress)
            if len(results[i]) >= n_trials:
                running[i] = False
        pending = done
    return results


def _finish(controller, info, i: int, total: float, wall: float, results, progress) -> None:
    """End env i's trial: ``end_trial`` with its log, and its :class:`TrialResult`."""
    mask = info.get("_trial_log")
    if "trial_log" not in info or (mask is not None and not mask[i]):
        raise RuntimeError("the vector env returned no trial_log: create it with record_log=True")
    log = info["trial_log"][i]
    controller.end_trial(log, i)
    metrics = info["trial_metrics"]
    if isinstance(metrics, dict):  # Gymnasium's sync/async envs stack a dict entry key by key
        metrics = {key: np.asarray(value[i]).tolist() for key, value in metrics.items() if not key.startswith("_")}
    else:
        metrics = metrics[i]
    res = TrialResult(
        trial=int(log["trial"]),
        log=log,
        metrics=metrics,
        termination_reason=info["termination_reason"][i],
        total_reward=float(total),
        wall_time=float(wall),
        env_index=i,
    )
    results[i].append(res)
    if progress is not None:
        progress(res)
