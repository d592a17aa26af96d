"""The task half of an env transition: action, observation, reward and termination (``docs/model.md`` s. 7-8).

The task reads the plant only through q, q_dot, the load's position and
velocity and the plant's columns of the step (:data:`plant.PlantStep`
fields); it never integrates anything.  Its settings vector has the
:data:`layouts.TASK_SETTINGS` slots, its reference tables the
:func:`layouts.reference_layout` columns.  Like the plant, it works on one
env's scalars and reads and writes the env's row ``i`` of the batch arrays
in place (the single env is a batch of one), so no per-env view or scratch
array is made.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..finite import is_finite
from ..status import CABLE_SLACK, FIRST_TASK_CODE, LOAD_BELOW_GROUND, LOAD_ERROR_LIMIT, OK, STATE_OUT_OF_BOUNDS
from .layouts import (
    C_LATERAL_SCALE,
    C_MAX_LOAD_ERROR,
    C_MIN_TENSION,
    C_TERMINATE_ON_SLACK,
    C_TRACK_SCALE,
    C_W_EFFORT,
    C_W_LATERAL,
    C_W_SLEWING,
    C_SLEWING_TRACKING_SCALE,
    C_W_TRACK,
    ENV_INLINE_OPTIONS,
    ENV_LLVM_INLINE_OPTIONS,
    observation_widths,
    reference_widths,
)


@njit(**ENV_INLINE_OPTIONS)
def action_is_finite(actions, i, dof) -> bool:
    """Whether every entry of row ``i`` of the (N, dof) actions is finite."""
    ok = True
    for j in range(dof):
        ok &= is_finite(actions[i, j])
    return ok


@njit(**ENV_INLINE_OPTIONS)
def apply_action(actions, i, action_limit, actuated):
    """Row ``i`` of the raw (N, dof) actions (float32 or float64) clipped to ``action_limit``.

    Returns (tau, clipped): tau a 9-tuple (zeros beyond dof), clipped whether
    an entry was clipped.  The caller has checked that the row is finite.
    """
    u0, c0 = _clip(actions, i, np.int64(0), action_limit)
    u1, c1 = _clip(actions, i, np.int64(1), action_limit)
    u2, c2 = _clip(actions, i, np.int64(2), action_limit)
    u3, c3 = _clip(actions, i, np.int64(3), action_limit)
    u4, c4 = _clip(actions, i, np.int64(4), action_limit)
    u5, c5 = _clip(actions, i, np.int64(5), action_limit)
    clipped = c0 | c1 | c2 | c3 | c4 | c5
    u6 = 0.0
    u7 = 0.0
    u8 = 0.0
    if actuated:
        u6, c6 = _clip(actions, i, np.int64(6), action_limit)
        u7, c7 = _clip(actions, i, np.int64(7), action_limit)
        u8, c8 = _clip(actions, i, np.int64(8), action_limit)
        clipped |= c6 | c7 | c8
    return (u0, u1, u2, u3, u4, u5, u6, u7, u8), clipped


# the per-entry helpers below: compiled once and inlined by LLVM, their index an np.int64
# (layouts.ENV_LLVM_INLINE_OPTIONS says why)
@njit(**ENV_LLVM_INLINE_OPTIONS)
def _clip(actions, i, j, action_limit):
    """Entry j of action row i clipped to +-action_limit[j], and whether it was clipped."""
    a = float(actions[i, j])
    u = min(max(a, -action_limit[j]), action_limit[j])
    return u, u != a


@njit(**ENV_LLVM_INLINE_OPTIONS)
def _put(obs, i, col, val, obs_low, obs_high, clip) -> bool:
    """Write one observation entry (clipped into its bounds, non-finite -> 0, with ``clip``); True if out of bounds."""
    if not clip:
        obs[i, col] = val
        return False
    clipped = min(max(val, obs_low[col]), obs_high[col])  # NaN stays NaN (numba's max and min are selects)
    obs[i, col] = clipped if is_finite(val) else 0.0
    # out of bounds iff clipping changed it, NaN included: the bounds need not stay live for a compare later,
    # which spilled them to the stack for every entry
    return clipped != val


@njit(**ENV_LLVM_INLINE_OPTIONS)
def _put_joint(obs, i, j, dof, x_j, v_j, ref, r, kk, obs_low, obs_high, clip) -> bool:
    """The four observation entries of joint j: e = q_d - q, e_dot, q, q_dot.  True if one is out of bounds."""
    oob = _put(obs, i, j, ref[r, kk, j] - x_j, obs_low, obs_high, clip)
    oob |= _put(obs, i, dof + j, ref[r, kk, dof + j] - v_j, obs_low, obs_high, clip)
    oob |= _put(obs, i, 2 * dof + j, x_j, obs_low, obs_high, clip)
    oob |= _put(obs, i, 3 * dof + j, v_j, obs_low, obs_high, clip)
    return oob


@njit(**ENV_LLVM_INLINE_OPTIONS)
def observe(x, v, P, Pd, ref, r, kk, obs, i, obs_low, obs_high, actuated, clip):
    """Write env i's observation (:func:`layouts.observation_layout`) against row ``kk`` of reference table ``r``.

    ``obs`` (N, n_obs) float32 receives it; with ``clip`` each entry is
    clipped into [obs_low, obs_high] and a non-finite one becomes 0 (a reset
    state is written as it is).  Returns (|P_d - P| [m], out_of_bounds).
    """
    dof = 9 if actuated else 6
    ow = observation_widths(dof)
    o_P = ow[0] + ow[1] + ow[2] + ow[3]
    rw = reference_widths(dof)
    r_P = rw[0] + rw[1] + rw[2]
    # the joints written out, not a loop over j < dof: a tuple read x[j] with a run-time j is a jump
    # table in numba, an indirect branch per entry (the loop cost 0.2 us per env and step); j an np.int64
    # (see _clip), which LLVM folds back into a constant once it has inlined _put_joint
    oob = _put_joint(obs, i, np.int64(0), dof, x[0], v[0], ref, r, kk, obs_low, obs_high, clip)
    oob |= _put_joint(obs, i, np.int64(1), dof, x[1], v[1], ref, r, kk, obs_low, obs_high, clip)
    oob |= _put_joint(obs, i, np.int64(2), dof, x[2], v[2], ref, r, kk, obs_low, obs_high, clip)
    oob |= _put_joint(obs, i, np.int64(3), dof, x[3], v[3], ref, r, kk, obs_low, obs_high, clip)
    oob |= _put_joint(obs, i, np.int64(4), dof, x[4], v[4], ref, r, kk, obs_low, obs_high, clip)
    oob |= _put_joint(obs, i, np.int64(5), dof, x[5], v[5], ref, r, kk, obs_low, obs_high, clip)
    if actuated:
        oob |= _put_joint(obs, i, np.int64(6), dof, x[6], v[6], ref, r, kk, obs_low, obs_high, clip)
        oob |= _put_joint(obs, i, np.int64(7), dof, x[7], v[7], ref, r, kk, obs_low, obs_high, clip)
        oob |= _put_joint(obs, i, np.int64(8), dof, x[8], v[8], ref, r, kk, obs_low, obs_high, clip)
    e2 = 0.0
    for c in range(3):
        ec = ref[r, kk, r_P + c] - P[c]
        e2 += ec * ec
        oob |= _put(obs, i, o_P + c, ec, obs_low, obs_high, clip)
        oob |= _put(obs, i, o_P + 3 + c, ref[r, kk, r_P + 3 + c] - Pd[c], obs_low, obs_high, clip)
    oob |= _put(obs, i, o_P + 6, ref[r, kk, r_P + 6], obs_low, obs_high, clip)  # phase t / T
    return math.sqrt(e2), oob


@njit(**ENV_LLVM_INLINE_OPTIONS)
def _effort_term(tau_j, action_limit, j, total):
    """``total + (tau_j / action_limit[j])^2``."""
    a = tau_j / action_limit[j]
    return total + a * a


@njit(**ENV_LLVM_INLINE_OPTIONS)
def terminate_and_reward(code, err, slew_err, out_of_bounds, P, tau, lateral, min_tension, rope_slack, settings,
                         action_limit, actuated):
    """Termination and reward of a step the plant has just taken (``docs/model.md`` s. 7-8).

    ``code`` is the plant's validity code.  A step is slack when its smallest
    tension is below ``min_tension`` or the plant reports a slack rope.  A
    state left in bounds by a valid plant step may still end the trial: out
    of bounds, cable slack (if ``terminate_on_slack``), load error limit,
    load below ground, in that order of precedence.  Returns (code, slack,
    reward, r_track, r_effort, r_lateral, r_slewing).

    ``slew_err`` is |phi_d - phi| [rad] over the three slewing angles.  Why
    the slewing term: the load has 3 degrees of freedom and the cranes 6, so
    a controller rewarded on the load alone may track it with the slewing
    angles off their reference q_d = IK(P_d) and the cable lengths making up
    for it; that moves the cables out of the boom planes, i.e. lateral boom
    force (``docs/model.md`` s. 7).  It is off by default (weight 0).
    """
    dof = 9 if actuated else 6
    slack = (min_tension < settings[C_MIN_TENSION]) | (rope_slack > 0.0)
    # termination by precedence, as selects assigned from the lowest precedence up, so the highest that holds wins
    task_code = LOAD_BELOW_GROUND if P[2] < 0.0 else OK
    task_code = LOAD_ERROR_LIMIT if err > settings[C_MAX_LOAD_ERROR] else task_code
    task_code = CABLE_SLACK if (slack and settings[C_TERMINATE_ON_SLACK] > 0.0) else task_code
    task_code = STATE_OUT_OF_BOUNDS if out_of_bounds else task_code
    code = task_code if code == OK else code
    # reward: no tracking reward for a state outside the model's validity
    # sum of (tau_j / limit_j)^2 in the order j = 0 .. dof - 1, written out (tuples.py)
    effort = _effort_term(tau[0], action_limit, np.int64(0), 0.0)
    effort = _effort_term(tau[1], action_limit, np.int64(1), effort)
    effort = _effort_term(tau[2], action_limit, np.int64(2), effort)
    effort = _effort_term(tau[3], action_limit, np.int64(3), effort)
    effort = _effort_term(tau[4], action_limit, np.int64(4), effort)
    effort = _effort_term(tau[5], action_limit, np.int64(5), effort)
    if actuated:
        effort = _effort_term(tau[6], action_limit, np.int64(6), effort)
        effort = _effort_term(tau[7], action_limit, np.int64(7), effort)
        effort = _effort_term(tau[8], action_limit, np.int64(8), effort)
    effort /= dof
    lat_sum = abs(lateral[0]) + abs(lateral[1]) + abs(lateral[2])
    valid = code == OK or code >= FIRST_TASK_CODE
    r_track = math.exp(-err / settings[C_TRACK_SCALE]) if valid else 0.0
    if not is_finite(r_track):
        r_track = 0.0
    r_slew = math.exp(-slew_err / settings[C_SLEWING_TRACKING_SCALE]) if valid else 0.0
    if not is_finite(r_slew):
        r_slew = 0.0
    r_effort = -effort
    r_lat = -lat_sum / 3.0 / settings[C_LATERAL_SCALE]
    if not is_finite(r_lat):
        r_lat = 0.0
    reward = settings[C_W_TRACK] * r_track + settings[C_W_EFFORT] * r_effort + settings[C_W_LATERAL] * r_lat
    reward += settings[C_W_SLEWING] * r_slew
    return code, slack, reward, r_track, r_effort, r_lat, r_slew
