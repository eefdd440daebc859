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
import sys
import time

from ... import processes
from ...ros import node_api
from ...ros.topics import TYPES
from ...scenario.consensus import load_scenario
from . import SCENARIOS, summarize

__all__ = ['dds_latency', 'control_loop']

_BENCH_DOMAIN = 231      # default domain id (ZEPPELIN_BENCH_DOMAIN overrides; tests use 10..99)


def _join_domain(domain_id):
    """Put this process's own nodes on ``domain_id`` (loopback, DDS backend); returns the
    environment for the node processes it starts."""
    env = processes.node_env(domain_id)
    os.environ.update({k: env[k] for k in ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE',
                                           'ZEPPELIN_BACKEND')})
    os.environ.pop('CYCLONEDDS_URI', None)
    return env


def _time(cls, ns):
    return cls(sec=ns // 10**9, nanosec=ns % 10**9)


def _ns(t):
    return t.sec * 10**9 + t.nanosec


def dds_latency(opts):
    """Publish → callback latency in µs (p50 goal ≤ 200 µs, p99 goal ≤ 1 ms)."""

    n, warmup, gap_s = (300, 30, 0.002) if opts.quick else (5000, 200, 0.002)
    env = _join_domain(int(os.environ.get('ZEPPELIN_BENCH_DOMAIN', _BENCH_DOMAIN)))
    echo = processes.start(processes.module_command('zeppelin_swarm.ros.echo', '--ros-args',
                                                    '-r', '__ns:=/bench'), env)
    node = node_api.create_node('latency', ['--ros-args', '-r', '__ns:=/bench'])
    State = node.message_class(TYPES['ping'])
    Header = node.message_class('std_msgs/msg/Header')
    Time = node.message_class('builtin_interfaces/msg/Time')
    ping = node.publisher('ping', TYPES['ping'])
    got = []
    pong = node.subscription('pong', TYPES['pong'],
                             lambda m: got.append((time.monotonic_ns(), m)))
    oneway, rtt, lost = [], [], 0
    load_before = os.getloadavg()[0]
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
        echo_rc = processes.stop(echo)
    rtt_stats = summarize('rtt', 'us', rtt)
    return summarize('dds-latency', 'us', oneway, lost=lost, qos='default (reliable, keep last 10)',
                     rtt_median=rtt_stats['median'], rtt_p99=rtt_stats['p99'],
                     goal={'median': 200.0, 'p99': 1000.0}, echo_exit=echo_rc,
                     processes=2, transport='loopback unicast',
                     load_avg_1min=[round(load_before, 2), round(os.getloadavg()[0], 2)])


# --- control_loop (nodes work) ---------------------------------------------------------------
_LOOP_DOMAIN = 230
_LOOP_SCENARIO = 'hetero4.yaml'


def _loop_run(rate_hz, seconds, scenario, workdir):
    """One swarm (leader + N x (follower, plant)) with the followers at ``rate_hz``.

    Returns the |period error| and tick work-time samples (us) of every follower inside the
    measurement window, the count of periods longer than 1.5 nominal, and the exit status of
    every process.
    """
    import numpy as np


    N = load_scenario(scenario).N
    env = _join_domain(_LOOP_DOMAIN)

    def start(node, *args):
        return processes.start(processes.module_command(
            f'zeppelin_swarm.nodes.{node}', '--ros-args', '-p', f'scenario:={scenario}', *args),
            env)

    dumps = [os.path.join(workdir, f'ticks_{rate_hz:g}_{i}.npy') for i in range(1, N + 1)]
    procs = {'leader': start('leader')}
    for i in range(1, N + 1):
        ns = ('-r', f'__ns:=/uav{i}')
        procs[f'plant{i}'] = start('plant', *ns, '-p', f'rate_hz:={max(400.0, rate_hz):.1f}')
        procs[f'follower{i}'] = start('follower', *ns, '-p', f'rate_hz:={float(rate_hz):.1f}',
                                      '-p', f'timing_file:={dumps[i - 1]}')
    node = node_api.create_node('control_loop_probe', ['--ros-args'])
    seen = set()
    for i in range(1, N + 1):
        node.subscription(f'/uav{i}/command', TYPES['command'],
                          lambda m, i=i: seen.add(i))
    try:
        deadline = time.monotonic() + 120.0
        while len(seen) < N:                       # ready: every follower has commanded
            if time.monotonic() > deadline or any(p.poll() is not None for p in procs.values()):
                raise RuntimeError('control-loop: the swarm did not come up within 120 s')
            node_api.spin_once(node, 0.05)
        t0 = time.monotonic() + 1.0                # one settling second, then the window
        end = t0 + seconds
        while time.monotonic() < end:
            node_api.spin_once(node, 0.1)
    finally:
        node.destroy()
        codes = dict(zip(procs, processes.stop_all(procs.values(), timeout=15)))
    errors, work, late = [], [], 0
    for path in dumps:
        rec = np.load(path)
        rec = rec[(rec[:, 0] >= t0) & (rec[:, 0] <= end)]
        periods = np.diff(rec[:, 0])
        errors.append(np.abs(periods - 1.0 / rate_hz) * 1e6)
        work.append((rec[:, 1] - rec[:, 0]) * 1e6)
        late += int(np.sum(periods > 1.5 / rate_hz))
    return np.concatenate(errors), np.concatenate(work), late, codes


def control_loop(opts):
    """Period error of the follower loop (|actual - nominal period|, us) with the leader,
    4 followers and 4 plants as 9 processes on hetero4.yaml, at 200 Hz and at 500 Hz.

    Each follower records the monotonic start and end of every tick (``timing_file``) and saves
    them at exit (``tick_work`` is the time a tick itself takes, apart from waiting for the
    CPU); the window starts one second after every follower has commanded. Plants run at
    max(400 Hz, follower rate), the leader at 200 Hz. The headline figures are the 500 Hz run
    (goal p99 <= 1 ms); the 200 Hz run is under ``at_200hz``.
    """
    import tempfile

    seconds = 3.0 if opts.quick else 20.0
    scenario = str(SCENARIOS / _LOOP_SCENARIO)
    load = os.getloadavg()[0]
    runs = {}
    with tempfile.TemporaryDirectory() as work:
        for rate in (200.0, 500.0):
            runs[rate] = _loop_run(rate, seconds, scenario, work)
    def work_stats(samples):
        w = summarize('tick-work', 'us', samples)
        return {k: w[k] for k in ('median', 'p99', 'max')}

    errors, work, late, codes = runs[500.0]
    low = summarize('control-loop@200Hz', 'us', runs[200.0][0], late_periods=runs[200.0][2],
                    tick_work=work_stats(runs[200.0][1]))
    ok = all(c == 0 for run in runs.values() for c in run[3].values())
    return summarize('control-loop', 'us', errors, rate_hz=500.0, late_periods=late,
                     tick_work=work_stats(work),
                     window_s=seconds, at_200hz=low, goal={'p99': 1000.0}, processes=9,
                     scenario=_LOOP_SCENARIO, load_average_1min_at_start=load,
                     exit_codes_ok=ok)
