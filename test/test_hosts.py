"""DDS-backend nodes on separate test hosts (network namespaces on one bridge): discovery by
multicast on the segment (ROS 2's default range, SUBNET) and by unicast static peers only
(OFF + ROS_STATIC_PEERS, the setting for a network without multicast), and a cut link that
stops the samples until it is healed; the test's own probe listening from a host; and the
missions flown with their agents on three hosts. ``scripts/hosts.sh`` makes the hosts (issue 15,
items 1 and 2; test_nodes_swarm flies the consensus study across them).
"""
import json
import os
import re
import sys
import textwrap
import time

import pytest

from hosts import Hosts, hosts_missing, iptables_missing
from procs import (ROOT, Probe, fault_flight, lossless_flight, report_figures,
                   start_swarm_across)
from zeppelin_swarm import processes
from zeppelin_swarm.sim.mission import formation_sequence

MISSING = hosts_missing()
pytestmark = [pytest.mark.multiprocess,
              pytest.mark.skipif(MISSING is not None, reason=MISSING or '')]
DOMAIN = 41
SC1 = ROOT / 'config/scenarios/paper_scenario1.yaml'

#: A node that publishes std_msgs/Bool on /tick at 50 Hz until stopped.
TALKER = textwrap.dedent('''\
    from zeppelin_swarm.ros import node_api
    node = node_api.create_node('talker', ['--ros-args'])
    pub = node.publisher('/tick', 'std_msgs/msg/Bool')
    cls = node.message_class('std_msgs/msg/Bool')
    node.timer(0.02, lambda: pub.publish(cls(data=True)))
    node_api.spin(node)
    node.destroy()
''')

#: A node that counts /tick samples and prints the count and its clock every 0.1 s.
LISTENER = textwrap.dedent('''\
    import time
    from zeppelin_swarm.ros import node_api
    node = node_api.create_node('listener', ['--ros-args'])
    seen = [0]
    node.subscription('/tick', 'std_msgs/msg/Bool', lambda m: seen.__setitem__(0, seen[0] + 1))
    node.timer(0.1, lambda: print(f'{time.monotonic():.3f} {seen[0]}', flush=True))
    node_api.spin(node)
    node.destroy()
''')


@pytest.fixture
def hosts():
    h = Hosts('zt15')
    h.up(3)
    yield h
    h.down()


class Listener:
    def __init__(self, hosts, i, env, log):
        self.path = log
        self.proc = processes.start(hosts.command(i, [sys.executable, '-c', LISTENER]), env,
                                    open(log, 'wb'), cwd=ROOT)

    def counts(self):
        """[(monotonic time, samples seen)] printed so far."""
        rows = []
        for line in self.path.read_text().splitlines():
            parts = line.split()
            if len(parts) == 2 and parts[1].isdigit():
                rows.append((float(parts[0]), int(parts[1])))
        return rows

    def count(self):
        rows = self.counts()
        return rows[-1][1] if rows else 0

    def wait_for(self, n, timeout, what):
        end = time.monotonic() + timeout
        while self.count() < n:
            assert self.proc.poll() is None, self.path.read_text()[-2000:]
            assert time.monotonic() < end, f'{what}: {self.count()} samples after {timeout} s'
            time.sleep(0.1)


def _env(rng, peers=None):
    env = processes.node_env(DOMAIN)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = rng
    if peers:
        env['ROS_STATIC_PEERS'] = ';'.join(peers)
    return env


def _fly(hosts, tmp_path, env):
    talker = processes.start(hosts.command(1, [sys.executable, '-c', TALKER]), env,
                             open(tmp_path / 'talker.log', 'wb'), cwd=ROOT)
    listeners = [Listener(hosts, i, env, tmp_path / f'listener{i}.log') for i in (2, 3)]
    return talker, listeners


def _stop(procs):
    codes = processes.stop_all(procs, timeout=20)
    assert codes == [0] * len(procs), codes


@pytest.mark.parametrize('rng,peers', [('SUBNET', False), ('OFF', True)],
                         ids=['multicast', 'static-peers'])
