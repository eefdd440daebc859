"""Replay of a mission recording: a synthetic flight with known motion, written as the nodes'
messages into MCAP (ros2msg schemas, CDR), comes back as the simulator's log and metrics.

The flight: the virtual leader moves at constant velocity v from the planners' start point,
the four agents hold the square around it, commands exceed j_max (so the jerk saturates), each
agent sends one halfspace of a box per cycle and decides 50 ms after the cycle opens. Agent 2's
proposal is the agreed one (agent 3's is cheaper but infeasible, agent 1's costlier).
"""
import json
import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip('mcap_ros2')
pytest.importorskip('cyclonedds')

from mcap.writer import Writer  # noqa: E402

from zeppelin_swarm.planning.protocol import (HyperplanesData, Mode, ProposalData,  # noqa: E402
                                              ReferenceData, Segment)
from zeppelin_swarm.ros import convert  # noqa: E402
from zeppelin_swarm.ros.idl import struct_class  # noqa: E402
from zeppelin_swarm.ros.recording import full_definition  # noqa: E402
from zeppelin_swarm.scenario.mission import leader_start, load_mission  # noqa: E402
from zeppelin_swarm.tools.replay import SCENARIO_ATTACHMENT, read_recording  # noqa: E402

from procs import ROOT  # noqa: E402

SCENARIO = ROOT / 'config' / 'scenarios' / 'paper_scenario1.yaml'
EPOCH = 1.8e9
V = np.array([0.2, 0.1])
CYCLES = 12
BOX = [(np.array([[1.0, 0.0]]), [5.0]), (np.array([[-1.0, 0.0]]), [0.0]),
       (np.array([[0.0, 1.0]]), [4.5]), (np.array([[0.0, -1.0]]), [0.0])]


