"""Rotating standoff formations: slots that orbit the target (``formation.orbit_rate``).

The paper's goal (``eqn:obj``) holds each UAV at a fixed offset ``P_i`` from the target. A
fixed-wing aircraft cannot hold a fixed slot around a target slower than its minimum speed
``v_min`` (the slot moves at the target's speed), nor follow a target that turns tighter than
the aircraft can. The standard answer of the cooperative standoff-tracking literature
(Frew, Lawrence and Morris, "Coordinated standoff tracking of moving targets using Lyapunov
guidance vector fields", J. Guid. Control Dyn. 31(2), 2008; Summers, Akella and Mears,
"Coordinated standoff tracking of moving targets: control laws and information
architectures", J. Guid. Control Dyn. 32(1), 2009) is a formation that rotates about the
target at an angular rate ``omega`` (rad/s, counter-clockwise positive)::

    P_i(t)   = Rot(omega t) P_i(0)
    P_i'(t)  = omega J P_i(t),        J = [[0, -1], [1, 0]]
    P_i''(t) = -omega^2 P_i(t)

so a slot's inertial velocity is ``v_t + omega J P_i(t)``: of magnitude at least
``omega |P_i| - |v_t|``, above ``v_min`` for a large enough rate even when the target stands
still.

The law (``eqn:controllerCJ``) is the paper's in the error coordinates ``q_i = p_i - P_i(t)``:
``ph_i = q_i``, velocities ``q_i' = p_i' - P_i'(t)``, accelerations ``x_i = p_i'' - P_i''(t)``
in the consensus solve ``W_i x_i - sum_j a_ij x_j = a_it p_t'' + c_i``. With ``x = p'' - P''``
that is ``W_i p_i'' - sum_j a_ij p_j'' = a_it p_t'' + c_i + sum_j a_ij (P_i'' - P_j'') +
a_it P_i''``: the same matrix, the right-hand side corrected, so every neighbour-acceleration
mode (and each message's ``p''_j``) works unchanged on the applied accelerations. The
weights ``a_ij`` stay those of the true distances (``eqn:adj``).

``orbit_rate = "auto"`` takes the least rate (:func:`auto_orbit_rate`) for which every slot's
inertial speed stays within ``[v_min, v_max]`` for the target's speeds over the horizon, at
every phase of the orbit (the orbit's phase relative to the target's heading drifts as both
turn, so no phase is excluded): for a slot at radius ``r`` and a target at speed ``s``, the
slot's speed lies in ``[|s - omega r|, s + omega r]``, so ``omega`` is allowed when ``s +
omega r <= v_max`` and either ``s - omega r >= v_min`` (the target is fast enough: fixed
slots, ``omega = 0``, when ``s >= v_min`` always) or ``omega r - s >= v_min`` (the orbit
carries the slot).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np

from encircle.errors import InfeasibleSlotsWarning, ValidationError
from encircle.model.dynamics import GRAVITY

__all__ = ["ORBIT_SAMPLES", "slot_positions", "slot_velocities", "slot_accelerations",
           "rotate", "auto_orbit_rate", "OrbitPlan", "orbit_plan", "warn_infeasible",
           "orbit_rate_of", "orbit_text", "target_frame"]

#: samples of the target over the horizon for the auto rate and the feasibility checks
#: (as :func:`encircle.model.limits.check_run` samples it)
ORBIT_SAMPLES = 2001
#: relative slack of the speed bounds in the auto rate (rounding of ``omega r``)
_RTOL = 1e-9
#: at most this many slots stand for a rotating formation in the reports and warnings
_MAX_REPRESENTATIVES = 64


def rotate(offsets: np.ndarray, theta) -> np.ndarray:
    """``Rot(theta) P``: ``offsets (..., n, 2)`` rotated by ``theta`` (a scalar or ``(T,)``,
    then the result is ``(T, n, 2)``)."""
    off = np.asarray(offsets, float)
    th = np.asarray(theta, float)
    c, s = np.cos(th), np.sin(th)
    if th.ndim:
        c, s = c[:, None], s[:, None]
    return np.stack([c * off[..., 0] - s * off[..., 1], s * off[..., 0] + c * off[..., 1]], -1)


def slot_positions(offsets: np.ndarray, rate: float, t) -> np.ndarray:
    """``P_i(t) = Rot(rate t) P_i(0)`` ``(T, n, 2)`` of ``offsets (n, 2)`` at times ``t (T,)``
    (module docstring); for ``rate = 0`` the offsets themselves, bit for bit."""
    t = np.atleast_1d(np.asarray(t, float))
    off = np.asarray(offsets, float)
    if rate == 0.0:
        return np.broadcast_to(off, (t.size,) + off.shape).copy()
    return rotate(off, rate * t)


def slot_velocities(offsets: np.ndarray, rate: float, t) -> np.ndarray:
    """``P_i'(t) = rate J P_i(t)`` ``(T, n, 2)`` (module docstring)."""
    p = slot_positions(offsets, rate, t)
    return rate * np.stack([-p[..., 1], p[..., 0]], -1)


