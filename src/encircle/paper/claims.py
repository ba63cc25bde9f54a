"""The paper's claims turned into measured verdicts.

The paper states its results only as pictures. Its discussion claims that ``tau < 0``
("proper" powers), compared with ``tau > 0``:

1. gives smoother trajectories with fewer ripples,
2. needs less control effort,
3. makes the rises and valleys of ``lambda_2(t)`` less stiff,

at the price of

4. slower convergence.

Each claim is decided by metrics of :func:`encircle.measure.metrics.metrics` (see
:data:`CLAIMS`), with one rule, stated in :data:`RULE`: per initial set, the mean of a
deciding metric over ``tau in {-0.2, -0.1}`` must beat its mean over ``tau in {0.1, 0.2}``
by a relative margin (default 5 %), in the claimed direction; a claim holds when that is
true for every deciding metric in every set. ``tau = 0`` (the linear law) is reported but
does not decide. A NaN convergence time (never converged) counts as infinitely slow.

Over random starts the verdict is paired and interval-valued (:func:`evaluate_paired`, rule
:data:`PAIRED_RULE`): per start, the mean of a deciding metric over the ``tau < 0`` against
its mean over the ``tau > 0``, the median of those paired differences with a bootstrap
interval, a one-sided Wilcoxon signed-rank test beyond the margin, Holm's correction across
the claims and conditions of one study, the rank-biserial effect size
(:mod:`encircle.measure.paired`). A claim about effort or smoothness is guarded: beside it,
whether both sides reach comparable formations (:data:`FORMATION_FACTOR`); when the
``tau < 0`` side's is worse, the verdict is "holds, at a worse formation". Beside the effort
claim, the effort spent until the formation is reached (``effort_to_formation``) is compared
the same way (:attr:`PairedVerdict.at_formation`): the two sides at equal formation quality,
shown, not deciding.

The proof's key step is checked the same way (:func:`residual_terms`,
:func:`residual_summary`): the size of the residual ``r_s`` against the homogeneous part
``F`` of the error dynamics (``eqn:NLerrSP``), which the paper asserts is negligible, and
the true ``||(L_n + B_n)^-1||`` against the paper's bound 1 (``eqn:normMat``).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field

import numpy as np

from encircle.measure.metrics import METRIC_DOCS
from encircle.measure.paired import ALPHA, CONFIDENCE, holm, paired_comparison

__all__ = [
    "Claim",
    "CLAIMS",
    "RULE",
    "rule_text",
    "metric_doc",
    "MetricComparison",
    "Verdict",
    "run_label",
    "metrics_table",
    "evaluate",
    "residual_terms",
    "residual_summary",
    "RESIDUAL_NEGLIGIBLE",
    "F_FLOOR",
    "table_markdown",
    "verdicts_markdown",
    "residual_markdown",
    "claims_csv_frame",
    "PAIRED_RULE",
    "paired_rule_text",
    "FORMATION_FACTOR",
    "FORMATION_METRICS",
    "PairedVerdict",
    "side_values",
    "formation_guard",
    "evaluate_paired",
    "paired_markdown",
]


@dataclass(frozen=True)
class Claim:
    """One of the paper's claims and the metrics that decide it.

    Its verdict comes from the deciding metrics alone; the supporting ones are reported
    beside it.

    Attributes
    ----------
    number : int
        1-4, the paper's order.
    statement : str
        The claim, as the paper words it (Discussion).
    deciding : tuple of str
        Metrics (keys of :data:`~encircle.measure.metrics.METRIC_DOCS`) that must all agree.
    direction : {"lower", "higher"}
        What the claim says of ``tau < 0`` against ``tau > 0`` for the deciding metrics.
    supporting : tuple of str
        Metrics shown beside the deciding ones, not deciding.
    guarded : bool
        A claim about effort or smoothness: its paired verdict says whether the formations
        compare (:func:`formation_guard`).
    at_formation : str
        A metric measuring the claim's quantity at the same formation quality (e.g.
        ``effort_to_formation``): its paired comparison is reported beside the paired
        verdict (:attr:`PairedVerdict.at_formation`), not deciding; empty for none.
    """

    number: int
    short: str
    statement: str
    deciding: tuple
    direction: str
    supporting: tuple = ()
    #: a claim about effort or smoothness: its verdict says whether the formations compare
    guarded: bool = False
    #: the claim's quantity at equal formation quality, compared beside the paired verdict
    at_formation: str = ""


CLAIMS = (
    Claim(1, "smoother trajectories",
          "tau < 0 generates smooth UAV trajectories causing less ripples in the multi-agent "
          "dynamics", ("smoothness",), "lower", guarded=True),
    Claim(2, "less control effort",
          "tau < 0 requires low control effort to accomplish the formation task",
          ("effort",), "lower", ("peak_dv", "peak_dphi", "effort_dv", "effort_dphi",
                                 "time_on_bound", "effort_to_formation"), guarded=True,
          at_formation="effort_to_formation"),
    Claim(3, "less stiff lambda_2(t)",
          "tau < 0 reduces the stiffness of the rises and valleys in the time-varying "
          "connectivity profile", ("lambda2_tv", "lambda2_max_rate"), "lower",
          ("lambda2_min",)),
    Claim(4, "slower convergence",
          "the only disadvantage of tau < 0 is a comparatively slower convergence than that "
          "of tau > 0", ("convergence_time",), "higher"),
)

def rule_text(margin=0.05) -> str:
    """The decision rule of :func:`evaluate`, in words (printed in claims.md and the report)."""
    return ("Per initial set, compare the mean of each deciding metric over tau in "
            "{-0.2, -0.1} (tau < 0) with its mean over tau in {0.1, 0.2} (tau > 0). The claim "
            "holds in a set when the tau < 0 mean is better than the tau > 0 mean, in the "
            f"claimed direction, by at least {margin:.0%} of the tau > 0 mean, for every "
            "deciding metric; the claim holds when it holds in both sets. tau = 0 is shown "
            "but does not decide. 'All pairs' says whether every tau < 0 run beats every "
            "tau > 0 run (a stricter reading, shown, not deciding).")


#: the decision rule with the default margin
RULE = rule_text()


@dataclass(frozen=True)
class MetricComparison:
    """One deciding or supporting metric in one set."""

    metric: str
    set: str
    neg_mean: float
    pos_mean: float
    neg_values: tuple
    pos_values: tuple
    direction: str
    margin: float

    @property
    def relative_difference(self) -> float:
        """``(neg_mean - pos_mean) / |pos_mean|`` (negative: tau < 0 is lower)."""
        if not np.isfinite(self.pos_mean) or self.pos_mean == 0:
            return math.nan
        return (self.neg_mean - self.pos_mean) / abs(self.pos_mean)

    @property
    def holds(self) -> bool:
        """Whether tau < 0 is better by at least ``margin`` in the claimed direction."""
        neg, pos = self.neg_mean, self.pos_mean
        if math.isnan(neg) or math.isnan(pos):
            return False
        if math.isinf(neg) and math.isinf(pos):  # neither ever gets there: undecided
            return False
        if self.direction == "lower":
            return neg <= pos - self.margin * abs(pos)
        if math.isinf(neg):
            return True
        return neg >= pos + self.margin * abs(pos)

    @property
    def all_pairs(self) -> bool:
        """Whether every tau < 0 value beats every tau > 0 value (not deciding)."""
        if self.direction == "lower":
            return max(self.neg_values) < min(self.pos_values)
        return min(self.neg_values) > max(self.pos_values)


@dataclass(frozen=True)
class Verdict:
    """The measured verdict on one claim."""

    claim: Claim
    holds: bool
    deciding: tuple           # of MetricComparison
    supporting: tuple = ()    # of MetricComparison
    margin: float = 0.05
    notes: tuple = field(default_factory=tuple)

    @property
    def number(self) -> int:
        return self.claim.number

    @property
    def text(self) -> str:
        """``'holds'`` or ``'does not hold'``."""
        return "holds" if self.holds else "does not hold"

    def holds_in(self, set_name) -> bool:
        """Whether every deciding metric holds in ``set_name``."""
        return all(c.holds for c in self.deciding if c.set == set_name)

    def evidence(self, digits=4) -> str:
        """The deciding numbers in one line, e.g.
        ``'A: smoothness 468 vs 3147 (-85%) holds; B: ...'``."""
        parts = []
        for c in self.deciding:
            parts.append(f"set {c.set}: {c.metric} {_fmt(c.neg_mean, digits)} (tau<0) vs "
                         f"{_fmt(c.pos_mean, digits)} (tau>0), {_pct(c.relative_difference)}"
                         f" -> {'holds' if c.holds else 'does not hold'}")
        return "; ".join(parts)


def _fmt(x, digits=4) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "NaN"
    if isinstance(x, float) and math.isinf(x):
        return "never"
    return f"{x:.{digits}g}"


def _pct(x) -> str:
    return "n/a" if not np.isfinite(x) else f"{x:+.0%}"


# --------------------------------------------------------------------------------------
# Tables
# --------------------------------------------------------------------------------------

_NAME = re.compile(r"^\s*([A-Za-z0-9_]+)\s+tau\s*=")


def run_label(result) -> str:
    """The initial-set label of a paper run (``"A"`` for name ``"A tau=-0.2"``), else the
    run's name."""
    name = str(result.params.get("name", ""))
    m = _NAME.match(name)
    return m.group(1) if m else name


