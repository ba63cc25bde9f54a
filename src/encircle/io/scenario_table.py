"""A :class:`~encircle.model.scenario.Scenario` as the table of a scenario file, and back.

:func:`scenario_to_table` writes the *resolved* scenario: the initial states as explicit rows,
the formation's offsets (or radius and angles for a polygon), the target by kind with its
parameters (a recorded or waypoint target with its times inline; a motion class of a user's
module, a dataclass, as ``kind = "module:Class"`` and its fields), and every declared
parameter of ``graph``, ``uav``, ``controller``, ``observer`` and ``noise``. Reading that
table with :func:`encircle.io.scenario_file.scenario_from_dict` builds an equal scenario, so
a run saved with it (:meth:`encircle.run.result.Result.save`, attribute ``scenario``) can be
simulated again (a user's motion: wherever its module is importable).

The table is made of JSON types only (strict JSON: a parameter without limit, ``inf``, is
written ``null`` and read back as ``inf``). A scenario that no table can express (a target
given as a Python function, or of a class defined in a script or a function, a field this
module does not know) raises :class:`NotRepresentable`.
"""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np

from encircle.io import jsonio
from encircle.io.scenario_file import scenario_from_dict
from encircle.model import targets as T
from encircle.model.parameters import Component, params_of
from encircle.model.registry import law_class, law_name, sections

__all__ = ["NotRepresentable", "scenario_to_table", "scenario_from_table", "scenario_json",
           "scenario_from_json", "same_scenario"]

#: the Scenario fields written explicitly (the others must be components or left unset)
_KNOWN = ("initial", "formation", "target", "graph", "controller", "uav", "observer",
          "observer_initial_speed", "noise", "name")


class NotRepresentable(ValueError):
    """The scenario has a part no scenario file can express (the message says which)."""


def _floats(a) -> list:
    return np.asarray(a, float).tolist()


def _component(comp) -> dict:
    """The declared parameters of a component; ``None`` values (optional, unset) are left
    out, ``inf`` becomes ``None`` (strict JSON)."""
    out = {}
    for k, v in comp.values().items():
        if v is None:
            continue
        if isinstance(v, float) and math.isinf(v):
            v = None
        elif isinstance(v, tuple):
            v = list(v)
        elif isinstance(v, np.generic):
            v = v.item()
        out[k] = v
    return out


def _target(tgt) -> dict:
    if isinstance(tgt, T.PaperManeuver):
        return {"kind": "paper", "reading": tgt.reading, "speed": float(tgt.speed),
                "heading": float(tgt.heading), "amplitude": float(tgt.amplitude),
                "period": float(tgt.period)}
    if isinstance(tgt, T.ConstantVelocity):
        return {"kind": "constant_velocity", "velocity": _floats(tgt.velocity),
                "start": _floats(tgt.start)}
    if isinstance(tgt, T.Circle):
        return {"kind": "circle", "center": _floats(tgt.center), "radius": float(tgt.radius),
                "speed": float(tgt.speed), "phase": float(tgt.phase)}
    if isinstance(tgt, T.Waypoints):
        return {"kind": "waypoints", "points": _floats(tgt.points), "times": _floats(tgt.times)}
    if isinstance(tgt, T.Recorded):
        return {"kind": "recorded", "times": _floats(tgt.times),
                "positions": _floats(tgt.positions)}
    cls = type(tgt)
    if isinstance(tgt, T.TargetMotion) and dataclasses.is_dataclass(tgt) \
            and cls.__module__ != "__main__" and "<locals>" not in cls.__qualname__:
        # a user's motion, named as a file names it (encircle.io.target_table): it loads
        # back wherever its module is importable
        out = {"kind": f"{cls.__module__}:{cls.__qualname__}"}
        for f in dataclasses.fields(tgt):
            if f.init:
                out[f.name] = _plain(getattr(tgt, f.name))
        return out
    raise NotRepresentable(f"a {type(tgt).__name__} target has no scenario-file form")


def _plain(v):
    """A dataclass field's value as TOML and JSON types (tuples and arrays as lists)."""
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, (list, tuple)):
        return [_plain(x) for x in v]
    if isinstance(v, dict):
        return {str(k): _plain(x) for k, x in v.items()}
    return v


