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
#: (label, agents, agents per process; 0: one process per node), all at 500 Hz
_LOOP_MODES = (('processes', 4, 0), ('container-1', 4, 1), ('container-4', 4, 4),
               ('container-8', 8, 8))


def _doubled(scenario, workdir):
    """An 8-follower consensus scenario: ``scenario``'s four followers twice over (ids 5-8 copy
    1-4, with the same edges among them and their own edge from the leader)."""
    import yaml
    raw = yaml.safe_load(open(scenario))
    n = len(raw['followers'])
    raw['followers'] += [dict(f, id=f['id'] + n) for f in raw['followers']]
    raw['graph']['edges'] += [[j + n if j else 0, i + n] for j, i in raw['graph']['edges']]
    path = os.path.join(workdir, 'doubled.yaml')
    with open(path, 'w') as fh:
        yaml.safe_dump(raw, fh)
    return path


def _cpu_s(pid):
    """User + system CPU time of process ``pid`` so far [s] (``/proc/PID/stat``)."""
    with open(f'/proc/{pid}/stat') as fh:
        fields = fh.read().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def _loop_run(rate_hz, seconds, scenario, workdir, per_process=0):
    """One swarm (leader + N x (follower, plant)) with the followers at ``rate_hz``: one process
    per node (``per_process`` 0) or containers of ``per_process`` agents each.

    Returns the window's samples: |period error| of every follower (us), the tick work time
    and thread CPU time of followers and plants (us), the count of follower periods longer
    than 1.5 nominal, the CPU time of the agents' processes over the window (cores: s per s;
    by node kind when one process per node), the number of processes and every exit status.
    The readiness probe leaves before the window, so that no reader outside the containers
    makes them write what stays inside.
    """
    import numpy as np

    N = load_scenario(scenario).N
    env = _join_domain(_LOOP_DOMAIN)
    plant_hz = max(400.0, rate_hz)
    tag = f'{rate_hz:g}_{per_process}'
    dumps = {(kind, i): os.path.join(workdir, f'ticks_{tag}_{kind}{i}.npy')
             for kind in ('follower', 'plant') for i in range(1, N + 1)}

    def node_args(kind, i):
        return ['-r', f'__ns:=/uav{i}', '-p',
                f'rate_hz:={float(rate_hz if kind == "follower" else plant_hz):.1f}',
                '-p', f'timing_file:={dumps[kind, i]}']

    def start(module, *args):
        return processes.start(processes.module_command(
            f'zeppelin_swarm.nodes.{module}', '--ros-args', '-p', f'scenario:={scenario}',
            *args), env)

    procs = {'leader': start('leader')}
    if per_process == 0:
        for i in range(1, N + 1):
            for kind in ('plant', 'follower'):
                procs[f'{kind}{i}'] = start(kind, *node_args(kind, i))
    else:
        for first in range(1, N + 1, per_process):
            args = []
            for i in range(first, min(N, first + per_process - 1) + 1):
                for kind in ('plant', 'follower'):
                    args += ['--node', kind, '--ros-args', *node_args(kind, i)]
            procs[f'container{first}'] = start('container', *args)
    node = node_api.create_node('control_loop_probe', ['--ros-args'])
    seen = set()
    for i in range(1, N + 1):
        node.subscription(f'/uav{i}/command', TYPES['command'],
                          lambda m, i=i: seen.add(i))
    agents = [label for label in procs if label != 'leader']
    try:
        try:
            deadline = time.monotonic() + 120.0
            while len(seen) < N:                       # ready: every follower has commanded
                if time.monotonic() > deadline or any(p.poll() is not None
                                                      for p in procs.values()):
                    raise RuntimeError('control-loop: the swarm did not come up within 120 s')
                node_api.spin_once(node, 0.05)
        finally:
            node.destroy()
        time.sleep(1.0)                            # one settling second, then the window
        t0 = time.monotonic()
        cpu0 = {label: _cpu_s(procs[label].pid) for label in agents}
        time.sleep(seconds)
        end = time.monotonic()
        cpu = {label: (_cpu_s(procs[label].pid) - cpu0[label]) / (end - t0) for label in agents}
    finally:
        codes = dict(zip(procs, processes.stop_all(procs.values(), timeout=15)))
    errors, work, late = [], {'follower': [], 'plant': []}, 0
    tick_cpu, ticks = {'follower': [], 'plant': []}, {'follower': 0, 'plant': 0}
    for (kind, i), path in dumps.items():
        rec = np.load(path)
        rec = rec[(rec[:, 0] >= t0) & (rec[:, 0] <= end)]
        work[kind].append((rec[:, 1] - rec[:, 0]) * 1e6)
        tick_cpu[kind].append(rec[:, 2] * 1e6)
        ticks[kind] += len(rec)
        if kind == 'follower':
            periods = np.diff(rec[:, 0])
            errors.append(np.abs(periods - 1.0 / rate_hz) * 1e6)
            late += int(np.sum(periods > 1.5 / rate_hz))
    by_kind = ({kind: sum(c for label, c in cpu.items() if label.startswith(kind)) / N
                for kind in ('follower', 'plant')} if per_process == 0 else None)
    return dict(errors=np.concatenate(errors), late=late, codes=codes,
                work={k: np.concatenate(v) for k, v in work.items()},
                tick_cpu={k: np.concatenate(v) for k, v in tick_cpu.items()},
                cpu_per_agent=sum(cpu.values()) / N, cpu_by_kind=by_kind,
                rates={k: n / N / (end - t0) for k, n in ticks.items()},
                cpu_per_tick_us=sum(cpu.values()) * (end - t0) / max(1, ticks['follower']) * 1e6,
                processes=len(procs), agents=N)


