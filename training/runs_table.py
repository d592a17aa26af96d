"""One CSV row per training run: its configuration, seed, budget, best validation score, commit and command.

    python -m training.runs_table runs/sweeps/generalisation runs/sweeps/sac_pd --out results/generalisation/training_runs.csv

Each argument is a run directory of ``python -m training.train_residual``
(its ``summary.json``) or a directory holding run directories at any depth
(a sweep of ``python -m training.sweep``), or ``LABEL=DIR`` to name the
configuration of every run under DIR.  Without a label a run's configuration
is the one in its ``sweep_trial.json`` (the sweep's name and configuration,
``sweep/configuration``), else ``<algorithm>_<base>``.  The rows are what
the runs recorded, nothing recomputed: the training time is wall time on the
machine that trained them, ``train_cpu_time_s`` the process's CPU time
(issue 9's budget; blank for runs that predate it).  With ``--append`` the
rows are added to an existing CSV of the same columns, or of the columns
before ``train_cpu_time_s`` (one row per run directory: a run already in it
is replaced).
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

COLUMNS = ("configuration", "seed", "timesteps", "train_time_s", "best_validation_score", "best_timesteps",
           "git_commit", "command", "train_cpu_time_s")
#: the columns of files written before ``train_cpu_time_s`` was recorded (``--append`` extends them, blank there)
OLD_COLUMNS = COLUMNS[:-1]


def run_dirs(root: Path) -> list[Path]:
    """``root`` if it is a run directory (has ``summary.json``), else every run directory under it, sorted."""
    if (root / "summary.json").is_file():
        return [root]
    runs = sorted(p.parent for p in root.rglob("summary.json"))
    if not runs:
        raise SystemExit(f"no run directory (summary.json) under {root}")
    return runs


def run_row(run: Path, label: str | None = None) -> dict:
    """The CSV row of one run directory."""
    summary = json.loads((run / "summary.json").read_text())
    if label is None:
        trial = run / "sweep_trial.json"
        if trial.is_file():
            t = json.loads(trial.read_text())
            label = f"{t['sweep']}/{t['configuration']}"
        else:
            label = f"{summary['algorithm']}_{summary['base']}"
    return {
        "configuration": label, "seed": summary["seed"], "timesteps": summary["timesteps"],
        "train_time_s": round(float(summary["train_time_s"]), 1),
        "best_validation_score": round(float(summary["best_score"]), 5), "best_timesteps": summary["best_timesteps"],
        "git_commit": summary["git_commit"], "command": summary["command"], "_dir": str(run),
        "train_cpu_time_s": round(float(summary["train_cpu_time_s"]), 1) if "train_cpu_time_s" in summary else "",
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m training.runs_table", description=__doc__.split("\n\n")[0])
    ap.add_argument("runs", nargs="+", metavar="[LABEL=]DIR")
    ap.add_argument("--out", required=True, help="CSV file to write")
    ap.add_argument("--append", action="store_true", help="add to an existing CSV of the same columns")
    args = ap.parse_args(argv)
    rows = []
    for spec in args.runs:
        label, _, path = spec.rpartition("=") if "=" in spec else (None, "", spec)
        root = Path(path)
        if not root.exists():
            ap.error(f"{path}: no such directory")
        rows += [run_row(r, label or None) for r in run_dirs(root)]
    out = Path(args.out)
    old = []
    if args.append and out.is_file():
        with out.open(newline="") as f:
            reader = csv.DictReader(f)
            if tuple(reader.fieldnames or ()) not in (COLUMNS, OLD_COLUMNS):
                ap.error(f"--append: {out} has columns {reader.fieldnames}, expected {list(COLUMNS)}")
            new_cmds = {r["command"] for r in rows}
            old = [{**r, "train_cpu_time_s": r.get("train_cpu_time_s") or ""} for r in reader
                   if r["command"] not in new_cmds]
    out.parent.mkdir(parents=True, exist_ok=True)
    with out.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=COLUMNS, extrasaction="ignore")
        w.writeheader()
        w.writerows(old + rows)
    print(f"{len(rows)} runs -> {out}" + (f" (+{len(old)} kept)" if old else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
