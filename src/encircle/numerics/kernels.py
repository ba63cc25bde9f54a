"""Small compiled building blocks shared by every kernel: the signed power, the cubic
Hermite basis, the classical RK4 combination, the two explicit 5(4) pairs of the adaptive
method (Tsitouras's and Dormand-Prince's) with their dense-output formula, the eigenvalues
of a small symmetric matrix and its least one from a nearby eigenvector. Each exists once,
here."""

import numpy as np
from numba import njit

__all__ = ["sig", "copy_into", "table_interval", "hermite_basis", "rk4_combine", "DP_C", "DP_A", "DP_B", "DP_E", "DP_P",
           "TS_C", "TS_A", "TS_B", "TS_E", "TS_P", "PAIRS", "dense_weights", "JACOBI_MAX", "jacobi_eigenvalues", "LEAST_TOL", "least_eigenvalue"]


@njit(cache=True, error_model="numpy", inline="always")
def sig(x, a):
    """Signed power ``sig(x)^a = sign(x) |x|^a`` (``eqn:controllerCJ``): a plain power of a
    negative ``x`` is NaN. Exactly ``x`` when ``a == 1`` and 0 at ``x == 0``."""
    if a == 1.0:
        return x
    if x > 0.0:
        return x ** a
    if x < 0.0:
        return -((-x) ** a)
    return 0.0 * x


@njit(cache=True, error_model="numpy", inline="always")
def copy_into(dst, src):
    """``dst[...] = src`` for 2-D arrays of one shape, element by element (slice assignment
    may allocate, which the kernels compiled without reference counting cannot)."""
    for i in range(src.shape[0]):
        for q in range(src.shape[1]):
            dst[i, q] = src[i, q]


@njit(cache=True, error_model="numpy", inline="always")
def table_interval(t, h, K):
    """The interval of a table of ``K >= 2`` rows ``h`` apart that holds ``t`` (clamped to
    the first and the last): its index ``k`` and the fraction ``th`` of it (outside
    ``[0, 1]`` beyond the table's ends)."""
    s = t / h
    k = int(np.floor(s))
    if k < 0:
        k = 0
    elif k > K - 2:
        k = K - 2
    return k, s - k


@njit(cache=True, error_model="numpy", inline="always")
def hermite_basis(th):
    """Cubic Hermite basis ``(h00, h10, h01, h11)`` at ``th`` in [0, 1]."""
    th2 = th * th
    th3 = th2 * th
    return 2.0 * th3 - 3.0 * th2 + 1.0, th3 - 2.0 * th2 + th, -2.0 * th3 + 3.0 * th2, th3 - th2


@njit(cache=True, error_model="numpy")
def rk4_combine(y, h, k1, k2, k3, k4, ncols, out):
    """``out[:, :ncols] = y + h/6 (k1 + 2 k2 + 2 k3 + k4)`` (classical RK4's update)."""
    for i in range(y.shape[0]):
        for q in range(ncols):
            out[i, q] = y[i, q] + h / 6.0 * (k1[i, q] + 2.0 * k2[i, q] + 2.0 * k3[i, q] + k4[i, q])


# Dormand-Prince 5(4) tableau (Dormand & Prince 1980; the same as scipy's RK45)
DP_C = np.array([0.0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1.0])
DP_A = np.array([
    [0.0, 0.0, 0.0, 0.0, 0.0],
    [1 / 5, 0.0, 0.0, 0.0, 0.0],
    [3 / 40, 9 / 40, 0.0, 0.0, 0.0],
    [44 / 45, -56 / 15, 32 / 9, 0.0, 0.0],
    [19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729, 0.0],
    [9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656]])
