"""IRIS regions: contain their seed, intersect no seen obstacle, volume monotone, sensing radius."""
import numpy as np
import pytest
from scipy.optimize import linprog

from zeppelin_swarm.planning.iris import (MaxVolumeEllipsoid, SeedInObstacle, _wolfe, iris_region,
                                          min_norm_point, min_norm_points)
from zeppelin_swarm.planning.world import World, box_vertices


def random_world(rng, dim, n):
    lo, hi = np.zeros(dim), np.array([6.0, 5.0, 3.0][:dim])
    obstacles = []
    for _ in range(n):
        c = rng.uniform(lo, hi)
        if rng.random() < 0.5:
            obstacles.append(box_vertices(c - rng.uniform(0.1, 0.4, dim), c + rng.uniform(0.1, 0.4, dim)))
        else:                                       # random convex polytope (hull of points)
            obstacles.append(c + rng.uniform(-0.4, 0.4, (dim + 4, dim)))
    return World(lo, hi, obstacles)


def free_seed(rng, world):
    while True:
        p = rng.uniform(world.lo + 0.05, world.hi - 0.05)
        if world.clearance(p)[0] > 0.02:
            return p


def overlap(A, b, obstacle, tol=1e-7):
    """Exact test: does {A x <= b - tol} meet the obstacle {obstacle.A x <= obstacle.b}? (LP)"""
    res = linprog(np.zeros(A.shape[1]), A_ub=np.vstack([A, obstacle.A]),
                  b_ub=np.concatenate([b - tol, obstacle.b - tol]),
                  bounds=[(None, None)] * A.shape[1], method='highs')
    return res.status == 0


def inside_ellipsoid_margin(region):
    """max_k |C a_k| + a_k . d - b_k: <= 0 iff the ellipsoid lies in the polytope."""
    return np.max(np.linalg.norm(region.A @ region.C, axis=1) + region.A @ region.d - region.b)


@pytest.mark.parametrize('dim,n', [(2, 20), (3, 12)])
def test_regions_contain_seed_and_no_obstacle(dim, n):
    rng = np.random.default_rng(10 + dim)
    for _ in range(6):
        world = random_world(rng, dim, n)
        seed = free_seed(rng, world)
        region = iris_region(seed, world.obstacle_vertices, world.bounds)
        assert region.contains(seed)[0]
        assert not any(overlap(region.A, region.b, o) for o in world.obstacles)
        assert np.all(world.bounds[0] @ np.zeros(dim) <= world.bounds[1])
        # inside the area: every vertex of the area-bounded region satisfies the bounds
        lo_hi = [linprog(c, A_ub=region.A, b_ub=region.b, bounds=[(None, None)] * dim,
                         method='highs').fun for c in np.vstack([np.eye(dim), -np.eye(dim)])]
        assert np.all(np.array(lo_hi[:dim]) >= world.lo - 1e-7)
        assert np.all(-np.array(lo_hi[dim:]) <= world.hi + 1e-7)
        # the ellipsoid is inscribed, its volume never decreased, and iteration stopped at 2 %
        assert inside_ellipsoid_margin(region) <= 1e-5
        vols = np.array(region.volumes)
        assert np.all(np.diff(vols) >= -1e-6 * vols[:-1])
        assert region.iterations == len(vols)
        assert np.allclose(region.C, region.C.T) and np.all(np.linalg.eigvalsh(region.C) > 0)


def test_region_grows_beyond_start_ball():
    world = World([0, 0], [6, 5], [box_vertices([2, 2], [3, 3])])
    region = iris_region([1.0, 1.0], world.obstacle_vertices, world.bounds)
    assert np.linalg.det(region.C) > 1.0          # far more than the seed's free ball
    vols = region.volumes
    assert len(vols) >= 2 and vols[-1] < 1.02 * vols[-2]      # stopped at < 2 % growth
    assert all(v1 >= 1.02 * v0 for v0, v1 in zip(vols[:-2], vols[1:-1]))   # not earlier


def test_sensing_radius_respected():
    near = box_vertices([1.5, 0.0], [2.0, 5.0])     # a wall 0.5 m from the seed
    far = box_vertices([4.0, 2.0], [4.5, 3.0])      # 3 m away
    world = World([0, 0], [6, 5], [near, far])
    seed = [1.0, 2.5]
    region = iris_region(seed, world.obstacle_vertices, world.bounds, sensing_radius=2.0)
    assert not overlap(region.A, region.b, world.obstacles[0])
    assert region.contains(seed)[0]
    # the far obstacle is unseen: a region seeded beside it (sensing from far away) overlaps it
    blind = iris_region([3.5, 2.5], world.obstacle_vertices, world.bounds, sensing_radius=0.5,
                        sensing_centre=[3.5, 0.5])
    assert overlap(blind.A, blind.b, world.obstacles[1])
    seen = iris_region([3.5, 2.5], world.obstacle_vertices, world.bounds, sensing_radius=2.0)
    assert not overlap(seen.A, seen.b, world.obstacles[1])


