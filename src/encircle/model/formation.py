"""The desired formation: offsets ``P_i`` of each UAV from the target (``eqn:obj``).

``P_i = delta [cos psi_i, sin psi_i]`` with ``psi_i = 2 pi i / n`` by default (reading
decision 1: the paper's ``2 pi i / 3`` is a typo), or explicit angles, or explicit offsets.
For large swarms, :meth:`Formation.rings` (concentric rings) and :meth:`Formation.lattice`
(a hexagonal-lattice disc) keep neighbours at a fixed spacing, so that the communication
graph stays connected however many UAVs there are (a single polygon of n UAVs at spacing
``s`` has radius ``n s / (2 pi)``: kilometres for hundreds of UAVs, beyond every UAV's range
of the target).

Slots must be distinct: two slots closer than :data:`COINCIDE_RTOL` times the formation's
size (its largest ``|P_i|``) coincide, and such a formation is refused, naming what made
them coincide (explicit ``offsets``, ``angles`` equal modulo ``2 pi``, or a ``delta`` or
``spacing`` so small that the slots round to one point). Two UAVs sent to one point could
never both reach it, and the formation error would never vanish.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field

import numpy as np

from encircle.errors import ValidationError, check_array, check_int, check_real
from encircle.model.limits import (
    ANGLE_MAX,
    DISTANCE_MAX,
    MAX_UAVS,
    POSITION_MAX,
    TURN_RATE_MAX,
    check_magnitude,
)

__all__ = ["Formation", "COINCIDE_RTOL", "closest_slots", "coinciding", "check_orbit_rate"]

#: two slots closer than this fraction of the formation's size coincide: far below any
#: spacing a mission uses, far above the rounding of ``delta [cos psi, sin psi]``
COINCIDE_RTOL = 1e-9


def closest_slots(offsets: np.ndarray) -> tuple[tuple[int, int], float] | None:
    """The closest two slots of ``offsets (n, 2)``, ``((i, j), distance)`` with ``i < j``
    (the first such pair in row order where several tie), or None for
    fewer than two. Every pair up to 64 slots; beyond, a k-d tree's nearest neighbours, in
    O(n log n) time and O(n) memory (every pair of a 16,384-slot lattice would be 2 GB)."""
    off = np.asarray(offsets, float)
    n = off.shape[0]
    if n < 2:
        return None
    if n <= 64:
        gap = np.hypot(*(off[:, None, :] - off[None, :, :]).transpose(2, 0, 1))
        gap[np.diag_indices_from(gap)] = np.inf
        i, j = np.unravel_index(int(np.argmin(gap)), gap.shape)
        return (int(i), int(j)), float(gap[i, j])
    from scipy.spatial import cKDTree

    tree = cKDTree(off)
    dist, _ = tree.query(off, k=2)  # each slot's own row and its nearest other slot
    # every pair at the least distance (a few: ties), measured as the dense path does, the
    # first in row order kept (a duplicated slot may be listed before the slot itself)
    pairs = np.array(sorted(tree.query_pairs(float(dist[:, 1].min()) * (1 + 1e-12))))
    gap = np.hypot(*(off[pairs[:, 0]] - off[pairs[:, 1]]).T)
    k = int(np.argmin(gap))
    return (int(pairs[k, 0]), int(pairs[k, 1])), float(gap[k])


def coinciding(offsets: np.ndarray) -> tuple[int, int] | None:
    """The closest pair ``(i, j)``, ``i < j``, of slots (rows of ``offsets (n, 2)``, found by
    :func:`closest_slots`) when they are closer than :data:`COINCIDE_RTOL` times the
    formation's size, or so close that the squared distance the engine forms their
    distance from (``r_ij`` of ``eqn:adj``) underflows to zero, or None when all are distinct."""
    pair = closest_slots(offsets)
    if pair is None:
        return None
    off = np.asarray(offsets, dtype=float)
    tol = COINCIDE_RTOL * float(np.max(np.hypot(off[:, 0], off[:, 1])))
    (i, j), gap = pair
    return (i, j) if gap <= tol or gap * gap == 0.0 else None


def _distinct(field: str, value, offsets: np.ndarray, what: str) -> None:
    """Raise naming ``field`` when two of ``offsets`` coincide (``what``: why they do)."""
    pair = coinciding(offsets)
    if pair is not None:
        i, j = pair
        raise ValidationError(field, value, f"{what} (slots {i} and {j} coincide: closer than "
                                            f"{COINCIDE_RTOL:g} of the formation's size)")


@dataclass(frozen=True, eq=False)
class Formation:
    """Target-centric formation of ``n`` UAVs.

    Parameters
    ----------
    n : int
        Number of UAVs, ``>= 1`` and ``<= 16384``.
    delta : float
        Radius of the polygon in metres, ``> 0`` and ``<= 1e7`` (ignored when ``offsets``
        is given).
    angles : array (n,), optional
        Desired angles ``psi_i`` in radians, each at most ``1e4`` in magnitude; default
        ``2 pi i / n`` for ``i = 1..n``.
    offsets : array (n, 2), optional
        Explicit desired offsets ``P_i`` in metres (any shape, not only polygons), each
        coordinate at most ``1e7`` in magnitude.
    orbit_rate : float or "auto"
        Angular rate in rad/s (counter-clockwise positive, at most ``1e4`` in magnitude) at
        which the slots rotate about the target, ``P_i(t) = Rot(orbit_rate t) P_i``
        (:mod:`encircle.model.orbit`); 0 (the default): the paper's fixed slots. ``"auto"``:
        the least rate that keeps every slot's inertial speed within the UAVs' speed bounds
        for the target's motion, chosen when the run starts (:func:`~encircle.model.orbit.
        orbit_plan`). The offsets are the slots at ``t = 0``.
    """

    n: int
    delta: float = 100.0
    angles: np.ndarray | None = None
    offsets: np.ndarray | None = field(default=None)
    orbit_rate: float | str = 0.0

    def __post_init__(self):
        n = check_int("formation.n", self.n, ge=1, le=MAX_UAVS)
        object.__setattr__(self, "n", n)
        object.__setattr__(self, "orbit_rate", check_orbit_rate(self.orbit_rate))
        if self.offsets is not None:
            if self.angles is not None:
                raise ValidationError("formation.angles", self.angles,
                                      "omitted when formation.offsets is given")
            off = check_array("formation.offsets", self.offsets, (n, 2))
            check_magnitude("formation.offsets", off, POSITION_MAX, " m")
            delta = float(np.mean(np.hypot(off[:, 0], off[:, 1])))
            # the mean radius of offsets within POSITION_MAX can exceed DISTANCE_MAX (by up
            # to sqrt 2): bounded as a given delta is
            check_magnitude("formation.delta", delta, DISTANCE_MAX, " m")
            _distinct("formation.offsets", self.offsets, off, "one distinct [x, y] per UAV")
            object.__setattr__(self, "offsets", off)
            object.__setattr__(self, "delta", delta)
            return
        delta = check_real("formation.delta", self.delta, gt=0)
        check_magnitude("formation.delta", delta, DISTANCE_MAX, " m")
        object.__setattr__(self, "delta", delta)
        if self.angles is None:
            ang = 2.0 * np.pi * np.arange(1, n + 1) / n
        else:
            ang = check_array("formation.angles", self.angles, (None,))
            if ang.shape[0] != n:
                raise ValidationError("formation.angles", self.angles,
                                      f"a list of n = {n} angles (one per UAV)")
            check_magnitude("formation.angles", ang, ANGLE_MAX, " rad")
            _distinct("formation.angles", self.angles, np.stack([np.cos(ang), np.sin(ang)], -1),
                      f"n = {n} angles distinct modulo 2 pi")
        object.__setattr__(self, "angles", ang)
        off = delta * np.stack([np.cos(ang), np.sin(ang)], axis=-1)
        # distinct angles, and still one point: a delta that rounds the polygon away
        _distinct("formation.delta", delta, off, "large enough for distinct slots")
        object.__setattr__(self, "offsets", off)

    @classmethod
    def regular(cls, n: int, delta: float = 100.0, orbit_rate: float | str = 0.0) -> "Formation":
        """Regular n-gon of radius ``delta`` with ``psi_i = 2 pi i / n``."""
        return cls(n=n, delta=delta, orbit_rate=orbit_rate)

    @property
    def rotating(self) -> bool:
        """Whether the slots rotate (``orbit_rate`` not 0)."""
        return self.orbit_rate != 0.0

    @property
    def rate(self) -> float:
        """The rotation rate the engine runs, rad/s: ``orbit_rate``, or for ``"auto"`` the
        rate chosen for the run (:meth:`resolved`; a :class:`ValidationError` before)."""
        if self.orbit_rate == "auto":
            chosen = self.__dict__.get("_chosen")
            if chosen is None:
                raise ValidationError("formation.orbit_rate", "auto",
                                      "resolved for a horizon first (encircle.model.orbit."
                                      "orbit_plan; simulate does it)")
            return chosen
        return self.orbit_rate

    @property
    def chosen(self) -> bool:
        """Whether ``orbit_rate = "auto"`` has been resolved (:meth:`resolved`)."""
        return self.__dict__.get("_chosen") is not None

    def resolved(self, rate: float) -> "Formation":
        """A copy whose ``"auto"`` rate is ``rate`` for the run (``orbit_rate`` stays
        ``"auto"``, so the scenario is saved as it was given); a number: unchanged."""
        if self.orbit_rate != "auto":
            return self
        out = copy.copy(self)
        object.__setattr__(out, "_chosen", float(check_orbit_rate(rate)))
        return out

    def with_orbit_rate(self, orbit_rate: float | str) -> "Formation":
        """A copy with ``orbit_rate`` changed (validated), the slots as they are."""
        out = copy.copy(self)
        object.__setattr__(out, "orbit_rate", check_orbit_rate(orbit_rate))
        out.__dict__.pop("_chosen", None)
        return out

    @classmethod
    def rings(cls, n: int, spacing: float, first_radius: float | None = None,
              stagger: bool = True, orbit_rate: float | str = 0.0) -> "Formation":
        """Concentric rings around the target, filled from the inside out.

        Ring ``k = 0, 1, ...`` has radius ``r_k = first_radius + k spacing`` and holds
        ``floor(2 pi r_k / spacing)`` slots evenly spaced at angles ``2 pi i / m_k`` (plus half
        a slot on odd rings when ``stagger``), so neighbours on a ring are about ``spacing``
        apart (at least ``2 r sin(spacing / 2r) > 0.95 spacing``) and rings are ``spacing``
        apart. The outermost ring holds the
        remaining UAVs, evenly spaced. The target flies at the centre.

        Parameters
        ----------
        n : int
            Number of UAVs, ``>= 1``.
        spacing : float
            Ring and slot spacing in metres, ``> 0``.
        first_radius : float, optional
            Radius of the innermost ring, ``>= spacing`` (default ``spacing``: 6 slots).
        stagger : bool
            Rotate odd rings by half a slot.
        orbit_rate : float or "auto"
            As in :class:`Formation`.
        """
        n = check_int("formation.n", n, ge=1, le=MAX_UAVS)
        spacing = check_real("formation.spacing", spacing, gt=0)
        r0 = spacing if first_radius is None else check_real(
            "formation.first_radius", first_radius, ge=spacing)
        off, k = [], 0
        while len(off) < n:
            r = r0 + k * spacing
            m = min(int(np.floor(2.0 * np.pi * r / spacing + 1e-9)), n - len(off))
            ph = (np.pi / m if (stagger and k % 2 == 1) else 0.0)
            a = ph + 2.0 * np.pi * np.arange(m) / m
            off.extend(np.stack([r * np.cos(a), r * np.sin(a)], axis=-1))
            k += 1
        off = np.asarray(off)
        _distinct("formation.spacing", spacing, off, "large enough for distinct slots")
        return cls(n=n, offsets=off, orbit_rate=orbit_rate)

    @classmethod
    def lattice(cls, n: int, spacing: float, orbit_rate: float | str = 0.0) -> "Formation":
        """The ``n`` slots of a hexagonal (triangular) lattice of side ``spacing`` closest to
        the target, excluding the centre slot, where the target itself flies.

        Lattice points ``spacing (i + j / 2, j sqrt(3) / 2)``; slots are taken by distance from
        the centre, ties (points of one distance shell) in order of angle from the ``+x`` axis,
        counter-clockwise from ``0``. The disc is six-fold symmetric when ``n`` fills whole
        shells (6, 12, 18, 30, 36, ...); otherwise the last shell is part-filled. Every slot's
        nearest neighbours are exactly ``spacing`` away.

        Parameters
        ----------
        n : int
            Number of UAVs, ``>= 1``.
        spacing : float
            Lattice side in metres, ``> 0``.
        orbit_rate : float or "auto"
            As in :class:`Formation`.
        """
        n = check_int("formation.n", n, ge=1, le=MAX_UAVS)
        spacing = check_real("formation.spacing", spacing, gt=0)
        K = int(np.ceil(np.sqrt(n / 3.0))) + 2  # hexagon rings 1..K hold 3K(K+1) > n slots
        i, j = np.meshgrid(np.arange(-2 * K, 2 * K + 1), np.arange(-2 * K, 2 * K + 1))
        i, j = i.ravel(), j.ravel()
        x = i + 0.5 * j
        y = (np.sqrt(3.0) / 2.0) * j
        r2 = np.rint(i * i + i * j + j * j).astype(np.int64)  # exact squared distance / s^2
        ang = np.mod(np.arctan2(y, x), 2.0 * np.pi)
        ang = np.where(ang > 2.0 * np.pi - 1e-12, 0.0, ang)
        keep = r2 > 0
        order = np.lexsort((ang[keep], r2[keep]))[:n]
        off = spacing * np.stack([x[keep][order], y[keep][order]], axis=-1)
        _distinct("formation.spacing", spacing, off, "large enough for distinct slots")
        return cls(n=n, offsets=off, orbit_rate=orbit_rate)

    def __eq__(self, other):
        return isinstance(other, Formation) and self.n == other.n and \
            np.array_equal(self.offsets, other.offsets) and self.orbit_rate == other.orbit_rate

    def __hash__(self):
        return hash((self.n, self.offsets.tobytes(), self.orbit_rate))


def check_orbit_rate(value: object) -> float | str:
    """``formation.orbit_rate`` validated: a finite number of rad/s at most
    :data:`~encircle.model.limits.TURN_RATE_MAX` in magnitude, or ``"auto"``."""
    if isinstance(value, str):
        if value == "auto":
            return value
        raise ValidationError("formation.orbit_rate", value, _ORBIT_ALLOWED)
    if isinstance(value, (bool, bytes)):
        raise ValidationError("formation.orbit_rate", value, _ORBIT_ALLOWED)
    try:
        rate = check_real("formation.orbit_rate", value, ge=-TURN_RATE_MAX, le=TURN_RATE_MAX)
    except ValidationError:
        raise ValidationError("formation.orbit_rate", value, _ORBIT_ALLOWED) from None
    return rate + 0.0  # -0.0 is 0: fixed slots


_ORBIT_ALLOWED = (f"a finite number of rad/s within [-{TURN_RATE_MAX:g}, {TURN_RATE_MAX:g}] "
                  "(counter-clockwise positive; 0: fixed slots), or \"auto\"")
