"""Control laws, one per module; the engine calls only their compiled pair term
(:mod:`encircle.laws.base`). A new law is one new module and one line in ``LAWS``."""

from .base import NEIGHBOUR_MODES, ControlLaw
from .bounded import BoundedConsensus
from .fractional import FractionalPower

__all__ = ["ControlLaw", "FractionalPower", "BoundedConsensus", "LAWS", "NEIGHBOUR_MODES",
           "make_law"]

#: law name (``controller.law`` in files) -> class
LAWS = {
    FractionalPower.law: FractionalPower,
    BoundedConsensus.law: BoundedConsensus,
}


def make_law(name: str = "fractional", **params) -> ControlLaw:
    """The law called ``name`` with ``params``; a ValidationError names a bad choice."""
    from ..errors import check_choice

    check_choice("controller.law", name, tuple(LAWS))
    return LAWS[name](**params)
