"""Message <-> numpy conversions: the only place that knows how arrays sit in messages.

Readers (``*_from_msg``) check what a node must not trust: every vector has the length the
receiving node's model needs and holds only finite numbers. A sample that fails raises
:class:`BadMessage` with a short reason (``"state: 3 values, expected 2"``, ``"eta: NaN or
infinity"``); the node passes the reason to ``Node.reject(topic, reason)``, which counts it and
logs the first of each kind, and carries on with the previous sample.

Writers (``*_msg``) take the message class (``node.message_class(...)``, either backend) and
plain arrays. Times are float seconds on the ROS clock (``Node.now()``); stamps are
``builtin_interfaces/Time``.
"""
import math

import numpy as np

from ..planning.protocol import (HyperplanesData, Mode, PlanData, ProposalData, ReferenceData,
                                 Segment, StartData, VoteData)
from .base import time_parts

__all__ = ['BadMessage', 'time_of', 'checked_vector', 'header', 'header_msg',
           'agent_state_msg', 'agent_state_from_msg', 'agent_position_from_msg', 'command_msg', 'command_from_msg',
           'leader_state_msg', 'leader_state_from_msg', 'leader_estimate_msg',
           'leader_estimate_from_msg', 'hyperplanes_msg', 'hyperplanes_from_msg', 'proposal_msg',
           'proposal_from_msg', 'vote_msg', 'vote_from_msg', 'plan_msg', 'plan_from_msg',
           'reference_msg', 'reference_from_msg', 'start_msg', 'start_from_msg',
           'pose_stamped_msg', 'path_msg', 'path_points',
           'marker_msg', 'marker_array_msg', 'marker_points', 'ops_state_from_msg']


class BadMessage(ValueError):
    """An incoming message a node refuses; ``str(exc)`` is the reason (the kind counted)."""


def time_of(stamp):
    """Seconds of a ``builtin_interfaces/Time``."""
    return stamp.sec + stamp.nanosec * 1e-9


def checked_vector(values, name, length):
    """``values`` as a finite float array of ``length``, else :class:`BadMessage`."""
    arr = np.asarray(values, dtype=float)
    if arr.shape != (length,):
        raise BadMessage(f'{name}: {arr.size} values, expected {length}')
    if not np.isfinite(arr).all():     # (the method: np.all's dispatch costs ~4 us)
        raise BadMessage(f'{name}: NaN or infinity')
    return arr


def _stamp_of(msg):
    t = time_of(msg.header.stamp)
    if not math.isfinite(t) or t <= 0:
        raise BadMessage('header.stamp: not set')
    return t


def header(node, t, frame_id='world'):
    """A ``std_msgs/Header`` stamped ``t`` (s) in ``frame_id``."""
    return node.message_class('std_msgs/msg/Header')(stamp=node.stamp(t), frame_id=frame_id)


def header_msg(mc, t, frame_id='world'):
    """The same from the message classes ``mc`` alone (no node: a file's messages, a path's
    poses)."""
    return mc('std_msgs/msg/Header')(stamp=_time_msg(mc, t), frame_id=frame_id)


# -- AgentState ----------------------------------------------------------------------------
def agent_state_msg(cls, hdr, agent_id, x, s, y, stale=False):
    """``AgentState`` of follower ``agent_id``: plant state x (n,), actuator s (q,), output
    y (m,)."""
    return cls(header=hdr, agent_id=int(agent_id), state=np.asarray(x, float).tolist(),
               actuator=np.asarray(s, float).tolist(), output=np.asarray(y, float).tolist(),
               stale=bool(stale))


def agent_state_from_msg(msg, n, q):
    """``(t, x, s, stale)`` of an ``AgentState`` for a model with n states and q actuators."""
    return (_stamp_of(msg), checked_vector(msg.state, 'state', n),
            checked_vector(msg.actuator, 'actuator', q), bool(msg.stale))


def agent_position_from_msg(msg, D):
    """``(t, p, stale)`` of an ``AgentState``: its output y = p (D numbers, m, ENU), for
    viewers that know the dimension but not the vehicle model."""
    return _stamp_of(msg), checked_vector(msg.output, 'output', D), bool(msg.stale)


