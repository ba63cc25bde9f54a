"""Paired, interval-valued verdicts (encircle.measure.paired, encircle.paper.claims.
evaluate_paired) against scipy.stats and closed forms, on synthetic paired data with a known
effect."""

import itertools
import math

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from encircle.measure.paired import SEED, holm, interval_verdict, paired_comparison
from encircle.paper.claims import CLAIMS, evaluate_paired


def _pairs(effect, spread, k=20, seed=1):
    rng = np.random.default_rng(seed)
    b = rng.normal(100.0, 15.0, k)
    return b + effect + rng.normal(0.0, spread, k), b


def test_interval_test_and_effect_size_are_scipys():
    a, b = _pairs(-10.0, 2.0)
    c = paired_comparison(a, b, "lower", margin=0.05)
    d = a - b
    ci = stats.bootstrap((d,), np.median, method="percentile", n_resamples=9999,
                         rng=np.random.default_rng(SEED)).confidence_interval
    assert (c.ci_low, c.ci_high) == pytest.approx((ci.low, ci.high), rel=1e-12)
    assert c.ci_low < -10.0 < c.ci_high  # the known effect is inside
    assert c.effect == np.median(d) and c.scale == abs(np.median(b))
    thr = -0.05 * abs(np.median(b))
    assert c.threshold == thr
    assert c.p == pytest.approx(stats.wilcoxon(d - thr, alternative="less").pvalue, rel=1e-12)
    # every difference beyond the margin: the exact one-sided p is 2^-k, the effect size 1
    assert np.all(d < thr) and c.p == pytest.approx(2.0 ** -20, rel=1e-12)
    assert c.rank_biserial == 1.0 and c.interval == "holds"


def test_rank_biserial_is_kerbys_simple_difference():
    # x = d - thr: ranks of |x| 1..4; the favourable (negative) ranks 1+2+3 = 6, the rest 4
    b = np.zeros(4)
    c = paired_comparison(np.array([-1.0, -2.0, -3.0, 4.0]), b, "lower", margin=0.0)
    assert c.rank_biserial == pytest.approx((6 - 4) / 10)
    c = paired_comparison(np.array([-1.0, -2.0, -3.0, 4.0]), b, "higher", margin=0.0)
    assert c.rank_biserial == pytest.approx(-(6 - 4) / 10)


def test_holm_is_the_step_down_bonferroni():
    assert holm([0.01, 0.04, 0.03, 0.005]) == pytest.approx([0.03, 0.06, 0.06, 0.02])
    rng = np.random.default_rng(4)
    for _ in range(50):
        p = rng.uniform(0, 0.2, rng.integers(1, 9))
        m = p.size
        want = np.empty(m)  # the definition, one p at a time
        order = np.argsort(p, kind="stable")
        for i, k in enumerate(order):
            want[k] = max(min(1.0, (m - j) * p[order[j]]) for j in range(i + 1))
        assert holm(p) == pytest.approx(want, rel=1e-12)
    got = holm([0.01, np.nan, 0.02])
    assert np.isnan(got[1]) and got[[0, 2]] == pytest.approx([0.02, 0.02])


def test_interval_verdict_reads_the_margin_on_the_claimed_side():
    assert interval_verdict(-9.0, -6.0, -5.0, "lower") == "holds"
    assert interval_verdict(-6.0, -4.0, -5.0, "lower") == "undecided"
    assert interval_verdict(-4.0, 3.0, -5.0, "lower") == "does not hold"
    assert interval_verdict(6.0, 9.0, 5.0, "higher") == "holds"
    assert interval_verdict(4.0, 6.0, 5.0, "higher") == "undecided"
    assert interval_verdict(-1.0, 4.0, 5.0, "higher") == "does not hold"
    assert interval_verdict(math.nan, 1.0, 0.0, "lower") == "undecided"


def _study(effects, spread, formation=None, k=16, seed=0):
    """A table of runs: per condition, the claimed effect (relative, tau < 0 against
    tau > 0) on every deciding metric, per-start noise of ``spread`` (relative)."""
    rng = np.random.default_rng(seed)
    rows = []
    for cond, eff in effects.items():
        for s in range(k):
            base = rng.normal(100.0, 20.0)
            for tau in (-0.2, -0.1, 0.0, 0.1, 0.2):
                side = -1 if tau < 0 else (1 if tau > 0 else 0)
                r = {"cond": cond, "tau": tau, "sample": s}
                for c in CLAIMS:
                    for m in c.deciding:
                        sign = -1 if c.direction == "lower" else 1
                        # tau < 0 differs from tau > 0 by eff (relative, claimed direction)
                        r[m] = base * (1 + (side < 0) * sign * eff) * (
                            1 + rng.normal(0, spread)) if side else base
                r["final_error"] = (formation or {}).get(cond, 0.2) if side < 0 else 0.2
                r["window_rms_error"] = r["final_error"]
                rows.append(r)
    return pd.DataFrame(rows)


