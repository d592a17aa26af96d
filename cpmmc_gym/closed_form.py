"""Closed-form (Newton-Euler) forward dynamics of the rigid CPMMC (docs/model.md s. 5).

The Lagrange form M(q) q_ddot + C q_dot + G = tau (:mod:`cpmmc_gym.dynamics`)
hides a structure that makes the forward dynamics explicit.  Write the load
position P as three extra coordinates tied to q by the holonomic constraints
g_i = |P - A_i(q)|^2 - l_i^2 = 0 with multipliers lambda_i.  A winch
coordinate l_i carries no inertia of its own (massless cable and drum), so
its equation reads 0 = tau_{l_i} - 2 lambda_i l_i: the multiplier, i.e. the
cable tension T_i = -tau_{l_i}, is known before anything is solved.  With
r_i = P - A_i and w_i = tau_{l_i} / l_i = -T_i / l_i:

* **load** (Newton):  m P_ddot = sum_i w_i r_i - m g e_z;
* **slewing** (Euler about the slewing axis):
  d/dt(a_i phi_dot_i) = tau_{phi_i} - w_i k_i, with k_i = r_i . dA_i/dphi_i and
  a_i = Jbar cos^2(theta_i) + J_r (eq. 50 plus the turret), so
  a_i phi_ddot_i = tau_{phi_i} - w_i k_i - a_i' l_c_dot_i phi_dot_i;
* **luffing** (9-input model only, Lagrange in l_ci with c_i = Jbar theta_i'^2,
  eq. 49): c_i l_c_ddot_i = tau_{l_ci} - w_i r_i . dA_i/dl_ci
  - 1/2 c_i' l_c_dot_i^2 + 1/2 a_i' phi_dot_i^2 - m_L g l_g cos(theta_i) theta_i';
* **cables**: differentiating |r_i|^2 = l_i^2 twice,
  l_ddot_i = (|r_dot_i|^2 + r_i . (P_ddot - A_ddot_i) - l_dot_i^2) / l_i.

(' is d/dl_ci.)  Each crane is its own 1x1 (6-input) or two decoupled 1x1
(9-input) block; nothing couples the cranes except through P, whose
acceleration is explicit.  The only linear solve is the 3x3 one for the
load velocity (Phi P_dot = (r_i . A_dot_i + l_i l_dot_i)_i, Phi rows r_i),
done by Cramer's rule.  The result equals M^{-1}(tau - C q_dot - G) of the
Lagrange form exactly (``tests/test_closed_form.py`` checks 1e-12).

Implementation: every function works on scalars and tuples of scalars (no
arrays, no scratch), so that the one per-state evaluation :func:`accelerations`
serves every kernel.  The 6-input model's branches write its formulas
without their zero terms (level tips, no luffing; docs/model.md s. 9.5):
under the kernels' fastmath flags LLVM may not drop x * 0.0 itself.  State
tuples always have 9 entries; in the 6-input model the last three are zero
and unused.  Status checks are selects, not
branches, in the order of the kinematics kernels' checks, so a state gets the
same code here as there.

Two ways of running it, one implementation:

* **scalar**: :func:`accelerations_call`, one out-of-line compiled copy,
  called four times per RK4 step by :func:`rk4_substep` (the single-state
  kernels) and by the forward-dynamics kernels below;
* **SIMD**: :func:`block_rk4_stage`, a loop over a block of SIMD_WIDTH
  states whose body is one inlined :func:`accelerations` and its RK4 stage
  update, which LLVM vectorises (the batch RK4 of
  :func:`cpmmc_gym.integrator.rk4_chunk` calls it once per stage).

What makes that loop vectorisable: no call and no branch on per-state data
inside it.  The helpers and :func:`accelerations` are inlined by LLVM
(numba's ``forceinline``), not by numba's IR inliner, whose compile time
grows steeply with the inlined size; the sine and cosine are the branch-free
polynomial :func:`cpmmc_gym.fast_trig.sincos` and the square root the
``llvm.sqrt`` intrinsic (:func:`cpmmc_gym.fast_trig.sqrt`; libm's ``sqrt``
is an opaque call); the status codes are selects; and the loop reads and
writes one flat scratch array at compile-time constant offsets, so LLVM needs
no runtime alias checks (see "SIMD block of states" below).  The fastmath
flags are ``contract, reassoc, arcp, nsz``, never ``nnan``/``ninf``
(:mod:`cpmmc_gym._jit`), so NaN and Inf still reach the status checks.
"""

from __future__ import annotations

import math
from collections import namedtuple

import numpy as np

from numba import njit, prange

from .finite import all_finite9, is_finite
from ._jit import FAST_JIT_OPTIONS
from .status import SINGULAR_MASS_MATRIX
from .fast_trig import sincos, sqrt
from .kinematics import (
    COLLINEAR_TIPS,
    LOAD_IN_TIP_PLANE,
    NO_INTERSECTION,
    NON_FINITE,
    OK,
    OUTSIDE_WORKSPACE,
)
from .params import (
    IDX_BOOM_MASS,
    IDX_COS_THETA,
    IDX_F,
    IDX_G,
    IDX_H,
    IDX_L,
    IDX_LG,
    IDX_LS,
    IDX_OX,
    IDX_OY,
    IDX_PSI,
    IDX_S,
    IDX_SIN_THETA,
    IDX_SINGULAR_TOL,
    IDX_TURRET_INERTIA,
)

# Tiny helpers (selects, tuple arithmetic) are inlined by numba's IR inliner;
# the physics helpers and accelerations are compiled once each and inlined by
# LLVM (``forceinline``): numba's IR inliner copies and re-types the callee at
# every call site, and its compile time grows steeply with the inlined size.
_INLINE = dict(inline="always", **FAST_JIT_OPTIONS)
_LLVM_INLINE = dict(forceinline=True, **FAST_JIT_OPTIONS)

#: states per chunk of the batch kernels: one thread's unit of work (the
#: parfor body then sets up the plant constants once per chunk, not per state)
SOA_CHUNK = 64

PlantConstants = namedtuple(
    "PlantConstants",
    [
        "g",  # gravity [m/s^2]
        "boom_inertia",  # Jbar = m_L L^2 / 3 (eq. 49)
        "turret_inertia",  # J_r
        "fixed_slewing_inertia",  # Jbar cos^2(theta) + J_r at the fixed luffing angle
        "boom_length",  # L
        "boom_foot_offset",  # s
        "ox0", "ox1", "ox2", "oy0", "oy1", "oy2",  # slewing centres O_i
        "psi0", "psi1", "psi2",  # home headings psi_i
        "singular_tol",
        "cos_theta", "sin_theta",  # fixed luffing angle
        "cyl_sum",  # l_s^2 + f^2 + h^2 (eq. 5)
        "inv_2ls_r",  # 1 / (2 l_s R), R = sqrt(f^2 + h^2)
        "inv_ls_r",  # 1 / (l_s R)
        "cos_alpha", "sin_alpha",  # alpha = atan2(h, f)
        "boom_weight_moment",  # m_L g l_g
    ],
)


