"""The report's "collision avoidance" section: the random starts of the Monte Carlo sweep
(W2, ``examples/monte-carlo-1000.toml``) flown without a filter and with the CBF filter of
:mod:`encircle.model.safety`.

The paper's controller knows nothing of collisions: over W2's random starts (four UAVs
placed uniformly in a 300 m square around the target, 5-10 m/s, any heading, ``tau =
-0.1``) a pair often passes within a few metres. The section runs
:attr:`SafetySettings.count` of those starts twice, without a filter and with
``safety.filter = "cbf"`` keeping ``uav.safety_radius``, and shows

- Figure S1: the closest approach of every start (``min_separation``, over the output
  samples) as two histograms on a log distance axis, and start by start;
- Figure S2 and an animation: the start whose unfiltered run comes closest, both runs
  around that encounter;
- a table: the starts closer than 10, 5 and 1 m, and the medians of the convergence time,
  the effort and the final error with and without the filter.

The starts are draws ``0 .. count - 1`` of W2's generator (:mod:`encircle.io.initial`), so
they are W2's first ``count`` runs. The metrics come from one batch per filter
(:func:`encircle.run.batch_metrics.simulate_metrics`); only the closest start is simulated
again as two full results, for its figure and animation.
"""

from __future__ import annotations

import base64
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from encircle.outputs.figure import new_figure, panel_title, styled, suptitle
from encircle.outputs.report.specs import FigureSpec, num

__all__ = ["SafetySettings", "SafetySection", "safety_table", "safety_scenarios",
           "data_safety", "run_safety", "safety_specs", "fig_closest_approach",
           "fig_encounter", "write_encounter_animation", "MARKS", "SHOWN_METRICS"]

#: the distances (m) the section counts the starts below
MARKS = (10.0, 5.0, 1.0)
#: the metrics whose medians the table compares, with their labels
SHOWN_METRICS = (("convergence_time", "convergence time (s)"), ("effort", "effort (m/s)"),
                 ("final_error", "final error (m)"))
#: a filtered run within this (m) below the radius rests on the barrier (rounding)
_ON_BARRIER = 1e-3
#: the filter's colour and the unfiltered run's
_FILTER_COLOR, _NONE_COLOR = "#2166AC", "#B2182B"


@dataclass(frozen=True)
class SafetySettings:
    """What the section simulates (the defaults: about 15 s on two cores)."""

    #: random starts (W2's first ``count``), each flown without and with the filter
    count: int = 200
    #: W2's seed
    seed: int = 0
    #: the power parameter (W2's)
    tau: float = -0.1
    #: horizon (s), output spacing (s) and tolerances (W2's)
    t_end: float = 100.0
    t_sample: float = 0.1
    rtol: float = 1e-6
    atol: float = 1e-6
    #: ``uav.safety_radius`` (m): the distance the filter keeps
    radius: float = 10.0
    #: the filter compared with none
    filter: str = "cbf"
    #: seconds either side of the closest approach the animation shows, and its frames
    window: float = 8.0
    frames: int = 64

    @classmethod
    def quick(cls) -> "SafetySettings":
        """Small and short: for tests (a few seconds)."""
        return cls(count=8, t_end=40.0, frames=16)


def safety_table(sample: int, s: SafetySettings, filter: str = "none") -> dict:
    """The scenario table of W2's draw ``sample`` (``examples/monte-carlo-1000.toml`` on
    ``examples/paper-A.toml``), with ``safety.filter = filter``."""
    return {"name": f"W2 start {sample}" + ("" if filter == "none" else f", {filter} filter"),
            "t_end": float(s.t_end),
            "initial": {"n": 4, "seed": int(s.seed), "sample": int(sample),
                        "relative_to": "target", "x": [-150.0, 150.0], "y": [-150.0, 150.0],
                        "v": [5.0, 10.0], "phi": [-math.pi, math.pi]},
            "formation": {"delta": 100.0},
            "target": {"kind": "paper", "reading": "cartesian"},
            "graph": {"R": 300.0, "sigma": 10.0},
            "controller": {"tau": float(s.tau), "k1": 1.0, "k2": 1.6,
                           "neighbour_accel": "exact"},
            "uav": {"v_min": 5.0, "v_max": 25.0, "safety_radius": float(s.radius)},
            "safety": {"filter": filter}}


