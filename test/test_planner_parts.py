"""What the planner node shows and records, as plain data (agent.display, agent.cycle_log):
region outlines on the regions' faces, slots on the agreed leader, one log line per change."""
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from test_cycle import FORMS, fly, make
from zeppelin_swarm.agent.cycle_log import CycleLog
from zeppelin_swarm.agent.display import leader_path, plan_path, planning_shapes
from zeppelin_swarm.agent.ops import CommandLossBrake
from zeppelin_swarm.agent.planning import _no_closer
from zeppelin_swarm.agent.tracking import planner_bounds
from zeppelin_swarm.agent.targets import leader_position
from zeppelin_swarm.planning.protocol import Mode, as_segments
from zeppelin_swarm.planning.trajectories import trajectory_of

ROOT = Path(__file__).resolve().parents[1]


def test_marker_shapes_outline_the_regions_and_put_the_slots_on_the_leader():
    planners, _ = make()
    fly(planners, 2)
    ap = planners[2]
    out = ap.outcome
    t0 = out.t0
    shapes = {s.name: s for s in planning_shapes(out, ap.leader, FORMS, ap.formation, t0,
                                                  [[10.0, 0.0]], 0.1, 2)}
    assert set(shapes) == {'common_region', 'own_region', 'slots', 'targets'}
    for name, poly in (('common_region', out.common), ('own_region', out.region)):
        line = shapes[name].points
        np.testing.assert_array_equal(line[0], line[-1])            # closed
        slack = poly.b[None] - line @ poly.A.T                        # (k, m)
        assert slack.min() >= -1e-9                                   # inside every face
        assert (np.sort(np.abs(slack), axis=1)[:, 1] < 1e-9).all()   # a vertex: 2 faces meet
    np.testing.assert_allclose(shapes['slots'].points,
                               leader_position(ap.leader, t0) + FORMS['square'].offsets)
    assert shapes['slots'].scale == 0.2
    # paths over the horizon start where the plan and the leader are
    times, pts = plan_path(out.plan, 1.0, 5)
    np.testing.assert_allclose(pts[0], out.plan.start[0])
    assert times[0] == out.plan.start_time and times[-1] == out.plan.start_time + 1.0
    times, pts = leader_path(ap.leader, t0, 1.0, 5)
    t_l, w, segs = ap.leader
    np.testing.assert_allclose(pts, trajectory_of(w, segs).sample(times - t_l)[0])


def _machine(cycle, hold=None, lost=(), dead=(), stopped=False, mode=Mode.FORMATION,
             unheard=()):
    return SimpleNamespace(
        outcome=SimpleNamespace(cycle=cycle, hold_reason=hold, stopped=stopped,
                                agreed=SimpleNamespace(agent_id=1, cost=2.0)),
        liveness=SimpleNamespace(lost=frozenset(lost) | frozenset(unheard),
                                 dead=frozenset(dead), unheard=frozenset(unheard)),
        run=SimpleNamespace(timings={'iris_ms': 1.0, 'proposal_ms': 5.0, 'decide_ms': 1.0}),
        mode=mode, formation='square', joining=False)


def test_the_cycle_log_reports_each_change_once():
    log = CycleLog(SimpleNamespace(peer_timeout=1.0, peer_dead=3.0))
    steps = [_machine(0), _machine(1, hold='no region', mode=Mode.HOLD),
             _machine(2, hold='no region', mode=Mode.HOLD), _machine(3),
             _machine(4, lost={3}, stopped=True), _machine(5),
             _machine(6, lost={3}, dead={3}, stopped=True),
             _machine(7, lost={3}, dead={3}, stopped=True),
             _machine(8, lost={3}, dead={3}, unheard={2}, stopped=True)]
    said = []
    for m in steps:
        log.started(m.outcome.cycle, 0.5)
        log.round_closed(0, 2.0, {4} if m.outcome.cycle == 2 else set())
        said.append(log.decided(m, 100.0, 0))
    assert said[0] == [] and said[2] == [] and said[7] == []
    assert said[1] == [('warn', 'cycle 1: HOLD, no region')]
    assert said[3] == [('info', 'cycle 3: formation again')]
    assert [lv for lv, _ in said[4]] == ['warn'] and 'peer(s) [3] lost' in said[4][0][1]
    assert [lv for lv, _ in said[5]] == ['info'] and 'heard again' in said[5][0][1]
    assert [lv for lv, _ in said[6]] == ['warn', 'error'] and 'land it' in said[6][1][1]
    # a peer not heard since the start is named as such, not as lost after the timeout
    assert [lv for lv, _ in said[8]] == ['warn'] and 'peer(s) [2] not heard since' in said[8][0][1]
    assert log.counts['cycles'] == 9 and log.counts['stopped'] == 4
    assert log.counts['left_out'] == 1 and log.records[2]['left_out'] == [[0, [4]]]
    assert [r.get('hold_reason') for r in log.records[:3]] == [None, 'no region', 'no region']
    # the proposal estimate: the median of the last ones (5 ms) against the time left
    assert not log.proposal_too_late(0.006) and log.proposal_too_late(0.004)


