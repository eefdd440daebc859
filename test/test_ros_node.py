"""The DDS backend between OS processes: delivery, node announcements with real GIDs, type hash
in USER_DATA, bad samples dropped and counted, the drop hook, parameter errors exit 2, SIGINT
exits 0 and deletes the participant. The far end is the echo node
(``python -m zeppelin_swarm.ros.echo``), each test on its own ROS_DOMAIN_ID (10..29).
A second SIGINT or SIGTERM during shutdown does not change the exit status.
"""
import json
import math
import os
import re
import signal
import subprocess
import sys
import time

import pytest

pytest.importorskip('cyclonedds')

from cyclonedds.core import Qos, Policy  # noqa: E402
from cyclonedds._clayer import ddspy_write  # noqa: E402

from zeppelin_swarm import processes  # noqa: E402
from zeppelin_swarm.ros import discovery, node_api, typehash  # noqa: E402

pytestmark = pytest.mark.multiprocess
STATE = 'zeppelin_swarm_msgs/msg/LeaderState'
EST = 'zeppelin_swarm_msgs/msg/LeaderEstimate'


class Echo:
    """The echo node as a child process on ``domain``."""

    def __init__(self, domain, tmp_path, *ros_args, env=None):
        self.log = tmp_path / f'echo{domain}.log'
        self.popen = processes.start(
            processes.module_command('zeppelin_swarm.ros.echo', '--ros-args', '-r', '__ns:=/t',
                                     *ros_args),
            {**processes.node_env(domain), **(env or {})}, self.log.open('wb'))

    def output(self):
        return self.log.read_text(errors='replace')

    def stop(self):
        """SIGINT when still running (a second one is harmless), wait, kill after 15 s."""
        return processes.stop(self.popen, timeout=15)


@pytest.fixture
def side(monkeypatch):
    """A test-side DDS node factory on a given domain (destroyed at the end)."""
    nodes = []

    def make(domain, name='probe'):
        for k, v in discovery.localhost_env(domain, {}).items():
            monkeypatch.setenv(k, v)
        monkeypatch.setenv('ZEPPELIN_BACKEND', 'dds')
        node = node_api.create_node(name, ['--ros-args', '-r', '__ns:=/t'])
        nodes.append(node)
        return node

    yield make
    for n in nodes:
        n.destroy()


def wait_for(node, cond, timeout=30.0, proc=None):
    deadline = time.monotonic() + timeout
    while not cond():
        assert time.monotonic() < deadline, f"condition not met in time; {getattr(cond, '__doc__', '')}"
        if proc is not None:
            assert proc.popen.poll() is None, proc.output()
        node_api.spin_once(node, 0.05)


def ping_msg(node, w, k=0):
    State = node.message_class(STATE)
    Header = node.message_class('std_msgs/msg/Header')
    return State(header=Header(stamp=node.stamp(), frame_id=str(k)), w=list(w))


def connect(node, echo):
    pongs, hello = [], []
    ping = node.publisher('ping', STATE)
    sub = node.subscription('pong', EST, lambda m: (hello if m.eta == [-2.0] else pongs).append(m))
    wait_for(node, lambda: ping.subscription_count() and sub.publisher_count(), proc=echo)

    def answered():             # the echo's writer may match our reader a little later
        ping.publish(ping_msg(node, [-2.0]))
        node_api.spin_once(node, 0.05)
        return bool(hello)

    wait_for(node, answered, proc=echo)
    return ping, pongs


