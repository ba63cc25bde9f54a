"""The report's claims over random starts: the paper's four claims decided again, paired and
interval-valued, from seeded random initial states instead of the paper's two sets.

The paper's scenario (its target manoeuvre, graph, formation and gains, the report's
horizon) flies from :attr:`StartsSettings.count` random initial states, each common to
every ``tau`` (common random numbers), drawn as a study's ``[random]`` block draws them
(:func:`encircle.io.initial.draw_initial`: ``x``, ``y`` uniform around the target at
``t = 0``, speeds uniform, headings uniform). All runs go through one batched engine pass
and the batch metrics (:func:`encircle.run.batch_metrics.simulate_metrics`, no Results
kept); each claim's verdict is :func:`encircle.paper.claims.evaluate_paired` (rule
:data:`encircle.paper.claims.PAIRED_RULE`), the same as ``encircle robust`` gives.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from encircle.errors import ValidationError, check_real

__all__ = ["StartsSettings", "StartsStudy", "starts_settings", "starts_scenarios",
           "run_starts", "STARTS_SET"]

#: the ``set`` column of the random starts' rows
STARTS_SET = "random"


@dataclass(frozen=True)
class StartsSettings:
    """The random starts of the report (the ``[random]`` block of a study file).

    Attributes
    ----------
    count : int
        Starts, ``>= 2`` (each runs at every ``tau``: ``count x 5`` runs).
    seed : int
        Seed of the draws (draw ``k`` is ``SeedSequence(seed, spawn_key=(k,))``).
    x, y : (float, float)
        Ranges of the UAVs' initial positions relative to the target at ``t = 0``, m.
    v : (float, float)
        Range of their initial speeds, m/s (within the paper's speed bounds).
    """

    count: int = 20
    seed: int = 0
    x: tuple = (-100.0, 100.0)
    y: tuple = (0.0, 150.0)
    v: tuple = (5.0, 10.0)

    def __post_init__(self):
        if isinstance(self.count, bool) or not isinstance(self.count, (int, np.integer)) \
                or self.count < 2:
            raise ValidationError("count", self.count, "an integer >= 2 (a paired test needs "
                                                       "at least two starts)")
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) \
                or self.seed < 0:
            raise ValidationError("seed", self.seed, "an integer >= 0")
        for name in ("x", "y", "v"):
            r = getattr(self, name)
            if isinstance(r, (str, bytes)) or not hasattr(r, "__len__") or len(r) != 2:
                raise ValidationError(name, r, "a range (lo, hi) of two numbers")
            lo, hi = (check_real(f"{name}[{k}]", b) for k, b in enumerate(r))
            if not lo <= hi:
                raise ValidationError(name, getattr(self, name), "a range (lo, hi), lo <= hi")

    @classmethod
    def quick(cls) -> "StartsSettings":
        """A small set (5 starts) for tests."""
        return cls(count=5)


def starts_settings(starts) -> StartsSettings | None:
    """``reproduce(starts=...)`` as settings: True for the defaults, an int for that many
    starts, a :class:`StartsSettings` as is, False, None or 0 for none."""
    if starts is None or starts is False:
        return None
    if starts is True:
        return StartsSettings()
    if isinstance(starts, StartsSettings):
        return starts
    if isinstance(starts, (int, np.integer)):
        return StartsSettings(count=int(starts)) if starts else None
    raise ValidationError("starts", starts, "True, False, a number of starts >= 2 or a "
                                            "StartsSettings")


def starts_scenarios(settings: StartsSettings, taus) -> tuple:
    """The runs: ``(scenarios, taus, samples)``, one scenario per ``tau`` and start (``tau``
    outer), the paper's scenario with the start's initial states (the same at every tau)."""
    from encircle.io.initial import InitialSpec, draw_initial
    from encircle.paper.scenarios import paper_scenario

    scens, run_taus, samples = [], [], []
    for tau in taus:
        base = paper_scenario("A", float(tau))
        spec = InitialSpec(n=base.n, seed=int(settings.seed),
                           x=("uniform",) + tuple(map(float, settings.x)),
                           y=("uniform",) + tuple(map(float, settings.y)),
                           v=("uniform",) + tuple(map(float, settings.v)))
        p0 = base.target.sample(np.zeros(1))[0][0]  # the draws are around the target at t = 0
        for k in range(settings.count):
            init = draw_initial(spec, p0, base.uav, k, offsets=base.formation.offsets)
            scens.append(base.replace(initial=init, name=f"start {k} tau={float(tau):+g}"))
            run_taus.append(float(tau))
            samples.append(k)
    return scens, run_taus, samples


@dataclass
class StartsStudy:
    """The random starts' runs and verdicts.

    Attributes
    ----------
    settings : StartsSettings
    table : pandas.DataFrame
        One row per run: ``set`` (:data:`STARTS_SET`), ``tau``, ``sample`` and every metric.
    verdicts : list of PairedVerdict
        One per claim (:func:`encircle.paper.claims.evaluate_paired`).
    t_end, threshold, margin : float
    seconds : float
        Wall time of the runs and the statistics.
    """

    settings: StartsSettings
    table: object
    verdicts: list
    t_end: float
    threshold: float
    margin: float
    seconds: float

    def csv_frame(self):
        """``claims_random_starts.csv``: the runs (``kind = "run"``), then one row per claim
        and deciding metric (``kind = "verdict"``) and the equal-formation comparison beside
        the effort claim (``kind = "beside"``)."""
        import pandas as pd

        runs = self.table.copy()
        runs.insert(0, "kind", "run")
        rows = []
        for v in self.verdicts:
            for kind, (m, x) in ([("verdict", mc) for mc in v.comparisons]
                                 + ([("beside", v.at_formation)] if v.at_formation else [])):
                rel = x.relative
                rows.append({"kind": kind, "claim": f"{v.claim.number}: {v.claim.short}",
                             "verdict": v.verdict if kind == "verdict" else x.interval,
                             "metric": m, "direction_for_tau_lt_0": v.claim.direction,
                             "starts": x.pairs, "median_difference": x.effect,
                             "ci_low": x.ci_low, "ci_high": x.ci_high, "relative": rel[0],
                             "relative_low": rel[1], "relative_high": rel[2],
                             "margin_at": x.threshold, "p": x.p,
                             "p_holm": v.p_holm if kind == "verdict" else math.nan,
                             "rank_biserial": x.rank_biserial,
                             "formation": v.formation if kind == "verdict" else ""})
        out = pd.concat([runs, pd.DataFrame(rows)], ignore_index=True, sort=False)
        for col in ("sample", "starts"):  # whole numbers, empty on the other kind's rows
            out[col] = out[col].astype("Int64")
        return out

    def markdown(self) -> str:
        """The verdicts as a Markdown table (:func:`encircle.paper.claims.paired_markdown`)."""
        from encircle.paper.claims import paired_markdown

        return paired_markdown(self.verdicts)

    def context(self) -> dict:
        """What the report's templates show."""
        from encircle.paper.claims import paired_rule_text

        rows, by_claim = [], {}
        for v in self.verdicts:
            m, x = v.binding
            by_claim[v.claim.number] = {"verdict": v.verdict, "css": _css(v.verdict),
                                        "metric": m, "relative": x.relative,
                                        "p_holm": v.p_holm, "starts": x.pairs}
            for k, (metric, c) in enumerate(v.comparisons):
                rows.append(_row(v, metric, c, first=k == 0, beside=False))
            if v.at_formation:
                rows.append(_row(v, *v.at_formation, first=False, beside=True))
        conv = self.table["convergence_time"].notna()
        s = self.settings
        return {"count": s.count, "seed": s.seed, "x": s.x, "y": s.y, "v": s.v,
                "runs": len(self.table), "taus": sorted(set(self.table["tau"])),
                "t_end": self.t_end, "threshold": self.threshold, "seconds": self.seconds,
                "never": int((~conv).sum()), "rows": rows, "by_claim": by_claim,
                "rule": paired_rule_text(self.margin)}


def _css(verdict) -> str:
    return {"holds": "holds", "does not hold": "fails",
            "holds, at a worse formation": "worse"}.get(verdict, "undecided")


def _row(v, metric, c, first, beside) -> dict:
    rel = c.relative
    return {"claim": f"{v.claim.number}. {v.claim.short.replace('lambda_2', 'λ₂')}"
            if first else "", "verdict": v.verdict if first else "",
            "css": _css(v.verdict) if first else "", "metric": metric,
            "direction": v.claim.direction, "beside": beside,
            "interval_verdict": c.interval, "starts": c.pairs, "effect": c.effect,
            "ci_low": c.ci_low, "ci_high": c.ci_high, "relative": rel[0],
            "relative_low": rel[1], "relative_high": rel[2], "p": c.p,
            "p_holm": v.p_holm if first else math.nan, "rank_biserial": c.rank_biserial,
            "formation": v.formation if first else ""}


def run_starts(settings: StartsSettings, taus, t_end: float, threshold: float = 1.0,
               margin: float = 0.05) -> StartsStudy:
    """Simulate the random starts at every ``tau`` (one batch) and decide the claims.

    Parameters
    ----------
    settings : StartsSettings
    taus : sequence of float
        The paper's ``tau`` (the claims compare ``{-0.2, -0.1}`` with ``{0.1, 0.2}``).
    t_end : float
        Horizon, s; a start that never converges counts as converging at it (claim 4).
    threshold : float
        Convergence threshold, m (the metrics and the formation guard).
    margin : float
        The claims' relative practical margin.
    """
    import pandas as pd

    from encircle.paper.claims import evaluate_paired
    from encircle.run.batch_metrics import simulate_metrics

    t0 = time.perf_counter()
    scens, run_taus, samples = starts_scenarios(settings, taus)
    values, _ = simulate_metrics(scens, threshold=threshold, t_end=t_end)
    table = pd.DataFrame({"set": STARTS_SET, "tau": run_taus, "sample": samples, **values})
    verdicts = evaluate_paired(table, margin=margin, by=("set",), horizon=float(t_end),
                               threshold=threshold)
    return StartsStudy(settings=settings, table=table, verdicts=verdicts, t_end=float(t_end),
                       threshold=float(threshold), margin=float(margin),
                       seconds=time.perf_counter() - t0)
