"""The kernels' finiteness test under their fastmath flags (cpmmc_gym.finite)."""

import math

import numpy as np
from numba import njit

from cpmmc_gym._jit import FAST_JIT_OPTIONS
from cpmmc_gym.finite import all_finite3, all_finite9, is_finite

_OPTS = dict(FAST_JIT_OPTIONS, cache=False)


@njit(**_OPTS)
def _clip_or_zero(out, x, offset):
    # the pattern of the observation kernel: a value computed in the kernel, then clipped or zeroed
    for c in range(x.shape[0]):
        v = offset - x[c]
        out[c] = min(max(v, -1.0), 1.0) if is_finite(v) else 0.0


@njit(**_OPTS)
def _numba_isfinite(out, x, offset):
    for c in range(x.shape[0]):
        v = offset - x[c]
        out[c] = min(max(v, -1.0), 1.0) if math.isfinite(v) else 0.0


def test_is_finite_sees_nan_and_inf_under_the_fastmath_flags():
    x = np.array([np.nan, np.inf, -np.inf, 5.0, 0.25])
    out = np.empty(5)
    _clip_or_zero(out, x, 1.0)
    np.testing.assert_array_equal(out, [0.0, 0.0, 0.0, -1.0, 0.75])


def test_why_math_isfinite_is_not_used_in_fast_kernels():
    """numba's math.isfinite is (x - x) == (x - x), which 'reassoc' + 'nsz' fold to True: documents the hazard.

    If a numba/LLVM release stops folding it, this test says so (and is_finite is still correct)."""
    x = np.array([np.nan, np.inf])
    out = np.empty(2)
    _numba_isfinite(out, x, 1.0)
    assert not np.array_equal(out, [0.0, 0.0])


@njit(**_OPTS)
def _all_finite_rows(x, out9, out3):
    # a loop over states, as in the closed form's SIMD block: LLVM vectorises it under the flags
    for i in range(x.shape[0]):
        out9[i] = all_finite9((x[i, 0], x[i, 1], x[i, 2], x[i, 3], x[i, 4], x[i, 5], x[i, 6], x[i, 7], x[i, 8]))
        out3[i] = all_finite3((x[i, 0], x[i, 1], x[i, 2]))


def test_all_finite_sees_one_bad_entry_among_many():
    """all_finite9/3 (one sum of x * 0 against 0) are False for any NaN or +-Inf entry, True otherwise unless the
    finite entries' sum overflows (documented in cpmmc_gym.finite; no row here does)."""
    rows = [np.linspace(-3.0, 5.0, 9), np.zeros(9), np.full(9, -0.0), np.full(9, 1e-310), np.r_[1e300, np.ones(8)]]
    expected9 = [True] * len(rows)
    for j in range(9):
        for bad in (np.nan, np.inf, -np.inf):
            r = np.ones(9)
            r[j] = bad
            rows.append(r)
            expected9.append(False)
    both = np.ones(9)
    both[[2, 7]] = (np.inf, -np.inf)  # inf - inf: NaN, still not finite
    rows.append(both)
    expected9.append(False)
    x = np.array(rows * 3)  # enough rows for the vectorised loop and its remainder
    out9 = np.empty(len(x), dtype=np.bool_)
    out3 = np.empty(len(x), dtype=np.bool_)
    _all_finite_rows(x, out9, out3)
    np.testing.assert_array_equal(out9, expected9 * 3)
    np.testing.assert_array_equal(out3, np.isfinite(x[:, :3]).all(axis=1))
