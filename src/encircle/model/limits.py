"""Bounds on sizes and magnitudes: what encircle accepts before it allocates or integrates.

Every bound lives here, as a named constant, so the scenario schema, the API and the command
line enforce the same numbers. They are far outside anything the paper or a realistic
mission uses (the paper: 4 UAVs, 150 s, positions within 200 m, speeds 5-25 m/s, gains near
1), and they keep two kinds of input out:

* sizes that would exhaust memory or time before a single result exists (an output grid of
  ``t_end / t_sample = 1e15`` samples, ``1e9`` random draws), rejected *before* anything is
  allocated, naming the key, the size it implies and what to change;
* magnitudes under which a double-precision run cannot mean anything physical (gains or
  radii near ``1e308``), rejected as validation errors so ``encircle validate`` catches them.

===================  ======================  ================================================
constant             value                   applies to
===================  ======================  ================================================
MAX_T_END            1e5 s (about 28 h)      ``t_end``
MAX_OUTPUT_SAMPLES   1 000 000               output times ``t_end / t_sample`` (+ 1) per run
MAX_OUTPUT_BYTES     512 MiB                 one engine batch's output arrays (runs x times
                                             x UAVs x 8 numbers x 8 bytes; a sweep chunk)
MAX_TABLE_ROWS       5 000 000               target table ``t_end / h`` (h = 0.01 s adaptive,
                                             dt / 2 rk4); noise table ``t_end / noise.period``
                                             times UAVs; gusts ``t_end / wind.gust_period``
MAX_STEPS            10 000 000              rk4 steps ``t_end / dt``; adaptive ``max_steps``;
                                             control samples ``t_end / sample_period``;
                                             broadcasts ``t_end / comm.period``
MAX_UAVS             16 384                  UAVs per scenario (``initial`` rows, ``n``)
MAX_RUNS             1 000 000               runs of a sweep (grid points x ``random.count``)
MAX_GRID_POINTS      100 000                 grid points of a sweep (each is validated), and
                                             values of one grid key (``linspace`` num)
MAX_TARGET_PERIODS   1 000                   periods of the paper manoeuvre's unicycle
                                             reading in ``t_end`` (its path is integrated)
MIN_PERIOD_STEPS     20                      the paper manoeuvre's ``target.period``, a
                                             circle's ``2 pi radius / speed``, in steps of
                                             the target table (0.01 s adaptive, dt / 2 rk4),
                                             at least: a shorter period aliases
POSITION_MAX         1e7 m                   initial x, y; target start, center, waypoints,
                                             recorded positions; formation offsets
DISTANCE_MAX         1e7 m                   ``formation.delta``, ``graph.R``,
                                             ``target.radius``
TARGET_EXTENT_MAX    1e8 m                   the target's position over ``[0, t_end]``
SPEED_MAX            1e4 m/s                 ``uav.v_max``, target speeds, observer initial
                                             speeds, ``wind.velocity``, ``wind.gust_std``
ACCEL_MAX            1e6 m/s^2               ``uav.max_accel`` (finite), ``target.amplitude``,
                                             the target's acceleration over ``[0, t_end]``
TURN_RATE_MAX        1e4 rad/s               ``uav.max_turn_rate`` (finite)
ANGLE_MAX            1e4 rad                 initial headings, ``target.heading``,
                                             ``target.phase``, formation angles
GAIN_MIN, GAIN_MAX   1e-6, 1e6               ``controller.k1, k2``, ``observer.l1, l2``
TAU_MAX              5                       ``controller.tau`` (lower bound: ``> -1/2``)
SIGMA_MAX            100                     ``graph.sigma`` (link quality at the range edge
                                             ``exp(-sigma)``; beyond, the consensus solve
                                             loses all precision)
NOISE_POSITION_MAX   1e4 m                   ``noise.position_std``
NOISE_HEADING_MAX    1e2 rad                 ``noise.heading_std``
TOL_MIN              1e-13                   ``rtol``, ``atol`` (each of a per-kind triple)
ATOL_MAX             1e3                     ``atol``
===================  ======================  ================================================

:func:`check_run` applies all of them to one scenario and its integration settings; it is
called by :func:`encircle.simulate_many` and by the scenario-file reader, so the API and
``encircle validate`` give the same message. :func:`check_count` is the size check the
sweep reader and :func:`encircle.simulation.sample_times` use.
"""

