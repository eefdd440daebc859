"""Navigation function (Algorithm 1) and the mission map it is computed on."""
import heapq
import itertools

import numpy as np
import pytest

from zeppelin_swarm.planning.navigation import NavigationFunction, neighbour_offsets
from zeppelin_swarm.planning.world import World, box_vertices


def _random_world(rng, dim, n_obs=6):
    hi = np.array([3.0, 2.5, 1.5][:dim])
    obstacles = []
    for _ in range(n_obs):
        lo = rng.uniform(0, hi - 0.4)
        obstacles.append(box_vertices(lo, lo + rng.uniform(0.1, 0.6, dim)))
    return World(np.zeros(dim), hi, obstacles)


def _octile(cells, target):
    """Shortest 8/26-connected path length on an empty grid (cells of unit size)."""
    d = np.sort(np.abs(cells - target), axis=1)[:, ::-1]
    out = d[:, 0] - d[:, 1] + np.sqrt(2) * d[:, 1]
    if d.shape[1] == 3:
        out = (d[:, 0] - d[:, 1]) + np.sqrt(2) * (d[:, 1] - d[:, 2]) + np.sqrt(3) * d[:, 2]
    return out


@pytest.mark.parametrize('dim', [2, 3])
def test_equals_shortest_path_without_obstacle_cost(dim):
    shape = (30, 20, 10)[:dim]
    res = 0.1
    nf = NavigationFunction(np.zeros(shape, bool), res, np.zeros(dim), obs_weight=0.0)
    nf.set_target((np.array([4, 7, 3][:dim]) + 0.5) * res)
    cells = np.indices(shape).reshape(dim, -1).T
    np.testing.assert_allclose(nf.values.ravel(), res * _octile(cells, [4, 7, 3][:dim]),
                               rtol=1e-12, atol=1e-12)


def _reference_dijkstra(nf):
    """Algorithm 1 written out literally with a heap (independent of csgraph)."""
    dist = np.full(nf.shape, np.inf)
    tgt = nf._target_cell
    dist[tgt] = nf.obs_cost[tgt]
    heap, offs = [(dist[tgt], tgt)], neighbour_offsets(len(nf.shape), nf.connectivity)
    done = np.zeros(nf.shape, bool)
    while heap:
        d, u = heapq.heappop(heap)
        if done[u]:
            continue
        done[u] = True
        for off in offs:
            v = tuple(np.add(u, off))
            if not all(0 <= c < n for c, n in zip(v, nf.shape)) or nf.blocked[v]:
                continue
            cur = d + np.linalg.norm(off) * nf.resolution + nf.obs_cost[v]
            if cur < dist[v]:
                dist[v] = cur
                heapq.heappush(heap, (cur, v))
    return dist


def test_matches_literal_algorithm_1_with_obstacles():
    rng = np.random.default_rng(3)
    world = _random_world(rng, 2)
    res = 0.1
    nf = NavigationFunction(world.rasterise(res), res, world.lo, [2.85, 2.35], inflate=0.1)
    np.testing.assert_allclose(nf.values, _reference_dijkstra(nf), rtol=1e-12)


def test_3d_connectivities_match_literal_algorithm_1_and_order():
    """6/18/26-connected 3-D NFs are Algorithm 1 on their graphs (the grid graph structure is
    shared between maps of one shape: a second map must not see the first one's weights);
    more neighbours give shorter paths: NF_26 <= NF_18 <= NF_6."""
    assert [len(neighbour_offsets(3, c)) for c in (6, 18, 26)] == [6, 18, 26]
    with pytest.raises(ValueError):
        neighbour_offsets(3, 10)
    rng = np.random.default_rng(7)
    res, target = 0.15, [2.8, 2.3, 1.3]
    worlds = [_random_world(rng, 3, n_obs=5) for _ in range(2)]
    values = {}
    for conn in (6, 18, 26):
        nf = NavigationFunction(worlds[0].rasterise(res), res, worlds[0].lo, target,
                                inflate=0.1, connectivity=conn)
        np.testing.assert_allclose(nf.values, _reference_dijkstra(nf), rtol=1e-12)
        values[conn] = nf.values
    nf.set_map(worlds[1].rasterise(res))
    np.testing.assert_allclose(nf.values, _reference_dijkstra(nf), rtol=1e-12)
    finite = np.isfinite(values[6])
    assert finite.mean() > 0.3
    assert np.all(values[26][finite] <= values[18][finite] + 1e-12)
    assert np.all(values[18][finite] <= values[6][finite] + 1e-12)
    assert np.any(values[26][finite] < values[18][finite] - 1e-6)


@pytest.mark.parametrize('dim,seed', [(2, 0), (2, 1), (3, 2)])
def test_no_local_minimum(dim, seed):
    """From every finite cell a strictly lower neighbour exists, so descent reaches the target."""
    rng = np.random.default_rng(seed)
    world = _random_world(rng, dim, n_obs=8 if dim == 2 else 5)
    res = 0.05 if dim == 2 else 0.1
    nf = NavigationFunction(world.rasterise(res), res, world.lo, inflate=0.1)
    free_centres = world.cell_centres(res)[~nf.blocked]
    nf.set_target(free_centres[rng.integers(len(free_centres))])
    finite = np.argwhere(np.isfinite(nf.values))
    assert len(finite) > 0.3 * nf.values.size
    offs = neighbour_offsets(dim)
    best = np.min([nf.cell_values(finite + o) for o in offs], axis=0)
    own = nf.values[tuple(finite.T)]
    not_target = np.any(finite != np.array(nf._target_cell), axis=1)
    assert np.all(best[not_target] < own[not_target])
    for cell in finite[rng.choice(len(finite), 10)]:
        path = nf.descend(world.lo + (cell + 0.5) * res)
        assert tuple(path[-1]) == nf._target_cell


