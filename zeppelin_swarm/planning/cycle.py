"""The framework cycle of Section 4.4 as a per-agent state machine fed by plain data.

One :class:`AgentPlanner` per agent. A cycle starts at t0 and runs a fixed sequence of
communication rounds with the in-neighbours (d = graph diameter):

====================  ==========================================================================
rounds                what is exchanged
====================  ==========================================================================
0 .. d-1              :class:`HyperplanesData`: Algorithm 2 on the IRIS regions (steps 1-2)
d .. 2d-1             :class:`ProposalData`: each agent's PSO leader proposal, then the best one
                      seen so far is forwarded (steps 3-4: the least ``(cost, agent_id)`` wins)
2d .. 3d-1            :class:`VoteData`: which templates fit the common region at t0 + dt3
                      (step 5), only on formation cycles (``cycle % formation_every == 0``)
====================  ==========================================================================

After the last round the agent holds a :class:`ReferenceData` (what its follower tracks) and, in
the transition and individual modes, its own MPC plan :class:`PlanData` to publish for the peers'
inter-agent constraint (25). The mission simulator (in-process network) and the planner node
(DDS topics, round deadlines) drive it the same way::

    out = ap.start_cycle(cycle, t0, own_pva, obstacles)
    for k in range(ap.rounds(cycle)):
        ... deliver ``out`` to the out-neighbours; for each in-neighbour payload:
        ap.receive(k, sender, payload)
        out = ap.finish_round(k)
    ref, plan = ap.reference, ap.plan

A peer whose payload misses a round is simply left out of that round. With no loss every agent
ends a cycle with the same common region, the same leader trajectory and the same template.

Modes (``Mode``, equal to ``Reference.msg``'s constants): FORMATION (law (6) on the shifted
output (20) of the agreed virtual leader), TRANSITION (own MPC plan to the new template's slot;
becomes FORMATION once within ``settle_tol`` of the slot), INDIVIDUAL (own MPC plan towards the
agent's slot of the top template, when no template fits), HOLD (no feasible leader or plan:
come to rest).
"""
import enum
import time
from dataclasses import dataclass, replace
from typing import Callable, Optional

import numpy as np

from .formations import Formations, choose, slot_positions
from .intersection import Intersector, Polytope
from .iris import SeedInObstacle, iris_region
from .primitives import JerkTrajectory

__all__ = ['Mode', 'Segment', 'HyperplanesData', 'ProposalData', 'VoteData', 'PlanData',
           'ReferenceData', 'Plan', 'CycleSettings', 'AgentPlanner', 'trajectory_of', 'run_cycle']


class Mode(enum.IntEnum):
    """Reference modes, equal to the ``MODE_*`` constants of ``Reference.msg``."""
    FORMATION = 0
    TRANSITION = 1
    INDIVIDUAL = 2
    HOLD = 3


@dataclass(frozen=True)
class Segment:
    """``JerkSegment``: a piece of constant jerk (m/s^3, ``(D,)``) lasting ``duration`` s."""
    duration: float
    jerk: np.ndarray


@dataclass(frozen=True)
class HyperplanesData:
    """``Hyperplanes``: rows ``normals @ x <= offsets`` new since the sender's last round."""
    agent_id: int
    cycle: int
    round: int
    normals: np.ndarray          # (k, D)
    offsets: np.ndarray          # (k,)


@dataclass(frozen=True)
class ProposalData:
    """``LeaderProposal``: a virtual-leader trajectory; ``agent_id`` is the proposer."""
    agent_id: int
    cycle: int
    round: int
    cost: float
    feasible: bool
    start: np.ndarray            # (4, D): w(t0) of (18), rows p, v, a, j
    segments: tuple              # of Segment

    def key(self):
        """Order of agreement: feasible first, then least cost, then least proposer id."""
        return (not self.feasible, self.cost, self.agent_id)


@dataclass(frozen=True)
class VoteData:
    """``FormationVote``: which templates fit (priority order), as seen by the sender."""
    agent_id: int
    cycle: int
    round: int
    current: str
    fits: tuple


@dataclass(frozen=True)
class PlanData:
    """``PlannedTrajectory``: an agent's own MPC plan from ``start_time`` (s)."""
    agent_id: int
    cycle: int
    start_time: float
    start: np.ndarray            # (3, D): p, v, a
    segments: tuple


