"""``simulate`` and ``simulate_many``: pack scenarios into arrays, run the compiled engine
once for the whole batch, unpack into :class:`~encircle.run.result.Result` objects.

Runs are independent inside the engine, so a batched run equals the same runs done one at
a time, bit for bit.
"""

from __future__ import annotations

import contextlib
import math
import os
from collections.abc import Callable, Iterable
from typing import TYPE_CHECKING, Sequence

import numpy as np
from numpy.typing import ArrayLike

from encircle.engine import fingerprint
from encircle.engine import swarm
from encircle.engine.batch import run_method
from encircle.engine import layout as L
from encircle.model.integrator import PATHS, make_method, sample_times
from encircle.errors import ValidationError, check_choice, check_real
from encircle.model.limits import (MAX_OUTPUT_BYTES, MAX_RING_MESSAGES, MAX_T_END,
                                   MAX_TABLE_BYTES, MAX_TABLE_ROWS, check_batch_bytes,
                                   check_count, check_run, check_tables)
from encircle.io.scenario_file import RunSpec, load_scenario
from encircle.run.result import Result
from encircle.model.scenario import Scenario
from encircle.model.registry import pack_engine_params
from encircle.model.orbit import orbit_plan, warn_infeasible
from encircle.model.targets import tabulate

if TYPE_CHECKING:  # annotations only
    from encircle.model.observers import Observer

__all__ = ["simulate", "simulate_many", "simulate_file", "simulate_batch", "DEFAULT_METHOD",
           "PATHS", "sample_times", "evaluate_rhs"]

#: the default integrator (the faster of the two at the accuracy of the paper's runs)
DEFAULT_METHOD = "adaptive"


def simulate(scenario: Scenario, t_end: float = 150.0, method: str | object = DEFAULT_METHOD,
             dt: float | None = None, rtol: float | None = None,
             atol: float | tuple[float, float, float] | None = None,
             t_sample: float | ArrayLike | None = None, observer: str | Observer | None = None,
             parallel: bool = True, lambda2_every: int = 1, path: str = "auto",
             progress: Callable[[float], None] | None = None) -> Result:
    """Simulate one scenario's closed loop.

    Parameters
    ----------
    scenario : Scenario
    t_end : float
        Horizon in seconds, ``> 0``.
    method : {"adaptive", "rk4"} or an integrator object
        ``"adaptive"``: an explicit 5(4) pair with dense output, Tsitouras's (default,
        ``rtol = atol = 1e-9``; Dormand-Prince's with ``Adaptive(pair="dopri5")``);
        ``"rk4"``: fixed step ``dt`` (default 0.01 s).
    dt, rtol, atol : float, optional
        Step (rk4) or tolerances (adaptive).
    t_sample : float or array, optional
        Output spacing in seconds or explicit output times; default every 0.1 s.
    observer : "fractional", "linear", Observer or None, optional
        Speed observer to run alongside, overriding ``scenario.observer``.
    lambda2_every : int, optional
        For large swarms (more than ``engine.swarm.DENSE_MAX_N`` UAVs), compute ``lambda_2``
        at every this many samples (held in between; the last sample always); smaller
        swarms compute it at every sample in the loop.
    path : {"auto", "dense", "sparse"}, optional
        The engine's path (:mod:`encircle.engine.swarm`): ``"auto"`` (default) takes the
        dense all-pairs law up to ``DENSE_MAX_N`` UAVs and the large-swarm neighbour lists
        beyond; ``"dense"`` or ``"sparse"`` forces one at any n. Both give the same run, to
        the tolerance of the large-swarm path's exact solve (``controller.solve_tol``), under
        every real condition: for checking one path against the other and for benchmarks.
    progress : callable, optional
        Called as ``progress(t)`` with the simulated time reached (the last output sample
        written, in seconds), about twice a second while the run computes and once with
        ``t_end`` at its end, from the calling thread (the compiled loop then runs in a
        thread of its own): for a progress bar of a long run (``encircle run`` draws one).
        It changes nothing in the run.

    Returns
    -------
    Result

    Warns
    -----
    ConnectivityWarning
        When UAVs start with no path to the target, naming how many.
    """
    res = simulate_batch([scenario], t_end, method, dt, rtol, atol, t_sample, observer,
                         parallel, lambda2_every, path=path, progress=progress)[0]
    cut = sum(1 for e in res.events if e["event"] == "lost" and e["time"] == res.t[0])
    if cut:
        import warnings

        from encircle.errors import ConnectivityWarning

        warnings.warn(ConnectivityWarning(
            f"{cut} of {res.n} UAVs start with no path to the target (graph.R = "
            f"{res.params.get('R', float('nan')):g} m): they follow their own group until a "
            "link to the target's group forms (Result.reachability() gives the count over "
            "time)"), stacklevel=2)
    return res