def test_samples_cross_hosts(hosts, tmp_path, rng, peers):
    env = _env(rng, [hosts.address(i) for i in (1, 2, 3)] if peers else None)
    talker, listeners = _fly(hosts, tmp_path, env)
    try:
        for li in listeners:
            li.wait_for(25, 60, f'{rng}: host {li.path.stem} hears host 1')
    finally:
        _stop([talker] + [li.proc for li in listeners])


def test_a_cut_link_stops_the_samples_until_healed(hosts, tmp_path):
    env = _env('SUBNET')
    talker, (near, far) = _fly(hosts, tmp_path, env)
    try:
        far.wait_for(25, 60, 'host 3 hears host 1 before the cut')
        hosts.cut(3)
        time.sleep(0.5)                  # samples in flight when the link went down
        at_cut, t_cut = far.count(), time.monotonic()
        near_at_cut = near.count()
        time.sleep(2.0)
        assert far.count() == at_cut, 'samples reached the cut-off host'
        # the other host still hears: waited for (samples per second drift with the host's load)
        near.wait_for(near_at_cut + 50, 30, 'the host that was not cut hearing host 1')
        hosts.heal(3)
        far.wait_for(at_cut + 25, 30, 'host 3 hears host 1 again after the heal')
        print(f'FIGURES cut for {time.monotonic() - t_cut:.1f} s; samples resumed')
    finally:
        _stop([talker, near.proc, far.proc])


def test_a_probe_made_on_a_host_hears_the_others_from_there(hosts, tmp_path):
    """``Hosts.entered(1)``: the thread is on host 1 inside the block (its network namespace is
    host 1's) and back on its own after it, and the DDS probe made inside hears a talker on
    host 2 across the bridge (multicast discovery) while the test goes on in its own namespace."""
    def netns(path):
        return os.stat(path).st_ino
    own = netns('/proc/thread-self/ns/net')
    with hosts.entered(1):
        assert netns('/proc/thread-self/ns/net') == netns('/var/run/netns/zt15-1')
        probe = Probe(DOMAIN, subnet=True)
    assert netns('/proc/thread-self/ns/net') == own
    talker = processes.start(hosts.command(2, [sys.executable, '-c', TALKER]), _env('SUBNET'),
                             open(tmp_path / 'talker.log', 'wb'), cwd=ROOT)
    try:
        probe.record('/tick', 'std_msgs/msg/Bool')
        probe.spin_until(lambda: len(probe.samples['/tick']) >= 25, 60,
                         'the probe on host 1 hearing 25 ticks from host 2')
    finally:
        probe.close()
        _stop([talker])


def test_a_mission_across_three_hosts(tmp_path_factory):
    """Scenario 2 (square -> line -> square through the corridor) with agents 1-2 and the
    recorder on host 1, agent 3 on host 2, agent 4 on host 3 (issue 15, item 2): ``zeppelin-swarm
    swarm --host`` run on host 1, so every peer message, vote, reference and state between the
    hosts crosses the bridge (the session's one lossless mission flight,
    :func:`procs.lossless_flight`; test_swarm asserts on it the rest of what a flight of 12
    processes must show, the in-process flight's outcome among it). Asserted from the
    recording, as on one host: every target reached by the agents, 2 r and obstacle clearance
    kept, the square -> line -> square switches, every process exited 0. (Scenario 1 until
    session 23; the fault flights below fly Scenario 1.)"""
    flight = lossless_flight(tmp_path_factory)
    assert flight['hosts'] == {3: 'zs1f-2', 4: 'zs1f-3'}, flight['hosts']
    text = flight['log']
    assert flight['rc'] == 0, text[-4000:]
    m = flight['metrics']
    assert m['reached_all_targets'], m['targets_reached_at_s']
    assert m['min_inter_agent_distance'] >= m['separation_required'], m
    assert m['min_obstacle_clearance'] >= m['agent_radius'], m
    assert formation_sequence(m['formation_timeline'], individual=None)[:3] == [
        'square', 'line', 'square'], m['formation_timeline']
    assert set(flight['codes'].values()) == {0}, flight['codes']
    assert 'agents [3, 4] on hosts' in text, text[-2000:]
    report_figures(
        'mission across three hosts', mission_time_s=m['mission_time_s'],
        min_distance_m=m['min_inter_agent_distance'],
        min_clearance_m=m['min_obstacle_clearance'],
        deadline_misses=flight['counts']['deadline_misses'])