def safety_scenarios(s: SafetySettings, filter: str = "none", samples=None) -> list:
    """The :class:`~encircle.model.scenario.Scenario` of each start (``samples``, default
    ``range(s.count)``) with ``filter``."""
    from encircle.io.scenario_file import scenario_from_dict

    samples = range(s.count) if samples is None else samples
    return [scenario_from_dict(safety_table(k, s, filter), file="<safety>").scenario
            for k in samples]


def _simulate_kw(s: SafetySettings) -> dict:
    return dict(t_end=s.t_end, t_sample=s.t_sample, rtol=s.rtol, atol=s.atol)


def data_safety(s: SafetySettings | None = None, threshold: float = 1.0, samples=None):
    """Every start without and with the filter: an ``xarray.Dataset`` over ``filter``
    (``"none"``, ``s.filter``) and ``start`` of ``min_separation``, ``min_separation_time``
    and the :data:`SHOWN_METRICS`, with the counts below :data:`MARKS` as attributes."""
    import xarray as xr

    from encircle.measure.metrics import METRICS
    from encircle.run.batch_metrics import simulate_metrics

    s = s or SafetySettings()
    samples = list(range(s.count) if samples is None else samples)
    filters = ("none", s.filter)
    keep = ("min_separation", "min_separation_time") + tuple(m for m, _ in SHOWN_METRICS)
    vals = {k: [] for k in keep}
    for f in filters:
        m, _ = simulate_metrics(safety_scenarios(s, f, samples), threshold=threshold,
                                **_simulate_kw(s))
        for k in keep:
            vals[k].append(np.asarray(m[k], float))
    ds = xr.Dataset({k: (("filter", "start"), np.array(v),
                         {"units": METRICS[k].unit, "long_name": METRICS[k].description})
                     for k, v in vals.items()},
                    coords={"filter": ("filter", list(filters)),
                            "start": ("start", samples, {"long_name": "W2 draw"})},
                    attrs={"seed": s.seed, "tau": s.tau, "t_end": s.t_end,
                           "t_sample": s.t_sample, "rtol": s.rtol, "safety_radius": s.radius,
                           "threshold": threshold, "marks": list(MARKS),
                           "scenario": "W2: four UAVs uniform in a 300 m square around the "
                                       "paper's target, 5-10 m/s, any heading"})
    from encircle.measure.separation import pair_distances

    init = np.array([pair_distances(sc.initial[None, :, :2]).min()
                     for sc in safety_scenarios(s, "none", samples)])
    ds["initial_separation"] = ("start", init, {"units": "m", "long_name": "closest pair at "
                                                "t = 0"})
    for f in filters:
        sep = ds["min_separation"].sel(filter=f).values
        for d in MARKS:
            ds.attrs[f"below_{d:g}m_{f}"] = int(np.sum(sep < d))
    # why a filtered run reads below the radius: it started there, or it rests on the
    # barrier (h = 0 to the integrator's tolerance), or the filter needed a slack
    below = ds["min_separation"].sel(filter=s.filter).values < s.radius
    ds.attrs["filtered_below_started_below"] = int(np.sum(below & (init < s.radius)))
    ds.attrs["filtered_below_on_barrier"] = int(np.sum(
        below & (init >= s.radius)
        & (ds["min_separation"].sel(filter=s.filter).values >= s.radius - _ON_BARRIER)))
    return ds


@dataclass
class SafetySection:
    """The section's data (see :func:`run_safety`)."""

    settings: SafetySettings
    threshold: float
    data: object            # xarray.Dataset of data_safety
    closest: int            # the start whose unfiltered run comes closest
    pair: tuple             # (unfiltered Result, filtered Result) of that start
    animation: Path | None  # the GIF written
    seconds: float
    loaded: bool = False    # the starts' data came from the store

    def context(self) -> dict:
        """What the template shows."""
        s, ds = self.settings, self.data
        rows = []
        for f in ds["filter"].values:
            row = {"filter": str(f), "below": [int(ds.attrs[f"below_{d:g}m_{f}"])
                                               for d in MARKS],
                   "closest": float(ds["min_separation"].sel(filter=f).min())}
            for m, _ in SHOWN_METRICS:
                x = ds[m].sel(filter=f).values
                row[m] = float(np.median(np.where(np.isnan(x), np.inf, x))
                               if m == "convergence_time" else np.nanmedian(x))
            rows.append(row)
        gif = None
        if self.animation is not None and Path(self.animation).is_file():
            gif = base64.b64encode(Path(self.animation).read_bytes()).decode("ascii")
        return {"settings": vars(s).copy(), "marks": list(MARKS), "rows": rows,
                "metrics": SHOWN_METRICS, "closest": self.closest, "gif": gif,
                "gif_file": (f"figures/{Path(self.animation).name}"
                             if self.animation is not None else None),
                "seconds": self.seconds, "threshold": self.threshold, "loaded": self.loaded,
                "count": int(ds.sizes["start"])}


