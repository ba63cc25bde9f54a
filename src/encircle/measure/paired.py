"""Paired statistics of a comparison over common random starts: an interval, a test, a
correction for many comparisons and an effect size.

A claim such as "tau < 0 needs less effort than tau > 0" is measured on the same starts for
both sides (common random numbers), so each start gives one paired difference ``d_s = a_s -
b_s`` (``a``: the side the claim is about, ``b``: the one it is compared with). From those:

- the **effect** is the median of ``d`` (robust to the heavy tails a few hard starts give),
  with a bootstrap confidence interval of the median (``scipy.stats.bootstrap``, percentile
  method, :data:`RESAMPLES` resamples, a fixed seed so a rerun gives the same interval);
- the **practical margin** is ``margin * |median(b)|``, on the claimed side of 0: the claim
  holds only when the interval lies wholly beyond it (for ``"lower"``: the interval's upper
  end below ``-margin |median(b)|``), does not hold when it lies wholly on the other side, and
  is undecided when it straddles it;
- the **test** is the one-sided Wilcoxon signed-rank test (``scipy.stats.wilcoxon``, exact
  for fewer than 50 pairs without ties) of ``d`` shifted by the margin: H0 "the median of
  ``d`` is not beyond the margin" against the claimed direction;
- the **effect size** is the matched-pairs rank-biserial correlation of the shifted
  differences (Kerby 2014, "The simple difference formula"), signed so that +1 means every
  start beyond the margin in the claimed direction and -1 every start on the other side;
- :func:`holm` adjusts the p-values of the comparisons of one study together (Holm 1979,
  "A simple sequentially rejective multiple test procedure": the step-down Bonferroni).

Pairs with a NaN on either side are not common and are left out.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np

from encircle.errors import check_real

__all__ = ["PairedComparison", "paired_comparison", "holm", "interval_verdict", "CONFIDENCE",
           "RESAMPLES", "ALPHA", "SEED"]

#: the confidence level of the bootstrap interval
CONFIDENCE = 0.95
#: bootstrap resamples per comparison
RESAMPLES = 9999
#: the family-wise error rate the Holm-adjusted p-values are compared with
ALPHA = 0.05
#: the bootstrap's seed (an interval is a pure function of the data)
SEED = 20260101


@dataclass(frozen=True)
class PairedComparison:
    """One paired comparison (module docstring).

    Attributes
    ----------
    direction : {"lower", "higher"}
        What the claim says of ``a`` against ``b``.
    pairs : int
        Common starts (both sides defined).
    effect : float
        Median of ``d = a - b`` (the metric's unit).
    ci_low, ci_high : float
        The bootstrap interval of the median (NaN with fewer than 2 pairs).
    scale : float
        ``|median(b)|``, the reference the margin is relative to.
    margin : float
        The relative practical margin; ``threshold = -margin scale`` (lower) or ``+margin
        scale`` (higher).
    p : float
        One-sided Wilcoxon signed-rank p-value of ``d`` beyond the threshold.
    rank_biserial : float
        Effect size in ``[-1, 1]``, +1: every pair beyond the threshold in the claimed
        direction.
    """

    direction: str
    pairs: int
    effect: float
    ci_low: float
    ci_high: float
    scale: float
    margin: float
    p: float
    rank_biserial: float

    @property
    def threshold(self) -> float:
        """The practical margin as a difference, on the claimed side of 0."""
        m = self.margin * self.scale
        return -m if self.direction == "lower" else m

    @property
    def relative(self) -> tuple:
        """``(effect, ci_low, ci_high) / scale`` (NaN when the scale is 0 or not finite)."""
        if not (math.isfinite(self.scale) and self.scale > 0):
            return (math.nan,) * 3
        return tuple(x / self.scale for x in (self.effect, self.ci_low, self.ci_high))

    @property
    def interval(self) -> str:
        """``"holds"``, ``"does not hold"`` or ``"undecided"`` by the interval alone
        (:func:`interval_verdict`)."""
        return interval_verdict(self.ci_low, self.ci_high, self.threshold, self.direction)


def interval_verdict(lo: float, hi: float, threshold: float, direction: str) -> str:
    """``"holds"`` when ``[lo, hi]`` lies wholly beyond ``threshold`` in ``direction``
    (``"lower"``: ``hi < threshold``), ``"does not hold"`` when wholly on the other side,
    ``"undecided"`` when it straddles it or is not defined."""
    if not (math.isfinite(lo) and math.isfinite(hi) and math.isfinite(threshold)):
        return "undecided"
    if direction == "lower":
        lo, hi, threshold = -hi, -lo, -threshold
    if lo > threshold:
        return "holds"
    if hi < threshold:
        return "does not hold"
    return "undecided"


def paired_comparison(a, b, direction: str, margin: float = 0.05, *,
                      confidence: float = CONFIDENCE, resamples: int = RESAMPLES,
                      seed: int = SEED) -> PairedComparison:
    """Compare ``a`` with ``b``, paired element by element (module docstring).

    Parameters
    ----------
    a, b : array (k,)
        The two sides' values on the same starts (``a``: the side the claim is about).
    direction : {"lower", "higher"}
        The claim: ``a`` lower (or higher) than ``b`` by more than the margin.
    margin : float
        Relative practical margin, ``>= 0``, of ``|median(b)|``.
    confidence : float
        Level of the bootstrap interval, in ``(0, 1)``.
    resamples : int
        Bootstrap resamples.
    seed : int
        The bootstrap's seed.
    """
    from scipy import stats

    if direction not in ("lower", "higher"):
        raise ValueError(f"direction = {direction!r}: must be 'lower' or 'higher'")
    margin = check_real("margin", margin, ge=0)
    confidence = check_real("confidence", confidence, gt=0, lt=1)
    a, b = np.asarray(a, float), np.asarray(b, float)
    if a.shape != b.shape or a.ndim != 1:
        raise ValueError(f"a and b must be paired 1-D arrays, got shapes {a.shape} and {b.shape}")
    keep = ~(np.isnan(a) | np.isnan(b))
    a, b = a[keep], b[keep]
    d = a - b
    k = int(d.size)
    nan = math.nan
    if k == 0 or not np.all(np.isfinite(d)):
        return PairedComparison(direction, k, nan, nan, nan, nan, float(margin), nan, nan)
    scale = float(abs(np.median(b)))
    effect = float(np.median(d))
    lo = hi = nan
    if k >= 2:
        with warnings.catch_warnings():  # a degenerate resample (all pairs equal) is fine
            warnings.simplefilter("ignore")
            ci = stats.bootstrap((d,), np.median, n_resamples=int(resamples),
                                 confidence_level=confidence, method="percentile",
                                 vectorized=True, rng=np.random.default_rng(seed)).confidence_interval
        lo, hi = float(ci.low), float(ci.high)
    thr = -margin * scale if direction == "lower" else margin * scale
    x = d - thr  # the claim: x < 0 (lower) or x > 0 (higher)
    nz = x[x != 0]
    if nz.size == 0:
        p, r = 1.0, 0.0
    else:
        with warnings.catch_warnings():  # scipy warns on few pairs: the exact p is right
            warnings.simplefilter("ignore")
            p = float(stats.wilcoxon(x, alternative="less" if direction == "lower" else "greater")
                      .pvalue)
        ranks = stats.rankdata(np.abs(nz))
        w_pos, w_neg = float(ranks[nz > 0].sum()), float(ranks[nz < 0].sum())
        r = (w_neg - w_pos) / (w_neg + w_pos)  # Kerby's simple difference formula
        if direction == "higher":
            r = -r
    return PairedComparison(direction, k, effect, lo, hi, scale, float(margin), p, r)


def holm(p) -> np.ndarray:
    """Holm's step-down adjusted p-values of ``p`` (any shape; NaN stays NaN and does not
    count): with the ``m`` finite p-values sorted ``p_(1) <= ... <= p_(m)``, ``p~_(i) =
    max_{j <= i} min(1, (m - j + 1) p_(j))``. Rejecting where ``p~ < alpha`` keeps the
    family-wise error rate at ``alpha`` (Holm 1979)."""
    p = np.asarray(p, float)
    flat = p.ravel()
    out = np.full(flat.shape, np.nan)
    ok = np.flatnonzero(~np.isnan(flat))
    m = ok.size
    if m:
        order = ok[np.argsort(flat[ok], kind="stable")]
        adj = np.minimum(1.0, (m - np.arange(m)) * flat[order])
        out[order] = np.maximum.accumulate(adj)
    return out.reshape(p.shape)
