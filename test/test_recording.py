"""MCAP recording: what the recorder writes is what was published, in the form ``ros2 bag`` uses.

The test side publishes with the node API on its own ROS_DOMAIN_ID (90..99); the recorder runs in
the test process (``Recorder.start/stop``) or as ``zeppelin-swarm record`` in its own process;
the file is read back with mcap_ros2's reader, which decodes only with the schema text written.
"""
from dataclasses import dataclass
import subprocess
import warnings

import pytest
import yaml

pytest.importorskip('cyclonedds')
pytest.importorskip('mcap_ros2')

from cyclonedds.idl import IdlStruct  # noqa: E402
from cyclonedds.pub import DataWriter  # noqa: E402
from cyclonedds.topic import Topic  # noqa: E402
from cyclonedds.util import duration  # noqa: E402
from mcap.reader import make_reader  # noqa: E402

from zeppelin_swarm import processes  # noqa: E402
from zeppelin_swarm.ros import convert, msgdefs  # noqa: E402
from zeppelin_swarm.ros.qos import QosProfile  # noqa: E402
from zeppelin_swarm.ros.recording import Recorder, full_definition  # noqa: E402
from zeppelin_swarm.ros.topics import SCENARIO_ATTACHMENT  # noqa: E402
from zeppelin_swarm.ros.typehash import type_hash  # noqa: E402

from procs import ROOT, Probe, node_env, wait_until  # noqa: E402

with warnings.catch_warnings():
    warnings.simplefilter('ignore', DeprecationWarning)   # the module warns about itself
    from mcap_ros2.reader import read_ros2_messages  # noqa: E402

STATE = 'zeppelin_swarm_msgs/msg/AgentState'
REF = 'zeppelin_swarm_msgs/msg/Reference'
POSE = 'geometry_msgs/msg/PoseStamped'
MARKERS = 'visualization_msgs/msg/MarkerArray'
SEP = '\n' + '=' * 80 + '\n'
# reliable and volatile like 'default', but deep enough that a burst of samples stays in the
# writer's history until acknowledged (keep-last 10 may drop one on a loaded machine)
BURST = QosProfile('burst', reliable=True, transient_local=False, depth=100)


def _short(type_name):
    return '/'.join(msgdefs.split_type_name(type_name))


@pytest.mark.parametrize('type_name', [STATE, REF, MARKERS, 'nav_msgs/msg/Path'])
def test_schema_text_is_the_msg_files_with_every_dependency_once(type_name):
    blocks = full_definition(type_name).split(SEP)
    assert blocks[0] == msgdefs.find_msg_file(type_name).read_text()
    names = []
    for block in blocks[1:]:
        head, body = block.split('\n', 1)
        assert head.startswith('MSG: ')
        names.append(head[5:])
        assert body == msgdefs.find_msg_file(names[-1]).read_text()
    assert sorted(names) == sorted({_short(d) for d in msgdefs.dependencies(type_name)})
    assert len(names) == len(set(names))
    # depth first: each definition follows (not necessarily at once) one that names it
    for k, name in enumerate(names):
        before = [type_name] + names[:k]
        assert any(name in {_short(f.type.base) for f in msgdefs.load_spec(b).fields
                            if not f.type.is_primitive} for b in before)


@dataclass
class _Odd(IdlStruct, typename='odd_pkg::msg::dds_::Odd_'):
    x: int


def _offer(channel):
    (offer,) = yaml.safe_load(channel.metadata['offered_qos_profiles'])
    return offer


