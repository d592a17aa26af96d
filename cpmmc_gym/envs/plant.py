"""The plant half of an env transition: the rigid-cable CPMMC (``docs/model.md`` s. 4-6) or the elastic one (s. 10).

A plant owns its state and knows nothing of rewards, references or
observations.  Every function here works on **one** state held in scalars
and tuples (no arrays, no scratch, no views), so the single env and the
vector env run the same code with no per-state allocation.  Its contract
with the task half (:mod:`cpmmc_gym.envs.task`), the seam where a second
plant (elastic cables) plugs in, is the :func:`rigid_plant_report` tuple that
the rigid plant (integrated by :func:`rigid_integrate`, or by the vector
env's chunk kernel) and :func:`elastic_plant_step` return:

* the state after the step (x, v: 9-tuples; their last three entries are
  zero on the 6-input model) and the load's position and velocity after it
  (P, P_dot: 3-tuples), the only things of the plant's state the task reads;
* the validity code (:mod:`cpmmc_gym.status`, 0 or 1-6);
* the plant's columns of the step record: the disturbance at the step's
  start, the cable tensions, the lateral forces, the smallest tension over
  the step, the largest |F_lat|, and the rope flag and rope record (zeros on
  the rigid plant).

:func:`rigid_load_state` gives (P, P_dot) of a state without a step.

The elastic plant keeps the same contract with a wider kernel state,
(2, dof + 3): rows (q, P) and (q_dot, P_dot) (:func:`layouts.plant_state_width`).
The plant is chosen by the argument ``rope``: None for the rigid plant, the
rope vector (:meth:`CPMMCParams.rope_vector`) for the elastic one; numba
decides ``rope is None`` at compile time, so each plant's env kernels hold
only that plant's code.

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

from ..closed_form import load_motion, rk4_substep
from ..elastic import control_step, rope_state
from ..finite import is_finite
from ..status import NON_FINITE, OK
from .layouts import ENV_INLINE_OPTIONS, ENV_JIT_OPTIONS, ENV_LLVM_INLINE_OPTIONS, ENV_NO_REFCOUNT_OPTIONS

NAN3 = (math.nan, math.nan, math.nan)
ZERO3 = (0.0, 0.0, 0.0)


@njit(**ENV_INLINE_OPTIONS)
def dist_sample(dist, t, row, actuated):
    """The disturbance 9-tuple of row ``row`` of table ``t`` of a (T, rows, dof) disturbance array."""
    if actuated:
        return (dist[t, row, 0], dist[t, row, 1], dist[t, row, 2], dist[t, row, 3], dist[t, row, 4],
                dist[t, row, 5], dist[t, row, 6], dist[t, row, 7], dist[t, row, 8])
    return (dist[t, row, 0], dist[t, row, 1], dist[t, row, 2], dist[t, row, 3], dist[t, row, 4],
            dist[t, row, 5], 0.0, 0.0, 0.0)


@njit(**ENV_JIT_OPTIONS)
def rigid_load_state(x, v, k, actuated):
    """(P, P_dot, status) of a rigid-plant state (9-tuples): forward kinematics and the load velocity."""
    P, Pd, _, _, code = load_motion(x, v, k, actuated)
    return P, Pd, code


@njit(**ENV_JIT_OPTIONS)
def _lateral_forces(x, P, tips, headings, tension):
    """F_lat,i = T_i (P - A_i)/l_i . n_i, n_i = e_z x u_i: cable i's pull normal to boom i's plane [N] (s. 6)."""
    f0 = tension[0] * (-(P[0] - tips[0]) * headings[1] + (P[1] - tips[1]) * headings[0]) / x[3]
    f1 = tension[1] * (-(P[0] - tips[3]) * headings[3] + (P[1] - tips[4]) * headings[2]) / x[4]
    f2 = tension[2] * (-(P[0] - tips[6]) * headings[5] + (P[1] - tips[7]) * headings[4]) / x[5]
    return f0, f1, f2


@njit(**ENV_NO_REFCOUNT_OPTIONS)
def rigid_integrate(x, v, tau, dist, t, row0, n_substeps, h, mass, k, actuated):
    """``n_substeps`` RK4 steps of one rigid-plant state (:func:`cpmmc_gym.closed_form.rk4_substep`).

    The per-state form of :func:`cpmmc_gym.integrator.rk4_chunk`, which the
    vector env runs on a chunk of envs instead.  ``dist``, ``t``, ``row0``:
    the step's disturbance is rows row0 .. row0 + 2 n_substeps of table t of
    the (T, rows, dof) array.  Returns (x, v, code).
    """
    code = np.int64(OK)  # np.int64: a literal 0 would compile rk4_substep once more (numba types it Literal[int](0))
    for s in range(n_substeps):
        r = row0 + 2 * s
        x, v, code = rk4_substep(
            x, v, code, tau, dist_sample(dist, t, r, actuated), dist_sample(dist, t, r + 1, actuated),
            dist_sample(dist, t, r + 2, actuated), h, mass, k, actuated,
        )
    return x, v, code


@njit(**ENV_NO_REFCOUNT_OPTIONS)
def rigid_plant_report(x, v, tau, dist, t, row0, n_substeps, x1, v1, code, k, actuated):
    """What the rigid plant reports of a step from (x, v) that integration took to (x1, v1) with ``code``.

    :func:`rigid_report` with the load's motion at the step's start and end
    from :func:`cpmmc_gym.closed_form.load_motion` (the end's only when it
    is read).  ``k`` are the plant constants.  The vector env computes the
    two motions for a chunk of envs at once
    (:func:`cpmmc_gym.integrator.load_motion_chunk`) and calls
    :func:`rigid_report` itself.
    """
    start = load_motion(x, v, k, actuated)
    valid = (code == OK) & (start[4] == OK)
    end = load_motion(x1, v1, k, actuated) if valid else start
    return rigid_report(x, v, tau, dist, t, row0, n_substeps, x1, v1, code, start, end, actuated)


# inlined by LLVM into the per-env loops (as elastic_restore and elastic_report): as a call, its tuples in
# and out (some 90 doubles) went through memory for every env and step
@njit(**ENV_LLVM_INLINE_OPTIONS)
def rigid_report(x, v, tau, dist, t, row0, n_substeps, x1, v1, code, start, end, actuated):
    """The rigid plant's report of a step, given the load's motion at its start and end.

    Parameters
    ----------
    x, v, tau : 9-tuples
        q, q_dot at the step's start and the applied generalized force, held over the step.
    dist, t, row0 : (T, rows, dof) array, int, int
        The step's disturbance is rows row0 .. row0 + 2 n_substeps of table t (its RK4 stage times).
    x1, v1, code : 9-tuples, int
        The integrator's result (:func:`rigid_integrate`, or a column of
        :func:`cpmmc_gym.integrator.rk4_chunk`).
    start, end : tuples
        :func:`cpmmc_gym.closed_form.load_motion` of (x, v) and of (x1, v1)
        (P, P_dot, tips, headings, status); ``end`` is read only if the
        start and the step are valid.

    Returns
    -------
    (x, v, P, P_dot, code, d_start, tensions, lateral, min_tension, max_lateral, rope_slack,
    stretch, peak_tension, snaps)
        The state after the step (restored to its start if the start or the
        step left the model's validity; P is NaN only if the start itself
        is invalid), the validity code (the start's failure first), the
        disturbance at the start (9-tuple), the tensions and lateral forces
        at the start, the smallest tension over every stage time, the
        largest |F_lat| and the rope fields (zero).
    """
    d0 = dist_sample(dist, t, row0, actuated)
    P0, Pd0, tips, headings, code0 = start
    tmin = math.inf
    for s in range(2 * n_substeps + 1):
        for i in range(3):
            tmin = min(tmin, -(tau[3 + i] + dist[t, row0 + s, 3 + i]))
    tension = (-(tau[3] + d0[3]), -(tau[4] + d0[4]), -(tau[5] + d0[5]))
    lateral = _lateral_forces(x, P0, tips, headings, tension)
    lat_max = max(abs(lateral[0]), max(abs(lateral[1]), abs(lateral[2])))
    code = code if code0 == OK else code0
    P1 = P0
    Pd1 = Pd0
    if code == OK:
        P1, Pd1, code = end[0], end[1], end[4]
    if code != OK:  # invalid state: back to the last valid one, the start of the step
        x1 = x
        v1 = v
        P1 = P0
        Pd1 = Pd0
        if code0 != OK:  # only if the step was *given* an invalid state (the envs never hold one)
            P1 = NAN3
            Pd1 = NAN3
    return (x1, v1, P1, Pd1, code, d0, tension, lateral, tmin, lat_max, 0.0, ZERO3, ZERO3, ZERO3)


@njit(**ENV_NO_REFCOUNT_OPTIONS)
def elastic_plant_step(x, v, P, Pd, tau, dist_k, mass, h, n_substeps, k, e, actuated):
    """Advance the elastic-cable plant by one control step (the per-state step :func:`cpmmc_gym.elastic.control_step`).

    ``x, v, tau`` 9-tuples, ``P, Pd`` 3-tuples, ``dist_k`` the step's
    disturbance at its stage times as a (2 n_substeps + 1, dof, 1) array;
    ``e`` the rope constants.  Returns the :func:`rigid_plant_report` tuple
    (:func:`elastic_report`).  The vector env integrates a chunk of envs at
    once (:func:`cpmmc_gym.elastic_batch.elastic_chunk`) and calls
    :func:`elastic_restore` and :func:`elastic_report` itself.
    """
    d0 = (dist_k[0, 0, 0], dist_k[0, 1, 0], dist_k[0, 2, 0], dist_k[0, 3, 0], dist_k[0, 4, 0], dist_k[0, 5, 0],
          0.0, 0.0, 0.0)
    if actuated:
        d0 = d0[:6] + (dist_k[0, 6, 0], dist_k[0, 7, 0], dist_k[0, 8, 0])
    step = elastic_restore(
        x, v, P, Pd, control_step(x, v, P, Pd, tau, dist_k, 0, mass, h, n_substeps, k, e, actuated), mass, k, e,
        actuated,
    )
    _, _, tips, headings, _ = load_motion(step[0], step[1], k, actuated)
    return elastic_report(d0, step, tips, headings)


@njit(**ENV_LLVM_INLINE_OPTIONS)
def elastic_restore(x, v, P, Pd, step, mass, k, e, actuated):
    """The control step's result (the tuple of :func:`cpmmc_gym.elastic.control_step`), or, if it failed
    (a non-finite state, a paid-out length <= 0, a cylinder out of range), the step's start (x, v, P, Pd)
    with that state's rope tensions and stretches, no snaps, peaks the tensions: back to the last valid
    state."""
    x1, v1, P1, Pd1, code, tn, dl, peak, snaps = step
    if code != OK:
        x1, v1, P1, Pd1 = x, v, P, Pd
        tn, dl = rope_state(x1, v1, P1, Pd1, mass, k, e, actuated)
        snaps = ZERO3
        peak = tn
    return x1, v1, P1, Pd1, code, tn, dl, peak, snaps


@njit(**ENV_LLVM_INLINE_OPTIONS)
def elastic_report(d0, step, tips, headings):
    """The elastic plant's :func:`rigid_plant_report` tuple of a step (:func:`elastic_restore`'s ``step``).

    ``d0`` is the disturbance at the step's start (9-tuple), ``tips`` and
    ``headings`` those of :func:`cpmmc_gym.closed_form.load_motion` at the
    step's final state.

    Choices: the tensions, stretches and lateral forces are those of the
    state at the step's *end* (a rope's tension is a function of the state,
    not of the applied force); the peak tension and the snap count are over
    the step's sub-step grid.  ``min_tension`` is the smallest end tension,
    0 if a rope snapped taut during the step (it was slack at a grid point);
    ``rope_slack`` is 1 if a rope is slack at the end or snapped during the
    step.
    """
    x1, v1, P1, Pd1, code, tn, dl, peak, snaps = step
    tmin = math.inf
    slack = False
    for c in range(3):
        tmin = min(tmin, tn[c])
        slack |= (dl[c] <= 0.0) | (snaps[c] > 0.0)
        if snaps[c] > 0.0:
            tmin = 0.0
    # lateral forces at the end, with the tip-to-load distances d_i = l_i + delta_i
    reach = (x1[0], x1[1], x1[2], x1[3] + dl[0], x1[4] + dl[1], x1[5] + dl[2])
    lateral = _lateral_forces(reach, P1, tips, headings, tn)
    lat_max = max(abs(lateral[0]), max(abs(lateral[1]), abs(lateral[2])))
    return (x1, v1, P1, Pd1, code, d0, tn, lateral, tmin, lat_max, 1.0 if slack else 0.0, dl, peak, snaps)


@njit(**ENV_JIT_OPTIONS)
def elastic_load_state(P, Pd):
    """(P, P_dot, status) of an elastic-plant state: read from the state (NON_FINITE if not finite)."""
    ok = True
    for c in range(3):
        ok &= is_finite(P[c]) & is_finite(Pd[c])
    return P, Pd, (OK if ok else NON_FINITE)


@njit(**ENV_JIT_OPTIONS)
def elastic_initial_stretch(l, ld, tension_per_kg, mass, ea):
    """Paid-out length and rate of a rope at rest under its rigid-plant tension T = m ``tension_per_kg``.

    ``ElasticCPMMCModel.equilibrium_state`` on the kernel side (docs/model.md
    s. 10.1): l = EA d / (EA + T), l_dot = d_dot EA / (EA + T), with d, d_dot
    the rigid plant's (reference) length and rate.
    """
    f = ea / (ea + mass * tension_per_kg)
    return l * f, ld * f


__all__ = ["dist_sample", "rigid_load_state", "rigid_integrate", "rigid_plant_report", "rigid_report", "elastic_plant_step",
           "elastic_restore", "elastic_report",
           "elastic_load_state", "elastic_initial_stretch"]
