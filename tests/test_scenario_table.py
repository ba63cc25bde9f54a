"""A scenario as a file table and back; ``Result.load`` rebuilds the scenario that ran."""

import glob
import json

import numpy as np
import pytest

import encircle
from encircle import Result, simulate
from encircle.io.scenario_file import is_sweep_data, load_scenario
from encircle.io.tomlio import read_toml
from encircle.io.scenario_table import (
    NotRepresentable,
    same_scenario,
    scenario_from_json,
    scenario_json,
    scenario_to_table,
)
from encircle.model.targets import FromCallable

SCENARIO_FILES = [f for f in sorted(glob.glob("examples/*.toml"))
                  if not is_sweep_data(read_toml(f)) and "space" not in read_toml(f)]


def _assert_equal_scenarios(a, b):
    """Field by field, arrays exactly (not through the table)."""
    np.testing.assert_array_equal(a.initial, b.initial)
    np.testing.assert_array_equal(a.formation.offsets, b.formation.offsets)
    assert a.formation.delta == b.formation.delta and a.name == b.name
    assert type(a.target) is type(b.target)
    t = np.linspace(0.0, 30.0, 61)
    for u, v in zip(a.target.sample(t), b.target.sample(t)):
        np.testing.assert_array_equal(u, v)
    for sec in ("graph", "uav", "controller", "noise"):
        assert type(getattr(a, sec)) is type(getattr(b, sec))
        assert getattr(a, sec).values() == getattr(b, sec).values(), sec
    assert (a.observer is None) == (b.observer is None)
    if a.observer is not None:
        assert a.observer.values() == b.observer.values()
    np.testing.assert_array_equal(a.initial_speed_estimates, b.initial_speed_estimates)


@pytest.mark.parametrize("path", SCENARIO_FILES)
def test_every_example_scenario_reads_back_equal(path):
    s = load_scenario(path).scenario
    text = scenario_json(s)
    json.loads(text)                                 # strict JSON: no NaN / Infinity
    assert "Infinity" not in text and "NaN" not in text
    back = scenario_from_json(text)
    _assert_equal_scenarios(back, s)
    assert same_scenario(back, s)


def test_table_keeps_what_changes_the_run():
    s = encircle.paper_scenario("A", -0.2, observer="linear").replace(
        **{"uav.max_accel": 3.0, "controller.sample_period": 0.05, "graph.R": 250.0})
    back = scenario_from_json(scenario_json(s))
    _assert_equal_scenarios(back, s)
    assert back.uav.max_accel == 3.0 and back.uav.max_turn_rate == np.inf
    assert back.controller.sample_period == 0.05 and back.graph.R == 250.0
    assert not same_scenario(back, s.replace(tau=-0.1))     # a different scenario differs


def test_a_function_target_is_not_representable():
    s = encircle.paper_scenario("A", -0.1)
    s = s.replace(target=FromCallable(lambda t: np.stack([10 * t, 0 * t], -1)))
    with pytest.raises(NotRepresentable, match="FromCallable"):
        scenario_to_table(s)


@pytest.fixture(scope="module")
def run():
    s = encircle.paper_scenario("B", -0.1, observer="fractional").replace(
        **{"uav.max_turn_rate": 0.8})
    return simulate(s, t_end=8.0)


def test_load_rebuilds_the_scenario_and_it_reruns_the_same(run, tmp_path):
    path = tmp_path / "run.nc"
    run.save(path)
    back = Result.load(path)
    assert back.scenario is not None
    _assert_equal_scenarios(back.scenario, run.scenario)
    again = simulate(back.scenario, t_end=8.0)
    np.testing.assert_array_equal(again.positions, run.positions)
    np.testing.assert_array_equal(again.speed_estimates, run.speed_estimates)


def test_large_lattice_scenario_round_trips_through_netcdf(tmp_path):
    """A 1024-UAV table (about 0.1 MB of JSON) fits a NetCDF attribute."""
    s = load_scenario("examples/lattice-1024.toml").scenario
    import xarray as xr

    path = tmp_path / "big.nc"
    xr.Dataset(attrs={"scenario": scenario_json(s)}).to_netcdf(path, engine="h5netcdf")
    with xr.open_dataset(path, engine="h5netcdf") as ds:
        back = scenario_from_json(ds.attrs["scenario"])
    _assert_equal_scenarios(back, s)


def test_old_file_without_the_attribute_loads_without_scenario(run, tmp_path):
    path = tmp_path / "old.nc"
    ds = run.to_xarray()                      # what earlier versions wrote
    assert "scenario" not in ds.attrs
    ds.to_netcdf(path, engine="h5netcdf")
    back = Result.load(path)
    assert back.scenario is None and back.params == run.params


def test_function_target_saves_without_scenario(tmp_path):
    s = encircle.paper_scenario("A", -0.1).replace(
        target=FromCallable(lambda t: np.stack([10 * t, 0 * t], -1)))
    r = simulate(s, t_end=2.0)
    r.save(tmp_path / "f.nc")
    assert Result.load(tmp_path / "f.nc").scenario is None


def test_unbuildable_scenario_attribute_warns_naming_the_file(run, tmp_path):
    path = tmp_path / "bad.nc"
    ds = run.to_xarray()
    table = json.loads(scenario_json(run.scenario))
    table["controller"]["tau"] = -0.9
    ds.attrs["scenario"] = json.dumps(table)
    ds.to_netcdf(path, engine="h5netcdf")
    with pytest.warns(UserWarning, match=r"bad\.nc: its scenario attribute.*controller\.tau"):
        back = Result.load(path)
    assert back.scenario is None
    np.testing.assert_array_equal(back.positions, run.positions)
