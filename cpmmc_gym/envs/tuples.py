"""Writes of the env kernels' 9-tuples into the batch arrays, with compile-time tuple indices.

The env kernels hold one env's q-space quantities (q, q_dot, tau, the
disturbance) as 9-tuples; the 6-input model uses the first six entries.
numba indexes a tuple with a run-time index (``x[j]`` in
``for j in range(dof)``, ``dof`` known only at run time) through a jump
table, one indirect branch per access, and LLVM cannot turn such a loop
into straight-line stores.  These helpers write the entries out one by
one, so every tuple index is a constant.  They are inlined by numba
(:data:`layouts.ENV_INLINE_OPTIONS`): no call, no reference count.  The
(dof, N) structure-of-arrays form is :func:`cpmmc_gym.closed_form.store_column`.
"""

from __future__ import annotations

from numba import njit

from .layouts import ENV_INLINE_OPTIONS

__all__ = ["put_row", "put_row3", "put_column", "mul9"]


@njit(**ENV_INLINE_OPTIONS)
def put_row(a, i, c0, x, actuated):
    """``a[i, c0 + j] = x[j]`` for j < dof (6, or 9 with ``actuated``); ``a`` 2-D."""
    a[i, c0] = x[0]
    a[i, c0 + 1] = x[1]
    a[i, c0 + 2] = x[2]
    a[i, c0 + 3] = x[3]
    a[i, c0 + 4] = x[4]
    a[i, c0 + 5] = x[5]
    if actuated:
        a[i, c0 + 6] = x[6]
        a[i, c0 + 7] = x[7]
        a[i, c0 + 8] = x[8]


@njit(**ENV_INLINE_OPTIONS)
def put_row3(a, k, i, c0, x, actuated):
    """``a[k, i, c0 + j] = x[j]`` for j < dof; ``a`` 3-D (a time-major trial log)."""
    a[k, i, c0] = x[0]
    a[k, i, c0 + 1] = x[1]
    a[k, i, c0 + 2] = x[2]
    a[k, i, c0 + 3] = x[3]
    a[k, i, c0 + 4] = x[4]
    a[k, i, c0 + 5] = x[5]
    if actuated:
        a[k, i, c0 + 6] = x[6]
        a[k, i, c0 + 7] = x[7]
        a[k, i, c0 + 8] = x[8]


@njit(**ENV_INLINE_OPTIONS)
def put_column(a, row, i, x, actuated):
    """``a[row, j, i] = x[j]`` for j < dof; ``a`` (2, W, N), the structure-of-arrays state.

    :func:`cpmmc_gym.closed_form.store_column` on ``a[row]`` without making that view: in numba a
    view costs a reference-count increment and decrement, twice per env and step here.
    """
    a[row, 0, i] = x[0]
    a[row, 1, i] = x[1]
    a[row, 2, i] = x[2]
    a[row, 3, i] = x[3]
    a[row, 4, i] = x[4]
    a[row, 5, i] = x[5]
    if actuated:
        a[row, 6, i] = x[6]
        a[row, 7, i] = x[7]
        a[row, 8, i] = x[8]


@njit(**ENV_INLINE_OPTIONS)
def mul9(x, y):
    """The entrywise product of two 9-tuples."""
    return (x[0] * y[0], x[1] * y[1], x[2] * y[2], x[3] * y[3], x[4] * y[4], x[5] * y[5], x[6] * y[6],
            x[7] * y[7], x[8] * y[8])
