"""Services between the DDS backend and a real ROS 2 Jazzy (rclpy, the ros2 CLI,
rmw_cyclonedds_cpp) on loopback: ``ros2 service list -t`` / ``call`` / ``node info`` against a
DDS-backend service, and the DDS backend's client calling an rclpy service. Marked ``jazzy``;
skipped, saying why, where no Jazzy is built (``ZEPPELIN_JAZZY``, default /root/ros2_jazzy, with
``env.sh``). ``zeppelin_swarm_msgs`` is built with colcon into a scratch workspace outside the
repository (``ZEPPELIN_JAZZY_MSGS_WS``, default /tmp/zeppelin_swarm_msgs_ws; not test_jazzy.py's
``ZEPPELIN_JAZZY_WS``, a workspace of another layout) once. Domains 134..136.
"""
import os
import shlex
import subprocess
import sys
import time
from pathlib import Path

import pytest

from procs import ROOT

from zeppelin_swarm import processes
from zeppelin_swarm.processes import node_env

JAZZY = Path(os.environ.get('ZEPPELIN_JAZZY', '/root/ros2_jazzy'))
WS = Path(os.environ.get('ZEPPELIN_JAZZY_MSGS_WS', '/tmp/zeppelin_swarm_msgs_ws'))
URI = f'file://{JAZZY}/interop/cyclonedds_lo.xml'

pytestmark = [pytest.mark.jazzy, pytest.mark.multiprocess]


def _clean_env():
    """This process's environment without the ROS, Cyclone, project and Python settings, for a
    shell that sources the Jazzy environment itself."""
    return {k: v for k, v in os.environ.items()
            if not k.startswith(('ROS_', 'CYCLONEDDS', 'ZEPPELIN_', 'PYTHON', 'VIRTUAL_ENV',
                                 'AMENT', 'COLCON'))}


def _jazzy_process(line, log):
    """``line`` in a bash that has sourced the Jazzy environment, its own session, output to
    ``log``."""
    return subprocess.Popen(['bash', '-c', f'source {JAZZY}/env.sh >/dev/null && {line}'],
                            stdout=log.open('wb'), stderr=subprocess.STDOUT,
                            start_new_session=True, env=_clean_env())


def _ros(cmd, domain, timeout=120, check=True):
    """Run ``cmd`` (a shell line) in the Jazzy environment with the messages workspace."""
    setup = WS / 'install' / 'setup.bash'
    line = (f'source {JAZZY}/env.sh >/dev/null && '
            + (f'source {setup} >/dev/null && ' if setup.exists() else '')
            + f'export ROS_DOMAIN_ID={domain} CYCLONEDDS_URI={URI} '
            'RMW_IMPLEMENTATION=rmw_cyclonedds_cpp && ' + cmd)
    out = subprocess.run(['bash', '-c', line], capture_output=True, text=True, timeout=timeout,
                         env=_clean_env())
    if check:
        assert out.returncode == 0, f'{cmd}: {out.returncode}\n{out.stdout}\n{out.stderr}'
    return out


def _same_tree(a, b):
    """Whether directories ``a`` and ``b`` hold the same files with the same bytes."""
    def files(root):
        return {p.relative_to(root): p.read_bytes() for p in root.rglob('*') if p.is_file()}
    return a.is_dir() and files(a) == files(b)


@pytest.fixture(scope='module')
def jazzy():
    if not (JAZZY / 'env.sh').exists():
        pytest.skip(f'no ROS 2 Jazzy at {JAZZY} (env.sh missing; set ZEPPELIN_JAZZY)')
    if _ros('python3 -c "import rclpy"', 0, check=False).returncode != 0:
        pytest.skip(f'rclpy does not import in {JAZZY}/env.sh')
    src = WS / 'src' / 'zeppelin_swarm_msgs'
    if not (WS / 'install' / 'setup.bash').exists() or not _same_tree(src, ROOT / 'msg_defs'):
        # (re)built when missing or when the interfaces changed since (a stale build keeps
        # the old type hashes: LeaderProposal's new fields failed the hash test that way)
        subprocess.run(['rm', '-rf', str(WS / 'build'), str(WS / 'install')], check=True)
        src.parent.mkdir(parents=True, exist_ok=True)
        subprocess.run(['rm', '-rf', str(src)], check=True)
        subprocess.run(['cp', '-r', str(ROOT / 'msg_defs'), str(src)], check=True)
        _ros(f'cd {WS} && colcon build --packages-select zeppelin_swarm_msgs', 0, timeout=1200)
    return True


