"""The elastic-cable plant: ropes that stretch, go slack and snap taut (docs/model.md s. 10, issue 10).

Newton-Euler by construction, in the fast form of :mod:`cpmmc_gym.closed_form`
(scalar locals, tuples, no per-state scratch, no solve at all).  State: the
coordinates q = (phi_1..3, l_1..3[, l_c1..3]) with l_i the **unstretched
length paid out by winch i**, their rates q_dot, and the load's position P
and velocity P_dot.  Rope i runs from the boom tip A_i(q) to P:

* d_i = |P - A_i|, e_i = (P - A_i) / d_i, stretch delta_i = d_i - l_i,
  delta_dot_i = e_i . (P_dot - A_dot_i) - l_dot_i;
* stiffness k_i = EA / l_i, elastic tension T^e_i = k_i delta_i when taut
  (delta_i > 0), else 0;
* tension T_i = max(0, T^e_i + c_i delta_dot_i) when taut, else 0: the rope
  never pushes, damping included.  Kelvin-Voigt damping with
  c_i = 2 zeta sqrt(k_i m*), m* = m m_w / (m + m_w), zeta = ``rope_damping``:
  zeta is the damping ratio of rope i's axial mode between the load and its
  drum.  The damping force is dissipative: unclipped it delivers
  -c_i delta_dot_i^2 <= 0; clipped (T_i = 0 although taut, so
  T^e_i + c_i delta_dot_i < 0 and delta_dot_i < 0) it delivers T^e_i delta_dot_i < 0.

Equations of motion (tau the total generalized force, control + disturbance):

* load:   m P_ddot = -sum_i T_i e_i - m g e_z  (exactly free fall when all are slack);
* winch:  m_w l_ddot_i = tau_l_i + T_i + sigma_i,  sigma_i = (T^e_i)^2 / (2 EA).
  From the rope's elastic energy V_e = EA / (2 l) (d - l)^2 (zero when slack):
  -dV_e/dl = EA (d - l) / l + EA (d - l)^2 / (2 l^2) = T^e + sigma, and the
  damping force acts on l with +(T - T^e) (d delta / d l = -1), so the rope
  pulls rope off the drum with T + sigma.  sigma is a fraction eps/2 of the
  tension (eps = delta / l, about 1e-3), but without it the undamped plant
  would not conserve energy;
* booms:  the rope pulls the tip with T_i e_i; the slewing (and, 9-input,
  luffing) equations are those of the rigid plant with the multiplier
  w_i = -T_i / d_i: :func:`cpmmc_gym.closed_form.boom_accelerations`, the
  one implementation of both plants' boom terms.

Integration: classical RK4 on (q, P, q_dot, P_dot), zero-order hold on tau,
the disturbance sampled at every stage time as in :mod:`cpmmc_gym.integrator`.
:func:`control_step` is the one per-state control step (the single-state
kernel :func:`elastic_step_kernel`); its batch form, vectorised over a chunk
of states with the same per-state physics inlined, is
:func:`cpmmc_gym.elastic_batch.elastic_chunk` (the vector env, and
:func:`cpmmc_gym.elastic_batch.elastic_step_soa` threading over parts of the batch).

Sub-steps (docs/model.md s. 10.7): n = ceil(dt omega_max / OMEGA_H_MAX) with
omega_max the fastest linearised rope mode (:func:`rope_mode_frequencies`)
and OMEGA_H_MAX = 0.15.

Reported per rope and step (rows of the ``ropes`` output, ``ROPE_*``):
tension and stretch at the end of the step, the peak tension over the
step's sub-step grid (start, every sub-step, end), and the number of snap
events, a rope slack at one grid point and taut at the next.  The end
state of a step is the start of the next, so chaining steps misses and
double-counts nothing.

Status codes (:mod:`cpmmc_gym.status`): NON_FINITE (a non-finite state,
or the load exactly at a tip), NO_INTERSECTION (a paid-out length <= 0),
OUTSIDE_WORKSPACE (a cylinder length outside eq. 5's range, 9-input),
SINGULAR_MASS_MATRIX (a non-positive boom inertia).  Slack is physics, not a
status.  A failing state keeps the last valid sub-step's state and the first
failure's code.
"""

from __future__ import annotations

