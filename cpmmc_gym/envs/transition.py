"""One env transition as numba kernels, shared by the single and the vector env.

:func:`transition_kernel` composes the two halves of a step: the action
(:func:`task.apply_action_kernel`: clipping, zero-order hold), the **plant**
(:func:`plant.plant_step_kernel`: state, generalized force,
disturbance -> next state, validity, tensions, lateral forces, powers) and
the **task** (:func:`task.task_step_kernel`: observation against the
reference, termination, reward).  :func:`env_step_kernel` adds what an env
reports of the step (its info record and its trial-log rows) and
:func:`env_reset_kernel` starts a trial.  The single env calls these two on
its one state; the vector env calls :func:`vector_step_kernel` (and
:func:`vector_reset_kernel`), which runs the same two per state over all N
envs in threaded chunks: one implementation.

Data layout (float64 unless said otherwise; ``d`` = dof; the columns are
named in :mod:`cpmmc_gym.envs.layouts`):

* ``state`` (2, W): row 0 is q, row 1 is q_dot; updated in place; W = d on
  the rigid plant, d + 3 on the elastic plant, whose rows continue with P
  and P_dot (:func:`~layouts.plant_state_width`).  The vector env holds its
  states as structure of arrays, (2, W, N), states along the contiguous axis,
  the layout of the batched RK4 kernels.
* ``rope``: which plant (the last, optional argument of every kernel): None
  for the rigid plant (the default), the rope vector
  (:meth:`~cpmmc_gym.CPMMCParams.rope_vector`) for the elastic one; numba
  compiles each plant's kernels separately (:mod:`cpmmc_gym.envs.plant`).
* ``ref`` (K + 1, :func:`~layouts.reference_layout`): one row per control
  instant t_k (q_d, q_d_dot, q_d_ddot, P_d, P_d_dot, phase t/T).  The vector
  env holds R tables (R, K + 1, .), env i reads ``ref[ref_index[i]]``.
* ``dist`` (2 n K + 1, d): the trial's disturbance at every RK4 stage time
  (:func:`cpmmc_gym.disturbances.sample_on_grid`); step k reads rows
  2 n k .. 2 n (k + 1).  The vector env holds T tables (T, ., d), env i
  reads ``dist[dist_index[i]]``.
* ``settings`` (:data:`~layouts.N_SETTINGS`,): the ``C_*`` slots.
* ``info_row`` (:func:`~layouts.info_record_layout`): receives the state
  record, the step record, the desired state at the new k and the
  ``I_*`` extras; every float entry of the env's ``info`` is a view of it.
* ``log_state`` (K + 1, state record), ``log64`` (K, :func:`~layouts.log_step64_layout`),
  ``log32`` (K, :func:`~layouts.log_step32_layout`, float32): the trial log,
  written row k + 1 (state) and row k (step) when ``record``.
* ``obs`` (:func:`~layouts.observation_size`,) float32: receives the observation.
* ``scratch``: :func:`make_scratch` (no allocation per call).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from ..status import INVALID_ACTION, OK
from .layouts import (
    C_DT, C_MIN_TENSION, C_N_SUBSTEPS, ENV_JIT_OPTIONS, I_EPISODE_MAX_LOAD_ERROR, I_PAYLOAD_MASS, N_INFO_EXTRAS,
    I_TENSION_MARGIN, I_T, S_CLIPPED, S_LOAD_ERROR, S_MIN_TENSION, S_REWARD, S_SLACK, info_record_views, info_record_widths,
    observation_size,
    reference_views, rope_record_views, state_record_views, step_record_views,
)
from .plant import PLANT_SCRATCH_ROWS, initial_state_kernel, load_state_kernel, plant_step_kernel
from .task import apply_action_kernel, observation_kernel, task_step_kernel

#: scratch rows of one transition: the plant's, then the load (P, P_dot), the float64 observation and a state
SCRATCH_ROWS = PLANT_SCRATCH_ROWS + 5

#: states per chunk of :func:`vector_step_kernel`: one thread's unit of work (the batched RK4 kernels' chunk)
CHUNK = 32


def make_scratch(dof: int) -> np.ndarray:
    """Scratch array of one :func:`transition_kernel` call (reusable, never shared between threads)."""
    return np.empty((SCRATCH_ROWS, max(9, 2 * dof, observation_size(dof))))


@njit(**ENV_JIT_OPTIONS)
def observe_kernel(state, p, actuated, ref_row, obs, load, scratch, rope=None):
    """Float64 observation of a plant state without stepping (the reset state).

    ``load`` (2, 3) receives the load's position and velocity.  Returns the
    plant's status code (the observation is filled only if it is 0).
    """
    dof = 9 if actuated else 6
    st = load_state_kernel(state, p, actuated, scratch, load, rope)
    if st == 0:
        observation_kernel(state[0, 0:dof], state[1, 0:dof], ref_row, load[0], load[1], obs)
    return st


@njit(**ENV_JIT_OPTIONS)
def transition_kernel(
    state, tau_in, k, dist, ref, mass, p, actuated, settings,
    action_limit, obs_low, obs_high, scratch, obs, rec_state, rec_step, rope=None, rec_rope=None,
):
    """Advance one state by control step k -> k + 1 and report on it.  Returns the code.

    ``rope`` None is the rigid plant, a rope vector the elastic one, which
    also fills the rope record ``rec_rope`` (:data:`~layouts.ROPE_RECORD_FIELDS`).

    ``tau_in`` (dof,) is the raw action (float32 or float64): it is clipped
    to ``action_limit`` and held over the step (zero-order hold).  A
    non-finite action returns :data:`~cpmmc_gym.status.INVALID_ACTION` and
    changes nothing.  The observation and the tracking error are taken at
    the step's end, against the reference row k + 1.  If the step leaves the
    model's validity (codes 1-6) the plant restores the state to the start of
    the step, the last valid one, and everything returned describes that
    state, so that nothing returned is NaN.
    """
    dof = action_limit.shape[0]
    tau = step_record_views(rec_step, dof)[0]
    valid, clipped = apply_action_kernel(tau_in, action_limit, tau)
    if not valid:
        return INVALID_ACTION
    n_sub = int(settings[C_N_SUBSTEPS])
    rows = 2 * n_sub
    d_k = dist[rows * k : rows * (k + 1) + 1]
    plant_scratch = scratch[0:PLANT_SCRATCH_ROWS]
    load = scratch[PLANT_SCRATCH_ROWS : PLANT_SCRATCH_ROWS + 2, 0:3]
    obs64 = scratch[PLANT_SCRATCH_ROWS + 2, 0 : obs.shape[0]]
    code = plant_step_kernel(
        state, tau, d_k, mass, p, actuated, settings[C_DT], n_sub, plant_scratch, load, rec_state, rec_step, rope,
        rec_rope,
    )
    return task_step_kernel(
        code, clipped, state, load, ref[k + 1], settings, action_limit, obs_low, obs_high, obs64, obs, rec_step
    )


@njit(**ENV_JIT_OPTIONS)
def _desired_at(ref_row, desired, dof):
    """Copy q_d, q_d_dot, q_d_ddot and P_d of a reference row into the info record's desired fields."""
    r_q, r_qdot, r_qddot, r_P, _, _, _ = reference_views(ref_row, dof)
    for j in range(dof):
        desired[j] = r_q[j]
        desired[dof + j] = r_qdot[j]
        desired[2 * dof + j] = r_qddot[j]
    for c in range(3):
        desired[3 * dof + c] = r_P[c]


