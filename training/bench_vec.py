"""Measure the training envs' throughput: native batched env vs SB3's DummyVecEnv / SubprocVecEnv.

    python -m training.bench_vec [--steps 1000] [--numba-threads 1 2]

Each variant is the full residual training env (plant PD base, plant scale,
observation scaler, payload randomised 3-10 t) stepped with small random
residual actions; the number is env steps per second (all envs together),
after a warm-up.  Results of our machine: ``results/training/README.md``.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time

import numpy as np


def bench(venv, n_steps: int) -> float:
    venv.seed(0)
    venv.reset()
    rng = np.random.default_rng(0)
    acts = rng.uniform(-0.05, 0.05, (n_steps, venv.num_envs, venv.action_space.shape[0])).astype(np.float32)
    for i in range(min(50, n_steps)):
        venv.step(acts[i])
    t = time.perf_counter()
    for i in range(n_steps):
        venv.step(acts[i])
    return n_steps * venv.num_envs / (time.perf_counter() - t)


def run_one(vec: str, n_envs: int, steps: int) -> float:
    from .common import make_train_env

    venv = make_train_env(vec, n_envs, payload_mass_range=(3000.0, 10000.0), seed=0)
    try:
        return bench(venv, steps)
    finally:
        venv.close()


def main(argv=None):
    p = argparse.ArgumentParser(prog="python -m training.bench_vec", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--steps", type=int, default=1000, help="vector steps per measurement")
    p.add_argument("--numba-threads", type=int, nargs="+", default=[1, 2])
    p.add_argument("--child", nargs=3, metavar=("VEC", "N", "THREADS"), help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.child:
        vec, n, threads = args.child[0], int(args.child[1]), int(args.child[2])
        print(f"{run_one(vec, n, args.steps):.0f}")
        return
    print("| vec env | numba threads | N envs | env steps/s |")
    print("|---|---|---|---|")
    for threads in args.numba_threads:
        for vec, ns in (("native", (1, 4, 8, 16)), ("dummy", (1, 8)), ("subproc", (2, 4))):
            if vec != "native" and threads != args.numba_threads[0]:
                continue  # single envs do not use numba threads
            for n in ns:
                # a fresh process per measurement: numba's thread count is fixed at its first parallel call
                env = dict(os.environ, NUMBA_NUM_THREADS=str(threads))
                out = subprocess.run([sys.executable, "-m", "training.bench_vec", "--steps", str(args.steps),
                                      "--child", vec, str(n), str(threads)], capture_output=True, text=True, env=env)
                rate = out.stdout.strip().splitlines()[-1] if out.returncode == 0 and out.stdout.strip() else "error"
                print(f"| {vec} | {threads if vec == 'native' else '-'} | {n} | {rate} |", flush=True)


if __name__ == "__main__":
    main()
