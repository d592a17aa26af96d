"""A finiteness test that survives the kernels' fastmath flags.

numba lowers ``math.isfinite(x)`` as ``(x - x) == (x - x)`` (ordered), which
LLVM folds to True under 'reassoc' with 'nsz' (x - x becomes 0): with the
flags of :data:`cpmmc_gym._jit.FAST_JIT_OPTIONS` a NaN or an infinity would
pass as finite.  A comparison of |x| with the largest double cannot be
folded without 'nnan'/'ninf' (an unordered compare is False for NaN), so
every kernel tests finiteness with :func:`is_finite`.

Many values at once: x * 0.0 is +-0 for a finite x and NaN for NaN or +-Inf,
and LLVM cannot fold it to 0 without 'nnan'/'ninf'; NaN survives every sum.
So :func:`all_finite9` and :func:`all_finite3` compare one sum of such
products with 0: one multiply-add per value and one compare, where
:func:`is_finite` per value costs an and, a compare and an and.  The
'reassoc' flag lets LLVM factor the sum into (x_0 + ... + x_n) * 0.0, so a
set of finite values whose sum overflows (beyond 1.8e308) also counts as not
finite; no state of the plant comes within hundreds of orders of magnitude
of that, and such a state would fail its other checks anyway.
"""

from __future__ import annotations

import sys

from numba import njit

from ._jit import FAST_JIT_OPTIONS

#: the largest finite double
FLOAT_MAX = sys.float_info.max


@njit(inline="always", **FAST_JIT_OPTIONS)
def is_finite(x) -> bool:
    """True if ``x`` is neither NaN nor infinite (fastmath-safe; see the module docstring)."""
    return abs(x) <= FLOAT_MAX


@njit(inline="always", **FAST_JIT_OPTIONS)
def zero_if_finite(x) -> float:
    """``x * 0.0``: +-0 if ``x`` is finite, NaN if not; sums of these are 0 iff all are finite (module docstring)."""
    return x * 0.0


@njit(inline="always", **FAST_JIT_OPTIONS)
def all_finite9(x) -> bool:
    """True if every entry of the 9-tuple ``x`` is finite (one compare; see the module docstring)."""
    z = (zero_if_finite(x[0]) + zero_if_finite(x[1]) + zero_if_finite(x[2]) + zero_if_finite(x[3])
         + zero_if_finite(x[4]) + zero_if_finite(x[5]) + zero_if_finite(x[6]) + zero_if_finite(x[7])
         + zero_if_finite(x[8]))
    return z == 0.0


@njit(inline="always", **FAST_JIT_OPTIONS)
def all_finite3(x) -> bool:
    """True if every entry of the 3-tuple ``x`` is finite (one compare; see the module docstring)."""
    return (zero_if_finite(x[0]) + zero_if_finite(x[1]) + zero_if_finite(x[2])) == 0.0
