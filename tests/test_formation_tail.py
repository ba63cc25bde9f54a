"""The formation's finite-time tail solved exactly under adaptive steps
(engine.formation_tail, issue 30): once a finite-time law has converged the swarm flies its
slots, with the steps of a smooth problem, as accurate as a tight reference of the
integrated chatter; it leaves the tail when a bound stops it following the target; and
nothing changes where the tail does not apply.

Oracles: the same model with the tail integrated (``integrator.exact_tail = "integrated"``)
at a tight tolerance, and the target's own acceleration (finite differences of its path)."""

import dataclasses
import warnings
from pathlib import Path

import numpy as np
import pytest

import encircle
from encircle.engine.formation_tail import FTAIL, formation_tail
from encircle.engine.layout import PHI, SLOTS, V, X, Y
from encircle.errors import InfeasibleSlotsWarning, ValidationError
from encircle.model.integrator import Adaptive
from encircle.model.registry import pack_engine_params

T_END = 60.0  # the paper's tau = -0.2 runs converge by about 27 s (to the tolerance)
INTEGRATED = Adaptive(exact_tail="integrated")


def _pos(r):
    return r.positions[:, :r.n]


@pytest.fixture(scope="module")
def tau_02():
    s = encircle.paper_scenario("A", -0.2)
    tail = encircle.simulate(s, t_end=T_END)
    chatter = encircle.simulate(s, t_end=T_END, method=INTEGRATED)
    ref = encircle.simulate(s, t_end=T_END, method=Adaptive(
        rtol=1e-11, atol=1e-11, h_min=1e-10, max_steps=5_000_000, exact_tail="integrated"))
    return s, tail, chatter, ref


def test_the_tail_costs_the_steps_of_a_smooth_run(tau_02):
    _, tail, chatter, _ = tau_02
    assert tail.integrator["exact_tail"] == "exact"
    assert tail.integrator["tail_steps"] > 0
    assert chatter.integrator["tail_steps"] == 0
    # measured: 773 steps against 3,725 integrated (150 s: 863 against 10,741)
    assert tail.integrator["steps"] * 3 < chatter.integrator["steps"]


def test_its_positions_are_those_of_a_tight_reference(tau_02):
    _, tail, chatter, ref = tau_02
    assert np.abs(_pos(tail) - _pos(ref)).max() < 1e-4  # the benchmarks' budget
    # and no worse than the integrated chatter at the same tolerance
    late = tail.t >= 30.0
    d_tail = np.abs(_pos(tail)[late] - _pos(ref)[late]).max()
    d_chatter = np.abs(_pos(chatter)[late] - _pos(ref)[late]).max()
    assert d_tail <= max(2.0 * d_chatter, 1e-7)


def test_on_the_tail_the_swarm_flies_its_slots_at_a_coarse_tolerance():
    # at rtol = atol = 1e-6 (the Monte Carlo sweep's) the integrated chatter leaves the swarm
    # lagging its slots by about 1e-4 m, its accelerations 0.7 % short of the target's; on
    # the exact tail each UAV's acceleration is the target's
    s = encircle.paper_scenario("A", -0.1)
    m = Adaptive(rtol=1e-6, atol=1e-6)
    tail = encircle.simulate(s, t_end=100.0, method=m)
    chatter = encircle.simulate(s, t_end=100.0,
                                method=dataclasses.replace(m, exact_tail="integrated"))
    assert tail.integrator["tail_steps"] > 0
    late = tail.t >= 60.0
    assert tail.formation_error[late].max() < 1e-6
    assert chatter.formation_error[late].max() > 1e-5
    _, _, acc_t = s.target.sample(tail.t)  # the target's closed form
    for i in range(tail.n):
        assert np.abs(tail.accelerations[late, i] - acc_t[late]).max() < 1e-9
    assert np.abs(chatter.accelerations[late, 0] - acc_t[late]).max() > 1e-4


def test_it_leaves_the_tail_when_the_target_outruns_a_speed_bound():
    # the target speeds up to 12.8 m/s: with v_max = 12.5 the swarm leaves its slots and
    # the law runs in full (the run keeps to the integrated one)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", InfeasibleSlotsWarning)
        s = encircle.paper_scenario("A", -0.2).replace(**{"uav.v_max": 12.5})
        tail = encircle.simulate(s, t_end=150.0)
        chatter = encircle.simulate(s, t_end=150.0, method=INTEGRATED)
    assert 0 < tail.integrator["tail_steps"] < tail.integrator["steps"]
    assert np.abs(tail.positions - chatter.positions).max() < 1e-4  # measured: 7e-6 m
    fe = tail.formation_error.max(axis=1)
    assert (fe[tail.t > 30.0] > 1e-3).any()  # it did leave the slots