def slot_accelerations(offsets: np.ndarray, rate: float, t) -> np.ndarray:
    """``P_i''(t) = -rate^2 P_i(t)`` ``(T, n, 2)`` (module docstring)."""
    return -(rate * rate) * slot_positions(offsets, rate, t)


def auto_orbit_rate(radii, speeds, v_min: float, v_max: float) -> float | None:
    """The least ``omega >= 0`` for which a slot at each radius of ``radii`` (m) keeps its
    inertial speed within ``[v_min, v_max]`` at every orbit phase for a target at each speed
    of ``speeds`` (m/s), or None when no rate does (module docstring).

    The least allowed rate is 0 or one of the rates ``(v_min + s) / r`` at which an orbit
    just carries a slot above ``v_min``: each is checked, in increasing order.
    """
    if np.ndim(v_min) > 0 or np.ndim(v_max) > 0:
        return _fleet_orbit_rate(radii, speeds, v_min, v_max)
    r = np.unique(np.asarray(radii, float))
    S = np.unique(np.asarray(speeds, float))
    tol = _RTOL * v_max
    if S.size == 0:
        return 0.0
    if (S[0] < v_min - tol and np.any(r <= 0.0)) or S[-1] > v_max + tol:
        return None  # a slot on the target, or a target faster than any UAV
    r = r[r > 0.0]
    if S[0] >= v_min - tol or r.size == 0:
        return 0.0
    cand = np.unique(((v_min + S)[:, None] / r[None, :]).ravel())
    cand = cand[cand * r[-1] <= v_max - S[-1] + tol]  # the outer slot at the fastest target
    if cand.size == 0:
        return None
    om_r = cand[:, None] * r[None, :]  # (M, J)
    # a speed in the open gap (omega r - v_min, omega r + v_min) is one no phase allows
    lo = np.searchsorted(S, om_r - v_min + tol, side="right")
    hi = np.searchsorted(S, om_r + v_min - tol, side="left")
    ok = np.all(hi <= lo, axis=1)
    k = np.flatnonzero(ok)
    return float(cand[k[0]]) if k.size else None


def _fleet_orbit_rate(radii, speeds, v_min, v_max) -> float | None:
    """:func:`auto_orbit_rate` of a mixed fleet: slot ``i`` (radius ``radii[i]``) is UAV
    ``i``'s, which keeps its own ``[v_min[i], v_max[i]]``. The least rate of the
    intersection of the UAVs' allowed sets is 0 or one of the rates ``(v_min[i] + s) /
    r[i]`` at which an orbit just carries a slot above its UAV's ``v_min``."""
    r = np.asarray(radii, float)
    lo, hi = np.broadcast_to(v_min, r.shape).astype(float), np.broadcast_to(v_max, r.shape).astype(float)
    S = np.unique(np.asarray(speeds, float))
    if S.size == 0:
        return 0.0
    tol = _RTOL * hi
    if np.any((S[0] < lo - tol) & (r <= 0.0)) or np.any(S[-1] > hi + tol):
        return None
    if np.all((S[0] >= lo - tol) | (r <= 0.0)):
        return 0.0
    out = r > 0.0
    r, lo, hi, tol = r[out], lo[out], hi[out], tol[out]
    cand = np.unique(((lo[None, :] + S[:, None]) / r[None, :]).ravel())
    for om in cand:  # in increasing order: the first every UAV allows
        om_r = om * r
        if np.any(om_r > hi - S[-1] + tol):
            return None  # a larger rate asks even more of that slot
        a = np.searchsorted(S, om_r - lo + tol, side="right")
        b = np.searchsorted(S, om_r + lo - tol, side="left")
        if np.all(b <= a):
            return float(om)
    return None


