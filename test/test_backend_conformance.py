"""Backend conformance: the same cases against the DDS backend and the rclpy backend.

Every node is written once against the node API; these cases hold both backends to one
behaviour — parameters (re-declaration, types, read-only, ranges, overrides, unknown names),
QoS, names and remapping, timers, shutdown — so that what rclpy refuses on ROS 2 Jazzy the DDS
backend refuses the same way and the pip-only tests catch it. The DDS half runs everywhere; the
rclpy half (marker ``jazzy``) needs rclpy and skips with the reason where it cannot be imported
(CI). On a Jazzy machine: ``source /root/ros2_jazzy/env.sh`` (or ``/opt/ros/jazzy/setup.bash``)
then ``./scripts/test.sh test/test_backend_conformance.py``. Nodes run in this process (ROS_DOMAIN_ID
140) except the stop-signal cases (141, a child process per backend).
"""
import os
import signal
import subprocess
import sys
import threading
import time

import pytest

from zeppelin_swarm.ros import discovery, node_api

from procs import ROOT, jazzy_missing

DOMAIN = 140
NO_RCLPY = jazzy_missing()
BACKENDS = ['dds', pytest.param('rclpy', marks=[pytest.mark.jazzy, pytest.mark.skipif(
    NO_RCLPY is not None, reason=f'the rclpy half: {NO_RCLPY}')])]
HEADER = 'std_msgs/msg/Header'


def _env(domain):
    env = discovery.localhost_env(domain, {})
    if os.environ.get('CYCLONEDDS_URI'):         # a Jazzy shell's loopback config wins
        env['CYCLONEDDS_URI'] = os.environ['CYCLONEDDS_URI']
        env.pop('ROS_AUTOMATIC_DISCOVERY_RANGE')
    return env


@pytest.fixture(params=BACKENDS)
def make(request, monkeypatch, tmp_path):
    """``make(name, *ros_args)``: a node of the backend under test (destroyed afterwards)."""
    for k, v in _env(DOMAIN).items():
        monkeypatch.setenv(k, v)
    monkeypatch.setenv('ZEPPELIN_BACKEND', request.param)
    made = []

    def make_node(name, *ros_args):
        node = node_api.create_node(name, ['--ros-args', *ros_args] if ros_args else [])
        assert node.backend == request.param
        made.append(node)
        return node
    make_node.backend = request.param
    make_node.tmp = tmp_path
    yield make_node
    for n in made:
        n.destroy()


def exits_2(capsys, fn, *needles):
    """``fn()`` leaves with status 2 and one line on stderr holding every needle."""
    with pytest.raises(SystemExit) as exc:
        fn()
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    for needle in needles:
        assert needle in err, (needle, err)
    return err


# -- parameters --------------------------------------------------------------------------------
def test_redeclaring_a_parameter_is_refused(make, capsys):
    node = make('conf_redeclare')
    assert node.declare('scenario', 'a.yaml', 'file', kind='str') == 'a.yaml'
    exits_2(capsys, lambda: node.declare('scenario', 'a.yaml', 'file', kind='str'),
            "parameter 'scenario'", 'already declared')


@pytest.mark.parametrize('value, kind, needle', [
    ('2', 'float', 'integers are not floats'),      # an int for a float: ROS 2 refuses it
    ('2.5', 'int', 'expected int'),
    ('hello', 'float', 'expected float'),
    ('[1.0, 2.0]', 'float', 'expected float'),
    ('1.0', 'float[]', 'expected a list of float'),
    ('true', 'str', 'expected str'),
])
def test_override_of_the_wrong_type_exits_2(make, capsys, value, kind, needle):
    node = make('conf_types', '-p', f'x:={value}')
    default = {'float': 1.0, 'int': 1, 'str': 's', 'float[]': [0.5]}[kind]
    exits_2(capsys, lambda: node.declare('x', default, 'a value', kind=kind), "'x'", needle)


@pytest.mark.parametrize('default, lo, hi, value, ok', [
    (200.0, 1.0, 2000.0, '1.0', True), (200.0, 1.0, 2000.0, '2000.0', True),
    (200.0, 1.0, 2000.0, '0.999', False), (200.0, 1.0, 2000.0, '2000.5', False),
    (5, 1, 255, '1', True), (5, 1, 255, '255', True), (5, 1, 255, '0', False),
    (5, 1, 255, '256', False)])
