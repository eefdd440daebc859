"""``zeppelin-swarm bench estop``: emergency stop, request to the last vehicle's stop.

Two set-ups, one after the other, each with the ``ops`` node as its own OS process on loopback
DDS, and this process calling ``/all/emergency_stop`` (the ``ops`` node calls every
``/uavN/emergency_stop`` in parallel and answers when all have answered):

- *plants*: Scenario 1's four ``plant`` processes (on the ground). Each plant applies the stop in
  its service handler and publishes ``ops_state`` STOPPED stamped with the time it did (system
  clock, the same host). Latency = the latest of the four stamps minus the time just before the
  request was written.
- *MAVLink stand-in*: four ``bridge`` processes (D = 2, on the ground), each flying a MAVLink
  stand-in vehicle hosted in this process (its own I/O threads, UDP loopback); the four are
  taken off to 0.5 m first (``/all/takeoff``), so the first stop is a real one in the air.
  Latency = the latest of the four stand-ins' receipt of the force-disarm
  ``MAV_CMD_COMPONENT_ARM_DISARM`` (param2 21196) minus the time just before the request.

The first request stops the vehicles; the later ones re-apply the stop along the same path (a
bridge sends the force-disarm again on every request). Also the round trip of the /all call.
"""
import os
import time

import numpy as np

from ... import processes
from ...ros import convert, node_api
from ...ros.topics import SERVICES, TYPES
from . import SCENARIOS, summarize

__all__ = ['estop']

_DOMAIN = 130
_PORT = 47390                 # stand-in UDP ports 47390..47393
_SCENARIO = SCENARIOS / 'paper_scenario1.yaml'
_IDS = (1, 2, 3, 4)
_STOPPED, _FLYING = 5, 2


def _wait(node, procs, done, timeout, what):
    deadline = time.monotonic() + timeout
    while not done():
        if time.monotonic() > deadline or any(p.poll() is not None for p in procs):
            raise RuntimeError(f'bench estop: {what}')
        node_api.spin_once(node, 0.02)


def _run(node, procs, n, arrived):
    """``n`` /all/emergency_stop requests; ``arrived(t0)``: the time [s, system clock] the last
    vehicle applied the stop requested at t0, or None while one has not yet."""
    states = {i: [] for i in _IDS}
    for i in _IDS:
        node.subscription(f'/uav{i}/ops_state', TYPES['ops_state'],
                          lambda m, i=i: states[i].append((convert.time_of(m.header.stamp),
                                                           m.state)), 'latched')
    cli = node.client('/all/emergency_stop', SERVICES['emergency_stop'])
    peers = [node.client(f'/uav{i}/emergency_stop', SERVICES['emergency_stop'])
             for i in _IDS]
    _wait(node, procs, lambda: cli.service_is_ready() and all(p.service_is_ready() for p in peers)
          and all(states.values()), 120, 'the vehicles and the ops node did not come up')
    latency, rtt = [], []
    for _ in range(n):
        t0 = time.time()
        reply = cli.call(cli.Request(), timeout_s=10)
        t1 = time.time()
        if not reply.success:
            raise RuntimeError(f'bench estop: {reply.message}')
        last = [None]

        def done():
            last[0] = arrived(t0, states)
            return last[0] is not None
        _wait(node, procs, done, 5, 'a stop did not arrive at every vehicle')
        latency.append(1e3 * (last[0] - t0))
        rtt.append(1e3 * (t1 - t0))
        time.sleep(0.02)
    return latency, rtt


def _plants(n, env):
    procs = [processes.start(processes.module_command(
        'zeppelin_swarm.nodes.plant', '--ros-args', '-r', f'__ns:=/uav{i}',
        '-p', f'scenario:={_SCENARIO}', '-p', 'on_ground:=true'), env) for i in _IDS]
    procs.append(processes.start(processes.module_command(
        'zeppelin_swarm.nodes.ops', '--ros-args', '-p', f'scenario:={_SCENARIO}'), env))
    node = node_api.create_node('bench_estop', [])

    def arrived(t0, states):
        stops = [[t for t, s in states[i] if t >= t0 and s == _STOPPED] for i in _IDS]
        return max(min(s) for s in stops) if all(stops) else None
    try:
        return _run(node, procs, n, arrived)
    finally:
        node.destroy()
        processes.stop_all(procs, 15)


