"""Every integer-valued key of every file kind (scenario, sweep, tune, robustness study)
takes a TOML integer within its bounds, and nothing else (issue 29): a boolean, ``2.5`` and
``2.0`` are refused as the wrong type, a value past the upper bound as out of range, each
naming the key as the file spells it. One rule everywhere: an integer key takes a TOML
integer only (:mod:`encircle.io.checking`), and every count is bounded
(:mod:`encircle.model.limits`)."""

import copy

import numpy as np

import pytest

from encircle.cli import main
from encircle.io.checking import ConfigError
from encircle.io.scenario_file import load_scenario
from encircle.io.tomlio import to_toml
from encircle.model.limits import (
    MAX_GRID_POINTS,
    MAX_RUNS,
    MAX_STEPS,
    MAX_TRIALS,
    MAX_UAVS,
    MAX_WORKERS,
    SEED_MAX,
)
from encircle.model.parameters import params_of
from encircle.model.registry import sections
from encircle.studies.robustness import load_study
from encircle.studies.sweep import load_sweep
from encircle.studies.tune import load_tune

ROWS = [[18.2249, 71.4778, 8.0, 0.0], [-11.6509, 97.6854, 8.5, 0.7854],
        [-1.4301, 133.4849, 9.0, 1.5708], [3.8123, 103.1, 9.5, 2.3562]]
SCENARIO = {"t_end": 5.0, "initial": {"n": 4, "seed": 0, "sample": 0, "x": [-50.0, 50.0]}}
SWEEP = {"sweep": {"chunk_size": 5}, "scenario": {"t_end": 5.0, "initial": ROWS},
         "grid": {"graph.R": {"linspace": [250.0, 300.0, 2]}},
         "random": {"count": 2, "n": 4, "seed": 0}}
TUNE = {"base": {"scenario": {"t_end": 5.0, "initial": ROWS},
                 "random": {"count": 2, "n": 4, "seed": 0}, "sweep": {"chunk_size": 5}},
        "space": {"controller.tau": [-0.1, 0.1]},
        "objectives": [{"metric": "final_error", "statistic": "mean"}],
        "tune": {"trials": 10, "seed": 0, "population": 4, "chunk_size": 2}}
TPE = dict(TUNE, tune={"trials": 10, "sampler": "tpe", "startup": 3})
STUDY = {"study": {"taus": [-0.1, 0.1], "chunk_size": 4}, "scenario": {"t_end": 5.0, "initial": ROWS},
         "random": {"count": 2, "n": 4, "seed": 0}, "axes": {"noise.position_std": [0.0, 0.1]}}


def declared_ints():
    """Every declared integer parameter of a scenario section, with its upper bound."""
    out = []
    for sec, classes in sections().items():
        for cls in classes:
            for name, p in params_of(cls):
                if p.kind == "int" and (sec, name) not in [(s, n) for s, n, _ in out]:
                    out.append((sec, name, p.le))
    return out


def test_every_declared_integer_is_bounded():
    ints = declared_ints()
    assert {f"{s}.{n}" for s, n, _ in ints} >= {"controller.rounds", "noise.seed", "wind.seed",
                                               "comm.seed", "integrator.max_steps"}
    for sec, name, le in ints:
        assert le is not None, f"{sec}.{name} has no upper bound"