@fault_flight
@pytest.mark.skipif(iptables_missing() is not None, reason=iptables_missing() or '')
def test_a_host_cut_off_for_3_s_mid_flight_with_10_percent_loss(hosts, tmp_path):
    """Issue 15, item 3, the partition and 10 % loss in one flight (one flight's worth of the
    suite's time; two flights until session 23): Scenario 1 across the three hosts (as above)
    with 10 % of every packet each host receives dropped by iptables (``hosts.sh loss``: the
    peers' messages, references and states alike, not the planner's test hook) for the whole
    flight, every process with the Cyclone timing for lossy links, ``peer_dead_s`` 6 (a 3 s
    silence must not count as a death), and host 3 (agent 4) cut off for 3 s once the swarm
    has reached its first target and flies on. Asserted from the recording: the swarm was
    moving at the cut, nobody comes closer than 2 r or r to an obstacle, the swarm resumes
    after the heal and reaches every target, the loss left payloads out of rounds, and every
    process exits 0. The agents' peak speeds in the cut and their speeds at the heal, and what
    the loss cost, are reported (FIGURES). The partition and the loss flights were xfails
    until session 22 (0.162 m once at 58 missed deadlines; 1 of 4 targets once, two leaders in
    the cut; a starved host: 0.036 m at 10 %)."""
    import numpy as np
    import yaml
    from zeppelin_swarm.tools.replay import read_recording
    doc = yaml.safe_load(SC1.read_text())
    doc['planner']['peer_dead_s'] = 6.0
    scenario = tmp_path / 'scenario1_dead6.yaml'
    scenario.write_text(yaml.safe_dump(doc))
    for i in (1, 2, 3):
        hosts.loss(i, 0.1)
    out, log, proc = start_swarm_across(hosts, scenario, DOMAIN + 2, tmp_path, links=True)
    try:
        end = time.monotonic() + 300
        while 'targets 1/' not in log.read_text(errors='replace'):      # on to target 2
            assert proc.poll() is None and time.monotonic() < end, \
                log.read_text(errors='replace')[-3000:]
            time.sleep(0.1)
        hosts.cut(3)
        cut_wall = time.time()
        time.sleep(3.0)
        hosts.heal(3)
        heal_wall = time.time()
    finally:
        hosts.heal(3)
    rc = processes.wait_or_kill(proc, timeout=400)
    text = log.read_text(errors='replace')
    assert rc == 0, text[-4000:]
    m = json.loads((out / 'm.json').read_text())
    assert m['min_inter_agent_distance'] >= m['separation_required'], m
    assert m['min_obstacle_clearance'] >= m['agent_radius'], m
    assert set(m['exit_codes'].values()) == {0}, m['exit_codes']
    rec = read_recording(out / 'flight.mcap')
    t, V = np.array(rec.log['t']), np.array(rec.log['v'])
    speed = np.linalg.norm(V, axis=2)                         # (samples, agents)
    # mission time 0 is the wall time rec.origin (the DDS backend stamps with the wall clock)
    cut, heal = cut_wall - rec.origin, heal_wall - rec.origin
    assert speed[t >= cut][0].max() > 0.1, f'the swarm was not moving at the cut ({cut:.2f} s)'
    # both sides find the other lost after peer_timeout (1 s) and a cycle or two, then brake at
    # the leader's limits: jerk-limited (0.22 m/s^3), a brake begun while accelerating speeds
    # up for a while, and from 0.6 m/s it takes ~3 s, longer than the cut; so the speeds are
    # reported, the brake's own bounds are the planner tests'
    during = (t >= cut) & (t <= heal)
    assert during.any(), (cut, heal, t[0], t[-1])
    assert m['reached_all_targets'], m['targets_reached_at_s']
    assert m['mission_time_s'] > heal, 'the mission was over before the cut ended'
    assert m['left_out'] > 0, 'no payload was left out of a round: the loss did not happen'
    report_figures(
        'host cut off for 3 s, 10% loss', cut_at_s=round(cut, 2),
        peak_speeds_in_cut=[round(float(x), 3) for x in speed[during].max(axis=0)],
        speeds_at_heal=[round(float(x), 3) for x in speed[during][-1]],
        mission_time_s=m['mission_time_s'], leader_spread_m=round(rec.leader_spread(), 4),
        min_distance_m=m['min_inter_agent_distance'],
        min_clearance_m=m['min_obstacle_clearance'],
        **{k: m[k] for k in ('cycles', 'left_out', 'late', 'stopped', 'disagreements',
                             'deadline_misses')})


