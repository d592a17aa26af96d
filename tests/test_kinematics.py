"""Kinematics (docs/model.md s. 1 and 4): FK/IK, the hanging root, exact IK
derivatives, the load Jacobian and its derivative, and input/workspace errors.
Both variants (6-dof fixed luffing, 9-dof actuated luffing) via the ``model`` fixture.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from cpmmc_gym import CPMMCModel, CPMMCParams, InfeasibleConfigurationError, WorkspaceError
from conftest import REF_O, helix, random_qdot, ref_cylinder_length, ref_headings, ref_theta, ref_tips

EZ = np.array([0.0, 0.0, 1.0])


def tip_plane_normal(tips):
    """Unit normal of the plane of the three tips, oriented upwards (n_z > 0)."""
    n = np.cross(tips[1] - tips[0], tips[2] - tips[0])
    n /= np.linalg.norm(n)
    return n if n[2] > 0 else -n


# ------------------------------------------------------------------ FK / IK
def test_fk_of_ik_is_identity(model, points):
    q = model.inverse_kinematics(points)
    assert q.shape == (len(points), model.dof)
    np.testing.assert_allclose(model.forward_kinematics(q), points, rtol=0, atol=1e-9)
    for P, qi in zip(points, q):  # single calls agree with the batch
        np.testing.assert_array_equal(model.inverse_kinematics(P), qi)
        np.testing.assert_allclose(model.forward_kinematics(qi), P, rtol=0, atol=1e-9)


def test_boom_tips_follow_the_geometry(model, configs):
    """boom_tips against an independent numpy implementation of docs/model.md s. 1."""
    for q in configs:
        np.testing.assert_allclose(model.boom_tips(q), ref_tips(model.params, q), rtol=0, atol=1e-12)


def test_fk_satisfies_the_cable_spheres(model, configs):
    for q in configs:
        P = model.forward_kinematics(q)
        tips = ref_tips(model.params, q)
        np.testing.assert_allclose(np.linalg.norm(P - tips, axis=1), q[3:6], rtol=1e-12)


def test_ik_constraints(model, points):
    """(a) seen from above each boom points at the load; (b) 9-dof: horizontal tip-load distance d."""
    p = model.params
    O = REF_O(p.crane_spacing)
    for P in points:
        q = model.inverse_kinematics(P)
        u = ref_headings(q)
        tips = ref_tips(p, q)
        for i in range(3):
            h = (P - O[i])[:2]
            # u_i parallel to the horizontal of P - O_i, same direction
            assert abs(u[i, 0] * h[1] - u[i, 1] * h[0]) < 1e-9 * np.linalg.norm(h)
            assert u[i, :2] @ h > 0
            # boom and cable in one vertical plane: P - A_i has no component along n_i
            n = np.cross(EZ, u[i])
            assert abs((P - tips[i]) @ n) < 1e-9
            assert np.linalg.norm(P - tips[i]) == pytest.approx(q[3 + i], rel=1e-12)
            assert -np.pi < q[i] <= np.pi
        if p.luffing == "actuated":
            horiz = np.linalg.norm((P - tips)[:, :2], axis=1)
            np.testing.assert_allclose(horiz, p.tip_to_load_distance, rtol=1e-10)
            # l_c and theta linked by eq. 5 (both directions)
            th = np.arcsin(tips[:, 2] / p.boom_length)
            np.testing.assert_allclose(q[6:9], ref_cylinder_length(p, th), rtol=1e-12)
            np.testing.assert_allclose(ref_theta(p, q[6:9]), th, atol=1e-10)
        else:
            np.testing.assert_allclose(tips[:, 2], p.boom_length * math.sin(p.luffing_angle), rtol=1e-14)


def test_hanging_root_is_chosen(model, configs):
    """FK returns the root below the tips' plane; the mirrored root is also a
    solution of the three spheres but is never returned, and IK rejects it."""
    for q in configs:
        P = model.forward_kinematics(q)
        tips = model.boom_tips(q)
        n = tip_plane_normal(tips)
        dist = n @ (P - tips[0])
        assert dist < 0  # below the plane of the tips
        if model.params.luffing == "fixed":
            assert (P[2] < tips[:, 2]).all()
        P_other = P - 2.0 * dist * n
        np.testing.assert_allclose(np.linalg.norm(P_other - tips, axis=1), q[3:6], rtol=1e-10)
        assert P_other[2] > P[2]  # the chosen root is the lower one
        assert np.linalg.norm(P_other - P) > 1.0
    # the upper root of an IK configuration: above the tips, outside the workspace
    q = configs[0]
    P = model.forward_kinematics(q)
    tips = model.boom_tips(q)
    n = tip_plane_normal(tips)
    P_other = P - 2.0 * (n @ (P - tips[0])) * n
    with pytest.raises(WorkspaceError):
        model.inverse_kinematics(P_other)


def test_ik_never_returns_a_configuration_whose_fk_differs(model):
    """Wide random sampling: whenever IK succeeds, FK(IK(P)) = P.

    Regression: in the 9-dof model a target below every tip can still lie
    above the tilted plane of the tips (here outside the crane triangle); IK
    used to return q whose hanging root is another point.
    """
    rng = np.random.default_rng(7)
    if model.params.luffing == "actuated":
        with pytest.raises(WorkspaceError):
            model.inverse_kinematics([-4.19, -2.45, 3.82])
    n_ok = 0
    for P in np.column_stack([rng.uniform(-10, 30, 3000), rng.uniform(-10, 30, 3000), rng.uniform(0.5, 20, 3000)]):
        try:
            q = model.inverse_kinematics(P)
        except WorkspaceError:
            continue
        n_ok += 1
        np.testing.assert_allclose(model.forward_kinematics(q), P, rtol=0, atol=1e-8)
    assert n_ok > 300


# ---------------------------------------------------- IK derivatives (exact)
def test_joint_trajectory_derivatives_along_the_helix(model):
    t = np.linspace(0.0, 4.0, 17)
    h = 1e-5
    q, qd, qdd = model.joint_trajectory(*helix(t))
    q_p, qd_p, _ = model.joint_trajectory(*helix(t + h))
    q_m, qd_m, _ = model.joint_trajectory(*helix(t - h))
    np.testing.assert_allclose(qd, (q_p - q_m) / (2 * h), rtol=0, atol=1e-7)
    np.testing.assert_allclose(qdd, (qd_p - qd_m) / (2 * h), rtol=0, atol=1e-7)
    # second difference of q itself (coarser step: roundoff ~ eps |q| / h^2)
    h2 = 1e-3
    q_p2 = model.joint_trajectory(*helix(t + h2))[0]
    q_m2 = model.joint_trajectory(*helix(t - h2))[0]
    np.testing.assert_allclose(qdd, (q_p2 - 2 * q + q_m2) / h2**2, rtol=0, atol=2e-5)
    # the derivatives are not trivially zero
    assert np.abs(qd).max() > 0.1 and np.abs(qdd).max() > 0.1


def test_joint_trajectory_derivatives_random_paths(model, points, rng):
    """P(t) = P0 + a sin(w t + c) per axis, exact derivatives, through each sample point."""
    h = 1e-5
    for P0 in points[::3]:
        a = rng.uniform(-0.5, 0.5, 3)
        w = rng.uniform(0.5, 3.0, 3)
        c = rng.uniform(0, 2 * np.pi, 3)

        def path(t):
            return P0 + a * np.sin(w * t + c), a * w * np.cos(w * t + c), -a * w * w * np.sin(w * t + c)

        t0 = 0.3
        q, qd, qdd = model.joint_trajectory(*path(t0))
        q_p, qd_p, _ = model.joint_trajectory(*path(t0 + h))
        q_m, qd_m, _ = model.joint_trajectory(*path(t0 - h))
        np.testing.assert_allclose(qd, (q_p - q_m) / (2 * h), rtol=0, atol=1e-7)
        np.testing.assert_allclose(qdd, (qd_p - qd_m) / (2 * h), rtol=0, atol=1e-7)


def test_ik_derivatives_reproduce_the_load_motion(model):
    """J(q_d) q_d_dot = P_dot and J q_d_ddot + Jdot q_d_dot = P_ddot."""
    P, Pd, Pdd = helix(np.linspace(0.0, 4.0, 9))
    q, qd, qdd = model.joint_trajectory(P, Pd, Pdd)
    J = model.load_jacobian(q)
    np.testing.assert_allclose(np.einsum("nij,nj->ni", J, qd), Pd, rtol=0, atol=1e-10)
    np.testing.assert_allclose(model.load_velocity(q, qd), Pd, rtol=0, atol=1e-10)
    np.testing.assert_allclose(model.load_acceleration(q, qd, qdd), Pdd, rtol=0, atol=1e-9)


def test_joint_trajectory_defaults_to_rest(model, points):
    q, qd, qdd = model.joint_trajectory(points[3])
    assert not qd.any() and not qdd.any()
    np.testing.assert_array_equal(q, model.inverse_kinematics(points[3]))


# ---------------------------------------------------------------- Jacobians
def test_load_jacobian_against_finite_differences(model, configs):
    eps = 1e-6
    for q in configs:
        J = model.load_jacobian(q)
        assert J.shape == (3, model.dof)
        Jfd = np.empty_like(J)
        for j in range(model.dof):
            e = np.zeros(model.dof)
            e[j] = eps
            Jfd[:, j] = (model.forward_kinematics(q + e) - model.forward_kinematics(q - e)) / (2 * eps)
        np.testing.assert_allclose(J, Jfd, rtol=0, atol=1e-6 * (1 + np.abs(J).max()))


def test_load_jacobian_derivative_against_finite_differences(model, configs, rng):
    eps = 1e-6
    for q in configs:
        qd = random_qdot(rng, model.dof)
        Jd = model.load_jacobian_derivative(q, qd)
        Jfd = (model.load_jacobian(q + eps * qd) - model.load_jacobian(q - eps * qd)) / (2 * eps)
        np.testing.assert_allclose(Jd, Jfd, rtol=0, atol=1e-6 * (1 + np.abs(Jd).max()))
        assert np.abs(Jd).max() > 1e-3


def test_load_velocity_and_acceleration(model, configs, rng):
    eps = 1e-6
    for q in configs:
        qd = random_qdot(rng, model.dof)
        qdd = random_qdot(rng, model.dof)
        v = model.load_velocity(q, qd)
        np.testing.assert_allclose(v, model.load_jacobian(q) @ qd, rtol=0, atol=1e-12)
        # physics: the load's velocity along a path q(t) = q + t qd
        vfd = (model.forward_kinematics(q + eps * qd) - model.forward_kinematics(q - eps * qd)) / (2 * eps)
        np.testing.assert_allclose(v, vfd, rtol=0, atol=1e-7)
        # second derivative of P along q(t) = q + t qd + t^2/2 qdd
        h = 1e-3
        Pp = model.forward_kinematics(q + h * qd + 0.5 * h * h * qdd)
        Pm = model.forward_kinematics(q - h * qd + 0.5 * h * h * qdd)
        afd = (Pp - 2 * model.forward_kinematics(q) + Pm) / h**2
        np.testing.assert_allclose(model.load_acceleration(q, qd, qdd), afd, rtol=0, atol=1e-4)


def test_batched_kinematics_equal_single_calls(model, configs, rng):
    qd = random_qdot(rng, model.dof, len(configs))
    P = model.forward_kinematics(configs)
    J = model.load_jacobian(configs)
    Jd = model.load_jacobian_derivative(configs, qd)
    V = model.load_velocity(configs, qd)
    qdd = random_qdot(rng, model.dof, len(configs))
    Acc = model.load_acceleration(configs, qd, qdd)
    tips = model.boom_tips(configs)
    pts = P[: len(P) // 2]
    qi, qdi, qddi = model.joint_trajectory(pts, 0.3 * np.ones_like(pts), -0.2 * np.ones_like(pts))
    for n, q in enumerate(configs):
        np.testing.assert_allclose(P[n], model.forward_kinematics(q), rtol=1e-14, atol=1e-14)
        np.testing.assert_allclose(J[n], model.load_jacobian(q), rtol=1e-14, atol=1e-14)
        np.testing.assert_allclose(Jd[n], model.load_jacobian_derivative(q, qd[n]), rtol=1e-14, atol=1e-14)
        np.testing.assert_allclose(V[n], model.load_velocity(q, qd[n]), rtol=1e-14, atol=1e-14)
        np.testing.assert_allclose(Acc[n], model.load_acceleration(q, qd[n], qdd[n]), rtol=1e-14, atol=1e-14)
        np.testing.assert_allclose(tips[n], model.boom_tips(q), rtol=1e-14, atol=1e-14)
    for n, Pn in enumerate(pts):
        a, b, c = model.joint_trajectory(Pn, 0.3 * np.ones(3), -0.2 * np.ones(3))
        np.testing.assert_allclose(qi[n], a, rtol=1e-14, atol=1e-14)
        np.testing.assert_allclose(qdi[n], b, rtol=1e-14, atol=1e-14)
        np.testing.assert_allclose(qddi[n], c, rtol=1e-14, atol=1e-14)


# ---------------------------------------------------------------- bad input
def _bad_shapes(width):
    return [np.zeros(width + 1), np.zeros(width - 1), np.zeros((2, width + 1)), np.zeros((2, 3, width)),
            np.zeros((0, width)), np.float64(1.0), "abc"]


def test_bad_q_raises_naming_q(model, configs):
    q = configs[0]
    for bad in _bad_shapes(model.dof):
        for fn in (model.forward_kinematics, model.load_jacobian, model.boom_tips):
            with pytest.raises(ValueError, match=r"^q must"):
                fn(bad)
    for value in (np.nan, np.inf, -np.inf):
        qb = q.copy()
        qb[4] = value
        with pytest.raises(ValueError, match=r"^q must be finite"):
            model.forward_kinematics(qb)
        with pytest.raises(ValueError, match=r"^q must be finite"):
            model.load_velocity(qb, np.zeros(model.dof))


def test_bad_qdot_raises_naming_qdot(model, configs):
    q = configs[0]
    for bad in _bad_shapes(model.dof):
        with pytest.raises(ValueError, match=r"^qdot must"):
            model.load_velocity(q, bad)
    with pytest.raises(ValueError, match=r"^qdot must be finite"):
        model.load_jacobian_derivative(q, np.full(model.dof, np.nan))
    with pytest.raises(ValueError, match=r"^qdot must have the shape of q"):
        model.load_velocity(configs[:3], np.zeros((2, model.dof)))
    with pytest.raises(ValueError, match=r"^qddot must"):
        model.load_acceleration(q, np.zeros(model.dof), np.zeros(model.dof + 2))


def test_bad_P_raises_naming_P(model, points):
    for bad in _bad_shapes(3):
        with pytest.raises(ValueError, match=r"^P must"):
            model.inverse_kinematics(bad)
    with pytest.raises(ValueError, match=r"^P must be finite"):
        model.inverse_kinematics([10.0, np.nan, 8.0])
    with pytest.raises(ValueError, match=r"^P_dot must be finite"):
        model.joint_trajectory(points[0], [0.0, np.inf, 0.0])
    with pytest.raises(ValueError, match=r"^P_ddot must"):
        model.joint_trajectory(points[0], None, [0.0, 0.0])
    with pytest.raises(ValueError, match=r"P_dot and P_ddot must have the shape of P"):
        model.joint_trajectory(points[:4], np.zeros((3, 3)))


# ----------------------------------------------------------- workspace (IK)
def _outside_targets(model):
    p = model.params
    tip_z = p.boom_length * math.sin(p.luffing_angle)
    c = p.centroid
    targets = {
        "above the tips": [c[0], c[1], tip_z + 2.0] if p.luffing == "fixed" else [c[0], c[1], p.boom_length + 1.0],
        "far above": [c[0] + 3.0, c[1], 200.0],
        "over slewing axis 1": [0.0, 0.0, 5.0],
        "over slewing axis 3": [p.crane_spacing / 2, p.crane_spacing * math.sqrt(3) / 2, 5.0],
    }
    if p.luffing == "fixed":
        targets["nearly in the tips' plane"] = [c[0], c[1], tip_z - 0.05]
        targets["far away, cables nearly horizontal"] = [2000.0, 2000.0, 5.0]
    else:
        # the boom cannot reach with tip distance d: L cos(theta) = r - d + s > L
        targets["boom cannot reach (far)"] = [60.0, c[1], 5.0]
        # too close: r - d + s <= 0 (theta would exceed 90 deg)
        targets["boom cannot reach (close)"] = [2.0, 1.0, 5.0]
    return targets


def test_targets_outside_the_workspace_raise(model):
    for name, P in _outside_targets(model).items():
        with pytest.raises(WorkspaceError) as info:
            model.inverse_kinematics(P)
        assert isinstance(info.value, InfeasibleConfigurationError) and isinstance(info.value, ValueError), name
        assert "inverse_kinematics" in str(info.value), name
        assert info.value.index is None


def test_workspace_error_in_a_batch_names_the_state(model, points):
    P = points[:5].copy()
    P[3] = [0.0, 0.0, 5.0]  # over slewing axis 1
    with pytest.raises(WorkspaceError, match="state 3 of the batch") as info:
        model.inverse_kinematics(P)
    assert info.value.index == 3


def test_target_nearly_in_the_tips_plane_is_reported_singular():
    """Fixed luffing: a target 5 cm below the tips' (horizontal) plane."""
    params = CPMMCParams(luffing="fixed")
    model = CPMMCModel(params)
    tip_height = params.boom_length * math.sin(params.luffing_angle)
    with pytest.raises(WorkspaceError, match="singular"):
        model.inverse_kinematics([10.0, 5.77, tip_height - 0.05])


