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


#: trials summarised together, one pass over their rows (a thread's unit of work in the threaded kernel)
TILE = 32

# The trials of a tile are walked together, row by row: for each instant, every trial of the tile, every
# column at once.  A trial's rows lie a whole log row of all the envs apart (time-major buffers), so one
# trial at a time fetched every row from another page, a cache miss the hardware prefetcher cannot
# foresee; the envs of a tile lie side by side in each row, so a row of the tile is one short contiguous
# run.  Maxima and minima are one branch-free select each that also takes a NaN and then keeps it (every
# comparison with NaN is false), which is ``ndarray.max``'s propagation; a separate NaN flag per
# accumulator cost a load, an or and a store more per value.  The sums store their terms in row-major
# order and add them pairwise afterwards, as numpy does.  The rope metrics of the elastic plant are taken
# from the same step rows, in the same walk.  Two things cut the instructions per value: every index is unsigned (numba wraps a
# negative signed index around, a compare and a select per access: the column offsets come at run time),
# and dof enters as a literal, 6 or 9 (:func:`_one_tile`), so the loops over the columns have constant trip
# counts that LLVM unrolls.  Both kept the results bit for bit; together they made the kernel about a
# third faster (README, "Benchmarks (speed)").


@njit(**JIT_OPTIONS)
def _update_max(hi, t, j, x):
    """``hi[t, j] = max(hi[t, j], x)``, NaN once ``x`` was NaN (``ndarray.max``'s propagation)."""
    h = hi[t, j]
    hi[t, j] = x if (x > h) | (x != x) else h


@njit(**JIT_OPTIONS)
def _update_min(lo, t, j, x):
    """``lo[t, j] = min(lo[t, j], x)``, NaN once ``x`` was NaN."""
    low = lo[t, j]
    lo[t, j] = x if (x < low) | (x != x) else low


@njit(**JIT_OPTIONS)
def _finish(acc, t, j, rows):
    """Accumulator ``acc[t, j]``'s maximum or minimum, 0 for no rows (the metrics' value without steps)."""
    if rows == 0:
        return 0.0
    return acc[t, j]


@njit(**JIT_OPTIONS)
def _tile_metrics(j0, j1, envs, n_state, n_step, log_state, log64, log32, ref, ref_index, qs_scale, cols, dof,
                  elastic, dt, out_f, out_i):
    """The metrics of trials ``envs[j0:j1]`` into output rows j0..j1-1.

    Instants (``n_state[j]`` >= 1): the joint and joint-velocity errors (dof each) and the load error.
    Steps (``n_step[j]``): the lateral forces (3, absolute), the cable tensions (3, max and min), the
    actuator powers (dof, absolute; their sum, the energy), the slack count and, with ``elastic``, the
    rope record of the same rows (:func:`_finish_rope`).  Trials of different lengths may share a tile
    (envs that ended at different steps): each stops at its own last row.
    """
    m = j1 - j0
    u = np.uint64
    # unsigned column offsets: numba wraps a negative signed index around, a compare and select per access
    cq, cqd, cp, crq, crqd, crp = u(cols[_Q]), u(cols[_QD]), u(cols[_P]), u(cols[_RQ]), u(cols[_RQD]), u(cols[_RP])
    clat, ct, cpow, cslack = u(cols[_LAT]), u(cols[_T]), u(cols[_POW]), u(cols[_SLACK])
    cs, cn, cpk, crt = u(cols[_STRETCH]), u(cols[_SNAPS]), u(cols[_PEAK]), u(cols[_RT])  # elastic only
    rows_max, steps_max = 0, 0
    for j in range(j0, j1):
        rows_max = max(rows_max, n_state[j])
        steps_max = max(steps_max, n_step[j])
    hi = np.full((m, 2 * dof), -np.inf)  # per trial: joint errors, then joint-velocity errors
    load_max = np.full(m, -np.inf)
    n_valid = np.zeros(m, dtype=np.int64)
    sq = np.empty((m, rows_max))  # squared load errors, for the RMS
    for r in range(rows_max):
        ur = u(r)
        for t in range(m):
            j = j0 + t
            if r >= n_state[j]:
                continue
            i, tab = u(envs[j]), u(ref_index[envs[j]])
            ut = u(t)
            for c in range(dof):
                uc = u(c)
                _update_max(hi, ut, uc, abs(ref[tab, ur, crq + uc] - log_state[ur, i, cq + uc]))
                _update_max(hi, ut, u(dof) + uc, abs(ref[tab, ur, crqd + uc] - log_state[ur, i, cqd + uc]))
            d0 = ref[tab, ur, crp] - log_state[ur, i, cp]
            d1 = ref[tab, ur, crp + u(1)] - log_state[ur, i, cp + u(1)]
            d2 = ref[tab, ur, crp + u(2)] - log_state[ur, i, cp + u(2)]
            e = np.sqrt((d0 * d0 + d1 * d1) + d2 * d2)  # np.linalg.norm's order
            valid = e == e  # nanmax and nanmean skip NaN (nanmean counts them as 0 in its sum)
            load_max[ut] = e if (valid and e > load_max[ut]) else load_max[ut]
            n_valid[ut] += valid
            sq[ut, ur] = e * e if valid else 0.0
    # step accumulators: lateral (3), tension (3), power (dof); the tension's minimum apart
    shi = np.full((m, 6 + dof), -np.inf)
    slo = np.full((m, 3), np.inf)
    flat = np.empty((m, steps_max * dof))  # |power|, row major: numpy's order of the energy's sum
    n_slack = np.zeros(m, dtype=np.int64)
    m_rope = m if elastic else 0
    rope_hi = np.full((m_rope, 6), -np.inf)  # per trial: peak tension (3), then the quasi-static tension (3)
    rope_slack = np.zeros((m_rope, 3), dtype=np.int64)
    snaps = np.zeros((m_rope, 3), dtype=np.int64)
    for r in range(steps_max):
        ur = u(r)
        for t in range(m):
            j = j0 + t
            if r >= n_step[j]:
                continue
            i = u(envs[j])
            ut = u(t)
            for c in range(3):
                uc = u(c)
                _update_max(shi, ut, uc, abs(np.float64(log32[ur, i, clat + uc])))
                x = log64[ur, i, ct + uc]
                _update_max(shi, ut, u(3) + uc, x)
                _update_min(slo, ut, uc, x)
            for c in range(dof):
                uc = u(c)
                a = abs(log64[ur, i, cpow + uc])
                _update_max(shi, ut, u(6) + uc, a)
                flat[ut, ur * u(dof) + uc] = a
            n_slack[ut] += log32[ur, i, cslack] > 0.0
            if elastic:
                tab = u(ref_index[envs[j]])
                scale = qs_scale[j]
                for c in range(3):
                    uc = u(c)
                    rope_slack[ut, uc] += log64[ur, i, cs + uc] <= 0.0
                    snaps[ut, uc] += np.int64(log32[ur, i, cn + uc])
                    _update_max(rope_hi, ut, uc, log64[ur, i, cpk + uc])
                    # step r's quasi-static tension is reference row r + 1's tension per kg times the load
                    _update_max(rope_hi, ut, u(3) + uc, ref[tab, ur + u(1), crt + uc] * scale)
    o = 2 * dof
    for t in range(m):
        j = j0 + t
        of, oi = out_f[j], out_i[j]
        of[:] = 0.0
        oi[:] = 0
        rows, steps = n_state[j], n_step[j]
        for c in range(2 * dof):
            of[c] = _finish(hi, t, c, rows)
        of[o] = load_max[t] if n_valid[t] > 0 else np.nan
        of[o + 1] = np.sqrt(_pairwise_sum(sq[t, :rows]) / n_valid[t])
        oi[6] = n_valid[t]
        for c in range(3):
            of[o + 2 + c] = _finish(shi, t, c, steps)
            of[o + 5 + c] = _finish(shi, t, 3 + c, steps)
            of[o + 8 + c] = _finish(slo, t, c, steps)
        for c in range(dof):
            of[o + 11 + c] = _finish(shi, t, 6 + c, steps)
        of[3 * dof + 11] = _pairwise_sum(flat[t, : steps * dof]) * dt
        oi[0] = steps
        oi[1] = n_slack[t]
        if elastic:
            _finish_rope(rope_hi, rope_slack, snaps, t, steps, dt, of, oi, 3 * dof + 12)


