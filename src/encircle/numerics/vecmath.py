"""SIMD powers and exponentials from glibc's vector maths library (libmvec), with a scalar fallback.

The fractional law's signed powers are most of a small swarm's evaluation: 40 of them per
right-hand side for 4 UAVs, about 18 ns each as scalar ``pow``, 60 % of the evaluation.
numba vectorises the loops around them, but its LLVM lowers a vector ``pow`` back to scalar
calls: pip's llvmlite has no vector maths library (Intel's SVML needs conda's). glibc ships
one, libmvec (since 2.22, every current Linux), and :func:`spow` calls it directly through a
numba intrinsic, AVX-512 (8 lanes) or AVX2 (4 lanes), with the sign and the zeros handled
in vector instructions around the call (before, as scalar loops, they cost half as much
again as the powers).

A signed power is ``exp(a log|x|)``: libmvec's vector ``log`` and ``exp``, 4.3 ns a power
with AVX2 here, against 7.2 ns for its vector ``pow`` (0.6x; 8-13 % of the Monte Carlo
sweep's engine time). Each is within 4 ulp (glibc's documented bound), so the power is
within about ``(9 |a log|x|| + 8)`` ulp: 1e-14 relative at worst over the engine's range
(``|x|`` from 1e-12 to 1e4, ``a <= 2``), against 1 ulp for the scalar ``pow``
(``tests/test_vecmath.py`` checks the bound), far below every tolerance the integrators take.
:func:`vdecay` computes the edge weights' exponentials (``eqn:adj``) the same way.

Where libmvec or the instruction set is missing (not Linux, not x86-64, an older CPU, or
``ENCIRCLE_VECMATH=0``) :func:`spow` and :func:`vdecay` are scalar loops (``pow``,
``exp``). The choice (:data:`KEY`) is part of the kernel cache's fingerprint
(:mod:`.cache`), so kernels compiled one way are never loaded the other.
"""

from __future__ import annotations

import os
import platform

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic

__all__ = ["KEY", "WIDTH", "lanes", "spow", "vdecay"]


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
                llvm.address_of_symbol(_symbol(f, isa, lanes)) for f in _FUNCS):
            return isa, lanes
    return "", 1


#: the libmvec functions used, with their vector-ABI argument codes
_FUNCS = {"log": "v", "exp": "v"}


def _symbol(name: str, isa: str, lanes: int) -> str:
    """libmvec's symbol of the vector ``name`` (x86-64 vector function ABI)."""
    return f"_ZGV{isa}N{lanes}{_FUNCS[name]}_{name}"


_ISA, WIDTH = _choose()
#: how :func:`spow` and :func:`vdecay` are compiled on this machine (part of the kernel
#: fingerprint)
KEY = f"libmvec-{WIDTH}" if _ISA else "scalar"


def _declare(mod, name, fnty):
    """The function ``name`` of the module, declared if it is not yet (llvmlite's
    ``declare_intrinsic`` knows no vector types)."""
    fn = mod.globals.get(name)
    return fn if fn is not None else ir.Function(mod, fnty, name)


def _mvec(mod, name, vt):
    """libmvec's vector ``name`` (one vector argument per code of :data:`_FUNCS`) in the
    module, for this machine's vectors ``vt``."""
    return _declare(mod, _symbol(name, _ISA, WIDTH), ir.FunctionType(vt, [vt] * len(_FUNCS[name])))


