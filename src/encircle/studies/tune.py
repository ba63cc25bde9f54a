"""Tuning: choose ``tau``, the gains (any scenario key) for a mission's requirements.

The paper offers a *family* of trajectories, "a specific one can be chosen according to the
application requirement", without saying how. A tune file states the requirements as
statistics over the starts (and conditions) a mission expects; :func:`tune` searches the
parameters that meet them and reports what each requirement costs.

Tune file
---------
::

    [base]                          # the runs every trial repeats (a sweep without a grid
    file = "paper-A.toml"           #   over the tuned keys): a scenario or sweep file,
                                    #   relative to this file, and/or inline tables:
    [base.scenario]                 # scenario keys on top of the file (see encircle.config)
    t_end = 150.0
    [base.random]                   # random starts, as a sweep's [random] (count, seed,
    count = 50                      #   n, relative_to, x, y, v, phi)
    seed = 0
    x = [-150.0, 150.0]
    # [base.grid]                   # conditions every trial meets (e.g. target kinds)
    # [base.sweep]                  # name, chunk_size, convergence_threshold

    [space]                         # dotted scenario key -> search range
    "controller.tau" = [-0.45, 0.45]                 # uniform on [lo, hi] (integers: ints)
    "controller.k1" = {range = [0.2, 5.0], log = true}
    "controller.neighbour_accel" = ["exact", "previous"]  # choices (strings)
    # "graph.R" = {choices = [250.0, 300.0]}         # choices of any kind

    [[objectives]]                  # one or more
    metric = "convergence_time"     # a metric of encircle.metrics.METRIC_DOCS
    statistic = "max"               # over the runs of a trial: mean | p95 | max | min
    direction = "minimize"          # or "maximize"

    [[constraints]]                 # any number; feasible when every one holds
    metric = "peak_dv"
    statistic = "max"
    "<=" = 10.0                     # or ">=" = bound

    [tune]
    trials = 200                    # evaluated parameter points (each: every run of [base])
    seed = 0
    sampler = "nsga2"               # nsga2 | tpe
    population = 20                 # nsga2: individuals per generation
    # startup = 10                  # tpe: random trials before the model
    # reference = true              # also evaluate the paper's five tau at the base values
    # prune = true                  # stop a trial's runs once a constraint is proven violated
    # chunk_size = 25               # runs per task on Dask (default: spread over the workers)

``convergence_time`` and ``speed_est_time`` are NaN for a run that never gets there; in the
statistics such a run counts as +inf (a trial whose every run converged has finite ones).
A trial using one of them in an objective or a constraint gets one more constraint, "every
run converged", and the optimiser sees the metric censored at the horizon (``t_end``), so
that a trial where fewer runs fail is still preferred to one where more do.

Why optuna
----------
The problem has several objectives and hard constraints, every trial costs a batch of
simulations, a long search must survive a crash, and a seed must give one answer. Optuna's
NSGA-II sampler (default) is a well-kept multi-objective genetic algorithm with Deb's
constrained domination (``Trial.set_constraint``: feasible points dominate infeasible ones,
and among infeasible ones the smaller total violation wins), its TPE sampler
(``sampler = "tpe"``) the model-based alternative, better per trial on small budgets, with
the same constraint handling (optuna >= 5 takes constraints from ``set_constraint``; its
older ``constraints_func`` argument is deprecated). Both keep all their state in optuna's
storage; here a ``JournalStorage`` in the output directory (an append-only log of JSON
lines; a line cut by a kill is dropped on the next start, and the log is fsync'ed at most
once a second). CMA-ES (``cma``) would handle one objective without constraints only;
scipy's optimisers are local and neither keep nor resume a study.

Determinism and resumption
--------------------------
Trials run one after another, in this process. Before trial ``i`` the sampler is rebuilt
with the seed ``SeedSequence([seed, i])``, so what it proposes depends only on the seed,
``i`` and the finished trials in the storage (never on a random state in memory): a run
that was killed and started again (same command, same ``--out``) proposes exactly what an
uninterrupted one would. A trial found running at start-up (the process died during its
evaluation) is evaluated again with its stored parameters; one killed before all its
parameters were drawn is marked abandoned and drawn again. Evaluations are deterministic
(the batched engine is bit-identical to single runs, locally and on Dask), so the tables
are identical to an uninterrupted run's. ``manifest.json`` holds a hash of the whole
problem (base runs, space, objectives, constraints, sampler, seed, optuna's version): an
output directory of another problem is refused (``overwrite=True`` discards it). Raising
``trials`` and rerunning continues the same study.

Execution
---------
A trial's runs are simulated in batches as a sweep's chunks (:func:`encircle.sweep.compute_chunk`):
one engine pass per batch, its metrics computed from the engine's arrays over the whole
batch (:mod:`encircle.batch_metrics`, no Result objects). Locally the batch runs in this process,
the engine's threads spreading its runs over the cores (``workers=k >= 2``: a pool of k
forked processes instead, each with the serial kernel). With a Dask scheduler address, the
batch is submitted as tasks with retries, as sweeps are.

Early stopping
--------------
Most trials of a constrained search are hopeless, and many show it at their first start:
with ``prune = true`` (default) a trial's runs go in stages (2, 8, 32, ... runs in all, x4,
then every run; start 0 at every grid point first) and the trial stops as soon as the runs
done prove a constraint violated for any superset of them: a ``max`` above a ``<=`` bound
or a ``min`` below a ``>=`` bound (a max only grows as runs are added), or a run that never
converged. Such a trial is infeasible whatever the other runs give; it is told to the
optimiser as a complete, infeasible trial (``Trial.set_constraint``, as every trial) whose
statistics and violations are those of the runs done (lower bounds of the full ones; the
count of never-converged runs is scaled to all the runs, its share times ``n``), and
``trials.csv`` marks it (``pruned``, ``runs``). Feasible trials, and so the Pareto table
and ``best/``, always have every run. Stopping early changes what the optimiser sees of
infeasible trials, so a study with pruning differs from one without after its first
stopped trial (``prune = false`` evaluates every run of every trial; the same seed gives
the same study either way). The reference points are always evaluated in full.

Outputs (``out``)
-----------------
``trials.csv`` (every trial: parameters, state, feasibility, every statistic),
``pareto.csv`` (the feasible non-dominated trials, best first by the first objective),
``pareto.png`` (objective space coloured by tau; the paper's five tau at the base values
marked), ``best/<k>.toml`` (row k of pareto.csv as a complete scenario file for
``encircle run``; with random starts, ``--set initial.sample=s`` gives start s, and
``best/<k>-sweep.toml`` reruns all the trial's runs with ``encircle sweep``),
``reference.csv``, ``summary.html``, and optuna's ``study.journal``.
"""

from __future__ import annotations

import contextlib
import copy
import dataclasses
import hashlib
import json
import math
import os
import re
import sys
import time
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .config import (ConfigError, _Ctx, _int, _is_num, _keys, _show_value, _str, canonical_json,
                     deep_merge, is_sweep_data, parse_overrides, read_toml,
                     resolve_scenario_dict, scenario_from_dict)
from .metrics import METRIC_DOCS, METRICS
from .errors import ValidationError
from .tomlio import key as toml_key
from .tomlio import to_toml
from .tomlio import value as toml_value
from .paper import PAPER_TAUS
from .sweep import (SweepError, _atomic_write, _locked, _check_grid_key, _plan_for, _point_dict,
                    _worker_init, compute_chunk, dask_connect, dask_lost, load_sweep,
                    sweep_from_dict)

__all__ = ["tune", "load_tune", "TuneProblem", "Param", "Objective", "Constraint", "TuneError",
           "STATISTICS", "statistic", "pareto_mask", "FORMAT"]

#: output format version (part of the problem hash); 2: staged evaluation (``prune``)
FORMAT = 2

#: statistics over the runs of a trial
STATISTICS = ("mean", "p95", "max", "min")

#: metrics that are NaN for a run that never gets there (counted as +inf)
NEVER_METRICS = ("convergence_time", "speed_est_time")
_OBSERVER_METRICS = ("speed_est_time", "speed_est_rms", "speed_est_max")
_TOP_KEYS = ("base", "space", "objectives", "constraints", "tune")
_TUNE_KEYS = ("trials", "seed", "sampler", "population", "startup", "reference", "chunk_size",
              "name", "prune")
_SAMPLERS = ("nsga2", "tpe")
_NEVER_LABEL = "every run converged"


class TuneError(SweepError):
    """A tune that cannot proceed (output directory, lock, scheduler): one-line message. A
    :class:`~encircle.sweep.SweepError`, since a tune runs the sweep machinery."""