# ------------------------------------------------------ infeasible q (FK)
def test_cables_too_short_have_no_root(model, configs):
    q = configs[0].copy()
    tips = model.boom_tips(q)
    spacing = min(np.linalg.norm(tips[i] - tips[j]) for i, j in ((0, 1), (1, 2), (0, 2)))
    q[3:6] = 0.4 * spacing  # two spheres of radius 0.4 * spacing cannot meet
    with pytest.raises(InfeasibleConfigurationError, match="do not intersect") as info:
        model.forward_kinematics(q)
    assert info.value.status == 1
    assert not isinstance(info.value, WorkspaceError)
    for fn in (model.load_jacobian, model.mass_matrix, model.gravity_vector):
        with pytest.raises(InfeasibleConfigurationError, match="do not intersect"):
            fn(q)


def test_non_positive_cable_length_is_infeasible(model, configs):
    """Regression: |l| used to be used silently (a mirrored Jacobian)."""
    for bad in (0.0, -configs[0][3]):
        q = configs[0].copy()
        q[3] = bad
        with pytest.raises(InfeasibleConfigurationError, match="cable length is <= 0"):
            model.forward_kinematics(q)
        with pytest.raises(InfeasibleConfigurationError):
            model.load_jacobian(q)


def test_load_nearly_in_the_tips_plane_is_singular(model, configs):
    q = configs[0].copy()
    tips = model.boom_tips(q)
    n = tip_plane_normal(tips)
    centre = tips.mean(axis=0)
    for depth in (0.05, 1e-3):
        X = centre - depth * n
        q[3:6] = np.linalg.norm(X - tips, axis=1)
        with pytest.raises(InfeasibleConfigurationError, match="singular.*plane") as info:
            model.forward_kinematics(q)
        assert info.value.status == 3
    # clearly below the plane the same construction is feasible and returns X
    X = centre - 5.0 * n
    q[3:6] = np.linalg.norm(X - tips, axis=1)
    np.testing.assert_allclose(model.forward_kinematics(q), X, atol=1e-9)


def test_batch_error_reports_the_failing_state(model, configs):
    q = configs[:6].copy()
    q[4, 3:6] = 0.1
    with pytest.raises(InfeasibleConfigurationError, match="state 4 of the batch") as info:
        model.forward_kinematics(q)
    assert info.value.index == 4


def test_cylinder_out_of_range_is_rejected():
    model = CPMMCModel(CPMMCParams(luffing="actuated"))
    q = model.inverse_kinematics([10.0, 5.77, 8.0])
    for lc in (100.0, 0.01):
        qb = q.copy()
        qb[7] = lc
        with pytest.raises(InfeasibleConfigurationError):
            model.boom_tips(qb)
        with pytest.raises(InfeasibleConfigurationError):
            model.forward_kinematics(qb)
