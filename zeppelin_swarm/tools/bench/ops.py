"""``zeppelin-swarm bench estop``: emergency stop, request to the last vehicle's stop.

Set-up: Scenario 1's four ``plant`` processes (on the ground) and the ``ops`` node as separate
OS processes on loopback DDS; this process calls ``/all/emergency_stop`` (the ``ops`` node calls
every ``/uavN/emergency_stop`` in parallel and answers when all have answered). Each plant
applies the stop in its service handler and publishes ``ops_state`` STOPPED stamped with the
time it did (system clock, the same host). Per request: latency = the latest of the four stamps
minus the time just before the request was written; also the round trip of the /all call.
The first request stops the vehicles; the later ones re-apply the stop along the same path.
"""
import os
import time
from pathlib import Path

import numpy as np

from ... import processes
from ...ros import convert, node_api
from ...ros.topics import SERVICES, TYPES
from . import summarize

__all__ = ['estop']

_DOMAIN = 130
_SCENARIO = Path(__file__).resolve().parents[3] / 'config' / 'scenarios' / 'paper_scenario1.yaml'


def estop(opts):
    n = 20 if opts.quick else 200
    env = processes.node_env(_DOMAIN)
    os.environ.update(env)
    ids = [1, 2, 3, 4]
    procs = [processes.start(processes.module_command(
        'zeppelin_swarm.nodes.plant', '--ros-args', '-r', f'__ns:=/uav{i}',
        '-p', f'scenario:={_SCENARIO}', '-p', 'on_ground:=true'), env) for i in ids]
    procs.append(processes.start(processes.module_command(
        'zeppelin_swarm.nodes.ops', '--ros-args', '-p', f'scenario:={_SCENARIO}'), env))
    node = node_api.create_node('bench_estop', [])
    try:
        stamps = {i: [] for i in ids}
        for i in ids:
            node.subscription(f'/uav{i}/ops_state', TYPES['ops_state'],
                              lambda m, i=i: stamps[i].append((convert.time_of(m.header.stamp),
                                                               m.state)), 'latched')
        cli = node.client('/all/emergency_stop', SERVICES['emergency_stop'])
        deadline = time.monotonic() + 120
        peers = [node.client(f'/uav{i}/emergency_stop', SERVICES['emergency_stop'])
                 for i in ids]
        while not (cli.service_is_ready() and all(p.service_is_ready() for p in peers)
                   and all(stamps.values())):
            if time.monotonic() > deadline or any(p.poll() is not None for p in procs):
                raise RuntimeError('bench estop: the plants and the ops node did not come up')
            node_api.spin_once(node, 0.05)
        latency, rtt, first = [], [], None
        for k in range(n):
            t0 = time.time()
            reply = cli.call(cli.Request(), timeout_s=10)
            t1 = time.time()
            if not reply.success:
                raise RuntimeError(f'bench estop: {reply.message}')
            end = time.monotonic() + 5
            while not all(any(t >= t0 and s == 5 for t, s in stamps[i]) for i in ids):
                if time.monotonic() > end:
                    raise RuntimeError('bench estop: a STOPPED state did not arrive')
                node_api.spin_once(node, 0.01)
            last = max(min(t for t, s in stamps[i] if t >= t0 and s == 5) for i in ids)
            latency.append(1e3 * (last - t0))
            rtt.append(1e3 * (t1 - t0))
            first = latency[0] if first is None else first
            time.sleep(0.02)
    finally:
        node.destroy()
        processes.stop_all(procs, 15)
    return summarize('estop', 'ms', latency, agents=len(ids), goal_p99_ms=50.0,
                     what='/all/emergency_stop request -> the last of 4 plants applying the stop '
                          '(its stamped STOPPED state); 4 plants + ops node as OS processes',
                     first_stop_ms=first,
                     round_trip_ms=dict(median=float(np.median(rtt)),
                                        p99=float(np.percentile(rtt, 99)), max=float(max(rtt))),
                     load_average=os.getloadavg()[0])
