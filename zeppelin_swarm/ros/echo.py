"""``python -m zeppelin_swarm.ros.echo``: a node that answers every ``ping`` with a ``pong``.

It is the far end of the ``dds-latency`` benchmark and of the middleware's multi-process tests.
Each ``ping`` (``zeppelin_swarm_msgs/msg/LeaderState``, header stamp = the sender's
``CLOCK_MONOTONIC`` time) is answered on ``pong`` (``zeppelin_swarm_msgs/msg/LeaderEstimate``)
with ``leader_stamp`` = the ping's stamp, ``header.stamp`` = the monotonic time at which the
callback ran (so ``header.stamp - leader_stamp`` is the publish → callback latency; one clock,
one host) and ``eta`` = the ping's ``w``. Samples with a non-finite ``w`` are refused with
:meth:`reject` (counted, logged once). At exit it logs ``echo: answered N, rejected M``.

Parameters: ``qos`` (``default`` | ``sensor``).
"""
import math
import time

from . import node_api
from .topics import TYPES

__all__ = ['main']


def _time(cls, ns):
    return cls(sec=ns // 10**9, nanosec=ns % 10**9)


def main(args=None):
    node = node_api.create_node('echo', args, doc=__doc__)
    qos = node.declare('qos', 'default', 'QoS profile of ping and pong')
    Estimate = node.message_class(TYPES['pong'])
    Header = node.message_class('std_msgs/msg/Header')
    Time = node.message_class('builtin_interfaces/msg/Time')
    pong = node.publisher('pong', TYPES['pong'], qos)
    answered = [0]

    def on_ping(msg):
        t = time.monotonic_ns()
        if not all(math.isfinite(v) for v in msg.w):
            node.reject(node.resolve('ping'), 'non-finite w')
            return
        pong.publish(Estimate(header=Header(stamp=_time(Time, t), frame_id=msg.header.frame_id),
                              eta=list(msg.w), leader_path=True, leader_stamp=msg.header.stamp))
        answered[0] += 1

    node.subscription('ping', TYPES['ping'], on_ping, qos)
    node.logger.info('echo: ready')
    node_api.spin(node)
    node.logger.info(f'echo: answered {answered[0]}, rejected {node.rejected_count()}')


if __name__ == '__main__':
    main()
