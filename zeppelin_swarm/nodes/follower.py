"""``follower`` node: observer (5) and law (6) of one follower, at ``rate_hz``.

Inputs (cached by their callbacks, read by the tick):

- its own ``state`` (sensor-data QoS) from its plant or vehicle bridge;
- the ``leader_estimate`` of every in-neighbour j of the scenario's graph, on the peer topic
  ``/uav<j>/leader_estimate`` (``peer_topic``), and, when a_i0 = 1, the leader's
  ``leader_state``.

Each tick brings every input to the follower's own time with e^{S tau} from its stamp (latency
compensation), leaves out the ones older than ``neighbor_timeout`` (logged when they go and when
they come), steps observer (5) and publishes ``leader_estimate`` and the ``command`` of law (6).

The estimate carries the stamp of the newest leader sample it rests on, taken over the leader
(if heard) and the fresh in-neighbours. When that is older than ``leader_timeout`` the follower
has lost every path to the leader: it enters hold mode (``MODE_HOLD``), law (6) toward the
equilibrium that keeps its own output where the hold began
(:func:`~zeppelin_swarm.core.lowgain.hold_target`, :func:`~zeppelin_swarm.core.steppers.
hold_command`), which stops the vehicle there inside its actuator limits, whatever its model
(double integrator, oscillator, chain); it resumes tracking as soon as a path returns. A model
that has no such equilibrium (:func:`~zeppelin_swarm.core.lowgain.hold_regulator`) is refused
at start (exit status 2).
"""
import math
import sys
from dataclasses import dataclass

import numpy as np

from ..core.latency import Propagator, catch_up
from ..core.lowgain import hold_regulator, hold_target
from ..core.steppers import ConsensusLaw, Observer, hold_command
from ..errors import AssumptionError
from ..ros import convert
from ..scenario import kind_of
from ..ros.topics import TYPES
from .common import (FollowerOutput, Latest, LoopClock, declare_agent_id, declare_scenario, fail,
                     load_design, run_node)
from .mission_mode import MissionFollower

__all__ = ['FollowerParams', 'FollowerNode', 'build', 'main']


@dataclass(frozen=True)
class FollowerParams:
    """Parameters of the follower node (read once at start)."""
    scenario: str
    agent_id: int
    rate_hz: float
    neighbor_timeout: float
    leader_timeout: float
    state_timeout: float
    leader_topic: str
    peer_topic: str
    timing_file: str
    frame_id: str

    @classmethod
    def declare(cls, node):
        return cls(
            scenario=declare_scenario(node),
            agent_id=declare_agent_id(node),
            rate_hz=node.declare('rate_hz', 200.0, 'rate of observer (5) and law (6) [Hz]',
                                 lo=1.0, hi=2000.0),
            neighbor_timeout=node.declare('neighbor_timeout', 0.25, 'an in-neighbour estimate '
                                          '(or leader sample) older than this [s] leaves the '
                                          'coupling sum of (5)', lo=1e-3, hi=60.0),
            leader_timeout=node.declare('leader_timeout', 1.0, 'hold when the newest leader '
                                        'sample reachable through fresh inputs is older than '
                                        'this [s]', lo=1e-3, hi=600.0),
            state_timeout=node.declare('state_timeout', 0.25, 'no command is sent while the own '
                                       'state is older than this [s]', lo=1e-3, hi=60.0),
            leader_topic=node.declare('leader_topic', '/leader_state', 'the leader state '
                                      '(heard when a_i0 = 1)', kind='str'),
            peer_topic=node.declare('peer_topic', '/uav{id}/leader_estimate', 'topic of '
                                    'in-neighbour {id}\'s estimate', kind='str'),
            timing_file=node.declare('timing_file', '', 'when set, [start, end, cpu] of every tick '
                                     '(s; monotonic, thread CPU) are saved there as .npy at exit',
                                     kind='str'),
            frame_id=node.declare('frame_id', 'world', 'frame_id of the headers', kind='str'))


