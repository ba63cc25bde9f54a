"""The speed observer riding along (not in the loop) under the fixed-step method gets the
speed bound's treatment of the observer in the loop (issue 30): when a step's speed is put
back on its bound, the estimate moves by the same amount (:func:`encircle.engine.stepping.
project`). Oracle: the adaptive run, whose ride-along observer is integrated apart on the
bounded plant's dense output."""

import numpy as np
import pytest

import encircle


@pytest.fixture(scope="module")
def runs():
    s = encircle.paper_scenario("A", -0.1)  # six speed-bound arrivals in its first 20 s
    a = encircle.simulate(s, t_end=20.0, observer="fractional")
    r = encircle.simulate(s, t_end=20.0, observer="fractional", method="rk4", dt=0.01)
    f = encircle.simulate(s, t_end=20.0, observer="fractional", method="rk4", dt=0.001)
    return a, r, f


def test_rk4_ride_along_estimates_follow_the_adaptive_run(runs):
    a, r, f = runs
    assert a.integrator["bound_events"] > 0  # the bound is reached: the case at stake
    late = a.t >= 10.0
    d = np.abs(a.speed_estimates - r.speed_estimates)
    # within the two integrators' own difference in speed (0.011 m/s at dt = 0.01);
    # without the correction 0.17 m/s, and 0.03 m/s after 10 s
    assert d.max() < 0.02
    assert d[late].max() < 0.006
    # and converging with the step (without the correction: 0.036 m/s at dt = 0.001)
    assert np.abs(a.speed_estimates - f.speed_estimates).max() < 1e-3


def test_rk4_ride_along_leaves_the_plant_alone(runs):
    a, r, _ = runs
    s = encircle.paper_scenario("A", -0.1)
    bare = encircle.simulate(s, t_end=20.0, method="rk4", dt=0.01)
    assert np.array_equal(bare.positions, r.positions)
    assert np.array_equal(bare.speeds, r.speeds)
