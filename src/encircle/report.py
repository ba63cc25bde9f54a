"""``encircle reproduce``: every figure of the paper, the data behind it, the claims as a
measured table, and one self-contained HTML page.

:func:`reproduce` simulates the paper's runs (sets A and B, five ``tau``), the alternative
reading of the target manoeuvre, the observer runs and the worked examples; then it writes
into ``out``::

    figures/figNN_<name>.png, .pdf   Figures 1-12 of the paper and the extra figures
    data/figNN_<name>.nc             the data behind each figure (NetCDF-4)
    claims.csv, claims.md            metrics per set and tau, then the verdicts
    proof_checks.csv                 the residual r_s against F, ||(L_n+B_n)^-1|| per run
    report.html                      everything on one self-contained page

The figure data builders (``data_*``) return ``xarray.Dataset`` objects; the figures of
:mod:`encircle.plots` are drawn from exactly those, so the NetCDF files are what is drawn.
"""

from __future__ import annotations

import base64
import dataclasses
import datetime as _dt
import html
import json
import math
import platform
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from . import __version__

__all__ = [
    "reproduce",
    "FigureSpec",
    "NOTES_DECISIONS",
    "ideal_lambda2",
    "data_formation",
    "data_1d_convergence",
    "data_observer_example",
    "data_lemma1",
    "data_proof_terms",
    "results_dataset",
    "SNAPSHOT_TIMES",
    "ONE_D_TAUS",
]

#: figures written by :func:`reproduce` (12 of the paper, C1, L1, P1, U1, U2)
_N_FIGURES = 17
#: instants of Fig. 1
SNAPSHOT_TIMES = (0.0, 4.0, 60.0)
#: the taus of Fig. 3 (``[-0.4, 0.4] \ {0}``)
ONE_D_TAUS = (-0.4, -0.3, -0.2, -0.1, 0.1, 0.2, 0.3, 0.4)
#: the project's proportional gain of the 1-D example (NOTES decision 6)
ONE_D_K1 = 0.3

#: A faithful summary of the reading decisions of NOTES.md: (title, decision, alternatives).
NOTES_DECISIONS = (
    ("Desired angles",
     "psi_i = 2 pi i / n (psi_{i+1} - psi_i = 2 pi / n, as eqn:obj requires).",
     "The paper prints psi_i = 2 pi i / 3 for four UAVs, which puts UAV 4 on UAV 1's slot "
     "(Fig. 2b). Explicit angles or offsets are accepted."),
    ("Target manoeuvre",
     "Cartesian reading: the input [0, 0.5 sin(2 pi t / 50)] is an acceleration [a_x, a_y] "
     "from velocity [10, 0]: x = 10 t, y = 3.98 t - 31.7 sin(2 pi t / 50), a wavy path.",
     "Unicycle reading: the input is [v', phi']; the heading swings through 456 degrees and "
     "the path loops twice every 50 s. Shown as a labelled alternative (figures U1, U2 and "
     "its own table). Constant velocity, circle, waypoints, recorded and callable targets "
     "exist too."),
    ("Neighbours' accelerations p''_j",
     "Solve the algebraic loop exactly: [(L_n + B_n) kron I2] p''_f = (b_n kron I2) p''_t + r "
     "(the closed loop the proof analyses; solvable when every UAV group reaches the target).",
     "'previous': neighbours' accelerations from the previous control sample (decentralised, "
     "one Jacobi sweep per step); 'target': only the target's acceleration is fed forward."),
    ("Target as a neighbour",
     "The target is node n+1 of the graph and a neighbour only within the range R.",
     "-"),
    ("Speed observer",
     "z = x cos phi + y sin phi, w = (y cos phi - x sin phi) phi' give z' = v + w, v' = u[1]; "
     "zh' = vh + w + l1 sig(z - zh)^(3/5), vh' = u[1] + l2 sig(z - zh)^(1/5), driven by the "
     "measurable error z - zh; u[1] is the applied (saturated) v'.",
     "The printed eqn:stateTrnsfmEstm / eqn:nonlnrObs are garbled (y cos phi for y sin phi; "
     "injection by e = v - vh, which cannot be measured). The linear observer (powers 1) is "
     "the baseline compared in Figs. 4 and 5."),
    ("Gains of the worked 1-D example",
     "k1 = 0.3, k2 = 0.9 (k2 - k1 = 1 + tau, signed powers): reproduces x1 = (1 - 0.4 t)^(5/2) "
     "and is finite-time stable. Fig. 3 (a, b) uses k1 = 0.3, k2 = k1 + 1 + tau.",
     "The paper's k1 = -0.3, k2 = 0.3 has the same special solution but an unstable origin: "
     "the simulation leaves it after t = 2.5 s (Fig. 3c, labelled)."),
    ("Errors in the proof",
     "b_n is the vector of target weights [a_1t, ..., a_nt]; the xi_2 terms use alpha2.",
     "The paper's ||[(L_n+B_n) kron I2]^-1|| <= 1 (eqn:normMat) is false: the norm is "
     "1 / lambda_min(L_n + B_n), about 28 at the final square (measured in 'The proof's key step'). 'Finite "
     "time for tau > -1/2' holds only for tau < 0 (tau = 0 exponential, tau > 0 asymptotic)."),
    ("Speed bounds",
     "Saturate the speed: v' = 0 when at a bound and pushing outwards; the time each UAV "
     "spends on a bound is reported (time_on_bound).",
     "Actuator limits on v' and phi' (max_accel, max_turn_rate) are options; the paper's "
     "controller alone asks for peak |v'| of order 100-1000 m/s^2."),
    ("Discontinuous weights",
     "a_ij jumps from exp(-sigma) to 0 at r = R, as printed; inputs jump when links switch.",
     "-"),
)


# --------------------------------------------------------------------------------------
# Figure data
# --------------------------------------------------------------------------------------

def ideal_lambda2(offsets, R, sigma) -> float:
    """``lambda_2`` of the ideal formation: UAVs exactly at ``P_i`` around the target."""
    from .graph import algebraic_connectivity, laplacian, weights

    off = np.asarray(offsets, float)
    pos = np.vstack([off, np.zeros((1, 2))])
    return float(algebraic_connectivity(laplacian(weights(pos, R, sigma))))


def results_dataset(results, dim, values):
    """Stack ``Result.to_xarray()`` of several runs along a new dimension ``dim``."""
    import pandas as pd
    import xarray as xr

    dss = [r.to_xarray() for r in results]
    ds = xr.concat(dss, dim=pd.Index(list(values), name=dim), combine_attrs="drop_conflicts")
    ds.attrs["integrator"] = json.dumps([r.integrator for r in results])
    ds.attrs["params"] = json.dumps([r.params for r in results])
    return ds


def data_formation(n=4, delta=100.0):
    """Fig. 2: offsets of the used angles ``2 pi i / n`` and of the printed ``2 pi i / 3``."""
    import xarray as xr

    used = 2 * np.pi * np.arange(1, n + 1) / n
    printed = 2 * np.pi * np.arange(1, n + 1) / 3
    off = lambda a: delta * np.stack([np.cos(a), np.sin(a)], -1)  # noqa: E731
    return xr.Dataset(
        {"psi_used": ("uav", used, {"units": "rad"}),
         "psi_printed": ("uav", printed, {"units": "rad"}),
         "offset_used": (("uav", "xy"), off(used), {"units": "m"}),
         "offset_printed": (("uav", "xy"), off(printed), {"units": "m"})},
        coords={"uav": [f"uav{i + 1}" for i in range(n)], "xy": ["x", "y"]},
        attrs={"delta_m": delta, "n": n,
               "note": "used: psi_i = 2 pi i / n (NOTES decision 1); printed: 2 pi i / 3"})


