"""Pair terms a block at a time: the buffer the dense law fills with every linked pair's
differences, and how a law evaluates it.

A law's :attr:`~encircle.laws.base.ControlLaw.pair` gives the term of one pair. A law may
also give ``pairs``, the same term for a block of pairs at once, which can use vector maths
(the fractional law's signed powers, :func:`.vecmath.spow`); :func:`pair_terms` calls it if
the law has one and otherwise calls ``pair`` on each pair, so ``pairs`` is only ever a
speed-up (``tests/test_laws.py`` checks a law's block against its pair term).

The buffer ``P`` is flat, in blocks of ``S`` numbers (a multiple of 8, at least twice the
number of pairs): block ``DP`` holds the ``m`` pairs' position differences ``dp = ph_i -
ph_j`` interleaved (``P[DP*S + 2k]`` the x of pair ``k``, ``P[DP*S + 2k + 1]`` its y), ``DV``
their velocity differences ``dv = p'_i - p'_j``, and ``F`` gets the terms; blocks ``T0``
and ``T0 + 1`` are scratch for the law. Entries ``2m ... pad(2m)`` of each block are
padding: filled with 1 (a zero would send the vector powers down their slow path), never
read back.
"""

from __future__ import annotations

from numba import njit
from numba.extending import overload

__all__ = ["DP", "DV", "F", "T0", "BLOCKS", "pad", "register_block", "pair_terms"]

DP, DV, F, T0 = 0, 1, 2, 3
#: blocks of the buffer (two of scratch from T0)
BLOCKS = 5

_BLOCKS: dict = {}


@njit(cache=True, inline="always")
def pad(k):
    """``k`` rounded up to a multiple of 8 (the widest vector)."""
    return ((k + 7) // 8) * 8


def register_block(pair, pairs) -> None:
    """Declare ``pairs`` the block form of the compiled pair term ``pair``."""
    _BLOCKS[pair.py_func] = pairs


def pair_terms(pair, P, S, m, lp):
    """Block ``F`` of ``P`` from blocks ``DP, DV`` for ``m`` pairs, blocks ``S`` long
    (compiled: see overload)."""
    raise NotImplementedError  # pragma: no cover - compiled


@overload(pair_terms, jit_options={"cache": True, "error_model": "numpy"})
def _pair_terms(pair, P, S, m, lp):
    block = _BLOCKS.get(getattr(getattr(pair, "dispatcher", None), "py_func", None))
    if block is not None:
        return lambda pair, P, S, m, lp: block(P, S, m, lp)

    def one_by_one(pair, P, S, m, lp):
        for k in range(m):
            P[F * S + 2 * k], P[F * S + 2 * k + 1] = pair(
                P[DP * S + 2 * k], P[DP * S + 2 * k + 1], P[DV * S + 2 * k],
                P[DV * S + 2 * k + 1], lp)
    return one_by_one
