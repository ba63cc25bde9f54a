"""Messages between UAVs ([comm]): the ideal limit, seeding, total loss, validation."""

import numpy as np
import pytest

import encircle
from encircle.model.comm import Comm, delivered, link_uniform
from encircle.model.integrator import RK4


def _gap(s, comm, dt=0.005, t_end=20.0):
    a = encircle.simulate(s, t_end=t_end, method=RK4(dt=dt))
    b = encircle.simulate(s.replace(comm=comm), t_end=t_end, method=RK4(dt=dt))
    return np.abs(a.positions - b.positions).max()


def test_no_broadcast_period_is_the_ideal_run_bitwise():
    s = encircle.paper_scenario("A", -0.1)
    a = encircle.simulate(s, t_end=20.0)
    b = encircle.simulate(s.replace(comm=Comm(period=0.0, seed=5, hold="extrapolate")),
                          t_end=20.0)
    assert np.array_equal(a.positions, b.positions)


def test_messages_converge_to_the_ideal_run_as_the_period_shrinks():
    # exact mode, held messages: first order in the period (the messages' states and
    # accelerations are up to one period old); measured 2.3, 1.25, 0.66 m
    s = encircle.paper_scenario("A", -0.1)
    g = [_gap(s, Comm(period=p)) for p in (0.02, 0.01, 0.005)]
    assert g[0] / g[1] > 1.6 and g[1] / g[2] > 1.6 and g[2] < 1.0, g
    # without neighbours' accelerations, extrapolated messages: second order
    s = s.replace(neighbour_accel="target")
    g = [_gap(s, Comm(period=p, hold="extrapolate")) for p in (0.02, 0.01)]
    assert g[0] / g[1] > 3.0 and g[1] < 0.02, g


def test_same_seed_same_run_other_seed_other_run():
    s = encircle.paper_scenario("A", -0.1).replace(
        comm=Comm(period=0.1, latency=0.3, jitter=0.25, loss=0.3, seed=11))
    a = encircle.simulate(s, t_end=30.0)
    b = encircle.simulate(s, t_end=30.0)
    assert np.array_equal(a.positions, b.positions) and np.isfinite(a.positions).all()
    c = encircle.simulate(s.replace(**{"comm.seed": 12}), t_end=30.0)
    assert np.abs(a.positions - c.positions).max() > 1e-3
    assert a.params["comm"] == {"period": 0.1, "latency": 0.3, "jitter": 0.25, "loss": 0.3,
                                "seed": 11, "hold": "hold"}


def test_delivery_is_a_pure_function_with_the_right_statistics():
    u = np.array([link_uniform(7, k, i, j, 0) for k in range(4000) for i in range(3)
                  for j in range(3)])
    assert np.all((u >= 0) & (u < 1))
    assert abs(u.mean() - 0.5) < 0.01 and abs(u.var() - 1 / 12) < 0.005
    got = [delivered(7, k, 1, 2, k, 0.3, 0.0, 0.1) for k in range(20000)]
    assert abs(1 - np.mean(got) - 0.3) < 4 * np.sqrt(0.3 * 0.7 / 20000)
    assert got == [delivered(7, k, 1, 2, k, 0.3, 0.0, 0.1) for k in range(20000)]
    assert delivered(7, 5, 1, 2, 5, 1.0, 0.0, 0.1) is False  # loss = 1: never
    # jitter: a message waits whole periods until its delay has passed
    for k in range(200):
        d = 0.35 * link_uniform(3, k, 0, 1, 1)
        first = next(m for m in range(k, k + 10) if delivered(3, k, 0, 1, m, 0.0, 0.35, 0.1))
        assert (first - k) * 0.1 >= d - 1e-12 and (first - k - 1) * 0.1 < d


def test_total_loss_is_disconnection_handled_never_nan():
    # UAV 3 starts out of the target's range: with no message ever it has no path to the
    # target and holds speed and heading; the others are steered by the target alone
    init = np.array([[0.0, 50.0, 10.0, 0.0], [50.0, 0.0, 12.0, 1.0],
                     [900.0, 900.0, 15.0, 2.0], [-60.0, 20.0, 11.0, -1.0]])
    s = encircle.Scenario(initial=init, target=encircle.model.targets.ConstantVelocity(
        velocity=(10.0, 0.0)), comm=Comm(period=0.1, loss=1.0))
    r = encircle.simulate(s, t_end=60.0)
    assert np.isfinite(r.positions).all() and np.isfinite(r.inputs).all()
    assert np.ptp(r.speeds[:, 2]) == 0.0 and np.ptp(r.headings[:, 2]) == 0.0
    assert np.abs(r.inputs[:, 2]).max() == 0.0
    assert np.nanmax(r.formation_error[-1, [0, 1, 3]]) < 1.0  # the target's link suffices
    assert not r.integrator["diverged"]


def test_comm_validated():
    with pytest.raises(encircle.ValidationError, match="comm.latency"):
        Comm(latency=0.1)
    with pytest.raises(encircle.ValidationError, match="comm.loss"):
        Comm(period=0.1, loss=1.5)
    with pytest.raises(encircle.ValidationError, match="comm.hold"):
        Comm(period=0.1, hold="guess")
    s = encircle.paper_scenario("A", -0.1).replace(comm=Comm(period=0.015))
    with pytest.raises(encircle.ValidationError, match="comm.period"):
        encircle.simulate(s, t_end=1.0, method=RK4(dt=0.01))
    # beyond the dense path's size the large-swarm path takes messages too
    # (tests/test_swarm_conditions.py)
    big = np.column_stack([np.arange(60) * 20.0, np.zeros(60), np.full(60, 10.0), np.zeros(60)])
    assert encircle.Scenario(initial=big, comm=Comm(period=0.1)).comm.active


def test_comm_from_file_and_sweep_keys(tmp_path):
    from encircle.io.checking import ConfigError
    from encircle.io.scenario_file import load_scenario
    from encircle.model.registry import sweep_keys

    f = tmp_path / "c.toml"
    head = "initial = [[0.0, 0.0, 10.0, 0.0], [10.0, 0.0, 10.0, 0.0]]\n"
    f.write_text(head + '[comm]\nperiod = 0.1\nlatency = 0.2\nloss = 0.1\nhold = "extrapolate"\n')
    assert load_scenario(f).scenario.comm == Comm(period=0.1, latency=0.2, loss=0.1,
                                                  hold="extrapolate")
    f.write_text(head + '[comm]\nloss = 0.1\n')
    with pytest.raises(ConfigError, match="comm.loss"):
        load_scenario(f)
    assert {"period", "latency", "jitter", "loss", "seed", "hold"} <= set(sweep_keys("comm"))
