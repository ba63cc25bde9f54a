"""Hardening (issue 12): sizes checked before allocation, absurd magnitudes refused, honest
integration flags (diverged, limited), the sweep store's checksums, sweep-definition
errors, wrong types at the API, one-line errors for foreign files, and every TOML example
in the docstrings and in examples/ executed."""

import dataclasses
import json
import re
import shutil
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import encircle
from encircle.io import scenario_file
from encircle.model import limits
from encircle.studies.sweep import store as sweep_store
from encircle.cli import main
from encircle.io.checking import ConfigError
from encircle.model import integrator as methods
from encircle.errors import FileFormatError, ValidationError, check_array, check_real
from encircle.measure.metrics import METRIC_DOCS, convergence_time
from encircle.run import simulation
from encircle.run.simulation import _check_outputs
from encircle.studies.sweep import SweepError, load_sweep, run_sweep
from encircle.studies.sweep.store import TIMING_COLUMNS
from encircle.run.simulation import simulate_file


def assert_same_runs(a, b):
    """Two sweep summaries equal but for their timings (each run's seconds)."""
    pd.testing.assert_frame_equal(a.drop(columns=list(TIMING_COLUMNS)),
                                  b.drop(columns=list(TIMING_COLUMNS)))


EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
B = "initial = [[18.2, 71.5, 8.0, 0.0], [-11.7, 97.7, 8.5, 0.8]]\n"


def run_cli(capsys, *argv):
    code = main([str(a) for a in argv])
    cap = capsys.readouterr()
    return code, cap.out, cap.err


# ---------------------------------------------------------------------------- sizes, bounds
#: (what, file text, the message after "FILE: ")
BAD_SIZES = [
    ("t_end 1e308", B + "t_end = 1e308\n", "t_end = 1e+308 is out of range: must be a finite number > 0 and <= 100000 s"),
    ("t_end 1e7", B + "t_end = 1e7\n", "t_end = 10000000.0 is out of range: must be a finite number > 0 and <= 100000 s"),
    ("tiny t_sample", B + "t_end = 100.0\n[integrator]\nt_sample = 1e-9\n",
     "integrator.t_sample = 1e-09 is out of range: must be at most 1e+06 output times (t_end / t_sample + 1) "
     "(it gives 1e+11: raise t_sample or shorten t_end)"),
    ("rk4 steps", B + "t_end = 1000.0\n[integrator]\nmethod = \"rk4\"\ndt = 1e-6\nt_sample = 1.0\n",
     "integrator.dt = 1e-06 is out of range: must be at most 1e+07 steps (t_end / dt) (it gives 1e+09: "
     "raise integrator.dt or shorten t_end)"),
    ("rk4 dt > t_end", B + "t_end = 0.5\n[integrator]\nmethod = \"rk4\"\ndt = 1.0\n",
     "integrator.dt = 1.0 is out of range: must be <= t_end = 0.5 (a fixed step longer than the horizon)"),
    ("rk4 dt not dividing t_end", B + "t_end = 1.005\n[integrator]\nmethod = \"rk4\"\ndt = 0.01\n",
     "integrator.dt = 0.01 is out of range: must be a divisor of t_end = 1.005 (t_end / dt = 100.5; e.g. dt = 0.0099505)"),
    ("target table rows", B + "t_end = 90000.0\n[integrator]\nt_sample = 10.0\n",
     "t_end = 90000.0 is out of range: must be at most 5e+06 target-table rows (t_end / 0.01 s) "
     "(it gives 9e+06: shorten t_end)"),
    ("noise table", B + "observer = \"linear\"\nt_end = 100.0\n[noise]\nposition_std = 1.0\nperiod = 1e-5\n",
     "noise.period = 1e-05 is out of range: must be at most 5e+06 noise samples (t_end / noise.period x UAVs) "
     "(it gives 2e+07: raise noise.period or shorten t_end)"),
    ("control samples", B + "t_end = 100.0\n[controller]\nsample_period = 1e-6\n",
     "controller.sample_period = 1e-06 is out of range: must be at most 1e+07 control samples "
     "(t_end / sample_period) (it gives 1e+08: raise controller.sample_period or shorten t_end)"),
    ("random n", "[initial]\nn = 1000000000\n", "initial.n = 1000000000 is out of range: must be an integer >= 1 and <= 16384"),
    ("huge gain", B + "[controller]\nk1 = 1e300\n", "controller.k1 = 1e+300 is out of range: must be a finite number >= 1e-06 and <= 1e+06"),
    ("tiny gain", B + "[controller]\nk2 = 1e-300\n", "controller.k2 = 1e-300 is out of range: must be a finite number >= 1e-06 and <= 1e+06"),
    ("huge tau", B + "[controller]\ntau = 10.0\n", "controller.tau = 10.0 is out of range: must be a finite number > -0.5 and <= 5"),
    ("huge radius", B + "[formation]\ndelta = 1e300\n", "formation.delta = 1e+300 is out of range: must be at most 1e+07 m in magnitude"),
    ("huge range", B + "[graph]\nR = 1e300\n", "graph.R = 1e+300 is out of range: must be a finite number > 0 and <= 1e+07"),
    ("huge sigma", B + "[graph]\nsigma = 1e300\n", "graph.sigma = 1e+300 is out of range: must be a finite number >= 0 and <= 100"),
    ("huge position", "initial = [[1e300, 0.0, 8.0, 0.0]]\n", "initial.x = [1e+300] is out of range: must be at most 1e+07 m in magnitude"),
    ("huge heading", "initial = [[0.0, 0.0, 8.0, 1e300]]\n", "initial.phi = [1e+300] is out of range: must be at most 1e+04 rad in magnitude"),
    ("huge v_max", B + "[uav]\nv_max = 1e300\n", "uav.v_max = 1e+300 is out of range: must be a finite number > 0 and <= 10000"),
    ("huge max_accel", B + "[uav]\nmax_accel = 1e300\n",
     "uav.max_accel = 1e+300 is out of range: must be > 0 and <= 1e+06 (inf: no limit)"),
    ("huge target speed", B + "[target]\nspeed = 1e300\n", "target.speed = 1e+300 is out of range: must be at most 1e+04 m/s in magnitude"),
    ("unicycle periods", B + "[target]\nreading = \"unicycle\"\nperiod = 1e-6\n",
     "target.period = 1e-06 is out of range: must be at most 1e+03 periods of the unicycle manoeuvre in t_end "
     "(t_end / target.period) (it gives 1.5e+08: raise target.period or shorten t_end)"),
    ("huge circle", B + "[target]\nkind = \"circle\"\nradius = 1e300\n",
     "target.radius = 1e+300 is out of range: must be at most 1e+07 m in magnitude"),
    ("target far away", B + "t_end = 20000.0\n[target]\nkind = \"constant_velocity\"\nstart = [0.0, 0.0]\n"
     "velocity = [9000.0, 0.0]\n[integrator]\nt_sample = 10.0\n",
     "target = '|position| up to 1.8e+08 m' is out of range: must be a motion within 1e+08 m of the origin on [0, t_end]"),
    ("overflowing waypoints", B + "[target]\nkind = \"waypoints\"\npoints = [[0.0, 0.0], [1e6, 0.0]]\ntimes = [0.0, 1e-3]\n",
     "target = 'speed up to 1e+09 m/s' is out of range: must be a motion with speed <= 1e+04 m/s on [0, t_end]"),
    ("huge observer gain", B + "[observer]\nkind = \"linear\"\nl1 = 1e300\n",
     "observer.l1 = 1e+300 is out of range: must be a finite number >= 1e-06 and <= 1e+06"),
    ("huge noise", B + "observer = \"linear\"\n[noise]\nposition_std = 1e300\n",
     "noise.position_std = 1e+300 is out of range: must be a finite number >= 0 and <= 10000"),
    ("tiny rtol", B + "[integrator]\nrtol = 1e-300\n", "integrator.rtol = 1e-300 is out of range: must be a finite number >= 1e-13 and < 1"),
    ("huge atol", B + "[integrator]\natol = 1e300\n", "integrator.atol = 1e+300 is out of range: must be a finite number >= 1e-13 and <= 1000, "
     "or a list of 3 such numbers"),
    ("bad per-kind atol", B + "[integrator]\natol = [1e-6, 1e-6]\n",
     "integrator.atol = [1e-06, 1e-06] is out of range: must be a list of 3 numbers"),
    ("per-kind atol with a zero", B + "[integrator]\natol = [1e-6, 0.0, 1e-3]\n",
     "integrator.atol = [1e-06, 0.0, 0.001] is out of range: must be a finite number >= 1e-13 and <= 1000 "
     "(each of the 3)"),
]


