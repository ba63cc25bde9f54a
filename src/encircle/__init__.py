"""encircle: decentralized multi-UAV encirclement of a moving target.

Implements, verifies and extends Dutta, Qian, Sun & Pack, "A Generic Formation Controller
and State Observer for Multiple Unmanned Systems". Where the paper is wrong or open, the
reading taken and its alternatives are in :mod:`encircle.errata` (cited in the code as
"reading decision N"); :mod:`encircle.equations` maps the paper's equation labels to their
numbers.
"""

__version__ = "0.1.0"

import gc as _gc  # noqa: E402

# The imports below (numpy, numba, the package) make some 10^5 long-lived objects and no
# garbage; the cyclic collector, paused while they run, would walk them again and again:
# 10 % of the import's time (0.04-0.05 s of every command's start here).
_collecting = _gc.isenabled()
_gc.disable()
try:
    from . import engine  # noqa: E402,F401  (first: installs the fingerprint-keyed kernel cache)

    from .laws import BoundedConsensus, ControlLaw, FractionalPower  # noqa: E402
    from .laws import FractionalPower as Controller  # noqa: E402  (the paper's law; the 0.1 name)
    from .dynamics import UAVModel  # noqa: E402
    from .errors import ValidationError  # noqa: E402
    from .formation import Formation  # noqa: E402
    from .graph import Graph  # noqa: E402
    from .observers import Observer, observer_example  # noqa: E402
    from .paper import PAPER_TAUS, paper_scenario, paper_scenarios  # noqa: E402
    from .result import Result  # noqa: E402
    from .scenario import Scenario  # noqa: E402
    from .sensing import MeasurementNoise  # noqa: E402
    from .simulation import simulate, simulate_many  # noqa: E402
    from .tune import tune  # noqa: E402  (the function; the module stays encircle.tune)
    from . import targets  # noqa: E402
finally:
    if _collecting:
        _gc.enable()
    del _collecting

__all__ = [
    "BoundedConsensus", "ControlLaw", "Controller", "FractionalPower", "Formation", "Graph", "MeasurementNoise", "Observer", "PAPER_TAUS", "Result",
    "Scenario", "UAVModel", "ValidationError", "observer_example", "paper_scenario",
    "paper_scenarios", "simulate", "simulate_many", "targets", "tune", "__version__",
]
