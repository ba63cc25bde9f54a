"""Target motions. The target never reacts to the UAVs (paper, Problem formulation), so any
motion, even a user's Python callable or a recorded trajectory, is tabulated before the
compiled loop runs: position, velocity and acceleration on a fine grid, interpolated inside
(cubic Hermite for position and velocity, linear for acceleration; exact at grid nodes).

Each motion is a class with one method, ``sample(t) -> (p, v, a)`` for ``t: (K,)`` giving
three ``(K, 2)`` arrays. A new motion is a new class here; the engine does not know which
one it runs.

A motion checks its own parameters when it is built, and its path over a run's horizon in
:meth:`TargetMotion.check_bounds` (which :func:`encircle.model.limits.check_run` calls): the
speed, acceleration and extent of the path within the bounds of :mod:`encircle.model.limits`,
from closed-form bounds where the class gives them (:meth:`TargetMotion.closed_form_bounds`),
else from the motion sampled at 2001 times, and a periodic motion's period
(:meth:`TargetMotion.periodicity`) long enough for the engine's target table. A user's own
subclass gets the sampled check without writing anything.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np
from numpy.typing import ArrayLike

from encircle.errors import ValidationError, check_array, check_choice, check_real
from encircle.model.limits import (
    ACCEL_MAX,
    ANGLE_MAX,
    DISTANCE_MAX,
    MAX_TABLE_ROWS,
    MAX_TARGET_PERIODS,
    MIN_PERIOD_STEPS,
    POSITION_MAX,
    SPEED_MAX,
    TARGET_EXTENT_MAX,
    check_count,
    check_magnitude,
    format_bound,
)

__all__ = [
    "TargetMotion",
    "PaperManeuver",
    "ConstantVelocity",
    "Circle",
    "Waypoints",
    "Recorded",
    "FromCallable",
    "tabulate",
]


#: times at which a motion without closed-form bounds is sampled by its check
_CHECK_SAMPLES = 2001


class TargetMotion:
    """Base class: a target trajectory known in advance."""

    def sample(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return position, velocity, acceleration ``(K, 2)`` each at times ``t: (K,)``."""
        raise NotImplementedError

    def closed_form_bounds(self, t_end: float) -> tuple[float, float, float] | None:
        """Upper bounds of ``|position|`` (per axis), speed and acceleration over
        ``[0, t_end]``, or ``None`` (the default) to have :meth:`check_bounds` sample the
        motion instead."""
        return None

    def periodicity(self) -> tuple[float, str, object] | None:
        """``(period in s, the key that sets it, its value)`` of a periodic motion, whose
        period must span the engine's target table; ``None`` (the default): not periodic."""
        return None

    def check_bounds(self, t_end: float, h: float | None = None) -> None:
        """Raise a :class:`~encircle.errors.ValidationError` unless the motion over
        ``[0, t_end]`` is within the bounds of :mod:`encircle.model.limits`.

        ``h``: the step of the engine's target table, which a periodic motion's period must
        span :data:`~encircle.model.limits.MIN_PERIOD_STEPS` times (else its interpolant is
        not the motion); ``None``: no table. Cheap: a motion without
        :meth:`closed_form_bounds` is sampled at 2001 times.
        """
        if h is not None:
            found = self.periodicity()
            if found is not None and not found[0] >= MIN_PERIOD_STEPS * h:
                period, name, shown = found
                raise ValidationError(name, shown, f"a motion whose period spans at least "
                                      f"{MIN_PERIOD_STEPS} steps of the target table "
                                      f"({MIN_PERIOD_STEPS * h:g} s; it is {period:.3g} s)")
        with np.errstate(all="ignore"):  # overflow here is what the checks below report
            bounds = self.closed_form_bounds(t_end)
            if bounds is None:
                bounds = self._sampled_bounds(t_end)
        pmax, vmax, amax = bounds
        if not all(math.isfinite(b) for b in bounds):
            raise ValidationError("target", "non-finite trajectory", "a motion with finite "
                                  "position, velocity and acceleration on [0, t_end]")
        if not vmax <= SPEED_MAX:
            raise ValidationError("target", f"speed up to {format_bound(vmax)} m/s", f"a motion "
                                  f"with speed <= {format_bound(SPEED_MAX)} m/s on [0, t_end]")
        if not amax <= ACCEL_MAX:
            raise ValidationError("target", f"acceleration up to {format_bound(amax)} m/s^2",
                                  f"a motion with acceleration <= {format_bound(ACCEL_MAX)} "
                                  "m/s^2 on [0, t_end]")
        if not pmax <= TARGET_EXTENT_MAX:
            raise ValidationError("target", f"|position| up to {format_bound(pmax)} m",
                                  f"a motion within {format_bound(TARGET_EXTENT_MAX)} m of the "
                                  "origin on [0, t_end]")

    def _sampled_bounds(self, t_end: float) -> tuple[float, float, float]:
        """The bounds of :meth:`closed_form_bounds`, from the motion sampled on ``[0, t_end]``
        (``inf`` for a non-finite sample)."""
        t = np.linspace(0.0, t_end, _CHECK_SAMPLES)
        try:
            p, v, a = (np.asarray(x, dtype=float) for x in self.sample(t))
        except ValidationError:
            raise
        except (ArithmeticError, ValueError, TypeError) as e:
            raise ValidationError("target", f"{type(self).__name__} ({type(e).__name__})",
                                  "a motion that can be evaluated on [0, t_end]") from None
        if not (np.all(np.isfinite(p)) and np.all(np.isfinite(v)) and np.all(np.isfinite(a))):
            return math.inf, math.inf, math.inf
        return (float(np.max(np.abs(p))), float(np.max(np.hypot(v[:, 0], v[:, 1]))),
                float(np.max(np.hypot(a[:, 0], a[:, 1]))))


