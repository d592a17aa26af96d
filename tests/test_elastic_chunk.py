"""The elastic plant's vectorised chunk (cpmmc_gym.elastic_batch) against its per-state control step.

The chunk runs the per-state physics (elastic.accelerations_inline) inlined into a loop over a block of
states, which LLVM vectorises; the reference is the scalar single-state kernel
(elastic.elastic_step_kernel, i.e. elastic.control_step).  The same formulas: states and rope reports agree
to rounding (1e-12 relative), status codes, snap counts and slack flags exactly, on taut, slack and snapping
ropes, failing states and states that had failed before, 6 and 9 inputs, chunks of more than one block.
"""

from __future__ import annotations

import numpy as np
import pytest
from numba import njit

from cpmmc_gym.closed_form import N_CONST
from cpmmc_gym.elastic import N_ROPE_ROWS, ROPE_SNAPS, ROPE_STRETCH, elastic_step_kernel
from cpmmc_gym.elastic_batch import elastic_chunk, elastic_step_soa, prepare_block_kernels
from cpmmc_gym.elastic_model import ElasticCPMMCModel
from cpmmc_gym.integrator import fill_constants
from cpmmc_gym.params import CPMMCParams
from cpmmc_gym.status import NO_INTERSECTION, NON_FINITE, OK

N = 150  # three blocks of 64, the last one partial

prepare_block_kernels()  # the chunk's C callables: made on first use (called directly here, not through an env)
N_SUB = 4
DT = 0.01


def batch(luffing, seed=1):
    """States about the equilibrium with random forces, disturbances and loads; the loads of states 20-59
    start above their slack ropes and fall (snaps), those of 60-99 rise (ropes go slack); state 5 has a
    non-positive paid-out length, state 7 a NaN."""
    params = CPMMCParams(cable="elastic", luffing=luffing)
    model = ElasticCPMMCModel(params)
    rng = np.random.default_rng(seed)
    eq, tau0 = model.equilibrium_state(np.array([10.0, 5.0 / np.sin(np.pi / 3), 5.0]))
    q, v = np.tile(eq.q, (N, 1)), np.tile(eq.qdot, (N, 1)) + rng.normal(0.0, 0.05, (N, model.dof))
    P, Pd = np.tile(eq.P, (N, 1)), np.tile(eq.Pdot, (N, 1)) + rng.normal(0.0, 0.05, (N, 3))
    tau = np.tile(np.asarray(tau0), (N, 1)) * rng.uniform(0.0, 2.0, (N, model.dof))
    P[20:60, 2] += 0.03  # slack at the start, falling: the ropes snap taut within the step
    Pd[20:60, 2] = -4.0
    Pd[60:100, 2] = 3.0  # rising: the ropes go slack
    q[5, 3] = -1.0
    q[7, 0] = np.nan
    dist = rng.normal(0.0, 1000.0, (2 * N_SUB + 1, model.dof, N))
    mass = rng.uniform(2000.0, 4000.0, N)
    return params, model, q, v, P, Pd, tau, dist, mass


def reference(params, model, q, v, P, Pd, tau, dist, mass):
    """The single-state kernel state by state: (q, v, P, Pd) (N, .), ropes (N, 4, 3), codes (N,)."""
    out = [np.empty_like(q), np.empty_like(v), np.empty_like(P), np.empty_like(Pd)]
    ropes = np.empty((N, N_ROPE_ROWS, 3))
    codes = np.empty(N, dtype=np.int64)
    for i in range(N):
        codes[i] = elastic_step_kernel(q[i], v[i], P[i], Pd[i], tau[i], np.ascontiguousarray(dist[:, :, i:i + 1]),
                                       mass[i], params.vector(), params.rope_vector(), model.dof == 9, DT, N_SUB,
                                       out[0][i], out[1][i], out[2][i], out[3][i], ropes[i])
    return out, ropes, codes


def assert_close(got, ref, codes):
    """Finite results to 1e-12 of their scale; a failed state's (kept, possibly NaN) values exactly."""
    for g, r in zip(got, ref):
        ok = codes == OK
        scale = np.abs(r[ok]).max()
        np.testing.assert_allclose(g[ok], r[ok], rtol=0, atol=1e-12 * scale)
        np.testing.assert_array_equal(g[~ok], r[~ok])


