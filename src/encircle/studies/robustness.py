"""Robustness study: how the formation and the paper's four claims fare when one condition
at a time departs from the ideal run (late or lost messages, the observer in the loop,
measurement noise, wind, ...), for each ``tau``, over random starts.

``encircle robust FILE --out DIR`` runs a study file; :func:`run_study` does the same in
Python. Every value of a condition axis is one sweep (:mod:`encircle.studies.sweep`): the study's
scenario with that value, a grid over the study's ``tau``, every point meeting the same
random starts (common random numbers); its store under ``DIR/<axis>/<k>/`` never loses
finished work (rerun the command to resume). The sweeps run on this machine, or with
``--scheduler ADDRESS`` as tasks on a Dask cluster (one connection for every sweep of the
study), with the sweeps' guarantees: results identical bit for bit either way, and a lost
scheduler or a killed worker loses no finished chunk. The outputs are computed from the
stores' summaries:

- ``runs.csv``: one row per run: ``axis, value, tau, sample`` and every metric;
- ``stats.csv``: per axis, value and tau: the fraction of starts that converged, and the
  mean and 95th percentile (the nearest start at or above it) of each metric over the
  starts, and for safety the closest start's ``min_separation`` (``min_separation_min``)
  and the number of starts with a pair closer than ``uav.safety_radius``
  (``close_starts``: ``close_approaches > 0``);
- ``verdicts.csv``: per axis and value, each claim's paired verdict
  (:func:`encircle.paper.claims.evaluate_paired`: per-start paired differences of the study's
  ``tau < 0`` against its ``tau > 0``, the median's bootstrap interval against the margin, a
  one-sided Wilcoxon test Holm-adjusted across every claim and condition of the study, the
  rank-biserial effect size, and for effort and smoothness whether the formations compare;
  columns :data:`PAIRED_COLUMNS`, of the binding deciding metric), and beside it the older
  rule on the means over the starts, ``holds`` and ``undecided`` (a start that never
  converged makes its ``tau``'s convergence time infinite; ``undecided`` when the study has no
  ``tau`` of one sign or a deciding metric is infinite for both signs), shown, not deciding;
- ``<axis>.png``: convergence time, final formation error, effort, smoothness, minimum
  separation and minimum ``lambda_2`` against the axis's values, one line per ``tau`` (the
  mean over the starts; the closest start's separation dashed);
- ``<axis>-starts.png``: every start, per value and ``tau``, as boxes and dots
  (:data:`START_METRICS`);
- ``<axis>-claims.png``: each claim's effect with its interval, the margin and the verdict,
  against the axis's values;
- ``index.html``: the verdict table (verdict, interval, p-values, with the closest
  approach and the runs closer than the safety radius) and the figures.

Study file
----------
::

    [study]
    name = "robustness"             # label (default: the file's stem)
    base = "paper-A.toml"           # scenario file, relative to this file
    taus = [-0.2, -0.1, 0.0, 0.1, 0.2]
    margin = 0.05                   # the claims' relative margin (encircle.paper.claims.RULE)
    convergence_threshold = 1.0     # m
    chunk_size = 25                 # runs per checkpoint file

    [scenario]                      # scenario keys on top of the base (as a sweep's)
    t_end = 150.0

    [random]                        # the starts (as a sweep's [random])
    count = 20
    seed = 0

    [axes]                          # condition key -> values, the first one the ideal
    "comm.latency" = [0.0, 0.25, 0.5, 1.0]
    "controller.speed_source" = ["true", "observer"]

An axis named by a scenario key (``comm.latency``, ``comm``, ``controller.speed_source``,
``noise.position_std``, ...) takes that key's values (numbers, strings or tables). An axis
with any other name is a list of combined conditions, each a table of scenario keys, ``{}``
for the ideal::

    "observer in the loop" = [{}, {"controller.speed_source" = "observer"},
                              {"controller.speed_source" = "observer", "noise.position_std" = 1.0}]

An axis named by a section may list such tables too, each key spelled in full (a table
whose keys are all dotted scenario keys is a combined condition, not the section's value)::

    "safety" = [{}, {"safety.filter" = "cbf"}, {"safety.filter" = "potential"}]
"""

from __future__ import annotations

import json
import math
import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from encircle.paper.claims import CLAIMS, evaluate, evaluate_paired
from encircle.io.checking import ConfigError, Context
from encircle.io.overrides import deep_merge
from encircle.io.scenario_file import SCENARIO_KEYS, expand_dotted
from encircle.io.tomlio import read_toml

if TYPE_CHECKING:  # annotations only
    import pandas

