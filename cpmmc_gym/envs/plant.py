"""The plant half of an env transition: the rigid-cable CPMMC (``docs/model.md`` s. 4-6) or the elastic one (s. 10).

A plant owns its state and its state record (:func:`layouts.state_record_layout`)
and knows nothing of rewards, references or observations.  Its contract with
the task half (:mod:`cpmmc_gym.envs.task`), the seam where a second plant
(elastic cables) plugs in:

* :func:`rigid_plant_step_kernel` (state, applied generalized force tau,
  disturbance samples of the step) -> next state in place, validity code
  (:mod:`cpmmc_gym.status`, 0 or 1-6), and into the records: the state record
  after the step, and the plant columns of the step record (disturbance at
  the step's start, cable tensions, lateral forces, actuator powers, the
  smallest tension over the step's RK4 stage times, the largest |F_lat|);
* ``load`` (2, 3): the load's position and velocity after the step, the
  only thing of the plant's state the task reads besides q and q_dot;
* :func:`rigid_load_state_kernel`: that ``load`` for a state, without a step.

The elastic plant (:func:`elastic_plant_step_kernel`, ``docs/model.md`` s. 10)
keeps the same contract with a wider state, (2, dof + 3): rows (q, P) and
(q_dot, P_dot) (:func:`layouts.plant_state_width`), and fills the rope record
too (:data:`layouts.ROPE_RECORD_FIELDS`).  The plant is chosen by the
argument ``rope``: None for the rigid plant, the rope vector
(:meth:`CPMMCParams.rope_vector`) for the elastic one.  The dispatchers
:func:`plant_step_kernel`, :func:`load_state_kernel` and
:func:`initial_state_kernel` test ``rope is None``, which numba decides at
compile time: each plant's env kernels hold only that plant's code.

Choices (the paper is silent): quantities *of the step* (tensions, lateral
forces, powers) are evaluated at its start, with the applied tau and the
disturbance at t_k, under a zero-order hold of tau; the rigid cable's tension
is the winch's generalized force, t_i = -(tau_l_i + d_l_i) (``docs/model.md``
s. 6), checked at every RK4 stage time.  A step that leaves the model's
validity restores the state to its start (the last valid state).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


from ..closed_form import _crane_kinematics, load_state, plant_constants, store_state
from ..elastic import control_step, rope_constants, rope_state
from ..integrator import rk4_step_kernel
from ..kinematics import WORK_ROWS, forward_kinematics_kernel, lateral_force_kernel, load_kinematics_kernel
from ..params import IDX_ROPE_EA
from ..status import NON_FINITE, OK
from .layouts import (
    ENV_JIT_OPTIONS, S_MAX_LATERAL, S_MIN_TENSION, S_ROPE_SLACK, reference_views, rope_record_views, state_record_views,
    step_record_views,
)

#: scratch rows of one plant step (9 columns): kinematics work, J, J_dot, the start state
PLANT_SCRATCH_ROWS = WORK_ROWS + 7


def make_plant_scratch(dof: int) -> np.ndarray:
    """Scratch array of one :func:`rigid_plant_step_kernel` call (reusable, never shared between threads)."""
    return np.empty((PLANT_SCRATCH_ROWS, max(9, 2 * dof)))


@njit(**ENV_JIT_OPTIONS)
def rigid_load_state_kernel(state, p, actuated, scratch, load):
    """The load's position and velocity (rows of ``load``) of a plant state (2, dof).  Returns a status code."""
    dof = state.shape[1]
    w = WORK_ROWS
    return load_kinematics_kernel(
        state[0], state[1], p, actuated, scratch[0:w, 0:9], load[0], load[1],
        scratch[w : w + 3, 0:dof], scratch[w + 3 : w + 6, 0:dof],
    )


