"""``zeppelin-swarm topic list|echo|hz`` against live nodes (ROS_DOMAIN_ID 18), and the YAML
that ``echo`` prints."""
import signal
import subprocess
import sys
import time

import pytest
import yaml

pytest.importorskip('cyclonedds')

from zeppelin_swarm.ros import discovery, idl, msgdefs, node_api, topic_cli  # noqa: E402

DOMAIN = 18


def test_yaml_is_the_message_field_by_field():
    Seg = idl.struct_class('zeppelin_swarm_msgs/msg/JerkSegment')
    Ref = idl.struct_class('zeppelin_swarm_msgs/msg/Reference')
    Header = idl.struct_class('std_msgs/msg/Header')
    Time = idl.struct_class('builtin_interfaces/msg/Time')
    msg = Ref(header=Header(stamp=Time(sec=3, nanosec=4), frame_id='world'), agent_id=2, mode=1,
              formation="sq: 'a'", offset=[0.5, -1e-9], segments=[Seg(duration=0.25, jerk=[1.0, 2.0])],
              start=[])
    text = topic_cli.to_yaml(msg, 'zeppelin_swarm_msgs/msg/Reference')
    data = yaml.safe_load(text)
    assert list(data) == ['header', 'agent_id', 'cycle', 'mode', 'formation', 'offset',
                          'start_time', 'start', 'segments']
    assert data['header'] == {'stamp': {'sec': 3, 'nanosec': 4}, 'frame_id': 'world'}
    assert data['formation'] == "sq: 'a'" and data['offset'] == [0.5, -1e-9]
    assert data['segments'] == [{'duration': 0.25, 'jerk': [1.0, 2.0]}] and data['start'] == []


def test_type_and_qos_choice():
    for name in ('std_msgs/msg/Header', 'zeppelin_swarm_msgs/msg/AgentState'):
        assert msgdefs.ros_type_of_dds(idl.dds_type_name(name)) == name
    assert msgdefs.ros_type_of_dds('org::eclipse::cyclonedds::builtin::DCPSPublication') is None

    class W:
        def __init__(self, reliable, tl):
            self.reliable, self.transient_local = reliable, tl
    assert topic_cli.choose_qos([W(True, True)]) == 'latched'
    assert topic_cli.choose_qos([W(True, False), W(True, True)]) == 'default'
    assert topic_cli.choose_qos([W(False, False), W(True, False)]) == 'sensor'


@pytest.mark.multiprocess
def test_list_echo_hz_against_a_live_publisher(monkeypatch):
    env = discovery.localhost_env(DOMAIN)
    env['ZEPPELIN_BACKEND'] = 'dds'
    for k in ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE', 'ZEPPELIN_BACKEND'):
        monkeypatch.setenv(k, env[k])
    node = node_api.create_node('source', ['--ros-args', '-r', '__ns:=/uav7'])
    State = node.message_class('zeppelin_swarm_msgs/msg/AgentState')
    pub = node.publisher('state', 'zeppelin_swarm_msgs/msg/AgentState', 'sensor')
    k = [0]

    def tick():
        k[0] += 1
        pub.publish(State(agent_id=7, state=[float(k[0]), 0.5], stale=False))
    node.timer(0.02, tick)

    def run(*args):
        proc = subprocess.Popen([sys.executable, '-m', 'zeppelin_swarm.cli', 'topic', *args],
                                env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                text=True, stdin=subprocess.DEVNULL, start_new_session=True)
        deadline = time.monotonic() + 60
        while proc.poll() is None and time.monotonic() < deadline:
            node_api.spin_once(node, 0.02)          # keep publishing while the tool runs
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=15)
        assert proc.returncode == 0, err
        return out

    try:
        listing = run('list', '-t')
        assert '/uav7/state [zeppelin_swarm_msgs/msg/AgentState]' in listing.splitlines()
        docs = [d for d in yaml.safe_load_all(run('echo', '/uav7/state', '-n', '3')) if d]
        assert len(docs) == 3
        assert all(d['agent_id'] == 7 and d['state'][1] == 0.5 for d in docs)
        firsts = [d['state'][0] for d in docs]
        assert firsts == sorted(firsts) and len(set(firsts)) == 3
        hz = run('hz', '/uav7/state', '-n', '2')
        rates = [float(ln.split(':')[1]) for ln in hz.splitlines() if ln.startswith('average rate')]
        assert len(rates) == 2 and all(r > 0 for r in rates)
    finally:
        node.destroy()
