"""Fuzzing the command line (issue 12): hypothesis writes random scenario and sweep files,
valid and invalid, extreme magnitudes and wrong types included, and for each one

* ``encircle validate FILE`` exits 0 (one ``ok`` line), or 2 with one or more lines on
  stderr, every one an error line naming the file;
* ``encircle run FILE`` (``sweep FILE``) with a short horizon exits 0 with finite output
  (stderr: warnings only), or 2 with exactly one stderr line;
* never an internal error (exit 1) or a traceback, and never a hang (a 60 s alarm per
  example guards against one; it is not a speed assertion).

The CLI runs in-process (``encircle.cli.main``). The examples are derandomized so the suite
is stable; ``ENCIRCLE_FUZZ=N`` runs N random (not derandomized) examples per test instead.
"""

import contextlib
import io
import json
import math
import os
import signal
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import encircle
from encircle.cli import main

_N = int(os.environ.get("ENCIRCLE_FUZZ", "0"))
FUZZ = settings(max_examples=_N or 50, derandomize=not _N, deadline=None, database=None,
                suppress_health_check=list(HealthCheck))
FUZZ_SWEEP = settings(FUZZ, max_examples=_N or 25)


# ---------------------------------------------------------------------------- TOML text
from encircle.io.tomlio import key as toml_key  # noqa: E402  (the project's TOML writer)
from encircle.io.tomlio import value as toml_value  # noqa: E402


def toml_doc(d: dict) -> str:
    return "".join(f"{toml_key(k)} = {toml_value(v)}\n" for k, v in d.items())


# ---------------------------------------------------------------------------- strategies
EXTREME = [0.0, -0.0, -1.0, 1e308, -1e308, 1e-308, 5e-324, math.inf, -math.inf, math.nan,
           1e300, -1e300, 1e7, 1e-9, 1e15, 2.0**63]
WRONG = ["x", "1e-6", True, [], [1.0], {}, {"a": 1}]


def weighted(common, rare, percent_rare=5):
    """``rare`` in about ``percent_rare`` % of the draws, else ``common``."""
    # the simplest draw (0, where hypothesis starts and shrinks to) is the common case
    return st.integers(0, 99).flatmap(lambda k: rare if k >= 100 - percent_rare else common)


def number(lo, hi):
    """Mostly a value in [lo, hi]; sometimes an extreme magnitude, an int, a wrong type."""
    return weighted(st.floats(lo, hi), st.one_of(st.sampled_from(EXTREME), st.integers(-3, 10**30),
                                                 st.sampled_from(WRONG)))


def rarely_with(dicts, key, values, percent_rare=5):
    """Tables from ``dicts``, rarely with ``key`` added (a key that is usually wrong)."""
    return weighted(dicts, st.tuples(dicts, values).map(lambda t: dict(t[0], **{key: t[1]})),
                    percent_rare)


def integer(lo, hi):
    return weighted(st.integers(lo, hi), st.sampled_from([0, -1, 10**9, 10**30, 1.5, "3", True]))


def pair(lo, hi):
    return weighted(st.lists(number(lo, hi), min_size=2, max_size=2).map(sorted_if_numbers),
                    st.one_of(st.lists(st.floats(lo, hi), min_size=0, max_size=3), st.sampled_from(WRONG)))


def sorted_if_numbers(v):
    """``[lo, hi]`` ranges usually in order (reversed ones are drawn too, as rare cases)."""
    try:
        return sorted(v) if all(isinstance(x, (int, float)) and x == x for x in v) else v
    except TypeError:
        return v


def table(**fields):
    """A table with a random subset of ``fields`` (each a strategy)."""
    return st.fixed_dictionaries({}, optional=fields)


rows = weighted(st.lists(weighted(
    st.tuples(st.floats(-200, 200), st.floats(-200, 200), st.floats(5.0, 25.0), st.floats(-4, 4)).map(list),
    st.lists(number(-200, 200), min_size=3, max_size=5)), min_size=1, max_size=4), st.just([]), 3)
random_initial = st.fixed_dictionaries({"n": integer(1, 4)}, optional=dict(
    seed=integer(0, 10), sample=integer(0, 5),
    relative_to=weighted(st.sampled_from(["target", "origin"]), st.just("moon")),
    x=pair(-150, 150), y=pair(-150, 150), v=pair(5.0, 25.0), phi=pair(-3, 3)))


