"""Safety: a collision-avoidance filter between the control law and the UAVs (issue 31).

The paper's controllers (``eqn:controlIP``, ``eqn:controllerCJ``) know nothing of
collisions. With ``[safety] filter = "cbf"`` or ``"potential"`` every UAV's nominal input
``u_i = [v', phi']`` (its law's, after the actuator limits and the speed bound) is changed
before it reaches the UAV; ``"none"`` (the default) leaves every run as it was, bit for bit.

``"cbf"``: a decentralised control-barrier-function filter (Wang, Ames and Egerstedt,
"Safety barrier certificates for collisions-free multirobot systems", IEEE T-RO 33(3),
2017) for each UAV pair within ``safety.range``, on the pair barrier::

    h_ij = |p_i - p_j|^2 - d^2                                        (S1)

with ``d = safety.distance`` (default ``uav.safety_radius``). The speed is a state
(``eqn:model``), so ``h`` has relative degree two in the input: ``p''_i = M_i u_i`` with
``M_i = R(phi_i) diag(1, v_i)``. The filter enforces the higher-order (exponential) CBF
condition (Nguyen and Sreenath, ACC 2016; Xiao and Belta, CDC 2019, Theorem 4)::

    psi_1 = h' + gamma_1 h,    psi_2 = psi_1' + gamma_2 psi_1 >= 0, i.e.
    2 p_ij . (a_i - a_j) >= -2 |v_ij|^2 - (gamma_1 + gamma_2) h' - gamma_1 gamma_2 h    (S2)

(``p_ij = p_i - p_j``, ``v_ij = p'_i - p'_j``, ``h' = 2 p_ij . v_ij``, ``a_i = p''_i``),
shared half-half between the two UAVs of the pair as in Wang et al. (2017, eq. 13): UAV
``i`` keeps ``2 p_ij . a_i >= (1/2)`` of the right-hand side and ``j`` the other half with
``p_ji = -p_ij``, so each needs only the relative state, never the other's input, and the
two halves add up to (S2). Each UAV solves its own quadratic programme in the scaled input
``w_i = diag(1, v_i) u_i = [v', v phi']`` (so that ``|w - w_nom| = |p'' - p''_nom|``, an
acceleration)::

    min |w - w_nom|^2  s.t.  (R(phi_i)^T p_ij) . w >= b_ij  for each neighbour j,   (S3)
    lo_i <= w_1 <= hi_i,  |w_2| <= v_i max_turn_rate

(``b_ij`` = half of (S2)'s right-hand side over 2; ``lo_i, hi_i`` = ``-+max_accel``, and 0
on the side a speed bound forbids, :func:`encircle.model.dynamics.saturate_input`), exactly,
in closed form: a projection onto a polygon in the plane, whose optimum is the nominal
input, the projection onto one violated constraint's line, or a vertex of two constraints
of which one is violated (:mod:`encircle.engine.safety_filter`). When the constraints and
the input limits cannot all hold, the pair constraints are relaxed by the least common
slack ``s`` (m/s^2 along each pair's normal) that makes them feasible within the hard input
limits; a positive slack is a ``"safety_slack"`` event of the result, with its time, UAV
and size (found at the output samples: the slack depends on the state only).

With ``psi_1(0) >= 0`` and (S2) holding at all times, ``h >= 0`` for all times (Xiao and
Belta's Theorem 4): no pair comes closer than ``d``. The defaults of the gains make
``psi_1(0) >= 0`` for every pair that starts at least ``2 d`` apart at any speeds
``<= v_max``: ``h' >= -2 |p| 2 v_max`` and ``h >= 3/4 |p|^2`` there, so ``gamma_1 >=
8 v_max / (3 d)`` suffices (``gamma_2`` defaults to the same).

``"potential"``: the classical baseline, Khatib's repulsive potential (Khatib, "Real-time
obstacle avoidance for manipulators and mobile robots", IJRR 5(1), 1986, eq. 23) on the
clearance ``eta = |p_ij| - d``: ``a_i += k (1/eta - 1/eta_0) / eta^2 p_ij / |p_ij|`` for
``eta < eta_0`` (``eta`` floored at ``d / 1000``), ``k = safety.potential_gain``,
``eta_0 = safety.potential_range`` (default ``d``), then the limits: no certificate.

Faults: a ``"stuck"`` UAV's inputs are frozen and a ``"drop"``-ped one holds speed and
heading (:mod:`encircle.model.faults`), so neither filters any more, but both still fly. A
UAV ``i`` whose filter acts then keeps the whole of (S2) for a pair with such a UAV ``j``,
not half of it, with ``j``'s applied acceleration (sensed, as its position and velocity)::

    (R(phi_i)^T p_ij / |p_ij|) . w_i >= rhs(S2) / (2 |p_ij|) + p_ij . a_j / |p_ij|     (S4)

so the pair condition still holds when only one of the two acts (Wang et al. 2017, the
non-cooperative case). A ``"silent"`` UAV flies under its own law and filter.

Sensing. The filter acts on the sensed, current states of the neighbours within
``safety.range`` (default ``graph.R``: onboard sensing of nearby aircraft, such as radar,
vision or ADS-B, not the formation's messages), under continuous control. So it composes
with messages (``[comm]``: the law uses the messages, the filter the sensed states) and
with faults, and the certificate above is unchanged. It does not act on the messages:
a neighbour's held state ``a`` s old is up to ``v_max a`` m from where it is, so a filter
on messages would have to keep ``d + 2 v_max a_max`` for the oldest message it acts on,
and under message loss the age has no bound. With the observer in the loop, a GPS speed
or measured feedback a UAV knows its own speed and heading only as it perceives them
(:mod:`encircle.engine.conditions`): its programme (S3) is posed in its perceived frame,
``w = [v', v_hat phi']`` with the perceived speed ``v_hat`` and the rows rotated by the
perceived heading, and the input acts through the true kinematics, so (S2) holds up to
the estimate's error (a heading error ``e`` turns the applied ``p''`` by ``e``, a speed
error scales its lateral part by ``v / v_hat``); raise ``safety.distance`` for a margin.
Zero-order-hold control (``controller.sample_period``) is refused with a filter: the
certificate needs continuous inputs.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

from encircle.errors import ValidationError
from encircle.model.formation import closest_slots
from encircle.model.limits import POSITION_MAX
from encircle.model.parameters import Component, param

__all__ = ["Safety", "FILTERS", "SafetyWarning", "auto_gamma"]

#: the filters (``safety.filter``), in engine order (``"none"`` is 0)
FILTERS = ("none", "cbf", "potential")

#: the largest gain accepted, 1/s (a larger one means nothing at double precision)
_GAIN_MAX = 1e6


class SafetyWarning(UserWarning):
    """A formation whose slots are closer than the filter's distance."""


