"""Animation of one run: the UAVs and the target moving, the desired slots ``p_t + P_i``
moving with the target (small hollow markers, in each UAV's colour: a formation that trails
its target is seen behind its slots), the communication graph's live edges shaded by their
weight ``a_ij`` (``eqn:adj``, Eq. (3)), and ``lambda_2(t)`` beside it.

The animation speaks the static figures' language (:mod:`encircle.outputs.style`): each UAV keeps
its colour and its name (``uav1``, ..., ``target``) for the whole animation, the GIF's
palette is fixed before the first frame and holds those colours exactly.

- **Camera** (``view``): ``"fit"`` (default) follows the formation, framing every agent at
  each instant (smoothed, so that it does not jitter); ``"target"`` keeps the target at the
  centre; ``"world"`` shows the whole path on a fixed frame; ``"orbit"`` draws the run in
  the target's frame, turning with a rotating formation's slots (``formation.orbit_rate``,
  :func:`encircle.model.orbit.target_frame`), so that the slots stand still and each UAV's
  path is its approach to its slot (fixed slots: the translating frame).
- **Time** (``warp``): ``"change"`` (default) spends the frames where things change: frames
  are placed at equal steps of a measure that grows with the change of the log formation
  error and of ``lambda_2`` (plus a uniform part, so the steady state still moves);
  ``"linear"`` samples time evenly.
- **Many UAVs**: above :data:`MAX_LEGEND_UAVS` no per-UAV legend and thinner, smaller marks;
  above :data:`MAX_LINK_UAVS` UAVs (a swarm) the links are not drawn (counted in the
  caption), each UAV is coloured by its formation error (one colour bar, the colours of the
  report's large-swarm figures, :mod:`encircle.outputs.swarm_plots`), the dots are sized by the
  slots' spacing on screen so that neighbours never merge, a panel of the formation errors
  (median and maximum) runs under ``lambda_2``, and the ``lambda_2`` axis spans its data;
  above :data:`MAX_TRAIL_UAVS` UAVs there are no trails.

GIF through Pillow (always available); MP4 through ffmpeg, only where an ``ffmpeg`` binary
exists. :func:`animation` gives a notebook an animation object that shows itself as an
HTML player and, never drawn on a screen, is dropped without a warning.
"""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np

from encircle.errors import ValidationError, check_choice, check_int, check_real
from encircle.model.faults import Fault, Faults
from encircle.model.graph import weights
from encircle.model.orbit import rotate, target_frame
from encircle.outputs.style import (
    LINK_CMAP,
    RC,
    SWARM_ERROR_CMAP,
    SWARM_UAVS,
    TARGET_COLOR,
    UAV_COLORS,
    WARNING_COLOR,
    agent_colors,
    agent_names,
)
from encircle.outputs.time_axes import split_time_axis, transient_end

__all__ = ["animate", "animation", "AnimationError", "frame_indices", "change_measure",
           "slot_offsets", "camera", "gif_palette", "VIEWS", "WARPS", "MAX_LEGEND_UAVS", "MAX_LINK_UAVS",
           "MAX_TRAIL_UAVS"]

#: camera modes of :func:`animate`
VIEWS = ("fit", "target", "world", "orbit")
#: frame placements of :func:`animate`
WARPS = ("change", "linear")
#: above this many UAVs: no per-UAV legend, smaller markers
MAX_LEGEND_UAVS = 12
#: above this many UAVs the links are not drawn (their number grows like n^2) and the UAVs
#: are coloured by their formation error (the static figures' swarm threshold)
MAX_LINK_UAVS = SWARM_UAVS
#: above this many UAVs no trails (at a swarm's scale they are noise over the formation)
MAX_TRAIL_UAVS = 256
#: the formation error drawn at the bottom of the colour scale (m)
_ERROR_FLOOR = 1e-2
#: share of the frames spread evenly in time when ``warp="change"``
_UNIFORM_SHARE = 0.25
#: the cursor on the lambda_2 panel
_CURSOR_COLOR = WARNING_COLOR


class AnimationError(ValueError):
    """The animation cannot be written (unknown format, no ffmpeg)."""


