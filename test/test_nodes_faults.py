"""Faults injected from the test side into a leader + follower 1 + plant 1 of hetero4.yaml.

Follower 1 hears the leader and in-neighbour 3 (the graph's edge [3, 1]); the test plays
neighbour 3 itself on /uav3/leader_estimate.

- Stale neighbour: a fake neighbour 3 whose estimate is off by a constant pulls eta_1 away from w;
  once it falls silent it is older than ``neighbor_timeout``, leaves the coupling sum of (5)
  (logged), and eta_1 returns to w while the follower keeps tracking the leader.
- Follower stopped: the plant winds its actuator down to zero at no more than r; a restarted
  follower takes over.
- Malformed messages (NaN / infinity, wrong lengths) on every topic the two nodes hear: each
  is dropped and counted, the first of each kind logged once, and both nodes keep running.

Each test starts its own three nodes (the ``rig`` fixture is function-scoped): any one of them
runs alone or in any order.
"""
import re
import time

import numpy as np
import pytest

from procs import ROOT, Probe, Swarm, by_stamp, report_figures
from zeppelin_swarm.core.latency import Propagator
from zeppelin_swarm.ros import convert
from zeppelin_swarm.agent.design import design
from zeppelin_swarm.scenario.consensus import load_scenario

pytestmark = [pytest.mark.multiprocess, pytest.mark.slow]

DOMAIN = 34
SCENARIO = ROOT / 'config' / 'scenarios' / 'hetero4.yaml'
T = dict(state='zeppelin_swarm_msgs/msg/AgentState', command='zeppelin_swarm_msgs/msg/InputCommand',
         leader='zeppelin_swarm_msgs/msg/LeaderState',
         estimate='zeppelin_swarm_msgs/msg/LeaderEstimate')
BIAS = np.array([0.5, 0.0])      # the fake neighbour's constant error
REPEAT = 5                       # copies of every malformed message after the first taken


@pytest.fixture
def rig(tmp_path):
    """Leader, follower 1 and plant 1 started for one test, and the probe with its injectors.

    Function-scoped: every test changes the nodes it is given (a neighbour made stale, the
    follower stopped and restarted, every node stopped to read its exit report), so each gets
    its own, and no test depends on another's order."""
    sc = load_scenario(SCENARIO)
    assert sc.graph.in_neighbors(1) == [3] and sc.graph.hears_leader(1)
    probe = Probe(DOMAIN)
    for topic, kind, qos in (('/uav1/leader_estimate', 'estimate', 'default'),
                             ('/uav1/command', 'command', 'default'),
                             ('/uav1/state', 'state', 'sensor'),
                             ('/leader_state', 'leader', 'default')):
        probe.record(topic, T[kind], qos)
    pubs = {topic: probe.publisher(topic, T[kind], qos) for topic, kind, qos in (
        ('/uav3/leader_estimate', 'estimate', 'default'), ('/leader_state', 'leader', 'default'),
        ('/uav1/state', 'state', 'sensor'), ('/uav1/command', 'command', 'default'))}
    swarm = Swarm(DOMAIN, tmp_path)
    try:
        swarm.start('leader', 'leader', '-p', f'scenario:={SCENARIO}')
        for node in ('plant', 'follower'):
            swarm.start(node, node, '-r', '__ns:=/uav1', '-p', f'scenario:={SCENARIO}')
        probe.spin_until(lambda: probe.samples['/uav1/command'] and probe.samples['/leader_state']
                         and pubs['/uav3/leader_estimate'].subscription_count() > 0
                         and pubs['/uav1/command'].subscription_count() > 0
                         and pubs['/uav1/state'].subscription_count() > 0,
                         90, 'follower 1 commanding, the leader heard and every injector matched',
                         swarm)
        yield dict(sc=sc, probe=probe, pubs=pubs, swarm=swarm, prop=Propagator(sc.S))
    finally:                       # also when the start fails: no node outlives its test
        swarm.stop()
        probe.close()


def leader_now(rig):
    """The newest leader state brought to now (the leader's own samples, seen by the probe)."""
    _, msg = rig['probe'].samples['/leader_state'][-1]
    t = time.time()
    return t, rig['prop'](np.array(msg.w), t - convert.time_of(msg.header.stamp))