@njit(**FAST_JIT_OPTIONS)
def plant_constants(p) -> PlantConstants:
    """The constants the closed form reads, from the parameter vector ``p`` (:meth:`CPMMCParams.vector`)."""
    L = p[IDX_L]
    jbar = p[IDX_BOOM_MASS] * L * L / 3.0
    ls = p[IDX_LS]
    f = p[IDX_F]
    h = p[IDX_H]
    R = math.sqrt(f * f + h * h)
    cth = p[IDX_COS_THETA]
    return PlantConstants(
        p[IDX_G], jbar, p[IDX_TURRET_INERTIA], jbar * cth * cth + p[IDX_TURRET_INERTIA], L, p[IDX_S],
        p[IDX_OX], p[IDX_OX + 1], p[IDX_OX + 2], p[IDX_OY], p[IDX_OY + 1], p[IDX_OY + 2],
        p[IDX_PSI], p[IDX_PSI + 1], p[IDX_PSI + 2], p[IDX_SINGULAR_TOL],
        cth, p[IDX_SIN_THETA], ls * ls + f * f + h * h, 1.0 / (2.0 * ls * R), 1.0 / (ls * R),
        f / R, h / R, p[IDX_BOOM_MASS] * p[IDX_G] * p[IDX_LG],
    )


# ------------------------------------------------------------------ selects
@njit(**_INLINE)
def _where(condition, if_true, if_false):
    """``if_true if condition else if_false`` as one select."""
    return if_true if condition else if_false


@njit(**_INLINE)
def code_as_float(code):
    """A status code as the float64 that a block scratch row holds (exact: codes are small integers).

    Through int32: AVX2 converts four int32 to doubles in one instruction,
    but has no conversion of int64, which LLVM would do one lane at a time.
    """
    return float(np.int32(code))


@njit(**_INLINE)
def _first_failure(earlier, later):
    """The status of the earlier check if it failed, else the later one."""
    return later if earlier == OK else earlier


# ------------------------------------------------------------------ one crane
@njit(**_LLVM_INLINE)
def _crane_kinematics(phi, lc, phid, lcd, psi, ox, oy, k, actuated):
    """Trigonometry, tip A_i and tip velocity of one crane (docs/model.md s. 1, 4).

    theta(l_c) without acos: cos(beta) = (l_s^2 + f^2 + h^2 - l_c^2) / (2 l_s R),
    beta = theta + alpha, sin(beta) = +sqrt(1 - cos^2) (beta in (0, pi)), then
    cos/sin(theta) = cos/sin(beta - alpha); theta' = l_c / (l_s R sin beta).
    Returns (cu, su, cth, sth, d1, d2, rho, A_x, A_y, A_z, Ad_x, Ad_y, Ad_z,
    cylinder_in_range) with u = (cu, su, 0) the heading, d1 = theta',
    d2 = theta'', rho = L cos(theta) - s the tip's horizontal reach.
    """
    su, cu = sincos(psi + phi)
    L = k.boom_length
    if actuated:
        cb = (k.cyl_sum - lc * lc) * k.inv_2ls_r
        in_range = (cb > -1.0) & (cb < 1.0)
        sb = sqrt((1.0 - cb) * (1.0 + cb))
        cth = cb * k.cos_alpha + sb * k.sin_alpha
        sth = sb * k.cos_alpha - cb * k.sin_alpha
        d1 = lc * k.inv_ls_r / sb
        d2 = (1.0 - lc * cb * d1 / sb) * k.inv_ls_r / sb
        thd = d1 * lcd
        rho = L * cth - k.boom_foot_offset
        rhod = -L * sth * thd
        # A = O + rho u + L sin(theta) e_z; A_dot = rho_dot u + rho phi_dot n + L cos(theta) theta_dot e_z,
        # n = (-su, cu, 0)
        return (
            cu, su, cth, sth, d1, d2, rho,
            ox + rho * cu, oy + rho * su, L * sth,
            rhod * cu - rho * su * phid, rhod * su + rho * cu * phid, L * cth * thd,
            in_range,
        )
    # fixed luffing: theta_dot = 0, so A_dot = rho phi_dot n.  Written without the zero terms: LLVM may
    # not drop x * 0.0 under the kernels' fastmath flags (it is NaN for an infinite x), and computes it
    cth = k.cos_theta
    sth = k.sin_theta
    rho = L * cth - k.boom_foot_offset
    return (
        cu, su, cth, sth, 0.0, 0.0, rho,
        ox + rho * cu, oy + rho * su, L * sth,
        -(rho * su * phid), rho * cu * phid, 0.0,
        True,
    )