def test_a_missed_cycle_is_recorded_and_counted():
    log = CycleLog(SimpleNamespace(peer_timeout=1.0, peer_dead=3.0))
    log.started(9, 0.0)
    log.missed(_machine(9), 3, 1)
    assert log.counts['deadline_misses'] == 1
    assert log.records[-1]['miss'] and log.records[-1]['round'] == 3


def test_a_vehicle_without_commands_brakes_to_rest_within_the_leader_limits():
    """CommandLossBrake (the plant's failsafe): from the state at the loss, continuous in p, v,
    a, every axis within v, a, j of the limits, and at rest where the brake ends."""
    limits = (0.6, 0.35, 0.22)
    fs = CommandLossBrake(limits, 2)
    start = np.array([[1.0, 2.0], [0.5, -0.3], [0.2, 0.1]])
    fs.begin(10.0, start)
    t = 10.0 + np.arange(0, 8001) * 1e-3
    p, v, a = (np.array(x) for x in zip(*[fs.state(x) for x in t]))
    assert np.allclose(p[0], start[0]) and np.allclose(v[0], start[1])
    assert np.allclose(a[0], start[2])
    assert np.abs(v).max() <= limits[0] + 1e-9 and np.abs(a).max() <= limits[1] + 1e-9
    jerk = np.diff(a, axis=0) / 1e-3
    assert np.abs(jerk).max() <= limits[2] * (1 + 1e-6)
    assert np.all(v[-1] == 0) and np.all(a[-1] == 0)
    assert np.abs(np.diff(p[-100:], axis=0)).max() == 0.0     # at rest, not creeping
    # the newest command is flown for its hold (0.05 s) only, and never past the timeout
    assert fs.flies(0.04, 0.25) and not fs.flies(0.06, 0.25) and not fs.flies(0.04, 0.03)


def test_the_way_back_keeps_no_closer_to_a_peer_than_now():
    """_no_closer: a peer already closer than the (25) separation is moved away by the
    shortfall, so every point at least as far from the peer as the agent now satisfies (25)
    against the moved samples, and no point closer does."""
    p0, q0, sep = np.array([0.0, 0.0]), np.array([0.2, 0.0]), 0.27
    moved = _no_closer(p0, q0[None], q0, sep)[0]
    rng = np.random.default_rng(1)
    pts = rng.uniform(-1, 1, (5000, 2))
    ok = np.linalg.norm(pts - moved, axis=1) >= sep
    assert not ok[np.linalg.norm(pts - q0, axis=1) < 0.2].any()   # never closer than now
    assert ok[np.linalg.norm(pts - q0, axis=1) >= 0.2 + 2 * (sep - 0.2)].all()
    far = np.array([1.0, 0.0])                                    # far enough: unchanged
    assert np.array_equal(_no_closer(p0, far[None], far, sep), far[None])


def test_a_planner_that_starts_within_the_grace_starts_with_its_peers_not_as_a_joiner():
    """RestartWatch: the first peer plan heard of cycle c; a planner whose first cycle is at
    most ``grace`` cycles later starts with the swarm (its machine holds the start, which the
    swarm has barely left); one later than that joins (CycleMachine.join)."""
    from zeppelin_swarm.agent.planning import RestartWatch
    for grace in (0, 4):
        watch = RestartWatch(1, [1, 2, 3], grace)
        assert not watch.flying(70)                   # nothing heard: a start together
        watch.plan_heard(69)
        watch.plan_heard(60)                          # only the first plan heard counts
        for first in range(66, 80):
            assert watch.flying(first) == (first > 69 + grace), (grace, first)
        machine = SimpleNamespace(joined=0, target=0,
                                  join=lambda: setattr(machine, 'joined', machine.joined + 1))
        planning = SimpleNamespace(machine=machine, nf=SimpleNamespace(set_target=print))
        targets = SimpleNamespace(skip_to=lambda k, f: None)
        watch.cycle_starts(planning, 69 + grace, True, targets)
        assert machine.joined == 0
        watch.cycle_starts(planning, 70 + grace, True, targets)
        assert machine.joined == 1
    # a mission's watch: peer_timeout in cycles (1 s at 4 Hz: 4), none when it is off
    from dataclasses import replace
    from zeppelin_swarm.scenario.mission import load_mission
    sc = load_mission(ROOT / 'config/scenarios/paper_scenario1.yaml')
    assert (sc.peer_timeout, sc.planner_rate) == (1.0, 4.0)
    assert RestartWatch.of(1, sc).grace == 4
    assert RestartWatch.of(1, replace(sc, peer_timeout=float('inf'))).grace == 0


