"""On a real ROS 2 Jazzy: the workspace built with colcon as the README says, and flown with
``ros2 run`` from the shell scripts.

(a) the consensus study (hetero4.yaml) with every node on rclpy, started by
``scripts/run_swarm.sh``; (b) Scenario 2 with every node on rclpy, each agent started by its
``scripts/run_agent.sh ID SCENARIO`` (the planners agree on the start on ``/mission_starts``);
(c) Scenario 2 as a mixed swarm, agents 1 and 3 on rclpy and 2 and 4 on the DDS backend. Each
asserts what the DDS-backend tests assert (test_nodes_swarm.py, test_swarm.py), plus that
``ros2 node list`` shows every node and that the rclpy ones really are rclpy (they serve
``<node>/get_parameters``; the DDS backend has no parameter services).

Needs rclpy, ``ros2`` and ``colcon`` (``source /root/ros2_jazzy/env.sh`` and
``export CYCLONEDDS_URI=file:///root/ros2_jazzy/interop/cyclonedds_lo.xml`` here), the Python
dependencies installed into the Python that runs ROS (README), and is run with that Python:
``python3 -m pytest test/test_jazzy.py``. Skips with the reason elsewhere (CI). Domains 142-144, 147 and 148.
The colcon build of the interface package takes minutes (16 on a loaded 2-core host):
``ZEPPELIN_JAZZY_WS=DIR`` reuses a workspace built before by the same command (the source tree is
copied in again and built incrementally).
"""
import os
import shutil
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

from procs import ROOT, Probe, check_samples, jazzy_missing
from zeppelin_swarm import processes
from zeppelin_swarm.agent.design import design as design_of
from zeppelin_swarm.scenario.consensus import load_scenario
from zeppelin_swarm.sim import consensus


MISSING = jazzy_missing(('ros2', 'colcon'))
pytestmark = [pytest.mark.jazzy, pytest.mark.multiprocess, pytest.mark.slow,
              pytest.mark.skipif(MISSING is not None, reason=MISSING or '')]

URI = os.environ.get('CYCLONEDDS_URI', '')
#: The README's build command: colcon does not look for a package inside another, so the
#: interface package msg_defs/ is given as a base path of its own.
COLCON = ['colcon', 'build', '--base-paths', 'src', 'src/zeppelin_swarm/msg_defs']


def _copy_tree(dest):
    """The source tree as a clone has it (tracked and new files, not what git ignores)."""
    files = subprocess.run(['git', 'ls-files', '-co', '--exclude-standard', '-z'], cwd=ROOT,
                           capture_output=True, check=True).stdout.decode().split('\0')
    for rel in filter(None, files):
        src = ROOT / rel
        if src.is_file() and not rel.startswith('results/'):
            (dest / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dest / rel)


@pytest.fixture(scope='module')
def workspace(tmp_path_factory):
    """``~/ws`` of the README: src/zeppelin_swarm, built with colcon, and the environment of a
    shell that sourced ``install/setup.bash``."""
    given = os.environ.get('ZEPPELIN_JAZZY_WS')
    ws = Path(given) if given else tmp_path_factory.mktemp('ws')
    src = ws / 'src' / 'zeppelin_swarm'
    _copy_tree(src)
    with open(ws / 'colcon.log', 'w') as log:      # (given: an incremental build)
        res = subprocess.run(COLCON, cwd=ws, stdout=log, stderr=subprocess.STDOUT, timeout=3600)
    assert res.returncode == 0, (ws / 'colcon.log').read_text()[-4000:]
    out = subprocess.run(['bash', '-c', 'source install/setup.bash && env -0'], cwd=ws,
                         capture_output=True, check=True).stdout.decode()
    env = dict(line.split('=', 1) for line in out.split('\0') if '=' in line)
    for key in ('ZEPPELIN_BACKEND', 'ROS_AUTOMATIC_DISCOVERY_RANGE', 'PYTHONPATH_EXTRA'):
        env.pop(key, None)
    return dict(ws=ws, src=src, env=env)


def _env(workspace, domain):
    env = dict(workspace['env'], ROS_DOMAIN_ID=str(domain), PYTHONUNBUFFERED='1')
    if URI:
        env['CYCLONEDDS_URI'] = URI
    else:
        env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    return env


def _ros2(env, *args, timeout=120):
    res = subprocess.run(['ros2', *args], env=env, capture_output=True, text=True,
                         timeout=timeout)
    assert res.returncode == 0, (args, res.stdout, res.stderr)
    return res.stdout.split()


