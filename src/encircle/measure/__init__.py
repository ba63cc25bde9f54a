"""Layer 4, measuring: figures of merit of runs, from their arrays.

:mod:`.metrics` (one run), :mod:`.metrics_kernel` (a batch, compiled) and :mod:`.separation`
(the closest pairs and close approaches). Functions of arrays and the model; they never run a
simulation.
"""

__all__: list[str] = []