@njit(**_LLVM_INLINE)
def _trilaterate(a0, a1, a2, b0, b1, b2, c0, c1, c2, l1, l2, l3, tol, planar):
    """Hanging root P of |P - A_i| = l_i (s. 4.1), with the checks of
    :func:`cpmmc_gym.kinematics.trilaterate` in its order, as selects.

    The same point by a shorter route than the tip frame of eqs. 15-31
    (docs/model.md s. 9.4): with e1 = A_1 - A_0, e2 = A_2 - A_0 and
    p = P - A_0, subtracting the spheres gives the planes e1 . p = beta1,
    e2 . p = beta2, so p = u + t n with n = e1 x e2,
    u = (beta1 e2 x n + beta2 n x e1) / |n|^2 in the tips' plane and
    t^2 |n|^2 = l_1^2 - |u|^2 =: z2, the squared height of P over that
    plane (the frame's z^2).  One division and one square root, where the
    frame needs three and three, on a shorter chain of dependent
    operations.  The checks are those of the frame in its quantities:
    |A_1 - A_0| = 0 or j < 1e-6 d (j d = |n|, d = |e1|) collinear, z2 not
    finite, z2 < 0 no root, |z| < tol min l_i in the plane.
    ``tests/test_closed_form.py`` checks it against
    :func:`~cpmmc_gym.kinematics.trilaterate`.

    ``planar`` (compile-time): the tips are at one height, a2 = b2 = c2
    (the 6-input model: one fixed luffing angle and boom length for all
    cranes), so the plane is horizontal, n = (0, 0, n_z) and u_z = 0.  The
    same formulas with those zeros left out: LLVM may not drop them itself
    under the kernels' fastmath flags (b2 - a2 and x * 0.0 are NaN for an
    infinite operand).

    Returns (P_x, P_y, P_z, status).
    """
    e1x = b0 - a0
    e1y = b1 - a1
    e2x = c0 - a0
    e2y = c1 - a1
    l1_sq = l1 * l1
    if planar:
        nz = e1x * e2y - e1y * e2x  # n = e1 x e2 = (0, 0, nz), the normal of the tips' plane
        n2 = nz * nz
        e1_sq = e1x * e1x + e1y * e1y
        beta1 = 0.5 * (e1_sq + l1_sq - l2 * l2)
        beta2 = 0.5 * (e2x * e2x + e2y * e2y + l1_sq - l3 * l3)
        inv_n2 = 1.0 / n2
        ux = (beta1 * (e2y * nz) - beta2 * (nz * e1y)) * inv_n2
        uy = (beta2 * (nz * e1x) - beta1 * (e2x * nz)) * inv_n2
        z2 = l1_sq - (ux * ux + uy * uy)
    else:
        e1z = b2 - a2
        e2z = c2 - a2
        nx = e1y * e2z - e1z * e2y  # n = e1 x e2, the normal of the tips' plane
        ny = e1z * e2x - e1x * e2z
        nz = e1x * e2y - e1y * e2x
        n2 = nx * nx + ny * ny + nz * nz
        e1_sq = e1x * e1x + e1y * e1y + e1z * e1z
        beta1 = 0.5 * (e1_sq + l1_sq - l2 * l2)
        beta2 = 0.5 * (e2x * e2x + e2y * e2y + e2z * e2z + l1_sq - l3 * l3)
        inv_n2 = 1.0 / n2
        # u = (beta1 e2 x n + beta2 n x e1) / |n|^2: P's foot in the tips' plane, from A_0
        ux = (beta1 * (e2y * nz - e2z * ny) + beta2 * (ny * e1z - nz * e1y)) * inv_n2
        uy = (beta1 * (e2z * nx - e2x * nz) + beta2 * (nz * e1x - nx * e1z)) * inv_n2
        uz = (beta1 * (e2x * ny - e2y * nx) + beta2 * (nx * e1y - ny * e1x)) * inv_n2
        z2 = l1_sq - (ux * ux + uy * uy + uz * uz)
    t_abs = sqrt(z2 * inv_n2)
    t = _where(nz > 0.0, -t_abs, t_abs)  # the root whose offset along the plane normal points down
    if planar:
        px = a0 + ux
        py = a1 + uy
        pz = a2 + t * nz
    else:
        px = a0 + ux + t * nx
        py = a1 + uy + t * ny
        pz = a2 + uz + t * nz
    lmin = min(l1, min(l2, l3))
    z_min = tol * lmin
    # the first failing check wins, as in the sequential kernel: assign in reverse order
    code = _where(z2 < z_min * abs(z_min), LOAD_IN_TIP_PLANE, OK)  # |z| < tol min l_i (never for min l_i < 0)
    code = _where(z2 < 0.0, NO_INTERSECTION, code)
    code = _where(is_finite(z2), code, NON_FINITE)
    code = _where(n2 < 1e-12 * e1_sq * e1_sq, COLLINEAR_TIPS, code)  # j < 1e-6 d
    code = _where(e1_sq > 0.0, code, COLLINEAR_TIPS)  # d > 0
    return px, py, pz, code


@njit(**_LLVM_INLINE)
def boom_accelerations(rx, ry, rz, geo, phid, lcd, w, f_phi, f_lc, k, actuated):
    """Slewing and luffing accelerations of one crane under a cable force at its tip (s. 9.1, 10.3).

    The cable pulls the tip A_i with the force -w r, r = (rx, ry, rz) = P - A_i,
    i.e. a tension T along r with w = -T / |r| (rigid plant: w = tau_l / l;
    elastic plant: w = -T_i / d_i).  The one implementation of the boom and
    turret equations, shared by both plants:

    * slewing: a phi_ddot = tau_phi - w r . dA/dphi - a' l_c_dot phi_dot;
    * luffing (9-input): c l_c_ddot = tau_lc - w r . dA/dl_c - c'/2 l_c_dot^2
      + a'/2 phi_dot^2 - m_L g l_g cos(theta) theta'.

    ``geo`` is the tuple of :func:`_crane_kinematics`.  Returns (phi_ddot,
    lc_ddot, theta_dot, theta_ddot, rho_dot, rho_ddot, inertias_positive).
    """
    cu, su, cth, sth, d1, d2, rho, ax, ay, az, adx, ady, adz, _ = geo
    L = k.boom_length
    r_n = -rx * su + ry * cu  # r . n
    k_phi = rho * r_n  # r . dA/dphi, dA/dphi = rho n
    if actuated:
        jbar = k.boom_inertia
        a = jbar * cth * cth + k.turret_inertia
        a_p = -2.0 * jbar * cth * sth * d1  # da/dl_c
        c = jbar * d1 * d1
        c_p = 2.0 * jbar * d1 * d2  # dc/dl_c
        phidd = (f_phi - w * k_phi - a_p * lcd * phid) / a
        r_u = rx * cu + ry * su
        k_lc = d1 * L * (cth * rz - sth * r_u)  # r . dA/dl_c, dA/dtheta = (-L sth u, L cth)
        lcdd = (f_lc - w * k_lc - 0.5 * c_p * lcd * lcd + 0.5 * a_p * phid * phid
                - k.boom_weight_moment * cth * d1) / c
        thd = d1 * lcd
        thdd = d1 * lcdd + d2 * lcd * lcd
        rhod = -L * sth * thd
        rhodd = -L * (cth * thd * thd + sth * thdd)
        inertias_ok = (a > 0.0) & (c > 0.0)
    else:
        a = k.fixed_slewing_inertia
        phidd = (f_phi - w * k_phi) / a
        lcdd = 0.0
        thd = 0.0
        thdd = 0.0
        rhod = 0.0
        rhodd = 0.0
        inertias_ok = a > 0.0
    return phidd, lcdd, thd, thdd, rhod, rhodd, inertias_ok


