"""How hard a run flies its airframes: the time on each input limit and the peak roll rate.

The one definition both :func:`encircle.measure.metrics.metrics` (from a Result) and the
batch path (:mod:`encircle.run.batch_metrics`, from the engine's arrays) call, so their
numbers are the same by construction.

- ``time_on_turn_limit``: the largest over UAVs of the fraction of the run's duration during
  which the applied turn rate sits on its limit, ``|phi'_i| >= (1 - ON_LIMIT) l_i`` with
  ``l_i = min(max_turn_rate, g tan(max_bank) / v_i)`` at the sample's speed
  (:func:`encircle.model.dynamics.turn_limit`); 0 without a limit;
- ``time_on_accel_limit``: the same for ``|v'_i| >= (1 - ON_LIMIT) max_accel``;
- ``peak_roll_rate``: the largest rate of change of the bank of a coordinated level turn,
  ``b_i = atan(v_i phi'_i / g)`` (:func:`encircle.model.dynamics.bank_angle`), between
  consecutive samples, ``|b_i(t_k+1) - b_i(t_k)| / max(t_k+1 - t_k, Ts)``. Under a
  zero-order hold (``controller.sample_period = Ts``) the bank command changes once per
  sample, a step that the aircraft rolls through within the sample period: the step over
  ``Ts`` is the roll rate it needs (an output grid finer than ``Ts`` would otherwise divide a
  step by the grid's spacing). With continuous control ``Ts = 0``: the finite difference.

A fraction of the run is a trapezoidal time mean over the output grid (as
``time_in_formation``), so a limit met at every sample counts 1, at none 0.
"""

from __future__ import annotations

import math

import numpy as np

from encircle.model.dynamics import GRAVITY

__all__ = ["AIRFRAME_METRICS", "ON_LIMIT", "airframe_metrics", "turn_limits", "limit_fractions"]

#: name -> (unit, description) of the metrics of :func:`airframe_metrics`
AIRFRAME_METRICS: dict[str, tuple[str, str]] = {
    "time_on_turn_limit": (
        "1", "largest over UAVs of the fraction of the run's duration during which the "
             "applied turn rate |phi'| is on its limit min(uav.max_turn_rate, g "
             "tan(uav.max_bank) / v) (0: no limit, or never on it)"),
    "time_on_accel_limit": (
        "1", "largest over UAVs of the fraction of the run's duration during which the "
             "applied |v'| is on uav.max_accel (0: no limit, or never on it)"),
    "peak_roll_rate": (
        "rad s-1", "peak rate of change of the bank angle atan(v phi' / g) of the applied "
                   "inputs, between consecutive samples (under a sample period Ts, a change "
                   "spread over at least Ts)"),
}

#: a relative margin: an input within it of its limit is on the limit (the engine clips to
#: the limit itself; the margin absorbs the last bit of ``tan`` and of the division)
ON_LIMIT = 1e-9


def _limit(value):
    """A limit as a run's params record it (None: no limit) as a float (``inf``); a per-UAV
    list (a mixed fleet, :class:`~encircle.model.dynamics.UAVModel`) as an array ``(n,)``,
    which broadcasts along the UAV axis."""
    if isinstance(value, (list, tuple, np.ndarray)):
        return np.array([math.inf if x is None else float(x) for x in value])
    return math.inf if value is None else float(value)


def turn_limits(speeds: np.ndarray, max_turn_rate, max_bank) -> np.ndarray:
    """The turn-rate limit at each speed, ``min(max_turn_rate, g tan(max_bank) / v)``
    (:func:`encircle.model.dynamics.turn_limit` over an array; ``max_bank`` of ``pi/2`` or
    more, or None, is no bank limit)."""
    v = np.asarray(speeds, float)
    mt, mb = _limit(max_turn_rate), _limit(max_bank)
    if np.ndim(mt) > 0 or np.ndim(mb) > 0:  # per UAV: UAV i's own limits (last axis)
        mt, mb = np.broadcast_to(mt, v.shape[-1:]), np.broadcast_to(mb, v.shape[-1:])
        lim = np.broadcast_to(mt, v.shape).copy()
        banked = mb < 0.5 * math.pi
        with np.errstate(divide="ignore"):
            bank = GRAVITY * np.tan(np.where(banked, mb, 0.0)) / v
        return np.where(banked & (v > 0.0) & (bank < mt), bank, lim)
    lim = np.full(v.shape, mt)
    if mb < 0.5 * math.pi:
        with np.errstate(divide="ignore"):
            bank = GRAVITY * math.tan(mb) / v
        lim = np.where((v > 0.0) & (bank < mt), bank, lim)
    return lim


