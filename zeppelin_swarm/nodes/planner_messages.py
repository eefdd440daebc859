"""What a planner publishes, as messages: a round's payload, a decided cycle's results and the
pose for viewers, built once here for the planner node and for the in-process flight's
recording (``zeppelin-swarm mission --record``, :mod:`zeppelin_swarm.tools.flight_bag`), so
the two carry the same topics with the same contents.

``mc`` is the message-class lookup (``node.message_class``); ``header()`` gives a fresh
``std_msgs/Header`` for each message (the node stamps each with its publication time).
Times on paths are mission time plus ``epoch`` (ROS time [s]).
"""
from ..agent import display
from ..ros import convert

__all__ = ['PHASE_TOPIC', 'POSE_HZ', 'PATH_SAMPLES', 'payload_message', 'result_messages',
           'pose_message']

#: the topic of each round phase's payload
PHASE_TOPIC = dict(hyperplanes='hyperplanes', proposal='leader_proposal', vote='formation_vote')
POSE_HZ = 10.0              # default rate of the PoseStamped for viewers [Hz]
PATH_SAMPLES = 20           # default poses per nav_msgs/Path

_PAYLOAD_MSG = dict(hyperplanes=convert.hyperplanes_msg, proposal=convert.proposal_msg,
                    vote=convert.vote_msg)


def payload_message(mc, hdr, phase, payload):
    """``(topic, message)`` of one round's payload (``phase``: ``hyperplanes``, ``proposal``
    or ``vote``, :meth:`CycleMachine.phase`)."""
    return PHASE_TOPIC[phase], _PAYLOAD_MSG[phase](mc, hdr, payload)


def result_messages(mc, header, machine, sc, epoch, t0, path_samples=PATH_SAMPLES):
    """``[(topic, message)]`` of a decided cycle, in publication order: ``reference``, and
    when the agent planned its own trajectory ``plan`` and ``plan_path``, then
    ``leader_path`` and ``markers``.

    Parameters
    ----------
    machine : CycleMachine
        The agent's planner, its ``outcome`` the cycle just decided.
    sc : MissionScenario
    epoch : float
        ROS time [s] of mission time 0.
    t0 : float
        The cycle's start [s, mission time].
    """
    out = machine.outcome

    def path(times, points):
        return convert.path_msg(mc, header(), times + epoch, points)
    msgs = [('reference', convert.reference_msg(mc, header(), out.reference, epoch))]
    if out.plan is not None:
        msgs += [('plan', convert.plan_msg(mc, header(), out.plan, epoch)),
                 ('plan_path', path(*display.plan_path(out.plan, sc.horizon, path_samples)))]
    msgs.append(('leader_path', path(*display.leader_path(machine.leader, t0, sc.horizon,
                                                          path_samples))))
    shapes = display.planning_shapes(out, machine.leader, sc.formations, machine.formation, t0,
                                     sc.targets, sc.agent_radius, sc.dimension)
    hdr = header()
    msgs.append(('markers', convert.marker_array_msg(mc, [
        convert.marker_msg(mc, hdr, sh.name, machine.agent_id, sh.kind, sh.points, sh.scale,
                           sh.rgba) for sh in shapes])))
    return msgs


def pose_message(mc, hdr, x, dimension):
    """``('pose', PoseStamped)`` of the vehicle's position, the first ``dimension`` states of
    ``x`` [m, ENU]."""
    return 'pose', convert.pose_stamped_msg(mc, hdr, x[:dimension])
