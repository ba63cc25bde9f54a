"""Scenario and sweep files (TOML) -> validated objects.

A file is read once, checked key by key (unknown keys and wrong types are errors), and every
value is passed through the same constructors the Python API uses (:class:`Scenario`,
:class:`Controller`, ...), so a file can express nothing the API would reject. Every problem
is a :class:`ConfigError` whose message is one line naming the file, the key path, the bad
value and what is allowed::

    paper-A.toml: controller.tau = -0.7 is out of range: must be a finite number > -0.5

Scenario file
-------------
All keys are optional except ``initial``; omitted keys take the API's defaults. Units: m, s,
m/s, rad. ::

    name = "paper set A"            # label carried into results
    t_end = 150.0                   # horizon, s, > 0
    initial = [                     # one row per UAV: [x, y, v, phi]  (eqn:model)
      [18.2249, 71.4778, 8.0, 0.0],
      [-11.6509, 97.6854, 8.5, 0.7854],
      [-1.4301, 133.4849, 9.0, 1.5708],
      [3.8123, 103.1, 9.5, 2.3562],
    ]
    # ... or random initial states (see "Random initial states" below):
    # [initial]
    # n = 4
    # seed = 0
    # x = [-150.0, 150.0]

    [formation]                     # eqn:obj; n is the number of UAVs
    delta = 100.0                   # polygon radius, m, > 0
    # kind = "lattice"              # or "rings": large formations, with spacing = 120.0 (m)
    # angles = [...]                # psi_i, rad, one per UAV (default 2 pi i / n)
    # offsets = [[x, y], ...]       # explicit offsets P_i instead of delta/angles

    [target]                        # kind selects the motion; its own keys follow
    kind = "paper"                  # paper | constant_velocity | circle | waypoints | recorded
    reading = "cartesian"           #   paper: reading (cartesian|unicycle), speed, heading,
                                    #          amplitude, period
                                    #   constant_velocity: velocity = [vx, vy], start = [x, y]
                                    #   circle: center = [x, y], radius, speed, phase
                                    #   waypoints: points = [[x, y], ...], speed | times
                                    #   recorded: file = "track.csv" (columns t, x, y; path
                                    #     relative to this file) or times = [...] and
                                    #     positions = [[x, y], ...]

    [graph]                         # eqn:adj
    R = 300.0                       # range, m, > 0
    sigma = 10.0                    # decay, >= 0

    [controller]                    # eqn:controllerCJ
    tau = -0.1                      # > -0.5 (0: linear, eqn:controlIP)
    k1 = 1.0                        # > 0
    k2 = 1.6                        # > 0
    neighbour_accel = "exact"       # exact | previous | target (reading decision 3)
    # sample_period = 0.05          # zero-order hold, s (omit: continuous)
    # speed_source = "true"         # true | observer (output feedback; needs [observer])

    [uav]
    v_min = 5.0                     # 0 < v_min < v_max
    v_max = 25.0
    max_accel = inf                 # |v'| limit, m/s^2 (inf: none)
    max_turn_rate = inf             # |phi'| limit, rad/s (inf: none)

    [observer]                      # speed observer; or, before any table,
                                    #   observer = "linear" | "fractional" | "none"
    kind = "fractional"             # or tau_o = -0.4 (in (-0.5, 0])
    l1 = 1.0
    l2 = 1.0
    # initial_speed = [15.0, ...]   # m/s, one per UAV (default (v_min + v_max) / 2)

    [noise]                         # on the observer's measurements
    position_std = 0.0
    heading_std = 0.0
    period = 0.01
    seed = 0

    [wind]                          # added to the kinematics (encircle.wind)
    velocity = [0.0, 0.0]           # constant wind [w_x, w_y], m/s
    gust_std = 0.0                  # Ornstein-Uhlenbeck gusts, m/s per component
    gust_tau = 2.0                  # their correlation time, s
    gust_period = 0.1               # spacing of their table, s
    seed = 0

    [comm]                          # messages between UAVs (encircle.comm); n <= 56
    period = 0.0                    # broadcast period, s (0: ideal, current states known)
    latency = 0.0                   # s
    jitter = 0.0                    # extra delay, uniform on [0, jitter), s
    loss = 0.0                      # probability per link and message
    seed = 0
    hold = "hold"                   # hold | extrapolate the last message

    # [[faults]]                    # one table per fault (encircle.faults); n <= 56
    # uav = 2                       # 1-based
    # t = 40.0                      # s
    # kind = "drop"                 # drop | silent | stuck
    # (and formation.reslot = "none" | "redistribute")

    [integrator]
    method = "adaptive"             # adaptive (a 5(4) pair: pair = "tsit5" | "dopri5") | rk4
    rtol = 1e-6                     # adaptive only (default: the engine's)
    atol = 1e-6                     # or per kind: [position m, speed m/s, heading rad]
    # dt = 0.01                     # rk4 only; must divide t_end
    t_sample = 0.1                  # output spacing, s, or a list of (2 or more) times

Sizes and magnitudes are bounded (far beyond any realistic mission; the table is in
:mod:`encircle.limits`): for example at most 1e6 output times (``t_end / t_sample``),
``t_end <= 1e5`` s, gains within [1e-6, 1e6], positions and radii within 1e7 m, speeds
up to 1e4 m/s. A value beyond a bound is an error naming the key and what to change.

Random initial states
---------------------
``initial`` as a table draws the states instead of listing them::

    [initial]
    n = 4                           # number of UAVs, >= 1
    seed = 0                        # root seed, >= 0
    sample = 0                      # which draw of that seed (a sweep uses 0, 1, 2, ...)
    relative_to = "target"          # x and y around the target's position at t = 0
                                    # ("slots": around each UAV's own slot, target + P_i;
                                    # "origin": absolute)
    x = [-150.0, 150.0]             # each component: a number (constant), [lo, hi] or
    y = [-150.0, 150.0]             #   {uniform = [lo, hi]}, or {normal = [mean, std]}
    v = [5.0, 10.0]                 # default: uniform on [uav.v_min, uav.v_max]
    phi = [-3.141592653589793, 3.141592653589793]   # default: uniform on [-pi, pi)

Draw ``sample`` of ``seed`` uses ``numpy.random.default_rng(SeedSequence(seed,
spawn_key=(sample,)))`` -- the same generator as ``SeedSequence(seed).spawn(N)[sample]`` --
and draws ``n`` values of x, y, v and phi in that order (constants draw nothing). So any run
of a sweep can be regenerated alone, and does not depend on how runs are chunked or
scheduled. Speeds must lie inside ``[uav.v_min, uav.v_max]``, so ``v`` is a constant or a
uniform range only.

Sweep files are described in :mod:`encircle.sweep`.
"""