def data_1d_convergence(taus=ONE_D_TAUS, k1=ONE_D_K1, t_end=12.0, dt=1e-3, t_out=0.01,
                        t_end_example=6.0):
    """Fig. 3: the 1-D system ``eqn:SysDyn1D`` from ``(1, -1)``.

    Simulated by fixed-step RK4 (:func:`encircle.analysis.simulate_1d`) with the project's
    gains ``k1``, ``k2 = k1 + 1 + tau`` for each ``tau``, beside the closed form
    ``eqn:soln1D``; and the worked example (``tau = -0.4``) with both gain readings of
    :data:`encircle.analysis.GAIN_READINGS_1D`.
    """
    import xarray as xr

    from .analysis import (GAIN_READINGS_1D, gains_1d, settling_time_1d, simulate_1d,
                           special_solution_1d)

    t = np.round(np.arange(0.0, t_end + 0.5 * t_out, t_out), 10)
    x1, x2, e1, e2 = [], [], [], []
    for tau in taus:
        _, x = simulate_1d(tau, k1, gains_1d(tau, k1), (1.0, -1.0), t_eval=t, dt=dt)
        a, b = special_solution_1d(t, tau, 1.0)
        x1.append(x[:, 0]), x2.append(x[:, 1]), e1.append(a), e2.append(b)
    te = np.round(np.arange(0.0, t_end_example + 0.5 * t_out, t_out), 10)
    ex = {}
    for key, g in GAIN_READINGS_1D.items():
        _, x = simulate_1d(g["tau"], g["k1"], g["k2"], (1.0, -1.0), t_eval=te, dt=dt)
        ex[key] = x
    tau_ex = GAIN_READINGS_1D["paper"]["tau"]
    ex_exact, _ = special_solution_1d(te, tau_ex, 1.0)
    return xr.Dataset(
        {"x1": (("tau", "time"), np.array(x1)), "x2": (("tau", "time"), np.array(x2)),
         "x1_exact": (("tau", "time"), np.array(e1)),
         "x2_exact": (("tau", "time"), np.array(e2)),
         "k2": ("tau", np.array([gains_1d(tau, k1) for tau in taus])),
         "ex_x1_paper": ("time_ex", ex["paper"][:, 0]),
         "ex_x2_paper": ("time_ex", ex["paper"][:, 1]),
         "ex_x1_project": ("time_ex", ex["project"][:, 0]),
         "ex_x2_project": ("time_ex", ex["project"][:, 1]),
         "ex_x1_exact": ("time_ex", ex_exact)},
        coords={"tau": list(taus), "time": ("time", t, {"units": "s"}),
                "time_ex": ("time_ex", te, {"units": "s"})},
        attrs={"k1": k1, "dt": dt, "integrator": "rk4 (fixed step)",
               "gains": "k2 = k1 + 1 + tau (NOTES decision 6)",
               "ex_tau": tau_ex, "ex_settling_time": settling_time_1d(tau_ex, 1.0),
               "ex_gains_paper": json.dumps(GAIN_READINGS_1D["paper"]),
               "ex_gains_project": json.dumps(GAIN_READINGS_1D["project"])})


def data_observer_example(t_end=20.0, dt=1e-3, every=10):
    """Fig. 4: the observer example for both observers (``eqn:linObsv``,
    ``eqn:nonlinObsv``), RK4 at ``dt``, kept every ``every``-th sample.

    Returns
    -------
    examples : dict of ObserverExample (thinned), ds : xarray.Dataset
    """
    import xarray as xr

    from .observers import observer_example

    examples = {}
    for kind in ("linear", "fractional"):
        ex = observer_example(kind, t_end=t_end, dt=dt)
        examples[kind] = dataclasses.replace(ex, t=ex.t[::every], states=ex.states[::every],
                                             estimates=ex.estimates[::every])
    first = examples["linear"]
    ds = xr.Dataset(
        {"state": (("time", "component"), first.states),
         "estimate": (("observer", "time", "component"),
                      np.stack([examples[k].estimates for k in examples])),
         "time_to_1e-3": ("observer", [examples[k].time_to(1e-3) for k in examples])},
        coords={"time": ("time", first.t, {"units": "s"}), "observer": list(examples),
                "component": ["y1", "y2"]},
        attrs={"integrator": "rk4 (fixed step)", "dt": dt, "stored_every": every,
               "initial_state": "[1, -1]", "initial_estimate": "[-1, 1]",
               "powers_fractional": "3/5, 1/5", "gains": "l1 = l2 = 1"})
    return examples, ds


def data_lemma1(taus=(-0.2, -0.1), r_min=1e-2, r_max=1e2, n_r=801):
    """Lemma 1: ``f_bar(r)`` (``eqn:funcResidue``) for the paper's fractional powers
    ``alpha1``, ``alpha2`` of each ``tau < 0``, the bound ``2^(1-alpha) - 1`` and
    ``alpha = 1 - log2(1 + eps)``."""
    import xarray as xr

    from .analysis import alpha_for_eps, powers, residual_bound, residual_function

    r = np.geomspace(r_min, r_max, n_r)
    alphas, ts, which = [], [], []
    for tau in taus:
        a1, a2 = powers(tau)
        for a, w in ((a1, "alpha1"), (a2, "alpha2")):
            alphas.append(a), ts.append(tau), which.append(w)
    f = np.array([residual_function(r, a) for a in alphas])
    eps = np.linspace(0.0, 0.5, 201)
    return xr.Dataset(
        {"f": (("power", "r"), f), "bound": ("power", [residual_bound(a) for a in alphas]),
         "f_max": ("power", f.max(axis=1)), "r_at_max": ("power", r[f.argmax(axis=1)]),
         "alpha_of_eps": ("eps", [alpha_for_eps(e) for e in eps])},
        coords={"r": r, "power": np.arange(len(alphas)), "alpha": ("power", alphas),
                "tau": ("power", ts), "which": ("power", which), "eps": eps},
        attrs={"equation": "eqn:funcResidue, ineq:err3"})


def data_proof_terms(results, sets, f_floor=None):
    """The proof terms of every run (:func:`encircle.claims.residual_terms`) on one grid.

    Returns
    -------
    ds : xarray.Dataset
        ``F_norm``, ``r_s_norm``, ``ratio``, ``inv_norm`` over (``run``, ``time``),
        coords ``set``, ``tau`` on ``run``.
    terms : list of dict
        The per-run dicts of :func:`~encircle.claims.residual_terms`.
    """
    import xarray as xr

    from .claims import F_FLOOR, residual_terms

    f_floor = F_FLOOR if f_floor is None else f_floor
    terms = [residual_terms(r, f_floor=f_floor) for r in results]
    stack = lambda k: np.stack([d[k] for d in terms])  # noqa: E731
    ds = xr.Dataset(
        {"F_norm": (("run", "time"), stack("F_norm"), {"units": "m/s^2"}),
         "r_s_norm": (("run", "time"), stack("r_s_norm"), {"units": "m/s^2"}),
         "ratio": (("run", "time"), stack("ratio")),
         "inv_norm": (("run", "time"), stack("inv_norm"))},
        coords={"time": ("time", results[0].t, {"units": "s"}), "run": np.arange(len(results)),
                "set": ("run", list(sets)),
                "tau": ("run", [float(r.params["tau"]) for r in results])},
        attrs={"paper_bound": 1.0, "f_floor": f_floor,
               "equations": "eqn:errDynmFin, eqn:NLerrSP, eqn:normRs, eqn:normMat"})
    return ds, terms


# --------------------------------------------------------------------------------------
# Figure registry
# --------------------------------------------------------------------------------------

@dataclass
class FigureSpec:
    """One figure of the report.

    ``draw = (name, args, kwargs)`` names a figure function of :mod:`encircle.plots` and
    its (picklable) arguments, so that figures can be drawn in worker processes; ``data``
    builds the ``xarray.Dataset`` written beside the figure; ``section`` is one of
    ``"paper"``, ``"claims"``, ``"proof"``, ``"alternative"``.
    """

    stem: str
    label: str
    title: str
    caption: str
    draw: tuple
    data: Callable
    section: str = "paper"

    def figure(self):
        """Draw the figure in this process."""
        from . import plots

        name, args, kwargs = self.draw
        return getattr(plots, name)(*args, **kwargs)


def _call(name, *args, **kwargs):
    return (name, args, kwargs)


def _render(draw, stem, formats, dpi):
    """Draw one figure and save it (runs in a worker process)."""
    from . import plots

    name, args, kwargs = draw
    fig = getattr(plots, name)(*args, **kwargs)
    return [str(p) for p in plots.save_figure(fig, Path(stem), formats=formats, dpi=dpi)]


def _metric_line(m):
    return (f"convergence {m['convergence_time']:.1f} s, peak |v'| {m['peak_dv']:.3g} m/s², "
            f"peak |φ'| {m['peak_dphi']:.3g} rad/s, effort {m['effort']:.4g} m/s, "
            f"smoothness {m['smoothness']:.4g} m/s², time on a speed bound "
            f"{m['time_on_bound']:.1f} s")