@njit(**_LLVM_INLINE)
def _crane_dynamics(px, py, pz, pdx, pdy, pdz, pddx, pddy, pddz, geo, phid, l, ld, lcd, w, f_phi, f_lc, k, actuated):
    """Slewing, luffing and cable accelerations of one crane, given the load's motion.

    ``geo`` is the tuple of :func:`_crane_kinematics`; w = tau_l / l.  Returns
    (phi_ddot, l_ddot, lc_ddot, inertias_positive).
    """
    cu, su, cth, sth, d1, d2, rho, ax, ay, az, adx, ady, adz, _ = geo
    L = k.boom_length
    rx = px - ax
    ry = py - ay
    rz = pz - az
    phidd, lcdd, thd, thdd, rhod, rhodd, inertias_ok = boom_accelerations(
        rx, ry, rz, geo, phid, lcd, w, f_phi, f_lc, k, actuated
    )
    # A_ddot = (rho_ddot - rho phi_dot^2) u + (2 rho_dot phi_dot + rho phi_ddot) n + L (cth thdd - sth thd^2) e_z,
    # needed only as r . A_ddot, taken in the crane's frame (u, n, e_z): r . A_ddot = a_u r_u + a_n r_n + a_z r_z
    r_u = rx * cu + ry * su
    r_n = -rx * su + ry * cu
    if actuated:
        au = rhodd - rho * phid * phid
        an = 2.0 * rhod * phid + rho * phidd
        addz = L * (cth * thdd - sth * thd * thd)
        r_add = au * r_u + an * r_n + addz * rz
    else:  # fixed luffing, the zero terms left out (as in _crane_kinematics): rho_dot = 0, A_ddot_z = 0
        r_add = rho * (phidd * r_n - phid * phid * r_u)
    rdx = pdx - adx
    rdy = pdy - ady
    rdz = pdz - adz
    ldd = (rdx * rdx + rdy * rdy + rdz * rdz + rx * pddx + ry * pddy + rz * pddz - r_add - ld * ld) / l
    return phidd, ldd, lcdd, inertias_ok


# ------------------------------------------------------------------ one state
@njit(**_LLVM_INLINE)
def _load_kinematics(q, v, k, actuated):
    """The boom tips, the load's position and velocity of one state, and the geometry's status.

    Tips and tip velocities (eqs. 11-14, :func:`_crane_kinematics`), the
    hanging root of the trilateration (eqs. 15-31) and P_dot from
    r_i . (P_dot - A_dot_i) = l_i l_dot_i by Cramer's rule.  Returns
    (g0, g1, g2, P, P_dot, r, status): the three cranes' geometry tuples,
    P and P_dot (3-tuples), r = (r_0, r_1, r_2) = P - A_i (a 9-tuple) and the
    first failing check of the sequential kernels (non-finite state, a cable
    length <= 0, a cylinder out of range, the trilateration's checks, the
    load in the tips' plane), 0 if none.  The one implementation for
    :func:`accelerations` and :func:`load_motion`.
    """
    g0 = _crane_kinematics(q[0], q[6], v[0], v[6], k.psi0, k.ox0, k.oy0, k, actuated)
    g1 = _crane_kinematics(q[1], q[7], v[1], v[7], k.psi1, k.ox1, k.oy1, k, actuated)
    g2 = _crane_kinematics(q[2], q[8], v[2], v[8], k.psi2, k.ox2, k.oy2, k, actuated)
    l0 = q[3]
    l1 = q[4]
    l2 = q[5]
    px, py, pz, tri_code = _trilaterate(
        g0[7], g0[8], g0[9], g1[7], g1[8], g1[9], g2[7], g2[8], g2[9], l0, l1, l2, k.singular_tol, not actuated
    )
    # load velocity: r_i . (P_dot - A_dot_i) = l_i l_dot_i, solved by Cramer's rule
    r0x = px - g0[7]
    r0y = py - g0[8]
    r0z = pz - g0[9]
    r1x = px - g1[7]
    r1y = py - g1[8]
    r1z = pz - g1[9]
    r2x = px - g2[7]
    r2y = py - g2[8]
    r2z = pz - g2[9]
    if actuated:
        b0 = r0x * g0[10] + r0y * g0[11] + r0z * g0[12] + l0 * v[3]
        b1 = r1x * g1[10] + r1y * g1[11] + r1z * g1[12] + l1 * v[4]
        b2 = r2x * g2[10] + r2y * g2[11] + r2z * g2[12] + l2 * v[5]
        c12x = r1y * r2z - r1z * r2y  # columns of adj(Phi): r1 x r2, r2 x r0, r0 x r1
        c12y = r1z * r2x - r1x * r2z
        c12z = r1x * r2y - r1y * r2x
        c20x = r2y * r0z - r2z * r0y
        c20y = r2z * r0x - r2x * r0z
        c20z = r2x * r0y - r2y * r0x
        c01x = r0y * r1z - r0z * r1y
        c01y = r0z * r1x - r0x * r1z
        c01z = r0x * r1y - r0y * r1x
        det = r0x * c12x + r0y * c12y + r0z * c12z
        inv_det = 1.0 / det
        pdx = (b0 * c12x + b1 * c20x + b2 * c01x) * inv_det
        pdy = (b0 * c12y + b1 * c20y + b2 * c01y) * inv_det
        pdz = (b0 * c12z + b1 * c20z + b2 * c01z) * inv_det
    else:
        # fixed luffing: the tips are level and move horizontally (A_dot_z = 0), so the rows r_i of Phi
        # share r_z = P_z - A_z and, with e1 = A_1 - A_0, e2 = A_2 - A_0 (r_1 = r_0 - e1, r_2 = r_0 - e2),
        # det Phi = r_0 . (e1 x e2) = r_z n_z, n_z = e1_x e2_y - e1_y e2_x (docs/model.md s. 9.4).  The
        # horizontal components of Cramer's rule lose their common factor r_z, which leaves a 2x2 rule
        # in the tips' plane; P_dot_z then follows from crane 0's row.  The same solution as the general
        # branch's, in about half the operations
        b0 = r0x * g0[10] + r0y * g0[11] + l0 * v[3]
        b1 = r1x * g1[10] + r1y * g1[11] + l1 * v[4]
        b2 = r2x * g2[10] + r2y * g2[11] + l2 * v[5]
        e1x = g1[7] - g0[7]
        e1y = g1[8] - g0[8]
        e2x = g2[7] - g0[7]
        e2y = g2[8] - g0[8]
        nz = e1x * e2y - e1y * e2x
        det = r0z * nz
        inv_det = 1.0 / det
        pdx = (b0 * (e2y - e1y) - b1 * e2y + b2 * e1y) * (r0z * inv_det)
        pdy = (b0 * (e1x - e2x) + b1 * e2x - b2 * e1x) * (r0z * inv_det)
        pdz = (b0 - r0x * pdx - r0y * pdy) * (nz * inv_det)
    # the first failing check wins: assign in reverse order
    code = _where((det != 0.0) & is_finite(det), OK, LOAD_IN_TIP_PLANE)
    code = _first_failure(tri_code, code)
    code = _where(g0[13] & g1[13] & g2[13], code, OUTSIDE_WORKSPACE)
    code = _where((l0 > 0.0) & (l1 > 0.0) & (l2 > 0.0), code, NO_INTERSECTION)
    code = _where(all_finite9(q) & all_finite9(v), code, NON_FINITE)
    return (g0, g1, g2, (px, py, pz), (pdx, pdy, pdz), (r0x, r0y, r0z, r1x, r1y, r1z, r2x, r2y, r2z), code)