def _mode_result(label, run, per_process):
    """One mode's figures: period error (us), ticks' work and CPU time (us), CPU per agent."""
    def stats(samples):
        w = summarize('', 'us', samples)
        return {k: w[k] for k in ('median', 'p99', 'max')}
    out = summarize(f'control-loop:{label}', 'us', run['errors'], agents=run['agents'],
                    agents_per_process=per_process or None, processes=run['processes'],
                    late_periods=run['late'],
                    tick_work={k: stats(v) for k, v in run['work'].items()},
                    tick_cpu={k: stats(v) for k, v in run['tick_cpu'].items()},
                    cpu_per_agent_cores=round(run['cpu_per_agent'], 4),
                    rate_hz_achieved={k: round(v, 1) for k, v in run['rates'].items()},
                    cpu_us_per_agent_tick=round(run['cpu_per_tick_us'], 1),
                    exit_codes_ok=all(c == 0 for c in run['codes'].values()))
    if run['cpu_by_kind'] is not None:
        out['cpu_per_node_cores'] = {k: round(v, 4) for k, v in run['cpu_by_kind'].items()}
    return out


def control_loop(opts):
    """Period error of the follower loop (|actual - nominal period|, us) on hetero4.yaml, one
    process per node (leader, 4 followers, 4 plants: 9 processes) at 200 Hz and at 500 Hz, and
    at 500 Hz with the agents' nodes in containers: 1 and 4 agents per process (4 agents) and
    8 agents in one process (hetero4's followers twice over), all in one run.

    Each follower and plant records the monotonic start and end and the thread CPU time of every
    tick (``timing_file``) and saves them at exit (``tick_work`` is the time a tick takes,
    waiting for the CPU included; ``tick_cpu`` its own CPU); the window starts one second after
    every follower has commanded. ``cpu_per_agent_cores`` is the CPU time of the agents'
    processes (followers and plants, or containers) over the window per agent, in cores; with one
    process per node also by node (``cpu_per_node_cores``); ``cpu_us_per_agent_tick`` the same
    time per follower tick done (its plant's ticks and every wake-up included): a loop starved
    of CPU skips periods, and then uses less CPU per second without being cheaper.
    ``rate_hz_achieved``: ticks per second per node. Plants run at max(400 Hz, follower
    rate), the leader at 200 Hz in its own process. The headline figures are the 500 Hz run
    with one process per node (goal p99 <= 1 ms); ``at_200hz`` the 200 Hz one; ``modes`` every
    500 Hz run and ``ratios`` the containers' against one process per node (same run).
    """
    import tempfile

    seconds = 3.0 if opts.quick else 20.0
    scenario = str(SCENARIOS / _LOOP_SCENARIO)
    load = os.getloadavg()[0]
    modes = {}
    with tempfile.TemporaryDirectory() as work:
        low = _loop_run(200.0, seconds, scenario, work)
        eight = _doubled(scenario, work)
        for label, agents, per_process in _LOOP_MODES:
            run = _loop_run(500.0, seconds, eight if agents == 8 else scenario, work,
                            per_process)
            modes[label] = _mode_result(label, run, per_process)
    base = modes['processes']
    ratios = {label: dict(cpu_per_agent_tick=round(m['cpu_us_per_agent_tick']
                                                   / base['cpu_us_per_agent_tick'], 3),
                          period_error_p99=round(m['p99'] / base['p99'], 3))
              for label, m in modes.items() if label != 'processes'}
    at_200 = _mode_result('processes@200Hz', low, 0)
    ok = all(m['exit_codes_ok'] for m in modes.values()) and at_200['exit_codes_ok']
    headline = {k: base[k] for k in ('n', 'median', 'p95', 'p99', 'max')}
    return dict(name='control-loop', unit='us', **headline, rate_hz=500.0,
                late_periods=base['late_periods'], tick_work=base['tick_work']['follower'],
                window_s=seconds, at_200hz=at_200, modes=list(modes.values()), ratios=ratios,
                goal={'p99': 1000.0}, processes=base['processes'], scenario=_LOOP_SCENARIO,
                load_average_1min_at_start=load,
                load_average_1min_at_end=round(os.getloadavg()[0], 2), exit_codes_ok=ok)
