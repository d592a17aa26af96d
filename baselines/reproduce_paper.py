"""Reproduce the case study of Qian, Zi & Ding (2015): robust ILC vs PD on the CPMMC (docs/model.md s. 7-8).

Usage::

    python -m baselines.reproduce_paper [--seed 0] [--trials 8] [--out results/paper] [--quick]

Three configurations (:data:`~baselines.reproduction.configs.CONFIGURATIONS`), each at 3, 7 and 10 t:
the PD baseline (one trial; the disturbance repeats, so every PD trial is the same) and the robust
ILC for ``--trials`` trials.

* ``paper``: the paper as printed -- eq. 99 gains, gravity feedforward as
  T_{-1}, the env's default geometry (``CPMMCParams``), and our readings of
  what the paper leaves open (beta(j) = 1 + 0.2 j, E =
  :func:`~cpmmc_gym.controllers.default_robust_gain`, Lambda = 1).
* ``plant``: a configuration in which the comparison means something for
  this plant -- gains scaled to the light-duty (3 t) plant at omega = 2 rad/s
  and kept for 7 and 10 t, the rest (geometry included) as ``paper``.
* ``plant_elastic``: ``plant``'s controllers and gains (the rigid model's) on the
  elastic-cable plant (``cable="elastic"``, default rope and winch), set beside
  ``plant`` in the report: does the ILC still learn, how much slack, how large
  the snap loads (slack duration, snap events, peak dynamic tension, dynamic
  amplification factor).

Then (not in ``--quick``) the studies of :mod:`baselines.reproduction.studies`: a sensitivity table
of ``plant`` over theta, omega and E; a slack study (can any choice the paper leaves open keep every
cable taut and still show the paper's claims?); and a long run at 3 t.

Cables may go slack: every run uses ``terminate_on_slack=False`` and a large
``max_load_error`` so that trials complete (the rigid-cable model then lets a
cable push; the elastic ropes go slack and snap taut), and the slack steps are counted.

Writes to ``--out``: ``metrics.json``, ``report.md`` (every figure the paper
reports beside ours) and the PNG figures.  ``--quick`` is a tiny smoke run
(0.2 s trials, one ILC trial, no studies) for the test suite.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from .reproduction.configs import COMPARE_TRIAL, LIGHT, payload_key
from .reproduction.pipeline import RunSettings, build_metrics, run_configurations, run_studies


def parse_args(argv=None) -> tuple[argparse.Namespace, RunSettings]:
    """The command line, and the run it asks for (argparse errors name the flag)."""
    p = argparse.ArgumentParser(prog="python -m baselines.reproduce_paper", description=__doc__.split("\n")[0])
    p.add_argument("--seed", type=int, default=0, help="seed of each experiment's first reset (default 0)")
    p.add_argument("--trials", type=int, default=8, help=f"ILC trials per run, > {COMPARE_TRIAL} (default 8)")
    p.add_argument("--out", type=Path, default=Path("results/paper"), help="output directory")
    p.add_argument("--quick", action="store_true", help="tiny smoke run: 0.2 s trials, 1 ILC trial, no studies")
    args = p.parse_args(argv)
    if args.seed < 0:
        p.error(f"--seed must be >= 0, got {args.seed}")
    if args.quick:
        return args, RunSettings.smoke(args.seed)
    if args.trials <= COMPARE_TRIAL:
        p.error(f"--trials must be > {COMPARE_TRIAL} (the paper's comparisons are at trial {COMPARE_TRIAL})")
    return args, RunSettings.full(args.seed, args.trials)


def _print_headline(summaries: dict) -> None:
    for name, summary in summaries.items():
        light = summary[payload_key(LIGHT)]
        errs = ", ".join(f"{e:.3f}" for e in light["ilc"]["max_load_error"])
        print(f"[{name}] 3 t max load error: PD {light['pd']['max_load_error']:.3f} m; ILC per trial {errs} m")


def main(argv=None) -> int:
    """Run the reproduction and write ``metrics.json``, ``report.md`` and the figures to ``--out``."""
    args, run = parse_args(argv)
    start = time.perf_counter()
    command = ("python -m baselines.reproduce_paper " + " ".join(argv if argv is not None else sys.argv[1:])).strip()
    print(f"{command}\nseed = {run.seed}, ILC trials = {run.n_trials}, trial length = {run.duration} s", flush=True)

    import matplotlib

    matplotlib.use("Agg")
    from tqdm import tqdm

    from .reproduction import figures, report_text

    with tqdm(total=run.total_trials(), unit="trial", desc="reproduce", file=sys.stdout) as bar:
        summaries, logs = run_configurations(run, bar)
        study_rows = run_studies(summaries, run, bar)
    sim_time = time.perf_counter() - start

    args.out.mkdir(parents=True, exist_ok=True)
    metrics = build_metrics(command, run, summaries, study_rows)
    figure_names = figures.make_all(logs, summaries, run.compare, args.out)
    metrics["wall_time_s"] = round(time.perf_counter() - start, 2)
    metrics["simulation_time_s"] = round(sim_time, 2)
    (args.out / "metrics.json").write_text(json.dumps(metrics, indent=1))
    (args.out / "report.md").write_text(report_text.render(metrics, figure_names))
    _print_headline(summaries)
    print(f"wrote {args.out}/metrics.json, report.md and {len(figure_names)} figures")
    print(f"total wall time {time.perf_counter() - start:.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
