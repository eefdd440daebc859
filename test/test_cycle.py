"""The Section 4.4 cycle state machine: agreement, formation switching, modes, message loss."""
import numpy as np
import pytest

from zeppelin_swarm.agent.rounds import run_cycle
from zeppelin_swarm.planning.cycle import CycleMachine
from zeppelin_swarm.planning.cycle_state import CycleSettings
from zeppelin_swarm.planning.trajectories import trajectory_of
from zeppelin_swarm.planning.protocol import Mode, MPCResult, ProposalData
from zeppelin_swarm.planning.formations import Formations, Template
from zeppelin_swarm.planning.primitives import PrimitiveGenerator
from zeppelin_swarm.planning.world import World, box_vertices

SQUARE = Template('square', np.array([[-0.3, -0.3], [0.3, -0.3], [0.3, 0.3], [-0.3, 0.3]]))
# slots ordered so that no two agents cross in the switch (1, 4 on the left, 2, 3 on the right)
LINE = Template('line', np.array([[-0.45, 0.0], [0.15, 0.0], [0.45, 0.0], [-0.15, 0.0]]))
FORMS = Formations([SQUARE, LINE])
# an open area with a 0.7 m wide corridor for x in [4, 8]: the square (0.6 m + 2 x 0.1 m) cannot
# pass, the line can
WORLD = World([0, -2], [12, 2], [box_vertices([4, -2], [8, -0.35]),
                                 box_vertices([4, 0.35], [8, 2])])
RING = {1: [4], 2: [1], 3: [2], 4: [3]}          # directed ring 1 -> 2 -> 3 -> 4 -> 1, d = 3
SENSING, RADIUS, HORIZON = 2.0, 0.1, 1.0
# The regions are cut to what the agents see (the polytope inscribed in the sensing ball,
# inradius R cos(pi/8)), so a real leader PSO slows until its slots over the horizon stay in
# sight: the fake cruise below flies at that speed for the line (the rearmost agent 0.9 m
# behind the front slot), not faster
SPEED = 0.8
assert SPEED * HORIZON <= SENSING * np.cos(np.pi / 8) - RADIUS - 0.9
BRAKE = PrimitiveGenerator(2, 2.0, 4.0, 8.0)


def cruise(cost_of, jerk_of=None):
    """A leader proposer flying +x at SPEED (zero jerk, or ``jerk_of(agent_id)``); cost
    chosen per agent."""
    def propose(agent_id):
        jerk = np.zeros(2) if jerk_of is None else jerk_of(agent_id)

        def f(t0, start, region, formation, offsets, stop=False):
            if stop:                 # a brake to rest (and costlier than any cruise)
                return MPCResult(99.0, True, BRAKE.brake(start[:3]).segments)
            return MPCResult(cost_of(agent_id), True, ((2.0, jerk),))
        return f
    return propose


def ahead(t0, w0, formation):
    """The swarm heads +x: points 0.5, 1 and 1.5 m ahead of the leader."""
    return w0[0] + np.outer([0.5, 1.0, 1.5], [1.0, 0.0])


def make(cost_of=lambda i: 1.0, feasible=True, diameter=3, ins=RING, upgrade_hold=2,
         peer_timeout=np.inf, peer_dead=np.inf, follower_brake_after=np.inf, jerk_of=None):
    settings = CycleSettings(dimension=2, bounds=WORLD.bounds, agent_radius=RADIUS,
                             sensing_radius=SENSING, formation_every=2, dt3=0.5,
                             horizon=HORIZON,
                             upgrade_hold=upgrade_hold, transition_limits=(2.0, 4.0, 8.0),
                             peer_timeout=peer_timeout, peer_dead=peer_dead,
                             follower_brake_after=follower_brake_after)
    calls = []

    def plan_agent(t0, start, goal, region, peers, stop=False):
        calls.append((t0, goal, region, peers))
        return MPCResult(0.0, True, ((1.0, np.zeros(2)),))

    w0 = np.zeros((4, 2))
    w0[0], w0[1, 0] = [1.0, 0.0], SPEED
    propose = cruise(cost_of, jerk_of)
    planners = {}
    for i in ins:
        leader = (propose(i) if feasible
                  else (lambda t0, s, r, f, o: MPCResult(np.inf, False, ())))
        planners[i] = CycleMachine(i, i - 1, ins[i], diameter, FORMS, settings, leader,
                                   plan_agent, (0.0, w0), formation='square',
                                   lookahead=ahead)
    return planners, calls