def metrics_table(results, sets=None, reading=None, threshold=1.0):
    """One row per run: ``set``, ``tau`` (and ``reading``) then :meth:`Result.metrics`.

    Parameters
    ----------
    results : sequence of Result
    sets : sequence of str, optional
        The set of each run (default: parsed from the run's name, :func:`run_label`).
    reading : str, optional
        A value for a ``reading`` column (e.g. the target manoeuvre's reading).
    threshold : float
        Convergence threshold in metres passed to :meth:`Result.metrics`.

    Returns
    -------
    pandas.DataFrame
    """
    import pandas as pd

    results = list(results)
    if sets is None:
        sets = [run_label(r) for r in results]
    rows = []
    for s, r in zip(sets, results):
        row = {"set": s, "tau": float(r.params.get("tau", math.nan))}
        if reading is not None:
            row["reading"] = reading
        row.update(r.metrics(threshold=threshold))
        rows.append(row)
    cols = ["set", "tau"] + (["reading"] if reading is not None else [])
    df = pd.DataFrame(rows)
    return df[cols + [c for c in df.columns if c not in cols]]


def _values(sub, metric, taus):
    vals = []
    for tau in taus:
        v = sub.loc[np.isclose(sub["tau"], tau), metric]
        if len(v):
            x = float(v.iloc[0])
            if metric == "convergence_time" and math.isnan(x):
                x = math.inf
            vals.append(x)
    return tuple(vals)


