"""One env transition as a numba kernel, shared by the single and the vector env.

It integrates the plant (:func:`cpmmc_gym.integrator.rk4_step_kernel`), then
computes everything the env reports about the step: observation, reward
terms, cable tensions, lateral forces, actuator powers and the termination
code.  The single env calls :func:`transition_kernel` on one state, the vector
env :func:`transition_batch` on all of them: one implementation.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from .._jit import JIT_OPTIONS
from ..integrator import rk4_step_kernel
from ..kinematics import OK, WORK_ROWS, load_kinematics_kernel
from ..params import IDX_PSI

# Termination codes above the kinematics/dynamics status codes (1-6).
CABLE_SLACK = 10
LOAD_ERROR_LIMIT = 11
LOAD_BELOW_GROUND = 12
STATE_OUT_OF_BOUNDS = 13

# Slots of the per-step scalar output vector.
S_REWARD = 0
S_R_TRACK = 1
S_R_EFFORT = 2
S_R_LATERAL = 3
S_LOAD_ERROR = 4
S_MIN_TENSION = 5
S_CODE = 6
S_SLACK = 7
N_SCALARS = 8

# Slots of the reward/termination settings vector.
C_W_TRACK = 0
C_W_EFFORT = 1
C_W_LATERAL = 2
C_TRACK_SCALE = 3
C_LATERAL_SCALE = 4
C_MIN_TENSION = 5
C_MAX_LOAD_ERROR = 6
C_TERMINATE_ON_SLACK = 7
N_SETTINGS = 8


@njit(**JIT_OPTIONS)
def observation_kernel(q, qdot, q_ref, qdot_ref, P_ref, Pdot_ref, phase, P, Pdot, obs):
    """Fill the observation (layout in :func:`observation_layout`); return |P_ref - P|."""
    dof = q.shape[0]
    e2 = 0.0
    for c in range(3):
        e = P_ref[c] - P[c]
        e2 += e * e
        obs[4 * dof + c] = e
        obs[4 * dof + 3 + c] = Pdot_ref[c] - Pdot[c]
    for j in range(dof):
        obs[j] = q_ref[j] - q[j]
        obs[dof + j] = qdot_ref[j] - qdot[j]
        obs[2 * dof + j] = q[j]
        obs[3 * dof + j] = qdot[j]
    obs[4 * dof + 6] = phase
    return math.sqrt(e2)


@njit(**JIT_OPTIONS)
def observe_kernel(q, qdot, p, actuated, q_ref, qdot_ref, P_ref, Pdot_ref, phase, obs, P):
    """Observation of a state without stepping (used at reset).  Returns a status code."""
    dof = q.shape[0]
    work = np.empty((WORK_ROWS, 9))
    Pd = np.empty(3)
    J = np.empty((3, dof))
    Jd = np.empty((3, dof))
    st = load_kinematics_kernel(q, qdot, p, actuated, work, P, Pd, J, Jd)
    if st == OK:
        observation_kernel(q, qdot, q_ref, qdot_ref, P_ref, Pdot_ref, phase, P, Pd, obs)
    return st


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


@njit(**JIT_OPTIONS)
def transition_kernel(
    q, qdot, tau, dist, mass, p, actuated, dt, n_substeps,
    q_ref, qdot_ref, P_ref, Pdot_ref, phase,
    action_limit, settings, obs_low, obs_high,
    obs, scalars, tensions, lateral, power, P_start, P_new,
):
    """Advance one state by one control step and report on it.

    ``q``/``qdot`` are updated in place.  Quantities *of the step* (tensions,
    lateral forces, powers, effort) are evaluated at its start, with the
    applied ``tau`` and the disturbance at t_k; the observation and the
    tracking error at its end, against the reference row k + 1 (``q_ref``...).
    ``dist`` is (2 n + 1, dof): the disturbance at the RK4 stage times.
    """
    dof = q.shape[0]
    work = np.empty((WORK_ROWS, 9))
    small = np.empty((4, 9))
    Pd = small[0, 0:3]
    J = np.empty((3, dof))
    Jd = np.empty((3, dof))
    code = OK
    # --- at the start of the step: tensions, lateral forces, powers
    st = load_kinematics_kernel(q, qdot, p, actuated, work, P_start, Pd, J, Jd)
    if st != OK:
        code = st
    tmin = math.inf
    for k in range(dist.shape[0]):
        for i in range(3):
            t_i = -(tau[3 + i] + dist[k, 3 + i])
            if t_i < tmin:
                tmin = t_i
    lat_sum = 0.0
    for i in range(3):
        tensions[i] = -(tau[3 + i] + dist[0, 3 + i])
        ang = p[IDX_PSI + i] + q[i]
        # work[0:3] holds the boom tips after load_kinematics_kernel
        rx = P_start[0] - work[i, 0]
        ry = P_start[1] - work[i, 1]
        lateral[i] = tensions[i] * (-rx * math.sin(ang) + ry * math.cos(ang)) / q[3 + i]
        lat_sum += abs(lateral[i])
    effort = 0.0
    for j in range(dof):
        power[j] = tau[j] * qdot[j]
        u = tau[j] / action_limit[j]
        effort += u * u
    effort /= dof
    slack = tmin < settings[C_MIN_TENSION]
    # --- integrate
    if code == OK:
        st = rk4_step_kernel(q, qdot, tau, dist, mass, p, actuated, dt, n_substeps, q, qdot)
        if st != OK:
            code = st
    # --- at the end of the step: observation and tracking error
    err = math.nan
    if code == OK:
        st = load_kinematics_kernel(q, qdot, p, actuated, work, P_new, Pd, J, Jd)
        if st != OK:
            code = st
    if code == OK:
        err = observation_kernel(q, qdot, q_ref, qdot_ref, P_ref, Pdot_ref, phase, P_new, Pd, obs)
        for j in range(obs.shape[0]):
            if not (obs_low[j] <= obs[j] <= obs_high[j]):
                code = STATE_OUT_OF_BOUNDS
            obs[j] = min(max(obs[j], obs_low[j]), obs_high[j])
        if code == OK:
            if slack and settings[C_TERMINATE_ON_SLACK] > 0.0:
                code = CABLE_SLACK
            elif err > settings[C_MAX_LOAD_ERROR]:
                code = LOAD_ERROR_LIMIT
            elif P_new[2] < 0.0:
                code = LOAD_BELOW_GROUND
    else:
        for j in range(obs.shape[0]):
            obs[j] = min(max(0.0, obs_low[j]), obs_high[j])
        for c in range(3):
            P_new[c] = math.nan
    r_track = math.exp(-err / settings[C_TRACK_SCALE]) if code == OK or code >= CABLE_SLACK else 0.0
    if not math.isfinite(r_track):
        r_track = 0.0
    r_effort = -effort
    r_lat = -lat_sum / 3.0 / settings[C_LATERAL_SCALE]
    if not math.isfinite(r_lat):
        r_lat = 0.0
    scalars[S_R_TRACK] = r_track
    scalars[S_R_EFFORT] = r_effort
    scalars[S_R_LATERAL] = r_lat
    scalars[S_REWARD] = (
        settings[C_W_TRACK] * r_track + settings[C_W_EFFORT] * r_effort + settings[C_W_LATERAL] * r_lat
    )
    scalars[S_LOAD_ERROR] = err
    scalars[S_MIN_TENSION] = tmin
    scalars[S_CODE] = code
    scalars[S_SLACK] = 1.0 if slack else 0.0


@njit(cache=True, nogil=True, parallel=True, error_model="numpy")
def transition_batch(
    q, qdot, tau, dist, mass, p, actuated, dt, n_substeps,
    q_ref, qdot_ref, P_ref, Pdot_ref, phase,
    action_limit, settings, obs_low, obs_high,
    obs, scalars, tensions, lateral, power, P_start, P_new,
):
    """:func:`transition_kernel` over a batch (leading axis N on every per-state array).

    ``dist`` is (N, 2 n + 1, dof); ``q_ref``, ``qdot_ref`` (N, dof), ``P_ref``,
    ``Pdot_ref`` (N, 3) and ``phase`` (N,) are each env's reference row.
    """
    for i in prange(q.shape[0]):
        transition_kernel(
            q[i], qdot[i], tau[i], dist[i], mass[i], p, actuated, dt, n_substeps,
            q_ref[i], qdot_ref[i], P_ref[i], Pdot_ref[i], phase[i],
            action_limit, settings, obs_low, obs_high,
            obs[i], scalars[i], tensions[i], lateral[i], power[i], P_start[i], P_new[i],
        )
