"""Streaming (non-temporal) stores, for the trial logs.

A trial log row is written once, at its step, and read once, at the trial's end, after the rows of a
whole trial (tens of MB for 1024 envs) have passed through the caches.  An ordinary store first reads
the line it writes from memory (the store misses: the log is far larger than the caches) and keeps it
in cache, pushing out the env's working rows (state, info, observations).  A streaming store writes the
line without reading it and does not keep it (LLVM's ``!nontemporal``: ``movntsd`` / ``movnti`` on
x86, ``stnp`` on ARM, a plain store where a target has none).  Streaming stores are weakly ordered:
a kernel whose rows another thread reads next ends with :func:`store_fence`.  The values stored are
the same; only the way they reach memory differs.

The vector env streams its logs: after a chunk of envs has stepped, their rows are copied from their
info records (cpmmc_gym.envs.transition).  Copied in one loop, the streaming stores do not meet the
loads of the report: streaming stores among those loads (a log row stored in each env's report) made
the report up to 1.8x slower in one of two builds of the same code, where a load had to wait for a
streaming store before it.  The single env stores its log plainly: one env's log stays in cache, and
one step's rows are a part of a line.
"""

from __future__ import annotations

from llvmlite import ir
from numba import njit, types
from numba.core import cgutils
from numba.extending import intrinsic

from .layouts import ENV_INLINE_OPTIONS

__all__ = ["stream_store3", "store_fence", "log_store3"]


@intrinsic
def stream_store3(typingctx, a, k, i, j, val):
    """``a[k, i, j] = val`` (``a`` a 3-D array, the indices in range) as a streaming store."""
    if not (isinstance(a, types.Array) and a.ndim == 3 and a.mutable):
        return None
    sig = types.void(a, k, i, j, val)

    def codegen(context, builder, signature, args):
        a_ty, k_ty, i_ty, j_ty, val_ty = signature.args
        arr, kv, iv, jv, v = args
        ary = context.make_array(a_ty)(context, builder, arr)
        inds = [context.cast(builder, x, t, types.intp) for x, t in ((kv, k_ty), (iv, i_ty), (jv, j_ty))]
        ptr = cgutils.get_item_pointer2(context, builder, data=ary.data, shape=cgutils.unpack_tuple(builder, ary.shape),
                                        strides=cgutils.unpack_tuple(builder, ary.strides), layout=a_ty.layout,
                                        inds=inds, wraparound=False, boundscheck=False)
        store = builder.store(context.cast(builder, v, val_ty, a_ty.dtype), ptr)
        store.set_metadata("nontemporal", builder.module.add_metadata([ir.Constant(ir.IntType(32), 1)]))
        return context.get_dummy_value()

    return sig, codegen


@intrinsic
def store_fence(typingctx):
    """A sequentially consistent fence (``mfence`` on x86): every streaming store before it is visible to
    every thread after it."""
    sig = types.void()

    def codegen(context, builder, signature, args):
        builder.fence("seq_cst")
        return context.get_dummy_value()

    return sig, codegen


@njit(**ENV_INLINE_OPTIONS)
def log_store3(a, k, i, j, val, stream):
    """``a[k, i, j] = val``, a streaming store if ``stream``."""
    if stream:
        stream_store3(a, k, i, j, val)
    else:
        a[k, i, j] = val
