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
* Lost messages age the held ones by ``period`` times :func:`missed_reads` (``loss / (1 -
  loss)`` without jitter; :func:`expected_age`), and at ``tau = 0`` the offset is
  :func:`hold_offset` at those ages. At ``tau != 0`` the pair term's signed power balances
  the lag quasi-statically (:func:`balance_offset`, :func:`uniform_balance_offset`): the
  offset stays proportional to ``v_t`` times the age, at a slope set by ``tau`` and the
  formation's target share, the ages counting through their ``alpha1``-power means
  (:func:`power_mean_ages`), which loss spreads.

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
from scipy.optimize import root

from encircle.errors import ValidationError
from encircle.model.graph import weights
from encircle.model.scenario import Scenario

__all__ = ["formation_jacobi", "mode_gains", "second_order_crossover",
           "second_order_delay_margin", "second_order_loop", "mode_loop", "delay_margin",
           "onset_age", "neutral_onset_age", "hold_offset", "mean_age", "broadcast_age",
           "missed_reads", "read_lag_pmf", "expected_age", "power_mean_ages", "balance_offset",
           "uniform_balance_offset"]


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


def missed_reads(period: float, loss: float, jitter: float = 0.0) -> float:
    """The mean number of broadcasts by which the message in use is older than the newest
    one sent before the last read, under the comm model's loss and jitter
    (:mod:`encircle.model.comm`).

    At read ``m`` the newest message in the inbox is ``m - K``: message ``m - j`` is not
    there with probability ``q_j = loss + (1 - loss) P(jitter u > j period)``, independently
    of the others (each link and message draws its own ``u``), so ``P(K >= k) =
    q_0 ... q_(k-1)`` and ``E K = sum_k P(K >= k)``. Without jitter ``q_j = loss`` and
    ``E K = loss / (1 - loss)``; with it, ``q_j = loss + (1 - loss) max(0, 1 - j period /
    jitter)`` for the first ``ceil(jitter / period)`` broadcasts and ``loss`` after."""
    if not period > 0.0:
        raise ValidationError("comm.period", period, "> 0 (messages modelled)")
    if not 0.0 <= loss < 1.0:
        raise ValidationError("comm.loss", loss, "in [0, 1) (at 1 no message ever arrives)")
    if not (jitter >= 0.0 and math.isfinite(jitter)):
        raise ValidationError("comm.jitter", jitter, ">= 0 and finite")
    total, prod, j = 0.0, 1.0, 0
    while jitter > 0.0 and j * period < jitter:  # the broadcasts jitter may still delay
        prod *= loss + (1.0 - loss) * (1.0 - j * period / jitter)
        total += prod
        j += 1
    return total + prod * loss / (1.0 - loss)  # the geometric tail, q_j = loss


def read_lag_pmf(period: float, loss: float, jitter: float = 0.0, tail: float = 1e-15) -> np.ndarray:
    """``P(K = k)``, ``k = 0, 1, ...``, of :func:`missed_reads`' lag ``K`` (to a remaining
    probability below ``tail``)."""
    missed_reads(period, loss, jitter)  # the checks
    surv, out, j = 1.0, [], 0  # surv = P(K >= j)
    while surv > tail:
        q = loss + (1.0 - loss) * max(0.0, 1.0 - j * period / jitter) if jitter > 0.0 else loss
        out.append(surv * (1.0 - q))
        surv *= q
        j += 1
    return np.array(out)


def power_mean_ages(latency: float, period: float, alpha: float, loss: float = 0.0,
                    jitter: float = 0.0) -> tuple[float, float]:
    """The ``alpha``-power means ``E[a^alpha]^(1/alpha)`` of the age of the message in use
    (``latency + period (u + K)``, ``u`` uniform on [0, 1): the hold's sawtooth) and of the
    age a broadcast's acceleration was computed from (:func:`broadcast_age` ``+ period
    K``), ``K`` of :func:`read_lag_pmf`. At ``alpha = 1`` they are :func:`expected_age` and
    its broadcast counterpart; for ``alpha > 1`` they exceed them (Jensen), more so the
    wider the ages spread (the more messages are lost)."""
    if not (alpha > 0.0 and math.isfinite(alpha)):
        raise ValidationError("alpha", alpha, "> 0 and finite")
    pk = read_lag_pmf(period, loss, jitter)
    k = np.arange(len(pk), dtype=float)
    lo, hi = latency + period * k, latency + period * (k + 1.0)
    held = np.sum(pk * (hi ** (alpha + 1.0) - lo ** (alpha + 1.0))) / (period * (alpha + 1.0))
    sent = np.sum(pk * (broadcast_age(latency, period) + period * k) ** alpha)
    return float(held ** (1.0 / alpha)), float(sent ** (1.0 / alpha))


