"""The speed bound as an event of the adaptive integrator.

The model's speed bound (``v' = 0`` at ``v_min`` or ``v_max`` while the law pushes out,
:func:`encircle.model.dynamics.saturate_input`) makes ``v'`` jump when a UAV reaches a bound. An
integrator that meets the jump inside a step sees a large error estimate, rejects, and
halves its way down to a step small enough to step over it: on random starts of the paper's
four UAVs, the ten or so bound arrivals of a 100 s run caused four fifths of its rejected
steps, and a step-size recovery after each.

So the adaptive integrator (:mod:`.dopri`) treats an arrival as an event:

1. At each step start every UAV strictly inside its bounds is *free*: for the whole step its
   bounds are lifted (``-inf, inf``), so each stage sees the same smooth law, whatever the
   stage's speed. A UAV on a bound (or within ``BAND`` of it) keeps its bounds, as before.
2. After an accepted step, the first time ``th`` in ``(0, 1]`` at which a free UAV's speed
   on the step's dense output leaves ``[v_min, v_max]`` is found (:func:`first_crossing`;
   the ends and three inner points are checked, then the crossing is bracketed and found
   by the Illinois method).
3. The step is cut there: the run continues from the dense output at ``t + th h`` with that
   UAV's speed put on its bound, so from then on it is on the bound. The next step starts
   with a fresh evaluation (the first-same-as-last stage belongs to the uncut step).

Arrivals inside the step (the large-swarm path). A cut ends the step for every UAV, so on
the large-swarm path the cuts grew with n: a 4096-UAV lattice (``examples/lattice-1024.toml``,
20 s) took 1,225 steps of which 1,154 ended at an arrival, against 76 with no arrival. But the
saturation acts on one UAV's speed state alone, so there an arrival is handled inside the
step, for the UAV concerned:

a. Every evaluation shows the dynamics (the kinematics ``p' = v [cos phi, sin phi]``, the
   law, its input ``u = M^-1 p''``) each free UAV's speed clipped to the true bounds
   (:func:`clip_free`), while its speed *state* integrates the law's ``v'`` unsaturated
   (its bounds are lifted, as in 1): the state is the free continuation ``w`` with ``w' =
   u``, smooth, and the speed everyone sees is ``min(v_max, max(v_min, w))``. After the
   crossing at ``th`` this is exactly the bounded model's speed (``v = v_max``, ``v' = 0``)
   for as long as the law pushes out: ``w`` then stays beyond the bound. The right-hand
   side of the others is continuous through the arrival (the kink is in their derivatives),
   which the error estimate sees and controls like any other error.
b. After the step, :func:`inside_crossings` keeps the step whole if every free UAV that
   crossed stays beyond the same bound at the dense output's later checked points and at
   the step's end, its law still pushing out there (``K[6]``); the projection after the step
   then puts its speed on the bound, from where it keeps its bounds as in 1. A UAV that
   crosses and comes back, or whose law turns, is cut as in 3 (the exact event).
c. With the observer in the loop (``speed_source = "observer"``) the law reads the speed
   estimate ``vh``, which integrates the applied ``v'``: ``vh' = v' + l2 sig(z - zh)^(1 + 2
   tau_o)`` (``eqn:nonlnrObs`` corrected, :func:`.rhs.observer_rhs`), with the bounded
   model's ``v'``, 0 after the arrival. Its state is a free continuation too: ``q`` with
   ``q' = u + l2 sig(z - zh)^(1 + 2 tau_o)``, the law's unsaturated ``v'`` (what the
   derivatives give it, the bounds lifted), and the estimate the law and the observer see is
   ``vh = q - (w - s)`` with ``s = min(v_max, max(v_min, w))`` the seen speed
   (:func:`clip_free`). Then ``vh' = q' - w' + s' = s' + l2 sig(z - zh)^(1 + 2 tau_o)``: the
   bounded model's estimate, since ``s' = u`` inside the bounds and ``s' = 0`` beyond them
   (for as long as the law pushes out, as in a). The observer's ``zh' = vh + (y cos phi - x
   sin phi) phi' + l1 sig(z - zh)^(1 + tau_o)`` reads that estimate
   (:func:`free_estimate_rates`), its ``z`` is measured on positions that moved at ``s``, and
   the law perceives ``vh`` clipped to the bounds, as everywhere
   (:func:`.conditions.perceive`). The projection after the step (:func:`.stepping.project`)
   puts ``w`` on its bound and moves ``q`` by the same amount, which leaves exactly ``vh``
   (it is the projection every path makes for an observer in the state, and that of each
   output sample), so b's test applies as it stands.

So the arrivals cost no step ends, only the error control's due for the kinks they make,
and their cost grows with the number of UAVs that arrive, not with its product with the
steps (``benchmarks/bench_scale.py --bounds``; with the observer in the loop
``benchmarks/bench_conditions.py``). The dense path keeps the cut (bit for bit);
``tests/test_speed_bound.py`` compares the two ways on the same 57-UAV swarm against a tight
reference, without and with the observer in the loop.

Bounds travel in a run's working copy of the parameter vector, ``2 n`` slots past
:data:`.layout.NPAR` and a mixed fleet's per-UAV table (``[v_min_i, v_max_i]`` per UAV,
:func:`bounded_copy`, :func:`.fleet.bound_base`); every saturation reads them through
:func:`speed_bounds`, which falls back to each UAV's true bounds (:mod:`.fleet`) on a vector
without them (the fixed-step method, whose steps cannot be cut). The true bounds are the
scalar slots, or a mixed fleet's table, from which :func:`restore_bounds` restores them. Sampled inputs are taken
with the true bounds (:func:`restore_bounds` before each sample).
"""

