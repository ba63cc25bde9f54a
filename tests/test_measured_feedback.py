"""Feedback as measured (``noise.feedback = "measured"``, ``speed_source = "gps"``): the
noise reaches the control law and the messages, the target is measured."""

import numpy as np
import pytest

import encircle
from encircle.engine import layout as L
from encircle.engine.conditions import measure_target, perceive
from encircle.engine.rhs import kinematics, target_at
from encircle.model.faults import Fault, Faults
from encircle.model.integrator import RK4
from encircle.model.targets import tabulate
from encircle.run.simulation import _pack_params, evaluate_rhs

T_END = 6.0
GPS_NOISE = {"noise.feedback": "measured", "noise.position_std": 1.5, "noise.period": 0.2}


def _rk4(s, t_end=T_END, **kw):
    return encircle.simulate(s, t_end=t_end, method=RK4(dt=0.01), **kw)


def _late_fault(s, t_end=T_END):
    """``s`` under the real-conditions law with nothing changed (a fault at the horizon)."""
    return s.replace(faults=Faults(faults=(Fault(uav=1, t=t_end),)))


def _oracle_table(seed, K, n, stds, Kt):
    """The noise table drawn again with numpy alone, in the documented order: ``(x, y,
    phi)`` per sample and UAV, then the GPS speed, then the target's ``(x, y, vx, vy)``."""
    pos, head, spd, tpos, tvel = stds
    rng = np.random.default_rng(seed)
    z = rng.standard_normal((K, n, 3))
    sp = rng.standard_normal((K, n))
    zt = rng.standard_normal((Kt, 4))
    return (z[..., :2] * pos, z[..., 2] * head, sp * spd, zt[:, :2] * tpos, zt[:, 2:] * tvel)


def test_noise_reaches_the_law():
    s = encircle.paper_scenario("A")
    ideal = _rk4(s)
    # the noise alone (no observer): the law uses true states, the run is the ideal one
    quiet = _rk4(s.replace(**{k: v for k, v in GPS_NOISE.items() if k != "noise.feedback"}))
    np.testing.assert_array_equal(quiet.positions, ideal.positions)
    noisy = s.replace(**GPS_NOISE)
    assert noisy.conditioned and not s.conditioned
    r = _rk4(noisy)
    assert np.abs(r.positions - ideal.positions).max() > 0.1


def test_zero_noise_is_the_ideal_run():
    s = encircle.paper_scenario("A")
    on = s.replace(**{"noise.feedback": "measured"})
    assert on.conditioned
    r = _rk4(on)
    # the same real-conditions law with the true states: bit for bit
    np.testing.assert_array_equal(r.positions, _rk4(_late_fault(s)).positions)
    # (inputs before the horizon, where the fault strikes)
    np.testing.assert_array_equal(r.inputs[:-1], _rk4(_late_fault(s)).inputs[:-1])
    # the ideal law evaluates the weights' exponentials and the pair terms in vector blocks
    # (engine.rhs.consensus_terms) where the real-conditions law takes one ordered pair at a
    # time: the same numbers to rounding (as tests/test_faults.py's never-striking fault)
    ideal = _rk4(s)
    assert np.abs(r.positions - ideal.positions).max() < 1e-9


@pytest.mark.parametrize("path", ["dense", "sparse"])
def test_perceived_position_and_heading_oracle(path):
    # one evaluation: with the noise, the law's inputs are those of the noiseless measured
    # law at the state moved by the table's noise at the sample (position and heading reach
    # the inputs only through the perceived state); the noise drawn again by numpy
    s = encircle.paper_scenario("A").replace(**{"noise.feedback": "measured",
                                                 "noise.position_std": 2.0,
                                                 "noise.heading_std": 0.05,
                                                 "noise.period": 0.2, "noise.seed": 7})
    t = 0.53  # sample k = 2
    n = s.n
    K = int(np.ceil((t + 1.0) / 0.2)) + 2
    pos, head, _, _, _ = _oracle_table(7, K, n, (2.0, 0.05, 0.0, 0.0, 0.0), K)
    k = int(np.floor(t / 0.2))
    moved = s.initial.copy()
    moved[:, :2] += pos[k]
    moved[:, 3] += head[k]
    _, u_noisy = evaluate_rhs(s, t, s.initial, path=path)
    zero = s.replace(**{"noise.position_std": 0.0, "noise.heading_std": 0.0})
    _, u_moved = evaluate_rhs(zero, t, moved, path=path)
    _, u_true = evaluate_rhs(zero, t, s.initial, path=path)
    np.testing.assert_allclose(u_noisy, u_moved, rtol=0, atol=1e-12)
    assert np.abs(u_noisy - u_true).max() > 1e-3  # the noise mattered


def _perceived(s, t, y4):
    n = s.n
    par = _pack_params(s, 0.01)
    noise = s.noise.table(n, t + 1.0, measured=s.measured_table)
    y = np.zeros((n, L.NSTATE))
    y[:, :4] = y4
    c = np.zeros((n, 6))
    kinematics(y, c)
    pv = np.zeros((n, 8))
    perceive(t, y, par, noise, c, pv, np.zeros((1, 2)))  # no wind (par[WIND] unset)
    return pv