@pytest.mark.parametrize("what,text,message", BAD_SIZES, ids=[c[0] for c in BAD_SIZES])
def test_sizes_and_magnitudes_are_validation_errors(tmp_path, capsys, what, text, message):
    f = tmp_path / "bad.toml"
    f.write_text(text)
    code, out, err = run_cli(capsys, "validate", f)
    assert (code, out, err) == (2, "", f"{f}: {message}\n")
    code, out, err = run_cli(capsys, "run", f, "-o", tmp_path / "o", "-q")  # the same line
    assert (code, out, err) == (2, "", f"{f}: {message}\n")


BAD_SWEEPS = [
    ("random.count 1e9", "[random]\ncount = 1000000000\n",
     "random.count = 1000000000 is out of range: must be an integer >= 1 and <= 1000000 (runs of one sweep)"),
    ("linspace 1e9", '[grid]\n"graph.R" = {linspace = [100.0, 300.0, 1000000000]}\n',
     'grid."graph.R".linspace = [100.0, 300.0, 1000000000] has too many points: num must be <= 100000'),
    ("grid points", "[grid]\n" + "".join(f'"{k}" = {{linspace = [1.0, 2.0, 400]}}\n'
                                         for k in ("controller.k1", "controller.k2")),
     "grid has 160000 points (the product of the value counts): at most 100000; use fewer values per key, "
     "or several sweeps"),
    ("runs", '[grid]\n"controller.k1" = {linspace = [1.0, 2.0, 1000]}\n[random]\ncount = 100000\n',
     "random.count = 100000 gives 1000 x 100000 = 100000000 runs: at most 1000000 per sweep; lower "
     "random.count or use fewer grid values"),
    ("duplicate key, two spellings", '[grid]\ncontroller.tau = [0.1]\n"controller.tau" = [0.2]\n',
     'grid."controller.tau" repeats grid.controller.tau (one key written twice): give each grid key once'),
    ("duplicate key, n and initial.n", '[grid]\nn = [2]\n"initial.n" = [3]\n[random]\ncount = 2\n',
     'grid."initial.n" repeats grid.n (one key written twice): give each grid key once'),
    ("duplicate key, subtable", '[grid]\n"graph.R" = [200.0]\n[grid.graph]\nR = [300.0]\n',
     'grid.graph.R repeats grid."graph.R" (one key written twice): give each grid key once'),
    ("grid value too big", '[grid]\n"controller.k1" = [1.0, 1e300]\n',
     'grid."controller.k1"[1] = 1e+300: controller.k1 = 1e+300 is out of range: must be a finite number '
     '>= 1e-06 and <= 1e+06'),
]


