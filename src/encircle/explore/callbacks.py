"""The page's behaviour: what a change of the controls computes, and the Dash wiring.

One server callback (:func:`compute`) turns the controls into runs and everything drawn from
them; it is the round trip ``benchmarks/bench_explore.py`` times. The time cursor is a
client-side callback (:data:`CURSOR_JS`): scrubbing redraws the agents, live links and time
lines in the browser from data the server sent once, with no request. Exports are server
callbacks that reuse the cached runs.
"""

from __future__ import annotations

import math
import traceback
from dataclasses import dataclass, field

import numpy as np

from ..metrics import METRIC_DOCS
from . import settings as S
from .figures import FIGURE_KEYS, figures, scrub_data

__all__ = ["Page", "MAX_SAMPLES", "compute", "metric_rows", "register", "update_request", "json_id", "CURSOR_JS",
           "SYNC_JS", "fmt"]

_OBSERVER_METRICS = ("speed_est_time", "speed_est_rms", "speed_est_max")


@dataclass
class Page:
    """What one change of the controls produces.

    ``errors``: ``{knob id: message}`` (``"_"``: not about one knob); when it is not empty,
    nothing ran and the figures are None (the page keeps showing the last good run).
    """

    figs: dict | None = None
    scrub: dict | None = None
    metrics: list = field(default_factory=list)
    errors: dict = field(default_factory=dict)
    status: str = ""
    t_end: float | None = None
    results: list = field(default_factory=list)
    tables: list = field(default_factory=list)


def fmt(v) -> str:
    """A metric as shown: 6 significant digits; NaN as 'never' (a time) or '—'."""
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "—"
    return f"{v:.6g}"


def metric_rows(results) -> list[dict]:
    """``[{"name", "doc", "values": [float per run]}]``, observer rows only with an observer."""
    ms = [r.metrics() for r in results]
    has_obs = any(r.speed_estimates is not None for r in results)
    rows = []
    for name in ms[0]:
        if name in _OBSERVER_METRICS and not has_obs:
            continue
        rows.append({"name": name, "doc": METRIC_DOCS.get(name, ""),
                     "values": [float(m[name]) for m in ms]})
    return rows


def _check_all(values: dict, base: dict, compare: bool) -> tuple[list, dict]:
    """Validate A (and B); on failure, also each knob alone (on the file's own values), so
    that every bad control gets its message, not only the first."""
    a = S.validate(S.scenario_dict(values, base))
    checked, errors = [a], dict(a.errors)
    if compare:
        b = S.validate(S.compare_dict(values, base), S.COMPARE_KNOBS)
        checked.append(b)
        for k, msg in b.errors.items():
            errors.setdefault(k, msg)
    if errors:
        good = S.knob_defaults(base, has_file=base is not S.PAPER_BASE)
        for k in S.KNOBS + S.REAL_CONDITIONS_KNOBS:
            if k.id in errors or k.id not in values or values[k.id] == good.get(k.id):
                continue
            alone = S.validate(S.scenario_dict({**good, k.id: values[k.id]}, base))
            for kid, msg in alone.errors.items():
                errors.setdefault(kid, msg)
    return checked, errors


#: most output samples per run the page simulates and draws (a longer run: ``encircle run``)
MAX_SAMPLES = 50_000


def _check_size(spec) -> dict:
    from ..simulation import sample_times

    T = sample_times(spec.t_end, spec.t_sample).size
    if T > MAX_SAMPLES:
        return {"t_end": f"t_end = {spec.t_end:g} gives {T} output samples: the page draws at most "
                         f"{MAX_SAMPLES} (shorten it, or run the file with encircle run)"}
    return {}


