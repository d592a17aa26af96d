"""The kernels' finiteness test under their fastmath flags (cpmmc_gym.finite)."""

import math

import numpy as np
from numba import njit

from cpmmc_gym._jit import FAST_JIT_OPTIONS
from cpmmc_gym.finite import is_finite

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