def _compare(table, metric, set_name, direction, negative, positive, margin):
    sub = table[table["set"] == set_name]
    neg = _values(sub, metric, negative)
    pos = _values(sub, metric, positive)
    return MetricComparison(metric=metric, set=set_name,
                            neg_mean=float(np.mean(neg)) if neg else math.nan,
                            pos_mean=float(np.mean(pos)) if pos else math.nan,
                            neg_values=neg, pos_values=pos, direction=direction,
                            margin=margin)


def evaluate(table, claims=CLAIMS, negative=(-0.2, -0.1), positive=(0.1, 0.2),
             margin=0.05) -> list:
    """Verdicts on ``claims`` from a :func:`metrics_table` (rule: :data:`RULE`).

    Parameters
    ----------
    table : pandas.DataFrame
        Columns ``set``, ``tau`` and the metrics.
    negative, positive : sequence of float
        The taus compared.
    margin : float
        Relative margin the tau < 0 mean must win by, ``>= 0``.

    Returns
    -------
    list of Verdict, in the order of ``claims``.
    """
    sets = list(dict.fromkeys(table["set"].tolist()))
    out = []
    for c in claims:
        dec = tuple(_compare(table, m, s, c.direction, negative, positive, margin)
                    for m in c.deciding for s in sets)
        sup = tuple(_compare(table, m, s, c.direction, negative, positive, margin)
                    for m in c.supporting for s in sets)
        holds = bool(dec) and all(x.holds for x in dec)
        out.append(Verdict(claim=c, holds=holds, deciding=dec, supporting=sup, margin=margin))
    return out


