"""Node start-up: bad parameters and scenarios end in one line and exit 2; the leader's w(t)."""
import subprocess
import sys

import numpy as np
import pytest
import scipy.linalg as sla

from procs import ROOT, node_env

SCENARIO = ROOT / 'config' / 'scenarios' / 'hetero4.yaml'
UAV = ROOT / 'config' / 'scenarios' / 'uav_chain.yaml'


def run_node(node, *ros_args):
    return subprocess.run([sys.executable, '-m', f'zeppelin_swarm.nodes.{node}', '--ros-args',
                           *ros_args], env=node_env(40), cwd=ROOT, capture_output=True, text=True,
                          timeout=60, stdin=subprocess.DEVNULL)


@pytest.mark.parametrize('node, args, says', [
    ('follower', ['-p', 'scenario:=/no/such.yaml', '-p', 'agent_id:=1'], '/no/such.yaml'),
    ('plant', ['-p', f'scenario:={SCENARIO}', '-p', 'agent_id:=9'],
     'agent_id: 9 is not a follower'),
    ('follower', ['-p', f'scenario:={SCENARIO}'], 'agent_id: not set'),
    ('follower', ['-r', '__ns:=/uav1', '-p', f'scenario:={SCENARIO}', '-p', 'rate_hz:=0.0'],
     'rate_hz'),
    ('leader', ['-p', f'scenario:={SCENARIO}', '-p', 'jerk_segments:=[1.0, 0.5]'],
     'not the UAV model'),
])
def test_bad_start_exits_2_with_one_line(node, args, says):
    res = run_node(node, *args)
    assert res.returncode == 2, res.stderr
    errors = [ln for ln in res.stderr.splitlines() if 'error' in ln.lower()]
    assert len(errors) == 1 and says in errors[0], res.stderr
    assert 'Traceback' not in res.stderr


@pytest.fixture
def leader_of(monkeypatch):
    """A Leader object on a DDS node that is never spun (its timer never fires)."""
    monkeypatch.setenv('ROS_DOMAIN_ID', '41')
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    monkeypatch.setenv('ZEPPELIN_BACKEND', 'dds')
    from zeppelin_swarm.nodes.leader import Leader
    from zeppelin_swarm.ros import node_api
    nodes = []

    def make(*params):
        node = node_api.create_node('leader', ['--ros-args', *sum((['-p', p] for p in params), [])])
        nodes.append(node)
        return Leader(node)
    yield make
    for node in nodes:
        node.destroy()


def test_leader_state_is_the_flow_of_1(leader_of):
    leader = leader_of(f'scenario:={SCENARIO}', 'epoch:=1000.0')
    for t in (1000.0, 1000.013, 1003.7, 1003.705, 1010.0):
        assert np.allclose(leader.state(t), sla.expm(leader.S * (t - 1000.0)) @ leader.w0,
                           atol=1e-9)


def test_leader_jerk_segments_follow_18(leader_of):
    # uav_chain: one axis, w = [p, v, a, j], w0 = [0, 0.5, 0, 0]
    leader = leader_of(f'scenario:={UAV}', 'epoch:=500.0', 'jerk_segments:=[1.0, 0.5, 2.0, -0.25]')
    p, v, a, j = leader.state(502.0)              # 1 s at j = 0.5, then 1 s at j = -0.25
    a1, v1, p1 = 0.5, 0.5 + 0.25, 0.5 + 0.5 / 6
    assert j == -0.25 and np.isclose(a, a1 - 0.25)
    assert np.isclose(v, v1 + a1 - 0.125) and np.isclose(p, p1 + v1 + a1 / 2 - 0.25 / 6)
    assert leader.state(510.0)[3] == 0.0          # zero jerk after the last segment