@fault_flight
@pytest.mark.skipif(iptables_missing() is not None, reason=iptables_missing() or '')
def test_a_mission_across_three_hosts_with_30_percent_loss(hosts, tmp_path):
    """Issue 15, item 3, packet loss: Scenario 1 across the three hosts (as above) with 30 %
    of every packet each host receives dropped by iptables, for the whole flight (10 %: the
    partition's flight above). Asserted from the recording: every target reached by the
    agents, nobody closer than 2 r to another or r to an obstacle, the loss left payloads out
    of rounds, every process exited 0. What loss costs (the start held for planners
    discovered late, the rounds' left-out and late payloads, cycles stopped, how far apart the
    agents' leaders came) is reported (FIGURES). An xfail until session 22 (no target once,
    0.089 m once)."""
    from zeppelin_swarm.tools.replay import read_recording
    loss = 0.3
    for i in (1, 2, 3):
        hosts.loss(i, loss)
    # every process with the Cyclone timing for lossy links (docs/middleware.md)
    out, log, proc = start_swarm_across(hosts, SC1, DOMAIN + 3 + int(loss * 10), tmp_path,
                                        links=True)
    rc = processes.wait_or_kill(proc, timeout=400)
    text = log.read_text(errors='replace')
    assert (out / 'm.json').exists(), text[-4000:]
    m = json.loads((out / 'm.json').read_text())
    firsts = [int(c) for f in sorted((out / 'logs').glob('planner_uav*.log'))
              for c in re.findall(r'first cycle (\d+) at t', f.read_text(errors='replace'))]
    report_figures(
        f'mission across three hosts, {loss:.0%} loss', mission_time_s=m['mission_time_s'],
        targets_reached_at_s=m['targets_reached_at_s'], first_cycles=firsts,
        min_distance_m=m['min_inter_agent_distance'],
        min_clearance_m=m['min_obstacle_clearance'],
        leader_spread_m=round(read_recording(out / 'flight.mcap').leader_spread(), 4),
        **{k: m[k] for k in ('cycles', 'left_out', 'late', 'stopped', 'disagreements',
                             'deadline_misses')})
    assert m['min_inter_agent_distance'] >= m['separation_required'], m
    assert m['min_obstacle_clearance'] >= m['agent_radius'], m
    assert m['reached_all_targets'], m['targets_reached_at_s']
    assert m['left_out'] > 0, 'no payload was left out of a round: the loss did not happen'
    assert set(m['exit_codes'].values()) == {0}, m['exit_codes']
    assert rc == 0, text[-4000:]


def test_swarm_host_option_refuses_what_it_cannot_do(hosts, tmp_path, capsys):
    """``--host`` with no such namespace, a bad form or an agent not in the file: exit 2, one
    line naming the option."""
    from zeppelin_swarm import cli
    for arg in ('3=zt15-none', '3', 'x=zt15-1', '9=zt15-1'):
        with pytest.raises(SystemExit) as stop:
            cli.main(['swarm', str(SC1), '--out', str(tmp_path), '--host', arg])
        err = capsys.readouterr().err.strip().splitlines()
        assert stop.value.code == 2, (arg, err)
        assert '--host' in err[-1] and not any('Traceback' in x for x in err), (arg, err)
