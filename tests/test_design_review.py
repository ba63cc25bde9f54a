"""The design-review fleet (``examples/design-review.toml``) and its study
(``benchmarks/study_design_review.py``): the file says what its comments say, the slow
vehicle defeats fixed slots and not the orbit, and the study's table is computed from its
runs (checked against ``Result.metrics`` and a numpy transcription of the formation error
and the pair distances)."""

import importlib.util
import math
import tomllib
import warnings
from pathlib import Path

import numpy as np
import pytest

import encircle
from encircle.run.simulation import simulate_file

ROOT = Path(__file__).resolve().parents[1]
FLEET = ROOT / "examples" / "design-review.toml"
IDEAL = ("wind", "comm", "noise", "controller.speed_source")


@pytest.fixture(scope="module")
def study():
    spec = importlib.util.spec_from_file_location("study_design_review",
                                                  ROOT / "benchmarks" / "study_design_review.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_the_fleet_file_is_the_fleet_its_comments_describe():
    spec = encircle.load_scenario(FLEET)
    s = spec.scenario
    assert s.n == 6 and spec.t_end == 300.0
    assert (s.uav.v_min, s.uav.v_max, s.uav.max_accel) == (12.0, 25.0, 2.0)
    assert s.uav.max_bank == pytest.approx(math.radians(30.0), abs=1e-4)
    assert s.uav.safety_radius == 30.0
    assert (s.comm.period, s.comm.latency, s.comm.latency + s.comm.jitter, s.comm.loss) == \
        pytest.approx((0.2, 0.1, 0.3, 0.1))
    assert (s.noise.position_std, s.noise.period, s.noise.feedback) == (1.5, 0.2, "measured")
    assert s.controller.speed_source == "gps"
    # 5 m/s from the north-west blows to the south-east: x east, y north
    np.testing.assert_allclose(s.wind.velocity, 5.0 * np.array([1.0, -1.0]) / math.sqrt(2.0),
                               atol=1e-12)
    assert s.wind.gust_std > 0
    # the road: 8 m/s to 150 s, 15 m/s from 180 s (segment speeds of the file's points)
    tgt = tomllib.loads(FLEET.read_text())["target"]
    pts, times = np.asarray(tgt["points"]), np.asarray(tgt["times"])
    seg = np.hypot(*np.diff(pts, axis=0).T) / np.diff(times)
    mid = 0.5 * (times[1:] + times[:-1])
    assert np.all(np.abs(seg[mid < 150.0] - 8.0) < 0.05)
    assert np.all(np.abs(seg[mid > 180.0] - 15.0) < 0.05)
    assert seg.min() > 7.9 and seg.max() < 15.1


def test_slow_vehicle_fixed_slots_never_form_and_the_orbit_does():
    """The vehicle at 8 m/s throughout (below uav.v_min = 12 m/s), ideal conditions, one
    seeded start: fixed slots never come within 15 m, the orbit holds within 15 m."""
    out = {}
    for slots, over in (("fixed", ["formation.orbit_rate=0"]), ("rotating", [])):
        spec = encircle.load_scenario(
            FLEET, unset=IDEAL + ("target",),
            overrides=over + ["t_end=150.0", "initial.sample=2",
                              'target={kind = "constant_velocity", velocity = [8.0, 0.0]}'])
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", encircle.errors.InfeasibleSlotsWarning)
            out[slots] = simulate_file(spec).metrics(threshold=15.0, window=30.0)
    assert out["fixed"]["time_in_formation"] == 0.0
    assert math.isnan(out["fixed"]["convergence_time"])
    assert out["fixed"]["window_rms_error"] > 15.0
    assert out["rotating"]["convergence_time"] < 120.0  # and within 15 m to the end
    assert out["rotating"]["window_rms_error"] < 15.0


def test_the_table_is_computed_from_the_runs(study):
    cell = ("ideal", "fixed")
    runs = study.run_cells([cell], range(2))
    row = study.table(runs, threshold=15.0)[cell]
    rs = runs[cell]
    m = [r.metrics(threshold=15.0, window=30.0) for r in rs]
    for k in ("time_in_formation", "window_rms_error", "time_on_turn_limit",
              "time_on_accel_limit", "peak_roll_rate"):
        assert row[k] == pytest.approx(np.median([x[k] for x in m]), rel=1e-12)
    # closest approach: every pair's distance, by numpy, against the table's
    seps = []
    for r in rs:
        p = r.positions[:, :-1]
        d = np.sqrt(((p[:, :, None, :] - p[:, None, :, :]) ** 2).sum(-1))
        d[:, np.arange(6), np.arange(6)] = np.inf
        seps.append(d.min())
    assert row["min_separation"] == pytest.approx(min(seps), rel=1e-9)
    assert row["closer"] == sum(x < 30.0 for x in seps)
    # time in formation over the 8 m/s and 15 m/s stretches, from the positions: fixed
    # slots are the offsets of a hexagon of radius 150 m at angles 2 pi i / 6, i = 1..6
    ang = 2 * np.pi * np.arange(1, 7) / 6
    P = 150.0 * np.stack([np.cos(ang), np.sin(ang)], -1)
    frac = {}
    for name, (t0, t1) in (("in form 8", (0.0, 150.0)), ("in form 15", (180.0, 300.0))):
        vals = []
        for r in rs:
            w = (r.t >= t0) & (r.t <= t1)
            e = np.linalg.norm(r.positions[w, :-1] - r.positions[w, -1:] - P, axis=-1)
            vals.append(np.mean(e.max(axis=1) < 15.0))
        frac[name] = np.median(vals)
        assert row[name] == pytest.approx(frac[name], abs=1e-12)
    # the slow stretch defeats fixed slots, the fast one does not (ideal conditions)
    assert frac["in form 8"] == 0.0 and frac["in form 15"] > 0.9
