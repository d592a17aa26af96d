"""Lagrange dynamics (MODEL.md s. 5-6) checked against independent physics:
energies, Christoffel structure, Newton's law on the load, Euler's equations of
each boom, static equilibrium, and the reported quantities.  Both variants.
"""

from __future__ import annotations

import numpy as np
import pytest

from cpmmc_gym import CPMMCModel, CPMMCParams, InfeasibleConfigurationError
from conftest import REF_O, helix, random_qdot, ref_headings, ref_theta, ref_thetas, ref_tips

EZ = np.array([0.0, 0.0, 1.0])


def random_tau(model, q, rng):
    """A physically sized random generalized force: gravity plus perturbations."""
    scale = np.r_[[2000.0] * 3, [3000.0] * 3, [5000.0] * (model.dof - 6)]
    return model.gravity_vector(q) + scale * rng.standard_normal(model.dof)


def mdot_fd(model, q, qd, eps=1e-6):
    return (model.mass_matrix(q + eps * qd) - model.mass_matrix(q - eps * qd)) / (2 * eps)


# ------------------------------------------------------------ mass matrix
def test_mass_matrix_symmetric_positive_definite(model, configs):
    for m in (3000.0, 10000.0):
        for q in configs:
            M = model.mass_matrix(q, payload_mass=m)
            assert M.shape == (model.dof, model.dof)
            np.testing.assert_allclose(M, M.T, rtol=0, atol=1e-9 * np.abs(M).max())
            assert np.linalg.eigvalsh(M).min() > 0.0


def test_kinetic_and_potential_energy_from_first_principles(model, configs, rng):
    """K and V against MODEL.md s. 5 written out in numpy (P_dot by finite differences of FK)."""
    p = model.params
    Jbar = p.boom_mass * p.boom_length**2 / 3.0
    eps = 1e-6
    for q in configs:
        qd = random_qdot(rng, model.dof)
        Pdot = (model.forward_kinematics(q + eps * qd) - model.forward_kinematics(q - eps * qd)) / (2 * eps)
        th = ref_thetas(p, q)
        thd = (ref_thetas(p, q + eps * qd) - ref_thetas(p, q - eps * qd)) / (2 * eps)
        K_ref = 0.5 * p.payload_mass * Pdot @ Pdot
        K_ref += np.sum(0.5 * (Jbar * thd**2 + (Jbar * np.cos(th) ** 2 + p.turret_inertia) * qd[0:3] ** 2))
        P = model.forward_kinematics(q)
        V_ref = p.payload_mass * p.gravity * P[2] + np.sum(p.boom_mass * p.gravity * p.boom_length / 2 * np.sin(th))
        K, V = model.energy(q, qd)
        assert K == pytest.approx(K_ref, rel=1e-7)
        assert V == pytest.approx(V_ref, rel=1e-12)
        M = model.mass_matrix(q)
        assert K == pytest.approx(0.5 * qd @ M @ qd, rel=1e-12)


def test_payload_mass_enters_as_m_JtJ(model, configs):
    for q in configs[::4]:
        J = model.load_jacobian(q)
        dM = model.mass_matrix(q, payload_mass=7000.0) - model.mass_matrix(q, payload_mass=3000.0)
        np.testing.assert_allclose(dM, 4000.0 * J.T @ J, rtol=1e-9, atol=1e-6)
        # per-call payload mass == a model built with that mass
        other = CPMMCModel(model.params.replace(payload_mass=7000.0))
        np.testing.assert_allclose(model.mass_matrix(q, payload_mass=7000.0), other.mass_matrix(q), rtol=1e-14)
        np.testing.assert_allclose(model.gravity_vector(q, 7000.0), other.gravity_vector(q), rtol=1e-14)


# ------------------------------------------------------------ Coriolis
def test_mdot_minus_2c_is_skew_symmetric(model, configs, rng):
    for q in configs:
        qd = random_qdot(rng, model.dof)
        C = model.coriolis_matrix(q, qd)
        Md = mdot_fd(model, q, qd)
        S = Md - 2.0 * C
        scale = np.abs(Md).max() + np.abs(C).max()
        assert scale > 1.0
        np.testing.assert_allclose(S + S.T, 0.0, atol=1e-6 * scale)
        # and Mdot = C + C^T (the same property written without the skew part)
        np.testing.assert_allclose(C + C.T, Md, atol=1e-6 * scale)


