"""``encircle reproduce``: every figure of the paper, the data behind it, the claims as a
measured table, and one self-contained HTML page.

:func:`reproduce` simulates the paper's runs (sets A and B, five ``tau``), the alternative
reading of the target manoeuvre, the observer runs, the worked examples and (unless
``beyond=False``) the large-swarm runs of :mod:`.beyond`; then it writes
into ``out``::

    figures/figNN_<name>.png, .pdf   Figures 1-12 of the paper and the extra figures
    data/figNN_<name>.nc             the data behind each figure (NetCDF-4)
    beyond/<run>.nc, timings.json    the runs of the "beyond the paper" section (kept)
    safety/starts.nc, <run>.nc       the collision-avoidance section's data (kept)
    claims.csv, claims.md            metrics per set and tau, then the verdicts
    claims_random_starts.csv         the claims' paired verdicts over random starts
    proof_checks.csv                 the residual r_s against F, ||(L_n+B_n)^-1|| per run
    report.html                      everything on one self-contained page

The package, one concern per module:

=====================  ==============================================================
:mod:`.data`           the figure data builders (``data_*``, ``xarray.Dataset`` each)
:mod:`.specs`          the figures: what each draws and its caption, computed from data
:mod:`.errata`         the errata summary and the reading decisions
:mod:`.beyond`         the "beyond the paper" section: large swarms (Figures B1-B4)
:mod:`.safety`         the "collision avoidance" section (Figures S1, S2, an animation)
:mod:`.starts`         the claims over random starts: paired, interval-valued verdicts
:mod:`.store`          finished runs kept on disk as they finish, reused when they match
:mod:`.drawing`        drawing the figures in a process pool
:mod:`.page`           ``report.html`` and ``claims.md`` from the Jinja2 templates of
                       ``encircle/templates/report/``
:mod:`.build`          :func:`reproduce`
=====================  ==============================================================
"""

from __future__ import annotations

from encircle.outputs.report.build import reproduce
from encircle.outputs.report.data import (
    ONE_D_K1,
    ONE_D_TAUS,
    SNAPSHOT_TIMES,
    data_1d_convergence,
    data_formation,
    data_lemma1,
    data_observer_example,
    data_proof_terms,
    ideal_lambda2,
    results_dataset,
    table_dataset,
)
from encircle.outputs.report.errata import ERRATA, READING_DECISIONS
from encircle.outputs.report.specs import FigureSpec, figure_specs

__all__ = [
    "reproduce",
    "FigureSpec",
    "figure_specs",
    "ERRATA",
    "READING_DECISIONS",
    "ideal_lambda2",
    "data_formation",
    "data_1d_convergence",
    "data_observer_example",
    "data_lemma1",
    "data_proof_terms",
    "results_dataset",
    "table_dataset",
    "SNAPSHOT_TIMES",
    "ONE_D_TAUS",
    "ONE_D_K1",
]
