"""encircle tune: best files meet the constraints when re-run alone, the Pareto table is
non-dominated (brute-force oracle), a problem with a known optimum is solved, bad tune files
give one-line errors naming the key, interrupted studies resume to the same tables, and
local, pooled and Dask evaluations agree."""

import math
import tomllib
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from encircle import simulate_file
from encircle.cli import main
from encircle.io.checking import ConfigError
from encircle.io.scenario_file import load_scenario
from encircle.studies.sweep import load_sweep
from encircle.studies.tune import Param, load_tune, pareto_mask, statistic, tune
from encircle.studies.tune.evaluation import Executor, evaluate
from encircle.studies.tune.outputs import toml_text

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
ROWS = [[18.2249, 71.4778, 8.0, 0.0], [-11.6509, 97.6854, 8.5, 0.7854],
        [-1.4301, 133.4849, 9.0, 1.5708], [3.8123, 103.1, 9.5, 2.3562]]


SMALL = """
[base.scenario]
t_end = 20.0
initial = [[18.2249, 71.4778, 8.0, 0.0], [-11.6509, 97.6854, 8.5, 0.7854],
           [-1.4301, 133.4849, 9.0, 1.5708], [3.8123, 103.1, 9.5, 2.3562]]
integrator = {rtol = 1e-5, atol = 1e-5, t_sample = 0.1}

[base.random]
count = 4
seed = 2
x = [-120.0, 120.0]
y = [-120.0, 120.0]
v = [5.0, 10.0]

[space]
"controller.tau" = [-0.2, 0.2]
"controller.k1" = {range = [0.2, 2.0], log = true}
"controller.k2" = {range = [0.2, 2.0], log = true}

[[objectives]]
metric = "final_error"
statistic = "mean"

[[objectives]]
metric = "effort"
statistic = "p95"

[[constraints]]
metric = "peak_dv"
statistic = "max"
"<=" = 40.0

[[constraints]]
metric = "disconnections"
statistic = "max"
"<=" = 0

[tune]
trials = 16
seed = 4
population = 6
"""


def small_problem(**tune_keys):
    """Two objectives, two constraints, 4 random starts of 20 s: a few seconds per study."""
    d = tomllib.loads(SMALL)
    d["tune"].update(tune_keys)
    return d


@pytest.fixture(scope="module")
def small_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("tune") / "small"
    pareto = tune(small_problem(), out, workers=1, progress=False)
    return out, pareto


def _read(out):
    return (Path(out) / "trials.csv").read_text(), (Path(out) / "pareto.csv").read_text()


# ---------------------------------------------------------------------------- outputs
def test_outputs_exist_and_pareto_has_feasible_rows(small_run):
    out, pareto = small_run
    for f in ("trials.csv", "pareto.csv", "pareto.png", "summary.html", "reference.csv",
              "study.journal", "manifest.json"):
        assert (out / f).is_file(), f
    assert len(pareto) >= 1
    trials = pd.read_csv(out / "trials.csv")
    assert len(trials) == 16 and list(trials["trial"]) == list(range(16))
    assert trials["feasible"].any() and not trials["feasible"].all()
    refs = pd.read_csv(out / "reference.csv")
    assert list(refs["tau"]) == [-0.2, -0.1, 0.0, 0.1, 0.2]
    html = (out / "summary.html").read_text()
    assert "data:image/png;base64," in html and "Pareto points" in html
    assert len(list((out / "best").glob("*-sweep.toml"))) == len(pareto)


def test_best_toml_rerun_alone_meets_every_constraint(small_run):
    out, pareto = small_run
    problem = load_tune(small_problem())
    for k in range(1, min(len(pareto), 3) + 1):
        path = out / "best" / f"{k}.toml"
        row = pareto.iloc[k - 1]
        spec = load_scenario(path)  # a complete scenario file
        for key in problem.keys:
            sect, name = key.split(".")
            assert getattr(getattr(spec.scenario, sect), name) == pytest.approx(row[key], rel=0, abs=0)
        runs = [simulate_file(path, [f"initial.sample={s}"], parallel=False).metrics()
                for s in range(4)]
        peak = max(m["peak_dv"] for m in runs)
        disc = max(m["disconnections"] for m in runs)
        assert peak <= 40.0 and disc <= 0
        assert peak == row["peak_dv.max"]
        assert np.mean([m["final_error"] for m in runs]) == pytest.approx(row["final_error.mean"], rel=1e-12)
        assert np.percentile([m["effort"] for m in runs], 95) == pytest.approx(row["effort.p95"], rel=1e-12)
        assert load_sweep(out / "best" / f"{k}-sweep.toml").n_runs == 4


