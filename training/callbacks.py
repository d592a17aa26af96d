"""SB3 callbacks of the training script: progress bar, episode statistics, evaluation on the paper trial."""

from __future__ import annotations

import csv
import time
from pathlib import Path

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from cpmmc_gym.metrics import headline

from cpmmc_gym.runner import run_vector_trials

from .common import build_residual_controller, make_eval_vector_env

__all__ = ["TqdmCallback", "EpisodeStatsCallback", "PaperTrialEvalCallback", "TimeLimitCallback", "evaluation_score",
           "suite_score"]

#: the headline metrics an evaluation row keeps (cpmmc_gym.metrics.headline)
_HEADLINE_KEYS = ("max_load_error", "rms_load_error", "max_slewing_error", "max_cable_error", "max_cylinder_error",
                  "max_lateral_force", "max_cable_tension", "peak_power", "energy", "slack_steps")


class TimeLimitCallback(BaseCallback):
    """Stop training after ``minutes`` of wall time (a safety net on a shared machine; None: no limit)."""

    def __init__(self, minutes: float | None):
        super().__init__()
        self.limit = None if minutes is None else 60.0 * float(minutes)
        self.t0 = None
        self.stopped_early = False

    def _on_training_start(self) -> None:
        self.t0 = time.perf_counter()

    def _on_step(self) -> bool:
        if self.limit is not None and time.perf_counter() - self.t0 > self.limit:
            self.stopped_early = True
            return False
        return True


class TqdmCallback(BaseCallback):
    """A tqdm progress bar over the timesteps (SB3's own needs ``rich``, which the project does not install)."""

    def __init__(self, total: int, disable: bool = False):
        super().__init__()
        self.total = int(total)
        self.disable = disable
        self.bar = None
        self._last = 0

    def _on_training_start(self) -> None:
        from tqdm.auto import tqdm

        self.bar = tqdm(total=self.total, unit="step", dynamic_ncols=True, disable=self.disable, mininterval=2.0)
        self._last = self.num_timesteps

    def _on_step(self) -> bool:
        n = self.num_timesteps - self._last
        if n and self.bar is not None:
            self.bar.update(n)
            self._last = self.num_timesteps
        return True

    def set_postfix(self, **kw) -> None:
        if self.bar is not None:
            self.bar.set_postfix(**kw, refresh=False)

    def _on_training_end(self) -> None:
        if self.bar is not None:
            self.bar.close()


class EpisodeStatsCallback(BaseCallback):
    """Logs the training episodes' max load error, slack steps, length and return (``train/ep_*``)."""

    def __init__(self, window: int = 50):
        super().__init__()
        self.window = window
        self.buf: list[dict] = []
        self.n_episodes = 0

    def _on_step(self) -> bool:
        for info in self.locals.get("infos", []):
            ep = info.get("episode")
            if ep is not None and "max_load_error" in ep:
                self.buf.append(ep)
                self.n_episodes += 1
        self.buf = self.buf[-self.window :]
        if self.buf:
            self.logger.record("train/ep_max_load_error", float(np.mean([e["max_load_error"] for e in self.buf])))
            self.logger.record("train/ep_slack_steps", float(np.mean([e["slack_steps"] for e in self.buf])))
            self.logger.record("train/ep_len", float(np.mean([e["l"] for e in self.buf])))
            self.logger.record("train/ep_return", float(np.mean([e["r"] for e in self.buf])))
            self.logger.record("train/episodes", self.n_episodes)
        return True


def evaluation_score(rows: list[dict]) -> float:
    """Lower is better: the worst (over the evaluated loads) max load error [m] plus 0.05 m per slack step.

    Slack is a hard constraint of the task; 0.05 m per step makes one slack
    step cost more than a sizeable error improvement.
    """
    return float(max(r["max_load_error"] + 0.05 * r["slack_steps"] for r in rows))


def suite_score(rows: list[dict]) -> float:
    """Lower is better, on a task suite: the mean over its tasks of max load error [m] + 0.05 m per slack step.

    The mean (not the worst task) because a suite's tasks differ in difficulty by
    an order of magnitude and the worst one would decide alone; slack costs as in
    :func:`evaluation_score`.
    """
    return float(np.mean([r["max_load_error"] + 0.05 * r["slack_steps"] for r in rows]))