def run_safety(fig_dir, settings: SafetySettings | None = None, threshold: float = 1.0,
               progress=None, store_dir=None) -> SafetySection:
    """Simulate the section (:func:`data_safety`, then the closest start's two runs) and
    write its animation into ``fig_dir``. With ``store_dir``, the starts' data and the two
    runs are kept there and reused by the next call when the settings, the threshold and
    the numeric code (the engine's fingerprint) are the same."""
    from encircle.run.simulation import simulate_many

    s = settings or SafetySettings()
    t0 = time.perf_counter()
    if progress is not None:
        progress.describe(f"collision avoidance: {s.count} random starts without and with "
                          f"the {s.filter} filter")
    ds, loaded = _stored_data(store_dir, s, threshold)
    sep = ds["min_separation"].sel(filter="none").values
    k = int(ds["start"].values[int(np.nanargmin(sep))])
    scen = [safety_scenarios(s, f, [k])[0] for f in ("none", s.filter)]
    if store_dir is None:
        pair = tuple(simulate_many(scen, **_simulate_kw(s)))
    else:
        from encircle.outputs.report.store import RunStore

        store = RunStore(store_dir, **_simulate_kw(s))
        pair = tuple(store.get(f"start{k}-{f}", sc) for f, sc in zip(("none", s.filter), scen))
    gif = write_encounter_animation(pair, Path(fig_dir) / "figS3_encounter.gif", s)
    return SafetySection(settings=s, threshold=threshold, data=ds, closest=k, pair=pair,
                         animation=gif, seconds=time.perf_counter() - t0, loaded=loaded)


def _stored_data(store_dir, s: SafetySettings, threshold: float):
    """``(data, loaded)``: :func:`data_safety`, loaded from ``store_dir/starts.nc`` when it
    was computed with the same settings, threshold and engine, else computed and saved
    there."""
    import dataclasses
    import json
    import os

    import xarray as xr

    from encircle.engine import fingerprint

    if store_dir is None:
        return data_safety(s, threshold), False
    key = json.dumps({"settings": dataclasses.asdict(s), "threshold": float(threshold),
                      "engine": fingerprint()}, sort_keys=True)
    path = Path(store_dir) / "starts.nc"
    if path.is_file():
        try:
            with xr.open_dataset(path, engine="h5netcdf") as f:
                if f.attrs.get("store_key") == key:
                    return f.load(), True
        except (OSError, ValueError):
            pass
    ds = data_safety(s, threshold)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    ds.assign_attrs(store_key=key).to_netcdf(tmp, engine="h5netcdf")
    os.replace(tmp, path)
    return ds, False


def _pair_distance(res):
    """The distance of every UAV pair over time ``(T, n(n-1)/2)`` and the pairs."""
    from encircle.measure.separation import pair_distances

    n = res.n
    i, j = np.triu_indices(n, 1)
    return pair_distances(res.positions[:, :-1]), list(zip(i.tolist(), j.tolist()))


def _encounter(pair):
    """``(pair index, time index)`` of the unfiltered run's closest approach."""
    d, _ = _pair_distance(pair[0])
    k, q = np.unravel_index(int(np.argmin(d)), d.shape)
    return int(q), int(k)


def _series(pair):
    """What Figure S2 and the animation draw, as plain arrays (picklable)."""
    q, k = _encounter(pair)
    out = {"t": pair[0].t, "q": q, "k": k, "pairs": _pair_distance(pair[0])[1]}
    for name, res in zip(("none", "filtered"), pair):
        out[f"pos_{name}"] = res.positions
        out[f"closest_{name}"] = _pair_distance(res)[0].min(axis=1)
        out[f"pairdist_{name}"] = _pair_distance(res)[0][:, q]
    return out