def on_slots(planners, t0):
    """Agents that track perfectly: on the slot of the template they fly (or switch to)."""
    states = {}
    for i, ap in planners.items():
        t, w, segs = ap.leader
        p, v, a, _ = trajectory_of(w, segs).sample([t0 - t])
        name = ap.formation or 'square'
        states[i] = np.vstack([p[0] + FORMS[name].offsets[i - 1], v[0], a[0]])
    return states


def fly(planners, cycles, deliver=None, trace=None):
    log = []
    for c in range(cycles):
        t0 = 0.25 * c
        refs = run_cycle(planners, c, t0, on_slots(planners, t0), WORLD.obstacle_vertices,
                         deliver)
        log.append((t0, refs))
        if trace is not None:
            trace.append((planners[1].transition, planners[1].leader))
    return log


def test_everyone_agrees_on_min_cost_proposal_ties_by_id():
    costs = {1: 3.0, 2: 1.0, 3: 2.0, 4: 1.0}          # 2 and 4 tie: 2 wins
    planners, _ = make(cost_of=costs.get)
    fly(planners, 1)
    bests = {i: ap.agreed for i, ap in planners.items()}
    assert {b.agent_id for b in bests.values()} == {2}
    leaders = [ap.leader for ap in planners.values()]
    assert all(leader[0] == 0.0 and len(leader[2]) == 1 for leader in leaders)
    commons = [ap.outcome.common for ap in planners.values()]
    pts = np.random.default_rng(0).uniform(WORLD.lo, WORLD.hi, (3000, 2))
    member = [c.contains(pts) for c in commons]
    assert all(np.array_equal(member[0], m) for m in member[1:])
    # the common region is the exact intersection of the four own regions
    own = np.all([ap.outcome.region.contains(pts) for ap in planners.values()], axis=0)
    assert np.array_equal(own, member[0])


def test_formation_switches_square_line_square_through_corridor():
    planners, calls = make()
    trace = []
    log = fly(planners, 50, trace=trace)         # leader from x = 1 to x = 10.8
    seq = []
    for c, (t0, refs) in enumerate(log):
        modes = {(r.mode, r.formation) for r in refs.values()}
        assert len(modes) == 1, f'agents disagree at t0={t0}: {modes}'
        mode, name = modes.pop()
        x = 1.0 + SPEED * t0
        if mode == Mode.FORMATION and c % 2 == 0:
            # on a formation cycle, the flown template fits the common region at t0 + dt3
            for ap in planners.values():
                p3 = trajectory_of(*ap.leader[1:]).sample([t0 + 0.5 - ap.leader[0]])[0][0]
                assert FORMS.fits_all(ap.outcome.common, p3, 0.1)[FORMS.index(name)]
            if 4.0 <= x <= 8.0:
                assert name == 'line'
        seq.append((round(x, 2), int(mode), name))
    names = [n for _, m, n in seq if m == Mode.FORMATION]
    collapsed = [n for k, n in enumerate(names) if k == 0 or names[k - 1] != n]
    assert collapsed == ['square', 'line', 'square'], seq
    assert any(m == Mode.TRANSITION for _, m, _ in seq)
    # a switch is each agent's own MPC plan: its moving slot, leader + offset, which starts on
    # the old slot, ends on the new one and keeps (25) between the agents
    switched = 0
    for (t0, refs), (trans, leader) in zip(log, trace):
        if all(r.mode == Mode.TRANSITION for r in refs.values()):
            times = np.linspace(0.0, 4.0, 81)
            pos = np.array([trajectory_of(r.start, r.segments).sample(times)[0]
                            for r in refs.values()])                        # (N, T, D)
            gaps = np.linalg.norm(pos[:, None] - pos[None], axis=3)
            gaps[np.arange(4), np.arange(4)] = np.inf
            assert gaps.min() >= 0.2
            if trans is not None and trans.start_time == t0:
                switched += 1
                lead = trajectory_of(*leader[1:]).sample(times)[0]
                for i, r in refs.items():
                    np.testing.assert_allclose(pos[i - 1, 0], lead[0] + trans.old[i - 1],
                                               atol=1e-9)
                    end = times >= trans.s.duration
                    np.testing.assert_allclose(pos[i - 1, end], lead[end] + trans.new[i - 1],
                                               atol=1e-9)
    assert switched >= 1


