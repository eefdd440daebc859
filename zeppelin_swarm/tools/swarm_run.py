"""Fly a mission as a swarm of OS processes over DDS, record it, and score the recording.

Per agent i of a ``kind: mission`` scenario three processes in namespace ``/uav<i>``: ``plant``
(model (19) at the control rate), ``follower`` (mission mode: law (6) on (20) against the
reference) and ``planner`` (the Section 4.4 cycle); plus one ``zeppelin-swarm record`` process
writing every topic to MCAP. All on loopback DDS (``ros.discovery.localhost_env``) in one
``ROS_DOMAIN_ID``, or spread over test hosts (``hosts``: network namespaces made by
``scripts/hosts.sh``; discovery then by multicast on their segment). Nothing central: the
orchestrator only starts the processes, watches the agents' states to know when the swarm
reached the last target, and stops everything with SIGINT.

The metrics are those of the in-process mission simulator (:func:`.mission.mission_metrics`,
the same code), computed from the recording by :func:`.replay.read_recording` (the same reader
as ``zeppelin-swarm plot``), plus the flight's own counts from the planners' timing files
(:func:`planner_counts`: cycle deadline misses, peers left out of rounds), exit
statuses and CPU share per process.

The command ``zeppelin-swarm swarm`` is :mod:`.swarm_cli`.
"""
import json
import os
import signal
import threading
import time
from collections import Counter
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from ..planning.protocol import Mode
from ..processes import module_command, node_env, start, stop_all
from ..ros import node_api
from ..agent.tracking import tracking_tolerance
from ..ros.convert import agent_position_from_msg, path_points, reference_from_msg
from ..ros.topics import TYPES
from ..scenario.mission import load_mission
from ..sim.outcome import SwarmProgress
from ..agent.targets import targets_reached

__all__ = ['PEER_TOPICS', 'SwarmFlight', 'planner_counts', 'read_timing', 'standin_port']

#: Resolved names of the peer protocol topics (what ``drop_rate`` drops).
PEER_TOPICS = ('/uav*/hyperplanes', '/uav*/leader_proposal', '/uav*/formation_vote', '/uav*/plan')
_NODES = ('plant', 'follower', 'planner')
#: What ``container`` composes per agent; the planner always runs as a process of its own.
_COMPOSED = ('plant', 'follower')
_COUNTS = ('cycles', 'deadline_misses', 'left_out', 'late', 'merged_late', 'skipped', 'stopped')


def _ros_params(params):
    """``['-p', 'name:=value', ...]`` of ``name:=value`` strings."""
    return [a for p in params for a in ('-p', p)]


def standin_port(domain_id, agent_id):
    """UDP port of agent ``agent_id``'s MAVLink stand-in in a flight on ROS domain
    ``domain_id`` (40000 + 20 domain + id: flights on other domains never share one)."""
    return 40000 + 20 * int(domain_id) + int(agent_id)


def read_timing(logs, ids):
    """``{agent: {'cycles': [...], 'summary': {...}}}`` from the planners' timing files
    ``logs/planner_uav<i>.jsonl`` of a flight (those that exist)."""
    out = {}
    for i in ids:
        path = Path(logs) / f'planner_uav{i}.jsonl'
        if path.exists():
            lines = [json.loads(x) for x in path.read_text().splitlines() if x.strip()]
            out[i] = dict(cycles=[x for x in lines if 'cycle' in x],
                          summary=next((x for x in lines if 'summary' in x), {}))
    return out


def planner_counts(timing):
    """Totals over the planners of :meth:`SwarmFlight.timing`: agent-``cycles``,
    ``deadline_misses``, ``left_out``
    (peers left out of a round), ``late`` payloads (``merged_late`` of them still merged in a
    later round of their phase), ``skipped`` cycles, ``stopped`` ones (agreed on a stop for a
    lost peer), and ``disagreements``: cycles that two
    planners both decided with different agreed leaders (proposer, cost). None when no
    planner wrote its timing file."""
    totals = [t['summary'].get('summary', {}) for t in timing.values()]
    out = {k: int(sum(s.get(k, 0) for s in totals)) if totals else None for k in _COUNTS}
    agreed = {}
    for t in timing.values():
        for c in t['cycles']:
            if 'agreed' in c:
                agreed.setdefault(c['cycle'], set()).add(tuple(c['agreed']))
    out['disagreements'] = sum(len(v) > 1 for v in agreed.values()) if totals else None
    return out


