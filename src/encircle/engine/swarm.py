"""Large swarms: the engine's two ways of evaluating the control law, chosen per batch.

Up to :data:`DENSE_MAX_N` UAVs the dense :func:`~.rhs.control_law` visits all pairs and
solves the exact neighbour-acceleration system by elimination; beyond, the sparse law of
:mod:`.sparse_law` walks cell-list neighbour lists (:mod:`.neighbours`, side ``R`` plus a
skin of ``R / 10``, rebuilt when some UAV has moved more than half the skin) and solves
``[(L_n + B_n) kron I2] p''_f = (b_n kron I2) p''_t + c`` (reading decision 3) by
conjugate gradients with a two-level preconditioner (Jacobi plus a coarse correction on cell
aggregates, :mod:`.preconditioner`, refreshed at list rebuilds), warm-started from the last
two solves extrapolated in time (:func:`.sparse_law.warm_guess`), to the relative residual
``controller.solve_tol``. Both give the same numbers (to the solve's tolerance;
``tests/test_swarm.py``): the choice is speed only, O(n^2)-O(n^3) against O(n d) per
evaluation for d neighbours.

The choice is made by the *type* of a marker array the batch passes to the integrators
(``kind``: 1-D for dense, 2-D ``(capacity, 1)`` for sparse, its first dimension the
neighbour-list capacity), so each path is its own compiled specialisation and the dense one
carries no trace of the other. A list that overflows its capacity is recorded
(``stats[ST_OVERFLOW]`` = the capacity needed); the caller reruns that run with larger lists.
Under the sparse path ``lambda_2`` is not computed in the loop (its output is NaN) but
afterwards from the samples by a sparse eigensolver (:mod:`.connectivity`).

Real conditions (messages, faults, output feedback) take either path: the dense one's law is
:mod:`.conditions`', the sparse one's :mod:`.swarm_conditions`', with the same semantics;
:func:`control` and :func:`step_start` choose by the work's type, and wind acts on both
(:func:`.conditions.cond_wind`).
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numba.extending import overload

from encircle.engine.layout import (
    MODE,
    MODE_CHEBYSHEV,
    MODE_ROUNDS,
    RANGE,
    ROUNDS,
    ROUNDS_TOL,
    SIGMA,
    SOLVE_TOL,
    ST_CG,
    ST_COARSE,
    ST_OVERFLOW,
    ST_REBUILDS,
    ST_SHORT,
    TAB_H,
)
from encircle.engine.neighbours import build_lists, max_displacement
from encircle.numerics.preconditioner import band_view, build_two_level
from encircle.engine.layout import TS
from encircle.engine.conditions import cond_control, cond_wind, dense_step_start
from encircle.engine.rhs import (
    DENSE_WORK,
    control_law,
    derivatives,
    held_input,
    kinematics,
    lambda2_space,
    target_at,
    target_floor,
    work_arrays,
)
from encircle.model.limits import DENSE_MAX_N
from encircle.engine.layout import COND, ORBIT
from encircle.engine.moving_slots import slot_turn
from encircle.engine.sparse_law import (
    MAX_CG_ITERATIONS,
    SKIN_FRACTION,
    sparse_control_law,
    tail_control_law,
    use_sparse,
    warm_guess,
    warm_store,
)
from encircle.engine.formation_tail import on_formation_tail
from encircle.engine.swarm_conditions import memo_space, sparse_cond_control, sparse_step_start
from encircle.engine.speed_bound import (
    clip_free,
    first_crossing,
    free_estimate_rates,
    inside_crossings,
    unclip_free,
)

__all__ = ["DENSE_MAX_N", "use_sparse", "kind_marker", "new_work", "evaluate", "make_work",
           "control", "closed_loop", "closed_loop_inline", "lambda_space", "finish",
           "step_start", "bound_arrival", "overflowed", "SKIN_FRACTION", "MAX_CG_ITERATIONS", "COARSE_PER_UAV"]

#: room for the coarse factor's band, numbers per UAV (beyond it: Jacobi alone, counted in
#: ``Result.integrator["coarse_fallbacks"]``); the W3 lattice (120 m, R = 300 m) needs about 0.06 n^1.5 (0.12 M for n = 16384)
COARSE_PER_UAV = 16


def kind_marker(n: int, capacity: int = 0, sparse: bool | None = None) -> np.ndarray:
    """The marker that selects the path for ``n`` UAVs (``sparse``: default
    :func:`use_sparse`; ``capacity``: neighbour slots per UAV of the sparse path)."""
    if not (use_sparse(n) if sparse is None else sparse):
        return np.zeros(1)
    return np.zeros((max(8, int(capacity)), 1))


@njit(cache=True, error_model="numpy")
def _sparse_work(n, cap):
    # all arrays (no container): the kernels between the integrator and the law are compiled
    # without reference counting, which cannot pass containers through; c (n, 10): as the
    # dense path's (rhs.work_arrays), c[:, 6:8] the observer's origin (.observer_frame),
    # c[:, 8] its tail flag (.observer_tail), c[:, 9] the formation's (.formation_tail)
    return (np.zeros((n, 2)), np.zeros((n, 2)), np.zeros((n, 2)), np.zeros((n, 2)),
            np.zeros(n + 1, dtype=np.int64), np.zeros((n, cap), dtype=np.int32),
            np.zeros(n, dtype=np.int64), np.zeros((n, 10)), np.zeros(6), np.zeros((n, cap)),
            np.zeros(n), np.zeros(n), np.full((n, 2), np.inf), np.zeros((8, n, 2)),
            np.zeros((n, 2)), np.full(n, -1, dtype=np.int64),
            np.zeros(COARSE_PER_UAV * n + 4096), np.zeros(7, dtype=np.int64),
            np.zeros((2, n, 2)), np.full(2, -np.inf), memo_space(n))


def make_work(n, kind):
    """Work arrays of one run for the path ``kind`` selects (compiled: see overload)."""
    raise NotImplementedError  # pragma: no cover - replaced in compiled code


@overload(make_work, jit_options={"cache": True})
def _make_work(n, kind):
    if kind.ndim == 1:
        return lambda n, kind: work_arrays(n)
    return lambda n, kind: _sparse_work(n, kind.shape[0])


def control(t, y, model, work, law):
    """The control law on either path (compiled: see overload)."""
    raise NotImplementedError  # pragma: no cover


@njit(cache=True, error_model="numpy", _nrt=True)
def _sparse_control(t, y, model, work, law):
    par, lp, offsets, ttab = model[0], model[1], model[2], model[3]
    (u, acc, acc_mem, u_hold, rooted, nbr, cnt, c, tgt, wgt, tw, wsum, ref, swork, guess, agg,
     coarse, sstat, hist, th, memo) = work  # sstat: CG products, rebuilds, capacity needed,
    # bw, m, fallbacks; hist, th: the last two exact solves and their times (the warm start);
    # memo: the point of the last evaluation under real conditions (.swarm_conditions)
    if on_formation_tail(c):  # the swarm on its slots, exactly (.formation_tail)
        target_at(t, ttab, par[TAB_H], tgt)
        tail_control_law(y, par, tgt, nbr, cnt, u, acc, rooted, guess, swork)
        warm_store(t, guess, hist, th)
        return
    R, sigma = par[RANGE], par[SIGMA]
    skin = SKIN_FRACTION * R
    rebuilt = False
    if max_displacement(y, ref) > 0.5 * skin:
        mx = build_lists(y, R + skin, nbr, cnt)
        rebuilt = True
        sstat[1] += 1
        if mx > nbr.shape[1] and mx > sstat[2]:
            sstat[2] = mx
        for i in range(y.shape[0]):
            ref[i, 0] = y[i, 0]
            ref[i, 1] = y[i, 1]
    target_at(t, ttab, par[TAB_H], tgt)
    floor = target_floor(par)
    exact = int(par[MODE]) == 0
    if exact:  # start CG from the last two solves extrapolated to t
        warm_guess(t, hist, th, guess)
    om = par[ORBIT]  # the slots' rotation rate (encircle.model.orbit; 0: fixed slots)
    cs, sn = slot_turn(t, om)
    its, rel = sparse_control_law(y, par, offsets, tgt, law, lp, nbr, cnt, R, sigma, floor,
                                  int(par[MODE]), acc_mem, guess, par[SOLVE_TOL],
                                  MAX_CG_ITERATIONS, int(par[ROUNDS]), u, acc, rooted, wgt, tw,
                                  wsum, swork, agg, band_view(coarse, sstat[4], sstat[3]),
                                  sstat[3], False, cs, sn, om)
    sstat[0] += its
    if (int(par[MODE]) == MODE_ROUNDS or int(par[MODE]) == MODE_CHEBYSHEV) and rel > par[ROUNDS_TOL]:
        sstat[6] += 1  # short of rounds: rel is the residual after the rounds (ST_SHORT)
    if exact:
        warm_store(t, guess, hist, th)
    if rebuilt and exact:
        # refresh the two-level preconditioner (Jacobi + cell aggregates of side R) with the
        # new lists, for the solves until the next rebuild
        m, bw = build_two_level(y, rooted, nbr, cnt, wgt, wsum, R, agg, coarse)
        if m < 0:  # the band does not fit: Jacobi alone until the next rebuild
            m, bw = 0, 0
            sstat[5] += 1
        sstat[4] = m
        sstat[3] = bw


@overload(control, jit_options={"cache": True, "error_model": "numpy", "_nrt": False}, inline="always")
def _control(t, y, model, work, law):
    if len(work) == DENSE_WORK:
        if len(model.types[5].types) == 0:  # no real condition in the batch: the ideal law
            return lambda t, y, model, work, law: control_law(t, y, model, work, law)
        # real conditions: the dense path's law (engine.conditions)
        return lambda t, y, model, work, law: cond_control(t, y, model, work, law)
    if len(model.types[5].types) == 0:
        return lambda t, y, model, work, law: _sparse_control(t, y, model, work, law)

    def conditioned(t, y, model, work, law):  # the large-swarm path's (engine.swarm_conditions)
        if model[0][COND] > 0.0:
            sparse_cond_control(t, y, model, work, law)
        else:  # wind alone: the ideal law
            _sparse_control(t, y, model, work, law)
    return conditioned


def step_start(t, y, model, work, law):
    """At a step start: strike the faults due, broadcast and read the messages due, on
    either path; True if the right-hand side changed (compiled: see overload)."""
    raise NotImplementedError  # pragma: no cover


@overload(step_start, jit_options={"cache": True}, inline="always")
def _step_start(t, y, model, work, law):
    if len(model.types[5].types) == 0:  # no real condition in the batch
        return lambda t, y, model, work, law: False
    if len(work) == DENSE_WORK:
        return lambda t, y, model, work, law: dense_step_start(t, y, model, work, law)
    return lambda t, y, model, work, law: sparse_step_start(t, y, model, work, law)


def lambda_space(n, kind):
    """Work space of the in-loop ``lambda_2`` (empty on the sparse path)."""
    raise NotImplementedError  # pragma: no cover


@overload(lambda_space, jit_options={"cache": True})
def _lambda_space(n, kind):
    if kind.ndim == 1:
        return lambda n, kind: lambda2_space(n)
    return lambda n, kind: np.zeros((0, 0))


def overflowed(work):
    """True once a neighbour list has overflowed its capacity (the large-swarm path; always
    False on the dense path). The rest of the run would use truncated, one-sided lists, whose
    consensus system is no longer symmetric and can diverge: the loops stop the run there, and
    :mod:`encircle.run.simulation` reruns the batch with room for the crowd (compiled: see
    overload)."""
    raise NotImplementedError  # pragma: no cover


@overload(overflowed, jit_options={"cache": True}, inline="always")
def _overflowed(work):
    if len(work) == DENSE_WORK:
        return lambda work: False
    return lambda work: work[17][2] > 0


def finish(work, stats):
    """Copy the sparse path's counters into the run's statistics (compiled: see overload)."""
    raise NotImplementedError  # pragma: no cover


@overload(finish, jit_options={"cache": True})
def _finish(work, stats):
    if len(work) == DENSE_WORK:
        def dense(work, stats):  # the rounds modes' count (rhs.count_short)
            stats[ST_SHORT] += work[10][0, work[10].shape[1] - 1]
        return dense

    def sparse(work, stats):
        sstat = work[17]
        stats[ST_CG] += sstat[0]
        stats[ST_REBUILDS] += sstat[1]
        stats[ST_OVERFLOW] = sstat[2]
        stats[ST_COARSE] += sstat[5]
        stats[ST_SHORT] += sstat[6]
    return sparse


def bound_arrival(P, h, y, ynew, K, par, w, dw, wq, work):
    """After an accepted adaptive step: where the step ends at a speed-bound arrival
    (:mod:`.speed_bound`): :func:`~.speed_bound.first_crossing` on the dense path,
    :func:`~.speed_bound.inside_crossings` on the large-swarm path, whose arrivals need no
    step end (compiled: see overload)."""
    raise NotImplementedError  # pragma: no cover


@overload(bound_arrival, jit_options={"cache": True, "error_model": "numpy", "_nrt": False},
          inline="always")
def _bound_arrival(P, h, y, ynew, K, par, w, dw, wq, work):
    if len(work) == DENSE_WORK:
        return lambda P, h, y, ynew, K, par, w, dw, wq, work: first_crossing(
            P, h, y, ynew, K, par, w, dw, wq)
    return lambda P, h, y, ynew, K, par, w, dw, wq, work: inside_crossings(
        P, h, y, ynew, K, par, w, dw, wq)


def _seen_speeds(y, par, dy, work):
    raise NotImplementedError  # pragma: no cover


@overload(_seen_speeds, jit_options={"cache": True, "error_model": "numpy", "_nrt": False},
          inline="always")
def _seen_speeds_impl(y, par, dy, work):
    if len(work) == DENSE_WORK:  # the dense path cuts the step at each arrival instead
        return lambda y, par, dy, work: None
    return lambda y, par, dy, work: clip_free(y, par, dy)


def _state_speeds(y, par, dy, work):
    raise NotImplementedError  # pragma: no cover


@overload(_state_speeds, jit_options={"cache": True, "error_model": "numpy", "_nrt": False},
          inline="always")
def _state_speeds_impl(y, par, dy, work):
    if len(work) == DENSE_WORK:
        return lambda y, par, dy, work: None
    return lambda y, par, dy, work: unclip_free(y, par, dy)


def _estimate_rates(y, par, dy, work):
    raise NotImplementedError  # pragma: no cover


@overload(_estimate_rates, jit_options={"cache": True, "error_model": "numpy", "_nrt": False},
          inline="always")
def _estimate_rates_impl(y, par, dy, work):
    if len(work) == DENSE_WORK:
        return lambda y, par, dy, work: None
    return lambda y, par, dy, work: free_estimate_rates(y, par, dy)


@njit(cache=True, error_model="numpy", _nrt=False)
def closed_loop(t, y, model, work, law, dy):
    """Right-hand side at ``(t, y)`` into ``dy``; leaves the applied inputs in ``work``'s
    ``u`` and, under continuous control, the connectivity flags in ``rooted``."""
    closed_loop_inline(t, y, model, work, law, dy)


@njit(cache=True, error_model="numpy", _nrt=False, inline="always")
def closed_loop_inline(t, y, model, work, law, dy):
    """:func:`closed_loop`, inlined where it is called: the adaptive integrator's stages
    (the output, once per sample, calls :func:`closed_loop`: one copy fewer to compile). A
    call between kernels passes every field of every array of ``model`` and
    ``work`` as an argument of its own (about 150); inlined here, the stages of the ten paper
    runs take about 2-4 % less time. The law itself stays a call: inlining it too (numba's
    typed-IR inliner) took 4-7 % off W1 but the set-up's compile from 34 s to 90 s."""
    par, noise = model[0], model[4]
    u, u_hold, c = work[0], work[3], work[7]
    _seen_speeds(y, par, dy, work)  # large swarms: free speeds clipped (.speed_bound)
    kinematics(y, c)
    if par[TS] > 0.0:
        held_input(y, par, u_hold, u)
    else:
        control(t, y, model, work, law)
    _state_speeds(y, par, dy, work)
    derivatives(t, y, u, par, noise, c, dy)
    _estimate_rates(y, par, dy, work)  # the observer in the loop reads the seen estimate
    cond_wind(t, par, model, dy)


@njit(cache=True, error_model="numpy", _nrt=True)
def evaluate(t, y, model, work, law, dy):
    """:func:`closed_loop` callable from Python (the sparse path's work holds a typed list,
    whose crossing from Python needs reference counting)."""
    closed_loop(t, y, model, work, law, dy)


@njit(cache=True, error_model="numpy")
def new_work(n, kind):
    """:func:`make_work` callable from Python."""
    return make_work(n, kind)
