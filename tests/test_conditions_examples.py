"""The robustness-study sweep files in examples/ load and build their runs."""

from pathlib import Path

import pytest

from encircle.studies.sweep import load_sweep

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


def test_robustness_study_of_the_conditions_loads():
    from encircle.studies.robustness import load_study

    st = load_study(EX / "robust-study.toml")
    assert list(st.axes) == ["late messages", "lost messages", "observer in the loop", "wind"]
    late = st.axes["late messages"]
    assert [label for label, _ in late][0] == "ideal"
    assert not late[0][1].run_spec(0).scenario.comm.active  # the first value: the ideal run
    assert late[4][1].run_spec(0).scenario.comm.latency == 1.0
    assert st.axes["lost messages"][3][1].run_spec(0).scenario.comm.loss == 0.5
    obs = st.axes["observer in the loop"][2][1].run_spec(5).scenario
    assert obs.controller.speed_source == "observer" and obs.noise.position_std == 0.5
    assert st.axes["wind"][2][1].run_spec(0).scenario.wind.gust_std == 1.0
    assert sum(sw.n_runs for points in st.axes.values() for _, sw in points) == 640


def test_real_conditions_survive_the_scenario_table():
    import encircle
    from encircle.model.comm import Comm
    from encircle.model.faults import Fault, Faults
    from encircle.io.scenario_table import same_scenario, scenario_from_table, scenario_to_table
    from encircle.model.wind import Wind

    s = encircle.paper_scenario("A", -0.1).replace(
        faults=Faults(faults=(Fault(uav=2, t=3.0, kind="silent"),), reslot="redistribute"),
        comm=Comm(period=0.1, loss=0.2), wind=Wind(velocity=(1.0, 2.0)))
    t = scenario_to_table(s)
    assert t["faults"] == [{"uav": 2, "t": 3.0, "kind": "silent"}]
    assert t["formation"]["reslot"] == "redistribute"
    assert same_scenario(s, scenario_from_table(t))
