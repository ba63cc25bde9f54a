"""encircle: decentralized multi-UAV encirclement of a moving target.

Implements, verifies and extends Dutta, Qian, Sun & Pack, "A Generic Formation Controller
and State Observer for Multiple Unmanned Systems" (see ``docs`` and NOTES on the paper).
"""

__version__ = "0.1.0"

from .control import Controller  # noqa: E402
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

__all__ = [
    "Controller", "Formation", "Graph", "MeasurementNoise", "Observer", "PAPER_TAUS", "Result",
    "Scenario", "UAVModel", "ValidationError", "observer_example", "paper_scenario",
    "paper_scenarios", "simulate", "simulate_many", "targets", "tune", "__version__",
]