def test_ping_pong_bad_samples_and_clean_exit(side, tmp_path):
    node = side(11)
    echo = Echo(11, tmp_path)
    try:
        ping, pongs = connect(node, echo)
        for k in range(20):     # one at a time: a burst beyond depth 10 may lose samples
            ping.publish(ping_msg(node, [1.0, 2.0, float(k)], k))
            wait_for(node, lambda: len(pongs) == k + 1, proc=echo)
        assert [p.eta[2] for p in pongs] == [float(k) for k in range(20)]
        # wire data Cyclone accepts but Python cannot decode (frame_id not UTF-8; Cyclone itself
        # refuses structurally broken CDR), and a NaN the node refuses itself
        garbage = (b'\x00\x01\x00\x00' + b'\x01\x00\x00\x00\x02\x00\x00\x00'
                   + b'\x03\x00\x00\x00\xff\xfe\x00\x00' + b'\x00\x00\x00\x00')
        for _ in range(3):
            assert ddspy_write(ping._writer._ref, garbage) >= 0
            ping.publish(ping_msg(node, [math.nan]))
            node_api.spin_once(node, 0.01)
        ping.publish(ping_msg(node, [7.0], 99))
        wait_for(node, lambda: len(pongs) == 21, proc=echo)
        assert pongs[-1].eta == [7.0]
    finally:
        rc = echo.stop()
    out = echo.output()
    assert rc == 0, out
    assert re.search(r'answered \d+, rejected 6$', out, re.M), out
    assert out.count('cannot decode') == 1 and out.count('non-finite w') == 1    # logged once


def test_discovery_info_gids_and_type_hash(side, tmp_path):
    """The echo's ros_discovery_info lists its reader and writer by the GUIDs DDS matched, under
    its participant's GUID, and those endpoints carry the REP 2011 hash of their type.

    (Matched-endpoint data is used rather than the DCPS builtin-topic readers, whose take
    crashes intermittently in the cyclonedds 11.0.1 Python binding.)"""
    from cyclonedds.sub import DataReader
    node = side(12)
    echo = Echo(12, tmp_path)
    try:
        ping, _ = connect(node, echo)
        pong = next(s for s in node.subscriptions if s.topic == '/t/pong')
        ctx = node._ctx
        reader = DataReader(ctx.participant, ctx.topic(
            'ros_discovery_info', 'rmw_dds_common/msg/ParticipantEntitiesInfo'),
            # ROS 2 types are unkeyed (one instance for every writer): with a depth of 1 the
            # echo's and our own latched samples overwrite each other when both arrive
            # before a take, and neither is sent again
            qos=Qos(Policy.Reliability.Reliable(10**9), Policy.Durability.TransientLocal,
                    Policy.History.KeepLast(32)))
        (echo_reader,) = [ping._writer.get_matched_subscription_data(h)
                          for h in ping._writer.get_matched_subscriptions()]
        (echo_writer,) = [pong._reader.get_matched_publication_data(h)
                          for h in pong._reader.get_matched_publications()]
        seen = {}

        def announced():
            for sample in reader.take(32):
                seen[sample.gid.data] = sample
            return echo_reader.participant_key.bytes in seen and ctx.gid in seen

        wait_for(node, announced, proc=echo)
        info = seen[echo_reader.participant_key.bytes]
        (entry,) = info.node_entities_info_seq
        assert (entry.node_namespace, entry.node_name) == ('/t', 'echo')
        assert [g.data for g in entry.reader_gid_seq] == [echo_reader.key.bytes]
        assert [g.data for g in entry.writer_gid_seq] == [echo_writer.key.bytes]
        assert echo_writer.participant_key == echo_reader.participant_key
        for ep, type_name in ((echo_reader, STATE), (echo_writer, EST)):
            assert ep.type_name == type_name.replace('/msg/', '::msg::dds_::').replace(
                'zeppelin_swarm_msgs/', 'zeppelin_swarm_msgs::') + '_'
            assert ep.qos[Policy.Userdata].data == typehash.user_data(type_name)
        # our own participant says enclave=/; (what rmw sets) and announces itself too
        assert ctx.participant.get_qos()[Policy.Userdata].data == b'enclave=/;'
        assert ctx.gid in seen and seen[ctx.gid].node_entities_info_seq[0].node_name == 'probe'
    finally:
        rc = echo.stop()
    assert rc == 0, echo.output()


