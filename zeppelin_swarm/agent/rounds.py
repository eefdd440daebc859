"""The round scheduler of one agent, and the in-process driver of many: one way to take an
:class:`~zeppelin_swarm.planning.cycle.CycleMachine` through its cycles, whatever carries the
payloads.

:class:`RoundScheduler` holds what a transport needs around the planner: payloads of a round
not yet open are buffered, a late one of an earlier round of the open phase is merged, and the
open round closes when every in-neighbour was heard or its deadline has passed. The clock is
passed in, so the planner node (DDS topics, wall-clock deadlines), the mission
simulator (a simulated network, rounds closed in lock step) and the tests run the same code.
:func:`run_cycle` drives one cycle of many agents in one process over it.
"""
import math

import numpy as np

__all__ = ['RoundScheduler', 'run_cycle', 'slot_end']


class RoundScheduler:
    """Rounds of the cycles of one agent's planner.

    Parameters
    ----------
    machine : zeppelin_swarm.planning.cycle.CycleMachine
        The agent's cycle.
    clock : callable ``() -> float``, optional
        The time [s] deadlines are measured on (the planner node: its ROS clock). Without it
        rounds close only when the driver says so (:meth:`close`).
    deadline : callable ``(cycle, round, opened) -> float``, optional
        When round ``round`` of ``cycle``, opened at ``opened`` (``clock()``), closes with
        in-neighbours still missing. Default: never by itself.

    Attributes
    ----------
    cycle, round : int or None
        The cycle and round in progress (None: idle between cycles).
    deadline : float
        When the open round closes with peers missing.
    late : int
        Payloads that came after their round closed (merged or dropped).
    """

    def __init__(self, machine, clock=None, deadline=None):
        self.machine = machine
        self._clock, self._deadline = clock, deadline
        self.cycle = self.round = None
        self.deadline = math.inf
        self.buffer = {}                 # (cycle, round) -> {sender: payload}
        self.late = 0

    @property
    def busy(self):
        """A cycle is in progress."""
        return self.cycle is not None

    def start(self, cycle, t0, own_pva, obstacles):
        """Start ``cycle`` at mission time ``t0``: the planner's round-0 payload to send."""
        self.buffer = {k: v for k, v in self.buffer.items() if k[0] >= cycle}
        out = self.machine.start_cycle(cycle, t0, own_pva, obstacles).outgoing
        self.cycle = cycle
        self._open(0)
        return out

    def _open(self, k):
        self.round = k
        if self._deadline is None or self._clock is None:
            self.deadline = math.inf
        else:
            self.deadline = self._deadline(self.cycle, k, self._clock())
        for sender, payload in sorted(self.buffer.pop((self.cycle, k), {}).items()):
            self.machine.receive(k, sender, payload)

    def receive(self, sender, payload):
        """A peer's payload, whenever it arrives. Returns what became of it: ``'taken'`` (for
        the open round), ``'refused'`` (the planner refused it: wrong phase, duplicate, size),
        ``'buffered'`` (for a round not yet open), ``'merged'`` (late for its round, not for its
        phase: the planner merges it, ``machine.merged_late``) or ``'late'`` (dropped). Every
        one of them shows that the sender's planner runs (``machine.liveness``): at 30 % loss
        across hosts a peer's payloads can all come after their rounds for a second, and it is
        not lost for that."""
        self.machine.liveness.heard(sender)
        key = (payload.cycle, payload.round)
        if self.cycle is not None and key == (self.cycle, self.round):
            return 'taken' if self.machine.receive(self.round, sender, payload) else 'refused'
        if self.cycle is None or key > (self.cycle, self.round):
            self.buffer.setdefault(key, {})[sender] = payload
            return 'buffered'
        self.late += 1
        if (key[0] == self.cycle and 0 <= key[1] < self.round
                and self.machine.phase(key[1]) == self.machine.phase(self.round)):
            self.machine.receive(key[1], sender, payload)
            return 'merged'
        return 'late'

    def due(self):
        """The open round can close: every in-neighbour heard, or its deadline passed."""
        if self.cycle is None:
            return False
        return not self.machine.missing() or (self._clock is not None
                                         and self._clock() >= self.deadline)

    def close(self):
        """Close the open round (in-neighbours still missing are left out of it): the next
        round's payload to send, or None when the cycle is decided (``machine.reference``,
        ``machine.plan``)."""
        out = self.machine.finish_round(self.round)
        if out is None:
            self.abandon()           # decided: idle until the next cycle
        else:
            self._open(self.round + 1)
        return out

    def abandon(self):
        """Leave the cycle in progress (after its decision, or given up at a deadline miss: the
        planner then keeps the state the last decided cycle left, so the previously agreed
        reference stays in force)."""
        self.cycle = self.round = None
        self.deadline = math.inf