@dataclass(frozen=True)
class ReferenceData:
    """``Reference``: what the agent's follower tracks from ``start_time`` on."""
    agent_id: int
    cycle: int
    mode: Mode
    formation: str
    offset: np.ndarray           # (D,) Δp_i^f of (20); zero outside FORMATION
    start_time: float
    start: np.ndarray            # (4, D): p, v, a, j
    segments: tuple


@dataclass(frozen=True)
class Plan:
    """What the planner callables return: cost, feasibility and the jerk pieces."""
    cost: float
    feasible: bool
    segments: tuple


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


def _segments(pieces):
    """Normalise a list of ``(duration, jerk)`` pairs or :class:`Segment` s to a tuple."""
    return tuple(p if isinstance(p, Segment) else Segment(float(p[0]), np.asarray(p[1], float))
                 for p in pieces)


def trajectory_of(start, segments):
    """A :class:`JerkTrajectory` from a ``(3+, D)`` start and :class:`Segment` s."""
    start = np.asarray(start, float)
    D = start.shape[1]
    return JerkTrajectory(start[:3], [s.duration for s in segments],
                          np.array([s.jerk for s in segments], float).reshape(-1, D))


def _state_at(start_time, start, segments, t):
    """``(p, v, a, j)`` rows ``(4, D)`` of a jerk trajectory at absolute time ``t``."""
    return np.vstack([x[0] for x in trajectory_of(start, segments).sample([t - start_time])])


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
        d, the rounds per phase (graph diameter; >= 1).
    formations : Formations
    settings : CycleSettings
    propose_leader : callable ``(t0, start (4, D), region: Polytope) -> Plan``
        The PSO leader planner (step 3).
    plan_agent : callable ``(t0, start (3, D), goal (3, D), region: Polytope | None,
        peer_plans: dict[int, PlanData]) -> Plan``
        The agent's own MPC (transition and individual modes).
    leader_start : (float, array_like (4, D))
        Time and state w of the virtual leader before the first cycle (at rest: no segments).
    formation : str or None
        The template flown at the start (None: individual).
    lookahead : callable ``(t0, w0 (4, D)) -> points (k, D)``, optional
        Where the swarm intends to go next (e.g. steepest descent of the navigation function
        from the leader). The own region is seeded at the leader; when it does not hold every
        look-ahead point, IRIS is also seeded at each of them and the region that holds the
        leader and the longest leading run of points is kept, so a region can reach into a
        corridor the leader is about to enter. Default: the leader only.

    Notes
    -----
    A proposal that is infeasible but carries segments is a fallback (the proposer's stop at
    the limits from w(t0)): when no feasible proposal is agreed, the swarm adopts it and keeps
    its formation rather than holding, so the leader's trajectory stays continuous. Only an
    agreed proposal without segments makes the agents HOLD.
    """

    def __init__(self, agent_id, slot, in_neighbors, diameter, formations, settings,
                 propose_leader: Callable, plan_agent: Callable, leader_start,
                 formation: Optional[str] = None, lookahead: Optional[Callable] = None):
        self.agent_id, self.slot = int(agent_id), int(slot)
        self.in_neighbors = frozenset(int(j) for j in in_neighbors)
        self.d = max(1, int(diameter))
        self.formations: Formations = formations
        self.settings: CycleSettings = settings
        self._propose, self._plan_agent = propose_leader, plan_agent
        self._lookahead = lookahead
        t, w = leader_start
        w = np.zeros((4, settings.dimension)) + np.asarray(w, float).reshape(4, -1)
        self._leader = (float(t), w, ())
        if formation is not None:
            formations.index(formation)          # KeyError names an unknown template
        self.formation = formation
        self.mode = Mode.TRANSITION if formation is not None else Mode.INDIVIDUAL
        self._streak = [0] * len(formations)
        self.peer_plans = {}
        self.rejected = 0
        self.fallback = False
        self.cycle = None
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
        self.own = np.asarray(own_pva, float).reshape(3, s.dimension)
        self._obstacles = list(obstacles)
        self._heard = set()
        self.w0 = _state_at(*self._leader, t0)
        self._own_region = None
        # The region is seeded at the virtual leader (the swarm's reference point, known alike
        # to all, so the regions overlap), then along the look-ahead, or at the agent itself
        # when the leader is blocked.
        self.region = self._seeded_region(self.w0, self.own[0])
        if self.region is not None:
            self._intersector = Intersector(self.region.A, self.region.b)
        else:                                      # nowhere to stand: an empty set, HOLD later
            eye = np.eye(s.dimension)
            self._intersector = Intersector(np.vstack([eye[:1], -eye[:1]]), np.array([-1.0, 0.0]))
        self._best = None
        self._fits = None
        self.timings = {'iris_ms': 1e3 * (time.perf_counter() - tic)}
        normals, offsets = self._intersector.outgoing()
        return HyperplanesData(self.agent_id, self.cycle, 0, normals, offsets)

    def _iris(self, seed):
        s = self.settings
        try:
            return iris_region(seed, self._obstacles, s.bounds, sensing_radius=s.sensing_radius,
                               sensing_centre=self.own[0])
        except SeedInObstacle:
            return None

    def _seeded_region(self, w0, own_p):
        """The own region: IRIS at the leader; if the first look-ahead point is not in it, the
        region (own or seeded at a look-ahead point) that holds some template's slots around the
        leader: the highest-priority template first, then the longest leading run of look-ahead
        points; when the leader is blocked (at rest), a region that reaches ahead at all comes
        first (how the swarm enters a corridor only a lower-priority template fits). Ties: the
        earlier seed."""
        r = self.settings.agent_radius
        region = self._iris(w0[0])
        if region is None:
            return self._iris(own_p)
        if self._lookahead is None:
            return region
        ahead = np.atleast_2d(np.asarray(self._lookahead(self.t0, w0), float))
        if not len(ahead) or region.contains(ahead[:1], r)[0]:
            return region
        blocked = np.linalg.norm(w0[1]) < 0.05
        best, score = region, None
        for other in [region] + [self._iris(seed) for seed in ahead]:
            if other is None:
                continue
            fits = self.formations.fits_all(other.polytope, w0[0], r)
            if not any(fits):
                continue
            inside = other.contains(ahead, r)
            run = len(inside) if inside.all() else int(np.argmin(inside))
            rank = -fits.index(True)
            # never trade the template for reach while the leader moves; once it is blocked
            # (at rest in front of a passage), reaching ahead comes first
            key = (run > 0, rank, run) if blocked else (rank, run)
            if score is None or key > score:
                best, score = other, key
        return best

    def receive(self, round_, sender, payload):
        """Take an in-neighbour's payload of round ``round_``; False (and counted) if refused."""
        ok = (self.cycle is not None and round_ == self._round < self.rounds(self.cycle)
              and sender in self.in_neighbors
              and sender not in self._heard and getattr(payload, 'cycle', None) == self.cycle
              and getattr(payload, 'round', None) == round_)
        kind = self.phase(round_) if ok else None
        if kind == 'hyperplanes' and isinstance(payload, HyperplanesData):
            self._intersector.merge(payload.normals, payload.offsets)
        elif kind == 'proposal' and isinstance(payload, ProposalData):
            if payload.key() < self._best.key():
                self._best = payload
        elif kind == 'vote' and isinstance(payload, VoteData) and \
                len(payload.fits) == len(self._fits):
            self._fits = tuple(a and bool(b) for a, b in zip(self._fits, payload.fits))
        else:
            self.rejected += 1
            return False
        self._heard.add(sender)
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
        if sender == self.agent_id or (old is not None and old.cycle > plan.cycle):
            return False
        self.peer_plans[sender] = plan
        return True

    # -- steps -------------------------------------------------------------------------------
    def _propose_own(self):
        """Steps 2-3: the common region is final; PSO proposal for the leader from w(t0)."""
        tic = time.perf_counter()
        self.common = self._intersector.polytope
        plan = Plan(np.inf, False, ())
        if self.region is not None and not self.common.is_empty():
            plan = self._propose(self.t0, self.w0, self.common)
        self._best = ProposalData(self.agent_id, self.cycle, self.d, float(plan.cost),
                                  bool(plan.feasible), self.w0, _segments(plan.segments))
        self.timings['proposal_ms'] = 1e3 * (time.perf_counter() - tic)

    def _leader_after_agreement(self):
        best = self._best
        if best.feasible or best.segments:
            return (self.t0, best.start, best.segments)
        return self._leader

    def _vote_own(self):
        """Step 5: which templates fit the common region around the leader at t0 + dt3."""
        leader = self._leader_after_agreement()
        p3 = _state_at(*leader, self.t0 + self.settings.dt3)[0]
        self._fits = self.formations.fits_all(self.common, p3, self.settings.agent_radius)

    def _decide(self):
        s, tic = self.settings, time.perf_counter()
        feasible = (self._best.feasible or bool(self._best.segments)) and self.region is not None
        self.fallback = feasible and not self._best.feasible
        self._leader = self._leader_after_agreement()
        if self._fits is not None:
            self._streak = [n + 1 if ok else 0 for n, ok in zip(self._streak, self._fits)]
            target = choose(self.formations, self.formation, self._fits, self._streak,
                            s.upgrade_hold)
        else:
            target = self.formation
        if target is None:
            mode = Mode.INDIVIDUAL
        elif target != self.formation or self.mode == Mode.INDIVIDUAL:
            mode = Mode.TRANSITION
        elif self.mode == Mode.FORMATION or self._settled(target):
            mode = Mode.FORMATION
        else:
            mode = Mode.TRANSITION
        self.formation = target
        if not feasible:
            mode = Mode.HOLD
        self.plan = None
        if mode in (Mode.TRANSITION, Mode.INDIVIDUAL):
            mode = self._plan_own(mode)
        self.mode = mode
        self.reference = self._reference(mode)
        self.timings['decide_ms'] = 1e3 * (time.perf_counter() - tic)

    def _offset(self, name):
        return np.asarray(self.formations[name].offsets, float)[self.slot]

    def _settled(self, name):
        w = self.w0
        slot = slot_positions(self._offset(name)[None, :], w[0])[0]
        return (np.linalg.norm(self.own[0] - slot) <= self.settings.settle_tol
                and np.linalg.norm(self.own[1] - w[1]) <= self.settings.settle_speed)

    def _plan_own(self, mode):
        """Own MPC to the slot at t0 + horizon (transition: the new template; individual: the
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
        self.plan = PlanData(self.agent_id, self.cycle, self.t0, self.own.copy(),
                             _segments(plan.segments))
        return mode if plan.feasible else Mode.HOLD

    def _own_position_region(self):
        if self._own_region is None:
            s = self.settings
            try:
                self._own_region = iris_region(self.own[0], self._obstacles, s.bounds,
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
        start = np.vstack([self.own, segs[0].jerk if segs else zero])
        return ReferenceData(self.agent_id, self.cycle, mode, self.formation or '', zero,
                             self.t0, start, segs)

    @property
    def leader(self):
        """The agreed virtual-leader trajectory ``(start_time, start (4, D), segments)``."""
        return self._leader


def run_cycle(planners, cycle, t0, states, obstacles, deliver=None):
    """Drive one cycle of every agent in one process (a lossless or lossy ideal network).

    Parameters
    ----------
    planners : dict[int, AgentPlanner]
    cycle : int
    t0 : float
    states : dict[int, array_like (3, D)]
        Each agent's measured ``[p, v, a]``.
    obstacles : sequence or dict[int, sequence]
        Obstacle vertex arrays (the same for all, or per agent).
    deliver : callable ``(round, sender, receiver) -> bool``, optional
        False drops that payload (message loss); default: everything arrives.

    Returns
    -------
    dict[int, ReferenceData]
    """
    out = {i: ap.start_cycle(cycle, t0, states[i],
                             obstacles[i] if isinstance(obstacles, dict) else obstacles)
           for i, ap in planners.items()}
    rounds = {ap.rounds(cycle) for ap in planners.values()}
    if len(rounds) != 1:
        raise ValueError(f'agents disagree on the rounds of cycle {cycle}: {sorted(rounds)}')
    for k in range(rounds.pop()):
        for i, ap in planners.items():
            for j in sorted(ap.in_neighbors):
                if j in out and out[j] is not None and (deliver is None or deliver(k, j, i)):
                    ap.receive(k, j, out[j])
        out = {i: ap.finish_round(k) for i, ap in planners.items()}
    for i, ap in planners.items():
        if ap.plan is not None:
            for j, peer in planners.items():
                if i in peer.in_neighbors:
                    peer.receive_plan(i, ap.plan)
    return {i: ap.reference for i, ap in planners.items()}
