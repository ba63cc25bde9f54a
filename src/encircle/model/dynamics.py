"""The UAV model: a unicycle whose speed is a state (``eqn:model``).

``s_i = [x, y, v, phi]``, ``x' = v cos phi``, ``y' = v sin phi``, ``v' = u[0]``,
``phi' = u[1]``, so ``p''_i = M_i u_i`` with ``M_i = [[cos phi, -v sin phi],
[sin phi, v cos phi]]``. The speed stays in ``[v_min, v_max]``: at a bound, a ``v'`` that
pushes out is set to 0 (reading decision 8); ``v_min > 0`` keeps ``M_i`` invertible.
Optional actuator limits clip ``|v'|`` and ``|phi'|``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike
from numba import njit

from encircle.errors import ValidationError
from encircle.model.limits import ACCEL_MAX, SPEED_MAX, TURN_RATE_MAX
from encircle.model.parameters import Component, param

__all__ = ["UAVModel", "accel_matrix", "saturate_input"]

#: state layout of one agent
X, Y, V, PHI = 0, 1, 2, 3


@dataclass(frozen=True)
class UAVModel(Component):
    """Speed bounds and optional actuator limits shared by every UAV of a scenario.

    Parameters
    ----------
    v_min, v_max : float
        Speed bounds in m/s, ``0 < v_min < v_max <= 1e4``.
    max_accel : float
        Limit on ``|v'|`` in m/s^2, ``> 0`` and ``<= 1e6`` (``inf``: none, the paper's
        setting).
    max_turn_rate : float
        Limit on ``|phi'|`` in rad/s, ``> 0`` and ``<= 1e4`` (``inf``: none).
    safety_radius : float
        Separation in metres below which two UAVs are in a close approach, ``>= 0``
        (default 10 m, a typical minimum for small fixed-wing UAVs; 0: no close-approach
        events). It only reports (:mod:`encircle.measure.separation`): the model has no collisions.
    """

    section = "uav"
    v_min: float = param(5.0, unit="m/s", gt=0, engine="VMIN", doc="lowest speed")
    v_max: float = param(25.0, unit="m/s", gt=0, le=SPEED_MAX, engine="VMAX",
                         doc="highest speed")
    max_accel: float = param(math.inf, unit="m/s^2", gt=0, le=ACCEL_MAX, inf_ok=True,
                             engine="MAXACC",
                             doc="limit on |v'|")
    max_turn_rate: float = param(math.inf, unit="rad/s", gt=0, le=TURN_RATE_MAX, inf_ok=True,
                                 engine="MAXTURN",
                                 doc="limit on |phi'|")
    safety_radius: float = param(10.0, unit="m", ge=0,
                                 doc="close-approach separation (reported only; 0: off)")

    def _check(self):
        if not self.v_min < self.v_max:
            raise ValidationError("uav.v_min", self.v_min, f"< uav.v_max = {self.v_max:g}")


def accel_matrix(v: ArrayLike, phi: ArrayLike) -> np.ndarray:
    """``M_i`` of ``eqn:model`` for ``v, phi: (...)``; returns ``(..., 2, 2)``."""
    v, phi = np.asarray(v, float), np.asarray(phi, float)
    c, s = np.cos(phi), np.sin(phi)
    return np.stack([np.stack([c, -v * s], -1), np.stack([s, v * c], -1)], -2)


@njit(cache=True, inline="always")
def saturate_input(v: float, dv: float, dphi: float, v_min: float, v_max: float,
                   max_accel: float, max_turn_rate: float) -> tuple[float, float]:
    """Apply actuator limits, then the speed bound (``v' = 0`` at a bound when pushing out)."""
    if dv > max_accel:
        dv = max_accel
    elif dv < -max_accel:
        dv = -max_accel
    if dphi > max_turn_rate:
        dphi = max_turn_rate
    elif dphi < -max_turn_rate:
        dphi = -max_turn_rate
    if (v >= v_max and dv > 0.0) or (v <= v_min and dv < 0.0):
        dv = 0.0
    return dv, dphi
