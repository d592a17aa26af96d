"""Evaluate PD, robust ILC and trained residual policies on the paper's trial for several payloads.

    python -m training.evaluate --policy results/training/sac_pd/best --masses 3000 5000 7000 10000 \
        --ilc-trials 6 --out results/training/sweep

For every payload m (a fresh ``CPMMC-v0`` with ``payload_mass=m``,
``terminate_on_slack=False``, seed 0: the deterministic paper trial):

* **PD**: ``PDController.from_env(env, gains="plant")`` (gravity feedforward);
* **ILC**: ``RobustILC.from_env(env, gains="plant")`` learnt from scratch for
  this load over ``--ilc-trials`` trials; the row reports its *last* trial,
  and ``learning_slack_steps`` the slack steps summed over all its trials;
* **each policy**: the residual controller as trained (its base rebuilt for
  this load), zero-shot: one trial, no adaptation.

Prints a markdown table and writes ``<out>.csv`` and ``<out>.json``.  The
evaluation is deterministic: the same arguments give the same numbers.

With ``--suite validation|test|paper|FILE.json`` (``--masses`` ignored) the
controllers run on every task of that fixed suite instead
(:func:`cpmmc_gym.suite_eval.run_suite`): PD one trial, the ILC re-learning
each task over ``--ilc-trials`` trials (a row per trial), each policy one
trial with the env arguments it was trained with; the table and files have
one row per (controller, task, trial).
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import time
from pathlib import Path

import gymnasium as gym

import cpmmc_gym  # noqa: F401
from cpmmc_gym.controllers import make_controller
from cpmmc_gym.metrics import headline
from cpmmc_gym.runner import run_vector_trials

from baselines.generalisation import suite_argument

from .common import EVAL_ENV_DEFAULTS, PAPER_MASSES, set_threads

COLUMNS = ["controller", "payload_mass", "trials", "max_load_error", "rms_load_error", "slack_steps",
           "learning_slack_steps", "max_lateral_force", "max_cable_tension", "peak_power", "energy", "wall_time"]


def _row(name, mass, trials, res, learning_slack=None) -> dict:
    r = {"controller": name, "payload_mass": mass, "trials": trials}
    r.update(headline(res.metrics))
    r["learning_slack_steps"] = res.metrics["slack_steps"] if learning_slack is None else learning_slack
    r["wall_time"] = res.wall_time
    return r


def sweep(policies: dict, masses=PAPER_MASSES, ilc_trials: int = 6, include_pd: bool = True,
          include_ilc: bool = True, seed: int = 0, env_kwargs: dict | None = None) -> list[dict]:
    """Rows (one per controller and load) of the evaluation described in the module docstring.

    All loads run side by side in one vector env (one env per load) through
    :func:`cpmmc_gym.runner.run_vector_trials`; ``policies`` maps a display
    name to a policy directory (:func:`training.common.load_controller`).
    """
    kw = dict(EVAL_ENV_DEFAULTS)
    kw.update(env_kwargs or {})
    masses = [float(m) for m in masses]

    def make():
        return gym.make_vec("CPMMC-v0", num_envs=len(masses), vectorization_mode="vector_entry_point",
                            payload_masses=masses, **kw)

    runs = []  # (name, controller, trials)
    if include_pd:
        runs.append(("PD", "pd", 1))
    if include_ilc and ilc_trials > 0:
        runs.append((f"ILC ({ilc_trials} trials)", "ilc", ilc_trials))
    runs += [(name, f"policy:{path}", 1) for name, path in policies.items()]
    rows = []
    for name, spec, trials in runs:
        env = make()
        results = run_vector_trials(env, make_controller(spec, env), trials, seed=seed)
        for m, per_env in zip(masses, results):
            rows.append(_row(name, m, trials, per_env[-1], sum(r.metrics["slack_steps"] for r in per_env)))
        env.close()
    rows.sort(key=lambda r: masses.index(r["payload_mass"]))
    return rows


SUITE_COLUMNS = ["controller", "task_index", "trial", "family", "payload_mass", "duration", "max_load_error",
                 "rms_load_error", "slack_steps", "max_lateral_force", "max_cable_tension", "peak_power", "energy",
                 "termination_reason", "payload_mass_ratio", "boom_mass_ratio", "turret_inertia_ratio", "winch_lag",
                 "amplitude_scale"]


def suite_sweep(policies: dict, suite, ilc_trials: int = 6, include_pd: bool = True, include_ilc: bool = True,
                seed: int = 0, env_kwargs: dict | None = None) -> list[dict]:
    """Rows (one per controller, task and trial) of PD, the ILC and ``policies`` on a fixed ``suite``."""
    from cpmmc_gym.suite_eval import run_suite

    rows = []
    if include_pd:
        rows += run_suite("pd", suite, trials=1, env_kwargs=env_kwargs, name="PD", seed=seed)
    if include_ilc and ilc_trials > 0:
        rows += run_suite("ilc", suite, trials=ilc_trials, env_kwargs=env_kwargs, name=f"ILC ({ilc_trials} trials)",
                          seed=seed)
    for name, path in policies.items():
        rows += run_suite(f"policy:{path}", suite, trials=1, env_kwargs=env_kwargs, name=name, seed=seed)
    return rows


#: the metric columns of both tables: (header, row -> text)
_METRIC_COLUMNS = (
    ("max load error [m]", lambda r: f"{r['max_load_error']:.3f}"),
    ("RMS load error [m]", lambda r: f"{r['rms_load_error']:.3f}"),
    ("slack steps", lambda r: f"{r['slack_steps']}"),
    ("max lateral force [N]", lambda r: f"{r['max_lateral_force']:.0f}"),
    ("max cable tension [kN]", lambda r: f"{r['max_cable_tension'] / 1000:.1f}"),
    ("peak power [kW]", lambda r: f"{r['peak_power'] / 1000:.1f}"),
)


def _markdown(rows: list[dict], columns) -> str:
    lines = ["| " + " | ".join(h for h, _ in columns) + " |", "|" + "---|" * len(columns)]
    lines += ["| " + " | ".join(f(r) for _, f in columns) + " |" for r in rows]
    return "\n".join(lines)


def suite_markdown_table(rows: list[dict]) -> str:
    """One line per controller, task and trial of a suite evaluation."""
    return _markdown(rows, (("controller", lambda r: f"{r['controller']}"), ("task", lambda r: f"{r['task_index']}"),
                            ("trial", lambda r: f"{r['trial']}"), ("family", lambda r: f"{r['family']}"),
                            ("load [t]", lambda r: f"{r['payload_mass'] / 1000:.3g}")) + _METRIC_COLUMNS)


def markdown_table(rows: list[dict]) -> str:
    """One line per controller and load of the paper-trial evaluation."""
    return _markdown(rows, (("controller", lambda r: f"{r['controller']}"),
                            ("load [t]", lambda r: f"{r['payload_mass'] / 1000:g}")) + _METRIC_COLUMNS)


def write(rows: list[dict], out: str | Path, meta: dict | None = None, suite: bool = False) -> None:
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    with open(out.with_suffix(".csv"), "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=SUITE_COLUMNS if suite else COLUMNS, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)
    with open(out.with_suffix(".json"), "w") as f:
        json.dump({"meta": meta or {}, "rows": rows}, f, indent=2)
    with open(out.with_suffix(".md"), "w") as f:
        f.write((suite_markdown_table(rows) if suite else markdown_table(rows)) + "\n")


def plot_learning_curve(run_dir: str | Path, out: str | Path, pd_rows: list[dict] | None = None) -> Path:
    """PNG of a run's periodic evaluations (``evaluations.csv``): max load error and slack steps vs timesteps.

    ``pd_rows`` (rows of :func:`sweep` for PD) draws PD's level per load as dashed lines.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    with open(Path(run_dir) / "evaluations.csv") as f:
        ev = list(csv.DictReader(f))
    masses = sorted({float(r["payload_mass"]) for r in ev})
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 3.8), constrained_layout=True)
    for m in masses:
        rs = [r for r in ev if float(r["payload_mass"]) == m]
        t = [int(r["timesteps"]) for r in rs]
        (line,) = a1.plot(t, [float(r["max_load_error"]) for r in rs], marker=".", label=f"residual, {m / 1000:g} t")
        # evaluations.csv of runs before the rename call the column slack_events
        a2.plot(t, [int(float(r.get("slack_steps", r.get("slack_events")))) for r in rs], marker=".",
                color=line.get_color())
        for r in pd_rows or []:
            if r["payload_mass"] == m and r["controller"] == "PD":
                a1.axhline(r["max_load_error"], ls="--", color=line.get_color(), alpha=0.6, label=f"PD, {m / 1000:g} t")
    a1.set_yscale("log")
    a1.set_xlabel("training timesteps")
    a1.set_ylabel("max load error, paper trial [m]")
    a1.grid(True, alpha=0.3)
    a1.legend(fontsize=8)
    a2.set_xlabel("training timesteps")
    a2.set_ylabel("slack steps, paper trial")
    a2.grid(True, alpha=0.3)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def main(argv=None):
    p = argparse.ArgumentParser(prog="python -m training.evaluate", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--policy", action="append", default=[], metavar="[NAME=]DIR",
                   help="a policy directory written by training.train_residual (repeatable)")
    p.add_argument("--masses", type=float, nargs="+", default=list(PAPER_MASSES))
    p.add_argument("--ilc-trials", type=int, default=6, help="trials the ILC learns for each load (0: no ILC)")
    p.add_argument("--no-pd", action="store_true")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default=None, help="write <out>.csv, <out>.json and <out>.md")
    p.add_argument("--curve", default=None, metavar="RUN_DIR",
                   help="also plot RUN_DIR/evaluations.csv (the training's learning curve) to <out>_curve.png")
    p.add_argument("--suite", type=suite_argument, default=None, metavar="validation|test|paper|FILE",
                   help="evaluate on every task of this fixed suite instead of the paper trial per load (--masses ignored)")
    args = p.parse_args(argv)
    set_threads(1, 1)
    policies = {}
    for spec in args.policy:
        name, _, path = spec.rpartition("=")
        if not name:
            cfg = json.loads((Path(path) / "policy.json").read_text()) if (Path(path) / "policy.json").exists() else {}
            name = f"residual {cfg.get('algorithm', '?').upper()}+{cfg.get('base', '?').upper()}"
            if name in policies:
                name = f"{name} ({path})"
        policies[name] = path
    t0 = time.perf_counter()
    if args.suite is not None:
        rows = suite_sweep(policies, args.suite, args.ilc_trials, not args.no_pd, args.ilc_trials > 0, args.seed)
        print(suite_markdown_table(rows))
    else:
        rows = sweep(policies, args.masses, args.ilc_trials, not args.no_pd, args.ilc_trials > 0, args.seed)
        print(markdown_table(rows))
    if args.out:
        meta = {"command": "python -m training.evaluate " + " ".join(sys.argv[1:] if argv is None else argv),
                "policies": policies, "eval_time_s": time.perf_counter() - t0}
        if args.suite is not None:
            meta.update(suite=args.suite.name, n_tasks=len(args.suite))
        write(rows, args.out, meta, suite=args.suite is not None)
        print(f"wrote {args.out}.csv/.json/.md")
        if args.curve:
            png = plot_learning_curve(args.curve, f"{args.out}_curve.png", [r for r in rows if r["controller"] == "PD"])
            print(f"wrote {png}")
    return rows


if __name__ == "__main__":
    main()
