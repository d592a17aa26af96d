"""One env transition as numba kernels, shared by the single and the vector env.

:func:`env_step_one` is the whole step of one env: the action
(:func:`task.apply_action`: clipping, zero-order hold), the **plant**
(:func:`plant.rigid_plant_step` or :func:`plant.elastic_plant_step`: state,
generalized force, disturbance -> next state, validity, tensions, lateral
forces), the **task** (:func:`task.observe`, :func:`task.terminate_and_reward`)
and what the env reports of it (its info record and its trial-log rows).
:func:`env_reset_one` starts a trial.  Both work on env ``i`` of the batch
arrays, in scalars, writing element by element: no per-env view, scratch or
allocation.  The single env calls :func:`env_step_kernel` and
:func:`env_reset_kernel`, which run them on a batch of one.  The vector env
calls :func:`vector_step_kernel`, which runs over all N envs in threaded
chunks (and :func:`vector_reset_kernel`, a serial loop of
:func:`env_reset_one`): per chunk of the step, the same action, the
plant's integration vectorised over the chunk's envs (the same per-state
physics inlined into a loop over states), then per env the same plant
report and :func:`env_report_one` (see :func:`_step_chunk`).

Data layout (float64 unless said otherwise; ``d`` = dof; the columns are
named in :mod:`cpmmc_gym.envs.layouts`):

* ``state`` (2, W, N): row 0 the positions, row 1 their rates, states along
  the contiguous axis (the single env's (2, W) is a batch of one); W = d on
  the rigid plant, d + 3 on the elastic plant, whose rows continue with P
  and P_dot (:func:`~layouts.plant_state_width`).
* ``rope``: which plant (the last, optional argument of every kernel): None
  for the rigid plant (the default), the rope vector
  (:meth:`~cpmmc_gym.CPMMCParams.rope_vector`) for the elastic one; numba
  compiles each plant's kernels separately.
* ``ref`` (R, K + 1, :func:`~layouts.reference_layout`): one row per control
  instant t_k (q_d, q_d_dot, q_d_ddot, P_d, P_d_dot, phase t/T,
  tension_per_kg); env i reads table ``ref_index[i]``.
* ``dist`` (T, 2 n K + 1, d): the trials' disturbance at every RK4 stage time
  (:func:`cpmmc_gym.disturbances.sample_on_grid`); step k reads rows
  2 n k .. 2 n (k + 1) of table ``dist_index[i]``.
* ``settings`` (:data:`~layouts.N_SETTINGS`,): the ``C_*`` slots.
* ``info`` (N, :func:`~layouts.info_record_layout`): the state record, the
  step record, the desired state at the new k and the ``I_*`` extras; every
  float entry of the env's ``info`` is a view of it.
* ``log_state`` (K + 1, N, state record), ``log64`` (K, N, :func:`~layouts.log_step64_layout`),
  ``log32`` (K, N, :func:`~layouts.log_step32_layout`, float32): the trial
  logs, written row k + 1 (state) and row k (step) when ``record``.  Time
  major: a step writes one contiguous block of rows for all envs (env-major
  rows, one block per env, are a page apart and cost a TLB miss per env and
  step); the single env's (K + 1, 1, .) is a batch of one.
* ``obs`` (N, :func:`~layouts.observation_size`) float32: the observations.
"""

from __future__ import annotations

import math

import numpy as np
from numba import literally, njit, prange

from ..closed_form import N_CONST, plant_constants, store_column
from ..elastic import N_ROPE_ROWS, ROPE_PEAK_TENSION, ROPE_SNAPS, ROPE_STRETCH, ROPE_TENSION, rope_constants
from ..elastic_batch import elastic_chunk
from ..integrator import N_MOTION, fill_constants, load_motion_chunk, rk4_chunk
from ..params import IDX_ROPE_EA
from ..finite import is_finite
from ..status import INVALID_ACTION, OK
from .layouts import (
    C_DT, C_MIN_TENSION, C_N_SUBSTEPS, ENV_INLINE_OPTIONS, ENV_JIT_OPTIONS, ENV_LLVM_INLINE_OPTIONS,
    ENV_NO_REFCOUNT_OPTIONS,
    I_EPISODE_MAX_LOAD_ERROR, I_PAYLOAD_MASS, I_T, I_TENSION_MARGIN, S_CLIPPED, S_CODE, S_LOAD_ERROR, S_MAX_LATERAL,
    S_MIN_TENSION, S_R_EFFORT, S_R_LATERAL, S_R_SLEWING, S_R_TRACK, S_REWARD, S_ROPE_SLACK, S_SLACK,
    info_record_widths, reference_widths,
)
from .plant import (
    dist_sample, elastic_initial_stretch, elastic_load_state, elastic_plant_step, elastic_report, elastic_restore,
    rigid_integrate, rigid_load_state, rigid_plant_report, rigid_report,
)
from .task import action_is_finite, apply_action, observe, terminate_and_reward
from .streaming import log_store3, store_fence
from .tuples import mul9, put_column, put_row

#: envs per chunk of the vector kernels: one thread's unit of work, integrated together by the chunk kernel
CHUNK = 64


# ------------------------------------------------------------------ state and record access
@njit(**ENV_INLINE_OPTIONS)
def _state_column(state, row, i, actuated):
    """9-tuple of row ``row`` (0: positions, 1: rates) of env i's state (2, W, N); zeros beyond dof."""
    if actuated:
        return (state[row, 0, i], state[row, 1, i], state[row, 2, i], state[row, 3, i], state[row, 4, i],
                state[row, 5, i], state[row, 6, i], state[row, 7, i], state[row, 8, i])
    return (state[row, 0, i], state[row, 1, i], state[row, 2, i], state[row, 3, i], state[row, 4, i],
            state[row, 5, i], 0.0, 0.0, 0.0)


