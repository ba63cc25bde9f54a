"""Closed forms and proof terms of the paper.

* :func:`sig`, :func:`sig_scalar` - the signed power ``sig(x)^a = sign(x) |x|^a`` that every
  fractional term of the paper means (``eqn:controllerCJ``, ``eqn:ModelStSp``). A plain
  ``x**a`` of a negative number is NaN, so it is never used.
* :func:`powers` - ``alpha1 = 2 tau + 1``, ``alpha2 = (2 tau + 1) / (tau + 1)``
  (``eqn:ConIPij_new``).
* The 1-D special solution of ``eqn:SysDyn1D``: :func:`special_solution_1d` (``eqn:soln1D``),
  :func:`settling_time_1d`, :func:`gains_1d` (``eqn:consRel1D``, reading decision 6) and the
  fixed-step RK4 reference integrator :func:`simulate_1d`.
* Lemma 1: :func:`residual_function` (``eqn:funcResidue``), :func:`residual_bound`
  (``ineq:err3``) and :func:`alpha_for_eps`.
* Proof terms along a run (``eqn:errDynmPre``, ``eqn:errDynmFin``, ``eqn:NLerrSP``,
  ``eqn:normRs``, ``eqn:normMat``): :func:`proof_terms` for one instant and
  :func:`proof_terms_series` batched over time.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike
from numba import njit

from encircle.numerics.cache import stable_identity
from encircle.numerics.kernels import sig as sig_scalar  # the one compiled signed power
from encircle.errors import ValidationError, check_array, check_real
from encircle.numerics.fixed_step import rk4

__all__ = [
    "sig",
    "sig_scalar",
    "powers",
    "special_solution_1d",
    "settling_time_1d",
    "gains_1d",
    "GAIN_READINGS_1D",
    "simulate_1d",
    "residual_function",
    "residual_bound",
    "alpha_for_eps",
    "proof_terms",
    "proof_terms_series",
    "PAPER_INVERSE_NORM_BOUND",
]

#: The paper's claim ``||[(L_n+B_n) kron I2]^-1|| <= 1`` (``eqn:normMat``). It is false in
#: general (reading decision 7): the true norm is ``1 / lambda_min(L_n + B_n)``.
PAPER_INVERSE_NORM_BOUND = 1.0


# --------------------------------------------------------------------------------------
# Signed power
# --------------------------------------------------------------------------------------

def sig(x: ArrayLike, a: float) -> np.ndarray:
    """Signed power ``sig(x)^a = sign(x) |x|^a``, element-wise.

    Parameters
    ----------
    x : array_like, any shape
        Argument.
    a : float
        Power, finite and ``>= 0``.

    Returns
    -------
    numpy.ndarray, shape of ``x``
        ``sign(x) * abs(x)**a``; exactly 0 where ``x == 0`` (also for ``a == 0``).
    """
    a = check_real("a", a, ge=0.0)
    x = np.asarray(x, dtype=float)
    if a == 1.0:
        return x.copy()
    return np.sign(x) * np.abs(x) ** a


def powers(tau: float) -> tuple[float, float]:
    """Fractional powers of the controller (``eqn:ConIPij_new``).

    Parameters
    ----------
    tau : float
        Homogeneity parameter, ``tau > -0.5``.

    Returns
    -------
    alpha1, alpha2 : float
        ``alpha1 = 2 tau + 1`` and ``alpha2 = (2 tau + 1) / (tau + 1)``
        (the Bhat-Bernstein pair, ``alpha1 = alpha2 / (2 - alpha2)``).
    """
    tau = check_real("tau", tau, gt=-0.5)
    return 2.0 * tau + 1.0, (2.0 * tau + 1.0) / (tau + 1.0)


# --------------------------------------------------------------------------------------
# 1-D special solution (section "Special Solution to Nonlinear 2nd order ODE")
# --------------------------------------------------------------------------------------

#: The two gain choices for the paper's worked example (``eqn:solnExmp1D``, tau = -0.4,
#: start (1, -1)). Both satisfy ``k2 - k1 = 1 + tau`` (``eqn:consRel1D`` read with signed
#: powers, reading decision 6), so both have ``x1 = (1 - 0.4 t)^(5/2)`` as an exact solution;
#: only the project's one is stable.
GAIN_READINGS_1D = {
    "paper": {
        "tau": -0.4, "k1": -0.3, "k2": 0.3, "stable": False,
        "note": "the paper's worked example: k1 < 0 makes the origin unstable, so a "
                "simulation leaves the special solution once rounding or truncation "
                "error perturbs it",
    },
    "project": {
        "tau": -0.4, "k1": 0.3, "k2": 0.9, "stable": True,
        "note": "the project's choice (reading decision 6): positive gains, same relation "
                "k2 - k1 = 1 + tau, reproduces x1 = (1 - 0.4 t)^(5/2) and is "
                "finite-time stable",
    },
}


def _check_tau_nonzero(tau):
    tau = check_real("tau", tau, gt=-0.5)
    if tau == 0.0:
        raise ValidationError("tau", tau, "> -0.5 and != 0 (the closed form eqn:soln1D "
                                          "needs tau != 0)")
    return tau


def special_solution_1d(t: ArrayLike, tau: float, x10: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Closed-form special solution of ``eqn:SysDyn1D`` (``eqn:soln1D``).

    ``x1(t) = (x10^-tau + tau t)^(-1/tau)``, ``x2(t) = -(x10^-tau + tau t)^(-(1+tau)/tau)``.
    It solves ``eqn:SysDyn1D`` from the special start ``x2(0) = -x10^(1+tau)``
    (``eqn:specialInCond``) when ``k2 - k1 = 1 + tau`` (:func:`gains_1d`). For ``tau < 0``
    the base reaches 0 at :func:`settling_time_1d` and both states stay 0 afterwards.

    Parameters
    ----------
    t : array_like, any shape
        Times, ``>= 0``.
    tau : float
        ``tau > -0.5`` and ``tau != 0``.
    x10 : float, optional
        Initial position ``x1(0) > 0``.

    Returns
    -------
    x1, x2 : numpy.ndarray, shape of ``t``
    """
    tau = _check_tau_nonzero(tau)
    x10 = check_real("x10", x10, gt=0.0)
    t = np.asarray(t, dtype=float)
    if not np.all(np.isfinite(t)) or np.any(t < 0):
        raise ValidationError("t", t, "finite and >= 0")
    base = np.maximum(x10 ** (-tau) + tau * t, 0.0)     # clipped: 0 after settling
    with np.errstate(divide="ignore"):
        x1 = base ** (-1.0 / tau)
        x2 = -base ** (-(1.0 + tau) / tau)
    return x1, x2


