"""Figures: one function per figure kind, each taking data and returning a matplotlib Figure.

Computation and plotting are separate steps: the figure functions take
:class:`~encircle.result.Result` objects, :class:`~encircle.observers.ObserverExample`
objects or the ``xarray.Dataset`` built by :mod:`encircle.report` (whose schema each
function states), and never simulate. They use :class:`matplotlib.figure.Figure` directly,
not ``pyplot``: no global state, no GUI backend, safe in a batch run.

One palette and one naming are used by every figure, the report and the animation
(:mod:`encircle.style`, re-exported here): a colour per UAV (:data:`UAV_COLORS`) and its
name ``uav1, uav2, ...``, black for the ``target``, and a diverging map over ``tau``
(:func:`tau_color`: negative blue, 0 grey, positive red) whose five paper values
``-0.2, -0.1, 0, 0.1, 0.2`` are fixed anchors.

Time axes give the transient most of their width: :func:`transient_end` finds where it
ends (from the convergence time of the runs) and :func:`split_time_axis` draws the axis in
two linear pieces, the steady state compressed, the change of scale marked and stated in
the axis label. Headings are drawn unwrapped, in multiples of pi/2. Above
:data:`MAX_LEGEND_UAVS` UAVs there is no per-UAV legend and the lines get thinner.

Figure kinds (numbering of the paper):

=========================  ===========================================================
:func:`fig_scenario`       Fig. 1, snapshots of a run with the communication links
:func:`fig_formation`      Fig. 2, desired formation geometry (``eqn:obj``)
:func:`fig_1d_convergence` Fig. 3, the 1-D system ``eqn:SysDyn1D`` for several ``tau``
:func:`fig_observer_example` Fig. 4, linear vs fractional observer (``eqn:exmpDynm``)
:func:`fig_observer_run`   Fig. 5, speed observers during a formation run
:func:`fig_run`            Figs. 6-10, (a) trajectories (b) inputs (c) speed, heading
                           (d) position errors
:func:`fig_lambda2`        Figs. 11-12, ``lambda_2(t)`` for several runs
:func:`fig_lemma1`         Lemma 1's residual function and its bound
:func:`fig_proof_terms`    ``||r_s||`` against ``||F||`` and ``||(L_n+B_n)^-1||`` per run
:func:`fig_claims`         the claims' metrics against ``tau``
=========================  ===========================================================

Every figure function also takes ``label=None``, a prefix for its title (the report passes
``"Figure 4"`` and so on, so that a PNG names its figure when seen on its own).

:func:`plot_run` writes the standard per-run plots of one Result (used by ``encircle run``).
"""

from __future__ import annotations

import functools
import math
from pathlib import Path

import numpy as np
from matplotlib import rc_context
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Arc, Circle, Polygon

from .paper import eq
from .style import (ALTERNATIVE_COLOR, FAILS_COLOR, FORMATION_FILL, HOLDS_COLOR, LINK_COLOR,
                    OBSERVER_COLORS, PAPER_TAU_COLORS, RC, SET_STYLES, TARGET_COLOR,
                    TARGET_NAME, TAU_CMAP, UAV_COLORS, WARNING_COLOR, tau_color, tau_label,
                    uav_color, uav_name)

__all__ = [
    "UAV_COLORS",
    "TARGET_COLOR",
    "TAU_CMAP",
    "PAPER_TAU_COLORS",
    "OBSERVER_COLORS",
    "SET_STYLES",
    "STYLE",
    "uav_color",
    "tau_color",
    "tau_label",
    "plot_trajectories",
    "plot_inputs",
    "plot_speed_heading",
    "plot_errors",
    "mark_convergence",
    "plot_lambda2",
    "plot_speed_estimates",
    "fig_scenario",
    "fig_formation",
    "fig_1d_convergence",
    "fig_observer_example",
    "fig_observer_run",
    "fig_run",
    "fig_lambda2",
    "fig_lemma1",
    "fig_proof_terms",
    "fig_claims",
    "run_input_limits",
    "MAX_LEGEND_UAVS",
    "transient_end",
    "SPLIT_SHARE",
    "split_factor",
    "split_time_axis",
    "save_figure",
    "plot_run",
    "RUN_PLOTS",
]

# --------------------------------------------------------------------------------------
# Palette and style
# --------------------------------------------------------------------------------------

#: rc settings applied inside every figure function (:data:`encircle.style.RC`)
STYLE = RC


def _styled(fn):
    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        with rc_context(STYLE):
            return fn(*args, **kwargs)
    return wrapper


_SUPERSCRIPT = str.maketrans("0123456789-", "⁰¹²³⁴⁵⁶⁷⁸⁹⁻")
_SUBSCRIPT = str.maketrans("0123456789", "₀₁₂₃₄₅₆₇₈₉")


def _pow10_label(x, pos=None) -> str:
    """Tick label ``10ⁿ`` (or ``−10ⁿ``, ``0``) in plain text: powers of ten only.

    Plain unicode instead of the default mathtext labels: parsing mathtext for every tick
    of every log axis was a third of the time spent saving the report's figures."""
    if x == 0:
        return "0"
    e = math.log10(abs(x))
    if abs(e - round(e)) > 1e-9:
        return ""
    sign = "\u2212" if x < 0 else ""
    return f"{sign}10{str(int(round(e))).translate(_SUPERSCRIPT)}"


