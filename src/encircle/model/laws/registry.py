"""The control laws by name: the built-in ones, any law a user's module names as
``"package.module:Class"``, and any law an installed distribution registers in the
entry-point group ``encircle.laws``.

A law from outside the package is one class in the user's own module, a subclass of
:class:`~encircle.model.laws.base.ControlLaw`; ``law = "mylaws:Saturated"`` in a scenario,
sweep, robust or tune file names it, and a saved result records that name, so it loads back
wherever ``mylaws`` is importable (the error says which module it needs when it is not).
"""

from __future__ import annotations

import importlib
from importlib import metadata

from encircle.errors import ValidationError
from encircle.model.laws.base import ControlLaw
from encircle.model.laws.bounded import BoundedConsensus
from encircle.model.laws.fractional import FractionalPower

__all__ = ["LAWS", "ENTRY_POINT_GROUP", "laws", "law_class", "law_name", "make_law"]

#: the built-in laws: name (``controller.law`` in files) -> class
LAWS: dict[str, type[ControlLaw]] = {
    FractionalPower.law: FractionalPower,
    BoundedConsensus.law: BoundedConsensus,
}
#: the entry-point group in which an installed distribution can register laws
ENTRY_POINT_GROUP = "encircle.laws"
#: laws found outside the package so far: name -> class
_EXTERNAL: dict[str, type[ControlLaw]] = {}


def _entry_point_laws() -> dict[str, type[ControlLaw]]:
    found = {}
    for ep in metadata.entry_points(group=ENTRY_POINT_GROUP):
        found[ep.name] = ep
    return found


def _allowed() -> str:
    names = ", ".join(repr(n) for n in (*LAWS, *_EXTERNAL))
    return (f"one of {names}, or 'package.module:Class' naming a ControlLaw subclass in an "
            f"importable module")


def law_class(name: str) -> type[ControlLaw]:
    """The law class called ``name``: a built-in name, ``"module:Class"`` of a user's module,
    or an entry point of the group ``encircle.laws``. A :class:`ValidationError` naming
    ``controller.law`` says what is wrong (and which module is missing)."""
    if not isinstance(name, str):
        raise ValidationError("controller.law", name, _allowed())
    if name in LAWS:
        return LAWS[name]
    if name in _EXTERNAL:
        return _EXTERNAL[name]
    if ":" in name:
        modname, _, qual = name.partition(":")
        try:
            mod = importlib.import_module(modname)
        except ModuleNotFoundError as e:
            raise ValidationError("controller.law", name,
                                  f"a law in an importable module (module {e.name!r} is not "
                                  f"importable: is it installed, or on PYTHONPATH?)") from None
        obj = mod
        for part in qual.split("."):
            obj = getattr(obj, part, None)
        cls = obj
    else:
        eps = _entry_point_laws()
        if name not in eps:
            raise ValidationError("controller.law", name, _allowed())
        cls = eps[name].load()
    if not (isinstance(cls, type) and issubclass(cls, ControlLaw)):
        raise ValidationError("controller.law", name, "a subclass of "
                              "encircle.ControlLaw (" + _allowed() + ")")
    _EXTERNAL[name] = cls
    return cls


def law_name(law: "type[ControlLaw] | ControlLaw") -> str:
    """The name a file gives the law (a class or an instance): a built-in law's name, the
    name an outside law was found by, else ``"module:Class"`` of its defining module (so
    that a scenario file or a saved result of it loads back wherever that module is
    importable)."""
    cls = law if isinstance(law, type) else type(law)
    for table in (LAWS, _EXTERNAL):
        for name, known in table.items():
            if known is cls:
                return name
    return f"{cls.__module__}:{cls.__qualname__}"


def laws() -> dict[str, type[ControlLaw]]:
    """Every law known so far: the built-in ones, then those named from outside."""
    return {**LAWS, **_EXTERNAL}


def make_law(name: str = "fractional", **params) -> ControlLaw:
    """The law called ``name`` (see :func:`law_class`) with ``params``."""
    return law_class(name)(**params)
