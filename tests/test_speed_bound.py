"""The speed bound as an event of the adaptive integrator (engine.speed_bound): the crossing
found on the dense output against a numpy transcription of it, and runs that reach the
bounds against scipy's DOP853 at a tight tolerance."""

from pathlib import Path

import numpy as np
import pytest

import encircle
from encircle import simulate
from encircle.numerics.kernels import PAIRS
from encircle.engine.layout import NPAR, SPEED_SRC, V, VH, VMAX, VMIN, ZH
from encircle.model.integrator import Adaptive
from encircle.engine.speed_bound import (
    bounded_copy,
    clip_free,
    first_crossing,
    free_estimate_rates,
    freeze_bounds,
    inside_crossings,
    quarter_weights,
    unclip_free,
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


# --- arrivals inside the step on the large-swarm path (issue 30, item 3) ---------------------

def _inside(h, y, ynew, K, par, pair="tsit5"):
    P = PAIRS[pair][4]
    wq = np.empty((3, 7))
    quarter_weights(P, wq, np.empty(7))
    return inside_crossings(P, h, y, ynew, K, par, np.empty(7), np.empty(7), wq)


def test_an_arrival_that_stays_on_its_bound_needs_no_cut():
    # v' = +1 at every stage from 24.5: crosses 25 at th = 1/4 and stays beyond, pushed out
    y, K, ynew = _step([24.5, 10.0], np.full((2, 7), 1.0) * [[1], [0]], 2.0)
    par = _par()
    freeze_bounds(y, par)
    assert _crossing(2.0, y, ynew, K, par)[1] == 0  # the dense path cuts at 1/4
    th, who = _inside(2.0, y, ynew, K, par)
    assert who == 0 and th == 1.0  # an arrival, inside the step
    # the same arrival whose law turns by the step's end (v' < 0 there): cut, as before
    K[6, 0, V] = -0.5
    want = _crossing(2.0, y, ynew, K, par)
    assert want[1] == 0 and want[0] < 1.0
    assert _inside(2.0, y, ynew, K, par) == want


@pytest.mark.parametrize("pair", sorted(PAIRS))
def test_inside_crossings_match_a_transcription(pair):
    """On random steps: the cut is the first crossing of the UAVs that do not stay beyond
    their bound (numpy: the dense speed at th = 1/4, 1/2, 3/4 after the crossing and at the
    end outside the same bound, and the end's v' pushing out), else (1, an arrival)."""
    rng = np.random.default_rng(5)
    kinds = {"cut": 0, "inside": 0}
    for trial in range(300):
        n, h = 3, float(rng.uniform(0.05, 2.0))
        v0 = rng.uniform(5.2, 24.8, n)
        Kv = rng.normal(0, 3.0, (n, 7)) + rng.normal(0, 4.0, (n, 1))
        y, K, ynew = _step(v0, Kv, h, pair)
        par = _par(n=n)
        freeze_bounds(y, par)
        cuts, stays = [], []
        for i in range(n):  # each UAV's own first crossing (the others held on their bounds)
            one = par.copy()
            for j in range(n):
                if j != i:
                    one[NPAR + 2 * j], one[NPAR + 2 * j + 1] = 5.0, 25.0
            th, who = _crossing(h, y, ynew, K, one, pair)
            if who < 0:
                continue
            up = ynew[i, V] > 25.0
            ok = (up and K[6, i, V] > 0) or (ynew[i, V] < 5.0 and K[6, i, V] < 0)
            for q in (0.25, 0.5, 0.75):
                if ok and q > th:
                    v = _dense_speed(q, h, v0[i], K[:, i, V], pair)
                    ok = v > 25.0 if up else v < 5.0
            (stays if ok else cuts).append((th, i))
        got = _inside(h, y, ynew, K, par, pair)
        if cuts:
            kinds["cut"] += 1
            assert got == min(cuts), (trial, got, cuts)
        elif stays:
            kinds["inside"] += 1
            assert got[0] == 1.0 and got[1] in [i for _, i in stays]
        else:
            assert got == (2.0, -1)
    assert kinds["cut"] > 20 and kinds["inside"] > 20, kinds


def test_clip_free_shows_the_dynamics_the_bound_and_gives_the_state_back():
    y = np.zeros((3, 6))
    y[:, V] = [26.0, 4.0, 25.5]
    par = _par(n=3)
    par[NPAR + 4], par[NPAR + 5] = 5.0, 25.0  # UAV 2 on its bound for the step: not free
    for i in (0, 1):
        par[NPAR + 2 * i], par[NPAR + 2 * i + 1] = -np.inf, np.inf
    dy = np.full((3, 6), 7.0)
    clip_free(y, par, dy)
    assert list(y[:, V]) == [25.0, 5.0, 25.5]
    unclip_free(y, par, dy)
    assert list(y[:, V]) == [26.0, 4.0, 25.5]


def test_clip_free_with_the_observer_shows_the_estimate_of_the_bounded_model():
    """With the observer in the loop a free UAV's estimate state ``q`` is seen as ``q - (w -
    s)`` (module docstring, c), given back as it was, and its ``zh'`` reads the seen estimate;
    the estimate of a UAV inside its bounds or on them for the step is untouched."""
    y = np.zeros((4, 6))
    y[:, V] = [26.0, 4.0, 25.5, 20.0]
    y[:, VH] = [24.0, 6.5, 25.25, 19.0]
    par = _par(n=4)
    par[SPEED_SRC] = 1.0
    par[NPAR + 4], par[NPAR + 5] = 5.0, 25.0  # UAV 2 on its bound for the step: not free
    for i in (0, 1, 3):
        par[NPAR + 2 * i], par[NPAR + 2 * i + 1] = -np.inf, np.inf
    dy = np.full((4, 6), 7.0)
    clip_free(y, par, dy)
    assert list(y[:, V]) == [25.0, 5.0, 25.5, 20.0]
    assert list(y[:, VH]) == [23.0, 7.5, 25.25, 19.0]
    unclip_free(y, par, dy)
    assert list(y[:, V]) == [26.0, 4.0, 25.5, 20.0]
    assert list(y[:, VH]) == [24.0, 6.5, 25.25, 19.0]
    dy[:, ZH] = 3.0
    free_estimate_rates(y, par, dy)
    assert list(dy[:, ZH]) == [2.0, 4.0, 3.0, 3.0]
    par[SPEED_SRC] = 0.0  # the true speed's source: the estimate is the ride-along's
    clip_free(y, par, dy)
    assert list(y[:, VH]) == [24.0, 6.5, 25.25, 19.0]
    unclip_free(y, par, dy)
    free_estimate_rates(y, par, dy)
    assert list(dy[:, ZH]) == [2.0, 4.0, 3.0, 3.0]


def _lattice(n, T):
    from encircle.io.scenario_file import load_scenario

    spec = load_scenario(Path(__file__).resolve().parents[1] / "examples" / "lattice-1024.toml",
                         [f"initial.n={n}", "uav.v_min=7.5", "uav.v_max=13",
                          "initial.v=[8.5, 11.5]"])
    return spec.scenario


def test_large_swarm_arrivals_inside_the_step_keep_the_accuracy():
    """57 UAVs (the large-swarm path) whose speeds reach both bounds: arrivals handled inside
    the step against the dense path's cut at each arrival (event-exact) and a tight reference:
    the same accuracy, fewer step ends, speeds on their bounds."""
    s = _lattice(57, 8.0)
    ts = np.linspace(0, 8.0, 33)
    m = Adaptive(rtol=1e-9, atol=1e-9)
    sp = simulate(s, t_end=8.0, t_sample=ts, method=m, path="sparse")
    de = simulate(s, t_end=8.0, t_sample=ts, method=m, path="dense")
    ref = simulate(s, t_end=8.0, t_sample=ts, method=Adaptive(rtol=1e-12, atol=1e-12),
                   path="dense")
    assert de.integrator["bound_events"] >= 10  # arrivals, each a cut on the dense path
    assert sp.integrator["bound_events"] < de.integrator["bound_events"]
    assert sp.integrator["steps"] < de.integrator["steps"] + de.integrator["bound_events"]
    e_sp = np.abs(sp.positions - ref.positions).max()
    e_de = np.abs(de.positions - ref.positions).max()
    assert e_sp <= max(3.0 * e_de, 1e-6) and e_sp < 2e-5, (e_sp, e_de)
    assert np.abs(sp.speeds - ref.speeds).max() < 2e-5
    assert sp.speeds.min() >= 7.5 and sp.speeds.max() <= 13.0
    assert np.isclose(sp.speeds, 13.0, atol=1e-12).any()  # some UAV flew on a bound



def test_large_swarm_observer_in_the_loop_arrivals_inside_the_step():
    """The same 57 UAVs with the observer in the loop (module docstring, c): the arrivals are
    handled inside the step too. At rtol = 1e-6 that takes fewer steps than the dense path's
    cut at each arrival (event-exact; the large-swarm path cut the same way before: 95 steps,
    as the dense path, against 72 now) with positions and estimates within 3x the dense
    path's error against a tight reference; at 1e-9 positions, speeds and estimates are
    within 2e-5 of it (1.1e-5 m measured, 2.5e-6 at 1e-10, 3.7e-7 at 1e-11: the same model
    as the exact event's), the speeds on their bounds."""
    s = _lattice(57, 8.0).replace(observer="linear", speed_source="observer")
    ts = np.linspace(0, 8.0, 33)
    ref = simulate(s, t_end=8.0, t_sample=ts, method=Adaptive(rtol=1e-12, atol=1e-12),
                   path="dense")
    m = Adaptive(rtol=1e-6, atol=1e-6)
    sp = simulate(s, t_end=8.0, t_sample=ts, method=m, path="sparse")
    de = simulate(s, t_end=8.0, t_sample=ts, method=m, path="dense")
    assert de.integrator["bound_events"] >= 30  # arrivals, each a cut on the dense path
    assert sp.integrator["steps"] < 0.85 * de.integrator["steps"]
    for q in ("positions", "speed_estimates"):
        e_sp = np.abs(getattr(sp, q) - getattr(ref, q)).max()
        e_de = np.abs(getattr(de, q) - getattr(ref, q)).max()
        assert e_sp <= 3.0 * e_de and e_sp < 3e-3, (q, e_sp, e_de)
    sp = simulate(s, t_end=8.0, t_sample=ts, method=Adaptive(rtol=1e-9, atol=1e-9),
                  path="sparse")
    for q in ("positions", "speeds", "speed_estimates"):
        assert np.abs(getattr(sp, q) - getattr(ref, q)).max() < 2e-5, q
    assert sp.speeds.min() >= 7.5 and sp.speeds.max() <= 13.0
    assert np.isclose(sp.speeds, 13.0, atol=1e-12).any()  # some UAV flew on a bound
