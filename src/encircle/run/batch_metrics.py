"""Figures of merit of a batch of runs straight from the engine's arrays, without Results.

A tune (and any caller that needs only :func:`encircle.measure.metrics.metrics` of many runs) does
not need a :class:`~encircle.run.result.Result` per run: :func:`simulate_metrics` runs
:func:`encircle.simulate_many`'s engine pass keeping of each run only an :class:`EngineRun`
(the engine's arrays, as views into the batch's, nothing copied or derived) and :func:`batch_metrics` computes
every metric of :data:`encircle.measure.metrics.METRICS` over the whole batch: up to 7 UAVs in one
compiled pass (:mod:`encircle.measure.metrics_kernel`, 3x faster than the whole-array numpy it
replaced on the Monte Carlo sweep's runs), beyond in whole-array numpy.

The values are those of ``metrics(Result.from_engine(...))``, bit for bit: every
elementwise formula is written in the same order, and every reduction runs as the per-run
code's (a sum over a run's samples is numpy's pairwise sum, which the kernel reproduces;
maxima and minima are exact in any order). ``tests/
test_batch_metrics.py`` checks equality with ``==`` against the per-run path on runs with
an observer, a safety radius, close approaches, disconnections and runs on the speed
bounds. A run that is not clean (diverged, an engine error, a non-finite target sample) is
handed to the per-run path itself, so its NaN rules stay in one place.

Real conditions change only what the engine records (states, inputs, ``lambda_2`` of the UAVs
still flying, the events of the survivors), which both paths read alike, and the formation
error, which both take from the same functions: a run with faults measures each UAV against
the slot it holds at that time (``formation.reslot``) and a dropped UAV not at all
(:func:`encircle.model.faults.formation_error`, then
:func:`encircle.measure.metrics.alive_error` and :func:`~encircle.measure.metrics.all_dropped`).
``tests/test_metrics_conditions.py`` checks both paths agree under every condition.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from encircle.errors import check_real
from encircle.model.orbit import slot_positions
from encircle.measure.metrics import (METRICS, OFFSET_METRICS, WINDOW, clamp_connectivity,
                                      effort_to_formation, held_slots, metrics, offset_metrics,
                                      unsolved)

__all__ = ["EngineRun", "batch_metrics", "simulate_metrics", "simulate_runs"]

#: from this many UAVs on, the safety metrics are taken run by run (memory: the batch's pair
#: distances are runs x samples x n(n-1)/2 numbers)
_PAIRS_PER_RUN_N = 16


@dataclass(frozen=True, eq=False)
class EngineRun:
    """One run as the engine left it (the arguments of :meth:`Result.from_engine`).

    Attributes
    ----------
    scenario : Scenario
    t : (T,) seconds
    states : (T, n, NSTATE) sampled states ``[x, y, v, phi, zh, vh]``
    inputs : (T, n, 2) applied ``[v', phi']``
    lambda2 : (T,)
    events : (k, 3) ``[time, uav (0-based), regained (1) | lost (0)]``
    info : dict, the integrator record (steps, flags)
    """

    scenario: object
    t: np.ndarray
    states: np.ndarray
    inputs: np.ndarray
    lambda2: np.ndarray
    events: np.ndarray
    info: dict

    @classmethod
    def from_engine(cls, scenario, t, states, inputs, lambda2, events, info) -> "EngineRun":
        """:meth:`Result.from_engine`'s signature (the ``assemble`` of simulate_many)."""
        return cls(scenario, t, states, inputs, lambda2, events, info)

    def result(self):
        """The full :class:`~encircle.run.result.Result` of this run."""
        from encircle.run.result import Result

        return Result.from_engine(self.scenario, self.t, self.states, self.inputs,
                                  self.lambda2, self.events, self.info)


def simulate_metrics(scenarios, threshold: float = 1.0, window: float = WINDOW, **kwargs):
    """``simulate_many(scenarios, **kwargs)`` and the metrics of each run, without Results.

    Returns
    -------
    metrics : dict
        ``{name: float64 (k,)}`` for every metric of :data:`~encircle.measure.metrics.METRICS`, runs
        in the order of ``scenarios``.
    runs : list of EngineRun
        Each run's engine record (``runs[i].info`` holds the integrator statistics).
    """
    runs = simulate_runs(scenarios, **kwargs)
    return batch_metrics(runs, threshold, window), runs


