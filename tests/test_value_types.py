"""Every output of ``encircle tune``, ``sweep`` and ``robust`` with every type of value a
space, a grid or an axis takes (issue 29: a string choice in ``[space]`` crashed the tune's
summary after its trials). Table-driven: one row per value type -- a float, an integer, a
boolean (a field of a target motion of the user's), a string choice, a log range (a tune's
space only) and a whole table (a target) -- and each command writes each of its outputs,
which are read back: tables, ``best/`` files, figures, pages and the console line."""

import json
import sys
import textwrap
import tomllib

import pandas as pd
import pytest

from encircle.cli import main
from encircle.io.scenario_file import load_scenario
from encircle.io.tomlio import value as toml_value
from encircle.studies.sweep import load_sweep
from encircle.studies.tune import load_tune

MODULE = "encircle_value_types_motion"
SOURCE = textwrap.dedent('''
    from dataclasses import dataclass

    import numpy as np

    from encircle.model.targets import TargetMotion


    @dataclass(frozen=True)
    class Turn(TargetMotion):
        """A circle of radius 200 m at 10 m/s, clockwise or not: a boolean field."""

        clockwise: bool = False

        def sample(self, t):
            t = np.asarray(t, dtype=float)
            w = (-1.0 if self.clockwise else 1.0) * 10.0 / 200.0
            c, s = np.cos(w * t), np.sin(w * t)
            p = 200.0 * np.stack([c, s], -1)
            v = 200.0 * w * np.stack([-s, c], -1)
            return p, v, -(w * w) * p
''')

ROWS = ("initial = [[18.2249, 71.4778, 8.0, 0.0], [-11.6509, 97.6854, 8.5, 0.7854], "
        "[-1.4301, 133.4849, 9.0, 1.5708], [3.8123, 103.1, 9.5, 2.3562]]")
SCENARIO = f"""t_end = 2.0
{ROWS}
integrator = {{rtol = 1e-5, atol = 1e-5, t_sample = 0.1}}
"""
PLUGIN_TARGET = f'target = {{kind = "{MODULE}:Turn"}}\n'

#: type -> (key, a tune's space value, a grid's or an axis's values, the values as Python
#: reads them, whether the base needs the user's target); a log range is a space's only
TYPES = {
    "float": ("controller.tau", "[-0.2, 0.2]", "[0.0, 0.1]", [0.0, 0.1], False),
    "int": ("controller.rounds", "[2, 6]", "[2, 4]", [2, 4], False),
    "bool": ("target.clockwise", "{choices = [true, false]}", "[false, true]", [False, True],
             True),
    "string": ("controller.neighbour_accel", '["exact", "target"]', '["exact", "target"]',
               ["exact", "target"], False),
    "log-range": ("controller.k1", "{range = [0.5, 2.0], log = true}", None, None, False),
    "table": ("target", '{choices = [{kind = "paper"}, {kind = "circle", radius = 200.0}]}',
              '[{kind = "paper"}, {kind = "circle", radius = 200.0}]',
              [{"kind": "paper"}, {"kind": "circle", "radius": 200.0}], False),
}
GRID_TYPES = [t for t, row in TYPES.items() if row[2] is not None]


@pytest.fixture(autouse=True)
def user_motion(tmp_path_factory, monkeypatch):
    d = tmp_path_factory.getbasetemp() / "value-types-module"
    d.mkdir(exist_ok=True)
    (d / f"{MODULE}.py").write_text(SOURCE)
    monkeypatch.syspath_prepend(str(d))
    yield
    sys.modules.pop(MODULE, None)


def cli(capsys, *args):
    """Run ``encircle ARGS`` in this process; its stdout (status 0 and no error asserted)."""
    code = main([str(a) for a in args])
    out, err = capsys.readouterr()
    assert code == 0 and "Traceback" not in err, err
    return out


def quoted(key):
    return f'"{key}"' if "." in key else key


def cell(v):
    """A value as a summary table writes it: a table as its canonical JSON text."""
    return json.dumps(v, sort_keys=True, separators=(",", ":")) if isinstance(v, dict) else v


def assert_png(path):
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", path


