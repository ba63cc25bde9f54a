"""Bounds on sizes and magnitudes: what encircle accepts before it allocates or integrates.

Every bound is a named constant here, so the scenario schema, the API and the command line
enforce the same numbers. They are far outside anything the paper or a realistic mission
uses (the paper: 4 UAVs, 150 s, positions within 200 m, speeds 5-25 m/s, gains near 1), and
they keep two kinds of input out:

* sizes that would exhaust memory or time before a single result exists (an output grid of
  ``t_end / t_sample = 1e15`` samples, ``1e9`` random draws), rejected *before* anything is
  allocated, naming the key, the size it implies and what to change;
* magnitudes under which a double-precision run cannot mean anything physical (gains or
  radii near ``1e308``), rejected as validation errors so ``encircle validate`` catches them.

Each value is checked once, where it is declared: a component's parameter by its
:func:`~encircle.model.parameters.param` declaration (``le=SPEED_MAX``, ...), a formation's,
a target motion's or a scenario's arrays by their constructor (:func:`check_magnitude`).
:func:`check_run` adds only what needs the horizon, the integrator or a size: counts of
steps, samples and table rows, and the target's motion over ``[0, t_end]``
(:meth:`TargetMotion.check_bounds <encircle.model.targets.TargetMotion.check_bounds>`).

===================  ======================  ================================================
constant             value                   applies to
===================  ======================  ================================================
MAX_T_END            1e5 s (about 28 h)      ``t_end``; declared on the conditions' times
                                             ``comm.period``, ``comm.latency``,
                                             ``comm.jitter``, ``noise.period``,
                                             ``wind.gust_period``, ``wind.gust_tau`` (a time
                                             beyond the longest horizon means nothing)
MAX_OUTPUT_SAMPLES   1 000 000               output times ``t_end / t_sample`` (+ 1) per run
MAX_OUTPUT_BYTES     512 MiB                 one run's output arrays (times x UAVs x 8
                                             numbers x 8 bytes); a batch beyond it is
                                             simulated in parts
MAX_TABLE_ROWS       5 000 000               target table ``t_end / h`` (h = 0.01 s adaptive,
                                             dt / 2 rk4); noise table ``t_end / noise.period``
                                             times UAVs; gusts ``t_end / wind.gust_period``
MAX_STEPS            10 000 000              rk4 steps ``t_end / dt``; adaptive ``max_steps``;
                                             control samples ``t_end / sample_period``;
                                             broadcasts ``t_end / comm.period``
MAX_RING_MESSAGES    1 000 000               messages a run's ring keeps: UAVs x
                                             ``(comm.jitter + comm.latency) / comm.period
                                             + 2`` (at most every broadcast of the run)
MAX_TABLE_BYTES      512 MiB                 the target, noise and gust tables and message
                                             rings of one engine batch (a batch beyond it is
                                             simulated in parts, bit for bit the same)
MAX_UAVS             16 384                  UAVs per scenario (``initial`` rows, ``n``)
MAX_RUNS             1 000 000               runs of a sweep (grid points x ``random.count``)
MAX_GRID_POINTS      100 000                 grid points of a sweep (each is validated), and
                                             values of one grid key (``linspace`` num)
MAX_TRIALS           100 000                 trials of a tune (``tune.trials``, ``--trials``;
                                             also ``tune.population``, ``tune.startup``)
MAX_WORKERS          1 024                   local worker processes (``--workers``)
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
TURN_RATE_MAX        1e4 rad/s               ``uav.max_turn_rate``, ``uav.max_roll_rate``
                                             (finite)
ANGLE_MAX            1e4 rad                 initial headings, ``target.heading``,
                                             ``target.phase``, formation angles
GAIN_MIN, GAIN_MAX   1e-6, 1e6               ``controller.k1, k2``, ``observer.l1, l2``;
                                             GAIN_MAX also the bounded law's ``s_p, s_v``
TAU_MAX              5                       ``controller.tau`` (lower bound: ``> -1/2``)
SIGMA_MAX            100                     ``graph.sigma`` (link quality at the range edge
                                             ``exp(-sigma)``; beyond, the consensus solve
                                             loses all precision)
NOISE_POSITION_MAX   1e4 m                   ``noise.position_std``
NOISE_HEADING_MAX    1e2 rad                 ``noise.heading_std``
TOL_MIN              1e-13                   ``rtol``, ``atol`` (each of a per-kind triple)
ATOL_MAX             1e3                     ``atol``
SEED_MAX             2**31 - 1               ``comm.seed``, ``noise.seed``, ``wind.seed``
===================  ======================  ================================================

:func:`check_run` also checks what the horizon and the integrator's grid imply for the
conditions: every fault strikes within ``[0, t_end]`` (``faults[k].t``, ``k`` its place in
the list as given), and under ``rk4`` ``controller.sample_period``, ``comm.period`` and
``comm.latency`` lie on the ``dt`` grid.

:func:`check_run` is called by :func:`encircle.simulate_many` and by the scenario-file
reader (so by the sweep reader for every grid point too), so the API, ``encircle run`` and
``encircle validate`` give the same message; :func:`check_tables` is its part on the
real-conditions tables alone (for a horizon without an integrator). :func:`check_count` is
the size check the sweep reader and :func:`encircle.run.simulation.sample_times` use;
:func:`check_magnitude` the magnitude check of arrays; :func:`format_bound` writes a bound
as every message does.
"""

