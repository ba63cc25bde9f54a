"""The speed bound as an event of the adaptive integrator (engine.speed_bound): the crossing
found on the dense output against a numpy transcription of it, and runs that reach the
bounds against scipy's DOP853 at a tight tolerance."""

import numpy as np
import pytest

import encircle
from encircle import simulate
from encircle.numerics.kernels import PAIRS
from encircle.engine.layout import NPAR, V, VMAX, VMIN
from encircle.model.integrator import Adaptive
from encircle.engine.speed_bound import (
    bounded_copy,
    first_crossing,
    freeze_bounds,
    quarter_weights,
)
from encircle.paper.reference import ReferenceModel


def _par(vmin=5.0, vmax=25.0, n=2):
    p = np.zeros(NPAR)
    p[VMIN], p[VMAX] = vmin, vmax
    return bounded_copy(p, n)


def _crossing(h, y, ynew, K, par, pair="tsit5"):
    P = PAIRS[pair][4]
    wq = np.empty((3, 7))
    quarter_weights(P, wq, np.empty(7))
    return first_crossing(P, h, y, ynew, K, par, np.empty(7), np.empty(7), wq)


def _dense_speed(th, h, v0, Kv, pair="tsit5"):
    """numpy transcription of a pair's dense output (Tsitouras's, or Dormand-Prince's by
    Shampine) of one component."""
    P = PAIRS[pair][4]
    th = np.asarray(th, float)[..., None]
    w = th * (P[:, 0] + th * (P[:, 1] + th * (P[:, 2] + th * P[:, 3])))
    return v0 + h * (w @ Kv)


def _step(v0, Kv, h, pair="tsit5"):
    n = len(v0)
    y = np.zeros((n, 6))
    y[:, V] = v0
    K = np.zeros((7, n, 6))
    K[:, :, V] = np.asarray(Kv).T
    ynew = y.copy()
    ynew[:, V] = [_dense_speed(1.0, h, v0[i], K[:, i, V], pair) for i in range(n)]
    return y, K, ynew


@pytest.mark.parametrize("pair", sorted(PAIRS))
def test_a_straight_descent_crosses_where_the_line_does(pair):
    # v' = -1 at every stage: v(th) = v0 - h th exactly (the weights sum to th)
    for v0, want in ((6.0, 0.5), (5.3, 0.15), (6.99, 0.995)):
        y, K, ynew = _step([v0, 10.0], np.full((2, 7), -1.0) * [[1], [0]], 2.0, pair)
        par = _par()
        freeze_bounds(y, par)
        th, who = _crossing(2.0, y, ynew, K, par, pair)
        assert who == 0 and abs(th - want) < 1e-12, (v0, th)


@pytest.mark.parametrize("pair", sorted(PAIRS))
def test_the_first_crossing_of_random_steps_matches_a_fine_scan(pair):
    rng = np.random.default_rng(3)
    grid = np.linspace(0.0, 1.0, 200001)
    found = 0
    for trial in range(300):
        n, h = 3, float(rng.uniform(0.05, 2.0))
        v0 = rng.uniform(5.2, 24.8, n)
        Kv = rng.normal(0, 3.0, (n, 7)) + rng.normal(0, 4.0, (n, 1))
        y, K, ynew = _step(v0, Kv, h, pair)
        par = _par(n=n)
        freeze_bounds(y, par)
        th, who = _crossing(h, y, ynew, K, par, pair)
        # the scan: the search brackets the crossing between the last of th = 0, 1/4, 1/2,
        # 3/4 inside and the first of 1/4 ... 1 outside (an excursion out and back between
        # two of them is not an event); the first grid point outside after the bracket's start
        first = []
        for i in range(n):
            v = _dense_speed(grid, h, v0[i], K[:, i, V], pair)
            out = (v < 5.0) | (v > 25.0)
            checks = out[[50000, 100000, 150000, 200000]]
            if checks.any():
                start = 50000 * int(np.argmax(checks))
                first.append((grid[start + np.argmax(out[start:])], i))
        if not first:
            assert who == -1 and th == 2.0
            continue
        found += 1
        want, i = min(first)
        assert who == i and abs(th - want) <= 1e-5, (trial, th, want)
        v = _dense_speed(th, h, v0[i], K[:, i, V], pair)
        assert v < 5.0 + 1e-9 or v > 25.0 - 1e-9  # just past the bound
    assert found > 50


def test_a_uav_on_its_bound_keeps_it_and_is_no_event():
    y, K, ynew = _step([5.0, 5.0 + 1e-12, 8.0], np.full((3, 7), -1.0), 1.0)
    par = _par(n=3)
    freeze_bounds(y, par)
    assert par[NPAR] == 5.0 and par[NPAR + 2] == 5.0  # on it, and within BAND of it
    assert par[NPAR + 4] == -np.inf
    th, who = _crossing(1.0, y, ynew, K, par)
    assert who == -1 and th == 2.0  # UAV 2 ends at 7 m/s: inside


@pytest.mark.parametrize("pair", sorted(PAIRS))
@pytest.mark.parametrize("case,tau", [("B", -0.2), ("A", 0.2)])
def test_runs_reaching_the_bounds_agree_with_scipy(case, tau, pair):
    """Bound arrivals located, not stepped over: no step forced at h_min, the samples on
    [v_min, v_max], and the positions within 1e-4 m of DOP853 at 1e-11 (which meets each
    jump of v' by cutting its steps to nothing)."""
    from scipy.integrate import solve_ivp

    s = encircle.paper_scenario(case, tau)
    ts = np.linspace(0, 8, 81)
    r = simulate(s, t_end=8.0, t_sample=ts, method=Adaptive(pair=pair))
    assert r.integrator["bound_events"] >= 3
    assert r.integrator["forced"] == 0
    v = r.speeds[:, :4]
    assert v.min() >= s.uav.v_min and v.max() <= s.uav.v_max
    sol = solve_ivp(ReferenceModel(s), (0, 8), s.initial.ravel(), method="DOP853",
                    rtol=1e-11, atol=1e-11, t_eval=ts)
    want = sol.y.T.reshape(len(ts), 4, 4)
    np.testing.assert_allclose(r.positions[:, :4], want[:, :, :2], rtol=0, atol=1e-4)
    np.testing.assert_allclose(v, want[:, :, 2], rtol=0, atol=1e-4)
