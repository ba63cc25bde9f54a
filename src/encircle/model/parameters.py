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
files and swept (:mod:`encircle.io.config`, :mod:`encircle.studies.sweep`), changed by
:meth:`Scenario.replace <encircle.model.scenario.Scenario.replace>`, written into results and their
NetCDF attributes (:func:`~encircle.model.registry.scenario_params`), documented
(:func:`~encircle.model.registry.parameter_table`), and packed for the engine
(:mod:`encircle.engine.layout`, :func:`~encircle.model.registry.pack_engine_params`).

The sections, in engine order, are ``graph``, ``uav``, ``controller`` (one class per control
law, :mod:`encircle.model.laws`), ``observer``, ``noise``, ``wind``, ``comm`` and ``integrator``.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass
from typing import Any, ClassVar, Iterator

import numpy as np

from encircle.errors import ValidationError, check_choice, check_int, check_real

__all__ = ["Param", "param", "Component", "params_of"]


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
    per_uav: bool = False

    def allowed(self) -> str:
        """The allowed values, as written in error messages and the documentation."""
        if self.kind == "choice":
            return "one of " + ", ".join(repr(c) for c in self.choices)
        if self.length is not None:
            one = dataclasses.replace(self, length=None).allowed()
            return f"{one}, or a list of {self.length} such numbers"
        if self.per_uav:
            one = dataclasses.replace(self, per_uav=False).allowed()
            return f"{one}, or a list of such numbers, one per UAV"
        if self.kind == "str":
            return "a string"
        # an integer's bounds in full, as check_int's messages write them (2147483647)
        show = (lambda b: str(int(b))) if self.kind == "int" else (lambda b: f"{b:g}")
        parts = [f"{op} {show(b)}" for op, b in ((">", self.gt), (">=", self.ge),
                                                 ("<", self.lt), ("<=", self.le)) if b is not None]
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
        if self.per_uav:  # one number: its own message, as before lists were allowed
            return self._check_each(key, value) if np.ndim(value) > 0 else \
                _one_value(self).check(key, value)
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

    def _check_each(self, key: str, value) -> tuple:
        """A per-UAV list validated element by element (the error names ``key[i]``)."""
        if np.ndim(value) != 1 or len(value) < 1:
            raise ValidationError(key, value, self.allowed())
        one = _one_value(self)
        # None in a list is "no limit" as a saved result writes it (JSON has no inf)
        return tuple(one.check(f"{key}[{i}]", math.inf if v is None and self.inf_ok else v)
                     for i, v in enumerate(value))

    def pack(self, value) -> float:
        """The number the engine receives for ``value``."""
        if value is None:
            return 0.0
        if self.kind == "choice":
            return float(self.choices.index(value))
        return float(value)


@functools.cache
def _one_value(p: Param) -> Param:
    """A per-UAV parameter's declaration of one value (:attr:`Param.per_uav` off)."""
    return dataclasses.replace(p, per_uav=False)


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