def test_seed_inside_obstacle_is_refused():
    world = World([0, 0], [6, 5], [box_vertices([2, 2], [3, 3])])
    with pytest.raises(SeedInObstacle):
        iris_region([2.5, 2.5], world.obstacle_vertices, world.bounds)
    with pytest.raises(SeedInObstacle):
        iris_region([7.0, 2.5], world.obstacle_vertices, world.bounds)


def test_min_norm_point_is_the_closest_point():
    rng = np.random.default_rng(3)
    for dim in (2, 3):
        for _ in range(50):
            P = rng.normal(size=(rng.integers(1, 9), dim)) + rng.normal(size=dim) * 2
            x = min_norm_point(P)
            # optimality: x . (p - x) >= 0 for every p (x is the projection of 0 on conv P)
            assert np.all(P @ x - x @ x >= -1e-9 * max(1.0, x @ x))
            # and x lies in conv P (LP feasibility of the weights)
            res = linprog(np.zeros(len(P)), A_eq=np.vstack([P.T, np.ones(len(P))]),
                          b_eq=np.concatenate([x, [1.0]]), bounds=[(0, None)] * len(P),
                          method='highs')
            assert res.status == 0


def test_batched_nearest_points_equal_wolfe():
    """The vectorised segment candidate (with Wolfe where it fails the optimality test) gives
    Wolfe's point for every set, of mixed sizes, origin inside or outside, 2-D and 3-D."""
    rng = np.random.default_rng(4)
    for dim in (2, 3):
        Ps = [rng.normal(size=(rng.integers(1, 9), dim)) + rng.normal(size=dim) * spread
              for spread in (0.3, 2.0) for _ in range(100)]
        X = min_norm_points(Ps)
        W = np.array([_wolfe(P) for P in Ps])
        assert np.max(np.abs(X - W)) < 1e-9
        assert np.any(np.linalg.norm(W, axis=1) < 1e-9)        # some hulls hold the origin


def cvxpy_ellipsoid(A, b, tol):
    """Reference: max log det C s.t. |C a_k| + a_k . d <= b_k, modelled in cvxpy (Clarabel)."""
    import cvxpy as cp
    D = A.shape[1]
    C, d = cp.Variable((D, D), PSD=True), cp.Variable(D)
    cp.Problem(cp.Maximize(cp.log_det(C)), [cp.norm(A @ C, axis=1) + A @ d <= b]).solve(
        solver=cp.CLARABEL, tol_gap_abs=tol, tol_gap_rel=tol, tol_feas=tol)
    return C.value, d.value


@pytest.mark.parametrize('dim', [2, 3])
def test_direct_ellipsoid_equals_the_cvxpy_model(dim):
    """The directly assembled conic program (2-D: geometric mean by a second-order cone; 3-D:
    log det by PSD and exponential cones) has the optimum of cvxpy's log-det model: at tight
    tolerances (1e-10) the same log det C to 1e-9 and the same C, d to 1e-5 (the optimum is
    flat: C moves by the square root of the tolerance), at the default ones log det to 1e-7."""
    rng = np.random.default_rng(40 + dim)
    tight, default = MaxVolumeEllipsoid(dim, tolerance=1e-10), MaxVolumeEllipsoid(dim)
    for _ in range(6):
        n = rng.normal(size=(int(rng.integers(3, 15)), dim))
        n /= np.linalg.norm(n, axis=1)[:, None]
        A = np.vstack([n, np.eye(dim), -np.eye(dim)])
        b = np.concatenate([n @ rng.normal(size=dim) * 0.3 + rng.uniform(0.3, 1.5, len(n)),
                            rng.uniform(1.0, 3.0, 2 * dim)])
        C0, d0 = cvxpy_ellipsoid(A, b, 1e-10)
        C1, d1 = tight.solve(A, b)
        assert abs(np.linalg.slogdet(C1)[1] - np.linalg.slogdet(C0)[1]) < 1e-9
        assert np.max(np.abs(C1 - C0)) < 1e-5 and np.max(np.abs(d1 - d0)) < 1e-5
        C2, d2 = default.solve(A, b)
        assert abs(np.linalg.slogdet(C2)[1] - np.linalg.slogdet(C0)[1]) < 1e-7
        assert np.max(np.linalg.norm(A @ C2, axis=1) + A @ d2 - b) < 1e-7    # inscribed


