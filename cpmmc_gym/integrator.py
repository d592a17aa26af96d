"""Fixed-step integration of the CPMMC dynamics (classical RK4 with sub-steps).

Choice (the paper integrates in MATLAB and does not say how): classical
fourth-order Runge-Kutta on x = (q, q_dot), the control tau held constant over
a control step (zero-order hold, what a digital controller applies), the step
split into ``n_substeps`` equal RK4 steps.  The disturbance is *sampled*, not
held: the caller passes its values at every RK4 stage time, i.e. at the
2 * n_substeps + 1 half-sub-step instants of the control step, so a
disturbance of 20 rad/s (eq. 98) is integrated to fourth order as well.
RK4 is explicit and cheap (four dynamics evaluations per sub-step).  The
plant is not stiff (no springs; the fastest content is the 20 rad/s
disturbance and the closed loop), so the env's default is one RK4 step per
10 ms control step: over a 4 s trial it stays within nanometres of a run with
16 sub-steps (``tests/test_env_accuracy.py``).

The accelerations are the closed form of :mod:`cpmmc_gym.closed_form`; every
kernel here runs the one per-state step :func:`cpmmc_gym.closed_form.rk4_substep`:

* :func:`rk4_step_kernel`, one state on (dof,) arrays (the single env, the
  controllers, :meth:`CPMMCModel.step` on one state);
* :func:`rk4_step_soa`, a batch in structure-of-arrays layout ((dof, N)
  arrays, states along the contiguous axis), threads over chunks of states
  (the vector env, :meth:`CPMMCModel.step` on a batch).

Status codes: those of :mod:`cpmmc_gym.kinematics` plus
:data:`SINGULAR_MASS_MATRIX`; a state that fails keeps the last valid
sub-step's state and the first failure's code.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from ._jit import FAST_JIT_OPTIONS
from .closed_form import SINGULAR_MASS_MATRIX  # noqa: F401  (re-exported status code)
from .closed_form import (
    SOA_CHUNK,
    ZERO9,
    load_column,
    load_state,
    plant_constants,
    rk4_substep,
    store_column,
    store_state,
)
from .kinematics import NON_FINITE, OK  # noqa: F401  (re-exported status codes)

__all__ = ["rk4_step_kernel", "rk4_step_soa"]


# ------------------------------------------------------------- one state
@njit(**FAST_JIT_OPTIONS)
def rk4_step_kernel(q, qdot, tau, dist, mass, p, actuated, dt, n_substeps, q_out, qdot_out):
    """Advance one control step of length ``dt`` with ``n_substeps`` RK4 steps.

    Parameters
    ----------
    q, qdot, tau : (dof,) arrays
        State at the start of the step and the generalized force held over it.
    dist : (2 * n_substeps + 1, dof) array
        Disturbance tau_dist at t0 + k h / 2, k = 0 .. 2 n_substeps, h = dt / n_substeps.
    mass : float
        Payload mass [kg].
    p : (N_PARAMS,) array
        :meth:`CPMMCParams.vector`.
    actuated : bool
        9-input model (dof 9) rather than the 6-input one.
    q_out, qdot_out : (dof,) arrays
        Receive the state at t0 + dt (may alias q, qdot).

    Returns a status code (0 ok); on failure the outputs hold the last valid
    sub-step's state.
    """
    k = plant_constants(p)
    h = dt / n_substeps
    x = load_state(q, actuated)
    v = load_state(qdot, actuated)
    f = load_state(tau, actuated)
    code = OK
    for s in range(n_substeps):
        x, v, code = rk4_substep(
            x, v, code, f, load_state(dist[2 * s], actuated), load_state(dist[2 * s + 1], actuated),
            load_state(dist[2 * s + 2], actuated), h, mass, k, actuated,
        )
        if code != OK:
            break
    store_state(q_out, x, actuated)
    store_state(qdot_out, v, actuated)
    return code


# ---------------------------------------------------------------- batch
@njit(parallel=True, **FAST_JIT_OPTIONS)
def rk4_step_soa(q, qdot, tau, dist, mass, p, actuated, dt, n_substeps, q_out, qdot_out, status):
    """:func:`rk4_step_kernel` on a batch in structure-of-arrays layout, threads over states.

    Parameters
    ----------
    q, qdot, tau : (dof, N) arrays
        States along the last, contiguous axis.
    dist : (2 * n_substeps + 1, dof, N) array or None
        Per-state disturbance at the stage times; None for no disturbance.
    mass : (N,) array
        Payload mass per state [kg].
    q_out, qdot_out : (dof, N) arrays
        Receive the states at t0 + dt (may alias q, qdot).
    status : (N,) int64 array
        Receives each state's status code.
    """
    h = dt / n_substeps
    n = q.shape[1]
    n_chunks = (n + SOA_CHUNK - 1) // SOA_CHUNK
    for c in prange(n_chunks):
        k = plant_constants(p)  # per chunk: parfor bodies cannot receive the namedtuple
        for i in range(c * SOA_CHUNK, min(n, (c + 1) * SOA_CHUNK)):
            x = load_column(q, i, actuated)
            v = load_column(qdot, i, actuated)
            f = load_column(tau, i, actuated)
            code = OK
            for s in range(n_substeps):
                if dist is None:
                    d0 = ZERO9
                    dm = ZERO9
                    d1 = ZERO9
                else:
                    d0 = load_column(dist[2 * s], i, actuated)
                    dm = load_column(dist[2 * s + 1], i, actuated)
                    d1 = load_column(dist[2 * s + 2], i, actuated)
                x, v, code = rk4_substep(x, v, code, f, d0, dm, d1, h, mass[i], k, actuated)
            store_column(q_out, i, x, actuated)
            store_column(qdot_out, i, v, actuated)
            status[i] = code


# placeholder of the chunk API (replaced by the vectorised kernel)
from .closed_form import N_CONST, plant_constants_from_column  # noqa: E402


@njit(**FAST_JIT_OPTIONS)
def fill_constants(p, kc, col):
    k = plant_constants(p)
    for j in range(N_CONST):
        kc[j, col] = k[j]


@njit(**FAST_JIT_OPTIONS)
def rk4_chunk(x, v, tau, dist, mass, kc, status, actuated, h, n_substeps):
    for c in range(x.shape[1]):
        k = plant_constants_from_column(kc, c)
        xs = load_column(x, c, True)
        vs = load_column(v, c, True)
        f = load_column(tau, c, True)
        code = status[c]
        for s in range(n_substeps):
            if dist is None:
                d0 = ZERO9
                dm = ZERO9
                d1 = ZERO9
            else:
                d0 = load_column(dist[2 * s], c, True)
                dm = load_column(dist[2 * s + 1], c, True)
                d1 = load_column(dist[2 * s + 2], c, True)
            xs, vs, code = rk4_substep(xs, vs, code, f, d0, dm, d1, h, mass[c], k, actuated)
        store_column(x, c, xs, True)
        store_column(v, c, vs, True)
        status[c] = code