def test_coriolis_is_the_lagrange_residual(model, configs, rng):
    """C qdot = d/dt(dK/dqdot) - dK/dq - M qddot = Mdot qdot - dK/dq, K from model.energy only."""
    eps = 1e-6
    for q in configs:
        qd = random_qdot(rng, model.dof)
        dKdq = np.empty(model.dof)
        for j in range(model.dof):
            e = np.zeros(model.dof)
            e[j] = eps
            dKdq[j] = (model.energy(q + e, qd)[0] - model.energy(q - e, qd)[0]) / (2 * eps)
        residual = mdot_fd(model, q, qd) @ qd - dKdq
        Cqd = model.coriolis_matrix(q, qd) @ qd
        scale = np.abs(residual).max()
        assert scale > 1e-2
        np.testing.assert_allclose(Cqd, residual, rtol=0, atol=1e-5 * (1.0 + scale))


def test_coriolis_is_christoffel_form(model, configs, rng):
    """C(q, a) b = C(q, b) a: Christoffel symbols are symmetric in their last two indices;
    C is linear in qdot and vanishes at rest."""
    for q in configs[::3]:
        a = random_qdot(rng, model.dof)
        b = random_qdot(rng, model.dof)
        Ca = model.coriolis_matrix(q, a)
        Cb = model.coriolis_matrix(q, b)
        scale = np.abs(Ca @ b).max()
        np.testing.assert_allclose(Ca @ b, Cb @ a, atol=1e-9 * scale)
        np.testing.assert_allclose(model.coriolis_matrix(q, 2.0 * a - 3.0 * b), 2.0 * Ca - 3.0 * Cb,
                                   atol=1e-9 * np.abs(Ca).max())
        assert not model.coriolis_matrix(q, np.zeros(model.dof)).any()


# ------------------------------------------------------------ gravity
def test_gravity_is_the_gradient_of_the_potential(model, configs):
    eps = 1e-6
    for q in configs:
        G = model.gravity_vector(q)
        Gfd = np.empty(model.dof)
        for j in range(model.dof):
            e = np.zeros(model.dof)
            e[j] = eps
            Gfd[j] = (model.energy(q + e, np.zeros(model.dof))[1] - model.energy(q - e, np.zeros(model.dof))[1]) / (2 * eps)
        np.testing.assert_allclose(G, Gfd, rtol=0, atol=1e-7 * np.abs(G).max())


def test_slewing_gravity_vanishes_when_booms_point_at_the_load(model, points):
    """On an IK configuration every cable lies in its boom's vertical plane: no moment about the slewing axes."""
    q = model.inverse_kinematics(points)
    G = model.gravity_vector(q)
    assert np.abs(G[:, 0:3]).max() < 1e-8 * np.abs(G).max()
    qp = q.copy()
    qp[:, 0] += 0.05
    assert np.abs(model.gravity_vector(qp)[:, 0]).min() > 10.0


@pytest.mark.parametrize("mass", [3000.0, 7000.0, 10000.0])
def test_static_cable_tensions_positive_along_the_helix(model, mass):
    q = model.inverse_kinematics(helix(np.linspace(0, 4, 33))[0])
    T = model.cable_tensions(model.gravity_vector(q, payload_mass=mass))
    assert (T > 0).all()
    # the three static tensions carry the weight: sum of their vertical components = m g
    P = model.forward_kinematics(q)
    tips = model.boom_tips(q)
    vertical = np.einsum("ni,ni->n", T, (tips[..., 2] - P[:, None, 2]) / q[:, 3:6])
    np.testing.assert_allclose(vertical, mass * model.params.gravity, rtol=1e-9)


# -------------------------------------------------- Newton and Euler checks
def test_winch_forces_are_the_tensions_of_newtons_law(model, configs, rng):
    """m (P_ddot + g e_z) = sum_i T_i (A_i - P)/l_i, solved for T, equals -tau_l (any tau, any qdot)."""
    m = model.payload_mass
    g = model.params.gravity
    for q in configs:
        qd = random_qdot(rng, model.dof)
        tau = random_tau(model, q, rng)
        qdd = model.forward_dynamics(q, qd, tau)
        Pdd = model.load_acceleration(q, qd, qdd)
        P = model.forward_kinematics(q)
        U = ((model.boom_tips(q) - P) / q[3:6, None]).T  # columns: unit vectors from the load to the tips
        T = np.linalg.solve(U, m * (Pdd + g * EZ))
        np.testing.assert_allclose(T, -tau[3:6], rtol=1e-8, atol=1e-6)
        np.testing.assert_allclose(model.cable_tensions(tau), T, rtol=1e-8, atol=1e-6)