def test_ranges_are_inclusive(make, capsys, default, lo, hi, value, ok):
    node = make('conf_range', '-p', f'x:={value}')
    declare = lambda: node.declare('x', default, 'ranged', lo=lo, hi=hi)  # noqa: E731
    if ok:
        assert declare() == type(default)(value)
    else:
        exits_2(capsys, declare, "'x'", 'out of range')


def test_required_parameter(make, capsys):
    node = make('conf_required', '-p', 'given:=3')
    assert node.declare('given', None, 'required', kind='int') == 3
    exits_2(capsys, lambda: node.declare('missing', None, 'required', kind='float'),
            "'missing'", 'required')


def test_params_file_sections_and_precedence(make):
    params = make.tmp / 'params.yaml'
    params.write_text('/**:\n  ros__parameters:\n    shared: 1.5\n    a: 1\n    for_others: 7\n'
                      '/uav3/ctl:\n  ros__parameters:\n    a: 2\n    gains: [1.0, 2.0]\n'
                      '/uav4/ctl:\n  ros__parameters:\n    a: 99\n')
    node = make('follower', '-r', '__ns:=/uav3', '-r', '__node:=ctl', '--params-file', str(params),
                '-p', 'b:=5')
    assert node.declare('shared', 0.0, 'from /**') == 1.5
    assert node.declare('a', 0, 'node section over /**') == 2
    assert node.declare('gains', [0.0], 'node section') == [1.0, 2.0]
    assert node.declare('b', 0, '-p') == 5
    assert node.declare('c', 'dflt', 'default') == 'dflt'
    node.check_overrides()                      # for_others (from /**) is not this node's


def test_p_after_a_params_file_wins(make):
    params = make.tmp / 'params.yaml'
    params.write_text('/conf_order:\n  ros__parameters:\n    a: 1\n')
    node = make('conf_order', '--params-file', str(params), '-p', 'a:=3')
    assert node.declare('a', 0, 'later wins') == 3


@pytest.mark.parametrize('argv, want', [
    # a -p is a value of section /**; it joins the file's /** section, before the node's own
    (['--params-file', '{all_then_node}', '-p', 'a:=3'], 2),
    (['-p', 'a:=3', '--params-file', '{all_then_node}'], 2),
    # with no /** section in the file the -p section comes after the node's: it wins
    (['--params-file', '{node_only}', '-p', 'a:=3'], 3),
    # a later value in the same section replaces an earlier one (-p, then the file's /**)
    (['-p', 'b:=3', '--params-file', '{all_then_node}'], 1),
    (['--params-file', '{all_then_node}', '-p', 'b:=3'], 3),
    # sections apply in the order they first appeared: a pattern after the exact name wins
    (['--params-file', '{exact_then_pattern}'], 6),
    (['--params-file', '{pattern_then_exact}'], 2),
    (['--params-file', '{node_only}', '--params-file', '{pattern_then_exact}'], 6),
    (['--params-file', '{pattern_then_exact}', '--params-file', '{node_only}'], 8),
    # a node-prefixed -p is section /NODE: a node of that name in the root namespace only
    (['-p', 'prec:a:=4'], 0),
], ids=lambda v: ' '.join(v) if isinstance(v, list) else str(v))
def test_precedence_of_sections_is_rcls(make, argv, want):
    """Measured on Jazzy's rcl (rclpy 7.1.3) and held by both backends: the effective value
    of ``a`` (``b``: its last case pair) for node /ns1/prec."""
    files = dict(
        all_then_node='/**:\n  ros__parameters: {a: 1, b: 1}\n'
                      '/ns1/prec:\n  ros__parameters: {a: 2}\n',
        node_only='/ns1/prec:\n  ros__parameters: {a: 8}\n',
        exact_then_pattern='/ns1/prec:\n  ros__parameters: {a: 2}\n'
                           '/ns1/*:\n  ros__parameters: {a: 6}\n',
        pattern_then_exact='/ns1/*:\n  ros__parameters: {a: 6}\n'
                           '/ns1/prec:\n  ros__parameters: {a: 2}\n')
    for name, text in files.items():
        (make.tmp / f'{name}.yaml').write_text(text)
    args = [a.format(**{k: make.tmp / f'{k}.yaml' for k in files}) for a in argv]
    node = make('prec', '-r', '__ns:=/ns1', *args)
    name = 'b' if any(a.startswith('b:=') for a in argv) else 'a'
    assert node.declare(name, 0, 'precedence') == want
    node.declare('b' if name == 'a' else 'a', 0, 'the other one')


