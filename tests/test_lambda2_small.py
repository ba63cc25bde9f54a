"""The in-loop lambda_2 of a few agents (engine.rhs.lambda2: the null vector deflated by a
Householder reflection, then Jacobi rotations, or along a run a Rayleigh-quotient iteration
from the last call's eigenvector, certified by a definiteness test) against a dense
eigensolver (numpy's LAPACK)."""

import numpy as np
import pytest

import encircle
from encircle.model.comm import Comm
from encircle.numerics.kernels import JACOBI_MAX, jacobi_eigenvalues, least_eigenvalue
from encircle.engine.rhs import lambda2, lambda2_space
from encircle.model.graph import weights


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


def _dense_lambda2(y, tgt, sigma, floor):
    n = y.shape[0]
    A = weights(np.vstack([y[:, :2], tgt[None, :2]]), 300.0, sigma)
    A[:n, n] = np.maximum(A[:n, n], floor)
    A[n, :n] = A[:n, n]
    return np.linalg.eigvalsh(np.diag(A.sum(1)) - A)[1], A.sum()


@pytest.mark.parametrize("n", [2, 3, 4, 6])
def test_warm_started_lambda2_along_a_path_equals_a_dense_eigensolver(n):
    # a smooth path (as along a run), then jumps (a new graph each call); a symmetric polygon
    # about the target (repeated eigenvalues) among them
    rng = np.random.default_rng(10 + n)
    L = lambda2_space(n)
    p0, vel = rng.uniform(-250, 250, (n, 2)), rng.normal(0, 3, (n, 2))
    ang = 2 * np.pi * np.arange(n) / n
    for k in range(200):
        y = np.zeros((n, 6))
        if k < 150:
            y[:, :2] = p0 + 0.1 * k * vel
        elif k % 2:
            y[:, :2] = 120.0 * np.c_[np.cos(ang), np.sin(ang)]
        else:
            y[:, :2] = rng.uniform(-400, 400, (n, 2))
        tgt = np.zeros(6)
        got = lambda2(y, tgt, 300.0, 2.0, 0.0, L)
        ref, scale = _dense_lambda2(y, tgt, 2.0, 0.0)
        assert abs(got - ref) <= 1e-13 * max(1.0, scale), (k, got, ref)


def _least(B, S):
    m = B.shape[0]
    A = np.zeros((m + 1, m + 1))
    A[:m, :m] = B
    return least_eigenvalue(A, m, S)


@pytest.mark.parametrize("m", [1, 2, 3, 4, 6])
def test_least_eigenvalue_is_certified_whatever_the_warm_vector(m):
    rng = np.random.default_rng(20 + m)
    for trial in range(40):
        Q = np.linalg.qr(rng.normal(size=(m, m)))[0]
        lam = np.sort(rng.uniform(0, 3, m))
        if trial % 4 == 1 and m > 1:
            lam[1] = lam[0]  # a repeated least eigenvalue
        if trial % 4 == 2:
            lam[0] = 0.0  # singular (a disconnected graph)
        B = (Q * lam) @ Q.T
        B = 0.5 * (B + B.T)
        S = np.zeros((m + 4, m + 1))
        S[m + 3, 0] = 1.0  # "warm", from a vector that is
        if trial % 3 == 0:
            S[m, :m] = Q[:, -1]  # the largest eigenvalue's: the iteration stays there,
        elif trial % 3 == 1:   # and the certificate must fail
            S[m, :m] = Q[:, 0]  # the least one's
        else:
            v = rng.normal(size=m)
            S[m, :m] = v / np.linalg.norm(v)
        got = _least(B, S)
        ref = np.linalg.eigvalsh(B)[0]
        assert abs(got - ref) <= 1e-13 * max(1.0, np.trace(B)), (trial, got, ref)
        if trial % 4 != 1:  # the vector kept for the next call is the least eigenvalue's
            x = S[m, :m]
            np.testing.assert_allclose(B @ x, ref * x, rtol=0,
                                       atol=1e-7 * max(1.0, np.trace(B)))


def test_least_eigenvalue_cold_start_matches_jacobi():
    rng = np.random.default_rng(7)
    for m in range(1, 7):
        E = rng.normal(size=(m, m))
        B = E @ E.T
        got = _least(B, np.zeros((m + 4, m + 1)))
        assert abs(got - np.linalg.eigvalsh(B)[0]) <= 1e-13 * np.trace(B)


def test_jacobi_eigenvalues_of_random_symmetric_matrices():
    rng = np.random.default_rng(5)
    for m in range(1, 9):
        B = rng.normal(size=(m, m))
        B = B + B.T
        B[0, :] *= 1e-3  # unequal scales
        B[:, 0] *= 1e-3
        A = np.zeros((m + 2, m + 2))
        A[:m, :m] = B
        jacobi_eigenvalues(A, m, np.zeros((0, 0)))
        np.testing.assert_allclose(np.sort(np.diag(A)[:m]), np.linalg.eigvalsh(B),
                                   rtol=0, atol=1e-14 * np.abs(B).max())


def _sampled_reference(r, floor):
    """numpy: lambda_2 of the graph of each sample's positions (the target last)."""
    s = r.scenario
    n = s.n
    out = np.empty(r.t.size)
    for k in range(r.t.size):
        A = weights(r.positions[k], s.graph.R, s.graph.sigma)
        A[:n, n] = np.maximum(A[:n, n], floor)
        A[n, :n] = A[:n, n]
        out[k] = np.linalg.eigvalsh(np.diag(A.sum(1)) - A)[1]
    return out


def _case(name):
    s = encircle.paper_scenario("A", -0.1)
    if name == "hold":  # held inputs: from the positions, the law's weights are stale
        return s.replace(**{"controller.sample_period": 0.3})
    if name == "conditions":  # the weights each UAV used: from the positions
        return s.replace(comm=Comm(period=0.1, loss=0.2))
    if name == "broadcast":  # the target's floor, from the law's weights
        return s.replace(**{"graph.target_link": "broadcast", "graph.R": 150.0})
    if name == "nine":  # beyond JACOBI_MAX agents: LAPACK, from the law's weights
        rng = np.random.default_rng(3)
        xy = rng.uniform(-200, 200, (9, 2))
        init = np.column_stack([xy, rng.uniform(6, 24, 9), rng.uniform(-np.pi, np.pi, 9)])
        return encircle.Scenario(initial=init, formation=encircle.Formation(n=9, delta=80.0))
    return s


@pytest.mark.parametrize("name", ["ideal", "hold", "conditions", "broadcast", "nine"])
def test_sampled_lambda2_of_a_run_equals_a_dense_eigensolver(name):
    s = _case(name)
    r = encircle.simulate(s, t_end=40.0, t_sample=0.2)
    floor = np.exp(-s.graph.sigma) if s.graph.target_link == "broadcast" else 0.0
    ref = _sampled_reference(r, floor)
    scale = max(1.0, 2 * s.n)  # the trace's bound: weights <= 1
    np.testing.assert_allclose(r.lambda2, ref, rtol=0, atol=1e-13 * scale)
    assert np.ptp(ref) > 1e-3  # the graph changed along the run