def test_no_feasible_proposal_holds():
    planners, _ = make(feasible=False)
    log = fly(planners, 2)
    assert all(r.mode == Mode.HOLD and not r.segments for _, refs in log for r in refs.values())


def test_a_hold_without_a_plan_brakes_at_the_agents_limits():
    """No feasible leader (nothing to fly): with a ``brake`` the HOLD reference is the
    time-optimal stop from the agent's own moving state -- it starts there (continuous), ends
    at rest and keeps the limits -- and is published as the agent's plan for (25)."""
    from zeppelin_swarm.planning.primitives import PrimitiveGenerator
    gen = PrimitiveGenerator(2, 1.8, 1.8, 0.9)
    planners, _ = make(feasible=False)
    for ap in planners.values():
        ap._brake = lambda start: gen.brake(start).segments
    log = fly(planners, 1)
    states = on_slots(planners, 0.0)                    # moving at SPEED along +x
    for i, ref in log[0][1].items():
        assert ref.mode == Mode.HOLD and ref.segments
        traj = trajectory_of(ref.start, ref.segments)
        np.testing.assert_allclose(ref.start[:3], states[i], atol=1e-12)
        p, v, a, j = traj.sample(np.linspace(0.0, traj.duration + 1.0, 400))
        np.testing.assert_allclose(v[-1], 0.0, atol=1e-9)
        np.testing.assert_allclose(a[-1], 0.0, atol=1e-9)
        assert np.abs(a).max() <= 1.8 + 1e-9 and np.abs(j).max() <= 0.9 + 1e-9
        assert planners[i].plan is not None and planners[i].plan.segments == ref.segments


def test_peer_missing_a_round_is_left_out():
    costs = {1: 5.0, 2: 4.0, 3: 3.0, 4: 0.5}
    complete = {i: [j for j in RING if j != i] for i in RING}      # d = 1
    planners, _ = make(cost_of=costs.get, diameter=1, ins=complete)
    # agent 4's proposal round is lost: the others agree without it, 4 keeps its own
    fly(planners, 1, deliver=lambda k, j, i: not (j == 4 and k == 1))
    assert planners[4].agreed.agent_id == 4
    assert {planners[i].agreed.agent_id for i in (1, 2, 3)} == {3}
    assert all(planners[i].leader == planners[1].leader for i in (2, 3))