def auto_gamma(v_max: float, distance: float) -> float:
    """The default ``gamma_1 = 8 v_max / (3 d)``, 1/s: ``psi_1(0) >= 0`` for every pair at
    least ``2 d`` apart with speeds ``<= v_max`` (module docstring)."""
    return 8.0 * v_max / (3.0 * distance)


@dataclass(frozen=True)
class Safety(Component):
    """The collision-avoidance filter (see the module docstring).

    Parameters
    ----------
    filter : {"none", "cbf", "potential"}
        The filter between the law and the UAVs (``"none"``: the paper's, unchanged).
    distance : float or None
        The separation kept, m, ``> 0`` and ``<= 1e7`` (None: ``uav.safety_radius``).
    range : float or None
        Neighbours within this distance enter a UAV's filter, m, ``> 0`` and ``<=
        graph.R`` (None: ``graph.R``).
    gamma1, gamma2 : float or None
        The CBF's class-K gains of (S2), 1/s, ``> 0`` and ``<= 1e6`` (None: ``8 v_max /
        (3 d)``, which certifies starts at least ``2 d`` apart).
    turn_budget : float
        The filter's turn rate stays within the larger of this and the nominal's (and
        within ``uav.max_turn_rate``), rad/s, ``> 0`` and ``<= 1e4``.
    potential_gain : float
        ``k`` of the repulsive potential, m^4/s^2, ``> 0`` and ``<= 1e12``.
    potential_range : float or None
        The clearance ``eta_0`` beyond ``d`` within which the potential acts, m, ``> 0``
        and ``<= 1e7`` (None: ``d``).
    """

    section = "safety"
    filter: str = param("none", "choice", choices=FILTERS, engine="SF_KIND",
                        doc="collision-avoidance filter between the law and the UAVs")
    distance: float | None = param(None, unit="m", gt=0, le=POSITION_MAX, optional=True,
                                   engine="SF_DIST",
                                   doc="separation kept (default uav.safety_radius)")
    range: float | None = param(None, unit="m", gt=0, le=POSITION_MAX, optional=True,
                                engine="SF_RANGE",
                                doc="neighbours within it enter the filter (default graph.R)")
    gamma1: float | None = param(None, unit="1/s", gt=0, le=_GAIN_MAX, optional=True,
                                 engine="SF_G1",
                                 doc="CBF gain of h (default 8 v_max / (3 d))")
    gamma2: float | None = param(None, unit="1/s", gt=0, le=_GAIN_MAX, optional=True,
                                 engine="SF_G2",
                                 doc="CBF gain of h' + gamma1 h (default gamma1's)")
    turn_budget: float = param(5.0, unit="rad/s", gt=0, le=1e4, engine="SF_TURN",
                               doc="the filter turns within the larger of this and the "
                                   "nominal turn rate")
    potential_gain: float = param(1000.0, unit="m^4/s^2", gt=0, le=1e12, engine="SF_KP",
                                  doc="gain of the repulsive potential")
    potential_range: float | None = param(None, unit="m", gt=0, le=POSITION_MAX,
                                          optional=True, engine="SF_RHO",
                                          doc="clearance within which the potential acts "
                                              "(default the distance)")

    @property
    def active(self) -> bool:
        """True when a filter acts."""
        return self.filter != "none"

    def resolved(self, uav, graph) -> dict:
        """The engine's values of the slots, the defaults resolved against ``uav``
        (:class:`~encircle.model.dynamics.UAVModel`) and ``graph``: ``{slot: value}``."""
        d = self.distance if self.distance is not None else float(uav.safety_radius)
        g1 = self.gamma1 if self.gamma1 is not None else (
            auto_gamma(uav.envelope("v_max"), d) if d > 0 else 0.0)  # the fastest UAV
        g2 = self.gamma2 if self.gamma2 is not None else g1
        return {"SF_KIND": float(FILTERS.index(self.filter)), "SF_DIST": d,
                "SF_RANGE": self.range if self.range is not None else float(graph.R),
                "SF_G1": g1, "SF_G2": g2, "SF_TURN": self.turn_budget,
                "SF_KP": self.potential_gain,
                "SF_RHO": self.potential_range if self.potential_range is not None else d}

    def check_with(self, uav, graph, controller, offsets) -> None:
        """Conditions between this section and the rest of a scenario
        (:class:`ValidationError` naming the keys; a :class:`SafetyWarning` when two slots
        of ``offsets (n, 2)`` are closer than the distance kept)."""
        if not self.active:
            return
        d = self.distance if self.distance is not None else float(uav.safety_radius)
        if d <= 0:
            raise ValidationError("safety.distance", self.distance,
                                  "> 0 (or uav.safety_radius > 0) when safety.filter is "
                                  f"{self.filter!r}")
        if self.range is not None and self.range > graph.R:
            raise ValidationError("safety.range", self.range,
                                  f"<= graph.R = {graph.R:g} (a UAV senses its neighbours "
                                  "within the communication range)")
        if getattr(controller, "sample_period", None):
            raise ValidationError("safety.filter", self.filter,
                                  "'none' with controller.sample_period > 0 (the "
                                  "certificate needs continuous control)")
        pair = closest_slots(offsets)
        if pair is not None:
            (i, j), gap = pair
            if gap < d:
                warnings.warn(
                    f"formation slots {i + 1} and {j + 1} are {gap:.3g} m apart, "
                    f"closer than safety.distance (or uav.safety_radius) = {d:g} m: the "
                    "filter keeps them apart and the formation error cannot vanish (widen "
                    "formation.delta or lower safety.distance)", SafetyWarning, stacklevel=3)