def test_a_planner_that_hears_a_peer_away_from_its_start_joins_however_recent_the_plan():
    """A planner restarted in a second hears plans only a cycle or two before its first: by
    their cycle it would start as if with the swarm (seen as 12 processes: the new planner
    flew at target 0 while its peers were at target 2). A peer plan that starts farther from
    that peer's start than the leader flies from rest in the grace time plus the room kept
    for the tracking error says the swarm has left: it joins. Plans near the starts do not."""
    from zeppelin_swarm.agent.planning import RestartWatch
    from zeppelin_swarm.scenario.mission import load_mission
    sc = load_mission(ROOT / 'config/scenarios/paper_scenario1.yaml')
    watch = RestartWatch.of(1, sc)
    b = planner_bounds(sc)
    assert watch.moved == pytest.approx(b.leader_limits[2] / 6 + b.own)   # 1 s of grace
    home = dict(zip(sc.ids, sc.starts))
    watch.plan_heard(115, 2, home[2] + [0.5 * watch.moved, 0.0])
    assert not watch.flying(116)
    watch.plan_heard(116, 3, home[3] + [0.0, 1.01 * watch.moved])
    assert watch.flying(116) and watch.peer_cycle == 115


def test_a_stale_report_is_news_and_a_vehicle_without_telemetry_is_taken_at_rest():
    """What the planner node reads of its vehicle's ``state`` when its link is lost: the bridge
    keeps sending the last measurement, stale and stamped with its time. ``Latest.fresh`` (by
    the stamp) says old; ``Latest.heard`` (by the arrival) says it came, so the planner plans
    its hold from it rather than skipping the cycle; ``measured_pva(at_rest=True)`` is that
    vehicle at rest where it was last seen (velocity and acceleration zero, position kept)."""
    import time
    from zeppelin_swarm.agent.planning import measured_pva
    from zeppelin_swarm.nodes.common import Latest
    got = []
    node = SimpleNamespace(subscription=lambda topic, *a, **k: (got.append(a[1]) or
                                                               SimpleNamespace(topic=topic)))
    state = Latest(node, 'state', 'x', lambda m: m)
    t_meas, now = 100.0, 101.0                     # the last measurement is 1 s old
    got[0]((t_meas, np.array([1.0, 2.0, 0.4, -0.1]), np.array([0.3, 0.0]), True))
    assert not state.fresh(now, 0.5) and state.heard(0.5)
    time.sleep(0.06)
    assert not state.heard(0.05)                   # and not once reports stop coming
    _, x, s, stale = state.value
    pva = measured_pva(x, s, 2.0, at_rest=stale)
    np.testing.assert_array_equal(pva[0], [1.0, 2.0])
    assert not pva[1:].any()
    assert measured_pva(x, s, 2.0)[1:].any()       # without it: the last velocity, braking on


def test_the_way_back_to_a_slot_ends_at_the_slot_not_at_the_target():
    """The own MPC back to a slot (PlanningAssembly.plan_agent) with the leader at rest at
    the target: the slot lies in the region, so the cost-to-go is the distance to it and the
    plan ends there. (Aimed at the target by the navigation function, with the slot only
    tracked along the way, two agents' ways back met at the target point: 0.052 m.) Starts
    drawn around the slot (fixed seed), each plan feasible and ending at its slot."""
    from zeppelin_swarm.agent.planning import PlanningAssembly
    from zeppelin_swarm.planning.intersection import Polytope
    from zeppelin_swarm.scenario.mission import load_mission
    sc = load_mission(ROOT / 'config/scenarios/paper_scenario1.yaml')
    target = np.array([2.8, 1.2])                     # the last target, the leader at rest
    region = Polytope(np.vstack([np.eye(2), -np.eye(2)]), np.array([3.9, 2.35, -2.25, -0.55]))
    rng = np.random.default_rng(20261224)
    for k in range(4):
        asm = PlanningAssembly(sc, sc.ids[k])
        asm.nf.set_target(target)
        w = np.zeros((4, 2))
        w[0] = target
        asm.machine._leader = (0.0, w, ())
        slot = target + np.asarray(sc.formations['square'].offsets, float)[k]
        goal = np.zeros((3, 2))
        goal[0] = slot
        away = rng.uniform(0.5, 0.9) * np.array([np.cos(a := rng.uniform(0, 2 * np.pi)),
                                                   np.sin(a)])
        start = np.zeros((3, 2))
        start[0] = np.clip(slot + away, [2.4, 0.7], [3.75, 2.2])
        res = asm.plan_agent(0.0, start, goal, region, {})
        assert res.feasible, (k, start[0])
        traj = trajectory_of(start, as_segments(res.segments))
        end = traj.sample([traj.duration])[0][0]
        assert np.linalg.norm(end - slot) <= 0.03, (k, start[0], end, slot)