from __future__ import annotations

import math

import numpy as np

from .errors import ValidationError

__all__ = [
    "MAX_T_END", "MAX_OUTPUT_SAMPLES", "MAX_OUTPUT_BYTES", "MAX_TABLE_ROWS", "MAX_STEPS",
    "MAX_UAVS", "MAX_RUNS", "MAX_GRID_POINTS", "MAX_TARGET_PERIODS", "MIN_PERIOD_STEPS",
    "POSITION_MAX", "DISTANCE_MAX",
    "TARGET_EXTENT_MAX", "SPEED_MAX", "ACCEL_MAX", "TURN_RATE_MAX", "ANGLE_MAX", "GAIN_MIN",
    "GAIN_MAX", "TAU_MAX", "SIGMA_MAX", "NOISE_POSITION_MAX", "NOISE_HEADING_MAX", "TOL_MIN",
    "ATOL_MAX", "check_count", "check_run", "check_batch_bytes",
]

MAX_T_END = 1e5
MAX_OUTPUT_SAMPLES = 1_000_000
MAX_OUTPUT_BYTES = 512 * 2**20
MAX_TABLE_ROWS = 5_000_000
MAX_STEPS = 10_000_000
MAX_UAVS = 16_384
MAX_RUNS = 1_000_000
MAX_GRID_POINTS = 100_000
MAX_TARGET_PERIODS = 1_000
#: a periodic target's period in steps of the engine's target table, at least
MIN_PERIOD_STEPS = 20
POSITION_MAX = 1e7
DISTANCE_MAX = 1e7
TARGET_EXTENT_MAX = 1e8
SPEED_MAX = 1e4
ACCEL_MAX = 1e6
TURN_RATE_MAX = 1e4
ANGLE_MAX = 1e4
GAIN_MIN, GAIN_MAX = 1e-6, 1e6
TAU_MAX = 5.0
SIGMA_MAX = 100.0
NOISE_POSITION_MAX = 1e4
NOISE_HEADING_MAX = 1e2
TOL_MIN = 1e-13
ATOL_MAX = 1e3

#: numbers per UAV and output time in a batch's outputs (6 states, 2 inputs)
_NUMBERS_PER_SAMPLE = 8


def _fmt(x: float) -> str:
    return f"{x:.3g}" if abs(x) < 1e15 else f"{x:.2e}"


def check_count(field: str, value, size: float, limit: float, what: str, change: str):
    """Raise unless ``size <= limit``: ``field = value`` implies ``size`` ``what``.

    ``size`` is computed by the caller from the inputs without allocating (a float, so
    ``1e308 / 1e-9`` is ``inf``, never an ``OverflowError``); ``change`` says what to
    change, e.g. ``"raise t_sample or shorten t_end"``.
    """
    if not size <= limit:  # also catches NaN
        raise ValidationError(field, value, f"at most {_fmt(limit)} {what} (it gives "
                                            f"{_fmt(size)}: {change})")


def _bound(field, value, lo=None, hi=None, what=""):
    """``value`` (a number or array) within ``[lo, hi]`` in absolute value terms below."""
    if isinstance(value, (int, float)):
        worst = least = abs(value)
    else:
        a = np.abs(np.asarray(value, dtype=float))
        if a.size == 0:
            return
        worst, least = float(a.max()), float(a.min())
    if hi is not None and not worst <= hi:
        raise ValidationError(field, value, f"at most {_fmt(hi)}{what} in magnitude")
    if lo is not None and not least >= lo:
        raise ValidationError(field, value, f"at least {_fmt(lo)}{what}")


