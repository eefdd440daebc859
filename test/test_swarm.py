"""The whole swarm as OS processes over DDS (plant, follower, planner per agent + recorder).

Launch-free: :class:`zeppelin_swarm.sim.swarm_run.SwarmFlight` starts every node as
``[sys.executable, '-m', ...]`` in its own session on a private ROS_DOMAIN_ID (70..89), readiness
by discovery (planners) and first messages (the watcher), teardown SIGINT -> wait -> kill with
every exit status asserted. Each flight is flown once per module and scored from its MCAP
recording with the mission simulator's own metrics. These are the heaviest tests of the suite.
The lossless Scenario 1 flight is shared with test_hosts: where network namespaces can be
made it is flown across three test hosts (still 12 node processes), else on this host.
"""
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from hosts import hosts_missing, iptables_missing
from procs import LOSSLESS, fly_swarm, fly_with_fault, lossless_flight, recording_channels, report_figures
from zeppelin_swarm.scenario.mission import load_mission
from zeppelin_swarm.sim.mission import MissionSim, formation_sequence
from zeppelin_swarm.tools.flight_bag import FlightBag
from zeppelin_swarm.tools.replay import read_recording
from zeppelin_swarm.tools.swarm_run import SwarmFlight

pytestmark = pytest.mark.multiprocess

ROOT = Path(__file__).resolve().parents[1]
SC1 = ROOT / 'config/scenarios/paper_scenario1.yaml'
SC2 = ROOT / 'config/scenarios/paper_scenario2.yaml'


def _sequence(timeline):
    """Formations in the order flown, repeats merged (individual flight left out)."""
    return formation_sequence(timeline, individual=None)


def _no_collision(m):
    assert m['min_inter_agent_distance'] >= m['separation_required'], m
    assert m['min_obstacle_clearance'] >= m['agent_radius'], m


#: Largest distance [m] allowed between the virtual leaders two agents fly at the same time.
#: Agreement makes it 0; a cycle one agent abandons (deadline miss) or decides on fewer
#: proposals (a lost message) leaves it on a leader from the same agreed w(t0), a few mm away.
#: The old forced-close misses let agents fly leaders 3.3 m apart (and collide).
LEADER_SPREAD = 0.05
LEADER_SPREAD_LOSSY = 0.1

@pytest.fixture(scope='module')
def flight1(tmp_path_factory):
    """Scenario 2, lossless: one flight for this module and test_hosts (across three test
    hosts where namespaces can be made, else on this host: :func:`procs.lossless_flight`)."""
    return lossless_flight(tmp_path_factory)


def test_scenario2_as_12_processes(flight1):
    """Scenario 2 as processes: every target, the square -> line -> square switches, nobody
    too close, one leader flown (until session 23 a flight of its own, beside a lossless
    Scenario 1 one)."""
    m = flight1['metrics']
    assert all(code == 0 for code in flight1['codes'].values()), flight1['codes']
    assert m['reached_all_targets'], m['targets_reached_at_s']
    # the watcher ended the flight on the swarm's arrival, judged as the recording is
    assert len(flight1['watch']['reached']) == len(flight1['sc'].targets), flight1['watch']
    _no_collision(m)
    assert _sequence(m['formation_timeline'])[:3] == ['square', 'line', 'square'], \
        m['formation_timeline']
    # a missed cycle never sends agents along diverging leaders
    assert flight1['spread'] <= LEADER_SPREAD, (flight1['spread'], flight1['counts'])
    assert m['messages']['sent'] > 0
    # Deadline misses are wall-clock figures that drift with the host's load (a CI run at load
    # ~4.5 from others missed 18 of 468 agent-cycles; a quiet machine none): reported, as
    # `bench swarm` does, not a gate. What a miss must never do is asserted above (spread).
    c = flight1['counts']
    assert c['cycles'] > 0, c
    report_figures('test_swarm: scenario 2 as 12 processes'
                   + (' across three hosts' if flight1['hosts'] else ''), **c)


def test_flight_agrees_with_the_simulator(flight1, tmp_path):
    """Same outcome in processes over DDS and in one process: every target reached, the same
    formation sequence, obstacle clearance within 0.1 m (the follower's tracking error under
    the different timing of real processes), and both keep 2 r between agents. (The minimum
    distance itself is not compared: in the square it is a slot spacing of 0.6 m in the
    simulator, and a busy host's stalls of the control loops took one CI flight to 0.48 m.)
    The in-process flight recorded (``mission --record``) has the recording's topics, each
    with its type, schema, type hash and QoS offer (``ops_state`` aside: the simulator flies
    no take-off or landing)."""
    sc = load_mission(LOSSLESS)
    bag = FlightBag(tmp_path / 'sim.mcap', sc, LOSSLESS)
    sim = MissionSim(sc, recorder=bag).run()
    bag.close()
    mine, theirs = recording_channels(tmp_path / 'sim.mcap'), recording_channels(flight1['mcap'])
    theirs = {k: v for k, v in theirs.items() if not k.endswith('/ops_state')}
    assert mine == theirs, sorted(set(mine) ^ set(theirs)) or \
        [(k, mine[k][0], mine[k][3], theirs[k][3]) for k in mine if mine[k] != theirs.get(k)]
    fl = flight1['metrics']
    assert sim['reached_all_targets'] and fl['reached_all_targets']
    assert _sequence(sim['formation_timeline']) == _sequence(fl['formation_timeline'])
    key = 'min_obstacle_clearance'
    assert abs(sim[key] - fl[key]) <= 0.1, (key, sim[key], fl[key])
    for m in (sim, fl):
        assert m['min_inter_agent_distance'] >= m['separation_required'], m


