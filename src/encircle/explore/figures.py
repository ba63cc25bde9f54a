"""Plotly figures of one or two runs, as plain dicts, decimated for the browser.

Figures are plain ``{"data": [...], "layout": {...}}`` dicts (building ``go.Figure``
objects validates every property and costs more than the simulation). Numeric arrays go as
plotly's typed arrays ``{"dtype": "f4", "bdata": base64}`` (4 bytes a number instead of ~18
characters of JSON). Time series are decimated to at most :data:`MAX_POINTS` points per trace
by keeping each bucket's minimum and maximum, so peaks (``peak_dv``, ``peak_dphi``) survive;
paths are sampled on a uniform grid of at most :data:`MAX_POINTS` times, the same grid the
time cursor scrubs (:func:`scrub_data`).

The UAVs' colours are those of the trajectories' legend in every view (the time views list
only their special traces). Views (``figures`` keys): ``traj`` (paths in the plane; the cursor adds the agents, the live
links ``eqn:adj`` and the desired slots at the scrubbed time), ``inputs`` (``[v', phi']``),
``speeds`` (speed and heading, observer estimates dashed), ``errors`` (``|p_i - p_t - P_i|``,
log axis), ``lambda2`` (algebraic connectivity).
"""

from __future__ import annotations

import base64

import numpy as np

from ..plots import uav_color

__all__ = ["MAX_POINTS", "FIGURE_KEYS", "encode", "decode", "minmax_indices", "uniform_indices",
           "figures", "scrub_data", "RUN_STYLES"]

#: most points per trace sent to the browser
MAX_POINTS = 400
#: the views, in page order
FIGURE_KEYS = ("traj", "inputs", "speeds", "errors", "lambda2")
#: line style and name of run A and B (compare mode)
RUN_STYLES = ({"dash": "solid", "label": "A", "width": 1.6},
              {"dash": "dash", "label": "B", "width": 1.4})
_ERROR_FLOOR = 1e-6


def encode(a, dtype="f4") -> dict:
    """A plotly typed array ``{"dtype", "bdata"}`` of ``a`` (little-endian)."""
    a = np.ascontiguousarray(np.asarray(a, dtype="<" + dtype).ravel())
    return {"dtype": dtype, "bdata": base64.b64encode(a.tobytes()).decode("ascii")}


def decode(x) -> np.ndarray:
    """The numbers of a typed array from :func:`encode` (or of a plain list)."""
    if isinstance(x, dict):
        return np.frombuffer(base64.b64decode(x["bdata"]), dtype="<" + x["dtype"]).astype(float)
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


def _layout(title, **kw) -> dict:
    lay = dict(title=dict(text=title, x=0.01, xanchor="left", y=0.985, yanchor="top",
                          yref="container", font=dict(size=13)),
               margin=dict(l=60, r=12, t=58, b=42), paper_bgcolor="white", plot_bgcolor="white",
               showlegend=True, legend=dict(font=dict(size=10), orientation="h", x=0, xanchor="left",
                                           y=1.01, yanchor="bottom"),
               uirevision="keep", hovermode="closest", font=dict(family="sans-serif"))
    lay.update(kw)
    return lay