# ---------------------------------------------------------------------------- problem
@dataclass(frozen=True)
class Param:
    """One search dimension: ``kind`` is ``"float"``, ``"int"`` or ``"choice"``."""

    key: str
    kind: str
    low: float | None = None
    high: float | None = None
    log: bool = False
    choices: tuple = ()

    def suggest(self, trial):
        """Draw (or read back) this dimension's value in an optuna trial."""
        if self.kind == "float":
            return trial.suggest_float(self.key, self.low, self.high, log=self.log)
        if self.kind == "int":
            return trial.suggest_int(self.key, int(self.low), int(self.high), log=self.log)
        return trial.suggest_categorical(self.key, list(self.choices))

    def spec(self) -> dict:
        """JSON-able description (part of the problem hash)."""
        if self.kind == "choice":
            return {"key": self.key, "choices": list(self.choices)}
        return {"key": self.key, "kind": self.kind, "range": [self.low, self.high], "log": self.log}


@dataclass(frozen=True)
class Objective:
    """``statistic`` of ``metric`` over a trial's runs, to ``direction`` (minimize|maximize)."""

    metric: str
    statistic: str
    direction: str = "minimize"

    @property
    def column(self) -> str:
        return f"{self.metric}.{self.statistic}"


@dataclass(frozen=True)
class Constraint:
    """``statistic`` of ``metric`` ``op`` (``"<="`` or ``">="``) ``bound``."""

    metric: str
    statistic: str
    op: str
    bound: float

    @property
    def column(self) -> str:
        return f"{self.metric}.{self.statistic}"

    @property
    def label(self) -> str:
        return f"{self.column} {self.op} {self.bound:g}"

    def violation(self, value: float) -> float:
        """``> 0`` when violated (by that much), ``<= 0`` when met."""
        return value - self.bound if self.op == "<=" else self.bound - value


@dataclass(frozen=True)
class TuneProblem:
    """A validated tune file (see the module docstring).

    Attributes
    ----------
    file, name : str
    base : encircle.sweep.Sweep
        The runs of every trial (its definition; the tuned keys are set on its scenario).
    space : tuple of Param
    objectives : tuple of Objective
    constraints : tuple of Constraint
    trials, seed, population, startup : int
    sampler : str
    reference : bool
    prune : bool
        Evaluate a trial's runs in stages and stop once a constraint is proven violated
        (see "Early stopping" in the module docstring).
    chunk_size : int or None
    hash : str
        SHA-256 of everything that determines the study's results (not ``trials``).
    """

    file: str
    name: str
    base: object
    space: tuple
    objectives: tuple
    constraints: tuple
    trials: int = 100
    seed: int = 0
    sampler: str = "nsga2"
    population: int = 20
    startup: int = 10
    reference: bool = True
    prune: bool = True
    chunk_size: int | None = None
    hash: str = ""

    @property
    def n_runs(self) -> int:
        """Runs per trial (grid points x random draws of the base)."""
        return self.base.n_runs

    @property
    def keys(self) -> list[str]:
        return [p.key for p in self.space]

    @property
    def never_metrics(self) -> list[str]:
        """The metrics in use that can be "never" (NaN)."""
        used = {o.metric for o in self.objectives} | {c.metric for c in self.constraints}
        return [m for m in NEVER_METRICS if m in used]

    @property
    def has_observer(self) -> bool:
        return _has_observer(self.base.definition["scenario"])

    def definition(self, values: dict) -> dict:
        """The sweep definition of a trial: the base with ``values`` (key -> value) set."""
        d = copy.deepcopy(self.base.definition)
        keys = list(values)
        d["scenario"] = _point_dict(d["scenario"], [(k, None) for k in keys],
                                    [values[k] for k in keys])
        return d

    def scenario_dict(self, values: dict) -> dict:
        """The base scenario table with ``values`` set (what ``best/<k>.toml`` holds)."""
        return self.definition(values)["scenario"]

    def describe(self) -> str:
        space = ", ".join(p.key for p in self.space)
        return (f"tune {self.name!r}: {len(self.objectives)} objective(s), "
                f"{len(self.constraints)} constraint(s) over {space}; {self.trials} trials x "
                f"{self.n_runs} runs, {self.sampler}, seed {self.seed}, hash {self.hash[:12]}")


def _has_observer(scen: dict) -> bool:
    obs = scen.get("observer")
    return obs is not None and obs != "none"


def load_tune(source, overrides=()) -> TuneProblem:
    """Read and validate a tune file (a path, or an already parsed dict).

    ``overrides`` are ``KEY=VALUE`` strings (``--set tune.trials=20``). Every problem is a
    one-line :class:`~encircle.config.ConfigError` naming the key.
    """
    if isinstance(source, dict):
        file, base_dir, data = "<tune>", Path("."), copy.deepcopy(source)
        path = Path("tune.toml")
    elif not isinstance(source, (str, os.PathLike)):
        raise ValidationError("source", source, "a tune file's path, its parsed contents (a "
                                                "dict) or a TuneProblem")
    else:
        path = Path(source)
        file, base_dir, data = str(path), path.parent, read_toml(path)
    data = deep_merge(data, parse_overrides(overrides))
    ctx = _Ctx(file)
    _keys(ctx, data, _TOP_KEYS)
    if "base" not in data:
        ctx.fail("base", "base is missing: give [base] with file = \"scenario.toml\" and/or "
                         "inline [base.scenario] / [base.random] tables")
    t = data.get("tune", {})
    _keys(ctx, t, _TUNE_KEYS, "tune")
    name = _str(ctx, "tune.name", t.get("name", path.stem))
    base = _base(ctx, data["base"], Path(file), base_dir, name)
    merged = base.definition["scenario"]
    space = _space(ctx, data.get("space"), merged, set(base.grid_keys))
    observer = _has_observer(merged)
    objectives = tuple(_objective(ctx, i, o, observer)
                       for i, o in enumerate(_table_list(ctx, "objectives", data.get("objectives"),
                                                         required=True)))
    seen = set()
    for i, o in enumerate(objectives):
        if o.column in seen:
            ctx.fail(f"objectives[{i}]", f"objectives[{i}]: {o.column} is already an objective")
        seen.add(o.column)
    constraints = tuple(_constraint(ctx, i, c, observer)
                        for i, c in enumerate(_table_list(ctx, "constraints",
                                                          data.get("constraints"))))
    trials = _pos_int(ctx, "tune.trials", t.get("trials", 100), 1)
    seed = _pos_int(ctx, "tune.seed", t.get("seed", 0), 0)
    sampler = _str(ctx, "tune.sampler", t.get("sampler", "nsga2"))
    if sampler not in _SAMPLERS:
        ctx.range_error("tune.sampler", sampler, "one of " + ", ".join(repr(s) for s in _SAMPLERS))
    if "population" in t and sampler != "nsga2":
        ctx.fail("tune.population", "tune.population applies to sampler = \"nsga2\" only")
    if "startup" in t and sampler != "tpe":
        ctx.fail("tune.startup", "tune.startup applies to sampler = \"tpe\" only")
    population = _pos_int(ctx, "tune.population", t.get("population", 20), 2)
    startup = _pos_int(ctx, "tune.startup", t.get("startup", 10), 1)
    reference = t.get("reference", True)
    if not isinstance(reference, bool):
        ctx.type_error("tune.reference", reference, "true or false")
    prune = t.get("prune", True)
    if not isinstance(prune, bool):
        ctx.type_error("tune.prune", prune, "true or false")
    chunk = t.get("chunk_size")
    if chunk is not None:
        chunk = _pos_int(ctx, "tune.chunk_size", chunk, 1)
    spec = {"format": FORMAT, "base": base.definition, "space": [p.spec() for p in space],
            "objectives": [dataclasses.asdict(o) for o in objectives],
            "constraints": [dataclasses.asdict(c) for c in constraints], "seed": seed,
            "sampler": sampler, "population": population if sampler == "nsga2" else None,
            "startup": startup if sampler == "tpe" else None, "optuna": _optuna_version(),
            "prune": prune}
    h = hashlib.sha256(canonical_json(spec).encode()).hexdigest()
    return TuneProblem(file=file, name=name, base=base, space=space, objectives=objectives,
                       constraints=constraints, trials=trials, seed=seed, sampler=sampler,
                       population=population, startup=startup, reference=reference,
                       prune=prune, chunk_size=chunk, hash=h)


def _optuna_version() -> str:
    try:
        import optuna
    except ImportError:  # pragma: no cover - a declared dependency
        raise TuneError("encircle tune needs optuna (pip install 'optuna>=5.0')") from None
    return optuna.__version__


def _pos_int(ctx, key, v, lo):
    v = _int(ctx, key, v)
    if v < lo:
        ctx.range_error(key, v, f"an integer >= {lo}")
    return v