DP_B = np.array([35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84, 0.0])
DP_E = np.array([-71 / 57600, 0.0, 71 / 16695, -71 / 1920, 17253 / 339200, -22 / 525, 1 / 40])
# dense output (Shampine 1986): y(t + th h) = y + h sum_k K_k sum_q P[k, q] th^(q+1)
DP_P = np.array([
    [1.0, -8048581381 / 2820520608, 8663915743 / 2820520608, -12715105075 / 11282082432],
    [0.0, 0.0, 0.0, 0.0],
    [0.0, 131558114200 / 32700410799, -68118460800 / 10900136933, 87487479700 / 32700410799],
    [0.0, -1754552775 / 470086768, 14199869525 / 1410260304, -10690763975 / 1880347072],
    [0.0, 127303824393 / 49829197408, -318862633887 / 49829197408, 701980252875 / 199316789632],
    [0.0, -282668133 / 205662961, 2019193451 / 616988883, -1453857185 / 822651844],
    [0.0, 40617522 / 29380423, -110615467 / 29380423, 69997945 / 29380423]])


# Tsitouras 5(4) (Ch. Tsitouras, "Runge-Kutta pairs of order 5(4) satisfying only the first
# column simplifying assumption", Comput. Math. Appl. 62, 2011), in the layout of the
# Dormand-Prince arrays above: TS_C the nodes of stages 1-6 (stage 7 at t + h), TS_A their
# coefficients, TS_B the 5th-order weights (first same as last: stage 7 is f(t + h, y_new)),
# TS_E the error estimate's weights (5th minus 4th order), TS_P the free 4th-order
# continuous extension, in the expanded form of OrdinaryDiffEq.jl's Tsit5. Its error
# constants are smaller than Dormand-Prince's: at the same tolerance it takes longer steps
# (tests/test_pairs.py checks every order condition of both pairs and their dense output).
TS_C = np.array([0.0, 0.161, 0.327, 0.9, 0.9800255409045097, 1.0])
TS_A = np.array([
    [0.0, 0.0, 0.0, 0.0, 0.0],
    [0.161, 0.0, 0.0, 0.0, 0.0],
    [-0.008480655492356989, 0.335480655492357, 0.0, 0.0, 0.0],
    [2.8971530571054935, -6.359448489975075, 4.3622954328695815, 0.0, 0.0],
    [5.325864828439257, -11.748883564062828, 7.4955393428898365, -0.09249506636175525, 0.0],
    [5.86145544294642, -12.92096931784711, 8.159367898576159, -0.071584973281401,
     -0.028269050394068383]])
TS_B = np.array([0.09646076681806523, 0.01, 0.4798896504144996, 1.379008574103742,
                 -3.290069515436081, 2.324710524099774, 0.0])
TS_E = np.array([-0.00178001105222577714, -0.0008164344596567469, 0.007880878010261995,
                 -0.1447110071732629, 0.5823571654525552, -0.45808210592918697,
                 0.015151515151515152])
TS_P = np.array([
    [1.0, -2.763706197274826, 2.9132554618219126, -1.0530884977290216],
    [0.0, 0.13169999999999998, -0.2234, 0.1017],
    [0.0, 3.9302962368947516, -5.941033872131505, 2.490627285651253],
    [0.0, -12.411077166933676, 30.33818863028232, -16.548102889244902],
    [0.0, 37.50931341651104, -88.1789048947664, 47.37952196281928],
    [0.0, -27.896526289197286, 65.09189467479366, -34.87065786149661],
    [0.0, 1.5, -4.0, 2.5]])

#: the adaptive method's pairs (``integrator.pair``): ``(A, B, C, E, P)``, the compiled
#: loop's runtime tableau (one machine code for both)
PAIRS = {"tsit5": (TS_A, TS_B, TS_C, TS_E, TS_P), "dopri5": (DP_A, DP_B, DP_C, DP_E, DP_P)}


