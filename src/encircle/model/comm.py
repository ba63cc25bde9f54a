"""Communication between UAVs: broadcasts at a period, late, jittered and lost messages.

The paper's controllers (``eqn:controlIP``, ``eqn:controllerCJ``) assume each UAV knows its
neighbours' current states. With ``[comm] period > 0`` each UAV instead *broadcasts* a message
at ``t_k = k * period``: its position, its velocity (its perceived one: the observer's
estimate under ``controller.speed_source = "observer"``) and its desired acceleration
``p''`` at ``t_k`` (its law's, before the actuator limits, as in the ``exact`` mode's system;
computed from the messages it held until ``t_k``), stamped with ``t_k``. Every UAV reads its inbox at the instants
``t_m + latency``; message ``k`` from ``j`` to ``i`` is

* lost with probability ``loss`` (independently per link and message), else
* delayed by ``latency + jitter * u`` (``u`` uniform on [0, 1)), so it is in the inbox at
  the first read instant ``t_m + latency`` with ``(m - k) * period >= jitter * u`` (jitter
  is thus resolved on the broadcast grid; without jitter a message is used from exactly
  ``latency`` after it was sent).

A UAV uses the last message (the newest ``t_k``) it has received from each neighbour, its age
``t - t_k`` known: ``hold = "hold"`` uses it as sent, ``"extrapolate"`` propagates it to
``t`` at the sent velocity and applied acceleration (``p + v a + p'' a^2 / 2``,
``v + p'' a``; messages carry both the desired and the applied ``p''``). The
weight ``a_ij`` (``eqn:adj``) is that of the distance from UAV ``i`` to the message's
position; a neighbour never heard from does not count. The neighbours' accelerations (the
``p''_j`` of ``eqn:controllerCJ``) are the ones in their messages, in the ``exact``,
``previous`` and ``rounds`` modes alike (``target``: zero, as without the comm model). The
target is observed directly (its link is not a message).

Loss and jitter are decided by a counter-based hash of ``(seed, k, i, j)`` (SplitMix64), so
the same seed gives the same run whatever the integrator's steps; both integrators cut their
steps at broadcast and read instants (``rk4``: they must lie on its ``dt`` grid).

Disconnection: a UAV without a path to the target in the graph of links it hears (Theorem 1's
spanning-tree condition on the directed graph of received messages) holds speed and heading,
as in the ``exact`` mode without the comm model. With ``loss = 1`` no message ever arrives:
each UAV is steered by the target alone if it is within range (or the target link is
``broadcast``), else it flies straight on.

``period = 0`` (the default) is the ideal: every UAV knows its neighbours' current states
(then ``latency``, ``jitter`` and ``loss`` must be 0). Both of the engine's paths take it:
the large-swarm one keeps each UAV's inbox on its neighbour list
(:mod:`encircle.engine.swarm_conditions`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from encircle.errors import ValidationError
from encircle.model.limits import MAX_T_END, SEED_MAX
from encircle.model.parameters import Component, param

__all__ = ["Comm", "HOLD_MODES", "link_uniform", "delivered", "ring_size"]

HOLD_MODES = ("hold", "extrapolate")


@dataclass(frozen=True)
class Comm(Component):
    """The communication model (see the module docstring).

    Parameters
    ----------
    period : float
        Broadcast period, s, ``>= 0`` (0: ideal, every UAV knows its neighbours' current
        states) and ``<= 1e5``.
    latency : float
        Delay of every message, s, ``>= 0`` and ``<= 1e5``.
    jitter : float
        Extra delay, uniform on ``[0, jitter)``, per link and message, s, ``>= 0`` and
        ``<= 1e5``.
    loss : float
        Probability that a message is lost, per link and message, in ``[0, 1]``.
    seed : int
        Seed of the loss and jitter draws, ``>= 0`` and ``<= 2**31 - 1``.
    hold : {"hold", "extrapolate"}
        How a UAV uses a neighbour's last message between messages.
    """

    section = "comm"
    # a time beyond the longest horizon (MAX_T_END) means nothing for a run, and keeps the
    # ring's count (jitter + latency) / period finite
    period: float = param(0.0, unit="s", ge=0, le=MAX_T_END, engine="C_PERIOD",
                          doc="broadcast period (0: ideal, current states known)")
    latency: float = param(0.0, unit="s", ge=0, le=MAX_T_END, engine="C_LATENCY",
                           doc="delay of every message")
    jitter: float = param(0.0, unit="s", ge=0, le=MAX_T_END, engine="C_JITTER",
                          doc="extra delay, uniform on [0, jitter), per link and message")
    loss: float = param(0.0, ge=0, le=1, engine="C_LOSS",
                        doc="probability a message is lost, per link and message")
    seed: int = param(0, "int", ge=0, le=SEED_MAX, engine="C_SEED",
                      doc="seed of the loss and jitter draws")
    hold: str = param("hold", "choice", choices=HOLD_MODES, engine="C_HOLD",
                      doc="between messages: hold the last one, or extrapolate it")

    def _check(self):
        if self.period == 0.0:
            for k in ("latency", "jitter", "loss"):
                if getattr(self, k) > 0.0:
                    raise ValidationError(f"comm.{k}", getattr(self, k),
                                          "0 when comm.period = 0 (no broadcasts: set "
                                          "comm.period > 0)")

    @property
    def active(self) -> bool:
        """True when messages are modelled (``period > 0``)."""
        return self.period > 0.0

    def ring_slots(self, t_end: float = math.inf) -> float:
        """Broadcasts a sender keeps, as a float (nothing allocated; ``inf`` if unbounded):
        enough for every message still in flight, ``ceil(jitter / period) + floor(latency
        / period) + 2``, and never more than every broadcast of a run to ``t_end`` plus
        one (then no slot is ever reused, so the ring reads as the longer one would: the
        reads look back at most to broadcast 0)."""
        if not self.active:
            return 1.0
        p = self.period
        # numpy's ceil and floor: a float, inf for a huge ratio (math's would raise)
        flight = float(np.ceil(self.jitter / p)) + float(np.floor(self.latency / p)) + 2.0
        return min(flight, float(np.floor(t_end / p + 1e-9)) + 2.0)

    def check_grid(self, dt: float) -> None:
        """Broadcast and read instants on a fixed-step grid ``dt`` (ValidationError if not)."""
        if not self.active:
            return
        for key in ("period", "latency"):
            v = getattr(self, key)
            k = v / dt
            if abs(k - round(k)) > 1e-9 * max(1.0, k) or (key == "period" and round(k) < 1):
                raise ValidationError(f"comm.{key}", v,
                                      f"a multiple of integrator.dt = {dt:g} (rk4 steps must "
                                      "meet the broadcast and read instants)")


def ring_size(comm: Comm, t_end: float = math.inf) -> int:
    """Broadcasts a sender keeps over ``[0, t_end]``: :meth:`Comm.ring_slots` as an int
    (after :func:`encircle.model.limits.check_run`, which bounds it)."""
    return int(comm.ring_slots(t_end))


_GOLD = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)


@njit(cache=True, inline="always")
def _mix(z):
    """SplitMix64's finaliser on a uint64."""
    z = z + _GOLD
    z = (z ^ (z >> np.uint64(30))) * _M1
    z = (z ^ (z >> np.uint64(27))) * _M2
    return z ^ (z >> np.uint64(31))


@njit(cache=True)
def link_uniform(seed, k, i, j, stream):
    """A uniform number on [0, 1) for message ``k`` from UAV ``j`` to UAV ``i`` (``stream``
    0: loss, 1: jitter), a pure function of its arguments."""
    h = _mix(np.uint64(seed))
    h = _mix(h ^ np.uint64(k))
    h = _mix(h ^ (np.uint64(i) << np.uint64(32)) ^ np.uint64(j))
    h = _mix(h ^ np.uint64(stream))
    return float(h >> np.uint64(11)) * (1.0 / 9007199254740992.0)


@njit(cache=True)
def delivered(seed, k, i, j, m, loss, jitter, period):
    """True if message ``k`` from ``j`` to ``i`` is in ``i``'s inbox at read ``m``."""
    if loss > 0.0 and link_uniform(seed, k, i, j, 0) < loss:
        return False
    if jitter > 0.0:
        return (m - k) * period >= jitter * link_uniform(seed, k, i, j, 1) - 1e-12 * period
    return m >= k