from __future__ import annotations

import math

import numpy as np

from encircle.errors import ValidationError, ValidationErrors

__all__ = [
    "MAX_T_END", "MAX_OUTPUT_SAMPLES", "MAX_OUTPUT_BYTES", "MAX_TABLE_ROWS", "MAX_STEPS",
    "MAX_RING_MESSAGES", "MAX_TABLE_BYTES", "MAX_UAVS", "DENSE_MAX_N", "MAX_RUNS",
    "MAX_GRID_POINTS", "MAX_TRIALS", "MAX_WORKERS", "MAX_TARGET_PERIODS",
    "MIN_PERIOD_STEPS", "POSITION_MAX", "DISTANCE_MAX", "TARGET_EXTENT_MAX", "SPEED_MAX",
    "ACCEL_MAX", "TURN_RATE_MAX", "ANGLE_MAX", "GAIN_MIN", "GAIN_MAX", "TAU_MAX", "SIGMA_MAX",
    "NOISE_POSITION_MAX", "NOISE_HEADING_MAX", "TOL_MIN", "ATOL_MAX", "SEED_MAX",
    "format_bound", "check_count", "check_magnitude", "check_run", "check_tables",
    "check_batch_bytes",
]

MAX_T_END = 1e5
MAX_OUTPUT_SAMPLES = 1_000_000
MAX_OUTPUT_BYTES = 512 * 2**20
MAX_TABLE_ROWS = 5_000_000
MAX_STEPS = 10_000_000
#: messages a run's ring keeps (slots x UAVs, 80 bytes each: 80 MB)
MAX_RING_MESSAGES = 1_000_000
#: the tables and rings of one engine batch; the runs of a larger batch are split in parts
MAX_TABLE_BYTES = 512 * 2**20
MAX_UAVS = 16_384
#: the largest swarm the engine's dense path runs (all pairs, a direct solve); above it the
#: neighbour-list path (:mod:`encircle.engine.swarm`)
DENSE_MAX_N = 56
MAX_RUNS = 1_000_000
MAX_GRID_POINTS = 100_000
MAX_TRIALS = 100_000
MAX_WORKERS = 1024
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
#: the largest seed of a scenario's generators (the engine receives ``comm.seed`` as a
#: number of its parameter vector; the other seeds share the range so a file's seeds agree)
SEED_MAX = 2**31 - 1

#: numbers per UAV and output time in a batch's outputs (6 states, 2 inputs)
_NUMBERS_PER_SAMPLE = 8


def format_bound(x: float) -> str:
    """``x`` as the size and magnitude messages write it (``1e+06``, ``1.8e+08``)."""
    return f"{x:.3g}" if abs(x) < 1e15 else f"{x:.2e}"


