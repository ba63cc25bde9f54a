"""Tests of encircle.paper.analysis against independent references.

References: the closed form eqn:soln1D checked on the ODE by finite differences, a
hand-written loop over agents solving the closed loop eqn:dynmEnhanced for the
accelerations, eigenvalues for the inverse norm, and the piecewise eqn:funcResidue
written out branch by branch.
"""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from encircle.paper.analysis import (
    GAIN_READINGS_1D,
    PAPER_INVERSE_NORM_BOUND,
    alpha_for_eps,
    gains_1d,
    powers,
    proof_terms,
    proof_terms_series,
    residual_bound,
    residual_function,
    settling_time_1d,
    sig,
    sig_scalar,
    simulate_1d,
    special_solution_1d,
)
from encircle.errors import ValidationError


# ------------------------------------------------------------------ signed power, powers

def test_sig_values_and_sign():
    assert sig(-8.0, 1.0 / 3.0) == pytest.approx(-2.0)
    assert sig(8.0, 1.0 / 3.0) == pytest.approx(2.0)
    x = np.array([-2.0, -0.5, 0.0, 0.5, 2.0])
    out = sig(x, 0.2)
    assert out.shape == x.shape
    assert np.all(np.isfinite(out))
    np.testing.assert_array_equal(np.sign(out), np.sign(x))
    assert sig(0.0, 0.0) == 0.0
    np.testing.assert_array_equal(sig(x, 1.0), x)


@settings(deadline=None)
@given(st.floats(-1e3, 1e3), st.floats(0.0, 3.0))
def test_sig_scalar_matches_numpy(x, a):
    ref = math.copysign(abs(x) ** a, x) if x != 0 else 0.0
    assert sig_scalar(x, a) == pytest.approx(ref, rel=1e-12, abs=1e-300)
    assert sig(x, a) == pytest.approx(ref, rel=1e-12, abs=1e-300)


def test_sig_scalar_fast_paths():
    assert sig_scalar(-3.5, 1.0) == -3.5
    assert sig_scalar(0.0, 0.2) == 0.0


def test_powers():
    a1, a2 = powers(-0.2)
    assert a1 == pytest.approx(0.6)
    assert a2 == pytest.approx(0.75)
    assert a1 == pytest.approx(a2 / (2.0 - a2))        # Bhat-Bernstein pair
    assert powers(0.0) == (1.0, 1.0)
    for bad in (-0.5, -1.0, float("nan"), "x"):
        with pytest.raises(ValidationError, match="tau"):
            powers(bad)


# ------------------------------------------------------------------ 1-D special solution

@pytest.mark.parametrize("tau", [-0.4, -0.2, 0.2, 0.4])
def test_simulate_1d_reproduces_special_solution(tau):
    k1 = 0.3
    k2 = gains_1d(tau, k1)
    assert k2 - k1 == pytest.approx(1.0 + tau)
    # tau = -0.4 chatters after settling at ~ (dt)^1.5 in x2 (2.5e-6 at dt = 1e-3,
    # 7.9e-8 at dt = 1e-4); the others are at rounding level already at dt = 1e-3.
    dt = 1e-4 if tau == -0.4 else 1e-3
    t, x = simulate_1d(tau, k1, k2, x0=(1.0, -1.0), t_end=10.0, dt=dt)
    assert t.shape == (x.shape[0],) and x.shape[1] == 2
    x1, x2 = special_solution_1d(t, tau)
    err = np.abs(x - np.column_stack([x1, x2])).max(axis=0)
    print(f"tau={tau:+.1f} dt={dt:g}: max |x1 err| = {err[0]:.2e}, max |x2 err| = {err[1]:.2e}")
    assert err.max() < 1e-6
    if tau < 0:
        ts = settling_time_1d(tau)
        after = t > ts + 1e-9
        assert np.all(x1[after] == 0.0) and np.all(x2[after] == 0.0)
        assert np.abs(x[after]).max() < 1e-6


