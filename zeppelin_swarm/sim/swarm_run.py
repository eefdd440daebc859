"""Fly a mission as a swarm of OS processes over DDS, record it, and score the recording.

Per agent i of a ``kind: mission`` scenario three processes in namespace ``/uav<i>``: ``plant``
(model (19) at the control rate), ``follower`` (mission mode: law (6) on (20) against the
reference) and ``planner`` (the Section 4.4 cycle); plus one ``zeppelin-swarm record`` process
writing every topic to MCAP. All on loopback DDS (``ros.discovery.localhost_env``) in one
``ROS_DOMAIN_ID``. Nothing central: the orchestrator only starts the processes, watches the
published leader path to know when the mission is over, and stops everything with SIGINT.

The metrics are those of the in-process mission simulator (:meth:`MissionSim.metrics`, the same
code), computed from the recording by :func:`read_flight`, plus the flight's own counts (cycle
deadline misses, peers left out of rounds, exit statuses, CPU share per process).

``zeppelin-swarm swarm FILE [--out DIR] [--domain N] [--drop-rate R] [--json] [--plot PNG]``.
"""
import argparse
import json
import math
import os
import signal
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from ..core.steppers import sigma_p, sigma_r
from ..errors import ParameterError
from ..planning.cycle import Mode
from ..planning.intersection import Polytope
from .mission import MissionSim, load_mission

__all__ = ['PEER_TOPICS', 'SwarmFlight', 'targets_reached', 'read_flight', 'RecordedMission',
           'swarm_main']

#: Resolved names of the peer protocol topics (what ``drop_rate`` drops).
PEER_TOPICS = ('/uav*/hyperplanes', '/uav*/leader_proposal', '/uav*/formation_vote', '/uav*/plan')
_NODES = ('plant', 'follower', 'planner')


