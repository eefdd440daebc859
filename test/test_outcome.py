"""The honest outcome (issue 11, item 1) on constructed trajectories: a target counts when the
agents' centroid is there, in order, and every safety figure comes from the agents' own states."""
import numpy as np
import pytest

from zeppelin_swarm.planning.world import World, box_vertices
from zeppelin_swarm.sim.outcome import (SwarmProgress, failure_line, failures, flight_outcome,
                                        swarm_reached)

WORLD = World([0.0, 0.0], [6.0, 4.0], [box_vertices([2.8, 0.0], [3.2, 1.5])])
TARGETS = np.array([[1.0, 3.0], [5.0, 3.0]])
OFFSETS = np.array([[-0.3, -0.3], [0.3, -0.3], [0.3, 0.3], [-0.3, 0.3]])
LIMITS = (2.0, 2.0, 1.0)


def straight(a, b, n):
    """n samples from a to b, (n, 2)."""
    return a + (b - a) * np.linspace(0.0, 1.0, n)[:, None]


def flight(centre, offsets=OFFSETS, dt=0.1):
    """Agents at ``centre`` (T, 2) plus ``offsets``; velocities by differences, a and j zero."""
    P = centre[:, None, :] + offsets[None]
    V = np.gradient(P, dt, axis=0)
    t = dt * np.arange(len(centre))
    return t, P, V, np.zeros_like(P), np.zeros_like(P)


def outcome(t, P, V, A, J, **kw):
    args = dict(targets=TARGETS, target_radius=0.2, tolerance=0.05, agent_radius=0.1,
                world=WORLD, limits=LIMITS)
    args.update(kw)
    return flight_outcome(t, P, V, A, J, **args)


def route():
    start = np.array([1.0, 1.0])
    return np.vstack([straight(start, TARGETS[0], 30), straight(TARGETS[0], TARGETS[1], 60)])


def test_a_swarm_that_flies_the_route_reaches_every_target_in_order():
    t, P, V, A, J = flight(route())
    out = outcome(t, P, V, A, J, leader_reached=[2.7, 8.8])
    assert out['reached_all_targets'] and out['safe'] and out['complete']
    at = [tg['swarm_at_s'] for tg in out['targets']]
    assert at[0] < at[1]
    # the first sample within target_radius + tolerance of each target
    c = P.mean(axis=1)
    for k, tg in enumerate(out['targets']):
        n = int(round(tg['swarm_at_s'] / 0.1))
        assert np.linalg.norm(c[n] - TARGETS[k]) <= 0.25
        assert np.linalg.norm(c[n - 1] - TARGETS[k]) > 0.25
    assert out['mission_time_s'] == at[1]
    assert [tg['leader_at_s'] for tg in out['targets']] == [2.7, 8.8]
    assert failures(out) == [] and failure_line(out) is None


def test_the_leader_reaching_a_target_while_the_agents_are_held_elsewhere_is_missed():
    """The case of the issue: the virtual leader flies on to the target, the agents stay held
    at a corridor mouth 1 m short of it; the leader's times are reported, the target missed."""
    c = route()
    c[70:] = c[70]                               # agents stop ~1.3 m before the second target
    assert np.linalg.norm(c[70] - TARGETS[1]) > 1.0
    t, P, V, A, J = flight(c)
    out = outcome(t, P, V, A, J, leader_reached=[2.7, 8.8])
    assert out['safe'] and not out['reached_all_targets'] and not out['complete']
    assert out['targets'][0]['reached'] and not out['targets'][1]['reached']
    assert out['targets'][1]['leader_at_s'] == 8.8 and out['targets'][1]['swarm_at_s'] is None
    assert out['mission_time_s'] is None
    line = failure_line(out, 'zeppelin-swarm mission')
    assert '\n' not in line and 'target 1' in line and 'virtual leader reached it' in line


def test_targets_count_only_in_order():
    """The centroid passes target 1 before target 0, and never comes back: target 1 is missed."""
    c = np.vstack([straight(np.array([1.0, 1.0]), TARGETS[1], 40),
                   straight(TARGETS[1], TARGETS[0], 40)])
    assert swarm_reached(0.1 * np.arange(len(c)), c, TARGETS, 0.25)[1] is None
    assert swarm_reached(0.1 * np.arange(len(c)), c, TARGETS[::-1], 0.25)[1] is not None


@pytest.mark.parametrize('seed', [11, 12, 13])
def test_progress_sample_by_sample_is_the_judgement_of_the_whole_flight(seed):
    """A flight in progress (SwarmProgress, what ends a flight) and the recording scored
    afterwards (swarm_reached) agree at every sample: random walks past random targets, some
    samples reaching two targets at once."""
    rng = np.random.default_rng(seed)
    c = np.cumsum(rng.normal(0.0, 0.15, (400, 2)), axis=0)
    targets = c[np.sort(rng.choice(400, 4, replace=False))] + rng.normal(0.0, 0.1, (4, 2))
    targets[2] = targets[1]                     # reached at the sample that reaches target 1
    t = 0.1 * np.arange(len(c))
    progress = SwarmProgress(targets, 0.3)
    for n in range(len(c)):
        progress.update(t[n], c[n])
        whole = swarm_reached(t[:n + 1], c[:n + 1], targets, 0.3)
        assert progress.reached == [x for x in whole if x is not None], n
        assert progress.done == (None not in whole)
    assert len(progress.reached) >= 3