def test_settling_chatter_shrinks_with_dt():
    # the post-settling residual is numerical: ~dt^(r2/|tau|) = dt^1.5 in x2 at tau=-0.4
    tau, k1 = -0.4, 0.3
    k2 = gains_1d(tau, k1)
    res = []
    for dt in (1e-3, 1e-4):
        t, x = simulate_1d(tau, k1, k2, t_end=6.0, dt=dt)
        res.append(np.abs(x[t > 3.0, 1]).max())
    ratio = res[0] / res[1]
    assert 10 ** 1.2 < ratio < 10 ** 1.8, ratio


def test_paper_gains_leave_special_solution():
    # reading decision 6: k1 = -0.3, k2 = 0.3 satisfy k2 - k1 = 1 + tau, so (1-0.4t)^(5/2) is
    # an exact solution, but the origin is unstable and the simulation leaves it.
    g = GAIN_READINGS_1D["paper"]
    assert g["k2"] - g["k1"] == pytest.approx(1.0 + g["tau"])
    assert not g["stable"]
    t, x = simulate_1d(g["tau"], g["k1"], g["k2"], t_end=10.0, dt=1e-3)
    x1, x2 = special_solution_1d(t, g["tau"])
    dev = np.abs(x - np.column_stack([x1, x2])).max(axis=1)
    ts = settling_time_1d(g["tau"])
    assert dev[t <= ts].max() < 1e-5                   # it follows the closed form first
    assert dev.max() > 1e-2                            # then leaves it
    t_leave = t[np.argmax(dev > 1e-2)]
    print(f"paper gains: leaves the special solution (>1e-2) at t = {t_leave:.3f}, "
          f"|x| at t=10: {np.abs(x[-1]).max():.3f}")
    assert ts < t_leave < 10.0


def test_project_gains_are_the_stable_reading():
    g = GAIN_READINGS_1D["project"]
    assert g["stable"] and g["k1"] > 0 and g["k2"] > 0
    assert gains_1d(g["tau"], g["k1"]) == pytest.approx(g["k2"])
    t, x = simulate_1d(g["tau"], g["k1"], g["k2"], t_end=10.0, dt=1e-4)
    np.testing.assert_allclose(x[:, 0], np.maximum(1 - 0.4 * t, 0) ** 2.5, atol=1e-6)
    np.testing.assert_allclose(x[:, 1], -np.maximum(1 - 0.4 * t, 0) ** 1.5, atol=1e-6)


@pytest.mark.parametrize("tau,x10", [(-0.3, 2.0), (0.25, 0.5), (-0.1, 0.7)])
def test_special_solution_solves_the_ode(tau, x10):
    k1 = 0.7
    k2 = gains_1d(tau, k1)
    a1, a2 = powers(tau)
    t_s = settling_time_1d(tau, x10)
    assert t_s == pytest.approx(-1.0 / (tau * x10 ** tau) if tau < 0 else math.inf)
    t_hi = min(5.0, 0.8 * t_s)
    t = np.linspace(0.1, t_hi, 400)
    h = 1e-5
    x1, x2 = special_solution_1d(t, tau, x10)
    x1p, x2p = special_solution_1d(t + h, tau, x10)
    x1m, x2m = special_solution_1d(t - h, tau, x10)
    np.testing.assert_allclose((x1p - x1m) / (2 * h), x2, rtol=1e-7, atol=1e-9)
    rhs = -k1 * np.sign(x1) * np.abs(x1) ** a1 - k2 * np.sign(x2) * np.abs(x2) ** a2
    np.testing.assert_allclose((x2p - x2m) / (2 * h), rhs, rtol=1e-6, atol=1e-8)
    x10_, x20_ = special_solution_1d(0.0, tau, x10)
    assert x10_ == pytest.approx(x10)
    assert x20_ == pytest.approx(-x10 ** (1 + tau))    # eqn:specialInCond


