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
from numba import njit

from ._jit import JIT_OPTIONS

__all__ = ["FLOAT_METRICS", "INT_METRICS", "COLUMNS", "float_metric_widths", "batch_trial_metrics"]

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
def _pairwise_sum(a, lo, n):
    """numpy's pairwise summation of ``a[lo:lo + n]`` (``pairwise_sum_DOUBLE``: blocks of 128, 8 accumulators)."""
    if n < 8:
        res = 0.0
        for i in range(n):
            res += a[lo + i]
        return res
    if n <= 128:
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
    n2 = n // 2
    n2 -= n2 % 8
    return _pairwise_sum(a, lo, n2) + _pairwise_sum(a, lo + n2, n - n2)


@njit(**JIT_OPTIONS)
def _max_nan(m, x):
    """``max`` that propagates NaN (``np.maximum``)."""
    return x if (x > m or x != x) else m


@njit(**JIT_OPTIONS)
def _min_nan(m, x):
    """``min`` that propagates NaN (``np.minimum``)."""
    return x if (x < m or x != x) else m


@njit(**JIT_OPTIONS)
def _abs_diff_max(a, ca, b, cb, rows, width, out, o):
    """``out[o:o + width] = |a[:rows, ca:] - b[:rows, cb:]|.max(axis=0)``."""
    for c in range(width):
        m = abs(a[0, ca + c] - b[0, cb + c])
        for r in range(1, rows):
            m = _max_nan(m, abs(a[r, ca + c] - b[r, cb + c]))
        out[o + c] = m


@njit(**JIT_OPTIONS)
def _col_max(a, ca, rows, width, absolute, scale, out, o):
    """``out[o:o + width]``: the column maxima of ``a[:rows, ca:]`` (of ``|a|`` if ``absolute``) times
    ``scale``; zeros if ``rows == 0``."""
    for c in range(width):
        m = 0.0
        for r in range(rows):
            x = np.float64(a[r, ca + c])
            x = (abs(x) if absolute else x) * scale
            m = x if r == 0 else _max_nan(m, x)
        out[o + c] = m


@njit(**JIT_OPTIONS)
def _col_min(a, ca, rows, width, out, o):
    """``out[o:o + width]``: the column minima of ``a[:rows, ca:]``; zeros if ``rows == 0``."""
    for c in range(width):
        m = 0.0
        for r in range(rows):
            x = np.float64(a[r, ca + c])
            m = x if r == 0 else _min_nan(m, x)
        out[o + c] = m


@njit(**JIT_OPTIONS)
def _load_errors(state, cp, ref, crp, rows, out_f, out_i, o, oi):
    """``max_load_error`` (nanmax) and ``rms_load_error`` (sqrt of nanmean of the squares) of
    |P_d - P| over ``rows`` instants into ``out_f[o:o + 2]``; the count of non-NaN errors into ``out_i[oi]``."""
    sq = np.empty(rows)
    m = np.nan
    n = 0
    for r in range(rows):
        d0 = ref[r, crp] - state[r, cp]
        d1 = ref[r, crp + 1] - state[r, cp + 1]
        d2 = ref[r, crp + 2] - state[r, cp + 2]
        e = np.sqrt((d0 * d0 + d1 * d1) + d2 * d2)
        if e == e:
            m = e if n == 0 else max(m, e)
            n += 1
            sq[r] = e * e
        else:
            sq[r] = 0.0
    out_f[o] = m
    out_f[o + 1] = np.sqrt(_pairwise_sum(sq, 0, rows) / n)
    out_i[oi] = n


@njit(**JIT_OPTIONS)
def _energy(log64, cpow, rows, dof, dt):
    """The integral of sum_j |p_j|: numpy's ``np.abs(powers).sum() * dt`` over the (rows, dof) block."""
    flat = np.empty(rows * dof)
    for r in range(rows):
        for c in range(dof):
            flat[r * dof + c] = abs(log64[r, cpow + c])
    return _pairwise_sum(flat, 0, rows * dof) * dt


@njit(**JIT_OPTIONS)
def _rope_metrics(log64, log32, ref, cols, rows, qs_scale, dt, out_f, out_i, o, oi):
    """The elastic plant's rope metrics into ``out_f[o:o + 14]`` and ``out_i[oi:oi + 4]`` (from
    ``slack_duration``, ``snap_events``), :func:`cpmmc_gym.metrics.rope_metrics`."""
    cs, cpk, csn, crt = cols[_STRETCH], cols[_PEAK], cols[_SNAPS], cols[_RT]
    total = 0
    for c in range(3):
        n_slack = 0
        snaps = 0
        for r in range(rows):
            if log64[r, cs + c] <= 0.0:
                n_slack += 1
            snaps += np.int64(log32[r, csn + c])
        out_f[o + c] = n_slack * dt
        out_i[oi + c] = snaps
        total += snaps
    out_i[oi + 3] = total
    _col_max(log64, cpk, rows, 3, False, 1.0, out_f, o + 3)
    # the quasi-static tensions of steps 0..rows-1 are those of the reference rows 1..rows
    _col_max(ref[1:], crt, rows, 3, False, qs_scale, out_f, o + 7)
    peak_max = out_f[o + 3]
    daf_max = np.nan
    any_finite = False
    for c in range(3):
        peak_max = _max_nan(peak_max, out_f[o + 3 + c])
        qs = out_f[o + 7 + c]
        daf = out_f[o + 3 + c] / qs if qs > 0.0 else np.nan
        out_f[o + 10 + c] = daf
        if np.isfinite(daf):
            any_finite = True
        if daf == daf:
            daf_max = daf if daf_max != daf_max else max(daf_max, daf)
    out_f[o + 6] = peak_max
    out_f[o + 13] = daf_max if any_finite else np.nan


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
    log_state : (N, >= n_state, .) float64
        State blocks (q, q_dot, P at the :data:`COLUMNS` of ``cols``).
    log64 : (N, >= n_step, .) float64
        Step blocks: cable tensions, actuator powers (elastic: rope stretch, peak tension).
    log32 : (N, >= n_step, .) float32 or float64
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
        Filled with the :data:`INT_METRICS`.
    """
    for j in range(envs.size):
        i = envs[j]
        rows, steps = n_state[j], n_step[j]
        st, p64, p32, rt = log_state[i], log64[i], log32[i], ref[ref_index[i]]
        of, oi = out_f[j], out_i[j]
        _abs_diff_max(rt, cols[_RQ], st, cols[_Q], rows, dof, of, 0)
        _abs_diff_max(rt, cols[_RQD], st, cols[_QD], rows, dof, of, dof)
        _load_errors(st, cols[_P], rt, cols[_RP], rows, of, oi, 2 * dof, 6)
        _col_max(p32, cols[_LAT], steps, 3, True, 1.0, of, 2 * dof + 2)
        _col_max(p64, cols[_T], steps, 3, False, 1.0, of, 2 * dof + 5)
        _col_min(p64, cols[_T], steps, 3, of, 2 * dof + 8)
        _col_max(p64, cols[_POW], steps, dof, True, 1.0, of, 2 * dof + 11)
        of[3 * dof + 11] = _energy(p64, cols[_POW], steps, dof, dt)
        n_slack = 0
        for r in range(steps):
            if p32[r, cols[_SLACK]] > 0.0:
                n_slack += 1
        oi[0] = steps
        oi[1] = n_slack
        if elastic:
            _rope_metrics(p64, p32, rt, cols, steps, qs_scale[j], dt, of, oi, 3 * dof + 12, 2)