def simulate_many(scenarios: Sequence[Scenario], t_end: float = 150.0,
                  method: str | object = DEFAULT_METHOD, dt: float | None = None,
                  rtol: float | None = None,
                  atol: float | tuple[float, float, float] | None = None,
                  t_sample: float | ArrayLike | None = None,
                  observer: str | Observer | None = None, parallel: bool = True,
                  lambda2_every: int = 1, path: str = "auto") -> list[Result]:
    """Simulate many scenarios in one batched, compiled pass (parallel over runs).

    Scenarios may differ in everything, including the number of UAVs (runs are grouped by
    n). Arguments as in :func:`simulate`; returns one Result per scenario, in order.
    """
    return simulate_batch(scenarios, t_end, method, dt, rtol, atol, t_sample, observer,
                          parallel, lambda2_every, path=path)


def simulate_file(file: str | os.PathLike | RunSpec, overrides: Iterable[str] = (),
                  parallel: bool = True,
                  progress: Callable[[float], None] | None = None) -> Result:
    """Run a scenario file: :func:`simulate` with the file's horizon and integrator.

    Parameters
    ----------
    file : str, PathLike or RunSpec
        A scenario file's path (read by :func:`encircle.load_scenario` with ``overrides``,
        ``"key=value"`` strings as ``--set`` takes them), or a file already read (a
        :class:`~encircle.io.scenario_file.RunSpec`; ``overrides`` must then be empty).
    parallel, progress
        As :func:`simulate`'s.
    """
    if isinstance(file, (str, os.PathLike)):
        spec = load_scenario(file, overrides)
    else:
        spec = file
        if not isinstance(spec, RunSpec):
            raise ValidationError("file", type(spec).__name__, "a scenario file's path or the "
                                  "RunSpec encircle.load_scenario returns")
        extra = list(overrides)  # read once: it may be an iterator
        if extra:
            raise ValidationError("overrides", extra, "empty when file is a RunSpec "
                                  "(give the path, or load_scenario(path, overrides))")
    return simulate(spec.scenario, parallel=parallel, progress=progress,
                    **spec.simulate_kwargs())


def simulate_batch(scenarios, t_end, method, dt, rtol, atol, t_sample, observer, parallel,
                   lambda2_every, assemble=None, path="auto", progress=None):
    """:func:`simulate_many` with every argument given in order, and one more.

    Parameters
    ----------
    scenarios, t_end, method, dt, rtol, atol, t_sample, observer, parallel, lambda2_every
        As in :func:`simulate_many` (no defaults).
    assemble : callable, optional
        Replaces :meth:`Result.from_engine` (same arguments, the engine's arrays of one run
        as views into the batch's); what it returns is returned instead of each Result (the
        metrics-only path of :mod:`encircle.run.batch_metrics`).
    path : {"auto", "dense", "sparse"}
        As in :func:`simulate`.
    progress : callable, optional
        As in :func:`simulate`, with the least time reached over the runs of the batch.

    Returns
    -------
    list
        One Result (or what ``assemble`` returns) per scenario, in order.
    """
    if isinstance(scenarios, Scenario) or not isinstance(scenarios, Iterable):
        raise ValidationError("scenarios", scenarios, "a sequence of Scenario (one scenario: "
                                                      "simulate)")
    scenarios = list(scenarios)
    for k, s in enumerate(scenarios):
        if not isinstance(s, Scenario):
            raise ValidationError(f"scenarios[{k}]", s, "a Scenario")
    t_end = check_real("t_end", t_end, gt=0)
    meth = make_method(method, dt, rtol, atol)
    from encircle.errors import check_int

    every = check_int("lambda2_every", lambda2_every, ge=1)
    path = check_choice("path", path, PATHS)
    ts = sample_times(t_end, t_sample)
    if observer is not None:
        # an observer alongside leaves the run as it is: the scenario keeps its name
        scenarios = [s.replace(observer=observer, name=s.name) for s in scenarios]
    checked: set = set()
    for s in scenarios:  # every size and grid the run implies, before anything is allocated
        check_run(s, t_end, meth, ts, checked)
    scenarios = _orbits(scenarios, t_end, path)
    results: list[Result | None] = [None] * len(scenarios)
    by_n: dict[tuple, list[int]] = {}  # one compiled pass per (n, law)
    for k, s in enumerate(scenarios):
        by_n.setdefault((s.n, type(s.controller)), []).append(k)
    for (n, _), idx in by_n.items():
        for part in _table_parts([scenarios[k] for k in idx], n, t_end, meth.table_step(),
                                 ts.shape[0]):
            group = [scenarios[idx[k]] for k in part]
            for k, res in zip(part, _run_group(group, n, t_end, meth, ts, parallel, every,
                                               assemble, path, progress)):
                results[idx[k]] = res
    return results