@pytest.mark.parametrize("what,text,message", BAD_SWEEPS, ids=[c[0] for c in BAD_SWEEPS])
def test_sweep_sizes_and_duplicates(tmp_path, capsys, what, text, message):
    f = tmp_path / "bad.toml"
    f.write_text("[sweep]\nchunk_size = 10\n[scenario]\n" + B + "t_end = 1.0\n" + text)
    code, out, err = run_cli(capsys, "validate", f)
    assert (code, out, err) == (2, "", f"{f}: {message}\n")


def test_sizes_are_checked_before_allocation(monkeypatch):
    """The output grid, tables and batches are refused before numpy allocates them."""
    s = encircle.paper_scenario("A", -0.1)
    calls = []
    real = np.zeros
    monkeypatch.setattr(np, "zeros", lambda *a, **k: calls.append(a) or real(*a, **k))
    for kw in (dict(t_end=1e308), dict(t_end=100.0, t_sample=1e-9), dict(t_end=1e5, t_sample=1e-3)):
        with pytest.raises(ValidationError):
            encircle.simulate(s, **kw)
    assert calls == []
    with pytest.raises(ValidationError, match="MiB of outputs per batch"):
        limits.check_batch_bytes(2000, 100_001, 100)


# ---------------------------------------------------------------------------- types
@pytest.mark.parametrize("call,field", [
    (lambda s: encircle.simulate(s, t_end="5"), "t_end"),
    (lambda s: encircle.simulate(s, t_end=1.0, rtol="1e-6"), "integrator.rtol"),
    (lambda s: encircle.simulate(s, t_end=1.0, atol=["1e-6", 1e-6, 1e-6]), "integrator.atol"),
    (lambda s: encircle.simulate(s, t_end=1.0, method="rk4", dt=b"0.01"), "integrator.dt"),
    (lambda s: encircle.simulate(s, t_end=True), "t_end"),
    (lambda s: encircle.simulate(s, t_end=1.0, t_sample="0.1"), "t_sample"),
    (lambda s: s.replace(tau="-0.1"), "controller.tau"),
    (lambda s: encircle.Graph(R="300"), "graph.R"),
    (lambda s: encircle.UAVModel(max_accel="5"), "uav.max_accel"),
    (lambda s: encircle.Scenario(initial=[["1", "2", "8", "0"]]), "initial"),
    (lambda s: encircle.Scenario(initial=[[True, False, True, False]]), "initial"),
    (lambda s: encircle.Formation(2, delta="100"), "formation.delta"),
])
def test_wrong_types_at_the_api(call, field):
    s = encircle.paper_scenario("A", -0.1)
    with pytest.raises(ValidationError) as e:
        call(s)
    assert e.value.field == field


def test_check_real_accepts_numbers_only():
    assert check_real("x", np.float32(2.5)) == 2.5 and check_real("x", np.int64(3)) == 3.0
    assert check_real("x", np.array(1.5)) == 1.5
    for bad in ("1", b"1", True, None, [1.0], complex(1, 0)):
        with pytest.raises(ValidationError):
            check_real("x", bad)
    with pytest.raises(ValidationError):
        check_array("x", ["1.0", "2.0"], (2,))


# ---------------------------------------------------------------------------- honest integration
def test_check_outputs_against_a_plain_oracle():
    rng = np.random.default_rng(1)
    T, n = 30, 3
    ts = np.linspace(0.0, 2.9, T)
    y = np.zeros((T, n, 6))
    y[:, :, 0] = 10.0 * ts[:, None]  # 10 m/s, v_max = 25
    u, lam = rng.normal(size=(T, n, 2)), np.ones(T)
    assert _check_outputs(y, u, lam, ts, 25.0) == (None, None)
    assert _check_outputs(y, u, lam, ts, 9.0) == (None, 0.0)  # faster than 9 m/s from the start
    y2 = y.copy()
    y2[17:, 1, 1] += 1e8  # a jump of 1e8 m between samples 16 and 17
    assert _check_outputs(y2, u, lam, ts, 25.0) == (None, float(ts[16]))
    y2[22, 2, 5] = np.nan  # an observer state
    assert _check_outputs(y2, u, lam, ts, 25.0) == (float(ts[22]), None)
    lam2 = lam.copy()
    lam2[4] = np.inf
    assert _check_outputs(y, u, lam2, ts, 25.0)[0] == float(ts[4])


@pytest.fixture(autouse=True)
def _fault_injection(monkeypatch):
    """The engine runs a method's compiled loop through ``run.simulation.run_method``: a test
    method with an ``inject`` hook (below) gets the real loop to wrap."""
    real = simulation.run_method

    def dispatch(method, *args, **kw):
        inject = getattr(method, "inject", None)
        return real(method, *args, **kw) if inject is None else inject(real, *args, **kw)

    monkeypatch.setattr(simulation, "run_method", dispatch)