def _on_limits(v, u, max_accel, max_turn_rate, max_bank):
    """``(T, n)`` masks: the applied turn rate on its limit, the applied ``|v'|`` on its."""
    lim = turn_limits(v, max_turn_rate, max_bank)
    on_turn = np.isfinite(lim) & (np.abs(u[..., 1]) >= (1.0 - ON_LIMIT) * lim)
    acc = _limit(max_accel)
    if np.ndim(acc) == 0:
        on_acc = np.zeros(v.shape, dtype=bool) if math.isinf(acc) else (
            np.abs(u[..., 0]) >= (1.0 - ON_LIMIT) * acc)
    else:
        on_acc = np.isfinite(acc) & (np.abs(u[..., 0]) >= (1.0 - ON_LIMIT) * acc)
    return on_turn, on_acc


def limit_fractions(t: np.ndarray, speeds: np.ndarray, inputs: np.ndarray, max_accel=None,
                    max_turn_rate=None, max_bank=None) -> tuple[np.ndarray, np.ndarray]:
    """Each UAV's fraction of the run on its turn limit and on its acceleration limit,
    ``(n,)`` each (:func:`airframe_metrics` reports their largest); arguments as there, a
    limit one number or one per UAV."""
    t = np.ascontiguousarray(t, float)
    v = np.ascontiguousarray(speeds, float)
    on_turn, on_acc = _on_limits(v, np.ascontiguousarray(inputs, float), max_accel,
                                 max_turn_rate, max_bank)
    return _fractions(t, on_turn), _fractions(t, on_acc)


def _fractions(t: np.ndarray, on: np.ndarray) -> np.ndarray:
    """The trapezoidal time mean of each column of ``on (T, n)`` over ``t``."""
    if t.size < 2 or not t[-1] > t[0]:
        return on[-1].astype(float)
    dt = np.diff(t)
    f = on.astype(float)
    return ((f[1:] + f[:-1]) * (0.5 * dt)[:, None]).sum(axis=0) / (t[-1] - t[0])


def _time_fraction(t: np.ndarray, on: np.ndarray) -> float:
    """The largest over columns of the trapezoidal time mean of ``on (T, n)`` over ``t``."""
    if t.size < 2 or not t[-1] > t[0]:
        return float(np.max(on[-1])) if on.size else 0.0
    dt = np.diff(t)
    f = on.astype(float)
    per = ((f[1:] + f[:-1]) * (0.5 * dt)[:, None]).sum(axis=0) / (t[-1] - t[0])
    return float(per.max()) if per.size else 0.0


def airframe_metrics(t: np.ndarray, speeds: np.ndarray, inputs: np.ndarray, max_accel=None,
                     max_turn_rate=None, max_bank=None, sample_period=0.0) -> dict:
    """The metrics of :data:`AIRFRAME_METRICS` of one run (see the module's text).

    Parameters
    ----------
    t : (T,) s
    speeds : (T, n) the UAVs' speeds, m/s
    inputs : (T, n, 2) the applied ``[v', phi']``
    max_accel, max_turn_rate, max_bank : the run's ``uav`` limits (None or ``inf``: none),
        each one number or a list of one per UAV (a mixed fleet: UAV i against its own)
    sample_period : the control period ``Ts``, s (0 or None: continuous control)
    """
    # contiguous copies: numpy's vector loops see the same layout on both paths (a strided
    # view and a contiguous array may round a transcendental differently)
    t = np.ascontiguousarray(t, float)
    v = np.ascontiguousarray(speeds, float)
    u = np.ascontiguousarray(inputs, float)
    on_turn, on_acc = _on_limits(v, u, max_accel, max_turn_rate, max_bank)
    ts = float(sample_period or 0.0)
    if t.size > 1:
        bank = np.arctan(v * u[..., 1] / GRAVITY)
        span = np.maximum(np.diff(t), ts)
        roll = float(np.max(np.abs(np.diff(bank, axis=0)) / span[:, None]))
    else:
        roll = 0.0
    return {"time_on_turn_limit": _time_fraction(t, on_turn),
            "time_on_accel_limit": _time_fraction(t, on_acc),
            "peak_roll_rate": roll}
