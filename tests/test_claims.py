"""The paper's claims as measured verdicts (encircle.paper.claims)."""

import math

import numpy as np
import pandas as pd
import pytest

import encircle
from encircle.paper import claims as C
from encircle.paper.scenarios import PAPER_TAUS


def _table(values, metric="smoothness", sets=("A", "B")):
    """A metrics table with one metric: ``values[set] = [v(-0.2), v(-0.1), v(0), v(.1), v(.2)]``."""
    rows = []
    for s in sets:
        for tau, v in zip(PAPER_TAUS, values[s]):
            rows.append({"set": s, "tau": tau, metric: v})
    return pd.DataFrame(rows)


def _one_claim(metric, direction):
    return (C.Claim(9, "test", "test claim", (metric,), direction),)


def test_lower_is_better_holds_in_both_sets():
    t = _table({"A": [1, 2, 99, 10, 20], "B": [3, 4, 0, 30, 40]})
    (v,) = C.evaluate(t, claims=_one_claim("smoothness", "lower"))
    assert v.holds and v.text == "holds"
    a = [c for c in v.deciding if c.set == "A"][0]
    assert a.neg_mean == 1.5 and a.pos_mean == 15.0      # tau = 0 does not count
    assert a.neg_values == (1.0, 2.0) and a.pos_values == (10.0, 20.0)
    assert a.all_pairs
    assert a.relative_difference == pytest.approx(-0.9)


def test_a_claim_must_hold_in_every_set():
    t = _table({"A": [1, 2, 0, 10, 20], "B": [30, 40, 0, 3, 4]})
    (v,) = C.evaluate(t, claims=_one_claim("smoothness", "lower"))
    assert not v.holds and v.text == "does not hold"
    assert v.holds_in("A") and not v.holds_in("B")


def test_margin_makes_a_tiny_difference_not_count():
    t = _table({"A": [9.9, 9.9, 0, 10, 10], "B": [9.9, 9.9, 0, 10, 10]}, metric="effort")
    (strict,) = C.evaluate(t, claims=_one_claim("effort", "lower"), margin=0.05)
    (loose,) = C.evaluate(t, claims=_one_claim("effort", "lower"), margin=0.0)
    assert not strict.holds and loose.holds


def test_higher_direction_and_never_converged_counts_as_slowest():
    t = _table({"A": [14, math.nan, 0, 11, 11], "B": [13, 12, 0, 10, 10]},
               metric="convergence_time")
    (v,) = C.evaluate(t, claims=_one_claim("convergence_time", "higher"))
    assert v.holds
    a = [c for c in v.deciding if c.set == "A"][0]
    assert math.isinf(a.neg_mean)
    t2 = _table({"A": [14, 13, 0, math.nan, 11], "B": [13, 12, 0, 10, 10]},
                metric="convergence_time")
    (v2,) = C.evaluate(t2, claims=_one_claim("convergence_time", "higher"))
    assert not v2.holds


def test_all_pairs_is_stricter_than_the_mean_rule():
    t = _table({"A": [1, 12, 0, 10, 20], "B": [1, 12, 0, 10, 20]})
    (v,) = C.evaluate(t, claims=_one_claim("smoothness", "lower"))
    assert v.holds                                # means 6.5 vs 15
    assert not any(c.all_pairs for c in v.deciding)   # 12 > 10


def test_claims_name_metrics_that_exist():
    from encircle.measure.metrics import METRIC_DOCS

    assert [c.number for c in C.CLAIMS] == [1, 2, 3, 4]
    for c in C.CLAIMS:
        assert c.direction in ("lower", "higher")
        for m in c.deciding + c.supporting:
            assert m in METRIC_DOCS
    assert "5%" in C.rule_text(0.05) and "10%" in C.rule_text(0.1)


@pytest.fixture(scope="module")
def short_runs():
    return encircle.simulate_many(encircle.paper_scenarios(), t_end=30.0)


def test_metrics_table_equals_result_metrics(short_runs):
    table = C.metrics_table(short_runs)
    assert list(table["set"]) == ["A"] * 5 + ["B"] * 5
    assert list(table["tau"]) == list(PAPER_TAUS) * 2
    for (_, row), r in zip(table.iterrows(), short_runs):
        m = r.metrics()
        assert list(table.columns[2:]) == list(m)
        for k, v in m.items():
            assert (math.isnan(v) and math.isnan(row[k])) or row[k] == v


def test_run_label_parses_paper_names(short_runs):
    assert C.run_label(short_runs[0]) == "A"
    assert C.run_label(short_runs[-1]) == "B"


def test_residual_terms_linear_law_has_no_residual(short_runs):
    r0 = short_runs[2]                     # A, tau = 0
    d = C.residual_terms(r0)
    assert d["paper_bound"] == 1.0
    assert np.nanmax(d["ratio"]) < 1e-12
    # the true inverse norm is far above the paper's bound of 1 (NOTES decision 7)
    assert np.all(d["inv_norm"] > 1.0)
    s = C.residual_summary(r0, d)
    assert s["residual_negligible"] and not s["paper_bound_holds"]


def test_residual_terms_fractional_law(short_runs):
    r = short_runs[0]                      # A, tau = -0.2
    d = C.residual_terms(r)
    live = np.isfinite(d["ratio"])
    assert live[0] and not live[-1]        # F vanishes after finite-time convergence
    assert np.all(d["ratio"][live] >= 0)
    s = C.residual_summary(r, d)
    assert 0 < s["ratio_median"] <= s["ratio_p95"] <= s["ratio_max"]
    assert s["inv_norm_min"] <= s["inv_norm_final"] <= s["inv_norm_max"]
    assert 0.0 <= s["frac_above"] <= 1.0


def test_csv_frame_and_markdown(short_runs):
    table = C.metrics_table(short_runs)
    verdicts = C.evaluate(table)
    df = C.claims_csv_frame(table, verdicts)
    assert (df["kind"] == "run").sum() == 10
    ver = df[df["kind"] == "verdict"]
    assert len(ver) == 4
    assert set(ver["verdict"]) <= {"holds", "does not hold"}
    assert all(isinstance(e, str) and "set A" in e and "set B" in e for e in ver["evidence"])
    md = C.verdicts_markdown(verdicts)
    assert md.count("| 1. ") == 1 and "mean tau<0" in md
    assert C.table_markdown(table).count("\n") == 11


def test_never_converging_on_both_sides_decides_nothing():
    """Claim 4 compares convergence times; when neither sign of tau ever converges (both
    infinite) the claim is undecided and does not hold; when only tau < 0 never does, tau < 0
    is slower."""
    import math

    from encircle.paper.claims import MetricComparison

    def cmp(neg, pos):
        return MetricComparison("convergence_time", "A", neg, pos, (neg,), (pos,), "higher",
                                0.05).holds
    assert not cmp(math.inf, math.inf)
    assert cmp(math.inf, 20.0) and not cmp(20.0, math.inf)
    assert cmp(22.0, 20.0) and not cmp(20.5, 20.0)