def _tau_str(tau):
    return f"{tau:+g}".replace("+0", "0") if tau == 0 else f"{tau:+g}"


# --------------------------------------------------------------------------------------
# Progress
# --------------------------------------------------------------------------------------

class _Progress:
    def __init__(self, enabled, total):
        self.enabled = enabled
        self._p = None
        if enabled:
            from rich.console import Console
            from rich.progress import (BarColumn, MofNCompleteColumn, Progress, TextColumn,
                                       TimeElapsedColumn)

            self.console = Console(stderr=True)
            self._p = Progress(TextColumn("[bold]encircle reproduce[/]"), BarColumn(),
                               MofNCompleteColumn(), TimeElapsedColumn(),
                               TextColumn("{task.description}"), console=self.console,
                               transient=False)
            self._p.start()
            self._task = self._p.add_task("", total=total)

    def step(self, text, advance=1):
        if self._p is not None:
            self._p.update(self._task, advance=advance, description=text)

    def set_total(self, total):
        if self._p is not None:
            self._p.update(self._task, total=total)

    def describe(self, text):
        if self._p is not None:
            self._p.update(self._task, description=text)

    def close(self):
        if self._p is not None:
            self._p.stop()


# --------------------------------------------------------------------------------------
# reproduce
# --------------------------------------------------------------------------------------

def reproduce(out="out", progress=True, *, t_end=150.0, formats=("png", "pdf"), dpi=150,
              threshold=1.0, margin=0.05, workers=None) -> Path:
    """Regenerate every figure of the paper, the data behind it and the claims table.

    Parameters
    ----------
    out : str or Path
        Output directory (created; existing files of the same names are replaced).
    progress : bool
        Show a progress bar on stderr and print a summary line at the end.
    t_end : float
        Horizon of the formation runs (s); the paper's figures use 150 s.
    formats : sequence of str
        Figure formats; ``"png"`` is required (it is embedded in the report).
    dpi : int
        PNG resolution.
    threshold : float
        Convergence threshold (m) of the metrics.
    margin : float
        Relative margin of the claims' rule (:func:`encircle.claims.evaluate`).
    workers : int, optional
        Processes drawing the figures in parallel (default ``min(2, cpu count)``; 0 draws
        them in this process). Saving ~17 figures as PNG and PDF dominates the run time.

    Returns
    -------
    Path
        ``out/report.html``.
    """
    # figures are drawn on matplotlib.figure.Figure (Agg canvas), whatever pyplot's backend
    from . import claims as C
    from . import plots as P
    from .paper import PAPER_TAUS, paper_scenario, paper_scenarios
    from .simulation import simulate_many
    from .targets import PaperManeuver

    formats = tuple(formats)
    if "png" not in formats:
        formats = ("png",) + formats
    t_start = time.perf_counter()
    out = Path(out)
    fig_dir, data_dir = out / "figures", out / "data"
    for d in (out, fig_dir, data_dir):
        d.mkdir(parents=True, exist_ok=True)

    prog = _Progress(progress, total=4 + _N_FIGURES + 2)
    timings = {}
    procs = _start_workers(workers)      # first: their imports overlap the simulations
    try:
        # ---------------------------------------------------------------- simulations
        prog.describe("simulating the ten paper runs (sets A, B x five tau)")
        t0 = time.perf_counter()
        sets = ("A", "B")
        scen = paper_scenarios(sets=sets, taus=PAPER_TAUS)
        runs = simulate_many(scen, t_end=t_end)
        run_sets = [s for s in sets for _ in PAPER_TAUS]
        by = {(s, tau): r for s, tau, r in zip(run_sets, [t for _ in sets for t in PAPER_TAUS], runs)}
        timings["paper runs"] = time.perf_counter() - t0
        prog.step("simulating the alternative (unicycle) target manoeuvre")
        t0 = time.perf_counter()
        alt_target = PaperManeuver("unicycle")
        alt_runs = simulate_many(paper_scenarios(sets=sets, taus=PAPER_TAUS, target=alt_target),
                                 t_end=t_end)
        alt_by = {(s, tau): r for s, tau, r in
                  zip(run_sets, [t for _ in sets for t in PAPER_TAUS], alt_runs)}
        timings["alternative runs"] = time.perf_counter() - t0
        prog.step("simulating the speed observers (set A, tau = -0.1)")
        t0 = time.perf_counter()
        obs_kinds = ("fractional", "linear")
        obs_runs = dict(zip(obs_kinds, simulate_many(
            [paper_scenario("A", -0.1, observer=k) for k in obs_kinds], t_end=t_end)))
        timings["observer runs"] = time.perf_counter() - t0
        prog.step("1-D system, observer example, Lemma 1, proof terms, claims")
        t0 = time.perf_counter()
        ds_1d = data_1d_convergence()
        examples, ds_obs_ex = data_observer_example()
        ds_lemma = data_lemma1()
        ds_proof, terms = data_proof_terms(runs, run_sets)
        table = C.metrics_table(runs, sets=run_sets, threshold=threshold)
        verdicts = C.evaluate(table, margin=margin)
        alt_table = C.metrics_table(alt_runs, sets=run_sets, threshold=threshold)
        alt_verdicts = C.evaluate(alt_table, margin=margin)
        resid = [(s, float(r.params["tau"]), C.residual_summary(r, d))
                 for s, r, d in zip(run_sets, runs, terms)]
        r0 = runs[0]
        lam_sq = ideal_lambda2(r0.offsets, r0.params["R"], r0.params["sigma"])
        timings["analysis"] = time.perf_counter() - t0
        prog.step("drawing figures")

        # ---------------------------------------------------------------- figures
        specs = _figure_specs(P, by, alt_by, obs_runs, ds_1d, examples, ds_obs_ex, ds_lemma,
                              ds_proof, table, verdicts, lam_sq, PAPER_TAUS, t_end)
        t0 = time.perf_counter()
        prog.set_total(4 + len(specs) + 2)
        written = _draw_all(specs, procs, fig_dir, data_dir, formats, dpi, prog)
        timings["figures and data"] = time.perf_counter() - t0

        # ---------------------------------------------------------------- tables
        t0 = time.perf_counter()
        prog.describe("writing claims.csv, claims.md, proof_checks.csv")
        C.claims_csv_frame(table, verdicts).to_csv(out / "claims.csv", index=False)
        _proof_frame(resid).to_csv(out / "proof_checks.csv", index=False)
        md = _claims_md(C, table, verdicts, alt_table, alt_verdicts, resid, margin, threshold,
                        lam_sq)
        (out / "claims.md").write_text(md, encoding="utf-8")
        prog.step("tables written")
        timings["tables"] = time.perf_counter() - t0
        prog.describe("writing report.html")
        total = time.perf_counter() - t_start
        timings["total (before the page)"] = total
        page = _html(C, P, specs, written, out, runs, by, alt_runs, alt_table, alt_verdicts, obs_runs,
                     table, verdicts, resid, ds_1d, ds_obs_ex, lam_sq, margin, threshold,
                     timings, t_end)
        report = out / "report.html"
        report.write_text(page, encoding="utf-8")
        prog.step("report written")
    finally:
        if procs is not None:
            procs.close()
        prog.close()
    if progress:
        held = sum(v.holds for v in verdicts)
        wall = time.perf_counter() - t_start
        print(f"encircle reproduce: {len(specs)} figures, {held}/{len(verdicts)} claims hold "
              f"({', '.join(f'{v.number} {v.text}' for v in verdicts)}); "
              f"report: {report.resolve()} ({wall:.1f} s)")
    return report


