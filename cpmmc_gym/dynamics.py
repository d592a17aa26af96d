"""Lagrange dynamics of the CPMMC as numba kernels (MODEL.md s. 5; eqs. 36-72).

    M(q) q_ddot + C(q, q_dot) q_dot + G(q) = tau + tau_dist

Kinetic energy: load K_m = 1/2 m |J q_dot|^2; booms (thin uniform rods)
K_L = sum 1/2 (Jbar theta_dot^2 + Jtilde(theta) phi_dot^2) with
Jbar = m_L L^2/3 (eq. 49), Jtilde = m_L L^2 cos^2(theta)/3 (eq. 50); turrets
K_r = sum 1/2 J_r phi_dot^2.  Potential: V = m g Z + sum m_L g l_g sin(theta).

The load's part of C is m J^T Jdot: for the metric J^T J pulled back from the
load's flat space, the Christoffel symbols of the first kind are
Gamma_{i,jk} = sum_a J_ai d2P_a/dq_j dq_k, so C_ij = sum_k Gamma_{i,jk} qdot_k
= (J^T Jdot)_ij exactly, and Mdot - 2C = m (Jdot^T J - J^T Jdot) is skew.
The booms' diagonal, l_c-dependent inertias add their own Christoffel terms.

This is the form model-based controllers use (M, C, G, inverse dynamics).
The forward dynamics q_ddot = M^{-1}(tau - C q_dot - G) is *not* computed
from it: the closed form of :mod:`cpmmc_gym.closed_form` gives the same
result without a solve, and the tests check that the two agree.
"""

from __future__ import annotations

import math

from numba import njit

from ._jit import JIT_OPTIONS

from .kinematics import OK, load_kinematics_kernel, luffing_state
from .params import IDX_BOOM_MASS, IDX_G, IDX_L, IDX_LG, IDX_THETA, IDX_TURRET_INERTIA

from .status import SINGULAR_MASS_MATRIX


@njit(**JIT_OPTIONS)
def dynamics_terms_kernel(q, qdot, mass, p, actuated, work, M, C, G, P, Pdot, J, Jdot):
    """M(q), C(q, qdot) (Christoffel form) and G(q) into M, C, G.

    Also leaves the load's P, Pdot, J and Jdot in the arrays given.
    ``work`` is a (WORK_ROWS, 9) scratch array.  Returns a status code.
    """
    dof = q.shape[0]
    st = load_kinematics_kernel(q, qdot, p, actuated, work, P, Pdot, J, Jdot)
    if st != OK:
        return st
    g = p[IDX_G]
    for a in range(dof):
        G[a] = mass * g * J[2, a]
        for b in range(dof):
            M[a, b] = mass * (J[0, a] * J[0, b] + J[1, a] * J[1, b] + J[2, a] * J[2, b])
            C[a, b] = mass * (J[0, a] * Jdot[0, b] + J[1, a] * Jdot[1, b] + J[2, a] * Jdot[2, b])
    mL = p[IDX_BOOM_MASS]
    L = p[IDX_L]
    Jbar = mL * L * L / 3.0
    geo = work[30:33]  # per-crane trigonometry left by load_kinematics_kernel
    for i in range(3):
        cth = geo[i, 2]
        sth = geo[i, 3]
        d1 = geo[i, 4]
        d2 = geo[i, 5]
        lcd = geo[i, 7]
        M[i, i] += Jbar * cth * cth + p[IDX_TURRET_INERTIA]
        if actuated:
            s = 6 + i
            M[s, s] += Jbar * d1 * d1
            # a = Jtilde(theta(lc)) + J_r, c = Jbar theta'^2; derivatives in lc
            a_p = -2.0 * Jbar * cth * sth * d1
            c_p = 2.0 * Jbar * d1 * d2
            phid = qdot[i]
            C[i, i] += 0.5 * a_p * lcd
            C[i, s] += 0.5 * a_p * phid
            C[s, i] -= 0.5 * a_p * phid
            C[s, s] += 0.5 * c_p * lcd
            G[s] += mL * g * p[IDX_LG] * cth * d1
    return OK


@njit(**JIT_OPTIONS)
def potential_energy_kernel(q, P, mass, p, actuated):
    """V = m g Z + sum_i m_L g l_g sin(theta_i) (eqs. 39, 54)."""
    V = mass * p[IDX_G] * P[2]
    for i in range(3):
        if actuated:
            th = luffing_state(q, q, i, p, actuated)[0]
        else:
            th = p[IDX_THETA]
        V += p[IDX_BOOM_MASS] * p[IDX_G] * p[IDX_LG] * math.sin(th)
    return V
