"""Backend choice, the rclpy backend's import guard, and the DDS node API in one process
(ROS_DOMAIN_ID 19)."""
import importlib.util
import py_compile
from pathlib import Path

import pytest

from zeppelin_swarm.ros import node_api

HAVE_RCLPY = importlib.util.find_spec('rclpy') is not None


def test_rclpy_backend_compiles():
    py_compile.compile(str(Path(node_api.__file__).with_name('rclpy_backend.py')), doraise=True)


@pytest.mark.skipif(HAVE_RCLPY, reason='rclpy is installed here')
def test_without_rclpy_the_dds_backend_is_used(monkeypatch):
    monkeypatch.delenv('ZEPPELIN_BACKEND', raising=False)
    assert node_api.backend_name() == 'dds'
    monkeypatch.setenv('ZEPPELIN_BACKEND', 'rclpy')
    with pytest.raises(ModuleNotFoundError, match='rclpy'):
        node_api.create_node('x', [])
    monkeypatch.setenv('ZEPPELIN_BACKEND', 'zenoh')
    with pytest.raises(ValueError, match='ZEPPELIN_BACKEND'):
        node_api.backend_name()


@pytest.fixture
def dds_node(monkeypatch, tmp_path):
    pytest.importorskip('cyclonedds')
    from zeppelin_swarm.ros import discovery
    for k, v in discovery.localhost_env(19, {}).items():
        monkeypatch.setenv(k, v)
    monkeypatch.setenv('ZEPPELIN_BACKEND', 'dds')
    params = tmp_path / 'p.yaml'
    params.write_text('/**:\n  ros__parameters:\n    shared: 1.5\n    other_nodes_value: 3\n'
                      '/uav3/ctl:\n  ros__parameters:\n    gains: [1.0, 2.0]\n')
    made = []

    def make(*extra):
        node = node_api.create_node('follower', ['--ros-args', '-r', '__ns:=/uav3', '-r',
                                                 '__node:=ctl', '--params-file', str(params),
                                                 '-r', 'cmd:=/override/cmd', *extra])
        made.append(node)
        return node
    yield make
    for n in made:
        n.destroy()


def test_dds_node_names_parameters_and_loop(dds_node):
    node = dds_node('-p', 'count:=4')
    assert (node.name, node.namespace, node.fqn) == ('ctl', '/uav3', '/uav3/ctl')
    assert node.resolve('state') == '/uav3/state' and node.resolve('~/dbg') == '/uav3/ctl/dbg'
    assert node.resolve('cmd') == '/override/cmd'            # -r remapping
    assert node.declare('shared', 0.0, 'from /**') == 1.5
    assert node.declare('gains', [0.0], 'from /uav3/ctl') == [1.0, 2.0]
    assert node.declare('count', None, 'required', lo=1, kind='int') == 4
    assert node.declare('absent', 'x', 'default kept') == 'x'
    Time = node.message_class('builtin_interfaces/msg/Time')
    st = node.stamp(12.25)
    assert type(st) is Time and (st.sec, st.nanosec) == (12, 250000000)
    got, ticks = [], []
    node.subscription('loop', 'std_msgs/msg/Header', got.append)
    pub = node.publisher('loop', 'std_msgs/msg/Header')
    Header = node.message_class('std_msgs/msg/Header')

    def tick():
        ticks.append(node.now())
        pub.publish(Header(stamp=node.stamp(), frame_id=str(len(ticks))))
    node.timer(0.01, tick)
    node_api.spin(node, until=lambda: len(got) >= 5)       # other_nodes_value (/**) is fine
    ids = [int(g.frame_id) for g in got]
    assert ids == list(range(ids[0], ids[0] + len(ids)))     # in order, none lost
    assert all(b > a for a, b in zip(ticks, ticks[1:]))
    with pytest.raises(TypeError, match='expected a std_msgs/msg/Header'):
        pub.publish(Time())


@pytest.mark.parametrize('extra, declare, needle', [
    (['-p', 'count:=0'], ('count', 2, 'n', 1, None), "'count' (from -p): 0 is out of range"),
    ([], ('count', None, 'n', None, None, 'int'), "'count': is required"),
    (['-p', 'gainz:=1.0'], None, "'gainz' (from -p): unknown parameter"),
])
def test_dds_node_parameter_errors_exit_2(dds_node, capsys, extra, declare, needle):
    node = dds_node(*extra)
    with pytest.raises(SystemExit) as exc:
        if declare:
            name, default, desc, lo, hi, *kind = declare
            node.declare(name, default, desc, lo, hi, kind=kind[0] if kind else None)
        node.declare('gains', [0.0])
        node_api.spin(node)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert needle in err and err.count('\n') == 1


def test_matched_endpoints_are_counted_while_readers_come_and_go(monkeypatch):
    """dds_matched: the count and the handles of a writer's readers (and a reader's writers)
    agree with what matched, and neither raises while readers match and leave meanwhile (the
    binding's list raises IndexError when one matches between its count and its fill)."""
    pytest.importorskip('cyclonedds')
    import threading
    import time
    from cyclonedds.domain import DomainParticipant
    from cyclonedds.idl import IdlStruct
    from cyclonedds.pub import DataWriter
    from cyclonedds.sub import DataReader
    from cyclonedds.topic import Topic
    from zeppelin_swarm.ros import discovery
    from zeppelin_swarm.ros.dds_matched import matched_count, matched_handles
    for k, v in discovery.localhost_env(19, {}).items():
        monkeypatch.setenv(k, v)

    class Probe(IdlStruct, typename='test::Probe'):
        n: int
    dp = DomainParticipant(19)
    topic = Topic(dp, 'rt/matched_probe', Probe)
    writer = DataWriter(dp, topic)
    readers = [DataReader(dp, topic) for _ in range(3)]
    end = time.monotonic() + 10.0
    while matched_count(writer) < 3 and time.monotonic() < end:
        time.sleep(0.01)
    assert matched_count(writer) == len(matched_handles(writer)) == 3
    assert all(matched_count(r) == len(matched_handles(r)) == 1 for r in readers)
    stop, errors = threading.Event(), []

    def churn():
        while not stop.is_set():
            r = DataReader(dp, topic)
            time.sleep(0.002)
            del r
    t = threading.Thread(target=churn)
    t.start()
    try:
        until = time.monotonic() + 1.0
        while time.monotonic() < until:
            try:
                assert matched_count(writer) >= 3
                assert len(matched_handles(writer)) >= 3
            except Exception as exc:           # noqa: BLE001 - collected for the assert below
                errors.append(repr(exc))
    finally:
        stop.set()
        t.join()
    assert not errors, errors[:3]


def test_a_stop_signal_wrapped_by_native_code_is_told_from_a_failure():
    """rclpy's spin ends cleanly on a SIGINT that native code re-raised as another error
    (numba: SystemError from the KeyboardInterrupt), and still raises real failures."""
    from zeppelin_swarm.ros.base import interrupted

    def wrapped():
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt as exc:
            raise SystemError('returned a result with an exception set') from exc
    with pytest.raises(SystemError) as info:
        wrapped()
    assert interrupted(info.value) and interrupted(KeyboardInterrupt())
    plain = RuntimeError('a real failure')
    assert not interrupted(plain) and not interrupted(None)
    a, b = ValueError('a'), ValueError('b')
    a.__context__, b.__context__ = b, a          # a cycle ends the walk
    assert not interrupted(a)