def test_blocked_unreachable_and_inflation():
    world = World([0, 0], [3, 2], [box_vertices([1.0, 0.0], [1.2, 2.0])])   # wall cuts the area
    res = 0.05
    nf = NavigationFunction(world.rasterise(res), res, world.lo, [2.5, 1.0], inflate=0.1)
    assert np.isinf(nf.value([[0.5, 1.0]]))[0]                    # other side of the wall
    assert np.isfinite(nf.value([[2.0, 1.0]]))[0]
    centres = world.cell_centres(res)
    assert np.all(world.clearance(centres[~nf.blocked]) >= 0.1)
    assert np.isinf(nf.value([[1.25, 1.0]]))[0]                   # within the agent radius


@pytest.mark.parametrize('dim', [2, 3])
def test_value_is_multilinear_between_cell_centres(dim):
    """The compiled lookup against its definition, point by point: the 2**D cell centres
    around the point (indices clamped to the grid), weights the product of the per-axis
    fractions; the own cell's value where a corner of non-zero weight or the own cell is
    ``inf`` (blocked, unreachable, outside the grid)."""
    rng = np.random.default_rng(40 + dim)
    world = _random_world(rng, dim, n_obs=4)
    res = 0.1 if dim == 2 else 0.15
    nf = NavigationFunction(world.rasterise(res), res, world.lo, world.hi * 0.8, inflate=0.05)
    shape = np.array(nf.shape)
    points = rng.uniform(world.lo - 0.2, world.hi + 0.2, (300, dim))
    got = nf.value(points)

    def at(cell):
        cell = np.asarray(cell)
        return nf.values[tuple(cell)] if np.all((cell >= 0) & (cell < shape)) else np.inf

    for p, value in zip(points, got):
        g = (p - nf.origin) / res
        low = np.floor(g - 0.5)
        frac = g - 0.5 - low
        own = at(np.floor(g).astype(int))
        total, blocked = 0.0, False
        for bits in itertools.product((0, 1), repeat=dim):
            cell = np.clip(low + bits, 0, shape - 1).astype(int)
            weight = np.prod(np.where(bits, frac, 1.0 - frac))
            corner = nf.values[tuple(cell)]
            blocked |= bool(np.isinf(corner) and weight > 0)
            total += 0.0 if np.isinf(corner) else weight * corner
        expected = own if blocked or np.isinf(own) else total
        if np.isinf(expected):
            assert np.isinf(value), p
        else:
            assert value == pytest.approx(expected, rel=1e-12, abs=1e-12), p
    assert 20 < np.count_nonzero(np.isinf(got)) < 280


def test_recomputes_only_on_change():
    world = _random_world(np.random.default_rng(5), 2)
    grid = world.rasterise(0.1)
    nf = NavigationFunction(grid, 0.1, world.lo, [0.05, 0.05])
    assert not nf.set_target([0.06, 0.07])                       # same cell
    assert nf.set_target([1.55, 0.05]) or np.all(np.isinf(nf.values))
    assert not nf.set_map(grid.copy())
    grid2 = grid.copy()
    grid2[0, -1] = True
    assert nf.set_map(grid2)


def test_continuous_value_and_gradient_point_downhill():
    nf = NavigationFunction(np.zeros((40, 40), bool), 0.1, [0, 0], [3.55, 3.55], obs_weight=0.0)
    p = np.array([[1.0, 1.2], [2.0, 0.3]])
    v = nf.value(p)
    g = nf.gradient(p)
    assert np.all(np.isfinite(v))
    step = p - 0.05 * g / np.linalg.norm(g, axis=1, keepdims=True)
    assert np.all(nf.value(step) < v)
    assert np.isinf(nf.value([[-1.0, 1.0]]))[0]                   # outside the grid


def test_world_clearance_matches_dense_sampling():
    rng = np.random.default_rng(7)
    tri = World([0, 0], [4, 4], [[[1.0, 1.0], [3.0, 1.5], [1.5, 3.0]]])
    pts = rng.uniform(0, 4, (200, 2))
    edge = np.concatenate([np.linspace(a, b, 2001) for a, b in
                           zip(tri.obstacles[0].vertices, np.roll(tri.obstacles[0].vertices, -1, 0))])
    dense = np.min(np.linalg.norm(pts[:, None] - edge[None], axis=2), axis=1)
    c = tri.clearance(pts)
    np.testing.assert_allclose(np.abs(c), dense, atol=2e-3)
    inside = tri.in_obstacle(pts)
    assert np.all((c < 0) == inside)
    box3 = World([0, 0, 0], [2, 2, 2], [box_vertices([0.5, 0.5, 0.5], [1, 1, 1])])
    np.testing.assert_allclose(box3.clearance([[0, 0, 0], [0.75, 0.75, 0.6]]),
                               [np.sqrt(3 * 0.25), -0.1])
    assert set(map(tuple, itertools.product((0.5, 1.0), repeat=3))) == set(
        map(tuple, box3.obstacles[0].vertices))