@dataclass(frozen=True)
class OrbitPlan:
    """The rate a run's formation rotates at and what it asks of the UAVs over the horizon.

    ``rate`` (rad/s, counter-clockwise positive), ``auto`` (chosen by
    :func:`auto_orbit_rate`), and over the sampled horizon and every slot: the slots'
    least and greatest inertial speed (m/s) and their greatest turn rate (rad/s) at the
    phases the run has.
    """

    rate: float
    auto: bool
    min_slot_speed: float
    max_slot_speed: float
    max_slot_turn_rate: float

    def record(self) -> dict:
        """The plan as a result's ``params["orbit"]`` carries it."""
        return {"rate": self.rate, "auto": self.auto, "min_slot_speed": self.min_slot_speed,
                "max_slot_speed": self.max_slot_speed,
                "max_slot_turn_rate": self.max_slot_turn_rate}


def _representatives(offsets: np.ndarray, rate: float) -> np.ndarray:
    """The slots whose motion stands for all (rows of ``offsets``): fixed slots all move as
    the target, one will do; rotating ones one per distinct radius, at most
    :data:`_MAX_REPRESENTATIVES` (a large swarm's checks stay cheap)."""
    off = np.asarray(offsets, float)
    if rate == 0.0:
        return off[:1]
    r = np.hypot(off[:, 0], off[:, 1])
    _, idx = np.unique(np.round(r / max(float(r.max()), 1e-300), 9), return_index=True)
    if idx.size > _MAX_REPRESENTATIVES:
        idx = idx[np.linspace(0, idx.size - 1, _MAX_REPRESENTATIVES).round().astype(int)]
    return off[idx]


def _slot_motion(offsets, rate, t, v_t, a_t):
    """The slots' inertial speeds and turn rates ``(T, m)`` (``m`` representative slots,
    :func:`_representatives`): velocity ``v_t + P'`` and acceleration ``a_t + P''``, turn
    rate ``|w x a| / |w|^2``."""
    P = slot_positions(_representatives(offsets, rate), rate, t)
    w = v_t[:, None, :] + rate * np.stack([-P[..., 1], P[..., 0]], -1)
    a = a_t[:, None, :] - rate * rate * P
    sp = np.hypot(w[..., 0], w[..., 1])
    with np.errstate(divide="ignore", invalid="ignore"):
        turn = np.abs(w[..., 0] * a[..., 1] - w[..., 1] * a[..., 0]) / (sp * sp)
    return sp, np.where(sp > 0.0, turn, 0.0)


def _horizon(target, t_end: float):
    t = np.linspace(0.0, float(t_end), ORBIT_SAMPLES)
    _, v, a = target.sample(t)
    return t, np.asarray(v, float), np.asarray(a, float)


