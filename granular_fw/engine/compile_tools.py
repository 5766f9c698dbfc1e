"""numba tools of the engine's step (builder.py): views without reference counts, kernels re-jitted
to inline, and a dissipation row on the stack. None of them changes an operation: the trajectory is
bitwise that of plain loops (benchmarks/compare_engine.py)."""

from __future__ import annotations

import functools

from numba import njit, types as nbtypes
from numba.core import cgutils
from numba.extending import intrinsic


@intrinsic
def borrowed(typingctx, arr):
    """A view of ``arr`` (same data, shape and strides) that carries no reference count.

    The pair kernel passes its arrays on to sub-kernels and returns early on several paths, so numba's
    reference-count pruning leaves an atomic incref/decref of each array it touches in every call (10
    per pair, the largest single cost of the serial step). A threaded build never paid it: numba hands
    a parallel region's body arrays without a reference count. Borrowed views give the serial build the
    same. Only for arrays the caller of ``advance`` holds (its arguments): a view of an array made
    inside would outlive it (numba frees a local after its last use)."""
    if not isinstance(arr, nbtypes.Array):
        return None

    def codegen(context, builder, sig, args):
        src = context.make_array(arr)(context, builder, value=args[0])
        dst = context.make_array(arr)(context, builder)
        context.populate_array(dst, data=src.data, shape=src.shape, strides=src.strides, itemsize=src.itemsize,
                               meminfo=None, parent=None)
        return dst._getvalue()

    return arr(arr), codegen


@functools.cache
def inlined(kernel):
    """``kernel`` (an ``@njit`` dispatcher) re-jitted with LLVM's ``alwaysinline``, same options.

    A plugin's kernel is called once per pair or particle from the engine's loops. Left to its own
    heuristics LLVM did not inline the pair kernel into the serial step (one large function): every
    pair then paid a call with ~80 scalar arguments (exploded arrays, the parameter tuple) and the loop
    lost the optimisations across the call. Inlining changes no arithmetic: the trajectory stays
    bitwise the same."""
    py = getattr(kernel, "py_func", None)
    if py is None or getattr(kernel, "targetoptions", {}).get("forceinline"):
        return kernel
    opts = {k: v for k, v in kernel.targetoptions.items() if k != "nopython"}
    opts["forceinline"] = True
    return njit(**opts)(py)


@functools.cache
def _register_rows(ncols):
    """An intrinsic returning a zeroed (1, ncols) float64 array on the calling function's stack.

    The pair kernel adds its dissipation to ``diss[row, q]``. Into the chunk's row of a heap array,
    every pair made a load and a store per channel, chained from pair to pair through memory: LLVM
    cannot keep them in registers while the kernel also stores to other arrays that might alias. A
    stack array with constant strides, passed with ``row = 0``, is promoted to registers once the
    kernel is inlined; the chunk writes it to its row at the end (the same additions from the same
    zero, so bitwise the same sums)."""

    @intrinsic
    def register_rows(typingctx):
        arrty = nbtypes.Array(nbtypes.float64, 2, "C")

        def codegen(context, builder, sig, args):
            dbl = context.get_value_type(nbtypes.float64)
            intp = context.get_value_type(nbtypes.intp)
            buf = cgutils.alloca_once(builder, dbl, size=ncols)
            for q in range(ncols):
                builder.store(dbl(0.0), builder.gep(buf, [intp(q)]))
            ary = context.make_array(arrty)(context, builder)
            context.populate_array(ary, data=buf, shape=[intp(1), intp(ncols)], strides=[intp(8 * ncols), intp(8)],
                                   itemsize=intp(8), meminfo=None)
            return ary._getvalue()

        return arrty(), codegen

    return register_rows