def run_cycle(schedulers, cycle, t0, states, obstacles, deliver=None, deliver_plan=None,
              clock=None, spent=None, sent=None):
    """One cycle of every agent in one process, round by round in lock step.

    Parameters
    ----------
    schedulers : dict[int, RoundScheduler or CycleMachine]
        The agents that run, by id (an agent left out sends and receives nothing); a bare
        machine is given a scheduler for this cycle.
    cycle : int
    t0 : float
    states : dict[int, array_like (3, D)]
        Each agent's measured ``[p, v, a]``.
    obstacles : sequence or dict[int, sequence]
        Obstacle vertex arrays (the same for all, or per agent).
    deliver : callable ``(round, sender, receiver) -> bool``, optional
        False drops that payload (message loss); default: everything arrives. Called for each
        receiver in ``schedulers`` order and each of its in-neighbours in the planner's order.
    deliver_plan : callable ``(sender, receiver) -> bool``, optional
        The same for the plans, which go to every other running agent (constraint (25), as the
        planner node subscribes to every peer's ``plan``).
    clock : callable, optional
        A monotonic clock (s); with ``spent``, each agent's compute time is added there.
    spent : dict[int, float], optional
    sent : callable ``(round, sender, payload)``, optional
        Sees every payload an agent sends, as its planner node publishes it (e.g. to record
        the flight).

    Returns
    -------
    dict[int, ReferenceData]
    """
    def timed(i, work):
        if clock is None or spent is None:
            return work()
        tic = clock()
        out = work()
        spent[i] = spent.get(i, 0.0) + clock() - tic
        return out

    schedulers = {i: s if isinstance(s, RoundScheduler) else RoundScheduler(s)
                  for i, s in schedulers.items()}
    out = {i: timed(i, lambda s=s, i=i: s.start(
        cycle, t0, states[i], obstacles[i] if isinstance(obstacles, dict) else obstacles))
        for i, s in schedulers.items()}
    def announce(k, out):
        if sent is not None:
            for i, payload in out.items():
                if payload is not None:
                    sent(k, i, payload)
    announce(0, out)
    rounds = {s.machine.rounds(cycle) for s in schedulers.values()}
    if len(rounds) != 1:
        raise ValueError(f'agents disagree on the rounds of cycle {cycle}: {sorted(rounds)}')
    for k in range(rounds.pop()):
        for i, s in schedulers.items():
            def receive_all(s=s, i=i):
                for j in s.machine.in_neighbors:
                    if out.get(j) is not None and (deliver is None or deliver(k, j, i)):
                        s.receive(j, out[j])
            timed(i, receive_all)
        out = {i: timed(i, s.close) for i, s in schedulers.items()}
        announce(k + 1, out)
    for i, s in schedulers.items():
        if s.machine.plan is not None:
            for j, peer in schedulers.items():
                if j != i and (deliver_plan is None or deliver_plan(i, j)):
                    peer.machine.receive_plan(i, s.machine.plan)
    return {i: s.machine.reference for i, s in schedulers.items()}


def slot_end(k, rounds, d, budget):
    """End of round ``k``'s slot after the cycle start [s], for deadlines on a clock.

    ``budget`` [s] (the planner node: ``cycle_budget`` x the period) is shared by the
    ``rounds`` rounds of the cycle, weighted by what the peers compute before they send: IRIS
    before round 0 (3), the PSO before round ``d`` (6), a forward of what arrived before every
    other round (1).
    """
    weights = np.ones(rounds)
    weights[0], weights[d] = 3.0, 6.0
    return budget * weights[:k + 1].sum() / weights.sum()
