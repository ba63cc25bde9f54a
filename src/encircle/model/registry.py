"""The registries of the model's components, built above the components they list.

A component never imports this module; the scenario files, sweeps, the engine's parameter
layout, the documentation's parameter table and the command line read it. It holds:

* the **sections** of a scenario and the component classes that fill each
  (:func:`sections`, :func:`component_classes`), from which the engine's parameter slots
  (:func:`engine_slots`), the parameters a result carries (:func:`scenario_params`), the
  sweepable keys (:func:`sweep_keys`) and the documentation's table (:func:`parameter_table`)
  derive;
* the **control laws** by name (:func:`laws`, :func:`law_class`, :func:`make_law`), from
  :mod:`encircle.model.laws.registry` (which the scenario reads too);
* the **integrator** choices (:data:`METHODS`).
"""

from __future__ import annotations

import dataclasses
import math
from typing import TYPE_CHECKING, Iterator

import numpy as np

from encircle.model.comm import Comm
from encircle.model.dynamics import UAVModel
from encircle.model.graph import Graph
from encircle.model.integrator import METHODS
from encircle.model.laws.base import ControlLaw
from encircle.model.laws.registry import (ENTRY_POINT_GROUP, LAWS, law_class, law_name,
                                          laws, make_law)
from encircle.model.observers import Observer
from encircle.model.parameters import params_of
from encircle.model.safety import Safety
from encircle.model.sensing import MeasurementNoise
from encircle.model.wind import Wind

if TYPE_CHECKING:  # annotations only (the scenario is built above the registry)
    from encircle.model.scenario import Scenario

__all__ = ["LAWS", "METHODS", "ENTRY_POINT_GROUP", "laws", "law_class", "law_name", "make_law",
           "sections", "component_classes", "engine_slots", "pack_engine_params",
           "scenario_params", "parameter_table", "sweep_keys", "ENGINE_OWN_SLOTS"]


def sections() -> dict[str, list[type]]:
    """Section name -> the component classes that can fill it, in engine order."""
    return {"graph": [Graph], "uav": [UAVModel], "controller": list(laws().values()),
            "observer": [Observer], "noise": [MeasurementNoise], "wind": [Wind],
            "comm": [Comm], "safety": [Safety], "integrator": list(METHODS.values())}


def component_classes() -> Iterator[tuple[str, type]]:
    """``(section, class)`` for every component class, in engine order."""
    for sec, classes in sections().items():
        for cls in classes:
            yield sec, cls


#: the engine's own slots, after the declared parameters' (see :func:`engine_slots`)
ENGINE_OWN_SLOTS = ("OBS", "TAB_H", "COND", "WIND", "ORBIT", "GPS", "TAIL_DEG", "FLEET")


def engine_slots() -> dict[str, int]:
    """Slot name -> index in the engine's per-run parameter vector, from the declarations
    (one slot per distinct ``engine`` name, in section and field order), then the engine's
    own slots ``OBS`` (an observer runs), ``TAB_H`` (target-table spacing), ``COND`` (the
    real-conditions law runs: :mod:`encircle.engine.conditions`), ``WIND`` (wind acts),
    ``ORBIT`` (the formation's rotation rate, rad/s: :mod:`encircle.model.orbit`) and ``GPS``
    (the law reads the GPS ground speed: ``controller.speed_source = "gps"``, whose
    ``SPEED_SRC`` is then 0, the true speed's, for the engine's speed-bound handling),
    ``TAIL_DEG`` (the law's finite-time degree, :meth:`ControlLaw.finite_time_degree`; 0:
    none, :mod:`encircle.engine.formation_tail`) and
    ``FLEET`` (``n`` when the limits are given per UAV: a table of ``n`` rows follows the
    slots, :mod:`encircle.engine.fleet`; 0 otherwise)."""
    slots: dict[str, int] = {}
    for sec, cls in component_classes():
        if sec == "controller":
            continue  # a law's own parameters travel in its own vector (laws.ControlLaw.pack)
        for _, p in params_of(cls):
            if p.engine and p.engine not in slots:
                slots[p.engine] = len(slots)
    for _, p in params_of(ControlLaw):
        if p.engine and p.engine not in slots:
            slots[p.engine] = len(slots)
    for extra in ENGINE_OWN_SLOTS:
        slots[extra] = len(slots)
    return slots


