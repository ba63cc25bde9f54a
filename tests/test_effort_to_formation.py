"""``effort_to_formation``: the effort's integrand integrated until the formation is reached,
against a plain transcription on real runs (the convergence time found from the positions,
the integrand from the speeds, headings and inputs, a hand-written trapezoid), a closed
form, NaN for a run that never forms, the same number from the batch path the sweeps use,
and the effort claim's paired comparison at equal formation quality."""

import math

import numpy as np
import pandas as pd
import pytest

import encircle
from encircle.measure.metrics import METRICS, effort_to_formation
from encircle.model.faults import Fault, Faults
from encircle.run.batch_metrics import simulate_metrics

THR = 1.0


def _plain(r, threshold=THR):
    """The metric transcribed: the first sample after which every UAV's distance to its slot
    stays below the threshold, then sum_i |p''_i| (p'' = [v' cos phi - v phi' sin phi,
    v' sin phi + v phi' cos phi]) integrated by the trapezoid rule up to that sample."""
    n = r.n
    p, slots = r.positions, r.positions[:, -1:, :] + r.offsets[None]
    err = np.hypot(*(p[:, :n] - slots).transpose(2, 0, 1)).max(axis=1)
    above = [k for k in range(len(r.t)) if not err[k] < threshold]
    if not above:
        k = 0
    elif above[-1] + 1 == len(r.t):
        return math.nan
    else:
        k = above[-1] + 1
    v, phi = r.speeds[:, :n], r.headings[:, :n]
    dv, dphi = r.inputs[..., 0], r.inputs[..., 1]
    ax = dv * np.cos(phi) - v * dphi * np.sin(phi)
    ay = dv * np.sin(phi) + v * dphi * np.cos(phi)
    rate = np.sqrt(ax ** 2 + ay ** 2).sum(axis=1)
    total = 0.0
    for j in range(k):
        total += 0.5 * (rate[j] + rate[j + 1]) * (r.t[j + 1] - r.t[j])
    return total


@pytest.fixture(scope="module")
def runs():
    scen = [encircle.paper_scenario("A", -0.1), encircle.paper_scenario("B", 0.2)]
    return scen, encircle.simulate_many(scen, t_end=60.0, t_sample=0.1)


def test_equals_a_plain_trapezoid_up_to_the_convergence_time(runs):
    for r in runs[1]:
        m = r.metrics(threshold=THR)
        assert np.isfinite(m["convergence_time"]) and m["convergence_time"] > 5.0
        want = _plain(r)
        assert m["effort_to_formation"] == pytest.approx(want, rel=1e-12)
        # the effort spent holding the formation afterwards is not counted
        assert 0.0 < m["effort_to_formation"] < m["effort"]


def test_a_looser_threshold_forms_earlier_and_costs_less(runs):
    r = runs[1][0]
    tight, loose = r.metrics(threshold=0.1), r.metrics(threshold=20.0)
    assert loose["convergence_time"] < tight["convergence_time"]
    assert loose["effort_to_formation"] < tight["effort_to_formation"]
    assert loose["effort_to_formation"] == pytest.approx(_plain(r, 20.0), rel=1e-12)


def test_closed_form_and_edges():
    t = np.linspace(0.0, 10.0, 101)
    acc = np.zeros((t.size, 2, 2))
    acc[:, 0] = [3.0, 4.0]  # |p''_1| = 5, |p''_2| = 2 t
    acc[:, 1, 0] = 2.0 * t
    # integral_0^tc (5 + 2 t) dt = 5 tc + tc^2 (the trapezoid is exact for a line)
    assert effort_to_formation(t, acc, float(t[40])) == pytest.approx(5 * 4.0 + 4.0 ** 2)
    assert effort_to_formation(t, acc, float(t[0])) == 0.0        # starts in formation
    assert math.isnan(effort_to_formation(t, acc, math.nan))       # never forms
    assert METRICS["effort_to_formation"].unit == METRICS["effort"].unit
    assert "never settle" in METRICS["effort_to_formation"].undefined


