"""Separation metrics and close-approach events against a brute-force numpy oracle."""

import itertools

import numpy as np
import pytest

import encircle
from encircle.measure.separation import close_approaches, min_separation, time_below


def brute_min(t, p):
    best, when = np.inf, np.nan
    for k in range(p.shape[0]):
        for i, j in itertools.combinations(range(p.shape[1]), 2):
            d = float(np.sqrt(((p[k, i] - p[k, j]) ** 2).sum()))
            if d < best:
                best, when = d, t[k]
    return best, when


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_min_separation_matches_brute_force(seed):
    rng = np.random.default_rng(seed)
    t = np.sort(rng.uniform(0, 10, 40))
    p = rng.normal(0, 30, (40, 6, 2))
    d, when = min_separation(t, p)
    bd, bw = brute_min(t, p)
    assert d == pytest.approx(bd, rel=1e-14)
    assert when == bw


def test_time_below_and_episodes():
    # two UAVs approach head-on along x: distance |20 - 4 t| on t = 0..10
    t = np.linspace(0, 10, 101)
    x = 10 - 2 * t
    p = np.stack([np.stack([x, 0 * t], -1), np.stack([-x, 0 * t], -1)], axis=1)
    d = np.abs(2 * x)
    # oracle: trapezoid of the indicator d < 4
    ind = (d < 4).astype(float)
    assert time_below(t, p, 4.0) == pytest.approx(np.sum(0.5 * (ind[1:] + ind[:-1]) * 0.1))
    ev = close_approaches(t, p, 4.0)
    assert len(ev) == 1 and ev[0]["uav"] == 1 and ev[0]["other"] == 2
    assert ev[0]["distance"] == pytest.approx(d.min(), abs=1e-12)
    assert ev[0]["time"] == pytest.approx(t[np.flatnonzero(d < 4)[0]])
    assert ev[0]["until"] == pytest.approx(t[np.flatnonzero(d < 4)[-1]])
    assert close_approaches(t, p, 0.0) == [] and time_below(t, p, 0.0) == 0.0


def test_every_run_reports_separation():
    r = encircle.simulate(encircle.paper_scenario("A", -0.1), t_end=20.0)
    m = r.metrics()
    bd, bw = brute_min(r.t, r.positions[:, :-1])
    assert m["min_separation"] == pytest.approx(bd, rel=1e-12)
    assert m["min_separation_time"] == bw
    assert r.params["safety_radius"] == 10.0
    # a radius larger than every separation: the whole run is below it, one event per pair
    far = r.scenario.replace(safety_radius=1e6)
    r2 = encircle.simulate(far, t_end=20.0)
    assert r2.metrics()["time_below_safety"] == pytest.approx(20.0)
    assert sum(e["event"] == "close_approach" for e in r2.events) == 6


def test_safety_radius_validated():
    with pytest.raises(encircle.errors.ValidationError, match="uav.safety_radius"):
        encircle.UAVModel(safety_radius=-1.0)


def test_large_swarms_use_a_kd_tree_with_the_brute_force_answer():
    """Beyond KDTREE_MIN_N UAVs the pairs come from a k-d tree: same closest distances and
    the same close approaches as all pairs by brute force (numpy, here)."""
    from encircle.measure.separation import KDTREE_MIN_N, close_approaches, closest

    rng = np.random.default_rng(7)
    T, n = 12, KDTREE_MIN_N + 22
    p = rng.uniform(0, 600, (T, n, 2))
    diff = p[:, :, None, :] - p[:, None, :, :]
    d = np.sqrt((diff ** 2).sum(-1))
    d[:, np.arange(n), np.arange(n)] = np.inf
    np.testing.assert_allclose(closest(p), d.min(axis=(1, 2)), rtol=1e-12)
    t = np.arange(T, dtype=float)
    got = {(e["uav"] - 1, e["other"] - 1, e["time"]) for e in close_approaches(t, p, 15.0)}
    want = set()
    for i in range(n):
        for j in range(i + 1, n):
            b = np.concatenate([[False], d[:, i, j] < 15.0, [False]])
            for s in np.flatnonzero(b[1:] & ~b[:-1]):
                want.add((i, j, float(t[s])))
    assert got == want and len(want) > 5