def test_the_radius_includes_the_tracking_tolerance():
    c = np.vstack([straight(np.array([1.0, 1.0]), TARGETS[0] - [0.0, 0.23], 30)])
    t = 0.1 * np.arange(len(c))
    assert swarm_reached(t, c, TARGETS[:1], 0.2) == [None]
    assert swarm_reached(t, c, TARGETS[:1], 0.2 + 0.05)[0] == pytest.approx(t[-1])


@pytest.mark.parametrize('offsets, key', [
    (np.array([[-0.3, 0.0], [-0.1, 0.0], [0.1, 0.0], [0.3, 0.0]]) * 0.45, 'separation'),
    (OFFSETS * 0.0 + [[0.0, 0.0], [0.0, 0.5], [0.0, 1.0], [0.0, 1.5]], None)])
def test_separation_is_the_least_centre_distance_against_2r(offsets, key):
    t, P, V, A, J = flight(route(), offsets)
    out = outcome(t, P, V, A, J)
    gaps = [np.linalg.norm(P[:, i] - P[:, j], axis=1).min() for i in range(4) for j in range(i)]
    assert out['separation']['value'] == pytest.approx(min(gaps))
    assert out['separation']['ok'] == (min(gaps) >= 0.2)
    assert (key in ' '.join(failures(out))) if key else out['separation']['ok']


def test_clearance_is_of_the_agent_disc_and_an_agent_in_a_wall_fails():
    c = np.vstack([straight(np.array([1.0, 1.0]), np.array([5.0, 1.0]), 60)])   # through the box
    t, P, V, A, J = flight(c, OFFSETS[:1] * 0)
    out = outcome(t, P, V, A, J, targets=np.array([[5.0, 1.0]]))
    assert out['reached_all_targets'] and not out['safe'] and not out['complete']
    assert out['clearance']['value'] == pytest.approx(-0.2 - 0.1, abs=0.04)
    assert 'obstacle clearance' in failure_line(out)
    # 0.12 m from the box face: centre clearance 0.12, the disc's 0.02 m, ok
    c2 = np.vstack([straight(np.array([1.0, 1.0]), np.array([2.68, 1.0]), 20)])
    t, P, V, A, J = flight(c2, OFFSETS[:1] * 0)
    out = outcome(t, P, V, A, J, targets=np.array([[2.68, 1.0]]))
    assert out['clearance']['value'] == pytest.approx(0.02) and out['complete']


def test_limits_are_checked_per_axis_on_the_agents_states():
    t, P, V, A, J = flight(route())
    A[10, 2, 0] = 2.5
    J[20, 1, 1] = -1.2
    out = outcome(t, P, V, A, J)
    assert not out['accel']['ok'] and out['accel']['value'] == 2.5
    assert not out['jerk']['ok'] and out['jerk']['value'] == pytest.approx(1.2)
    assert out['speed']['ok']
    assert 'a_max' in failure_line(out) and 'j_max' in failure_line(out)


def test_leaving_the_area_fails():
    c = np.vstack([straight(np.array([1.0, 1.0]), np.array([1.0, 0.05]), 20)])
    t, P, V, A, J = flight(c, OFFSETS[:1] * 0)
    out = outcome(t, P, V, A, J, targets=np.array([[1.0, 0.05]]))
    assert out['area']['value'] == pytest.approx(-0.05) and not out['safe']


def test_mission_metrics_judge_the_agents_not_the_leader():
    """``zeppelin-swarm mission``'s metrics (also those of plot and swarm, from a recording):
    a leader that enters every target's radius while the agents stay at the start is a mission
    with no target reached, and the leader's times are kept apart."""
    from zeppelin_swarm.scenario.mission import load_mission
    from zeppelin_swarm.sim.mission import mission_metrics
    sc = load_mission('config/scenarios/paper_scenario1.yaml')
    T, N, D = 50, len(sc.ids), sc.dimension
    P = np.broadcast_to(sc.starts, (T, N, D))
    zeros = np.zeros_like(P)
    log = dict(t=list(0.1 * np.arange(T)), p=list(P), v=list(zeros), a=list(zeros),
               j=list(zeros), leader=list(np.linspace(sc.targets[0], sc.targets[-1], T)),
               cycle_ms=[1.0], timeline=[])
    leader = [1.0 + k for k in range(len(sc.targets))]
    m = mission_metrics(sc, log, leader, 0, 0, 5.0, 1.0)
    assert m['leader_reached_at_s'] == leader
    assert not m['reached_all_targets'] and m['targets_reached_at_s'] == []
    assert m['mission_time_s'] is None and m['outcome']['safe']
