"""The vectorised chunk kernel (cpmmc_gym.integrator.rk4_chunk) against the per-state
kernel rk4_step_kernel, state by state, both variants:

* with and without disturbance, one and several sub-steps;
* per-state plant constants (boom mass, turret inertia) and payload masses;
* states that fail (NaN/Inf inputs, cable length <= 0, cylinder outside its
  range, a failure during the step) get the same status code and keep the
  same last valid state; states failed on input are carried unchanged;
* chunk widths that are not multiples of the SIMD block, and a (9, C) array
  called from another numba kernel with fill_constants.
"""

from __future__ import annotations

import ctypes
import dataclasses

import numpy as np
import pytest
from numba import njit

from cpmmc_gym import CPMMCParams
from cpmmc_gym.integrator import MOTION_SCRATCH, N_CONST, RK4_SCRATCH, fill_constants, rk4_chunk, rk4_step_kernel
from cpmmc_gym.kinematics import NON_FINITE, OK
from conftest import random_qdot
from test_closed_form import bad_states, random_states


def _plants(model, n, rng):
    """n parameter vectors: the model's plant with the boom mass and turret inertia changed per state."""
    base = model.params
    out = []
    for _ in range(n):
        pr = dataclasses.replace(base, boom_mass=base.boom_mass * rng.uniform(0.7, 1.3),
                                 turret_inertia=base.turret_inertia * rng.uniform(0.5, 2.0))
        out.append(pr.vector())
    return np.array(out)


def _soa9(a, dof):
    """(N, dof) -> (9, N), rows dof..8 filled with garbage the 6-input kernel must not read."""
    out = np.full((9, a.shape[0]), 123.0)
    out[:dof] = a.T
    return out


def _reference(q, qd, tau, dist, mass, plants, act, h, n_substeps):
    """rk4_step_kernel state by state: (q_out, v_out, codes)."""
    n, dof = q.shape
    qo, vo, codes = np.empty((n, dof)), np.empty((n, dof)), np.empty(n, dtype=np.int64)
    for k in range(n):
        d = np.zeros((2 * n_substeps + 1, dof)) if dist is None else dist[k]
        codes[k] = rk4_step_kernel(q[k], qd[k], tau[k], d, mass[k], plants[k], act, h * n_substeps, n_substeps,
                                   qo[k], vo[k])
    return qo, vo, codes


def _run_chunk(q, qd, tau, dist, mass, plants, act, h, n_substeps, status=None):
    n, dof = q.shape
    x, v, t = _soa9(q, dof), _soa9(qd, dof), _soa9(tau, dof)
    kc = np.empty((N_CONST, n))
    for k in range(n):
        fill_constants(plants[k], kc, k)
    d = None
    if dist is not None:
        d = np.zeros((dist.shape[1], 9, n))
        d[:, :dof] = dist.transpose(1, 2, 0)
    st = np.zeros(n, dtype=np.int64) if status is None else status.copy()
    rk4_chunk(x, v, t, d, mass.copy(), kc, st, act, h, n_substeps, np.zeros(RK4_SCRATCH))
    return x[:dof].T, v[:dof].T, st


def _assert_same(model, got, ref, rtol=1e-12):
    """Same codes; states within rtol of the reference relative to each state's largest entry
    (exactly equal where the reference is not finite: a state that failed on a NaN keeps it)."""
    qg, vg, sg = got
    qr, vr, sr = ref
    np.testing.assert_array_equal(sg, sr)
    for g, r in ((qg, qr), (vg, vr)):
        finite = np.isfinite(r)
        np.testing.assert_array_equal(g[~finite], r[~finite])
        scale = np.where(finite, np.abs(r), 0.0).max(axis=1, keepdims=True) + 1e-300
        with np.errstate(invalid="ignore"):
            err = np.abs(np.where(finite, g - r, 0.0))
        bad = np.argwhere(err > rtol * scale)
        assert len(bad) == 0, (bad[:5], err[tuple(bad[0])], r[bad[0][0]], g[bad[0][0]], sr[bad[0][0]])


