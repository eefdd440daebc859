"""``zeppelin-swarm mission FILE --record F.mcap``: the in-process flight written as a
multi-process flight records it, so the recording's one reader (``plot``, ``read_recording``)
gives back the flight the simulator flew, and ``ros2 bag``-style readers find a complete bag.

(That its topics, types, schemas, type hashes and QoS offers are those of a recording of the
nodes is asserted in ``test_swarm.test_flight_agrees_with_the_simulator``, beside a real
multi-process flight; that ``ros2 bag`` of a real Jazzy reads it, in ``test_jazzy``.)
"""
import json
import subprocess
import sys
import warnings

import numpy as np
import pytest
import yaml

pytest.importorskip('cyclonedds')
pytest.importorskip('mcap_ros2')

from mcap.reader import make_reader  # noqa: E402

from zeppelin_swarm.ros import convert  # noqa: E402
from zeppelin_swarm.ros.cdr import codec, sample_bytes  # noqa: E402
from zeppelin_swarm.ros.idl import struct_class  # noqa: E402
from zeppelin_swarm.ros.recording import Recorder  # noqa: E402
from zeppelin_swarm.ros.topics import SCENARIO_ATTACHMENT, TYPES  # noqa: E402
from zeppelin_swarm.scenario.mission import load_mission  # noqa: E402
from zeppelin_swarm.sim.mission import MissionSim  # noqa: E402
from zeppelin_swarm.tools.flight_bag import FlightBag  # noqa: E402
from zeppelin_swarm.tools.replay import read_recording  # noqa: E402

from procs import ROOT, Probe, wait_until  # noqa: E402

with warnings.catch_warnings():
    warnings.simplefilter('ignore', DeprecationWarning)   # the module warns about itself
    from mcap_ros2.reader import read_ros2_messages  # noqa: E402

SC1 = ROOT / 'config' / 'scenarios' / 'paper_scenario1.yaml'
EPOCH = 1.8e9


def _cli(*args, cwd):
    return subprocess.run([sys.executable, '-m', 'zeppelin_swarm.cli', *map(str, args)],
                          cwd=cwd, capture_output=True, text=True, timeout=300)


def _same(a, b, path=''):
    """Equal, floats to 1e-6 (the recording's stamps are whole nanoseconds after an epoch of
    ~1.8e9 s: its times carry ~1e-7 s of rounding)."""
    if isinstance(a, dict):
        assert isinstance(b, dict) and a.keys() == b.keys(), (path, a, b)
        for k in a:
            _same(a[k], b[k], f'{path}.{k}')
    elif isinstance(a, (list, tuple)):
        assert isinstance(b, (list, tuple)) and len(a) == len(b), (path, a, b)
        for k, (x, y) in enumerate(zip(a, b)):
            _same(x, y, f'{path}[{k}]')
    elif isinstance(a, float) or isinstance(b, float):
        assert b == pytest.approx(a, abs=1e-6, rel=1e-9), (path, a, b)
    else:
        assert a == b, (path, a, b)


def test_a_recorded_mission_replays_as_the_flight_the_simulator_flew(tmp_path):
    """Scenario 1 flown by ``mission --record --json``; ``plot --json`` of the file gives the
    same metrics: the outcome (who reached each target, when), every safety figure, the
    formation timeline, the virtual leader's path and the planner's cycle times. Only the
    wall time and the message counts differ in kind (the simulator counts deliveries per
    link, the recording messages published)."""
    bag = tmp_path / 'sc1.mcap'
    fly = _cli('mission', SC1, '--record', bag, '--json', cwd=tmp_path)
    assert fly.returncode == 0, fly.stderr
    assert f'{bag}: ' in fly.stderr and ' messages on 45 topics' in fly.stderr, fly.stderr
    sim = json.loads(fly.stdout)
    replay = _cli('plot', bag, '--json', tmp_path / 'm.json', cwd=tmp_path)
    assert replay.returncode == 0, replay.stderr
    rec = json.loads((tmp_path / 'm.json').read_text())
    for m in (sim, rec):
        m.pop('wall_time_s')
        m.pop('messages')
    cycle_ms = [m.pop('planner_cycle_ms') for m in (sim, rec)]      # ms: 1e-7 s is 1e-4 ms
    assert cycle_ms[1] == pytest.approx(cycle_ms[0], abs=1e-3)
    _same(sim, rec)
    assert sim['reached_all_targets'] and len(sim['targets_reached_at_s']) == 4

    with open(bag, 'rb') as f:
        reader = make_reader(f)
        assert reader.get_header().profile == 'ros2'
        summary = reader.get_summary()
        (att,) = list(reader.iter_attachments())
        (meta,) = [m for m in reader.iter_metadata() if m.name == 'rosbag2']
    assert att.name == SCENARIO_ATTACHMENT and att.data == SC1.read_bytes()
    bag_meta = yaml.safe_load(meta.metadata['serialized_metadata'])
    counts = {summary.channels[c].topic: n
              for c, n in summary.statistics.channel_message_counts.items()}
    assert {t['topic_metadata']['name']: t['message_count']
            for t in bag_meta['topics_with_message_count']} == counts
    assert bag_meta['message_count'] == summary.statistics.message_count == sum(counts.values())
    # one state and one command per agent and control tick, a reference per decided cycle
    ticks, cycles = round(sim['sim_time_s'] * 100), len(read_recording(bag).references)
    for i in (1, 2, 3, 4):
        assert counts[f'/uav{i}/state'] == counts[f'/uav{i}/command'] == ticks
        assert counts[f'/uav{i}/reference'] == cycles
    # every message decodes with the schema written (as Foxglove and ros2 bag decode it), its
    # log time is its header stamp where it has one, and each topic's times never go back
    last = {}
    for m in read_ros2_messages(str(bag)):
        topic = m.channel.topic
        stamp = getattr(m.ros_msg, 'header', None)
        if stamp is not None:
            assert m.log_time_ns == stamp.stamp.sec * 10**9 + stamp.stamp.nanosec, topic
        assert m.log_time_ns >= last.get(topic, 0), topic
        last[topic] = m.log_time_ns
    assert set(last) == set(counts)
    # the slot error read back from the references and states: lossless, every agent flew its
    # slots within the formation tracking bound (0.013 m against 0.023 m; a reference evaluated
    # a cycle off, 0.25 s at the leader's 0.6 m/s, would be 0.15 m off)
    from zeppelin_swarm.agent.tracking import planner_bounds
    from zeppelin_swarm.scenario.mission import load_mission
    sc = load_mission(SC1)
    errors = read_recording(bag).slot_errors()
    assert set(errors) == set(sc.ids)
    assert all(0.0 < e <= planner_bounds(sc).formation for e in errors.values()), errors


