"""encircle: decentralized multi-UAV encirclement of a moving target.

Implements, verifies and extends Dutta, Qian, Sun & Pack, "A Generic Formation Controller
and State Observer for Multiple Unmanned Systems". Where the paper is wrong or open, the
reading taken and its alternatives are in :mod:`encircle.paper.errata` (cited in the code as
"reading decision N"); :mod:`encircle.paper.equations` maps the paper's equation labels to
their numbers.

Everything a user needs is importable from here: the scenario and its components, the real
conditions, the targets, the control laws, :func:`simulate` and :class:`Result`, the
metrics, the file loaders, and the studies (:func:`run_sweep`, :func:`tune`,
:func:`run_study`). The subpackages are the layers of the implementation, bottom to top:
``numerics``, ``model``, ``engine``, ``measure``, ``paper``, ``run``, ``io``, ``outputs``,
``studies``, then ``explore`` and ``cli`` (``docs/architecture.md``).
"""

import gc as _gc

from encircle._version import __version__

# The imports below (numpy, numba, the package) make some 10^5 long-lived objects and no
# garbage; the cyclic collector, paused while they run, would walk them again and again:
# 10 % of the import's time (0.04-0.05 s of every command's start here). Re-enabled, it
# would still walk them once in its next young-generation collections (0.02-0.04 s: the
# first imports after this one paid it); moved to the oldest generation first
# (``gc.freeze`` then ``gc.unfreeze``: two list splices, no walk), they wait for a full
# collection, as long-lived objects do. Nothing is frozen for good.
_collecting = _gc.isenabled()
_gc.disable()
try:
    # numerics first: it installs the fingerprint-keyed kernel cache before any kernel exists
    from encircle import numerics as _numerics  # noqa: F401
    from encircle.errors import FileFormatError, ValidationError
    from encircle.model.comm import Comm
    from encircle.model.dynamics import UAVModel
    from encircle.model.faults import Fault, Faults
    from encircle.model.formation import Formation
    from encircle.model.graph import Graph
    from encircle.model.integrator import RK4, Adaptive
    from encircle.model.laws import BoundedConsensus, ControlLaw, FractionalPower
    from encircle.model.laws import FractionalPower as Controller  # the paper's law
    from encircle.model.observers import Observer, observer_example
    from encircle.model.registry import law_class
    from encircle.model.scenario import Scenario
    from encircle.model.sensing import MeasurementNoise
    from encircle.model.targets import (
        Circle, ConstantVelocity, FromCallable, PaperManeuver, Recorded, TargetMotion,
        Waypoints,
    )
    from encircle.model.wind import Wind
    from encircle.model.safety import Safety
    from encircle.model import targets
    from encircle.measure.metrics import METRICS, metrics
    from encircle.paper.scenarios import PAPER_TAUS, paper_scenario, paper_scenarios
    from encircle.run.result import Result
    from encircle.run.simulation import simulate, simulate_file, simulate_many
finally:
    if _collecting:
        _gc.freeze()
        _gc.unfreeze()
        _gc.enable()
    del _collecting

# the file loaders and the studies import more (optuna, dask, matplotlib): on first use
_LAZY = {
    "load_scenario": ("encircle.io.scenario_file", "load_scenario"),
    "ConfigError": ("encircle.io.checking", "ConfigError"),
    "load_sweep": ("encircle.studies.sweep", "load_sweep"),
    "run_sweep": ("encircle.studies.sweep", "run_sweep"),
    "tune": ("encircle.studies.tune", "tune"),
    "load_tune": ("encircle.studies.tune", "load_tune"),
    "load_study": ("encircle.studies.robustness", "load_study"),
    "run_study": ("encircle.studies.robustness", "run_study"),
}


def __getattr__(name):
    if name in _LAZY:
        import importlib

        mod, attr = _LAZY[name]
        value = getattr(importlib.import_module(mod), attr)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'encircle' has no attribute {name!r}")


def __dir__():
    return sorted(__all__)


__all__ = [
    # the scenario and its components
    "Scenario", "Formation", "Graph", "UAVModel", "Observer", "MeasurementNoise",
    "RK4", "Adaptive",
    # real conditions
    "Comm", "Wind", "Fault", "Faults",
    # safety (beyond the paper)
    "Safety",
    # targets
    "TargetMotion", "PaperManeuver", "ConstantVelocity", "Circle", "Waypoints", "Recorded",
    "FromCallable", "targets",
    # control laws
    "ControlLaw", "FractionalPower", "BoundedConsensus", "Controller", "law_class",
    # running and results
    "simulate", "simulate_many", "simulate_file", "Result", "metrics", "METRICS",
    # the paper
    "PAPER_TAUS", "paper_scenario", "paper_scenarios", "observer_example",
    # files and studies
    "load_scenario", "load_sweep", "run_sweep", "tune", "load_tune", "load_study",
    "run_study",
    # errors
    "ValidationError", "FileFormatError", "ConfigError",
    "__version__",
]