import math
from collections import namedtuple

import numpy as np
from numba import njit, prange

from .finite import all_finite3, all_finite9
from ._jit import FAST_JIT_OPTIONS
from .closed_form import (
    SOA_CHUNK,
    _axpy9,
    _crane_kinematics,
    _first_failure,
    _rk4_combine9,
    _select9,
    _where,
    boom_accelerations,
    load_column,
    load_state,
    plant_constants,
    store_column,
    store_state,
)
from .fast_trig import sqrt
from .params import IDX_ROPE_EA, IDX_ROPE_ZETA, IDX_WINCH_MASS
from .status import NO_INTERSECTION, NON_FINITE, OK, OUTSIDE_WORKSPACE, SINGULAR_MASS_MATRIX

__all__ = [
    "OMEGA_H_MAX",
    "ROPE_TENSION",
    "ROPE_STRETCH",
    "ROPE_PEAK_TENSION",
    "ROPE_SNAPS",
    "N_ROPE_ROWS",
    "RopeConstants",
    "rope_constants",
    "accelerations",
    "rope_state",
    "rk4_substep",
    "control_step",
    "elastic_step_kernel",
    "accelerations_kernel",
    "rope_state_kernel",
    "substeps_for",
]

_INLINE = dict(inline="always", **FAST_JIT_OPTIONS)
# inlined by LLVM, as closed_form's physics (there: why not by numba's IR inliner)
_LLVM_INLINE = dict(forceinline=True, **FAST_JIT_OPTIONS)

#: sub-step rule: omega_max h <= OMEGA_H_MAX (docs/model.md s. 10.7)
OMEGA_H_MAX = 0.15

# rows of the per-step rope report
ROPE_TENSION = 0  # T_i at the end of the step [N]
ROPE_STRETCH = 1  # delta_i at the end of the step [m] (<= 0: slack)
ROPE_PEAK_TENSION = 2  # max T_i over the step's sub-step grid [N]
ROPE_SNAPS = 3  # slack -> taut transitions between consecutive grid points
N_ROPE_ROWS = 4

RopeConstants = namedtuple("RopeConstants", ["ea", "zeta", "winch_mass", "inv_winch_mass", "inv_2ea"])


@njit(**FAST_JIT_OPTIONS)
def rope_constants(e) -> RopeConstants:
    """The rope and winch constants from :meth:`CPMMCParams.rope_vector` (EA, zeta, m_w)."""
    ea = e[IDX_ROPE_EA]
    mw = e[IDX_WINCH_MASS]
    return RopeConstants(ea, e[IDX_ROPE_ZETA], mw, 1.0 / mw, 0.5 / ea)


@njit(**_INLINE)
def _rope(px, py, pz, pdx, pdy, pdz, geo, l, ld, mass, e):
    """Rope i between the tip of ``geo`` (:func:`_crane_kinematics`) and the load (module docstring).

    Returns (T, sigma, delta, r_x, r_y, r_z, d): tension, the winch's extra
    elastic force sigma = (T^e)^2 / (2 EA), stretch, r = P - A and d = |r|.
    """
    rx = px - geo[7]
    ry = py - geo[8]
    rz = pz - geo[9]
    d = sqrt(rx * rx + ry * ry + rz * rz)  # llvm.sqrt: libm's is an opaque call, which keeps a loop scalar
    inv_d = 1.0 / d
    delta = d - l
    ddelta = (rx * (pdx - geo[10]) + ry * (pdy - geo[11]) + rz * (pdz - geo[12])) * inv_d - ld
    stiffness = e.ea / l
    taut = delta > 0.0
    te = _where(taut, stiffness * delta, 0.0)
    m_star = mass * e.winch_mass / (mass + e.winch_mass)
    c = 2.0 * e.zeta * sqrt(stiffness * m_star)
    t = _where(taut, max(0.0, te + c * ddelta), 0.0)
    return t, te * te * e.inv_2ea, delta, rx, ry, rz, d