def _plain_label(x, pos=None) -> str:
    """Tick label ``300``, ``2000`` ... for log axes spanning about a decade."""
    if x <= 0:
        return ""
    lead = x / 10 ** math.floor(math.log10(x) + 1e-12)
    return f"{x:g}" if any(abs(lead - d) < 1e-6 for d in (1, 2, 3, 5)) else ""


def _log_ticks(ax, which="y", plain=False):
    """Plain-text tick labels on the log or symlog ``which`` axis of ``ax``: powers of ten
    (``plain=False``) or plain numbers at 1, 2, 3, 5 x 10^k (``plain=True``, for short
    ranges)."""
    from matplotlib.ticker import FuncFormatter, NullFormatter

    axis = ax.yaxis if which == "y" else ax.xaxis
    if plain:
        axis.set_major_formatter(FuncFormatter(_plain_label))
        axis.set_minor_formatter(FuncFormatter(_plain_label))
    else:
        axis.set_major_formatter(FuncFormatter(_pow10_label))
        axis.set_minor_formatter(NullFormatter())


def _figure(figsize, layout="constrained") -> Figure:
    return Figure(figsize=figsize, layout=layout)


def _suptitle(fig, label, text, **kw):
    """Figure title, prefixed with ``label`` (e.g. ``"Figure 4"``) when given."""
    fig.suptitle(f"{label}: {text}" if label else text, **kw)


def _panel_title(ax, letter, text):
    ax.set_title(f"({letter}) {text}", loc="left")


def _run_name(result) -> str:
    """``'set A, τ = −0.1'`` for the paper's run names (``'A tau=-0.1'``), else the name."""
    import re

    name = str(result.params.get("name", ""))
    m = re.match(r"^\s*([A-Za-z0-9_]+)\s+tau\s*=", name)
    if m and "tau" in result.params:
        return f"set {m.group(1)}, " + tau_label(result.params["tau"])
    return name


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
    ``threshold`` for good, :func:`encircle.metrics.convergence_time`), rounded up to a
    round number, kept within 5 % and 50 % of the run. ``None`` when no run converges or the
    run is too short to be worth splitting.
    """
    from .metrics import convergence_time  # noqa: PLC0415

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
    from matplotlib.ticker import FixedLocator, MaxNLocator, NullLocator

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


def _time_axis(ax, t, t_max=None, t_split=None, note=True):
    """Linear time axis up to ``t_max``, or split at ``t_split`` (see :func:`split_time_axis`)."""
    t_hi = float(t[-1]) if t_max is None else float(t_max)
    if t_split is not None and t_max is None and t[0] < t_split < t_hi:
        split_time_axis(ax, float(t[0]), float(t_split), t_hi, note=note)
    else:
        ax.set_xlim(t[0], t_hi)


def _velocities(result):
    v, h = result.speeds, result.headings
    return v[..., None] * np.stack([np.cos(h), np.sin(h)], axis=-1)


#: above this many UAVs, no per-UAV legend and no start/end markers
MAX_LEGEND_UAVS = 12


def _line_width(n, base=1.0):
    """Line width of one UAV's curve: thinner as the UAVs get many."""
    return base if n <= MAX_LEGEND_UAVS else max(0.25, base * (MAX_LEGEND_UAVS / n) ** 0.5)


def _pi_ticks(ax):
    """y ticks at multiples of pi/2 (or of pi when the range is large), labelled with π."""
    from matplotlib.ticker import FuncFormatter, MultipleLocator

    lo, hi = ax.get_ylim()
    step = np.pi / 2 if hi - lo <= 4 * np.pi else np.pi * max(1, round((hi - lo) / (8 * np.pi)))

    def fmt(x, pos=None):
        k = round(2 * x / np.pi)
        if k == 0:
            return "0"
        sign = "\u2212" if k < 0 else ""
        k = abs(k)
        if k % 2 == 0:
            return f"{sign}{k // 2 if k != 2 else ''}π"
        return f"{sign}{k if k != 1 else ''}π/2"

    ax.yaxis.set_major_locator(MultipleLocator(step))
    ax.yaxis.set_major_formatter(FuncFormatter(fmt))


# --------------------------------------------------------------------------------------
# Axes-level building blocks (shared by the figures and plot_run)
# --------------------------------------------------------------------------------------