@njit(**ENV_JIT_OPTIONS)
def env_reset_kernel(state, ref, mass, p, actuated, settings, scratch, obs, info_row, log_state, log_index, record,
                     rope=None):
    """Start a trial: q(0) = q_d(0), q_dot(0) = q_d_dot(0) from row 0 of ``ref``.  Returns the plant's status.

    (The elastic plant, ``rope`` not None, starts at rest on its ropes:
    :func:`plant.elastic_initial_state_kernel`.)

    Fills the float32 observation ``obs``, the info record (no forces: the
    step record is 0 but for the load error |P_d(0) - P(0)|; t = 0, the
    episode's max load error 0) and, with ``record``, row 0 of the trial
    log ``log_state[log_index]`` ((n, K + 1, .); the single env's n is 1).
    """
    dof = 9 if actuated else 6
    rs, rp, desired, extras, ropes = info_record_views(info_row, dof)
    initial_state_kernel(ref[0], mass, actuated, state, rope)
    load = scratch[PLANT_SCRATCH_ROWS : PLANT_SCRATCH_ROWS + 2, 0:3]
    obs64 = scratch[PLANT_SCRATCH_ROWS + 2, 0 : obs.shape[0]]
    code = load_state_kernel(state, p, actuated, scratch[0:PLANT_SCRATCH_ROWS], load, rope)
    err = observation_kernel(state[0, 0:dof], state[1, 0:dof], ref[0], load[0], load[1], obs64)
    for j in range(obs.shape[0]):
        obs[j] = obs64[j]
    rs_q, rs_qdot, rs_P = state_record_views(rs, dof)
    for j in range(dof):
        rs_q[j] = state[0, j]
        rs_qdot[j] = state[1, j]
    for c in range(3):
        rs_P[c] = load[0, c]
    for j in range(rp.shape[0]):
        rp[j] = 0.0
    for j in range(ropes.shape[0]):
        ropes[j] = 0.0
    sc = step_record_views(rp, dof)[5]
    sc[S_LOAD_ERROR] = err
    _desired_at(ref[0], desired, dof)
    extras[I_T] = 0.0
    extras[I_PAYLOAD_MASS] = mass
    extras[I_EPISODE_MAX_LOAD_ERROR] = 0.0
    extras[I_TENSION_MARGIN] = -settings[C_MIN_TENSION]
    if record:
        for j in range(rs.shape[0]):
            log_state[log_index, 0, j] = rs[j]
    return code


