"""``--ros-args``, parameter files, name resolution, QoS and discovery settings (no DDS traffic)."""
import os

import pytest

from zeppelin_swarm.errors import ParameterError
from zeppelin_swarm.ros import discovery, params, qos, rosargs


def test_user_and_ros_args_are_split():
    a = rosargs.parse_ros_args(['x', '--ros-args', '-p', 'a:=1', '--', 'y', '--ros-args',
                                '-r', '__ns:=/uav1'])
    assert a.user_args == ['x', 'y']
    assert a.node_remap('follower', '__ns', '/') == '/uav1'


@pytest.mark.parametrize('text, value', [
    ('1', 1), ('1.0', 1.0), ('true', True), ('False', False), ('abc', 'abc'), ("'1'", '1'),
    ('[1.0, 2.5]', [1.0, 2.5]), ('[a, b]', ['a', 'b']), ('', '')])
def test_p_values_are_yaml(text, value):
    a = rosargs.parse_ros_args(['--ros-args', '-p', f'x:={text}'])
    (ov,) = a.overrides('n', '/n')
    assert ov.value == value and type(ov.value) is type(value) and ov.exact


def test_node_prefixed_rules_apply_to_that_node_only():
    a = rosargs.parse_ros_args(['--ros-args', '-p', 'plant:rate_hz:=400.0', '-p', 'k:=2',
                                '-r', 'follower:__node:=f1'])
    assert [o.name for o in a.overrides('plant', '/plant')] == ['rate_hz', 'k']
    assert [o.name for o in a.overrides('follower', '/follower')] == ['k']
    assert a.node_remap('follower', '__node', 'follower') == 'f1'
    assert a.node_remap('plant', '__node', 'plant') == 'plant'


@pytest.mark.parametrize('argv, needle', [
    (['--ros-args', '--bogus'], "unknown argument '--bogus'"),
    (['--ros-args', '-p'], '-p needs a value'),
    (['--ros-args', '-p', 'novalue'], 'NAME:=VALUE'),
    (['--ros-args', '--log-level', 'loud'], 'expected one of debug'),
])
def test_bad_ros_args(argv, needle):
    with pytest.raises(ParameterError, match=needle):
        rosargs.parse_ros_args(argv)


def test_log_level():
    a = rosargs.parse_ros_args(['--ros-args', '--log-level', 'WARN', '--log-level',
                                'uav1.follower:=debug'])
    assert a.log_level('uav1.follower') == 'debug'
    assert a.log_level('uav1.plant') == 'warn'


@pytest.mark.parametrize('key, fqn, match', [
    ('/**', '/uav1/follower', True), ('/**', '/follower', True),
    ('/uav1/follower', '/uav1/follower', True), ('uav1/follower', '/uav1/follower', True),
    ('/uav1/follower', '/uav2/follower', False), ('/*/follower', '/uav2/follower', True),
    ('/*/follower', '/a/b/follower', False), ('/**/follower', '/a/b/follower', True),
    ('/**/follower', '/follower', True), ('/uav1/*', '/uav1/plant', True),
    ('/uav1/*', '/uav1/x/plant', False), ('follower', '/uav1/follower', False),
])
def test_params_file_key_matching(key, fqn, match):
    assert rosargs.node_key_matches(key, fqn) is match


def test_params_file_order_and_nesting(tmp_path):
    f = tmp_path / 'p.yaml'
    f.write_text(
        "/**:\n  ros__parameters:\n    rate_hz: 200.0\n    control: {epsilon: 0.1}\n"
        "uav1:\n  follower:\n    ros__parameters:\n      rate_hz: 500.0\n      agent_id: 1\n"
        "/uav2/follower:\n  ros__parameters:\n    agent_id: 2\n")
    a = rosargs.parse_ros_args(['--ros-args', '--params-file', str(f), '-p', 'agent_id:=9'])
    got = [(o.name, o.value, o.exact) for o in a.overrides('follower', '/uav1/follower')]
    # rcl: the -p joins the file's /** section, which comes before the node's own section
    assert got == [('rate_hz', 200.0, False), ('control.epsilon', 0.1, False),
                   ('agent_id', 9, True), ('rate_hz', 500.0, True), ('agent_id', 1, True)]
    assert [(o.name, o.value) for o in a.overrides('follower', '/uav3/follower')] == \
        [('rate_hz', 200.0), ('control.epsilon', 0.1), ('agent_id', 9)]


@pytest.mark.parametrize('text, needle', [
    ('- 1\n', 'expected a mapping'), ('/**:\n  ros__parameters: 3\n', 'expected a mapping'),
    ('/**:\n  x: 1\n', "neither a node name"), ('a: [\n', 'not valid YAML')])
def test_bad_params_file(tmp_path, text, needle):
    f = tmp_path / 'bad.yaml'
    f.write_text(text)
    with pytest.raises(ParameterError, match=needle):
        rosargs.load_params_file(f, '/n')
    with pytest.raises(ParameterError, match='cannot read'):
        rosargs.load_params_file(tmp_path / 'missing.yaml', '/n')


@pytest.mark.parametrize('name, want', [
    ('state', '/uav1/state'), ('/clock', '/clock'), ('~/debug', '/uav1/follower/debug'),
    ('~', '/uav1/follower'), ('{node}/x', '/uav1/follower/x'), ('a/b', '/uav1/a/b')])
def test_name_resolution(name, want):
    assert rosargs.resolve_name(name, '/uav1', '/uav1/follower') == want


