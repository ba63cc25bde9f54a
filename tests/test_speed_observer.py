"""The UAV speed observer inside the engine (reading decision 5)."""

import numpy as np
import pytest

import encircle
from encircle import MeasurementNoise, Observer, ValidationError, simulate
from encircle.model.observers import estimation_stats, observer_coordinates


@pytest.fixture(scope="module")
def paper_runs():
    s = encircle.paper_scenario("A", -0.1)
    return {kind: simulate(s, t_end=150.0, observer=kind) for kind in ("fractional", "linear")}


def test_kinematics_z_dot_is_v_plus_w_along_a_simulated_run():
    r = simulate(encircle.paper_scenario("B", 0.1), t_end=30.0, t_sample=0.001)
    x, y = r.positions[:, :4, 0], r.positions[:, :4, 1]
    phi, v = r.headings[:, :4], r.speeds[:, :4]
    z, w = observer_coordinates(x, y, phi, r.inputs[..., 1])
    dz = (z[2:] - z[:-2]) / 0.002
    lhs, rhs = dz, (v + w)[1:-1]
    # away from the instants where phi' jumps (speed bound, link switches), to O(dt^2)
    err = np.abs(lhs - rhs)
    assert np.median(err) < 1e-4
    assert np.quantile(err, 0.99) < 1e-2
    # and the paper's printed transformation (eqn:stateTrnsfmEstm) does not satisfy it
    z_paper = x * np.cos(phi) + y * np.cos(phi)
    dzp = (z_paper[2:] - z_paper[:-2]) / 0.002
    assert np.median(np.abs(dzp - rhs)) > 1.0


def _time_below(r, thr):
    e = np.abs(r.speed_estimation_error())
    out = []
    for i in range(e.shape[1]):
        above = np.flatnonzero(e[:, i] >= thr)
        out.append(r.t[above[-1] + 1] if above.size else 0.0)
    return np.array(out)


def test_estimates_converge_below_1e_3_in_the_paper_run(paper_runs):
    times = {}
    for kind, r in paper_runs.items():
        t3 = _time_below(r, 1e-3)
        times[kind] = t3
        assert np.all(t3 < 60.0), (kind, t3)
        assert np.abs(r.speed_estimation_error()[r.t > 60]).max() < 1e-3
        print(kind, "time to < 1e-3 m/s per UAV:", t3)
    # finite-time fractional observer gets there first for every UAV
    assert np.all(times["fractional"] < times["linear"])