def _dominates(a, b, signs):
    a, b = np.asarray(a) * signs, np.asarray(b) * signs
    return bool(np.all(a <= b) and np.any(a < b))


def test_pareto_points_are_non_dominated_brute_force(small_run):
    out, pareto = small_run
    trials = pd.read_csv(out / "trials.csv")
    cols = ["final_error.mean", "effort.p95"]
    signs = np.array([1.0, 1.0])
    feas = trials[trials["feasible"]]
    par = pd.read_csv(out / "pareto.csv")
    assert set(par["trial"]) <= set(feas["trial"])
    for _, p in par.iterrows():
        for _, t in feas.iterrows():
            assert not _dominates(t[cols], p[cols], signs), (t["trial"], p["trial"])
    for _, t in feas.iterrows():  # complete: every feasible trial left out is dominated
        if t["trial"] not in set(par["trial"]):
            assert any(_dominates(p[cols], t[cols], signs) or np.array_equal(p[cols], t[cols])
                       for _, p in par.iterrows()), t["trial"]


def test_pareto_mask_against_loops():
    rng = np.random.default_rng(0)
    for _ in range(20):
        v = rng.integers(0, 5, size=(25, 3)).astype(float)  # many ties
        dirs = ["minimize", "maximize", "minimize"]
        signs = np.array([1.0, -1.0, 1.0])
        want = [not any(_dominates(v[j], v[i], signs) for j in range(len(v))) for i in range(len(v))]
        assert list(pareto_mask(v, dirs)) == want


def test_statistic_matches_numpy_and_never_is_inf():
    rng = np.random.default_rng(1)
    for n in (1, 2, 7, 50):
        x = rng.normal(size=n)
        assert statistic(x, "p95") == pytest.approx(np.percentile(x, 95), rel=1e-13, abs=1e-15)
        assert statistic(x, "mean") == pytest.approx(np.mean(x), rel=1e-13)
        assert statistic(x, "max") == x.max() and statistic(x, "min") == x.min()
    x = np.array([1.0, 2.0, np.inf])
    assert statistic(x, "mean") == math.inf and statistic(x, "max") == math.inf
    assert statistic(x, "min") == 1.0
    assert statistic(np.r_[np.arange(40.0), [np.inf] * 10], "p95") == math.inf
    # 50 values: p95 interpolates between the 47th and 48th smallest, both finite here
    assert statistic(np.r_[np.arange(49.0), [np.inf]], "p95") == pytest.approx(46.55, abs=1e-12)


def test_toml_text_round_trips():
    d = {"name": "x \"q\"", "t_end": 20.0, "initial": [[1.0, 2.0, 8.0, 0.0], [3.0, 4.0, 9.0, -1e-06]],
         "controller": {"tau": -0.1, "k1": 1, "neighbour_accel": "exact"},
         "uav": {"v_min": 5.0, "max_accel": math.inf},
         "target": {"kind": "waypoints", "points": [[0.0, 0.0], [10.0, 5.0]], "speed": 3.0},
         "observer": {"kind": "fractional", "initial_speed": [1.0, 2.0]}}
    assert tomllib.loads(toml_text(d)) == d


# ---------------------------------------------------------------------------- known optimum
def test_finds_known_optimum_formation_radius():
    """Four UAVs start exactly on a square of radius 100 m around a target, with its
    velocity: the formation error is |delta - 100| at t = 0 and (nearly) at the end of a
    0.2 s run, so final_error is minimal at delta = 100 m."""
    psi = 2 * np.pi * np.arange(1, 5) / 4  # psi_i = 2 pi i / n, i = 1..n (NOTES decision 1)
    rows = [[100 * math.cos(a), 100 * math.sin(a), 10.0, 0.0] for a in psi]
    prob = {"base": {"scenario": {"t_end": 0.2, "initial": rows,
                                  "target": {"kind": "constant_velocity", "velocity": [10.0, 0.0],
                                             "start": [0.0, 0.0]},
                                  "controller": {"k1": 0.05, "k2": 0.05},
                                  "integrator": {"rtol": 1e-8, "atol": 1e-8, "t_sample": 0.1}}},
            "space": {"formation.delta": [40.0, 160.0]},
            "objectives": [{"metric": "final_error", "statistic": "max"}],
            "tune": {"trials": 40, "seed": 0, "sampler": "tpe", "reference": False}}
    p = load_tune(prob)
    ex = Executor(p, workers=1)
    for d in (60.0, 130.0):  # the objective is |delta - 100| to within the 0.2 s drift
        v = evaluate(p, ex, {"formation.delta": d}, "t")["stats"]["final_error.max"]
        assert v == pytest.approx(abs(d - 100.0), rel=2e-3)
    import tempfile
    with tempfile.TemporaryDirectory() as tmp:
        pareto = tune(p, tmp, workers=1, progress=False)
    assert len(pareto) == 1
    assert pareto["formation.delta"].iloc[0] == pytest.approx(100.0, abs=2.0)
    assert pareto["final_error.max"].iloc[0] < 2.0


