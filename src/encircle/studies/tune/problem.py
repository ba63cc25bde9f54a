"""The tune file -> a validated :class:`TuneProblem`: the base runs every trial repeats, the
search space, the objectives and the constraints, each a statistic of a metric over a
trial's runs. The tune file's format: :doc:`/formats/tune`.

``convergence_time`` and ``speed_est_time`` (:data:`NEVER_METRICS`) are NaN for a run that
never gets there; in the statistics such a run counts as +inf. A problem using one of them
in an objective or a constraint gets one more constraint, "every run converged"
(:mod:`encircle.studies.tune.evaluation`), and each such objective or constraint says what
the optimiser sees of a run that never got there (``censoring``: ``"horizon"`` or
``"graded"``, :mod:`encircle.studies.tune.censoring`).
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import json
import math
import os
import re
from dataclasses import dataclass
from pathlib import Path

from encircle.errors import ValidationError
from encircle.io.canonical import canonical_json
import numpy as np

from encircle.io.checking import (
    ConfigError,
    Context,
    check_keys,
    is_number,
    read_count,
    read_str,
    show_file_value,
)
from encircle.io.overrides import apply_unsets, deep_merge, parse_overrides, remove_path
from encircle.io.scenario_file import (
    is_sweep_data,
    read_scenario_changes,
    resolve_scenario_dict,
    scenario_from_dict,
)
from encircle.io.tomlio import read_toml
from encircle.measure.metrics import METRIC_DOCS
from encircle.model.limits import MAX_RUNS, MAX_TRIALS, SEED_MAX
from encircle.studies.sweep.file import check_grid_key, load_sweep, sweep_from_dict
from encircle.studies.sweep.plan import point_dict
from encircle.studies.sweep.store import SweepError
from encircle.studies.tune.censoring import CENSORING, default_censoring

__all__ = ["load_tune", "TuneProblem", "Param", "Objective", "Constraint", "TuneError",
           "STATISTICS", "NEVER_METRICS", "OBSERVER_METRICS", "FORMAT"]

#: output format version (part of the problem hash); 2: staged evaluation (``prune``)
FORMAT = 2

#: statistics over the runs of a trial
STATISTICS = ("mean", "p95", "max", "min")

#: metrics that are NaN for a run that never gets there (counted as +inf)
NEVER_METRICS = ("convergence_time", "speed_est_time")
#: metrics that need a speed observer in the base scenario
OBSERVER_METRICS = ("speed_est_time", "speed_est_rms", "speed_est_max")
_TOP_KEYS = ("base", "space", "objectives", "constraints", "tune")
_TUNE_KEYS = ("trials", "seed", "sampler", "population", "startup", "reference", "chunk_size",
              "name", "prune")
_SAMPLERS = ("nsga2", "tpe")


class TuneError(SweepError):
    """A tune that cannot proceed (output directory, lock, scheduler): one-line message. A
    :class:`~encircle.studies.sweep.store.SweepError`, since a tune runs the sweep machinery."""


# ---------------------------------------------------------------------------- problem
@dataclass(frozen=True)
class Param:
    """One search dimension: ``kind`` is ``"float"``, ``"int"`` or ``"choice"``.

    Choices are strings, numbers, booleans, or tables and lists (a whole ``target``, a
    ``wind.velocity``). Optuna's categorical values are scalars only, so when any choice is
    a table or a list every choice goes to optuna, and into the tables
    (``trials.csv``, ``pareto.csv``), as its canonical JSON text (:meth:`cell`), as a
    sweep's summary writes a table value.
    """

    key: str
    kind: str
    low: float | None = None
    high: float | None = None
    log: bool = False
    choices: tuple = ()

    @property
    def encoded(self) -> bool:
        """Whether the choices go to optuna as JSON texts (some choice is a table or list)."""
        return any(isinstance(c, (dict, list)) for c in self.choices)

    def cell(self, v):
        """Value ``v`` of this dimension as optuna and the tables hold it."""
        return canonical_json(v) if self.encoded else v

    def suggest(self, trial):
        """Draw (or read back) this dimension's value in an optuna trial."""
        if self.kind == "float":
            return trial.suggest_float(self.key, self.low, self.high, log=self.log)
        if self.kind == "int":
            return trial.suggest_int(self.key, int(self.low), int(self.high), log=self.log)
        v = trial.suggest_categorical(self.key, [self.cell(c) for c in self.choices])
        return self.value(v)

    def value(self, v):
        """A value of this dimension as a table or optuna gives it back (a numpy or pandas
        scalar, an encoded choice, a float for an integer) -> the value as the space
        declares it: an ``int``, a ``float``, or the choice itself."""
        if isinstance(v, np.generic):
            v = v.item()
        if self.kind == "int":
            return int(v)
        if self.kind == "float":
            return float(v)
        if self.encoded and isinstance(v, str):
            v = json.loads(v)
        for c in self.choices:
            if canonical_json(c) == canonical_json(v):
                return c
        for c in self.choices:  # 250 read back as 250.0 from a column of numbers
            if is_number(c) and is_number(v) and c == v:
                return c
        return v

    def spec(self) -> dict:
        """JSON-able description (part of the problem hash)."""
        if self.kind == "choice":
            return {"key": self.key, "choices": list(self.choices)}
        return {"key": self.key, "kind": self.kind, "range": [self.low, self.high], "log": self.log}


