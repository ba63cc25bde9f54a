"""Small compiled building blocks shared by every kernel: the signed power, the cubic
Hermite basis, the classical RK4 combination and the Dormand-Prince 5(4) tableau with its
dense-output formula. Each exists once, here."""

import numpy as np
from numba import njit

__all__ = ["sig", "copy_into", "table_interval", "hermite_basis", "rk4_combine", "DP_C", "DP_A", "DP_B", "DP_E", "DP_P",
           "dense_weights"]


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


@njit(cache=True, error_model="numpy")
def dense_weights(th, w, dw):
    """Weights of the Dormand-Prince dense output at ``th`` in [0, 1]:
    ``y(t + th h) = y + h sum_r w[r] K_r`` and ``y'(t + th h) = sum_r dw[r] K_r``."""
    for r in range(7):
        w[r] = th * (DP_P[r, 0] + th * (DP_P[r, 1] + th * (DP_P[r, 2] + th * DP_P[r, 3])))
        dw[r] = DP_P[r, 0] + th * (2.0 * DP_P[r, 1] + th * (3.0 * DP_P[r, 2] + th * 4.0 * DP_P[r, 3]))