def test_fractional_reaches_its_floor_in_finite_time_linear_decays_exponentially(paper_runs):
    lin = np.abs(paper_runs["linear"].speed_estimation_error()).max(axis=1)
    frac = np.abs(paper_runs["fractional"].speed_estimation_error()).max(axis=1)
    t = paper_runs["linear"].t
    # linear: the envelope of the (oscillating, eigenvalues -1/2 +- i sqrt(3)/2) error is a
    # straight line in log scale: exponential decay. Envelope = max over 3 s windows.
    win = 30
    k = (len(t) // win) * win
    env = lin[:k].reshape(-1, win).max(axis=1)
    tw = t[:k].reshape(-1, win)[:, 0]
    # (above 1e-7: riding the plant's long steps on its formation's exact tail, the
    # estimate's error settles at about 1e-8 m/s, the dense output's own consistency)
    sel = (env < 1e-1) & (env > 1e-7) & (tw > 5)
    assert sel.sum() >= 8
    coef = np.polyfit(tw[sel], np.log(env[sel]), 1)
    resid = np.log(env[sel]) - np.polyval(coef, tw[sel])
    r2 = 1 - resid.var() / np.log(env[sel]).var()
    assert coef[0] < 0 and r2 > 0.97, (coef, r2)
    # fractional: from 1e-2 to its floor in a short time, then flat (no further decay)
    t2 = t[np.flatnonzero(frac >= 1e-2)[-1] + 1]
    t4 = t[np.flatnonzero(frac >= 1e-4)[-1] + 1]
    assert t4 - t2 < 2.0
    late = frac[t > 100]
    assert late.max() < 1e-4 and late.max() / max(late.min(), 1e-300) < 1e6


def test_initial_estimates_are_configurable_with_documented_default():
    s = encircle.paper_scenario("A", -0.1, observer="linear")
    r = simulate(s, t_end=1.0)
    assert np.all(r.speed_estimates[0] == 15.0)  # (v_min + v_max) / 2
    s2 = s.replace(observer_initial_speed=[8.0, 8.5, 9.0, 9.5])
    np.testing.assert_array_equal(simulate(s2, t_end=1.0).speed_estimates[0], [8.0, 8.5, 9.0, 9.5])


def test_observer_does_not_change_the_plant():
    s = encircle.paper_scenario("A", -0.1)
    a = simulate(s, t_end=30.0)
    b = simulate(s, t_end=30.0, observer="fractional")
    np.testing.assert_array_equal(a.positions, b.positions)


def test_custom_observer_object_and_rk4():
    obs = Observer(tau_o=-0.2, l1=2.0, l2=2.0)
    r = simulate(encircle.paper_scenario("A", -0.1), t_end=60.0, method="rk4", observer=obs)
    assert r.params["observer"] == {"tau_o": -0.2, "l1": 2.0, "l2": 2.0, "frame": "paper"}
    assert np.abs(r.speed_estimation_error()[-1]).max() < 1e-3


@pytest.mark.parametrize("kind", ["fractional", "linear"])
def test_noise_keeps_estimates_bounded_and_stats_match(kind):
    noise = MeasurementNoise(position_std=0.5, heading_std=0.002, seed=3)
    s = encircle.paper_scenario("A", -0.1, observer=kind, noise=noise)
    r = simulate(s, t_end=100.0)
    err = r.speed_estimation_error()
    assert np.all(np.isfinite(err)) and np.abs(err[r.t > 30]).max() < 10.0
    st = r.observer_stats(t_from=50.0)
    sel = r.t >= 50.0
    e = err[sel]
    np.testing.assert_allclose(st["rms"], np.sqrt((e ** 2).mean(axis=0)))
    np.testing.assert_allclose(st["mean"], e.mean(axis=0))
    assert st["max_abs_all"] == np.abs(e).max()
    assert st["rms_all"] > 1e-3  # noise is felt
    # same seed, same result; another seed, another
    np.testing.assert_array_equal(simulate(s, t_end=100.0).speed_estimates, r.speed_estimates)
    other = s.replace(noise=MeasurementNoise(position_std=0.5, heading_std=0.002, seed=4))
    assert not np.array_equal(simulate(other, t_end=100.0).speed_estimates, r.speed_estimates)


def test_noise_price_of_the_fractional_power():
    """The 1/5 power amplifies measurement noise more than the linear observer does."""
    noise = MeasurementNoise(position_std=0.5, heading_std=0.0, seed=1)
    rms = {}
    for kind in ("fractional", "linear"):
        r = simulate(encircle.paper_scenario("A", -0.1, observer=kind, noise=noise), t_end=100.0)
        rms[kind] = r.observer_stats()["rms_all"]
    print("noise rms (m/s):", rms)
    assert rms["fractional"] > rms["linear"]


@pytest.mark.parametrize("kw, field", [
    ({"tau_o": -0.5}, "tau_o"), ({"tau_o": 0.1}, "tau_o"), ({"tau_o": -0.4, "l1": 0.0}, "l1"),
    ({"tau_o": -0.4, "l2": float("nan")}, "l2"),
])
def test_bad_observer_parameters(kw, field):
    with pytest.raises(ValidationError, match=field):
        Observer(**kw)


def test_estimation_stats_direct():
    t = np.linspace(0, 1, 11)
    true = np.ones((11, 2))
    est = true - np.arange(22).reshape(11, 2) * 0.01
    st = estimation_stats(true, est, t, t_from=0.5)
    e = (true - est)[5:]
    np.testing.assert_allclose(st["max_abs"], e.max(axis=0))