@njit(**_LLVM_INLINE)
def accelerations(q, v, f, mass, k, actuated, check_result=True):
    """q_ddot of one state by the closed form (module docstring).

    Parameters
    ----------
    q, v, f : 9-tuples of float
        Coordinates, velocities and the total generalized force
        (control plus disturbance); entries 6-8 are ignored (zero) in the
        6-input model.
    mass : float
        Payload mass m [kg].
    k : PlantConstants
        From :func:`plant_constants`.
    actuated : bool
        9-input (actuated luffing) model.
    check_result : bool
        Whether a non-finite q_ddot gets NON_FINITE.  The RK4 stages of a
        block skip it (:func:`_block_loop`): there a non-finite q_ddot makes
        the next stage's input non-finite, which that stage's first check
        reports as NON_FINITE, and after the last stage the step's result,
        which the block step's end checks; the first failure's code is the
        same either way.

    Returns
    -------
    (qddot, status) : (9-tuple, int)
        ``status`` as the kinematics kernels' codes, plus
        :data:`SINGULAR_MASS_MATRIX`; qddot is meaningless unless status is 0.
    """
    g0, g1, g2, P, Pd, r, geometry_code = _load_kinematics(q, v, k, actuated)
    px, py, pz = P
    pdx, pdy, pdz = Pd
    r0x, r0y, r0z, r1x, r1y, r1z, r2x, r2y, r2z = r
    l0 = q[3]
    l1 = q[4]
    l2 = q[5]
    # Newton on the load: m P_ddot = sum_i (tau_l_i / l_i) r_i - m g e_z
    w0 = f[3] / l0
    w1 = f[4] / l1
    w2 = f[5] / l2
    inv_m = 1.0 / mass
    pddx = (w0 * r0x + w1 * r1x + w2 * r2x) * inv_m
    pddy = (w0 * r0y + w1 * r1y + w2 * r2y) * inv_m
    pddz = (w0 * r0z + w1 * r1z + w2 * r2z) * inv_m - k.g
    phidd0, ldd0, lcdd0, ok0 = _crane_dynamics(
        px, py, pz, pdx, pdy, pdz, pddx, pddy, pddz, g0, v[0], l0, v[3], v[6], w0, f[0], f[6], k, actuated
    )
    phidd1, ldd1, lcdd1, ok1 = _crane_dynamics(
        px, py, pz, pdx, pdy, pdz, pddx, pddy, pddz, g1, v[1], l1, v[4], v[7], w1, f[1], f[7], k, actuated
    )
    phidd2, ldd2, lcdd2, ok2 = _crane_dynamics(
        px, py, pz, pdx, pdy, pdz, pddx, pddy, pddz, g2, v[2], l2, v[5], v[8], w2, f[2], f[8], k, actuated
    )
    acc = (phidd0, phidd1, phidd2, ldd0, ldd1, ldd2, lcdd0, lcdd1, lcdd2)
    # status: the first failing check of the sequential kernels wins; assign in reverse order
    code = _where(all_finite9(acc) | (not check_result), OK, NON_FINITE)
    code = _where(ok0 & ok1 & ok2, code, SINGULAR_MASS_MATRIX)
    return acc, _first_failure(geometry_code, code)


@njit(**FAST_JIT_OPTIONS)
def accelerations_call(q, v, f, mass, k, actuated):
    """:func:`accelerations` as one out-of-line compiled function, for the scalar kernels.

    :func:`accelerations` itself is inlined by LLVM wherever it is called
    (``forceinline``: that is how its body gets into the vectorised loop of
    :func:`block_rk4_stage`); the scalar RK4 step calls it four times and
    would otherwise hold, and compile, four copies.  The same function, one
    copy.
    """
    return accelerations(q, v, f, mass, k, actuated, bool(1))


# ------------------------------------------------------------ array <-> tuple
@njit(**_INLINE)
def load_column(a, i, actuated):
    """9-tuple of state i from a (dof, N) structure-of-arrays array."""
    if actuated:
        return (a[0, i], a[1, i], a[2, i], a[3, i], a[4, i], a[5, i], a[6, i], a[7, i], a[8, i])
    return (a[0, i], a[1, i], a[2, i], a[3, i], a[4, i], a[5, i], 0.0, 0.0, 0.0)


@njit(**_INLINE)
def store_column(a, i, x, actuated):
    """Write the 9-tuple ``x`` as state i of the (dof, N) array ``a``."""
    a[0, i] = x[0]
    a[1, i] = x[1]
    a[2, i] = x[2]
    a[3, i] = x[3]
    a[4, i] = x[4]
    a[5, i] = x[5]
    if actuated:
        a[6, i] = x[6]
        a[7, i] = x[7]
        a[8, i] = x[8]


ZERO9 = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


@njit(**_INLINE)
def _axpy9(x, a, y):
    """x + a y for 9-tuples."""
    return (
        x[0] + a * y[0], x[1] + a * y[1], x[2] + a * y[2], x[3] + a * y[3], x[4] + a * y[4],
        x[5] + a * y[5], x[6] + a * y[6], x[7] + a * y[7], x[8] + a * y[8],
    )


@njit(**_INLINE)
def _rk4_combine9(x, h6, a, b, c, d):
    """x + h/6 (a + 2 b + 2 c + d) for 9-tuples (h6 = h / 6)."""
    return (
        x[0] + h6 * (a[0] + 2.0 * (b[0] + c[0]) + d[0]), x[1] + h6 * (a[1] + 2.0 * (b[1] + c[1]) + d[1]),
        x[2] + h6 * (a[2] + 2.0 * (b[2] + c[2]) + d[2]), x[3] + h6 * (a[3] + 2.0 * (b[3] + c[3]) + d[3]),
        x[4] + h6 * (a[4] + 2.0 * (b[4] + c[4]) + d[4]), x[5] + h6 * (a[5] + 2.0 * (b[5] + c[5]) + d[5]),
        x[6] + h6 * (a[6] + 2.0 * (b[6] + c[6]) + d[6]), x[7] + h6 * (a[7] + 2.0 * (b[7] + c[7]) + d[7]),
        x[8] + h6 * (a[8] + 2.0 * (b[8] + c[8]) + d[8]),
    )