@pytest.mark.parametrize("n_substeps", [1, 3])
@pytest.mark.parametrize("disturbed", [False, True])
def test_chunk_equals_single_state_kernel(model, configs, rng, n_substeps, disturbed):
    q, qd, tau, mass = random_states(model, configs, rng)
    n = len(q)  # not a multiple of the SIMD block
    plants = _plants(model, n, rng)
    act = model.params.luffing == "actuated"
    dist = rng.standard_normal((n, 2 * n_substeps + 1, model.dof)) * 300.0 if disturbed else None
    h = 0.01 / n_substeps
    ref = _reference(q, qd, tau, dist, mass, plants, act, h, n_substeps)
    assert (ref[2] == OK).all()
    _assert_same(model, _run_chunk(q, qd, tau, dist, mass, plants, act, h, n_substeps), ref)
    # the plant constants and masses really are per state: one plant for all gives other results
    q1, _, _ = _run_chunk(q, qd, tau, dist, mass, np.repeat(plants[:1], n, axis=0), act, h, n_substeps)
    assert np.abs(q1 - ref[0]).max() > 1e-9


def test_chunk_failures_match_single_state_kernel(model, configs, rng):
    act = model.params.luffing == "actuated"
    cases = bad_states(model, configs[0])
    n_bad = len(cases)
    n = 3 * n_bad + 70  # spans two SIMD blocks
    q = np.repeat(configs[:1], n, axis=0) + np.c_[rng.uniform(-0.02, 0.02, (n, 3)), np.zeros((n, model.dof - 3))]
    qd = random_qdot(rng, model.dof, n)
    idx = rng.choice(n, n_bad, replace=False)
    for k, (qb, vb, _) in zip(idx, cases):
        q[k], qd[k] = qb, vb
    tau = np.tile(model.gravity_vector(configs[0]), (n, 1))
    tau[-5:, 3:6] -= 3e6  # winches reeling in hard: these fail during the step (several sub-steps)
    mass = rng.uniform(2000.0, 10000.0, n)
    plants = _plants(model, n, rng)
    for n_substeps, h in ((2, 0.005), (200, 0.005)):
        dist = rng.standard_normal((n, 2 * n_substeps + 1, model.dof)) * 100.0
        ref = _reference(q, qd, tau, dist, mass, plants, act, h, n_substeps)
        for k, (_, _, code) in zip(idx, cases):
            assert ref[2][k] == code
        if n_substeps == 200:
            assert (ref[2][-5:] != OK).all()
        # 200 sub-steps of a violent motion: the rounding differences of the vectorised and
        # the scalar code (fastmath regrouping) grow to ~1e-10 of the state by the end
        _assert_same(model, _run_chunk(q, qd, tau, dist, mass, plants, act, h, n_substeps), ref,
                     rtol=1e-12 if n_substeps == 2 else 1e-8)


def test_accelerations_not_finite_in_any_stage_fail_as_in_the_single_state_kernel(model, configs, rng):
    """A finite state whose q_ddot is not finite in one stage (an infinite or NaN winch force in the
    disturbance of stage 1, of stages 2-3 or of stage 4 only: the kernels do not check the force) fails
    with NON_FINITE and keeps its start, as in the per-state kernel.  The block's stages do not check
    q_ddot's finiteness themselves (``accelerations``' ``check_result``): the next stage's input check, or
    the step's end, reports it.  (A finite force near the largest double is no test of this: whether q_ddot
    overflows then depends on how the compiler grouped the sums.)"""
    q, qd, tau, mass = random_states(model, configs, rng, n_copies=1)
    n = len(q)
    act = model.params.luffing == "actuated"
    plants = np.tile(model.params.vector(), (n, 1))
    dist = np.zeros((n, 3, model.dof))
    bad = {3: 0, 8: 1, 13: 2, 18: 0, 23: 1, 28: 2}  # state: disturbance row (t, t + h/2, t + h)
    for k, row in bad.items():
        dist[k, row, 3 + k % 3] = -np.inf if k < 18 else np.nan
    ref = _reference(q, qd, tau, dist, mass, plants, act, 0.01, 1)
    for k in bad:
        assert ref[2][k] == NON_FINITE
    assert (np.delete(ref[2], list(bad)) == OK).all()
    got = _run_chunk(q, qd, tau, dist, mass, plants, act, 0.01, 1)
    _assert_same(model, got, ref)
    for k in bad:
        np.testing.assert_array_equal(got[0][k], q[k])