def test_recorder_in_process_records_exactly_what_was_published(tmp_path):
    probe, recorders = Probe(93), []
    try:
        node = probe.node
        Marker, MarkerArray = (node.message_class(f'visualization_msgs/msg/{n}')
                               for n in ('Marker', 'MarkerArray'))
        markers = probe.publisher('/uav2/markers', MARKERS, 'latched')
        latched = MarkerArray(markers=[Marker(ns='slots', id=k, type=Marker.SPHERE,
                                              action=Marker.ADD) for k in range(3)])
        markers.publish(latched)                          # before the recorder exists
        state = probe.publisher('/uav1/state', STATE, BURST)
        ref = probe.publisher('/uav1/reference', REF, 'default')
        pose = probe.publisher('/uav1/pose', POSE, 'sensor')
        ignored = probe.publisher('/other/state', STATE, 'default')
        odd = DataWriter(node._ctx.participant, Topic(node._ctx.participant, 'rt/uav3/odd', _Odd))

        path = tmp_path / 'run.mcap'
        rec = Recorder(path, ['/uav*/*']).start()
        recorders.append(rec)
        wait_until(lambda: all(p.subscription_count() for p in (state, ref, pose, markers)), 20,
                   'the recorder to subscribe to the /uav* topics')
        State, Ref, Seg = (node.message_class(t) for t in
                           (STATE, REF, 'zeppelin_swarm_msgs/msg/JerkSegment'))
        Pose = node.message_class(POSE)
        sent_states, sent_refs = [], []
        t0 = 1.7e9
        for k in range(20):
            msg = convert.agent_state_msg(State, convert.header(node, t0 + 0.01 * k), 1,
                                          [k, 0.5, -k, 2.0], [0.1 * k, 0.0], [k, 0.5])
            state.publish(msg)
            sent_states.append(msg)
        for k in range(4):
            msg = Ref(header=convert.header(node, t0 + 0.25 * k), agent_id=1, cycle=k,
                      mode=Ref.MODE_TRANSITION, formation='square', offset=[0.3, -0.3],
                      start_time=node.stamp(t0 + 0.25 * k), start=[float(k)] * 8,
                      segments=[Seg(duration=0.5, jerk=[1.0, -k]), Seg(duration=1.5, jerk=[0.0, 2.0])])
            ref.publish(msg)
            sent_refs.append(msg)
        for k in range(10):
            pose.publish(Pose(header=convert.header(node, t0 + k)))
        ignored.publish(sent_states[0])
        odd.write(_Odd(x=1))
        wait_until(lambda: rec.counts.get('/uav1/state') == 20 and rec.counts.get('/uav1/reference')
                   == 4 and rec.counts.get('/uav2/markers') == 1, 20, 'the recorder to take them')
    finally:
        summary = [r.stop() for r in recorders]
        probe.close()
    (summary,) = summary

    assert summary['topics']['/uav1/state'] == {'type': STATE, 'count': 20}
    assert '/other/state' not in summary['topics']
    assert 'odd_pkg::msg::dds_::Odd_' in summary['skipped']['/uav3/odd']

    got = {}
    for m in read_ros2_messages(str(path)):
        got.setdefault(m.channel.topic, []).append(m)
    assert set(got) <= {'/uav1/state', '/uav1/reference', '/uav1/pose', '/uav2/markers'}
    for sent, rec_ in zip(sent_states, got['/uav1/state'], strict=True):
        r = rec_.ros_msg
        assert (r.agent_id, list(r.state), list(r.actuator), list(r.output), r.stale) == \
            (sent.agent_id, sent.state, sent.actuator, sent.output, sent.stale)
        stamp_ns = sent.header.stamp.sec * 10**9 + sent.header.stamp.nanosec
        assert rec_.publish_time_ns == stamp_ns
        assert r.header.frame_id == 'world'
    for sent, rec_ in zip(sent_refs, got['/uav1/reference'], strict=True):
        r = rec_.ros_msg
        assert (r.cycle, r.mode, r.formation, list(r.offset), list(r.start)) == \
            (sent.cycle, sent.mode, sent.formation, sent.offset, sent.start)
        assert [(s.duration, list(s.jerk)) for s in r.segments] == \
            [(s.duration, s.jerk) for s in sent.segments]
    assert [mk.id for mk in got['/uav2/markers'][0].ros_msg.markers] == [0, 1, 2]
    poses = [m.ros_msg.header.stamp.sec for m in got.get('/uav1/pose', [])]
    assert poses == sorted(poses) and set(poses) <= {int(t0) + k for k in range(10)}

    with open(path, 'rb') as f:
        reader = make_reader(f)
        assert reader.get_header().profile == 'ros2'
        s = reader.get_summary()
        channels = {c.topic: c for c in s.channels.values()}
        for topic, ch in channels.items():
            schema = s.schemas[ch.schema_id]
            assert (ch.message_encoding, schema.encoding) == ('cdr', 'ros2msg')
            assert schema.data.decode() == full_definition(schema.name)
            assert ch.metadata['topic_type_hash'] == type_hash(schema.name)
        assert (_offer(channels['/uav1/state'])['reliability'],
                _offer(channels['/uav1/pose'])['reliability'],
                _offer(channels['/uav2/markers'])['durability'],
                _offer(channels['/uav1/state'])['durability']) == (1, 2, 1, 2)
        (meta,) = [m for m in reader.iter_metadata() if m.name == 'rosbag2']
        bag = yaml.safe_load(meta.metadata['serialized_metadata'])
        assert bag['storage_identifier'] == 'mcap' and bag['ros_distro'] == 'jazzy'
        assert {t['topic_metadata']['name']: t['message_count']
                for t in bag['topics_with_message_count']} == \
            {n: t['count'] for n, t in summary['topics'].items()}
        assert bag['message_count'] == s.statistics.message_count == summary['messages']


