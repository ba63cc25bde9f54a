"""Scenario files -> objects: the examples, the schema, random initial states, recorded
tracks, overrides; checked against the Python API built by hand (an independent path)."""

from pathlib import Path

import numpy as np
import pytest

import encircle
from encircle.model import targets as T
from encircle.io.checking import ConfigError
from encircle.io.initial import InitialSpec, draw_initial
from encircle.io.overrides import deep_merge, parse_overrides
from encircle.io.scenario_file import load_scenario, scenario_from_dict
from encircle.io.tomlio import read_toml
from encircle.model.dynamics import UAVModel
from encircle.run.simulation import simulate_file

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def write(tmp_path, text, name="s.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_paper_a_file_is_the_papers_scenario():
    spec = load_scenario(EXAMPLES / "paper-A.toml")
    ref = encircle.paper_scenario("A", -0.1)
    s = spec.scenario
    np.testing.assert_array_equal(s.initial, ref.initial)
    np.testing.assert_array_equal(s.formation.offsets, ref.formation.offsets)
    assert (s.graph, s.controller, s.uav, s.target) == (ref.graph, ref.controller, ref.uav, ref.target)
    assert spec.t_end == 150.0 and spec.method == "adaptive" and spec.t_sample == 0.1
    # the file's run equals the API's run, bit for bit (short horizon)
    a = encircle.simulate(s, t_end=3.0, t_sample=0.1)
    b = encircle.simulate(ref, t_end=3.0, t_sample=0.1)
    np.testing.assert_array_equal(a.positions, b.positions)
    np.testing.assert_array_equal(a.inputs, b.inputs)


def test_circle_example_builds_random_hexagon_with_observer():
    spec = load_scenario(EXAMPLES / "circle-6uav.toml")
    s = spec.scenario
    assert s.n == 6 and isinstance(s.target, T.Circle) and s.observer.name == "fractional"
    assert spec.initial_spec == InitialSpec(n=6, seed=7, sample=0, relative_to="target",
                                            x=("uniform", -120.0, 120.0),
                                            y=("uniform", -120.0, 120.0), v=("uniform", 8.0, 14.0))
    p0 = s.target.sample(np.zeros(1))[0][0]
    np.testing.assert_allclose(p0, [400.0, 0.0])
    assert np.all(np.abs(s.initial[:, :2] - p0) <= 120.0)
    assert np.all((s.initial[:, 2] >= 8.0) & (s.initial[:, 2] <= 14.0))
    np.testing.assert_allclose(np.hypot(*s.formation.offsets.T), 80.0)
    r = encircle.simulate(s, t_end=2.0, rtol=1e-6, atol=1e-6)
    assert r.speed_estimates is not None and np.all(np.isfinite(r.positions))


def test_random_draw_is_seed_sequence_spawn_and_independent_of_others():
    uav = UAVModel(5.0, 25.0)
    spec = InitialSpec(n=3, seed=42, relative_to="origin", x=("uniform", -1.0, 1.0),
                       y=("normal", 10.0, 2.0), v=("uniform", 6.0, 7.0), phi=("const", 0.5))
    children = np.random.SeedSequence(42).spawn(5)
    for j in (0, 4):
        rng = np.random.default_rng(children[j])
        want = np.column_stack([rng.uniform(-1, 1, 3), rng.normal(10, 2, 3), rng.uniform(6, 7, 3),
                                np.full(3, 0.5)])
        np.testing.assert_array_equal(draw_initial(spec, [0, 0], uav, sample=j), want)
    # relative to the target shifts x, y only
    a = draw_initial(spec, [0.0, 0.0], uav, 2)
    b = draw_initial(spec.__class__(**{**spec.__dict__, "relative_to": "target"}), [100.0, -5.0], uav, 2)
    np.testing.assert_array_equal(b[:, :2] - a[:, :2], np.tile([100.0, -5.0], (3, 1)))
    np.testing.assert_array_equal(b[:, 2:], a[:, 2:])
    # default v: uniform on the UAV's bounds; default phi: the whole circle
    d = draw_initial(InitialSpec(n=200, seed=1), [0, 0], uav)
    assert d[:, 2].min() >= 5.0 and d[:, 2].max() <= 25.0
    assert d[:, 3].min() >= -np.pi and d[:, 3].max() < np.pi and np.ptp(d[:, 3]) > 6.0


def test_every_target_kind_and_recorded_csv_relative_to_file(tmp_path):
    t = np.linspace(0.0, 200.0, 41)
    (tmp_path / "tracks").mkdir()
    rows = "\n".join(f"{a:.17g},{10 * a:.17g},{np.sin(a / 20):.17g}" for a in t)
    (tmp_path / "tracks" / "track.csv").write_text("# recorded\nt,x,y\n" + rows + "\n")
    base = 'initial = [[0.0, 50.0, 8.0, 0.0], [0.0, -50.0, 8.0, 0.0]]\n'
    kinds = {
        'kind = "recorded"\nfile = "tracks/track.csv"': T.Recorded,
        'kind = "paper"\nreading = "unicycle"\nspeed = 8.0': T.PaperManeuver,
        'kind = "constant_velocity"\nvelocity = [3.0, 4.0]\nstart = [1.0, 2.0]': T.ConstantVelocity,
        'kind = "circle"\ncenter = [1.0, 2.0]\nradius = 50.0\nspeed = -5.0\nphase = 1.0': T.Circle,
        'kind = "waypoints"\npoints = [[0.0, 0.0], [100.0, 0.0], [100.0, 100.0]]\nspeed = 5.0': T.Waypoints,
    }
    for body, cls in kinds.items():
        spec = load_scenario(write(tmp_path, base + "[target]\n" + body + "\n"))
        assert isinstance(spec.scenario.target, cls)
    rec = load_scenario(write(tmp_path, base + '[target]\nkind = "recorded"\nfile = "tracks/track.csv"\n'))
    direct = T.Recorded(t, np.column_stack([10 * t, np.sin(t / 20)]))
    tt = np.array([0.0, 13.3, 150.0])
    for got, want in zip(rec.scenario.target.sample(tt), direct.sample(tt)):
        np.testing.assert_array_equal(got, want)


def test_all_sections_reach_the_objects(tmp_path):
    text = """
name = "full"
t_end = 12.5
initial = [[0.0, 50.0, 8.0, 0.0], [0.0, -50.0, 9.0, 1.0], [30.0, 0.0, 10.0, 2.0]]
observer = {kind = "linear", l1 = 2.0, l2 = 3.0, initial_speed = [7.0, 7.0, 7.0]}
[formation]
angles = [0.0, 2.0, 4.0]
delta = 60.0
[graph]
R = 250.0
sigma = 0.0
[controller]
tau = 0.1
k1 = 2.0
k2 = 3.5
neighbour_accel = "previous"
sample_period = 0.05
[uav]
v_min = 4.0
v_max = 30.0
max_accel = 20.0
max_turn_rate = inf
[noise]
position_std = 0.5
heading_std = 0.01
period = 0.02
seed = 3
[integrator]
method = "rk4"
dt = 0.01
t_sample = [0.0, 1.0, 12.5]
"""
    spec = load_scenario(write(tmp_path, text))
    s = spec.scenario
    assert s.name == "full" and spec.t_end == 12.5 and spec.method == "rk4" and spec.dt == 0.01
    np.testing.assert_array_equal(spec.t_sample, [0.0, 1.0, 12.5])
    np.testing.assert_allclose(s.formation.offsets, 60.0 * np.column_stack([np.cos([0, 2, 4]), np.sin([0, 2, 4])]))
    assert s.graph == encircle.Graph(250.0, 0.0)
    assert s.controller == encircle.Controller(0.1, 2.0, 3.5, neighbour_accel="previous", sample_period=0.05)
    assert s.uav == UAVModel(4.0, 30.0, 20.0, np.inf)
    assert s.noise == encircle.MeasurementNoise(0.5, 0.01, 0.02, 3)
    assert (s.observer.tau_o, s.observer.l1, s.observer.l2) == (0.0, 2.0, 3.0)
    np.testing.assert_array_equal(s.initial_speed_estimates, [7.0, 7.0, 7.0])
    r = simulate_file(spec)
    np.testing.assert_array_equal(r.t, [0.0, 1.0, 12.5])



def test_simulate_file_runs_a_path_or_a_read_file_as_simulate_does(tmp_path):
    """``simulate_file`` is ``simulate`` with the file's horizon and integrator: from the path
    with ``--set`` overrides, or from the RunSpec ``load_scenario`` returns."""
    text = ("t_end = 3.0\ninitial = [[0.0, 50.0, 8.0, 0.0], [10.0, -40.0, 9.0, 1.0]]\n"
            "[integrator]\nmethod = \"rk4\"\ndt = 0.01\nt_sample = 0.5\n")
    path = write(tmp_path, text)
    spec = load_scenario(path, ["controller.tau=0.1"])
    assert spec.scenario.controller.tau == 0.1
    ref = encircle.simulate(spec.scenario, t_end=3.0, method=encircle.RK4(dt=0.01), t_sample=0.5)
    for r in (simulate_file(path, ["controller.tau=0.1"]), simulate_file(spec, parallel=False),
              encircle.simulate_file(str(path), ["controller.tau=0.1"])):
        np.testing.assert_array_equal(r.t, ref.t)
        np.testing.assert_array_equal(r.positions, ref.positions)
        assert r.integrator["method"] == "rk4"
    assert not np.array_equal(simulate_file(path).positions, ref.positions)  # tau = 0 differs
    with pytest.raises(encircle.ValidationError, match="overrides .* empty when file is a RunSpec"):
        simulate_file(spec, ["controller.tau=0.2"])
    with pytest.raises(encircle.ValidationError, match="file = .* a scenario file's path"):
        simulate_file(spec.scenario)

def test_errors_name_file_key_value_and_range(tmp_path):
    base = "initial = [[0.0, 50.0, 8.0, 0.0]]\n"
    cases = {
        "[controller]\ntau = -0.7\n": "controller.tau = -0.7 is out of range: must be a finite number > -0.5 and <= 5",
        "[controller]\ntau = \"fast\"\n": "controller.tau = 'fast' has the wrong type: must be a number",
        "[controller]\ntua = 1.0\n": "unknown key controller.tua: allowed here: k1, k2, law, neighbour_accel, "
                                     "rho_bound, rounds, rounds_floor, rounds_tol, sample_period, solve_tol, "
                                     "speed_source, tau",
        "[observer]\ntau_o = 0.3\n": "observer.tau_o = 0.3 is out of range: must be a finite number > -0.5 and <= 0",
        "[integrator]\nmethod = \"rk4\"\nrtol = 1e-6\n": "integrator.rtol = 1e-06 is out of range: must be omitted "
                                                      "with method='rk4' (fixed step: set dt)",
        "[uav]\nv_min = 9.0\n": "initial[0].v = 8.0 is out of range: must be within [uav.v_min, uav.v_max] = [9, 25]",
    }
    for extra, msg in cases.items():
        with pytest.raises(ConfigError) as e:
            load_scenario(write(tmp_path, base + extra))
        assert str(e.value) == f"{tmp_path / 's.toml'}: {msg}"


def test_every_bad_value_of_a_table_is_listed(tmp_path):
    text = ("t_end = -1\ninitial = [[0.0, 0.0, 8.0, 0.0]]\n[controller]\ntau = -0.9\nk1 = \"x\"\n"
            "[graph]\nR = -1.0\nsigma = -2.0\n[uav]\nv_min = -1.0\n")
    with pytest.raises(ConfigError) as e:
        load_scenario(write(tmp_path, text))
    keys = [x.key for x in e.value.errors]
    assert keys == ["uav.v_min", "graph.R", "graph.sigma", "controller.tau", "controller.k1",
                    "t_end"]


def test_overrides_and_merge():
    d = parse_overrides(["t_end=20", "controller.tau=-0.2", 'grid."graph.R"=[250, 300]',
                         "name=plain words", 'target={kind="circle", radius=5.0}'])
    assert d == {"t_end": 20, "controller": {"tau": -0.2}, "grid": {"graph.R": [250, 300]},
                 "name": "plain words", "target": {"kind": "circle", "radius": 5.0}}
    with pytest.raises(ConfigError, match="not KEY=VALUE"):
        parse_overrides(["t_end"])
    base = {"target": {"kind": "paper", "reading": "unicycle"}, "graph": {"R": 1.0, "sigma": 2.0}}
    m = deep_merge(base, {"target": {"kind": "circle"}, "graph": {"R": 5.0}})
    assert m == {"target": {"kind": "circle"}, "graph": {"R": 5.0, "sigma": 2.0}}
    m = deep_merge(base, {"target": {"speed": 3.0}})
    assert m["target"] == {"kind": "paper", "reading": "unicycle", "speed": 3.0}
    assert base["graph"]["R"] == 1.0  # inputs untouched


def test_read_toml_errors(tmp_path):
    with pytest.raises(ConfigError, match="file not found"):
        read_toml(tmp_path / "nope.toml")
    with pytest.raises(ConfigError, match=r"invalid TOML: .*line 1"):
        read_toml(write(tmp_path, "t_end = = 3\n"))
    with pytest.raises(ConfigError, match="is a directory"):
        read_toml(tmp_path)
    with pytest.raises(ConfigError, match="is a sweep file"):
        load_scenario(EXAMPLES / "tau-sweep.toml")


def test_scenario_from_dict_prefix_for_sweeps():
    with pytest.raises(ConfigError) as e:
        scenario_from_dict({"initial": [[0, 0, 8, 0]], "graph": {"R": -1.0}}, file="x.toml",
                           prefix="scenario.")
    assert str(e.value) == ("x.toml: scenario.graph.R = -1.0 is out of range: must be a finite number "
                            "> 0 and <= 1e+07")