@dataclass(frozen=True)
class Objective:
    """``statistic`` of ``metric`` over a trial's runs, to ``direction`` (minimize|maximize).
    ``censoring`` (a time metric of :data:`NEVER_METRICS` only, else None): what the
    optimiser sees of a run that never got there (:mod:`encircle.studies.tune.censoring`)."""

    metric: str
    statistic: str
    direction: str = "minimize"
    censoring: str | None = None

    @property
    def column(self) -> str:
        return f"{self.metric}.{self.statistic}"


@dataclass(frozen=True)
class Constraint:
    """``statistic`` of ``metric`` ``op`` (``"<="`` or ``">="``) ``bound``; ``censoring`` as
    for :class:`Objective` (default ``"graded"`` for a time metric)."""

    metric: str
    statistic: str
    op: str
    bound: float
    censoring: str | None = None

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
    """A validated tune file (its format: :doc:`/formats/tune`).

    Attributes
    ----------
    file, name : str
    base : encircle.studies.sweep.Sweep
        The runs of every trial (its definition; the tuned keys are set on its scenario).
    space : tuple of Param
    objectives : tuple of Objective
    constraints : tuple of Constraint
    trials, seed, population, startup : int
    sampler : str
    reference : bool
    prune : bool
        Evaluate a trial's runs in stages and stop once a constraint is proven violated
        (see "Early stopping" in :mod:`encircle.studies.tune.evaluation`).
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
        d["scenario"] = point_dict(d["scenario"], [(k, None) for k in keys],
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


def load_tune(source, overrides=(), unset=()) -> TuneProblem:
    """Read and validate a tune file (a path, or an already parsed dict).

    ``overrides`` are ``KEY=VALUE`` strings (``--set tune.trials=20``), applied after the
    keys ``unset`` are taken out (``--unset``; a key under ``base.scenario.`` is taken out
    of the base's scenario too: added to ``[base.scenario] unset``). Every problem is a
    one-line :class:`~encircle.io.checking.ConfigError` naming the key.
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
    data = apply_unsets(data, unset, file, patches=[("base", "scenario")])
    data = deep_merge(data, parse_overrides(overrides))
    ctx = Context(file)
    check_keys(ctx, data, _TOP_KEYS)
    if "base" not in data:
        ctx.fail("base", "base is missing: give [base] with file = \"scenario.toml\" and/or "
                         "inline [base.scenario] / [base.random] tables")
    t = data.get("tune", {})
    check_keys(ctx, t, _TUNE_KEYS, "tune")
    name = read_str(ctx, "tune.name", t.get("name", path.stem))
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
    trials = read_count(ctx, "tune.trials", t.get("trials", 100), 1, MAX_TRIALS)
    seed = read_count(ctx, "tune.seed", t.get("seed", 0), 0, SEED_MAX)
    sampler = read_str(ctx, "tune.sampler", t.get("sampler", "nsga2"))
    if sampler not in _SAMPLERS:
        ctx.range_error("tune.sampler", sampler, "one of " + ", ".join(repr(s) for s in _SAMPLERS))
    if "population" in t and sampler != "nsga2":
        ctx.fail("tune.population", "tune.population applies to sampler = \"nsga2\" only")
    if "startup" in t and sampler != "tpe":
        ctx.fail("tune.startup", "tune.startup applies to sampler = \"tpe\" only")
    population = read_count(ctx, "tune.population", t.get("population", 20), 2, MAX_TRIALS)
    startup = read_count(ctx, "tune.startup", t.get("startup", 10), 1, MAX_TRIALS)
    reference = t.get("reference", True)
    if not isinstance(reference, bool):
        ctx.type_error("tune.reference", reference, "true or false")
    prune = t.get("prune", True)
    if not isinstance(prune, bool):
        ctx.type_error("tune.prune", prune, "true or false")
    chunk = t.get("chunk_size")
    if chunk is not None:
        chunk = read_count(ctx, "tune.chunk_size", chunk, 1, MAX_RUNS)
    spec = {"format": FORMAT, "base": base.definition, "space": [p.spec() for p in space],
            "objectives": [_spec(o) for o in objectives],
            "constraints": [_spec(c) for c in constraints], "seed": seed,
            "sampler": sampler, "population": population if sampler == "nsga2" else None,
            "startup": startup if sampler == "tpe" else None, "optuna": _optuna_version(),
            "prune": prune}
    h = hashlib.sha256(canonical_json(spec).encode()).hexdigest()
    return TuneProblem(file=file, name=name, base=base, space=space, objectives=objectives,
                       constraints=constraints, trials=trials, seed=seed, sampler=sampler,
                       population=population, startup=startup, reference=reference,
                       prune=prune, chunk_size=chunk, hash=h)


def _spec(item) -> dict:
    """An objective's or a constraint's part of the problem hash: a censoring at the horizon
    (what every time metric had before graded times) or none is left out, so that a tune
    file whose meaning did not change keeps its hash (and its output directory)."""
    d = dataclasses.asdict(item)
    if d.get("censoring") in (None, "horizon"):
        d.pop("censoring", None)
    return d


def _optuna_version() -> str:
    try:
        import optuna
    except ImportError:  # pragma: no cover - a declared dependency
        raise TuneError("encircle tune needs optuna (pip install 'optuna>=5.0')") from None
    return optuna.__version__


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
    check_keys(ctx, b, ("file", "scenario", "random", "grid", "sweep"), "base")
    inline = {k: b[k] for k in ("scenario", "random", "grid", "sweep") if k in b}
    for k, v in inline.items():
        if not isinstance(v, dict):
            ctx.type_error(f"base.{k}", v, "a table")
    sw = dict(inline.get("sweep", {}))
    for k in sw:
        if k not in ("name", "chunk_size", "convergence_threshold"):
            ctx.unknown(f"base.sweep.{k}", ["chunk_size", "convergence_threshold", "name"])
    sw.setdefault("name", name)
    unset, changes = read_scenario_changes(ctx, inline.get("scenario", {}), "base.scenario")
    if "scenario" in inline:  # a recorded target's file is relative to the tune file
        inline["scenario"] = resolve_scenario_dict(changes, ctx.file, base_dir,
                                                   prefix="base.scenario.")
    data = {k: v for k, v in inline.items() if k != "sweep"}
    if "file" in b:
        fname = read_str(ctx, "base.file", b["file"])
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
            f_unset, f_changes = read_scenario_changes(Context(fpath), fdata.get("scenario", {}))
            f_changes = resolve_scenario_dict(f_changes, str(fpath), fpath.parent,
                                              prefix="scenario.")
            for p in unset:  # the tune's unset takes the key from the sweep's changes too
                remove_path(f_changes, p)
            unset = list(dict.fromkeys([*f_unset, *unset]))  # both take it from the base
            fdata["scenario"] = f_changes
            if "random" in data:
                fdata.pop("random", None)  # the tune file's [base.random] replaces the file's
            data = deep_merge({k: v for k, v in fdata.items() if k != "sweep"}, data)
            sw = {**fsw, **sw}
        else:
            scenario_from_dict(fdata, file=str(fpath), base_dir=fpath.parent)  # errors name it
            sw["base"] = str(fpath.resolve())
    data["sweep"] = sw
    if unset:  # taken out of the base scenario by the sweep reader
        data.setdefault("scenario", {})["unset"] = [".".join(p) for p in unset]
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
            check_grid_key(ctx, skey, key, merged)
        except ConfigError as e:
            raise ConfigError(ctx.file, e.message.replace("a grid key", "a space key"), skey) from None
        if key in grid_keys or (key == "n" and "initial.n" in grid_keys) or \
                (key == "initial.n" and "n" in grid_keys):
            ctx.fail(skey, f"{skey} is also a key of base.grid: a key is either tuned or a condition")
        p = _param(ctx, skey, key, v)
        for x in ((p.low, p.high) if p.kind != "choice" else p.choices):
            try:
                scenario_from_dict(point_dict(merged, [(key, None)], (x,)), file=ctx.file,
                                   base_dir=".")
            except ConfigError as e:
                raise ConfigError(ctx.file, f"{skey}: value {show_file_value(x)}: {e.message}", skey) from None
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
                    isinstance(c, (str, bool, int, float, dict, list)) for c in ch):
                ctx.type_error(f"{skey}.choices", ch, "a non-empty list of strings, numbers, "
                                                      "booleans, tables or lists")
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
    if not (isinstance(v, list) and len(v) == 2 and all(is_number(x) for x in v)):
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
    m = read_str(ctx, f"{where}.metric", d["metric"])
    if m not in METRIC_DOCS:
        ctx.range_error(f"{where}.metric", m, "one of " + ", ".join(METRIC_DOCS))
    if m in OBSERVER_METRICS and not observer:
        ctx.fail(f"{where}.metric", f"{where}.metric = {m!r} needs a speed observer in the base "
                                    "scenario (observer = \"fractional\" or \"linear\")")
    if "statistic" not in d:
        ctx.fail(f"{where}.statistic", f"{where}.statistic is missing: one of {', '.join(STATISTICS)}")
    s = read_str(ctx, f"{where}.statistic", d["statistic"])
    if s not in STATISTICS:
        ctx.range_error(f"{where}.statistic", s, "one of " + ", ".join(repr(x) for x in STATISTICS))
    return m, s


