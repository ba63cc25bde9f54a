"""The speed observer in the loop (controller.speed_source = "observer")."""

import numpy as np
import pytest

import encircle
from encircle.model.integrator import RK4, Adaptive


def _base(tau=-0.1, observer="linear", **kw):
    return encircle.paper_scenario("A", tau).replace(observer=observer, **kw)


def _limit_gap(method):
    s = _base(tau=0.0, v_min=1.0, v_max=60.0)
    s = s.replace(observer_initial_speed=s.initial[:, 2].copy())
    a = encircle.simulate(s, t_end=30.0, method=method)
    b = encircle.simulate(s.replace(speed_source="observer"), t_end=30.0, method=method)
    return np.abs(a.positions - b.positions).max()


def test_exact_initial_estimates_limit_converges_at_rk4_order():
    # under RK4 the observer's z = x cos phi + y sin phi and its copy zh are discretised
    # differently during the fast initial turns: the gap to the ideal run is integration
    # error, shrinking with dt
    g1, g2 = _limit_gap(RK4(dt=0.002)), _limit_gap(RK4(dt=0.001))
    assert g2 < g1 / 3 and g2 < 1e-2  # measured: 1.3e-2 -> 3.6e-3 (order ~2: kinks at R)


@pytest.mark.parametrize("method", [Adaptive(rtol=1e-10, atol=1e-10)])
def test_exact_initial_estimates_equal_the_true_speed_run(method):
    # the linear observer started at the true speeds stays on them (no noise): the loop
    # through the observer is the ideal loop (bounds wide enough never to act: at a bound
    # the integrators' overshoot and projection differ at the 1e-2 m level)
    s = _base(tau=0.0, v_min=1.0, v_max=60.0)
    s = s.replace(observer_initial_speed=s.initial[:, 2].copy())
    a = encircle.simulate(s, t_end=30.0, method=method)
    b = encircle.simulate(s.replace(speed_source="observer"), t_end=30.0, method=method)
    assert np.abs(a.positions - b.positions).max() < 1e-6
    assert b.params["speed_source"] == "observer"


@pytest.mark.parametrize("observer", ["fractional", "linear"])
def test_loop_through_the_observer_converges(observer):
    s = _base(observer=observer)  # estimates start at (v_min + v_max)/2, far from the truth
    a = encircle.simulate(s, t_end=60.0, method=RK4(dt=0.01))
    b = encircle.simulate(s.replace(speed_source="observer"), t_end=60.0, method=RK4(dt=0.01))
    ma, mb = a.metrics(), b.metrics()
    assert np.isfinite(mb["convergence_time"]) and mb["final_error"] < 1e-3
    assert np.abs(b.speed_estimation_error()[-1]).max() < 1e-3
    # it is a different run: the controller acted on wrong speeds during the transient
    assert np.abs(a.inputs - b.inputs).max() > 1.0
    assert mb["effort"] != ma["effort"]


def test_observer_source_needs_an_observer():
    with pytest.raises(encircle.ValidationError, match="controller.speed_source"):
        encircle.paper_scenario("A", -0.1).replace(speed_source="observer")
    with pytest.raises(encircle.ValidationError, match="controller.speed_source"):
        encircle.FractionalPower(speed_source="estimate")
