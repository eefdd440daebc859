"""Nodes composed in one process (``container``, issue 17): command-line errors, intra-process
delivery on the DDS backend (ROS_DOMAIN_ID 74), and the consensus study flown by a leader and
two containers of two agents each (plant + follower; ROS_DOMAIN_ID 73).

In the flight, /uav1 -> /uav2 and /uav3 -> /uav4 (``leader_estimate``) and every agent's
``state`` and ``command`` pass inside a container, /uav2 -> /uav3, /uav3 -> /uav1 and
/uav1 -> /uav4 between them; the probe reads ``state`` and ``command`` from outside, so those are
also written on the wire.
"""
import subprocess
import sys
import time

import numpy as np
import pytest

from procs import ROOT, Probe, Swarm, check_samples, node_env, report_figures
from zeppelin_swarm.nodes import container
from zeppelin_swarm.errors import ParameterError
from zeppelin_swarm.ros import node_api
from zeppelin_swarm.ros.topics import TYPES

SCENARIO = ROOT / 'config' / 'scenarios' / 'hetero4.yaml'
FLIGHT_DOMAIN, LOCAL_DOMAIN = 73, 74
TRACK_S, TAIL_S = 20.0, 3.0     # tracking window of the flight, and its tail judged


# -- the command line ----------------------------------------------------------------------
def test_parse_gives_each_node_the_common_args_then_its_own():
    nodes = container.parse(['--ros-args', '-p', 'scenario:=s.yaml', '--node', 'plant',
                             '--node', 'follower', '--ros-args', '-r', '__ns:=/uav2'])
    assert nodes == [('plant', ['--ros-args', '-p', 'scenario:=s.yaml']),
                     ('follower', ['--ros-args', '-p', 'scenario:=s.yaml', '--ros-args', '-r',
                                   '__ns:=/uav2'])]


@pytest.mark.parametrize('argv, needle', [
    ([], 'no node given'),
    (['--ros-args', '-p', 'a:=1'], 'no node given'),
    (['plant'], "expected --ros-args or --node before the first node, got 'plant'"),
    (['--node'], '--node needs a node name'),
    (['--node', '--ros-args'], '--node needs a node name'),
    (['--node', 'pilot'], '--node pilot: no such node; one of leader, follower'),
    (['--node', 'plant', 'extra'], "--node plant: expected --ros-args, got 'extra'"),
])
def test_bad_command_lines_are_refused(argv, needle):
    with pytest.raises(ParameterError, match=needle.replace('(', r'\(')):
        container.parse(argv)


@pytest.mark.parametrize('argv, needle', [
    (['--node', 'pilot'], 'container: error: --node pilot: no such node'),
    (['--ros-args', '-r', '__ns:=/uav1', '-p', f'scenario:={SCENARIO}', '--node', 'plant',
      '--node', 'plant'], 'container: error: two nodes named /uav1/plant (--node plant and '
                          '--node plant)'),
    (['--ros-args', '-p', f'scenario:={SCENARIO}', '--node', 'plant', '--ros-args', '-r',
      '__ns:=/uav1', '-p', 'rate_hz:=-3'], "rate_hz"),
])
def test_a_bad_container_exits_2_with_one_line(argv, needle):
    res = subprocess.run([sys.executable, '-m', 'zeppelin_swarm.nodes.container', *argv],
                         cwd=ROOT, env=node_env(LOCAL_DOMAIN), capture_output=True, text=True,
                         timeout=60)
    assert res.returncode == 2, res.stderr
    assert needle in res.stderr and 'Traceback' not in res.stderr, res.stderr


# -- intra-process delivery (DDS backend, two nodes of this process) -----------------------
@pytest.fixture
def two_nodes(monkeypatch):
    pytest.importorskip('cyclonedds')
    from zeppelin_swarm.ros import discovery
    for key, value in discovery.localhost_env(LOCAL_DOMAIN, {}).items():
        monkeypatch.setenv(key, value)
    monkeypatch.setenv('ZEPPELIN_BACKEND', 'dds')
    monkeypatch.delenv('CYCLONEDDS_URI', raising=False)
    made = [node_api.create_node(name, ['--ros-args', '-r', '__ns:=/c'])
            for name in ('talker', 'listener')]
    yield made
    for node in reversed(made):
        node.destroy()