@njit(**ENV_INLINE_OPTIONS)
def _load_column(state, row, i, dof):
    """The load entries (P or P_dot) of row ``row`` of env i's elastic-plant state (columns dof .. dof + 2)."""
    return state[row, dof, i], state[row, dof + 1, i], state[row, dof + 2, i]


@njit(**ENV_INLINE_OPTIONS)
def _store_state(state, i, x, v, P, Pd, dof, elastic):
    """Write env i's state (and on the elastic plant its load) into ``state`` (2, W, N)."""
    put_column(state, 0, i, x, dof == 9)
    put_column(state, 1, i, v, dof == 9)
    if elastic:
        for c in range(3):
            state[0, dof + c, i] = P[c]
            state[1, dof + c, i] = Pd[c]


@njit(**ENV_JIT_OPTIONS)
def info_offsets(dof):
    """Start columns of the info record's fields: state, step, desired, extras, ropes (:func:`info_record_widths`)."""
    w = info_record_widths(dof)
    return 0, w[0], w[0] + w[1], w[0] + w[1] + w[2], w[0] + w[1] + w[2] + w[3]


@njit(**ENV_INLINE_OPTIONS)
def _write_state_record(info, i, x, v, P, dof):
    """The state record (q, q_dot, P) at the start of env i's info record."""
    put_row(info, i, 0, x, dof == 9)
    put_row(info, i, dof, v, dof == 9)
    for c in range(3):
        info[i, 2 * dof + c] = P[c]


@njit(**ENV_INLINE_OPTIONS)
def _write_desired(info, i, ref, r, kk, dof):
    """q_d, q_d_dot, q_d_ddot and P_d of reference row ``kk`` into env i's info record."""
    des = info_offsets(dof)[2]
    for j in range(3 * dof + 3):  # the reference row starts with the same fields
        info[i, des + j] = ref[r, kk, j]


# ------------------------------------------------------------------ one env
@njit(**ENV_NO_REFCOUNT_OPTIONS)
def env_reset_one(i, state, ref, r, mass, actuated, settings, obs, obs_low, obs_high, info, k, rope=None):
    """Start env i's trial from row 0 of reference table ``r``.  Returns the plant's status of the initial state.

    Rigid: q(0) = q_d(0), q_dot(0) = q_d_dot(0).  Elastic (``rope`` not
    None): at rest on its ropes, each paid-out length shortened by its
    stretch under the rigid plant's tension (:func:`plant.elastic_initial_stretch`),
    P, P_dot = P_d, P_d_dot.  Fills the float32 observation (as it is,
    unclipped), the info record (no forces: the step record is 0 but for
    the load error |P_d(0) - P(0)|; t = 0, the episode's max load error 0);
    the kernels copy row 0 of the trial log from it (:func:`_log_state_row`).
    ``k`` are the plant constants.
    """
    dof = 9 if actuated else 6
    rw = reference_widths(dof)
    x = (ref[r, 0, 0], ref[r, 0, 1], ref[r, 0, 2], ref[r, 0, 3], ref[r, 0, 4], ref[r, 0, 5], 0.0, 0.0, 0.0)
    v = (ref[r, 0, dof], ref[r, 0, dof + 1], ref[r, 0, dof + 2], ref[r, 0, dof + 3], ref[r, 0, dof + 4],
         ref[r, 0, dof + 5], 0.0, 0.0, 0.0)
    if actuated:
        x = x[:6] + (ref[r, 0, 6], ref[r, 0, 7], ref[r, 0, 8])
        v = v[:6] + (ref[r, 0, dof + 6], ref[r, 0, dof + 7], ref[r, 0, dof + 8])
    r_P = rw[0] + rw[1] + rw[2]
    if rope is None:
        P, Pd, code = rigid_load_state(x, v, k, actuated)
    else:
        r_t = r_P + rw[3] + rw[4] + rw[5]  # tension_per_kg
        l0, ld0 = elastic_initial_stretch(x[3], v[3], ref[r, 0, r_t], mass, rope[IDX_ROPE_EA])
        l1, ld1 = elastic_initial_stretch(x[4], v[4], ref[r, 0, r_t + 1], mass, rope[IDX_ROPE_EA])
        l2, ld2 = elastic_initial_stretch(x[5], v[5], ref[r, 0, r_t + 2], mass, rope[IDX_ROPE_EA])
        x = x[:3] + (l0, l1, l2) + x[6:]
        v = v[:3] + (ld0, ld1, ld2) + v[6:]
        P, Pd, code = elastic_load_state((ref[r, 0, r_P], ref[r, 0, r_P + 1], ref[r, 0, r_P + 2]),
                                         (ref[r, 0, r_P + 3], ref[r, 0, r_P + 4], ref[r, 0, r_P + 5]))
    _store_state(state, i, x, v, P, Pd, dof, rope is not None)
    # np.int64 / np.bool_: literal arguments would compile observe once per value (numba's Literal types)
    err, _ = observe(x, v, P, Pd, ref, r, np.int64(0), obs, i, obs_low, obs_high, actuated, np.bool_(False))
    _, o_step, o_desired, o_extra, o_rope = info_offsets(dof)
    _write_state_record(info, i, x, v, P, dof)
    for j in range(o_step, o_desired):
        info[i, j] = 0.0
    for j in range(9):
        info[i, o_rope + j] = 0.0
    info[i, o_step + 3 * dof + 6 + S_LOAD_ERROR] = err
    _write_desired(info, i, ref, r, 0, dof)
    info[i, o_extra + I_T] = 0.0
    info[i, o_extra + I_PAYLOAD_MASS] = mass
    info[i, o_extra + I_EPISODE_MAX_LOAD_ERROR] = 0.0
    info[i, o_extra + I_TENSION_MARGIN] = -settings[C_MIN_TENSION]
    return code


