"""Aggregate per-seed results: interquartile mean with 95 % stratified bootstrap CIs (``rliable``).

    python -m training.stats runs/sweep_ppo --metric max_load_error --out results/generalisation
    python -m training.stats PPO=runs/ppo_s* SAC=runs/sac_s* --baseline-csv eval.csv --baseline PD

The protocol of issue 9 (item 6): at least 5 seeds per configuration, the
interquartile mean (IQM) over runs x tasks with a 95 % stratified bootstrap
confidence interval (Agarwal et al., NeurIPS 2021), learning curves with
confidence bands, and a per-task scatter against a baseline.  The statistics
are rliable's own: :func:`rliable.metrics.aggregate_iqm` and
:func:`rliable.library.get_interval_estimates` (resampling the runs within
each task); so are the two interval plots.

Inputs
------
Each positional argument is a run directory of ``python -m
training.train_residual`` (``summary.json`` + ``evaluations.csv``), a
directory holding such run directories at any depth (a sweep of
``python -m training.sweep``), or ``LABEL=DIR`` to name the configuration.
Without a label a run belongs to the configuration named in its
``sweep_trial.json`` (written by the sweep), else to ``<algorithm>_<base>``.
A *task* is one value of ``--task-key`` (the evaluation's ``payload_mass``
by default); a run's score on a task is the metric of its final evaluation
(``--checkpoint best``: of the evaluation that selected ``best/``).

Outputs under ``--out``
-----------------------
``iqm.csv``, ``iqm.json``, ``iqm.png``
    one row per configuration: IQM, CI, runs, tasks, rank (1 = best);
``curves.csv``, ``curves.png``
    IQM and CI at every evaluation that all runs of a configuration share;
``per_task.csv``, ``per_task.png`` (with ``--baseline-csv``)
    per task, the IQM over seeds against the baseline's value.

Direction
---------
The IQM (a symmetric trimmed mean) and the percentile CI do not depend on
whether lower or higher is better; the ranking, the plots' "better" arrow
and the scatter's shaded half do.  :data:`LOWER_IS_BETTER` lists the metrics
where lower wins (every error, force, slack and the evaluation score);
``total_reward`` is the one higher-is-better metric.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

__all__ = [
    "LOWER_IS_BETTER",
    "HIGHER_IS_BETTER",
    "MIN_SEEDS",
    "FewSeedsError",
    "IntervalEstimate",
    "RunRecord",
    "lower_is_better",
    "iqm_interval_estimates",
    "load_run",
    "find_runs",
    "group_runs",
    "final_scores",
    "learning_curves",
    "load_baseline",
    "summarise",
    "main",
]

#: Metrics where lower is better (columns of ``evaluations.csv``, :func:`cpmmc_gym.metrics.headline`).
LOWER_IS_BETTER = frozenset({
    "max_load_error", "rms_load_error", "max_slewing_error", "max_cable_error", "max_cylinder_error",
    "max_lateral_force", "max_cable_tension", "peak_power", "energy", "slack_steps", "score",
})
#: Metrics where higher is better.
HIGHER_IS_BETTER = frozenset({"total_reward"})

#: Seeds per configuration below which :func:`iqm_interval_estimates` refuses a headline.
MIN_SEEDS = 5


def _require_rliable():
    try:
        from rliable import library, metrics
    except ImportError as exc:  # pragma: no cover - exercised only without the extra
        raise ImportError("training.stats needs rliable: pip install -e '.[rl]' (the 'rl' extra), "
                          f"import failed: {exc}") from exc
    return library, metrics


class FewSeedsError(ValueError):
    """A configuration has fewer than :data:`MIN_SEEDS` runs for a headline number."""


def lower_is_better(metric: str) -> bool:
    """Whether a lower ``metric`` is better; ``ValueError`` listing the known metrics otherwise."""
    if metric in LOWER_IS_BETTER:
        return True
    if metric in HIGHER_IS_BETTER:
        return False
    raise ValueError(f"metric: unknown {metric!r}; lower is better for {sorted(LOWER_IS_BETTER)}, "
                     f"higher for {sorted(HIGHER_IS_BETTER)}")


@dataclass(frozen=True)
class IntervalEstimate:
    """IQM of one configuration's ``(runs, tasks)`` scores and its stratified bootstrap CI."""

    label: str
    metric: str
    iqm: float
    ci_low: float
    ci_high: float
    n_runs: int
    n_tasks: int
    lower_is_better: bool
    few_seeds: bool = False
    rank: int = 0


