"""numba options shared by every kernel.

``cache=True`` keeps compiled kernels in ``__pycache__`` (the first import on a
fresh install compiles them once, about 10-20 s).  No fastmath: the kernels
must keep IEEE NaN/inf semantics because validity checks rely on
``math.isfinite``.  Note for developers: numba's cache does not see a change in
a *called* kernel of another module; after editing a kernel, delete the
``*.nbi``/``*.nbc`` files (``make clean-cache``).
"""

JIT_OPTIONS = dict(cache=True, nogil=True, fastmath=False, error_model="numpy")
