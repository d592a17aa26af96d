"""Speed of the CPMMC plant against a MuJoCo reference, in one run.

Measured side by side, interleaved repeat by repeat (medians reported):

(a) ``gym.make("InvertedDoublePendulum-v5").step`` (MuJoCo), reset when done;
(b) one control step of the 6-input model (dt = 0.01 s, the env's default RK4 sub-steps),
    (b1) called the way the env calls it: the per-state numba kernel
         :func:`cpmmc_gym.integrator.rk4_step_kernel` on preallocated arrays,
    (b2) through the public, validated :meth:`CPMMCModel.step` (one state);
(c) a batch of 1024 states through :meth:`CPMMCModel.step` with (1024, 6)
    arrays (threaded kernel :func:`cpmmc_gym.integrator.rk4_step_batch`),
    reported per state.

Targets: IDP step / integrator step >= 3 (env path, b1), and single-call time
per state / batch time per state >= 20 (given for both the public single call
b2 and the raw kernel b1; the batch speed-up over the raw kernel is bounded by
numba's thread count).

Usage: ``python -m baselines.bench_model [--repeats 9] [--json PATH]``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import statistics
import sys
import time

import numpy as np

from cpmmc_gym.envs.trial import TrialSetup

TARGET_IDP_RATIO = 3.0
TARGET_BATCH_RATIO = 20.0
BATCH = 1024
DT = 0.01
N_SUBSTEPS = TrialSetup.n_substeps  # the env's default


def _time_per_call(fn, n: int) -> float:
    """Seconds per call of ``fn`` over ``n`` calls (one timed block)."""
    t0 = time.perf_counter()
    for _ in range(n):
        fn()
    return (time.perf_counter() - t0) / n


def _calibrate(fn, target_s: float) -> int:
    """Number of calls that take about ``target_s`` seconds."""
    n = 1
    while True:
        t = _time_per_call(fn, n) * n
        if t > 0.05 or n >= 1 << 22:
            return max(1, int(math.ceil(n * target_s / max(t, 1e-9))))
        n *= 4


def build_benchmarks():
    import gymnasium as gym
    import numba

    from cpmmc_gym import CPMMCModel, CPMMCParams
    from cpmmc_gym.integrator import rk4_step_kernel

    # ---- (a) MuJoCo InvertedDoublePendulum
    env = gym.make("InvertedDoublePendulum-v5")
    env.reset(seed=0)
    env.action_space.seed(0)
    actions = [env.action_space.sample() for _ in range(256)]
    state = {"k": 0}

    def idp_step():
        k = state["k"] = (state["k"] + 1) & 255
        _, _, terminated, truncated, _ = env.step(actions[k])
        if terminated or truncated:
            env.reset()

    # ---- (b) the 6-input model, one state, near the helix start
    model = CPMMCModel(CPMMCParams(luffing="fixed"))
    P0 = np.array([10.0, 1.0 + 5.0 / math.sin(math.pi / 3.0), 5.0])
    Pd0 = np.array([math.pi / 2.0, 0.0, 2.0])
    q0, qd0, _ = model.joint_trajectory(P0, Pd0)
    tau0 = model.gravity_vector(q0)
    p = model.params.vector()
    mass = float(model.payload_mass)
    dist = np.zeros((2 * N_SUBSTEPS + 1, model.dof))
    q_out = np.empty(model.dof)
    qd_out = np.empty(model.dof)

    def kernel_step():  # what the env does: fixed inputs, preallocated outputs
        rk4_step_kernel(q0, qd0, tau0, dist, mass, p, False, DT, N_SUBSTEPS, q_out, qd_out)

    def public_step():
        model.step(q0, qd0, tau0, dt=DT, n_substeps=N_SUBSTEPS)

    # ---- (c) a batch of 1024 states around the helix
    rng = np.random.default_rng(0)
    t = rng.uniform(0.0, 4.0, BATCH)
    w = math.pi / 2.0
    P = np.column_stack([np.sin(w * t) + 10.0, np.cos(w * t) + 5.0 / math.sin(math.pi / 3.0), 2.0 * t + 5.0])
    Pd = np.column_stack([w * np.cos(w * t), -w * np.sin(w * t), np.full(BATCH, 2.0)])
    qb, qdb, _ = model.joint_trajectory(P, Pd)
    taub = model.gravity_vector(qb)

    def batch_step():
        model.step(qb, qdb, taub, dt=DT, n_substeps=N_SUBSTEPS)

    # sanity: the three integrator paths agree, and the batch is valid
    kernel_step()
    qs, vs = model.step(q0, qd0, tau0, dt=DT, n_substeps=N_SUBSTEPS)
    assert np.array_equal(qs, q_out) and np.array_equal(vs, qd_out), "kernel and public step disagree"
    batch_step()

    info = {
        "numba_threads": int(numba.get_num_threads()),
        "numba_config_threads": int(numba.config.NUMBA_NUM_THREADS),
        "numba_threading_layer": str(numba.threading_layer()),
        "numba_version": numba.__version__,
        "python": platform.python_version(),
        "machine": platform.machine(),
        "cpu_count": os.cpu_count(),
        "load_average_1min_at_start": os.getloadavg()[0] if hasattr(os, "getloadavg") else None,
    }
    benches = {
        "idp_step": (idp_step, 1),
        "kernel_single": (kernel_step, 1),
        "public_single": (public_step, 1),
        "public_batch": (batch_step, BATCH),
    }
    return benches, info, env


def run(repeats: int, block_s: float) -> dict:
    t_start = time.perf_counter()
    benches, info, env = build_benchmarks()
    # warm-up (JIT, caches, MuJoCo) and calibration of the calls per timed block
    counts = {}
    for name, (fn, _) in benches.items():
        _time_per_call(fn, 20)
        counts[name] = _calibrate(fn, block_s)
    samples = {name: [] for name in benches}
    for r in range(repeats):
        order = list(benches)
        if r % 2:
            order.reverse()  # interleave, alternating order against drift
        for name in order:
            fn, per = benches[name]
            samples[name].append(_time_per_call(fn, counts[name]) / per)
    env.close()
    med = {name: statistics.median(v) for name, v in samples.items()}
    spread = {name: (min(v), max(v)) for name, v in samples.items()}
    ratios = {
        "idp_over_kernel": med["idp_step"] / med["kernel_single"],
        "idp_over_public": med["idp_step"] / med["public_single"],
        "public_single_over_batch": med["public_single"] / med["public_batch"],
        "kernel_single_over_batch": med["kernel_single"] / med["public_batch"],
    }
    targets = {
        "idp_over_kernel >= 3 (env path)": ratios["idp_over_kernel"] >= TARGET_IDP_RATIO,
        "idp_over_public >= 3 (public API)": ratios["idp_over_public"] >= TARGET_IDP_RATIO,
        "public_single_over_batch >= 20": ratios["public_single_over_batch"] >= TARGET_BATCH_RATIO,
        "kernel_single_over_batch >= 20": ratios["kernel_single_over_batch"] >= TARGET_BATCH_RATIO,
    }
    return {
        "settings": {"dt": DT, "n_substeps": N_SUBSTEPS, "batch": BATCH, "repeats": repeats,
                     "calls_per_block": counts, "dof": 6},
        "info": info,
        "median_seconds_per_state_step": med,
        "min_max_seconds": spread,
        "ratios": ratios,
        "targets_met": targets,
        "wall_time_s": time.perf_counter() - t_start,
    }


def report(res: dict) -> str:
    med = res["median_seconds_per_state_step"]
    mm = res["min_max_seconds"]
    rows = [
        ("(a) InvertedDoublePendulum-v5 env.step (MuJoCo)", "idp_step"),
        ("(b1) rk4_step_kernel, 1 state (env path)", "kernel_single"),
        ("(b2) CPMMCModel.step, 1 state (public)", "public_single"),
        (f"(c) CPMMCModel.step, batch {BATCH}, per state", "public_batch"),
    ]
    s = res["settings"]
    i = res["info"]
    out = [
        f"CPMMC model benchmark: 6-input model, dt = {s['dt']} s, {s['n_substeps']} RK4 sub-steps; "
        f"median of {s['repeats']} interleaved repeats",
        f"numba {i['numba_version']}: {i['numba_threads']} threads "
        f"(NUMBA_NUM_THREADS = {i['numba_config_threads']}, layer {i['numba_threading_layer']}); "
        f"python {i['python']} on {i['machine']}, {i['cpu_count']} CPUs, "
        f"1-min load average at start {i['load_average_1min_at_start']}",
        "",
        f"{'measurement':<52} {'median [us]':>12} {'min..max [us]':>18}",
        "-" * 84,
    ]
    for label, key in rows:
        lo, hi = mm[key]
        out.append(f"{label:<52} {med[key] * 1e6:>12.3f} {lo * 1e6:>8.3f}..{hi * 1e6:<8.3f}")
    r = res["ratios"]
    t = res["targets_met"]
    yes = lambda ok: "MET" if ok else "NOT MET"  # noqa: E731
    out += [
        "",
        "ratios:",
        f"  IDP step / integrator step, env path (a/b1)      {r['idp_over_kernel']:8.2f}x  "
        f"target >= {TARGET_IDP_RATIO:g}x: {yes(t['idp_over_kernel >= 3 (env path)'])}",
        f"  IDP step / integrator step, public call (a/b2)   {r['idp_over_public']:8.2f}x  "
        f"target >= {TARGET_IDP_RATIO:g}x: {yes(t['idp_over_public >= 3 (public API)'])}",
        f"  public single call / batch per state (b2/c)      {r['public_single_over_batch']:8.2f}x  "
        f"target >= {TARGET_BATCH_RATIO:g}x: {yes(t['public_single_over_batch >= 20'])}",
        f"  raw kernel single call / batch per state (b1/c)  {r['kernel_single_over_batch']:8.2f}x  "
        f"target >= {TARGET_BATCH_RATIO:g}x: {yes(t['kernel_single_over_batch >= 20'])}",
        f"  (b1/c is bounded by the thread count, {i['numba_threads']}, since both run the same per-state kernel)",
        "",
        f"wall time {res['wall_time_s']:.1f} s",
    ]
    return "\n".join(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=9, help="interleaved repeats (median reported)")
    ap.add_argument("--block", type=float, default=0.25, help="seconds per timed block")
    ap.add_argument("--json", metavar="PATH", help="also write the figures to this JSON file")
    args = ap.parse_args(argv)
    if args.repeats < 1 or not args.block > 0:
        ap.error("--repeats must be >= 1 and --block > 0")
    res = run(args.repeats, args.block)
    print(report(res))
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(res, fh, indent=2)
        print(f"figures written to {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
