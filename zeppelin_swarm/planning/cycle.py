"""The framework cycle of Section 4.4 as a per-agent state machine fed by plain data.

One :class:`CycleMachine` per agent. A cycle starts at t0 and runs a fixed sequence of
communication rounds with the in-neighbours (d rounds per phase: the graph diameter, plus
slack rounds so that a payload late on the longest path still reaches everyone):

====================  ==========================================================================
rounds                what is exchanged
====================  ==========================================================================
0 .. d-1              :class:`HyperplanesData`: Algorithm 2 on the IRIS regions (steps 1-2)
d .. 2d-1             :class:`ProposalData`: each agent's PSO leader proposal, then the best one
                      seen so far is forwarded (steps 3-4: the least ``(cost, agent_id)`` wins)
2d .. 3d-1            :class:`VoteData`: which templates fit the common region at t0 + dt3
                      (step 5), only on formation cycles (``cycle % formation_every == 0``)
====================  ==========================================================================

After the last round the agent holds a :class:`ReferenceData` (what its follower tracks) and its
own plan :class:`PlanData` to publish for the peers' inter-agent constraint (25): the MPC plan in
the transition and individual modes, its slot along the agreed leader in formation. The mission
simulator (in-process network) and the planner node (DDS topics, round deadlines) drive it the
same way::

    run = machine.start_cycle(cycle, t0, own_pva, obstacles)   # a CycleRun
    out = run.outgoing
    for k in range(machine.rounds(cycle)):
        ... deliver ``out`` to the out-neighbours; for each in-neighbour payload:
        machine.receive(k, sender, payload)
        out = machine.finish_round(k)
    ref, plan = machine.reference, machine.plan     # of machine.outcome, a CycleOutcome

A peer whose payload misses a round is simply left out of that round. With no loss every agent
ends a cycle with the same common region, the same leader trajectory and the same template.

What lives where: :class:`CycleMachine` keeps what spans cycles (the agreed leader, the
template flown, a switch under way, the peers' plans, :class:`PeerLiveness`, counters); the
:class:`CycleRun` that :meth:`CycleMachine.start_cycle` returns holds one cycle's inputs and
what its rounds add (own region, intersector, best proposal seen, agreed fits), and is left
alone once decided; the decision is the frozen :class:`CycleOutcome` (reference, plan, mode,
regions, agreement, hold reason). The mode rules are the pure
:func:`~zeppelin_swarm.planning.modes.decide_mode`; switches are
:mod:`~zeppelin_swarm.planning.transition`'s; the data classes live in
:mod:`~zeppelin_swarm.planning.cycle_state`.

Length (~900 lines): what is left here (~520 lines before joining, issue 15) are the steps
of one cycle (region seeding, proposal, vote, decision, the plan of each mode, the reference) and
joining a swarm in flight (:meth:`CycleMachine.join`), each reading and writing the machine's
cross-cycle state (leader, template, switch, joining); splitting them further would pass that
state around as arguments without making a step testable on its own that is not already (the
mode rules are :mod:`~zeppelin_swarm.planning.modes`, tested as a table). The join's few
methods could move to a mixin if it grows.
"""
import time
from dataclasses import replace
from typing import Callable, Optional

import numpy as np

from .cycle_state import CycleOutcome, CycleRun, CycleSettings
from .formations import Formations, slot_positions
from .intersection import Intersector
from .iris import SeedInObstacle, hulls_within, iris_region
from .liveness import PeerLiveness
from .modes import ModeInputs, decide_mode, own_plan_hold_reason
from .primitives import PrimitiveGenerator
from .protocol import (HyperplanesData, Mode, MPCResult, PlanData, ProposalData,
                       ReferenceData, VoteData, agreed_proposal, as_segments)
from .trajectories import least_gap, state_at, sum_of, trajectory_of, with_stop
from .safety import sensed_bounds
from .transition import Transition, start_switch

__all__ = ['CycleMachine', 'AT_REST']

#: A reference is at rest on a slot within this [m, m/s, m/s^2] (:meth:`CycleMachine._reference_on`):
#: entered from there, the low-gain loop strays by at most ~1.1 + 1.3 + 0.18 = 2.6 mm (its
#: free-response gains from a position, velocity and acceleration error, Scenario 1's
#: follower; docs/planning.md "The way back to a slot converges").
AT_REST = 1e-3