# -- InputCommand --------------------------------------------------------------------------
def command_msg(cls, hdr, agent_id, u, mode):
    """``InputCommand`` u (q,) in ``mode`` (``cls.MODE_TRACK`` or ``cls.MODE_HOLD``)."""
    return cls(header=hdr, agent_id=int(agent_id), input=np.asarray(u, float).tolist(),
               mode=int(mode))


def command_from_msg(msg, q):
    """``(t, u, mode)`` of an ``InputCommand`` for q actuator channels."""
    return _stamp_of(msg), checked_vector(msg.input, 'input', q), int(msg.mode)


# -- LeaderState ---------------------------------------------------------------------------
def leader_state_msg(cls, hdr, w):
    """``LeaderState`` w (s,) of (1)."""
    return cls(header=hdr, w=np.asarray(w, float).tolist())


def leader_state_from_msg(msg, s):
    """``(t, w)`` of a ``LeaderState`` for a leader of s states."""
    return _stamp_of(msg), checked_vector(msg.w, 'w', s)


# -- LeaderEstimate ------------------------------------------------------------------------
def leader_estimate_msg(cls, hdr, agent_id, eta, leader_path, leader_stamp):
    """``LeaderEstimate`` eta (s,) of observer (5); ``leader_stamp`` a Time (the newest leader
    sample the estimate rests on)."""
    return cls(header=hdr, agent_id=int(agent_id), eta=np.asarray(eta, float).tolist(),
               leader_path=bool(leader_path), leader_stamp=leader_stamp)


def leader_estimate_from_msg(msg, s):
    """``(t, eta, leader_path, t_leader)`` of a ``LeaderEstimate`` (t_leader 0 when none yet)."""
    return (_stamp_of(msg), checked_vector(msg.eta, 'eta', s), bool(msg.leader_path),
            time_of(msg.leader_stamp))


# -- planner protocol (planning.cycle payloads <-> messages) ---------------------------------
# Payload times are mission seconds (from the shared clock epoch); message times are ROS time:
# ``epoch + t``. ``mc`` is ``node.message_class``.
def _time_msg(mc, t):
    sec, nanosec = time_parts(t)
    return mc('builtin_interfaces/msg/Time')(sec=sec, nanosec=nanosec)


def _blocks(values, name, rows, D):
    return checked_vector(values, name, rows * D).reshape(rows, D)


def _segments_msg(mc, segments):
    cls = mc('zeppelin_swarm_msgs/msg/JerkSegment')
    return [cls(duration=float(s.duration), jerk=np.asarray(s.jerk, float).tolist())
            for s in segments]


def _segments_from(msg_segments, D):
    out = []
    for k, seg in enumerate(msg_segments):
        dur = float(seg.duration)
        if not (math.isfinite(dur) and dur >= 0):
            raise BadMessage(f'segments[{k}].duration: expected a finite number >= 0')
        out.append(Segment(dur, checked_vector(seg.jerk, f'segments[{k}].jerk', D)))
    return tuple(out)


def hyperplanes_msg(mc, hdr, data):
    """``Hyperplanes`` of a :class:`~zeppelin_swarm.planning.protocol.HyperplanesData`."""
    normals = np.asarray(data.normals, float)
    return mc('zeppelin_swarm_msgs/msg/Hyperplanes')(
        header=hdr, agent_id=int(data.agent_id), cycle=int(data.cycle), round=int(data.round),
        dimension=int(normals.shape[1]), normals=normals.ravel().tolist(),
        offsets=np.asarray(data.offsets, float).tolist())


def hyperplanes_from_msg(msg, D):
    """:class:`HyperplanesData` of a ``Hyperplanes`` for dimension D."""
    if msg.dimension != D:
        raise BadMessage(f'dimension: {msg.dimension}, expected {D}')
    k = len(msg.offsets)
    return HyperplanesData(int(msg.agent_id), int(msg.cycle), int(msg.round),
                           _blocks(msg.normals, 'normals', k, D),
                           checked_vector(msg.offsets, 'offsets', k))