import numpy as np
from numba import njit

from encircle.numerics.kernels import dense_weights
from encircle.engine.fleet import bound_base, v_max_of, v_min_of
from encircle.engine.layout import SPEED_SRC, V, VH, ZH

__all__ = ["BAND", "speed_bounds", "bounded_copy", "freeze_bounds", "restore_bounds",
           "quarter_weights", "first_crossing", "inside_crossings", "clip_free", "unclip_free",
           "free_estimate_rates"]

#: a UAV within this much of a bound at a step start (relative to ``max(1, |bound|)``) keeps
#: its bounds for the step: a speed that just left a bound and returns to it is not an event
#: (that would cut the next step to nothing)
BAND = 1e-9


@njit(cache=True, error_model="numpy", inline="always")
def speed_bounds(par, i):
    """UAV ``i``'s ``(v_min, v_max)`` for this step: its own slots in a bounded copy, else
    its true bounds (:mod:`.fleet`)."""
    b = bound_base(par)
    if par.shape[0] > b:
        return par[b + 2 * i], par[b + 2 * i + 1]
    return v_min_of(par, i), v_max_of(par, i)


@njit(cache=True, error_model="numpy")
def bounded_copy(par, n):
    """A run's working copy of ``par`` with per-UAV bound slots, set to the true bounds."""
    b = bound_base(par)  # the slots and a mixed fleet's per-UAV table (.fleet)
    out = np.empty(b + 2 * n)
    for k in range(b):  # (an element loop: slice assignment compiles seconds of checks)
        out[k] = par[k]
    restore_bounds(out)
    return out


