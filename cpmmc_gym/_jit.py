"""numba options shared by every kernel.

``cache=True`` keeps compiled kernels in ``__pycache__`` (the first import on a
fresh install compiles them once, about 10-20 s).  Note for developers:
numba's cache does not see a change in a *called* kernel of another module;
after editing a kernel, delete the ``*.nbi``/``*.nbc`` files
(``make clean-cache``).

Two sets of options:

* :data:`JIT_OPTIONS`, no fastmath: bit-for-bit IEEE arithmetic for the
  kinematics, the M, C, G form and everything else that is not in a hot loop.
* :data:`FAST_JIT_OPTIONS`, for the closed-form physics kernels
  (:mod:`cpmmc_gym.closed_form`): fastmath restricted to
  ``{'contract', 'reassoc', 'arcp', 'nsz'}`` (FMA contraction, regrouping,
  reciprocals, signed zeros), which lets LLVM vectorise the loop over states.
  Never ``nnan``/``ninf``: the validity checks rely on NaN and Inf
  propagating and on ``x != x`` style tests not being folded away.
"""

JIT_OPTIONS = dict(cache=True, nogil=True, fastmath=False, error_model="numpy")

#: fastmath flags that keep NaN/Inf semantics (see the module docstring)
FAST_MATH_FLAGS = frozenset({"contract", "reassoc", "arcp", "nsz"})

FAST_JIT_OPTIONS = dict(cache=True, nogil=True, fastmath=set(FAST_MATH_FLAGS), error_model="numpy")

#: :data:`FAST_JIT_OPTIONS` for a ``numba.cfunc`` (C callables hold no GIL anyway)
FAST_CFUNC_OPTIONS = {k: v for k, v in FAST_JIT_OPTIONS.items() if k != "nogil"}

#: the Cody-Waite range reduction of :mod:`cpmmc_gym.fast_trig` must not be regrouped
TRIG_JIT_OPTIONS = dict(cache=True, nogil=True, fastmath={"contract"}, error_model="numpy")
