"""A GPS speed is the speed over the ground (issue 33): in wind the law perceives
``|v (cos phi, sin phi) + w|``, not the airspeed; in still air it reads the airspeed."""

import math

import numpy as np
import pytest

import encircle
from encircle.model.sensing import MeasurementNoise
from encircle.model.wind import Wind
from encircle.run.simulation import evaluate_rhs


def _state(rng, n=4):
    y = np.zeros((n, 4))
    y[:, :2] = rng.uniform(-80, 80, (n, 2))
    y[:, 2] = rng.uniform(8.0, 14.0, n)
    y[:, 3] = rng.uniform(-math.pi, math.pi, n)
    return y


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_gps_law_sees_the_ground_speed(seed):
    """The GPS law's inputs at a state are the true-speed law's at the same state with each
    speed replaced by its ground speed (an exact GPS: speed_std = 0), computed here with
    numpy: the law perceives nothing else of the wind."""
    rng = np.random.default_rng(seed)
    y = _state(rng)
    w = (4.0, -2.5)
    noise = MeasurementNoise(speed_std=0.0, period=0.2)
    gps = encircle.Scenario(initial=y, wind=Wind(velocity=w), noise=noise,
                            controller=encircle.FractionalPower(tau=-0.1, speed_source="gps"))
    true = encircle.Scenario(initial=y, controller=encircle.FractionalPower(tau=-0.1))
    ground = np.hypot(y[:, 2] * np.cos(y[:, 3]) + w[0], y[:, 2] * np.sin(y[:, 3]) + w[1])
    yg = y.copy()
    yg[:, 2] = np.clip(ground, gps.uav.v_min, gps.uav.v_max)
    _, u_gps = evaluate_rhs(gps, 1.0, y)
    _, u_ref = evaluate_rhs(true, 1.0, yg)
    assert np.abs(ground - y[:, 2]).max() > 1.0      # the wind changes what GPS reads
    assert np.allclose(u_gps, u_ref, rtol=1e-9, atol=1e-9)
    _, u_air = evaluate_rhs(true, 1.0, y)
    assert not np.allclose(u_gps, u_air, rtol=1e-3, atol=1e-3)


def test_gps_in_still_air_reads_the_airspeed():
    rng = np.random.default_rng(4)
    y = _state(rng)
    noise = MeasurementNoise(speed_std=0.0, period=0.2)
    gps = encircle.Scenario(initial=y, noise=noise,
                            controller=encircle.FractionalPower(tau=-0.1, speed_source="gps"))
    true = encircle.Scenario(initial=y, controller=encircle.FractionalPower(tau=-0.1))
    assert np.allclose(evaluate_rhs(gps, 1.0, y)[1], evaluate_rhs(true, 1.0, y)[1],
                       rtol=1e-12, atol=1e-12)