@njit(cache=True, error_model="numpy", _nrt=False)
def restore_bounds(par):
    """Every UAV's slots back to the true bounds."""
    b = bound_base(par)
    for k in range((par.shape[0] - b) // 2):
        par[b + 2 * k] = v_min_of(par, k)
        par[b + 2 * k + 1] = v_max_of(par, k)


@njit(cache=True, error_model="numpy", _nrt=False)
def freeze_bounds(y, par):
    """At a step start: lift the bounds of every UAV strictly inside them (farther than
    :data:`BAND` from both), keep them for the others."""
    b = bound_base(par)
    for i in range(y.shape[0]):
        lo, hi = v_min_of(par, i), v_max_of(par, i)
        blo = BAND * max(1.0, abs(lo))
        bhi = BAND * max(1.0, abs(hi))
        v = y[i, V]
        if v > lo + blo and v < hi - bhi:
            par[b + 2 * i] = -np.inf
            par[b + 2 * i + 1] = np.inf
        else:
            par[b + 2 * i] = lo
            par[b + 2 * i + 1] = hi


@njit(cache=True, error_model="numpy", inline="always")
def _excess(P, th, h, y, K, i, w, dw, lo, hi):
    """How far UAV ``i``'s dense-output speed at ``th`` is outside ``[lo, hi]`` (negative
    inside: the distance to the nearer bound with a minus sign)."""
    dense_weights(P, th, w, dw)
    return _excess_with(w, h, y, K, i, lo, hi)


@njit(cache=True, error_model="numpy", inline="always")
def _excess_with(w, h, y, K, i, lo, hi):
    """:func:`_excess` from the dense output's weights ``w (7,)`` at its ``th``."""
    s = 0.0
    for r in range(7):
        s += K[r, i, V] * w[r]
    v = y[i, V] + h * s
    return max(lo - v, v - hi)


@njit(cache=True, error_model="numpy", _nrt=False)
def quarter_weights(P, wq, dw):
    """The dense output's weights at ``th = 1/4, 1/2, 3/4`` into the rows of ``wq (3, 7)``,
    for :func:`first_crossing` (``dw (7,)``: work)."""
    for q in range(3):
        dense_weights(P, 0.25 * (q + 1), wq[q], dw)


@njit(cache=True, error_model="numpy", inline="always")
def _uav_crossing(P, h, y, ynew, K, i, lo, hi, w, dw, wq, best):
    """The first ``th`` in ``(0, 1]`` where UAV ``i``'s speed on the step's dense output
    leaves ``[lo, hi]``, if before ``best``; else 2.0. The ends and ``th = 1/4, 1/2, 3/4``
    are checked, then the crossing is bracketed and found by the Illinois method."""
    # bracket: the first of th = 1/4, 1/2, 3/4, 1 outside
    a, b = 0.0, -1.0
    fa = max(lo - y[i, V], y[i, V] - hi)
    fb = 0.0
    for q in range(1, 5):
        if a >= best:
            break  # a crossing after this one's start cannot come first
        th = 0.25 * q
        f = max(lo - ynew[i, V], ynew[i, V] - hi) if q == 4 else _excess_with(
            wq[q - 1], h, y, K, i, lo, hi)
        if f > 0.0:
            b, fb = th, f
            break
        a, fa = th, f
    if b < 0.0:
        return 2.0
    # Illinois: fa < 0 < fb; stop at 1e-13 of the step
    side = 0
    for it in range(80):
        if b - a <= 1e-13:
            break
        c = (a * fb - b * fa) / (fb - fa)
        if not (c > a and c < b):
            c = 0.5 * (a + b)
        fc = _excess(P, c, h, y, K, i, w, dw, lo, hi)
        if fc > 0.0:
            b, fb = c, fc
            if side == 1:
                fa *= 0.5
            side = 1
        else:
            a, fa = c, fc
            if side == -1:
                fb *= 0.5
            side = -1
    return b


@njit(cache=True, error_model="numpy", _nrt=False)
def first_crossing(P, h, y, ynew, K, par, w, dw, wq):
    """The first ``th`` in ``(0, 1]`` where a free UAV's speed leaves its bounds on the
    step's dense output (``P``: the pair's, :data:`.kernels.PAIRS`), and the UAV ((2.0, -1)
    if none). ``w, dw (7,)``: work; ``wq``: :func:`quarter_weights`."""
    base = bound_base(par)
    best, who = 2.0, -1
    for i in range(y.shape[0]):
        if par[base + 2 * i] != -np.inf:
            continue  # on a bound for this step
        lo, hi = v_min_of(par, i), v_max_of(par, i)
        b = _uav_crossing(P, h, y, ynew, K, i, lo, hi, w, dw, wq, best)
        if b < best:
            best, who = b, i
    return best, who


@njit(cache=True, error_model="numpy", _nrt=False)
def inside_crossings(P, h, y, ynew, K, par, w, dw, wq):
    """The large-swarm path's arrivals (module docstring, "Arrivals inside the step"): each
    free UAV whose speed crosses a bound at ``th`` and stays beyond it to the step's end, its
    law still pushing out there (``K[6]``), arrived inside the step: it needs no cut. Returns
    the first crossing ``th`` of any other (a speed that crosses and comes back, or whose
    law turns: the step is cut there, as :func:`first_crossing`) and its UAV; else ``(1.0,
    i)`` with ``i`` a UAV that arrived inside the step; else ``(2.0, -1)``. Arguments as
    :func:`first_crossing`."""
    base = bound_base(par)
    cut, who = 2.0, -1
    arrived = -1
    for i in range(y.shape[0]):
        if par[base + 2 * i] != -np.inf:
            continue  # on a bound for this step
        lo, hi = v_min_of(par, i), v_max_of(par, i)
        th = _uav_crossing(P, h, y, ynew, K, i, lo, hi, w, dw, wq, cut)
        if th > 1.0:
            continue
        # beyond the same bound at every checked point after th and at the end, pushed out
        up = ynew[i, V] > hi
        stays = (up and K[6, i, V] > 0.0) or (ynew[i, V] < lo and K[6, i, V] < 0.0)
        for q in range(1, 4):
            if stays and 0.25 * q > th:
                s = 0.0
                for r in range(7):
                    s += K[r, i, V] * wq[q - 1, r]
                v = y[i, V] + h * s
                stays = v > hi if up else v < lo
        if stays:
            arrived = i
        elif th < cut:
            cut, who = th, i
    if who >= 0:
        return cut, who
    if arrived >= 0:
        return 1.0, arrived
    return 2.0, -1


@njit(cache=True, error_model="numpy", inline="always")
def clip_free(y, par, dy):
    """Before an evaluation on the large-swarm path: each free UAV's speed seen by the
    dynamics is its state ``w`` clipped to the true bounds, ``s = min(v_max, max(v_min,
    w))`` (the state itself stays the free continuation, :func:`inside_crossings`); with the
    observer in the loop (``speed_source = "observer"``) its estimate seen by the law and the
    observer is its state ``q`` less the same excess, ``vh = q - (w - s)`` (module docstring,
    c). The states are kept in ``dy[:, V]`` and ``dy[:, VH]`` for :func:`unclip_free`."""
    b = bound_base(par)
    if par.shape[0] > b:
        obs = par[SPEED_SRC] > 0.0
        for i in range(y.shape[0]):
            if par[b + 2 * i] == -np.inf:
                v = y[i, V]
                dy[i, V] = v
                s = min(max(v, v_min_of(par, i)), v_max_of(par, i))
                y[i, V] = s
                if obs:
                    dy[i, VH] = y[i, VH]
                    y[i, VH] = y[i, VH] - (v - s)


@njit(cache=True, error_model="numpy", inline="always")
def unclip_free(y, par, dy):
    """The free UAVs' speed states (and with the observer in the loop their estimates' states)
    back from ``dy[:, V]`` (``dy[:, VH]``) (:func:`clip_free`)."""
    b = bound_base(par)
    if par.shape[0] > b:
        obs = par[SPEED_SRC] > 0.0
        for i in range(y.shape[0]):
            if par[b + 2 * i] == -np.inf:
                y[i, V] = dy[i, V]
                if obs:
                    y[i, VH] = dy[i, VH]


@njit(cache=True, error_model="numpy", inline="always")
def free_estimate_rates(y, par, dy):
    """After the derivatives ``dy = f(y)`` on the large-swarm path with the observer in the
    loop (module docstring, c): the observer's ``zh' = vh + (y cos phi - x sin phi) phi' +
    l1 sig(z - zh)^(1 + tau_o)`` (``eqn:nonlnrObs`` corrected, :func:`.rhs.observer_rhs`)
    reads the estimate ``vh = q - (w - s)``, not the state ``q`` it was given
    (:func:`unclip_free` runs before the derivatives): each free UAV's ``dy[:, ZH]`` loses the
    excess ``w - s`` of its speed state over its bounds (0 inside them). Nothing without the
    observer in the loop or without per-UAV bound slots (:func:`clip_free`)."""
    b = bound_base(par)
    if par.shape[0] > b and par[SPEED_SRC] > 0.0:
        for i in range(y.shape[0]):
            if par[b + 2 * i] == -np.inf:
                v = y[i, V]
                d = v - min(max(v, v_min_of(par, i)), v_max_of(par, i))
                if d != 0.0:
                    dy[i, ZH] -= d
