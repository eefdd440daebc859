"""The follower of one mission agent: observer (5) fed by its planner's reference, law (6) on
the shifted output (20), and the brake/hold policy for a reference gone stale. The mission
simulator and the follower node run the same :class:`ReferenceTracker`.
"""
from collections import deque
from dataclasses import replace

import numpy as np

from ..core.models import formation_shift
from ..core.steppers import ConsensusLaw, Observer, sigma_p
from ..core.tracking_bound import tracking_bound
from ..planning.trajectories import trajectory_of
from ..planning.primitives import PrimitiveGenerator
from ..planning.protocol import Mode, as_segments
from .design import agent_design

__all__ = ['ReferenceTracker', 'reference_timeout_of', 'tracking_bounds', 'tracking_tolerance']


class ReferenceTracker:
    """Observer (5) fed by the planner's reference and law (6) on the shifted output (20): the
    follower of one mission agent, as the simulator and the follower node both run it.

    A reference is defined from its ``start_time`` on; one that arrives later (in the node:
    the cycle's compute and communication time after t0, ~0.2 s at 4 Hz) is applied as if it
    had been there from ``start_time``: the observer is rewound to its state at ``start_time``
    (kept for the last ``memory`` seconds) and re-run over the reference. Feeding (5) the
    superseded reference over that lag instead triples the tracking error (Scenario 1: mean
    slot error 0.06 m with the rewind, 0.16 m without, at a 0.2 s lag).

    Parameters
    ----------
    sc : MissionScenario
    agent_id : int
    dt : float
        Control step [s].
    eta0 : (4 D,) or (4, D) array
        Initial estimate of w (p, v, a, j blocks).
    memory : float
        How far back [s] a late reference may still rewind the observer.
    """

    def __init__(self, sc, agent_id, dt, eta0, memory=1.0):
        S, _, self.design = agent_design(sc, agent_id)
        self.D, self.dt = sc.dimension, float(dt)
        self.observer, self.law = Observer(S, sc.mu, dt), ConsensusLaw(self.design)
        self.eta = np.asarray(eta0, float).ravel().copy()
        self.reference = self.traj = None
        self._past = deque(maxlen=int(np.ceil(memory / dt)) + 1)    # (t, eta before step t)
        self._leader_limits, self._stop_gen = sc.leader_limits, None

    def set_reference(self, ref):
        """Take a new :class:`~zeppelin_swarm.planning.cycle.ReferenceData`: the estimate moves
        by the change of slot offset (so that (20) and eta stay consistent, x̃ of (7) does not
        jump), then (5) is re-run from ``ref.start_time`` over the steps already taken."""
        moved = np.zeros_like(self.eta)
        if self.reference is not None:
            moved[:self.D] = self.reference.offset - ref.offset
        self.reference, self.traj = ref, trajectory_of(ref.start, ref.segments)
        past = [t for t, _ in self._past if t >= ref.start_time - 0.5 * self.dt]
        if past:
            self.eta = self._past[len(self._past) - len(past)][1]
            self._past.clear()
        self.eta = self.eta + moved
        for t in past:
            self.step(t)

    def w(self, t):
        """w(t) of (18) the follower tracks: the reference at time t (HOLD without pieces: rest
        at the position where the hold began)."""
        ref = self.reference
        if ref.mode == Mode.HOLD and not ref.segments:
            w = np.zeros_like(ref.start)
            w[0] = ref.start[0]
            return w.ravel()
        return self.traj.leader_state(t - ref.start_time)

    def brake(self, t):
        """The reference has gone stale (its planner died): from ``t`` on, track the
        reference's own state at ``t`` brought to rest at the leader's limits. A planner that
        loses a peer stops the swarm with the leader's brake (``peer_timeout`` after it last
        heard the peer; ``reference_timeout_of`` is that plus one cycle), so the orphaned
        vehicle's slot brakes alike, at about the same time, instead of stopping on its own."""
        ref = self.reference
        if ref.mode == Mode.HOLD and not ref.segments:
            return                                    # already at rest
        w = np.vstack([x[0] for x in self.traj.sample([t - ref.start_time])])
        if self._stop_gen is None:
            self._stop_gen = PrimitiveGenerator(self.D, *self._leader_limits)
        segments = as_segments(self._stop_gen.brake(w[:3]).segments)
        self.set_reference(replace(ref, start_time=t, start=w, segments=segments))

    def step(self, t):
        """Observer (5) from t to t + dt, fed w(t)."""
        self._past.append((t, self.eta))
        self.eta = self.observer.step(self.eta, (), self.w(t))

    def restart(self, x, s):
        """Start the estimate afresh where the vehicle is (when the follower begins tracking, or
        resumes after a hold): eta = (p - offset, v, sigma_p(s), 0) of the state x (2 D,) and
        actuator s (D,), so x̃ of (7) is zero and (5) carries eta to the reference from there.
        (Starting at the reference's w(t) instead, with the vehicle at rest and the leader
        already accelerating, makes law (6) ask for 10x the jerk limit: saturated for ~1 s,
        the slots overshot by 0.3 m in Scenario 1.)"""
        D = self.D
        eta = np.zeros((4, D))
        eta[0] = np.asarray(x[:D], float) - self.reference.offset
        eta[1] = x[D:2 * D]
        eta[2] = sigma_p(np.asarray(s, float), self.design.p)
        self._past.clear()
        self.eta = eta.ravel()

    def command(self, x, s):
        """Law (6) on the shifted output (20): u (D,) from the state x (2 D,), actuator s (D,)."""
        return self.law.command(formation_shift(x, self.reference.offset), s, self.eta)


def reference_timeout_of(sc):
    """The follower's default ``reference_timeout`` (s): the peers' ``peer_timeout`` plus one
    planner period, when they stop the swarm for a planner that went silent."""
    return sc.peer_timeout + 1.0 / sc.planner_rate


def tracking_bounds(sc):
    """The tracking bounds [m] of the scenario's followers (item 2a of issue 11), computed from
    their design by :func:`~zeppelin_swarm.core.tracking_bound.tracking_bound` (every agent
    has the same model (19), epsilon, mu and limits, so one design stands for all):

    ``formation``: how far an agent can be from its slot while the virtual leader moves within
    ``leader_limits`` (FORMATION mode); ``own``: while its own MPC plan moves within
    ``agent_fraction`` of the vehicle limits (TRANSITION and INDIVIDUAL modes, the moving slots
    of a switch); ``margin``: the ``tracking_margin`` the planner keeps (hand-set; it covers
    the formation bound but not the own-mode bound when that is larger: then agents flying
    their own plans near an obstacle may come that much closer than the plan)."""
    dt = 1.0 / sc.control_rate
    own = tuple(sc.agent_fraction * x for x in (sc.v_max, sc.a_max, sc.j_max))
    args = (sc.epsilon, sc.mu, dt, sc.a_max, sc.j_max)
    return dict(formation=tracking_bound(*args, sc.leader_limits, sc.dimension),
                own=tracking_bound(*args, own, sc.dimension), margin=sc.tracking_margin)


def tracking_tolerance(sc):
    """How far [m] the agents' centroid may be from the leader's target when the swarm is
    there: the formation tracking bound (:func:`tracking_bounds`). The outcome counts the swarm
    at a target within ``target_radius`` plus this."""
    return tracking_bounds(sc)['formation']