def _hdr(t):
    ns = int(round(t * 1e9))
    Time, Header = struct_class('builtin_interfaces/msg/Time'), struct_class('std_msgs/msg/Header')
    return Header(stamp=Time(sec=ns // 10**9, nanosec=ns % 10**9), frame_id='world')


def _write_flight(path, sc, attach=False, first=0):
    p0, rate = leader_start(sc), sc.planner_rate
    offsets = sc.formations['square'].offsets
    with open(path, 'wb') as f:
        w = Writer(f)
        w.start(profile='ros2', library='test')
        channels = {}

        def put(topic, msg, t):
            type_name = msg.__ros_type__
            if topic not in channels:
                sid = w.register_schema(type_name, 'ros2msg', full_definition(type_name).encode())
                channels[topic] = w.register_channel(topic, 'cdr', sid)
            ns = int(round((EPOCH + t) * 1e9))
            w.add_message(channels[topic], log_time=ns, data=msg.serialize(), publish_time=ns)

        for k in range(151):                                  # 50 Hz, 3 s
            t = k / 50
            for i in sc.ids:
                p = p0 + V * t + offsets[i - 1]
                put(f'/uav{i}/state', convert.agent_state_msg(
                    struct_class('zeppelin_swarm_msgs/msg/AgentState'), _hdr(EPOCH + t), i,
                    np.concatenate([p, V]), np.zeros(2), p), t)
                put(f'/uav{i}/command', convert.command_msg(
                    struct_class('zeppelin_swarm_msgs/msg/InputCommand'), _hdr(EPOCH + t), i,
                    [2.0, -0.5], 0), t)
        mc = struct_class
        for c in range(first, first + CYCLES):          # cycle c opens at EPOCH + c / rate
            t0 = c / rate
            start = np.zeros((4, 2))
            start[0], start[1] = p0 + V * t0, V
            for i in sc.ids:
                A, b = BOX[i - 1]
                put(f'/uav{i}/hyperplanes', convert.hyperplanes_msg(
                    mc, _hdr(EPOCH + t0), HyperplanesData(i, c, 0, A, np.array(b))), t0)
                own = dict(zip(sc.ids, [(2.0, True, -1), (1.0, True, 1), (0.5, False, 1),
                                        (3.0, True, 1)]))[i]
                s = start.copy()
                s[1] *= own[2]
                put(f'/uav{i}/leader_proposal', convert.proposal_msg(
                    mc, _hdr(EPOCH + t0 + 0.02), ProposalData(i, c, 1, own[0], own[1], s,
                                                              (Segment(1.0, np.zeros(2)),))),
                    t0 + 0.02)
                put(f'/uav{i}/reference', convert.reference_msg(
                    mc, _hdr(EPOCH + t0 + 0.05), ReferenceData(
                        i, c, Mode.FORMATION, 'square', offsets[i - 1], t0, start,
                        (Segment(1.0, np.zeros(2)),)), EPOCH), t0 + 0.05)
        if attach:
            w.add_attachment(0, 0, SCENARIO_ATTACHMENT, 'application/yaml', SCENARIO.read_bytes())
        w.finish()


@pytest.fixture(scope='module')
def flight(tmp_path_factory):
    sc = load_mission(SCENARIO)
    path = tmp_path_factory.mktemp('replay') / 'flight.mcap'
    _write_flight(path, sc, attach=True)
    return sc, path


def test_replay_gives_the_flight_and_its_metrics(flight):
    sc, path = flight
    rec = read_recording(path, SCENARIO)
    assert rec.epoch == pytest.approx(EPOCH, abs=1e-6)
    t = np.array(rec.log['t'])
    truth = leader_start(sc) + V * t[:, None]
    np.testing.assert_allclose(np.array(rec.log['leader']), truth, atol=1e-9)
    P = np.array(rec.log['p'])
    np.testing.assert_allclose(P - truth[:, None, :], np.broadcast_to(
        sc.formations['square'].offsets, P.shape), atol=1e-6)
    _, region, _, slots = rec.log['regions'][3]
    assert region.contains(np.array([[2.5, 2.0]]))[0] and not region.contains(
        np.array([[5.1, 2.0]]))[0]
    np.testing.assert_allclose(slots, leader_start(sc) + V * 0.75 + sc.formations['square'].offsets,
                               atol=1e-9)

    m = rec.metrics()
    for key in ('reached_all_targets', 'mission_time_s', 'formation_timeline',
                'min_inter_agent_distance', 'min_obstacle_clearance', 'max_speed', 'max_accel',
                'max_jerk', 'path_length', 'planner_cycle_ms'):
        assert key in m
    assert m['formation_timeline'] == [[0.0, 'square', 'formation']]
    assert m['min_inter_agent_distance'] == pytest.approx(0.6, abs=1e-6)
    assert m['max_speed']['value'] == pytest.approx(0.2)
    assert m['max_jerk'] == {'value': sc.j_max, 'limit': sc.j_max}     # sigma_r applied
    assert m['planner_cycle_ms']['p50'] == pytest.approx(50.0, abs=1e-3)
    assert m['path_length']['leader'] == pytest.approx(np.linalg.norm(V) * (t[-1] - t[0]), rel=1e-6)
    assert m['reached_all_targets'] is False and m['mission_time_s'] is None
    json.dumps(m)


def test_mission_time_starts_when_the_first_recorded_cycle_opens(tmp_path):
    """Planners that start at cycle 4 (as processes do, after their start-up): t = 0 at the
    opening of cycle 4, the leader then where the proposals of cycle 4 put it."""
    sc = load_mission(SCENARIO)
    path = tmp_path / 'late.mcap'
    _write_flight(path, sc, first=4)
    rec = read_recording(path, SCENARIO)
    late = 4 / sc.planner_rate
    assert rec.epoch == pytest.approx(EPOCH, abs=1e-6)
    assert rec.origin == pytest.approx(EPOCH + late, abs=1e-6)
    t = np.array(rec.log['t'])
    assert 0.0 <= t[0] < 0.02
    np.testing.assert_allclose(np.array(rec.log['leader']),
                               leader_start(sc) + V * (t[:, None] + late), atol=1e-9)
    assert rec.metrics()['formation_timeline'] == [[0.0, 'square', 'formation']]
    assert rec.metrics()['planner_cycle_ms']['p50'] == pytest.approx(50.0, abs=1e-3)


def test_plot_command_reads_the_attached_scenario(flight, tmp_path):
    _, path = flight
    png, js = tmp_path / 'f.png', tmp_path / 'f.json'
    res = subprocess.run([sys.executable, '-m', 'zeppelin_swarm.cli', 'plot', str(path), '-o',
                          str(png), '--json', str(js)], cwd=ROOT, capture_output=True, text=True,
                         timeout=300)
    # the synthetic flight is 3 s of a straight line: the swarm reaches none of the targets,
    # so the plot is drawn, the metrics written, and the exit status 1 after one line naming it
    assert res.returncode == 1, res.stderr
    assert len(res.stderr.strip().splitlines()) == 1 and 'target 0' in res.stderr
    assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    m = json.loads(js.read_text())
    assert m['formation_timeline'] == [[0.0, 'square', 'formation']]
    assert m['outcome']['safe'] and not m['outcome']['reached_all_targets']


def test_plot_of_a_bad_file_is_one_line_and_exit_2(tmp_path):
    bad = tmp_path / 'not.mcap'
    bad.write_bytes(b'not an mcap file')
    for args in ([str(bad)], [str(tmp_path / 'missing.mcap')]):
        res = subprocess.run([sys.executable, '-m', 'zeppelin_swarm.cli', 'plot', *args],
                             cwd=ROOT, capture_output=True, text=True, timeout=120)
        assert res.returncode == 2
        assert len(res.stderr.strip().splitlines()) == 1 and args[0] in res.stderr


def test_reading_a_recording_loads_no_dds():
    """``plot`` and ``read_recording`` need only mcap (the module docstring's promise): the
    recording's names come from ``ros.topics``, not from the DDS recorder."""
    import subprocess
    import sys
    code = ('import sys, zeppelin_swarm.tools.replay; '
            'sys.exit(1 if "cyclonedds" in sys.modules else 0)')
    assert subprocess.run([sys.executable, '-c', code], timeout=120).returncode == 0