def orbit_plan(formation, target, uav, t_end: float) -> OrbitPlan:
    """The rate of ``formation`` over ``[0, t_end]`` for ``target`` and ``uav``'s speed
    bounds (``"auto"`` resolved), with what it asks of the UAVs (:class:`OrbitPlan`).

    Raises
    ------
    ValidationError
        ``formation.orbit_rate = "auto"`` and no rate keeps every slot within the speed
        bounds (a slot on the target itself while the target is slower than ``v_min``, a
        target faster than ``v_max``, or slots too far out to orbit fast enough).
    """
    t, v, a = _horizon(target, t_end)
    off = formation.offsets
    auto = formation.orbit_rate == "auto"
    if auto and formation.chosen:  # chosen for this run already
        rate = formation.rate
    elif auto:
        speeds = np.hypot(v[:, 0], v[:, 1])
        n = off.shape[0]
        bounds = ((uav.per_uav("v_min", n), uav.per_uav("v_max", n)) if uav.mixed
                  else (uav.v_min, uav.v_max))
        rate = auto_orbit_rate(np.hypot(off[:, 0], off[:, 1]), speeds, *bounds)
        if rate is None:
            radii = np.hypot(off[:, 0], off[:, 1])
            s_max = float(speeds.max())
            lo = (float(np.max(uav.per_uav("v_min", n))) + s_max) / max(float(radii.min()),
                                                                         1e-300)
            raise ValidationError(
                "formation.orbit_rate", "auto",
                f"a number: no rate keeps every slot's speed within [uav.v_min, uav.v_max] = ["
                f"{_shown(uav.v_min)}, {_shown(uav.v_max)}] m/s at every orbit phase for the target's "
                f"speeds {float(speeds.min()):.3g}..{s_max:.3g} m/s and slot radii "
                f"{float(radii.min()):.4g}..{float(radii.max()):.4g} m (an orbit of radius r "
                f"at rate w asks slot speeds from w r - s to w r + s, so it needs v_max - "
                f"v_min >= 2 s = {2 * s_max:.3g} m/s and no slot on the target); give a rate, "
                f"e.g. {lo:.4g} rad/s keeps every slot above uav.v_min (the UAVs then lag "
                f"where a slot asks more than uav.v_max)")
    else:
        rate = float(formation.orbit_rate)
    sp, turn = _slot_motion(off, rate, t, v, a)
    return OrbitPlan(rate=float(rate), auto=auto, min_slot_speed=float(sp.min()),
                     max_slot_speed=float(sp.max()), max_slot_turn_rate=float(turn.max()))


def _shown(value) -> str:
    """A limit in a message: one number, or a per-UAV list."""
    if isinstance(value, tuple):
        return "(" + ", ".join(f"{x:g}" for x in value) + ")"
    return f"{value:g}"


def warn_infeasible(formation, target, uav, t_end: float, rate: float) -> list[str]:
    """Warn (:class:`~encircle.errors.InfeasibleSlotsWarning`) when the slots, fixed or
    rotating at ``rate``, ask what a UAV cannot fly over ``[0, t_end]``: a slot slower than
    ``uav.v_min`` or faster than ``uav.v_max``, or turning tighter than ``uav.max_turn_rate``
    (and ``uav.max_bank``) allow at its speed. Returns the messages warned. In a mixed fleet
    (per-UAV limits) slot ``i`` is checked against UAV ``i``'s own limits."""
    if uav.mixed:
        said = []
        off = formation.offsets
        for i in range(off.shape[0]):
            one = SimpleNamespace(offsets=off[i:i + 1])  # slot i alone
            for m in _infeasible(one, target, uav.of_uav(i), t_end, rate):
                m = m.replace("uav.v_min", f"uav.v_min[{i}]").replace(
                    "uav.v_max", f"uav.v_max[{i}]").replace(
                    "uav.max_turn_rate", f"uav.max_turn_rate[{i}]").replace(
                    "uav.max_bank", f"uav.max_bank[{i}]")
                said.append(f"UAV {i + 1}'s slot: {m}")  # 1-based, as in the events
    else:
        said = _infeasible(formation, target, uav, t_end, rate)
    for m in said:
        warnings.warn(InfeasibleSlotsWarning(m), stacklevel=3)
    return said