def test_special_solution_validation():
    with pytest.raises(ValidationError, match="tau"):
        special_solution_1d([0.0, 1.0], 0.0)
    with pytest.raises(ValidationError, match="tau"):
        special_solution_1d([0.0, 1.0], -0.6)
    with pytest.raises(ValidationError, match="x10"):
        special_solution_1d([0.0], -0.2, x10=-1.0)
    with pytest.raises(ValidationError, match="t "):
        special_solution_1d([-1.0], -0.2)
    assert settling_time_1d(0.0) == math.inf
    assert settling_time_1d(0.3) == math.inf


def test_simulate_1d_t_eval_and_validation():
    tau, k1 = -0.2, 0.5
    k2 = gains_1d(tau, k1)
    t_eval = np.array([0.5, 1.0, 1.7, 3.0])
    t, x = simulate_1d(tau, k1, k2, t_eval=t_eval, dt=1e-3)
    assert x.shape == (4, 2)
    np.testing.assert_array_equal(t, t_eval)
    x1, x2 = special_solution_1d(t_eval, tau)
    np.testing.assert_allclose(x, np.column_stack([x1, x2]), atol=1e-10)
    # tau = 0 is the linear system: x1 = exp(-t) from (1, -1) when k2 - k1 = 1
    t, x = simulate_1d(0.0, 0.5, 1.5, t_end=3.0, dt=1e-3)
    np.testing.assert_allclose(x[:, 0], np.exp(-t), atol=1e-10)
    for kw, field in [({"dt": 0.0}, "dt"), ({"t_end": -1.0}, "t_end"),
                      ({"x0": (1.0, 2.0, 3.0)}, "x0"), ({"t_eval": [1.0, 0.5]}, "t_eval")]:
        with pytest.raises(ValidationError, match=field):
            simulate_1d(-0.2, 0.3, 1.1, **kw)
    with pytest.raises(ValidationError, match="k1"):
        simulate_1d(-0.2, float("nan"), 1.1)


# ------------------------------------------------------------------ Lemma 1

def _f_bar_reference(r, alpha):
    """eqn:funcResidue, branch by branch."""
    if r < 1:
        return ((1 - r) ** alpha - (1 - r ** alpha)) / (1 + r ** alpha)
    if r == 1:
        return 0.0
    return ((r - 1) ** alpha - (r ** alpha - 1)) / (1 + r ** alpha)


@pytest.mark.parametrize("alpha", [0.05, 0.2, 0.5, 0.6, 0.75, 0.9, 0.99])
def test_residual_function_below_bound(alpha):
    r = np.concatenate([np.linspace(0.0, 3.0, 30001), np.geomspace(3.0, 1e4, 2000)])
    f = residual_function(r, alpha)
    assert f.shape == r.shape
    bound = residual_bound(alpha)
    assert np.all(f >= -1e-15)
    assert np.all(f <= bound + 1e-15)
    assert residual_function(1.0, alpha) == 0.0
    # the bound comes from the numerator at r = 1/2, where (1-r)^a + r^a = 2^(1-a)
    assert 2 * 0.5 ** alpha - 1 == pytest.approx(bound)
    idx = np.linspace(0, r.size - 1, 300).astype(int)
    ref = [_f_bar_reference(ri, alpha) for ri in r[idx]]
    np.testing.assert_allclose(f[idx], ref, rtol=1e-12, atol=1e-15)


@given(st.floats(1e-3, 0.999))
def test_alpha_for_eps_round_trip(eps):
    alpha = alpha_for_eps(eps)
    assert 0 < alpha < 1
    assert residual_bound(alpha) == pytest.approx(eps, rel=1e-10)
    assert alpha == pytest.approx(1 - math.log(1 + eps) / math.log(2))


