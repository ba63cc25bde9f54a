"""What ``docs/howto/real-conditions.md`` says each model does, checked on runs: the
statements a reader can observe from outside the engine (the order of events at an instant
is the engine's, :func:`encircle.engine.conditions.dense_step_start`)."""

import numpy as np

import encircle
from encircle.model.comm import Comm
from encircle.model.faults import Fault, Faults
from encircle.model.graph import algebraic_connectivity, laplacian, weights
from encircle.model.wind import Wind

T_END = 30.0


def _paper(tau=0.0):
    return encircle.paper_scenario("A", tau=tau)


def _lambda2(P, s):
    return float(algebraic_connectivity(laplacian(weights(P, s.graph.R, s.graph.sigma))))


def _fault(s, uav, t, kind):
    return s.replace(faults=Faults((Fault(uav, t, kind),)))


def test_a_stuck_uavs_neighbours_solve_with_its_law_row():
    # at tau = 0 the exact solve gives each UAV the acceleration of its own error alone,
    # if its neighbours' rows are their laws': then the others fly as if nothing failed
    s = _paper()
    free = encircle.simulate(s, t_end=T_END)
    stuck = encircle.simulate(_fault(s, 1, 5.0, "stuck"), t_end=T_END)
    assert np.abs(stuck.positions[:, 0] - free.positions[:, 0]).max() > 50.0
    assert np.abs(stuck.positions[:, 1:] - free.positions[:, 1:]).max() < 1e-4
    after = stuck.t > 5.0
    assert np.ptp(stuck.inputs[after, 0], axis=0).max() == 0.0  # its inputs frozen


def test_the_wind_moves_the_uavs_not_the_target():
    s = _paper(-0.1)
    calm = encircle.simulate(s, t_end=T_END)
    windy = encircle.simulate(s.replace(wind=Wind(velocity=(3.0, -2.0), gust_std=1.0)),
                              t_end=T_END)
    assert np.array_equal(windy.positions[:, -1], calm.positions[:, -1])
    assert np.abs(windy.positions[:, :-1] - calm.positions[:, :-1]).max() > 1.0


def test_a_dropped_uav_leaves_the_graph():
    s = _paper(-0.1)
    r = encircle.simulate(_fault(s, 2, 10.0, "drop"), t_end=T_END)
    survivors = [0, 2, 3, 4]  # and the target
    for k in range(r.t.size):
        P = r.positions[k][survivors] if r.t[k] >= 10.0 else r.positions[k]
        assert abs(r.lambda2[k] - _lambda2(P, s)) < 1e-12
    assert np.isnan(r.formation_error[r.t >= 10.0, 1]).all()
    assert not np.isnan(r.formation_error[r.t < 10.0, 1]).any()
    assert not [e for e in r.events if e["uav"] == 2 and e["event"] in ("lost", "regained")]
    # it holds speed and heading
    assert np.ptp(r.speeds[r.t >= 10.0, 1]) < 1e-9 and np.ptp(r.headings[r.t >= 10.0, 1]) < 1e-9


def test_a_silent_uav_counts_in_lambda2_but_its_links_are_one_way():
    s = _paper(-0.1)
    r = encircle.simulate(_fault(s, 2, 10.0, "silent"), t_end=T_END)
    assert max(abs(r.lambda2[k] - _lambda2(r.positions[k], s)) for k in range(r.t.size)) < 1e-12
    # a chain target - UAV 1 - UAV 2: UAV 1 silent, UAV 2 loses its path to the target
    init = np.array([[0.0, 250.0, 10.0, 0.0], [0.0, 500.0, 10.0, 0.0]])
    chain = encircle.Scenario(initial=init, controller=encircle.Controller(tau=0.0),
                              formation=encircle.Formation(2, offsets=init[:, :2]),
                              graph=encircle.Graph(R=300.0, sigma=10.0))
    r = encircle.simulate(_fault(chain, 1, 1.0, "silent"), t_end=3.0)
    assert {"time": 1.0, "uav": 2, "event": "lost"} in r.events
    assert r.lambda2.min() > 0.0  # both still flying, within range of each other


def test_lambda2_is_the_range_graphs_whatever_arrives():
    s = _paper(-0.1)
    r = encircle.simulate(s.replace(comm=Comm(period=0.1, loss=1.0)), t_end=T_END)
    assert max(abs(r.lambda2[k] - _lambda2(r.positions[k], s)) for k in range(r.t.size)) < 1e-12
