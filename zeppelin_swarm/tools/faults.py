"""The fault summary of a flight (issue 15, item 4): for each fault injected into a flight (a
process killed and restarted, a host cut off and healed), when the planners found it, how
long the swarm took to come to rest and to move again, and how close two agents came
meanwhile -- from the recording and the planners' cycle records, the way the flight's other
metrics are.
"""
import numpy as np

from ..agent.planning import planner_bounds
from ..planning.primitives import PrimitiveGenerator
from ..planning.protocol import as_segments
from ..planning.trajectories import trajectory_of

__all__ = ['brake_gaps', 'brake_gaps_when_known', 'fault_summary', 'loss_known_at']


def fault_summary(rec, timing, faults, rest_speed=0.05, moving_speed=0.1):
    """What the swarm did about each fault of a flight (issue 15, item 4), from its recording
    ``rec`` (:func:`.replay.read_recording`) and the planners' records ``timing``
    (:meth:`~.swarm_run.SwarmFlight.timing`).

    Parameters
    ----------
    faults : list of dict
        ``{'fault': name, 'at': wall time [s], 'until': wall time [s] or None}``: when the
        fault began and ended (a process killed and restarted, a link cut and healed).
    rest_speed, moving_speed : float
        [m/s]: the swarm is at rest when every agent is slower than ``rest_speed``, moving
        again when one is faster than ``moving_speed`` after that.

    Returns
    -------
    list of dict
        Per fault: ``fault``, ``at_s`` and ``until_s`` (mission time [s]); ``detections``
        ``{agent: s}`` from the fault to the first cycle that agent decided on an agreed stop;
        ``to_stop_s`` from the fault to the swarm at rest and ``to_resume_s`` to it moving
        again (None: never); ``min_distance_m`` the least distance between two agents from the
        fault to the resumption (or the end of the recording).
    """
    t, P, V = (np.asarray(rec.log[k]) for k in ('t', 'p', 'v'))
    speed = np.linalg.norm(V, axis=2).max(axis=1)
    n = P.shape[1]
    period = 1.0 / rec.sc.planner_rate
    shift = rec.origin - rec.epoch              # mission time 0, s after the epoch
    out = []
    for f in faults:
        at = f['at'] - rec.origin
        until = None if f.get('until') is None else f['until'] - rec.origin
        detections = {}
        for i, tm in sorted(timing.items()):
            stops = [c['cycle'] * period - shift for c in tm['cycles']
                     if c.get('stopped') and c['cycle'] * period - shift >= at]
            if stops:
                detections[str(i)] = round(min(stops) - at, 3)
        rest = np.flatnonzero((t >= at) & (speed < rest_speed))
        t_rest = t[rest[0]] if rest.size else None
        after = max(x for x in (t_rest, until, at) if x is not None)
        moving = np.flatnonzero((t > after) & (speed > moving_speed)) if t_rest else []
        t_move = t[moving[0]] if len(moving) else None
        window = (t >= at) & (t <= (t_move if t_move is not None else np.inf))
        gaps = [np.linalg.norm(P[window, i] - P[window, j], axis=1).min()
                for i in range(n) for j in range(i + 1, n) if window.any()]
        out.append(dict(
            fault=f['fault'], at_s=round(at, 3), until_s=None if until is None else round(until, 3),
            detections=detections,
            to_stop_s=None if t_rest is None else round(float(t_rest - at), 3),
            to_resume_s=None if t_move is None else round(float(t_move - at), 3),
            min_distance_m=round(float(min(gaps)), 4) if gaps else None))
    return out


def loss_known_at(sc, t_loss, link_timeout=0.5):
    """When [s] the peers of a vehicle whose link went down at ``t_loss`` can know it at the
    earliest: its state is stale after ``link_timeout`` (the bridge's heartbeat_timeout), its
    planner's next cycle decides the hold and sends its plan, and the peers decide on it the
    cycle after."""
    period = 1.0 / sc.planner_rate
    return (np.ceil((t_loss + link_timeout) / period - 1e-9) + 1) * period


def brake_gaps(sc, p, v, a, lost):
    """How close each other agent comes to a vehicle that stopped dead where its link was
    lost, braking from ``(p, v, a)`` (rows per agent in ``sc.ids`` order, [m], [m/s],
    [m/s^2]: the states when the loss is known, :func:`loss_known_at`): per agent id, the
    least distance [m] from position ``p[lost]`` of the brake that agent flies from its state
    at its own limits (``planner_bounds(sc).own_limits``, jerk-limited). Below 2 r no
    reaction of that agent once it can know could keep the separation by braking: only by
    flying aside. A lost vehicle stops dead: the MAVLink stand-in paused, PX4 holding
    position when its offboard setpoints stop."""
    D = sc.dimension
    gen = PrimitiveGenerator(D, *planner_bounds(sc).own_limits)
    q = np.asarray(p, float)[lost]
    out = {}
    for k, i in enumerate(sc.ids):
        if k == lost:
            continue
        start = np.vstack([p[k], v[k], a[k]]).astype(float)
        brake = trajectory_of(start, as_segments(gen.brake(start).segments))
        path = brake.sample(np.linspace(0.0, brake.duration, 200))[0]
        out[i] = float(np.linalg.norm(path - q, axis=1).min())
    return out


def brake_gaps_when_known(sc, log, t_loss, lost_id, link_timeout=0.5):
    """:func:`brake_gaps` of agent ``lost_id``'s vehicle stopped at ``t_loss`` [s], from the
    states of a flight's ``log`` (keys ``t``, ``p``, ``v``, ``a``: the simulator's or a
    recording's) at :func:`loss_known_at`."""
    t = np.asarray(log['t'])
    n = min(int(np.searchsorted(t, loss_known_at(sc, t_loss, link_timeout))), t.size - 1)
    return brake_gaps(sc, *(np.asarray(log[k][n]) for k in 'pva'), sc.ids.index(lost_id))