@njit(**ENV_JIT_OPTIONS)
def rigid_plant_step_kernel(state, tau, d_k, mass, p, actuated, dt, n_substeps, scratch, load, rec_state, rec_step):
    """Advance the rigid-cable plant by one control step of ``n_substeps`` RK4 steps.  Returns the validity code.

    Parameters
    ----------
    state : (2, dof) float64
        Rows q and q_dot; updated in place (restored to the start of the
        step if the step leaves the model's validity).
    tau : (dof,) float64
        Applied generalized force, held over the step.
    d_k : (2 n_substeps + 1, dof) float64
        Disturbance at the step's RK4 stage times.
    mass : float
        Payload mass m [kg].
    scratch : from :func:`make_plant_scratch`.
    load : (2, 3) float64
        Receives the load position and velocity after the step.
    rec_state, rec_step : float64 records
        Receive the state record after the step and the plant columns of
        the step record (:mod:`cpmmc_gym.envs.layouts`).
    """
    dof = state.shape[1]
    q = state[0]
    qdot = state[1]
    rs_q, rs_qdot, rs_P = state_record_views(rec_state, dof)
    _, r_dist, r_tension, r_lateral, r_power, sc = step_record_views(rec_step, dof)
    w = WORK_ROWS
    work = scratch[0:w, 0:9]
    tips = work[0:3, 0:3]
    J = scratch[w : w + 3, 0:dof]
    Jd = scratch[w + 3 : w + 6, 0:dof]
    x0 = scratch[w + 6, 0 : 2 * dof]
    P_start = load[0]  # overwritten by the end state below
    P_new = load[0]
    Pd_new = load[1]
    for j in range(dof):
        r_dist[j] = d_k[0, j]
        r_power[j] = tau[j] * qdot[j]
        x0[j] = q[j]
        x0[dof + j] = qdot[j]
    # --- at the start of the step: tensions (smallest over every stage time), lateral forces
    code = forward_kinematics_kernel(q, p, actuated, tips, P_start)
    tmin = math.inf
    for s in range(d_k.shape[0]):
        for i in range(3):
            t_i = -(tau[3 + i] + d_k[s, 3 + i])
            if t_i < tmin:
                tmin = t_i
    for i in range(3):
        r_tension[i] = -(tau[3 + i] + d_k[0, 3 + i])
    lateral_force_kernel(q, P_start, tips, r_tension, p, r_lateral)
    lat_max = 0.0
    for i in range(3):
        lat_max = max(lat_max, abs(r_lateral[i]))
    sc[S_MIN_TENSION] = tmin
    sc[S_MAX_LATERAL] = lat_max
    # --- integrate
    if code == OK:
        code = rk4_step_kernel(q, qdot, tau, d_k, mass, p, actuated, dt, n_substeps, q, qdot)
    # --- at the end of the step: the load
    if code == OK:
        code = load_kinematics_kernel(q, qdot, p, actuated, work, P_new, Pd_new, J, Jd)
    if code != OK:
        # invalid state: back to the last valid one (the start of the step)
        for j in range(dof):
            q[j] = x0[j]
            qdot[j] = x0[dof + j]
        if load_kinematics_kernel(q, qdot, p, actuated, work, P_new, Pd_new, J, Jd) != OK:
            # only if the kernel was *given* an invalid state (the envs never hold one): no load position
            for c in range(3):
                P_new[c] = math.nan
                Pd_new[c] = math.nan
    for j in range(dof):
        rs_q[j] = q[j]
        rs_qdot[j] = qdot[j]
    for c in range(3):
        rs_P[c] = P_new[c]
    return code


# ------------------------------------------------------------------ elastic plant (docs/model.md s. 10)
@njit(**ENV_JIT_OPTIONS)
def _elastic_tips(x, v, k, actuated, tips):
    """Boom tips A_i of a 9-tuple state into the rows of ``tips`` (3, 3)."""
    g0 = _crane_kinematics(x[0], x[6], v[0], v[6], k.psi0, k.ox0, k.oy0, k, actuated)
    g1 = _crane_kinematics(x[1], x[7], v[1], v[7], k.psi1, k.ox1, k.oy1, k, actuated)
    g2 = _crane_kinematics(x[2], x[8], v[2], v[8], k.psi2, k.ox2, k.oy2, k, actuated)
    tips[0, 0], tips[0, 1], tips[0, 2] = g0[7], g0[8], g0[9]
    tips[1, 0], tips[1, 1], tips[1, 2] = g1[7], g1[8], g1[9]
    tips[2, 0], tips[2, 1], tips[2, 2] = g2[7], g2[8], g2[9]


