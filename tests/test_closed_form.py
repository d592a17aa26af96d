"""Closed-form (Newton-Euler) forward dynamics and its kernels (cpmmc_gym.closed_form,
cpmmc_gym.integrator, cpmmc_gym.fast_trig), both variants:

* closed form against the Lagrange form M^{-1}(tau - C q_dot - G) at 1e-12;
* batched (structure-of-arrays, threaded, vectorised) against single calls at 1e-12;
* the polynomial sine/cosine against libm over and beyond the reachable range;
* status codes of non-finite, infeasible and singular states, the same as
  the kinematics kernels give, in batches mixed with valid states;
* the closed form's trilateration (docs/model.md s. 9.4) against the tip
  frame of the kinematics kernels (s. 4.1), on random and degenerate tips.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from numba import njit

from cpmmc_gym.closed_form import _trilaterate, forward_dynamics_kernel, forward_dynamics_soa
from cpmmc_gym.fast_trig import SINCOS_ABS_ERROR, SINCOS_ACCURATE_RANGE, sincos
from cpmmc_gym.integrator import rk4_step_kernel, rk4_step_soa
from cpmmc_gym.kinematics import (
    COLLINEAR_TIPS,
    LOAD_IN_TIP_PLANE,
    NO_INTERSECTION,
    NON_FINITE,
    OK,
    OUTSIDE_WORKSPACE,
    WORK_ROWS,
    load_kinematics_kernel,
    trilaterate,
)
from conftest import random_qdot


def random_states(model, configs, rng, n_copies=4):
    """General states: the fixture's configurations with random velocities and forces (not only equilibria)."""
    q = np.repeat(configs, n_copies, axis=0)
    n = len(q)
    qd = random_qdot(rng, model.dof, n)
    scale = np.r_[[2000.0] * 3, [3000.0] * 3, [5000.0] * (model.dof - 6)]
    tau = model.gravity_vector(q) + scale * rng.standard_normal((n, model.dof))
    mass = rng.uniform(2000.0, 10000.0, n)
    return q, qd, tau, mass


def lagrange_accelerations(model, q, qd, tau, mass):
    """M^{-1} (tau - C q_dot - G) of the M, C, G form, one dense solve per state."""
    M, C, G = model.dynamics_terms(q, qd, payload_mass=mass)
    rhs = tau - np.einsum("nij,nj->ni", C, qd) - G
    return np.linalg.solve(M, rhs[..., None])[..., 0]


# ------------------------------------------------- closed form vs Lagrange
def test_closed_form_equals_lagrange_form(model, configs, rng):
    q, qd, tau, mass = random_states(model, configs, rng)
    ref = lagrange_accelerations(model, q, qd, tau, mass)
    a = model.forward_dynamics(q, qd, tau, payload_mass=mass)
    # per coordinate group (rad/s^2 and m/s^2 differ in size): relative to the group's largest entry
    for cols in (slice(0, 3), slice(3, 6), slice(6, model.dof)):
        if ref[:, cols].size == 0:
            continue
        scale = np.abs(ref[:, cols]).max(axis=1, keepdims=True)
        assert scale.min() > 0.0
        err = np.abs(a[:, cols] - ref[:, cols]) / scale
        assert err.max() < 1e-12, err.max()
    # and the residual of the Lagrange equations is at rounding level
    M, C, G = model.dynamics_terms(q, qd, payload_mass=mass)
    residual = np.einsum("nij,nj->ni", M, a) + np.einsum("nij,nj->ni", C, qd) + G - tau
    assert np.abs(residual).max() < 1e-10 * np.abs(tau).max()


def test_closed_form_equals_lagrange_form_at_speed(model, configs, rng):
    """Velocity-product terms (Coriolis, centripetal, the luffing Christoffel terms) at 10x the usual speeds."""
    q, qd, tau, mass = random_states(model, configs, rng, n_copies=1)
    qd = 10.0 * qd
    ref = lagrange_accelerations(model, q, qd, tau, mass)
    zero_v = lagrange_accelerations(model, q, np.zeros_like(qd), tau, mass)
    assert np.abs(ref - zero_v).max() > 1e-2  # the velocity terms matter here
    a = model.forward_dynamics(q, qd, tau, payload_mass=mass)
    np.testing.assert_allclose(a, ref, rtol=1e-12, atol=1e-12 * np.abs(ref).max())


