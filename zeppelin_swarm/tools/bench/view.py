"""``zeppelin-swarm bench view``: the live view's CPU at its update rate, for N agents.

Set-up: ``zeppelin-swarm view`` as its own OS process on loopback DDS; this process plays the
swarm (:class:`FakeSwarm`: per agent ``state`` at the plant's rate, a ``reference`` and
``leader_path`` / ``markers`` at the planner's 4 Hz, a latched ``ops_state``, the agents'
``/mission_starts``) and is the page: a Foxglove WebSocket client subscribed to every channel
the view serves. Measured: the view process's CPU seconds (``/proc``) over ``--seconds`` of
steady streaming divided by that wall time (cores), and the intervals between the snapshots it
sent (``median`` of the record, ms). The goal is <= 0.1 core at 10 Hz for 4 agents.
"""
import json
import os
import socket
import time

import numpy as np

from ... import processes
from ...planning.protocol import Mode, ReferenceData, StartData
from ...ros import convert, node_api
from ...ros.topics import SERVICES, TYPES
from ..swarm_run import _cpu_seconds
from ..ws_client import FoxgloveClient
from . import SCENARIOS, summarize

__all__ = ['view', 'FakeSwarm', 'free_port']

_DOMAIN = 131
SCENARIO = SCENARIOS / 'paper_scenario2.yaml'


def free_port():
    """A TCP port free on loopback now."""
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


class FakeSwarm:
    """N agents flying straight lines in formation, as topics (a test and bench stand-in).

    Agent i is at ``starts[i] + velocity * (t - epoch)`` [m, ENU], plus ``bias[i]`` (a slot
    error the view must show); its reference is the formation's virtual leader (the starts'
    centroid moving at ``velocity``) with the slot offset ``starts[i] - centroid``. Serves
    ``/uavN/emergency_stop`` and records the calls in :attr:`stopped`.
    """

    def __init__(self, node, starts, velocity=(0.2, 0.0), bias=None, epoch=None, radius=0.1):
        self.node = node
        self.starts = np.asarray(starts, float)
        self.ids = list(range(1, len(self.starts) + 1))
        self.v = np.asarray(velocity, float)
        self.bias = np.zeros_like(self.starts) if bias is None else np.asarray(bias, float)
        self.epoch = time.time() if epoch is None else float(epoch)
        self.centroid = self.starts.mean(axis=0)
        self.silent = set()            # ids that stopped publishing (a lost agent)
        self.stopped = {}
        self.cycle = 0
        self.published = 0             # state samples sent
        mc = self.mc = node.message_class
        self.pubs = {i: {k: node.publisher(f'/uav{i}/{k}', TYPES[k], q) for k, q in (
            ('state', 'sensor'), ('reference', 'default'), ('leader_path', 'default'),
            ('markers', 'default'), ('ops_state', 'latched'))} for i in self.ids}
        # one latched writer per agent, as each planner has its own (writer depth 1)
        self._start_pubs = {i: node.publisher('/mission_starts', TYPES['mission_starts'],
                                              'gathered') for i in self.ids}
        for i in self.ids:
            node.service(f'/uav{i}/emergency_stop', SERVICES['emergency_stop'],
                         lambda req, resp, i=i: self._estop(i, resp))
            self.pubs[i]['ops_state'].publish(mc(TYPES['ops_state'])(
                header=convert.header(node, time.time()), agent_id=i, state=2, armed=True,
                height=1.0, message='flying'))
        self.announce()

    def announce(self):
        for i in self.ids:
            self._start_pubs[i].publish(convert.start_msg(
                self.mc, convert.header(self.node, time.time()),
                StartData(i, 'fake', self.epoch)))

    def _estop(self, i, resp):
        self.stopped[i] = time.time()
        self.pubs[i]['ops_state'].publish(self.mc(TYPES['ops_state'])(
            header=convert.header(self.node, time.time()), agent_id=i, state=5, armed=False,
            height=1.0, message='emergency stop'))
        resp.success, resp.message = True, f'uav{i} stopped'
        return resp

    def position(self, i, t):
        """Where agent ``i`` is at ``t`` (ROS s): the truth the view must show."""
        k = i - 1
        moving = i not in self.stopped or t < self.stopped[i]
        tt = (t if moving else self.stopped[i]) - self.epoch
        return self.starts[k] + self.bias[k] + self.v * tt

    def publish_states(self, t=None):
        t = time.time() if t is None else t
        for i in self.ids:
            if i in self.silent:
                continue
            p = self.position(i, t)
            x = np.concatenate([p, self.v if i not in self.stopped else 0 * self.v])
            self.pubs[i]['state'].publish(convert.agent_state_msg(
                self.mc(TYPES['state']), convert.header(self.node, t), i, x,
                np.zeros_like(p), p))
            self.published += 1

    def publish_plans(self, t=None):
        """One planner cycle: reference, leader path and markers of every agent."""
        t = time.time() if t is None else t
        self.cycle += 1
        lead = self.centroid + self.v * (t - self.epoch)
        w = np.vstack([lead, self.v, np.zeros(2), np.zeros(2)])
        slots = self.starts - self.centroid + lead
        hdr = convert.header(self.node, t)
        for i in self.ids:
            if i in self.silent:
                continue
            k = i - 1
            ref = ReferenceData(i, self.cycle, Mode.FORMATION, 'square',
                                self.starts[k] - self.centroid, t, w, ())
            self.pubs[i]['reference'].publish(convert.reference_msg(self.mc, hdr, ref))
            times = t + np.linspace(0, 2.0, 5)
            self.pubs[i]['leader_path'].publish(convert.path_msg(
                self.mc, hdr, times, self.centroid + self.v * (times - self.epoch)[:, None]))
            box = np.array([[-1, -1], [3, -1], [3, 1], [-1, 1], [-1, -1]], float) + lead
            self.pubs[i]['markers'].publish(convert.marker_array_msg(self.mc, [
                convert.marker_msg(self.mc, hdr, 'common_region', i, 'line_strip', box, 0.02,
                                   (0.5, 0.3, 0.8, 1)),
                convert.marker_msg(self.mc, hdr, 'slots', i, 'sphere_list', slots, 0.2,
                                   (0.2, 0.4, 1, 0.6))]))

    def run(self, seconds, state_hz=100.0, plan_hz=4.0, until=None):
        """Publish for ``seconds`` (or until ``until()``), spinning the node."""
        end = time.monotonic() + seconds
        sched = self._sched = getattr(self, '_sched', None) or [time.monotonic()] * 2
        while time.monotonic() < end and not (until and until()):
            now = time.monotonic()
            if now >= sched[0]:
                self.publish_states()
                sched[0] = max(sched[0] + 1.0 / state_hz, now - 0.1)
            if now >= sched[1]:
                self.publish_plans()
                sched[1] = max(sched[1] + 1.0 / plan_hz, now - 0.1)
            node_api.spin_once(self.node, max(0.0, min(min(sched), end) - time.monotonic()))