@njit(**ENV_JIT_OPTIONS)
def elastic_plant_step_kernel(state, tau, d_k, mass, p, rope, actuated, dt, n_substeps, scratch, load, rec_state,
                              rec_step, rec_rope):
    """Advance the elastic-cable plant by one control step of ``n_substeps`` RK4 steps.  Returns the validity code.

    The one per-state step is :func:`cpmmc_gym.elastic.control_step`.  Arguments as
    :func:`rigid_plant_step_kernel`, with ``state`` (2, dof + 3), rows (q, P) and
    (q_dot, P_dot), ``rope`` the rope vector and ``rec_rope`` the rope record.

    Choices: the tensions (``cable_tensions``), stretches and lateral forces
    are those of the state at the step's *end* (a rope's tension is a
    function of the state, not of the applied force); the peak tension and
    the snap count are over the step's sub-step grid; the actuator powers,
    as on the rigid plant, at the step's start.  ``min_tension`` is the
    smallest end tension, 0 if a rope snapped taut during the step (it was
    slack at a grid point); ``rope_slack`` is 1 if a rope is slack at the
    end or snapped during the step.  A step that fails (a non-finite state,
    a paid-out length <= 0, a cylinder out of range) restores the state to
    its start, as on the rigid plant.
    """
    dof = tau.shape[0]
    pos = state[0]
    vel = state[1]
    rs_q, rs_qdot, rs_P = state_record_views(rec_state, dof)
    _, r_dist, r_tension, r_lateral, r_power, sc = step_record_views(rec_step, dof)
    r_stretch, r_peak, r_snaps = rope_record_views(rec_rope, dof)
    for j in range(dof):
        r_dist[j] = d_k[0, j]
        r_power[j] = tau[j] * vel[j]
    k = plant_constants(p)
    e = rope_constants(rope)
    d3 = d_k.reshape((d_k.shape[0], d_k.shape[1], 1))
    x0 = load_state(pos, actuated)
    v0 = load_state(vel, actuated)
    P0 = (pos[dof], pos[dof + 1], pos[dof + 2])
    Pd0 = (vel[dof], vel[dof + 1], vel[dof + 2])
    x, v, P, Pd, code, t, dl, peak, snaps = control_step(
        x0, v0, P0, Pd0, load_state(tau, actuated), d3, 0, mass, dt / n_substeps, n_substeps, k, e, actuated,
    )
    if code != OK:  # back to the last valid state, the start of the step
        x, v, P, Pd = x0, v0, P0, Pd0
        t, dl = rope_state(x, v, P, Pd, mass, k, e, actuated)
        snaps = (0.0, 0.0, 0.0)
        peak = t
    store_state(pos, x, actuated)
    store_state(vel, v, actuated)
    tmin = math.inf
    slack = False
    for c in range(3):
        pos[dof + c] = P[c]
        vel[dof + c] = Pd[c]
        load[0, c] = P[c]
        load[1, c] = Pd[c]
        r_tension[c] = t[c]
        r_stretch[c] = dl[c]
        r_peak[c] = peak[c]
        r_snaps[c] = snaps[c]
        tmin = min(tmin, t[c])
        slack |= (dl[c] <= 0.0) | (snaps[c] > 0.0)
        if snaps[c] > 0.0:
            tmin = 0.0
    # lateral forces at the end: lateral_force_kernel with the tip-to-load distances d_i = l_i + delta_i
    tips = scratch[0:3, 0:3]
    qd = scratch[3, 0:6]
    _elastic_tips(x, v, k, actuated, tips)
    for i in range(3):
        qd[i] = pos[i]
        qd[3 + i] = pos[3 + i] + dl[i]
    lateral_force_kernel(qd, load[0], tips, r_tension, p, r_lateral)
    lat_max = 0.0
    for i in range(3):
        lat_max = max(lat_max, abs(r_lateral[i]))
    sc[S_MIN_TENSION] = tmin
    sc[S_MAX_LATERAL] = lat_max
    sc[S_ROPE_SLACK] = 1.0 if slack else 0.0
    for j in range(dof):
        rs_q[j] = pos[j]
        rs_qdot[j] = vel[j]
    for c in range(3):
        rs_P[c] = P[c]
    return code


