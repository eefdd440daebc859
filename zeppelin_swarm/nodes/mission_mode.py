"""Mission mode of the follower node: a ``kind: mission`` scenario (Section 4/5).

When the ``scenario`` parameter names a mission file (the plant then flies model (19) from the
agent's ``start`` at rest, with p = a_max, r = j_max:
:func:`zeppelin_swarm.agent.design.agent_model`),

- the follower (:class:`MissionFollower`) tracks its planner's ``reference``
  (``zeppelin_swarm_msgs/msg/Reference``): observer (5) with the reference trajectory as its
  leader, law (6) on the shifted output (20) ``y_i - offset``, exactly as the mission simulator's
  follower (the same :class:`~zeppelin_swarm.agent.tracking.ReferenceTracker`; a HOLD reference is
  tracked as the simulator does, to its stop). Until the first reference arrives it holds the
  vehicle where it is (law (6) with a leader at rest there), and tracking then starts from the
  vehicle's own state (``ReferenceTracker.restart``), so a follower restarted mid-flight takes
  the vehicle over where it is. A reference older than ``reference_timeout`` (its planner
  died) is braked (``ReferenceTracker.brake``): the slot comes to rest at the leader's limits,
  as the peers' slots do when their planners stop the swarm for the lost one. The vehicle's
  state is carried from its stamp to the tick over the commands sent
  (:class:`~zeppelin_swarm.agent.tracking.StatePredictor`, up to ``state_prediction_s`` old):
  across processes it is 1-3 ticks old, and law (6) on it strayed beyond the tracking bound.

It builds its design with :func:`zeppelin_swarm.agent.design.agent_design`, as the simulator does.
"""
import numpy as np

from ..agent.tracking import ReferenceTracker, StatePredictor, reference_timeout_of
from ..core.latency import catch_up
from ..core.lowgain import hold_target
from ..core.steppers import hold_command
from ..errors import ZeppelinError
from ..ros import convert
from ..scenario.mission import leader_start
from ..ros.topics import TYPES
from .common import FollowerOutput, Latest, LoopClock, fail, load_scenario_file

__all__ = ['MissionFollower', 'REFERENCE']

REFERENCE = TYPES['reference']
WAITING = 'no reference yet'


def _load(node, path, agent_id):
    sc = load_scenario_file(node, path, ('mission',))
    if agent_id not in sc.ids:
        fail(node, ZeppelinError(f'agent_id: {agent_id} is not an agent of {path} '
                                 f'(ids {sc.ids})'))
    return sc