__all__ = ["Study", "load_study", "run_study", "STUDY_METRICS", "START_METRICS", "study_tables",
           "PAIRED_COLUMNS"]

#: the metrics drawn against each axis (and their labels)
STUDY_METRICS = (("convergence_time", "convergence time (s)"),
                 ("final_error", "final formation error (m)"), ("effort", "effort (m/s)"),
                 ("smoothness", "smoothness (m/s^2, lower is smoother)"),
                 ("min_separation", "minimum separation (m)"),
                 ("lambda2_min", "minimum lambda_2"))

_STUDY_KEYS = ("name", "base", "taus", "margin", "convergence_threshold", "chunk_size")
_TOP_KEYS = ("study", "scenario", "random", "axes")


@dataclass(frozen=True)
class Study:
    """A validated study file: one :class:`~encircle.studies.sweep.Sweep` per axis.

    Attributes
    ----------
    file : str
    name : str
    taus : tuple of float
    margin : float
    axes : dict
        Axis key -> ``[(value label, Sweep), ...]``: one sweep per value (the study's
        scenario with that value, a grid over tau, the study's random starts).
    """

    file: str
    name: str
    taus: tuple
    margin: float
    axes: dict

    def describe(self) -> str:
        runs = sum(sw.n_runs for points in self.axes.values() for _, sw in points)
        return (f"study {self.name!r}: {len(self.axes)} axes ({', '.join(self.axes)}), "
                f"{len(self.taus)} tau, {runs} runs")