@njit(**ENV_JIT_OPTIONS)
def elastic_initial_state_kernel(ref_row, mass, rope, dof, state):
    """The elastic plant's state at rest on its ropes at the reference's start, into ``state`` (2, dof + 3).

    ``ElasticCPMMCModel.equilibrium_state`` on the kernel side (docs/model.md
    s. 10.1): q, q_dot = q_d, q_d_dot but each winch's paid-out length
    shortened by the rope's stretch under the rigid plant's tension T_i =
    m ``tension_per_kg``_i, l_i = EA d_i / (EA + T_i), l_dot_i = d_dot_i EA / (EA + T_i);
    P, P_dot = P_d, P_d_dot.
    """
    r_q, r_qdot, _, r_P, r_Pdot, _, r_tpk = reference_views(ref_row, dof)
    ea = rope[IDX_ROPE_EA]
    for j in range(dof):
        state[0, j] = r_q[j]
        state[1, j] = r_qdot[j]
    for i in range(3):
        f = ea / (ea + mass * r_tpk[i])
        state[0, 3 + i] = r_q[3 + i] * f
        state[1, 3 + i] = r_qdot[3 + i] * f
    for c in range(3):
        state[0, dof + c] = r_P[c]
        state[1, dof + c] = r_Pdot[c]


# ---------------------------------------------------------------- dispatch by plant (compile time)
@njit(**ENV_JIT_OPTIONS)
def plant_step_kernel(state, tau, d_k, mass, p, actuated, dt, n_substeps, scratch, load, rec_state, rec_step, rope,
                      rec_rope):
    """The step of the plant ``rope`` names (None: :func:`rigid_plant_step_kernel`; else :func:`elastic_plant_step_kernel`).

    On the rigid plant the rope record and ``rope_slack`` are set to 0.
    """
    if rope is None:
        code = rigid_plant_step_kernel(state, tau, d_k, mass, p, actuated, dt, n_substeps, scratch, load, rec_state,
                                       rec_step)
        if rec_rope is not None:
            for j in range(rec_rope.shape[0]):
                rec_rope[j] = 0.0
        step_record_views(rec_step, tau.shape[0])[5][S_ROPE_SLACK] = 0.0
        return code
    else:
        return elastic_plant_step_kernel(state, tau, d_k, mass, p, rope, actuated, dt, n_substeps, scratch, load,
                                         rec_state, rec_step, rec_rope)


@njit(**ENV_JIT_OPTIONS)
def load_state_kernel(state, p, actuated, scratch, load, rope):
    """The load's position and velocity (rows of ``load``) of a plant state.  Returns a status code.

    Rigid (``rope`` None): forward kinematics (:func:`rigid_load_state_kernel`); elastic: read from the state.
    """
    if rope is None:
        return rigid_load_state_kernel(state, p, actuated, scratch, load)
    else:
        dof = 9 if actuated else 6
        ok = True
        for c in range(3):
            load[0, c] = state[0, dof + c]
            load[1, c] = state[1, dof + c]
            ok &= math.isfinite(load[0, c]) & math.isfinite(load[1, c])
        return OK if ok else NON_FINITE


@njit(**ENV_JIT_OPTIONS)
def initial_state_kernel(ref_row, mass, actuated, state, rope):
    """A trial's initial state from row 0 of the reference, for the plant ``rope`` names.

    Rigid: q(0) = q_d(0), q_dot(0) = q_d_dot(0).  Elastic: :func:`elastic_initial_state_kernel`.
    """
    dof = 9 if actuated else 6
    if rope is None:
        r_q, r_qdot, _, _, _, _, _ = reference_views(ref_row, dof)
        for j in range(dof):
            state[0, j] = r_q[j]
            state[1, j] = r_qdot[j]
    else:
        elastic_initial_state_kernel(ref_row, mass, rope, dof, state)