def kind(name, **fields):
    return st.fixed_dictionaries({"kind": st.just(name)}, optional=fields)


targets = weighted(st.one_of(
    table(reading=st.sampled_from(["cartesian", "unicycle"]), speed=number(0, 20),
          heading=number(-3, 3), amplitude=number(-1, 1), period=number(1, 100)),
    kind("circle", center=pair(-100, 100), radius=number(10, 500), speed=number(-20, 20),
         phase=number(-3, 3)),
    kind("constant_velocity", velocity=pair(-20, 20), start=pair(-100, 100)),
    st.fixed_dictionaries({"kind": st.just("waypoints"),
                           "points": weighted(st.lists(pair(-300, 300), min_size=2, max_size=4),
                                              st.lists(pair(-300, 300), max_size=1))},
                          optional={"speed": number(1, 20)})),
    st.sampled_from([{"kind": "teleport"}, "paper", {"kind": "circle", "reading": "unicycle"},
                     {"reading": "polar"}]))
observers = weighted(st.one_of(
    st.sampled_from(["linear", "fractional", "none"]),
    st.fixed_dictionaries({"kind": st.sampled_from(["linear", "fractional"])},
                          optional={"l1": number(0.1, 5), "l2": number(0.1, 5)}),
    rarely_with(st.fixed_dictionaries({"tau_o": number(-0.45, 0.0)}), "initial_speed",
                st.lists(number(5, 25), max_size=3))),
    st.sampled_from(["kalman", {}, {"kind": "linear", "tau_o": 0.0}]))
integrators = weighted(st.one_of(
    table(method=st.just("adaptive"), rtol=number(1e-8, 1e-3),
          atol=weighted(number(1e-8, 1e-3), st.lists(number(1e-8, 1e-3), min_size=2, max_size=4), 30),
          t_sample=number(0.01, 0.2)),
    st.fixed_dictionaries({"method": st.just("rk4")}, optional=dict(
        dt=weighted(st.sampled_from([0.01, 0.025, 0.05]), number(0.001, 0.05), 20),
        t_sample=weighted(number(0.01, 0.2), st.lists(st.floats(0, 0.3), max_size=4), 20)))),
    table(method=st.sampled_from(["euler", "adaptive"]), dt=number(0.001, 0.1), rtol=number(1e-8, 1e-3)),
    10)
scenarios = st.fixed_dictionaries({
    "initial": weighted(st.one_of(rows, random_initial), st.sampled_from(WRONG), 4)}, optional={
    "name": weighted(st.text(st.characters(codec="utf-8"), max_size=8), st.integers()),
    "t_end": number(0.05, 0.5),
    "formation": table(delta=number(10, 300)),
    "target": targets,
    "graph": weighted(table(R=number(20, 1000), sigma=number(0, 20)), st.just({"range": 1.0})),
    "controller": table(tau=number(-0.49, 0.5), k1=number(0.1, 5), k2=number(0.1, 5),
                        neighbour_accel=weighted(st.sampled_from(["exact", "previous", "target"]),
                                                 st.just("psychic")),
                        sample_period=number(0.01, 0.1)),
    "uav": table(v_min=number(1, 5), v_max=number(25, 40), max_accel=number(0.1, 100),
                 max_turn_rate=number(0.1, 10)),
    "observer": observers,
    "noise": table(position_std=number(0, 2), heading_std=number(0, 0.1), period=number(0.005, 0.1),
                   seed=integer(0, 100)),
    "integrator": integrators,
})
scenarios = weighted(scenarios, st.one_of(  # rare: no initial states, an unknown key, angles
    scenarios.map(lambda d: {k: v for k, v in d.items() if k != "initial"}),
    scenarios.map(lambda d: dict(d, tend=1.0)),
    st.tuples(scenarios, st.lists(number(-3, 3), max_size=4)).map(
        lambda da: dict(da[0], formation={"angles": da[1]}))))


