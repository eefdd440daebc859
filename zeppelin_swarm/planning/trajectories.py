"""Jerk trajectories as the protocol carries them: a ``(3+, D)`` start and
:class:`~zeppelin_swarm.planning.protocol.Segment` s, turned into
:class:`~zeppelin_swarm.planning.primitives.JerkTrajectory` s, sampled and summed.

One home for these conversions: the cycle, the agent's tracking and targets, the planner node's
paths and the replay of a recording all use them.
"""
import numpy as np

from .primitives import JerkTrajectory
from .protocol import Segment, as_segments

__all__ = ['trajectory_of', 'state_at', 'sum_of', 'with_stop', 'least_gap']


def trajectory_of(start, segments):
    """A :class:`JerkTrajectory` from a ``(3+, D)`` start (rows p [m], v [m/s], a [m/s^2],
    ENU world) and :class:`Segment` s."""
    start = np.asarray(start, float)
    D = start.shape[1]
    return JerkTrajectory(start[:3], [s.duration for s in segments],
                          np.array([s.jerk for s in segments], float).reshape(-1, D))


def state_at(start_time, start, segments, t):
    """``(p, v, a, j)`` rows ``(4, D)`` of a jerk trajectory that starts at ``start_time`` [s],
    at absolute time ``t`` [s]."""
    return np.vstack([x[0] for x in trajectory_of(start, segments).sample([t - start_time])])


def sum_of(t0, parts):
    """The sum of piecewise-constant-jerk trajectories from ``t0`` on, again one.

    Parameters
    ----------
    t0 : float
        Start of the sum (s); every part must start at or before it.
    parts : sequence of ``(start_time, JerkTrajectory)``

    Returns
    -------
    start : ndarray (4, D)
        p, v, a, j of the sum at t0.
    segments : tuple of Segment
        Pieces on the merged breakpoints (zero jerk after the last one).
    """
    knots = [0.0]
    for t_start, traj in parts:
        knots += list(np.cumsum(traj.durations) + t_start - t0)
    knots = np.unique(np.clip(knots, 0.0, None))
    knots = knots[np.concatenate([[True], np.diff(knots) > 1e-9])]
    mids = (knots[:-1] + knots[1:]) / 2
    start = sum(np.vstack([x[0] for x in traj.sample([t0 - t_start])]) for t_start, traj in parts)
    jerks = sum(traj.sample(mids + t0 - t_start)[3] for t_start, traj in parts)
    return start, tuple(Segment(float(d), j) for d, j in zip(np.diff(knots), np.atleast_2d(jerks)))


def with_stop(start, segments, generator):
    """``segments`` followed by ``generator``'s time-optimal brake from where they end: the
    whole motion a follower flies on a reference no later one replaces (it brakes where the
    pieces run out, :class:`~zeppelin_swarm.agent.tracking.ReferenceTracker`), so the motion a
    published plan commits its agent to. Pieces that end at rest are returned as they are.

    Parameters
    ----------
    start : array_like (3+, D)
        p, v, a at the start of the pieces.
    segments : sequence of Segment or (duration, jerk)
    generator : PrimitiveGenerator
        The limits of the brake (the followers': the virtual leader's).
    """
    segments = as_segments(segments)
    end = trajectory_of(start, segments).end
    if not np.abs(end[1:]).max() > 1e-9:
        return segments
    return segments + as_segments(generator.brake(end).segments)


def least_gap(a, b, t0, step=0.05):
    """The least distance [m] between two committed motions from ``t0`` [s] on.

    Parameters
    ----------
    a, b : (start_time [s], JerkTrajectory)
        Each must end at rest (:func:`with_stop`); after its end it stays where it stopped.
    t0 : float
        Absolute time [s] from which they are compared.
    step : float
        Sampling step [s] (at 1 m/s of closing speed, 5 cm).

    Returns
    -------
    gap : float
    at : float
        Absolute time [s] of the least distance.
    """
    (ta, ja), (tb, jb) = a, b
    end = max(ta + ja.duration, tb + jb.duration, t0)
    times = np.append(np.arange(t0, end, step), end)
    pa = ja.sample(np.maximum(times - ta, 0.0))[0]
    pb = jb.sample(np.maximum(times - tb, 0.0))[0]
    gaps = np.linalg.norm(pa - pb, axis=1)
    k = int(np.argmin(gaps))
    return float(gaps[k]), float(times[k])