@njit(**_LLVM_INLINE)
def accelerations_inline(x, v, P, Pd, f, mass, k, e, actuated):
    """Accelerations of one elastic state (module docstring).

    Inlined by LLVM wherever it is called: into the vectorised loop over a
    block of states (:mod:`cpmmc_gym.elastic_batch`); the scalar kernels call
    the one out-of-line copy :func:`accelerations`.

    Parameters
    ----------
    x, v, f : 9-tuples
        q, q_dot and the total generalized force (entries 6-8 zero and unused
        in the 6-input model).
    P, Pd : 3-tuples
        Load position and velocity.
    mass : float
        Payload mass m [kg].
    k : PlantConstants
        :func:`cpmmc_gym.closed_form.plant_constants`.
    e : RopeConstants
        :func:`rope_constants`.
    actuated : bool
        9-input model.

    Returns
    -------
    (q_ddot, P_ddot, T, delta, status) : (9-tuple, 3-tuple, 3-tuple, 3-tuple, int)
        T and delta are the ropes' tensions and stretches at this state.
    """
    g0 = _crane_kinematics(x[0], x[6], v[0], v[6], k.psi0, k.ox0, k.oy0, k, actuated)
    g1 = _crane_kinematics(x[1], x[7], v[1], v[7], k.psi1, k.ox1, k.oy1, k, actuated)
    g2 = _crane_kinematics(x[2], x[8], v[2], v[8], k.psi2, k.ox2, k.oy2, k, actuated)
    px, py, pz = P
    pdx, pdy, pdz = Pd
    t0, s0, dl0, r0x, r0y, r0z, d0 = _rope(px, py, pz, pdx, pdy, pdz, g0, x[3], v[3], mass, e)
    t1, s1, dl1, r1x, r1y, r1z, d1 = _rope(px, py, pz, pdx, pdy, pdz, g1, x[4], v[4], mass, e)
    t2, s2, dl2, r2x, r2y, r2z, d2 = _rope(px, py, pz, pdx, pdy, pdz, g2, x[5], v[5], mass, e)
    # the rope pulls the load towards the tip: force -T e = w r, w = -T / d
    w0 = -t0 / d0
    w1 = -t1 / d1
    w2 = -t2 / d2
    inv_m = 1.0 / mass
    pddx = (w0 * r0x + w1 * r1x + w2 * r2x) * inv_m
    pddy = (w0 * r0y + w1 * r1y + w2 * r2y) * inv_m
    pddz = (w0 * r0z + w1 * r1z + w2 * r2z) * inv_m - k.g
    # winches: m_w l_ddot = tau_l + T + sigma
    ldd0 = (f[3] + t0 + s0) * e.inv_winch_mass
    ldd1 = (f[4] + t1 + s1) * e.inv_winch_mass
    ldd2 = (f[5] + t2 + s2) * e.inv_winch_mass
    # booms: the rigid plant's boom equations under the rope force at the tip
    b0 = boom_accelerations(r0x, r0y, r0z, g0, v[0], v[6], w0, f[0], f[6], k, actuated)
    b1 = boom_accelerations(r1x, r1y, r1z, g1, v[1], v[7], w1, f[1], f[7], k, actuated)
    b2 = boom_accelerations(r2x, r2y, r2z, g2, v[2], v[8], w2, f[2], f[8], k, actuated)
    acc = (b0[0], b1[0], b2[0], ldd0, ldd1, ldd2, b0[1], b1[1], b2[1])
    pacc = (pddx, pddy, pddz)
    # status: assign in reverse order of precedence (the first failing check wins)
    code = _where(all_finite9(acc) & all_finite3(pacc), OK, NON_FINITE)
    code = _where(b0[6] & b1[6] & b2[6], code, SINGULAR_MASS_MATRIX)
    code = _where(g0[13] & g1[13] & g2[13], code, OUTSIDE_WORKSPACE)
    code = _where((x[3] > 0.0) & (x[4] > 0.0) & (x[5] > 0.0), code, NO_INTERSECTION)
    code = _where(all_finite9(x) & all_finite9(v) & all_finite3(P) & all_finite3(Pd), code, NON_FINITE)
    return acc, pacc, (t0, t1, t2), (dl0, dl1, dl2), code


@njit(**FAST_JIT_OPTIONS)
def accelerations(x, v, P, Pd, f, mass, k, e, actuated):
    """:func:`accelerations_inline` as one out-of-line compiled function, for the scalar kernels (the
    single-state RK4 step calls it four times and would otherwise hold four copies)."""
    return accelerations_inline(x, v, P, Pd, f, mass, k, e, actuated)