#: the iptables loss flights of test_hosts (10 % and 30 % of every packet, on real links) run
LOSS_ON_LINKS = (hosts_missing() is None and iptables_missing() is None
                 and os.environ.get('ZEPPELIN_FAULT_FLIGHTS') != '0')


@pytest.mark.skipif(LOSS_ON_LINKS, reason=(
    'the loss flights of test_hosts run here (10 % and 30 % of every packet dropped by '
    'iptables between test hosts, not only peer messages); this flight of the drop hook is '
    'their stand-in where network namespaces or iptables are missing'))
def test_scenario1_with_20_percent_of_peer_messages_dropped(tmp_path):
    """Scenario 1 as shipped (no slack round), 20 % of the peer messages dropped by the DDS
    backend's drop option (where the suite cannot drop packets between test hosts)."""
    res = fly_swarm(SC1, tmp_path, 72, drop_rate=0.2, drop_seed=3)
    m = res['metrics']
    assert all(code == 0 for code in res['codes'].values()), res['codes']
    assert m['reached_all_targets'], m['targets_reached_at_s']
    _no_collision(m)
    assert res['spread'] <= LEADER_SPREAD_LOSSY, (res['spread'], res['counts'])
    assert res['counts']['left_out'] > 0             # the drops did happen and were survived


def test_a_planner_stalled_mid_flight_stops_the_swarm_for_good(tmp_path):
    """Agent 3's planner process is frozen (SIGSTOP) 6 s into Scenario 1 and resumed 8 s later.
    Its peers find it lost after 1 s and stop the swarm; its follower brakes the stale
    reference; after 3 s the loss is for good, so the resumed planner (whose plan the swarm has
    left) does not restart the mission. Nobody collides, every vehicle ends at rest."""
    import signal
    flight = SwarmFlight(SC1, tmp_path, 75, log=lambda text: None)
    log3 = tmp_path / 'logs' / 'planner_uav3.log'

    def stall():
        end = time.monotonic() + 180
        while time.monotonic() < end and not (log3.exists() and 'first cycle' in
                                              log3.read_text(errors='replace')):
            time.sleep(0.1)
        time.sleep(6.0)
        pid = flight.procs['planner_uav3'].popen.pid
        os.kill(pid, signal.SIGSTOP)
        time.sleep(8.0)
        os.kill(pid, signal.SIGCONT)
    logs, codes = fly_with_fault(flight, stall, 24.0)
    assert all(code == 0 for code in codes.values()), codes
    for i in (1, 2, 4):
        assert 'peer(s) [3] lost (nothing heard' in logs[f'planner_uav{i}']
        assert 'the swarm stays stopped' in logs[f'planner_uav{i}']
    assert 'braking the last one' in logs['follower_uav3']
    rec = read_recording(flight.mcap)
    m = rec.metrics()
    assert not m['reached_all_targets']
    _no_collision(m)
    t, V = np.array(rec.log['t']), np.array(rec.log['v'])
    assert np.linalg.norm(V[t >= t[-1] - 2.0], axis=2).max() < 0.02, 'not at rest'


def test_bad_mission_file_exits_2(tmp_path):
    """A node given a broken mission file prints one line and exits 2 (no traceback)."""
    bad = tmp_path / 'bad.yaml'
    bad.write_text(SC1.read_text().replace('v_max: 2.0', 'v_max: -1'))
    out = subprocess.run([sys.executable, '-m', 'zeppelin_swarm.nodes.planner', '--ros-args',
                          '-r', '__ns:=/uav1', '-p', f'scenario:={bad}', '-p', 'epoch:=0.0'],
                         capture_output=True, text=True, timeout=120,
                         env={**os.environ, 'ZEPPELIN_BACKEND': 'dds',
                              'ROS_DOMAIN_ID': '76',
                              'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'})
    assert out.returncode == 2, out.stderr
    assert 'v_max' in out.stderr and 'Traceback' not in out.stderr


@pytest.mark.multiprocess
def test_a_container_flight_composes_plant_and_follower_and_leaves_the_planner_apart(tmp_path,
                                                                                       monkeypatch):
    """``SwarmFlight(container=True)`` without a source tree starts per agent one
    ``container`` of plant and follower (each with its own parameters, the namespace common)
    and the planner as a process of its own: composed with them, the planner's cycle held
    their 100 Hz loop up to 90 ms (docs/nodes.md). The command lines, nothing started."""
    spawned = {}
    flight = SwarmFlight(SC2, tmp_path, 77, container=True)
    monkeypatch.setattr(flight, '_spawn', lambda label, cmd, env, agent=None, mode='wb':
                        spawned.setdefault(label, (cmd, env)))
    monkeypatch.setattr(flight, '_wait', lambda *a: None)
    flight.start()
    assert sorted(spawned) == sorted([f'{k}_uav{i}' for k in ('agent', 'planner')
                                      for i in flight.sc.ids] + ['recorder']), sorted(spawned)
    cmd = spawned['agent_uav2'][0]
    assert cmd[cmd.index('-m') + 1] == 'zeppelin_swarm.nodes.container', cmd
    nodes = [cmd[k + 1] for k, a in enumerate(cmd) if a == '--node']
    assert nodes == ['plant', 'follower'], cmd
    assert cmd[cmd.index('--ros-args'):cmd.index('--node')] == ['--ros-args', '-r',
                                                               '__ns:=/uav2'], cmd
    planner = spawned['planner_uav2'][0]
    assert planner[planner.index('-m') + 1] == 'zeppelin_swarm.nodes.planner', planner
    assert 'agent_id:=2' in planner and any(a.startswith('epoch:=') for a in planner), planner
