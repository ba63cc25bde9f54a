"""The adaptive method's two 5(4) pairs (engine.kernels.PAIRS): every order condition of the
5th-order weights, the embedded 4th-order ones and the dense output, checked on the
tableaus as stored; then Tsitouras's pair (the default) against Dormand-Prince's at a tight
tolerance, and Dormand-Prince's against scipy's RK45, which uses the same tableau."""

import numpy as np
import pytest

import encircle
from encircle.numerics.kernels import PAIRS
from encircle.model.integrator import Adaptive


def _full(pair):
    """``(A (7, 7), b (7,), c (7,), e (7,), P (7, 4))`` with stage 7 at ``t + h``."""
    A6, B, C6, E, P = PAIRS[pair]
    A = np.zeros((7, 7))
    A[:6, :5] = A6
    A[6, :6] = B[:6]  # first same as last: stage 7 is f(t + h, y_new)
    return A, B, np.append(C6, 1.0), E, P


def _conditions(A, c, order):
    """``(Phi (7,), 1 / gamma)`` of every rooted tree up to ``order`` (Butcher): the weights
    ``w`` of a method satisfy the tree's condition when ``w @ Phi == 1 / gamma``."""
    one = np.ones(7)
    Ac = A @ c
    trees = {1: [(one, 1.0)], 2: [(c, 1 / 2)],
             3: [(c ** 2, 1 / 3), (Ac, 1 / 6)],
             4: [(c ** 3, 1 / 4), (c * Ac, 1 / 8), (A @ c ** 2, 1 / 12), (A @ Ac, 1 / 24)],
             5: [(c ** 4, 1 / 5), (c ** 2 * Ac, 1 / 10), (c * (A @ c ** 2), 1 / 15),
                 (c * (A @ Ac), 1 / 30), (Ac ** 2, 1 / 20), (A @ c ** 3, 1 / 20),
                 (A @ (c * Ac), 1 / 40), (A @ (A @ c ** 2), 1 / 60), (A @ (A @ Ac), 1 / 120)]}
    return [(q, order_) for order_ in range(1, order + 1) for q in trees[order_]]


@pytest.mark.parametrize("pair", sorted(PAIRS))
def test_the_stages_are_consistent_and_the_weights_of_order_5(pair):
    A, b, c, e, P = _full(pair)
    np.testing.assert_allclose(A.sum(axis=1), c, atol=1e-14)
    for (phi, want), order in _conditions(A, c, 5):  # 17 conditions
        assert b @ phi == pytest.approx(want, abs=1e-13), (pair, order)


@pytest.mark.parametrize("pair", sorted(PAIRS))
def test_the_embedded_weights_are_of_order_4_and_not_5(pair):
    A, b, c, e, P = _full(pair)
    bhat = b - e
    assert abs(e).max() > 1e-4
    for (phi, want), order in _conditions(A, c, 4):  # 8 conditions
        assert bhat @ phi == pytest.approx(want, abs=1e-13), (pair, order)
    worst = max(abs(bhat @ phi - want) for (phi, want), order in _conditions(A, c, 5)
                if order == 5)
    assert worst > 1e-5  # it is an error estimate: of order 4 only


@pytest.mark.parametrize("pair", sorted(PAIRS))
@pytest.mark.parametrize("th", [0.0, 0.1, 0.25, 0.5, 0.77, 1.0])
def test_the_dense_output_is_of_order_4_at_every_point_and_ends_on_the_step(pair, th):
    A, b, c, e, P = _full(pair)
    bt = th * (P[:, 0] + th * (P[:, 1] + th * (P[:, 2] + th * P[:, 3])))
    for (phi, want), order in _conditions(A, c, 4):
        # the continuous extension's trees: sum_i b_i(th) Phi_i = th^order / gamma
        assert bt @ phi == pytest.approx(want * th ** order, abs=1e-13), (pair, th, order)
    if th == 1.0:
        np.testing.assert_allclose(bt, b, atol=1e-13)


def test_tsitouras_default_agrees_with_dormand_prince_at_a_tight_tolerance():
    """The default pair (the fast path) against the previous default at rtol 1e-12: the
    positions within the 1e-4 m budget of the benchmarks, with fewer evaluations than
    Dormand-Prince at the same (default) tolerance. The evaluations are summed over two
    runs: after convergence the chattering sets the step, and one run's count moves by a
    few per cent with the last bits of the right-hand side (0.88x or 0.91x at tau = -0.1;
    0.79-0.81x summed with tau = -0.2). The tails integrated (``exact_tail =
    "integrated"``): that is where the pairs differ; on the exact tail the two runs take
    10,858 and 10,130 evaluations over 40 s, the transient's."""
    evals = {"tsit5": 0, "dopri5": 0}
    for tau in (-0.1, -0.2):
        s = encircle.paper_scenario("A", tau)
        tight = encircle.simulate(s, t_end=40.0, method=Adaptive(rtol=1e-12, atol=1e-12,
                                                                 pair="dopri5"))
        ts = encircle.simulate(s, t_end=40.0, method=Adaptive(exact_tail="integrated"))
        dp = encircle.simulate(s, t_end=40.0, method=Adaptive(pair="dopri5",
                                                              exact_tail="integrated"))
        assert ts.integrator["pair"] == "tsit5" and dp.integrator["pair"] == "dopri5"
        for r in (ts, dp):
            assert np.abs(r.positions - tight.positions).max() < 1e-4
            evals[r.integrator["pair"]] += r.integrator["rhs_evaluations"]
    assert evals["tsit5"] < 0.9 * evals["dopri5"]


def test_dormand_prince_agrees_with_scipy_rk45_on_the_same_tableau():
    from encircle.paper.reference import ReferenceModel

    s = encircle.paper_scenario("B", 0.2)
    ts = np.linspace(0.0, 20.0, 201)
    r = encircle.simulate(s, t_end=20.0, t_sample=ts,
                          method=Adaptive(rtol=1e-10, atol=1e-10, pair="dopri5"))
    want = ReferenceModel(s).solve_ivp(20.0, rtol=1e-10, atol=1e-10, t_sample=ts)
    np.testing.assert_allclose(r.positions[:, :4], want[:, :, :2], rtol=0, atol=1e-5)


def test_the_pair_is_a_setting_of_the_scenario_files_and_checked():
    from encircle.errors import ValidationError

    with pytest.raises(ValidationError, match="pair"):
        Adaptive(pair="rk45")
    assert Adaptive().settings()["pair"] == "tsit5"