@njit(**FAST_JIT_OPTIONS)
def rope_state(x, v, P, Pd, mass, k, e, actuated):
    """Tensions and stretches (two 3-tuples) of one state, without the accelerations."""
    g0 = _crane_kinematics(x[0], x[6], v[0], v[6], k.psi0, k.ox0, k.oy0, k, actuated)
    g1 = _crane_kinematics(x[1], x[7], v[1], v[7], k.psi1, k.ox1, k.oy1, k, actuated)
    g2 = _crane_kinematics(x[2], x[8], v[2], v[8], k.psi2, k.ox2, k.oy2, k, actuated)
    px, py, pz = P
    pdx, pdy, pdz = Pd
    r0 = _rope(px, py, pz, pdx, pdy, pdz, g0, x[3], v[3], mass, e)
    r1 = _rope(px, py, pz, pdx, pdy, pdz, g1, x[4], v[4], mass, e)
    r2 = _rope(px, py, pz, pdx, pdy, pdz, g2, x[5], v[5], mass, e)
    return (r0[0], r1[0], r2[0]), (r0[2], r1[2], r2[2])


# ------------------------------------------------------------- 3-tuple helpers
@njit(**_INLINE)
def _axpy3(x, a, y):
    return (x[0] + a * y[0], x[1] + a * y[1], x[2] + a * y[2])


@njit(**_INLINE)
def _rk4_combine3(x, h6, a, b, c, d):
    return (
        x[0] + h6 * (a[0] + 2.0 * (b[0] + c[0]) + d[0]),
        x[1] + h6 * (a[1] + 2.0 * (b[1] + c[1]) + d[1]),
        x[2] + h6 * (a[2] + 2.0 * (b[2] + c[2]) + d[2]),
    )


@njit(**_INLINE)
def _select3(keep_new, new, old):
    return (_where(keep_new, new[0], old[0]), _where(keep_new, new[1], old[1]), _where(keep_new, new[2], old[2]))


# ------------------------------------------------------------------ RK4
@njit(**FAST_JIT_OPTIONS)
def rk4_substep(x, v, P, Pd, status, tau, d_start, d_mid, d_end, h, mass, k, e, actuated):
    """One classical RK4 step of length h of one elastic state.

    As :func:`cpmmc_gym.closed_form.rk4_substep`: zero-order hold on tau, the
    disturbance at t, t + h/2 (stages 2 and 3) and t + h; a state that
    failed before or fails now is carried unchanged with the first code.

    Returns (x, v, P, Pd, status, T, delta): the new state and the tensions
    and stretches at the *start* of the sub-step (stage 1).
    """
    a1, pa1, t_start, dl_start, s1 = accelerations(x, v, P, Pd, _axpy9(tau, 1.0, d_start), mass, k, e, actuated)
    f_mid = _axpy9(tau, 1.0, d_mid)
    xs = _axpy9(x, 0.5 * h, v)
    ps = _axpy3(P, 0.5 * h, Pd)
    v2 = _axpy9(v, 0.5 * h, a1)
    pv2 = _axpy3(Pd, 0.5 * h, pa1)
    a2, pa2, _, _, s2 = accelerations(xs, v2, ps, pv2, f_mid, mass, k, e, actuated)
    xs = _axpy9(x, 0.5 * h, v2)
    ps = _axpy3(P, 0.5 * h, pv2)
    v3 = _axpy9(v, 0.5 * h, a2)
    pv3 = _axpy3(Pd, 0.5 * h, pa2)
    a3, pa3, _, _, s3 = accelerations(xs, v3, ps, pv3, f_mid, mass, k, e, actuated)
    xs = _axpy9(x, h, v3)
    ps = _axpy3(P, h, pv3)
    v4 = _axpy9(v, h, a3)
    pv4 = _axpy3(Pd, h, pa3)
    a4, pa4, _, _, s4 = accelerations(xs, v4, ps, pv4, _axpy9(tau, 1.0, d_end), mass, k, e, actuated)
    h6 = h / 6.0
    x_new = _rk4_combine9(x, h6, v, v2, v3, v4)
    v_new = _rk4_combine9(v, h6, a1, a2, a3, a4)
    p_new = _rk4_combine3(P, h6, Pd, pv2, pv3, pv4)
    pd_new = _rk4_combine3(Pd, h6, pa1, pa2, pa3, pa4)
    finite = all_finite9(x_new) & all_finite9(v_new) & all_finite3(p_new) & all_finite3(pd_new)
    code = _where(finite, OK, NON_FINITE)
    code = _first_failure(s4, code)
    code = _first_failure(s3, code)
    code = _first_failure(s2, code)
    code = _first_failure(s1, code)
    code = _first_failure(status, code)
    ok = code == OK
    return (
        _select9(ok, x_new, x), _select9(ok, v_new, v), _select3(ok, p_new, P), _select3(ok, pd_new, Pd),
        code, t_start, dl_start,
    )