@njit(**_INLINE)
def _select9(keep_new, new, old):
    return (
        _where(keep_new, new[0], old[0]), _where(keep_new, new[1], old[1]), _where(keep_new, new[2], old[2]),
        _where(keep_new, new[3], old[3]), _where(keep_new, new[4], old[4]), _where(keep_new, new[5], old[5]),
        _where(keep_new, new[6], old[6]), _where(keep_new, new[7], old[7]), _where(keep_new, new[8], old[8]),
    )


@njit(**FAST_JIT_OPTIONS)
def rk4_substep(x, v, status, tau, d_start, d_mid, d_end, h, mass, k, actuated):
    """One classical RK4 step of length h of one state: the one RK4 implementation.

    Zero-order hold on tau; the disturbance is sampled per stage: tau + d_start
    (stage 1), tau + d_mid (stages 2, 3), tau + d_end (stage 4), the
    disturbance at t, t + h/2 and t + h.  A state that already failed
    (``status`` != 0) is carried through unchanged, and so is one whose step
    fails: the result keeps the last valid state and the first failure's
    code.  x, v, tau, d_*: 9-tuples.  Returns (x, v, status).
    """
    a1, s1 = accelerations_call(x, v, _axpy9(tau, 1.0, d_start), mass, k, actuated)
    f_mid = _axpy9(tau, 1.0, d_mid)
    xs = _axpy9(x, 0.5 * h, v)
    v2 = _axpy9(v, 0.5 * h, a1)
    a2, s2 = accelerations_call(xs, v2, f_mid, mass, k, actuated)
    xs = _axpy9(x, 0.5 * h, v2)
    v3 = _axpy9(v, 0.5 * h, a2)
    a3, s3 = accelerations_call(xs, v3, f_mid, mass, k, actuated)
    xs = _axpy9(x, h, v3)
    v4 = _axpy9(v, h, a3)
    a4, s4 = accelerations_call(xs, v4, _axpy9(tau, 1.0, d_end), mass, k, actuated)
    h6 = h / 6.0
    x_new = _rk4_combine9(x, h6, v, v2, v3, v4)
    v_new = _rk4_combine9(v, h6, a1, a2, a3, a4)
    code = _where(all_finite9(x_new) & all_finite9(v_new), OK, NON_FINITE)
    code = _first_failure(s4, code)
    code = _first_failure(s3, code)
    code = _first_failure(s2, code)
    code = _first_failure(s1, code)
    code = _first_failure(status, code)
    ok = code == OK
    return _select9(ok, x_new, x), _select9(ok, v_new, v), code


# ------------------------------------------------------- SIMD block of states
# The batch kernels run the loop over states on one flat float64 scratch per
# block of SIMD_WIDTH states: rows of SIMD_WIDTH entries at compile-time
# constant offsets.  With every access at a constant distance from every
# other, LLVM proves the rows independent and vectorises the loop over states
# with no runtime alias checks (the caller's arrays, a pointer per row with
# runtime strides, would need hundreds and the loop would stay scalar).

#: states per SIMD block: the width of every row of the block scratch
SIMD_WIDTH = 64

#: number of :class:`PlantConstants` fields, the rows of a per-state constants array
N_CONST = len(PlantConstants._fields)

# rows of the block scratch: groups of 9 rows (one per coordinate), the
# constants, the mass and the status code
B_X = 0  # state x at the start of the RK4 step
B_V = 9  # state v at the start of the RK4 step
B_TAU = 18  # control tau (zero-order hold)
B_D0 = 27  # disturbance at t, t + h/2, t + h
B_DM = 36
B_D1 = 45
B_XS = 54  # stage position: input of a stage, then the next stage's (after the last, unused)
B_VS = 63  # stage velocity, likewise
B_FS = 72  # stage force tau + disturbance, likewise
B_KX = 81  # RK4 weighted sums of the stage velocities
B_KV = 90  # RK4 weighted sums of the stage accelerations
B_K = 99  # N_CONST rows: the plant constants per state
B_MASS = B_K + N_CONST  # payload mass per state
B_CODE = B_MASS + 1  # status code per state as a float (exact): the one array, so no alias check
B_COEF = B_CODE + 1  # one row, not per state: per stage s, entry 2 s the weight of the sums, 2 s + 1 c
B_SHARED = B_COEF + 1  # entry 0: 1.0 if every state of the block has the constants of column 0 (one plant)
BLOCK_ROWS = B_SHARED + 1


@njit(**_LLVM_INLINE)
def block_constants(b, row0, i):
    """The :class:`PlantConstants` of column ``i`` of a flat block scratch ``b`` whose rows row0 ..
    row0 + N_CONST - 1 (SIMD_WIDTH entries each) hold them: the one reader of the constants rows of the
    rigid, load-motion and elastic blocks.  Inlined by LLVM, not by numba's IR inliner (:func:`_block_loop`)."""
    w = SIMD_WIDTH
    return PlantConstants(
        b[row0 * w + i], b[(row0 + 1) * w + i], b[(row0 + 2) * w + i], b[(row0 + 3) * w + i],
        b[(row0 + 4) * w + i], b[(row0 + 5) * w + i], b[(row0 + 6) * w + i], b[(row0 + 7) * w + i],
        b[(row0 + 8) * w + i], b[(row0 + 9) * w + i], b[(row0 + 10) * w + i], b[(row0 + 11) * w + i],
        b[(row0 + 12) * w + i], b[(row0 + 13) * w + i], b[(row0 + 14) * w + i], b[(row0 + 15) * w + i],
        b[(row0 + 16) * w + i], b[(row0 + 17) * w + i], b[(row0 + 18) * w + i], b[(row0 + 19) * w + i],
        b[(row0 + 20) * w + i], b[(row0 + 21) * w + i], b[(row0 + 22) * w + i], b[(row0 + 23) * w + i],
    )


@njit(**_LLVM_INLINE)
def _stage_update(b, i, j, a, weight, c):
    """Coordinate j of state i after an RK4 stage whose acceleration is ``a`` (:func:`block_rk4_stage`).

    The sums kx += weight v_s, kv += weight a_s, and the next stage's state
    x + c v_s, v + c a_s: the formulas of :func:`rk4_substep`.
    """
    w = SIMD_WIDTH
    vs = b[(B_VS + j) * w + i]
    b[(B_KX + j) * w + i] = b[(B_KX + j) * w + i] + weight * vs
    b[(B_KV + j) * w + i] = b[(B_KV + j) * w + i] + weight * a
    b[(B_XS + j) * w + i] = b[(B_X + j) * w + i] + c * vs
    b[(B_VS + j) * w + i] = b[(B_V + j) * w + i] + c * a