@njit(cache=True, error_model="numpy")
def dense_weights(P, th, w, dw):
    """Weights of a pair's dense output (``P (7, 4)``, :data:`PAIRS`) at ``th`` in [0, 1]:
    ``y(t + th h) = y + h sum_r w[r] K_r`` and ``y'(t + th h) = sum_r dw[r] K_r``."""
    for r in range(7):
        w[r] = th * (P[r, 0] + th * (P[r, 1] + th * (P[r, 2] + th * P[r, 3])))
        dw[r] = P[r, 0] + th * (2.0 * P[r, 1] + th * (3.0 * P[r, 2] + th * 4.0 * P[r, 3]))


#: most agents (UAVs and the target) whose ``lambda_2`` is found here, by
#: :func:`least_eigenvalue` along a run and :func:`jacobi_eigenvalues` (beyond, LAPACK is
#: faster than Jacobi from the start: 5.2 against 4.9 us at 8 agents, 1.2 against 2.5 us at 5)
JACOBI_MAX = 7


@njit(cache=True, error_model="numpy", _nrt=False)
def jacobi_eigenvalues(A, m, V):
    """Eigenvalues of the symmetric ``A[:m, :m]`` on its diagonal, in place (that block is
    destroyed), by cyclic Jacobi rotations (Golub & Van Loan, "Matrix Computations", sec.
    8.5; the rotation as in Numerical Recipes' ``jacobi``): sweeps until the off-diagonal
    part is below ``1e-15`` of the block's Frobenius norm, at most 60. If ``V`` has rows
    (``V (m, m)`` or more), the rotations are applied to its columns too: ``V J``, the
    eigenvectors if ``V`` was the identity. Allocates nothing: for the per-sample
    ``lambda_2`` of a few agents, where LAPACK's set-up and numba's allocations cost more
    than the work itself."""
    track = V.shape[0] > 0
    frob = 0.0
    for p in range(m):
        for q in range(m):
            frob += A[p, q] * A[p, q]
    tol = 1e-30 * frob
    for sweep in range(60):
        off = 0.0
        for p in range(m - 1):
            for q in range(p + 1, m):
                off += A[p, q] * A[p, q]
        if off <= tol:
            break
        for p in range(m - 1):
            for q in range(p + 1, m):
                apq = A[p, q]
                if apq == 0.0:
                    continue
                theta = (A[q, q] - A[p, p]) / (2.0 * apq)
                if abs(theta) > 1e150:
                    t = 0.5 / theta
                else:
                    t = 1.0 / (abs(theta) + np.sqrt(theta * theta + 1.0))
                    if theta < 0.0:
                        t = -t
                c = 1.0 / np.sqrt(t * t + 1.0)
                s = t * c
                A[p, p] -= t * apq
                A[q, q] += t * apq
                A[p, q] = 0.0
                A[q, p] = 0.0
                for r in range(m):
                    if r != p and r != q:
                        arp, arq = A[r, p], A[r, q]
                        A[r, p] = c * arp - s * arq
                        A[p, r] = A[r, p]
                        A[r, q] = s * arp + c * arq
                        A[q, r] = A[r, q]
                if track:
                    for r in range(m):
                        vrp, vrq = V[r, p], V[r, q]
                        V[r, p] = c * vrp - s * vrq
                        V[r, q] = s * vrp + c * vrq


#: margin of the definiteness test that certifies :func:`least_eigenvalue`'s warm result,
#: relative to the trace
LEAST_TOL = 1e-14


@njit(cache=True, error_model="numpy", inline="always")
def _definite_above(A, m, s, S):
    """Whether ``A[:m, :m] - s I`` is positive definite: its ``L D L^T`` factors (into
    ``S[:m, :m]``) have positive pivots only (Sylvester's law of inertia: no eigenvalue of
    ``A`` at or below ``s``)."""
    for i in range(m):
        for j in range(i + 1):
            v = A[i, j] - (s if i == j else 0.0)
            for k in range(j):
                v -= S[i, k] * S[j, k] * S[k, k]
            if i == j:
                if not v > 0.0:
                    return False
                S[i, i] = v
            else:
                S[i, j] = v / S[j, j]
    return True


