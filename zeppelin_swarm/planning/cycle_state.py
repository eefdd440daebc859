"""The data of the Section 4.4 cycle: its constant settings, the state of one cycle in
progress (:class:`CycleRun`, what :meth:`~zeppelin_swarm.planning.cycle.CycleMachine.start_cycle`
returns) and a decided cycle (:class:`CycleOutcome`, frozen)."""
from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from .intersection import Intersector, Polytope
from .iris import Region
from .modes import ModeDecision
from .protocol import HyperplanesData, Mode, PlanData, ProposalData, ReferenceData

__all__ = ['CycleSettings', 'CycleRun', 'CycleOutcome']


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
    follower_brake_after : float
        A reference this old (s, from the start of the cycle that decided it) may have been
        braked by its follower (the follower node's ``reference_timeout``, less the cycle a
        decision can take): an agent whose last decided cycle is that old -- deadlines missed
        in a row -- flies a braked reference, off its slot, and is not taken to be in FORMATION
        (``inf``: never).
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
    follower_brake_after: float = np.inf



@dataclass(eq=False)
class CycleRun:
    """One cycle of one agent, from :meth:`CycleMachine.start_cycle` to its decision.

    Owned by the machine: its rounds fill in the fields of the later phases (None until that
    phase), and a decided or abandoned run is never changed again.

    Attributes
    ----------
    cycle : int
    t0 : float
        Cycle start [s, shared clock].
    own : ndarray (3, D)
        The agent's measured p [m], v [m/s], a [m/s^2] (ENU world).
    obstacles : list of ndarray (k, D)
        Obstacle vertices [m] (those beyond ``sensing_radius`` of the agent are unseen).
    w0 : ndarray (4, D)
        The agreed virtual leader w(t0) of (18).
    region : Region or None
        The own IRIS region (None: nowhere to stand, or a stale planner).
    intersector : Intersector
        Algorithm 2 on the own region.
    outgoing : HyperplanesData
        The round-0 payload.
    timings : dict
        ms per step (``iris_ms``, ``proposal_ms``, ``decide_ms``).
    round : int
        The open round (``rounds(cycle)`` once decided).
    heard : set of int
        In-neighbours heard in the open round.
    sources : set of int
        In-neighbours heard in any round of the cycle so far (late payloads too).
    common : Polytope or None
        The final common region, from the end of the hyperplane rounds.
    common_empty : bool or None
        Whether it is empty (known once the agent proposed with a region).
    best : ProposalData or None
        The best proposal seen, from the end of the hyperplane rounds (own first).
    fits : tuple of bool or None
        The agreed fits, from the end of the proposal rounds of a vote cycle.
    """
    cycle: int
    t0: float
    own: np.ndarray
    obstacles: list
    w0: np.ndarray
    region: Optional[Region]
    intersector: Intersector
    outgoing: HyperplanesData
    timings: dict
    round: int = 0
    heard: set = field(default_factory=set)
    sources: set = field(default_factory=set)
    common: Optional[Polytope] = None
    common_empty: Optional[bool] = None
    best: Optional[ProposalData] = None
    fits: Optional[tuple] = None
    _own_region: object = False          # the region at the agent itself, computed once


@dataclass(frozen=True)
class CycleOutcome:
    """A decided cycle: what the agent flies until the next decision.

    Attributes
    ----------
    cycle : int
    t0 : float
    reference : ReferenceData
        For the follower.
    plan : PlanData or None
        To publish for the peers' (25): the own MPC plan, the moving slot of a switch, the
        slot along the agreed leader in FORMATION, a HOLD's brake.
    decision : ModeDecision
        Its ``mode`` may have turned HOLD after the own MPC (see ``mode``).
    mode : Mode
    hold_reason : str or None
    agreed : ProposalData
    region : Region or None
        The own IRIS region.
    common : Polytope
        The common region.
    """
    cycle: int
    t0: float
    reference: ReferenceData
    plan: Optional[PlanData]
    decision: ModeDecision
    mode: Mode
    hold_reason: Optional[str]
    agreed: ProposalData
    region: Optional[Region]
    common: Polytope

    @property
    def fallback(self):
        return self.decision.fallback

    @property
    def stopped(self):
        return self.decision.stopped