def _estimate(node, k):
    cls = node.message_class(TYPES['leader_estimate'])
    return cls(header=node.message_class('std_msgs/msg/Header')(frame_id=str(k)), agent_id=k,
               eta=[float(k)])


def _spin_until(node, condition, timeout=10.0):
    deadline = time.monotonic() + timeout
    while not condition() and time.monotonic() < deadline:
        node_api.spin_once(node, 0.02)
    return condition()


def test_a_local_subscriber_gets_each_sample_once_as_the_object_published(two_nodes):
    """Without a reader elsewhere nothing is serialised; with one (a raw DDS reader, which
    does not ignore local writers, standing for a process elsewhere) each sample goes on the
    wire too, and the local subscriber still gets it once."""
    from cyclonedds.core import Policy, Qos
    from cyclonedds.sub import DataReader
    talker, listener = two_nodes
    pub = talker.publisher('estimate', TYPES['leader_estimate'])
    got = []
    listener.subscription('/c/estimate', TYPES['leader_estimate'], got.append)
    assert pub.subscription_count() == 1
    written = []
    write = pub._write                  # what serialises a sample and hands it to DDS
    pub._write = lambda msg: (written.append(msg), write(msg))
    sent = [_estimate(talker, k) for k in range(5)]
    for msg in sent:
        pub.publish(msg)
    assert _spin_until(listener, lambda: len(got) == 5)
    assert all(a is b for a, b in zip(got, sent)) and written == []

    ctx = talker._ctx
    wire = DataReader(ctx.participant, ctx.topic('rt/c/estimate', TYPES['leader_estimate']),
                      qos=Qos(Policy.Reliability.Reliable(10**9), Policy.History.KeepLast(50)))
    assert _spin_until(listener, lambda: pub.subscription_count() == 2)
    more = [_estimate(talker, k) for k in range(5, 12)]
    for msg in more:
        pub.publish(msg)
    on_wire = []
    assert _spin_until(listener, lambda: len(got) == 12 and (
        on_wire.extend(wire.take(50)) or len(on_wire) >= 7))
    for _ in range(5):              # nothing more comes: no sample twice
        node_api.spin_once(listener, 0.02)
    assert [m.agent_id for m in got] == list(range(12))
    assert [m.agent_id for m in on_wire] == list(range(5, 12)) and written == more


def test_local_delivery_keeps_depth_reliability_and_latching(two_nodes):
    talker, listener = two_nodes
    est = TYPES['leader_estimate']
    deep = talker.publisher('deep', est)                        # default: keep last 10
    got = []
    listener.subscription('deep', est, got.append)
    for k in range(15):                                         # 15 before one take
        deep.publish(_estimate(talker, k))
    node_api.spin_once(listener, 0.0)
    assert [m.agent_id for m in got] == list(range(5, 15))      # the newest 10, in order

    lossy = talker.publisher('lossy', est, 'sensor')            # best effort
    reliable_got = []
    listener.subscription('lossy', est, reliable_got.append, 'default')
    lossy.publish(_estimate(talker, 1))
    node_api.spin_once(listener, 0.05)
    assert reliable_got == [] and lossy.local_count() == 0      # DDS would not match them

    latched = talker.publisher('latched', est, 'latched')
    for k in range(3):
        latched.publish(_estimate(talker, k))
    late, volatile = [], []
    listener.subscription('latched', est, late.append, 'latched')
    listener.subscription('latched', est, volatile.append, 'default')
    node_api.spin_once(listener, 0.05)
    assert [m.agent_id for m in late] == [2] and volatile == []  # the history, keep last 1


