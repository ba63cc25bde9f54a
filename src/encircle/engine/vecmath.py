"""SIMD powers and exponentials from glibc's vector maths library (libmvec), with a scalar fallback.

The fractional law's signed powers are most of a small swarm's evaluation: 40 calls of
``pow`` per right-hand side for 4 UAVs, about 18 ns each, 60 % of the evaluation. numba
vectorises the loops around them, but its LLVM lowers the vector ``pow`` back to scalar
calls: pip's llvmlite has no vector maths library (Intel's SVML needs conda's). glibc ships
one, libmvec (since 2.22, every current Linux): :func:`spow` calls its ``_ZGVeN8vv_pow``
(AVX-512, 8 at a time, about 4.4 ns per power here) or ``_ZGVdN4vv_pow`` (AVX2, 4 at a time,
7.5 ns) directly, through a numba intrinsic. libmvec's powers are within 4 ulp of the
correctly rounded value (glibc's documented bound); the scalar ``pow`` within 1 ulp.

Where libmvec or the instruction set is missing (not Linux, not x86-64, an older CPU, or
``ENCIRCLE_VECMATH=0``) :func:`spow` is the scalar loop. The choice (:data:`KEY`) is part
of the kernel cache's fingerprint (:mod:`.cache`), so kernels compiled one way are never
loaded the other.
"""

from __future__ import annotations

import os
import platform

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic

__all__ = ["KEY", "WIDTH", "spow", "vexp"]


def _choose() -> tuple[str, int]:
    """(libmvec's ISA letter, lanes) for this machine, or ("", 1) for the scalar loops."""
    if os.environ.get("ENCIRCLE_VECMATH", "1") == "0":
        return "", 1
    if platform.system() != "Linux" or platform.machine() not in ("x86_64", "AMD64"):
        return "", 1
    import llvmlite.binding as llvm
    from numba.core import config

    try:
        llvm.load_library_permanently("libmvec.so.1")
    except RuntimeError:
        return "", 1
    if config.CPU_NAME and config.CPU_NAME != "host":
        features = config.CPU_FEATURES or ""  # kernels for another CPU: only what it has
    else:
        features = llvm.get_host_cpu_features().flatten()
    for isa, lanes, need in (("e", 8, "+avx512f"), ("d", 4, "+avx2")):
        if need in features.split(",") and all(
                llvm.address_of_symbol(f"_ZGV{isa}N{lanes}{v}_{f}") for f, v in _FUNCS.items()):
            return isa, lanes
    return "", 1


#: the libmvec functions used, with their vector-ABI argument codes
_FUNCS = {"pow": "vv", "exp": "v"}
_ISA, WIDTH = _choose()
#: how :func:`spow` and :func:`vexp` are compiled on this machine (part of the kernel
#: fingerprint)
KEY = f"libmvec-{WIDTH}" if _ISA else "scalar"


def _vector_call(name):
    """An intrinsic ``(buf, src, dst, *scalars)``: ``buf[dst:dst+WIDTH] = name(buf[src:
    src+WIDTH], *scalars)``, one libmvec call (scalars broadcast to every lane)."""
    symbol = f"_ZGV{_ISA}N{WIDTH}{_FUNCS[name]}_{name}"
    nargs = len(_FUNCS[name])

    def codegen(context, builder, signature, args):
        vt = ir.VectorType(ir.DoubleType(), WIDTH)
        mod = builder.module
        fn = mod.globals.get(symbol)
        if fn is None:
            fn = ir.Function(mod, ir.FunctionType(vt, [vt] * nargs), symbol)
        arr = context.make_array(signature.args[0])(context, builder, args[0])
        ptr = vt.as_pointer()
        vals = [builder.load(builder.bitcast(builder.gep(arr.data, [args[1]]), ptr), align=8)]
        for a in args[3:]:
            v = ir.Constant(vt, ir.Undefined)
            for k in range(WIDTH):
                v = builder.insert_element(v, a, ir.Constant(ir.IntType(32), k))
            vals.append(v)
        out = builder.bitcast(builder.gep(arr.data, [args[2]]), ptr)
        builder.store(builder.call(fn, vals), out, align=8)
        return context.get_dummy_value()

    if nargs == 1:
        def typer(typingctx, buf, src, dst):
            return types.void(buf, src, dst), codegen
    else:
        def typer(typingctx, buf, src, dst, a):
            return types.void(buf, src, dst, a), codegen
    return intrinsic(typer)


if _ISA:
    _vpow, _vexp = _vector_call("pow"), _vector_call("exp")

    @njit(cache=True, error_model="numpy")
    def _powers(buf, src, dst, count, a):
        for k in range(0, count, WIDTH):
            _vpow(buf, src + k, dst + k, a)

    @njit(cache=True, error_model="numpy")
    def _exps(buf, src, dst, count):
        for k in range(0, count, WIDTH):
            _vexp(buf, src + k, dst + k)
else:
    @njit(cache=True, error_model="numpy")
    def _powers(buf, src, dst, count, a):
        for k in range(count):
            buf[dst + k] = buf[src + k] ** a

    @njit(cache=True, error_model="numpy")
    def _exps(buf, src, dst, count):
        for k in range(count):
            buf[dst + k] = np.exp(buf[src + k])


@njit(cache=True, error_model="numpy")
def vexp(buf, src, dst, count):
    """``exp`` of ``buf[src:src+count]`` into ``buf[dst:dst+count]`` (equal or disjoint
    ranges; ``count`` a multiple of 8)."""
    _exps(buf, src, dst, count)


@njit(cache=True, error_model="numpy")
def spow(buf, src, dst, count, a):
    """Signed powers ``sig(x)^a`` (``eqn:controllerCJ``) of ``buf[src:src+count]`` into
    ``buf[dst:dst+count]`` (disjoint ranges), for a power ``a > 0``; ``count`` a multiple of
    8 (the widest vector). Exactly ``x`` when ``a == 1``, as :func:`.kernels.sig`, and 0 at
    ``x == 0``."""
    if a == 1.0:
        for k in range(count):
            buf[dst + k] = buf[src + k]
        return
    for k in range(count):  # a zero would send a whole vector down libmvec's slow path
        buf[dst + k] = abs(buf[src + k]) if buf[src + k] != 0.0 else 1.0
    _powers(buf, dst, dst, count, a)
    for k in range(count):
        buf[dst + k] = (np.copysign(buf[dst + k], buf[src + k]) if buf[src + k] != 0.0
                        else buf[src + k])