def frame_indices(T: int, frames: int, measure=None) -> np.ndarray:
    """At most ``frames`` indices into ``T`` output times, first and last kept.

    Parameters
    ----------
    T : int
        Number of output times.
    frames : int
        Largest number of frames.
    measure : array_like, shape (T,), optional
        A non-decreasing measure of progress (e.g. :func:`change_measure`); frames are
        placed at equal steps of it. Default: evenly in the index (time).

    Returns
    -------
    numpy.ndarray of int, shape (<= frames,)
        Increasing indices.
    """
    if T <= frames:
        return np.arange(T)
    if measure is None:
        return np.unique(np.round(np.linspace(0, T - 1, frames)).astype(int))
    s = np.asarray(measure, float)
    if s.shape != (T,) or not np.all(np.isfinite(s)) or np.any(np.diff(s) < 0):
        raise ValidationError("measure", s, f"a finite non-decreasing array of shape ({T},)")
    if s[-1] <= s[0]:
        return frame_indices(T, frames)
    levels = np.linspace(s[0], s[-1], frames)
    idx = np.searchsorted(s, levels, side="left").clip(0, T - 1)
    idx[0], idx[-1] = 0, T - 1
    return np.unique(idx)


def change_measure(result, floor: float = 1e-2) -> np.ndarray:
    """Cumulative change of a run, shape ``(T,)``, from 0 to 1.

    The sum of three parts of equal total weight after normalising: the change of
    ``log10(max_i |p_i - p_t - P_i| + floor)`` (the formation converging), the change of
    ``lambda_2`` (the graph reshaping), and time itself with the share
    ``_UNIFORM_SHARE`` (so that the steady state still gets frames).
    """
    err = np.log10(result.formation_error.max(axis=1) + floor)
    parts = []
    for y in (err, np.nan_to_num(np.asarray(result.lambda2, float))):
        d = np.abs(np.diff(y))
        parts.append(d / d.sum() if d.sum() > 0 else np.zeros_like(d))
    t = np.asarray(result.t, float)
    dt = np.diff(t) / (t[-1] - t[0])
    d = (1.0 - _UNIFORM_SHARE) * 0.5 * (parts[0] + parts[1]) + _UNIFORM_SHARE * dt
    return np.concatenate(([0.0], np.cumsum(d))) / d.sum()


def slot_offsets(result) -> list[tuple[float, np.ndarray, np.ndarray]]:
    """The desired offsets over a run: ``[(t, offsets (n, 2), flying (n,) bool)]``, each
    entry holding from its time on (the first at 0).

    A ``"drop"`` fault removes its UAV's slot from its time on, and ``reslot =
    "redistribute"`` moves the survivors' slots then (:meth:`encircle.Faults.offsets_over_time`,
    rebuilt from ``result.params``, so a loaded result is drawn as the one simulated).
    """
    off = np.asarray(result.offsets, float)
    n = off.shape[0]
    p = result.params
    try:
        faults = Faults([Fault(int(f["uav"]), float(f["t"]), f.get("kind", "drop"))
                         for f in p.get("faults") or ()], reslot=p.get("reslot") or "none")
    except (KeyError, TypeError, ValueError):  # a record this version cannot read: as given
        return [(0.0, off, np.ones(n, dtype=bool))]
    drops = sorted((f.t, f.uav - 1) for f in faults.faults if f.kind == "drop")
    times = sorted({0.0} | {t for t, _ in drops})
    steps = faults.offsets_over_time(off) if faults.reslot != "none" else [(0.0, off)]
    out = []
    for t in times:
        cur = [o for t0, o in steps if t0 <= t][-1]
        flying = np.ones(n, dtype=bool)
        for td, i in drops:
            if td <= t:
                flying[i] = False
        out.append((t, cur, flying))
    return out


def _smooth(x, w):
    """Centred moving average along axis 0 over ``2w + 1`` samples (edges: shorter)."""
    if w <= 0 or len(x) < 3:
        return x
    c = np.cumsum(np.concatenate([np.zeros((1,) + x.shape[1:]), x]), axis=0)
    n = len(x)
    lo = np.clip(np.arange(n) - w, 0, n)
    hi = np.clip(np.arange(n) + w + 1, 0, n)
    return (c[hi] - c[lo]) / (hi - lo).reshape((-1,) + (1,) * (x.ndim - 1))


