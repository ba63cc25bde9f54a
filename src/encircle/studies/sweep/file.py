"""Sweep files -> a validated :class:`Sweep`: a base scenario, a grid over any of its fields
and/or random initial states.

:func:`load_sweep` reads a sweep file (every grid point is built, so every value is
checked) into a :class:`Sweep`, whose :attr:`~Sweep.definition` holds everything that
determines the runs' results and whose hash is its store's identity
(:mod:`encircle.studies.sweep.store`). Every section, key and the numbering of runs and
seeds is documented in the user guide, :doc:`/formats/sweep`.
"""

from __future__ import annotations

import itertools
import json
import math
import os
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from encircle._version import __version__
from encircle.engine import fingerprint
from encircle.io.canonical import canonical_json
from encircle.io.checking import (
    BAD,
    ConfigError,
    Context,
    Problems,
    check_keys,
    is_number,
    read_int,
    read_number,
    read_str,
)
from encircle.io.frames import WIND_FROM_KEYS
from encircle.io.initial import INITIAL_KEYS
from encircle.io.overrides import apply_unsets, deep_merge, parse_overrides
from encircle.io.scenario_file import (
    SCENARIO_KEYS,
    RunSpec,
    apply_scenario_changes,
    is_sweep_data,
    read_scenario_changes,
    resolve_scenario_dict,
    scenario_from_dict,
)
from encircle.io.sections import INTEGRATOR_KEYS, RANDOM_FAULT_KEYS
from encircle.io.target_table import TARGET_KEYS, is_plugin_kind, plugin_keys, target_class
from encircle.io.tomlio import read_toml
from encircle.model.limits import MAX_GRID_POINTS, MAX_RUNS
from encircle.model.registry import sweep_keys
from encircle.studies.sweep.plan import (FORMAT, Plan, definition_hash, grid_path, plan_for,
                                         point_dict)

if TYPE_CHECKING:  # annotations only
    import pandas

__all__ = ["Sweep", "load_sweep", "sweep_from_dict", "check_grid_key", "SWEEP_KEYS",
           "GRID_SECOND"]

#: the keys of the [sweep] table
SWEEP_KEYS = ("name", "base", "chunk_size", "save_results", "convergence_threshold")
#: the sections a grid key may name -> the keys of each a grid may vary
GRID_SECOND = {
    "formation": ("kind", "delta", "angles", "offsets", "spacing", "first_radius", "stagger",
                  "orbit_rate"),
    "target": tuple(sorted({"kind", *itertools.chain(*TARGET_KEYS.values())})),
    "graph": sweep_keys("graph"),
    "controller": ("law", *sweep_keys("controller")),
    "uav": sweep_keys("uav"),
    "observer": ("kind", *sweep_keys("observer"), "name", "initial_speed"),
    "noise": sweep_keys("noise"),
    "wind": (*sweep_keys("wind"), *WIND_FROM_KEYS),  # speed, from: a wind direction swept
    "comm": sweep_keys("comm"),
    "safety": sweep_keys("safety"),
    "integrator": INTEGRATOR_KEYS,
    "initial": INITIAL_KEYS,
    "random_faults": tuple(RANDOM_FAULT_KEYS),
}