@njit(**_INLINE)
def _dist9(dist, j, col, actuated):
    """Disturbance 9-tuple at stage time j of state column ``col`` of a (2n + 1, dof, N) array."""
    if actuated:
        return (
            dist[j, 0, col], dist[j, 1, col], dist[j, 2, col], dist[j, 3, col], dist[j, 4, col],
            dist[j, 5, col], dist[j, 6, col], dist[j, 7, col], dist[j, 8, col],
        )
    return (dist[j, 0, col], dist[j, 1, col], dist[j, 2, col], dist[j, 3, col], dist[j, 4, col],
            dist[j, 5, col], 0.0, 0.0, 0.0)


@njit(**FAST_JIT_OPTIONS)
def control_step(x, v, P, Pd, tau, dist, col, mass, h, n_substeps, k, e, actuated):
    """One control step of one state: ``n_substeps`` RK4 sub-steps and the rope report.

    The one per-state implementation of the elastic plant's step, called by
    :func:`elastic_step_kernel` and the single env's compiled kernels; the
    chunk of states is :func:`cpmmc_gym.elastic_batch.elastic_chunk`.

    Parameters
    ----------
    x, v, tau : 9-tuples; P, Pd : 3-tuples
        State at the start of the step and the generalized force held over it.
    dist : (2 n_substeps + 1, dof, N) array
        Disturbance at the stage times; column ``col`` is this state's (pass
        N = 1 and col = 0 for one disturbance shared by every state).
    mass, h : float
        Payload mass [kg] and sub-step length [s].

    Returns
    -------
    (x, v, P, Pd, status, T_end, delta_end, T_peak, snaps)
        The state after the step (the last valid one on failure), its code,
        the ropes' tensions and stretches at the end, the peak tensions over
        the sub-step grid and the slack -> taut counts (3-tuples).
    """
    code = np.int64(OK)  # np.int64: a literal 0 would compile rk4_substep once more (Literal[int](0))
    peak0 = 0.0
    peak1 = 0.0
    peak2 = 0.0
    snap0 = 0.0
    snap1 = 0.0
    snap2 = 0.0
    slack0 = False
    slack1 = False
    slack2 = False
    for s in range(n_substeps):
        x, v, P, Pd, code, t, dl = rk4_substep(
            x, v, P, Pd, code, tau, _dist9(dist, 2 * s, col, actuated), _dist9(dist, 2 * s + 1, col, actuated),
            _dist9(dist, 2 * s + 2, col, actuated), h, mass, k, e, actuated,
        )
        # grid point s (the sub-step's start): peaks and slack -> taut transitions from point s - 1
        peak0 = max(peak0, t[0])
        peak1 = max(peak1, t[1])
        peak2 = max(peak2, t[2])
        if s > 0:
            snap0 += _where(slack0 & (dl[0] > 0.0), 1.0, 0.0)
            snap1 += _where(slack1 & (dl[1] > 0.0), 1.0, 0.0)
            snap2 += _where(slack2 & (dl[2] > 0.0), 1.0, 0.0)
        slack0 = dl[0] <= 0.0
        slack1 = dl[1] <= 0.0
        slack2 = dl[2] <= 0.0
    t_end, dl_end = rope_state(x, v, P, Pd, mass, k, e, actuated)
    peak0 = max(peak0, t_end[0])
    peak1 = max(peak1, t_end[1])
    peak2 = max(peak2, t_end[2])
    snap0 += _where(slack0 & (dl_end[0] > 0.0), 1.0, 0.0)
    snap1 += _where(slack1 & (dl_end[1] > 0.0), 1.0, 0.0)
    snap2 += _where(slack2 & (dl_end[2] > 0.0), 1.0, 0.0)
    return x, v, P, Pd, code, t_end, dl_end, (peak0, peak1, peak2), (snap0, snap1, snap2)


