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
    """

    number: int
    short: str
    statement: str
    deciding: tuple
    direction: str
    supporting: tuple = ()


CLAIMS = (
    Claim(1, "smoother trajectories",
          "tau < 0 generates smooth UAV trajectories causing less ripples in the multi-agent "
          "dynamics", ("smoothness",), "lower"),
    Claim(2, "less control effort",
          "tau < 0 requires low control effort to accomplish the formation task",
          ("effort",), "lower", ("peak_dv", "peak_dphi", "effort_dv", "effort_dphi",
                                 "time_on_bound")),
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