def _table_list(ctx, key, v, required=False):
    if v is None:
        if required:
            ctx.fail(key, f"{key} is missing: give at least one [[{key}]] table")
        return []
    if isinstance(v, dict):
        v = [v]
    if not isinstance(v, list) or not all(isinstance(x, dict) for x in v):
        ctx.type_error(key, v, f"[[{key}]] tables")
    if required and not v:
        ctx.fail(key, f"{key} is empty: give at least one [[{key}]] table")
    return v


_PREFIXES = re.compile(r"(?<![\w.\"])(scenario|random|grid|sweep)\.")


def _rekey(e: ConfigError, file: str) -> ConfigError:
    """A sweep error about the tune file's inline tables, with keys as written there."""
    if e.file != file:
        return e
    msg = _PREFIXES.sub(lambda m: f"base.{m.group(1)}.", e.message)
    msg = msg.replace("base.sweep.base", "base.file")
    return ConfigError(file, msg, _PREFIXES.sub(lambda m: f"base.{m.group(1)}.", e.key or "") or None)


def _base(ctx, b, path: Path, base_dir: Path, name: str):
    _keys(ctx, b, ("file", "scenario", "random", "grid", "sweep"), "base")
    inline = {k: b[k] for k in ("scenario", "random", "grid", "sweep") if k in b}
    for k, v in inline.items():
        if not isinstance(v, dict):
            ctx.type_error(f"base.{k}", v, "a table")
    sw = dict(inline.get("sweep", {}))
    for k in sw:
        if k not in ("name", "chunk_size", "convergence_threshold"):
            ctx.unknown(f"base.sweep.{k}", ["chunk_size", "convergence_threshold", "name"])
    sw.setdefault("name", name)
    if "scenario" in inline:  # a recorded target's file is relative to the tune file
        inline["scenario"] = resolve_scenario_dict(inline["scenario"], ctx.file, base_dir,
                                                   prefix="base.scenario.")
    data = {k: v for k, v in inline.items() if k != "sweep"}
    if "file" in b:
        fname = _str(ctx, "base.file", b["file"])
        fpath = Path(fname) if Path(fname).is_absolute() else base_dir / fname
        if not fpath.is_file():
            ctx.range_error("base.file", fname, f"an existing scenario or sweep file ({fpath} not found)")
        fdata = read_toml(fpath)
        if is_sweep_data(fdata):
            load_sweep(fpath)  # valid on its own (its errors name it)
            fsw = dict(fdata.get("sweep", {}))
            if "base" in fsw:  # relative to the sweep file
                bp = Path(fsw["base"])
                fsw["base"] = str(bp if bp.is_absolute() else (fpath.parent / bp).resolve())
            fsw.pop("save_results", None)
            if "scenario" in fdata:
                fdata["scenario"] = resolve_scenario_dict(fdata["scenario"], str(fpath), fpath.parent,
                                                          prefix="scenario.")
            if "random" in data:
                fdata.pop("random", None)  # the tune file's [base.random] replaces the file's
            data = deep_merge({k: v for k, v in fdata.items() if k != "sweep"}, data)
            sw = {**fsw, **sw}
        else:
            scenario_from_dict(fdata, file=str(fpath), base_dir=fpath.parent)  # errors name it
            sw["base"] = str(fpath.resolve())
    data["sweep"] = sw
    try:
        sweep = sweep_from_dict(data, path)
    except ConfigError as e:
        raise _rekey(e, str(path)) from None
    if sweep.n_runs < 1:  # pragma: no cover - a sweep always has a run
        ctx.fail("base", "base has no runs")
    return sweep


def _is_leaf(v) -> bool:
    return not isinstance(v, dict) or bool(set(v) & {"range", "log", "choices"})


def _flatten(table: dict, prefix: str = ""):
    for k, v in table.items():
        if _is_leaf(v):
            yield prefix + k, v
        else:
            yield from _flatten(v, prefix + k + ".")


_SPACE_FORMS = ("[lo, hi], {range = [lo, hi], log = true}, a list of strings (choices) or "
                "{choices = [...]}")


def _space(ctx, sp, merged: dict, grid_keys: set) -> tuple:
    if sp is None:
        ctx.fail("space", "space is missing: give [space] with at least one key, e.g. "
                          "\"controller.tau\" = [-0.45, 0.45]")
    if not isinstance(sp, dict):
        ctx.type_error("space", sp, "a table of key = range")
    out = []
    for key, v in _flatten(sp):
        skey = f'space."{key}"' if "." in key else f"space.{key}"
        try:
            _check_grid_key(ctx, skey, key, merged)
        except ConfigError as e:
            raise ConfigError(ctx.file, e.message.replace("a grid key", "a space key"), skey) from None
        if key in grid_keys or (key == "n" and "initial.n" in grid_keys) or \
                (key == "initial.n" and "n" in grid_keys):
            ctx.fail(skey, f"{skey} is also a key of base.grid: a key is either tuned or a condition")
        p = _param(ctx, skey, key, v)
        for x in ((p.low, p.high) if p.kind != "choice" else p.choices):
            try:
                scenario_from_dict(_point_dict(merged, [(key, None)], (x,)), file=ctx.file,
                                   base_dir=".")
            except ConfigError as e:
                raise ConfigError(ctx.file, f"{skey}: value {_show_value(x)}: {e.message}", skey) from None
        out.append(p)
    if not out:
        ctx.fail("space", "space is empty: give at least one key, e.g. \"controller.tau\" = [-0.45, 0.45]")
    return tuple(out)


def _param(ctx, skey, key, v) -> Param:
    log = False
    if isinstance(v, dict):
        for k in v:
            if k not in ("range", "log", "choices"):
                ctx.unknown(f"{skey}.{k}", ["choices", "log", "range"])
        if "choices" in v:
            if set(v) != {"choices"}:
                ctx.fail(skey, f"{skey}: choices cannot be combined with range or log")
            ch = v["choices"]
            if not isinstance(ch, list) or not ch or not all(
                    isinstance(c, (str, bool, int, float)) for c in ch):
                ctx.type_error(f"{skey}.choices", ch, "a non-empty list of strings, numbers or booleans")
            if len(set(map(canonical_json, ch))) != len(ch):
                ctx.range_error(f"{skey}.choices", ch, "a list of distinct values")
            return Param(key, "choice", choices=tuple(ch))
        if "range" not in v:
            ctx.fail(f"{skey}.range", f"{skey}.range is missing: give range = [lo, hi]")
        log = v.get("log", False)
        if not isinstance(log, bool):
            ctx.type_error(f"{skey}.log", log, "true or false")
        rkey, v = f"{skey}.range", v["range"]
    else:
        rkey = skey
    if isinstance(v, list) and v and all(isinstance(c, str) for c in v) and rkey == skey:
        if len(set(v)) != len(v):
            ctx.range_error(skey, v, "a list of distinct strings")
        return Param(key, "choice", choices=tuple(v))
    if not (isinstance(v, list) and len(v) == 2 and all(_is_num(x) for x in v)):
        ctx.type_error(rkey, v, _SPACE_FORMS if rkey == skey else "[lo, hi] (two numbers)")
    lo, hi = v
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        ctx.range_error(rkey, v, "[lo, hi] with finite lo < hi")
    if log and lo <= 0:
        ctx.range_error(rkey, v, "[lo, hi] with 0 < lo < hi (log = true)")
    kind = "int" if all(isinstance(x, int) for x in v) else "float"
    return Param(key, kind, low=lo if kind == "int" else float(lo),
                 high=hi if kind == "int" else float(hi), log=log)


def _metric_stat(ctx, where, d, observer):
    if "metric" not in d:
        ctx.fail(f"{where}.metric", f"{where}.metric is missing: one of {', '.join(METRIC_DOCS)}")
    m = _str(ctx, f"{where}.metric", d["metric"])
    if m not in METRIC_DOCS:
        ctx.range_error(f"{where}.metric", m, "one of " + ", ".join(METRIC_DOCS))
    if m in _OBSERVER_METRICS and not observer:
        ctx.fail(f"{where}.metric", f"{where}.metric = {m!r} needs a speed observer in the base "
                                    "scenario (observer = \"fractional\" or \"linear\")")
    if "statistic" not in d:
        ctx.fail(f"{where}.statistic", f"{where}.statistic is missing: one of {', '.join(STATISTICS)}")
    s = _str(ctx, f"{where}.statistic", d["statistic"])
    if s not in STATISTICS:
        ctx.range_error(f"{where}.statistic", s, "one of " + ", ".join(repr(x) for x in STATISTICS))
    return m, s