def test_chunk_carries_states_that_failed_before(model, configs, rng):
    q, qd, tau, mass = random_states(model, configs, rng, n_copies=1)
    n = len(q)
    plants = np.repeat(model.params.vector()[None], n, axis=0)
    act = model.params.luffing == "actuated"
    status = np.zeros(n, dtype=np.int64)
    status[::3] = NON_FINITE
    qg, vg, sg = _run_chunk(q, qd, tau, None, mass, plants, act, 0.01, 2, status)
    np.testing.assert_array_equal(sg, status)
    np.testing.assert_array_equal(qg[::3], q[::3])
    np.testing.assert_array_equal(vg[::3], qd[::3])
    ref = _reference(q, qd, tau, None, mass, plants, act, 0.01, 2)
    keep = status == OK
    assert (np.abs(qg[keep] - ref[0][keep]) <= 1e-12 * np.abs(ref[0][keep]).max()).all()


@njit(cache=True)
def _chunk_from_numba(p_all, x, v, tau, mass, status, actuated, h, n_substeps):
    """What an env kernel does: per-state constants from each state's parameter vector, then one chunk."""
    n = x.shape[1]
    kc = np.empty((N_CONST, n))
    for i in range(n):
        fill_constants(p_all[i], kc, i)
    rk4_chunk(x, v, tau, None, mass, kc, status, actuated, h, n_substeps, np.zeros(RK4_SCRATCH))


def test_chunk_is_callable_from_numba(model, configs, rng):
    q, qd, tau, mass = random_states(model, configs, rng, n_copies=1)
    n = len(q)
    plants = _plants(model, n, rng)
    act = model.params.luffing == "actuated"
    x, v, t = _soa9(q, model.dof), _soa9(qd, model.dof), _soa9(tau, model.dof)
    st = np.zeros(n, dtype=np.int64)
    _chunk_from_numba(plants, x, v, t, mass, st, act, 0.005, 2)
    ref = _reference(q, qd, tau, None, mass, plants, act, 0.005, 2)
    _assert_same(model, (x[: model.dof].T, v[: model.dof].T, st), ref)


def test_fill_constants_are_the_plant_constants():
    from cpmmc_gym.closed_form import plant_constants

    p = CPMMCParams(luffing="actuated", boom_mass=2500.0).vector()
    kc = np.zeros((N_CONST, 3))
    fill_constants(p, kc, 1)
    np.testing.assert_array_equal(kc[:, 1], np.array(plant_constants(p)))
    assert (kc[:, [0, 2]] == 0.0).all()


