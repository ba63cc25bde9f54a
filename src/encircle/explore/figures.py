"""Plotly figures of one or two runs, as plain dicts, decimated for the browser.

Figures are plain ``{"data": [...], "layout": {...}}`` dicts (building ``go.Figure``
objects validates every property and costs more than the simulation). Numeric arrays go as
plotly's typed arrays ``{"dtype": "f4", "bdata": base64}`` (4 bytes a number instead of ~18
characters of JSON). Time series are decimated to at most :data:`MAX_POINTS` points per trace
by keeping each bucket's minimum and maximum, so peaks (``peak_dv``, ``peak_dphi``) survive;
paths are sampled on a uniform grid of at most :data:`MAX_POINTS` times, the same grid the
time cursor scrubs (:func:`scrub_data`).

The UAVs' colours are those of the trajectories' legend in every view (the time views list
only their special traces; in compare mode one entry per UAV groups A's and B's lines, the
line styles listed once, in a column beside the plot). Views (``figures`` keys): ``traj``
(paths in the plane; the cursor adds the agents, the live links ``eqn:adj`` and the desired
slots at the scrubbed time), ``inputs`` (``[v', phi']``), ``speeds`` (speed and heading,
observer estimates dotted), ``errors`` (``|p_i - p_t - P_i|``, log axis), ``lambda2``
(algebraic connectivity). The plane view is drawn in one of :data:`VIEWS`: the world, or the
target's frame (the target at the origin, turned with a rotating formation's slots,
``formation.orbit_rate``), where the slots stand still and each path ends on its slot.

Above :data:`~encircle.outputs.style.SWARM_UAVS` UAVs (:func:`is_swarm`) the views are the
swarm's (:func:`swarm_figures`): the median, 5-95 % band and extremes over the UAVs in time,
and the swarm at the cursor relative to the target, each UAV a dot coloured by its formation
error; the cursor's data then holds float32 positions and one byte of error a UAV a frame,
on as many frames as :data:`SWARM_SCRUB_BYTES` allows, so that what a change sends is bounded
whatever n.

Titles are short and start at the left; a second, smaller line carries the rest, so that
neither runs into the plot's toolbar at the top right (:data:`MODEBAR_REMOVE` keeps it short).
"""

from __future__ import annotations

import base64
import warnings

import numpy as np
from matplotlib.colors import to_hex

from encircle.errors import ValidationError
from encircle.model.orbit import target_frame
from encircle.outputs.style import SWARM_ERROR_CMAP, SWARM_UAVS, uav_color

__all__ = ["MAX_POINTS", "TITLE_MAX", "SUBTITLE_MAX", "MODEBAR_REMOVE", "SWARM_SCRUB_BYTES",
           "SWARM_MAX_LINKS", "SWARM_MAX_DRAWN", "SWARM_RUN_COLORS", "FIGURE_KEYS", "encode", "decode",
           "minmax_indices", "uniform_indices", "is_swarm", "figures", "swarm_figures",
           "swarm_colorscale", "scrub_data", "RUN_STYLES", "VIEWS", "check_view", "view_positions"]

#: most points per trace sent to the browser
MAX_POINTS = 400
#: longest view title and subtitle (characters): they stay clear of the plot's toolbar
TITLE_MAX, SUBTITLE_MAX = 40, 64
#: the buttons the views' toolbar leaves out (selection tools draw nothing here), so that it
#: is short (the titles' band is the rest of the top margin)
MODEBAR_REMOVE = ("select2d", "lasso2d", "autoScale2d", "toggleSpikelines",
                  "hoverClosestCartesian", "hoverCompareCartesian")
#: bytes the time cursor's data of a swarm may take per change (raw; base64 adds a third):
#: the number of frames follows
SWARM_SCRUB_BYTES = 1_000_000
#: most links the cursor draws in a swarm view (one trace; the count is of all)
SWARM_MAX_LINKS = 1500
#: most UAVs the cursor draws of all runs (beyond: an evenly spread subset of each run's,
#: so that the frames stay many and the bytes bounded whatever n)
SWARM_MAX_DRAWN = 4096
#: the views, in page order
FIGURE_KEYS = ("traj", "inputs", "speeds", "errors", "lambda2")
#: the frames the trajectories can be drawn in: ``world`` (the plane as flown) or ``target``
#: (relative to the target and, for a rotating formation, turning with its slots, so that
#: the slots stand still: :func:`encircle.model.orbit.target_frame`, as
#: :mod:`encircle.outputs.target_frame` draws it for reports)
VIEWS = {"world": "world", "target": "target's frame"}
#: line style and name of run A and B (compare mode)
RUN_STYLES = ({"dash": "solid", "label": "A", "width": 1.6},
              {"dash": "dash", "label": "B", "width": 1.4})