@njit(**ENV_JIT_OPTIONS)
def env_step_kernel(
    state, action, k, table_k, dist, ref, mass, p, actuated, settings, action_limit, obs_low, obs_high, scratch,
    obs, info_row, max_load_error_before, log_state, log64, log32, log_index, record, rope=None,
):
    """:func:`transition_kernel` of step k plus what the env reports of it.  Returns the code.

    On the elastic plant (``rope`` not None) the log's step rows also take
    the rope record (:func:`~layouts.log_step64_layout` ``(dof, "elastic")``).

    ``table_k`` is the row of step k in ``dist`` and ``ref``: k for whole
    trial tables (the single env), 0 for tables cut to the step (the vector
    env copies the step's rows next to each thread).  Fills ``info_row``
    (state record, step record, the desired state at k + 1, t_{k+1}, the
    payload mass, the episode's running max load error from
    ``max_load_error_before``, the tension margin) and, with ``record``, the
    trial log's rows of env ``log_index``: state k + 1, step k.  A
    non-finite action returns :data:`~cpmmc_gym.status.INVALID_ACTION` and
    changes nothing but the applied-tau field of the info record.
    """
    dof = action_limit.shape[0]
    rs, rp, desired, extras, ropes = info_record_views(info_row, dof)
    code = transition_kernel(
        state, action, table_k, dist, ref, mass, p, actuated, settings, action_limit, obs_low, obs_high, scratch,
        obs, rs, rp, rope, ropes,
    )
    if code == INVALID_ACTION:
        return code
    kk = k + 1
    tau, d0, tension, lateral, power, sc = step_record_views(rp, dof)
    _desired_at(ref[table_k + 1], desired, dof)
    err = sc[S_LOAD_ERROR]
    extras[I_T] = kk * settings[C_DT]
    extras[I_PAYLOAD_MASS] = mass
    extras[I_EPISODE_MAX_LOAD_ERROR] = max(max_load_error_before, err) if math.isfinite(err) else max_load_error_before
    extras[I_TENSION_MARGIN] = sc[S_MIN_TENSION] - settings[C_MIN_TENSION]
    if record:
        i = log_index
        for j in range(rs.shape[0]):
            log_state[i, kk, j] = rs[j]
        for j in range(dof):
            log64[i, k, j] = tau[j]
            log64[i, k, dof + j] = d0[j]
            log64[i, k, 2 * dof + 3 + j] = power[j]
        for c in range(3):
            log64[i, k, 2 * dof + c] = tension[c]
            log32[i, k, c] = lateral[c]
        log64[i, k, 3 * dof + 3] = sc[S_REWARD]
        log32[i, k, 3] = sc[S_SLACK]
        if rope is not None:
            r_stretch, r_peak, r_snaps = rope_record_views(ropes, dof)
            for c in range(3):
                log64[i, k, 3 * dof + 4 + c] = r_stretch[c]
                log64[i, k, 3 * dof + 7 + c] = r_peak[c]
                log32[i, k, 4 + c] = r_snaps[c]
    return code


