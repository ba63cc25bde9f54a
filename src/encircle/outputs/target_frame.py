"""A run seen from the target: the UAVs' paths in the target's frame.

The frame is centred on the target and, for a rotating formation (``formation.orbit_rate``,
:mod:`encircle.model.orbit`), turns with the slots, so that each slot is a fixed point
``P_i(0)`` and each UAV's path is its approach to it (for fixed slots the frame only
translates). A world-frame plot of a standoff orbit is a braid of loops; here the
formation's convergence reads at a glance: the paths end on the slots. The dotted circles
are the slots' radii (the standoff distances), the star the target.
"""

from __future__ import annotations

import numpy as np
from matplotlib.lines import Line2D
from matplotlib.patches import Circle

from encircle.model.orbit import target_frame
from encircle.outputs.figure import new_figure, run_title, styled
from encircle.outputs.style import TARGET_COLOR, TARGET_NAME, uav_color, uav_name

__all__ = ["plot_target_frame", "target_frame_legend", "fig_target_frame"]

#: above this many UAVs, no per-UAV key and thinner lines (as the world-frame plot)
_MAX_KEYED = 12


def plot_target_frame(ax, result, *, t_max=None):
    """Draw ``result``'s UAV paths in the target's frame into ``ax`` (module docstring):
    start (open) and end (filled) markers, the slots ``P_i(0)`` as crosses in each UAV's
    colour, the slots' radii as dotted circles; up to ``t_max`` s (default: the whole run)."""
    t = result.t
    k = len(t) if t_max is None else max(1, int(np.searchsorted(t, t_max, side="right")))
    rate = result.orbit_rate
    Q = target_frame(result.positions[:k], t[:k], rate)
    n = result.n
    many = n > _MAX_KEYED
    off = np.asarray(result.offsets, float)
    for r in np.unique(np.round(np.hypot(off[:, 0], off[:, 1]), 6)):
        if r > 0:
            ax.add_patch(Circle((0.0, 0.0), r, fill=False, ec="0.75", lw=0.6, ls=":", zorder=1))
    for i in range(n):
        ax.plot(Q[:, i, 0], Q[:, i, 1], color=uav_color(i), lw=0.5 if many else 1.0, zorder=2)
        if not many:
            ax.plot(*Q[0, i], "o", mfc="white", mec=uav_color(i), ms=5, mew=1.2, zorder=5)
            ax.plot(*Q[-1, i], "o", color=uav_color(i), ms=4.5, zorder=5)
            ax.plot(*off[i], "x", color=uav_color(i), ms=8, mew=1.4, zorder=4)
    if many:
        ax.plot(off[:, 0], off[:, 1], "x", color="0.3", ms=3, mew=0.6, zorder=4)
    ax.plot(0.0, 0.0, "*", color=TARGET_COLOR, ms=11, zorder=6)
    ax.set_xlabel("along x' (m)" if rate != 0.0 else "x - x_t (m)")
    ax.set_ylabel("along y' (m)" if rate != 0.0 else "y - y_t (m)")
    ax.set_aspect("equal", adjustable="datalim")
    frame = (f"the target's frame, turning with the slots at {rate:.3g} rad/s "
             f"(one orbit in {2 * np.pi / abs(rate):.0f} s)" if rate != 0.0
             else "the target's frame (translating with it)")
    ax.set_title(frame, loc="left", fontsize=9)


def target_frame_legend(result):
    """``(handles, labels)`` of :func:`plot_target_frame`, for a legend beside the axes."""
    n = result.n
    handles = [Line2D([], [], ls="", marker="*", color=TARGET_COLOR, ms=10)]
    labels = [TARGET_NAME]
    if n <= _MAX_KEYED:
        handles += [Line2D([], [], color=uav_color(i), lw=1.1) for i in range(n)]
        labels += [uav_name(i) for i in range(n)]
        handles += [Line2D([], [], ls="", marker="o", mfc="white", mec="0.3", ms=5),
                    Line2D([], [], ls="", marker="o", color="0.3", ms=4.5)]
        labels += ["start", "end"]
    handles += [Line2D([], [], ls="", marker="x", color="0.3", ms=7, mew=1.2),
                Line2D([], [], color="0.6", lw=0.8, ls=":")]
    labels += ["slots P_i", "standoff radius"]
    return handles, labels


@styled
def fig_target_frame(result, *, t_max=None):
    """The figure of :func:`plot_target_frame`, its key to the right and the run's title."""
    fig = new_figure((7.5, 5.6))
    ax = fig.subplots()
    plot_target_frame(ax, result, t_max=t_max)
    fig.legend(*target_frame_legend(result), loc="outside right center", fontsize=7.5)
    title = run_title(result, width=100)
    if title:
        fig.suptitle(title, fontsize=8.5, x=0.99, ha="right")
    return fig