# ------------------------------------------------------------------------------- figures
@styled
def fig_closest_approach(sep_none, sep_filtered, radius, filter="cbf", label=None):
    """Figure S1: (a) histograms of the closest approach of every start without and with the
    filter (log distance axis, the safety radius dashed); (b) start by start."""
    from encircle.outputs.ticks import log_ticks

    a, b = np.asarray(sep_none, float), np.asarray(sep_filtered, float)
    lo = max(min(np.nanmin(a), np.nanmin(b)) * 0.8, 1e-2)
    hi = max(np.nanmax(a), np.nanmax(b)) * 1.25
    edges = np.geomspace(lo, hi, 36)
    fig = new_figure((10.5, 4.2))
    ax, bx = fig.subplots(1, 2, gridspec_kw={"width_ratios": [1.5, 1]})
    for x, col, name in ((a, _NONE_COLOR, "no filter"),
                         (b, _FILTER_COLOR, f"{filter} filter")):
        below = int(np.sum(x < radius))
        ax.hist(x, bins=edges, histtype="stepfilled", alpha=0.25, color=col)
        ax.hist(x, bins=edges, histtype="step", lw=1.5, color=col,
                label=f"{name}: {below} of {x.size} below {radius:g} m")
    ax.axvline(radius, color="0.2", lw=1.0, ls="--")
    ax.text(radius, 0.98, f" safety radius {radius:g} m", transform=ax.get_xaxis_transform(),
            fontsize=8, va="top", color="0.2")
    ax.set_xscale("log")
    log_ticks(ax, "x", plain=True)
    ax.set_xlabel("closest approach of two UAVs over the run (m, log scale)")
    ax.set_ylabel("starts")
    ax.legend(loc="upper left", fontsize=8, frameon=False, bbox_to_anchor=(0.0, 0.9))
    panel_title(ax, "a", "closest approach per start")
    bx.scatter(a, b, s=9, color=_FILTER_COLOR, alpha=0.6, lw=0)
    bx.plot([lo, hi], [lo, hi], color="0.6", lw=0.8)
    bx.axhline(radius, color="0.2", lw=1.0, ls="--")
    bx.axvline(radius, color="0.2", lw=1.0, ls="--")
    bx.set_xscale("log")
    bx.set_yscale("log")
    bx.set_xlim(lo, hi)
    bx.set_ylim(lo, hi)
    log_ticks(bx, "x", plain=True)
    log_ticks(bx, "y", plain=True)
    bx.set_xlabel("no filter (m)")
    bx.set_ylabel(f"{filter} filter (m)")
    panel_title(bx, "b", "the same start, without and with")
    suptitle(fig, label, f"{a.size} random starts, without and with the {filter} filter")
    return fig


