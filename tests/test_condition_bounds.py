"""Every size the real conditions imply is bounded before anything is allocated, every fault
strikes within the run, and the integrator's grid is checked wherever a run starts (issue
28, item 2).

Each case of :data:`CASES` is one bound: the smallest change to a small scenario that is
beyond it, written as ``KEY = VALUE`` lines that are at once a scenario file's (dotted)
keys, ``--set`` overrides on the command line, and (:func:`_api`) the same scenario built in
Python. Each is refused the same way by ``encircle.load_scenario``, ``encircle validate``
and ``encircle run`` (one stderr line, exit 2, nothing allocated or compiled) and by
``encircle.simulate``: a :class:`~encircle.errors.ValidationError` naming the key as the
file spells it, the size it implies and what to change. The values just inside each bound
are accepted and run.
"""

from __future__ import annotations

import tomllib

import numpy as np
import pytest

import encircle
from encircle.cli import main
from encircle.errors import ValidationError
from encircle.io.checking import ConfigError
from encircle.model import comm as comm_module
from encircle.model import limits as L
from encircle.model.comm import Comm
from encircle.model.faults import Fault, Faults
from encircle.model.formation import Formation
from encircle.model.integrator import make_method
from encircle.model.parameters import params_of
from encircle.model.sensing import MeasurementNoise
from encircle.model.wind import Wind
from encircle.run import simulation

#: paper set A (as :func:`encircle.paper_scenario` builds it), every key dotted so that the
#: lines of a case can follow it in the same file
B = ('name = "bounds"\n'
     "initial = [[18.2249, 71.4778, 8.0, 0.0], [-11.6509, 97.6854, 8.5, 0.7854], "
     "[-1.4301, 133.4849, 9.0, 1.5708], [3.8123, 103.1, 9.5, 2.3562]]\n"
     'formation.delta = 100.0\ntarget.kind = "paper"\ncontroller.tau = -0.1\n'
     "integrator.t_sample = 0.5\n")
RK4 = ['integrator.method = "rk4"', "integrator.dt = 0.01"]
RING = "at most 1e+06 messages in flight per run (UAVs x ((comm.jitter + comm.latency) / comm.period + 2))"
TIME = "a finite number >= 0 and <= 100000"