def _cpu_seconds(pid):
    """utime + stime of a process (s) from /proc, or None."""
    try:
        fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')
    except (OSError, IndexError, ValueError):
        return None


class SwarmFlight:
    """The processes of one flight (a context manager: leaving it stops what still runs).

    Parameters
    ----------
    scenario : str or Path
        ``kind: mission`` file.
    out_dir : str or Path
        Gets ``flight.mcap`` and ``logs/`` (one log per process, planner timing files).
    domain_id : int
        ``ROS_DOMAIN_ID`` of the flight (unique per concurrent flight).
    drop_rate : float
        Fraction of peer protocol messages (:data:`PEER_TOPICS`) each planner drops on receipt.
    planner_args, follower_args, plant_args : list of str
        Extra ``name:=value`` parameters.
    log : callable
        Where progress lines go (default: print to stdout).
    backend : str or dict
        ``dds`` or ``rclpy``: the middleware of the node processes
        (:func:`~zeppelin_swarm.processes.node_env`), or ``{agent id: backend}`` for a mixed
        swarm. The recorder and the watcher of this process are DDS either way; with rclpy
        anywhere a ``CYCLONEDDS_URI`` in the environment configures every process's discovery.
    scripts : str or Path or None
        None: every node is started here as ``python -m zeppelin_swarm.nodes.<node>`` with the
        given ``epoch``. A source tree: each agent is started by its ``scripts/run_agent.sh ID
        SCENARIO`` (with ``ros2`` on PATH: ``ros2 run``), as a user starts it by hand, and the
        planners agree on the start themselves (``/mission_start``).
    hosts : dict or None
        ``{agent id: network namespace}``: that agent's processes run on that test host
        (``ip netns exec NETNS``, a host of ``scripts/hosts.sh``); the recorder, the watcher
        and the agents not listed run where this object runs. With hosts every process
        discovers the others by multicast on the segment (``ROS_AUTOMATIC_DISCOVERY_RANGE=
        SUBNET``) instead of on loopback.
    container : bool
        Each agent's plant and follower in one process, the ``container`` node (composition;
        label ``agent_uav<i>``), its planner a process of its own (``planner_uav<i>``): composed
        with them, the planner's cycle held their control loop for up to 90 ms. With
        ``scripts``: ``run_agent.sh --container``.
    standins : iterable of int
        Agents whose vehicle is the MAVLink stand-in (``plant`` in MAVLink mode, label
        ``plant_uav<i>``) flown by a ``bridge`` (``bridge_uav<i>``) over MAVLink 2 on UDP
        loopback of the agent's host (port :func:`standin_port`), as a PX4-class vehicle is
        flown (docs/vehicles.md); the bridge publishes the agent's ``state``. :meth:`pause`
        of the plant is the vehicle link lost.
    """

    def __init__(self, scenario, out_dir, domain_id, drop_rate=0.0, drop_seed=0,
                 planner_args=(), follower_args=(), plant_args=(), log=None, backend='dds',
                 scripts=None, hosts=None, container=False, standins=()):
        self.path = str(scenario)
        self.sc = load_mission(self.path)
        self.out = Path(out_dir)
        self.logs = self.out / 'logs'
        self.logs.mkdir(parents=True, exist_ok=True)
        self.mcap = self.out / 'flight.mcap'
        self.domain_id, self.drop_rate, self.drop_seed = int(domain_id), drop_rate, drop_seed
        self.extra = dict(planner=list(planner_args), follower=list(follower_args),
                          plant=list(plant_args))
        self.log = log or (lambda text: print(text, flush=True))
        self.backends = (dict(backend) if isinstance(backend, dict)
                         else {i: backend for i in self.sc.ids})
        self.scripts = None if scripts is None else Path(scripts)
        self.container = bool(container)
        self.hosts = {int(i): str(ns) for i, ns in (hosts or {}).items()}
        unknown = sorted(set(self.hosts) - set(self.sc.ids))
        if unknown:
            raise ValueError(f'hosts: agents {unknown} are not in {self.path} '
                             f'(agents: {list(self.sc.ids)})')
        self.standins = sorted({int(i) for i in standins})
        unknown = sorted(set(self.standins) - set(self.sc.ids))
        if unknown:
            raise ValueError(f'standins: agents {unknown} are not in {self.path} '
                             f'(agents: {list(self.sc.ids)})')
        if self.standins and (self.container or self.scripts is not None):
            raise ValueError('standins: not with container or scripts (run_agent.sh --link '
                             'starts a bridge itself)')
        self.procs = {}
        self.paused = {}                 # label -> wall time of its SIGSTOP (a fault)
        self.killed = {}                 # label -> wall time of its last kill (a fault)
        self._faulting = threading.Lock()    # kill / restart (a test's thread) against stop
        self._stopped = False
        self.faults = []                 # for fault_summary: {'fault', 'at', 'until'} (wall s)
        self.epoch = None
        self.cpu, self.cpu_window, self.cpu_flying = {}, {}, {}
        self.wall_start = None

    # -- processes ---------------------------------------------------------------------------
    def _env(self, drop=False, agent=None):
        rclpy_somewhere = 'rclpy' in self.backends.values()
        env = node_env(self.domain_id, backend='rclpy' if rclpy_somewhere else 'dds')
        env['ZEPPELIN_BACKEND'] = self.backends[agent] if agent is not None else 'dds'
        for key in ('ZEPPELIN_DROP_RATE', 'ZEPPELIN_DROP_TOPICS', 'ZEPPELIN_DROP_SEED'):
            env.pop(key, None)
        if self.hosts:                       # across hosts: multicast on their segment
            env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'SUBNET'
        if drop and self.drop_rate > 0:
            env.update(ZEPPELIN_DROP_RATE=str(self.drop_rate), ZEPPELIN_DROP_SEED=str(self.drop_seed),
                       ZEPPELIN_DROP_TOPICS=','.join(PEER_TOPICS))
        return env

    def _spawn(self, label, cmd, env, agent=None, mode='wb'):
        if agent in self.hosts:
            cmd = ['ip', 'netns', 'exec', self.hosts[agent], *cmd]
        fh = open(self.logs / f'{label}.log', mode)
        proc = start(cmd, env, fh)
        self.procs[label] = SimpleNamespace(popen=proc, fh=fh, t0=time.monotonic(),
                                            spawn=(cmd, env))
        return proc

    def kill(self, label):
        """SIGKILL process ``label`` (a fault: no shutdown, no exit report) and reap it;
        :meth:`restart` starts it again. Returns the wall time [s] of the kill."""
        with self._faulting:
            if self._stopped:
                raise RuntimeError(f'kill {label}: the flight is stopped')
            p = self.procs[label]
            p.killed = True                   # check_running: not an early exit
            p.popen.kill()
            p.popen.wait()
            p.fh.close()
        self.killed[label] = time.time()
        self.faults.append(dict(fault=f'kill -9 {label}', at=self.killed[label], until=None))
        return self.killed[label]

    def restart(self, label):
        """Start killed process ``label`` again with the same command line and environment
        (its log goes on in the same file). Returns the wall time [s] of the start."""
        with self._faulting:          # never after stop(): it would outlive the flight
            if self._stopped:
                raise RuntimeError(f'restart {label}: the flight is stopped')
            p = self.procs[label]
            if p.popen.poll() is None:
                raise RuntimeError(f'{label} is still running: kill it first')
            cmd, env = p.spawn
            fh = open(self.logs / f'{label}.log', 'ab')
            fh.write(f'--- restarted at {time.time():.3f} ---\n'.encode())
            fh.flush()
            self.procs[label] = SimpleNamespace(popen=start(cmd, env, fh), fh=fh,
                                                t0=time.monotonic(), spawn=p.spawn)
        return self._fault_ended(f'kill -9 {label}')

    def _fault_ended(self, name):
        """Close the open fault record ``name`` now; returns the wall time [s]."""
        now = time.time()
        for f in self.faults:
            if f['fault'] == name and f['until'] is None:
                f['until'] = now
        return now

    def pause(self, label):
        """SIGSTOP process ``label`` (a fault: a stand-in paused is its vehicle link lost, a
        planner paused is a starved or hung computer); :meth:`resume` continues it. Returns the
        wall time [s] of the pause."""
        with self._faulting:
            if self._stopped:
                raise RuntimeError(f'pause {label}: the flight is stopped')
            self.procs[label].popen.send_signal(signal.SIGSTOP)
            self.paused[label] = time.time()
        self.faults.append(dict(fault=f'SIGSTOP {label}', at=self.paused[label], until=None))
        return self.paused[label]

    def resume(self, label):
        """SIGCONT process ``label`` paused by :meth:`pause`; returns the wall time [s]."""
        with self._faulting:
            if self.paused.pop(label, None) is None:
                raise RuntimeError(f'resume {label}: it is not paused')
            self.procs[label].popen.send_signal(signal.SIGCONT)
        return self._fault_ended(f'SIGSTOP {label}')

    def output(self, label):
        return (self.logs / f'{label}.log').read_text(errors='replace')

    def start(self):
        """Start the recorder (awaited until it records; the scenario goes into the recording
        for ``zeppelin-swarm plot``), then every agent's three nodes."""
        sc = self.sc
        self._spawn('recorder', module_command('zeppelin_swarm.cli', 'record', '-o', self.mcap,
                                               '--scenario', self.path), self._env())
        self._wait(lambda: 'recording to' in self.output('recorder'), 60, 'the recorder')
        self.epoch = time.time()
        if self.scripts is not None:
            return self._start_scripts()
        rate = f'rate_hz:={float(sc.control_rate)}'
        for i in sc.ids:
            args = {}
            for node in _NODES:
                params = [f'scenario:={self.path}', f'agent_id:={i}']
                if node == 'planner':
                    params += [f'epoch:={self.epoch!r}',
                               f'timing_file:={self.logs / f"planner_uav{i}.jsonl"}']
                else:
                    params.append(rate)
                params += self.extra[node]
                args[node] = _ros_params(params)
            ns = ['--ros-args', '-r', f'__ns:=/uav{i}']
            if self.container:        # the namespace common, the parameters each node's own
                each = [a for node in _COMPOSED for a in ('--node', node, '--ros-args',
                                                          *args[node])]
                self._spawn(f'agent_uav{i}', module_command('zeppelin_swarm.nodes.container',
                                                            *ns, *each), self._env(agent=i),
                            agent=i)
            if i in self.standins:
                port = standin_port(self.domain_id, i)
                args['plant'] += ['-p', f'mavlink:=udpout:127.0.0.1:{port}']
                args['bridge'] = _ros_params([f'scenario:={self.path}', f'agent_id:={i}',
                                              f'link:=udpin:127.0.0.1:{port}',
                                              'arm_on_start:=true', 'offboard_on_start:=true'])
            for node in (n for n in _NODES if not (self.container and n in _COMPOSED)):
                self._spawn(f'{node}_uav{i}', module_command(f'zeppelin_swarm.nodes.{node}',
                                                             *ns, *args[node]),
                            self._env(drop=node == 'planner', agent=i), agent=i)
            if i in self.standins:
                self._spawn(f'bridge_uav{i}', module_command('zeppelin_swarm.nodes.bridge', *ns,
                                                             *args['bridge']),
                            self._env(agent=i), agent=i)
        return self

    def _start_scripts(self):
        """Each agent by ``scripts/run_agent.sh ID SCENARIO``: one script per agent, which
        starts and stops its nodes (the labels are ``agent_uav<i>``)."""
        extra = [f'{node}:{arg}' for node, args in self.extra.items() for arg in args]
        for i in self.sc.ids:
            self._spawn(f'agent_uav{i}', [
                str(self.scripts / 'scripts' / 'run_agent.sh'), str(i), self.path,
                *(['--container'] if self.container else []),
                f'planner:timing_file:={self.logs / f"planner_uav{i}.jsonl"}', *extra],
                self._env(drop=True, agent=i), agent=i)
        return self

    def check_running(self):
        for label, p in list(self.procs.items()):
            if getattr(p, 'killed', False):
                continue                          # killed by a fault, not restarted yet
            if p.popen.poll() is not None:
                raise RuntimeError(f'{label} exited early with status {p.popen.returncode}; '
                                   f'its log:\n{self.output(label)[-3000:]}')

    def _wait(self, cond, timeout, what):
        end = time.monotonic() + timeout
        while not cond():
            self.check_running()
            if time.monotonic() > end:
                raise RuntimeError(f'timed out after {timeout} s waiting for {what}')
            time.sleep(0.05)

    # -- flying ------------------------------------------------------------------------------
    def fly(self, time_limit=None, ready_timeout=180.0, progress_every=2.0):
        """Watch the flight until ``settle_s`` after the swarm reached the last target (the
        agents' centroid from their ``state``, the rule the recording is scored by:
        :class:`~zeppelin_swarm.sim.outcome.SwarmProgress`; the virtual leader's arrival only
        hands out the next target, and agents that held lag behind it) or ``time_limit``
        seconds (default: the scenario's ``sim.duration``) after the first cycle.

        Returns the watcher's view: ``{'reached': [t...], 'leader_reached': [t...],
        'first_cycle_time': ...}`` (times s after the epoch; ``reached`` the swarm's).
        """
        sc = self.sc
        limit = sc.duration if time_limit is None else time_limit
        saved = {k: os.environ.get(k) for k in ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE',
                                                'CYCLONEDDS_URI', 'ZEPPELIN_BACKEND')}
        env = self._env()
        env['ZEPPELIN_BACKEND'] = 'dds'         # the watcher: this process's own DDS node
        for k in saved:
            if k in env:
                os.environ[k] = env[k]
            else:
                os.environ.pop(k, None)
        node = node_api.create_node('swarm_watch', ['--ros-args'])
        lead, refs, positions = [], {}, {}
        swarm = SwarmProgress(sc.targets, sc.target_radius + tracking_tolerance(sc))

        def on_state(msg, i):
            try:
                positions[i] = agent_position_from_msg(msg, sc.dimension)[1]
            except ValueError:
                return
            if len(positions) == len(sc.ids):
                swarm.update(time.time() - self.epoch,
                             np.mean(list(positions.values()), axis=0))

        def on_path(msg):
            times, pts = path_points(msg)
            if len(times):
                lead.append((times[0] - self.epoch, pts[0, :sc.dimension]))

        def on_ref(msg, i):
            try:
                refs[i] = reference_from_msg(msg, sc.dimension)[1]
            except ValueError:
                pass
        head = sc.ids[0]
        node.subscription(f'/uav{head}/leader_path', TYPES['leader_path'], on_path)
        for i in sc.ids:
            node.subscription(f'/uav{i}/reference', TYPES['reference'],
                              lambda m, i=i: on_ref(m, i))
            node.subscription(f'/uav{i}/state', TYPES['state'], lambda m, i=i: on_state(m, i),
                              'sensor')            # as published (best effort)
        try:
            end = time.monotonic() + ready_timeout
            while len(refs) < len(sc.ids):
                node_api.spin_once(node, 0.05)
                self.check_running()
                if time.monotonic() > end:
                    raise RuntimeError(f'no reference from {sorted(set(sc.ids) - set(refs))} '
                                       f'within {ready_timeout:g} s of the start')
            t_first = lead[0][0] if lead else time.time() - self.epoch
            self.wall_start = time.monotonic()
            self.cpu_flying = {k: _cpu_seconds(p.popen.pid) for k, p in self.procs.items()}
            where = (f', agents {sorted(self.hosts)} on hosts '
                     f'{sorted(set(self.hosts.values()))}' if self.hosts else '')
            procs = len(sc.ids) * (2 if self.container else 3)
            self.log(f'[swarm] {len(sc.ids)} agents flying ({procs} node processes, '
                     f'ROS_DOMAIN_ID={self.domain_id}{where}); first cycle at t = {t_first:.2f} s')
            last_print, done_at = 0.0, None
            while True:
                node_api.spin_once(node, 0.05)
                self.check_running()
                t = time.time() - self.epoch
                reached = swarm.reached
                if done_at is None and swarm.done:
                    done_at = t + sc.settle
                if time.monotonic() - last_print >= progress_every:
                    last_print = time.monotonic()
                    modes = Counter(Mode(r.mode).name.lower() for r in refs.values())
                    p = lead[-1][1] if lead else None
                    led = targets_reached([x[0] for x in lead], [x[1] for x in lead],
                                          sc.targets, sc.target_radius)
                    self.log(f'[swarm] t = {t - t_first:5.1f} s  targets {len(reached)}/'
                             f'{len(sc.targets)} (leader {len(led)})  formation {refs[head].formation or "-"}  '
                             f'modes {dict(modes)}  leader '
                             f'{np.round(p, 2).tolist() if p is not None else "-"}')
                if (done_at is not None and t >= done_at) or t - t_first >= limit:
                    break
        finally:
            node.destroy()
            for k, v in saved.items():
                if v is None:
                    os.environ.pop(k, None)
                else:
                    os.environ[k] = v
        self.wall_s = time.monotonic() - self.wall_start
        return dict(reached=list(swarm.reached), first_cycle_time=t_first,
                    leader_reached=targets_reached([x[0] for x in lead], [x[1] for x in lead],
                                                   sc.targets, sc.target_radius))

    def stop(self, timeout=20.0):
        """SIGINT every node (then the recorder, so it drains last); SIGKILL after ``timeout``.
        Returns ``{label: exit status}`` (see :func:`zeppelin_swarm.processes.stop_all`)."""
        with self._faulting:
            self._stopped = True
            for label in list(self.paused):       # a stopped process cannot take SIGINT
                self.procs[label].popen.send_signal(signal.SIGCONT)
                self.paused.pop(label)
        now = time.monotonic()
        for label, p in self.procs.items():
            cpu = _cpu_seconds(p.popen.pid)
            if cpu is not None and label not in self.cpu:
                self.cpu[label] = (cpu, now - p.t0)
                if (self.cpu_flying.get(label) is not None and self.wall_start is not None
                        and label not in self.killed):      # a restarted one: a new process
                    self.cpu_window[label] = (cpu - self.cpu_flying[label],
                                              now - self.wall_start)
        codes = {}
        for group in ([k for k in self.procs if k != 'recorder'], ['recorder']):
            group = [k for k in group if k in self.procs]
            codes.update(zip(group, stop_all([self.procs[k].popen for k in group], timeout)))
            for label in group:
                self.procs[label].fh.close()
        self.procs.clear()
        return codes

    def cpu_share(self, whole_life=False):
        """CPU seconds / wall seconds of each process while the swarm flew (from the first
        reference of every agent to :meth:`stop`), or over its whole life (start-up: imports,
        navigation functions) with ``whole_life``."""
        cpu = self.cpu if whole_life or not self.cpu_window else self.cpu_window
        return {k: c / w for k, (c, w) in cpu.items() if w > 0}

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        if self.procs:
            self.stop()

    def timing(self):
        """Per-agent planner timing records (the planners' ``timing_file`` s)."""
        return read_timing(self.logs, self.sc.ids)
