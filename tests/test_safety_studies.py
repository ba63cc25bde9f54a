"""Safety in the studies and the report: the filter as a robustness axis, the closest
approach as a tune constraint, and the report's collision-avoidance data, each checked
against the UAV positions with a plain numpy distance computation."""

import itertools
import math

import numpy as np
import pandas as pd
import pytest

from encircle.outputs.report.safety import SafetySettings, data_safety, safety_scenarios
from encircle.run.simulation import simulate_many

#: W2's starts (examples/monte-carlo-1000.toml) as a [random] table
_RANDOM = """
count = {count}
seed = 0
relative_to = "target"
x = [-150.0, 150.0]
y = [-150.0, 150.0]
v = [5.0, 10.0]
phi = [-3.141592653589793, 3.141592653589793]
"""

_BASE = """
name = "base"
t_end = 150.0
initial = [[18.2249, 71.4778, 8.0, 0.0], [-11.6509, 97.6854, 8.5, 0.7854],
           [-1.4301, 133.4849, 9.0, 1.5708], [3.8123, 103.1, 9.5, 2.3562]]
[formation]
delta = 100.0
[target]
kind = "paper"
[graph]
R = 300.0
sigma = 10.0
[controller]
tau = -0.1
k1 = 1.0
k2 = 1.6
[uav]
v_min = 5.0
v_max = 25.0
"""


def _closest(positions):
    """The smallest distance of two UAVs over the samples, by brute force over pairs."""
    p = np.asarray(positions, float)
    n = p.shape[1]
    return min(float(np.sqrt(((p[:, i] - p[:, j]) ** 2).sum(axis=-1)).min())
               for i, j in itertools.combinations(range(n), 2))


def test_safety_axis_of_a_robustness_study(tmp_path):
    from encircle.studies.robustness import load_study, run_study

    (tmp_path / "base.toml").write_text(_BASE)
    (tmp_path / "study.toml").write_text(f"""
[study]
name = "safety-axis"
base = "base.toml"
taus = [-0.2, 0.2]
[scenario]
t_end = 40.0
integrator.rtol = 1e-6
integrator.atol = 1e-6
uav.safety_radius = 10.0
[random]
{_RANDOM.format(count=3)}
[axes]
"safety" = [{{}}, {{"safety.filter" = "cbf"}}, {{"safety.filter" = "potential"}}]
""")
    study = load_study(tmp_path / "study.toml")
    labels = [label for label, _ in study.axes["safety"]]
    assert labels == ["ideal", "safety.filter = cbf", "safety.filter = potential"]
    # each value is the filter asked for (not a table under the section)
    assert [sw.run_spec(0).scenario.safety.filter for _, sw in study.axes["safety"]] == \
        ["none", "cbf", "potential"]
    out = run_study(study, tmp_path / "out", workers=1, progress=False)
    runs, stats = out["runs"], out["stats"]
    assert {"min_separation", "close_approaches", "time_below_safety"} <= set(runs.columns)
    assert {"min_separation_min", "close_starts"} <= set(stats.columns)
    for (value, tau), g in runs.groupby(["value", "tau"]):
        row = stats[(stats["value"] == value) & np.isclose(stats["tau"], tau)].iloc[0]
        assert row["min_separation_min"] == g["min_separation"].min()
        assert row["close_starts"] == int((g["min_separation"] < 10.0).sum())
    # the run's minimum separation is the positions' (an ideal run, simulated again)
    spec = study.axes["safety"][1][1].run_spec(1)
    res = simulate_many([spec.scenario], **spec.simulate_kwargs())[0]
    got = runs[(runs["value"] == "safety.filter = cbf") & (runs["sample"] == 1)
               & np.isclose(runs["tau"], spec.scenario.controller.tau)]["min_separation"]
    assert float(got.iloc[0]) == pytest.approx(_closest(res.positions[:, :-1]), rel=1e-12)
    html = (tmp_path / "out" / "index.html").read_text()
    assert "closest approach" in html and "runs below the safety radius" in html