from __future__ import annotations

import copy
import json
import math
import os
import tomllib
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from .engine.methods import METHODS
from .laws import LAWS
from .schema import params_of
from .dynamics import UAVModel
from .errors import ValidationError, _show
from .formation import Formation
from .graph import Graph
from .observers import Observer
from .scenario import Scenario
from .sensing import MeasurementNoise
from .comm import Comm
from .wind import Wind
from . import targets as T

if TYPE_CHECKING:  # annotations only
    from .result import Result

__all__ = [
    "ConfigError",
    "RunSpec",
    "InitialSpec",
    "read_toml",
    "parse_overrides",
    "deep_merge",
    "is_sweep_data",
    "load_scenario",
    "scenario_from_dict",
    "resolve_scenario_dict",
    "draw_initial",
    "SCENARIO_KEYS",
]


class ConfigError(ValueError):
    """A bad scenario or sweep file: ``str(err)`` is one line, ``file: key = value ...``.

    ``errors`` lists every problem found in the file (this one first), each a ConfigError.
    """

    def __init__(self, file: str | os.PathLike, message: str, key: str | None = None):
        self.file = str(file)
        self.key = key
        self.message = message
        self.errors = [self]
        super().__init__(f"{self.file}: {message}")


# ---------------------------------------------------------------------------- reading
#: the largest TOML file read (a scenario with 16 384 initial rows is about 1 MiB)
MAX_TOML_BYTES = 64 * 2**20


def read_toml(path: str | os.PathLike) -> dict:
    """Parse a TOML file, turning every failure into a one-line :class:`ConfigError`."""
    if not isinstance(path, (str, os.PathLike)):
        raise ValidationError("path", path, "a file's path (str or os.PathLike)")
    p = Path(path)
    try:
        with open(p, "rb") as f:
            raw = f.read(MAX_TOML_BYTES + 1)  # /dev/zero is a "file" too
    except FileNotFoundError:
        raise ConfigError(path, "file not found") from None
    except IsADirectoryError:
        raise ConfigError(path, "is a directory, not a TOML file") from None
    except OSError as e:
        raise ConfigError(path, f"cannot read: {e.strerror}") from None
    if len(raw) > MAX_TOML_BYTES:
        raise ConfigError(path, f"larger than {MAX_TOML_BYTES // 2**20} MiB: not a scenario, "
                                "sweep or study file")
    try:
        return tomllib.loads(raw.decode("utf-8"))
    except UnicodeDecodeError:
        raise ConfigError(path, "invalid TOML: not UTF-8 text") from None
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(path, f"invalid TOML: {e}") from None


def parse_overrides(items: Iterable[str], file: str = "--set") -> dict:
    """``["controller.tau=-0.2", 'grid."graph.R"=[250, 300]']`` -> a nested dict.

    Keys are TOML keys (dotted, quoted parts allowed); values are TOML values, and anything
    that is not a TOML value is taken as a string.
    """
    out: dict = {}
    for item in items or ():
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise ConfigError(file, f"{item!r} is not KEY=VALUE")
        try:
            d = tomllib.loads(f"{key.strip()} = {value.strip()}")
        except tomllib.TOMLDecodeError:
            esc = value.strip().replace("\\", "\\\\").replace('"', '\\"')
            try:
                d = tomllib.loads(f'{key.strip()} = "{esc}"')
            except tomllib.TOMLDecodeError:
                raise ConfigError(file, f"{item!r}: {key.strip()!r} is not a TOML key") from None
        out = deep_merge(out, d)
    return out


