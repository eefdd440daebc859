"""``kill -9`` of an agent's process mid-flight, restarted 2 s later with the same arguments
(issue 15, item 3): Scenario 1 as 12 processes (``SwarmFlight``), one flight with two faults
(one flight's worth of the suite's time): agent 3's follower killed once the swarm has reached
its first target and flies on, and, once agent 3 has rejoined and the swarm has reached its
second target, agent 2's planner.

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
- vehicle link (``test_a_vehicle_link_lost_mid_flight_then_back``, a flight of its own): agent
  3 flies the MAVLink stand-in through a bridge, and the stand-in is paused for 3 s.
- plant: not killed. The simulated plant *is* the vehicle: a killed vehicle process restarted
  with the same arguments would begin at the mission's start point, a jump no vehicle makes,
  and one restarted from a saved state would have stood still in the air while it was dead.
  The vehicle side's process that dies and comes back on a real vehicle is the bridge
  (``test_a_px4_class_agents_follower_then_bridge_killed_and_restarted``: agent 3 on the
  MAVLink stand-in, its follower killed, then its bridge; the vehicle holds meanwhile, as PX4
  does when its offboard setpoints stop).

Asserted from the recording (hard): no two agents closer than 2 r over the whole flight, no
agent closer than r to an obstacle, the swarm at rest after each kill and moving again after
the restart, every target reached, every process (the restarted one included) exits 0, and
the logs show the rejoin. The fault summary (``fault_summary``: each planner's detection, the
times to rest and to resume, the least distance from the kill to the resumption) is reported;
a restarted planner's records are its new process's only (the killed one wrote none).
"""
import time

import pytest

from procs import ROOT, fault_flight, fly_with_fault, report_figures
from zeppelin_swarm.tools.replay import read_recording
from zeppelin_swarm.tools.faults import fault_summary
from zeppelin_swarm.tools.swarm_run import SwarmFlight

pytestmark = [pytest.mark.multiprocess, pytest.mark.slow]

SC1 = ROOT / 'config' / 'scenarios' / 'paper_scenario1.yaml'
DOMAIN = 150
DEAD_S = 2.0          # a killed process is restarted this long after the kill
#: (process killed, what must be in which log before: [(log label, text), ...])
FAULTS = [('follower_uav3', [('planner_uav1', 'target 0 reached')]),
          ('planner_uav2', [('planner_uav3', 'joined the swarm'),
                            ('planner_uav1', 'target 1 reached')])]


def _fly_with_kills(flight, kills, time_limit=120.0):
    """Fly ``flight``, killing each process of ``kills`` (``[(label, [(log label, text), ...])]``)
    once its texts are in those logs, and restarting it ``DEAD_S`` later; returns ``(logs,
    exit codes)``, asserting that every kill was made."""
    done = []

    def seen(label, text):
        path = flight.logs / f'{label}.log'
        return path.exists() and text in path.read_text(errors='replace')

    def faults():
        for label, before in kills:
            end = time.monotonic() + 240
            while time.monotonic() < end and not all(seen(*w) for w in before):
                time.sleep(0.05)
            if time.monotonic() >= end:
                return
            flight.kill(label)
            time.sleep(DEAD_S)
            flight.restart(label)
            done.append(label)
    logs, codes = fly_with_fault(flight, faults, time_limit)
    assert done == [label for label, _ in kills], f'killed and restarted only {done}'
    return logs, codes