def estimate_error(rig, t_from):
    """|eta_1 - w| of follower 1's estimates stamped after t_from."""
    probe, out = rig['probe'], []
    leader = sorted(((convert.time_of(m.header.stamp), np.array(m.w)) for _, m in
                     probe.samples['/leader_state'] if np.all(np.isfinite(m.w)) and len(m.w) == 2),
                    key=by_stamp)
    stamps = np.array([r[0] for r in leader])
    for _, m in probe.samples['/uav1/leader_estimate']:
        t = convert.time_of(m.header.stamp)
        if t >= t_from:
            k = max(0, np.searchsorted(stamps, t) - 1)
            w = rig['prop'](leader[k][1], t - leader[k][0])
            out.append(np.linalg.norm(np.array(m.eta) - w))
    return np.array(out)


def wait_for_estimate(rig, t_from, what):
    """Spin until follower 1's newest estimate stamped after ``t_from`` is within 0.01 of w."""
    rig['probe'].spin_until(lambda: (e := estimate_error(rig, t_from)).size and e[-1] < 0.01, 30,
                            what, rig['swarm'])


def fake_estimate(rig, eta):
    probe, (t, _) = rig['probe'], leader_now(rig)
    cls = probe.node.message_class(T['estimate'])
    return convert.leader_estimate_msg(cls, convert.header(probe.node, t), 3, eta, True,
                                       probe.node.stamp(t))


def test_stale_neighbour_leaves_the_coupling_sum(rig):
    probe, swarm = rig['probe'], rig['swarm']
    pub = rig['pubs']['/uav3/leader_estimate']
    t_fake = time.time()
    while time.time() < t_fake + 3.0:                   # 3 s of a biased neighbour at ~100 Hz
        pub.publish(fake_estimate(rig, leader_now(rig)[1] + BIAS))
        probe.spin_once(0.01)             # paces the fake publisher and records meanwhile
    biased = estimate_error(rig, t_fake + 2.0)
    t_quiet = time.time()
    log = swarm.procs['follower']
    probe.spin_until(lambda: 'in-neighbour 3 (/uav3/leader_estimate) stale' in log.output(), 10,
                     'the follower logging neighbour 3 as stale', swarm)
    probe.spin_for(2.5, swarm)
    recovered = estimate_error(rig, time.time() - 0.5)
    # with the fake neighbour in (5) the estimate settles between w and w + BIAS
    assert biased.min() > 0.2 * np.linalg.norm(BIAS), biased.min()
    assert recovered.max() < 0.01 * np.linalg.norm(BIAS), recovered.max()
    assert 'in-neighbour 3 (/uav3/leader_estimate) fresh: in the coupling sum' in log.output()
    tracked = [m.mode for _, m in probe.samples['/uav1/command']
               if convert.time_of(m.header.stamp) >= t_quiet]
    assert tracked and set(tracked) == {0}, 'follower 1 still hears the leader: no hold'


def test_plant_without_commands_winds_its_actuator_down(rig):
    """Follower stopped: after ``command_timeout`` the plant takes zero input, its actuator goes
    to zero no faster than r and stays there; a restarted follower takes over again."""
    probe, swarm = rig['probe'], rig['swarm']
    d = design(rig['sc']).followers[0]
    assert swarm.stop(['follower']) == {'follower': 0}
    plant = swarm.procs['plant']
    probe.spin_until(lambda: 'zero input' in plant.output(), 10, 'the plant zeroing its input',
                     swarm)
    t_zero = time.time()
    settle = 2 * (d.p / d.r) + 0.5           # |s| <= p (tracking) reaches 0 within p / r
    probe.spin_for(settle, swarm)
    rows = sorted((convert.time_of(m.header.stamp), m.actuator[0])
                  for _, m in probe.samples['/uav1/state']
                  if convert.time_of(m.header.stamp) >= t_zero)
    t, s = np.array(rows).T
    dt = np.round(np.diff(t) * 400) / 400
    ok = dt > 0
    assert np.all(np.abs(np.diff(s)[ok]) <= d.r * dt[ok] * (1 + 1e-9))
    assert np.abs(s[t >= t_zero + settle - 0.5]).max() < 1e-12, 'actuator not at zero'
    swarm.start('follower', 'follower', '-r', '__ns:=/uav1', '-p', f'scenario:={SCENARIO}')
    n = len(probe.samples['/uav1/command'])
    probe.spin_until(lambda: len(probe.samples['/uav1/command']) > n
                     and probe.samples['/uav1/command'][-1][1].mode == 0, 60,
                     'the restarted follower tracking', swarm)
    probe.spin_until(lambda: 'command received' in plant.output().rsplit('zero input', 1)[-1], 10,
                     'the plant applying commands again', swarm)
    wait_for_estimate(rig, time.time(), 'the restarted follower\'s estimate reaching w')


