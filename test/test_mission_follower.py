"""The follower in mission mode as a process (plant + follower of Scenario 1's agent 1), the test
playing the planner on ``/uav1/reference`` (ROS_DOMAIN_ID 36).

- Before any reference the follower holds the vehicle where it is.
- A reference (a jerk-limited leader move of 0.9 m, agent 1's square slot around it) is tracked
  to its end.
- The follower is stopped and started again while the vehicle is 0.9 m from its initial slot:
  the restarted follower holds the vehicle there (it used to track the initial leader until a
  reference came, flying the vehicle back towards its start), and when references come again
  it tracks from where the vehicle is.
- The references stop in the middle of a move (the planner died): after ``reference_timeout``
  the follower brakes the last reference at the leader's limits, and the vehicle comes to rest
  where that brake ends (as the peers' slots do when their planners stop the swarm).
"""
import time

import numpy as np
import pytest

from procs import ROOT, Probe, Swarm
from zeppelin_swarm.planning.protocol import Mode, ReferenceData, Segment
from zeppelin_swarm.planning.primitives import PrimitiveGenerator
from zeppelin_swarm.ros import convert
from zeppelin_swarm.ros.topics import TYPES
from zeppelin_swarm.planning.trajectories import trajectory_of
from zeppelin_swarm.agent.tracking import reference_timeout_of
from zeppelin_swarm.scenario.mission import leader_start, load_mission

pytestmark = pytest.mark.multiprocess

DOMAIN = 36
SCENARIO = ROOT / 'config' / 'scenarios' / 'paper_scenario1.yaml'
STATE, COMMAND, REFERENCE = TYPES['state'], TYPES['command'], TYPES['reference']
MOVE = np.array([0.8, 0.4])          # where the test's leader goes [m]
TRACK, HOLD = 0, 1                   # InputCommand.MODE_TRACK, MODE_HOLD


def _position(probe, after=0.0):
    rows = [(convert.time_of(m.header.stamp), m.state[:2]) for _, m in
            probe.samples['/uav1/state'] if convert.time_of(m.header.stamp) >= after]
    return np.array([p for _, p in rows])


def _final(probe, seconds, ended):
    """Positions of the last ``seconds`` of state samples the probe took (a CPU-starved probe
    may lag wall time; how far is not what the test judges), which must be stamped after
    ``ended`` (s, the end of what the vehicle was asked to do)."""
    newest = max(convert.time_of(m.header.stamp) for _, m in probe.samples['/uav1/state'])
    assert newest > ended, f'no state sample after {ended:.2f} (newest {newest:.2f})'
    return _position(probe, newest - seconds)


def _modes(probe, after):
    return {m.mode for _, m in probe.samples['/uav1/command']
            if convert.time_of(m.header.stamp) >= after}


def _publish_for(probe, pub, ref, seconds, swarm):
    """Publish ``ref`` at 4 Hz (as a planner does) for ``seconds``, recording meanwhile; returns
    the stamp of the last copy sent [s]."""
    node = probe.node
    end = time.time() + seconds
    while time.time() < end:
        stamp = time.time()
        pub.publish(convert.reference_msg(node.message_class, convert.header(node, stamp), ref))
        probe.spin_for(0.25, swarm)
    return stamp