# ---------------------------------------------------------------------------- checks
@contextlib.contextmanager
def hang_guard(seconds=60):
    def fire(*_):
        raise TimeoutError(f"no answer within {seconds} s")

    old = signal.signal(signal.SIGALRM, fire)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


def cli(*argv):
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err), hang_guard():
        code = main([str(a) for a in argv])
    return code, out.getvalue(), err.getvalue()


def check_validate(f):
    code, out, err = cli("validate", f)
    assert code in (0, 2), err
    if code == 0:
        assert err == "" and out.startswith(f"{f}: ok (") and out.count("\n") == 1
    else:
        lines = err.splitlines()
        assert out == "" and lines and all(line.startswith(f"{f}: ") for line in lines), err
        assert "Traceback" not in err and "internal error" not in err
    return code


def check_failure_or_warnings(code, out, err):
    assert code in (0, 2), err
    assert "Traceback" not in err and "internal error" not in err, err
    if code == 2:
        assert out == "" and err.count("\n") == 1 and err.endswith("\n"), err
    else:
        assert all(line.startswith("encircle: warning: ") for line in err.splitlines()), err


def strict_json(text):
    def no_nan(c):
        raise AssertionError(f"{c} in JSON output")

    return json.loads(text, parse_constant=no_nan)


COUNTS = {"scenario": [0, 0, 0], "sweep": [0, 0, 0]}  # examples, valid, simulated
FAILED_AFTER_VALID: list[str] = []  # sweeps that validated but did not run (should be none)


@FUZZ
@given(data=scenarios, t_run=st.sampled_from([0.1, 0.3]))
def test_fuzz_scenario_files(tmp_path_factory, data, t_run):
    d = tmp_path_factory.mktemp("fz")
    f = d / "s.toml"
    f.write_text(toml_doc(data))
    COUNTS["scenario"][0] += 1
    valid = check_validate(f) == 0
    COUNTS["scenario"][1] += valid
    code, out, err = cli("run", f, "-o", d / "o", "-q", "--no-plots", "--set", f"t_end={t_run}")
    check_failure_or_warnings(code, out, err)
    if code == 0:
        COUNTS["scenario"][2] += 1
        r = encircle.Result.load(d / "o" / "result.nc")
        assert np.isfinite(r.positions).all() and np.isfinite(r.inputs).all()
        assert np.isfinite(r.lambda2).all() and r.integrator["diverged"] is False
        m = strict_json((d / "o" / "metrics.json").read_text())
        assert m["metrics"]["final_error"] is not None


GRID_KEYS = ["controller.tau", "controller.k1", "graph.R", "graph.sigma", "uav.v_max",
             "formation.delta", "t_end", "n", "initial.n", "integrator.rtol", "integrator.atol",
             "target", "observer"]
BAD_GRID_KEYS = ["controller.tua", "foo", "graph.R.x", "initial.sample"]
#: values that make sense for each grid key (the fuzz mixes in nonsense at a low rate)
GRID_VALID = {
    "controller.tau": st.floats(-0.4, 0.4), "controller.k1": st.floats(0.1, 5.0),
    "graph.R": st.floats(50.0, 500.0), "graph.sigma": st.floats(0.0, 20.0),
    "uav.v_max": st.floats(25.0, 40.0), "formation.delta": st.floats(10.0, 300.0),
    "t_end": st.floats(0.05, 0.3), "n": st.integers(1, 4), "initial.n": st.integers(1, 4),
    "integrator.rtol": st.floats(1e-8, 1e-3),
    "integrator.atol": st.one_of(st.floats(1e-8, 1e-3), st.just([1e-6, 1e-6, 1e-3])),
    "target": st.sampled_from([{"kind": "circle", "radius": 200.0}, {"kind": "paper"}, {"speed": 12.0},
                               {"kind": "constant_velocity", "velocity": [5.0, 1.0]}]),
    "observer": st.sampled_from(["linear", "fractional", "none", {"kind": "linear", "l1": 2.0}]),
}
GRID_NONSENSE = st.one_of(
    st.lists(number(0.05, 300), min_size=1, max_size=3),
    st.sampled_from([0.1, "x", [], {"linspace": [1.0, 2.0, 10**9]}, {"linspace": [1.0, 2.0, 0]},
                     {"linspace": [1.0, 2.0, 2.5]}, {"linspace": [math.inf, 2.0, 2]}, [{"kind": "teleport"}],
                     [1e308], ["fast"], [True]]))


