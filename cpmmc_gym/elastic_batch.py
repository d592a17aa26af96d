"""The elastic plant on a chunk of states, vectorised over the states (docs/model.md s. 10, issue 11).

The batch form of :func:`cpmmc_gym.elastic.control_step`, built as the rigid
plant's (:mod:`cpmmc_gym.integrator`, "SIMD block of states" in
:mod:`cpmmc_gym.closed_form`): the states of a chunk run in blocks of
SIMD_WIDTH in one flat float64 scratch, rows at compile-time constant
offsets, and one RK4 stage is one loop over the block whose body is the one
per-state :func:`cpmmc_gym.elastic.accelerations_inline`, inlined by LLVM,
with the stage's update fused into it.  No call and no branch on per-state
data inside that loop, so LLVM vectorises it (4 states per AVX2 instruction).

State per column: 12 coordinates, q (9; the last three zero in the 6-input
model) then P (3), and their 12 rates.  The control step's rope report is
kept as :func:`~cpmmc_gym.elastic.control_step` keeps it: the tensions and
stretches at each sub-step's start (its first stage's evaluation) update the
peak tension and the slack -> taut count; after the last sub-step one more
evaluation at the final state gives the end tensions and stretches.  A state
that fails keeps its last valid sub-step's state and its first failure's
code (the status codes of :mod:`cpmmc_gym.elastic`).

The stage, the sub-step and the step's end are compiled once each, as C
callables called by symbol name, for the reason given in
:mod:`cpmmc_gym.integrator`; on first use, not at import
(:func:`prepare_block_kernels`).
"""

from __future__ import annotations

import threading

import numpy as np
from llvmlite.binding import add_symbol
from numba import carray, cfunc, njit, prange, types

from ._jit import FAST_CFUNC_OPTIONS, FAST_JIT_OPTIONS
from .closed_form import N_CONST, SIMD_WIDTH, _where, block_constants, code_as_float
from .elastic import (
    N_ROPE_ROWS,
    ROPE_PEAK_TENSION,
    ROPE_SNAPS,
    ROPE_STRETCH,
    ROPE_TENSION,
    RopeConstants,
    accelerations_inline,
    rope_constants,
)
from .finite import zero_if_finite
from .integrator import (
    _copy_columns, _gather_constants, _gather_rows, _scatter_rows, fill_constants, part_bounds, part_count,
)
from .status import NON_FINITE

__all__ = ["elastic_chunk", "elastic_step_soa", "prepare_block_kernels", "E_ROWS", "ELASTIC_SCRATCH"]

_LLVM_INLINE = dict(forceinline=True, **FAST_JIT_OPTIONS)

#: rope constants per block: the fields of :class:`~cpmmc_gym.elastic.RopeConstants`
N_ROPE_CONST = len(RopeConstants._fields)

# rows of the elastic block scratch (SIMD_WIDTH entries each).  12-row groups: q (9) then P (3).
# The C callables below are cached by numba apart from the kernels that fill their scratch: when this
# layout changes, bump the version of every ``_*_SYMBOL`` name, so that no cached caller meets a new layout.
E_X = 0  # state at the start of the sub-step (after it: its result)
E_V = 12
E_TAU = 24  # control (9 rows), held over the step
E_D0 = 33  # disturbance at t, t + h/2, t + h of the sub-step (9 rows each)
E_DM = 42
E_D1 = 51
E_XS = 60  # a stage's input, then the next stage's
E_VS = 72
E_FS = 84  # a stage's force tau + disturbance (9 rows)
E_KX = 93  # RK4 weighted sums of the stage rates and accelerations
E_KV = 105
E_K = 117  # N_CONST rows: plant constants per state
E_E = E_K + N_CONST  # one row, not per state: entries 0 .. N_ROPE_CONST - 1 the rope constants (one rope)
E_SHARED = E_E + 1  # one row: entry 0 is 1.0 if every state of the block has the plant of column 0
E_MASS = E_SHARED + 1
E_CODE = E_MASS + 1  # status per state as a float (exact)
E_COEF = E_CODE + 1  # one row: per stage s, entry 2 s the sums' weight, 2 s + 1 the next stage's c
E_T = E_COEF + 1  # the last evaluation's rope tensions (3) and stretches (3)
E_DL = E_T + 3
E_PEAK = E_DL + 3  # the step's peak tension (3), slack -> taut count (3), slack flag at the last grid point (3)
E_SNAPS = E_PEAK + 3
E_SLACK = E_SNAPS + 3
E_SAVED = E_SLACK + 3  # the step's codes, kept aside over the end evaluation
E_ROWS = E_SAVED + 1
#: size of :func:`elastic_chunk`'s block scratch ``b`` (float64 entries)
ELASTIC_SCRATCH = E_ROWS * SIMD_WIDTH