# --------------------------------------------------------------------------------------
# Paired, interval-valued verdicts over random starts
# --------------------------------------------------------------------------------------

#: two sides reach comparable formations when, for each of :data:`FORMATION_METRICS`, the
#: worse side's median over the starts is within this factor of the better side's (or both
#: are below the convergence threshold)
FORMATION_FACTOR = 1.5
#: the formation qualities the guard compares
FORMATION_METRICS = ("final_error", "window_rms_error")


def paired_rule_text(margin=0.05, alpha=ALPHA, confidence=CONFIDENCE,
                     factor=FORMATION_FACTOR) -> str:
    """The decision rule of :func:`evaluate_paired`, in words."""
    return ("Per condition and start, the mean of each deciding metric over the study's "
            "tau < 0 is paired with its mean over its tau > 0 (a start that never converged "
            "counts as converging at the horizon; a start that never converged on either "
            "side is left out). The effect is the median of the paired differences, with a "
            f"{confidence:.0%} bootstrap interval (percentile method); the practical margin "
            f"is {margin:.0%} of the tau > 0 median. A deciding metric holds when its "
            "interval lies wholly beyond the margin in the claimed direction, does not hold "
            "when it lies wholly on the other side, and is undecided when it straddles it. "
            "The p-value is the one-sided Wilcoxon signed-rank test of the differences "
            "beyond the margin (the largest of the deciding metrics'), Holm-adjusted across "
            "every claim and condition of the study; the rank-biserial correlation is the "
            "effect size (+1: every start beyond the margin). A claim holds when every "
            f"deciding metric holds and its adjusted p-value is below {alpha:g}; it does not "
            "hold when one deciding metric does not; otherwise it is undecided. A claim on "
            "effort or smoothness also compares the formations: comparable when the final "
            "and the windowed formation errors' medians are within a factor "
            f"{factor:g} of each other (or both below the convergence threshold); "
            "otherwise a holding claim whose tau < 0 side forms worse is 'holds, at a worse "
            "formation'. Beside the effort claim, the effort spent until the formation is "
            "reached (effort_to_formation) is compared the same way over the starts that "
            "form on both sides: shown, not deciding.")


#: the paired rule with the default margin
PAIRED_RULE = paired_rule_text()


@dataclass(frozen=True)
class PairedVerdict:
    """The paired verdict on one claim in one group (condition) of a study.

    Attributes
    ----------
    claim : Claim
    group : tuple
        The group's key (e.g. ``(axis, value)``).
    verdict : str
        ``"holds"``, ``"holds, at a worse formation"``, ``"does not hold"`` or
        ``"undecided"``.
    comparisons : tuple of (metric, PairedComparison)
        One per deciding metric.
    p : float
        The claim's p-value: the largest of its deciding metrics' (all must hold).
    p_holm : float
        ``p`` Holm-adjusted across the claims and groups evaluated together.
    formation : str
        ``"comparable"``, ``"tau<0 worse"``, ``"tau<0 better"``, or ``""`` (not a guarded
        claim).
    formation_ratio : float
        The largest ratio, tau < 0 over tau > 0, of the :data:`FORMATION_METRICS` medians.
    at_formation : tuple
        ``(metric, PairedComparison)`` of the claim's :attr:`Claim.at_formation` metric
        (the same rule, over the starts that form on both sides; not deciding, not in the
        Holm family), or ``()``.
    """

    claim: Claim
    group: tuple
    verdict: str
    comparisons: tuple
    p: float
    p_holm: float
    formation: str = ""
    formation_ratio: float = math.nan
    at_formation: tuple = ()

    @property
    def binding(self) -> tuple:
        """``(metric, PairedComparison)`` of the deciding metric with the largest p-value."""
        return max(self.comparisons, key=lambda mc: -1.0 if math.isnan(mc[1].p) else mc[1].p)

    @property
    def holds(self) -> bool:
        return self.verdict.startswith("holds")


