"""The page's controls as data: knobs -> a scenario table -> a validated run.

Every control of the page is a :class:`Knob` that names the scenario-file key it sets
(``controller.tau``, ``graph.R``, ...). The page's values become a scenario table, the same
dict a scenario file parses to, which goes through
:func:`encircle.config.scenario_from_dict`; so the page can run nothing a file could not
express, its error messages are the file's (the CLI's), and "export" writes that very
table. Data flow::

    knob values (dict id -> value) --scenario_dict--> scenario table
        --scenario_from_dict--> RunSpec --simulate--> Result

A few controls are not a single key: ``initial`` (paper set A or B, random states, or the
file's), ``target`` (a motion preset or the file's) and ``tolerance`` (rtol and atol).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field

from ..config import ConfigError, resolve_scenario_dict, scenario_from_dict
from ..laws import NEIGHBOUR_MODES
from ..laws import FractionalPower as Controller
from ..dynamics import UAVModel
from ..graph import Graph
from ..paper import INITIAL_SETS
from ..sensing import MeasurementNoise

__all__ = [
    "Knob", "KNOBS", "COMPARE_KNOBS", "REAL_CONDITIONS_KNOBS", "PAPER_BASE", "TARGET_PRESETS",
    "RANDOM_TEMPLATE", "all_knobs", "knob_defaults", "scenario_dict", "compare_dict", "validate",
    "PAGE_FILE", "Checked", "base_from_file",
]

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
    kind : {"slider", "number", "choice"}
        ``slider``: a slider plus a number field (the field accepts anything, so bad values
        reach the same validation as a file); ``number``: a number field; ``choice``: a
        drop-down of ``options``.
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
)

# ---------------------------------------------------------------------------------------
# REAL-CONDITIONS KNOBS: latency, packet loss, speed source (measured / observer estimate).
# To be filled in by the real-conditions work: append a Knob per parameter, with the
# scenario key the engine reads (e.g. Knob("latency", "latency (s)", "comms.latency",
# "number", section="real conditions")), and its default to PAPER_BASE. The page lists the
# knobs under their section, validation and export pick them up, and nothing else here
# needs to change (a key that scenario_from_dict does not know is reported on the control).
REAL_CONDITIONS_KNOBS: tuple[Knob, ...] = ()
# ---------------------------------------------------------------------------------------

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
}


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
    ``"file"``) and a key the file omits takes the API's default, as :func:`encircle.config.
    scenario_from_dict` would.
    """
    vals = {}
    for k in KNOBS + REAL_CONDITIONS_KNOBS:
        if k.key == "observer":
            vals[k.id] = _observer_kind(base.get("observer", "none"))
        elif "." in k.key or k.key == "t_end":
            vals[k.id] = _get(base, k.key, _API_DEFAULTS.get(k.key))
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
    :func:`encircle.config.resolve_scenario_dict`) or :data:`PAPER_BASE`.
    """
    d = copy.deepcopy(base)
    d.pop("sample", None)
    for k in KNOBS + REAL_CONDITIONS_KNOBS:
        if k.id not in values or k.key in ("initial", "target", "tolerance") \
                or k.key.startswith("initial."):
            continue
        _set(d, k.key, _value(k, values[k.id]))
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


@dataclass
class Checked:
    """The outcome of :func:`validate`: the run spec, or messages by knob id."""

    data: dict
    spec: object | None = None
    errors: dict = field(default_factory=dict)


def validate(data: dict, knobs=None) -> Checked:
    """Check a scenario table as ``encircle run`` would: a :class:`Checked` holding the
    :class:`~encircle.config.RunSpec`, or the one-line message (``ConfigError.message``, the
    CLI's line without its file name) under the id of the knob that sets the bad key
    (``"_"`` when no knob does); ``knobs`` default: setting A's and the real-conditions
    knobs."""
    knobs = KNOBS + REAL_CONDITIONS_KNOBS if knobs is None else knobs
    try:
        spec = scenario_from_dict(data, file=PAGE_FILE)
    except ConfigError as e:
        kid = _knob_for_key(e.key, knobs) or "_"
        return Checked(data, None, {kid: e.message})
    return Checked(data, spec, {})


def base_from_file(path) -> dict:
    """A scenario file's table with its recorded-track file inlined (so that the exported
    file does not depend on where it is saved)."""
    from pathlib import Path

    from ..config import is_sweep_data, read_toml

    data = read_toml(path)
    if is_sweep_data(data):
        raise ConfigError(path, "is a sweep file (it has a [sweep], [grid] or [random] table): "
                          "encircle explore takes a scenario file")
    data = resolve_scenario_dict(data, path, Path(path).parent)
    scenario_from_dict(data, file=path, base_dir=Path(path).parent)  # fail early, as run would
    data.setdefault("name", Path(path).stem)
    return data