def grid_values(key):
    valid = GRID_VALID.get(key)
    if valid is None:
        return GRID_NONSENSE
    good = st.lists(valid, min_size=1, max_size=3)
    if key in ("controller.tau", "controller.k1", "graph.R", "formation.delta"):
        lo_hi = st.tuples(valid, valid).map(sorted)
        good = st.one_of(good, st.tuples(lo_hi, st.integers(1, 3)).map(
            lambda p: {"linspace": [p[0][0], p[0][1], p[1]]}))
    return weighted(good, GRID_NONSENSE, 12)


@st.composite
def sweeps(draw):
    doc = {"sweep": draw(weighted(
               table(name=st.text("abc", max_size=5), chunk_size=integer(1, 4),
                     save_results=weighted(st.booleans(), st.just("yes")),
                     convergence_threshold=number(0.5, 2)),
               st.sampled_from([{"seed": 1}, {"chunk_size": 0}, {"base": "nope.toml"}]))),
           "scenario": {"initial": [[18.2, 71.5, 8.0, 0.0], [-11.7, 97.7, 8.5, 0.8]],
                        "t_end": draw(weighted(st.sampled_from([0.1, 0.2]), st.sampled_from([1e308, -1.0]))),
                        "integrator": {"rtol": 1e-5, "atol": 1e-5}}}
    grid, nested = {}, {}
    keys = draw(st.lists(weighted(st.sampled_from(GRID_KEYS), st.sampled_from(BAD_GRID_KEYS)), max_size=3))
    for key in keys:
        vals = draw(grid_values(key))
        if "." in key and draw(st.booleans()):  # the unquoted (nested table) spelling
            top, _, rest = key.partition(".")
            nested.setdefault(top, {})[rest] = vals
        else:
            grid[key] = vals
    if grid or nested:
        doc["grid"] = grid
    if draw(st.booleans()):
        doc["random"] = draw(rarely_with(st.fixed_dictionaries(
            {"count": integer(1, 3)}, optional={"seed": integer(0, 5), "x": pair(-100, 100),
                                                "v": pair(5, 10)}), "sample", st.just(1)))
    text = "".join(f"[{t}]\n{toml_doc(doc[t])}" for t in doc)
    for top, sub in nested.items():
        text += f"[grid.{top}]\n{toml_doc(sub)}"
    return text


@FUZZ_SWEEP
@given(text=sweeps())
def test_fuzz_sweep_files(tmp_path_factory, text):
    d = tmp_path_factory.mktemp("fzs")
    f = d / "w.toml"
    f.write_text(text)
    COUNTS["sweep"][0] += 1
    if check_validate(f) != 0:
        code, out, err = cli("sweep", f, "-o", d / "o", "-q", "-j", "1")
        assert code == 2
        check_failure_or_warnings(code, out, err)
        return
    COUNTS["sweep"][1] += 1
    sw = encircle.studies.sweep.load_sweep(f)
    if sw.n_runs > 12:
        return
    code, out, err = cli("sweep", f, "-o", d / "o", "-q", "-j", "1", "--set", "scenario.t_end=0.2")
    check_failure_or_warnings(code, out, err)
    if code == 2:
        FAILED_AFTER_VALID.append(err.strip())
    if code == 0:
        COUNTS["sweep"][2] += 1
        t = pd.read_parquet(d / "o" / "summary.parquet")
        assert len(t) == sw.n_runs and not t["diverged"].any()
        assert np.isfinite(t["final_error"]).all() and np.isfinite(t["steps"]).all()


def test_fuzz_counts_are_reported(capsys):
    """Print what the fuzz tests tried (run after them: pytest keeps file order)."""
    with capsys.disabled():
        for k, (n, ok, sim) in COUNTS.items():
            print(f"\nfuzz {k} files: {n} examples, {ok} valid, {sim} simulated")
        for line in FAILED_AFTER_VALID[:5]:
            print("valid sweep failed to run:", line)
    assert COUNTS["scenario"][0] == 0 or COUNTS["scenario"][0] >= 10