@njit(cache=True, error_model="numpy", inline="always")
def _shifted_solve(A, m, mu, S, X, Z):
    """``(A - mu I) z = x`` for ``x = S[X, :m]`` into ``z = S[Z, :m]``, by elimination with
    partial pivoting in ``S[:m, :m]``; False if a pivot is exactly 0 (``mu`` is then an
    eigenvalue)."""
    for i in range(m):
        for j in range(m):
            S[i, j] = A[i, j] - (mu if i == j else 0.0)
        S[Z, i] = S[X, i]
    for k in range(m):
        p = k
        for i in range(k + 1, m):
            if abs(S[i, k]) > abs(S[p, k]):
                p = i
        if S[p, k] == 0.0:
            return False
        if p != k:
            for j in range(m):
                S[k, j], S[p, j] = S[p, j], S[k, j]
            S[Z, k], S[Z, p] = S[Z, p], S[Z, k]
        for i in range(k + 1, m):
            f = S[i, k] / S[k, k]
            if f != 0.0:
                for j in range(k + 1, m):
                    S[i, j] -= f * S[k, j]
                S[Z, i] -= f * S[Z, k]
    for k in range(m - 1, -1, -1):
        acc = S[Z, k]
        for j in range(k + 1, m):
            acc -= S[k, j] * S[Z, j]
        S[Z, k] = acc / S[k, k]
    return True


@njit(cache=True, error_model="numpy", _nrt=False)
def least_eigenvalue(A, m, S):
    """The least eigenvalue of the symmetric positive semi-definite ``A[:m, :m]``, warm-started
    from the eigenvector of the last call. ``S (m + 4, >= m)`` is work space carried from call
    to call (all zero at first): ``S[m]`` the eigenvector, ``S[m + 3, 0]`` whether it is set.

    Warm: Rayleigh-quotient iteration from that vector (at most four steps, each a shifted
    solve) until the residual ``|A x - mu x|`` is below ``1e-15`` of the trace; there is an
    eigenvalue within the residual of ``mu``. The result is certified the least by a
    definiteness test: ``A - (mu - d) I`` positive definite, ``d`` = :data:`LEAST_TOL` of the
    trace, so no eigenvalue lies below ``mu - d``. Along a run, where the graph changes little
    between samples, the vector of the last sample is nearly exact and this costs a few
    matrix-vector products. Otherwise (the first call, no convergence, or an iteration drawn
    to another eigenvalue): :func:`jacobi_eigenvalues` from the start (``A`` is then
    destroyed), whose eigenvector is kept for the next call."""
    X, Z, Y, F = m, m + 1, m + 2, m + 3
    scale = 0.0
    for i in range(m):
        scale += abs(A[i, i])
    if S[F, 0] > 0.0:
        for it in range(4):
            mu = 0.0
            for i in range(m):
                acc = 0.0
                for j in range(m):
                    acc += A[i, j] * S[X, j]
                S[Y, i] = acc
                mu += S[X, i] * acc
            rho2 = 0.0
            for i in range(m):
                d = S[Y, i] - mu * S[X, i]
                rho2 += d * d
            lim = 1e-15 * scale
            if rho2 <= lim * lim or not _shifted_solve(A, m, mu, S, X, Z):
                if _definite_above(A, m, mu - LEAST_TOL * scale, S):
                    return mu
                break
            nz = 0.0
            for i in range(m):
                nz += S[Z, i] * S[Z, i]
            nz = np.sqrt(nz)
            if not (nz > 0.0 and nz < np.inf):
                break
            for i in range(m):
                S[X, i] = S[Z, i] / nz
    for i in range(m):
        for j in range(m):
            S[i, j] = 1.0 if i == j else 0.0
    jacobi_eigenvalues(A, m, S)
    k = 0
    for i in range(1, m):
        if A[i, i] < A[k, k]:
            k = i
    for i in range(m):
        S[X, i] = S[i, k]
    S[F, 0] = 1.0
    return A[k, k]
