"""Scalar figures of merit of a run: what turns the paper's pictures into numbers.

All integrals are trapezoidal over the output grid ``Result.t``.

A run whose states became non-finite (``Result.integrator["diverged"]``) has no figures of
merit: every metric is NaN, and it is never "converged".
"""

from __future__ import annotations

import numpy as np

__all__ = ["metrics", "convergence_time", "is_finite_run", "METRIC_DOCS"]

#: what each metric means (also the column glossary of tables and the report)
METRIC_DOCS = {
    "convergence_time": "first time after which every UAV's formation error stays below the "
                        "threshold (1 m) to the end, s (NaN: never)",
    "final_error": "largest formation error at the end, m",
    "peak_dv": "peak |v'| over UAVs and time, m/s^2",
    "peak_dphi": "peak |phi'| over UAVs and time, rad/s",
    "effort": "integral of sum_i |p''_i| (applied acceleration magnitude), m/s",
    "effort_dv": "integral of sum_i |v'_i|, m/s",
    "effort_dphi": "integral of sum_i |phi'_i|, rad",
    "smoothness": "total variation of the applied acceleration, sum_i sum_k |p''_i(t_k+1) - "
                  "p''_i(t_k)|, m/s^2 (lower is smoother: fewer and smaller ripples)",
    "lambda2_min": "minimum algebraic connectivity",
    "lambda2_final": "algebraic connectivity at the end",
    "lambda2_tv": "total variation of lambda_2(t) (lower: gentler rises and valleys)",
    "lambda2_max_rate": "largest |d lambda_2 / dt|, 1/s (stiffness of the rises and valleys)",
    "time_on_bound": "total time UAVs spent on a speed bound, summed over UAVs, s",
    "max_time_on_bound": "longest total time one UAV spent on a speed bound, s",
    "disconnections": "number of times a UAV lost its path to the target",
    "speed_est_time": "first time after which every UAV's speed-estimate error stays below "
                      "1e-3 m/s, s (NaN: never, or no observer)",
    "speed_est_rms": "rms speed-estimate error over the second half of the run, m/s",
    "speed_est_max": "largest speed-estimate error over the second half of the run, m/s",
}


def convergence_time(t, error, threshold=1.0) -> float:
    """First time after which ``max_i error[:, i] < threshold`` for the rest of the run
    (NaN: never). A non-finite error counts as above the threshold."""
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


def metrics(result, threshold: float = 1.0) -> dict:
    """Figures of merit of ``result`` (see :data:`METRIC_DOCS`) as a flat dict of floats;
    all NaN for a run that diverged (a non-finite state, input or ``lambda_2``)."""
    if not is_finite_run(result):
        return {k: float("nan") for k in METRIC_DOCS}
    t = result.t
    u = result.inputs
    acc = result.accelerations
    lam = result.lambda2
    v = result.speeds[:, :-1]
    vmin, vmax = result.params.get("v_min", -np.inf), result.params.get("v_max", np.inf)
    tol = 1e-6 * max(1.0, abs(vmax))
    on = (v <= vmin + tol) | (v >= vmax - tol)
    dt = np.diff(t)
    on_time = ((on[1:] & on[:-1]) * dt[:, None]).sum(axis=0)
    return {
        "convergence_time": convergence_time(t, result.formation_error, threshold),
        "final_error": float(result.formation_error[-1].max()),
        "peak_dv": float(np.abs(u[..., 0]).max()),
        "peak_dphi": float(np.abs(u[..., 1]).max()),
        "effort": _trapz(np.linalg.norm(acc, axis=-1).sum(axis=1), t),
        "effort_dv": _trapz(np.abs(u[..., 0]).sum(axis=1), t),
        "effort_dphi": _trapz(np.abs(u[..., 1]).sum(axis=1), t),
        "smoothness": float(np.linalg.norm(np.diff(acc, axis=0), axis=-1).sum()),
        "lambda2_min": float(lam.min()),
        "lambda2_final": float(lam[-1]),
        "lambda2_tv": float(np.abs(np.diff(lam)).sum()),
        "lambda2_max_rate": float(np.max(np.abs(np.diff(lam)) / dt)) if len(t) > 1 else 0.0,
        "time_on_bound": float(on_time.sum()),
        "max_time_on_bound": float(on_time.max()),
        "disconnections": float(sum(1 for e in result.events if e["event"] == "lost")),
        **_observer_metrics(result),
    }


def is_finite_run(result) -> bool:
    """Whether ``result`` did not diverge: its flag says so and every output is finite."""
    if result.integrator.get("diverged"):
        return False
    arrays = [result.positions, result.speeds, result.headings, result.inputs, result.lambda2,
              result.formation_error]
    if result.speed_estimates is not None:
        arrays.append(result.speed_estimates)
    return all(bool(np.all(np.isfinite(a))) for a in arrays)


def _observer_metrics(result) -> dict:
    err = result.speed_estimation_error()
    if err is None:
        return {"speed_est_time": float("nan"), "speed_est_rms": float("nan"),
                "speed_est_max": float("nan")}
    st = result.observer_stats()
    return {"speed_est_time": convergence_time(result.t, np.abs(err), 1e-3),
            "speed_est_rms": st["rms_all"], "speed_est_max": st["max_abs_all"]}
