"""The closed loop at ``tau = 0`` linearised about the formation, its messages as a delay: delay
margins and the steady offset a held message causes.

At ``tau = 0`` the law (``eqn:controllerCJ`` with ``alpha1 = alpha2 = 1``, i.e. ``eqn:controlIP``)
is linear. With the errors ``e_i = p_i - P_i - p_t`` and, under the comm model
(:mod:`encircle.model.comm`), neighbour ``j``'s message ``age`` seconds old, UAV ``i`` asks for::

    d_i p''_i = a_it [p''_t - k1 e_i - k2 e_i']
              + sum_j a_ij [c p''_j(t-a) - k1 (p^_i - p^_j(t-a)) - k2 (p'_i - p'_j(t-a))]

(``d_i = a_it + sum_j a_ij``; ``c = 1`` when the neighbours' accelerations travel in the
messages, every ``neighbour_accel`` mode but ``target``, ``c = 0`` in ``target``).
Linearised about the planned formation (the weights ``a`` frozen at the slots'
distances, ``J = D^-1 A``, whose eigenvalues ``lambda`` are real and inside ``(-1, 1)`` while
every UAV has a path to the target: ``D^-1/2 A D^-1/2`` is symmetric and ``J 1 < 1``), with a
constant age ``a`` it splits into one scalar loop per eigenvalue of ``J``::

    P(s) - lambda e^{-s a} Q(s) = 0,   P(s) = s^2 + k2 s + k1,
    Q(s) = c s^2 + k2 s + k1 + x [k1 a s + (k1 a^2 / 2 + k2 a) s^2]

(``x = 1`` under ``hold = "extrapolate"``, whose prediction ``p + v a + p'' a^2 / 2``,
``v + p'' a`` adds the bracket; ``x = 0`` under ``"hold"``). The loop transfer function is
``L(s) = -lambda Q(s) / P(s)`` with the delay ``e^{-s a}``; its delay margin (phase margin
over crossover frequency, python-control's ``control.stability_margins``) is the largest
delay the loop takes.

Findings this module gives (the documentation's results page, "Why latency costs an
offset, and when it costs stability"):

* ``c = 1, x = 0`` (the paper's exact mode, held messages): ``Q = P``, so the equation factors
  as ``P(s) (1 - lambda e^{-s a}) = 0``: the loop is ``-lambda``, of gain ``|lambda| < 1`` at
  every frequency: **stable for every latency** (no crossover, an infinite delay margin).
  Latency instead costs a **steady offset**: a target moving at ``v_t`` has moved
  ``v_t a`` since the message, every UAV sees its neighbours that far behind their slots,
  and with ``s = e'' + k1 e + k2 e'`` the loop reads ``s = J s(t - a) - k1 v_t a J 1``, so
  the formation settles trailing the target by::

      e = -(I - J)^-1 J 1 v_t a_mean,   a_mean = latency + period / 2

  (:func:`hold_offset`: the zero-order hold's mean age; the exact mean of the sampled
  hold, which also counts the age of the accelerations in the messages, is in its
  docstring).
* ``x = 1`` (extrapolated messages): the prediction removes the offset of a steadily moving
  target but its gain ``|lambda| (1 + k2 a + k1 a^2 / 2)`` at high frequency grows with the
  age: beyond the age where the loop's delay margin falls below the age itself the
  formation oscillates, the speed bounds keeping it finite (:func:`onset_age`). For the paper's formation no
  gain crossover comes first: the onset is where that high-frequency gain reaches 1
  (:func:`neutral_onset_age`).

The reference loop with a closed form, a double integrator whose whole error feedback is
late (``e'' = -k1 e(t - a) - k2 e'(t - a)``, e.g. a zero-order-held input), has
``L(s) = (k2 s + k1) / s^2``: ``|L(j w)| = 1`` gives ``w^4 = k1^2 + k2^2 w^2``, so::

    w_c^2 = (k2^2 + sqrt(k2^4 + 4 k1^2)) / 2,   PM = atan(k2 w_c / k1),   a* = PM / w_c

(:func:`second_order_delay_margin`).
"""

from __future__ import annotations

import math

import control
import numpy as np
from numpy.typing import ArrayLike

from encircle.errors import ValidationError
from encircle.model.graph import weights
from encircle.model.scenario import Scenario

__all__ = ["formation_jacobi", "mode_gains", "second_order_crossover",
           "second_order_delay_margin", "second_order_loop", "mode_loop", "delay_margin",
           "onset_age", "neutral_onset_age", "hold_offset", "mean_age", "broadcast_age"]