#: (what, the KEY = VALUE lines, the key named, what the message says after "must be ")
CASES = [
    ("comm ring from jitter", ["t_end = 1000.0", "comm.period = 0.001", "comm.jitter = 300.0"],
     "comm.jitter", f"{RING} (it gives 1.2e+06: raise comm.period or lower comm.jitter)"),
    ("comm ring from latency", ["t_end = 1000.0", "comm.period = 0.001", "comm.latency = 300.0"],
     "comm.latency", f"{RING} (it gives 1.2e+06: raise comm.period or lower comm.latency)"),
    ("comm ring holding every broadcast", ["t_end = 300.0", "comm.period = 0.001",
                                           "comm.jitter = 1000.0"],
     "comm.jitter", f"{RING} (it gives 1.2e+06: raise comm.period or lower comm.jitter, or "
                    "shorten t_end)"),
    ("comm broadcasts", ["t_end = 1000.0", "comm.period = 1e-5"], "comm.period",
     "at most 1e+07 broadcasts (t_end / comm.period) (it gives 1e+08: raise comm.period or "
     "shorten t_end)"),
    ("jitter magnitude (issue 28)", ["comm.period = 0.1", "comm.jitter = 1e8"], "comm.jitter",
     TIME),
    ("latency magnitude (issue 28)", ["comm.period = 0.1", "comm.latency = 1e300"],
     "comm.latency", TIME),
    ("period magnitude", ["comm.period = 1e300"], "comm.period", TIME),
    ("a fault past the horizon (issue 28)", ["t_end = 40.0", "faults = [{uav = 2, t = 1000.0}]"],
     "faults[0].t", "<= t_end = 40 s (a fault strikes within the run: give an earlier time or "
                    "a longer t_end)"),
    ("the file's index of a late fault", ["t_end = 40.0",
                                          "faults = [{uav = 2, t = 40.5}, {uav = 1, t = 1.0}]"],
     "faults[0].t", "<= t_end = 40 s"),
    ("the second fault past the horizon", ["t_end = 40.0",
                                           "faults = [{uav = 2, t = 1.0}, {uav = 1, t = 41.0}]"],
     "faults[1].t", "<= t_end = 40 s"),
    ("gust table", ["t_end = 50.0", "wind.gust_std = 1.0", "wind.gust_period = 1e-5"],
     "wind.gust_period", "at most 5e+06 gust samples (t_end / wind.gust_period) (it gives "
                         "5e+06: raise wind.gust_period or shorten t_end)"),
    ("gust period magnitude", ["wind.gust_std = 1.0", "wind.gust_period = 1e300"],
     "wind.gust_period", "a finite number > 0 and <= 100000"),
    ("gust correlation time magnitude", ["wind.gust_std = 1.0", "wind.gust_tau = 1e300"],
     "wind.gust_tau", "a finite number > 0 and <= 100000"),
    ("noise table", ['observer = "fractional"', "t_end = 10.0", "noise.position_std = 0.1",
                     "noise.period = 1e-6"],
     "noise.period", "at most 5e+06 noise samples (t_end / noise.period x UAVs) (it gives "
                     "4e+07: raise noise.period or shorten t_end)"),
    ("noise period magnitude", ['observer = "fractional"', "noise.position_std = 0.1",
                                "noise.period = 1e300"],
     "noise.period", "a finite number > 0 and <= 100000"),
    ("rk4: broadcasts off the step grid", RK4 + ["comm.period = 0.015"], "comm.period",
     "a multiple of integrator.dt = 0.01 (rk4 steps must meet the broadcast and read instants)"),
    ("rk4: reads off the step grid", RK4 + ["comm.period = 0.1", "comm.latency = 0.005"],
     "comm.latency", "a multiple of integrator.dt = 0.01"),
    ("rk4: control samples off the step grid", RK4 + ["controller.sample_period = 0.015"],
     "integrator.dt", "a divisor of controller.sample_period = 0.015"),
]
IDS = [c[0] for c in CASES]


def run_cli(capsys, *argv):
    code = main([str(a) for a in argv])
    cap = capsys.readouterr()
    return code, cap.out, cap.err


def _line(key: str, lines: list[str]) -> str:
    """``key = value`` as an error message shows the value (the line's value, parsed)."""
    value = _parsed(lines)
    for part in key.replace("]", "").replace("[", ".").split("."):
        value = value[int(part)] if isinstance(value, list) else value[part]
    return f"{key} = {value!r} is out of range: must be "


def _parsed(lines: list[str]) -> dict:
    return tomllib.loads("\n".join(lines))


def _api(lines: list[str]):
    """The case built in Python: (scenario, the keyword arguments of encircle.simulate)."""
    data = _parsed(lines)
    kw = {"t_end": data.pop("t_end", 150.0), "t_sample": 0.5}
    integ = data.pop("integrator", {})
    if integ:
        kw.update(method=integ["method"], dt=integ["dt"])
    changes = {}
    if "faults" in data:
        changes["faults"] = Faults(faults=data.pop("faults"))
    if "observer" in data:
        changes["observer"] = data.pop("observer")
    for sec, values in data.items():
        changes.update({f"{sec}.{k}": v for k, v in values.items()})
    return encircle.paper_scenario("A", -0.1), changes, kw


# ------------------------------------------------------------------- every bound, every way
@pytest.mark.parametrize("what, lines, key, allowed", CASES, ids=IDS)
def test_refused_by_the_file_reader(tmp_path, what, lines, key, allowed):
    f = tmp_path / "s.toml"
    f.write_text(B + "\n".join(lines) + "\n")
    with pytest.raises(ConfigError) as e:
        encircle.load_scenario(f)
    assert isinstance(e.value, ValueError) and e.value.key == key
    assert len(e.value.errors) == 1, e.value.errors
    assert str(e.value).startswith(f"{f}: {_line(key, lines)}{allowed}"), str(e.value)