def _env(domain):
    env = node_env(domain)
    env['CYCLONEDDS_URI'] = URI
    return env


def test_ros2_cli_lists_and_calls_a_dds_backend_service(jazzy, tmp_path):
    domain = 134
    log = tmp_path / 'peer.log'
    peer = processes.start([sys.executable, str(ROOT / 'test' / 'service_peer.py'),
                            '--ros-args', '-r', '__ns:=/t'], _env(domain), log.open('wb'),
                           cwd=ROOT)
    try:
        deadline = time.monotonic() + 60
        while 'serving' not in log.read_text():
            assert peer.poll() is None and time.monotonic() < deadline, log.read_text()
            time.sleep(0.05)
        out = _ros('ros2 service list -t --no-daemon', domain).stdout
        assert '/t/takeoff [zeppelin_swarm_msgs/srv/Takeoff]' in out, out
        assert '/t/trigger [std_srvs/srv/Trigger]' in out, out
        out = _ros('ros2 service call /t/trigger std_srvs/srv/Trigger', domain).stdout
        assert "success=True, message='trigger #1'" in out, out
        out = _ros('ros2 service call /t/takeoff zeppelin_swarm_msgs/srv/Takeoff '
                   + shlex.quote('{height: -1.0, duration: 2.0, agent_mask: 3}'), domain).stdout
        assert "success=False, message='height must be > 0 m, got -1'" in out, out
        out = _ros('ros2 service call /t/takeoff zeppelin_swarm_msgs/srv/Takeoff '
                   + shlex.quote('{height: 1.5}'), domain).stdout
        assert "success=True, message='climbing to 1.5 m'" in out, out
        out = _ros('ros2 node info /t/peer --no-daemon', domain).stdout
        services = out.split('Service Servers:')[1].split('Service Clients:')[0]
        assert '/t/takeoff: zeppelin_swarm_msgs/srv/Takeoff' in services, out
        assert '/t/trigger: std_srvs/srv/Trigger' in services, out
    finally:
        rc = processes.stop(peer, timeout=15)
    assert rc == 0, log.read_text()


RCLPY_SERVICE = '''
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from std_srvs.srv import Trigger
rclpy.init()
node = Node("rclpy_srv")
count = [0]
def cb(req, resp):
    count[0] += 1
    resp.success, resp.message = True, f"rclpy trigger #{count[0]}"
    return resp
node.create_service(Trigger, "/j/trigger", cb)
print("serving", flush=True)
try:
    rclpy.spin(node)
except (KeyboardInterrupt, ExternalShutdownException):
    pass        # SIGINT: rclpy's handler shuts the context down, spin ends either way
except Exception:   # noqa: BLE001
    # the SIGINT's shutdown between the executor's check of the context and its next wait set
    # raises RCLError ("the given context is not valid"; seen once in a fresh-clone run,
    # 2026-12-24): the stop asked for (the backend's spin treats it so too)
    if rclpy.ok():
        raise
'''


def test_dds_client_calls_an_rclpy_service(jazzy, tmp_path, monkeypatch):
    domain = 135
    script = tmp_path / 'rclpy_srv.py'
    script.write_text(RCLPY_SERVICE)
    log = tmp_path / 'rclpy.log'
    server = _jazzy_process(f'export ROS_DOMAIN_ID={domain} CYCLONEDDS_URI={URI} '
                            f'RMW_IMPLEMENTATION=rmw_cyclonedds_cpp && exec python3 {script}', log)
    try:
        for k, v in _env(domain).items():
            monkeypatch.setenv(k, v)
        from zeppelin_swarm.ros import node_api
        node = node_api.create_node('dds_caller', ['--ros-args'])
        try:
            cli = node.client('/j/trigger', 'std_srvs/srv/Trigger')
            assert cli.wait_for_service(60), log.read_text()
            for k in range(1, 6):
                reply = cli.call(cli.Request(), timeout_s=10)
                assert reply.success and reply.message == f'rclpy trigger #{k}', reply
        finally:
            node.destroy()
    finally:
        processes.stop(server, timeout=15)
    assert 'Traceback' not in log.read_text() and 'failed to send response' not in \
        log.read_text(), log.read_text()