@njit(**_INLINE)
def _load3(a):
    return (a[0], a[1], a[2])


@njit(**_INLINE)
def _load3_column(a, i):
    return (a[0, i], a[1, i], a[2, i])


# ------------------------------------------------------------- one state
@njit(**FAST_JIT_OPTIONS)
def elastic_step_kernel(q, qdot, P, Pdot, tau, dist, mass, p, e, actuated, dt, n_substeps,
                        q_out, qdot_out, P_out, Pdot_out, ropes):
    """Advance one elastic state by a control step of ``n_substeps`` RK4 steps.

    Parameters
    ----------
    q, qdot, tau : (dof,) arrays; P, Pdot : (3,) arrays
        State at the start of the step, the generalized force held over it.
    dist : (2 n_substeps + 1, dof, 1) array
        Disturbance at the stage times t0 + j h / 2.
    mass : float
        Payload mass [kg].
    p, e : arrays
        :meth:`CPMMCParams.vector` and :meth:`CPMMCParams.rope_vector`.
    q_out, qdot_out, P_out, Pdot_out : arrays
        Receive the state after the step (may alias the inputs).
    ropes : (N_ROPE_ROWS, 3) array
        Receives the rope report (``ROPE_*`` rows).

    Returns the status code.
    """
    k = plant_constants(p)
    ec = rope_constants(e)
    x, v, Pn, Pdn, code, t, dl, peak, snaps = control_step(
        load_state(q, actuated), load_state(qdot, actuated), _load3(P), _load3(Pdot), load_state(tau, actuated),
        dist, 0, mass, dt / n_substeps, n_substeps, k, ec, actuated,
    )
    store_state(q_out, x, actuated)
    store_state(qdot_out, v, actuated)
    for c in range(3):
        P_out[c] = Pn[c]
        Pdot_out[c] = Pdn[c]
        ropes[ROPE_TENSION, c] = t[c]
        ropes[ROPE_STRETCH, c] = dl[c]
        ropes[ROPE_PEAK_TENSION, c] = peak[c]
        ropes[ROPE_SNAPS, c] = snaps[c]
    return code


# ------------------------------------------------------- single evaluations
@njit(**FAST_JIT_OPTIONS)
def accelerations_kernel(q, qdot, P, Pdot, tau, mass, p, e, actuated, qddot, Pddot, tensions, stretch):
    """:func:`accelerations` of one state on arrays (the model's forward dynamics).  Returns the status."""
    acc, pacc, t, dl, code = accelerations(
        load_state(q, actuated), load_state(qdot, actuated), _load3(P), _load3(Pdot), load_state(tau, actuated),
        mass, plant_constants(p), rope_constants(e), actuated,
    )
    store_state(qddot, acc, actuated)
    for c in range(3):
        Pddot[c] = pacc[c]
        tensions[c] = t[c]
        stretch[c] = dl[c]
    return code


@njit(**FAST_JIT_OPTIONS)
def rope_state_kernel(q, qdot, P, Pdot, mass, p, e, actuated, tensions, stretch):
    """Tensions and stretches of a batch of states: (N, dof), (N, 3) arrays in, (N, 3) out."""
    k = plant_constants(p)
    ec = rope_constants(e)
    for i in range(q.shape[0]):
        t, dl = rope_state(
            load_state(q[i], actuated), load_state(qdot[i], actuated), _load3(P[i]), _load3(Pdot[i]),
            mass[i], k, ec, actuated,
        )
        for c in range(3):
            tensions[i, c] = t[c]
            stretch[i, c] = dl[c]


def substeps_for(dt: float, omega_max: float) -> int:
    """RK4 sub-steps per control step by the rule omega_max h <= OMEGA_H_MAX (docs/model.md s. 10.7)."""
    return max(1, int(math.ceil(dt * omega_max / OMEGA_H_MAX - 1e-9)))
