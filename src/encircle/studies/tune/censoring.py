"""What the optimiser sees of a run that never gets there: a time metric censored at the
horizon, or graded by how far the run still is from the threshold.

``convergence_time`` and ``speed_est_time`` (:data:`~encircle.studies.tune.problem.NEVER_METRICS`)
are NaN for a run whose error never settles below its threshold within the horizon. The
statistics of the tables count such a run as +inf; the optimiser needs a finite number, and
an objective or a constraint on such a metric says which (its ``censoring`` key):

``"horizon"``
    the run's time is its horizon ``t_end`` (the censored time). When no run of any trial
    forms, every trial gets the same value and the same violation: the optimiser has no
    direction.
``"graded"``
    the *graded time* of a run that never got there is

    .. math:: t_g = t_\\mathrm{end} \\, (1 + e_w / e_\\mathrm{thr}),

    with ``e_w`` the run's windowed error (``window_rms_error``, the RMS of the largest
    formation error over the final window before the horizon, for ``convergence_time``;
    ``speed_est_rms`` for ``speed_est_time``) and ``e_thr`` the threshold the time waits
    for (the base's ``convergence_threshold``; 1e-3 m/s for the speed estimates). A run that
    got there keeps its time (``<= t_end``), so the graded time orders every converged run
    before every run that did not, and these by how far they still are from forming: a
    violation that keeps shrinking as a run gets closer to forming. A run without a
    windowed error (every UAV dropped out) gets ``t_end``, as censored. (A design of this
    package, not of the paper: an order-preserving extension of the censored time, so that
    the constrained domination the samplers use, Deb 2000, "An efficient constraint
    handling method for genetic algorithms", Comput. Methods Appl. Mech. Eng. 186, which
    ranks infeasible trials by their total violation, can rank trials none of whose runs
    form.)

A run that got there has the same value either way, so a feasible trial, the Pareto table
and ``best/`` do not depend on the choice; only what the search sees of the other trials
does. The default is ``"graded"`` for a constraint, ``"horizon"`` for an objective (as
before graded times existed).
"""

from __future__ import annotations

import numpy as np

__all__ = ["CENSORING", "GRADED_BY", "SPEED_EST_THRESHOLD", "default_censoring",
           "graded_time", "horizon_time"]

#: the ways a never-converged run's time is shown to the optimiser
CENSORING = ("horizon", "graded")

#: the speed-estimate error ``speed_est_time`` waits for, m/s (:mod:`encircle.measure.metrics`)
SPEED_EST_THRESHOLD = 1e-3

#: time metric -> (the windowed error behind it, its threshold; None: the base's
#: ``convergence_threshold``)
GRADED_BY = {"convergence_time": ("window_rms_error", None),
             "speed_est_time": ("speed_est_rms", SPEED_EST_THRESHOLD)}


def default_censoring(kind: str) -> str:
    """The censoring of a time metric in an ``"objective"`` or a ``"constraint"``."""
    return "graded" if kind == "constraint" else "horizon"


def horizon_time(times, horizons) -> np.ndarray:
    """``times (k,)`` with NaN (never got there) replaced by the run's horizon ``(k,)``."""
    t = np.asarray(times, dtype=float)
    return np.where(np.isnan(t), np.asarray(horizons, dtype=float), t)


def graded_time(times, errors, horizons, threshold: float) -> np.ndarray:
    """The graded times ``t_end (1 + e_w / e_thr)`` of the runs that never got there
    (``times`` NaN), the times themselves otherwise (all ``(k,)``; ``errors`` the windowed
    errors ``e_w``, ``threshold`` ``e_thr > 0``). A NaN error counts as 0 (the horizon)."""
    t = np.asarray(times, dtype=float)
    e = np.asarray(errors, dtype=float)
    h = np.asarray(horizons, dtype=float)
    rel = np.where(np.isnan(e), 0.0, np.maximum(e, 0.0) / float(threshold))
    return np.where(np.isnan(t), h * (1.0 + rel), t)
