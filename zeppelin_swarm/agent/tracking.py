"""The follower of one mission agent: observer (5) fed by its planner's reference, law (6) on
the shifted output (20), and the brake/hold policy for a reference gone stale. The mission
simulator and the follower node run the same :class:`ReferenceTracker`.
"""
from collections import deque
from dataclasses import dataclass, replace

import numpy as np

from ..core.models import formation_shift
from ..core.steppers import ConsensusLaw, Observer, Plant, sigma_p
from ..core.tracking_bound import tracking_bound
from ..planning.trajectories import trajectory_of, with_stop
from ..planning.primitives import PrimitiveGenerator
from ..planning.protocol import Mode, as_segments
from ..planning.safety import least_slot_gap
from .design import agent_design

__all__ = ['ReferenceTracker', 'StatePredictor', 'PlannerBounds', 'planner_bounds', 'SWITCH_SHARE', 'reference_timeout_of',
           'tracking_bounds', 'tracking_tolerance']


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
        # the brake of a stale reference flies the leader's limits as the planners fly them
        # (computed, maybe derated: ~0.5 s of CPU for the tracking bounds); computed here, at
        # start, not in the control loop at the moment the vehicle must brake
        self._stop_gen = PrimitiveGenerator(self.D, *planner_bounds(sc).leader_limits)

    def set_reference(self, ref):
        """Take a new :class:`~zeppelin_swarm.planning.cycle.ReferenceData`: the estimate moves
        by the change of slot offset (so that (20) and eta stay consistent, x̃ of (7) does not
        jump), then (5) is re-run from ``ref.start_time`` over the steps already taken."""
        moved = np.zeros_like(self.eta)
        if self.reference is not None:
            moved[:self.D] = self.reference.offset - ref.offset
        # where the pieces run out the vehicle brakes at the leader's limits (the motion the
        # planner checked the plan's stop with), instead of going on at their end's speed
        self.reference = ref
        self.traj = trajectory_of(ref.start, with_stop(ref.start, ref.segments, self._stop_gen))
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


class StatePredictor:
    """The vehicle's state carried from its stamp to now over the commands the follower sent.

    Across processes the state a follower reads is one to three control ticks old (the plant's
    publication, the transport, the follower's timer phase), and law (6) on a delayed state
    strays beyond the tracking bound, which models none (Scenario 1's follower on the bound's
    family, the plant at 400 Hz: 0.020 / 0.026 / 0.033 m per axis at 1 / 2 / 3 ticks, 0.014 m
    undelayed, the bound 0.016 m per axis). Plant (19) is known and so are the commands: the
    state is stepped from its stamp on, in steps of ``dt / substeps``, each under the command
    last sent at or before it (a command is taken as applied from its stamp on, the plant's
    zero-order hold; the transport of a command, well under a step on one host, is not
    modelled).

    Parameters
    ----------
    design : FollowerDesign
        The agent's design (its plant (19), ``p``, ``r``).
    dt : float
        Control step [s]; commands are recorded once per step.
    max_age : float
        A state older than this [s] is carried only this far (an unsynchronised clock across
        hosts must not run the prediction away); 0 turns prediction off.
    substeps : int
        Steps of the prediction per control step (4: the plant node's default 400 Hz at
        100 Hz).
    """

    def __init__(self, design, dt, max_age, substeps=4):
        self.h = float(dt) / int(substeps)
        self.max_steps = int(np.floor(max_age / self.h + 1e-9))
        self.plant = Plant.from_design(design, self.h)
        self._sent = deque(maxlen=int(np.ceil(max_age / dt)) + 2)     # (t, u)

    def sent(self, t, u):
        """Record the command ``u`` (q,) published with stamp ``t`` [s]."""
        self._sent.append((float(t), np.asarray(u, float).copy()))

    def predict(self, t_state, x, s, t):
        """``(x, s)`` carried from ``t_state`` to ``t`` [s] (as they are if the state is not
        older than half a step, or no command recorded before it is known)."""
        n = min(int(round((t - t_state) / self.h)), self.max_steps)
        sent = self._sent
        if n <= 0 or not sent or sent[0][0] > t_state + 0.5 * self.h:
            return x, s
        k = 0
        for i in range(n):
            tau = t - (n - i) * self.h + 0.5 * self.h      # the middle of step i
            while k + 1 < len(sent) and sent[k + 1][0] <= tau:
                k += 1
            x, s = self.plant.step(x, s, sent[k][1])
        return x, s


def reference_timeout_of(sc):
    """The follower's default ``reference_timeout`` (s): the peers' ``peer_timeout`` plus one
    planner period, when they stop the swarm for a planner that went silent."""
    return sc.peer_timeout + 1.0 / sc.planner_rate


#: The own MPC's limits are at least this times the leader's: a switch moves the slot offsets
#: with what the leader leaves of the own limits (here at least 1/6 of them).
SWITCH_SHARE = 1.2


