"""The desired formation: offsets ``P_i`` of each UAV from the target (``eqn:obj``).

``P_i = delta [cos psi_i, sin psi_i]`` with ``psi_i = 2 pi i / n`` by default (reading
decision 1: the paper's ``2 pi i / 3`` is a typo), or explicit angles, or explicit offsets.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .errors import ValidationError, check_array, check_int, check_real

__all__ = ["Formation"]


@dataclass(frozen=True, eq=False)
class Formation:
    """Target-centric formation of ``n`` UAVs.

    Parameters
    ----------
    n : int
        Number of UAVs, ``>= 1``.
    delta : float
        Radius of the polygon in metres, ``> 0`` (ignored when ``offsets`` is given).
    angles : array (n,), optional
        Desired angles ``psi_i`` in radians; default ``2 pi i / n`` for ``i = 1..n``.
    offsets : array (n, 2), optional
        Explicit desired offsets ``P_i`` in metres (any shape, not only polygons).
    """

    n: int
    delta: float = 100.0
    angles: np.ndarray | None = None
    offsets: np.ndarray | None = field(default=None)

    def __post_init__(self):
        n = check_int("formation.n", self.n, ge=1)
        object.__setattr__(self, "n", n)
        if self.offsets is not None:
            if self.angles is not None:
                raise ValidationError("formation.angles", self.angles,
                                      "omitted when formation.offsets is given")
            off = check_array("formation.offsets", self.offsets, (n, 2))
            object.__setattr__(self, "offsets", off)
            object.__setattr__(self, "delta", float(np.mean(np.hypot(off[:, 0], off[:, 1]))))
            return
        delta = check_real("formation.delta", self.delta, gt=0)
        object.__setattr__(self, "delta", delta)
        if self.angles is None:
            ang = 2.0 * np.pi * np.arange(1, n + 1) / n
        else:
            ang = np.asarray(self.angles, dtype=float)
            if ang.ndim != 1 or ang.shape[0] != n:
                raise ValidationError("formation.angles", self.angles,
                                      f"a list of n = {n} angles (one per UAV)")
            ang = check_array("formation.angles", ang, (n,))
        object.__setattr__(self, "angles", ang)
        off = delta * np.stack([np.cos(ang), np.sin(ang)], axis=-1)
        object.__setattr__(self, "offsets", off)

    @classmethod
    def regular(cls, n: int, delta: float = 100.0) -> "Formation":
        """Regular n-gon of radius ``delta`` with ``psi_i = 2 pi i / n``."""
        return cls(n=n, delta=delta)

    def __eq__(self, other):
        return isinstance(other, Formation) and self.n == other.n and \
            np.array_equal(self.offsets, other.offsets)

    def __hash__(self):
        return hash((self.n, self.offsets.tobytes()))