def _objective(ctx, i, d, observer) -> Objective:
    where = f"objectives[{i}]"
    check_keys(ctx, d, ("metric", "statistic", "direction", "censoring"), where)
    m, s = _metric_stat(ctx, where, d, observer)
    direction = read_str(ctx, f"{where}.direction", d.get("direction", "minimize"))
    if direction not in ("minimize", "maximize"):
        ctx.range_error(f"{where}.direction", direction, "one of 'minimize', 'maximize'")
    return Objective(m, s, direction, _censoring(ctx, where, d, m, "objective"))


def _censoring(ctx, where, d, metric, kind) -> str | None:
    """``censoring`` of a time metric (:data:`NEVER_METRICS`; its default by ``kind``), or
    None for any other metric, where it cannot be given."""
    if metric not in NEVER_METRICS:
        if "censoring" in d:
            ctx.fail(f"{where}.censoring", f"{where}.censoring applies to a time metric that "
                                           f"can be never ({', '.join(NEVER_METRICS)}) only")
        return None
    c = read_str(ctx, f"{where}.censoring", d.get("censoring", default_censoring(kind)))
    if c not in CENSORING:
        ctx.range_error(f"{where}.censoring", c, "one of " + ", ".join(repr(x) for x in CENSORING))
    return c


def _constraint(ctx, i, d, observer) -> Constraint:
    where = f"constraints[{i}]"
    check_keys(ctx, d, ("metric", "statistic", "<=", ">=", "censoring"), where)
    m, s = _metric_stat(ctx, where, d, observer)
    ops = [op for op in ("<=", ">=") if op in d]
    if len(ops) != 1:
        ctx.fail(where, f"{where} needs exactly one bound: \"<=\" = value or \">=\" = value")
    op = ops[0]
    b = d[op]
    key = f'{where}."{op}"'
    if not is_number(b):
        ctx.type_error(key, b, "a number")
    if not math.isfinite(b):
        ctx.range_error(key, b, "a finite number")
    return Constraint(m, s, op, float(b), _censoring(ctx, where, d, m, "constraint"))