class FollowerNode(FollowerOutput):
    """State and wiring of one follower."""

    def __init__(self, node, params):
        self.node = node
        self.params = prm = params
        des = load_design(node, prm.scenario, prm.agent_id)
        sc, i = des.scenario, prm.agent_id
        self.design = d = des.followers[i - 1]
        try:
            self.hold_reg = hold_regulator(d)
        except AssumptionError as exc:
            fail(node, exc)
        s_dim = sc.S.shape[0]
        self.dt = 1.0 / prm.rate_hz
        self.observer = Observer(sc.S, des.mu, self.dt)
        self.law = ConsensusLaw(d)
        self.propagate = Propagator(sc.S, horizon=max(prm.neighbor_timeout, 10 * self.dt))
        self.eta, self.t_eta = sc.followers[i - 1].eta0.copy(), None
        self.clock = LoopClock(prm.rate_hz, prm.timing_file)

        self.state = Latest(node, 'state', TYPES['state'],
                            lambda m: convert.agent_state_from_msg(m, d.n, d.q), 'sensor',
                            wake=False)
        estimate = lambda m: convert.leader_estimate_from_msg(m, s_dim)  # noqa: E731
        self.neighbors = {j: Latest(node, prm.peer_topic.format(id=j), TYPES['leader_estimate'],
                                    estimate, wake=False) for j in sc.graph.in_neighbors(i)}
        self.leader = None
        if sc.graph.hears_leader(i):
            self.leader = Latest(node, prm.leader_topic, TYPES['leader_state'],
                                 lambda m: convert.leader_state_from_msg(m, s_dim), wake=False)
        self.fresh = {j: False for j in self.neighbors}
        self.t_leader = -math.inf          # newest leader sample the estimate rests on
        self.hold = None                   # HoldTarget (None: tracking)
        self.holds = 0

        self.cmd_cls = node.message_class(TYPES['command'])
        self.est_cls = node.message_class(TYPES['leader_estimate'])
        self.cmd_pub = node.publisher('command', TYPES['command'], 'default')
        self.est_pub = node.publisher('leader_estimate', TYPES['leader_estimate'], 'default')
        node.timer(self.dt, self.clock.timed(self._step))
        hears = ', '.join(['leader'] * (self.leader is not None)
                          + [self.neighbors[j].topic for j in self.neighbors])
        node.logger.info(f'follower {i} of {prm.scenario}: eps = {d.eps:g}, mu = {des.mu:.4g}, '
                         f'{prm.rate_hz:g} Hz, hears {hears}')

    # -- inputs ----------------------------------------------------------------------------
    def _inputs(self, t):
        """Fresh inputs of (5) brought to time t, and the newest leader stamp they rest on."""
        timeout, etas, t_leader = self.params.neighbor_timeout, [], -math.inf
        for j, src in self.neighbors.items():
            fresh = src.fresh(t, timeout)
            if fresh != self.fresh[j]:
                self.fresh[j] = fresh
                self.node.logger.info(f'in-neighbour {j} ({src.topic}) ' + (
                    'fresh: in the coupling sum of (5)' if fresh else
                    f'stale ({src.age(t):.3f} s old): left out of the coupling sum of (5)'))
            if fresh:
                t_j, eta_j, _, t_lead_j = src.value
                etas.append(self.propagate(eta_j, t - t_j))
                t_leader = max(t_leader, t_lead_j)
        w = None
        if self.leader is not None and self.leader.fresh(t, timeout):
            t_w, w = self.leader.value
            w = self.propagate(w, t - t_w)
            t_leader = max(t_leader, t_w)
        return etas, w, t_leader

    # -- tick ------------------------------------------------------------------------------
    def _step(self):
        now = self.node.now()
        if self.t_eta is None:
            self.t_eta = now - self.dt
        steps, skipped = catch_up(self.t_eta, now, self.dt)
        if skipped:                # beyond CATCH_UP_S: carry eta across the gap by e^{S tau}
            self.eta = self.propagate(self.eta, now - self.dt - self.t_eta)
            self.t_eta, steps = now - self.dt, 1
        if steps == 0:
            return
        etas, w, t_leader = self._inputs(self.t_eta)
        self.t_leader = max(self.t_leader, t_leader)
        E = self.observer.E
        for _ in range(steps):
            self.eta = self.observer.step(self.eta, etas, w)
            etas = [E @ e for e in etas]
            w = None if w is None else E @ w
        self.t_eta += steps * self.dt
        path = self.t_eta - self.t_leader <= self.params.leader_timeout
        self._publish_estimate(path)
        self._command(path)

    def _publish_estimate(self, path):
        t_lead = self.t_leader if self.t_leader > 0 else 0.0
        self.est_pub.publish(convert.leader_estimate_msg(
            self.est_cls, convert.header(self.node, self.t_eta, self.params.frame_id),
            self.params.agent_id, self.eta, path, self.node.stamp(t_lead)))

    def _command(self, path):
        if not self.state.fresh(self.t_eta, self.params.state_timeout):
            self.node.warn_once('no-state', f'no fresh state on {self.state.topic}: no command '
                                'until it arrives (the plant zeroes a stale command)')
            return
        _, x, s, stale = self.state.value
        hold = not path or stale
        if hold and self.hold is None:
            self.hold = hold_target(self.design, x, self.hold_reg)
            self.holds += 1
            at, began = (np.array2string(y, precision=3) for y in (self.hold.y,
                                                                    self.hold.y_began))
            self.node.logger.warn('hold: ' + ('no path to the leader (newest leader sample '
                                  f'{self.t_eta - self.t_leader:.3f} s old)' if not path else
                                  'the vehicle reports a stale state')
                                  + f': stopping with the output at {at}' + (
                                      f' (began at {began}; holding that needs an actuator '
                                      'beyond the position limit)' if self.hold.moved else ''))
        elif not hold and self.hold is not None:
            self.hold = None
            self.node.logger.info('leader path back: tracking')
        if hold:
            u, mode = hold_command(self.design, x, s, self.hold), self.cmd_cls.MODE_HOLD
        else:
            u, mode = self.law.command(x, s, self.eta), self.cmd_cls.MODE_TRACK
        self.publish_command(self.t_eta, u, mode)


def build(node):
    """Set up the follower on ``node``; returns its exit report."""
    prm = FollowerParams.declare(node)
    # A kind: mission scenario: track the planner's reference (mission_mode.py).
    mission = kind_of(prm.scenario) == 'mission'
    return (MissionFollower(node, prm) if mission else FollowerNode(node, prm)).report


def main(args=None):
    return run_node('follower', args, __doc__, build)


if __name__ == '__main__':
    sys.exit(main())