def test_payloads_a_round_late_still_reach_everyone_with_a_slack_round():
    """Ring of diameter 3 with 4 rounds per phase (one slack round). Agent 1's round-0
    hyperplanes reach 2 a round late (during round 1) and are merged there; agent 2's first
    proposal (round 4), the least cost, never reaches 3 (it is forwarded in round 5). Every
    agent still ends the cycle with the same common region -- the exact intersection of the
    four own regions -- and the same leader."""
    costs = {1: 5.0, 2: 0.5, 3: 3.0, 4: 4.0}
    planners, _ = make(cost_of=costs.get, diameter=4)     # slack_rounds: 1
    out = {i: ap.start_cycle(0, 0.0, on_slots(planners, 0.0)[i], WORLD.obstacle_vertices).outgoing
           for i, ap in planners.items()}
    late = None
    for k in range(planners[1].rounds(0)):
        for i, ap in planners.items():
            for j in ap.in_neighbors:
                if (k, j, i) == (0, 1, 2):
                    late = out[j]
                elif (k, j, i) != (4, 2, 3):
                    ap.receive(k, j, out[j])
        if k == 1:
            assert planners[2].receive(0, 1, late)    # round 0's payload, during round 1
        out = {i: ap.finish_round(k) for i, ap in planners.items()}
    assert planners[2].merged_late == 1
    assert {ap.agreed.agent_id for ap in planners.values()} == {2}
    assert all(ap.leader == planners[1].leader for ap in planners.values())
    pts = np.random.default_rng(1).uniform(WORLD.lo, WORLD.hi, (3000, 2))
    own = np.all([ap.outcome.region.contains(pts) for ap in planners.values()], axis=0)
    for ap in planners.values():
        assert np.array_equal(ap.outcome.common.contains(pts), own)
    assert not planners[2].receive(0, 1, late)         # the cycle is decided: refused


def test_after_a_hold_an_agent_off_its_slot_flies_back_by_its_own_mpc():
    """A HOLD may stop an agent anywhere; law (6) alone would then fly it straight at its slot,
    through whatever lies between. The next formation cycle is a TRANSITION (own MPC back to
    the slot) until the agent is settled, as after individual flight."""
    planners, calls = make()
    fly(planners, 2)
    assert all(ap.mode == Mode.FORMATION for ap in planners.values())
    for ap in planners.values():
        ap.mode = Mode.HOLD
    states = on_slots(planners, 0.5)
    states[2] = states[2] + np.array([[0.0, 0.5], [0.0, 0.0], [0.0, 0.0]])   # 0.5 m off
    run_cycle(planners, 2, 0.5, states, WORLD.obstacle_vertices)
    assert planners[2].mode == Mode.TRANSITION and planners[2].plan is not None
    assert len(calls) == 1                            # only agent 2 plans its way back
    assert all(planners[i].mode == Mode.FORMATION for i in (1, 3, 4))


def test_stale_or_foreign_payloads_are_refused():
    planners, _ = make()
    ap = planners[2]
    out = {i: p.start_cycle(0, 0.0, on_slots(planners, 0.0)[i], WORLD.obstacle_vertices).outgoing
           for i, p in planners.items()}
    assert not ap.receive(0, 3, out[3])          # 3 is not an in-neighbour of 2
    assert not ap.receive(1, 1, out[1])          # wrong round
    assert ap.receive(0, 1, out[1])
    assert not ap.receive(0, 1, out[1])          # twice
    assert ap.missing() == set()
    assert ap.rejected == 3
    with pytest.raises(ValueError):
        ap.finish_round(2)