# ---------------------------------------------------------------------------- bad files
def _bad(mutate):
    d = small_problem()
    mutate(d)
    return d


BAD = [
    (lambda d: d.pop("base"), "base is missing"),
    (lambda d: d.update(extra=1), "unknown key extra"),
    (lambda d: d["base"].update(file="nope.toml"), "base.file"),
    (lambda d: d["base"]["scenario"].update(t_end=-1.0), "base.scenario.t_end"),
    (lambda d: d["base"]["random"].update(count=0), "base.random.count"),
    (lambda d: d["base"].update(colour=1), "base.colour"),
    (lambda d: d.pop("space"), "space is missing"),
    (lambda d: d["space"].update({"controller.tau": [-0.7, 0.2]}), 'space."controller.tau"'),
    (lambda d: d["space"].update({"controller.tau": [0.2, -0.1]}), 'space."controller.tau"'),
    (lambda d: d["space"].update({"controller.k1": {"range": [0.0, 2.0], "log": True}}),
     'space."controller.k1".range'),
    (lambda d: d["space"].update({"controller.k1": {"range": [0.1, 2.0], "logg": True}}),
     'space."controller.k1".logg'),
    (lambda d: d["space"].update({"controller.tau": [1, 2, 3]}), 'space."controller.tau"'),
    (lambda d: d["space"].update({"controller.gain": [1.0, 2.0]}), 'space."controller.gain"'),
    (lambda d: d["space"].update({"controller.neighbour_accel": ["exact", "psychic"]}),
     'space."controller.neighbour_accel"'),
    (lambda d: d.pop("objectives"), "objectives is missing"),
    (lambda d: d["objectives"][0].update(metric="speed"), "objectives[0].metric"),
    (lambda d: d["objectives"][0].update(statistic="median"), "objectives[0].statistic"),
    (lambda d: d["objectives"][1].update(direction="up"), "objectives[1].direction"),
    (lambda d: d["objectives"][0].update(metric="speed_est_rms"), "objectives[0].metric"),
    (lambda d: d["constraints"][0].pop("<="), "constraints[0] needs exactly one bound"),
    (lambda d: d["constraints"][0].update({">=": 1.0}), "constraints[0] needs exactly one bound"),
    (lambda d: d["constraints"][1].update({"<=": "zero"}), 'constraints[1]."<="'),
    (lambda d: d["tune"].update(trials=0), "tune.trials"),
    (lambda d: d["tune"].update(sampler="cmaes"), "tune.sampler"),
    (lambda d: d["tune"].update(budget=3), "tune.budget"),
    (lambda d: d["tune"].update(sampler="tpe"), "tune.population"),
]


@pytest.mark.parametrize("mutate, key", BAD)
def test_bad_tune_files_name_the_key(mutate, key):
    with pytest.raises(ConfigError) as e:
        load_tune(_bad(mutate))
    msg = str(e.value)
    assert "\n" not in msg and key in msg, msg


