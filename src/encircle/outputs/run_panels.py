"""The panels of a run: axes-level drawing functions, one quantity of one run each.

Each takes a matplotlib Axes (two for the paired panels) and a
:class:`~encircle.run.result.Result` and draws into it, never creating a figure: the
per-run figures (:mod:`encircle.outputs.run_figures`), the observer figure of the paper
(:mod:`encircle.outputs.paper_figures`) and the large-swarm figures
(:mod:`encircle.outputs.swarm_plots`) compose them. Every UAV keeps its colour and name
(:mod:`encircle.outputs.style`); time axes may be split at the end of the transient
(:mod:`encircle.outputs.time_axes`); headings are drawn unwrapped, in multiples of pi/2.
Above :data:`MAX_LEGEND_UAVS` UAVs there is no per-UAV legend and the lines get thinner.
"""

from __future__ import annotations

import numpy as np
from matplotlib.lines import Line2D
from matplotlib.patches import Polygon

from encircle.measure.metrics import convergence_time
from encircle.outputs.style import (
    TARGET_COLOR,
    TARGET_NAME,
    tau_color,
    tau_label,
    uav_color,
    uav_name,
)
from encircle.outputs.ticks import log_ticks, pi_ticks
from encircle.outputs.time_axes import time_axis
from encircle.run.describe import law_text

__all__ = [
    "MAX_LEGEND_UAVS",
    "trajectory_legend",
    "plot_trajectories",
    "plot_inputs",
    "plot_speed_heading",
    "mark_convergence",
    "plot_errors",
    "plot_lambda2",
    "plot_speed_estimates",
]

#: above this many UAVs, no per-UAV legend and no start/end markers
MAX_LEGEND_UAVS = 12


def _line_width(n, base=1.0):
    """Line width of one UAV's curve: thinner as the UAVs get many."""
    return base if n <= MAX_LEGEND_UAVS else max(0.25, base * (MAX_LEGEND_UAVS / n) ** 0.5)


def trajectory_legend(result, formation=True):
    """The key of :func:`plot_trajectories`: ``(handles, labels)`` of the target, each UAV
    (up to :data:`MAX_LEGEND_UAVS`), the start and end markers and, with ``formation``, the
    desired slots; for a legend placed by the figure (outside the axes)."""
    n = result.n
    handles = [Line2D([], [], color=TARGET_COLOR, lw=1.6)]
    labels = [TARGET_NAME]
    if n <= MAX_LEGEND_UAVS:
        handles += [Line2D([], [], color=uav_color(i), lw=1.1) for i in range(n)]
        labels += [uav_name(i) for i in range(n)]
        handles += [Line2D([], [], ls="", marker="o", mfc="white", mec="0.3", ms=5),
                    Line2D([], [], ls="", marker="o", color="0.3", ms=4.5)]
        labels += ["start", "end"]
    if formation:
        handles.append(Line2D([], [], ls="", marker="x", color="0.3", ms=5, mew=0.8))
        labels.append("desired slots (end)")
    return handles, labels


def plot_trajectories(ax, result, *, formation=True, legend=True, t_max=None):
    """UAV and target paths in the plane, start (open) and end (filled) markers.

    Parameters
    ----------
    ax : matplotlib Axes
    result : Result
    formation : bool
        Draw the final formation polygon and the desired slots ``p_t + P_i`` at the end.
    legend : bool
        Draw the key (:func:`trajectory_legend`) inside the axes, where it covers the
        fewest points; False when the figure places it outside.
    t_max : float, optional
        Draw up to this time (default: the whole run).
    """
    t = result.t
    k = len(t) if t_max is None else int(np.searchsorted(t, t_max, side="right"))
    P = result.positions[:k]
    n = result.n
    ax.plot(P[:, n, 0], P[:, n, 1], color=TARGET_COLOR, lw=1.6, label=TARGET_NAME)
    many = n > MAX_LEGEND_UAVS
    for i in range(n):
        ax.plot(P[:, i, 0], P[:, i, 1], color=uav_color(i), lw=0.5 if many else 1.1,
                label=None if many else uav_name(i))
        if not many:
            ax.plot(*P[0, i], "o", mfc="white", mec=uav_color(i), ms=5, mew=1.2, zorder=5)
            ax.plot(*P[-1, i], "o", color=uav_color(i), ms=4.5, zorder=5)
    ax.plot(*P[0, n], "*", color=TARGET_COLOR, mfc="white", ms=9, zorder=6)
    ax.plot(*P[-1, n], "*", color=TARGET_COLOR, ms=9, zorder=6)
    if formation:
        slots = P[-1, n] + result.slots()[k - 1]  # P_i(t) at the end (rotating slots turn)
        ax.add_patch(Polygon(P[-1, :n], closed=True, fill=False, ec="0.4", lw=0.7, ls=":"))
        ax.plot(slots[:, 0], slots[:, 1], "x", color="0.3", ms=5, mew=0.8, zorder=4)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_aspect("equal", adjustable="datalim")
    if legend:
        ax.legend(*trajectory_legend(result, formation), loc="best", ncols=2, fontsize=7.5)


