"""Algorithm 2: after d rounds every agent of a strongly connected digraph holds the exact
intersection of all regions; redundancy removal keeps the set."""
import itertools

import numpy as np
import pytest
from scipy.sparse.csgraph import shortest_path

from zeppelin_swarm.planning import intersection

from zeppelin_swarm.planning.intersection import (Intersector, Polytope, distributed_intersection,
                                                  remove_redundant)


def random_region(rng, dim, centre_spread=0.5, planes=12):
    """A random bounded polytope around the origin (random tangent planes of a ball + a box)."""
    n = rng.normal(size=(planes, dim))
    n /= np.linalg.norm(n, axis=1)[:, None]
    c = rng.normal(size=dim) * centre_spread
    A = np.vstack([n, np.eye(dim), -np.eye(dim)])
    b = np.concatenate([n @ c + rng.uniform(0.8, 1.5, planes), np.full(2 * dim, 3.0)])
    return A, b


def random_digraph(rng, n, p, strongly_connected=True):
    """Edges j -> i; strongly connected by adding a random Hamiltonian cycle when asked."""
    adj = rng.random((n, n)) < p
    np.fill_diagonal(adj, False)
    if strongly_connected:
        order = rng.permutation(n)
        adj[order, np.roll(order, -1)] = True
    return adj


def hops(adj):
    """hops[j, i]: the fewest edges from j to i (inf when none)."""
    return shortest_path(adj.astype(float), unweighted=True)


def same_set(P, A, b, rng, dim, n=4000):
    pts = rng.uniform(-3.5, 3.5, (n, dim))
    truth = np.all(pts @ A.T <= b, axis=1)
    got = np.all(pts @ P.A.T <= P.b + 1e-9, axis=1)
    # every row of the true intersection is implied by P (compare support functions)
    return np.array_equal(truth, got)


@pytest.mark.parametrize('dim', [2, 3])
def test_exact_intersection_after_diameter_rounds(dim):
    rng = np.random.default_rng(dim)
    for trial in range(8):
        n = int(rng.integers(2, 7))
        adj = random_digraph(rng, n, 0.3)
        h = hops(adj)
        d = int(h.max())
        regions = {i: random_region(rng, dim) for i in range(n)}
        ins = {i: [j for j in range(n) if adj[j, i]] for i in range(n)}
        out = distributed_intersection(regions, ins, d)
        A = np.vstack([regions[i][0] for i in range(n)])
        b = np.concatenate([regions[i][1] for i in range(n)])
        for i in range(n):
            assert same_set(out[i], A, b, rng, dim), (trial, i)
            # and exactly: the intersection's irredundant rows are the agent's rows
            Ar, br = remove_redundant(A, b)
            key = lambda M, v: {tuple(r) for r in np.round(np.hstack([M, v[:, None]]), 7)}
            assert key(Ar, br) == key(out[i].A, out[i].b)


def test_fewer_rounds_give_the_intersection_of_the_reachable_regions():
    """Not strongly connected (or too few rounds): agent i holds the intersection of the regions
    of the agents with a path of at most k edges to it, and nothing more."""
    rng = np.random.default_rng(7)
    dim = 2
    for _ in range(6):
        n = 6
        adj = random_digraph(rng, n, 0.25, strongly_connected=False)
        h = hops(adj)
        regions = {i: random_region(rng, dim) for i in range(n)}
        ins = {i: [j for j in range(n) if adj[j, i]] for i in range(n)}
        for k in (1, 2, 5):
            out = distributed_intersection(regions, ins, k)
            for i in range(n):
                src = [j for j in range(n) if h[j, i] <= k]
                A = np.vstack([regions[j][0] for j in src])
                b = np.concatenate([regions[j][1] for j in src])
                assert same_set(out[i], A, b, rng, dim)