def _infeasible(formation, target, uav, t_end: float, rate: float) -> list[str]:
    """The messages of :func:`warn_infeasible` for a uniform ``uav``."""
    t, v, a = _horizon(target, t_end)
    sp, turn = _slot_motion(formation.offsets, rate, t, v, a)
    said = []
    what = "fixed slots" if rate == 0.0 else f"slots rotating at formation.orbit_rate = {rate:g} rad/s"
    hint = ("; a rotating formation can carry the slots (formation.orbit_rate, or \"auto\")"
            if rate == 0.0 else "")
    lo = float(sp.min())
    lo = 0.0 if lo < 1e-9 * max(1.0, float(sp.max())) else lo  # a rounding of zero
    if lo < uav.v_min * (1 - _RTOL):
        why = " (the target's motion)" if rate == 0.0 else ""
        said.append(f"{what} move as slowly as {lo:.3g} m/s, below uav.v_min = "
                    f"{uav.v_min:g} m/s{why}: the UAVs cannot hold them{hint}")
    hi = float(sp.max())
    if hi > uav.v_max * (1 + _RTOL):
        said.append(f"{what} move as fast as {hi:.3g} m/s, above uav.v_max = {uav.v_max:g} m/s")
    bank = getattr(uav, "max_bank", math.inf)
    if math.isfinite(uav.max_turn_rate) or bank < 0.5 * math.pi:
        lim = np.full(sp.shape, uav.max_turn_rate)
        if bank < 0.5 * math.pi:  # the coordinated turn's g tan(max_bank) / v (turn_limit)
            with np.errstate(divide="ignore"):
                lim = np.minimum(lim, np.where(sp > 0.0, GRAVITY * math.tan(bank) / sp, np.inf))
        over = turn - lim
        k = np.unravel_index(int(np.argmax(over)), over.shape)
        if over[k] > _RTOL * max(lim[k], 1e-12):
            keys = "uav.max_turn_rate" + (" and uav.max_bank" if bank < 0.5 * math.pi else "")
            said.append(f"{what} turn at up to {turn[k]:.3g} rad/s (at t = {t[k[0]]:.4g} s), "
                        f"tighter than {keys} allow ({lim[k]:.3g} rad/s at {sp[k]:.3g} m/s)")
    return said


def orbit_rate_of(params: dict) -> float:
    """The rate a run's slots rotated at, from its record ``params`` (``params["orbit"]``
    from :meth:`OrbitPlan.record`; 0 without one: fixed slots, an older file)."""
    orbit = params.get("orbit") if isinstance(params, dict) else None
    if isinstance(orbit, dict) and orbit.get("rate") is not None:
        return float(orbit["rate"])
    return 0.0


def orbit_text(params: dict) -> str:
    """One line on a run's rotating formation, ``"slots orbit at 0.133 rad/s (auto), slot
    speeds 12-28 m/s, turn rate <= 0.14 rad/s"``; ``""`` for fixed slots."""
    orbit = params.get("orbit") if isinstance(params, dict) else None
    if not isinstance(orbit, dict) or not orbit.get("rate"):
        return ""
    return (f"slots orbit at {orbit['rate']:.4g} rad/s"
            + (" (auto: the least rate within the speed bounds)" if orbit.get("auto") else "")
            + f", slot speeds {orbit['min_slot_speed']:.3g}-{orbit['max_slot_speed']:.3g} m/s"
            f", slot turn rate <= {orbit['max_slot_turn_rate']:.3g} rad/s")


def target_frame(positions: np.ndarray, t, rate: float) -> np.ndarray:
    """Positions ``(T, m, 2)`` (the target last, as a Result holds them) in the target's
    frame: relative to the target and turned by ``-rate t``, so that rotating slots stand
    still at their offsets ``P_i(0)`` (``rate = 0``: the translating frame)."""
    P = np.asarray(positions, float)
    rel = P - P[:, -1:, :]
    if rate == 0.0:
        return rel
    return _turn_each(rel, -rate * np.asarray(t, float))


def _turn_each(rel: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """``rel (T, m, 2)``, sample ``k`` turned by ``theta[k]``."""
    c, s = np.cos(theta)[:, None], np.sin(theta)[:, None]
    return np.stack([c * rel[..., 0] - s * rel[..., 1], s * rel[..., 0] + c * rel[..., 1]], -1)