@dataclass(frozen=True)
class PaperManeuver(TargetMotion):
    """The paper's manoeuvre: start at the origin, speed 10 m/s, heading 0, input
    ``[0, 0.5 sin(2 pi t / 50)]`` (Simulation Results).

    ``reading="cartesian"`` (default, reading decision 2) takes the input as a Cartesian
    acceleration ``[a_x, a_y]``: ``x = 10 t``, ``y = 3.98 t - 31.7 sin(2 pi t / 50)``, a wavy
    path. ``reading="unicycle"`` takes it as the unicycle input ``[v', phi']``: the heading
    swings through 456 degrees and the path loops twice every 50 s.
    """

    reading: str = "cartesian"
    speed: float = 10.0
    heading: float = 0.0
    amplitude: float = 0.5
    period: float = 50.0

    def __post_init__(self):
        check_choice("target.reading", self.reading, ("cartesian", "unicycle"))
        check_real("target.speed", self.speed, ge=0)
        check_magnitude("target.speed", self.speed, SPEED_MAX, " m/s")
        check_real("target.heading", self.heading)
        check_magnitude("target.heading", self.heading, ANGLE_MAX, " rad")
        check_real("target.amplitude", self.amplitude)
        check_magnitude("target.amplitude", self.amplitude, ACCEL_MAX, " m/s^2")
        check_real("target.period", self.period, gt=0)

    def check_bounds(self, t_end: float, h: float | None = None) -> None:
        if self.reading == "unicycle":  # its position is integrated numerically, period by period
            check_count("target.period", self.period, t_end / self.period, MAX_TARGET_PERIODS,
                        "periods of the unicycle manoeuvre in t_end (t_end / target.period)",
                        "raise target.period or shorten t_end")
        super().check_bounds(t_end, h)

    def closed_form_bounds(self, t_end: float) -> tuple[float, float, float]:
        w = 2.0 * math.pi / self.period
        A = abs(self.amplitude)
        if self.reading == "cartesian":  # lateral |v| <= min(2 A / w, A t), |a| <= A
            v = self.speed + min(2.0 * A / w, A * t_end)
            return self.speed * t_end + min(A / w * t_end + A / (w * w), A * t_end**2 / 2), v, A
        return self.speed * t_end, self.speed, self.speed * A  # unicycle: constant speed

    def periodicity(self) -> tuple[float, str, object] | None:
        if self.amplitude == 0:
            return None  # a straight line
        return self.period, "target.period", self.period

    def sample(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        t = np.asarray(t, dtype=float)
        w = 2.0 * np.pi / self.period
        A = self.amplitude
        c0, s0 = np.cos(self.heading), np.sin(self.heading)
        if self.reading == "cartesian":
            # a = A sin(w t) e_y (rotated by the initial heading); closed-form integrals.
            along = np.stack([self.speed * t, np.zeros_like(t)], -1)
            lat_p = A / w * t - A / w**2 * np.sin(w * t)
            lat_v = A / w * (1.0 - np.cos(w * t))
            lat_a = A * np.sin(w * t)
            p_local = along + np.stack([np.zeros_like(t), lat_p], -1)
            v_local = np.stack([np.full_like(t, self.speed), lat_v], -1)
            a_local = np.stack([np.zeros_like(t), lat_a], -1)
            rot = np.array([[c0, -s0], [s0, c0]])
            return p_local @ rot.T, v_local @ rot.T, a_local @ rot.T
        # unicycle reading: v' = 0, phi' = A sin(w t) => phi = heading + A/w (1 - cos w t)
        phi = self.heading + A / w * (1.0 - np.cos(w * t))
        dphi = A * np.sin(w * t)
        v = self.speed * np.stack([np.cos(phi), np.sin(phi)], -1)
        a = self.speed * dphi[:, None] * np.stack([-np.sin(phi), np.cos(phi)], -1)
        p = _integrate_velocity(self, t)
        return p, v, a

    def _heading(self, t):
        w = 2.0 * np.pi / self.period
        return self.heading + self.amplitude / w * (1.0 - np.cos(w * t))


def _integrate_velocity(motion: PaperManeuver, t):
    """Position of the unicycle reading: integrate v(t) with a tight adaptive quadrature."""
    from scipy.integrate import solve_ivp

    t = np.asarray(t, dtype=float)
    if t.size == 0:
        return np.zeros((0, 2))

    def f(tt, _):
        phi = motion._heading(tt)
        return [motion.speed * np.cos(phi), motion.speed * np.sin(phi)]

    t_hi = max(float(t.max()), 0.0)
    if t_hi == 0.0:
        return np.zeros((t.size, 2))
    sol = solve_ivp(f, (0.0, t_hi), [0.0, 0.0], method="DOP853", rtol=1e-12, atol=1e-10,
                    dense_output=True)
    return sol.sol(np.clip(t, 0.0, t_hi)).T


@dataclass(frozen=True, eq=False)
class ConstantVelocity(TargetMotion):
    """Straight line at constant velocity from ``start``."""

    velocity: tuple = (10.0, 0.0)
    start: tuple = (0.0, 0.0)

    def __post_init__(self):
        check_array("target.velocity", self.velocity, (2,))
        check_magnitude("target.velocity", self.velocity, SPEED_MAX, " m/s")
        check_array("target.start", self.start, (2,))
        check_magnitude("target.start", self.start, POSITION_MAX, " m")

    def closed_form_bounds(self, t_end: float) -> tuple[float, float, float]:
        v = float(np.hypot(*self.velocity))
        return float(np.max(np.abs(self.start))) + v * t_end, v, 0.0

    def sample(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        t = np.asarray(t, dtype=float)[:, None]
        v0 = np.asarray(self.velocity, float)
        p = np.asarray(self.start, float) + v0 * t
        return p, np.broadcast_to(v0, p.shape).copy(), np.zeros_like(p)


@dataclass(frozen=True, eq=False)
class Circle(TargetMotion):
    """Uniform circular motion: ``center``, ``radius`` (m), ``speed`` (m/s, sign = direction),
    starting at angle ``phase`` (rad)."""

    center: tuple = (0.0, 0.0)
    radius: float = 200.0
    speed: float = 10.0
    phase: float = 0.0

    def __post_init__(self):
        check_array("target.center", self.center, (2,))
        check_magnitude("target.center", self.center, POSITION_MAX, " m")
        check_real("target.radius", self.radius, gt=0)
        check_magnitude("target.radius", self.radius, DISTANCE_MAX, " m")
        check_real("target.speed", self.speed)
        check_magnitude("target.speed", self.speed, SPEED_MAX, " m/s")
        check_real("target.phase", self.phase)
        check_magnitude("target.phase", self.phase, ANGLE_MAX, " rad")

    def closed_form_bounds(self, t_end: float) -> tuple[float, float, float]:
        v = abs(self.speed)
        return float(np.max(np.abs(self.center))) + self.radius, v, v * v / self.radius

    def periodicity(self) -> tuple[float, str, object] | None:
        if self.speed == 0:
            return None  # at rest
        return 2.0 * math.pi * self.radius / abs(self.speed), "target.speed", self.speed

    def sample(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        t = np.asarray(t, dtype=float)
        w = self.speed / self.radius
        th = self.phase + w * t
        c, s = np.cos(th), np.sin(th)
        p = np.asarray(self.center, float) + self.radius * np.stack([c, s], -1)
        v = self.radius * w * np.stack([-s, c], -1)
        a = -self.radius * w * w * np.stack([c, s], -1)
        return p, v, a


class _Spline(TargetMotion):
    """Shared by the motions defined by points: a C2 cubic spline of position in time."""

    def _build(self, times, points, field, shown=None):
        from scipy.interpolate import CubicSpline

        if times.shape[0] < 2 or np.any(np.diff(times) <= 0):
            raise ValidationError(field, times if times.size <= 6 else f"{times.size} times",
                                  "strictly increasing, with at least 2 samples")
        try:
            with np.errstate(all="ignore"):
                self._spl = CubicSpline(times, points, axis=0, bc_type="natural",
                                        extrapolate=True)
        except ValueError:  # scipy's: its slopes or their squares overflow
            if shown is None:
                shown = times if times.size <= 6 else f"{times.size} times"
            raise ValidationError(field, shown, "a timing a cubic spline can be fitted "
                                                "through (finite slopes)") from None

    def sample(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        t = np.asarray(t, dtype=float)
        s = self._spl
        return s(t), s(t, 1), s(t, 2)


class Waypoints(_Spline):
    """Pass through ``points (K, 2)`` at constant mean ``speed`` (or at given ``times (K,)``),
    along a C2 cubic spline so the acceleration is continuous."""

    def __init__(self, points: ArrayLike, speed: float | None = 10.0, times: ArrayLike | None = None):
        pts = check_array("target.points", points, (None, 2))
        check_magnitude("target.points", pts, POSITION_MAX, " m")
        field = "target.times" if times is not None else "target.speed"
        if times is None:
            speed = check_real("target.speed", speed, gt=0)
            check_magnitude("target.speed", speed, SPEED_MAX, " m/s")
            seg = np.hypot(*np.diff(pts, axis=0).T)
            if np.any(seg <= 0):
                raise ValidationError("target.points", "repeated point", "distinct consecutive waypoints")
            with np.errstate(over="ignore"):  # an overflow is _build's to report
                times = np.concatenate([[0.0], np.cumsum(seg) / speed])
        else:
            times = check_array("target.times", times, (pts.shape[0],))
        self.points, self.times, self.speed = pts, times, speed
        self._build(times, pts, field, None if field == "target.times" else speed)


class Recorded(_Spline):
    """A recorded trajectory: samples ``positions (K, 2)`` at ``times (K,)``, interpolated by a
    C2 cubic spline (velocity and acceleration are its derivatives)."""

    def __init__(self, times: ArrayLike, positions: ArrayLike):
        pos = check_array("target.positions", positions, (None, 2))
        check_magnitude("target.positions", pos, POSITION_MAX, " m")
        times = check_array("target.times", times, (pos.shape[0],))
        self.times, self.positions = times, pos
        self._build(times, pos, "target.times")


class FromCallable(TargetMotion):
    """A user's function ``fn(t: (K,)) -> positions (K, 2)``, or ``-> (p, v, a)`` when
    ``derivatives=True``. Without derivatives, velocity and acceleration are those of a cubic
    spline through the positions sampled at ``h`` seconds."""

    def __init__(self, fn: Callable, derivatives: bool = False, h: float = 0.01):
        if not callable(fn):
            raise ValidationError("target.fn", fn, "a callable fn(t) -> positions (K, 2)")
        self.fn, self.derivatives = fn, bool(derivatives)
        self.h = check_real("target.h", h, gt=0)

    def sample(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        t = np.asarray(t, dtype=float)
        if self.derivatives:
            out = self.fn(t)
            return tuple(check_array(f"target.fn(t)[{k}]", o, (t.size, 2)) for k, o in enumerate(out))
        from scipy.interpolate import CubicSpline

        lo, hi = float(t.min()) - 2 * self.h, float(t.max()) + 2 * self.h
        check_count("target.h", self.h, (hi - lo) / self.h + 2, MAX_TABLE_ROWS,
                    "samples of fn for its spline ((t_end + 4 h) / h)", "raise target.h")
        grid = np.arange(lo, hi + self.h, self.h)
        pos = check_array("target.fn(t)", self.fn(grid), (grid.size, 2))
        s = CubicSpline(grid, pos, axis=0)
        return s(t), s(t, 1), s(t, 2)


def tabulate(motion: TargetMotion, t_end: float, h: float) -> np.ndarray:
    """Tabulate ``motion`` on ``t = 0, h, 2h, ...`` up to past ``t_end``.

    Returns
    -------
    table : array (K, 6)
        Columns ``px, py, vx, vy, ax, ay``; row ``k`` is time ``k h``.
    """
    K = int(np.ceil(t_end / h + 1e-9)) + 2
    t = np.arange(K) * h
    p, v, a = motion.sample(t)
    table = np.concatenate([np.asarray(p), np.asarray(v), np.asarray(a)], axis=1)
    if not np.all(np.isfinite(table)):
        raise ValidationError("target", "non-finite trajectory", "finite position, velocity, acceleration")
    return np.ascontiguousarray(table, dtype=np.float64)
