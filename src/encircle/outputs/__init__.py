"""Layer 8, outputs: the figures, the animation (:mod:`.animate`) and the reproduce report
(:mod:`.report`).

Computation and plotting are separate steps: every figure function takes data (results,
observer examples, the report's datasets) and returns a :class:`matplotlib.figure.Figure`;
none simulates. One palette and one naming are used by every figure, the report and the
animation (:mod:`.style`): a colour per UAV and its name ``uav1, uav2, ...``, black for the
``target``, and a diverging map over ``tau`` whose five paper values are fixed anchors.

=========================  ===========================================================
:mod:`.figure`             a figure's creation in the project's style, titles, saving
:mod:`.ticks`              plain-text log ticks, multiples of pi on heading axes
:mod:`.time_axes`          time axes split at the end of the transient
:mod:`.run_panels`         the axes-level panels of a run (trajectories, inputs, ...)
:mod:`.run_figures`        Figs. 6-12: the four-panel figure of a run, ``lambda_2(t)`` of
                           several runs, and the standard per-run plots
:mod:`.paper_figures`      Figs. 1-5: scenario, formation, 1-D system, observers
:mod:`.proof_figures`      Lemma 1 and the proof's residual against ``F``, measured
:mod:`.claims_figure`      the claims' metrics against ``tau``
:mod:`.swarm_plots`        large swarms: statistics instead of one line per UAV
=========================  ===========================================================
"""

__all__: list[str] = []