@pytest.mark.parametrize('how', ['-p', 'section'])
def test_unknown_parameter_names_exit_2(make, capsys, how):
    if how == '-p':
        node = make('conf_unknown', '-p', 'rate_hz:=10.0', '-p', 'rat_hz:=10.0')
    else:
        params = make.tmp / 'params.yaml'
        params.write_text('/conf_unknown:\n  ros__parameters:\n    rate_hz: 10.0\n'
                          '    rat_hz: 10.0\n')
        node = make('conf_unknown', '--params-file', str(params))
    node.declare('rate_hz', 1.0, 'rate')
    exits_2(capsys, node.check_overrides, "'rat_hz'", 'unknown parameter', 'rate_hz')


def test_setting_parameters_at_run_time(make):
    node = make('conf_set')
    node.declare('fixed', 1.0, 'read-only', read_only=True)
    node.declare('gain', 1.0, 'writable', lo=0.0, hi=10.0, read_only=False)
    node.declare('count', 3, 'writable int', lo=1, hi=9, read_only=False)
    cases = [('fixed', 2.0, False, 'read-only'), ('gain', 2.5, True, ''),
             ('gain', 11.0, False, 'out of range'), ('gain', 3, False, 'integers are not floats'),
             ('count', 9, True, ''), ('count', 1.0, False, 'expected int'),
             ('nope', 1.0, False, 'not declared')]
    for name, value, want, needle in cases:
        ok, reason = node.set_parameter(name, value)
        assert ok is want and needle in reason, (name, value, ok, reason)
    assert node.parameters['gain']['value'] == 2.5 and node.parameters['fixed']['value'] == 1.0


# -- names and remapping ----------------------------------------------------------------------
def test_names_namespaces_and_remapping(make):
    node = make('follower', '-r', '__ns:=/uav3', '-r', '__node:=ctl', '-r', 'cmd:=/override/cmd',
                '-r', 'ctl:state:=filtered_state', '-r', 'other:leader:=nothing')
    assert (node.name, node.namespace, node.fqn) == ('ctl', '/uav3', '/uav3/ctl')
    assert node.resolve('command') == '/uav3/command'
    assert node.resolve('/leader_state') == '/leader_state'
    assert node.resolve('~/debug') == '/uav3/ctl/debug'
    assert node.resolve('cmd') == '/override/cmd'
    assert node.resolve('state') == '/uav3/filtered_state'      # node-prefixed rule: this node
    assert node.resolve('leader') == '/uav3/leader'             # another node's rule: not ours
    assert node.publisher('command', HEADER).topic == '/uav3/command'
    assert node.subscription('cmd', HEADER, lambda m: None).topic == '/override/cmd'


def test_root_namespace_and_nested_namespace(make):
    a = make('conf_root')
    assert (a.namespace, a.fqn, a.resolve('x')) == ('/', '/conf_root', '/x')
    b = make('conf_nested', '-r', '__ns:=/team/uav1')
    assert (b.fqn, b.resolve('x')) == ('/team/uav1/conf_nested', '/team/uav1/x')


@pytest.mark.parametrize('topic', ['bad name', '1abc', 'a//b', 'a/'])
def test_invalid_topic_names_raise_value_error(make, topic):
    node = make('conf_badtopic')
    with pytest.raises(ValueError):
        node.resolve(topic)
    with pytest.raises(ValueError):
        node.publisher(topic, HEADER)


@pytest.mark.parametrize('rule, needle', [('__ns:=bad ns', 'namespace'),
                                          ('__node:=bad-name', 'node name')])
def test_invalid_node_name_or_namespace_exits_2(make, capsys, rule, needle):
    exits_2(capsys, lambda: make('conf_badname', '-r', rule), needle)


# -- QoS ---------------------------------------------------------------------------------------
def _spin_until(node, cond, timeout=10.0):
    end = time.monotonic() + timeout
    while not cond() and time.monotonic() < end:
        node_api.spin_once(node, 0.02)
    return cond()


def _spin_for(node, seconds):
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        node_api.spin_once(node, 0.02)


def _stamped(node, sec):
    return node.message_class(HEADER)(stamp=node.stamp(float(sec)), frame_id=f'm{sec}')