def plot_inputs(ax_dv, ax_dphi, result, *, symlog=True, ylims=None, t_max=None, t_split=None):
    """Applied inputs ``v'`` (m/s^2) and ``phi'`` (rad/s) of every UAV against time.

    ``symlog`` uses a symmetric log axis (linear within +-1) so that peaks of order
    1000 m/s^2 and the steady tracking inputs of order 0.1 are both readable; ``ylims``
    ``((lo, hi), (lo, hi))`` fixes the limits (to compare runs); ``t_split`` splits the
    time axis at the end of the transient
    (:func:`~encircle.outputs.time_axes.split_time_axis`).
    """
    t = result.t
    lw = _line_width(result.n)
    for i in range(result.n):
        ax_dv.plot(t, result.inputs[:, i, 0], color=uav_color(i), lw=lw, label=uav_name(i))
        ax_dphi.plot(t, result.inputs[:, i, 1], color=uav_color(i), lw=lw)
    ax_dv.set_ylabel("v′ (m/s²)")
    ax_dphi.set_ylabel("φ′ (rad/s)")
    ax_dv.set_xlabel("t (s)")
    ax_dphi.set_xlabel("t (s)")
    t_hi = t[-1] if t_max is None else t_max
    units = ("m/s²", "rad/s")
    names = ("|v′|", "|φ′|")
    for k, ax in enumerate((ax_dv, ax_dphi)):
        if symlog:
            ax.set_yscale("symlog", linthresh=1.0 if k == 0 else 0.1, linscale=0.6)
            log_ticks(ax)
        if ylims is not None:
            ax.set_ylim(*ylims[k])
        if t_split is not None and t_max is None:
            time_axis(ax, t, t_split=t_split)
        else:
            # peaks often sit at t = 0 (the initial error); start the axis a little before
            ax.set_xlim(t[0] - 0.02 * (t_hi - t[0]), t_hi)
        u = result.inputs[..., k]
        j, i = np.unravel_index(np.argmax(np.abs(u)), u.shape)
        ax.plot(t[j], u[j, i], "v" if u[j, i] > 0 else "^", color=uav_color(i), ms=5,
                zorder=6, clip_on=False)
        ax.annotate(f"peak {names[k]} = {abs(u[j, i]):.4g} {units[k]} ({uav_name(i)}, "
                    f"t = {t[j]:.1f} s)", xy=(0.99, 0.04 if u[j, i] > 0 else 0.96),
                    xycoords="axes fraction", ha="right", va="bottom" if u[j, i] > 0 else "top",
                    fontsize=7.2, color="0.25")


def plot_speed_heading(ax_v, ax_phi, result, *, t_max=None, t_split=None):
    """Speeds (with the bounds ``v_min``, ``v_max``) and headings of UAVs and target.

    Headings are drawn unwrapped (continuous, in multiples of pi/2), each UAV's shifted by
    whole turns so that it ends next to the target's."""
    t = result.t
    n = result.n
    vmin, vmax = result.params.get("v_min"), result.params.get("v_max")
    lines = []
    for b in (vmin, vmax):  # a mixed fleet's per-UAV bounds: a line at each distinct value
        lines += [] if b is None else [float(x) for x in np.atleast_1d(b) if x is not None]
    for b in sorted(set(lines)):
        if np.isfinite(b):
            ax_v.axhline(b, color="0.5", lw=0.8, ls=(0, (4, 3)))
    if isinstance(vmin, (list, tuple)) or isinstance(vmax, (list, tuple)):
        vmin = None if vmin is None else float(np.min(vmin))
        vmax = None if vmax is None else float(np.max(vmax))
    ax_v.plot(t, result.speeds[:, n], color=TARGET_COLOR, lw=1.4, label=TARGET_NAME)
    heads_t = np.unwrap(result.headings[:, n])
    ax_phi.plot(t, heads_t, color=TARGET_COLOR, lw=1.4)
    for i in range(n):
        ax_v.plot(t, result.speeds[:, i], color=uav_color(i), lw=_line_width(n),
                  label=uav_name(i))
        # headings are continuous (unwrapped); shift each by whole turns so that it ends
        # next to the target's: a UAV that turned once more is not drawn 2 pi away
        h = result.headings[:, i]
        h = h - 2 * np.pi * np.round((h[-1] - heads_t[-1]) / (2 * np.pi))
        ax_phi.plot(t, h, color=uav_color(i), lw=_line_width(n))
    if vmin is not None and vmax is not None:
        pad = 0.1 * (vmax - vmin)
        ax_v.set_ylim(vmin - pad, vmax + pad)
        ax_v.text(1.0, vmax, "vₘₐₓ ", transform=ax_v.get_yaxis_transform(),
                  ha="right", va="bottom", fontsize=7, color="0.35")
        ax_v.text(1.0, vmin, "vₘᵢₙ ", transform=ax_v.get_yaxis_transform(),
                  ha="right", va="top", fontsize=7, color="0.35")
    ax_v.set_ylabel("v (m/s)")
    ax_phi.set_ylabel("φ (rad, unwrapped)")
    pi_ticks(ax_phi)
    for ax in (ax_v, ax_phi):
        ax.set_xlabel("t (s)")
        time_axis(ax, t, t_max, t_split)


