"""What a tune writes into its output directory, from the study's trials:

``trials.csv`` (every trial: parameters, state, feasibility, every statistic),
``pareto.csv`` (the feasible non-dominated trials, best first by the first objective),
``pareto.png`` (objective space coloured by tau; the paper's five tau at the base values
marked), ``best/<k>.toml`` (row k of pareto.csv as a complete scenario file for
``encircle run``; with random starts, ``--set initial.sample=s`` gives start s, and
``best/<k>-sweep.toml`` reruns all the trial's runs with ``encircle sweep``),
``reference.csv`` and ``summary.html``. The columns of the tables: :doc:`/formats/tune`.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from encircle.io.canonical import canonical_json
from encircle.io.tomlio import key as toml_key
from encircle.io.tomlio import to_toml
from encircle.io.tomlio import value as toml_value
from encircle.measure.metrics import METRICS
from encircle.paper.scenarios import PAPER_TAUS
from encircle.studies.sweep.store import atomic_write
from encircle.studies.tune.evaluation import Executor, evaluate
from encircle.studies.tune.problem import NEVER_METRICS, STATISTICS, Param, TuneProblem

__all__ = ["trials_table", "pareto_table", "pareto_mask", "write_best", "toml_text",
           "binding", "nearest_infeasible", "nearest_text",
           "references", "plot_pareto", "summary_html", "answer_text"]


def trials_table(study, problem: TuneProblem, n_trials: int):
    """The first ``n_trials`` finished trials of ``study`` as a DataFrame (``trials.csv``): one
    row per trial with its parameters (of ``problem``'s space), objectives and constraints."""
    import pandas as pd
    from optuna.trial import TrialState

    rows = []
    for t in study.get_trials(deepcopy=False):
        if t.user_attrs.get("encircle:abandoned") or "encircle:index" not in t.user_attrs:
            continue
        if t.state not in (TrialState.COMPLETE, TrialState.FAIL) or \
                t.user_attrs["encircle:index"] >= n_trials:
            continue
        row = {"trial": int(t.user_attrs["encircle:index"])}
        row.update({p.key: t.params.get(p.key) for p in problem.space})
        stats = t.user_attrs.get("encircle:stats")
        ok = stats is not None and t.state == TrialState.COMPLETE
        row["state"] = "complete" if ok else "failed"
        viol = t.constraints if ok else {}
        row["feasible"] = bool(ok and all(v <= 0 for v in viol.values()))
        row["violation"] = float(sum(v for v in viol.values() if v > 0)) if ok else float("nan")
        row["binding"], row["binding_violation"] = binding(viol) if ok else ("", float("nan"))
        runs = t.user_attrs.get("encircle:runs", problem.n_runs)
        row["runs"] = int(runs) if stats is not None else 0
        row["pruned"] = bool(ok and runs < problem.n_runs)
        for o in problem.objectives:
            row[o.column] = stats[o.column] if stats else float("nan")
        for c in problem.constraints:
            row[c.column] = stats[c.column] if stats else float("nan")
        for m, k in (t.user_attrs.get("encircle:never") or {}).items():
            row[f"{m}.never"] = k
        for k, v in (t.user_attrs.get("encircle:censored") or {}).items():
            if k.split(".")[0] in NEVER_METRICS:
                row[f"{k}.censored"] = v
        for k, v in (t.user_attrs.get("encircle:graded") or {}).items():
            row[f"{k}.graded"] = v
        for k, v in (stats or {}).items():
            row.setdefault(k, v)
        row["error"] = t.user_attrs.get("encircle:error", "")
        rows.append(row)
    df = pd.DataFrame(rows)
    if len(df):
        df = df.sort_values("trial", kind="stable").drop_duplicates("trial").reset_index(drop=True)
    return df


def binding(violations: dict) -> tuple[str, float]:
    """The constraint that binds: (label, violation) of the largest violation ``> 0`` in
    ``violations`` (label -> violation, as optuna holds them), or ``("", 0.0)`` when every
    constraint holds. Violations are in each constraint's own unit, as optuna sums them."""
    if not violations:
        return "", 0.0
    label = max(violations, key=lambda k: violations[k])  # the first of equal ones
    v = float(violations[label])
    return (label, v) if v > 0 else ("", 0.0)


def nearest_infeasible(table):
    """The row of the trials ``table`` nearest to feasible: the complete trial with the
    smallest total violation (the sum optuna's constrained domination ranks infeasible
    trials by), the first such trial on a tie; None when no trial completed."""
    if not len(table) or "violation" not in table:
        return None
    ok = table[(table["state"] == "complete") & table["violation"].notna()]
    if not len(ok):
        return None
    ok = ok.sort_values(["violation", "trial"], kind="stable")
    return ok.iloc[0]


def nearest_text(problem: TuneProblem, table) -> str:
    """When no trial is feasible: the trial nearest to feasible, its parameters, its total
    violation and the constraint that binds (the largest violation), in words."""
    row = nearest_infeasible(table)
    if row is None:
        return ""
    params = ", ".join(f"{p.key} = {_fmt(p.value(row[p.key]))}" for p in problem.space)
    text = (f"nearest to feasible: trial {int(row['trial'])} ({params}), total violation "
            f"{row['violation']:.4g}")
    label = row.get("binding", "")
    if isinstance(label, str) and label:
        text += f"; binding constraint: {label} (violated by {row['binding_violation']:.4g})"
    if bool(row.get("pruned", False)):
        text += f"; stopped early after {int(row['runs'])} of {problem.n_runs} runs"
    return text


def pareto_table(table, problem: TuneProblem):
    """The feasible, non-dominated rows of the trials ``table`` under ``problem``'s
    objectives (``pareto.csv``), best first."""
    cols = [o.column for o in problem.objectives]
    if not len(table):
        return table.iloc[0:0]
    feas = table[table["feasible"]]
    feas = feas.drop_duplicates(subset=problem.keys, keep="first")
    mask = pareto_mask(feas[cols].to_numpy(dtype=float), [o.direction for o in problem.objectives])
    p = feas[mask]
    asc = [o.direction == "minimize" for o in problem.objectives]
    p = p.sort_values(cols + ["trial"], ascending=asc + [True], kind="stable").reset_index(drop=True)
    p.insert(0, "rank", np.arange(1, len(p) + 1))
    drop = ["state", "feasible", "violation", "binding", "binding_violation", "runs", "pruned",
            "error"] + [c for c in p.columns if c.endswith((".censored", ".graded"))]
    return p.drop(columns=drop, errors="ignore")


# ---------------------------------------------------------------------------- outputs
def toml_text(d: dict) -> str:
    """A scenario (or sweep) table as TOML text (:func:`encircle.io.tomlio.to_toml`);
    ``tomllib.loads`` gives ``d`` back."""
    return to_toml(d)


def _fmt(v) -> str:
    """A value as the outputs' text shows it: a float to 6 digits, anything else as TOML
    writes it (``"exact"``, ``true``, ``{kind = "circle"}``), so that a line of ``best/``'s
    header or of the answer can be pasted into a file."""
    if isinstance(v, np.generic):
        v = v.item()
    if isinstance(v, float):
        return f"{v:.6g}"
    try:
        return toml_value(v)
    except TypeError:  # not a TOML value: as Python shows it
        return str(v)


def _cell(v) -> str:
    """A table cell of ``summary.html``: numbers to 4 digits, anything else as :func:`_fmt`."""
    if isinstance(v, np.generic):
        v = v.item()
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, str):
        return v
    return _fmt(v)