def test_rosidl_hashes_of_our_interfaces_equal_ours(jazzy):
    """Every zeppelin_swarm_msgs message and service half: the hash rosidl generated (in the
    scratch workspace's share/*/*.json) is the one the DDS backend puts in USER_DATA."""
    import json
    from zeppelin_swarm.ros.typehash import type_hash
    share = WS / 'install' / 'zeppelin_swarm_msgs' / 'share' / 'zeppelin_swarm_msgs'
    checked = 0
    for path in sorted(share.glob('*/*.json')):
        for entry in json.loads(path.read_text())['type_hashes']:
            name = entry['type_name']
            if name.startswith('zeppelin_swarm_msgs/') and (
                    '/msg/' in name or name.endswith(('_Request', '_Response'))):
                assert type_hash(name) == entry['hash_string'], name
                checked += 1
    assert checked >= 17          # 11 messages, 3 services x 2 halves


def _rclpy_peer(domain, log, *args):
    """test/service_peer.py on the node API's rclpy backend, in the Jazzy environment."""
    return _jazzy_process(
        f'source {WS / "install" / "setup.bash"} >/dev/null && export ROS_DOMAIN_ID={domain} '
        f'CYCLONEDDS_URI={URI} ZEPPELIN_BACKEND=rclpy PYTHONPATH={ROOT}:$PYTHONPATH '
        f'PYTHONUNBUFFERED=1 && exec python3 {ROOT / "test" / "service_peer.py"} '
        + ' '.join(map(shlex.quote, args)), log)


def test_node_api_rclpy_backend_serves_and_calls(jazzy, tmp_path, monkeypatch):
    """The node API's rclpy backend: its service answers our DDS client and the ros2 CLI; its
    client calls a DDS-backend service."""
    domain = 136
    log = tmp_path / 'rclpy_peer.log'
    server = _rclpy_peer(domain, log, '--ros-args', '-r', '__ns:=/t')
    try:
        for k, v in _env(domain).items():
            monkeypatch.setenv(k, v)
        from zeppelin_swarm.ros import node_api
        node = node_api.create_node('dds_side', ['--ros-args'])
        try:
            cli = node.client('/t/takeoff', 'zeppelin_swarm_msgs/srv/Takeoff')
            assert cli.wait_for_service(60), log.read_text()
            bad = cli.call(cli.Request(height=-2.0), timeout_s=10)
            assert not bad.success and bad.message == 'height must be > 0 m, got -2', bad
            assert cli.call(cli.Request(height=2.0), timeout_s=10).success
            out = _ros('ros2 service call /t/trigger std_srvs/srv/Trigger', domain).stdout
            assert "success=True, message='trigger #1'" in out, out

            def serve(req, resp):
                resp.success, resp.message = True, 'from the DDS backend'
                return resp
            node.service('/d/trigger', 'std_srvs/srv/Trigger', serve)
            caller_log = tmp_path / 'rclpy_caller.log'
            caller = _rclpy_peer(domain, caller_log, 'call:/d/trigger', '--ros-args')
            deadline = time.monotonic() + 60
            while caller.poll() is None:
                assert time.monotonic() < deadline, caller_log.read_text()
                node_api.spin_once(node, 0.05)
            assert caller.returncode == 0, caller_log.read_text()
            assert caller_log.read_text().count('reply: True from the DDS backend') == 3, \
                caller_log.read_text()
        finally:
            node.destroy()
    finally:
        processes.stop(server, timeout=15)
    text = log.read_text()
    assert 'serving (rclpy)' in text and 'Traceback' not in text, text
