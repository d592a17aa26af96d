"""Benchmark any set of controllers on CPMMC-v0, episode by episode.

    python -m baselines.benchmark pd ilc policy=results/training/sac_pd/best \
        mypkg.mymodule:MyController --episodes 6 --mass 3000 --out results/benchmark/paper_3t

Each positional argument is a controller, optionally named ``NAME=SPEC``;
``SPEC`` is any spec of the controller registry
(:mod:`cpmmc_gym.controllers.registry`): ``pd``, ``pd-paper``, ``ct``
(computed torque), ``ilc``, ``ilc-paper``, ``ilc:PATH``, ``policy:DIR`` (or a
``DIR`` with a ``policy.json``; needs the ``rl`` extra) or
``package.module:ClassName``, your own
:class:`cpmmc_gym.controllers.Controller`, built as
``ClassName.from_env(env)`` or ``ClassName(env)``.  The module must be
importable (installed, or on ``PYTHONPATH`` / the current directory).

Every controller gets a fresh env (``payload_mass=--mass``,
``terminate_on_slack=False`` so that slack is counted, not hidden) and runs
``--episodes`` consecutive trials: the first reset is seeded with ``--seed``
(and, for a controller with an integer ``trial`` attribute such as a loaded
ILC, starts at that trial index), so a learning controller (ILC) improves
from episode to episode while PD and policies give flat lines.

Output: a table printed episode by episode -- max and RMS load error, max
joint errors (slewing [rad] and cables [m]), max lateral force, max cable
tension, peak power, total energy, slack steps, wall time -- and, with
``--out PREFIX``, ``PREFIX.csv``, ``PREFIX.json`` (full per-joint vectors) and
``PREFIX.png`` (the metrics across episodes, one line per controller; needs
matplotlib, the ``plots`` extra).

With ``--suite validation|test|paper|FILE.json`` every controller runs on
every task of that fixed suite instead (:func:`cpmmc_gym.suite_eval.run_suite`,
``--episodes`` trials per task, ``--mass`` ignored: each task sets its load;
a policy directory gets the env arguments it was trained with), and the table
and ``PREFIX.csv``/``.json`` have one row per (controller, task, trial);
``PREFIX.png`` then shows the median over tasks per trial.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

import cpmmc_gym  # noqa: F401  (registers CPMMC-v0)
from cpmmc_gym.controllers import make_controller as registry_make_controller
from cpmmc_gym.controllers.registry import load_class  # noqa: F401  (re-exported)
from cpmmc_gym.metrics import headline
from cpmmc_gym.runner import run_trials

from .generalisation import git_metadata, suite_argument

__all__ = ["make_controller", "run_benchmark", "run_suite_benchmark", "format_table", "format_suite_table",
           "write_results", "plot_results", "main"]

COLUMNS = [
    "controller", "episode", "trial", "max_load_error", "rms_load_error", "max_slewing_error", "max_cable_error",
    "max_lateral_force", "max_cable_tension", "peak_power", "energy", "slack_steps", "termination_reason",
    "wall_time",
]
#: Columns of ``--suite`` rows (:func:`cpmmc_gym.suite_eval.run_suite`).
SUITE_COLUMNS = [
    "controller", "task_index", "trial", "max_load_error", "rms_load_error", "max_slewing_error", "max_cable_error",
    "max_lateral_force", "max_cable_tension", "peak_power", "energy", "slack_steps", "termination_reason", "family",
    "duration", "payload_mass", "payload_mass_ratio", "boom_mass_ratio", "turret_inertia_ratio", "winch_lag",
    "amplitude_scale",
]
#: Columns the elastic-cable plant adds (``--env-kwargs '{"cable": "elastic"}'``): rope slack and snap loads.
ELASTIC_COLUMNS = ["slack_duration", "snap_events", "peak_dynamic_tension", "dynamic_amplification"]


# --------------------------------------------------------------- controllers
def make_controller(spec: str, env):
    """The controller of one ``SPEC`` for ``env``: the controller registry (:func:`cpmmc_gym.controllers.make_controller`)."""
    ctrl = registry_make_controller(spec, env)
    if ctrl is None:
        raise ValueError(f"controller {spec!r} is no controller (a residual base of 'none'): nothing to benchmark")
    return ctrl


def parse_specs(specs: list[str]) -> list[tuple[str, str]]:
    """``["pd", "mine=pkg.mod:Cls"]`` -> [(name, spec)], names made unique."""
    out, seen = [], set()
    for s in specs:
        name, eq, spec = s.partition("=")
        if not eq:
            name, spec = s, s
        base, i = name, 2
        while name in seen:
            name = f"{base}#{i}"
            i += 1
        seen.add(name)
        out.append((name, spec))
    return out


# ---------------------------------------------------------------- benchmark
def episode_row(name: str, episode: int, res) -> dict:
    """The :func:`cpmmc_gym.metrics.headline` numbers of one trial, with the per-joint / per-crane vectors."""
    m = res.metrics
    return {
        "controller": name,
        "episode": episode,
        "trial": res.trial,
        **headline(m),
        "max_joint_error": m["max_joint_error"],
        "max_lateral_forces": m["max_lateral_force"],
        "max_cable_tensions": m["max_cable_tension"],
        "min_cable_tensions": m["min_cable_tension"],
        "max_power": m["max_power"],
        "termination_reason": res.termination_reason,
        "wall_time": res.wall_time,
    }


def run_benchmark(controllers: list[tuple[str, str]], episodes: int = 3, payload_mass: float = 3000.0, seed: int = 0,
                  env_kwargs: dict | None = None, progress=None) -> list[dict]:
    """One row per controller and episode (see :func:`episode_row` for the keys)."""
    if not (isinstance(episodes, int) and episodes >= 1):
        raise ValueError(f"episodes must be an integer >= 1, got {episodes!r}")
    kw = {"terminate_on_slack": False}
    kw.update(env_kwargs or {})
    rows = []
    for name, spec in controllers:
        env = gym.make("CPMMC-v0", payload_mass=payload_mass, **kw)
        ctrl = make_controller(spec, env)
        start = getattr(ctrl, "trial", 0)
        start = int(start) if isinstance(start, (int, np.integer)) and not isinstance(start, bool) else 0

        def record(res, name=name):
            row = episode_row(name, len([r for r in rows if r["controller"] == name]), res)
            rows.append(row)
            if progress is not None:
                progress(row)

        run_trials(env, ctrl, episodes, seed=seed, progress=record, start_trial=start)
        env.close()
    return rows


def _policy_dir(spec: str) -> str | None:
    d = spec[len("policy:"):] if spec.startswith("policy:") else spec
    return d if (Path(d) / "policy.json").is_file() else None


def run_suite_benchmark(controllers: list[tuple[str, str]], suite, episodes: int = 1, seed: int = 0,
                        env_kwargs: dict | None = None, progress=None) -> list[dict]:
    """One row per controller, task and trial of ``suite`` (:func:`cpmmc_gym.suite_eval.run_suite`)."""
    from cpmmc_gym.suite_eval import run_suite

    if not (isinstance(episodes, int) and episodes >= 1):
        raise ValueError(f"episodes must be an integer >= 1, got {episodes!r}")
    rows = []
    for name, spec in controllers:
        kw = dict(env_kwargs or {})
        d = _policy_dir(spec)
        if d is not None:  # run_suite builds the env with the policy's own arguments (its policy.json)
            spec = f"policy:{d}"
        new = run_suite(spec, suite, trials=episodes, env_kwargs=kw, name=name, seed=seed)
        for r in new:
            r["episode"] = r["trial"]
            if progress is not None:
                progress(r)
        rows.extend(new)
    return rows


SUITE_HEADER = ("controller", "task", "trial", "family", "load [t]", "max e_P [m]", "RMS e_P [m]", "max F_lat [N]",
                "slack")


def format_suite_header(width: int = 14) -> str:
    widths = [width, 4, 5, 8, 8, 11, 11, 13, 5]
    return " ".join(f"{h:<{w}}" if i == 0 else f"{h:>{w}}" for i, (h, w) in enumerate(zip(SUITE_HEADER, widths)))


def format_suite_row(r: dict, width: int = 14) -> str:
    return " ".join([
        f"{r['controller'][:width]:<{width}}", f"{r['task_index']:>4d}", f"{r['trial']:>5d}", f"{r['family'][:8]:>8}",
        f"{r['payload_mass'] / 1e3:>8.2f}", f"{r['max_load_error']:>11.4f}", f"{r['rms_load_error']:>11.4f}",
        f"{r['max_lateral_force']:>13.1f}", f"{r['slack_steps']:>5d}",
    ])


def format_suite_table(rows: list[dict]) -> str:
    width = max([14] + [len(r["controller"]) for r in rows])
    return "\n".join([format_suite_header(width)] + [format_suite_row(r, width) for r in rows])


def suite_median_rows(rows: list[dict]) -> list[dict]:
    """Per controller and trial, the median over tasks of the plotted metrics (for :func:`plot_results`)."""
    out = []
    keys = ("max_load_error", "slack_steps", "max_lateral_force", "peak_power")
    for name in dict.fromkeys(r["controller"] for r in rows):
        for trial in sorted({r["trial"] for r in rows if r["controller"] == name}):
            rs = [r for r in rows if r["controller"] == name and r["trial"] == trial]
            out.append({"controller": name, "episode": trial, **{k: float(np.median([r[k] for r in rs])) for k in keys}})
    return out


HEADER = ("controller", "ep", "max e_P [m]", "RMS e_P [m]", "max e_phi [rad]", "max e_l [m]", "max F_lat [N]",
          "max T [kN]", "peak P [kW]", "energy [kJ]", "slack", "wall [s]")


def format_row(r: dict, width: int = 14) -> str:
    cells = [
        f"{r['controller'][:width]:<{width}}", f"{r['episode']:>3d}", f"{r['max_load_error']:>11.4f}",
        f"{r['rms_load_error']:>11.4f}", f"{r['max_slewing_error']:>15.5f}", f"{r['max_cable_error']:>11.4f}",
        f"{r['max_lateral_force']:>13.1f}", f"{r['max_cable_tension'] / 1e3:>10.2f}", f"{r['peak_power'] / 1e3:>11.2f}",
        f"{r['energy'] / 1e3:>11.1f}", f"{r['slack_steps']:>5d}", f"{r['wall_time']:>8.3f}",
    ]
    return " ".join(cells)


def format_header(width: int = 14) -> str:
    widths = [width, 3, 11, 11, 15, 11, 13, 10, 11, 11, 5, 8]
    return " ".join(f"{h:<{w}}" if i == 0 else f"{h:>{w}}" for i, (h, w) in enumerate(zip(HEADER, widths)))


def format_table(rows: list[dict]) -> str:
    width = max([14] + [len(r["controller"]) for r in rows])
    return "\n".join([format_header(width)] + [format_row(r, width) for r in rows])


def write_results(rows: list[dict], prefix: str | os.PathLike, meta: dict | None = None,
                  columns: list[str] | None = None) -> list[Path]:
    """``prefix.csv`` (the table's columns, or ``columns``) and ``prefix.json`` (everything, per-joint vectors included)."""
    p = Path(prefix)
    p.parent.mkdir(parents=True, exist_ok=True)
    csv_path, json_path = p.with_name(p.name + ".csv"), p.with_name(p.name + ".json")
    with open(csv_path, "w", newline="") as f:
        extra = [c for c in ELASTIC_COLUMNS if any(c in r for r in rows)]
        cols = COLUMNS[:-2] + extra + COLUMNS[-2:] if columns is None else columns + extra
        w = csv.DictWriter(f, fieldnames=cols, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)
    with open(json_path, "w") as f:
        json.dump({"meta": meta or {}, "episodes": rows}, f, indent=2)
    return [csv_path, json_path]


def plot_results(rows: list[dict], path: str | os.PathLike, title: str = "") -> Path:
    """PNG: max load error (log), slack steps, max lateral force and peak power across episodes, a line per controller."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError as exc:  # pragma: no cover - depends on the install
        raise ImportError('plotting needs matplotlib: pip install -e ".[plots]"') from exc
    names = list(dict.fromkeys(r["controller"] for r in rows))
    panels = [("max_load_error", "max load error [m]", True), ("slack_steps", "slack steps", False),
              ("max_lateral_force", "max lateral force [N]", False), ("peak_power", "peak power [kW]", False)]
    fig, axes = plt.subplots(2, 2, figsize=(10, 7), constrained_layout=True)
    for ax, (key, label, log) in zip(axes.flat, panels):
        for n in names:
            rs = [r for r in rows if r["controller"] == n]
            y = np.array([r[key] for r in rs], dtype=float)
            if key == "peak_power":
                y = y / 1e3
            ax.plot([r["episode"] for r in rs], y, marker="o", label=n)
        if log:
            ax.set_yscale("log")
        ax.set_xlabel("episode (trial)")
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    axes.flat[0].legend(fontsize=8)
    if title:
        fig.suptitle(title)
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def main(argv=None) -> list[dict]:
    p = argparse.ArgumentParser(prog="python -m baselines.benchmark", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("controllers", nargs="+", metavar="[NAME=]SPEC")
    p.add_argument("--episodes", type=int, default=6)
    p.add_argument("--mass", type=float, default=3000.0, help="payload [kg]")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--env-kwargs", type=json.loads, default=None,
                   help='extra CPMMC-v0 arguments as JSON, e.g. \'{"disturbance_noise_std": 20}\'')
    p.add_argument("--out", default=None, help="write PREFIX.csv, PREFIX.json and PREFIX.png")
    p.add_argument("--no-plot", action="store_true")
    p.add_argument("--suite", type=suite_argument, default=None, metavar="validation|test|paper|FILE",
                   help="run every controller on every task of this fixed suite (--episodes trials per task)")
    args = p.parse_args(argv)
    specs = parse_specs(args.controllers)
    width = max([14] + [len(n) for n, _ in specs])
    if args.suite is not None:
        return _main_suite(args, specs, width, argv)
    print(format_header(width), flush=True)
    t0 = time.perf_counter()
    rows = run_benchmark(specs, args.episodes, args.mass, args.seed, args.env_kwargs,
                         progress=lambda r: print(format_row(r, width), flush=True))
    if args.out:
        meta = {"command": "python -m baselines.benchmark " + " ".join(sys.argv[1:] if argv is None else argv),
                "controllers": dict(specs), "episodes": args.episodes, "payload_mass": args.mass, "seed": args.seed,
                "env_kwargs": args.env_kwargs, "total_wall_time": time.perf_counter() - t0, **git_metadata()}
        files = write_results(rows, args.out, meta)
        if not args.no_plot:
            files.append(plot_results(rows, Path(args.out).with_name(Path(args.out).name + ".png"),
                                      f"CPMMC-v0, {args.mass / 1000:g} t, seed {args.seed}"))
        print("wrote " + ", ".join(str(f) for f in files))
    return rows


def _main_suite(args, specs, width, argv) -> list[dict]:
    suite = args.suite
    print(format_suite_header(width), flush=True)
    t0 = time.perf_counter()
    rows = run_suite_benchmark(specs, suite, args.episodes, args.seed, args.env_kwargs,
                               progress=lambda r: print(format_suite_row(r, width), flush=True))
    if args.out:
        meta = {"command": "python -m baselines.benchmark " + " ".join(sys.argv[1:] if argv is None else argv),
                "controllers": dict(specs), "suite": suite.name, "n_tasks": len(suite), "episodes": args.episodes,
                "seed": args.seed, "env_kwargs": args.env_kwargs, "total_wall_time": time.perf_counter() - t0,
                **git_metadata()}
        files = write_results(rows, args.out, meta, columns=SUITE_COLUMNS)
        if not args.no_plot:
            try:
                files.append(plot_results(suite_median_rows(rows),
                                          Path(args.out).with_name(Path(args.out).name + ".png"),
                                          f"suite {suite.name}: median over {len(suite)} tasks, seed {args.seed}"))
            except ImportError as exc:
                print(f"no PNG: {exc}")
        print("wrote " + ", ".join(str(f) for f in files))
    return rows


if __name__ == "__main__":
    main()