def check_count(field: str, value, size: float, limit: float, what: str, change: str):
    """Raise unless ``size <= limit``: ``field = value`` implies ``size`` ``what``.

    ``size`` is computed by the caller from the inputs without allocating (a float, so
    ``1e308 / 1e-9`` is ``inf``, never an ``OverflowError``); ``change`` says what to
    change, e.g. ``"raise t_sample or shorten t_end"``.
    """
    if not size <= limit:  # also catches NaN
        raise ValidationError(field, value, f"at most {format_bound(limit)} {what} (it gives "
                                            f"{format_bound(size)}: {change})")


def check_magnitude(field: str, value, hi: float, what: str = "") -> None:
    """Raise unless every entry of ``value`` (a number or an array) is at most ``hi`` in
    absolute value; ``what`` is the unit as the message shows it (``" m/s"``)."""
    if isinstance(value, (int, float)):
        worst = abs(value)
    else:
        a = np.abs(np.asarray(value, dtype=float))
        if a.size == 0:
            return
        worst = float(a.max())
    if not worst <= hi:
        raise ValidationError(field, value, f"at most {format_bound(hi)}{what} in magnitude")


def check_run(scenario, t_end: float, method, ts: np.ndarray, checked: set | None = None) -> None:
    """Check one scenario with its horizon, integrator and output grid against every bound
    that needs them (the values on their own were checked where they are declared).

    Raises :class:`~encircle.errors.ValidationError` naming the field (as a scenario
    file's key path) and the bound; :class:`~encircle.errors.ValidationErrors` when
    several fields are beyond their bounds (each is checked: a file's reader lists them
    all). Cheap: nothing proportional to the run is allocated except a coarse sampling of
    the target (at most 2001 points). ``checked``: a set the caller keeps across scenarios
    of one batch, so a shared target is sampled once.
    """
    s = scenario
    if not t_end <= MAX_T_END:  # every count below would be beyond its bound too
        raise ValidationError("t_end", t_end,
                              f"a finite number > 0 and <= {format_bound(MAX_T_END)} s")
    found: list[ValidationError] = []

    def check(fn, *args):
        try:
            fn(*args)
        except ValidationError as e:
            found.append(e)

    check(check_count, "initial", f"{s.n} rows", s.n, MAX_UAVS, "UAVs", "fewer UAVs")
    _table_sizes(s, t_end, check)
    for k, f in enumerate(s.faults.faults):
        if f.t > t_end:  # it would never strike, yet be listed among the run's events
            found.append(ValidationError(
                s.faults.key(k, "t"), f.t, f"<= t_end = {t_end:g} s (a fault strikes within "
                "the run: give an earlier time or a longer t_end)"))
    h = method.table_step() if hasattr(method, "table_step") else None
    if checked is None or (id(s.target), h) not in checked:
        n_found = len(found)
        check(s.target.check_bounds, t_end, h)
        if checked is not None and len(found) == n_found:
            checked.add((id(s.target), h))
    # the integrator: step counts and table rows, and the instants that must be on its grid
    c = s.controller
    if c.sample_period is not None:
        check(check_count, "controller.sample_period", c.sample_period, t_end / c.sample_period,
              MAX_STEPS, "control samples (t_end / sample_period)",
              "raise controller.sample_period or shorten t_end")
    name = getattr(method, "name", None)
    if name == "rk4":
        n_found = len(found)
        check(_check_rk4_step, method.dt, t_end)
        if len(found) == n_found:  # a step beyond its bounds has no grid to check against
            check(method.check_sample_period, c.sample_period)
            check(s.comm.check_grid, method.dt)
    elif name == "adaptive":
        check(check_count, "t_end", t_end, t_end / h + 3, MAX_TABLE_ROWS,
              f"target-table rows (t_end / {h:g} s)", "shorten t_end")
    if ts is not None:  # its outputs (a batch of runs is simulated in parts that fit)
        check(check_batch_bytes, 1, len(ts), s.n)
    if found:
        raise found[0] if len(found) == 1 else ValidationErrors(found)