#: the stage slot of the evaluation at the step's end (weight 0, c 0: no update of any sum)
_END_STAGE = 4
assert 2 * _END_STAGE + 1 < SIMD_WIDTH  # the slots fit in row E_COEF
assert N_ROPE_CONST <= SIMD_WIDTH  # the rope constants fit in row E_E


@njit(**_LLVM_INLINE)
def _update(b, i, j, a, weight, c):
    """Coordinate j (of 12) of state i after a stage whose rate of change of its rate is ``a``."""
    w = SIMD_WIDTH
    vs = b[(E_VS + j) * w + i]
    b[(E_KX + j) * w + i] = b[(E_KX + j) * w + i] + weight * vs
    b[(E_KV + j) * w + i] = b[(E_KV + j) * w + i] + weight * a
    b[(E_XS + j) * w + i] = b[(E_X + j) * w + i] + c * vs
    b[(E_VS + j) * w + i] = b[(E_V + j) * w + i] + c * a


@njit(**_LLVM_INLINE)
def _row12(b, row0, i):
    """(q 9-tuple, P 3-tuple) of column i of a 12-row group."""
    w = SIMD_WIDTH
    return (
        (b[row0 * w + i], b[(row0 + 1) * w + i], b[(row0 + 2) * w + i], b[(row0 + 3) * w + i],
         b[(row0 + 4) * w + i], b[(row0 + 5) * w + i], b[(row0 + 6) * w + i], b[(row0 + 7) * w + i],
         b[(row0 + 8) * w + i]),
        (b[(row0 + 9) * w + i], b[(row0 + 10) * w + i], b[(row0 + 11) * w + i]),
    )


@njit(**_LLVM_INLINE)
def _stage_loop(b, actuated, shared, stage):
    """One RK4 stage of every state of the block: :func:`~cpmmc_gym.elastic.accelerations_inline` and its update.

    As :func:`cpmmc_gym.closed_form._block_loop`: the stage's coefficients
    come from row E_COEF as plain factors; all SIMD_WIDTH columns run; rows
    6-8 of the 12-row groups hold zeros in the 6-input model and are not
    updated there.  Also writes the evaluation's tensions and stretches
    (rows E_T, E_DL) and folds its code into row E_CODE (an earlier failure
    is kept).  The rope constants (row E_E, one rope for the block) and,
    with ``shared`` (compile-time), the plant constants of column 0 are read
    once before the loop, so that LLVM keeps them in registers and folds
    what depends on them alone; otherwise the plant constants per state.
    The two variants are the same arithmetic, which LLVM may regroup
    differently under 'reassoc': they agree to rounding, not bit for bit
    (``tests/test_elastic_chunk.py``).
    """
    w = SIMD_WIDTH
    weight = b[E_COEF * w + 2 * stage]
    c = b[E_COEF * w + 2 * stage + 1]
    e = RopeConstants(b[E_E * w], b[E_E * w + 1], b[E_E * w + 2], b[E_E * w + 3], b[E_E * w + 4])
    k_block = block_constants(b, E_K, 0)
    for i in range(w):
        q, P = _row12(b, E_XS, i)
        v, Pd = _row12(b, E_VS, i)
        f = (
            b[E_FS * w + i], b[(E_FS + 1) * w + i], b[(E_FS + 2) * w + i], b[(E_FS + 3) * w + i],
            b[(E_FS + 4) * w + i], b[(E_FS + 5) * w + i], b[(E_FS + 6) * w + i], b[(E_FS + 7) * w + i],
            b[(E_FS + 8) * w + i],
        )
        k = k_block if shared else block_constants(b, E_K, i)
        acc, pacc, t, dl, code = accelerations_inline(q, v, P, Pd, f, b[E_MASS * w + i], k, e, actuated)
        _update(b, i, 0, acc[0], weight, c)
        _update(b, i, 1, acc[1], weight, c)
        _update(b, i, 2, acc[2], weight, c)
        _update(b, i, 3, acc[3], weight, c)
        _update(b, i, 4, acc[4], weight, c)
        _update(b, i, 5, acc[5], weight, c)
        if actuated:  # rows 6-8 of the 6-input model stay zero: no update
            _update(b, i, 6, acc[6], weight, c)
            _update(b, i, 7, acc[7], weight, c)
            _update(b, i, 8, acc[8], weight, c)
        _update(b, i, 9, pacc[0], weight, c)
        _update(b, i, 10, pacc[1], weight, c)
        _update(b, i, 11, pacc[2], weight, c)
        b[E_T * w + i] = t[0]
        b[(E_T + 1) * w + i] = t[1]
        b[(E_T + 2) * w + i] = t[2]
        b[E_DL * w + i] = dl[0]
        b[(E_DL + 1) * w + i] = dl[1]
        b[(E_DL + 2) * w + i] = dl[2]
        old = b[E_CODE * w + i]
        b[E_CODE * w + i] = _where(old == 0.0, code_as_float(code), old)