def _orbits(scenarios: list[Scenario], t_end: float, path: str) -> list[Scenario]:
    """The scenarios with each ``formation.orbit_rate = "auto"`` chosen for the horizon
    (:func:`~encircle.model.orbit.orbit_plan`), after warning once per distinct formation,
    target and UAV model when the slots, fixed or rotating, are beyond what the UAVs fly
    (:func:`~encircle.model.orbit.warn_infeasible`)."""
    out, seen = [], {}
    for s in scenarios:
        f = s.formation
        key = (id(f), id(s.target), id(s.uav))
        if key not in seen:
            rate = f.rate if not (f.orbit_rate == "auto" and not f.chosen) else \
                orbit_plan(f, s.target, s.uav, t_end).rate
            if rate != 0.0 and s.faults:
                raise ValidationError("formation.orbit_rate", f.orbit_rate,
                                      "0 when the scenario has faults (a rotating formation "
                                      "with faults and reslots is not supported yet)")
            if rate != 0.0 and s.conditioned and (path == "sparse" or (
                    path == "auto" and swarm.use_sparse(s.n))):
                raise ValidationError("formation.orbit_rate", f.orbit_rate,
                                      "0 on the large-swarm path under real conditions "
                                      "(comm, faults, controller.speed_source = "
                                      "\"observer\" or \"gps\", noise.feedback = "
                                      "\"measured\"): not supported yet; use path = "
                                      "\"dense\", or an ideal run")
            warn_infeasible(f, s.target, s.uav, t_end, rate)
            seen[key] = rate
        rate = seen[key]
        if f.orbit_rate == "auto" and not f.chosen:
            s = s.replace(formation=f.resolved(rate), name=s.name)
        out.append(s)
    return out


def _table_parts(group: list[Scenario], n: int, t_end: float, tab_h: float,
                 times: int = 0) -> list[list[int]]:
    """The runs of one group in consecutive parts whose shared tables and message rings fit
    in :data:`~encircle.model.limits.MAX_TABLE_BYTES` and whose outputs (``times`` output
    times) in :data:`~encircle.model.limits.MAX_OUTPUT_BYTES` (runs are independent: a
    part's results are those of the whole batch, bit for bit). One run's are bounded by
    :func:`~encircle.model.limits.check_run`, but a batch of many runs (a sweep's chunk),
    each with its own gusts, noise or target (a sweep over their seeds), multiplies them."""
    per_run = float(times) * n * 8 * 8  # outputs: 6 states and 2 inputs per UAV and time
    parts: list[list[int]] = [[]]
    tables = _Tables(n, t_end, tab_h)
    for r, s in enumerate(group):
        fits = (tables.bytes_with(s) <= MAX_TABLE_BYTES
                and (len(parts[-1]) + 1) * per_run <= MAX_OUTPUT_BYTES)
        if parts[-1] and not fits:  # r starts a new part
            parts.append([])
            tables = _Tables(n, t_end, tab_h)
        tables.add(s)
        parts[-1].append(r)
    return parts