def test_lemma_validation():
    with pytest.raises(ValidationError, match="alpha"):
        residual_function([0.5], 0.0)
    with pytest.raises(ValidationError, match="alpha"):
        residual_bound(1.5)
    with pytest.raises(ValidationError, match="eps"):
        alpha_for_eps(1.0)
    with pytest.raises(ValidationError, match="r "):
        residual_function([-0.5], 0.5)


# ------------------------------------------------------------------ proof terms

def _sig(x, a):
    return np.sign(x) * np.abs(x) ** a


def _closed_loop_reference(ph_f, ph_t, v_f, v_t, acc_t, A, b, k1, k2, tau):
    """Solve eqn:dynmEnhanced for the UAV accelerations, agent by agent (target = node n)."""
    n = ph_f.shape[0]
    a1 = 2 * tau + 1
    a2 = (2 * tau + 1) / (tau + 1)
    pos = np.vstack([ph_f, ph_t])          # ph_t = p_t: the target's offset is zero
    vel = np.vstack([v_f, v_t])
    W = np.zeros((n + 1, n + 1))
    W[:n, :n] = A
    np.fill_diagonal(W, 0.0)
    W[:n, n] = b
    M = np.zeros((n, n))
    rhs = np.zeros((n, 2))
    for i in range(n):
        for j in range(n + 1):
            if j == i or W[i, j] == 0:
                continue
            M[i, i] += W[i, j]
            cons = k1 * _sig(pos[i] - pos[j], a1) + k2 * _sig(vel[i] - vel[j], a2)
            rhs[i] -= W[i, j] * cons
            if j < n:
                M[i, j] -= W[i, j]
            else:
                rhs[i] += W[i, j] * acc_t   # known target acceleration
    acc_f = np.linalg.solve(M, rhs)
    return acc_f, M


def _random_state(rng, n):
    ph_f = rng.normal(scale=20.0, size=(n, 2))
    ph_t = rng.normal(scale=20.0, size=2)
    v_f = rng.normal(scale=5.0, size=(n, 2))
    v_t = rng.normal(scale=5.0, size=2)
    acc_t = rng.normal(size=2)
    A = rng.uniform(0.05, 1.0, size=(n, n)) * (rng.uniform(size=(n, n)) < 0.7)
    A = np.triu(A, 1)
    A = A + A.T
    b = rng.uniform(0.05, 1.0, size=n)
    return ph_f, ph_t, v_f, v_t, acc_t, A, b


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2 ** 32 - 1), st.integers(1, 7), st.floats(-0.45, 0.45))
def test_proof_terms_identity_exact(seed, n, tau):
    rng = np.random.default_rng(seed)
    ph_f, ph_t, v_f, v_t, acc_t, A, b = _random_state(rng, n)
    k1, k2 = rng.uniform(0.2, 2.0, size=2)
    acc_f, M = _closed_loop_reference(ph_f, ph_t, v_f, v_t, acc_t, A, b, k1, k2, tau)
    e_dd = acc_f - acc_t
    out = proof_terms(ph_f, ph_t, v_f, v_t, A, b, k1, k2, tau)
    a1, a2 = powers(tau)
    e, ev = ph_f - ph_t, v_f - v_t
    np.testing.assert_allclose(out["e_p"], e)
    np.testing.assert_allclose(out["LB"], M, atol=1e-14)
    H = k2 * _sig(ev, a2) + k1 * _sig(e, a1)
    # eqn:errDynmPre: [(L_n+B_n) kron I2](e'' + k2 sig(e')^a2 + k1 sig(e)^a1) + k2 xi2 + k1 xi1 = 0
    lhs = M @ (e_dd + H) + k2 * out["xi2"] + k1 * out["xi1"]
    scale = 1.0 + np.abs(M @ H).max()
    assert np.abs(lhs).max() < 1e-9 * scale
    # eqn:errDynmFin / eqn:NLerrSP: r_s = e'' + k2 sig(e')^a2 + k1 sig(e)^a1
    np.testing.assert_allclose(out["r_s"], e_dd + H, atol=1e-9 * scale)
    # the closed loop itself: [(L_n+B_n) kron I2] e'' = -C
    np.testing.assert_allclose(out["consensus"], -M @ e_dd, atol=1e-9 * scale)
    assert out["F_norm"] == pytest.approx(np.linalg.norm(H))
    assert out["r_s_norm"] == pytest.approx(np.linalg.norm(out["r_s"]))
    assert out["inv_norm"] == pytest.approx(1.0 / np.linalg.eigvalsh(M).min(), rel=1e-9)
    assert out["paper_bound"] == PAPER_INVERSE_NORM_BOUND == 1.0


