"""PSO-MPC over jerk-limited primitives: constraints (23)-(25) and the Fig. 1 claim."""
import numpy as np
import pytest

from zeppelin_swarm.planning.navigation import NavigationFunction
from zeppelin_swarm.planning.primitives import PrimitiveGenerator
from zeppelin_swarm.planning.pso import TrajectoryPSO, distance_to
from zeppelin_swarm.planning.world import World, box_vertices

V, A, J = 2.0, 2.0, 1.0

# A U-shaped obstacle open towards the start, the goal behind its bottom (Fig. 1).
U_MAP = World([0, 0], [6, 5], [box_vertices([2.5, 3.3], [4.0, 3.5]),
                               box_vertices([2.5, 1.5], [4.0, 1.7]),
                               box_vertices([3.8, 1.5], [4.0, 3.5])])
GOAL = np.array([5.2, 2.5])


def _planner(world, seed=0, **kw):
    return TrajectoryPSO(PrimitiveGenerator(world.dimension, V, A, J), world,
                      np.random.default_rng(seed), **kw)


def _fly(planner, progress, start, goal, cycles, dt=0.25, peers_fn=None, region=None):
    """Receding horizon: plan, fly dt of the plan, replan. Returns the visited samples."""
    s = np.vstack([start, np.zeros((2, len(start)))])
    visited = [s[0]]
    for _ in range(cycles):
        res = planner.plan(s, progress, region=region)
        p, v, a, j = res.trajectory.sample(np.linspace(0, dt, 11))
        visited += list(p[1:])
        s = np.vstack([p[-1], v[-1], a[-1]])
        if np.linalg.norm(s[0] - goal) < 0.2:
            break
    return np.array(visited), res


def test_fig1_navigation_function_escapes_the_u_distance_cost_does_not():
    res = 0.05
    nf = NavigationFunction(U_MAP.rasterise(res), res, U_MAP.lo, GOAL, inflate=0.1)
    start = np.array([3.0, 2.5])
    with_nf, _ = _fly(_planner(U_MAP), nf.value, start, GOAL, cycles=60)
    plain, _ = _fly(_planner(U_MAP), distance_to(GOAL), start, GOAL, cycles=60)
    assert np.linalg.norm(with_nf[-1] - GOAL) < 0.2
    assert U_MAP.clearance(with_nf).min() >= 0.1 - 1e-9
    # plain distance: stuck at the local minimum inside the U (never reaches the goal)
    assert np.linalg.norm(plain[-1] - GOAL) > 1.0
    assert plain[-1][0] < 3.8


def test_samples_respect_region_obstacles_and_peers():
    world = World([0, 0], [6, 5], [box_vertices([2.0, 2.0], [2.6, 2.6])])
    planner = _planner(world, seed=1)
    start = np.array([[1.0, 1.0], [0.5, 0.5], [0.0, 0.0]])
    region = (np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]]),
              np.array([1.9, 3.0, -0.5, -0.5]))
    peer = np.column_stack([np.full(len(planner.times), 1.6), np.linspace(0.6, 2.6, len(planner.times))])
    result = planner.plan(start, distance_to([5.0, 4.0]), region=region, peers=[peer])
    assert result.feasible and result.violation == 0.0
    p, v, a, j = result.trajectory.sample(planner.times)
    A_, b_ = region
    assert np.all(p @ A_.T <= b_ - 0.1 + 1e-9)
    assert np.all(world.clearance(p) >= 0.1)
    assert np.all(np.linalg.norm(p - peer, axis=1) >= 0.2)
    dense = result.trajectory.sample(np.linspace(0, result.trajectory.duration, 500))
    assert np.all(np.abs(dense[1]) <= V + 1e-7) and np.all(np.abs(dense[2]) <= A + 1e-7)
    assert np.all(np.abs(dense[3]) <= J + 1e-9)


def test_infeasible_is_reported_and_seeded_runs_repeat():
    world = World([0, 0], [6, 5], [box_vertices([0.0, 0.0], [6.0, 0.5])])
    start = np.array([[3.0, 0.55], [0.0, -1.5], [0.0, 0.0]])      # too close, moving in
    r1 = _planner(world, seed=4).plan(start, distance_to([3.0, 4.0]))
    r2 = _planner(world, seed=4).plan(start, distance_to([3.0, 4.0]))
    assert not r1.feasible and r1.violation > 0
    np.testing.assert_array_equal(r1.terminal, r2.terminal)
    assert r1.cost == r2.cost


