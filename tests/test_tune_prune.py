"""encircle tune's early stopping (``[tune] prune``): a stopped trial is truly infeasible
(its full evaluation violates a constraint), every trial that was not stopped has exactly
the statistics of a full evaluation, and the Pareto table equals the unpruned study's: on
a finite space both searches cover, and with a sampler whose proposals do not depend on
the values (TPE's random start-up), trial for trial."""

import math
import tomllib

import numpy as np
import pandas as pd
import pytest

from encircle.studies.tune import Constraint, load_tune, tune
from encircle.studies.tune.evaluation import (
    Executor,
    _proven_violated,
    _run_order,
    _stages,
    evaluate,
)

SMALL = """
[base.scenario]
t_end = 20.0
initial = [[18.2249, 71.4778, 8.0, 0.0], [-11.6509, 97.6854, 8.5, 0.7854],
           [-1.4301, 133.4849, 9.0, 1.5708], [3.8123, 103.1, 9.5, 2.3562]]
integrator = {rtol = 1e-5, atol = 1e-5, t_sample = 0.1}

[base.random]
count = 6
seed = 2
x = [-120.0, 120.0]
y = [-120.0, 120.0]
v = [5.0, 10.0]

[space]
"controller.tau" = {choices = [-0.2, 0.0, 0.2]}
"controller.k1" = {choices = [0.2, 0.6, 2.0]}

[[objectives]]
metric = "final_error"
statistic = "mean"

[[objectives]]
metric = "effort"
statistic = "p95"

[[constraints]]
metric = "peak_dv"
statistic = "max"
"<=" = 60.0

[tune]
trials = 36
seed = 1
population = 9
reference = false
"""


def _problem(**tune_keys):
    d = tomllib.loads(SMALL)
    d["tune"].update(tune_keys)
    return d


def _study(tmp_path, name, **tune_keys):
    out = tmp_path / name
    pareto = tune(_problem(**tune_keys), out, workers=1, progress=False)
    return pd.read_csv(out / "trials.csv"), pareto


@pytest.fixture(scope="module")
def studies(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("prune")
    return _study(tmp, "pruned"), _study(tmp, "full", prune=False)


def test_stages_and_order():
    assert _stages(50) == [2, 8, 32, 50]
    assert _stages(4) == [2, 4] and _stages(2) == [2] and _stages(1) == [1]
    assert _stages(128) == [2, 8, 32, 128]
    p = load_tune(dict(_problem(), base={**_problem()["base"], "grid": {"controller.k2": [1.0, 2.0]}},
                       space={"controller.tau": [-0.2, 0.2]}))
    assert p.n_runs == 12
    order = _run_order(p)
    assert order[:4] == [0, 6, 1, 7] and sorted(order) == list(range(12))


def test_proven_violated_only_for_monotone_statistics():
    p = load_tune(_problem())
    out = {"peak_dv": np.array([3.0, 70.0]), "convergence_time": np.array([1.0, 2.0])}
    h = np.array([20.0, 20.0])
    assert _proven_violated(p, out, h)  # max 70 > 60: any superset's max is too
    import dataclasses
    for c, proven in ((Constraint("peak_dv", "mean", "<=", 10.0), False),  # mean may fall
                      (Constraint("peak_dv", "max", ">=", 40.0), False),   # max may still rise
                      (Constraint("peak_dv", "min", ">=", 5.0), True),     # min 3 < 5
                      (Constraint("peak_dv", "p95", "<=", 10.0), False)):
        q = dataclasses.replace(p, constraints=(c,))
        assert _proven_violated(q, out, h) is proven, c
    q = load_tune(dict(_problem(), objectives=[{"metric": "convergence_time", "statistic": "max"}]))
    assert q.never_metrics == ["convergence_time"]
    assert not _proven_violated(dataclasses.replace(q, constraints=()), out, h)
    out["convergence_time"][1] = math.nan  # a run that never converged
    assert _proven_violated(dataclasses.replace(q, constraints=()), out, h)


def test_stopped_trials_are_infeasible_and_the_others_complete(studies):
    (trials, _), (full, _) = studies
    p = load_tune(_problem())
    ex = Executor(p, workers=1)
    stopped = trials[trials["pruned"]]
    assert 3 <= len(stopped) < len(trials)  # the test exercises stopping
    assert (stopped["runs"] < p.n_runs).all() and not stopped["feasible"].any()
    assert (trials.loc[~trials["pruned"], "runs"] == p.n_runs).all()
    assert (full["runs"] == p.n_runs).all() and not full["pruned"].any()
    for _, row in trials.iterrows():
        values = {k: row[k] for k in p.keys}
        whole = evaluate(p, ex, values, "check", prune=False)
        if row["pruned"]:  # infeasible for the full set of runs too
            assert not whole["feasible"] and whole["stats"]["peak_dv.max"] > 60.0
            assert whole["stats"]["peak_dv.max"] >= row["peak_dv.max"]
        else:  # stages concatenated = one full batch, exactly
            for k, v in whole["stats"].items():
                assert row[k] == v or (math.isnan(v) and math.isnan(row[k])), k
            assert bool(row["feasible"]) == whole["feasible"]


def test_pareto_equals_the_unpruned_study_on_a_space_both_cover(studies):
    (trials, pareto), (full, pareto_full) = studies
    keys = ["controller.tau", "controller.k1"]
    assert len(trials.drop_duplicates(keys)) == len(full.drop_duplicates(keys)) == 9
    assert len(pareto) >= 2
    pd.testing.assert_frame_equal(pareto.drop(columns="trial"), pareto_full.drop(columns="trial"))


def test_values_independent_sampler_gives_the_same_pareto_trial_for_trial(tmp_path):
    """TPE's random start-up proposes from the seed and the trial index alone: both studies
    evaluate the same points, and stopping early changes no feasible row."""
    a, pa = _tpe(tmp_path, "a", True)
    b, pb = _tpe(tmp_path, "b", False)
    assert a["pruned"].any() and not b["pruned"].any()
    cols = ["trial", "controller.tau", "controller.k1", "feasible"]
    pd.testing.assert_frame_equal(a[cols], b[cols])
    assert len(pa) >= 1
    pd.testing.assert_frame_equal(pa, pb)


def _tpe(tmp_path, name, prune):
    d = _problem(prune=prune, sampler="tpe", startup=40, trials=12)
    d["tune"].pop("population")
    out = tmp_path / name
    pareto = tune(d, out, workers=1, progress=False)
    return pd.read_csv(out / "trials.csv"), pareto