@dataclass(frozen=True)
class PlannerBounds:
    """The room the planner keeps for the followers' tracking error and the limits it plans
    with (issue 11, items 2a, 2c and 3), computed from the scenario's follower design by
    :func:`~zeppelin_swarm.core.tracking_bound.tracking_bound`.

    Attributes
    ----------
    formation : float
        How far [m] an agent can be from its slot while the virtual leader moves within
        ``leader_limits`` (FORMATION).
    own : float
        The same while its own plan moves within ``own_limits`` (TRANSITION, INDIVIDUAL, and
        the moving slots of a switch, which move within the leader's limits plus the switch's,
        i.e. within the own limits).
    own_limits : (float, float, float)
        v, a, j [m/s, m/s^2, m/s^3] of the own MPC: the largest fraction (at most
        ``agent_fraction``) of the vehicle limits whose bound ``own`` fits ``room``
        (bisection).
    own_fraction : float
        That fraction.
    leader_limits : (float, float, float)
        The virtual leader's limits: the file's (``planner.leader_limits``, default half the
        vehicle's), each at most ``own_limits / SWITCH_SHARE``.
    leader_derated : bool
        Whether that cap lowered any of the file's leader limits.
    room : float
        Half of the least distance between two slots of any template or of any switch between
        two templates (:func:`~zeppelin_swarm.planning.safety.least_slot_gap`), less ``2 r``
        [m]: two agents each within ``own`` of slots that far apart keep constraint (25) with
        the bound, ``2 (r + own)``, so a switch passes its (25) check and the own MPC can
        always reach its slot beside a peer on its.
    margin : float
        ``planner.tracking_margin``: an extra margin [m] the file adds to the bounds.
    """
    formation: float
    own: float
    own_limits: tuple
    own_fraction: float
    leader_limits: tuple
    leader_derated: bool
    room: float
    margin: float

    @property
    def kept(self):
        """The room [m] every mode keeps beyond the agent radius for the tracking error: the
        larger bound (an agent just back from its own plan still carries its error) plus
        ``margin``."""
        return max(self.formation, self.own) + self.margin

    def line(self):
        """The one line the mission command and the planner node print at start."""
        o, ld = self.own_limits, self.leader_limits
        return (f'tracking bound (computed): {self.formation:.3f} m in formation, '
                f'{self.own:.3f} m on own plans and switches (slot room {self.room:.3f} m); '
                f'own MPC limits {o[0]:.2f} / {o[1]:.2f} / {o[2]:.2f} '
                f'({self.own_fraction:.2f} of the vehicle\'s), leader limits '
                f'{ld[0]:.2f} / {ld[1]:.2f} / {ld[2]:.2f}'
                + (' (derated to leave a switch room)' if self.leader_derated else '')
                + (f'; extra margin {self.margin:.3f} m' if self.margin else ''))


def planner_bounds(sc, steps=7):
    """The :class:`PlannerBounds` of a mission scenario.

    Parameters
    ----------
    sc : MissionScenario
    steps : int
        Bisection steps on the own-MPC fraction of the vehicle limits (in [0.05,
        ``agent_fraction``]).
    """
    dt = 1.0 / sc.control_rate
    vehicle = np.array([sc.v_max, sc.a_max, sc.j_max], float)

    def bound(limits):
        return tracking_bound(sc.epsilon, sc.mu, dt, sc.a_max, sc.j_max,
                              tuple(float(x) for x in limits), sc.dimension)
    least = least_slot_gap([t.offsets for t in sc.formations.templates])
    room = (least - 2 * sc.agent_radius) / 2 if np.isfinite(least) else np.inf
    lo, hi = 0.05, float(sc.agent_fraction)
    best = lo
    if bound(hi * vehicle) <= room:
        best = hi
    else:
        for _ in range(int(steps)):
            mid = (lo + hi) / 2
            if bound(mid * vehicle) <= room:
                lo = best = mid
            else:
                hi = mid
    own = best * vehicle
    wanted = np.asarray(sc.leader_limits, float)
    leader = np.minimum(wanted, own / SWITCH_SHARE)
    return PlannerBounds(formation=bound(leader), own=bound(own),
                         own_limits=tuple(float(x) for x in own), own_fraction=float(best),
                         leader_limits=tuple(float(x) for x in leader),
                         leader_derated=bool((leader < wanted).any()), room=float(room),
                         margin=float(sc.tracking_margin))


def tracking_bounds(sc):
    """The :class:`PlannerBounds` of ``sc`` as a dict (the metrics' ``tracking_bound``)."""
    b = planner_bounds(sc)
    return dict(formation=b.formation, own=b.own, own_limits=list(b.own_limits),
                own_fraction=b.own_fraction, leader_limits=list(b.leader_limits),
                leader_derated=b.leader_derated, room=b.room, margin=b.margin)


def tracking_tolerance(sc):
    """How far [m] the agents' centroid may be from the leader's target when the swarm is
    there: the formation tracking bound (:func:`planner_bounds`). The outcome counts the swarm
    at a target within ``target_radius`` plus this."""
    return planner_bounds(sc).formation
