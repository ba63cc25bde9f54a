"""The paper: its citation, its equation numbers, its parameters and initial-condition sets
(``tab:initcond``, Simulation Results).

The code names every equation by its LaTeX label (``eqn:controllerCJ``); a reader of the
paper sees numbers. :data:`EQUATION_NUMBERS` maps one to the other and :func:`eq` writes
both (``"Eq. (14) eqn:controllerCJ"``). The numbers are those of the paper's source, counted
as LaTeX counts them: one per row of each numbered ``equation``, ``align`` and ``eqnarray``
environment unless the row says ``\\nonumber``; a label on an unnumbered row names the next
numbered row.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np

from encircle.model.laws import FractionalPower as Controller
from encircle.model.dynamics import UAVModel
from encircle.errors import ValidationError, check_choice
from encircle.model.formation import Formation
from encircle.model.graph import Graph
from encircle.model.scenario import Scenario
from encircle.model.targets import PaperManeuver

__all__ = ["CITATION", "EQUATION_NUMBERS", "eq", "INITIAL_SETS", "PAPER_TAUS",
           "paper_scenario", "paper_scenarios"]

#: The paper encircle implements, as its source states it (the source names no journal,
#: volume or year: it is a manuscript in the Automatica ``autart`` template).
CITATION = {
    "authors": ("Rajdeep Dutta", "Chunjiang Qian", "Liang Sun", "Daniel Pack"),
    "title": "A Generic Formation Controller and State Observer for Multiple Unmanned Systems",
    "venue": "manuscript prepared for Automatica (Elsevier autart template); "
             "no year is given in the source",
    "text": "R. Dutta, C. Qian, L. Sun and D. Pack, \"A Generic Formation Controller and State "
            "Observer for Multiple Unmanned Systems\", manuscript prepared for Automatica "
            "(autart template), year not stated in the source.",
}

#: LaTeX label -> the number the paper prints for it (``eqn:obj`` is the objective (8)-(10)
#: and named by its first row, as ``\\ref`` would).
EQUATION_NUMBERS = {
    "eqn:nghbor": 1, "eqn:DminusA": 2, "eqn:adj": 3, "eqn:lapc": 4, "eqn:model": 5,
    "eqn:obj": 8, "eqn:ConIPij": 11, "eqn:controlIP": 12, "eqn:ConIPij_new": 13,
    "eqn:controllerCJ": 14, "eqn:nonlnDE": 15, "eqn:ModelStSp": 16, "eqn:candLypv": 17,
    "eqn:candP": 18, "eqn:candLypDerv": 19, "eqn:LypCandDerv": 20, "eqn:dynmEnhanced": 21,
    "eqn:dynmMASineq": 22, "eqn:allMASMatrix": 23, "eqn:LaplSep": 24, "eqn:fullErrDEq": 25,
    "eqn:errDynmPre": 26, "eqn:errDynmFin": 27, "eqn:errDynmFinApprox": 28, "ineq:Lypv": 29,
    "eqn:NLerrSP": 30, "eqn:NLerrSP1": 31, "eqn:dotV1": 32, "eqn:ineqV1dot": 33,
    "eqn:normRs": 34, "eqn:normMat": 35, "eqn:normRs1": 36, "eqn:errfuncRes": 37,
    "eqn:ineqPij": 38, "eqn:funcResidue": 39, "ineq:err1": 40, "ineq:err2": 41,
    "ineq:err3": 42, "ineq:err4": 44, "eqn:ineqRs": 47, "eqn:DervCand2": 48,
    "eqn:SysDyn1D": 49, "eqn:nonlin2ndODE": 50, "eqn:solnGenX1": 51, "eqn:solnGenX2": 52,
    "eqn:specialInCond": 53, "eqn:subst1D": 54, "eqn:consRel1D": 55, "eqn:soln1D": 56,
    "eqn:solnExmp1D": 57, "eqn:stateTrnsfmEstm": 58, "eqn:nonlnrObs": 59,
    "eqn:exmpDynm": 60, "eqn:linObsv": 61, "eqn:nonlinObsv": 62,
}


def eq(label: str) -> str:
    """``'Eq. (14) eqn:controllerCJ'``: the paper's number beside the label.

    Raises
    ------
    KeyError
        ``label`` is not one of :data:`EQUATION_NUMBERS` (a typo in a caption fails loudly).
    """
    return f"Eq. ({EQUATION_NUMBERS[label]}) {label}"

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
    for name, v in (("sets", sets), ("taus", taus)):
        if isinstance(v, (str, bytes)) or not isinstance(v, Iterable):
            raise ValidationError(name, v, "a sequence (a list or tuple)")
    return [paper_scenario(s, t, **overrides) for s in sets for t in taus]