def test_each_boom_obeys_eulers_equations(model, configs, rng):
    """Slewing: d/dt[(Jtilde(theta) + J_r) phi_dot] = tau_phi + (r_i x F_i)_z, F_i = T_i (P - A_i)/l_i at the tip.

    9 dof also luffing: Jbar theta_ddot + Jbar sin cos phi_dot^2 + m_L g l_g cos = tau_lc dlc/dtheta + F_i . dA_i/dtheta.
    """
    p = model.params
    Jbar = p.boom_mass * p.boom_length**2 / 3.0
    O = REF_O(p.crane_spacing)
    h = 1e-4
    for q in configs:
        qd = random_qdot(rng, model.dof)
        tau = random_tau(model, q, rng)
        qdd = model.forward_dynamics(q, qd, tau)
        P = model.forward_kinematics(q)
        tips = ref_tips(p, q)
        T = -tau[3:6]
        F = T[:, None] * (P - tips) / q[3:6, None]
        moment = np.cross(tips - O, F)[:, 2]
        th = ref_thetas(p, q)
        # theta(t) along q(t) = q + t qd + t^2/2 qdd, by finite differences of the closed form
        th_p = ref_thetas(p, q + h * qd + 0.5 * h * h * qdd)
        th_m = ref_thetas(p, q - h * qd + 0.5 * h * h * qdd)
        thd = (th_p - th_m) / (2 * h)
        thdd = (th_p - 2 * th + th_m) / h**2
        I = Jbar * np.cos(th) ** 2 + p.turret_inertia
        Idot = -2.0 * Jbar * np.cos(th) * np.sin(th) * thd
        lhs = I * qdd[0:3] + Idot * qd[0:3]
        np.testing.assert_allclose(lhs, tau[0:3] + moment, rtol=0, atol=1e-6 * np.abs(tau[0:3] + moment).max() + 1e-3)
        # the moment is the lateral force times the tip's lever arm (L cos theta - s)
        rho = p.boom_length * np.cos(th) - p.boom_foot_offset
        np.testing.assert_allclose(moment, rho * model.lateral_forces(q, T), rtol=1e-9, atol=1e-6)
        if model.dof == 9:
            u = ref_headings(q)
            L = p.boom_length
            dA_dth = np.column_stack([-L * np.sin(th) * u[:, 0], -L * np.sin(th) * u[:, 1], L * np.cos(th)])
            lc = q[6:9]
            dlc_dth = 2e-6 / (ref_theta(p, lc + 1e-6) - ref_theta(p, lc - 1e-6))
            lhs = Jbar * thdd + Jbar * np.sin(th) * np.cos(th) * qd[0:3] ** 2
            lhs += p.boom_mass * p.gravity * p.boom_cog_distance * np.cos(th)
            rhs = tau[6:9] * dlc_dth + np.einsum("ij,ij->i", F, dA_dth)
            np.testing.assert_allclose(lhs, rhs, rtol=0, atol=2e-5 * np.abs(rhs).max())


def test_fixed_slewing_equation_with_constant_inertia():
    """The brief's fixed-luffing form: (Jtilde + J_r) phi_ddot_i = tau_phi_i + moment of the cable force."""
    model = CPMMCModel(CPMMCParams(luffing="fixed"))
    p = model.params
    I = p.slewing_inertia(p.luffing_angle)
    rng = np.random.default_rng(3)
    O = p.slewing_centres
    for P0 in helix(np.linspace(0, 4, 9))[0]:
        q = model.inverse_kinematics(P0) + np.r_[rng.uniform(-0.05, 0.05, 3), rng.uniform(-0.2, 0.2, 3)]
        qd = random_qdot(rng, 6)
        tau = random_tau(model, q, rng)
        qdd = model.forward_dynamics(q, qd, tau)
        P = model.forward_kinematics(q)
        A = model.boom_tips(q)
        F = -tau[3:6, None] * (P - A) / q[3:6, None]
        np.testing.assert_allclose(I * qdd[0:3], tau[0:3] + np.cross(A - O, F)[:, 2], rtol=1e-8, atol=1e-4)


# ------------------------------------------------------- equilibrium etc.
def test_static_equilibrium(model, configs):
    zero = np.zeros(model.dof)
    for q in configs:
        G = model.gravity_vector(q)
        qdd = model.forward_dynamics(q, zero, G)
        assert np.abs(qdd).max() < 1e-10
        np.testing.assert_allclose(model.inverse_dynamics(q, zero, zero), G, rtol=1e-14)
        # and gravity alone is not an equilibrium: tau = 0 lets the load fall
        assert model.load_acceleration(q, zero, model.forward_dynamics(q, zero, zero))[2] < -1.0