def _vector_call(kind):
    """An intrinsic over one vector of ``WIDTH`` lanes, ``buf[src:src+WIDTH]`` into
    ``buf[dst:dst+WIDTH]``, libmvec calls with vector instructions around them:

    ``"signed pow"`` ``(buf, src, dst, a)``
        ``sign(x) |x|^a = sign(x) exp(a log|x|)``, 0 at ``x = 0`` (whose lanes get 1 into
        the calls: a zero sends the whole vector down libmvec's slow path).
    ``"decay"`` ``(buf, src, dst, R, sigma)``
        ``exp(-sigma x / R)`` where ``x <= R``, else 0 (``eqn:adj``'s edge weight of a pair at
        distance ``x``; NaN distances give 0).
    """
    def codegen(context, builder, signature, args):
        vt = ir.VectorType(ir.DoubleType(), WIDTH)
        mod = builder.module
        exp = _mvec(mod, "exp", vt)
        arr = context.make_array(signature.args[0])(context, builder, args[0])
        ptr = vt.as_pointer()
        x = builder.load(builder.bitcast(builder.gep(arr.data, [args[1]]), ptr), align=8)
        scalars = []
        for a in args[3:]:
            v = ir.Constant(vt, ir.Undefined)
            for k in range(WIDTH):
                v = builder.insert_element(v, a, ir.Constant(ir.IntType(32), k))
            scalars.append(v)
        if kind == "signed pow":
            zero = builder.fcmp_ordered("==", x, ir.Constant(vt, [0.0] * WIDTH))
            fabs = _declare(mod, f"llvm.fabs.v{WIDTH}f64", ir.FunctionType(vt, [vt]))
            ax = builder.select(zero, ir.Constant(vt, [1.0] * WIDTH), builder.call(fabs, [x]))
            copysign = _declare(mod, f"llvm.copysign.v{WIDTH}f64", ir.FunctionType(vt, [vt, vt]))
            log = _mvec(mod, "log", vt)
            p = builder.call(exp, [builder.fmul(scalars[0], builder.call(log, [ax]))])
            res = builder.select(zero, x, builder.call(copysign, [p, x]))
        else:  # (-sigma x) / R, in the scalar formula's order (the same rounding)
            R, sigma = scalars
            e = builder.call(exp, [builder.fdiv(builder.fmul(builder.fneg(sigma), x), R)])
            res = builder.select(builder.fcmp_ordered("<=", x, R), e,
                                 ir.Constant(vt, [0.0] * WIDTH))
        out = builder.bitcast(builder.gep(arr.data, [args[2]]), ptr)
        builder.store(res, out, align=8)
        return context.get_dummy_value()

    if kind == "signed pow":
        def typer(typingctx, buf, src, dst, a):
            return types.void(buf, src, dst, a), codegen
    else:
        def typer(typingctx, buf, src, dst, R, sigma):
            return types.void(buf, src, dst, R, sigma), codegen
    return intrinsic(typer)


if _ISA:
    _vspow, _vdecay = _vector_call("signed pow"), _vector_call("decay")

    @njit(cache=True, error_model="numpy")
    def _signed_powers(buf, src, dst, count, a):
        for k in range(0, count, WIDTH):
            _vspow(buf, src + k, dst + k, a)

    @njit(cache=True, error_model="numpy")
    def _decays(buf, src, dst, count, R, sigma):
        for k in range(0, count, WIDTH):
            _vdecay(buf, src + k, dst + k, R, sigma)
else:
    @njit(cache=True, error_model="numpy")
    def _signed_powers(buf, src, dst, count, a):
        for k in range(count):
            x = buf[src + k]
            buf[dst + k] = np.copysign(abs(x) ** a, x) if x != 0.0 else x

    @njit(cache=True, error_model="numpy")
    def _decays(buf, src, dst, count, R, sigma):
        for k in range(count):
            x = buf[src + k]
            buf[dst + k] = np.exp(-sigma * x / R) if x <= R else 0.0


@njit(cache=True, inline="always")
def lanes(k):
    """``k`` rounded up to a multiple of :data:`WIDTH`, this machine's vector: how many
    entries :func:`spow` and :func:`vdecay` need to cover ``k`` (20 for the 20 signed
    powers of 4 UAVs with AVX2, where a multiple of 8 would compute 24)."""
    return ((k + WIDTH - 1) // WIDTH) * WIDTH


@njit(cache=True, error_model="numpy")
def vdecay(buf, src, dst, count, R, sigma):
    """Edge weights ``exp(-sigma x / R)`` of the distances ``x = buf[src:src+count]`` within
    ``R``, else 0 (``eqn:adj``), into ``buf[dst:dst+count]`` (equal or disjoint ranges;
    ``count`` a multiple of :data:`WIDTH`, :func:`lanes`)."""
    _decays(buf, src, dst, count, R, sigma)


@njit(cache=True, error_model="numpy")
def spow(buf, src, dst, count, a):
    """Signed powers ``sig(x)^a`` (``eqn:controllerCJ``) of ``buf[src:src+count]`` into
    ``buf[dst:dst+count]`` (disjoint ranges), for a power ``a > 0``; ``count`` a multiple of
    :data:`WIDTH` (:func:`lanes`). Exactly ``x`` when ``a == 1``, as :func:`.kernels.sig`,
    and 0 at ``x == 0``."""
    if a == 1.0:
        for k in range(count):
            buf[dst + k] = buf[src + k]
        return
    _signed_powers(buf, src, dst, count, a)