def check_tables(scenario, t_end: float) -> None:
    """The real conditions' sizes of :func:`check_run`, for a horizon alone: the noise and
    gust tables, the broadcasts and the message ring of a run to ``t_end`` (each raised as
    :func:`check_run` does; the fault times are not checked: a horizon shorter than the
    run's may be asked for, as by :func:`encircle.run.simulation.evaluate_rhs`)."""
    found: list[ValidationError] = []

    def check(fn, *args):
        try:
            fn(*args)
        except ValidationError as e:
            found.append(e)

    _table_sizes(scenario, t_end, check)
    if found:
        raise found[0] if len(found) == 1 else ValidationErrors(found)


def _table_sizes(s, t_end: float, check) -> None:
    """Every size the real conditions imply over ``[0, t_end]``, each through ``check``
    (the caller's collector), before anything is allocated."""
    nz = s.noise
    # the noise table exists only for an observer, or a law that uses measurements
    if (s.observer is not None and nz.active) or s.measured_table:
        check(check_count, "noise.period", nz.period, (t_end / nz.period + 2) * s.n,
              MAX_TABLE_ROWS, "noise samples (t_end / noise.period x UAVs)",
              "raise noise.period or shorten t_end")
    if s.measured_table and nz.target_period is not None:
        check(check_count, "noise.target_period", nz.target_period,
              (t_end / nz.target_period + 2) * (s.n + 1), MAX_TABLE_ROWS,
              "target samples (t_end / noise.target_period x UAVs)",
              "raise noise.target_period or shorten t_end")
    cm = s.comm
    if cm.active:  # every broadcast and inbox read ends an integrator step
        check(_check_comm, cm, s.n, t_end)
    w = s.wind
    if w.gust_std > 0:
        check(check_count, "wind.gust_period", w.gust_period, t_end / w.gust_period + 2,
              MAX_TABLE_ROWS, "gust samples (t_end / wind.gust_period)",
              "raise wind.gust_period or shorten t_end")


def _check_comm(comm, n: int, t_end: float) -> None:
    """The broadcasts, then the message ring: ``n`` senders' broadcasts still in flight (at
    most every broadcast of the run), named by the delay that makes it long (one message:
    the ring's count assumes the broadcasts')."""
    check_count("comm.period", comm.period, t_end / comm.period, MAX_STEPS,
                "broadcasts (t_end / comm.period)", "raise comm.period or shorten t_end")
    slots = comm.ring_slots(t_end)
    key = "jitter" if comm.jitter >= comm.latency else "latency"
    change = f"raise comm.period or lower comm.{key}"
    if slots < comm.ring_slots():  # every broadcast of the run is kept: the horizon counts
        change += ", or shorten t_end"
    check_count(f"comm.{key}", getattr(comm, key), slots * n, MAX_RING_MESSAGES,
                "messages in flight per run (UAVs x ((comm.jitter + comm.latency) / "
                "comm.period + 2))", change)


def _check_rk4_step(dt: float, t_end: float) -> None:
    """The fixed step against the horizon (one message: each check assumes the one before)."""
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


def check_batch_bytes(runs: int, times: int, n: int) -> None:
    """Raise unless one engine batch's outputs fit in :data:`MAX_OUTPUT_BYTES` (``runs =
    1``: one run's, as :func:`check_run` checks them)."""
    size = float(runs) * times * n * _NUMBERS_PER_SAMPLE * 8
    if not size <= MAX_OUTPUT_BYTES and runs == 1:
        raise ValidationError("t_sample", f"{times} output times x {n} UAVs",
                              f"at most {MAX_OUTPUT_BYTES // 2**20} MiB of outputs per run (it "
                              f"needs {size / 2**20:.4g} MiB: raise t_sample or shorten t_end)")
    if not size <= MAX_OUTPUT_BYTES:
        raise ValidationError("t_sample", f"{times} output times x {runs} runs x {n} UAVs",
                              f"at most {MAX_OUTPUT_BYTES // 2**20} MiB of outputs per batch (it "
                              f"needs {size / 2**20:.4g} MiB: raise t_sample, shorten t_end, or "
                              "simulate fewer runs at once, e.g. a smaller sweep.chunk_size)")
