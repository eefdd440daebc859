"""Template switches (TRANSITION between templates): the moving slot offsets and the check
that decides whether a switch may start.

The offsets move from the old template to the new one by one jerk-limited rest-to-rest
primitive ``s(t)`` shared by every agent, ``Δp_i(t) = Δp_i^old + s(t) (Δp_i^new - Δp_i^old)``,
so every agent computes the same synchronised schedule without messages.
"""
from dataclasses import dataclass

import numpy as np

from .primitives import JerkTrajectory
from .safety import least_switch_gap, switch_check_times
from .trajectories import trajectory_of

__all__ = ['Transition', 'start_switch']


@dataclass(frozen=True)
class Transition:
    """A template switch: slot offsets ``old + s(t - start_time) (new - old)``.

    ``s`` (a 1-D :class:`JerkTrajectory` from 0 to 1, rest to rest) is the same for every agent,
    so the offsets of all slots move on straight lines, synchronised, and stay in the convex
    hull of the two footprints.
    """
    start_time: float
    source: str
    target: str
    old: np.ndarray              # (N, D)
    new: np.ndarray              # (N, D)
    s: JerkTrajectory

    @property
    def end_time(self):
        return self.start_time + self.s.duration

    def offsets(self, times):
        """Slot offsets ``(T, N, D)`` at absolute ``times`` (T,)."""
        local = np.minimum(np.asarray(times, float) - self.start_time, self.s.duration)
        sv = self.s.sample(local)[0][:, 0]
        return self.old[None] + sv[:, None, None] * (self.new - self.old)[None]

    def offset_trajectory(self, slot):
        """The offset of ``slot`` as a :class:`JerkTrajectory` from ``start_time``."""
        delta = self.new[slot] - self.old[slot]
        start = np.zeros((3, len(delta)))
        start[0] = self.old[slot]
        return JerkTrajectory(start, self.s.durations, self.s.jerks[:, :1] * delta[None])


def start_switch(generator, t0, formations, source, target, leader, common, settings,
                 current_fits, strict=False, fallback=False):
    """The switch from template ``source`` to ``target`` at ``t0`` [s], or None when it must
    be put off.

    It starts when the moving slots keep constraint (25) between them (``2 agent_radius +
    separation_margin`` apart, the leader being common to all) and, along the agreed leader,
    stay ``agent_radius + slot_margin`` inside the common region over the horizon; a switch
    that leaves the region is still started when the current template no longer fits
    (``current_fits`` False), since staying is no safer.

    Parameters
    ----------
    generator : PrimitiveGenerator
        A 1-D generator, re-limited here to the offsets' motion (``transition_limits`` over
        the largest offset change).
    t0 : float
    formations : Formations
    source, target : str
    leader : (start_time, w (4, D), segments)
        The agreed virtual-leader trajectory.
    common : Polytope
        The common region of the cycle.
    settings : CycleSettings
    current_fits : bool
        The agreed fits of this cycle hold ``source``.
    strict : bool
        Put the switch off whenever it leaves the region, even when ``source`` no longer fits
        (a switch started from a HOLD, at rest).
    fallback : bool
        The agreed leader is a fallback: the moving slots are checked along the whole rest of
        it and of the switch (:func:`~zeppelin_swarm.planning.safety.switch_check_times`),
        since no later cycle re-plans a fallback.

    Returns
    -------
    Transition or None
    """
    s = settings
    old = np.asarray(formations[source].offsets, float)
    new = np.asarray(formations[target].offsets, float)
    span = max(float(np.abs(new - old).max()), 1e-9)
    generator.__init__(1, *(lim / span for lim in s.transition_limits))
    rest = np.zeros((3, 1))
    end = rest.copy()
    end[0] = 1.0
    trans = Transition(t0, source, target, old, new, generator.plan(rest, end))
    # (25): pairwise distances of the moving slots (the leader is common to all)
    safe = least_switch_gap(old, new) >= 2 * s.agent_radius + s.separation_margin
    # the slots along the agreed leader stay in the common region over the horizon (a
    # fallback: over all of it)
    leader_end = leader[0] + sum(g.duration for g in leader[2])
    times = switch_check_times(t0, s.horizon, leader_end, trans.end_time, fallback)
    lead = trajectory_of(leader[1], leader[2]).sample(times - leader[0])[0]
    slots = lead[:, None, :] + trans.offsets(times)
    inside = common.contains(slots.reshape(-1, s.dimension), s.agent_radius + s.slot_margin).all()
    if not safe or (not inside and (current_fits or strict)):
        return None
    return trans