def _stage(ptr, actuated, stage):
    """:func:`_stage_loop` on the block scratch at ``ptr``, one loop per variant (6 or 9 inputs, one plant
    for the block or one per state)."""
    b = carray(ptr, (E_ROWS * SIMD_WIDTH,))
    shared = b[E_SHARED * SIMD_WIDTH] != 0.0
    if actuated:  # bool(1), bool(0): see closed_form.block_rk4_stage
        if shared:
            _stage_loop(b, bool(1), bool(1), stage)
        else:
            _stage_loop(b, bool(1), bool(0), stage)
    elif shared:
        _stage_loop(b, bool(0), bool(1), stage)
    else:
        _stage_loop(b, bool(0), bool(0), stage)


_STAGE_SIGNATURE = types.void(types.CPointer(types.float64), types.boolean, types.intp)
_STAGE_SYMBOL = "cpmmc_gym_elastic_batch_stage_v3"
_stage_call = types.ExternalFunction(_STAGE_SYMBOL, _STAGE_SIGNATURE)


@njit(**_LLVM_INLINE)
def _grid_point(b, first):
    """Peaks and slack -> taut counts from the tensions and stretches of rows E_T, E_DL at a grid point.

    :func:`cpmmc_gym.elastic.control_step`'s bookkeeping: peak = max(peak, T);
    a rope slack at the previous grid point and taut now snaps (not at the
    step's first point, ``first``); slack = (stretch <= 0).
    """
    w = SIMD_WIDTH
    m = 3 * w  # the three ropes' rows are contiguous
    for i in range(m):
        b[E_PEAK * w + i] = max(b[E_PEAK * w + i], b[E_T * w + i])
        dl = b[E_DL * w + i]
        snap = (b[E_SLACK * w + i] != 0.0) & (dl > 0.0) & (not first)
        b[E_SNAPS * w + i] = b[E_SNAPS * w + i] + _where(snap, 1.0, 0.0)
        b[E_SLACK * w + i] = _where(dl <= 0.0, 1.0, 0.0)