def write_best(out: Path, problem: TuneProblem, pareto) -> list[Path]:
    """Write each Pareto point of ``pareto`` as a scenario file ``best/<k>.toml`` and the
    sweep of its starts ``best/<k>-sweep.toml`` under ``out``; returns the files."""
    best = out / "best"
    best.mkdir(exist_ok=True)
    for f in best.glob("*.toml"):
        f.unlink()
    d = problem.base.definition
    paths = []
    for _, row in pareto.iterrows():
        k = int(row["rank"])
        values = {p.key: p.value(row[p.key]) for p in problem.space}
        scen = problem.scenario_dict(values)
        scen["name"] = f"{problem.name} best {k}"
        head = [f"# {problem.name}: Pareto point {k} of {len(pareto)} (trial {int(row['trial'])}), "
                f"written by encircle tune",
                "# " + ", ".join(f"{p.key} = {_fmt(values[p.key])}" for p in problem.space)]
        head += [f"# {o.column} = {_fmt(row[o.column])} ({o.direction})" for o in problem.objectives]
        head += [f"# {c.label}: {_fmt(row[c.column])}" for c in problem.constraints]
        runs = f"{d['count']} random starts" if d["random"] else "1 start"
        if d["grid"]:
            runs += " at each of " + str(problem.base.n_points) + " grid points"
        head.append(f"# over {runs} (tune file: {Path(problem.file).name})")
        if d["random"]:
            head.append(f"# start s: encircle run {k}.toml --set initial.sample=s  (s = 0.."
                        f"{d['count'] - 1}); all of them: encircle sweep {k}-sweep.toml")
        text = "\n".join(head) + "\n\n" + toml_text(scen)
        path = best / f"{k}.toml"
        atomic_write(path, lambda p, text=text: p.write_text(text))
        paths.append(path)
        if d["random"] or d["grid"]:
            sw = {"sweep": {"name": f"{problem.name}-best-{k}", "base": f"{k}.toml",
                            "convergence_threshold": d["threshold"]}}
            if d["grid"]:
                sw["grid"] = {key: vals for key, vals in d["grid"]}
            if d["random"]:
                sw["random"] = {"count": d["count"], **scen["initial"]}
            stext = f"# all the runs of Pareto point {k} ({problem.name})\n\n" + _sweep_toml(sw)
            atomic_write(best / f"{k}-sweep.toml", lambda p, t=stext: p.write_text(t))
    return paths


