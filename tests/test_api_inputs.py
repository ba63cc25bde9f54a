"""Bad input at the Python API: a ValueError subclass naming the field, never another
exception, a MemoryError or a silent NaN (a hostile review of the public API, case by case)."""

import numpy as np
import pytest

import encircle
from encircle import Formation, Graph, Scenario, ValidationError
from encircle.io.checking import ConfigError
from encircle.model.integrator import RK4, Adaptive
from encircle.model.faults import Faults
from encircle.measure.metrics import METRICS
from encircle.model.observers import observer_example
from encircle.studies.sweep import SweepError, load_sweep
from encircle.model.targets import Circle, FromCallable, PaperManeuver, Recorded, Waypoints
from encircle.model.wind import Wind

S = encircle.paper_scenario("A")


def _line(x):
    return np.stack([x, 0.0 * x], -1)


CASES = {
    # values that cannot be converted, or convert to something else
    "angles text": (lambda: Formation(4, angles="abcd"), "formation.angles"),
    "angles dict": (lambda: Formation(4, angles={1: 2}), "formation.angles"),
    "angles complex": (lambda: Formation(4, angles=[1j] * 4), "formation.angles"),
    "angles booleans": (lambda: Formation(4, angles=[True] * 4), "formation.angles"),
    "int beyond a float": (lambda: Graph(R=10**400), "graph.R"),
    "t_end beyond a float": (lambda: encircle.simulate(S, t_end=10**400), "t_end"),
    "choice as an array": (lambda: Graph(target_link=np.array(["range", "broadcast"])),
                           "graph.target_link"),
    "method as a list": (lambda: encircle.simulate(S, t_end=1.0, method=["rk4"]), "method"),
    "one scenario to simulate_many": (lambda: encircle.simulate_many(S, t_end=1.0), "scenarios"),
    "taus not a sequence": (lambda: encircle.paper_scenarios(taus=5), "taus"),
    "fault with an unknown field": (lambda: Faults(faults=[{"uav": 1, "t": 1.0, "x": 2}]),
                                    "faults[0]"),
    "fault without t": (lambda: Faults(faults=[{"uav": 1}]), "faults[0]"),
    "faults not a list": (lambda: Faults(faults=None), "faults"),
    "name not a string": (lambda: S.replace(name=None), "name"),
    "name with NUL": (lambda: S.replace(name="a\x00b"), "name"),
    "tune source": (lambda: encircle.tune(5), "source"),
    "sweep path": (lambda: load_sweep(5), "path"),
    # conflicting arguments
    "rtol beside a method object": (
        lambda: encircle.simulate(S, t_end=1.0, method=Adaptive(), rtol=1e-3), "rtol"),
    "dt beside a method object": (
        lambda: encircle.simulate(S, t_end=1.0, method=RK4(dt=0.01), dt=0.5), "dt"),
    # magnitudes: overflow, aliasing, memory
    "paper period below the table": (
        lambda: encircle.simulate(S.replace(target=PaperManeuver(period=1e-300)), t_end=2.0),
        "target.period"),
    "circle period below the table": (
        lambda: encircle.simulate(S.replace(target=Circle(radius=1.0, speed=1e3)), t_end=2.0),
        "target.speed"),
    "waypoint speed overflowing the spline": (
        lambda: Waypoints([[0, 0], [1e7, 0]], speed=1e-300), "target.speed"),
    "formation too large": (lambda: Formation.regular(10**9), "formation.n"),
    "rings too large": (lambda: Formation.rings(10**8, 10.0), "formation.n"),
    "lattice too large": (lambda: Formation.lattice(10**8, 10.0), "formation.n"),
    "callable's spline grid too large": (
        lambda: encircle.simulate(S.replace(target=FromCallable(_line, h=1e-12)), t_end=2.0),
        "target.h"),
    "gust table too large": (
        lambda: encircle.simulate(S.replace(wind=Wind(gust_std=1.0, gust_period=1e-10)),
                                  t_end=2.0), "wind.gust_period"),
    "wind faster than any speed": (
        lambda: encircle.simulate(S.replace(wind=Wind(velocity=(1e160, 0.0))), t_end=2.0),
        "wind.velocity"),
    "gusts faster than any speed": (
        lambda: encircle.simulate(S.replace(wind=Wind(gust_std=1e160)), t_end=2.0),
        "wind.gust_std"),
    "observer example steps": (lambda: observer_example("linear", t_end=1e5, dt=1e-9), "dt"),
    "one output time": (lambda: encircle.simulate(S, t_end=3.0, t_sample=[1.0]), "t_sample"),
    "broadcasts beyond the step limit": (
        lambda: encircle.simulate(S.replace(**{"comm.period": 1e-9}), t_end=3.0), "comm.period"),
}