def simulate_runs(scenarios, t_end: float = 150.0, method="adaptive", dt=None, rtol=None,
                 atol=None, t_sample=None, observer=None, parallel: bool = True,
                 lambda2_every: int = 1, path: str = "auto") -> list:
    """:func:`encircle.simulate_many` (same arguments and defaults), returning EngineRun."""
    from encircle.run.simulation import simulate_batch

    return simulate_batch(scenarios, t_end, method, dt, rtol, atol, t_sample, observer,
                          parallel, lambda2_every, assemble=EngineRun.from_engine, path=path)


def batch_metrics(runs, threshold: float = 1.0, window: float = WINDOW) -> dict:
    """Every metric of each of ``runs`` (EngineRun): ``{name: float64 (k,)}``, in the order
    of :data:`~encircle.measure.metrics.METRICS`; equal to :func:`encircle.measure.metrics.metrics` of each
    run's Result (``window``, s: the final window of the offset metrics)."""
    threshold = check_real("threshold", threshold, gt=0)
    window = check_real("window", window, gt=0)
    runs = list(runs)
    out = {k: np.full(len(runs), np.nan) for k in METRICS}
    groups: dict = {}
    for i, r in enumerate(runs):  # one vectorised pass per (n, output grid)
        t = np.asarray(r.t, float)
        groups.setdefault((r.states.shape[1], t.shape[0], t.tobytes()), []).append(i)
    for idx in groups.values():
        vals = _group_metrics([runs[i] for i in idx], threshold, window)
        for k in METRICS:
            out[k][idx] = vals[k]
    return out


def _target_samples(runs, t):
    """Target position and velocity ``(R, T, 2)`` each; one sampling per distinct target."""
    R, T = len(runs), t.shape[0]
    P, VT = np.empty((R, T, 2)), np.empty((R, T, 2))
    seen: dict = {}
    for r, run in enumerate(runs):
        tgt = run.scenario.target
        try:
            key = hash(tgt), tgt
        except TypeError:
            key = id(tgt), None
        if key not in seen:
            p_t, v_t, _ = tgt.sample(t)
            seen[key] = (p_t, v_t)
        P[r], VT[r] = seen[key]
    return P, VT


def _trapz(y, t):
    f = np.trapezoid if hasattr(np, "trapezoid") else np.trapz
    return f(y, t, axis=-1)


def _convergence(t, e, threshold):
    """:func:`encircle.measure.metrics.convergence_time` of each row of ``e (R, T, n)``."""
    above = ~(np.max(e, axis=-1) < threshold)  # (R, T); NaN counts as above
    T = t.shape[0]
    any_above = above.any(axis=1)
    k = T - np.argmax(above[:, ::-1], axis=1)  # one past the last sample above
    val = np.where(k < T, t[np.minimum(k, T - 1)], np.nan)
    return np.where(any_above, val, t[0])