@pytest.mark.parametrize("kind", list(TYPES))
def test_tune_writes_every_output_with_every_type(kind, tmp_path, capsys):
    key, space, _, _, plugin = TYPES[kind]
    f = tmp_path / "tune.toml"
    f.write_text(f"""
[base.scenario]
{SCENARIO}{PLUGIN_TARGET if plugin else ""}
[base.random]
count = 1
x = [-50.0, 50.0]

[space]
{quoted(key)} = {space}

[[objectives]]
metric = "final_error"
statistic = "mean"

[tune]
trials = 4
seed = 3
population = 2
reference = false
""")
    out = tmp_path / "out"
    line = cli(capsys, "tune", f, "--out", out)
    problem = load_tune(f)
    p = problem.space[0]
    trials = pd.read_csv(out / "trials.csv")
    pareto = pd.read_csv(out / "pareto.csv")
    assert len(trials) == 4 and (trials["state"] == "complete").all() and len(pareto) >= 1
    best = p.value(pareto[key].iloc[0])
    if p.kind == "choice":
        assert best in p.choices
        assert all(p.value(v) in p.choices for v in trials[key])
    else:
        assert p.low <= best <= p.high and type(best) is (int if p.kind == "int" else float)
    # best/1.toml: a scenario file with the best value, exactly
    spec = load_scenario(out / "best" / "1.toml")
    table = tomllib.loads((out / "best" / "1.toml").read_text())
    got = table
    for part in key.split("."):
        got = got[part]
    if isinstance(best, dict):
        assert all(got[k] == v for k, v in best.items())
    else:
        assert got == best and type(got) is type(best)
    assert spec.scenario.n == 4
    assert load_sweep(out / "best" / "1-sweep.toml").n_runs == 1
    assert_png(out / "pareto.png")
    html = (out / "summary.html").read_text()
    assert key in html and "Pareto points" in html
    # the console line and best/'s header spell the value as a file does
    text = f"{best:.6g}" if isinstance(best, float) else toml_value(best)
    header = (out / "best" / "1.toml").read_text().splitlines()[1]
    assert f"best: {key} = {text} -> final_error.mean = " in line, line
    assert header == f"# {key} = {text}"
    # a rerun resumes (nothing left to do) and writes the same tables
    cli(capsys, "tune", f, "--out", out, "--quiet")
    assert pd.read_csv(out / "trials.csv").equals(trials)


@pytest.mark.parametrize("kind", GRID_TYPES)
def test_sweep_writes_every_output_with_every_type(kind, tmp_path, capsys):
    key, _, grid, values, plugin = TYPES[kind]
    f = tmp_path / "sweep.toml"
    f.write_text(f"""
[sweep]
chunk_size = 1

[scenario]
{SCENARIO}{PLUGIN_TARGET if plugin else ""}
[grid]
{quoted(key)} = {grid}
""")
    out = tmp_path / "out"
    line = cli(capsys, "sweep", f, "--out", out)
    assert line.startswith("sweep: 2 runs -> ")
    want = [cell(v) for v in values]
    for summary in (pd.read_parquet(out / "summary.parquet"), pd.read_csv(out / "summary.csv")):
        assert list(summary["run"]) == [0, 1]
        got = list(summary[key])
        if kind == "table":
            got = [cell(json.loads(g)) for g in got]
        assert got == want, (got, want)
        assert summary["final_error"].notna().all()
        assert (summary[["wall_time", "cpu_time"]] > 0).all().all()
    # every chunk file carries its runs' grid values
    chunks = sorted((out / "chunks").glob("chunk-*.parquet"))
    assert len(chunks) == 2
    for r, c in enumerate(chunks):
        t = pd.read_parquet(c)
        assert list(t["run"]) == [r] and [cell(json.loads(v)) if kind == "table" else v
                                          for v in t[key]] == [want[r]]


@pytest.mark.parametrize("kind", GRID_TYPES)
def test_robust_writes_every_output_with_every_type(kind, tmp_path, capsys):
    key, _, axis, values, plugin = TYPES[kind]
    if key == "controller.tau":  # tau is the study's own grid: another float
        key, axis, values = "noise.position_std", "[0.0, 0.5]", [0.0, 0.5]
    f = tmp_path / "study.toml"
    f.write_text(f"""
[study]
taus = [-0.1, 0.1]
chunk_size = 2

[scenario]
{SCENARIO}{PLUGIN_TARGET if plugin else ""}
[random]
count = 1
x = [-50.0, 50.0]

[axes]
{quoted(key)} = {axis}
""")
    out = tmp_path / "out"
    line = cli(capsys, "robust", f, "--out", out)
    assert line.startswith("study: 4 runs, ") and "index.html" in line
    runs = pd.read_csv(out / "runs.csv", dtype={"value": str}, keep_default_na=False)
    labels = list(dict.fromkeys(runs["value"].astype(str)))
    assert len(labels) == 2 and len(runs) == 4
    if kind == "bool":
        assert labels == ["false", "true"]
    if kind == "string":
        assert labels == ["exact", "target"]
    stats = pd.read_csv(out / "stats.csv")
    verdicts = pd.read_csv(out / "verdicts.csv")
    assert len(stats) == 4 and set(verdicts["claim"]) == {1, 2, 3, 4}
    slug = key  # a key path is its own file name
    assert_png(out / f"{slug}.png")
    html = (out / "index.html").read_text()
    assert f"{slug}.png" in html