def camera(positions, view: str = "fit", margin: float = 0.15, min_half: float = 20.0):
    """Centre and half-width (m) of a square view per frame.

    Parameters
    ----------
    positions : numpy.ndarray, shape (F, n + 1, 2)
        Agents' positions at the frames (the target last).
    view : {"fit", "target", "world", "orbit"}
        Follow the formation, centre on the target (``"orbit"``: the same, the positions
        being in the target's frame already), or one frame for the whole path.
    margin : float
        Relative margin around the agents.
    min_half : float
        Smallest half-width (m).

    Returns
    -------
    centre : numpy.ndarray, shape (F, 2)
    half : numpy.ndarray, shape (F,)
    """
    check_choice("view", view, VIEWS)
    P = np.asarray(positions, float)
    F = P.shape[0]
    if view == "world":
        lo, hi = P.reshape(-1, 2).min(axis=0), P.reshape(-1, 2).max(axis=0)
        half = max(0.5 * float(np.max(hi - lo)) * (1 + margin), min_half)
        return np.tile(0.5 * (lo + hi), (F, 1)), np.full(F, half)
    if view in ("target", "orbit"):
        centre = P[:, -1]
        half = np.abs(P - centre[:, None]).max(axis=(1, 2))
    else:
        lo, hi = P.min(axis=1), P.max(axis=1)
        centre = 0.5 * (lo + hi)
        half = 0.5 * (hi - lo).max(axis=1)
    w = max(1, F // 50)
    # the frame may only shrink slowly: running max then average, so nothing leaves it
    padded = np.concatenate([np.full(w, half[0]), half, np.full(w, half[-1])])
    runmax = np.array([padded[k:k + 2 * w + 1].max() for k in range(F)])
    half = np.maximum(_smooth(runmax, w) * (1 + margin), min_half)
    if view == "fit":
        centre = _smooth(centre, w)
    # whatever the smoothing did, every agent stays inside its frame
    half = np.maximum(half, np.abs(P - centre[:, None]).max(axis=(1, 2)) * (1 + 0.5 * margin))
    return centre, half


class _Scene:
    """The figure and its artists; ``draw(f)`` updates them to frame ``f``."""

    def __init__(self, result, frames: int, dpi: int, trail: float, view: str = "fit",
                 warp: str = "change"):
        from matplotlib import rc_context
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.collections import LineCollection
        from matplotlib.colors import LogNorm, Normalize, to_rgba
        from matplotlib.figure import Figure
        from matplotlib.lines import Line2D

        try:
            R, sigma = float(result.params["R"]), float(result.params["sigma"])
        except (KeyError, TypeError, ValueError):
            raise AnimationError("result has no graph parameters (params R and sigma)") from None
        t, pos, lam = result.t, result.positions, np.asarray(result.lambda2, float)
        if not np.all(np.isfinite(pos)):
            raise ValidationError("result.positions", pos, "finite (the run diverged or "
                                  "failed: nothing to animate)")
        n = result.n
        # the slots' rotation, and "orbit": the run in the target's frame turning with them
        self.rate = 0.0 if view == "orbit" else result.orbit_rate
        if view == "orbit":
            pos = target_frame(pos, t, result.orbit_rate)
        self.t, self.pos, self.lam, self.n = t, pos, lam, n
        measure = change_measure(result) if warp == "change" else None
        self.idx = frame_indices(len(t), frames, measure)
        self.slot_steps = slot_offsets(result)
        framed = pos[self.idx]
        if n <= MAX_LINK_UAVS:  # the camera frames the slots too: a trailing formation shows
            slots = np.stack([self._slots(f) for f in range(len(self.idx))])
            slots = np.where(np.isfinite(slots), slots, framed[:, :n])  # a dropped UAV's
            framed = np.concatenate([framed[:, :n], slots, framed[:, n:]], axis=1)
        self.centre, self.half = camera(framed, view)
        self.links = n <= MAX_LINK_UAVS
        if self.links:
            self.iu, self.ju = np.triu_indices(n + 1, 1)
            # the live edges of each frame: weights of every pair (eqn:adj), 0 out of range
            self.W = weights(pos[self.idx], R, sigma)[:, self.iu, self.ju]
        many = n > MAX_LEGEND_UAVS
        self.swarm = swarm = n > MAX_LINK_UAVS
        colors = agent_colors(n)
        self.rgba = np.array([to_rgba(c) for c in colors])
        self.err = np.asarray(result.formation_error, float)

        with rc_context(RC):
            fig = Figure(figsize=(10, 4.6), dpi=dpi, layout="constrained")
            FigureCanvasAgg(fig)
            if swarm:      # lambda_2 over the formation errors on the right
                gs = fig.add_gridspec(2, 2, width_ratios=(1.25, 1))
                ax = fig.add_subplot(gs[:, 0])
                axl, axe = fig.add_subplot(gs[0, 1]), fig.add_subplot(gs[1, 1])
            else:
                ax, axl = fig.subplots(1, 2, width_ratios=(1.25, 1))
                axe = None
            # the whole path, faint (only the target's when the UAVs are many)
            paths = [pos[:, n]] if many else [pos[:, i] for i in range(n + 1)]
            ax.add_collection(LineCollection(paths, colors=[TARGET_COLOR] if many else colors,
                                             linewidths=0.5, alpha=0.25, zorder=0))
            ax.set_aspect("equal", adjustable="box")
            ax.set(xlabel="x (m)", ylabel="y (m)")
            if self.links:
                # weights lie in [exp(-sigma), 1]: a log scale shows the weak links near R
                norm = LogNorm(vmin=np.exp(-sigma), vmax=1.0) if sigma > 0 else Normalize(0, 1)
                self.edges = LineCollection([], cmap=LINK_CMAP, norm=norm, zorder=1,
                                            linewidths=1.6 if n <= MAX_LEGEND_UAVS else 0.4)
                ax.add_collection(self.edges)
                cb = fig.colorbar(self.edges, ax=ax, fraction=0.04, pad=0.02)
                cb.set_label("link weight aᵢⱼ (Eq. 3)")
            else:
                self.edges = None
            dt = float(np.median(np.diff(t))) if len(t) > 1 else 1.0
            # many UAVs: short, thin, faint trails (else they hide the formation); none for
            # a swarm of more than MAX_TRAIL_UAVS
            trail = trail if not many else trail * (MAX_LEGEND_UAVS / n) ** 0.5
            self.k_trail = max(1, int(round(trail / dt)))
            self.trail_step = max(1, self.k_trail // 40)
            self.trails = None
            if n <= MAX_TRAIL_UAVS and trail > 0:
                self.trails = LineCollection([], colors="0.55" if swarm else colors,
                                             linewidths=0.3 if many else 1.2,
                                             alpha=0.5 if many else 1.0, zorder=2)
                ax.add_collection(self.trails)
            if swarm:
                from matplotlib.colors import LogNorm as _Log

                # here, not at the top: swarm_plots imports matplotlib.figure, which the
                # command line's error path (AnimationError) should not wait for
                from encircle.outputs.swarm_plots import marker_area, slot_spacing

                # the axes are about 0.45 of the 10-inch width: slots this many points apart
                ax_pt = 0.45 * 10.0 * 72.0
                spacing_pt = slot_spacing(result.offsets) * ax_pt / (2.0 * np.median(self.half))
                size = marker_area(n, spacing_pt, fill=0.5)
                self.err_norm = _Log(vmin=_ERROR_FLOOR,
                                     vmax=max(float(np.nanmax(self.err)), 10 * _ERROR_FLOOR))
                self.dots = ax.scatter(pos[0, :n, 0], pos[0, :n, 1],
                                       c=np.maximum(self.err[0], _ERROR_FLOOR),
                                       cmap=SWARM_ERROR_CMAP, norm=self.err_norm, s=size,
                                       zorder=3, marker="o", linewidths=0.0)
                cb = fig.colorbar(self.dots, ax=ax, fraction=0.04, pad=0.02)
                cb.set_label("formation error |pᵢ − pₜ − Pᵢ| (m)")
            else:
                size = 28.0 if not many else max(2.0, 28.0 * (MAX_LEGEND_UAVS / n))
                self.dots = ax.scatter(pos[0, :n, 0], pos[0, :n, 1], c=colors[:n], s=size,
                                       zorder=3, marker="o", edgecolors="white",
                                       linewidths=0.5 if not many else 0.0)
            # the desired slots p_t + P_i, hollow and under the dots: a UAV in place covers
            # its slot, one trailing its target is seen behind it
            slot_size = (size * 2.6 if swarm else size * 1.9)
            self.slots = ax.scatter(pos[0, :n, 0], pos[0, :n, 1], s=slot_size,
                                    facecolors="none", zorder=2.5, marker="o",
                                    edgecolors="0.6" if swarm else colors[:n],
                                    linewidths=0.4 if many else 0.9)
            self._draw_slots(0)
            # a swarm's dark dots: a larger star with a white halo stays visible among them
            self.star = ax.scatter([pos[0, n, 0]], [pos[0, n, 1]], c=[TARGET_COLOR],
                                   s=220 if swarm else 120, marker="*", zorder=4,
                                   edgecolors="white", linewidths=1.4 if swarm else 0.6)
            names = agent_names(n)
            if not many:
                handles = [Line2D([], [], ls="", marker="o", color=c, ms=6) for c in colors[:n]]
                handles.append(Line2D([], [], ls="", marker="*", color=TARGET_COLOR, ms=9))
                handles.append(Line2D([], [], ls="", marker="o", mfc="none", mec="0.4", ms=7,
                                      mew=0.9))
                # below the panels: inside the moving view it would hide agents or slots
                fig.legend(handles, names + ["desired slot"], fontsize=7,
                           loc="outside lower center", ncols=min(len(handles), 14))
            self.ax, self.axl, self.axe = ax, axl, axe
            self.label = ax.set_title("", loc="left", fontsize=9)
            axl.plot(t, lam, color=TARGET_COLOR, lw=1.0)
            axl.set(ylabel="λ₂ (algebraic connectivity)" if not swarm else "λ₂",
                    title="algebraic connectivity λ₂(t)")
            ts = transient_end(result)
            for a in (axl, axe):
                if a is None:
                    continue
                if ts is not None:
                    split_time_axis(a, float(t[0]), ts, float(t[-1]), note=a is not axl
                                    or axe is None)
                else:
                    a.set_xlim(t[0], t[-1])
                    a.set_xlabel("t (s)")
            if swarm:
                lo, hi = float(np.nanmin(lam)), float(np.nanmax(lam))
                pad = 0.1 * (hi - lo) if hi > lo else 0.1 * abs(hi) + 1e-12
                axl.set_ylim(lo - pad, hi + pad)
                axl.set_xlabel("")
            else:
                axl.set_ylim(bottom=0)
            self.cursor = axl.axvline(t[0], color=_CURSOR_COLOR, lw=0.8)
            self.mark, = axl.plot([t[0]], [lam[0]], "o", color=_CURSOR_COLOR, ms=5)
            self.ecursor = None
            if swarm:
                emax = np.maximum(self.err.max(axis=1), _ERROR_FLOOR * 1e-2)
                emed = np.maximum(np.median(self.err, axis=1), _ERROR_FLOOR * 1e-2)
                axe.plot(t, emax, color=WARNING_COLOR, lw=1.0, label="maximum")
                axe.plot(t, emed, color="0.3", lw=1.0, label="median")
                axe.set_yscale("log")
                axe.set(ylabel="formation error (m)", title="formation errors of the UAVs")
                axe.legend(loc="upper right", fontsize=7)
                self.ecursor = axe.axvline(t[0], color=_CURSOR_COLOR, lw=0.8)
            view_text = {"fit": "camera follows the formation", "target": "centred on the target",
                         "world": "whole path",
                         "orbit": "the target's frame" + (
                             f", turning with the slots ({result.orbit_rate:.3g} rad/s)"
                             if result.orbit_rate != 0.0 else "")}[view]
            warp_text = ("frames dense where things change" if warp == "change"
                         else "frames even in time")
            colour_text = "; colour: formation error" if swarm else ""
            # here, not at the top, for the same reason as swarm_plots above
            from encircle.outputs.figure import run_title

            # the run (its name, the law that ran, conditions not ideal), then the view
            fig.suptitle(f"{run_title(result, width=140, detail=False) or 'run'}\n{n} UAVs; {view_text}; "
                         f"{warp_text}{colour_text}", fontsize=8.5)
        self.fig = fig

    def _slots(self, f):
        """The desired slots at frame ``f``, ``(n, 2)``: the target's position plus the
        offsets in force then; NaN for a dropped UAV's (not drawn)."""
        k = self.idx[f]
        _, off, flying = [s for s in self.slot_steps if s[0] <= self.t[k]][-1]
        if self.rate != 0.0:  # rotating slots P_i(t) = Rot(rate t) P_i(0)
            off = rotate(off, self.rate * self.t[k])
        xy = self.pos[k, self.n] + off
        xy[~flying] = np.nan
        return xy

    def _draw_slots(self, f):
        self.slots.set_offsets(self._slots(f))

    def draw(self, f):
        k = self.idx[f]
        p, t, pos = self.pos[k], self.t, self.pos
        c, h = self.centre[f], self.half[f]
        self.ax.set_xlim(c[0] - h, c[0] + h)
        self.ax.set_ylim(c[1] - h, c[1] + h)
        nlive = 0
        if self.links:
            live = self.W[f] > 0
            nlive = int(live.sum())
            self.edges.set_segments(np.stack([p[self.iu[live]], p[self.ju[live]]], axis=1))
            self.edges.set_array(self.W[f][live])
        if self.trails is not None:
            lo = max(0, k - self.k_trail)
            seg = pos[lo:k + 1:self.trail_step]
            if len(seg) < 2 or not np.array_equal(seg[-1], p):
                seg = np.concatenate([seg, p[None]])
            self.trails.set_segments(list(np.swapaxes(seg, 0, 1)))
        self.dots.set_offsets(p[:self.n])
        self._draw_slots(f)
        if self.swarm:
            self.dots.set_array(np.maximum(self.err[k], _ERROR_FLOOR))
            self.ecursor.set_xdata([t[k], t[k]])
        self.star.set_offsets(p[self.n:self.n + 1])
        self.cursor.set_xdata([t[k], t[k]])
        self.mark.set_data([t[k]], [self.lam[k]])
        links = f"live links: {nlive}" if self.links else f"links not drawn (> {MAX_LINK_UAVS} UAVs)"
        self.label.set_text(f"t = {t[k]:6.1f} s   {links}   λ₂ = {self.lam[k]:.3g}   "
                            f"view ±{h:.0f} m")
        artists = [self.dots, self.slots, self.star, self.label, self.cursor, self.mark]
        artists += [a for a in (self.trails, self.ecursor) if a is not None]
        return artists + ([self.edges] if self.links else [])


def _check_options(fps, frames, dpi, trail, view, warp):
    check_int("fps", fps, ge=1, le=100)
    check_int("frames", frames, ge=2, le=10000)
    check_int("dpi", dpi, ge=20, le=600)
    check_real("trail", trail, ge=0.0)
    check_choice("view", view, VIEWS)
    check_choice("warp", warp, WARPS)


def animation(result, frames: int = 150, interval: float = 66.0, dpi: int = 80,
              trail: float = 20.0, view: str = "fit", warp: str = "change"):
    """A :class:`matplotlib.animation.FuncAnimation` of ``result`` for notebooks
    (:func:`animate` writes files). Options as in :func:`animate`.

    In a notebook it shows itself as an HTML player (``to_jshtml``, or an HTML5 video
    when ``rcParams["animation.html"] = "html5"``); ``save`` writes it. Its figure is
    never on a screen, so an animation dropped without being shown is no mistake, and
    gives no warning (matplotlib's "Animation was deleted without rendering anything",
    meant for pyplot windows).
    """
    _check_options(15, frames, dpi, trail, view, warp)
    check_real("interval", interval, gt=0.0)
    sc = _Scene(result, frames, dpi, trail, view, warp)
    return _notebook_animation()(sc.fig, sc.draw, frames=len(sc.idx), interval=interval,
                                 blit=False)


@functools.cache
def _notebook_animation():
    """The FuncAnimation of :func:`animation` (a class made on first use: matplotlib's
    animation module is imported only when an animation is)."""
    import matplotlib
    import matplotlib.animation as manim

    class NotebookAnimation(manim.FuncAnimation):
        """A FuncAnimation of a figure that is never on a screen (module docstring)."""

        def _repr_html_(self):
            if matplotlib.rcParams["animation.html"] == "html5":
                return self.to_html5_video()
            return self.to_jshtml()

        def __del__(self):
            # matplotlib warns when an animation it never drew dies: right for a pyplot
            # window whose animation lost its last reference, not for this figure
            pass

    return NotebookAnimation


def animate(result, out, fps: int = 15, frames: int = 150, dpi: int = 80, trail: float = 20.0,
            view: str = "fit", warp: str = "change") -> Path:
    """Write an animation of ``result`` to ``out`` (``.gif`` or ``.mp4``); returns the path.

    Parameters
    ----------
    result : Result
        A simulated or loaded run (needs ``params["R"]`` and ``params["sigma"]``, finite
        positions).
    out : path
        ``*.gif`` (Pillow) or ``*.mp4`` (ffmpeg, which must be installed).
    fps : int
        Frames per second, 1 to 100.
    frames : int
        At most this many frames, 2 to 10000.
    dpi : int
        Resolution of the frames, 20 to 600 (the frame is 10 x 4.6 inches).
    trail : float
        Seconds of path drawn behind each agent, ``>= 0`` (the whole path is faint).
    view : {"fit", "target", "world", "orbit"}
        Camera: follow the formation, centre on the target, the whole path, or the target's
        frame turning with a rotating formation's slots.
    warp : {"change", "linear"}
        Frames dense where things change (:func:`change_measure`) or even in time.

    Raises
    ------
    ValidationError
        A bad option, or a result with non-finite positions.
    AnimationError
        An unknown format, or ``.mp4`` without ffmpeg.
    """
    import matplotlib.animation as manim

    out = Path(out)
    suffix = out.suffix.lower()
    if suffix not in (".gif", ".mp4"):
        raise AnimationError(f"{out}: unknown animation format {suffix or '(none)'!r}: must be .gif or .mp4")
    _check_options(fps, frames, dpi, trail, view, warp)
    if suffix == ".mp4":
        if not manim.writers.is_available("ffmpeg"):
            raise AnimationError(f"{out}: writing .mp4 needs ffmpeg, which is not installed here; "
                                 "write a .gif instead")
        writer = _ffmpeg_writer(fps)
    else:
        writer = _pillow_writer(fps)
    sc = _Scene(result, frames, dpi, trail, view, warp)
    fig, canvas = sc.fig, sc.fig.canvas
    out.parent.mkdir(parents=True, exist_ok=True)
    # the layout is solved once, on the first frame; the camera moves, so every frame is
    # drawn whole (no blitting)
    sc.draw(0)
    canvas.draw()
    fig.set_layout_engine("none")
    with writer.saving(fig, str(out), dpi):
        for f in range(len(sc.idx)):
            sc.draw(f)
            canvas.draw()
            writer.grab_buffer(canvas)
    return out


def gif_palette() -> list[int]:
    """The GIF's fixed palette, 256 RGB triples flattened: the UAV and target colours
    exactly, their blends with white (anti-aliasing, faint paths), greys, the link map, the
    formation-error map of swarms and the cursor colour. Fixed before the first frame, so no colour is merged with another."""
    from matplotlib import colormaps
    from matplotlib.colors import to_rgb

    base = [to_rgb(c) for c in UAV_COLORS] + [to_rgb(TARGET_COLOR), to_rgb(_CURSOR_COLOR)]
    cols = list(base)
    for c in base:
        for w in (0.15, 0.3, 0.45, 0.6, 0.75, 0.88):
            cols.append(tuple(w + (1 - w) * x for x in c))
    cols += [(g, g, g) for g in np.linspace(0.0, 1.0, 40)]
    cmap = colormaps[LINK_CMAP]
    cols += [cmap(x)[:3] for x in np.linspace(0.0, 1.0, 64)]
    cols += [SWARM_ERROR_CMAP(x)[:3] for x in np.linspace(0.0, 1.0, 64)]  # a swarm's errors
    cols = cols[:256] + [(1.0, 1.0, 1.0)] * (256 - len(cols))
    flat = []
    for c in cols:
        flat += [int(round(255 * v)) for v in c]
    return flat


def _pillow_writer(fps):
    """matplotlib's PillowWriter, fed from the drawn canvas, quantised to the fixed
    :func:`gif_palette`."""
    from matplotlib.animation import PillowWriter
    from PIL import Image

    pal = Image.new("P", (1, 1))
    pal.putpalette(gif_palette())

    class Writer(PillowWriter):
        def grab_buffer(self, canvas):
            w, h = canvas.get_width_height()
            im = Image.frombuffer("RGBA", (w, h), bytes(canvas.buffer_rgba()), "raw", "RGBA", 0, 1)
            self._frames.append(im.convert("RGB").quantize(palette=pal, dither=Image.Dither.NONE))

    return Writer(fps=fps)


def _ffmpeg_writer(fps):
    """matplotlib's FFMpegWriter, fed raw RGBA frames from the drawn canvas."""
    from matplotlib.animation import FFMpegWriter

    class Writer(FFMpegWriter):
        def grab_buffer(self, canvas):
            self._proc.stdin.write(bytes(canvas.buffer_rgba()))

    return Writer(fps=fps)