@njit(**ENV_JIT_OPTIONS)
def _thread_copy(a):
    """A copy of a small shared read-only array for one thread (its views then touch no shared refcount)."""
    return a.copy()


@njit(**ENV_JIT_OPTIONS)
def _copy_row(table, r, out):
    """Row ``r`` of a shared (R, n) table into a thread's own (n,) copy, element by element."""
    for j in range(out.shape[0]):
        out[j] = table[r, j]


@njit(**ENV_JIT_OPTIONS)
def _write_back(i, x, obs_i, row, state, obs, info):
    """Env i's results, computed in its thread's working copies, written to the shared outputs element by element."""
    for j in range(x.shape[1]):
        state[0, j, i] = x[0, j]
        state[1, j, i] = x[1, j]
    for j in range(obs_i.shape[0]):
        obs[i, j] = obs_i[j]
    for j in range(row.shape[0]):
        info[i, j] = row[j]


@njit(parallel=True, **ENV_JIT_OPTIONS)
def vector_reset_kernel(mask, state, k, trial, ref, ref_index, mass, p, p_index, actuated, settings, obs, info, record,
                        log_state, rope=None):
    """Start the next trial of the envs with ``mask[i]``: :func:`env_reset_kernel` per env, trial + 1, k = 0.

    ``state`` (2, W, N) structure of arrays; ``obs`` (N, n_obs) float32,
    ``info`` (N, info record), ``log_state`` (N, K + 1, .); env i's plant
    parameters are ``p[p_index[i]]`` ((R, n_params)).  Returns the
    number of envs whose initial state is not valid (0 for every reference
    :class:`~cpmmc_gym.envs.trial.TrialSetup` accepts).
    """
    dof = 9 if actuated else 6
    w_state = state.shape[1]
    n = state.shape[2]
    n_obs = obs.shape[1]
    w_info = info.shape[1]
    n_chunks = (n + CHUNK - 1) // CHUNK
    bad = 0
    for c in prange(n_chunks):
        scratch = np.empty((SCRATCH_ROWS, max(9, 2 * dof, n_obs)))
        x = np.empty((2, w_state))
        ref_rows = np.empty((1, ref.shape[2]))
        obs_i = np.empty(n_obs, dtype=np.float32)
        row = np.empty(w_info)
        p_c = _thread_copy(p[0])
        settings_c = _thread_copy(settings)
        for i in range(c * CHUNK, min(n, (c + 1) * CHUNK)):
            if mask[i]:
                _copy_row(p, p_index[i], p_c)
                r = ref_index[i]
                for j in range(ref.shape[2]):
                    ref_rows[0, j] = ref[r, 0, j]
                code = env_reset_kernel(x, ref_rows, mass[i], p_c, actuated, settings_c, scratch, obs_i, row,
                                        log_state, i, record, rope)
                bad += code != OK
                _write_back(i, x, obs_i, row, state, obs, info)
                trial[i] += 1
                k[i] = 0
    return bad