def mark_convergence(ax, t, err, threshold: float, text: str) -> float:
    """Draw the threshold (dotted) and, if the errors ``err (T, n)`` settle below it, the
    convergence time (dashed, annotated with ``text.format(threshold=..., tc=...)``, see
    :func:`encircle.measure.metrics.convergence_time`). Returns that time (NaN if never)."""
    ax.axhline(threshold, color="0.4", lw=0.8, ls=":")
    tc = convergence_time(t, err, threshold)
    if np.isfinite(tc):
        ax.axvline(tc, color="0.4", lw=0.8, ls="--")
        ax.annotate(text.format(threshold=threshold, tc=tc), xy=(tc, threshold),
                    xytext=(6, 8), textcoords="offset points", fontsize=7.5, color="0.25")
    return tc


def plot_errors(ax, result, *, threshold=1.0, log=True, floor=1e-6, t_max=None, t_split=None):
    """Formation errors ``|p_i - p_t - P_i|`` (m) with the convergence threshold and time.

    On the log axis, values below ``floor`` (exact finite-time convergence gives 0) are
    not drawn: the lines end there. That note is a legend entry (a label without a line)
    when the UAVs have a legend (up to :data:`MAX_LEGEND_UAVS`), so that the figure's
    legend, outside the axes, carries it; else a line of text at the foot of the axes.
    """
    t = result.t
    err = result.formation_error
    for i in range(result.n):
        e = np.where(err[:, i] >= floor, err[:, i], np.nan) if log else err[:, i]
        ax.plot(t, e, color=uav_color(i), lw=_line_width(result.n, 1.1), label=uav_name(i))
    if log and np.all(err[-1] < floor):
        finite = (result.params.get("tau") or 0.0) < 0
        if result.n <= MAX_LEGEND_UAVS:  # no line: the label is the note
            ax.plot([], [], ls="none", label=f"lines end below {floor:g} m"
                    + ("\n(finite time: the error\nreaches 0)" if finite else ""))
        else:
            ax.text(0.99, 0.015, f"lines end where the error falls below {floor:g} m"
                    + (" (finite-time convergence: it reaches 0)" if finite else ""),
                    transform=ax.transAxes, ha="right", va="bottom", fontsize=7, color="0.35")
    mark_convergence(ax, t, err, threshold, "converged ({threshold:g} m): {tc:.1f} s")
    if log:
        ax.set_yscale("log")
        log_ticks(ax)
        ax.set_ylim(floor * 0.5, max(float(err.max()) * 2.0, 10 * threshold))
    ax.set_xlabel("t (s)")
    time_axis(ax, t, t_max, t_split)
    ax.set_ylabel("|pᵢ − pₜ − Pᵢ| (m)")


def plot_lambda2(ax, results, *, labels=None, colors=None, reference=None, t_max=None,
                 styles=None, t_split=None):
    """``lambda_2(t)`` of several runs, with an optional reference level (e.g. the final
    square's ``lambda_2``).

    By default a run of the fractional law is coloured and labelled by its ``tau``; a run
    of another law (no ``tau``) by its law (:func:`encircle.run.describe.law_text`) in a
    colour of its own."""
    results = list(results)
    for k, r in enumerate(results):
        tau = r.params.get("tau")
        if tau is None:  # not the fractional law: the law that ran names the line
            c = colors[k] if colors is not None else f"C{k % 10}"
            lab = labels[k] if labels is not None else (law_text(r.params) or f"run {k + 1}")
        else:
            c = colors[k] if colors is not None else tau_color(tau)
            lab = labels[k] if labels is not None else tau_label(tau)
        kw = styles[k] if styles is not None else {}
        ax.plot(r.t, r.lambda2, color=c, label=lab, **{"lw": 1.4, **kw})
    if reference is not None:
        ax.axhline(reference, color=TARGET_COLOR, lw=0.9, ls=(0, (5, 3)),
                   label=f"final square, λ₂ = {reference:.4f}")
    ax.set_xlabel("t (s)")
    if results:
        time_axis(ax, results[0].t, t_max, t_split)
    ax.set_ylabel("λ₂ (algebraic connectivity)")
    ax.set_ylim(bottom=0)


def plot_speed_estimates(ax, result, *, t_max=None, t_split=None):
    """True speeds (solid) and the observer's estimates (dashed) of every UAV."""
    if result.speed_estimates is None:
        raise ValueError("result has no speed estimates (run with an observer)")
    t = result.t
    for i in range(result.n):
        ax.plot(t, result.speeds[:, i], color=uav_color(i), lw=1.2, label=uav_name(i))
        ax.plot(t, result.speed_estimates[:, i], color=uav_color(i), lw=1.2, ls=(0, (3, 2)))
    ax.set_xlabel("t (s)")
    time_axis(ax, t, t_max, t_split)
    ax.set_ylabel("v, v̂ (m/s)")
