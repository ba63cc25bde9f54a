"""Tuning with a direction (issue 32, item 4): a time constraint whose runs never form gets a
violation graded by the windowed error still left at the horizon, so that a search finds a
feasible point where the censored violation (the same for every trial) gives it none; when
no trial is feasible the outputs name the nearest trial and the constraint that binds.

The cheap case: 4 UAVs, one start, 40 s, a constant wind of 6 m/s along +x. At tau = 0 the
wind leaves a steady formation offset of about ``w k2 / k1`` (6 m at k1 = k2 = 1), so that
most of the (k1, k2) box never forms (within the 1 m threshold) and only a corner with
``k1 >~ 6 k2`` meets ``convergence_time.max <= 30`` s.
"""

import tomllib

import numpy as np
import pandas as pd
import pytest

from encircle.cli import main
from encircle.io.checking import ConfigError
from encircle.studies.tune import load_tune, tune
from encircle.studies.tune.censoring import graded_time, horizon_time
from encircle.studies.tune.evaluation import NEVER_LABEL, Executor, evaluate
from encircle.studies.tune.outputs import binding, nearest_infeasible

WIND = """
[base.scenario]
t_end = 40.0
initial = [[18.2249, 71.4778, 8.0, 0.0], [-11.6509, 97.6854, 8.5, 0.7854],
           [-1.4301, 133.4849, 9.0, 1.5708], [3.8123, 103.1, 9.5, 2.3562]]
integrator = {rtol = 1e-5, atol = 1e-5, t_sample = 0.1}
wind = {velocity = [6.0, 0.0]}

[space]
"controller.k1" = {range = [0.01, 10.0], log = true}
"controller.k2" = {range = [0.03, 10.0], log = true}

[[objectives]]
metric = "effort"
statistic = "max"

[[constraints]]
metric = "convergence_time"
statistic = "max"
"<=" = 30.0

[tune]
trials = 20
seed = 1
sampler = "tpe"
startup = 5
reference = false
"""

T_END, BOUND, THR = 40.0, 30.0, 1.0


def wind_problem(censoring=None, **tune_keys):
    d = tomllib.loads(WIND)
    if censoring is not None:
        d["constraints"][0]["censoring"] = censoring
    d["tune"].update(tune_keys)
    return d


# ---------------------------------------------------------------------------- the search
@pytest.fixture(scope="module")
def both(tmp_path_factory):
    """The same seeded study with the violation censored at the horizon and graded."""
    root = tmp_path_factory.mktemp("direction")
    out = {}
    for c in ("horizon", "graded"):
        tune(wind_problem(c), root / c, progress=False)
        out[c] = pd.read_csv(root / c / "trials.csv")
    return out


def test_graded_violation_finds_a_feasible_point_where_the_censored_one_finds_none(both):
    h, g = both["horizon"], both["graded"]
    assert len(h) == len(g) == 20 and (h["state"] == "complete").all()
    assert not h["feasible"].any()          # censored: nothing feasible in 20 trials
    assert g["feasible"].sum() >= 1          # graded: the search walks into the corner
    # the symptom: every censored trial whose run never formed has one and the same
    # violation, (t_end - bound) + 1 never-converged run
    never = h["convergence_time.never"] > 0
    assert never.sum() >= 15
    np.testing.assert_allclose(h.loc[never, "violation"], T_END - BOUND + 1.0)
    # the first 5 trials (TPE's random start-up) are the same points either way
    np.testing.assert_array_equal(h[["controller.k1", "controller.k2"]][:5],
                                  g[["controller.k1", "controller.k2"]][:5])
    # a feasible graded trial meets the constraint with every run, as re-measured
    feas = g[g["feasible"]]
    assert (feas["convergence_time.max"] <= BOUND).all()
    assert (feas["convergence_time.never"] == 0).all()


def test_graded_is_the_horizon_scaled_by_the_windowed_error(both):
    """trials.csv's graded column against a numpy transcription of t_end (1 + e_w / e_thr)."""
    g = both["graded"]
    never = g["convergence_time.never"] > 0
    want = T_END * (1.0 + g.loc[never, "window_rms_error.max"] / THR)
    np.testing.assert_allclose(g.loc[never, "convergence_time.max.graded"], want, rtol=1e-12)
    np.testing.assert_allclose(g.loc[never, "violation"], want - BOUND + 1.0, rtol=1e-12)
    done = ~never
    np.testing.assert_array_equal(g.loc[done, "convergence_time.max.graded"],
                                  g.loc[done, "convergence_time.max"])


# ---------------------------------------------------------------------------- continuity
def test_graded_time_is_continuous_and_monotone_in_the_windowed_error():
    e = np.linspace(0.0, 50.0, 2001)
    t = np.full_like(e, np.nan)             # never formed
    h = np.full_like(e, T_END)
    g = graded_time(t, e, h, 0.5)
    assert np.all(np.diff(g) > 0)           # strictly increasing in e_w
    # Lipschitz with constant t_end / e_thr: no jump anywhere
    assert np.max(np.abs(np.diff(g))) <= T_END / 0.5 * (e[1] - e[0]) * (1 + 1e-12)
    np.testing.assert_array_equal(horizon_time(t, h), h)   # censored: flat
    # converged runs keep their times, all below any never-converged run's graded time
    tc = np.array([3.0, 39.9, np.nan, np.nan])
    gc = graded_time(tc, [7.0, 7.0, 0.0, np.nan], [T_END] * 4, 1.0)
    np.testing.assert_array_equal(gc, [3.0, 39.9, T_END, T_END])
    assert gc[:2].max() < gc[2:].min()