class CycleMachine:
    """The Section 4.4 cycle of one agent across cycles (see the module docstring).

    Parameters
    ----------
    agent_id : int
    slot : int
        Row of the template offsets that belongs to this agent.
    in_neighbors : iterable of int
        Agents whose payloads this one receives.
    diameter : int
        d, the rounds per phase (>= 1): at least the graph diameter, so that every value
        reaches every agent (Algorithm 2); more rounds leave slack for late payloads.
    formations : Formations
    settings : CycleSettings
    propose_leader : callable ``(t0, start (4, D), region: Polytope, formation, offsets)
        -> MPCResult``
        The PSO leader planner (step 3). ``formation`` is the template the swarm flies or
        switches to (None: individual), ``offsets(times (T,)) -> (T, K, D)`` the slot offsets
        around the leader at absolute times (a transition's moving offsets; ``times = inf``
        gives the final ones): the leader must keep them inside ``region``. Called with
        ``stop=True`` when a peer is lost (``settings.peer_timeout``): the leader must then
        come to rest, inside ``region``, as soon as it can.
    plan_agent : callable ``(t0, start (3, D), goal (3, D), region: Polytope | None,
        peer_plans: dict[int, PlanData]) -> MPCResult``
        The agent's own MPC (individual mode and the way back to a slot); called with
        ``stop=True`` in a stop for a joining planner (:meth:`join`): then the plan must end
        at rest at ``goal``.
    leader_start : (float, array_like (4, D))
        Time and state w of the virtual leader before the first cycle (at rest: no segments).
    formation : str or None
        The template flown at the start (None: individual); the agents start on its slots.
    lookahead : callable ``(t0, w0 (4, D), formation) -> points (k, D)``, optional
        Where the swarm intends to go next (e.g. descent of the template's navigation
        function from the leader). The own IRIS region, seeded at the leader, is required to
        hold the flown footprint around it and the longest leading run of these points whose
        hull keeps ``agent_radius`` from every seen obstacle, so the region reaches ahead along
        the path (into a corridor) and always holds the formation.
    reachable : callable ``(formation, points (n, D)) -> bool (n,)``, optional
        Whether the template can still travel from a point to the current target (e.g. its
        navigation function is finite there); a template that cannot does not fit (step 5), so
        the swarm switches before a passage too narrow for it, not in front of it.
    brake : callable ``(start (3, D)) -> segments``, optional
        The agent's time-optimal stop at its own limits. A HOLD with no plan of its own (no
        region, or no leader) then tracks this brake and publishes it for (25); without it the
        HOLD reference is rest where the hold began, which the low-gain law (6) approaches
        slowly (an agent at 0.6 m/s overshoots it).
    peers : iterable of int, optional
        Every other agent of the swarm (default: the in-neighbours): the ones whose loss
        (nothing heard for ``settings.peer_timeout``) stops the swarm.
    stop : PrimitiveGenerator, optional
        The brake a follower flies where its reference's pieces run out (the virtual leader's
        limits). With it, every plan is checked before it is flown against the last plan of
        every silent peer (heard nothing of in this cycle and the two before,
        :meth:`PeerLiveness.silent`), continued by this brake (what that plan commits the peer
        to if nothing more comes from it,
        :func:`~zeppelin_swarm.planning.trajectories.with_stop`): a plan that comes within
        ``2 agent_radius + separation_margin`` of one is not flown; the agent holds on the
        rest of its own last plan if that keeps the distance, else on whichever keeps farther,
        that or a brake from where it is. A peer whose planner went silent is thus kept clear
        of where its last plan takes it from the third or fourth cycle it is silent in, before
        the swarm finds it lost
        (``peer_timeout``). Peers heard of lately fly this cycle's agreement (a switch moves
        every slot at once; a lost plan is no sign of a dead planner), so they are not
        checked. Not caught (measured on random planner deaths, docs/planning.md): plans
        made in the cycles before a peer counts as silent, a holding agent's plan by peers
        that do not hold, and a disagreement that gives two agents different leaders.

    Attributes
    ----------
    run : CycleRun or None
        The cycle in progress, or the last one started.
    outcome : CycleOutcome or None
        The last decided cycle (an abandoned cycle leaves it in force).
    liveness : PeerLiveness
    mode, formation, transition
        The mode decided last, the template flown, the switch under way (or None).
    paused : bool
        Set by the caller while the mission is paused: the agent proposes a stop.
    rejected, merged_late, postponed : int
        Payloads refused; payloads of an earlier round of the phase merged; switches put off.
    conflicts : int
        Plans not flown because they came too close to a silent peer's last plan (``stop``).
    """

    def __init__(self, agent_id, slot, in_neighbors, diameter, formations, settings,
                 propose_leader: Callable, plan_agent: Callable, leader_start,
                 formation: Optional[str] = None, lookahead: Optional[Callable] = None,
                 reachable: Optional[Callable] = None, brake: Optional[Callable] = None,
                 peers=None, stop: Optional[PrimitiveGenerator] = None):
        self.agent_id, self.slot = int(agent_id), int(slot)
        self.in_neighbors = frozenset(int(j) for j in in_neighbors)
        peers = (self.in_neighbors if peers is None
                 else frozenset(int(j) for j in peers) - {self.agent_id})
        self.liveness = PeerLiveness(peers, settings.peer_timeout, settings.peer_dead)
        self.paused = False
        self.d = max(1, int(diameter))
        self.formations: Formations = formations
        self.settings: CycleSettings = settings
        self._propose, self._plan_agent = propose_leader, plan_agent
        self._lookahead, self._reachable, self._brake = lookahead, reachable, brake
        t, w = leader_start
        w = np.zeros((4, settings.dimension)) + np.asarray(w, float).reshape(4, -1)
        self._leader = (float(t), w, ())
        self._silence = None     # (last cycle no in-neighbour was heard, the leader before)
        if formation is not None:
            formations.index(formation)          # KeyError names an unknown template
        self.formation = formation
        self.mode = Mode.FORMATION if formation is not None else Mode.INDIVIDUAL
        self.transition: Optional[Transition] = None
        self._s_gen = PrimitiveGenerator(1, 1.0, 1.0, 1.0)
        self._streak = (0,) * len(formations)
        self.peer_plans = {}
        self._stop_gen, self._committed = stop, {}
        self.conflicts = 0
        self.rejected = 0
        self.merged_late = 0
        self.postponed = 0
        # the mission target aimed at (set by the caller each cycle; sent with the proposal)
        self.target = 0
        # joining: this planner (re)started while its peers fly (:meth:`join`); the peers
        # whose proposals said they join, with the t0 of the cycle each was last seen in
        # (remembered for peer_timeout: a joiner that misses a cycle or two still stops the
        # swarm; one silent for longer is lost, which stops it too)
        self.joining, self._join_adopted = False, False
        self._seen_joining, self.joining_peers = {}, frozenset()
        # set by the caller: the own vehicle reports a stale state (its follower's commands
        # stopped and it brakes by itself): the agent holds on that brake, stops the swarm
        # and, once commanded again, rejoins (back to its slot while the swarm rests)
        self.vehicle_lost = False
        # ... and its state is measured meanwhile (the failsafe brake flown, not a lost link's
        # last position): flown in FORMATION, the agent's proposals are that brake less its
        # slot offset (:meth:`_failsafe_leader`), and every slot brakes with the vehicle
        self.vehicle_measured = False
        self._failsafe_offset = None    # the slot offset of the failsafe leader, once begun
        self._on_switch_slot = False    # the last decided cycle flew the running switch's slot
        self.run: Optional[CycleRun] = None
        self.outcome: Optional[CycleOutcome] = None

    # -- schedule ----------------------------------------------------------------------------
    def is_vote_cycle(self, cycle):
        return cycle % max(1, self.settings.formation_every) == 0

    def rounds(self, cycle):
        """Number of rounds of ``cycle``: 2 d, or 3 d on formation cycles."""
        return self.d * (3 if self.is_vote_cycle(cycle) else 2)

    def phase(self, round_):
        """``'hyperplanes'``, ``'proposal'`` or ``'vote'`` for a round of the current cycle."""
        return ('hyperplanes', 'proposal', 'vote')[round_ // self.d]

    def missing(self):
        """In-neighbours not heard from in the current round."""
        return set(self.in_neighbors - (self.run.heard if self.run is not None else set()))

    # -- what the last decided cycle left ----------------------------------------------------
    @property
    def reference(self):
        """The :class:`ReferenceData` of the last decided cycle (None before the first)."""
        return None if self.outcome is None else self.outcome.reference

    @property
    def plan(self):
        """The :class:`PlanData` of the last decided cycle (None: nothing to publish)."""
        return None if self.outcome is None else self.outcome.plan

    @property
    def agreed(self):
        """The proposal the last decided cycle agreed on (:class:`ProposalData`)."""
        return None if self.outcome is None else self.outcome.agreed

    @property
    def leader(self):
        """The agreed virtual-leader trajectory ``(start_time, start (4, D), segments)``."""
        return self._leader

    @property
    def heading(self):
        """The template the swarm flies or switches to (None: individual)."""
        return self.transition.target if self.transition is not None else self.formation

    def leader_from(self, t, leader=None):
        """The agreed leader trajectory (or ``leader``, ``(start_time, start, segments)``) cut
        at time ``t``: ``(start (4, D), segments)`` (no segments once its pieces are over)."""
        t_l, w_l, segs = self._leader if leader is None else leader
        return sum_of(t, [(t_l, trajectory_of(w_l, segs))])

    def offsets_at(self, times):
        """Slot offsets ``(T, K, D)`` around the leader at absolute ``times`` (T,): the moving
        offsets of a transition, the template's, or the leader point alone (individual)."""
        times = np.atleast_1d(np.asarray(times, float))
        if self.transition is not None:
            return self.transition.offsets(times)
        off = (np.asarray(self.formations[self.formation].offsets, float)
               if self.formation is not None else np.zeros((1, self.settings.dimension)))
        return np.broadcast_to(off, (len(times),) + off.shape)

    # -- joining a swarm in flight -------------------------------------------------------------
    def join(self):
        """This planner (re)started while its peers fly: it knows nothing of their agreed
        leader, template or target, and its vehicle stands where its follower stopped it.

        Until it has joined it only listens: no region of its own (the area's bounds, which
        shrink no peer's), a proposal that cannot win (infeasible, no pieces) flagged
        ``joining`` and ``stop``, so that its peers stop the swarm for it. From the first agreed
        proposal of a peer that carries a leader (not a listener like itself; a peer that
        flies back to its slot for it flags ``joining`` too and holds the swarm's leader) it
        takes the leader, the template the proposer flies (or switches to) and the proposer's
        target; it then flies back to its slot by its own MPC, checked against the peers'
        plans (25), while the swarm rests (allowed in this stop: every peer's plan is fresh,
        none is lost). Once its way back is at rest on the slot it flies FORMATION and proposes
        as any agent: the peers stop stopping for it a cycle later."""
        self.joining, self._join_adopted = True, False

    def peer_restarted(self, peer):
        """``peer``'s planner announced a new start (a new process): it is revived from the
        dead latch (:meth:`PeerLiveness.revive`); it joins by :meth:`join`, and this agent, if
        off its slot (not in FORMATION), goes back to it first too (:meth:`_resettle`)."""
        self.liveness.revive(peer)
        self._resettle()

    def _resettle(self):
        """A peer joins the swarm (restarted, or its vehicle back from a failsafe): an agent
        not in FORMATION -- holding off its slot since the stop, say -- flags ``joining`` too
        and flies back to its slot while the swarm rests, so that the swarm resumes with every
        agent on its slot, not with some flying back by their own MPC past peers that fly
        formation and do not avoid them. The flag rests on the agent's own state (it drops
        once settled), so two agents cannot keep each other stopped."""
        if self.mode != Mode.FORMATION and not self.joining and not self.liveness.stale:
            self.joining, self._join_adopted = True, True

    @property
    def listening(self):
        """Whether this planner proposes nothing and sends no region: stale, or joining and
        not yet holding the peers' agreement."""
        return self.liveness.stale or (self.joining and not self._join_adopted)

    def _adopt_swarm(self, agreed):
        """A joining planner takes the template and target of an agreed proposal (the leader
        is adopted as by any agent)."""
        self.target = int(agreed.target)
        self.formation = agreed.formation or None
        if self.formation is not None:
            self.formations.index(self.formation)        # KeyError: not a template of ours
        self.transition, self._streak = None, (0,) * len(self.formations)
        self._join_adopted = True

    # -- the cycle ---------------------------------------------------------------------------
    def start_cycle(self, cycle, t0, own_pva, obstacles):
        """Step 1: the own IRIS region; returns the new :class:`CycleRun` (its ``outgoing``:
        the round-0 :class:`HyperplanesData`).

        Parameters
        ----------
        cycle : int
        t0 : float
            Cycle start (s, shared clock).
        own_pva : array_like (3, D)
            The agent's measured p (m), v (m/s), a (m/s^2).
        obstacles : sequence of array_like (k, D)
            Obstacles as vertex arrays; those beyond ``sensing_radius`` of the agent are unseen.
        """
        s = self.settings
        tic = time.perf_counter()
        t0 = float(t0)
        self.liveness.start(t0)
        keep = (s.peer_timeout if np.isfinite(s.peer_timeout) else 1.0)
        self._seen_joining = {j: t for j, t in self._seen_joining.items() if t0 - t <= keep}
        self.joining_peers = frozenset(self._seen_joining)
        own = np.asarray(own_pva, float).reshape(3, s.dimension)
        obstacles = [np.asarray(V, float).reshape(-1, s.dimension) for V in obstacles]
        w0 = state_at(*self._leader, t0)
        if self.transition is not None and t0 >= self.transition.end_time:
            # the switch is over: FORMATION for an agent that flew its moving slot; one off it
            # (it held, or flew back by the own MPC) goes on by the own MPC until settled
            self.formation = self.transition.target
            if self.mode == Mode.TRANSITION and self._on_switch_slot:
                self.mode = Mode.FORMATION
            self.transition = None
        stale = self.listening
        # The region is seeded at the virtual leader (the swarm's reference point, known alike
        # to all, so the regions overlap) and holds the footprint and the path ahead; at the
        # agent itself when the leader is blocked.
        region = None if stale else self._seeded_region(t0, w0, own, obstacles)
        if stale:              # no region of its own (its leader is out of date): the bounds
            intersector = Intersector(*s.bounds)            # only, which shrink no peer's
        elif region is not None:
            intersector = Intersector(region.A, region.b)
        else:                                      # nowhere to stand: an empty set, HOLD later
            eye = np.eye(s.dimension)
            intersector = Intersector(np.vstack([eye[:1], -eye[:1]]), np.array([-1.0, 0.0]))
        timings = {'iris_ms': 1e3 * (time.perf_counter() - tic)}
        normals, offsets = intersector.outgoing()
        self.run = CycleRun(int(cycle), t0, own, obstacles, w0, region, intersector,
                            HyperplanesData(self.agent_id, int(cycle), 0, normals, offsets),
                            timings)
        return self.run

    def _footprint(self):
        """Every slot offset the flown formation may take this cycle, ``(K, D)``."""
        if self.transition is not None:
            return np.vstack([self.transition.old, self.transition.new])
        return self.offsets_at([0.0])[0]

    def _iris(self, seed, own, obstacles, required=None):
        s = self.settings
        try:
            area = sensed_bounds(s.bounds, own[0], s.sensing_radius)
            return iris_region(seed, obstacles, area, sensing_radius=s.sensing_radius,
                               sensing_centre=own[0], required=required, margin=s.agent_radius)
        except SeedInObstacle:
            return None

    def _seeded_region(self, t0, w0, own, obstacles):
        """The own region: IRIS at the leader, required to hold the footprint around it and the
        longest leading run of look-ahead points whose hull is clear of the seen obstacles by
        the agent radius (the footprint alone, or only the seed, when even that is not)."""
        r = self.settings.agent_radius
        seen = [V for V, near in zip(obstacles, hulls_within(obstacles, own[:1],
                                                              self.settings.sensing_radius))
                if near]
        foot = w0[0] + self._footprint()
        ahead = np.zeros((0, self.settings.dimension))
        if self._lookahead is not None:
            ahead = np.atleast_2d(np.asarray(self._lookahead(t0, w0, self.heading), float))
        required = None
        for k in range(len(ahead), -1, -1):
            pts = np.vstack([foot, ahead[:k]])
            if not hulls_within(seen, pts, r).any():
                required = pts
                break
        region = self._iris(w0[0], own, obstacles, required)
        if region is None and required is not None:
            region = self._iris(w0[0], own, obstacles)
        return region if region is not None else self._iris(own[0], own, obstacles)

    def receive(self, round_, sender, payload):
        """Take an in-neighbour's payload of round ``round_``; False (and counted) if refused.

        A payload of an earlier round of the current phase (it missed its deadline) is still
        merged: every phase is monotone (hyperplanes only shrink the region, the best proposal
        only gets better, a vote only clears fits), so it can only bring the agent closer to
        what its peers decide; it does not count as heard in the current round.
        """
        run = self.run
        self.liveness.heard(sender)
        if (isinstance(payload, ProposalData) and payload.joining and run is not None
                and payload.cycle == run.cycle and payload.agent_id != self.agent_id):
            self._seen_joining[int(payload.agent_id)] = run.t0    # direct or forwarded
        cur = run.round if run is not None else 0
        ok = (run is not None and 0 <= round_ <= cur < self.rounds(run.cycle)
              and self.phase(round_) == self.phase(cur)
              and sender in self.in_neighbors
              and not (round_ == cur and sender in run.heard)
              and getattr(payload, 'cycle', None) == run.cycle
              and getattr(payload, 'round', None) == round_)
        kind = self.phase(round_) if ok else None
        if kind == 'hyperplanes' and isinstance(payload, HyperplanesData):
            run.intersector.merge(payload.normals, payload.offsets)
        elif kind == 'proposal' and isinstance(payload, ProposalData):
            if agreed_proposal((run.best, payload)) is not run.best:   # strictly better
                run.best = payload
        elif kind == 'vote' and isinstance(payload, VoteData) and \
                len(payload.fits) == len(run.fits):
            run.fits = tuple(a and bool(b) for a, b in zip(run.fits, payload.fits))
        else:
            self.rejected += 1
            return False
        run.sources.add(sender)
        if round_ == cur:
            run.heard.add(sender)
        else:
            self.merged_late += 1
        return True

    def finish_round(self, k):
        """Close round ``k``; returns the payload of round k + 1, or None when decided."""
        run = self.run
        if run is None or k != run.round:
            raise ValueError(f'finish_round({k}) but the current round is '
                             f'{None if run is None else run.round}')
        d, last = self.d, self.rounds(run.cycle) - 1
        run.round, run.heard = k + 1, set()
        if k == d - 1:
            self._propose_own(run)
        if k == last:
            self._decide(run)
            return None
        if k == 2 * d - 1:
            self._vote_own(run)
        if k + 1 < d:
            normals, offsets = run.intersector.outgoing()
            return HyperplanesData(self.agent_id, run.cycle, k + 1, normals, offsets)
        if k + 1 < 2 * d:
            return replace(run.best, round=k + 1)
        return VoteData(self.agent_id, run.cycle, k + 1, self.formation or '', run.fits)

    def receive_plan(self, sender, plan):
        """Store a peer's latest :class:`PlanData` (for constraint (25)); False if older."""
        old = self.peer_plans.get(sender)
        self.liveness.heard(sender)
        if sender == self.agent_id or (old is not None and old.cycle > plan.cycle):
            return False
        self.peer_plans[sender] = plan
        return True

    # -- steps -------------------------------------------------------------------------------
    def _propose_own(self, run):
        """Steps 2-3: the common region is final; PSO proposal for the leader from w(t0). A
        peer lost (or the mission paused) makes it a stop; a stale planner's leader is long
        out of date: it proposes a stop that any peer's feasible stop beats."""
        tic = time.perf_counter()
        run.common = run.intersector.polytope
        lost = self.liveness.check()
        stale = self.listening
        joining = bool(self.joining_peers) or self.joining or self.vehicle_lost
        stop = {'stop': True} if lost or self.paused or joining else {}
        start, plan = run.w0, MPCResult(np.inf, False, ())
        # No in-neighbour heard in the hyperplane rounds: no proposal will be heard either, so
        # the own one, flagged isolated when it has a leader to fly, wins wherever it is
        # forwarded (ProposalData.key), and whoever hears it flies what this agent flies (ring
        # planner 2 killed: agent 3 flew its own leader, 4 a cheaper one, 0.18 m apart)
        alone = bool(self.in_neighbors) and not run.sources
        failsafe = self._failsafe_leader(run)
        if failsafe is not None:
            start, segments = failsafe
            plan = MPCResult(0.0, True, segments)
        elif not stale and run.region is not None:
            run.common_empty = run.common.is_empty()
            kept = self._leader_kept(run, alone, bool(stop))
            if kept is not None:
                start, segments = kept
                plan = MPCResult(0.0, True, segments)
            elif not run.common_empty:
                plan = self._propose(run.t0, run.w0, run.common, self.heading, self.offsets_at,
                                     **stop)
        best = ProposalData(self.agent_id, run.cycle, self.d, float(plan.cost),
                            bool(plan.feasible), start, as_segments(plan.segments),
                            bool(lost) or stale or self.paused or joining, self.target,
                            self.heading or '', self.joining, failsafe=failsafe is not None)
        run.best = replace(best, isolated=alone and best.adopted)   # a leader to fly
        run.timings['proposal_ms'] = 1e3 * (time.perf_counter() - tic)

    def _failsafe_leader(self, run):
        """``(start (4, D), segments)`` of the leader whose slot is this agent's vehicle on its
        failsafe brake, ``w(t) = b(t) - Δp_i`` (b: the brake at the leader's limits from the
        measured state at t0, what the vehicle flies by itself once its follower's commands
        stopped), while the vehicle is lost with its state measured and the agent was in
        FORMATION when it was lost; else None. Agreed (it wins: ``ProposalData.failsafe``),
        every slot ``w + Δp_k`` keeps the template's spacing to the braking vehicle until it
        rests. A plain stop of the agreed leader, begun a cycle or two after the vehicle's own
        brake and from an accelerating leader, ran the slot behind 0.13-0.5 m farther, into the
        vehicle (a follower killed in Scenario 2's line: 0.173 m in process, 0.014 m as
        processes)."""
        if not (self.vehicle_lost and self.vehicle_measured) or self._stop_gen is None:
            self._failsafe_offset = None
            return None
        if self._failsafe_offset is None:
            if (self.mode != Mode.FORMATION or self.formation is None
                    or self.transition is not None):
                return None
            self._failsafe_offset = self._offset(self.formation)
        segments = as_segments(self._stop_gen.brake(run.own).segments)
        start = np.zeros((4, self.settings.dimension))
        start[:3] = run.own
        start[0] = start[0] - self._failsafe_offset
        if segments:
            start[3] = segments[0].jerk
        return start, segments

    def _leader_kept(self, run, alone, stop):
        """From the second cycle in a row that this agent heard no in-neighbour (``alone``)
        on, the leader agreed before that silence, cut at t0 (``(start (4, D), segments)``, while
        its pieces last, not in a stop and not in a switch); else None. An in-neighbour silent
        that long has most likely died, and its follower flies on the last leader it had (then
        brakes it, as the stop after ``peer_timeout`` does), so the slots that follow this one
        keep the template's spacing to its slot (``bench planner-deaths`` 23 of 24 safe,
        against 20 with the isolated agent's own proposal). The first silent cycle it proposes
        afresh: one cycle's payloads all lost looks the same, and flying the old leader then,
        whoever missed the proposal flying a new one, made lossy flights less safe. In a
        switch the dead agent's follower brakes its moving slot, not the template, so the old
        leader keeps no spacing (Scenario 2, agent 1 dead in a switch: 0.151 m with it)."""
        if not alone:
            self._silence = None
            return None
        again = self._silence is not None and self._silence[0] == run.cycle - 1
        self._silence = (run.cycle, self._silence[1] if again else self._leader)
        if not again or stop or self.transition is not None:
            return None
        start, segments = self.leader_from(run.t0, self._silence[1])
        return (start, segments) if segments else None

    def _leader_after_agreement(self, run):
        if run.best.adopted:
            return (run.t0, run.best.start, run.best.segments)
        return self._leader

    def _vote_own(self, run):
        """Step 5: which templates fit the common region around the leader at t0 + dt3 (every
        row (a, b): ``max_k a . (p + Δp_k) + r |a| <= b``) and can reach the target from there;
        when none fits there, the flown one counts if it fits around the leader now."""
        leader = self._leader_after_agreement(run)
        p3 = state_at(*leader, run.t0 + self.settings.dt3)[0]
        fits = self.formations.fits_all(run.common, p3, self.settings.agent_radius)
        if not any(fits) and self.formation is not None:
            # e.g. an agreed brake (fallback) that stops beyond the region: the flown template
            # still fits where the leader is now, so it is kept rather than flying individually
            now = self.formations.fits_all(run.common, run.w0[0], self.settings.agent_radius)
            k = self.formations.index(self.formation)
            fits = tuple(ok or (n == k and now[k]) for n, ok in enumerate(fits))
        if self._reachable is not None:
            fits = tuple(ok and bool(self._reachable(name, p3[None])[0])
                         for ok, name in zip(fits, self.formations.names))
        if self.joining and not self._join_adopted:
            fits = (True,) * len(fits)      # its leader is not the swarm's: it vetoes nothing
        run.fits = fits

    def _decide(self, run):
        tic = time.perf_counter()
        best = run.best
        if self.joining_peers:
            self._resettle()
        listened = self.joining and not self._join_adopted
        if listened and best.adopted and best.agent_id != self.agent_id:
            self._adopt_swarm(best)
        self._leader = self._leader_after_agreement(run)
        flown = self._flown_mode(run)
        inputs = ModeInputs(
            formations=self.formations, upgrade_hold=self.settings.upgrade_hold,
            mode=flown, formation=self.formation, switching=self.transition is not None,
            agreed=run.best, has_region=run.region is not None,
            common_empty=bool(run.common_empty), fits=run.fits, streak=self._streak,
            stale=self.liveness.stale, lost=self.liveness.lost, paused=self.paused,
            leader_at_rest=not self.leader_from(run.t0)[1] and not run.w0[1].any(),
            joining=self._rejoin_stop(run))
        current_fits = (run.fits is not None
                        and run.fits[self.formations.index(self.formation)]
                        if self.formation is not None else False)
        decision = decide_mode(
            inputs, settled=lambda name: self._settled(run, name),
            start_switch=lambda target, strict=False: start_switch(
                self._s_gen, run.t0, self.formations, self.formation, target, self._leader,
                run.common, self.settings, current_fits, strict=strict,
                fallback=run.best.adopted and not run.best.feasible))
        self._streak = decision.streak
        if decision.switch is not None:
            self.transition = decision.switch
        self.postponed += decision.postponed
        self.formation = decision.formation
        mode, hold_reason, plan, switch_start = decision.mode, decision.hold_reason, None, None
        # an agent that flew its slot last cycle (FORMATION, or the switch's moving slot) flies
        # the moving slot on whatever its tracking error, as FORMATION does: that reference
        # continues the one its follower tracks (the old offsets at the switch's start, along
        # the same leader). Eight agents as processes, 0.07 m behind their line slots: seven
        # of eight failed the settle test at the switch, held beside each other and collided.
        flew_slot = (flown == Mode.FORMATION
                     or (flown == Mode.TRANSITION and self._on_switch_slot))
        self._on_switch_slot = False
        if (mode == Mode.TRANSITION and self.transition is not None
                and (flew_slot or self._near_switch_slot(run))):
            plan, switch_start = self._plan_switch(run)
            self._on_switch_slot = True
        elif mode in (Mode.TRANSITION, Mode.INDIVIDUAL):
            mode, plan = self._plan_own(run, mode)
            if mode == Mode.HOLD:
                hold_reason = own_plan_hold_reason(self.formation)
                plan = self._nearer_stop(run, plan)
        elif mode == Mode.FORMATION:
            plan = self._plan_slot(run)
        conflict = self._conflict(run, plan) if mode != Mode.HOLD else None
        if conflict is not None:
            j, cycle, gap = conflict
            self.conflicts += 1
            # the stop that keeps farthest from the silent peers' last plans: the rest of the
            # own last plan (made before the peer counted as silent, so never checked against
            # it) or a brake from here at the own limits
            stops = [(self._continued(run), 'flying the rest of its own last plan'),
                     (self._braked(run), 'braking from where it is')]
            gaps = [self._conflict(run, p, first=False)[2] if p is not None else -np.inf
                    for p, _ in stops]
            # the rest of the own last plan is what the peers expect of this agent (they have
            # it): flown whenever it keeps 2 r + margin, the brake only when it does not
            pick = 0 if gaps[0] >= self._separation else int(np.argmax(gaps))
            (plan, how), kept = stops[pick], gaps[pick]
            mode, switch_start = Mode.HOLD, None
            hold_reason = (f'its {decision.mode.name.lower()} plan would come to {gap:.2f} m of '
                           f'agent {j}\'s last plan (cycle {cycle}; 2 r + margin = '
                           f'{self._separation:.2f} m): {how} (keeps {kept:.2f} m)')
        if self.vehicle_lost:
            # what the vehicle flies: its failsafe brake at the leader's limits
            mode, switch_start, plan = Mode.HOLD, None, self._failsafe(run)
            hold_reason = ('its vehicle brakes to rest by itself (its commands, link or '
                           'state lost): the swarm stops; it rejoins once flown again')
            self.joining, self._join_adopted = True, True
        if mode == Mode.HOLD and plan is None and self._brake is not None:
            # published even at rest (no segments): a holding agent is an obstacle to the
            # peers' own plans (25), wherever it stopped; a listening joiner goes on braking
            # at the leader's limits, as its follower braked the stale reference and as the
            # peers' slots stop (a brake at its own limits stopped it short of them: 0.168 m)
            plan = self._failsafe(run) if listened else self._braked(run)
        if self.joining and self._join_adopted and mode == Mode.FORMATION:
            self.joining = False                 # on its slot: it proposes from now on
        elif listened:
            hold_reason = ('joining the swarm: ' + (
                f'took agent {best.agent_id}\'s agreed leader, template '
                f'{self.formation or "(individual)"} and target {self.target}'
                if self._join_adopted else 'waiting for a peer\'s agreed leader'))
        self.mode = mode
        self.liveness.decided()
        reference = self._reference(run, mode, plan, switch_start)
        run.timings['decide_ms'] = 1e3 * (time.perf_counter() - tic)
        self.outcome = CycleOutcome(run.cycle, run.t0, reference, plan, decision, mode,
                                    hold_reason, run.best, run.region, run.common)

    def _flown_mode(self, run):
        """The mode the follower flies at t0 on the agreed leader: the last decided cycle's, or
        HOLD when it flies no slot of that leader (so that it settles on the slot, or flies
        back to it by the own MPC, before it is in FORMATION again):

        - the last decided cycle is ``follower_brake_after`` old: its follower braked the
          reference (on a starved host, 30 % loss across hosts, a planner missed five
          deadlines in a row, its follower braked, and flying the slot on from 0.25-0.5 m
          behind it the vehicle went 0.115 m into a box);
        - the agreed leader does not start where this agent's leader is at t0 (within
          ``settle_tol`` / ``settle_speed``): it adopted another agent's leader, and its slot
          jumped. After a 3 s partition under 10 % loss across hosts the cut-off agent adopted
          the swarm's leader 0.95 m from its own; flying that slot by law (6) from where it
          was, the vehicle crossed a peer's way back to its slot and came to 0.05 m of it."""
        out = self.outcome
        if out is not None and run.t0 - out.t0 >= self.settings.follower_brake_after:
            return Mode.HOLD
        if (self.mode == Mode.FORMATION and not self._within(self._agreed_w0(run), run.w0)
                and not (run.best is not None and run.best.failsafe)):
            return Mode.HOLD                    # (a failsafe leader moves every slot alike)
        return self.mode

    def _agreed_w0(self, run):
        """The agreed virtual leader at t0, ``(4, D)``: the adopted proposal's start (the own
        leader's state when none was adopted); agents that agree fly it from the same point."""
        return state_at(*self._leader, run.t0)

    def _rejoin_stop(self, run):
        """Whether this cycle's stop is one for a joining planner (this one, holding the
        peers' agreement, or a peer whose proposal said it joins) with no peer lost and the
        mission not paused: every peer's plan is fresh, so an agent off its slot flies back to
        it, at rest, by its own MPC while the swarm rests."""
        if self.liveness.lost or self.paused or self.liveness.stale:
            return False
        return (self.joining and self._join_adopted) or bool(self.joining_peers)

    def _offset(self, name):
        return np.asarray(self.formations[name].offsets, float)[self.slot]

    @property
    def _separation(self):
        return 2 * self.settings.agent_radius + self.settings.separation_margin

    def _commitment(self, plan):
        """``(start_time, JerkTrajectory)`` of a plan continued by the followers' brake."""
        return plan.start_time, trajectory_of(plan.start, self._with_stop(plan))

    def _with_stop(self, plan):
        if self._stop_gen is None:
            return plan.segments
        return with_stop(plan.start, plan.segments, self._stop_gen)

    def peer_commitment(self, j, peer):
        """``(start_time, JerkTrajectory)`` of peer ``j``'s plan ``peer`` as its vehicle flies
        it, continued by the followers' brake (:meth:`_commitment`), computed once per plan
        received."""
        cached = self._committed.get(j)
        if cached is None or cached[0] is not peer:
            cached = self._committed[j] = (peer, self._commitment(peer))
        return cached[1]

    def _conflict(self, run, plan, first=True, among=None):
        """The first silent peer whose last plan ``plan`` would come too close to, as
        ``(agent, its plan's cycle, least gap [m])``, or None (also without a ``stop``
        generator or plan); ``first=False``: the closest silent peer, too close or not
        (``(None, None, inf)`` without one); ``among``: these peers instead of the silent."""
        if self._stop_gen is None or plan is None:
            return None if first else (None, None, np.inf)
        mine = self._commitment(plan)
        silent = self.liveness.silent() if among is None else among
        worst = (None, None, np.inf)
        for j, peer in sorted(self.peer_plans.items()):
            if j not in silent:
                continue              # heard of lately: it flies this cycle's agreement too
            gap, _ = least_gap(mine, self.peer_commitment(j, peer), run.t0)
            if first and gap < self._separation:
                return j, peer.cycle, gap
            if gap < worst[2]:
                worst = (j, peer.cycle, gap)
        return None if first else worst

    def _nearer_stop(self, run, plan):
        """The stop of an own MPC that found nothing (the rest of the plan flown, braked:
        ``plan``) unless it would come within ``2 r + margin`` of a peer's fresh plan and a brake
        from here keeps farther: a peer that left its plan (a vehicle braking by itself, a
        peer's own stop) may stand where that rest leads, and nothing else checks it."""
        brake = self._braked(run)
        if plan is None or brake is None or self._stop_gen is None:
            return plan
        fresh = frozenset(j for j, p in self.peer_plans.items() if p.cycle >= run.cycle - 1)
        kept = self._conflict(run, plan, first=False, among=fresh)[2]
        if kept >= self._separation:
            return plan
        return brake if self._conflict(run, brake, first=False, among=fresh)[2] > kept else plan

    def _braked(self, run):
        """A brake from the agent's state at t0 at its own limits, a :class:`PlanData` (None
        without a ``brake``)."""
        if self._brake is None:
            return None
        return PlanData(self.agent_id, run.cycle, run.t0, run.own.copy(),
                        as_segments(self._brake(run.own)))

    def _failsafe(self, run):
        """A brake from the agent's state at t0 at the leader's limits (the stop a vehicle
        without commands flies), a :class:`PlanData`; :meth:`_braked` without ``stop``."""
        if self._stop_gen is None:
            return self._braked(run)
        return PlanData(self.agent_id, run.cycle, run.t0, run.own.copy(),
                        as_segments(self._stop_gen.brake(run.own).segments))

    def _continued(self, run):
        """The rest from t0 of this agent's last plan, continued by the followers' brake (its
        follower's motion if nothing new came): a :class:`PlanData`, or None before the first."""
        prev = self.plan
        if prev is None:
            return None
        start, pieces = sum_of(run.t0, [self._commitment(prev)])
        return PlanData(self.agent_id, run.cycle, run.t0, start[:3], pieces)

    def _plan_switch(self, run):
        """The own plan of a switch: the moving slot, leader + offset, from t0 (the slot state,
        so the follower's reference is continuous); returns ``(plan, start (4, D))``."""
        t_l, w_l, segs = self._leader
        start, segments = sum_of(run.t0, [(t_l, trajectory_of(w_l, segs)),
                                          (self.transition.start_time,
                                           self.transition.offset_trajectory(self.slot))])
        return PlanData(self.agent_id, run.cycle, run.t0, start[:3].copy(), segments), start

    def _plan_slot(self, run):
        """The own plan in FORMATION: the slot ``leader + Δp_i`` from t0, published like the
        other modes' plans so that a peer flying its own MPC (individual, or back to a slot
        after a disagreement or a lost vote) keeps (25) from this agent too."""
        start, segments = self.leader_from(run.t0)
        start = start[:3].copy()
        start[0] = start[0] + self._offset(self.formation)
        return PlanData(self.agent_id, run.cycle, run.t0, start, segments)

    def _settled(self, run, name):
        w0 = self._agreed_w0(run)
        slot = slot_positions(self._offset(name)[None, :], w0[0])[0]
        if not self._within_settle(run, slot, w0[1]):
            return False
        return not self._stop_at_slot(run) or self._reference_on(run, slot)

    def _stop_at_slot(self, run):
        """A stop for a joining planner (:meth:`_rejoin_stop`) in the agreement: the slots come
        to rest, and the own MPC's way back ends at rest on its slot."""
        return bool(run.best.stop) and self._rejoin_stop(run)

    def _reference_on(self, run, slot):
        """The reference the follower tracks is at rest on ``slot`` at t0 (within
        :data:`AT_REST`), so that the slot's reference continues it. In a stop at the slot the
        agent enters FORMATION only then: entered within ``settle_tol`` / ``settle_speed``, the
        reference jumps from the way back to the resting slot and the low-gain loop carries the
        vehicle on by up to ~1.3 s times its speed (Scenario 1, a joiner entered at 0.13 m/s:
        0.08 m of stray, its disc 2 mm into an obstacle)."""
        ref = self.outcome.reference if self.outcome is not None else None
        if ref is None:
            return True
        if ref.segments:
            w = state_at(ref.start_time, ref.start, ref.segments, run.t0)
        else:                                       # a HOLD at rest where it began
            w = np.vstack([ref.start[:1], np.zeros_like(ref.start[1:])])
        return (np.linalg.norm(w[0] + ref.offset - slot) <= AT_REST
                and np.linalg.norm(w[1]) <= AT_REST and np.linalg.norm(w[2]) <= AT_REST)

    def _within_settle(self, run, p, v):
        """The agent is within ``settle_tol`` of position ``p`` and ``settle_speed`` of velocity
        ``v`` at t0: a slot reference started there starts at the vehicle."""
        return self._within(run.own, np.vstack([p, v]))

    def _within(self, a, b):
        """States ``a`` and ``b`` (rows p, v, ...) agree within ``settle_tol`` in position and
        ``settle_speed`` in velocity."""
        return (np.linalg.norm(a[0] - b[0]) <= self.settings.settle_tol
                and np.linalg.norm(a[1] - b[1]) <= self.settings.settle_speed)

    def _near_switch_slot(self, run):
        """The agent is where its moving slot of the running switch is at t0 (``settle_tol``,
        ``settle_speed``), so that the slot's reference starts at the vehicle: it flew the
        slot until now. One that held, or flies back by the own MPC, is not; it would have a
        reference jump ahead of it (a HOLD's 3 cycles off a moving slot: 0.06 m and 0.2 m/s,
        grown by the low-gain loop to 0.36 m of slot error, 0.09 m from a peer, seen at 30 %
        loss)."""
        trans = self.transition
        p, v, _, _ = trans.offset_trajectory(self.slot).sample([run.t0 - trans.start_time])
        w0 = self._agreed_w0(run)
        return self._within_settle(run, w0[0] + p[0], w0[1] + v[0])

    def _plan_own(self, run, mode):
        """Own MPC to the slot at t0 + horizon (back to a template: that one; individual: the
        top-priority one), inside the common region when the agent is in it, else its own;
        returns ``(mode, plan)`` (HOLD when nothing feasible was found)."""
        name = self.formation if mode == Mode.TRANSITION else self.formations.names[0]
        t_goal = run.t0 + self.settings.horizon
        w = state_at(*self._leader, t_goal)
        goal = w[:3].copy()
        goal[0] = goal[0] + (self.transition.offsets(np.array([t_goal]))[0][self.slot]
                             if self.transition is not None and mode == Mode.TRANSITION
                             else self._offset(name))       # a running switch: its moving slot
        region = run.common
        if not region.contains(run.own[0], self.settings.agent_radius)[0]:
            region = self._own_position_region(run)
        # every peer's last plan, however old (one lost at 30 % loss left the peer out of (25))
        # in a stop for a joining planner the slot is where the own MPC comes to rest
        rest = {'stop': True} if self._stop_at_slot(run) else {}
        own = self._own_start(run)
        plan = self._plan_agent(run.t0, own, goal, region, self.peer_plans, **rest)
        if not plan.feasible and not plan.segments:
            return Mode.HOLD, None
        # an infeasible plan with segments is the agent's stop (HOLD), published for (25)
        start = own.copy() if plan.start is None else np.asarray(plan.start, float)[:3]
        own_plan = PlanData(self.agent_id, run.cycle, run.t0, start, as_segments(plan.segments))
        return (mode if plan.feasible else Mode.HOLD), own_plan

    def _own_start(self, run):
        """Where the own MPC starts: the last own plan's state at t0 while the vehicle flies
        it (within the room kept for the tracking error, ``slot_margin``), so the follower's
        reference is continuous; else the measured state. (Replanned from the measured state
        every cycle, the follower's lag was fed back into each plan: time-optimal approaches
        ride the edge of what can still stop, a few mm of lag put the stop past the slot, and
        a rejoining agent circled its slot at +-0.05 m and +-0.1 m/s for 10 s.)"""
        prev, out = self.plan, self.outcome
        if (prev is None or out is None or self.transition is not None
                or out.reference.mode not in (Mode.TRANSITION, Mode.INDIVIDUAL)):
            return run.own
        state = state_at(prev.start_time, prev.start, prev.segments, run.t0)[:3]
        if np.linalg.norm(state[0] - run.own[0]) > self.settings.slot_margin:
            return run.own
        return state

    def _own_position_region(self, run):
        if run._own_region is False:
            s = self.settings
            try:
                area = sensed_bounds(s.bounds, run.own[0], s.sensing_radius)
                run._own_region = iris_region(run.own[0], run.obstacles, area,
                                              sensing_radius=s.sensing_radius).polytope
            except SeedInObstacle:
                run._own_region = None
        return run._own_region

    def _reference(self, run, mode, plan, switch_start):
        D = self.settings.dimension
        zero = np.zeros(D)
        if mode == Mode.FORMATION:
            t, w, segs = self._leader
            return ReferenceData(self.agent_id, run.cycle, mode, self.formation,
                                 self._offset(self.formation), t, w, segs)
        if mode == Mode.HOLD and plan is None:
            start = np.vstack([run.own, zero])
            return ReferenceData(self.agent_id, run.cycle, mode, self.formation or '', zero,
                                 run.t0, start, ())
        segs = plan.segments
        if switch_start is not None:                       # the moving slot of a switch
            start = switch_start
        else:
            start = np.vstack([plan.start, segs[0].jerk if segs else zero])
        return ReferenceData(self.agent_id, run.cycle, mode, self.heading or '', zero,
                             run.t0, start, segs)