def _sweep_toml(sw: dict) -> str:
    lines = ["[sweep]"] + [f"{toml_key(k)} = {toml_value(v)}" for k, v in sw["sweep"].items()]
    for t in ("grid", "random"):
        if t in sw:
            lines += ["", f"[{t}]"] + [f"{json.dumps(k) if '.' in k else toml_key(k)} = "
                                       f"{toml_value(v)}" for k, v in sw[t].items()]
    return "\n".join(lines) + "\n"


def references(out: Path, problem: TuneProblem, ex: Executor):
    """The paper's five tau at the base values (every other key as in the base)."""
    import pandas as pd

    path = out / "reference.csv"
    if path.exists():
        return pd.read_csv(path)
    rows = []
    for tau in PAPER_TAUS:
        res = evaluate(problem, ex, {"controller.tau": tau}, f"ref{tau:+g}", prune=False)
        if "error" in res:
            continue
        row = {"tau": tau, "feasible": res["feasible"],
               "violation": float(sum(v for v in res["violations"].values() if v > 0))}
        row.update({o.column: res["stats"][o.column] for o in problem.objectives})
        row.update({c.column: res["stats"][c.column] for c in problem.constraints})
        row.update({f"{m}.never": k for m, k in res["never"].items()})
        row.update({f"{k}.censored": v for k, v in res["censored"].items()
                    if k.split(".")[0] in NEVER_METRICS})
        row.update({f"{k}.graded": v for k, v in res["graded"].items()})
        rows.append(row)
    df = pd.DataFrame(rows)
    atomic_write(path, lambda p: df.to_csv(p, index=False))
    return df


def _base_value(problem: TuneProblem, key: str):
    d = problem.base.definition["scenario"]
    for part in key.split("."):
        if not isinstance(d, dict) or part not in d:
            return None
        d = d[part]
    return d


def _tau_of(problem: TuneProblem, table):
    if "controller.tau" in table.columns:
        return table["controller.tau"].to_numpy(dtype=float)
    base = _base_value(problem, "controller.tau")
    return np.full(len(table), float(base) if base is not None else 0.0)


def _xy(df, col, param: Param | None = None):
    """Plot coordinates of a column: "never" (+inf) shown at its graded time when the
    column is graded (``censoring = "graded"``), else at the horizon (censored); a choice
    dimension (``param``) at the index of its choice."""
    if param is not None and col in df:
        cells = [canonical_json(param.cell(c)) for c in param.choices]
        return np.array([float(cells.index(canonical_json(param.cell(param.value(v)))))
                         for v in df[col]], dtype=float)
    if col == "controller.tau" and col not in df and "tau" in df:
        return df["tau"].to_numpy(float)
    v = df[col].to_numpy(float) if col in df else np.full(len(df), np.nan)
    for shown in (col + ".graded", col + ".censored"):
        if shown in df:
            c = df[shown].to_numpy(float)
            v = np.where(np.isinf(v) & np.isfinite(c), c, v)
    return v