@styled
def fig_encounter(series, radius, filter="cbf", label=None):
    """Figure S2: the closest start's encounter: (a) the paths of both runs around it, (b)
    the encounter pair's distance over time, without and with the filter."""
    from encircle.outputs.style import UAV_COLORS

    t, q, k = np.asarray(series["t"]), series["q"], series["k"]
    i, j = series["pairs"][q]
    fig = new_figure((10.5, 4.4))
    ax, bx = fig.subplots(1, 2)
    w = (t >= t[k] - 8.0) & (t <= t[k] + 8.0)
    for name, ls, alpha in (("none", (0, (3, 2)), 0.55), ("filtered", "-", 1.0)):
        p = np.asarray(series[f"pos_{name}"])
        for u in (i, j):
            ax.plot(p[w, u, 0], p[w, u, 1], ls=ls, color=UAV_COLORS[u % len(UAV_COLORS)],
                    alpha=alpha, lw=1.5)
            ax.plot(*p[k, u], "o", color=UAV_COLORS[u % len(UAV_COLORS)], alpha=alpha,
                    ms=5, mfc="none" if name == "none" else UAV_COLORS[u % len(UAV_COLORS)])
    pf = np.asarray(series["pos_filtered"])
    from matplotlib.patches import Circle

    ax.add_patch(Circle(tuple(pf[k, i]), radius, fill=False, ls="--", color="0.3", lw=0.9))
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    from matplotlib.lines import Line2D

    ax.legend([Line2D([], [], color="0.3", ls=(0, (3, 2))), Line2D([], [], color="0.3")],
              ["no filter", f"{filter} filter"], fontsize=8, frameon=False, loc="best")
    panel_title(ax, "a", f"uav{i + 1} and uav{j + 1}, t = {t[w][0]:.0f}-{t[w][-1]:.0f} s "
                         f"(dots: t = {t[k]:.1f} s)")
    for name, col in (("none", _NONE_COLOR), ("filtered", _FILTER_COLOR)):
        d = np.asarray(series[f"pairdist_{name}"])
        bx.plot(t, d, color=col, lw=1.5,
                label=("no filter" if name == "none" else f"{filter} filter")
                + f": closest {np.min(d):.3g} m")
    bx.axhline(radius, color="0.2", lw=1.0, ls="--")
    bx.set_yscale("log")
    from encircle.outputs.ticks import log_ticks

    log_ticks(bx, "y", plain=True)
    bx.set_xlim(0, min(t[-1], max(3 * t[k], t[k] + 20.0)))
    bx.set_xlabel("t (s)")
    bx.set_ylabel(f"distance uav{i + 1}-uav{j + 1} (m, log scale)")
    bx.legend(fontsize=8, frameon=False, loc="upper right")
    panel_title(bx, "b", "the pair's distance; dashed: the safety radius")
    suptitle(fig, label, "the closest encounter without the filter, and with it")
    return fig