def deep_merge(base: dict, over: dict) -> dict:
    """``over`` on top of ``base``: tables merge key by key, anything else replaces. A
    ``target`` or ``observer`` table whose ``kind`` differs from the base's replaces it."""
    out = copy.deepcopy(base)
    for k, v in over.items():
        b = out.get(k)
        if isinstance(v, dict) and isinstance(b, dict) and not (
                k in ("target", "observer") and v.get("kind", b.get("kind")) != b.get("kind")):
            out[k] = deep_merge(b, v)
        else:
            out[k] = copy.deepcopy(v)
    return out


def is_sweep_data(data: dict) -> bool:
    """Whether a parsed file is a sweep file (it has a ``sweep``, ``grid`` or ``random`` table)."""
    return any(k in data for k in ("sweep", "grid", "random"))


# ---------------------------------------------------------------------------- checking
class _Ctx:
    """Where we are: the file and the key-path prefix (``scenario.`` inside a sweep)."""

    def __init__(self, file, prefix=""):
        self.file, self.prefix = str(file), prefix

    def path(self, key: str) -> str:
        return self.prefix + key

    def fail(self, key: str, message: str):
        raise ConfigError(self.file, message, self.path(key))

    def range_error(self, key: str, value, allowed: str):
        self.fail(key, f"{self.path(key)} = {_show_value(value)} is out of range: must be {allowed}")

    def type_error(self, key: str, value, want: str):
        self.fail(key, f"{self.path(key)} = {_show_value(value)} has the wrong type: must be {want}")

    def unknown(self, key: str, allowed):
        self.fail(key, f"unknown key {self.path(key)}: allowed here: {', '.join(allowed)}")

    def from_validation(self, e: ValidationError, mapping=None):
        """Re-raise a constructor's ValidationError with the file's key path."""
        key = e.field
        for old, new in (mapping or {}).items():
            if key == old or key.startswith(old + ".") or key.startswith(old + "["):
                key = new + key[len(old):]
                break
        self.range_error(key, e.value, e.allowed)


def _show_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"  # as TOML spells it
    if isinstance(v, np.ndarray) and v.size <= 6:
        v = v.tolist()
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k} = {_show_value(x)}" for k, x in v.items()) + "}"
    if isinstance(v, (list, tuple)) and len(v) > 6:
        return f"[... {len(v)} items]"
    if isinstance(v, float) and v.is_integer() and abs(v) < 1e16:
        return repr(v)
    return _show(v)


