"""The ``[target]`` table of a scenario file -> a target motion
(:mod:`encircle.model.targets`).

``kind`` names the motion: one of the built-in kinds of :data:`TARGET_KEYS`, each with its
own keys, or ``"module:Class"``, a :class:`~encircle.model.targets.TargetMotion` subclass in
a module of the user's (importable: installed, or on ``PYTHONPATH``), whose keyword
arguments are the table's other keys, passed as TOML reads them. A recorded track may be a
CSV file (:func:`read_track`). The keys are documented with the scenario file,
:doc:`/formats/scenario`.
"""

from __future__ import annotations

import dataclasses
import importlib
import inspect
import os
from pathlib import Path

import numpy as np

from encircle.errors import ValidationError
from encircle.io.checking import (
    Context,
    check_keys,
    read_matrix,
    read_number,
    read_str,
    read_vector,
)
from encircle.model import targets as T

__all__ = ["TARGET_KEYS", "read_target", "read_track", "target_class", "is_plugin_kind",
           "plugin_keys"]

#: the built-in kinds -> their keys (besides ``kind``)
TARGET_KEYS = {
    "paper": ("reading", "speed", "heading", "amplitude", "period"),
    "constant_velocity": ("velocity", "start"),
    "circle": ("center", "radius", "speed", "phase"),
    "waypoints": ("points", "speed", "times"),
    "recorded": ("file", "times", "positions"),
}

_PLUGIN = "'module:Class' naming a TargetMotion subclass in an importable module"


def is_plugin_kind(kind: str) -> bool:
    """Whether ``kind`` names a class of a user's module (``"module:Class"``)."""
    return ":" in kind


def target_class(ctx: Context, kind: str) -> type:
    """The class a ``"module:Class"`` kind names (``Class`` may be dotted: a nested class),
    or a :class:`~encircle.io.checking.ConfigError` naming ``target.kind`` that says what
    is wrong: the module that cannot be imported, or a name that is not a subclass of
    :class:`~encircle.model.targets.TargetMotion`."""
    modname, _, qual = kind.partition(":")
    if not modname or not qual:
        ctx.range_error("target.kind", kind, _PLUGIN + " ('module:Class' with both parts)")
    try:
        mod = importlib.import_module(modname)
    except ModuleNotFoundError as e:
        ctx.range_error("target.kind", kind, f"a target motion in an importable module (module "
                        f"{e.name!r} is not importable: is it installed, or on PYTHONPATH?)")
    except Exception as e:  # noqa: BLE001 - the user's module failed while importing
        ctx.range_error("target.kind", kind, f"a target motion in an importable module (module "
                        f"{modname!r} failed to import: {type(e).__name__}: {e})")
    obj = mod
    for part in qual.split("."):
        obj = getattr(obj, part, None)
    if not (isinstance(obj, type) and issubclass(obj, T.TargetMotion)):
        what = "not found" if obj is None else f"a {type(obj).__name__}"
        ctx.range_error("target.kind", kind, f"a subclass of encircle.model.targets.TargetMotion "
                        f"({qual!r} in module {modname!r} is {what})")
    return obj


def plugin_keys(cls: type) -> tuple[str, ...] | None:
    """The keyword arguments a user's motion class takes (its init fields for a dataclass),
    or None when it takes any (``**kwargs``)."""
    if dataclasses.is_dataclass(cls):
        return tuple(f.name for f in dataclasses.fields(cls) if f.init)
    params = list(inspect.signature(cls).parameters.values())
    if any(p.kind == p.VAR_KEYWORD for p in params):
        return None
    return tuple(p.name for p in params if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY))


def _plugin(ctx: Context, d: dict, kind: str):
    cls = target_class(ctx, kind)
    keys = plugin_keys(cls)
    if keys is not None:
        check_keys(ctx, d, ("kind",) + keys, "target")
    kw = {k: v for k, v in d.items() if k != "kind"}
    try:
        return cls(**kw)
    except ValidationError as e:
        ctx.from_validation(e)
    except TypeError as e:  # a required argument missing, and the like
        ctx.fail("target", f"target: {kind} cannot be built from the keys given ({e})")


