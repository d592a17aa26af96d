"""Generalisation table: PD, computed torque, the robust ILC and residual policies (over seeds) on a fixed suite.

    python -m baselines.generalisation --suite test \
        --policies "SAC+PD=runs/sac_pd_s0/best,runs/sac_pd_s1/best,..." "SAC+CT=runs/sac_ct_s0/best,..." \
        --ilc-trials 1 3 6 --out results/generalisation

Controllers (every one on every task of ``--suite``, through
:func:`cpmmc_gym.suite_eval.run_suite`):

* ``PD`` (spec ``pd``) and ``CT`` (``ct``, computed torque), zero-shot;
* ``ILC trial j`` for each ``j`` of ``--ilc-trials``: one ILC run of
  ``max(j) + 1`` trials, the ILC re-learning each task from scratch (trial 0
  is its PD trial);
* for each ``LABEL=DIR1,DIR2,...`` of ``--policies``: every directory is one
  seed (run) of that configuration, evaluated zero-shot with the env
  arguments it was trained with (``reference_preview``, ``cable`` of its
  ``policy.json``).

Statistics (issue 9 protocol, :mod:`training.stats`): per policy label the
IQM [95 % stratified bootstrap CI] of the max load error over seeds x tasks,
and the IQM over seeds of the per-seed median over tasks.  With fewer than
:data:`training.stats.MIN_SEEDS` (5) seeds the tables say "fewer than 5
seeds" and give the per-seed values only, with no IQM and no pass/fail.

Target ratios (issue 9)
-----------------------
For every seed, per task ``t`` the ratio of the policy's value to the
baseline's on the same task, then aggregated over tasks.  "The median task"
is the **median over tasks of the per-task ratios** (not the ratio of the
medians).  Each target is then judged on the IQM over seeds of the per-seed
values (the per-seed values and how many seeds pass are reported too):

* ``vs_ct``: median_t [err / CT err] <= 0.5 (best residual vs CT);
* ``vs_pd_median``: median_t [err / PD err] <= 0.2;
* ``vs_pd_max``: max_t [err / PD err] <= 0.5;
* ``new_slack``: slack steps summed over the tasks where PD has none == 0;
* ``force_vs_pd``: median_t [max lateral force / PD's] <= 1;
* ``vs_ilc1``: median_t [err / ILC trial-1 err] < 1 (strictly).

``err`` is the max load error.  Outputs under ``--out``:
``<suite>_per_task.csv`` (every row), ``<suite>_summary.json`` and ``.md``,
and, with matplotlib (the ``plots`` extra), ``<suite>_scatter_<label>.png``
(per task, IQM over seeds vs PD and vs CT, log-log, with the 1x, 0.5x and
0.2x lines) and ``<suite>_intervals.png``.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import re
import sys
import time
from pathlib import Path

import numpy as np

__all__ = ["TARGETS", "suite_argument", "parse_policies", "run_generalisation",
           "target_ratios", "summarise", "markdown", "write_outputs", "plot_outputs", "main"]

#: (key, description, comparison, threshold) of the issue-9 target ratios
TARGETS = (
    ("vs_ct", "median task [policy err / CT err]", "<=", 0.5),
    ("vs_pd_median", "median task [policy err / PD err]", "<=", 0.2),
    ("vs_pd_max", "max over tasks [policy err / PD err]", "<=", 0.5),
    ("new_slack", "slack steps on tasks where PD has none", "<=", 0.0),
    ("force_vs_pd", "median task [policy lateral force / PD's]", "<=", 1.0),
    ("vs_ilc1", "median task [policy err / ILC trial-1 err]", "<", 1.0),
)
FEW_SEEDS = "fewer than 5 seeds"

PER_TASK_COLUMNS = ["controller", "seed", "policy_dir", "task_index", "trial", "max_load_error", "rms_load_error",
                    "max_slewing_error", "max_cable_error", "max_lateral_force", "max_cable_tension", "peak_power",
                    "energy", "slack_steps", "termination_reason", "family", "duration", "payload_mass",
                    "payload_mass_ratio", "boom_mass_ratio", "turret_inertia_ratio", "winch_lag",
                    "amplitude_scale"]


# ------------------------------------------------------------------ inputs
def suite_argument(text: str):
    """argparse ``type=`` of ``--suite``: a fixed :class:`~cpmmc_gym.tasks.TaskSuite` (name or ``.json`` file).

    An unknown name errors listing the known suites; ``train`` is refused (a distribution).
    """
    from cpmmc_gym.tasks import load_suite

    try:
        suite = load_suite(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    if not suite.is_fixed:
        raise argparse.ArgumentTypeError(f"{text} is a distribution; evaluate on a fixed suite "
                                         "('validation', 'test', 'paper' or a .json file)")
    return suite


def parse_policies(specs) -> dict[str, list[str]]:
    """``["SAC=a,b", "c"]`` -> ``{"SAC": ["a", "b"], "c": ["c"]}`` (a label's seeds; repeated labels add seeds)."""
    out: dict[str, list[str]] = {}
    for spec in specs or []:
        label, eq, dirs = spec.partition("=")
        if not eq:
            label, dirs = spec, spec
        paths = [d for d in dirs.split(",") if d]
        if not label or not paths:
            raise ValueError(f"--policies: expected LABEL=DIR1,DIR2,..., got {spec!r}")
        out.setdefault(label, []).extend(paths)
    return out


# ------------------------------------------------------------------ running
def run_generalisation(suite, policies: dict[str, list[str]] | None = None, ilc_trials=(1, 3, 6), seed: int = 0,
                       progress=print) -> list[dict]:
    """Every row (controller, seed, task, trial) of PD, CT, the ILC trials and each policy seed on ``suite``."""
    from cpmmc_gym.suite_eval import run_suite

    rows: list[dict] = []

    def add(new, seed_value="", policy_dir=""):
        for r in new:
            r["seed"] = seed_value
            r["policy_dir"] = policy_dir
        rows.extend(new)

    for label, spec in (("PD", "pd"), ("CT", "ct")):
        t0 = time.perf_counter()
        add(run_suite(spec, suite, trials=1, name=label, seed=seed))
        progress(f"{label}: {time.perf_counter() - t0:.1f} s")
    if ilc_trials:
        js = sorted({int(j) for j in ilc_trials})
        t0 = time.perf_counter()
        ilc = run_suite("ilc", suite, trials=max(js) + 1, seed=seed, trial_filter=set(js))
        for r in ilc:
            r["controller"] = f"ILC trial {r['trial']}"
        add(ilc)
        progress(f"ILC ({max(js) + 1} trials): {time.perf_counter() - t0:.1f} s")
    for label, dirs in (policies or {}).items():
        for k, d in enumerate(dirs):
            t0 = time.perf_counter()
            cfg_file = Path(d) / "policy.json"
            cfg = json.loads(cfg_file.read_text()) if cfg_file.exists() else {}
            s = cfg.get("seed", k)
            s = k if s is None else s
            add(run_suite(f"policy:{d}", suite, trials=1, name=label, seed=seed),
                seed_value=s, policy_dir=str(d))
            progress(f"{label} seed {s} ({d}): {time.perf_counter() - t0:.1f} s")
    return rows


# --------------------------------------------------------------- statistics
def _per_task(rows, controller, metric, policy_dir=None) -> np.ndarray:
    best: dict[int, tuple[int, float]] = {}
    for r in rows:
        if r["controller"] != controller or (policy_dir is not None and r["policy_dir"] != policy_dir):
            continue
        i = r["task_index"]
        if i not in best or r["trial"] > best[i][0]:
            best[i] = (r["trial"], float(r[metric]))
    return np.array([best[i][1] for i in sorted(best)])


def _iqm(values) -> float:
    """rliable's IQM (the 25 % trimmed mean) of all values."""
    from scipy.stats import trim_mean

    return float(trim_mean(np.asarray(values, dtype=float), 0.25, axis=None))


def _ratio(num, den) -> np.ndarray:
    num, den = np.asarray(num, float), np.asarray(den, float)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(den > 0, num / np.where(den > 0, den, 1.0), np.where(num > 0, np.inf, 1.0))


def _passes(value: float, op: str, threshold: float) -> bool:
    return bool(value <= threshold) if op == "<=" else bool(value < threshold)


def target_ratios(err, pd_err, ct_err=None, ilc1_err=None, force=None, pd_force=None, slack=None, pd_slack=None,
                  reps: int = 50_000, min_seeds: int = 5) -> dict:
    """The issue-9 target ratios of one policy configuration (module docstring).

    Parameters
    ----------
    err, force, slack : arrays of shape (seeds, tasks)
        The policy's max load error, max lateral force and slack steps per seed and task.
    pd_err, ct_err, ilc1_err, pd_force, pd_slack : arrays of shape (tasks,)
        The baselines on the same tasks (None: that target is skipped).

    Returns
    -------
    dict of key -> {description, op, threshold, per_seed, seeds_passing, iqm, ci, pass}
        ``iqm``, ``ci`` and ``pass`` are None with fewer than ``min_seeds`` seeds.
    """
    err = np.atleast_2d(np.asarray(err, float))
    n_seeds = err.shape[0]
    per_seed: dict[str, np.ndarray] = {}
    if ct_err is not None:
        per_seed["vs_ct"] = np.median(_ratio(err, ct_err), axis=1)
    per_seed["vs_pd_median"] = np.median(_ratio(err, pd_err), axis=1)
    per_seed["vs_pd_max"] = np.max(_ratio(err, pd_err), axis=1)
    if slack is not None and pd_slack is not None:
        free = np.asarray(pd_slack, float) == 0
        per_seed["new_slack"] = np.atleast_2d(np.asarray(slack, float))[:, free].sum(axis=1)
    if force is not None and pd_force is not None:
        per_seed["force_vs_pd"] = np.median(_ratio(np.atleast_2d(force), pd_force), axis=1)
    if ilc1_err is not None:
        per_seed["vs_ilc1"] = np.median(_ratio(err, ilc1_err), axis=1)
    enough = n_seeds >= min_seeds
    estimates = {}
    if enough:
        finite = {k: v for k, v in per_seed.items() if np.all(np.isfinite(v))}
        if finite:
            from training.stats import iqm_interval_estimates

            # one bootstrap for all targets (the metric only sets the ranking's direction, unused here)
            estimates = iqm_interval_estimates({k: v[:, None] for k, v in finite.items()}, "max_load_error",
                                               reps=reps, min_runs=min_seeds)
    out = {}
    for key, desc, op, thr in TARGETS:
        if key not in per_seed:
            continue
        v = per_seed[key]
        entry = {"description": desc, "op": op, "threshold": thr, "per_seed": [float(x) for x in v],
                 "seeds_passing": int(sum(_passes(x, op, thr) for x in v)), "n_seeds": n_seeds,
                 "iqm": None, "ci": None, "pass": None}
        if enough:
            iqm = estimates[key].iqm if key in estimates else _iqm(v)
            entry["iqm"] = iqm
            entry["ci"] = [estimates[key].ci_low, estimates[key].ci_high] if key in estimates else None
            entry["pass"] = _passes(iqm, op, thr)
        else:
            entry["note"] = FEW_SEEDS
        out[key] = entry
    return out


def summarise(rows: list[dict], policies: dict[str, list[str]] | None = None, ilc_trials=(1, 3, 6),
              reps: int = 50_000, min_seeds: int = 5) -> dict:
    """Per controller: medians over tasks; per policy label: IQM [CI] over seeds x tasks and the target ratios."""
    baselines = ["PD", "CT"] + [f"ILC trial {j}" for j in sorted({int(j) for j in ilc_trials or ()})]
    out: dict = {"controllers": {}, "policies": {}}
    for name in baselines:
        err = _per_task(rows, name, "max_load_error")
        if err.size == 0:
            continue
        out["controllers"][name] = {
            "median_max_load_error": float(np.median(err)),
            "median_max_lateral_force": float(np.median(_per_task(rows, name, "max_lateral_force"))),
            "slack_tasks": int(np.sum(_per_task(rows, name, "slack_steps") > 0)),
            "n_tasks": int(err.size),
        }
    pd_err = _per_task(rows, "PD", "max_load_error")
    ct_err = _per_task(rows, "CT", "max_load_error")
    ilc1 = _per_task(rows, "ILC trial 1", "max_load_error")
    pd_force = _per_task(rows, "PD", "max_lateral_force")
    pd_slack = _per_task(rows, "PD", "slack_steps")
    for label, dirs in (policies or {}).items():
        err = np.array([_per_task(rows, label, "max_load_error", str(d)) for d in dirs])
        force = np.array([_per_task(rows, label, "max_lateral_force", str(d)) for d in dirs])
        slack = np.array([_per_task(rows, label, "slack_steps", str(d)) for d in dirs])
        per_seed_median = np.median(err, axis=1)
        entry = {
            "n_seeds": len(dirs), "n_tasks": int(err.shape[1]), "policy_dirs": [str(d) for d in dirs],
            "per_seed_median_max_load_error": [float(x) for x in per_seed_median],
            "per_seed_median_max_lateral_force": [float(x) for x in np.median(force, axis=1)],
            "per_seed_slack_tasks": [int(x) for x in np.sum(slack > 0, axis=1)],
            "per_task_iqm_max_load_error": [_iqm(err[:, t]) for t in range(err.shape[1])],
            "iqm_max_load_error": None, "ci_max_load_error": None,
            "iqm_median_max_load_error": None, "ci_median_max_load_error": None,
        }
        if len(dirs) >= min_seeds:
            from training.stats import iqm_interval_estimates

            e = iqm_interval_estimates({label: err}, "max_load_error", reps=reps, min_runs=min_seeds)[label]
            m = iqm_interval_estimates({label: per_seed_median[:, None]}, "max_load_error", reps=reps,
                                       min_runs=min_seeds)[label]
            entry.update(iqm_max_load_error=e.iqm, ci_max_load_error=[e.ci_low, e.ci_high],
                         iqm_median_max_load_error=m.iqm, ci_median_max_load_error=[m.ci_low, m.ci_high])
        else:
            entry["note"] = FEW_SEEDS
        entry["targets"] = target_ratios(err, pd_err, ct_err if ct_err.size else None, ilc1 if ilc1.size else None,
                                         force, pd_force, slack, pd_slack, reps=reps, min_seeds=min_seeds)
        out["policies"][label] = entry
    return out


# ------------------------------------------------------------------ outputs
def _fmt(x, digits=4) -> str:
    if x is None:
        return "-"
    if isinstance(x, float) and not math.isfinite(x):
        return str(x)
    return f"{x:.{digits}g}"


def markdown(summary: dict, suite_name: str = "") -> str:
    """The ``.md`` tables: baselines, policies (IQM [CI] or per-seed medians) and the target ratios."""
    lines = [f"# Generalisation on the `{suite_name}` suite" if suite_name else "# Generalisation", "",
             "| controller | tasks | median max load error [m] | median max lateral force [N] | slack tasks |",
             "|---|---|---|---|---|"]
    for name, c in summary["controllers"].items():
        lines.append(f"| {name} | {c['n_tasks']} | {c['median_max_load_error']:.4f} | "
                     f"{c['median_max_lateral_force']:.0f} | {c['slack_tasks']} |")
    if summary["policies"]:
        lines += ["", "| policy | seeds | IQM max load error [m] [95 % CI] (seeds x tasks) | "
                  "IQM over seeds of the per-seed median [m] [95 % CI] | per-seed medians [m] | slack tasks per seed |",
                  "|---|---|---|---|---|---|"]
        for label, p in summary["policies"].items():
            seeds = ", ".join(f"{x:.4f}" for x in p["per_seed_median_max_load_error"])
            if p["iqm_max_load_error"] is None:
                iqm = med = FEW_SEEDS
            else:
                iqm = f"{p['iqm_max_load_error']:.4f} [{p['ci_max_load_error'][0]:.4f}, {p['ci_max_load_error'][1]:.4f}]"
                c = p["ci_median_max_load_error"]
                med = f"{p['iqm_median_max_load_error']:.4f} [{c[0]:.4f}, {c[1]:.4f}]"
            lines.append(f"| {label} | {p['n_seeds']} | {iqm} | {med} | {seeds} | "
                         f"{', '.join(str(x) for x in p['per_seed_slack_tasks'])} |")
        lines += ["", "Target ratios (issue 9); median task = median over tasks of the per-task ratios; "
                  "judged on the IQM over seeds of the per-seed values.", "",
                  "| policy | target | threshold | IQM over seeds [95 % CI] | pass | seeds passing | per-seed values |",
                  "|---|---|---|---|---|---|---|"]
        for label, p in summary["policies"].items():
            for key, t in p["targets"].items():
                if t["iqm"] is None:
                    iqm, ok = FEW_SEEDS, "n/a"
                else:
                    ci = f" [{_fmt(t['ci'][0])}, {_fmt(t['ci'][1])}]" if t["ci"] else ""
                    iqm, ok = f"{_fmt(t['iqm'])}{ci}", "pass" if t["pass"] else "FAIL"
                lines.append(f"| {label} | {t['description']} | {t['op']} {t['threshold']:g} | {iqm} | {ok} | "
                             f"{t['seeds_passing']}/{t['n_seeds']} | {', '.join(_fmt(x) for x in t['per_seed'])} |")
    return "\n".join(lines) + "\n"


def _slug(label: str) -> str:
    return re.sub(r"[^A-Za-z0-9]+", "_", label).strip("_") or "policy"


def write_outputs(rows: list[dict], summary: dict, out, suite_name: str, meta: dict) -> list[Path]:
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    csv_path = out / f"{suite_name}_per_task.csv"
    with open(csv_path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=PER_TASK_COLUMNS, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)
    json_path = out / f"{suite_name}_summary.json"
    with open(json_path, "w") as f:
        json.dump({"meta": meta, **summary}, f, indent=2, default=str)
    md_path = out / f"{suite_name}_summary.md"
    md_path.write_text(markdown(summary, suite_name))
    return [csv_path, json_path, md_path]


def plot_outputs(rows: list[dict], summary: dict, out, suite_name: str) -> list[Path]:
    """The scatter per policy label and the interval plot; [] without matplotlib."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return []
    out = Path(out)
    files = []
    pd_err = _per_task(rows, "PD", "max_load_error")
    ct_err = _per_task(rows, "CT", "max_load_error")
    for label, p in summary["policies"].items():
        y = np.array(p["per_task_iqm_max_load_error"])
        fig, axes = plt.subplots(1, 2, figsize=(10, 4.6), constrained_layout=True)
        for ax, (name, x) in zip(axes, (("PD", pd_err), ("CT", ct_err))):
            ax.scatter(x, y, s=14)
            lo = min(float(np.min(x)), float(np.min(y))) * 0.5
            hi = max(float(np.max(x)), float(np.max(y))) * 2.0
            g = np.geomspace(lo, hi, 10)
            for k, style in ((1.0, "-"), (0.5, "--"), (0.2, ":")):
                ax.plot(g, k * g, style, color="grey", lw=1, label=f"{k:g}x {name}")
            ax.set_xscale("log")
            ax.set_yscale("log")
            ax.set_xlim(lo, hi)
            ax.set_ylim(lo, hi)
            ax.set_xlabel(f"{name} max load error [m]")
            ax.set_ylabel(f"{label} max load error [m] (IQM over {p['n_seeds']} seeds)")
            ax.grid(True, which="both", alpha=0.3)
            ax.legend(fontsize=8)
        fig.suptitle(f"{label} per task, {suite_name} suite")
        path = out / f"{suite_name}_scatter_{_slug(label)}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        files.append(path)
    names, vals, lows, highs = [], [], [], []
    for name, c in summary["controllers"].items():
        names.append(name)
        vals.append(c["median_max_load_error"])
        lows.append(np.nan)
        highs.append(np.nan)
    fig, ax = plt.subplots(figsize=(max(6, 1.1 * (len(names) + len(summary["policies"]))), 4),
                           constrained_layout=True)
    ax.bar(range(len(names)), vals, color="tab:grey", label="median over tasks")
    first = len(names)
    for k, (label, p) in enumerate(summary["policies"].items()):
        x = first + k
        names.append(label)
        if p["iqm_max_load_error"] is not None:
            lo, hi = p["ci_median_max_load_error"]
            v = p["iqm_median_max_load_error"]
            ax.bar(x, v, color="tab:blue", label="IQM over seeds of the median [95 % CI]" if k == 0 else None)
            ax.errorbar(x, v, yerr=[[v - lo], [hi - v]], color="k", capsize=4)
        ax.scatter([x] * p["n_seeds"], p["per_seed_median_max_load_error"], color="tab:orange", s=12, zorder=3,
                   label="per-seed median" if k == 0 else None)
    ax.set_xticks(range(len(names)))
    ax.set_xticklabels(names, rotation=20, ha="right")
    ax.set_yscale("log")
    ax.set_ylabel("max load error [m]")
    ax.set_title(f"{suite_name} suite")
    ax.grid(True, axis="y", which="both", alpha=0.3)
    ax.legend(fontsize=8)
    path = out / f"{suite_name}_intervals.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    files.append(path)
    return files


def git_metadata() -> dict:
    """The commit of the code that made a results file (:func:`training.train_residual.git_commit`, the one lookup)."""
    from training.train_residual import git_commit

    commit = git_commit()
    if commit is None:
        return {"git_commit": None, "git_dirty": None}
    return {"git_commit": commit.removesuffix("-dirty"), "git_dirty": commit.endswith("-dirty")}


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m baselines.generalisation", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--suite", type=suite_argument, default="test",
                   help="validation, test, paper or a .json file of tasks (not train, a distribution)")
    p.add_argument("--policies", nargs="+", default=[], metavar="LABEL=DIR1,DIR2,...",
                   help="a policy configuration and its seed directories (5 or more for an IQM)")
    p.add_argument("--ilc-trials", type=int, nargs="*", default=[1, 3, 6], help="ILC trials to report (0 = its PD trial)")
    p.add_argument("--out", default="results/generalisation")
    p.add_argument("--seed", type=int, default=0, help="seed of the vector env's reset (observation noise)")
    p.add_argument("--quick", type=int, default=None, metavar="N", help="only the first N tasks of the suite")
    p.add_argument("--reps", type=int, default=50_000, help="bootstrap replications (rliable's default)")
    p.add_argument("--no-plot", action="store_true")
    return p


def main(argv=None) -> dict:
    from cpmmc_gym.tasks import TaskSuite

    p = build_parser()
    args = p.parse_args(argv)
    suite = args.suite
    if isinstance(suite, str):
        suite = suite_argument(suite)
    if args.quick is not None:
        if args.quick < 1:
            p.error(f"--quick: must be >= 1, got {args.quick}")
        suite = TaskSuite(suite.name, suite.tasks[:args.quick])
    if any(j < 0 for j in args.ilc_trials):
        p.error("--ilc-trials: trial indices must be >= 0")
    try:
        policies = parse_policies(args.policies)
    except ValueError as exc:
        p.error(str(exc))
    for label, dirs in policies.items():
        for d in dirs:
            if not (Path(d) / "policy.json").exists():
                p.error(f"--policies: {label}: {d!r} is no policy directory (no policy.json)")
    try:
        from training.common import set_threads

        set_threads(1, 1)
    except ImportError:  # pragma: no cover - without the rl extra
        pass
    t0 = time.perf_counter()
    rows = run_generalisation(suite, policies, args.ilc_trials, args.seed)
    summary = summarise(rows, policies, args.ilc_trials, reps=args.reps)
    meta = {"command": "python -m baselines.generalisation " + " ".join(sys.argv[1:] if argv is None else argv),
            "suite": suite.name, "n_tasks": len(suite), "quick": args.quick, "seed": args.seed,
            "ilc_trials": sorted(set(args.ilc_trials)), "policies": policies,
            "policy_seeds": {k: [r["seed"] for r in rows if r["controller"] == k and r["trial"] == 0
                                 and r["task_index"] == 0] for k in policies},
            **git_metadata(), "wall_time_s": time.perf_counter() - t0}
    files = write_outputs(rows, summary, args.out, suite.name, meta)
    if not args.no_plot:
        pngs = plot_outputs(rows, summary, args.out, suite.name)
        if pngs:
            files += pngs
        else:
            print("matplotlib not installed (the 'plots' extra): no PNGs")
    print(markdown(summary, suite.name))
    print("wrote " + ", ".join(str(f) for f in files))
    return {"meta": meta, "rows": rows, **summary}


if __name__ == "__main__":
    main()