def test_load_motion_chunk_equals_the_per_state_load_motion(model, configs, rng):
    """The vectorised load motion (the vector env's report) against closed_form.load_motion state by state,
    valid states with per-state plants and the invalid ones of bad_states, with their status codes."""
    from cpmmc_gym.closed_form import load_motion, plant_constants
    from cpmmc_gym.integrator import N_MOTION, load_motion_chunk

    act = model.params.luffing == "actuated"
    q, qd, _, _ = random_states(model, configs, rng)
    cases = bad_states(model, configs[0])
    q = np.vstack([q, [c[0] for c in cases]])
    qd = np.vstack([qd, [c[1] for c in cases]])
    n, dof = q.shape  # spans SIMD blocks, not a multiple of one
    plants = _plants(model, n, rng)
    kc = np.empty((N_CONST, n))
    for i in range(n):
        fill_constants(plants[i], kc, i)
    out = np.full((N_MOTION, n), np.nan)
    load_motion_chunk(_soa9(q, dof), _soa9(qd, dof), kc, act, out, np.zeros(MOTION_SCRATCH))
    pad = (0.0,) * (9 - dof)
    for i in range(n):
        P, Pd, tips, headings, code = load_motion(tuple(q[i]) + pad, tuple(qd[i]) + pad, plant_constants(plants[i]),
                                                  act)
        assert out[21, i] == code, (i, out[21, i], code)
        if code == OK:
            ref = np.array(P + Pd + tips + headings)
            np.testing.assert_allclose(out[:21, i], ref, rtol=1e-12, atol=1e-12)
    assert (out[21, : n - len(cases)] == OK).all()
    for k, (_, _, code) in enumerate(cases):
        if code is not None:
            assert out[21, n - len(cases) + k] == code


def test_chunk_equals_itself_on_arrays_whose_rows_are_not_contiguous(model, configs, rng):
    """The copies into and out of the SIMD blocks run in a C callable when each row of an array is contiguous
    and element by element otherwise: both give the same states bit for bit, one plant broadcast from one
    column (N_CONST, 1) gives the same as that plant in every column, and the chunk writes back into the
    caller's (strided) arrays."""
    q, qd, tau, mass = random_states(model, configs, rng)
    n, dof = q.shape
    act = model.params.luffing == "actuated"
    dist = rng.standard_normal((n, 3, dof)) * 300.0
    h = 0.01
    kc1 = np.empty((N_CONST, 1))
    fill_constants(model.params.vector(), kc1, 0)
    d = np.zeros((3, 9, n))
    d[:, :dof] = dist.transpose(1, 2, 0)

    def run(strided, kc):
        arrays = []
        for a in (_soa9(q, dof), _soa9(qd, dof), _soa9(tau, dof)):
            if strided:  # every other column of a twice as wide array: rows with a stride of 16 bytes
                wide = np.full((9, 2 * n), np.nan)
                wide[:, ::2] = a
                a = wide[:, ::2]
                assert a.strides[1] == 16
            arrays.append(a)
        dd = d
        if strided:
            wide = np.full((3, 9, 2 * n), np.nan)
            wide[:, :, ::2] = d
            dd = wide[:, :, ::2]
        st = np.zeros(n, dtype=np.int64)
        rk4_chunk(arrays[0], arrays[1], arrays[2], dd, mass.copy(), kc, st, act, h, 1, np.zeros(RK4_SCRATCH))
        return arrays[0][:dof].copy(), arrays[1][:dof].copy(), st

    contiguous = run(False, kc1)
    strided = run(True, kc1)
    per_state = run(False, np.repeat(kc1, n, axis=1))
    assert (contiguous[2] == OK).all()
    for got in (strided, per_state):
        for a, b in zip(got, contiguous):
            np.testing.assert_array_equal(a, b)
    assert np.abs(contiguous[0] - _soa9(q, dof)[:dof]).max() > 1e-6  # the states did move


@pytest.mark.parametrize("disturbed", [False, True])
def test_one_shared_plant_column_equals_the_plant_repeated_per_state(model, configs, rng, disturbed):
    """kc of one column (the block's constants read once, before its loop) gives bit for bit what the same
    plant repeated per state gives (read per state), failed states and their codes included."""
    q, qd, tau, mass = random_states(model, configs, rng)
    q[3] = np.nan  # a state that fails on input
    q[5, 3] = -1.0  # a cable length <= 0
    n, dof = q.shape
    act = model.params.luffing == "actuated"
    dist = rng.standard_normal((n, 3, dof)) * 300.0 if disturbed else None
    p = model.params.vector()
    out = []
    for kc in (np.empty((N_CONST, 1)), np.empty((N_CONST, n))):
        for col in range(kc.shape[1]):
            fill_constants(p, kc, col)
        x, v, t = _soa9(q, dof), _soa9(qd, dof), _soa9(tau, dof)
        d = None
        if dist is not None:
            d = np.zeros((3, 9, n))
            d[:, :dof] = dist.transpose(1, 2, 0)
        st = np.zeros(n, dtype=np.int64)
        rk4_chunk(x, v, t, d, mass.copy(), kc, st, act, 0.01, 1, np.zeros(RK4_SCRATCH))
        out.append((x[:dof], v[:dof], st))
    (x1, v1, s1), (x2, v2, s2) = out
    assert s1[3] != OK and s1[5] != OK and (s1 == OK).sum() >= n - 2
    np.testing.assert_array_equal(s1, s2)
    np.testing.assert_array_equal(x1, x2)  # NaN where NaN: assert_array_equal treats NaNs as equal
    np.testing.assert_array_equal(v1, v2)