def compute(values: dict, compare: bool, base: dict, runner) -> Page:
    """Controls -> runs -> figures, cursor data and metrics (the main callback).

    Parameters
    ----------
    values : dict
        ``{knob id: value}`` as the page holds them.
    compare : bool
        Also run setting B (:func:`encircle.explore.settings.compare_dict`).
    base : dict
        The scenario table the knobs apply to (a file's, or ``PAPER_BASE``).
    runner : Runner
    """
    checked, errors = _check_all(values, base, compare)
    if not errors:
        errors = _check_size(checked[0].spec)
    if errors:
        return Page(errors=errors, status="not run: " + "; ".join(
            f"{msg}" for msg in dict.fromkeys(errors.values())))
    try:
        results = runner.run(checked)
    except Exception as e:  # noqa: BLE001 - the server must not die; say what happened
        traceback.print_exc()
        return Page(errors={"_": f"simulation failed: {type(e).__name__}: {e}"},
                    status=f"simulation failed: {type(e).__name__}: {e}")
    bad = [r for r in results if not (np.all(np.isfinite(r.positions)) and np.all(np.isfinite(r.inputs)))]
    if bad:  # never draw NaN as a result
        msg = "the run diverged (non-finite states); try a tighter tolerance or other gains"
        return Page(errors={"_": msg}, status=msg)
    r0, spec = results[0], checked[0].spec
    info = r0.integrator
    tol = f"rtol {info['rtol']:g}" if "rtol" in info else f"dt {info.get('dt', '?')}"
    status = (f"{spec.scenario.n} UAVs, {spec.t_end:g} s, {info.get('method')} ({tol}, "
              f"{info.get('steps')} steps)" + (" · compare A (solid) vs B (dashed)" if compare else "")
              + (f" · simulated in {1e3 * runner.last_seconds:.0f} ms" if runner.last_seconds
                 else " · from the cache"))
    warn = [f"{'AB'[i]}: the integrator hit its step limit" for i, r in enumerate(results)
            if r.integrator.get("limited")]
    if warn:
        status += " · " + "; ".join(warn)
    return Page(figs=figures(results), scrub=scrub_data(results), metrics=metric_rows(results),
                status=status, t_end=spec.t_end, results=results,
                tables=[c.data for c in checked])


# ------------------------------------------------------------------------ client side
#: slider <-> number field of one knob: the field is the knob's value (it accepts anything,
#: so bad values reach validation); the slider follows it when it is in range
SYNC_JS = """
function(slider, field, lo, hi) {
    const nu = window.dash_clientside.no_update;
    const trig = window.dash_clientside.callback_context.triggered;
    const fromSlider = trig.length && trig[0].prop_id.indexOf('"slider"') >= 0;
    if (fromSlider) { return [nu, slider]; }
    if (typeof field === 'number' && isFinite(field) && field >= lo && field <= hi) {
        return [field, nu];
    }
    return [nu, nu];
}
"""