def proposal_msg(mc, hdr, data):
    """``LeaderProposal`` of a :class:`ProposalData` (cost inf is sent as inf: infeasible)."""
    return mc('zeppelin_swarm_msgs/msg/LeaderProposal')(
        header=hdr, agent_id=int(data.agent_id), cycle=int(data.cycle), round=int(data.round),
        cost=float(data.cost), feasible=bool(data.feasible), stop=bool(data.stop),
        start=np.asarray(data.start, float).ravel().tolist(),
        segments=_segments_msg(mc, data.segments), target=int(data.target),
        formation=str(data.formation), joining=bool(data.joining),
        isolated=bool(data.isolated), failsafe=bool(data.failsafe))


def proposal_from_msg(msg, D):
    """:class:`ProposalData` of a ``LeaderProposal`` (a feasible one must have a finite cost)."""
    cost = float(msg.cost)
    if math.isnan(cost) or (msg.feasible and not math.isfinite(cost)):
        raise BadMessage('cost: expected a finite number for a feasible proposal')
    return ProposalData(int(msg.agent_id), int(msg.cycle), int(msg.round), cost,
                        bool(msg.feasible), _blocks(msg.start, 'start', 4, D),
                        _segments_from(msg.segments, D), bool(msg.stop), int(msg.target),
                        str(msg.formation), bool(msg.joining), bool(msg.isolated),
                        bool(msg.failsafe))


def vote_msg(mc, hdr, data):
    """``FormationVote`` of a :class:`VoteData`."""
    return mc('zeppelin_swarm_msgs/msg/FormationVote')(
        header=hdr, agent_id=int(data.agent_id), cycle=int(data.cycle), round=int(data.round),
        current=data.current, fits=[bool(f) for f in data.fits])


def vote_from_msg(msg, n_templates):
    """:class:`VoteData` of a ``FormationVote`` over ``n_templates`` templates."""
    if len(msg.fits) != n_templates:
        raise BadMessage(f'fits: {len(msg.fits)} values, expected {n_templates}')
    return VoteData(int(msg.agent_id), int(msg.cycle), int(msg.round), str(msg.current),
                    tuple(bool(f) for f in msg.fits))


def plan_msg(mc, hdr, data, epoch=0.0):
    """``PlannedTrajectory`` of a :class:`PlanData` (start_time: epoch + data.start_time)."""
    return mc('zeppelin_swarm_msgs/msg/PlannedTrajectory')(
        header=hdr, agent_id=int(data.agent_id), cycle=int(data.cycle),
        start_time=_time_msg(mc, epoch + data.start_time),
        start=np.asarray(data.start, float).ravel().tolist(),
        segments=_segments_msg(mc, data.segments))


def plan_from_msg(msg, D, epoch=0.0):
    """:class:`PlanData` of a ``PlannedTrajectory`` (start_time in seconds after ``epoch``)."""
    return PlanData(int(msg.agent_id), int(msg.cycle), time_of(msg.start_time) - epoch,
                    _blocks(msg.start, 'start', 3, D), _segments_from(msg.segments, D))


def reference_msg(mc, hdr, data, epoch=0.0):
    """``Reference`` of a :class:`ReferenceData` (start_time: epoch + data.start_time)."""
    return mc('zeppelin_swarm_msgs/msg/Reference')(
        header=hdr, agent_id=int(data.agent_id), cycle=int(data.cycle), mode=int(data.mode),
        formation=data.formation, offset=np.asarray(data.offset, float).tolist(),
        start_time=_time_msg(mc, epoch + data.start_time),
        start=np.asarray(data.start, float).ravel().tolist(),
        segments=_segments_msg(mc, data.segments))


def reference_from_msg(msg, D, epoch=0.0):
    """``(t, ReferenceData)`` of a ``Reference``; t its stamp, start_time after ``epoch``."""
    if msg.mode not in tuple(Mode):
        raise BadMessage(f'mode: {msg.mode}, expected one of {[int(m) for m in Mode]}')
    return _stamp_of(msg), ReferenceData(
        int(msg.agent_id), int(msg.cycle), Mode(msg.mode), str(msg.formation),
        checked_vector(msg.offset, 'offset', D), time_of(msg.start_time) - epoch,
        _blocks(msg.start, 'start', 4, D), _segments_from(msg.segments, D))


