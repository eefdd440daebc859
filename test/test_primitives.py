"""Jerk-limited boundary-state primitives (ruckig) as piecewise-constant-jerk leader trajectories."""
import numpy as np
import pytest

from zeppelin_swarm.planning.pso import TrajectoryPSO
from zeppelin_swarm.planning.primitives import (JerkTrajectory, PrimitiveGenerator,
                                                clamp_boundary_state, knot_states, sample_pieces,
                                                sample_positions)

V, A, J = 2.0, 2.0, 1.0
TOL = 1e-9


def _random_state(rng, dim, scale=1.0):
    return np.vstack([rng.uniform(-3, 3, dim), scale * rng.uniform(-V, V, dim),
                      scale * rng.uniform(-A, A, dim)])


@pytest.mark.parametrize('dim', [2, 3])
def test_limits_hold_and_boundary_states_are_hit(dim):
    rng = np.random.default_rng(dim)
    gen = PrimitiveGenerator(dim, V, A, J)
    for _ in range(40):
        start, target = _random_state(rng, dim, 0.5), _random_state(rng, dim)
        traj = gen.plan(start, target)
        vf, af, _ = clamp_boundary_state(target[1], target[2], V, A, J)
        np.testing.assert_allclose(traj.start, start, atol=1e-12)
        np.testing.assert_allclose(traj.end, np.vstack([target[0], vf, af]), atol=1e-7)
        p, v, a, j = traj.sample(np.linspace(0, traj.duration, 2001))
        assert np.all(np.abs(v) <= V + 1e-7)
        assert np.all(np.abs(a) <= A + 1e-7)
        assert np.all(np.abs(j) <= J + TOL)
        # matches ruckig's own sampling of the same trajectory
        for t in np.linspace(0, traj.duration, 7):
            ref = np.array(gen._traj.at_time(t)).reshape(3, dim)
            np.testing.assert_allclose(np.vstack(traj.sample([t])[:3])[:, :], ref, atol=1e-8)


def test_unreachable_boundary_states_are_clamped_not_raised():
    gen = PrimitiveGenerator(2, V, A, J)
    start = np.array([[0.0, 0.0], [5.0, -0.5], [3.0, 0.0]])            # beyond every limit
    target = np.array([[1.0, 1.0], [9.0, 0.0], [-7.0, 1.9]])
    traj = gen.plan(start, target)
    assert gen.clamped >= 2
    p, v, a, j = traj.sample(np.linspace(0, traj.duration, 3001))
    assert np.all(np.abs(v) <= V + 1e-7) and np.all(np.abs(a) <= A + 1e-7)
    assert np.all(np.abs(j) <= J + TOL)
    np.testing.assert_allclose(traj.end[0], target[0], atol=1e-7)
    # the clamped terminal (v, a) is one a jerk-limited motion can arrive with
    vf, af = traj.end[1], traj.end[2]
    assert np.all(np.abs(vf - af * np.abs(af) / (2 * J)) <= V + 1e-9)


def test_segments_are_model_18_and_sampling_integrates_it():
    """Sampling equals a fine Euler-free integration of (18) with the segment jerks."""
    gen = PrimitiveGenerator(2, V, A, J)
    traj = gen.plan([[0, 0], [0.3, -0.2], [0.1, 0.0]], [[2.0, -1.0], [0.0, 0.5], [0.0, 0.0]])
    state = traj.start.copy()
    t = 0.0
    for dur, jerk in traj.segments:
        n = 200
        h = dur / n
        for _ in range(n):                     # exact per step: polynomial of degree 3
            p, v, a = state
            state = np.array([p + v * h + a * h * h / 2 + jerk * h ** 3 / 6,
                              v + a * h + jerk * h * h / 2, a + jerk * h])
        t += dur
        np.testing.assert_allclose(state, np.vstack(traj.sample([t])[:3]), atol=1e-9)
    w = traj.leader_state(0.5)
    assert w.shape == (8,)


def test_batch_equals_single_and_after_is_a_tail():
    rng = np.random.default_rng(9)
    gen = PrimitiveGenerator(2, V, A, J)
    start = _random_state(rng, 2, 0.3)
    targets = np.array([_random_state(rng, 2) for _ in range(5)])
    s, d, j = gen.plan_batch(start, targets)
    knots, states = knot_states(np.broadcast_to(s, (5, 3, 2)), d, j)
    t = np.linspace(0, 6, 50)
    p, v, a, jj = sample_pieces(knots, states, j, t)
    pos, ends = sample_positions(s, d, j, t)              # the PSO's truncated-power form
    for n in range(5):
        single = gen.plan(start, targets[n])
        np.testing.assert_allclose(p[n].T, single.sample(t)[0], atol=1e-9)
        np.testing.assert_allclose(pos[n], single.sample(t)[0], atol=1e-9)
        np.testing.assert_allclose(ends[n], single.duration, atol=1e-12)
    tail = single.after(1.3)
    np.testing.assert_allclose(tail.sample([0.0, 0.7])[0], single.sample([1.3, 2.0])[0], atol=1e-12)
    np.testing.assert_allclose(tail.duration, single.duration - 1.3)
    merged = JerkTrajectory.from_axes(s, d[0], j[0])
    assert all(dur > 0 for dur, _ in merged.segments)