def view_command(scenario, port, fg_port, *extra):
    """The ``zeppelin-swarm view`` command of a test or the bench."""
    return processes.module_command('zeppelin_swarm.cli', 'view', '--scenario', str(scenario),
                                    '--port', str(port), '--foxglove-port', str(fg_port),
                                    *extra)


def view(opts):
    seconds = 10.0 if opts.quick else 30.0
    env = processes.node_env(_DOMAIN)
    os.environ.update(env)
    port, fg_port = free_port(), free_port()
    log = open(os.environ.get("ZS_VIEW_LOG", os.devnull), "wb")
    proc = processes.start(view_command(SCENARIO, port, fg_port), env, log)
    node = node_api.create_node('bench_view', [])
    starts = [[0.5, 2.0], [0.5, 3.0], [1.5, 2.0], [1.5, 3.0]]
    try:
        swarm = FakeSwarm(node, starts)
        end = time.monotonic() + 60
        client = None
        while client is None:
            try:
                client = FoxgloveClient(port=fg_port, timeout=5)
            except OSError:
                if time.monotonic() > end or proc.poll() is not None:
                    raise RuntimeError('bench view: the view did not come up')
                swarm.run(0.2)
        with client:
            client.subscribe('/view/state', '/view/scene', '/view/metrics')
            swarm.run(3.0)                     # discovery, first snapshots
            stamps = []
            cpu0, t0, sent0 = _cpu_seconds(proc.pid), time.monotonic(), swarm.published
            w0 = time.time()                   # the snapshots' 'now' is ROS (wall) time
            deadline = t0 + seconds
            while time.monotonic() < deadline:
                if proc.poll() is not None:
                    raise RuntimeError(f'bench view: the view exited ({proc.returncode})')
                swarm.run(0.05, state_hz=400.0)
                for topic, _, data in client.poll(0.0):
                    if topic == '/view/state':
                        stamps.append(json.loads(data)['now'])
            cpu1, t1, sent1 = _cpu_seconds(proc.pid), time.monotonic(), swarm.published
            w1 = time.time()
    finally:
        node.destroy()
        processes.stop_all([proc], 15)
        log.close()
    # only the snapshots made in the window: the client lags (what was sent during the
    # warm-up arrives in it), so counting all it read overstated the rate (12/s at 10 Hz)
    stamps = [t for t in stamps if w0 <= t <= w1]
    gaps = 1e3 * np.diff(stamps)
    return summarize('view', 'ms', gaps, agents=len(starts), rate_hz=10.0,
                     cores=(cpu1 - cpu0) / (t1 - t0), goal_cores=0.1,
                     updates_per_s=len(stamps) / (w1 - w0), state_hz_asked=400.0,
                     state_hz_sent=(sent1 - sent0) / (t1 - t0) / len(starts),
                     what='zeppelin-swarm view as a process, 4 agents (state at 400 Hz, '
                          'reference/paths/markers at 4 Hz), one client on every channel: '
                          'CPU cores of the view; samples are the intervals between snapshots',
                     load_average=os.getloadavg()[0])