def _substep(ptr, h, actuated, first):
    """One RK4 sub-step of length h of every state of the block: :func:`cpmmc_gym.elastic.rk4_substep`.

    Four stages (:func:`_stage`), weights 1, 2, 2, 1 and c = h/2, h/2, h, the
    force tau + d(t), tau + d(t + h/2) (stages 2, 3), tau + d(t + h); the
    first stage's tensions update the grid-point bookkeeping
    (:func:`_grid_point`; ``first``: the step's first sub-step).  A state
    whose code is not 0, before or after, keeps (E_X, E_V).
    """
    b = carray(ptr, (E_ROWS * SIMD_WIDTH,))
    w = SIMD_WIDTH
    m = 12 * w  # a 12-row group's rows are contiguous: one flat loop
    m9 = 9 * w
    for i in range(m):
        b[E_XS * w + i] = b[E_X * w + i]
        b[E_VS * w + i] = b[E_V * w + i]
        b[E_KX * w + i] = 0.0
        b[E_KV * w + i] = 0.0
    for i in range(m9):
        b[E_FS * w + i] = b[E_TAU * w + i] + b[E_D0 * w + i]
    o = E_COEF * w
    for stage in range(4):
        b[o + 2 * stage] = 2.0 if (stage == 1) | (stage == 2) else 1.0
        b[o + 2 * stage + 1] = h if stage == 2 else 0.5 * h
    for stage in range(4):
        _stage_call(ptr, actuated, stage)
        if stage == 0:
            _grid_point(b, first)
            for i in range(m9):
                b[E_FS * w + i] = b[E_TAU * w + i] + b[E_DM * w + i]
        elif stage == 2:
            for i in range(m9):
                b[E_FS * w + i] = b[E_TAU * w + i] + b[E_D1 * w + i]
    h6 = h / 6.0
    for i in range(m):
        b[E_XS * w + i] = b[E_X * w + i] + h6 * b[E_KX * w + i]
        b[E_VS * w + i] = b[E_V * w + i] + h6 * b[E_KV * w + i]
    for i in range(SIMD_WIDTH):
        zero = 0.0  # 0 iff every entry is finite (cpmmc_gym.finite)
        for j in range(12):
            zero = zero + zero_if_finite(b[(E_XS + j) * w + i]) + zero_if_finite(b[(E_VS + j) * w + i])
        old = b[E_CODE * w + i]
        code = old if old != 0.0 else (0.0 if zero == 0.0 else float(NON_FINITE))
        b[E_CODE * w + i] = code
        ok = code == 0.0
        for j in range(12):
            b[(E_X + j) * w + i] = b[(E_XS + j) * w + i] if ok else b[(E_X + j) * w + i]
            b[(E_V + j) * w + i] = b[(E_VS + j) * w + i] if ok else b[(E_V + j) * w + i]


def _step_end(ptr, actuated):
    """The step's end: one evaluation at the final state (E_X, E_V) for its tensions and stretches (rows
    E_T, E_DL), without touching the codes, then the last grid point's bookkeeping."""
    b = carray(ptr, (E_ROWS * SIMD_WIDTH,))
    w = SIMD_WIDTH
    m = 12 * w
    for i in range(m):
        b[E_XS * w + i] = b[E_X * w + i]
        b[E_VS * w + i] = b[E_V * w + i]
    for i in range(w):  # the evaluation's own code is not the step's (control_step reads no code here)
        b[E_SAVED * w + i] = b[E_CODE * w + i]
    b[E_COEF * w + 2 * _END_STAGE] = 0.0
    b[E_COEF * w + 2 * _END_STAGE + 1] = 0.0
    _stage_call(ptr, actuated, _END_STAGE)
    for i in range(w):
        b[E_CODE * w + i] = b[E_SAVED * w + i]
    _grid_point(b, np.bool_(False))  # not a literal: _grid_point's one specialization


_SUBSTEP_SIGNATURE = types.void(types.CPointer(types.float64), types.float64, types.boolean, types.boolean)
_SUBSTEP_SYMBOL = "cpmmc_gym_elastic_batch_substep_v3"
_substep_call = types.ExternalFunction(_SUBSTEP_SYMBOL, _SUBSTEP_SIGNATURE)

_END_SIGNATURE = types.void(types.CPointer(types.float64), types.boolean)
_END_SYMBOL = "cpmmc_gym_elastic_batch_step_end_v3"
_step_end_call = types.ExternalFunction(_END_SYMBOL, _END_SIGNATURE)

#: the C callables once made (kept alive: their code must outlive every kernel that calls it)
_CALLABLES: list = []
_PREPARE_LOCK = threading.Lock()


def prepare_block_kernels() -> None:
    """Compile (or load from numba's cache) the block C callables and register their symbols; idempotent.

    Lazy on purpose: a cold compile of these costs several seconds, which
    ``import cpmmc_gym`` would otherwise pay for every rigid-plant user.  The
    symbols must be registered before any kernel that calls
    :func:`elastic_chunk` is compiled or loaded from the cache, so the
    elastic plant's batch users call this first: :class:`CPMMCVectorEnv`
    with ``cable="elastic"`` and :class:`~cpmmc_gym.elastic_model.ElasticCPMMCModel`
    (and a numba kernel of your own that calls :func:`elastic_chunk`).
    """
    if len(_CALLABLES) == 3:
        return
    with _PREPARE_LOCK:  # all three or none seen as made: a failed or concurrent first call is redone
        if len(_CALLABLES) == 3:
            return
        made = []
        # in dependency order: the sub-step and the step's end call the stage by its symbol
        for fn, signature, symbol in ((_stage, _STAGE_SIGNATURE, _STAGE_SYMBOL),
                                      (_substep, _SUBSTEP_SIGNATURE, _SUBSTEP_SYMBOL),
                                      (_step_end, _END_SIGNATURE, _END_SYMBOL)):
            c = cfunc(signature, **FAST_CFUNC_OPTIONS)(fn)
            add_symbol(symbol, c.address)
            made.append(c)
        _CALLABLES[:] = made