def side_values(sub, metric, taus, horizon=None):
    """Per start, the mean of ``metric`` over ``taus``: ``(samples (k,), values (k,),
    never (k,) bool)`` from a table with columns ``tau``, ``sample`` and ``metric``.

    A start without a run at every one of ``taus`` is NaN. For ``convergence_time`` a NaN
    (never converged) counts as ``horizon`` (inf if None), and ``never`` says that every tau
    of the start never converged."""
    import pandas as pd

    cols = []
    for tau in taus:
        g = sub[np.isclose(sub["tau"], tau)]
        cols.append(pd.Series(g[metric].to_numpy(float), index=g["sample"].to_numpy()))
    if not cols:
        return np.array([]), np.array([]), np.array([], dtype=bool)
    wide = pd.concat(cols, axis=1, join="outer")
    x = wide.to_numpy(float)
    never = np.zeros(len(wide), dtype=bool)
    if metric == "convergence_time":
        missing = ~wide.notna().to_numpy() & np.stack(
            [wide.index.isin(c.index) for c in cols], axis=1)
        never = missing.all(axis=1)
        x = np.where(missing, math.inf if horizon is None else float(horizon), x)
    present = np.stack([wide.index.isin(c.index) for c in cols], axis=1).all(axis=1)
    vals = np.where(present, x.mean(axis=1) if x.size else np.nan, np.nan)
    return wide.index.to_numpy(), vals, never


def _paired_sides(sub, metric, negative, positive, horizon):
    """The paired per-start values of the two sides, over the common starts."""
    sn, vn, nn = side_values(sub, metric, negative, horizon)
    sp, vp, np_ = side_values(sub, metric, positive, horizon)
    common = np.intersect1d(sn, sp)
    a = vn[np.searchsorted(sn, common)] if common.size else np.array([])
    b = vp[np.searchsorted(sp, common)] if common.size else np.array([])
    both_never = (nn[np.searchsorted(sn, common)] & np_[np.searchsorted(sp, common)]
                  if common.size else np.array([], dtype=bool))
    a = np.where(both_never, np.nan, a)  # no side ever got there: no information
    return a, b


def formation_guard(sub, negative, positive, factor=FORMATION_FACTOR, threshold=1.0) -> tuple:
    """``(formation, ratio)`` of two sides (:class:`PairedVerdict`): comparable when, for
    each of :data:`FORMATION_METRICS` present, ``max <= factor * min`` of the two sides'
    medians over the starts, or both below ``threshold``."""
    verdict, worst = "comparable", math.nan
    worse = better = False
    for m in FORMATION_METRICS:
        if m not in sub:
            continue
        a, b = _paired_sides(sub, m, negative, positive, None)
        ok = ~(np.isnan(a) | np.isnan(b))
        if not ok.any():
            continue
        qa, qb = float(np.median(a[ok])), float(np.median(b[ok]))
        ratio = qa / qb if qb > 0 else (math.inf if qa > 0 else 1.0)
        worst = ratio if math.isnan(worst) else max(worst, ratio)
        if max(qa, qb) < threshold or max(qa, qb) <= factor * min(qa, qb):
            continue
        worse |= qa > qb
        better |= qa < qb
    if worse:
        verdict = "tau<0 worse"
    elif better:
        verdict = "tau<0 better"
    return verdict, worst


