"""Kinematics of the CPMMC as numba kernels (docs/model.md section 4; paper eqs. 2-35).

Every kernel works on **one** state with plain float64 arrays and writes its
results into arrays the caller provides, so that the single env, the vector
env (through :mod:`cpmmc_gym.batch`), the controllers and the tests all run
the same code.  :class:`cpmmc_gym.model.CPMMCModel` is the validated public
face of these kernels.

Status codes returned by the kernels are defined, with their messages, in
:mod:`cpmmc_gym.status` (re-exported here): 0 ok, 1 no trilateration root
(cables too short for the tips' spacing), 2 boom tips (nearly) collinear,
3 load (nearly) in the plane of the tips, 4 non-finite state, 5 target outside
the workspace.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ._jit import JIT_OPTIONS

from .status import (  # noqa: F401  (re-exported: the kernels' codes)
    COLLINEAR_TIPS,
    LOAD_IN_TIP_PLANE,
    NO_INTERSECTION,
    NON_FINITE,
    OK,
    OUTSIDE_WORKSPACE,
    STATUS_MESSAGES,
)
from .params import (
    IDX_COS_THETA,
    IDX_F,
    IDX_H,
    IDX_L,
    IDX_LS,
    IDX_OX,
    IDX_OY,
    IDX_PSI,
    IDX_S,
    IDX_SIN_THETA,
    IDX_SINGULAR_TOL,
    IDX_THETA,
    IDX_TIP_DISTANCE,
)

#: rows of the scratch array of :func:`load_kinematics_kernel` (9 columns)
WORK_ROWS = 33


# --------------------------------------------------------------------------- luffing
@njit(**JIT_OPTIONS)
def luffing_angle_from_cylinder(lc, p):
    """theta(l_c) and its first two derivatives (eq. 5 inverted, docs/model.md s. 1).

    l_c^2 = l_s^2 + f^2 + h^2 - 2 l_s R cos(theta + alpha), R = sqrt(f^2+h^2),
    alpha = atan2(h, f).  Returns (theta, dtheta/dlc, d2theta/dlc2); theta is
    NaN when l_c is outside the cylinder's geometric range.
    """
    ls = p[IDX_LS]
    f = p[IDX_F]
    h = p[IDX_H]
    R = math.sqrt(f * f + h * h)
    alpha = math.atan2(h, f)
    k = (ls * ls + f * f + h * h - lc * lc) / (2.0 * ls)
    c = k / R
    if c <= -1.0 or c >= 1.0:
        return math.nan, math.nan, math.nan
    beta = math.acos(c)  # = theta + alpha
    sb = math.sin(beta)
    d1 = lc / (ls * R * sb)
    d2 = (1.0 - lc * math.cos(beta) * d1 / sb) / (ls * R * sb)
    return beta - alpha, d1, d2


@njit(**JIT_OPTIONS)
def cylinder_length_from_angle(theta, p):
    """l_c(theta) from eq. 5: l_c^2 = l_s^2 + f^2 + h^2 - 2 l_s (f cos theta - h sin theta)."""
    ls = p[IDX_LS]
    f = p[IDX_F]
    h = p[IDX_H]
    return math.sqrt(ls * ls + f * f + h * h - 2.0 * ls * (f * math.cos(theta) - h * math.sin(theta)))


@njit(**JIT_OPTIONS)
def luffing_state(q, qdot, i, p, actuated):
    """(theta_i, dtheta/dlc, d2theta/dlc2, thetadot_i, lcdot_i) of crane i."""
    if actuated:
        th, d1, d2 = luffing_angle_from_cylinder(q[6 + i], p)
        lcd = qdot[6 + i]
        return th, d1, d2, d1 * lcd, lcd
    return p[IDX_THETA], 0.0, 0.0, 0.0, 0.0


# --------------------------------------------------------------------------- tips
@njit(**JIT_OPTIONS)
def crane_geometry_kernel(q, qdot, p, actuated, geo, tips):
    """Per-crane trigonometry and the boom tips A_i (docs/model.md s. 1, eqs. 11-14).

    ``geo`` (3, 8) receives, per crane, [cos(psi_i + phi_i), sin(psi_i + phi_i),
    cos theta_i, sin theta_i, dtheta/dlc, d2theta/dlc2, theta_dot_i, lc_dot_i]
    and ``tips`` (3, 3) the tips A_i = O_i + (L cos theta_i - s) u_i + L sin theta_i e_z,
    u_i = (cos(psi_i + phi_i), sin(psi_i + phi_i), 0).  Every other kernel reads
    its trigonometry from here, so each sine and cosine is computed once.
    Returns OUTSIDE_WORKSPACE when a cylinder length is outside its range.
    """
    L = p[IDX_L]
    s = p[IDX_S]
    for i in range(3):
        if actuated:
            th, d1, d2 = luffing_angle_from_cylinder(q[6 + i], p)
            if not math.isfinite(th):
                return OUTSIDE_WORKSPACE
            cth = math.cos(th)
            sth = math.sin(th)
            lcd = qdot[6 + i]
        else:
            cth = p[IDX_COS_THETA]
            sth = p[IDX_SIN_THETA]
            d1 = 0.0
            d2 = 0.0
            lcd = 0.0
        ang = p[IDX_PSI + i] + q[i]
        cu = math.cos(ang)
        su = math.sin(ang)
        geo[i, 0] = cu
        geo[i, 1] = su
        geo[i, 2] = cth
        geo[i, 3] = sth
        geo[i, 4] = d1
        geo[i, 5] = d2
        geo[i, 6] = d1 * lcd
        geo[i, 7] = lcd
        rho = L * cth - s
        tips[i, 0] = p[IDX_OX + i] + rho * cu
        tips[i, 1] = p[IDX_OY + i] + rho * su
        tips[i, 2] = L * sth
    return OK


@njit(**JIT_OPTIONS)
def boom_tips_kernel(q, p, actuated, tips):
    """Boom tips A_i into ``tips`` (3, 3); NaN rows when a cylinder length is out of range."""
    geo = np.empty((3, 8))
    if crane_geometry_kernel(q, q, p, actuated, geo, tips) != OK:
        tips[:, :] = math.nan


@njit(**JIT_OPTIONS)
def trilaterate(tips, lengths, tol, out):
    """Load position P from three sphere centres and radii (eqs. 15-31).

    Of the two roots, the one below the plane of the tips is taken (the load
    hangs).  Writes P into ``out`` and returns a status code.
    """
    ax = tips[1, 0] - tips[0, 0]
    ay = tips[1, 1] - tips[0, 1]
    az = tips[1, 2] - tips[0, 2]
    d = math.sqrt(ax * ax + ay * ay + az * az)
    if not d > 0.0:
        return COLLINEAR_TIPS
    ex0 = ax / d
    ex1 = ay / d
    ex2 = az / d
    bx = tips[2, 0] - tips[0, 0]
    by = tips[2, 1] - tips[0, 1]
    bz = tips[2, 2] - tips[0, 2]
    i_ = ex0 * bx + ex1 * by + ex2 * bz
    cx = bx - i_ * ex0
    cy = by - i_ * ex1
    cz = bz - i_ * ex2
    j_ = math.sqrt(cx * cx + cy * cy + cz * cz)
    if j_ < 1e-6 * d:
        return COLLINEAR_TIPS
    ey0 = cx / j_
    ey1 = cy / j_
    ey2 = cz / j_
    ez0 = ex1 * ey2 - ex2 * ey1
    ez1 = ex2 * ey0 - ex0 * ey2
    ez2 = ex0 * ey1 - ex1 * ey0
    l1 = lengths[0]
    l2 = lengths[1]
    l3 = lengths[2]
    x = (l1 * l1 - l2 * l2 + d * d) / (2.0 * d)
    y = (l1 * l1 - l3 * l3 + i_ * i_ + j_ * j_) / (2.0 * j_) - i_ * x / j_
    z2 = l1 * l1 - x * x - y * y
    if not math.isfinite(z2):
        return NON_FINITE
    if z2 < 0.0:
        return NO_INTERSECTION
    z = math.sqrt(z2)
    # The hanging root: the one whose offset along the plane normal points down.
    if ez2 > 0.0:
        z = -z
    out[0] = tips[0, 0] + x * ex0 + y * ey0 + z * ez0
    out[1] = tips[0, 1] + x * ex1 + y * ey1 + z * ez1
    out[2] = tips[0, 2] + x * ex2 + y * ey2 + z * ez2
    # Distance to the tips' plane relative to the shortest cable.
    lmin = min(l1, min(l2, l3))
    if abs(z) < tol * lmin:
        return LOAD_IN_TIP_PLANE
    return OK


@njit(**JIT_OPTIONS)
def _checked_geometry(q, qdot, p, actuated, geo, tips, out):
    """Validity checks, crane geometry and trilateration; the one FK path."""
    for k in range(q.shape[0]):
        if not (math.isfinite(q[k]) and math.isfinite(qdot[k])):
            return NON_FINITE
    for i in range(3):
        if not q[3 + i] > 0.0:
            return NO_INTERSECTION  # a cable of length <= 0 (|l| would give a mirrored, wrong P)
    if crane_geometry_kernel(q, qdot, p, actuated, geo, tips) != OK:
        return OUTSIDE_WORKSPACE  # cylinder length out of its geometric range
    return trilaterate(tips, q[3:6], p[IDX_SINGULAR_TOL], out)


@njit(**JIT_OPTIONS)
def forward_kinematics_kernel(q, p, actuated, tips, out):
    """P = FK(q): boom tips then trilateration.  Returns a status code."""
    geo = np.empty((3, 8))
    return _checked_geometry(q, q, p, actuated, geo, tips, out)


@njit(**JIT_OPTIONS)
def lateral_force_kernel(q, P, tips, tensions, p, out):
    """Lateral force on each boom tip (docs/model.md s. 6, Figs. 24-25) into ``out`` (3,).

    F_lat,i = T_i (P - A_i)/l_i . n_i with n_i = e_z x u_i, the component of
    cable i's pull normal to boom i's vertical plane [N].
    """
    for i in range(3):
        ang = p[IDX_PSI + i] + q[i]
        rx = P[0] - tips[i, 0]
        ry = P[1] - tips[i, 1]
        out[i] = tensions[i] * (-rx * math.sin(ang) + ry * math.cos(ang)) / q[3 + i]


@njit(**JIT_OPTIONS)
def _inv3(a, out):
    """Inverse of a 3x3 matrix into ``out``; returns the determinant."""
    c00 = a[1, 1] * a[2, 2] - a[1, 2] * a[2, 1]
    c01 = a[1, 2] * a[2, 0] - a[1, 0] * a[2, 2]
    c02 = a[1, 0] * a[2, 1] - a[1, 1] * a[2, 0]
    det = a[0, 0] * c00 + a[0, 1] * c01 + a[0, 2] * c02
    if det == 0.0:
        return det
    r = 1.0 / det
    out[0, 0] = c00 * r
    out[1, 0] = c01 * r
    out[2, 0] = c02 * r
    out[0, 1] = (a[0, 2] * a[2, 1] - a[0, 1] * a[2, 2]) * r
    out[1, 1] = (a[0, 0] * a[2, 2] - a[0, 2] * a[2, 0]) * r
    out[2, 1] = (a[0, 1] * a[2, 0] - a[0, 0] * a[2, 1]) * r
    out[0, 2] = (a[0, 1] * a[1, 2] - a[0, 2] * a[1, 1]) * r
    out[1, 2] = (a[0, 2] * a[1, 0] - a[0, 0] * a[1, 2]) * r
    out[2, 2] = (a[0, 0] * a[1, 1] - a[0, 1] * a[1, 0]) * r
    return det


@njit(**JIT_OPTIONS)
def load_kinematics_kernel(q, qdot, p, actuated, work, P, Pdot, J, Jdot):
    """Load position, velocity, Jacobian and its time derivative (docs/model.md s. 4).

    Differentiating |P - A_i(q)|^2 = l_i^2 gives Phi Pdot = W qdot, with Phi
    the 3x3 matrix of rows r_i = (P - A_i)^T and W row i equal to
    r_i^T dA_i/dq + l_i e_{l_i}^T, so J = Phi^{-1} W (one 3x3 inverse).  Once
    more: Jdot = Phi^{-1} (Wdot - Phidot J), and P_ddot = J q_ddot + Jdot qdot.

    ``work`` is a (:data:`WORK_ROWS`, 9) scratch array.  Returns a status code.
    """
    dof = q.shape[0]
    L = p[IDX_L]
    s = p[IDX_S]
    tips = work[0:3, 0:3]
    Phi_inv = work[3:6, 0:3]
    Phi = work[6:9, 0:3]
    Adot = work[9:12, 0:3]
    dAphi = work[12:15, 0:3]
    dAlc = work[15:18, 0:3]
    dAlc_dt = work[18:21, 0:3]
    dAphi_dt = work[21:24, 0:3]
    W = work[24:27, 0:dof]
    Wdot = work[27:30, 0:dof]
    geo = work[30:33, 0:8]
    st = _checked_geometry(q, qdot, p, actuated, geo, tips, P)
    if st != OK:
        return st
    for r in range(3):
        for c in range(dof):
            W[r, c] = 0.0
            Wdot[r, c] = 0.0
    for i in range(3):
        for c in range(3):
            Phi[i, c] = P[c] - tips[i, c]
    det = _inv3(Phi, Phi_inv)
    if det == 0.0 or not math.isfinite(det):
        return LOAD_IN_TIP_PLANE
    for i in range(3):
        cu = geo[i, 0]
        su = geo[i, 1]
        cth = geo[i, 2]
        sth = geo[i, 3]
        d1 = geo[i, 4]
        d2 = geo[i, 5]
        thd = geo[i, 6]
        lcd = geo[i, 7]
        phid = qdot[i]
        rho = L * cth - s
        rhod = -L * sth * thd
        # dA/dphi = rho n, n = (-su, cu, 0); d/dt = rhod n + rho ndot, ndot = -u phid
        dAphi[i, 0] = -rho * su
        dAphi[i, 1] = rho * cu
        dAphi[i, 2] = 0.0
        dAphi_dt[i, 0] = -rhod * su - rho * cu * phid
        dAphi_dt[i, 1] = rhod * cu - rho * su * phid
        dAphi_dt[i, 2] = 0.0
        # dA/dtheta = (-L sth cu, -L sth su, L cth); dA/dlc = theta' dA/dtheta
        dth0 = -L * sth * cu
        dth1 = -L * sth * su
        dth2 = L * cth
        dth0_dt = -L * cth * thd * cu + L * sth * su * phid
        dth1_dt = -L * cth * thd * su - L * sth * cu * phid
        dth2_dt = -L * sth * thd
        dAlc[i, 0] = d1 * dth0
        dAlc[i, 1] = d1 * dth1
        dAlc[i, 2] = d1 * dth2
        dAlc_dt[i, 0] = d2 * lcd * dth0 + d1 * dth0_dt
        dAlc_dt[i, 1] = d2 * lcd * dth1 + d1 * dth1_dt
        dAlc_dt[i, 2] = d2 * lcd * dth2 + d1 * dth2_dt
        for c in range(3):
            Adot[i, c] = dAphi[i, c] * phid + dAlc[i, c] * lcd
        W[i, i] = Phi[i, 0] * dAphi[i, 0] + Phi[i, 1] * dAphi[i, 1]
        W[i, 3 + i] = q[3 + i]
        if actuated:
            W[i, 6 + i] = Phi[i, 0] * dAlc[i, 0] + Phi[i, 1] * dAlc[i, 1] + Phi[i, 2] * dAlc[i, 2]
    # J = Phi^{-1} W
    for r in range(3):
        for c in range(dof):
            J[r, c] = Phi_inv[r, 0] * W[0, c] + Phi_inv[r, 1] * W[1, c] + Phi_inv[r, 2] * W[2, c]
    for r in range(3):
        acc = 0.0
        for c in range(dof):
            acc += J[r, c] * qdot[c]
        Pdot[r] = acc
    # Wdot and Phidot J, then Jdot = Phi^{-1} (Wdot - Phidot J)
    for i in range(3):
        rd0 = Pdot[0] - Adot[i, 0]
        rd1 = Pdot[1] - Adot[i, 1]
        rd2 = Pdot[2] - Adot[i, 2]
        Wdot[i, i] = (
            rd0 * dAphi[i, 0] + rd1 * dAphi[i, 1] + Phi[i, 0] * dAphi_dt[i, 0] + Phi[i, 1] * dAphi_dt[i, 1]
        )
        Wdot[i, 3 + i] = qdot[3 + i]
        if actuated:
            Wdot[i, 6 + i] = (
                rd0 * dAlc[i, 0] + rd1 * dAlc[i, 1] + rd2 * dAlc[i, 2]
                + Phi[i, 0] * dAlc_dt[i, 0] + Phi[i, 1] * dAlc_dt[i, 1] + Phi[i, 2] * dAlc_dt[i, 2]
            )
        for c in range(dof):
            Wdot[i, c] -= rd0 * J[0, c] + rd1 * J[1, c] + rd2 * J[2, c]
    for r in range(3):
        for c in range(dof):
            Jdot[r, c] = Phi_inv[r, 0] * Wdot[0, c] + Phi_inv[r, 1] * Wdot[1, c] + Phi_inv[r, 2] * Wdot[2, c]
    return OK


# --------------------------------------------------------------------------- inverse
@njit(**JIT_OPTIONS)
def inverse_kinematics_kernel(P, Pd, Pdd, p, actuated, q, qd, qdd):
    """The paper's constrained inverse kinematics with exact derivatives.

    Constraint (a), eq. 35: seen from above each boom points at the load, so
    phi_i = atan2(P - O_i) - psi_i.  Constraint (b), eqs. 32-34 (9-input
    model only): the horizontal tip-to-load distance is d, so
    L cos theta_i = r_i - d + s, then l_ci from eq. 5.  l_i = |P - A_i|.

    (Pd, Pdd) are the load's velocity and acceleration; (qd, qdd) receive the
    exact joint velocity and acceleration of that constrained solution.
    Returns a status code (OUTSIDE_WORKSPACE when a boom cannot reach, a
    cable would have length <= 0, or the load would not hang below the tips,
    i.e. below each tip and below the plane through them: forward kinematics
    of the result must give P back); or the forward-kinematics code when the
    configuration reaching P is singular (far targets put the load in the
    plane of the tips), which :class:`cpmmc_gym.CPMMCModel` reports as outside
    the workspace too.
    """
    L = p[IDX_L]
    s = p[IDX_S]
    for c in range(3):
        if not (math.isfinite(P[c]) and math.isfinite(Pd[c]) and math.isfinite(Pdd[c])):
            return NON_FINITE
    for i in range(3):
        dx = P[0] - p[IDX_OX + i]
        dy = P[1] - p[IDX_OY + i]
        dxd = Pd[0]
        dyd = Pd[1]
        dxdd = Pdd[0]
        dydd = Pdd[1]
        r2 = dx * dx + dy * dy
        r = math.sqrt(r2)
        if r < 1e-3:
            return OUTSIDE_WORKSPACE  # load above the slewing axis: heading undefined
        ang = math.atan2(dy, dx)
        phi = ang - p[IDX_PSI + i]
        phi = math.atan2(math.sin(phi), math.cos(phi))  # wrap to (-pi, pi]
        cross = dx * dyd - dy * dxd
        phid = cross / r2
        r2d = 2.0 * (dx * dxd + dy * dyd)
        phidd = ((dx * dydd - dy * dxdd) * r2 - cross * r2d) / (r2 * r2)
        rd = (dx * dxd + dy * dyd) / r
        rdd = (dxd * dxd + dyd * dyd + dx * dxdd + dy * dydd - rd * rd) / r
        if actuated:
            cth = (r - p[IDX_TIP_DISTANCE] + s) / L
            if not (0.0 < cth < 1.0):
                return OUTSIDE_WORKSPACE  # the boom cannot reach with tip distance d
            th = math.acos(cth)
            sth = math.sin(th)
            thd = -rd / (L * sth)
            thdd = -(rdd + L * cth * thd * thd) / (L * sth)
            lc = cylinder_length_from_angle(th, p)
            g1 = p[IDX_LS] * (p[IDX_F] * sth + p[IDX_H] * cth)
            g1p = p[IDX_LS] * (p[IDX_F] * cth - p[IDX_H] * sth)
            lcd = g1 * thd / lc
            lcdd = (g1p * thd * thd + g1 * thdd - lcd * lcd) / lc
            q[6 + i] = lc
            qd[6 + i] = lcd
            qdd[6 + i] = lcdd
        else:
            th = p[IDX_THETA]
            sth = math.sin(th)
            cth = math.cos(th)
            thd = 0.0
            thdd = 0.0
        cu = math.cos(ang)
        su = math.sin(ang)
        rho = L * cth - s
        rhod = -L * sth * thd
        rhodd = -L * cth * thd * thd - L * sth * thdd
        A0 = p[IDX_OX + i] + rho * cu
        A1 = p[IDX_OY + i] + rho * su
        A2 = L * sth
        # Adot = rhod u + rho n phid + L cth thd e_z, u = (cu, su), n = (-su, cu)
        Ad0 = rhod * cu - rho * su * phid
        Ad1 = rhod * su + rho * cu * phid
        Ad2 = L * cth * thd
        Add0 = rhodd * cu - 2.0 * rhod * su * phid - rho * (su * phidd + cu * phid * phid)
        Add1 = rhodd * su + 2.0 * rhod * cu * phid + rho * (cu * phidd - su * phid * phid)
        Add2 = L * cth * thdd - L * sth * thd * thd
        v0 = P[0] - A0
        v1 = P[1] - A1
        v2 = P[2] - A2
        if not v2 < 0.0:
            return OUTSIDE_WORKSPACE  # load not below the boom tip
        l = math.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
        vd0 = Pd[0] - Ad0
        vd1 = Pd[1] - Ad1
        vd2 = Pd[2] - Ad2
        ld = (v0 * vd0 + v1 * vd1 + v2 * vd2) / l
        ldd = (
            vd0 * vd0 + vd1 * vd1 + vd2 * vd2
            + v0 * (Pdd[0] - Add0) + v1 * (Pdd[1] - Add1) + v2 * (Pdd[2] - Add2)
            - ld * ld
        ) / l
        q[i] = phi
        qd[i] = phid
        qdd[i] = phidd
        q[3 + i] = l
        qd[3 + i] = ld
        qdd[3 + i] = ldd
    # The trilateration must return this P (hanging root, not singular).
    tips = np.empty((3, 3))
    Pchk = np.empty(3)
    st = forward_kinematics_kernel(q, p, actuated, tips, Pchk)
    if st != OK:
        return st
    # A target below every tip may still lie above the (tilted) plane of the
    # tips; the hanging root is then the other one, so P is not reachable.
    tol = 1e-7 * (1.0 + max(q[3], max(q[4], q[5])))
    for c in range(3):
        if not abs(Pchk[c] - P[c]) <= tol:
            return OUTSIDE_WORKSPACE
    return OK
