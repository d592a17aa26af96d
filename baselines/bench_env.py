"""Step-rate benchmark of CPMMC-v0 against Gymnasium's reference envs.

    .venv/bin/python -m baselines.bench_env [--repeats 7] [--block 0.25] [--json [PATH]]

Measured side by side in one process, in interleaved repeats (every repeat
times one block of each env in turn, so that a busy machine slows all of them
alike), and summarised by the median over repeats:

* ``gym.make("CPMMC-v0")`` (the wrapped single env, as users make it) with a
  constant action, the gravity vector at q_d(0);
* ``gym.make("InvertedDoublePendulum-v5")`` (MuJoCo) and
  ``gym.make("Pendulum-v1")`` with a constant zero action;
* the native vector env ``gym.make_vec("CPMMC-v0", num_envs=N,
  vectorization_mode="vector_entry_point")`` at N = 1024 (env-steps per second).

Every env resets when its episode ends; resets (and CPMMC's end-of-trial log
and metrics) are inside the timing.  Targets: CPMMC >= 1.0x IDP (stretch:
>= 0.5x Pendulum); vector at N = 1024 >= 20x the single env.  The vector
ratio is bounded by the machine: it cannot exceed about
``threads x (single step time) / (physics kernel time per env-step)``; the
script prints that bound from its own measurements.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time

import gymnasium as gym
import numba
import numpy as np

from cpmmc_gym.envs.trial import TrialSetup

import cpmmc_gym  # noqa: F401  (registers CPMMC-v0)
from cpmmc_gym.envs import transition as tr

VECTOR_N = 1024


class SingleBench:
    """Steps one wrapped env with a constant action, resetting at episode ends."""

    def __init__(self, name: str, env_id: str, action=None, **kwargs):
        self.name = name
        self.env = gym.make(env_id, **kwargs)
        self.env.reset(seed=0)
        self.env.action_space.seed(0)
        self.action = np.zeros(self.env.action_space.shape, np.float32) if action is None else action(self.env)
        self.envs_per_step = 1
        self.block(50)  # warm up (numba dispatch, MuJoCo caches)

    def block(self, n: int) -> float:
        env, a = self.env, self.action
        t0 = time.perf_counter()
        for _ in range(n):
            _, _, terminated, truncated, _ = env.step(a)
            if terminated or truncated:
                env.reset()
        return time.perf_counter() - t0


class VectorBench:
    """Steps the native vector env (NEXT_STEP autoreset) with a constant action."""

    def __init__(self, name: str, num_envs: int):
        self.name = name
        self.env = gym.make_vec("CPMMC-v0", num_envs=num_envs, vectorization_mode="vector_entry_point")
        self.env.reset(seed=0)
        u = self.env.unwrapped if hasattr(self.env, "unwrapped") else self.env
        G = u.model.gravity_vector(u.joint_reference.q[0]).astype(np.float32)
        self.action = np.ascontiguousarray(np.tile(G, (num_envs, 1)))
        self.envs_per_step = num_envs
        self.block(3)

    def block(self, n: int) -> float:
        env, a = self.env, self.action
        t0 = time.perf_counter()
        for _ in range(n):
            env.step(a)
        return time.perf_counter() - t0


def gravity_action(env):
    u = env.unwrapped
    return u.model.gravity_vector(u.joint_reference.q[0]).astype(np.float32)


class KernelBench:
    """The physics alone: the single env's transition kernel called in a loop (no env, no info)."""

    def __init__(self, name: str):
        from cpmmc_gym.envs import CPMMCEnv

        self.name = name
        env = CPMMCEnv(record_log=False)
        env.reset(seed=0)
        s = env.setup
        self.env = env
        self.x0 = env._state.copy()
        obs = np.empty(env._n_obs, np.float32)
        rs, rp = np.empty(env._w_state), np.empty(env._w_step)
        self.args = (env._state, gravity_action(env).astype(np.float64), 0, s.disturbance_table, s.ref_table,
                     env._mass, env._p, env._actuated, s.settings, s.action_limit, s.obs_low, s.obs_high,
                     env._scratch, obs, rs, rp)
        self.envs_per_step = 1
        self.block(50)

    def block(self, n: int) -> float:
        state, x0, kernel, args = self.env._state, self.x0, tr.transition_kernel, self.args
        t0 = time.perf_counter()
        for _ in range(n):
            state[:] = x0  # always the first step of the trial
            kernel(*args)
        return time.perf_counter() - t0