class PaperTrialEvalCallback(BaseCallback):
    """Every ``eval_freq`` timesteps, run the deterministic paper trial for each load in ``masses``.

    The policy acts through the :class:`~cpmmc_gym.controllers.ResidualController`
    of :func:`training.common.build_residual_controller`, exactly as at
    evaluation time (fresh single env, ``terminate_on_slack=False``, seed 0).
    Writes one row per evaluation and load to ``<run_dir>/evaluations.csv``,
    records ``eval/*`` in the SB3 logger, and saves the best policy (lowest
    :func:`evaluation_score`) to ``<run_dir>/best`` through ``save_fn``.

    With ``suite`` (a fixed suite: ``"validation"``, a file; never ``"test"``)
    it evaluates one trial per task of the suite instead
    (:func:`cpmmc_gym.suite_eval.run_suite`, the env built with the policy's
    observation arguments), rows with ``task_index``, and selects on
    :func:`suite_score`.
    """

    def __init__(self, run_dir, eval_freq: int, masses, config: dict, save_fn, progress: TqdmCallback | None = None,
                 verbose: int = 0, suite=None):
        super().__init__(verbose)
        if suite is not None:
            from cpmmc_gym.tasks import load_suite

            suite = load_suite(suite) if isinstance(suite, str) else suite
            if suite.name == "test":
                raise ValueError("the test suite is never used in training or model selection: select on 'validation'")
        self.suite = suite
        self.run_dir = Path(run_dir)
        self.eval_freq = int(eval_freq)
        self.masses = [float(m) for m in masses]
        self.config = config
        self.save_fn = save_fn
        self.progress = progress
        self.best_score = np.inf
        self.best_step = None
        self.history: list[dict] = []
        self._next = 0
        self._t0 = None

    def _init_callback(self) -> None:
        self.run_dir.mkdir(parents=True, exist_ok=True)
        self._csv = self.run_dir / "evaluations.csv"
        self._t0 = time.perf_counter()
        self._next = self.eval_freq

    def evaluate(self) -> list[dict]:
        """One deterministic trial per load, all loads side by side in one vector env (the vector runner)."""
        if self.suite is not None:
            return self._evaluate_suite()
        # the evaluation runs on the training plant (rigid or elastic cables)
        plant = {k: v for k, v in self.config.get("env_kwargs", {}).items() if k == "cable"}
        env = make_eval_vector_env(self.masses, plant)
        try:
            ctrl = build_residual_controller(self.model, self.config, env)
            results = run_vector_trials(env, ctrl, 1, seed=0)
        finally:
            env.close()
        rows = []
        for m, (res,) in zip(self.masses, results):
            row = {"timesteps": self.num_timesteps, "wall_time": time.perf_counter() - self._t0, "payload_mass": m}
            row.update(headline(res.metrics))
            row["total_reward"] = res.total_reward
            rows.append(row)
        return rows

    def _evaluate_suite(self) -> list[dict]:
        """One trial per task of the selection suite, the policy as evaluated later (same env arguments)."""
        from cpmmc_gym.controllers.policy import policy_env_kwargs
        from cpmmc_gym.suite_eval import run_suite

        rows = run_suite(lambda env: build_residual_controller(self.model, self.config, env), self.suite,
                         env_kwargs=policy_env_kwargs(self.config), name="policy", seed=0)
        t = time.perf_counter() - self._t0
        return [{"timesteps": self.num_timesteps, "wall_time": t, "task_index": r["task_index"],
                 "payload_mass": r["payload_mass"], **{k: r[k] for k in r if k in _HEADLINE_KEYS}} for r in rows]

    def _on_step(self) -> bool:
        if self.num_timesteps < self._next:
            return True
        self._next += self.eval_freq
        self._run()
        return True

    def _run(self) -> None:
        rows = self.evaluate()
        score = suite_score(rows) if self.suite is not None else evaluation_score(rows)
        new_file = not self._csv.exists()
        with open(self._csv, "a", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(rows[0]) + ["score"])
            if new_file:
                w.writeheader()
            for r in rows:
                w.writerow({**r, "score": score})
        self.history.extend(rows)
        worst = max(rows, key=lambda r: r["max_load_error"])
        self.logger.record("eval/max_load_error", worst["max_load_error"])
        self.logger.record("eval/slack_steps", sum(r["slack_steps"] for r in rows))
        self.logger.record("eval/score", score)
        if score < self.best_score:
            self.best_score = score
            self.best_step = self.num_timesteps
            self.save_fn(self.run_dir / "best", self.model, {"best_score": score, "best_timesteps": self.num_timesteps})
        if self.progress is not None:
            self.progress.set_postfix(err=f"{worst['max_load_error']:.3f}",
                                      slack=sum(r["slack_steps"] for r in rows), best=f"{self.best_score:.3f}")
        if self.verbose and self.suite is not None:
            errs = np.array([r["max_load_error"] for r in rows])
            print(f"[eval {self.suite.name}] t={self.num_timesteps} score={score:.4f} median={np.median(errs):.4f} m "
                  f"max={errs.max():.4f} m slack_tasks={sum(r['slack_steps'] > 0 for r in rows)}", flush=True)
        elif self.verbose:
            print(f"[eval] t={self.num_timesteps} score={score:.4f} " + " ".join(
                f"{r['payload_mass'] / 1000:.0f}t:{r['max_load_error']:.3f}m/{r['slack_steps']}sl" for r in rows),
                flush=True)

    def _on_training_end(self) -> None:
        if not self.history or self.history[-1]["timesteps"] != self.num_timesteps:
            self._run()