def _assert_graph(env, rclpy_nodes, dds_nodes=()):
    """``ros2 node list`` shows every node; the rclpy ones serve their parameter services."""
    want = set(rclpy_nodes) | set(dds_nodes)
    end = time.monotonic() + 60
    while True:
        listed = set(_ros2(env, 'node', 'list', '--no-daemon', '--spin-time', '3'))
        if want <= listed or time.monotonic() > end:
            break
    assert want <= listed, f'ros2 node list lacks {sorted(want - listed)}: {sorted(listed)}'
    want_srv = {f'{n}/get_parameters' for n in rclpy_nodes}
    end = time.monotonic() + 60
    while True:         # discovery of a CLI process is slow on a loaded host: poll
        services = set(_ros2(env, 'service', 'list', '--no-daemon', '--spin-time', '3'))
        if want_srv <= services or time.monotonic() > end:
            break
    for n in rclpy_nodes:
        assert f'{n}/get_parameters' in services, f'{n} is not an rclpy node'
    for n in dds_nodes:
        assert f'{n}/get_parameters' not in services, f'{n} is not a DDS-backend node'
    return listed


# -- (a) the consensus study --------------------------------------------------------------------
@pytest.mark.parametrize('flags, domain', [((), 142), (('--container',), 147)],
                         ids=['processes', 'containers'])
def test_consensus_study_every_node_on_rclpy(workspace, tmp_path, flags, domain):
    """hetero4.yaml by run_swarm.sh, all 9 nodes ``ros2 run`` on rclpy: every follower tracks,
    its tail error equals the simulator's within the scenario tolerance (as
    test_nodes_swarm.py), ``ros2 node list`` shows all 9, one SIGINT stops all, exit 0. With
    ``--container`` each agent's plant and follower are one ``ros2 run zeppelin_swarm
    container`` process (one rclpy executor), and the graph is the same."""
    from test_nodes_swarm import SENSOR_DEEP, T, last_mode_is, leader_output, states
    scenario = workspace['src'] / 'config' / 'scenarios' / 'hetero4.yaml'
    des = design_of(load_scenario(scenario))
    sc, N = des.scenario, des.scenario.N
    probe = Probe(domain, cyclonedds_uri=URI)
    for i in range(1, N + 1):
        probe.record(f'/uav{i}/state', T['state'], SENSOR_DEEP)
        probe.record(f'/uav{i}/command', T['command'])
    probe.record('/leader_state', T['leader'])
    env = _env(workspace, domain)
    log_path = tmp_path / 'run_swarm.log'
    script = processes.start([workspace['src'] / 'scripts' / 'run_swarm.sh', scenario, *flags],
                             env, open(log_path, 'w'), cwd=workspace['src'])
    try:
        probe.spin_until(lambda: last_mode_is(probe, N, 0) or script.poll() is not None, 240,
                         'every follower tracking the leader')
        assert script.poll() is None, log_path.read_text()[-4000:]
        t_start = time.time()
        nodes = ['/leader'] + [f'/uav{i}/{n}' for i in range(1, N + 1)
                               for n in ('follower', 'plant')]
        _assert_graph(env, nodes)
        probe.spin_for(max(0.0, sc.duration - (time.time() - t_start)))
        sim = consensus.simulate(des)
        tail_from, tail_to = t_start + sc.duration - sc.tail, t_start + sc.duration
        for i in range(1, N + 1):
            t, _, _, y = states(probe, i, tail_from, tail_to)
            check_samples(t, tail_from, tail_to, 50, f"follower {i}")
            e = float(np.linalg.norm(y - leader_output(probe, sc.S, sc.Q, t), axis=1).max())
            tail_sim = sim.per_follower[i - 1]['tail_error_max']
            print(f'follower {i}: tail error {e:.3g} (rclpy processes), {tail_sim:.3g} (simulator)')
            assert abs(e - tail_sim) <= sc.tolerance, (i, e, tail_sim)
    finally:
        rc = processes.stop(script, timeout=60)
        probe.close()
    out = log_path.read_text()
    assert rc == 0, out[-4000:]
    assert 'Traceback' not in out and out.count('loop:') == N, out[-4000:]


# -- (b), (c) Scenario 2 ------------------------------------------------------------------------
def _fly_scenario2(workspace, tmp_path, domain, backend, container=False):
    from test_swarm import LEADER_SPREAD, _no_collision, _sequence
    from zeppelin_swarm.tools.replay import read_recording
    from zeppelin_swarm.tools.swarm_run import SwarmFlight, planner_counts
    path = workspace['src'] / 'config' / 'scenarios' / 'paper_scenario2.yaml'
    saved = dict(os.environ)
    os.environ.clear()
    os.environ.update(workspace['env'])            # what the agents' scripts inherit
    if URI:
        os.environ['CYCLONEDDS_URI'] = URI
    try:
        with SwarmFlight(path, tmp_path, domain, backend=backend, scripts=workspace['src'],
                         log=print, container=container) as flight:
            flight.start()
            flight.fly()
            ids = flight.sc.ids
            rclpy_ids = [i for i in ids if flight.backends[i] == 'rclpy']
            nodes = lambda which: [f'/uav{i}/{n}' for i in which  # noqa: E731
                                   for n in ('plant', 'follower', 'planner')]
            _assert_graph(_env(workspace, domain), nodes(rclpy_ids),
                          nodes([i for i in ids if i not in rclpy_ids]))
            codes = flight.stop()
    finally:
        os.environ.clear()
        os.environ.update(saved)
    rec = read_recording(flight.mcap)
    m, counts = rec.metrics(), planner_counts(flight.timing())
    print(f'{backend}: targets {m["targets_reached_at_s"]}, formations '
          f'{_sequence(m["formation_timeline"])}, min distance {m["min_inter_agent_distance"]:.3f}'
          f', min clearance {m["min_obstacle_clearance"]:.3f}, {counts}, spread '
          f'{rec.leader_spread():.4f}')
    assert all(code == 0 for code in codes.values()), codes
    assert m['reached_all_targets'], m['targets_reached_at_s']
    _no_collision(m)
    assert rec.leader_spread() <= LEADER_SPREAD, (rec.leader_spread(), counts)
    assert counts['cycles'] > 0, counts     # deadline misses: reported above, not gated
    logs = '\n'.join(flight.output(k) for k in codes)
    assert 'Traceback' not in logs and 'mission start agreed' in logs
    return m