@fault_flight
def test_a_follower_and_a_planner_killed_and_restarted_mid_flight(tmp_path):
    """Follower 3, then planner 2, killed and each restarted 2 s later. Until session 22 an
    xfail: agent 3, whose only in-neighbour planner 2 is, flew its own leader while 1 and 4 flew
    another until 2 was found lost (0.18 m in most flights); an isolated proposer's leader now
    wins the agreement (6 of 6 flights, 0.52-0.56 m; the old code 1 of 3)."""
    flight = SwarmFlight(SC1, tmp_path, DOMAIN, log=lambda text: None)
    logs, codes = _fly_with_kills(flight, FAULTS)
    assert all(code == 0 for code in codes.values()), codes
    rec = read_recording(flight.mcap)
    m = rec.metrics()
    assert m['min_inter_agent_distance'] >= m['separation_required'], m
    assert m['min_obstacle_clearance'] >= m['agent_radius'], m
    # the follower: its vehicle braked by itself, the new follower took over, agent 3 rejoined
    assert 'brakes to rest by itself' in logs['plant_uav3']
    assert 'reference: tracking' in logs['follower_uav3'].split('--- restarted at', 1)[-1]
    assert 'its vehicle brakes to rest by itself' in logs['planner_uav3']
    assert 'joined the swarm' in logs['planner_uav3']
    # the planner: the new one joined the flying swarm
    again = logs['planner_uav2'].split('--- restarted at', 1)[-1]
    assert 'joining the swarm in flight' in again and 'joined the swarm' in again, again[-3000:]
    assert m['reached_all_targets'], m['targets_reached_at_s']
    faults = fault_summary(rec, flight.timing(), flight.faults)
    # after each kill the swarm came to rest, and moved again after the restart
    assert all(f['to_stop_s'] is not None and f['to_resume_s'] is not None for f in faults), faults
    report_figures('test_restarts: follower 3, then planner 2 killed and restarted',
                   faults=faults, mission_time_s=m['mission_time_s'],
                   min_distance_m=m['min_inter_agent_distance'],
                   min_clearance_m=m['min_obstacle_clearance'],
                   deadline_misses=sum(t['summary'].get('summary', {}).get('deadline_misses', 0)
                                       for t in flight.timing().values()))


LINK_LOST_S = 3.0     # the stand-in is paused (SIGSTOP) this long


@fault_flight
def test_a_vehicle_link_lost_mid_flight_then_back(tmp_path):
    """Agent 3 flies the MAVLink stand-in through a bridge (``SwarmFlight(standins=[3])``: plant
    in MAVLink mode, bridge over MAVLink 2 on UDP loopback, as a PX4-class vehicle is flown);
    once the swarm has reached its first target and flies on, the stand-in is paused with
    SIGSTOP for 3 s (issue 15, item 3: the vehicle link lost; the paused vehicle stands where
    it was, as PX4 holding position on offboard loss does) and continued with SIGCONT.

    Asserted: the bridge finds the heartbeat lost and the link up again; agent 3's planner
    holds on its vehicle's brake, stops the swarm and rejoins (logs); every process exits 0.
    Safety is asserted hard whenever it is possible at all: when every other agent, braking at
    its own limits from its recorded state once the loss can be known (``loss_known_at``: the
    bridge's 0.5 s heartbeat timeout, a cycle of agent 3's planner, one of theirs), stops 2 r
    clear of the stopped vehicle (``brake_gaps``): then nobody comes within 2 r, no agent
    within r of an obstacle, and every target is reached. A dead stop inside a peer's braking
    distance is beyond any brake and is reported as an xfail with its figures (the in-process
    sweep, ``zeppelin-swarm bench vehicle-lost``: README, Limits)."""
    from zeppelin_swarm.tools.faults import brake_gaps_when_known
    flight = SwarmFlight(SC1, tmp_path, DOMAIN + 1, log=lambda text: None, standins=[3])

    def fault():
        path = tmp_path / 'logs' / 'planner_uav1.log'
        end = time.monotonic() + 240
        while time.monotonic() < end and not (
                path.exists() and 'target 0 reached' in path.read_text(errors='replace')):
            time.sleep(0.05)
        if time.monotonic() < end:
            flight.pause('plant_uav3')
            time.sleep(LINK_LOST_S)
            flight.resume('plant_uav3')
    logs, codes = fly_with_fault(flight, fault, 120.0)
    assert [f['fault'] for f in flight.faults] == ['SIGSTOP plant_uav3'], flight.faults
    assert all(code == 0 for code in codes.values()), codes
    assert 'heartbeat lost' in logs['bridge_uav3'], logs['bridge_uav3'][-2000:]
    assert logs['bridge_uav3'].count('link up') >= 2, logs['bridge_uav3'][-2000:]
    assert 'its vehicle brakes to rest by itself' in logs['planner_uav3']
    assert 'joined the swarm' in logs['planner_uav3'], logs['planner_uav3'][-3000:]
    rec = read_recording(flight.mcap)
    m = rec.metrics()
    faults = fault_summary(rec, flight.timing(), flight.faults)
    gaps = brake_gaps_when_known(rec.sc, rec.log, faults[0]['at_s'], 3)
    _report_stop('test_restarts: vehicle link of agent 3 lost for 3 s', flight, m, faults, gaps)
    _safe_unless_beyond_braking(m, gaps, 'the loss', 'the stopped vehicle')


