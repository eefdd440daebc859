"""The framework cycle of Section 4.4 as a per-agent state machine fed by plain data.

One :class:`AgentPlanner` per agent. A cycle starts at t0 and runs a fixed sequence of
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

    out = ap.start_cycle(cycle, t0, own_pva, obstacles)
    for k in range(ap.rounds(cycle)):
        ... deliver ``out`` to the out-neighbours; for each in-neighbour payload:
        ap.receive(k, sender, payload)
        out = ap.finish_round(k)
    ref, plan = ap.reference, ap.plan

A peer whose payload misses a round is simply left out of that round. With no loss every agent
ends a cycle with the same common region, the same leader trajectory and the same template.

Modes (``Mode``, equal to ``Reference.msg``'s constants): FORMATION (law (6) on the shifted
output (20) of the agreed virtual leader), TRANSITION (the MPC switch between templates: the
agent's own plan is its moving slot ``p_0(t) + Δp_i(t)`` along the agreed leader, where the
offset moves from the old to the new template by a jerk-limited rest-to-rest primitive
``Δp_i(t) = Δp_i^old + s(t) (Δp_i^new - Δp_i^old)``, one ``s(t)`` shared by all agents so every
agent computes the same synchronised schedule without messages; constraint (25) is checked on
these plans before a switch starts; becomes FORMATION when ``s`` reaches 1; also the own-MPC
flight from INDIVIDUAL back to a slot, until within ``settle_tol``), INDIVIDUAL (own MPC plan
towards the agent's slot of the top template, when no template fits), HOLD (no feasible leader
or plan: come to rest).

Length (~700 lines): :class:`AgentPlanner` is one state machine whose steps share its
per-cycle state; splitting it waits for that state to move into an object of its own
(issue 12, item 5), which the safety work on this file (issue 11) has to land first.
"""
import time
from dataclasses import dataclass, replace
from typing import Callable, Optional

import numpy as np

from .formations import Formations, choose, slot_positions
from .intersection import Intersector, Polytope
from .iris import SeedInObstacle, hull_distance, iris_region
from .primitives import JerkTrajectory, PrimitiveGenerator
from .safety import decided_template, least_switch_gap, sensed_bounds, switch_check_times
from .protocol import (HyperplanesData, Mode, Plan, PlanData, ProposalData, ReferenceData,
                       Segment, VoteData, agreed_proposal, as_segments)

__all__ = ['CycleSettings', 'Transition', 'AgentPlanner', 'trajectory_of', 'sum_of']


@dataclass(frozen=True)
class CycleSettings:
    """Constant parameters of the cycle.

    Attributes
    ----------
    dimension : int
        D, 2 or 3.
    bounds : (A, b)
        The area as halfspaces (``World.bounds``).
    agent_radius, sensing_radius : float
        m.
    formation_every : int
        Formation votes every this many cycles (4 Hz cycle, 2 Hz formations: 2).
    dt3 : float
        Look-ahead of the formation test (s): slots are tested at t0 + dt3.
    horizon : float
        Where a transition/individual plan aims: the slot at t0 + horizon (s).
    settle_tol, settle_speed : float
        A transition ends (FORMATION) when the agent is within ``settle_tol`` m of its slot and
        ``settle_speed`` m/s of the leader's velocity.
    upgrade_hold : int
        Consecutive formation votes a higher-priority template must fit before it replaces the
        current one (see :func:`~zeppelin_swarm.planning.formations.choose`).
    transition_limits : (float, float, float)
        Per-axis v, a, j (m/s, m/s^2, m/s^3) of the slot offsets' motion in a template switch;
        with the leader's limits they must stay inside the vehicles' (Assumption 4).
    separation_margin : float
        Constraint (25) of a switch: slots stay ``2 agent_radius + separation_margin`` apart (m).
    slot_margin : float
        A switch starts only if its moving slots keep ``agent_radius + slot_margin`` from the
        common region's faces over the horizon (m): the room the followers' tracking error
        needs, as the leader's PSO keeps it for the slots (the scenario's tracking margin).
    peer_timeout : float
        A peer heard from (any payload or plan) in none of the cycles of the last
        ``peer_timeout`` s is *lost*: its vehicle no longer follows the swarm's plan, and
        formation flight, which trusts every slot to be flown, would run into it. The agent
        then proposes a stop, which wins the agreement, so the whole swarm comes to rest in
        formation until the peer is heard again (s; ``inf``: never).
    peer_dead : float
        A peer lost for longer than this (s) is *dead* for good: the stop stays even when it
        is heard again, since a planner that comes back after that long (restarted, or
        resumed after a stall) holds a plan its peers have long left and cannot rejoin safely
        (``inf``: never). Land the swarm then.
    """
    dimension: int
    bounds: tuple
    agent_radius: float
    sensing_radius: float = np.inf
    formation_every: int = 2
    dt3: float = 0.5
    horizon: float = 2.0
    settle_tol: float = 0.05
    settle_speed: float = 0.2
    upgrade_hold: int = 2
    transition_limits: tuple = (0.5, 0.5, 0.3)
    separation_margin: float = 0.02
    slot_margin: float = 0.0
    peer_timeout: float = np.inf
    peer_dead: float = np.inf


