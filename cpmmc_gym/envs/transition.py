"""One env transition as a numba kernel, shared by the single and the vector env.

It integrates the plant (:func:`cpmmc_gym.integrator.rk4_step_kernel`), then
computes everything the env reports about the step: observation, reward
terms, cable tensions, lateral forces, actuator powers and the termination
code.  The single env calls :func:`transition_kernel` on one state, the vector
env :func:`transition_batch` on all of them: one implementation.

Data layout (all float64 unless said otherwise; ``d`` = dof, ``n_obs`` = 4 d + 7):

* ``state`` (2, d): row 0 is q, row 1 is q_dot; updated in place.
* ``ref`` (K + 1, 2 d + 7): one row per control instant t_k, the columns of
  :func:`reference_layout` (q_d, q_d_dot, P_d, P_d_dot, phase t/T).
* ``dist`` (2 n K + 1, d): the trial's disturbance at every RK4 stage time
  (:func:`cpmmc_gym.disturbances.sample_on_grid`); step k reads rows
  2 n k .. 2 n (k + 1).
* ``settings`` (:data:`N_SETTINGS`,): reward weights, termination rules, dt
  and the number of RK4 sub-steps (``C_*`` slots).
* ``rec_state`` (2 d + 3,): receives q, q_dot and P after the step
  (:func:`state_record_layout`); a row of the trial log.
* ``rec_step`` (3 d + 6 + :data:`N_SCALARS`,): receives what happened during
  the step (:func:`step_record_layout`): applied tau, disturbance, tensions,
  lateral forces, powers and the ``S_*`` scalars; a row of the trial log.
* ``obs`` (n_obs,) float32: receives the observation.
* ``scratch``: :func:`make_scratch` (no allocation per call).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from .._jit import JIT_OPTIONS
from ..integrator import rk4_step_kernel
from ..kinematics import OK, WORK_ROWS, forward_kinematics_kernel, lateral_force_kernel, load_kinematics_kernel

# Returned when the action is not finite: nothing was changed.
INVALID_ACTION = -1
# Termination codes above the kinematics/dynamics status codes (1-6).
CABLE_SLACK = 10
LOAD_ERROR_LIMIT = 11
LOAD_BELOW_GROUND = 12
STATE_OUT_OF_BOUNDS = 13

# Slots of the per-step scalars (the tail of the step record).
S_REWARD = 0
S_R_TRACK = 1
S_R_EFFORT = 2
S_R_LATERAL = 3
S_LOAD_ERROR = 4
S_MIN_TENSION = 5
S_CODE = 6
S_SLACK = 7
S_CLIPPED = 8
S_MAX_LATERAL = 9
N_SCALARS = 10

# Slots of the reward/termination/integration settings vector.
C_W_TRACK = 0
C_W_EFFORT = 1
C_W_LATERAL = 2
C_TRACK_SCALE = 3
C_LATERAL_SCALE = 4
C_MIN_TENSION = 5
C_MAX_LOAD_ERROR = 6
C_TERMINATE_ON_SLACK = 7
C_DT = 8
C_N_SUBSTEPS = 9
N_SETTINGS = 10


def observation_layout(dof: int) -> dict:
    """Named slices of the observation vector (the ``observation_structure``)."""
    return {
        "joint_error": slice(0, dof),
        "joint_velocity_error": slice(dof, 2 * dof),
        "q": slice(2 * dof, 3 * dof),
        "qdot": slice(3 * dof, 4 * dof),
        "load_error": slice(4 * dof, 4 * dof + 3),
        "load_velocity_error": slice(4 * dof + 3, 4 * dof + 6),
        "phase": slice(4 * dof + 6, 4 * dof + 7),
    }


def reference_layout(dof: int) -> dict:
    """Columns of the reference table ``ref``."""
    return {
        "q": slice(0, dof),
        "qdot": slice(dof, 2 * dof),
        "P": slice(2 * dof, 2 * dof + 3),
        "P_dot": slice(2 * dof + 3, 2 * dof + 6),
        "phase": slice(2 * dof + 6, 2 * dof + 7),
    }


def state_record_layout(dof: int) -> dict:
    """Columns of a state record ``rec_state``: q, q_dot and the load position P."""
    return {"q": slice(0, dof), "qdot": slice(dof, 2 * dof), "load_position": slice(2 * dof, 2 * dof + 3)}


def step_record_layout(dof: int) -> dict:
    """Columns of a step record ``rec_step``; ``scalars`` holds the ``S_*`` slots."""
    return {
        "tau": slice(0, dof),
        "tau_disturbance": slice(dof, 2 * dof),
        "cable_tensions": slice(2 * dof, 2 * dof + 3),
        "lateral_forces": slice(2 * dof + 3, 2 * dof + 6),
        "actuator_powers": slice(2 * dof + 6, 3 * dof + 6),
        "scalars": slice(3 * dof + 6, 3 * dof + 6 + N_SCALARS),
    }


def make_scratch(dof: int) -> np.ndarray:
    """Scratch array of one :func:`transition_kernel` call (reusable, never shared between threads)."""
    return np.empty((WORK_ROWS + 8, max(9, 4 * dof + 7)))


@njit(**JIT_OPTIONS)
def observation_kernel(q, qdot, ref_row, P, Pdot, obs):
    """Fill the float64 observation (layout in :func:`observation_layout`); return |P_ref - P|."""
    dof = q.shape[0]
    e2 = 0.0
    for c in range(3):
        e = ref_row[2 * dof + c] - P[c]
        e2 += e * e
        obs[4 * dof + c] = e
        obs[4 * dof + 3 + c] = ref_row[2 * dof + 3 + c] - Pdot[c]
    for j in range(dof):
        obs[j] = ref_row[j] - q[j]
        obs[dof + j] = ref_row[dof + j] - qdot[j]
        obs[2 * dof + j] = q[j]
        obs[3 * dof + j] = qdot[j]
    obs[4 * dof + 6] = ref_row[2 * dof + 6]
    return math.sqrt(e2)


@njit(**JIT_OPTIONS)
def observe_kernel(q, qdot, p, actuated, ref_row, obs, P):
    """Float64 observation of a state without stepping (the reset state).  Returns a status code."""
    dof = q.shape[0]
    work = np.empty((WORK_ROWS, 9))
    Pd = np.empty(3)
    J = np.empty((3, dof))
    Jd = np.empty((3, dof))
    st = load_kinematics_kernel(q, qdot, p, actuated, work, P, Pd, J, Jd)
    if st == OK:
        observation_kernel(q, qdot, ref_row, P, Pd, obs)
    return st


@njit(**JIT_OPTIONS)
def transition_kernel(
    state, tau_in, k, dist, ref, mass, p, actuated, settings,
    action_limit, obs_low, obs_high, scratch, obs, rec_state, rec_step,
):
    """Advance one state by control step k -> k + 1 and report on it.  Returns the code.

    ``tau_in`` (dof,) is the raw action (float32 or float64): it is clipped
    to ``action_limit`` and held over the step (zero-order hold).  A
    non-finite action returns :data:`INVALID_ACTION` and changes nothing.

    Quantities *of the step* (tensions, lateral forces, powers, effort) are
    evaluated at its start, with the applied tau and the disturbance at t_k;
    slack is checked at every RK4 stage time of the step.  The observation and
    the tracking error are taken at its end, against the reference row k + 1.

    If the step leaves the model's validity (infeasible or singular geometry,
    non-finite state: codes 1-6) the state is restored to the start of the
    step, the last valid one, and the observation, the error and the records
    describe that state, so that nothing returned is NaN.
    """
    dof = state.shape[1]
    nobs = obs.shape[0]
    q = state[0]
    qdot = state[1]
    for j in range(dof):
        if not math.isfinite(tau_in[j]):
            return INVALID_ACTION
    n_sub = int(settings[C_N_SUBSTEPS])
    rows = 2 * n_sub
    d_k = dist[rows * k : rows * (k + 1) + 1]
    ref_row = ref[k + 1]
    w = WORK_ROWS
    work = scratch[0:w, 0:9]
    tips = work[0:3, 0:3]
    J = scratch[w : w + 3, 0:dof]
    Jd = scratch[w + 3 : w + 6, 0:dof]
    obs64 = scratch[w + 6, 0:nobs]
    x0 = scratch[w + 7, 0 : 2 * dof]
    P_start = scratch[w + 7, 2 * dof : 2 * dof + 3]
    Pd = scratch[w + 7, 2 * dof + 3 : 2 * dof + 6]
    tau = rec_step[0:dof]
    sc = rec_step[3 * dof + 6 : 3 * dof + 6 + N_SCALARS]
    P_new = rec_state[2 * dof : 2 * dof + 3]
    # --- the applied action and the disturbance at t_k
    clipped = False
    effort = 0.0
    for j in range(dof):
        lim = action_limit[j]
        a = float(tau_in[j])
        u = min(max(a, -lim), lim)
        if u != a:
            clipped = True
        tau[j] = u
        rec_step[dof + j] = d_k[0, j]
        rec_step[2 * dof + 6 + j] = u * qdot[j]  # actuator power
        r = u / lim
        effort += r * r
        x0[j] = q[j]
        x0[dof + j] = qdot[j]
    effort /= dof
    # --- at the start of the step: tensions (at every stage time), lateral forces
    code = forward_kinematics_kernel(q, p, actuated, tips, P_start)
    tmin = math.inf
    for s in range(d_k.shape[0]):
        for i in range(3):
            t_i = -(tau[3 + i] + d_k[s, 3 + i])
            if t_i < tmin:
                tmin = t_i
    for i in range(3):
        rec_step[2 * dof + i] = -(tau[3 + i] + d_k[0, 3 + i])
    lateral_force_kernel(q, P_start, tips, rec_step[2 * dof : 2 * dof + 3], p, rec_step[2 * dof + 3 : 2 * dof + 6])
    lat_sum = 0.0
    lat_max = 0.0
    for i in range(3):
        f_lat = abs(rec_step[2 * dof + 3 + i])
        lat_sum += f_lat
        lat_max = max(lat_max, f_lat)
    slack = tmin < settings[C_MIN_TENSION]
    # --- integrate
    if code == OK:
        code = rk4_step_kernel(q, qdot, tau, d_k, mass, p, actuated, settings[C_DT], n_sub, q, qdot)
    # --- at the end of the step: observation and tracking error
    if code == OK:
        code = load_kinematics_kernel(q, qdot, p, actuated, work, P_new, Pd, J, Jd)
    if code != OK:
        # invalid state: back to the last valid one (the start of the step)
        for j in range(dof):
            q[j] = x0[j]
            qdot[j] = x0[dof + j]
        if load_kinematics_kernel(q, qdot, p, actuated, work, P_new, Pd, J, Jd) != OK:
            # only if the kernel was *given* an invalid state (the envs never hold one):
            # there is no load position; its observation entries become 0 below
            for c in range(3):
                P_new[c] = math.nan
                Pd[c] = math.nan
    err = observation_kernel(q, qdot, ref_row, P_new, Pd, obs64)
    out_of_bounds = False
    for j in range(nobs):
        v = obs64[j]
        if not (obs_low[j] <= v <= obs_high[j]):
            out_of_bounds = True
            v = min(max(v, obs_low[j]), obs_high[j]) if math.isfinite(v) else 0.0
        obs[j] = v
    if code == OK:
        if out_of_bounds:
            code = STATE_OUT_OF_BOUNDS
        elif slack and settings[C_TERMINATE_ON_SLACK] > 0.0:
            code = CABLE_SLACK
        elif err > settings[C_MAX_LOAD_ERROR]:
            code = LOAD_ERROR_LIMIT
        elif P_new[2] < 0.0:
            code = LOAD_BELOW_GROUND
    for j in range(dof):
        rec_state[j] = q[j]
        rec_state[dof + j] = qdot[j]
    # --- reward: no tracking reward for a state outside the model's validity
    r_track = math.exp(-err / settings[C_TRACK_SCALE]) if (code == OK or code >= CABLE_SLACK) else 0.0
    if not math.isfinite(r_track):
        r_track = 0.0
    r_effort = -effort
    r_lat = -lat_sum / 3.0 / settings[C_LATERAL_SCALE]
    if not math.isfinite(r_lat):
        r_lat = 0.0
    sc[S_R_TRACK] = r_track
    sc[S_R_EFFORT] = r_effort
    sc[S_R_LATERAL] = r_lat
    sc[S_REWARD] = settings[C_W_TRACK] * r_track + settings[C_W_EFFORT] * r_effort + settings[C_W_LATERAL] * r_lat
    sc[S_LOAD_ERROR] = err
    sc[S_MIN_TENSION] = tmin
    sc[S_CODE] = code
    sc[S_SLACK] = 1.0 if slack else 0.0
    sc[S_CLIPPED] = 1.0 if clipped else 0.0
    sc[S_MAX_LATERAL] = lat_max
    return code


@njit(cache=True, nogil=True, parallel=True, error_model="numpy")
def transition_batch(
    state, tau, k, active, dist, dist_index, ref, mass, p, actuated, settings,
    action_limit, obs_low, obs_high, obs, rec_state, rec_step, codes, n_chunks,
):
    """:func:`transition_kernel` over a batch, threaded over ``n_chunks`` contiguous chunks of states.

    Leading axis N on ``state`` (N, 2, dof), ``tau`` (N, dof), ``k`` (N,),
    ``mass`` (N,), ``obs``, ``rec_state``, ``rec_step`` and ``codes`` (N,).
    ``dist`` (T, rows, dof) holds T disturbance tables, env i uses
    ``dist[dist_index[i]]``; ``ref`` is shared.  Envs with ``active[i]``
    False are skipped (their outputs are left untouched, ``codes[i]`` = 0).
    Each chunk allocates one scratch array.
    """
    n = state.shape[0]
    nobs = obs.shape[1]
    n_chunks = max(1, min(n, n_chunks))
    for c in prange(n_chunks):
        scratch = np.empty((WORK_ROWS + 8, max(9, nobs)))
        for i in range(c * n // n_chunks, (c + 1) * n // n_chunks):
            if active[i]:
                codes[i] = transition_kernel(
                    state[i], tau[i], k[i], dist[dist_index[i]], ref, mass[i], p, actuated, settings,
                    action_limit, obs_low, obs_high, scratch, obs[i], rec_state[i], rec_step[i],
                )
            else:
                codes[i] = 0
