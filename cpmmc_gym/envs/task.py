"""The task half of an env transition: action, observation, reward and termination (``docs/model.md`` s. 7-8).

The task reads the plant only through q, q_dot, the load's position and
velocity (``load`` (2, 3)) and the plant's columns of the step record
(:mod:`cpmmc_gym.envs.plant`); it never integrates anything.  Its settings
vector has the :data:`layouts.TASK_SETTINGS` slots, its reference table the
:func:`layouts.reference_layout` columns.
"""

from __future__ import annotations

import math

from numba import njit

from ..status import CABLE_SLACK, FIRST_TASK_CODE, LOAD_BELOW_GROUND, LOAD_ERROR_LIMIT, OK, STATE_OUT_OF_BOUNDS
from .layouts import (
    C_LATERAL_SCALE,
    C_MAX_LOAD_ERROR,
    C_MIN_TENSION,
    C_TERMINATE_ON_SLACK,
    C_TRACK_SCALE,
    C_W_EFFORT,
    C_W_LATERAL,
    C_W_TRACK,
    ENV_JIT_OPTIONS,
    S_CLIPPED,
    S_CODE,
    S_LOAD_ERROR,
    S_MIN_TENSION,
    S_R_EFFORT,
    S_R_LATERAL,
    S_R_TRACK,
    S_REWARD,
    S_ROPE_SLACK,
    S_SLACK,
    observation_views,
    reference_views,
    step_record_views,
)


@njit(**ENV_JIT_OPTIONS)
def apply_action_kernel(action, action_limit, tau):
    """Clip the raw action (float32 or float64) to ``action_limit`` into ``tau``.

    Returns ``(valid, clipped)``: ``valid`` is False, and ``tau`` untouched,
    when an entry is not finite.
    """
    dof = tau.shape[0]
    for j in range(dof):
        if not math.isfinite(action[j]):
            return False, False
    clipped = False
    for j in range(dof):
        lim = action_limit[j]
        a = float(action[j])
        u = min(max(a, -lim), lim)
        if u != a:
            clipped = True
        tau[j] = u
    return True, clipped


@njit(**ENV_JIT_OPTIONS)
def observation_kernel(q, qdot, ref_row, P, Pdot, obs):
    """Fill the float64 observation (:func:`layouts.observation_layout`); return the load error |P_d - P| [m]."""
    dof = q.shape[0]
    e, ed, o_q, o_qdot, e_P, e_Pdot, phase = observation_views(obs, dof)
    r_q, r_qdot, _, r_P, r_Pdot, r_phase, _ = reference_views(ref_row, dof)
    e2 = 0.0
    for c in range(3):
        ec = r_P[c] - P[c]
        e2 += ec * ec
        e_P[c] = ec
        e_Pdot[c] = r_Pdot[c] - Pdot[c]
    for j in range(dof):
        e[j] = r_q[j] - q[j]
        ed[j] = r_qdot[j] - qdot[j]
        o_q[j] = q[j]
        o_qdot[j] = qdot[j]
    phase[0] = r_phase[0]
    return math.sqrt(e2)


@njit(**ENV_JIT_OPTIONS)
def task_step_kernel(code, clipped, state, load, ref_row, settings, action_limit, obs_low, obs_high, obs64, obs, rec_step):
    """Observation, termination and reward of a step the plant has just taken.  Returns the final code.

    ``code`` is the plant's validity code, ``clipped`` whether the action was
    clipped; ``ref_row`` the reference at the step's end (row k + 1).
    ``state`` is the plant's (2, W) state: q and q_dot are its rows' first
    dof entries (W = dof on the rigid plant, dof + 3 on the elastic one).
    A step is slack when its smallest tension is below ``min_tension`` or the
    plant reports a slack rope (``rope_slack``, the elastic plant).
    ``obs64`` is float64 scratch of the observation's length, ``obs``
    (float32) receives the observation clipped to [obs_low, obs_high]; the
    task's columns of ``rec_step`` (scalars) are filled.  A state left in
    bounds by a valid plant step may still end the trial: out of bounds, cable
    slack (if ``terminate_on_slack``), load error limit, load below ground,
    in that order of precedence.
    """
    dof = action_limit.shape[0]
    nobs = obs.shape[0]
    tau, _, _, r_lateral, _, sc = step_record_views(rec_step, dof)
    P = load[0]
    err = observation_kernel(state[0, 0:dof], state[1, 0:dof], ref_row, P, load[1], obs64)
    out_of_bounds = False
    for j in range(nobs):  # branch-free: clip into the bounds, a non-finite entry becomes 0
        v = obs64[j]
        lo = obs_low[j]
        hi = obs_high[j]
        out_of_bounds |= not ((lo <= v) & (v <= hi))
        obs[j] = min(max(v, lo), hi) if math.isfinite(v) else 0.0
    slack = (sc[S_MIN_TENSION] < settings[C_MIN_TENSION]) | (sc[S_ROPE_SLACK] > 0.0)
    # termination by precedence (out of bounds, slack, load error, below ground), as selects:
    # assigned from the lowest precedence up, so that the highest that holds wins
    task_code = LOAD_BELOW_GROUND if P[2] < 0.0 else OK
    task_code = LOAD_ERROR_LIMIT if err > settings[C_MAX_LOAD_ERROR] else task_code
    task_code = CABLE_SLACK if (slack and settings[C_TERMINATE_ON_SLACK] > 0.0) else task_code
    task_code = STATE_OUT_OF_BOUNDS if out_of_bounds else task_code
    code = task_code if code == OK else code
    # --- reward (docs/model.md s. 8): no tracking reward for a state outside the model's validity
    effort = 0.0
    for j in range(dof):
        r = tau[j] / action_limit[j]
        effort += r * r
    effort /= dof
    lat_sum = 0.0
    for i in range(3):
        lat_sum += abs(r_lateral[i])
    r_track = math.exp(-err / settings[C_TRACK_SCALE]) if (code == OK or code >= FIRST_TASK_CODE) else 0.0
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
    sc[S_CODE] = code
    sc[S_SLACK] = 1.0 if slack else 0.0
    sc[S_CLIPPED] = 1.0 if clipped else 0.0
    return code