@pytest.mark.parametrize("what, lines, key, allowed", CASES, ids=IDS)
def test_refused_by_validate_and_run_in_one_line(tmp_path, capsys, what, lines, key, allowed):
    f = tmp_path / "s.toml"
    f.write_text(B + "\n".join(lines) + "\n")
    want = f"{f}: {_line(key, lines)}{allowed}"
    for argv in (("validate", f), ("run", f, "--out", tmp_path / "o", "-q", "--no-plots")):
        code, out, err = run_cli(capsys, *argv)
        assert (code, out) == (2, ""), argv
        assert len(err.splitlines()) == 1 and err.startswith(want), (argv, err)
    assert not (tmp_path / "o").exists()  # refused before anything ran


@pytest.mark.parametrize("what, lines, key, allowed", CASES, ids=IDS)
def test_refused_from_set_overrides(tmp_path, capsys, what, lines, key, allowed):
    f = tmp_path / "base.toml"
    f.write_text(B)
    sets = [a for line in lines for a in ("--set", line.replace(" = ", "=", 1))]
    want = f"{f}: {_line(key, lines)}{allowed}"
    for argv in (("validate", f), ("run", f, "--out", tmp_path / "o", "-q", "--no-plots")):
        code, out, err = run_cli(capsys, *argv, *sets)
        assert (code, out) == (2, ""), argv
        assert len(err.splitlines()) == 1 and err.startswith(want), (argv, err)


@pytest.mark.parametrize("what, lines, key, allowed", CASES, ids=IDS)
def test_refused_by_simulate(what, lines, key, allowed):
    s, changes, kw = _api(lines)
    with pytest.raises(ValidationError) as e:  # by a declaration (replace) or by check_run
        encircle.simulate(s.replace(**changes), **kw)
    assert e.value.field == key, str(e.value)
    assert str(e.value).startswith(_line(key, lines) + allowed), str(e.value)


def test_every_condition_size_has_a_case():
    # the table above covers each array the real conditions size from their inputs
    keys = {c[2] for c in CASES}
    assert {"comm.jitter", "comm.latency", "comm.period", "faults[0].t", "wind.gust_period",
            "wind.gust_tau", "noise.period", "integrator.dt"} <= keys


def test_the_times_of_the_conditions_are_declared_within_the_longest_horizon():
    for cls, names in ((Comm, ("period", "latency", "jitter")), (Wind, ("gust_tau", "gust_period")),
                       (MeasurementNoise, ("period",))):
        decl = dict(params_of(cls))
        for name in names:
            assert decl[name].le == L.MAX_T_END, (cls.__name__, name)


def test_a_sweep_is_checked_run_by_run(tmp_path, capsys):
    f = tmp_path / "base.toml"
    f.write_text(B + "comm.period = 0.001\nt_end = 1000.0\n")
    sw = tmp_path / "sweep.toml"
    sw.write_text('[sweep]\nbase = "base.toml"\n[grid]\n"comm.jitter" = [1.0, 300.0]\n')
    code, out, err = run_cli(capsys, "validate", sw)
    assert (code, out) == (2, "") and len(err.splitlines()) == 1
    assert f'grid."comm.jitter"[1] = 300.0' in err and "comm.jitter = 300.0 is out of range: " \
        f"must be {RING}" in err, err
    # a fault the grid's horizon leaves behind
    f.write_text(B + "faults = [{uav = 1, t = 30.0}]\n")
    sw.write_text('[sweep]\nbase = "base.toml"\n[grid]\nt_end = [50.0, 20.0]\n')
    code, out, err = run_cli(capsys, "validate", sw)
    assert (code, out) == (2, "") and len(err.splitlines()) == 1
    assert "grid.t_end[1] = 20.0" in err and "faults[0].t = 30.0 is out of range: must be <= " \
        "t_end = 20 s" in err, err


# ----------------------------------------------------------------- just inside: accepted, run
def _finite(r) -> bool:
    return bool(np.isfinite(r.positions).all()) and not r.integrator["diverged"]


def _swarm(n: int) -> encircle.Scenario:
    rng = np.random.default_rng(1)
    init = np.column_stack([rng.uniform(-100, 100, n), rng.uniform(0, 150, n),
                            rng.uniform(5, 10, n), rng.uniform(-3, 3, n)])
    return encircle.paper_scenario("A", -0.1).replace(initial=init, formation=Formation.regular(n))