@dataclasses.dataclass(frozen=True)
class _Faulty(methods.RK4):
    """Fault injection: RK4, then damage the first run's outputs from sample ``at`` on."""

    at: int = 12
    fault: str = "nan"

    def inject(self, real, parallel, y0, model, pair, t_end, ts, out, done=None, **kw):
        def damaged(runs):  # before the caller reads the runs (done: as each chunk ends)
            if 0 in runs:
                oy = out[0]
                if self.fault == "nan":
                    oy[0, self.at:, 0, 0] = np.nan
                else:
                    oy[0, self.at:, 0, 0] += 1e8  # 1e8 m in one sample interval
            if done is not None:
                done(runs)

        real(self, parallel, y0, model, pair, t_end, ts, out, done=damaged, **kw)


@dataclasses.dataclass(frozen=True)
class _FaultyEarly(_Faulty):
    at: int = 3


def test_non_finite_run_is_flagged_and_has_no_metrics():
    s = encircle.paper_scenario("A", 0.0)
    good = encircle.simulate(s, t_end=3.0, method="rk4", dt=0.01, t_sample=0.1)
    assert good.integrator["diverged"] is False and np.isfinite(good.metrics()["final_error"])
    bad = encircle.simulate(s, t_end=3.0, method=_Faulty(dt=0.01), t_sample=0.1)
    assert bad.integrator["diverged"] is True and bad.integrator["diverged_at"] == pytest.approx(1.2)
    m = bad.metrics()
    assert set(m) == set(METRIC_DOCS) and all(np.isnan(v) for v in m.values())
    # even without the flag (a result loaded from elsewhere), NaN states are never "converged"
    bad.integrator["diverged"] = False
    assert np.isnan(bad.metrics()["convergence_time"])


@dataclasses.dataclass(frozen=True)
class _Raising(methods.RK4):
    """Fault injection: the compiled loop stops with ZeroDivisionError (as numba does on a
    singular solve) whenever the batch holds a run with k1 = 7."""

    def inject(self, real, parallel, y0, model, *rest, **kw):
        lp = model[1]  # the fractional law's kernel parameters: alpha1, alpha2, k1, k2
        if np.any(lp[:, 2] == 7.0):
            raise ZeroDivisionError("division by zero")
        real(self, parallel, y0, model, *rest, **kw)


def test_engine_error_in_a_batch_flags_only_its_run():
    s = encircle.paper_scenario("A", 0.0)
    group = [s, s.replace(k1=7.0), s.replace(k1=2.0)]
    rs = encircle.simulate_many(group, t_end=1.0, method=_Raising(dt=0.01))
    assert [r.integrator["diverged"] for r in rs] == [False, True, False]
    assert rs[1].integrator["engine_error"] == "ZeroDivisionError"
    assert all(np.isnan(v) for v in rs[1].metrics().values())
    for k in (0, 2):  # the others as if computed alone
        alone = encircle.simulate(group[k], t_end=1.0, method="rk4", dt=0.01)
        np.testing.assert_array_equal(rs[k].positions, alone.positions)


def test_convergence_time_counts_nan_as_not_converged():
    t = np.arange(6.0)
    e = np.array([[5.0, 5.0], [0.5, 0.2], [0.1, np.nan], [0.1, 0.1], [0.1, 0.1], [0.1, 0.1]])
    assert convergence_time(t, e) == 3.0  # oracle: last non-converged sample is t = 2
    e[-1, 0] = np.nan
    assert np.isnan(convergence_time(t, e))
    assert np.isnan(convergence_time(t, np.full(6, np.nan)))


def test_impossible_motion_is_flagged_limited():
    s = encircle.paper_scenario("A", 0.0)
    r = encircle.simulate(s, t_end=3.0, method=_Faulty(dt=0.01, fault="jump"), t_sample=0.1)
    assert r.integrator["limited"] is True and r.integrator["diverged"] is False
    assert r.integrator["impossible_motion_at"] == pytest.approx(1.1)
    ok = encircle.simulate(s, t_end=3.0, method="rk4", dt=0.01, t_sample=0.1)
    assert ok.integrator["limited"] is False and "impossible_motion_at" not in ok.integrator
    # loose tolerances that really do move a UAV faster than v_max are flagged too
    loose = encircle.simulate(s.replace(tau=5.0, k1=1e6, k2=1e6), t_end=2.0, rtol=0.5, atol=1e3)
    assert loose.integrator["limited"] is True
    # not a solution of the model: no metric, none of them an impossible number
    for bad in (r, loose):
        assert all(np.isnan(v) for v in bad.metrics().values())
    assert np.isfinite(ok.metrics()["final_error"])


def test_no_event_after_t_end_and_rk4_steps_divide_the_horizon():
    s = encircle.paper_scenario("B", 0.0).replace(R=120.0)  # loses and regains links
    r = encircle.simulate(s, t_end=6.0, method="rk4", dt=0.02)
    assert r.events and max(e["time"] for e in r.events) <= 6.0
    with pytest.raises(ValidationError, match="<= t_end"):
        encircle.simulate(s, t_end=0.5, method="rk4", dt=1.0)
    with pytest.raises(ValidationError, match="a divisor of t_end"):
        encircle.simulate(s, t_end=1.005, method="rk4", dt=0.01)


