"""Middleware benchmarks: ``dds-latency`` (middleware work) and ``control-loop`` (nodes work).

``dds_latency``: publish → callback latency between two OS processes on loopback over the DDS
backend. This process publishes ``ping`` (reliable, ``default`` QoS, a 12-double
``LeaderState``, ~140 bytes on the wire) stamped with ``CLOCK_MONOTONIC``; the echo node
(:mod:`zeppelin_swarm.ros.echo`, its own process) notes the monotonic time at which its callback
runs and answers on ``pong``. The one-way samples are callback time − publish time (one clock,
one host); the round trip is reported beside them. Pings go one at a time (the next after the
pong) at most ``rate`` per second, so the figure is the unloaded latency.
"""
import os
import signal
import subprocess
import sys
import time

from . import summarize

__all__ = ['dds_latency', 'control_loop']

_BENCH_DOMAIN = 231      # a domain id no test uses (tests use 10..99)


def _time(cls, ns):
    return cls(sec=ns // 10**9, nanosec=ns % 10**9)


def _ns(t):
    return t.sec * 10**9 + t.nanosec


def dds_latency(opts):
    """Publish → callback latency in µs (p50 goal ≤ 200 µs, p99 goal ≤ 1 ms)."""
    from ..ros import discovery, node_api

    n, warmup, gap_s = (300, 30, 0.002) if opts.quick else (5000, 200, 0.002)
    env = discovery.localhost_env(_BENCH_DOMAIN)
    env['ZEPPELIN_BACKEND'] = 'dds'
    os.environ.update({k: env[k] for k in ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE',
                                           'ZEPPELIN_BACKEND')})
    os.environ.pop('CYCLONEDDS_URI', None)
    echo = subprocess.Popen([sys.executable, '-m', 'zeppelin_swarm.ros.echo', '--ros-args',
                             '-r', '__ns:=/bench'], env=env, stdin=subprocess.DEVNULL,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            start_new_session=True)
    node = node_api.create_node('latency', ['--ros-args', '-r', '__ns:=/bench'])
    State = node.message_class('zeppelin_swarm_msgs/msg/LeaderState')
    Header = node.message_class('std_msgs/msg/Header')
    Time = node.message_class('builtin_interfaces/msg/Time')
    ping = node.publisher('ping', 'zeppelin_swarm_msgs/msg/LeaderState')
    got = []
    pong = node.subscription('pong', 'zeppelin_swarm_msgs/msg/LeaderEstimate',
                             lambda m: got.append((time.monotonic_ns(), m)))
    oneway, rtt, lost = [], [], 0
    try:
        deadline = time.monotonic() + 30.0
        while not (ping.subscription_count() and pong.publisher_count()):
            if time.monotonic() > deadline or echo.poll() is not None:
                raise RuntimeError('dds-latency: the echo process was not discovered within 30 s')
            node_api.spin_once(node, 0.05)
        w = [float(k) for k in range(12)]
        for k in range(warmup + n):
            got.clear()
            t0 = time.monotonic_ns()
            ping.publish(State(header=Header(stamp=_time(Time, t0), frame_id='bench'), w=w))
            until = time.monotonic() + 1.0
            while not got and time.monotonic() < until:
                node_api.spin_once(node, 0.05)
            if not got:
                lost += k >= warmup
                continue
            t2, msg = got[0]
            if k >= warmup and _ns(msg.leader_stamp) == t0:
                oneway.append((_ns(msg.header.stamp) - t0) / 1e3)
                rtt.append((t2 - t0) / 1e3)
            time.sleep(gap_s)
    finally:
        node.destroy()
        echo.send_signal(signal.SIGINT)
        try:
            echo_rc = echo.wait(timeout=10)
        except subprocess.TimeoutExpired:
            echo.kill()
            echo_rc = 'killed'
    rtt_stats = summarize('rtt', 'us', rtt)
    return summarize('dds-latency', 'us', oneway, lost=lost, qos='default (reliable, keep last 10)',
                     rtt_median=rtt_stats['median'], rtt_p99=rtt_stats['p99'],
                     goal={'median': 200.0, 'p99': 1000.0}, echo_exit=echo_rc,
                     processes=2, transport='loopback unicast')


# --- control_loop (owned by the nodes work) ------------------------------------------------
# The nodes helper adds ``control_loop(opts)`` below: period error of the follower loop with
# leader + 4 x follower + 4 x plant at 200 Hz and 500 Hz.
def control_loop(opts):
    raise NotImplementedError('control-loop benchmark: added by the nodes work')
