"""Scalar figures of merit of a run: what turns the paper's pictures into numbers.

All integrals are trapezoidal over the output grid ``Result.t``. Each metric's unit and
meaning are data, in :data:`METRICS`; files are written from it (``metrics.json`` through
:func:`metrics_record`, NetCDF attributes through :meth:`encircle.Result.to_xarray`).

A run whose states became non-finite (``Result.integrator["diverged"]``) has no figures of
merit: every metric is NaN, and it is never "converged".

Rounding: an eigenvalue solver returns a zero ``lambda_2`` (a disconnected graph) as a few
``1e-17`` of either sign, so the connectivity metrics ``lambda2_min`` and ``lambda2_final``,
which cannot be negative, are 0 when within ``1e-12 (n + 1)`` of it
(:func:`clamp_connectivity`); every other metric is the number computed. Displays (the
repr and the notebook card of a result) show any value within :data:`ROUNDING_ZERO` of 0 as
0 (:func:`format_value`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from encircle.errors import check_real
from encircle.measure.airframe import AIRFRAME_METRICS, airframe_metrics
from encircle.measure.reachability import REACHABILITY_METRICS, reachability_metrics
from encircle.measure.run_record import RunRecord
from encircle.model.orbit import orbit_rate_of, slot_positions


__all__ = ["Metric", "METRICS", "METRIC_DOCS", "metrics", "convergence_time", "metrics_record",
           "effort_to_formation",
           "WINDOW", "STILL_SPEED", "OFFSET_METRICS", "offset_metrics", "held_slots",
           "is_finite_run", "formation_error_alive", "alive_error", "all_dropped", "unsolved",
           "ROUNDING_ZERO", "clamp_connectivity", "format_value"]


@dataclass(frozen=True)
class Metric:
    """A figure of merit's unit and meaning.

    Attributes
    ----------
    unit : str
        UDUNITS / CF unit string (``"s"``, ``"m s-2"``, ``"1"`` for a pure number).
    description : str
        What it measures, in one sentence.
    undefined : str
        When it is undefined (NaN in Python, ``null`` in JSON); empty if always defined.
    """

    unit: str
    description: str
    undefined: str = ""


#: Every metric of :func:`metrics`: name -> :class:`Metric` (unit and meaning). metrics.json,
#: NetCDF attributes and the report's glossary are written from this table.
METRICS: dict[str, Metric] = {
    "convergence_time": Metric(
        "s", "first time after which every UAV's formation error stays below the threshold "
             "(1 m) to the end of the run", "the errors never settle below the threshold, or "
                                            "every UAV dropped out (a fault)"),
    "final_error": Metric("m", "largest formation error at the end of the run",
                          "every UAV dropped out (a fault)"),
    "peak_dv": Metric("m s-2", "peak |v'| (applied tangential acceleration) over UAVs and time"),
    "peak_dphi": Metric("rad s-1", "peak |phi'| (applied turn rate) over UAVs and time"),
    "effort": Metric("m s-1", "integral over time of sum_i |p''_i|, the applied acceleration "
                              "magnitude"),
    "effort_dv": Metric("m s-1", "integral over time of sum_i |v'_i|"),
    "effort_dphi": Metric("rad", "integral over time of sum_i |phi'_i|"),
    "effort_to_formation": Metric(
        "m s-1", "integral of the effort's integrand sum_i |p''_i| from the start to "
                 "convergence_time: the effort spent reaching the formation, so that runs "
                 "compare at the same formation quality (0 for a run that starts in it)",
        "the errors never settle below the threshold, or every UAV dropped out (a fault)"),
    "smoothness": Metric("m s-2", "total variation of the applied acceleration, sum_i sum_k "
                                  "|p''_i(t_k+1) - p''_i(t_k)| (lower is smoother: fewer and "
                                  "smaller ripples)"),
    "lambda2_min": Metric("1", "minimum algebraic connectivity lambda_2 of the graph (0: "
                               "disconnected at some time; within 1e-12 (n + 1) of 0, the "
                               "rounding of the eigenvalue solver, it is 0)"),
    "lambda2_final": Metric("1", "algebraic connectivity lambda_2 at the end of the run (0: "
                                 "disconnected; within 1e-12 (n + 1) of 0, the rounding of "
                                 "the eigenvalue solver, it is 0)"),
    "lambda2_tv": Metric("1", "total variation of lambda_2(t) (lower: gentler rises and "
                              "valleys)"),
    "lambda2_max_rate": Metric("s-1", "largest |d lambda_2 / dt| (stiffness of the rises and "
                                      "valleys)"),
    "time_on_bound": Metric("s", "total time UAVs spent on a speed bound, summed over UAVs"),
    "max_time_on_bound": Metric("s", "longest total time one UAV spent on a speed bound"),
    **{k: Metric(u, d) for k, (u, d) in AIRFRAME_METRICS.items()},
    "disconnections": Metric("1", "number of times a UAV lost its path to the target (a UAV "
                                  "cut off at t = 0 counts once)"),
    **{k: Metric(u, d) for k, (u, d) in REACHABILITY_METRICS.items()},
    "min_separation": Metric("m", "smallest distance between two UAVs over the samples",
                             "fewer than two UAVs"),
    "min_separation_time": Metric("s", "time of min_separation", "fewer than two UAVs"),
    "time_below_safety": Metric("s", "time during which some UAV pair is closer than "
                                     "uav.safety_radius"),
    "close_approaches": Metric("1", "number of close-approach episodes (a pair below "
                                    "uav.safety_radius)"),
    "safety_violations": Metric("1", "number of safety-slack episodes: a UAV whose collision "
                                     "constraints and input limits could not all hold, over the "
                                     "samples (safety.filter = 'cbf'; 0 otherwise)"),
    "speed_est_time": Metric(
        "s", "first time after which every UAV's speed-estimate error stays below 1e-3 m/s",
        "no observer, or the estimates never settle"),
    "speed_est_rms": Metric("m s-1", "rms speed-estimate error over the second half of the run",
                            "no observer"),
    "speed_est_max": Metric("m s-1", "largest speed-estimate error over the second half of "
                                     "the run", "no observer"),
    "window_rms_error": Metric(
        "m", "root mean square over the final window (the last 20 s by default, the whole run "
             "if shorter) of the largest formation error, a steady offset that final_error "
             "sees at one instant only", "every UAV dropped out (a fault)"),
    "time_in_formation": Metric(
        "1", "fraction of the run's duration during which every UAV's formation error is "
             "below the threshold (1 m)", "every UAV dropped out (a fault)"),
    "offset_along": Metric(
        "m", "mean over the final window of the formation centre's offset from its desired "
             "place, along the target's velocity (> 0: the formation leads, < 0: it trails)",
        "every UAV dropped out, or the target stands still throughout the window"),
    "offset_cross": Metric(
        "m", "mean over the final window of the formation centre's offset from its desired "
             "place, across the target's velocity (> 0: to the left of its track)",
        "every UAV dropped out, or the target stands still throughout the window"),
    "offset_radial": Metric(
        "m", "mean over the final window and the UAVs of |p_i - p_t| - |P_i|, each UAV's "
             "distance from the target beyond its slot's (> 0: the formation is wider)",
        "every UAV dropped out (a fault)"),
}

#: the final window of ``window_rms_error`` and the offsets, s (``metrics(window=...)``)
WINDOW = 20.0
#: a target slower than this (m/s) has no track direction: no along/cross-track offset there
STILL_SPEED = 1e-9

#: the metrics of :func:`offset_metrics`, computed from the same function on both paths
OFFSET_METRICS = ("window_rms_error", "time_in_formation", "offset_along", "offset_cross",
                  "offset_radial")

#: name -> one-line glossary entry (description, unit, when undefined), from :data:`METRICS`
METRIC_DOCS: dict[str, str] = {
    k: f"{m.description}, {m.unit}" + (f" (NaN: {m.undefined})" if m.undefined else "")
    for k, m in METRICS.items()
}


def metrics_record(values: dict) -> dict:
    """Metrics as strict-JSON-ready records: ``{name: {"value", "unit", "description"}}``.

    Non-finite values become ``None`` (JSON ``null``): a metric that is undefined for a run
    (see :attr:`Metric.undefined`) is never written as ``NaN``.
    """
    out = {}
    for k, v in values.items():
        m = METRICS.get(k)
        v = float(v)
        out[k] = {"value": v if math.isfinite(v) else None,
                  "unit": m.unit if m else "", "description": m.description if m else ""}
    return out


def convergence_time(t: np.ndarray, error: np.ndarray, threshold: float = 1.0) -> float:
    """First time after which ``max_i error[:, i] < threshold`` for the rest of the run.

    Parameters
    ----------
    t : array (T,)
        Times in seconds.
    error : array (T,) or (T, n)
        Errors; with several columns the largest counts.
    threshold : float

    Returns
    -------
    float
        ``t[0]`` if the error is always below the threshold, NaN if it never settles. A non-finite error counts as above the threshold.
    """
    e = np.asarray(error, dtype=float)
    if e.ndim > 1:
        e = np.max(e, axis=-1)  # NaN propagates
    above = np.flatnonzero(~(e < threshold))
    if above.size == 0:
        return float(t[0])
    k = above[-1] + 1
    return float(t[k]) if k < len(t) else float("nan")


def _trapz(y, t):
    return float(np.trapezoid(y, t)) if hasattr(np, "trapezoid") else float(np.trapz(y, t))


def effort_to_formation(t: np.ndarray, accelerations: np.ndarray, convergence: float) -> float:
    """The control effort spent until the formation is reached: ``effort``'s integrand
    ``sum_i |p''_i|`` integrated (trapezoid over the samples) from ``t[0]`` to
    ``convergence``, the time :func:`convergence_time` returns (a sample of ``t``).

    The one function both :func:`metrics` (from a Result) and the batch path
    (:mod:`encircle.run.batch_metrics`, from the engine's arrays) call. ``effort`` over the
    whole run also counts what a run spends holding the formation afterwards, which differs
    between settings that form at different speeds; this compares them at the same
    formation quality (the convergence threshold).

    Parameters
    ----------
    t : (T,) s
    accelerations : (T, n, 2) the applied accelerations ``p''_i`` (``Result.accelerations``)
    convergence : float
        The run's ``convergence_time``, s (NaN: it never settles).

    Returns
    -------
    float
        m/s; 0 when ``convergence == t[0]``, NaN when ``convergence`` is not finite.
    """
    if not math.isfinite(convergence):
        return float("nan")
    k = int(np.searchsorted(t, convergence, side="left"))  # t[k] == convergence
    acc = np.asarray(accelerations, float)[:k + 1]
    return _trapz(np.linalg.norm(acc, axis=-1).sum(axis=1), t[:k + 1])


def metrics(result: RunRecord, threshold: float = 1.0, window: float = WINDOW) -> dict:
    """Figures of merit of ``result`` as a flat dict of floats, in the order of :data:`METRICS`
    (which gives each one's unit and meaning); an undefined metric is NaN, and every one is
    for a run that diverged or whose motion was impossible (``integrator["diverged"]``,
    ``integrator["impossible_motion_at"]``). ``threshold``
    (m, ``> 0``) is the formation error ``convergence_time`` and ``time_in_formation`` wait
    for; ``window`` (s, ``> 0``) the final window of :func:`offset_metrics`."""
    threshold = check_real("threshold", threshold, gt=0)
    window = check_real("window", window, gt=0)
    if not is_finite_run(result) or unsolved(result.integrator):
        return {k: float("nan") for k in METRIC_DOCS}
    t = result.t
    u = result.inputs
    acc = result.accelerations
    lam = result.lambda2
    v = result.speeds[:, :-1]
    vmin, vmax = result.params.get("v_min", -np.inf), result.params.get("v_max", np.inf)
    if isinstance(vmin, (list, tuple)) or isinstance(vmax, (list, tuple)):
        vmin, vmax = np.asarray(vmin, float), np.asarray(vmax, float)  # per UAV (columns)
        tol = 1e-6 * np.maximum(1.0, np.abs(vmax))
    else:
        tol = 1e-6 * max(1.0, abs(vmax))
    on = (v <= vmin + tol) | (v >= vmax - tol)
    dt = np.diff(t)
    on_time = ((on[1:] & on[:-1]) * dt[:, None]).sum(axis=0)
    err = formation_error_alive(result)
    if _all_dropped(result):  # no formation left to converge: not "converged" at error 0
        conv = final = float("nan")
    else:
        conv, final = convergence_time(t, err, threshold), float(err[-1].max())
    return {
        "convergence_time": conv,
        "final_error": final,
        "peak_dv": float(np.abs(u[..., 0]).max()),
        "peak_dphi": float(np.abs(u[..., 1]).max()),
        "effort": _trapz(np.linalg.norm(acc, axis=-1).sum(axis=1), t),
        "effort_dv": _trapz(np.abs(u[..., 0]).sum(axis=1), t),
        "effort_dphi": _trapz(np.abs(u[..., 1]).sum(axis=1), t),
        "effort_to_formation": effort_to_formation(t, acc, conv),
        "smoothness": float(np.linalg.norm(np.diff(acc, axis=0), axis=-1).sum()),
        "lambda2_min": float(clamp_connectivity(lam.min(), result.n + 1)),
        "lambda2_final": float(clamp_connectivity(lam[-1], result.n + 1)),
        "lambda2_tv": float(np.abs(np.diff(lam)).sum()),
        "lambda2_max_rate": float(np.max(np.abs(np.diff(lam)) / dt)) if len(t) > 1 else 0.0,
        "time_on_bound": float(on_time.sum()),
        "max_time_on_bound": float(on_time.max()),
        **airframe_metrics(t, v, u, result.params.get("max_accel"),
                           result.params.get("max_turn_rate"), result.params.get("max_bank"),
                           result.params.get("sample_period")),
        "disconnections": float(sum(1 for e in result.events if e["event"] == "lost")),
        **reachability_metrics(t, result.positions, lam, result.params.get("R", 300.0),
                               result.params.get("sigma", 10.0),
                               result.params.get("target_link", "range"),
                               result.params.get("faults"),
                               connected=clamp_connectivity(lam, result.n + 1) > 0.0),
        **_safety_metrics(result),
        **_observer_metrics(result),
        **offset_metrics(t, result.positions[:, :-1], result.positions[:, -1],
                         result.speeds[:, -1], result.headings[:, -1],
                         held_slots(t, result.offsets, result.params.get("faults"),
                                    result.params.get("reslot", "none"),
                                    orbit_rate_of(result.params)),
                         result.params.get("faults"), err, threshold, window),
    }


def held_slots(t: np.ndarray, offsets: np.ndarray, faults: list[dict] | None,
               reslot: str = "none", orbit_rate: float = 0.0) -> np.ndarray:
    """The slot ``P_i(t)`` each UAV holds at each sample, ``(T, n, 2)``: ``offsets (n, 2)``,
    moved from a drop on by the reslot policy (:meth:`encircle.model.faults.Faults.
    offsets_over_time`) of the fault record ``faults`` (``params["faults"]``, ``params[
    "reslot"]``: what a Result carries, so a loaded one measures as the simulated one), and
    rotated by ``orbit_rate t`` (a rotating formation, :mod:`encircle.model.orbit`)."""
    off = np.asarray(offsets, float)
    slots = np.broadcast_to(off, (len(t),) + off.shape)
    if orbit_rate != 0.0:
        slots = slot_positions(off, orbit_rate, t)
    drops = [f for f in faults or () if f.get("kind") == "drop"]
    if not drops or reslot == "none":
        return slots
    from encircle.model.faults import Fault, Faults

    fs = Faults(faults=tuple(Fault(uav=int(f["uav"]), t=float(f["t"]), kind=f["kind"])
                             for f in faults), reslot=reslot)
    slots = slots.copy()
    for t0, cur in fs.offsets_over_time(off)[1:]:
        slots[np.asarray(t) >= t0] = cur
    return slots


def _window_weights(t: np.ndarray, start: float) -> np.ndarray:
    """Trapezoid weights (s) of the samples of ``t`` at or after ``start`` (0 before): the
    integral over ``[t_k0, t_end]`` of a series is ``sum(w * y)``; a window of one sample
    weighs 1 (its value is the mean)."""
    w = np.zeros(t.size)
    k0 = int(np.searchsorted(t, start, side="left"))
    k0 = min(k0, t.size - 1)
    if t.size - k0 == 1:
        w[k0] = 1.0
        return w
    dt = np.diff(t[k0:])
    w[k0:-1] += 0.5 * dt
    w[k0 + 1:] += 0.5 * dt
    return w


def _weighted_mean(w: np.ndarray, y: np.ndarray) -> float:
    total = float(np.sum(w))
    return float(np.sum(w * y) / total) if total > 0 else float("nan")


def offset_metrics(t: np.ndarray, positions: np.ndarray, p_t: np.ndarray, speed_t: np.ndarray,
                   heading_t: np.ndarray, slots: np.ndarray, faults: list[dict] | None,
                   err: np.ndarray, threshold: float = 1.0, window: float = WINDOW) -> dict:
    """The metrics that see a steady offset (:data:`OFFSET_METRICS`), of one run.

    The one function both :func:`metrics` (from a Result) and the batch path
    (:mod:`encircle.run.batch_metrics`, from the engine's arrays) call, so their numbers are
    the same by construction. Every time mean is trapezoidal, ``sum(w y) / sum(w)`` with the
    weights of :func:`_window_weights`.

    - ``window_rms_error = sqrt(mean over [t_end - window, t_end] of max_i e_i(t)^2)``;
    - ``time_in_formation``: the time mean over the whole run of ``[max_i e_i(t) <
      threshold]``;
    - the centre's deviation ``c(t) = mean_i (p_i - p_t - P_i(t))`` over the UAVs still
      flying, in the target's frame ``(cos psi_t, sin psi_t)`` (along) and ``(-sin psi_t,
      cos psi_t)`` (cross; ``psi_t`` the target's heading, ``atan2`` of its velocity),
      time-averaged over the window where the target moves (``|v_t| > STILL_SPEED``);
    - ``offset_radial``: the window mean of ``mean_i (|p_i - p_t| - |P_i(t)|)``.

    Parameters
    ----------
    t : (T,) s
    positions : (T, n, 2) the UAVs' positions, m
    p_t : (T, 2) the target's position; speed_t, heading_t : (T,) its speed and heading
    slots : (T, n, 2) the slots held (:func:`held_slots`)
    faults : the fault record (``params["faults"]``): a dropped UAV is out from its drop on
    err : (T, n) the formation errors the metrics count (:func:`alive_error`)
    threshold : m; window : s
    """
    n = positions.shape[1]
    out = {k: float("nan") for k in OFFSET_METRICS}
    if all_dropped(faults, n, float(t[-1])):  # no formation left: nothing to offset
        return out
    alive = np.ones((t.size, n), dtype=bool)
    for f in faults or ():
        if f.get("kind") == "drop":
            alive[t >= f["t"], int(f["uav"]) - 1] = False
    count = alive.sum(axis=1)                               # (T,) UAVs still flying
    emax = np.max(err, axis=1)
    w_all = _window_weights(t, float(t[0]))
    w = _window_weights(t, float(t[-1]) - window)
    w = np.where(count > 0, w, 0.0)
    out["window_rms_error"] = float(np.sqrt(_weighted_mean(w, emax * emax)))
    out["time_in_formation"] = _weighted_mean(w_all, (emax < threshold).astype(float))
    rel = positions - p_t[:, None, :]                       # (T, n, 2) p_i - p_t
    dev = np.where(alive[..., None], rel - slots, 0.0)
    per = np.maximum(count, 1)
    cx, cy = dev[..., 0].sum(axis=1) / per, dev[..., 1].sum(axis=1) / per
    c, s = np.cos(heading_t), np.sin(heading_t)
    moving = w * (speed_t > STILL_SPEED)
    out["offset_along"] = _weighted_mean(moving, cx * c + cy * s)
    out["offset_cross"] = _weighted_mean(moving, cy * c - cx * s)
    radial = np.hypot(rel[..., 0], rel[..., 1]) - np.hypot(slots[..., 0], slots[..., 1])
    out["offset_radial"] = _weighted_mean(w, np.where(alive, radial, 0.0).sum(axis=1) / per)
    return out


def formation_error_alive(result: RunRecord) -> np.ndarray:
    """``result.formation_error`` with the UAVs a ``"drop"`` fault removed counted as 0
    from their drop on (their error is NaN there: they left the formation); see
    :func:`alive_error`."""
    return alive_error(result.formation_error, result.t, result.params.get("faults"))


def alive_error(err: np.ndarray, t: np.ndarray, faults: list[dict] | None) -> np.ndarray:
    """The formation errors ``err (T, n)`` that the metrics count: a UAV that a ``"drop"``
    fault removed counts 0 from its drop on (``t >= t_drop``, the rule of
    :func:`encircle.model.faults.formation_error`).

    The one definition for both :func:`metrics` (from a Result) and the batch path
    (:mod:`encircle.run.batch_metrics`, from the engine's arrays). ``faults`` is the
    scenario's fault record, ``params["faults"]``: a list of ``{"uav" (1-based), "t",
    "kind"}`` (None or empty: ``err`` itself, not copied)."""
    drops = [f for f in faults or () if f.get("kind") == "drop"]
    if not drops:
        return err
    err = np.array(err, dtype=float)
    for f in drops:
        err[t >= f["t"], int(f["uav"]) - 1] = 0.0
    return err


def _all_dropped(result: RunRecord) -> bool:
    """Whether every UAV was removed by a ``"drop"`` fault by the end of the run."""
    return all_dropped(result.params.get("faults"), result.n, float(result.t[-1]))


def all_dropped(faults: list[dict] | None, n: int, t_end: float) -> bool:
    """Whether every one of the ``n`` UAVs was removed by a ``"drop"`` of the fault record
    ``faults`` (as in :func:`alive_error`) by ``t_end``: there is no formation left, so
    ``convergence_time`` and ``final_error`` are NaN."""
    drops = {int(f["uav"]) for f in faults or () if f.get("kind") == "drop" and f["t"] <= t_end}
    return len(drops) >= n


def unsolved(info: dict) -> bool:
    """Whether the integrator record ``info`` says the run is not a solution of the model:
    it diverged, or a UAV moved faster than ``v_max`` allows. Such a run has no metrics."""
    return bool(info.get("diverged")) or "impossible_motion_at" in info


def is_finite_run(result: RunRecord) -> bool:
    """Whether ``result`` did not diverge: its flag says so and every output is finite."""
    if result.integrator.get("diverged"):
        return False
    arrays = [result.positions, result.speeds, result.headings, result.inputs, result.lambda2,
              formation_error_alive(result)]
    if result.speed_estimates is not None:
        arrays.append(result.speed_estimates)
    return all(bool(np.all(np.isfinite(a))) for a in arrays)


def _safety_metrics(result) -> dict:
    from encircle.measure.separation import separation

    radius = float(result.params.get("safety_radius", 0.0) or 0.0)
    return {**separation(result.t, result.positions[:, :-1], radius),
            "close_approaches": float(sum(1 for e in result.events
                                          if e["event"] == "close_approach")),
            "safety_violations": float(sum(1 for e in result.events
                                           if e["event"] == "safety_slack"))}


def _observer_metrics(result) -> dict:
    err = result.speed_estimation_error()
    if err is None:
        return {"speed_est_time": float("nan"), "speed_est_rms": float("nan"),
                "speed_est_max": float("nan")}
    st = result.observer_stats()
    return {"speed_est_time": convergence_time(result.t, np.abs(err), 1e-3),
            "speed_est_rms": st["rms_all"], "speed_est_max": st["max_abs_all"]}


# ---------------------------------------------------------------------- rounding and display
#: a value within this of 0 (times its scale) is rounding: displays show it as 0
ROUNDING_ZERO = 1e-12


def clamp_connectivity(value: float, scale: float = 1.0) -> float:
    """A connectivity (``lambda_2``, never negative) with its rounding removed: 0 where
    ``|value| < ROUNDING_ZERO * scale``, else ``value`` itself.

    An eigenvalue solver's error is about ``eps`` times the Laplacian's norm, which grows
    with the number of nodes: ``scale`` is that number (``n + 1``, the UAVs and the
    target). A float gives a float, an array an array.
    """
    v = np.asarray(value, dtype=float)
    out = np.where(np.abs(v) < ROUNDING_ZERO * max(float(scale), 1.0), 0.0, v)
    return float(out) if out.ndim == 0 else out


def format_value(value: object, digits: int = 4, scale: float = 1.0) -> str:
    """A number as a display shows it: ``digits`` significant digits, ``"0"`` within
    ``ROUNDING_ZERO * scale`` of 0 (rounding, not a value: ``-4e-17`` is shown as 0),
    ``"nan"``, ``"inf"`` as such, None as ``"None"``; booleans and strings as they are."""
    if value is None:
        return "None"
    if isinstance(value, (bool, str)):
        return str(value)
    try:
        f = float(value)
    except (TypeError, ValueError):
        return str(value)
    if math.isfinite(f) and abs(f) < ROUNDING_ZERO * scale:
        return "0"
    return f"{f:.{int(digits)}g}"