def test_perceive_oracle_gps_speed():
    s = encircle.paper_scenario("A").replace(**{"controller.speed_source": "gps",
                                                 "noise.speed_std": 0.8, "noise.period": 0.2,
                                                 "noise.seed": 3})
    assert s.conditioned and s.measured_table
    t = 1.07
    K = int(np.ceil((t + 1.0) / 0.2)) + 2
    _, _, spd, _, _ = _oracle_table(3, K, s.n, (0.0, 0.0, 0.8, 0.0, 0.0), K)
    k = int(np.floor(t / 0.2))
    y4 = s.initial.copy()
    y4[0, 2] = s.uav.v_max - 0.1  # its noisy speed may pass the bound: clipped
    pv = _perceived(s, t, y4)
    v = np.clip(y4[:, 2] + spd[k], s.uav.v_min, s.uav.v_max)  # the state within bounds
    np.testing.assert_allclose(pv[:, 2], v * np.cos(y4[:, 3]), rtol=0, atol=1e-12)
    np.testing.assert_allclose(pv[:, 3], v * np.sin(y4[:, 3]), rtol=0, atol=1e-12)
    np.testing.assert_array_equal(pv[:, :2], y4[:, :2])  # positions true (feedback ideal)
    # the speed source in the runs: an exact GPS is the true speed; a noisy one changes it
    base = encircle.paper_scenario("A")
    exact = _rk4(base.replace(**{"controller.speed_source": "gps"}))
    ref = _rk4(_late_fault(base))
    np.testing.assert_array_equal(exact.positions, ref.positions)
    noisy = _rk4(s)
    assert np.abs(noisy.positions - ref.positions).max() > 1e-3


@pytest.mark.parametrize("period,latency", [(0.5, 0.0), (0.5, 0.3), (0.0, 0.25)])
def test_measured_target_sample_and_hold(period, latency):
    keys = {"noise.feedback": "measured", "noise.target_position_std": 3.0,
            "noise.target_velocity_std": 0.4, "noise.seed": 11, "noise.period": 0.1,
            "noise.target_latency": latency}
    if period:
        keys["noise.target_period"] = period
    s = encircle.paper_scenario("A").replace(**keys)
    n, t_end = s.n, 8.0
    par = _pack_params(s, 0.01)
    ttab = tabulate(s.target, t_end + 0.1, 0.01)
    noise = s.noise.table(n, t_end, measured=True)
    P = period or 0.1
    K = int(np.ceil(t_end / 0.1)) + 2
    Kt = int(np.ceil(t_end / P)) + 2
    _, _, _, tpos, tvel = _oracle_table(11, K, n, (0.0, 0.0, 0.0, 3.0, 0.4), Kt)
    for t in (0.0, 0.12, 0.74, 1.31, 4.96, 7.43):
        tgt = np.zeros(6)
        target_at(t, ttab, 0.01, tgt)  # the true state at t, as the law holds it
        measure_target(t, n, par, ttab, noise, tgt)
        tm = max(t - latency, 0.0)
        k = int(np.floor(tm / P))
        at = k * period if period else tm  # held at its sample, or continuous
        p, v, a = s.target.sample(np.array([at]))
        np.testing.assert_allclose(tgt[:2], p[0] + tpos[k], rtol=0, atol=1e-7)
        np.testing.assert_allclose(tgt[2:4], v[0] + tvel[k], rtol=0, atol=1e-7)
    # off: the true state, untouched
    off = encircle.paper_scenario("A")
    tgt = np.arange(6.0)
    measure_target(1.3, n, _pack_params(off, 0.01), ttab, noise, tgt)
    np.testing.assert_array_equal(tgt, np.arange(6.0))


def test_measured_target_changes_the_run():
    s = encircle.paper_scenario("A")
    on = s.replace(**{"noise.feedback": "measured", "noise.target_period": 0.5,
                      "noise.target_latency": 0.2})
    r = _rk4(on)
    assert np.abs(r.positions - _rk4(_late_fault(s)).positions).max() > 1e-3


def test_dense_and_sparse_paths_agree():
    rng = np.random.default_rng(5)
    n = 20
    xy = rng.uniform(-150, 150, (n, 2))
    init = np.column_stack([xy, rng.uniform(8, 12, n), rng.uniform(-np.pi, np.pi, n)])
    s = encircle.paper_scenario("A").replace(
        initial=init, formation=encircle.Formation(n=n, delta=40.0), solve_tol=1e-14,
        **{"noise.feedback": "measured", "noise.position_std": 1.5, "noise.heading_std": 0.01,
           "noise.period": 0.2, "noise.target_position_std": 1.0,
           "noise.target_period": 0.2})
    a = _rk4(s, t_end=4.0, path="dense")
    b = _rk4(s, t_end=4.0, path="sparse")
    assert np.abs(a.positions - b.positions).max() < 1e-8


def test_declared_validated_and_read_from_files(tmp_path):
    s = encircle.paper_scenario("A")
    with pytest.raises(encircle.ValidationError, match="noise.target_position_std"):
        s.replace(**{"noise.target_position_std": 1.0})  # the target is known exactly
    with pytest.raises(encircle.ValidationError, match="noise.target_period"):
        s.replace(**{"noise.feedback": "measured", "noise.target_period": -1.0})
    with pytest.raises(encircle.ValidationError, match="noise.feedback"):
        s.replace(**{"noise.feedback": "true"})
    with pytest.raises(encircle.ValidationError, match="controller.speed_source"):
        s.replace(**{"controller.speed_source": "radar"})
    f = tmp_path / "m.toml"
    f.write_text('initial = [[18.0, 71.0, 8.0, 0.0], [-11.0, 97.0, 8.5, 0.78]]\n'
                 '[controller]\nspeed_source = "gps"\n'
                 '[noise]\nfeedback = "measured"\nposition_std = 1.5\nperiod = 0.2\n'
                 'speed_std = 0.3\ntarget_position_std = 2.0\ntarget_velocity_std = 0.5\n'
                 'target_period = 0.2\ntarget_latency = 0.1\n')
    got = encircle.load_scenario(f).scenario
    nz = got.noise
    assert (nz.feedback, nz.speed_std, nz.target_period, nz.target_latency) == \
        ("measured", 0.3, 0.2, 0.1)
    assert got.controller.speed_source == "gps" and got.conditioned
