"""Target sequencing of a mission: the next target is given once the agreed virtual leader is
within ``target_radius`` of the current one at a cycle start. One rule for the mission
simulator, the planner node and the replay of a recording.
"""
import numpy as np

from ..planning.trajectories import trajectory_of

__all__ = ['TargetSequence', 'leader_position', 'targets_reached']


def leader_position(leader, t):
    """Position (D,) [m] at mission time ``t`` [s] of an agreed leader ``(start_time, w (4, D),
    segments)`` (``CycleMachine.leader``)."""
    t_l, w, segments = leader
    return trajectory_of(w, segments).sample([t - t_l])[0][0]


class TargetSequence:
    """The targets of a mission in order and which is current.

    Parameters
    ----------
    targets : (T, D) array
        Target positions [m, ENU world].
    radius : float
        ``target_radius`` [m].
    """

    def __init__(self, targets, radius):
        self.targets = np.asarray(targets, float)
        self.radius = float(radius)
        self.index = 0            # the current target (len(targets): all reached)
        self.reached = []         # mission times [s] at which each target was reached

    @property
    def done(self):
        return self.index >= len(self.targets)

    @property
    def current(self):
        """The target now aimed at, or None once all are reached."""
        return None if self.done else self.targets[self.index]

    def update(self, t, p):
        """The leader is at ``p`` (D,) at cycle start ``t`` [s]: True when that reaches the
        current target (the next one becomes current)."""
        if self.done:
            return False
        p = np.asarray(p, float)[:self.targets.shape[1]]
        if np.linalg.norm(p - self.targets[self.index]) > self.radius:
            return False
        self.reached.append(float(t))
        self.index += 1
        return True

    def advance(self, t, p, aim):
        """:meth:`update` at cycle start ``t`` [s] with the leader at ``p`` (D,) [m], and
        ``aim(target)`` (e.g. ``FormationNavigation.set_target``) at the next target when one
        was reached and another remains. Returns whether a target was reached."""
        if not self.update(t, p):
            return False
        if not self.done:
            aim(self.current)
        return True


    def skip_to(self, index, aim):
        """Make target ``index`` current (a planner that joined a swarm in flight takes its
        peers' target; the ones before count as reached, at no known time); ``aim`` as in
        :meth:`advance`. Returns whether the index moved."""
        index = min(int(index), len(self.targets))
        if index <= self.index:
            return False
        self.index = index
        if not self.done:
            aim(self.current)
        return True


def targets_reached(times, positions, targets, radius):
    """Times at which a leader at ``positions`` (each (D,) [m]) at the cycle starts ``times``
    reaches each target in order (the :class:`TargetSequence` rule, for a recorded flight)."""
    seq = TargetSequence(targets, radius)
    for t, p in zip(times, positions):
        seq.update(t, p)
    return seq.reached