def evaluate_paired(table, claims=CLAIMS, negative=(-0.2, -0.1), positive=(0.1, 0.2),
                    margin=0.05, by=("set",), horizon=None, alpha=ALPHA,
                    factor=FORMATION_FACTOR, threshold=1.0, **kwargs) -> list:
    """Paired verdicts (:data:`PAIRED_RULE`) on ``claims`` for every group of ``table``.

    Parameters
    ----------
    table : pandas.DataFrame
        One row per run: the ``by`` columns, ``tau``, ``sample`` (the start, shared by the
        taus) and the metrics.
    negative, positive : sequence of float
        The taus of the two sides.
    margin : float
        Relative practical margin, ``>= 0``.
    by : sequence of str
        The columns that name a group (a condition).
    horizon : float or dict, optional
        The runs' horizon, s: what a never-converged start counts as (a dict: group key ->
        horizon; None: infinite, and such a start leaves its pair undecided).
    alpha : float
        Family-wise error rate of the Holm-adjusted p-values.
    factor, threshold : float
        The formation guard (:func:`formation_guard`).
    **kwargs
        Passed to :func:`encircle.measure.paired.paired_comparison` (``confidence``,
        ``resamples``, ``seed``).

    Returns
    -------
    list of PairedVerdict, group by group in the table's order, claims in ``claims`` order.
    """
    by = list(by)
    pending = []
    for key, sub in table.groupby(by, sort=False):
        key = key if isinstance(key, tuple) else (key,)
        for c in claims:
            h = horizon.get(key) if isinstance(horizon, dict) else horizon
            comps = tuple((m, paired_comparison(*_paired_sides(sub, m, negative, positive, h),
                                                c.direction, margin, **kwargs))
                          for m in c.deciding)
            p = max((x.p for _, x in comps), default=math.nan)
            if any(math.isnan(x.p) for _, x in comps):
                p = math.nan
            guard = formation_guard(sub, negative, positive, factor, threshold) if c.guarded                 else ("", math.nan)
            at = ((c.at_formation, paired_comparison(
                *_paired_sides(sub, c.at_formation, negative, positive, h), c.direction,
                margin, **kwargs)) if c.at_formation and c.at_formation in sub else ())
            pending.append((c, key, comps, p, guard, at))
    adjusted = holm([x[3] for x in pending]) if pending else []
    out = []
    for (c, key, comps, p, guard, at), q in zip(pending, adjusted):
        each = [x.interval for _, x in comps]
        if "does not hold" in each:
            verdict = "does not hold"
        elif each and all(e == "holds" for e in each) and q < alpha:
            verdict = "holds, at a worse formation" if guard[0] == "tau<0 worse" else "holds"
        else:
            verdict = "undecided"
        out.append(PairedVerdict(claim=c, group=key, verdict=verdict, comparisons=comps, p=p,
                                 p_holm=float(q), formation=guard[0],
                                 formation_ratio=guard[1], at_formation=at))
    return out


def paired_markdown(verdicts, digits=3) -> str:
    """Paired verdicts as a Markdown table: the interval and the p-values beside each."""
    rows = []
    for v in verdicts:
        for m, x in v.comparisons:
            rel = x.relative
            rows.append([" / ".join(str(g) for g in v.group), f"{v.claim.number}. {v.claim.short}",
                         f"**{v.verdict}**", m, x.pairs, _fmt(x.effect, digits),
                         f"[{_fmt(x.ci_low, digits)}, {_fmt(x.ci_high, digits)}]",
                         f"{_pct(rel[0])} [{_pct(rel[1])}, {_pct(rel[2])}]",
                         _fmt(x.p, 2), _fmt(v.p_holm, 2), _fmt(x.rank_biserial, 2),
                         v.formation or "-"])
        if v.at_formation:  # the claim's quantity at equal formation quality, not deciding
            m, x = v.at_formation
            rel = x.relative
            rows.append(["", "", f"(beside: {x.interval})", m, x.pairs, _fmt(x.effect, digits),
                         f"[{_fmt(x.ci_low, digits)}, {_fmt(x.ci_high, digits)}]",
                         f"{_pct(rel[0])} [{_pct(rel[1])}, {_pct(rel[2])}]",
                         _fmt(x.p, 2), "-", _fmt(x.rank_biserial, 2), "-"])
    head = ["condition", "claim", "verdict", "deciding metric", "starts", "median difference",
            "95% interval", "relative", "p", "p (Holm)", "rank-biserial", "formations"]
    return _md_table(head, rows)


# --------------------------------------------------------------------------------------
# The proof's key step
# --------------------------------------------------------------------------------------

#: the residual counts as negligible when ``||r_s|| <= RESIDUAL_NEGLIGIBLE * ||F||``
RESIDUAL_NEGLIGIBLE = 0.1
#: ``||F||`` below this fraction of its maximum over the run is itself negligible (after
#: finite-time convergence both are ~0 and their ratio is noise)
F_FLOOR = 1e-3