@pytest.mark.parametrize('profile', ['latched', 'gathered'])
def test_late_joiner_gets_the_latched_samples(make, profile):
    writers = [make(f'conf_w{k}') for k in range(3)]
    pubs = [w.publisher('/conf/latched', HEADER, profile) for w in writers]
    for k, (w, p) in enumerate(zip(writers, pubs)):
        p.publish(_stamped(w, 10 + k))
        p.publish(_stamped(w, 20 + k))          # keep last 1 per writer: this one stays
    got = []
    late = make('conf_late')
    sub = late.subscription('/conf/latched', HEADER, lambda m: got.append(m.frame_id), profile)
    _spin_until(late, lambda: sub.publisher_count() == 3 and got)
    _spin_for(late, 0.5)
    if profile == 'gathered':                   # every writer's last sample
        assert sorted(got) == ['m20', 'm21', 'm22']
    else:                                       # keyless, reader depth 1: at least the last
        assert got and set(got) <= {'m20', 'm21', 'm22'}


def test_incompatible_qos_delivers_nothing(make):
    """A best-effort (sensor) writer does not match a reliable reader; reliable -> best effort
    does; a volatile writer does not match a transient-local reader."""
    node = make('conf_qos')
    pairs = {('sensor', 'default'): False, ('default', 'sensor'): True,
             ('default', 'latched'): False, ('latched', 'default'): True}
    got = {pair: [] for pair in pairs}
    pubs = {}
    for k, (w, r) in enumerate(pairs):
        topic = f'/conf/qos{k}'
        pubs[(w, r)] = node.publisher(topic, HEADER, w)
        node.subscription(topic, HEADER, lambda m, key=(w, r): got[key].append(m), r)
    end = time.monotonic() + 10
    while time.monotonic() < end and not all(got[p] for p, ok in pairs.items() if ok):
        for p in pubs.values():
            p.publish(_stamped(node, 1))
        _spin_for(node, 0.05)
    for p in pubs.values():
        p.publish(_stamped(node, 1))
    _spin_for(node, 0.3)
    assert {p: bool(v) for p, v in got.items()} == pairs
    assert pubs[('sensor', 'default')].subscription_count() == 0
    assert pubs[('default', 'sensor')].subscription_count() == 1


def test_unknown_qos_profile_is_a_value_error(make):
    node = make('conf_qosname')
    with pytest.raises(ValueError, match='unknown QoS profile'):
        node.publisher('x', HEADER, 'reliable')


# -- timers ------------------------------------------------------------------------------------
def test_timers_fire_in_the_spinning_thread_and_cancel(make):
    node = make('conf_timer')
    fast, slow, threads = [], [], set()
    t_fast = node.timer(0.01, lambda: (fast.append(1), threads.add(threading.get_ident())))
    node.timer(0.05, lambda: slow.append(1))
    _spin_until(node, lambda: len(slow) >= 4, 20)
    # both fire; the 10 ms one at least as often (a starved loop may run both once a spin:
    # how many more is a rate, not asserted)
    assert len(fast) >= len(slow) >= 4
    assert threads == {threading.get_ident()}
    t_fast.cancel()
    _spin_for(node, 0.05)
    n = len(fast)
    _spin_until(node, lambda: len(slow) >= 8, 20)
    assert len(fast) == n


def test_a_quiet_subscription_is_taken_before_the_timer_without_waking(make):
    """``wake=False``: samples waiting on such a subscription do not end a wait (the
    spin_once that returns is the timer's) and are all taken before the timer callback runs,
    so the timer reads the newest. (rclpy's executor, left to itself, returns from the first
    spin_once with one sample taken, and runs a timer due at once before the samples.)"""
    node = make('conf_quiet')
    pub = node.publisher('/conf/quiet', HEADER)
    log = []
    node.subscription('/conf/quiet', HEADER, lambda m: log.append(m.frame_id), wake=False)
    node.timer(0.05, lambda: log.append('tick'))
    _spin_until(node, lambda: pub.subscription_count() == 1)
    while 'tick' not in log:                    # the timer's phase known: just after a tick
        node_api.spin_once(node, 1.0)
    log.clear()
    for k in range(5):                          # same process: in the reader when it returns
        pub.publish(_stamped(node, k))
    node_api.spin_once(node, 5.0)
    assert log == ['m0', 'm1', 'm2', 'm3', 'm4', 'tick'], log


