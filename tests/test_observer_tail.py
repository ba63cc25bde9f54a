"""The finite-time observer's tail solved exactly under adaptive steps (engine.observer_tail):
the observer in the loop at the defaults finishes within its step budget, as accurate as a
fixed-step reference at a small step."""

import numpy as np
import pytest

import encircle
from encircle.engine.layout import NPAR, OTAU, PHI, V, VH, WIND, X, Y, ZH
from encircle.engine.observer_tail import TAIL, enter_tail, tail_applies
from encircle.model.integrator import RK4


def _in_loop(**kw):
    return encircle.paper_scenario("A", -0.1).replace(
        **{"observer": "fractional", "controller.speed_source": "observer", **kw})


@pytest.fixture(scope="module")
def set_a_40s():
    s = _in_loop()
    a = encircle.simulate(s, t_end=40.0, t_sample=0.5)
    ref = encircle.simulate(s, t_end=40.0, t_sample=0.5, method=RK4(dt=1e-4))
    return a, ref


def test_the_observer_in_the_loop_at_the_defaults_is_not_limited(set_a_40s):
    # before the tail was solved, a 40 s run took the whole 200,000-step budget (and 20 s
    # took 155,935 steps): the estimate chattered at the steps' own error
    a, _ = set_a_40s
    assert not a.integrator["limited"]
    assert a.integrator["steps"] < 5_000  # measured: 1,450


def test_its_positions_are_those_of_rk4_at_a_small_step(set_a_40s):
    a, ref = set_a_40s
    assert np.abs(a.positions - ref.positions).max() < 1e-4  # measured: about 1e-5 m
    assert np.isfinite(a.metrics()["convergence_time"])


def test_on_its_tail_the_estimate_is_the_true_speed(set_a_40s):
    # past the finite settling time the exact solution has vh = v; explicit steps that
    # integrate the injection leave it chattering at 1e-8 to 1e-7 m/s (RK4 at 1e-4 s too)
    a, ref = set_a_40s
    late = a.t >= 20.0
    assert np.abs(a.speed_estimation_error()[late]).max() < 1e-10
    assert np.abs(ref.speed_estimation_error()[late]).max() > 1e-10


def test_in_the_local_frame_too():
    s = _in_loop(**{"observer.frame": "local"})
    a = encircle.simulate(s, t_end=20.0, t_sample=0.5)
    ref = encircle.simulate(s, t_end=20.0, t_sample=0.5, method=RK4(dt=1e-4))
    assert not a.integrator["limited"] and a.integrator["steps"] < 5_000
    assert np.abs(a.positions - ref.positions).max() < 1e-4
    assert np.abs(a.speed_estimation_error()[a.t >= 15.0]).max() < 1e-10


def _par(tau_o=-0.4, wind=0.0):
    par = np.zeros(NPAR)
    par[OTAU], par[WIND] = tau_o, wind
    return par


def test_the_tail_is_solved_only_where_the_error_system_is_autonomous():
    n = 3
    quiet, noisy = np.zeros((1, n, 3)), np.zeros((5, n, 3))
    assert tail_applies(_par(), quiet)
    assert not tail_applies(_par(), noisy)  # measurement noise: z jumps
    assert not tail_applies(_par(wind=1.0), quiet)  # wind: z' = v + w misses the drift
    assert not tail_applies(_par(tau_o=0.0), quiet)  # linear: no finite-time tail


def test_a_uav_enters_its_tail_inside_the_homogeneous_ball_only():
    eps, tau_o = 1e-9, -0.4
    par = _par(tau_o)
    y = np.zeros((4, 6))
    y[:, X], y[:, Y], y[:, V], y[:, PHI] = [10.0, -5.0, 3.0, 7.0], [2.0, 8.0, -1.0, 4.0], 9.0, 0.7
    c = np.zeros((4, 9))
    c[:, 6], c[:, 7] = [1.0, 0.0, -2.0, 0.5], [0.0, 3.0, 1.0, 0.5]  # observers' origins
    z = (y[:, X] - c[:, 6]) * np.cos(y[:, PHI]) + (y[:, Y] - c[:, 7]) * np.sin(y[:, PHI])
    e2max = eps ** (1 + tau_o)  # |e2| <= eps^(1 + tau_o): the weight of the speed error
    y[:, ZH] = z - np.array([0.5, 0.5, 2.0, 0.5]) * eps
    y[:, VH] = y[:, V] - np.array([0.9, 1.1, 0.5, 0.9]) * e2max
    c[3, TAIL] = 1.0  # already on its tail: left as it is
    before = y.copy()
    assert enter_tail(y, par, c, eps, 0.0)
    assert c[:, TAIL].tolist() == [1.0, 0.0, 0.0, 1.0]
    assert y[0, ZH] == z[0] and y[0, VH] == y[0, V]
    np.testing.assert_array_equal(y[1:], before[1:])  # speed error / output error too big
    assert not enter_tail(y, par, c, eps, 0.0)
    # the ball is the step's tolerance on z: atol + rtol |z|
    y[1, ZH] = z[1] - 0.5 * (eps + 1e-9 * abs(z[1]))
    y[1, VH] = y[1, V] - 0.9 * (eps + 1e-9 * abs(z[1])) ** (1 + tau_o)
    assert enter_tail(y, par, c, eps, 1e-9) and c[1, TAIL] == 1.0