def scenario_to_table(scenario) -> dict:
    """The scenario-file table (JSON types only) of ``scenario``; see the module docstring.

    Raises
    ------
    NotRepresentable
        For a part no scenario file can express.
    """
    s = scenario
    f = s.formation
    if f.angles is not None:     # a polygon: radius and angles rebuild the same offsets
        form = {"delta": float(f.delta), "angles": _floats(f.angles)}
    else:
        form = {"offsets": _floats(f.offsets)}
    if f.orbit_rate != 0.0:  # a rotating formation (encircle.model.orbit)
        form["orbit_rate"] = f.orbit_rate
    out = {"name": s.name, "initial": _floats(s.initial), "formation": form,
           "target": _target(s.target), "graph": _component(s.graph),
           "controller": {"law": law_name(s.controller), **_component(s.controller)},
           "uav": _component(s.uav), "noise": _component(s.noise)}
    if s.observer is not None:
        obs = _component(s.observer)
        if s.observer_initial_speed is not None:
            obs["initial_speed"] = _floats(s.observer_initial_speed)
        out["observer"] = obs
    for fld in dataclasses.fields(s):      # fields added later: components by section
        if fld.name in _KNOWN:
            continue
        v = getattr(s, fld.name)
        if fld.name == "faults":  # [[faults]] entries and formation.reslot (encircle.model.faults)
            if v.faults:
                out["faults"] = [{"uav": f.uav, "t": float(f.t), "kind": f.kind}
                                 for f in v.faults]
            if v.reslot != "none":
                form["reslot"] = v.reslot
            continue
        if isinstance(v, Component) and v.section:
            out[v.section] = _component(v)
        elif v is not None:
            raise NotRepresentable(f"scenario field {fld.name!r} ({type(v).__name__}) has no "
                                   "scenario-file form here")
    return out


def _restore_inf(table: dict) -> dict:
    """``None`` -> ``inf`` for the parameters that allow ``inf`` (the inverse of
    :func:`_component`)."""
    out = dict(table)
    for sec, classes in sections().items():
        if not isinstance(out.get(sec), dict):
            continue
        if sec == "controller":
            classes = [law_class(out[sec].get("law", "fractional"))]
        decl = {k: p for cls in classes for k, p in params_of(cls)}
        d = dict(out[sec])
        for k, v in list(d.items()):
            if v is None:
                if k in decl and decl[k].inf_ok:
                    d[k] = math.inf
                else:
                    del d[k]
            elif isinstance(v, list) and k in decl and decl[k].per_uav and decl[k].inf_ok:
                d[k] = [math.inf if x is None else x for x in v]  # a per-UAV list
        out[sec] = d
    return out


def scenario_from_table(table: dict, file: str = "<scenario>"):
    """The :class:`~encircle.model.scenario.Scenario` of a table written by
    :func:`scenario_to_table` (validated by
    :func:`encircle.io.scenario_file.scenario_from_dict`; a bad table raises its
    :class:`~encircle.io.checking.ConfigError`)."""
    return scenario_from_dict(_restore_inf(table), file=file).scenario


def scenario_json(scenario, t_end: float | None = None) -> str:
    """:func:`scenario_to_table` as strict JSON text, checked: the text reads back as a
    scenario equal to ``scenario`` (:func:`same_scenario`), else :class:`NotRepresentable`.
    ``t_end``, if given, is written as the table's horizon, the one it is validated at
    (a target's motion is bounded over the horizon; the default is 150 s)."""
    table = scenario_to_table(scenario)
    if t_end is not None:
        table["t_end"] = float(t_end)
    text = jsonio.dumps(table, separators=(",", ":"))
    back = scenario_from_json(text)
    if not same_scenario(back, scenario):
        raise NotRepresentable("the scenario does not read back equal from its table")
    return text


def scenario_from_json(text: str, file: str = "<scenario>"):
    """The scenario of a :func:`scenario_json` text."""
    return scenario_from_table(json.loads(text), file=file)


def same_scenario(a, b) -> bool:
    """Whether two scenarios are equal field by field: the same initial states, offsets,
    target kind and parameters, component parameters and name (arrays exactly)."""
    try:
        return _eq(scenario_to_table(a), scenario_to_table(b))
    except NotRepresentable:
        return False


def _eq(x, y) -> bool:
    if isinstance(x, dict) and isinstance(y, dict):
        return x.keys() == y.keys() and all(_eq(x[k], y[k]) for k in x)
    if isinstance(x, list) and isinstance(y, list):
        return len(x) == len(y) and all(_eq(u, v) for u, v in zip(x, y))
    return type(x) is type(y) and x == y
