"""The figures of merit of a batch of clean runs in one compiled pass (for
:mod:`encircle.run.batch_metrics`).

Each metric is computed with the arithmetic of the numpy expression of
:func:`encircle.measure.metrics.metrics` it stands for, operation by operation, so the values are the
same bit for bit (``tests/test_batch_metrics.py`` compares with ``==``):

- a sum over a contiguous series (over time) is numpy's ``add.reduce``, its pairwise sum
  (:func:`_pairwise`, numpy's ``pairwise_sum``: eight accumulators per block of at most 128,
  halves beyond);
- a sum over a few UAVs (fewer than 8: the kernel serves no more, see ``MAX_N``) and over a
  strided axis (the time on a bound per UAV) is sequential, as numpy's reductions there
  (with one UAV that axis is contiguous, and pairwise);
- ``np.linalg.norm`` of a pair is ``sqrt(x*x + y*y)``, ``np.trapezoid`` is
  ``sum((t[k+1] - t[k]) * (y[k+1] + y[k]) / 2)``;
- cosines and sines of the headings come from numpy (its vector ``cos`` and libm's may differ
  in the last bit).

One pass over a run's samples replaces some sixty whole-array numpy operations and their
temporaries: about a tenth of the time on the Monte Carlo sweep's runs.
"""

import numpy as np
from numba import njit

__all__ = ["COLUMNS", "MAX_N", "clean_metrics"]

#: the most UAVs the kernel serves (from 8 on, numpy sums over UAVs pairwise too)
MAX_N = 7

#: the metrics this kernel computes, in the order of its output's columns
COLUMNS = ("convergence_time", "final_error", "peak_dv", "peak_dphi", "effort", "effort_dv",
           "effort_dphi", "smoothness", "lambda2_min", "lambda2_final", "lambda2_tv",
           "lambda2_max_rate", "time_on_bound", "max_time_on_bound", "min_separation",
           "min_separation_time", "time_below_safety", "close_approaches", "speed_est_time",
           "speed_est_rms", "speed_est_max")

_BLOCK = 128  # numpy's PW_BLOCKSIZE