def check_run(scenario, t_end: float, method, ts: np.ndarray, checked: set | None = None) -> None:
    """Check one scenario with its horizon, integrator and output grid against every bound.

    Raises :class:`~encircle.errors.ValidationError` naming the field (as a scenario
    file's key path) and the bound. Cheap: nothing proportional to the run is allocated
    except a coarse sampling of the target (at most 2001 points). ``checked``: a set the
    caller keeps across scenarios of one batch, so a shared target is sampled once.
    """
    s = scenario
    if not t_end <= MAX_T_END:
        raise ValidationError("t_end", t_end, f"a finite number > 0 and <= {_fmt(MAX_T_END)} s")
    check_count("initial", f"{s.n} rows", s.n, MAX_UAVS, "UAVs", "fewer UAVs")
    _bound("initial.x", s.initial[:, 0], hi=POSITION_MAX, what=" m")
    _bound("initial.y", s.initial[:, 1], hi=POSITION_MAX, what=" m")
    _bound("initial.phi", s.initial[:, 3], hi=ANGLE_MAX, what=" rad")
    _bound("formation.delta", s.formation.delta, hi=DISTANCE_MAX, what=" m")
    if s.formation.angles is not None:
        _bound("formation.angles", s.formation.angles, hi=ANGLE_MAX, what=" rad")
    _bound("formation.offsets", s.formation.offsets, hi=POSITION_MAX, what=" m")
    _bound("graph.R", s.graph.R, hi=DISTANCE_MAX, what=" m")
    _bound("graph.sigma", s.graph.sigma, hi=SIGMA_MAX)
    c = s.controller
    for name, value in c.values().items():  # every law: its power, its gains and scales
        if name == "tau":
            if not value <= TAU_MAX:
                raise ValidationError("controller.tau", value, f"> -0.5 and <= {TAU_MAX:g}")
        elif name.startswith("k"):
            _bound(f"controller.{name}", value, lo=GAIN_MIN, hi=GAIN_MAX)
        elif isinstance(value, float) and name != "sample_period":
            _bound(f"controller.{name}", value, hi=GAIN_MAX)
    u = s.uav
    _bound("uav.v_max", u.v_max, hi=SPEED_MAX, what=" m/s")
    if math.isfinite(u.max_accel):
        _bound("uav.max_accel", u.max_accel, hi=ACCEL_MAX, what=" m/s^2 (inf: no limit)")
    if math.isfinite(u.max_turn_rate):
        _bound("uav.max_turn_rate", u.max_turn_rate, hi=TURN_RATE_MAX, what=" rad/s (inf: no limit)")
    if s.observer is not None:
        _bound("observer.l1", s.observer.l1, lo=GAIN_MIN, hi=GAIN_MAX)
        _bound("observer.l2", s.observer.l2, lo=GAIN_MIN, hi=GAIN_MAX)
        if s.observer_initial_speed is not None:
            _bound("observer.initial_speed", s.observer_initial_speed, hi=SPEED_MAX, what=" m/s")
        nz = s.noise
        _bound("noise.position_std", nz.position_std, hi=NOISE_POSITION_MAX, what=" m")
        _bound("noise.heading_std", nz.heading_std, hi=NOISE_HEADING_MAX, what=" rad")
        if nz.active:
            check_count("noise.period", nz.period, (t_end / nz.period + 2) * s.n, MAX_TABLE_ROWS,
                        "noise samples (t_end / noise.period x UAVs)",
                        "raise noise.period or shorten t_end")
    if s.comm.period > 0:  # every broadcast and inbox read ends an integrator step
        check_count("comm.period", s.comm.period, t_end / s.comm.period, MAX_STEPS,
                    "broadcasts (t_end / comm.period)", "raise comm.period or shorten t_end")
    w = s.wind
    _bound("wind.velocity", w.velocity, hi=SPEED_MAX, what=" m/s")
    _bound("wind.gust_std", w.gust_std, hi=SPEED_MAX, what=" m/s")
    if w.gust_std > 0:
        check_count("wind.gust_period", w.gust_period, t_end / w.gust_period + 2, MAX_TABLE_ROWS,
                    "gust samples (t_end / wind.gust_period)",
                    "raise wind.gust_period or shorten t_end")
    h = method.table_step() if hasattr(method, "table_step") else None
    if checked is None or (id(s.target), h) not in checked:
        _check_target(s.target, t_end, h)
        if checked is not None:
            checked.add((id(s.target), h))
    # the integrator: step counts and tolerances
    if c.sample_period is not None:
        check_count("controller.sample_period", c.sample_period, t_end / c.sample_period,
                    MAX_STEPS, "control samples (t_end / sample_period)",
                    "raise controller.sample_period or shorten t_end")
    name = getattr(method, "name", None)
    if name == "rk4":
        dt = method.dt
        check_count("integrator.dt", dt, t_end / dt, MAX_STEPS, "steps (t_end / dt)",
                    "raise integrator.dt or shorten t_end")
        if dt > t_end * (1 + 1e-12):
            raise ValidationError("integrator.dt", dt, f"<= t_end = {t_end:g} (a fixed step "
                                                       "longer than the horizon)")
        k = t_end / dt
        if abs(k - round(k)) > 1e-9 * max(1.0, k):
            raise ValidationError("integrator.dt", dt, f"a divisor of t_end = {t_end:g} (t_end / "
                                  f"dt = {k:.6g}; e.g. dt = {t_end / max(1, math.ceil(k)):.6g})")
        check_count("integrator.dt", dt, t_end / (dt / 2.0) + 3, MAX_TABLE_ROWS,
                    "target-table rows (t_end / (dt / 2))", "raise integrator.dt or shorten t_end")
    elif name == "adaptive":
        if method.max_steps > MAX_STEPS:
            raise ValidationError("integrator.max_steps", method.max_steps,
                                  f"an integer <= {MAX_STEPS}")
        _bound("integrator.rtol", method.rtol, lo=TOL_MIN)
        _bound("integrator.atol", method.atol, lo=TOL_MIN, hi=ATOL_MAX)
        check_count("t_end", t_end, t_end / h + 3, MAX_TABLE_ROWS,
                    f"target-table rows (t_end / {h:g} s)", "shorten t_end")