def _two_rows(title, top, bottom, t_end) -> dict:
    return _layout(
        title,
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


def _name(k: int, run: int, compare: bool) -> str:
    return f"uav{k + 1}" + (f" {RUN_STYLES[run]['label']}" if compare else "")


def figures(results, labels=None) -> dict:
    """The views of runs ``results`` (one, or two to compare: A solid, B dashed).

    Parameters
    ----------
    results : list of Result
        Runs on the same time grid (A first).
    labels : list of str, optional
        Legend names of the runs (default ``"A"``, ``"B"``).

    Returns
    -------
    dict
        ``{key: figure dict}`` for the keys of :data:`FIGURE_KEYS`.
    """
    compare = len(results) > 1
    labels = labels or [s["label"] for s in RUN_STYLES[:len(results)]]
    t_end = float(results[0].t[-1])
    traj, inputs, speeds, errors, lam = [], [], [], [], []
    for r, res in enumerate(results):
        st = RUN_STYLES[r]
        t = res.t
        line = lambda k, **kw: dict(color=uav_color(k), dash=st["dash"], width=st["width"], **kw)  # noqa: E731
        idx = uniform_indices(len(t))
        heads_t = np.unwrap(res.headings[:, -1])  # the target's heading comes from atan2
        for k in range(res.n):
            nm = _name(k, r, compare)
            grp = dict(legendgroup=nm)
            traj.append(dict(type="scatter", mode="lines", name=nm, line=line(k),
                             x=encode(res.positions[idx, k, 0]), y=encode(res.positions[idx, k, 1]),
                             hoverinfo="name", **grp))
            inputs.append(_series(t, res.inputs[:, k, 0], name=nm, line=line(k), showlegend=False,
                                  **grp))
            inputs.append(_series(t, res.inputs[:, k, 1], name=nm, line=line(k), xaxis="x2",
                                  yaxis="y2", showlegend=False, **grp))
            speeds.append(_series(t, res.speeds[:, k], name=nm, line=line(k), showlegend=False,
                                  **grp))
            # continuous headings, shifted by whole turns to end next to the target's (as
            # encircle.plots does): a UAV that turned once more is not drawn 2 pi away
            h = res.headings[:, k]
            h = h - 2 * np.pi * np.round((h[-1] - heads_t[-1]) / (2 * np.pi))
            speeds.append(_series(t, h, name=nm, line=line(k),
                                  xaxis="x2", yaxis="y2", showlegend=False, **grp))
            if res.speed_estimates is not None:
                speeds.append(_series(t, res.speed_estimates[:, k], name="v̂ (observer)",
                                      line=dict(color=uav_color(k), dash="dot", width=1.0),
                                      opacity=0.8, showlegend=(k == 0), **grp))
            errors.append(_series(t, np.maximum(res.formation_error[:, k], _ERROR_FLOOR),
                                  name=nm, line=line(k), showlegend=False, **grp))
        lam.append(_series(t, res.lambda2, name=f"λ₂ {labels[r]}" if compare else "λ₂",
                           line=dict(color="#222" if r == 0 else "#d62728", dash=st["dash"],
                                     width=1.6)))
    # the target is the same in every run: drawn once
    res = results[0]
    idx = uniform_indices(len(res.t))
    tgt = dict(color="black", dash="dot", width=1.4)
    traj.append(dict(type="scatter", mode="lines", name="target", line=tgt,
                     x=encode(res.target_position[idx, 0]), y=encode(res.target_position[idx, 1]),
                     hoverinfo="name"))
    speeds.append(_series(res.t, res.speeds[:, -1], name="target", line=tgt))
    # the UAVs' headings are continuous states; the target's comes from atan2: unwrap it
    speeds.append(_series(res.t, np.unwrap(res.headings[:, -1]), name="target", line=tgt,
                          xaxis="x2", yaxis="y2", showlegend=False))
    errors.append(dict(type="scatter", mode="lines", name="1 m threshold", x=[0, t_end], y=[1, 1],
                       line=dict(color="#888", dash="dash", width=1), hoverinfo="skip"))
    inputs_layout = _two_rows("Control inputs u = [v′, φ′]", "v′ (m/s²)", "φ′ (rad/s)", t_end)
    clipped = False
    for j, ax in enumerate(("yaxis", "yaxis2")):
        rng, cut = _robust_range([r.inputs[..., j] for r in results])
        if cut:
            inputs_layout[ax]["range"] = rng
            clipped = True
    if clipped:
        inputs_layout["title"]["text"] += " · peaks beyond the axes (see peak_dv, peak_dphi; " \
                                          "double-click: all)"
    inputs_layout["showlegend"] = False
    return {
        "traj": dict(data=traj, layout=_layout(
            "Trajectories (links and agents at the cursor time)",
            xaxis=_axis("x (m)"), yaxis=_axis("y (m)", scaleanchor="x", scaleratio=1))),
        "inputs": dict(data=inputs, layout=inputs_layout),
        "speeds": dict(data=speeds, layout=_two_rows(
            "Speed and heading" + (" (observer estimates dotted)" if any(
                r.speed_estimates is not None for r in results) else ""),
            "v (m/s)", "φ (rad, mod 2π)", t_end)),
        "errors": dict(data=errors, layout=_layout(
            "Position errors |pᵢ − pₜ − Pᵢ| (log axis)",
            xaxis=_axis("t (s)", range=[0, t_end]), yaxis=_axis("error (m)", type="log"))),
        "lambda2": dict(data=lam, layout=_layout(
            "Algebraic connectivity λ₂(t)", xaxis=_axis("t (s)", range=[0, t_end]),
            yaxis=_axis("λ₂", rangemode="tozero"))),
    }


def scrub_data(results) -> dict:
    """What the time cursor needs, on the uniform grid of :func:`uniform_indices`.

    Returns
    -------
    dict
        ``t`` (K,), and per run in ``runs``: ``pos`` (K, m, 2) flattened (f8), ``m`` agents
        (the UAVs, then the target), ``offsets`` (n, 2), ``lambda2`` (K,), ``R``, ``sigma``,
        ``colors`` of the UAVs, ``dash`` and ``label``.
    """
    res0 = results[0]
    idx = uniform_indices(len(res0.t))
    runs = []
    for r, res in enumerate(results):
        runs.append(dict(
            pos=encode(res.positions[idx], "f8"), m=int(res.positions.shape[1]),
            offsets=res.offsets.tolist(), lambda2=encode(res.lambda2[idx], "f8"),
            R=float(res.params["R"]), sigma=float(res.params["sigma"]),
            colors=[uav_color(k) for k in range(res.n)], dash=RUN_STYLES[r]["dash"],
            label=RUN_STYLES[r]["label"]))
    return dict(t=encode(res0.t[idx], "f8"), runs=runs, compare=len(results) > 1)
