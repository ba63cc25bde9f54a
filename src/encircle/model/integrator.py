"""Integrator choices as small classes: each knows its settings (declared parameters, section
``integrator``) and the target-table spacing it needs; the compiled loop that runs it is the
engine's (:func:`encircle.engine.batch.run_method`, keyed by the method's ``name``). Adding a
method means adding a class here and a compiled loop in the engine.

Also here, as the settings they are: the engine's :data:`PATHS` and the output grid
(:func:`sample_times`)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from numpy.typing import ArrayLike

from encircle.errors import ValidationError, check_array, check_real
from encircle.model.limits import ATOL_MAX, MAX_OUTPUT_SAMPLES, MAX_STEPS, TOL_MIN, check_count
from encircle.model.parameters import Component, param
from encircle.numerics.kernels import PAIRS

__all__ = ["RK4", "Adaptive", "make_method", "METHODS", "PATHS", "sample_times"]

#: the engine's paths :func:`encircle.simulate`'s ``path`` takes (``integrator.path`` in files)
PATHS = ("auto", "dense", "sparse")


@dataclass(frozen=True)
class RK4(Component):
    """Fixed-step classical Runge-Kutta, step ``dt`` seconds (robust on the non-Lipschitz
    right-hand side; residual chatter of order ``dt^(1/|tau|)``)."""

    section: ClassVar[str] = "integrator"
    name: ClassVar[str] = "rk4"
    order: ClassVar[int] = 4
    dt: float = param(0.01, unit="s", gt=0, doc="rk4: the fixed step")

    def table_step(self) -> float:
        # RK4 stages sit at t, t + dt/2, t + dt: table nodes, so the target is exact there.
        return self.dt / 2.0

    def check_sample_period(self, Ts):
        if Ts is not None:
            k = Ts / self.dt
            if abs(k - round(k)) > 1e-9 * max(1.0, k) or round(k) < 1:
                raise ValidationError("integrator.dt", self.dt,
                                      f"a divisor of controller.sample_period = {Ts:g}")

    def settings(self) -> dict:
        return {"method": self.name, "dt": self.dt}


@dataclass(frozen=True)
class Adaptive(Component):
    """An explicit Runge-Kutta 5(4) pair with dense output, error control on ``rtol`` and
    ``atol`` (SI units), with bounded work: steps never below ``h_min`` and at most
    ``max_steps`` steps (see :func:`encircle.engine.dopri.run_dopri`).

    ``pair`` is Tsitouras's 5(4) (default; smaller error constants: on the paper's ten runs
    at the default tolerance 26 % fewer evaluations than Dormand-Prince for the same
    accuracy budget) or Dormand-Prince's (``"dopri5"``, the tableau of scipy's ``RK45``),
    which is the cheaper one for the strongest finite-time laws (about half the evaluations
    at ``tau = -0.43``, where the chattering after convergence sets the step; the model
    page's "What tau < 0 costs").
    Both run in the same compiled loop (the tableau is an argument,
    :data:`encircle.numerics.kernels.PAIRS`).

    ``atol`` is one number for every state, or a triple ``(position m, speed m/s,
    heading rad)``.
    """

    section: ClassVar[str] = "integrator"
    name: ClassVar[str] = "adaptive"
    order: ClassVar[int] = 5
    rtol: float = param(1e-9, ge=TOL_MIN, lt=1, doc="adaptive: relative tolerance")
    atol: float | tuple = param(1e-9, ge=TOL_MIN, le=ATOL_MAX, length=3,
                                doc="adaptive: absolute tolerance, or (position m, speed m/s, "
                                    "heading rad)")
    h0: float = param(0.01, unit="s", gt=0, doc="adaptive: first step")
    h_min: float = param(1e-7, unit="s", gt=0, doc="adaptive: smallest step (then accepted)")
    h_max: float = param(1.0, unit="s", gt=0, doc="adaptive: largest step")
    max_steps: int = param(200_000, "int", ge=10, le=MAX_STEPS,
                           doc="adaptive: step budget; then fixed steps, flagged limited")
    observer_dt: float = param(0.002, unit="s", gt=0,
                               doc="adaptive: RK4 sub-step of the observer riding the plant")
    pair: str = param("tsit5", "choice", choices=tuple(PAIRS),
                      doc="adaptive: the 5(4) pair, Tsitouras's or Dormand-Prince's (scipy's "
                          "RK45)")
    sliding_band: float = param(0.0, unit="m", ge=0, le=1.0,
                                doc="adaptive: a UAV whose formation error stays within this "
                                    "band over a step has its speed and heading errors counted "
                                    "by the position error they make in the step; its tail "
                                    "error is then about the band (0: off)")
    exact_tail: str = param("exact", "choice", choices=("exact", "integrated"),
                            doc="adaptive: after a finite-time law's or observer's "
                                "convergence, follow its exact solution (the swarm on its "
                                "slots, the estimate on the speed: 'exact') or integrate "
                                "the chatter ('integrated')")

    def _check(self):
        if not self.h_max > self.h_min:
            raise ValidationError("integrator.h_max", self.h_max,
                                  f"> integrator.h_min = {self.h_min:g}")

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
                "h_max": self.h_max, "max_steps": self.max_steps, "observer_dt": self.observer_dt,
                "pair": self.pair, "sliding_band": self.sliding_band,
                "exact_tail": self.exact_tail}


METHODS = {"rk4": RK4, "adaptive": Adaptive}


def make_method(method, dt=None, rtol=None, atol=None):
    """Build the integrator from ``simulate``'s arguments."""
    if isinstance(method, Component) and method.section == "integrator":
        for name, v in (("dt", dt), ("rtol", rtol), ("atol", atol)):
            if v is not None:  # the method object carries its own settings
                raise ValidationError(name, v, f"omitted with method={method!r} (set it "
                                               f"there)")
        return method
    if not isinstance(method, str) or method not in METHODS:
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


def sample_times(t_end: float, t_sample: float | ArrayLike | None = None) -> np.ndarray:
    """The output grid: ``t_sample`` as a spacing (float) or explicit times, default 0.1 s."""
    if t_sample is None:
        t_sample = 0.1
    if np.ndim(t_sample) == 0:
        h = check_real("t_sample", t_sample, gt=0)
        check_count("t_sample", h, t_end / h + 1, MAX_OUTPUT_SAMPLES,
                    "output times (t_end / t_sample + 1)", "raise t_sample or shorten t_end")
        k = int(math.floor(t_end / h + 1e-9))
        ts = np.arange(k + 1) * h
        if t_end - ts[-1] > 1e-9 * max(1.0, t_end):
            ts = np.append(ts, t_end)
        return ts
    ts = check_array("t_sample", t_sample, (None,))
    check_count("t_sample", f"{ts.size} times", ts.size, MAX_OUTPUT_SAMPLES, "output times",
                "fewer times")
    if ts.size < 2 or np.any(np.diff(ts) <= 0) or ts[0] < 0 or ts[-1] > t_end * (1 + 1e-12):
        # two at least: the metrics are integrals and rates over the output grid
        raise ValidationError("t_sample", ts, f"at least 2 increasing times within [0, t_end "
                                              f"= {t_end:g}]")
    return ts