class _Workers:
    """Figure-drawing worker processes: fresh interpreters running :func:`_worker_main`.

    They are plain subprocesses, not ``multiprocessing`` children: nothing re-imports the
    caller's ``__main__`` (a script without an ``if __name__ == "__main__"`` guard is safe)
    and nothing is forked from a process whose compiled kernels run threads. They start
    first, so their imports overlap the simulations; each then receives a pickled list of
    figures, draws them and reports one line per figure on stdout.
    """

    def __init__(self, n):
        import os
        import subprocess

        pkg_root = str(Path(__file__).resolve().parents[1])
        env = dict(os.environ)
        env["PYTHONPATH"] = pkg_root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
        env.setdefault("MPLBACKEND", "Agg")
        cmd = [sys.executable, "-c", "from encircle.report import _worker_main; _worker_main()"]
        import tempfile

        # stderr to files, not pipes: a chatty worker must not block on a full pipe
        self._err = [tempfile.TemporaryFile(mode="w+") for _ in range(n)]
        self.procs = [subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                       stderr=err, env=env, text=True) for err in self._err]
        self._tmp = None

    @property
    def n(self):
        return len(self.procs)

    def run(self, batches):
        """Send ``batches[k]`` (a list of ``(draw, stem, formats, dpi)``) to worker k;
        return ``{stem: worker}`` of the figures now pending."""
        import pickle
        import tempfile

        self._tmp = tempfile.TemporaryDirectory(prefix="encircle-figs-")
        pending = {}
        for k, (proc, batch) in enumerate(zip(self.procs, batches)):
            path = Path(self._tmp.name) / f"jobs{k}.pkl"
            path.write_bytes(pickle.dumps(batch, protocol=pickle.HIGHEST_PROTOCOL))
            pending.update({job[1]: k for job in batch})
            try:
                proc.stdin.write(str(path) + "\n")
                proc.stdin.close()
            except (BrokenPipeError, OSError):
                pass                                  # that worker died: drawn below
        return pending

    def collect(self, pending, on_done):
        """Read the workers' reports until they exit, calling ``on_done(stem)`` per figure;
        raise on a worker's error; return the figures still pending (a worker died)."""
        import selectors

        sel = selectors.DefaultSelector()
        for proc in self.procs:
            sel.register(proc.stdout, selectors.EVENT_READ, proc)
        errors = []
        open_ = len(self.procs)
        while open_:
            for key, _ in sel.select():
                line = key.fileobj.readline()
                if not line:
                    sel.unregister(key.fileobj)
                    open_ -= 1
                    continue
                kind, _, rest = line.rstrip("\n").partition("\t")
                stem, _, detail = rest.partition("\t")
                if kind == "OK":
                    pending.pop(stem, None)
                    on_done(stem)
                elif kind == "ERR":
                    pending.pop(stem, None)
                    errors.append((stem, json.loads(detail)))
        for proc in self.procs:
            proc.wait()
        if errors:
            stem, tb = errors[0]
            raise RuntimeError(f"drawing {stem} failed in a worker process:\n{tb}")
        if pending:
            import warnings

            k = next(iter(pending.values()))
            self._err[k].seek(0)
            tail = self._err[k].read()[-2000:]
            warnings.warn(f"a figure worker exited early (code {self.procs[k].returncode}); "
                          f"drawing {len(pending)} figures in this process instead. Its "
                          f"stderr ended with:\n{tail}", RuntimeWarning, stacklevel=3)
        return pending

    def close(self):
        for proc in self.procs:
            if proc.poll() is None:
                proc.kill()                           # only our own workers, by handle
            for f in (proc.stdin, proc.stdout):
                if f is not None and not f.closed:
                    f.close()
            proc.wait()
        for f in self._err:
            f.close()
        if self._tmp is not None:
            self._tmp.cleanup()


def _worker_main():
    """Entry point of a figure worker (see :class:`_Workers`)."""
    import pickle
    import traceback

    import matplotlib

    matplotlib.use("Agg")
    from . import plots  # noqa: F401  (imported while the parent simulates)

    path = sys.stdin.readline().strip()
    if not path:
        return
    jobs = pickle.loads(Path(path).read_bytes())
    for draw, stem, formats, dpi in jobs:
        try:
            _render(draw, stem, formats, dpi)
            print(f"OK\t{stem}", flush=True)
        except Exception:  # noqa: BLE001 - reported to the parent, which raises
            print(f"ERR\t{stem}\t{json.dumps(traceback.format_exc())}", flush=True)


def _start_workers(workers):
    """``workers`` figure processes (default ``min(2, cpu count)``, none on one CPU)."""
    import os

    if workers is None:
        workers = min(2, os.cpu_count() or 1)
        if workers < 2:
            workers = 0
    if workers <= 0:
        return None
    try:
        return _Workers(int(workers))
    except OSError:  # pragma: no cover - cannot start processes: draw in this process
        return None


# relative cost of the figure kinds: the slowest are dealt out first (longest first)
_COST = {"fig_run": 4, "fig_proof_terms": 3, "fig_claims": 3, "fig_1d_convergence": 2,
         "fig_scenario": 2, "fig_observer_example": 2, "fig_lemma1": 2}


def _balance(specs, n):
    """Deal specs to n workers, longest first, each to the least loaded."""
    loads, batches = [0.0] * n, [[] for _ in range(n)]
    for s in sorted(specs, key=lambda s: -_COST.get(s.draw[0], 1)):
        k = loads.index(min(loads))
        batches[k].append(s)
        loads[k] += _COST.get(s.draw[0], 1)
    return batches


def _draw_all(specs, workers, fig_dir, data_dir, formats, dpi, prog):
    """Draw and save every figure (in the workers when there are some) and write its data."""
    written = {s.stem: {"figures": [fig_dir / f"{s.stem}.{f}" for f in formats],
                        "data": data_dir / f"{s.stem}.nc"} for s in specs}
    by_stem = {str(fig_dir / s.stem): s for s in specs}
    left = list(specs)
    if workers is not None:
        batches = [[(s.draw, str(fig_dir / s.stem), formats, dpi) for s in b]
                   for b in _balance(specs, workers.n)]
        prog.describe(f"drawing {len(specs)} figures in {workers.n} processes; writing data")
        pending = workers.run(batches)
        for spec in specs:                       # meanwhile, the data files, here
            spec.data().to_netcdf(written[spec.stem]["data"], engine="h5netcdf")
        pending = workers.collect(pending, lambda stem: prog.step(
            f"{by_stem[stem].label} written"))
        left = [by_stem[stem] for stem in pending]    # a worker died: draw them here
    for spec in left:
        prog.describe(f"{spec.label}: {spec.title}")
        _render(spec.draw, fig_dir / spec.stem, formats, dpi)
        prog.step(f"{spec.label} written")
    if workers is None:
        for spec in specs:
            spec.data().to_netcdf(written[spec.stem]["data"], engine="h5netcdf")
    return written