@njit(**_LLVM_INLINE)
def _block_row9(b, row0, i, actuated):
    """The 9-tuple of column ``i`` of the 9-row group at ``row0`` of a block scratch: zeros, not the rows'
    zeros, beyond the 6-input model's dof (so that LLVM drops their loads and finiteness checks)."""
    w = SIMD_WIDTH
    if actuated:
        return (b[row0 * w + i], b[(row0 + 1) * w + i], b[(row0 + 2) * w + i], b[(row0 + 3) * w + i],
                b[(row0 + 4) * w + i], b[(row0 + 5) * w + i], b[(row0 + 6) * w + i], b[(row0 + 7) * w + i],
                b[(row0 + 8) * w + i])
    return (b[row0 * w + i], b[(row0 + 1) * w + i], b[(row0 + 2) * w + i], b[(row0 + 3) * w + i],
            b[(row0 + 4) * w + i], b[(row0 + 5) * w + i], 0.0, 0.0, 0.0)


@njit(**_LLVM_INLINE)
def _block_loop(b, actuated, shared, stage):
    """The loop of :func:`block_rk4_stage`: one :func:`accelerations` body and its stage update per state,
    inlined by LLVM.

    All SIMD_WIDTH columns, used or not: a constant trip count, a multiple of
    any vector width, leaves LLVM no scalar remainder loop (a second copy of
    the body); an unused column holds finite values or garbage that nobody
    reads.  In the 6-input model the entries 6-8 of the state and force are
    the literal zeros of :func:`_block_row9`, not loads of the rows' zeros.
    The loads are written out, or in helpers that
    LLVM inlines (:func:`block_constants`): numba's IR inliner costs seconds
    of compile time on helper functions here.  The stage's
    coefficients are read from the scratch (row B_COEF, written by the
    caller) and enter as plain factors, no select: a select on a stage flag
    would let LLVM unswitch the loop, one copy of the inlined body per flag
    value.

    ``shared`` (compile-time, like ``actuated``): every state of the block
    has the plant of column 0 (row B_SHARED), so the constants are read
    once before the loop; otherwise per state (envs with their own plants).
    The two variants are the same arithmetic, but under the 'reassoc'
    fastmath flag LLVM may regroup them differently; that they agree bit
    for bit is checked by ``tests/test_rk4_chunk.py``, not guaranteed.
    """
    w = SIMD_WIDTH
    weight = b[B_COEF * w + 2 * stage]
    c = b[B_COEF * w + 2 * stage + 1]
    # one plant for the block (``shared``): its constants read once, before the loop, so that LLVM keeps
    # them in registers and folds what depends on them alone (inside the loop a read from the block
    # could alias its stores, and LLVM would not vectorise)
    k_block = block_constants(b, B_K, 0)
    for i in range(w):
        q = _block_row9(b, B_XS, i, actuated)
        v = _block_row9(b, B_VS, i, actuated)
        f = _block_row9(b, B_FS, i, actuated)
        k = k_block if shared else block_constants(b, B_K, i)
        # bool(0): no finiteness check of q_ddot here (accelerations' check_result)
        acc, code = accelerations(q, v, f, b[B_MASS * w + i], k, actuated, bool(0))
        _stage_update(b, i, 0, acc[0], weight, c)
        _stage_update(b, i, 1, acc[1], weight, c)
        _stage_update(b, i, 2, acc[2], weight, c)
        _stage_update(b, i, 3, acc[3], weight, c)
        _stage_update(b, i, 4, acc[4], weight, c)
        _stage_update(b, i, 5, acc[5], weight, c)
        if actuated:  # rows 6-8 of the 6-input model stay zero: no update
            _stage_update(b, i, 6, acc[6], weight, c)
            _stage_update(b, i, 7, acc[7], weight, c)
            _stage_update(b, i, 8, acc[8], weight, c)
        old = b[B_CODE * w + i]
        b[B_CODE * w + i] = _where(old == 0.0, code_as_float(code), old)


@njit(**_INLINE)
def block_rk4_stage(b, actuated, stage):
    """RK4 stage ``stage`` (0-3) of the SIMD_WIDTH states of the block scratch ``b``, vectorised over the states.

    ``b`` is the flat (BLOCK_ROWS * SIMD_WIDTH,) float64 scratch.  Evaluates
    :func:`accelerations` a_s at the stage's input (rows B_XS, B_VS, B_FS,
    dof rows each of their 9; B_K, N_CONST rows; B_MASS), adds weight v_s and weight a_s
    to the sums (B_KX, B_KV), and writes the next stage's state x + c v_s,
    v + c a_s over this one's (:func:`_stage_update`; weight and c from row
    B_COEF); folds each state's status into row B_CODE: a state keeps an
    earlier failure, else gets this evaluation's code.  The caller sets the
    next stage's force.  The update is fused into the loop over the states:
    each stage reads and writes the scratch once (separate loops over the
    rows after the evaluation cost about half as much as the evaluation).  One loop per
    variant, each holding one inlined :func:`accelerations` body and no
    branch on per-state data; a block whose states share one plant (row
    B_SHARED) runs the variant that reads its constants once (about a tenth
    faster).  Inlined where it is called, so call it in one
    place (:func:`cpmmc_gym.integrator._block_stage`, one C callable).
    """
    # bool(1), bool(0): values that numba types as plain bool (a literal True
    # or False would make it compile accelerations once more per value) and
    # that LLVM folds into the inlined body
    shared = b[B_SHARED * SIMD_WIDTH] != 0.0
    if actuated:
        if shared:
            _block_loop(b, bool(1), bool(1), stage)
        else:
            _block_loop(b, bool(1), bool(0), stage)
    elif shared:
        _block_loop(b, bool(0), bool(1), stage)
    else:
        _block_loop(b, bool(0), bool(0), stage)


# ------------------------------------------------------------ array <-> tuple
@njit(**_INLINE)
def load_state(a, actuated):
    """9-tuple from a (dof,) array (zeros for the absent l_c entries of the 6-input model)."""
    if actuated:
        return (a[0], a[1], a[2], a[3], a[4], a[5], a[6], a[7], a[8])
    return (a[0], a[1], a[2], a[3], a[4], a[5], 0.0, 0.0, 0.0)


@njit(**_INLINE)
def store_state(a, x, actuated):
    """Write the dof entries of the 9-tuple ``x`` into the (dof,) array ``a``."""
    for j in range(6):
        a[j] = x[j]
    if actuated:
        a[6] = x[6]
        a[7] = x[7]
        a[8] = x[8]


