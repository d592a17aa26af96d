"""Run seeds x configurations of ``training.train_residual`` as Ray Tune trials, then the rliable table.

    python -m training.sweep training/configs/sweep_ppo_pd.yaml                 # local Ray, 2 CPUs
    python -m training.sweep CONFIG --resume                                    # after an interruption
    python -m training.sweep CONFIG --address ray://head:10001 --num-cpus 0     # join a cluster

Needs the ``scale`` extra (``pip install -e '.[scale]'``: Ray Tune).  One
Tune trial per (configuration, seed) calls :func:`training.train_residual.main`
with its own ``--out``.  Tune's ``grid_search`` over configuration names and
seeds makes the trials; ``Tuner.restore`` resumes a sweep (``--resume``), and
Tune never reruns a finished trial.

The configuration file (YAML or JSON)
-------------------------------------
::

    name: ppo_pd                 # optional; default the file's stem
    base:                        # train_residual arguments of every trial
      algo: ppo
      total-steps: 200000
      mass-range: [3000, 10000]
      no-tensorboard: true
    configurations:              # optional: named variations of base
      pd: {base: pd}
      ct: {base: ct}
    grid:                        # optional: the Cartesian product over these values
      learning-rate: [0.0003, 0.0001]
    seeds: 5                     # a count (0..4) or a list such as [0, 1, 2, 3, 4]
    stats:                       # optional: training.stats settings of the final table
      metric: max_load_error
      reps: 50000
      allow_few_seeds: false

Keys of ``base``, ``configurations`` and ``grid`` are ``train_residual``'s
long options without ``--`` (``total-steps`` or ``total_steps``); a value
``true`` is a bare flag, ``false`` or ``null`` leaves it out, a list gives
several tokens (``nargs``), a mapping is passed as JSON
(``reward-weights``).  ``seed`` and ``out`` belong to the sweep.  Every
trial's arguments are checked by ``train_residual``'s own parser before Ray
starts; an error names the configuration.  A configuration's label is its
name, followed by its grid values (``pd,learning-rate=0.0003``).

The sweep directory (``--out``, default ``runs/sweeps/<name>``)
--------------------------------------------------------------
::

    sweep.json                     the resolved configuration and its trials
    runs/<label>/s<seed>/          each trial's train_residual run directory (+ sweep_trial.json)
    tune/                          Ray Tune's experiment (what --resume restores)
    stats/                         iqm.csv, iqm.json, curves.csv, *.png (training.stats)

Threads and the numba cache
---------------------------
Every Ray worker starts with ``NUMBA_NUM_THREADS`` and ``OMP_NUM_THREADS``
set to its CPU share (``--cpus-per-trial``, Ray's ``runtime_env``): numba's
thread pool is sized when numba is first imported and ignores
``OMP_NUM_THREADS``, so it must be set before the trial imports anything.
The trial also passes ``--numba-threads`` and ``--torch-threads`` (unless
the configuration sets them).

The compiled kernels come from the package's own ``cache=True`` cache
(``__pycache__`` beside the sources): every worker on a node shares it, and
it is already warm from the tests or an earlier run, so a trial starts in
seconds.  A cache inside the sweep directory would start cold in every new
sweep and make its first trials compile (about 100 s each on this machine,
measured).  Where the sources are read-only or not shared,
``--numba-cache-dir DIR`` sets ``NUMBA_CACHE_DIR`` for the workers.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import re
import shutil
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

try:
    import ray
    from ray import tune
except ImportError as exc:  # pragma: no cover - exercised in a subprocess by the tests
    raise ImportError("training.sweep needs Ray Tune, the optional 'scale' extra: pip install -e '.[scale]' "
                      f"(import failed: {exc})") from exc

from . import stats as stats_mod

__all__ = ["SweepConfig", "SweepError", "load_config", "trial_argv", "ray_init_kwargs", "run_sweep", "main"]

#: Top-level keys of a sweep configuration file.
CONFIG_KEYS = ("name", "base", "configurations", "grid", "seeds", "stats")
#: Keys of its ``stats`` block (:func:`training.stats.summarise` arguments).
STATS_KEYS = ("metric", "task_key", "checkpoint", "reps", "curve_reps", "confidence", "seed", "min_seeds",
              "allow_few_seeds")
#: train_residual options that the sweep sets for each trial.
RESERVED = ("seed", "out")
REPO_ROOT = Path(__file__).resolve().parent.parent


class SweepError(ValueError):
    """A sweep configuration or sweep directory that cannot be run; the message names the key."""


class SweepConfig:
    """A validated sweep: ``trials`` maps each label to its train_residual arguments (without seed and out).

    Build it with :func:`load_config` (a file) or :meth:`from_dict`.
    """

    def __init__(self, name: str, configurations: dict[str, dict[str, Any]], seeds: list[int],
                 stats: dict[str, Any], source: dict[str, Any]):
        self.name = name
        self.configurations = configurations
        self.seeds = seeds
        self.stats = stats
        self.source = source

    @classmethod
    def from_dict(cls, doc: Mapping[str, Any], default_name: str = "sweep") -> SweepConfig:
        """Check ``doc`` (the file's content) and resolve its configurations; :class:`SweepError` if invalid."""
        if not isinstance(doc, Mapping):
            raise SweepError(f"the sweep configuration must be a mapping, got {type(doc).__name__}")
        unknown = sorted(set(doc) - set(CONFIG_KEYS))
        if unknown:
            raise SweepError(f"unknown key(s) {unknown} in the sweep configuration; known: {list(CONFIG_KEYS)}")
        name = str(doc.get("name") or default_name)
        if not re.fullmatch(r"[A-Za-z0-9_.-]+", name):
            raise SweepError(f"name: only letters, digits and _ . - (a directory name), got {name!r}")
        base = _options(doc.get("base") or {}, "base")
        named = doc.get("configurations") or {"": {}}
        if not isinstance(named, Mapping) or not named:
            raise SweepError("configurations: must be a non-empty mapping of a name to train_residual arguments")
        grid = doc.get("grid") or {}
        if not isinstance(grid, Mapping):
            raise SweepError(f"grid: must be a mapping of an option to a list of values, got {type(grid).__name__}")
        grid = _options(grid, "grid")
        for key, values in grid.items():
            if not isinstance(values, list) or not values:
                raise SweepError(f"grid.{key}: must be a non-empty list of values, got {values!r}")
        configurations: dict[str, dict[str, Any]] = {}
        for cname, opts in named.items():
            if cname and not re.fullmatch(r"[A-Za-z0-9_.-]+", str(cname)):
                raise SweepError(f"configurations: name {cname!r} may hold only letters, digits and _ . -")
            opts = _options(opts or {}, f"configurations.{cname}")
            for combo in _product(grid):
                label = ",".join([str(cname)] * bool(cname) + [f"{k}={_fmt(v)}" for k, v in combo.items()]) or "default"
                configurations[label] = {**base, **opts, **combo}
        seeds = _seeds(doc.get("seeds", 5))
        st = doc.get("stats") or {}
        if not isinstance(st, Mapping) or set(st) - set(STATS_KEYS):
            bad = sorted(set(st) - set(STATS_KEYS)) if isinstance(st, Mapping) else st
            raise SweepError(f"stats: unknown key(s) {bad}; known: {list(STATS_KEYS)}")
        if "metric" in st:
            try:
                stats_mod.lower_is_better(st["metric"])
            except ValueError as exc:
                raise SweepError(f"stats.{exc}") from None
        cfg = cls(name, configurations, seeds, dict(st), dict(doc))
        for label in configurations:  # every trial's arguments through train_residual's own parser
            _check_argv(label, cfg.argv(label, seeds[0], Path("checked")))
        return cfg

    @property
    def labels(self) -> list[str]:
        return list(self.configurations)

    def argv(self, label: str, seed: int, out: Path, cpus: int | None = None) -> list[str]:
        """``train_residual`` arguments of the trial (``label``, ``seed``) writing to ``out``."""
        opts = dict(self.configurations[label])
        if cpus is not None:
            opts.setdefault("numba-threads", cpus)
            opts.setdefault("torch-threads", cpus)
        opts.setdefault("no-progress", True)
        return trial_argv(opts) + ["--seed", str(seed), "--out", str(out)]

    def to_dict(self) -> dict:
        return {"name": self.name, "configurations": self.configurations, "seeds": self.seeds, "stats": self.stats}


def _fmt(v: Any) -> str:
    return json.dumps(v, separators=(",", ":")) if isinstance(v, (list, dict)) else str(v)


def _product(grid: Mapping[str, list]) -> list[dict]:
    combos: list[dict] = [{}]
    for key, values in grid.items():
        combos = [{**c, key: v} for c in combos for v in values]
    return combos


def _known_options() -> dict[str, argparse.Action]:
    from .train_residual import build_parser

    return {s[2:]: a for a in build_parser()._actions for s in a.option_strings if s.startswith("--")}


def _options(opts: Any, where: str) -> dict[str, Any]:
    if not isinstance(opts, Mapping):
        raise SweepError(f"{where}: must be a mapping of train_residual options, got {type(opts).__name__}")
    known = _known_options()
    out = {}
    for key, value in opts.items():
        flag = str(key).replace("_", "-")
        if flag in RESERVED:
            raise SweepError(f"{where}.{key}: set by the sweep (seeds: ..., --out); remove it")
        if flag not in known or flag == "help":
            import difflib

            close = difflib.get_close_matches(flag, list(known), n=3)
            raise SweepError(f"{where}: unknown train_residual option {key!r}"
                             + (f"; did you mean {close}?" if close else "; see python -m training.train_residual --help"))
        out[flag] = value
    return out


def _seeds(spec: Any) -> list[int]:
    if isinstance(spec, bool):
        raise SweepError(f"seeds: a count >= 1 or a list of integers >= 0, got {spec!r}")
    if isinstance(spec, int):
        if spec < 1:
            raise SweepError(f"seeds: a count must be >= 1, got {spec}")
        return list(range(spec))
    if not isinstance(spec, list) or not spec or not all(isinstance(s, int) and not isinstance(s, bool) for s in spec):
        raise SweepError(f"seeds: a count >= 1 or a non-empty list of integers, got {spec!r}")
    if any(s < 0 for s in spec):
        raise SweepError(f"seeds: every seed must be >= 0, got {spec}")
    if len(set(spec)) != len(spec):
        raise SweepError(f"seeds: repeated seed(s) in {spec}")
    return list(spec)


def trial_argv(opts: Mapping[str, Any]) -> list[str]:
    """Command-line tokens of train_residual options: ``True`` a bare flag, a list several tokens, a dict JSON."""
    argv: list[str] = []
    for key, value in opts.items():
        if value is None or value is False:
            continue
        argv.append(f"--{key}")
        if value is True:
            continue
        if isinstance(value, list):
            argv += [str(v) for v in value]
        elif isinstance(value, dict):
            argv.append(json.dumps(value))
        else:
            argv.append(str(value))
    return argv


def _check_argv(label: str, argv: list[str]) -> None:
    from .train_residual import parse_args

    err = io.StringIO()
    try:
        with contextlib.redirect_stderr(err):
            parse_args(argv)
    except SystemExit:
        msg = err.getvalue().strip().splitlines()
        raise SweepError(f"configuration {label!r}: {msg[-1] if msg else 'invalid arguments'} "
                         f"(train_residual {' '.join(argv)})") from None


def load_config(path: str | Path) -> SweepConfig:
    """Read a YAML (``.yaml``, ``.yml``) or JSON sweep configuration and check it (:class:`SweepError`)."""
    path = Path(path)
    if not path.is_file():
        raise SweepError(f"CONFIG: no such file {str(path)!r}")
    text = path.read_text()
    if path.suffix in (".yaml", ".yml"):
        try:
            import yaml
        except ImportError as exc:
            raise ImportError("a YAML sweep configuration needs PyYAML (pip install pyyaml)") from exc
        doc = yaml.safe_load(text)
    elif path.suffix == ".json":
        doc = json.loads(text)
    else:
        raise SweepError(f"CONFIG: {str(path)!r} must end in .yaml, .yml or .json")
    return SweepConfig.from_dict(doc, default_name=path.stem)


# ------------------------------------------------------------------ trial
def _run_dir(sweep_dir: Path, label: str, seed: int) -> Path:
    return sweep_dir / "runs" / label.replace("/", "_") / f"s{seed}"


def _trial(config: dict, sweep: SweepConfig, sweep_dir: str, cpus: int) -> dict:
    """One Tune trial: train (configuration, seed) into its run directory and report its summary.

    A run directory that holds ``summary.json`` is a finished run (Tune's
    state was lost, say): it is reported, not retrained.  One without it is
    the remains of an interrupted attempt and is removed first, since
    ``evaluations.csv`` would otherwise gain the new attempt's rows.
    """
    label, seed = config["configuration"], int(config["seed"])
    run_dir = _run_dir(Path(sweep_dir), label, seed)
    summary_file = run_dir / "summary.json"
    if summary_file.is_file():
        summary = json.loads(summary_file.read_text())
    else:
        if run_dir.exists():
            shutil.rmtree(run_dir)
        from .train_residual import main as train

        summary = train(sweep.argv(label, seed, run_dir, cpus))
    (run_dir / "sweep_trial.json").write_text(json.dumps({"configuration": label, "seed": seed,
                                                          "sweep": sweep.name}, indent=2))
    final = summary.get("final_evaluation") or []
    metric = sweep.stats.get("metric", "max_load_error")
    values = [r[metric] for r in final if metric in r]
    worst = (max(values) if stats_mod.lower_is_better(metric) else min(values)) if values else float("nan")
    return {"best_score": float(summary["best_score"]), "timesteps": int(summary["timesteps"]),
            "train_time_s": float(summary["train_time_s"]), f"final_worst_{metric}": float(worst),
            "run_dir": str(run_dir)}


# ------------------------------------------------------------------ sweep
def _worker_env(cpus: int, numba_cache_dir: str | None) -> dict[str, str]:
    env = {"NUMBA_NUM_THREADS": str(cpus), "OMP_NUM_THREADS": str(cpus), "MKL_NUM_THREADS": str(cpus),
           "PYTHONPATH": os.pathsep.join([str(REPO_ROOT)] + [p for p in os.environ.get("PYTHONPATH", "").split(
               os.pathsep) if p])}
    if numba_cache_dir:
        env["NUMBA_CACHE_DIR"] = str(Path(numba_cache_dir).resolve())
    return env


def ray_init_kwargs(address: str | None = None, num_cpus: int = 2, cpus_per_trial: int = 1,
                    numba_cache_dir: str | None = None, verbose: int = 1) -> dict[str, Any]:
    """Arguments of ``ray.init`` for a sweep: the workers' environment (threads, cache, ``PYTHONPATH``).

    Without ``address`` a local instance with ``num_cpus`` CPUs and a small
    (200 MB) object store: trials exchange only a few numbers.  Workers'
    output reaches the driver only with ``verbose > 1``; it is always in
    Ray's session logs.
    """
    kw: dict[str, Any] = {"runtime_env": {"env_vars": _worker_env(cpus_per_trial, numba_cache_dir)},
                          "include_dashboard": False, "log_to_driver": verbose > 1}
    if address is None:
        kw.update(num_cpus=num_cpus, object_store_memory=200 * 1024 ** 2)
    else:
        kw["address"] = address
    return kw


def run_sweep(sweep: SweepConfig, sweep_dir: str | Path, resume: bool = False, address: str | None = None,
              num_cpus: int = 2, cpus_per_trial: int = 1, numba_cache_dir: str | None = None,
              allow_few_seeds: bool | None = None, verbose: int = 1) -> dict:
    """Run (or resume) ``sweep`` under ``sweep_dir`` on Ray Tune and write its rliable table to ``sweep_dir/stats``.

    Parameters
    ----------
    sweep : SweepConfig
        The configurations and seeds (:func:`load_config`).
    sweep_dir : path
        The sweep directory (layout in the module docstring).
    resume : bool
        Restore the Tune experiment in ``sweep_dir/tune`` (``Tuner.restore``):
        finished trials are kept, unfinished and errored ones run again.  The
        configurations and seeds must be those the sweep started with (the
        ``stats`` block may change: the table is recomputed).
    address : str or None
        A running Ray cluster to join (``ray.init(address=...)``); None
        starts a local instance with ``num_cpus`` CPUs.  If Ray is already
        initialised in this process, that instance is used (and left running).
    num_cpus : int
        CPUs of the local instance (>= ``cpus_per_trial``); unused with ``address``.
    cpus_per_trial : int
        CPUs that Tune reserves per trial (>= 1); also each worker's thread count.
    numba_cache_dir : str or None
        ``NUMBA_CACHE_DIR`` for the workers (default: the package's own cache).
    allow_few_seeds : bool or None
        Override ``stats.allow_few_seeds`` of the configuration.
    verbose : int
        Tune's verbosity (0-3).

    Returns
    -------
    dict
        ``{"trials": [...], "stats": <training.stats.summarise document>}``.
    """
    if cpus_per_trial < 1:
        raise SweepError(f"cpus_per_trial: must be >= 1, got {cpus_per_trial}")
    if address is None and num_cpus < cpus_per_trial:
        raise SweepError(f"num_cpus: must be >= cpus_per_trial ({cpus_per_trial}), got {num_cpus}")
    sweep_dir = Path(sweep_dir).resolve()
    tune_dir = sweep_dir / "tune"
    record = sweep_dir / "sweep.json"
    if resume:
        if not tune.Tuner.can_restore(str(tune_dir)):
            raise SweepError(f"--resume: no Ray Tune experiment to restore in {str(tune_dir)!r}")
        stored = json.loads(record.read_text())["sweep"]
        trials_of = ("name", "configurations", "seeds")  # the stats block may change between runs
        if {k: stored.get(k) for k in trials_of} != {k: v for k, v in json.loads(json.dumps(sweep.to_dict())).items()
                                                     if k in trials_of}:
            raise SweepError(f"--resume: the configuration differs from the one {str(record)!r} started with; "
                             "start a new sweep (another --out) to change it")
    elif tune_dir.exists():
        raise SweepError(f"sweep directory {str(sweep_dir)!r} already holds a sweep; pass --resume to continue it "
                         "or choose another --out")
    sweep_dir.mkdir(parents=True, exist_ok=True)
    trials = [{"configuration": c, "seed": s, "run_dir": str(_run_dir(sweep_dir, c, s))}
              for c in sweep.labels for s in sweep.seeds]
    if not resume:
        record.write_text(json.dumps({"sweep": sweep.to_dict(), "source": sweep.source, "trials": trials},
                                     indent=2, default=str))
    started = not ray.is_initialized()
    if started:
        os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")  # no usage report from a sweep (and no network here)
        ray.init(**ray_init_kwargs(address, num_cpus, cpus_per_trial, numba_cache_dir, verbose))
    try:
        trainable = tune.with_resources(
            tune.with_parameters(_trial, sweep=sweep, sweep_dir=str(sweep_dir), cpus=cpus_per_trial),
            {"cpu": cpus_per_trial})
        if resume:
            tuner = tune.Tuner.restore(str(tune_dir), trainable, resume_unfinished=True, restart_errored=True)
        else:
            tuner = tune.Tuner(
                trainable,
                param_space={"configuration": tune.grid_search(sweep.labels), "seed": tune.grid_search(sweep.seeds)},
                run_config=tune.RunConfig(name="tune", storage_path=str(sweep_dir), verbose=verbose),
            )
        results = tuner.fit()
    finally:
        if started:
            ray.shutdown()
    errors = [r for r in results if r.error is not None]
    if errors:
        raise RuntimeError(f"{len(errors)} of {len(results)} trials failed (rerun with --resume), first: "
                           f"{errors[0].config}: {errors[0].error}")
    st = dict(sweep.stats)
    if allow_few_seeds is not None:
        st["allow_few_seeds"] = allow_few_seeds
    metric = st.pop("metric", "max_load_error")
    min_runs = st.pop("min_seeds", stats_mod.MIN_SEEDS)
    groups = stats_mod.group_runs([stats_mod.load_run(t["run_dir"], t["configuration"]) for t in trials])
    doc = stats_mod.summarise(groups, sweep_dir / "stats", metric=metric, min_runs=min_runs, **st)
    return {"trials": [{**t, **r.metrics} for t, r in zip(trials, _ordered(results, trials))], "stats": doc}


def _ordered(results, trials):
    by_key = {(r.config["configuration"], int(r.config["seed"])): r for r in results}
    return [by_key[(t["configuration"], t["seed"])] for t in trials]


# ------------------------------------------------------------------ CLI
def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m training.sweep", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("config", metavar="CONFIG", help="sweep configuration (.yaml, .yml or .json)")
    p.add_argument("--out", default=None, help="sweep directory (default runs/sweeps/<name>)")
    p.add_argument("--resume", action="store_true", help="continue the sweep in --out (Tuner.restore)")
    p.add_argument("--address", default=None, help="join this Ray cluster instead of starting a local one")
    p.add_argument("--num-cpus", type=int, default=2, help="CPUs of the local Ray instance (default 2)")
    p.add_argument("--cpus-per-trial", type=int, default=1, help="CPUs per trial, also its thread count (default 1)")
    p.add_argument("--numba-cache-dir", default=None, help="NUMBA_CACHE_DIR of the workers (default: the package's)")
    p.add_argument("--allow-few-seeds", action="store_true", default=None,
                   help="let the final table use fewer than 5 seeds (a smoke test)")
    p.add_argument("--dry-run", action="store_true", help="check the configuration and list the trials")
    p.add_argument("--verbose", type=int, default=1, choices=(0, 1, 2, 3), help="Ray Tune's verbosity")
    return p


def main(argv: Sequence[str] | None = None) -> dict:
    p = build_parser()
    args = p.parse_args(argv)
    try:
        sweep = load_config(args.config)
        out = Path(args.out or f"runs/sweeps/{sweep.name}")
        if args.dry_run:
            for label in sweep.labels:
                for s in sweep.seeds:
                    print("python -m training.train_residual " + " ".join(sweep.argv(label, s, _run_dir(out, label, s),
                                                                                   args.cpus_per_trial)))
            return {"trials": [{"configuration": c, "seed": s} for c in sweep.labels for s in sweep.seeds]}
        result = run_sweep(sweep, out, args.resume, args.address, args.num_cpus, args.cpus_per_trial,
                           args.numba_cache_dir, args.allow_few_seeds, args.verbose)
    except (SweepError, stats_mod.FewSeedsError) as exc:
        p.error(str(exc))
    print(stats_mod.format_table(result["stats"]))
    print(f"sweep directory {out}; table in {out / 'stats'}")
    return result


if __name__ == "__main__":
    main(sys.argv[1:])