@njit(**FAST_JIT_OPTIONS)
def elastic_chunk(x, v, P, Pd, tau, dist, mass, kc, rope, status, actuated, h, n_substeps, ropes, b) -> None:
    """One control step of ``n_substeps`` RK4 sub-steps of a chunk of elastic states, vectorised over them.

    The batch form of :func:`cpmmc_gym.elastic.control_step`, callable from
    numba kernels (a thread of the vector env runs one chunk).

    Parameters
    ----------
    x, v : (9, C) or (dof, C) float64 arrays
        q and q_dot (rows 6-8, if any, unused in the 6-input model), updated in place.
    P, Pd : (3, C) float64 arrays
        Load position and velocity, updated in place.
    tau : (9, C) or (dof, C) float64 array
        Generalized force per state, held over the step.
    dist : (2 n_substeps + 1, 9 or dof, C) float64 array
        Disturbance per state at the stage times.
    mass : (C,) float64 array
        Payload mass per state [kg].
    kc : (N_CONST, C) or (N_CONST, 1) float64 array
        Plant constants (:func:`cpmmc_gym.integrator.fill_constants`) per state, or one plant for all.
    rope : array
        :meth:`CPMMCParams.rope_vector`, one rope for every state.
    status : (C,) int64 array
        In: a state with status != 0 is carried unchanged.  Out: 0 or the first failure's code.
    actuated : bool
    h : float
        Sub-step [s].
    n_substeps : int
    ropes : (N_ROPE_ROWS, 3, C) float64 array
        Receives :func:`~cpmmc_gym.elastic.control_step`'s rope report: the
        end tensions and stretches, the peak tensions and the snap counts
        (rows ``ROPE_*``).
    b : (ELASTIC_SCRATCH,) float64 array
        The block scratch, zeros before its first use (``np.zeros(ELASTIC_SCRATCH)``): its zeros
        are the l_c rows of the 6-input model, which the step never writes.  The unused columns
        of a last, partial block hold what an earlier block left there (zeros in a new scratch);
        each column is computed on its own.  Reuse it only for calls of one model
        (``actuated``), as :func:`cpmmc_gym.integrator.rk4_chunk`'s.
    """
    w = SIMD_WIDTH
    n_cols = x.shape[1]
    dof = 9 if actuated else 6
    # the same for every block of the chunk: its one rope, and whether its states share one plant
    rc = rope_constants(rope)
    for r in range(N_ROPE_CONST):
        b[E_E * w + r] = rc[r]
    b[E_SHARED * w] = 1.0 if kc.shape[1] == 1 else 0.0
    for c0 in range(0, n_cols, w):
        n = min(w, n_cols - c0)
        _gather_rows(x, dof, b, E_X, c0, n, w)
        _gather_rows(P, 3, b, E_X + 9, c0, n, w)
        _gather_rows(v, dof, b, E_V, c0, n, w)
        _gather_rows(Pd, 3, b, E_V + 9, c0, n, w)
        _gather_rows(tau, dof, b, E_TAU, c0, n, w)
        _gather_constants(kc, b, E_K, c0, n, w)
        for i in range(w):
            b[E_MASS * w + i] = mass[c0 + i] if i < n else 1.0
            b[E_CODE * w + i] = float(status[c0 + i]) if i < n else 0.0
        for r in range(3 * 3):  # peaks, snaps and slack flags start at 0
            for i in range(w):
                b[(E_PEAK + r) * w + i] = 0.0
        for s in range(n_substeps):
            _gather_rows(dist[2 * s], dof, b, E_D0, c0, n, w)
            _gather_rows(dist[2 * s + 1], dof, b, E_DM, c0, n, w)
            _gather_rows(dist[2 * s + 2], dof, b, E_D1, c0, n, w)
            _substep_call(b.ctypes, h, actuated, s == 0)
        _step_end_call(b.ctypes, actuated)
        _scatter_rows(b, E_X, w, x, dof, c0, n)
        _scatter_rows(b, E_X + 9, w, P, 3, c0, n)
        _scatter_rows(b, E_V, w, v, dof, c0, n)
        _scatter_rows(b, E_V + 9, w, Pd, 3, c0, n)
        for i in range(n):
            status[c0 + i] = int(b[E_CODE * w + i])
            for r in range(3):
                ropes[ROPE_TENSION, r, c0 + i] = b[(E_T + r) * w + i]
                ropes[ROPE_STRETCH, r, c0 + i] = b[(E_DL + r) * w + i]
                ropes[ROPE_PEAK_TENSION, r, c0 + i] = b[(E_PEAK + r) * w + i]
                ropes[ROPE_SNAPS, r, c0 + i] = b[(E_SNAPS + r) * w + i]


