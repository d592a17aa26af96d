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
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from ._jit import JIT_OPTIONS
from .dynamics import forward_dynamics_kernel, make_scratch
from .kinematics import NON_FINITE, OK



@njit(**JIT_OPTIONS)
def rk4_step_kernel(q, qdot, tau, dist, mass, p, actuated, dt, n_substeps, q_out, qdot_out):
    """Advance one control step of length ``dt`` with ``n_substeps`` RK4 steps.

    Parameters
    ----------
    q, qdot, tau : (dof,) arrays
        State at the start of the step and the generalized force held over it.
    dist : (2 * n_substeps + 1, dof) array
        Disturbance tau_dist at t0 + k h / 2, k = 0 .. 2 n_substeps, h = dt / n_substeps.
    q_out, qdot_out : (dof,) arrays
        Receive the state at t0 + dt (may alias q, qdot).

    Returns a status code (0 ok); on failure the outputs hold the last valid
    sub-step's state.
    """
    dof = q.shape[0]
    h = dt / n_substeps
    scratch = make_scratch()
    buf = np.empty((11, dof))
    x = buf[0]
    v = buf[1]
    xs = buf[2]
    vs = buf[3]
    f = buf[4]
    a1 = buf[5]
    a2 = buf[6]
    a3 = buf[7]
    a4 = buf[8]
    v2 = buf[9]
    v3 = buf[10]
    for j in range(dof):
        x[j] = q[j]
        v[j] = qdot[j]
    status = OK
    for k in range(n_substeps):
        d0 = dist[2 * k]
        dm = dist[2 * k + 1]
        d1 = dist[2 * k + 2]
        for j in range(dof):
            f[j] = tau[j] + d0[j]
        status = forward_dynamics_kernel(x, v, f, mass, p, actuated, scratch, a1)
        if status != OK:
            break
        for j in range(dof):
            xs[j] = x[j] + 0.5 * h * v[j]
            vs[j] = v[j] + 0.5 * h * a1[j]
            v2[j] = vs[j]
            f[j] = tau[j] + dm[j]
        status = forward_dynamics_kernel(xs, vs, f, mass, p, actuated, scratch, a2)
        if status != OK:
            break
        for j in range(dof):
            xs[j] = x[j] + 0.5 * h * v2[j]
            vs[j] = v[j] + 0.5 * h * a2[j]
            v3[j] = vs[j]
        status = forward_dynamics_kernel(xs, vs, f, mass, p, actuated, scratch, a3)
        if status != OK:
            break
        for j in range(dof):
            xs[j] = x[j] + h * v3[j]
            vs[j] = v[j] + h * a3[j]
            f[j] = tau[j] + d1[j]
        status = forward_dynamics_kernel(xs, vs, f, mass, p, actuated, scratch, a4)
        if status != OK:
            break
        for j in range(dof):
            x[j] += h / 6.0 * (v[j] + 2.0 * v2[j] + 2.0 * v3[j] + vs[j])
            v[j] += h / 6.0 * (a1[j] + 2.0 * a2[j] + 2.0 * a3[j] + a4[j])
            if not (math.isfinite(x[j]) and math.isfinite(v[j])):
                status = NON_FINITE
        if status != OK:
            break
    for j in range(dof):
        q_out[j] = x[j]
        qdot_out[j] = v[j]
    return status


@njit(cache=True, nogil=True, parallel=True, error_model="numpy")
def rk4_step_batch(q, qdot, tau, dist, mass, p, actuated, dt, n_substeps, q_out, qdot_out, status):
    """:func:`rk4_step_kernel` over a batch, threads over states.

    q, qdot, tau, q_out, qdot_out: (N, dof); dist: (N, 2 n + 1, dof) or
    (1, 2 n + 1, dof) shared by all states; mass: (N,); status: (N,) int.
    """
    n = q.shape[0]
    shared = dist.shape[0] == 1
    for i in prange(n):
        di = dist[0] if shared else dist[i]
        status[i] = rk4_step_kernel(
            q[i], qdot[i], tau[i], di, mass[i], p, actuated, dt, n_substeps, q_out[i], qdot_out[i]
        )