def read_target(ctx: Context, d: object, base_dir: str | os.PathLike) -> T.TargetMotion:
    """A ``[target]`` table -> its motion; a recorded track's ``file`` is relative to
    ``base_dir``."""
    if not isinstance(d, dict):
        ctx.type_error("target", d, "a table with kind = paper | constant_velocity | circle | "
                                    "waypoints | recorded | module:Class")
    kind = read_str(ctx, "target.kind", d.get("kind", "paper"))
    if kind not in TARGET_KEYS:
        if is_plugin_kind(kind):
            return _plugin(ctx, d, kind)
        ctx.range_error("target.kind", kind, "one of " + ", ".join(repr(k) for k in TARGET_KEYS)
                        + ", or " + _PLUGIN)
    check_keys(ctx, d, ("kind",) + TARGET_KEYS[kind], "target")
    try:
        if kind == "paper":
            kw = {}
            if "reading" in d:
                kw["reading"] = read_str(ctx, "target.reading", d["reading"])
            for k in ("speed", "heading", "amplitude", "period"):
                if k in d:
                    kw[k] = read_number(ctx, f"target.{k}", d[k])
            return T.PaperManeuver(**kw)
        if kind == "constant_velocity":
            kw = {k: tuple(read_vector(ctx, f"target.{k}", d[k], 2)) for k in ("velocity", "start")
                  if k in d}
            return T.ConstantVelocity(**kw)
        if kind == "circle":
            kw = {}
            if "center" in d:
                kw["center"] = tuple(read_vector(ctx, "target.center", d["center"], 2))
            for k in ("radius", "speed", "phase"):
                if k in d:
                    kw[k] = read_number(ctx, f"target.{k}", d[k])
            return T.Circle(**kw)
        if kind == "waypoints":
            if "points" not in d:
                ctx.fail("target.points", "target.points is missing: waypoints need points = [[x, y], ...]")
            pts = read_matrix(ctx, "target.points", d["points"], 2)
            if pts.shape[0] < 2:
                ctx.range_error("target.points", d["points"], "at least 2 waypoints [[x, y], ...]")
            if "times" in d:
                if "speed" in d:
                    ctx.range_error("target.speed", d["speed"], "omitted when target.times is given")
                return T.Waypoints(pts, speed=None, times=read_vector(ctx, "target.times", d["times"]))
            return T.Waypoints(pts, speed=read_number(ctx, "target.speed", d.get("speed", 10.0)))
        # recorded
        if "file" in d:
            if "times" in d or "positions" in d:
                ctx.range_error("target.file", d["file"], "omitted when target.times and "
                                "target.positions are given")
            times, pos = read_track(ctx, read_str(ctx, "target.file", d["file"]), base_dir)
            return T.Recorded(times, pos)
        if "times" not in d or "positions" not in d:
            ctx.fail("target", "a recorded target needs file = \"track.csv\", or times and positions")
        return T.Recorded(read_vector(ctx, "target.times", d["times"]),
                          read_matrix(ctx, "target.positions", d["positions"], 2))
    except ValidationError as e:
        ctx.from_validation(e)


def read_track(ctx: Context, name: str,
               base_dir: str | os.PathLike) -> tuple[np.ndarray, np.ndarray]:
    """A recorded track: CSV with a header naming columns ``t`` (or ``time``), ``x``, ``y``;
    ``#`` comment lines allowed. ``name`` is relative to ``base_dir``. Returns the times
    ``(K,)`` and the positions ``(K, 2)``."""
    import pandas as pd

    path = Path(name)
    if not path.is_absolute():
        path = Path(base_dir) / path
    try:
        df = pd.read_csv(path, comment="#", skipinitialspace=True)
    except FileNotFoundError:
        ctx.range_error("target.file", name, f"an existing CSV file ({path} not found)")
    except Exception as e:  # pandas' parser errors have many types
        ctx.range_error("target.file", name, f"a CSV file with columns t, x, y ({type(e).__name__})")
    df.columns = [str(c).strip().lower() for c in df.columns]
    tcol = "t" if "t" in df.columns else "time" if "time" in df.columns else None
    if tcol is None or "x" not in df.columns or "y" not in df.columns:
        ctx.range_error("target.file", name, f"a CSV file with columns t, x, y (has {', '.join(df.columns)})")
    try:
        times = df[tcol].to_numpy(dtype=float)
        pos = df[["x", "y"]].to_numpy(dtype=float)
    except (TypeError, ValueError):
        ctx.range_error("target.file", name, "a CSV file of numbers in columns t, x, y")
    if not (np.all(np.isfinite(times)) and np.all(np.isfinite(pos))):
        ctx.range_error("target.file", name, "a CSV file of finite numbers (no empty cells)")
    return times, pos
