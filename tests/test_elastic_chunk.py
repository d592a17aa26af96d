"""The elastic plant's vectorised chunk (cpmmc_gym.elastic_batch) against its per-state control step.

The chunk runs the per-state physics (elastic.accelerations_inline) inlined into a loop over a block of
states, which LLVM vectorises; the reference is the scalar single-state kernel
(elastic.elastic_step_kernel, i.e. elastic.control_step).  The same formulas: states and rope reports agree
to rounding (1e-12 relative), status codes, snap counts and slack flags exactly, on taut, slack and snapping
ropes, failing states and states that had failed before, 6 and 9 inputs, chunks of more than one block.
"""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from numba import njit

from cpmmc_gym.closed_form import N_CONST
from cpmmc_gym.elastic import N_ROPE_ROWS, ROPE_SNAPS, ROPE_STRETCH, elastic_step_kernel
from cpmmc_gym.elastic_batch import ELASTIC_SCRATCH, elastic_chunk, elastic_step_soa, prepare_block_kernels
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
    non-positive paid-out length, state 7 a NaN; state 9 fails in its third sub-step."""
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
    dist[5, 0, 9] = np.nan  # state 9's force is NaN from the third sub-step's midpoint: it fails there
    mass = rng.uniform(2000.0, 4000.0, N)
    return params, model, q, v, P, Pd, tau, dist, mass


def reference(params, model, q, v, P, Pd, tau, dist, mass, plants=None):
    """The single-state kernel state by state: (q, v, P, Pd) (N, .), ropes (N, 4, 3), codes (N,).
    ``plants``: one parameter vector per state (default: ``params``' for all)."""
    out = [np.empty_like(q), np.empty_like(v), np.empty_like(P), np.empty_like(Pd)]
    ropes = np.empty((N, N_ROPE_ROWS, 3))
    codes = np.empty(N, dtype=np.int64)
    for i in range(N):
        p = params.vector() if plants is None else plants[i]
        codes[i] = elastic_step_kernel(q[i], v[i], P[i], Pd[i], tau[i], np.ascontiguousarray(dist[:, :, i:i + 1]),
                                       mass[i], p, params.rope_vector(), model.dof == 9, DT, N_SUB,
                                       out[0][i], out[1][i], out[2][i], out[3][i], ropes[i])
    return out, ropes, codes


def assert_close(got, ref, rows=None):
    """Each array to 1e-12 of its finite values' scale (per column), NaN where NaN: the states of failed
    steps too (their last valid sub-step, rounded as the rest)."""
    for g, r in zip(got, ref):
        scale = np.nanmax(np.abs(r), axis=0)
        np.testing.assert_allclose(g, r, rtol=0, atol=1e-12 * scale.max(), equal_nan=True)


def assert_same_ropes(got_ropes, ropes_r):
    """Rope reports (N, 4, 3): the snap counts and slack flags exactly, tensions and stretches to rounding."""
    for row in range(N_ROPE_ROWS):
        if row == ROPE_SNAPS:
            np.testing.assert_array_equal(got_ropes[:, row], ropes_r[:, row])
        else:
            assert_close([got_ropes[:, row]], [ropes_r[:, row]])
    np.testing.assert_array_equal(got_ropes[:, ROPE_STRETCH] <= 0.0, ropes_r[:, ROPE_STRETCH] <= 0.0)


@pytest.mark.parametrize("luffing", ["fixed", "actuated"])
def test_soa_batch_equals_the_single_state_step(luffing):
    params, model, q, v, P, Pd, tau, dist, mass = batch(luffing)
    (qr, vr, Pr, Pdr), ropes_r, codes_r = reference(params, model, q, v, P, Pd, tau, dist, mass)
    assert codes_r[5] == NO_INTERSECTION and codes_r[7] == NON_FINITE and codes_r[9] == NON_FINITE
    assert (np.delete(codes_r, [5, 7, 9]) == OK).all()
    assert qr[9, 3] != q[9, 3]  # state 9 kept a later sub-step's state, not its start
    dof = model.dof
    T = lambda a: np.ascontiguousarray(a.T)  # noqa: E731
    qo, vo, Po, Pdo = np.empty((dof, N)), np.empty((dof, N)), np.empty((3, N)), np.empty((3, N))
    ropes = np.empty((N_ROPE_ROWS, 3, N))
    status = np.empty(N, dtype=np.int64)
    elastic_step_soa(T(q), T(v), T(P), T(Pd), T(tau), dist, mass, params.vector(), params.rope_vector(),
                     dof == 9, DT, N_SUB, qo, vo, Po, Pdo, ropes, status)
    np.testing.assert_array_equal(status, codes_r)
    assert_close((qo.T, vo.T, Po.T, Pdo.T), (qr, vr, Pr, Pdr))
    assert_same_ropes(ropes.transpose(2, 0, 1), ropes_r)
    # the batch covered taut, slack and snapping ropes
    assert (ropes_r[:, ROPE_STRETCH] <= 0.0).any() and (ropes_r[:, ROPE_STRETCH] > 0.0).any()
    assert (ropes_r[:, ROPE_SNAPS] > 0).any()


@pytest.mark.parametrize("luffing", ["fixed", "actuated"])
def test_the_batch_step_is_the_same_for_every_split_into_parts(luffing):
    """elastic_step_soa splits the batch into parts of whole SIMD blocks, one per thread (``n_parts``):
    every split, more parts than blocks and outputs that alias the inputs give the same bits, and one
    disturbance shared by every state gives what the same disturbance repeated per state gives."""
    params, model, q, v, P, Pd, tau, dist, mass = batch(luffing)
    dof = model.dof
    T = lambda a: np.ascontiguousarray(a.T)  # noqa: E731

    def run(dist, n_parts=None, in_place=False):
        ins = [T(q), T(v), T(P), T(Pd)]
        outs = [a.copy() for a in ins] if in_place else [np.empty_like(a) for a in ins]
        ropes = np.empty((N_ROPE_ROWS, 3, N))
        status = np.full(N, 99, dtype=np.int64)  # the kernel sets every code
        args = (*(outs if in_place else ins), T(tau), dist, mass, params.vector(), params.rope_vector(), dof == 9,
                DT, N_SUB, *outs, ropes, status)
        elastic_step_soa(*args) if n_parts is None else elastic_step_soa(*args, n_parts)
        return (*outs, ropes, status)

    ref = run(dist)  # the default: a part per block
    for n_parts in (1, 2, 1000):
        for got, want in zip(run(dist, n_parts), ref):
            np.testing.assert_array_equal(got, want)
    for got, want in zip(run(dist, 2, in_place=True), ref):
        np.testing.assert_array_equal(got, want)
    one = np.ascontiguousarray(dist[:, :, 11:12])  # state 11's disturbance for every state
    shared = run(one, 2)
    for got, want in zip(shared, run(np.ascontiguousarray(np.repeat(one, N, axis=2)))):
        np.testing.assert_array_equal(got, want)
    np.testing.assert_array_equal(shared[0][:, 11], ref[0][:, 11])


@njit
def _run_chunk(x, v, P, Pd, tau, dist, mass, kc, rope, status, actuated, h, n_sub, ropes):
    elastic_chunk(x, v, P, Pd, tau, dist, mass, kc, rope, status, actuated, h, n_sub, ropes,
                  np.zeros(ELASTIC_SCRATCH))


def test_chunk_with_a_plant_per_state_carries_failed_states_and_is_callable_from_numba():
    """One chunk of 150 states (three blocks), each with its own plant (boom mass and turret inertia,
    model error per env): a state given a nonzero status keeps its state and code; every output of the
    others equals the reference kernel run with that state's plant."""
    params, model, q, v, P, Pd, tau, dist, mass = batch("fixed", seed=2)
    rng = np.random.default_rng(3)
    plants = [params.replace(boom_mass=float(bm), turret_inertia=float(ti)).vector()
              for bm, ti in zip(rng.uniform(1500.0, 2500.0, N), rng.uniform(0.5, 2.0, N) * params.turret_inertia)]
    (qr, vr, Pr, Pdr), ropes_r, codes_r = reference(params, model, q, v, P, Pd, tau, dist, mass, plants)
    x, xv = np.zeros((9, N)), np.zeros((9, N))
    x[:6], xv[:6] = q.T, v.T
    Pc, Pdc = np.ascontiguousarray(P.T), np.ascontiguousarray(Pd.T)
    t9 = np.zeros((9, N))
    t9[:6] = tau.T
    d9 = np.zeros((dist.shape[0], 9, N))
    d9[:, :6] = dist
    kc = np.empty((N_CONST, N))
    for i, p in enumerate(plants):
        fill_constants(p, kc, i)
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
    assert_close((x[:6, stepped].T, xv[:6, stepped].T, Pc[:, stepped].T, Pdc[:, stepped].T),
                 (qr[stepped], vr[stepped], Pr[stepped], Pdr[stepped]))
    assert_same_ropes(ropes.transpose(2, 0, 1)[stepped], ropes_r[stepped])
    # the plants differ enough to matter: the shared plant's result is not this one
    (q_shared, *_), _, _ = reference(params, model, q, v, P, Pd, tau, dist, mass)
    assert np.nanmax(np.abs(q_shared[stepped] - qr[stepped])) > 1e-9


def test_a_fresh_process_runs_the_elastic_batch_without_preparing_it_itself():
    """The chunk's C callables are made on first use: a fresh interpreter that only builds an elastic
    vector env and an elastic model's batch step (nothing else called first) runs both."""
    code = (
        "import numpy as np, cpmmc_gym\n"
        "from cpmmc_gym import CPMMCModel, CPMMCParams\n"
        "from cpmmc_gym.envs import CPMMCVectorEnv\n"
        "env = CPMMCVectorEnv(2, cable='elastic', duration=0.1)\n"
        "env.reset(seed=0)\n"
        "u = env\n"
        "G = u.model.gravity_vector(u.joint_reference.q[0])\n"
        "_, _, term, _, info = env.step(np.tile(G, (2, 1)))\n"
        "assert not term.any() and np.isfinite(info['cable_tensions']).all()\n"
        "m = CPMMCModel(CPMMCParams(cable='elastic'))\n"
        "s, tau = m.equilibrium_state(np.array([10.0, 5.77, 5.0]))\n"
        "S = type(s)(*(np.tile(a, (3, 1)) for a in s))\n"
        "new, rep = m.plant_step(S, np.tile(tau, (3, 1)), 0.01)\n"
        "assert np.isfinite(new.q).all() and (rep.tension > 0).all()\n"
        "print('ok')\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip().endswith("ok")


@pytest.mark.parametrize("luffing", ["fixed", "actuated"])
def test_one_shared_plant_column_equals_the_plant_repeated_per_state(luffing):
    """kc of one column (the block's plant constants read once, before its loop) gives what the same plant
    repeated per state gives (read per state): codes and snap counts exactly, states and ropes to rounding
    (the same arithmetic, which LLVM may regroup differently under 'reassoc'), failures included."""
    params, model, q, v, P, Pd, tau, dist, mass = batch(luffing, seed=4)
    dof = model.dof
    out = []
    for kc in (np.empty((N_CONST, 1)), np.empty((N_CONST, N))):
        for col in range(kc.shape[1]):
            fill_constants(params.vector(), kc, col)
        x, xv = np.zeros((9, N)), np.zeros((9, N))
        x[:dof], xv[:dof] = q.T, v.T
        Pc, Pdc = np.ascontiguousarray(P.T), np.ascontiguousarray(Pd.T)
        t9 = np.zeros((9, N))
        t9[:dof] = tau.T
        d9 = np.zeros((dist.shape[0], 9, N))
        d9[:, :dof] = dist
        status = np.zeros(N, dtype=np.int64)
        ropes = np.empty((N_ROPE_ROWS, 3, N))
        _run_chunk(x, xv, Pc, Pdc, t9, d9, mass, kc, params.rope_vector(), status, luffing == "actuated",
                   DT / N_SUB, N_SUB, ropes)
        out.append((x, xv, Pc, Pdc, ropes, status))
    (x1, v1, P1, Pd1, ropes1, st1), (x2, v2, P2, Pd2, ropes2, st2) = out
    assert (st1 != OK).sum() >= 3 and (st1 == OK).sum() > N // 2
    np.testing.assert_array_equal(st1, st2)
    np.testing.assert_array_equal(ropes1[ROPE_SNAPS], ropes2[ROPE_SNAPS])
    for a, b in ((x1, x2), (v1, v2), (P1, P2), (Pd1, Pd2), (ropes1, ropes2)):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12 * np.nanmax(np.abs(b)))  # NaN where NaN