def plot_pareto(out: Path, problem: TuneProblem, table, pareto, refs) -> Path:
    """Draw every trial of ``table``, the Pareto front ``pareto`` and the reference points
    ``refs`` in objective space into ``out/pareto.png``; returns its path."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.colors import Normalize
    from matplotlib.figure import Figure

    objs = problem.objectives
    choices = {p.key: p for p in problem.space if p.kind == "choice"}

    def xy(df, col):
        return _xy(df, col, choices.get(col))

    if len(objs) >= 2:
        xcol, ycol = objs[0].column, objs[1].column
    elif problem.constraints:
        xcol, ycol = objs[0].column, problem.constraints[0].column
    else:  # one objective against the first tuned key
        xcol, ycol = problem.keys[0], objs[0].column
    # constrained layout makes room for the legend below the axes, feasible points or
    # none (tight_layout warned that it could not, with no Pareto point)
    fig = Figure(figsize=(7.5, 5.8), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    norm, cmap = Normalize(-0.5, 0.5), "coolwarm"
    ok = table[table["state"] == "complete"] if len(table) else table
    ys = []
    if len(ok):
        fea, inf = ok[ok["feasible"]], ok[~ok["feasible"]]
        if len(inf):
            never = np.zeros(len(inf), dtype=bool)
            for m in problem.never_metrics:
                never |= inf.get(f"{m}.never", 0).to_numpy() > 0 if f"{m}.never" in inf else False
            stopped = inf["pruned"].to_numpy(bool) if "pruned" in inf else np.zeros(len(inf), bool)
            graded = " or their graded time" if any(
                c in inf and c.endswith(".graded") for c in (xcol + ".graded", ycol + ".graded")) else ""
            for sel, mk, lab in ((~never & ~stopped, "x", "infeasible trials"),
                                 (never & ~stopped, ">", "infeasible: some runs never converge "
                                                         f"(drawn at the horizon{graded})"),
                                 (stopped, ".", "infeasible, stopped early: statistics over "
                                                "the runs done")):
                if sel.any():
                    ax.scatter(xy(inf, xcol)[sel], xy(inf, ycol)[sel], s=18, marker=mk,
                               c="0.65", lw=0.9, label=f"{lab} ({int(sel.sum())})")
                    ys.append(xy(inf, ycol)[sel])
        sc = None
        if len(fea):
            sc = ax.scatter(xy(fea, xcol), xy(fea, ycol), s=22, c=_tau_of(problem, fea),
                            cmap=cmap, norm=norm, edgecolors="none",
                            label=f"feasible trials ({len(fea)})")
            ys.append(xy(fea, ycol))
    else:
        sc = None
    if len(pareto):
        pp = pareto.sort_values(xcol, kind="stable")
        sc = ax.scatter(xy(pp, xcol), xy(pp, ycol), s=64, c=_tau_of(problem, pp), cmap=cmap,
                        norm=norm, edgecolors="k", linewidths=1.2,
                        label=f"Pareto points ({len(pareto)})", zorder=3)
        if len(objs) >= 2:
            ax.plot(xy(pp, xcol), xy(pp, ycol), color="k", lw=0.7, drawstyle="steps-post",
                    zorder=2)
        ax.annotate("best/1.toml", (xy(pareto, xcol)[0], xy(pareto, ycol)[0]), xytext=(20, -35),
                    textcoords="offset points", fontsize=8,
                    arrowprops=dict(arrowstyle="->", lw=0.8, color="k"))
    if refs is not None and len(refs):
        rx, ry = xy(refs, xcol), xy(refs, ycol)
        ys.append(ry)
        for (_, r), x, y in zip(refs.iterrows(), rx, ry):
            if not (np.isfinite(x) and np.isfinite(y)):
                continue
            face = _cmap_color(cmap, norm(r["tau"])) if r["feasible"] else "white"
            ax.scatter([x], [y], s=160, marker="*", facecolors=[face], edgecolors="k",
                       linewidths=1.0, zorder=4)
            ax.annotate(f"tau = {r['tau']:g}", (x, y), xytext=(7, 3), textcoords="offset points",
                        fontsize=7)
        ax.scatter([], [], s=160, marker="*", facecolors="white", edgecolors="k",
                   label="the paper's five tau at the base gains (hollow: infeasible)")
    for c in problem.constraints:
        if c.column == ycol:
            ax.axhline(c.bound, color="k", ls="--", lw=0.8)
            ax.annotate(f"constraint {c.label}", (0.0, c.bound), xycoords=("axes fraction", "data"),
                        xytext=(4, 3), textcoords="offset points", ha="left", fontsize=7)
        if c.column == xcol:
            ax.axvline(c.bound, color="k", ls="--", lw=0.8)
    yv = np.concatenate(ys) if ys else np.zeros(0)
    yv = yv[np.isfinite(yv) & (yv > 0)]
    if ycol not in problem.keys and yv.size and yv.max() / yv.min() > 30:
        ax.set_yscale("log")
    if xcol in choices:  # a choice dimension: its choices at 0, 1, ...
        p = choices[xcol]
        ax.set_xticks(range(len(p.choices)), [_fmt(c) for c in p.choices], fontsize=7)
    ax.set_xlabel(_axis_label(xcol))
    ax.set_ylabel(_axis_label(ycol))
    ax.set_title(f"{problem.name}: {len(table)} trials x {problem.n_runs} runs, "
                 f"{_SAMPLER_NAMES[problem.sampler]}", fontsize=10)
    if sc is not None:
        fig.colorbar(sc, ax=ax).set_label("tau")
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.12), ncol=2, frameon=False)
    ax.grid(alpha=0.3)
    path = out / "pareto.png"
    atomic_write(path, lambda p: fig.savefig(p, dpi=110, format="png"))
    return path


def _cmap_color(cmap, x):
    import matplotlib

    return matplotlib.colormaps[cmap](x)


def _axis_label(col: str) -> str:
    if col == "controller.tau":
        return "tau"
    if col.rpartition(".")[2] not in STATISTICS:
        return col
    m, _, s = col.rpartition(".")
    unit = METRICS[m].unit if m in METRICS else ""  # UDUNITS: "m s-2", "s"; "1" for a count
    return f"{s} of {m} over the runs" + (f" ({unit})" if unit and unit != "1" else "")


_HTML = """<!doctype html>
<html><head><meta charset="utf-8"><title>encircle tune: {{ p.name }}</title>
<style>body{font-family:sans-serif;max-width:60em;margin:2em auto;color:#222}
table{border-collapse:collapse;font-size:0.85em}td,th{border:1px solid #ccc;padding:2px 6px;
text-align:right}th{background:#f3f3f3}code{background:#f3f3f3;padding:0 3px}</style></head>
<body>
<h1>encircle tune: {{ p.name }}</h1>
<p>{{ p.n_runs }} runs per trial ({{ runs }}), {{ n_trials }} trials with optuna's
{{ sampler }} (seed {{ p.seed }}): {{ n_feasible }} feasible, {{ n_failed }} failed,
{{ pareto|length }} Pareto point(s).{% if n_pruned %} {{ n_pruned }} infeasible trial(s) were
stopped early, once a constraint was proven violated ({{ n_runs_done }} runs simulated in
all).{% endif %} {{ elapsed }}</p>
<ul>
<li>space: {% for s in space %}<code>{{ s }}</code>{% if not loop.last %}, {% endif %}{% endfor %}</li>
<li>objectives: {% for o in p.objectives %}{{ o.direction }} <code>{{ o.column }}</code>{% if not loop.last %}, {% endif %}{% endfor %}</li>
<li>constraints: {% for c in constraints %}<code>{{ c }}</code>{% if not loop.last %}, {% endif %}{% else %}none{% endfor %}</li>
</ul>
{% if answer %}<p><b>Answer:</b> {{ answer }}</p>{% else %}<p><b>No feasible point was found</b>{% if nearest %}; {{ nearest }}{% endif %}.</p>{% endif %}
<img src="data:image/png;base64,{{ png }}" alt="objective space" style="max-width:100%">
<h2>Pareto points</h2>
{{ pareto_html|safe }}
<p>Row <i>k</i> is the complete scenario file <code>best/k.toml</code>.</p>
{% if refs_html %}<h2>The paper's five tau at the base values</h2>{{ refs_html|safe }}{% endif %}
<p>Every trial: <code>trials.csv</code>; optuna's storage: <code>study.journal</code>.</p>
</body></html>
"""


def answer_text(problem: TuneProblem, pareto) -> str:
    """Row 1 of the Pareto table (best by the first objective) in words."""
    b = pareto.iloc[0]
    cols = [o.column for o in problem.objectives]
    cols += [c.column for c in problem.constraints if c.column not in cols]
    return (", ".join(f"{p.key} = {_fmt(p.value(b[p.key]))}" for p in problem.space) + " -> " +
            ", ".join(f"{c} = {b[c]:.4g}" for c in cols))


def summary_html(out: Path, problem, table, pareto, refs, elapsed) -> Path:
    """Write ``out/summary.html``: the problem, the Pareto table, the references and the
    figure, from the package's template; returns its path."""
    import base64

    import jinja2

    d = problem.base.definition
    runs = (f"{d['count']} random starts" if d["random"] else "1 start") + \
        (f" x {problem.base.n_points} grid points" if d["grid"] else "")
    shown = ["rank", "trial"] + problem.keys + [o.column for o in problem.objectives] + \
        [c.column for c in problem.constraints if c.column not in {o.column for o in problem.objectives}]
    fmt = {c: _cell for c in shown if c not in ("rank", "trial")}
    pareto_html = pareto[shown].to_html(index=False, formatters=fmt, border=0) if len(pareto) else "<p>none</p>"
    refs_html = refs.to_html(index=False, float_format=lambda v: f"{v:.4g}", border=0) \
        if refs is not None and len(refs) else ""
    answer = ""
    if len(pareto):
        answer = answer_text(problem, pareto) + " (best/1.toml)"
    png = base64.b64encode((out / "pareto.png").read_bytes()).decode()
    html = jinja2.Environment(autoescape=True).from_string(_HTML).render(
        p=problem, runs=runs, n_trials=len(table), sampler=_SAMPLER_NAMES[problem.sampler],
        n_feasible=int(table["feasible"].sum()) if len(table) else 0,
        n_failed=int((table["state"] == "failed").sum()) if len(table) else 0,
        n_pruned=int(table["pruned"].sum()) if "pruned" in table else 0,
        n_runs_done=int(table["runs"].sum()) if "runs" in table else 0,
        pareto=pareto, space=[_space_text(p) for p in problem.space],
        constraints=[c.label for c in problem.constraints], answer=answer, png=png,
        pareto_html=pareto_html, refs_html=refs_html,
        nearest="" if len(pareto) else nearest_text(problem, table),
        elapsed=f"This session: {elapsed:.1f} s." if elapsed is not None else "")
    path = out / "summary.html"
    atomic_write(path, lambda p: p.write_text(html))
    return path


_SAMPLER_NAMES = {"nsga2": "NSGA-II", "tpe": "TPE"}


def _space_text(p: Param) -> str:
    if p.kind == "choice":
        return f"{p.key} in [{', '.join(_fmt(c) for c in p.choices)}]"
    return f"{p.key} in [{p.low:g}, {p.high:g}]" + (" (log)" if p.log else "")


def pareto_mask(values: np.ndarray, directions) -> np.ndarray:
    """Non-dominated rows of ``values (k, m)`` (``directions``: "minimize"/"maximize" per
    column): row a is dominated when some row b is no worse in every column and better in
    one. Rows with equal values do not dominate each other."""
    v = np.asarray(values, dtype=float)
    if v.ndim != 2 or len(directions) != v.shape[1]:
        raise ValueError("values must be (k, m) with one direction per column")
    sign = np.array([1.0 if d == "minimize" else -1.0 for d in directions])
    w = v * sign
    if w.shape[0] == 0:
        return np.zeros(0, dtype=bool)
    le = (w[None, :, :] <= w[:, None, :]).all(axis=2)  # [a, b]: b no worse than a everywhere
    lt = (w[None, :, :] < w[:, None, :]).any(axis=2)   # [a, b]: b better than a somewhere
    return ~(le & lt).any(axis=1)