def test_a_ring_just_under_its_bound_runs():
    # the largest swarm the comm model takes, its ring one slot under the bound (a latency:
    # with jitter each read searches its inbox, far slower at this size)
    n, p, t_end = L.DENSE_MAX_N, 0.01, 178.6
    s = _swarm(n).replace(**{"comm.period": p, "comm.latency": 178.55})
    assert L.MAX_RING_MESSAGES - n < s.comm.ring_slots(t_end) * n <= L.MAX_RING_MESSAGES
    with pytest.raises(ValidationError, match=r"comm.latency = 178.56 .*messages in flight"):
        encircle.simulate(s.replace(**{"comm.latency": 178.56}), t_end=t_end, method="rk4", dt=p)
    r = encircle.simulate(s, t_end=t_end, method="rk4", dt=p, t_sample=t_end / 10)
    assert _finite(r)
    # and a jitter's ring just under the bound is accepted (checked, not run: see above)
    sj = encircle.paper_scenario("A", -0.1).replace(**{"comm.period": 0.001, "comm.jitter": 249.997})
    assert sj.comm.ring_slots(1000.0) * 4 <= L.MAX_RING_MESSAGES
    L.check_run(sj, 1000.0, make_method("adaptive"), None)


def test_times_at_their_declared_bound_run():
    s = encircle.paper_scenario("A", -0.1)
    runs = [s.replace(**{"comm.period": 0.1, "comm.latency": L.MAX_T_END,
                         "comm.jitter": L.MAX_T_END}),
            s.replace(**{"wind.gust_std": 1.0, "wind.gust_tau": L.MAX_T_END,
                         "wind.gust_period": L.MAX_T_END}),
            s.replace(observer="fractional", **{"noise.position_std": 0.1,
                                                "noise.period": L.MAX_T_END})]
    for r in encircle.simulate_many(runs, t_end=1.0, t_sample=0.1):
        assert _finite(r)


def test_a_gust_table_just_under_its_bound_runs():
    t_end = 5.0
    gp = t_end / (L.MAX_TABLE_ROWS - 3)
    s = encircle.paper_scenario("A", -0.1).replace(**{"wind.gust_std": 0.1, "wind.gust_period": gp})
    assert s.wind.table(t_end).shape[0] <= L.MAX_TABLE_ROWS
    with pytest.raises(ValidationError, match="wind.gust_period .* gust samples"):
        encircle.simulate(s.replace(**{"wind.gust_period": t_end / (L.MAX_TABLE_ROWS - 1)}),
                          t_end=t_end)
    assert _finite(encircle.simulate(s, t_end=t_end, method="rk4", dt=0.01, t_sample=0.5))


def test_a_noise_table_just_under_its_bound_runs():
    t_end, n = 5.0, 4
    p = t_end / (L.MAX_TABLE_ROWS / n - 3)
    s = encircle.paper_scenario("A", -0.1).replace(observer="fractional",
                                                   **{"noise.position_std": 0.1, "noise.period": p})
    assert (t_end / p + 2) * n <= L.MAX_TABLE_ROWS
    with pytest.raises(ValidationError, match="noise.period .* noise samples"):
        encircle.simulate(s.replace(**{"noise.period": p * (1 - 1e-5)}), t_end=t_end)
    assert _finite(encircle.simulate(s, t_end=t_end, method="rk4", dt=0.01, t_sample=0.5))


@pytest.mark.parametrize("method", ["adaptive", "rk4"])
def test_a_fault_at_the_horizon_strikes_and_is_listed(method):
    t_end = 4.0
    s = encircle.paper_scenario("A", -0.1).replace(
        faults=Faults(faults=(Fault(uav=2, t=t_end, kind="drop"), Fault(uav=3, t=1.0))))
    r = encircle.simulate(s, t_end=t_end, method=method, t_sample=0.5)
    faults = [e for e in r.events if e["event"] == "fault"]
    assert [(e["uav"], e["time"]) for e in faults] == [(3, 1.0), (2, t_end)]
    assert all(e["time"] <= t_end for e in r.events)
    assert np.isnan(r.formation_error[-1, 1]) and np.isfinite(r.formation_error[:-1, 1]).all()
    late = s.replace(faults=Faults(faults=(Fault(uav=2, t=float(np.nextafter(t_end, 5.0))),)))
    with pytest.raises(ValidationError, match=r"faults\[0\]\.t = 4\.000000000000001 is out of "
                                              r"range: must be <= t_end = 4 s"):
        encircle.simulate(late, t_end=t_end, method=method)