@njit(**ENV_NO_REFCOUNT_OPTIONS)
def env_step_one(i, actions, state, ki, dist, t, ref, r, mass, k, actuated, settings, action_limit, obs_low,
                 obs_high, obs, info, max_load_error_before, dist_k, rope=None):
    """Step k -> k + 1 of env i and report on it.  Returns the code.

    ``actions`` (N, dof) raw (float32 or float64): row i is clipped to
    ``action_limit`` and held over the step (zero-order hold); a non-finite
    row returns :data:`~cpmmc_gym.status.INVALID_ACTION` and changes nothing.
    The plant integrates the step per env (:func:`plant.rigid_integrate`,
    :func:`plant.elastic_plant_step`); :func:`env_report_one` reports on it.
    ``k`` are the plant constants and ``dist_k`` a (2 n + 1, dof, 1) working
    array (the elastic plant; unused on the rigid one).
    """
    dof = 9 if actuated else 6
    if not action_is_finite(actions, i, dof):
        return INVALID_ACTION
    tau, clipped = apply_action(actions, i, action_limit, actuated)
    n_sub = int(settings[C_N_SUBSTEPS])
    rows = 2 * n_sub
    x = _state_column(state, 0, i, actuated)
    v = _state_column(state, 1, i, actuated)
    if rope is None:
        x1, v1, code = rigid_integrate(x, v, tau, dist, t, rows * ki, n_sub, settings[C_DT] / n_sub, mass, k, actuated)
        res = rigid_plant_report(x, v, tau, dist, t, rows * ki, n_sub, x1, v1, code, k, actuated)
    else:
        for s_ in range(rows + 1):
            for j in range(dof):
                dist_k[s_, j, 0] = dist[t, rows * ki + s_, j]
        res = elastic_plant_step(x, v, _load_column(state, 0, i, dof), _load_column(state, 1, i, dof), tau, dist_k,
                                 mass, settings[C_DT] / n_sub, n_sub, k, rope_constants(rope), actuated)
    return env_report_one(i, res, v, tau, clipped, state, ki, ref, r, mass, actuated, settings, action_limit,
                          obs_low, obs_high, obs, info, max_load_error_before, rope is not None)


@njit(**ENV_LLVM_INLINE_OPTIONS)
def env_report_one(i, res, v, tau, clipped, state, ki, ref, r, mass, actuated, settings, action_limit, obs_low,
                   obs_high, obs, info, max_load_error_before, elastic):
    """Everything env i reports of its step k -> k + 1 once its plant has stepped.  Returns the code.

    ``res`` is the plant's report (:func:`plant.rigid_plant_report`), ``v``
    the rates at the step's start (the actuator powers), ``tau`` the applied
    force and ``clipped`` whether it was clipped.  Stores the new state; the
    observation and the tracking error are taken at the step's end, against
    reference row k + 1.  If the step left the model's validity (codes 1-6)
    the plant has restored the state to the start of the step, the last
    valid one, and everything reported describes that state, so that nothing
    reported is NaN.  Fills env i's info record (state record, step record,
    the desired state at k + 1, t_{k+1}, the payload mass, the episode's
    running max load error from ``max_load_error_before``, the tension
    margin).  The kernels copy the trial log's rows of the step (state k + 1,
    step k) from it (:func:`_log_state_row`, :func:`_log_step_rows`).
    """
    dof = 9 if actuated else 6
    x1, v1, P1, Pd1, code, d0, tension, lateral, tmin, lat_max, rope_slack, stretch, peak, snaps = res
    _store_state(state, i, x1, v1, P1, Pd1, dof, elastic)
    kk = ki + 1
    err, oob = observe(x1, v1, P1, Pd1, ref, r, kk, obs, i, obs_low, obs_high, actuated, np.bool_(True))
    slew2 = 0.0
    for j in range(3):
        slew2 += (ref[r, kk, j] - x1[j]) ** 2
    code, slack, reward, r_track, r_effort, r_lat, r_slew = terminate_and_reward(
        code, err, math.sqrt(slew2), oob, P1, tau, lateral, tmin, rope_slack, settings, action_limit, actuated
    )
    # --- the info record
    _, o_step, _, o_extra, o_rope = info_offsets(dof)
    _write_state_record(info, i, x1, v1, P1, dof)
    o_sc = o_step + 3 * dof + 6
    power = mul9(tau, v)  # actuator power at the step's start
    put_row(info, i, o_step, tau, actuated)
    put_row(info, i, o_step + dof, d0, actuated)
    put_row(info, i, o_step + 2 * dof + 6, power, actuated)
    for c in range(3):
        info[i, o_step + 2 * dof + c] = tension[c]
        info[i, o_step + 2 * dof + 3 + c] = lateral[c]
        info[i, o_rope + c] = stretch[c]
        info[i, o_rope + 3 + c] = peak[c]
        info[i, o_rope + 6 + c] = snaps[c]
    info[i, o_sc + S_REWARD] = reward
    info[i, o_sc + S_R_TRACK] = r_track
    info[i, o_sc + S_R_EFFORT] = r_effort
    info[i, o_sc + S_R_LATERAL] = r_lat
    info[i, o_sc + S_R_SLEWING] = r_slew
    info[i, o_sc + S_LOAD_ERROR] = err
    info[i, o_sc + S_MIN_TENSION] = tmin
    info[i, o_sc + S_CODE] = code
    info[i, o_sc + S_SLACK] = 1.0 if slack else 0.0
    info[i, o_sc + S_CLIPPED] = 1.0 if clipped else 0.0
    info[i, o_sc + S_MAX_LATERAL] = lat_max
    info[i, o_sc + S_ROPE_SLACK] = rope_slack
    _write_desired(info, i, ref, r, kk, dof)
    info[i, o_extra + I_T] = kk * settings[C_DT]
    info[i, o_extra + I_PAYLOAD_MASS] = mass
    info[i, o_extra + I_EPISODE_MAX_LOAD_ERROR] = (
        max(max_load_error_before, err) if is_finite(err) else max_load_error_before
    )
    info[i, o_extra + I_TENSION_MARGIN] = tmin - settings[C_MIN_TENSION]
    return code