def test_a_block_marked_shared_takes_every_state_s_constants_from_column_0(model, configs, rng):
    """The block step with B_SHARED = 1 integrates every state with column 0's plant, whatever the other
    columns hold (so the shared variant really runs), and with B_SHARED = 0 with each state's own."""
    from cpmmc_gym.closed_form import B_CODE, B_K, B_MASS, B_SHARED, B_TAU, B_V, B_X, BLOCK_ROWS, SIMD_WIDTH
    from cpmmc_gym.integrator import _block_rk4_step_c

    q, qd, tau, mass = random_states(model, configs, rng)
    w, dof = SIMD_WIDTH, model.dof
    n = min(len(q), w)
    act = model.params.luffing == "actuated"
    plants = _plants(model, n, rng)

    def run(shared, own_plants):
        b = np.zeros((BLOCK_ROWS, w))
        b[B_X:B_X + dof, :n] = q[:n].T
        b[B_V:B_V + dof, :n] = qd[:n].T
        b[B_TAU:B_TAU + dof, :n] = tau[:n].T
        kc = np.empty((N_CONST, w))
        for col in range(w):
            fill_constants(plants[col % n] if own_plants else plants[0], kc, col)
        b[B_K:B_K + N_CONST] = kc
        b[B_MASS, :n] = mass[:n]
        b[B_MASS, n:] = mass[0]
        b[B_CODE] = 0.0
        b[B_SHARED, 0] = 1.0 if shared else 0.0
        flat = np.ascontiguousarray(b.ravel())
        _block_rk4_step_c.ctypes(flat.ctypes.data_as(ctypes.POINTER(ctypes.c_double)), 0.01, act, w)
        return flat.reshape(BLOCK_ROWS, w)[B_X:B_X + dof, :n].copy()

    one_plant = run(False, own_plants=False)
    np.testing.assert_array_equal(run(True, own_plants=True), one_plant)  # columns 1.. ignored when shared
    own = run(False, own_plants=True)
    assert np.abs(own[:, 1:] - one_plant[:, 1:]).max() > 1e-9  # per state, the plants do differ
    np.testing.assert_array_equal(own[:, 0], one_plant[:, 0])


