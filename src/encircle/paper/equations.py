"""The paper's equations by label and number, and its full citation.

The code cites the paper's equations by their LaTeX labels (``eqn:controllerCJ``); a reader
of the printed paper sees numbers. :data:`EQUATIONS` maps each label to the number printed
beside it, counted over the paper's numbered displays in order (62 in all): every line of a
numbered ``align`` or ``eqnarray`` display gets a number unless it is marked unnumbered, an
``equation`` gets one, starred displays get none. A label placed on an unnumbered line of a
display takes the number printed on that display.

>>> from encircle.paper.equations import cite, equation_number
>>> equation_number("eqn:controllerCJ")
'(14)'
>>> cite("eqn:model")
'Eqs. (5)-(7) (eqn:model)'
"""

from __future__ import annotations

from dataclasses import dataclass

from encircle.errors import ValidationError

__all__ = ["Equation", "EQUATIONS", "PAPER", "equation_number", "cite", "paper_citation"]


@dataclass(frozen=True)
class Equation:
    """One labelled display of the paper.

    Attributes
    ----------
    label : str
        The LaTeX label, e.g. ``"eqn:controllerCJ"``.
    number : int
        The number printed beside the labelled line.
    last : int
        The last number of the display when the label covers several numbered lines
        (``eqn:model`` is (5)-(7)); equal to ``number`` otherwise.
    section : str
        The paper's section that holds it.
    what : str
        What it states, in a few words.
    """

    label: str
    number: int
    last: int
    section: str
    what: str

    @property
    def numbers(self) -> str:
        """``"(14)"`` or, for a label over several lines, ``"(5)-(7)"``."""
        return f"({self.number})" if self.last == self.number else f"({self.number})-({self.last})"


_S2 = "2 Problem Description"
_S3 = "3 Decentralized Formation Controller"
_S4 = "4 Concerns to the Connectivity"
_S5 = "5 Nonlinear State Observer"

_TABLE = [
    ("eqn:nghbor", 1, 1, _S2, "neighbourhood of agent i: agents within range R"),
    ("eqn:DminusA", 2, 2, _S2, "Laplacian L = D - A"),
    ("eqn:adj", 3, 3, _S2, "edge weight a_ij = exp(-sigma r_ij / R) within R"),
    ("eqn:lapc", 4, 4, _S2, "Laplacian entries"),
    ("eqn:model", 5, 7, _S2, "UAV model: unicycle with speed as a state, p'' = M u"),
    ("eqn:obj", 8, 10, _S2, "control objective: target-centred regular polygon"),
    ("eqn:ConIPij", 11, 11, _S3, "linear pairwise law"),
    ("eqn:controlIP", 12, 12, _S3, "linear consensus controller (the baseline, tau = 0)"),
    ("eqn:ConIPij_new", 13, 13, _S3, "fractional-power pairwise law"),
    ("eqn:controllerCJ", 14, 14, _S3, "fractional-power consensus controller"),
    ("eqn:nonlnDE", 15, 15, _S3, "pairwise error dynamics, second-order form"),
    ("eqn:ModelStSp", 16, 16, _S3, "pairwise error dynamics, state-space form"),
    ("eqn:candLypv", 17, 17, _S3, "Lyapunov candidate V"),
    ("eqn:candP", 18, 18, _S3, "vector Q of the Lyapunov candidate"),
    ("eqn:candLypDerv", 19, 19, _S3, "time derivative of Q"),
    ("eqn:LypCandDerv", 20, 20, _S3, "time derivative of V"),
    ("eqn:dynmEnhanced", 21, 21, _S3, "closed-loop dynamics of agent i"),
    ("eqn:dynmMASineq", 22, 22, _S3, "agent dynamics with the residual terms delta"),
    ("eqn:allMASMatrix", 23, 23, _S3, "all agents in Laplacian form"),
    ("eqn:LaplSep", 24, 24, _S3, "Laplacian split into L_n + B_n and the target's row"),
    ("eqn:fullErrDEq", 25, 25, _S3, "UAV rows of the stacked dynamics"),
    ("eqn:errDynmPre", 26, 26, _S3, "error dynamics with residuals xi_1, xi_2"),
    ("eqn:errDynmFin", 27, 27, _S3, "error dynamics solved for the error"),
    ("eqn:errDynmFinApprox", 28, 28, _S3, "error dynamics without residuals"),
    ("ineq:Lypv", 29, 29, _S3, "finite-time Lyapunov inequality"),
    ("eqn:NLerrSP", 30, 30, _S3, "error dynamics, state-space form with residual r_s"),
    ("eqn:NLerrSP1", 31, 31, _S3, "homogeneous part F plus residual R"),
    ("eqn:dotV1", 32, 32, _S3, "derivative of the Lyapunov function V_1"),
    ("eqn:ineqV1dot", 33, 33, _S3, "bound on that derivative"),
    ("eqn:normRs", 34, 34, _S3, "norm bound on the residual r_s"),
    ("eqn:normMat", 35, 35, _S3, "claimed bound on the inverse of (L_n + B_n)"),
    ("eqn:normRs1", 36, 36, _S3, "residual bound with that claim"),
    ("eqn:errfuncRes", 37, 37, _S3, "residual function f of a pair"),
    ("eqn:ineqPij", 38, 38, _S3, "inequality the pair residual must satisfy"),
    ("eqn:funcResidue", 39, 39, _S3, "one-dimensional residual function f(r) (Lemma 1)"),
    ("ineq:err1", 40, 40, _S3, "Lemma 1, sum form"),
    ("ineq:err2", 41, 41, _S3, "Lemma 1, difference form"),
    ("ineq:err3", 42, 43, _S3, "residual bound 2^(1 - alpha) - 1 for r < 1"),
    ("ineq:err4", 44, 44, _S3, "residual bound for r > 1, first step"),
    ("eqn:ineqRs", 47, 47, _S3, "residual bounded by the errors"),
    ("eqn:DervCand2", 48, 48, _S3, "derivative dominated by the homogeneous part"),
    ("eqn:SysDyn1D", 49, 49, _S4, "one-dimensional fractional-power double integrator"),
    ("eqn:nonlin2ndODE", 50, 50, _S4, "the same as a second-order ODE"),
    ("eqn:solnGenX1", 51, 51, _S4, "trial solution x1(t)"),
    ("eqn:solnGenX2", 52, 52, _S4, "its derivative x2(t)"),
    ("eqn:specialInCond", 53, 53, _S4, "special initial condition x2(0) = -x1(0)^(1 + tau)"),
    ("eqn:subst1D", 54, 54, _S4, "trial solution substituted"),
    ("eqn:consRel1D", 55, 55, _S4, "gain relation for the special solution"),
    ("eqn:soln1D", 56, 56, _S4, "special solution"),
    ("eqn:solnExmp1D", 57, 57, _S4, "worked example, tau = -2/5"),
    ("eqn:stateTrnsfmEstm", 58, 58, _S5, "observer coordinates z, w"),
    ("eqn:nonlnrObs", 59, 59, _S5, "speed observer"),
    ("eqn:exmpDynm", 60, 60, _S5, "two-state example system"),
    ("eqn:linObsv", 61, 61, _S5, "linear observer of the example"),
    ("eqn:nonlinObsv", 62, 62, _S5, "fractional-power observer of the example"),
]

