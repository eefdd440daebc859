"""The plain-data messages of the Section 4.4 protocol, numpy only.

Each dataclass mirrors one ``.msg`` of ``msg_defs/`` field for field (arrays ``(4, D)`` /
``(3, D)`` are the ``[p, v, a, j]`` / ``[p, v, a]`` blocks of the message's flat ``start``;
times are float seconds). :mod:`zeppelin_swarm.planning.cycle` produces and consumes them;
:mod:`zeppelin_swarm.ros.convert` turns them into messages and back. Nothing here imports a
solver, so the middleware can use these types without loading cvxpy or Clarabel.
"""
import enum
from dataclasses import dataclass

import numpy as np

__all__ = ['Mode', 'Segment', 'HyperplanesData', 'ProposalData', 'VoteData', 'PlanData',
           'ReferenceData', 'StartData', 'OPERATOR', 'agreed_epoch', 'MPCResult', 'as_segments',
           'agreed_proposal', 'majority_mode']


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
    stop: bool = False           # a swarm-wide stop: the proposer has lost a peer
    target: int = 0              # the mission target the proposer aims at (its index)
    formation: str = ''          # the template it flies or switches to ('' individual)
    joining: bool = False        # it (re)started, or flies back to its slot for one that did
    isolated: bool = False       # it heard no in-neighbour in the cycle's hyperplane rounds
    failsafe: bool = False       # the leader is the proposer's vehicle's failsafe brake less
                                 # its slot offset (its follower died in FORMATION)

    def key(self):
        """Order of agreement: a failsafe leader first (a vehicle braking by itself: the
        slots brake with it), then an isolated proposer's (it hears no other, so the others
        fly its leader or two leaders are flown), then a stop, then feasible, then least cost,
        then least proposer id."""
        return (not self.failsafe, not self.isolated, not self.stop, not self.feasible,
                self.cost, self.agent_id)

    @property
    def adopted(self):
        """Whether an agreed proposal becomes the leader: a feasible one, or an infeasible one
        that carries a fallback (segments); otherwise the previous leader stays."""
        return self.feasible or bool(self.segments)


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


#: ``agent_id`` of a :class:`StartData` sent by an operator (a start service), not an agent.
OPERATOR = 0


@dataclass(frozen=True)
class StartData:
    """``MissionStart``: ``agent_id``'s epoch (ROS time, s) for the mission ``mission``."""
    agent_id: int
    mission: str
    epoch: float


def agreed_epoch(starts, agents):
    """The epoch a swarm flies by, from the :class:`StartData` received (own one included).

    The earliest operator epoch (``agent_id`` :data:`OPERATOR`) when there is one; else the
    earliest of the agents' own proposals once every agent in ``agents`` has sent one; else
    None (keep waiting). Every agent that has received the same set of starts computes the same
    epoch, whatever the order they came in; starts from ids outside ``agents`` are ignored.
    """
    operator = [s.epoch for s in starts if s.agent_id == OPERATOR]
    if operator:
        return min(operator)
    proposals = {}
    for s in starts:
        if s.agent_id in agents:
            proposals[s.agent_id] = min(s.epoch, proposals.get(s.agent_id, s.epoch))
    if set(agents) - set(proposals):
        return None
    return min(proposals.values())


@dataclass(frozen=True)
class MPCResult:
    """What the two MPCs return (the leader's PSO proposal, the agent's own MPC: the cycle's
    ``propose_leader`` and ``plan_agent``): cost, feasibility and the jerk pieces; ``start``
    (3, D) the p, v, a the pieces start from at t0 when not the agent's own state (a fallback
    that continues an earlier plan). Not a message: the plan an agent publishes is
    :class:`PlanData`."""
    cost: float
    feasible: bool
    segments: tuple
    start: object = None



def as_segments(pieces):
    """Normalise a list of ``(duration, jerk)`` pairs or :class:`Segment` s to a tuple."""
    return tuple(p if isinstance(p, Segment) else Segment(float(p[0]), np.asarray(p[1], float))
                 for p in pieces)


def agreed_proposal(proposals):
    """The proposal the agreement picks among ``proposals`` (least
    :meth:`ProposalData.key`), or None when there are none."""
    return min(proposals, key=ProposalData.key, default=None)


def majority_mode(modes):
    """The :class:`Mode` most agents are in (a tie: the lowest value, the most nominal)."""
    modes = list(modes)
    return Mode(max(set(modes), key=lambda m: (modes.count(m), -int(m))))