def _check_target(tgt, t_end: float, h: float | None = None) -> None:
    """The target's own parameters, then its motion sampled over ``[0, t_end]``. ``h``: the
    step of the engine's target table, which a periodic motion's period must span
    :data:`MIN_PERIOD_STEPS` times (else its interpolant is not the motion)."""
    from . import targets as T

    if isinstance(tgt, T.PaperManeuver):
        if tgt.reading == "unicycle":  # its position is integrated numerically, period by period
            check_count("target.period", tgt.period, t_end / tgt.period, MAX_TARGET_PERIODS,
                        "periods of the unicycle manoeuvre in t_end (t_end / target.period)",
                        "raise target.period or shorten t_end")
        _bound("target.speed", tgt.speed, hi=SPEED_MAX, what=" m/s")
        _bound("target.amplitude", tgt.amplitude, hi=ACCEL_MAX, what=" m/s^2")
        _bound("target.heading", tgt.heading, hi=ANGLE_MAX, what=" rad")
    elif isinstance(tgt, T.ConstantVelocity):
        _bound("target.velocity", tgt.velocity, hi=SPEED_MAX, what=" m/s")
        _bound("target.start", tgt.start, hi=POSITION_MAX, what=" m")
    elif isinstance(tgt, T.Circle):
        _bound("target.center", tgt.center, hi=POSITION_MAX, what=" m")
        _bound("target.radius", tgt.radius, hi=DISTANCE_MAX, what=" m")
        _bound("target.speed", tgt.speed, hi=SPEED_MAX, what=" m/s")
        _bound("target.phase", tgt.phase, hi=ANGLE_MAX, what=" rad")
    elif isinstance(tgt, T.Waypoints):
        _bound("target.points", tgt.points, hi=POSITION_MAX, what=" m")
        if tgt.speed is not None:
            _bound("target.speed", tgt.speed, hi=SPEED_MAX, what=" m/s")
    elif isinstance(tgt, T.Recorded):
        _bound("target.positions", tgt.positions, hi=POSITION_MAX, what=" m")
    if h is not None:
        period = name = shown = None  # the period, and the key that sets it
        if isinstance(tgt, T.PaperManeuver) and tgt.amplitude != 0:
            period, name, shown = tgt.period, "target.period", tgt.period
        elif isinstance(tgt, T.Circle) and tgt.speed != 0:
            period = 2.0 * math.pi * tgt.radius / abs(tgt.speed)
            name, shown = "target.speed", tgt.speed
        if period is not None and not period >= MIN_PERIOD_STEPS * h:
            raise ValidationError(name, shown, f"a motion whose period spans at least "
                                  f"{MIN_PERIOD_STEPS} steps of the target table "
                                  f"({MIN_PERIOD_STEPS * h:g} s; it is {period:.3g} s)")
    with np.errstate(all="ignore"):  # overflow here is what the checks below report
        bounds = _closed_form_bounds(tgt, t_end)
        if bounds is None:
            bounds = _sampled_bounds(tgt, t_end)
    pmax, vmax, amax = bounds
    if not all(math.isfinite(b) for b in bounds):
        raise ValidationError("target", "non-finite trajectory", "a motion with finite position, "
                              "velocity and acceleration on [0, t_end]")
    if not vmax <= SPEED_MAX:
        raise ValidationError("target", f"speed up to {_fmt(vmax)} m/s",
                              f"a motion with speed <= {_fmt(SPEED_MAX)} m/s on [0, t_end]")
    if not amax <= ACCEL_MAX:
        raise ValidationError("target", f"acceleration up to {_fmt(amax)} m/s^2",
                              f"a motion with acceleration <= {_fmt(ACCEL_MAX)} m/s^2 on [0, t_end]")
    if not pmax <= TARGET_EXTENT_MAX:
        raise ValidationError("target", f"|position| up to {_fmt(pmax)} m", f"a motion within "
                              f"{_fmt(TARGET_EXTENT_MAX)} m of the origin on [0, t_end]")