def settling_time_1d(tau: float, x10: float = 1.0) -> float:
    """Time at which the special solution (``eqn:soln1D``) reaches the origin.

    The base ``x10^-tau + tau t`` vanishes at ``t = x10^-tau / (-tau)``, which is the
    paper's ``-1 / (tau x10^tau)`` written differently (the two are equal for every x10).

    Parameters
    ----------
    tau : float
        ``tau > -0.5``.
    x10 : float, optional
        ``x1(0) > 0``.

    Returns
    -------
    float
        The settling time for ``tau < 0``; ``inf`` for ``tau >= 0`` (exponential at
        ``tau = 0``, power-law ``t^(-1/tau)`` for ``tau > 0``).
    """
    tau = check_real("tau", tau, gt=-0.5)
    x10 = check_real("x10", x10, gt=0.0)
    if tau >= 0.0:
        return math.inf
    return x10 ** (-tau) / (-tau)


def gains_1d(tau: float, k1: float) -> float:
    """Derivative gain that makes ``eqn:soln1D`` an exact solution.

    ``eqn:consRel1D`` reads ``1 + tau = -k1 - k2 (-1)^(-(1+2tau)/(1+tau))``; the factor
    ``(-1)^(...)`` is ill-defined for most tau. With signed powers (``sig(-y)^a = -y^a``)
    it is ``-1`` and the relation is ``k2 - k1 = 1 + tau`` for every tau (reading
    decision 6). See :data:`GAIN_READINGS_1D` for the paper's and the project's gains.

    Parameters
    ----------
    tau : float
        ``tau > -0.5``.
    k1 : float
        Proportional gain (any finite value; stability needs ``k1 > 0``).

    Returns
    -------
    float
        ``k2 = k1 + 1 + tau``.
    """
    tau = check_real("tau", tau, gt=-0.5)
    k1 = check_real("k1", k1)
    return k1 + 1.0 + tau