def _group_metrics(runs, threshold, window):
    """Metrics of runs that share n and the output grid; unclean runs by the per-run path."""
    t = np.asarray(runs[0].t, float)
    P, VT = _target_samples(runs, t)
    Y = np.stack([r.states for r in runs])          # (R, T, n, NSTATE)
    U = np.stack([r.inputs for r in runs])          # (R, T, n, 2)
    lam = np.stack([r.lambda2 for r in runs])       # (R, T)
    off = np.stack([r.scenario.formation.offsets for r in runs])[:, None]  # (R, 1, n, 2)
    if any(r.scenario.formation.rate != 0.0 for r in runs):  # rotating slots P_i(t)
        off = np.stack([slot_positions(r.scenario.formation.offsets, r.scenario.formation.rate,
                                       t) for r in runs])  # (R, T, n, 2)
    R = Y.shape[0]
    with np.errstate(all="ignore"):
        # np.linalg.norm(Y[..., :2] - P - off, axis=-1), the same arithmetic component-wise
        dx = Y[..., 0] - P[:, :, None, 0] - off[..., 0]
        dy = Y[..., 1] - P[:, :, None, 1] - off[..., 1]
        err = np.sqrt(dx * dx + dy * dy)
        gone = _fault_errors(runs, t, Y, P, err)
        # not unsolved: simulate_many found every state, input and lambda_2 finite and no UAV
        # faster than v_max allows (encircle.measure.metrics.unsolved)
        clean = np.array([not unsolved(r.info) for r in runs])
        clean &= np.isfinite(P).all(axis=(1, 2)) & np.isfinite(VT).all(axis=(1, 2))
        # the target's speed |v_t| overflows only where a component exceeds 1e153: hypot
        # there alone (it is 1.5 % of a sweep's time on every sample)
        big = ~(np.abs(VT).max(axis=(1, 2)) <= 1e153)
        if big.any():
            clean[big] &= np.isfinite(np.hypot(VT[big, :, 0], VT[big, :, 1])).all(axis=1)
        clean &= np.isfinite(err).all(axis=(1, 2))
        vals = _clean_metrics(runs, t, Y, U, lam, err, threshold) if clean.any() else None
        if vals is not None:
            vals.update(_offsets(runs, t, Y, P, VT, err, clean, threshold, window))
            vals.update(_reachability(runs, t, Y, P, lam, clean))
            vals.update(_airframe(runs, t, Y, U, clean))
            vals["effort_to_formation"] = _effort_to_formation(t, Y, U,
                                                               vals["convergence_time"], clean)
            # each UAV cut off from the start is a "lost" event at t = 0 of the Result
            vals["disconnections"] = vals["disconnections"] + vals["cut_off_start"]
    out = {k: np.full(R, np.nan) for k in METRICS}
    if vals is not None:
        for k in METRICS:
            out[k][clean] = vals[k][clean]
        for k in ("lambda2_min", "lambda2_final"):  # as metrics: rounding of 0 is 0
            out[k] = clamp_connectivity(out[k], Y.shape[2] + 1)
    # every UAV dropped out: no formation left to converge (measure.metrics.metrics)
    out["convergence_time"][gone] = np.nan
    out["final_error"][gone] = np.nan
    out["effort_to_formation"][gone] = np.nan
    for r in np.flatnonzero(~clean):  # diverged or otherwise unclean: the per-run rules
        with np.errstate(all="ignore"):  # as simulate_many builds a diverged run's Result
            m = metrics(runs[r].result(), threshold=threshold, window=window)
        for k in METRICS:
            out[k][r] = m[k]
    return out


def _offsets(runs, t, Y, P, VT, err, clean, threshold, window) -> dict:
    """:data:`~encircle.measure.metrics.OFFSET_METRICS` of the clean runs, run by run with
    the very function the per-run path calls (:func:`encircle.measure.metrics.
    offset_metrics`), on the arrays :meth:`Result.from_engine` would hold: the target's
    speed and heading as ``hypot`` and ``arctan2`` of its velocity, the slots and the fault
    record from the run's ``params``."""
    from encircle.model.registry import scenario_params

    out = {k: np.full(len(runs), np.nan) for k in OFFSET_METRICS}
    for r in np.flatnonzero(clean):
        s = runs[r].scenario
        record = scenario_params(s)["faults"] if s.faults else None
        slots = held_slots(t, s.formation.offsets, record,
                           s.faults.reslot if s.faults else "none", s.formation.rate)
        m = offset_metrics(t, Y[r, :, :, :2], P[r], np.hypot(VT[r, :, 0], VT[r, :, 1]),
                           np.arctan2(VT[r, :, 1], VT[r, :, 0]), slots, record, err[r],
                           threshold, window)
        for k in OFFSET_METRICS:
            out[k][r] = m[k]
    return out


def _effort_to_formation(t, Y, U, conv, clean) -> np.ndarray:
    """``effort_to_formation`` of the clean runs, run by run with the function the per-run
    path calls (:func:`encircle.measure.metrics.effort_to_formation`), on the applied
    accelerations :attr:`Result.accelerations` would hold up to each run's convergence time
    (the same elementwise arithmetic: ``p'' = M u``, ``eqn:model``)."""
    out = np.full(Y.shape[0], np.nan)
    for r in np.flatnonzero(clean & np.isfinite(conv)):
        k = int(np.searchsorted(t, conv[r], side="left")) + 1  # the samples up to it
        v, phi = Y[r, :k, :, 2], Y[r, :k, :, 3]
        c, s = np.cos(phi), np.sin(phi)
        dv, dphi = U[r, :k, :, 0], U[r, :k, :, 1]
        acc = np.stack([c * dv - v * s * dphi, s * dv + v * c * dphi], axis=-1)
        out[r] = effort_to_formation(t[:k], acc, float(conv[r]))
    return out