# ------------------------------------------------------------------ the trial log, from the info record
@njit(**ENV_LLVM_INLINE_OPTIONS)
def _log_state_row(i, kk, info, log_state, dof, stream):
    """Row ``kk`` of env i's state log: its info record's state record (q, q_dot, P).

    ``stream`` (a literal; one compiled variant each): streaming stores (:mod:`.streaming`; the vector env)
    or plain ones (the single env).
    """
    literally(stream)  # one compiled variant per value, its stores all of one kind: no branch per store
    for j in range(2 * dof + 3):
        log_store3(log_state, kk, i, j, info[i, j], stream)


@njit(**ENV_LLVM_INLINE_OPTIONS)
def _log_step_rows(i, ki, info, log64, log32, actuated, elastic, stream):
    """Row ``ki`` of env i's step logs (:func:`~layouts.log_step64_layout`, :func:`~layouts.log_step32_layout`):
    the fields of its info record's step record (tau, disturbance, tensions, powers, reward; lateral
    forces and slack in float32; on the elastic plant the rope record).  ``stream`` as :func:`_log_state_row`.

    The log's columns are the info record's fields, copied, so that each value has one definition.
    """
    literally(stream)
    dof = 9 if actuated else 6
    _, o_step, _, _, o_rope = info_offsets(dof)
    o_sc = o_step + 3 * dof + 6
    for j in range(2 * dof + 3):  # tau, the disturbance at the start, the tensions
        log_store3(log64, ki, i, j, info[i, o_step + j], stream)
    for j in range(dof):  # the actuator powers
        log_store3(log64, ki, i, 2 * dof + 3 + j, info[i, o_step + 2 * dof + 6 + j], stream)
    log_store3(log64, ki, i, 3 * dof + 3, info[i, o_sc + S_REWARD], stream)
    for c in range(3):
        log_store3(log32, ki, i, c, info[i, o_step + 2 * dof + 3 + c], stream)  # lateral forces
    log_store3(log32, ki, i, 3, info[i, o_sc + S_SLACK], stream)
    if elastic:
        for c in range(3):
            log_store3(log64, ki, i, 3 * dof + 4 + c, info[i, o_rope + c], stream)  # rope stretch
            log_store3(log64, ki, i, 3 * dof + 7 + c, info[i, o_rope + 3 + c], stream)  # peak tension
            log_store3(log32, ki, i, 4 + c, info[i, o_rope + 6 + c], stream)  # snaps


@njit(**ENV_LLVM_INLINE_OPTIONS)
def _log_rows(i, kk, info, log_state, log64, log32, actuated, elastic, stream):
    """Env i's trial-log rows at its step ``kk``, from its info record: the state row kk and, for kk >= 1
    (a step, not a reset), the step rows kk - 1.  ``stream`` as :func:`_log_state_row`."""
    literally(stream)
    _log_state_row(i, kk, info, log_state, 9 if actuated else 6, stream)
    if kk > 0:
        _log_step_rows(i, kk - 1, info, log64, log32, actuated, elastic, stream)


# ------------------------------------------------------------------ the single env: a batch of one
@njit(**ENV_JIT_OPTIONS)
def _working_dist(settings, dof):
    """The (2 n + 1, dof, 1) working array of one env's elastic step."""
    return np.empty((2 * int(settings[C_N_SUBSTEPS]) + 1, dof, 1))


@njit(**ENV_JIT_OPTIONS)
def env_reset_kernel(state, ref, mass, p, actuated, settings, obs, obs_low, obs_high, info_row, log_state, record,
                     rope=None):
    """:func:`env_reset_one` of one env: ``state`` (2, W), ``ref`` (K + 1, .), ``obs`` (n_obs,) float32,
    ``info_row`` (info record,), ``log_state`` (K + 1, 1, .).  Returns the plant's status."""
    # env 0 of table 0 as int64, not literal 0s: the vector env's env_reset_one specialization, compiled once
    zero = np.int64(0)
    info = info_row.reshape((1, info_row.shape[0]))
    code = env_reset_one(
        zero, state.reshape((2, state.shape[1], 1)), ref.reshape((1, ref.shape[0], ref.shape[1])), zero, mass, actuated,
        settings, obs.reshape((1, obs.shape[0])), obs_low, obs_high, info, plant_constants(p), rope,
    )
    if record:
        _log_state_row(zero, zero, info, log_state, 9 if actuated else 6, False)
    return code


