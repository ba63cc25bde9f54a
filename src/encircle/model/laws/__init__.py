"""Control laws, one per module, each a :class:`ControlLaw` whose compiled pair term the
engine calls (:mod:`encircle.model.laws.base`). A new law is one new module; the laws are
listed by name in :mod:`encircle.model.laws.registry`."""

from encircle.model.laws.base import NEIGHBOUR_MODES, ControlLaw
from encircle.model.laws.bounded import BoundedConsensus
from encircle.model.laws.fractional import FractionalPower

__all__ = ["ControlLaw", "FractionalPower", "BoundedConsensus", "NEIGHBOUR_MODES"]
