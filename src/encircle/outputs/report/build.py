"""``encircle reproduce``: simulate the paper's runs, measure, draw, write the report."""

from __future__ import annotations

import time
from pathlib import Path

from encircle.run.progress import Progress
from encircle.outputs.report.data import (
    data_1d_convergence,
    data_lemma1,
    data_observer_example,
    data_proof_terms,
    ideal_lambda2,
)
from encircle.outputs.report.drawing import draw_all, start_pool
from encircle.outputs.report.page import code_version, page_context, render_claims_md, render_html

__all__ = ["reproduce"]

#: progress steps besides the figures: four simulation/analysis stages, tables, the page
_STAGES = 6


def reproduce(out="out", progress=True, *, t_end=150.0, formats=("png", "pdf"), dpi=150,
              threshold=1.0, margin=0.05, workers=None, beyond=True, starts=True,
              safety=None) -> Path:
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
        Relative margin of the claims' rule (:func:`encircle.paper.claims.evaluate`).
    workers : int, optional
        Processes drawing the figures in parallel (default ``min(2, cpu count)``; 0 draws
        them in this process). A script calling this with workers needs the
        ``if __name__ == "__main__":`` guard (see :mod:`encircle.outputs.report.drawing`).
    beyond : bool or BeyondSettings
        The "beyond the paper" section (:mod:`encircle.outputs.report.beyond`): True for its default
        settings (a 1024-UAV run and two studies, about a minute on two cores), a
        :class:`~encircle.outputs.report.beyond.BeyondSettings` for others, False to skip it. Its
        runs are kept in ``out/beyond/`` as they finish and reused by the next call.
    safety : bool, SafetySettings or None
        The "collision avoidance" section (:mod:`encircle.outputs.report.safety`): True
        for its default settings (W2's first 200 starts without and with the CBF filter,
        about 30 s on two cores; its data is kept in ``out/safety/`` and reused), a
        :class:`~encircle.outputs.report.safety.SafetySettings` for others, False to skip
        it; None (default) follows ``beyond``.
    starts : bool, int or StartsSettings
        The claims over random starts (:mod:`encircle.outputs.report.starts`): True for its
        default settings (20 starts x five tau, a few seconds), a number of starts (``>= 2``),
        a :class:`~encircle.outputs.report.starts.StartsSettings`, or False (or 0) to skip
        them. Written to ``claims_random_starts.csv`` and shown beside the paper's verdicts.

    Returns
    -------
    Path
        ``out/report.html``.
    """
    from encircle.paper import claims as C
    from encircle.measure.metrics import METRIC_DOCS
    from encircle.paper.scenarios import CITATION, PAPER_TAUS, paper_scenario, paper_scenarios
    from encircle.run.simulation import simulate_many
    from encircle.model.targets import PaperManeuver
    from encircle.outputs.report.specs import figure_specs

    formats = tuple(formats)
    if "png" not in formats:
        formats = ("png",) + formats
    t_start = time.perf_counter()
    out = Path(out)
    fig_dir, data_dir = out / "figures", out / "data"
    for d in (out, fig_dir, data_dir):
        d.mkdir(parents=True, exist_ok=True)

    timings = {}
    pool = start_pool(workers)     # first: the workers' imports overlap the simulations
    prog = Progress(_STAGES + 1 + 17, label="encircle reproduce", enabled=progress)
    try:
        prog.describe("simulating the ten paper runs (sets A, B x five tau)")
        t0 = time.perf_counter()
        sets = ("A", "B")
        run_sets = [s for s in sets for _ in PAPER_TAUS]
        run_taus = [t for _ in sets for t in PAPER_TAUS]
        runs = simulate_many(paper_scenarios(sets=sets, taus=PAPER_TAUS), t_end=t_end)
        by = dict(zip(zip(run_sets, run_taus), runs))
        timings["paper runs"] = time.perf_counter() - t0
        prog.advance(1, "simulating the alternative (unicycle) target manoeuvre")
        t0 = time.perf_counter()
        alt_runs = simulate_many(paper_scenarios(sets=sets, taus=PAPER_TAUS,
                                                 target=PaperManeuver("unicycle")), t_end=t_end)
        alt_by = dict(zip(zip(run_sets, run_taus), alt_runs))
        timings["alternative runs"] = time.perf_counter() - t0
        prog.advance(1, "simulating the speed observers (set A, tau = -0.1)")
        t0 = time.perf_counter()
        obs_kinds = ("fractional", "linear")
        obs_runs = dict(zip(obs_kinds, simulate_many(
            # one run of set A per observer; the figure names the observers, the run its set
            [paper_scenario("A", -0.1, observer=k, name=paper_scenario("A", -0.1).name)
             for k in obs_kinds], t_end=t_end)))
        timings["observer runs"] = time.perf_counter() - t0
        from encircle.outputs.report.starts import run_starts, starts_settings

        st_settings = starts_settings(starts)
        st = None
        if st_settings is not None:
            prog.describe(f"simulating the claims over {st_settings.count} random starts "
                          f"(x five tau)")
            st = run_starts(st_settings, PAPER_TAUS, t_end, threshold, margin)
            timings["random starts"] = st.seconds
        prog.advance(1, "1-D system, observer example, Lemma 1, proof terms, claims")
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
        prog.advance(1, "beyond the paper: large swarms")

        specs = figure_specs(by, alt_by, obs_runs, ds_1d, examples, ds_obs_ex, ds_lemma,
                             ds_proof, table, verdicts, lam_sq, PAPER_TAUS, t_end, C.F_FLOOR,
                             threshold, paired=st.verdicts if st is not None else None)
        bx = None
        if beyond is not False and beyond is not None:
            from encircle.outputs.report.beyond import BeyondSettings, beyond_specs, run_beyond

            settings = beyond if isinstance(beyond, BeyondSettings) else BeyondSettings()
            t0 = time.perf_counter()
            bx = run_beyond(out / "beyond", settings, threshold, prog)
            specs += beyond_specs(bx)
            timings["beyond the paper (simulations)"] = time.perf_counter() - t0
        sx = None
        if safety is None:
            safety = beyond is not False and beyond is not None
        if safety is not False:
            from encircle.outputs.report.safety import SafetySettings, run_safety, safety_specs

            t0 = time.perf_counter()
            sx = run_safety(fig_dir, safety if isinstance(safety, SafetySettings) else
                            SafetySettings(), threshold, prog, store_dir=out / "safety")
            specs += safety_specs(sx)
            timings["collision avoidance (simulations, animation)"] = time.perf_counter() - t0
        prog.advance(1, "drawing figures")
        prog.set_total(_STAGES + 1 + len(specs))
        t0 = time.perf_counter()
        written = draw_all(specs, pool, fig_dir, data_dir, formats, dpi, prog)
        timings["figures and data"] = time.perf_counter() - t0

        t0 = time.perf_counter()
        prog.describe("writing claims.csv, claims.md, proof_checks.csv")
        C.claims_csv_frame(table, verdicts).to_csv(out / "claims.csv", index=False)
        _proof_frame(resid).to_csv(out / "proof_checks.csv", index=False)
        if st is not None:
            st.csv_frame().to_csv(out / "claims_random_starts.csv", index=False)
        timings["tables"] = time.perf_counter() - t0
        timings["total (before the page)"] = time.perf_counter() - t_start
        ctx = page_context(C, specs, written, out, runs, alt_runs, alt_table, alt_verdicts,
                           obs_runs, table, verdicts, resid, ds_1d, ds_obs_ex, lam_sq, margin,
                           threshold, timings, t_end)
        ctx["beyond"] = bx.context() if bx is not None else None
        ctx["safety"] = sx.context() if sx is not None else None
        ctx["starts"] = st.context() if st is not None else None
        md = render_claims_md({
            **ctx, "sets": sets, "taus": PAPER_TAUS, "t_end": t_end, "citation": CITATION,
            "code": code_version(), "verdict_objects": verdicts,
            "alt_verdict_objects": alt_verdicts, "verdicts_md": C.verdicts_markdown(verdicts),
            "table_md": C.table_markdown(table), "glossary": METRIC_DOCS,
            "residual_md": C.residual_markdown(resid),
            "alt_table_md": C.table_markdown(alt_table),
            "starts_md": st.markdown() if st is not None else ""})
        (out / "claims.md").write_text(md, encoding="utf-8")
        prog.advance(1, "writing report.html")
        report = out / "report.html"
        report.write_text(render_html(ctx), encoding="utf-8")
        prog.advance(1, "report written")
    finally:
        if pool is not None:
            pool.shutdown(wait=True, cancel_futures=True)
        prog.close()
    if progress:
        held = sum(v.holds for v in verdicts)
        wall = time.perf_counter() - t_start
        print(f"encircle reproduce: {len(specs)} figures, {held}/{len(verdicts)} claims hold "
              f"({', '.join(f'{v.number} {v.text}' for v in verdicts)}); "
              f"report: {report.resolve()} ({wall:.1f} s)")
    return report


def _proof_frame(resid):
    import pandas as pd

    return pd.DataFrame([{"set": s, "tau": tau, **d} for s, tau, d in resid])
