"""The paper's family of consensus laws with fractional powers (``eqn:controllerCJ``;
``tau = 0`` is the linear law ``eqn:controlIP``)::

    f(dp, dv) = k1 sig(dp)^alpha1 + k2 sig(dv)^alpha2     (element-wise)

with ``sig(x)^a = sign(x) |x|^a``, ``alpha1 = 2 tau + 1``, ``alpha2 = (2 tau + 1)/(tau + 1)``
(``eqn:ConIPij_new``), ``tau > -1/2``. ``tau < 0`` gives finite-time convergence (the
Bhat-Bernstein pair, ``alpha1 = alpha2 / (2 - alpha2)``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from numba import njit

from encircle.numerics.kernels import sig
from encircle.numerics.pairs import DP, DV, F, T0
from encircle.numerics.vecmath import lanes, spow
from encircle.model.limits import GAIN_MAX, GAIN_MIN, TAU_MAX
from encircle.model.parameters import param
from encircle.model.laws.base import ControlLaw

__all__ = ["FractionalPower"]


@njit(cache=True, inline="always")
def _pair(dpx, dpy, dvx, dvy, lp):
    # lp = [alpha1, alpha2, k1, k2]  (eqn:controllerCJ)
    return (lp[2] * sig(dpx, lp[0]) + lp[3] * sig(dvx, lp[1]),
            lp[2] * sig(dpy, lp[0]) + lp[3] * sig(dvy, lp[1]))


@njit(cache=True, error_model="numpy")
def _pairs(P, S, m, lp):
    # the same for a block of pairs (encircle.numerics.pairs), the signed powers as vectors:
    # sig(dp)^alpha1 into block T0, sig(dv)^alpha2 into T0 + 1 (as many entries as the
    # machine's vectors need: the padding up to pad(2 m) holds 1)
    cnt = lanes(2 * m)
    spow(P, DP * S, T0 * S, cnt, lp[0])
    spow(P, DV * S, (T0 + 1) * S, cnt, lp[1])
    for k in range(cnt):
        P[F * S + k] = lp[2] * P[T0 * S + k] + lp[3] * P[(T0 + 1) * S + k]


@dataclass(frozen=True)
class FractionalPower(ControlLaw):
    """The paper's fractional-power consensus law (``eqn:controllerCJ``).

    Parameters
    ----------
    tau : float
        Power parameter, ``> -0.5`` (0: linear, ``eqn:controlIP``; ``< 0``: finite-time)
        and ``<= 5``.
    k1, k2 : float
        Position and velocity gains, in ``[1e-6, 1e6]``.
    neighbour_accel : {"exact", "previous", "target"}, keyword only
        How neighbours' accelerations enter (:mod:`encircle.model.laws.base`).
    sample_period : float or None, keyword only
        Zero-order-hold period in seconds; ``None``: continuous control.
    """

    law: ClassVar[str] = "fractional"
    pair: ClassVar[object] = _pair
    pairs: ClassVar[object] = _pairs

    tau: float = param(0.0, gt=-0.5, le=TAU_MAX,
                       doc="power parameter (0: linear law, < 0: finite time)")
    k1: float = param(1.0, unit="s-2", ge=GAIN_MIN, le=GAIN_MAX,
                      doc="gain on position differences")
    k2: float = param(1.6, unit="s-1", ge=GAIN_MIN, le=GAIN_MAX,
                      doc="gain on velocity differences")

    @property
    def alpha1(self) -> float:
        """Power on the position differences, ``2 tau + 1``."""
        return 2.0 * self.tau + 1.0

    @property
    def alpha2(self) -> float:
        """Power on the velocity differences, ``(2 tau + 1)/(tau + 1)``."""
        return (2.0 * self.tau + 1.0) / (self.tau + 1.0)

    def derived(self) -> dict:
        return {"alpha1": self.alpha1, "alpha2": self.alpha2}

    def finite_time_degree(self) -> float | None:
        """``tau`` for ``tau < 0``: ``k1 sig(e)^alpha1 + k2 sig(e')^alpha2`` is homogeneous of
        degree ``tau`` with weights ``(1, 1 + tau)`` (``alpha1 = 2 tau + 1 = (1 + tau) +
        tau``, ``(1 + tau) alpha2 = 2 tau + 1``), finite-time stable (``eqn:controllerCJ``);
        None for ``tau >= 0`` (exponential or slower convergence: no finite-time tail)."""
        return self.tau if self.tau < 0.0 else None

    def pack(self) -> np.ndarray:
        return np.array([self.alpha1, self.alpha2, self.k1, self.k2])