class _Tables:
    """The bytes of the tables and rings :func:`_run_group` allocates for some runs of ``n``
    UAVs: one target table per distinct target, one gust and noise table per distinct wind
    and noise (padded to the longest, plus row 0 of none), one message ring per run (as
    long as the longest)."""

    def __init__(self, n: int, t_end: float, tab_h: float):
        self.n, self.t_end = n, t_end
        self.target_bytes = (t_end / tab_h + 3) * 6 * 8  # rows of px, py, vx, vy, ax, ay
        self.runs = 0
        self.targets: set = set()
        self.winds: set = set()
        self.noises: set = set()
        self.gust_rows = self.noise_rows = 1.0
        self.ring_slots = 0.0

    @staticmethod
    def _key(x):
        try:  # as _run_group shares them: equal frozen components count once
            return hash(x), x
        except TypeError:
            return id(x), None

    def _of(self, s: Scenario) -> tuple:
        """What run ``s`` adds: (target key, wind or None, its rows, noise or None, its rows,
        ring slots: 0 without messages, as no ring is allocated)."""
        w, nz = s.wind, s.noise
        noisy = s.observer is not None and nz.active
        return (self._key(s.target),
                w if w.active else None, self.t_end / w.gust_period + 3 if w.gust_std > 0 else 1.0,
                nz if noisy else None, self.t_end / nz.period + 3 if noisy else 1.0,
                s.comm.ring_slots(self.t_end) if s.comm.active else 0.0)

    def bytes_with(self, s: Scenario) -> float:
        """The bytes with run ``s`` added (a float: nothing is allocated)."""
        tk, w, kw, nz, kn, m = self._of(s)
        targets = len(self.targets) + (tk not in self.targets)
        winds = len(self.winds) + (w is not None and w not in self.winds) + 1
        noises = len(self.noises) + (nz is not None and nz not in self.noises) + 1
        return (targets * self.target_bytes + winds * max(kw, self.gust_rows) * 2 * 8
                + noises * max(kn, self.noise_rows) * self.n * 3 * 8
                + (self.runs + 1) * max(m, self.ring_slots) * self.n * 10 * 8)

    def add(self, s: Scenario) -> None:
        tk, w, kw, nz, kn, m = self._of(s)
        self.runs += 1
        self.targets.add(tk)
        if w is not None:
            self.winds.add(w)
        if nz is not None:
            self.noises.add(nz)
        self.gust_rows = max(self.gust_rows, kw)
        self.noise_rows = max(self.noise_rows, kn)
        self.ring_slots = max(self.ring_slots, m)


def _pack_params(s: Scenario, tab_h: float) -> np.ndarray:
    """The engine's parameter vector of one run (slots from the parameter schema)."""
    return pack_engine_params(s, L.SLOTS, tab_h)


def _pack_group(group: list[Scenario], n: int, tab_h: float) -> np.ndarray:
    """The parameter vectors of a group's runs, ``(R, P)``. Where one run gives its limits
    per UAV, every run carries the per-UAV table (the uniform ones their own limits in each
    row: the same numbers, so the same run, bit for bit) and the rows have one length."""
    rows = [_pack_params(s, tab_h) for s in group]
    if any(s.uav.mixed for s in group):
        for r, s in enumerate(group):
            if not s.uav.mixed:
                rows[r][L.FLEET] = float(n)
                rows[r] = np.concatenate([rows[r], s.uav.fleet_table(n).ravel()])
    return np.stack(rows)


def _initial_state(s: Scenario) -> np.ndarray:
    y = np.zeros((s.n, L.NSTATE))
    y[:, :4] = s.initial
    x, yy, phi = s.initial[:, 0], s.initial[:, 1], s.initial[:, 3]
    if s.noise.active:  # the observer starts from its first (noisy) measurement
        z0 = s.noise.table(s.n, s.noise.period)[0]
        x, yy, phi = x + z0[:, 0], yy + z0[:, 1], phi + z0[:, 2]
    y[:, L.ZH] = x * np.cos(phi) + yy * np.sin(phi)
    y[:, L.VH] = s.initial_speed_estimates
    return y


def _list_capacity(y0, par) -> int:
    """Neighbour slots per UAV for the large-swarm path: 1.5x the most crowded UAV of any
    run's start (lists that overflow later are grown and the batch rerun)."""
    from encircle.engine.neighbours import build_lists

    most = 1
    for r in range(y0.shape[0]):
        R = par[r, L.RANGE]
        cnt = np.zeros(y0.shape[1], dtype=np.int64)
        most = max(most, int(build_lists(np.ascontiguousarray(y0[r, :, :2]),
                                         R * (1 + swarm.SKIN_FRACTION),
                                         np.zeros((y0.shape[1], 1), dtype=np.int32), cnt)))
    return int(1.5 * most) + 8


def _sparse_lambda2(group, ts, out_y, out_lam, every: int):
    """``lambda_2`` of large-swarm runs from their samples by a sparse eigensolver, every
    ``every`` samples (held in between; the first and last always): of the UAVs still flying
    and the target (a UAV leaves at its drop, ``t >= t_drop``, as the dense path's
    :func:`~encircle.engine.conditions.lambda2_flying`; 0 once none is left)."""
    from encircle.engine.connectivity import lambda2_positions

    T = ts.shape[0]
    idx = sorted(set(range(0, T, max(1, every))) | {T - 1})
    for r, s in enumerate(group):
        p_t = s.target.sample(ts[idx])[0]
        drops = [(f.uav - 1, f.t) for f in s.faults.faults if f.kind == "drop"]
        vals = []
        for k, i in enumerate(idx):
            alive = np.ones(out_y.shape[2], dtype=bool)
            for j, t0 in drops:
                if ts[i] >= t0:
                    alive[j] = False
            if not alive.any():
                vals.append(0.0)
                continue
            pos = np.vstack([out_y[r, i, alive, :2], p_t[k][None]])
            if not np.all(np.isfinite(pos)):
                vals.append(np.nan)
                continue
            vals.append(lambda2_positions(pos, s.graph.R, s.graph.sigma)[0])
        held = np.searchsorted(np.asarray(idx), np.arange(T), side="right") - 1
        out_lam[r] = np.asarray(vals)[held]