def test_no_runtime_warning_from_successful_runs(tmp_path, capsys):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # any numpy RuntimeWarning fails the test
        for f, plots in (("paper-A.toml", []), ("circle-6uav.toml", ["--no-plots"])):
            code, _, err = run_cli(capsys, "run", EXAMPLES / f, "-o", tmp_path / f, "-q", "--set", "t_end=3.0",
                                   *plots)
            assert (code, err) == (0, "")
        s = encircle.paper_scenario("A", 0.2)
        for kw in (dict(rtol=0.5, atol=1e3), dict(method="rk4", dt=0.1)):
            encircle.simulate(s.replace(tau=5.0, k1=1e6, k2=1e6), t_end=2.0, **kw).metrics()
        bad = encircle.simulate(s, t_end=2.0, method=_Faulty(dt=0.01, at=3), t_sample=0.1)
        bad.metrics(), bad.observer_stats()


def test_cli_run_of_a_diverged_run_is_one_line(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(methods.METHODS, "rk4", _Faulty)
    f = tmp_path / "s.toml"
    f.write_text(B + "t_end = 2.0\n[integrator]\nmethod = \"rk4\"\ndt = 0.01\n")
    code, out, err = run_cli(capsys, "run", f, "-o", tmp_path / "o", "--no-plots")
    assert code == 2 and out == ""
    assert err == (f"{f}: the run diverged (a non-finite state at t = 1.2 s), so it has no metrics; "
                   f"{tmp_path / 'o' / 'result.nc'} is kept for inspection: lower the gains, or tighten "
                   "integrator.rtol and integrator.atol\n")
    m = json.loads((tmp_path / "o" / "metrics.json").read_text())  # strict JSON: null, not NaN
    assert m["integrator"]["diverged"] is True and set(m["metrics"].values()) == {None}
    code, _, err = run_cli(capsys, "animate", tmp_path / "o" / "result.nc")
    assert code == 2 and err == f"{tmp_path / 'o' / 'result.nc'}: the run diverged (non-finite states): nothing to animate\n"


# ---------------------------------------------------------------------------- sweep store
STORE = """
[sweep]
name = "store"
chunk_size = 2
[scenario]
t_end = 1.0
initial = [[18.2, 71.5, 8.0, 0.0], [-11.7, 97.7, 8.5, 0.8]]
integrator = {method = "rk4", dt = 0.05, t_sample = 0.1}
[grid]
"controller.tau" = [-0.1, 0.1]
[random]
count = 3
seed = 4
x = [-50.0, 50.0]
y = [-50.0, 50.0]
"""


def _sweep(tmp_path, text=STORE, name="store.toml"):
    f = tmp_path / name
    f.write_text(text)
    return load_sweep(f)


@pytest.fixture()
def stored(tmp_path):
    """A finished store and its table."""
    sw = _sweep(tmp_path)
    out = tmp_path / "store"
    table = run_sweep(sw, out, workers=1, progress=False)
    return sw, out, table


def _rerun(sw, out, capsys, **kw):
    seen = []
    table = run_sweep(sw, out, workers=1, progress=False, on_chunk=lambda d, n: seen.append(d), **kw)
    return table, seen, capsys.readouterr().err


def test_manifest_vouches_for_every_chunk(stored):
    sw, out, table = stored
    man = json.loads((out / "manifest.json").read_text())
    chunks = sorted(p.name for p in (out / "chunks").glob("chunk-*.parquet"))
    assert sorted(man["chunks"]) == chunks and len(chunks) == 3
    import hashlib

    for name, entry in man["chunks"].items():
        assert entry["sha256"] == hashlib.sha256((out / "chunks" / name).read_bytes()).hexdigest()
    assert table["diverged"].dtype == bool and not table["diverged"].any()


@pytest.mark.parametrize("damage", ["flip", "truncate", "append", "empty"])
def test_damaged_chunk_is_recomputed_with_a_warning(stored, capsys, damage):
    sw, out, table = stored
    f = sorted((out / "chunks").glob("chunk-*.parquet"))[1]
    b = bytearray(f.read_bytes())
    if damage == "flip":
        b[len(b) // 2] ^= 0x01
    elif damage == "truncate":
        b = b[: len(b) // 2]
    elif damage == "append":
        b += b"x"
    else:
        b = b""
    f.write_bytes(bytes(b))
    capsys.readouterr()
    again, seen, err = _rerun(sw, out, capsys)
    assert seen == [6]  # only the damaged chunk's 2 runs
    assert err == (f"encircle: warning: {f}: damaged (its checksum differs from manifest.json): "
                   f"recomputing the runs of {f.name}\n")
    assert_same_runs(again, table)
    _, seen, err = _rerun(sw, out, capsys)
    assert seen == [] and err == ""


def test_damaged_result_file_is_recomputed_with_a_warning(tmp_path, capsys):
    sw = load_sweep(_sweep(tmp_path).file, save_results=True)
    out = tmp_path / "store"
    table = run_sweep(sw, out, workers=1, progress=False)
    f = out / "results" / "run-0000003.nc"
    b = bytearray(f.read_bytes())
    b[len(b) // 2] ^= 0x40
    f.write_bytes(bytes(b))
    capsys.readouterr()
    again, seen, err = _rerun(sw, out, capsys)
    assert seen == [6]  # the chunk holding run 3 (runs 2 and 3) again
    assert err == (f"encircle: warning: {f}: damaged (its checksum differs from manifest.json): "
                   "recomputing the runs of chunk-0000002-0000003.parquet\n")
    assert_same_runs(again, table)
    r = encircle.Result.load(f)
    assert r.metrics()["final_error"] == table.loc[3, "final_error"]


def test_missing_manifest_never_adopts_chunks(stored, tmp_path, capsys):
    sw, out, table = stored
    (out / "manifest.json").unlink()
    other = _sweep(tmp_path, STORE.replace("seed = 4", "seed = 5"), "other.toml")
    for s in (other, sw):  # another definition, or even the same one: nothing vouches
        with pytest.raises(SweepError, match="but no manifest.json vouches for them"):
            run_sweep(s, out, workers=1, progress=False)
    fresh, seen, _ = _rerun(other, out, capsys, overwrite=True)
    assert seen == [2, 4, 6]
    ref = run_sweep(other, tmp_path / "ref", workers=1, progress=False)
    assert_same_runs(fresh, ref)
    assert not fresh["final_error"].equals(table["final_error"])


def test_foreign_chunk_and_foreign_manifest_are_refused(stored, tmp_path, capsys):
    sw, out, table = stored
    other = _sweep(tmp_path, STORE.replace("seed = 4", "seed = 5"), "other.toml")
    run_sweep(other, tmp_path / "b", workers=1, progress=False)
    src = sorted((tmp_path / "b" / "chunks").glob("chunk-*.parquet"))[0]
    shutil.copy(src, out / "chunks" / "chunk-0000000-0000000.parquet")
    with pytest.raises(SweepError) as e:
        run_sweep(sw, out, workers=1, progress=False)
    assert str(e.value).startswith(f"{out / 'chunks'}: 1 chunk files that manifest.json does not vouch for")
    (out / "chunks" / "chunk-0000000-0000000.parquet").unlink()
    (out / "manifest.json").write_text("{not json")
    with pytest.raises(SweepError, match=r"manifest.json: not a manifest written by encircle sweep"):
        run_sweep(sw, out, workers=1, progress=False)
    # a foreign directory with unrelated files is fine; its files stay
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("mine")
    run_sweep(sw, foreign, workers=1, progress=False)
    assert (foreign / "notes.txt").read_text() == "mine"


def test_crash_between_manifest_and_move_resumes(tmp_path, capsys, monkeypatch):
    sw = _sweep(tmp_path)
    out = tmp_path / "store"
    ref = run_sweep(sw, tmp_path / "ref", workers=1, progress=False)
    real = sweep_store.os.replace
    state = {"n": 0}

    def crashing_replace(src, dst):
        if "chunk-" in str(dst):
            state["n"] += 1
            if state["n"] == 2:
                raise KeyboardInterrupt  # killed after vouching for chunk 2, before moving it
        return real(src, dst)

    monkeypatch.setattr(sweep_store.os, "replace", crashing_replace)
    with pytest.raises(KeyboardInterrupt):
        run_sweep(sw, out, workers=1, progress=False)
    monkeypatch.setattr(sweep_store.os, "replace", real)
    man = json.loads((out / "manifest.json").read_text())
    assert len(man["chunks"]) == 2 and len(list((out / "chunks").glob("chunk-*.parquet"))) == 1
    table, seen, err = _rerun(sw, out, capsys)
    assert seen == [4, 6] and err == ""
    assert_same_runs(table, ref)


def test_killed_after_a_chunk_resumes(tmp_path, capsys):
    sw = _sweep(tmp_path)
    out = tmp_path / "store"

    def die(done, total):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_sweep(sw, out, workers=1, progress=False, on_chunk=die)
    table, seen, err = _rerun(sw, out, capsys)
    assert seen == [4, 6] and err == ""
    assert_same_runs(table, run_sweep(sw, tmp_path / "ref", workers=1, progress=False))


def test_unreadable_chunk_error_names_the_file(stored, monkeypatch):
    sw, out, _ = stored
    f = sorted((out / "chunks").glob("chunk-*.parquet"))[0]
    store = sweep_store.Store(out, sw)
    store.open(False)
    f.write_bytes(b"garbage")  # damaged after the check, before the summary
    with pytest.raises(SweepError) as e:
        store.summary()
    assert str(e.value).startswith(f"{f}: cannot be read (")


def test_sweep_table_counts_diverged_and_limited(tmp_path, capsys, monkeypatch):
    sw = _sweep(tmp_path)
    ref = run_sweep(sw, tmp_path / "ref", workers=1, progress=False)
    monkeypatch.setitem(methods.METHODS, "rk4", _FaultyEarly)  # the first run of every chunk diverges
    table = run_sweep(sw, tmp_path / "bad", workers=1, progress=False)
    div = table["diverged"].to_numpy()
    np.testing.assert_array_equal(div, [True, False] * 3)
    metrics = list(METRIC_DOCS)
    assert table.loc[div, metrics].isna().all().all()
    pd.testing.assert_frame_equal(table.loc[~div, metrics], ref.loc[~div, metrics])
    f = tmp_path / "store.toml"
    code, out, err = run_cli(capsys, "sweep", f, "-o", tmp_path / "cli", "-j", "1", "-q")
    assert code == 0 and out == ""
    assert err == ("encircle: warning: store: 3 runs diverged (their metrics are NaN), 0 are flagged "
                   "limited: see the 'diverged' and 'limited' columns\n")


# ---------------------------------------------------------------------------- definitions, examples
FORMATS = Path(__file__).resolve().parents[1] / "docs" / "formats"


def _doc_examples():
    """The complete files of the file-format pages: their TOML blocks that start with
    ``# Complete`` (the other blocks are fragments of a file)."""
    out = []
    for page in sorted(FORMATS.glob("*.md")):
        blocks = re.findall(r"```toml\n(.*?)```", page.read_text(encoding="utf-8"), flags=re.S)
        for k, block in enumerate(b for b in blocks if b.startswith("# Complete")):
            out.append(pytest.param(block, id=f"{page.stem}-{k}"))
    return out


DOC_EXAMPLES = _doc_examples()


def test_every_format_page_has_a_complete_example():
    pages = [p.id.rsplit("-", 1)[0] for p in DOC_EXAMPLES]
    assert sorted(pages) == ["robust", "scenario", "scenario", "sweep", "tune"]


@pytest.mark.parametrize("text", DOC_EXAMPLES)
def test_format_page_examples_validate_and_run(tmp_path, capsys, text):
    shutil.copy(EXAMPLES / "paper-A.toml", tmp_path / "paper-A.toml")  # their base
    f = tmp_path / "example.toml"
    f.write_text(text)
    code, out, err = run_cli(capsys, "validate", f)
    assert code == 0 and err == "" and out.startswith(f"{f}: ok (")
    if "[space]" in text or "[axes]" in text:  # tune and robustness: run by their own tests
        return
    if "[sweep]" in text:
        code, _, err = run_cli(capsys, "sweep", f, "-o", tmp_path / "o", "-q", "-j", "1",
                               "--set", "random.count=1", "--set", "scenario.t_end=0.5")
        assert (code, err) == (0, "")
        n = load_sweep(f, ["random.count=1"]).n_runs
        assert len(pd.read_parquet(tmp_path / "o" / "summary.parquet")) == n == 10
    else:
        faults = []  # a fault strikes within the run: the shortened one
        if "[[faults]]" in text:
            faults = ["--set", 'faults=[{uav = 4, t = 0.25, kind = "drop"}]']
        code, _, err = run_cli(capsys, "run", f, "-o", tmp_path / "o", "-q", "--no-plots", "--set",
                               "t_end=0.5", *faults)
        assert (code, err) == (0, "")
        assert np.isfinite(encircle.Result.load(tmp_path / "o" / "result.nc").positions).all()


@pytest.mark.parametrize("example", sorted(p.name for p in EXAMPLES.glob("*.toml")))
def test_examples_validate_and_run_briefly(tmp_path, capsys, example):
    f = EXAMPLES / example
    code, out, err = run_cli(capsys, "validate", f)
    assert code == 0 and err == ""
    if "[space]" in f.read_text():  # a tune file: validated above, run by tests/test_tune.py
        return
    if "[axes]" in f.read_text():  # a robustness study: run by tests/test_robustness.py
        return
    if "[sweep]" in f.read_text():
        # random faults strike within the run: their window shrinks with the horizon
        window = (["--set", "scenario.random_faults.t=[0.1, 0.4]"]
                  if "random_faults" in f.read_text() else [])
        code, _, err = run_cli(capsys, "sweep", f, "-o", tmp_path / "o", "-q", "-j", "1",
                               "--set", "random.count=1", "--set", "scenario.t_end=0.5",
                               *window)
    else:
        code, _, err = run_cli(capsys, "run", f, "-o", tmp_path / "o", "-q", "--no-plots", "--set", "t_end=0.5")
    assert (code, err) == (0, "")


def test_grid_over_target_kinds_as_the_docstring_says(tmp_path):
    shutil.copy(EXAMPLES / "paper-A.toml", tmp_path / "paper-A.toml")
    f = tmp_path / "kinds.toml"
    f.write_text('[sweep]\nbase = "paper-A.toml"\n[scenario]\nt_end = 0.5\n[grid]\n'
                 '"target" = [{kind = "paper"}, {kind = "circle", radius = 200.0}, {speed = 12.0}]\n')
    sw = load_sweep(f)
    kinds = [type(sw.run_spec(r).scenario.target).__name__ for r in range(3)]
    assert kinds == ["PaperManeuver", "Circle", "PaperManeuver"]
    assert sw.run_spec(2).scenario.target.reading == "cartesian"  # same kind: merged into the base
    assert sw.run_spec(2).scenario.target.speed == 12.0


def test_per_kind_atol_in_files(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text(B + "t_end = 1.0\n[integrator]\natol = [1e-6, 1e-5, 1e-4]\nrtol = 1e-6\n")
    spec = scenario_file.load_scenario(f)
    r = simulate_file(spec)
    assert r.integrator["atol"] == [1e-6, 1e-5, 1e-4] or r.integrator["atol"] == (1e-6, 1e-5, 1e-4)
    api = encircle.simulate(spec.scenario, t_end=1.0, rtol=1e-6, atol=(1e-6, 1e-5, 1e-4))
    np.testing.assert_array_equal(r.positions, api.positions)
    g = tmp_path / "g.toml"
    g.write_text("[sweep]\n[scenario]\n" + B + "t_end = 0.5\n[grid]\n"
                 '"integrator.atol" = [1e-6, [1e-6, 1e-5, 1e-4]]\n')
    assert load_sweep(g).n_runs == 2


# ---------------------------------------------------------------------------- validate, files
def test_validate_reports_every_error_of_a_file(tmp_path, capsys):
    f = tmp_path / "bad.toml"
    f.write_text("initial = [[0.0, 0.0, 8.0, 0.0]]\nt_end = -3\ntend = 1\n[graph]\nR = 0.0\n"
                 "[controller]\ntau = \"x\"\n[integrator]\nrtol = 2.0\n")
    code, out, err = run_cli(capsys, "validate", f)
    assert code == 2 and out == ""
    assert err.splitlines() == [
        f"{f}: unknown key tend: allowed here: comm, controller, faults, formation, frame, graph, "
        "initial, integrator, name, noise, observer, random_faults, safety, t_end, target, uav, wind",
        f"{f}: graph.R = 0.0 is out of range: must be a finite number > 0 and <= 1e+07",
        f"{f}: controller.tau = 'x' has the wrong type: must be a number",
        f"{f}: t_end = -3.0 is out of range: must be a finite number > 0",
        f"{f}: integrator.rtol = 2.0 is out of range: must be a finite number >= 1e-13 and < 1"]
    code, out, err = run_cli(capsys, "run", f)  # one line, pointing at validate
    assert code == 2 and err == (f"{f}: unknown key tend: allowed here: comm, controller, faults, formation, "
                                 "frame, graph, initial, integrator, name, noise, observer, random_faults, safety, t_end, target, "
                                 "uav, wind "
                                 f"(and 4 more: encircle validate {f} lists them all)\n")
    s = tmp_path / "sw.toml"
    s.write_text("[sweep]\nchunk_size = 0\n[scenario]\n" + B + "[scenario.graph]\nR = -1.0\n[grid]\n"
                 '"controller.tua" = [1]\n"graph.sigma" = []\n')
    code, out, err = run_cli(capsys, "validate", "-q", s, EXAMPLES / "paper-A.toml")
    assert code == 2 and out == ""
    assert err.splitlines() == [
        f"{s}: sweep.chunk_size = 0 is out of range: must be an integer >= 1",
        f"{s}: scenario.graph.R = -1.0 is out of range: must be a finite number > 0 and <= 1e+07",
        f'{s}: unknown key grid."controller.tua": a grid key is a scenario key path such as controller.tau, '
        "graph.R, uav.v_max, formation.delta, t_end, n",
        f'{s}: grid."graph.sigma" = [] has no values: a grid key needs at least one']


def _foreign_netcdf(path):
    import xarray as xr

    xr.Dataset({"temperature": ("time", np.arange(3.0))}).to_netcdf(path, engine="h5netcdf")


@pytest.mark.parametrize("kind", ["foreign", "garbage", "truncated", "empty", "bad attrs", "directory"])
def test_result_load_of_a_bad_file_is_one_line(tmp_path, capsys, kind):
    f = tmp_path / "r.nc"
    if kind == "foreign":
        _foreign_netcdf(f)
        why = "not a result file written by encircle run (no variable 'position')"
    elif kind in ("truncated", "bad attrs"):
        r = encircle.simulate(encircle.paper_scenario("A", 0.0), t_end=0.5)
        r.save(f)
        if kind == "truncated":
            f.write_bytes(f.read_bytes()[:2000])
            why = "not a result file written by encircle run (not NetCDF-4: "
        else:
            import xarray as xr

            ds = r.to_xarray()
            ds.attrs["integrator"] = "[1, 2]"
            f.unlink()
            ds.to_netcdf(f, engine="h5netcdf")
            why = "not a result file written by encircle run (ValueError)"
    elif kind == "directory":
        f.mkdir()
        why = "not a result file written by encircle run (not NetCDF-4: "
    else:
        f.write_bytes(b"" if kind == "empty" else b"\x89HDF\r\n garbage " * 10)
        why = "not a result file written by encircle run (not NetCDF-4: "
    with pytest.raises(FileFormatError) as e:
        encircle.Result.load(f)
    assert str(e.value).startswith(f"{f}: {why}") and "\n" not in str(e.value)
    if kind != "directory":
        code, out, err = run_cli(capsys, "animate", f, "-o", tmp_path / "a.gif")
        assert code == 2 and out == "" and err == str(e.value) + "\n"


@pytest.mark.parametrize("opt,value", [("--fps", "0"), ("--frames", "-3"), ("--dpi", "0")])
def test_animate_bad_options_are_one_line(tmp_path, capsys, opt, value):
    f = tmp_path / "r.nc"
    encircle.simulate(encircle.paper_scenario("A", 0.0), t_end=0.5).save(f)
    code, out, err = run_cli(capsys, "animate", f, opt, value)
    assert (code, out) == (2, "") and err.count("\n") == 1
    assert err.startswith(f"encircle animate: {opt[2:]} = {value} is out of range: must be")


def test_short_flags(tmp_path, capsys):
    code, out, err = run_cli(capsys, "run", EXAMPLES / "paper-A.toml", "-o", tmp_path / "r", "-q",
                             "--no-plots", "--set", "t_end=0.5")
    assert (code, out, err) == (0, "", "") and (tmp_path / "r" / "result.nc").exists()
    code, out, err = run_cli(capsys, "sweep", EXAMPLES / "tau-sweep.toml", "-o", tmp_path / "s", "-q",
                             "-j", "1", "--set", "random.count=1", "--set", "scenario.t_end=0.5")
    assert (code, out, err) == (0, "", "") and (tmp_path / "s" / "summary.csv").exists()
    code, out, err = run_cli(capsys, "validate", "-q", EXAMPLES / "paper-A.toml")
    assert (code, out, err) == (0, "", "")
    for cmd in ("run", "sweep", "reproduce", "animate"):
        code, out, _ = run_cli(capsys, cmd, "--help")
        assert "-o" in out and "-q" in out
    code, out, _ = run_cli(capsys, "sweep", "--help")
    assert "-j N, --jobs N, --workers N" in out
    code, out, _ = run_cli(capsys, "reproduce", "--help")
    assert "-j N, --jobs N" in out