def start_msg(mc, hdr, data):
    """``MissionStart`` of a :class:`StartData` (epoch: ROS time, s)."""
    return mc('zeppelin_swarm_msgs/msg/MissionStart')(
        header=hdr, agent_id=int(data.agent_id), mission=str(data.mission),
        epoch=_time_msg(mc, data.epoch))


def start_from_msg(msg):
    """:class:`StartData` of a ``MissionStart`` (the epoch must be set)."""
    epoch = time_of(msg.epoch)
    if not (math.isfinite(epoch) and epoch > 0):
        raise BadMessage('epoch: not set')
    return StartData(int(msg.agent_id), str(msg.mission), epoch)


# -- standard types for people (RViz, Foxglove) ----------------------------------------------
def _point(mc, p):
    p = np.asarray(p, float)
    return mc('geometry_msgs/msg/Point')(x=float(p[0]), y=float(p[1]),
                                         z=float(p[2]) if p.size > 2 else 0.0)


def pose_stamped_msg(mc, hdr, p):
    """``geometry_msgs/PoseStamped`` at position p (2 or 3 numbers; z = 0 in 2-D), no rotation."""
    pose = mc('geometry_msgs/msg/Pose')(position=_point(mc, p),
                                        orientation=mc('geometry_msgs/msg/Quaternion')(w=1.0))
    return mc('geometry_msgs/msg/PoseStamped')(header=hdr, pose=pose)


def path_msg(mc, hdr, times, points):
    """``nav_msgs/Path`` through ``points`` (T, D), pose k stamped ``times[k]`` (ROS s)."""
    poses = [pose_stamped_msg(mc, header_msg(mc, t, hdr.frame_id), p)
             for t, p in zip(times, points)]
    return mc('nav_msgs/msg/Path')(header=hdr, poses=poses)


def path_points(msg):
    """``(times (T,), points (T, 3))`` of a ``nav_msgs/Path``."""
    times = np.array([time_of(p.header.stamp) for p in msg.poses])
    pts = np.array([[p.pose.position.x, p.pose.position.y, p.pose.position.z]
                    for p in msg.poses]).reshape(-1, 3)
    return times, pts


def marker_msg(mc, hdr, ns, id_, kind, points, scale, rgba):
    """A ``visualization_msgs/Marker`` of ``kind`` (``'line_strip'``, ``'sphere_list'``,
    ``'points'``) through ``points`` (k, D), uniform colour ``rgba`` (4 numbers in [0, 1])."""
    cls = mc('visualization_msgs/msg/Marker')
    kinds = dict(line_strip=cls.LINE_STRIP, sphere_list=cls.SPHERE_LIST, points=cls.POINTS)
    pose = mc('geometry_msgs/msg/Pose')(orientation=mc('geometry_msgs/msg/Quaternion')(w=1.0))
    return cls(header=hdr, ns=ns, id=int(id_), type=kinds[kind], action=cls.ADD, pose=pose,
               scale=mc('geometry_msgs/msg/Vector3')(x=float(scale), y=float(scale),
                                                     z=float(scale)),
               color=mc('std_msgs/msg/ColorRGBA')(r=float(rgba[0]), g=float(rgba[1]),
                                                  b=float(rgba[2]), a=float(rgba[3])),
               points=[_point(mc, p) for p in np.asarray(points, float)])


def marker_array_msg(mc, markers):
    """``visualization_msgs/MarkerArray`` of a list of Markers."""
    return mc('visualization_msgs/msg/MarkerArray')(markers=list(markers))


def marker_points(msg):
    """``{ns: (k, 3) points}`` of a ``visualization_msgs/MarkerArray`` (the planner's
    ``markers``: ``common_region``, ``own_region``, ``slots``, ``targets``); a later marker of
    one namespace replaces an earlier one."""
    return {str(m.ns): np.array([[q.x, q.y, q.z] for q in m.points], float).reshape(-1, 3)
            for m in msg.markers}


def ops_state_from_msg(msg):
    """``(agent_id, state, armed, height, message)`` of an ``OpsState``."""
    height = float(msg.height)
    if not math.isfinite(height):
        raise BadMessage(f'height: {height}, expected a finite number')
    return int(msg.agent_id), int(msg.state), bool(msg.armed), height, str(msg.message)
