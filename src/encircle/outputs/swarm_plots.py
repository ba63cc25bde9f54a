"""Figures of large swarms (hundreds to thousands of UAVs), beyond the paper's four.

With a thousand UAVs one line or one colour per UAV says nothing, so these figures show the
swarm by *statistics* and by *colour as data*: a snapshot colours each UAV by its formation
error, the errors over time are a median, a 5-95 % band and the maximum, and studies over
the number of UAVs ``n`` colour each ``n`` on one sequential map
(:func:`encircle.outputs.style.size_colors`). Like the figures of the paper's runs
(:mod:`encircle.outputs.run_figures`), every function takes data and returns a
:class:`matplotlib.figure.Figure`; none simulates.

=========================  ===========================================================
:func:`fig_swarm_snapshot` target-centred snapshots, UAVs coloured by formation error
:func:`fig_swarm_run`      (a) formation-error statistics over time (b) ``lambda_2(t)``
:func:`fig_scaling`        convergence time, ``lambda_2`` and cost against ``n``
:func:`fig_rounds`         the message-rounds mode against ``n`` and the rounds ``m``
=========================  ===========================================================
"""

from __future__ import annotations

import numpy as np
from matplotlib.colors import LogNorm
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle

from encircle.outputs.figure import new_figure, panel_title, styled, suptitle
from encircle.outputs.run_panels import mark_convergence
from encircle.outputs.style import SWARM_ERROR_CMAP, TARGET_COLOR, WARNING_COLOR, size_colors
from encircle.outputs.ticks import log_ticks
from encircle.outputs.time_axes import time_axis

__all__ = ["fig_swarm_snapshot", "fig_swarm_run", "fig_scaling", "fig_rounds", "marker_area",
           "slot_spacing"]


def slot_spacing(offsets) -> float:
    """Median distance (m) from each desired slot to its nearest other slot (0 for one)."""
    from scipy.spatial import cKDTree

    off = np.asarray(offsets, float)
    if off.shape[0] < 2:
        return 0.0
    d, _ = cKDTree(off).query(off, k=2)
    return float(np.median(d[:, 1]))


def marker_area(n: int, spacing_pt: float | None = None, fill: float = 0.45) -> float:
    """Scatter marker area (pt^2) for ``n`` UAVs whose slots lie ``spacing_pt`` points
    apart on the page: a dot ``fill`` of that spacing across (1.5 to 9 pt), so neighbours
    never merge; without a spacing, 9 pt shrinking like ``n^-1/4``."""
    if spacing_pt is None or not np.isfinite(spacing_pt) or spacing_pt <= 0:
        d = 9.0 * min(1.0, (12.0 / max(int(n), 1)) ** 0.25)
    else:
        d = fill * spacing_pt
    d = float(np.clip(d, 1.5, 9.0))
    return d * d


def _frame(ax, result, j):
    """UAV and slot positions relative to the target at sample ``j``."""
    pos = result.positions[j]
    c = pos[-1]
    return pos[:-1] - c, result.slots()[j]  # P_i(t): rotating slots turn