def _figure_specs(P, by, alt_by, obs_runs, ds_1d, examples, ds_obs_ex, ds_lemma, ds_proof,
                  table, verdicts, lam_sq, taus, t_end):
    specs = []
    a01 = by[("A", -0.1)]

    def snapshot_data():
        ds = a01.to_xarray()
        from .graph import weights

        idx = [int(np.argmin(np.abs(a01.t - t))) for t in SNAPSHOT_TIMES]
        W = weights(a01.positions[idx], a01.params["R"], a01.params["sigma"])
        ds["snapshot_weights"] = (("snapshot", "agent", "agent_j"), W)
        ds = ds.assign_coords(snapshot=("snapshot", a01.t[idx]), agent_j=ds["agent"].values)
        return ds

    specs.append(FigureSpec(
        "fig01_scenario", "Figure 1", "Symmetric target-centric formation (snapshots)",
        "Set A, τ = −0.1 at t = 0, 4 and 60 s: the four UAVs (coloured, arrows = heading), "
        "the target (black star), the desired slots p_t + P_i (squares, circle of radius "
        "δ = 100 m) and the communication links, drawn with width ∝ a_ij (eqn:adj). The "
        "graph starts better connected than the final square (λ₂ = 0.203 vs 0.056) and "
        "peaks while the UAVs pass close to each other.",
        _call("fig_scenario", a01, SNAPSHOT_TIMES), snapshot_data))
    specs.append(FigureSpec(
        "fig02_formation", "Figure 2", "Desired formation for four UAVs",
        "(a) The formation used: P_i = δ[cos ψ_i, sin ψ_i], ψ_i = 2πi/n (NOTES decision 1). "
        "(b) The alternative, as printed in the paper, ψ_i = 2πi/3: UAV 4 lands on UAV 1's "
        "slot, so it cannot be meant; it is not used.",
        _call("fig_formation", 4, 100.0), lambda: data_formation(4, 100.0)))
    specs.append(FigureSpec(
        "fig03_1d_convergence", "Figure 3", "Influence of τ on the 1-D convergence",
        "(a, b) The 1-D system eqn:SysDyn1D from (1, −1) for τ ∈ [−0.4, 0.4] \\ {0}, with the "
        "project's gains k1 = 0.3, k2 = k1 + 1 + τ (NOTES decision 6), simulated by RK4 "
        "(dt = 1 ms); dotted: the closed form eqn:soln1D, which the simulation follows. τ < 0 "
        "reaches 0 in finite time t = x1(0)^−τ/(−τ); τ > 0 decays like a power of t. "
        "(c) The worked example τ = −0.4 with both gain readings: the paper's k1 = −0.3, "
        "k2 = 0.3 (alternative) follows (1 − 0.4t)^(5/2) until it reaches 0 at 2.5 s, then "
        "leaves the origin (unstable); the project's k1 = 0.3, k2 = 0.9 stays at 0.",
        _call("fig_1d_convergence", ds_1d), lambda: ds_1d))
    tt = {k: examples[k].time_to(1e-3) for k in examples}
    fr = examples["fractional"]
    chat = float(np.median(fr.max_abs_error[fr.t > tt["fractional"] + 1.0]))
    specs.append(FigureSpec(
        "fig04_observer_example", "Figure 4", "Linear and nonlinear observers (example)",
        f"The plant eqn:exmpDynm from [1, −1] with the linear observer eqn:linObsv and the "
        f"fractional-power observer eqn:nonlinObsv (powers 3/5, 1/5), both from [−1, 1], "
        f"unit gains, RK4 dt = 1 ms. The estimation error stays below 10⁻³ from "
        f"t = {tt['fractional']:.2f} s (fractional) and {tt['linear']:.2f} s (linear). Once "
        f"settled, the fractional observer's error chatters at about {chat:.0e}: its "
        f"right-hand side is not Lipschitz at zero error, so it settles to the level of the "
        f"integration step, while the linear observer's error keeps decaying exponentially.",
        _call("fig_observer_example", examples), lambda: ds_obs_ex))

    def obs_time(r, thr=1e-3):
        from .metrics import convergence_time

        return convergence_time(r.t, np.abs(r.speeds[:, :r.n] - r.speed_estimates), thr)

    ot = {k: obs_time(r) for k, r in obs_runs.items()}
    rf_ = obs_runs["fractional"]
    ef = np.abs(rf_.speeds[:, :rf_.n] - rf_.speed_estimates).max(axis=1)
    fchat = float(np.median(ef[rf_.t > ot["fractional"] + 5.0])) if np.isfinite(ot["fractional"]) else math.nan
    specs.append(FigureSpec(
        "fig05_observer_run", "Figure 5", "Observer estimating every UAV's speed",
        f"Set A, τ = −0.1: each UAV's speed (solid) and its estimate (dashed), estimates "
        f"starting at (v_min + v_max)/2 = 15 m/s (NOTES decision 5). The fractional observer "
        f"(the paper's) brings every error below 10⁻³ m/s from t = {ot['fractional']:.1f} s, "
        f"the linear baseline from t = {ot['linear']:.1f} s (early on, the linear "
        f"observer's error is the smaller one). The fractional error then stays near "
        f"{fchat:.0e} m/s, the level of the observer's fixed step "
        f"({obs_runs['fractional'].integrator.get('observer_dt', float('nan')):g} s).",
        _call("fig_observer_run", obs_runs),
        lambda: results_dataset(list(obs_runs.values()), "observer", list(obs_runs))))

    lim = P.run_input_limits([by[("A", t)] for t in taus])
    for k, tau in enumerate(taus):
        r = by[("A", tau)]
        m = r.metrics()
        specs.append(FigureSpec(
            f"fig{6 + k:02d}_run_A_tau{_tau_str(tau)}", f"Figure {6 + k}",
            f"Results of the formation controller with {P.tau_label(tau)}",
            f"Set A, {P.tau_label(tau)} (α₁ = {r.params['alpha1']:.3g}, α₂ = {r.params['alpha2']:.3g}): "
            f"(a) trajectories, (b) control inputs on symmetric-log axes with the same limits "
            f"in Figures 6-10, (c) speed and heading, (d) position errors |p_i − p_t − P_i| "
            f"(log axis). {_metric_line(m)}.",
            _call(
                "fig_run", r, input_limits=lim,
                title="set A, " + P.tau_label(tau) + " "
                      f"(α₁ = {r.params['alpha1']:.3g}, α₂ = {r.params['alpha2']:.3g})"),
            (lambda r=r: r.to_xarray())))

    for k, s in enumerate(("A", "B")):
        rs = [by[(s, t)] for t in taus]
        better = "greater" if s == "A" else "smaller"
        specs.append(FigureSpec(
            f"fig{11 + k}_lambda2_{s}", f"Figure {11 + k}",
            f"Connectivity profiles with varying τ, initial condition {s}",
            f"λ₂(t) of the five runs of set {s}, first 25 s (inset: whole run; afterwards "
            f"every run stays at the final square's value). Dashed: λ₂ of the ideal square "
            f"around the target, {lam_sq:.4f}; set {s} starts {better} "
            f"(λ₂(0) = {rs[0].lambda2[0]:.4f}).",
            _call(
                "fig_lambda2", rs, reference=lam_sq, t_max=25.0,
                title=f"connectivity profiles, initial set {s}"),
            (lambda rs=rs: results_dataset(rs, "tau", list(taus)))))

    specs.append(FigureSpec(
        "figC1_claims", "Figure C1", "The paper's four claims, measured",
        "The metrics that decide the claims (Result.metrics(), meanings in the table above) against τ; "
        "circles: set A, squares: set B. Titles give the verdict of the rule stated with "
        "the table.",
        _call("fig_claims", table, verdicts),
        lambda: _table_dataset(table),
        section="claims"))
    specs.append(FigureSpec(
        "figL1_lemma1", "Figure L1", "Lemma 1: the residual function and its bound",
        "(a) f̄(r) of eqn:funcResidue for the paper's fractional powers (τ = −0.2: α1 = 0.6, "
        "α2 = 0.75; τ = −0.1: α1 = 0.8, α2 = 0.889) with the bound 2^(1−α) − 1 of ineq:err3 "
        "(thin lines). (b) α = 1 − log2(1 + ε), the power that guarantees f̄ ≤ ε; dots: "
        "the bound each paper power gives, diamonds: the largest f̄ measured. The bound holds "
        "but is not tight; it is about one ratio of distances in 1-D, not about r_s itself.",
        _call("fig_lemma1", ds_lemma), lambda: ds_lemma, section="proof"))
    specs.append(FigureSpec(
        "figP1_proof_terms", "Figure P1", "The residual r_s against F along every run",
        "Top: ‖F‖ (solid, the z2 row of the homogeneous part of eqn:NLerrSP1) and ‖r_s‖ "
        "(dashed) for every run (τ = 0 has r_s = 0 exactly). Middle: their ratio where ‖F‖ "
        "exceeds 10⁻³ of its maximum (after finite-time convergence both vanish). Bottom: "
        "the true ‖(L_n + B_n)⁻¹‖₂ = 1/λ_min(L_n + B_n) against the paper's bound 1 "
        "(eqn:normMat).",
        _call("fig_proof_terms", ds_proof, t_max=30.0), lambda: ds_proof, section="proof"))

    a_alt = alt_by[("A", -0.1)]
    specs.append(FigureSpec(
        "figU1_unicycle_run_A_tau-0.1", "Figure U1",
        "Alternative reading of the target manoeuvre (unicycle): set A, τ = −0.1",
        "ALTERNATIVE READING (NOTES decision 2): the target's input [0, 0.5 sin(2πt/50)] read "
        "as [v', φ'], so the target loops. Same panels as Figures 6-10. "
        f"{_metric_line(a_alt.metrics())}.",
        _call("fig_run", a_alt, input_limits=lim,
                          title="Alternative (unicycle) target manoeuvre: set A, τ = −0.1"),
        lambda: a_alt.to_xarray(), section="alternative"))
    alt_rs = [alt_by[("A", t)] for t in taus]
    specs.append(FigureSpec(
        "figU2_unicycle_lambda2_A", "Figure U2",
        "Alternative reading (unicycle): connectivity profiles, set A",
        "ALTERNATIVE READING (NOTES decision 2): λ₂(t) for the five τ of set A when the target "
        "flies the unicycle reading of the manoeuvre.",
        _call("fig_lambda2", alt_rs, reference=lam_sq, t_max=25.0,
                              title="Alternative (unicycle) manoeuvre: connectivity, set A"),
        lambda: results_dataset(alt_rs, "tau", list(taus)), section="alternative"))
    for spec in specs:                  # every figure's title starts with its label
        name, args, kwargs = spec.draw
        spec.draw = (name, args, {"label": spec.label, **kwargs})
    return specs


