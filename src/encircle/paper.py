"""The paper's parameters and initial-condition sets (``tab:initcond``, Simulation Results)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .laws import FractionalPower as Controller
from .dynamics import UAVModel
from .errors import check_choice
from .formation import Formation
from .graph import Graph
from .scenario import Scenario
from .targets import PaperManeuver

__all__ = ["INITIAL_SETS", "PAPER_TAUS", "paper_scenario", "paper_scenarios"]

#: ``tab:initcond``: rows ``[x (m), y (m), v (m/s), phi (rad)]`` of UAVs 1-4.
INITIAL_SETS = {
    "A": np.array([[18.2249, 71.4778, 8.0, 0.0],
                   [-11.6509, 97.6854, 8.5, 0.7854],
                   [-1.4301, 133.4849, 9.0, 1.5708],
                   [3.8123, 103.1000, 9.5, 2.3562]]),
    "B": np.array([[-12.2025, -13.1759, 5.0, 0.0],
                   [-35.1523, 109.6072, 5.5, 0.7854],
                   [131.2880, 89.3857, 6.0, 1.5708],
                   [65.2199, 134.8779, 6.5, 2.3562]]),
}

#: Cases 1-5 of the Simulation Results.
PAPER_TAUS = (-0.2, -0.1, 0.0, 0.1, 0.2)


def paper_scenario(set: str = "A", tau: float = -0.1, **overrides) -> Scenario:
    """The paper's scenario for initial set ``"A"`` or ``"B"`` and power parameter ``tau``.

    ``delta = 100 m``, ``v in [5, 25] m/s``, ``R = 300 m``, ``sigma = 10``, ``k1 = 1``,
    ``k2 = 1.6``, ``psi_i = 2 pi i / 4`` (reading decision 1), the target's Cartesian
    manoeuvre (decision 2). ``overrides`` go to :meth:`Scenario.replace` (e.g. ``k2=2.0``,
    ``target=PaperManeuver("unicycle")``, ``observer="fractional"``).
    """
    check_choice("set", set, tuple(INITIAL_SETS))
    scen = Scenario(
        initial=INITIAL_SETS[set].copy(),
        formation=Formation.regular(4, delta=100.0),
        target=PaperManeuver("cartesian"),
        graph=Graph(R=300.0, sigma=10.0),
        controller=Controller(tau=tau, k1=1.0, k2=1.6),
        uav=UAVModel(v_min=5.0, v_max=25.0),
        name=f"{set} tau={tau:+g}",
    )
    return scen.replace(**overrides) if overrides else scen


def paper_scenarios(sets: Sequence[str] = ("A", "B"), taus: Sequence[float] = PAPER_TAUS,
                    **overrides) -> list[Scenario]:
    """The paper's ten runs (sets A and B, five ``tau``) in that order."""
    return [paper_scenario(s, t, **overrides) for s in sets for t in taus]