#: the time cursor: agents, live links (eqn:adj, shaded by weight), desired slots and time
#: lines at the scrubbed time, drawn in the browser
CURSOR_JS = """
function(figs, scrub, t) {
    const nu = window.dash_clientside.no_update;
    if (!figs || !scrub) { return [nu, nu, nu, nu, nu, nu]; }
    const dec = function(o) {
        const s = atob(o.bdata), b = new Uint8Array(s.length);
        for (let i = 0; i < s.length; i++) { b[i] = s.charCodeAt(i); }
        return o.dtype === 'f8' ? new Float64Array(b.buffer) : new Float32Array(b.buffer);
    };
    const ts = dec(scrub.t);
    let k = 0;
    for (let i = 1; i < ts.length; i++) {
        if (Math.abs(ts[i] - t) < Math.abs(ts[k] - t)) { k = i; }
    }
    const tk = ts[k];
    const traj = Object.assign({}, figs.traj);
    traj.data = figs.traj.data.slice();
    const info = [];
    scrub.runs.forEach(function(run) {
        const pos = dec(run.pos), lam = dec(run.lambda2), m = run.m, n = m - 1, o = k * m * 2;
        const X = function(i) { return pos[o + 2 * i]; }, Y = function(i) { return pos[o + 2 * i + 1]; };
        const bins = [[[], []], [[], []], [[], []], [[], []]];
        let links = 0;
        for (let i = 0; i < m; i++) {
            for (let j = i + 1; j < m; j++) {
                const r = Math.hypot(X(i) - X(j), Y(i) - Y(j));
                if (r <= run.R) {
                    const b = Math.min(3, Math.floor(4 * (1 - r / run.R)));
                    bins[b][0].push(X(i), X(j), null);
                    bins[b][1].push(Y(i), Y(j), null);
                    links++;
                }
            }
        }
        bins.forEach(function(bn, b) {
            traj.data.push({type: 'scatter', mode: 'lines', x: bn[0], y: bn[1], hoverinfo: 'skip',
                showlegend: false, line: {color: 'rgba(40,100,200,' + (0.2 + 0.25 * b) + ')',
                width: 0.8 + 0.7 * b, dash: run.dash}});
        });
        const sx = [], sy = [], ux = [], uy = [];
        for (let i = 0; i < n; i++) {
            sx.push(X(n) + run.offsets[i][0]); sy.push(Y(n) + run.offsets[i][1]);
            ux.push(X(i)); uy.push(Y(i));
        }
        traj.data.push({type: 'scatter', mode: 'markers', x: sx, y: sy, showlegend: false,
            hoverinfo: 'skip', marker: {symbol: 'circle-open', size: 11, color: run.colors,
            line: {width: 1.2}}});
        traj.data.push({type: 'scatter', mode: 'markers', x: ux, y: uy, showlegend: false,
            name: run.label, hoverinfo: 'x+y+name', marker: {size: 9, color: run.colors,
            symbol: run.dash === 'solid' ? 'circle' : 'square', line: {color: 'white', width: 1}}});
        if (run === scrub.runs[0]) {
            traj.data.push({type: 'scatter', mode: 'markers', x: [X(n)], y: [Y(n)], name: 'target',
                showlegend: false, marker: {symbol: 'star', size: 14, color: 'black'}});
        }
        info.push((scrub.compare ? run.label + ': ' : '') + links + ' links, λ₂ = '
                  + lam[k].toPrecision(4));
    });
    const vline = {type: 'line', xref: 'x', yref: 'paper', x0: tk, x1: tk, y0: 0, y1: 1,
                   line: {color: '#666', width: 1, dash: 'dot'}};
    const withLine = function(f) {
        const g = Object.assign({}, f);
        g.layout = Object.assign({}, f.layout, {shapes: [vline]});
        return g;
    };
    return [traj, withLine(figs.inputs), withLine(figs.speeds), withLine(figs.errors),
            withLine(figs.lambda2), 't = ' + tk.toFixed(1) + ' s · ' + info.join(' · ')];
}
"""