def residual_terms(result, f_floor=F_FLOOR) -> dict:
    """Proof terms of Theorem 1 along a run (``eqn:errDynmFin``, ``eqn:NLerrSP``).

    Wraps :func:`encircle.paper.analysis.proof_terms_series` for a Result: ``ph_f = p_i - P_i``,
    ``ph_t = p_t``, velocities from speeds and headings, ``A_n``, ``b_n`` from the graph
    weights (``eqn:adj``, ``eqn:LaplSep``).

    Returns
    -------
    dict
        ``t`` (T,), ``F_norm`` (T,) = ``||k1 sig(e_p)^a1 + k2 sig(e_p')^a2||`` (the z2 row
        of F), ``r_s_norm`` (T,), ``ratio`` (T,) = ``r_s_norm / F_norm`` where
        ``F_norm > f_floor * max F_norm`` else NaN, ``inv_norm`` (T,) =
        ``||(L_n+B_n)^-1||_2``, ``paper_bound`` = 1.0, ``alpha1``, ``alpha2``.
    """
    from encircle.paper.analysis import proof_terms_series
    from encircle.model.graph import weights

    p = result.params
    n = result.n
    vel = result.speeds[..., None] * np.stack([np.cos(result.headings),
                                               np.sin(result.headings)], axis=-1)
    W = weights(result.positions, p["R"], p["sigma"])
    out = proof_terms_series(result.positions[:, :n] - result.offsets, result.positions[:, n],
                             vel[:, :n], vel[:, n], W[:, :n, :n], W[:, :n, n],
                             p["k1"], p["k2"], p["tau"])
    F = out["F_norm"]
    live = F > f_floor * (F.max() if F.size and F.max() > 0 else 1.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(live, out["r_s_norm"] / np.where(live, F, 1.0), np.nan)
    return {"t": result.t, "F_norm": F, "r_s_norm": out["r_s_norm"], "ratio": ratio,
            "inv_norm": out["inv_norm"], "paper_bound": out["paper_bound"],
            "alpha1": out["alpha1"], "alpha2": out["alpha2"], "f_floor": f_floor}


def residual_summary(result, terms=None, negligible=RESIDUAL_NEGLIGIBLE) -> dict:
    """Scalars of :func:`residual_terms` for one run.

    Returns
    -------
    dict
        ``ratio_median``, ``ratio_p95``, ``ratio_max`` (over samples where F is not
        negligible), ``t_ratio_max``, ``frac_above`` (fraction of those samples with
        ratio > ``negligible``), ``residual_negligible`` (bool: ratio_max <= negligible),
        ``inv_norm_min``, ``inv_norm_max``, ``inv_norm_final``, ``paper_bound_holds``
        (bool: inv_norm_max <= 1).
    """
    d = terms if terms is not None else residual_terms(result)
    r = d["ratio"]
    ok = np.isfinite(r)
    inv = d["inv_norm"]
    if ok.any():
        rr = r[ok]
        kmax = int(np.flatnonzero(ok)[np.argmax(rr)])
        stats = {"ratio_median": float(np.median(rr)), "ratio_p95": float(np.percentile(rr, 95)),
                 "ratio_max": float(rr.max()), "t_ratio_max": float(d["t"][kmax]),
                 "frac_above": float(np.mean(rr > negligible))}
    else:
        stats = {"ratio_median": math.nan, "ratio_p95": math.nan, "ratio_max": math.nan,
                 "t_ratio_max": math.nan, "frac_above": math.nan}
    stats["residual_negligible"] = bool(ok.any() and stats["ratio_max"] <= negligible)
    stats.update(inv_norm_min=float(np.nanmin(inv)), inv_norm_max=float(np.nanmax(inv)),
                 inv_norm_final=float(inv[-1]),
                 paper_bound_holds=bool(np.nanmax(inv) <= d["paper_bound"]))
    return stats


# --------------------------------------------------------------------------------------
# Text output
# --------------------------------------------------------------------------------------

def _md_table(header, rows) -> str:
    lines = ["| " + " | ".join(header) + " |",
             "|" + "|".join("---:" if k else ":---" for k in range(len(header))) + "|"]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def table_markdown(table, digits=4) -> str:
    """The metrics table as a Markdown table (columns that are NaN for every run, such as
    the observer metrics of runs without an observer, are left out)."""
    cols = [c for c in table.columns if not (table[c].dtype.kind == "f" and table[c].isna().all())]
    rows = []
    for _, r in table.iterrows():
        rows.append([_fmt(r[c], digits) if isinstance(r[c], (float, np.floating)) else r[c]
                     for c in cols])
    return _md_table(cols, rows)


def verdicts_markdown(verdicts, digits=4) -> str:
    """The verdicts with their deciding and supporting numbers, as Markdown."""
    rows = []
    for v in verdicts:
        for c in v.deciding:
            first = c is v.deciding[0]
            rows.append([f"{v.number}. {v.claim.short}" if first else "",
                         f"**{v.text}**" if first else "", c.set, f"{c.metric} ({'lower' if c.direction == 'lower' else 'higher'})",
                         _fmt(c.neg_mean, digits), _fmt(c.pos_mean, digits),
                         _pct(c.relative_difference), "yes" if c.holds else "no",
                         "yes" if c.all_pairs else "no"])
    head = ["claim", "verdict", "set", "deciding metric (tau<0 should be)", "mean tau<0",
            "mean tau>0", "difference", "holds in set", "all pairs"]
    out = [_md_table(head, rows), ""]
    sup = []
    for v in verdicts:
        for c in v.supporting:
            sup.append([f"{v.number}", c.set, c.metric, _fmt(c.neg_mean, digits),
                        _fmt(c.pos_mean, digits), _pct(c.relative_difference)])
    if sup:
        out += ["Supporting metrics (shown, not deciding):", "",
                _md_table(["claim", "set", "metric", "mean tau<0", "mean tau>0", "difference"],
                          sup)]
    return "\n".join(out)


def residual_markdown(rows, digits=3) -> str:
    """Per-run residual summaries ``[(set, tau, summary), ...]`` as Markdown."""
    head = ["set", "tau", "median r_s/F", "95th pct r_s/F", "max r_s/F", "at t (s)",
            f"time share r_s/F > {RESIDUAL_NEGLIGIBLE:g}", "min ||(L_n+B_n)^-1||",
            "max ||(L_n+B_n)^-1||", "paper's bound 1 holds"]
    body = []
    for s, tau, d in rows:
        body.append([s, f"{tau:+g}", _fmt(d["ratio_median"], digits), _fmt(d["ratio_p95"], digits),
                     _fmt(d["ratio_max"], digits), _fmt(d["t_ratio_max"], 3),
                     f"{d['frac_above']:.0%}" if np.isfinite(d["frac_above"]) else "n/a",
                     _fmt(d["inv_norm_min"], digits), _fmt(d["inv_norm_max"], digits),
                     "yes" if d["paper_bound_holds"] else "no"])
    return _md_table(head, body)


def claims_csv_frame(table, verdicts):
    """``claims.csv``: the metrics rows (``kind = "run"``: ``set``, ``tau`` and every metric of
    :meth:`Result.metrics`), then one row per claim (``kind = "verdict"``): ``claim``,
    ``verdict`` ("holds" / "does not hold"), ``deciding_metrics``, ``direction_for_tau_lt_0``,
    ``margin``, ``holds_in_<set>`` and ``evidence`` (the deciding means in words)."""
    import pandas as pd

    runs = table.copy()
    runs.insert(0, "kind", "run")
    rows = []
    for v in verdicts:
        row = {"kind": "verdict", "claim": f"{v.number}: {v.claim.short}", "verdict": v.text,
               "deciding_metrics": " & ".join(v.claim.deciding),
               "direction_for_tau_lt_0": v.claim.direction, "margin": v.margin}
        for s in dict.fromkeys(c.set for c in v.deciding):
            row[f"holds_in_{s}"] = v.holds_in(s)
        row["evidence"] = v.evidence()
        rows.append(row)
    ver = pd.DataFrame(rows)
    return pd.concat([runs, ver], ignore_index=True, sort=False)


def metric_doc(name) -> str:
    """Glossary entry of a metric."""
    return METRIC_DOCS.get(name, "")