def _is_num(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _keys(ctx, table, allowed, where=""):
    if not isinstance(table, dict):
        ctx.type_error(where, table, "a table")
    for k in table:
        if k not in allowed:
            ctx.unknown((where + "." if where else "") + k, sorted(allowed))


def _num(ctx, key, v):
    if not _is_num(v):
        ctx.type_error(key, v, "a number")
    return float(v)


def _int(ctx, key, v):
    if isinstance(v, bool) or not isinstance(v, int):
        ctx.type_error(key, v, "an integer")
    return v


def _str(ctx, key, v):
    if not isinstance(v, str):
        ctx.type_error(key, v, "a string")
    return v


def _vec(ctx, key, v, length=None):
    want = "a list of numbers" + (f" of length {length}" if length else "")
    if not isinstance(v, list) or not all(_is_num(x) for x in v):
        ctx.type_error(key, v, want)
    if length is not None and len(v) != length:
        ctx.range_error(key, v, f"a list of {length} numbers")
    return np.asarray(v, dtype=float)


def _mat(ctx, key, v, cols):
    want = f"a list of rows of {cols} numbers"
    if not isinstance(v, list) or not all(isinstance(r, list) for r in v):
        ctx.type_error(key, v, want)
    for i, r in enumerate(v):
        if not all(_is_num(x) for x in r):
            ctx.type_error(f"{key}[{i}]", r, f"a row of {cols} numbers")
        if len(r) != cols:
            ctx.range_error(f"{key}[{i}]", r, f"a row of {cols} numbers")
    return np.asarray(v, dtype=float).reshape(len(v), cols)


# ---------------------------------------------------------------------------- schema
SCENARIO_KEYS = ("name", "t_end", "initial", "formation", "target", "graph", "controller",
                 "uav", "observer", "noise", "wind", "comm", "faults", "integrator")

_TARGET_KEYS = {
    "paper": ("reading", "speed", "heading", "amplitude", "period"),
    "constant_velocity": ("velocity", "start"),
    "circle": ("center", "radius", "speed", "phase"),
    "waypoints": ("points", "speed", "times"),
    "recorded": ("file", "times", "positions"),
}
_INITIAL_KEYS = ("n", "seed", "sample", "relative_to", "x", "y", "v", "phi")
_INTEGRATOR_KEYS = ("method", "t_sample", *dict.fromkeys(
    k for cls in METHODS.values() for k, _ in params_of(cls)))


@dataclass(frozen=True)
class InitialSpec:
    """Random initial states: see "Random initial states" in :mod:`encircle.config`.

    Each of ``x, y, v, phi`` is ``("const", c)``, ``("uniform", lo, hi)`` or
    ``("normal", mean, std)``.
    """

    n: int
    seed: int = 0
    sample: int = 0
    relative_to: str = "target"
    x: tuple = ("const", 0.0)
    y: tuple = ("const", 0.0)
    v: tuple | None = None
    phi: tuple = ("uniform", -math.pi, math.pi)

    def generator(self, sample: int | None = None) -> np.random.Generator:
        """The generator of draw ``sample`` (default ``self.sample``)."""
        s = self.sample if sample is None else sample
        return np.random.default_rng(np.random.SeedSequence(self.seed, spawn_key=(s,)))


def draw_initial(spec: InitialSpec, target_p0: ArrayLike, uav: UAVModel,
                 sample: int | None = None, offsets: ArrayLike | None = None) -> np.ndarray:
    """Initial states ``(n, 4)`` of draw ``sample`` of ``spec``.

    ``target_p0 (2,)``: the target's position at t = 0 (used when ``relative_to`` is
    ``"target"`` or ``"slots"``); ``offsets (n, 2)``: the formation's slots (``"slots"``).
    """
    rng = spec.generator(sample)
    n = spec.n
    v = spec.v if spec.v is not None else ("uniform", uav.v_min, uav.v_max)
    cols = []
    for d in (spec.x, spec.y, v, spec.phi):
        if d[0] == "const":
            cols.append(np.full(n, d[1]))
        elif d[0] == "uniform":
            cols.append(rng.uniform(d[1], d[2], n))
        else:
            cols.append(rng.normal(d[1], d[2], n))
    init = np.column_stack(cols)
    if spec.relative_to in ("target", "slots"):
        init[:, :2] += np.asarray(target_p0, float)
    if spec.relative_to == "slots" and offsets is not None:  # around each UAV's own slot
        init[:, :2] += np.asarray(offsets, float)
    if v[0] == "uniform":  # rounding of lo + (hi - lo) u can never leave [lo, hi] by more
        np.clip(init[:, 2], v[1], v[2], out=init[:, 2])
    return init


def _dist(ctx, key, v, allow_normal=True):
    if _is_num(v):
        return ("const", float(v))
    if isinstance(v, list):
        v = {"uniform": v}
    if not isinstance(v, dict) or len(v) != 1:
        ctx.type_error(key, v, "a number, [lo, hi], {uniform = [lo, hi]} or {normal = [mean, std]}")
    (kind, args), = v.items()
    if kind not in ("uniform", "normal"):
        ctx.unknown(f"{key}.{kind}", ["normal", "uniform"])
    if kind == "normal" and not allow_normal:
        ctx.range_error(key, v, "a number or a uniform range [lo, hi] (speeds stay within "
                                "[uav.v_min, uav.v_max])")
    a = _vec(ctx, key if kind == "uniform" else f"{key}.normal", args, 2)
    if not np.all(np.isfinite(a)):
        ctx.range_error(key, list(args), "finite")
    if kind == "uniform" and not a[0] <= a[1]:
        ctx.range_error(key, list(args), "[lo, hi] with lo <= hi")
    if kind == "normal" and not a[1] >= 0:
        ctx.range_error(f"{key}.normal", list(args), "[mean, std] with std >= 0")
    return (kind, float(a[0]), float(a[1]))


def _initial_spec(ctx, d) -> InitialSpec:
    _keys(ctx, d, _INITIAL_KEYS, "initial")
    if "n" not in d:
        ctx.fail("initial.n", "initial.n is missing: random initial states need n (the number of UAVs)")
    n = _int(ctx, "initial.n", d["n"])
    if n < 1:
        ctx.range_error("initial.n", n, "an integer >= 1")
    seed = _int(ctx, "initial.seed", d.get("seed", 0))
    if seed < 0:
        ctx.range_error("initial.seed", seed, "an integer >= 0")
    sample = _int(ctx, "initial.sample", d.get("sample", 0))
    if sample < 0:
        ctx.range_error("initial.sample", sample, "an integer >= 0")
    rel = _str(ctx, "initial.relative_to", d.get("relative_to", "target"))
    if rel not in ("target", "origin", "slots"):
        ctx.range_error("initial.relative_to", rel, "one of 'target', 'origin', 'slots'")
    kw = {}
    for c in ("x", "y", "v", "phi"):
        if c in d:
            kw[c] = _dist(ctx, f"initial.{c}", d[c], allow_normal=(c != "v"))
    return InitialSpec(n=n, seed=seed, sample=sample, relative_to=rel, **kw)


def _check_speed_range(ctx, spec: InitialSpec, uav: UAVModel):
    if spec.v is None:
        return
    lo, hi = (spec.v[1], spec.v[1]) if spec.v[0] == "const" else spec.v[1:]
    if lo < uav.v_min or hi > uav.v_max:
        ctx.range_error("initial.v", spec.v[1] if spec.v[0] == "const" else [lo, hi],
                        f"within [uav.v_min, uav.v_max] = [{uav.v_min:g}, {uav.v_max:g}]")


def _target(ctx, d, base_dir):
    if not isinstance(d, dict):
        ctx.type_error("target", d, "a table with kind = paper | constant_velocity | circle | "
                                    "waypoints | recorded")
    kind = _str(ctx, "target.kind", d.get("kind", "paper"))
    if kind not in _TARGET_KEYS:
        ctx.range_error("target.kind", kind, "one of " + ", ".join(repr(k) for k in _TARGET_KEYS))
    _keys(ctx, d, ("kind",) + _TARGET_KEYS[kind], "target")
    try:
        if kind == "paper":
            kw = {}
            if "reading" in d:
                kw["reading"] = _str(ctx, "target.reading", d["reading"])
            for k in ("speed", "heading", "amplitude", "period"):
                if k in d:
                    kw[k] = _num(ctx, f"target.{k}", d[k])
            return T.PaperManeuver(**kw)
        if kind == "constant_velocity":
            kw = {k: tuple(_vec(ctx, f"target.{k}", d[k], 2)) for k in ("velocity", "start") if k in d}
            return T.ConstantVelocity(**kw)
        if kind == "circle":
            kw = {}
            if "center" in d:
                kw["center"] = tuple(_vec(ctx, "target.center", d["center"], 2))
            for k in ("radius", "speed", "phase"):
                if k in d:
                    kw[k] = _num(ctx, f"target.{k}", d[k])
            return T.Circle(**kw)
        if kind == "waypoints":
            if "points" not in d:
                ctx.fail("target.points", "target.points is missing: waypoints need points = [[x, y], ...]")
            pts = _mat(ctx, "target.points", d["points"], 2)
            if pts.shape[0] < 2:
                ctx.range_error("target.points", d["points"], "at least 2 waypoints [[x, y], ...]")
            if "times" in d:
                if "speed" in d:
                    ctx.range_error("target.speed", d["speed"], "omitted when target.times is given")
                return T.Waypoints(pts, speed=None, times=_vec(ctx, "target.times", d["times"]))
            return T.Waypoints(pts, speed=_num(ctx, "target.speed", d.get("speed", 10.0)))
        # recorded
        if "file" in d:
            if "times" in d or "positions" in d:
                ctx.range_error("target.file", d["file"], "omitted when target.times and "
                                "target.positions are given")
            times, pos = read_track(ctx, _str(ctx, "target.file", d["file"]), base_dir)
            return T.Recorded(times, pos)
        if "times" not in d or "positions" not in d:
            ctx.fail("target", "a recorded target needs file = \"track.csv\", or times and positions")
        return T.Recorded(_vec(ctx, "target.times", d["times"]),
                          _mat(ctx, "target.positions", d["positions"], 2))
    except ValidationError as e:
        ctx.from_validation(e)


def read_track(ctx, name, base_dir):
    """A recorded track: CSV with a header naming columns ``t`` (or ``time``), ``x``, ``y``;
    ``#`` comment lines allowed. ``name`` is relative to ``base_dir``."""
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


def _observer(ctx, d):
    """-> (observer spec for Scenario, initial speeds or None)."""
    if isinstance(d, str):
        if d not in ("linear", "fractional", "none"):
            ctx.range_error("observer", d, "one of 'linear', 'fractional', 'none', or a table")
        return (None if d == "none" else d), None
    if not isinstance(d, dict):
        ctx.type_error("observer", d, "'linear', 'fractional', 'none' or a table")
    _keys(ctx, d, ("kind", "tau_o", "l1", "l2", "name", "initial_speed"), "observer")
    speeds = _vec(ctx, "observer.initial_speed", d["initial_speed"]) if "initial_speed" in d else None
    kind = _str(ctx, "observer.kind", d["kind"]) if "kind" in d else None
    if kind is not None and kind not in ("linear", "fractional"):
        ctx.range_error("observer.kind", kind, "one of 'linear', 'fractional'")
    if kind is not None and "tau_o" in d:
        ctx.range_error("observer.tau_o", d["tau_o"], "omitted when observer.kind is given")
    if kind is None and "tau_o" not in d:
        ctx.fail("observer", "an observer table needs kind = \"linear\" | \"fractional\" or tau_o")
    from .observers import FRACTIONAL_TAU_O

    tau_o = _num(ctx, "observer.tau_o", d["tau_o"]) if "tau_o" in d else \
        (0.0 if kind == "linear" else FRACTIONAL_TAU_O)
    kw = {k: _num(ctx, f"observer.{k}", d[k]) for k in ("l1", "l2") if k in d}
    name = _str(ctx, "observer.name", d.get("name", kind or ""))
    try:
        return Observer(tau_o, name=name, **kw), speeds
    except ValidationError as e:
        ctx.from_validation(e, {"tau_o": "observer.tau_o", "l1": "observer.l1", "l2": "observer.l2",
                                "name": "observer.name"})


def _read_param(ctx, key, p, v):
    """A file value of declared parameter ``p`` (type checks; ranges are the class's)."""
    if p.kind == "int":
        return _int(ctx, key, v)
    if p.kind in ("choice", "str"):
        return _str(ctx, key, v)
    if p.length is not None and isinstance(v, list):
        return tuple(_vec(ctx, key, v, p.length))
    return _num(ctx, key, v)


def _component(ctx, d, cls, name, extra=()):
    """A flat table straight into the component ``cls``: its keys are its declared
    parameters (:mod:`encircle.schema`) plus ``extra`` (handled by the caller)."""
    decl = dict(params_of(cls))
    _keys(ctx, d, tuple(decl) + tuple(extra), name)
    kw, found = {}, []
    for k, p in decl.items():  # each value on its own first, so that every bad one is listed
        if k in d:
            try:
                kw[k] = _read_param(ctx, f"{name}.{k}", p, d[k])
                try:
                    p.check(f"{name}.{k}", kw[k])
                except ValidationError as e:
                    ctx.from_validation(e)
            except ConfigError as e:
                found.extend(e.errors)
    if found:
        found[0].errors = found
        raise found[0]
    try:  # then what relates them (v_min < v_max, ...)
        return cls(**kw)
    except ValidationError as e:
        ctx.from_validation(e)


def _controller(ctx, d):
    if not isinstance(d, dict):
        ctx.type_error("controller", d, "a table")
    law = _str(ctx, "controller.law", d.get("law", "fractional"))
    if law not in LAWS:
        ctx.range_error("controller.law", law, "one of " + ", ".join(repr(k) for k in LAWS))
    return _component(ctx, {k: v for k, v in d.items() if k != "law"}, LAWS[law], "controller",
                      extra=("law",))


def _method(ctx, integ):
    """``[integrator]``: ``method`` and the chosen method's parameters (``t_sample`` is the
    caller's) -> (name, method object, parameters as given)."""
    _keys(ctx, integ, _INTEGRATOR_KEYS, "integrator")
    method = _str(ctx, "integrator.method", integ.get("method", "adaptive"))
    if method not in METHODS:
        ctx.range_error("integrator.method", method, "one of " + ", ".join(repr(m) for m in METHODS))
    cls = METHODS[method]
    mine = dict(params_of(cls))
    for k in integ:
        if k not in mine and k not in ("method", "t_sample"):
            hint = " (fixed step: set dt)" if method == "rk4" else " (set rtol, atol)"
            ctx.range_error(f"integrator.{k}", integ[k], f"omitted with method={method!r}{hint}")
    kw = {k: _read_param(ctx, f"integrator.{k}", p, integ[k]) for k, p in mine.items() if k in integ}
    try:
        return method, cls(**kw), kw
    except ValidationError as e:
        ctx.from_validation(e, {k: f"integrator.{k}" for k in mine})


@dataclass(frozen=True)
class RunSpec:
    """A scenario file, validated: the :class:`Scenario` plus how to simulate it.

    ``simulate_kwargs()`` are the keyword arguments of :func:`encircle.simulate`.
    """

    scenario: Scenario
    t_end: float = 150.0
    method: str = "adaptive"
    t_sample: object = None
    initial_spec: InitialSpec | None = None
    data: dict = field(default_factory=dict, repr=False)
    #: the method's parameters given in the file (``integrator.rtol``, ...)
    options: dict = field(default_factory=dict)

    @property
    def dt(self) -> float | None:
        """``integrator.dt`` as given (None: the method's default)."""
        return self.options.get("dt")

    @property
    def rtol(self) -> float | None:
        """``integrator.rtol`` as given (None: the method's default)."""
        return self.options.get("rtol")

    @property
    def atol(self) -> float | tuple | None:
        """``integrator.atol`` as given (None: the method's default)."""
        return self.options.get("atol")

    @property
    def integrator(self) -> object:
        """The integrator object (:mod:`encircle.engine.methods`)."""
        return METHODS[self.method](**self.options)

    def group_key(self) -> str:
        """Runs with equal keys can share one batched ``simulate_many`` call."""
        return canonical_json({"t_end": self.t_end, "method": self.method,
                               "options": self.options, "t_sample": self.t_sample})

    def simulate_kwargs(self) -> dict:
        return dict(t_end=self.t_end, method=self.integrator, t_sample=self.t_sample)

    def simulate(self, parallel: bool = True) -> Result:
        """Run it: :func:`encircle.simulate` with this file's horizon and integrator."""
        from .simulation import simulate

        return simulate(self.scenario, parallel=parallel, **self.simulate_kwargs())


def scenario_from_dict(data: dict, file: str | os.PathLike = "<scenario>",
                       base_dir: str | os.PathLike = ".", prefix: str = "") -> RunSpec:
    """Validate a parsed scenario table and build it (see the module docstring for keys).

    Every section is checked even after one fails (a section that needs a failed one is
    skipped); the :class:`ConfigError` raised is the first problem, and its ``errors``
    lists them all, one line each (``encircle validate`` prints them all).
    """
    ctx = _Ctx(file, prefix)
    errors = _Errors()
    part = errors.part

    if not isinstance(data, dict):
        ctx.type_error("", data, "a table")
    for k in data:
        if k not in SCENARIO_KEYS:
            part(ctx.unknown, k, sorted(SCENARIO_KEYS))
    name = part(lambda: _str(ctx, "name", data.get("name", Path(str(file)).stem)))
    uav = part(_component, ctx, data.get("uav", {}), UAVModel, "uav")
    target = part(_target, ctx, data.get("target", {}), base_dir)
    initial = part(_initial, ctx, data, uav, target, prefix)
    spec = None
    if initial is not _BAD and initial is not None:
        initial, spec = initial
    formation = _BAD if initial is _BAD else part(_formation, ctx, data.get("formation", {}),
                                                  initial.shape[0])
    if spec is not None and spec.relative_to == "slots" and formation is not _BAD:
        initial = draw_initial(spec, target.sample(np.zeros(1))[0][0], uav,
                               offsets=formation.offsets)
    graph = part(_component, ctx, data.get("graph", {}), Graph, "graph")
    controller = part(_controller, ctx, data.get("controller", {}))
    noise = part(_component, ctx, data.get("noise", {}), MeasurementNoise, "noise")
    wind = part(_component, ctx, data.get("wind", {}), Wind, "wind")
    comm = part(_component, ctx, data.get("comm", {}), Comm, "comm")
    fdict = data.get("formation", {})
    faults = part(_faults, ctx, data.get("faults", []),
                  fdict.get("reslot", "none") if isinstance(fdict, dict) else "none")
    obs = part(_observer, ctx, data["observer"]) if "observer" in data else (None, None)
    parts = (name, uav, target, initial, formation, graph, controller, noise, wind, comm, faults,
             obs)
    scen = _BAD
    if not any(x is _BAD for x in parts):
        observer, speeds = obs

        def build():
            try:
                return Scenario(initial=initial, formation=formation, target=target, graph=graph,
                                controller=controller, uav=uav, observer=observer,
                                observer_initial_speed=speeds, noise=noise, wind=wind,
                                comm=comm, faults=faults, name=name)
            except ValidationError as e:
                ctx.from_validation(e, {"observer_initial_speed": "observer.initial_speed"})
        scen = part(build)
    t_end = part(_t_end, ctx, data)
    integ = part(_integrator, ctx, data.get("integrator", {}),
                 None if t_end is _BAD else t_end,
                 None if controller is _BAD else controller)
    if not errors:
        method, meth, kw, t_sample, ts = integ
        from .limits import check_run

        try:
            check_run(scen, t_end, meth, ts)
        except ValidationError as e:
            part(ctx.from_validation, e, _IMAP)
    errors.raise_all()
    return RunSpec(scenario=scen, t_end=t_end, method=method, t_sample=t_sample,
                   initial_spec=spec, data=data, options=kw)


#: a section that failed validation
_BAD = object()


class _Errors:
    """A file's problems, collected section by section so that all are reported at once."""

    def __init__(self):
        self.found: list[ConfigError] = []

    def __bool__(self) -> bool:
        return bool(self.found)

    def part(self, fn, *args):
        """``fn(*args)``, or :data:`_BAD` after recording its ConfigError(s)."""
        try:
            return fn(*args)
        except ConfigError as e:
            self.found.extend(e.errors)
            return _BAD

    def raise_all(self) -> None:
        """Raise the first problem, carrying every one in its ``errors``, if any."""
        if self.found:
            first = self.found[0]
            first.errors = self.found
            raise first

_IMAP = {"method": "integrator.method", "dt": "integrator.dt", "rtol": "integrator.rtol",
         "atol": "integrator.atol", "t_sample": "integrator.t_sample"}


def _initial(ctx, data, uav, target, prefix):
    """-> (initial states (n, 4), InitialSpec or None)."""
    if "initial" not in data:
        ctx.fail("initial", (prefix + "initial") + " is missing: give initial = [[x, y, v, phi], ...] "
                 "or an [initial] table of random states")
    from .limits import MAX_UAVS

    if isinstance(data["initial"], dict):
        spec = _initial_spec(ctx, data["initial"])
        if spec.n > MAX_UAVS:
            ctx.range_error("initial.n", spec.n, f"an integer >= 1 and <= {MAX_UAVS}")
        if uav is _BAD or target is _BAD:  # cannot draw (their errors are reported)
            return _BAD
        _check_speed_range(ctx, spec, uav)
        p0 = target.sample(np.zeros(1))[0][0]
        return draw_initial(spec, p0, uav), spec
    if isinstance(data["initial"], list):
        initial = _mat(ctx, "initial", data["initial"], 4)
        if initial.shape[0] == 0:
            ctx.range_error("initial", [], "at least one row [x, y, v, phi]")
        if initial.shape[0] > MAX_UAVS:
            ctx.range_error("initial", f"{initial.shape[0]} rows", f"at most {MAX_UAVS} rows (UAVs)")
        return initial, None
    ctx.type_error("initial", data["initial"], "a list of rows [x, y, v, phi] or a table")


def _faults(ctx, entries, reslot):
    """``[[faults]]`` entries (``uav``, ``t``, ``kind``) and ``formation.reslot``."""
    from .faults import Fault, Faults

    if not isinstance(entries, list) or not all(isinstance(e, dict) for e in entries):
        ctx.type_error("faults", entries, "a list of tables [[faults]] with uav, t, kind")
    out = []
    for k, e in enumerate(entries):
        _keys(ctx, e, ("uav", "t", "kind"), f"faults[{k}]")
        for key in ("uav", "t"):
            if key not in e:
                ctx.fail(f"faults[{k}].{key}", f"faults[{k}].{key} is missing")
        try:
            out.append(Fault(uav=e["uav"], t=e["t"], kind=e.get("kind", "drop")))
        except ValidationError as err:
            ctx.from_validation(err, {"faults.uav": f"faults[{k}].uav",
                                      "faults.t": f"faults[{k}].t",
                                      "faults.kind": f"faults[{k}].kind"})
    try:
        return Faults(faults=tuple(out), reslot=reslot)
    except ValidationError as err:
        ctx.from_validation(err)


def _formation(ctx, fd, n):
    """``[formation]``: a polygon (``delta``, ``angles``), explicit ``offsets``, or a large
    formation of given ``spacing``: ``kind = "lattice"`` (hexagonal-lattice disc) or
    ``kind = "rings"`` (concentric rings, optional ``first_radius``)."""
    if isinstance(fd, dict) and fd.get("kind", "polygon") != "polygon":
        kind = _str(ctx, "formation.kind", fd["kind"])
        if kind not in ("lattice", "rings"):
            ctx.range_error("formation.kind", kind, "one of 'polygon', 'lattice', 'rings'")
        _keys(ctx, fd, ("kind", "spacing", "reslot") + (("first_radius",) if kind == "rings"
                                                          else ()), "formation")
        if "spacing" not in fd:
            ctx.fail("formation.spacing", f"formation.spacing is missing: a {kind} formation "
                     "needs the distance between slots, m")
        kw = {"spacing": _num(ctx, "formation.spacing", fd["spacing"])}
        if "first_radius" in fd:
            kw["first_radius"] = _num(ctx, "formation.first_radius", fd["first_radius"])
        try:
            return getattr(Formation, kind)(n, **kw)
        except ValidationError as e:
            ctx.from_validation(e)
    _keys(ctx, fd, ("kind", "delta", "angles", "offsets", "reslot"), "formation")
    fkw = {}
    if "delta" in fd:
        fkw["delta"] = _num(ctx, "formation.delta", fd["delta"])
    if "angles" in fd:
        fkw["angles"] = _vec(ctx, "formation.angles", fd["angles"])
    if "offsets" in fd:
        if "delta" in fd:
            ctx.range_error("formation.delta", fd["delta"], "omitted when formation.offsets is given")
        fkw["offsets"] = _mat(ctx, "formation.offsets", fd["offsets"], 2)
    try:
        return Formation(n=n, **fkw)
    except ValidationError as e:
        ctx.from_validation(e)


def _t_end(ctx, data):
    from .limits import MAX_T_END

    t_end = _num(ctx, "t_end", data.get("t_end", 150.0))
    if not (t_end > 0 and math.isfinite(t_end)):
        ctx.range_error("t_end", t_end, "a finite number > 0")
    if not t_end <= MAX_T_END:
        ctx.range_error("t_end", t_end, f"a finite number > 0 and <= {MAX_T_END:g} s")
    return t_end


def _integrator(ctx, integ, t_end, controller):
    """-> (method name, method object, its parameters as given, t_sample as given, output
    times)."""
    method, meth, kw = _method(ctx, integ)
    t_sample = None
    if "t_sample" in integ:
        ts = integ["t_sample"]
        t_sample = _num(ctx, "integrator.t_sample", ts) if not isinstance(ts, list) else \
            _vec(ctx, "integrator.t_sample", ts)
    from .simulation import sample_times

    try:
        if controller is not None:
            meth.check_sample_period(controller.sample_period)
        ts = sample_times(t_end, t_sample) if t_end is not None else None
    except ValidationError as e:
        ctx.from_validation(e, _IMAP)
    return method, meth, kw, t_sample, ts


def resolve_scenario_dict(data: dict, file: str | os.PathLike, base_dir: str | os.PathLike,
                          prefix: str = "") -> dict:
    """A copy of a scenario table that no longer depends on its file's location: a recorded
    target's CSV file is read and inlined as ``times`` and ``positions``."""
    ctx = _Ctx(file, prefix)
    out = copy.deepcopy(data)
    tgt = out.get("target")
    if isinstance(tgt, dict) and tgt.get("kind") == "recorded" and "file" in tgt:
        if "times" in tgt or "positions" in tgt:
            ctx.range_error("target.file", tgt["file"], "omitted when target.times and "
                            "target.positions are given")
        times, pos = read_track(ctx, _str(ctx, "target.file", tgt["file"]), base_dir)
        out["target"] = {"kind": "recorded", "times": times.tolist(), "positions": pos.tolist()}
    return out


def load_scenario(path: str | os.PathLike, overrides: Iterable[str] = ()) -> RunSpec:
    """Read and validate a scenario file; ``overrides`` are ``KEY=VALUE`` strings (``--set``)."""
    data = read_toml(path)
    if is_sweep_data(data):
        raise ConfigError(path, "is a sweep file (it has a [sweep], [grid] or [random] table): "
                          "use encircle sweep")
    data = deep_merge(data, parse_overrides(overrides))
    return scenario_from_dict(data, file=path, base_dir=Path(path).parent)


def canonical_json(obj: object) -> str:
    """A deterministic JSON text of a TOML-like value (used for hashing definitions)."""
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), default=_json_default)


def _json_default(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.generic):
        return o.item()
    if hasattr(o, "isoformat"):
        return o.isoformat()
    raise TypeError(f"not JSON-able: {type(o).__name__}")