MALFORMED = [
    # topic, node that hears it, reason logged, message builder
    ('/uav3/leader_estimate', 'follower', 'eta: NaN or infinity',
     lambda rig, node: fake_estimate(rig, [np.nan, 0.0])),
    ('/uav3/leader_estimate', 'follower', 'eta: 3 values, expected 2',
     lambda rig, node: fake_estimate(rig, [1.0, 0.0, 0.0])),
    ('/leader_state', 'follower', 'w: NaN or infinity',
     lambda rig, node: convert.leader_state_msg(node.message_class(T['leader']),
                                                convert.header(node, time.time()), [np.inf, 0.0])),
    ('/uav1/state', 'follower', 'state: 3 values, expected 2',
     lambda rig, node: convert.agent_state_msg(node.message_class(T['state']),
                                               convert.header(node, time.time()), 1,
                                               [0.0, 0.0, 0.0], [0.0], [0.0])),
    ('/uav1/command', 'plant', 'input: NaN or infinity',
     lambda rig, node: convert.command_msg(node.message_class(T['command']),
                                           convert.header(node, time.time()), 1, [np.nan], 0)),
    ('/uav1/command', 'plant', 'input: 2 values, expected 1',
     lambda rig, node: convert.command_msg(node.message_class(T['command']),
                                           convert.header(node, time.time()), 1, [0.0, 0.0], 0)),
]


def test_malformed_messages_are_dropped_counted_and_logged_once(rig):
    probe, swarm, pubs = rig['probe'], rig['swarm'], rig['pubs']
    wait_for_estimate(rig, time.time(), 'follower 1\'s estimate reaching w before the injection')
    t_inject = time.time()
    sent = {}
    for topic, node, reason, build in MALFORMED:
        line = f'dropping a bad message on {topic}: {reason}'
        sent[topic, reason] = 0

        def send_and_check():
            pubs[topic].publish(build(rig, probe.node))
            sent[topic, reason] += 1
            return line in swarm.procs[node].output()
        # copies until the node has taken one (a burst on /uav1/state could be overwritten in the
        # follower's reader history by the plant's 400 Hz samples before it is read), then more
        probe.spin_until(send_and_check, 10, f'{node} logging "{line}"', swarm)
        for _ in range(REPEAT):
            pubs[topic].publish(build(rig, probe.node))
        sent[topic, reason] += REPEAT
    # both nodes run on: fresh, finite commands and states keep coming, and the follower tracks
    # (how many arrive in a given second is a rate that drifts with the host's load: waited for)
    t_after = time.time()         # every injected copy is stamped before (the probe may hear them)
    n_cmd = len(probe.samples['/uav1/command'])
    n_state = len(probe.samples['/uav1/state'])
    probe.spin_until(lambda: (len(probe.samples['/uav1/command']) - n_cmd > 50
                              and len(probe.samples['/uav1/state']) - n_state > 100), 30,
                     '50 commands and 100 states after the bad messages', swarm)
    later = [(t, m) for t, m in probe.samples['/uav1/command'][n_cmd:]
             if convert.time_of(m.header.stamp) > t_after]
    assert later
    assert all(np.all(np.isfinite(m.input)) and m.mode == 0 for _, m in later)
    assert estimate_error(rig, t_inject).max() < 0.05

    codes = swarm.stop()
    assert codes == {'leader': 0, 'plant': 0, 'follower': 0}, codes
    taken = {}
    for topic, node, reason, _ in MALFORMED:
        out = (rig['swarm'].log_dir / f'{node}.log').read_text()
        line = f'dropping a bad message on {topic}: {reason}'
        assert out.count(line) == 1, f'{node}: "{line}" logged {out.count(line)} times'
        counts = re.search(r'rejected messages: \d+ \((.*)\)', out)
        assert counts, f'{node}: no rejected-messages report at exit'
        n = int(re.search(re.escape(f'{topic}: {reason}: ') + r'(\d+)', counts.group(1)).group(1))
        # every copy that reached the node is counted; a copy may be overwritten in the reader's
        # keep-last history before it is taken (the follower's own commands share the topic at
        # 200 Hz), so a reliable topic too may count fewer than were sent
        assert 1 <= n <= sent[topic, reason], (topic, reason, n, sent[topic, reason])
        taken[f'{topic}: {reason}'] = dict(sent=sent[topic, reason], counted=n)
    report_figures('test_nodes_faults: malformed copies sent and counted', copies=taken)