@dataclass(frozen=True)
class Sweep:
    """A validated sweep file.

    Attributes
    ----------
    file : str
    name : str
    definition : dict
        Everything that determines the runs' results, self-contained (JSON-able; recorded
        tracks inlined): ``scenario`` (the base with the file's overrides and the random
        table folded into ``initial``), ``grid`` (``[key, values]`` pairs in file order),
        ``count``, ``random``, ``threshold``, ``name``, encircle's version, store format.
    hash : str
        SHA-256 of the canonical JSON of ``definition``: the store's identity.
    chunk_size : int
    save_results : bool
    """

    file: str
    name: str
    definition: dict
    hash: str
    chunk_size: int = 50
    save_results: bool = False

    @property
    def _plan(self) -> Plan:
        return plan_for(self.definition, self.hash)

    @property
    def n_runs(self) -> int:
        return self._plan.n_runs

    @property
    def n_points(self) -> int:
        return self._plan.n_points

    @property
    def count(self) -> int:
        """Random draws per grid point (1 without random initial states)."""
        return self._plan.count

    @property
    def grid_keys(self) -> list[str]:
        return [k for k, _ in self._plan.grid]

    def run_spec(self, run: int) -> RunSpec:
        """Rebuild run ``run`` alone: its scenario and how to simulate it."""
        return self._plan.run_spec(run)

    def parameters(self) -> "pandas.DataFrame":
        """A DataFrame, one row per run in run order: ``run, point, [sample, seed], <grid
        keys>, [n]`` (columns derived from the definition alone)."""
        import pandas as pd

        return pd.DataFrame(self.parameter_columns())

    def parameter_columns(self) -> dict:
        """:meth:`parameters` as a dict of numpy columns (the first columns of the summary)."""
        plan = self._plan
        N, C = plan.n_runs, plan.count
        runs = np.arange(N, dtype=np.int64)
        cols = {"run": runs, "point": runs // C}
        specs = [plan.point_spec(p) for p in range(plan.n_points)]
        if specs[0].initial_spec is not None:  # random initial states (at every point)
            cols["sample"] = np.array([plan.sample_of(int(r)) for r in range(C)] * plan.n_points,
                                      dtype=np.int64)
            cols["seed"] = np.repeat([s.initial_spec.seed for s in specs], C).astype(np.int64)
        for j, (key, vals) in enumerate(plan.grid):
            col = _column(vals)
            reps = int(np.prod(plan.shape[j + 1:])) * C
            tiles = int(np.prod(plan.shape[:j]))
            cols[key] = np.tile(np.repeat(col, reps), tiles)
        if "n" not in cols and "initial.n" not in cols:
            cols["n"] = np.repeat([s.scenario.n for s in specs], C).astype(np.int64)
        return cols

    def describe(self) -> str:
        grid = " x ".join(f"{len(v)} {k}" for k, v in self._plan.grid) or "1 point"
        return (f"sweep {self.name!r}: {self.n_runs} runs = {grid} x {self.count} draw(s), "
                f"chunks of {self.chunk_size}, hash {self.hash[:12]}")


def _column(vals):
    if all(isinstance(v, bool) for v in vals):
        return np.array(vals, dtype=bool)
    if all(is_number(v) for v in vals):
        if all(isinstance(v, int) for v in vals):
            return np.array(vals, dtype=np.int64)
        return np.array(vals, dtype=np.float64)
    if all(isinstance(v, str) for v in vals):
        return np.array(vals, dtype=object)
    return np.array([canonical_json(v) for v in vals], dtype=object)


def load_sweep(path: str | os.PathLike, overrides: Iterable[str] = (), chunk_size: int | None = None,
               save_results: bool | None = None, unset: Iterable[str] = ()) -> Sweep:
    """Read and validate a sweep file (every grid point is built, so every value is checked).

    ``overrides`` are ``KEY=VALUE`` strings applied to the file (``--set``), after the keys
    ``unset`` are taken out of it (``--unset``; a key under ``scenario.`` is taken out of
    the base scenario too: added to ``[scenario] unset``); ``chunk_size`` and
    ``save_results`` override the ``[sweep]`` table. Every section is checked even after
    one fails; the :class:`~encircle.io.checking.ConfigError` raised is the first problem
    and its ``errors`` lists them all.
    """
    data = apply_unsets(read_toml(path), unset, str(path), patches=[("scenario",)])
    data = deep_merge(data, parse_overrides(overrides))
    path = Path(path)
    return sweep_from_dict(data, path, chunk_size=chunk_size, save_results=save_results)


def sweep_from_dict(data: dict, path: str | os.PathLike, chunk_size: int | None = None,
                    save_results: bool | None = None) -> Sweep:
    """Validate a parsed sweep file as if read from ``path`` (relative file names resolve
    against its directory, errors name it, the default name is its stem); see
    :func:`load_sweep`."""
    path = Path(path)
    file = str(path)
    ctx = Context(file)
    if not is_sweep_data(data):
        raise ConfigError(file, "is a scenario file, not a sweep (a sweep has a [sweep], [grid] "
                          "or [random] table): use encircle run")
    errors = Problems()
    part = errors.part

    for k in data:
        if k not in ("sweep", "scenario", "grid", "random"):
            hint = " (scenario keys go under [scenario])" if k in SCENARIO_KEYS else ""
            part(ctx.fail, k, f"unknown key {k}: allowed here: grid, random, scenario, sweep{hint}")
    head = part(_sweep_table, ctx, data.get("sweep", {}), path, chunk_size, save_results)
    name = head[0] if head is not BAD else path.stem
    base = part(_base, ctx, data.get("sweep", {}), path) if isinstance(data.get("sweep", {}), dict) \
        else BAD
    merged, rnd, count = BAD, data.get("random"), 1
    if base is not BAD:
        merged = part(_merged, ctx, data, base, path, name)
    if merged is not BAD:
        rc = part(_random, ctx, rnd, merged)
        if rc is not BAD:
            count = rc
            part(_build, ctx, merged, "scenario.", rnd is not None)
        else:
            merged = BAD
    if errors:  # the base must build before grid values can be checked on it
        merged = BAD

    grid_t = data.get("grid", {})
    grid = []
    if not isinstance(grid_t, dict):
        part(ctx.type_error, "grid", grid_t, "a table of key = [values]")
        grid_t = {}
    seen: dict[tuple, str] = {}
    n_points = 1
    for key, vals, spelled in _flatten_grid(grid_t):
        gkey = f'grid."{key}"' if "." in key else f"grid.{key}"
        g = part(_grid_values, ctx, gkey, key, vals, merged, seen, rnd is not None, spelled)
        if g is not BAD:
            grid.append([key, g])
            n_points *= len(g)
    if not errors:
        part(_check_sizes, ctx, n_points, count)
    errors.raise_all()
    cs, save, thr = head[1:]

    definition = {"format": FORMAT, "encircle": __version__, "engine": fingerprint(),
                  "name": name, "scenario": merged,
                  "grid": grid, "count": count, "random": rnd is not None, "threshold": thr}
    definition = json.loads(canonical_json(definition))  # plain JSON types, fixed forever
    sweep = Sweep(file=file, name=name, definition=definition, hash=definition_hash(definition),
                  chunk_size=cs, save_results=save)
    plan = sweep._plan
    for p in range(plan.n_points):  # every combination (interactions such as v_min < v_max)
        try:
            plan.point_spec(p, file=file)
        except ConfigError as e:
            vals = ", ".join(f"{k} = {_short(v)}" for (k, _), v in zip(plan.grid, plan.point_values(p)))
            raise ConfigError(file, f"grid point {p} ({vals}): {_as_written(e, '', rnd is not None)}") from None
    return sweep


def _sweep_table(ctx, sw, path, chunk_size, save_results):
    """The [sweep] table -> (name, chunk_size, save_results, convergence_threshold)."""
    check_keys(ctx, sw, SWEEP_KEYS, "sweep")
    name = read_str(ctx, "sweep.name", sw.get("name", path.stem))
    cs = chunk_size if chunk_size is not None else read_int(ctx, "sweep.chunk_size", sw.get("chunk_size", 50))
    if isinstance(cs, bool) or not isinstance(cs, int) or cs < 1:
        ctx.range_error("sweep.chunk_size", cs, "an integer >= 1")
    if cs > MAX_RUNS:
        ctx.range_error("sweep.chunk_size", cs, f"an integer >= 1 and <= {MAX_RUNS}")
    save = save_results if save_results is not None else sw.get("save_results", False)
    if not isinstance(save, bool):
        ctx.type_error("sweep.save_results", save, "true or false")
    thr = read_number(ctx, "sweep.convergence_threshold", sw.get("convergence_threshold", 1.0))
    if not (thr > 0 and math.isfinite(thr)):
        ctx.range_error("sweep.convergence_threshold", thr, "a finite number > 0")
    return name, cs, save, thr


def _base(ctx, sw, path):
    """The base scenario file, validated on its own (its errors name it), as a dict."""
    if "base" not in sw:
        return {}
    bname = read_str(ctx, "sweep.base", sw["base"])
    bpath = Path(bname) if Path(bname).is_absolute() else path.parent / bname
    if not bpath.is_file():
        ctx.range_error("sweep.base", bname, f"an existing scenario file ({bpath} "
                        f"{'is a directory' if bpath.is_dir() else 'not found'})")
    bdata = read_toml(bpath)
    if is_sweep_data(bdata):
        ctx.range_error("sweep.base", bname, "a scenario file, not a sweep file")
    scenario_from_dict(bdata, file=str(bpath), base_dir=bpath.parent)
    return resolve_scenario_dict(bdata, str(bpath), bpath.parent)


def _merged(ctx, data, base, path, name):
    """[scenario] on top of the base: its ``unset`` keys taken out of the base, then its
    keys merged in (:func:`~encircle.io.scenario_file.read_scenario_changes`)."""
    unset, over = read_scenario_changes(ctx, data.get("scenario", {}), "scenario")
    over = resolve_scenario_dict(over, ctx.file, path.parent, prefix="scenario.")
    merged = apply_scenario_changes(base, unset, over)
    merged.setdefault("name", name)
    return merged


def _random(ctx, rnd, merged):
    """Fold the [random] table into ``merged["initial"]``; returns the draws per point."""
    count = 1
    if rnd is not None:
        if not isinstance(rnd, dict):
            ctx.type_error("random", rnd, "a table")
        check_keys(ctx, rnd, ("count",) + tuple(k for k in INITIAL_KEYS if k != "sample"), "random")
        if "count" not in rnd:
            ctx.fail("random.count", "random.count is missing: how many random draws per grid point")
        count = read_int(ctx, "random.count", rnd["count"])
        if count < 1:
            ctx.range_error("random.count", count, "an integer >= 1")
        if count > MAX_RUNS:
            ctx.range_error("random.count", count, f"an integer >= 1 and <= {MAX_RUNS} "
                                                   "(runs of one sweep)")
        init = {k: v for k, v in rnd.items() if k != "count"}
        if "n" not in init:
            old = merged.get("initial")
            if isinstance(old, list):
                init["n"] = len(old)
            elif isinstance(old, dict) and "n" in old:
                init["n"] = old["n"]
            else:
                ctx.fail("random.n", "random.n is missing (the base scenario gives no number of UAVs)")
        merged["initial"] = init
    # the whole base must build (errors name this file and the [scenario]/[random] keys)
    if "initial" not in merged:
        ctx.fail("scenario.initial", "scenario.initial is missing: give sweep.base, "
                 "[scenario] initial states, or a [random] table")
    return count


def _grid_values(ctx, gkey, key, vals, merged, seen, from_random, spelled):
    """One grid key: its spelling, its values (each checked on the base when it built)."""
    check_grid_key(ctx, gkey, key, merged if merged is not BAD else None)
    path = grid_path(key)
    if path in seen:
        ctx.fail(gkey, f"{spelled} repeats {seen[path]} (one key written twice): give each grid "
                       "key once")
    seen[path] = spelled
    if isinstance(vals, dict) and set(vals) == {"linspace"}:
        vals = _linspace(ctx, gkey, vals["linspace"])
    if not isinstance(vals, list):
        ctx.type_error(gkey, vals, "a list of values (or {linspace = [start, stop, num]})")
    if len(vals) == 0:
        ctx.fail(gkey, f"{gkey} = [] has no values: a grid key needs at least one")
    if len(vals) > MAX_GRID_POINTS:
        ctx.fail(gkey, f"{gkey} has {len(vals)} values: at most {MAX_GRID_POINTS} per key")
    if merged is BAD:
        return vals
    for i, v in enumerate(vals):
        try:
            scenario_from_dict(point_dict(merged, [(key, vals)], (v,)), file=ctx.file, base_dir=".")
        except ConfigError as e:
            msg = _as_written(e, "", from_random)
            raise ConfigError(ctx.file, f"{gkey}[{i}] = {_short(v)}: {msg}", gkey) from None
    return vals


def _check_sizes(ctx, n_points, count):
    """Grid points and runs against the limits, before anything is built or allocated."""
    if n_points > MAX_GRID_POINTS:
        ctx.fail("grid", f"grid has {n_points} points (the product of the value counts): at most "
                         f"{MAX_GRID_POINTS}; use fewer values per key, or several sweeps")
    if n_points * count > MAX_RUNS:
        ctx.fail("random.count", f"random.count = {count} gives {n_points} x {count} = "
                                 f"{n_points * count} runs: at most {MAX_RUNS} per sweep; lower "
                                 "random.count or use fewer grid values")


def _flatten_grid(table: dict, prefix: str = "", spelled: str = "grid."):
    """``controller.tau = [...]`` written unquoted is a nested TOML table: flatten it back to
    dotted keys, in file order (a grid value is a list, never a table, except linspace)."""
    for k, v in table.items():
        key = prefix + k
        if isinstance(v, dict) and set(v) != {"linspace"}:
            yield from _flatten_grid(v, key + ".", spelled + _spell(k) + ".")
        else:
            yield key, v, spelled + _spell(k)


def _spell(k: str) -> str:
    return f'"{k}"' if "." in k or not k.replace("_", "").isalnum() else k


def _short(v) -> str:
    s = canonical_json(v) if isinstance(v, (dict, list)) else repr(v)
    return s if len(s) <= 60 else s[:57] + "..."


def _linspace(ctx, key, a):
    if not (isinstance(a, list) and len(a) == 3 and is_number(a[0]) and is_number(a[1])
            and isinstance(a[2], int) and not isinstance(a[2], bool)):
        ctx.type_error(key + ".linspace", a, "[start, stop, num] with an integer num")
    if not (math.isfinite(a[0]) and math.isfinite(a[1])):
        ctx.range_error(key + ".linspace", a, "[start, stop, num] with finite start and stop")
    if a[2] < 1:
        ctx.fail(key, f"{key}.linspace = {a!r} has no points: num must be >= 1")
    if a[2] > MAX_GRID_POINTS:
        ctx.fail(key, f"{key}.linspace = {a!r} has too many points: num must be <= {MAX_GRID_POINTS}")
    return [float(x) for x in np.linspace(a[0], a[1], a[2])]


def check_grid_key(ctx: Context, gkey: str, key: str, merged: dict | None) -> None:
    """``key`` (spelled ``gkey`` in the file) must be a scenario key path a grid can vary
    (of a target motion of the user's module in ``merged``, the base if it built: its
    keyword arguments); a key of ``initial`` needs random initial states in ``merged``."""
    path = grid_path(key)
    top = path[0]
    second = GRID_SECOND.get(top)
    tgt = (merged or {}).get("target")
    if top == "target" and isinstance(tgt, dict) and isinstance(tgt.get("kind"), str) \
            and is_plugin_kind(tgt["kind"]):
        # a target motion of the user's: its own keyword arguments (any, for **kwargs)
        keys = plugin_keys(target_class(ctx, tgt["kind"]))
        second = ("kind", *keys) if keys is not None else tuple(path[1:2])
    if top not in SCENARIO_KEYS or len(path) > 2 or (len(path) == 2 and second is None) \
            or (len(path) == 2 and path[1] not in second):
        ctx.fail(gkey, f"unknown key {gkey}: a grid key is a scenario key path such as "
                       "controller.tau, graph.R, uav.v_max, formation.delta, t_end, n")
    if top == "initial" and len(path) == 2 and merged is not None \
            and not isinstance(merged.get("initial"), dict):
        ctx.fail(gkey, f"{gkey} needs random initial states (a [random] table, or an [initial] "
                       "table in the base scenario): a list of initial rows has a fixed length")


def _as_written(e: ConfigError, prefix: str, from_random: bool) -> str:
    """The message of ``e`` with [random] keys spelled as in the sweep file."""
    msg = e.message
    if from_random and e.key and e.key.startswith(prefix + "initial."):
        msg = msg.replace(prefix + "initial.", "random.")
    return msg


def _build(ctx, merged, prefix, from_random):
    try:
        scenario_from_dict(merged, file=ctx.file, base_dir=".", prefix=prefix)
    except ConfigError as e:
        errs = [ConfigError(ctx.file, _as_written(x, prefix, from_random), x.key) for x in e.errors]
        errs[0].errors = errs
        raise errs[0] from None
