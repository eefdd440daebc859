"""Faults of agents' processes mid-flight (issue 15, item 3), in one flight of Scenario 1 for
the suite's time (``SwarmFlight``: 13 processes, agent 3 on the MAVLink stand-in through a
bridge, as a PX4-class vehicle is flown, the others on simulated plants): each fault once the
swarm has recovered from the one before (and, for most, reached its next target), a killed
process restarted 2 s later with the same arguments (until session 23 three flights).

1. ``kill -9`` of agent 4's follower: its simulated plant gets no commands and brakes to rest
   by itself at the leader's limits (``CommandLossBrake``), reporting its state stale; agent
   4's planner holds on that brake, and rejoins once the new follower commands again.
2. ``kill -9`` of agent 3's follower 2 s after agent 4 rejoined, as the swarm accelerates from
   rest again: the bridge gets no command; it flies the plant's failsafe (``CommandLossBrake``,
   the leader's limits) and reports the state stale; agent 3's planner holds on that brake and
   proposes the leader whose slot it is (``LeaderProposal.failsafe``: every slot brakes with
   the vehicle), and rejoins once the new follower commands the vehicle again (which holds it
   where it is first, then tracks the planner's references). Before that rule (session 24)
   the swarm's stop was the leader's brake begun a cycle or two after the vehicle's, from an
   accelerating leader: agent 2 flew its slot into agent 3 (0.014 m) in one of two flights,
   and the other deadlocked.
3. ``kill -9`` of agent 2's planner: its peers find it lost after ``peer_timeout`` (1 s) and
   stop the swarm, and dead after ``peer_dead`` (3 s); its follower brakes the stale reference.
   The new planner announces its start (``/mission_starts``), which revives it from the dead
   latch; it finds the swarm flying (a peer's plan before its first cycle) and joins: it
   listens until a peer's agreed proposal gives it the leader, template and target, flies back
   to its slot on its own MPC, checked against the peers' plans, while the swarm rests for it,
   and then flies formation. Planner 2 is agent 3's only in-neighbour: until it is found lost
   agent 3 hears no proposal but its own, whose leader wins (``isolated``, session 22).
4. agent 3's vehicle link lost: the stand-in paused with SIGSTOP for 3 s (the paused vehicle
   stands where it was, as PX4 holding position on offboard loss does) and continued with
   SIGCONT: the bridge finds the heartbeat lost and the link up again; agent 3's planner holds
   on its vehicle's brake, the swarm stops, agent 3 rejoins.
5. ``kill -9`` of agent 3's bridge: nothing reports the vehicle's state, and the stand-in holds
   where it is once its setpoints stop (PX4's offboard loss); agent 3's planner, hearing no
   state for ``state_timeout``, takes its vehicle as lost, at rest where last seen, and goes on
   cycling (the swarm stops for it); the new bridge re-engages the vehicle and agent 3 rejoins.

The plant is not killed. The simulated plant *is* the vehicle: a killed vehicle process
restarted with the same arguments would begin at the mission's start point, a jump no vehicle
makes, and one restarted from a saved state would have stood still in the air while it was
dead. The vehicle side's process that dies and comes back on a real vehicle is the bridge.

Asserted hard: each failsafe and each rejoin in the logs between that fault and the next, every
exit 0 (the restarted processes included), after each fault the swarm at rest and moving again,
and from each kill of a follower or planner to the swarm's resumption nobody within 2 r. Over
the whole flight: nobody within 2 r, no agent within r of an obstacle, every target reached --
whenever both dead stops (the lost link, the dead bridge) were avoidable by braking: every
other agent, braking at its own limits from its recorded state once the loss can be known
(``loss_known_at``: the bridge's 0.5 s heartbeat timeout, a cycle of agent 3's planner, one of
theirs), stops 2 r clear of the stopped vehicle (``brake_gaps``). A dead stop inside a peer's
braking distance is beyond any brake and is reported as an xfail with its figures (the
in-process sweep, ``zeppelin-swarm bench vehicle-lost``: README, Limits). The fault summary
(``fault_summary``: each planner's detection, the times to rest and to resume, the least
distance from the fault to the resumption) and the brake gaps are reported; a restarted
planner's records are its new process's only (the killed one wrote none).
"""
import re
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
LINK_LOST_S = 3.0     # a paused stand-in (its vehicle link lost) is continued this long after
#: (what is done, to which process, once which texts are in which logs since the fault before
#: ended: [(log label, text)], and how long after that [s])
FAULTS = [('kill', 'follower_uav4', [('planner_uav1', 'target 0 reached')], 0.0),
          ('kill', 'follower_uav3', [('planner_uav4', 'joined the swarm')], 2.0),
          ('kill', 'planner_uav2', [('planner_uav3', 'joined the swarm'),
                                    ('planner_uav1', 'target 1 reached')], 0.0),
          ('pause', 'plant_uav3', [('planner_uav2', 'joined the swarm'),
                                   ('planner_uav1', 'target 2 reached')], 0.0),
          ('kill', 'bridge_uav3', [('planner_uav3', 'joined the swarm')], 2.0)]
