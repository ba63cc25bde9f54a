"""Frames a UAV engineer uses (:mod:`encircle.io.frames`): compass bearings, the wind "from",
and a local ENU frame from a latitude/longitude origin, converted on input to the package's
convention (x east, y north; headings counter-clockwise from +x; wind blowing towards).

The oracles: the unit vectors of the compass points written out, the geodetic conversion of
pymap3d called point by point, pyproj's (when it is installed), and a plain numpy
transcription of WGS84 geodetic -> ECEF -> ENU used only here."""

import copy
import math

import numpy as np
import pytest

from encircle.errors import ValidationError
from encircle.io.checking import ConfigError, Context
from encircle.io.frames import (
    Frame,
    bearing_from_heading,
    enu_from_geodetic,
    heading_from_bearing,
    wind_from,
)
from encircle.io.scenario_file import resolve_scenario_dict, scenario_from_dict
from encircle.studies.sweep.file import check_grid_key, load_sweep
from encircle.run.simulation import simulate_file

S2 = math.sqrt(0.5)

# ------------------------------------------------------------------------ compass bearings


@pytest.mark.parametrize("bearing,unit", [
    (0.0, (0.0, 1.0)),      # north: +y
    (90.0, (1.0, 0.0)),     # east: +x
    (180.0, (0.0, -1.0)),   # south
    (270.0, (-1.0, 0.0)),   # west
    (30.0, (0.5, math.sqrt(3) / 2)),   # oblique: 30 degrees east of north
    (225.0, (-S2, -S2)),    # south-west
])
def test_a_bearing_points_where_the_compass_says(bearing, unit):
    phi = heading_from_bearing(bearing)
    # the package's heading direction (cos phi, sin phi), x east and y north
    np.testing.assert_allclose([math.cos(phi), math.sin(phi)], unit, atol=1e-15)
    assert bearing_from_heading(phi) == pytest.approx(bearing, abs=1e-12)


def test_the_cardinal_headings_are_the_formula_exactly():
    assert [heading_from_bearing(b) for b in (0.0, 90.0, 180.0, 270.0)] == \
        [math.pi / 2, 0.0, -math.pi / 2, -math.pi]
    np.testing.assert_array_equal(heading_from_bearing(np.array([0.0, 90.0])),
                                  [math.pi / 2, 0.0])


# ----------------------------------------------------------------------------- wind "from"


@pytest.mark.parametrize("bearing,towards", [
    (0.0, (0.0, -5.0)),     # a north wind blows south
    (90.0, (-5.0, 0.0)),    # an east wind blows west
    (180.0, (0.0, 5.0)),
    (270.0, (5.0, 0.0)),    # a west wind blows east
    (-90.0, (5.0, 0.0)),
    (360.0, (0.0, -5.0)),
])
def test_wind_from_a_cardinal_point_is_exact(bearing, towards):
    assert wind_from(5.0, bearing) == towards  # to the bit (no 1e-16 cross-wind)


def test_wind_from_an_oblique_bearing():
    np.testing.assert_allclose(wind_from(4.0, 225.0), (4 * S2, 4 * S2), rtol=1e-15)  # SW wind
    np.testing.assert_allclose(wind_from(2.0, 30.0), (-1.0, -math.sqrt(3)), rtol=1e-15)


# ------------------------------------------------------------------------ a small scenario
BASE = {
    "t_end": 3.0,
    "initial": [[18.2, 71.5, 8.0, 0.0], [-11.7, 97.7, 8.5, 0.7854], [-60.0, -40.0, 9.0, -2.0]],
    "target": {"kind": "paper"},
}


def _spec(changes: dict, base: dict = BASE, base_dir="."):
    d = copy.deepcopy(base)
    for k, v in changes.items():
        if isinstance(v, dict) and isinstance(d.get(k), dict):
            d[k] = {**d[k], **v}
        else:
            d[k] = v
    return scenario_from_dict(d, file="f.toml", base_dir=base_dir)