def test_xi_definition_per_agent():
    # xi1_i = sum_j a_ij [sig(e_i - e_j) - sig(e_i) + sig(e_j)], alpha2 in xi2 (reading decision 7)
    rng = np.random.default_rng(3)
    ph_f, ph_t, v_f, v_t, _, A, b = _random_state(rng, 5)
    tau = -0.3
    a1, a2 = powers(tau)
    out = proof_terms(ph_f, ph_t, v_f, v_t, A, b, 1.0, 1.6, tau)
    e, ev = ph_f - ph_t, v_f - v_t
    for i in range(5):
        x1 = sum(A[i, j] * (_sig(e[i] - e[j], a1) - _sig(e[i], a1) + _sig(e[j], a1))
                 for j in range(5) if j != i)
        x2 = sum(A[i, j] * (_sig(ev[i] - ev[j], a2) - _sig(ev[i], a2) + _sig(ev[j], a2))
                 for j in range(5) if j != i)
        np.testing.assert_allclose(out["xi1"][i], x1, atol=1e-12)
        np.testing.assert_allclose(out["xi2"][i], x2, atol=1e-12)


def test_xi_vanish_at_tau_zero():
    rng = np.random.default_rng(7)
    ph_f, ph_t, v_f, v_t, _, A, b = _random_state(rng, 4)
    out = proof_terms(ph_f, ph_t, v_f, v_t, A, b, 1.0, 1.6, 0.0)
    assert np.abs(out["xi1"]).max() < 1e-12
    assert np.abs(out["xi2"]).max() < 1e-12
    assert out["r_s_norm"] < 1e-10


def test_singular_graph_gives_nan():
    rng = np.random.default_rng(1)
    ph_f, ph_t, v_f, v_t, _, A, _ = _random_state(rng, 4)
    out = proof_terms(ph_f, ph_t, v_f, v_t, A, np.zeros(4), 1.0, 1.6, -0.1)
    assert out["singular"] and math.isnan(out["inv_norm"]) and math.isnan(out["r_s_norm"])
    assert np.all(np.isnan(out["r_s"]))
    assert np.isfinite(out["F_norm"])
    # two components, only one linked to the target
    A2 = np.zeros((4, 4))
    A2[0, 1] = A2[1, 0] = 0.5
    A2[2, 3] = A2[3, 2] = 0.5
    out = proof_terms(ph_f, ph_t, v_f, v_t, A2, [0.3, 0.0, 0.0, 0.0], 1.0, 1.6, -0.1)
    assert out["singular"] and math.isnan(out["inv_norm"])


def _final_square(n=4, delta=100.0, R=300.0, sigma=10.0, target=(250.0, -40.0)):
    psi = 2 * np.pi * np.arange(1, n + 1) / n
    P = delta * np.column_stack([np.cos(psi), np.sin(psi)])
    p_t = np.asarray(target)
    pos = p_t + P
    d = np.linalg.norm(pos[:, None] - pos[None], axis=-1)
    A = np.where((d <= R) & (d > 0), np.exp(-sigma * d / R), 0.0)   # eqn:adj
    r_t = np.linalg.norm(pos - p_t, axis=1)
    b = np.where(r_t <= R, np.exp(-sigma * r_t / R), 0.0)
    return pos - P, p_t, A, b