NAMES = ['kill -9 follower_uav4', 'kill -9 follower_uav3', 'kill -9 planner_uav2',
         'SIGSTOP plant_uav3', 'kill -9 bridge_uav3']


def _between(text, t0, t1):
    """The lines of a node's log stamped (``[LEVEL] [wall s]``) in ``[t0, t1)``."""
    out = []
    for line in text.splitlines():
        m = re.match(r'\[\w+\] \[(\d+\.\d+)\]', line)
        if m and t0 <= float(m.group(1)) < t1:
            out.append(line)
    return '\n'.join(out)


def _fly_with_faults(flight, steps, time_limit):
    """Fly ``flight``, making each fault of ``steps`` (``[(action, label, [(log label, text),
    ...], delay)]``) ``delay`` s after its texts are in those logs, stamped after the fault
    before ended: ``kill`` is SIGKILL and a restart ``DEAD_S`` later, ``pause`` SIGSTOP and
    SIGCONT ``LINK_LOST_S`` later. Returns ``(logs, exit codes)``, asserting that every fault
    was made."""
    done = []

    def seen(label, text, since):
        path = flight.logs / f'{label}.log'
        return path.exists() and text in _between(path.read_text(errors='replace'), since,
                                                  float('inf'))

    def faults():
        since = 0.0
        for action, label, before, delay in steps:
            end = time.monotonic() + 240
            while time.monotonic() < end and not all(seen(*w, since) for w in before):
                time.sleep(0.05)
            if time.monotonic() >= end:
                return
            time.sleep(delay)
            if action == 'kill':
                flight.kill(label)
                time.sleep(DEAD_S)
                since = flight.restart(label)
            else:
                flight.pause(label)
                time.sleep(LINK_LOST_S)
                since = flight.resume(label)
            done.append(label)
    logs, codes = fly_with_fault(flight, faults, time_limit)
    assert done == [label for _, label, _, _ in steps], f'made only the faults of {done}'
    return logs, codes