def test_a_dead_planner_is_recorded_as_the_nodes_would_show_it(tmp_path):
    """A generated map (clutter, seed 5311), agent 3's planner dead at 4 s: its references and
    peer messages stop there, its follower's commands turn MODE_HOLD when it brakes the last
    reference (``reference_timeout`` after it), and the replay's safety figures, all taken
    from the agents' states, are the simulator's."""
    mission = tmp_path / 'map.yaml'
    made = _cli('maps', '--layout', 'clutter', '--seed', 5311, '-o', mission, cwd=tmp_path)
    assert made.returncode == 0, made.stderr
    doc = yaml.safe_load(mission.read_text())
    doc.setdefault('sim', {})['duration'] = 12.0
    mission.write_text(yaml.safe_dump(doc))
    sc = load_mission(mission)
    bag = FlightBag(tmp_path / 'dead.mcap', sc, mission, epoch=EPOCH)
    sim = MissionSim(sc, planner_dies=(3, 4.0), recorder=bag)
    metrics = sim.run()
    bag.close()
    rec = read_recording(tmp_path / 'dead.mcap')
    got = rec.metrics()
    for key in ('outcome', 'min_inter_agent_distance', 'min_obstacle_clearance', 'max_speed',
                'max_accel', 'max_jerk', 'formation_timeline', 'sim_time_s'):
        _same(metrics[key], got[key], key)
    _same(metrics['path_length']['agents'], got['path_length']['agents'])

    by_topic = {}
    for m in read_ros2_messages(str(tmp_path / 'dead.mcap')):
        by_topic.setdefault(m.channel.topic, []).append(m.ros_msg)

    def t_of(msg):
        return convert.time_of(msg.header.stamp) - EPOCH
    assert max(t_of(m) for m in by_topic['/uav3/reference']) < 4.0
    assert max(t_of(m) for m in by_topic['/uav3/hyperplanes']) < 4.0
    assert max(t_of(m) for m in by_topic['/uav1/reference']) > 11.0
    # the follower node brakes once its newest reference is older than reference_timeout
    brake = convert.time_of(by_topic['/uav3/reference'][-1].start_time) - EPOCH \
        + sim.reference_timeout
    Cmd = struct_class(TYPES['command'])            # (the decoded messages carry no constants)
    hold = [t_of(m) for m in by_topic['/uav3/command'] if m.mode == Cmd.MODE_HOLD]
    track = [t_of(m) for m in by_topic['/uav3/command'] if m.mode == Cmd.MODE_TRACK]
    assert hold and min(hold) == pytest.approx(brake, abs=0.011) and max(track) < min(hold)
    assert all(m.mode == Cmd.MODE_TRACK for m in by_topic['/uav1/command'])
    assert len(by_topic['/mission_starts']) == 4 and {
        convert.time_of(m.epoch) for m in by_topic['/mission_starts']} == {EPOCH}


def test_the_bytes_written_are_what_a_dds_writer_sends(tmp_path):
    """The same AgentState (odd lengths: padding) published by the DDS backend and recorded
    from DDS, and written by the in-process flight's writer: identical bytes."""
    probe, recorders = Probe(97), []
    try:
        node = probe.node
        pub = probe.publisher('/uav1/state', TYPES['state'], 'default')
        rec = Recorder(tmp_path / 'dds.mcap', ['/uav1/state']).start()
        recorders.append(rec)
        wait_until(lambda: pub.subscription_count(), 20, 'the recorder to subscribe')
        msgs = [convert.agent_state_msg(node.message_class(TYPES['state']),
                                        convert.header(node, EPOCH + k, f'frame{"x" * k}'), 1,
                                        np.arange(4.0 + k) * 0.5, [0.1] * (1 + k % 2), [k, 0.5])
                for k in range(3)]
        for msg in msgs:
            pub.publish(msg)
        wait_until(lambda: rec.counts.get('/uav1/state') == 3, 20, 'the recorder to take them')
    finally:
        [r.stop() for r in recorders]
        probe.close()
    with open(tmp_path / 'dds.mcap', 'rb') as f:
        recorded = [m.data for _, _, m in make_reader(f).iter_messages()]
    assert recorded == [sample_bytes(m) for m in msgs]
    # the padding was exercised: some encodings do not end on 4 bytes
    assert any(len(codec(type(m)).encode(m)) % 4 for m in msgs)


def test_record_to_a_bad_path_is_one_line_and_exit_2(tmp_path):
    out = _cli('mission', SC1, '--record', tmp_path / 'no' / 'such' / 'dir' / 'f.mcap',
               cwd=tmp_path)
    assert out.returncode == 2, out.stderr
    assert 'cannot write the recording' in out.stderr and 'Traceback' not in out.stderr
