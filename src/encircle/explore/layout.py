"""The page: controls on the left (from the knob registry), views and metrics on the right.

Component ids: every knob's value is ``{"type": "knob", "knob": id}`` (sliders also have
``{"type": "slider", "knob": id}``) and its message ``{"type": "msg", "knob": id}``; views
are ``fig-<key>`` (:data:`~encircle.explore.figures.FIGURE_KEYS`), the trajectories' frame
``view`` (:data:`~encircle.explore.figures.VIEWS`); the time cursor is ``time``; the metrics table is ``metrics`` (cells carry ``data-metric``, ``data-run`` and the
exact value in ``data-value``).
"""

from __future__ import annotations

import math

from encircle.measure.metrics import METRIC_DOCS
from encircle.explore import settings as S
from encircle.explore.figures import MODEBAR_REMOVE, VIEWS

#: how often the page asks again about a run still computing (ms)
POLL_MS = 1000

__all__ = ["layout", "metrics_table", "fmt", "CSS", "index_string", "POLL_MS"]

CSS = """
body { margin: 0; font-family: system-ui, -apple-system, "Segoe UI", sans-serif; font-size: 13px;
       color: #222; background: #f4f5f7; }
.wrap { display: flex; min-height: 100vh; }
.controls { width: 300px; flex: none; background: white; border-right: 1px solid #ddd;
            padding: 10px 14px; overflow-y: auto; max-height: 100vh; box-sizing: border-box;
            position: sticky; top: 0; }
.controls h1 { font-size: 17px; margin: 4px 0 2px; }
.controls .sub { color: #666; font-size: 11.5px; margin-bottom: 6px; }
.section { margin-top: 10px; border-top: 1px solid #eee; padding-top: 4px; }
.section h2 { font-size: 11.5px; text-transform: uppercase; letter-spacing: .05em; color: #557;
              margin: 4px 0 2px; }
.knob { margin: 5px 0 6px; }
.knob label { display: block; font-weight: 600; font-size: 12px; margin-bottom: 2px; }
.knob input[type=number] { width: 96px; padding: 2px 4px; border: 1px solid #bbb;
                           border-radius: 3px; font-size: 12.5px; }
.knob .sl { margin: 2px -6px 0; }
.msg { color: #b00020; font-size: 11.5px; line-height: 1.25; }
.msg:empty { display: none; }
.main { flex: 1; padding: 8px 12px; min-width: 0; }
.statusbar { display: flex; gap: 6px; align-items: center; }
.status { flex: 1; font-size: 12px; color: #333; padding: 4px 6px; background: #e9f2e9;
          border-radius: 3px; }
.status.bad { background: #fde8ea; color: #b00020; }
.status.busy { background: #fff4d6; color: #6b4e00; }
.status[data-dash-is-loading="true"]::after { content: " · computing…"; color: #6b4e00; }
.statusbar button { font-size: 12px; padding: 3px 10px; border: 1px solid #b08800;
                    background: #fff8e1; border-radius: 3px; cursor: pointer; }
.knob input.text { width: 100%; box-sizing: border-box; padding: 2px 4px; border: 1px solid #bbb;
                   border-radius: 3px; font-size: 12.5px; }
.timebar { background: white; border: 1px solid #ddd; border-radius: 4px; padding: 6px 10px 0;
           margin: 6px 0; position: sticky; top: 0; z-index: 5; }
.timebar .cursor { font-size: 12px; color: #333; margin-bottom: 2px; }
.grid { display: grid; grid-template-columns: minmax(0, 1.25fr) minmax(0, 1fr); gap: 8px; }
.card { background: white; border: 1px solid #ddd; border-radius: 4px; padding: 2px; min-width: 0; }
.metrics { padding: 6px 8px; overflow: auto; max-height: 470px; }
.metrics table { border-collapse: collapse; width: 100%; font-size: 12px; }
.metrics th, .metrics td { padding: 2px 6px; border-bottom: 1px solid #f0f0f0; text-align: right; }
.metrics th:first-child, .metrics td:first-child { text-align: left; }
.metrics td.name { font-family: ui-monospace, monospace; font-size: 11.5px; cursor: help; }
.export { display: flex; flex-wrap: wrap; gap: 6px; align-items: center; margin-top: 4px; }
.export button { font-size: 12px; padding: 3px 8px; border: 1px solid #88a; background: #f6f6ff;
                 border-radius: 3px; cursor: pointer; }
.view { font-size: 12px; padding: 3px 8px 0; }
.view label { margin-right: 12px; cursor: pointer; }
.compare-box { background: #f8f8fb; border-radius: 4px; padding: 2px 6px 4px; }
"""

