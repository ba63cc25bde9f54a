"""Integrator choices as small classes: each knows its settings, the target-table spacing it
needs, and which compiled batch loop runs it. Adding a method means adding a class here."""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from ..errors import ValidationError, check_array, check_int, check_real
from . import integrators as _it

__all__ = ["RK4", "Adaptive", "make_method", "METHODS"]


@dataclass(frozen=True)
class RK4:
    """Fixed-step classical Runge-Kutta, step ``dt`` seconds (robust on the non-Lipschitz
    right-hand side; residual chatter of order ``dt^(1/|tau|)``)."""

    dt: float = 0.01
    name = "rk4"
    order = 4

    def __post_init__(self):
        object.__setattr__(self, "dt", check_real("dt", self.dt, gt=0))

    def table_step(self) -> float:
        # RK4 stages sit at t, t + dt/2, t + dt: table nodes, so the target is exact there.
        return self.dt / 2.0

    def check_sample_period(self, Ts):
        if Ts is not None:
            k = Ts / self.dt
            if abs(k - round(k)) > 1e-9 * max(1.0, k) or round(k) < 1:
                raise ValidationError("dt", self.dt, f"a divisor of controller.sample_period = {Ts:g}")

    def settings(self) -> dict:
        return {"method": self.name, "dt": self.dt}

    def run(self, parallel, y0, par, off, ttab, tidx, noise, nidx, t_end, ts, oy, ou, ol, ev, nev, st):
        f = _it.batch_rk4_parallel if parallel else _it.batch_rk4_serial
        with numba.parallel_chunksize(1):  # runs differ in cost: hand them out one by one
            f(y0, par, off, ttab, tidx, noise, nidx, self.dt, t_end, ts, oy, ou, ol, ev, nev, st)


@dataclass(frozen=True)
class Adaptive:
    """Dormand-Prince 5(4) with dense output, error control on ``rtol`` and ``atol``
    (SI units), with bounded work: steps never below ``h_min`` and at most ``max_steps``
    steps (see :func:`encircle.engine.integrators.run_dopri`).

    ``atol`` is one number for every state, or a triple ``(position m, speed m/s,
    heading rad)``.
    """

    rtol: float = 1e-9
    atol: float = 1e-9
    h0: float = 0.01
    h_min: float = 1e-7
    h_max: float = 1.0
    max_steps: int = 200_000
    observer_dt: float = 0.002
    name = "adaptive"
    order = 5

    def __post_init__(self):
        object.__setattr__(self, "rtol", check_real("rtol", self.rtol, gt=0, lt=1))
        if np.ndim(self.atol) == 0:
            object.__setattr__(self, "atol", check_real("atol", self.atol, gt=0))
        else:
            a = check_array("atol", self.atol, (3,))
            if np.any(a <= 0):
                raise ValidationError("atol", a, "> 0 (each of position, speed, heading)")
            object.__setattr__(self, "atol", tuple(float(x) for x in a))
        object.__setattr__(self, "h0", check_real("h0", self.h0, gt=0))
        object.__setattr__(self, "h_min", check_real("h_min", self.h_min, gt=0))
        object.__setattr__(self, "h_max", check_real("h_max", self.h_max, gt=self.h_min))
        object.__setattr__(self, "max_steps", check_int("max_steps", self.max_steps, ge=10))
        object.__setattr__(self, "observer_dt", check_real("observer_dt", self.observer_dt, gt=0))

    def atol_vector(self) -> np.ndarray:
        """Absolute tolerance of each state column ``x, y, v, phi``."""
        a = self.atol
        p, v, h = (a, a, a) if np.ndim(a) == 0 else a
        return np.array([p, p, v, h])

    def table_step(self) -> float:
        return 0.01

    def check_sample_period(self, Ts):
        return None

    def settings(self) -> dict:
        return {"method": self.name, "rtol": self.rtol, "atol": self.atol, "h_min": self.h_min,
                "h_max": self.h_max, "max_steps": self.max_steps, "observer_dt": self.observer_dt}

    def run(self, parallel, y0, par, off, ttab, tidx, noise, nidx, t_end, ts, oy, ou, ol, ev, nev, st):
        f = _it.batch_dopri_parallel if parallel else _it.batch_dopri_serial
        with numba.parallel_chunksize(1):  # runs differ in cost: hand them out one by one
            f(y0, par, off, ttab, tidx, noise, nidx, self.rtol, self.atol_vector(), self.h0, self.h_min,
              self.h_max, self.max_steps, self.observer_dt, t_end, ts, oy, ou, ol, ev, nev, st)


METHODS = {"rk4": RK4, "adaptive": Adaptive}


def make_method(method, dt=None, rtol=None, atol=None):
    """Build the integrator from ``simulate``'s arguments."""
    if isinstance(method, (RK4, Adaptive)):
        return method
    if method not in METHODS:
        raise ValidationError("method", method, "one of 'rk4', 'adaptive'")
    if method == "rk4":
        if rtol is not None or atol is not None:
            raise ValidationError("rtol", rtol if rtol is not None else atol,
                                  "omitted with method='rk4' (fixed step: set dt)")
        return RK4() if dt is None else RK4(dt=dt)
    if dt is not None:
        raise ValidationError("dt", dt, "omitted with method='adaptive' (set rtol, atol)")
    kw = {k: v for k, v in (("rtol", rtol), ("atol", atol)) if v is not None}
    return Adaptive(**kw)
