"""``leader`` node: publishes the state w of the leader (1) at a fixed rate.

w(t) = e^{S (t - epoch)} w0 from the scenario, or, with ``jerk_segments``, the
piecewise-constant-jerk motion of the UAV leader (18) starting from w0. Every sample is stamped
with the time at which it holds, so a follower can bring it to its own time with e^{S tau}.
"""
import sys
from dataclasses import dataclass

import numpy as np

from ..core.latency import Propagator
from ..core.models import uav_blocks, uav_leader
from ..errors import ZeppelinError
from ..planning.primitives import JerkTrajectory
from ..ros import convert
from ..ros.topics import TYPES
from .common import declare_scenario, fail, load_design, run_node

__all__ = ['LeaderParams', 'Leader', 'build', 'main']


@dataclass(frozen=True)
class LeaderParams:
    """Parameters of the leader node (read once at start)."""
    scenario: str
    rate_hz: float
    epoch: float
    jerk_segments: tuple
    frame_id: str

    @classmethod
    def declare(cls, node):
        return cls(
            scenario=declare_scenario(node),
            rate_hz=node.declare('rate_hz', 200.0, 'publication rate of leader_state [Hz]',
                                 lo=0.1, hi=2000.0),
            epoch=node.declare('epoch', 0.0, 'ROS time [s] at which w = w0 of the scenario; 0: '
                               'when the node starts (give the same epoch to a restarted leader '
                               'to continue the same trajectory)', lo=0.0),
            jerk_segments=tuple(node.declare(
                'jerk_segments', [], 'piecewise-constant jerk of the UAV leader (18) after the '
                'epoch: rows [duration s, jerk m/s^3 per axis] flattened; empty: w of (1)',
                kind='float[]')),
            frame_id=node.declare('frame_id', 'world', 'frame_id of the header', kind='str'))


class Leader:
    """The leader node's state: the trajectory and its publisher."""

    def __init__(self, node):
        self.node = node
        self.params = prm = LeaderParams.declare(node)
        sc = load_design(node, prm.scenario).scenario
        self.S, self.w0 = sc.S, sc.w0
        self.epoch = prm.epoch or node.now()
        self.trajectory = self._jerk_trajectory(sc) if prm.jerk_segments else None
        self.propagate = Propagator(self.S)
        self.t_w, self.w = self.epoch, self.w0
        self.cls = node.message_class(TYPES['leader_state'])
        self.pub = node.publisher('leader_state', TYPES['leader_state'], 'default')
        node.timer(1.0 / prm.rate_hz, self.tick)
        node.logger.info(f'leader of {prm.scenario}: w0 = {np.round(self.w0, 4).tolist()}, '
                         f'{prm.rate_hz:g} Hz on {self.pub.topic}')

    def _jerk_trajectory(self, sc):
        D = sc.S.shape[0] // 4
        if sc.S.shape[0] % 4 or not np.array_equal(sc.S, uav_leader(D)[0]):
            fail(self.node, ZeppelinError('jerk_segments: the scenario leader is not the UAV '
                                          'model (18) (S of a [p, v, a, j] chain)'))
        seg = np.asarray(self.params.jerk_segments, float)
        if seg.size % (D + 1) or np.any(seg.reshape(-1, D + 1)[:, 0] < 0):
            fail(self.node, ZeppelinError(f'jerk_segments: expected rows of {D + 1} numbers '
                                          f'[duration >= 0, jerk x{D}], got {seg.size} values'))
        seg = seg.reshape(-1, D + 1)
        p, v, a, _ = uav_blocks(sc.w0, D)
        return JerkTrajectory(np.vstack([p, v, a]), seg[:, 0], seg[:, 1:])

    def state(self, t):
        """w at time t (s)."""
        if self.trajectory is not None:
            return self.trajectory.leader_state(t - self.epoch)
        self.w, self.t_w = self.propagate(self.w, t - self.t_w), t
        return self.w

    def tick(self):
        t = self.node.now()
        w = self.state(t)
        self.pub.publish(convert.leader_state_msg(
            self.cls, convert.header(self.node, t, self.params.frame_id), w))


def build(node):
    """Set up the leader on ``node`` (its timer publishes; nothing to report at exit)."""
    Leader(node)


def main(args=None):
    return run_node('leader', args, __doc__, build)


if __name__ == '__main__':
    sys.exit(main())