@pytest.mark.parametrize("name", list(CASES))
def test_bad_input_raises_a_validation_error_naming_the_field(name):
    call, field = CASES[name]
    with pytest.raises(ValidationError) as e:
        call()
    assert e.value.field == field, str(e.value)


@pytest.mark.parametrize("threshold", ["1", None, [1.0, 2.0], True, 0.0, -1.0, np.nan])
def test_metrics_threshold_is_checked(threshold):
    r = encircle.simulate(S, t_end=1.0)
    with pytest.raises(ValidationError, match="threshold"):
        r.metrics(threshold=threshold)


def test_file_and_store_errors_are_value_errors():
    # the contract: every bad input at the API is a ValueError
    assert issubclass(ConfigError, ValueError) and issubclass(SweepError, ValueError)
    with pytest.raises(ValueError):
        encircle.tune({"bogus": 1})


def test_one_uav_has_an_undefined_separation_documented_as_such():
    m = encircle.simulate(Scenario(initial=[[0.0, 50.0, 10.0, 0.0]]), t_end=1.0).metrics()
    assert np.isnan(m["min_separation"]) and np.isnan(m["min_separation_time"])
    for k in ("min_separation", "min_separation_time"):
        assert METRICS[k].undefined


def test_a_short_run_saves_and_loads_with_its_scenario(tmp_path):
    # the scenario is validated at the run's horizon, not at a default 150 s: this
    # recording's spline extrapolates past its last sample to 1.9e5 m/s by 150 s
    target = Recorded([0.0, 1.0, 2.0, 3.0], [[0, 0], [10, 0], [20, 5], [30, 0]])
    with pytest.raises(ValidationError):
        encircle.simulate(S.replace(target=target), t_end=150.0)
    r = encircle.simulate(S.replace(target=target), t_end=2.0)
    path = tmp_path / "r.nc"
    r.save(path)
    back = encircle.Result.load(path)
    assert back.scenario is not None and type(back.scenario.target) is type(target)
    np.testing.assert_array_equal(back.positions, r.positions)


def test_a_run_whose_every_uav_dropped_out_has_not_converged():
    faults = Faults(faults=[{"uav": i, "t": 1.0} for i in range(1, 5)])
    m = encircle.simulate(S.replace(faults=faults), t_end=2.0).metrics()
    assert np.isnan(m["convergence_time"]) and np.isnan(m["final_error"])
    # a drop is no disconnection: the UAV left the graph (lambda_2 and the events are the
    # survivors')
    assert m["disconnections"] == 0.0
    for k in ("convergence_time", "final_error"):
        assert "dropped" in METRICS[k].undefined


def _cli(*args):
    import subprocess
    import sys

    p = subprocess.run([sys.executable, "-m", "encircle", *args], capture_output=True, text=True,
                       timeout=120)
    return p.returncode, p.stderr


def test_cli_a_huge_file_is_refused_without_reading_it(tmp_path):
    code, err = _cli("run", "/dev/zero", "-o", str(tmp_path / "o"))
    assert code == 2 and err.count("\n") == 1 and "larger than" in err


def test_cli_explore_on_a_port_in_use_is_one_line(tmp_path):
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        code, err = _cli("explore", "--port", str(s.getsockname()[1]))
    assert code == 2 and err.count("\n") == 1 and "--port" in err


def test_cli_warnings_are_one_line_each(tmp_path):
    # a result whose scenario attribute no longer builds: loaded with a warning, which the
    # CLI prints as one line (not a file:line and its source)
    import xarray as xr

    path = tmp_path / "r.nc"
    encircle.simulate(S, t_end=1.0).save(path)
    with xr.open_dataset(path, engine="h5netcdf") as ds:
        ds = ds.load()
    ds.attrs["scenario"] = '{"bad": 1}'
    bad = tmp_path / "bad.nc"
    ds.to_netcdf(bad, engine="h5netcdf")
    code, err = _cli("animate", str(bad), "-o", str(tmp_path / "a.gif"), "--frames", "2",
                     "--dpi", "20")
    assert code == 0 and err.count("\n") == 1, err
    assert err.startswith("encircle: warning: ") and "scenario = None" in err