@njit(**JIT_OPTIONS)
def _finish_rope(hi, n_slack, snaps, t, steps, dt, of, oi, o):
    """Trial t's rope metrics from its accumulators (:func:`_tile_metrics`) into ``of[o:o + 14]`` (from
    ``slack_duration``) and ``oi[2:6]`` (``snap_events``, ``total_snap_events``), as
    :func:`cpmmc_gym.metrics.rope_metrics` defines them."""
    for c in range(3):
        of[o + c] = n_slack[t, c] * dt
        oi[2 + c] = snaps[t, c]
        of[o + 3 + c] = _finish(hi, t, c, steps)
        of[o + 7 + c] = _finish(hi, t, 3 + c, steps)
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
def _one_tile(c, envs, n_state, n_step, log_state, log64, log32, ref, ref_index, qs_scale, cols, dof, elastic, dt,
              out_f, out_i):
    """Tile c (trials ``envs[c * TILE:(c + 1) * TILE]``) of :func:`batch_trial_metrics` into their output rows."""
    j0 = c * TILE
    j1 = min(envs.size, j0 + TILE)
    # dof as a literal, 6 or 9 (the envs' logs): a compile-time constant in each variant, so LLVM unrolls the
    # loops over the columns
    if dof == 6:
        _tile_metrics(j0, j1, envs, n_state, n_step, log_state, log64, log32, ref, ref_index, qs_scale, cols, 6,
                      elastic, dt, out_f, out_i)
    elif dof == 9:
        _tile_metrics(j0, j1, envs, n_state, n_step, log_state, log64, log32, ref, ref_index, qs_scale, cols, 9,
                      elastic, dt, out_f, out_i)
    else:  # cpmmc_gym.metrics checks the width first
        raise ValueError("dof must be 6 or 9")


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
    for c in range((envs.size + TILE - 1) // TILE):
        _one_tile(c, envs, n_state, n_step, log_state, log64, log32, ref, ref_index, qs_scale, cols, dof, elastic,
                  dt, out_f, out_i)


@njit(parallel=True, **JIT_OPTIONS)
def batch_trial_metrics_threaded(envs, n_state, n_step, log_state, log64, log32, ref, ref_index, qs_scale, cols, dof,
                                 elastic, dt, out_f, out_i):
    """:func:`batch_trial_metrics` with numba's threads over its tiles of :data:`TILE` trials (the native vector
    env's many trials).

    Each trial writes only its own output rows, so the results equal the serial kernel's whatever the
    thread count.  The single env keeps the serial kernel: numba's thread pool is not fork-safe, and
    Gymnasium's ``AsyncVectorEnv`` forks workers that run single envs.
    """
    for c in prange((envs.size + TILE - 1) // TILE):
        # np.int64: prange's index is unsigned, and a second type compiles _one_tile twice
        _one_tile(np.int64(c), envs, n_state, n_step, log_state, log64, log32, ref, ref_index, qs_scale, cols, dof,
                  elastic, dt, out_f, out_i)
