"""Speed of the CPMMC plant against a MuJoCo reference, in one run.

Measured side by side, interleaved repeat by repeat (medians reported):

(a) ``gym.make("InvertedDoublePendulum-v5").step`` (MuJoCo), reset when done;
(b) one control step of the 6-input model (dt = 0.01 s, the env's default RK4 sub-steps),
    (b1) called the way the env calls it: the per-state numba kernel
         :func:`cpmmc_gym.integrator.rk4_step_kernel` on preallocated arrays,
    (b2) through the public, validated :meth:`CPMMCModel.step` (one state);
(c) a batch of 1024 states through :meth:`CPMMCModel.step` with (1024, 6)
    arrays (threaded kernel :func:`cpmmc_gym.integrator.rk4_step_soa`),
    reported per state;
(d) the physics kernel alone, per state per RK4 step (one sub-step of 10 ms,
    no disturbance), N = 1024 and 16384, with 1 and 2 numba threads: the
    vectorised kernel :func:`cpmmc_gym.integrator.rk4_step_soa` (chunks of
    :func:`cpmmc_gym.integrator.rk4_chunk`) against two previous algorithms,
    kept only here for the ratios: the same closed form state by state
    without SIMD (threads over states, the per-state
    :func:`cpmmc_gym.closed_form.rk4_substep`, ``_scalar_rk4_step_soa``) and
    M, C, G with a Cholesky solve per stage (``_old_rk4_step_batch``);
(e) :meth:`CPMMCModel.forward_dynamics` on one state and on a (1024, 6)
    batch, per state.

Targets: IDP step / integrator step >= 3 (env path, b1), and single-call time
per state / batch time per state >= 20 (given for both the public single call
b2 and the raw kernel b1; the batch speed-up over the raw kernel is bounded by
numba's thread count).  Issue 11: physics kernel <= 0.05 us per state per RK4
step on 2 threads (6-input plant), forward-dynamics batch >= 20x single per state.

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
from numba import njit, prange

from cpmmc_gym.closed_form import load_column, plant_constants, rk4_substep, store_column
from cpmmc_gym.dynamics import dynamics_terms_kernel
from cpmmc_gym.envs.trial import TrialSetup
from cpmmc_gym.kinematics import NON_FINITE, OK, WORK_ROWS

TARGET_IDP_RATIO = 3.0
TARGET_BATCH_RATIO = 20.0
TARGET_KERNEL_US = 0.05  # issue 11, 2 threads, 6-input plant
BATCH = 1024
KERNEL_BATCHES = (1024, 16384)
DT = 0.01
N_SUBSTEPS = TrialSetup().n_substeps  # the rigid env's default (resolved from None)


# ---------------------------------------------------------------------------
# The previous algorithm (before the closed form), kept only for the ratio:
# M, C, G per RK4 stage and a Cholesky solve, per-state scratch arrays.
@njit(cache=True, nogil=True, error_model="numpy")
def _old_forward_dynamics(q, qdot, tau, mass, p, actuated, scratch, qddot):
    dof = q.shape[0]
    w = WORK_ROWS
    M = scratch[w : w + dof, 0:dof]
    C = scratch[w + 9 : w + 9 + dof, 0:dof]
    J = scratch[w + 18 : w + 21, 0:dof]
    Jdot = scratch[w + 21 : w + 24, 0:dof]
    G = scratch[w + 24, 0:dof]
    rhs = scratch[w + 25, 0:dof]
    st = dynamics_terms_kernel(q, qdot, mass, p, actuated, scratch[0:w], M, C, G,
                               scratch[w + 26, 0:3], scratch[w + 26, 3:6], J, Jdot)
    if st != OK:
        return st
    for a in range(dof):
        acc = tau[a] - G[a]
        for b in range(dof):
            acc -= C[a, b] * qdot[b]
        rhs[a] = acc
    for j in range(dof):  # Cholesky M = L L^T in place, then two triangular solves
        s = M[j, j]
        for k in range(j):
            s -= M[j, k] * M[j, k]
        if not s > 0.0:
            return 6
        d = math.sqrt(s)
        M[j, j] = d
        for i in range(j + 1, dof):
            t = M[i, j]
            for k in range(j):
                t -= M[i, k] * M[j, k]
            M[i, j] = t / d
    for i in range(dof):
        t = rhs[i]
        for k in range(i):
            t -= M[i, k] * qddot[k]
        qddot[i] = t / M[i, i]
    for i in range(dof - 1, -1, -1):
        t = qddot[i]
        for k in range(i + 1, dof):
            t -= M[k, i] * qddot[k]
        qddot[i] = t / M[i, i]
    return OK


@njit(cache=True, nogil=True, error_model="numpy")
def _old_rk4_step(q, qdot, tau, mass, p, actuated, dt, q_out, qdot_out):
    dof = q.shape[0]
    scratch = np.empty((WORK_ROWS + 27, 9))
    buf = np.empty((9, dof))
    x, v, xs, vs, a1, a2, a3, a4, v2 = buf[0], buf[1], buf[2], buf[3], buf[4], buf[5], buf[6], buf[7], buf[8]
    for j in range(dof):
        x[j] = q[j]
        v[j] = qdot[j]
    h = dt
    st = _old_forward_dynamics(x, v, tau, mass, p, actuated, scratch, a1)
    for j in range(dof):
        xs[j] = x[j] + 0.5 * h * v[j]
        vs[j] = v[j] + 0.5 * h * a1[j]
    st |= _old_forward_dynamics(xs, vs, tau, mass, p, actuated, scratch, a2)
    for j in range(dof):
        v2[j] = vs[j]
        xs[j] = x[j] + 0.5 * h * vs[j]
        vs[j] = v[j] + 0.5 * h * a2[j]
    st |= _old_forward_dynamics(xs, vs, tau, mass, p, actuated, scratch, a3)
    for j in range(dof):
        x[j] += h / 6.0 * (v[j] + 2.0 * v2[j] + 2.0 * vs[j])
        xs[j] = q[j] + h * vs[j]
        vs[j] = v[j] + h * a3[j]
    st |= _old_forward_dynamics(xs, vs, tau, mass, p, actuated, scratch, a4)
    for j in range(dof):
        q_out[j] = x[j] + h / 6.0 * vs[j]
        qdot_out[j] = v[j] + h / 6.0 * (a1[j] + 2.0 * a2[j] + 2.0 * a3[j] + a4[j])
        if not (math.isfinite(q_out[j]) and math.isfinite(qdot_out[j])):
            st = NON_FINITE
    return st


@njit(cache=True, nogil=True, parallel=True, error_model="numpy")
def _old_rk4_step_batch(q, qdot, tau, mass, p, actuated, dt, q_out, qdot_out, status):
    for i in prange(q.shape[0]):
        status[i] = _old_rk4_step(q[i], qdot[i], tau[i], mass[i], p, actuated, dt, q_out[i], qdot_out[i])


# The closed form state by state, threads over states, no SIMD: the batch kernel
# before issue 11's vectorisation (same per-state function, another loop).
@njit(cache=True, nogil=True, parallel=True, error_model="numpy")
def _scalar_rk4_step_soa(q, qdot, tau, mass, p, actuated, dt, q_out, qdot_out, status):
    n = q.shape[1]
    zero = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    for c in prange((n + 63) // 64):
        k = plant_constants(p)
        for i in range(c * 64, min(n, (c + 1) * 64)):
            # np.int64: a literal OK would compile rk4_substep once more (Literal[int](0))
            x, v, code = rk4_substep(load_column(q, i, actuated), load_column(qdot, i, actuated), np.int64(OK),
                                     load_column(tau, i, actuated), zero, zero, zero, dt, mass[i], k, actuated)
            store_column(q_out, i, x, actuated)
            store_column(qdot_out, i, v, actuated)
            status[i] = code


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

    # ---- (d) the physics kernels alone, one RK4 step of DT, N states
    from cpmmc_gym.integrator import rk4_step_soa

    max_threads = int(numba.config.NUMBA_NUM_THREADS)
    thread_counts = sorted({1, min(2, max_threads)})
    kernel_benches = {}
    for n_states in KERNEL_BATCHES:
        reps = -(-n_states // BATCH)
        q_aos = np.tile(qb, (reps, 1))[:n_states]
        v_aos = np.tile(qdb, (reps, 1))[:n_states]
        t_aos = np.tile(taub, (reps, 1))[:n_states]
        m_all = np.full(n_states, mass)
        q_soa, v_soa, t_soa = (np.ascontiguousarray(a.T) for a in (q_aos, v_aos, t_aos))
        qo_soa, vo_soa = np.empty_like(q_soa), np.empty_like(v_soa)
        qo_aos, vo_aos = np.empty_like(q_aos), np.empty_like(v_aos)
        st = np.empty(n_states, dtype=np.int64)

        def new_kernel(q_soa=q_soa, v_soa=v_soa, t_soa=t_soa, m_all=m_all, qo=qo_soa, vo=vo_soa, st=st):
            rk4_step_soa(q_soa, v_soa, t_soa, None, m_all, p, False, DT, 1, qo, vo, st, numba.get_num_threads())

        def old_kernel(q_aos=q_aos, v_aos=v_aos, t_aos=t_aos, m_all=m_all, qo=qo_aos, vo=vo_aos, st=st):
            _old_rk4_step_batch(q_aos, v_aos, t_aos, m_all, p, False, DT, qo, vo, st)

        qs_soa, vs_soa = np.empty_like(q_soa), np.empty_like(v_soa)

        def scalar_kernel(q_soa=q_soa, v_soa=v_soa, t_soa=t_soa, m_all=m_all, qo=qs_soa, vo=vs_soa, st=st):
            _scalar_rk4_step_soa(q_soa, v_soa, t_soa, m_all, p, False, DT, qo, vo, st)

        # the two algorithms agree (same RK4 step, two forms of the dynamics)
        new_kernel()
        assert (st == 0).all()
        old_kernel()
        assert (st == 0).all()
        assert np.abs(qo_soa.T - qo_aos).max() < 1e-9 and np.abs(vo_soa.T - vo_aos).max() < 1e-7
        scalar_kernel()
        assert (st == 0).all()
        assert np.abs(qo_soa - qs_soa).max() < 1e-12 and np.abs(vo_soa - vs_soa).max() < 1e-10
        for th in thread_counts:
            kernel_benches[f"kernel_new_N{n_states}_t{th}"] = (new_kernel, n_states, th)
            kernel_benches[f"kernel_scalar_N{n_states}_t{th}"] = (scalar_kernel, n_states, th)
            kernel_benches[f"kernel_old_N{n_states}_t{th}"] = (old_kernel, n_states, th)

    # ---- (e) CPMMCModel.forward_dynamics, one state and a batch
    def fd_single():
        model.forward_dynamics(q0, qd0, tau0)

    def fd_batch():
        model.forward_dynamics(qb, qdb, taub)

    np.testing.assert_allclose(model.forward_dynamics(qb, qdb, taub)[7], model.forward_dynamics(qb[7], qdb[7], taub[7]),
                               rtol=1e-12, atol=1e-12)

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
    default_threads = int(numba.get_num_threads())
    benches = {
        "idp_step": (idp_step, 1, default_threads),
        "kernel_single": (kernel_step, 1, default_threads),
        "public_single": (public_step, 1, default_threads),
        "public_batch": (batch_step, BATCH, default_threads),
        "fd_single": (fd_single, 1, default_threads),
        "fd_batch": (fd_batch, BATCH, default_threads),
    }
    benches.update(kernel_benches)
    info["thread_counts"] = thread_counts
    return benches, info, env


def run(repeats: int, block_s: float) -> dict:
    t_start = time.perf_counter()
    import numba

    benches, info, env = build_benchmarks()
    # warm-up (JIT, caches, MuJoCo) and calibration of the calls per timed block
    counts = {}
    for name, (fn, _, threads) in benches.items():
        numba.set_num_threads(threads)
        _time_per_call(fn, 20)
        counts[name] = _calibrate(fn, block_s)
    samples = {name: [] for name in benches}
    for r in range(repeats):
        order = list(benches)
        if r % 2:
            order.reverse()  # interleave, alternating order against drift
        for name in order:
            fn, per, threads = benches[name]
            numba.set_num_threads(threads)
            samples[name].append(_time_per_call(fn, counts[name]) / per)
    numba.set_num_threads(int(info["numba_threads"]))
    env.close()
    med = {name: statistics.median(v) for name, v in samples.items()}
    spread = {name: (min(v), max(v)) for name, v in samples.items()}
    t_max = max(info["thread_counts"])
    ratios = {
        "fd_single_over_batch": med["fd_single"] / med["fd_batch"],
        **{f"old_over_new_N{n}_t{t}": med[f"kernel_old_N{n}_t{t}"] / med[f"kernel_new_N{n}_t{t}"]
           for n in KERNEL_BATCHES for t in info["thread_counts"]},
        **{f"scalar_over_new_N{n}_t{t}": med[f"kernel_scalar_N{n}_t{t}"] / med[f"kernel_new_N{n}_t{t}"]
           for n in KERNEL_BATCHES for t in info["thread_counts"]},
        "idp_over_kernel": med["idp_step"] / med["kernel_single"],
        "idp_over_public": med["idp_step"] / med["public_single"],
        "public_single_over_batch": med["public_single"] / med["public_batch"],
        "kernel_single_over_batch": med["kernel_single"] / med["public_batch"],
    }
    targets = {
        f"physics kernel <= {TARGET_KERNEL_US} us/state/RK4 step, N {BATCH}, {t_max} threads":
            med[f"kernel_new_N{BATCH}_t{t_max}"] * 1e6 <= TARGET_KERNEL_US,
        "forward_dynamics batch >= 20x single per state": ratios["fd_single_over_batch"] >= TARGET_BATCH_RATIO,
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
        *[(f"(d) rk4_step_soa (closed form, SIMD), N {n}, {t} thr", f"kernel_new_N{n}_t{t}")
          for n in KERNEL_BATCHES for t in res["info"]["thread_counts"]],
        *[(f"(d) closed form state by state (no SIMD), N {n}, {t} thr", f"kernel_scalar_N{n}_t{t}")
          for n in KERNEL_BATCHES for t in res["info"]["thread_counts"]],
        *[(f"(d) previous algorithm (M,C,G+Cholesky), N {n}, {t} thr", f"kernel_old_N{n}_t{t}")
          for n in KERNEL_BATCHES for t in res["info"]["thread_counts"]],
        ("(e) CPMMCModel.forward_dynamics, 1 state", "fd_single"),
        (f"(e) CPMMCModel.forward_dynamics, batch {BATCH}, per state", "fd_batch"),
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
        f"{'measurement':<62} {'median [us]':>12} {'min..max [us]':>18}",
        "-" * 94,
    ]
    for label, key in rows:
        lo, hi = mm[key]
        out.append(f"{label:<62} {med[key] * 1e6:>12.4f} {lo * 1e6:>8.4f}..{hi * 1e6:<8.4f}")
    r = res["ratios"]
    t = res["targets_met"]
    yes = lambda ok: "MET" if ok else "NOT MET"  # noqa: E731
    out += ["", "physics kernel (d) per state per RK4 step, same run: previous algorithms / SIMD closed form:",
            f"  {'':<22} {'SIMD [us]':>10} {'no SIMD / SIMD':>15} {'M,C,G / SIMD':>13}"]
    for n in KERNEL_BATCHES:
        for th in i["thread_counts"]:
            out.append(f"  N {n:>6}, {th} thread(s): {med[f'kernel_new_N{n}_t{th}'] * 1e6:>10.4f} "
                       f"{r[f'scalar_over_new_N{n}_t{th}']:>14.2f}x {r[f'old_over_new_N{n}_t{th}']:>12.2f}x")
    out += ["", "targets (issue 11):"]
    for name, ok in t.items():
        if "physics kernel" in name or "forward_dynamics" in name:
            out.append(f"  {name}: {yes(ok)}")
    out.append(f"  forward_dynamics single / batch per state (e): {r['fd_single_over_batch']:8.1f}x")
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
