"""The UAV model: a unicycle whose speed is a state (``eqn:model``).

``s_i = [x, y, v, phi]``, ``x' = v cos phi``, ``y' = v sin phi``, ``v' = u[0]``,
``phi' = u[1]``, so ``p''_i = M_i u_i`` with ``M_i = [[cos phi, -v sin phi],
[sin phi, v cos phi]]``. The speed stays in ``[v_min, v_max]``: at a bound, a ``v'`` that
pushes out is set to 0 (reading decision 8); ``v_min > 0`` keeps ``M_i`` invertible.
Optional actuator limits clip ``|v'|`` and ``|phi'|``: ``|phi'| <= min(max_turn_rate,
g tan(max_bank) / v)`` at the current speed (:func:`turn_limit`, the coordinated level turn
of a fixed-wing aircraft at bank angle ``max_bank``), and under a zero-order hold the bank
``atan(v phi' / g)`` of the held input moves by at most ``max_roll_rate * Ts`` per control
sample (:func:`roll_limited`).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike
from numba import njit

from encircle.errors import ValidationError
from encircle.model.limits import ACCEL_MAX, SPEED_MAX, TURN_RATE_MAX
from encircle.model.parameters import Component, param

__all__ = ["UAVModel", "PER_UAV", "accel_matrix", "saturate_input", "turn_limit", "bank_angle",
           "bank_turn_rate", "roll_limited", "GRAVITY"]

#: state layout of one agent
X, Y, V, PHI = 0, 1, 2, 3

#: standard acceleration of gravity, m/s^2 (ISO 80000-3; the bank limit's ``g``)
GRAVITY = 9.80665
_HALF_PI = 0.5 * math.pi

#: the limits a scenario may give per UAV, in the engine's per-UAV table's column order
#: (:meth:`UAVModel.fleet_table`)
PER_UAV = ("v_min", "v_max", "max_accel", "max_turn_rate", "max_bank", "max_roll_rate")


@dataclass(frozen=True)
class UAVModel(Component):
    """Speed bounds and optional actuator limits of the UAVs of a scenario.

    Each limit (``v_min`` to ``max_roll_rate``) is one number, shared by every UAV, or a
    tuple of one number per UAV in the order of the scenario's initial states (a mixed
    fleet: :attr:`mixed`; the scenario checks the length). Each element obeys the range
    below; ``v_min < v_max`` holds UAV by UAV.

    Parameters
    ----------
    v_min, v_max : float
        Speed bounds in m/s, ``0 < v_min < v_max <= 1e4``.
    max_accel : float
        Limit on ``|v'|`` in m/s^2, ``> 0`` and ``<= 1e6`` (``inf``: none, the paper's
        setting).
    max_turn_rate : float
        Limit on ``|phi'|`` in rad/s, ``> 0`` and ``<= 1e4`` (``inf``: none).
    max_bank : float
        Bank-angle limit in rad, ``0 < max_bank < pi/2`` (``inf``: none, the default): the
        turn rate at speed ``v`` is at most ``g tan(max_bank) / v`` (the coordinated level
        turn; ``g`` = :data:`GRAVITY`), and at most ``max_turn_rate`` as well.
    max_roll_rate : float
        Limit on the rate of the bank command ``atan(v phi' / g)`` in rad/s, ``> 0`` and
        ``<= 1e4`` (``inf``: none, the default). It acts on the held input: it needs
        ``controller.sample_period``, and per control sample the bank moves by at most
        ``max_roll_rate * sample_period`` from the bank flown just before the sample (wings
        level at the start; :func:`roll_limited`).
    safety_radius : float
        Separation in metres below which two UAVs are in a close approach, ``>= 0``
        (default 10 m, a typical minimum for small fixed-wing UAVs; 0: no close-approach
        events). It only reports (:mod:`encircle.measure.separation`): the model has no collisions.
    """

    section = "uav"
    v_min: float | tuple = param(5.0, unit="m/s", gt=0, engine="VMIN", per_uav=True, doc="lowest speed")
    v_max: float | tuple = param(25.0, unit="m/s", gt=0, le=SPEED_MAX, engine="VMAX", per_uav=True,
                         doc="highest speed")
    max_accel: float | tuple = param(math.inf, unit="m/s^2", gt=0, le=ACCEL_MAX, inf_ok=True,
                             engine="MAXACC", per_uav=True,
                             doc="limit on |v'|")
    max_turn_rate: float | tuple = param(math.inf, unit="rad/s", gt=0, le=TURN_RATE_MAX, inf_ok=True,
                                 engine="MAXTURN", per_uav=True,
                                 doc="limit on |phi'|")
    max_bank: float | tuple = param(math.inf, unit="rad", gt=0, lt=_HALF_PI, inf_ok=True,
                            engine="MAXBANK", per_uav=True,
                            doc="bank-angle limit: |phi'| <= g tan(max_bank) / v")
    max_roll_rate: float | tuple = param(math.inf, unit="rad/s", gt=0, le=TURN_RATE_MAX, inf_ok=True,
                                 engine="MAXROLL", per_uav=True,
                                 doc="limit on the bank command's rate (needs "
                                     "controller.sample_period)")
    safety_radius: float = param(10.0, unit="m", ge=0,
                                 doc="close-approach separation (reported only; 0: off)")

    def _check(self):
        lengths = {name: len(getattr(self, name)) for name in PER_UAV
                   if isinstance(getattr(self, name), tuple)}
        if len(set(lengths.values())) > 1:
            shown = ", ".join(f"uav.{k} has {m}" for k, m in lengths.items())
            first = next(iter(lengths))
            raise ValidationError(f"uav.{first}", getattr(self, first),
                                  f"lists of one length (one value per UAV): {shown}")
        n = self.fleet_size or 1
        lo, hi = self.per_uav("v_min", n), self.per_uav("v_max", n)
        for i in range(n):
            if not lo[i] < hi[i]:
                key = "uav.v_min" + (f"[{i}]" if self.mixed else "")
                raise ValidationError(key, float(lo[i]), f"< uav.v_max"
                                      + (f"[{i}]" if self.mixed else "") + f" = {hi[i]:g}")

    @property
    def mixed(self) -> bool:
        """True when some limit is given per UAV (a tuple; :data:`PER_UAV`)."""
        return self.fleet_size is not None

    @property
    def fleet_size(self) -> int | None:
        """The length of the per-UAV lists (``None``: every limit is one number)."""
        for name in PER_UAV:
            value = getattr(self, name)
            if isinstance(value, tuple):
                return len(value)
        return None

    def per_uav(self, name: str, n: int) -> np.ndarray:
        """Limit ``name`` (one of :data:`PER_UAV`) of each of ``n`` UAVs, ``(n,)``."""
        value = getattr(self, name)
        if isinstance(value, tuple):
            if len(value) != n:
                raise ValidationError(f"uav.{name}", value,
                                      f"a list of n = {n} values, one per UAV (it has "
                                      f"{len(value)})")
            return np.array(value, float)
        return np.full(n, float(value))

    def fleet_table(self, n: int) -> np.ndarray:
        """``(n, len(PER_UAV))``: each UAV's limits, columns in :data:`PER_UAV` order (the
        engine's per-UAV table, :mod:`encircle.engine.fleet`)."""
        return np.stack([self.per_uav(name, n) for name in PER_UAV], axis=1)

    def envelope(self, name: str) -> float:
        """The fleet's extreme of limit ``name``: the lowest ``v_min``, else the highest
        value (one number for a uniform fleet: the value itself)."""
        value = getattr(self, name)
        if not isinstance(value, tuple):
            return value
        return min(value) if name == "v_min" else max(value)

    def of_uav(self, i: int) -> "UAVModel":
        """The limits of UAV ``i`` alone, as a uniform model (every field one number)."""
        return dataclasses.replace(self, **{
            name: getattr(self, name)[i] for name in PER_UAV
            if isinstance(getattr(self, name), tuple)})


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


@njit(cache=True, inline="always")
def turn_limit(v: float, max_turn_rate: float, max_bank: float) -> float:
    """The limit on ``|phi'|`` at speed ``v``: ``min(max_turn_rate, g tan(max_bank) / v)``.

    A fixed-wing aircraft in a coordinated level turn at bank ``phi_b`` turns at
    ``g tan(phi_b) / v`` (Beard and McLain, *Small Unmanned Aircraft*, 2012, the coordinated
    turn of ch. 9); ``max_bank`` of ``pi/2`` or more (``inf``) is no bank limit, and the
    result is ``max_turn_rate`` itself, bit for bit."""
    if max_bank < _HALF_PI and v > 0.0:
        lim = GRAVITY * math.tan(max_bank) / v
        if lim < max_turn_rate:
            return lim
    return max_turn_rate


@njit(cache=True, inline="always")
def bank_angle(v: float, dphi: float) -> float:
    """The bank of a coordinated level turn at rate ``phi'`` and speed ``v``:
    ``atan(v phi' / g)`` (rad; the inverse of :func:`bank_turn_rate`)."""
    return math.atan(v * dphi / GRAVITY)


@njit(cache=True, inline="always")
def bank_turn_rate(v: float, bank: float) -> float:
    """The turn rate ``g tan(bank) / v`` of a coordinated level turn at speed ``v``."""
    return GRAVITY * math.tan(bank) / v


@njit(cache=True, inline="always")
def roll_limited(v: float, dphi: float, bank_last: float, step: float) -> float:
    """The turn rate ``phi'`` whose bank (:func:`bank_angle`) is that of ``dphi`` moved at
    most ``step`` (rad) from ``bank_last``: the roll-rate limit over one control sample
    (``step = max_roll_rate * Ts``). ``dphi`` itself where the bank moves less."""
    bank = bank_angle(v, dphi)
    if bank > bank_last + step:
        return bank_turn_rate(v, bank_last + step)
    if bank < bank_last - step:
        return bank_turn_rate(v, bank_last - step)
    return dphi
