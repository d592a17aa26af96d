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

The accelerations are the closed form of :mod:`cpmmc_gym.closed_form`, one
per-state function (:func:`cpmmc_gym.closed_form.accelerations`), run two ways:

* :func:`rk4_step_kernel`, one state on (dof,) arrays (the single env, the
  controllers, :meth:`CPMMCModel.step` on one state), through the per-state
  step :func:`cpmmc_gym.closed_form.rk4_substep`;
* :func:`rk4_chunk`, a chunk of states in structure-of-arrays layout ((9, C)
  or (dof, C) arrays, states along the last axis, per-state plant constants from
  :func:`fill_constants`), vectorised over the states: blocks of SIMD_WIDTH
  states in one flat scratch, an RK4 step per block (:func:`_block_rk4_step`:
  four calls of one stage function, :func:`_block_stage`, the vectorised
  evaluation with the stage's update fused into its loop over the states).  Callable from numba
  kernels; :func:`rk4_step_soa` (the vector path of :meth:`CPMMCModel.step`)
  threads over parts of the batch, one per thread, and runs it on each.

The block step, the stage, the block load motion and the row copies between
the callers' arrays and the blocks (:func:`_copy_rows`) are compiled once
each, as C callables registered under symbol names, and the numba kernels
call them by those names: numba links the code of every njit callee into
each of its callers and optimises and compiles it again there, which for the
vectorised loops costs seconds per caller.

Status codes: those of :mod:`cpmmc_gym.kinematics` plus
:data:`SINGULAR_MASS_MATRIX`; a state that fails keeps the last valid
sub-step's state and the first failure's code.
"""

from __future__ import annotations

import numpy as np
from llvmlite.binding import add_symbol
from numba import carray, cfunc, njit, prange, types

from ._jit import FAST_CFUNC_OPTIONS, FAST_JIT_OPTIONS
from .finite import zero_if_finite

from .closed_form import SINGULAR_MASS_MATRIX  # noqa: F401  (re-exported status code)
from .closed_form import (
    B_CODE,
    B_COEF,
    B_D0,
    B_D1,
    B_DM,
    B_FS,
    B_K,
    B_KV,
    B_KX,
    B_MASS,
    B_TAU,
    B_V,
    B_VS,
    B_SHARED,
    B_X,
    B_XS,
    BLOCK_ROWS,
    M_K,
    M_P,
    M_ROWS,
    M_V,
    M_X,
    N_CONST,
    N_MOTION,
    SIMD_WIDTH,
    block_rk4_stage,
    block_load_motion,
    load_state,
    plant_constants,
    rk4_substep,
    store_state,
)
from .kinematics import NON_FINITE, OK  # noqa: F401  (re-exported status codes)

__all__ = ["rk4_step_kernel", "rk4_step_soa", "rk4_chunk", "load_motion_chunk", "fill_constants", "N_CONST",
           "N_MOTION", "SOA_CHUNK", "RK4_SCRATCH", "MOTION_SCRATCH"]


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
    code = np.int64(OK)  # np.int64: a literal 0 would compile rk4_substep once more (numba types it Literal[int](0))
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


# ------------------------------------------------------- chunk of states
#: states per SIMD block of :func:`rk4_chunk` (kept under this name for callers; :func:`rk4_step_soa`
#: gives each thread a part of whole blocks)
SOA_CHUNK = SIMD_WIDTH


@njit(**FAST_JIT_OPTIONS)
def fill_constants(p: np.ndarray, kc: np.ndarray, col: int) -> None:
    """Write the plant constants of parameter vector ``p`` into column ``col`` of ``kc`` (N_CONST, C).

    ``p`` is :meth:`CPMMCParams.vector`; the rows are the fields of
    :class:`cpmmc_gym.closed_form.PlantConstants`.  Callable from numba
    kernels: a batch whose states have different plants (model error per
    env) fills one column per state, from each state's parameter vector.
    """
    k = plant_constants(p)
    for j in range(N_CONST):
        kc[j, col] = k[j]


def _block_stage(ptr, actuated, stage):
    """:func:`cpmmc_gym.closed_form.block_rk4_stage` on the block scratch at ``ptr``.

    Compiled once as its own C callable and called by symbol from the block
    step (below), so that the vectorised evaluation exists once per variant:
    inlined into the block step's loop over the four stages, LLVM unrolls
    that loop and copies the evaluation four times (four times the code and
    its compile time, no faster).
    """
    block_rk4_stage(carray(ptr, (BLOCK_ROWS * SIMD_WIDTH,)), actuated, stage)


_STAGE_SIGNATURE = types.void(types.CPointer(types.float64), types.boolean, types.intp)
_block_stage_c = cfunc(_STAGE_SIGNATURE, **FAST_CFUNC_OPTIONS)(_block_stage)
_STAGE_SYMBOL = "cpmmc_gym_integrator_block_rk4_stage_v2"
add_symbol(_STAGE_SYMBOL, _block_stage_c.address)
block_stage_call = types.ExternalFunction(_STAGE_SYMBOL, _STAGE_SIGNATURE)


def _block_rk4_step(ptr, h, actuated, width):
    """One RK4 step of length h of the SIMD_WIDTH states of a block scratch: the formulas of
    :func:`cpmmc_gym.closed_form.rk4_substep`, four fused stages.

    ``ptr`` points to the flat (BLOCK_ROWS * SIMD_WIDTH,) scratch of
    :mod:`cpmmc_gym.closed_form` (rows B_*): in, the state (B_X, B_V), the
    force (B_TAU), the disturbance at t, t + h/2, t + h (B_D0, B_DM, B_D1),
    the constants, masses and codes; out, the state and codes.  A state whose
    code is not 0, before or after the step, keeps (B_X, B_V).  ``width``
    (SIMD_WIDTH) is not read: every loop here runs over the whole block, a
    compile-time constant, which is what lets LLVM vectorise them (it must
    see that the rows a loop reads and writes do not overlap).

    Each stage is one call of :func:`_block_stage`
    (:func:`cpmmc_gym.closed_form.block_rk4_stage`: the vectorised
    evaluation with the stage's update fused into it).  Stage coefficients (row
    B_COEF): weights 1, 2, 2, 1 of the sums; the next stage at x + c v_s,
    v + c a_s with c = h/2, h/2, h; the force of stages 2 and 3 is
    tau + d(t + h/2), of stage 4 tau + d(t + h); after the last, the result
    x + h/6 (v_1 + 2 v_2 + 2 v_3 + v_4), v + h/6 (a_1 + 2 a_2 + 2 a_3 + a_4).
    """
    b = carray(ptr, (BLOCK_ROWS * SIMD_WIDTH,))
    w = SIMD_WIDTH
    # one flat loop covers the dof rows of a 9-row group (its rows are contiguous); the 6-input model's
    # rows 6-8 hold zeros that no stage writes, so they are neither copied nor combined
    m = (9 if actuated else 6) * SIMD_WIDTH
    for i in range(m):
        b[B_XS * w + i] = b[B_X * w + i]
        b[B_VS * w + i] = b[B_V * w + i]
        b[B_FS * w + i] = b[B_TAU * w + i] + b[B_D0 * w + i]
        b[B_KX * w + i] = 0.0
        b[B_KV * w + i] = 0.0
    # the stage coefficients (row B_COEF): weights 1, 2, 2, 1 of the sums; c = h/2, h/2, h (the last unused)
    o = B_COEF * w
    for stage in range(4):
        b[o + 2 * stage] = 2.0 if (stage == 1) | (stage == 2) else 1.0
        b[o + 2 * stage + 1] = h if stage == 2 else 0.5 * h
    for stage in range(4):
        block_stage_call(ptr, actuated, stage)
        if stage == 0:  # stages 2 and 3 at t + h/2, stage 4 at t + h
            for i in range(m):
                b[B_FS * w + i] = b[B_TAU * w + i] + b[B_DM * w + i]
        elif stage == 2:
            for i in range(m):
                b[B_FS * w + i] = b[B_TAU * w + i] + b[B_D1 * w + i]
    h6 = h / 6.0
    if actuated:  # the row loops' trip count as a literal: constant, so LLVM unrolls them
        _finish_step(b, h6, 9)
    else:
        _finish_step(b, h6, 6)


@njit(forceinline=True, **FAST_JIT_OPTIONS)
def _finish_step(b, h6, dof):
    """The end of :func:`_block_rk4_step`: the result x + h/6 (v + 2 v2 + 2 v3 + v4),
    v + h/6 (a1 + 2 a2 + 2 a3 + a4) of each state, its status, and the result kept only if it is valid.

    A state whose step failed (or had failed before) keeps (x, v) and its first failure's code.  One loop
    over the states: the result is formed twice, once for the finiteness check and once for the store
    (an FMA each), rather than stored into rows XS, VS and read back, which cost a third of the block
    step's time outside its stages.  The row loops (j) have constant trip counts (``dof`` a literal), so
    LLVM proves every index non-negative and drops numba's negative-index wrap-around, which would keep
    the loops scalar.
    """
    w = SIMD_WIDTH
    for i in range(SIMD_WIDTH):
        zero = 0.0  # 0 iff every entry is finite (cpmmc_gym.finite)
        for j in range(dof):
            zero = (zero + zero_if_finite(b[(B_X + j) * w + i] + h6 * b[(B_KX + j) * w + i])
                    + zero_if_finite(b[(B_V + j) * w + i] + h6 * b[(B_KV + j) * w + i]))
        old = b[B_CODE * w + i]
        code = old if old != 0.0 else (0.0 if zero == 0.0 else float(NON_FINITE))
        b[B_CODE * w + i] = code
        ok = code == 0.0
        for j in range(dof):
            x_new = b[(B_X + j) * w + i] + h6 * b[(B_KX + j) * w + i]
            v_new = b[(B_V + j) * w + i] + h6 * b[(B_KV + j) * w + i]
            b[(B_X + j) * w + i] = x_new if ok else b[(B_X + j) * w + i]
            b[(B_V + j) * w + i] = v_new if ok else b[(B_V + j) * w + i]


# The block step is compiled once, as a C callable registered under a symbol
# name, and the numba kernels call it by that name (``block_rk4_step``):
# numba links the code of every njit callee into each caller and optimises
# and compiles it again there, seconds per caller for the vectorised loop;
# a call by symbol links nothing, and cached callers stay valid.
_BLOCK_STEP_SIGNATURE = types.void(types.CPointer(types.float64), types.float64, types.boolean, types.intp)
_block_rk4_step_c = cfunc(_BLOCK_STEP_SIGNATURE, **FAST_CFUNC_OPTIONS)(_block_rk4_step)
_BLOCK_STEP_SYMBOL = "cpmmc_gym_integrator_block_rk4_step_v3"
add_symbol(_BLOCK_STEP_SYMBOL, _block_rk4_step_c.address)

#: ``block_rk4_step(b.ctypes, h, actuated, SIMD_WIDTH)`` in numba code: :func:`_block_rk4_step` on the scratch ``b``
block_rk4_step = types.ExternalFunction(_BLOCK_STEP_SYMBOL, _BLOCK_STEP_SIGNATURE)


def _block_load_motion(ptr, actuated):
    """:func:`cpmmc_gym.closed_form.block_load_motion` on the flat (M_ROWS * SIMD_WIDTH,) scratch at ``ptr``."""
    block_load_motion(carray(ptr, (M_ROWS * SIMD_WIDTH,)), actuated)


# compiled once and called by symbol, as the block step (above)
_LOAD_MOTION_SIGNATURE = types.void(types.CPointer(types.float64), types.boolean)
_block_load_motion_c = cfunc(_LOAD_MOTION_SIGNATURE, **FAST_CFUNC_OPTIONS)(_block_load_motion)
_LOAD_MOTION_SYMBOL = "cpmmc_gym_integrator_block_load_motion_v1"
add_symbol(_LOAD_MOTION_SYMBOL, _block_load_motion_c.address)
block_load_motion_call = types.ExternalFunction(_LOAD_MOTION_SYMBOL, _LOAD_MOTION_SIGNATURE)


def _copy_rows(dst, dst_start, dst_row_stride, src, src_start, src_row_stride, n_rows, n, broadcast):
    """Rows of float64 elements: dst[dst_start + r dst_row_stride + i] = src[src_start + r src_row_stride + i]
    (``broadcast``: src[src_start + r src_row_stride], one value per row), r < n_rows, i < n.

    The copies between the callers' (R, C) arrays and the SIMD blocks.  Unsigned indices: numba wraps a
    negative signed index around with a select per element, which keeps a copy loop scalar, at several
    cycles per element.  Compiled once as a C callable and called by symbol (below): as an inlined loop the
    vectorised copy would be optimised again in every kernel that calls the chunk kernels, which added
    about a quarter to the cold compile time.
    """
    d = carray(dst, (dst_start + n_rows * dst_row_stride + n,))
    s = carray(src, (src_start + n_rows * src_row_stride + n,))
    if broadcast:
        for r in range(n_rows):
            value = s[np.uint64(src_start + r * src_row_stride)]
            for i in range(n):
                d[np.uint64(dst_start + r * dst_row_stride + i)] = value
    else:
        for r in range(n_rows):
            for i in range(n):
                d[np.uint64(dst_start + r * dst_row_stride + i)] = s[np.uint64(src_start + r * src_row_stride + i)]


_COPY_SIGNATURE = types.void(types.CPointer(types.float64), types.intp, types.intp, types.CPointer(types.float64),
                             types.intp, types.intp, types.intp, types.intp, types.boolean)
_copy_rows_c = cfunc(_COPY_SIGNATURE, **FAST_CFUNC_OPTIONS)(_copy_rows)
_COPY_SYMBOL = "cpmmc_gym_integrator_copy_rows_v1"
add_symbol(_COPY_SYMBOL, _copy_rows_c.address)
copy_rows_call = types.ExternalFunction(_COPY_SYMBOL, _COPY_SIGNATURE)


@njit(inline="always", **FAST_JIT_OPTIONS)
def _copy_columns(dst, dst_c0, src, src_c0, n_rows, n) -> None:
    """dst[j, dst_c0 + i] = src[j, src_c0 + i] for j < n_rows, i < n (2-D float64 arrays): the one row copy.

    Rows whose elements are contiguous on both sides go through :func:`_copy_rows`; other arrays are
    copied element by element.
    """
    if (dst.strides[1] == 8) & (src.strides[1] == 8):
        copy_rows_call(dst.ctypes, dst_c0, dst.strides[0] // 8, src.ctypes, src_c0, src.strides[0] // 8, n_rows, n,
                       False)
    else:
        for j in range(n_rows):
            for i in range(n):
                dst[j, dst_c0 + i] = src[j, src_c0 + i]


@njit(inline="always", **FAST_JIT_OPTIONS)
def _block_rows(b, row0, n_rows, w):
    """Rows row0 .. row0 + n_rows - 1 of the flat block scratch ``b`` (rows of ``w`` states) as a 2-D view."""
    return b.reshape((b.shape[0] // w, w))[row0:row0 + n_rows]


@njit(inline="always", **FAST_JIT_OPTIONS)
def _gather_rows(src, n_rows, b, row0, c0, n, w) -> None:
    """Copy columns c0 .. c0 + n of rows 0 .. n_rows - 1 of ``src`` (R, C) into block rows row0 .. of ``b``."""
    _copy_columns(_block_rows(b, row0, n_rows, w), 0, src, c0, n_rows, n)


@njit(inline="always", **FAST_JIT_OPTIONS)
def _scatter_rows(b, row0, w, dst, n_rows, c0, n) -> None:
    """The inverse of :func:`_gather_rows`: block rows row0 .. row0 + n_rows - 1 of ``b`` into columns c0 .. c0 + n of ``dst``."""
    _copy_columns(dst, c0, _block_rows(b, row0, n_rows, w), 0, n_rows, n)


@njit(inline="always", **FAST_JIT_OPTIONS)
def _gather_constants(kc, b, row0, c0, n, w) -> None:
    """The plant constants of columns c0 .. c0 + n into block rows row0 .. row0 + N_CONST - 1 of ``b``.

    ``kc`` is (N_CONST, C), one column per state, or (N_CONST, 1), one plant for every state: then its
    column is broadcast (stores only; the caller need not copy it per state).
    """
    if kc.shape[1] == 1:
        copy_rows_call(b.ctypes, row0 * w, w, kc.ctypes, 0, kc.strides[0] // 8, N_CONST, n, True)
    else:
        _gather_rows(kc, N_CONST, b, row0, c0, n, w)


#: size of :func:`rk4_chunk`'s block scratch ``b`` (float64 entries): the rows of one block of SIMD_WIDTH states
RK4_SCRATCH = BLOCK_ROWS * SIMD_WIDTH
#: size of :func:`load_motion_chunk`'s block scratch ``b``
MOTION_SCRATCH = M_ROWS * SIMD_WIDTH


@njit(**FAST_JIT_OPTIONS)
def load_motion_chunk(x, v, kc, actuated, out, b) -> None:
    """:func:`cpmmc_gym.closed_form.load_motion` of a chunk of states, vectorised over the states.

    The batch form of the per-state function, callable from numba kernels
    (the vector env's report on its chunk of envs, :mod:`cpmmc_gym.envs.transition`).

    Parameters
    ----------
    x, v : (9, C) float64 arrays
        Coordinates and velocities (rows 6-8 are not read in the 6-input model).
    kc : (N_CONST, C) or (N_CONST, 1) float64 array
        Plant constants per state (:func:`fill_constants`), or one column for every state.
    actuated : bool
        9-input model.
    out : (N_MOTION, C) float64 array
        Receives per state P (rows 0-2), P_dot (3-5), the tips A_0, A_1, A_2
        (6-14), the headings' cos and sin (15-20) and the status (row 21,
        as a float), the results of ``load_motion``.
    b : (MOTION_SCRATCH,) float64 array
        The block scratch, zeros before its first use (``np.zeros(MOTION_SCRATCH)``).  Only the
        rows of the model's dof are written, so the rows of l_c stay zero in the 6-input model:
        reuse a scratch only for calls of one model (``actuated``), as :func:`rk4_chunk`'s.
    """
    w = SIMD_WIDTH
    dof = 9 if actuated else 6
    n_cols = x.shape[1]
    for c0 in range(0, n_cols, w):  # rows dof..8 of the block stay zero
        n = min(w, n_cols - c0)
        _gather_rows(x, dof, b, M_X, c0, n, w)
        _gather_rows(v, dof, b, M_V, c0, n, w)
        _gather_constants(kc, b, M_K, c0, n, w)
        block_load_motion_call(b.ctypes, actuated)
        _scatter_rows(b, M_P, w, out, N_MOTION, c0, n)


@njit(**FAST_JIT_OPTIONS)
def rk4_chunk(x, v, tau, dist, mass, kc, status, actuated, h, n_substeps, b) -> None:
    """``n_substeps`` RK4 steps of length ``h`` of a chunk of states, vectorised over the states.

    The batch form of :func:`rk4_step_kernel`, callable from numba kernels
    (a thread of the vector env runs one chunk).  The states are processed in
    blocks of SIMD_WIDTH (:func:`_block_rk4_step`); the physics is the one
    per-state :func:`cpmmc_gym.closed_form.accelerations`, inlined into the
    loop over the states of a block
    (:func:`cpmmc_gym.closed_form.block_rk4_stage`).

    Parameters
    ----------
    x, v : (9, C) or (dof, C) float64 arrays
        Coordinates and velocities of C states (rows 0-5 in the 6-input
        model; rows 6-8, if any, unused there), updated in place.
    tau : (9, C) or (dof, C) float64 array
        Generalized force per state, held over the step.
    dist : (2 * n_substeps + 1, 9 or dof, C) float64 array or None
        Disturbance per state at the stage times t0 + k h / 2; None for none.
    mass : (C,) float64 array
        Payload mass per state [kg].
    kc : (N_CONST, C) or (N_CONST, 1) float64 array
        Plant constants per state, one column per state, filled by the
        caller with :func:`fill_constants` (so states may have different
        plants); or one column, the one plant of every state.
    status : (C,) int64 array
        In: a state with status != 0 is carried unchanged.  Out: 0, or the
        first failure's code; a state whose step fails keeps its last valid
        sub-step's state (as :func:`rk4_step_kernel`).
    actuated : bool
        9-input model.
    h : float
        RK4 step [s].
    n_substeps : int
        Number of RK4 steps.
    b : (RK4_SCRATCH,) float64 array
        The block scratch, zeros before its first use (``np.zeros(RK4_SCRATCH)``).  Its zeros
        are an absent disturbance and the l_c rows of the 6-input model, and the step never
        writes those rows.  The unused columns of a last, partial block hold what an earlier
        block left there (zeros in a new scratch); each column is computed on its own, so they
        change nothing in the used ones.  So a
        caller may reuse one scratch for all its calls of one model (``actuated``) that all
        pass a disturbance array or all pass None: the vector env keeps one per chunk of envs,
        and a step allocates nothing (``np.zeros`` of a block is a 64 kB memset per call).
    """
    w = SIMD_WIDTH
    n_cols = x.shape[1]
    dof = 9 if actuated else 6
    # rows dof..8 are never written in the 6-input model (the caller's may hold anything)
    b[B_SHARED * w] = 1.0 if kc.shape[1] == 1 else 0.0  # the same for every block of the chunk
    for c0 in range(0, n_cols, w):
        n = min(w, n_cols - c0)
        _gather_rows(x, dof, b, B_X, c0, n, w)
        _gather_rows(v, dof, b, B_V, c0, n, w)
        _gather_rows(tau, dof, b, B_TAU, c0, n, w)
        _gather_constants(kc, b, B_K, c0, n, w)
        for i in range(n):
            b[B_MASS * w + i] = mass[c0 + i]
            b[B_CODE * w + i] = float(status[c0 + i])
        for s in range(n_substeps):
            if dist is not None:
                _gather_rows(dist[2 * s], dof, b, B_D0, c0, n, w)
                _gather_rows(dist[2 * s + 1], dof, b, B_DM, c0, n, w)
                _gather_rows(dist[2 * s + 2], dof, b, B_D1, c0, n, w)
            block_rk4_step(b.ctypes, h, actuated, w)
        _scatter_rows(b, B_X, w, x, dof, c0, n)
        _scatter_rows(b, B_V, w, v, dof, c0, n)
        for i in range(n):
            status[c0 + i] = int(b[B_CODE * w + i])


# ---------------------------------------------------------------- batch
@njit(inline="always", **FAST_JIT_OPTIONS)
def part_count(n: int, n_parts: int) -> int:
    """Parts of whole SIMD blocks a batch of ``n`` states is split into: ``n_parts`` (one per thread), at most
    one per block; ``n_parts`` <= 0: one per block.  The split of :func:`rk4_step_soa` and
    :func:`cpmmc_gym.elastic_batch.elastic_step_soa`."""
    n_blocks = (n + SIMD_WIDTH - 1) // SIMD_WIDTH
    return n_blocks if n_parts <= 0 else min(n_blocks, n_parts)


@njit(inline="always", **FAST_JIT_OPTIONS)
def part_bounds(part: int, n_parts: int, n: int) -> tuple[int, int]:
    """States c0 .. c1 - 1 of part ``part`` of ``n_parts`` (:func:`part_count`): whole SIMD blocks, as many in
    every part as can be, the batch's last (partial) block in the last part."""
    n_blocks = (n + SIMD_WIDTH - 1) // SIMD_WIDTH
    return (part * n_blocks // n_parts) * SIMD_WIDTH, min(n, ((part + 1) * n_blocks // n_parts) * SIMD_WIDTH)


@njit(**FAST_JIT_OPTIONS)
def _soa_part_step(q, qdot, tau, dist, mass, kc, actuated, h, n_substeps, q_out, qdot_out, status, c0, c1):
    """States c0 .. c1 - 1 of :func:`rk4_step_soa`: copied into the outputs, then :func:`rk4_chunk` on them in place.

    The chunk kernel runs on views of the caller's arrays (it reads and writes only their dof rows), so
    nothing is allocated but the one block scratch of the part.
    """
    dof = q.shape[0]
    m = c1 - c0
    _copy_columns(q_out, c0, q, c0, dof, m)  # may alias q: then a copy onto itself
    _copy_columns(qdot_out, c0, qdot, c0, dof, m)
    for i in range(c0, c1):
        status[i] = OK  # rk4_chunk carries a state whose status is not 0
    b = np.zeros(RK4_SCRATCH)
    if dist is None:
        rk4_chunk(q_out[:, c0:c1], qdot_out[:, c0:c1], tau[:, c0:c1], None, mass[c0:c1], kc, status[c0:c1], actuated,
                  h, n_substeps, b)
    else:
        rk4_chunk(q_out[:, c0:c1], qdot_out[:, c0:c1], tau[:, c0:c1], dist[:, :, c0:c1], mass[c0:c1], kc,
                  status[c0:c1], actuated, h, n_substeps, b)


@njit(parallel=True, **FAST_JIT_OPTIONS)
def rk4_step_soa(q, qdot, tau, dist, mass, p, actuated, dt, n_substeps, q_out, qdot_out, status, n_parts=0):
    """:func:`rk4_step_kernel` on a batch in structure-of-arrays layout: threads over parts, :func:`rk4_chunk` each.

    Parameters
    ----------
    q, qdot, tau : (dof, N) arrays
        States along the last, contiguous axis.
    dist : (2 * n_substeps + 1, dof, N) array or None
        Per-state disturbance at the stage times; None for no disturbance.
    mass : (N,) array
        Payload mass per state [kg].
    p : (N_PARAMS,) array
        :meth:`CPMMCParams.vector`, the same plant for every state.
    q_out, qdot_out : (dof, N) arrays
        Receive the states at t0 + dt (may alias q, qdot).
    status : (N,) int64 array
        Receives each state's status code.
    n_parts : int, optional
        Parts the batch is split into, one per thread: pass
        ``numba.get_num_threads()`` (as :meth:`CPMMCModel.step` does).  0
        (the default) or less gives one part per SIMD block (the finest
        split); more parts than blocks, one per block.

    Each part is whole SIMD blocks (:func:`_soa_part_step`): it makes one
    block scratch (a 64 kB memset) and runs its blocks on views of the
    caller's arrays.  (One block per part, each with arrays and a scratch of
    its own, spent about a quarter of the time in allocations, memsets and
    copies.)  The caller passes the thread count because ``get_num_threads``
    inside the kernel would keep numba from caching it.
    """
    h = dt / n_substeps
    n = q.shape[1]
    n_parts = part_count(n, n_parts)
    kc = np.empty((N_CONST, 1))
    fill_constants(p, kc, np.int64(0))  # one plant for the whole batch: one column, broadcast
    for part in prange(n_parts):
        c0, c1 = part_bounds(part, n_parts, n)
        _soa_part_step(q, qdot, tau, dist, mass, kc, actuated, h, n_substeps, q_out, qdot_out, status, c0, c1)