@pytest.mark.parametrize("luffing", ["fixed", "actuated"])
def test_soa_batch_equals_the_single_state_step(luffing):
    params, model, q, v, P, Pd, tau, dist, mass = batch(luffing)
    (qr, vr, Pr, Pdr), ropes_r, codes_r = reference(params, model, q, v, P, Pd, tau, dist, mass)
    assert codes_r[5] == NO_INTERSECTION and codes_r[7] == NON_FINITE and (np.delete(codes_r, [5, 7]) == OK).all()
    dof = model.dof
    T = lambda a: np.ascontiguousarray(a.T)  # noqa: E731
    qo, vo, Po, Pdo = np.empty((dof, N)), np.empty((dof, N)), np.empty((3, N)), np.empty((3, N))
    ropes = np.empty((N_ROPE_ROWS, 3, N))
    status = np.empty(N, dtype=np.int64)
    elastic_step_soa(T(q), T(v), T(P), T(Pd), T(tau), dist, mass, params.vector(), params.rope_vector(),
                     dof == 9, DT, N_SUB, qo, vo, Po, Pdo, ropes, status)
    np.testing.assert_array_equal(status, codes_r)
    assert_close((qo.T, vo.T, Po.T, Pdo.T), (qr, vr, Pr, Pdr), codes_r)
    got_ropes = ropes.transpose(2, 0, 1)
    ok = codes_r == OK
    for row in range(N_ROPE_ROWS):
        if row == ROPE_SNAPS:
            np.testing.assert_array_equal(got_ropes[:, row], ropes_r[:, row])
        else:
            scale = np.abs(ropes_r[ok, row]).max()
            np.testing.assert_allclose(got_ropes[ok, row], ropes_r[ok, row], rtol=0, atol=1e-12 * scale)
    np.testing.assert_array_equal(got_ropes[:, ROPE_STRETCH] <= 0.0, ropes_r[:, ROPE_STRETCH] <= 0.0)
    # the batch covered taut, slack and snapping ropes
    assert (ropes_r[:, ROPE_STRETCH] <= 0.0).any() and (ropes_r[:, ROPE_STRETCH] > 0.0).any()
    assert (ropes_r[:, ROPE_SNAPS] > 0).any()


@njit
def _run_chunk(x, v, P, Pd, tau, dist, mass, kc, rope, status, actuated, h, n_sub, ropes):
    elastic_chunk(x, v, P, Pd, tau, dist, mass, kc, rope, status, actuated, h, n_sub, ropes)


def test_chunk_carries_states_that_failed_before_and_is_callable_from_numba():
    """A state given a nonzero status keeps its state and code; the others are stepped as the reference."""
    params, model, q, v, P, Pd, tau, dist, mass = batch("fixed", seed=2)
    (qr, vr, Pr, Pdr), _, codes_r = reference(params, model, q, v, P, Pd, tau, dist, mass)
    x, xv = np.zeros((9, N)), np.zeros((9, N))
    x[:6], xv[:6] = q.T, v.T
    Pc, Pdc = np.ascontiguousarray(P.T), np.ascontiguousarray(Pd.T)
    t9 = np.zeros((9, N))
    t9[:6] = tau.T
    d9 = np.zeros((dist.shape[0], 9, N))
    d9[:, :6] = dist
    kc = np.empty((N_CONST, 1))
    fill_constants(params.vector(), kc, 0)
    status = np.zeros(N, dtype=np.int64)
    status[::3] = 99  # failed before: carried unchanged
    x0, Pc0 = x.copy(), Pc.copy()
    ropes = np.empty((N_ROPE_ROWS, 3, N))
    _run_chunk(x, xv, Pc, Pdc, t9, d9, mass, kc, params.rope_vector(), status, False, DT / N_SUB, N_SUB, ropes)
    np.testing.assert_array_equal(status[::3], 99)
    np.testing.assert_array_equal(x[:, ::3], x0[:, ::3])
    np.testing.assert_array_equal(Pc[:, ::3], Pc0[:, ::3])
    stepped = np.ones(N, dtype=bool)
    stepped[::3] = False
    np.testing.assert_array_equal(status[stepped], codes_r[stepped])
    ok = stepped & (codes_r == OK)
    np.testing.assert_allclose(x[:6, ok].T, qr[ok], rtol=0, atol=1e-12 * np.abs(qr[ok]).max())
    np.testing.assert_allclose(Pc[:, ok].T, Pr[ok], rtol=0, atol=1e-12 * np.abs(Pr[ok]).max())