def _objective(ctx, i, d, observer) -> Objective:
    where = f"objectives[{i}]"
    _keys(ctx, d, ("metric", "statistic", "direction"), where)
    m, s = _metric_stat(ctx, where, d, observer)
    direction = _str(ctx, f"{where}.direction", d.get("direction", "minimize"))
    if direction not in ("minimize", "maximize"):
        ctx.range_error(f"{where}.direction", direction, "one of 'minimize', 'maximize'")
    return Objective(m, s, direction)


def _constraint(ctx, i, d, observer) -> Constraint:
    where = f"constraints[{i}]"
    _keys(ctx, d, ("metric", "statistic", "<=", ">="), where)
    m, s = _metric_stat(ctx, where, d, observer)
    ops = [op for op in ("<=", ">=") if op in d]
    if len(ops) != 1:
        ctx.fail(where, f"{where} needs exactly one bound: \"<=\" = value or \">=\" = value")
    op = ops[0]
    b = d[op]
    key = f'{where}."{op}"'
    if not _is_num(b):
        ctx.type_error(key, b, "a number")
    if not math.isfinite(b):
        ctx.range_error(key, b, "a finite number")
    return Constraint(m, s, op, float(b))


# ---------------------------------------------------------------------------- statistics
def statistic(values, stat: str) -> float:
    """``stat`` (mean | p95 | max | min) of ``values (k,)``; +inf entries stay +inf (a p95
    whose interpolation touches +inf is +inf). p95 is numpy's default ("linear") percentile."""
    x = np.sort(np.asarray(values, dtype=float).ravel())
    if x.size == 0:
        raise ValueError("statistic of no values")
    if stat == "mean":
        return float(x.mean()) if not np.isinf(x).any() else float(x[np.isinf(x)][0])
    if stat == "max":
        return float(x[-1])
    if stat == "min":
        return float(x[0])
    if stat == "p95":
        h = (x.size - 1) * 0.95
        lo = int(math.floor(h))
        hi = min(lo + 1, x.size - 1)
        f = h - lo
        if f == 0 or x[hi] == x[lo]:
            return float(x[lo])
        if np.isinf(x[hi]) or np.isinf(x[lo]):
            return float(x[hi]) if np.isinf(x[hi]) else float(x[lo])
        return float(x[lo] + f * (x[hi] - x[lo]))
    raise ValueError(f"statistic = {stat!r} is not one of {STATISTICS}")


def _statistics(problem: TuneProblem, out: dict, horizons: np.ndarray):
    """-> (every statistic {metric.stat: value}, censored {column: value} for the optimiser,
    never-counts {metric: runs that never got there})."""
    stats, censored, never = {}, {}, {}
    cols = [m for m in METRIC_DOCS if m in out and (problem.has_observer or m not in _OBSERVER_METRICS)]
    used = {o.column for o in problem.objectives} | {c.column for c in problem.constraints}
    for m in cols:
        v = np.asarray(out[m], dtype=float)
        nan = np.isnan(v)
        if m in NEVER_METRICS:
            never[m] = int(nan.sum())
            v_inf = np.where(nan, np.inf, v)
            v_cens = np.where(nan, horizons, v)
        else:
            v_inf = v_cens = v
        for s in STATISTICS:
            col = f"{m}.{s}"
            stats[col] = statistic(v_inf, s)
            if col in used:
                censored[col] = statistic(v_cens, s)
    return stats, censored, never


def pareto_mask(values: np.ndarray, directions) -> np.ndarray:
    """Non-dominated rows of ``values (k, m)`` (``directions``: "minimize"/"maximize" per
    column): row a is dominated when some row b is no worse in every column and better in
    one. Rows with equal values do not dominate each other."""
    v = np.asarray(values, dtype=float)
    if v.ndim != 2 or len(directions) != v.shape[1]:
        raise ValueError("values must be (k, m) with one direction per column")
    sign = np.array([1.0 if d == "minimize" else -1.0 for d in directions])
    w = v * sign
    if w.shape[0] == 0:
        return np.zeros(0, dtype=bool)
    le = (w[None, :, :] <= w[:, None, :]).all(axis=2)  # [a, b]: b no worse than a everywhere
    lt = (w[None, :, :] < w[:, None, :]).any(axis=2)   # [a, b]: b better than a somewhere
    return ~(le & lt).any(axis=1)


# ---------------------------------------------------------------------------- execution
class _Executor:
    """Evaluates runs of a trial: in this process, on a local pool, or on Dask."""

    def __init__(self, problem: TuneProblem, scheduler=None, client=None, workers=None,
                 retries=3, connect_timeout=10.0):
        self.problem, self.retries = problem, retries
        self.n = problem.n_runs
        self.pool = self.client = None
        self.own_client = False
        self.parts = 1
        if scheduler is not None or client is not None:
            self._connect(scheduler, client, connect_timeout)
        elif workers is not None and workers > 1 and self.n > 1:
            import multiprocessing as mp
            from concurrent.futures import ProcessPoolExecutor

            nw = min(workers, self.n)
            ctx = mp.get_context("fork" if "fork" in mp.get_all_start_methods() else "spawn")
            self.pool = ProcessPoolExecutor(max_workers=nw, mp_context=ctx,
                                            initializer=_worker_init)
            self.pool.submit(int).result()  # fork now, before any thread starts
            self.parts = nw

    def _connect(self, scheduler, client, timeout):
        try:
            import dask.distributed  # noqa: F401
        except ImportError:  # pragma: no cover - a declared dependency
            raise TuneError("--scheduler needs dask.distributed (pip install 'dask[distributed]')") from None
        if client is None:
            client = dask_connect(scheduler, timeout, TuneError)
            self.own_client = True
        self.client = client
        self.parts = max(1, sum(client.nthreads().values()))

    def _chunks(self, runs: list) -> list:
        cs = self.problem.chunk_size or math.ceil(len(runs) / self.parts)
        return [runs[i:i + cs] for i in range(0, len(runs), cs)]

    def evaluate(self, definition: dict, tag: str, runs=None) -> dict:
        """Runs ``runs`` (ids; default every run) of ``definition``: ``{"run": ...,
        <metric>: (k,) ..., <integrator statistic>: (k,) ...}`` in the order of ``runs``
        (:func:`encircle.sweep.compute_chunk`)."""
        key = hashlib.sha256(canonical_json(definition).encode()).hexdigest()
        runs = list(range(self.n)) if runs is None else [int(r) for r in runs]
        if self.client is not None:
            futs = [self.client.submit(_trial_chunk, definition, ids, False, key,
                                       key=f"encircle-tune-{key[:10]}-{tag}-{ids[0]}",
                                       retries=self.retries, pure=False)
                    for ids in self._chunks(runs)]
            try:
                parts = self.client.gather(futs)
            except dask_lost() as e:
                raise TuneError(f"lost the Dask scheduler ({type(e).__name__}): finished trials "
                                "are kept, rerun the same command to resume") from None
        elif self.pool is not None:
            from concurrent.futures.process import BrokenProcessPool

            try:
                futs = [self.pool.submit(_trial_chunk, definition, ids, False, key)
                        for ids in self._chunks(runs)]
                parts = [f.result() for f in futs]
            except BrokenProcessPool:
                raise TuneError("a local worker process died (out of memory?); finished trials "
                                "are kept: rerun the same command to resume") from None
        else:  # this process: one batch, the engine's threads over the cores
            parts = [_trial_chunk(definition, runs, True, key)]
        return _concat(parts)

    def close(self):
        if self.pool is not None:
            self.pool.shutdown(wait=True, cancel_futures=True)
        if self.own_client:
            with contextlib.suppress(Exception):  # a scheduler already gone
                self.client.close()


def _trial_chunk(definition: dict, runs, parallel: bool, key: str) -> dict:
    """A sweep chunk's metrics and statistics (no Results): the tune's task."""
    out = compute_chunk(definition, runs, parallel, False, key)
    del out["results"]
    return out


def _concat(parts: list) -> dict:
    if len(parts) == 1:
        return parts[0]
    return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}


