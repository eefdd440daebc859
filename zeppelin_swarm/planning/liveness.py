"""Peer liveness of one agent's planner: who was heard, who is lost, who is dead for good.

A peer is *heard* in a cycle when anything of it arrives (a payload, refused or not, or a
plan, also one that came too late for its round): its planner runs. It is *lost* once it was
heard in none of the cycles that started in the last ``timeout`` seconds, and *dead* once it was
lost for longer than ``dead`` after it had been heard; dead is a latch (the peer stays lost even
when heard again: a planner back after that long holds a plan its peers have long left). A peer
not heard in this agent's first cycle is lost from the next one on, without waiting for the
timeout, but never dead: its planner has not started cycling yet (across hosts with 30 % loss
discovery took 4-16 s longer on some hosts than on others, and an agent that started alone
flew its slot for the timeout, 0.8 m, into a peer at rest at its start), so the swarm holds at
the start for it, and it starts with the swarm once heard. The agent itself is *stale* when its
own last decided cycle lies more than ``dead`` before the cycle it starts (it stalled: its
peers found it dead), also a latch. The cycle (:class:`~zeppelin_swarm.planning.cycle.CycleMachine`) owns one per agent, so
the mission simulator and the planner node judge liveness by the same rule.
"""
import math

import numpy as np

__all__ = ['PeerLiveness']


class PeerLiveness:
    """Heard / lost / dead peers, and this agent's own staleness, on the cycle clock.

    Parameters
    ----------
    peers : iterable of int
        The agents whose loss stops the swarm (every other agent).
    timeout : float
        ``peer_timeout`` [s]: heard in no cycle of the last ``timeout`` s -> lost (``inf``: never).
    dead : float
        ``peer_dead`` [s]: lost for longer than this -> dead, for good (``inf``: never).

    Attributes
    ----------
    lost, dead, unheard : frozenset of int
        As found by the last :meth:`check` (``dead`` and ``unheard``, the peers not heard
        since this agent's first cycle, are subsets of ``lost``).
    stale : bool
        This agent's own planner was silent longer than ``dead`` (latched).
    """

    def __init__(self, peers, timeout=np.inf, dead=np.inf):
        self.peers = frozenset(int(j) for j in peers)
        self.timeout, self.dead_after = float(timeout), float(dead)
        self.lost = self.dead = self.unheard = frozenset()
        self.stale = False
        self._t0 = None              # start of the cycle in progress (s)
        self._t0_before = None       # start of the cycle before it (s)
        self._t0_earlier = None      # and of the one before that (s)
        self._last_heard = {}        # peer -> t0 of the cycle it was last heard in (s)
        self._ever_heard = set()     # peers heard in some cycle
        self._t0_first = None        # start of this agent's first cycle (s)
        self._t_decided = None       # t0 of the last cycle this agent decided (s)

    def start(self, t0):
        """A cycle starts at ``t0`` [s]: the first one starts every peer's clock; a gap of
        more than ``dead`` since the last decided cycle makes this agent stale."""
        if self._t0 is not None and float(t0) > self._t0:
            self._t0_before, self._t0_earlier = self._t0, self._t0_before
        self._t0 = float(t0)
        if self._t0_first is None:
            self._t0_first = self._t0
        for j in self.peers:
            self._last_heard.setdefault(j, self._t0)
        if self._t_decided is not None and self._t0 - self._t_decided > self.dead_after:
            self.stale = True

    def heard(self, sender):
        """Anything from ``sender`` arrived (in the cycle in progress)."""
        if self._t0 is not None and sender in self.peers:
            self._last_heard[sender] = self._t0
            self._ever_heard.add(sender)

    def revive(self, peer):
        """``peer``'s planner started again (a new process: it announced a new start): it is
        neither lost nor dead from now, as if heard in the cycle in progress. The one way out
        of the dead latch: a planner that only stalled keeps its stale plan and never
        announces a start, so it stays dead; a new one joins the swarm afresh (it adopts the
        peers' agreement before it proposes anything, ``CycleMachine.join``)."""
        peer = int(peer)
        if peer not in self.peers:
            return
        if self._t0 is not None:
            self._last_heard[peer] = self._t0
        else:
            self._last_heard.pop(peer, None)
        self.dead = self.dead - {peer}
        self.lost = self.lost - {peer}

    def silent(self):
        """The peers heard in none of the cycle in progress and the two before it (a
        frozenset): a peer's plan of a cycle may arrive after the next one started, and with
        20 % of the messages lost two plans in a row go missing in 4 % of the cycles (three:
        0.8 %), so a shorter silence is no sign of a dead planner."""
        if self._t0_earlier is None:
            return frozenset()
        return frozenset(j for j, t in self._last_heard.items() if t < self._t0_earlier)

    def check(self):
        """Find the lost and dead peers at the start of the cycle in progress; returns
        ``lost``."""
        quiet = {j: self._t0 - t for j, t in self._last_heard.items()}
        self.dead = self.dead | {j for j, q in quiet.items()
                                 if q > self.dead_after and j in self._ever_heard}
        self.unheard = (self.peers - self._ever_heard if self._t0 > self._t0_first
                        and math.isfinite(self.timeout) else frozenset())
        self.lost = (frozenset(j for j, q in quiet.items() if q > self.timeout) | self.dead
                     | self.unheard)
        return self.lost

    def decided(self):
        """The cycle in progress was decided (its peers heard from this agent)."""
        self._t_decided = self._t0