def test_a_silent_peer_stops_the_swarm_until_it_is_heard_again():
    """A peer heard from in no cycle for more than ``peer_timeout`` is lost: the agent that
    finds it proposes a stop, the stop wins the agreement over every cheaper proposal, and the
    whole swarm flies the stop; once the peer is heard again the swarm plans normally."""
    costs = {1: 3.0, 2: 1.0, 3: 2.0, 4: 4.0}
    planners, _ = make(cost_of=costs.get, peer_timeout=0.6, peer_dead=1.5)
    fly(planners, 3)                                   # cycles 0-2, t0 = 0 .. 0.5
    assert not any(ap.liveness.lost or ap.outcome.stopped for ap in planners.values())
    silent = planners.pop(3)                           # agent 3's planner stops
    for c in range(3, 8):                              # t0 = 0.75 .. 1.75
        t0 = 0.25 * c
        run_cycle(planners, c, t0, on_slots(planners, t0), WORLD.obstacle_vertices)
        heard_for = t0 - 0.5                           # 3 last heard in the cycle at 0.5
        assert planners[4].liveness.lost == ({3} if heard_for > 0.6 else set())
        stopped = {i: ap.outcome.stopped for i, ap in planners.items()}
        assert set(stopped.values()) == {heard_for > 0.6}, (t0, stopped)
        if heard_for > 0.6:                            # 4's stop beat 2's cheaper proposal
            assert {ap.agreed.agent_id for ap in planners.values()} == {4}
            assert all(ap.agreed.stop and ap.leader == planners[1].leader
                       for ap in planners.values())
    planners[3] = silent                               # it is back
    fly_from = 8
    for c in (fly_from, fly_from + 1):
        t0 = 0.25 * c
        run_cycle(planners, c, t0, on_slots(planners, t0), WORLD.obstacle_vertices)
    assert not any(ap.liveness.lost or ap.outcome.stopped for ap in planners.values())
    assert {ap.agreed.agent_id for ap in planners.values()} == {2}


def _at(leader, times):
    """Positions (T, D) of a leader ``(start_time, start, segments)`` at absolute ``times``."""
    t_l, w_l, segs = leader
    return trajectory_of(w_l, segs).sample(np.asarray(times) - t_l)[0]


def test_the_agent_whose_only_in_neighbour_died_is_followed_back_onto_the_dead_ones_leader():
    """Planner 3 of the ring dies after cycle 2. Agent 4 hears no in-neighbour, so no proposal
    but its own, flagged ``isolated``: it wins wherever it is forwarded though agent 2's is
    cheaper, so the survivors fly one leader (with the cheapest winning, 4 flew its own and 1
    and 2 two others: three leaders). The first such cycle it is a fresh proposal (one lost
    cycle of payloads looks the same); from the second on it is the leader agreed before the
    silence, the one planner 3's follower flies on, so the survivors' slots keep the template's
    spacing to its slot until 3 is found lost; the stop after that wins the same way."""
    costs = {1: 3.0, 2: 1.0, 3: 2.0, 4: 4.0}
    jerks = {i: np.array([0.05 * i, -0.02 * i]) for i in costs}     # a leader per proposer
    planners, _ = make(cost_of=costs.get, jerk_of=jerks.get, peer_timeout=1.0, peer_dead=3.0)
    fly(planners, 3)
    assert not any(ap.agreed.isolated for ap in planners.values())
    assert {ap.agreed.agent_id for ap in planners.values()} == {2}
    dead = planners.pop(3).leader                      # what its follower flies on
    for c in range(3, 9):                              # t0 = 0.75 .. 2.0; lost from 1.75
        t0 = 0.25 * c
        run_cycle(planners, c, t0, on_slots(planners, t0), WORLD.obstacle_vertices)
        agreed = {i: ap.agreed for i, ap in planners.items()}
        assert {a.agent_id for a in agreed.values()} == {4} and agreed[4].isolated, (t0, agreed)
        assert all(ap.leader == planners[4].leader for ap in planners.values()), t0
        stop = t0 - 0.5 > 1.0
        assert all(a.stop == stop for a in agreed.values()), t0
        if c > 3 and not stop:
            ahead = t0 + np.linspace(0.0, 1.0, 21)
            np.testing.assert_allclose(_at(planners[4].leader, ahead), _at(dead, ahead),
                                       atol=1e-9)


