"""The figures of one run, and of several runs compared: Figs. 6-12 of the paper and the
standard per-run plots.

:func:`fig_run` is the four-panel figure of a run (:meth:`encircle.run.result.Result.plot`,
Figs. 6-10): (a) trajectories (b) inputs (c) speed, heading (d) position errors;
:func:`fig_lambda2` draws ``lambda_2(t)`` of several runs (Figs. 11-12); :func:`plot_run`
writes the standard per-run plots of one Result, one file per quantity (used by
``encircle run``), and for a swarm (more than
:data:`~encircle.outputs.style.SWARM_UAVS` UAVs) the swarm figures instead
(:mod:`encircle.outputs.swarm_plots`: dots coloured by their error, error quantiles),
since a thousand lines say nothing. All compose the panels of
:mod:`encircle.outputs.run_panels`; their time axes give the transient most of the width
(:mod:`encircle.outputs.time_axes`).
"""

from __future__ import annotations

from pathlib import Path

from matplotlib.figure import Figure

from encircle.outputs.figure import new_figure, panel_title, run_title, save_figure, styled, suptitle
from encircle.outputs.run_panels import (
    MAX_LEGEND_UAVS,
    trajectory_legend,
    plot_errors,
    plot_inputs,
    plot_lambda2,
    plot_speed_estimates,
    plot_speed_heading,
    plot_trajectories,
)
from encircle.outputs.style import SWARM_UAVS
from encircle.outputs.target_frame import fig_target_frame
from encircle.outputs.time_axes import transient_end

__all__ = ["run_input_limits", "fig_run", "fig_lambda2", "RUN_PLOTS", "SWARM_RUN_PLOTS",
           "plot_run"]


def run_input_limits(results, margin=1.5):
    """Common symlog limits ``((lo, hi), (lo, hi))`` over runs for
    :func:`~encircle.outputs.run_panels.plot_inputs`."""
    lims = []
    for k in range(2):
        lo = min(float(r.inputs[..., k].min()) for r in results)
        hi = max(float(r.inputs[..., k].max()) for r in results)
        lims.append((min(lo * margin, -1.0), max(hi * margin, 1.0)))
    return tuple(lims)


@styled
def fig_run(result, *, title=None, input_limits=None, t_max=None, threshold=1.0,
            t_split="auto", label=None) -> Figure:
    """Figs. 6-10: (a) trajectories, (b) inputs, (c) speed and heading, (d) errors.

    One key for the four panels sits below them (the agents, the markers and panel (d)'s
    note), where it covers no curve.

    Parameters
    ----------
    result : Result
    title : str, optional
        Figure title (default: the run's name, the law that ran with its parameters and the
        conditions that were not ideal, :func:`~encircle.outputs.figure.run_title`).
    input_limits : ((lo, hi), (lo, hi)), optional
        Fixed limits of the two input axes (see :func:`run_input_limits`), so that runs
        with different ``tau`` can be compared by eye.
    t_max : float, optional
        Time range of panels (b)-(d) (linear axis).
    threshold : float
        Convergence threshold (m) marked in (d).
    t_split : float, "auto" or None
        Without ``t_max``: the time axes of (b)-(d) change scale here, so that the transient
        gets most of the width (:func:`~encircle.outputs.time_axes.split_time_axis`);
        ``"auto"``: :func:`~encircle.outputs.time_axes.transient_end` of the run; None: one
        linear axis.
    """
    if t_split == "auto":
        t_split = transient_end(result, threshold)
    fig = new_figure((11.5, 7.9))  # the key takes a row below the panels
    top, bottom = fig.subfigures(2, 1, height_ratios=[1.0, 1.0])
    sa, sb = top.subfigures(1, 2, width_ratios=[1.15, 1.0])
    sc, sd = bottom.subfigures(1, 2, width_ratios=[1.15, 1.0])
    ax_a = sa.subplots()
    plot_trajectories(ax_a, result, legend=False)
    panel_title(ax_a, "a", "trajectories in Cartesian coordinates")
    ax_dv, ax_dphi = sb.subplots(2, 1, sharex=True)
    plot_inputs(ax_dv, ax_dphi, result, ylims=input_limits, t_max=t_max, t_split=t_split)
    ax_dv.label_outer()
    panel_title(ax_dv, "b", "control inputs u = [v′, φ′] (symlog axes)")
    ax_v, ax_phi = sc.subplots(2, 1, sharex=True)
    plot_speed_heading(ax_v, ax_phi, result, t_max=t_max, t_split=t_split)
    ax_v.label_outer()
    panel_title(ax_v, "c", "speed and heading")
    ax_d = sd.subplots()
    plot_errors(ax_d, result, threshold=threshold, t_max=t_max, t_split=t_split)
    panel_title(ax_d, "d", "position errors to the desired slots")
    # one key for the four panels, below them: inside any axes it would cover curves
    handles, labels = trajectory_legend(result)
    names = set(result.agent_names)
    for h, lab in zip(*ax_d.get_legend_handles_labels()):
        if lab not in names:  # panel (d)'s note, a label without a line
            handles.append(h)
            labels.append("(d) " + " ".join(lab.split()))
    fig.legend(handles, labels, loc="outside lower center", fontsize=7.5,
               ncols=min(len(labels), 9))
    if title is None:
        title = run_title(result)
    suptitle(fig, label, title)
    return fig