def test_restarted_follower_takes_the_vehicle_over_where_it_is(tmp_path):
    sc = load_mission(SCENARIO)
    slot = np.asarray(sc.formations['square'].offsets, float)[0]
    start = np.asarray(sc.starts[0], float)
    probe = Probe(DOMAIN)
    for topic, kind, qos in (('/uav1/state', STATE, 'sensor'),
                             ('/uav1/command', COMMAND, 'default')):
        probe.record(topic, kind, qos)
    pub = probe.publisher('/uav1/reference', REFERENCE)
    swarm = Swarm(DOMAIN, tmp_path)
    try:
        args = ('-r', '__ns:=/uav1', '-p', f'scenario:={SCENARIO}', '-p', 'agent_id:=1')
        swarm.start('plant', 'plant', *args)
        swarm.start('follower', 'follower', *args)
        probe.spin_until(lambda: len(probe.samples['/uav1/command']) > 20
                         and pub.subscription_count() > 0, 90,
                         'the follower commanding and hearing the test reference', swarm)
        t_wait = time.time()
        probe.spin_for(1.0, swarm)
        assert _modes(probe, t_wait) == {HOLD}, 'no reference yet: hold'
        assert np.abs(_position(probe, t_wait) - start).max() < 1e-3

        # the test's leader: from rest at the initial leader to rest 0.9 m away
        w0 = np.zeros((4, 2))
        w0[0] = leader_start(sc)
        end = np.zeros((3, 2))
        end[0] = w0[0] + MOVE
        move = PrimitiveGenerator(2, *sc.leader_limits).plan(w0[:3], end)
        t0 = time.time() + 0.3
        segments = tuple(Segment(float(d), np.asarray(j, float)) for d, j in move.segments)
        ref = ReferenceData(1, 0, Mode.FORMATION, 'square', slot, t0, w0, segments)
        _publish_for(probe, pub, ref, move.duration + 4.0, swarm)
        goal = end[0] + slot
        p = _final(probe, 0.5, t0 + move.duration)
        assert np.linalg.norm(p - goal, axis=1).max() < 0.05, p[-1]

        # the follower goes away and comes back with no reference about
        assert swarm.stop(['follower']) == {'follower': 0}
        swarm.start('follower', 'follower', *args)
        follower = swarm.procs['follower']
        probe.spin_until(lambda: 'no reference yet' in follower.output(), 60,
                         'the restarted follower waiting for a reference', swarm)
        t_back = time.time()
        probe.spin_for(3.0, swarm)
        p = _position(probe, t_back)
        assert _modes(probe, t_back) == {HOLD}
        assert np.linalg.norm(p - goal, axis=1).max() < 0.05, 'the vehicle was flown away'

        # references again: tracked from where the vehicle is (no jump, no excursion)
        t_ref = time.time()
        at_rest = ReferenceData(1, 1, Mode.FORMATION, 'square', slot, t_ref,
                                np.vstack([end, np.zeros((1, 2))]), ())
        _publish_for(probe, pub, at_rest, 2.0, swarm)
        assert _modes(probe, t_ref + 0.5) == {TRACK}
        p = _position(probe, t_ref)
        assert np.linalg.norm(p - goal, axis=1).max() < 0.05
        assert 'reference: tracking' in follower.output()

        # a move back whose references stop after 0.5 s: the slot is braked, not flown to the end
        back = PrimitiveGenerator(2, *sc.leader_limits).plan(end, w0[:3])
        t_move = time.time() + 0.3
        ref = ReferenceData(1, 2, Mode.FORMATION, 'square', slot, t_move,
                            np.vstack([end, np.zeros((1, 2))]),
                            tuple(Segment(float(d), np.asarray(j, float))
                                  for d, j in back.segments))
        t_last = _publish_for(probe, pub, ref, 0.5, swarm)     # stamp of the last reference
        probe.spin_until(lambda: 'braking the last one' in follower.output(), 10,
                         'the follower braking the stale reference', swarm)
        probe.spin_for(6.0, swarm)
        t_brake = t_last + reference_timeout_of(sc)
        w = np.vstack([x[0] for x in trajectory_of(ref.start, ref.segments).sample(
            [t_brake - t_move])])
        stop = PrimitiveGenerator(2, *sc.leader_limits).brake(w[:3])
        rest = stop.end[0] + slot
        p = _final(probe, 1.0, t_brake + stop.duration + 1.0)
        assert np.linalg.norm(p - rest, axis=1).max() < 0.05, (p[-1], rest)
        assert np.linalg.norm(rest - (w0[0] + slot)) > 0.1   # the brake ends short of the move
        assert np.linalg.norm(p[-1] - (w0[0] + slot)) > 0.1, 'flew the move to its end'
        assert _modes(probe, time.time() - 1.0) == {HOLD}
    finally:
        codes = swarm.stop()
        probe.close()
    assert all(rc == 0 for rc in codes.values()), codes