def _conditions_env(group: list[Scenario], n: int, t_end: float, cap: int | None = None) -> tuple:
    """The batch's real-conditions tables and state (:func:`.engine.conditions.env_of`):
    shared wind tables (row 0: no wind) and per-run fault tables and slot moves, link masks,
    message rings and views, comm counters, perceived-state work and the large-swarm path's
    reverse list slots and scratch (sized to nothing when unused). ``cap``: the large-swarm
    path's neighbour slots per UAV (None: the dense path). There a UAV's inbox holds one
    message per list slot, ``(n, cap)``, not ``(n, n)``, and its ring keeps up to
    :data:`~encircle.engine.swarm_conditions.INBOX_HISTORY` broadcasts more
    (:mod:`encircle.engine.swarm_conditions`)."""
    from encircle.engine.swarm_conditions import INBOX_HISTORY
    from encircle.model.comm import ring_size
    from encircle.model.faults import FT_COLUMNS, FT_T, fault_table, slot_moves

    R = len(group)
    if not any(s.wind.active or s.conditioned for s in group):
        return ()  # the ideal batch: compiled without the real conditions' code
    tabs, widx, seen = [np.zeros((1, 2))], np.zeros(R, dtype=np.int64), {}
    for r, s in enumerate(group):
        if s.wind.active:
            if s.wind not in seen:
                seen[s.wind] = len(tabs)
                tabs.append(s.wind.table(t_end))
            widx[r] = seen[s.wind]
    K = max(a.shape[0] for a in tabs)
    wind = np.zeros((len(tabs), K, 2))
    for k, a in enumerate(tabs):
        wind[k, :a.shape[0]] = a
        wind[k, a.shape[0]:] = a[-1]  # a constant wind stays constant (one row: constant)
    F = max(len(s.faults.faults) for s in group)
    ft = np.zeros((R, F, FT_COLUMNS))
    ft[:, :, FT_T] = np.inf  # padding rows never strike
    moves = []
    for r, s in enumerate(group):
        if s.faults:  # the slot moves of its drops, rows FT_MV0:FT_MV1 of its faults
            steps = s.faults.reslot_steps(s.formation.offsets)
            ft[r, :len(s.faults.faults)] = fault_table(s.faults, s.formation.offsets, steps)
            moves.append(slot_moves(s.faults, s.formation.offsets, steps))
    mv = np.zeros((R, max([m.shape[0] for m in moves], default=0), 3))
    k = 0
    for r, s in enumerate(group):
        if s.faults:
            mv[r, :moves[k].shape[0]] = moves[k]
            k += 1
    lk = np.ones((R, 3, n + 1))  # send, hear, own filter acts (engine.conditions)
    comm = any(s.comm.active for s in group)
    M = max(ring_size(s.comm, t_end) for s in group)  # bounded by check_run
    Ms = M
    if cap is not None and comm:  # the history a UAV entering a list reads its message from
        every = max(math.floor(t_end / s.comm.period + 1e-9) + 2 for s in group
                    if s.comm.active)
        Ms = max(M, min(M + INBOX_HISTORY, every, MAX_RING_MESSAGES // n))
    ring = np.zeros((R, Ms, n if comm else 0, 10))
    ring[..., 7] = -1.0  # no broadcast yet
    inbox = n if cap is None else cap  # messages a UAV holds: one per UAV, or per list slot
    view = np.zeros((R, n if comm else 0, inbox if comm else 0, 10))
    view[..., 6] = -np.inf  # no message yet
    view[..., 7] = -1.0
    cint = np.zeros((R, 4), dtype=np.int64)
    cint[:, 2] = M  # the reads' window: the dense ring's
    pv = np.zeros((R, n, 8))
    lists = cap is not None and any(s.conditioned for s in group)
    rev = np.zeros((R, n if lists else 0, cap if lists else 0), dtype=np.int32)
    iscr = np.zeros((R, 2, n + 1), dtype=np.int64)
    return (wind, widx, ft, mv, lk, ring, view, cint, pv, rev, iscr)


#: where the batch's comm counters are in :func:`_conditions_env`'s tuple
_ENV_CINT = 7


def _run_group(group: list[Scenario], n: int, t_end: float, meth, ts: np.ndarray, parallel,
               lambda2_every: int = 1, assemble=None, path: str = "auto", progress=None):
    R = len(group)
    tab_h = meth.table_step()
    # shared tables: one per distinct target (equal frozen targets count as one) and noise
    tables, tidx = [], np.zeros(R, dtype=np.int64)
    seen: dict = {}
    for r, s in enumerate(group):
        try:  # equal targets (frozen dataclasses) share one table
            key = hash(s.target), s.target
        except TypeError:
            key = id(s.target), None
        if key not in seen:
            seen[key] = len(tables)
            tables.append(tabulate(s.target, t_end, tab_h))
        tidx[r] = seen[key]
    ttab = np.stack(tables)
    # the extended table (n + 1 rows of 4 columns) only when a run's law uses measurements
    # (encircle.model.sensing): every other batch's table is as it was
    ext = any(s.measured_table for s in group)
    rows, cols = (n + 1, 4) if ext else (n, 3)
    noises, nidx = [np.zeros((1, rows, cols))], np.zeros(R, dtype=np.int64)
    nseen: dict = {}
    for r, s in enumerate(group):
        meas = s.measured_table
        if (s.observer is not None and s.noise.active) or meas:
            key = (s.noise, meas)
            if key not in nseen:
                nseen[key] = len(noises)
                noises.append(s.noise.table(n, t_end, measured=meas))
            nidx[r] = nseen[key]
    Kn = max(a.shape[0] for a in noises)
    noise = np.zeros((len(noises), Kn, rows, cols))
    for k, a in enumerate(noises):
        noise[k, :a.shape[0], :a.shape[1], :a.shape[2]] = a
    y0 = np.stack([_initial_state(s) for s in group])
    par = _pack_group(group, n, tab_h)
    lp = np.stack([s.controller.pack() for s in group])
    T = ts.shape[0]
    check_batch_bytes(R, T, n)
    out_y = np.zeros((R, T, n, L.NSTATE))
    out_u = np.zeros((R, T, n, 2))
    out_lam = np.zeros((R, T))
    events = np.zeros((R, L.MAX_EVENTS, 3))
    n_events = np.zeros(R, dtype=np.int64)
    stats = np.zeros((R, L.NSTAT), dtype=np.int64)
    out = (out_y, out_u, out_lam, events, n_events, stats)
    failed = None
    sparse = path == "sparse" or (path == "auto" and swarm.use_sparse(n))
    kind = swarm.kind_marker(n, _list_capacity(y0, par) if sparse else 0, sparse)

    def fresh_model():
        # the offsets and the conditions' state change as the run goes (faults strike, slots
        # move, messages arrive): each pass of the batch starts from new ones
        off = np.stack([s.formation.offsets for s in group])
        env = _conditions_env(group, n, t_end, kind.shape[0] if sparse else None)
        return (par, lp, off, ttab, tidx, noise, nidx, env)

    model = fresh_model()
    settings = dict(meth.settings(), engine=fingerprint())
    if sparse:
        settings["path"] = "sparse"
    assemble = assemble or Result.from_engine
    results = [None] * R
    wind_speed: dict = {}  # the largest wind speed of each distinct active wind

    def build(r):
        s = group[r]
        info = dict(settings)
        if s.controller.neighbour_accel in ("rounds", "chebyshev"):
            # law evaluations whose residual after the rounds exceeded rounds_tol (against
            # a demand of at least rounds_floor)
            info.update(rounds_tol=s.controller.rounds_tol,
                        rounds_floor=s.controller.rounds_floor,
                        rounds_short=int(stats[r, L.ST_SHORT]))
        if sparse:
            info.update(solve_tol=s.controller.solve_tol, cg_products=int(stats[r, L.ST_CG]),
                        list_rebuilds=int(stats[r, L.ST_REBUILDS]),
                        coarse_fallbacks=int(stats[r, L.ST_COARSE]))
            if s.comm.active:  # links whose message was older than the ring (swarm_conditions)
                info["inbox_misses"] = int(model[7][_ENV_CINT][r, 3])
        # the wind adds to the ground speed (eqn:model plus wind); once per distinct wind,
        # as its table is drawn (up to MAX_TABLE_ROWS rows)
        if s.wind.active and s.wind not in wind_speed:
            wind_speed[s.wind] = s.wind.max_speed(t_end)
        v_ground = s.uav.envelope("v_max") + wind_speed.get(s.wind, 0.0)  # the fastest UAV
        diverged_at, jump = _check_outputs(out_y[r], out_u[r], out_lam[r], ts, v_ground)
        info.update(steps=int(stats[r, L.ST_STEPS]), rejected=int(stats[r, L.ST_REJECTED]),
                    forced=int(stats[r, L.ST_FORCED]), rhs_evaluations=int(stats[r, L.ST_RHS]),
                    bound_events=int(stats[r, L.ST_BOUND]),
                    tail_steps=int(stats[r, L.ST_TAIL]),
                    limited=bool(stats[r, L.ST_LIMITED]) or jump is not None,
                    diverged=diverged_at is not None)
        if diverged_at is not None:
            info["diverged_at"] = diverged_at
        if failed is not None:
            info["engine_error"] = failed
        if jump is not None:
            info["impossible_motion_at"] = jump
        ne = int(min(n_events[r], L.MAX_EVENTS))
        ev = events[r, :ne]
        ev = ev[ev[:, 0] <= t_end * (1 + 1e-12)]  # none after the horizon
        info["events_truncated"] = bool(n_events[r] > L.MAX_EVENTS)
        with np.errstate(all="ignore") if diverged_at is not None else contextlib.nullcontext():
            # a diverged run's outputs hold NaN/inf: derived arrays are NaN too, silently
            results[r] = assemble(s, ts, out_y[r], out_u[r], out_lam[r], ev, info)

    def done(runs):
        # a chunk of the batch has finished (in the batch's worker thread, while the others
        # compute): its results are assembled now (dense path; the large-swarm path's
        # lambda_2 and list capacity are known only when the whole batch is)
        for r in runs:
            build(int(r))

    try:
        while True:
            engine_args = (meth, bool(parallel) and R > 1, y0, model,
                           group[0].controller.code(), t_end, ts, out)
            if progress is None:
                run_method(*engine_args, kind=kind, done=None if sparse else done)
            else:
                _watched(progress, ts, out_y, run_method, *engine_args, kind=kind,
                         done=None if sparse else done)
            need = int(stats[:, L.ST_OVERFLOW].max())
            if need <= kind.shape[0]:
                break
            # a neighbour list overflowed: rerun the batch with room for 1.5x the crowd
            kind = swarm.kind_marker(n, int(1.5 * need) + 1, sparse)
            model = fresh_model()
            stats[:] = 0
            n_events[:] = 0
    except ArithmeticError as e:  # the compiled loop stopped (e.g. a singular consensus solve)
        if R > 1:  # find the run(s) at fault: the others are computed alone, unchanged
            return [res for s in group
                    for res in _run_group([s], n, t_end, meth, ts, parallel, lambda2_every,
                                          assemble, path, progress)]
        failed = type(e).__name__
        for a in (out_y, out_u, out_lam):
            a[:] = np.nan
        n_events[:] = 0
        results[0] = None
    if sparse:
        settings["neighbour_capacity"] = int(kind.shape[0])
        _sparse_lambda2(group, ts, out_y, out_lam, lambda2_every)
        settings["lambda2_every"] = int(lambda2_every)
    for r in range(R):
        if results[r] is None:
            build(r)
    return results


#: seconds between two calls of a run's ``progress`` callback
PROGRESS_EVERY = 0.5


def _watched(progress, ts, out_y, engine, *args, **kwargs):
    """``engine(*args, **kwargs)`` in a thread of its own (the compiled loops release the
    GIL) while this thread reports the time reached to ``progress``: the last output sample
    written, seen as the first UAV's speed leaving the NaN it was set to (no sample of a
    finished run is NaN: :func:`_check_outputs` would call it diverged)."""
    import threading

    marks = out_y[:, :, 0, L.V]  # a view: the engine writes into it
    marks[:] = np.nan
    errors: list = []

    def work():
        try:
            engine(*args, **kwargs)
        except BaseException as e:  # re-raised in the caller's thread
            errors.append(e)

    worker = threading.Thread(target=work, name="encircle-run", daemon=True)
    worker.start()
    while True:
        worker.join(PROGRESS_EVERY)
        if not worker.is_alive():
            break
        written = ~np.isnan(marks)  # (R, T): the rows each run has written so far
        k = int(written.sum(axis=1).min())
        progress(float(ts[k - 1]) if k > 0 else float(ts[0]))
    if errors:
        raise errors[0]
    progress(float(ts[-1]))


#: slack of the speed-bound check on the sampled motion: a UAV may cover up to 10 % more
#: than ``v_max * dt`` between samples (integrators overshoot the bound inside a step: at
#: the paper's settings the excess is below 0.1 %, with rk4 at dt = 0.05 s about 2-7 %),
#: plus an absolute slack relative to the position scale (rounding)
_MOTION_RTOL, _MOTION_ATOL = 0.1, 1e-6


def _check_outputs(y, u, lam, ts, v_max):
    """Honesty checks of one run's sampled outputs, after the compiled loop.

    Returns ``(diverged_at, jump_at)``: the first output time with a non-finite state,
    input or ``lambda_2`` (None: all finite), and the first output interval over which a
    UAV moved farther than ``v_max`` allows (``eqn:model``: ``|p'| = v <= v_max``), beyond a
    small slack (None: none).
    """
    if not (np.isfinite(y).all() and np.isfinite(u).all() and np.isfinite(lam).all()):
        finite = (np.isfinite(y).all(axis=(1, 2)) & np.isfinite(u).all(axis=(1, 2))
                  & np.isfinite(lam))
        return float(ts[int(np.argmin(finite))]), None
    if ts.shape[0] < 2:
        return None, None
    x, yy = y[:, :, 0], y[:, :, 1]
    with np.errstate(over="ignore", invalid="ignore"):  # huge finite positions: inf steps
        dx, dy = np.diff(x, axis=0), np.diff(yy, axis=0)
        step2 = dx * dx + dy * dy  # (T-1, n), squared distance between samples
        scale = 1.0 + max(np.abs(x).max(), np.abs(yy).max())
        allowed = v_max * np.diff(ts) * (1.0 + _MOTION_RTOL) + _MOTION_ATOL * scale
        ok = step2 <= (allowed * allowed)[:, None]
        if ok.all():
            return None, None
    return None, float(ts[int(np.argmin(ok.all(axis=1)))])


def evaluate_rhs(scenario: Scenario, t: float, states, tab_h: float = 0.01, path: str = "auto"):
    """Evaluate the compiled closed-loop right-hand side once, for checking it.

    Parameters
    ----------
    scenario : Scenario
    t : float
        Time in seconds (the target's state is taken at ``t``).
    states : array (n, 4) or (n, 6)
        ``[x, y, v, phi]`` (and observer states ``zh, vh``) of each UAV.
    tab_h : float
        Spacing of the target's table.
        (A law that uses measurements, ``noise.feedback = "measured"`` or
        ``controller.speed_source = "gps"``, reads the scenario's noise table at ``t``.)
    path : {"auto", "dense", "sparse"}
        The engine's dense all-pairs law or its large-swarm neighbour-list law
        (:mod:`encircle.engine.swarm`); "auto" as a run would choose.

    Returns
    -------
    derivatives : array (n, 6)
    inputs : array (n, 2)
        Applied ``[v', phi']``.
    """
    from encircle.engine.swarm import evaluate, new_work

    check_choice("path", path, PATHS)
    if not isinstance(scenario, Scenario):
        raise ValidationError("scenario", scenario, "a Scenario")
    t = check_real("t", t, ge=0, le=MAX_T_END)
    tab_h = check_real("tab_h", tab_h, gt=0)
    # the tables below cover [0, t + 1]: bounded before they are allocated, as a run's are
    check_count("tab_h", tab_h, (t + 2 * tab_h) / tab_h + 2, MAX_TABLE_ROWS,
                "target-table rows ((t + 2 tab_h) / tab_h)", "raise tab_h or lower t")
    check_tables(scenario, t + 1.0)
    n = scenario.n
    y = np.zeros((n, L.NSTATE))
    st = np.asarray(states, dtype=float)
    y[:, : st.shape[1]] = st
    par = _pack_params(scenario, tab_h)
    if path == "auto":
        path = "sparse" if swarm.use_sparse(n) else "dense"
    kind = np.zeros(1) if path == "dense" else np.zeros((_list_capacity(y[None], par[None]), 1))
    env = _conditions_env([scenario], n, t + 1.0, None if path == "dense" else kind.shape[0])
    if env:  # run 0's tables and state (engine.conditions.env_of)
        env = (env[0][env[1][0]],) + tuple(a[0] for a in env[2:])
    # the noise reaches the law only when it uses measurements (noise.feedback = "measured"
    # or a GPS speed: its table over [0, t + 1]); the observer's noise is not evaluated here
    noise = (scenario.noise.table(n, t + 1.0, measured=True) if scenario.measured_table
             else np.zeros((1, n, 3)))
    model = (par, scenario.controller.pack(), np.ascontiguousarray(scenario.formation.offsets),
             tabulate(scenario.target, t + 2 * tab_h, tab_h), noise, env)
    work = new_work(n, kind)
    dy = np.zeros_like(y)
    evaluate(t, y, model, work, scenario.controller.code(), dy)
    return dy, work[0].copy()
