"""The paper's figures 1-5: the scenario, the formation, the 1-D system and the observers.

Each function takes data and returns a :class:`matplotlib.figure.Figure`; none simulates.
The data are :class:`~encircle.run.result.Result` objects,
:class:`~encircle.model.observers.ObserverExample` objects or the ``xarray.Dataset`` built by
:mod:`encircle.outputs.report` (whose schema each function states). Figs. 6-12 are the run
figures of :mod:`encircle.outputs.run_figures`.

=============================  ========================================================
:func:`fig_scenario`           Fig. 1, snapshots of a run with the communication links
:func:`fig_formation`          Fig. 2, desired formation geometry (``eqn:obj``)
:func:`fig_1d_convergence`     Fig. 3, the 1-D system ``eqn:SysDyn1D`` for several ``tau``
:func:`fig_observer_example`   Fig. 4, linear vs fractional observer (``eqn:exmpDynm``)
:func:`fig_observer_run`       Fig. 5, speed observers during a formation run
=============================  ========================================================

Every figure function also takes ``label=None``, a prefix for its title (the report passes
``"Figure 4"`` and so on, so that a PNG names its figure when seen on its own).
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Arc, Circle, Polygon

from encircle.measure.metrics import convergence_time
from encircle.model.graph import weights
from encircle.paper.scenarios import eq
from encircle.outputs.figure import new_figure, panel_title, run_name, styled, suptitle
from encircle.outputs.run_panels import plot_speed_estimates
from encircle.outputs.style import (
    ALTERNATIVE_COLOR,
    FORMATION_FILL,
    LINK_COLOR,
    OBSERVER_COLORS,
    TARGET_COLOR,
    WARNING_COLOR,
    tau_color,
    tau_label,
    uav_color,
    uav_name,
)
from encircle.outputs.ticks import log_ticks

__all__ = ["fig_scenario", "fig_formation", "fig_1d_convergence", "fig_observer_example",
           "fig_observer_run"]

_SUBSCRIPT = str.maketrans("0123456789", "₀₁₂₃₄₅₆₇₈₉")


# --------------------------------------------------------------------------------------
# Fig. 1: scenario snapshots
# --------------------------------------------------------------------------------------

def _velocities(result):
    v, h = result.speeds, result.headings
    return v[..., None] * np.stack([np.cos(h), np.sin(h)], axis=-1)



def _links(ax, pos, R, sigma, zorder=1):
    W = weights(pos, R, sigma)
    wmax = W.max() if W.max() > 0 else 1.0
    m = pos.shape[0]
    for i in range(m):
        for j in range(i + 1, m):
            if W[i, j] > 0:
                ax.plot(pos[[i, j], 0], pos[[i, j], 1], color=LINK_COLOR, alpha=0.75,
                        lw=0.4 + 2.6 * W[i, j] / wmax, zorder=zorder, solid_capstyle="round")
    return W


@styled
def fig_scenario(result, times=(0.0, 4.0, 60.0), *, half_width=230.0, title=None,
                 label=None) -> Figure:
    """Fig. 1: the UAVs, the target and the communication links at a few instants.

    Each panel is centred on the target: trails since the start, headings as arrows,
    links drawn with width proportional to the weight ``a_ij`` (``eqn:adj``), the desired
    slots ``p_t + P_i`` and the circle of radius ``delta``.

    Parameters
    ----------
    result : Result
    times : sequence of float
        Instants (s), one panel each (the nearest output sample is drawn).
    half_width : float
        Half-size of each panel in metres.
    """
    R, sigma = result.params["R"], result.params["sigma"]
    delta = result.params.get("delta", float(np.hypot(*result.offsets.T).mean()))
    n = result.n
    fig = new_figure((3.8 * len(times), 4.5))
    axes = fig.subplots(1, len(times), squeeze=False)[0]
    for k, (ax, tt) in enumerate(zip(axes, times)):
        j = int(np.argmin(np.abs(result.t - tt)))
        pos = result.positions[j]
        c = pos[n]
        ax.add_patch(Circle(c, delta, fill=False, ec="0.55", lw=0.8, ls=(0, (4, 3))))
        W = _links(ax, pos, R, sigma)
        j0 = max(0, j - int(round(20.0 / max(result.t[1] - result.t[0], 1e-9))))
        ax.plot(result.positions[j0:j + 1, n, 0], result.positions[j0:j + 1, n, 1],
                color=TARGET_COLOR, lw=1.0, alpha=0.5)
        for i in range(n):
            ax.plot(result.positions[j0:j + 1, i, 0], result.positions[j0:j + 1, i, 1],
                    color=uav_color(i), lw=1.0, alpha=0.55)
        slots = c + result.offsets
        ax.plot(slots[:, 0], slots[:, 1], "s", mfc="none", mec="0.45", ms=9, mew=0.8)
        vel = _velocities(result)[j]
        for i in range(n + 1):
            col = TARGET_COLOR if i == n else uav_color(i)
            u = vel[i] / max(np.hypot(*vel[i]), 1e-9) * 0.11 * half_width
            ax.annotate("", xy=pos[i] + u, xytext=pos[i],
                        arrowprops=dict(arrowstyle="-|>", color=col, lw=1.2, mutation_scale=9),
                        zorder=6)
            if i < n:
                ax.plot(*pos[i], "o", color=col, ms=8, zorder=7, mec="white", mew=0.8)
                ax.annotate(f"{i + 1}", xy=pos[i], xytext=(-9, 6), textcoords="offset points",
                            fontsize=8, color=col, fontweight="bold")
        ax.plot(*c, "*", color=TARGET_COLOR, ms=13, zorder=7, mec="white", mew=0.6)
        ax.set_xlim(c[0] - half_width, c[0] + half_width)
        ax.set_ylim(c[1] - half_width, c[1] + half_width)
        ax.set_aspect("equal")
        ax.set_xlabel("x (m)")
        if k == 0:
            ax.set_ylabel("y (m)")
        lam = result.lambda2[j]
        nlinks = int((W > 0).sum() // 2)
        panel_title(ax, "abcdefgh"[k], f"t = {result.t[j]:.0f} s: {nlinks} links, "
                                       f"λ₂ = {lam:.3f}")
    handles = [Line2D([], [], ls="", marker="o", color=uav_color(i), ms=7) for i in range(n)]
    handles += [Line2D([], [], ls="", marker="*", color=TARGET_COLOR, ms=10),
                Line2D([], [], ls="", marker="s", mfc="none", mec="0.45", ms=8),
                Line2D([], [], color=LINK_COLOR, lw=2.0),
                Line2D([], [], color="0.55", lw=0.8, ls=(0, (4, 3)))]
    labels = [uav_name(i) for i in range(n)] + [
        "target", "desired slot pₜ + Pᵢ", "link (width ∝ aᵢⱼ)",
        f"radius δ = {delta:g} m"]
    fig.legend(handles, labels, loc="outside lower center", ncols=min(len(labels), 8))
    suptitle(fig, label, title or f"Target-centric formation ({run_name(result)}, "
                         f"R = {R:g} m, σ = {sigma:g})")
    return fig


# --------------------------------------------------------------------------------------
# Fig. 2: formation geometry
# --------------------------------------------------------------------------------------

def _geometry_panel(ax, angles, delta, title, warn=None):
    n = len(angles)
    off = delta * np.stack([np.cos(angles), np.sin(angles)], -1)
    ax.add_patch(Circle((0, 0), delta, fill=False, ec="0.6", lw=0.8, ls=(0, (4, 3))))
    ax.axhline(0, color="0.75", lw=0.6, zorder=0)
    ax.axvline(0, color="0.75", lw=0.6, zorder=0)
    ax.add_patch(Polygon(off, closed=True, fill=True, fc=FORMATION_FILL, ec=LINK_COLOR, lw=1.0,
                         zorder=1))
    seen = {}
    for i in range(n):
        col = uav_color(i)
        ax.annotate("", xy=off[i], xytext=(0, 0), zorder=2,
                    arrowprops=dict(arrowstyle="-|>", color=col, lw=1.1, mutation_scale=10,
                                    shrinkA=0, shrinkB=5))
        ax.plot(*off[i], "o", color=col, ms=10, zorder=5, mec="white", mew=0.8)
        key = (round(off[i, 0], 6), round(off[i, 1], 6))
        stack = seen.get(key, 0)
        seen[key] = stack + 1
        u = off[i] / delta
        pos = off[i] + u * (0.34 + 0.3 * stack) * delta    # a shared slot: stack outwards
        ax.text(*pos, f"{uav_name(i)}\n" + f"ψ{str(i + 1).translate(_SUBSCRIPT)} = {np.degrees(angles[i]):.0f}°",
                fontsize=8, color=col, ha="center", va="center", zorder=6, linespacing=1.15,
                bbox=dict(fc="white", ec="none", alpha=0.8, pad=0.5))
    # psi_1 from the x axis and the spacing between neighbours 1 and 2
    r1, r2 = 0.28 * delta, 0.46 * delta
    a1 = np.degrees(angles[0]) % 360
    ax.add_patch(Arc((0, 0), 2 * r1, 2 * r1, theta1=0.0, theta2=a1, color=uav_color(0), lw=1.0))
    m1 = np.radians(a1 / 2)
    ax.text(1.12 * r1 * np.cos(m1), 1.12 * r1 * np.sin(m1), "ψ₁", fontsize=8.5,
            color=uav_color(0), ha="left", va="bottom")
    if n > 1:
        a2 = np.degrees(angles[1]) % 360
        lo, hi = (a1, a2) if a2 >= a1 else (a1, a2 + 360)
        ax.add_patch(Arc((0, 0), 2 * r2, 2 * r2, theta1=lo, theta2=hi, color="0.35", lw=0.9))
        m2 = np.radians(0.5 * (lo + hi))
        ax.text(1.2 * r2 * np.cos(m2), 1.2 * r2 * np.sin(m2),
                f"ψ₂ − ψ₁ = {hi - lo:.0f}°", fontsize=8, color="0.25",
                ha="right" if np.cos(m2) < 0 else "left", va="bottom")
    ax.plot(0, 0, "*", color=TARGET_COLOR, ms=15, zorder=6, mec="white", mew=0.6)
    ax.text(-0.07 * delta, -0.07 * delta, "target pₜ", fontsize=8, ha="right", va="top")
    # delta along an empty direction (half a spacing below the x axis)
    ad = -np.pi / n
    tip = delta * np.array([np.cos(ad), np.sin(ad)])
    ax.annotate("", xy=tip, xytext=(0, 0),
                arrowprops=dict(arrowstyle="<->", color="0.3", lw=0.8, shrinkA=0, shrinkB=0))
    ax.text(*(0.55 * tip), f"  δ = {delta:g} m", fontsize=8, color="0.2",
            ha="left", va="top")
    if warn:
        ax.text(0.5, 0.015, warn, transform=ax.transAxes, ha="center", va="bottom",
                fontsize=8, color=WARNING_COLOR)
    lim = 1.8 * delta
    ax.set_xlim(-lim, lim)
    ax.set_ylim(-lim, lim)
    ax.set_aspect("equal")
    ax.set_xlabel("x − xₜ (m)")
    ax.set_ylabel("y − yₜ (m)")
    ax.set_title(title, loc="left")


@styled
def fig_formation(n=4, delta=100.0, *, angles=None, printed=True, label=None) -> Figure:
    """Fig. 2: desired target-centric formation, ``P_i = delta [cos psi_i, sin psi_i]``.

    Panel (a) is the project's reading ``psi_i = 2 pi i / n`` (reading decision 1) or the
    given ``angles``; with ``printed=True`` panel (b) shows the paper's printed
    ``psi_i = 2 pi i / 3``, which puts UAV 4 on UAV 1's slot (not used).
    """
    ang = (2 * np.pi * np.arange(1, n + 1) / n) if angles is None else np.asarray(angles, float)
    fig = new_figure((9.6 if printed else 5.0, 5.0))
    axes = fig.subplots(1, 2 if printed else 1, squeeze=False)[0]
    _geometry_panel(axes[0], ang, delta,
                    rf"(a) used: $\psi_i = 2\pi i/n$, $\psi_{{i+1}} - \psi_i = 2\pi/{n}$")
    if printed:
        pa = 2 * np.pi * np.arange(1, n + 1) / 3
        _geometry_panel(axes[1], pa, delta,
                        r"(b) as printed: $\psi_i = 2\pi i/3$ (alternative, not used)",
                        warn="uav4 gets uav1's slot (480° = 120°): no valid formation")
    suptitle(fig, label, f"Desired formation of {n} UAVs around the target ({eq('eqn:obj')}): "
                r"$P_i = \delta\,[\cos\psi_i, \sin\psi_i]$")
    return fig


# --------------------------------------------------------------------------------------
# Fig. 3: the 1-D system
# --------------------------------------------------------------------------------------

@styled
def fig_1d_convergence(ds, *, label=None) -> Figure:
    """Fig. 3: states of ``eqn:SysDyn1D`` from ``(1, -1)`` for ``tau in [-0.4, 0.4] \\ {0}``.

    Parameters
    ----------
    ds : xarray.Dataset, dims (tau, time) and (time_ex,)
        As built by :func:`encircle.outputs.report.data_1d_convergence`: ``x1``, ``x2``
        (``tau``, ``time``) simulated with the project's gains ``k1``,
        ``k2 = k1 + 1 + tau`` (attrs ``k1``); ``x1_exact``, ``x2_exact`` the closed form
        ``eqn:soln1D``; and the worked example at ``tau = -0.4`` on ``time_ex``:
        ``ex_x1_paper`` (the paper's gains k1 = -0.3, k2 = 0.3), ``ex_x1_project``
        (k1 = 0.3, k2 = 0.9) and ``ex_x1_exact``.
    """
    fig = new_figure((11.0, 3.9))
    axes = fig.subplots(1, 3)
    t = ds["time"].values
    for tau in ds["tau"].values:
        c = tau_color(tau)
        sel = ds.sel(tau=tau)
        axes[0].plot(t, sel["x1"].values, color=c, label=tau_label(tau))
        axes[1].plot(t, sel["x2"].values, color=c)
        axes[0].plot(t, sel["x1_exact"].values, color="k", lw=0.7, ls=(0, (1, 1.5)))
        axes[1].plot(t, sel["x2_exact"].values, color="k", lw=0.7, ls=(0, (1, 1.5)))
    k1 = ds.attrs.get("k1", 0.3)
    axes[0].plot([], [], color="k", lw=0.7, ls=(0, (1, 1.5)), label=f"closed form ({eq('eqn:soln1D')})")
    axes[0].legend(ncols=2, fontsize=7.2, loc="upper right")
    panel_title(axes[0], "a", rf"$x_1$; $k_1$ = {k1:g}, $k_2 = k_1 + 1 + \tau$")
    panel_title(axes[1], "b", r"$x_2 = \dot x_1$")
    for ax, lab in zip(axes[:2], ("x₁", "x₂")):
        ax.set_xlabel("t (s)")
        ax.set_ylabel(lab)
        ax.set_xlim(t[0], t[-1])
    te = ds["time_ex"].values
    ax = axes[2]
    ax.plot(te, ds["ex_x1_project"].values, color=tau_color(-0.4), lw=1.6,
            label=r"project gains $k_1$ = 0.3, $k_2$ = 0.9 (stable)")
    ax.plot(te, ds["ex_x1_paper"].values, color=ALTERNATIVE_COLOR, lw=1.6,
            label=r"paper's gains $k_1$ = −0.3, $k_2$ = 0.3 (unstable)")
    ax.plot(te, ds["ex_x1_exact"].values, color="k", lw=1.0, ls=(0, (1, 1.5)),
            label=r"closed form $(1 - 0.4t)^{5/2}$")
    ts = float(ds.attrs.get("ex_settling_time", 2.5))
    ax.axvline(ts, color="0.5", lw=0.7, ls="--")
    ax.annotate(f"closed form reaches 0\nat t = {ts:g} s", xy=(ts, 0.3), xytext=(5, 0),
                textcoords="offset points", fontsize=7.5, color="0.3")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("x₁")
    ax.set_xlim(te[0], te[-1])
    ax.legend(fontsize=7.2, loc="upper right")
    panel_title(ax, "c", "example τ = −0.4: two gain readings")
    suptitle(fig, label, rf"Influence of $\tau$ on the convergence of the 1-D system ({eq('eqn:SysDyn1D')}) "
                r"from $(x_1, x_2) = (1, -1)$; RK4, dt = " + f"{ds.attrs.get('dt', 1e-3):g} s")
    return fig


# --------------------------------------------------------------------------------------
# Figs. 4 and 5: observers
# --------------------------------------------------------------------------------------

@styled
def fig_observer_example(examples, threshold=1e-3, *, label=None) -> Figure:
    """Fig. 4: linear vs fractional observer on the two-state example (``eqn:exmpDynm``).

    Parameters
    ----------
    examples : dict
        ``{"linear": ObserverExample, "fractional": ObserverExample}`` from
        :func:`encircle.model.observers.observer_example`.
    threshold : float
        Error level whose first-stay-below time is marked in panel (c).
    """
    fig = new_figure((11.0, 3.7))
    axes = fig.subplots(1, 3)
    first = next(iter(examples.values()))
    t = first.t
    for k in range(2):
        axes[k].plot(t, first.states[:, k], color="k", lw=1.8, label=f"state $y_{k + 1}$")
    for kind, ex in examples.items():
        col = OBSERVER_COLORS.get(kind, "0.3")
        for k in range(2):
            axes[k].plot(ex.t, ex.estimates[:, k], color=col, lw=1.3, ls=(0, (4, 1.5)),
                         label=rf"{kind} estimate $\hat y_{k + 1}$")
        e = np.maximum(ex.max_abs_error, 1e-12)
        tt = ex.time_to(threshold)
        axes[2].plot(ex.t, e, color=col, lw=1.3,
                     label=f"{kind}: < {threshold:g} from t = {tt:.2f} s")
        if np.isfinite(tt):
            axes[2].axvline(tt, color=col, lw=0.8, ls="--")
    axes[2].axhline(threshold, color="0.4", lw=0.8, ls=":")
    axes[2].set_yscale("log")
    log_ticks(axes[2])
    axes[2].set_ylim(1e-9, 10)
    for k, ax in enumerate(axes):
        ax.set_xlabel("t (s)")
        ax.set_xlim(t[0], t[-1])
    axes[0].set_ylabel(r"$y_1$, $\hat y_1$")
    axes[1].set_ylabel(r"$y_2$, $\hat y_2$")
    axes[2].set_ylabel(r"$\max_k |y_k - \hat y_k|$")
    for ax in axes:
        ax.legend(fontsize=7.2)
    panel_title(axes[0], "a", "output $y_1$")
    panel_title(axes[1], "b", "unmeasured state $y_2$")
    panel_title(axes[2], "c", "estimation error")
    suptitle(fig, label, f"Linear ({eq('eqn:linObsv')}) and fractional-power ({eq('eqn:nonlinObsv')}, powers 3/5, 1/5) "
                "observers; states from [1, −1], estimates from [−1, 1]")
    return fig


@styled
def fig_observer_run(results, threshold=1e-3, t_max=30.0, *, label=None) -> Figure:
    """Fig. 5: speed observers of every UAV during a formation run.

    Parameters
    ----------
    results : dict
        ``{"fractional": Result, "linear": Result}``: the same scenario simulated with each
        observer (``Result.speed_estimates`` not None).
    threshold : float
        Speed error (m/s) whose first-stay-below time is marked in the last panel.
    t_max : float
        Time range of the panels (s).
    """
    kinds = list(results)
    fig = new_figure((11.0, 3.9))
    axes = fig.subplots(1, len(kinds) + 1, sharex=True)
    for k, kind in enumerate(kinds):
        r = results[kind]
        plot_speed_estimates(axes[k], r, t_max=t_max)
        panel_title(axes[k], "abc"[k], f"{kind} observer: v (solid), v̂ (dashed)")
    axes[0].legend(fontsize=7.2, loc="upper right")
    ax = axes[-1]
    for kind in kinds:
        r = results[kind]
        e = np.abs(r.speeds[:, :r.n] - r.speed_estimates).max(axis=1)
        tt = convergence_time(r.t, e, threshold)   # = Result.metrics()["speed_est_time"]
        col = OBSERVER_COLORS.get(kind, "0.3")
        ax.plot(r.t, np.maximum(e, 1e-12), color=col, lw=1.3,
                label=f"{kind}: < {threshold:g} m/s from t = {tt:.1f} s")
        if np.isfinite(tt):
            ax.axvline(tt, color=col, lw=0.8, ls="--")
    ax.axhline(threshold, color="0.4", lw=0.8, ls=":")
    ax.set_yscale("log")
    log_ticks(ax)
    ax.set_ylim(1e-8, 30)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("maxᵢ |vᵢ − v̂ᵢ| (m/s)")
    ax.legend(fontsize=7.2, loc="upper right")
    panel_title(ax, "abcd"[len(kinds)], "speed estimation error")
    r0 = results[kinds[0]]
    suptitle(fig, label, f"Speed observers during the formation run ({run_name(r0)}); "
                "estimates start at (v_min + v_max)/2")
    return fig