def _airframe(runs, t, Y, U, clean) -> dict:
    """:data:`~encircle.measure.airframe.AIRFRAME_METRICS` of the clean runs, run by run with
    the function the per-run path calls (:func:`encircle.measure.airframe.airframe_metrics`),
    on the speeds and inputs :meth:`Result.from_engine` would hold and the limits its
    ``params`` record."""
    from encircle.measure.airframe import AIRFRAME_METRICS, airframe_metrics

    out = {k: np.full(len(runs), np.nan) for k in AIRFRAME_METRICS}
    for r in np.flatnonzero(clean):
        uav = runs[r].scenario.uav
        m = airframe_metrics(t, Y[r, :, :, 2], U[r], uav.max_accel, uav.max_turn_rate,
                             uav.max_bank, runs[r].scenario.controller.sample_period)
        for k in AIRFRAME_METRICS:
            out[k][r] = m[k]
    return out


def _reachability(runs, t, Y, P, lam, clean) -> dict:
    """:data:`~encircle.measure.reachability.REACHABILITY_METRICS` of the clean runs, by the
    function the per-run path calls, on the positions :meth:`Result.from_engine` would hold
    (nothing is computed at a sample its lambda_2 says connected)."""
    from encircle.measure.reachability import REACHABILITY_METRICS, reachability_metrics
    from encircle.model.registry import scenario_params

    out = {k: np.full(len(runs), np.nan) for k in REACHABILITY_METRICS}
    n = Y.shape[2]
    connected = clamp_connectivity(lam, n + 1) > 0.0
    for r in np.flatnonzero(clean):
        s = runs[r].scenario
        pos = np.concatenate([Y[r, :, :, :2], P[r][:, None, :]], axis=1)
        m = reachability_metrics(t, pos, lam[r], s.graph.R, s.graph.sigma, s.graph.target_link,
                                 scenario_params(s)["faults"] if s.faults else None,
                                 connected=connected[r])
        for k in REACHABILITY_METRICS:
            out[k][r] = m[k]
    return out


def _fault_errors(runs, t, Y, P, err) -> np.ndarray:
    """Replace, in ``err (R, T, n)``, the formation errors of the runs with faults by those
    the Result path counts: :func:`encircle.model.faults.formation_error` (the slots a
    reslot moved, NaN for a dropped UAV; the function :meth:`Result.from_engine` calls),
    then :func:`encircle.measure.metrics.alive_error` (a dropped UAV counts 0), with the
    fault record of the run's ``params``. Returns which runs lost every UAV by the end
    (:func:`encircle.measure.metrics.all_dropped`)."""
    from encircle.measure.metrics import alive_error, all_dropped
    from encircle.model.faults import formation_error
    from encircle.model.registry import scenario_params

    gone = np.zeros(len(runs), dtype=bool)
    for r, run in enumerate(runs):
        s = run.scenario
        if not s.faults:  # no fault: the plain errors above are the Result's
            continue
        record = scenario_params(s)["faults"]  # Result.params["faults"]
        e = formation_error(s.faults, t, Y[r, :, :, :2], P[r], s.formation.offsets)
        err[r] = alive_error(e, t, record)
        gone[r] = all_dropped(record, Y.shape[2], float(t[-1]))
    return gone


