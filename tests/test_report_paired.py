"""The report's claims over random starts (encircle.outputs.report.starts): the starts are
those a robust study's [random] block draws, every start meets every tau, the table is
Result.metrics() of each run, and each verdict's numbers are the paired statistics of the
per-start differences (a plain median and scipy's Wilcoxon test)."""

import math
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

import encircle
from encircle.errors import ValidationError
from encircle.outputs.report.starts import (STARTS_SET, StartsSettings, run_starts,
                                            starts_scenarios, starts_settings)
from encircle.paper.claims import CLAIMS
from encircle.paper.scenarios import PAPER_TAUS

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
T_END = 40.0


@pytest.fixture(scope="module")
def study():
    return run_starts(StartsSettings(count=6, seed=4), PAPER_TAUS, T_END, 1.0, 0.05)


def test_the_starts_are_a_robust_studys_draws(tmp_path):
    """A study file with the same [random] block on the paper's scenario file draws the
    very same initial states, start by start, at every tau."""
    from encircle.studies.robustness import load_study

    f = tmp_path / "s.toml"
    f.write_text(f"""
[study]
base = "{(EXAMPLES / 'paper-A.toml').as_posix()}"
taus = [-0.2, -0.1, 0.0, 0.1, 0.2]
[random]
count = 3
seed = 11
x = [-100.0, 100.0]
y = [0.0, 150.0]
v = [5.0, 10.0]
[axes]
"graph.R" = [300.0, 200.0]
""")
    sweep = load_study(f).axes["graph.R"][0][1]
    scens, taus, samples = starts_scenarios(StartsSettings(count=3, seed=11), PAPER_TAUS)
    assert taus == [t for t in PAPER_TAUS for _ in range(3)] and samples == [0, 1, 2] * 5
    for run, s in enumerate(scens):  # sweep runs: tau outer, sample inner, as here
        spec = sweep.run_spec(run)
        np.testing.assert_array_equal(s.initial, spec.scenario.initial)
        assert s.controller.tau == spec.scenario.controller.tau
    # the same start at every tau (common random numbers), different starts differ
    np.testing.assert_array_equal(scens[0].initial, scens[3].initial)
    assert not np.array_equal(scens[0].initial, scens[1].initial)
    lo = scens[0].target.sample(np.zeros(1))[0][0]
    xy = np.concatenate([s.initial[:, :2] for s in scens]) - lo
    assert (xy[:, 0] >= -100).all() and (xy[:, 0] <= 100).all()
    assert (xy[:, 1] >= 0).all() and (xy[:, 1] <= 150).all()
    v = np.concatenate([s.initial[:, 2] for s in scens])
    assert (v >= 5).all() and (v <= 10).all()


def test_the_table_is_result_metrics_of_each_run(study):
    scens, taus, samples = starts_scenarios(study.settings, PAPER_TAUS)
    results = encircle.simulate_many(scens, t_end=T_END)
    t = study.table
    assert len(t) == 6 * 5 and (t["set"] == STARTS_SET).all()
    assert t["tau"].tolist() == taus and t["sample"].tolist() == samples
    for i, r in enumerate(results):
        m = r.metrics(threshold=1.0)
        for k in ("effort", "smoothness", "convergence_time", "effort_to_formation",
                  "lambda2_tv"):
            np.testing.assert_array_equal(t[k].iloc[i], m[k], err_msg=k)


def _side(t, metric, taus):
    g = t.pivot(index="sample", columns="tau", values=metric)
    return g[list(taus)].to_numpy(float).mean(axis=1)


def test_each_verdict_is_the_paired_statistics_of_the_starts(study):
    t = study.table
    assert [v.claim.number for v in study.verdicts] == [c.number for c in CLAIMS]
    for v in study.verdicts:
        for metric, c in v.comparisons:
            a, b = _side(t, metric, (-0.2, -0.1)), _side(t, metric, (0.1, 0.2))
            if metric == "convergence_time":  # never converged: at the horizon
                a, b = np.nan_to_num(a, nan=T_END), np.nan_to_num(b, nan=T_END)
            d = a - b
            assert c.pairs == 6 and c.effect == pytest.approx(np.median(d), rel=1e-12)
            assert c.ci_low <= c.effect <= c.ci_high
            thr = 0.05 * abs(np.median(b)) * (-1 if c.direction == "lower" else 1)
            p = stats.wilcoxon(d - thr, alternative="less" if c.direction == "lower"
                               else "greater").pvalue
            assert c.p == pytest.approx(p, rel=1e-12)
        assert v.p_holm >= v.p
    # with 6 starts the exact one-sided p is at least 1/64, times up to 4 (Holm)
    assert all(v.p_holm >= 1 / 64 for v in study.verdicts)
    effort = next(v for v in study.verdicts if v.claim.number == 2)
    assert effort.at_formation[0] == "effort_to_formation"


def test_outputs_of_the_section(study):
    f = study.csv_frame()
    assert (f["kind"] == "run").sum() == 30
    assert (f["kind"] == "verdict").sum() == sum(len(c.deciding) for c in CLAIMS)
    assert (f["kind"] == "beside").sum() == 1
    ctx = study.context()
    assert ctx["count"] == 6 and ctx["runs"] == 30 and set(ctx["by_claim"]) == {1, 2, 3, 4}
    assert ctx["never"] == int(study.table["convergence_time"].isna().sum())
    md = study.markdown()
    assert "effort_to_formation" in md and md.count("\n") >= 6


def test_settings():
    assert starts_settings(True) == StartsSettings()
    assert starts_settings(7).count == 7
    assert starts_settings(False) is None and starts_settings(0) is None
    s = StartsSettings.quick()
    assert starts_settings(s) is s
    for bad in ({"count": 1}, {"count": 2.5}, {"seed": -1}, {"x": (10.0, -10.0)}, {"y": (1.0,)},
                {"v": (5.0, math.nan)}):
        with pytest.raises(ValidationError):
            StartsSettings(**bad)
    with pytest.raises(ValidationError):
        starts_settings("many")