def expected_age(latency: float, period: float, loss: float = 0.0, jitter: float = 0.0) -> float:
    """The mean age of the message in use under a hold with lost and jittered messages:
    :func:`mean_age` plus ``period`` times :func:`missed_reads`; without jitter
    ``latency + period / 2 + period loss / (1 - loss)``."""
    return mean_age(latency, period) + period * missed_reads(period, loss, jitter)


def hold_offset(scenario: Scenario, velocity: ArrayLike, latency: float | None = None,
                period: float | None = None, exact: bool = True, loss: float = 0.0,
                jitter: float = 0.0) -> np.ndarray:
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
    run).

    ``loss`` and ``jitter`` (default 0, whatever the scenario's ``comm``) age the held
    messages and those a broadcast's acceleration was computed from alike, by ``period``
    times :func:`missed_reads`: the loop is linear and the draws are independent of the
    states, so the mean offset is the formula's at the mean ages."""
    comm = scenario.comm
    L = comm.latency if latency is None else float(latency)
    T = comm.period if period is None else float(period)
    J, _ = formation_jacobi(scenario)
    n = J.shape[0]
    j1 = J @ np.ones(n)
    sol = np.linalg.solve(np.eye(n) - J, j1)
    extra = T * missed_reads(T, loss, jitter) if (loss or jitter) else 0.0
    am = mean_age(L, T) + extra
    c = J @ sol * (broadcast_age(L, T) + extra) + j1 * am if exact else sol * am
    v = np.asarray(velocity, dtype=float).reshape(2)
    return -np.outer(c, v)


def _law_powers(scenario):
    """``(alpha1, k1)`` of the scenario's law (``eqn:controllerCJ``)."""
    law = scenario.controller
    if not hasattr(law, "alpha1"):
        raise ValidationError("controller.law", type(law).__name__,
                              "a law with a signed power on positions (alpha1, k1)")
    return float(law.alpha1), float(law.k1)


def _ages(scenario, latency, period, loss, jitter, alpha, spread):
    """``(a_mean, a_0)``: the ages of the messages in use and of those a broadcast's
    acceleration was computed from, their means or (``spread``) their ``alpha``-power
    means."""
    comm = scenario.comm
    L = comm.latency if latency is None else float(latency)
    T = comm.period if period is None else float(period)
    if spread:
        return power_mean_ages(L, T, alpha, loss, jitter)
    extra = T * missed_reads(T, loss, jitter)
    return mean_age(L, T) + extra, broadcast_age(L, T) + extra


def uniform_balance_offset(scenario: Scenario, velocity: ArrayLike, latency: float | None = None,
                           period: float | None = None, loss: float = 0.0,
                           jitter: float = 0.0, spread: bool = True) -> np.ndarray:
    """The steady error ``(2,)`` m of every UAV under held messages at any ``tau``, in closed
    form, for a formation whose UAVs all have the same target share ``beta = a_it / d_i``
    (:func:`formation_jacobi`; the paper's square), the weights frozen at the slots.

    With every neighbour's message ``a`` seconds old its position difference is ``e_i - e_j
    + v_t a = v_t a`` (all errors equal), so the pair term of ``eqn:controllerCJ`` is
    ``k1 sig(v_t a)^alpha1`` (velocities equal, element-wise powers). The broadcast
    accelerations ``b`` (the law at the broadcast instant, ages ``a_0``) and the time mean of
    the law (zero in the steady state, ages ``a_mean``) balance where::

        beta b = -k1 [beta sig(e)^alpha1 + (1 - beta) sig(v_t a_0)^alpha1]
        0 = -k1 [beta sig(e)^alpha1 + (1 - beta) sig(v_t a_mean)^alpha1] + (1 - beta) b

    so ``sig(e)^alpha1 = -(1 - beta) sig(v_t a_mean)^alpha1 - (1 - beta)^2 / beta
    sig(v_t a_0)^alpha1`` per component: ``k1`` cancels and the offset stays proportional
    to ``v_t`` times the age at every ``tau``, the law's power setting only its slope
    ``[(1 - beta) + (1 - beta)^2 / beta]^(1 / alpha1) = ((1 - beta) / beta)^(1 / alpha1)``
    (``a_0 = a_mean``): larger than at ``tau = 0`` for ``tau > 0`` when that ratio is below 1.
    At ``tau = 0`` it is :func:`hold_offset`.

    The pair term averages ``sig(v_t a)^alpha1`` over the ages' spread (the hold's sawtooth,
    the lost messages), so the ages are their ``alpha1``-power means
    (:func:`power_mean_ages`); ``spread=False`` takes their means (:func:`expected_age`),
    the same at ``tau = 0``."""
    alpha, _ = _law_powers(scenario)
    _, beta = formation_jacobi(scenario)
    if not np.allclose(beta, beta[0], rtol=1e-9, atol=0.0) or not 0.0 < beta[0] <= 1.0:
        raise ValidationError("formation", beta.round(6).tolist(),
                              "the same target share a_it / d_i > 0 for every UAV")
    b = float(beta[0])
    am, a0 = _ages(scenario, latency, period, loss, jitter, alpha, spread)
    v = np.asarray(velocity, dtype=float).reshape(2)
    w = (1.0 - b) * np.abs(v * am) ** alpha + (1.0 - b) ** 2 / b * np.abs(v * a0) ** alpha
    return -np.sign(v) * w ** (1.0 / alpha)


def balance_offset(scenario: Scenario, velocity: ArrayLike, latency: float | None = None,
                   period: float | None = None, loss: float = 0.0, jitter: float = 0.0,
                   spread: bool = True) -> np.ndarray:
    """The quasi-static steady error ``(n, 2)`` m of each UAV under held messages at any
    ``tau``: the balance of :func:`uniform_balance_offset` for any formation, the weights of
    ``eqn:adj`` at the distances the UAVs see (``|P_i + e_i|`` to the target, ``|P_i + e_i -
    P_j - e_j + v_t a|`` to a message ``a`` seconds old), solved for the errors ``e`` and the
    broadcast accelerations ``b``::

        d_i(a_0) b_i = -k1 a_it sig(e_i)^alpha1 + sum_j a_ij(a_0) [b_j - k1 sig(e_i - e_j + v_t a_0)^alpha1]
        0 = -k1 a_it sig(e_i)^alpha1 + sum_j a_ij(a_mean) [b_j - k1 sig(e_i - e_j + v_t a_mean)^alpha1]

    (``scipy.optimize.root`` from :func:`hold_offset`'s errors). The UAVs' velocities are
    taken equal (the velocity term vanishes) and the ages at their ``alpha1``-power means
    (:func:`power_mean_ages`; ``spread=False``: their means, :func:`expected_age`): the
    sawtooth of the hold and the spread of the loss enter only through them. At ``tau = 0``
    with the weights frozen it is :func:`hold_offset` exactly."""
    alpha, k1 = _law_powers(scenario)
    am, a0 = _ages(scenario, latency, period, loss, jitter, alpha, spread)
    v = np.asarray(velocity, dtype=float).reshape(2)
    P = np.asarray(scenario.formation.offsets, dtype=float)
    g = scenario.graph
    n = P.shape[0]
    off = ~np.eye(n, dtype=bool)

    def w(r):
        return np.where(r <= g.R, np.exp(-g.sigma * r / g.R), 0.0)

    def spow(x):
        return np.sign(x) * np.abs(x) ** alpha

    def parts(e, age):
        rel = (P + e)[:, None, :] - (P + e)[None, :, :] + v * age  # (i, j, 2)
        A = np.where(off, w(np.hypot(rel[..., 0], rel[..., 1])), 0.0)
        push = k1 * np.einsum("ij,ijc->ic", A, spow(rel - (P[:, None, :] - P[None, :, :])))
        return A, push

    def residual(x):
        e, b = x[:2 * n].reshape(n, 2), x[2 * n:].reshape(n, 2)
        r = np.hypot(*(P + e).T)
        at = w(r)
        if g.target_link == "broadcast":
            at = np.maximum(at, np.exp(-g.sigma))
        own = k1 * at[:, None] * spow(e)
        A0, push0 = parts(e, a0)
        Am, pushm = parts(e, am)
        r1 = (at + A0.sum(axis=1))[:, None] * b + own + push0 - A0 @ b
        r2 = own + pushm - Am @ b
        return np.concatenate([r1.ravel(), r2.ravel()])

    e0 = hold_offset(scenario, v, latency, period, loss=loss, jitter=jitter)
    J, _ = formation_jacobi(scenario)
    b0 = -k1 * (e0 + np.outer(np.linalg.solve(np.eye(n) - J, J @ np.ones(n)), v) * a0)
    sol = root(residual, np.concatenate([e0.ravel(), b0.ravel()]), method="hybr")
    if not sol.success:
        raise ValidationError("formation", sol.message, "a steady balance the solver finds")
    return sol.x[:2 * n].reshape(n, 2)


def _check_gains(k1, k2):
    for name, k in (("k1", k1), ("k2", k2)):
        if not (k > 0.0 and math.isfinite(k)):
            raise ValidationError(f"controller.{name}", k, "> 0 and finite")
