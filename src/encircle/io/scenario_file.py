"""Scenario files (TOML) -> validated objects: :func:`load_scenario` reads one into a
:class:`RunSpec` (the :class:`~encircle.model.scenario.Scenario` plus how to simulate it).

A file is read once, checked key by key (unknown keys and wrong types are errors), and every
value is passed through the same constructors the Python API uses (:class:`Scenario`,
:class:`~encircle.model.laws.FractionalPower`, ...), so a file can express nothing the API
would reject. Every problem is a :class:`~encircle.io.checking.ConfigError` whose message is
one line naming the file, the key path, the bad value and what is allowed::

    paper-A.toml: controller.tau = -0.7 is out of range: must be a finite number > -0.5

Every section and key, with units, defaults and allowed values, is documented in the user
guide, :doc:`/formats/scenario`; sweep, tune and robustness files are described next to it
(:doc:`/formats/index`).
"""

from __future__ import annotations

import copy
import os
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from encircle.errors import ValidationError
from encircle.io.canonical import canonical_json
from encircle.io.checking import BAD, ConfigError, Context, Problems, is_number, read_str
from encircle.io.frames import FRAME_KEYS, WIND_FROM_KEYS, read_frame, read_wind_table
from encircle.io.initial import INITIAL_KEYS, InitialSpec, draw_initial, read_initial
from encircle.io.overrides import apply_unsets, deep_merge, parse_overrides, remove_path
from encircle.io.sections import (
    FORMATION_KEYS,
    INTEGRATOR_FIELDS,
    INTEGRATOR_KEYS,
    OBSERVER_KEYS,
    read_component,
    read_controller,
    read_faults,
    read_formation,
    read_integrator,
    read_observer,
    read_t_end,
)
from encircle.io.target_table import read_target, read_track
from encircle.io.tomlio import read_toml
from encircle.model.comm import Comm
from encircle.model.dynamics import UAVModel
from encircle.model.graph import Graph
from encircle.model.integrator import METHODS
from encircle.model.limits import check_run
from encircle.model.parameters import params_of
from encircle.model.registry import sections
from encircle.model.scenario import Scenario
from encircle.model.sensing import MeasurementNoise
from encircle.model.wind import Wind
from encircle.model.safety import Safety

__all__ = [
    "SCENARIO_KEYS",
    "RunSpec",
    "load_scenario",
    "scenario_from_dict",
    "resolve_scenario_dict",
    "is_sweep_data",
    "expand_dotted",
    "read_scenario_changes",
    "apply_scenario_changes",
]

#: the top-level keys of a scenario file
SCENARIO_KEYS = ("name", "t_end", "initial", "formation", "target", "graph", "controller",
                 "uav", "observer", "noise", "wind", "comm", "faults", "random_faults", "safety",
                 "integrator", "frame")


@dataclass(frozen=True)
class RunSpec:
    """A scenario file, validated: the :class:`Scenario` plus how to simulate it.

    ``simulate_kwargs()`` are the keyword arguments of :func:`encircle.simulate`;
    :func:`encircle.simulate_file` runs it.
    """

    scenario: Scenario
    t_end: float = 150.0
    method: str = "adaptive"
    t_sample: object = None
    initial_spec: InitialSpec | None = None
    data: dict = field(default_factory=dict, repr=False)
    #: the method's parameters given in the file (``integrator.rtol``, ...)
    options: dict = field(default_factory=dict)
    #: :func:`encircle.simulate`'s ``lambda2_every`` (``integrator.lambda2_every``)
    lambda2_every: int = 1
    #: :func:`encircle.simulate`'s ``path`` (``integrator.path``)
    path: str = "auto"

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
        """The integrator object (:mod:`encircle.model.integrator`)."""
        return METHODS[self.method](**self.options)

    def group_key(self) -> str:
        """Runs with equal keys can share one batched ``simulate_many`` call."""
        return canonical_json({"t_end": self.t_end, "method": self.method,
                               "options": self.options, "t_sample": self.t_sample,
                               "lambda2_every": self.lambda2_every, "path": self.path})

    def simulate_kwargs(self) -> dict:
        """The keyword arguments of :func:`encircle.simulate` for this file's run (all but
        ``parallel``, how a run is spread over the cores, which changes nothing in it)."""
        return dict(t_end=self.t_end, method=self.integrator, t_sample=self.t_sample,
                    lambda2_every=self.lambda2_every, path=self.path)