@pytest.mark.parametrize('wake', [True, False])
def test_a_subscription_destroyed_in_its_callback_takes_no_more(make, wake):
    """``destroy_subscription`` from the subscription's own callback: of five samples waiting,
    the callback sees the first only; the publisher then has no subscriber, and later samples
    reach nobody (what a node does with a topic it needs once, e.g. the planner's first
    command of its follower). A second destroy does nothing."""
    node = make('conf_once')
    pub = node.publisher('/conf/once', HEADER)
    got = []

    def once(msg):
        got.append(msg.frame_id)
        node.destroy_subscription(sub)
    sub = node.subscription('/conf/once', HEADER, once, wake=wake)
    node.timer(0.05, lambda: None)              # what takes a wake=False subscription
    assert _spin_until(node, lambda: pub.subscription_count() == 1)
    for k in range(5):
        pub.publish(_stamped(node, k))
    assert _spin_until(node, lambda: got, 5.0)
    assert _spin_until(node, lambda: pub.subscription_count() == 0, 5.0)
    pub.publish(_stamped(node, 9))
    _spin_for(node, 0.3)
    assert got == ['m0'], got
    node.destroy_subscription(sub)


@pytest.mark.parametrize('period', [0.0, -1.0])
def test_timer_period_must_be_positive(make, period):
    node = make('conf_timer_bad')
    with pytest.raises(ValueError, match='period'):
        node.timer(period, lambda: None)


# -- shutdown ----------------------------------------------------------------------------------
def test_request_shutdown_ends_spin_and_destroy_is_idempotent(make):
    node = make('conf_stop')
    ticks = []

    def tick():
        ticks.append(1)
        if len(ticks) == 3:
            node.request_shutdown()
    node.timer(0.01, tick)
    node_api.spin(node)                         # returns, and destroys the node
    assert len(ticks) == 3
    node.destroy()                              # again: nothing happens


def test_destroying_one_node_leaves_the_others_running(make):
    a, b = make('conf_a'), make('conf_b')
    got = []
    pub = a.publisher('/conf/pair', HEADER)
    b.subscription('/conf/pair', HEADER, lambda m: got.append(m))
    c = make('conf_c')
    c.destroy()
    end = time.monotonic() + 10
    while not got and time.monotonic() < end:
        pub.publish(_stamped(a, 1))
        node_api.spin_once(b, 0.05)
    assert got


NODE_SCRIPT = '''
import sys
from zeppelin_swarm.ros import node_api
node = node_api.create_node('conf_signal', sys.argv[1:])
node.timer(0.02, lambda: print('tick', flush=True))
node_api.spin(node)
print('clean exit', flush=True)
'''


@pytest.mark.multiprocess
@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
@pytest.mark.parametrize('backend', BACKENDS)
def test_stop_signals_end_a_node_with_status_0(backend, sig, tmp_path):
    env = dict(os.environ, **_env(DOMAIN + 1), ZEPPELIN_BACKEND=backend)
    log = open(tmp_path / 'node.log', 'w+')
    proc = subprocess.Popen([sys.executable, '-c', NODE_SCRIPT, '--ros-args', '-r', '__ns:=/s'],
                            cwd=ROOT, env=env, stdout=log, stderr=subprocess.STDOUT,
                            start_new_session=True)
    try:
        end = time.monotonic() + 60
        while 'tick' not in (tmp_path / 'node.log').read_text() and time.monotonic() < end:
            assert proc.poll() is None, (tmp_path / 'node.log').read_text()
            time.sleep(0.05)
        proc.send_signal(sig)
        rc = proc.wait(30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    out = (tmp_path / 'node.log').read_text()
    assert rc == 0 and 'clean exit' in out and 'Traceback' not in out, out


# -- messages ----------------------------------------------------------------------------------
def test_message_classes_defaults_and_stamps(make):
    node = make('conf_msgs')
    msg = node.message_class(HEADER)()
    assert (msg.frame_id, msg.stamp.sec, msg.stamp.nanosec) == ('', 0, 0)
    st = node.stamp(1_700_000_000.25)
    assert (st.sec, st.nanosec) == (1_700_000_000, 250_000_000)
    q = node.message_class('geometry_msgs/msg/Quaternion')()
    assert (q.x, q.y, q.z, q.w) == (0.0, 0.0, 0.0, 1.0)
    assert abs(node.now() - time.time()) < 5.0