def test_warm_start_never_worse():
    nf = NavigationFunction(U_MAP.rasterise(0.05), 0.05, U_MAP.lo, GOAL, inflate=0.1)
    start = np.array([[1.0, 4.0], [0.3, 0.0], [0.0, 0.0]])
    planner = _planner(U_MAP, seed=2)
    first = planner.plan(start, nf.value)
    again = planner.plan(start, nf.value)           # warm: last best is one particle
    assert again.cost <= first.cost + 1e-12


def test_rng_is_required():
    with pytest.raises(TypeError):
        TrajectoryPSO(PrimitiveGenerator(2, V, A, J), U_MAP, rng=0)


def test_batch_evaluation_keeps_particles_apart():
    """All particles are evaluated in one batch; each one's violation, and a feasible one's
    cost, are the ones it gets alone (region with slots, peers and a track all active). An
    unreachable sample's stand-in cost-to-go is relative to the batch, so only violations are
    compared for infeasible particles."""
    world = World([0, 0], [6, 5], [box_vertices([2.0, 2.0], [2.6, 2.6])])
    planner = _planner(world, seed=5)
    nf = NavigationFunction(world.rasterise(0.05), 0.05, world.lo, [5.0, 4.0], inflate=0.1)
    start = np.array([[1.0, 1.0], [0.4, 0.2], [0.1, 0.0]])
    lo, hi = planner._bounds(start)
    x = lo + np.random.default_rng(0).random((12, lo.size)) * (hi - lo)
    x[:3] = [[1.6, 1.0, 0.0, 0.0], [1.8, 1.4, 0.0, 0.0], [1.4, 1.6, 0.1, 0.1]]  # to rest nearby
    T = len(planner.times)
    region = (np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0], [0.6, 0.8]]),
              np.array([2.5, 2.8, -0.3, -0.3, 2.9]))
    slots = (np.tile([[0.0, 0.0], [0.3, 0.0], [0.0, 0.3]], (T, 1, 1)), np.zeros((2, 2)))
    peers = [np.column_stack([np.linspace(2.0, 1.0, T), np.full(T, 1.2)])] * 2
    track = np.column_stack([np.linspace(1.2, 2.0, T), np.linspace(1.1, 1.8, T)])
    args = (nf.value, region, peers, slots, track)
    cost, viol = planner.evaluate(start, x, *args)
    assert 0 < np.count_nonzero(viol) < len(x)               # both kinds in the batch
    for n in range(len(x)):
        c1, v1 = planner.evaluate(start, x[n:n + 1], *args)
        np.testing.assert_allclose(v1[0], viol[n], rtol=1e-12, atol=1e-12)
        if viol[n] == 0:
            np.testing.assert_allclose(c1[0], cost[n], rtol=1e-12)


def test_a_start_inside_the_margin_may_move_out_never_below_min_radius():
    """A formation at rest whose slots are 0.12 m from a region face, with a 0.15 m margin:
    without ``min_radius`` every plan breaks the margin at its first samples (infeasible, the
    leader would hold for ever); with ``min_radius`` = 0.1 the plan is feasible, no slot gets
    closer to that face than the start did, and the other faces keep the full margin."""
    world = World([0, 0], [6, 5], [])
    region = (np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]]),
              np.array([2.0, 4.0, -0.5, -0.5]))
    offsets = np.array([[-0.3, -0.3], [0.3, -0.3], [0.3, 0.3], [-0.3, 0.3]])
    start = np.array([[2.0 - 0.3 - 0.12, 2.0], [0.0, 0.0], [0.0, 0.0]])
    T = 20
    slots = (np.broadcast_to(offsets, (T, 4, 2)), offsets)
    A_, b_ = region
    for goal in ([1.0, 3.5], [5.0, 2.0]):           # away from the near face, and into it
        strict = _planner(world, seed=3, samples=T, agent_radius=0.15).plan(
            start, distance_to(goal), region=region, slots=slots)
        assert not strict.feasible
        relaxed_planner = _planner(world, seed=3, samples=T, agent_radius=0.15, min_radius=0.1)
        relaxed = relaxed_planner.plan(start, distance_to(goal), region=region, slots=slots)
        assert relaxed.feasible
        p = relaxed.trajectory.sample(relaxed_planner.times)[0]
        pts = (p[:, None, :] + offsets).reshape(-1, 2)
        gap = b_ - pts @ A_.T                      # unit normals: distances to the faces
        assert gap[:, 0].min() >= 0.12 - 1e-5      # the near face: no closer than the start
        assert gap[:, 1:].min() >= 0.15 - 1e-9     # the others: the full margin
    with pytest.raises(ValueError, match='min_radius'):
        _planner(world, agent_radius=0.1, min_radius=0.2)