@njit(cache=True, error_model="numpy", inline="always")
def _block(a, lo, n):
    """numpy's ``pairwise_sum`` of ``a[lo:lo+n]`` for ``n <= 128``."""
    if n < 8:
        res = 0.0
        for i in range(n):
            res += a[lo + i]
        return res
    r0, r1, r2, r3 = a[lo], a[lo + 1], a[lo + 2], a[lo + 3]
    r4, r5, r6, r7 = a[lo + 4], a[lo + 5], a[lo + 6], a[lo + 7]
    i = 8
    while i < n - (n % 8):
        r0 += a[lo + i]
        r1 += a[lo + i + 1]
        r2 += a[lo + i + 2]
        r3 += a[lo + i + 3]
        r4 += a[lo + i + 4]
        r5 += a[lo + i + 5]
        r6 += a[lo + i + 6]
        r7 += a[lo + i + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[lo + i]
        i += 1
    return res


@njit(cache=True, error_model="numpy")
def _pairwise(a, lo, n):
    """numpy's ``pairwise_sum`` of ``a[lo:lo+n]``: blocks of at most 128 (:func:`_block`),
    beyond the sum of the two halves (the first a multiple of 8 long), here walked with an
    explicit stack (numba's cache does not keep recursive functions)."""
    if n <= _BLOCK:
        return _block(a, lo, n)
    s_lo = np.empty(64, dtype=np.int64)
    s_n = np.empty(64, dtype=np.int64)
    s_stage = np.empty(64, dtype=np.int64)
    vals = np.empty(64)
    top, nv = 0, 0
    s_lo[0], s_n[0], s_stage[0] = lo, n, 0
    while top >= 0:
        m = s_n[top]
        if m <= _BLOCK:
            vals[nv] = _block(a, s_lo[top], m)
            nv += 1
            top -= 1
            continue
        m2 = m // 2
        m2 -= m2 % 8
        if s_stage[top] == 0:  # the first half
            s_stage[top] = 1
            s_lo[top + 1], s_n[top + 1], s_stage[top + 1] = s_lo[top], m2, 0
            top += 1
        elif s_stage[top] == 1:  # the second half
            s_stage[top] = 2
            s_lo[top + 1], s_n[top + 1], s_stage[top + 1] = s_lo[top] + m2, m - m2, 0
            top += 1
        else:  # both halves summed: combine them
            vals[nv - 2] = vals[nv - 2] + vals[nv - 1]
            nv -= 1
            top -= 1
    return vals[0]


@njit(cache=True, error_model="numpy")
def _converged_at(t, e, threshold, T):
    """:func:`encircle.measure.metrics.convergence_time` of the series ``e[:T]`` (already the
    largest over UAVs)."""
    last = -1
    for k in range(T):
        if not e[k] < threshold:
            last = k
    if last < 0:
        return t[0]
    if last + 1 < T:
        return t[last + 1]
    return np.nan


@njit(cache=True, error_model="numpy")
def clean_metrics(t, Y, U, lam, err, c, s, vmin, vmax, threshold, radius, has_obs, out):
    """Every :data:`COLUMNS` metric of each run into ``out (R, len(COLUMNS))``.

    ``t (T,)``; ``Y (R, T, n, S)`` states; ``U (R, T, n, 2)`` inputs; ``lam (R, T)``;
    ``err (R, T, n)`` formation errors; ``c, s (R, T, n)`` cosines and sines of the
    headings; per run ``vmin, vmax, radius (R,)`` and ``has_obs (R,)`` (an observer's
    estimate in ``Y[..., 5]``)."""
    R, T, n = Y.shape[0], Y.shape[1], Y.shape[2]
    P = n * (n - 1) // 2
    dt = np.empty(max(T - 1, 1))
    for k in range(T - 1):
        dt[k] = t[k + 1] - t[k]
    emax = np.empty(T)
    row = np.empty(T)            # a per-sample series (sum over UAVs)
    tr = np.empty(max(T - 1, 1))  # trapezoid terms
    rdv = np.empty(T)
    rdp = np.empty(T)
    ax = np.empty((T, n))
    ay = np.empty((T, n))
    sm = np.empty(T * n)
    on_t = np.empty(n)
    closest = np.empty(T)
    bt = np.empty(max(T - 1, 1))
    was = np.zeros(P, dtype=np.bool_)
    for r in range(R):
        # formation error: convergence and final value
        for k in range(T):
            m = err[r, k, 0]
            for i in range(1, n):
                m = max(m, err[r, k, i])
            emax[k] = m
        out[r, 0] = _converged_at(t, emax, threshold, T)
        out[r, 1] = emax[T - 1]
        # inputs, applied accelerations p'' = M u (Result.accelerations)
        pdv, pdp = 0.0, 0.0
        for k in range(T):
            sv = 0.0
            sp = 0.0
            sa = 0.0
            for i in range(n):
                dv, dp = U[r, k, i, 0], U[r, k, i, 1]
                pdv = max(pdv, abs(dv))
                pdp = max(pdp, abs(dp))
                v, ci, si = Y[r, k, i, 2], c[r, k, i], s[r, k, i]
                a0 = ci * dv - v * si * dp
                a1 = si * dv + v * ci * dp
                ax[k, i] = a0
                ay[k, i] = a1
                if i == 0:
                    sv, sp, sa = abs(dv), abs(dp), np.sqrt(a0 * a0 + a1 * a1)
                else:
                    sv += abs(dv)
                    sp += abs(dp)
                    sa += np.sqrt(a0 * a0 + a1 * a1)
            row[k] = sa
            rdv[k] = sv
            rdp[k] = sp
        out[r, 2] = pdv
        out[r, 3] = pdp
        for q, series in enumerate((row, rdv, rdp)):
            for k in range(T - 1):
                tr[k] = dt[k] * (series[k + 1] + series[k]) / 2.0
            out[r, 4 + q] = _pairwise(tr, 0, T - 1)
        for k in range(T - 1):
            for i in range(n):
                d0 = ax[k + 1, i] - ax[k, i]
                d1 = ay[k + 1, i] - ay[k, i]
                sm[k * n + i] = np.sqrt(d0 * d0 + d1 * d1)
        out[r, 7] = _pairwise(sm, 0, (T - 1) * n)
        # lambda_2
        lo, rate = lam[r, 0], 0.0
        for k in range(T):
            lo = min(lo, lam[r, k])
        for k in range(T - 1):
            d = abs(lam[r, k + 1] - lam[r, k])
            tr[k] = d
            rate = max(rate, d / dt[k])
        out[r, 8] = lo
        out[r, 9] = lam[r, T - 1]
        out[r, 10] = _pairwise(tr, 0, T - 1)
        out[r, 11] = rate
        # time on a speed bound (metrics: tol = 1e-6 max(1, |v_max|))
        tol = 1e-6 * max(1.0, abs(vmax[r]))
        blo, bhi = vmin[r] + tol, vmax[r] - tol
        for i in range(n):
            on_t[i] = 0.0
        for k in range(T - 1):
            for i in range(n):
                v0, v1 = Y[r, k, i, 2], Y[r, k + 1, i, 2]
                both = (v0 <= blo or v0 >= bhi) and (v1 <= blo or v1 >= bhi)
                tr[k] = (1.0 if both else 0.0) * dt[k]
                on_t[i] += tr[k]
        if n == 1:  # a (T-1, 1) array is contiguous along time: numpy sums it pairwise
            on_t[0] = _pairwise(tr, 0, T - 1)
        out[r, 12] = _pairwise(on_t, 0, n)
        mx = on_t[0]
        for i in range(1, n):
            mx = max(mx, on_t[i])
        out[r, 13] = mx
        # safety: the closest pair at each sample, episodes below the radius
        rad = radius[r]
        episodes = 0
        for k in range(T):
            best = np.inf
            q = 0
            for i in range(n):
                for j in range(i + 1, n):
                    d = np.hypot(Y[r, k, i, 0] - Y[r, k, j, 0], Y[r, k, i, 1] - Y[r, k, j, 1])
                    best = min(best, d)
                    if rad > 0.0:
                        close = d < rad
                        if close and (k == 0 or not was[q]):
                            episodes += 1
                        was[q] = close
                    q += 1
            closest[k] = best
        if n < 2:
            out[r, 14], out[r, 15] = np.nan, np.nan  # undefined (encircle.measure.separation)
        else:
            kb = 0
            for k in range(1, T):
                if closest[k] < closest[kb]:
                    kb = k
            out[r, 14], out[r, 15] = closest[kb], t[kb]
        below = 0.0
        if rad > 0.0 and n >= 2 and T >= 2:
            for k in range(T - 1):
                b0 = 1.0 if closest[k] < rad else 0.0
                b1 = 1.0 if closest[k + 1] < rad else 0.0
                bt[k] = 0.5 * (b1 + b0) * dt[k]
            below = _pairwise(bt, 0, T - 1)
        out[r, 16] = below
        out[r, 17] = float(episodes) if rad > 0.0 else 0.0
        # speed observer: convergence to 1e-3 m/s, rms and max over the second half
        if has_obs[r]:
            for k in range(T):
                m = abs(Y[r, k, 0, 2] - Y[r, k, 0, 5])
                for i in range(1, n):
                    m = max(m, abs(Y[r, k, i, 2] - Y[r, k, i, 5]))
                emax[k] = m
            out[r, 18] = _converged_at(t, emax, 1e-3, T)
            half = 0.5 * t[T - 1]
            cnt = np.int64(0)  # not a literal 0: _pairwise would compile twice
            mxe = 0.0
            for k in range(T):
                if t[k] >= half:
                    for i in range(n):
                        e = Y[r, k, i, 2] - Y[r, k, i, 5]
                        sm[cnt] = e * e
                        mxe = max(mxe, abs(e))
                        cnt += 1
            out[r, 19] = np.sqrt(_pairwise(sm, 0, cnt) / cnt)
            out[r, 20] = mxe
        else:
            out[r, 18], out[r, 19], out[r, 20] = np.nan, np.nan, np.nan
