"""UAV faults at given times, and what the survivors do about them.

Each :class:`Fault` names a UAV (1-based, as in ``Result.events``), a time and a kind:

``"drop"``
    The UAV leaves the swarm: it no longer hears or is heard by anyone (so it holds speed and
    heading, flying straight on) and is no longer part of the formation (its formation error
    is NaN from then on: not plotted, not counted by the metrics).
``"silent"``
    It stops sending: the others no longer see it (their links to it vanish), but it still
    hears them and the target and flies on under its own controller.
``"stuck"``
    Its inputs ``[v', phi']`` freeze at their value when the fault strikes (the speed bound
    still acts); it still sends, so the others keep using it as a neighbour.

A fault strikes at the start of the first integrator step at or after its time: the adaptive
method cuts a step there, so it is exact; ``rk4`` rounds up to its step grid (``dt``).

``reslot`` (``formation.reslot`` in files): ``"none"`` keeps every slot; ``"redistribute"``
gives the survivors of each drop the regular ``(n-1)``-gon of the same radius, centred on
the target, with the least total angular motion: over the rotations that put a vertex on a
survivor's current slot (an optimum of a sum of absolute angle changes sits at such a
rotation), the assignment of survivors to vertices with the least sum of angular distances
(``scipy.optimize.linear_sum_assignment``).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from .errors import ValidationError, check_choice, check_int, check_real

__all__ = ["Fault", "Faults", "FAULT_KINDS", "RESLOT", "redistribute", "fault_table",
           "formation_error", "FT_T", "FT_UAV", "FT_KIND", "FT_STRUCK", "FT_U0", "FT_U1",
           "FT_RESLOT"]

FAULT_KINDS = ("drop", "silent", "stuck")
RESLOT = ("none", "redistribute")
#: columns of the engine's fault table: time, uav (0-based), kind code, struck (0/1), frozen
#: inputs v', phi', then 1 + 2n: has new offsets, new offsets (engine.conditions reads them)
FT_T, FT_UAV, FT_KIND, FT_STRUCK, FT_U0, FT_U1, FT_RESLOT = range(7)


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
        object.__setattr__(self, "faults", tuple(sorted(fs, key=lambda f: f.t)))
        object.__setattr__(self, "reslot", check_choice("formation.reslot", self.reslot, RESLOT))

    def check(self, n: int) -> None:
        seen = set()
        for k, f in enumerate(self.faults):
            if f.uav > n:
                raise ValidationError(f"faults[{k}].uav", f.uav, f"<= n = {n}")
            if f.uav in seen:
                raise ValidationError(f"faults[{k}].uav", f.uav, "one fault per UAV")
            seen.add(f.uav)

    def __bool__(self) -> bool:
        return bool(self.faults)

    def offsets_over_time(self, offsets: np.ndarray) -> list[tuple[float, np.ndarray]]:
        """``[(t, offsets (n, 2))]``: the desired offsets from each time on (the first at 0)."""
        out = [(0.0, np.asarray(offsets, float).copy())]
        if self.reslot == "none":
            return out
        alive = np.ones(len(offsets), dtype=bool)
        cur = out[0][1]
        for f in self.faults:
            if f.kind != "drop":
                continue
            alive[f.uav - 1] = False
            if alive.sum() == 0:
                break
            cur = cur.copy()
            cur[alive] = redistribute(cur[alive])
            out.append((f.t, cur))
        return out

    def records(self) -> list[dict]:
        """The faults as ``Result.events`` entries."""
        return [{"time": f.t, "uav": f.uav, "event": "fault", "kind": f.kind}
                for f in self.faults]


def _angdist(a, b):
    d = np.abs(np.mod(a - b + np.pi, 2 * np.pi) - np.pi)
    return d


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


def fault_table(faults: Faults, offsets: np.ndarray) -> np.ndarray:
    """The engine's fault table ``(F, 7 + 2n)`` (columns ``FT_*``; the offsets the survivors
    take when a drop strikes, under ``reslot = "redistribute"``)."""
    n = offsets.shape[0]
    tab = np.zeros((len(faults.faults), FT_RESLOT + 1 + 2 * n))
    k_off = 0
    over = faults.offsets_over_time(offsets)[1:]
    for k, f in enumerate(faults.faults):
        tab[k, FT_T] = f.t
        tab[k, FT_UAV] = f.uav - 1
        tab[k, FT_KIND] = FAULT_KINDS.index(f.kind)
        if faults.reslot == "redistribute" and f.kind == "drop" and k_off < len(over):
            tab[k, FT_RESLOT] = 1.0
            tab[k, FT_RESLOT + 1:] = over[k_off][1].ravel()
            k_off += 1
    return tab


def formation_error(faults: Faults, t: np.ndarray, positions: np.ndarray, p_t: np.ndarray,
                    offsets: np.ndarray) -> np.ndarray:
    """``|p_i - p_t - P_i(t)|`` ``(T, n)`` with the slots a reslot moved (``eqn:obj``), NaN
    for a UAV from its drop on (it is no longer part of the formation).

    ``positions (T, n, 2)``, ``p_t (T, 2)``, ``offsets (n, 2)`` the initial slots.
    """
    err = np.linalg.norm(positions - p_t[:, None, :] - offsets[None], axis=-1)
    for t0, o in faults.offsets_over_time(offsets)[1:]:
        k = t >= t0
        err[k] = np.linalg.norm(positions[k] - p_t[k, None, :] - o[None], axis=-1)
    for f in faults.faults:
        if f.kind == "drop":
            err[t >= f.t, f.uav - 1] = np.nan
    return err
