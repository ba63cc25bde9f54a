"""Pair terms a block at a time: the buffer the dense law fills with every linked pair's
differences, and how a law evaluates it.

A law's :attr:`~encircle.laws.base.ControlLaw.pair` gives the term of one pair. A law may
also give ``pairs``, the same term for a block of pairs at once, which can use vector maths
(the fractional law's signed powers, :func:`.vecmath.spow`); :func:`pair_terms` calls it if
the law has one and otherwise calls ``pair`` on each pair, so ``pairs`` is only ever a
speed-up (``tests/test_vecmath.py`` checks a law's block against its pair term).

The buffer ``P`` is flat, in blocks of ``S`` numbers (a multiple of 8, at least twice the
number of pairs): block ``DP`` holds the ``m`` pairs' position differences ``dp = ph_i -
ph_j`` interleaved (``P[DP*S + 2k]`` the x of pair ``k``, ``P[DP*S + 2k + 1]`` its y), ``DV``
their velocity differences ``dv = p'_i - p'_j``, and ``F`` gets the terms; blocks ``T0``
and ``T0 + 1`` are scratch for the law; block ``AW`` holds the pairs' weights ``a_ij``
(one per pair). Entries ``2m ... pad(2m)`` of ``DP`` and ``DV`` are padding: filled with 1
(a zero would send the vector powers down their slow path), never read back.
:func:`queue_pair` writes one pair in; :func:`apply_pair_terms` evaluates the block and
applies it to both ends of each pair.
"""

from __future__ import annotations

from numba import njit
from numba.extending import overload

__all__ = ["DP", "DV", "F", "T0", "AW", "BLOCKS", "pad", "register_block", "pair_terms",
           "queue_pair", "apply_pair_terms"]

DP, DV, F, T0, AW = 0, 1, 2, 3, 5
#: blocks of the buffer (two of scratch from T0, then the weights)
BLOCKS = 6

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


@njit(cache=True, inline="always")
def queue_pair(P, S, qi, qj, m, i, j, w, dpx, dpy, dvx, dvy):
    """Write pair ``m`` of the block: its ends ``(i, j)`` into ``qi, qj``, its weight and its
    differences ``dp``, ``dv`` into ``P``. Returns ``m + 1``."""
    qi[m], qj[m] = i, j
    P[AW * S + m] = w
    P[DP * S + 2 * m] = dpx
    P[DP * S + 2 * m + 1] = dpy
    P[DV * S + 2 * m] = dvx
    P[DV * S + 2 * m + 1] = dvy
    return m + 1


@njit(cache=True, inline="always")
def apply_pair_terms(pair, lp, P, S, m, qi, qj, c, n):
    """Evaluate the ``m`` pairs ``(qi[k], qj[k])`` of ``P`` as one block and apply each term
    to both ends with its weight ``a = P[AW*S + k]``: ``c_i -= a f``, ``c_j += a f`` (each
    unordered pair once: the pair term is odd; ``j = n`` is the target, nothing applied)."""
    for k in range(2 * m, pad(2 * m)):  # padding: never read back
        P[DP * S + k] = 1.0
        P[DV * S + k] = 1.0
    pair_terms(pair, P, S, m, lp)
    for k in range(m):
        i, j, w = qi[k], qj[k], P[AW * S + k]
        fx = w * P[F * S + 2 * k]
        fy = w * P[F * S + 2 * k + 1]
        c[i, 0] -= fx
        c[i, 1] -= fy
        if j < n:
            c[j, 0] += fx
            c[j, 1] += fy