def plot_trajectories(ax, result, *, formation=True, legend=True, t_max=None):
    """UAV and target paths in the plane, start (open) and end (filled) markers.

    Parameters
    ----------
    ax : matplotlib Axes
    result : Result
    formation : bool
        Draw the final formation polygon and the desired slots ``p_t + P_i`` at the end.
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
        slots = P[-1, n] + result.offsets
        ax.add_patch(Polygon(P[-1, :n], closed=True, fill=False, ec="0.4", lw=0.7, ls=":"))
        ax.plot(slots[:, 0], slots[:, 1], "x", color="0.3", ms=5, mew=0.8, zorder=4)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_aspect("equal", adjustable="datalim")
    if legend:
        handles, labels = ax.get_legend_handles_labels()
        if not many:
            handles += [Line2D([], [], ls="", marker="o", mfc="white", mec="0.3", ms=5),
                        Line2D([], [], ls="", marker="o", color="0.3", ms=4.5)]
            labels += ["start", "end"]
        ax.legend(handles, labels, loc="best", ncols=2, fontsize=7.5)


def plot_inputs(ax_dv, ax_dphi, result, *, symlog=True, ylims=None, t_max=None, t_split=None):
    """Applied inputs ``v'`` (m/s^2) and ``phi'`` (rad/s) of every UAV against time.

    ``symlog`` uses a symmetric log axis (linear within +-1) so that peaks of order
    1000 m/s^2 and the steady tracking inputs of order 0.1 are both readable; ``ylims``
    ``((lo, hi), (lo, hi))`` fixes the limits (to compare runs); ``t_split`` splits the
    time axis at the end of the transient (:func:`split_time_axis`).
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
            _log_ticks(ax)
        if ylims is not None:
            ax.set_ylim(*ylims[k])
        if t_split is not None and t_max is None:
            _time_axis(ax, t, t_split=t_split)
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
    for b in (vmin, vmax):
        if b is not None and np.isfinite(b):
            ax_v.axhline(b, color="0.5", lw=0.8, ls=(0, (4, 3)))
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
    _pi_ticks(ax_phi)
    for ax in (ax_v, ax_phi):
        ax.set_xlabel("t (s)")
        _time_axis(ax, t, t_max, t_split)