def _closed_form_bounds(tgt, t_end):
    """Upper bounds of |position| (per axis), speed and acceleration of the built-in
    closed-form motions over ``[0, t_end]`` (None for other motions)."""
    from . import targets as T

    if isinstance(tgt, T.PaperManeuver):
        w = 2.0 * math.pi / tgt.period
        A = abs(tgt.amplitude)
        if tgt.reading == "cartesian":  # lateral |v| <= min(2 A / w, A t), |a| <= A
            v = tgt.speed + min(2.0 * A / w, A * t_end)
            return tgt.speed * t_end + min(A / w * t_end + A / (w * w), A * t_end**2 / 2), v, A
        return tgt.speed * t_end, tgt.speed, tgt.speed * A  # unicycle: constant speed
    if isinstance(tgt, T.ConstantVelocity):
        v = float(np.hypot(*tgt.velocity))
        return float(np.max(np.abs(tgt.start))) + v * t_end, v, 0.0
    if isinstance(tgt, T.Circle):
        v = abs(tgt.speed)
        return float(np.max(np.abs(tgt.center))) + tgt.radius, v, v * v / tgt.radius
    return None


def _sampled_bounds(tgt, t_end):
    """The same bounds, from the motion sampled at 2001 times on ``[0, t_end]``."""
    t = np.linspace(0.0, t_end, 2001)
    try:
        p, v, a = (np.asarray(x, dtype=float) for x in tgt.sample(t))
    except ValidationError:
        raise
    except (ArithmeticError, ValueError, TypeError) as e:
        raise ValidationError("target", f"{type(tgt).__name__} ({type(e).__name__})",
                              "a motion that can be evaluated on [0, t_end]") from None
    if not (np.all(np.isfinite(p)) and np.all(np.isfinite(v)) and np.all(np.isfinite(a))):
        return math.inf, math.inf, math.inf
    return (float(np.max(np.abs(p))), float(np.max(np.hypot(v[:, 0], v[:, 1]))),
            float(np.max(np.hypot(a[:, 0], a[:, 1]))))


def check_batch_bytes(runs: int, times: int, n: int) -> None:
    """Raise unless one engine batch's outputs fit in :data:`MAX_OUTPUT_BYTES`."""
    size = float(runs) * times * n * _NUMBERS_PER_SAMPLE * 8
    if not size <= MAX_OUTPUT_BYTES:
        raise ValidationError("t_sample", f"{times} output times x {runs} runs x {n} UAVs",
                              f"at most {MAX_OUTPUT_BYTES // 2**20} MiB of outputs per batch (it "
                              f"needs {size / 2**20:.4g} MiB: raise t_sample, shorten t_end, or "
                              "simulate fewer runs at once, e.g. a smaller sweep.chunk_size)")
