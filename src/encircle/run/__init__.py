"""Layer 7, running: :func:`~.simulation.simulate` (:func:`~.simulation.simulate_file` for a
scenario file) and the :class:`~.result.Result` it returns.

Also the batch path that measures many runs without building Results
(:mod:`.batch_metrics`) and the progress bar (:mod:`.progress`).
"""

__all__: list[str] = []
