"""Pair terms a block at a time: the buffer the dense law fills with every linked pair's
differences, and how a law evaluates it.

A law's :attr:`~encircle.model.laws.base.ControlLaw.pair` gives the term of one pair. A law may
also give ``pairs``, the same term for a block of pairs at once, which can use vector maths
(the fractional law's signed powers, :func:`.vecmath.spow`); the law's block callback
(:mod:`encircle.numerics.callbacks`) calls it if the law has one and otherwise calls ``pair``
on each pair, so ``pairs`` is only ever a speed-up (``tests/test_vecmath.py`` checks a
law's block against its pair term).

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

from encircle.numerics.callbacks import call_block
from encircle.numerics.pair_buffer import AW, BLOCKS, DP, DV, F, T0

__all__ = ["DP", "DV", "F", "T0", "AW", "BLOCKS", "pad", "queue_pair", "apply_pair_terms"]



@njit(cache=True, inline="always")
def pad(k):
    """``k`` rounded up to a multiple of 8 (the widest vector)."""
    return ((k + 7) // 8) * 8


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
def apply_pair_terms(law, lp, P, S, m, qi, qj, c, n):
    """Evaluate the ``m`` pairs ``(qi[k], qj[k])`` of ``P`` as one block by the law's block
    callback (``law``: :data:`encircle.numerics.callbacks.LawCode`) and apply each term to
    both ends with its weight ``a = P[AW*S + k]``: ``c_i -= a f``, ``c_j += a f`` (each
    unordered pair once: the pair term is odd; ``j = n`` is the target, nothing applied)."""
    for k in range(2 * m, pad(2 * m)):  # padding: never read back
        P[DP * S + k] = 1.0
        P[DV * S + k] = 1.0
    call_block(law, P, S, m, lp)
    for k in range(m):
        i, j, w = qi[k], qj[k], P[AW * S + k]
        fx = w * P[F * S + 2 * k]
        fy = w * P[F * S + 2 * k + 1]
        c[i, 0] -= fx
        c[i, 1] -= fy
        if j < n:
            c[j, 0] += fx
            c[j, 1] += fy