def _table_dataset(table):
    import xarray as xr

    return xr.Dataset.from_dataframe(table.set_index(["set", "tau"]))


def _proof_frame(resid):
    import pandas as pd

    rows = []
    for s, tau, d in resid:
        rows.append({"set": s, "tau": tau, **d})
    return pd.DataFrame(rows)


# --------------------------------------------------------------------------------------
# claims.md
# --------------------------------------------------------------------------------------

def _claims_md(C, table, verdicts, alt_table, alt_verdicts, resid, margin, threshold, lam_sq):
    from .metrics import METRIC_DOCS

    lines = ["# The paper's claims, measured", "",
             f"encircle {__version__}. Runs: sets A and B x tau in {{-0.2, -0.1, 0, 0.1, 0.2}}, "
             "150 s, default reading of the target manoeuvre (Cartesian). Convergence "
             f"threshold {threshold:g} m.", "", "## Verdicts", ""]
    for v in verdicts:
        lines.append(f"- **Claim {v.number} ({v.claim.short}): {v.text}.** {v.evidence()}.")
    lines += ["", "Rule: " + C.rule_text(margin), "", C.verdicts_markdown(verdicts), "",
              "## Metrics per set and tau (Result.metrics())", "", C.table_markdown(table), "",
              "## Glossary", ""]
    lines += [f"- `{k}`: {v}" for k, v in METRIC_DOCS.items()]
    lines += ["", "## The proof's key step (eqn:NLerrSP, eqn:normMat)", "",
              f"Ratio ||r_s|| / ||F|| over the samples where ||F|| > {C.F_FLOOR:g} max ||F||; "
              f"'negligible' would need it <= {C.RESIDUAL_NEGLIGIBLE:g} throughout. The paper "
              "bounds ||(L_n+B_n)^-1|| by 1; the true value is 1/lambda_min(L_n+B_n) "
              f"(ideal square: {_inv_norm_square(resid):.3g}).", "",
              C.residual_markdown(resid), "",
              "## Alternative reading: unicycle target manoeuvre (NOTES decision 2)", ""]
    for v in alt_verdicts:
        lines.append(f"- Claim {v.number} ({v.claim.short}): {v.text}. {v.evidence()}.")
    lines += ["", C.table_markdown(alt_table), ""]
    return "\n".join(lines)


def _inv_norm_square(resid):
    vals = [d["inv_norm_final"] for _, tau, d in resid if tau == 0.0]
    return float(np.median(vals)) if vals else math.nan


# --------------------------------------------------------------------------------------
# report.html
# --------------------------------------------------------------------------------------

_CSS = """
body{font-family:-apple-system,BlinkMacSystemFont,"Segoe UI",Helvetica,Arial,sans-serif;
 max-width:1180px;margin:0 auto;padding:24px 28px 60px;color:#1d1d1f;line-height:1.45;
 background:#fff}
h1{font-size:1.75em;margin:0 0 4px} h2{margin-top:2.2em;border-bottom:2px solid #e4e7eb;
 padding-bottom:4px} h3{margin-top:1.6em}
.sub{color:#555;margin:0 0 18px}
table{border-collapse:collapse;font-size:13px;margin:10px 0 18px}
table.metrics{font-size:12px} table.metrics td,table.metrics th{padding:3px 5px}
th,td{border:1px solid #d9dde3;padding:4px 8px;text-align:right;vertical-align:top}
th{background:#f3f5f8;text-align:center} td.l,th.l{text-align:left}
tr:nth-child(even) td{background:#fafbfc}
.holds{background:#e3f4e6;color:#1b7837;font-weight:700;padding:2px 8px;border-radius:10px;
 white-space:nowrap}
.fails{background:#fbe5e5;color:#b2182b;font-weight:700;padding:2px 8px;border-radius:10px;
 white-space:nowrap}
.summary{display:grid;grid-template-columns:repeat(2,1fr);gap:12px;margin:14px 0 8px}
.card{border:1px solid #d9dde3;border-radius:8px;padding:10px 14px;background:#fbfcfd}
.card h4{margin:0 0 6px;font-size:15px}
.card p{margin:0;font-size:13px;color:#333}
figure{margin:18px 0 30px;padding:0} figure img{max-width:100%;border:1px solid #eceef1}
figcaption{font-size:13.5px;color:#333;margin-top:6px}
figcaption b{color:#000}
.alt{border-left:5px solid #e08e0b;padding-left:14px;background:#fffaf0}
.alttag{display:inline-block;background:#e08e0b;color:#fff;font-size:11px;font-weight:700;
 padding:1px 7px;border-radius:8px;margin-right:6px;letter-spacing:.03em}
code{background:#f3f5f8;padding:1px 4px;border-radius:3px;font-size:92%}
.files a{margin-right:10px;font-size:12.5px}
nav{columns:3;font-size:13.5px;background:#f7f8fa;padding:10px 16px;border-radius:6px}
nav a{display:block;color:#1f5fad;text-decoration:none}
.small{font-size:12.5px;color:#444}
"""


def _e(x) -> str:
    return html.escape(str(x), quote=True)


def _fmt(x, digits=4):
    if isinstance(x, (bool, np.bool_)):
        return "yes" if x else "no"
    if isinstance(x, (int, np.integer)):
        return str(int(x))
    if isinstance(x, (float, np.floating)):
        x = float(x)
        if math.isnan(x):
            return "NaN"
        if math.isinf(x):
            return "never"
        return f"{x:.{digits}g}"
    return str(x)


def _html_table(header, rows, left=1, cls="", text_cols=()):
    """An HTML table; the first ``left`` columns and ``text_cols`` are left-aligned."""
    n = len(header)
    lft = {k for k in range(n) if k < left or k in text_cols or k - n in text_cols}
    h = "".join(f'<th class="{"l" if k in lft else ""}">{_e(c)}</th>' for k, c in enumerate(header))
    body = []
    for row in rows:
        tds = []
        for k, c in enumerate(row):
            cell = c if isinstance(c, _Raw) else _e(c)
            tds.append(f'<td class="{"l" if k in lft else ""}">{cell}</td>')
        body.append("<tr>" + "".join(tds) + "</tr>")
    return f'<table class="{cls}"><thead><tr>{h}</tr></thead><tbody>{"".join(body)}</tbody></table>'


class _Raw(str):
    """A table cell that is already HTML."""


def _badge(ok, yes="holds", no="does not hold"):
    return _Raw(f'<span class="{"holds" if ok else "fails"}">{yes if ok else no}</span>')


def _versions():
    from importlib import metadata

    out = {"python": platform.python_version(), "encircle": __version__}
    for pkg in ("numpy", "scipy", "numba", "matplotlib", "xarray", "h5netcdf", "pandas"):
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:  # pragma: no cover
            out[pkg] = "?"
    out["platform"] = f"{platform.system()} {platform.release()} {platform.machine()}"
    return out


def _figure_html(spec, written, out):
    png = next(p for p in written["figures"] if p.suffix == ".png")
    b64 = base64.b64encode(png.read_bytes()).decode("ascii")
    links = " ".join(f'<a href="{_e(p.relative_to(out).as_posix())}">{_e(p.suffix[1:].upper())}</a>'
                     for p in written["figures"])
    links += f' <a href="{_e(written["data"].relative_to(out).as_posix())}">data (NetCDF)</a>'
    alt = spec.section == "alternative"
    tag = '<span class="alttag">ALTERNATIVE READING</span>' if alt else ""
    return (f'<figure id="{_e(spec.stem)}" class="{"alt" if alt else ""}">'
            f'<img alt="{_e(spec.label)}: {_e(spec.title)} ({_e(spec.stem)})" '
            f'src="data:image/png;base64,{b64}">'
            f'<figcaption>{tag}<b>{_e(spec.label)}. {_e(spec.title)}.</b> {_e(spec.caption)} '
            f'<span class="files">{links} <code>{_e(spec.stem)}</code></span></figcaption>'
            f'</figure>')