@styled
def fig_lambda2(results, *, reference=None, title=None, t_max=None, labels=None,
                colors=None, t_split="auto", label=None) -> Figure:
    """Figs. 11-12: ``lambda_2(t)`` for several runs (default colour: by ``tau``).

    Parameters
    ----------
    results : sequence of Result
    reference : float, optional
        Level drawn as a dashed line (the final square's ``lambda_2``).
    t_max : float, optional
        Time range (s), one linear axis.
    t_split : float, "auto" or None
        Without ``t_max``: the whole run on a split time axis whose first part, up to
        ``t_split``, is the transient (:func:`~encircle.outputs.time_axes.split_time_axis`);
        ``"auto"``: :func:`~encircle.outputs.time_axes.transient_end` of the runs.
    """
    results = list(results)
    if t_split == "auto":
        t_split = transient_end(results) if results else None
    fig = new_figure((7.4, 4.4))
    ax = fig.subplots()
    plot_lambda2(ax, results, labels=labels, colors=colors, reference=reference, t_max=t_max,
                 t_split=t_split)
    # the legend below the axes: the curves converge to the reference at the upper right
    fig.legend(*ax.get_legend_handles_labels(), loc="outside lower center",
               ncols=min(6, len(results) + (reference is not None)), fontsize=7.8)
    if title or label:
        ax.set_title(f"{label}: {title}" if label and title else (title or label), loc="left")
    return fig


@styled
def _lambda2_alone(ax, result, **kw):
    plot_lambda2(ax, [result], labels=["λ₂(t)"], colors=["k"], **kw)


#: the per-run plots against time: kind -> (axes, figure height, drawing function, title)
_TIME_PLOTS = {
    "inputs": (2, 4.8, plot_inputs, "Control inputs u = [v′, φ′]"),
    "speed_heading": (2, 4.8, plot_speed_heading, "Speed and heading"),
    "errors": (1, 4.2, plot_errors, "Position errors"),
    "lambda2": (1, 4.2, _lambda2_alone, "Algebraic connectivity λ₂(t)"),
    "speed_estimates": (1, 4.2, plot_speed_estimates,
                        "Speeds v (solid) and observer estimates v̂ (dashed)"),
}


def _single(kind, result, t_max=None):
    # the transient gets most of each time axis unless a range is asked for
    ts = transient_end(result) if t_max is None else None
    if kind == "target_frame":  # the run seen from the target (rotating slots stand still)
        return fig_target_frame(result, t_max=t_max)
    if kind == "trajectories":
        fig = new_figure((7.5, 4.6))
        ax = fig.subplots()
        plot_trajectories(ax, result, legend=False)
        ax.set_title("Trajectories", loc="left")
        fig.legend(*trajectory_legend(result), loc="outside right center", fontsize=7.5)
        return _named(fig, result)
    if kind not in _TIME_PLOTS:
        raise ValueError(f"unknown plot kind {kind!r}")
    rows, height, draw, title = _TIME_PLOTS[kind]
    fig = new_figure((7.8, height))
    axes = fig.subplots(rows, 1, sharex=True, squeeze=False)[:, 0]
    draw(*axes, result, t_max=t_max, t_split=ts)
    a = axes[0]
    if rows > 1:
        a.label_outer()
    a.set_title(title, loc="left")
    # legends outside the axes, to the right: nothing inside to collide with the notes
    if result.n <= MAX_LEGEND_UAVS or kind == "lambda2":
        fig.legend(*a.get_legend_handles_labels(), loc="outside right center", fontsize=7.5)
    return _named(fig, result)