def formation_jacobi(scenario: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """``(J, beta)`` at the planned formation: ``J = D^-1 A`` (``A`` the UAV-UAV weights of
    ``eqn:adj`` at the slots' distances, ``D`` the degrees with the target's weight
    ``a_it`` at ``|P_i|``, floored at ``exp(-sigma)`` under ``target_link = "broadcast"``)
    and ``beta = a_it / d_i``. Rows of a UAV without any link are zero."""
    if scenario.formation is None:
        raise ValidationError("formation", None, "a formation (the linearisation is about it)")
    P = np.asarray(scenario.formation.offsets, dtype=float)
    g = scenario.graph
    A = weights(P, g.R, g.sigma)
    r = np.hypot(P[:, 0], P[:, 1])
    at = np.where(r <= g.R, np.exp(-g.sigma * r / g.R), 0.0)
    if g.target_link == "broadcast":
        at = np.maximum(at, np.exp(-g.sigma))
    d = at + A.sum(axis=1)
    safe = np.where(d > 0.0, d, 1.0)
    return A / safe[:, None], np.where(d > 0.0, at / safe, 0.0)


def mode_gains(scenario: Scenario) -> np.ndarray:
    """The eigenvalues ``lambda`` of ``J`` (:func:`formation_jacobi`), real (``J`` is similar
    to the symmetric ``D^-1/2 A D^-1/2``), ascending."""
    J, _ = formation_jacobi(scenario)
    return np.sort(np.linalg.eigvals(J).real)


def second_order_crossover(k1: float, k2: float) -> float:
    """Crossover of ``L(s) = (k2 s + k1) / s^2``: ``w_c^2 = (k2^2 + sqrt(k2^4 + 4 k1^2)) / 2``,
    the positive root of ``w^4 = k1^2 + k2^2 w^2`` (``|L(j w)| = 1``)."""
    _check_gains(k1, k2)
    return math.sqrt((k2 * k2 + math.sqrt(k2**4 + 4.0 * k1 * k1)) / 2.0)


def second_order_delay_margin(k1: float, k2: float) -> float:
    """Delay margin of ``e'' = -k1 e(t - a) - k2 e'(t - a)`` in closed form: the phase of
    ``L(j w) = (k1 + j k2 w) / (-w^2)`` is ``-pi + atan(k2 w / k1)``, so the phase margin is
    ``atan(k2 w_c / k1)`` and the margin ``a* = atan(k2 w_c / k1) / w_c`` s."""
    wc = second_order_crossover(k1, k2)
    return math.atan2(k2 * wc, k1) / wc


def second_order_loop(k1: float, k2: float) -> control.TransferFunction:
    """``L(s) = (k2 s + k1) / s^2`` (python-control)."""
    _check_gains(k1, k2)
    return control.tf([k2, k1], [1.0, 0.0, 0.0])


def neutral_onset_age(k1: float, k2: float, lam: float) -> float:
    """The age at which the extrapolated loop's gain at infinite frequency,
    ``|lambda| (c + k2 a + k1 a^2 / 2)`` with ``c = 1`` (accelerations in the messages),
    reaches 1: ``a = (-k2 + sqrt(k2^2 + 2 k1 (1 / |lambda| - 1))) / k1`` s. Beyond it the
    neutral equation ``s^2 (1 - lambda q2 e^{-s a}) ~ 0`` has roots of real part
    ``ln |lambda q2| / a > 0``; ``inf`` for ``lambda = 0``."""
    _check_gains(k1, k2)
    if lam == 0.0:
        return math.inf
    return (-k2 + math.sqrt(k2 * k2 + 2.0 * k1 * (1.0 / abs(lam) - 1.0))) / k1


def mode_loop(k1: float, k2: float, lam: float, age: float = 0.0, accel: bool = True,
              extrapolate: bool = False) -> control.TransferFunction:
    """The loop ``L(s) = -lambda Q(s) / P(s)`` of one eigenvalue ``lambda`` of ``J`` (module
    docstring), the delay ``e^{-s age}`` left out: ``accel`` the neighbours' accelerations in
    the messages (``c``), ``extrapolate`` the prediction over ``age`` (``x``)."""
    _check_gains(k1, k2)
    if not -1.0 < lam < 1.0:
        raise ValidationError("lambda", lam, "in (-1, 1) (an eigenvalue of D^-1 A of a "
                              "rooted formation)")
    if not (age >= 0.0 and math.isfinite(age)):
        raise ValidationError("age", age, ">= 0 and finite")
    q2 = (1.0 if accel else 0.0)
    q1 = k2
    if extrapolate:
        q2 += k1 * age * age / 2.0 + k2 * age
        q1 += k1 * age
    return control.tf([-lam * q2, -lam * q1, -lam * k1], [1.0, k2, k1])


def delay_margin(loop: control.TransferFunction) -> float:
    """The delay margin of ``1 + L(s) e^{-s a} = 0`` for a loop stable without delay: the
    least over the gain crossovers of phase margin / crossover frequency (python-control's
    ``control.stability_margins``, ``returnall``), ``inf`` when ``|L| < 1`` everywhere,
    0 when the loop's gain at infinite frequency is 1 or more (a neutral loop: arbitrarily
    fast oscillations, whatever the delay)."""
    num, den = (np.atleast_1d(np.squeeze(x)) for x in control.tfdata(loop))
    if len(num) == len(den) and abs(num[0] / den[0]) >= 1.0:
        return 0.0
    _, pm, _, _, wpc, _ = control.stability_margins(loop, returnall=True)
    best = math.inf
    for p, w in zip(np.atleast_1d(pm), np.atleast_1d(wpc)):
        if not (np.isfinite(p) and np.isfinite(w)) or w <= 0.0:
            continue
        p = math.radians(float(p)) % (2.0 * math.pi)  # the phase left until -180 degrees
        best = min(best, p / float(w))
    return best


def onset_age(k1: float, k2: float, lams: ArrayLike, accel: bool = True, extrapolate: bool = False,
              max_age: float = 10.0, tol: float = 1e-4) -> float:
    """The least constant age ``a`` at which some mode's loop (``lams``: the eigenvalues of
    ``J``) has a delay margin at most ``a``, the linearised onset of instability
    (bisection on ``delay_margin(mode_loop(..., a)) - a``, to ``tol`` s); ``inf`` if none up
    to ``max_age``. Without extrapolation the loops do not depend on ``a`` and this is the
    least delay margin."""
    lams = np.atleast_1d(np.asarray(lams, dtype=float))

    def slack(a):
        return min(delay_margin(mode_loop(k1, k2, float(lam), a, accel, extrapolate)) - a
                   for lam in lams)

    if not extrapolate:
        m = slack(0.0)
        return m if m <= max_age else math.inf
    grid = np.linspace(0.0, max_age, 201)
    prev = grid[0]
    if slack(prev) <= 0.0:
        return 0.0
    for a in grid[1:]:
        if slack(a) <= 0.0:
            lo, hi = prev, a
            while hi - lo > tol:
                mid = 0.5 * (lo + hi)
                lo, hi = (mid, hi) if slack(mid) > 0.0 else (lo, mid)
            return 0.5 * (lo + hi)
        prev = a
    return math.inf


def mean_age(latency: float, period: float) -> float:
    """The mean age of the message in use under a hold: ``latency + period / 2`` (the
    zero-order hold's mean delay; messages are used from ``latency`` to ``latency + period``
    after they were sent)."""
    return latency + period / 2.0


def broadcast_age(latency: float, period: float) -> float:
    """The age of the messages a broadcast's acceleration was computed from: the one in use
    just before that instant's read, ``period (floor(latency / period) + 1)`` (reads at
    ``m period + latency``; a message sent at ``t_k`` carries ``p''`` computed from the
    messages held until ``t_k``)."""
    if not period > 0.0:
        raise ValidationError("comm.period", period, "> 0 (messages modelled)")
    return period * (math.floor(latency / period + 1e-9) + 1.0)


def hold_offset(scenario: Scenario, velocity: ArrayLike, latency: float | None = None,
                period: float | None = None, exact: bool = True) -> np.ndarray:
    """The steady mean error ``(n, 2)`` m of each UAV under held messages (``c = 1``, the
    module docstring) while the target moves at the constant ``velocity`` (m/s, 2-vector),
    ``latency`` and ``period`` defaulting to the scenario's ``comm``.

    ``s = e'' + k1 e + k2 e'`` obeys ``s(t) = J s_j(t_k) - k1 v_t a(t) J 1`` (``t_k`` the
    message's time, ``a(t)`` its age); in the periodic steady state ``s(t_k) = -(I - J)^-1
    J 1 k1 v_t a_0`` (``a_0`` = :func:`broadcast_age`) and the time mean of ``e`` is that of
    ``s`` over ``k1`` (``e''``, ``e'`` average to zero):

        e = -[J (I - J)^-1 J 1 a_0 + J 1 a_mean] v_t          (exact)
        e = -(I - J)^-1 J 1 v_t a_mean                          (exact=False: a_0 = a_mean)

    ``a_mean`` = :func:`mean_age`. The weights are those of the planned formation; an
    offset large against the slots' spacing moves them (the spread between the UAVs of a
    run)."""
    comm = scenario.comm
    L = comm.latency if latency is None else float(latency)
    T = comm.period if period is None else float(period)
    J, _ = formation_jacobi(scenario)
    n = J.shape[0]
    j1 = J @ np.ones(n)
    sol = np.linalg.solve(np.eye(n) - J, j1)
    am = mean_age(L, T)
    c = J @ sol * broadcast_age(L, T) + j1 * am if exact else sol * am
    v = np.asarray(velocity, dtype=float).reshape(2)
    return -np.outer(c, v)


def _check_gains(k1, k2):
    for name, k in (("k1", k1), ("k2", k2)):
        if not (k > 0.0 and math.isfinite(k)):
            raise ValidationError(f"controller.{name}", k, "> 0 and finite")
