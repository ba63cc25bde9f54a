"""Animation of one run: the UAVs and the target moving, the communication graph's live
edges shaded by their weight ``a_ij`` (``eqn:adj``), and ``lambda_2(t)`` beside it.

GIF through Pillow (always available); MP4 through ffmpeg, only where an ``ffmpeg`` binary
exists. Frames are an even subsample of the result's output times (at most ``frames``), so
an animation of a 150 s run takes seconds, not minutes.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .graph import weights

__all__ = ["animate", "animation", "AnimationError", "frame_indices"]


class AnimationError(ValueError):
    """The animation cannot be written (unknown format, no ffmpeg, bad option)."""


def frame_indices(T: int, frames: int) -> np.ndarray:
    """At most ``frames`` indices into ``T`` output times, evenly spread, first and last kept."""
    if T <= frames:
        return np.arange(T)
    return np.unique(np.round(np.linspace(0, T - 1, frames)).astype(int))


class _Scene:
    """The figure and its animated artists; ``draw(f)`` updates them to frame ``f``."""

    def __init__(self, result, frames: int, dpi: int, trail: float):
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.collections import LineCollection
        from matplotlib.colors import LogNorm, Normalize
        from matplotlib.figure import Figure

        try:
            R, sigma = float(result.params["R"]), float(result.params["sigma"])
        except (KeyError, TypeError, ValueError):
            raise AnimationError("result has no graph parameters (params R and sigma)") from None
        t, pos, lam = result.t, result.positions, result.lambda2
        n = result.n
        self.t, self.pos, self.lam, self.n = t, pos, lam, n
        self.idx = frame_indices(len(t), frames)
        self.iu, self.ju = np.triu_indices(n + 1, 1)
        # the live edges of each frame: weights of every pair (eqn:adj), 0 out of range
        self.W = weights(pos[self.idx], R, sigma)[:, self.iu, self.ju]

        fig = Figure(figsize=(10, 4.6), dpi=dpi)
        FigureCanvasAgg(fig)
        gs = fig.add_gridspec(1, 2, width_ratios=(1.35, 1))
        ax, axl = fig.add_subplot(gs[0]), fig.add_subplot(gs[1])
        colors = [f"C{i % 10}" for i in range(n)] + ["k"]
        for i in range(n + 1):
            ax.plot(pos[:, i, 0], pos[:, i, 1], color=colors[i], lw=0.5, alpha=0.25)
        lo = pos.reshape(-1, 2).min(axis=0)
        hi = pos.reshape(-1, 2).max(axis=0)
        pad = 0.05 * max(float(np.max(hi - lo)), 1.0)
        ax.set(xlim=(lo[0] - pad, hi[0] + pad), ylim=(lo[1] - pad, hi[1] + pad), aspect="equal",
               xlabel="x (m)", ylabel="y (m)")
        # weights lie in [exp(-sigma), 1]: a log scale shows the weak links near the range
        norm = LogNorm(vmin=np.exp(-sigma), vmax=1.0) if sigma > 0 else Normalize(0.0, 1.0)
        self.edges = LineCollection([], cmap="viridis", norm=norm, linewidths=1.6, zorder=1,
                                    animated=True)
        ax.add_collection(self.edges)
        cb = fig.colorbar(self.edges, ax=ax, fraction=0.04, pad=0.02)
        cb.set_label("edge weight a_ij")
        self.trails = [ax.plot([], [], color=colors[i], lw=1.2, animated=True)[0]
                       for i in range(n + 1)]
        self.dots = ax.scatter(pos[0, :, 0], pos[0, :, 1], c=colors, s=[28] * n + [60], zorder=3,
                               edgecolors="white", linewidths=0.5, animated=True)
        from matplotlib.lines import Line2D

        handles = [Line2D([], [], color=c, lw=1.2) for c in colors]
        ax.legend(handles, result.agent_names, fontsize=7, loc="upper left")
        self.label = ax.text(0.5, 1.02, "", transform=ax.transAxes, ha="center", va="bottom",
                             fontsize=9, animated=True)
        axl.plot(t, lam, color="C0", lw=1)
        axl.set(xlabel="t (s)", ylabel="lambda_2", title="algebraic connectivity",
                xlim=(t[0], t[-1]))
        self.cursor = axl.axvline(t[0], color="k", lw=0.8, animated=True)
        self.mark, = axl.plot([t[0]], [lam[0]], "o", color="C3", ms=5, animated=True)
        fig.tight_layout()
        self.fig = fig
        dt = float(np.median(np.diff(t))) if len(t) > 1 else 1.0
        self.k_trail = max(1, int(round(trail / dt)))

    @property
    def artists(self):
        return [self.edges, *self.trails, self.dots, self.label, self.cursor, self.mark]

    def draw(self, f):
        k = self.idx[f]
        p, t, pos = self.pos[k], self.t, self.pos
        live = self.W[f] > 0
        self.edges.set_segments(np.stack([p[self.iu[live]], p[self.ju[live]]], axis=1))
        self.edges.set_array(self.W[f][live])
        for i, tr in enumerate(self.trails):
            seg = pos[max(0, k - self.k_trail):k + 1, i]
            tr.set_data(seg[:, 0], seg[:, 1])
        self.dots.set_offsets(p)
        self.cursor.set_xdata([t[k], t[k]])
        self.mark.set_data([t[k]], [self.lam[k]])
        self.label.set_text(f"t = {t[k]:6.1f} s   live edges: {int(live.sum())}   "
                            f"lambda_2 = {self.lam[k]:.3g}")
        return self.artists


def animation(result, frames: int = 150, interval: float = 66.0, dpi: int = 80, trail: float = 20.0):
    """A blitting :class:`matplotlib.animation.FuncAnimation` of ``result`` (for notebooks;
    :func:`animate` writes files)."""
    import matplotlib.animation as manim

    sc = _Scene(result, frames, dpi, trail)
    return manim.FuncAnimation(sc.fig, sc.draw, frames=len(sc.idx), interval=interval,
                               blit=True, init_func=lambda: sc.artists)


def animate(result, out, fps: int = 15, frames: int = 150, dpi: int = 80, trail: float = 20.0) -> Path:
    """Write an animation of ``result`` to ``out`` (``.gif`` or ``.mp4``); returns the path.

    Parameters
    ----------
    result : Result
        A simulated or loaded run (needs ``params["R"]`` and ``params["sigma"]``).
    out : path
        ``*.gif`` (Pillow) or ``*.mp4`` (ffmpeg, which must be installed).
    fps : int
        Frames per second, ``>= 1``.
    frames : int
        At most this many frames, ``>= 2``, evenly subsampled from the output times.
    dpi : int
        Resolution of the frames.
    trail : float
        Seconds of path drawn behind each agent (the whole path is shown faintly).
    """
    import matplotlib.animation as manim

    out = Path(out)
    suffix = out.suffix.lower()
    if suffix not in (".gif", ".mp4"):
        raise AnimationError(f"{out}: unknown animation format {suffix or '(none)'!r}: must be .gif or .mp4")
    if isinstance(fps, bool) or not isinstance(fps, int) or fps < 1:
        raise AnimationError(f"fps = {fps!r} is out of range: must be an integer >= 1")
    if isinstance(frames, bool) or not isinstance(frames, int) or frames < 2:
        raise AnimationError(f"frames = {frames!r} is out of range: must be an integer >= 2")
    if suffix == ".mp4":
        if not manim.writers.is_available("ffmpeg"):
            raise AnimationError(f"{out}: writing .mp4 needs ffmpeg, which is not installed here; "
                                 "write a .gif instead")
        writer = _ffmpeg_writer(fps)
    else:
        writer = _pillow_writer(fps)
    sc = _Scene(result, frames, dpi, trail)
    fig, canvas = sc.fig, sc.fig.canvas
    out.parent.mkdir(parents=True, exist_ok=True)
    # Blitting: the static figure is drawn once; each frame restores it, draws only the
    # moving artists and hands the canvas buffer to the writer (no redraw per frame).
    canvas.draw()
    background = canvas.copy_from_bbox(fig.bbox)
    with writer.saving(fig, str(out), dpi):
        for f in range(len(sc.idx)):
            canvas.restore_region(background)
            for a in sc.draw(f):
                fig.draw_artist(a)
            writer.grab_buffer(canvas)
    return out


def _pillow_writer(fps):
    """matplotlib's PillowWriter, fed from the drawn canvas instead of a savefig per frame."""
    from matplotlib.animation import PillowWriter
    from PIL import Image

    class Writer(PillowWriter):
        def grab_buffer(self, canvas):
            w, h = canvas.get_width_height()
            im = Image.frombuffer("RGBA", (w, h), bytes(canvas.buffer_rgba()), "raw", "RGBA", 0, 1)
            # one shared adaptive palette: quick, and a small GIF
            rgb = im.convert("RGB")
            if not self._frames:
                self._palette = rgb.quantize(colors=255, method=Image.Quantize.MEDIANCUT)
            self._frames.append(rgb.quantize(palette=self._palette, dither=Image.Dither.NONE))

    return Writer(fps=fps)


def _ffmpeg_writer(fps):
    """matplotlib's FFMpegWriter, fed raw RGBA frames from the drawn canvas."""
    from matplotlib.animation import FFMpegWriter

    class Writer(FFMpegWriter):
        def grab_buffer(self, canvas):
            self._proc.stdin.write(bytes(canvas.buffer_rgba()))

    return Writer(fps=fps)
