"""``MissionSim(follower_dies=...)``: a follower process killed and restarted, as
``test_restarts.py`` kills one, in one process; ``bench follower-deaths`` flies it at random
moments."""
from dataclasses import replace

import numpy as np

from zeppelin_swarm.agent.targets import leader_position
from zeppelin_swarm.planning.protocol import ProposalData, agreed_proposal
from zeppelin_swarm.scenario.mission import load_mission
from zeppelin_swarm.sim.mission import MissionSim

SC1 = 'config/scenarios/paper_scenario1.yaml'


class Flight:
    """A recorder keeping agent ``who``'s vehicle state per control tick and, per decided
    cycle, ``(t0, agent, vehicle lost, stop agreed)``."""

    def __init__(self, who):
        self.who, self.ticks, self.rows = who, [], []

    def payload(self, *args):
        pass

    def control(self, t, agent):
        if agent.id == self.who:
            self.ticks.append((t, agent.x.copy(), agent.s.copy()))

    def decided(self, t0, agent, cycle_s):
        self.rows.append((t0, agent.id, agent.machine.vehicle_lost, bool(agent.machine.agreed.stop)))


def test_a_dead_follower_s_vehicle_brakes_by_itself_and_a_new_one_flies_it_again():
    """Agent 2's follower dies at 3 s and a new one starts at 6.5 s (Scenario 1, flying).
    From the failsafe's hold (0.05 s) on the vehicle brakes by itself within the leader's
    acceleration and jerk limits (the plant's failsafe) and is at rest before the restart;
    its planner has it lost from ``command_timeout`` (0.25 s) after the death until the first
    cycle at or after 6.5 s, and every agent agrees on a stop meanwhile; afterwards the new
    follower drives it (it moves again, where the failsafe would keep it at rest) and nobody
    came within 2 r."""
    back = 6.5
    sc = replace(load_mission(SC1), duration=back + 4.0)
    rec = Flight(2)
    sim = MissionSim(sc, follower_dies=(2, 3.0, back), recorder=rec)
    m = sim.run()
    D, dt = sc.dimension, 1.0 / sc.control_rate
    v_lim, a_lim, j_lim = sc.leader_limits
    t = np.array([r[0] for r in rec.ticks]) + dt           # the state after each tick
    v = np.array([r[1][D:] for r in rec.ticks])
    a = np.array([r[2] for r in rec.ticks])
    braking = (t >= 3.0 + 0.05 + dt) & (t < back)
    speed = np.linalg.norm(v[braking], axis=1)
    assert speed[0] > 0.1, 'the vehicle was not flying when its follower died'
    assert speed[-1] < 1e-9, f'the vehicle not at rest {back - 3.0:g} s after: {speed[-1]:.3g}'
    assert np.abs(a[braking]).max() <= a_lim + 1e-9
    assert np.abs(np.diff(a[braking], axis=0)).max() / dt <= j_lim + 1e-6
    restarted = min(t0 for t0, *_ in rec.rows if t0 >= back)
    for t0, i, lost, stop in rec.rows:
        if i == 2:
            assert lost == (3.25 <= t0 < restarted), (t0, lost)
        if 3.25 + 1.0 / sc.planner_rate <= t0 < restarted:
            assert stop, (t0, i)
    later = np.linalg.norm(v[t >= restarted], axis=1)       # the failsafe holds it at rest
    assert later.max() > 0.01, 'the new follower did not fly the vehicle again'
    assert m['min_inter_agent_distance'] >= m['separation_required'], m


def test_a_failsafe_leader_wins_over_an_isolated_one_and_any_stop():
    """``ProposalData.key``: a failsafe leader (a vehicle braking by itself) is agreed over an
    isolated proposer's leader, a stop, and a cheaper proposal."""
    w, segs = np.zeros((4, 2)), ()
    fs = ProposalData(4, 7, 1, 5.0, True, w, segs, stop=True, failsafe=True)
    others = [ProposalData(1, 7, 1, 0.0, True, w, segs, isolated=True),
              ProposalData(2, 7, 1, 0.0, True, w, segs, stop=True),
              ProposalData(3, 7, 1, -1.0, True, w, segs)]
    assert agreed_proposal(others + [fs]) is fs


class Leaders(Flight):
    """:class:`Flight` that also keeps, per decided cycle of every other agent, the agreed
    proposal."""

    def __init__(self, who):
        super().__init__(who)
        self.agreed = []

    def decided(self, t0, agent, cycle_s):
        super().decided(t0, agent, cycle_s)
        if agent.id != self.who:
            self.agreed.append((t0, agent.id, agent.machine.agreed,
                                agent.machine.formation))


def test_while_a_dead_follower_s_vehicle_brakes_every_slot_brakes_with_it():
    """Agent 3's follower dies at 6.3 s in Scenario 1's square, flying. From the first cycle
    its planner has the vehicle lost until the vehicle rests, every other agent agrees on the
    failsafe leader, and over each such cycle the agreed leader plus agent 3's slot offset is
    where agent 3's vehicle is (to 1 mm): every slot w + Δp_k keeps the template's spacing to
    the braking vehicle, so the slot behind it cannot run into it. (A plain stop of the agreed
    leader, begun later from an accelerating leader, ran the slot behind 0.13 m farther than
    the vehicle in Scenario 2's line.)"""
    sc = replace(load_mission(SC1), duration=11.0)
    who, dies = 3, 6.3
    rec = Leaders(who)
    MissionSim(sc, follower_dies=(who, dies, np.inf), recorder=rec).run()
    slot = sc.ids.index(who)
    pos = {round(t + 1.0 / sc.control_rate, 6): x[:sc.dimension] for t, x, _ in rec.ticks}
    lost_from = min(t0 for t0, i, lost, _ in rec.rows if i == who and lost)
    checked = 0
    period = 1.0 / sc.planner_rate
    for t0, i, agreed, formation in rec.agreed:
        if t0 < lost_from:
            continue
        assert agreed.failsafe and agreed.agent_id == who, (t0, i, agreed)
        offset = np.asarray(sc.formations[formation].offsets, float)[slot]
        lead = (t0, agreed.start, agreed.segments)
        for t in np.arange(t0, t0 + period, 0.05):
            gap = np.linalg.norm(leader_position(lead, t) + offset - pos[round(t, 6)])
            assert gap <= 1e-3, (t0, i, t, gap)
            checked += 1
    assert checked > 100, checked