_ERROR_FLOOR = 1e-6


def encode(a, dtype="f4") -> dict:
    """A plotly typed array ``{"dtype", "bdata"}`` of ``a`` (little-endian)."""
    a = np.ascontiguousarray(np.asarray(a, dtype=dtype if dtype in ("u1", "i1") else "<" + dtype)
                             .ravel())
    return {"dtype": dtype, "bdata": base64.b64encode(a.tobytes()).decode("ascii")}


def decode(x) -> np.ndarray:
    """The numbers of a typed array from :func:`encode` (or of a plain list)."""
    if isinstance(x, dict):
        dt = x["dtype"] if x["dtype"] in ("u1", "i1") else "<" + x["dtype"]
        return np.frombuffer(base64.b64decode(x["bdata"]), dtype=dt).astype(float)
    return np.asarray(x, dtype=float)


def uniform_indices(T: int, max_points: int = MAX_POINTS) -> np.ndarray:
    """At most ``max_points`` evenly spread indices of ``range(T)``, first and last included."""
    if T <= max_points:
        return np.arange(T)
    return np.unique(np.linspace(0, T - 1, max_points).round().astype(np.int64))


def minmax_indices(y, max_points: int = MAX_POINTS) -> np.ndarray:
    """Indices of ``y (T,)`` to draw: each of ``max_points // 2`` buckets' argmin and argmax
    (in time order) plus the first and last sample; all of them when ``T <= max_points``."""
    y = np.asarray(y, dtype=float)
    T = y.shape[0]
    if T <= max_points:
        return np.arange(T)
    nb = max(1, (max_points - 2) // 2)
    w = -(-T // nb)
    pad = np.concatenate([y, np.full(nb * w - T, y[-1])]).reshape(nb, w)
    base = np.arange(nb) * w
    lo, hi = base + pad.argmin(axis=1), base + pad.argmax(axis=1)
    idx = np.concatenate([[0, T - 1], np.minimum(lo, T - 1), np.minimum(hi, T - 1)])
    return np.unique(idx)


def _series(t, y, **kw) -> dict:
    idx = minmax_indices(y)
    return dict(type="scatter", mode="lines", x=encode(t[idx]), y=encode(y[idx]), **kw)


def _axis(title, **kw) -> dict:
    return dict(title=dict(text=title, font=dict(size=11)), showgrid=True, gridcolor="#eee",
                zeroline=False, linecolor="#999", ticks="outside", tickfont=dict(size=10), **kw)


def _layout(title, subtitle: str = "", **kw) -> dict:
    """A view's layout: its title (and a smaller grey line under it) at the top left, in a
    band of the top margin the plot's toolbar (top right) leaves free (titles are short:
    :data:`TITLE_MAX` characters, subtitles :data:`SUBTITLE_MAX`), a legend of one row
    just above the plot."""
    head = dict(text=title, x=0.01, xanchor="left", y=0.985, yanchor="top", yref="container",
                font=dict(size=13))
    if subtitle:
        head["subtitle"] = dict(text=subtitle, font=dict(size=10.5, color="#666"))
    lay = dict(title=head,
               # the title's line, the subtitle's, then the legend's row above the plot
               margin=dict(l=60, r=12, t=82 if subtitle else 62, b=42),
               paper_bgcolor="white", plot_bgcolor="white",
               showlegend=True, legend=dict(font=dict(size=10), orientation="h", x=0, xanchor="left",
                                           y=1.01, yanchor="bottom"),
               uirevision="keep", hovermode="closest", font=dict(family="sans-serif"))
    lay.update(kw)
    return lay


def _two_rows(title, subtitle, top, bottom, t_end) -> dict:
    return _layout(
        title, subtitle,
        xaxis=_axis("", anchor="y", matches="x2", showticklabels=False, range=[0, t_end]),
        yaxis=_axis(top, domain=[0.54, 1.0]),
        xaxis2=_axis("t (s)", anchor="y2", range=[0, t_end]),
        yaxis2=_axis(bottom, domain=[0.0, 0.46]))


def _robust_range(values, q=0.5, pad=0.3):
    """``(range, clipped)``: the axis range that leaves out the top and bottom ``q`` percent
    of ``values`` (the brief initial peaks of finite-time laws would squash everything else)
    when they reach beyond it, padded by ``pad``; ``(None, False)`` when nothing would be cut."""
    v = np.concatenate([np.ravel(x) for x in values])
    lo, hi = np.percentile(v, [q, 100 - q])
    span = max(hi - lo, 1e-9)
    lo, hi = lo - pad * span, hi + pad * span
    if v.min() >= lo and v.max() <= hi:
        return None, False
    return [float(lo), float(hi)], True


def check_view(view) -> str:
    """``view`` if it is one of :data:`VIEWS`, else a :class:`ValidationError` naming it."""
    if not isinstance(view, str) or view not in VIEWS:
        raise ValidationError("view", view, "one of " + ", ".join(repr(v) for v in VIEWS))
    return view


def view_positions(res, view: str = "world") -> np.ndarray:
    """The positions ``(T, n + 1, 2)`` of run ``res`` (the target last) as the trajectories
    draw them in ``view``: as flown (``world``), or in the target's frame (``target``: the
    target at the origin, turned by ``-orbit_rate t``, :func:`encircle.model.orbit.target_frame`)."""
    if check_view(view) == "world":
        return res.positions
    return target_frame(res.positions, res.t, _rate(res))


def _rate(res) -> float:
    """The run's orbit rate (rad/s; 0: fixed slots, also for a result-like object that
    records none)."""
    return float(getattr(res, "orbit_rate", 0.0))


def _frame_text(res, view: str) -> tuple[str, str, str, str]:
    """The plane view's title, subtitle and axis titles in ``view``."""
    if view == "world":
        return ("Trajectories", "links, agents and slots at the cursor time", "x (m)", "y (m)")
    rate = _rate(res)
    if rate != 0.0:
        return ("In the target's frame", f"turning with the slots at {rate:.3g} rad/s",
                "x′ (m)", "y′ (m)")
    return ("In the target's frame", "translating with the target", "x − xₜ (m)", "y − yₜ (m)")


def _name(k: int, run: int, compare: bool) -> str:
    return f"uav{k + 1}" + (f" {RUN_STYLES[run]['label']}" if compare else "")


def is_swarm(results) -> bool:
    """Draw these runs as a swarm (more than :data:`~encircle.outputs.style.SWARM_UAVS`
    UAVs in one): statistics and colour as data, no line and no legend entry per UAV."""
    return max(r.n for r in results) > SWARM_UAVS


def figures(results, labels=None, view: str = "world") -> dict:
    """The views of runs ``results`` (one, or two to compare: A solid, B dashed): one line
    per UAV up to :data:`~encircle.outputs.style.SWARM_UAVS` UAVs, else the swarm's
    statistics (:func:`swarm_figures`).

    Parameters
    ----------
    results : list of Result
        Runs on the same time grid (A first).
    labels : list of str, optional
        Legend names of the runs (default ``"A"``, ``"B"``).
    view : {"world", "target"}
        The frame of the trajectories (:data:`VIEWS`, :func:`view_positions`).

    Returns
    -------
    dict
        ``{key: figure dict}`` for the keys of :data:`FIGURE_KEYS`.
    """
    view = check_view(view)
    if is_swarm(results):
        return swarm_figures(results, labels, view)
    compare = len(results) > 1
    labels = labels or [s["label"] for s in RUN_STYLES[:len(results)]]
    t_end = float(results[0].t[-1])
    traj, inputs, speeds, errors, lam = [], [], [], [], []
    for r, res in enumerate(results):
        st = RUN_STYLES[r]
        t = res.t
        line = lambda k, **kw: dict(color=uav_color(k), dash=st["dash"], width=st["width"], **kw)  # noqa: E731
        idx = uniform_indices(len(t))
        pos = view_positions(res, view)
        heads_t = np.unwrap(res.headings[:, -1])  # the target's heading comes from atan2
        for k in range(res.n):
            nm = _name(k, r, compare)
            # one legend entry per UAV: A's and B's lines of a UAV in one group (a click
            # hides both), the line styles once below (16 entries squeezed the view)
            grp = dict(legendgroup=f"uav{k + 1}")
            traj.append(dict(type="scatter", mode="lines", name=nm if r else f"uav{k + 1}",
                             line=line(k), showlegend=r == 0,
                             x=encode(pos[idx, k, 0]), y=encode(pos[idx, k, 1]),
                             hoverinfo="name", **grp))
            inputs.append(_series(t, res.inputs[:, k, 0], name=nm, line=line(k), showlegend=False,
                                  **grp))
            inputs.append(_series(t, res.inputs[:, k, 1], name=nm, line=line(k), xaxis="x2",
                                  yaxis="y2", showlegend=False, **grp))
            speeds.append(_series(t, res.speeds[:, k], name=nm, line=line(k), showlegend=False,
                                  **grp))
            # continuous headings, shifted by whole turns to end next to the target's (as
            # encircle.outputs.run_panels does): a UAV that turned once more is not drawn
            # 2 pi away
            h = res.headings[:, k]
            h = h - 2 * np.pi * np.round((h[-1] - heads_t[-1]) / (2 * np.pi))
            speeds.append(_series(t, h, name=nm, line=line(k),
                                  xaxis="x2", yaxis="y2", showlegend=False, **grp))
            if res.speed_estimates is not None:
                speeds.append(_series(t, res.speed_estimates[:, k], name="v̂ (observer)",
                                      line=dict(color=uav_color(k), dash="dot", width=1.0),
                                      opacity=0.8, showlegend=(k == 0 and r == 0),
                                      legendgroup="observer"))
            errors.append(_series(t, np.maximum(res.formation_error[:, k], _ERROR_FLOOR),
                                  name=nm, line=line(k), showlegend=False, **grp))
        lam.append(_series(t, res.lambda2, name=f"λ₂ {labels[r]}" if compare else "λ₂",
                           line=dict(color="#222" if r == 0 else "#d62728", dash=st["dash"],
                                     width=1.6)))
    # the target is the same in every run: drawn once
    res = results[0]
    idx = uniform_indices(len(res.t))
    tgt = dict(color="black", dash="dot", width=1.4)
    if view == "world":
        traj.append(dict(type="scatter", mode="lines", name="target", line=tgt,
                         x=encode(res.target_position[idx, 0]),
                         y=encode(res.target_position[idx, 1]), hoverinfo="name"))
    else:  # the target stands at the origin; the slots' radii (standoff distances) around it
        traj.append(dict(type="scatter", mode="markers", name="target", x=[0.0], y=[0.0],
                         marker=dict(symbol="star", size=12, color="black"), hoverinfo="name"))
        traj += _standoff_circles(res.offsets)
    if compare:
        traj += [_legend_only(f"{labels[r]}: {RUN_STYLES[r]['dash'].replace('dash', 'dashed')}",
                              dict(color="#555", dash=RUN_STYLES[r]["dash"], width=1.6))
                 for r in range(len(results))]
    speeds.append(_series(res.t, res.speeds[:, -1], name="target", line=tgt))
    # the UAVs' headings are continuous states; the target's comes from atan2: unwrap it
    speeds.append(_series(res.t, np.unwrap(res.headings[:, -1]), name="target", line=tgt,
                          xaxis="x2", yaxis="y2", showlegend=False))
    errors.append(_threshold(t_end))
    inputs_layout = _inputs_layout(results, t_end, lambda r: r.inputs)
    inputs_layout["showlegend"] = False
    title, subtitle, xt, yt = _frame_text(res, view)
    return {
        "traj": dict(data=traj, layout=_layout(
            title, subtitle,
            xaxis=_axis(xt), yaxis=_axis(yt, scaleanchor="x", scaleratio=1),
            # a column at the right: one entry per UAV never squeezes the plot from above
            legend=dict(font=dict(size=10), orientation="v", x=1.02, xanchor="left", y=1.0,
                        yanchor="top", tracegroupgap=0), margin=dict(l=60, r=12, t=62, b=42))),
        "inputs": dict(data=inputs, layout=inputs_layout),
        "speeds": dict(data=speeds, layout=_two_rows(
            "Speed and heading", "observer estimates dotted" if any(
                r.speed_estimates is not None for r in results) else "", "v (m/s)",
            "φ (rad, mod 2π)", t_end)),
        "errors": dict(data=errors, layout=_layout(
            "Position errors |pᵢ − pₜ − Pᵢ|", "log axis",
            xaxis=_axis("t (s)", range=[0, t_end]), yaxis=_axis("error (m)", type="log"))),
        "lambda2": dict(data=lam, layout=_lambda2_layout(t_end)),
    }


def _standoff_circles(offsets) -> list:
    """The slots' distinct radii as dotted circles about the origin, one trace (a legend
    entry ``standoff radius``)."""
    off = np.asarray(offsets, float)
    radii = [r for r in np.unique(np.round(np.hypot(off[:, 0], off[:, 1]), 6)) if r > 0]
    ang = np.linspace(0.0, 2.0 * np.pi, 97)
    x: list = []
    y: list = []
    for r in radii[:16]:  # a lattice has many rings: the first few say it
        x += (r * np.cos(ang)).tolist() + [None]
        y += (r * np.sin(ang)).tolist() + [None]
    return [dict(type="scatter", mode="lines", name="standoff radius", x=x, y=y,
                 line=dict(color="#bbb", dash="dot", width=1), hoverinfo="skip")] if radii else []


def _legend_only(name: str, line: dict, **kw) -> dict:
    """A legend entry with nothing drawn (a line style's key)."""
    return dict(type="scatter", mode="lines", name=name, x=[None], y=[None], line=line,
                hoverinfo="skip", **kw)


def _threshold(t_end: float) -> dict:
    return dict(type="scatter", mode="lines", name="1 m threshold", x=[0, t_end], y=[1, 1],
                line=dict(color="#888", dash="dash", width=1), hoverinfo="skip")


def _lambda2_layout(t_end: float) -> dict:
    return _layout("Algebraic connectivity λ₂(t)", xaxis=_axis("t (s)", range=[0, t_end]),
                   yaxis=_axis("λ₂", rangemode="tozero"))


def _inputs_layout(results, t_end: float, of) -> dict:
    """The inputs view's layout; ``of(result)`` the ``(T, n, 2)`` values its axes range
    over (robustly: a finite-time law's brief initial peaks would squash the rest)."""
    lay = _two_rows("Control inputs u = [v′, φ′]", "", "v′ (m/s²)", "φ′ (rad/s)", t_end)
    clipped = False
    for j, ax in enumerate(("yaxis", "yaxis2")):
        rng, cut = _robust_range([of(r)[..., j] for r in results])
        if cut:
            lay[ax]["range"] = rng
            clipped = True
    if clipped:
        lay["title"]["subtitle"] = dict(text="peaks beyond the axes: see peak_dv, peak_dphi; "
                                             "double-click: all",
                                        font=dict(size=10.5, color="#666"))
        lay["margin"]["t"] = 82
    return lay


# ------------------------------------------------------------------------ swarms
#: line colour of run A and B in a swarm's statistics
SWARM_RUN_COLORS = ("#1f5fa8", "#c0392b")


def _rgba(hex_color: str, alpha: float) -> str:
    h = hex_color.lstrip("#")
    return f"rgba({int(h[0:2], 16)},{int(h[2:4], 16)},{int(h[4:6], 16)},{alpha})"


def _quantiles(y: np.ndarray) -> dict:
    """Per time, over the UAVs (columns; NaN: a dropped UAV): 5 %, median, 95 %, min, max
    (NaN where no UAV is left)."""
    y = np.asarray(y, float)
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN times: NaN, as meant
        if np.isnan(y).any():
            q5, q50, q95 = np.nanpercentile(y, [5, 50, 95], axis=1)
            lo, hi = np.nanmin(y, axis=1), np.nanmax(y, axis=1)
        else:
            q5, q50, q95 = np.percentile(y, [5, 50, 95], axis=1)
            lo, hi = y.min(axis=1), y.max(axis=1)
    return {"q5": q5, "q50": q50, "q95": q95, "min": lo, "max": hi}


def _band(t, q: dict, r: int, label: str, compare: bool, envelope=("min", "max"), **axes) -> list:
    """The traces of one statistic of run ``r``: the 5-95 % band, the median and the
    envelope lines (``envelope``: min and max, or max alone), decimated (the band on the
    uniform grid its two edges share, the lines keeping their peaks)."""
    color, st = SWARM_RUN_COLORS[r], RUN_STYLES[r]
    suffix = f" {label}" if compare else ""
    first = not axes  # the legend lists the top axes' traces only
    idx = uniform_indices(len(t))
    out = [dict(type="scatter", mode="lines", x=encode(t[idx]), y=encode(q["q5"][idx]),
                line=dict(width=0, color=color), hoverinfo="skip", showlegend=False,
                legendgroup=f"band{r}", **axes),
           dict(type="scatter", mode="lines", x=encode(t[idx]), y=encode(q["q95"][idx]),
                fill="tonexty", fillcolor=_rgba(color, 0.18), line=dict(width=0, color=color),
                name="5–95 %" + suffix, showlegend=first, legendgroup=f"band{r}", **axes),
           _series(t, q["q50"], name="median" + suffix, showlegend=first,
                   line=dict(color=color, dash=st["dash"], width=1.6), legendgroup=f"med{r}",
                   **axes)]
    for e in envelope:
        out.append(_series(t, q[e], name=("min / max" if len(envelope) > 1 else e) + suffix,
                           showlegend=first and e == envelope[-1], legendgroup=f"env{r}",
                           line=dict(color=color, dash="dot", width=0.9), **axes))
    return out


def swarm_figures(results, labels=None, view: str = "world") -> dict:
    """The views of large swarms (one run, or two to compare), as
    :mod:`encircle.outputs.swarm_plots` draws them statically: over the UAVs, the median, the
    5-95 % band and the extremes of the inputs, speeds, headings and formation errors in
    time; the plane view is the swarm at the cursor time, relative to the target, each UAV a
    dot coloured by its formation error (the cursor draws it, :func:`scrub_data`). No
    legend entry per UAV. ``view = "target"`` (:data:`VIEWS`) turns the plane view with a
    rotating formation's slots."""
    view = check_view(view)
    compare = len(results) > 1
    labels = labels or [s["label"] for s in RUN_STYLES[:len(results)]]
    res0 = results[0]
    t_end = float(res0.t[-1])
    inputs, speeds, errors, lam = [], [], [], []
    for r, res in enumerate(results):
        t = res.t
        lab = labels[r]
        inputs += _band(t, _quantiles(res.inputs[:, :, 0]), r, lab, compare)
        inputs += _band(t, _quantiles(res.inputs[:, :, 1]), r, lab, compare, xaxis="x2",
                        yaxis="y2")
        speeds += _band(t, _quantiles(res.speeds[:, :-1]), r, lab, compare)
        heads_t = np.unwrap(res.headings[:, -1])
        h = res.headings[:, :-1]
        h = h - 2 * np.pi * np.round((h[-1] - heads_t[-1]) / (2 * np.pi))[None, :]
        speeds += _band(t, _quantiles(h), r, lab, compare, xaxis="x2", yaxis="y2")
        err = np.maximum(res.formation_error, _ERROR_FLOOR)
        errors += _band(t, _quantiles(err), r, lab, compare, envelope=("max",))
        lam.append(_series(t, res.lambda2, name=f"λ₂ {lab}" if compare else "λ₂",
                           line=dict(color="#222" if r == 0 else "#d62728",
                                     dash=RUN_STYLES[r]["dash"], width=1.6)))
    tgt = dict(color="black", dash="dot", width=1.4)
    speeds.append(_series(res0.t, res0.speeds[:, -1], name="target", line=tgt))
    speeds.append(_series(res0.t, np.unwrap(res0.headings[:, -1]), name="target", line=tgt,
                          xaxis="x2", yaxis="y2", showlegend=False))
    errors.append(_threshold(t_end))
    sizes = sorted({r.n for r in results})
    lo, hi = _error_range(results)
    traj = [dict(type="scatter", mode="markers", x=[None], y=[None], hoverinfo="skip",
                 showlegend=False, name="error scale",
                 marker=dict(color=[lo], cmin=lo, cmax=hi, colorscale=swarm_colorscale(),
                             showscale=True, colorbar=_error_colorbar(lo, hi)))]
    R = float(res0.params["R"])
    ang = np.linspace(0, 2 * np.pi, 97)
    traj.append(dict(type="scatter", mode="lines", name=f"R = {R:g} m of the target",
                     x=(R * np.cos(ang)).tolist(), y=(R * np.sin(ang)).tolist(),
                     line=dict(color="#999", dash="dash", width=1), hoverinfo="skip",
                     showlegend=False))
    inputs_layout = _inputs_layout(results, t_end, lambda r: r.inputs)
    turning = view == "target" and _rate(res0) != 0.0
    return {
        "traj": dict(data=traj, layout=_layout(
            f"Swarm of {sizes[0]} UAVs at the cursor" if len(sizes) == 1 else "Swarms at the cursor",
            (f"turning {_rate(res0):.3g} rad/s with the slots (dashed: R); colour: error"
             if turning else f"relative to the target (dashed: R = {R:g} m); colour: error"),
            xaxis=_axis("x′ (m)" if turning else "x − xₜ (m)"),
            yaxis=_axis("y′ (m)" if turning else "y − yₜ (m)", scaleanchor="x", scaleratio=1),
            showlegend=False, margin=dict(l=60, r=12, t=62, b=42))),
        "inputs": dict(data=inputs, layout=inputs_layout),
        "speeds": dict(data=speeds, layout=_two_rows(
            "Speed and heading", "over the UAVs: median, 5–95 %, min / max", "v (m/s)",
            "φ (rad, mod 2π)", t_end)),
        "errors": dict(data=errors, layout=_layout(
            "Position errors |pᵢ − pₜ − Pᵢ|", "over the UAVs: median, 5–95 %, max (log axis)",
            xaxis=_axis("t (s)", range=[0, t_end]), yaxis=_axis("error (m)", type="log"))),
        "lambda2": dict(data=lam, layout=_lambda2_layout(t_end)),
    }


def swarm_colorscale() -> list:
    """:data:`~encircle.outputs.style.SWARM_ERROR_CMAP` as a plotly colour scale."""
    xs = np.linspace(0.0, 1.0, 11)
    return [[float(x), to_hex(SWARM_ERROR_CMAP(float(x)))] for x in xs]


def _error_range(results) -> tuple[int, int]:
    """Whole decades ``(lo, hi)`` of log10 formation error the swarm's colours span."""
    e = np.concatenate([np.ravel(r.formation_error) for r in results])
    e = e[np.isfinite(e)]
    if e.size == 0:
        return -3, 2
    lo = int(np.floor(np.log10(max(np.percentile(e, 1), _ERROR_FLOOR))))
    hi = int(np.ceil(np.log10(max(e.max(), 10.0 ** (lo + 1)))))
    return lo, max(hi, lo + 1)


def _error_colorbar(lo: int, hi: int) -> dict:
    vals = list(range(lo, hi + 1))
    return dict(title=dict(text="error (m)", side="right", font=dict(size=10)), thickness=12,
                len=0.9, tickvals=vals, ticktext=[f"{10.0 ** v:g}" for v in vals],
                tickfont=dict(size=9))


def _frames(T: int, m: int, runs: int) -> np.ndarray:
    """The cursor's sample indices of a swarm of ``m`` UAVs drawn a run: as many as
    :data:`SWARM_SCRUB_BYTES` hold beside the slots (8 bytes a UAV a run), 9 bytes a UAV a
    frame (its position relative to the target, float32, and its error's colour, one
    byte), between 24 and :data:`MAX_POINTS`."""
    k = int((SWARM_SCRUB_BYTES - 8 * m * runs) // max(1, 9 * m * runs))
    return uniform_indices(T, max(24, min(MAX_POINTS, k)))


def _drawn(n: int, runs: int) -> np.ndarray:
    """The UAVs the cursor draws of a run of ``n``: all, or an evenly spread subset when
    the runs hold more than :data:`SWARM_MAX_DRAWN`."""
    m = min(n, SWARM_MAX_DRAWN // runs)
    return np.arange(n) if m == n else np.unique(np.linspace(0, n - 1, m).round().astype(np.int64))


def _error_codes(err: np.ndarray, lo: int, hi: int) -> np.ndarray:
    """Formation errors as bytes: 0..254 over log10 in [lo, hi], 255 for none (dropped)."""
    with np.errstate(all="ignore"):
        x = (np.log10(np.maximum(err, _ERROR_FLOOR)) - lo) / (hi - lo)
    code = np.clip(np.round(254 * x), 0, 254)
    code[~np.isfinite(err)] = 255
    return code.astype(np.uint8)


def _drop_times(res) -> list:
    """Per UAV, the time it drops out (``"drop"`` faults), else None: from then on the
    cursor draws neither it nor its links (it is no longer part of the graph)."""
    out: list = [None] * res.n
    for f in (getattr(res, "params", {}) or {}).get("faults", []) or []:
        if f.get("kind") == "drop" and 1 <= f.get("uav", 0) <= res.n:
            out[f["uav"] - 1] = float(f["t"])
    return out


def scrub_data(results, view: str = "world") -> dict:
    """What the time cursor needs, on the uniform grid of :func:`uniform_indices`, the
    positions in ``view`` (:data:`VIEWS`: as flown, or in the target's frame, where a
    rotating formation's slots stand still).

    Returns
    -------
    dict
        ``t`` (K,), and per run in ``runs``: ``pos`` (K, m, 2) flattened (f8), ``m`` agents
        (the UAVs, then the target), ``offsets`` (n, 2), ``lambda2`` (K,), ``R``, ``sigma``,
        ``colors`` of the UAVs, ``drop`` (each UAV's drop time or None), ``dash``,
        ``label`` and ``orbit`` (the rate, rad/s, at which the cursor turns the slots about
        the target: the formation's in the world view, 0 in the target's frame). A swarm (:func:`is_swarm`) has
        ``swarm`` true and, per run, ``rel`` (K, n, 2) float32 positions relative to the
        target, ``err`` (K, n) its formation errors as bytes (0..254 over log10 in
        ``[lo, hi]``, 255: dropped), ``n`` (the UAVs drawn: all, or an even subset of the
        ``n_all`` beyond :data:`SWARM_MAX_DRAWN`) and ``offsets`` (float32), on at most as
        many frames as :data:`SWARM_SCRUB_BYTES` holds.
    """
    view = check_view(view)
    res0 = results[0]
    swarm = is_swarm(results)
    T = len(res0.t)
    runs_n = len(results)
    idx = _frames(T, max(_drawn(r.n, runs_n).size for r in results), runs_n) if swarm \
        else uniform_indices(T)
    runs = []
    lo, hi = _error_range(results) if swarm else (0, 1)
    for r, res in enumerate(results):
        run = dict(lambda2=encode(res.lambda2[idx], "f8"), R=float(res.params["R"]),
                   sigma=float(res.params["sigma"]), dash=RUN_STYLES[r]["dash"],
                   label=RUN_STYLES[r]["label"],
                   orbit=_rate(res) if view == "world" else 0.0)
        if swarm:
            who = _drawn(res.n, runs_n)
            if view == "world":
                rel = res.positions[idx][:, who, :] - res.positions[idx, -1:, :]
            else:
                rel = target_frame(res.positions[idx], res.t[idx], _rate(res))[:, who, :]
            run.update(n=int(who.size), n_all=int(res.n), rel=encode(rel, "f4"),
                       err=encode(_error_codes(res.formation_error[idx][:, who], lo, hi), "u1"),
                       offsets=encode(res.offsets[who], "f4"))
        else:
            run.update(pos=encode(view_positions(res, view)[idx], "f8"), m=int(res.positions.shape[1]),
                       offsets=res.offsets.tolist(), colors=[uav_color(k) for k in range(res.n)],
                       drop=_drop_times(res))
        runs.append(run)
    out = dict(t=encode(res0.t[idx], "f8"), runs=runs, compare=len(results) > 1, swarm=swarm)
    if swarm:
        out.update(lo=lo, hi=hi, colorscale=swarm_colorscale(), max_links=SWARM_MAX_LINKS)
    return out