#: (file kind, base table, path of the key in the table, the key as errors spell it,
#: upper bound)
KEYS = [
    ("scenario", SCENARIO, ("initial", "n"), "initial.n", MAX_UAVS),
    ("scenario", SCENARIO, ("initial", "seed"), "initial.seed", SEED_MAX),
    ("scenario", SCENARIO, ("initial", "sample"), "initial.sample", SEED_MAX),
    ("scenario", dict(SCENARIO, faults=[{"uav": 1, "t": 1.0}]), ("faults", 0, "uav"),
     "faults[0].uav", 4),
    ("scenario", SCENARIO, ("integrator", "lambda2_every"), "integrator.lambda2_every", MAX_STEPS),
    *[("scenario", SCENARIO, (sec, name), f"{sec}.{name}", le) for sec, name, le in declared_ints()],
    ("sweep", SWEEP, ("sweep", "chunk_size"), "sweep.chunk_size", MAX_RUNS),
    ("sweep", SWEEP, ("random", "count"), "random.count", MAX_RUNS),
    ("sweep", SWEEP, ("random", "n"), "random.n", MAX_UAVS),
    ("sweep", SWEEP, ("random", "seed"), "random.seed", SEED_MAX),
    ("sweep", SWEEP, ("grid", "graph.R", "linspace", 2), 'grid."graph.R".linspace', MAX_GRID_POINTS),
    ("sweep", dict(SWEEP, grid={"n": [3, 4]}), ("grid", "n", 0), "grid.n[0]", MAX_UAVS),
    ("tune", TUNE, ("tune", "trials"), "tune.trials", MAX_TRIALS),
    ("tune", TUNE, ("tune", "seed"), "tune.seed", SEED_MAX),
    ("tune", TUNE, ("tune", "population"), "tune.population", MAX_TRIALS),
    ("tune", TPE, ("tune", "startup"), "tune.startup", MAX_TRIALS),
    ("tune", TUNE, ("tune", "chunk_size"), "tune.chunk_size", MAX_RUNS),
    ("tune", TUNE, ("base", "sweep", "chunk_size"), "base.sweep.chunk_size", MAX_RUNS),
    ("tune", TUNE, ("base", "random", "count"), "base.random.count", MAX_RUNS),
    ("tune", TUNE, ("base", "random", "n"), "base.random.n", MAX_UAVS),
    ("tune", TUNE, ("base", "random", "seed"), "base.random.seed", SEED_MAX),
    ("study", STUDY, ("study", "chunk_size"), "study.chunk_size", MAX_RUNS),
    ("study", STUDY, ("random", "count"), "random.count", MAX_RUNS),
    ("study", STUDY, ("random", "n"), "random.n", MAX_UAVS),
    ("study", STUDY, ("random", "seed"), "random.seed", SEED_MAX),
]
LOADERS = {"scenario": load_scenario, "sweep": load_sweep, "tune": load_tune, "study": load_study}


def with_value(table, path, v):
    d = copy.deepcopy(table)
    t = d
    for p in path[:-1]:
        t = t[p] if isinstance(t, list) or p in t else t.setdefault(p, {})
    t[path[-1]] = v
    return d


def load(tmp_path, kind, data):
    f = tmp_path / f"{kind}.toml"
    f.write_text(to_toml(data))
    return LOADERS[kind](f)


@pytest.mark.parametrize("kind,table,path,key,hi", KEYS, ids=[k[3] + f" ({k[0]})" for k in KEYS])
def test_every_integer_key_takes_an_integer_within_bounds(tmp_path, kind, table, path, key, hi):
    load(tmp_path, kind, table)  # the table as it is is valid
    for bad in (True, False, 2.5, 2.0, "3"):
        with pytest.raises(ConfigError) as e:
            load(tmp_path, kind, with_value(table, path, bad))
        msg = " ".join(str(e.value).split())
        assert key in msg and "integer" in msg, msg
    with pytest.raises(ConfigError) as e:
        load(tmp_path, kind, with_value(table, path, hi + 1))
    msg = str(e.value)
    assert key in msg and f"{hi}" in msg, msg


def test_cli_counts_are_bounded(tmp_path, capsys):
    f = tmp_path / "sweep.toml"
    f.write_text(to_toml(SWEEP))
    t = tmp_path / "tune.toml"
    t.write_text(to_toml(TUNE))
    for args, message in [
            (["sweep", f, "--workers", MAX_WORKERS + 1], f"must be an integer >= 1 and <= {MAX_WORKERS}"),
            (["sweep", f, "--chunk-size", MAX_RUNS + 1], f"<= {MAX_RUNS}"),
            (["sweep", f, "--workers", "2.5"], "invalid int value: '2.5'"),
            (["tune", t, "--trials", MAX_TRIALS + 1], f"must be >= 1 and <= {MAX_TRIALS}"),
            (["tune", t, "--workers", MAX_WORKERS + 1], f"<= {MAX_WORKERS}"),
            (["tune", t, "--trials", "true"], "invalid int value: 'true'")]:
        code = main([str(a) for a in args] + ["--out", str(tmp_path / "out"), "-q"])
        err = capsys.readouterr().err
        assert code == 2 and message in err and len(err.splitlines()) == 1, (args, err)


@pytest.mark.parametrize("bad", [4.0, True, np.float64(4.0), np.bool_(True), 2.5, "4"])
def test_api_integers_take_integers_only(bad):
    """The Python API applies the files' rule: a whole float (``4.0``) or a bool is not an
    integer count (issue 29), from a scenario's replace as from a component's constructor."""
    from encircle import paper_scenario
    from encircle.errors import ValidationError
    from encircle.model.faults import Fault
    from encircle.model.formation import Formation
    with pytest.raises(ValidationError, match="integer"):
        Formation(n=bad)
    with pytest.raises(ValidationError, match="integer"):
        Fault(uav=bad, t=1.0, kind="drop")
    with pytest.raises(ValidationError, match="integer"):
        paper_scenario("A").replace(**{"controller.rounds": bad})
    assert Formation(n=np.int64(4)).n == 4  # numpy integers are integers
