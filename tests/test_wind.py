"""Wind in the kinematics: the steady-state formation error against the hand-derived
estimate (encircle.model.wind), gust statistics, seeding, and the no-wind limit."""

import math

import numpy as np
import pytest

import encircle
from encircle.model.targets import ConstantVelocity
from encircle.model.wind import Wind, steady_state_offset


def _scenario(tau, wind, **kw):
    base = encircle.paper_scenario("A", tau)
    return base.replace(target=ConstantVelocity(velocity=(10.0, 0.0)), wind=wind, **kw)


@pytest.mark.parametrize("tau", [0.0, -0.1, 0.1])
def test_constant_wind_steady_state_matches_hand_derivation(tau):
    w = (3.0, -2.0)
    s = _scenario(tau, Wind(velocity=w))
    r = encircle.simulate(s, t_end=120.0, t_sample=1.0)
    p = r.positions[-1, :-1] - r.target_position[-1] - r.offsets  # e_i = p_i - p_t - P_i
    e = steady_state_offset(w, s.controller.k1, s.controller.k2, tau)
    # closed form: linear law e = (k2/k1) w
    if tau == 0.0:
        assert np.allclose(e, 1.6 * np.asarray(w))
    assert np.allclose(p, e[None, :], atol=1e-4), (p, e)
    # every UAV flies at the target's ground velocity: airspeed vector v_t - w
    v = r.speeds[-1, :-1]
    assert np.allclose(v, math.hypot(10.0 - w[0], 0.0 - w[1]), atol=1e-5)


def test_no_wind_equals_ideal_run_bitwise():
    s = encircle.paper_scenario("B", -0.1)
    a = encircle.simulate(s, t_end=30.0)
    b = encircle.simulate(s.replace(wind=Wind(velocity=(0.0, 0.0), gust_tau=5.0)), t_end=30.0)
    assert np.array_equal(a.positions, b.positions)


def test_gust_table_statistics_and_seed():
    g = Wind(gust_std=2.0, gust_tau=1.0, gust_period=0.1, seed=3)
    tab = g.table(20000.0)
    assert tab.std(axis=0) == pytest.approx([2.0, 2.0], rel=0.05)
    lag1 = np.mean(tab[1:] * tab[:-1], axis=0) / np.mean(tab * tab, axis=0)
    assert lag1 == pytest.approx([math.exp(-0.1)] * 2, abs=0.01)
    assert np.array_equal(tab, Wind(gust_std=2.0, gust_tau=1.0, seed=3).table(20000.0))
    assert not np.array_equal(tab, Wind(gust_std=2.0, gust_tau=1.0, seed=4).table(20000.0))


def test_gusty_run_reproducible_and_finite():
    s = _scenario(-0.1, Wind(velocity=(2.0, 0.0), gust_std=1.0, gust_tau=2.0, seed=7))
    a = encircle.simulate(s, t_end=40.0)
    b = encircle.simulate(s, t_end=40.0)
    assert np.array_equal(a.positions, b.positions) and np.isfinite(a.positions).all()
    c = encircle.simulate(s.replace(**{"wind.seed": 8}), t_end=40.0)
    assert not np.array_equal(a.positions, c.positions)


def test_wind_from_file_and_validation(tmp_path):
    from encircle.io.checking import ConfigError
    from encircle.io.scenario_file import load_scenario

    f = tmp_path / "w.toml"
    f.write_text('initial = [[0.0, 0.0, 10.0, 0.0]]\n[wind]\nvelocity = [1.0, 2.0]\n'
                 'gust_std = 0.5\n')
    spec = load_scenario(f)
    assert spec.scenario.wind == Wind(velocity=(1.0, 2.0), gust_std=0.5)
    f.write_text('initial = [[0.0, 0.0, 10.0, 0.0]]\n[wind]\ngust_tau = 0.0\n')
    with pytest.raises(ConfigError, match="wind.gust_tau"):
        load_scenario(f)
    with pytest.raises(encircle.ValidationError, match="wind.velocity"):
        Wind(velocity=3.0)
