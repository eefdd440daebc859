"""``MissionSim(follower_dies=...)``: a follower process killed and restarted, as
``test_restarts.py`` kills one, in one process; ``bench follower-deaths`` flies it at random
moments."""
from dataclasses import replace

import numpy as np
import pytest

from zeppelin_swarm import cli
from zeppelin_swarm.agent.ops import CommandLossBrake
from zeppelin_swarm.agent.targets import leader_position
from zeppelin_swarm.agent.tracking import planner_bounds
from zeppelin_swarm.planning.primitives import PrimitiveGenerator
from zeppelin_swarm.planning.trajectories import trajectory_of
from zeppelin_swarm.planning.protocol import ProposalData, agreed_proposal, as_segments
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


def test_a_dead_follower_s_vehicle_brakes_by_itself_every_slot_with_it_and_flies_again():
    """Agent 3's follower dies at 6.3 s in Scenario 1's square, flying, and a new one starts at
    9.8 s. From the failsafe's hold (0.05 s) on the vehicle brakes by itself within the leader's
    acceleration and jerk limits (the plant's failsafe) and is at rest before the restart. Its
    planner has it lost from ``command_timeout`` (0.25 s) after the death until the first cycle
    at or after the restart. Meanwhile every other agent agrees on the failsafe leader, and
    over each such cycle the agreed leader plus agent 3's slot offset is where agent 3's
    vehicle is (to 1 mm): every slot w + dp_k keeps the template's spacing to the braking
    vehicle, so the slot behind it cannot run into it. (A plain stop of the agreed leader,
    begun later from an accelerating leader, ran the slot behind 0.13 m farther than the
    vehicle in Scenario 2's line.) Afterwards the new follower drives the vehicle (it moves
    again, where the failsafe would keep it at rest) and nobody came within 2 r."""
    who, dies, back = 3, 6.3, 9.8
    sc = replace(load_mission(SC1), duration=back + 4.0)
    rec = Leaders(who)
    m = MissionSim(sc, follower_dies=(who, dies, back), recorder=rec).run()
    D, dt, period = sc.dimension, 1.0 / sc.control_rate, 1.0 / sc.planner_rate
    _, a_lim, j_lim = sc.leader_limits
    t = np.array([r[0] for r in rec.ticks]) + dt           # the state after each tick
    p = np.array([r[1][:D] for r in rec.ticks])
    v = np.array([r[1][D:] for r in rec.ticks])
    a = np.array([r[2] for r in rec.ticks])
    # the vehicle's own brake
    braking = (t >= dies + 0.05 + dt) & (t < back)
    speed = np.linalg.norm(v[braking], axis=1)
    assert speed[0] > 0.1, 'the vehicle was not flying when its follower died'
    assert speed[-1] < 1e-9, f'the vehicle not at rest {back - dies:g} s after: {speed[-1]:.3g}'
    assert np.abs(a[braking]).max() <= a_lim + 1e-9
    assert np.abs(np.diff(a[braking], axis=0)).max() / dt <= j_lim + 1e-6
    # its planner has it lost until the restart; every agent stops meanwhile
    restarted = min(t0 for t0, *_ in rec.rows if t0 >= back)
    for t0, i, lost, stop in rec.rows:
        if i == who:
            assert lost == (dies + 0.25 <= t0 < restarted), (t0, lost)
        if dies + 0.25 + period <= t0 < restarted:
            assert stop, (t0, i)
    # every slot brakes with it: the agreed leader + its offset is the vehicle
    slot = sc.ids.index(who)
    pos = {round(tk, 6): pk for tk, pk in zip(t, p)}
    checked = 0
    for t0, i, agreed, formation in rec.agreed:
        if not dies + 0.25 <= t0 < restarted:
            continue
        assert agreed.failsafe and agreed.agent_id == who, (t0, i, agreed)
        offset = np.asarray(sc.formations[formation].offsets, float)[slot]
        lead = (t0, agreed.start, agreed.segments)
        for tt in np.arange(t0, t0 + period, 0.05):
            gap = np.linalg.norm(leader_position(lead, tt) + offset - pos[round(tt, 6)])
            assert gap <= 1e-3, (t0, i, tt, gap)
            checked += 1
    assert checked > 100, checked
    # the new follower flies it again
    assert np.linalg.norm(v[t >= restarted], axis=1).max() > 0.01, (
        'the new follower did not fly the vehicle again')
    assert m['min_inter_agent_distance'] >= m['separation_required'], m


def test_mission_follower_dies_and_vehicle_lost_options_refuse_what_they_cannot_fly(capsys):
    """``--follower-dies`` and ``--vehicle-lost`` with a bad form, an agent not in the file, or
    T2 <= T1: exit 2, one line naming the option, no traceback."""
    for option in ('--follower-dies', '--vehicle-lost'):
        for arg in ('4', '4@9', 'x@1-2', '9@1-2', '1,2@1-2', '4@3-2'):
            with pytest.raises(SystemExit) as stop:
                cli.main(['mission', SC1, option, arg])
            err = capsys.readouterr().err.strip().splitlines()
            assert stop.value.code == 2, (option, arg, err)
            assert option in err[-1] and not any('Traceback' in x for x in err), (arg, err)


def test_a_vehicle_s_failsafe_brakes_as_its_planner_predicts_on_a_derated_map():
    """The plant's and bridge's failsafe (``CommandLossBrake.of_mission``) brakes at the
    leader's limits as ``planner_bounds`` derates them, the limits the planner predicts the
    brake at (``CycleMachine._failsafe_leader``: its slot is that brake): on a file whose
    ``planner.leader_limits`` are derated, the two agree to 1e-9 m (at the file's limits the
    vehicle would stop short of its slot)."""
    sc = replace(load_mission(SC1), leader_limits=(1.0, 1.0, 0.5))
    bounds = planner_bounds(sc)
    assert bounds.leader_derated, bounds
    pva = np.array([[1.0, 2.0], [0.3, -0.2], [0.2, 0.1]])          # within the limits
    fs = CommandLossBrake.of_mission(sc, 2)
    fs.begin(0.0, pva)
    predicted = trajectory_of(pva, as_segments(
        PrimitiveGenerator(2, *bounds.leader_limits).brake(pva).segments))
    for t in np.linspace(0.0, 6.0, 61):
        assert np.linalg.norm(fs.state(t)[0] - predicted.sample([t])[0][0]) <= 1e-9, t