def test_inverse_norm_at_final_square_breaks_paper_bound():
    ph_f, p_t, A, b = _final_square()
    v = np.array([10.0, 0.0])
    out = proof_terms(ph_f, p_t, np.tile(v, (4, 1)), v, A, b, 1.0, 1.6, -0.1)
    lam = np.linalg.eigvalsh(out["LB"])
    print(f"final square: ||(L_n+B_n)^-1||_2 = {out['inv_norm']:.4f} "
          f"(paper bound {out['paper_bound']}); 1/exp(-10/3) = {math.exp(10 / 3):.4f}")
    assert out["inv_norm"] == pytest.approx(1.0 / lam.min(), rel=1e-12)
    # L_n has eigenvalue 0 (vector 1) and B_n = exp(-sigma delta / R) I: lambda_min = b
    assert out["inv_norm"] == pytest.approx(math.exp(10.0 / 3.0), rel=1e-12)
    assert 27.5 < out["inv_norm"] < 28.5
    assert out["inv_norm"] > out["paper_bound"]          # eqn:normMat fails
    assert out["F_norm"] == 0.0 and out["r_s_norm"] == 0.0   # at the formation


def test_series_matches_instants_and_shapes():
    rng = np.random.default_rng(11)
    T, n = 6, 4
    states = [_random_state(rng, n) for _ in range(T)]
    ph_f = np.stack([s[0] for s in states])
    ph_t = np.stack([s[1] for s in states])
    v_f = np.stack([s[2] for s in states])
    v_t = np.stack([s[3] for s in states])
    A = np.stack([s[5] for s in states])
    b = np.stack([s[6] for s in states])
    b[2] = 0.0                                  # one singular instant
    out = proof_terms_series(ph_f, ph_t, v_f, v_t, A, b, 1.0, 1.6, -0.2)
    for key in ("F_norm", "r_s_norm", "inv_norm", "residual_norm", "singular"):
        assert out[key].shape == (T,)
    for key in ("e_p", "xi1", "xi2", "r_s", "H", "consensus"):
        assert out[key].shape == (T, n, 2)
    assert out["LB"].shape == (T, n, n)
    assert out["singular"].tolist() == [False, False, True, False, False, False]
    for k in range(T):
        one = proof_terms(ph_f[k], ph_t[k], v_f[k], v_t[k], A[k], b[k], 1.0, 1.6, -0.2)
        for key in ("F_norm", "r_s_norm", "inv_norm"):
            np.testing.assert_allclose(out[key][k], one[key], rtol=1e-12, equal_nan=True)
    # constant graph broadcast over time
    out2 = proof_terms_series(ph_f, ph_t, v_f, v_t, A[0], b[0], 1.0, 1.6, -0.2)
    assert out2["inv_norm"].shape == (T,)
    np.testing.assert_allclose(out2["inv_norm"], out["inv_norm"][0])


def test_proof_terms_validation():
    rng = np.random.default_rng(0)
    ph_f, ph_t, v_f, v_t, _, A, b = _random_state(rng, 3)
    with pytest.raises(ValidationError, match="A_n"):
        proof_terms(ph_f, ph_t, v_f, v_t, -A, b, 1.0, 1.6, -0.1)
    with pytest.raises(ValidationError, match="b_n"):
        proof_terms(ph_f, ph_t, v_f, v_t, A, b[:2], 1.0, 1.6, -0.1)
    with pytest.raises(ValidationError, match="v_f"):
        proof_terms(ph_f, ph_t, v_f[:2], v_t, A, b, 1.0, 1.6, -0.1)
    with pytest.raises(ValidationError, match="tau"):
        proof_terms(ph_f, ph_t, v_f, v_t, A, b, 1.0, 1.6, -0.5)
    with pytest.raises(ValidationError, match="k2"):
        proof_terms(ph_f, ph_t, v_f, v_t, A, b, 1.0, float("inf"), -0.1)
