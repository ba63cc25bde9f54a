"""Bad input raises ValidationError (a ValueError) naming the field and the allowed range."""

import math

import numpy as np
import pytest

import encircle
from encircle import (
    Controller,
    Formation,
    Graph,
    MeasurementNoise,
    Scenario,
    UAVModel,
    ValidationError,
    simulate,
)
from encircle.model.targets import Circle, ConstantVelocity, Waypoints

A = encircle.paper.scenarios.INITIAL_SETS["A"]


def _bad(fn, field, allowed):
    with pytest.raises(ValidationError) as ei:
        fn()
    assert isinstance(ei.value, ValueError)
    msg = str(ei.value)
    assert field in msg and allowed in msg, msg
    return msg


@pytest.mark.parametrize("make, field, allowed", [
    (lambda: Controller(tau=-0.5), "controller.tau", "> -0.5"),
    (lambda: Controller(tau=-0.7), "controller.tau", "> -0.5"),
    (lambda: Controller(tau=math.nan), "controller.tau", "finite"),
    (lambda: Controller(k1=0.0), "controller.k1", ">= 1e-06 and <= 1e+06"),
    (lambda: Controller(k2=-1.0), "controller.k2", ">= 1e-06 and <= 1e+06"),
    (lambda: Controller(k1=math.inf), "controller.k1", "finite"),
    (lambda: Controller(neighbour_accel="psychic"), "controller.neighbour_accel", "'exact'"),
    (lambda: Controller(sample_period=0.0), "controller.sample_period", "> 0"),
    (lambda: Formation(4, delta=0.0), "formation.delta", "> 0"),
    (lambda: Formation(4, delta=-3.0), "formation.delta", "> 0"),
    (lambda: Formation(4, angles=[0.0, 1.0, 2.0]), "formation.angles", "n = 4"),
    (lambda: Formation(4, offsets=np.zeros((3, 2))), "formation.offsets", "(4, 2)"),
    (lambda: Graph(R=0.0), "graph.R", "> 0"),
    (lambda: Graph(R=-300.0), "graph.R", "> 0"),
    (lambda: Graph(sigma=-1.0), "graph.sigma", ">= 0"),
    (lambda: Graph(R=math.inf), "graph.R", "finite"),
    (lambda: UAVModel(v_min=25.0, v_max=5.0), "uav.v_min", "< uav.v_max"),
    (lambda: UAVModel(v_min=10.0, v_max=10.0), "uav.v_min", "< uav.v_max"),
    (lambda: UAVModel(v_min=0.0), "uav.v_min", "> 0"),
    (lambda: UAVModel(max_accel=0.0), "uav.max_accel", "> 0"),
    (lambda: MeasurementNoise(position_std=-1.0), "noise.position_std", ">= 0"),
    (lambda: Scenario(initial=np.zeros((4, 3))), "initial", "(any, 4)"),
    (lambda: Scenario(initial=np.where(np.arange(16).reshape(4, 4) == 5, np.nan, A)), "initial", "finite"),
    (lambda: Scenario(initial=A * [1, 1, 0, 1]), "initial[0].v", "[5, 25]"),
    (lambda: Scenario(initial=A * [1, 1, 3, 1]), "initial[1].v", "[5, 25]"),
    (lambda: Scenario(initial=A, formation=Formation(3)), "formation.n", "= n = 4"),
    (lambda: Scenario(initial=A, observer="kalman"), "observer", "'linear'"),
    (lambda: encircle.paper_scenario("C", 0.0), "set", "'A'"),
    (lambda: encircle.paper_scenario("A", -0.5), "controller.tau", "> -0.5"),
    (lambda: encircle.paper_scenario("A", 0.0, warp=9), "warp", "Scenario field"),
    (lambda: ConstantVelocity(velocity=(1.0, 2.0, 3.0)), "target.velocity", "(2)"),
    (lambda: Circle(radius=0.0), "target.radius", "> 0"),
    (lambda: Waypoints([[0, 0], [0, 0]]), "target.points", "distinct"),
])
def test_constructors_reject_bad_input(make, field, allowed):
    _bad(make, field, allowed)


S = encircle.paper_scenario("A", 0.0)


@pytest.mark.parametrize("kwargs, field, allowed", [
    ({"t_end": 0.0}, "t_end", "> 0"),
    ({"t_end": -5.0}, "t_end", "> 0"),
    ({"t_end": math.inf}, "t_end", "finite"),
    ({"method": "rk4", "dt": 0.0}, "dt", "> 0"),
    ({"method": "rk4", "dt": -0.01}, "dt", "> 0"),
    ({"method": "euler"}, "method", "'rk4'"),
    ({"method": "adaptive", "dt": 0.01}, "dt", "omitted"),
    ({"method": "rk4", "rtol": 1e-6}, "rtol", "omitted"),
    ({"rtol": 0.0}, "rtol", ">= 1e-13"),
    ({"atol": -1.0}, "atol", ">= 1e-13"),
    ({"t_sample": 0.0}, "t_sample", "> 0"),
    ({"t_sample": [0.0, 2.0, 1.0]}, "t_sample", "increasing"),
    ({"observer": "nope"}, "observer", "'fractional'"),
])
def test_simulate_rejects_bad_input(kwargs, field, allowed):
    kw = {"t_end": 1.0, **kwargs}
    _bad(lambda: simulate(S, **kw), field, allowed)


def test_message_names_value_and_range():
    msg = _bad(lambda: Controller(tau=-0.6), "controller.tau", "> -0.5")
    assert "-0.6" in msg