def _horizons(definition: dict, n_runs: int) -> np.ndarray:
    plan = _plan_for(definition)
    return np.array([plan.point_spec(r // plan.count).t_end for r in range(n_runs)], dtype=float)


def _stages(n: int) -> list[int]:
    """Cumulative run counts of a staged trial: 2, 8, 32, ... (x4), then all ``n``."""
    out, k = [], 2
    while k < n:
        out.append(k)
        k *= 4
    return out + [n]


def _run_order(problem: TuneProblem) -> list[int]:
    """The order a trial's runs are evaluated in: start 0 at every grid point, then start 1,
    ... (so that a first stage meets every condition)."""
    c = problem.base.count
    return sorted(range(problem.n_runs), key=lambda r: (r % c, r // c))


def _monotone(c: Constraint) -> bool:
    """Whether the constraint's statistic over some of the runs bounds it over all of them
    on the violating side: a max only grows and a min only falls as runs are added."""
    return (c.statistic, c.op) in (("max", "<="), ("min", ">="))


def _prunable(problem: TuneProblem) -> bool:
    return problem.prune and (bool(problem.never_metrics) or
                              any(_monotone(c) for c in problem.constraints))


def _proven_violated(problem: TuneProblem, out: dict, horizons: np.ndarray) -> bool:
    """Whether the runs in ``out`` already prove a constraint violated for every superset:
    a monotone constraint's statistic beyond its bound, or a run that never converged."""
    for m in problem.never_metrics:
        if np.isnan(np.asarray(out[m], float)).any():
            return True
    for c in problem.constraints:
        if not _monotone(c):
            continue
        v = np.asarray(out[c.metric], dtype=float)
        if c.metric in NEVER_METRICS:
            v = np.where(np.isnan(v), horizons, v)
        if c.violation(statistic(v, c.statistic)) > 0:  # NaN: not proven
            return True
    return False


def _evaluate(problem: TuneProblem, ex: _Executor, values: dict, tag: str,
              prune: bool | None = None) -> dict:
    """Evaluate one parameter point: ``{"stats", "censored", "never", "violations",
    "feasible", "runs", "pruned"}``, or ``{"error": message}`` when the point is not a valid
    scenario. With pruning (``problem.prune`` unless ``prune`` says otherwise) the runs go
    in stages (:func:`_stages`) and stop once a constraint is proven violated: the
    statistics are then over the ``runs`` evaluated (``pruned`` True)."""
    defn = problem.definition(values)
    try:
        horizons = _horizons(defn, problem.n_runs)  # also builds (validates) every point
    except ConfigError as e:
        return {"error": " ".join(e.message.split())}
    n = problem.n_runs
    staged = _prunable(problem) if prune is None else (prune and _prunable(problem))
    order = _run_order(problem)
    parts, done = [], 0
    for k in (_stages(n) if staged else [n]):
        parts.append(ex.evaluate(defn, tag, order[done:k]))
        done = k
        out = _concat(parts)
        if k < n and _proven_violated(problem, out, horizons[out["run"]]):
            break
    lost = int(np.isnan(np.asarray(out["peak_dv"], dtype=float)).sum())
    if lost:  # peak_dv is defined for every run that has metrics at all
        return {"error": f"{lost} of {done} runs have no metrics (diverged, or a UAV moved "
                         "faster than uav.v_max allows: the integration is not a solution at "
                         "this point)"}
    stats, censored, never = _statistics(problem, out, horizons[out["run"]])
    violations = {c.label: c.violation(censored[c.column]) for c in problem.constraints}
    if problem.never_metrics:
        # a stopped trial's count is scaled to all n runs (its share of failures times n):
        # 1 failure in 2 runs must not look closer to feasible than 3 failures in 50
        violations[_NEVER_LABEL] = float(sum(never[m] for m in problem.never_metrics)) * n / done
    return {"stats": stats, "censored": censored, "never": never, "violations": violations,
            "feasible": all(v <= 0 for v in violations.values()),  # a pruned trial never is
            "runs": done, "pruned": done < n}


# ---------------------------------------------------------------------------- study
def _sampler(problem: TuneProblem, i: int):
    import optuna

    seed = int(np.random.SeedSequence([problem.seed, i]).generate_state(1)[0])
    if problem.sampler == "nsga2":
        return optuna.samplers.NSGAIISampler(population_size=problem.population, seed=seed)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        return optuna.samplers.TPESampler(seed=seed, n_startup_trials=problem.startup,
                                          multivariate=True)


class _FlockLock:
    """The journal's lock (optuna's lock interface, ``acquire``/``release``), by ``flock``:
    the kernel releases it when a process dies, so a killed tune leaves no stale lock (optuna's
    own file locks would make the next run wait for their grace period)."""

    def __init__(self, path: Path):
        self.path = path
        self.fd = None

    def acquire(self) -> bool:
        import fcntl

        self.fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        fcntl.flock(self.fd, fcntl.LOCK_EX)
        return True

    def release(self) -> None:
        if self.fd is not None:
            os.close(self.fd)
            self.fd = None


def _repair_journal(path: Path):
    """Drop a torn last line (a write cut by a kill): appends start on a fresh line."""
    if not path.exists():
        return
    data = path.read_bytes()
    if data and not data.endswith(b"\n"):
        with open(path, "r+b") as f:
            f.truncate(data.rfind(b"\n") + 1)


def _journal_backend(path: Path, lock: _FlockLock):
    from optuna.storages.journal import JournalFileBackend

    class _Journal(JournalFileBackend):
        """optuna's journal file, appended without an fsync per operation (a trial is ~15
        of them, and an fsync costs milliseconds): a killed process loses nothing the kernel
        already holds, and :meth:`sync` is called at most once a second between trials."""

        def append_logs(self, logs):
            text = "\n".join(json.dumps(log, separators=(",", ":")) for log in logs) + "\n"
            lock.acquire()
            try:
                with open(path, "ab") as f:
                    f.write(text.encode("utf-8"))
            finally:
                lock.release()

        def sync(self):
            fd = os.open(path, os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)

    return _Journal(str(path), lock_obj=lock)


def _open_study(out: Path, problem: TuneProblem):
    """-> (optuna study in ``out/study.journal``, its journal backend)."""
    import optuna
    from optuna.storages import JournalStorage

    journal = out / "study.journal"
    _repair_journal(journal)
    backend = _journal_backend(journal, _FlockLock(out / ".journal.lock"))
    try:
        study = optuna.create_study(study_name=problem.name, storage=JournalStorage(backend),
                                    directions=[o.direction for o in problem.objectives],
                                    sampler=_sampler(problem, 0), load_if_exists=True)
    except (ValueError, UnicodeDecodeError) as e:  # JSONDecodeError is a ValueError
        raise TuneError(f"{journal}: damaged, not a journal optuna can replay "
                        f"({type(e).__name__}): use another --out, or --overwrite to start "
                        "the study afresh") from None
    return study, backend


def _run_trial(study, trial, problem, ex, i):
    import optuna

    values = {p.key: p.suggest(trial) for p in problem.space}
    res = _evaluate(problem, ex, values, str(i))
    if "error" in res:
        trial.set_user_attr("encircle:error", res["error"])
        study.tell(trial, state=optuna.trial.TrialState.FAIL)
        return res
    trial.set_user_attr("encircle:stats", res["stats"])
    trial.set_user_attr("encircle:never", res["never"])
    trial.set_user_attr("encircle:censored", res["censored"])
    if res["pruned"]:  # stopped early: infeasible, statistics over the runs evaluated
        trial.set_user_attr("encircle:runs", res["runs"])
    for label, v in res["violations"].items():
        trial.set_constraint(label, v)
    vals = [res["censored"][o.column] for o in problem.objectives]
    if not all(math.isfinite(v) for v in vals):
        trial.set_user_attr("encircle:error", "an objective is not finite: " + ", ".join(
            f"{o.column} = {v}" for o, v in zip(problem.objectives, vals)))
        study.tell(trial, state=optuna.trial.TrialState.FAIL)
        return res
    study.tell(trial, vals)
    return res


def _optimise(study, problem: TuneProblem, ex: _Executor, n_trials: int, bar, on_trial,
              sync=None):
    from optuna.trial import Trial, TrialState

    trials = study.get_trials(deepcopy=False)
    live = [t for t in trials if not t.user_attrs.get("encircle:abandoned")]
    for t in live:  # a trial that was running when the process died
        if t.state != TrialState.RUNNING:
            continue
        i = t.user_attrs.get("encircle:index")
        if i is None or any(p.key not in t.params for p in problem.space):
            study._storage.set_trial_user_attr(t._trial_id, "encircle:abandoned", True)
            study.tell(t.number, state=TrialState.FAIL)
            continue
        study.sampler = _sampler(problem, i)
        _run_trial(study, Trial(study, t._trial_id), problem, ex, i)
    i = sum(1 for t in study.get_trials(deepcopy=False) if not t.user_attrs.get("encircle:abandoned"))
    bar.start(min(i, n_trials))
    synced = time.monotonic()
    while i < n_trials:
        study.sampler = _sampler(problem, i)
        trial = study.ask()
        trial.set_user_attr("encircle:index", i)
        res = _run_trial(study, trial, problem, ex, i)
        i += 1
        if sync is not None and (time.monotonic() - synced > 1.0 or i == n_trials):
            sync()  # to the disk at most once a second (a killed process loses nothing)
            synced = time.monotonic()
        bar.advance(res)
        if on_trial is not None:
            on_trial(i, n_trials)


# ---------------------------------------------------------------------------- tables
def _trials_table(study, problem: TuneProblem, n_trials: int):
    import pandas as pd
    from optuna.trial import TrialState

    rows = []
    for t in study.get_trials(deepcopy=False):
        if t.user_attrs.get("encircle:abandoned") or "encircle:index" not in t.user_attrs:
            continue
        if t.state not in (TrialState.COMPLETE, TrialState.FAIL) or \
                t.user_attrs["encircle:index"] >= n_trials:
            continue
        row = {"trial": int(t.user_attrs["encircle:index"])}
        row.update({p.key: t.params.get(p.key) for p in problem.space})
        stats = t.user_attrs.get("encircle:stats")
        ok = stats is not None and t.state == TrialState.COMPLETE
        row["state"] = "complete" if ok else "failed"
        viol = t.constraints if ok else {}
        row["feasible"] = bool(ok and all(v <= 0 for v in viol.values()))
        row["violation"] = float(sum(v for v in viol.values() if v > 0)) if ok else float("nan")
        runs = t.user_attrs.get("encircle:runs", problem.n_runs)
        row["runs"] = int(runs) if stats is not None else 0
        row["pruned"] = bool(ok and runs < problem.n_runs)
        for o in problem.objectives:
            row[o.column] = stats[o.column] if stats else float("nan")
        for c in problem.constraints:
            row[c.column] = stats[c.column] if stats else float("nan")
        for m, k in (t.user_attrs.get("encircle:never") or {}).items():
            row[f"{m}.never"] = k
        for k, v in (t.user_attrs.get("encircle:censored") or {}).items():
            if k.split(".")[0] in NEVER_METRICS:
                row[f"{k}.censored"] = v
        for k, v in (stats or {}).items():
            row.setdefault(k, v)
        row["error"] = t.user_attrs.get("encircle:error", "")
        rows.append(row)
    df = pd.DataFrame(rows)
    if len(df):
        df = df.sort_values("trial", kind="stable").drop_duplicates("trial").reset_index(drop=True)
    return df


def _pareto(table, problem: TuneProblem):
    cols = [o.column for o in problem.objectives]
    if not len(table):
        return table.iloc[0:0]
    feas = table[table["feasible"]]
    feas = feas.drop_duplicates(subset=problem.keys, keep="first")
    mask = pareto_mask(feas[cols].to_numpy(dtype=float), [o.direction for o in problem.objectives])
    p = feas[mask]
    asc = [o.direction == "minimize" for o in problem.objectives]
    p = p.sort_values(cols + ["trial"], ascending=asc + [True], kind="stable").reset_index(drop=True)
    p.insert(0, "rank", np.arange(1, len(p) + 1))
    drop = ["state", "feasible", "violation", "runs", "pruned", "error"] + \
        [c for c in p.columns if c.endswith(".censored")]
    return p.drop(columns=drop, errors="ignore")


# ---------------------------------------------------------------------------- outputs
def toml_text(d: dict) -> str:
    """A scenario (or sweep) table as TOML text (:func:`encircle.tomlio.to_toml`);
    ``tomllib.loads`` gives ``d`` back."""
    return to_toml(d)


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.6g}"
    return str(v)


def _write_best(out: Path, problem: TuneProblem, pareto) -> list[Path]:
    best = out / "best"
    best.mkdir(exist_ok=True)
    for f in best.glob("*.toml"):
        f.unlink()
    d = problem.base.definition
    paths = []
    for _, row in pareto.iterrows():
        k = int(row["rank"])
        values = {p.key: _py(row[p.key]) for p in problem.space}
        scen = problem.scenario_dict(values)
        scen["name"] = f"{problem.name} best {k}"
        head = [f"# {problem.name}: Pareto point {k} of {len(pareto)} (trial {int(row['trial'])}), "
                f"written by encircle tune",
                "# " + ", ".join(f"{p.key} = {_fmt(values[p.key])}" for p in problem.space)]
        head += [f"# {o.column} = {_fmt(row[o.column])} ({o.direction})" for o in problem.objectives]
        head += [f"# {c.label}: {_fmt(row[c.column])}" for c in problem.constraints]
        runs = f"{d['count']} random starts" if d["random"] else "1 start"
        if d["grid"]:
            runs += " at each of " + str(problem.base.n_points) + " grid points"
        head.append(f"# over {runs} (tune file: {Path(problem.file).name})")
        if d["random"]:
            head.append(f"# start s: encircle run {k}.toml --set initial.sample=s  (s = 0.."
                        f"{d['count'] - 1}); all of them: encircle sweep {k}-sweep.toml")
        text = "\n".join(head) + "\n\n" + toml_text(scen)
        path = best / f"{k}.toml"
        _atomic_write(path, lambda p, text=text: p.write_text(text))
        paths.append(path)
        if d["random"] or d["grid"]:
            sw = {"sweep": {"name": f"{problem.name}-best-{k}", "base": f"{k}.toml",
                            "convergence_threshold": d["threshold"]}}
            if d["grid"]:
                sw["grid"] = {key: vals for key, vals in d["grid"]}
            if d["random"]:
                sw["random"] = {"count": d["count"], **scen["initial"]}
            stext = f"# all the runs of Pareto point {k} ({problem.name})\n\n" + _sweep_toml(sw)
            _atomic_write(best / f"{k}-sweep.toml", lambda p, t=stext: p.write_text(t))
    return paths


def _sweep_toml(sw: dict) -> str:
    lines = ["[sweep]"] + [f"{toml_key(k)} = {toml_value(v)}" for k, v in sw["sweep"].items()]
    for t in ("grid", "random"):
        if t in sw:
            lines += ["", f"[{t}]"] + [f"{json.dumps(k) if '.' in k else toml_key(k)} = "
                                       f"{toml_value(v)}" for k, v in sw[t].items()]
    return "\n".join(lines) + "\n"


def _py(v):
    if isinstance(v, np.generic):
        return v.item()
    return v


def _references(out: Path, problem: TuneProblem, ex: _Executor):
    """The paper's five tau at the base values (every other key as in the base)."""
    import pandas as pd

    path = out / "reference.csv"
    if path.exists():
        return pd.read_csv(path)
    rows = []
    for tau in PAPER_TAUS:
        res = _evaluate(problem, ex, {"controller.tau": tau}, f"ref{tau:+g}", prune=False)
        if "error" in res:
            continue
        row = {"tau": tau, "feasible": res["feasible"],
               "violation": float(sum(v for v in res["violations"].values() if v > 0))}
        row.update({o.column: res["stats"][o.column] for o in problem.objectives})
        row.update({c.column: res["stats"][c.column] for c in problem.constraints})
        row.update({f"{m}.never": k for m, k in res["never"].items()})
        row.update({f"{k}.censored": v for k, v in res["censored"].items()
                    if k.split(".")[0] in NEVER_METRICS})
        rows.append(row)
    df = pd.DataFrame(rows)
    _atomic_write(path, lambda p: df.to_csv(p, index=False))
    return df


def _base_value(problem: TuneProblem, key: str):
    d = problem.base.definition["scenario"]
    for part in key.split("."):
        if not isinstance(d, dict) or part not in d:
            return None
        d = d[part]
    return d


def _tau_of(problem: TuneProblem, table):
    if "controller.tau" in table.columns:
        return table["controller.tau"].to_numpy(dtype=float)
    base = _base_value(problem, "controller.tau")
    return np.full(len(table), float(base) if base is not None else 0.0)


def _xy(df, col):
    """Plot coordinates of a column: "never" (+inf) shown at the horizon (censored)."""
    if col == "controller.tau" and col not in df and "tau" in df:
        return df["tau"].to_numpy(float)
    v = df[col].to_numpy(float) if col in df else np.full(len(df), np.nan)
    if col + ".censored" in df:
        c = df[col + ".censored"].to_numpy(float)
        v = np.where(np.isinf(v), c, v)
    return v


def _plot(out: Path, problem: TuneProblem, table, pareto, refs) -> Path:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.colors import Normalize
    from matplotlib.figure import Figure

    objs = problem.objectives
    if len(objs) >= 2:
        xcol, ycol = objs[0].column, objs[1].column
    elif problem.constraints:
        xcol, ycol = objs[0].column, problem.constraints[0].column
    else:  # one objective against the first tuned key
        xcol, ycol = problem.keys[0], objs[0].column
    fig = Figure(figsize=(7.5, 5.8))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    norm, cmap = Normalize(-0.5, 0.5), "coolwarm"
    ok = table[table["state"] == "complete"] if len(table) else table
    ys = []
    if len(ok):
        fea, inf = ok[ok["feasible"]], ok[~ok["feasible"]]
        if len(inf):
            never = np.zeros(len(inf), dtype=bool)
            for m in problem.never_metrics:
                never |= inf.get(f"{m}.never", 0).to_numpy() > 0 if f"{m}.never" in inf else False
            stopped = inf["pruned"].to_numpy(bool) if "pruned" in inf else np.zeros(len(inf), bool)
            for sel, mk, lab in ((~never & ~stopped, "x", "infeasible trials"),
                                 (never & ~stopped, ">", "infeasible: some runs never converge "
                                                         "(drawn at the horizon)"),
                                 (stopped, ".", "infeasible, stopped early: statistics over "
                                                "the runs done")):
                if sel.any():
                    ax.scatter(_xy(inf, xcol)[sel], _xy(inf, ycol)[sel], s=18, marker=mk,
                               c="0.65", lw=0.9, label=f"{lab} ({int(sel.sum())})")
                    ys.append(_xy(inf, ycol)[sel])
        sc = None
        if len(fea):
            sc = ax.scatter(_xy(fea, xcol), _xy(fea, ycol), s=22, c=_tau_of(problem, fea),
                            cmap=cmap, norm=norm, edgecolors="none",
                            label=f"feasible trials ({len(fea)})")
            ys.append(_xy(fea, ycol))
    else:
        sc = None
    if len(pareto):
        pp = pareto.sort_values(xcol, kind="stable")
        sc = ax.scatter(_xy(pp, xcol), _xy(pp, ycol), s=64, c=_tau_of(problem, pp), cmap=cmap,
                        norm=norm, edgecolors="k", linewidths=1.2,
                        label=f"Pareto points ({len(pareto)})", zorder=3)
        if len(objs) >= 2:
            ax.plot(_xy(pp, xcol), _xy(pp, ycol), color="k", lw=0.7, drawstyle="steps-post",
                    zorder=2)
        ax.annotate("best/1.toml", (_xy(pareto, xcol)[0], _xy(pareto, ycol)[0]), xytext=(20, -35),
                    textcoords="offset points", fontsize=8,
                    arrowprops=dict(arrowstyle="->", lw=0.8, color="k"))
    if refs is not None and len(refs):
        rx, ry = _xy(refs, xcol), _xy(refs, ycol)
        ys.append(ry)
        for (_, r), x, y in zip(refs.iterrows(), rx, ry):
            if not (np.isfinite(x) and np.isfinite(y)):
                continue
            face = _cmap_color(cmap, norm(r["tau"])) if r["feasible"] else "white"
            ax.scatter([x], [y], s=160, marker="*", facecolors=[face], edgecolors="k",
                       linewidths=1.0, zorder=4)
            ax.annotate(f"tau = {r['tau']:g}", (x, y), xytext=(7, 3), textcoords="offset points",
                        fontsize=7)
        ax.scatter([], [], s=160, marker="*", facecolors="white", edgecolors="k",
                   label="the paper's five tau at the base gains (hollow: infeasible)")
    for c in problem.constraints:
        if c.column == ycol:
            ax.axhline(c.bound, color="k", ls="--", lw=0.8)
            ax.annotate(f"constraint {c.label}", (0.0, c.bound), xycoords=("axes fraction", "data"),
                        xytext=(4, 3), textcoords="offset points", ha="left", fontsize=7)
        if c.column == xcol:
            ax.axvline(c.bound, color="k", ls="--", lw=0.8)
    yv = np.concatenate(ys) if ys else np.zeros(0)
    yv = yv[np.isfinite(yv) & (yv > 0)]
    if ycol not in problem.keys and yv.size and yv.max() / yv.min() > 30:
        ax.set_yscale("log")
    ax.set_xlabel(_axis_label(xcol))
    ax.set_ylabel(_axis_label(ycol))
    ax.set_title(f"{problem.name}: {len(table)} trials x {problem.n_runs} runs, "
                 f"{_SAMPLER_NAMES[problem.sampler]}", fontsize=10)
    if sc is not None:
        fig.colorbar(sc, ax=ax).set_label("tau")
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.12), ncol=2, frameon=False)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    path = out / "pareto.png"
    _atomic_write(path, lambda p: fig.savefig(p, dpi=110, format="png"))
    return path


def _cmap_color(cmap, x):
    import matplotlib

    return matplotlib.colormaps[cmap](x)


def _axis_label(col: str) -> str:
    if col == "controller.tau":
        return "tau"
    if col.rpartition(".")[2] not in STATISTICS:
        return col
    m, _, s = col.rpartition(".")
    unit = METRICS[m].unit if m in METRICS else ""  # UDUNITS: "m s-2", "s"; "1" for a count
    return f"{s} of {m} over the runs" + (f" ({unit})" if unit and unit != "1" else "")


_HTML = """<!doctype html>
<html><head><meta charset="utf-8"><title>encircle tune: {{ p.name }}</title>
<style>body{font-family:sans-serif;max-width:60em;margin:2em auto;color:#222}
table{border-collapse:collapse;font-size:0.85em}td,th{border:1px solid #ccc;padding:2px 6px;
text-align:right}th{background:#f3f3f3}code{background:#f3f3f3;padding:0 3px}</style></head>
<body>
<h1>encircle tune: {{ p.name }}</h1>
<p>{{ p.n_runs }} runs per trial ({{ runs }}), {{ n_trials }} trials with optuna's
{{ sampler }} (seed {{ p.seed }}): {{ n_feasible }} feasible, {{ n_failed }} failed,
{{ pareto|length }} Pareto point(s).{% if n_pruned %} {{ n_pruned }} infeasible trial(s) were
stopped early, once a constraint was proven violated ({{ n_runs_done }} runs simulated in
all).{% endif %} {{ elapsed }}</p>
<ul>
<li>space: {% for s in space %}<code>{{ s }}</code>{% if not loop.last %}, {% endif %}{% endfor %}</li>
<li>objectives: {% for o in p.objectives %}{{ o.direction }} <code>{{ o.column }}</code>{% if not loop.last %}, {% endif %}{% endfor %}</li>
<li>constraints: {% for c in constraints %}<code>{{ c }}</code>{% if not loop.last %}, {% endif %}{% else %}none{% endfor %}</li>
</ul>
{% if answer %}<p><b>Answer:</b> {{ answer }}</p>{% else %}<p><b>No feasible point was found.</b></p>{% endif %}
<img src="data:image/png;base64,{{ png }}" alt="objective space" style="max-width:100%">
<h2>Pareto points</h2>
{{ pareto_html|safe }}
<p>Row <i>k</i> is the complete scenario file <code>best/k.toml</code>.</p>
{% if refs_html %}<h2>The paper's five tau at the base values</h2>{{ refs_html|safe }}{% endif %}
<p>Every trial: <code>trials.csv</code>; optuna's storage: <code>study.journal</code>.</p>
</body></html>
"""


def _answer(problem: TuneProblem, pareto) -> str:
    """Row 1 of the Pareto table (best by the first objective) in words."""
    b = pareto.iloc[0]
    cols = [o.column for o in problem.objectives]
    cols += [c.column for c in problem.constraints if c.column not in cols]
    return (", ".join(f"{k} = {_fmt(_py(b[k]))}" for k in problem.keys) + " -> " +
            ", ".join(f"{c} = {b[c]:.4g}" for c in cols))


def _summary_html(out: Path, problem, table, pareto, refs, elapsed) -> Path:
    import base64

    import jinja2

    d = problem.base.definition
    runs = (f"{d['count']} random starts" if d["random"] else "1 start") + \
        (f" x {problem.base.n_points} grid points" if d["grid"] else "")
    shown = ["rank", "trial"] + problem.keys + [o.column for o in problem.objectives] + \
        [c.column for c in problem.constraints if c.column not in {o.column for o in problem.objectives}]
    fmt = {c: (lambda v: f"{v:.4g}") for c in shown if c not in ("rank", "trial")}
    pareto_html = pareto[shown].to_html(index=False, formatters=fmt, border=0) if len(pareto) else "<p>none</p>"
    refs_html = refs.to_html(index=False, float_format=lambda v: f"{v:.4g}", border=0) \
        if refs is not None and len(refs) else ""
    answer = ""
    if len(pareto):
        answer = _answer(problem, pareto) + " (best/1.toml)"
    png = base64.b64encode((out / "pareto.png").read_bytes()).decode()
    html = jinja2.Environment(autoescape=True).from_string(_HTML).render(
        p=problem, runs=runs, n_trials=len(table), sampler=_SAMPLER_NAMES[problem.sampler],
        n_feasible=int(table["feasible"].sum()) if len(table) else 0,
        n_failed=int((table["state"] == "failed").sum()) if len(table) else 0,
        n_pruned=int(table["pruned"].sum()) if "pruned" in table else 0,
        n_runs_done=int(table["runs"].sum()) if "runs" in table else 0,
        pareto=pareto, space=[_space_text(p) for p in problem.space],
        constraints=[c.label for c in problem.constraints], answer=answer, png=png,
        pareto_html=pareto_html, refs_html=refs_html,
        elapsed=f"This session: {elapsed:.1f} s." if elapsed is not None else "")
    path = out / "summary.html"
    _atomic_write(path, lambda p: p.write_text(html))
    return path


_SAMPLER_NAMES = {"nsga2": "NSGA-II", "tpe": "TPE"}


def _space_text(p: Param) -> str:
    if p.kind == "choice":
        return f"{p.key} in {list(p.choices)}"
    return f"{p.key} in [{p.low:g}, {p.high:g}]" + (" (log)" if p.log else "")


# ---------------------------------------------------------------------------- driver
_OUTPUTS = ("manifest.json", "study.journal", "trials.csv", "pareto.csv", "pareto.png",
            "reference.csv", "summary.html")


def _open_out(out: Path, problem: TuneProblem, overwrite: bool):
    man = out / "manifest.json"
    if overwrite:
        import shutil

        for f in _OUTPUTS:
            (out / f).unlink(missing_ok=True)
        shutil.rmtree(out / "best", ignore_errors=True)
    elif man.exists():
        try:
            old = json.loads(man.read_text()).get("hash")
        except (OSError, ValueError):
            old = None
        if old != problem.hash:
            raise TuneError(f"{out}: holds a study of a different tune problem (store "
                            f"{str(old)[:12]}, {problem.file} gives {problem.hash[:12]}): use "
                            "another --out, or --overwrite to discard it")
    elif (out / "study.journal").exists():
        raise TuneError(f"{out}: holds a study without a manifest: use another --out, or "
                        "--overwrite to discard it")
    for t in out.glob(".tmp-*"):
        t.unlink(missing_ok=True)
    if not man.exists():
        text = json.dumps({"format": FORMAT, "hash": problem.hash, "name": problem.name,
                           "file": problem.file, "runs_per_trial": problem.n_runs}, indent=1)
        _atomic_write(man, lambda p: p.write_text(text))


class _Bar:
    """Trials done, runs/s, best feasible value, ETA on stderr (rich); silent when disabled
    or not a terminal."""

    def __init__(self, problem: TuneProblem, total: int, enabled: bool):
        self.problem, self.total = problem, total
        self.enabled = enabled and sys.stderr.isatty()
        self.bar = None
        self.best = None
        self.n_feasible = 0
        self.runs = 0
        self.n_pruned = 0

    def start(self, done: int):
        self.t0, self.n0, self.done = time.perf_counter(), done, done
        if not self.enabled:
            return
        from rich.console import Console
        from rich.progress import (BarColumn, MofNCompleteColumn, Progress, TextColumn,
                                   TimeElapsedColumn, TimeRemainingColumn)

        self.bar = Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                            TextColumn("trials {task.fields[info]}"), TimeElapsedColumn(),
                            TextColumn("ETA"), TimeRemainingColumn(),
                            console=Console(stderr=True), transient=False)
        self.bar.start()
        self.task = self.bar.add_task(self.problem.name, total=self.total, completed=done, info="")

    def advance(self, res: dict):
        self.done += 1
        self.runs += res.get("runs", 0)
        self.n_pruned += bool(res.get("pruned"))
        o = self.problem.objectives[0]
        if res.get("feasible"):
            self.n_feasible += 1
            v = res["stats"][o.column]
            if self.best is None or (v < self.best if o.direction == "minimize" else v > self.best):
                self.best = v
        if self.bar is not None:
            rate = self.runs / max(time.perf_counter() - self.t0, 1e-9)
            best = f"best {o.column} {self.best:.4g}" if self.best is not None else "none feasible yet"
            stopped = f", {self.n_pruned} stopped early" if self.n_pruned else ""
            self.bar.update(self.task, advance=1, info=f"{rate:,.0f} runs/s{stopped}, {best}")

    def stop(self):
        if self.bar is not None:
            self.bar.stop()


def tune(source, out=None, *, overrides=(), trials: int | None = None,
         scheduler: str | None = None, client=None, workers: int | None = None,
         progress: bool = True, overwrite: bool = False, retries: int = 3,
         connect_timeout: float = 10.0, on_trial=None):
    """Run (or resume) a tune file's study into ``out``; returns the Pareto table.

    Parameters
    ----------
    source : path, dict or TuneProblem
        A tune file (see the module docstring), its parsed contents, or :func:`load_tune`'s
        result.
    out : path, optional
        Output directory (default ``out/<name>``); a study already in it is resumed.
    overrides : sequence of str
        ``KEY=VALUE`` changes to the file (``"tune.trials=20"``).
    trials : int, optional
        Total trials (overrides ``[tune] trials``); more than the study has continues it.
    scheduler : str, optional
        A Dask distributed scheduler address; each trial's runs are submitted there.
    client : dask.distributed.Client, optional
        An existing client instead of ``scheduler`` (not closed here).
    workers : int, optional
        Local worker processes: default (or ``1``) this process, the engine's threads
        spreading each batch over the cores; ``k >= 2`` a pool of k forked processes.
    progress : bool
        Progress bar on stderr (when it is a terminal).
    overwrite : bool
        Discard what ``out`` holds first.
    retries, connect_timeout
        Dask task retries, seconds to wait for the scheduler.
    on_trial : callable, optional
        ``on_trial(n_done, n_total)`` after each trial (for tests and hooks).

    Returns
    -------
    pandas.DataFrame
        ``pareto.csv``: one row per feasible non-dominated trial, best first by the first
        objective: ``rank, trial, <space keys>, <objective and constraint columns>,
        <metric>.never, <metric>.<statistic> ...`` (every statistic of every metric).
    """
    problem = source if isinstance(source, TuneProblem) else load_tune(source, overrides)
    n_trials = problem.trials if trials is None else trials
    if isinstance(n_trials, bool) or not isinstance(n_trials, int) or n_trials < 1:
        raise TuneError(f"trials = {n_trials!r} is out of range: must be an integer >= 1")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise TuneError(f"workers = {workers!r} is out of range: must be an integer >= 1")
    out = Path(out) if out is not None else Path("out") / problem.name
    import optuna

    t0 = time.perf_counter()
    level = optuna.logging.get_verbosity()
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    with _locked(out, TuneError, "another encircle tune is writing to this directory"):
        _open_out(out, problem, overwrite)
        ex = _Executor(problem, scheduler, client, workers, retries, connect_timeout)
        bar = _Bar(problem, n_trials, progress)
        try:
            study, backend = _open_study(out, problem)
            try:
                _optimise(study, problem, ex, n_trials, bar, on_trial, backend.sync)
            finally:
                bar.stop()
            refs = _references(out, problem, ex) if problem.reference and \
                "controller.tau" not in problem.base.grid_keys else None
        finally:
            ex.close()
            optuna.logging.set_verbosity(level)
        table = _trials_table(study, problem, n_trials)
        if len(table) and (table["state"] == "failed").all():
            raise TuneError(f"{problem.file}: every trial failed, e.g. {table['error'].iloc[0]}")
        pareto = _pareto(table, problem)
        _atomic_write(out / "trials.csv", lambda p: table.to_csv(p, index=False))
        _atomic_write(out / "pareto.csv", lambda p: pareto.to_csv(p, index=False))
        _write_best(out, problem, pareto)
        _plot(out, problem, table, pareto, refs)
        _summary_html(out, problem, table, pareto, refs, time.perf_counter() - t0)
    return pareto


def cli_tune(args) -> int:
    """The ``encircle tune`` command (registered in :mod:`encircle.cli`)."""
    if args.trials is not None and args.trials < 1:
        raise TuneError(f"encircle tune: --trials {args.trials} must be >= 1")
    if args.workers is not None and args.workers < 1:
        raise TuneError(f"encircle tune: --workers {args.workers} must be >= 1")
    problem = load_tune(args.file, args.overrides)
    out = Path(args.out) if args.out else Path("out") / Path(args.file).stem
    t0 = time.perf_counter()
    done = []
    pareto = tune(problem, out, trials=args.trials, scheduler=args.scheduler,
                  workers=args.workers, progress=not args.quiet, overwrite=args.overwrite,
                  on_trial=lambda i, n: done.append(i))
    if not args.quiet:
        n = args.trials or problem.trials
        msg = (f"{problem.name}: {n} trials x {problem.n_runs} runs ({len(done)} trials computed "
               f"now, in {time.perf_counter() - t0:.1f} s), ")
        if len(pareto):
            msg += f"{len(pareto)} Pareto point(s); best: " + _answer(problem, pareto)
        else:
            msg += "no feasible point"
        print(msg)
        print(f"wrote {out / 'pareto.csv'}, {out / 'pareto.png'}, {out / 'summary.html'}, "
              f"{out / 'best'}/")
    return 0
