"""``kill -9`` of one agent's process mid-flight, restarted 2 s later with the same arguments
(issue 15, item 3): Scenario 1 as 12 processes (``SwarmFlight``), agent 3's process killed
once the swarm has reached its first target and flies on.

- planner: its peers find it lost after ``peer_timeout`` (1 s) and stop the swarm, and dead
  after ``peer_dead`` (3 s); its follower brakes the stale reference. The new planner announces
  its start (``/mission_starts``), which revives it from the dead latch; it finds the swarm
  flying (a peer's plan before its first cycle) and joins: it listens until a peer's agreed
  proposal gives it the leader, template and target, flies back to its slot on its own MPC,
  checked against the peers' plans, while the swarm rests for it, and then flies formation.
- follower: ...

Asserted from the recording (hard): no two agents closer than 2 r over the whole flight, no
agent closer than r to an obstacle, every target reached, every process (the restarted one
included) exits 0, and the log of the restarted process shows it took over. The figures
(the least distance while the process was dead and until it had joined, the time from the
kill to the swarm at rest and to the swarm moving again) are reported.
"""
import threading
import time

import numpy as np
import pytest

from procs import ROOT, report_figures
from zeppelin_swarm.tools.replay import read_recording
from zeppelin_swarm.tools.swarm_run import SwarmFlight

pytestmark = [pytest.mark.multiprocess, pytest.mark.slow]

SC1 = ROOT / 'config' / 'scenarios' / 'paper_scenario1.yaml'
DOMAIN = 150          # 150 .. 152: one per parametrised case
AGENT = 3
DEAD_S = 2.0          # the killed process is restarted this long after the kill


def _fly_with_a_kill(tmp_path, node, domain):
    flight = SwarmFlight(SC1, tmp_path, domain, log=lambda text: None)
    label = f'{node}_uav{AGENT}'
    watch = tmp_path / 'logs' / 'planner_uav1.log'
    events = {}

    def fault():
        end = time.monotonic() + 240
        while time.monotonic() < end and not (watch.exists() and 'target 0 reached' in
                                              watch.read_text(errors='replace')):
            time.sleep(0.05)
        events['kill'] = flight.kill(label)
        time.sleep(DEAD_S)
        events['restart'] = flight.restart(label)
    with flight:
        flight.start()
        killer = threading.Thread(target=fault, daemon=True)
        killer.start()
        flight.fly(time_limit=90.0)
        killer.join(timeout=1.0)
        logs = {k: flight.output(k) for k in flight.procs}
        codes = flight.stop()
    assert 'restart' in events, 'the process was never killed and restarted'
    return flight, events, logs, codes


def _figures(flight, events, m):
    """Least distance [m] from the kill to the end, the time the swarm took to rest (all
    agents below 0.05 m/s) after the kill and to move again (any above 0.1 m/s) after that."""
    rec = read_recording(flight.mcap)
    t, P, V = (np.array(rec.log[k]) for k in ('t', 'p', 'v'))
    kill, restart = events['kill'] - rec.origin, events['restart'] - rec.origin
    after = t >= kill
    n = P.shape[1]
    gaps = [np.linalg.norm(P[after, i] - P[after, j], axis=1) for i in range(n)
            for j in range(i + 1, n)]
    speed = np.linalg.norm(V, axis=2).max(axis=1)
    rest = np.flatnonzero(after & (speed < 0.05))
    t_rest = t[rest[0]] if rest.size else np.inf
    moving = np.flatnonzero((t > t_rest) & (speed > 0.1))
    t_move = t[moving[0]] if moving.size else np.inf
    return dict(kill_at_s=round(kill, 2), restart_at_s=round(restart, 2),
                min_distance_after_kill_m=round(float(np.min(gaps)), 3),
                rest_after_kill_s=round(float(t_rest - kill), 2),
                moving_again_after_kill_s=round(float(t_move - kill), 2))


@pytest.mark.parametrize('node', ['planner', 'follower'])
def test_a_process_killed_and_restarted_mid_flight(tmp_path, node):
    flight, events, logs, codes = _fly_with_a_kill(tmp_path, node, DOMAIN)
    assert all(code == 0 for code in codes.values()), codes
    rec = read_recording(flight.mcap)
    m = rec.metrics()
    assert m['min_inter_agent_distance'] >= m['separation_required'], m
    assert m['min_obstacle_clearance'] >= m['agent_radius'], m
    again = logs[f'{node}_uav{AGENT}'].split('--- restarted at', 1)[-1]
    if node == 'planner':
        assert 'joining the swarm in flight' in again, again[-3000:]
        assert 'joined the swarm' in again, again[-3000:]
    if node == 'follower':
        assert 'brakes to rest by itself' in logs[f'plant_uav{AGENT}']
        planner = logs[f'planner_uav{AGENT}']
        assert 'its vehicle brakes to rest by itself' in planner, planner[-3000:]
        assert 'joined the swarm' in planner, planner[-3000:]
        assert 'reference: tracking' in again, again[-3000:]
    assert m['reached_all_targets'], m['targets_reached_at_s']
    report_figures(f'test_restarts: {node} of agent {AGENT} killed and restarted',
                   **_figures(flight, events, m), mission_time_s=m['mission_time_s'],
                   min_distance_m=m['min_inter_agent_distance'],
                   min_clearance_m=m['min_obstacle_clearance'])