def test_scenario2_every_node_on_rclpy(workspace, tmp_path):
    _fly_scenario2(workspace, tmp_path, 143, 'rclpy')


def test_scenario2_every_node_on_rclpy_one_container_per_agent(workspace, tmp_path):
    """The same with each agent's plant and follower composed in one rclpy process, its
    planner apart (``run_agent.sh --container``): 8 processes instead of 12 on the host."""
    _fly_scenario2(workspace, tmp_path, 148, 'rclpy', container=True)


def test_scenario2_mixed_rclpy_and_dds(workspace, tmp_path):
    _fly_scenario2(workspace, tmp_path, 144, {1: 'rclpy', 2: 'dds', 3: 'rclpy', 4: 'dds'})


# -- (d) ros2 bag on an in-process flight's recording ----------------------------------------------
#: rosbag2 is not part of ../shared/jazzy/build.sh (it needs rclcpp); ZEPPELIN_ROSBAG2 names the
#: setup.bash of an overlay that has it (built here by /root/rosbag2_ws/build_rosbag2.sh)
ROSBAG2 = os.environ.get('ZEPPELIN_ROSBAG2', '')


@pytest.mark.skipif(not (ROSBAG2 and Path(ROSBAG2).is_file()),
                    reason='no rosbag2 overlay: set ZEPPELIN_ROSBAG2 to the setup.bash of a '
                           'workspace with ros2bag and rosbag2_storage_mcap (README, Jazzy)')
def test_ros2_bag_reads_and_plays_an_in_process_flight(workspace, tmp_path):
    """``ros2 run zeppelin_swarm zeppelin-swarm mission SC1 --record F.mcap`` (the simulator,
    recorded as a multi-process flight records it): ``ros2 bag info`` lists its 45 topics with
    the counts written, and ``ros2 bag play`` republishes it so that an rclpy ``ros2 topic
    echo`` decodes a Reference and an AgentState from it (the bytes are what rclpy reads)."""
    bag = tmp_path / 'sc1.mcap'
    setup = f'source {ROSBAG2} && source {workspace["ws"]}/install/setup.bash'
    env = _env(workspace, 149)

    def sh(cmd, timeout=300):
        return subprocess.run(['bash', '-c', f'{setup} && {cmd}'], env=env, capture_output=True,
                              text=True, timeout=timeout)
    fly = sh(f'ros2 run zeppelin_swarm zeppelin-swarm mission '
             f'{workspace["src"]}/config/scenarios/paper_scenario1.yaml --record {bag}')
    assert fly.returncode == 0, fly.stderr[-3000:]
    info = sh(f'ros2 bag info {bag}')
    assert info.returncode == 0, info.stderr
    with open(bag, 'rb') as f:
        from mcap.reader import make_reader
        summary = make_reader(f).get_summary()
    counts = {summary.channels[c].topic: n
              for c, n in summary.statistics.channel_message_counts.items()}
    assert len(counts) == 45 and f'Messages:          {sum(counts.values())}' in info.stdout
    for topic in ('/uav1/state', '/uav3/reference', '/mission_starts', '/uav2/markers'):
        assert f'Topic: {topic} |' in info.stdout and f'Count: {counts[topic]} |' in \
            info.stdout.split(f'Topic: {topic} |')[1].split('\n')[0], info.stdout
    echoes = [subprocess.Popen(['bash', '-c', f'{setup} && exec ros2 topic echo --once {t} {ty}'],
                               env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                               text=True)
              for t, ty in (('/uav1/reference', 'zeppelin_swarm_msgs/msg/Reference'),
                            ('/uav2/state', 'zeppelin_swarm_msgs/msg/AgentState'))]
    try:
        time.sleep(5)                     # the echo nodes discovered before the play starts
        play = sh(f'ros2 bag play {bag} --topics /uav1/reference /uav2/state -r 4', timeout=120)
        assert play.returncode == 0, play.stderr[-2000:]
        outs = [e.communicate(timeout=30)[0] for e in echoes]
    finally:
        for e in echoes:
            if e.poll() is None:
                e.kill()
    assert 'formation: square' in outs[0] and 'agent_id: 1' in outs[0], outs[0]
    assert 'agent_id: 2' in outs[1] and 'actuator:' in outs[1], outs[1]