# -- the flight --------------------------------------------------------------------------------
@pytest.fixture(scope='module')
def flight(tmp_path_factory):
    """Leader, container A (/uav1, /uav2) and container B (/uav3, /uav4), each of plant and
    follower; tracked for TRACK_S, the node names read on the way, then SIGINT to all."""
    from zeppelin_swarm.ros.graph import GraphReader
    from zeppelin_swarm.ros.topic_cli import node_names
    probe = Probe(FLIGHT_DOMAIN)
    for i in range(1, 5):
        probe.record(f'/uav{i}/state', TYPES['state'], 'sensor')
        probe.record(f'/uav{i}/command', TYPES['command'])
    probe.record('/leader_state', TYPES['leader_state'])
    swarm = Swarm(FLIGHT_DOMAIN, tmp_path_factory.mktemp('container'))
    common = ('-p', f'scenario:={SCENARIO}', '-p', f'epoch:={time.time()}')
    swarm.start('leader', 'leader', *common)
    for label, ids in (('A', (1, 2)), ('B', (3, 4))):
        args = ['-p', f'scenario:={SCENARIO}']
        for i in ids:
            for node in ('plant', 'follower'):
                args += ['--node', node, '--ros-args', '-r', f'__ns:=/uav{i}']
        swarm.start(label, 'container', *args)
    try:
        probe.spin_until(lambda: all(probe.samples[f'/uav{i}/command'] and
                                     probe.samples[f'/uav{i}/command'][-1][1].mode == 0
                                     for i in range(1, 5)), 90,
                         'every follower tracking (MODE_TRACK)', swarm)
        t_start = time.time()
        graph = GraphReader(probe.node._ctx.participant)
        try:
            names = node_names(probe.node, graph, 2.0)
        finally:
            graph.close()
        probe.spin_for(TRACK_S - 2.0, swarm)
    except BaseException:
        swarm.stop()
        probe.close()
        raise
    procs = dict(swarm.procs)
    codes = swarm.stop()
    yield dict(probe=probe, t_start=t_start, names=names, codes=codes,
               logs={k: p.log_path.read_text(errors='replace') for k, p in procs.items()})
    probe.close()


@pytest.mark.multiprocess
@pytest.mark.slow
def test_container_nodes_are_in_the_graph_by_name(flight):
    assert flight['names'] == ['/leader', '/uav1/follower', '/uav1/plant', '/uav2/follower',
                               '/uav2/plant', '/uav3/follower', '/uav3/plant', '/uav4/follower',
                               '/uav4/plant'], flight['names']


@pytest.mark.multiprocess
@pytest.mark.slow
def test_containers_converge_as_the_simulator(flight):
    """max |y_i - y_0| over the last TAIL_S of TRACK_S s of tracking is within the scenario's
    tolerance of the simulator's over the same span (as test_nodes_swarm, on a shorter run)."""
    from test_nodes_swarm import leader_output, states
    from zeppelin_swarm.agent.design import design as design_of
    from zeppelin_swarm.scenario.consensus import load_scenario
    from zeppelin_swarm.sim import consensus
    probe, t_start = flight['probe'], flight['t_start']
    des = design_of(load_scenario(SCENARIO))
    sc = des.scenario
    sim = consensus.simulate(des)
    span = (sim.t >= TRACK_S - TAIL_S) & (sim.t <= TRACK_S)
    tail_from, tail_to = t_start + TRACK_S - TAIL_S, t_start + TRACK_S
    coverage = {}
    for i in range(1, 5):
        t, _, _, y = states(probe, i, tail_from, tail_to)
        coverage[i] = check_samples(t, tail_from, tail_to, 50, f'follower {i}')
        tail = float(np.linalg.norm(y - leader_output(probe, sc.S, sc.Q, t), axis=1).max())
        tail_sim = float(np.abs(np.asarray(sim.error)[span, i - 1]).max())
        print(f'follower {i}: tail error {tail:.3g} (containers), {tail_sim:.3g} (simulator)')
        assert abs(tail - tail_sim) <= sc.tolerance, (i, tail, tail_sim)
    report_figures('test_container: tail sample coverage', followers=coverage)


@pytest.mark.multiprocess
@pytest.mark.slow
def test_containers_exit_0_with_every_nodes_report(flight):
    assert flight['codes'] == {'leader': 0, 'A': 0, 'B': 0}, flight['logs']
    for label, ids in (('A', (1, 2)), ('B', (3, 4))):
        out = flight['logs'][label]
        for i in ids:
            assert f'[uav{i}.follower]: loop:' in out and f'[uav{i}.plant]: rejected' in out, out
