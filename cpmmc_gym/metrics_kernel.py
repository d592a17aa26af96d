"""The compiled core of :func:`cpmmc_gym.metrics.trial_metrics`: the metrics of many trials in one call.

It reads trial logs laid out as the envs' log buffers (:mod:`cpmmc_gym.envs.layouts`): per trial a state
block (q, q_dot, P; one row per instant), a float64 and a float32 step block (one row per step) and a
reference table (q_d, q_d_dot, P_d, tension per kg).  Every reduction reproduces numpy's rounding: maxima
and minima propagate NaN as ``ndarray.max`` does (``nanmax`` ignores it), norms add left to right as
``np.linalg.norm`` does on three columns, and sums are numpy's pairwise summation over the row-major
values, so the results equal the plain numpy formulas bit for bit.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from ._jit import JIT_OPTIONS

__all__ = ["FLOAT_METRICS", "INT_METRICS", "INT_METRIC_WIDTHS", "COLUMNS", "float_metric_widths", "batch_trial_metrics",
           "batch_trial_metrics_threaded"]

#: The float64 outputs of one trial, in order (a row of ``out_f``); the rope ones stay 0 off the elastic plant.
FLOAT_METRICS = (
    "max_joint_error", "max_joint_velocity_error", "max_load_error", "rms_load_error", "max_lateral_force",
    "max_cable_tension", "min_cable_tension", "max_power", "energy_used", "slack_duration",
    "peak_dynamic_tension", "max_peak_dynamic_tension", "quasi_static_tension", "dynamic_amplification",
    "max_dynamic_amplification",
)
#: The int64 outputs (a row of ``out_i``): ``valid_load_errors`` counts the non-NaN load errors.
INT_METRICS = ("steps", "slack_steps", "snap_events", "total_snap_events", "valid_load_errors")
INT_METRIC_WIDTHS = (1, 1, 3, 1, 1)

#: The first columns the core reads, (block, field) in the order of the ``cols`` argument; -1: absent.
COLUMNS = (
    ("state", "q"), ("state", "qdot"), ("state", "load_position"),
    ("step64", "cable_tensions"), ("step64", "actuator_powers"),
    ("step64", "rope_stretch"), ("step64", "rope_peak_tension"),
    ("step32", "lateral_forces"), ("step32", "slack"), ("step32", "rope_snaps"),
    ("ref", "q"), ("ref", "qdot"), ("ref", "P"), ("ref", "tension_per_kg"),
)
_Q, _QD, _P, _T, _POW, _STRETCH, _PEAK, _LAT, _SLACK, _SNAPS, _RQ, _RQD, _RP, _RT = range(len(COLUMNS))


def float_metric_widths(dof: int) -> tuple[int, ...]:
    """Widths of the :data:`FLOAT_METRICS`, in order."""
    return (dof, dof, 1, 1, 3, 3, 3, dof, 1, 3, 3, 1, 3, 3, 1)


@njit(**JIT_OPTIONS)
def _block_sum(a, lo, n):
    """numpy's sum of a block of ``n <= 128`` values ``a[lo:lo + n]`` (8 accumulators from 8 values on)."""
    if n < 8:
        res = 0.0
        for i in range(n):
            res += a[lo + i]
        return res
    r0, r1, r2, r3 = a[lo], a[lo + 1], a[lo + 2], a[lo + 3]
    r4, r5, r6, r7 = a[lo + 4], a[lo + 5], a[lo + 6], a[lo + 7]
    i = 8
    while i < n - n % 8:
        r0 += a[lo + i]
        r1 += a[lo + i + 1]
        r2 += a[lo + i + 2]
        r3 += a[lo + i + 3]
        r4 += a[lo + i + 4]
        r5 += a[lo + i + 5]
        r6 += a[lo + i + 6]
        r7 += a[lo + i + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[lo + i]
        i += 1
    return res


@njit(**JIT_OPTIONS)
def _pairwise_sum(a):
    """numpy's pairwise summation of the 1-D ``a`` (``pairwise_sum_DOUBLE``): blocks of at most 128 values,
    larger ranges split in two at a multiple of 8 below the half, left + right.  Walked with an explicit
    stack, not recursively: numba's cache cannot reload a self-recursive function."""
    lo_ = np.empty(64, dtype=np.int64)  # the pending ranges (depth <= log2 of the size)
    n_ = np.empty(64, dtype=np.int64)
    stage = np.zeros(64, dtype=np.int64)  # 0: split, 1: left done, 2: both done
    vals = np.empty(64)
    lo_[0], n_[0] = 0, a.size
    top, nv = 0, 0
    while top >= 0:
        lo, n = lo_[top], n_[top]
        if n <= 128:
            vals[nv] = _block_sum(a, lo, n)
            nv += 1
            top -= 1
            continue
        n2 = n // 2
        n2 -= n2 % 8
        if stage[top] == 2:
            nv -= 1
            vals[nv - 1] = vals[nv - 1] + vals[nv]
            top -= 1
            continue
        stage[top] += 1
        top += 1
        stage[top] = 0
        lo_[top], n_[top] = (lo, n2) if stage[top - 1] == 1 else (lo + n2, n - n2)
    return vals[0]


# One pass over a trial's rows, every column of a row at once: a trial's rows lie a whole log row of all
# the envs apart (time-major buffers), so a pass per column would fetch each row's cache lines once per
# column.  Maxima and minima are one branch-free select each that also takes a NaN and then keeps it
# (every comparison with NaN is false), which is ``ndarray.max``'s propagation; a separate NaN flag per
# accumulator cost a load, an or and a store more per value.  The sums store
# their terms in row-major order and add them pairwise afterwards, as numpy does.


@njit(**JIT_OPTIONS)
def _update_max(hi, j, x):
    """``hi[j] = max(hi[j], x)``, NaN once ``x`` was NaN (``ndarray.max``'s propagation)."""
    h = hi[j]
    hi[j] = x if (x > h) | (x != x) else h


@njit(**JIT_OPTIONS)
def _update_min(lo, j, x):
    """``lo[j] = min(lo[j], x)``, NaN once ``x`` was NaN."""
    low = lo[j]
    lo[j] = x if (x < low) | (x != x) else low


@njit(**JIT_OPTIONS)
def _finish(acc, j, rows):
    """Accumulator j's maximum or minimum, 0 for no rows (the metrics' value without steps)."""
    if rows == 0:
        return 0.0
    return acc[j]


@njit(**JIT_OPTIONS)
def _trial_metrics(st, p64, p32, ref, cols, rows, steps, dof, dt, of, oi):
    """The metrics of one trial (no rope ones) into the output rows ``of`` and ``oi``.

    Instants (``rows`` >= 1): the joint and joint-velocity errors (dof each) and the load error.  Steps
    (``steps``): the lateral forces (3, absolute), the cable tensions (3, max and min), the actuator powers
    (dof, absolute; their sum, the energy), the slack count.
    """
    cq, cqd, cp, crq, crqd, crp = cols[_Q], cols[_QD], cols[_P], cols[_RQ], cols[_RQD], cols[_RP]
    hi = np.full(2 * dof, -np.inf)  # joint errors, then joint-velocity errors
    sq = np.empty(rows)
    m = -np.inf
    n = 0
    for r in range(rows):
        for c in range(dof):
            _update_max(hi, c, abs(ref[r, crq + c] - st[r, cq + c]))
            _update_max(hi, dof + c, abs(ref[r, crqd + c] - st[r, cqd + c]))
        d0 = ref[r, crp] - st[r, cp]
        d1 = ref[r, crp + 1] - st[r, cp + 1]
        d2 = ref[r, crp + 2] - st[r, cp + 2]
        e = np.sqrt((d0 * d0 + d1 * d1) + d2 * d2)  # np.linalg.norm's order
        valid = e == e  # nanmax and nanmean skip NaN (nanmean counts them as 0 in its sum)
        m = e if (valid and e > m) else m
        n += valid
        sq[r] = e * e if valid else 0.0
    for c in range(2 * dof):
        of[c] = _finish(hi, c, rows)
    o = 2 * dof
    of[o] = m if n > 0 else np.nan
    of[o + 1] = np.sqrt(_pairwise_sum(sq) / n)
    oi[6] = n
    clat, ct, cpow, cslack = cols[_LAT], cols[_T], cols[_POW], cols[_SLACK]
    # step accumulators: lateral (3), tension (3), power (dof); the tension's minimum at the same index
    shi = np.full(6 + dof, -np.inf)
    slo = np.full(6 + dof, np.inf)
    flat = np.empty(steps * dof)  # |power|, row major: numpy's order of the energy's sum
    n_slack = 0
    for r in range(steps):
        for c in range(3):
            _update_max(shi, c, abs(np.float64(p32[r, clat + c])))
            t = p64[r, ct + c]
            _update_max(shi, 3 + c, t)
            _update_min(slo, 3 + c, t)
        for c in range(dof):
            a = abs(p64[r, cpow + c])
            _update_max(shi, 6 + c, a)
            flat[r * dof + c] = a
        n_slack += p32[r, cslack] > 0.0
    for c in range(3):
        of[o + 2 + c] = _finish(shi, c, steps)
        of[o + 5 + c] = _finish(shi, 3 + c, steps)
        of[o + 8 + c] = _finish(slo, 3 + c, steps)
    for c in range(dof):
        of[o + 11 + c] = _finish(shi, 6 + c, steps)
    of[3 * dof + 11] = _pairwise_sum(flat) * dt
    oi[0] = steps
    oi[1] = n_slack


@njit(**JIT_OPTIONS)
def _rope_metrics(p64, p32, ref, cols, steps, qs_scale, dt, of, oi, o):
    """The elastic plant's rope metrics into ``of[o:o + 14]`` (from ``slack_duration``) and ``oi[2:6]``
    (``snap_events``, ``total_snap_events``), :func:`cpmmc_gym.metrics.rope_metrics`."""
    cs, cn, cpk, crt = cols[_STRETCH], cols[_SNAPS], cols[_PEAK], cols[_RT]
    hi = np.full(6, -np.inf)  # peak tension (3), then the quasi-static tension (3)
    n_slack = np.zeros(3, dtype=np.int64)
    snaps = np.zeros(3, dtype=np.int64)
    for r in range(steps):
        for c in range(3):
            n_slack[c] += p64[r, cs + c] <= 0.0
            snaps[c] += np.int64(p32[r, cn + c])
            _update_max(hi, c, p64[r, cpk + c])
            # step r's quasi-static tension is reference row r + 1's tension per kg times the load
            _update_max(hi, 3 + c, ref[r + 1, crt + c] * qs_scale)
    for c in range(3):
        of[o + c] = n_slack[c] * dt
        oi[2 + c] = snaps[c]
        of[o + 3 + c] = _finish(hi, c, steps)
        of[o + 7 + c] = _finish(hi, 3 + c, steps)
    oi[5] = oi[2] + oi[3] + oi[4]
    peak_max = of[o + 3]
    daf_max = -np.inf
    any_finite = False
    for c in range(3):
        peak = of[o + 3 + c]
        peak_max = peak if (peak > peak_max or peak != peak) else peak_max
        qs = of[o + 7 + c]
        daf = peak / qs if qs > 0.0 else np.nan
        of[o + 10 + c] = daf
        any_finite |= np.isfinite(daf)
        daf_max = daf if daf > daf_max else daf_max  # nanmax
    of[o + 6] = peak_max
    of[o + 13] = daf_max if any_finite else np.nan


@njit(**JIT_OPTIONS)
def _one_trial(j, envs, n_state, n_step, log_state, log64, log32, ref, ref_index, qs_scale, cols, dof, elastic, dt,
               out_f, out_i):
    """Trial ``envs[j]`` of :func:`batch_trial_metrics` into output row j."""
    i = envs[j]
    rt = ref[ref_index[i]]
    of, oi = out_f[j], out_i[j]
    of[:] = 0.0
    oi[:] = 0
    _trial_metrics(log_state[:, i], log64[:, i], log32[:, i], rt, cols, n_state[j], n_step[j], dof, dt, of, oi)
    if elastic:
        _rope_metrics(log64[:, i], log32[:, i], rt, cols, n_step[j], qs_scale[j], dt, of, oi, 3 * dof + 12)


@njit(**JIT_OPTIONS)
def batch_trial_metrics(envs, n_state, n_step, log_state, log64, log32, ref, ref_index, qs_scale, cols, dof,
                        elastic, dt, out_f, out_i):
    """The trial metrics of the trials ``envs`` of a batch of log buffers, one row of outputs each.

    Parameters
    ----------
    envs : (M,) int64
        The rows of the buffers to summarise.
    n_state, n_step : (M,) int64
        Each trial's number of state rows (instants, >= 1) and of step rows (steps).
    log_state : (>= n_state, N, .) float64
        State blocks (q, q_dot, P at the :data:`COLUMNS` of ``cols``).
    log64 : (>= n_step, N, .) float64
        Step blocks: cable tensions, actuator powers (elastic: rope stretch, peak tension).
    log32 : (>= n_step, N, .) float32 or float64
        Step blocks: lateral forces, slack flag (> 0: slack) (elastic: rope snaps).
    ref : (R, >= max(n_state, n_step + 1), .) float64
        Reference tables; trial ``envs[j]`` reads ``ref[ref_index[envs[j]]]``.
    ref_index : (N,) int64
    qs_scale : (M,) float64
        The factor of the reference's tension column that gives the quasi-static tensions (the plant's load).
    cols : (len(COLUMNS),) int64
        The first column of each of :data:`COLUMNS`.
    dof : int
    elastic : bool
        Whether to compute the rope metrics.
    dt : float
        Control step [s].
    out_f : (M, sum(float_metric_widths(dof))) float64
        Filled with the :data:`FLOAT_METRICS`.
    out_i : (M, sum(INT_METRIC_WIDTHS)) int64
        Filled with the :data:`INT_METRICS` (zeros off the elastic plant for the rope counts).
    """
    for j in range(envs.size):
        _one_trial(j, envs, n_state, n_step, log_state, log64, log32, ref, ref_index, qs_scale, cols, dof, elastic,
                   dt, out_f, out_i)


@njit(parallel=True, **JIT_OPTIONS)
def batch_trial_metrics_threaded(envs, n_state, n_step, log_state, log64, log32, ref, ref_index, qs_scale, cols, dof,
                                 elastic, dt, out_f, out_i):
    """:func:`batch_trial_metrics` with numba's threads over the trials (the native vector env's many trials).

    Each trial writes only its own output rows, so the results equal the serial kernel's whatever the
    thread count.  The single env keeps the serial kernel: numba's thread pool is not fork-safe, and
    Gymnasium's ``AsyncVectorEnv`` forks workers that run single envs.
    """
    for j in prange(envs.size):
        # np.int64: prange's index is unsigned, and a second type compiles _one_trial twice
        _one_trial(np.int64(j), envs, n_state, n_step, log_state, log64, log32, ref, ref_index, qs_scale, cols, dof,
                   elastic, dt, out_f, out_i)
