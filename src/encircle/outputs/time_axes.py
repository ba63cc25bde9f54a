"""Time axes that give the transient most of their width.

A formation run's interesting part is its transient, often a tenth of the run. A split time
axis draws the run in two linear pieces: :func:`transient_end` finds where the transient
ends (from the convergence time of the runs), :func:`split_time_axis` gives the part before
it :data:`SPLIT_SHARE` of the width, compresses the steady state, marks the change of scale
and states it in the axis label (:func:`split_factor`). :func:`time_axis` is the time axis of
a panel, split or linear.
"""

from __future__ import annotations

import math

import numpy as np
from matplotlib.ticker import FixedLocator, MaxNLocator, NullLocator

from encircle.measure.metrics import convergence_time

__all__ = ["transient_end", "SPLIT_SHARE", "split_factor", "split_time_axis", "time_axis"]


def _nice_ceil(x: float) -> float:
    """The smallest of 1, 2, 2.5, 5 x 10^k that is ``>= x`` (``x > 0``)."""
    k = math.floor(math.log10(x))
    for m in (1.0, 2.0, 2.5, 5.0, 10.0):
        if m * 10.0 ** k >= x * (1 - 1e-12):
            return m * 10.0 ** k
    return 10.0 ** (k + 1)  # pragma: no cover


def transient_end(results, threshold: float = 1.0, factor: float = 1.5):
    """End of the transient of one or several runs, s: where a split time axis changes scale.

    ``factor`` times the latest convergence time (every UAV's formation error below
    ``threshold`` for good, :func:`encircle.measure.metrics.convergence_time`), rounded up to a
    round number, kept within 5 % and 50 % of the run. ``None`` when no run converges or the
    run is too short to be worth splitting.
    """
    if not isinstance(results, (list, tuple)):
        results = [results]
    tcs = [convergence_time(r.t, r.formation_error, threshold) for r in results]
    tcs = [tc for tc in tcs if np.isfinite(tc)]
    if not tcs:
        return None
    t0, t1 = float(results[0].t[0]), float(results[0].t[-1])
    span = t1 - t0
    ts = _nice_ceil(max(factor * (max(tcs) - t0), 0.05 * span)) + t0
    if ts >= t0 + 0.5 * span:
        return None
    return float(ts)


#: share of a split time axis given to the transient
SPLIT_SHARE = 0.6


def split_factor(t0: float, t_split: float, t_end: float, share: float = SPLIT_SHARE) -> float:
    """How many times denser the steady state is drawn than the transient on a split axis."""
    return (share / (t_split - t0)) / ((1.0 - share) / (t_end - t_split))


def split_time_axis(ax, t0: float, t_split: float, t_end: float, *, share: float = SPLIT_SHARE,
                    note: bool = True) -> None:
    """A time axis in two linear pieces: ``[t0, t_split]`` gets ``share`` of the width.

    The transient, where everything happens, is drawn wide and the steady state compressed;
    a grey line marks where the scale changes and (``note``) says by how much. Shared axes
    get the same scale.
    """
    a, b = share / (t_split - t0), (1.0 - share) / (t_end - t_split)

    def fwd(t):
        t = np.asarray(t, float)
        return np.where(t <= t_split, (t - t0) * a, share + (t - t_split) * b)

    def inv(x):
        x = np.asarray(x, float)
        return np.where(x <= share, t0 + x / a, t_split + (x - share) / b)

    ax.set_xscale("function", functions=(fwd, inv))
    ax.set_xlim(t0, t_end)
    lo = MaxNLocator(5, steps=[1, 2, 2.5, 5, 10]).tick_values(t0, t_split)
    hi = MaxNLocator(3, steps=[1, 2, 2.5, 5, 10]).tick_values(t_split, t_end)
    gap = 0.12 * (t_end - t_split)
    ticks = [x for x in lo if t0 - 1e-9 <= x <= t_split + 1e-9]
    ticks += [x for x in hi if t_split + gap < x <= t_end + 1e-9]
    ax.xaxis.set_major_locator(FixedLocator(ticks))
    ax.xaxis.set_minor_locator(NullLocator())
    ax.axvline(t_split, color="0.6", lw=0.9, ls="-", zorder=0.5)
    if note:
        k = split_factor(t0, t_split, t_end, share)
        ax.set_xlabel(f"t (s): linear to {t_split:g} s, then compressed ×{k:.0f}")


def time_axis(ax, t, t_max=None, t_split=None, note=True):
    """The time axis of a panel: linear up to ``t_max``, or split at ``t_split``.

    Parameters
    ----------
    ax : matplotlib Axes
    t : array of float
        The sample times drawn (s); the axis starts at ``t[0]``.
    t_max : float, optional
        End of a linear axis (default: ``t[-1]``). When given, the axis is never split.
    t_split : float, optional
        Without ``t_max`` and strictly inside the run: split the axis there
        (:func:`split_time_axis`); otherwise one linear axis.
    note : bool
        Let a split axis state its change of scale in the axis label.
    """
    t_hi = float(t[-1]) if t_max is None else float(t_max)
    if t_split is not None and t_max is None and t[0] < t_split < t_hi:
        split_time_axis(ax, float(t[0]), float(t_split), t_hi, note=note)
    else:
        ax.set_xlim(t[0], t_hi)