def _report_stop(title, flight, m, faults, gaps):
    """The figures of a flight with a vehicle stopped dead, its brake gaps among them."""
    report_figures(title, faults=faults, brake_gaps=gaps, mission_time_s=m['mission_time_s'],
                   min_distance_m=m['min_inter_agent_distance'],
                   min_clearance_m=m['min_obstacle_clearance'],
                   deadline_misses=sum(tm['summary'].get('summary', {}).get('deadline_misses', 0)
                                       for tm in flight.timing().values()))


def _safe_unless_beyond_braking(m, gaps, fault, vehicle):
    """Nobody within 2 r, nobody within r of an obstacle and every target reached, unless the
    agents braking at their own limits once ``fault`` could be known come within 2 r of
    ``vehicle`` anyway (``gaps``, ``brake_gaps_when_known``): then an xfail with the figures."""
    if min(gaps.values()) < m['separation_required']:
        pytest.xfail(f'beyond braking: once {fault} could be known, braking at their own limits '
                     f'the agents come to {gaps} (m) of {vehicle}; the flight came to '
                     f'{m["min_inter_agent_distance"]:.3f} m')
    assert m['min_inter_agent_distance'] >= m['separation_required'], (m, gaps)
    assert m['min_obstacle_clearance'] >= m['agent_radius'], m
    assert m['reached_all_targets'], m['targets_reached_at_s']


#: agent 3's vehicle side killed, each restarted DEAD_S later (the flight of a PX4-class agent)
VEHICLE_FAULTS = [('follower_uav3', [('planner_uav1', 'target 0 reached')]),
                  ('bridge_uav3', [('planner_uav3', 'joined the swarm'),
                                   ('planner_uav1', 'target 1 reached')])]


@fault_flight
def test_a_px4_class_agents_follower_then_bridge_killed_and_restarted(tmp_path):
    """Agent 3 flies the MAVLink stand-in through a bridge (``standins=[3]``). Its follower is
    killed once the swarm has reached its first target, and restarted 2 s later; once agent 3
    has rejoined and the swarm has reached its second target, its bridge, restarted 2 s later.

    - follower: the bridge gets no command; it flies the plant's failsafe (``CommandLossBrake``,
      the leader's limits) and reports the state stale; agent 3's planner holds on that brake,
      the swarm stops for it, and it rejoins once the new follower commands again.
    - bridge: nothing reports the vehicle's state, and the stand-in holds where it is once its
      setpoints stop (PX4's offboard loss); agent 3's planner, hearing no state for
      ``state_timeout``, takes its vehicle as lost, at rest where last seen, and goes on
      cycling (the swarm stops for it); the new bridge re-engages the vehicle and agent 3
      rejoins.

    Asserted hard: both failsafes and both rejoins (logs), every exit 0, and for the follower's
    kill nobody within 2 r (the vehicle brakes as its peers' slots do). Over the whole flight:
    nobody within 2 r, no agent within r of an obstacle, every target reached -- whenever the
    bridge's dead stop was avoidable by braking (``brake_gaps_when_known``, as for the lost
    link); otherwise an xfail with its figures."""
    from zeppelin_swarm.tools.faults import brake_gaps_when_known
    flight = SwarmFlight(SC1, tmp_path, DOMAIN + 2, log=lambda text: None, standins=[3])
    logs, codes = _fly_with_kills(flight, VEHICLE_FAULTS, 150.0)
    assert all(code == 0 for code in codes.values()), codes
    bridge, planner = logs['bridge_uav3'], logs['planner_uav3']
    assert 'brakes to rest by itself (failsafe' in bridge.split('--- restarted at')[0], bridge[-3000:]
    assert 'vehicle engaged' in bridge.split('--- restarted at', 1)[-1], bridge[-3000:]
    assert 'its vehicle brakes to rest by itself' in planner
    assert 'its vehicle is lost, at rest where last seen' in planner, planner[-3000:]
    assert 'state again' in planner, planner[-3000:]
    assert planner.count('joined the swarm') >= 2, planner[-3000:]
    rec = read_recording(flight.mcap)
    m = rec.metrics()
    faults = fault_summary(rec, flight.timing(), flight.faults)
    assert all(f['to_stop_s'] is not None and f['to_resume_s'] is not None for f in faults), faults
    gaps = brake_gaps_when_known(rec.sc, rec.log, faults[1]['at_s'], 3)
    _report_stop('test_restarts: follower 3, then bridge 3 killed and restarted (stand-in)',
                 flight, m, faults, gaps)
    assert faults[0]['min_distance_m'] >= m['separation_required'], faults
    _safe_unless_beyond_braking(m, gaps, 'the dead bridge', 'the held vehicle')