@pytest.mark.parametrize("kw", [
    {"controller.tau": 0.1},                     # no finite-time degree
    {"controller.neighbour_accel": "target"},    # another neighbour mode
    {"controller.sample_period": 0.1},           # a zero-order hold
    {"wind.velocity": [1.0, 0.0]},               # wind
    {"comm.latency": 0.1, "comm.period": 0.1},   # real conditions
    {"formation": encircle.Formation.regular(4, 100.0, orbit_rate=0.01)},  # rotating slots
    {"observer": "fractional", "controller.speed_source": "observer"},
], ids=lambda kw: next(iter(kw)))
def test_where_the_tail_does_not_apply_nothing_changes(kw):
    s = encircle.paper_scenario("A", -0.2).replace(**kw)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        a = encircle.simulate(s, t_end=40.0, t_sample=0.5)
        b = encircle.simulate(s, t_end=40.0, t_sample=0.5, method=INTEGRATED)
    assert a.integrator["tail_steps"] == 0
    if "observer" in kw:  # the observer's own exact tail is the option's too
        assert a.integrator["steps"] < b.integrator["steps"]
        return
    assert np.array_equal(a.positions, b.positions)
    assert np.array_equal(a.inputs, b.inputs)


def test_the_option_is_validated():
    with pytest.raises(ValidationError, match="exact_tail"):
        Adaptive(exact_tail="snap")
    assert Adaptive().exact_tail == "exact"


def test_entry_puts_the_swarm_exactly_on_its_slots():
    s = encircle.paper_scenario("A", -0.2)
    par = pack_engine_params(s, SLOTS, 0.01)
    off = np.asarray(s.formation.offsets, dtype=float)
    tgt = np.array([100.0, -20.0, 10.5, 2.0, 0.01, -0.2])
    heading = np.arctan2(tgt[3], tgt[2])
    speed = np.hypot(tgt[2], tgt[3])
    atol, rtol = np.full(4, 1e-9), 1e-9

    def state(dp, dv):
        y = np.zeros((s.n, 6))
        y[:, X] = tgt[0] + off[:, 0] + dp
        y[:, Y] = tgt[1] + off[:, 1] - dp
        y[:, V] = speed + dv
        y[:, PHI] = heading + 2.0 * np.pi  # a heading with a turn behind it
        return y

    rooted = np.ones(s.n + 1, dtype=np.int64)
    y, c = state(5e-8, 1e-7), np.zeros((s.n, 10))
    assert formation_tail(y, par, off, tgt, c, rooted, atol, rtol)
    assert np.all(c[:, FTAIL] == 1.0)
    assert np.allclose(y[:, X], tgt[0] + off[:, 0], rtol=0, atol=1e-12)
    assert np.allclose(y[:, Y], tgt[1] + off[:, 1], rtol=0, atol=1e-12)
    assert np.allclose(y[:, V], speed, rtol=0, atol=1e-12)
    assert np.allclose(y[:, PHI], heading + 2.0 * np.pi, rtol=0, atol=1e-12)
    # outside the ball (10 (1e-9 + 1e-9 |p|), about 2e-6 m here): not entered, unmoved
    for dp, dv in ((1e-4, 0.0), (0.0, 1e-3)):
        y, c = state(dp, dv), np.zeros((s.n, 10))
        y0 = y.copy()
        assert not formation_tail(y, par, off, tgt, c, rooted, atol, rtol)
        assert np.array_equal(y, y0) and not c[:, FTAIL].any()
    # a UAV with no path to the target: not entered
    y, c = state(5e-8, 0.0), np.zeros((s.n, 10))
    rooted[1] = 0
    assert not formation_tail(y, par, off, tgt, c, rooted, atol, rtol)
    rooted[1] = 1
    # on the tail and out of the ball: left, unmoved
    y, c = state(1e-4, 0.0), np.ones((s.n, 10))
    y0 = y.copy()
    assert formation_tail(y, par, off, tgt, c, rooted, atol, rtol)
    assert np.array_equal(y, y0) and not c[:, FTAIL].any()
    # the target faster than v_max: not entered
    fast = pack_engine_params(s.replace(**{"uav.v_max": 10.0}), SLOTS, 0.01)
    y, c = state(0.0, 0.0), np.zeros((s.n, 10))
    assert not formation_tail(y, fast, off, tgt, c, rooted, atol, rtol)


def test_the_large_swarm_path_flies_the_same_tail():
    # 64 UAVs of the lattice example (tau = -0.1, rtol = atol = 1e-6) on the neighbour lists
    # and on the dense path: both reach the tail, and agree to the tolerance's order
    from encircle.io.scenario_file import load_scenario

    spec = load_scenario(Path(__file__).resolve().parents[1] / "examples" / "lattice-1024.toml",
                         ["initial.n=64"])
    runs = {path: encircle.simulate(spec.scenario, t_end=30.0, method=spec.integrator,
                                    t_sample=0.5, path=path) for path in ("sparse", "dense")}
    chatter = encircle.simulate(spec.scenario, t_end=30.0, t_sample=0.5, path="sparse",
                                method=dataclasses.replace(spec.integrator,
                                                           exact_tail="integrated"))
    for r in runs.values():
        assert r.integrator["tail_steps"] > 0
        assert r.formation_error[r.t >= 25.0].max() < 1e-6
    assert chatter.formation_error[chatter.t >= 25.0].max() > 1e-5  # the lag it removes
    assert np.abs(runs["sparse"].positions - runs["dense"].positions).max() < 2e-3
    assert np.abs(runs["sparse"].positions - chatter.positions).max() < 2e-3