#: the page's HTML shell: Dash's, with :data:`CSS` inlined (no asset files to ship)
index_string = """<!DOCTYPE html>
<html>
  <head>
    {%metas%}
    <title>encircle explore</title>
    {%favicon%}
    {%css%}
    <style>""" + CSS + """</style>
  </head>
  <body>
    {%app_entry%}
    <footer>{%config%}{%scripts%}{%renderer%}</footer>
  </body>
</html>"""


def fmt(v) -> str:
    """A metric as shown: 6 significant digits; NaN as 'never' (a time) or '—'."""
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "—"
    return f"{v:.6g}"


def _slider_kwargs():
    from dash import dcc

    # dash >= 4 draws its own input box beside a slider; the page has its own number field
    return {"allow_direct_input": False} if "allow_direct_input" in dcc.Slider()._prop_names else {}


def _knob(k: S.Knob, value, has_file: bool = False):
    from dash import dcc, html

    kid = {"type": "knob", "knob": k.id}
    label = html.Label(k.label, title=k.help or k.key)
    if k.kind == "choice":
        # what validation accepts (settings.check_choices), nothing more, nothing less
        opts = [{"label": lab, "value": v} for v, lab in S.knob_choices(k, value, has_file)]
        ctrl = dcc.Dropdown(id=kid, options=opts, value=value, clearable=False, searchable=False)
    elif k.kind == "text":
        ctrl = dcc.Input(id=kid, type="text", value=value, debounce=True,
                         placeholder=k.placeholder, className="text")
    else:
        field = dcc.Input(id=kid, type="number", value=value, debounce=True, step="any",
                          inputMode="decimal", placeholder=k.placeholder)
        if k.kind == "slider":
            lo, hi = k.lo, k.hi
            sv = value if isinstance(value, (int, float)) and lo <= value <= hi else None
            slider = dcc.Slider(id={"type": "slider", "knob": k.id}, min=lo, max=hi, step=k.step,
                                value=sv, marks={float(m): f"{m:g}" for m in k.marks},
                                updatemode="mouseup", **_slider_kwargs())
            ctrl = html.Div([field, html.Div(slider, className="sl")])
        else:
            ctrl = field
    return html.Div([label, ctrl, html.Div(id={"type": "msg", "knob": k.id}, className="msg")],
                    className="knob", id=f"knob-{k.id}")


_SECTIONS = (("controller", "Controller (eqn:controllerCJ)"), ("graph", "Communication graph"),
             ("scenario", "Scenario"), ("formation", "Formation"),
             ("airframe", "Airframe (fixed-wing limits)"),
             ("observer", "Speed observer and measurement noise"),
             ("feedback", "Real conditions: measured feedback"),
             ("comm", "Real conditions: messages"), ("wind", "Real conditions: wind"),
             ("faults", "Real conditions: faults"),
             ("safety", "Safety filter (collision avoidance)"), ("integrator", "Integrator"))
#: a line under a section's heading
_SECTION_NOTES = {
    "formation": "a standoff orbit: the slots rotate about the target (auto: the least rate "
                 "within the airspeed bounds); the trajectories can be drawn in the target's "
                 "frame, where the slots stand still",
    "airframe": "empty: no limit; the roll-rate limit acts per control sample, so it needs "
                "the control sample period",
    "feedback": "measured: the law and the messages use the noisy positions and headings and "
                "a measured target (its noise, sample period and age)",
    "comm": "each UAV broadcasts every period; period 0 is the ideal (current states known)",
    "faults": "UAV@TIME KIND, KIND one of drop, silent, stuck",
    "safety": "cbf: the least change of the law's input that keeps every pair apart; "
              "potential: a repulsive term; none: the paper's law",
}


