"""The paper's ten runs (tab:initcond, sets A and B x five tau): the square forms, the final
lambda_2 is the square's, speeds stay in their bounds."""

import numpy as np
import pytest

import encircle
from encircle.model.graph import algebraic_connectivity, laplacian, weights


@pytest.fixture(scope="module")
def runs():
    scen = encircle.paper_scenarios()
    return dict(zip([(s.name.split()[0], s.controller.tau) for s in scen],
                    encircle.simulate_many(scen, t_end=150.0)))


def square_lambda2(R=300.0, sigma=10.0, delta=100.0):
    offsets = encircle.Formation.regular(4, delta).offsets
    pos = np.vstack([offsets, [0.0, 0.0]])
    return algebraic_connectivity(laplacian(weights(pos, R, sigma)))


def test_square_lambda2_value():
    # all four corners see each other (side 141 m, diagonal 200 m) and the target (100 m)
    w_side, w_diag, w_t = np.exp(-10 * 100 * np.sqrt(2) / 300), np.exp(-10 * 200 / 300), np.exp(-10 / 3)
    # K5 with three weight classes; lambda_2 from a hand-built Laplacian
    A = np.zeros((5, 5))
    for i in range(4):
        A[i, (i + 1) % 4] = A[(i + 1) % 4, i] = w_side
        A[i, (i + 2) % 4] = w_diag
        A[i, 4] = A[4, i] = w_t
    L = np.diag(A.sum(1)) - A
    assert square_lambda2() == pytest.approx(np.sort(np.linalg.eigvalsh(L))[1], rel=1e-12)


@pytest.mark.parametrize("set_", ["A", "B"])
@pytest.mark.parametrize("tau", encircle.PAPER_TAUS)
def test_square_forms(runs, set_, tau):
    r = runs[(set_, tau)]
    assert r.formation_error[-1].max() < 1e-3
    assert r.lambda2[-1] == pytest.approx(square_lambda2(), rel=1e-4)
    v = r.speeds[:, :4]
    assert v.min() >= 5.0 and v.max() <= 25.0
    assert np.all(np.isfinite(r.inputs))
    assert r.integrator["limited"] is False


def test_set_a_starts_better_connected_than_the_square_and_set_b_worse(runs):
    """The paper's statement about tab:initcond."""
    lam_sq = square_lambda2()
    assert runs[("A", 0.0)].lambda2[0] > lam_sq
    assert runs[("B", 0.0)].lambda2[0] < lam_sq


def test_peak_input_is_of_order_100_at_tau_minus_01(runs):
    """reading decision 8: the law asks large inputs (peak |v'| ~ 100 m/s^2)."""
    assert 50.0 < runs[("A", -0.1)].metrics()["peak_dv"] < 200.0