def _slug(key: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", key)


def _as_study(e) -> str:
    """A sweep's error about a study's shared part, spelled with the study file's keys:
    ``sweep.base`` is ``study.base``, the tau grid is ``study.taus``."""
    msg, key = e.message, e.key or ""
    if key.startswith("sweep.") and msg.startswith(key):
        return "study." + msg[len("sweep."):]
    tau = 'grid."controller.tau"'
    if msg.startswith(tau):
        return "study.taus" + msg[len(tau):]
    return msg


def load_study(path: str | os.PathLike) -> Study:
    """Read and validate a study file (errors name the file and the key, all at once).

    Raises
    ------
    encircle.io.checking.ConfigError
    """
    from encircle.studies.sweep.file import sweep_from_dict
    from encircle.studies.sweep.plan import set_path

    from encircle.io.checking import show_file_value

    path = Path(path)
    file = str(path)
    data = read_toml(path)
    errs: list = []  # every problem of the file, each a ConfigError naming its key

    def bad(key, message):
        errs.append(ConfigError(file, message, key))

    def raise_all():
        first = errs[0]
        first.errors = list(errs)
        raise first

    for k in data:
        if k not in _TOP_KEYS:
            bad(k, f"unknown key {k}: allowed here: {', '.join(_TOP_KEYS)}")
    st = data.get("study", {})
    if not isinstance(st, dict):
        bad("study", f"study = {show_file_value(st)} has the wrong type: must be a table "
                     "(name, base, taus, ...)")
        st = {}
    for k in st:
        if k not in _STUDY_KEYS:
            bad(f"study.{k}", f"unknown key study.{k}: allowed here: {', '.join(_STUDY_KEYS)}")
    name = st.get("name", path.stem)
    if not isinstance(name, str):
        bad("study.name", f"study.name = {name!r} has the wrong type: must be a string")
        name = path.stem
    taus = st.get("taus", [-0.2, -0.1, 0.0, 0.1, 0.2])
    if (not isinstance(taus, list) or not taus
            or not all(isinstance(t, (int, float)) and not isinstance(t, bool) and t > -0.5
                       for t in taus)):
        bad("study.taus", f"study.taus = {taus!r} is out of range: must be a list of numbers > -0.5")
        taus = []
    margin = st.get("margin", 0.05)
    if not isinstance(margin, (int, float)) or isinstance(margin, bool) or not margin >= 0:
        bad("study.margin", f"study.margin = {margin!r} is out of range: must be a number >= 0")
    scenario = data.get("scenario", {})
    if not isinstance(scenario, dict):
        bad("scenario", f"scenario = {show_file_value(scenario)} has the wrong type: must be a "
                        "table of scenario keys")
        scenario = {}
    try:  # quoted dotted keys as paths, as in [axes], before an axis value goes on top
        scenario = expand_dotted(Context(file), scenario, "scenario.")
    except ConfigError as e:
        bad(e.key, e.message)
        scenario = {}
    rnd = data.get("random")
    if rnd is not None and not isinstance(rnd, dict):
        bad("random", f"random = {show_file_value(rnd)} has the wrong type: must be a table "
                      "(count, seed, x, y, v, ...)")
        rnd = None
    if "base" not in st and "initial" not in scenario and not (rnd and "n" in rnd) \
            and isinstance(data.get("study", {}), dict):
        # without a base scenario the sweeps would only say that random.n is missing: name
        # what the file lacks, the base (and the [study] table when there is none)
        bad("study.base", "study.base is missing" + ("" if "study" in data else
                                                     " (the file has no [study] table)")
            + ": give [study] base = \"scenario.toml\", the scenario every run starts from "
              "(or the UAVs' initial states under [scenario])")
    axes = data.get("axes")
    if axes is None:
        bad("axes", "axes is missing: give an [axes] table of condition key = [values], the "
                    "first value of each the ideal")
    elif not isinstance(axes, dict):
        bad("axes", f"axes = {show_file_value(axes)} has the wrong type: must be a table of "
                    "condition key = [values]")
    elif not axes:
        bad("axes", "axes is empty: give at least one condition key = [values], the first "
                    "value the ideal")
    axes = axes if isinstance(axes, dict) else {}
    for key, vals in axes.items():
        if key in ("controller.tau", "tau"):
            bad(f"axes.{key}", f"axes.{key}: tau is swept by study.taus, not an axis")
        elif not isinstance(vals, list) or len(vals) < 2:
            bad(f"axes.{key}", f"axes.\"{key}\" = {vals!r}: must be a list of at least two values "
                               "(the first one the ideal)")
    if errs:
        raise_all()
    sweep = {k: st[k] for k in ("base", "chunk_size") if k in st}
    if "convergence_threshold" in st:
        sweep["convergence_threshold"] = st["convergence_threshold"]
    grid = {"grid": {"controller.tau": [float(t) for t in taus]}}
    # the part every axis shares (base, [scenario], [random], the taus) once, named as this
    # file spells it: not as an axis value's problem, and not as a sweep file's keys
    try:
        sweep_from_dict({"sweep": dict(sweep, name=name), "scenario": scenario, **grid,
                         **({"random": rnd} if rnd is not None else {})}, path)
    except ConfigError as e:
        for one in e.errors:
            bad(one.key, _as_study(one))
        raise_all()
    axes_out = {}
    for key, vals in axes.items():
        combined = key.split(".")[0] not in SCENARIO_KEYS
        points = []
        for k, v in enumerate(vals):
            if combined and not isinstance(v, dict):
                bad(f"axes.{key}", f"axes.\"{key}\"[{k}] = {v!r}: an axis that is not a "
                                   "scenario key is a list of tables of scenario keys (e.g. "
                                   "{\"controller.speed_source\" = \"observer\"}, {} for the ideal)")
                continue
            over: dict = {}
            sets_tau = False
            # a section's axis ("safety") may list combined conditions too, each a table of
            # full scenario keys ({"safety.filter" = "cbf"}): every key dotted, a section's
            whole = combined or (isinstance(v, dict) and bool(v) and all(
                isinstance(d, str) and "." in d and d.split(".")[0] in SCENARIO_KEYS
                for d in v))
            for dotted, x in (v.items() if whole else [(key, v)]):
                if dotted in ("controller.tau", "tau") or (
                        dotted == "controller" and isinstance(x, dict) and "tau" in x):
                    sets_tau = True
                    continue
                set_path(over, tuple(dotted.split(".")), x)
            if sets_tau:
                bad(f"axes.{key}", f"axes.\"{key}\"[{k}] sets tau: tau is swept by study.taus, "
                                   "not an axis")
                continue
            d = {"sweep": dict(sweep, name=f"{name}-{_slug(key)}-{k}"),
                 "scenario": deep_merge(scenario, over), **grid}
            if rnd is not None:
                d["random"] = rnd
            try:
                sw = sweep_from_dict(d, path)
            except ConfigError as e:
                bad(f"axes.{key}", f"axes.\"{key}\"[{k}] = {_label(v)}: {e.message}")
                continue
            points.append((_combined_label(v) if combined or isinstance(v, dict) else _label(v),
                           sw))
        axes_out[key] = points
    if errs:
        raise_all()
    return Study(file=file, name=name, taus=tuple(float(t) for t in taus), margin=float(margin),
                 axes=axes_out)


def study_tables(study: Study, summaries: dict) -> tuple:
    """``(runs, stats, verdicts)`` DataFrames (module docstring) from the sweeps' summaries
    (``summaries[axis] = [(value label, summary DataFrame), ...]``, each as
    :func:`encircle.studies.sweep.run_sweep` returns)."""
    import pandas as pd

    names = _metric_names()
    frames = []
    for key, points in summaries.items():
        for label, table in points:
            metrics = [m for m in table.columns if m in names]
            f = pd.DataFrame({"axis": key, "value": label,
                              "tau": table["controller.tau"].astype(float),
                              "sample": table["sample"] if "sample" in table else 0})
            frames.append(pd.concat([f, table[metrics].reset_index(drop=True)], axis=1))
    runs = pd.concat(frames, ignore_index=True)
    metrics = [m for m in runs.columns if m in names]

    rows, verdicts = [], []
    neg = [t for t in study.taus if t < 0]  # the claims compare the study's own taus
    pos = [t for t in study.taus if t > 0]
    paired = {(v.group, v.claim.number): v for v in _paired(study, runs, neg, pos)}
    for (key, value), sub in runs.groupby(["axis", "value"], sort=False):
        means = []
        for tau, g in sub.groupby("tau", sort=False):
            row = {"axis": key, "value": value, "tau": tau, "starts": len(g),
                   "converged": float(np.isfinite(g["convergence_time"]).mean())}
            mean = {"set": "all", "tau": tau}
            for m in metrics:
                x = g[m].to_numpy(float)
                if m == "convergence_time":  # a start that never converged: infinitely slow
                    x = np.where(np.isnan(x), np.inf, x)
                row[f"{m}_mean"] = float(np.mean(x)) if len(x) else math.nan
                row[f"{m}_p95"] = float(np.percentile(x, 95, method="higher")) if len(x) else math.nan
                mean[m] = row[f"{m}_mean"]
            if "min_separation" in g:  # safety: the closest start, not the mean, matters
                sep = g["min_separation"].to_numpy(float)
                row["min_separation_min"] = (float(np.nanmin(sep)) if np.isfinite(sep).any()
                                             else math.nan)
            if "close_approaches" in g:  # starts with a pair closer than uav.safety_radius
                row["close_starts"] = int((g["close_approaches"].to_numpy(float) > 0).sum())
            rows.append(row)
            means.append(mean)
        for v in evaluate(pd.DataFrame(means), negative=neg, positive=pos, margin=study.margin):
            # undecided: no tau of one sign to compare, or a deciding metric infinite on both
            # sides (no tau ever gets there)
            undecided = not (neg and pos) or any(
                math.isinf(c.neg_mean) and math.isinf(c.pos_mean) for c in v.deciding)
            verdicts.append({"axis": key, "value": value, "claim": v.claim.number,
                             "holds": bool(v.holds), "undecided": bool(undecided),
                             **_paired_row(paired.get(((key, value), v.claim.number)))})
    stats = pd.DataFrame(rows)
    verd = pd.DataFrame(verdicts)
    return runs, stats, verd


#: the columns of verdicts.csv from the paired verdict (encircle.paper.claims.evaluate_paired)
PAIRED_COLUMNS = ("verdict", "metric", "starts", "effect", "ci_low", "ci_high", "relative",
                  "relative_low", "relative_high", "margin_at", "p", "p_holm", "rank_biserial",
                  "formation", "formation_ratio", "at_formation", "at_formation_relative",
                  "at_formation_relative_low", "at_formation_relative_high", "at_formation_p")


def _paired(study: Study, runs, neg, pos) -> list:
    """The paired verdicts of every condition, Holm-adjusted across all of the study's
    claims and conditions (one family); a never-converged start counts as converging at its
    sweep's horizon, the formation guard uses the sweeps' convergence threshold."""
    if not (neg and pos):
        return []
    horizon = {(key, label): float(sw.run_spec(0).t_end)
               for key, points in study.axes.items() for label, sw in points}
    threshold = next(float(sw.definition["threshold"]) for points in study.axes.values()
                     for _, sw in points)
    return evaluate_paired(runs, negative=neg, positive=pos, margin=study.margin,
                           by=("axis", "value"), horizon=horizon, threshold=threshold)


def _paired_row(v) -> dict:
    """A paired verdict as the :data:`PAIRED_COLUMNS` of one verdicts.csv row (the binding
    deciding metric: the one with the largest p-value)."""
    if v is None:
        return {"verdict": "undecided", **{k: math.nan for k in PAIRED_COLUMNS[1:]},
                "metric": "", "formation": "", "at_formation": ""}
    m, x = v.binding
    rel = x.relative
    return {"verdict": v.verdict, "metric": m, "starts": x.pairs, "effect": x.effect,
            "ci_low": x.ci_low, "ci_high": x.ci_high, "relative": rel[0],
            "relative_low": rel[1], "relative_high": rel[2], "margin_at": x.threshold,
            "p": v.p, "p_holm": v.p_holm, "rank_biserial": x.rank_biserial,
            "formation": v.formation, "formation_ratio": v.formation_ratio,
            **_at_formation_row(v)}


def _at_formation_row(v) -> dict:
    """The ``at_formation*`` columns: the claim's quantity at equal formation quality
    (:attr:`encircle.paper.claims.PairedVerdict.at_formation`; empty for other claims)."""
    if not v.at_formation:
        return {"at_formation": "", **{k: math.nan for k in PAIRED_COLUMNS
                                       if k.startswith("at_formation_")}}
    m, x = v.at_formation
    rel = x.relative
    return {"at_formation": m, "at_formation_relative": rel[0],
            "at_formation_relative_low": rel[1], "at_formation_relative_high": rel[2],
            "at_formation_p": x.p}


def _metric_names():
    from encircle.measure.metrics import METRIC_DOCS

    return METRIC_DOCS


def _combined_label(v: dict) -> str:
    """A combined condition ``{key: value, ...}`` as a short label ("ideal" when empty)."""
    return ", ".join(f"{k} = {_label(x)}" for k, x in v.items()) or "ideal"


def _label(v) -> str:
    """A condition value as a short label (booleans as TOML spells them, tables as compact
    JSON)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float) and float(v).is_integer():
        return f"{v:g}"
    if isinstance(v, (dict, list)):
        return json.dumps(v, separators=(",", ":"), sort_keys=True)
    return str(v)


def run_study(study: Study, out: str | os.PathLike, *, workers: int | None = None,
              progress: bool = True, overwrite: bool = False, scheduler: str | None = None,
              client=None, retries: int = 3, connect_timeout: float = 10.0) -> dict:
    """Run (or resume) every axis's sweep into ``out/<axis>/``, then write the tables, the
    figures and ``index.html`` into ``out``. Returns ``{"runs", "stats", "verdicts"}``
    DataFrames.

    Parameters
    ----------
    study : Study
    out : path
        Output directory; the sweeps' stores under it are resumed.
    workers : int, optional
        Local worker processes per sweep (:func:`encircle.studies.sweep.run_sweep`).
    progress : bool
        Progress bars on stderr (when it is a terminal).
    overwrite : bool
        Discard what the stores hold first.
    scheduler : str, optional
        A Dask distributed scheduler address: every sweep's chunks are tasks there (one
        connection for the whole study).
    client : dask.distributed.Client, optional
        An existing client instead of ``scheduler`` (not closed here).
    retries, connect_timeout
        Dask task retries, seconds to wait for the scheduler.
    """
    from encircle.studies.sweep import SweepError, run_sweep
    from encircle.studies.sweep.executor import dask_connect
    from encircle.studies.sweep.store import atomic_write

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    own = client is None and scheduler is not None
    if own:
        client = dask_connect(scheduler, connect_timeout, SweepError)
    try:
        summaries = {}
        for key, points in study.axes.items():
            summaries[key] = [(label, run_sweep(sw, out / _slug(key) / str(k), workers=workers,
                                                progress=progress, overwrite=overwrite,
                                                scheduler=scheduler if client is None else None,
                                                client=client, retries=retries))
                              for k, (label, sw) in enumerate(points)]
    finally:
        if own:
            import contextlib

            with contextlib.suppress(Exception):  # a scheduler already gone
                client.close()
    runs, stats, verdicts = study_tables(study, summaries)
    # every file whole or not at all (a killed study leaves no half table)
    for name, table in (("runs.csv", runs), ("stats.csv", stats), ("verdicts.csv", verdicts)):
        atomic_write(out / name, lambda p, t=table: t.to_csv(p, index=False))
    figures = {key: _figure(study, key, stats, out / f"{_slug(key)}.png") for key in study.axes}
    starts = {key: _starts_figure(study, key, runs, out / f"{_slug(key)}-starts.png")
              for key in study.axes}
    intervals = {key: _claims_figure(study, key, verdicts, out / f"{_slug(key)}-claims.png")
                 for key in study.axes}
    page = _page(study, stats, verdicts, figures, starts, intervals)
    atomic_write(out / "index.html", lambda p: p.write_text(page, encoding="utf-8"))
    return {"runs": runs, "stats": stats, "verdicts": verdicts}


def _figure(study: Study, key: str, stats: "pandas.DataFrame", path: Path) -> str:
    """Draw ``<axis>.png`` (a :class:`matplotlib.figure.Figure` in the project's style, as
    :mod:`encircle.outputs.figure` draws: no pyplot, no global backend) and return its file name."""
    from encircle.outputs.figure import new_figure, styled as _styled
    from encircle.outputs.style import tau_color, tau_label

    sub = stats[stats["axis"] == key]
    values = list(dict.fromkeys(sub["value"]))
    try:
        xs = [float(v) for v in values]
        numeric = True
    except ValueError:
        xs, numeric = list(range(len(values))), False
    runs = sub["starts"].iloc[0]

    @_styled
    def draw():
        fig = new_figure((13, 6.6))
        axs = fig.subplots(2, 3, sharex=True)
        for ax, (m, label) in zip(axs.flat, STUDY_METRICS):
            for tau in study.taus:
                g = sub[np.isclose(sub["tau"], tau)].set_index("value").reindex(values)
                y = g[f"{m}_mean"].to_numpy(float)
                ax.plot(xs, np.where(np.isfinite(y), y, np.nan), "o-", color=tau_color(tau),
                        label=tau_label(tau), lw=1.6, ms=4)
                if m == "min_separation" and "min_separation_min" in g:
                    ax.plot(xs, g["min_separation_min"].to_numpy(float), "v--",
                            color=tau_color(tau), lw=1.0, ms=3.5, alpha=0.8)
            if m == "min_separation" and "min_separation_min" in sub:
                label = "minimum separation (m)\nmean; dashed: closest start"
            ax.set_ylabel(label)
            ax.grid(alpha=0.3)
        for ax in axs[1]:
            ax.set_xlabel(key)
            if not numeric:
                long = max(len(v) for v in values) > 12
                ax.set_xticks(xs, values, rotation=20 if long else 0,
                              ha="right" if long else "center", fontsize=7 if long else None)
        handles, labels = axs[0, 0].get_legend_handles_labels()
        fig.legend(handles, labels, loc="outside lower center", ncols=len(study.taus),
                   fontsize=9, frameon=False)
        fig.suptitle(f"{study.name}: against {key} (first value: the ideal run); mean over "
                     f"{runs} starts (convergence time: no point if a start never converged)",
                     fontsize=10)
        from encircle.studies.sweep.store import atomic_write

        atomic_write(path, lambda p: fig.savefig(p, dpi=120, format="png"))

    draw()
    return path.name


#: the per-start panels of ``<axis>-starts.png``: the claims' deciding metrics and the
#: formation qualities the guard compares
START_METRICS = (("smoothness", "smoothness (m/s², lower is smoother)"),
                 ("effort", "effort (m/s)"), ("lambda2_tv", "total variation of λ₂"),
                 ("convergence_time", "convergence time (s; ▲ never)"),
                 ("final_error", "final formation error (m)"),
                 ("window_rms_error", "rms formation error, final window (m)"))


def _starts_figure(study: Study, key: str, runs, path: Path) -> str:
    """Draw ``<axis>-starts.png``: per condition value and tau, a box (quartiles, median) and
    every start as a dot, for the :data:`START_METRICS`; return its file name."""
    from encircle.outputs.figure import new_figure, styled as _styled
    from encircle.outputs.style import tau_color, tau_label
    from encircle.studies.sweep.store import atomic_write

    sub = runs[runs["axis"] == key]
    values = list(dict.fromkeys(sub["value"]))
    taus = list(study.taus)
    width = 0.8 / max(len(taus), 1)
    rng = np.random.default_rng(0)  # the dots' jitter: the same picture on every rerun

    @_styled
    def draw():
        fig = new_figure((13, 7.2))
        axs = fig.subplots(2, 3, sharex=True)
        for ax, (m, label) in zip(axs.flat, START_METRICS):
            if m not in sub:
                ax.set_visible(False)
                continue
            top = np.nanmax(sub[m].to_numpy(float)) if sub[m].notna().any() else 1.0
            for i, value in enumerate(values):
                for j, tau in enumerate(taus):
                    g = sub[(sub["value"] == value) & np.isclose(sub["tau"], tau)]
                    y = g[m].to_numpy(float)
                    x0 = i + (j - (len(taus) - 1) / 2) * width
                    fin = y[np.isfinite(y)]
                    if fin.size:
                        bp = ax.boxplot([fin], positions=[x0], widths=width * 0.8,
                                        showfliers=False, patch_artist=True, manage_ticks=False)
                        for box in bp["boxes"]:
                            box.set(facecolor=tau_color(tau), alpha=0.25, edgecolor=tau_color(tau))
                        for part in ("whiskers", "caps", "medians"):
                            for ln in bp[part]:
                                ln.set(color=tau_color(tau), lw=1.0)
                    jit = x0 + rng.uniform(-0.3, 0.3, y.size) * width
                    ax.plot(jit[np.isfinite(y)], fin, "o", ms=2.6, color=tau_color(tau),
                            alpha=0.85, mew=0)
                    if m == "convergence_time" and np.isnan(y).any():  # never converged
                        k = int(np.isnan(y).sum())
                        ax.plot([x0], [top * 1.04], "^", ms=5, color=tau_color(tau))
                        ax.annotate(str(k), (x0, top * 1.04), textcoords="offset points",
                                    xytext=(0, 4), ha="center", fontsize=6,
                                    color=tau_color(tau))
            if m in ("smoothness", "final_error", "window_rms_error") and \
                    (sub[m] > 0).all() and sub[m].max() > 30 * sub[m].min():
                from encircle.outputs.ticks import log_ticks

                ax.set_yscale("log")
                log_ticks(ax, plain=True)
            ax.set_ylabel(label)
            for i in range(1, len(values)):
                ax.axvline(i - 0.5, color="0.85", lw=0.8)
        for ax in axs[1]:
            ax.set_xticks(range(len(values)))
            long = max(len(v) for v in values) > 12
            ax.set_xticklabels(values, rotation=20 if long else 0, ha="right" if long else "center",
                               fontsize=7 if long else 8)
            ax.set_xlabel(key)
        from matplotlib.patches import Patch

        handles = [Patch(facecolor=tau_color(t), alpha=0.5, edgecolor=tau_color(t)) for t in taus]
        fig.legend(handles, [tau_label(t) for t in taus], loc="outside lower center",
                   ncols=len(taus), fontsize=9, frameon=False)
        n = int(sub.groupby(["value", "tau"]).size().max()) if len(sub) else 0
        fig.suptitle(f"{study.name}: every start against {key} (first value: the ideal run); "
                     f"{n} starts per box: median, quartiles, whiskers to 1.5 IQR, dots the "
                     "starts", fontsize=10)
        atomic_write(path, lambda p: fig.savefig(p, dpi=120, format="png"))

    draw()
    return path.name


def _claims_figure(study: Study, key: str, verdicts, path: Path) -> str:
    """Draw ``<axis>-claims.png``: per claim, the relative median difference (tau < 0
    against tau > 0) of its binding deciding metric with its bootstrap interval, against the
    condition values, beside the practical margin; return its file name."""
    from encircle.outputs.figure import new_figure, styled as _styled
    from encircle.outputs.style import FAILS_COLOR, HOLDS_COLOR
    from encircle.studies.sweep.store import atomic_write

    sub = verdicts[verdicts["axis"] == key]
    values = list(dict.fromkeys(sub["value"]))
    colors = {"holds": HOLDS_COLOR, "holds, at a worse formation": "#C07A00",
              "does not hold": FAILS_COLOR, "undecided": "0.45"}
    claims = {c.number: c for c in CLAIMS}

    @_styled
    def draw():
        fig = new_figure((13, 3.9))
        axs = fig.subplots(1, len(claims), sharex=True)
        for ax, (num, c) in zip(np.atleast_1d(axs), claims.items()):
            g = sub[sub["claim"] == num].set_index("value").reindex(values)
            sign = -1.0 if c.direction == "lower" else 1.0
            ax.axhspan(sign * 100 * study.margin, sign * 1e3, color=HOLDS_COLOR, alpha=0.07, lw=0)
            ax.axhline(sign * 100 * study.margin, color=HOLDS_COLOR, lw=0.9, ls="--")
            ax.axhline(0.0, color="0.5", lw=0.8)
            ys = []
            for i, (value, r) in enumerate(g.iterrows()):
                y, lo, hi = (100 * float(r[k]) for k in ("relative", "relative_low",
                                                         "relative_high"))
                if not np.isfinite(y):  # no common start, or an infinite difference
                    ax.annotate("no interval\n(no start formed\non both sides)", (i, 0.0),
                                textcoords="offset points", xytext=(0, 6), ha="center",
                                fontsize=6.5, color="0.45")
                    continue
                col = colors.get(str(r["verdict"]), "0.45")
                if not (np.isfinite(lo) and np.isfinite(hi)):  # one start: no interval
                    lo = hi = y
                ax.errorbar([i], [y], yerr=[[max(y - lo, 0)], [max(hi - y, 0)]], fmt="o",
                            color=col, ms=5, capsize=3, lw=1.4)
                ax.annotate(f"p={float(r['p_holm']):.1g}", (i, hi), textcoords="offset points",
                            xytext=(0, 3), ha="center", fontsize=6.5, color=col)
                ys += [lo, hi]
            if ys:
                span = max(ys) - min(ys)
                ax.set_ylim(min(min(ys), sign * 100 * study.margin, 0) - 0.15 * span - 1,
                            max(max(ys), sign * 100 * study.margin, 0) + 0.2 * span + 1)
            metric = g["metric"].dropna()
            metric = metric.iloc[0] if len(metric) else ""
            ax.set_title(f"claim {num}: {c.short.replace('lambda_2', 'λ₂')}\n{metric}, τ<0 "
                         f"{'below' if sign < 0 else 'above'} τ>0", fontsize=8.5, loc="left")
            ax.set_ylabel("median paired difference (% of τ>0)")
            ax.set_xlim(-0.5, len(values) - 0.5)
            ax.set_xticks(range(len(values)))
            long = max(len(v) for v in values) > 12
            ax.set_xticklabels(values, rotation=20 if long else 0, ha="right" if long else "center",
                               fontsize=7 if long else 8)
            ax.set_xlabel(key)
        from matplotlib.lines import Line2D

        handles = [Line2D([], [], color=col, marker="o", ls="") for col in colors.values()]
        handles.append(Line2D([], [], color=HOLDS_COLOR, ls="--"))
        fig.legend(handles, list(colors) + [f"practical margin ({100 * study.margin:g} %)"],
                   loc="outside lower center", ncols=5, fontsize=8.5, frameon=False)
        fig.suptitle(f"{study.name}: the claims' effects with 95 % bootstrap intervals against "
                     f"{key}; p: one-sided Wilcoxon beyond the margin, Holm-adjusted",
                     fontsize=10)
        atomic_write(path, lambda p: fig.savefig(p, dpi=120, format="png"))

    draw()
    return path.name


def _page(study: Study, stats, verdicts, figures: dict, starts: dict | None = None,
          intervals: dict | None = None) -> str:
    from jinja2 import Environment, PackageLoader, select_autoescape

    env = Environment(loader=PackageLoader("encircle", "templates/robustness"),
                      autoescape=select_autoescape())
    claims = {c.number: c.statement for c in CLAIMS}
    rows = []
    for (key, value), g in verdicts.groupby(["axis", "value"], sort=False):
        s = stats[(stats["axis"] == key) & (stats["value"] == value)]
        rows.append({"axis": key, "value": value,
                     "cells": {int(r.claim): _cell(r) for r in g.itertuples()},
                     "converged": float(s["converged"].mean()),
                     "closest": (float(s["min_separation_min"].min())
                                 if "min_separation_min" in s else math.nan),
                     "close": (f"{int(s['close_starts'].sum())} of {int(s['starts'].sum())}"
                               if "close_starts" in s else "")})
    from encircle.paper.claims import paired_rule_text

    return env.get_template("index.html.j2").render(
        study=study, claims=claims, rows=rows, figures=figures, starts=starts or {},
        intervals=intervals or {}, rule=paired_rule_text(study.margin))


def _cell(r) -> dict:
    """One verdict cell of the page: the paired verdict, its class, and the interval and
    p-values in words (the binding deciding metric's)."""
    verdict = str(r.verdict)
    css = {"holds": "holds", "does not hold": "fails"}.get(verdict, "undecided")
    if verdict == "holds, at a worse formation":
        css = "worse"
    detail = ""
    if isinstance(r.metric, str) and r.metric:
        def pct(x):
            return "n/a" if not np.isfinite(x) else f"{100 * x:+.0f} %"
        detail = (f"{r.metric}: {pct(r.relative)} [{pct(r.relative_low)}, "
                  f"{pct(r.relative_high)}], p = {r.p:.2g} (Holm {r.p_holm:.2g}), "
                  f"{int(r.starts)} starts")
        if r.formation:
            detail += f"; formations {r.formation}"
            if np.isfinite(r.formation_ratio):
                detail += f" (x{r.formation_ratio:.2g})"
        at = getattr(r, "at_formation", "")
        if isinstance(at, str) and at:  # the effort until the formation is reached
            detail += (f"; {at}: {pct(r.at_formation_relative)} "
                       f"[{pct(r.at_formation_relative_low)}, "
                       f"{pct(r.at_formation_relative_high)}]")
    return {"verdict": verdict, "css": css, "detail": detail,
            "means": "holds" if r.holds else ("undecided" if r.undecided else "fails")}