def _named(fig, result):
    title = run_title(result, width=100)
    if title:
        fig.suptitle(title, fontsize=8.5, x=0.99, ha="right")
    return fig


#: the per-run plots written by :func:`plot_run`, in order
RUN_PLOTS = ("trajectories", "inputs", "speed_heading", "errors", "lambda2")
#: the per-run plots of a swarm (more than ``SWARM_UAVS`` UAVs) written by :func:`plot_run`
SWARM_RUN_PLOTS = ("snapshots", "errors_lambda2")


def _swarm(kind, result, t_max=None):
    """A swarm's standard plot: target-centred snapshots coloured by the formation error,
    or the error quantiles and ``lambda_2`` (:mod:`encircle.outputs.swarm_plots`)."""
    import numpy as np

    from encircle.outputs.swarm_plots import fig_swarm_run, fig_swarm_snapshot

    t = result.t
    k = len(t) if t_max is None else max(1, int(np.searchsorted(t, t_max, side="right")))
    t_end = float(t[k - 1])
    ts = transient_end(result) if t_max is None else None
    if kind == "snapshots":
        # the start, the end of the transient (or the middle) and the end
        mid = ts if ts is not None and t[0] < ts < t_end else 0.5 * (t[0] + t_end)
        fig = fig_swarm_snapshot(result, [float(t[0]), float(mid), t_end],
                                 title=run_title(result, width=110))
    elif kind == "errors_lambda2":
        ref = None
        R, sigma = result.params.get("R"), result.params.get("sigma")
        if R is not None and sigma is not None:
            from encircle.engine.connectivity import lambda2_positions

            # the ideal formation: every UAV in its slot around the target
            ideal = np.vstack([result.offsets, np.zeros((1, 2))])
            ref = lambda2_positions(ideal, float(R), float(sigma))[0]
        fig = fig_swarm_run(result, reference=ref, t_split=ts,
                            title=run_title(result, width=100))
    else:
        raise ValueError(f"unknown swarm plot kind {kind!r}")
    return fig


def plot_run(result, out_dir, formats=("png",), dpi=150, t_max=None) -> list[Path]:
    """Write the standard per-run plots of ``result`` into ``out_dir``.

    Files: ``trajectories``, ``inputs``, ``speed_heading``, ``errors``, ``lambda2`` and,
    when the run had an observer, ``speed_estimates``, and for a rotating formation
    ``target_frame`` (:mod:`encircle.outputs.target_frame`); one file per format each. A swarm,
    more than :data:`~encircle.outputs.style.SWARM_UAVS` UAVs, gets the swarm figures
    instead (:data:`SWARM_RUN_PLOTS`): ``snapshots`` (the UAVs around the target at the
    start, the end of the transient and the end, coloured by their formation error) and
    ``errors_lambda2`` (the errors' median, 5-95 % band and maximum, and ``lambda_2(t)``
    beside the ideal formation's).

    Parameters
    ----------
    result : Result
    out_dir : str or Path
        Created if missing.
    formats : sequence of str
        Matplotlib formats, e.g. ``("png", "pdf")``.
    dpi : int
        Raster resolution.
    t_max : float, optional
        Time range of the time plots (default: the whole run).

    Returns
    -------
    list of Path
        The files written.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    if result.n > SWARM_UAVS:
        return [p for kind in SWARM_RUN_PLOTS
                for p in save_figure(_swarm(kind, result, t_max), out_dir / kind,
                                     formats=formats, dpi=dpi)]
    kinds = list(RUN_PLOTS)
    if result.speed_estimates is not None:
        kinds.append("speed_estimates")
    if result.orbit_rate != 0.0:  # a rotating formation: the run in the target's frame
        kinds.append("target_frame")
    paths = []
    for kind in kinds:
        fig = _single(kind, result, t_max=t_max)
        paths += save_figure(fig, out_dir / kind, formats=formats, dpi=dpi)
    return paths
