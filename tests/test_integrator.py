"""RK4 integrator (cpmmc_gym.integrator) through CPMMCModel.step: energy
conservation, fourth order, static hold, the threaded batch kernel, the raw
per-state kernel used by the env, and input validation.  Both variants.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from cpmmc_gym import InfeasibleConfigurationError
from cpmmc_gym.integrator import rk4_step_kernel
from conftest import CENTRE_Y, random_qdot, velocity_scale


def initial_state(model, seed=1):
    """A configuration near the helix (IK of a point 0.5 m off it) and a small random velocity."""
    q0 = model.inverse_kinematics([10.3, CENTRE_Y + 0.4, 8.0])
    v0 = random_qdot(np.random.default_rng(seed), model.dof)
    return q0, v0


def run(model, q, v, tau, T, dt, n_substeps, disturbance=None):
    for k in range(int(round(T / dt))):
        q, v = model.step(q, v, tau, dt=dt, n_substeps=n_substeps, disturbance=disturbance, t0=k * dt)
    return q, v


# --------------------------------------------------------------- energy
def test_energy_conserved_under_a_constant_generalized_force(model):
    """tau_c = G(q0) constant is conservative (potential -tau_c . q): K + V - tau_c . q is conserved.

    The system oscillates about the equilibrium q0 for 4 s at the default step (10 ms, 2 sub-steps).
    """
    q0, v0 = initial_state(model)
    tau_c = model.gravity_vector(q0)

    def energy(q, v):
        K, V = model.energy(q, v)
        return K + V - tau_c @ q, K

    q, v = q0.copy(), v0.copy()
    E0, K0 = energy(q, v)
    drift, K_max, K_min, moved = 0.0, K0, K0, 0.0
    for _ in range(400):
        q, v = model.step(q, v, tau_c, dt=0.01, n_substeps=2)
        E, K = energy(q, v)
        drift = max(drift, abs(E - E0))
        K_max, K_min = max(K_max, K), min(K_min, K)
        moved = max(moved, np.abs(q - q0).max())
    assert drift < 1e-6 * abs(E0)
    # much stronger: relative to the kinetic energy that is exchanged
    assert drift < 1e-6 * K_max
    assert K_max - K_min > 0.2 * K_max and moved > 0.05  # it really moved


def test_energy_conserved_in_free_fall(model):
    """tau = 0, no disturbance: the winches pull nothing and the load falls; K + V is conserved."""
    q0, v0 = initial_state(model, seed=2)
    q, v = q0.copy(), v0.copy()
    E0 = sum(model.energy(q, v))
    drift = 0.0
    for _ in range(50):
        q, v = model.step(q, v, np.zeros(model.dof), dt=0.01, n_substeps=2)
        drift = max(drift, abs(sum(model.energy(q, v)) - E0))
    K = model.energy(q, v)[0]
    fall = model.forward_kinematics(q0)[2] - model.forward_kinematics(q)[2]
    assert fall > 0.5  # it fell (about g t^2 / 2 = 1.2 m)
    assert K > 1e4
    assert drift < 1e-8 * K


# ----------------------------------------------------------------- order
@pytest.mark.parametrize("disturbed", [False, True])
def test_rk4_is_fourth_order(model, disturbed):
    """Halving the RK4 step divides the final-state error (vs a very fine run) by ~16.

    With a 20 rad/s disturbance sampled at the stage times it stays fourth order.
    """
    q0, v0 = initial_state(model)
    tau = model.gravity_vector(q0)
    dist = (lambda t: 3000.0 * math.sin(20.0 * t) * np.ones(model.dof)) if disturbed else None
    T = 2.0
    q_ref, v_ref = model.step(q0, v0, tau, dt=T, n_substeps=8000, disturbance=dist)
    ref = np.r_[q_ref, v_ref]
    errors = []
    for n_sub in (2, 4, 8):  # RK4 steps of 20, 10, 5 ms inside 40 ms control steps
        q, v = run(model, q0, v0, tau, T, 0.04, n_sub, dist)
        errors.append(np.abs(np.r_[q, v] - ref).max())
    ratios = np.array(errors[:-1]) / np.array(errors[1:])
    assert ((ratios > 10) & (ratios < 22)).all(), (errors, ratios)
    # the default step (10 ms, 2 sub-steps = 5 ms RK4 steps) is accurate
    q, v = run(model, q0, v0, tau, T, 0.01, 2, dist)
    assert np.abs(q - q_ref).max() < (1e-6 if disturbed else 1e-9)


# ------------------------------------------------------------ static hold
def test_gravity_compensation_holds_the_state(model, points):
    for P in points[::6]:
        q0 = model.inverse_kinematics(P)
        G = model.gravity_vector(q0)
        q, v = q0.copy(), np.zeros(model.dof)
        for _ in range(100):
            q, v = model.step(q, v, G, dt=0.01, n_substeps=2)
        np.testing.assert_allclose(q, q0, rtol=0, atol=1e-9)
        assert np.abs(v).max() < 1e-9
        np.testing.assert_allclose(model.forward_kinematics(q), P, atol=1e-9)


# ----------------------------------------------------- batch / raw kernel
def test_batch_step_equals_single_steps(model, configs, rng):
    n = len(configs)
    qd = random_qdot(rng, model.dof, n)
    tau = model.gravity_vector(configs) + rng.standard_normal((n, model.dof)) * velocity_scale(model.dof) * 1e4
    masses = rng.uniform(2000.0, 10000.0, n)
    rows = 2 * 3 + 1
    dist_each = rng.standard_normal((n, rows, model.dof)) * 100.0
    dist_shared = rng.standard_normal((rows, model.dof)) * 100.0
    for mass_arg, dist in ((None, None), (masses, None), (masses, dist_each), (4000.0, dist_shared)):
        qb, vb = model.step(configs, qd, tau, dt=0.02, n_substeps=3, disturbance=dist, payload_mass=mass_arg)
        assert qb.shape == (n, model.dof)
        for k in range(n):
            m_k = None if mass_arg is None else (mass_arg if np.isscalar(mass_arg) else mass_arg[k])
            d_k = None if dist is None else (dist if dist.ndim == 2 else dist[k])
            qs, vs = model.step(configs[k], qd[k], tau[k], dt=0.02, n_substeps=3, disturbance=d_k, payload_mass=m_k)
            np.testing.assert_allclose(qb[k], qs, rtol=1e-14, atol=1e-14)
            np.testing.assert_allclose(vb[k], vs, rtol=1e-13, atol=1e-13)
    # the per-state masses matter
    q_light = model.step(configs, qd, tau, dt=0.02, payload_mass=2000.0)[1]
    q_heavy = model.step(configs, qd, tau, dt=0.02, payload_mass=9000.0)[1]
    assert np.abs(q_light - q_heavy).max() > 1e-4


def test_raw_kernel_equals_public_step(model, configs, rng):
    """The env calls rk4_step_kernel with preallocated arrays; same numbers as CPMMCModel.step."""
    p = model.params.vector()
    act = model.params.luffing == "actuated"
    dist = np.zeros((5, model.dof))
    qo = np.empty(model.dof)
    vo = np.empty(model.dof)
    for q in configs[::5]:
        qd = random_qdot(rng, model.dof)
        tau = model.gravity_vector(q)
        st = rk4_step_kernel(q, qd, tau, dist, model.payload_mass, p, act, 0.01, 2, qo, vo)
        assert st == 0
        qs, vs = model.step(q, qd, tau, dt=0.01, n_substeps=2)
        np.testing.assert_array_equal(qo, qs)
        np.testing.assert_array_equal(vo, vs)
    # in-place (aliased outputs) is allowed
    q = configs[0].copy()
    v = np.zeros(model.dof)
    tau = model.gravity_vector(q) + 1000.0
    q_expect, v_expect = model.step(q, v, tau, dt=0.01, n_substeps=2)
    rk4_step_kernel(q, v, tau, dist, model.payload_mass, p, act, 0.01, 2, q, v)
    np.testing.assert_array_equal(q, q_expect)
    np.testing.assert_array_equal(v, v_expect)


def test_disturbance_forms_agree(model, configs):
    q = configs[1]
    qd = np.zeros(model.dof)
    tau = model.gravity_vector(q)
    d = np.linspace(-500.0, 500.0, model.dof)
    # a constant disturbance is the same as adding it to tau
    a = model.step(q, qd, tau, dt=0.05, n_substeps=2, disturbance=np.tile(d, (5, 1)))
    b = model.step(q, qd, tau + d, dt=0.05, n_substeps=2)
    np.testing.assert_allclose(a[0], b[0], rtol=1e-14, atol=1e-14)
    np.testing.assert_allclose(a[1], b[1], rtol=1e-13, atol=1e-13)
    # a callable is sampled at t0 + k dt / (2 n)
    f = lambda t: 800.0 * math.sin(20.0 * t) * np.ones(model.dof)  # noqa: E731
    t0, dt, n = 1.3, 0.02, 3
    samples = np.array([f(t0 + k * dt / (2 * n)) for k in range(2 * n + 1)])
    a = model.step(q, qd, tau, dt=dt, n_substeps=n, disturbance=f, t0=t0)
    b = model.step(q, qd, tau, dt=dt, n_substeps=n, disturbance=samples)
    np.testing.assert_array_equal(a[0], b[0])
    assert not np.array_equal(a[0], model.step(q, qd, tau, dt=dt, n_substeps=n, disturbance=f, t0=0.0)[0])


# ---------------------------------------------------------------- errors
def test_step_input_validation(model, configs):
    q = configs[0]
    z = np.zeros(model.dof)
    d = model.dof
    cases = [
        (dict(dt=0.0), "dt"),
        (dict(dt=-0.01), "dt"),
        (dict(dt=math.nan), "dt"),
        (dict(dt=0.01, n_substeps=0), "n_substeps"),
        (dict(dt=0.01, n_substeps=1.5), "n_substeps"),
        (dict(dt=0.01, disturbance=np.zeros((4, d))), "disturbance"),
        (dict(dt=0.01, disturbance=np.full((5, d), np.nan)), "disturbance"),
        (dict(dt=0.01, disturbance=np.zeros((3, 5, d))), "disturbance"),
        (dict(dt=0.01, payload_mass=-5.0), "payload_mass"),
    ]
    for kw, name in cases:
        with pytest.raises(ValueError, match=name):
            model.step(q, z, z, **kw)
    with pytest.raises(ValueError, match=r"^tau must"):
        model.step(q, z, np.zeros(d + 1), dt=0.01)
    with pytest.raises(ValueError, match=r"^tau must be finite"):
        model.step(q, z, np.full(d, np.inf), dt=0.01)
    with pytest.raises(ValueError, match=r"^qdot must be finite"):
        model.step(q, np.full(d, np.nan), z, dt=0.01)
    with pytest.raises(ValueError, match=r"^q must"):
        model.step(q[:-1], z, z, dt=0.01)
    with pytest.raises(ValueError, match="share one shape"):
        model.step(configs[:2], np.zeros((2, d)), np.zeros((3, d)), dt=0.01)


def test_step_leaving_the_valid_region_raises(model, configs):
    """Winches reeling in hard pull the load up into the tips' plane: the step must say so."""
    q = configs[0]
    tau = model.gravity_vector(q)
    tau[3:6] -= 2e5
    v = np.zeros(model.dof)
    with pytest.raises(InfeasibleConfigurationError, match="step"):
        for _ in range(300):
            q, v = model.step(q, v, tau, dt=0.01)
    with pytest.raises(InfeasibleConfigurationError, match="state 1 of the batch"):
        qb = np.array([configs[0], configs[0]])
        qb[1, 3:6] = 0.5
        model.step(qb, np.zeros_like(qb), np.zeros_like(qb), dt=0.01)
