"""``report.html`` and ``claims.md``: the code gathers the data, the Jinja2 templates of
``encircle/templates/report/`` lay them out (one template per section)."""

from __future__ import annotations

import base64
import datetime as _dt
import math
import platform
import subprocess
from pathlib import Path

import numpy as np

from encircle._version import __version__
from encircle.paper.scenarios import CITATION, eq
from encircle.outputs.report.errata import ERRATA, READING_DECISIONS
from encircle.outputs.report.specs import num, tau_str

__all__ = ["render_html", "render_claims_md", "page_context", "code_version", "versions",
           "inv_norm_square", "fmt", "pct"]


def fmt(x, digits=4) -> str:
    """A table cell: ``g`` format, ``yes``/``no``, ``never`` for infinity, ``n/a`` for NaN."""
    if isinstance(x, (bool, np.bool_)):
        return "yes" if x else "no"
    if isinstance(x, (int, np.integer)):
        return str(int(x))
    if isinstance(x, (float, np.floating)):
        x = float(x)
        if math.isnan(x):
            return "n/a"
        if math.isinf(x):
            return "never"
        return f"{x:.{digits}g}"
    return str(x)


def pct(x) -> str:
    """``+12%`` / ``−5%`` (``n/a`` when not finite)."""
    return "n/a" if not np.isfinite(x) else f"{x:+.0%}".replace("-", "\u2212")


def share(x) -> str:
    """``37%`` (``n/a`` when not finite)."""
    return "n/a" if not np.isfinite(x) else f"{x:.0%}"


def _env():
    import jinja2

    env = jinja2.Environment(loader=jinja2.PackageLoader("encircle", "templates/report"),
                             autoescape=jinja2.select_autoescape(("html", "html.j2")),
                             trim_blocks=True, lstrip_blocks=True,
                             undefined=jinja2.StrictUndefined, keep_trailing_newline=True)
    env.filters.update(fmt=fmt, pct=pct, share=share, num=num, tau=tau_str)
    env.globals["eq"] = eq
    return env


def code_version() -> dict:
    """``{"version", "commit"}``: the package version and the git commit of the source
    tree it runs from (``"unknown"`` outside a git checkout; ``+dirty`` with local changes)."""
    root = Path(__file__).resolve().parents[3]
    commit = "unknown"
    try:
        out = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True,
                             text=True, timeout=10)
        if out.returncode == 0 and out.stdout.strip():
            commit = out.stdout.strip()
            dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain",
                                    "--untracked-files=no", "--", "."],
                                   capture_output=True, text=True, timeout=10)
            if dirty.returncode == 0 and dirty.stdout.strip():
                commit += "+dirty"
    except (OSError, subprocess.SubprocessError):
        pass
    return {"version": __version__, "commit": commit}


def versions() -> dict:
    """Versions of Python, encircle and the numeric packages, and the platform."""
    from importlib import metadata

    out = {"python": platform.python_version(), "encircle": __version__}
    for pkg in ("numpy", "scipy", "numba", "matplotlib", "xarray", "h5netcdf", "pandas",
                "jinja2"):
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:  # pragma: no cover
            out[pkg] = "?"
    out["platform"] = f"{platform.system()} {platform.release()} {platform.machine()}"
    return out


def inv_norm_square(resid) -> float:
    """``||(L_n+B_n)^-1||`` at the final formation (median over the linear runs)."""
    vals = [d["inv_norm_final"] for _, tau, d in resid if tau == 0.0]
    return float(np.median(vals)) if vals else math.nan


def _short(claim) -> str:
    return claim.short.replace("lambda_2", "λ₂")


def _verdicts(verdicts):
    return [{"number": v.number, "short": _short(v.claim), "holds": v.holds, "text": v.text,
             "deciding": list(v.deciding), "supporting": list(v.supporting)} for v in verdicts]


def _supporting(verdicts):
    sets = list(dict.fromkeys(c.set for v in verdicts for c in v.supporting))
    rows = []
    for v in verdicts:
        by_metric = {}
        for c in v.supporting:
            by_metric.setdefault(c.metric, {})[c.set] = c
        for m, cs in by_metric.items():
            rows.append({"claim": f"{v.number}. {_short(v.claim)}", "metric": m,
                         "cells": [cs.get(s) for s in sets]})
    return {"sets": sets, "rows": rows}


def _metrics_table(table, docs):
    runs = [f"{r['set']} {tau_str(float(r['tau']))}".replace("-", "−")
            for _, r in table.iterrows()]
    metrics = [c for c in table.columns if c not in ("set", "tau", "reading")
               and not table[c].isna().all()]
    return {"runs": runs, "rows": [{"metric": m, "cells": [fmt(x) for x in table[m]],
                                    "doc": docs.get(m, "")} for m in metrics]}


def _figure(spec, written, out):
    png = next(p for p in written["figures"] if p.suffix == ".png")
    return {"stem": spec.stem, "label": spec.label, "title": spec.title,
            "caption": spec.caption, "section": spec.section,
            "b64": base64.b64encode(png.read_bytes()).decode("ascii"),
            "links": [(p.relative_to(out).as_posix(), p.suffix[1:].upper())
                      for p in written["figures"]],
            "data": written["data"].relative_to(out).as_posix()}


def _run_label(r) -> str:
    from encircle.paper.claims import run_label

    return f"set {run_label(r)}, τ = {num(r.params['tau'])}"