def test_broadcasts_on_the_step_grid_run():
    s = encircle.paper_scenario("A", -0.1).replace(**{"comm.period": 0.02, "comm.latency": 0.03,
                                                      "controller.sample_period": 0.05})
    assert _finite(encircle.simulate(s, t_end=2.0, method="rk4", dt=0.01))


# --------------------------------------------------------------- how the tables are allocated
def test_a_ring_longer_than_the_run_is_cut_to_its_broadcasts(monkeypatch):
    # the ring never holds more than every broadcast of the run: no slot is reused, so the
    # run is that of the longer ring, bit for bit
    s = encircle.paper_scenario("A", -0.1).replace(**{"comm.period": 0.1, "comm.jitter": 3.0,
                                                      "comm.loss": 0.3, "comm.seed": 4})
    assert s.comm.ring_slots(2.0) == 22 < s.comm.ring_slots() == 32
    cut = encircle.simulate(s, t_end=2.0)
    monkeypatch.setattr(comm_module, "ring_size", lambda c, t_end=None: int(c.ring_slots()))
    full = encircle.simulate(s, t_end=2.0)
    assert np.array_equal(cut.positions, full.positions)
    assert np.array_equal(cut.inputs, full.inputs)


def test_a_batch_beyond_the_table_budget_runs_in_parts(monkeypatch):
    # one gust table per seed: a budget of two tables splits three runs in two parts, and
    # the parts give the batch's results, bit for bit
    s = encircle.paper_scenario("A", -0.1)
    runs = [s.replace(**{"wind.gust_std": 1.0, "wind.seed": k}) for k in range(3)]
    whole = encircle.simulate_many(runs, t_end=2.0)
    assert simulation._table_parts(runs, 4, 2.0, 0.01) == [[0, 1, 2]]
    tables = simulation._Tables(4, 2.0, 0.01)
    tables.add(runs[0])
    monkeypatch.setattr(simulation, "MAX_TABLE_BYTES", tables.bytes_with(runs[1]))
    assert simulation._table_parts(runs, 4, 2.0, 0.01) == [[0, 1], [2]]
    parts = encircle.simulate_many(runs, t_end=2.0)
    for a, b in zip(whole, parts):
        assert np.array_equal(a.positions, b.positions) and a.events == b.events


def test_one_runs_outputs_are_bounded_where_validate_sees_them(tmp_path, capsys):
    # 9 UAVs at 1e6 output times need 576 MB of outputs: refused by validate as by run
    f = tmp_path / "s.toml"
    f.write_text("t_end = 100.0\n[initial]\nn = 9\n[integrator]\nt_sample = 1.0001e-4\n")
    want = (f"{f}: integrator.t_sample = '999902 output times x 9 UAVs' is out of range: must be "
            "at most 512 MiB of outputs per run (it needs 549.3 MiB: raise t_sample or shorten "
            "t_end)\n")
    for argv in (("validate", f), ("run", f, "--out", tmp_path / "o", "-q", "--no-plots")):
        assert run_cli(capsys, *argv) == (2, "", want), argv


def test_a_batch_beyond_the_output_budget_runs_in_parts(monkeypatch):
    s = encircle.paper_scenario("A", -0.1)
    runs = [s.replace(**{"controller.k1": k}) for k in (1.0, 1.5, 2.0)]
    whole = encircle.simulate_many(runs, t_end=2.0)
    T = whole[0].t.shape[0]
    monkeypatch.setattr(simulation, "MAX_OUTPUT_BYTES", 2 * T * 4 * 8 * 8)
    assert simulation._table_parts(runs, 4, 2.0, 0.01, T) == [[0, 1], [2]]
    for a, b in zip(whole, encircle.simulate_many(runs, t_end=2.0)):
        assert np.array_equal(a.positions, b.positions) and np.array_equal(a.lambda2, b.lambda2)