def _clean_metrics(runs, t, Y, U, lam, err, threshold) -> dict:
    """Every metric of every run of the group, as :func:`encircle.measure.metrics.metrics` computes
    them: up to :data:`.metrics_kernel.MAX_N` UAVs in one compiled pass, beyond in numpy
    (:func:`_numpy_metrics`)."""
    from encircle.measure.metrics_kernel import COLUMNS, MAX_N, clean_metrics

    if Y.shape[2] > MAX_N or any(isinstance(r.scenario.uav.v_min, tuple)
                                 or isinstance(r.scenario.uav.v_max, tuple) for r in runs):
        # (per-UAV speed bounds, a mixed fleet's: the numpy path takes them per UAV)
        return _numpy_metrics(runs, t, Y, U, lam, err, threshold)
    R = Y.shape[0]
    phi = Y[..., 3]
    cols = np.empty((R, len(COLUMNS)))
    clean_metrics(t, Y, U, lam, err, np.cos(phi), np.sin(phi),
                  np.array([r.scenario.uav.v_min for r in runs], float),
                  np.array([r.scenario.uav.v_max for r in runs], float), float(threshold),
                  np.array([float(r.scenario.uav.safety_radius or 0.0) for r in runs]),
                  np.array([r.scenario.observer is not None for r in runs]), cols)
    out = {k: cols[:, j] for j, k in enumerate(COLUMNS)}
    out["disconnections"] = _disconnections(runs)
    out["safety_violations"] = _violations(runs, t)
    return out


def _disconnections(runs) -> np.ndarray:
    """The ``"lost"`` rows of each run's events."""
    return np.array([float(np.sum(~(np.asarray(r.events)[:, 2] > 0.5))) if len(r.events)
                     else 0.0 for r in runs])


def _numpy_metrics(runs, t, Y, U, lam, err, threshold) -> dict:
    """:func:`_clean_metrics` in whole-array numpy (each line names the per-run expression
    it mirrors)."""
    R, T, n = Y.shape[0], Y.shape[1], Y.shape[2]
    v, phi = Y[..., 2], Y[..., 3]
    dv, dphi = U[..., 0], U[..., 1]
    c, s = np.cos(phi), np.sin(phi)
    # Result.accelerations: p''_i = M_i u_i (eqn:model)
    acc = np.stack([c * dv - v * s * dphi, s * dv + v * c * dphi], axis=-1)
    dt = np.diff(t)
    out = {
        "convergence_time": _convergence(t, err, threshold),
        "final_error": err[:, -1].max(axis=-1),
        "peak_dv": np.abs(dv).max(axis=(1, 2)),
        "peak_dphi": np.abs(dphi).max(axis=(1, 2)),
        "effort": _trapz(np.linalg.norm(acc, axis=-1).sum(axis=2), t),
        "effort_dv": _trapz(np.abs(dv).sum(axis=2), t),
        "effort_dphi": _trapz(np.abs(dphi).sum(axis=2), t),
        "smoothness": np.linalg.norm(np.diff(acc, axis=1), axis=-1).reshape(R, -1).sum(axis=1),
        "lambda2_min": lam.min(axis=1),
        "lambda2_final": lam[:, -1].copy(),
        "lambda2_tv": np.abs(np.diff(lam, axis=1)).sum(axis=1),
        "lambda2_max_rate": (np.max(np.abs(np.diff(lam, axis=1)) / dt, axis=1) if T > 1
                             else np.zeros(R)),
    }
    # time on a speed bound (metrics: tol = 1e-6 max(1, |v_max|))
    # (R, n): each UAV's own bounds (a mixed fleet's differ by UAV)
    vmin = np.array([np.broadcast_to(np.asarray(r.scenario.uav.v_min, float), (n,))
                     for r in runs]).reshape(R, n)
    vmax = np.array([np.broadcast_to(np.asarray(r.scenario.uav.v_max, float), (n,))
                     for r in runs]).reshape(R, n)
    tol = 1e-6 * np.maximum(1.0, np.abs(vmax))
    lo, hi = (vmin + tol)[:, None, :], (vmax - tol)[:, None, :]
    on = (v <= lo) | (v >= hi)
    on_time = ((on[:, 1:] & on[:, :-1]) * dt[None, :, None]).sum(axis=1)  # (R, n)
    out["time_on_bound"] = on_time.sum(axis=1)
    out["max_time_on_bound"] = on_time.max(axis=1)
    out["disconnections"] = _disconnections(runs)
    out.update(_safety(runs, t, Y))
    out["safety_violations"] = _violations(runs, t)
    out.update(_observer(runs, t, Y))
    return out