def _agent_3_dead_and_a_new_planner():
    """Agent 3's planner dead (found dead by cycle 12) while its peers fly towards target 2,
    and a new planner for it (the initial leader, target 0) that joins: ``(planners without
    3, the new one)``; agent 2 proposes the cheapest leader."""
    costs = {1: 3.0, 2: 1.0, 3: 2.0, 4: 4.0}
    planners, _ = make(cost_of=costs.get, peer_timeout=0.6, peer_dead=1.5)
    for ap in planners.values():
        ap.target = 2
    fly(planners, 3)
    planners.pop(3)
    for c in range(3, 12):
        run_cycle(planners, c, 0.25 * c, on_slots(planners, 0.25 * c), WORLD.obstacle_vertices)
    fresh = make(cost_of=costs.get, peer_timeout=0.6, peer_dead=1.5)[0][3]
    fresh.join()
    return planners, fresh


def test_a_restarted_planner_joins_the_swarm_in_flight():
    """Agent 3's planner dies, is found dead, and a new one (the initial leader, target 0)
    starts while its peers fly: its new start revives it; until it holds the peers' agreement
    and is back on its slot every agent flies the stop (its own proposal can never win); it
    takes the agreed leader, template and target, and once on its slot the swarm flies on."""
    planners, fresh = _agent_3_dead_and_a_new_planner()
    assert planners[4].liveness.dead == {3}
    for i in (1, 2, 4):
        planners[i].peer_restarted(3)
    assert not planners[4].liveness.dead
    planners[3] = fresh
    stopped, joined_at = [], None
    for c in range(12, 20):
        t0 = 0.25 * c
        run_cycle(planners, c, t0, on_slots(planners, t0), WORLD.obstacle_vertices)
        stopped.append(all(ap.outcome.stopped for ap in planners.values()))
        assert fresh.agreed.agent_id != 3 or not fresh.agreed.adopted
        if joined_at is None and not fresh.joining:
            joined_at = c
    assert joined_at is not None, 'never joined'
    assert all(stopped[:joined_at - 12 + 1]), stopped        # stopped until it joined
    assert not stopped[-1], stopped                          # and flies on after
    assert fresh.target == 2 and fresh.formation == 'square' and fresh.mode == Mode.FORMATION
    assert fresh.leader == planners[1].leader


def test_a_joiner_takes_the_agreement_of_a_peer_that_flies_back_to_its_slot_too():
    """A peer off its slot when a planner restarts flies back to its slot too and flags
    ``joining`` (``_resettle``), but it holds the swarm's leader: the joiner adopts its agreed
    proposal when that one wins. Found in-process (Scenario 1, agent 1 dead at 18 s): the
    winning proposal was such a peer's, the joiner waited for one not flagged joining, and
    the two kept each other stopped for the rest of the flight."""
    planners, fresh = _agent_3_dead_and_a_new_planner()
    planners[2].mode = Mode.HOLD                 # agent 2, the cheapest proposer, off its slot
    for i in (1, 2, 4):
        planners[i].peer_restarted(3)
    assert planners[2].joining                   # it flies back to its slot first too
    planners[3] = fresh
    adopted_from = set()
    for c in range(12, 20):
        t0 = 0.25 * c
        run_cycle(planners, c, t0, on_slots(planners, t0), WORLD.obstacle_vertices)
        if fresh.listening is False and not adopted_from:
            adopted_from.add(fresh.agreed.agent_id)
    assert adopted_from == {2}, adopted_from
    assert not fresh.joining and fresh.mode == Mode.FORMATION, 'never joined'
    assert fresh.target == 2 and fresh.leader == planners[1].leader