def test_cli_bad_file_one_line_exit_2(tmp_path, capsys):
    f = tmp_path / "bad.toml"
    f.write_text('[base]\nfile = "missing.toml"\n[space]\n"controller.tau" = [-0.1, 0.1]\n'
                 '[[objectives]]\nmetric = "effort"\nstatistic = "mean"\n')
    assert main(["tune", str(f), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "base.file" in err and "Traceback" not in err
    assert main(["tune", str(f), "--trials", "0"]) == 2
    assert "--trials" in capsys.readouterr().err


def test_example_file_validates():
    p = load_tune(EXAMPLES / "tune-smooth.toml")
    assert p.n_runs == 50 and p.trials == 200 and p.keys == ["controller.tau", "controller.k1", "controller.k2"]
    assert [c.label for c in p.constraints] == ["peak_dv.max <= 10", "disconnections.max <= 0"]
    assert p.never_metrics == ["convergence_time"]


# ---------------------------------------------------------------------------- resumption
def test_resume_after_interruptions_gives_the_same_tables(small_run, tmp_path, monkeypatch):
    ref_out, _ = small_run
    out = tmp_path / "resumed"
    calls = {"n": 0}
    real = Executor.evaluate

    def dying(self, definition, tag, runs=None):  # the process "dies" in the middle of trial 5
        calls["n"] += 1
        if tag == "5":
            raise KeyboardInterrupt
        return real(self, definition, tag, runs)

    monkeypatch.setattr(Executor, "evaluate", dying)
    with pytest.raises(KeyboardInterrupt):
        tune(small_problem(), out, workers=1, progress=False)
    monkeypatch.setattr(Executor, "evaluate", real)

    real_suggest = Param.suggest
    state = {"n": 0}

    def dying_suggest(self, trial):  # ... and later between two draws of trial 9
        if self.key == "controller.k2" and trial.user_attrs.get("encircle:index") == 9 and not state["n"]:
            state["n"] = 1
            raise KeyboardInterrupt
        return real_suggest(self, trial)

    monkeypatch.setattr(Param, "suggest", dying_suggest)
    with pytest.raises(KeyboardInterrupt):
        tune(small_problem(), out, workers=1, progress=False)
    monkeypatch.setattr(Param, "suggest", real_suggest)
    with open(out / "study.journal", "ab") as f:  # a write cut short by a kill
        f.write(b'{"op_code": 5, "worker_id": "x", "trial_id"')
    tune(small_problem(), out, workers=1, progress=False)
    assert _read(out) == _read(ref_out)


def test_more_trials_continue_the_study_and_other_problems_are_refused(small_run, tmp_path):
    ref_out, _ = small_run
    out = tmp_path / "grow"
    tune(small_problem(), out, trials=10, workers=1, progress=False)
    tune(small_problem(), out, workers=1, progress=False)  # to the file's 16
    assert _read(out) == _read(ref_out)
    from encircle.studies.tune import TuneError
    other = small_problem(seed=5)
    with pytest.raises(TuneError, match="different tune problem"):
        tune(other, out, workers=1, progress=False)


def test_process_pool_gives_the_same_tables(small_run, tmp_path):
    ref_out, _ = small_run
    out = tmp_path / "pool"
    tune(small_problem(), out, workers=2, progress=False)
    assert _read(out) == _read(ref_out)


def test_dask_gives_the_same_tables(small_run, tmp_path):
    distributed = pytest.importorskip("dask.distributed")
    ref_out, _ = small_run
    out = tmp_path / "dask"
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", dashboard_address=None) as cl:
        tune(small_problem(), out, scheduler=cl.scheduler_address, progress=False)
    assert _read(out) == _read(ref_out)


def test_cli_tune_runs_and_prints_the_answer(tmp_path, capsys):
    f = tmp_path / "t.toml"
    f.write_text(SMALL.replace("trials = 16", "trials = 6"))
    assert main(["tune", str(f), "--out", str(tmp_path / "o"), "--quiet"]) == 0
    assert (tmp_path / "o" / "pareto.csv").is_file() and not capsys.readouterr().out
    assert main(["tune", str(f), "--out", str(tmp_path / "o")]) == 0  # resumes: nothing to do
    assert "6 trials x 4 runs (0 trials computed now" in capsys.readouterr().out


@pytest.mark.parametrize("garbage", [b"not json at all\n", b"\xff\xfe\x00garbage\n"])
def test_a_damaged_journal_is_a_tune_error_naming_it(tmp_path, garbage):
    from encircle.studies.tune import TuneError

    out = tmp_path / "t"
    tune(small_problem(trials=2), out, workers=1, progress=False)
    with open(out / "study.journal", "ab") as f:
        f.write(garbage)
    with pytest.raises(TuneError, match="study.journal: damaged"):
        tune(small_problem(trials=3), out, workers=1, progress=False)


def test_a_point_whose_runs_have_no_metrics_is_an_error_not_a_nan():
    # a run that diverged or moved impossibly has NaN metrics: the trial fails with a reason
    # (optuna refuses a NaN constraint)
    from encircle.measure.metrics import METRIC_DOCS

    problem = load_tune(small_problem(prune=False))

    class Stub:
        def evaluate(self, defn, tag, runs):
            runs = np.asarray(runs, dtype=np.int64)
            out = {"run": runs, **{m: np.ones(runs.size) for m in METRIC_DOCS}}
            out["peak_dv"][0] = np.nan
            return out

    values = {p.key: p.choices[0] if p.choices else p.low for p in problem.space}
    res = evaluate(problem, Stub(), values, "0")
    assert "no metrics" in res["error"] and res["error"].startswith("1 of ")