def _violations(runs, t) -> np.ndarray:
    """The ``"safety_slack"`` episodes of each run (:func:`.safety_filter.slack_events` on
    its samples, as the Result's events count them); 0 without a CBF filter."""
    from encircle.engine.safety_filter import slack_events

    return np.array([float(len(slack_events(r.scenario, t, r.states, r.inputs)))
                     if _filters(r.scenario) else 0.0 for r in runs])


def _filters(scenario) -> bool:
    safety = getattr(scenario, "safety", None)
    return safety is not None and safety.filter == "cbf"


def _safety(runs, t, Y) -> dict:
    """:func:`encircle.measure.separation.min_separation`, ``time_below`` and the count of
    ``close_approaches`` episodes, over UAV pairs in ``triu_indices`` order."""
    R, T, n = Y.shape[0], Y.shape[1], Y.shape[2]
    radius = np.array([float(r.scenario.uav.safety_radius or 0.0) for r in runs])
    sep, when = np.full(R, np.nan), np.full(R, np.nan)  # undefined with one UAV
    below_t, episodes = np.zeros(R), np.zeros(R)
    if n < 2:
        return {"min_separation": sep, "min_separation_time": when,
                "time_below_safety": below_t, "close_approaches": episodes}
    if n >= _PAIRS_PER_RUN_N:  # (R, T, pairs) would not fit: run by run, as the Result path
        from encircle.measure.separation import close_approaches, separation

        for r in range(R):
            pr = Y[r, :, :, :2]
            m = separation(t, pr, radius[r])
            sep[r], when[r] = m["min_separation"], m["min_separation_time"]
            below_t[r] = m["time_below_safety"]
            episodes[r] = float(len(close_approaches(t, pr, radius[r])))
        return {"min_separation": sep, "min_separation_time": when,
                "time_below_safety": below_t, "close_approaches": episodes}
    ii, jj = np.triu_indices(n, k=1)
    p = Y[..., :2]
    d = np.hypot(p[:, :, ii, 0] - p[:, :, jj, 0], p[:, :, ii, 1] - p[:, :, jj, 1])  # (R, T, P)
    closest = d.min(axis=-1)                                                     # (R, T)
    fin = np.isfinite(closest).any(axis=1)
    k = np.argmin(np.where(np.isfinite(closest), closest, np.inf), axis=1)
    sep = np.where(fin, closest[np.arange(R), k], np.nan)
    when = np.where(fin, t[k], np.nan)
    act = radius > 0
    if act.any() and T >= 2:
        b = (closest < radius[:, None]).astype(float)
        below_t = np.where(act, np.sum(0.5 * (b[:, 1:] + b[:, :-1]) * np.diff(t), axis=1), 0.0)
    if act.any():
        close = d < radius[:, None, None]
        starts = close[:, 0, :].sum(axis=1) + (close[:, 1:] & ~close[:, :-1]).sum(axis=(1, 2))
        episodes = np.where(act, starts, 0).astype(float)
    return {"min_separation": sep, "min_separation_time": when,
            "time_below_safety": below_t, "close_approaches": episodes}


def _observer(runs, t, Y) -> dict:
    """speed_est_time (1e-3 m/s), speed_est_rms / _max over the second half of the run
    (:meth:`Result.observer_stats`); NaN for runs without an observer."""
    R = Y.shape[0]
    out = {k: np.full(R, np.nan) for k in ("speed_est_time", "speed_est_rms", "speed_est_max")}
    has = np.array([r.scenario.observer is not None for r in runs])
    if not has.any():
        return out
    e = Y[has][..., 2] - Y[has][..., 5]                 # speeds - speed_estimates (T, n)
    out["speed_est_time"][has] = _convergence(t, np.abs(e), 1e-3)
    sel = t >= 0.5 * float(t[-1])
    # contiguous, as the per-run (true - est)[sel], so numpy sums each row pairwise (with one
    # UAV the selection is a strided view, summed in another order)
    w = np.ascontiguousarray(e[:, sel].reshape(e.shape[0], -1))
    out["speed_est_rms"][has] = np.sqrt(np.mean(w ** 2, axis=1))
    out["speed_est_max"][has] = np.max(np.abs(w), axis=1)
    return out