def scenario_from_dict(data: dict, file: str | os.PathLike = "<scenario>",
                       base_dir: str | os.PathLike = ".", prefix: str = "") -> RunSpec:
    """Validate a parsed scenario table and build it (the keys: :doc:`/formats/scenario`).

    Every section is checked even after one fails (a section that needs a failed one is
    skipped); the :class:`ConfigError` raised is the first problem, and its ``errors``
    lists them all, one line each (``encircle validate`` prints them all).
    """
    ctx = Context(file, prefix)
    errors = Problems()
    part = errors.part

    if not isinstance(data, dict):
        ctx.type_error("", data, "a table")
    data = expand_dotted(ctx, data)
    for k in data:
        if k not in SCENARIO_KEYS:
            part(ctx.unknown, k, sorted(SCENARIO_KEYS))
    name = part(lambda: read_str(ctx, "name", data.get("name", Path(str(file)).stem)))
    uav = part(read_component, ctx, data.get("uav", {}), UAVModel, "uav")
    frame = part(read_frame, ctx, data.get("frame", {}))  # how headings, lat/lon are given
    target = BAD if frame is BAD else part(read_target, ctx, data.get("target", {}), base_dir,
                                           frame)
    initial = BAD if frame is BAD else part(read_initial, ctx, data, uav, target, prefix, frame)
    spec = None
    if initial is not BAD and initial is not None:
        initial, spec = initial
    formation = BAD if initial is BAD else part(read_formation, ctx, data.get("formation", {}),
                                                initial.shape[0])
    if spec is not None and spec.relative_to == "slots" and formation is not BAD:
        initial = draw_initial(spec, target.sample(np.zeros(1))[0][0], uav,
                               offsets=formation.offsets)
    graph = part(read_component, ctx, data.get("graph", {}), Graph, "graph")
    controller = part(read_controller, ctx, data.get("controller", {}))
    noise = part(read_component, ctx, data.get("noise", {}), MeasurementNoise, "noise")
    wind = part(lambda: read_component(ctx, read_wind_table(ctx, data.get("wind", {})), Wind,
                                       "wind"))
    comm = part(read_component, ctx, data.get("comm", {}), Comm, "comm")
    safety = part(read_component, ctx, data.get("safety", {}), Safety, "safety")
    fdict = data.get("formation", {})
    faults = part(read_faults, ctx, data.get("faults", []),
                  fdict.get("reslot", "none") if isinstance(fdict, dict) else "none",
                  data.get("random_faults"),
                  None if initial is BAD or initial is None else initial.shape[0])
    obs = part(read_observer, ctx, data["observer"]) if "observer" in data else (None, None)
    parts = (name, uav, target, initial, formation, graph, controller, noise, wind, comm, faults,
             obs, safety)
    scen = BAD
    if not any(x is BAD for x in parts):
        observer, speeds = obs

        def build():
            try:
                return Scenario(initial=initial, formation=formation, target=target, graph=graph,
                                controller=controller, uav=uav, observer=observer,
                                observer_initial_speed=speeds, noise=noise, wind=wind,
                                comm=comm, faults=faults, safety=safety, name=name)
            except ValidationError as e:  # each of several (ValidationErrors) on its line
                found = Problems()
                for one in getattr(e, "errors", (e,)):
                    found.part(ctx.from_validation, one,
                               {"observer_initial_speed": "observer.initial_speed"})
                found.raise_all()
        scen = part(build)
    t_end = part(read_t_end, ctx, data)
    rf = data.get("random_faults")
    if isinstance(rf, dict) and isinstance(rf.get("t"), list) and len(rf["t"]) == 2 \
            and t_end is not BAD and is_number(rf["t"][1]) and rf["t"][1] > t_end:
        part(ctx.range_error, "random_faults.t", rf["t"],
             f"within [0, t_end = {t_end:g} s] (a fault strikes within the run)")
    integ = part(read_integrator, ctx, data.get("integrator", {}),
                 None if t_end is BAD else t_end,
                 None if controller is BAD else controller)
    if not errors:
        method, meth, kw, t_sample, ts, engine = integ
        try:
            check_run(scen, t_end, meth, ts)
        except ValidationError as e:  # each field beyond its bound (ValidationErrors) listed
            for one in getattr(e, "errors", (e,)):
                part(ctx.from_validation, one, INTEGRATOR_FIELDS)
    errors.raise_all()
    return RunSpec(scenario=scen, t_end=t_end, method=method, t_sample=t_sample,
                   initial_spec=spec, data=data, options=kw, **engine)


def resolve_scenario_dict(data: dict, file: str | os.PathLike, base_dir: str | os.PathLike,
                          prefix: str = "") -> dict:
    """A copy of a scenario table that no longer depends on its file's location: a recorded
    target's CSV file is read and inlined as ``times`` and ``positions``."""
    ctx = Context(file, prefix)
    out = copy.deepcopy(data)
    tgt = out.get("target")
    if isinstance(tgt, dict) and tgt.get("kind") == "recorded" and "file" in tgt:
        if "times" in tgt or "positions" in tgt or "latlon" in tgt:
            ctx.range_error("target.file", tgt["file"], "omitted when target.times and "
                            "target.positions (or target.latlon) are given")
        frame = read_frame(ctx, out.get("frame", {}))  # lat/lon: inlined in metres
        times, pos = read_track(ctx, read_str(ctx, "target.file", tgt["file"]), base_dir, frame)
        out["target"] = {"kind": "recorded", "times": times.tolist(), "positions": pos.tolist()}
    return out


def is_sweep_data(data: dict) -> bool:
    """Whether a parsed file is a sweep file (it has a ``sweep``, ``grid`` or ``random`` table)."""
    return any(k in data for k in ("sweep", "grid", "random"))