def test_forward_and_inverse_dynamics_invert_each_other(model, configs, rng):
    for q in configs:
        qd = random_qdot(rng, model.dof)
        tau = random_tau(model, q, rng)
        qdd = model.forward_dynamics(q, qd, tau)
        np.testing.assert_allclose(model.inverse_dynamics(q, qd, qdd), tau, rtol=1e-9, atol=1e-6)
        qdd2 = rng.standard_normal(model.dof)
        tau2 = model.inverse_dynamics(q, qd, qdd2)
        np.testing.assert_allclose(model.forward_dynamics(q, qd, tau2), qdd2, rtol=1e-8, atol=1e-9)
        M, C, G = model.dynamics_terms(q, qd)
        np.testing.assert_allclose(tau2, M @ qdd2 + C @ qd + G, rtol=1e-12, atol=1e-8)


# ------------------------------------------------ reported quantities (s. 6)
def test_cable_tensions_and_actuator_powers(model, configs, rng):
    tau = np.array([random_tau(model, q, rng) for q in configs])
    qd = random_qdot(rng, model.dof, len(configs))
    np.testing.assert_array_equal(model.cable_tensions(tau), -tau[:, 3:6])
    np.testing.assert_array_equal(model.cable_tensions(tau[0]), -tau[0, 3:6])
    np.testing.assert_array_equal(model.actuator_powers(tau, qd), tau * qd)
    np.testing.assert_array_equal(model.actuator_powers(tau[1], qd[1]), tau[1] * qd[1])
    # a winch paying out (qdot > 0) under tension (tau < 0) absorbs power
    t = np.zeros(model.dof)
    t[3] = -1e4
    v = np.zeros(model.dof)
    v[3] = 0.5
    assert model.actuator_powers(t, v)[3] == -5000.0


def test_lateral_forces(model, points, rng):
    p = model.params
    q = model.inverse_kinematics(points)
    T = model.cable_tensions(model.gravity_vector(q))
    assert (T > 0).all()
    lat = model.lateral_forces(q, T)
    assert lat.shape == (len(points), 3)
    assert np.abs(lat).max() < 1e-8 * T.max()  # booms point at the load
    # slew the booms off the load: nonzero, equal to the MODEL.md s. 6 formula in numpy
    qp = q.copy()
    qp[:, 0:3] += rng.uniform(-0.1, 0.1, (len(q), 3))
    latp = model.lateral_forces(qp, T)
    assert np.abs(latp).min() > 1.0
    for n in range(len(qp)):
        P = model.forward_kinematics(qp[n])
        A = ref_tips(p, qp[n])
        nrm = np.cross(EZ, ref_headings(qp[n]))
        ref = T[n] * np.einsum("ij,ij->i", (P - A) / np.linalg.norm(P - A, axis=1)[:, None], nrm)
        np.testing.assert_allclose(latp[n], ref, rtol=1e-10, atol=1e-9)
        np.testing.assert_allclose(model.lateral_forces(qp[n], T[n]), latp[n], rtol=1e-14)
    # sign: slewing crane 1 counter-clockwise (+phi) leaves the load behind its
    # boom's plane, so the cable pulls its tip clockwise (negative along n = e_z x u)
    q1 = q[0].copy()
    q1[0] += 0.02
    assert model.lateral_forces(q1, T[0])[0] < 0
    q1[0] -= 0.04
    assert model.lateral_forces(q1, T[0])[0] > 0
    # proportional to the tension
    np.testing.assert_allclose(model.lateral_forces(qp, 2.0 * T), 2.0 * latp, rtol=1e-14)