def write_encounter_animation(pair, path, s: SafetySettings) -> Path:
    """A GIF of the closest start around its encounter: the filtered run's UAVs in their
    colours, the unfiltered run's as hollow ghosts on dashed trails, the safety radius
    around the encounter pair's first UAV; beside it the pair's distance against time
    with a cursor. ``s.frames`` frames over ``+- s.window`` s, 10 frames per second."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.patches import Circle
    from PIL import Image

    from encircle.outputs.style import TARGET_COLOR, UAV_COLORS
    from encircle.outputs.ticks import log_ticks

    ser = _series(pair)
    t, q, k = np.asarray(ser["t"]), ser["q"], ser["k"]
    i, j = ser["pairs"][q]
    pn, pf = np.asarray(ser["pos_none"]), np.asarray(ser["pos_filtered"])
    idx = np.flatnonzero((t >= t[k] - s.window) & (t <= t[k] + s.window))
    frames = idx[np.unique(np.linspace(0, idx.size - 1, max(2, s.frames)).round().astype(int))]
    n = pf.shape[1] - 1
    # the camera follows the pair and zooms with its distance (the ring gives the scale)
    dn_, df_ = _pair_distance(pair[0])[0][:, q], _pair_distance(pair[1])[0][:, q]
    half = np.clip(0.7 * np.maximum(dn_, df_)[frames] + 15.0, 25.0, 100.0)
    half = np.convolve(np.pad(half, 3, mode="edge"), np.ones(7) / 7.0, mode="valid")
    images = []

    dn, dfl = np.asarray(ser["pairdist_none"]), np.asarray(ser["pairdist_filtered"])

    @styled
    def draw():
        from matplotlib.backends.backend_agg import FigureCanvasAgg

        fig = new_figure((8.4, 3.9))
        fig.set_dpi(80)                  # 672 x 312 pixels: a small file
        canvas = FigureCanvasAgg(fig)
        ax, bx = fig.subplots(1, 2, gridspec_kw={"width_ratios": [1.15, 1]})
        # the artists are made once and moved: each frame only redraws
        ghost, ghost_pt, trail, dot = [], [], [], []
        for u in range(n):
            col = UAV_COLORS[u % len(UAV_COLORS)]
            ghost.append(ax.plot([], [], ls=(0, (2, 2)), color=col, alpha=0.7, lw=1.1)[0])
            ghost_pt.append(ax.plot([], [], "o", mfc="white", mew=1.6, color=col, ms=7)[0])
            trail.append(ax.plot([], [], color=col, lw=1.4)[0])
            dot.append(ax.plot([], [], "o", color=col, ms=6.5)[0])
        target = ax.plot([], [], "s", color=TARGET_COLOR, ms=5)[0]
        ring = Circle((0.0, 0.0), s.radius, fill=False, ls="--", color="0.3", lw=0.8)
        ax.add_patch(ring)
        ax.set_aspect("equal")
        ax.set_xticks([])
        ax.set_yticks([])
        title = ax.set_title("", fontsize=8, loc="left")
        marks = []
        for d, col, name in ((dn, _NONE_COLOR, "no filter"), (dfl, _FILTER_COLOR, s.filter)):
            bx.plot(t[idx], d[idx], color=col, lw=1.4, label=name)
            marks.append(bx.plot([], [], "o", color=col, ms=4)[0])
        bx.axhline(s.radius, color="0.2", lw=0.9, ls="--")
        cursor = bx.axvline(t[idx[0]], color="0.6", lw=0.8)
        bx.set_yscale("log")
        log_ticks(bx, "y", plain=True)
        bx.set_ylim(max(0.5 * float(np.min(dn[idx])), 0.05),
                    2.0 * float(max(np.max(dn[idx]), np.max(dfl[idx]))))
        bx.set_xlabel("t (s)", fontsize=8)
        bx.set_title(f"distance uav{i + 1}-uav{j + 1} (m); dashed: {s.radius:g} m",
                     fontsize=8, loc="left")
        bx.tick_params(labelsize=7)
        bx.legend(fontsize=7, frameon=False, loc="lower right")
        readout = bx.text(0.02, 0.04, "", transform=bx.transAxes, fontsize=7, va="bottom")
        for m, f in enumerate(frames):
            c = 0.5 * (pf[f, i] + pf[f, j])
            lo = max(0, f - 40)
            for u in range(n):
                ghost[u].set_data(pn[lo:f + 1, u, 0], pn[lo:f + 1, u, 1])
                ghost_pt[u].set_data([pn[f, u, 0]], [pn[f, u, 1]])
                trail[u].set_data(pf[lo:f + 1, u, 0], pf[lo:f + 1, u, 1])
                dot[u].set_data([pf[f, u, 0]], [pf[f, u, 1]])
            target.set_data([pf[f, n, 0]], [pf[f, n, 1]])
            ring.center = tuple(pf[f, i])
            ax.set_xlim(c[0] - half[m], c[0] + half[m])
            ax.set_ylim(c[1] - half[m], c[1] + half[m])
            title.set_text(f"t = {t[f]:5.1f} s   filled: {s.filter} filter, hollow: none")
            for mk, d in zip(marks, (dn, dfl)):
                mk.set_data([t[f]], [d[f]])
            cursor.set_xdata([t[f], t[f]])
            readout.set_text(f"no filter {dn[f]:.1f} m, {s.filter} {dfl[f]:.1f} m")
            canvas.draw()
            if m == 0:  # the layout solved once, on the first frame
                fig.set_layout_engine("none")
            w, h = canvas.get_width_height()
            images.append(Image.frombuffer("RGBA", (w, h), bytes(canvas.buffer_rgba()),
                                           "raw", "RGBA", 0, 1).convert("RGB"))

    draw()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    pal = Image.new("P", (1, 1))
    pal.putpalette(_palette())
    out = [im.quantize(palette=pal, dither=Image.Dither.NONE) for im in images]
    out[0].save(path, save_all=True, append_images=out[1:], duration=100, loop=0,
                optimize=True)
    return path


def _palette() -> list[int]:
    """The animation's fixed palette (256 RGB triples, flattened): the UAVs', the target's
    and the two runs' colours exactly, their blends with white (anti-aliasing, the ghosts),
    and greys, so that no colour is merged with another between frames."""
    from matplotlib.colors import to_rgb

    from encircle.outputs.style import TARGET_COLOR, UAV_COLORS

    base = [to_rgb(c) for c in (*UAV_COLORS, TARGET_COLOR, _FILTER_COLOR, _NONE_COLOR)]
    cols = list(base)
    for c in base:
        for w in np.linspace(0.1, 0.9, 9):
            cols.append(tuple(w + (1 - w) * x for x in c))
    cols += [(g, g, g) for g in np.linspace(0.0, 1.0, 48)]
    cols = cols[:256] + [(1.0, 1.0, 1.0)] * (256 - len(cols))
    return [int(round(255 * v)) for c in cols for v in c]


def _call(name, *args, **kwargs):
    return (name, args, kwargs)


def safety_specs(sx: SafetySection) -> list[FigureSpec]:
    """Figures S1 and S2 (``section = "safety"``)."""
    s, ds = sx.settings, sx.data
    a = ds["min_separation"].sel(filter="none").values
    b = ds["min_separation"].sel(filter=s.filter).values
    counts = "Starts " + "; ".join(
        f"below {d:g} m: {int(ds.attrs[f'below_{d:g}m_none'])} without, "
        f"{int(ds.attrs[f'below_{d:g}m_{s.filter}'])} with" for d in MARKS)
    nb = int(ds.attrs[f"below_{s.radius:g}m_{s.filter}"]) if s.radius in MARKS else int(
        np.sum(b < s.radius))
    on, st = (int(ds.attrs["filtered_below_on_barrier"]),
              int(ds.attrs["filtered_below_started_below"]))
    ser = _series(sx.pair)
    i, j = ser["pairs"][ser["q"]]
    dn, dfl = float(np.min(ser["pairdist_none"])), float(np.min(ser["pairdist_filtered"]))
    return [
        FigureSpec(
            "figS1_closest_approach", "Figure S1",
            "Closest approach over random starts, without and with the filter",
            f"{a.size} random starts of the Monte Carlo sweep W2 (four UAVs uniform in a 300 m "
            f"square around the paper's target, 5-10 m/s, any heading; τ = {num(s.tau)}, "
            f"{num(s.t_end)} s, rtol = atol = {num(s.rtol)}), each flown without a filter and "
            f"with safety.filter = \"{s.filter}\" keeping uav.safety_radius = {num(s.radius)} m. "
            f"The closest approach is the smallest distance of two UAVs over the output "
            f"samples (every {num(s.t_sample)} s). {counts}. Closest without: {num(np.min(a))} "
            f"m; with: {num(np.min(b))} m. Of the {nb} filtered starts below {num(s.radius)} m, "
            f"{on} rest on the barrier (within {_ON_BARRIER:g} m of it: the filter holds h = 0 "
            f"to the integrator's tolerance), {st} start with a pair already closer than "
            f"{num(s.radius)} m, and the remaining {nb - on - st} started apart and came below it "
            f"(where the filter needs a slack: the input limits cannot meet the barrier "
            f"condition, a \"safety_slack\" event of the run). (b) each start as a dot: "
            f"above the diagonal the filter kept the pair further apart.",
            _call("report.safety.fig_closest_approach", a, b, s.radius, s.filter,
                  label="Figure S1"),
            lambda: ds, section="safety"),
        FigureSpec(
            "figS2_encounter", "Figure S2", "The closest encounter, resolved by the filter",
            f"W2 start {sx.closest}, the start whose unfiltered run comes closest: uav{i + 1} "
            f"and uav{j + 1} pass {num(dn)} m apart at t = {num(ser['t'][ser['k']])} s without "
            f"a filter, {num(dfl)} m with the {s.filter} filter. (a) Their paths over ±8 s "
            f"(dashed: no filter; dots at the unfiltered closest approach; dashed circle: "
            f"{num(s.radius)} m around uav{i + 1} of the filtered run); (b) their distance over "
            f"time (log scale). The animation below shows the same encounter.",
            _call("report.safety.fig_encounter", ser, s.radius, s.filter, label="Figure S2"),
            lambda: _encounter_dataset(ser), section="safety")]


def _encounter_dataset(ser):
    import xarray as xr

    return xr.Dataset({"pair_distance_none": ("time", np.asarray(ser["pairdist_none"]),
                                              {"units": "m"}),
                       "pair_distance_filtered": ("time", np.asarray(ser["pairdist_filtered"]),
                                                  {"units": "m"}),
                       "positions_none": (("time", "agent", "xy"), np.asarray(ser["pos_none"]),
                                          {"units": "m"}),
                       "positions_filtered": (("time", "agent", "xy"),
                                              np.asarray(ser["pos_filtered"]), {"units": "m"})},
                      coords={"time": ("time", np.asarray(ser["t"]), {"units": "s"})},
                      attrs={"pair": list(ser["pairs"][ser["q"]])})