@stable_identity  # an argument of the compiled RK4: cached under a stable name
@njit(cache=True)
def _rhs_1d(x, p, out):
    # eqn:SysDyn1D (Eq. 49) with signed powers; p = (k1, k2, alpha1, alpha2)
    out[0] = x[1]
    out[1] = -p[0] * sig_scalar(x[0], p[2]) - p[1] * sig_scalar(x[1], p[3])


def simulate_1d(tau: float, k1: float, k2: float, x0: tuple[float, float] = (1.0, -1.0),
                t_end: float = 10.0, dt: float = 1e-3,
                t_eval: ArrayLike | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Integrate the 1-D system ``eqn:SysDyn1D`` by fixed-step RK4 (compiled).

    ``x1' = x2``, ``x2' = -k1 sig(x1)^alpha1 - k2 sig(x2)^alpha2``. The right-hand side is
    not Lipschitz at the origin for ``tau < 0``; adaptive solvers stall there, fixed-step
    RK4 does not. After settling its states chatter at a level
    that shrinks like a power of ``dt`` (about ``(k2 dt)^(1.5)`` in ``x2`` at tau = -0.4).

    Parameters
    ----------
    tau : float
        ``tau > -0.5`` (``tau = 0`` is the linear system).
    k1, k2 : float
        Gains, any finite values (the paper's example uses ``k1 < 0``).
    x0 : array_like, shape (2,), optional
        Initial state ``(x1, x2)``.
    t_end : float, optional
        Final time ``> 0`` (ignored when ``t_eval`` is given).
    dt : float, optional
        Largest RK4 step, ``> 0``.
    t_eval : array_like, shape (T,), optional
        Output times, non-decreasing, ``>= 0``; each interval between them (and from 0
        to the first) is split into equal RK4 steps of at most ``dt``. Default: the
        uniform grid ``0, h, ..., t_end`` with ``h <= dt``.

    Returns
    -------
    t : numpy.ndarray, shape (T,)
        Output times.
    x : numpy.ndarray, shape (T, 2)
        States ``(x1, x2)`` at ``t``.
    """
    a1, a2 = powers(tau)
    k1 = check_real("k1", k1)
    k2 = check_real("k2", k2)
    x0 = check_array("x0", x0, (2,))
    dt = check_real("dt", dt, gt=0.0)
    if t_eval is None:
        t_end = check_real("t_end", t_end, gt=0.0)
        n = max(1, int(math.ceil(t_end / dt - 1e-9)))
        t = np.linspace(0.0, t_end, n + 1)
        times = t
    else:
        t = check_array("t_eval", t_eval, (None,))
        if t.size == 0 or t[0] < 0 or np.any(np.diff(t) < 0):
            raise ValidationError("t_eval", t, "a non-empty, non-decreasing array of "
                                               "times >= 0")
        times = t if t[0] == 0.0 else np.concatenate(([0.0], t))
    x = rk4(_rhs_1d, x0, np.ascontiguousarray(times), dt, np.array([k1, k2, a1, a2]))
    if times is not t:
        x = x[1:]
    return t.copy(), x


# --------------------------------------------------------------------------------------
# Lemma 1 (eqn:funcResidue, ineq:err3)
# --------------------------------------------------------------------------------------

def _check_alpha(alpha):
    return check_real("alpha", alpha, gt=0.0, le=1.0)


def residual_function(r: ArrayLike, alpha: float) -> np.ndarray:
    """The 1-D residual function ``f_bar(r)`` of ``eqn:funcResidue``.

    ``((1-r)^alpha - (1-r^alpha)) / (1+r^alpha)`` for ``r < 1``, 0 at ``r = 1``,
    ``((r-1)^alpha - (r^alpha-1)) / (1+r^alpha)`` for ``r > 1``, where
    ``r = |p_j - p_t| / |p_i - p_t|``.

    Parameters
    ----------
    r : array_like, any shape
        Distance ratios, finite and ``>= 0``.
    alpha : float
        Power, ``0 < alpha <= 1``.

    Returns
    -------
    numpy.ndarray, shape of ``r``
        ``f_bar(r)``, in ``[0, 2^(1-alpha) - 1]`` (Lemma 1).
    """
    alpha = _check_alpha(alpha)
    r = np.asarray(r, dtype=float)
    if not np.all(np.isfinite(r)) or np.any(r < 0):
        raise ValidationError("r", r, "finite and >= 0")
    ra = r ** alpha
    num = np.abs(1.0 - r) ** alpha - np.abs(1.0 - ra)    # both branches in one line
    out = num / (1.0 + ra)
    return np.where(r == 1.0, 0.0, out)


def residual_bound(alpha: float) -> float:
    """Lemma 1's bound ``f_bar(r) <= 2^(1-alpha) - 1`` (``ineq:err3``).

    Parameters
    ----------
    alpha : float
        ``0 < alpha <= 1``.

    Returns
    -------
    float
    """
    alpha = _check_alpha(alpha)
    return 2.0 ** (1.0 - alpha) - 1.0


def alpha_for_eps(eps: float) -> float:
    """Power that bounds the residual by ``eps``: ``alpha = 1 - log2(1 + eps)``.

    Inverse of :func:`residual_bound` (end of the proof of Lemma 1).

    Parameters
    ----------
    eps : float
        Residual bound, ``0 <= eps < 1`` (``eps >= 1`` would need ``alpha <= 0``).

    Returns
    -------
    float
        ``alpha`` in ``(0, 1]``.
    """
    eps = check_real("eps", eps, ge=0.0, lt=1.0)
    return 1.0 - math.log2(1.0 + eps)


# --------------------------------------------------------------------------------------
# Proof terms (eqn:dynmEnhanced ... eqn:normMat)
# --------------------------------------------------------------------------------------

def _check_weights(field, w, shape):
    w = check_array(field, w, shape)
    if np.any(w < 0):
        raise ValidationError(field, w, "non-negative weights")
    return w


def proof_terms_series(ph_f: ArrayLike, ph_t: ArrayLike, v_f: ArrayLike, v_t: ArrayLike,
                       A_n: ArrayLike, b_n: ArrayLike, k1: float, k2: float, tau: float,
                       rcond: float = 1e-12) -> dict:
    """Proof terms of Theorem 1 along a run, vectorised over time.

    The closed loop analysed by the proof is ``eqn:dynmEnhanced`` for every UAV i,
    with neighbours j among the UAVs and the target (``ph_t = p_t``)::

        sum_j a_ij (p_i'' - p_j'') = -sum_j a_ij [k1 sig(ph_i - ph_j)^a1
                                                   + k2 sig(p_i' - p_j')^a2]

    In the target-relative errors ``e_i = ph_i - p_t`` the left side is
    ``[(L_n+B_n) kron I2] e_p''``, and the residuals of ``eqn:errDynmPre`` are defined so
    that, exactly,

        ``[(L_n+B_n) kron I2] (e_p'' + k2 sig(e_p')^a2 + k1 sig(e_p)^a1) + k2 xi2 + k1 xi1 = 0``

    which gives, per UAV (the target terms cancel)::

        xi1_i = sum_{j UAV} a_ij [sig(e_i - e_j)^a1 - sig(e_i)^a1 + sig(e_j)^a1]
        xi2_i = sum_{j UAV} a_ij [sig(e'_i - e'_j)^a2 - sig(e'_i)^a2 + sig(e'_j)^a2]

    This is the paper's ``xi_1|_i`` with the weights ``a_ij`` written in, and ``xi_2``
    with ``alpha2`` where the paper prints ``alpha1`` (reading decision 7). Then
    ``r_s = -[(L_n+B_n) kron I2]^-1 (k1 xi1 + k2 xi2)`` (``eqn:errDynmFin``,
    ``eqn:NLerrSP``) and ``||[(L_n+B_n) kron I2]^-1||_2 = ||(L_n+B_n)^-1||_2``
    (``eqn:normRs``), which the paper bounds by 1 (``eqn:normMat``).

    Parameters
    ----------
    ph_f : array_like, shape (T, n, 2)
        UAV positions minus their desired offsets, ``p_i - P_i``.
    ph_t : array_like, shape (T, 2)
        Target position.
    v_f : array_like, shape (T, n, 2)
        UAV velocities.
    v_t : array_like, shape (T, 2)
        Target velocity.
    A_n : array_like, shape (T, n, n) or (n, n)
        UAV-UAV weights ``a_ij >= 0`` (the diagonal is ignored). Need not be symmetric:
        the identity above holds for directed weights too.
    b_n : array_like, shape (T, n) or (n,)
        UAV-target weights ``a_it >= 0``.
    k1, k2 : float
        Controller gains.
    tau : float
        ``tau > -0.5``; powers from :func:`powers`.
    rcond : float, optional
        ``L_n + B_n`` counts as singular (no path to the target) when its smallest
        singular value is ``<= rcond`` times its largest; ``r_s`` and ``inv_norm`` are
        then NaN.

    Returns
    -------
    dict
        ``e_p``, ``e_v`` (T, n, 2): position and velocity errors to the target;
        ``H`` (T, n, 2): ``k1 sig(e_p)^a1 + k2 sig(e_p')^a2`` (minus the z2 row of F,
        ``eqn:NLerrSP1``); ``F_norm`` (T,): its 2-norm; ``xi1``, ``xi2`` (T, n, 2);
        ``residual`` (T, n, 2) = ``k1 xi1 + k2 xi2`` and ``residual_norm`` (T,);
        ``consensus`` (T, n, 2): the right side ``C`` of the closed loop,
        ``[(L_n+B_n) kron I2] e_p'' = -C``; ``LB`` (T, n, n) = ``L_n + B_n``;
        ``r_s`` (T, n, 2), ``r_s_norm`` (T,), ``inv_norm`` (T,): true spectral norm of
        the inverse; ``singular`` (T,) bool; ``paper_bound`` float = 1.0; ``alpha1``,
        ``alpha2`` floats.
    """
    a1, a2 = powers(tau)
    k1 = check_real("k1", k1)
    k2 = check_real("k2", k2)
    rcond = check_real("rcond", rcond, ge=0.0)
    ph_f = check_array("ph_f", ph_f, (None, None, 2))
    T, n, _ = ph_f.shape
    if n < 1:
        raise ValidationError("ph_f", ph_f, "at least one UAV (shape (T, n, 2), n >= 1)")
    ph_t = check_array("ph_t", ph_t, (T, 2))
    v_f = check_array("v_f", v_f, (T, n, 2))
    v_t = check_array("v_t", v_t, (T, 2))
    A = np.asarray(A_n, dtype=float)
    A = _check_weights("A_n", A_n, (n, n) if A.ndim == 2 else (T, n, n))
    A = np.broadcast_to(A, (T, n, n)).copy()
    b = np.asarray(b_n, dtype=float)
    b = _check_weights("b_n", b_n, (n,) if b.ndim == 1 else (T, n))
    b = np.broadcast_to(b, (T, n))
    idx = np.arange(n)
    A[:, idx, idx] = 0.0                      # self-loops cancel in L = D - A anyway

    e = ph_f - ph_t[:, None, :]               # e_p (T, n, 2)
    ev = v_f - v_t[:, None, :]                # e_p'
    s1 = sig(e, a1)
    s2 = sig(ev, a2)
    d1 = sig(e[:, :, None, :] - e[:, None, :, :], a1)    # sig(e_i - e_j)^a1 (T,n,n,2)
    d2 = sig(ev[:, :, None, :] - ev[:, None, :, :], a2)

    # residuals of eqn:errDynmPre (reading decision 7: weights a_ij, alpha2 in xi2)
    xi1 = np.einsum("tij,tijk->tik", A, d1 - s1[:, :, None, :] + s1[:, None, :, :])
    xi2 = np.einsum("tij,tijk->tik", A, d2 - s2[:, :, None, :] + s2[:, None, :, :])
    H = k1 * s1 + k2 * s2
    # closed-loop consensus terms of eqn:dynmEnhanced (UAV neighbours + target)
    C = (np.einsum("tij,tijk->tik", A, k1 * d1 + k2 * d2)
         + b[:, :, None] * H)
    LB = -A
    LB[:, idx, idx] = A.sum(axis=2) + b       # L_n + B_n (eqn:LaplSep)
    resid = k1 * xi1 + k2 * xi2

    sv = np.linalg.svd(LB, compute_uv=False)  # (T, n), descending
    singular = (sv[:, -1] <= rcond * sv[:, 0]) | (sv[:, 0] == 0.0)
    with np.errstate(divide="ignore"):
        inv_norm = np.where(singular, np.nan, 1.0 / sv[:, -1])
    LB_safe = np.where(singular[:, None, None], np.eye(n), LB)
    r_s = -np.linalg.solve(LB_safe, resid)    # eqn:NLerrSP
    r_s[singular] = np.nan

    return {
        "e_p": e,
        "e_v": ev,
        "H": H,
        "F_norm": np.sqrt(np.sum(H ** 2, axis=(1, 2))),
        "xi1": xi1,
        "xi2": xi2,
        "residual": resid,
        "residual_norm": np.sqrt(np.sum(resid ** 2, axis=(1, 2))),
        "consensus": C,
        "LB": LB,
        "r_s": r_s,
        "r_s_norm": np.sqrt(np.sum(r_s ** 2, axis=(1, 2))),
        "inv_norm": inv_norm,
        "singular": singular,
        "paper_bound": PAPER_INVERSE_NORM_BOUND,
        "alpha1": a1,
        "alpha2": a2,
    }


def proof_terms(ph_f: ArrayLike, ph_t: ArrayLike, v_f: ArrayLike, v_t: ArrayLike,
                A_n: ArrayLike, b_n: ArrayLike, k1: float, k2: float, tau: float,
                rcond: float = 1e-12) -> dict:
    """Proof terms of Theorem 1 at one instant (``eqn:errDynmPre``, ``eqn:NLerrSP``).

    See :func:`proof_terms_series` for the definitions; this is its ``T = 1`` case.

    Parameters
    ----------
    ph_f : array_like, shape (n, 2)
        ``p_i - P_i``.
    ph_t : array_like, shape (2,)
        Target position.
    v_f : array_like, shape (n, 2)
        UAV velocities.
    v_t : array_like, shape (2,)
        Target velocity.
    A_n : array_like, shape (n, n)
        UAV-UAV weights ``a_ij >= 0``.
    b_n : array_like, shape (n,)
        UAV-target weights.
    k1, k2, tau, rcond : float
        As in :func:`proof_terms_series`.

    Returns
    -------
    dict
        The keys of :func:`proof_terms_series` without the time axis: arrays (n, 2),
        ``LB`` (n, n), and floats ``F_norm``, ``residual_norm``, ``r_s_norm``,
        ``inv_norm`` (NaN when singular), ``singular`` (bool), ``paper_bound`` = 1.0.
    """
    ph_f = check_array("ph_f", ph_f, (None, 2))
    n = ph_f.shape[0]
    ph_t = check_array("ph_t", ph_t, (2,))
    v_f = check_array("v_f", v_f, (n, 2))
    v_t = check_array("v_t", v_t, (2,))
    A = check_array("A_n", A_n, (n, n))
    b = check_array("b_n", b_n, (n,))
    out = proof_terms_series(ph_f[None], ph_t[None], v_f[None], v_t[None], A[None],
                             b[None], k1, k2, tau, rcond=rcond)
    res = {}
    for key, val in out.items():
        if isinstance(val, np.ndarray):
            val = val[0]
            if val.ndim == 0:
                val = val.item()
        res[key] = val
    return res
