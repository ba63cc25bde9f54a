"""The paper's four claims against ``tau``, measured: :func:`fig_claims`.

The metrics that decide each claim (:mod:`encircle.paper.claims`) against ``tau``, one
panel per metric, with the means the claims' rule compares, the interval each side's runs
span, and the verdict in the title; given paired verdicts over random starts
(:func:`encircle.paper.claims.evaluate_paired`), each deciding panel also states the paired
verdict, the median difference's interval and the Holm-adjusted p-value.
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from encircle.outputs.figure import new_figure, styled, suptitle
from encircle.outputs.style import FAILS_COLOR, HOLDS_COLOR, SET_STYLES, tau_color
from encircle.outputs.ticks import log_ticks

__all__ = ["fig_claims"]


#: axis labels of the claims figure
_CLAIM_AXES = {
    "smoothness": r"smoothness: total variation of $p''$ (m/s$^2$)",
    "effort": r"effort: $\int \sum_i |p''_i|\,dt$ (m/s)",
    "peak_dv": "peak |v′| (m/s²)",
    "peak_dphi": "peak |φ′| (rad/s)",
    "lambda2_tv": "total variation of λ₂(t)",
    "lambda2_max_rate": "max |dλ₂/dt| (1/s)",
    "convergence_time": "convergence time (s)",
    "time_on_bound": "time on a speed bound (s)",
}


@styled
def fig_claims(table, verdicts=None, *, panels=None, label=None, paired=None) -> Figure:
    """The metrics that decide the paper's four claims, against ``tau``, per set.

    Short horizontal bars mark the means over ``tau < 0`` and ``tau > 0`` that the rule of
    :func:`encircle.paper.claims.evaluate` compares, a shaded band the interval from the
    side's lowest to its highest run.

    Parameters
    ----------
    table : pandas.DataFrame
        One row per run with columns ``set``, ``tau`` and the metrics
        (:func:`encircle.paper.claims.metrics_table`).
    verdicts : list of Verdict, optional
        From :func:`encircle.paper.claims.evaluate`; each panel's title then says the verdict.
    paired : list of PairedVerdict, optional
        From :func:`encircle.paper.claims.evaluate_paired` over random starts: each deciding
        panel then says the paired verdict, the relative median difference with its 95 %
        interval and the Holm-adjusted p-value (the first group's verdict per claim).
    panels : sequence of (metric, claim number), optional
        Default: smoothness (1), effort (2), peak_dv (2), lambda2_tv (3),
        lambda2_max_rate (3), convergence_time (4).
    """
    panels = panels or (("smoothness", 1), ("effort", 2), ("peak_dv", 2), ("lambda2_tv", 3),
                        ("lambda2_max_rate", 3), ("convergence_time", 4))
    vmap = {v.number: v for v in (verdicts or [])}
    pmap: dict = {}
    for pv in paired or []:
        pmap.setdefault(pv.claim.number, pv)
    fig = new_figure((11.0, 6.6))
    axes = fig.subplots(2, 3).ravel()
    for ax, (metric, num) in zip(axes, panels):
        ax.axvspan(-0.25, 0.0, color=tau_color(-0.1), alpha=0.08, lw=0)
        ax.axvspan(0.0, 0.25, color=tau_color(0.1), alpha=0.10, lw=0)
        v = vmap.get(num)
        comps = {}
        if v is not None:
            for c in tuple(v.deciding) + tuple(v.supporting):
                if c.metric == metric:
                    comps[c.set] = c
        for s, sty in SET_STYLES.items():
            sub = table[table["set"] == s].sort_values("tau")
            if sub.empty:
                continue
            ax.plot(sub["tau"], sub[metric], color="0.35", ls=sty["ls"], lw=1.0, zorder=2)
            for tau, val in zip(sub["tau"], sub[metric]):
                ax.plot(tau, val, sty["marker"], color=tau_color(tau), ms=6.5, zorder=3,
                        mec="white" if s == "A" else "k", mew=0.6)
            c = comps.get(s)
            if c is not None:
                for lo, hi, m, vals in ((-0.22, -0.08, c.neg_mean, c.neg_values),
                                        (0.08, 0.22, c.pos_mean, c.pos_values)):
                    fin = [x for x in vals if np.isfinite(x)]
                    if len(fin) > 1:  # the side's runs span this interval
                        ax.fill_between([lo, hi], min(fin), max(fin), color="0.5", alpha=0.12,
                                        lw=0, zorder=1)
                    if np.isfinite(m):
                        ax.plot([lo, hi], [m, m], color="k", lw=2.2, ls=sty["ls"], zorder=4,
                                solid_capstyle="butt", alpha=0.75)
        if metric.startswith("peak") or metric == "smoothness":
            ax.set_yscale("log")
            log_ticks(ax, plain=True)
        ax.set_xlim(-0.25, 0.25)
        ax.set_xticks([-0.2, -0.1, 0.0, 0.1, 0.2])
        ax.set_xlabel("τ")
        ax.set_ylabel(_CLAIM_AXES.get(metric, metric))
        head = f"claim {num}"
        deciding = v is not None and metric in v.claim.deciding
        if v is not None:
            head += " (" + v.claim.short.replace("lambda_2", "λ₂") + ")"
            head += (": " + v.text) if deciding else ", supporting metric"
        color = "k"
        if deciding:
            color = HOLDS_COLOR if v.holds else FAILS_COLOR
        pv = pmap.get(num)
        if pv is not None:
            comp = dict(pv.comparisons).get(metric)
            if comp is not None:
                rel = comp.relative
                pct = (lambda x: "n/a" if not np.isfinite(x) else f"{100 * x:+.0f}")
                head += (f"\n{comp.pairs} starts: {pv.verdict}, {pct(rel[0])} % "
                         f"[{pct(rel[1])}, {pct(rel[2])}], p(Holm) {pv.p_holm:.1g}")
        ax.set_title(head, loc="left", color=color, fontsize=8 if pv is not None else 9)
    handles = [Line2D([], [], color="0.35", ls=SET_STYLES[s]["ls"], marker=SET_STYLES[s]["marker"],
                      mfc="0.6", mec="white" if s == "A" else "k") for s in SET_STYLES]
    handles.append(Line2D([], [], color="k", lw=2.2, alpha=0.75))
    from matplotlib.patches import Patch

    handles.append(Patch(facecolor="0.5", alpha=0.25))
    fig.legend(handles, [f"set {s}" for s in SET_STYLES] +
               ["mean over τ < 0 and over τ > 0 (the rule compares these)",
                "lowest to highest run of that side"],
               loc="outside lower center", ncols=4)
    suptitle(fig, label, "The paper's claims for τ < 0 (blue) against τ > 0 (red), measured")
    return fig