def test_a_verdict_flips_to_undecided_when_the_effect_is_below_the_spread():
    table = _study({"clear": 0.30, "buried": 0.10, "opposite": -0.30}, spread=0.02)
    noisy = _study({"clear": 0.30, "buried": 0.10, "opposite": -0.30}, spread=0.40)
    got = {v.group[0]: v for v in evaluate_paired(table, by=("cond",)) if v.claim.number == 2}
    assert got["clear"].verdict == "holds"
    assert got["opposite"].verdict == "does not hold"
    # 10 % against the 5 % margin, 2 % spread: the interval is beyond the margin
    assert got["buried"].verdict == "holds"
    assert got["buried"].comparisons[0][1].ci_high < got["buried"].comparisons[0][1].threshold
    got = {v.group[0]: v for v in evaluate_paired(noisy, by=("cond",)) if v.claim.number == 2}
    x = got["buried"].comparisons[0][1]
    # the same effect below a 40 % spread: the interval straddles the margin
    assert got["buried"].verdict == "undecided" and x.ci_low < x.threshold < x.ci_high
    tight = next(v for v in evaluate_paired(table, by=("cond",))
                 if v.claim.number == 2 and v.group == ("buried",)).comparisons[0][1]
    assert x.ci_high - x.ci_low > 5 * (tight.ci_high - tight.ci_low)


def test_holm_across_the_claims_and_conditions_of_one_study():
    table = _study({"a": 0.3, "b": 0.04, "c": 0.1}, spread=0.1, k=10)
    vs = evaluate_paired(table, by=("cond",))
    assert len(vs) == 3 * len(CLAIMS)
    p = np.array([v.p for v in vs])
    assert np.array([v.p_holm for v in vs]) == pytest.approx(holm(p), rel=1e-12)
    # a claim's p is the largest of its deciding metrics' (claim 3 has two)
    v3 = next(v for v in vs if v.claim.number == 3)
    assert v3.p == max(x.p for _, x in v3.comparisons) and len(v3.comparisons) == 2
    for v in vs:  # a holding claim passed the corrected test
        assert not v.holds or v.p_holm < 0.05


def test_guarded_claims_say_when_the_formation_is_worse():
    table = _study({"same": 0.3, "worse": 0.3, "better": 0.3}, spread=0.02,
                   formation={"same": 0.25, "worse": 2.0, "better": 0.01})
    got = {(v.group[0], v.claim.number): v for v in evaluate_paired(table, by=("cond",))}
    assert got["same", 2].verdict == "holds" and got["same", 2].formation == "comparable"
    assert got["worse", 1].verdict == "holds, at a worse formation"
    assert got["worse", 2].verdict == "holds, at a worse formation"
    assert got["worse", 2].formation == "tau<0 worse"
    assert got["worse", 2].formation_ratio == pytest.approx(10.0)
    # 0.01 m against 0.2 m: both below the 1 m threshold, so both form: comparable
    assert got["better", 2].verdict == "holds" and got["better", 2].formation == "comparable"
    # claims 3 and 4 are not about effort or smoothness: no guard
    assert got["worse", 3].verdict == "holds" and got["worse", 3].formation == ""
    fine = {(v.group[0], v.claim.number): v
            for v in evaluate_paired(table, by=("cond",), threshold=0.1)}
    assert fine["better", 2].formation == "tau<0 better" and fine["better", 2].verdict == "holds"
    # below the convergence threshold both form: comparable whatever the ratio
    loose = evaluate_paired(table, by=("cond",), threshold=5.0)
    assert all(v.formation in ("comparable", "") for v in loose)


def test_never_converged_counts_at_the_horizon():
    table = _study({"x": 0.3}, spread=0.02, k=12)
    ct = table["convergence_time"].to_numpy().copy()
    neg = (table["tau"] < 0).to_numpy()
    ct[neg & (table["sample"] < 3).to_numpy()] = np.nan        # tau < 0 never forms there
    ct[(table["sample"] == 5).to_numpy() & (table["tau"] != 0).to_numpy()] = np.nan  # neither
    table["convergence_time"] = ct
    v = next(v for v in evaluate_paired(table, by=("cond",), horizon=1000.0)
             if v.claim.number == 4)
    x = v.comparisons[0][1]
    assert x.pairs == 11  # the start where neither side formed is left out
    assert v.verdict == "holds"
    v = next(v for v in evaluate_paired(table, by=("cond",)) if v.claim.number == 4)
    assert v.verdict == "undecided"  # an infinite difference: no interval


def test_the_test_is_beyond_the_margin_not_beyond_zero():
    # every start 4 % lower: beyond 0 but not beyond the 5 % margin
    rng = np.random.default_rng(7)
    b = rng.normal(100.0, 10.0, 15)
    a = b * 0.96 + rng.normal(0.0, 0.05, 15)
    c = paired_comparison(a, b, "lower", margin=0.05)
    thr = -0.05 * abs(np.median(b))
    assert c.p == pytest.approx(stats.wilcoxon(a - b - thr, alternative="less").pvalue)
    assert c.p > 0.5 and stats.wilcoxon(a - b, alternative="less").pvalue < 1e-4
    assert c.interval == "does not hold" and c.rank_biserial < 0
    assert paired_comparison(a, b, "lower", margin=0.0).interval == "holds"