def test_region_cache_reuses_only_valid_regions():
    """Exact hits return IRIS's own region; contained hits return a region that still holds the
    new seed and required points and meets no seen obstacle; a new obstacle in sight, a point
    outside the region or changed settings make IRIS run again."""
    from zeppelin_swarm.planning.iris import RegionCache
    world = World([0, 0], [6, 5], [box_vertices([2, 2], [3, 3]), box_vertices([4.5, 0.5], [5, 1.5])])
    obstacles, bounds = world.obstacle_vertices, world.bounds
    seed, req = np.array([1.0, 1.0]), np.array([[1.2, 1.0], [1.0, 1.3]])
    kw = dict(sensing_radius=2.5, required=req, margin=0.1)
    plain = RegionCache()
    first = iris_region(seed, obstacles, bounds, cache=plain, **kw)
    again = iris_region(seed.copy(), [V.copy() for V in obstacles], bounds, cache=plain, **kw)
    assert again is first and (plain.hits_exact, plain.misses) == (1, 1)
    fresh = iris_region(seed, obstacles, bounds, **kw)
    assert np.array_equal(fresh.A, first.A) and np.array_equal(fresh.b, first.b)
    moved = seed + [0.05, 0.02]
    iris_region(moved, obstacles, bounds, cache=plain, **kw)           # not allowed: a miss
    assert plain.misses == 2

    cache = RegionCache(contained=True)
    iris_region(seed, obstacles, bounds, cache=cache, **kw)
    reused = iris_region(moved, obstacles, bounds, cache=cache, **{**kw, 'required': req + 0.05})
    assert cache.hits_contained == 1
    assert np.array_equal(reused.seed, moved) and reused.contains(moved)[0]
    assert np.all(reused.contains(req + 0.05, 0.1))
    assert not any(overlap(reused.A, reused.b, o) for o in world.obstacles)
    # a required point the region does not hold (with the margin): IRIS again
    from zeppelin_swarm.planning.iris import hull_distance
    far = next(p[None] for p in np.array([[1.0, 4.8], [3.5, 0.2], [0.2, 4.8], [3.5, 4.8]])
               if not reused.contains(p, 0.1)[0]
               and all(hull_distance(V, np.vstack([moved, p])) >= 0.1 for V in obstacles))
    iris_region(moved, obstacles, bounds, cache=cache, required=far, margin=0.1,
                sensing_radius=2.5)
    assert cache.misses == 2
    # a newly seen obstacle (the sensing centre moved towards the second box): IRIS again
    iris_region(moved, obstacles, bounds, cache=cache, **kw)       # box 2 unseen: a hit
    assert cache.misses == 2
    near_box = iris_region(moved, obstacles, bounds, cache=cache, sensing_centre=[4.0, 1.0], **kw)
    assert cache.misses == 3 and not overlap(near_box.A, near_box.b, world.obstacles[1])
    # other settings: IRIS again
    iris_region(moved, obstacles, bounds, cache=cache, tolerance=0.05, **kw)
    assert cache.misses == 4


def region_sequence(dim, seed):
    """IRIS regions around several seeds of one random map, then Algorithm 2 on them (a ring):
    every array produced, in order."""
    from zeppelin_swarm.planning.intersection import distributed_intersection
    rng = np.random.default_rng(seed)
    world = random_world(rng, dim, 12)
    regions = [iris_region(free_seed(rng, world), world.obstacle_vertices, world.bounds,
                           sensing_radius=2.0) for _ in range(4)]
    ring = {i: [(i - 1) % 4] for i in range(4)}
    shared = distributed_intersection({i: (r.A, r.b) for i, r in enumerate(regions)}, ring, 3)
    return ([a for r in regions for a in (r.A, r.b, r.C, r.d)]
            + [a for i in range(4) for a in (shared[i].A, shared[i].b)])


@pytest.mark.parametrize('dim', [2, 3])
def test_regions_do_not_depend_on_earlier_solves(dim):
    """A result is a function of its inputs only: the same sequence run again after unrelated
    IRIS, ellipsoid and intersection solves (other sizes and data, which would change any
    solver or hint kept across calls) gives the same arrays bit for bit, with the memo of
    redundancy removal and without it."""
    from zeppelin_swarm.planning import intersection
    first = region_sequence(dim, 7)
    region_sequence(dim, 8)                                      # unrelated work in between
    rng = np.random.default_rng(9)
    for m in (3 * dim, 9, 17):                                   # bounded: the box rows first
        A = np.vstack([np.eye(dim), -np.eye(dim), rng.normal(size=(m - 2 * dim, dim))])
        MaxVolumeEllipsoid(dim).solve(*intersection.normalise(A, rng.uniform(0.5, 2.0, m)))
    again = region_sequence(dim, 7)
    intersection._MEMO.clear()
    region_sequence(dim, 8)
    fresh = region_sequence(dim, 7)
    assert len(first) == len(again) == len(fresh)
    for x, y, z in zip(first, again, fresh):
        assert x.shape == y.shape == z.shape and x.tobytes() == y.tobytes() == z.tobytes()
