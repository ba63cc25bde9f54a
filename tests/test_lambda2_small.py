"""The in-loop lambda_2 of a few agents (engine.rhs.lambda2: the null vector deflated by a
Householder reflection, then Jacobi rotations) against a dense eigensolver (numpy's LAPACK)."""

import numpy as np
import pytest

from encircle.engine.kernels import JACOBI_MAX, jacobi_eigenvalues
from encircle.engine.rhs import lambda2
from encircle.graph import weights


@pytest.mark.parametrize("n", [1, 2, 3, 4, 6, JACOBI_MAX - 1, JACOBI_MAX, 9])
def test_in_loop_lambda2_equals_a_dense_eigensolver(n):
    rng = np.random.default_rng(n)
    for trial in range(60):
        y = np.zeros((n, 6))
        spread = 700.0 if trial % 3 == 0 else 250.0  # every third: often disconnected
        y[:, :2] = rng.uniform(-spread, spread, (n, 2))
        tgt = np.zeros(6)
        tgt[:2] = rng.uniform(-50, 50, 2)
        sigma = float(rng.uniform(0, 10))
        floor = np.exp(-sigma) if trial % 2 else 0.0
        got = lambda2(y, tgt, 300.0, sigma, floor, np.zeros((n + 1, n + 1)))
        A = weights(np.vstack([y[:, :2], tgt[None, :2]]), 300.0, sigma)
        A[:n, n] = np.maximum(A[:n, n], floor)
        A[n, :n] = A[:n, n]
        ref = np.linalg.eigvalsh(np.diag(A.sum(1)) - A)[1]
        assert abs(got - ref) <= 1e-13 * max(1.0, A.sum()), (trial, got, ref)


def test_jacobi_eigenvalues_of_random_symmetric_matrices():
    rng = np.random.default_rng(5)
    for m in range(1, 9):
        B = rng.normal(size=(m, m))
        B = B + B.T
        B[0, :] *= 1e-3  # unequal scales
        B[:, 0] *= 1e-3
        A = np.zeros((m + 2, m + 2))
        A[:m, :m] = B
        jacobi_eigenvalues(A, m)
        np.testing.assert_allclose(np.sort(np.diag(A)[:m]), np.linalg.eigvalsh(B),
                                   rtol=0, atol=1e-14 * np.abs(B).max())