def page_context(C, specs, written, out, runs, alt_runs, alt_table, alt_verdicts, obs_runs,
                 table, verdicts, resid, ds_1d, ds_obs_ex, lam_sq, margin, threshold, timings,
                 t_end) -> dict:
    """Everything the templates show, as plain data."""
    from encircle.measure.metrics import METRIC_DOCS

    r0 = runs[0]
    p = r0.params
    neg = [(s, tau, d) for s, tau, d in resid if tau != 0.0]
    worst = max(neg, key=lambda x: x[2]["ratio_max"])
    inv_sq = inv_norm_square(resid)
    integ = r0.integrator
    skip = ("steps", "rejected", "forced", "rhs_evaluations", "bound_events", "limited",
            "events_truncated")
    labelled = [(_run_label(r), r) for r in runs]
    labelled += [(f"{_run_label(r)}, {k} observer (Figure 5)", r) for k, r in obs_runs.items()]
    labelled += [(f"{_run_label(r)}, unicycle manoeuvre (alternative)", r) for r in alt_runs]
    obs = next(iter(obs_runs.values()))
    taus = sorted({float(r.params["tau"]) for r in runs})
    return {
        "citation": CITATION,
        "code": code_version(),
        "date": _dt.datetime.now().strftime("%Y-%m-%d %H:%M"),
        "errata": [(a, b.format(inv_norm=num(inv_sq))) for a, b in ERRATA],
        "verdicts": _verdicts(verdicts),
        "alt_verdicts": _verdicts(alt_verdicts),
        "proof": {
            "n_neg": len(neg),
            "ratio_median": float(np.median([d["ratio_median"] for _, _, d in neg])),
            "worst": {"set": worst[0], "tau": worst[1], **worst[2]},
            "negligible_level": C.RESIDUAL_NEGLIGIBLE,
            "n_not_negligible": sum(not d["residual_negligible"] for _, _, d in neg),
            "all_negligible": all(d["residual_negligible"] for _, _, d in neg),
            "inv_lo": min(d["inv_norm_min"] for _, _, d in resid),
            "inv_hi": max(d["inv_norm_max"] for _, _, d in resid),
            "inv_square": inv_sq,
            "f_floor": C.F_FLOOR,
            "rows": [{"set": s, "tau": tau, **d} for s, tau, d in resid],
        },
        "rule": C.rule_text(margin),
        "threshold": threshold,
        "supporting": _supporting(verdicts),
        "metrics": _metrics_table(table, METRIC_DOCS),
        "alt_metrics": _metrics_table(alt_table, METRIC_DOCS),
        "figures": [_figure(s, written[s.stem], out) for s in specs],
        "settings": [
            ("UAVs, formation", f"n = {p['n']}, δ = {num(p['delta'])} m, ψᵢ = 2πi/n"),
            ("speed bounds", f"v ∈ [{num(p['v_min'])}, {num(p['v_max'])}] m/s (saturated, "
                             "reading decision 8)"),
            ("communication", f"R = {num(p['R'])} m, σ = {num(p['sigma'])} ({eq('eqn:adj')})"),
            ("gains, powers", f"k1 = {num(p['k1'])}, k2 = {num(p['k2'])}, α₁ = 2τ+1, "
                              f"α₂ = (2τ+1)/(τ+1) ({eq('eqn:controllerCJ')}), τ ∈ "
                              "{" + ", ".join(num(t) for t in taus) + "}"),
            ("neighbours' accelerations", f"{p['neighbour_accel']} (reading decision 3)"),
            ("target", f"{p['target']} (default); the unicycle reading as the alternative"),
            ("initial sets", "the paper's table of initial conditions, sets A and B"),
            ("horizon, output grid", f"{num(t_end)} s, every {num(r0.t[1] - r0.t[0])} s"),
            ("observers (Figure 5)", f"{obs.params.get('observer', 'fractional')}; estimates "
                                     f"from (v_min + v_max)/2 = "
                                     f"{num(0.5 * (p['v_min'] + p['v_max']))} m/s"),
            ("1-D example (Figure 3)", f"RK4, dt = {num(ds_1d.attrs['dt'])} s, k1 = "
                                       f"{num(ds_1d.attrs['k1'])}, k2 = k1 + 1 + τ"),
            ("observer example (Figure 4)", f"RK4, dt = {num(ds_obs_ex.attrs['dt'])} s"),
            ("convergence threshold", f"{num(threshold)} m"),
        ],
        "integrator": [(k, integ[k]) for k in integ if k not in skip],
        "runs_integrator": [{"name": name, "method": r.integrator.get("method"),
                             "steps": r.integrator.get("steps"),
                             "rejected": r.integrator.get("rejected"),
                             "rhs": r.integrator.get("rhs_evaluations"),
                             "limited": bool(r.integrator.get("limited"))}
                            for name, r in labelled],
        "versions": versions(),
        "timings": timings,
        "decisions": READING_DECISIONS,
    }


def render_html(ctx: dict) -> str:
    """The self-contained report page."""
    env = _env()
    css = env.loader.get_source(env, "report.css")[0]
    return env.get_template("page.html.j2").render(css=css, **ctx)


def render_claims_md(ctx: dict) -> str:
    """``claims.md``: verdicts, rule, metrics, the proof's key step, the alternative."""
    return _env().get_template("claims.md.j2").render(**ctx)