def _standins(n, env):
    # lazy: pymavlink, which only this half of the benchmark needs
    from ...vehicles.standin_vehicle import StandinVehicle
    vehicles = []
    for k, i in enumerate(_IDS):
        v = StandinVehicle(f'udpout:127.0.0.1:{_PORT + k}', (0.5 * i, 0.5, 0.0))
        v.forced_disarm_times = []
        vehicles.append(v)
    procs = [processes.start(processes.module_command(
        'zeppelin_swarm.nodes.bridge', '--ros-args', '-r', f'__ns:=/uav{i}',
        '-p', f'agent_id:={i}', '-p', f'scenario:={_SCENARIO}', '-p', 'on_ground:=true',
        '-p', f'link:=udpin:127.0.0.1:{_PORT + k}', '-p', 'prestream_s:=0.2',
        '-p', 'hold_position:=[0.0, 0.0, 0.0]'), env) for k, i in enumerate(_IDS)]
    procs.append(processes.start(processes.module_command(
        'zeppelin_swarm.nodes.ops', '--ros-args', '-p', f'scenario:={_SCENARIO}'), env))
    for v in vehicles:
        v.start()
    node = node_api.create_node('bench_estop_mavlink', [])
    try:
        flying = {}
        for i in _IDS:
            node.subscription(f'/uav{i}/ops_state', TYPES['ops_state'],
                              lambda m, i=i: flying.__setitem__(i, (m.state, m.height)),
                              'latched')
        takeoff = node.client('/all/takeoff', SERVICES['takeoff'])
        _wait(node, procs, lambda: takeoff.service_is_ready() and len(flying) == len(_IDS)
              and all(np.isfinite(h) for _, h in flying.values()), 120,
              'the bridges did not hear their stand-ins')
        reply = takeoff.call(takeoff.Request(height=0.5, duration=0.0, agent_mask=0),
                             timeout_s=10)
        if not reply.success:
            raise RuntimeError(f'bench estop: take-off: {reply.message}')
        _wait(node, procs, lambda: all(s == _FLYING for s, _ in flying.values()), 60,
              'the stand-ins did not take off')

        def arrived(t0, states):
            got = [[t for t in v.forced_disarm_times if t >= t0] for v in vehicles]
            return max(min(g) for g in got) if all(got) else None
        airborne = [round(v.dynamics.p[2] - v.ground, 3) for v in vehicles]
        latency, rtt = _run(node, procs, n, arrived)
        return latency, rtt, airborne
    finally:
        node.destroy()
        processes.stop_all(procs, 15)
        for v in vehicles:
            v.close()


def _stats(x):
    return dict(median=float(np.median(x)), p95=float(np.percentile(x, 95)),
                p99=float(np.percentile(x, 99)), max=float(max(x)), first=float(x[0]))


def estop(opts):
    n = 20 if opts.quick else 200
    env = processes.node_env(_DOMAIN)
    os.environ.update(env)
    latency, rtt = _plants(n, env)
    m_latency, m_rtt, airborne = _standins(n, env)
    return summarize('estop', 'ms', latency, agents=len(_IDS), goal_p99_ms=50.0,
                     what='/all/emergency_stop request -> the last of 4 plants applying the stop '
                          '(its stamped STOPPED state); 4 plants + ops node as OS processes',
                     first_stop_ms=latency[0],
                     round_trip_ms=dict(median=float(np.median(rtt)),
                                        p99=float(np.percentile(rtt, 99)), max=float(max(rtt))),
                     mavlink=dict(
                         what='/all/emergency_stop request -> the last of 4 MAVLink stand-ins '
                              'receiving the force-disarm (param2 21196); 4 bridges + ops node '
                              'as OS processes, the stand-ins in the bench process, taken off '
                              'to 0.5 m first', heights_at_first_stop_m=airborne,
                         **_stats(m_latency), round_trip_ms=_stats(m_rtt)),
                     load_average=os.getloadavg()[0])
