"""Train a residual policy over a base controller on CPMMC-v0 with stable-baselines3.

    python -m training.train_residual --algo sac --base pd --seed 0 \
        --total-steps 400000 --n-envs 8 --mass-range 3000 10000 --out runs/sac_pd

The agent acts in [-1, 1]^6; each env receives
tau = base(obs, info) + scale * action (:class:`cpmmc_gym.controllers.residual.ResidualRule`),
with ``scale = plant_residual_scale`` of the env's load by default (the winch
entries proportional to m g, so one policy serves every load).  The agent
sees the observation normalised by the fixed, physically scaled
:class:`cpmmc_gym.wrappers.ObservationScaler` (no running statistics; its
numbers are stored in ``policy.json``).

Output directory::

    <out>/best/model.zip, policy.json     lowest evaluation score (max load error + slack)
    <out>/final/model.zip, policy.json    at the end of training
    <out>/checkpoints/*.zip               every --checkpoint-freq timesteps
    <out>/evaluations.csv                 one row per evaluation and load
    <out>/progress.csv, tb/               SB3 logs (CSV; TensorBoard unless --no-tensorboard)
    <out>/summary.json                    command, configuration, training time, best score

Load a policy with ``from training import load_controller`` or give the
directory to ``python -m baselines.benchmark policy:DIR``.
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import shlex
import sys
import time
from pathlib import Path

import numpy as np

from cpmmc_gym.controllers import POLICY_FEATURES, controller_names

from .common import (
    ALGORITHMS,
    PAPER_MASSES,
    TRAIN_ENV_DEFAULTS,
    _algo_class,
    make_train_env,
    save_policy,
    set_threads,
    training_obs_scaler,
)

#: Per-algorithm defaults (overridable on the command line).  Chosen for a
#: 2-core CPU: small networks, one gradient step per vector step.
DEFAULTS = {
    "sac": dict(learning_rate=3e-4, buffer_size=300_000, batch_size=256, gamma=0.99, tau=0.005,
                learning_starts=2000, train_freq=1, gradient_steps=1, net_arch=[256, 256]),
    "td3": dict(learning_rate=1e-3, buffer_size=300_000, batch_size=256, gamma=0.99, tau=0.005,
                learning_starts=2000, train_freq=1, gradient_steps=1, net_arch=[256, 256], action_noise=0.1),
    "ppo": dict(learning_rate=3e-4, n_steps=400, batch_size=800, n_epochs=10, gamma=0.99, gae_lambda=0.95,
                clip_range=0.2, ent_coef=0.0, net_arch=[128, 128], log_std_init=-1.5),
}


def _number(kind, low: float, low_open: bool = False, name: str = "value"):
    """An argparse type: ``kind`` (int or float), finite, >= low (> low if ``low_open``)."""

    def parse(text: str):
        try:
            v = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not {'an integer' if kind is int else 'a number'}") from None
        if kind is float and not math.isfinite(v):
            raise argparse.ArgumentTypeError(f"{text!r} must be finite")
        if v < low or (low_open and v == low):
            raise argparse.ArgumentTypeError(f"{text!r} must be {'>' if low_open else '>='} {low:g}")
        return v

    return parse


POSITIVE_INT = _number(int, 1)
NON_NEGATIVE = _number(float, 0.0)
POSITIVE = _number(float, 0.0, low_open=True)


def _reward_weights(text: str) -> dict:
    try:
        w = json.loads(text)
    except json.JSONDecodeError as exc:
        raise argparse.ArgumentTypeError(f"not JSON: {exc}") from None
    if not isinstance(w, dict):
        raise argparse.ArgumentTypeError(f'must be a JSON object such as \'{{"effort": 0.1}}\', got {text!r}')
    return w


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m training.train_residual", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--algo", choices=ALGORITHMS, default="sac")
    p.add_argument("--base", default="pd",
                   help="base controller under the residual, any spec of the controller registry "
                        f"({', '.join(controller_names())}, ilc:PATH, package.module:Class); frozen during training")
    p.add_argument("--ilc-memory", default=None, help="file written by RobustILC.save (the same as --base ilc:PATH)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--total-steps", type=POSITIVE_INT, default=200_000, help="environment steps (all envs together)")
    p.add_argument("--n-envs", type=POSITIVE_INT, default=8)
    p.add_argument("--mass", type=POSITIVE, default=3000.0, help="payload [kg] without --mass-range")
    p.add_argument("--mass-range", type=POSITIVE, nargs=2, default=None, metavar=("LOW", "HIGH"),
                   help="draw each training episode's payload uniformly in [LOW, HIGH] kg")
    p.add_argument("--scale", choices=("plant", "default", "load"), default="plant",
                   help="size of a unit residual action: plant_residual_scale (winch ~ m g), default_residual_scale, "
                        "or 'load': the action is a load acceleration (3,) of 0.5 g per unit, turned into joint "
                        "forces along the inverse kinematics (cpmmc_gym.controllers.residual.load_residual_map)")
    p.add_argument("--slewing-scale", type=NON_NEGATIVE, default=None,
                   help="slewing entry [N m] of the plant scale (default 1e4): smaller keeps the booms on the load")
    p.add_argument("--slack-penalty", type=NON_NEGATIVE, default=0.0, help="reward penalty per slack step (training only)")
    p.add_argument("--margin-penalty", type=NON_NEGATIVE, default=0.0,
                   help="reward penalty margin_penalty * clip(1 - T_min/T_0, 0, 1) (training only)")
    p.add_argument("--tension-margin", type=POSITIVE, default=0.1,
                   help="T_0 as a fraction of a cable's static share m g / 3 (> 0)")
    p.add_argument("--ent-coef", default=None, help="SAC entropy coefficient, e.g. auto_0.1")
    p.add_argument("--tracking-scale", type=POSITIVE, default=None,
                   help="length [m] of the tracking reward exp(-|e_P|/scale) (env default 0.25)")
    p.add_argument("--reward-weights", type=_reward_weights, default=None,
                   help='JSON dict for the env\'s reward_weights, e.g. \'{"effort": 0.1, "lateral": 0.1}\'')
    p.add_argument("--no-terminate-on-slack", action="store_true", help="train without ending episodes on slack")
    p.add_argument("--cable", choices=("rigid", "elastic"), default="rigid",
                   help="the plant: rigid cables (the paper's) or elastic ropes that go slack and snap taut; "
                        "training and the periodic evaluation run on the same plant")
    g = p.add_argument_group("tasks (issue 9; docs/model.md s. 12)")
    g.add_argument("--tasks", default=None, metavar="SUITE",
                   help="train on a task source: 'train' (the training distribution, a task sampled per episode, "
                        "with model error), 'paper', or a .json suite file; never 'validation' or 'test'")
    g.add_argument("--path", default=None, metavar="FILE",
                   help="train on one path: a JSON or YAML file of 'times' and 'points' (cpmmc_gym.tasks.load_waypoints)")
    g.add_argument("--duration", type=POSITIVE, default=None, help="trial length [s] of the one task (default 4, "
                                                                   "or the path file's last time)")
    g.add_argument("--disturbance-scale", type=NON_NEGATIVE, default=None,
                   help="amplitude scale of the eq. 98 disturbance of the one task (1: the paper's; 0: none)")
    g.add_argument("--disturbance-frequency", type=POSITIVE, default=None,
                   help="frequency scale of the eq. 98 disturbance of the one task (1: the paper's)")
    g.add_argument("--disturbance-noise", type=NON_NEGATIVE, nargs=2, default=None, metavar=("SLEWING", "CABLE"),
                   help="std of the seeded non-repetitive disturbance noise [N m] [N] of the one task")
    g.add_argument("--observation-noise", type=NON_NEGATIVE, default=None,
                   help="std of the seeded observation noise of the one task (observation units)")
    g.add_argument("--preview", type=_number(int, 0), nargs="*", default=None, metavar="H",
                   help="reference preview horizons [control steps] in the observation (default with tasks: "
                        "0 10 25; give no value for none)")
    g.add_argument("--policy-features", nargs="+", choices=POLICY_FEATURES, default=None, metavar="NAME",
                   help="entries appended to the agent's observation (cpmmc_gym.controllers.features): "
                        "'feedforward', what computed torque adds to PD, in residual units")
    g.add_argument("--select-on", default=None, metavar="SUITE",
                   help="suite of the periodic evaluation that selects best/ (default: 'validation' with "
                        "--tasks train, else the training task(s)); never 'test'")
    p.add_argument("--eval-freq", type=POSITIVE_INT, default=20_000,
                   help="timesteps between evaluations (at least one vector step, --n-envs)")
    p.add_argument("--eval-masses", type=POSITIVE, nargs="+", default=[3000.0],
                   help=f"loads [kg] of the periodic evaluation (the sweep is {list(PAPER_MASSES)})")
    p.add_argument("--time-limit", type=POSITIVE, default=None, help="stop after this many minutes of training")
    p.add_argument("--checkpoint-freq", type=POSITIVE_INT, default=100_000,
                   help="timesteps between checkpoints (at least one vector step, --n-envs)")
    p.add_argument("--out", default=None, help="run directory (default runs/<algo>_<base>_s<seed>)")
    p.add_argument("--learning-rate", type=POSITIVE, default=None)
    p.add_argument("--lr-schedule", choices=("constant", "linear"), default="constant",
                   help="linear: decay the learning rate to 0 over the run (steadier late training)")
    p.add_argument("--batch-size", type=POSITIVE_INT, default=None)
    p.add_argument("--gradient-steps", type=POSITIVE_INT, default=None, help="SAC/TD3 gradient steps per vector step")
    p.add_argument("--learning-starts", type=_number(int, 0), default=None)
    p.add_argument("--gamma", type=_number(float, 0.0, low_open=True), default=None)
    p.add_argument("--n-steps", type=POSITIVE_INT, default=None, help="PPO rollout length per env")
    p.add_argument("--n-epochs", type=POSITIVE_INT, default=None, help="PPO epochs per rollout")
    p.add_argument("--log-std-init", type=float, default=None, help="PPO initial log std of the Gaussian policy")
    p.add_argument("--net-arch", type=POSITIVE_INT, nargs="+", default=None)
    p.add_argument("--torch-threads", type=POSITIVE_INT, default=1)
    p.add_argument("--numba-threads", type=POSITIVE_INT, default=1)
    p.add_argument("--no-tensorboard", action="store_true")
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("--verbose", type=int, default=1)
    return p


def parse_args(argv=None) -> argparse.Namespace:
    """Parse and cross-check the arguments; every error names its flag (argparse's exit code 2)."""
    p = build_parser()
    args = p.parse_args(argv)
    if args.gamma is not None and args.gamma > 1:
        p.error(f"argument --gamma: must be in (0, 1], got {args.gamma}")
    if args.mass_range is not None and args.mass_range[0] > args.mass_range[1]:
        p.error(f"argument --mass-range: LOW must be <= HIGH, got {args.mass_range}")
    if args.ilc_memory is not None:
        if args.base not in ("pd", "ilc"):
            p.error(f"argument --ilc-memory: only with --base ilc (got --base {args.base})")
        if args.base == "pd" and "--base" in (argv if argv is not None else sys.argv[1:]):
            p.error("argument --ilc-memory: only with --base ilc (got --base pd)")
        args.base = f"ilc:{args.ilc_memory}"
    elif args.base == "ilc":
        p.error("argument --base: 'ilc' needs a memory: --base ilc:PATH or --ilc-memory PATH")
    if args.eval_freq < args.n_envs:
        p.error(f"argument --eval-freq: must be >= --n-envs ({args.n_envs}), one vector step, got {args.eval_freq}")
    if args.checkpoint_freq < args.n_envs:
        p.error(f"argument --checkpoint-freq: must be >= --n-envs ({args.n_envs}), got {args.checkpoint_freq}")
    if args.slewing_scale is not None and args.scale != "plant":
        p.error("argument --slewing-scale: applies to --scale plant only")
    if args.policy_features and args.scale == "load":
        p.error("argument --policy-features: the features are in units of a joint-space action; --scale load "
                "takes none")
    single_task_flags = [f for f, v in (("--path", args.path), ("--duration", args.duration),
                                        ("--disturbance-scale", args.disturbance_scale),
                                        ("--disturbance-frequency", args.disturbance_frequency),
                                        ("--disturbance-noise", args.disturbance_noise),
                                        ("--observation-noise", args.observation_noise)) if v is not None]
    if args.tasks is not None:
        if args.tasks in ("validation", "test"):
            p.error(f"argument --tasks: {args.tasks!r} is held out (model selection uses 'validation', the report "
                    "'test'); train on 'train', 'paper' or a .json file")
        if single_task_flags:
            p.error(f"argument {single_task_flags[0]}: defines one task; with --tasks the tasks come from the suite")
        if args.mass_range is not None:
            p.error("argument --mass-range: with --tasks the tasks set the loads")
        from cpmmc_gym.tasks import load_suite

        try:
            load_suite(args.tasks)
        except ValueError as exc:
            p.error(f"argument --tasks: {exc}")
    elif single_task_flags and args.mass_range is not None:
        p.error(f"argument --mass-range: {single_task_flags[0]} defines one task of one load (--mass)")
    if args.select_on is not None:
        if args.select_on in ("test", "train"):
            p.error(f"argument --select-on: {args.select_on!r} cannot select a model: 'test' is never seen in "
                    "training or selection, 'train' is the distribution trained on; use 'validation' or a file")
        from cpmmc_gym.tasks import load_suite

        try:
            load_suite(args.select_on)
        except ValueError as exc:
            p.error(f"argument --select-on: {exc}")
    if args.path is not None:
        from cpmmc_gym.tasks import load_waypoints

        try:
            args.waypoints = load_waypoints(args.path)
        except (ValueError, OSError) as exc:
            p.error(f"argument --path: {exc}")
    name, sep, arg = args.base.partition(":")
    if name not in controller_names() and not sep:
        p.error(f"argument --base: unknown controller {args.base!r}; known: {controller_names()}, ilc:PATH, "
                "package.module:Class")
    if name == "ilc" and sep and not Path(arg).exists() and not Path(arg + ".npz").exists():
        p.error(f"argument --base/--ilc-memory: no such ILC memory file {arg!r}")
    return args


def make_model(args, env, run_dir: Path):
    algo = args.algo
    hp = dict(DEFAULTS[algo])
    keys = ["learning_rate", "batch_size", "gamma", "net_arch"]
    keys += ["n_steps", "n_epochs", "log_std_init"] if algo == "ppo" else ["gradient_steps", "learning_starts"]
    for key in keys:
        v = getattr(args, key, None)
        if v is not None:
            hp[key] = v
    if getattr(args, "ent_coef", None) is not None and algo == "sac":
        hp["ent_coef"] = args.ent_coef
    net_arch = hp.pop("net_arch")
    record = {k: v for k, v in hp.items() if k != "action_noise"}
    if getattr(args, "lr_schedule", "constant") == "linear":
        from stable_baselines3.common.utils import LinearSchedule

        lr0 = float(hp["learning_rate"])
        hp["learning_rate"] = LinearSchedule(lr0, 0.0, 1.0)
        record["learning_rate"] = f"linear {lr0:g} -> 0"
    policy_kwargs = {"net_arch": net_arch}
    cls = _algo_class(algo)
    common = dict(seed=args.seed, verbose=0, device="cpu",
                  tensorboard_log=None if args.no_tensorboard else str(run_dir / "tb"))
    if algo == "ppo":
        policy_kwargs["log_std_init"] = hp.pop("log_std_init")
        hp.pop("gradient_steps", None)
        hp.pop("learning_starts", None)
    if algo == "td3":
        from stable_baselines3.common.noise import NormalActionNoise

        sigma = hp.pop("action_noise")
        d = env.action_space.shape[0]
        hp["action_noise"] = NormalActionNoise(np.zeros(d), sigma * np.ones(d))
    model = cls("MlpPolicy", env, policy_kwargs=policy_kwargs, **hp, **common)
    record["net_arch"] = net_arch
    return model, record


def training_tasks(args):
    """The ``task=`` of the training env and its record for ``policy.json``: the ``--tasks`` suite, the one task
    of ``--path``/``--duration``/``--disturbance-*``/``--observation-noise``, or (None, None) for the paper
    trial of ``CPMMC-v0`` (``--mass``, ``--mass-range``)."""
    from cpmmc_gym.tasks import DisturbanceSpec, HelixParameters, Task, load_suite

    if args.tasks is not None:
        suite = load_suite(args.tasks)
        record = {"suite": args.tasks}
        if suite.distribution is not None:
            record["distribution"] = suite.distribution.to_dict()
        return args.tasks, record
    waypoints = getattr(args, "waypoints", None)
    flags = (args.duration, args.disturbance_scale, args.disturbance_frequency, args.disturbance_noise,
             args.observation_noise)
    if waypoints is None and all(v is None for v in flags):
        return None, None
    noise = args.disturbance_noise or (0.0, 0.0)
    task = Task(
        path=waypoints if waypoints is not None else HelixParameters(),
        duration=args.duration or (float(waypoints.times[-1]) if waypoints is not None else 4.0),
        payload_mass=args.mass,
        disturbance=DisturbanceSpec(
            amplitude_scale=1.0 if args.disturbance_scale is None else args.disturbance_scale,
            frequency_scale=1.0 if args.disturbance_frequency is None else args.disturbance_frequency,
            noise_std_slewing=noise[0], noise_std_cable=noise[1], noise_seed=int(args.seed)),
        observation_noise_std=args.observation_noise or 0.0,
    )
    return task, {"task": task.to_dict()}


def git_commit() -> str | None:
    """The repository's HEAD commit (and ``-dirty`` with uncommitted changes), recorded in ``policy.json``."""
    root = Path(__file__).resolve().parent.parent
    try:
        head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True, check=True)
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=root,
                               capture_output=True, text=True, check=True)
    except (OSError, subprocess.CalledProcessError):
        return None
    return head.stdout.strip() + ("-dirty" if dirty.stdout.strip() else "")