def _run_label(r) -> str:
    from .claims import run_label

    return f"set {run_label(r)}, τ = {_tau_str(float(r.params['tau']))}".replace("-", "−")


def _tau_text(tau) -> str:
    from .plots import tau_label

    return tau_label(tau)


def _short(claim) -> str:
    return claim.short.replace("lambda_2", "λ₂")


def _pct(x) -> str:
    return "n/a" if not np.isfinite(x) else f"{x:+.0%}".replace("-", "−")


def _evidence_html(v) -> str:
    parts = []
    for c in v.deciding:
        parts.append(f"set {_e(c.set)}: <code>{_e(c.metric)}</code> {_e(_fmt(c.neg_mean, 4))} "
                     f"(τ&lt;0) vs {_e(_fmt(c.pos_mean, 4))} (τ&gt;0), "
                     f"{_pct(c.relative_difference)} → {'holds' if c.holds else 'does not hold'}")
    return "; ".join(parts)


def _verdict_rows(verdicts):
    rows = []
    for v in verdicts:
        for k, c in enumerate(v.deciding):
            rows.append([f"{v.number}. {_short(v.claim)}" if k == 0 else "",
                         _badge(v.holds) if k == 0 else "", c.set,
                         f"{c.metric} ({c.direction} for τ<0)",
                         ", ".join(_fmt(x) for x in c.neg_values), _fmt(c.neg_mean),
                         ", ".join(_fmt(x) for x in c.pos_values), _fmt(c.pos_mean),
                         _pct(c.relative_difference),
                         _badge(c.holds, "yes", "no"), "yes" if c.all_pairs else "no"])
    head = ["claim", "verdict", "set", "deciding metric", "τ = −0.2, −0.1", "mean τ<0",
            "τ = 0.1, 0.2", "mean τ>0", "difference", "holds in set", "all pairs"]
    return head, rows


def _metrics_table_html(table, docs):
    """Transposed metrics table: one row per metric, one column per run, then the meaning."""
    runs = [f"{r['set']} {_tau_str(float(r['tau']))}".replace("-", "−")
            for _, r in table.iterrows()]
    metrics = [c for c in table.columns if c not in ("set", "tau", "reading")
               and not table[c].isna().all()]
    head = ["metric"] + runs + ["meaning"]
    rows = []
    for m in metrics:
        rows.append([_Raw(f"<code>{_e(m)}</code>")] + [_fmt(x) for x in table[m]] +
                    [_Raw(f"<span class='small'>{_e(docs.get(m, ''))}</span>")])
    return _html_table(head, rows, left=1, cls="metrics", text_cols=(-1,))


def _supporting_table(verdicts):
    sets = []
    for v in verdicts:
        for c in v.supporting:
            if c.set not in sets:
                sets.append(c.set)
    head = ["claim", "metric"]
    for s in sets:
        head += [f"{s}: mean τ<0", f"{s}: mean τ>0", f"{s}: difference"]
    rows = []
    for v in verdicts:
        by_metric = {}
        for c in v.supporting:
            by_metric.setdefault(c.metric, {})[c.set] = c
        for m, cs in by_metric.items():
            row = [f"{v.number}. {_short(v.claim)}", _Raw(f"<code>{_e(m)}</code>")]
            for s in sets:
                c = cs.get(s)
                row += ([_fmt(c.neg_mean), _fmt(c.pos_mean), _pct(c.relative_difference)]
                        if c else ["", "", ""])
            rows.append(row)
    return _html_table(head, rows, left=2)