def test_never_formed_is_nan_not_a_number():
    r = encircle.simulate(encircle.paper_scenario("A", 0.1), t_end=6.0, t_sample=0.1)
    m = r.metrics()
    assert math.isnan(m["convergence_time"]) and math.isnan(m["effort_to_formation"])
    assert m["effort"] > 0


def test_the_batch_path_equals_result_metrics():
    """The batch path (compiled kernel up to 7 UAVs, numpy beyond) gives Result.metrics()'s
    number exactly: formed, never formed (short horizon), nine UAVs, every UAV dropped."""
    a = encircle.paper_scenario("A", -0.2)
    rng = np.random.default_rng(5)
    xy = rng.uniform(-120, 120, (9, 2)) + [0.0, 100.0]
    nine = encircle.Scenario(initial=np.column_stack([xy, rng.uniform(6, 20, 9),
                                                      rng.uniform(-np.pi, np.pi, 9)]),
                             formation=encircle.Formation(n=9, delta=80.0))
    gone = a.replace(faults=Faults(faults=tuple(Fault(uav=u, t=1.0 * u, kind="drop")
                                                for u in (1, 2, 3, 4))))
    cases = [a, encircle.paper_scenario("B", 0.1), nine, gone]
    for t_end in (40.0, 6.0):
        got, _ = simulate_metrics(cases, t_end=t_end, t_sample=0.1, threshold=THR)
        ref = [r.metrics(threshold=THR) for r in encircle.simulate_many(cases, t_end=t_end,
                                                                          t_sample=0.1)]
        want = np.array([m["effort_to_formation"] for m in ref])
        np.testing.assert_array_equal(got["effort_to_formation"], want)
        assert math.isnan(want[3])                                     # no formation left
        # 40 s: the three form (nine UAVs: the numpy path); 6 s: none does
        assert np.isfinite(want[:3]).all() == (t_end == 40.0)
        assert not np.isfinite(want[:3]).any() or t_end == 40.0


def test_the_effort_claim_compares_at_equal_formation():
    """evaluate_paired reports the effort claim's effort_to_formation comparison beside its
    verdict (not deciding, not in the Holm family): the paired rule on the per-start means."""
    from encircle.measure.paired import paired_comparison
    from encircle.paper.claims import evaluate_paired

    rng = np.random.default_rng(0)
    rows = []
    for s in range(12):
        base = rng.uniform(200, 300)
        for tau in (-0.2, -0.1, 0.1, 0.2):
            neg = tau < 0
            rows.append({"set": "x", "tau": tau, "sample": s,
                         "effort": base * (0.8 if neg else 1.0) + rng.normal(0, 1),
                         "effort_to_formation": (base * (0.5 if neg else 1.0)
                                                 + rng.normal(0, 1)),
                         "convergence_time": 10.0, "final_error": 0.01,
                         "window_rms_error": 0.01, "smoothness": 1.0, "lambda2_tv": 1.0,
                         "lambda2_max_rate": 1.0})
    table = pd.DataFrame(rows)
    table.loc[(table["sample"] == 3) & (table["tau"] == 0.1), "effort_to_formation"] = np.nan
    v = next(x for x in evaluate_paired(table) if x.claim.number == 2)
    m, c = v.at_formation
    assert m == "effort_to_formation" and c.pairs == 11  # start 3 never formed at tau = 0.1
    g = table.pivot(index="sample", columns="tau", values=m)
    want = paired_comparison(g[[-0.2, -0.1]].mean(axis=1, skipna=False).to_numpy(),
                             g[[0.1, 0.2]].mean(axis=1, skipna=False).to_numpy(), "lower",
                             0.05)
    assert (c.effect, c.ci_low, c.ci_high, c.p) == (want.effect, want.ci_low, want.ci_high,
                                                    want.p)
    assert c.interval == "holds" and c.relative[0] == pytest.approx(-0.5, abs=0.02)
    others = [x for x in evaluate_paired(table) if x.claim.number != 2]
    assert all(x.at_formation == () for x in others)