def test_violation_decreases_as_the_offset_shrinks_where_no_run_forms():
    """Along k1 at k2 = 1 the wind's offset (about 6 / k1 m) stays above the 1 m threshold:
    no run forms, the censored violation is flat, the graded one falls with the offset."""
    ks = [1.0, 1.5, 2.0, 3.0, 4.0]
    viol, err = {"horizon": [], "graded": []}, []
    for c in ("horizon", "graded"):
        p = load_tune(wind_problem(c))
        ex = Executor(p)
        try:
            for k1 in ks:
                r = evaluate(p, ex, {"controller.k1": k1, "controller.k2": 1.0}, "m")
                assert r["never"]["convergence_time"] == 1 and not r["feasible"]
                viol[c].append(r["violations"]["convergence_time.max <= 30"])
                if c == "graded":
                    err.append(r["stats"]["window_rms_error.max"])
        finally:
            ex.close()
    assert len(set(viol["horizon"])) == 1 and viol["horizon"][0] == T_END - BOUND
    assert np.all(np.diff(err) < 0) and err[-1] > THR
    assert np.all(np.diff(viol["graded"]) < 0)
    np.testing.assert_allclose(viol["graded"], T_END * (1 + np.array(err) / THR) - BOUND,
                               rtol=1e-12)
    # the offset is the wind's closed form w k2 / k1 within 10 % (tau = 0, steady state)
    np.testing.assert_allclose(err, 6.0 / np.array(ks), rtol=0.1)


# ---------------------------------------------------------------------------- no feasible
def test_no_feasible_names_the_nearest_trial_and_its_binding_constraint(tmp_path, capsys):
    d = WIND.replace("velocity = [6.0, 0.0]", "velocity = [10.0, 0.0]") \
        .replace("trials = 20", "trials = 8")
    d += '\n[[constraints]]\nmetric = "disconnections"\nstatistic = "max"\n"<=" = 0\n'
    f = tmp_path / "windy.toml"
    f.write_text(d)
    out = tmp_path / "o"
    assert main(["tune", str(f), "--out", str(out), "-q"]) == 0
    t = pd.read_csv(out / "trials.csv")
    assert not t["feasible"].any()
    i = int(np.argmin(t["violation"].to_numpy()))  # independent: the smallest total violation
    k = int(t["trial"][i])
    assert int(nearest_infeasible(t)["trial"]) == k
    # the binding constraint: the graded time constraint, whose violation the table holds
    assert (t["binding"] == "convergence_time.max <= 30").all()
    np.testing.assert_allclose(t["binding_violation"], t["convergence_time.max.graded"] - 30.0)
    np.testing.assert_allclose(t["violation"], t["binding_violation"] + 1.0)  # + 1 never-run
    assert main(["tune", str(f), "--out", str(out)]) == 0   # resumed: prints the summary
    line = capsys.readouterr().out.splitlines()[0]
    assert "no feasible point" in line and f"nearest to feasible: trial {k} (" in line
    assert "binding constraint: convergence_time.max <= 30 (violated by " \
           f"{t['binding_violation'][i]:.4g})" in line
    html = (out / "summary.html").read_text()
    assert f"nearest to feasible: trial {k} (" in html and "binding constraint" in html


def test_binding_is_the_largest_violation():
    assert binding({"a <= 1": 2.0, "b <= 0": 5.0, NEVER_LABEL: 1.0}) == ("b <= 0", 5.0)
    assert binding({"a <= 1": -2.0, "b <= 0": 0.0}) == ("", 0.0)
    assert binding({}) == ("", 0.0)


# ---------------------------------------------------------------------------- the file
def test_censoring_defaults_choices_and_the_hash():
    p = load_tune(wind_problem())
    assert p.constraints[0].censoring == "graded"  # a time constraint's default
    assert p.objectives[0].censoring is None        # effort can never be "never"
    d = wind_problem()
    d["objectives"] = [{"metric": "convergence_time", "statistic": "max"}]
    assert load_tune(d).objectives[0].censoring == "horizon"  # an objective's default
    # a file whose meaning did not change keeps its hash: "horizon" is what it had
    d2 = wind_problem("horizon")
    d2["objectives"] = [{"metric": "convergence_time", "statistic": "max",
                         "censoring": "horizon"}]
    d3 = wind_problem("horizon")
    d3["objectives"] = [{"metric": "convergence_time", "statistic": "max"}]
    assert load_tune(d2).hash == load_tune(d3).hash != load_tune(wind_problem()).hash


@pytest.mark.parametrize("edit, key", [
    (lambda d: d["constraints"][0].update(censoring="nearest"), "constraints[0].censoring"),
    (lambda d: d["constraints"][0].update(censoring=1), "constraints[0].censoring"),
    (lambda d: d["objectives"][0].update(censoring="graded"), "objectives[0].censoring"),
])
def test_bad_censoring_names_the_key(edit, key, tmp_path, capsys):
    d = wind_problem()
    edit(d)
    with pytest.raises(ConfigError) as e:
        load_tune(d)
    assert key in str(e.value)
    f = tmp_path / "bad.toml"
    f.write_text(WIND.replace('"<=" = 30.0', '"<=" = 30.0\ncensoring = "nearest"'))
    assert main(["tune", str(f), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "constraints[0].censoring" in err
