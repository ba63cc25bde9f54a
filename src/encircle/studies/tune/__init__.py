"""Tuning: choose ``tau``, the gains (any scenario key) for a mission's requirements.

The paper offers a *family* of trajectories, "a specific one can be chosen according to the
application requirement", without saying how. A tune file states the requirements as
statistics over the starts (and conditions) a mission expects; :func:`tune` searches the
parameters that meet them and reports what each requirement costs. The tune file's format
and the outputs: :doc:`/formats/tune`.

One concern per module:

=====================  ==============================================================
:mod:`.problem`        the tune file -> :class:`~.problem.TuneProblem`: base runs, space,
                       objectives, constraints
:mod:`.evaluation`     a trial's runs (this process, local pool, Dask), staged with early
                       stopping, and their statistics
:mod:`.search`         the optuna study, seeded per trial and resumable from its journal
:mod:`.outputs`        ``trials.csv``, ``pareto.csv``, ``best/``, ``pareto.png``,
                       ``reference.csv``, ``summary.html``
:mod:`.driver`         :func:`~.driver.tune` and the ``encircle tune`` command
=====================  ==============================================================
"""

from encircle.studies.tune.driver import tune
from encircle.studies.tune.evaluation import statistic
from encircle.studies.tune.outputs import pareto_mask
from encircle.studies.tune.problem import (
    FORMAT,
    STATISTICS,
    Constraint,
    Objective,
    Param,
    TuneError,
    TuneProblem,
    load_tune,
)

__all__ = ["tune", "load_tune", "TuneProblem", "Param", "Objective", "Constraint", "TuneError",
           "STATISTICS", "statistic", "pareto_mask", "FORMAT"]