def test_root_namespace_and_bad_names():
    assert rosargs.resolve_name('state', '/', '/plant') == '/state'
    for bad in ('a//b', 'a b', '1abc/', '/x/'):
        with pytest.raises(ParameterError):
            rosargs.resolve_name(bad, '/', '/plant')


@pytest.mark.parametrize('value, kind, lo, hi, ok', [
    (1.5, 'float', 0.0, 2.0, True), (1, 'float', None, None, False), (True, 'int', None, None, False),
    (3, 'int', 0, 2, False), (-0.5, 'float', 0.0, None, False), ('x', 'str', None, None, True),
    ([1.0, 2.0], 'float[]', 0.0, 1.5, False), ([1, 2], 'int[]', None, None, True),
    ([], 'float[]', None, None, True), (1.0, 'float[]', None, None, False),
    (None, 'int', None, None, False)])
def test_parameter_checks(value, kind, lo, hi, ok):
    if ok:
        assert params.check_value('/n', 'p', value, kind, lo, hi) == value
    else:
        with pytest.raises(ParameterError, match="parameter 'p'"):
            params.check_value('/n', 'p', value, kind, lo, hi)


def test_kind_of():
    assert params.kind_of('a', 2.0) == 'float' and params.kind_of('a', [1, 2]) == 'int[]'
    assert params.kind_of('a', None, 'str') == 'str'
    with pytest.raises(ValueError):
        params.kind_of('a', [])


def test_qos_profiles_match_ros2_wire():
    d, s, l_ = qos.PROFILES['default'], qos.PROFILES['sensor'], qos.PROFILES['latched']
    assert (d.reliable, d.transient_local, d.depth) == (True, False, 10)
    assert (s.reliable, s.transient_local, s.depth) == (False, False, 5)
    assert (l_.reliable, l_.transient_local) == (True, True)
    with pytest.raises(ValueError):
        qos.profile('fast')


def test_discovery_config_from_ros_env():
    assert discovery.cyclone_config({}) is None                     # SUBNET: Cyclone defaults
    xml = discovery.cyclone_config({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'})
    for part in ('<NetworkInterface name="lo"/>', '<AllowMulticast>false</AllowMulticast>',
                 '<ParticipantIndex>auto</ParticipantIndex>', '<Peer address="127.0.0.1"/>'):
        assert part in xml
    xml = discovery.cyclone_config({'ROS_STATIC_PEERS': '192.0.2.7;127.0.0.1'})
    assert '<Peer address="192.0.2.7"/>' in xml and 'name="lo"' not in xml
    off = discovery.cyclone_config({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'OFF'})
    assert '127.0.0.1' not in off and 'AllowMulticast>false' in off
    # CYCLONEDDS_URI after the ROS fragment, as rmw_cyclonedds_cpp builds it (later wins)
    both = discovery.cyclone_config({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
                                     'CYCLONEDDS_URI': 'file:///x.xml'})
    assert both.startswith('<CycloneDDS>') and both.endswith('</CycloneDDS>,file:///x.xml')
    assert discovery.cyclone_config({'CYCLONEDDS_URI': 'file:///x.xml'}) == 'file:///x.xml'
    # a URI that chooses the interfaces itself: the generated lo is not selected twice
    chosen = ('<CycloneDDS><Domain><General><Interfaces><NetworkInterface name="lo"/>'
              '</Interfaces></General></Domain></CycloneDDS>')
    merged = discovery.cyclone_config({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
                                       'CYCLONEDDS_URI': chosen})
    assert merged.count('NetworkInterface') == 1 and merged.endswith(chosen)
    assert 'name="lo"' in discovery.cyclone_config(
        {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST', 'CYCLONEDDS_URI': discovery.links_uri()})
    assert discovery.domain_id({'ROS_DOMAIN_ID': '17'}) == 17
    with pytest.raises(ValueError, match='ROS_DOMAIN_ID'):
        discovery.domain_id({'ROS_DOMAIN_ID': 'x'})
    with pytest.raises(ValueError, match='ROS_AUTOMATIC_DISCOVERY_RANGE'):
        discovery.discovery_range({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LAN'})


@pytest.mark.parametrize('node', ['leader', 'follower', 'plant', 'planner', 'bridge'])
def test_node_help_prints_usage_and_exits_0(node):
    """``NODE --help`` (no ``--ros-args``) describes the node instead of starting it."""
    import subprocess
    import sys
    done = subprocess.run([sys.executable, '-m', f'zeppelin_swarm.nodes.{node}', '--help'],
                          capture_output=True, text=True, timeout=120, stdin=subprocess.DEVNULL,
                          env=dict(os.environ, ZEPPELIN_BACKEND='dds'))
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith(f'usage: {node} [--ros-args') and 'Traceback' not in done.stderr
    assert '``' not in done.stdout and f'{node}' in done.stdout.split('\n')[2]


def test_one_call_site_logs_at_one_severity_as_rclpy_has_it():
    """rclpy 7.1.3 raises ``ValueError('Logger severity cannot be changed between calls.')``
    when one line logs at two severities (checked on the Jazzy build: the planner node died of
    it on rclpy, logging each cycle's lines through ``getattr(logger, level)``); the DDS
    backend's logger refuses it the same way. The same line at one severity, and warn/warning,
    are fine."""
    import io
    from zeppelin_swarm.ros.base import Logger
    log = Logger('t', stream=io.StringIO())

    def say(level, text):
        getattr(log, level)(text)
    say('info', 'a')
    say('info', 'b')
    with pytest.raises(ValueError, match='severity cannot be changed'):
        say('warn', 'c')
    for level in ('warn', 'warning'):
        getattr(log, level)('d')
    assert log.stream.getvalue().count('[INFO]') == 2