@styled
def fig_swarm_snapshot(result, times, *, threshold=1.0, floor=1e-3, label=None,
                       title=None) -> Figure:
    """Snapshots of a large swarm, centred on the target.

    Each UAV is a dot coloured by its formation error ``|p_i - p_t - P_i|`` (log scale, one
    colour bar, errors below ``floor`` at the floor); the desired slots ``P_i`` are light grey
    rings, the target a black star, and the dashed circle its communication range ``R``
    (UAVs inside it hear the target).

    Parameters
    ----------
    result : Result
    times : sequence of float
        Instants (s), one panel each (the nearest output sample is drawn).
    threshold : float
        Convergence threshold (m), marked on the colour bar.
    """
    n = result.n
    R = float(result.params.get("R", np.nan))
    panel_in = 3.9
    fig = new_figure((panel_in * len(times) + 0.9, 4.6))
    axes = fig.subplots(1, len(times), squeeze=False)[0]
    off = result.offsets
    spacing = slot_spacing(off)
    half = float(np.hypot(*off.T).max()) + max(spacing, 0.05 * float(np.hypot(*off.T).max()))
    # the axes take about 80 % of a panel's width: slots spacing * pt/m apart on the page
    area = marker_area(n, spacing * 0.8 * panel_in * 72.0 / (2.0 * half))
    hi = max(float(np.nanmax(result.formation_error[[int(np.argmin(np.abs(result.t - t)))
                                                       for t in times]])), 10 * threshold)
    norm = LogNorm(vmin=floor, vmax=hi)
    sc = None
    for k, (ax, tt) in enumerate(zip(axes, times)):
        j = int(np.argmin(np.abs(result.t - tt)))
        rel, slots = _frame(ax, result, j)
        err = np.maximum(result.formation_error[j], floor)
        ax.scatter(slots[:, 0], slots[:, 1], s=area * 2.6, facecolors="none",
                   edgecolors="0.72", linewidths=0.4, zorder=1)
        order = np.argsort(err)                    # the largest errors drawn on top
        sc = ax.scatter(rel[order, 0], rel[order, 1], c=err[order], s=area,
                        cmap=SWARM_ERROR_CMAP, norm=norm, linewidths=0, zorder=2)
        if np.isfinite(R):
            ax.add_patch(Circle((0, 0), R, fill=False, ec=TARGET_COLOR, lw=0.9,
                                ls=(0, (4, 3)), zorder=3))
        ax.plot(0, 0, "*", color=TARGET_COLOR, ms=11, mec="white", mew=0.6, zorder=4)
        ax.set_xlim(-half, half)
        ax.set_ylim(-half, half)
        ax.set_aspect("equal")
        ax.set_xlabel("x − xₜ (m)")
        if k == 0:
            ax.set_ylabel("y − yₜ (m)")
        e = result.formation_error[j]
        below = int(np.sum(e < threshold))
        panel_title(ax, "abcdefgh"[k], f"t = {result.t[j]:g} s: max error {e.max():.3g} m,\n"
                                       f"{below} of {n} within {threshold:g} m")
    cb = fig.colorbar(sc, ax=list(axes), shrink=0.85, pad=0.02)
    cb.set_label("formation error |pᵢ − pₜ − Pᵢ| (m)")
    cb.ax.axhline(threshold, color=WARNING_COLOR, lw=1.2)
    handles = [Line2D([], [], ls="", marker="o", mfc="none", mec="0.6", ms=6),
               Line2D([], [], ls="", marker="*", color=TARGET_COLOR, ms=10),
               Line2D([], [], color=TARGET_COLOR, lw=0.9, ls=(0, (4, 3))),
               Line2D([], [], color=WARNING_COLOR, lw=1.2)]
    labels = ["desired slot Pᵢ", "target", f"target's range R = {R:g} m",
              f"threshold {threshold:g} m (colour bar)"]
    fig.legend(handles, labels, loc="outside lower center", ncols=4)
    suptitle(fig, label, title or f"{n} UAVs around the target")
    return fig


@styled
def fig_swarm_run(result, *, reference=None, threshold=1.0, floor=1e-6, t_split=None,
                  label=None, title=None) -> Figure:
    """(a) The formation errors of all UAVs over time as statistics: median, the 5-95 %
    band and the maximum (log axis), with the threshold and the convergence time; (b)
    ``lambda_2(t)`` with an optional reference level (the ideal formation's); when the graph
    splits, also ``lambda_2`` of the target's group and the UAVs with a path to the target
    (:meth:`~encircle.run.result.Result.reachability`)."""
    t, err = result.t, result.formation_error
    fig = new_figure((9.6, 3.9))
    ax, bx = fig.subplots(1, 2)
    clip = lambda a: np.maximum(a, floor)  # noqa: E731
    q05, q50, q95 = np.percentile(err, [5, 50, 95], axis=1)
    ax.fill_between(t, clip(q05), clip(q95), color="0.75", lw=0, label="5-95 % of UAVs")
    ax.plot(t, clip(q50), color="0.25", lw=1.3, label="median")
    ax.plot(t, clip(err.max(axis=1)), color=WARNING_COLOR, lw=1.3, label="maximum")
    mark_convergence(ax, t, err, threshold, "all within {threshold:g} m from {tc:g} s")
    ax.set_yscale("log")
    log_ticks(ax)
    low = float(np.min(clip(q05)))
    ax.set_ylim(max(floor, 0.3 * low) if low > floor else floor * 0.5,
                max(float(err.max()) * 3.0, 10 * threshold))
    time_axis(ax, t, t_split=t_split)
    if t_split is None:
        ax.set_xlabel("t (s)")
    ax.set_ylabel("|pᵢ − pₜ − Pᵢ| (m)")
    ax.legend(loc="lower left")
    panel_title(ax, "a", f"formation errors of the {result.n} UAVs")
    bx.plot(t, result.lambda2, color=TARGET_COLOR, lw=1.4, label="λ₂(t)")
    if reference is not None:
        bx.axhline(reference, color="0.45", lw=0.9, ls=(0, (5, 3)),
                   label=f"ideal formation, λ₂ = {reference:.3g}")
    time_axis(bx, t, t_split=t_split)
    if t_split is None:
        bx.set_xlabel("t (s)")
    bx.set_ylabel("λ₂ (algebraic connectivity)")
    lo, hi = float(np.nanmin(result.lambda2)), float(np.nanmax(result.lambda2))
    ref = [reference] if reference is not None else []
    lo, hi = min([lo] + ref), max([hi] + ref)
    pad = 0.15 * (hi - lo) if hi > lo else 0.1 * abs(hi) + 1e-12
    bx.set_ylim(lo - pad, hi + 2 * pad)
    reach = result.reachability()
    split = bool((reach["groups"] > 1).any())
    if split:  # some UAVs were cut off: lambda_2 of the target's group, and who hears it
        bx.plot(t, reach["lambda2_target"], color=TARGET_COLOR, lw=1.1, ls=(0, (4, 2)),
                label="λ₂ of the target's group")
        lo = min(lo, float(np.nanmin(reach["lambda2_target"])))
        hi = max(hi, float(np.nanmax(reach["lambda2_target"])))
        pad = 0.15 * (hi - lo) if hi > lo else 0.1 * abs(hi) + 1e-12
        bx.set_ylim(lo - pad, hi + 2 * pad)
        cx = bx.twinx()
        cx.step(t, reach["reachable"], where="post", color=WARNING_COLOR, lw=1.2,
                label="UAVs with a path to the target")
        cx.set_ylim(0, result.n * 1.08)
        cx.set_ylabel("UAVs with a path to the target", color=WARNING_COLOR)
        cx.tick_params(axis="y", colors=WARNING_COLOR)
        h1, l1 = bx.get_legend_handles_labels()
        h2, l2 = cx.get_legend_handles_labels()
        bx.legend(h1 + h2, l1 + l2, loc="center left")  # clear of both curves
        g0, gmax = int(reach["groups"][0]), int(reach["groups"].max())
        panel_title(bx, "b", f"connectivity ({result.n - int(reach['reachable'][0])} cut off "
                             f"at t = 0; up to {gmax} groups)" if g0 > 1 else
                    f"connectivity (up to {gmax} groups)")
    else:
        bx.legend(loc="upper right")
        panel_title(bx, "b", "connectivity")
    suptitle(fig, label, title or f"{result.n} UAVs: errors and connectivity")
    return fig