def targets_reached(times, positions, targets, radius):
    """Times at which the leader reaches each target in order (the simulator's rule: the next
    target counts once the leader is within ``radius`` of it at a cycle start)."""
    reached, k = [], 0
    for t, p in zip(times, positions):
        if k < len(targets) and np.linalg.norm(np.asarray(p)[:targets.shape[1]] - targets[k]) \
                <= radius:
            reached.append(float(t))
            k += 1
    return reached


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
    """

    def __init__(self, scenario, out_dir, domain_id, drop_rate=0.0, drop_seed=0,
                 planner_args=(), follower_args=(), plant_args=(), log=None):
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
        self.procs = {}
        self.epoch = None
        self.cpu = {}

    # -- processes ---------------------------------------------------------------------------
    def _env(self, drop=False):
        from ..ros.discovery import localhost_env
        env = localhost_env(self.domain_id)
        env['ZEPPELIN_BACKEND'] = 'dds'
        for key in ('ZEPPELIN_DROP_RATE', 'ZEPPELIN_DROP_TOPICS', 'ZEPPELIN_DROP_SEED'):
            env.pop(key, None)
        if drop and self.drop_rate > 0:
            env.update(ZEPPELIN_DROP_RATE=str(self.drop_rate), ZEPPELIN_DROP_SEED=str(self.drop_seed),
                       ZEPPELIN_DROP_TOPICS=','.join(PEER_TOPICS))
        return env

    def _spawn(self, label, cmd, env):
        fh = open(self.logs / f'{label}.log', 'wb')
        proc = subprocess.Popen(cmd, env=env, stdin=subprocess.DEVNULL, stdout=fh,
                                stderr=subprocess.STDOUT, start_new_session=True)
        self.procs[label] = SimpleNamespace(popen=proc, fh=fh, t0=time.monotonic())
        return proc

    def output(self, label):
        return (self.logs / f'{label}.log').read_text(errors='replace')

    def start(self):
        """Start the recorder (awaited until it records), then every agent's three nodes."""
        sc, py = self.sc, sys.executable
        self._spawn('recorder', [py, '-m', 'zeppelin_swarm.cli', 'record', '-o', str(self.mcap)],
                    self._env())
        self._wait(lambda: 'recording to' in self.output('recorder'), 60, 'the recorder')
        self.epoch = time.time()
        rate = f'rate_hz:={float(sc.control_rate)}'
        for i in sc.ids:
            for node in _NODES:
                params = [f'scenario:={self.path}', f'agent_id:={i}']
                if node == 'planner':
                    params += [f'epoch:={self.epoch!r}',
                               f'timing_file:={self.logs / f"planner_uav{i}.jsonl"}']
                else:
                    params.append(rate)
                params += self.extra[node]
                args = [a for p in params for a in ('-p', p)]
                self._spawn(f'{node}_uav{i}', [py, '-m', f'zeppelin_swarm.nodes.{node}',
                                               '--ros-args', '-r', f'__ns:=/uav{i}', *args],
                            self._env(drop=node == 'planner'))
        return self

    def check_running(self):
        for label, p in self.procs.items():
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
        """Watch the flight until the last target is reached (+ ``settle_s``) or ``time_limit``
        seconds (default: the scenario's ``sim.duration``) after the first cycle.

        Returns the watcher's view: ``{'reached': [t...], 'first_cycle_time': ..., ...}``.
        """
        from ..ros import node_api
        from ..ros.convert import path_points, reference_from_msg
        sc = self.sc
        limit = sc.duration if time_limit is None else time_limit
        saved = {k: os.environ.get(k) for k in ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE',
                                                'CYCLONEDDS_URI', 'ZEPPELIN_BACKEND')}
        os.environ.update({k: v for k, v in self._env().items() if k in saved})
        os.environ.pop('CYCLONEDDS_URI', None)
        node = node_api.create_node('swarm_watch', ['--ros-args'])
        lead, refs = [], {}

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
        node.subscription(f'/uav{head}/leader_path', 'nav_msgs/msg/Path', on_path)
        for i in sc.ids:
            node.subscription(f'/uav{i}/reference', 'zeppelin_swarm_msgs/msg/Reference',
                              lambda m, i=i: on_ref(m, i))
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
            self.log(f'[swarm] {len(sc.ids)} agents flying ({3 * len(sc.ids)} node processes, '
                     f'ROS_DOMAIN_ID={self.domain_id}); first cycle at t = {t_first:.2f} s')
            last_print, done_at = 0.0, None
            while True:
                node_api.spin_once(node, 0.05)
                self.check_running()
                t = time.time() - self.epoch
                reached = targets_reached([x[0] for x in lead], [x[1] for x in lead],
                                          sc.targets, sc.target_radius)
                if done_at is None and len(reached) == len(sc.targets):
                    done_at = t + sc.settle
                if time.monotonic() - last_print >= progress_every:
                    last_print = time.monotonic()
                    modes = Counter(Mode(r.mode).name.lower() for r in refs.values())
                    p = lead[-1][1] if lead else None
                    self.log(f'[swarm] t = {t - t_first:5.1f} s  targets {len(reached)}/'
                             f'{len(sc.targets)}  formation {refs[head].formation or "-"}  '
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
        return dict(reached=reached, first_cycle_time=t_first)

    def stop(self, timeout=20.0):
        """SIGINT every node (then the recorder, so it drains last); SIGKILL after ``timeout``.
        Returns ``{label: exit status}`` (``'killed'`` when it had to be)."""
        for label, p in self.procs.items():
            cpu = _cpu_seconds(p.popen.pid)
            if cpu is not None and label not in self.cpu:
                self.cpu[label] = (cpu, time.monotonic() - p.t0)
        codes = {}
        for group in ([k for k in self.procs if k != 'recorder'], ['recorder']):
            for label in group:
                if self.procs[label].popen.poll() is None:
                    self.procs[label].popen.send_signal(signal.SIGINT)
            for label in group:
                p = self.procs[label]
                try:
                    codes[label] = p.popen.wait(timeout=timeout)
                except subprocess.TimeoutExpired:
                    p.popen.kill()
                    p.popen.wait()
                    codes[label] = 'killed'
                p.fh.close()
        self.procs.clear()
        return codes

    def cpu_share(self):
        """CPU seconds / wall seconds of each process over its life up to :meth:`stop`."""
        return {k: c / w for k, (c, w) in self.cpu.items() if w > 0}

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        if self.procs:
            self.stop()

    def timing(self):
        """Per-agent planner timing records (the planners' ``timing_file`` s)."""
        out = {}
        for i in self.sc.ids:
            path = self.logs / f'planner_uav{i}.jsonl'
            if path.exists():
                lines = [json.loads(x) for x in path.read_text().splitlines() if x.strip()]
                out[i] = dict(cycles=[x for x in lines if 'cycle' in x],
                              summary=next((x for x in lines if 'summary' in x), {}))
        return out


# -- the recording -----------------------------------------------------------------------------
def _region_from_vertices(v):
    """Halfspaces of a CCW convex polygon (k, 2)."""
    edges = np.roll(v, -1, axis=0) - v
    n = np.column_stack([edges[:, 1], -edges[:, 0]])
    keep = np.linalg.norm(n, axis=1) > 1e-12
    n = n[keep] / np.linalg.norm(n[keep], axis=1)[:, None]
    return Polytope(n, np.einsum('ij,ij->i', n, v[keep]))


class RecordedMission:
    """A flight read back from its MCAP in the mission simulator's log layout, so that
    :meth:`MissionSim.metrics` and the mission plot apply unchanged."""

    metrics = MissionSim.metrics

    def __init__(self, sc, log, reached, net, sim_s, wall_s, extra):
        self.sc, self.log, self.reached, self.net = sc, log, reached, net
        self.target_index = len(reached)
        self.sim_s, self.wall_s, self.extra = sim_s, wall_s, extra


def read_flight(mcap_path, sc, wall_s=None, timing=None):
    """Read a swarm recording (``flight.mcap``) of scenario ``sc`` into a :class:`RecordedMission`.

    The time origin is the first cycle of the head agent (the first pose of its first
    ``leader_path``); states are resampled on the control-rate grid for the metrics.
    """
    from mcap.reader import make_reader
    from ..ros.convert import path_points, time_of
    from ..ros.idl import struct_class
    D, N, ids = sc.dimension, len(sc.ids), sc.ids
    head = ids[0]
    states = {i: [] for i in ids}
    cmds = {i: [] for i in ids}
    refs, lead, regions, slots = [], [], [], {}
    protocol = 0
    with open(mcap_path, 'rb') as fh:
        for schema, channel, message in make_reader(fh).iter_messages():
            topic = channel.topic
            parts = topic.strip('/').split('/')
            if len(parts) != 2 or not parts[0].startswith('uav'):
                continue
            i, name = int(parts[0][3:]), parts[1]
            if name in ('hyperplanes', 'leader_proposal', 'formation_vote', 'plan'):
                protocol += 1
                continue
            if name not in ('state', 'command', 'reference', 'leader_path', 'markers'):
                continue
            msg = struct_class(schema.name).deserialize(message.data)
            if name == 'state':
                states[i].append((time_of(msg.header.stamp), *msg.state, *msg.actuator))
            elif name == 'command':
                cmds[i].append((time_of(msg.header.stamp), *msg.input))
            elif name == 'reference':
                refs.append((i, int(msg.cycle), int(msg.mode), msg.formation,
                             time_of(msg.header.stamp)))
            elif name == 'leader_path' and i == head:
                times, pts = path_points(msg)
                if len(times):
                    lead.append((times, pts[:, :D]))
            elif name == 'markers' and i == head:
                for m in msg.markers:
                    pts = np.array([[p.x, p.y, p.z][:D] for p in m.points])
                    if m.ns == 'common_region' and len(pts) > 3:
                        regions.append((time_of(m.header.stamp), _region_from_vertices(pts[:-1])))
                    elif m.ns == 'slots':
                        slots[time_of(m.header.stamp)] = pts
    if not lead:
        raise ParameterError(f'{mcap_path}: no /uav{head}/leader_path in the recording: '
                             'not a swarm flight, or it never started a cycle')
    origin = lead[0][0][0]
    period = 1.0 / sc.planner_rate
    first_cycle = min(c for _, c, *_ in refs)
    t_end = min(max(s[-1][0] for s in states.values() if s), lead[-1][0][0] + period)
    grid = np.arange(0.0, t_end - origin, 1.0 / sc.control_rate)
    P, V, A, J = (np.zeros((len(grid), N, D)) for _ in range(4))
    for k, i in enumerate(ids):
        s = np.array(sorted(states[i]))
        ts = s[:, 0] - origin
        for dst, cols in ((P, slice(1, 1 + D)), (V, slice(1 + D, 1 + 2 * D)),
                          (A, slice(1 + 2 * D, 1 + 3 * D))):
            dst[:, k] = np.column_stack([np.interp(grid, ts, s[:, c]) for c in
                                         range(cols.start, cols.stop)])
        A[:, k] = sigma_p(A[:, k], sc.a_max)
        if cmds[i]:
            c = np.array(sorted(cmds[i]))
            idx = np.clip(np.searchsorted(c[:, 0] - origin, grid, side='right') - 1, 0, None)
            J[:, k] = sigma_r(c[idx, 1:], sc.j_max) * (grid >= c[0, 0] - origin)[:, None]
    # leader: the newest published leader path at each grid time
    starts = np.array([x[0][0] for x in lead]) - origin
    L = np.zeros((len(grid), D))
    which = np.clip(np.searchsorted(starts, grid, side='right') - 1, 0, None)
    for n, (times, pts) in enumerate(lead):
        sel = which == n
        if sel.any():
            L[sel] = np.column_stack([np.interp(grid[sel], times - origin, pts[:, d])
                                      for d in range(D)])
    reached = [t - origin for t in targets_reached(
        [x[0][0] for x in lead], [x[1][0] for x in lead], sc.targets, sc.target_radius)]
    # timeline and cycle times from the references, grouped by cycle
    by_cycle = {}
    for i, c, mode, formation, stamp in refs:
        by_cycle.setdefault(c, {})[i] = (mode, formation, stamp)
    timeline, cycle_ms = [], []
    head_first = min(c for i, c, *_ in refs if i == head)
    for c in sorted(by_cycle):
        t0 = (c - head_first) * period
        modes = [m for m, _, _ in by_cycle[c].values()]
        mode = max(set(modes), key=lambda m: (modes.count(m), -int(m)))
        form = by_cycle[c].get(head, next(iter(by_cycle[c].values())))[1]
        entry = [round(t0, 3), form, Mode(mode).name.lower()]
        if not timeline or timeline[-1][1:] != entry[1:]:
            timeline.append(entry)
        cycle_ms += [1e3 * (stamp - origin - t0) for _, _, stamp in by_cycle[c].values()]
    log = dict(t=list(grid), p=list(P), v=list(V), a=list(A), j=list(J), leader=list(L),
               timeline=timeline, cycle_ms=cycle_ms, regions=[])
    slot_times = np.array(sorted(slots))
    for t, poly in regions:
        k = min(int(round((t - origin) * sc.control_rate)), len(grid) - 1)
        near = slot_times[np.argmin(np.abs(slot_times - t))] if len(slot_times) else None
        sl = slots[near] if near is not None else P[max(k, 0)]
        log['regions'].append((t - origin, poly, P[max(k, 0)], sl))
    timing = timing or {}
    left_out = sum(v['summary'].get('summary', {}).get('left_out', 0) for v in timing.values())
    extra = dict(
        first_cycle=first_cycle,
        deadline_misses=sum(v['summary'].get('summary', {}).get('deadline_misses', 0)
                            for v in timing.values()) if timing else None,
        left_out=left_out if timing else None)
    return RecordedMission(sc, log, reached, SimpleNamespace(sent=protocol, lost=left_out),
                           float(grid[-1]) if len(grid) else 0.0,
                           float(wall_s) if wall_s is not None else float('nan'), extra)


# -- command -----------------------------------------------------------------------------------
def swarm_main(argv):
    """Fly a kind: mission scenario as separate processes over DDS; record, score and plot it."""
    ap = argparse.ArgumentParser(prog='zeppelin-swarm swarm', description=swarm_main.__doc__)
    ap.add_argument('file', help='mission scenario YAML')
    ap.add_argument('--out', default='results', help='output folder (default: results)')
    ap.add_argument('--domain', type=int, default=int(os.environ.get('ROS_DOMAIN_ID', '0') or 0),
                    help='ROS_DOMAIN_ID (default: $ROS_DOMAIN_ID or 0)')
    ap.add_argument('--drop-rate', type=float, default=0.0,
                    help='fraction of peer protocol messages each planner drops (test hook)')
    ap.add_argument('--time-limit', type=float, help='seconds of flight at most '
                    '(default: the scenario\'s sim.duration)')
    ap.add_argument('--json', metavar='FILE.json', help='write the metrics there (always '
                    'printed as one JSON line too)')
    ap.add_argument('--plot', metavar='FILE.png', help='draw the flight from the recording')
    opts = ap.parse_args(argv)
    if not 0.0 <= opts.drop_rate <= 1.0:
        ap.error(f'--drop-rate: expected a number in [0, 1], got {opts.drop_rate}')
    flight = SwarmFlight(opts.file, opts.out, opts.domain, drop_rate=opts.drop_rate)
    interrupted = False
    try:
        with flight:
            flight.start()
            try:
                flight.fly(opts.time_limit)
            except KeyboardInterrupt:
                interrupted = True
            codes = flight.stop()
    except RuntimeError as exc:
        print(f'zeppelin-swarm swarm: error: {exc}', file=sys.stderr)
        return 1
    rec = read_flight(flight.mcap, flight.sc, flight.wall_s if hasattr(flight, 'wall_s')
                      else None, flight.timing())
    metrics = rec.metrics()
    metrics.update(rec.extra, exit_codes=codes,
                   cpu_share={k: round(v, 3) for k, v in flight.cpu_share().items()},
                   recording=str(flight.mcap))
    print(json.dumps(metrics))
    if opts.json:
        Path(opts.json).write_text(json.dumps(metrics, indent=1) + '\n')
    if opts.plot:
        from .mission_cli import plot_mission
        plot_mission(rec, opts.plot)
    bad = {k: v for k, v in codes.items() if v != 0}
    print(f'[swarm] targets {len(rec.reached)}/{len(flight.sc.targets)} '
          f'(mission time {metrics["mission_time_s"]}), formations '
          f'{" -> ".join(e[1] or "none" for e in metrics["formation_timeline"])}, '
          f'min distance {metrics["min_inter_agent_distance"]:.3f} m (need '
          f'{metrics["separation_required"]:.2f}), min clearance '
          f'{metrics["min_obstacle_clearance"]:.3f} m, deadline misses '
          f'{metrics["deadline_misses"]}, exit codes ' + ('all 0' if not bad else str(bad)),
          file=sys.stderr)
    return 0 if not bad and not interrupted else 1
