"""Bounded consensus: saturated (``tanh``) error terms, a standard remedy for actuator limits
(e.g. Ren, "On consensus algorithms for double-integrator dynamics", IEEE TAC 2008, and the
bounded-control designs of Abdessameud and Tayebi)::

    f(dp, dv) = k1 s_p tanh(dp / s_p) + k2 s_v tanh(dv / s_v)      (element-wise)

Near agreement (``|dp| << s_p``, ``|dv| << s_v``) it is the paper's linear law
``eqn:controlIP`` with gains ``k1, k2``; far from it each pair's pull is bounded by
``k1 s_p + k2 s_v``, so the commanded acceleration stays bounded however large the errors.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from numba import njit

from encircle.model.limits import GAIN_MAX, GAIN_MIN
from encircle.model.parameters import param
from encircle.model.laws.base import ControlLaw

__all__ = ["BoundedConsensus"]


@njit(cache=True, inline="always")
def _pair(dpx, dpy, dvx, dvy, lp):
    # lp = [k1 s_p, 1 / s_p, k2 s_v, 1 / s_v]
    return (lp[0] * np.tanh(dpx * lp[1]) + lp[2] * np.tanh(dvx * lp[3]),
            lp[0] * np.tanh(dpy * lp[1]) + lp[2] * np.tanh(dvy * lp[3]))


@dataclass(frozen=True)
class BoundedConsensus(ControlLaw):
    """Consensus with saturated error terms.

    Parameters
    ----------
    k1, k2 : float
        Position and velocity gains near agreement, in ``[1e-6, 1e6]``.
    s_p : float
        Position scale in metres, ``> 0`` and ``<= 1e6``: differences beyond it saturate.
    s_v : float
        Velocity scale in m/s, ``> 0`` and ``<= 1e6``.
    neighbour_accel, sample_period : keyword only
        As for every law (:mod:`encircle.model.laws.base`).
    """

    law: ClassVar[str] = "bounded"
    pair: ClassVar[object] = _pair

    k1: float = param(1.0, unit="s-2", ge=GAIN_MIN, le=GAIN_MAX,
                      doc="gain on position differences near agreement")
    k2: float = param(1.6, unit="s-1", ge=GAIN_MIN, le=GAIN_MAX,
                      doc="gain on velocity differences near agreement")
    s_p: float = param(20.0, unit="m", gt=0, le=GAIN_MAX,
                       doc="position scale: larger differences saturate")
    s_v: float = param(5.0, unit="m/s", gt=0, le=GAIN_MAX,
                       doc="velocity scale: larger differences saturate")

    def pack(self) -> np.ndarray:
        return np.array([self.k1 * self.s_p, 1.0 / self.s_p, self.k2 * self.s_v, 1.0 / self.s_v])