@styled
def fig_scaling(ds, *, label=None, title=None) -> Figure:
    """Against the number of UAVs ``n`` (``ds`` over dimension ``n``): (a) convergence time
    (``convergence_time``), and if ``ds`` has it, ``convergence_time_decentralised`` for the
    ``n`` of its attribute ``ran`` (crosses: not converged); (b) ``lambda2_final`` (dots) beside ``lambda2_ideal`` (line) and
    ``lambda2_min`` (open); (c) ``cpu_seconds`` of the run, with a line ``proportional to n``
    through the largest run and, if the attribute ``dense_max_n`` is set, where the engine
    switches from all pairs to neighbour lists."""
    n = np.asarray(ds["n"].values, float)
    fig = new_figure((11.0, 3.7))
    ax, bx, cx = fig.subplots(1, 3)
    for a in (ax, bx, cx):
        a.set_xscale("log", base=2)
        a.set_xticks(n, [f"{int(v)}" for v in n])
        a.minorticks_off()
        a.set_xlabel("number of UAVs n")
    tc = ds["convergence_time"].values
    ax.plot(n, tc, "o-", color=TARGET_COLOR, label="exact solve (centralised)")
    shown = [tc]
    never = ~np.isfinite(tc)
    if "convergence_time_decentralised" in ds:  # a decentralised mode, for the n it ran
        dec = ds["convergence_time_decentralised"]
        ran = np.isin(n, np.atleast_1d(dec.attrs.get("ran", [])).astype(float))
        ok = ran & np.isfinite(dec.values)
        ax.plot(n[ok], dec.values[ok], "s--", mfc="white", color=TARGET_COLOR,
                label=f"{dec.attrs.get('mode', 'decentralised')}, "
                      f"{dec.attrs.get('rounds', '?')} rounds per update")
        shown.append(dec.values[ok])
        never = never | (ran & ~np.isfinite(dec.values))
    top = max([np.nanmax(v[np.isfinite(v)]) for v in shown if np.isfinite(v).any()],
              default=1.0)
    if never.any():
        ax.plot(n[never], np.full(never.sum(), 1.1 * top), "x", color=WARNING_COLOR,
                label="not converged")
    ax.legend(loc="upper left", fontsize=7.5)
    ax.set_ylim(0, 1.3 * top + 1e-9)
    ax.set_ylabel(f"convergence time (s), threshold {ds.attrs.get('threshold', 1.0):g} m")
    panel_title(ax, "a", "time to formation")
    bx.plot(n, ds["lambda2_ideal"].values, "-", color="0.5", label="ideal formation")
    bx.plot(n, ds["lambda2_final"].values, "o", color=TARGET_COLOR, label="end of run")
    bx.plot(n, ds["lambda2_min"].values, "o", mfc="white", mec=TARGET_COLOR,
            label="minimum over the run")
    bx.set_yscale("log")
    log_ticks(bx)
    bx.set_ylabel("λ₂")
    bx.legend(loc="upper right")
    panel_title(bx, "b", "algebraic connectivity")
    cpu = ds["cpu_seconds"].values
    cx.plot(n, cpu, "o-", color=TARGET_COLOR, label="measured")
    k = int(np.nanargmax(n))
    cx.plot(n, cpu[k] * n / n[k], ":", color="0.5", label="∝ n")
    cx.set_yscale("log")
    log_ticks(cx)
    dense = ds.attrs.get("dense_max_n")
    if dense is not None and n.min() <= dense < n.max():
        cx.axvline(dense + 0.5, color="0.6", lw=0.9, ls="--")
        cx.text(dense + 0.5, 0.04, f" neighbour lists\n above n = {int(dense)}", fontsize=7.5,
                color="0.35", transform=cx.get_xaxis_transform(), va="bottom")
    cx.set_ylabel("CPU time per run (s)")
    cx.legend(loc="upper left")
    panel_title(cx, "c", f"cost of {ds.attrs.get('t_end', float('nan')):g} s of flight")
    suptitle(fig, label, title or "Hexagonal-lattice swarms of growing size")
    return fig