def mark_convergence(ax, t, err, threshold: float, text: str) -> float:
    """Draw the threshold (dotted) and, if the errors ``err (T, n)`` settle below it, the
    convergence time (dashed, annotated with ``text.format(threshold=..., tc=...)``, see
    :func:`encircle.metrics.convergence_time`). Returns that time (NaN if never)."""
    from .metrics import convergence_time  # noqa: PLC0415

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
    drawn at ``floor``.
    """
    t = result.t
    err = result.formation_error
    for i in range(result.n):
        e = np.where(err[:, i] >= floor, err[:, i], np.nan) if log else err[:, i]
        ax.plot(t, e, color=uav_color(i), lw=_line_width(result.n, 1.1), label=uav_name(i))
    if log and np.all(err[-1] < floor):
        note = f"lines end where the error falls below {floor:g} m"
        if result.params.get("tau", 0.0) < 0:
            note += " (finite-time convergence: it reaches 0)"
        ax.text(0.99, 0.015, note, transform=ax.transAxes, ha="right", va="bottom",
                fontsize=7, color="0.35")
    mark_convergence(ax, t, err, threshold, "converged ({threshold:g} m): {tc:.1f} s")
    if log:
        ax.set_yscale("log")
        _log_ticks(ax)
        ax.set_ylim(floor * 0.5, max(float(err.max()) * 2.0, 10 * threshold))
    ax.set_xlabel("t (s)")
    _time_axis(ax, t, t_max, t_split)
    ax.set_ylabel("|pᵢ − pₜ − Pᵢ| (m)")


def plot_lambda2(ax, results, *, labels=None, colors=None, reference=None, t_max=None,
                 styles=None, t_split=None):
    """``lambda_2(t)`` of several runs, with an optional reference level (e.g. the final
    square's ``lambda_2``)."""
    results = list(results)
    for k, r in enumerate(results):
        tau = r.params.get("tau", 0.0)
        c = colors[k] if colors is not None else tau_color(tau)
        lab = labels[k] if labels is not None else tau_label(tau)
        kw = styles[k] if styles is not None else {}
        ax.plot(r.t, r.lambda2, color=c, label=lab, **{"lw": 1.4, **kw})
    if reference is not None:
        ax.axhline(reference, color=TARGET_COLOR, lw=0.9, ls=(0, (5, 3)),
                   label=f"final square, λ₂ = {reference:.4f}")
    ax.set_xlabel("t (s)")
    if results:
        _time_axis(ax, results[0].t, t_max, t_split)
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
    _time_axis(ax, t, t_max, t_split)
    ax.set_ylabel("v, v̂ (m/s)")


# --------------------------------------------------------------------------------------
# Fig. 1: scenario snapshots
# --------------------------------------------------------------------------------------

def _links(ax, pos, R, sigma, zorder=1):
    from .graph import weights

    W = weights(pos, R, sigma)
    wmax = W.max() if W.max() > 0 else 1.0
    m = pos.shape[0]
    for i in range(m):
        for j in range(i + 1, m):
            if W[i, j] > 0:
                ax.plot(pos[[i, j], 0], pos[[i, j], 1], color=LINK_COLOR, alpha=0.75,
                        lw=0.4 + 2.6 * W[i, j] / wmax, zorder=zorder, solid_capstyle="round")
    return W


@_styled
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
    fig = _figure((3.8 * len(times), 4.5))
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
        _panel_title(ax, "abcdefgh"[k], f"t = {result.t[j]:.0f} s: {nlinks} links, "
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
    _suptitle(fig, label, title or f"Target-centric formation ({_run_name(result)}, "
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


@_styled
def fig_formation(n=4, delta=100.0, *, angles=None, printed=True, label=None) -> Figure:
    """Fig. 2: desired target-centric formation, ``P_i = delta [cos psi_i, sin psi_i]``.

    Panel (a) is the project's reading ``psi_i = 2 pi i / n`` (reading decision 1) or the
    given ``angles``; with ``printed=True`` panel (b) shows the paper's printed
    ``psi_i = 2 pi i / 3``, which puts UAV 4 on UAV 1's slot (not used).
    """
    ang = (2 * np.pi * np.arange(1, n + 1) / n) if angles is None else np.asarray(angles, float)
    fig = _figure((9.6 if printed else 5.0, 5.0))
    axes = fig.subplots(1, 2 if printed else 1, squeeze=False)[0]
    _geometry_panel(axes[0], ang, delta,
                    rf"(a) used: $\psi_i = 2\pi i/n$, $\psi_{{i+1}} - \psi_i = 2\pi/{n}$")
    if printed:
        pa = 2 * np.pi * np.arange(1, n + 1) / 3
        _geometry_panel(axes[1], pa, delta,
                        r"(b) as printed: $\psi_i = 2\pi i/3$ (alternative, not used)",
                        warn="uav4 gets uav1's slot (480° = 120°): no valid formation")
    _suptitle(fig, label, f"Desired formation of {n} UAVs around the target ({eq('eqn:obj')}): "
                 r"$P_i = \delta\,[\cos\psi_i, \sin\psi_i]$")
    return fig


# --------------------------------------------------------------------------------------
# Fig. 3: the 1-D system
# --------------------------------------------------------------------------------------

@_styled
def fig_1d_convergence(ds, *, label=None) -> Figure:
    """Fig. 3: states of ``eqn:SysDyn1D`` from ``(1, -1)`` for ``tau in [-0.4, 0.4] \\ {0}``.

    Parameters
    ----------
    ds : xarray.Dataset, dims (tau, time) and (time_ex,)
        As built by :func:`encircle.report.data_1d_convergence`: ``x1``, ``x2``
        (``tau``, ``time``) simulated with the project's gains ``k1``,
        ``k2 = k1 + 1 + tau`` (attrs ``k1``); ``x1_exact``, ``x2_exact`` the closed form
        ``eqn:soln1D``; and the worked example at ``tau = -0.4`` on ``time_ex``:
        ``ex_x1_paper`` (the paper's gains k1 = -0.3, k2 = 0.3), ``ex_x1_project``
        (k1 = 0.3, k2 = 0.9) and ``ex_x1_exact``.
    """
    fig = _figure((11.0, 3.9))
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
    _panel_title(axes[0], "a", rf"$x_1$; $k_1$ = {k1:g}, $k_2 = k_1 + 1 + \tau$")
    _panel_title(axes[1], "b", r"$x_2 = \dot x_1$")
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
    _panel_title(ax, "c", "example τ = −0.4: two gain readings")
    _suptitle(fig, label, rf"Influence of $\tau$ on the convergence of the 1-D system ({eq('eqn:SysDyn1D')}) "
                 r"from $(x_1, x_2) = (1, -1)$; RK4, dt = " + f"{ds.attrs.get('dt', 1e-3):g} s")
    return fig


# --------------------------------------------------------------------------------------
# Figs. 4 and 5: observers
# --------------------------------------------------------------------------------------

@_styled
def fig_observer_example(examples, threshold=1e-3, *, label=None) -> Figure:
    """Fig. 4: linear vs fractional observer on the two-state example (``eqn:exmpDynm``).

    Parameters
    ----------
    examples : dict
        ``{"linear": ObserverExample, "fractional": ObserverExample}`` from
        :func:`encircle.observers.observer_example`.
    threshold : float
        Error level whose first-stay-below time is marked in panel (c).
    """
    fig = _figure((11.0, 3.7))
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
    _log_ticks(axes[2])
    axes[2].set_ylim(1e-9, 10)
    for k, ax in enumerate(axes):
        ax.set_xlabel("t (s)")
        ax.set_xlim(t[0], t[-1])
    axes[0].set_ylabel(r"$y_1$, $\hat y_1$")
    axes[1].set_ylabel(r"$y_2$, $\hat y_2$")
    axes[2].set_ylabel(r"$\max_k |y_k - \hat y_k|$")
    for ax in axes:
        ax.legend(fontsize=7.2)
    _panel_title(axes[0], "a", "output $y_1$")
    _panel_title(axes[1], "b", "unmeasured state $y_2$")
    _panel_title(axes[2], "c", "estimation error")
    _suptitle(fig, label, f"Linear ({eq('eqn:linObsv')}) and fractional-power ({eq('eqn:nonlinObsv')}, powers 3/5, 1/5) "
                 "observers; states from [1, −1], estimates from [−1, 1]")
    return fig


@_styled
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
    fig = _figure((11.0, 3.9))
    axes = fig.subplots(1, len(kinds) + 1, sharex=True)
    for k, kind in enumerate(kinds):
        r = results[kind]
        plot_speed_estimates(axes[k], r, t_max=t_max)
        _panel_title(axes[k], "abc"[k], f"{kind} observer: v (solid), v̂ (dashed)")
    axes[0].legend(fontsize=7.2, loc="upper right")
    ax = axes[-1]
    for kind in kinds:
        r = results[kind]
        from .metrics import convergence_time

        e = np.abs(r.speeds[:, :r.n] - r.speed_estimates).max(axis=1)
        tt = convergence_time(r.t, e, threshold)   # = Result.metrics()["speed_est_time"]
        col = OBSERVER_COLORS.get(kind, "0.3")
        ax.plot(r.t, np.maximum(e, 1e-12), color=col, lw=1.3,
                label=f"{kind}: < {threshold:g} m/s from t = {tt:.1f} s")
        if np.isfinite(tt):
            ax.axvline(tt, color=col, lw=0.8, ls="--")
    ax.axhline(threshold, color="0.4", lw=0.8, ls=":")
    ax.set_yscale("log")
    _log_ticks(ax)
    ax.set_ylim(1e-8, 30)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("maxᵢ |vᵢ − v̂ᵢ| (m/s)")
    ax.legend(fontsize=7.2, loc="upper right")
    _panel_title(ax, "abcd"[len(kinds)], "speed estimation error")
    r0 = results[kinds[0]]
    _suptitle(fig, label, f"Speed observers during the formation run ({_run_name(r0)}); "
                 "estimates start at (v_min + v_max)/2")
    return fig


# --------------------------------------------------------------------------------------
# Figs. 6-10: one run in four panels
# --------------------------------------------------------------------------------------

def run_input_limits(results, margin=1.5):
    """Common symlog limits ``((lo, hi), (lo, hi))`` for :func:`plot_inputs` over runs."""
    lims = []
    for k in range(2):
        lo = min(float(r.inputs[..., k].min()) for r in results)
        hi = max(float(r.inputs[..., k].max()) for r in results)
        lims.append((min(lo * margin, -1.0), max(hi * margin, 1.0)))
    return tuple(lims)


@_styled
def fig_run(result, *, title=None, input_limits=None, t_max=None, threshold=1.0,
            t_split="auto", label=None) -> Figure:
    """Figs. 6-10: (a) trajectories, (b) inputs, (c) speed and heading, (d) errors.

    Parameters
    ----------
    result : Result
    title : str, optional
        Figure title (default: the run's name and powers).
    input_limits : ((lo, hi), (lo, hi)), optional
        Fixed limits of the two input axes (see :func:`run_input_limits`), so that runs
        with different ``tau`` can be compared by eye.
    t_max : float, optional
        Time range of panels (b)-(d) (linear axis).
    threshold : float
        Convergence threshold (m) marked in (d).
    t_split : float, "auto" or None
        Without ``t_max``: the time axes of (b)-(d) change scale here, so that the transient
        gets most of the width (:func:`split_time_axis`); ``"auto"``:
        :func:`transient_end` of the run; None: one linear axis.
    """
    if t_split == "auto":
        t_split = transient_end(result, threshold)
    fig = _figure((11.5, 7.6))
    top, bottom = fig.subfigures(2, 1, height_ratios=[1.0, 1.0])
    sa, sb = top.subfigures(1, 2, width_ratios=[1.15, 1.0])
    sc, sd = bottom.subfigures(1, 2, width_ratios=[1.15, 1.0])
    ax_a = sa.subplots()
    plot_trajectories(ax_a, result)
    _panel_title(ax_a, "a", "trajectories in Cartesian coordinates")
    ax_dv, ax_dphi = sb.subplots(2, 1, sharex=True)
    plot_inputs(ax_dv, ax_dphi, result, ylims=input_limits, t_max=t_max, t_split=t_split)
    ax_dv.label_outer()
    _panel_title(ax_dv, "b", "control inputs u = [v′, φ′] (symlog axes)")
    ax_v, ax_phi = sc.subplots(2, 1, sharex=True)
    plot_speed_heading(ax_v, ax_phi, result, t_max=t_max, t_split=t_split)
    ax_v.label_outer()
    _panel_title(ax_v, "c", "speed and heading")
    ax_d = sd.subplots()
    plot_errors(ax_d, result, threshold=threshold, t_max=t_max, t_split=t_split)
    if result.n <= MAX_LEGEND_UAVS:
        h, lab = ax_d.get_legend_handles_labels()
        ax_d.legend(h, lab, ncols=1, fontsize=7.5, loc="upper right")
    _panel_title(ax_d, "d", "position errors to the desired slots")
    p = result.params
    if title is None:
        title = (f"{_run_name(result)}: α₁ = {p.get('alpha1', float('nan')):.3g}, "
                 f"α₂ = {p.get('alpha2', float('nan')):.3g}")
    _suptitle(fig, label, title)
    return fig


@_styled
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
        ``t_split``, is the transient (:func:`split_time_axis`); ``"auto"``:
        :func:`transient_end` of the runs.
    """
    results = list(results)
    if t_split == "auto":
        t_split = transient_end(results) if results else None
    fig = _figure((7.4, 4.4))
    ax = fig.subplots()
    plot_lambda2(ax, results, labels=labels, colors=colors, reference=reference, t_max=t_max,
                 t_split=t_split)
    # the legend below the axes: the curves converge to the reference at the upper right
    fig.legend(*ax.get_legend_handles_labels(), loc="outside lower center",
               ncols=min(6, len(results) + (reference is not None)), fontsize=7.8)
    if title or label:
        ax.set_title(f"{label}: {title}" if label and title else (title or label), loc="left")
    return fig


# ---- The proof's key step: Lemma 1 and the residual against F -----------------------

@_styled
def fig_lemma1(ds, *, label=None) -> Figure:
    """Lemma 1 (``eqn:funcResidue``, ``ineq:err3``): ``f_bar(r)`` and its bound.

    Panel (a) draws the function and the bound per power, panel (b) the power a bound
    needs (``alpha = 1 - log2(1 + eps)``) with the paper's powers on it.

    Parameters
    ----------
    ds : xarray.Dataset, dims (power, r) and (eps,)
        As built by :func:`encircle.report.data_lemma1`: ``f`` (``power``, ``r``) for the
        paper's fractional powers (coords ``alpha``, ``tau``, ``which``), ``bound``
        (``power``) = ``2^(1-alpha) - 1``, ``f_max`` (``power``) the largest value on the
        grid, and ``alpha_of_eps`` (``eps``) = ``1 - log2(1 + eps)``.
    """
    fig = _figure((11.0, 4.1))
    ax, bx = fig.subplots(1, 2, width_ratios=[1.35, 1.0])
    r = ds["r"].values
    for k in range(ds.sizes["power"]):
        sel = ds.isel(power=k)
        a = float(sel["alpha"])
        tau = float(sel["tau"])
        which = str(sel["which"].values)
        col = tau_color(tau)
        ls = "-" if which == "alpha1" else (0, (5, 2))
        ax.plot(r, sel["f"].values, color=col, ls=ls,
                label=rf"$\{which[:-1]}_{which[-1]}$ = {a:.3g} ({tau_label(tau)})")
        ax.axhline(float(sel["bound"]), color=col, ls=ls, lw=0.8, alpha=0.7)
        ax.annotate(f"bound {float(sel['bound']):.3f}", xy=(r[-1], float(sel["bound"])),
                    xytext=(-2, 2), textcoords="offset points", ha="right", va="bottom",
                    fontsize=7, color=col)
    ax.axvline(1.0, color="0.6", lw=0.6)
    ax.set_xscale("log")
    _log_ticks(ax, "x")
    ax.set_xlim(r[0], r[-1])
    ax.set_ylim(bottom=0)
    ax.set_xlabel(r"$r = |p_j - p_t| / |p_i - p_t|$")
    ax.set_ylabel(r"$\bar f(r)$")
    ax.legend(fontsize=7.5, loc="upper left")
    _panel_title(ax, "a", r"residual function and its bound $2^{1-\alpha} - 1$ (thin lines)")
    eps = ds["eps"].values
    bx.plot(eps, ds["alpha_of_eps"].values, color="k", lw=1.4,
            label=r"$\alpha = 1 - \log_2(1 + \epsilon)$")
    for k in range(ds.sizes["power"]):
        sel = ds.isel(power=k)
        a, b, fm = float(sel["alpha"]), float(sel["bound"]), float(sel["f_max"])
        col = tau_color(float(sel["tau"]))
        bx.plot(b, a, "o", color=col, ms=6, zorder=5)
        bx.plot(fm, a, "D", mfc="white", mec=col, ms=5, zorder=5)
        bx.plot([fm, b], [a, a], color=col, lw=0.8)
    bx.plot([], [], "o", color="0.3", label=r"bound $\epsilon = 2^{1-\alpha} - 1$")
    bx.plot([], [], "D", mfc="white", mec="0.3", label=r"measured $\max_r \bar f(r)$")
    bx.set_xlabel(r"$\epsilon$ (guaranteed bound on $\bar f$)")
    bx.set_ylabel(r"power $\alpha$")
    bx.set_xlim(0, eps[-1])
    bx.legend(fontsize=7.5, loc="upper right")
    _panel_title(bx, "b", r"power needed for a bound $\epsilon$; the paper's powers")
    _suptitle(fig, label, f"Lemma 1: the residual function of {eq('eqn:funcResidue')} for the paper's fractional "
                 r"powers ($\tau$ < 0)")
    return fig


@_styled
def fig_proof_terms(ds, *, t_max=40.0, label=None) -> Figure:
    """The residual ``r_s`` against the homogeneous part ``F`` (``eqn:NLerrSP``) along the
    runs, and ``||(L_n+B_n)^-1||`` against the paper's bound 1 (``eqn:normMat``).

    Parameters
    ----------
    ds : xarray.Dataset, dims (run, time)
        As built by :func:`encircle.report.data_proof_terms`: ``F_norm``, ``r_s_norm``,
        ``ratio`` (NaN where ``F`` is negligible), ``inv_norm`` over (``run``, ``time``),
        with coords ``set`` and ``tau`` on ``run``; attr ``paper_bound``.
    """
    sets = list(dict.fromkeys(ds["set"].values.tolist()))
    fig = _figure((11.0, 8.4))
    axes = fig.subplots(3, len(sets), sharex=True, squeeze=False)
    t = ds["time"].values
    for c, s in enumerate(sets):
        runs = [k for k in range(ds.sizes["run"]) if ds["set"].values[k] == s]
        for k in runs:
            sel = ds.isel(run=k)
            tau = float(sel["tau"])
            col = tau_color(tau)
            axes[0, c].plot(t, np.maximum(sel["F_norm"].values, 1e-14), color=col, lw=1.2,
                            label=tau_label(tau))
            if tau != 0.0:
                axes[0, c].plot(t, np.maximum(sel["r_s_norm"].values, 1e-14), color=col,
                                lw=1.0, ls=(0, (3, 1.5)))
                axes[1, c].plot(t, sel["ratio"].values, color=col, lw=1.2, label=tau_label(tau))
            axes[2, c].plot(t, sel["inv_norm"].values, color=col, lw=1.2, label=tau_label(tau))
        axes[0, c].set_yscale("log")
        _log_ticks(axes[0, c])
        axes[0, c].set_ylim(1e-6, None)
        axes[0, c].set_ylabel(r"$\|F\|$ (solid), $\|r_s\|$ (dashed) (m/s$^2$)")
        _panel_title(axes[0, c], "abcdef"[c], f"set {s}: homogeneous part and residual")
        axes[1, c].set_yscale("log")
        _log_ticks(axes[1, c])
        axes[1, c].axhline(0.1, color="0.4", lw=0.8, ls=":")
        axes[1, c].axhline(1.0, color=WARNING_COLOR, lw=0.8, ls=":")
        axes[1, c].text(1.0, 0.1, "0.1  ", transform=axes[1, c].get_yaxis_transform(),
                        ha="right", va="bottom", fontsize=7, color="0.3")
        axes[1, c].text(1.0, 1.0, r"1: $\|r_s\| = \|F\|$  ",
                        transform=axes[1, c].get_yaxis_transform(), ha="right", va="bottom",
                        fontsize=7, color=WARNING_COLOR)
        axes[1, c].set_ylim(1e-3, 2.0)
        axes[1, c].set_ylabel(r"$\|r_s\| / \|F\|$")
        _panel_title(axes[1, c], "abcdef"[len(sets) + c],
                     rf"set {s}: ratio where $\|F\|$ > {ds.attrs.get('f_floor', 1e-3):g} max")
        axes[2, c].axhline(ds.attrs.get("paper_bound", 1.0), color="k", lw=1.2, ls="--",
                           label=f"paper's bound ({eq('eqn:normMat')})")
        axes[2, c].set_ylim(0, 1.1 * float(np.nanmax(ds["inv_norm"].values)))
        axes[2, c].set_ylabel(r"$\|(L_n + B_n)^{-1}\|_2$")
        axes[2, c].set_xlabel("t (s)")
        _panel_title(axes[2, c], "abcdef"[2 * len(sets) + c],
                     f"set {s}: true inverse norm vs the paper's bound 1")
        for ax in axes[:, c]:
            ax.set_xlim(t[0], min(t[-1], t_max) if t_max else t[-1])
    axes[0, 0].legend(fontsize=7.2, ncols=2, loc="upper right")
    axes[2, 0].legend(fontsize=7.2, ncols=2, loc="center right")
    _suptitle(fig, label, rf"The proof's key step measured: $\dot Z = F(Z) + R(Z)$ ({eq('eqn:NLerrSP1')}), "
                 r"$r_s = -[(L_n+B_n)\otimes I_2]^{-1}(k_1\xi_1 + k_2\xi_2)$")
    return fig


# --------------------------------------------------------------------------------------
# The claims against tau
# --------------------------------------------------------------------------------------

#: axis labels of the claims figure
_CLAIM_AXES = {
    "smoothness": r"smoothness: total variation of $p''$ (m/s$^2$)",
    "effort": r"effort: $\int \sum_i |p''_i|\,dt$ (m/s)",
    "peak_dv": "peak |v′| (m/s²)",
    "peak_dphi": "peak |φ′| (rad/s)",
    "lambda2_tv": "total variation of λ₂(t)",
    "lambda2_max_rate": "max |dλ₂/dt| (1/s)",
    "convergence_time": "convergence time (s)",
    "time_on_bound": "time on a speed bound (s)",
}


@_styled
def fig_claims(table, verdicts=None, *, panels=None, label=None) -> Figure:
    """The metrics that decide the paper's four claims, against ``tau``, per set.

    Short horizontal bars mark the means over ``tau < 0`` and ``tau > 0`` that the rule of
    :func:`encircle.claims.evaluate` compares.

    Parameters
    ----------
    table : pandas.DataFrame
        One row per run with columns ``set``, ``tau`` and the metrics
        (:func:`encircle.claims.metrics_table`).
    verdicts : list of Verdict, optional
        From :func:`encircle.claims.evaluate`; each panel's title then says the verdict.
    panels : sequence of (metric, claim number), optional
        Default: smoothness (1), effort (2), peak_dv (2), lambda2_tv (3),
        lambda2_max_rate (3), convergence_time (4).
    """
    panels = panels or (("smoothness", 1), ("effort", 2), ("peak_dv", 2), ("lambda2_tv", 3),
                        ("lambda2_max_rate", 3), ("convergence_time", 4))
    vmap = {v.number: v for v in (verdicts or [])}
    fig = _figure((11.0, 6.6))
    axes = fig.subplots(2, 3).ravel()
    for ax, (metric, num) in zip(axes, panels):
        ax.axvspan(-0.25, 0.0, color=tau_color(-0.1), alpha=0.08, lw=0)
        ax.axvspan(0.0, 0.25, color=tau_color(0.1), alpha=0.10, lw=0)
        v = vmap.get(num)
        comps = {}
        if v is not None:
            for c in tuple(v.deciding) + tuple(v.supporting):
                if c.metric == metric:
                    comps[c.set] = c
        for s, sty in SET_STYLES.items():
            sub = table[table["set"] == s].sort_values("tau")
            if sub.empty:
                continue
            ax.plot(sub["tau"], sub[metric], color="0.35", ls=sty["ls"], lw=1.0, zorder=2)
            for tau, val in zip(sub["tau"], sub[metric]):
                ax.plot(tau, val, sty["marker"], color=tau_color(tau), ms=6.5, zorder=3,
                        mec="white" if s == "A" else "k", mew=0.6)
            c = comps.get(s)
            if c is not None:
                for lo, hi, m in ((-0.22, -0.08, c.neg_mean), (0.08, 0.22, c.pos_mean)):
                    if np.isfinite(m):
                        ax.plot([lo, hi], [m, m], color="k", lw=2.2, ls=sty["ls"], zorder=4,
                                solid_capstyle="butt", alpha=0.75)
        if metric.startswith("peak") or metric == "smoothness":
            ax.set_yscale("log")
            _log_ticks(ax, plain=True)
        ax.set_xlim(-0.25, 0.25)
        ax.set_xticks([-0.2, -0.1, 0.0, 0.1, 0.2])
        ax.set_xlabel("τ")
        ax.set_ylabel(_CLAIM_AXES.get(metric, metric))
        head = f"claim {num}"
        deciding = v is not None and metric in v.claim.deciding
        if v is not None:
            head += " (" + v.claim.short.replace("lambda_2", "λ₂") + ")"
            head += (": " + v.text) if deciding else ", supporting metric"
        color = "k"
        if deciding:
            color = HOLDS_COLOR if v.holds else FAILS_COLOR
        ax.set_title(head, loc="left", color=color, fontsize=9)
    handles = [Line2D([], [], color="0.35", ls=SET_STYLES[s]["ls"], marker=SET_STYLES[s]["marker"],
                      mfc="0.6", mec="white" if s == "A" else "k") for s in SET_STYLES]
    handles.append(Line2D([], [], color="k", lw=2.2, alpha=0.75))
    fig.legend(handles, [f"set {s}" for s in SET_STYLES] +
               ["mean over τ < 0 and over τ > 0 (the rule compares these)"],
               loc="outside lower center", ncols=3)
    _suptitle(fig, label, "The paper's claims for τ < 0 (blue) against τ > 0 (red), measured")
    return fig


# --------------------------------------------------------------------------------------
# Saving
# --------------------------------------------------------------------------------------

def save_figure(fig: Figure, stem, formats=("png", "pdf"), dpi=150) -> list[Path]:
    """Write ``fig`` as ``stem.<fmt>`` for each format; returns the paths."""
    stem = Path(stem)
    stem.parent.mkdir(parents=True, exist_ok=True)
    out = []
    for k, fmt in enumerate(formats):
        p = stem.with_name(stem.name + "." + fmt)
        fig.savefig(p, dpi=dpi, format=fmt, metadata=_metadata(fmt))
        if k == 0 and len(formats) > 1:
            # the layout is solved at the first save; the other formats reuse it
            fig.set_layout_engine("none")
        out.append(p)
    return out


def _metadata(fmt):
    if fmt == "png":
        return {"Software": "encircle"}
    if fmt == "pdf":
        return {"Creator": "encircle", "CreationDate": None}
    return None


@_styled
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
    if kind == "trajectories":
        fig = _figure((7.5, 4.6))
        ax = fig.subplots()
        plot_trajectories(ax, result)
        ax.set_title("Trajectories", loc="left")
        return _named(fig, result)
    if kind not in _TIME_PLOTS:
        raise ValueError(f"unknown plot kind {kind!r}")
    rows, height, draw, title = _TIME_PLOTS[kind]
    fig = _figure((7.8, height))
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
    name = _run_name(result)
    if name:
        fig.suptitle(name, fontsize=9, x=0.99, ha="right")
    return fig


#: the per-run plots written by :func:`plot_run`, in order
RUN_PLOTS = ("trajectories", "inputs", "speed_heading", "errors", "lambda2")


def plot_run(result, out_dir, formats=("png",), dpi=150, t_max=None) -> list[Path]:
    """Write the standard per-run plots of ``result`` into ``out_dir``.

    Files: ``trajectories``, ``inputs``, ``speed_heading``, ``errors``, ``lambda2`` and,
    when the run had an observer, ``speed_estimates``; one file per format each.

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
    kinds = list(RUN_PLOTS)
    if result.speed_estimates is not None:
        kinds.append("speed_estimates")
    paths = []
    for kind in kinds:
        fig = _single(kind, result, t_max=t_max)
        paths += save_figure(fig, out_dir / kind, formats=formats, dpi=dpi)
    return paths