def load_scenario(path: str | os.PathLike, overrides: Iterable[str] = (),
                  unset: Iterable[str] = ()) -> RunSpec:
    """Read and validate a scenario file; ``overrides`` are ``KEY=VALUE`` strings
    (``--set``), ``unset`` keys to take out of the file first (``--unset``)."""
    data = read_toml(path)
    if is_sweep_data(data):
        raise ConfigError(path, "is a sweep file (it has a [sweep], [grid] or [random] table): "
                          "use encircle sweep")
    data = apply_unsets(expand_dotted(Context(path), data), unset, str(path))
    data = deep_merge(data, parse_overrides(overrides))
    return scenario_from_dict(data, file=path, base_dir=Path(path).parent)


def expand_dotted(ctx: Context, table: dict, where: str = "") -> dict:
    """``table`` with its quoted dotted keys as paths: ``"target.speed" = 15.0`` is
    ``target.speed = 15.0``, as in a ``[grid]``, ``[space]`` or ``[axes]`` table. A key
    given both ways is an error naming it (``where``: the table's key path)."""
    if not any("." in k for k in table):
        return table
    out: dict = {}
    for k, v in table.items():
        if "." not in k:
            if k in out:  # a dotted key came first and made it a table
                both = isinstance(v, dict) and isinstance(out[k], dict)
                twice = sorted(set(v) & set(out[k])) if both else []
                if both and not twice:
                    out[k] = {**out[k], **v}
                    continue
                name = f"{where}{k}" + (f".{twice[0]}" if twice else "")
                ctx.fail(name, f"{name} is given twice (once as a quoted dotted key): "
                               "give each key once")
            out[k] = v
            continue
        parts = k.split(".")
        d = out
        for i, p in enumerate(parts[:-1]):
            nxt = d.get(p, {})
            if not isinstance(nxt, dict):
                ctx.fail(where + k, f'{where}"{k}" names a key inside {where}'
                                    f'{".".join(parts[:i + 1])}, which is not a table')
            d[p] = nxt = dict(nxt)  # a copy: the caller's tables stay as they are
            d = nxt
        if parts[-1] in d:
            ctx.fail(where + k, f'{where}"{k}" is given twice (once as a quoted dotted key): '
                                "give each key once")
        d[parts[-1]] = v
    return out


def _section_keys() -> dict:
    """The keys each scenario section can take (None: any, as a target or a law of a
    user's module takes its own)."""
    out: dict = {"formation": tuple(dict.fromkeys(k for ks in FORMATION_KEYS.values() for k in ks)),
                 "target": None, "controller": None, "observer": OBSERVER_KEYS,
                 "integrator": INTEGRATOR_KEYS, "initial": INITIAL_KEYS, "frame": FRAME_KEYS}
    for sec, classes in sections().items():
        out.setdefault(sec, tuple(dict.fromkeys(k for c in classes for k, _ in params_of(c))))
    out["wind"] = (*out.get("wind", ()), *WIND_FROM_KEYS)  # wind.speed, wind.from: io's own
    return out


def read_scenario_changes(ctx: Context, table: object, where: str = "scenario") -> tuple:
    """A ``[scenario]`` table of changes on top of a base (a sweep's, a tune's
    ``[base.scenario]``, a study's) -> ``(keys to unset, the changes)``.

    Its ``unset`` list names keys of the base to take out before the changes apply (so
    ``unset = ["integrator"]`` with an ``integrator`` table replaces the base's whole);
    each is a scenario key path (``"integrator.rtol"``, ``"controller"``). Its quoted
    dotted keys are paths (:func:`expand_dotted`). Errors name ``where``."""
    if not isinstance(table, dict):
        ctx.type_error(where, table, "a table of scenario keys")
    table = expand_dotted(ctx, table, where + ".")
    unset = table.get("unset", [])
    key = f"{where}.unset"
    if not isinstance(unset, list) or not all(isinstance(u, str) for u in unset):
        ctx.type_error(key, unset, 'a list of scenario key paths, e.g. ["integrator.rtol"]')
    known = _section_keys()
    paths = []
    for i, u in enumerate(unset):
        path = tuple(u.split("."))
        top, sub = path[0], known.get(path[0], ())
        if top not in SCENARIO_KEYS or len(path) > 2 or "" in path or (
                len(path) == 2 and sub is not None and path[1] not in sub):
            ctx.fail(f"{key}[{i}]", f"{key}[{i}] = {u!r} is not a scenario key path: must be a "
                     "top-level key (e.g. \"observer\") or a key of a section (e.g. "
                     "\"integrator.rtol\")")
        paths.append(path)
    return paths, {k: v for k, v in table.items() if k != "unset"}


def apply_scenario_changes(base: dict, unset: Iterable[tuple], changes: dict) -> dict:
    """``base`` without the ``unset`` key paths, then ``changes`` on top (:func:`deep_merge`)."""
    out = copy.deepcopy(base)
    for path in unset:
        remove_path(out, path)
    return deep_merge(out, changes)