# ---------------------------------------------------------------- batch
@njit(**FAST_JIT_OPTIONS)
def _soa_part_step(q, qdot, P, Pdot, tau, dist, mass, kc, e, actuated, h, n_substeps, q_out, qdot_out, P_out,
                   Pdot_out, ropes, status, c0, c1):
    """States c0 .. c1 - 1 of :func:`elastic_step_soa`: copied into the outputs, then :func:`elastic_chunk` on
    them in place, block by block, with one block scratch (as :func:`cpmmc_gym.integrator.rk4_step_soa`'s parts).

    The chunk kernel runs on views of the caller's arrays (it reads and writes only their dof rows).  A
    disturbance shared by every state (one column) is broadcast into one block's columns, once.
    """
    dof = q.shape[0]
    m = c1 - c0
    _copy_columns(q_out, c0, q, c0, dof, m)  # may alias the inputs: then a copy onto itself
    _copy_columns(qdot_out, c0, qdot, c0, dof, m)
    _copy_columns(P_out, c0, P, c0, 3, m)
    _copy_columns(Pdot_out, c0, Pdot, c0, 3, m)
    for i in range(c0, c1):
        status[i] = 0  # elastic_chunk carries a state whose status is not 0
    b = np.zeros(ELASTIC_SCRATCH)
    shared = dist.shape[2] == 1
    d_block = np.empty((dist.shape[0], dof, SIMD_WIDTH if shared else 0))
    if shared:
        for r in range(dist.shape[0]):
            for j in range(dof):
                for i in range(SIMD_WIDTH):
                    d_block[r, j, i] = dist[r, j, 0]
    for b0 in range(c0, c1, SIMD_WIDTH):
        b1 = min(c1, b0 + SIMD_WIDTH)
        d = d_block[:, :, :b1 - b0] if shared else dist[:, :, b0:b1]
        elastic_chunk(q_out[:, b0:b1], qdot_out[:, b0:b1], P_out[:, b0:b1], Pdot_out[:, b0:b1], tau[:, b0:b1], d,
                      mass[b0:b1], kc, e, status[b0:b1], actuated, h, n_substeps, ropes[:, :, b0:b1], b)


@njit(parallel=True, **FAST_JIT_OPTIONS)
def elastic_step_soa(q, qdot, P, Pdot, tau, dist, mass, p, e, actuated, dt, n_substeps,
                     q_out, qdot_out, P_out, Pdot_out, ropes, status, n_parts=0):
    """:func:`cpmmc_gym.elastic.elastic_step_kernel` on a structure-of-arrays batch: threads over parts of
    the batch, :func:`elastic_chunk` on each.

    q, qdot, tau: (dof, N); P, Pdot: (3, N); dist: (2 n_substeps + 1, dof, N)
    or (2 n_substeps + 1, dof, 1) for one disturbance shared by all states;
    mass: (N,); outputs of the same layouts (may alias the inputs); ropes:
    (N_ROPE_ROWS, 3, N); status: (N,) int64.  ``n_parts``: parts of whole
    SIMD blocks, one per thread (pass ``numba.get_num_threads()``; 0, the
    default, or less: one per block), as :func:`cpmmc_gym.integrator.rk4_step_soa`.
    """
    h = dt / n_substeps
    n = q.shape[1]
    n_parts = part_count(n, n_parts)
    kc = np.empty((N_CONST, 1))
    fill_constants(p, kc, np.int64(0))  # one plant for the whole batch: one column, broadcast
    for part in prange(n_parts):
        c0, c1 = part_bounds(part, n_parts, n)
        _soa_part_step(q, qdot, P, Pdot, tau, dist, mass, kc, e, actuated, h, n_substeps, q_out, qdot_out, P_out,
                       Pdot_out, ropes, status, c0, c1)
