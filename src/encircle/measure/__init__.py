"""Layer 4, measuring: figures of merit of runs, from their arrays.

:mod:`.metrics` (one run), :mod:`.metrics_kernel` (a batch, compiled), :mod:`.separation`
(the closest pairs and close approaches), :mod:`.paired` (paired comparisons over common
starts: interval, test, multiplicity, effect size) and :mod:`.linear_margin` (the loop at
``tau = 0`` linearised under messages: delay margins, the held messages' offset). Functions
of arrays and the model; they never run a simulation, and name the run they read by
:class:`~.run_record.RunRecord`.
"""

__all__: list[str] = []
