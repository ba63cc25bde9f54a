"""One declaration per parameter.

Every scalar parameter of a scenario is declared once, on the class that owns it, with
:func:`param`: its type, unit, allowed range, documentation and, where the compiled engine
needs it, the slot it takes in the engine's parameter vector::

    @dataclass(frozen=True)
    class Graph(Component):
        section = "graph"
        R: float = param(300.0, unit="m", gt=0, doc="communication range", engine="RANGE")

Everything else is derived from these declarations, so adding a field to a component is the
only edit needed for it to be validated (:meth:`Component.__post_init__`), read from scenario
files and swept (:mod:`encircle.config`, :mod:`encircle.sweep`), changed by
:meth:`Scenario.replace <encircle.scenario.Scenario.replace>`, written into results and their
NetCDF attributes (:func:`scenario_params`), documented (:func:`parameter_table`), and packed
for the engine (:mod:`encircle.engine.layout`, :func:`pack_engine_params`).

The sections, in engine order, are ``graph``, ``uav``, ``controller`` (one class per control
law, :mod:`encircle.laws`), ``observer``, ``noise``, ``wind``, ``comm`` and ``integrator``.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass
from typing import Any, ClassVar, Iterator

import numpy as np

from .errors import ValidationError, check_choice, check_int, check_real

__all__ = ["Param", "param", "Component", "params_of", "sections", "component_classes",
           "engine_slots", "pack_engine_params", "scenario_params", "parameter_table",
           "sweep_keys"]


@dataclass(frozen=True)
class Param:
    """The declaration of one parameter (see :func:`param`)."""

    kind: str = "real"
    unit: str = ""
    doc: str = ""
    gt: float | None = None
    ge: float | None = None
    lt: float | None = None
    le: float | None = None
    choices: tuple = ()
    optional: bool = False
    inf_ok: bool = False
    engine: str | None = None
    sweep: bool = True
    length: int | None = None

    def allowed(self) -> str:
        """The allowed values, as written in error messages and the documentation."""
        if self.kind == "choice":
            return "one of " + ", ".join(repr(c) for c in self.choices)
        if self.length is not None:
            one = dataclasses.replace(self, length=None).allowed()
            return f"{one}, or a list of {self.length} such numbers"
        if self.kind == "str":
            return "a string"
        parts = [f"{op} {b:g}" for op, b in ((">", self.gt), (">=", self.ge), ("<", self.lt),
                                             ("<=", self.le)) if b is not None]
        if self.inf_ok:
            return (" and ".join(parts) or "a number") + " (inf: no limit)"
        base = "an integer" if self.kind == "int" else "a finite number"
        s = base + (" " + " and ".join(parts) if parts else "")
        if self.optional:
            s += " (or omitted)"
        return s

    def check(self, key: str, value):
        """``value`` validated and converted, or a :class:`ValidationError` naming ``key``."""
        if value is None and self.optional:
            return None
        if self.kind == "choice":
            return check_choice(key, value, self.choices)
        if self.kind == "str":
            if not isinstance(value, str):
                raise ValidationError(key, value, "a string")
            return value
        if isinstance(value, (str, bytes, bool)):
            raise ValidationError(key, value, self.allowed())
        if self.kind == "int":
            return check_int(key, value, ge=self.ge, le=self.le)
        if self.length is not None and np.ndim(value) > 0:
            one = dataclasses.replace(self, length=None)
            if np.ndim(value) != 1 or len(value) != self.length:
                raise ValidationError(key, value, self.allowed())
            try:
                return tuple(one.check(key, v) for v in value)
            except ValidationError:
                shown = [float(v) if isinstance(v, (int, float, np.floating)) else v for v in value]
                raise ValidationError(key, shown, f"{one.allowed()} (each of the {self.length})") from None
        if self.inf_ok:
            try:
                x = float(value)
            except (TypeError, ValueError):
                raise ValidationError(key, value, self.allowed()) from None
            if math.isinf(x) and x > 0:
                return x
        try:
            return check_real(key, value, gt=self.gt, ge=self.ge, lt=self.lt, le=self.le)
        except ValidationError:
            raise ValidationError(key, value, self.allowed()) from None

    def pack(self, value) -> float:
        """The number the engine receives for ``value``."""
        if value is None:
            return 0.0
        if self.kind == "choice":
            return float(self.choices.index(value))
        return float(value)


def param(default: Any = dataclasses.MISSING, kind: str = "real", *, kw_only: bool = False,
          **decl) -> Any:
    """A dataclass field declared as a parameter (keywords as :class:`Param`)."""
    meta = {"param": Param(kind=kind, **decl)}
    if kw_only:
        return dataclasses.field(default=default, metadata=meta, kw_only=True)
    return dataclasses.field(default=default, metadata=meta)


def params_of(cls_or_obj) -> Iterator[tuple[str, Param]]:
    """``(name, Param)`` of each declared parameter of a component class, in field order."""
    return iter(_declared(cls_or_obj if isinstance(cls_or_obj, type) else type(cls_or_obj)))


@functools.cache
def _declared(cls: type) -> tuple:
    # a class's fields are fixed once it is made: read them once (every construction and
    # every replace validates through them)
    return tuple((f.name, f.metadata["param"]) for f in dataclasses.fields(cls)
                 if "param" in f.metadata)


class Component:
    """Base of every parameter-holding class (a frozen dataclass).

    Subclasses set ``section`` and declare fields with :func:`param`; construction validates
    and converts each of them, then calls :meth:`_check` for conditions between fields.
    """

    section: ClassVar[str] = ""

    def __post_init__(self):
        for name, p in params_of(self):
            object.__setattr__(self, name, p.check(f"{self.section}.{name}", getattr(self, name)))
        self._check()

    def _check(self) -> None:
        """Conditions between fields (override); raise :class:`ValidationError`."""

    def values(self) -> dict:
        """``{name: value}`` of the declared parameters."""
        return {name: getattr(self, name) for name, _ in params_of(self)}


# ---------------------------------------------------------------------------- registry
def sections() -> dict[str, list[type]]:
    """Section name -> the component classes that can fill it, in engine order."""
    from .dynamics import UAVModel
    from .engine.methods import METHODS
    from .graph import Graph
    from .laws import LAWS
    from .observers import Observer
    from .sensing import MeasurementNoise
    from .comm import Comm
    from .wind import Wind

    return {"graph": [Graph], "uav": [UAVModel], "controller": list(LAWS.values()),
            "observer": [Observer], "noise": [MeasurementNoise], "wind": [Wind],
            "comm": [Comm], "integrator": list(METHODS.values())}


def component_classes() -> Iterator[tuple[str, type]]:
    """``(section, class)`` for every component class, in engine order."""
    for sec, classes in sections().items():
        for cls in classes:
            yield sec, cls


def engine_slots() -> dict[str, int]:
    """Slot name -> index in the engine's per-run parameter vector, from the declarations
    (one slot per distinct ``engine`` name, in section and field order), then the engine's
    own slots ``OBS`` (an observer runs), ``TAB_H`` (target-table spacing), ``COND`` (the
    real-conditions law runs: :mod:`encircle.engine.conditions`) and ``WIND`` (wind acts)."""
    slots: dict[str, int] = {}
    for sec, cls in component_classes():
        if sec == "controller":
            continue  # a law's own parameters travel in its own vector (laws.ControlLaw.pack)
        for _, p in params_of(cls):
            if p.engine and p.engine not in slots:
                slots[p.engine] = len(slots)
    from .laws.base import ControlLaw

    for _, p in params_of(ControlLaw):
        if p.engine and p.engine not in slots:
            slots[p.engine] = len(slots)
    for extra in ("OBS", "TAB_H", "COND", "WIND"):
        slots[extra] = len(slots)
    return slots


def pack_engine_params(scenario, slots: dict[str, int], tab_h: float) -> np.ndarray:
    """The engine's parameter vector of one scenario (see :func:`engine_slots`)."""
    par = np.zeros(len(slots))
    for comp in (scenario.graph, scenario.uav, scenario.controller, scenario.observer,
                 scenario.noise, scenario.wind, scenario.comm):
        if comp is None:
            continue
        for name, p in params_of(comp):
            if p.engine:
                par[slots[p.engine]] = p.pack(getattr(comp, name))
    par[slots["OBS"]] = 1.0 if scenario.observer is not None else 0.0
    par[slots["TAB_H"]] = tab_h
    par[slots["COND"]] = 1.0 if scenario.conditioned else 0.0
    par[slots["WIND"]] = 1.0 if scenario.wind.active else 0.0
    return par


def scenario_params(scenario) -> dict:
    """Every declared parameter of a scenario, as results carry it and NetCDF attributes
    record it: the scalar parameters of ``graph``, ``uav`` and ``controller`` by name (plus
    ``law`` and the law's derived quantities), ``observer`` and ``noise`` as tables, and
    ``name``, ``n``, ``delta`` and the target's kind."""
    c = scenario.controller
    out: dict = {"name": scenario.name, "n": scenario.n, "law": c.law}
    for sec in ("controller", "graph", "uav"):
        for name, value in getattr(scenario, sec).values().items():
            if isinstance(value, float) and math.isinf(value):
                value = None  # no limit; JSON has no inf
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
    ``class``), for the documentation and ``encircle.schema`` users."""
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