@fault_flight
def test_two_followers_a_planner_a_vehicle_link_and_a_bridge_lost_mid_flight(tmp_path):
    """The five faults of the module doc, in one flight; asserted as it says. The kill of
    planner 2 was an xfail until session 22: agent 3 flew its own leader while 1 and 4 flew
    another until 2 was found lost (0.18 m in most flights). Four faults until session 24 (the
    follower killed while the swarm cruised, of agent 3 only)."""
    from zeppelin_swarm.tools.faults import brake_gaps_when_known
    flight = SwarmFlight(SC1, tmp_path, DOMAIN, log=lambda text: None, standins=[3])
    logs, codes = _fly_with_faults(flight, FAULTS, 240.0)
    assert [f['fault'] for f in flight.faults] == NAMES, flight.faults
    assert all(code == 0 for code in codes.values()), codes
    edges = [f['at'] for f in flight.faults] + [float('inf')]

    def part(label, k):
        return _between(logs[label], edges[k], edges[k + 1])
    bridge, planner = ([part(label, k) for k in range(5)] for label in ('bridge_uav3',
                                                                         'planner_uav3'))
    # 1. agent 4's follower: its simulated plant brakes by itself, the new follower tracks,
    # agent 4 held and rejoined
    assert 'brakes to rest by itself' in part('plant_uav4', 0), part('plant_uav4', 0)[-3000:]
    assert 'reference: tracking' in part('follower_uav4', 0), part('follower_uav4', 0)[-3000:]
    p4 = part('planner_uav4', 0)
    assert 'its vehicle brakes to rest by itself' in p4 and 'joined the swarm' in p4, p4[-3000:]
    # 2. agent 3's follower: the bridge's failsafe; the new follower tracks; agent 3 rejoined
    assert 'brakes to rest by itself (failsafe' in bridge[1], bridge[1][-3000:]
    assert 'command received: the follower flies the vehicle again' in bridge[1], bridge[1][-3000:]
    assert 'reference: tracking' in part('follower_uav3', 1), part('follower_uav3', 1)[-3000:]
    # 3. the planner: the new one joined the flying swarm
    again = part('planner_uav2', 2)
    assert 'joining the swarm in flight' in again and 'joined the swarm' in again, again[-3000:]
    # 4. the vehicle link: heartbeat lost and found again
    assert 'heartbeat lost' in bridge[3] and 'link up' in bridge[3], bridge[3][-3000:]
    # 5. the bridge: the new one engaged the vehicle, agent 3 took it as lost and saw it again
    assert 'vehicle engaged' in bridge[4], bridge[4][-3000:]
    assert 'its vehicle is lost, at rest where last seen' in planner[4], planner[4][-3000:]
    assert 'state again' in planner[4], planner[4][-3000:]
    for k in (1, 3):
        assert 'its vehicle brakes to rest by itself' in planner[k], (k, planner[k][-3000:])
    for k in (1, 3, 4):
        assert 'joined the swarm' in planner[k], (k, planner[k][-3000:])
    rec = read_recording(flight.mcap)
    m = rec.metrics()
    faults = fault_summary(rec, flight.timing(), flight.faults)
    # after each fault the swarm came to rest, and moved again after the recovery
    assert all(f['to_stop_s'] is not None and f['to_resume_s'] is not None for f in faults), faults
    gaps = {name: brake_gaps_when_known(rec.sc, rec.log, faults[k]['at_s'], 3)
            for k, name in ((3, 'the lost link'), (4, 'the dead bridge'))}
    report_figures('test_restarts: followers 4 and 3 and planner 2 killed, link 3 lost, '
                   'bridge 3 killed (stand-in)', faults=faults, brake_gaps=gaps,
                   mission_time_s=m['mission_time_s'],
                   min_distance_m=m['min_inter_agent_distance'],
                   min_clearance_m=m['min_obstacle_clearance'],
                   deadline_misses=sum(t['summary'].get('summary', {}).get('deadline_misses', 0)
                                       for t in flight.timing().values()))
    for k in (0, 1, 2):    # a follower or planner killed: the peers' brakes keep 2 r
        assert faults[k]['min_distance_m'] >= m['separation_required'], faults[k]
    beyond = {f: g for f, g in gaps.items() if min(g.values()) < m['separation_required']}
    if beyond:
        pytest.xfail(f'beyond braking: once {", ".join(beyond)} could be known, braking at '
                     f'their own limits the agents come to {beyond} (m) of the stopped vehicle; '
                     f'the flight came to {m["min_inter_agent_distance"]:.3f} m')
    assert m['min_inter_agent_distance'] >= m['separation_required'], (m, gaps)
    assert m['min_obstacle_clearance'] >= m['agent_radius'], m
    assert m['reached_all_targets'], m['targets_reached_at_s']
