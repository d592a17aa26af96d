"""One env transition as a numba kernel, shared by the single and the vector env.

:func:`transition_kernel` composes the two halves of a step: the action
(:func:`task.apply_action_kernel`: clipping, zero-order hold), the **plant**
(:func:`plant.rigid_plant_step_kernel`: state, generalized force,
disturbance -> next state, validity, tensions, lateral forces, powers) and
the **task** (:func:`task.task_step_kernel`: observation against the
reference, termination, reward).  The single env calls it on one state, the
vector env :func:`transition_batch` on all of them: one implementation.

Data layout (all float64 unless said otherwise; ``d`` = dof; the columns are
named in :mod:`cpmmc_gym.envs.layouts`):

* ``state`` (2, d): row 0 is q, row 1 is q_dot; updated in place.
* ``ref`` (K + 1, :func:`~layouts.reference_layout`): one row per control
  instant t_k (q_d, q_d_dot, P_d, P_d_dot, phase t/T).
* ``dist`` (2 n K + 1, d): the trial's disturbance at every RK4 stage time
  (:func:`cpmmc_gym.disturbances.sample_on_grid`); step k reads rows
  2 n k .. 2 n (k + 1).
* ``settings`` (:data:`~layouts.N_SETTINGS`,): the ``C_*`` slots.
* ``rec_state`` (:func:`~layouts.state_record_layout`): receives the state
  record after the step; a row of the trial log.
* ``rec_step`` (:func:`~layouts.step_record_layout`): receives what happened
  during the step (applied tau, disturbance, tensions, lateral forces,
  powers and the ``S_*`` scalars); a row of the trial log.
* ``obs`` (:func:`~layouts.observation_size`,) float32: receives the observation.
* ``scratch``: :func:`make_scratch` (no allocation per call).
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from .._jit import JIT_OPTIONS
from ..status import INVALID_ACTION
from .layouts import C_DT, C_N_SUBSTEPS, observation_size, step_record_views
from .plant import PLANT_SCRATCH_ROWS, rigid_load_state_kernel, rigid_plant_step_kernel
from .task import apply_action_kernel, observation_kernel, task_step_kernel

#: scratch rows of one transition: the plant's, then the load (P, P_dot) and the float64 observation
SCRATCH_ROWS = PLANT_SCRATCH_ROWS + 3


def make_scratch(dof: int) -> np.ndarray:
    """Scratch array of one :func:`transition_kernel` call (reusable, never shared between threads)."""
    return np.empty((SCRATCH_ROWS, max(9, 2 * dof, observation_size(dof))))


@njit(**JIT_OPTIONS)
def observe_kernel(state, p, actuated, ref_row, obs, load, scratch):
    """Float64 observation of a plant state without stepping (the reset state).

    ``load`` (2, 3) receives the load's position and velocity.  Returns the
    plant's status code (the observation is filled only if it is 0).
    """
    st = rigid_load_state_kernel(state, p, actuated, scratch, load)
    if st == 0:
        observation_kernel(state[0], state[1], ref_row, load[0], load[1], obs)
    return st


@njit(**JIT_OPTIONS)
def transition_kernel(
    state, tau_in, k, dist, ref, mass, p, actuated, settings,
    action_limit, obs_low, obs_high, scratch, obs, rec_state, rec_step,
):
    """Advance one state by control step k -> k + 1 and report on it.  Returns the code.

    ``tau_in`` (dof,) is the raw action (float32 or float64): it is clipped
    to ``action_limit`` and held over the step (zero-order hold).  A
    non-finite action returns :data:`~cpmmc_gym.status.INVALID_ACTION` and
    changes nothing.  The observation and the tracking error are taken at
    the step's end, against the reference row k + 1.  If the step leaves the
    model's validity (codes 1-6) the plant restores the state to the start of
    the step, the last valid one, and everything returned describes that
    state, so that nothing returned is NaN.
    """
    dof = state.shape[1]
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
    code = rigid_plant_step_kernel(
        state, tau, d_k, mass, p, actuated, settings[C_DT], n_sub, plant_scratch, load, rec_state, rec_step
    )
    return task_step_kernel(
        code, clipped, state, load, ref[k + 1], settings, action_limit, obs_low, obs_high, obs64, obs, rec_step
    )


@njit(cache=True, nogil=True, parallel=True, error_model="numpy")
def transition_batch(
    state, tau, k, active, dist, dist_index, ref, mass, p, actuated, settings,
    action_limit, obs_low, obs_high, obs, rec_state, rec_step, codes, record, log_state, log_step, n_chunks,
):
    """:func:`transition_kernel` over a batch, threaded over ``n_chunks`` contiguous chunks of states.

    Leading axis N on ``state`` (N, 2, dof), ``tau`` (N, dof), ``k`` (N,),
    ``mass`` (N,), ``obs``, ``rec_state``, ``rec_step`` and ``codes`` (N,).
    ``dist`` (T, rows, dof) holds T disturbance tables, env i uses
    ``dist[dist_index[i]]``; ``ref`` is shared.  Envs with ``active[i]``
    False are skipped (their outputs are left untouched, ``codes[i]`` = 0).
    With ``record``, env i's records of a valid action are also written to its
    trial log: ``log_state[i, k[i] + 1]`` (N, K + 1, .) and
    ``log_step[i, k[i]]`` (N, K, .).  Each chunk allocates one scratch array.
    """
    n = state.shape[0]
    nobs = obs.shape[1]
    n_chunks = max(1, min(n, n_chunks))
    for c in prange(n_chunks):
        scratch = np.empty((SCRATCH_ROWS, max(9, 2 * state.shape[2], nobs)))
        for i in range(c * n // n_chunks, (c + 1) * n // n_chunks):
            if active[i]:
                code = transition_kernel(
                    state[i], tau[i], k[i], dist[dist_index[i]], ref, mass[i], p, actuated, settings,
                    action_limit, obs_low, obs_high, scratch, obs[i], rec_state[i], rec_step[i],
                )
                codes[i] = code
                if record and code >= 0:
                    log_state[i, k[i] + 1] = rec_state[i]
                    log_step[i, k[i]] = rec_step[i]
            else:
                codes[i] = 0