def test_tune_finds_a_trial_with_no_close_pair(tmp_path):
    pytest.importorskip("optuna")
    from encircle.studies.tune import load_tune, tune

    (tmp_path / "base.toml").write_text(_BASE)
    # four W2 starts: without a filter, their closest approach is about 10.9 m; ask 15 m
    (tmp_path / "tune.toml").write_text(f"""
[base]
file = "base.toml"
[base.scenario]
t_end = 40.0
integrator = {{method = "adaptive", rtol = 1e-6, atol = 1e-6, t_sample = 0.1}}
uav.safety_radius = 15.0
safety.distance = 16.0
[base.random]
{_RANDOM.format(count=4)}
[space]
"safety.filter" = ["none", "cbf"]
"safety.gamma1" = {{range = [1.0, 10.0], log = true}}
[[objectives]]
metric = "effort"
statistic = "mean"
[[constraints]]
metric = "min_separation"
statistic = "min"
">=" = 15.0
[tune]
trials = 6
seed = 0
sampler = "tpe"
""")
    problem = load_tune(tmp_path / "tune.toml")
    tune(problem, tmp_path / "out", progress=False)
    trials = pd.read_csv(tmp_path / "out" / "trials.csv")
    none = trials[trials["safety.filter"] == "none"]
    cbf = trials[trials["safety.filter"] == "cbf"]
    assert len(none) and len(cbf)
    assert not none["feasible"].any() and (none["min_separation.min"] < 15.0).all()
    assert cbf["feasible"].any()
    pareto = pd.read_csv(tmp_path / "out" / "pareto.csv")
    best = pareto.iloc[0]
    assert best["safety.filter"] == "cbf"
    # the best trial's runs, simulated again: no pair closer than 15 m in any start
    from encircle.io.scenario_file import load_scenario

    spec = load_scenario(tmp_path / "out" / "best" / "1.toml")
    scen = [spec.scenario.replace(initial=sc.initial) for sc in safety_scenarios(
        SafetySettings(count=4, t_end=40.0), "none")]
    res = simulate_many(scen, t_end=40.0, t_sample=0.1, rtol=1e-6, atol=1e-6)
    assert min(_closest(r.positions[:, :-1]) for r in res) >= 15.0


def test_report_safety_data_matches_the_positions():
    s = SafetySettings(count=5, t_end=30.0)
    ds = data_safety(s, samples=[0, 1, 2, 3, 4])
    assert list(ds["filter"].values) == ["none", "cbf"]
    for f in ("none", "cbf"):
        res = simulate_many(safety_scenarios(s, f, range(5)), t_end=30.0, t_sample=0.1,
                            rtol=1e-6, atol=1e-6)
        want = np.array([_closest(r.positions[:, :-1]) for r in res])
        np.testing.assert_allclose(ds["min_separation"].sel(filter=f).values, want,
                                   rtol=1e-12)
        for d in (10.0, 5.0, 1.0):
            assert ds.attrs[f"below_{d:g}m_{f}"] == int((want < d).sum())
        init = np.array([_closest(r.positions[:1, :-1]) for r in res])
        np.testing.assert_allclose(ds["initial_separation"].values, init, rtol=1e-12)
    assert math.isfinite(float(ds["convergence_time"].max()))


def test_report_safety_section_is_kept_and_animated(tmp_path):
    from PIL import Image

    from encircle.outputs.report.safety import run_safety, safety_specs

    s = SafetySettings.quick()
    first = run_safety(tmp_path / "figures", s, store_dir=tmp_path / "safety")
    again = run_safety(tmp_path / "figures", s, store_dir=tmp_path / "safety")
    assert not first.loaded and again.loaded
    np.testing.assert_array_equal(first.data["min_separation"].values,
                                  again.data["min_separation"].values)
    # the animated start is the one whose unfiltered run comes closest
    sep = first.data["min_separation"].sel(filter="none").values
    assert first.closest == int(np.argmin(sep))
    assert _closest(first.pair[0].positions[:, :-1]) == pytest.approx(sep.min(), rel=1e-12)
    with Image.open(first.animation) as im:
        assert im.n_frames == s.frames
    assert [sp.stem for sp in safety_specs(first)] == ["figS1_closest_approach",
                                                       "figS2_encounter"]
    ctx = first.context()
    assert ctx["gif"] and [r["filter"] for r in ctx["rows"]] == ["none", "cbf"]