@njit(**ENV_JIT_OPTIONS)
def env_step_kernel(state, action, k, dist, ref, mass, p, actuated, settings, action_limit, obs_low, obs_high, obs,
                    info_row, max_load_error_before, log_state, log64, log32, record, rope=None):
    """:func:`env_step_one` of one env from its step ``k``.  Returns the code.

    ``state`` (2, W), ``action`` (dof,) float64, ``dist`` (2 n K + 1, dof),
    ``ref`` (K + 1, .), ``obs`` (n_obs,) float32, ``info_row`` (info record,),
    the logs (K + 1, 1, .), (K, 1, .).
    """
    dof = 9 if actuated else 6
    zero = np.int64(0)  # env 0 of tables 0, not literal 0s (as env_reset_kernel)
    info = info_row.reshape((1, info_row.shape[0]))
    code = env_step_one(
        zero, action.reshape((1, action.shape[0])), state.reshape((2, state.shape[1], 1)), k,
        dist.reshape((1, dist.shape[0], dist.shape[1])), zero, ref.reshape((1, ref.shape[0], ref.shape[1])), zero, mass,
        plant_constants(p), actuated, settings, action_limit, obs_low, obs_high, obs.reshape((1, obs.shape[0])),
        info, max_load_error_before, _working_dist(settings, dof), rope,
    )
    if record and code != INVALID_ACTION:  # an invalid action changed nothing
        _log_rows(zero, np.int64(k + 1), info, log_state, log64, log32, actuated, rope is not None, False)
    return code


# ------------------------------------------------------------------ the vector env
@njit(**ENV_JIT_OPTIONS)
def _thread_copy(a):
    """A copy of a small shared read-only array for one thread (typed like the single env's writable arrays)."""
    return a.copy()


@njit(**ENV_INLINE_OPTIONS)
def _copy_row(table, r, out):
    """Row ``r`` of a shared (R, n) table into a thread's own (n,) copy, element by element."""
    for j in range(out.shape[0]):
        out[j] = table[r, j]


@njit(**ENV_JIT_OPTIONS)
def vector_reset_kernel(mask, state, k, trial, ref, ref_index, mass, p, p_index, actuated, settings, obs_low,
                        obs_high, obs, info, record, log_state, rope=None):
    """Start the next trial of the envs with ``mask[i]``: :func:`env_reset_one` per env, trial + 1, k = 0.

    Env i's plant parameters are ``p[p_index[i]]`` ((R, n_params)).  Returns
    the number of envs whose initial state is not valid (0 for every
    reference :class:`~cpmmc_gym.envs.trial.TrialSetup` accepts).  Serial:
    it runs on ``reset`` and ``reset_envs`` only (the autoreset of ended envs
    is part of :func:`vector_step_kernel`), and a threaded loop (``prange``)
    cost several seconds of compilation per plant on a fresh clone.
    """
    n = state.shape[2]
    bad = 0
    p_c = p[0].copy()
    settings_c = settings.copy()  # as the step kernel's per-thread copy: the same env_reset_one specialization
    for i in range(n):
        if mask[i]:
            _copy_row(p, p_index[i], p_c)
            code = env_reset_one(i, state, ref, ref_index[i], mass[i], actuated, settings_c, obs, obs_low,
                                 obs_high, info, plant_constants(p_c), rope)
            if record:
                _log_state_row(i, np.int64(0), info, log_state, 9 if actuated else 6, True)
            bad += code != OK
            trial[i] += 1
            k[i] = 0
    store_fence()  # the streamed log rows, visible to the threads of the metrics kernel (streaming.py)
    return bad


@njit(parallel=True, **ENV_JIT_OPTIONS)
def vector_step_kernel(
    actions, state, k, trial, pending, dist, dist_index, ref, ref_index, mass, episode_steps, p, p_index, actuated,
    settings, action_limit, obs_low, obs_high, obs, info, rewards, terminated, truncated, slack, clipped, codes,
    record, log_state, log64, log32, block_scratch, motion_scratch, rope, obs_out, info_out,
):
    """One step of N envs with Gymnasium's NEXT_STEP autoreset: the whole vector env's step in one call.

    Env i with ``pending[i]`` (it ended on the previous step) starts its next
    trial (:func:`env_reset_one`; trial + 1, k = 0, reward 0, flags False)
    and ignores its action; every other env takes the step of
    :func:`env_step_one` with ``actions[i]`` from its step ``k[i]`` (the
    plant integrated for the whole chunk at once, :func:`_step_chunk`), is ``terminated`` on a nonzero
    code and ``truncated`` at ``episode_steps[i]``; ``pending`` then marks the
    envs that ended.  Per env ``i``: the disturbance table
    ``dist[dist_index[i]]``, the reference table ``ref[ref_index[i]]``, the
    payload mass ``mass[i]``, the plant parameters ``p[p_index[i]]`` (``p``
    (R, n_params): one row shared, or one per env with tasks).  ``info``'s
    running max load error is read and updated; ``rewards`` (N,), the flags
    (N,) bool, ``codes`` (N,) int64.  ``block_scratch`` (n_chunks, RK4_SCRATCH or, on the elastic
    plant, ELASTIC_SCRATCH) and ``motion_scratch`` (n_chunks, MOTION_SCRATCH): each chunk's block
    scratch of the chunk kernels, zeros when the env is made and kept from step to step (see
    :func:`cpmmc_gym.integrator.rk4_chunk`), so a step allocates no block.  ``obs_out`` and
    ``info_out``, when they have N rows (zero rows: none), receive a copy of each env's observation and
    info record as its chunk finishes, while the rows are still in that thread's cache: the vector env's
    ``copy=True`` outputs, which a copy after the call made in one thread from memory.

    Returns the number of envs that ended, or -1 (and nothing is changed)
    if an action is not finite.  Threads run over chunks of :data:`CHUNK`
    envs (:func:`_step_chunk`; a single chunk, N <= CHUNK, runs in the
    calling thread); each chunk makes its plant constants once (once per env
    when the envs' parameters differ).
    """
    dof = 9 if actuated else 6
    n = state.shape[2]
    n_bad = 0
    for i in range(n):  # serial: a few ns per env, and a second threaded loop costs compile time, not run time
        n_bad += not action_is_finite(actions, i, dof)
    if n_bad > 0:
        return -1
    n_chunks = (n + CHUNK - 1) // CHUNK
    if n_chunks == 1:  # one chunk (N <= CHUNK): in this thread, without the threads' launch (about 10 us)
        return _step_chunk(
            np.int64(0), n, actions, state, k, trial, pending, dist, dist_index, ref, ref_index, mass, episode_steps,
            p, p_index, actuated, settings, action_limit, obs_low, obs_high, obs, info, rewards, terminated,
            truncated, slack, clipped, codes, record, log_state, log64, log32, block_scratch, motion_scratch, rope,
            obs_out, info_out,
        )
    n_ended = 0
    for c in prange(n_chunks):
        # np.int64: prange's index is unsigned, and a second type would compile _step_chunk twice
        n_ended += _step_chunk(
            np.int64(c), n, actions, state, k, trial, pending, dist, dist_index, ref, ref_index, mass, episode_steps,
            p, p_index, actuated, settings, action_limit, obs_low, obs_high, obs, info, rewards, terminated,
            truncated, slack, clipped, codes, record, log_state, log64, log32, block_scratch, motion_scratch, rope,
            obs_out, info_out,
        )
    return n_ended