#: label -> :class:`Equation`, in the paper's order
EQUATIONS: dict[str, Equation] = {row[0]: Equation(*row) for row in _TABLE}

#: The paper this package implements (as printed on its title page).
PAPER: dict = {
    "title": "A Generic Formation Controller and State Observer for Multiple Unmanned Systems",
    "authors": ("Rajdeep Dutta", "Chunjiang Qian", "Liang Sun", "Daniel Pack"),
    "affiliations": (
        "Computational Mechanics Laboratory, Indian Institute of Science, Bangalore, India",
        "Department of Electrical and Computer Engineering, University of Texas at San Antonio, USA",
        "Department of Mechanical and Aerospace Engineering, New Mexico State University, USA",
        "Department of Electrical Engineering, University of Tennessee at Chattanooga, USA",
    ),
    "keywords": ("Multi-agent system", "Formation control", "Network connectivity",
                 "Nonlinear controller", "Fractional power", "Nonlinear observer"),
}


def _get(label: str) -> Equation:
    try:
        return EQUATIONS[label]
    except KeyError:
        raise ValidationError("label", label, "a label of the paper's equations, e.g. "
                              "'eqn:controllerCJ' (see encircle.paper.equations.EQUATIONS)") from None


def equation_number(label: str) -> str:
    """The printed number of the paper's equation ``label``: ``"(14)"`` or ``"(5)-(7)"``.

    Raises
    ------
    ValidationError
        Field ``"label"``, for a label the paper does not have.
    """
    return _get(label).numbers


def cite(label: str) -> str:
    """A reference a reader can find in the paper and in the code: ``"Eq. (14) (eqn:controllerCJ)"``."""
    eq = _get(label)
    word = "Eq." if eq.last == eq.number else "Eqs."
    return f"{word} {eq.numbers} ({label})"


def paper_citation() -> str:
    """The full citation of the paper: authors and title."""
    a = PAPER["authors"]
    names = ", ".join(a[:-1]) + " and " + a[-1]
    return f'{names}, "{PAPER["title"]}."'