@pytest.mark.parametrize("disturbed", [False, True])
def test_a_reused_block_scratch_gives_what_a_fresh_one_gives(model, configs, rng, disturbed):
    """The vector env keeps one block scratch per chunk from step to step (no allocation): a chunk kernel
    handed the scratch of earlier calls (other states, failed ones among them, a last partial block of
    another width) gives bit for bit what it gives with a fresh, zeroed one; so does the load-motion chunk
    kernel."""
    from cpmmc_gym.integrator import N_MOTION, load_motion_chunk

    act = model.params.luffing == "actuated"
    one_plant = np.empty((N_CONST, 1))
    fill_constants(model.params.vector(), one_plant, 0)
    block, motion = np.zeros(RK4_SCRATCH), np.zeros(MOTION_SCRATCH)

    def step(q, qd, tau, mass, dist, kc, b, bm):
        n, dof = q.shape
        x, v, t = _soa9(q, dof), _soa9(qd, dof), _soa9(tau, dof)
        d = None
        if dist is not None:
            d = np.zeros((3, 9, n))
            d[:, :dof] = dist[:, :dof, :n]
        st = np.zeros(n, dtype=np.int64)
        out = np.empty((N_MOTION, n))
        load_motion_chunk(x, v, kc, act, out, bm)
        rk4_chunk(x, v, t, d, mass.copy(), kc, st, act, 0.01, 1, b)
        return x, v, st, out

    # each call leaves its states, failures, codes and constants in the scratch; the third has a plant per
    # state (the block's constants are no longer one plant's), the fourth one plant again
    for call, per_state in enumerate((False, False, True, False)):
        q, qd, tau, mass = random_states(model, configs, rng)
        q[1] = np.nan
        q[4, 3] = -1.0
        n = q.shape[0] - 7 * call
        n -= n % 64 == 0  # a last, partial block
        dist = rng.standard_normal((3, 9, n)) * 300.0 if disturbed else None
        kc = one_plant
        if per_state:
            plants = _plants(model, n, rng)
            kc = np.empty((N_CONST, n))
            for i in range(n):
                fill_constants(plants[i], kc, i)
        args = (q[:n], qd[:n], tau[:n], mass[:n], dist, kc)
        got = step(*args, block, motion)
        fresh = step(*args, np.zeros(RK4_SCRATCH), np.zeros(MOTION_SCRATCH))
        assert got[2][1] != OK and got[2][4] != OK and (got[2] == OK).sum() >= n - 2
        for a, b in zip(got, fresh):
            np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("with_dist", [False, True])
def test_the_batch_step_is_the_same_for_every_split_into_parts(model, configs, rng, with_dist):
    """rk4_step_soa splits the batch into parts of whole SIMD blocks, one per thread (``n_parts``): every
    split, more parts than blocks, and outputs that alias the inputs give the same bits, failed states
    included, and they equal the state-by-state kernel."""
    from cpmmc_gym.integrator import rk4_step_soa

    q, qd, tau, mass = random_states(model, configs, rng, n_copies=40)
    n = 150  # blocks of 64: two full, one partial
    q, qd, tau, mass = (np.resize(a, (n,) + a.shape[1:]) for a in (q, qd, tau, mass))
    for k, (qb, qdb, _) in zip(range(7, n, 23), bad_states(model, q[0])):
        q[k], qd[k] = qb, qdb
    dof, act = model.dof, model.params.luffing == "actuated"
    dist = 300.0 * rng.standard_normal((n, 5, dof)) if with_dist else None
    dist_soa = None if dist is None else np.ascontiguousarray(dist.transpose(1, 2, 0))
    p = model.params.vector()
    Q, V, T = (np.ascontiguousarray(a.T) for a in (q, qd, tau))

    def run(n_parts, in_place=False):
        qo, vo = (Q.copy(), V.copy()) if in_place else (np.empty_like(Q), np.empty_like(V))
        st = np.full(n, 99, dtype=np.int64)  # the kernel sets every code
        args = (qo if in_place else Q, vo if in_place else V, T, dist_soa, mass, p, act, 0.02, 2, qo, vo, st)
        rk4_step_soa(*args) if n_parts is None else rk4_step_soa(*args, n_parts)
        return qo, vo, st

    ref = run(None)  # the default: a part per block
    assert (ref[2] != OK).sum() >= 3 and (ref[2] == OK).sum() > n // 2
    for n_parts in (1, 2, 3, 1000):
        for got, want in zip(run(n_parts), ref):
            np.testing.assert_array_equal(got, want)
    for got, want in zip(run(2, in_place=True), ref):
        np.testing.assert_array_equal(got, want)
    qs, vs, codes = _reference(q, qd, tau, dist, mass, np.tile(p, (n, 1)), act, 0.01, 2)
    np.testing.assert_array_equal(ref[2], codes)
    _assert_same(model, (ref[0].T, ref[1].T, ref[2]), (qs, vs, codes))
