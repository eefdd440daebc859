"""``zeppelin-swarm bench bridge``: setpoint rate and command-to-setpoint latency of the bridge.

Set-up: a MAVLink stand-in vehicle in this process (UDP loopback), the ``bridge`` node as a
separate OS process (armed and in OFFBOARD by itself), and a publisher of ``command`` in this
process. The jerk command (2 r, beyond the rate limit r) flips sign every 50 ms; the latency of
one flip is the time from its first publish to the arrival, at the vehicle, of the first
SET_POSITION_TARGET_LOCAL_NED whose acceleration moves the new way (one monotonic clock: DDS
hop, the bridge's timer phase, the actuator step, MAVLink encode and the UDP hop). The setpoint
rate is counted at the vehicle.

Beside these timing figures (which drift with the host's load) the result carries two that do
not: whether the setpoints arrived in the order of their ``time_boot_ms`` (the time their
references hold at), and the largest jerk between two consecutive ones,
max |a_{k+1} - a_k| / (t_{k+1} - t_k + 1 ms) [m/s^3] (1 ms: the resolution of
``time_boot_ms``), which the actuator model (2) keeps at or below r = ``rate_limit``
whatever the timing.
"""
import os
import time

import numpy as np

from ... import processes
from ...ros import node_api
from ...ros.topics import TYPES
from ...vehicles.standin_vehicle import StandinVehicle

from . import summarize

__all__ = ['bridge']

_PORT, _DOMAIN, _RATE_HZ, _FLIP_S, _R = 47950, 69, 100.0, 0.05, 1.0


def bridge(opts):
    flips = 40 if opts.quick else 400
    env = processes.node_env(_DOMAIN)
    os.environ.update(env)
    vehicle = StandinVehicle(f'udpout:127.0.0.1:{_PORT}', [0.0, 0.0, 1.0]).start()
    vehicle.setpoint_log = []
    proc = processes.start(processes.module_command(
        'zeppelin_swarm.nodes.bridge', '--ros-args', '-r', '__ns:=/bench',
        '-p', f'link:=udpin:127.0.0.1:{_PORT}', '-p', 'axes:=1', '-p', 'arm_on_start:=true',
        '-p', 'offboard_on_start:=true', '-p', 'prestream_s:=0.2',
        '-p', f'setpoint_rate_hz:={_RATE_HZ}', '-p', f'rate_limit:={_R}'), env)
    node = node_api.create_node('bench_bridge', [])
    try:
        Cmd = node.message_class(TYPES['command'])
        Header = node.message_class('std_msgs/msg/Header')
        pub = node.publisher('/bench/command', TYPES['command'], 'sensor')

        def publish_for(seconds, u):
            end = time.monotonic() + seconds
            first = None
            while time.monotonic() < end:
                t = time.monotonic()
                pub.publish(Cmd(header=Header(stamp=node.stamp(), frame_id=''), agent_id=1,
                                input=[u], mode=0))
                first = t if first is None else first
                node_api.spin_once(node, 0.002)
            return first

        deadline = time.monotonic() + 30.0
        while not (vehicle.armed and vehicle.in_offboard and pub.subscription_count() > 0):
            if time.monotonic() > deadline or proc.poll() is not None:
                raise RuntimeError('bench bridge: the bridge did not engage the stand-in vehicle')
            node_api.spin_once(node, 0.05)
        publish_for(0.5, 0.0)
        n_log = len(vehicle.setpoint_log)
        flips_at, sign = [], 1.0
        t0 = time.monotonic()
        for _ in range(flips):
            flips_at.append((publish_for(_FLIP_S, 2.0 * _R * sign), sign))   # beyond r
            sign = -sign
        t1 = time.monotonic()
        publish_for(0.2, 0.0)
        log = vehicle.setpoint_log[n_log:]
    finally:
        node.destroy()
        processes.stop(proc)
        vehicle.close()
    t = np.array([e[0] for e in log])
    a = np.array([e[3][0] for e in log])
    da = np.diff(a)
    latencies = []
    for t_flip, sgn in flips_at:
        hit = np.nonzero((t[1:] >= t_flip) & (np.sign(da) == sgn))[0]
        if hit.size:
            latencies.append(1e3 * (t[1:][hit[0]] - t_flip))
    boot = np.array([e[5] for e in log], dtype=float) * 1e-3     # time_boot_ms [s]
    jerk = np.abs(da) / (np.diff(boot) + 1e-3)
    window = (t >= t0) & (t <= t1)
    intervals = np.diff(t[window]) * 1e3
    return summarize('bridge', 'ms', latencies,
                     what='command publish -> first setpoint reflecting it, at the vehicle',
                     setpoint_rate_target_hz=_RATE_HZ,
                     setpoint_rate_hz=float(window.sum() / (t1 - t0)),
                     setpoint_interval_ms=dict(median=float(np.median(intervals)),
                                               p99=float(np.percentile(intervals, 99)),
                                               max=float(intervals.max())),
                     flips=flips, flips_seen=len(latencies), setpoints=len(log),
                     setpoints_in_order=bool(np.all(np.diff(boot) >= 0)),
                     jerk_max_mps3=float(jerk.max()), jerk_limit_mps3=_R)