def _check_scores(label: str, scores, ndim: tuple[int, ...]) -> np.ndarray:
    a = np.asarray(scores, dtype=float)
    if a.ndim not in ndim:
        raise ValueError(f"scores[{label!r}]: expected an array of shape (runs, tasks"
                         f"{', evaluations' if 3 in ndim else ''}), got shape {a.shape}")
    if a.size == 0:
        raise ValueError(f"scores[{label!r}]: empty array of shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"scores[{label!r}]: {int(np.sum(~np.isfinite(a)))} non-finite values")
    return a


def _seed_check(counts: Mapping[str, int], min_runs: int, allow_few_seeds: bool) -> set[str]:
    if min_runs < 1:
        raise ValueError(f"min_runs: must be >= 1, got {min_runs}")
    few = {k for k, n in counts.items() if n < min_runs}
    if few and not allow_few_seeds:
        listing = ", ".join(f"{k!r}: {counts[k]}" for k in sorted(few))
        raise FewSeedsError(
            f"a headline needs >= {min_runs} seeds per configuration (issue 9 protocol), got {listing}. "
            f"Seeds differ by a factor of 2 on this task; with fewer runs the 25 % trimmed mean barely trims "
            f"and the bootstrap resamples a handful of values, so the CI is too narrow to trust. "
            f"Pass allow_few_seeds=True (--allow-few-seeds) for a smoke test; the output is marked few_seeds.")
    return few


def _bootstrap(score_dict: Mapping[str, np.ndarray], reps: int, confidence: float, seed: int | None):
    """rliable's IQM and stratified bootstrap CI of every ``(runs, tasks, T)`` array, per last index.

    rliable's :class:`~rliable.library.StratifiedBootstrap` draws its indices
    from NumPy's *global* generator (its ``random_state`` is not used for
    them), so the global state is seeded here and restored afterwards.
    """
    library, metrics = _require_rliable()
    if reps < 1:
        raise ValueError(f"reps: must be >= 1, got {reps}")
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence: must be in (0, 1), got {confidence}")

    def iqm_per_evaluation(scores: np.ndarray) -> np.ndarray:
        return np.array([metrics.aggregate_iqm(scores[..., t]) for t in range(scores.shape[-1])])

    state = np.random.get_state()
    try:
        if seed is not None:
            np.random.seed(seed)
        return library.get_interval_estimates(dict(score_dict), iqm_per_evaluation, reps=reps,
                                              confidence_interval_size=confidence)
    finally:
        np.random.set_state(state)


def iqm_interval_estimates(scores: Mapping[str, np.ndarray], metric: str = "max_load_error", reps: int = 50_000,
                           confidence: float = 0.95, seed: int | None = 0, min_runs: int = MIN_SEEDS,
                           allow_few_seeds: bool = False) -> dict[str, IntervalEstimate]:
    """IQM over runs x tasks and its stratified bootstrap CI, for each configuration.

    Parameters
    ----------
    scores : mapping of str to array of shape (runs, tasks)
        One configuration's scores: ``scores[label][n, m]`` is run ``n``
        (seed) on task ``m``.  Configurations may differ in their number of
        runs and tasks.
    metric : str
        The metric's name, for its direction (:func:`lower_is_better`).
    reps : int
        Bootstrap replications (rliable's default, 50 000).
    confidence : float
        Coverage of the interval, in (0, 1).
    seed : int or None
        Seed of the bootstrap (None: NumPy's current global state).
    min_runs : int
        Fewest runs per configuration for a headline (:data:`MIN_SEEDS`).
    allow_few_seeds : bool
        Accept fewer runs (a smoke test); such estimates have ``few_seeds``.

    Returns
    -------
    dict of str to IntervalEstimate
        In the order of ``scores``, with ``rank`` 1 for the best IQM in the
        metric's direction.

    Raises
    ------
    FewSeedsError
        A configuration has fewer than ``min_runs`` runs and not ``allow_few_seeds``.
    ValueError
        An empty, non-finite or wrongly shaped array, or an unknown metric.
    """
    low_better = lower_is_better(metric)
    if not scores:
        raise ValueError("scores: no configuration given")
    arrays = {k: _check_scores(k, v, (2,)) for k, v in scores.items()}
    few = _seed_check({k: a.shape[0] for k, a in arrays.items()}, min_runs, allow_few_seeds)
    points, intervals = _bootstrap({k: a[..., None] for k, a in arrays.items()}, reps, confidence, seed)
    order = sorted(arrays, key=lambda k: points[k][0] if low_better else -points[k][0])
    return {k: IntervalEstimate(label=k, metric=metric, iqm=float(points[k][0]), ci_low=float(intervals[k][0, 0]),
                                ci_high=float(intervals[k][1, 0]), n_runs=a.shape[0], n_tasks=a.shape[1],
                                lower_is_better=low_better, few_seeds=k in few, rank=order.index(k) + 1)
            for k, a in arrays.items()}


# ------------------------------------------------------------------ runs
@dataclass
class RunRecord:
    """One training run: its configuration label, seed and evaluation rows (``evaluations.csv``)."""

    run_dir: Path
    label: str
    seed: int
    rows: list[dict] = field(repr=False)
    best_timesteps: int | None = None


def _read_csv(path: Path) -> list[dict]:
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    out = []
    for r in rows:
        parsed = {}
        for k, v in r.items():
            try:
                parsed[k] = float(v)
            except (TypeError, ValueError):
                parsed[k] = v
        out.append(parsed)
    return out


def load_run(run_dir: str | Path, label: str | None = None) -> RunRecord:
    """Read a run directory of ``training.train_residual`` (``summary.json``, ``evaluations.csv``).

    ``label``: the configuration it belongs to; default its
    ``sweep_trial.json``'s ``configuration``, else ``<algorithm>_<base>``.
    """
    run_dir = Path(run_dir)
    for name in ("summary.json", "evaluations.csv"):
        if not (run_dir / name).is_file():
            raise FileNotFoundError(f"run directory {str(run_dir)!r} has no {name} (not a finished training run)")
    summary = json.loads((run_dir / "summary.json").read_text())
    trial_file = run_dir / "sweep_trial.json"
    trial = json.loads(trial_file.read_text()) if trial_file.is_file() else {}
    if label is None:
        label = trial.get("configuration") or f"{summary.get('algorithm')}_{summary.get('base')}"
    rows = _read_csv(run_dir / "evaluations.csv")
    if not rows:
        raise ValueError(f"{run_dir / 'evaluations.csv'}: no evaluation rows")
    return RunRecord(run_dir, str(label), int(trial.get("seed", summary.get("seed", 0))), rows,
                     summary.get("best_timesteps"))


def find_runs(path: str | Path, label: str | None = None) -> list[RunRecord]:
    """The run at ``path``, or every run directory (holding ``summary.json``) below it, sorted by path."""
    path = Path(path)
    if (path / "summary.json").is_file():
        return [load_run(path, label)]
    if not path.is_dir():
        raise FileNotFoundError(f"no such run or sweep directory: {str(path)!r}")
    dirs = sorted(p.parent for p in path.rglob("summary.json"))
    if not dirs:
        raise FileNotFoundError(f"{str(path)!r} holds no run directory (no summary.json below it)")
    return [load_run(d, label) for d in dirs]


def group_runs(runs: Sequence[RunRecord]) -> dict[str, list[RunRecord]]:
    """Runs by configuration label (order of first appearance), each list sorted by seed; no seed twice."""
    groups: dict[str, list[RunRecord]] = {}
    for r in runs:
        groups.setdefault(r.label, []).append(r)
    for label, rs in groups.items():
        rs.sort(key=lambda r: r.seed)
        seeds = [r.seed for r in rs]
        dup = sorted({s for s in seeds if seeds.count(s) > 1})
        if dup:
            dirs = [str(r.run_dir) for r in rs if r.seed in dup]
            raise ValueError(f"configuration {label!r}: seed(s) {dup} appear in several runs {dirs}; "
                             "label them apart (LABEL=DIR)")
    return groups


def _task_values(rows: list[dict], task_key: str, metric: str, where: str) -> dict:
    out = {}
    for r in rows:
        if task_key not in r:
            raise ValueError(f"{where}: no column {task_key!r} (task_key); columns {sorted(r)}")
        if metric not in r or not isinstance(r[metric], float):
            raise ValueError(f"{where}: no numeric column {metric!r} (metric); columns {sorted(r)}")
        out[r[task_key]] = r[metric]
    return out


def _matrix(per_run: list[dict], runs: list[RunRecord], label: str) -> tuple[np.ndarray, list]:
    tasks = sorted(set().union(*per_run), key=lambda t: (isinstance(t, str), t))
    for run, vals in zip(runs, per_run):
        missing = [t for t in tasks if t not in vals]
        if missing:
            raise ValueError(f"configuration {label!r}: run {str(run.run_dir)!r} lacks task(s) {missing}")
    return np.array([[vals[t] for t in tasks] for vals in per_run]), tasks


def final_scores(runs: list[RunRecord], metric: str = "max_load_error", task_key: str = "payload_mass",
                 checkpoint: str = "final") -> tuple[np.ndarray, list]:
    """A ``(runs, tasks)`` array of ``metric`` at each run's final (or ``best``) evaluation, and the tasks."""
    if checkpoint not in ("final", "best"):
        raise ValueError(f"checkpoint: must be 'final' or 'best', got {checkpoint!r}")
    per_run = []
    for r in runs:
        at = max(row["timesteps"] for row in r.rows) if checkpoint == "final" else r.best_timesteps
        if at is None:
            raise ValueError(f"run {str(r.run_dir)!r}: summary.json has no best_timesteps (checkpoint='best')")
        rows = [row for row in r.rows if row["timesteps"] == at]
        per_run.append(_task_values(rows, task_key, metric, str(r.run_dir / "evaluations.csv")))
    return _matrix(per_run, runs, runs[0].label if runs else "?")


def learning_curves(groups: Mapping[str, list[RunRecord]], metric: str = "max_load_error",
                    task_key: str = "payload_mass", reps: int = 2000, confidence: float = 0.95,
                    seed: int | None = 0) -> dict[str, dict[str, np.ndarray]]:
    """IQM over runs x tasks and its CI band at every evaluation shared by all runs of a configuration.

    Returns ``{label: {"timesteps", "iqm", "ci_low", "ci_high"}}`` (1-D arrays).
    A configuration whose runs share no evaluation timestep is an error.
    """
    lower_is_better(metric)
    arrays, steps = {}, {}
    for label, runs in groups.items():
        common = sorted(set.intersection(*({row["timesteps"] for row in r.rows} for r in runs)))
        if not common:
            raise ValueError(f"configuration {label!r}: its runs share no evaluation timestep")
        per_t = []
        for t in common:
            per_run = [_task_values([row for row in r.rows if row["timesteps"] == t], task_key, metric,
                                    str(r.run_dir / "evaluations.csv")) for r in runs]
            per_t.append(_matrix(per_run, runs, label)[0])
        arrays[label] = _check_scores(label, np.stack(per_t, axis=-1), (3,))
        steps[label] = np.array(common)
    points, intervals = _bootstrap(arrays, reps, confidence, seed)
    return {k: {"timesteps": steps[k], "iqm": points[k], "ci_low": intervals[k][0], "ci_high": intervals[k][1]}
            for k in arrays}


def load_baseline(path: str | Path, name: str | None, metric: str = "max_load_error",
                  task_key: str = "payload_mass") -> dict:
    """A baseline's ``{task: metric}`` from a CSV (e.g. ``training.evaluate``'s), rows of ``controller == name``.

    ``name`` None: the file must hold a single controller (or no
    ``controller`` column).
    """
    rows = _read_csv(Path(path))
    if "controller" in (rows[0] if rows else {}):
        names = sorted({r["controller"] for r in rows}, key=str)
        if name is None and len(names) > 1:
            raise ValueError(f"baseline: {str(path)!r} holds several controllers {names}; name one (--baseline)")
        if name is not None:
            rows = [r for r in rows if r["controller"] == name]
            if not rows:
                raise ValueError(f"baseline: no controller {name!r} in {str(path)!r}; known: {names}")
    if not rows:
        raise ValueError(f"baseline: {str(path)!r} has no rows")
    return _task_values(rows, task_key, metric, str(path))


# --------------------------------------------------------------- output
def _plots(estimates: dict[str, IntervalEstimate], curves, per_task, metric: str, out: Path,
           baseline_name: str | None) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from rliable import plot_utils

    arrow = "lower is better" if lower_is_better(metric) else "higher is better"
    labels = sorted(estimates, key=lambda k: estimates[k].rank)
    written = []
    fig, _ = plot_utils.plot_interval_estimates(
        {k: np.array([estimates[k].iqm]) for k in labels},
        {k: np.array([[estimates[k].ci_low], [estimates[k].ci_high]]) for k in labels},
        metric_names=[f"IQM {metric}"], algorithms=labels, xlabel=f"{metric} ({arrow}); 95 % stratified bootstrap CI",
        subfigure_width=6.0, row_height=0.6, xlabel_y_coordinate=-0.6 / (0.6 * len(labels)))
    fig.savefig(out / "iqm.png", dpi=120, bbox_inches="tight")
    plt.close(fig)
    written.append(out / "iqm.png")
    if curves:
        fig, ax = plt.subplots(figsize=(7, 4.5))
        # rliable's curve plot takes one x array for all methods; configurations may be evaluated at other steps.
        import seaborn as sns

        colors = dict(zip(curves, sns.color_palette("colorblind", n_colors=len(curves))))
        for k, c in curves.items():
            plot_utils.plot_sample_efficiency_curve(
                c["timesteps"], {k: c["iqm"]}, {k: (c["ci_low"], c["ci_high"])}, algorithms=[k], colors=colors, ax=ax,
                xlabel="timesteps", ylabel=f"IQM {metric} ({arrow})", labelsize="large", ticklabelsize="medium")
        ax.legend(fontsize="small")
        fig.savefig(out / "curves.png", dpi=120, bbox_inches="tight")
        plt.close(fig)
        written.append(out / "curves.png")
    if per_task:
        fig, ax = plt.subplots(figsize=(5.5, 5))
        allv = []
        for k, rows in per_task.items():
            x = np.array([r["baseline"] for r in rows])
            y = np.array([r["iqm"] for r in rows])
            yerr = np.array([[r["iqm"] - r["min"] for r in rows], [r["max"] - r["iqm"] for r in rows]])
            ax.errorbar(x, y, yerr=yerr, fmt="o", capsize=3, label=f"{k} (IQM over seeds, bar: min-max)")
            allv += list(x) + [r["min"] for r in rows] + [r["max"] for r in rows]
        lo, hi = min(allv), max(allv)
        pad = 0.05 * (hi - lo or abs(hi) or 1.0)
        lim = (lo - pad, hi + pad)
        ax.plot(lim, lim, "k--", lw=1, label="equal to the baseline")
        better = ax.fill_between(lim, lim, lim[0] if lower_is_better(metric) else lim[1], color="g", alpha=0.08)
        better.set_label("better than the baseline")
        ax.set_xlim(lim)
        ax.set_ylim(lim)
        ax.set_xlabel(f"{baseline_name or 'baseline'} {metric}")
        ax.set_ylabel(f"{metric} ({arrow})")
        ax.set_title("per task")
        ax.legend(fontsize="small")
        fig.savefig(out / "per_task.png", dpi=120, bbox_inches="tight")
        plt.close(fig)
        written.append(out / "per_task.png")
    return written


def summarise(groups: Mapping[str, list[RunRecord]], out: str | Path, metric: str = "max_load_error",
              task_key: str = "payload_mass", checkpoint: str = "final", reps: int = 50_000,
              curve_reps: int = 2000, confidence: float = 0.95, seed: int | None = 0, min_runs: int = MIN_SEEDS,
              allow_few_seeds: bool = False, baseline: Mapping | None = None, baseline_name: str | None = None,
              plots: bool = True) -> dict:
    """The rliable table of ``groups`` (label -> runs), its learning curves and per-task comparison, written to ``out``.

    Writes the files listed in the module docstring and returns the JSON
    document (``estimates``: one dict per configuration, by rank;
    ``curves``; ``per_task``; ``scores``: each configuration's
    ``(runs, tasks)`` matrix with its seeds and tasks).  ``baseline``: the
    baseline's ``{task: value}`` (:func:`load_baseline`).
    """
    if not groups:
        raise ValueError("groups: no run given")
    out = Path(out)
    scores, tasks = {}, {}
    for label, runs in groups.items():
        scores[label], tasks[label] = final_scores(runs, metric, task_key, checkpoint)
    estimates = iqm_interval_estimates(scores, metric, reps, confidence, seed, min_runs, allow_few_seeds)
    curves = learning_curves(groups, metric, task_key, curve_reps, confidence, seed)
    _, metrics = _require_rliable()
    per_task = {}
    if baseline is not None:
        for label in groups:
            missing = [t for t in tasks[label] if t not in baseline]
            if missing:
                raise ValueError(f"baseline: no value for task(s) {missing} of configuration {label!r}")
            per_task[label] = [
                {"configuration": label, "task": t, "baseline": float(baseline[t]),
                 "iqm": float(metrics.aggregate_iqm(scores[label][:, j])), "min": float(scores[label][:, j].min()),
                 "max": float(scores[label][:, j].max()), "n_runs": int(scores[label].shape[0])}
                for j, t in enumerate(tasks[label])]
            for r in per_task[label]:
                r["ratio"] = r["iqm"] / r["baseline"] if r["baseline"] else math.nan
    out.mkdir(parents=True, exist_ok=True)
    ranked = sorted(estimates.values(), key=lambda e: e.rank)
    table = []
    for e in ranked:
        row = asdict(e)
        row.update(seeds=[r.seed for r in groups[e.label]], tasks=tasks[e.label], task_key=task_key,
                   checkpoint=checkpoint, confidence=confidence, reps=reps)
        table.append(row)
    with open(out / "iqm.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(table[0]))
        w.writeheader()
        for row in table:
            w.writerow({k: (" ".join(map(str, v)) if isinstance(v, list) else v) for k, v in row.items()})
    with open(out / "curves.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["configuration", "timesteps", "iqm", "ci_low", "ci_high", "n_runs"])
        for k, c in curves.items():
            for i, t in enumerate(c["timesteps"]):
                w.writerow([k, int(t), c["iqm"][i], c["ci_low"][i], c["ci_high"][i], len(groups[k])])
    if per_task:
        with open(out / "per_task.csv", "w", newline="") as f:
            fields = list(next(iter(per_task.values()))[0])
            w = csv.DictWriter(f, fieldnames=fields)
            w.writeheader()
            for rows in per_task.values():
                w.writerows(rows)
    doc = {
        "metric": metric,
        "lower_is_better": lower_is_better(metric),
        "estimates": table,
        "curves": {k: {kk: np.asarray(v).tolist() for kk, v in c.items()} for k, c in curves.items()},
        "per_task": per_task,
        "baseline": baseline_name,
        "scores": {k: {"seeds": [r.seed for r in groups[k]], "run_dirs": [str(r.run_dir) for r in groups[k]],
                       "tasks": tasks[k], "values": scores[k].tolist()} for k in groups},
    }
    (out / "iqm.json").write_text(json.dumps(doc, indent=2, default=float))
    if plots:
        _plots(estimates, curves, per_task, metric, out, baseline_name)
    return doc


def format_table(doc: dict) -> str:
    """The ``estimates`` of :func:`summarise` as a markdown table (IQM [CI])."""
    lines = [f"| rank | configuration | IQM {doc['metric']} [95 % CI] | runs | tasks |", "|---|---|---|---|---|"]
    for e in doc["estimates"]:
        flag = " (few seeds)" if e["few_seeds"] else ""
        lines.append(f"| {e['rank']} | {e['label']} | {e['iqm']:.4g} [{e['ci_low']:.4g}, {e['ci_high']:.4g}]{flag} "
                     f"| {e['n_runs']} | {e['n_tasks']} |")
    return "\n".join(lines)


# ------------------------------------------------------------------ CLI
def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m training.stats", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("runs", nargs="+", metavar="[LABEL=]DIR", help="run directories or directories holding runs")
    p.add_argument("--metric", default="max_load_error",
                   help=f"column of evaluations.csv ({', '.join(sorted(LOWER_IS_BETTER | HIGHER_IS_BETTER))})")
    p.add_argument("--task-key", default="payload_mass", help="column that names a task")
    p.add_argument("--checkpoint", choices=("final", "best"), default="final",
                   help="score each run at its final evaluation or at the one that selected best/")
    p.add_argument("--reps", type=int, default=50_000, help="bootstrap replications of the table (>= 1)")
    p.add_argument("--curve-reps", type=int, default=2000, help="bootstrap replications per curve point (>= 1)")
    p.add_argument("--confidence", type=float, default=0.95, help="CI coverage in (0, 1)")
    p.add_argument("--seed", type=int, default=0, help="bootstrap seed")
    p.add_argument("--min-seeds", type=int, default=MIN_SEEDS, help="fewest seeds per configuration (>= 1)")
    p.add_argument("--allow-few-seeds", action="store_true",
                   help="accept fewer than --min-seeds seeds (a smoke test, not a headline)")
    p.add_argument("--baseline-csv", default=None, help="per-task results of a baseline (e.g. training.evaluate's CSV)")
    p.add_argument("--baseline", default=None, help="controller name of the baseline's rows in --baseline-csv")
    p.add_argument("--out", default="results/generalisation", help="output directory")
    p.add_argument("--no-plots", action="store_true")
    return p


def main(argv: Sequence[str] | None = None) -> dict:
    p = build_parser()
    args = p.parse_args(argv)
    if args.baseline is not None and args.baseline_csv is None:
        p.error("argument --baseline: needs --baseline-csv")
    try:
        lower_is_better(args.metric)
        runs = []
        for spec in args.runs:
            label, sep, path = spec.partition("=")
            runs += find_runs(path, label) if sep else find_runs(spec)
        groups = group_runs(runs)
        baseline = None
        if args.baseline_csv is not None:
            baseline = load_baseline(args.baseline_csv, args.baseline, args.metric, args.task_key)
        doc = summarise(groups, args.out, args.metric, args.task_key, args.checkpoint, args.reps, args.curve_reps,
                        args.confidence, args.seed, args.min_seeds, args.allow_few_seeds, baseline, args.baseline,
                        plots=not args.no_plots)
    except (ValueError, FileNotFoundError) as exc:
        p.error(str(exc))
    print(format_table(doc))
    print(f"wrote {args.out}/iqm.csv, iqm.json, curves.csv" + ("" if args.no_plots else ", *.png"))
    return doc


if __name__ == "__main__":
    main()
