"""Sweeps: a base scenario, a grid over any of its fields and/or random initial states, run
in chunks through the batched compiled engine, locally or on a Dask cluster, into a store
that never loses finished work.

Sweep file
----------
::

    [sweep]
    name = "tau-sweep"              # label (default: the file's stem)
    base = "paper-A.toml"           # scenario file to start from, relative to this file
                                    # (optional: the [scenario] table alone may be complete)
    chunk_size = 50                 # runs per chunk: one checkpoint file, one Dask task
    save_results = false            # also write every run's full result (NetCDF)
    convergence_threshold = 1.0     # m, for the convergence_time metric

    [scenario]                      # scenario keys (see encircle.config) on top of the base
    t_end = 60.0
    integrator.rtol = 1e-6

    [grid]                          # dotted scenario key path -> list of values
    "controller.tau" = [-0.2, -0.1, 0.0, 0.1, 0.2]
    "graph.R" = [250.0, 300.0]      # every combination runs (last key varies fastest)
    # "graph.sigma" = {linspace = [5.0, 15.0, 3]}   # = [5.0, 10.0, 15.0]

    [random]                        # random initial states: count draws per grid point
    count = 100
    seed = 0
    x = [-150.0, 150.0]             # keys as in an [initial] table (n, relative_to, x, y,
    y = [-150.0, 150.0]             # v, phi); n defaults to the base scenario's number of
    v = [5.0, 10.0]                 # UAVs
    # phi defaults to uniform on [-pi, pi)

Grid keys (quoted or not: ``controller.tau = [...]`` and ``"controller.tau" = [...]`` are
the same) are the key paths of a scenario file: ``controller.tau``, ``controller.k2``,
``graph.R``, ``graph.sigma``, ``uav.v_max``, ``formation.delta``, ``target.speed``,
``observer``, ``t_end``, ``integrator.rtol``, ``initial.v``, ... A value may be a table
(e.g. ``"target" = [{kind = "paper"}, {kind = "circle", radius = 200.0}]``).
``n`` (short for ``initial.n``) changes the number of UAVs; it needs random initial states
(a ``[random]`` table, or an ``[initial]`` table in the base), since a list of initial rows
has a fixed length, and the formation is rebuilt for each n from ``formation.delta`` (a
base with explicit ``angles`` or ``offsets`` of another length is an error).

Runs and seeds
--------------
Runs are numbered ``run = point * count + sample``: grid points in order, and for each the
``count`` random draws. Draw ``sample`` uses the generator
``default_rng(SeedSequence(seed, spawn_key=(sample,)))`` (= ``SeedSequence(seed).spawn(count)
[sample]``), the same at every grid point (common random numbers: every controller setting
meets the same initial states), and independent of chunking, scheduling and resumption.
:meth:`Sweep.run_spec` rebuilds any one run alone.

Store (``--out DIR``)
---------------------
``manifest.json`` (the sweep's resolved definition, its hash, and the SHA-256 of every
finished chunk), ``chunks/*.parquet`` (one small file per finished chunk: run ids, metrics
and integrator counts), ``results/run-*.nc`` (if ``save_results``), and at the end
``summary.parquet`` and ``summary.csv``: one row per run with its id, grid point, sample,
seed, parameters, every metric (see :data:`encircle.metrics.METRIC_DOCS`) and the
integrator's counts, in run order: ``steps``, ``rejected``, ``rhs_evaluations``, ``limited``
(the step limit was reached, or the sampled motion was faster than ``uav.v_max`` allows)
and ``diverged`` (a state became non-finite: every metric of the run is NaN).

Every file is written to a temporary name and moved into place with ``os.replace`` (atomic
on POSIX), and a chunk file is written only after its runs' result files, so a crash or
``kill -9`` leaves only whole files. Re-running the same command skips the runs found in
``chunks/`` and computes the rest; because runs do not depend on how they were chunked
(the batched engine is bit-identical to single runs), the final table is identical to an
uninterrupted run's. The manifest's hash covers the whole resolved definition (base
scenario, overrides, grid, random spec, inlined recorded tracks, encircle's version): a
store written by a different definition is refused, never mixed (``--overwrite`` discards
it). A chunk is entered in the manifest with its checksum (and those of its runs' result
files) before it is moved into place, and checked on every resume: a damaged chunk or
result file is deleted and its chunk recomputed, with a one-line warning naming it; chunk files the manifest does not vouch for (a removed manifest, files
copied in from elsewhere) are never adopted: the store is refused (``--overwrite`` discards
it). A lock file keeps two processes from writing one store.

Execution
---------
Locally (default), with several chunks, a pool of worker processes (one per available core,
``--workers N``; started by ``fork`` on Linux) runs whole chunks, each through
:func:`encircle.simulate_many` with ``parallel=False``. Processes rather than the batch's
threads (:mod:`encircle.engine.batch`), because a run's post-processing after the compiled loop (building
each run's scenario, the checks of its outputs, the metrics' numpy parts: Python and
single-threaded) is an eighth of the loop's time on the Monte Carlo sweep, and processes
put every core on both. With one worker or one chunk the chunks run
in this process with ``parallel=True`` (the batch's threads over the chunk's runs).

With a Dask scheduler address, each chunk is one task submitted with ``retries``; a worker
that dies mid-task has its task rerun elsewhere by the scheduler. Inside Dask tasks the
engine runs with ``parallel=False``: numba's default (workqueue) threading layer aborts the
process if two threads enter a parallel kernel at once, which multi-threaded workers would
do; parallelism comes from the workers instead. Use one worker process per core with one
thread each (``dask worker ADDRESS --nworkers N --nthreads 1``): the serial kernel holds the
GIL, so extra threads per worker add nothing.

Serial and parallel kernels do identical arithmetic and runs are independent, so results
are identical bit for bit whichever way they ran: in-process, local pool or Dask.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import itertools
import json
import math
import os
import shutil
import sys
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from . import __version__
from .engine import fingerprint
from .progress import Progress
from .schema import sweep_keys
from .limits import MAX_GRID_POINTS, MAX_RUNS
from .config import (_BAD, _Errors, SCENARIO_KEYS, ConfigError, RunSpec, _Ctx, _INITIAL_KEYS, _INTEGRATOR_KEYS,
                     _TARGET_KEYS, _int, _is_num, _keys, _num, _str, canonical_json, deep_merge,
                     draw_initial, is_sweep_data, parse_overrides, read_toml,
                     resolve_scenario_dict, scenario_from_dict)

if TYPE_CHECKING:  # annotations only
    import dask.distributed
    import pandas

__all__ = ["Sweep", "SweepError", "load_sweep", "sweep_from_dict", "run_sweep", "compute_chunk",
           "engine_runs",
           "STAT_COLUMNS", "FORMAT"]

#: store format version (part of the definition hash)
FORMAT = 2

#: integrator counts kept per run, after the metrics
STAT_COLUMNS = ("steps", "rejected", "rhs_evaluations", "limited", "diverged")

_SWEEP_KEYS = ("name", "base", "chunk_size", "save_results", "convergence_threshold")
_GRID_SECOND = {
    "formation": ("kind", "delta", "angles", "offsets", "spacing", "first_radius"),
    "target": tuple(sorted({"kind", *itertools.chain(*_TARGET_KEYS.values())})),
    "graph": sweep_keys("graph"),
    "controller": ("law", *sweep_keys("controller")),
    "uav": sweep_keys("uav"),
    "observer": ("kind", *sweep_keys("observer"), "name", "initial_speed"),
    "noise": sweep_keys("noise"),
    "wind": sweep_keys("wind"),
    "comm": sweep_keys("comm"),
    "integrator": _INTEGRATOR_KEYS,
    "initial": _INITIAL_KEYS,
}


class SweepError(ValueError):
    """A sweep that cannot proceed (store conflict, lock, scheduler, a bad argument):
    one-line message."""


# ---------------------------------------------------------------------------- definition
def _set_path(d: dict, path: tuple, value):
    for p in path[:-1]:
        nxt = d.get(p)
        if not isinstance(nxt, dict):
            nxt = {}
            d[p] = nxt
        d = nxt
    d[path[-1]] = value


def _grid_path(key: str) -> tuple:
    return ("initial", "n") if key == "n" else tuple(key.split("."))


def _point_dict(base: dict, grid, values) -> dict:
    d = json.loads(json.dumps(base))  # cheap deep copy of a JSON-able dict
    for (key, _), v in zip(grid, values):
        path = _grid_path(key)
        if path[0] in ("target", "observer") and len(path) == 1 and isinstance(v, dict) \
                and isinstance(d.get(path[0]), dict):
            # a table of the base's kind merges into it; another kind replaces it (its keys,
            # e.g. a paper target's reading, mean nothing to a circle)
            d = deep_merge(d, {path[0]: v})
        else:
            _set_path(d, path, json.loads(json.dumps(v)))
    return d


class _Plan:
    """Builds any run of a definition; cached per process (Dask workers build it once)."""

    def __init__(self, definition: dict):
        self.d = definition
        self.grid = [tuple(kv) for kv in definition["grid"]]
        self.count = int(definition["count"])
        self.shape = tuple(len(v) for _, v in self.grid)
        self.n_points = int(np.prod(self.shape)) if self.grid else 1
        self.n_runs = self.n_points * self.count
        self._specs: dict[int, RunSpec] = {}
        self._origins: dict[int, np.ndarray] = {}  # each point's target position at t = 0
        self._targets: dict[str, object] = {}

    def point_values(self, p: int) -> tuple:
        idx = np.unravel_index(p, self.shape) if self.grid else ()
        return tuple(vals[i] for (_, vals), i in zip(self.grid, idx))

    def point_spec(self, p: int, file="<sweep>") -> RunSpec:
        spec = self._specs.get(p)
        if spec is None:
            data = _point_dict(self.d["scenario"], self.grid, self.point_values(p))
            spec = scenario_from_dict(data, file=file, base_dir=".")
            key = canonical_json(data.get("target", {}))
            tgt = self._targets.setdefault(key, spec.scenario.target)
            if tgt is not spec.scenario.target:  # share one target table across points
                spec = dataclasses.replace(spec, scenario=spec.scenario.replace(target=tgt))
            if len(self._specs) > 4096:
                self._specs.clear()
                self._origins.clear()
            self._specs[p] = spec
        return spec

    def sample_of(self, run: int) -> int:
        s = run % self.count
        spec0 = self.d["scenario"].get("initial")
        if not self.d.get("random") and isinstance(spec0, dict):
            s += int(spec0.get("sample", 0))  # a base with one fixed random draw
        return s

    def run_spec(self, run: int) -> RunSpec:
        if not 0 <= run < self.n_runs:
            raise IndexError(f"run {run} out of range 0..{self.n_runs - 1}")
        p = run // self.count
        spec = self.point_spec(p)
        scen = spec.scenario
        name = f"{self.d['name']} run {run}"
        if spec.initial_spec is not None:
            p0 = self._origins.get(p)
            if p0 is None:
                p0 = self._origins[p] = scen.target.sample(np.zeros(1))[0][0]
            init = draw_initial(spec.initial_spec, p0, scen.uav, self.sample_of(run),
                                offsets=scen.formation.offsets)
            scen = scen.replace(initial=init, name=name)
        else:
            scen = scen.replace(name=name)
        return dataclasses.replace(spec, scenario=scen, initial_spec=spec.initial_spec)


_PLANS: dict[str, _Plan] = {}


def _plan_for(definition: dict, key: str | None = None) -> _Plan:
    key = key or _definition_hash(definition)
    plan = _PLANS.get(key)
    if plan is None:
        if len(_PLANS) > 8:
            _PLANS.clear()
        plan = _PLANS[key] = _Plan(definition)
    return plan


def _definition_hash(definition: dict) -> str:
    return hashlib.sha256(canonical_json(definition).encode()).hexdigest()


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
    def _plan(self) -> _Plan:
        return _plan_for(self.definition, self.hash)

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

        return pd.DataFrame(self._parameter_columns())

    def _parameter_columns(self) -> dict:
        """:meth:`parameters` as a dict of numpy columns."""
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

    def run(self, out: str | os.PathLike, **kwargs) -> "pandas.DataFrame":
        """:func:`run_sweep` on this sweep; returns the summary DataFrame."""
        return run_sweep(self, out, **kwargs)


def _column(vals):
    if all(isinstance(v, bool) for v in vals):
        return np.array(vals, dtype=bool)
    if all(_is_num(v) for v in vals):
        if all(isinstance(v, int) for v in vals):
            return np.array(vals, dtype=np.int64)
        return np.array(vals, dtype=np.float64)
    if all(isinstance(v, str) for v in vals):
        return np.array(vals, dtype=object)
    return np.array([canonical_json(v) for v in vals], dtype=object)


def load_sweep(path: str | os.PathLike, overrides: Iterable[str] = (), chunk_size: int | None = None,
               save_results: bool | None = None) -> Sweep:
    """Read and validate a sweep file (every grid point is built, so every value is checked).

    ``overrides`` are ``KEY=VALUE`` strings applied to the file (``--set``); ``chunk_size``
    and ``save_results`` override the ``[sweep]`` table. Every section is checked even
    after one fails; the :class:`~encircle.config.ConfigError` raised is the first problem
    and its ``errors`` lists them all.
    """
    data = deep_merge(read_toml(path), parse_overrides(overrides))
    path = Path(path)
    return sweep_from_dict(data, path, chunk_size=chunk_size, save_results=save_results)


def sweep_from_dict(data: dict, path: str | os.PathLike, chunk_size: int | None = None,
                    save_results: bool | None = None) -> Sweep:
    """Validate a parsed sweep file as if read from ``path`` (relative file names resolve
    against its directory, errors name it, the default name is its stem); see
    :func:`load_sweep`."""
    path = Path(path)
    file = str(path)
    ctx = _Ctx(file)
    if not is_sweep_data(data):
        raise ConfigError(file, "is a scenario file, not a sweep (a sweep has a [sweep], [grid] "
                          "or [random] table): use encircle run")
    errors = _Errors()
    part = errors.part

    for k in data:
        if k not in ("sweep", "scenario", "grid", "random"):
            hint = " (scenario keys go under [scenario])" if k in SCENARIO_KEYS else ""
            part(ctx.fail, k, f"unknown key {k}: allowed here: grid, random, scenario, sweep{hint}")
    head = part(_sweep_table, ctx, data.get("sweep", {}), path, chunk_size, save_results)
    name = head[0] if head is not _BAD else path.stem
    base = part(_base, ctx, data.get("sweep", {}), path) if isinstance(data.get("sweep", {}), dict) \
        else _BAD
    merged, rnd, count = _BAD, data.get("random"), 1
    if base is not _BAD:
        merged = part(_merged, ctx, data, base, path, name)
    if merged is not _BAD:
        rc = part(_random, ctx, rnd, merged)
        if rc is not _BAD:
            count = rc
            part(_build, ctx, merged, "scenario.", rnd is not None)
        else:
            merged = _BAD
    if errors:  # the base must build before grid values can be checked on it
        merged = _BAD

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
        if g is not _BAD:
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
    sweep = Sweep(file=file, name=name, definition=definition, hash=_definition_hash(definition),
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
    _keys(ctx, sw, _SWEEP_KEYS, "sweep")
    name = _str(ctx, "sweep.name", sw.get("name", path.stem))
    cs = chunk_size if chunk_size is not None else _int(ctx, "sweep.chunk_size", sw.get("chunk_size", 50))
    if isinstance(cs, bool) or not isinstance(cs, int) or cs < 1:
        ctx.range_error("sweep.chunk_size", cs, "an integer >= 1")
    if cs > MAX_RUNS:
        ctx.range_error("sweep.chunk_size", cs, f"an integer >= 1 and <= {MAX_RUNS}")
    save = save_results if save_results is not None else sw.get("save_results", False)
    if not isinstance(save, bool):
        ctx.type_error("sweep.save_results", save, "true or false")
    thr = _num(ctx, "sweep.convergence_threshold", sw.get("convergence_threshold", 1.0))
    if not (thr > 0 and math.isfinite(thr)):
        ctx.range_error("sweep.convergence_threshold", thr, "a finite number > 0")
    return name, cs, save, thr


def _base(ctx, sw, path):
    """The base scenario file, validated on its own (its errors name it), as a dict."""
    if "base" not in sw:
        return {}
    bname = _str(ctx, "sweep.base", sw["base"])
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
    """[scenario] on top of the base."""
    over = data.get("scenario", {})
    if not isinstance(over, dict):
        ctx.type_error("scenario", over, "a table")
    over = resolve_scenario_dict(over, ctx.file, path.parent, prefix="scenario.")
    merged = deep_merge(base, over)
    merged.setdefault("name", name)
    return merged


def _random(ctx, rnd, merged):
    """Fold the [random] table into ``merged["initial"]``; returns the draws per point."""
    count = 1
    if rnd is not None:
        if not isinstance(rnd, dict):
            ctx.type_error("random", rnd, "a table")
        _keys(ctx, rnd, ("count",) + tuple(k for k in _INITIAL_KEYS if k != "sample"), "random")
        if "count" not in rnd:
            ctx.fail("random.count", "random.count is missing: how many random draws per grid point")
        count = _int(ctx, "random.count", rnd["count"])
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
    _check_grid_key(ctx, gkey, key, merged if merged is not _BAD else None)
    path = _grid_path(key)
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
    if merged is _BAD:
        return vals
    for i, v in enumerate(vals):
        try:
            scenario_from_dict(_point_dict(merged, [(key, vals)], (v,)), file=ctx.file, base_dir=".")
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
    if not (isinstance(a, list) and len(a) == 3 and _is_num(a[0]) and _is_num(a[1])
            and isinstance(a[2], int) and not isinstance(a[2], bool)):
        ctx.type_error(key + ".linspace", a, "[start, stop, num] with an integer num")
    if not (math.isfinite(a[0]) and math.isfinite(a[1])):
        ctx.range_error(key + ".linspace", a, "[start, stop, num] with finite start and stop")
    if a[2] < 1:
        ctx.fail(key, f"{key}.linspace = {a!r} has no points: num must be >= 1")
    if a[2] > MAX_GRID_POINTS:
        ctx.fail(key, f"{key}.linspace = {a!r} has too many points: num must be <= {MAX_GRID_POINTS}")
    return [float(x) for x in np.linspace(a[0], a[1], a[2])]


def _check_grid_key(ctx, gkey, key, merged):
    path = _grid_path(key)
    top = path[0]
    if top not in SCENARIO_KEYS or len(path) > 2 or (len(path) == 2 and top not in _GRID_SECOND) \
            or (len(path) == 2 and path[1] not in _GRID_SECOND[top]):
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


# ---------------------------------------------------------------------------- execution
def compute_chunk(definition: dict, runs: Sequence[int], parallel: bool = False, keep_results: bool = False,
                  key: str | None = None) -> dict:
    """Simulate ``runs`` (ids) of a sweep definition in one batched engine call.

    Returns ``{"run": int64 (k,), <metric>: float64 (k,) ..., "steps": ..., "results":
    list of Result (scenario dropped) or None}``, rows in the order of ``runs``. Pure: the
    values depend only on the definition and the run ids. This is the Dask task. The
    metrics come from the batch's arrays (:mod:`encircle.batch_metrics`, equal to each
    run's :meth:`Result.metrics`); Results are built only if ``keep_results``.
    """
    from .batch_metrics import batch_metrics

    engine = engine_runs(definition, runs, parallel, key)
    out = {"run": np.array([int(r) for r in runs], dtype=np.int64)}
    out.update(batch_metrics(engine, float(definition["threshold"])))
    for s in STAT_COLUMNS:
        dtype = bool if s in ("limited", "diverged") else np.int64
        out[s] = np.array([r.info.get(s, 0) for r in engine], dtype=dtype)
    out["results"] = ([dataclasses.replace(r.result(), scenario=None) for r in engine]
                      if keep_results else None)
    return out


def engine_runs(definition: dict, runs: Sequence[int], parallel: bool = False,
                key: str | None = None) -> list:
    """The engine's record (:class:`encircle.batch_metrics.EngineRun`) of each of ``runs``
    of a sweep definition, in their order: one batched engine pass per group of runs the
    engine can batch together."""
    from .batch_metrics import simulate_runs

    plan = _plan_for(definition, key)
    specs = [plan.run_spec(int(r)) for r in runs]
    groups: dict[str, list[int]] = {}
    for i, s in enumerate(specs):
        groups.setdefault(s.group_key(), []).append(i)
    engine = [None] * len(specs)
    for idx in groups.values():
        kw = specs[idx[0]].simulate_kwargs()
        for i, r in zip(idx, simulate_runs([specs[i].scenario for i in idx], parallel=parallel,
                                           **kw)):
            engine[i] = r
    return engine


def _fsync_replace(tmp: Path, final: Path):
    with open(tmp, "rb") as f:
        os.fsync(f.fileno())
    os.replace(tmp, final)


def _atomic_write(final: Path, write):
    """``write(tmp_path)`` then move into place: readers see the old file or the whole new one."""
    tmp = final.with_name(f".tmp-{os.getpid()}-{final.name}")
    try:
        write(tmp)
        _fsync_replace(tmp, final)
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _warn(message: str):
    """One line on stderr (a damaged file being recomputed, and the like)."""
    print(f"encircle: warning: {' '.join(message.split())}", file=sys.stderr, flush=True)


class _Store:
    """The store's files. ``manifest.json`` vouches for each chunk with its SHA-256: a chunk
    is written under a temporary name, entered in the manifest, then moved into place, so
    every chunk file in place is vouched for; one that is not (the manifest was removed, or
    files were copied in) is never adopted."""

    def __init__(self, out: Path, sweep: Sweep):
        self.out, self.sweep = out, sweep
        self.chunks = out / "chunks"
        self.results = out / "results"
        self.manifest_path = out / "manifest.json"
        self.manifest: dict = {}
        #: the columns of the chunks this process wrote, by file name
        self.written: dict[str, dict] = {}

    def result_path(self, run: int) -> Path:
        return self.results / f"run-{run:07d}.nc"

    def _chunk_files(self) -> list[Path]:
        return sorted(self.chunks.glob("chunk-*.parquet")) if self.chunks.is_dir() else []

    def open(self, overwrite: bool):
        self.out.mkdir(parents=True, exist_ok=True)
        man = self.manifest_path
        if overwrite:
            self.clear()
        elif man.exists():
            try:
                old = json.loads(man.read_text())
                if not isinstance(old, dict) or not isinstance(old.get("chunks", {}), dict):
                    raise ValueError
            except (OSError, ValueError, UnicodeDecodeError):
                raise SweepError(f"{man}: not a manifest written by encircle sweep (damaged or "
                                 "foreign): use another --out, or --overwrite to discard the "
                                 "store") from None
            if old.get("hash") != self.sweep.hash:
                raise SweepError(
                    f"{self.out}: holds results of a different sweep definition (store "
                    f"{str(old.get('hash'))[:12]}, {self.sweep.file} gives {self.sweep.hash[:12]}): "
                    "use another --out, or --overwrite to discard them")
            self.manifest = old
        else:
            stray = self._chunk_files() + (sorted(self.results.glob("run-*.nc"))
                                           if self.results.is_dir() else [])
            if stray:
                raise SweepError(
                    f"{self.out}: holds {len(stray)} chunk or result files (e.g. {stray[0].name}) "
                    f"but no {man.name} vouches for them: use another --out, or --overwrite to "
                    "discard them")
        self.chunks.mkdir(exist_ok=True)
        if self.sweep.save_results:
            self.results.mkdir(exist_ok=True)
        for d in (self.out, self.chunks, self.results):
            for t in d.glob(".tmp-*") if d.exists() else ():
                t.unlink(missing_ok=True)  # leftovers of a killed writer
        if not self.manifest:
            self.manifest = {"format": FORMAT, "hash": self.sweep.hash, "name": self.sweep.name,
                             "file": self.sweep.file, "runs": self.sweep.n_runs,
                             "definition": self.sweep.definition, "chunks": {}}
            self._save_manifest()
        self.manifest.setdefault("chunks", {})

    def _save_manifest(self):
        from . import jsonio  # strict JSON: inf/NaN in the definition are written null

        text = jsonio.dumps(self.manifest, indent=1)
        _atomic_write(self.manifest_path, lambda p: p.write_text(text))

    def clear(self):
        for d in (self.chunks, self.results):
            shutil.rmtree(d, ignore_errors=True)
        for f in ("manifest.json", "summary.parquet", "summary.csv"):
            (self.out / f).unlink(missing_ok=True)
        self.manifest = {}

    def done_runs(self) -> set[int]:
        """Runs of the chunks the manifest vouches for whose checksum matches; a damaged
        chunk is deleted (its runs are recomputed) with a one-line warning naming it."""
        import pyarrow.parquet as pq

        entries = self.manifest["chunks"]
        on_disk = {f.name: f for f in self._chunk_files()}
        stray = sorted(set(on_disk) - set(entries))
        if stray:
            raise SweepError(f"{self.chunks}: {len(stray)} chunk files that {self.manifest_path.name} "
                             f"does not vouch for (e.g. {stray[0]}): use another --out, or "
                             "--overwrite to discard the store")
        done: set[int] = set()
        changed = False
        for name in sorted(entries):
            f = self.chunks / name
            if name not in on_disk:  # killed between the manifest and the move: recompute
                del entries[name]
                changed = True
                continue
            runs = None
            if _sha256(f) == entries[name].get("sha256"):
                try:
                    runs = pq.read_table(f, columns=["run"]).column("run").to_pylist()
                except Exception:  # noqa: BLE001 - cannot happen for a file we wrote
                    runs = None
            bad = f if runs is None else None
            if bad is None and self.sweep.save_results:
                for rname, sha in entries[name].get("results", {}).items():
                    rp = self.results / rname
                    if rp.exists() and _sha256(rp) != sha:
                        bad = rp
                        break
            if bad is not None:
                _warn(f"{bad}: damaged (its checksum differs from {self.manifest_path.name}): "
                      f"recomputing the runs of {name}")
                f.unlink(missing_ok=True)
                del entries[name]
                changed = True
                continue
            done.update(runs)
        if changed:
            self._save_manifest()
        if self.sweep.save_results:
            done = {r for r in done if self.result_path(r).exists()}
        return done

    def write_chunk(self, out: dict):
        from .tables import write_parquet

        runs = out["run"]
        sums = {}
        if out.get("results") is not None:
            for r, res in zip(runs, out["results"]):
                path = self.result_path(int(r))
                _atomic_write(path, res.save)
                sums[path.name] = _sha256(path)
        columns = {k: np.asarray(v) for k, v in out.items() if k != "results"}
        name = f"chunk-{int(runs[0]):07d}-{int(runs[-1]):07d}.parquet"
        final = self.chunks / name
        tmp = final.with_name(f".tmp-{os.getpid()}-{name}")
        try:
            write_parquet(columns, tmp)
            with open(tmp, "rb") as f:
                os.fsync(f.fileno())
            entry = {"sha256": _sha256(tmp), "runs": len(runs)}
            if sums:
                entry["results"] = sums  # the chunk's result files, vouched for with it
            self.manifest["chunks"][name] = entry
            self._save_manifest()  # vouch first, then move into place
            os.replace(tmp, final)
            self.written[name] = columns  # for the summary, which need not read it back
        finally:
            with contextlib.suppress(FileNotFoundError):
                tmp.unlink()

    def summary(self) -> dict:
        """The summary table, one row per run in run order (a dict of numpy columns: the
        sweep's parameters, then each run's metrics and statistics), also written as
        ``summary.parquet`` and ``summary.csv``. Chunks this process wrote come from
        memory, the others from their files."""
        from .tables import csv_text, write_parquet

        parts = []
        for name in sorted(self.manifest["chunks"]):
            cols = self.written.get(name)
            if cols is None:
                cols = self._read_chunk(self.chunks / name)
            parts.append(cols)
        N = self.sweep.n_runs
        if not parts:
            raise SweepError(f"{self.out}: no finished runs")
        names = list(parts[0])
        got = {k: np.concatenate([p[k] for p in parts]) for k in names}
        if not len(got["run"]):
            raise SweepError(f"{self.out}: no finished runs")
        # each run once (the first chunk that holds it), in run order
        runs, first = np.unique(got["run"], return_index=True)
        if len(runs) != N or not np.array_equal(runs, np.arange(N)):
            raise SweepError(f"{self.out}: {N - len(runs)} of {N} runs are missing")
        table = self.sweep._parameter_columns()
        table.update({k: got[k][first] for k in names if k != "run"})
        pq_path, csv_path = self.out / "summary.parquet", self.out / "summary.csv"
        _atomic_write(pq_path, lambda p: write_parquet(table, p))
        text = csv_text(table)
        _atomic_write(csv_path, lambda p: p.write_text(text, encoding="utf-8"))
        return table

    def _read_chunk(self, f: Path) -> dict:
        import pyarrow.parquet as pq

        try:
            t = pq.read_table(f)
            return {k: t.column(k).to_numpy() for k in t.column_names}
        except Exception as e:  # noqa: BLE001 - pyarrow raises many types
            raise SweepError(f"{f}: cannot be read ({type(e).__name__}): rerun the same "
                             "command to recompute it") from None


@contextlib.contextmanager
def _locked(out: Path, error: type = None,
            message: str = "another encircle sweep is writing to this store"):
    """Hold the output folder's lock (one writer at a time), or raise ``error`` naming it."""
    import fcntl

    error = SweepError if error is None else error

    out.mkdir(parents=True, exist_ok=True)
    fd = os.open(out / ".lock", os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise error(f"{out}: {message}") from None
        yield
    finally:
        os.close(fd)


def run_sweep(sweep: Sweep, out: str | os.PathLike, *, scheduler: str | None = None,
              client: "dask.distributed.Client | None" = None,
              workers: int | None = None, progress: bool = True, overwrite: bool = False,
              retries: int = 3, connect_timeout: float = 10.0,
              on_chunk: Callable[[int, int], None] | None = None,
              as_frame: bool = True) -> "pandas.DataFrame | dict":
    """Run (or resume) ``sweep`` into the store ``out``; returns the summary DataFrame.

    Parameters
    ----------
    sweep : Sweep
    out : path
        Store directory (created). Runs already in it are skipped.
    scheduler : str, optional
        Address of a Dask distributed scheduler (``tcp://host:8786``); default: this machine.
    client : dask.distributed.Client, optional
        An existing client instead of ``scheduler`` (not closed here).
    workers : int, optional
        Local execution only: worker processes (default: one per available core). ``1``
        runs in this process with the parallel batch (threads over a chunk's runs).
    progress : bool
        Show a progress bar on stderr (only when stderr is a terminal).
    overwrite : bool
        Discard what the store holds (also a store of another definition) first.
    retries : int
        Dask retries of a failed chunk task.
    connect_timeout : float
        Seconds to wait for the Dask scheduler.
    on_chunk : callable, optional
        ``on_chunk(n_done, n_total)`` after each chunk is stored (for tests and hooks).
    as_frame : bool
        Return the summary as a pandas DataFrame (default), or as a dict of numpy columns
        in the same order: then this process never imports pandas (the command line's
        choice; 0.2-0.3 s of CPU that the workers would otherwise lose to it).
    """
    out = Path(out)
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise SweepError(f"workers = {workers!r} is out of range: must be an integer >= 1")
    with _locked(out):
        store = _Store(out, sweep)
        store.open(overwrite)
        done = store.done_runs()
        todo = [r for r in range(sweep.n_runs) if r not in done]
        chunks = [todo[i:i + sweep.chunk_size] for i in range(0, len(todo), sweep.chunk_size)]
        n_done = len(done)

        def stored(res, bar):
            nonlocal n_done
            store.write_chunk(res)
            n_done += len(res["run"])
            bar.advance(len(res["run"]))
            if on_chunk is not None:
                on_chunk(n_done, sweep.n_runs)

        if chunks and (scheduler is not None or client is not None):
            _run_dask(sweep, chunks, stored, scheduler, client, retries, progress, n_done,
                      connect_timeout)
        elif chunks:
            _run_local(sweep, chunks, stored, workers, progress, n_done)
        table = store.summary()
    if not as_frame:
        return table
    import pandas as pd

    return pd.DataFrame(table)


def _available_cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def _worker_init():
    """Local worker processes: die with the parent (a killed sweep leaves no orphans) and
    leave Ctrl-C to the parent.

    Also, as one core's worth of work each: the objects inherited from the parent are
    frozen out of the garbage collector (``gc.freeze``: its collections then walk only the
    worker's own objects, and leave the shared pages unwritten), an OpenBLAS loaded from
    now on (scipy's, which numba loads with its kernels) starts no thread of its own, whose
    start-up spin would take the other worker's core, and malloc keeps freed memory."""
    import gc
    import signal

    gc.freeze()
    os.environ["OPENBLAS_NUM_THREADS"] = "1"
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if sys.platform.startswith("linux"):
        import ctypes

        with contextlib.suppress(Exception):
            libc = ctypes.CDLL("libc.so.6", use_errno=True)
            libc.prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
            # glibc's malloc: keep the freed memory of a chunk's arrays (tens of MB) for the
            # next chunk, instead of handing it back to the kernel and faulting it in again
            # (half the sweep's system time)
            m_trim_threshold, m_mmap_threshold = -1, -3  # glibc's <malloc.h>
            libc.mallopt(m_mmap_threshold, 1 << 28)  # 256 MB
            libc.mallopt(m_trim_threshold, 1 << 30)  # 1 GB


def _run_local(sweep, chunks, stored, workers, progress, n_done):
    """Chunks on this machine. Several chunks and cores: a pool of worker processes, each
    running whole chunks with the serial kernel, so the per-run post-processing (outputs,
    lambda_2, metrics: Python and numpy) runs on every core too. One worker (or one
    chunk): this process, with the parallel kernel."""
    nw = workers if workers is not None else _available_cores()
    nw = min(nw, len(chunks))
    args = (sweep.definition,)
    if nw <= 1:
        with Progress(sweep.n_runs, label=sweep.name, done=n_done, enabled=progress,
                      unit="runs", tty_only=True) as bar:
            for ids in chunks:
                stored(compute_chunk(*args, ids, True, sweep.save_results, sweep.hash), bar)
        return
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, as_completed
    from concurrent.futures.process import BrokenProcessPool

    # fork: the workers inherit the loaded modules and the built plan (no re-import); they
    # run only the serial kernel, so numba's threading layer is never used in a child.
    ctx = mp.get_context("fork" if "fork" in mp.get_all_start_methods() else "spawn")
    pool = ProcessPoolExecutor(max_workers=nw, mp_context=ctx, initializer=_worker_init)
    try:
        # submit (and so fork) before the progress bar starts its refresh thread
        futs = [pool.submit(compute_chunk, *args, ids, False, sweep.save_results, sweep.hash)
                for ids in chunks]
        with Progress(sweep.n_runs, label=sweep.name, done=n_done, enabled=progress,
                      unit="runs", tty_only=True) as bar:
            for fut in as_completed(futs):
                stored(fut.result(), bar)
    except BrokenProcessPool:
        raise SweepError("a local worker process died (out of memory?); finished chunks are "
                         "kept: rerun the same command to resume") from None
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def dask_connect(scheduler: str, timeout: float, error: type):
    """A ``dask.distributed.Client`` of ``scheduler``, or ``error`` (one line) within about
    ``timeout`` s: a closed port, a garbled address, a server that is not a Dask scheduler
    (its reply read as a frame length: a MemoryError) or one that never answers (the
    handshake has no timeout of its own, so the connection is made in a thread)."""
    import threading

    from dask.distributed import Client

    box: dict = {}

    def connect():
        try:
            box["client"] = Client(scheduler, timeout=f"{float(timeout)}s")
        except Exception as e:  # noqa: BLE001 - MemoryError too: reported below
            box["error"] = e

    th = threading.Thread(target=connect, name="encircle-dask-connect", daemon=True)
    th.start()
    th.join(float(timeout) + 5.0)
    head = f"cannot connect to the Dask scheduler at {scheduler}"
    if th.is_alive():
        raise error(f"{head}: no answer in {float(timeout) + 5:g} s (is a Dask scheduler there?)")
    e = box.get("error")
    if isinstance(e, MemoryError):
        raise error(f"{head}: the server there does not speak Dask's protocol")
    if e is not None:
        raise error(f"{head}: {str(e).splitlines()[0] if str(e) else type(e).__name__}")
    # a lost scheduler is reported as one error (dask_lost); distributed's client would log
    # a traceback per lost connection first
    import logging

    logging.getLogger("distributed.client").setLevel(logging.CRITICAL)
    return box["client"]


def dask_lost():
    """The errors of a Dask computation whose scheduler went away mid-run."""
    from distributed.client import FutureCancelledError

    return (FutureCancelledError, OSError)  # OSError: distributed's CommClosedError too


def _finished(futures, scheduler):
    """``(future, result)`` as each chunk finishes; a lost scheduler is a SweepError (only
    here: the store's own errors, raised while the caller stores a result, stay its own)."""
    from dask.distributed import as_completed

    try:
        for fut in as_completed(futures):
            yield fut, fut.result()
    except dask_lost() as e:
        where = f" at {scheduler}" if scheduler else ""
        raise SweepError(f"lost the Dask scheduler{where} ({type(e).__name__}): the finished "
                         "chunks are kept, rerun the same command to resume") from None


def _run_dask(sweep, chunks, stored, scheduler, client, retries, progress, n_done, timeout):
    try:
        import dask.distributed  # noqa: F401
    except ImportError:  # pragma: no cover - a declared dependency
        raise SweepError("--scheduler needs dask.distributed (pip install 'dask[distributed]')") from None
    own = client is None
    if own:
        client = dask_connect(scheduler, timeout, SweepError)
    try:
        defn = sweep.definition
        futures = [client.submit(compute_chunk, defn, ids, False, sweep.save_results, sweep.hash,
                                 key=f"encircle-{sweep.hash[:10]}-{ids[0]}-{ids[-1]}",
                                 retries=retries, pure=False)
                   for ids in chunks]
        with Progress(sweep.n_runs, label=sweep.name, done=n_done, enabled=progress,
                      unit="runs", tty_only=True) as bar:
            for fut, res in _finished(futures, scheduler):
                stored(res, bar)
                fut.release()
    finally:
        if own:
            with contextlib.suppress(Exception):
                client.close()