def test_a_plan_flown_to_rest_keeps_its_slots_in_the_region():
    """Recursive feasibility, the leader fallback's premise: a feasible plan is checked up to
    its terminal state (primitives last longer than the horizon) and its stop point, so the
    plan flown to its end and then braked to rest keeps every slot ``agent_radius`` inside the
    region (up to the sagitta between checked samples). Starts at speed along a corridor of
    boxes, goal beyond its end: the primitives that aim past the region must be refused."""
    world = World([0, 0], [8, 5], [])
    gen = PrimitiveGenerator(2, 0.6, 0.35, 0.22)
    offsets = np.array([[-0.3, -0.3], [0.3, -0.3], [0.3, 0.3], [-0.3, 0.3]])
    region = (np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0], [1.0, 1.0]]),
              np.array([4.0, 2.6, -0.2, -0.4, 5.8]))
    A_, b_ = region
    r, checked = 0.15, 0
    for seed in range(12):
        rng = np.random.default_rng(seed)
        start = np.array([[rng.uniform(1.0, 2.2), rng.uniform(1.0, 1.6)],
                          [rng.uniform(0.3, 0.6), rng.uniform(-0.2, 0.4)], [0.0, 0.0]])
        planner = TrajectoryPSO(gen, world, rng, agent_radius=r, samples=10)
        slots = (np.broadcast_to(offsets, (len(planner.times), 4, 2)), offsets)
        res = planner.plan(start, distance_to([7.5, 4.5]), region=region, slots=slots)
        if not res.feasible:
            continue
        checked += 1
        plan = res.trajectory
        rest = gen.brake(plan.end)
        path = np.vstack([plan.sample(np.linspace(0.0, plan.duration, 400))[0],
                          rest.sample(np.linspace(0.0, rest.duration, 200))[0]])
        pts = (path[:, None, :] + offsets[None]).reshape(-1, 2)
        assert np.all(pts @ A_.T <= b_ - r + 0.02), seed
    assert checked >= 6


