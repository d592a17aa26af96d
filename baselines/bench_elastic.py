"""Elastic vs rigid plant step cost, side by side in one run (issue 10, item 8; docs/model.md s. 10.8).

Kernel-level (no Python validation): one control step of 10 ms per state,
single state (``integrator.rk4_step_kernel`` / ``elastic.elastic_step_kernel``)
and a structure-of-arrays batch of N = 1024 (``rk4_step_soa`` /
``elastic_step_soa``), each at its default sub-steps (rigid 1, elastic by
the rope-mode rule, 4 at the paper's geometry).  Usage:
``NUMBA_NUM_THREADS=2 python -m baselines.bench_elastic``.
"""

from __future__ import annotations

import time

import numba
import numpy as np

from cpmmc_gym import CPMMCModel, CPMMCParams
from cpmmc_gym.elastic import N_ROPE_ROWS, elastic_step_kernel
from cpmmc_gym.elastic_batch import elastic_step_soa, prepare_block_kernels
from cpmmc_gym.integrator import rk4_step_kernel, rk4_step_soa

DT = 0.01


def _best(fn, repeat: int, number: int) -> float:
    fn()
    best = np.inf
    for _ in range(repeat):
        t = time.perf_counter()
        for _ in range(number):
            fn()
        best = min(best, (time.perf_counter() - t) / number)
    return best


def main(n_batch: int = 1024) -> dict:
    prepare_block_kernels()  # elastic_step_soa's C callables (made on first use)
    rigid = CPMMCModel(CPMMCParams())
    el = CPMMCModel(CPMMCParams(cable="elastic"))
    P0 = np.array([10.0, 5.0 / np.sin(np.pi / 3), 6.0])
    s, tau = el.equilibrium_state(P0)
    q0 = rigid.inverse_kinematics(P0)
    tau_r = rigid.gravity_vector(q0)
    n_el = el.plant_substeps(DT, s.q, s.P)
    p, e = el.params.vector(), el.params.rope_vector()
    # single state
    qo, vo = np.empty(6), np.empty(6)
    d_r = np.zeros((3, 6))
    t_rigid = _best(lambda: rk4_step_kernel(q0, np.zeros(6), tau_r, d_r, 3000.0, p, False, DT, 1, qo, vo), 5, 20000)
    Po, Pdo, ropes = np.empty(3), np.empty(3), np.empty((N_ROPE_ROWS, 3))
    d_e = np.zeros((2 * n_el + 1, 6, 1))
    t_el = _best(lambda: elastic_step_kernel(s.q, s.qdot, s.P, s.Pdot, tau, d_e, 3000.0, p, e, False, DT, n_el,
                                             qo, vo, Po, Pdo, ropes), 5, 20000)
    # batch
    n = n_batch
    Q = np.ascontiguousarray(np.repeat(q0[:, None], n, 1))
    V = np.zeros((6, n))
    TR = np.ascontiguousarray(np.repeat(tau_r[:, None], n, 1))
    mass = np.full(n, 3000.0)
    Qo, Vo, st = np.empty((6, n)), np.empty((6, n)), np.empty(n, dtype=np.int64)
    tb_rigid = _best(lambda: rk4_step_soa(Q, V, TR, None, mass, p, False, DT, 1, Qo, Vo, st, numba.get_num_threads()),
                     5, 200) / n
    QE = np.ascontiguousarray(np.repeat(s.q[:, None], n, 1))
    PE = np.ascontiguousarray(np.repeat(s.P[:, None], n, 1))
    PDE = np.zeros((3, n))
    TE = np.ascontiguousarray(np.repeat(tau[:, None], n, 1))
    Po_b, Pdo_b, ropes_b = np.empty((3, n)), np.empty((3, n)), np.empty((N_ROPE_ROWS, 3, n))
    tb_el = _best(lambda: elastic_step_soa(QE, V, PE, PDE, TE, d_e, mass, p, e, False, DT, n_el,
                                           Qo, Vo, Po_b, Pdo_b, ropes_b, st, numba.get_num_threads()), 5, 200) / n
    res = {
        "elastic_substeps": n_el,
        "single_rigid_us": t_rigid * 1e6, "single_elastic_us": t_el * 1e6,
        "batch_rigid_us_per_state": tb_rigid * 1e6, "batch_elastic_us_per_state": tb_el * 1e6,
    }
    print(f"one 10 ms control step per state (rigid 1 RK4 sub-step, elastic {n_el}):")
    print(f"  single state : rigid {res['single_rigid_us']:.3f} us, elastic {res['single_elastic_us']:.3f} us "
          f"(x{t_el / t_rigid:.1f})")
    print(f"  batch N={n}: rigid {res['batch_rigid_us_per_state']:.4f} us/state, elastic "
          f"{res['batch_elastic_us_per_state']:.4f} us/state (x{tb_el / tb_rigid:.1f}); elastic "
          f"{1e-6 / tb_el:.2f} M state-steps/s")
    return res


if __name__ == "__main__":
    main()