def _same_run(a, b):
    for name in ("t", "positions", "speeds", "headings", "inputs", "formation_error"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


def test_wind_from_and_towards_give_the_same_run_bit_for_bit():
    gusts = {"gust_std": 0.5, "gust_tau": 1.5, "seed": 3}
    towards = simulate_file(_spec({"wind": {"velocity": [5.0, 0.0], **gusts}}), parallel=False)
    frm = _spec({"wind": {"speed": 5.0, "from": 270.0, **gusts}})
    assert frm.scenario.wind.velocity == (5.0, 0.0)
    _same_run(simulate_file(frm, parallel=False), towards)
    # and the test can fail: the opposite wind is another run
    other = simulate_file(_spec({"wind": {"speed": 5.0, "from": 90.0, **gusts}}), parallel=False)
    assert not np.array_equal(other.positions, towards.positions)


def test_compass_headings_are_the_math_headings_they_name():
    rows = [[18.2, 71.5, 8.0, 90.0], [-11.7, 97.7, 8.5, 0.0], [-60.0, -40.0, 9.0, 270.0]]
    compass = _spec({"frame": {"heading": "compass"}, "initial": rows,
                     "target": {"kind": "paper", "heading": 90.0}})
    math_rows = [[18.2, 71.5, 8.0, 0.0], [-11.7, 97.7, 8.5, math.pi / 2],
                 [-60.0, -40.0, 9.0, -math.pi]]
    plain = _spec({"initial": math_rows})
    np.testing.assert_array_equal(compass.scenario.initial, plain.scenario.initial)
    assert compass.scenario.target.heading == 0.0  # east
    _same_run(simulate_file(compass, parallel=False), simulate_file(plain, parallel=False))
    # the default frame reads the same numbers as radians: another start
    assert not np.array_equal(_spec({"initial": rows}).scenario.initial, plain.scenario.initial)


def test_compass_headings_of_random_initial_states():
    table = {"n": 64, "seed": 2, "phi": [80.0, 100.0]}  # about east
    spec = _spec({"frame": {"heading": "compass"}, "initial": table})
    phi = spec.scenario.initial[:, 3]
    assert np.all(np.abs(phi) <= math.radians(10.0) + 1e-15) and np.ptp(phi) > 0.2
    assert spec.initial_spec.phi == ("uniform", math.pi / 2 - math.radians(100.0),
                                     math.pi / 2 - math.radians(80.0))
    one = _spec({"frame": {"heading": "compass"}, "initial": {"n": 3, "phi": 180.0}})
    np.testing.assert_array_equal(one.scenario.initial[:, 3], -math.pi / 2)
    normal = _spec({"frame": {"heading": "compass"},
                    "initial": {"n": 3, "phi": {"normal": [0.0, 9.0]}}})
    assert normal.initial_spec.phi == ("normal", math.pi / 2, math.radians(9.0))
    # no phi given: the default draw, as without the frame
    np.testing.assert_array_equal(
        _spec({"frame": {"heading": "compass"}, "initial": {"n": 5}}).scenario.initial,
        _spec({"initial": {"n": 5}}).scenario.initial)


# ------------------------------------------------------------------------- lat/lon -> ENU
WGS84_A, WGS84_F = 6378137.0, 1 / 298.257223563


def _ecef(lat, lon, h):
    """WGS84 geodetic -> ECEF, written out (an oracle only)."""
    lat, lon = np.radians(lat), np.radians(lon)
    e2 = WGS84_F * (2 - WGS84_F)
    N = WGS84_A / np.sqrt(1 - e2 * np.sin(lat) ** 2)
    return np.array([(N + h) * np.cos(lat) * np.cos(lon), (N + h) * np.cos(lat) * np.sin(lon),
                     (N * (1 - e2) + h) * np.sin(lat)])


def _enu_oracle(lat, lon, h, lat0, lon0, h0):
    d = _ecef(lat, lon, h) - _ecef(lat0, lon0, h0)
    la, lo = np.radians(lat0), np.radians(lon0)
    east = np.array([-np.sin(lo), np.cos(lo), 0.0])
    north = np.array([-np.sin(la) * np.cos(lo), -np.sin(la) * np.sin(lo), np.cos(la)])
    return np.array([east @ d, north @ d])


ORIGIN = (48.137, 11.575, 520.0)
POINTS = np.array([[48.137, 11.575], [48.2, 11.5], [48.05, 11.7], [47.9, 11.2],
                   [48.137 + 0.01, 11.575 - 0.02]])


def test_enu_against_pymap3d_point_by_point():
    import pymap3d

    enu = enu_from_geodetic(POINTS, ORIGIN)
    for (lat, lon), (x, y) in zip(POINTS, enu):
        e, n, _ = pymap3d.geodetic2enu(float(lat), float(lon), ORIGIN[2], *ORIGIN)
        assert (x, y) == pytest.approx((e, n), abs=1e-6)


def test_enu_against_a_written_out_transcription():
    enu = enu_from_geodetic(POINTS, ORIGIN)
    for (lat, lon), xy in zip(POINTS, enu):
        np.testing.assert_allclose(xy, _enu_oracle(lat, lon, ORIGIN[2], *ORIGIN), atol=1e-6)


def test_enu_against_pyproj():
    pyproj = pytest.importorskip("pyproj")
    to_ecef = pyproj.Transformer.from_crs("EPSG:4979", "EPSG:4978", always_xy=True)
    x0 = np.array(to_ecef.transform(ORIGIN[1], ORIGIN[0], ORIGIN[2]))
    la, lo = np.radians(ORIGIN[0]), np.radians(ORIGIN[1])
    east = np.array([-np.sin(lo), np.cos(lo), 0.0])
    north = np.array([-np.sin(la) * np.cos(lo), -np.sin(la) * np.sin(lo), np.cos(la)])
    enu = enu_from_geodetic(POINTS, ORIGIN)
    for (lat, lon), xy in zip(POINTS, enu):
        d = np.array(to_ecef.transform(lon, lat, ORIGIN[2])) - x0
        np.testing.assert_allclose(xy, [east @ d, north @ d], atol=1e-4)


def test_one_degree_of_latitude_is_about_111_km_north():
    for lat0 in (0.0, 45.0, 60.0):
        (x, y), = enu_from_geodetic([[lat0 + 1.0, 10.0]], (lat0, 10.0))
        assert abs(x) < 1e-6 and 110.5e3 < y < 111.8e3
    (x, y), = enu_from_geodetic([[0.0, 11.0]], (0.0, 10.0))  # 1 degree east at the equator
    assert x == pytest.approx(111.3e3, rel=1e-3) and abs(y) < 1e-6


LATLON = [[48.137, 11.575], [48.139, 11.575], [48.139, 11.579], [48.136, 11.580]]


def test_waypoints_in_latitude_longitude():
    frame = {"origin": list(ORIGIN)}
    geo = _spec({"frame": frame, "target": {"kind": "waypoints", "latlon": LATLON,
                                            "speed": 12.0}})
    metres = [list(_enu_oracle(lat, lon, ORIGIN[2], *ORIGIN)) for lat, lon in LATLON]
    plain = _spec({"target": {"kind": "waypoints", "points": metres, "speed": 12.0}})
    t = np.linspace(0.0, 3.0, 7)
    np.testing.assert_allclose(geo.scenario.target.sample(t)[0],
                               plain.scenario.target.sample(t)[0], atol=1e-5)
    assert geo.scenario.target.sample(np.array([0.0]))[0][0] == pytest.approx([0.0, 0.0],
                                                                              abs=1e-6)
    assert np.isfinite(simulate_file(geo, parallel=False).formation_error).all()


def test_a_recorded_track_in_latitude_longitude(tmp_path):
    times = [0.0, 30.0, 60.0, 90.0]
    (tmp_path / "track.csv").write_text(
        "# a GPS log\nt, lat, lon\n" + "".join(f"{t}, {a}, {b}\n" for t, (a, b) in zip(times, LATLON)))
    frame = {"origin": list(ORIGIN)}
    inline = _spec({"frame": frame, "target": {"kind": "recorded", "times": times,
                                               "latlon": LATLON}})
    filed = _spec({"frame": frame, "target": {"kind": "recorded", "file": "track.csv"}},
                  base_dir=tmp_path)
    t = np.linspace(0.0, 3.0, 13)
    np.testing.assert_array_equal(inline.scenario.target.sample(t)[0],
                                  filed.scenario.target.sample(t)[0])
    metres = np.array([_enu_oracle(lat, lon, ORIGIN[2], *ORIGIN) for lat, lon in LATLON])
    np.testing.assert_allclose(inline.scenario.target.sample(np.array(times))[0], metres,
                               atol=1e-5)
    _same_run(simulate_file(inline, parallel=False), simulate_file(filed, parallel=False))
    # a file's track inlined (sweeps, tunes): in metres, the same target
    d = copy.deepcopy(BASE)
    d.update(frame=frame, target={"kind": "recorded", "file": "track.csv"})
    out = resolve_scenario_dict(d, "f.toml", tmp_path)
    np.testing.assert_allclose(out["target"]["positions"], metres, atol=1e-5)
    # "latitude, longitude" columns are read too
    (tmp_path / "long.csv").write_text(
        "time,latitude,longitude\n" + "".join(f"{t},{a},{b}\n" for t, (a, b) in zip(times, LATLON)))
    long = _spec({"frame": frame, "target": {"kind": "recorded", "file": "long.csv"}},
                 base_dir=tmp_path)
    np.testing.assert_array_equal(long.scenario.target.sample(t)[0],
                                  filed.scenario.target.sample(t)[0])


def test_a_sweep_may_vary_the_wind_direction(tmp_path):
    for key in ("wind.from", "wind.speed", "target.latlon"):
        check_grid_key(Context("s.toml"), key, key, None)
    f = tmp_path / "sw.toml"
    f.write_text('[sweep]\n[scenario]\nt_end = 1.0\ninitial = [[18.2, 71.5, 8.0, 0.0]]\n'
                 '[scenario.wind]\nspeed = 5.0\nfrom = 0.0\n'
                 '[grid]\n"wind.from" = [0.0, 90.0, 180.0, 270.0]\n')
    sw = load_sweep(f)
    assert [sw.run_spec(i).scenario.wind.velocity for i in range(sw.n_runs)] == \
        [(0.0, -5.0), (-5.0, 0.0), (0.0, 5.0), (5.0, 0.0)]


# ---------------------------------------------------------------------- bad values refused
GEO = {"frame": {"origin": list(ORIGIN)}, "target": {"kind": "waypoints", "latlon": LATLON}}


@pytest.mark.parametrize("changes,key", [
    ({"frame": {"origin": [95.0, 11.0]}}, "frame.origin[0]"),
    ({"frame": {"origin": [-90.5, 11.0]}}, "frame.origin[0]"),
    ({"frame": {"origin": [45.0, 180.5]}}, "frame.origin[1]"),
    ({"frame": {"origin": [45.0]}}, "frame.origin"),
    ({"frame": {"origin": [45.0, 10.0, math.inf]}}, "frame.origin"),
    ({"frame": {"heading": "north"}}, "frame.heading"),
    ({"frame": {"up": 1}}, "frame.up"),
    ({**GEO, "frame": {}}, "frame.origin"),
    ({**GEO, "target": {"kind": "waypoints", "latlon": [[48.1, 11.5], [91.0, 11.5]]}},
     "target.latlon[1]"),
    ({**GEO, "target": {"kind": "waypoints", "latlon": [[48.1, 11.5], [48.0, -181.0]]}},
     "target.latlon[1]"),
    ({**GEO, "target": {"kind": "waypoints", "latlon": LATLON, "points": [[0, 0], [1, 1]]}},
     "target.latlon"),
    ({**GEO, "target": {"kind": "recorded", "times": [0.0, 1.0],
                        "latlon": [[48.1, 11.5], [48.1, math.nan]]}}, "target.latlon"),
    ({"wind": {"speed": 5.0, "from": math.inf}}, "wind.from"),
    ({"wind": {"speed": 5.0, "from": 400.0}}, "wind.from"),
    ({"wind": {"speed": -1.0, "from": 90.0}}, "wind.speed"),
    ({"wind": {"speed": 5.0}}, "wind.from"),
    ({"wind": {"from": 5.0}}, "wind.speed"),
    ({"wind": {"speed": 5.0, "from": 90.0, "velocity": [1.0, 0.0]}}, "wind.velocity"),
    ({"frame": {"heading": "compass"}, "initial": [[0.0, 0.0, 8.0, math.nan]]}, "initial[0][3]"),
    ({"frame": {"heading": "compass"}, "initial": [[0.0, 0.0, 8.0, 0.0], [1, 1, 8.0, 361.0]]},
     "initial[1][3]"),
    ({"frame": {"heading": "compass"}, "initial": {"n": 2, "phi": [0.0, 720.0]}}, "initial.phi"),
    ({"frame": {"heading": "compass"}, "target": {"kind": "paper", "heading": -400.0}},
     "target.heading"),
])
def test_bad_values_are_refused_naming_the_key(changes, key):
    with pytest.raises(ConfigError) as err:
        _spec(changes)
    assert err.value.key == key, str(err.value)
    assert key in str(err.value)


def test_a_track_file_with_a_bad_latitude_or_no_origin(tmp_path):
    (tmp_path / "bad.csv").write_text("t,lat,lon\n0,48.1,11.5\n1,95.0,11.5\n")
    with pytest.raises(ConfigError, match=r"target.file .*data row 2 is \[95.0, 11.5\]"):
        _spec({"frame": {"origin": [48.1, 11.5]},
               "target": {"kind": "recorded", "file": "bad.csv"}}, base_dir=tmp_path)
    with pytest.raises(ConfigError, match=r"target.file .*frame.origin"):
        _spec({"target": {"kind": "recorded", "file": "bad.csv"}}, base_dir=tmp_path)


def test_the_python_functions_name_their_fields():
    with pytest.raises(ValidationError, match=r"^b = nan .*compass bearing"):
        heading_from_bearing(math.nan, "b")
    with pytest.raises(ValidationError, match=r"^latlon\[0\] = \[100.0, 0.0\]"):
        enu_from_geodetic([[100.0, 0.0]], (0.0, 0.0))
    with pytest.raises(ValidationError, match=r"^origin\[1\] = 200.0"):
        enu_from_geodetic([[1.0, 0.0]], (0.0, 200.0))
    with pytest.raises(ValidationError, match=r"^w.speed = -2.0"):
        wind_from(-2.0, 0.0, "w")
    with pytest.raises(ValidationError, match="frame.heading"):
        Frame(heading="degrees")
    with pytest.raises(ValidationError, match="frame.origin"):
        Frame().local("target.latlon", [[1.0, 2.0]])


def test_the_explorer_shows_a_wind_from_as_its_velocity(tmp_path):
    from encircle.explore.settings import base_from_file

    f = tmp_path / "s.toml"
    f.write_text('initial = [[18.2, 71.5, 8.0, 0.0]]\n[wind]\nspeed = 5.0\nfrom = 90.0\n'
                 'gust_std = 0.5\n')
    assert base_from_file(f)["wind"] == {"gust_std": 0.5, "velocity": [-5.0, 0.0]}