class MissionFollower(FollowerOutput):
    """Follower of one agent in a mission: law (6) on (20) against the planner's reference,
    by the simulator's :class:`~zeppelin_swarm.agent.tracking.ReferenceTracker` (a reference that
    arrives after its ``start_time`` rewinds observer (5) to it, as if it had come on time)."""

    def __init__(self, node, params):
        self.node, self.params = node, params
        prm = params
        self.sc = sc = _load(node, prm.scenario, prm.agent_id)
        self.reference_timeout = node.declare(
            'reference_timeout', reference_timeout_of(sc), 'mission mode: brake the last '
            'reference when the newest is older than this [s] (default: the mission file\'s '
            'planner.peer_timeout_s plus one planner period, when the peers stop the swarm)',
            lo=1e-3, hi=60.0)
        max_age = node.declare(
            'state_prediction_s', 0.05, 'mission mode: carry the vehicle\'s state from its '
            'stamp to now over the commands sent, for a state up to this old [s] (older: this '
            'far); 0 turns it off', lo=0.0, hi=1.0)
        self.D = D = sc.dimension
        self.dt = 1.0 / prm.rate_hz
        w0 = np.zeros((4, D))
        w0[0] = leader_start(sc)
        # until the first reference the vehicle is held where it is (a follower started, or
        # restarted, while its vehicle is away from the initial slot must not fly it there);
        # the first reference is then tracked from the vehicle's own state, as after a hold
        self.tracker = ReferenceTracker(sc, prm.agent_id, self.dt, w0)
        self.design = d = self.tracker.design
        self.predictor = StatePredictor(d, self.dt, max_age)
        self.t_eta = None
        self.clock = LoopClock(prm.rate_hz, prm.timing_file)
        self.state = Latest(node, 'state', TYPES['state'],
                            lambda m: convert.agent_state_from_msg(m, d.n, d.q), 'sensor',
                            wake=False)
        self.reference = Latest(node, 'reference', REFERENCE,
                                lambda m: convert.reference_from_msg(m, D), wake=False)
        self.hold_at, self.holds, self.braking = None, 0, False
        self.hold_why = None          # why the follower holds (None: it tracks)
        self.cmd_cls = node.message_class(TYPES['command'])
        self.cmd_pub = node.publisher('command', TYPES['command'], 'default')
        node.timer(self.dt, self.clock.timed(self._step))
        node.logger.info(f'follower {prm.agent_id} of {prm.scenario} (mission mode): eps = '
                         f'{d.eps:g}, mu = {sc.mu:g}, {prm.rate_hz:g} Hz, tracks '
                         f'{self.reference.topic}')

    def _fresh_reference(self, t):
        """Hand a newly received fresh reference to the tracker; why not tracking (or None)."""
        if self.reference.value is None:
            return WAITING
        if not self.reference.fresh(t, self.reference_timeout):
            if self.tracker.reference is None or self.hold_at is not None:
                return 'no fresh reference'
            if not self.braking:                     # its planner died: brake the slot
                self.tracker.brake(t)
                self.braking, self.holds = True, self.holds + 1
                self.node.logger.warn(f'no fresh reference on {self.reference.topic}: braking '
                                      'the last one at the leader\'s limits')
            return None
        if self.braking:
            self.braking = False
            self.node.logger.info('reference: tracking')
        _, ref = self.reference.value
        if ref is not self.tracker.reference:
            self.tracker.set_reference(ref)
        return None

    def _step(self):
        now = self.node.now()
        if self.t_eta is None:
            self.t_eta = now - self.dt
        steps, _ = catch_up(self.t_eta, now, self.dt)     # beyond: skipped below
        if steps <= 0:
            return
        why = self._fresh_reference(self.t_eta)
        if why is None and self.hold_at is not None:   # back from a hold: from the vehicle on
            self.tracker.restart(*self.state.value[1:3])
        for _ in range(steps):
            if why is None:
                self.tracker.step(self.t_eta)
            self.t_eta += self.dt
        self.t_eta = max(self.t_eta, now - self.dt)
        if not self.state.fresh(self.t_eta, self.params.state_timeout):
            self.node.warn_once('no-state', f'no fresh state on {self.state.topic}: no command '
                                'until it arrives')
            return
        t_state, x, s, stale = self.state.value
        x, s = self.predictor.predict(t_state, x, s, self.t_eta)
        if stale:
            why = 'the vehicle reports a stale state'
        if why is not None:
            if self.hold_at is None:
                self.hold_at = hold_target(self.design, x)
                if why == WAITING:
                    self.node.logger.info(f'{why} on {self.reference.topic}: holding the '
                                          'vehicle where it is')
                else:
                    self.holds += 1
                    self.node.logger.warn(f'hold: {why}: bringing the vehicle to rest')
            elif why == WAITING and self.hold_why != WAITING:
                # a restarted follower whose vehicle braked by itself (its state was stale)
                self.node.logger.info(f'{why} on {self.reference.topic}: holding the vehicle '
                                      'where it is')
            self.hold_why = why
            u, mode = hold_command(self.design, x, s, self.hold_at), self.cmd_cls.MODE_HOLD
        else:
            if self.hold_at is not None:
                self.hold_at, self.hold_why = None, None
                self.node.logger.info('reference: tracking')
            u = self.tracker.command(x, s)
            mode = self.cmd_cls.MODE_HOLD if self.braking else self.cmd_cls.MODE_TRACK
        self.publish_command(self.t_eta, u, mode)
        self.predictor.sent(self.t_eta, u)