def pack_engine_params(scenario: "Scenario", slots: dict[str, int], tab_h: float) -> np.ndarray:
    """The engine's parameter vector of one scenario (see :func:`engine_slots`)."""
    par = np.zeros(len(slots))
    for comp in (scenario.graph, scenario.uav, scenario.controller, scenario.observer,
                 scenario.noise, scenario.wind, scenario.comm):
        if comp is None:
            continue
        for name, p in params_of(comp):
            if p.engine:
                value = getattr(comp, name)
                if isinstance(value, tuple) and p.per_uav:
                    value = comp.envelope(name)  # the fleet's (each UAV's: the table below)
                par[slots[p.engine]] = p.pack(value)
    if scenario.controller.neighbour_accel == "chebyshev":  # its rho, from the plan if omitted
        from encircle.model.rounds_bound import scenario_rho

        par[slots["RHO_BOUND"]] = scenario_rho(scenario)
    for slot, value in scenario.safety.resolved(scenario.uav, scenario.graph).items():
        par[slots[slot]] = value  # the defaults resolved (encircle.model.safety)
    par[slots["OBS"]] = 1.0 if scenario.observer is not None else 0.0
    par[slots["TAB_H"]] = tab_h
    par[slots["COND"]] = 1.0 if scenario.conditioned else 0.0
    par[slots["WIND"]] = 1.0 if scenario.wind.active else 0.0
    par[slots["ORBIT"]] = scenario.formation.rate  # "auto": as chosen for the run's horizon
    if scenario.controller.speed_source == "gps":  # the true speed plus noise (.conditions)
        par[slots["SPEED_SRC"]] = 0.0
        par[slots["GPS"]] = 1.0
    degree = scenario.controller.finite_time_degree()
    par[slots["TAIL_DEG"]] = 0.0 if degree is None else float(degree)
    if scenario.uav.mixed:  # per-UAV limits: a table after the slots (encircle.engine.fleet)
        par[slots["FLEET"]] = float(scenario.n)
        par = np.concatenate([par, scenario.uav.fleet_table(scenario.n).ravel()])
    return par


def scenario_params(scenario: "Scenario") -> dict:
    """Every declared parameter of a scenario, as results carry it and NetCDF attributes
    record it: the scalar parameters of ``graph``, ``uav`` and ``controller`` by name (plus
    ``law`` and the law's derived quantities), ``observer`` and ``noise`` as tables, and
    ``name``, ``n``, ``delta`` and the target's kind."""
    c = scenario.controller
    out: dict = {"name": scenario.name, "n": scenario.n, "law": law_name(c)}
    for sec in ("controller", "graph", "uav"):
        for name, value in getattr(scenario, sec).values().items():
            if isinstance(value, float) and math.isinf(value):
                value = None  # no limit; JSON has no inf
            elif sec == "uav" and isinstance(value, tuple):  # per UAV (a mixed fleet)
                value = [None if math.isinf(x) else x for x in value]
            out[name] = 0.0 if (name == "sample_period" and value is None) else value
    out.update(c.derived())
    out["delta"] = scenario.formation.delta
    tgt = scenario.target
    out["target"] = type(tgt).__name__ + (f"({tgt.reading})" if hasattr(tgt, "reading") else "")
    obs = scenario.observer
    out["observer"] = None if obs is None else {k: v for k, v in obs.values().items()
                                               if k != "name"}
    out["noise"] = scenario.noise.values()
    out["wind"] = {k: list(v) if isinstance(v, tuple) else v
                   for k, v in scenario.wind.values().items()}  # as JSON reads it back
    out["comm"] = scenario.comm.values()
    out["safety"] = scenario.safety.values()
    out["faults"] = [{"uav": f.uav, "t": f.t, "kind": f.kind} for f in scenario.faults.faults]
    out["reslot"] = scenario.faults.reslot
    return out


def sweep_keys(section: str) -> tuple[str, ...]:
    """The declared, sweepable parameter names of a section (all its classes)."""
    names: list[str] = []
    for cls in sections()[section]:
        for name, p in params_of(cls):
            if p.sweep and name not in names:
                names.append(name)
    return tuple(names)


def parameter_table() -> list[dict]:
    """One row per declared parameter: ``key, type, unit, default, allowed, doc`` (and
    ``class``), for the documentation and ``encircle.model.parameters`` users."""
    rows = []
    for sec, cls in component_classes():
        for f in dataclasses.fields(cls):
            p = f.metadata.get("param")
            if p is None:
                continue
            default = f.default if f.default is not dataclasses.MISSING else None
            rows.append({"key": f"{sec}.{f.name}", "class": cls.__name__, "type": p.kind,
                         "unit": p.unit, "default": default, "allowed": p.allowed(),
                         "doc": p.doc})
    return rows