@styled
def fig_rounds(ds, *, threshold=1.0, floor=1e-6, label=None, title=None) -> Figure:
    """The ``"rounds"`` neighbour-acceleration mode: (a) final formation error and (b)
    convergence time against the rounds ``m`` (``ds`` over ``n`` and ``m``), one colour per
    ``n``; dashed: the exact solve's value (``exact_final_error``,
    ``exact_convergence_time`` over ``n``). Runs that never converge are crosses at the
    top of (b)."""
    ns = [int(v) for v in ds["n"].values]
    ms = np.asarray(ds["m"].values, float)
    cols = size_colors(ns)
    fig = new_figure((9.6, 4.1))
    ax, bx = fig.subplots(1, 2)
    fe, tc = ds["final_error"].values, ds["convergence_time"].values
    tmax = float(ds.attrs.get("t_end", np.nanmax(np.where(np.isfinite(tc), tc, 0.0))))
    for k, (n, c) in enumerate(zip(ns, cols)):
        e = np.where(np.isfinite(fe[k]), np.maximum(fe[k], floor), np.nan)
        ax.plot(ms, e, "o-", color=c, label=f"n = {n}")
        ax.axhline(max(float(ds["exact_final_error"].values[k]), floor), color=c, lw=0.9,
                   ls=(0, (5, 3)))
        ok = np.isfinite(tc[k])
        bx.plot(ms[ok], tc[k][ok], "o-", color=c, label=f"n = {n}")
        bx.plot(ms[~ok], np.full((~ok).sum(), (1.06 + 0.035 * k) * tmax), "x", color=c, ms=7,
                mew=1.5)
        te = float(ds["exact_convergence_time"].values[k])
        if np.isfinite(te):
            bx.axhline(te, color=c, lw=0.9, ls=(0, (5, 3)))
    for a in (ax, bx):
        a.set_xscale("log", base=2)
        a.set_xticks(ms, [f"{int(v)}" for v in ms])
        a.minorticks_off()
        a.set_xlabel("message rounds m per control update")
    ax.axhline(threshold, color="0.4", lw=0.8, ls=":")
    ax.set_yscale("log")
    log_ticks(ax)
    ax.set_ylabel(f"final formation error (m), at t = {tmax:g} s")
    panel_title(ax, "a", "error at the end of the run")
    top = 1.06 + 0.035 * len(ns)
    bx.set_ylim(0, (top + 0.04) * tmax)
    bx.axhline(tmax, color="0.8", lw=0.8)
    bx.text(0.99, (top - 0.005) * tmax, "not converged (×)", fontsize=7.5, color="0.35",
            va="bottom", ha="right", transform=bx.get_yaxis_transform())
    bx.set_ylabel(f"convergence time (s), threshold {threshold:g} m")
    panel_title(bx, "b", "time to formation")
    handles, labels = ax.get_legend_handles_labels()
    handles.append(Line2D([], [], color="0.3", lw=0.9, ls=(0, (5, 3))))
    labels.append("exact solve (same colour)")
    fig.legend(handles, labels, loc="outside lower center", ncols=len(labels))
    suptitle(fig, label, title or "m rounds of neighbour messages against the exact solve")
    return fig