def test_a_peer_lost_for_longer_than_peer_dead_keeps_the_swarm_stopped():
    """Back after more than ``peer_dead`` (resumed from a stall, with a plan the swarm has
    left): the stop stays, and the returning agent, which hears its peers again at once, takes
    it from their proposals and holds."""
    costs = {1: 3.0, 2: 1.0, 3: 2.0, 4: 4.0}
    planners, _ = make(cost_of=costs.get, peer_timeout=0.6, peer_dead=1.5)
    fly(planners, 3)
    silent = planners.pop(3)
    for c in range(3, 12):                             # 3 quiet from 0.5 to 2.75 s
        t0 = 0.25 * c
        run_cycle(planners, c, t0, on_slots(planners, t0), WORLD.obstacle_vertices)
    assert planners[4].liveness.dead == {3}
    planners[3] = silent
    for c in range(12, 16):
        t0 = 0.25 * c
        run_cycle(planners, c, t0, on_slots(planners, t0), WORLD.obstacle_vertices)
        assert all(ap.outcome.stopped for ap in planners.values())
    assert planners[4].liveness.lost == {3} and not planners[3].liveness.lost
    assert {ap.agreed.agent_id for ap in planners.values()} == {4}
    # the returning agent knows it was away: its out-of-date leader is never proposed as a
    # feasible plan, and it holds where its vehicle is
    assert planners[3].liveness.stale and planners[3].mode == Mode.HOLD
    assert not planners[3].agreed.feasible or planners[3].agreed.agent_id != 3


def test_an_agent_whose_follower_braked_after_missed_deadlines_flies_back_to_its_slot():
    """Deadlines missed in a row for ``follower_brake_after``: the follower has braked its
    reference, so the agent is off its slot and flies back by its own MPC (TRANSITION, checked
    in its region), not the slot straight through whatever lies between (FORMATION). The same
    offset after a shorter gap is a tracking error, flown on in FORMATION."""
    for gap, expected in ((3, Mode.FORMATION), (5, Mode.TRANSITION)):
        planners, calls = make(follower_brake_after=1.0)
        fly(planners, 4)                                     # cycles 0-3, 0.25 s apart
        assert all(ap.mode == Mode.FORMATION for ap in planners.values())
        c = 3 + gap                                          # the cycles between were missed
        t0 = 0.25 * c
        states = on_slots(planners, t0)
        states[1][0] += np.array([-0.2, 0.0])                # behind its slot, as braked
        calls.clear()
        run_cycle(planners, c, t0, states, WORLD.obstacle_vertices)
        assert planners[1].mode == expected, (gap, planners[1].mode)
        assert all(planners[i].mode == Mode.FORMATION for i in (2, 3, 4))
        assert bool(calls) == (expected == Mode.TRANSITION)  # the own MPC planned the way back


def test_an_agent_that_adopts_a_leader_away_from_its_own_flies_back_to_its_slot():
    """After a partition, say, an agent that flew its own leader adopts the swarm's, which
    starts elsewhere: its slot jumps under it. Flying that slot by law (6) from where the
    vehicle is would cross the swarm (0.95 m after a 3 s partition, 0.05 m from a peer), so it
    flies back by its own MPC (TRANSITION, checked in its region), and only a leader within
    ``settle_tol`` of its own (a few mm, agents that decided on different proposals) is flown
    on in FORMATION."""
    complete = {i: [j for j in RING if j != i] for i in RING}
    for shift, expected in ((0.01, Mode.FORMATION), (0.5, Mode.TRANSITION)):
        planners, calls = make(cost_of={1: 1.0, 2: 2.0, 3: 3.0, 4: 4.0}.get, diameter=1,
                               ins=complete)
        fly(planners, 2)
        assert all(ap.mode == Mode.FORMATION for ap in planners.values())
        t, w, segs = planners[4]._leader               # agent 4 flew a leader of its own
        w = w.copy()
        w[0] += [0.0, shift]
        planners[4]._leader = (t, w, segs)
        states = on_slots(planners, 0.5)                # on the slot of the leader it flew
        calls.clear()
        run_cycle(planners, 2, 0.5, states, WORLD.obstacle_vertices)
        assert {ap.agreed.agent_id for ap in planners.values()} == {1}
        assert planners[4].mode == expected, (shift, planners[4].mode)
        assert all(planners[i].mode == Mode.FORMATION for i in (1, 2, 3))
        assert len(calls) == (expected == Mode.TRANSITION)   # only agent 4's way back
