"""What the planner node shows and records, as plain data (agent.display, agent.cycle_log):
region outlines on the regions' faces, slots on the agreed leader, one log line per change."""
from types import SimpleNamespace

import numpy as np

from test_cycle import FORMS, fly, make
from zeppelin_swarm.agent.cycle_log import CycleLog
from zeppelin_swarm.agent.display import leader_path, plan_path, planning_shapes
from zeppelin_swarm.agent.targets import leader_position
from zeppelin_swarm.planning.protocol import Mode
from zeppelin_swarm.planning.trajectories import trajectory_of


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


def _machine(cycle, hold=None, lost=(), dead=(), stopped=False, mode=Mode.FORMATION):
    return SimpleNamespace(
        outcome=SimpleNamespace(cycle=cycle, hold_reason=hold, stopped=stopped,
                                agreed=SimpleNamespace(agent_id=1, cost=2.0)),
        liveness=SimpleNamespace(lost=frozenset(lost), dead=frozenset(dead)),
        run=SimpleNamespace(timings={'iris_ms': 1.0, 'proposal_ms': 5.0, 'decide_ms': 1.0}),
        mode=mode, formation='square', joining=False)


def test_the_cycle_log_reports_each_change_once():
    log = CycleLog(SimpleNamespace(peer_timeout=1.0, peer_dead=3.0))
    steps = [_machine(0), _machine(1, hold='no region', mode=Mode.HOLD),
             _machine(2, hold='no region', mode=Mode.HOLD), _machine(3),
             _machine(4, lost={3}, stopped=True), _machine(5),
             _machine(6, lost={3}, dead={3}, stopped=True),
             _machine(7, lost={3}, dead={3}, stopped=True)]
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
    assert log.counts['cycles'] == 8 and log.counts['stopped'] == 3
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
