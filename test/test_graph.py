"""Graph of Section 2: Laplacian partition, Assumption 1, diameter, mu."""
import numpy as np
import pytest

from zeppelin_swarm.core.graph import Graph, check_mu, choose_mu, observer_abscissa, observer_matrix
from zeppelin_swarm.errors import AssumptionError

OSC = np.array([[0.0, 1.0], [-1.0, 0.0]])


def test_laplacian_partition_and_row_sums():
    g = Graph([[0, 1], [1, 2], [2, 3], [3, 1], [1, 3]], 3)
    L = g.laplacian
    assert np.allclose(L.sum(axis=1), 0)                 # rows of a Laplacian sum to zero
    assert np.allclose(L[0], 0)                          # the leader hears no one
    assert np.allclose(L[1:, 0], g.L_fl) and np.allclose(L[1:, 1:], g.L_ff)
    assert g.adjacency[1, 0] == 1 and g.adjacency[3, 2] == 1 and g.adjacency[2, 3] == 0
    assert g.in_neighbors(3) == [1, 2] and g.hears_leader(1) and not g.hears_leader(2)
    assert np.allclose(np.diag(L), [0, 2, 1, 2])


def test_assumption1_names_unreachable_followers():
    g = Graph([[0, 1], [2, 3], [3, 2]], 3)
    assert g.unreachable() == [2, 3]
    with pytest.raises(AssumptionError, match=r'Assumption 1.*followers 2, 3'):
        g.check_leader_reachable()


@pytest.mark.parametrize('edges', [[[0, 0]], [[1, 1]], [[0, 5]], [[0, 1], [0, 1]], [[2, 0]]])
def test_malformed_edges_refused(edges):
    with pytest.raises(ValueError):
        Graph(edges, 2)


def test_diameter_chain_and_cycle():
    assert Graph([[0, 1], [1, 2], [2, 3], [3, 4]], 4).diameter == 4
    ring = Graph([[0, 1], [1, 2], [2, 3], [3, 1]], 3)
    assert ring.diameter == 3                           # 2 -> 1 is two hops the other way
    assert ring.follower_diameter == 2
    assert ring.spanning_tree() == {1: 0, 2: 1, 3: 2}


def test_observer_spectrum_is_S_minus_mu_L():
    g = Graph([[0, 1], [1, 2], [2, 3], [3, 1], [0, 2]], 3)
    M = observer_matrix(OSC, g, 1.5)
    alpha = max(np.linalg.eigvals(M).real)
    assert observer_abscissa(OSC, g, 1.5) == pytest.approx(alpha, abs=1e-9)


def test_mu_auto_gives_requested_rate_and_check_refuses_small_mu():
    S = np.array([[0.2, 0.0], [0.0, -1.0]])              # an unstable leader mode at 0.2
    g = Graph([[0, 1], [1, 2]], 2)
    mu = choose_mu(S, g, rate=0.7)
    assert max(np.linalg.eigvals(observer_matrix(S, g, mu)).real) == pytest.approx(-0.7)
    assert check_mu(S, g, mu) < 0
    with pytest.raises(AssumptionError, match='not Hurwitz'):
        check_mu(S, g, 0.1)
