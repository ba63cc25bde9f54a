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
from encircle.io.frames import Frame
from encircle.model import targets as T

__all__ = ["TARGET_KEYS", "read_target", "read_track", "target_class", "is_plugin_kind",
           "plugin_keys"]

#: the built-in kinds -> their keys (besides ``kind``)
TARGET_KEYS = {
    "paper": ("reading", "speed", "heading", "amplitude", "period"),
    "constant_velocity": ("velocity", "start"),
    "circle": ("center", "radius", "speed", "phase"),
    "waypoints": ("points", "latlon", "speed", "times"),
    "recorded": ("file", "times", "positions", "latlon"),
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


def _local(ctx: Context, frame: Frame, latlon: np.ndarray) -> np.ndarray:
    """``target.latlon`` -> local ENU ``[x, y]`` about ``frame.origin`` (which it needs)."""
    if frame.origin is None:
        ctx.fail("frame.origin", "frame.origin is missing: target.latlon is in latitude and "
                 "longitude, and needs the origin of the local frame, [frame] origin = "
                 "[lat0, lon0] (or [lat0, lon0, alt0])")
    return frame.local("target.latlon", latlon)


def read_target(ctx: Context, d: object, base_dir: str | os.PathLike,
                frame: Frame = Frame()) -> T.TargetMotion:
    """A ``[target]`` table -> its motion; a recorded track's ``file`` is relative to
    ``base_dir``; ``frame`` (the file's ``[frame]``, :mod:`encircle.io.frames`) says how
    ``heading`` is given and where the ``latlon`` keys' local origin is."""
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
            if "heading" in kw:  # a compass bearing with frame.heading = "compass"
                kw["heading"] = frame.heading_of("target.heading", kw["heading"])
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
            if "points" in d and "latlon" in d:
                ctx.range_error("target.latlon", d["latlon"], "omitted when target.points is given")
            if "latlon" in d:  # [lat, lon] -> local ENU [x, y] about frame.origin
                pts = _local(ctx, frame, read_matrix(ctx, "target.latlon", d["latlon"], 2))
                if pts.shape[0] < 2:
                    ctx.range_error("target.latlon", d["latlon"],
                                    "at least 2 waypoints [[lat, lon], ...]")
            elif "points" not in d:
                ctx.fail("target.points", "target.points is missing: waypoints need points = "
                         "[[x, y], ...] (or latlon = [[lat, lon], ...] with frame.origin)")
            else:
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
            if "times" in d or "positions" in d or "latlon" in d:
                ctx.range_error("target.file", d["file"], "omitted when target.times and "
                                "target.positions (or target.latlon) are given")
            times, pos = read_track(ctx, read_str(ctx, "target.file", d["file"]), base_dir,
                                    frame)
            return T.Recorded(times, pos)
        if "positions" in d and "latlon" in d:
            ctx.range_error("target.latlon", d["latlon"], "omitted when target.positions is given")
        if "times" not in d or ("positions" not in d and "latlon" not in d):
            ctx.fail("target", "a recorded target needs file = \"track.csv\", or times and "
                               "positions (or times and latlon)")
        if "latlon" in d:  # [lat, lon] -> local ENU [x, y] about frame.origin
            return T.Recorded(read_vector(ctx, "target.times", d["times"]),
                              _local(ctx, frame,
                                     read_matrix(ctx, "target.latlon", d["latlon"], 2)))
        return T.Recorded(read_vector(ctx, "target.times", d["times"]),
                          read_matrix(ctx, "target.positions", d["positions"], 2))
    except ValidationError as e:
        ctx.from_validation(e)


def read_track(ctx: Context, name: str, base_dir: str | os.PathLike,
               frame: Frame = Frame()) -> tuple[np.ndarray, np.ndarray]:
    """A recorded track: CSV with a header naming columns ``t`` (or ``time``), ``x``, ``y``
    (or, instead of ``x, y``, ``lat, lon`` or ``latitude, longitude`` in degrees: converted
    to the local ENU frame about ``frame.origin``, :mod:`encircle.io.frames`); ``#`` comment
    lines allowed. ``name`` is relative to ``base_dir``. Returns the times ``(K,)`` and the
    positions ``(K, 2)`` in metres."""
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
    cols = ["x", "y"] if "x" in df.columns and "y" in df.columns else next(
        ([la, lo] for la, lo in (("lat", "lon"), ("latitude", "longitude"))
         if la in df.columns and lo in df.columns), None)
    if tcol is None or cols is None:
        ctx.range_error("target.file", name, "a CSV file with columns t, x, y (or t, lat, lon "
                        f"with frame.origin) (has {', '.join(df.columns)})")
    try:
        times = df[tcol].to_numpy(dtype=float)
        pos = df[cols].to_numpy(dtype=float)
    except (TypeError, ValueError):
        ctx.range_error("target.file", name,
                        f"a CSV file of numbers in columns t, {', '.join(cols)}")
    if not (np.all(np.isfinite(times)) and np.all(np.isfinite(pos))):
        ctx.range_error("target.file", name, "a CSV file of finite numbers (no empty cells)")
    if cols[0] != "x":  # latitude, longitude -> local ENU x, y about frame.origin
        try:
            pos = frame.local("row", pos)
        except ValidationError as e:
            if e.field == "frame.origin":
                ctx.range_error("target.file", name, f"a CSV file with columns t, x, y, or "
                                f"frame.origin = [lat0, lon0] for its columns {', '.join(cols)}")
            row = int(e.field[4:-1]) + 1
            ctx.range_error("target.file", name, "a CSV file of latitudes in [-90, 90] and "
                            f"longitudes in [-180, 180] degrees (data row {row} is {e.value})")
    return times, pos
