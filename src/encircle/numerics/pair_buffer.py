"""The layout of the pair buffer ``P`` (:mod:`encircle.numerics.pairs`): which block of ``S``
numbers holds what. Plain integers, read by the pair machinery and by the law callbacks
(:mod:`encircle.numerics.callbacks`) alike."""

__all__ = ["DP", "DV", "F", "T0", "AW", "BLOCKS"]

#: blocks: position differences, velocity differences, the terms, scratch (two), weights
DP, DV, F, T0, AW = 0, 1, 2, 3, 5
#: blocks of the buffer (two of scratch from T0, then the weights)
BLOCKS = 6
