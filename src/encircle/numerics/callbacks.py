"""How the engine calls a control law: through the addresses of two compiled C callbacks, so
that the engine's kernels are compiled once for every law.

numba specialises a kernel on each function it is given as an argument. Were a law's pair
term an argument of the kernels above it, every law (a user's own too) would compile the
whole engine again, about 50 s of CPU. Instead each law is compiled on its own into two
C callbacks (numba ``cfunc``), and the engine receives their addresses, a ``LawCode`` of two
``int64``, the same type for every law:

``block(P, S, m, lp, nlp)``
    The law's terms of a block of ``m`` pairs, in the buffer ``P`` of :mod:`.pairs`
    (blocks ``S`` long): the law's ``pairs`` if it has one, else its ``pair`` on each pair.
``one(dpx, dpy, dvx, dvy, lp, nlp, out)``
    The term of one pair into ``out[0:2]`` (the conditioned law and the large-swarm rows,
    which evaluate pairs one at a time).

:func:`call_block` and :func:`call_one` call them from compiled code by address (an
intrinsic: ``inttoptr`` and an indirect call), which costs about a nanosecond per call.
The callbacks are cached on disk like every kernel. Their cache key holds the law's functions'
names and a hash of the source files they come from, so a law outside the package (whose
file the kernel fingerprint of :mod:`.cache` does not cover) also recompiles, alone and in
about a second, when its file changes (not when only a helper it imports from another file
does).
"""

from __future__ import annotations

import hashlib
import inspect

from llvmlite import ir
from numba import carray, njit, types
from numba.core.caching import FunctionCache
from numba.core.ccallback import CFunc
from numba.core import cgutils, sigutils
from numba.extending import intrinsic

from encircle.numerics.pair_buffer import BLOCKS, DP, DV, F

__all__ = ["LawCode", "compile_law", "call_block", "call_one"]

#: the type of a law's code as the engine receives it: ``(block address, one address)``
LawCode = types.UniTuple(types.int64, 2)

_f8p = types.CPointer(types.float64)
_BLOCK_SIG = types.void(_f8p, types.int64, types.int64, _f8p, types.int64)
_ONE_SIG = types.void(types.float64, types.float64, types.float64, types.float64, _f8p,
                      types.int64, _f8p)


def _law_key(*fns) -> str:
    """What identifies a law's code: its functions' qualified names and a hash of their
    source files (else of their code objects)."""
    h = hashlib.sha256()
    for fn in fns:
        if fn is None:
            continue
        py = getattr(fn, "py_func", fn)
        h.update(f"{py.__module__}.{py.__qualname__}".encode())
        try:
            with open(inspect.getsourcefile(py), "rb") as f:
                h.update(f.read())
        except (TypeError, OSError):  # no file (a notebook, exec): the code itself
            h.update(py.__code__.co_code)
            h.update(repr(py.__code__.co_consts).encode())
    return h.hexdigest()


class _LawCache(FunctionCache):
    """numba's cache of a callback, keyed by the law (:func:`_law_key`). numba's own key
    would pickle the closure's variables, the law's dispatchers, whose pickles hold ids
    drawn afresh in each process: it would never hit."""

    def __init__(self, py_func, key):
        super().__init__(py_func)
        self._law_key = key

    def _index_key(self, sig, codegen):
        code = hashlib.sha256(self._py_func.__code__.co_code).hexdigest()
        return (sig, codegen.magic_tuple(), (code, self._law_key))


def _block_of(pairs):
    def block(Pp, S, m, lpp, nlp):
        P = carray(Pp, (BLOCKS * S,))
        lp = carray(lpp, (nlp,))
        pairs(P, S, m, lp)
    return block


def _block_pair_by_pair(pair):
    def block(Pp, S, m, lpp, nlp):
        P = carray(Pp, (BLOCKS * S,))
        lp = carray(lpp, (nlp,))
        for k in range(m):
            P[F * S + 2 * k], P[F * S + 2 * k + 1] = pair(
                P[DP * S + 2 * k], P[DP * S + 2 * k + 1], P[DV * S + 2 * k],
                P[DV * S + 2 * k + 1], lp)
    return block


def _one_of(pair):
    def one(dpx, dpy, dvx, dvy, lpp, nlp, outp):
        lp = carray(lpp, (nlp,))
        out = carray(outp, (2,))
        out[0], out[1] = pair(dpx, dpy, dvx, dvy, lp)
    return one


def _callback(fn, sig, key, what):
    cb = CFunc(fn, sigutils.normalize_signature(sig), locals={},
               options={"error_model": "numpy"})
    cb._cache = _LawCache(fn, f"{what}:{key}")
    cb.compile()
    return cb


def compile_law(pair, pairs=None):
    """Compile a law's pair term ``pair`` (and its block form ``pairs``, optional) into its
    two callbacks ``(block, one)``; keep them alive while their addresses are used."""
    key = _law_key(pair, pairs)
    if pairs is not None:
        block = _callback(_block_of(pairs), _BLOCK_SIG, key, "block")
    else:
        block = _callback(_block_pair_by_pair(pair), _BLOCK_SIG, key, "block-by-pair")
    return block, _callback(_one_of(pair), _ONE_SIG, key, "one")


@intrinsic
def _call_block(typingctx, addr, P, S, m, lp):
    def codegen(context, builder, sig, args):
        f8p = ir.DoubleType().as_pointer()
        i64 = ir.IntType(64)
        fnty = ir.FunctionType(ir.VoidType(), [f8p, i64, i64, f8p, i64])
        fn = builder.inttoptr(args[0], fnty.as_pointer())
        P_arr = context.make_array(sig.args[1])(context, builder, args[1])
        lp_arr = context.make_array(sig.args[4])(context, builder, args[4])
        builder.call(fn, [P_arr.data, args[2], args[3], lp_arr.data,
                          builder.extract_value(lp_arr.shape, 0)])
        return context.get_dummy_value()
    return types.void(types.int64, P, types.int64, types.int64, lp), codegen


@intrinsic
def _call_one(typingctx, addr, dpx, dpy, dvx, dvy, lp):
    def codegen(context, builder, sig, args):
        dbl = ir.DoubleType()
        f8p = dbl.as_pointer()
        i64 = ir.IntType(64)
        fnty = ir.FunctionType(ir.VoidType(), [dbl, dbl, dbl, dbl, f8p, i64, f8p])
        fn = builder.inttoptr(args[0], fnty.as_pointer())
        lp_arr = context.make_array(sig.args[5])(context, builder, args[5])
        out = cgutils.alloca_once(builder, dbl, size=2)
        builder.call(fn, [*args[1:5], lp_arr.data, builder.extract_value(lp_arr.shape, 0),
                          out])
        fx = builder.load(out)
        fy = builder.load(builder.gep(out, [ir.Constant(i64, 1)]))
        return context.make_tuple(builder, sig.return_type, (fx, fy))
    f8 = types.float64
    return types.UniTuple(f8, 2)(types.int64, f8, f8, f8, f8, lp), codegen


@njit(cache=True, inline="always")
def call_block(law, P, S, m, lp):
    """Block ``F`` of ``P`` from blocks ``DP, DV`` for ``m`` pairs (:mod:`.pairs`), by the
    law's block callback (``law`` a :data:`LawCode`)."""
    _call_block(law[0], P, S, m, lp)


@njit(cache=True, inline="always")
def call_one(law, dpx, dpy, dvx, dvy, lp):
    """The law's term ``(fx, fy)`` of one pair, by its one-pair callback."""
    return _call_one(law[1], float(dpx), float(dpy), float(dvx), float(dvy), lp)
