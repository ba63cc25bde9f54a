"""The page's controls as data: knobs -> a scenario table -> a validated run.

Every control of the page is a :class:`Knob` that names the scenario-file key it sets
(``controller.tau``, ``graph.R``, ...). The page's values become a scenario table, the same
dict a scenario file parses to, which goes through
:func:`encircle.io.scenario_file.scenario_from_dict`; so the page can run nothing a file
could not express, its error messages are the file's (the CLI's), and "export" writes that
very table. Data flow::

    knob values (dict id -> value) --scenario_dict--> scenario table
        --scenario_from_dict--> RunSpec --simulate--> Result

A few controls are not a single key: ``initial`` (paper set A or B, random states, or the
file's), ``target`` (a motion preset or the file's), ``tolerance`` (rtol and atol), the wind's
two components (one knob each, the list ``wind.velocity``) and ``faults`` (a text
``UAV@TIME KIND; ...`` for the ``[[faults]]`` tables, :func:`parse_faults`).

The real-conditions knobs (:data:`REAL_CONDITIONS_KNOBS`: the speed source and the GPS
speed's noise, the observer's output frame, measured feedback and the target's measurement,
the messages' period, latency, jitter, loss, hold mode and seed, the wind and its gusts, the
faults and the reslot policy, the safety filter and the distance it keeps, and for fixed-wing
fleets the standoff orbit's rate and the airframe's limits) take their units, documentation,
bounds and choices from the model's declarations (:func:`declared`, i.e. :func:`encircle.model.parameters.params_of` of the
section's classes, the rows of :func:`encircle.model.registry.parameter_table`). A key the
base table does not hold is written only when its knob leaves the API's default, so an
ideal run's table and exported file look as before. An empty field of a limit whose
default is none (``uav.max_bank``) or of an optional key (``controller.sample_period``)
stands for that default (:data:`BLANK_DEFAULTS`): no number field holds ``inf``. The orbit's
rate is a text (a number or ``auto``, :func:`parse_orbit_rate`), the observer's frame
applies to an observer only.

A choice control takes only what its drop-down offers (:func:`knob_choices`): anything else
(an unknown choice, an empty one, a number where a name belongs) is reported on the control
by :func:`check_choices`, never replaced by a default.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import re
from dataclasses import dataclass, field

from encircle.errors import ValidationError
from encircle.io.checking import ConfigError, Context, show_file_value
from encircle.io.frames import read_wind_table
from encircle.io.scenario_file import resolve_scenario_dict, scenario_from_dict
from encircle.model.laws import NEIGHBOUR_MODES
from encircle.model.laws import FractionalPower as Controller
from encircle.model.dynamics import UAVModel
from encircle.model.faults import FAULT_KINDS, RESLOT
from encircle.model.formation import Formation
from encircle.model.graph import Graph
from encircle.model.parameters import Param, params_of
from encircle.model.registry import sections
from encircle.model.sensing import MeasurementNoise
from encircle.paper.scenarios import INITIAL_SETS

__all__ = [
    "Knob", "KNOBS", "COMPARE_KNOBS", "REAL_CONDITIONS_KNOBS", "PAPER_BASE", "TARGET_PRESETS",
    "RANDOM_TEMPLATE", "all_knobs", "knob_defaults", "scenario_dict", "compare_dict", "validate",
    "PAGE_FILE", "Checked", "base_from_file", "knob_choices", "check_choices", "FILE_CHOICE",
    "declared", "FAULTS_HELP", "LIST_PARTS", "parse_faults", "format_faults",
    "BLANK_DEFAULTS", "ORBIT_HELP", "parse_orbit_rate", "format_orbit_rate", "knob_of_key",
    "check_numbers", "check_texts",
]

#: the choice of ``initial`` and ``target`` that keeps the scenario file's own
FILE_CHOICE = "file"

#: the "file name" the page's messages would carry (the page shows them without it)
PAGE_FILE = "<page>"


@dataclass(frozen=True)
class Knob:
    """One control of the page.

    Parameters
    ----------
    id : str
        Component id (unique on the page).
    label : str
        What the page shows, with units.
    key : str
        The scenario-file key it sets (dotted), or a special name (``initial``, ``target``,
        ``tolerance``) handled by :func:`scenario_dict`.
    kind : {"slider", "number", "choice", "text"}
        ``slider``: a slider plus a number field (the field accepts anything, so bad values
        reach the same validation as a file); ``number``: a number field; ``choice``: a
        drop-down of ``options``; ``text``: a text field (the fault list).
    lo, hi, step : float
        Slider range and step (not a validation range: that is the API's).
    options : tuple of (value, label)
    section : str
        Heading the knob is listed under.
    integer : bool
        The value is an integer (seed, n).
    marks : tuple of float
        Slider marks.
    help : str
        Tooltip of the label (default: the key).
    placeholder : str
        What an empty text field shows (a text knob's form).
    """

    id: str
    label: str
    key: str
    kind: str = "number"
    lo: float | None = None
    hi: float | None = None
    step: float | None = None
    options: tuple = ()
    section: str = "controller"
    integer: bool = False
    marks: tuple = ()
    help: str = ""
    placeholder: str = ""


_TAU_MARKS = (-0.4, -0.2, 0.0, 0.2, 0.4)

#: the controls of setting A, in page order
KNOBS: tuple[Knob, ...] = (
    Knob("tau", "τ (power, > −0.5)", "controller.tau", "slider", -0.45, 0.5, 0.01,
         marks=_TAU_MARKS, help="eqn:controllerCJ: α₁ = 2τ+1, α₂ = (2τ+1)/(τ+1)"),
    Knob("k1", "k₁ (position gain)", "controller.k1", "slider", 0.1, 5.0, 0.1, marks=(1, 2, 3, 4, 5)),
    Knob("k2", "k₂ (velocity gain)", "controller.k2", "slider", 0.1, 5.0, 0.1, marks=(1, 2, 3, 4, 5)),
    Knob("neighbour_accel", "neighbour accelerations", "controller.neighbour_accel", "choice",
         options=tuple((m, m) for m in NEIGHBOUR_MODES), help="reading decision 3"),
    Knob("R", "R (range, m)", "graph.R", "slider", 50.0, 600.0, 10.0, section="graph",
         marks=(100, 300, 500), help="eqn:adj"),
    Knob("sigma", "σ (link decay)", "graph.sigma", "slider", 0.0, 30.0, 0.5, section="graph",
         marks=(0, 10, 20, 30), help="eqn:adj"),
    Knob("initial", "initial states", "initial", "choice", section="scenario",
         options=(("A", "paper set A"), ("B", "paper set B"), ("random", "random (seed, n)"))),
    Knob("seed", "seed (random)", "initial.seed", "number", section="scenario", integer=True),
    Knob("n", "n UAVs (random)", "initial.n", "number", section="scenario", integer=True),
    Knob("target", "target motion", "target", "choice", section="scenario",
         options=(("paper-cartesian", "paper (cartesian)"), ("paper-unicycle", "paper (unicycle)"),
                  ("constant", "constant velocity 10 m/s"), ("circle", "circle r = 200 m, 10 m/s"))),
    Knob("t_end", "horizon (s)", "t_end", "number", section="scenario"),
    Knob("observer", "speed observer", "observer", "choice", section="observer",
         options=(("none", "none"), ("linear", "linear"), ("fractional", "fractional"))),
    Knob("position_std", "position noise std (m)", "noise.position_std", "number",
         section="observer"),
    Knob("heading_std", "heading noise std (rad)", "noise.heading_std", "number",
         section="observer"),
    Knob("tolerance", "integrator rtol = atol", "tolerance", "choice", section="integrator",
         options=(("default", "engine default"), (1e-5, "1e-5"), (1e-6, "1e-6 (interactive)"),
                  (1e-7, "1e-7"), (1e-8, "1e-8"), (1e-9, "1e-9"))),
    Knob("lambda2_every", "λ₂ at every k-th sample (n > 56)", "integrator.lambda2_every",
         "number", section="integrator", integer=True,
         help="integrator.lambda2_every: a swarm of more than 56 UAVs computes λ₂ after the "
              "run, by a sparse eigensolver at every k-th output sample (held in between); "
              "smaller swarms at every sample"),
)

#: keys a knob writes only when it leaves the API's default or the base table holds them (an
#: ideal run's table stays as it was): key -> the default
_OPTIONAL_KEYS = {"integrator.lambda2_every": 1}

def declared(key: str) -> Param:
    """The model's declaration of the scenario-file key ``key`` (``comm.latency``, ``wind.velocity``,
    ``controller.speed_source``): the :class:`~encircle.model.parameters.Param` of the first
    component class of its section that declares it (:func:`encircle.model.registry.sections`)."""
    section, _, name = key.partition(".")
    for cls in sections().get(section, ()):
        for n, p in params_of(cls):
            if n == name:
                return p
    raise KeyError(f"no component of section {section!r} declares {name!r}")


def _declared_default(key: str):
    """The API's default of ``key`` (its field's default in the first class declaring it)."""
    section, _, name = key.partition(".")
    for cls in sections().get(section, ()):
        for f in dataclasses.fields(cls):
            if f.name == name and "param" in f.metadata:
                return f.default
    raise KeyError(key)


def _conditions_knob(kid: str, key: str, label: str, kind: str = "number", section: str = "comm",
                     view: tuple | None = None, component: int | None = None,
                     placeholder: str = "") -> Knob:
    """A real-conditions knob built from the model's declaration of ``key``: its unit in the
    label, its documentation and allowed values in the tooltip, a choice's options, an
    integer's kind, and a slider's range within the declared bounds (``view``: the part of
    that range a slider spans, clipped to it); ``placeholder``: what its empty field shows."""
    p = declared(key)
    if component is not None:  # one number of a list parameter (wind.velocity's w_x)
        p = dataclasses.replace(p, length=None)
    unit = f" ({p.unit})" if p.unit else ""
    shown = f"{key}[{component}]" if component is not None else key
    lo = hi = step = None
    if kind == "slider":
        lo, hi, step = view
        lower = p.ge if p.ge is not None else p.gt
        upper = p.le if p.le is not None else p.lt
        lo = lo if lower is None else max(lo, lower)
        hi = hi if upper is None else min(hi, upper)
    # an empty field stands for a default no number field can hold (inf, omitted): the
    # tooltip says so, and the empty field shows it (``placeholder``, else the meaning)
    meaning = _blank_meaning(key) if component is None else ""
    blank = {"inf": "; empty: inf (no limit)", "omitted": "; empty: omitted"}.get(meaning, "")
    return Knob(kid, label + unit, shown, kind, lo, hi, step,
                options=tuple((c, c) for c in p.choices), section=section,
                integer=p.kind == "int",
                marks=(lo, (lo + hi) / 2, hi) if kind == "slider" else (),
                help=f"{shown}: {p.doc}; allowed: {p.allowed()}{blank}",
                placeholder=placeholder or {"inf": "no limit", "omitted": "omitted"}.get(meaning, ""))


def _blank_meaning(key: str) -> str:
    """What an empty number field of ``key`` stands for: ``"inf"`` (a limit whose default is
    none), ``"omitted"`` (an optional key whose default is its absence), or ``""`` (nothing:
    an empty field is reported, as a file's empty value would be)."""
    p = declared(key)
    if p.kind != "real" or p.length is not None:
        return ""
    default = _declared_default(key)
    if p.inf_ok and default == math.inf:
        return "inf"
    if p.optional and default is None:
        return "omitted"
    return ""


#: the text knob of the fault list: ``UAV@TIME KIND`` entries separated by ``;``
FAULTS_HELP = ("faults: UAV@TIME KIND entries separated by ';', e.g. '3@40 drop; 1@20 stuck' "
               "(UAV 1-based, TIME in s, KIND " + " | ".join(FAULT_KINDS) + ", default drop); "
               "empty: no fault")

#: the orbit knob's tooltip: ``formation.orbit_rate`` is no component's declared parameter
#: (:func:`encircle.model.formation.check_orbit_rate` validates it)
ORBIT_HELP = ("formation.orbit_rate: the slots rotate about the target at this rate, rad/s, "
              "counter-clockwise positive (P_i(t) = Rot(rate t) P_i(0)); 0 or empty: the "
              "paper's fixed slots; auto: the least rate that keeps every slot's speed within "
              "[uav.v_min, uav.v_max] for the target's motion")

#: the real-conditions controls: output feedback, messages, wind, faults; each key's
#: bounds, units, choices and documentation come from the model's declarations
#: (:func:`declared`, :data:`encircle.model.faults.FAULT_KINDS` and ``RESLOT``)
REAL_CONDITIONS_KNOBS: tuple[Knob, ...] = (
    _conditions_knob("speed_source", "controller.speed_source",
                     "controller's speed (observer in the loop, GPS)", "choice",
                     section="observer"),
    _conditions_knob("speed_std", "noise.speed_std", "GPS speed noise std", section="observer"),
    _conditions_knob("observer_frame", "observer.frame", "observer's output frame", "choice",
                     section="observer"),
    _conditions_knob("feedback", "noise.feedback", "what the law uses", "choice",
                     section="feedback"),
    _conditions_knob("target_position_std", "noise.target_position_std",
                     "target position noise std", section="feedback"),
    _conditions_knob("target_velocity_std", "noise.target_velocity_std",
                     "target velocity noise std", section="feedback"),
    _conditions_knob("target_period", "noise.target_period",
                     "target measurement period", section="feedback", placeholder="continuous"),
    _conditions_knob("target_latency", "noise.target_latency", "target measurement age",
                     section="feedback"),
    _conditions_knob("comm_period", "comm.period", "broadcast period"),
    _conditions_knob("latency", "comm.latency", "latency"),
    _conditions_knob("jitter", "comm.jitter", "jitter"),
    _conditions_knob("loss", "comm.loss", "loss (probability)", "slider", view=(0.0, 1.0, 0.01)),
    _conditions_knob("hold", "comm.hold", "between messages", "choice"),
    _conditions_knob("comm_seed", "comm.seed", "seed of loss and jitter"),
    _conditions_knob("wind_x", "wind.velocity", "wind, x component", section="wind", component=0),
    _conditions_knob("wind_y", "wind.velocity", "wind, y component", section="wind", component=1),
    _conditions_knob("gust_std", "wind.gust_std", "gusts: std", section="wind"),
    _conditions_knob("gust_tau", "wind.gust_tau", "gusts: correlation time", section="wind"),
    _conditions_knob("wind_seed", "wind.seed", "seed of the gusts", section="wind"),
    Knob("faults", "faults (UAV@TIME KIND; …)", "faults", "text", section="faults",
         help=FAULTS_HELP, placeholder="e.g. 3@40 drop; 1@20 stuck"),
    Knob("reslot", "after a drop", "formation.reslot", "choice", section="faults",
         options=tuple((r, r) for r in RESLOT),
         help="formation.reslot: none keeps every slot; redistribute closes the formation up"),
    _conditions_knob("safety_filter", "safety.filter", "collision avoidance", "choice",
                     section="safety"),
    _conditions_knob("safety_radius", "uav.safety_radius", "distance kept", section="safety"),
    Knob("orbit_rate", "orbit rate (rad/s, or auto)", "formation.orbit_rate", "text",
         section="formation", help=ORBIT_HELP, placeholder="0 (fixed slots), 0.13 or auto"),
    _conditions_knob("v_min", "uav.v_min", "lowest airspeed", section="airframe"),
    _conditions_knob("v_max", "uav.v_max", "highest airspeed", section="airframe"),
    _conditions_knob("max_accel", "uav.max_accel", "thrust limit |v′|",
                     section="airframe"),
    _conditions_knob("max_turn_rate", "uav.max_turn_rate", "turn-rate limit",
                     section="airframe"),
    dataclasses.replace(
        _conditions_knob("max_bank", "uav.max_bank", "bank-angle limit", section="airframe"),
        help=_conditions_knob("max_bank", "uav.max_bank", "").help
        + " (0.5236 rad = 30 degrees)"),
    _conditions_knob("max_roll_rate", "uav.max_roll_rate", "roll-rate limit",
                     section="airframe"),
    _conditions_knob("sample_period", "controller.sample_period",
                     "control sample period", section="airframe", placeholder="continuous"),
)

#: the real-conditions knobs that are one number of a list key: knob id -> (key, index)
LIST_PARTS = {k.id: (k.key.partition("[")[0], int(k.key[k.key.index("[") + 1:-1]))
              for k in REAL_CONDITIONS_KNOBS if "[" in k.key}

#: the number knobs whose empty field stands for the API's default, which no number field
#: holds: knob id -> ``"inf"`` (no limit: ``uav.max_bank``, ...) or ``"omitted"``
#: (``controller.sample_period``, ``noise.target_period``); any other empty field is reported
BLANK_DEFAULTS = {k.id: m for k in REAL_CONDITIONS_KNOBS
                  if k.kind == "number" and k.id not in LIST_PARTS
                  and (m := _blank_meaning(k.key))}

#: the default of ``formation.orbit_rate`` (the formation's field: no component's Param)
_ORBIT_DEFAULT = next(f.default for f in dataclasses.fields(Formation) if f.name == "orbit_rate")

#: the controls of setting B in compare mode: B is A with these controller keys changed
COMPARE_KNOBS: tuple[Knob, ...] = (
    Knob("tau_b", "τ of B", "controller.tau", "slider", -0.45, 0.5, 0.01, marks=_TAU_MARKS,
         section="compare"),
    Knob("k1_b", "k₁ of B", "controller.k1", "number", section="compare"),
    Knob("k2_b", "k₂ of B", "controller.k2", "number", section="compare"),
    Knob("neighbour_accel_b", "neighbour accelerations of B", "controller.neighbour_accel",
         "choice", options=tuple((m, m) for m in NEIGHBOUR_MODES), section="compare"),
)

#: the page's scenario when no file is given: the paper's (set A, tau = -0.1) over 60 s,
#: at the interactive tolerance 1e-6
PAPER_BASE: dict = {
    "name": "explore",
    "t_end": 60.0,
    "initial": INITIAL_SETS["A"].tolist(),
    "formation": {"delta": 100.0},
    "target": {"kind": "paper", "reading": "cartesian"},
    "graph": {"R": 300.0, "sigma": 10.0},
    "controller": {"tau": -0.1, "k1": 1.0, "k2": 1.6, "neighbour_accel": "exact"},
    "uav": {"v_min": 5.0, "v_max": 25.0},
    "observer": "none",
    "noise": {"position_std": 0.0, "heading_std": 0.0},
    "integrator": {"method": "adaptive", "rtol": 1e-6, "atol": 1e-6, "t_sample": 0.1},
}

#: the target presets of the ``target`` knob (the circle starts at the origin, as the paper's)
TARGET_PRESETS: dict = {
    "paper-cartesian": {"kind": "paper", "reading": "cartesian"},
    "paper-unicycle": {"kind": "paper", "reading": "unicycle"},
    "constant": {"kind": "constant_velocity", "velocity": [10.0, 0.0], "start": [0.0, 0.0]},
    "circle": {"kind": "circle", "center": [-200.0, 0.0], "radius": 200.0, "speed": 10.0},
}

#: random initial states: positions within 150 m of the target, speeds and headings uniform
RANDOM_TEMPLATE: dict = {"n": 4, "seed": 0, "relative_to": "target",
                         "x": [-150.0, 150.0], "y": [-150.0, 150.0]}

#: the API's defaults of the single-key knobs (what a file that omits the key gets)
_API_DEFAULTS = {
    "controller.tau": Controller().tau, "controller.k1": Controller().k1,
    "controller.k2": Controller().k2, "controller.neighbour_accel": Controller().neighbour_accel,
    "graph.R": Graph().R, "graph.sigma": Graph().sigma, "t_end": 150.0,
    "noise.position_std": MeasurementNoise().position_std,
    "noise.heading_std": MeasurementNoise().heading_std, "observer": "none",
    "uav.v_min": UAVModel().v_min, "uav.v_max": UAVModel().v_max,
    "integrator.lambda2_every": 1,
}
#: the API's defaults of the real-conditions knobs, by knob id, from the declarations (what
#: a file that omits the key gets: the ideal run)
_CONDITIONS_DEFAULTS = {
    k.id: ("" if k.key == "faults" else "none" if k.key == "formation.reslot"
           else _ORBIT_DEFAULT if k.key == "formation.orbit_rate"
           else _declared_default(LIST_PARTS[k.id][0])[LIST_PARTS[k.id][1]] if k.id in LIST_PARTS
           else _declared_default(k.key))
    for k in REAL_CONDITIONS_KNOBS}


def all_knobs() -> tuple[Knob, ...]:
    """Setting A's knobs, the real-conditions knobs, then B's (page order)."""
    return KNOBS + REAL_CONDITIONS_KNOBS + COMPARE_KNOBS


def _get(d: dict, key: str, default=None):
    for part in key.split("."):
        if not isinstance(d, dict) or part not in d:
            return default
        d = d[part]
    return d


def _set(d: dict, key: str, value) -> None:
    parts = key.split(".")
    for part in parts[:-1]:
        if not isinstance(d.get(part), dict):
            d[part] = {}
        d = d[part]
    d[parts[-1]] = value


def _observer_kind(obs) -> str:
    if isinstance(obs, str):
        return obs
    if isinstance(obs, dict):
        return obs.get("kind") or ("linear" if obs.get("tau_o") == 0 else "fractional")
    return "none"


def knob_defaults(base: dict, has_file: bool = False) -> dict:
    """The knob values that reproduce ``base`` (a scenario table): ``{knob id: value}``.

    With ``has_file``, ``initial`` and ``target`` default to the file's own (choice
    ``"file"``) and a key the file omits takes the API's default, as
    :func:`encircle.io.scenario_file.scenario_from_dict` would.
    """
    vals = {}
    for k in KNOBS:
        if k.key == "observer":
            vals[k.id] = _observer_kind(base.get("observer", "none"))
        elif "." in k.key or k.key == "t_end":
            vals[k.id] = _get(base, k.key, _API_DEFAULTS.get(k.key))
    for k in REAL_CONDITIONS_KNOBS:
        if k.id in LIST_PARTS:
            key, i = LIST_PARTS[k.id]
            given = _get(base, key)
            vals[k.id] = given[i] if isinstance(given, list) and len(given) > i \
                else _CONDITIONS_DEFAULTS[k.id]
        elif k.key == "faults":
            vals[k.id] = format_faults(base.get("faults", []))
        elif k.key == "formation.orbit_rate":
            vals[k.id] = format_orbit_rate(_get(base, k.key, _ORBIT_DEFAULT))
        else:
            v = _get(base, k.key, _CONDITIONS_DEFAULTS[k.id])
            if isinstance(v, list) and k.key.startswith("uav."):
                vals[k.id] = None  # per UAV (a mixed fleet): empty keeps the file's list
                continue
            # inf (no limit) and an omitted key show as an empty field (BLANK_DEFAULTS)
            blank = k.id in BLANK_DEFAULTS and (v is None or (isinstance(v, float) and v == math.inf))
            vals[k.id] = None if blank else v
    init = base.get("initial")
    rnd = init if isinstance(init, dict) else RANDOM_TEMPLATE
    vals["seed"], vals["n"] = rnd.get("seed", 0), rnd.get("n", 4)
    if isinstance(init, dict):
        vals["initial"] = "random"
    elif has_file:
        vals["initial"] = "file"
    else:
        vals["initial"] = next((s for s, a in INITIAL_SETS.items() if a.tolist() == init), "A")
    if has_file:
        vals["target"] = "file"
    else:
        vals["target"] = next((p for p, t in TARGET_PRESETS.items() if t == base.get("target")),
                              "paper-cartesian")
    integ = base.get("integrator", {})
    rt = integ.get("rtol")
    vals["tolerance"] = rt if rt is not None and rt == integ.get("atol") else "default"
    for kb, ka in zip(COMPARE_KNOBS, ("tau", "k1", "k2", "neighbour_accel")):
        vals[kb.id] = vals[ka]
    vals["tau_b"] = 0.2 if vals["tau"] != 0.2 else -0.2
    return vals


def _same_choice(v, option) -> bool:
    """``v`` is ``option`` (a number is not a boolean; a table or a list is no option)."""
    if isinstance(v, bool) != isinstance(option, bool) or isinstance(v, (dict, list)):
        return False
    try:
        return bool(v == option)
    except Exception:  # noqa: BLE001 - an odd value from a request is simply not an option
        return False


def knob_choices(knob: Knob, start=None, has_file: bool = False) -> tuple:
    """The ``(value, label)`` options the drop-down of choice ``knob`` offers.

    Its :attr:`Knob.options`, then ``"file"`` (:data:`FILE_CHOICE`) for ``initial`` and
    ``target`` when the page explores a file, then ``start`` (the knob's starting value,
    e.g. a file's ``rtol = atol = 1e-10``) when it is not one of those already: the page
    starts on what the file says, and offers it again.
    """
    opts = tuple(knob.options)
    if has_file and knob.key in ("initial", "target"):
        opts = ((FILE_CHOICE, "from the file"),) + opts
    if start is not None and start != "" and not any(_same_choice(start, v) for v, _ in opts):
        shown = f"{start:g}" if isinstance(start, float) else str(start)
        opts += ((start, f"{shown} (the file's)"),)
    return opts


def _choice_problems(values: dict, knobs, base, has_file) -> dict:
    """``{knob id: (name, value, allowed)}`` of the choices in ``values`` not offered."""
    base = PAPER_BASE if base is None else base
    has_file = base is not PAPER_BASE if has_file is None else has_file
    knobs = KNOBS + REAL_CONDITIONS_KNOBS if knobs is None else knobs
    start = knob_defaults(base, has_file=has_file)
    out = {}
    for k in knobs:
        if k.kind != "choice" or k.id not in values:
            continue
        v = values[k.id]
        offered = [o for o, _ in knob_choices(k, start.get(k.id), has_file)]
        if not any(_same_choice(v, o) for o in offered):
            # named by its file key (controller.neighbour_accel), or by the knob's id for
            # the controls that are not one key (initial, target, tolerance)
            name = k.key if "." in k.key or k.key == "observer" else k.id
            out[k.id] = (name, v, "one of " + ", ".join(show_file_value(o) for o in offered))
    return out


def check_choices(values: dict, knobs=None, base: dict | None = None,
                  has_file: bool | None = None) -> dict:
    """``{knob id: message}`` for each choice knob of ``knobs`` whose value in ``values``
    is not one its drop-down offers (:func:`knob_choices`), e.g.
    ``initial = 'C' is out of range: must be one of 'A', 'B', 'random'``.

    Parameters
    ----------
    values : dict
        ``{knob id: value}``; a knob missing from it is not checked (the API's partial
        dicts keep the base's setting).
    knobs : sequence of Knob
        Default: setting A's and the real-conditions knobs.
    base : dict
        The scenario table the page explores (default :data:`PAPER_BASE`).
    has_file : bool
        Whether ``"file"`` is a choice (default: ``base`` is not :data:`PAPER_BASE`).
    """
    return {kid: (f"{name} is empty: must be {allowed}" if v is None or v == "" else
                  f"{name} = {show_file_value(v)} is out of range: must be {allowed}")
            for kid, (name, v, allowed) in _choice_problems(values, knobs, base, has_file).items()}


def _value(knob: Knob, v):
    """A page value as the TOML value a file would hold (an empty field stays visible:
    ``''`` is reported as a file's ``tau = ""`` would be)."""
    if v is None:
        return ""
    if knob.integer and isinstance(v, float) and v.is_integer():
        return int(v)
    if not knob.integer and knob.kind != "choice" and isinstance(v, int) and not isinstance(v, bool):
        return float(v)  # the browser sends 1.0 as 1: the same run, the same cache entry
    return v


def scenario_dict(values: dict, base: dict = PAPER_BASE) -> dict:
    """The scenario table of setting A: ``base`` with the knobs' ``values`` applied.

    ``base`` is a scenario file's table (a recorded target's CSV already inlined, see
    :func:`encircle.io.scenario_file.resolve_scenario_dict`) or :data:`PAPER_BASE`.

    Raises
    ------
    encircle.errors.ValidationError
        A choice its knob does not offer for ``initial``, ``target`` or ``tolerance``, the
        controls this function reads itself (:func:`check_choices` says it per knob).
    """
    special = tuple(k for k in KNOBS if k.key in ("initial", "target", "tolerance"))
    for name, v, allowed in _choice_problems(values, special, base, None).values():
        raise ValidationError(name, v, allowed)  # never a silent set A or paper target
    d = copy.deepcopy(base)
    d.pop("sample", None)
    for k in KNOBS:
        if k.id not in values or k.key in ("initial", "target", "tolerance") \
                or k.key.startswith("initial."):
            continue
        v = _value(k, values[k.id])
        if k.key in _OPTIONAL_KEYS and _get(base, k.key, _MISSING) is _MISSING \
                and _is_default(v, _OPTIONAL_KEYS[k.key]):
            continue
        _set(d, k.key, v)
    _apply_conditions(d, values, base)
    old_n = _count(base)
    choice = values.get("initial", "A")
    if choice in INITIAL_SETS:
        d["initial"] = INITIAL_SETS[choice].tolist()
    elif choice == "random":
        init = copy.deepcopy(base["initial"]) if isinstance(base.get("initial"), dict) \
            else copy.deepcopy(RANDOM_TEMPLATE)
        init["seed"] = _value(_knob("seed"), values.get("seed", 0))
        init["n"] = _value(_knob("n"), values.get("n", 4))
        d["initial"] = init
    new_n = _count(d)
    if new_n != old_n:  # per-UAV lists of the file no longer fit: back to the defaults
        form = d.get("formation", {})
        if isinstance(form, dict):
            for key in ("angles", "offsets"):
                form.pop(key, None)
        if isinstance(d.get("observer"), dict):
            d["observer"].pop("initial_speed", None)
    tgt = values.get("target", "file")
    if tgt in TARGET_PRESETS:
        d["target"] = copy.deepcopy(TARGET_PRESETS[tgt])
    obs = values.get("observer")
    if obs is not None and isinstance(base.get("observer"), dict) \
            and _observer_kind(base["observer"]) == obs:
        d["observer"] = copy.deepcopy(base["observer"])  # keep the file's gains
        if new_n != old_n:
            d["observer"].pop("initial_speed", None)
    _apply_frame(d, values, base)
    if base is PAPER_BASE:
        d["name"] = _page_name(d, values)
    tol = values.get("tolerance", "default")
    integ = d.setdefault("integrator", {})
    if integ.get("method", "adaptive") == "adaptive":
        if tol == "default" or tol is None:
            integ.pop("rtol", None)
            integ.pop("atol", None)
        else:
            integ["rtol"] = integ["atol"] = float(tol)
    return d


def _is_default(v, default) -> bool:
    """``v`` is the API's default ``default`` (a boolean is never a number's default: it is
    reported, not dropped)."""
    if isinstance(v, bool) or isinstance(default, bool):
        return False
    if isinstance(v, (int, float)) and isinstance(default, (int, float)):
        return float(v) == float(default)
    return isinstance(v, str) and v == default


_MISSING = object()


def _apply_conditions(d: dict, values: dict, base: dict) -> None:
    """Set the real-conditions keys of ``values`` in the table ``d`` (a copy of ``base``).

    A key ``base`` does not hold is written only when its knob departs from the API's
    default, so that an ideal run's table (and its exported file) holds no ``[comm]``,
    ``[wind]`` or ``[[faults]]`` it does not need.
    """
    lists: dict = {}
    for k in REAL_CONDITIONS_KNOBS:
        if k.id not in values or k.key == "observer.frame":  # the frame: _apply_frame
            continue
        if values[k.id] in (None, "") and isinstance(_get(base, k.key), list) \
                and k.key.startswith("uav."):
            continue  # a mixed fleet's per-UAV limit, kept (a number sets every UAV's)
        if k.id in BLANK_DEFAULTS and (values[k.id] is None or values[k.id] == ""):
            # the API's default: inf written only over a base's own limit, an optional key
            # removed (d is a copy of base: nothing to do when base does not hold it)
            if _get(base, k.key, _MISSING) is not _MISSING:
                if BLANK_DEFAULTS[k.id] == "inf":
                    _set(d, k.key, math.inf)
                else:
                    _get(d, k.key.rpartition(".")[0]).pop(k.key.rpartition(".")[2], None)
            continue
        v = _value(k, values[k.id])
        if k.key == "formation.orbit_rate":
            v = parse_orbit_rate(values[k.id])
        if k.id in LIST_PARTS:
            key, i = LIST_PARTS[k.id]
            lists.setdefault(key, {})[i] = (k, v)
        elif k.key == "faults":
            faults = parse_faults(values[k.id])
            if faults:
                d["faults"] = faults
            else:
                d.pop("faults", None)
        elif _get(base, k.key, _MISSING) is not _MISSING or not _is_default(v, _CONDITIONS_DEFAULTS[k.id]):
            _set(d, k.key, v)
    for key, parts in lists.items():
        given = _get(base, key, _MISSING)
        current = list(given) if isinstance(given, list) else list(_declared_default(key))
        for i, (_, v) in parts.items():
            current[i] = v
        if given is not _MISSING or not all(_is_default(v, _CONDITIONS_DEFAULTS[k.id])
                                            for k, v in parts.values()):
            _set(d, key, current)


#: what the faults knob accepts (its messages say it)
_FAULTS_ALLOWED = ("UAV@TIME KIND entries separated by ';' (KIND: " + ", ".join(FAULT_KINDS)
                   + "; e.g. '3@40 drop; 1@20 stuck'), or empty for none")
_FAULT_ENTRY = re.compile(r"^\s*([^@\s]+)\s*@\s*([^@\s]+)(?:\s+(\S+))?\s*$")


def _number(tok: str):
    """A number as a file would hold it (``3`` an int, ``40.5`` a float), or None."""
    try:
        return int(tok)
    except ValueError:
        try:
            return float(tok)
        except ValueError:
            return None


def parse_faults(text) -> list[dict]:
    """The ``[[faults]]`` tables the faults knob's text stands for (:data:`FAULTS_HELP`).

    Only the text's form is checked here (a :class:`~encircle.errors.ValidationError`
    naming ``faults``); the values are the scenario's to check, so that a UAV out of range
    or an unknown kind gets the file's message (``faults[0].uav = 9 is out of range: must
    be <= n = 4``), numbered in the text's order.
    """
    if text is None:
        return []
    if not isinstance(text, str):
        raise ValidationError("faults", text, "a text of " + _FAULTS_ALLOWED)
    out = []
    for part in re.split(r"[;,\n]", text):
        if not part.strip():
            continue
        m = _FAULT_ENTRY.match(part)
        uav, t = (_number(m.group(1)), _number(m.group(2))) if m else (None, None)
        if uav is None or t is None:
            raise ValidationError("faults", text, _FAULTS_ALLOWED)
        out.append({"uav": uav, "t": float(t), "kind": m.group(3) or "drop"})
    return out


def format_faults(faults) -> str:
    """The faults knob's text of a file's ``[[faults]]`` tables (read back by
    :func:`parse_faults` to the same faults)."""
    def num(x):
        return str(int(x)) if isinstance(x, (int, float)) and float(x).is_integer() else repr(x)

    return "; ".join(f"{num(f.get('uav'))}@{num(f.get('t'))} {f.get('kind', 'drop')}"
                     for f in faults if isinstance(f, dict))


def parse_orbit_rate(text):
    """The ``formation.orbit_rate`` the orbit knob's text stands for: a number (``"0.13"``
    -> 0.13), ``"auto"``, 0 (fixed slots) for an empty field; anything else as given, for
    the scenario's reader to report (``formation.orbit_rate = 'fast' has the wrong type``)."""
    if text is None:
        return _ORBIT_DEFAULT
    if isinstance(text, bool):
        return text
    if isinstance(text, (int, float)):
        return float(text)
    if not isinstance(text, str):
        return text
    s = text.strip()
    if s == "":
        return _ORBIT_DEFAULT
    if s == "auto":
        return s
    try:
        return float(s)
    except ValueError:
        return text


def format_orbit_rate(rate) -> str:
    """The orbit knob's text of a table's ``formation.orbit_rate`` (read back by
    :func:`parse_orbit_rate` to the same value)."""
    if isinstance(rate, (int, float)) and not isinstance(rate, bool):
        return "0" if rate == 0 else repr(float(rate))
    return str(rate)


def _apply_frame(d: dict, values: dict, base: dict) -> None:
    """Set ``observer.frame`` in ``d`` from the frame knob. It applies to an observer only
    (as seed and n to random states: the page disables it without one); a name
    (``"linear"``) becomes the table ``{kind = "linear", frame = ...}``, the same observer
    with that frame. Written only when it leaves ``"paper"`` or ``base`` holds it."""
    if "observer_frame" not in values:
        return
    v = _value(_knob("observer_frame"), values["observer_frame"])
    obs = d.get("observer")
    if obs is None or obs == "none" or not isinstance(obs, (str, dict)):
        return
    if _get(base, "observer.frame", _MISSING) is _MISSING \
            and _is_default(v, _CONDITIONS_DEFAULTS["observer_frame"]):
        return
    if isinstance(obs, str):
        d["observer"] = {"kind": obs}
    d["observer"]["frame"] = v


def check_numbers(values: dict) -> dict:
    """``{knob id: message}`` for each number knob of ``values`` given a list or a table.

    A number field sets one value (for every UAV, where a file may hold a list per UAV,
    which the page keeps while its field is left empty): a list is not its form, although
    the scenario accepts one for the same key."""
    return {k.id: (f"{k.key} = {show_file_value(values[k.id])} has the wrong type: "
                   f"must be one number")
            for k in KNOBS + REAL_CONDITIONS_KNOBS
            if k.kind == "number" and isinstance(values.get(k.id), (list, tuple, dict))}


def check_texts(values: dict) -> dict:
    """``{knob id: message}`` for each text knob of ``values`` whose text is not of its
    form (the faults list, :func:`parse_faults`; the orbit rate's text is the scenario's
    to check)."""
    out = {}
    for k in REAL_CONDITIONS_KNOBS:
        if k.kind == "text" and k.key == "faults" and k.id in values:
            try:
                parse_faults(values[k.id])
            except ValidationError as e:
                out[k.id] = str(e) if isinstance(values[k.id], str) else (
                    f"faults = {show_file_value(values[k.id])} has the wrong type: must be "
                    f"a text of {_FAULTS_ALLOWED}")
    return out


def compare_dict(values: dict, base: dict = PAPER_BASE) -> dict:
    """The scenario table of setting B: A's with the compare knobs' controller keys."""
    d = scenario_dict(values, base)
    for k in COMPARE_KNOBS:
        if k.id in values:
            _set(d, k.key, _value(k, values[k.id]))
    d["name"] = (_page_name(d, values) if base is PAPER_BASE else d.get("name", "explore")) + " (B)"
    return d


def _page_name(d: dict, values: dict) -> str:
    """A name that says what ran (it titles the exported figure)."""
    tau, choice = _get(d, "controller.tau"), values.get("initial", "A")
    what = f"set {choice}" if choice in INITIAL_SETS else \
        f"random n = {values.get('n')}, seed {values.get('seed')}"
    return f"explore: {what}" + (f", tau = {tau:g}" if isinstance(tau, float) else "")


def _count(d: dict):
    init = d.get("initial")
    if isinstance(init, list):
        return len(init)
    if isinstance(init, dict):
        return init.get("n")
    return None


def _knob(kid: str) -> Knob:
    return next(k for k in all_knobs() if k.id == kid)


def _knob_for_key(key: str | None, knobs) -> str | None:
    """The knob that shows a message about ``key`` (the longest matching key wins)."""
    if not key:
        return None
    best, blen = None, -1
    for k in knobs:
        kk = k.key
        if key == kk or key.startswith(kk + ".") or key.startswith(kk + "["):
            if len(kk) > blen:
                best, blen = k.id, len(kk)
    if best is None:  # a message about a table that holds a knob's key (``unknown key comms``)
        best = next((k.id for k in knobs if k.key.startswith(key + ".")), None)
    if best is None:
        head = key.split(".")[0].split("[")[0]
        alias = {"initial": "initial", "target": "target", "observer": "observer",
                 "integrator": "tolerance", "formation": "initial", "noise": "position_std"}
        best = alias.get(head)
    return best


def knob_of_key(key: str | None, knobs=None) -> str | None:
    """The id of the knob that shows a message about the scenario key ``key`` (e.g. a
    :class:`~encircle.errors.ValidationError`'s field, ``formation.orbit_rate``), or None;
    ``knobs`` default: setting A's and the real-conditions knobs."""
    return _knob_for_key(key, KNOBS + REAL_CONDITIONS_KNOBS if knobs is None else knobs)


@dataclass
class Checked:
    """The outcome of :func:`validate`: the run spec, or messages by knob id."""

    data: dict
    spec: object | None = None
    errors: dict = field(default_factory=dict)


def validate(data: dict, knobs=None) -> Checked:
    """Check a scenario table as ``encircle run`` would: a :class:`Checked` holding the
    :class:`~encircle.io.scenario_file.RunSpec`, or the one-line message
    (``ConfigError.message``, the CLI's line without its file name) under the id of the knob
    that sets the bad key (``"_"`` when no knob does); ``knobs`` default: setting A's and the
    real-conditions knobs."""
    knobs = KNOBS + REAL_CONDITIONS_KNOBS if knobs is None else knobs
    try:
        spec = scenario_from_dict(data, file=PAGE_FILE)
    except ConfigError as e:
        kid = _list_part_for_key(e.key, data, knobs) or _knob_for_key(e.key, knobs) or "_"
        return Checked(data, None, {kid: e.message})
    return Checked(data, spec, {})


def _list_part_for_key(key: str | None, data: dict, knobs) -> str | None:
    """The knob of the bad number of a list key set by one knob per number
    (``wind.velocity``: the first number its declaration refuses on its own; the first
    knob when none does, e.g. a list of the wrong length from a file)."""
    ids = [k.id for k in knobs if k.id in LIST_PARTS and LIST_PARTS[k.id][0] == key]
    if not ids:
        return None
    one = dataclasses.replace(declared(key), length=None)
    given = _get(data, key)
    for kid in ids:
        i = LIST_PARTS[kid][1]
        try:
            one.check(key, given[i])
        except (ValidationError, TypeError, IndexError, KeyError):
            return kid
    return ids[0]


def base_from_file(path) -> dict:
    """A scenario file's table with its recorded-track file inlined (so that the exported
    file does not depend on where it is saved)."""
    from pathlib import Path

    from encircle.io.scenario_file import is_sweep_data
    from encircle.io.tomlio import read_toml

    data = read_toml(path)
    if is_sweep_data(data):
        raise ConfigError(path, "is a sweep file (it has a [sweep], [grid] or [random] table): "
                          "encircle explore takes a scenario file")
    data = resolve_scenario_dict(data, path, Path(path).parent)
    scenario_from_dict(data, file=path, base_dir=Path(path).parent)  # fail early, as run would
    if isinstance(data.get("wind"), dict):  # wind.speed, wind.from -> the knobs' wind.velocity
        data["wind"] = read_wind_table(Context(path), data["wind"])
    data.setdefault("name", Path(path).stem)
    return data
