"""Wind: a constant velocity plus seeded gusts, added to the kinematics.

With wind ``w(t)`` the UAV model (``eqn:model``) becomes ``x' = v cos phi + w_x``,
``y' = v sin phi + w_y`` (``v, phi``: airspeed and heading; ``v' = u[0]``, ``phi' = u[1]``
unchanged). The wind field is uniform over the swarm (one ``w(t)`` for every UAV).

What a UAV measures: its controller uses its **air-relative** velocity ``v (cos phi, sin
phi)`` (airspeed and heading; the wind is an unmodelled disturbance), while neighbours' and
the target's positions are true. The speed observer measures positions, so it estimates the
ground speed along the heading, ``v + w . (cos phi, sin phi)``.

Steady-state formation error under constant wind (hand-derived; tested). With a target at
constant velocity ``v_t``, every UAV in range of the target, the steady state has ``p''_i =
0`` and ground velocity ``v_t``, so each UAV measures ``p'_i = v_t - w``; UAV-UAV velocity
differences vanish and the pair term with the target (``eqn:controllerCJ``) is ``k1
sig(e_i)^alpha1 + k2 sig(-w)^alpha2`` with ``e_i = p_i - p_t - P_i``. A rigid displacement
``e_i = e`` of the whole formation gives zero UAV-UAV position terms and ``c_i = 0`` for all
``i`` iff, component by component (``d`` = x, y)::

    e_d = sign(w_d) ((k2 / k1) |w_d|^alpha2)^(1 / alpha1)

— the formation settles downwind of its slot by ``e`` (linear law, ``tau = 0``:
``e = (k2 / k1) w``, 1.6 s times the wind at the paper's gains): the consensus cancels the
wind's effect on the velocity term through the ``k1`` position term.

Gusts: an Ornstein-Uhlenbeck process per component, stationary with standard deviation
``gust_std`` and correlation time ``gust_tau``, sampled exactly at ``gust_period`` spacing
(``g_{k+1} = g_k e^{-h/tau} + gust_std sqrt(1 - e^{-2h/tau}) N(0, 1)``, ``g_0`` drawn from
the stationary law) from a seeded generator before the compiled loop runs, and linearly
interpolated in between (so the right-hand side stays continuous in time;
:func:`encircle.engine.conditions.wind_at`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from encircle.errors import ValidationError
from encircle.model.limits import MAX_T_END, SEED_MAX, SPEED_MAX
from encircle.model.parameters import Component, param

__all__ = ["Wind", "steady_state_offset"]


@dataclass(frozen=True)
class Wind(Component):
    """Constant wind plus Ornstein-Uhlenbeck gusts (see the module docstring).

    Parameters
    ----------
    velocity : (float, float)
        Constant wind ``[w_x, w_y]`` in m/s, each within ``[-1e4, 1e4]``.
    gust_std : float
        Stationary standard deviation of each gust component, m/s, ``>= 0`` (0: no gusts)
        and ``<= 1e4``.
    gust_tau : float
        Correlation time of the gusts, s, ``> 0`` and ``<= 1e5``.
    gust_period : float
        Spacing of the tabulated gust samples, s, ``> 0`` and ``<= 1e5`` (the table's
        ``t_end / gust_period`` rows are bounded by :func:`~encircle.model.limits.check_run`).
    seed : int
        Seed of the gust generator, ``>= 0`` and ``<= 2**31 - 1``.
    """

    section = "wind"
    velocity: tuple = param((0.0, 0.0), unit="m/s", ge=-SPEED_MAX, le=SPEED_MAX, length=2,
                            sweep=True, doc="constant wind [w_x, w_y]")
    gust_std: float = param(0.0, unit="m/s", ge=0, le=SPEED_MAX,
                            doc="gust standard deviation per component")
    # times beyond the longest horizon (MAX_T_END) mean nothing for a run; the table's
    # rows, t_end / gust_period, are bounded by check_run
    gust_tau: float = param(2.0, unit="s", gt=0, le=MAX_T_END, doc="gust correlation time")
    gust_period: float = param(0.1, unit="s", gt=0, le=MAX_T_END, engine="WIND_PERIOD",
                               doc="spacing of the tabulated gusts")
    seed: int = param(0, "int", ge=0, le=SEED_MAX, doc="seed of the gust generator")

    def _check(self):
        if not isinstance(self.velocity, tuple):
            raise ValidationError("wind.velocity", self.velocity, "a list of 2 numbers [w_x, w_y]")

    @property
    def active(self) -> bool:
        return self.gust_std > 0 or any(w != 0.0 for w in self.velocity)

    def max_speed(self, t_end: float) -> float:
        """The largest wind speed over ``[0, t_end]``, m/s."""
        return float(np.hypot(*self.table(t_end).T).max())

    def table(self, t_end: float) -> np.ndarray:
        """Wind samples ``(K, 2)`` at ``t = k * gust_period`` (one row, constant, without
        gusts)."""
        w = np.asarray(self.velocity, float)
        if self.gust_std == 0:
            return w[None, :].copy()
        K = int(np.ceil(t_end / self.gust_period)) + 2
        rng = np.random.default_rng(self.seed)
        z = rng.standard_normal((K, 2))
        a = math.exp(-self.gust_period / self.gust_tau)
        b = self.gust_std * math.sqrt(1.0 - a * a)
        return w[None, :] + _ou_path(z, a, b, self.gust_std)


@njit(cache=True)
def _ou_path(z, a, b, std):
    """``g_0 = std z_0``, ``g_k = a g_{k-1} + b z_k`` row by row (compiled: a table has up
    to ``MAX_TABLE_ROWS`` rows; the same operations, so the same numbers, as numpy's)."""
    g = np.empty_like(z)
    for c in range(z.shape[1]):
        g[0, c] = std * z[0, c]
    for k in range(1, z.shape[0]):
        for c in range(z.shape[1]):
            g[k, c] = a * g[k - 1, c] + b * z[k, c]
    return g


def steady_state_offset(wind, k1: float, k2: float, tau: float) -> np.ndarray:
    """The formation's steady displacement ``e (2,)`` under constant ``wind (2,)`` m/s for
    the fractional law with gains ``k1, k2`` and power ``tau`` (module docstring)."""
    w = np.asarray(wind, float)
    a1, a2 = 2 * tau + 1, (2 * tau + 1) / (tau + 1)
    return np.sign(w) * ((k2 / k1) * np.abs(w) ** a2) ** (1 / a1)
