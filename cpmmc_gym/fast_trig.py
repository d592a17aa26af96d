"""Branch-free sine, cosine and square root that LLVM can vectorise (used by the physics kernels).

libm's ``sin``/``cos`` are opaque calls, so a loop over states that contains
them stays scalar.  :func:`sincos` is straight-line arithmetic instead:

1. Range reduction (Cody-Waite): k = rint(x 2/pi), r = x - k pi/2 with pi/2
   split into three parts (33 + 33 + 53 bits, the constants of fdlibm's
   ``__ieee754_rem_pio2``), so that k * part is exact for |k| < 2^20 and r lies
   in [-pi/4, pi/4] with an absolute error of about 1e-21.
2. Polynomials on [-pi/4, pi/4]: fdlibm's minimax kernels ``__kernel_sin``
   (degree 13, odd) and ``__kernel_cos`` (degree 14, even), whose
   approximation error is below 2^-58.
3. Quadrant selection from k mod 4 with selects and exact multiplications by
   +-1 (no branches, no float-to-int conversion, so NaN never hits an
   undefined conversion).

Accuracy (tested in ``tests/test_closed_form.py``): absolute error <= 4e-16
against libm for |x| <= 1e5 rad, far beyond the reachable slewing range
(|psi_i + phi_i| <= 4 pi covers two full turns either way; the env
terminates long before).  Beyond |x| ~ 1.6e6 (k >= 2^20) the reduction loses
exactness and the error grows like |x| * 1e-22 ... 1e-16; non-finite x gives
NaN for both results, as libm does.

The kernels run with ``fastmath={'contract', 'reassoc', 'arcp', 'nsz'}`` at
most: 'reassoc' could in principle regroup the Cody-Waite subtraction, so
the reduction is written so that regrouping keeps it exact (each k * part is
exact and the parts are subtracted from the largest down); the test checks
the compiled result, not the source.

:func:`sqrt` is the ``llvm.sqrt`` intrinsic (one ``vsqrtpd`` when
vectorised).  numba lowers ``math.sqrt`` to a call of libm's ``sqrt``, which
may set ``errno`` for a negative argument; LLVM turns that call into the
intrinsic only where it can prove the argument non-negative (a sum of
squares), and a remaining call keeps the whole loop scalar.  The results are
the same: both are the correctly rounded IEEE square root, NaN for x < 0.
"""

from __future__ import annotations

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic

from ._jit import TRIG_JIT_OPTIONS

__all__ = ["sincos", "sqrt", "SINCOS_ABS_ERROR", "SINCOS_ACCURATE_RANGE"]

#: documented absolute error bound of :func:`sincos` on |x| <= SINCOS_ACCURATE_RANGE
SINCOS_ABS_ERROR = 4e-16
#: |x| [rad] up to which :data:`SINCOS_ABS_ERROR` is guaranteed (tested)
SINCOS_ACCURATE_RANGE = 1e5

_TWO_OVER_PI = 6.36619772367581382433e-01
_PIO2_1 = 1.57079632673412561417e00  # first 33 bits of pi/2
_PIO2_2 = 6.07710050630396597660e-11  # next 33 bits
_PIO2_3 = 2.02226624879595063154e-21  # pi/2 - _PIO2_1 - _PIO2_2 (53 bits)

# fdlibm __kernel_sin: sin(r) = r + r^3 (S1 + r^2 (S2 + ... + r^2 S6))
_S1 = -1.66666666666666324348e-01
_S2 = 8.33333333332248946124e-03
_S3 = -1.98412698298579493134e-04
_S4 = 2.75573137070700676789e-06
_S5 = -2.50507602534068634195e-08
_S6 = 1.58969099521155010221e-10
# fdlibm __kernel_cos: cos(r) = 1 - r^2/2 + r^4 (C1 + r^2 (C2 + ... + r^2 C6))
_C1 = 4.16666666666666019037e-02
_C2 = -1.38888888888741095749e-03
_C3 = 2.48015872894767294178e-05
_C4 = -2.75573143513906633035e-07
_C5 = 2.08757232129817482790e-09
_C6 = -1.13596475577881948265e-11


@njit(**TRIG_JIT_OPTIONS)
def sincos(x: float) -> tuple[float, float]:
    """(sin x, cos x), branch-free and vectorisable; see the module docstring for accuracy."""
    k = np.rint(x * _TWO_OVER_PI)
    r = x - k * _PIO2_1
    r = r - k * _PIO2_2
    r = r - k * _PIO2_3
    z = r * r
    s = r + r * z * (_S1 + z * (_S2 + z * (_S3 + z * (_S4 + z * (_S5 + z * _S6)))))
    c = 1.0 - 0.5 * z + z * z * (_C1 + z * (_C2 + z * (_C3 + z * (_C4 + z * (_C5 + z * _C6)))))
    # quadrant m = k mod 4 in {0, 1, 2, 3}: sin x = (s, c, -s, -c)[m], cos x = (c, -s, -c, s)[m]
    m = k - 4.0 * np.floor(0.25 * k)
    odd = (m == 1.0) | (m == 3.0)
    # the signs as selects of constants: a bool turned into a float costs a pack and a conversion
    sin_sign = -1.0 if m >= 2.0 else 1.0  # + for m in {0, 1}, - for {2, 3}
    cos_sign = -1.0 if (m == 1.0) | (m == 2.0) else 1.0
    sin_x = (c if odd else s) * sin_sign
    cos_x = (s if odd else c) * cos_sign
    return sin_x, cos_x


@intrinsic
def _llvm_sqrt(typingctx, x):
    """``llvm.sqrt.f64``: IEEE square root without errno (NaN for x < 0)."""
    if not isinstance(x, types.Float):
        return None
    sig = types.float64(types.float64)

    def codegen(context, builder, signature, args):
        fn = builder.module.declare_intrinsic("llvm.sqrt", [ir.DoubleType()])
        return builder.call(fn, [context.cast(builder, args[0], signature.args[0], types.float64)])

    return sig, codegen


@njit(inline="always", **TRIG_JIT_OPTIONS)
def sqrt(x: float) -> float:
    """Square root as the ``llvm.sqrt`` intrinsic: vectorisable, NaN for x < 0 (see the module docstring)."""
    return _llvm_sqrt(x)