# ------------------------------------------------------------------------ wiring
def register(app, base: dict, runner) -> None:
    """Attach the callbacks to ``app`` (built by :func:`encircle.explore.layout.layout`)."""
    from dash import ALL, MATCH, Input, Output, State, ctx, dcc, no_update

    from .export import figure_png, result_netcdf, scenario_toml
    from .layout import metrics_table

    knob = {"type": "knob", "knob": ALL}

    app.clientside_callback(
        SYNC_JS,
        Output({"type": "slider", "knob": MATCH}, "value"),
        Output({"type": "knob", "knob": MATCH}, "value"),
        Input({"type": "slider", "knob": MATCH}, "value"),
        Input({"type": "knob", "knob": MATCH}, "value"),
        State({"type": "slider", "knob": MATCH}, "min"),
        State({"type": "slider", "knob": MATCH}, "max"),
        prevent_initial_call=True)

    # seed and n apply to random initial states only
    app.clientside_callback(
        "function(init) { const off = init !== 'random'; return [off, off]; }",
        Output({"type": "knob", "knob": "seed"}, "disabled"),
        Output({"type": "knob", "knob": "n"}, "disabled"),
        Input({"type": "knob", "knob": "initial"}, "value"))

    def _values():
        knobs = next(s for s in ctx.states_list if isinstance(s, list))
        return {i["id"]["knob"]: i.get("value") for i in knobs}

    @app.callback(
        Output("figs", "data"), Output("scrub", "data"), Output("metrics", "children"),
        Output({"type": "msg", "knob": ALL}, "children"), Output("status", "children"),
        Output("status", "className"), Output("time", "max"), Output("time", "marks"),
        Input(knob, "value"), Input("compare", "value"))
    def update(vals, compare):
        values = {i["id"]["knob"]: i.get("value") for i in ctx.inputs_list[0]}
        msg_ids = [o["id"]["knob"] for o in ctx.outputs_list[3]]
        page = compute(values, bool(compare), base, runner)
        msgs = [page.errors.get(k, "") for k in msg_ids]
        if page.errors:
            return (no_update, no_update, no_update, msgs, page.status, "status bad",
                    no_update, no_update)
        te = page.t_end
        marks = {float(x): f"{x:g} s" for x in np.linspace(0, te, 7)}
        return (page.figs, page.scrub, metrics_table(page.metrics, bool(compare)), msgs,
                page.status, "status", te, marks)

    app.clientside_callback(
        CURSOR_JS,
        *[Output(f"fig-{k}", "figure") for k in FIGURE_KEYS], Output("cursor", "children"),
        Input("figs", "data"), Input("scrub", "data"), Input("time", "value"))

    def _export(which, compare, kind):
        values = _values()
        page = compute(values, bool(compare) or which == "B", base, runner)
        if page.errors:
            return no_update, "cannot export: " + page.status
        i = 1 if which == "B" and len(page.results) > 1 else 0
        label = "AB"[i]
        stem = f"explore-{label}"
        if kind == "toml":
            return dcc.send_string(scenario_toml(page.tables[i]), f"{stem}.toml"), ""
        if kind == "png":
            return dcc.send_bytes(figure_png(page.results[i]), f"{stem}.png"), ""
        return dcc.send_bytes(result_netcdf(page.results[i]), f"{stem}.nc"), ""

    for kind in ("toml", "png", "nc"):
        def cb(n, which, compare, *_states, kind=kind):
            if not n:
                return no_update, no_update
            try:
                return _export(which, compare, kind)
            except Exception as e:  # noqa: BLE001 - the server must not die
                traceback.print_exc()
                return no_update, f"export failed: {type(e).__name__}: {e}"

        app.callback(Output(f"download-{kind}", "data"), Output(f"export-msg-{kind}", "children"),
                     Input(f"export-{kind}", "n_clicks"), State("export-which", "value"),
                     State("compare", "value"), State(knob, "value"),
                     prevent_initial_call=True)(cb)


def _ids(app, kind: str) -> list:
    return [c.id for c in app.layout._traverse()
            if isinstance(getattr(c, "id", None), dict) and c.id.get("type") == kind]


def update_request(app, values: dict, compare: bool = False, changed=("tau",)) -> dict:
    """The JSON body a browser POSTs to ``/_dash-update-component`` for the main callback
    when the knobs hold ``values`` (the tests and the benchmark send it as the page does).

    Parameters
    ----------
    app : dash.Dash
        From :func:`encircle.explore.make_app`.
    values : dict
        ``{knob id: value}``; every knob of the page must be given.
    compare : bool
    changed : sequence of str
        The knobs the request reports as changed.
    """
    output = next(k for k in app.callback_map if k.startswith("..figs.data..."))
    msgs = [{"id": i, "property": "children"} for i in _ids(app, "msg")]
    knobs = [{"id": i, "property": "value", "value": values[i["knob"]]} for i in _ids(app, "knob")]
    outs = [{"id": "figs", "property": "data"}, {"id": "scrub", "property": "data"},
            {"id": "metrics", "property": "children"}, msgs,
            {"id": "status", "property": "children"}, {"id": "status", "property": "className"},
            {"id": "time", "property": "max"}, {"id": "time", "property": "marks"}]
    changed_ids = [json_id({"type": "knob", "knob": c}) + ".value" for c in changed]
    return {"output": output, "outputs": outs,
            "inputs": [knobs, {"id": "compare", "property": "value",
                               "value": ["on"] if compare else []}],
            "changedPropIds": changed_ids, "state": []}


def json_id(i: dict) -> str:
    """A pattern id as Dash writes it in ``prop_id`` (sorted keys, no spaces)."""
    import json

    return json.dumps(i, sort_keys=True, separators=(",", ":"))