def trajectory_of(start, segments):
    """A :class:`JerkTrajectory` from a ``(3+, D)`` start and :class:`Segment` s."""
    start = np.asarray(start, float)
    D = start.shape[1]
    return JerkTrajectory(start[:3], [s.duration for s in segments],
                          np.array([s.jerk for s in segments], float).reshape(-1, D))


def _state_at(start_time, start, segments, t):
    """``(p, v, a, j)`` rows ``(4, D)`` of a jerk trajectory at absolute time ``t``."""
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


class AgentPlanner:
    """The Section 4.4 cycle for one agent (see the module docstring for the protocol).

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
    propose_leader : callable ``(t0, start (4, D), region: Polytope, formation, offsets) -> Plan``
        The PSO leader planner (step 3). ``formation`` is the template the swarm flies or
        switches to (None: individual), ``offsets(times (T,)) -> (T, K, D)`` the slot offsets
        around the leader at absolute times (a transition's moving offsets; ``times = inf``
        gives the final ones): the leader must keep them inside ``region``. Called with
        ``stop=True`` when a peer is lost (``settings.peer_timeout``): the leader must then
        come to rest, inside ``region``, as soon as it can.
    plan_agent : callable ``(t0, start (3, D), goal (3, D), region: Polytope | None,
        peer_plans: dict[int, PlanData]) -> Plan``
        The agent's own MPC (individual mode and the way back to a slot).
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
    """

    def __init__(self, agent_id, slot, in_neighbors, diameter, formations, settings,
                 propose_leader: Callable, plan_agent: Callable, leader_start,
                 formation: Optional[str] = None, lookahead: Optional[Callable] = None,
                 reachable: Optional[Callable] = None, brake: Optional[Callable] = None,
                 peers=None):
        self.agent_id, self.slot = int(agent_id), int(slot)
        self.in_neighbors = frozenset(int(j) for j in in_neighbors)
        self.peers = (self.in_neighbors if peers is None
                      else frozenset(int(j) for j in peers) - {self.agent_id})
        self._last_heard = {}        # peer -> t0 of the cycle it was last heard in (s)
        self.lost = frozenset()      # peers this agent found lost at its last proposal
        self.paused = False          # the mission is paused: propose a stop (wins, as for lost)
        self.dead = frozenset()      # peers lost for longer than settings.peer_dead: for good
        self.stale = False           # this planner itself was silent longer than peer_dead
        self._t_decided = None       # t0 of the last cycle this agent decided
        self.stopped = False         # the last decided cycle agreed on a stop
        self.d = max(1, int(diameter))
        self.formations: Formations = formations
        self.settings: CycleSettings = settings
        self._propose, self._plan_agent = propose_leader, plan_agent
        self._lookahead, self._reachable, self._brake = lookahead, reachable, brake
        t, w = leader_start
        w = np.zeros((4, settings.dimension)) + np.asarray(w, float).reshape(4, -1)
        self._leader = (float(t), w, ())
        if formation is not None:
            formations.index(formation)          # KeyError names an unknown template
        self.formation = formation
        self.mode = Mode.FORMATION if formation is not None else Mode.INDIVIDUAL
        self.transition: Optional[Transition] = None
        self._s_gen = PrimitiveGenerator(1, 1.0, 1.0, 1.0)
        self._streak = [0] * len(formations)
        self.peer_plans = {}
        self.rejected = 0
        self.merged_late = 0         # payloads of an earlier round of the phase, merged
        self.postponed = 0           # switches put off: (25) or the region not met by the plans
        self.fallback = False
        self.hold_reason = None      # why the last decided cycle is a HOLD (None: it is not)
        self.previous_plan, self.previous_mode = None, None   # before the last decision
        self.cycle, self._round, self._heard = None, 0, set()
        self.reference: Optional[ReferenceData] = None
        self.plan: Optional[PlanData] = None
        self.timings = {}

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
        return set(self.in_neighbors - self._heard)

    # -- the cycle ---------------------------------------------------------------------------
    def start_cycle(self, cycle, t0, own_pva, obstacles):
        """Step 1: the own IRIS region; returns the round-0 :class:`HyperplanesData`.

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
        self.cycle, self.t0, self._round = int(cycle), float(t0), 0
        for j in self.peers:                 # the first cycle starts every peer's clock
            self._last_heard.setdefault(j, self.t0)
        if self._t_decided is not None and self.t0 - self._t_decided > self.settings.peer_dead:
            self.stale = True                # stalled: its peers have found it dead
        self.own = np.asarray(own_pva, float).reshape(3, s.dimension)
        self._obstacles = [np.asarray(V, float).reshape(-1, s.dimension) for V in obstacles]
        self._heard = set()
        self.w0 = _state_at(*self._leader, t0)
        if self.transition is not None and t0 >= self.transition.end_time:
            self.formation, self.mode, self.transition = self.transition.target, Mode.FORMATION, None
        self._own_region = None
        # The region is seeded at the virtual leader (the swarm's reference point, known alike
        # to all, so the regions overlap) and holds the footprint and the path ahead; at the
        # agent itself when the leader is blocked.
        self.region = None if self.stale else self._seeded_region(self.w0, self.own[0])
        if self.stale:         # no region of its own (its leader is out of date): the bounds
            self._intersector = Intersector(*s.bounds)      # only, which shrink no peer's
        elif self.region is not None:
            self._intersector = Intersector(self.region.A, self.region.b)
        else:                                      # nowhere to stand: an empty set, HOLD later
            eye = np.eye(s.dimension)
            self._intersector = Intersector(np.vstack([eye[:1], -eye[:1]]), np.array([-1.0, 0.0]))
        self._best = None
        self._fits = None
        self.timings = {'iris_ms': 1e3 * (time.perf_counter() - tic)}
        normals, offsets = self._intersector.outgoing()
        return HyperplanesData(self.agent_id, self.cycle, 0, normals, offsets)

    def offsets_at(self, times):
        """Slot offsets ``(T, K, D)`` around the leader at absolute ``times`` (T,): the moving
        offsets of a transition, the template's, or the leader point alone (individual)."""
        times = np.atleast_1d(np.asarray(times, float))
        if self.transition is not None:
            return self.transition.offsets(times)
        off = (np.asarray(self.formations[self.formation].offsets, float)
               if self.formation is not None else np.zeros((1, self.settings.dimension)))
        return np.broadcast_to(off, (len(times),) + off.shape)

    @property
    def heading(self):
        """The template the swarm flies or switches to (None: individual)."""
        return self.transition.target if self.transition is not None else self.formation

    def _footprint(self):
        """Every slot offset the flown formation may take this cycle, ``(K, D)``."""
        if self.transition is not None:
            return np.vstack([self.transition.old, self.transition.new])
        return self.offsets_at([self.t0])[0]

    def _iris(self, seed, required=None):
        s = self.settings
        try:
            area = sensed_bounds(s.bounds, self.own[0], s.sensing_radius)
            return iris_region(seed, self._obstacles, area, sensing_radius=s.sensing_radius,
                               sensing_centre=self.own[0], required=required,
                               margin=s.agent_radius)
        except SeedInObstacle:
            return None

    def _seeded_region(self, w0, own_p):
        """The own region: IRIS at the leader, required to hold the footprint around it and the
        longest leading run of look-ahead points whose hull is clear of the seen obstacles by
        the agent radius (the footprint alone, or only the seed, when even that is not)."""
        r = self.settings.agent_radius
        seen = [V for V in self._obstacles
                if hull_distance(V, self.own[:1]) < self.settings.sensing_radius]
        foot = w0[0] + self._footprint()
        ahead = np.zeros((0, self.settings.dimension))
        if self._lookahead is not None:
            ahead = np.atleast_2d(np.asarray(self._lookahead(self.t0, w0, self.heading), float))
        required = None
        for k in range(len(ahead), -1, -1):
            pts = np.vstack([foot, ahead[:k]])
            if all(hull_distance(V, pts) >= r for V in seen):
                required = pts
                break
        region = self._iris(w0[0], required)
        if region is None and required is not None:
            region = self._iris(w0[0])
        return region if region is not None else self._iris(own_p)

    def receive(self, round_, sender, payload):
        """Take an in-neighbour's payload of round ``round_``; False (and counted) if refused.

        A payload of an earlier round of the current phase (it missed its deadline) is still
        merged: every phase is monotone (hyperplanes only shrink the region, the best proposal
        only gets better, a vote only clears fits), so it can only bring the agent closer to
        what its peers decide; it does not count as heard in the current round.
        """
        cur = self._round
        self._alive(sender)
        ok = (self.cycle is not None and 0 <= round_ <= cur < self.rounds(self.cycle)
              and self.phase(round_) == self.phase(cur)
              and sender in self.in_neighbors
              and not (round_ == cur and sender in self._heard)
              and getattr(payload, 'cycle', None) == self.cycle
              and getattr(payload, 'round', None) == round_)
        kind = self.phase(round_) if ok else None
        if kind == 'hyperplanes' and isinstance(payload, HyperplanesData):
            self._intersector.merge(payload.normals, payload.offsets)
        elif kind == 'proposal' and isinstance(payload, ProposalData):
            if agreed_proposal((self._best, payload)) is not self._best:   # strictly better
                self._best = payload
        elif kind == 'vote' and isinstance(payload, VoteData) and \
                len(payload.fits) == len(self._fits):
            self._fits = tuple(a and bool(b) for a, b in zip(self._fits, payload.fits))
        else:
            self.rejected += 1
            return False
        if round_ == cur:
            self._heard.add(sender)
        else:
            self.merged_late += 1
        return True

    def finish_round(self, k):
        """Close round ``k``; returns the payload of round k + 1, or None when decided."""
        if k != self._round:
            raise ValueError(f'finish_round({k}) but the current round is {self._round}')
        d, last = self.d, self.rounds(self.cycle) - 1
        self._round, self._heard = k + 1, set()
        if k == d - 1:
            self._propose_own()
        if k == last:
            self._decide()
            return None
        if k == 2 * d - 1:
            self._vote_own()
        if k + 1 < d:
            normals, offsets = self._intersector.outgoing()
            return HyperplanesData(self.agent_id, self.cycle, k + 1, normals, offsets)
        if k + 1 < 2 * d:
            return replace(self._best, round=k + 1)
        return VoteData(self.agent_id, self.cycle, k + 1, self.formation or '', self._fits)

    def receive_plan(self, sender, plan):
        """Store a peer's latest :class:`PlanData` (for constraint (25)); False if older."""
        old = self.peer_plans.get(sender)
        self._alive(sender)
        if sender == self.agent_id or (old is not None and old.cycle > plan.cycle):
            return False
        self.peer_plans[sender] = plan
        return True

    def _alive(self, sender):
        """Anything from ``sender`` (even refused or stale) shows its planner runs."""
        if self.cycle is not None and sender in self.peers:
            self._last_heard[sender] = self.t0

    def _find_lost(self):
        """Step of the cycle (at the proposal): ``lost`` = the peers not heard from for more
        than ``settings.peer_timeout`` (s) before t0, and the ``dead`` ones (lost for more than
        ``settings.peer_dead`` once: they stay lost)."""
        s, quiet = self.settings, {j: self.t0 - t for j, t in self._last_heard.items()}
        self.dead = self.dead | {j for j, q in quiet.items() if q > s.peer_dead}
        self.lost = frozenset(j for j, q in quiet.items() if q > s.peer_timeout) | self.dead

    # -- steps -------------------------------------------------------------------------------
    def _propose_own(self):
        """Steps 2-3: the common region is final; PSO proposal for the leader from w(t0)."""
        tic = time.perf_counter()
        self.common = self._intersector.polytope
        self._find_lost()
        stop = {'stop': True} if self.lost or self.paused else {}
        plan = Plan(np.inf, False, ())
        # a stale planner's leader is long out of date: it proposes a stop that any peer's
        # feasible stop beats
        if not self.stale and self.region is not None and not self.common.is_empty():
            plan = self._propose(self.t0, self.w0, self.common, self.heading, self.offsets_at,
                                 **stop)
        self._best = ProposalData(self.agent_id, self.cycle, self.d, float(plan.cost),
                                  bool(plan.feasible), self.w0, as_segments(plan.segments),
                                  bool(self.lost) or self.stale or self.paused)
        self.timings['proposal_ms'] = 1e3 * (time.perf_counter() - tic)

    def _leader_after_agreement(self):
        best = self._best
        if best.adopted:
            return (self.t0, best.start, best.segments)
        return self._leader

    def _vote_own(self):
        """Step 5: which templates fit the common region around the leader at t0 + dt3 (every
        row (a, b): ``max_k a . (p + Δp_k) + r |a| <= b``) and can reach the target from there;
        when none fits there, the flown one counts if it fits around the leader now."""
        leader = self._leader_after_agreement()
        p3 = _state_at(*leader, self.t0 + self.settings.dt3)[0]
        fits = self.formations.fits_all(self.common, p3, self.settings.agent_radius)
        if not any(fits) and self.formation is not None:
            # e.g. an agreed brake (fallback) that stops beyond the region: the flown template
            # still fits where the leader is now, so it is kept rather than flying individually
            now = self.formations.fits_all(self.common, self.w0[0], self.settings.agent_radius)
            k = self.formations.index(self.formation)
            fits = tuple(ok or (n == k and now[k]) for n, ok in enumerate(fits))
        if self._reachable is not None:
            fits = tuple(ok and bool(self._reachable(name, p3[None])[0])
                         for ok, name in zip(fits, self.formations.names))
        self._fits = fits

    def _decide(self):
        s, tic = self.settings, time.perf_counter()
        feasible = self._best.adopted and self.region is not None
        self.fallback = feasible and not self._best.feasible
        self.stopped = self._best.stop
        self._leader = self._leader_after_agreement()
        target = self.formation
        if self._fits is not None:
            self._streak = [n + 1 if ok else 0 for n, ok in zip(self._streak, self._fits)]
            # a switch runs to its end; none starts in a stop (the lost peer's vehicle may
            # stand anywhere near its slot)
            if self.transition is None and not self.stopped:
                target = choose(self.formations, self.formation, self._fits, self._streak,
                                s.upgrade_hold)
        voted = target
        target = decided_template(self.formation, voted, fallback=self.fallback,
                                  feasible=feasible, switching=self.transition is not None)
        if self.transition is not None:
            mode = Mode.TRANSITION
        elif target is None:
            mode = Mode.INDIVIDUAL
        elif self.formation is None or (self.mode != Mode.FORMATION
                                        and not self._settled(target)):
            # back to a slot by the own MPC -- from INDIVIDUAL, from a HOLD (which may have
            # stopped the agent anywhere) or still on the way: law (6) alone would fly the
            # agent straight at its slot, through whatever lies between
            mode = Mode.TRANSITION
        elif target != self.formation:
            mode = self._start_switch(target)
            target = self.formation        # flown until the switch (if started) ends
        else:
            mode = Mode.FORMATION
        self.formation = target
        self.hold_reason = None
        if not feasible:
            mode = Mode.HOLD
            self.hold_reason = (
                'no region: the leader and the agent are both inside an obstacle'
                if self.region is None else 'the common region is empty'
                if self.common.is_empty() else 'no feasible leader plan from rest')
            if self._switch_at_rest(voted):
                # the swarm rests on its slots and the flown template cannot go on: the
                # switch the vote chose, checked like any other, along the resting leader
                mode, self.hold_reason = Mode.TRANSITION, None
        if self.stale:
            mode = Mode.HOLD
            self.hold_reason = ('this planner was silent for longer than peer_dead: holding '
                                'where the vehicle is (land the swarm)')
        elif self.stopped and self.transition is None and mode != Mode.FORMATION:
            # in a stop only the slots brake: no own-MPC flight back to a slot past a vehicle
            # that may stand anywhere
            mode = Mode.HOLD
            self.hold_reason = ('the swarm is stopped for a lost peer' if self.lost
                                else 'the swarm is stopped (the mission is paused)')
        # the plan flown until now and its mode: an own MPC that finds nothing continues it
        self.previous_plan, self.previous_mode = self.plan, self.mode
        self.plan = None
        if mode == Mode.TRANSITION and self.transition is not None:
            self._plan_switch()
        elif mode in (Mode.TRANSITION, Mode.INDIVIDUAL):
            mode = self._plan_own(mode)
            if mode == Mode.HOLD:
                self.hold_reason = ('own plan infeasible ('
                                    + ('individual: no template fits' if target is None
                                       else f'back to a {target} slot') + ')')
        elif mode == Mode.FORMATION:
            self._plan_slot()
        if mode == Mode.HOLD and self.plan is None and self._brake is not None:
            # published even at rest (no segments): a holding agent is an obstacle to the
            # peers' own plans (25), wherever it stopped
            self.plan = PlanData(self.agent_id, self.cycle, self.t0, self.own.copy(),
                                 as_segments(self._brake(self.own)))
        self.mode = mode
        self._t_decided = self.t0
        self.reference = self._reference(mode)
        self.timings['decide_ms'] = 1e3 * (time.perf_counter() - tic)

    def _offset(self, name):
        return np.asarray(self.formations[name].offsets, float)[self.slot]

    def _switch_at_rest(self, target):
        """In a HOLD: start the switch to ``target`` when the agent rests on its slot of the
        flown template around a leader at rest, and the switch keeps (25) and the common
        region along it (strictly: no current-fit exception)."""
        if (target is None or target == self.formation or self.formation is None
                or self.transition is not None or self.region is None
                or self.common.is_empty() or self.leader_from(self.t0)[1]
                or np.abs(self.w0[1]).max() > 1e-9
                or not self._settled(self.formation)):
            return False
        return self._start_switch(target, strict=True) == Mode.TRANSITION

    def _start_switch(self, target, strict=False):
        """Start the switch to ``target`` if its plans keep (25) and, along the agreed leader,
        the common region; else keep the current template while it still fits (postponed)."""
        s = self.settings
        old = np.asarray(self.formations[self.formation].offsets, float)
        new = np.asarray(self.formations[target].offsets, float)
        span = max(float(np.abs(new - old).max()), 1e-9)
        self._s_gen.__init__(1, *(lim / span for lim in s.transition_limits))
        rest = np.zeros((3, 1))
        end = rest.copy()
        end[0] = 1.0
        trans = Transition(self.t0, self.formation, target, old, new, self._s_gen.plan(rest, end))
        # (25): pairwise distances of the moving slots (the leader is common to all)
        safe = least_switch_gap(old, new) >= 2 * s.agent_radius + s.separation_margin
        # the slots along the agreed leader stay in the common region over the horizon
        t_l, _, segs = self._leader
        times = switch_check_times(self.t0, s.horizon, t_l + sum(g.duration for g in segs),
                                   trans.end_time, self.fallback)
        lead = trajectory_of(self._leader[1], self._leader[2]).sample(times - self._leader[0])[0]
        slots = lead[:, None, :] + trans.offsets(times)
        inside = self.common.contains(slots.reshape(-1, s.dimension),
                                      s.agent_radius + s.slot_margin).all()
        current_fits = self._fits is not None and self._fits[self.formations.index(self.formation)]
        if not safe or (not inside and (current_fits or strict)):
            self.postponed += 1
            return Mode.FORMATION
        self.transition = trans
        return Mode.TRANSITION

    def _plan_switch(self):
        """The own plan of a switch: the moving slot, leader + offset, from t0 (the slot state,
        so the follower's reference is continuous)."""
        t_l, w_l, segs = self._leader
        start, segments = sum_of(self.t0, [(t_l, trajectory_of(w_l, segs)),
                                           (self.transition.start_time,
                                            self.transition.offset_trajectory(self.slot))])
        self.plan = PlanData(self.agent_id, self.cycle, self.t0, start[:3].copy(), segments)
        self._switch_start = start

    def _plan_slot(self):
        """The own plan in FORMATION: the slot ``leader + Δp_i`` from t0, published like the
        other modes' plans so that a peer flying its own MPC (individual, or back to a slot
        after a disagreement or a lost vote) keeps (25) from this agent too."""
        start, segments = self.leader_from(self.t0)
        start = start[:3].copy()
        start[0] = start[0] + self._offset(self.formation)
        self.plan = PlanData(self.agent_id, self.cycle, self.t0, start, segments)

    def _settled(self, name):
        w = self.w0
        slot = slot_positions(self._offset(name)[None, :], w[0])[0]
        return (np.linalg.norm(self.own[0] - slot) <= self.settings.settle_tol
                and np.linalg.norm(self.own[1] - w[1]) <= self.settings.settle_speed)

    def _plan_own(self, mode):
        """Own MPC to the slot at t0 + horizon (back to a template: that one; individual: the
        top-priority one), inside the common region when the agent is in it, else its own."""
        name = self.formation if mode == Mode.TRANSITION else self.formations.names[0]
        w = _state_at(*self._leader, self.t0 + self.settings.horizon)
        goal = w[:3].copy()
        goal[0] = goal[0] + self._offset(name)
        region = self.common
        if not region.contains(self.own[0], self.settings.agent_radius)[0]:
            region = self._own_position_region()
        fresh = {j: p for j, p in self.peer_plans.items() if p.cycle >= self.cycle - 1}
        plan = self._plan_agent(self.t0, self.own, goal, region, fresh)
        if not plan.feasible and not plan.segments:
            return Mode.HOLD
        # an infeasible plan with segments is the agent's stop (HOLD), published for (25)
        start = self.own.copy() if plan.start is None else np.asarray(plan.start, float)[:3]
        self.plan = PlanData(self.agent_id, self.cycle, self.t0, start,
                             as_segments(plan.segments))
        return mode if plan.feasible else Mode.HOLD

    def _own_position_region(self):
        if self._own_region is None:
            s = self.settings
            try:
                area = sensed_bounds(s.bounds, self.own[0], s.sensing_radius)
                self._own_region = iris_region(self.own[0], self._obstacles, area,
                                               sensing_radius=s.sensing_radius).polytope
            except SeedInObstacle:
                self._own_region = None
        return self._own_region

    def _reference(self, mode):
        D = self.settings.dimension
        zero = np.zeros(D)
        if mode == Mode.FORMATION:
            t, w, segs = self._leader
            return ReferenceData(self.agent_id, self.cycle, mode, self.formation,
                                 self._offset(self.formation), t, w, segs)
        if mode == Mode.HOLD and self.plan is None:
            start = np.vstack([self.own, zero])
            return ReferenceData(self.agent_id, self.cycle, mode, self.formation or '', zero,
                                 self.t0, start, ())
        segs = self.plan.segments
        if mode == Mode.TRANSITION and self.transition is not None:
            start = self._switch_start
        else:
            start = np.vstack([self.plan.start, segs[0].jerk if segs else zero])
        return ReferenceData(self.agent_id, self.cycle, mode, self.heading or '', zero,
                             self.t0, start, segs)

    @property
    def agreed(self):
        """The proposal the last decided cycle agreed on (:class:`ProposalData`)."""
        return self._best

    @property
    def leader(self):
        """The agreed virtual-leader trajectory ``(start_time, start (4, D), segments)``."""
        return self._leader

    def leader_from(self, t):
        """The agreed leader trajectory cut at time ``t``: ``(start (4, D), segments)``
        (no segments once its pieces are over)."""
        t_l, w_l, segs = self._leader
        return sum_of(t, [(t_l, trajectory_of(w_l, segs))])