def test_only_new_rows_are_sent():
    rng = np.random.default_rng(1)
    a, b = Intersector(*random_region(rng, 2)), Intersector(*random_region(rng, 2))
    first = a.outgoing()
    assert len(first[0]) == len(a.polytope.A)             # round 0: all own rows
    assert len(a.outgoing()[0]) == 0                       # nothing new without a merge
    a.merge(*b.outgoing())
    new = a.outgoing()
    sent_before = {tuple(np.round(r, 9)) for r in np.hstack([first[0], first[1][:, None]])}
    assert all(tuple(np.round(r, 9)) not in sent_before for r in np.hstack([new[0], new[1][:, None]]))


@pytest.mark.parametrize('dim', [2, 3])
def test_redundancy_removal_keeps_the_set(dim):
    rng = np.random.default_rng(20 + dim)
    for _ in range(10):
        A, b = random_region(rng, dim, planes=30)
        A = np.vstack([A, A[:5] * 2.0])                    # scaled duplicates
        b = np.concatenate([b, b[:5] * 2.0 + 0.0])
        Ar, br = remove_redundant(A, b)
        assert len(Ar) < len(A)
        # an interior hint (inside, or outside: then ignored) gives the same rows
        inside = Polytope(Ar, br).chebyshev()[0]
        for hint in (inside + rng.uniform(-0.05, 0.05, dim), inside + 10.0):
            intersection._MEMO.clear()                     # not the memoised answer
            Ah, bh = remove_redundant(A, b, interior=hint)
            assert np.allclose(Ah, Ar) and np.allclose(bh, br)
        assert same_set(Polytope(Ar, br), A, b, rng, dim)
        # every kept row is irredundant: dropping it changes the set
        for k in range(len(Ar)):
            rest = Polytope(np.delete(Ar, k, 0), np.delete(br, k))
            centre = rest.chebyshev()[0]
            assert centre is not None
            from scipy.optimize import linprog
            res = linprog(-Ar[k], A_ub=rest.A, b_ub=rest.b, bounds=[(None, None)] * dim,
                          method='highs')
            assert -res.fun > br[k] + 1e-9


def test_empty_intersection_is_detected():
    A1, b1 = np.array([[1.0, 0.0]]), np.array([-2.0])
    box = (np.vstack([np.eye(2), -np.eye(2)]), np.ones(4))
    P = Polytope(*box).intersect(Polytope(A1, b1))
    assert P.is_empty()
    assert not Polytope(*box).is_empty()


def test_memo_returns_the_computed_rows():
    rng = np.random.default_rng(5)
    A, b = random_region(rng, 2, planes=20)
    intersection._MEMO.clear()
    first = remove_redundant(A, b)
    again = remove_redundant(A.copy(), b.copy())
    assert again[0] is first[0] and not first[0].flags.writeable
    intersection._MEMO.clear()
    fresh = remove_redundant(A, b)
    assert np.array_equal(fresh[0], first[0]) and np.array_equal(fresh[1], first[1])


def test_polygon_vertices_are_the_corners_counter_clockwise():
    """The drawing helper (planner markers, plots): a box and a triangle cut from it give their
    corners, each on two faces and inside all, in counter-clockwise order; empty gives none."""
    from zeppelin_swarm.planning.intersection import polygon_vertices
    A = np.array([[1.0, 0], [-1, 0], [0, 1], [0, -1], [1, 1]]) / np.array([[1], [1], [1], [1],
                                                                          [np.sqrt(2)]])
    b = np.array([2.0, 0.0, 1.0, 0.0, 2.5 / np.sqrt(2)])
    v = polygon_vertices(A, b)
    assert len(v) == 5 and np.all(A @ v.T <= b[:, None] + 1e-9)
    assert np.all(np.sum(np.abs(A @ v.T - b[:, None]) < 1e-9, axis=0) == 2)
    e, f = np.roll(v, -1, 0) - v, np.roll(v, -2, 0) - np.roll(v, -1, 0)
    turn = e[:, 0] * f[:, 1] - e[:, 1] * f[:, 0]
    assert np.all(turn > 0)
    assert polygon_vertices(A[:2], b[:2]).shape == (0, 2)