def main(argv=None) -> dict:
    args = parse_args(argv)
    command = "python -m training.train_residual " + " ".join(shlex.quote(a) for a in (sys.argv[1:] if argv is None else argv))
    set_threads(args.torch_threads, args.numba_threads)
    from stable_baselines3.common.callbacks import CallbackList, CheckpointCallback
    from stable_baselines3.common.logger import configure

    from .callbacks import EpisodeStatsCallback, PaperTrialEvalCallback, TimeLimitCallback, TqdmCallback

    tag = args.base.replace(":", "-").replace("/", "_").replace(".", "_")
    run_dir = Path(args.out or f"runs/{args.algo}_{tag}_s{args.seed}")
    env_kwargs = {}
    if args.no_terminate_on_slack:
        env_kwargs["terminate_on_slack"] = False
    if args.cable != "rigid":
        env_kwargs["cable"] = args.cable
        if not args.no_terminate_on_slack:
            env_kwargs["terminate_on_slack"] = None  # the elastic plant's default: slack is costed, not terminated
    if args.tracking_scale is not None:
        env_kwargs["tracking_scale"] = args.tracking_scale
    if args.reward_weights is not None:
        env_kwargs["reward_weights"] = args.reward_weights
    task_spec, task_record = training_tasks(args)
    select_on = args.select_on
    if task_spec is not None:
        env_kwargs["task"] = task_spec
        preview = (0, 10, 25) if args.preview is None else tuple(args.preview)
        if preview:
            env_kwargs["reference_preview"] = preview
        if select_on is None:
            select_on = "validation" if args.tasks == "train" else task_spec
    elif args.preview:
        env_kwargs["reference_preview"] = tuple(args.preview)
    scale = {"kind": "load"} if args.scale == "load" else args.scale
    if args.slewing_scale is not None:
        scale = {"kind": "plant", "slewing": args.slewing_scale}
    features = list(args.policy_features or [])
    env = make_train_env(args.n_envs, args.base, scale, args.mass, args.mass_range, args.seed, args.slack_penalty,
                         env_kwargs, args.margin_penalty, args.tension_margin, policy_features=features)
    run_dir.mkdir(parents=True, exist_ok=True)  # only once the arguments and the env are valid
    scaler = training_obs_scaler(env)  # the normalisation the agent is trained on, stored in policy.json
    model, hp = make_model(args, env, run_dir)
    fmt = ["csv"] + ([] if args.no_tensorboard else ["tensorboard"])
    model.set_logger(configure(str(run_dir), fmt))
    config = {
        "algorithm": args.algo,
        "base": args.base,
        "gains": "plant",
        "scale": scale,
        "obs_scaler": scaler.to_dict(),
        **({"policy_features": features} if features else {}),
        "seed": args.seed,
        "total_steps": args.total_steps,
        "n_envs": args.n_envs,
        "git_commit": git_commit(),
        "payload_mass": args.mass,
        "payload_mass_range": args.mass_range,
        "slack_penalty": args.slack_penalty,
        "margin_penalty": args.margin_penalty,
        "tension_margin": args.tension_margin,
        "env_kwargs": {**TRAIN_ENV_DEFAULTS, **{k: v for k, v in env_kwargs.items() if k != "task"}},
        "tasks": task_record,
        "select_on": None if select_on is None else (select_on if isinstance(select_on, str) else "the training task"),
        "hyperparameters": hp,
        "command": command,
    }

    def save_fn(directory, m, extra=None):
        save_policy(directory, m, {**config, **(extra or {})})

    progress = TqdmCallback(args.total_steps, disable=args.no_progress)
    if select_on is not None and not isinstance(select_on, str):  # the one training task
        from cpmmc_gym.tasks import TaskSuite

        select_on = TaskSuite("training task", (select_on,))
    evaluator = PaperTrialEvalCallback(run_dir, args.eval_freq, args.eval_masses, config, save_fn, progress,
                                       verbose=args.verbose, suite=select_on)
    ckpt = CheckpointCallback(max(args.checkpoint_freq // args.n_envs, 1), str(run_dir / "checkpoints"),
                              name_prefix=f"{args.algo}_{tag}")
    limiter = TimeLimitCallback(args.time_limit)
    callbacks = CallbackList([progress, EpisodeStatsCallback(), evaluator, ckpt, limiter])
    t0, cpu0 = time.perf_counter(), time.process_time()
    model.learn(total_timesteps=args.total_steps, callback=callbacks, log_interval=1 if args.algo == "ppo" else 10)
    train_time = time.perf_counter() - t0
    train_cpu_time = time.process_time() - cpu0  # the budget of issue 9 is in CPU time: all threads of this process
    save_fn(run_dir / "final", model, {"train_time_s": train_time})
    env.close()
    result = {
        **config,
        "train_time_s": train_time,
        "train_cpu_time_s": train_cpu_time,
        "timesteps": int(model.num_timesteps),
        "best_score": evaluator.best_score,
        "best_timesteps": evaluator.best_step,
        "stopped_by_time_limit": limiter.stopped_early,
        "final_evaluation": [r for r in evaluator.history if r["timesteps"] == evaluator.history[-1]["timesteps"]],
    }
    with open(run_dir / "summary.json", "w") as f:
        json.dump(result, f, indent=2, default=str)
    if args.verbose:
        print(f"trained {model.num_timesteps} steps in {train_time:.0f} s; best score {evaluator.best_score:.4f} "
              f"at {evaluator.best_step}; saved to {run_dir}", flush=True)
    return result


if __name__ == "__main__":
    main()