def test_cost_and_violation_are_their_definitions():
    """The compiled evaluation against (21)-(25) written out, each particle on its own
    trajectory (``gen.plan`` sampled, not the batch form). Violation: the slots at the
    horizon's samples, at the tail samples past the horizon (the last sample when the
    primitive ends within it) and at the stop point (where the brake from the end state comes
    to rest), each outside ``A x <= b - r`` by the largest face excess; the area bounds of
    the samples; how much closer than ``separation`` they come to a peer's (25). Cost: the
    cost-to-go at the end and its mean over the samples with the distance to the track, the
    integral of |j|^2 and the duration, weighted, plus the penalty where infeasible."""
    world = World([0, 0], [6, 5], [])
    planner = _planner(world, seed=8, agent_radius=0.12, samples=10, tail_samples=4)
    rng = np.random.default_rng(21)
    region = (np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0], [0.6, 0.8]]),
              np.array([3.2, 3.0, -0.4, -0.3, 3.6]))
    T, r = len(planner.times), planner.agent_radius
    along = rng.uniform(-0.3, 0.3, (T, 3, 2))                 # slots that move along the horizon
    at_stop = rng.uniform(-0.3, 0.3, (4, 2))
    start = np.array([[1.5, 1.2], [0.5, -0.3], [0.2, 0.1]])
    lo, hi = planner._bounds(start)
    x = lo + rng.random((16, lo.size)) * (hi - lo)
    x[:4] = [[1.9, 1.1, 0.0, 0.0], [2.1, 1.3, 0.0, 0.0], [2.0, 1.0, 0.1, 0.0],
             [2.2, 1.4, 0.0, 0.1]]                         # near the start, slowing down
    goal = np.array([5.0, 4.0])
    peers = [np.column_stack([np.linspace(2.6, 1.6, T), np.linspace(1.0, 1.5, T)])]
    track = np.column_stack([np.linspace(1.6, 2.4, T), np.linspace(1.2, 1.6, T)])
    cost, viol = planner.evaluate(start, x, distance_to(goal), region=region, peers=peers,
                                  slots=(along, at_stop), track=track)
    A_, b_ = region
    w_end, w_path, w_jerk, w_time = planner.w

    def outside(points):
        return np.maximum((points @ A_.T - (b_ - r)).max(axis=1), 0.0).sum()

    assert np.count_nonzero(viol) > 4 and np.count_nonzero(viol == 0) > 0, viol
    for n in range(len(x)):
        traj = planner.gen.plan(start, planner._targets(x[n:n + 1])[0])
        pos = traj.sample(planner.times)[0]
        past = max(traj.duration - planner.horizon, 0.0)
        tail = (traj.sample(planner.horizon + past * planner._tail)[0] if past > 0
                else np.repeat(pos[-1:], len(planner._tail), axis=0))
        stop = planner.gen.brake(traj.end).end[0]
        gap = np.linalg.norm(pos - peers[0], axis=1)
        expected = (outside((pos[:, None] + along).reshape(-1, 2))
                    + outside((np.vstack([tail, stop])[:, None] + at_stop).reshape(-1, 2))
                    + np.maximum(np.maximum(world.lo + r - pos, pos - world.hi + r), 0).sum()
                    + np.maximum(planner.separation - gap, 0.0).sum())
        np.testing.assert_allclose(viol[n], expected, rtol=1e-9, atol=1e-9)
        effort = sum(d * float(j @ j) for d, j in traj.segments)
        togo = np.linalg.norm(pos - goal, axis=1) + np.linalg.norm(pos - track, axis=1)
        value = (w_end * np.linalg.norm(traj.end[0] - goal) + w_path * togo.mean()
                 + w_jerk * effort + w_time * traj.duration
                 + (1e3 + 10.0 * expected if expected > 0 else 0.0))
        np.testing.assert_allclose(cost[n], value, rtol=1e-9)


def test_a_stop_at_an_exact_point_ends_there_at_rest_when_it_keeps_every_constraint():
    """``plan(at_rest=True, exact=goal)``: a receding-horizon stop at a slot, flown cycle by
    cycle from the plan's own state, ends on the slot at rest (to 1e-9 m) from seeded random
    starts moving up to 0.4 m/s; the search alone ends centimetres off it. When a peer sits on
    the point, the exact stop breaks (25) and the search runs instead (a feasible plan that
    keeps the peer's distance)."""
    world = World([0, 0], [6, 5], [])
    rng = np.random.default_rng(1224)
    for _ in range(4):
        goal = rng.uniform([2.0, 1.5], [4.0, 3.5])
        s = np.vstack([goal + rng.uniform(-0.5, 0.5, 2), rng.uniform(-0.4, 0.4, 2),
                       np.zeros(2)])
        exact, search = _planner(world, seed=3), _planner(world, seed=3)
        for _ in range(12):                    # 4 Hz, 3 s: the plan's state 0.25 s on
            res = exact.plan(s, distance_to(goal), at_rest=True, exact=goal)
            p, v, a, _ = res.trajectory.sample([0.25])
            s = np.vstack([p[0], v[0], a[0]])
        end = res.trajectory.end
        assert res.feasible and np.abs(end[0] - goal).max() < 1e-9
        assert np.abs(end[1:]).max() < 1e-9
        off = search.plan(np.vstack([goal + 0.3, np.zeros((2, 2))]), distance_to(goal),
                          at_rest=True)
        assert np.linalg.norm(off.trajectory.end[0] - goal) > 1e-6
    goal = np.array([3.0, 2.5])
    planner = _planner(world, seed=4)
    peer = np.tile(goal, (len(planner.times), 1))
    start = np.vstack([goal - [0.6, 0.0], np.zeros((2, 2))])
    res = planner.plan(start, distance_to(goal), peers=[peer], at_rest=True, exact=goal)
    assert res.feasible
    assert np.linalg.norm(res.trajectory.sample(planner.times)[0] - peer, axis=1).min() >= \
        planner.separation - 1e-9