# ----------------------------------------------------------- forward dynamics
@njit(**FAST_JIT_OPTIONS)
def forward_dynamics_kernel(q, qdot, tau, mass, p, actuated, qddot):
    """q_ddot of one state, (dof,) arrays, into ``qddot``.  Returns a status code."""
    acc, code = accelerations_call(
        load_state(q, actuated), load_state(qdot, actuated), load_state(tau, actuated),
        mass, plant_constants(p), actuated,
    )
    store_state(qddot, acc, actuated)
    return code


@njit(parallel=True, **FAST_JIT_OPTIONS)
def forward_dynamics_soa(q, qdot, tau, mass, p, actuated, qddot, status):
    """:func:`forward_dynamics_kernel` on a batch: (dof, N) arrays, mass (N,), status (N,) int64; threads over states."""
    n = q.shape[1]
    n_chunks = (n + SOA_CHUNK - 1) // SOA_CHUNK
    for c in prange(n_chunks):
        k = plant_constants(p)  # per chunk: parfor bodies cannot receive the namedtuple
        for i in range(c * SOA_CHUNK, min(n, (c + 1) * SOA_CHUNK)):
            acc, code = accelerations_call(
                load_column(q, i, actuated), load_column(qdot, i, actuated), load_column(tau, i, actuated),
                mass[i], k, actuated,
            )
            store_column(qddot, i, acc, actuated)
            status[i] = code


# ------------------------------------------------------------ load motion
@njit(**_LLVM_INLINE)
def _load_motion(q, v, k, actuated):
    """The body of :func:`load_motion`, inlined by LLVM (also into the SIMD loop of :func:`_block_load_motion_loop`)."""
    g0, g1, g2, P, Pd, _, geometry_code = _load_kinematics(q, v, k, actuated)
    code = _where(is_finite(Pd[0]) & is_finite(Pd[1]) & is_finite(Pd[2]), OK, NON_FINITE)
    tips = (g0[7], g0[8], g0[9], g1[7], g1[8], g1[9], g2[7], g2[8], g2[9])
    headings = (g0[0], g0[1], g1[0], g1[1], g2[0], g2[1])
    return P, Pd, tips, headings, _first_failure(geometry_code, code)


@njit(**FAST_JIT_OPTIONS)
def load_motion(q, v, k, actuated):
    """The load's position and velocity of one state, ((P_x, P_y, P_z), (P_dot...), tips, status).

    The first half of :func:`accelerations` (:func:`_load_kinematics`),
    with the same checks in the same order, and P_dot finite.  ``tips`` is the 9-tuple (A_0, A_1, A_2) and
    ``headings`` below (cos, sin of psi_i + phi_i) serve the lateral forces.
    Returns (P, P_dot, tips, headings, status).  :func:`block_load_motion` is the same function on a block
    of states, vectorised.
    """
    return _load_motion(q, v, k, actuated)


# rows of the load-motion block scratch (SIMD_WIDTH entries each): the state, the constants, then the
# results in the order of :func:`load_motion`'s (P, P_dot, tips, headings, status)
M_X = 0
M_V = 9
M_K = 18
M_P = M_K + N_CONST
M_PD = M_P + 3
M_TIPS = M_PD + 3
M_HEADINGS = M_TIPS + 9
M_CODE = M_HEADINGS + 6
M_ROWS = M_CODE + 1
#: rows of a load-motion result column (:func:`cpmmc_gym.integrator.load_motion_chunk`): P, P_dot, tips, headings, status
N_MOTION = M_ROWS - M_P


@njit(**_LLVM_INLINE)
def _block_load_motion_loop(b, actuated):
    """:func:`load_motion` of every state of the block scratch ``b`` (rows M_*), one inlined body per state."""
    w = SIMD_WIDTH
    for i in range(w):
        q = (
            b[M_X * w + i], b[(M_X + 1) * w + i], b[(M_X + 2) * w + i], b[(M_X + 3) * w + i],
            b[(M_X + 4) * w + i], b[(M_X + 5) * w + i], b[(M_X + 6) * w + i], b[(M_X + 7) * w + i],
            b[(M_X + 8) * w + i],
        )
        v = (
            b[M_V * w + i], b[(M_V + 1) * w + i], b[(M_V + 2) * w + i], b[(M_V + 3) * w + i],
            b[(M_V + 4) * w + i], b[(M_V + 5) * w + i], b[(M_V + 6) * w + i], b[(M_V + 7) * w + i],
            b[(M_V + 8) * w + i],
        )
        k = block_constants(b, M_K, i)
        P, Pd, tips, headings, code = _load_motion(q, v, k, actuated)
        b[M_P * w + i] = P[0]
        b[(M_P + 1) * w + i] = P[1]
        b[(M_P + 2) * w + i] = P[2]
        b[M_PD * w + i] = Pd[0]
        b[(M_PD + 1) * w + i] = Pd[1]
        b[(M_PD + 2) * w + i] = Pd[2]
        b[M_TIPS * w + i] = tips[0]
        b[(M_TIPS + 1) * w + i] = tips[1]
        b[(M_TIPS + 2) * w + i] = tips[2]
        b[(M_TIPS + 3) * w + i] = tips[3]
        b[(M_TIPS + 4) * w + i] = tips[4]
        b[(M_TIPS + 5) * w + i] = tips[5]
        b[(M_TIPS + 6) * w + i] = tips[6]
        b[(M_TIPS + 7) * w + i] = tips[7]
        b[(M_TIPS + 8) * w + i] = tips[8]
        b[M_HEADINGS * w + i] = headings[0]
        b[(M_HEADINGS + 1) * w + i] = headings[1]
        b[(M_HEADINGS + 2) * w + i] = headings[2]
        b[(M_HEADINGS + 3) * w + i] = headings[3]
        b[(M_HEADINGS + 4) * w + i] = headings[4]
        b[(M_HEADINGS + 5) * w + i] = headings[5]
        b[M_CODE * w + i] = code_as_float(code)


@njit(**_INLINE)
def block_load_motion(b, actuated):
    """:func:`load_motion` of the SIMD_WIDTH states of the flat (M_ROWS * SIMD_WIDTH,) scratch ``b``, vectorised.

    Reads the rows M_X, M_V (9 each; zeros in the l_c rows of the 6-input
    model) and M_K; writes P, P_dot, the tips, the headings and the status
    (as a float, exact) into the rows M_P .. M_CODE.  One loop per variant,
    as :func:`block_rk4_stage`.
    """
    if actuated:
        _block_load_motion_loop(b, bool(1))
    else:
        _block_load_motion_loop(b, bool(0))

