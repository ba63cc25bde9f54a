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

__all__ = ["animate", "AnimationError", "frame_indices"]


class AnimationError(ValueError):
    """The animation cannot be written (unknown format, no ffmpeg, bad option)."""


def frame_indices(T: int, frames: int) -> np.ndarray:
    """At most ``frames`` indices into ``T`` output times, evenly spread, first and last kept."""
    if T <= frames:
        return np.arange(T)
    return np.unique(np.round(np.linspace(0, T - 1, frames)).astype(int))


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
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.collections import LineCollection
    from matplotlib.colors import LogNorm, Normalize
    from matplotlib.figure import Figure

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
        writer = manim.FFMpegWriter(fps=fps)
    else:
        writer = manim.PillowWriter(fps=fps)
    try:
        R, sigma = float(result.params["R"]), float(result.params["sigma"])
    except (KeyError, TypeError, ValueError):
        raise AnimationError("result has no graph parameters (params R and sigma)") from None

    t, pos, lam = result.t, result.positions, result.lambda2
    n = result.n
    idx = frame_indices(len(t), frames)
    iu, ju = np.triu_indices(n + 1, 1)
    W = weights(pos[idx], R, sigma)[:, iu, ju]  # (F, pairs): the live edges of each frame

    fig = Figure(figsize=(10, 4.6))
    FigureCanvasAgg(fig)
    gs = fig.add_gridspec(1, 2, width_ratios=(1.35, 1))
    ax, axl = fig.add_subplot(gs[0]), fig.add_subplot(gs[1])
    colors = [f"C{i % 10}" for i in range(n)] + ["k"]
    names = result.agent_names
    for i in range(n + 1):
        ax.plot(pos[:, i, 0], pos[:, i, 1], color=colors[i], lw=0.5, alpha=0.25)
    lo = pos.reshape(-1, 2).min(axis=0)
    hi = pos.reshape(-1, 2).max(axis=0)
    pad = 0.05 * max(float(np.max(hi - lo)), 1.0)
    ax.set(xlim=(lo[0] - pad, hi[0] + pad), ylim=(lo[1] - pad, hi[1] + pad), aspect="equal",
           xlabel="x (m)", ylabel="y (m)")
    # weights lie in [exp(-sigma), 1]: a log scale shows the weak links at the edge of range
    norm = LogNorm(vmin=np.exp(-sigma), vmax=1.0) if sigma > 0 else Normalize(0.0, 1.0)
    edges = LineCollection([], cmap="viridis", norm=norm, linewidths=1.6, zorder=1)
    ax.add_collection(edges)
    cb = fig.colorbar(edges, ax=ax, fraction=0.04, pad=0.02)
    cb.set_label("edge weight a_ij")
    trails = [ax.plot([], [], color=colors[i], lw=1.2)[0] for i in range(n + 1)]
    dots = ax.scatter(pos[0, :, 0], pos[0, :, 1], c=colors, s=[28] * n + [60], zorder=3,
                      marker="o", edgecolors="white", linewidths=0.5)
    ax.legend([trails[i] for i in range(n + 1)], names, fontsize=7, loc="upper left")
    title = ax.set_title("")
    axl.plot(t, lam, color="C0", lw=1)
    axl.set(xlabel="t (s)", ylabel="lambda_2", title="algebraic connectivity",
            xlim=(t[0], t[-1]))
    cursor = axl.axvline(t[0], color="k", lw=0.8)
    mark, = axl.plot([t[0]], [lam[0]], "o", color="C3", ms=5)
    fig.tight_layout()
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 1.0
    k_trail = max(1, int(round(trail / dt)))

    def draw(f):
        k = idx[f]
        p = pos[k]
        live = W[f] > 0
        edges.set_segments(np.stack([p[iu[live]], p[ju[live]]], axis=1))
        edges.set_array(W[f][live])
        for i in range(n + 1):
            seg = pos[max(0, k - k_trail):k + 1, i]
            trails[i].set_data(seg[:, 0], seg[:, 1])
        dots.set_offsets(p)
        cursor.set_xdata([t[k], t[k]])
        mark.set_data([t[k]], [lam[k]])
        title.set_text(f"t = {t[k]:6.1f} s   live edges: {int(live.sum())}   "
                       f"lambda_2 = {lam[k]:.3g}")
        return []

    anim = manim.FuncAnimation(fig, draw, frames=len(idx), blit=False, repeat=False)
    out.parent.mkdir(parents=True, exist_ok=True)
    anim.save(str(out), writer=writer, dpi=dpi)
    return out
