"""Sweeps: a base scenario, a grid over any of its fields and/or random initial states, run
in chunks through the batched compiled engine, locally or on a Dask cluster, into a store
that never loses finished work. The sweep file's format: :doc:`/formats/sweep`.

One concern per module:

=====================  ==============================================================
:mod:`.file`           the sweep file -> a validated :class:`~.file.Sweep`
:mod:`.plan`           any run of a sweep's definition, rebuilt alone from its id
:mod:`.store`          the resumable store (``--out DIR``): manifest, chunks, summary
:mod:`.executor`       the chunks of missing runs: this process, local workers or Dask
=====================  ==============================================================
"""

from encircle.studies.sweep.executor import STAT_COLUMNS, compute_chunk, engine_runs, run_sweep
from encircle.studies.sweep.file import Sweep, load_sweep, sweep_from_dict
from encircle.studies.sweep.store import FORMAT, SweepError

__all__ = ["Sweep", "SweepError", "load_sweep", "sweep_from_dict", "run_sweep", "compute_chunk",
           "engine_runs", "STAT_COLUMNS", "FORMAT"]
