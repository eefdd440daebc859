"""Swarm operations on real OS processes (docs/operations.md): Scenario 1's four agents
(plant on the ground, follower, planner waiting for its start) plus the ``ops`` node, driven by
``zeppelin-swarm ops`` and by a raw service client (bare cyclonedds, the wire form of
ROS2_WIRE.md written out in the test): take off, start, pause, resume, abort and land, with the
vehicles' heights, ops states and separations asserted from the recorded topics; bad requests
refused with a reason; every process exits 0. Domains 126..129.
"""
import itertools
import subprocess
import sys
import time

import numpy as np
import pytest

pytest.importorskip('cyclonedds')

from procs import ROOT, Probe, Swarm, wait_until  # noqa: E402

from zeppelin_swarm.agent.ops import OpsState  # noqa: E402
from zeppelin_swarm.processes import node_env  # noqa: E402
from zeppelin_swarm.ros import convert  # noqa: E402
from zeppelin_swarm.scenario.mission import load_mission  # noqa: E402

pytestmark = [pytest.mark.multiprocess, pytest.mark.slow]

SCENARIO = str(ROOT / 'config' / 'scenarios' / 'paper_scenario1.yaml')
OPS = 'zeppelin_swarm_msgs/msg/OpsState'
STATE = 'zeppelin_swarm_msgs/msg/AgentState'


def cli(domain, *args):
    """``zeppelin-swarm ops ...`` as its own process; (exit status, stdout + stderr)."""
    out = subprocess.run([sys.executable, '-m', 'zeppelin_swarm.cli', 'ops', *args],
                         env=node_env(domain), cwd=ROOT, capture_output=True, text=True,
                         timeout=60)
    return out.returncode, out.stdout + out.stderr


class RawClient:
    """A service client on the bare binding: its own participant-wide entities, USER_DATA
    clientid, header {client_guid = writer instance handle, seq} and reply matching."""

    _seq = itertools.count(1)

    def __init__(self, participant, name, srv_type):
        from cyclonedds.core import Policy, Qos
        from cyclonedds.pub import DataWriter
        from cyclonedds.sub import DataReader
        from cyclonedds.topic import Topic
        from cyclonedds.util import duration
        from zeppelin_swarm.ros.idl import service_wire_class
        from zeppelin_swarm.ros.typehash import type_hash
        pkg, _, srv = srv_type.split('/')
        self.Req = service_wire_class(f'{pkg}/srv/{srv}_Request')
        self.Resp = service_wire_class(f'{pkg}/srv/{srv}_Response')

        def qos(half, writer):
            ud = f'clientid=raw.{name};typehash={type_hash(f"{pkg}/srv/{srv}_{half}")};'
            pol = [Policy.Reliability.Reliable(duration(infinite=True)),
                   Policy.Durability.Volatile, Policy.History.KeepLast(10),
                   Policy.DataRepresentation(use_cdrv0_representation=True),
                   Policy.Userdata(ud.encode())]
            return Qos(*pol, *([Policy.WriterDataLifecycle(autodispose=False)] if writer else []))

        self.writer = DataWriter(participant, Topic(participant, f'rq{name}Request', self.Req),
                                 qos=qos('Request', True))
        self.reader = DataReader(participant, Topic(participant, f'rr{name}Reply', self.Resp),
                                 qos=qos('Response', False))
        self.guid = self.writer.instance_handle & (2**64 - 1)

    def call(self, timeout=15.0, **fields):
        deadline = time.monotonic() + timeout
        while not (self.writer.get_matched_subscriptions()
                   and self.reader.get_matched_publications()):
            assert time.monotonic() < deadline, 'raw client: service not matched'
            time.sleep(0.01)
        seq = next(self._seq)
        self.writer.write(self.Req(client_guid=self.guid, seq=seq, **fields))
        while time.monotonic() < deadline:
            for reply in self.reader.take(10):
                if reply.client_guid == self.guid and reply.seq == seq:
                    return reply
            time.sleep(0.005)
        raise AssertionError('raw client: no reply')


def ops_states(probe, i):
    return [(convert.time_of(m.header.stamp), m) for _, m in probe.samples[f'/uav{i}/ops_state']]


def positions(probe, i, t_from=-np.inf, t_to=np.inf):
    """Agent ``i``'s recorded outputs over ``[t_from, t_to]`` by stamp: (t [s], p (k, q) [m]).

    Each sample is converted once and kept on the probe: the waits call this after every
    probe spin, and converting all of a flight's samples each time cost the test process
    CPU the 13 flight processes need on this 2-core host."""
    cache = probe.__dict__.setdefault('tracks', {})
    samples = probe.samples[f'/uav{i}/state']
    n, t, p = cache.get(i, (0, np.empty(0), None))
    if len(samples) > n:
        new = samples[n:]
        t = np.concatenate([t, [convert.time_of(m.header.stamp) for _, m in new]])
        rows = np.array([list(m.output) for _, m in new], float)
        p = rows if p is None else np.concatenate([p, rows])
        order = np.argsort(t, kind='stable')
        t, p = t[order], p[order]
        cache[i] = (n + len(new), t, p)
    if p is None:
        return t, np.empty((0, 0))
    keep = (t >= t_from) & (t <= t_to)
    return t[keep], p[keep]