def test_batch_keeps_ruckigs_brake_phases_when_the_start_is_past_the_limits(monkeypatch):
    """A clamped start never needs one; an unclamped one (the clamp switched off here) makes
    ruckig brake into the limits first: plan_batch's pieces must carry that phase, i.e.
    sample where ruckig's own trajectory is."""
    import zeppelin_swarm.planning.primitives as prims
    monkeypatch.setattr(prims, 'clamp_boundary_state', lambda v, a, *_, **__: (v, a, False))
    gen = PrimitiveGenerator(2, V, A, J)
    start = np.array([[0.0, 0.0], [2.6, -0.3], [0.4, 0.0]])              # |v| > V: a brake
    targets = np.array([[[3.0, 1.0], [0.5, 0.0], [0.0, 0.0]],
                        [[-2.0, 2.0], [0.0, 1.4], [0.0, 0.0]]])
    s, d, j = gen.plan_batch(start, targets)
    assert np.all(d[:, 0, :2].sum(axis=1) > 0.1)
    inp = gen._inp
    for n, target in enumerate(targets):
        inp.current_position, inp.current_velocity, inp.current_acceleration = start.tolist()
        inp.target_position, inp.target_velocity, inp.target_acceleration = target.tolist()
        gen._otg.calculate(inp, gen._traj)
        times = np.linspace(0.0, gen._traj.duration, 9)
        ref = np.array([gen._traj.at_time(t)[0] for t in times])
        np.testing.assert_allclose(sample_positions(s, d[n:n + 1], j[n:n + 1], times)[0][0],
                                   ref, atol=1e-8)


@pytest.mark.parametrize('dim', [2, 3])
def test_brake_stops_every_axis_at_its_own_stop_distance(dim):
    """The brake is time-optimal per axis (not time-synchronised): from ``a = 0`` each axis
    stops where the PSO's stop-point formula says, at rest, within the limits."""
    rng = np.random.default_rng(30 + dim)
    gen = PrimitiveGenerator(dim, 0.6, 0.35, 0.22)
    pso = TrajectoryPSO(gen, None, rng)
    for _ in range(20):
        start = np.vstack([rng.uniform(-3, 3, dim), rng.uniform(-0.6, 0.6, dim), np.zeros(dim)])
        stop = gen.brake(start)
        np.testing.assert_allclose(stop.end[0], pso.stop_points(start[:1], start[1:2])[0],
                                   atol=1e-9)
        np.testing.assert_allclose(stop.end[1:], 0.0, atol=1e-9)
        dense = stop.sample(np.linspace(0.0, stop.duration, 300))
        assert np.all(np.abs(dense[2]) <= 0.35 + 1e-9) and np.all(np.abs(dense[3]) <= 0.22 + 1e-9)


def test_sample_positions_at_per_primitive_times():
    rng = np.random.default_rng(11)
    gen = PrimitiveGenerator(2, V, A, J)
    start = _random_state(rng, 2, 0.3)
    s, d, j = gen.plan_batch(start, np.array([_random_state(rng, 2) for _ in range(4)]))
    t = rng.uniform(0.0, 8.0, (4, 6))
    pos, _ = sample_positions(s, d, j, t)
    for n in range(4):
        np.testing.assert_allclose(pos[n], sample_positions(s, d[n:n + 1], j[n:n + 1], t[n])[0][0],
                                   atol=1e-12)


def test_with_stop_ends_at_rest_within_the_limits_and_least_gap_finds_the_closest_point():
    """with_stop: pieces that end moving are continued by the generator's brake, which ends at
    rest inside the limits; pieces at rest are kept as they are. least_gap: two committed
    motions compared from t0 on, each standing where it stopped after its end."""
    from zeppelin_swarm.planning.protocol import as_segments
    from zeppelin_swarm.planning.trajectories import least_gap, trajectory_of, with_stop
    gen = PrimitiveGenerator(2, 0.6, 0.35, 0.22)
    start = np.array([[0.0, 0.0], [0.5, 0.0], [0.0, 0.0]])
    pieces = as_segments([(1.0, np.zeros(2))])                    # cruise 0.5 m/s along x
    whole = with_stop(start, pieces, gen)
    traj = trajectory_of(start, whole)
    assert len(whole) > len(pieces)
    end = traj.end
    assert np.abs(end[1:]).max() < 1e-6
    p, v, a, j = traj.sample(np.linspace(0.0, traj.duration, 400))
    assert np.abs(v).max() <= 0.6 + 1e-9 and np.abs(a).max() <= 0.35 + 1e-9
    assert np.abs(j).max() <= 0.22 + 1e-9
    assert with_stop(end, (), gen) == ()
    # a peer standing 0.3 m beside the stop point: the least gap is there, after both ends
    peer = (0.0, trajectory_of(np.vstack([end[0] + [0.0, 0.3], np.zeros((2, 2))]), ()))
    gap, at = least_gap((0.0, traj), peer, 0.0)
    assert abs(gap - 0.3) < 1e-6 and at >= traj.duration - 0.05
