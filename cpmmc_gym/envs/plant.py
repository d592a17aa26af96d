"""The plant half of an env transition: the paper's rigid-cable CPMMC (``docs/model.md`` s. 4-6).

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


from ..integrator import rk4_step_kernel
from ..kinematics import WORK_ROWS, forward_kinematics_kernel, lateral_force_kernel, load_kinematics_kernel
from ..status import OK
from .layouts import ENV_JIT_OPTIONS, S_MAX_LATERAL, S_MIN_TENSION, state_record_views, step_record_views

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