def last_state(probe, i):
    return OpsState(probe.samples[f'/uav{i}/ops_state'][-1][1].state)


def starved(swarm):
    """The planners' cycles this host could not keep (``missed its deadline`` log lines)."""
    return sum(proc.output().count('missed its deadline') for proc in swarm.procs.values()
               if proc.label.startswith('planner'))


def test_takeoff_mission_pause_resume_abort_land(tmp_path):
    domain = 126
    sc = load_mission(SCENARIO)
    ids, r = list(sc.ids), sc.agent_radius
    probe = Probe(domain)
    try:
        for i in ids:
            probe.record(f'/uav{i}/ops_state', OPS, 'latched')
            probe.record(f'/uav{i}/state', STATE, 'sensor')
        with Swarm(domain, tmp_path) as swarm:
            for i in ids:
                ns = ['-r', f'__ns:=/uav{i}', '-p', f'scenario:={SCENARIO}']
                rate = ['-p', f'rate_hz:={float(sc.control_rate)}']    # as zeppelin-swarm swarm
                swarm.start(f'plant{i}', 'plant', *ns, *rate, '-p', 'on_ground:=true')
                swarm.start(f'follower{i}', 'follower', *ns, *rate)
                swarm.start(f'planner{i}', 'planner', *ns, '-p', 'wait_for_start:=true')
            swarm.start('ops', 'ops', '-p', f'scenario:={SCENARIO}')
            participant = probe.node._ctx.participant
            raw = {v: RawClient(participant, f'/all/{v}', 'std_srvs/srv/Trigger')
                   for v in ('start', 'resume')}
            raw_takeoff = RawClient(participant, '/all/takeoff', 'zeppelin_swarm_msgs/srv/Takeoff')
            probe.spin_until(lambda: all(probe.samples[f'/uav{i}/ops_state'] and
                                         probe.samples[f'/uav{i}/state'] for i in ids), 90,
                             'every vehicle idle on the ground', swarm)
            assert all(last_state(probe, i) == OpsState.IDLE for i in ids)

            node = probe.node
            api = {v: node.client(f'/all/{v}', t) for v, t in (
                ('takeoff', 'zeppelin_swarm_msgs/srv/Takeoff'), ('start', 'std_srvs/srv/Trigger'),
                ('land', 'zeppelin_swarm_msgs/srv/Land'), ('pause', 'std_srvs/srv/Trigger'))}

            def refused(verb, needle, **fields):
                cli_ = api[verb]
                assert cli_.wait_for_service(30)
                reply = cli_.call(cli_.Request(**fields), timeout_s=15)
                assert not reply.success and needle in reply.message, reply.message

            # bad requests: refused with a reason, nothing crashes
            rc, out = cli(domain, 'takeoff', '--height', '-1')
            assert rc == 1 and 'height must be in (0, 10] m, got -1' in out, out
            refused('takeoff', 'unknown agent(s) [7]', height=1.0, agent_mask=0b1000001)
            refused('takeoff', 'height must be in (0, 10] m, got nan', height=float('nan'))
            refused('start', 'take off first')

            # take-off: raw client, two agents; then the CLI for the others
            height = 1.0
            reply = raw_takeoff.call(height=height, duration=0.0, agent_mask=0b0011)
            assert reply.success, reply.message
            refused('takeoff', 'the vehicle is taking off', height=1.0, agent_mask=1)
            rc, out = cli(domain, 'takeoff', '--agents', '3,4', '--height', str(height))
            assert rc == 0, out
            probe.spin_until(lambda: all(last_state(probe, i) == OpsState.FLYING for i in ids),
                             30, 'every vehicle flying', swarm)
            t_flying = time.time()
            for i in ids:
                climb = [(t, m.height) for t, m in ops_states(probe, i)
                         if m.state in (OpsState.TAKING_OFF, OpsState.FLYING)]
                h = np.array([z for _, z in climb])
                assert np.all(np.diff(h) >= -1e-9) and h.max() <= height + 1e-9
                assert abs(h[-1] - height) < 1e-6 and ops_states(probe, i)[-1][1].armed
                # held at rest horizontally until flying
                _, p = positions(probe, i, t_to=climb[-1][0] - 0.05)
                assert np.abs(p - sc.starts[ids.index(i)]).max() < 1e-9

            # start (raw client): the mission flies
            reply = raw['start'].call()
            assert reply.success and 'mission starts at epoch' in reply.message, reply.message
            refused('start', 'the mission is running')
            refused('land', 'the mission is running')

            def moved(t_from, dist):
                def check():
                    for i in ids:
                        _, p = positions(probe, i, t_from)
                        if p.shape[0] < 2 or np.linalg.norm(p[-1] - p[0]) < dist:
                            return False
                    return True
                return check

            probe.spin_until(moved(t_flying, 0.3), 60, 'the swarm flying its mission', swarm)

            # pause (CLI): the swarm comes to rest and holds
            rc, out = cli(domain, 'pause')
            assert rc == 0, out
            t_pause = time.time()

            def at_rest(since):
                def check():
                    # at rest: under 5 mm of path in the last second of each vehicle's samples
                    # (the low-gain loop settles asymptotically; at 1 cm a vehicle still
                    # creeping 1 cm/s passed this and then failed the hold below by 0.05 mm).
                    # The last second by stamp, not by the wall clock: a probe short of CPU
                    # lags, and a wall-clock second of its samples was then a fraction of one
                    # (a fresh-clone run, session 24: "at rest", then 10.3 mm in the hold)
                    for i in ids:
                        t, p = positions(probe, i, since)
                        if t.size < 2 or t[-1] - t[0] < 1.0:
                            return False
                        if np.abs(np.diff(p[t >= t[-1] - 1.0], axis=0)).sum() >= 0.005:
                            return False
                    return True
                return check

            probe.spin_until(at_rest(t_pause), 30, 'the paused swarm at rest', swarm)
            t_rest = time.time()
            probe.spin_for(1.0, swarm)
            for i in ids:                            # holds: no drift while paused
                _, p = positions(probe, i, t_rest)
                assert np.linalg.norm(p[-1] - p[0]) < 0.01
            refused('pause', 'the mission is paused')

            # resume (raw client): it flies on
            assert raw['resume'].call().success
            t_resume = time.time()
            try:
                probe.spin_until(moved(t_resume, 0.2), 40, 'the resumed swarm moving', swarm)
            except AssertionError:
                # liveness, not safety: a starved host makes the planners abandon cycles and the
                # swarm can stay stopped; that is a figure of the host (issue 12, test policy)
                if starved(swarm):
                    pytest.skip(f'host too slow for this flight: the planners missed '
                                f'{starved(swarm)} cycle deadlines and the resumed swarm did not '
                                f'move 0.2 m in 40 s (the operations before it passed)')
                raise

            # abort (CLI): stop, hold, land
            rc, out = cli(domain, 'abort')
            assert rc == 0, out
            probe.spin_until(lambda: any(last_state(probe, i) == OpsState.LANDING for i in ids),
                             40, 'the aborted swarm landing', swarm)
            refused('takeoff', 'the vehicle is landing', height=1.0)   # take-off while landing
            probe.spin_until(lambda: all(last_state(probe, i) == OpsState.LANDED for i in ids),
                             30, 'every vehicle landed', swarm)
            drift = {}
            for i in ids:
                t_land = [t for t, m in ops_states(probe, i) if m.state == OpsState.LANDING][0]
                last = ops_states(probe, i)[-1][1]
                assert last.height == 0.0 and not last.armed
                # it landed in place: no horizontal motion from the start of the descent on
                t, p = positions(probe, i, t_land)
                drift[i] = float(np.linalg.norm(p - p[0], axis=1).max())
                assert np.linalg.norm(p[-1] - p[0]) < 0.02, drift
                seq = [OpsState(m.state) for _, m in ops_states(probe, i)]
                seq = [s for k, s in enumerate(seq) if k == 0 or s != seq[k - 1]]
                assert seq == [OpsState.IDLE, OpsState.TAKING_OFF, OpsState.FLYING,
                               OpsState.LANDING, OpsState.LANDED], seq
            # separation over the whole flight, on the recorded states (common time grid)
            grid = np.arange(t_flying, time.time() - 0.5, 0.05)
            tracks = []
            for i in ids:
                t, p = positions(probe, i)
                tracks.append(np.stack([np.interp(grid, t, p[:, k]) for k in range(p.shape[1])],
                                       axis=1))
            dmin = min(np.linalg.norm(a - b, axis=1).min()
                       for a, b in itertools.combinations(tracks, 2))
            assert dmin >= 2 * r, f'agents came to {dmin:.3f} m (2 r = {2 * r} m)'
            print(f'ops flight: largest horizontal motion while landing {drift} m; closest '
                  f'agents {dmin:.3f} m; planner deadline misses {starved(swarm)}')
            codes = swarm.stop()
        assert all(c == 0 for c in codes.values()), codes
    finally:
        probe.close()