def _html(C, P, specs, written, out, runs, by, alt_runs, alt_table, alt_verdicts, obs_runs, table,
          verdicts, resid, ds_1d, ds_obs_ex, lam_sq, margin, threshold, timings, t_end):
    from .metrics import METRIC_DOCS

    r0 = runs[0]
    vers = _versions()
    parts = [f"<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>"
             f"<meta name='viewport' content='width=device-width, initial-scale=1'>"
             f"<title>encircle: the paper reproduced</title><style>{_CSS}</style></head><body>"]
    parts.append("<h1>A Generic Formation Controller and State Observer for Multiple Unmanned "
                 "Systems — reproduced and measured</h1>")
    parts.append(f"<p class='sub'>Dutta, Qian, Sun &amp; Pack. Every figure regenerated by "
                 f"<code>encircle reproduce</code> (encircle {_e(__version__)}, "
                 f"{_e(_dt.datetime.now().strftime('%Y-%m-%d %H:%M'))}); the paper shows "
                 f"pictures only, so its four claims are turned into measured verdicts.</p>")

    # summary cards
    cards = []
    for v in verdicts:
        cards.append(f"<div class='card'><h4>Claim {v.number}: τ &lt; 0 gives "
                     f"{_e(_short(v.claim))} {_badge(v.holds)}</h4><p>{_evidence_html(v)}</p></div>")
    neg = [(s, tau, d) for s, tau, d in resid if tau != 0.0]
    worst = max(neg, key=lambda x: x[2]["ratio_max"])
    rmax = worst[2]["ratio_max"]
    rmed = float(np.median([d["ratio_median"] for _, _, d in neg]))
    neg = [d for _, _, d in neg]
    inv_lo = min(d["inv_norm_min"] for _, _, d in resid)
    inv_hi = max(d["inv_norm_max"] for _, _, d in resid)
    cards.append(f"<div class='card'><h4>Proof: residual r_s negligible against F? "
                 f"{_badge(all(d['residual_negligible'] for d in neg), 'yes', 'no')}</h4><p>"
                 f"‖r_s‖/‖F‖ along the {len(neg)} runs with τ ≠ 0: typically {rmed:.2f} "
                 f"(median of the per-run medians), at worst {rmax:.2f} (set {_e(worst[0])}, "
                 f"{_e(_tau_text(worst[1]))}, t = {worst[2]['t_ratio_max']:.1f} s). F dominates "
                 f"(the ratio stays below 1), but r_s is not negligible at the "
                 f"{C.RESIDUAL_NEGLIGIBLE:.0%} level in {sum(not d['residual_negligible'] for d in neg)} "
                 f"of the {len(neg)} runs.</p></div>")
    cards.append(f"<div class='card'><h4>Proof: ‖(L_n+B_n)⁻¹‖ ≤ 1 (eqn:normMat)? "
                 f"{_badge(inv_hi <= 1.0, 'yes', 'no')}</h4><p>Measured along all runs: "
                 f"{inv_lo:.3g} to {inv_hi:.3g}; at the final square "
                 f"{_inv_norm_square(resid):.3g} (= 1/λ_min).</p></div>")
    parts.append("<div class='summary'>" + "".join(cards) + "</div>")

    # contents
    nav = ["<nav>", "<a href='#claims'>The claims, measured</a>",
           "<a href='#figures'>Figures 1-12</a>"]
    nav += [f"<a href='#{_e(s.stem)}'>&nbsp;&nbsp;{_e(s.label)}: {_e(s.title)}</a>"
            for s in specs]
    nav += ["<a href='#proof'>The proof's key step</a>",
            "<a href='#alternative'>Alternative readings</a>",
            "<a href='#settings'>Settings, integrator, versions</a>",
            "<a href='#decisions'>Reading decisions</a>", "<a href='#files'>Files</a>", "</nav>"]
    parts.append("".join(nav))

    # claims
    parts.append("<h2 id='claims'>The claims, measured</h2>")
    parts.append("<p>The paper's Discussion: compared with τ &gt; 0, proper fractional powers "
                 "(−0.5 &lt; τ &lt; 0) give (1) smooth trajectories with less ripples, (2) low "
                 "control effort, (3) less stiff rises and valleys of the connectivity λ₂(t), "
                 "at the price of (4) slower convergence.</p>")
    parts.append(f"<p><b>Rule.</b> {_e(C.rule_text(margin))}</p>")
    head, rows = _verdict_rows(verdicts)
    parts.append(_html_table(head, rows, left=4))
    parts.append("<p class='small'>Supporting metrics (shown, not deciding):</p>")
    parts.append(_supporting_table(verdicts))
    parts.append(f"<h3>Metrics per set and τ (<code>Result.metrics()</code>, threshold "
                 f"{threshold:g} m)</h3>")
    parts.append("<p class='small'>One column per run (set, τ); the last column is the "
                 "glossary (<code>encircle.metrics.METRIC_DOCS</code>). Metrics that are "
                 "undefined for every run (no observer) are left out here; claims.csv has "
                 "them all.</p>")
    parts.append(_metrics_table_html(table, METRIC_DOCS))
    for s in specs:
        if s.section == "claims":
            parts.append(_figure_html(s, written[s.stem], out))

    # figures
    parts.append("<h2 id='figures'>Figures 1-12</h2>")
    parts.append("<p>Numbering as in the paper. One colour per UAV and per τ throughout "
                 "(τ &lt; 0 blue, τ = 0 grey, τ &gt; 0 red; the target is black). Every "
                 "figure's PDF and the NetCDF file of the data drawn are linked below it.</p>")
    for s in specs:
        if s.section == "paper":
            parts.append(_figure_html(s, written[s.stem], out))

    # proof
    parts.append("<h2 id='proof'>The proof's key step, measured</h2>")
    parts.append("<p>The proof of Theorem 1 writes the error dynamics as Ż = F(Z) + R(Z) "
                 "(eqn:NLerrSP1) with the residual r_s = −[(L_n+B_n)⊗I₂]⁻¹(k₁ξ₁ + k₂ξ₂) "
                 "(eqn:errDynmFin), asserts it is negligible via Lemma 1 (eqn:funcResidue) "
                 "and bounds ‖[(L_n+B_n)⊗I₂]⁻¹‖ by 1 (eqn:normMat). Both are measured along "
                 "every run below.</p>")
    for s in specs:
        if s.section == "proof":
            parts.append(_figure_html(s, written[s.stem], out))
    rhead = ["set", "τ", "median ‖r_s‖/‖F‖", "95th pct", "max", "at t (s)",
             f"time share > {C.RESIDUAL_NEGLIGIBLE:g}", "negligible", "min ‖(L_n+B_n)⁻¹‖",
             "max ‖(L_n+B_n)⁻¹‖", "≤ 1 (paper)"]
    rrows = [[s, f"{tau:+g}", _fmt(d["ratio_median"], 3), _fmt(d["ratio_p95"], 3),
              _fmt(d["ratio_max"], 3), _fmt(d["t_ratio_max"], 3),
              "n/a" if not np.isfinite(d["frac_above"]) else f"{d['frac_above']:.0%}",
              _badge(d["residual_negligible"], "yes", "no"), _fmt(d["inv_norm_min"], 3),
              _fmt(d["inv_norm_max"], 3), _badge(d["paper_bound_holds"], "yes", "no")]
             for s, tau, d in resid]
    parts.append(_html_table(rhead, rrows, left=1))
    parts.append(f"<p class='small'>Ratios over the samples where ‖F‖ &gt; {C.F_FLOOR:g} × its "
                 f"maximum in the run. τ = 0 is the linear law, whose residual is zero "
                 f"exactly (ratios ~10⁻¹⁶ are rounding).</p>")

    # alternatives
    parts.append("<h2 id='alternative'>Alternative readings</h2>")
    parts.append("<p>Where NOTES.md offers alternatives, both are shown and labelled: the "
                 "1-D example's gains (Figure 3c), the printed desired angles (Figure 2b) and, "
                 "here, the <b>unicycle reading of the target manoeuvre</b> (the default is "
                 "the Cartesian reading used everywhere else).</p>")
    for s in specs:
        if s.section == "alternative":
            parts.append(_figure_html(s, written[s.stem], out))
    parts.append("<div class='alt'><p><span class='alttag'>ALTERNATIVE READING</span>"
                 "<b>Verdicts under the unicycle manoeuvre</b> (same rule):</p>")
    head, rows = _verdict_rows(alt_verdicts)
    parts.append(_html_table(head, rows, left=4))
    parts.append(_metrics_table_html(alt_table, METRIC_DOCS))
    parts.append("</div>")

    # settings
    parts.append("<h2 id='settings'>Settings, integrator, versions</h2>")
    p = r0.params
    srows = [["UAVs, formation", f"n = {p['n']}, δ = {p['delta']:g} m, ψ_i = 2πi/n"],
             ["speed bounds", f"v ∈ [{p['v_min']:g}, {p['v_max']:g}] m/s (saturated, NOTES 8)"],
             ["communication", f"R = {p['R']:g} m, σ = {p['sigma']:g} (eqn:adj)"],
             ["gains, powers", f"k1 = {p['k1']:g}, k2 = {p['k2']:g}, α1 = 2τ+1, "
                               f"α2 = (2τ+1)/(τ+1), τ ∈ {{−0.2, −0.1, 0, 0.1, 0.2}}"],
             ["neighbours' accelerations", p["neighbour_accel"] + " (NOTES 3)"],
             ["target", f"{p['target']} (default); PaperManeuver(unicycle) as the alternative"],
             ["initial sets", "tab:initcond A and B"],
             ["horizon, output grid", f"{t_end:g} s, every {r0.t[1] - r0.t[0]:g} s"],
             ["observers (Fig. 5)", "fractional: τ_o = −0.4 (powers 3/5, 1/5); linear: powers 1;"
                                    " l1 = l2 = 1; v̂(0) = 15 m/s"],
             ["1-D example (Fig. 3)", f"RK4, dt = {ds_1d.attrs['dt']:g} s, k1 = "
                                      f"{ds_1d.attrs['k1']:g}, k2 = k1 + 1 + τ"],
             ["observer example (Fig. 4)", f"RK4, dt = {ds_obs_ex.attrs['dt']:g} s"],
             ["convergence threshold", f"{threshold:g} m"]]
    parts.append(_html_table(["setting", "value"], srows, left=2))
    integ = r0.integrator
    keys = [k for k in integ if k not in ("steps", "rejected", "forced", "rhs_evaluations",
                                           "limited", "events_truncated")]
    parts.append("<p><b>Integrator of the formation runs</b> (<code>Result.integrator</code>): "
                 + ", ".join(f"{_e(k)} = {_e(integ[k])}" for k in keys) + ".</p>")
    labelled = [(f"{_run_label(r)}", r) for r in runs]
    labelled += [(f"{_run_label(r)}, {k} observer (Fig. 5)", r) for k, r in obs_runs.items()]
    labelled += [(f"{_run_label(r)}, unicycle manoeuvre (alternative)", r) for r in alt_runs]
    irows = [[name, r.integrator.get("method"), r.integrator.get("steps"),
              r.integrator.get("rejected"), r.integrator.get("rhs_evaluations"),
              "yes" if r.integrator.get("limited") else "no"] for name, r in labelled]
    parts.append(_html_table(["run", "method", "steps", "rejected", "rhs evaluations",
                              "step-limited"], irows, left=1))
    parts.append(_html_table(["package", "version"], [[k, v] for k, v in vers.items()], left=2))
    parts.append("<p class='small'>Wall time: " + ", ".join(
        f"{_e(k)} {v:.1f} s" for k, v in timings.items()) + ".</p>")

    # decisions
    parts.append("<h2 id='decisions'>Reading decisions (NOTES.md)</h2>")
    parts.append("<p>Where the paper is ambiguous or wrong, the project took a decision; each "
                 "is a switchable option. Summary of the decisions and their alternatives:</p>")
    drows = [[str(k + 1), t, d, a] for k, (t, d, a) in enumerate(NOTES_DECISIONS)]
    parts.append(_html_table(["#", "topic", "decision (used)", "alternatives"], drows, left=4))

    # files
    parts.append("<h2 id='files'>Files</h2><ul class='small'>")
    parts.append("<li><a href='claims.csv'>claims.csv</a>, <a href='claims.md'>claims.md</a>, "
                 "<a href='proof_checks.csv'>proof_checks.csv</a></li>")
    for s in specs:
        w = written[s.stem]
        parts.append("<li>" + _e(s.label) + ": " + ", ".join(
            f"<a href='{_e(x.relative_to(out).as_posix())}'>{_e(x.relative_to(out).as_posix())}</a>"
            for x in list(w["figures"]) + [w["data"]]) + "</li>")
    parts.append("</ul></body></html>")
    return "\n".join(parts)


if __name__ == "__main__":  # pragma: no cover
    reproduce(sys.argv[1] if len(sys.argv) > 1 else "out")
