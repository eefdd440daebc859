"""The planner's protocol messages (Hyperplanes, LeaderProposal, FormationVote,
PlannedTrajectory, Reference): each payload survives the round trip through its message and a
CDR encoding, and a malformed one is refused with a BadMessage naming the field (the planner
node drops, counts and logs it once: ``node.reject``)."""
import math

import numpy as np
import pytest

from zeppelin_swarm.planning.protocol import (HyperplanesData, Mode, PlanData, ProposalData,
                                              ReferenceData, Segment, VoteData)
from zeppelin_swarm.ros import convert
from zeppelin_swarm.ros.idl import struct_class

D = 2
SEGS = (Segment(0.5, np.array([0.2, -0.1])), Segment(1.25, np.array([0.0, 0.22])))


def _header():
    stamp = struct_class('builtin_interfaces/msg/Time')(sec=12, nanosec=500_000_000)
    return struct_class('std_msgs/msg/Header')(stamp=stamp, frame_id='world')


def _wire(msg):
    """The message after a CDR encoding and decoding (what a peer receives)."""
    return type(msg).deserialize(msg.serialize())


def test_every_payload_survives_the_round_trip():
    hp = HyperplanesData(2, 41, 1, np.array([[1.0, 0.0], [0.6, 0.8]]), np.array([3.0, 2.5]))
    back = convert.hyperplanes_from_msg(_wire(convert.hyperplanes_msg(struct_class, _header(),
                                                                        hp)), D)
    assert (back.agent_id, back.cycle, back.round) == (2, 41, 1)
    np.testing.assert_array_equal(back.normals, hp.normals)
    np.testing.assert_array_equal(back.offsets, hp.offsets)

    start = np.arange(8.0).reshape(4, 2)
    cases = ((3.25, True, False, True, False), (math.inf, False, False, False, False),
             (0.5, True, True, False, False), (0.0, True, True, False, True))
    for cost, feasible, stop, isolated, failsafe in cases:
        pr = ProposalData(3, 41, 2, cost, feasible, start, SEGS, stop, isolated=isolated,
                          failsafe=failsafe)
        back = convert.proposal_from_msg(_wire(convert.proposal_msg(struct_class, _header(),
                                                                      pr)), D)
        assert back.key() == pr.key()
        assert (back.stop, back.isolated, back.failsafe) == (stop, isolated, failsafe)
        np.testing.assert_array_equal(back.start, start)
        assert [s.duration for s in back.segments] == [0.5, 1.25]
        np.testing.assert_array_equal(back.segments[1].jerk, SEGS[1].jerk)

    vote = VoteData(4, 40, 5, 'square', (True, False))
    back = convert.vote_from_msg(_wire(convert.vote_msg(struct_class, _header(), vote)), 2)
    assert back == vote

    epoch = 1_700_000_000.0
    plan = PlanData(1, 41, 10.25, start[:3], SEGS)
    back = convert.plan_from_msg(_wire(convert.plan_msg(struct_class, _header(), plan, epoch)),
                                 D, epoch)
    assert abs(back.start_time - 10.25) < 1e-6
    np.testing.assert_array_equal(back.start, plan.start)

    ref = ReferenceData(1, 41, Mode.TRANSITION, 'line', np.array([0.15, 0.0]), 10.25, start,
                        SEGS)
    t, back = convert.reference_from_msg(
        _wire(convert.reference_msg(struct_class, _header(), ref, epoch)), D, epoch)
    assert t == 12.5 and back.mode == Mode.TRANSITION and back.formation == 'line'
    np.testing.assert_array_equal(back.offset, ref.offset)


def _msg(type_name, **fields):
    return struct_class(f'zeppelin_swarm_msgs/msg/{type_name}')(header=_header(), **fields)


@pytest.mark.parametrize('parse, needle', [
    (lambda: convert.hyperplanes_from_msg(
        _msg('Hyperplanes', dimension=3, normals=[1.0, 0.0, 0.0], offsets=[1.0]), D),
     'dimension'),
    (lambda: convert.hyperplanes_from_msg(
        _msg('Hyperplanes', dimension=2, normals=[1.0, 0.0, 1.0], offsets=[1.0, 2.0]), D),
     'normals'),
    (lambda: convert.hyperplanes_from_msg(
        _msg('Hyperplanes', dimension=2, normals=[1.0, 0.0], offsets=[math.nan]), D),
     'offsets'),
    (lambda: convert.proposal_from_msg(
        _msg('LeaderProposal', cost=math.inf, feasible=True, start=[0.0] * 8), D), 'cost'),
    (lambda: convert.proposal_from_msg(
        _msg('LeaderProposal', cost=math.nan, feasible=False, start=[0.0] * 8), D), 'cost'),
    (lambda: convert.proposal_from_msg(
        _msg('LeaderProposal', cost=1.0, feasible=True, start=[0.0] * 6), D), 'start'),
    (lambda: convert.proposal_from_msg(
        _msg('LeaderProposal', cost=1.0, feasible=True, start=[0.0] * 8,
             segments=[struct_class('zeppelin_swarm_msgs/msg/JerkSegment')(
                 duration=-0.1, jerk=[0.0, 0.0])]), D), 'segments[0].duration'),
    (lambda: convert.vote_from_msg(_msg('FormationVote', fits=[True]), 2), 'fits'),
    (lambda: convert.plan_from_msg(_msg('PlannedTrajectory', start=[0.0] * 5), D), 'start'),
    (lambda: convert.reference_from_msg(_msg('Reference', mode=7, offset=[0.0, 0.0],
                                             start=[0.0] * 8), D), 'mode'),
])
def test_a_malformed_payload_is_refused_naming_the_field(parse, needle):
    with pytest.raises(convert.BadMessage, match=needle.replace('[', r'\[').replace(']', r'\]')):
        parse()
