"""A finiteness test that survives the kernels' fastmath flags.

numba lowers ``math.isfinite(x)`` as ``(x - x) == (x - x)`` (ordered), which
LLVM folds to True under 'reassoc' with 'nsz' (x - x becomes 0): with the
flags of :data:`cpmmc_gym._jit.FAST_JIT_OPTIONS` a NaN or an infinity would
pass as finite.  A comparison of |x| with the largest double cannot be
folded without 'nnan'/'ninf' (an unordered compare is False for NaN), so
every kernel tests finiteness with :func:`is_finite`.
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