@njit(**ENV_NO_REFCOUNT_OPTIONS)
def _copy_out(c0, c1, obs, info, obs_out, info_out):
    """Rows c0 .. c1 - 1 of ``obs`` and ``info`` into ``obs_out`` and ``info_out``."""
    for i in range(c0, c1):
        for j in range(obs.shape[1]):
            obs_out[i, j] = obs[i, j]
        for j in range(info.shape[1]):
            info_out[i, j] = info[i, j]


@njit(**ENV_JIT_OPTIONS)
def _step_chunk(c, n, actions, state, k, trial, pending, dist, dist_index, ref, ref_index, mass, episode_steps, p,
                p_index, actuated, settings, action_limit, obs_low, obs_high, obs, info, rewards, terminated,
                truncated, slack, clipped, codes, record, log_state, log64, log32, block_scratch, motion_scratch,
                rope, obs_out, info_out):
    """Chunk ``c`` of :func:`vector_step_kernel`, envs c0 = c CHUNK .. c1 - 1 = min(n, c0 + CHUNK) - 1 (one
    thread's chunk).  Returns how many ended.

    Envs that ended on the previous step restart (:func:`_restart_chunk`).
    The others' states are gathered into structure-of-arrays form
    (:func:`_gather_chunk`).  The rigid plant integrates them together,
    vectorised over the chunk (:func:`cpmmc_gym.integrator.rk4_chunk`), and
    takes the load's motion at the step's start and end the same way
    (:func:`cpmmc_gym.integrator.load_motion_chunk`).  The elastic plant
    integrates them together in the same way
    (:func:`cpmmc_gym.elastic_batch.elastic_chunk`), then takes the tips at
    each env's final state (``load_motion_chunk``) for the report.  Then each
    env reports (:func:`_report_chunk`).  Each env's plant constants come
    from its row of ``p`` (once per chunk when the envs share one).  When
    ``info_out`` has rows, the chunk's observation and info rows are copied
    out (:func:`_copy_out`).

    This function makes the chunk's arrays; the three per-env loops are
    functions without reference counting (:data:`~layouts.ENV_NO_REFCOUNT_OPTIONS`).
    ``block_scratch[c]`` and ``motion_scratch[c]`` are the chunk's block
    scratches.  One function from the threaded loop down to the chunk
    kernels: numba optimises the code of every callee again in each library
    that links it, so each level of calls between them costs seconds of
    compilation.
    """
    c0 = c * CHUNK
    c1 = min(n, c0 + CHUNK)
    block = block_scratch[c]
    motion = motion_scratch[c]
    # the small shared arrays, copied per thread: typed like the single env's (one specialization)
    settings_c = _thread_copy(settings)
    limit_c = _thread_copy(action_limit)
    low_c = _thread_copy(obs_low)
    high_c = _thread_copy(obs_high)
    m = c1 - c0
    n_sub = int(settings_c[C_N_SUBSTEPS])
    rows = 2 * n_sub
    h = settings_c[C_DT] / n_sub
    shared = p.shape[0] == 1
    p_c = _thread_copy(p[0])
    _restart_chunk(c0, c1, state, k, trial, pending, ref, ref_index, mass, p, p_index, p_c, actuated, settings_c,
                   obs, low_c, high_c, info, rewards, terminated, truncated, slack, clipped, codes, rope)
    # --- the chunk's states as structure of arrays, integrated together (both plants)
    xs = np.zeros((9, m))
    vs = np.zeros((9, m))
    taus = np.zeros((9, m))
    ds = np.zeros((rows + 1, 9, m))
    ms = np.empty(m)
    kcs = np.empty((N_CONST, 1 if shared else m))  # one plant: one column, broadcast by the chunk kernels
    status = np.empty(m, dtype=np.int64)
    Ps = np.zeros((3, 1 if rope is None else m))  # the elastic plant's load position and velocity
    Pds = np.zeros((3, 1 if rope is None else m))
    _gather_chunk(c0, c1, actions, state, k, pending, dist, dist_index, mass, p, p_index, p_c, actuated,
                  limit_c, rows, xs, vs, taus, ds, ms, kcs, status, Ps, Pds, rope is not None)
    start = np.empty((N_MOTION, m if rope is None else 1))  # the rigid report's load motion at the step's start
    end = np.empty((N_MOTION, m))
    ropes = np.empty((N_ROPE_ROWS, 3, 1 if rope is None else m))  # the elastic plant's rope record
    # the chunk kernels get views ([:, :], numba's 'A' layout), as the models' batch steps pass them
    # (integrator.rk4_step_soa, elastic_batch.elastic_step_soa): one compiled variant of each serves both
    if rope is None:
        # the load's motion at the step's start and end, for the report: vectorised over the chunk as well
        load_motion_chunk(xs, vs, kcs, actuated, start, motion)
        rk4_chunk(xs[:, :], vs[:, :], taus[:, :], ds[:, :, :], ms, kcs, status, actuated, h, n_sub, block)
        load_motion_chunk(xs, vs, kcs, actuated, end, motion)
    else:
        elastic_chunk(xs[:, :], vs[:, :], Ps[:, :], Pds[:, :], taus[:, :], ds[:, :, :], ms, kcs, rope, status,
                      actuated, h, n_sub, ropes[:, :, :], block)
        for i in range(c0, c1):  # a failed step goes back to its start (elastic_restore): the tips there
            col = i - c0
            if status[col] > 0:
                for j in range(9 if actuated else 6):
                    xs[j, col] = state[0, j, i]
                    vs[j, col] = state[1, j, i]
        load_motion_chunk(xs, vs, kcs, actuated, end, motion)  # the tips and headings of the report
    n_ended = _report_chunk(c0, c1, actions, state, k, pending, dist, dist_index, ref, ref_index, mass,
                            episode_steps, p, p_index, p_c, actuated, settings_c, limit_c, low_c, high_c, obs, info,
                            rewards, terminated, truncated, slack, clipped, codes, rows, xs, vs, status, start, end, Ps,
                            Pds, ropes, rope)
    if record:
        _log_chunk(c0, c1, k, info, log_state, log64, log32, actuated, rope is not None)
    if info_out.shape[0] > 0:
        _copy_out(c0, c1, obs, info, obs_out, info_out)
    return n_ended