# -------------------------------------------------------- batched == loop
def test_batched_dynamics_equal_single_calls(model, configs, rng):
    n = len(configs)
    qd = random_qdot(rng, model.dof, n)
    tau = np.array([random_tau(model, q, rng) for q in configs])
    qdd = rng.standard_normal((n, model.dof))
    masses = rng.uniform(2000.0, 10000.0, n)
    T = rng.uniform(1e4, 4e4, (n, 3))
    for mass_arg in (None, masses, 5000.0):
        def mi(k):
            return None if mass_arg is None else (mass_arg if np.isscalar(mass_arg) else mass_arg[k])
        M = model.mass_matrix(configs, mass_arg)
        C = model.coriolis_matrix(configs, qd, mass_arg)
        G = model.gravity_vector(configs, mass_arg)
        A = model.forward_dynamics(configs, qd, tau, mass_arg)
        ID = model.inverse_dynamics(configs, qd, qdd, mass_arg)
        K, V = model.energy(configs, qd, mass_arg)
        assert M.shape == (n, model.dof, model.dof) and K.shape == (n,)
        for k in range(n):
            kw = dict(payload_mass=mi(k))
            np.testing.assert_allclose(M[k], model.mass_matrix(configs[k], **kw), rtol=1e-14, atol=1e-9)
            np.testing.assert_allclose(C[k], model.coriolis_matrix(configs[k], qd[k], **kw), rtol=1e-14, atol=1e-9)
            np.testing.assert_allclose(G[k], model.gravity_vector(configs[k], **kw), rtol=1e-14, atol=1e-9)
            np.testing.assert_allclose(A[k], model.forward_dynamics(configs[k], qd[k], tau[k], **kw), rtol=1e-13, atol=1e-12)
            np.testing.assert_allclose(ID[k], model.inverse_dynamics(configs[k], qd[k], qdd[k], **kw), rtol=1e-13, atol=1e-9)
            Kk, Vk = model.energy(configs[k], qd[k], **kw)
            assert K[k] == pytest.approx(Kk, rel=1e-14) and V[k] == pytest.approx(Vk, rel=1e-14)
    # per-state masses really are used per state
    G = model.gravity_vector(configs, masses)
    np.testing.assert_allclose(G[:, 3:6] / masses[:, None], model.gravity_vector(configs, 1.0)[:, 3:6], rtol=1e-12)
    lat = model.lateral_forces(configs, T)
    for k in range(n):
        np.testing.assert_allclose(lat[k], model.lateral_forces(configs[k], T[k]), rtol=1e-14, atol=1e-12)


# ---------------------------------------------------------------- bad input
def test_bad_dynamics_input_names_the_argument(model, configs):
    q = configs[0]
    d = model.dof
    z = np.zeros(d)
    nan = np.full(d, np.nan)
    cases = [
        (lambda: model.forward_dynamics(q, z, np.zeros(d + 1)), r"^tau must"),
        (lambda: model.forward_dynamics(q, z, nan), r"^tau must be finite"),
        (lambda: model.forward_dynamics(q, nan, z), r"^qdot must be finite"),
        (lambda: model.forward_dynamics(nan, z, z), r"^q must be finite"),
        (lambda: model.forward_dynamics(q, z[:-1], z), r"^qdot must"),
        (lambda: model.forward_dynamics(configs[:2], np.zeros((3, d)), np.zeros((2, d))), r"q, qdot and tau"),
        (lambda: model.mass_matrix(np.zeros((2, 2, d))), r"^q must"),
        (lambda: model.coriolis_matrix(q, np.zeros(d + 3)), r"^qdot must"),
        (lambda: model.gravity_vector(q[:-1]), r"^q must"),
        (lambda: model.inverse_dynamics(q, z, nan), r"^qddot must be finite"),
        (lambda: model.inverse_dynamics(q, z, np.zeros(d - 1)), r"^qddot must"),
        (lambda: model.energy(q, np.zeros(d + 1)), r"^qdot must"),
        (lambda: model.cable_tensions(np.zeros(d + 1)), r"^tau must"),
        (lambda: model.actuator_powers(z, nan), r"^qdot must be finite"),
        (lambda: model.actuator_powers(nan, z), r"^tau must be finite"),
        (lambda: model.lateral_forces(q, [1.0, 2.0]), r"^tensions must"),
        (lambda: model.lateral_forces(q, [1.0, np.inf, 2.0]), r"^tensions must be finite"),
        (lambda: model.mass_matrix(q, payload_mass=-1.0), r"payload_mass"),
        (lambda: model.mass_matrix(q, payload_mass=np.nan), r"payload_mass"),
        (lambda: model.forward_dynamics(configs[:3], np.zeros((3, d)), np.zeros((3, d)), payload_mass=[1.0, 2.0]),
         r"payload_mass"),
    ]
    for fn, pattern in cases:
        with pytest.raises(ValueError, match=pattern):
            fn()


def test_dynamics_on_infeasible_state_raises(model, configs):
    q = configs[0].copy()
    q[3:6] = 0.5
    with pytest.raises(InfeasibleConfigurationError, match="do not intersect"):
        model.forward_dynamics(q, np.zeros(model.dof), np.zeros(model.dof))
    with pytest.raises(InfeasibleConfigurationError):
        model.energy(q, np.zeros(model.dof))
