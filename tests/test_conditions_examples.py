"""The robustness-study sweep files in examples/ load and build their runs."""

from pathlib import Path

import pytest

from encircle.sweep import load_sweep

EX = Path(__file__).resolve().parent.parent / "examples"


@pytest.mark.parametrize("name", ["robust-feedback.toml", "robust-wind.toml",
                                  "robust-comm.toml"])
def test_robustness_sweeps_load(name):
    s = load_sweep(EX / name)
    assert s.run_spec(0).scenario.controller.tau == -0.2
    if name == "robust-feedback.toml":  # 8 draws per point; the last grid key varies fastest
        assert [s.run_spec(k).scenario.controller.speed_source for k in (0, 32)] == ["true", "observer"]
        assert s.run_spec(8).scenario.noise.position_std == 0.5
    elif name == "robust-wind.toml":
        assert s.run_spec(8).scenario.wind.velocity == (0.0, 0.0)
        assert s.run_spec(16).scenario.wind.velocity == (3.0, 0.0)
        assert s.run_spec(8).scenario.wind.gust_std == 1.0
    else:
        c0, c1 = s.run_spec(0).scenario.comm, s.run_spec(8).scenario.comm
        assert (c0.period, c0.latency, c0.loss, c0.jitter) == (0.1, 0.0, 0.0, 0.05)
        assert c1.loss == 0.1 and s.run_spec(32).scenario.comm.latency == 0.2
        assert s.run_spec(4 * 5 * 8).scenario.controller.tau == -0.1


#: a study of the real conditions for ``encircle robust`` (encircle.robustness)
STUDY = """# Robustness study (issue 10): do the paper's claims survive late and lost messages, the
# observer in the loop and measurement noise? One axis at a time, each against the ideal
# run (its first value), for five tau over the same 8 random starts.
# 3 axes x (8 + 2 + 3 values) x 5 tau x 8 starts = 520 runs of 100 s.
#
#   encircle robust examples/robust-study.toml --out out/robust-study

[study]
name = "robust-study"
base = "paper-A.toml"
taus = [-0.2, -0.1, 0.0, 0.1, 0.2]
chunk_size = 20

[scenario]
t_end = 100.0
integrator.rtol = 1e-6
integrator.atol = 1e-6
observer = "fractional"             # runs alongside; the speed_source axis closes the loop

[random]
count = 8
seed = 13
x = [-100.0, 100.0]
y = [0.0, 150.0]
v = [5.0, 10.0]

[axes]
# the ideal, then broadcasts every 0.1 s: on time, late (0.25 to 1 s), lost (10 to 50 %)
"comm" = [{period = 0.0}, {period = 0.1}, {period = 0.1, latency = 0.25},
          {period = 0.1, latency = 0.5}, {period = 0.1, latency = 1.0},
          {period = 0.1, loss = 0.1}, {period = 0.1, loss = 0.3}, {period = 0.1, loss = 0.5}]
"controller.speed_source" = ["true", "observer"]
"noise.position_std" = [0.0, 0.5, 1.0]
"""


def test_robustness_study_of_the_conditions_loads(tmp_path):
    import shutil

    from encircle.robustness import load_study

    shutil.copy(EX / "paper-A.toml", tmp_path / "paper-A.toml")
    (tmp_path / "study.toml").write_text(STUDY)
    st = load_study(tmp_path / "study.toml")
    assert set(st.axes) == {"comm", "controller.speed_source", "noise.position_std"}
    comm = st.axes["comm"]
    assert comm.n_runs == 8 * 5 * 8
    assert not comm.run_spec(0).scenario.comm.active  # the first value: the ideal run
    assert comm.run_spec(8 * 5 * 7).scenario.comm.loss == 0.5
    assert st.axes["controller.speed_source"].run_spec(40).scenario.controller.speed_source \
        == "observer"


def test_real_conditions_survive_the_scenario_table():
    import encircle
    from encircle.comm import Comm
    from encircle.faults import Fault, Faults
    from encircle.scenario_table import same_scenario, scenario_from_table, scenario_to_table
    from encircle.wind import Wind

    s = encircle.paper_scenario("A", -0.1).replace(
        faults=Faults(faults=(Fault(uav=2, t=3.0, kind="silent"),), reslot="redistribute"),
        comm=Comm(period=0.1, loss=0.2), wind=Wind(velocity=(1.0, 2.0)))
    t = scenario_to_table(s)
    assert t["faults"] == [{"uav": 2, "t": 3.0, "kind": "silent"}]
    assert t["formation"]["reslot"] == "redistribute"
    assert same_scenario(s, scenario_from_table(t))
