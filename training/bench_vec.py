"""Measure the training env's throughput: stepping alone, and SB3 PPO training on it.

    python -m training.bench_vec [--steps 200] [--ppo-steps 8192] [--numba-threads 1 2] [--envs 8 64 256]

The env is the full residual training env, :func:`training.common.make_train_env`
(:class:`training.vec_env.ResidualVecEnv` over the native vector env: plant PD
base, plant scale, observation scaler, payload randomised 3-10 t, SB3's
``VecMonitor``).  Two numbers per (numba threads, N envs), each in a fresh
process (numba's thread count is fixed at its first parallel call):

* ``step``: env steps per second (all envs together) of ``venv.step`` with
  small random residual actions, after a warm-up;
* ``PPO learn``: env steps per second of ``PPO("MlpPolicy", venv).learn``
  over ``--ppo-steps`` env steps (n_steps = 1024 / N rounded up, so one
  rollout is about 1024 env steps; torch on one thread), the training
  throughput a user sees, network updates included.

Results of our machine: ``results/training/README.md``.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time

import numpy as np


def bench_step(venv, n_steps: int) -> float:
    """Env steps per second of ``venv.step`` (all envs together)."""
    venv.seed(0)
    venv.reset()
    rng = np.random.default_rng(0)
    acts = rng.uniform(-0.05, 0.05, (n_steps, venv.num_envs, venv.action_space.shape[0])).astype(np.float32)
    for i in range(min(20, n_steps)):
        venv.step(acts[i])
    t = time.perf_counter()
    for i in range(n_steps):
        venv.step(acts[i])
    return n_steps * venv.num_envs / (time.perf_counter() - t)


def bench_ppo(venv, total_steps: int) -> float:
    """Env steps per second of a short ``PPO.learn`` on ``venv`` (after one warm-up rollout)."""
    import torch
    from stable_baselines3 import PPO

    torch.set_num_threads(1)
    n_steps = max(8, -(-1024 // venv.num_envs))
    model = PPO("MlpPolicy", venv, n_steps=n_steps, batch_size=256, n_epochs=2, seed=0, verbose=0, device="cpu")
    model.learn(total_timesteps=n_steps * venv.num_envs)  # warm-up: numba dispatch, torch first calls
    t = time.perf_counter()
    model.learn(total_timesteps=total_steps, reset_num_timesteps=False)
    steps = model.num_timesteps - n_steps * venv.num_envs
    return steps / (time.perf_counter() - t)


def run_one(kind: str, n_envs: int, steps: int) -> float:
    from .common import make_train_env

    venv = make_train_env(n_envs, payload_mass_range=(3000.0, 10000.0), seed=0)
    try:
        return bench_step(venv, steps) if kind == "step" else bench_ppo(venv, steps)
    finally:
        venv.close()


def main(argv=None):
    p = argparse.ArgumentParser(prog="python -m training.bench_vec", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--steps", type=int, default=200, help="vector steps per step measurement")
    p.add_argument("--ppo-steps", type=int, default=8192, help="env steps of the timed PPO learn")
    p.add_argument("--numba-threads", type=int, nargs="+", default=[1, 2])
    p.add_argument("--envs", type=int, nargs="+", default=[8, 64, 256])
    p.add_argument("--child", nargs=3, metavar=("KIND", "N", "STEPS"), help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.child:
        kind, n, steps = args.child[0], int(args.child[1]), int(args.child[2])
        print(f"{run_one(kind, n, steps):.0f}")
        return
    print("| numba threads | N envs | step: env steps/s | PPO learn: env steps/s |")
    print("|---|---|---|---|")
    for threads in args.numba_threads:
        for n in args.envs:
            env = dict(os.environ, NUMBA_NUM_THREADS=str(threads))
            rates = []
            for kind, steps in (("step", args.steps), ("ppo", args.ppo_steps)):
                out = subprocess.run([sys.executable, "-m", "training.bench_vec", "--child", kind, str(n), str(steps)],
                                     capture_output=True, text=True, env=env)
                ok = out.returncode == 0 and out.stdout.strip()
                rates.append(out.stdout.strip().splitlines()[-1] if ok else "error: " + out.stderr.strip()[-200:])
            print(f"| {threads} | {n} | {rates[0]} | {rates[1]} |", flush=True)


if __name__ == "__main__":
    main()