def layout(values: dict, has_file: bool = False, file_name: str = "", budget: float = 1.0):
    """The page's component tree with the knobs at ``values`` (``budget``: the seconds a
    change runs at once, :data:`encircle.explore.cost.BUDGET`)."""
    from dash import dcc, html

    knobs = S.KNOBS + S.REAL_CONDITIONS_KNOBS
    sections = []
    for sec, title in _SECTIONS + tuple((k.section, k.section) for k in knobs):
        items = [_knob(k, values.get(k.id), has_file) for k in knobs if k.section == sec]
        if items and not any(s.id == f"sec-{sec}" for s in sections):
            note = [html.Div(_SECTION_NOTES[sec], className="sub")] if sec in _SECTION_NOTES else []
            sections.append(html.Div([html.H2(title)] + note + items, className="section",
                                     id=f"sec-{sec}"))
    runs = html.Div([
        html.H2("Runs"),
        dcc.Checklist(id="background", options=[{"label": " long runs in the background",
                                                 "value": "on"}], value=[]),
        html.Div(f"a change runs at once what is estimated at {budget:g} s or less; a longer "
                 "run is refused beside the control its cost comes from, or, ticked, runs in "
                 "the background (cancel beside the status)", className="sub"),
    ], className="section", id="sec-runs")
    compare = html.Div([
        html.H2("Compare"),
        dcc.Checklist(id="compare", options=[{"label": " overlay setting B (dashed)",
                                              "value": "on"}], value=[]),
        html.Div("B = A with these controller settings:", className="sub"),
        html.Div([_knob(k, values.get(k.id)) for k in S.COMPARE_KNOBS], className="compare-box"),
    ], className="section")
    export = html.Div([
        html.H2("Export"),
        html.Div([
            dcc.RadioItems(id="export-which", options=[{"label": " A", "value": "A"},
                                                       {"label": " B", "value": "B"}],
                           value="A", inline=True),
            html.Button("scenario .toml", id="export-toml", title="a file encircle run accepts"),
            html.Button("figure .png", id="export-png", title="the run's four-panel figure"),
            html.Button("run .nc", id="export-nc", title="the run as NetCDF (Result.save)"),
        ], className="export"),
        *[html.Div(id=f"export-msg-{k}", className="msg") for k in ("toml", "png", "nc")],
        *[dcc.Download(id=f"download-{k}") for k in ("toml", "png", "nc")],
        html.Div("each plot's camera icon saves that view as PNG too", className="sub"),
    ], className="section")
    general = html.Div(id={"type": "msg", "knob": "_"}, className="msg")
    controls = html.Div([
        html.H1("encircle explore"),
        html.Div(f"scenario file: {file_name}" if file_name else
                 "the paper's scenario (set A), 60 s", className="sub"),
        general, *sections, runs, compare, export,
    ], className="controls")
    graph_cfg = {"displaylogo": False, "toImageButtonOptions": {"scale": 2},
                 "modeBarButtonsToRemove": list(MODEBAR_REMOVE)}

    def card(key, height, above=()):
        return html.Div([*above, dcc.Graph(id=f"fig-{key}", config=graph_cfg,
                                           style={"height": f"{height}px"})], className="card")

    # the trajectories' frame (figures.VIEWS): a way to look at the runs, not a scenario key
    view = html.Div([html.Span("trajectories in: "), dcc.RadioItems(
        id="view", options=[{"label": f" {lab}", "value": v} for v, lab in VIEWS.items()],
        value="world", inline=True, style={"display": "inline-block"})], className="view",
        title="world: the plane as flown; target's frame: relative to the target, turning "
              "with a rotating formation's slots (formation.orbit_rate), where the slots "
              "stand still")

    t_end = values.get("t_end") if isinstance(values.get("t_end"), (int, float)) else 60.0
    main = html.Div([
        html.Div([
            html.Div("starting…", id="status", className="status"),
            html.Button("cancel", id="cancel", style={"display": "none"},
                        title="stop the run computing now (its worker process is killed)"),
            html.Span(id="cancel-note", className="sub"),
            dcc.Interval(id="poll", interval=POLL_MS, disabled=True),
        ], className="statusbar"),
        html.Div([
            html.Div("t = 0 s", id="cursor", className="cursor"),
            dcc.Slider(id="time", min=0, max=t_end, step=0.1, value=min(15.0, t_end),
                       updatemode="drag", marks=None, **_slider_kwargs()),
        ], className="timebar"),
        html.Div([
            card("traj", 450, above=(view,)),
            html.Div(html.Div(id="metrics"), className="card metrics"),
            card("inputs", 340), card("speeds", 340),
            card("errors", 300), card("lambda2", 300),
        ], className="grid"),
        dcc.Store(id="figs"), dcc.Store(id="scrub"),
    ], className="main")
    return html.Div([controls, main], className="wrap")


def _el(tag: str, children, **props) -> dict:
    """An html component as the JSON Dash sends (``html.Td(...)`` objects validate every
    property in Python, which costs more than the table is worth on every slider move)."""
    return {"type": tag, "namespace": "dash_html_components",
            "props": {"children": children, **props}}


def metrics_table(rows, compare: bool) -> dict:
    """The metrics as an HTML table (hover a name for its meaning), as component JSON."""
    runs = ["A", "B"] if compare else ["A"]
    head = _el("Tr", [_el("Th", "metric")] + [_el("Th", r) for r in runs]
               + ([_el("Th", "B − A")] if compare else []))
    body = []
    for row in rows:
        cells = [_el("Td", row["name"], className="name", title=METRIC_DOCS.get(row["name"], ""))]
        for r, v in zip(runs, row["values"]):
            cells.append(_el("Td", fmt(v), **{"data-metric": row["name"], "data-run": r,
                                              "data-value": repr(v)}))
        if compare:
            a, b = row["values"][:2]
            cells.append(_el("Td", fmt(b - a)))
        body.append(_el("Tr", cells))
    return _el("Table", [_el("Thead", head), _el("Tbody", body)])