def test_participant_is_deleted_at_exit(side, tmp_path):
    node = side(13)
    echo = Echo(13, tmp_path)
    ping, _ = connect(node, echo)
    echo.popen.send_signal(signal.SIGINT)
    # gone well before the 10 s lease would expire: the participant was deleted, not abandoned
    wait_for(node, lambda: ping.subscription_count() == 0, timeout=8.0)
    assert echo.stop() == 0


@pytest.mark.parametrize('sig, domain', [(signal.SIGINT, 16), (signal.SIGTERM, 17)],
                         ids=['SIGINT', 'SIGTERM'])
def test_stop_signals_repeated_during_shutdown_exit_0(side, tmp_path, sig, domain):
    """One stop signal ends the node; more of them while it shuts down (a terminal and a
    launcher often both send one) are ignored up to the end of interpreter exit."""
    node = side(domain)
    echo = Echo(domain, tmp_path)
    connect(node, echo)
    while echo.popen.poll() is None:
        echo.popen.send_signal(sig)
        time.sleep(0.002)
    assert echo.popen.wait() == 0, echo.output()
    assert 'echo: answered 1, rejected 0' in echo.output()


def test_drop_hook_drops_the_given_fraction(side, tmp_path):
    node = side(14)
    echo = Echo(14, tmp_path, env={'ZEPPELIN_DROP_RATE': '0.5', 'ZEPPELIN_DROP_SEED': '3',
                                   'ZEPPELIN_DROP_TOPICS': '/t/ping'})
    try:
        ping, pongs = connect(node, echo)
        for k in range(200):
            ping.publish(ping_msg(node, [float(k)], k))
            node_api.spin_once(node, 0.002)
        # reliable and in order: once a sentinel comes back, every earlier ping was handled
        def sentinel_back():
            ping.publish(ping_msg(node, [-1.0]))
            return any(p.eta[0] == -1.0 for p in pongs)
        wait_for(node, sentinel_back, proc=echo)
    finally:
        rc = echo.stop()
    assert rc == 0
    pongs = [p for p in pongs if p.eta[0] >= 0]
    n = len(pongs)
    assert 60 <= n <= 141          # Binomial(201, 0.5) within ~6 sigma, not all and not none
    assert sorted(set(p.eta[0] for p in pongs)) == sorted(p.eta[0] for p in pongs)


@pytest.mark.parametrize('args, needle', [
    (['-p', 'qos:=5'], "parameter 'qos' (from -p): expected str, got int 5"),
    (['-p', 'nope:=1.0'], "'nope' (from -p): unknown parameter"),
    (['--params-file', '/nonexistent.yaml'], 'cannot read file'),
    (['--bogus'], "unknown argument '--bogus'"),
])
def test_bad_parameters_exit_2(tmp_path, args, needle):
    env = discovery.localhost_env(15)
    env['ZEPPELIN_BACKEND'] = 'dds'
    done = subprocess.run([sys.executable, '-m', 'zeppelin_swarm.ros.echo', '--ros-args', *args],
                          env=env, capture_output=True, text=True, timeout=60,
                          stdin=subprocess.DEVNULL, start_new_session=True)
    assert done.returncode == 2
    assert needle in done.stderr and 'Traceback' not in done.stderr
    assert len([ln for ln in done.stderr.splitlines() if 'error' in ln]) == 1


def test_dds_latency_bench_runs():
    """``zeppelin-swarm bench dds-latency --quick`` works (no timing is asserted)."""
    env = dict(os.environ, ZEPPELIN_BENCH_DOMAIN='20')
    done = subprocess.run([sys.executable, '-m', 'zeppelin_swarm.cli', 'bench', 'dds-latency',
                           '--quick'], env=env, capture_output=True, text=True, timeout=300,
                          stdin=subprocess.DEVNULL, start_new_session=True)
    assert done.returncode == 0, done.stderr
    result = json.loads(done.stdout)
    assert result['name'] == 'dds-latency' and result['unit'] == 'us'
    assert result['n'] + result['lost'] == 300 and result['echo_exit'] == 0
    assert 0 < result['median'] <= result['p99'] <= result['max']
