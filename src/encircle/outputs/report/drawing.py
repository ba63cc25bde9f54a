"""Drawing and saving the report's figures, in worker processes.

A :class:`concurrent.futures.ProcessPoolExecutor` with the ``spawn`` start method: fresh
interpreters, nothing forked from a process whose compiled kernels run threads. Like any
``spawn`` pool, it re-imports the calling script in each worker, so a script calling
:func:`encircle.outputs.report.reproduce` needs the usual ``if __name__ == "__main__":`` guard
(the ``encircle`` command has it).
"""

from __future__ import annotations

import multiprocessing
import os
from concurrent.futures import Future, ProcessPoolExecutor
from pathlib import Path

__all__ = ["render", "start_pool", "draw_all", "COST", "plot_function"]

#: relative cost of the figure kinds: the slowest are submitted first
COST = {"run_figures.fig_run": 4, "proof_figures.fig_proof_terms": 3,
        "claims_figure.fig_claims": 3, "paper_figures.fig_1d_convergence": 2,
        "paper_figures.fig_scenario": 2, "paper_figures.fig_observer_example": 2,
        "proof_figures.fig_lemma1": 2, "swarm_plots.fig_swarm_snapshot": 4,
        "swarm_plots.fig_swarm_run": 3}


def plot_function(name: str):
    """The figure function ``name``, ``"module.function"`` of a module of
    :mod:`encircle.outputs` (``"run_figures.fig_run"``, ``"swarm_plots.fig_rounds"``)."""
    import importlib

    mod, _, fn = name.rpartition(".")
    if not mod:
        raise ValueError(f"figure function {name!r}: expected 'module.function' of a module "
                         "of encircle.outputs")
    return getattr(importlib.import_module(f"encircle.outputs.{mod}"), fn)


def render(draw, stem, formats, dpi) -> list[str]:
    """Draw one figure (``draw = (figure function name, args, kwargs)``) and save it as
    ``stem.<format>``; returns the paths written."""
    import matplotlib

    matplotlib.use("Agg")
    from encircle.outputs.figure import save_figure

    name, args, kwargs = draw
    fig = plot_function(name)(*args, **kwargs)
    return [str(p) for p in save_figure(fig, Path(stem), formats=formats, dpi=dpi)]


def _warm() -> int:
    """Import the plotting code in a worker while the parent simulates."""
    from encircle.outputs import claims_figure, paper_figures, proof_figures, run_figures  # noqa: F401

    return os.getpid()


def start_pool(workers=None) -> ProcessPoolExecutor | None:
    """A pool of ``workers`` processes (default ``min(2, cpu count)``, none on one CPU),
    already importing the plotting code; None to draw in this process."""
    if workers is None:
        workers = min(2, os.cpu_count() or 1)
        if workers < 2:
            workers = 0
    if workers <= 0:
        return None
    try:
        pool = ProcessPoolExecutor(int(workers), mp_context=multiprocessing.get_context("spawn"))
        for _ in range(int(workers)):
            pool.submit(_warm)
    except OSError:  # pragma: no cover - cannot start processes: draw in this process
        return None
    return pool


def draw_all(specs, pool, fig_dir, data_dir, formats, dpi, progress) -> dict:
    """Draw and save every figure (in ``pool`` when given) and write its data file.

    Returns ``{stem: {"figures": [paths], "data": path}}``. A figure that fails raises
    ``RuntimeError`` naming it (with the worker's exception as the cause).
    """
    written = {s.stem: {"figures": [Path(fig_dir) / f"{s.stem}.{f}" for f in formats],
                        "data": Path(data_dir) / f"{s.stem}.nc"} for s in specs}
    if pool is None:
        for spec in specs:
            progress.describe(f"{spec.label}: {spec.title}")
            render(spec.draw, Path(fig_dir) / spec.stem, formats, dpi)
            spec.data().to_netcdf(written[spec.stem]["data"], engine="h5netcdf")
            progress.advance(1, f"{spec.label} written")
        return written
    progress.describe(f"drawing {len(specs)} figures in {pool._max_workers} processes; "
                      "writing data")
    order = sorted(specs, key=lambda s: -COST.get(s.draw[0], 1))
    futures: dict[Future, object] = {
        pool.submit(render, s.draw, str(Path(fig_dir) / s.stem), tuple(formats), dpi): s
        for s in order}
    for spec in specs:                       # meanwhile, the data files, here
        spec.data().to_netcdf(written[spec.stem]["data"], engine="h5netcdf")
    from concurrent.futures import as_completed

    for fut in as_completed(futures):
        spec = futures[fut]
        try:
            fut.result()
        except Exception as e:
            for other in futures:
                other.cancel()
            raise RuntimeError(f"drawing {spec.stem} failed in a worker process: "
                               f"{type(e).__name__}: {e}") from e
        progress.advance(1, f"{spec.label} written")
    return written
