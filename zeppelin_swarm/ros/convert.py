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

__all__ = ['BadMessage', 'time_of', 'checked_vector', 'header',
           'agent_state_msg', 'agent_state_from_msg', 'command_msg', 'command_from_msg',
           'leader_state_msg', 'leader_state_from_msg', 'leader_estimate_msg',
           'leader_estimate_from_msg']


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
    if not np.all(np.isfinite(arr)):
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


# -- AgentState ----------------------------------------------------------------------------
def agent_state_msg(cls, hdr, agent_id, x, s, y, stale=False):
    """``AgentState`` of follower ``agent_id``: plant state x (n,), actuator s (q,), output y (m,)."""
    return cls(header=hdr, agent_id=int(agent_id), state=np.asarray(x, float).tolist(),
               actuator=np.asarray(s, float).tolist(), output=np.asarray(y, float).tolist(),
               stale=bool(stale))


def agent_state_from_msg(msg, n, q):
    """``(t, x, s, stale)`` of an ``AgentState`` for a model with n states and q actuators."""
    return (_stamp_of(msg), checked_vector(msg.state, 'state', n),
            checked_vector(msg.actuator, 'actuator', q), bool(msg.stale))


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
    """``LeaderEstimate`` eta (s,) of observer (5); ``leader_stamp`` a Time (newest leader sample)."""
    return cls(header=hdr, agent_id=int(agent_id), eta=np.asarray(eta, float).tolist(),
               leader_path=bool(leader_path), leader_stamp=leader_stamp)


def leader_estimate_from_msg(msg, s):
    """``(t, eta, leader_path, t_leader)`` of a ``LeaderEstimate`` (t_leader 0 when none yet)."""
    return (_stamp_of(msg), checked_vector(msg.eta, 'eta', s), bool(msg.leader_path),
            time_of(msg.leader_stamp))