@njit(**ENV_NO_REFCOUNT_OPTIONS)
def _log_chunk(c0, c1, k, info, log_state, log64, log32, actuated, elastic):
    """The trial-log rows of envs c0 .. c1 - 1 from their info records, as streaming stores: the state row k
    (an env that restarted: k = 0) and, for an env that stepped (k >= 1), the step rows k - 1.

    After the chunk's reports, in a loop of their own, so that the streaming stores meet no load of a
    report (streaming.py).  Ends with the fence that makes them visible to the other threads.
    """
    for i in range(c0, c1):
        _log_rows(i, k[i], info, log_state, log64, log32, actuated, elastic, True)
    store_fence()


@njit(**ENV_NO_REFCOUNT_OPTIONS)
def _restart_chunk(c0, c1, state, k, trial, pending, ref, ref_index, mass, p, p_index, p_c, actuated, settings, obs,
                   obs_low, obs_high, info, rewards, terminated, truncated, slack, clipped, codes, rope):
    """The envs of c0 .. c1 - 1 that ended on the previous step start their next trial (:func:`env_reset_one`).

    ``p_c`` is the thread's copy of a parameter row (overwritten here when the envs' plants differ).
    """
    kc = plant_constants(p_c)
    for i in range(c0, c1):
        if pending[i]:
            if p.shape[0] != 1:
                _copy_row(p, p_index[i], p_c)
                kc = plant_constants(p_c)
            env_reset_one(i, state, ref, ref_index[i], mass[i], actuated, settings, obs, obs_low, obs_high, info,
                          kc, rope)
            trial[i] += 1
            k[i] = 0
            rewards[i] = 0.0
            codes[i] = OK
            terminated[i] = False
            truncated[i] = False
            slack[i] = False
            clipped[i] = False


@njit(**ENV_NO_REFCOUNT_OPTIONS)
def _gather_chunk(c0, c1, actions, state, k, pending, dist, dist_index, mass, p, p_index, p_c, actuated,
                  action_limit, rows, xs, vs, taus, ds, ms, kcs, status, Ps, Pds, elastic):
    """The chunk kernels' inputs of envs c0 .. c1 - 1: state, clipped action, disturbance rows, mass, constants.

    Column ``i - c0`` of the (9, m) ``xs``, ``vs``, ``taus``, the (rows + 1, 9, m) ``ds``, ``ms`` and, when the
    envs' plants differ, the (N_CONST, m) ``kcs`` (else its one column); the elastic plant's load into ``Ps``,
    ``Pds``.  ``status`` is -1 (not stepped: carried unchanged) for an env that restarted, else 0.
    """
    dof = 9 if actuated else 6
    shared = p.shape[0] == 1
    if shared:
        fill_constants(p_c, kcs, np.int64(0))  # int64: fill_constants' one specialization
    for i in range(c0, c1):
        col = i - c0
        status[col] = -1
        if pending[i]:
            continue
        tau, _ = apply_action(actions, i, action_limit, actuated)
        # unsigned indices: numba wraps negative signed indices around, a select per access
        ui = np.uint64(i)
        uc = np.uint64(col)
        t_d = np.uint64(dist_index[i])
        row0 = rows * k[i]
        store_column(taus, uc, tau, actuated)
        for j in range(dof):
            uj = np.uint64(j)
            xs[uj, uc] = state[np.uint64(0), uj, ui]
            vs[uj, uc] = state[np.uint64(1), uj, ui]
            for s_ in range(rows + 1):
                ds[np.uint64(s_), uj, uc] = dist[t_d, np.uint64(row0 + s_), uj]
        if elastic:
            for c in range(3):
                uj = np.uint64(dof + c)
                Ps[np.uint64(c), uc] = state[np.uint64(0), uj, ui]
                Pds[np.uint64(c), uc] = state[np.uint64(1), uj, ui]
        ms[uc] = mass[ui]
        if not shared:
            _copy_row(p, p_index[i], p_c)
            fill_constants(p_c, kcs, col)
        status[col] = OK


