"""lambda_2 and friends against networkx and a dense eigensolver (eqn:adj, eqn:lapc)."""

import networkx as nx
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from encircle.model.graph import (
    Graph,
    algebraic_connectivity,
    connected_components,
    fiedler_vector,
    laplacian,
    reaches_target,
    weights,
)


def _nx_graph(A):
    G = nx.Graph()
    G.add_nodes_from(range(A.shape[0]))
    for i in range(A.shape[0]):
        for j in range(i + 1, A.shape[0]):
            if A[i, j] > 0:
                G.add_edge(i, j, weight=A[i, j])
    return G


def _random_connected_positions(rng, m, R):
    # a random walk of points, each within R of the previous one: connected by construction
    pts = [rng.uniform(-50, 50, 2)]
    for _ in range(m - 1):
        ang = rng.uniform(0, 2 * np.pi)
        pts.append(pts[rng.integers(len(pts))] + rng.uniform(0.1, 0.95) * R * np.array([np.cos(ang), np.sin(ang)]))
    return np.array(pts)


@pytest.mark.parametrize("seed", range(12))
def test_lambda2_matches_networkx_and_eigvalsh(seed):
    rng = np.random.default_rng(seed)
    m = int(rng.integers(3, 9))
    pos = _random_connected_positions(rng, m, 300.0)
    A = weights(pos, 300.0, 10.0)
    L = laplacian(A)
    lam = algebraic_connectivity(L)
    ref_nx = nx.algebraic_connectivity(_nx_graph(A), weight="weight", method="tracemin_lu", tol=1e-12)
    ref_dense = np.sort(np.linalg.eigvalsh(nx.laplacian_matrix(_nx_graph(A), weight="weight").toarray()))[1]
    assert lam == pytest.approx(ref_dense, rel=1e-10, abs=1e-14)
    assert lam == pytest.approx(ref_nx, rel=1e-6)
    f = fiedler_vector(L)
    np.testing.assert_allclose(L @ f, lam * f, atol=1e-10)


def test_weights_follow_eqn_adj():
    pos = np.array([[0.0, 0.0], [300.0, 0.0], [300.0001, 0.0], [0.0, 150.0]])
    A = weights(pos, 300.0, 10.0)
    assert A[0, 1] == pytest.approx(np.exp(-10.0))  # r = R is in range
    assert A[0, 2] == 0.0  # just beyond R
    assert A[0, 3] == pytest.approx(np.exp(-5.0))
    np.testing.assert_array_equal(A, A.T)
    assert np.all(np.diag(A) == 0)


def test_batched_lambda2_equals_loop():
    rng = np.random.default_rng(3)
    pos = rng.uniform(-200, 200, (7, 5, 2))
    g = Graph(300.0, 10.0)
    lam = g.lambda2(pos)
    assert lam.shape == (7,)
    for k in range(7):
        assert lam[k] == algebraic_connectivity(laplacian(weights(pos[k], 300.0, 10.0)))


def test_disconnected_graph_has_zero_lambda2_and_components():
    pos = np.array([[0.0, 0.0], [100.0, 0.0], [5000.0, 0.0], [5100.0, 0.0], [50.0, 50.0]])
    A = weights(pos, 300.0, 10.0)
    assert abs(algebraic_connectivity(laplacian(A))) < 1e-12
    labels = connected_components(A)
    assert labels[0] == labels[1] == labels[4] and labels[2] == labels[3] != labels[0]
    ref = list(nx.connected_components(_nx_graph(A)))
    assert len(ref) == len(set(labels))
    np.testing.assert_array_equal(reaches_target(A), [True, True, False, False])


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 10_000))
def test_reaches_target_matches_networkx(seed):
    rng = np.random.default_rng(seed)
    pos = rng.uniform(-600, 600, (6, 2))
    A = weights(pos, 300.0, 10.0)
    G = _nx_graph(A)
    want = [nx.has_path(G, i, 5) for i in range(5)]
    np.testing.assert_array_equal(reaches_target(A), want)
