"""Step-rate benchmark of CPMMC-v0 against Gymnasium's reference envs.

    .venv/bin/python -m baselines.bench_env [--repeats 7] [--block 0.25] [--threads 1 2] [--json [PATH]]

Measured side by side, in interleaved repeats (every repeat times one block
of each env in turn, so that a busy machine slows all of them alike), and
summarised by the median over repeats:

* in this process: ``gym.make("CPMMC-v0")`` (the wrapped single env, as
  users make it) with a constant action, the gravity vector at q_d(0);
  ``gym.make("InvertedDoublePendulum-v5")`` (MuJoCo) and
  ``gym.make("Pendulum-v1")`` with a constant zero action; and the single
  env's kernel alone (one :func:`~cpmmc_gym.envs.transition.env_step_kernel`
  call from Python);
* in a fresh subprocess per numba thread count (numba fixes its thread
  count at its first parallel call): the native vector env
  ``gym.make_vec("CPMMC-v0", num_envs=N, vectorization_mode="vector_entry_point")``
  at N = 1024 and 16384, ``record_log`` on, with the default ``copy=True``
  and with ``copy=False``, and at N = 16 (the size of this project's SB3
  trainings, ``copy=True``), interleaved with the single env again, so that
  the ratio vector / single is measured in the same conditions;
* the vector env at N = 1024 **staggered**: its envs' trials spread over
  the trial period in 16 groups (:meth:`VectorBench._stagger`), so that
  neighbouring envs are at different steps and a sixteenth of them ends
  every few steps, as in an RL training's envs (the other rows start and
  end all envs together);
* the elastic plant (``cable="elastic"``, issue 10): the single env in this
  process and the vector env at N = 1024 in each child, beside the rigid ones.

Every env resets when its episode ends; resets (and CPMMC's end-of-trial log
and metrics) are inside the timing.  A vector env's block is a whole number
of its trial periods (the steps from one end of all its trials to the next
under the constant action), so that every block holds its share of the
ends: with blocks shorter than a trial (N = 16384) the median over blocks
would leave the ends out.  The issue's targets are printed beside
the measurements: single env >= 1.0x Pendulum-v1; rigid vector env at
N = 1024, record_log on, >= 5 M env-steps/s and >= 20x the single env.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import time

import gymnasium as gym
import numba
import numpy as np


import cpmmc_gym  # noqa: F401  (registers CPMMC-v0)
from cpmmc_gym.envs import layouts as lay
from cpmmc_gym.envs import transition as tr

VECTOR_N = (1024, 16384)
#: a vector env of the size SB3 trainings use (the configs' ``n-envs: 16``): one chunk, copy=True
SMALL_VECTOR_N = 16

#: the issue's targets (issue 11)
TARGET_SINGLE_OVER_PENDULUM = 1.0
TARGET_VECTOR_RATE = 5.0e6
TARGET_VECTOR_OVER_SINGLE = 20.0
#: issue 10, item 8: the elastic single env >= InvertedDoublePendulum-v5, the elastic vector env at N = 1024
#: >= half the rigid vector env's rate
TARGET_ELASTIC_OVER_IDP = 1.0
TARGET_ELASTIC_VECTOR_OVER_RIGID = 0.5
ELASTIC_VECTOR_N = 1024
#: the staggered vector env's groups of trial phases (:meth:`VectorBench._stagger`)
STAGGER_GROUPS = 16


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

    def __init__(self, name: str, num_envs: int, copy: bool = True, staggered: bool = False, **kwargs):
        self.name = name
        self.env = gym.make_vec("CPMMC-v0", num_envs=num_envs, vectorization_mode="vector_entry_point",
                                record_log=True, copy=copy, **kwargs)
        self.env.reset(seed=0)
        u = self.env.unwrapped if hasattr(self.env, "unwrapped") else self.env
        G = u.model.gravity_vector(u.joint_reference.q[0]).astype(np.float32)
        self.action = np.ascontiguousarray(np.tile(G, (num_envs, 1)))
        self.envs_per_step = num_envs
        self.period = self._trial_period()
        if staggered:
            self._stagger()

    def _stagger(self) -> None:
        """Spread the envs' trials over the trial period: STAGGER_GROUPS groups (env i in group i mod G), each
        restarted period / G steps after the one before, so that neighbouring envs are at different steps
        and a G-th of the envs ends every period / G steps, as in an RL training's envs."""
        u = self.env.unwrapped
        idx = np.arange(self.env.num_envs)
        for g in range(STAGGER_GROUPS):
            for _ in range(self.period // STAGGER_GROUPS):
                self.env.step(self.action)
            u.reset_envs(idx % STAGGER_GROUPS == g)

    def _trial_period(self) -> int:
        """Steps from one end of the trials to the next (all envs start together and end together here)."""
        ends = []
        for k in range(10 * self.env.unwrapped.n_steps + 10):
            _, _, term, trunc, _ = self.env.step(self.action)
            if term.any() or trunc.any():
                ends.append(k)
                if len(ends) == 2:
                    return ends[1] - ends[0]
        raise RuntimeError(f"{self.name}: no two trial ends within {k + 1} steps")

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
    """The single env's step kernel alone (:func:`~cpmmc_gym.envs.transition.env_step_kernel`) called in a loop."""

    def __init__(self, name: str):
        from cpmmc_gym.envs import CPMMCEnv

        self.name = name
        env = CPMMCEnv(record_log=False)
        env.reset(seed=0)
        s = env.setup
        self.env = env
        self.x0 = env._state.copy()
        obs = np.empty(env._n_obs, np.float32)
        row = np.empty(lay.width(s.info_layout))
        self.args = (env._state, gravity_action(env).astype(np.float64), 0, s.disturbance_table,
                     *env._kernel_constants, obs, row, 0.0, *env._log_args)
        self.envs_per_step = 1
        self.block(50)

    def block(self, n: int) -> float:
        state, x0, kernel, args = self.env._state, self.x0, tr.env_step_kernel, self.args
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


def measure(benches, repeats: int, block: float) -> dict[str, list[float]]:
    """Env-steps/s of every bench in each of ``repeats`` interleaved repeats."""
    sizes = [calibrate(b, block) for b in benches]
    # a vector block: a whole number of trial periods, at least one (the ends' share in every block)
    sizes = [max(1, round(n / b.period)) * b.period if hasattr(b, "period") else n for b, n in zip(benches, sizes)]
    rates: dict[str, list[float]] = {b.name: [] for b in benches}
    for _ in range(repeats):
        for b, n in zip(benches, sizes):
            rates[b.name].append(n * b.envs_per_step / b.block(n))
    return rates


def vector_child(repeats: int, block: float) -> dict:
    """The vector measurements of one thread count (run in a subprocess): single env, N = 1024, 16384 and 16."""
    benches = [SingleBench("CPMMC-v0", "CPMMC-v0", action=gravity_action)]
    for n in VECTOR_N:
        benches.append(VectorBench(f"vector N={n}", n))
        benches.append(VectorBench(f"vector N={n} copy=False", n, copy=False))
    benches.append(VectorBench("vector N=1024 staggered", 1024, staggered=True))
    benches.append(VectorBench(f"vector N={SMALL_VECTOR_N}", SMALL_VECTOR_N))
    benches.append(VectorBench(f"elastic vector N={ELASTIC_VECTOR_N}", ELASTIC_VECTOR_N, cable="elastic"))
    rates = measure(benches, repeats, block)
    for b in benches:
        b.env.close()
    return {"threads": numba.get_num_threads(), "rates_all_repeats": rates,
            "rates_env_steps_per_s": {k: statistics.median(v) for k, v in rates.items()}}


def run_vector_children(threads: list[int], repeats: int, block: float) -> dict[int, dict]:
    out = {}
    for t in threads:
        env = dict(os.environ, NUMBA_NUM_THREADS=str(t))
        cmd = [sys.executable, "-m", "baselines.bench_env", "--vector-child", "--repeats", str(repeats),
               "--block", str(block)]
        res = subprocess.run(cmd, capture_output=True, text=True, env=env)
        if res.returncode != 0:
            raise RuntimeError(f"vector benchmark with {t} thread(s) failed:\n{res.stderr}")
        out[t] = json.loads(res.stdout.strip().splitlines()[-1])
    return out


def _row(name: str, r: list[float]) -> str:
    med = statistics.median(r)
    return f"{name:<34} {med:>12.0f} {1e6 / med:>12.3f}   {min(r):>11.0f} - {max(r):<11.0f}"


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=7, help="interleaved repeats (median over them)")
    ap.add_argument("--block", type=float, default=0.25, help="seconds per timed block")
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2], help="numba thread counts of the vector env")
    ap.add_argument("--json", nargs="?", const="-", default=None, metavar="PATH",
                    help="also write the results as JSON (to PATH, or stdout without one)")
    ap.add_argument("--vector-child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.vector_child:
        print(json.dumps(vector_child(args.repeats, args.block)))
        return {}
    start = time.perf_counter()

    benches = [
        SingleBench("CPMMC-v0", "CPMMC-v0", action=gravity_action),
        SingleBench("InvertedDoublePendulum-v5", "InvertedDoublePendulum-v5"),
        SingleBench("Pendulum-v1", "Pendulum-v1"),
        KernelBench("transition kernel only"),
        SingleBench("CPMMC-v0 elastic", "CPMMC-v0", action=gravity_action, cable="elastic"),
    ]
    rates = measure(benches, args.repeats, args.block)
    med = {name: statistics.median(r) for name, r in rates.items()}
    cp, idp, pend, kernel_rate, cp_elastic = (med[b.name] for b in benches)
    vec = run_vector_children(args.threads, args.repeats, args.block)
    elapsed = time.perf_counter() - start

    print(f"cpmmc_gym benchmark  python {platform.python_version()}, numpy {np.__version__}, "
          f"numba {numba.__version__}, gymnasium {gym.__version__}, {os.cpu_count()} CPUs")
    print(f"{args.repeats} interleaved repeats, median (min - max)\n")
    print(f"{'env':<34} {'env-steps/s':>12} {'us/env-step':>12}   {'range (env-steps/s)':>24}")
    for b in benches:
        print(_row(b.name, rates[b.name]))
    ratios = {
        f"CPMMC / Pendulum-v1 (target >= {TARGET_SINGLE_OVER_PENDULUM})": cp / pend,
        "CPMMC / InvertedDoublePendulum-v5": cp / idp,
        f"CPMMC elastic / InvertedDoublePendulum-v5 (target >= {TARGET_ELASTIC_OVER_IDP})": cp_elastic / idp,
    }
    for t, res in vec.items():
        print(f"\nvector env, record_log on, {t} numba thread(s) (a fresh process; single env measured beside it):")
        for name, r in res["rates_all_repeats"].items():
            print(_row(name, r))
        rv = res["rates_env_steps_per_s"]
        single = rv["CPMMC-v0"]
        for n in VECTOR_N:
            ratios[f"vector N={n} / single, {t} thread(s) (target >= {TARGET_VECTOR_OVER_SINGLE:g} at N=1024)"] = (
                rv[f"vector N={n}"] / single)
        ratios[f"vector N={SMALL_VECTOR_N} / single, {t} thread(s)"] = rv[f"vector N={SMALL_VECTOR_N}"] / single
        ratios[f"vector N=1024 [M env-steps/s], {t} thread(s) (target >= {TARGET_VECTOR_RATE / 1e6:g})"] = (
            rv["vector N=1024"] / 1e6)
        ratios[f"vector N=1024 staggered [M env-steps/s], {t} thread(s)"] = rv["vector N=1024 staggered"] / 1e6
        ratios[f"elastic vector N={ELASTIC_VECTOR_N} / rigid vector, {t} thread(s) "
               f"(target >= {TARGET_ELASTIC_VECTOR_OVER_RIGID})"] = (
            rv[f"elastic vector N={ELASTIC_VECTOR_N}"] / rv[f"vector N={ELASTIC_VECTOR_N}"])
    print()
    for name, value in ratios.items():
        print(f"{name:<78} {value:8.2f}")
    n_sub = benches[0].env.unwrapped.setup.n_substeps
    print(f"\nsingle env's kernel alone (RK4 with {n_sub} sub-step(s), one call from Python): "
          f"{1e6 / kernel_rate:.2f} us per env-step")
    print(f"elapsed {elapsed:.1f} s")

    result = {
        "rates_env_steps_per_s": med,
        "rates_all_repeats": rates,
        "vector": {str(t): v for t, v in vec.items()},
        "ratios": ratios,
        "kernel_us_per_env_step": 1e6 / kernel_rate,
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