def calibrate(bench, target_s: float) -> int:
    """Steps per block so that one block lasts about ``target_s``."""
    n = 10
    while True:
        dt = bench.block(n)
        if dt >= 0.05 or n >= 1_000_000:
            return max(1, int(n * target_s / dt))
        n *= 4


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=7, help="interleaved repeats (median over them)")
    ap.add_argument("--block", type=float, default=0.25, help="seconds per timed block")
    ap.add_argument("--json", nargs="?", const="-", default=None, metavar="PATH",
                    help="also write the results as JSON (to PATH, or stdout without one)")
    args = ap.parse_args(argv)
    start = time.perf_counter()

    benches = [
        SingleBench("CPMMC-v0", "CPMMC-v0", action=gravity_action),
        SingleBench("InvertedDoublePendulum-v5", "InvertedDoublePendulum-v5"),
        SingleBench("Pendulum-v1", "Pendulum-v1"),
        VectorBench(f"CPMMC-v0 vector N={VECTOR_N}", VECTOR_N),
        KernelBench("transition kernel only"),
    ]
    sizes = [calibrate(b, args.block) for b in benches]
    rates: dict[str, list[float]] = {b.name: [] for b in benches}
    for _ in range(args.repeats):
        for b, n in zip(benches, sizes):
            rates[b.name].append(n * b.envs_per_step / b.block(n))
    med = {name: statistics.median(r) for name, r in rates.items()}
    cp, idp, pend, vec, kernel_rate = (med[b.name] for b in benches)
    kernel = 1.0 / kernel_rate
    threads = numba.get_num_threads()
    ratios = {
        "CPMMC / InvertedDoublePendulum (target >= 1.0)": cp / idp,
        "CPMMC / (0.5 x Pendulum) (stretch >= 1.0)": cp / (0.5 * pend),
        f"vector N={VECTOR_N} / single CPMMC (target >= 20)": vec / cp,
    }
    bound = threads * (1.0 / cp) / kernel
    elapsed = time.perf_counter() - start

    print(f"cpmmc_gym benchmark  python {platform.python_version()}, numpy {np.__version__}, "
          f"numba {numba.__version__} ({threads} threads), gymnasium {gym.__version__}, {os.cpu_count()} CPUs")
    print(f"{args.repeats} interleaved repeats, median (min - max)\n")
    print(f"{'env':<30} {'env-steps/s':>12} {'us/env-step':>12}   {'range (env-steps/s)':>24}")
    for b in benches:
        r = rates[b.name]
        print(f"{b.name:<30} {med[b.name]:>12.0f} {1e6 / med[b.name]:>12.2f}   {min(r):>11.0f} - {max(r):<11.0f}")
    print()
    for name, value in ratios.items():
        print(f"{name:<52} {value:6.2f}x")
    n_sub = TrialSetup.n_substeps
    print(f"\nphysics alone (transition kernel, RK4 with {n_sub} sub-step(s) = {4 * n_sub} dynamics evaluations): "
          f"{kernel * 1e6:.2f} us per env-step")
    print(f"machine bound on the vector ratio: {threads} threads x {1e6 / cp:.1f} us / {kernel * 1e6:.1f} us "
          f"= {bound:.1f}x")
    print(f"elapsed {elapsed:.1f} s")

    result = {
        "rates_env_steps_per_s": med,
        "rates_all_repeats": rates,
        "ratios": ratios,
        "kernel_us_per_env_step": kernel * 1e6,
        "vector_ratio_machine_bound": bound,
        "numba_threads": threads,
        "cpu_count": os.cpu_count(),
        "repeats": args.repeats,
        "elapsed_s": elapsed,
    }
    if args.json is not None:
        text = json.dumps(result, indent=2)
        if args.json == "-":
            print(text)
        else:
            with open(args.json, "w") as f:
                f.write(text + "\n")
    for b in benches:
        b.env.close()
    return result


if __name__ == "__main__":
    main(sys.argv[1:])