@njit(parallel=True, **ENV_JIT_OPTIONS)
def vector_step_kernel(
    actions, state, k, trial, pending, dist, dist_index, ref, ref_index, mass, episode_steps, p, p_index, actuated,
    settings, action_limit, obs_low, obs_high, obs, info, rewards, terminated, truncated, slack, clipped, codes,
    record, log_state, log64, log32, rope=None,
):
    """One step of N envs with Gymnasium's NEXT_STEP autoreset: the whole vector env's step in one call.

    Env i with ``pending[i]`` (it ended on the previous step) starts its next
    trial (:func:`env_reset_kernel`; trial + 1, k = 0, reward 0, flags False)
    and ignores its action; every other env takes :func:`env_step_kernel`
    with ``actions[i]`` from its step ``k[i]``, is ``terminated`` on a nonzero
    code and ``truncated`` at ``episode_steps[i]``; ``pending`` then marks the
    envs that ended.  Per env ``i``: the disturbance table
    ``dist[dist_index[i]]``, the reference table ``ref[ref_index[i]]``, the
    payload mass ``mass[i]``, the plant parameters ``p[p_index[i]]`` (``p`` (R, n_params): one row shared, or
    one per env with tasks).  ``state`` is (2, W, N), structure of arrays;
    ``obs`` (N, n_obs) float32, ``info`` (N, info record) (its running max
    load error is read and updated), ``rewards`` (N,), the flags (N,) bool,
    ``codes`` (N,) int64; the logs (N, K + 1, .), (N, K, .).

    Returns the number of envs that ended, or -1 (and nothing is changed)
    if an action is not finite.  Threads run over chunks of :data:`CHUNK`
    envs.  Each chunk allocates its working arrays once and copies into them
    what a step reads of the shared tables (the step's disturbance and
    reference rows, the parameters and settings), then writes its results
    back element by element: no view of a shared array is taken per env, so
    the threads never contend for one array's reference count.
    """
    dof = action_limit.shape[0]
    w_state = state.shape[1]
    n = state.shape[2]
    n_obs = obs.shape[1]
    w_info = info.shape[1]
    w_ref = ref.shape[2]
    n_bad = 0
    for i in prange(n):
        for j in range(dof):
            n_bad += not math.isfinite(actions[i, j])
    if n_bad > 0:
        return -1
    rows = 2 * int(settings[C_N_SUBSTEPS])
    iw = info_record_widths(dof)
    i_max_err = iw[0] + iw[1] + iw[2] + I_EPISODE_MAX_LOAD_ERROR  # the running max load error of the info record
    n_chunks = (n + CHUNK - 1) // CHUNK
    n_ended = 0
    for c in prange(n_chunks):
        scratch = np.empty((SCRATCH_ROWS, max(9, 2 * dof, n_obs)))
        x = np.empty((2, w_state))
        a = np.empty(dof)
        d_k = np.empty((rows + 1, dof))
        ref_rows = np.empty((2, w_ref))
        obs_i = np.empty(n_obs, dtype=np.float32)
        row = np.empty(w_info)
        # a typed int64 zero, not the literal 0: a literal would compile a second specialization of the whole
        # env step tree (the single env passes a runtime k)
        first_row = np.int64(0)
        p_c = _thread_copy(p[0])
        settings_c = _thread_copy(settings)
        limit_c = _thread_copy(action_limit)
        low_c = _thread_copy(obs_low)
        high_c = _thread_copy(obs_high)
        ended_here = 0
        for i in range(c * CHUNK, min(n, (c + 1) * CHUNK)):
            r = ref_index[i]
            if p.shape[0] > 1:
                _copy_row(p, p_index[i], p_c)
            if pending[i]:
                for j in range(w_ref):
                    ref_rows[0, j] = ref[r, 0, j]
                env_reset_kernel(x, ref_rows, mass[i], p_c, actuated, settings_c, scratch, obs_i, row, log_state, i,
                                 record, rope)
                trial[i] += 1
                k[i] = 0
                rewards[i] = 0.0
                codes[i] = OK
                terminated[i] = False
                truncated[i] = False
                slack[i] = False
                clipped[i] = False
                pending[i] = False
            else:
                ki = k[i]
                t = dist_index[i]
                for j in range(w_state):
                    x[0, j] = state[0, j, i]
                    x[1, j] = state[1, j, i]
                for j in range(dof):
                    a[j] = actions[i, j]
                for s_ in range(rows + 1):
                    for j in range(dof):
                        d_k[s_, j] = dist[t, rows * ki + s_, j]
                for j in range(w_ref):
                    ref_rows[0, j] = ref[r, ki, j]
                    ref_rows[1, j] = ref[r, ki + 1, j]
                code = env_step_kernel(
                    x, a, ki, first_row, d_k, ref_rows, mass[i], p_c, actuated, settings_c, limit_c, low_c, high_c,
                    scratch, obs_i, row, info[i, i_max_err], log_state,
                    log64, log32, i, record, rope,
                )
                k[i] = ki + 1
                sc = step_record_views(info_record_views(row, dof)[1], dof)[5]  # views of the chunk's own row
                rewards[i] = sc[S_REWARD]
                codes[i] = code
                term = code != OK
                trunc = (not term) & (ki + 1 >= episode_steps[i])
                terminated[i] = term
                truncated[i] = trunc
                slack[i] = sc[S_SLACK] > 0.0
                clipped[i] = sc[S_CLIPPED] > 0.0
                pending[i] = term | trunc
                ended_here += term | trunc
            _write_back(i, x, obs_i, row, state, obs, info)
        n_ended += ended_here
    return n_ended
