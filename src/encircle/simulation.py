"""``simulate`` and ``simulate_many``: pack scenarios into arrays, run the compiled engine
once for the whole batch, unpack into :class:`~encircle.result.Result` objects.

Runs are independent inside the engine, so a batched run equals the same runs done one at
a time, bit for bit.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Sequence

import numpy as np
from numpy.typing import ArrayLike

from .engine import fingerprint
from .engine import layout as L
from .engine.methods import make_method
from .errors import ValidationError, check_array, check_real
from .result import Result
from .scenario import Scenario
from .schema import pack_engine_params
from .targets import tabulate

if TYPE_CHECKING:  # annotations only
    from .observers import Observer

__all__ = ["simulate", "simulate_many", "DEFAULT_METHOD", "sample_times", "evaluate_rhs"]

#: the default integrator (the faster of the two at the accuracy of the paper's runs)
DEFAULT_METHOD = "adaptive"


def sample_times(t_end: float, t_sample: float | ArrayLike | None = None) -> np.ndarray:
    """The output grid: ``t_sample`` as a spacing (float) or explicit times, default 0.1 s."""
    if t_sample is None:
        t_sample = 0.1
    if np.ndim(t_sample) == 0:
        h = check_real("t_sample", t_sample, gt=0)
        k = int(math.floor(t_end / h + 1e-9))
        ts = np.arange(k + 1) * h
        if t_end - ts[-1] > 1e-9 * max(1.0, t_end):
            ts = np.append(ts, t_end)
        return ts
    ts = check_array("t_sample", t_sample, (None,))
    if ts.size == 0 or np.any(np.diff(ts) <= 0) or ts[0] < 0 or ts[-1] > t_end * (1 + 1e-12):
        raise ValidationError("t_sample", ts, f"increasing times within [0, t_end = {t_end:g}]")
    return ts


def simulate(scenario: Scenario, t_end: float = 150.0, method: str | object = DEFAULT_METHOD,
             dt: float | None = None, rtol: float | None = None,
             atol: float | tuple[float, float, float] | None = None,
             t_sample: float | ArrayLike | None = None, observer: str | Observer | None = None,
             parallel: bool = True) -> Result:
    """Simulate one scenario's closed loop.

    Parameters
    ----------
    scenario : Scenario
    t_end : float
        Horizon in seconds, ``> 0``.
    method : {"adaptive", "rk4"} or an integrator object
        ``"adaptive"``: Dormand-Prince 5(4) with dense output (default, ``rtol = atol =
        1e-9``); ``"rk4"``: fixed step ``dt`` (default 0.01 s).
    dt, rtol, atol : float, optional
        Step (rk4) or tolerances (adaptive).
    t_sample : float or array, optional
        Output spacing in seconds or explicit output times; default every 0.1 s.
    observer : "fractional", "linear", Observer or None, optional
        Speed observer to run alongside, overriding ``scenario.observer``.

    Returns
    -------
    Result
    """
    return simulate_many([scenario], t_end=t_end, method=method, dt=dt, rtol=rtol, atol=atol,
                         t_sample=t_sample, observer=observer, parallel=parallel)[0]


def simulate_many(scenarios: Sequence[Scenario], t_end: float = 150.0,
                  method: str | object = DEFAULT_METHOD, dt: float | None = None,
                  rtol: float | None = None,
                  atol: float | tuple[float, float, float] | None = None,
                  t_sample: float | ArrayLike | None = None,
                  observer: str | Observer | None = None, parallel: bool = True) -> list[Result]:
    """Simulate many scenarios in one batched, compiled pass (parallel over runs).

    Scenarios may differ in everything, including the number of UAVs (runs are grouped by
    n). Arguments as in :func:`simulate`; returns one Result per scenario, in order.
    """
    scenarios = list(scenarios)
    for k, s in enumerate(scenarios):
        if not isinstance(s, Scenario):
            raise ValidationError(f"scenarios[{k}]", s, "a Scenario")
    t_end = check_real("t_end", t_end, gt=0)
    meth = make_method(method, dt, rtol, atol)
    ts = sample_times(t_end, t_sample)
    if observer is not None:
        scenarios = [s.replace(observer=observer) for s in scenarios]
    for s in scenarios:
        meth.check_sample_period(s.controller.sample_period)
    results: list[Result | None] = [None] * len(scenarios)
    by_n: dict[tuple, list[int]] = {}  # one compiled pass per (n, law)
    for k, s in enumerate(scenarios):
        by_n.setdefault((s.n, type(s.controller)), []).append(k)
    for (n, _), idx in by_n.items():
        group = [scenarios[k] for k in idx]
        for k, res in zip(idx, _run_group(group, n, t_end, meth, ts, parallel)):
            results[k] = res
    return results


def _pack_params(s: Scenario, tab_h: float) -> np.ndarray:
    """The engine's parameter vector of one run (slots from the parameter schema)."""
    return pack_engine_params(s, L.SLOTS, tab_h)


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


