"""Every example file runs (short horizon) and its target moves as the file says: checked
against the file's own numbers (closed forms, the CSV read by numpy), not against encircle."""

import json
import tomllib
from pathlib import Path

import numpy as np
import pytest

from encircle.cli import main
from encircle.run.result import Result

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
SCENARIOS = ["constant-velocity", "waypoints", "recorded", "circle-6uav", "standoff-orbit"]
#: horizons of the test runs (s): short, and long enough for the waypoints' second point
T_END = {"waypoints": 65.0}


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    out = {}
    for name in SCENARIOS:
        d = tmp_path_factory.mktemp(name)
        assert main(["run", str(EXAMPLES / f"{name}.toml"), "--out", str(d), "--quiet",
                     "--no-plots", "--set", f"t_end={T_END.get(name, 6.0)}"]) == 0
        out[name] = (Result.load(d / "result.nc"), json.loads((d / "metrics.json").read_text()))
    return out


def _spec(name):
    return tomllib.loads((EXAMPLES / f"{name}.toml").read_text())


@pytest.mark.parametrize("name", SCENARIOS)
def test_runs_with_a_short_horizon(runs, name):
    res, metrics = runs[name]
    spec = _spec(name)
    assert res.t[-1] == pytest.approx(T_END.get(name, 6.0))
    assert res.n == spec["initial"]["n"]
    assert np.all(np.isfinite(res.positions)) and metrics["t_end"] == T_END.get(name, 6.0)


def test_constant_velocity_target(runs):
    res, _ = runs["constant-velocity"]
    tgt = _spec("constant-velocity")["target"]
    expect = np.asarray(tgt["start"]) + np.outer(res.t, tgt["velocity"])
    np.testing.assert_allclose(res.target_position, expect, atol=1e-9)


def test_waypoints_target(runs):
    res, _ = runs["waypoints"]
    tgt = _spec("waypoints")["target"]
    p = res.target_position
    pts = np.asarray(tgt["points"], float)
    # waypoint k is passed when the distance along the polyline is covered at the speed
    t1 = np.linalg.norm(pts[1] - pts[0]) / tgt["speed"]
    for t, point in ((0.0, pts[0]), (t1, pts[1])):
        k = int(np.argmin(np.abs(res.t - t)))
        assert res.t[k] == pytest.approx(t)
        np.testing.assert_allclose(p[k], point, atol=1e-6)


def test_recorded_target_follows_the_csv(runs):
    res, _ = runs["recorded"]
    tgt = _spec("recorded")["target"]
    track = np.loadtxt(EXAMPLES / tgt["file"], delimiter=",", comments="#", skiprows=4)
    assert track.shape[1] == 3 and len(track) <= 100           # small
    for t, x, y in track[track[:, 0] <= res.t[-1]]:
        k = int(np.argmin(np.abs(res.t - t)))
        assert res.t[k] == pytest.approx(t)
        np.testing.assert_allclose(res.target_position[k], [x, y], atol=1e-6)


def test_circle_target(runs):
    res, _ = runs["circle-6uav"]
    tgt = _spec("circle-6uav")["target"]
    r = np.linalg.norm(res.target_position - np.asarray(tgt["center"]), axis=1)
    np.testing.assert_allclose(r, tgt["radius"], rtol=1e-9)
    step = np.linalg.norm(np.diff(res.target_position, axis=0), axis=1) / np.diff(res.t)
    np.testing.assert_allclose(step, tgt["speed"], rtol=1e-3)
