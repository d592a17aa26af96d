"""Controllers on tasks the suites do not contain: a widened task distribution, sampled afresh by seed.

    python -m baselines.widened pd ct L=results/generalisation/policy --tasks 40 --seed 20261218

The ``validation`` and ``test`` suites sample the training distribution
(:class:`cpmmc_gym.tasks.TaskDistribution`).  This samples :data:`WIDENED`
instead: the model-error ratios stretched beyond both ends of the training
ranges, and the trials, disturbances and actuator lags beyond their upper
ends, so the tasks lie partly outside anything a policy was trained or
selected on.  It is a check, not a
suite: nothing is selected or tuned on it, and a new ``--seed`` gives new
tasks.  Every task is feasible (the distribution resamples, docs/model.md
s. 12.3).

The table: per controller, the median over tasks of its max load error, and
the median (and max) over tasks of its ratio to the first controller's
(PD's, when it comes first), the median ratio of its max lateral force, and
its tasks with slack steps (and those where the first controller has none).
``--out FILE.csv`` writes every (controller, task) row.
"""

from __future__ import annotations

import argparse
import csv
import sys

import numpy as np

from .benchmark import parse_specs

__all__ = ["WIDENED_RANGES", "widened_distribution", "widened_tasks", "ratio_table", "main"]

#: The ranges of :class:`cpmmc_gym.tasks.TaskDistribution` this replaces (the training ranges in the comments).
#: Choice: the model-error ratios stretched beyond both training ends; the trials, the disturbance and the lags
#: at and beyond the training's upper ends (longer, stronger, slower than anything trained on), within the
#: physical bounds.
WIDENED_RANGES = {
    "duration": (6.0, 8.0),                        # train (3, 6) s
    "payload_mass_ratio": (1.0 / 1.6, 1.6),        # train (1/1.4, 1.4)
    "boom_mass_ratio": (0.7, 1.4),                 # train (0.8, 1.25)
    "turret_inertia_ratio": (0.4, 2.5),            # train (0.5, 2)
    "amplitude_scale": (5.0, 15.0),                # train (0, 10) x the paper's eq. 98 amplitude
    "slewing_lag": (0.0, 0.15),                    # train (0, 0.1) s
    "winch_lag": (0.0, 0.15),                      # train (0, 0.1) s
}


def widened_distribution():
    """The :class:`~cpmmc_gym.tasks.TaskDistribution` with :data:`WIDENED_RANGES`."""
    from cpmmc_gym.tasks import TaskDistribution

    return TaskDistribution(**WIDENED_RANGES)


def widened_tasks(n: int, seed: int) -> list:
    """``n`` feasible tasks of :func:`widened_distribution`, drawn from ``numpy.random.default_rng(seed)``."""
    if not (isinstance(n, (int, np.integer)) and not isinstance(n, bool) and n >= 1):
        raise ValueError(f"n must be an integer >= 1, got {n!r}")
    dist = widened_distribution()
    rng = np.random.default_rng(seed)
    return [dist.sample(rng) for _ in range(int(n))]


def ratio_table(rows: list[dict], names: list[str]) -> list[dict]:
    """Per controller, the medians over tasks described in the module docstring; ratios to ``names[0]``."""
    ref = {r["task_index"]: r for r in rows if r["controller"] == names[0]}
    out = []
    for name in names:
        mine = [r for r in rows if r["controller"] == name]
        err = np.array([r["max_load_error"] for r in mine])
        ratio = np.array([r["max_load_error"] / ref[r["task_index"]]["max_load_error"] for r in mine])
        lateral = np.array([r["max_lateral_force"] / ref[r["task_index"]]["max_lateral_force"] for r in mine])
        slack = [r["slack_steps"] > 0 for r in mine]
        new_slack = [s and ref[r["task_index"]]["slack_steps"] == 0 for s, r in zip(slack, mine)]
        out.append({"controller": name, "tasks": len(mine), "median_max_load_error": float(np.median(err)),
                    "median_error_ratio": float(np.median(ratio)), "max_error_ratio": float(np.max(ratio)),
                    "median_lateral_ratio": float(np.median(lateral)), "slack_tasks": int(sum(slack)),
                    "slack_tasks_where_reference_has_none": int(sum(new_slack))})
    return out


def main(argv=None) -> list[dict]:
    p = argparse.ArgumentParser(prog="python -m baselines.widened", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("controllers", nargs="+", metavar="[NAME=]SPEC", help="controller specs; ratios are to the first")
    p.add_argument("--tasks", type=int, default=40, help="number of tasks to sample (>= 1)")
    p.add_argument("--seed", type=int, default=20261218, help="seed of the task draws")
    p.add_argument("--out", default=None, metavar="FILE.csv", help="write every (controller, task) row")
    args = p.parse_args(argv)
    if args.tasks < 1:
        p.error(f"argument --tasks: must be >= 1, got {args.tasks}")
    from cpmmc_gym.suite_eval import run_suite

    tasks = widened_tasks(args.tasks, args.seed)
    specs = parse_specs(args.controllers)
    rows = []
    for name, spec in specs:
        rows += run_suite(spec, tasks, name=name)
    table = ratio_table(rows, [n for n, _ in specs])
    ref = specs[0][0]
    print(f"{len(tasks)} tasks of the widened distribution, seed {args.seed}; ratios to {ref}, median over tasks")
    print(f"{'controller':14s} {'max e_P [m]':>11s} {'/ ' + ref:>8s} {'max / ' + ref:>10s} {'F_lat / ' + ref:>11s} "
          f"{'slack':>5s} {'new slack':>9s}")
    for t in table:
        print(f"{t['controller']:14s} {t['median_max_load_error']:11.4f} {t['median_error_ratio']:8.3f} "
              f"{t['max_error_ratio']:10.3f} {t['median_lateral_ratio']:11.3f} {t['slack_tasks']:5d} "
              f"{t['slack_tasks_where_reference_has_none']:9d}")
    if args.out:
        keys = list(rows[0])
        with open(args.out, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=keys)
            w.writeheader()
            w.writerows(rows)
        print(f"wrote {args.out}")
    return table


if __name__ == "__main__":
    main(sys.argv[1:])
