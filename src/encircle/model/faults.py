"""UAV faults at given times, and what the survivors do about them.

Each :class:`Fault` names a UAV (1-based, as in ``Result.events``), a time and a kind:

``"drop"``
    The UAV leaves the swarm: it no longer hears or is heard by anyone (so it holds speed and
    heading, flying straight on) and is no longer part of the formation (its formation error
    is NaN from then on: not plotted, not counted by the metrics) nor of the graph: from its
    drop time on, ``lambda_2`` is that of the UAVs still flying and the target (0 once every
    UAV dropped out), and it has no connectivity events (``"lost"``, ``"regained"``).
``"silent"``
    It stops sending: the others no longer see it (their links to it vanish), but it still
    hears them and the target and flies on under its own controller.
``"stuck"``
    Its inputs ``[v', phi']`` freeze at their value when the fault strikes (the speed bound
    still acts); it still sends, so the others keep using it as a neighbour.

A fault strikes at the start of the first integrator step at or after its time: the adaptive
method cuts a step there, so it is exact; ``rk4`` rounds up to its step grid (``dt``).

``reslot`` (``formation.reslot`` in files): ``"none"`` keeps every slot (a drop leaves a
hole); ``"redistribute"`` closes the formation up again at each drop, by its shape
(:func:`reslot_shape`, read from the initial offsets, so a formation written to a file as
its offsets keeps its rule):

``"polygon"``
    Any formation that is not one of the two below (the paper's n-gon, given angles or
    offsets, any slots all on one circle). The survivors take the regular ``(n-1)``-gon of
    their mean radius, centred on the target, with the least total angular motion: over
    the rotations that put a vertex on a survivor's current slot (an optimum of a sum of
    absolute angle changes sits at such a rotation), the assignment of survivors to
    vertices with the least sum of angular distances
    (``scipy.optimize.linear_sum_assignment``).
``"rings"``
    :meth:`Formation.rings <encircle.model.formation.Formation.rings>`. Only the dropped
    UAV's ring closes up: its survivors take the regular polygon of that ring's radius with
    the least angular motion (the polygon rule on the ring); every other ring keeps its
    slots.
``"lattice"``
    :meth:`Formation.lattice <encircle.model.formation.Formation.lattice>` of 7 UAVs or more.
    The survivors take the slots of the lattice of one UAV fewer (the disc without its
    last-filled slot): the hole passes outwards along a shortest chain of neighbouring slots
    to the last-filled one (each step to the neighbour nearest it), every UAV on the chain
    moving one slot, one spacing, into the hole the next leaves; nobody moves when the
    dropped UAV held the last-filled slot. The disc stays a compact hexagonal lattice, no
    UAV travels farther than one spacing per drop (a single UAV sent from the rim into the
    hole would have as little total motion, but cross the disc), and a drop moves
    O(sqrt n) slots.

The engine receives the moves as a table of ``[uav, x, y]`` rows (:func:`slot_moves`), rows
``FT_MV0:FT_MV1`` of each fault's entry in the fault table (:func:`fault_table`): O(n) for
a polygon's drop, O(ring) for a ring's and O(sqrt n) for a lattice's.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from encircle.errors import ValidationError, check_choice, check_int, check_real

__all__ = ["Fault", "Faults", "random_faults", "FAULT_KINDS", "RESLOT", "RESLOT_SHAPES", "redistribute",
           "reslot_shape", "fault_table", "slot_moves", "formation_error", "FT_T", "FT_UAV",
           "FT_KIND", "FT_STRUCK", "FT_U0", "FT_U1", "FT_RESLOT", "FT_MV0", "FT_MV1",
           "FT_COLUMNS"]

FAULT_KINDS = ("drop", "silent", "stuck")
RESLOT = ("none", "redistribute")
#: what ``reslot = "redistribute"`` does, by the formation's shape (module docstring)
RESLOT_SHAPES = ("polygon", "rings", "lattice")
#: columns of the engine's fault table: time, uav (0-based), kind code, struck (0/1), frozen
#: inputs v', phi', moves the slots (0/1), its slot moves: rows FT_MV0:FT_MV1 of the moves
#: table (:func:`slot_moves`; engine.conditions reads them)
FT_T, FT_UAV, FT_KIND, FT_STRUCK, FT_U0, FT_U1, FT_RESLOT, FT_MV0, FT_MV1 = range(9)
FT_COLUMNS = 9


@dataclass(frozen=True)
class Fault:
    """One fault: UAV ``uav`` (1-based) at time ``t`` (s, ``>= 0``), of ``kind``."""

    uav: int
    t: float
    kind: str = "drop"

    def __post_init__(self):
        object.__setattr__(self, "uav", check_int("faults.uav", self.uav, ge=1))
        object.__setattr__(self, "t", check_real("faults.t", self.t, ge=0))
        object.__setattr__(self, "kind", check_choice("faults.kind", self.kind, FAULT_KINDS))


def random_faults(n: int, fraction: float, t: tuple[float, float], kind: str = "drop",
                  seed: int = 0, exclude: Iterable[int] = ()) -> tuple[Fault, ...]:
    """``round(fraction n)`` faults of ``kind`` on distinct UAVs drawn at random, at times
    uniform on ``t = (t0, t1)`` (``[random_faults]`` in files): "5 % of the UAVs fail
    between 10 s and 60 s" without listing them.

    The draw is a function of ``seed`` and ``n`` alone, so every run of a sweep meets the
    same faults (common random numbers) and a larger ``fraction`` fails a superset of the
    UAVs a smaller one fails, at the same times: a sweep over the fraction compares like with
    like. UAVs in ``exclude`` (1-based: those with a listed ``[[faults]]`` entry) are never
    drawn.
    """
    n = check_int("formation.n", n, ge=1)
    fraction = check_real("random_faults.fraction", fraction, ge=0, le=1)
    if not isinstance(t, (tuple, list)) or len(t) != 2:
        raise ValidationError("random_faults.t", t, "[t0, t1], 0 <= t0 <= t1 (s)")
    t0 = check_real("random_faults.t", t[0], ge=0)
    t1 = check_real("random_faults.t", t[1], ge=t0)
    kind = check_choice("random_faults.kind", kind, FAULT_KINDS)
    seed = check_int("random_faults.seed", seed, ge=0, le=2**31 - 1)
    rng = np.random.default_rng(seed)
    order = rng.permutation(n) + 1  # the UAVs in the order they fail as the fraction grows
    times = t0 + (t1 - t0) * rng.random(n)  # the time of each UAV of `order`
    skip = set(int(u) for u in exclude)
    pool = [(int(u), float(tt)) for u, tt in zip(order, times) if int(u) not in skip]
    k = min(int(round(fraction * n)), len(pool))
    return tuple(Fault(uav=u, t=tt, kind=kind) for u, tt in pool[:k])


def _fault(k: int, f) -> Fault:
    """Entry ``k`` of a fault list as a :class:`Fault` (a Fault, or a table of its fields)."""
    if isinstance(f, Fault):
        return f
    fields = ("uav", "t", "kind")
    if not isinstance(f, dict) or not {"uav", "t"} <= set(f) or not set(f) <= set(fields):
        raise ValidationError(f"faults[{k}]", f, "a Fault or a table with uav, t and "
                                                 "optionally kind")
    return Fault(**f)


@dataclass(frozen=True)
class Faults:
    """The faults of a scenario (in time order) and the reslot policy."""

    faults: tuple = ()
    reslot: str = "none"

    def __post_init__(self):
        if isinstance(self.faults, (str, bytes, dict)) or not isinstance(self.faults, Iterable):
            raise ValidationError("faults", self.faults, "a list of Fault or of tables "
                                                         "{uav, t, kind}")
        fs = tuple(_fault(k, f) for k, f in enumerate(self.faults))
        order = sorted(range(len(fs)), key=lambda k: fs[k].t)  # stable: ties keep their order
        object.__setattr__(self, "faults", tuple(fs[k] for k in order))
        # where each fault was in the list as given (a file's [[faults]] order), for messages;
        # not a field: faults equal in time order are equal, whatever order they came in
        object.__setattr__(self, "_given", tuple(order))
        object.__setattr__(self, "reslot", check_choice("formation.reslot", self.reslot, RESLOT))

    def _index(self, k: int) -> int:
        """Where fault ``k`` (in time order) was in the list as given."""
        given = getattr(self, "_given", None)  # absent on an instance unpickled from before
        return given[k] if given is not None else k

    def key(self, k: int, name: str) -> str:
        """The key of field ``name`` of fault ``k`` (in time order) as a scenario file spells
        it: ``faults[i].name``, ``i`` its place in the list as given."""
        return f"faults[{self._index(k)}].{name}"

    def check(self, n: int) -> None:
        """Each fault's UAV among the ``n``, one fault per UAV (ValidationError naming
        ``faults[i].uav``; of two faults of a UAV, the later in the list as given)."""
        seen = set()
        for _, k in sorted((self._index(k), k) for k in range(len(self.faults))):
            f = self.faults[k]
            if f.uav > n:
                raise ValidationError(self.key(k, "uav"), f.uav, f"<= n = {n}")
            if f.uav in seen:
                raise ValidationError(self.key(k, "uav"), f.uav, "one fault per UAV")
            seen.add(f.uav)

    def __bool__(self) -> bool:
        return bool(self.faults)

    def reslot_steps(self, offsets: np.ndarray) -> list[tuple[int, float, np.ndarray,
                                                              np.ndarray]]:
        """The slot moves of each drop under ``reslot = "redistribute"`` (module docstring):
        ``[(k, t, uavs (m,), new offsets (m, 2))]`` for fault ``k`` (in time order) at time
        ``t``, the 0-based UAVs whose slot moves and their new slots; empty under ``"none"``.
        A drop that leaves no survivor moves nothing (no entry)."""
        off = np.asarray(offsets, float)
        if self.reslot == "none" or not any(f.kind == "drop" for f in self.faults):
            return []
        shape = reslot_shape(off)
        n = off.shape[0]
        alive = np.ones(n, dtype=bool)
        cur = off.copy()
        chain = _LatticeChain(off) if shape == "lattice" else None
        out = []
        for k, f in enumerate(self.faults):
            if f.kind != "drop":
                continue
            d = f.uav - 1
            m = int(alive.sum())  # survivors before the drop, d among them
            alive[d] = False
            if m == 1:
                break
            if chain is not None:
                idx, new = chain.drop(d, m)
                cur[idx] = new
                out.append((k, f.t, idx, new))
                continue
            idx = np.flatnonzero(alive)
            if shape == "rings":  # the dropped UAV's ring only
                r = np.hypot(cur[:, 0], cur[:, 1])
                idx = idx[np.abs(r[idx] - r[d]) <= 1e-9 * max(r[d], 1e-300)]
                if idx.size == 0:
                    out.append((k, f.t, idx, np.zeros((0, 2))))
                    continue
            cur[idx] = redistribute(cur[idx])
            out.append((k, f.t, idx, cur[idx].copy()))
        return out

    def offsets_over_time(self, offsets: np.ndarray) -> list[tuple[float, np.ndarray]]:
        """``[(t, offsets (n, 2))]``: the desired offsets from each time on (the first at 0;
        a full copy per drop: :meth:`reslot_steps` gives the moves alone)."""
        cur = np.asarray(offsets, float).copy()
        out = [(0.0, cur)]
        for _, t, idx, new in self.reslot_steps(offsets):
            cur = cur.copy()
            cur[idx] = new
            out.append((t, cur))
        return out

    def records(self) -> list[dict]:
        """The faults as ``Result.events`` entries (each strikes within the run:
        :func:`encircle.model.limits.check_run` refuses a time after the horizon)."""
        return [{"time": f.t, "uav": f.uav, "event": "fault", "kind": f.kind}
                for f in self.faults]


class _LatticeChain:
    """The lattice re-slot (module docstring) of ``Formation.lattice(n, s)``'s offsets: slots
    by axial coordinates ``(i, j)`` (position ``s (i + j / 2, j sqrt(3) / 2)``), their filling
    rank (the offsets' order) and who holds each."""

    _STEPS = ((1, 0), (-1, 0), (0, 1), (0, -1), (1, -1), (-1, 1))  # the six neighbours

    def __init__(self, off: np.ndarray):
        s = float(np.hypot(off[:, 0], off[:, 1]).min())  # the spacing: the first shell's
        jj = np.rint(off[:, 1] / (s * np.sqrt(3.0) / 2.0)).astype(np.int64)
        ii = np.rint(off[:, 0] / s - jj / 2.0).astype(np.int64)
        self.off = off
        self.key = list(zip(ii.tolist(), jj.tolist()))  # slot of rank r (= UAV r at start)
        self.rank = {c: r for r, c in enumerate(self.key)}
        self.holder = {c: r for r, c in enumerate(self.key)}  # occupied slot -> UAV
        self.slot = list(self.key)  # UAV -> its slot

    def _path(self, a, b) -> list:
        """A shortest chain of neighbouring slots of the current lattice from ``a`` to
        ``b``: each step to the neighbour nearest ``b`` (ties: the lower rank); a search if
        that ever stalls (it does not on a disc)."""
        def dist(c):  # 4 |c - b|^2 / s^2, an integer: ties compare exactly
            dx, dy = c[0] - b[0], c[1] - b[1]
            return (2 * dx + dy) ** 2 + 3 * dy * dy

        path, c, dc = [a], a, dist(a)
        holder, rank = self.holder, self.rank
        while c != b:
            best = None
            for di, dj in self._STEPS:
                q = (c[0] + di, c[1] + dj)
                if q in holder:
                    cand = (dist(q), rank[q], q)
                    if best is None or cand < best:
                        best = cand
            if best is None or best[0] >= dc:
                return self._search(a, b)
            dc, c = best[0], best[2]
            path.append(c)
        return path

    def _search(self, a, b) -> list:
        from collections import deque

        prev, todo = {a: None}, deque([a])
        while todo:
            c = todo.popleft()
            if c == b:
                break
            for di, dj in self._STEPS:
                q = (c[0] + di, c[1] + dj)
                if q not in prev and (q in self.holder or q == a):
                    prev[q] = c
                    todo.append(q)
        path = [b]
        while path[-1] != a:
            path.append(prev[path[-1]])
        return path[::-1]

    def drop(self, d: int, m: int) -> tuple[np.ndarray, np.ndarray]:
        """UAV ``d`` drops out of ``m`` survivors (ranks ``0 ... m-1``): the hole passes along
        a chain to the last-filled slot (rank ``m - 1``), each UAV on it moving one slot.
        Returns the movers ``(k,)`` and their new offsets ``(k, 2)``."""
        hole, last = self.slot[d], self.key[m - 1]
        del self.holder[hole]
        path = self._path(hole, last) if hole != last else [hole]
        movers = []
        for a, b in zip(path, path[1:]):  # the UAV on b moves to a
            u = self.holder.pop(b)
            self.holder[a] = u
            self.slot[u] = a
            movers.append(u)
        idx = np.array(movers, dtype=np.int64)
        new = self.off[[self.rank[self.slot[u]] for u in movers]].reshape(-1, 2)
        return idx, new


def _angdist(a, b):
    d = np.abs(np.mod(a - b + np.pi, 2 * np.pi) - np.pi)
    return d


def reslot_shape(offsets) -> str:
    """What ``reslot = "redistribute"`` does for a formation of these initial offsets
    ``(n, 2)`` (one of :data:`RESLOT_SHAPES`, module docstring): ``"lattice"`` if they are
    :meth:`Formation.lattice <encircle.model.formation.Formation.lattice>`'s slots (spacing:
    the least radius), ``"rings"`` if they are :meth:`Formation.rings
    <encircle.model.formation.Formation.rings>`' (spacing: the gap of the two least radii,
    either stagger), else ``"polygon"``, to ``1e-9`` spacing; slots all on one circle are a
    polygon (a lattice or rings of at most 6 UAVs among them)."""
    from encircle.model.formation import Formation

    off = np.asarray(offsets, float)
    n = off.shape[0]
    r = np.hypot(off[:, 0], off[:, 1])
    if n < 2 or not np.all(np.isfinite(r)) or r.min() <= 0.0:
        return "polygon"
    s = float(r.min())

    def same(form) -> bool:
        return bool(np.all(np.abs(form.offsets - off) <= 1e-9 * s))

    outer = r[r > s * (1.0 + 1e-6)]
    if outer.size == 0:  # every slot on one circle: a polygon (a lattice or rings of <= 6)
        return "polygon"
    try:
        if same(Formation.lattice(n, s)):
            return "lattice"
        gap = float(outer.min()) - s  # the rings' spacing: the gap of the two least radii
        if s >= gap * (1.0 - 1e-9):  # (first_radius >= spacing, to rounding)
            for stagger in (True, False):
                if same(Formation.rings(n, gap, first_radius=max(s, gap), stagger=stagger)):
                    return "rings"
    except ValidationError:  # not buildable as either: a polygon
        pass
    return "polygon"


def redistribute(offsets) -> np.ndarray:
    """New offsets ``(m, 2)`` for ``m`` survivors at ``offsets (m, 2)``: the regular m-gon of
    their mean radius with the least total angular motion (module docstring)."""
    from scipy.optimize import linear_sum_assignment

    off = np.asarray(offsets, float)
    m = off.shape[0]
    radius = float(np.mean(np.hypot(off[:, 0], off[:, 1])))
    ang = np.arctan2(off[:, 1], off[:, 0])
    verts = 2 * np.pi * np.arange(m) / m
    best, best_ang = np.inf, None
    for a0 in ang:  # rotations putting a vertex on a survivor's slot
        slots = a0 + verts
        cost = _angdist(ang[:, None], slots[None, :])
        r, c = linear_sum_assignment(cost)
        total = cost[r, c].sum()
        if total < best - 1e-12:
            best, best_ang = total, slots[c]
    return radius * np.stack([np.cos(best_ang), np.sin(best_ang)], axis=-1)


def fault_table(faults: Faults, offsets: np.ndarray, steps: list | None = None) -> np.ndarray:
    """The engine's fault table ``(F, FT_COLUMNS)`` (columns ``FT_*``): each fault's slot
    moves, under ``reslot = "redistribute"``, are rows ``FT_MV0:FT_MV1`` of
    :func:`slot_moves` (``steps``: :meth:`Faults.reslot_steps` of ``offsets``, if known)."""
    tab = np.zeros((len(faults.faults), FT_COLUMNS))
    row = 0
    moves = {k: idx.size for k, _, idx, _ in (faults.reslot_steps(offsets) if steps is None
                                              else steps)}
    for k, f in enumerate(faults.faults):
        tab[k, FT_T] = f.t
        tab[k, FT_UAV] = f.uav - 1
        tab[k, FT_KIND] = FAULT_KINDS.index(f.kind)
        m = moves.get(k, 0)
        tab[k, FT_RESLOT] = 1.0 if m else 0.0
        tab[k, FT_MV0] = row
        tab[k, FT_MV1] = row + m
        row += m
    return tab


def slot_moves(faults: Faults, offsets: np.ndarray, steps: list | None = None) -> np.ndarray:
    """The slot moves of every drop, ``(M, 3)`` rows ``[uav (0-based), x, y]`` in fault order
    (the rows :func:`fault_table` points to; ``steps`` as there)."""
    rows = [np.column_stack([idx.astype(float), new]) for _, _, idx, new in
            (faults.reslot_steps(offsets) if steps is None else steps)]
    return np.concatenate(rows) if rows else np.zeros((0, 3))


def formation_error(faults: Faults, t: np.ndarray, positions: np.ndarray, p_t: np.ndarray,
                    offsets: np.ndarray) -> np.ndarray:
    """``|p_i - p_t - P_i(t)|`` ``(T, n)`` with the slots a reslot moved (``eqn:obj``), NaN
    for a UAV from its drop on (it is no longer part of the formation).

    ``positions (T, n, 2)``, ``p_t (T, 2)``, ``offsets (n, 2)`` the initial slots.
    """
    err = np.linalg.norm(positions - p_t[:, None, :] - offsets[None], axis=-1)
    for _, t0, idx, new in faults.reslot_steps(offsets):  # the moved slots only
        k = np.flatnonzero(t >= t0)
        if k.size and idx.size:
            err[np.ix_(k, idx)] = np.linalg.norm(
                positions[np.ix_(k, idx)] - p_t[k, None, :] - new[None], axis=-1)
    for f in faults.faults:
        if f.kind == "drop":
            err[t >= f.t, f.uav - 1] = np.nan
    return err