def _run_group(group: list[Scenario], n: int, t_end: float, meth, ts: np.ndarray, parallel):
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
    noises, nidx = [np.zeros((1, n, 3))], np.zeros(R, dtype=np.int64)
    nseen: dict = {}
    for r, s in enumerate(group):
        if s.observer is not None and s.noise.active:
            if s.noise not in nseen:
                nseen[s.noise] = len(noises)
                noises.append(s.noise.table(n, t_end))
            nidx[r] = nseen[s.noise]
    Kn = max(a.shape[0] for a in noises)
    noise = np.zeros((len(noises), Kn, n, 3))
    for k, a in enumerate(noises):
        noise[k, :a.shape[0]] = a
    y0 = np.stack([_initial_state(s) for s in group])
    par = np.stack([_pack_params(s, tab_h) for s in group])
    lp = np.stack([s.controller.pack() for s in group])
    off = np.stack([s.formation.offsets for s in group])
    T = ts.shape[0]
    out_y = np.zeros((R, T, n, L.NSTATE))
    out_u = np.zeros((R, T, n, 2))
    out_lam = np.zeros((R, T))
    events = np.zeros((R, L.MAX_EVENTS, 3))
    n_events = np.zeros(R, dtype=np.int64)
    stats = np.zeros((R, L.NSTAT), dtype=np.int64)
    model = (par, lp, off, ttab, tidx, noise, nidx)
    out = (out_y, out_u, out_lam, events, n_events, stats)
    meth.run(bool(parallel) and R > 1, y0, model, type(group[0].controller).pair, t_end, ts, out)
    settings = dict(meth.settings(), engine=fingerprint())
    out = []
    for r, s in enumerate(group):
        info = dict(settings)
        info.update(steps=int(stats[r, L.ST_STEPS]), rejected=int(stats[r, L.ST_REJECTED]),
                    forced=int(stats[r, L.ST_FORCED]), rhs_evaluations=int(stats[r, L.ST_RHS]),
                    limited=bool(stats[r, L.ST_LIMITED]))
        ne = int(min(n_events[r], L.MAX_EVENTS))
        info["events_truncated"] = bool(n_events[r] > L.MAX_EVENTS)
        out.append(Result.from_engine(s, ts, out_y[r], out_u[r], out_lam[r], events[r, :ne], info))
    return out




def evaluate_rhs(scenario: Scenario, t: float, states, tab_h: float = 0.01):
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

    Returns
    -------
    derivatives : array (n, 6)
    inputs : array (n, 2)
        Applied ``[v', phi']``.
    """
    from .engine.rhs import closed_loop, work_arrays

    n = scenario.n
    y = np.zeros((n, L.NSTATE))
    st = np.asarray(states, dtype=float)
    y[:, : st.shape[1]] = st
    model = (_pack_params(scenario, tab_h), scenario.controller.pack(),
             np.ascontiguousarray(scenario.formation.offsets),
             tabulate(scenario.target, t + 2 * tab_h, tab_h), np.zeros((1, n, 3)))
    work = work_arrays(n)
    dy = np.zeros_like(y)
    closed_loop(t, y, model, work, type(scenario.controller).pair, dy)
    return dy, work[0].copy()