@njit(**ENV_NO_REFCOUNT_OPTIONS)
def _report_chunk(c0, c1, actions, state, k, pending, dist, dist_index, ref, ref_index, mass, episode_steps, p,
                  p_index, p_c, actuated, settings, action_limit, obs_low, obs_high, obs, info, rewards, terminated,
                  truncated, slack, clipped, codes, rows, xs, vs, status, start, end, Ps, Pds, ropes, rope):
    """Each env of c0 .. c1 - 1 reports its step (:func:`env_report_one`) from the chunk kernels' results.

    Rigid: :func:`plant.rigid_report` from the integrated state (``xs``,
    ``vs``, ``status``) and the load's motion at the step's start and end
    (``start``, ``end``).  Elastic: :func:`plant.elastic_restore` and
    :func:`plant.elastic_report` from the integrated state, the load (``Ps``,
    ``Pds``) and the rope record (``ropes``), with the tips of ``end``.  Then
    k + 1, the reward, the flags and ``pending`` for the envs that ended;
    an env that restarted this step only clears its ``pending``.  Returns
    how many ended.
    """
    dof = 9 if actuated else 6
    n_sub = rows // 2
    i_max_err = info_offsets(dof)[3] + I_EPISODE_MAX_LOAD_ERROR
    o_sc = info_offsets(dof)[1] + 3 * dof + 6
    shared = p.shape[0] == 1
    if rope is not None:  # the elastic report's constants (numba prunes this branch on the rigid plant)
        kc = plant_constants(p_c)
        e_c = rope_constants(rope)
    n_ended = 0
    for i in range(c0, c1):
        if pending[i]:
            pending[i] = False
            continue
        ki = k[i]
        col = i - c0
        x = _state_column(state, 0, i, actuated)
        v = _state_column(state, 1, i, actuated)
        tau, clip = apply_action(actions, i, action_limit, actuated)
        if rope is None:
            res = rigid_report(x, v, tau, dist, dist_index[i], rows * ki, n_sub, _column9(xs, col),
                               _column9(vs, col), status[col], _motion_column(start, col),
                               _motion_column(end, col), actuated)
        else:
            if not shared:
                _copy_row(p, p_index[i], p_c)
                kc = plant_constants(p_c)
            step = (
                _column9(xs, col), _column9(vs, col), (Ps[0, col], Ps[1, col], Ps[2, col]),
                (Pds[0, col], Pds[1, col], Pds[2, col]), status[col],
                (ropes[ROPE_TENSION, 0, col], ropes[ROPE_TENSION, 1, col], ropes[ROPE_TENSION, 2, col]),
                (ropes[ROPE_STRETCH, 0, col], ropes[ROPE_STRETCH, 1, col], ropes[ROPE_STRETCH, 2, col]),
                (ropes[ROPE_PEAK_TENSION, 0, col], ropes[ROPE_PEAK_TENSION, 1, col],
                 ropes[ROPE_PEAK_TENSION, 2, col]),
                (ropes[ROPE_SNAPS, 0, col], ropes[ROPE_SNAPS, 1, col], ropes[ROPE_SNAPS, 2, col]),
            )
            restored = elastic_restore(x, v, _load_column(state, 0, i, dof), _load_column(state, 1, i, dof), step,
                                       mass[i], kc, e_c, actuated)
            motion = _motion_column(end, col)
            res = elastic_report(dist_sample(dist, dist_index[i], rows * ki, actuated), restored, motion[2],
                                 motion[3])
        code = env_report_one(i, res, v, tau, clip, state, ki, ref, ref_index[i], mass[i], actuated, settings,
                              action_limit, obs_low, obs_high, obs, info, info[i, i_max_err], rope is not None)
        k[i] = ki + 1
        rewards[i] = info[i, o_sc + S_REWARD]
        codes[i] = code
        term = code != OK
        trunc = (not term) & (ki + 1 >= episode_steps[i])
        terminated[i] = term
        truncated[i] = trunc
        slack[i] = info[i, o_sc + S_SLACK] > 0.0
        clipped[i] = info[i, o_sc + S_CLIPPED] > 0.0
        pending[i] = term | trunc
        n_ended += term | trunc
    return n_ended


@njit(**ENV_INLINE_OPTIONS)
def _motion_column(a, col):
    """Column ``col`` of a (N_MOTION, C) :func:`~cpmmc_gym.integrator.load_motion_chunk` result, as
    :func:`~cpmmc_gym.closed_form.load_motion` returns it: (P, P_dot, tips, headings, status)."""
    return (
        (a[0, col], a[1, col], a[2, col]), (a[3, col], a[4, col], a[5, col]),
        (a[6, col], a[7, col], a[8, col], a[9, col], a[10, col], a[11, col], a[12, col], a[13, col], a[14, col]),
        (a[15, col], a[16, col], a[17, col], a[18, col], a[19, col], a[20, col]),
        int(a[21, col]),
    )


@njit(**ENV_INLINE_OPTIONS)
def _column9(a, col):
    """9-tuple of column ``col`` of a (9, C) array."""
    return (a[0, col], a[1, col], a[2, col], a[3, col], a[4, col], a[5, col], a[6, col], a[7, col], a[8, col])


__all__ = ["CHUNK", "env_reset_kernel", "env_step_kernel", "env_reset_one", "env_step_one",
           "info_offsets", "vector_reset_kernel", "vector_step_kernel"]
