"""``kill -9`` of one agent's process mid-flight, restarted 2 s later with the same arguments
(issue 15, item 3): Scenario 1 as 12 processes (``SwarmFlight``), agent 3's process killed
once the swarm has reached its first target and flies on.

- planner: its peers find it lost after ``peer_timeout`` (1 s) and stop the swarm, and dead
  after ``peer_dead`` (3 s); its follower brakes the stale reference. The new planner announces
  its start (``/mission_starts``), which revives it from the dead latch; it finds the swarm
  flying (a peer's plan before its first cycle) and joins: it listens until a peer's agreed
  proposal gives it the leader, template and target, flies back to its slot on its own MPC,
  checked against the peers' plans, while the swarm rests for it, and then flies formation.
- follower: its plant gets no commands: the vehicle brakes to rest by itself at the leader's
  limits (``CommandLossBrake``) and reports its state stale; its planner holds on that brake
  and proposes the stop, and rejoins once the new follower commands the vehicle again (which
  holds it where it is first, then tracks the planner's references).
- plant: not killed. The simulated plant *is* the vehicle: a killed vehicle process restarted
  with the same arguments would begin at the mission's start point, a jump no vehicle makes,
  and one restarted from a saved state would have stood still in the air while it was dead.
  The vehicle side's process that dies and comes back on a real vehicle is the bridge; the
  vehicle flies on meanwhile (its link lost: item 3's SIGSTOP case).

Asserted from the recording (hard): no two agents closer than 2 r over the whole flight, no
agent closer than r to an obstacle, the swarm at rest after the kill and moving again after
the restart, every target reached, every process (the restarted one included) exits 0, and
the logs show the rejoin. The fault summary (``fault_summary``: each planner's detection, the
times to rest and to resume, the least distance from the kill to the resumption) is reported.
"""
import threading
import time

import pytest

from procs import ROOT, report_figures
from zeppelin_swarm.tools.replay import read_recording
from zeppelin_swarm.tools.faults import fault_summary
from zeppelin_swarm.tools.swarm_run import SwarmFlight

pytestmark = [pytest.mark.multiprocess, pytest.mark.slow]

SC1 = ROOT / 'config' / 'scenarios' / 'paper_scenario1.yaml'
DOMAIN = 150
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
    (fault,) = fault_summary(rec, flight.timing(), flight.faults)
    # the swarm came to rest after the kill and moved again after the restart
    assert fault['to_stop_s'] is not None and fault['to_resume_s'] is not None, fault
    report_figures(f'test_restarts: {node} of agent {AGENT} killed and restarted',
                   **fault, mission_time_s=m['mission_time_s'],
                   flight_min_distance_m=m['min_inter_agent_distance'],
                   min_clearance_m=m['min_obstacle_clearance'],
                   deadline_misses=sum(t['summary'].get('summary', {}).get('deadline_misses', 0)
                                       for t in flight.timing().values()))