def test_recorder_picks_up_late_publishers_and_weakens_its_qos_to_their_offers(tmp_path):
    """rosbag2's rule: reliable only while every offer is; a later best-effort publisher makes the
    reader re-subscribe best effort, and a writer that left drops out of the offers."""
    probe, recorders = Probe(96), []
    try:
        State = probe.node.message_class(STATE)
        rec = Recorder(tmp_path / 'late.mcap', ['/uav1/state']).start()
        recorders.append(rec)
        first = probe.publisher('/uav1/state', STATE, 'default')         # reliable
        wait_until(lambda: first.subscription_count() and rec.topics['/uav1/state'].qos ==
                   (True, False), 20, 'the recorder to subscribe reliably')
        first.publish(State(agent_id=1))
        wait_until(lambda: rec.counts.get('/uav1/state') == 1, 20, 'the first sample')
        late = probe.publisher('/uav1/state', STATE, 'sensor')           # best effort, later
        wait_until(lambda: rec.topics['/uav1/state'].qos == (False, False) and
                   late.subscription_count(), 20, 'the recorder to re-subscribe best effort')
        assert sorted(o.reliable for o in rec.topics['/uav1/state'].offers.values()) == \
            [False, True]
        late.publish(State(agent_id=2))
        wait_until(lambda: rec.counts.get('/uav1/state') == 2, 20, 'the late sample')
        late._writer.__del__()                    # the node API has no destroy_publisher
        wait_until(lambda: len(rec.topics['/uav1/state'].offers) == 1, 20,
                   'the departed writer to leave the offers')
    finally:
        summary = [r.stop() for r in recorders]
        probe.close()
    assert summary[0]['topics']['/uav1/state'] == {'type': STATE, 'count': 2}
    assert [m.ros_msg.agent_id for m in read_ros2_messages(str(tmp_path / 'late.mcap'))] == [1, 2]


def _record_cmd(*args):
    return processes.module_command('zeppelin_swarm.cli', 'record', *args)


@pytest.mark.multiprocess
def test_record_command_in_its_own_process_stops_on_sigint(tmp_path):
    path = tmp_path / 'cmd.mcap'
    log = tmp_path / 'record.log'
    with open(log, 'wb') as out:
        proc = processes.start(_record_cmd('-o', str(path), '/uav1/state'), node_env(94), out,
                               cwd=ROOT)
    probe = Probe(94)
    try:
        State = probe.node.message_class(STATE)
        pub = probe.publisher('/uav1/state', STATE, BURST)
        other = probe.publisher('/uav1/command', 'zeppelin_swarm_msgs/msg/InputCommand')
        wait_until(lambda: pub.subscription_count() >= 1 or proc.poll() is not None, 30,
                   'the record command to subscribe')
        assert proc.poll() is None, log.read_text()
        for k in range(30):
            pub.publish(State(header=convert.header(probe.node, 1.7e9 + k), agent_id=7,
                              state=[float(k)]))
        assert pub._writer.wait_for_acks(duration(seconds=10))   # all in the recorder's reader
        assert other.subscription_count() == 0                   # not asked for
    finally:
        probe.close()
        rc = processes.stop(proc, timeout=20)
    text = log.read_text()
    assert rc == 0, text
    assert '30 messages on 1 topics' in text and '/uav1/state' in text
    msgs = list(read_ros2_messages(str(path)))
    assert [m.ros_msg.state[0] for m in msgs] == [float(k) for k in range(30)]
    assert all(m.ros_msg.agent_id == 7 for m in msgs)


def test_record_to_a_bad_path_is_one_line_and_exit_2(tmp_path):
    bad = tmp_path / 'no' / 'such' / 'dir' / 'x.mcap'
    res = subprocess.run(_record_cmd('-o', str(bad), '--duration', '1'), env=node_env(95),
                         cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and str(bad) in lines[0] and 'cannot write' in lines[0], res.stderr
    assert not bad.exists()


def test_record_duration_must_be_positive():
    res = subprocess.run(_record_cmd('--duration', '0'), env=node_env(95), cwd=ROOT,
                         capture_output=True, text=True, timeout=60)
    assert res.returncode == 2 and '--duration' in res.stderr


def test_record_scenario_is_the_attachment_plot_reads(tmp_path):
    """``--scenario FILE`` stores FILE's bytes as ``scenario.yaml`` (what ``plot`` looks
    for, whatever FILE is called); an unreadable one is one line naming the flag, exit 2."""
    scenario = ROOT / 'config' / 'scenarios' / 'paper_scenario2.yaml'
    path = tmp_path / 'sc.mcap'
    res = subprocess.run(_record_cmd('-o', str(path), '--duration', '0.5', '--scenario',
                                     str(scenario), '/uav1/state'), env=node_env(96), cwd=ROOT,
                         capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    with open(path, 'rb') as f:
        attached = {a.name: a.data for a in make_reader(f).iter_attachments()}
    assert attached == {SCENARIO_ATTACHMENT: scenario.read_bytes()}
    missing = tmp_path / 'nope.yaml'
    res = subprocess.run(_record_cmd('-o', str(tmp_path / 'x.mcap'), '--duration', '0.5',
                                     '--scenario', str(missing)), env=node_env(96), cwd=ROOT,
                         capture_output=True, text=True, timeout=60)
    lines = res.stderr.strip().splitlines()
    assert res.returncode == 2 and len(lines) == 1, res.stderr
    assert '--scenario' in lines[0] and str(missing) in lines[0]