# ---------------------------------------------------- batched vs single
def test_batched_forward_dynamics_equals_single_calls(model, configs, rng):
    q, qd, tau, mass = random_states(model, configs, rng)
    a = model.forward_dynamics(q, qd, tau, payload_mass=mass)
    p = model.params.vector()
    act = model.params.luffing == "actuated"
    out = np.empty(model.dof)
    for k in range(len(q)):
        assert forward_dynamics_kernel(q[k], qd[k], tau[k], mass[k], p, act, out) == OK
        np.testing.assert_allclose(a[k], out, rtol=1e-12, atol=1e-12 * np.abs(out).max())
        np.testing.assert_array_equal(model.forward_dynamics(q[k], qd[k], tau[k], payload_mass=mass[k]), out)


@pytest.mark.parametrize("n_substeps", [1, 3])
def test_batched_step_equals_single_steps(model, configs, rng, n_substeps):
    q, qd, tau, mass = random_states(model, configs, rng)
    rows = 2 * n_substeps + 1
    dist = rng.standard_normal((len(q), rows, model.dof)) * 300.0
    qb, vb = model.step(q, qd, tau, dt=0.01, n_substeps=n_substeps, disturbance=dist, payload_mass=mass)
    p = model.params.vector()
    act = model.params.luffing == "actuated"
    qo = np.empty(model.dof)
    vo = np.empty(model.dof)
    for k in range(len(q)):
        assert rk4_step_kernel(q[k], qd[k], tau[k], dist[k], mass[k], p, act, 0.01, n_substeps, qo, vo) == OK
        np.testing.assert_allclose(qb[k], qo, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(vb[k], vo, rtol=1e-12, atol=1e-12 * np.abs(vo).max())


# ------------------------------------------------------- polynomial trig
@njit(cache=True)
def _sincos_many(x, s, c):
    for i in range(x.size):
        s[i], c[i] = sincos(x[i])


def test_sincos_accuracy_over_the_reachable_range_and_beyond():
    rng = np.random.default_rng(7)
    dense = np.linspace(-4.0 * math.pi, 4.0 * math.pi, 400_001)  # reachable: two turns either way
    quadrant_edges = np.arange(-40, 41) * (math.pi / 4.0)  # reduction boundaries and their neighbours
    edges = np.concatenate([quadrant_edges, np.nextafter(quadrant_edges, np.inf), np.nextafter(quadrant_edges, -np.inf)])
    far = rng.uniform(-SINCOS_ACCURATE_RANGE, SINCOS_ACCURATE_RANGE, 400_000)
    tiny = np.array([0.0, -0.0, 1e-300, -1e-300, 5e-324, 1e-8])
    for x in (dense, edges, far, tiny):
        s = np.empty_like(x)
        c = np.empty_like(x)
        _sincos_many(x, s, c)
        assert np.abs(s - np.sin(x)).max() <= SINCOS_ABS_ERROR
        assert np.abs(c - np.cos(x)).max() <= SINCOS_ABS_ERROR
        assert (np.abs(s) <= 1.0).all() and (np.abs(c) <= 1.0).all()
    # beyond the documented range it is still close (the reduction stays exact up to |x| ~ 1.6e6)
    x = rng.uniform(-1e6, 1e6, 10_000)
    s = np.empty_like(x)
    c = np.empty_like(x)
    _sincos_many(x, s, c)
    assert np.abs(s - np.sin(x)).max() < 1e-14 and np.abs(c - np.cos(x)).max() < 1e-14
    # non-finite in, NaN out (as libm)
    x = np.array([np.nan, np.inf, -np.inf])
    _sincos_many(x, s[:3], c[:3])
    assert np.isnan(s[:3]).all() and np.isnan(c[:3]).all()


# --------------------------------------------------------- status codes
def bad_states(model, q0):
    """(q, qdot, expected-code-or-None) for states outside the model's validity.

    None: the expected code is whatever the kinematics kernels say (the reference
    for the order of the checks)."""
    d = model.dof
    z = np.zeros(d)
    cases = []
    for j in (0, 3, d - 1):
        for bad in (np.nan, np.inf, -np.inf):
            q = q0.copy()
            q[j] = bad
            cases.append((q, z, NON_FINITE))
            v = z.copy()
            v[j] = bad
            cases.append((q0.copy(), v, NON_FINITE))
    for l_bad in (0.0, -1.0):
        q = q0.copy()
        q[4] = l_bad
        cases.append((q, z, NO_INTERSECTION))
    q = q0.copy()
    q[3:6] = 0.5  # cables too short to meet
    cases.append((q, z, NO_INTERSECTION))
    if model.params.luffing == "actuated":
        for lc in (0.1, 50.0):  # cylinder outside its geometric range
            q = q0.copy()
            q[7] = lc
            cases.append((q, z, OUTSIDE_WORKSPACE))
    # the load pulled (nearly) into the plane of the tips: trilateration's z -> 0
    tips = model.boom_tips(q0)
    centre = tips.mean(axis=0)
    q = q0.copy()
    q[3:6] = np.linalg.norm(tips - centre, axis=1) * (1.0 + 1e-6)
    cases.append((q, z, LOAD_IN_TIP_PLANE))
    return cases


def kinematics_code(model, q, qd):
    work = np.empty((WORK_ROWS, 9))
    P, Pd = np.empty(3), np.empty(3)
    J, Jd = np.empty((3, model.dof)), np.empty((3, model.dof))
    return load_kinematics_kernel(q, qd, model.params.vector(), model.params.luffing == "actuated",
                                  work, P, Pd, J, Jd)


def test_invalid_states_get_their_status_codes(model, configs, rng):
    p = model.params.vector()
    act = model.params.luffing == "actuated"
    q0 = configs[0]
    cases = bad_states(model, q0)
    tau = model.gravity_vector(q0)
    out = np.empty(model.dof)
    for q, qd, expected in cases:
        assert kinematics_code(model, q, qd) == expected  # the reference agrees on what is wrong
        assert forward_dynamics_kernel(q, qd, tau, 3000.0, p, act, out) == expected
        qo, vo = np.empty(model.dof), np.empty(model.dof)
        dist = np.zeros((3, model.dof))
        assert rk4_step_kernel(q, qd, tau, dist, 3000.0, p, act, 0.01, 1, qo, vo) == expected
        # nothing was advanced: the outputs hold the (invalid) input state
        np.testing.assert_array_equal(qo, q)
        np.testing.assert_array_equal(vo, qd)
    # batches: every bad state among good ones gets its own code; the good ones are unaffected
    n_bad = len(cases)
    n = 3 * n_bad + 5  # not a multiple of the chunk size
    qb = np.repeat(configs[:1], n, axis=0) + np.c_[rng.uniform(-0.02, 0.02, (n, 3)), np.zeros((n, model.dof - 3))]
    qdb = random_qdot(rng, model.dof, n)
    idx = rng.choice(n, n_bad, replace=False)
    expected = np.zeros(n, dtype=np.int64)
    for k, (q, qd, code) in zip(idx, cases):
        qb[k], qdb[k], expected[k] = q, qd, code
    taub = np.tile(tau, (n, 1))
    st = np.empty(n, dtype=np.int64)
    acc = np.empty((model.dof, n))
    forward_dynamics_soa(qb.T.copy(), qdb.T.copy(), taub.T.copy(), np.full(n, 3000.0), p, act, acc, st)
    np.testing.assert_array_equal(st, expected)
    qo, vo = np.empty((model.dof, n)), np.empty((model.dof, n))
    rk4_step_soa(qb.T.copy(), qdb.T.copy(), taub.T.copy(), None, np.full(n, 3000.0), p, act, 0.01, 2, qo, vo, st)
    np.testing.assert_array_equal(st, expected)
    good = expected == OK
    q_single, v_single = model.step(qb[good], qdb[good], taub[good], dt=0.01, n_substeps=2)
    np.testing.assert_allclose(qo.T[good], q_single, rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(qo.T[~good], qb[~good])


def test_failure_during_the_step_keeps_the_last_valid_state(model, configs):
    """Winches reeling in hard pull the load into the tips' plane within the step: the
    kernel stops at the last valid sub-step and reports the geometric failure."""
    p = model.params.vector()
    act = model.params.luffing == "actuated"
    q = configs[0].copy()
    tau = model.gravity_vector(q)
    tau[3:6] -= 3e6
    v = np.zeros(model.dof)
    dist = np.zeros((2 * 200 + 1, model.dof))
    qo, vo = np.empty(model.dof), np.empty(model.dof)
    code = rk4_step_kernel(q, v, tau, dist, 3000.0, p, act, 1.0, 200, qo, vo)
    assert code in (LOAD_IN_TIP_PLANE, NO_INTERSECTION, COLLINEAR_TIPS, NON_FINITE)
    assert code != OK
    # the state returned is valid and lies between the start and the failure
    assert kinematics_code(model, qo, vo) == OK
    assert not np.array_equal(qo, q)
    # one more sub-step from there fails with the same code (it was the last valid one)
    h = 1.0 / 200
    assert rk4_step_kernel(qo, vo, tau, dist[:3], 3000.0, p, act, h, 1, np.empty(model.dof),
                           np.empty(model.dof)) == code
    # the batch kernel agrees
    qs, vs = np.empty((model.dof, 1)), np.empty((model.dof, 1))
    st = np.empty(1, dtype=np.int64)
    rk4_step_soa(q[:, None].copy(), v[:, None].copy(), tau[:, None].copy(), None, np.array([3000.0]), p, act,
                 1.0, 200, qs, vs, st)
    assert st[0] == code
    np.testing.assert_allclose(qs[:, 0], qo, rtol=1e-12, atol=1e-12)


# ------------------------------------------------- trilateration: two routes
@njit(cache=False)
def _trilaterate_many(tips, lengths, tol, planar, P, codes):
    for k in range(tips.shape[0]):
        a, l = tips[k], lengths[k]
        px, py, pz, code = _trilaterate(a[0, 0], a[0, 1], a[0, 2], a[1, 0], a[1, 1], a[1, 2], a[2, 0], a[2, 1],
                                        a[2, 2], l[0], l[1], l[2], tol, planar)
        P[k, 0], P[k, 1], P[k, 2] = px, py, pz
        codes[k] = code


def _tip_frame(tips, lengths, tol):
    """kinematics.trilaterate (the tip frame of eqs. 15-31) per case: (P, codes)."""
    P = np.full((len(tips), 3), np.nan)
    codes = np.array([trilaterate(t, l, tol, P[k]) for k, (t, l) in enumerate(zip(tips, lengths))])
    return P, codes


def _trilateration_cases(tips, lengths):
    """(tips, lengths) cases: hanging loads, no root, the load (nearly) in the tips' plane, collinear and
    equal tips, negative and non-finite lengths."""
    cases = [(tips, lengths)]
    # no root: the cables too short for the tips' spacing
    cases.append((tips[:20], 0.2 * lengths[:20]))
    # the load (nearly) in the tips' plane
    centre = tips[:20].mean(axis=1, keepdims=True)
    cases.append((tips[:20], np.linalg.norm(tips[:20] - centre, axis=2) * (1.0 + 1e-6)))
    # collinear tips, exactly and within 1e-6 of the spacing (off the line in y, so level tips stay
    # level); equal tips
    line = tips[:10].copy()
    line[:, 2] = line[:, 0] + 2.0 * (line[:, 1] - line[:, 0])
    near = line.copy()
    near[:, 2, 1] += 1e-8 * np.linalg.norm(line[:, 1] - line[:, 0], axis=1)
    same = tips[:10].copy()
    same[:, 1] = same[:, 0]
    for t in (line, near, same):
        cases.append((t, lengths[:10]))
    # negative lengths (the env's kernels report these as NO_INTERSECTION before trilaterating)
    cases.append((tips[:20], -lengths[:20]))
    mixed = lengths[:20].copy()
    mixed[:, 1] *= -1.0
    cases.append((tips[:20], mixed))
    # non-finite lengths
    bad = lengths[:6].copy()
    bad[[0, 1, 2], [0, 1, 2]] = np.nan
    bad[[3, 4, 5], [0, 1, 2]] = np.inf
    cases.append((tips[:6], bad))
    return cases


def _check_against_the_tip_frame(cases, tol, planar):
    """Codes equal to the tip frame's on every case, P within 1e-12 of the tips' scale; returns
    (the codes seen, the roots found)."""
    seen, roots = set(), []
    for t, l in cases:
        P = np.empty((len(t), 3))
        codes = np.empty(len(t), dtype=np.int64)
        _trilaterate_many(np.ascontiguousarray(t), np.ascontiguousarray(l), tol, planar, P, codes)
        P_ref, codes_ref = _tip_frame(t, l, tol)
        np.testing.assert_array_equal(codes, codes_ref)
        ok = codes == OK
        scale = 1.0 + np.abs(t).max()
        np.testing.assert_allclose(P[ok], P_ref[ok], rtol=0.0, atol=1e-12 * scale)
        seen |= set(codes.tolist())
        roots.append(np.where(ok[:, None], P, 0.0))
    return seen, roots


@pytest.mark.parametrize("level", [False, True], ids=["tips-anywhere", "level-tips"])
def test_trilateration_equals_the_tip_frame(rng, level):
    """The closed form's planes-and-normal route (s. 9.4) finds the tip frame's hanging root (s. 4.1)
    to 1e-12 of the tips' scale and reports the same code on every kind of degenerate input tried here
    (negative lengths too).  Level tips (one height, as in the 6-input model) go through the planar
    variant too, which must agree with the general one to 1e-13 of the tips' scale."""
    tol = 0.02
    n = 400
    # tips in a crane-like box, loads below and above their plane (the hanging root is then the mirror)
    tips = np.stack([rng.uniform([-30, -30, 15], [30, 30, 45], (n, 3)) for _ in range(3)], axis=1)
    if level:
        tips[:, :, 2] = tips[:, :1, 2]
    loads = rng.uniform([-20, -20, -10], [20, 20, 60], (n, 3))
    lengths = np.linalg.norm(loads[:, None, :] - tips, axis=2)
    cases = _trilateration_cases(tips, lengths)
    expected = {OK, NO_INTERSECTION, COLLINEAR_TIPS, LOAD_IN_TIP_PLANE, NON_FINITE}
    seen, general = _check_against_the_tip_frame(cases, tol, False)
    assert seen == expected
    if level:
        seen, planar = _check_against_the_tip_frame(cases, tol, True)
        assert seen == expected
        for a, b in zip(general, planar):
            np.testing.assert_allclose(b, a, rtol=0.0, atol=1e-13 * (1.0 + np.abs(tips).max()))
    # and the root found is the hanging one: below the tips' plane, on every cable's sphere
    P = np.empty((n, 3))
    codes = np.empty(n, dtype=np.int64)
    _trilaterate_many(tips, lengths, tol, level, P, codes)
    ok = codes == OK
    np.testing.assert_allclose(np.linalg.norm(P[ok, None, :] - tips[ok], axis=2), lengths[ok], rtol=1e-12)
    normal = np.cross(tips[:, 1] - tips[:, 0], tips[:, 2] - tips[:, 0])
    normal *= np.sign(normal[:, 2:3])  # up
    assert (np.einsum("ij,ij->i", P[ok] - tips[ok, 0], normal[ok]) < 0.0).all()

