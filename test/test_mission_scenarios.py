"""The paper's Section 5 scenarios flown by the in-process mission simulator.

Every property is checked on the simulator's recorded trajectories (positions, velocities,
accelerations, jerks of the followers at the control rate; the agreed virtual leader; each
agent's mode and template per planner cycle), not on its summary flags.
"""
import numpy as np
import pytest

from zeppelin_swarm.agent.tracking import planner_bounds
from zeppelin_swarm.planning.protocol import Mode
from zeppelin_swarm.scenario.mission import load_mission
from zeppelin_swarm.sim.mission import run_mission

pytestmark = pytest.mark.slow


def flown(name):
    sc = load_mission(f'config/scenarios/{name}.yaml')
    metrics, sim = run_mission(sc)
    log = sim.log
    P, V, A, J = (np.array(log[k]) for k in ('p', 'v', 'a', 'j'))      # (T, N, D)
    return sc, sim, metrics, P, V, A, J, np.array(log['leader'])


def check_safe_and_limits(sc, P, V, A, J):
    N, D = P.shape[1:]
    gaps = np.linalg.norm(P[:, :, None] - P[:, None], axis=3)
    gaps[:, np.arange(N), np.arange(N)] = np.inf
    assert gaps.min() >= 2 * sc.agent_radius, 'two agents closer than twice the agent radius'
    assert sc.world.clearance(P.reshape(-1, D)).min() >= sc.agent_radius, 'obstacle hit'
    assert sc.world.in_area(P.reshape(-1, D), sc.agent_radius).all(), 'left the area'
    # per-axis limits of (23) (ruckig's and the actuator's limits are per axis)
    assert np.abs(V).max() <= sc.v_max
    assert np.abs(A).max() <= sc.a_max + 1e-9
    assert np.abs(J).max() <= sc.j_max + 1e-9


def check_targets(sc, sim, P, lead):
    # the virtual leader enters every target's radius, in order
    k = 0
    for p in lead:
        if k < len(sc.targets) and np.linalg.norm(p - sc.targets[k]) <= sc.target_radius:
            k += 1
    assert k == len(sc.targets), f'leader reached only {k} of {len(sc.targets)} targets'
    # ... and the agents end in their slots around the last target
    offsets = sc.formations[sim.agents[0].machine.formation].offsets
    assert np.linalg.norm(P[-1] - offsets - sc.targets[-1], axis=1).max() <= 0.3


def slot_errors(sc, sim, P, lead):
    """Per cycle: (t, formation, max over agents of |p_i - (p_0 + Δp_i)|) while every agent
    is in FORMATION on the same template."""
    t = np.array(sim.log['t'])
    out = []
    for t0, modes, names in sim.log['cycles']:
        if set(modes) == {int(Mode.FORMATION)} and len(set(names)) == 1:
            n = min(int(np.searchsorted(t, t0)), len(t) - 1)
            err = np.linalg.norm(P[n] - sc.formations[names[0]].offsets - lead[n], axis=1).max()
            out.append((t0, names[0], err))
    return out


def test_scenario1_keeps_the_square_and_reaches_every_target():
    sc, sim, metrics, P, V, A, J, lead = flown('paper_scenario1')
    check_safe_and_limits(sc, P, V, A, J)
    check_targets(sc, sim, P, lead)
    for t0, modes, names in sim.log['cycles']:
        assert set(names) == {'square'} and set(modes) == {int(Mode.FORMATION)}, \
            f'at t={t0}: modes {modes}, templates {names}'
    errs = [e for _, _, e in slot_errors(sc, sim, P, lead)]
    # the room the planner keeps for the followers' tracking error, the bound computed from
    # their design, covers it (observer (5) at mu = 8; at mu = 2 the slot error reached 0.1 m)
    assert max(errs) <= planner_bounds(sc).own, 'slot error beyond the bound the planner keeps'
    assert metrics['reached_all_targets']
    # the flight ends settle_s after the swarm (not its leader) reached the last target, at the
    # first planner cycle from then on
    end, period = metrics['mission_time_s'] + sc.settle, 1.0 / sc.planner_rate
    assert end - 1e-9 <= sim.sim_s <= end + period + 1e-9, (sim.sim_s, end)


def test_scenario2_square_line_square_through_the_corridor():
    sc, sim, metrics, P, V, A, J, lead = flown('paper_scenario2')
    check_safe_and_limits(sc, P, V, A, J)
    check_targets(sc, sim, P, lead)
    cycles = sim.log['cycles']
    agreed = [names[0] for _, modes, names in cycles
              if set(modes) == {int(Mode.FORMATION)} and len(set(names)) == 1]
    collapsed = [n for k, n in enumerate(agreed) if k == 0 or agreed[k - 1] != n]
    assert collapsed == ['square', 'line', 'square'], collapsed
    # both switches are flown as transitions, and nobody holds or flies alone
    assert any(int(Mode.TRANSITION) in modes for _, modes, _ in cycles)
    assert all(set(modes) <= {int(Mode.FORMATION), int(Mode.TRANSITION)}
               for _, modes, _ in cycles)
    errs = [e for _, _, e in slot_errors(sc, sim, P, lead)]
    assert max(errs) <= planner_bounds(sc).own, 'slot error beyond the bound the planner keeps'
    # the switch to the line is decided before any agent reaches the corridor (the wall's x
    # range, between its two halves), and in the corridor every agent heads for the line
    wall_lo = sc.world.obstacles[0].vertices.min(0)
    wall_hi = sc.world.obstacles[0].vertices.max(0)
    t = np.array(sim.log['t'])
    entered = None
    for t0, modes, names in cycles:
        n = min(int(np.searchsorted(t, t0)), len(t) - 1)
        inside = (P[n, :, 0] > wall_lo[0]) & (P[n, :, 0] < wall_hi[0])
        if inside.any():
            entered = t0 if entered is None else entered
            assert set(names) == {'line'}, f'at t={t0} an agent is in the corridor: {names}'
    assert entered is not None, 'the swarm never went through the corridor'
    first_line = min(t0 for t0, _, names in cycles if 'line' in names)
    assert first_line < entered
    assert metrics['reached_all_targets']
    # as fast as the paper: the swarm (the agents' centroid, not the leader) at its first
    # target by 5 s of simulated time (Section 5)
    assert metrics['targets_reached_at_s'][0] <= 5.0, metrics['targets_reached_at_s']


def test_scenario2_leader_at_rest_inside_the_tracking_margin_moves_on():
    """Seen in a multi-process flight: the leader came to rest past the corridor at
    (4.79, 2.5) with the square's upper-right slot 0.149 m from the box's corner -- inside
    the 0.15 m the leader keeps (agent radius + tracking margin) -- and every PSO plan from
    there broke that margin at its first samples, so the swarm held for ever. The margin is
    relaxed to what the start keeps (never below the agent radius): the swarm flies on."""
    from zeppelin_swarm.agent.rounds import run_cycle
    from zeppelin_swarm.planning.trajectories import trajectory_of
    from zeppelin_swarm.agent.planning import PlanningAssembly, formation_navigation
    sc = load_mission('config/scenarios/paper_scenario2.yaml')
    nf = formation_navigation(sc)
    nf.set_target(sc.targets[2])
    planners = {i: PlanningAssembly(sc, i, nf).machine for i in sc.ids}
    lead = np.array([4.79, 2.5])
    w = np.zeros((4, 2))
    w[0] = lead
    offsets = sc.formations['square'].offsets
    for ap in planners.values():
        ap._leader = (25.0, w, ())
    states = {i: np.vstack([lead + offsets[k], np.zeros((2, 2))]) for k, i in enumerate(sc.ids)}
    for c in range(4):
        run_cycle(planners, 100 + c, 25.0 + 0.25 * c, states, sc.world.obstacle_vertices)
        for ap in planners.values():
            assert ap.mode == Mode.FORMATION, ap.outcome.hold_reason
    t, w_l, segs = planners[1].leader
    p = trajectory_of(w_l, segs).sample(np.linspace(0.0, 2.0, 41))[0]
    slots = (p[:, None, :] + offsets).reshape(-1, 2)
    assert sc.world.clearance(slots).min() >= sc.agent_radius
    assert np.linalg.norm(p[-1] - lead) > 0.05          # it moves


@pytest.mark.parametrize('seed', [1, 2, 3, 4])
def test_scenario1_with_20_percent_loss_stays_safe(seed):
    """20 % of the peer payloads lost (seeded), the scenario as shipped (no slack round): the
    swarm keeps the square to every target (an agent holds on its own last plan in a cycle
    where a peer whose plan was lost would come too close, then flies back to its slot), never closer than 2 r to a peer or r to an
    obstacle, within the limits. (Before the PSO checked its primitives past the horizon,
    seed 1 grazed a box at 0.027 m: ten cycles of fallback flew an agreed plan whose unchecked
    tail passed 0.114 m from it, and the followers' slot error did the rest.)"""
    import dataclasses
    from zeppelin_swarm.sim.mission import MissionSim
    sc = load_mission('config/scenarios/paper_scenario1.yaml')
    assert sc.slack_rounds == 0
    sc = dataclasses.replace(sc, network=dict(sc.network, loss=0.2, seed=seed))
    sim = MissionSim(sc)
    metrics = sim.run()
    log = sim.log
    P, V, A, J = (np.array(log[k]) for k in ('p', 'v', 'a', 'j'))
    assert sim.net.lost > 0.15 * sim.net.sent
    check_safe_and_limits(sc, P, V, A, J)
    assert metrics['reached_all_targets'], metrics['targets_reached_at_s']
    # the square throughout; an agent leaves its slot only after a HOLD on its own last plan,
    # where a peer whose plan was lost would have come too close (CycleMachine's check of
    # silent peers), then holds or flies back to the slot (TRANSITION)
    assert all(name == 'square' for _, _, names in log['cycles'] for name in names)
    modes = [m for _, ms, _ in log['cycles'] for m in ms]
    assert set(modes) <= {int(Mode.FORMATION), int(Mode.HOLD), int(Mode.TRANSITION)}
    assert set(modes) == {int(Mode.FORMATION)} or sum(a.machine.conflicts for a in sim.agents)


def test_a_switch_slot_reference_starts_where_the_vehicle_is():
    """A running template switch hands an agent its moving slot only where the agent is (within
    settle_tol, settle_speed of the slot at the cycle start): one that held off it (a silent
    peer's conflict, three cycles) flies back by the own MPC. Scenario 2 at 30 % loss, seed 2:
    agent 2 held at 6.25-7.0 s while the square -> line switch ran, then got its moving slot
    0.056 m and 0.2 m/s ahead of it; the low-gain loop grew that to 0.36 m of slot error and
    took it to 0.09 m of agent 4."""
    import dataclasses
    from zeppelin_swarm.agent.planning import measured_pva
    from zeppelin_swarm.sim.mission import MissionSim
    sc = load_mission('config/scenarios/paper_scenario2.yaml')
    sc = dataclasses.replace(sc, network=dict(sc.network, loss=0.3, seed=2), duration=9.0)
    sim = MissionSim(sc)
    cycle = sim.planner_cycle
    checked = []

    def checking(k, t0):
        states = {a.id: measured_pva(a.x, a.s, sc.a_max) for a in sim.agents}
        head = cycle(k, t0)
        for a in sim.agents:
            ref, m = a.machine.reference, a.machine
            if m.transition is not None and ref.mode == Mode.TRANSITION:
                p, v = ref.start[0] + ref.offset, ref.start[1]
                checked.append((t0, a.id, float(np.linalg.norm(p - states[a.id][0])),
                                float(np.linalg.norm(v - states[a.id][1]))))
        return head

    sim.planner_cycle = checking
    sim.run()
    assert len(checked) > 20 and sim.net.lost > 0.25 * sim.net.sent
    s = sim.agents[0].machine.settings
    jumps = [c for c in checked if c[2] > s.settle_tol + 1e-9 or c[3] > s.settle_speed + 1e-9]
    assert not jumps, jumps


def test_an_infeasible_leader_proposal_falls_back_on_the_agreed_plan_then_brakes():
    """Nothing feasible: the proposal is the rest of the agreed leader plan (whose samples and
    stop point were checked in its region) braking where its primitive ends -- not a brake
    from w(t0) straight along the current velocity, which nothing checked."""
    from zeppelin_swarm.planning.trajectories import trajectory_of
    from zeppelin_swarm.planning.protocol import Segment
    from zeppelin_swarm.planning.intersection import Polytope
    from zeppelin_swarm.agent.planning import PlanningAssembly
    sc = load_mission('config/scenarios/paper_scenario1.yaml')
    ap = PlanningAssembly(sc, 1)
    gen = ap.leader_gen
    w = np.zeros((4, 2))
    w[0] = [1.0, 1.0]
    agreed = gen.plan(w[:3], np.array([[2.0, 1.5], [0.5, 0.2], [0.0, 0.0]]))   # moving on
    t_l = 10.0
    ap.machine._leader = (t_l, w, tuple(Segment(d, j) for d, j in agreed.segments))
    t0 = t_l + 0.5
    start = np.vstack([x[0] for x in agreed.sample([0.5])])
    tiny = Polytope(np.vstack([np.eye(2), -np.eye(2)]), np.array([0.1, 0.1, 0.1, 0.1]))
    plan = ap.propose_leader(t0, start, tiny, 'square', ap.machine.offsets_at)
    assert not plan.feasible
    fallback = trajectory_of(start, tuple(
        s if isinstance(s, Segment) else Segment(float(s[0]), np.asarray(s[1]))
        for s in plan.segments))
    left = agreed.duration - 0.5
    ts = np.linspace(0.0, left, 25)
    np.testing.assert_allclose(fallback.sample(ts)[0], agreed.sample(ts + 0.5)[0], atol=1e-9)
    p, v, a, j = fallback.sample(np.linspace(0.0, fallback.duration + 1.0, 300))
    np.testing.assert_allclose(v[-1], 0.0, atol=1e-9)
    np.testing.assert_allclose(a[-1], 0.0, atol=1e-9)
    lim = sc.leader_limits
    assert np.abs(v).max() <= lim[0] + 1e-9 and np.abs(a).max() <= lim[1] + 1e-9
    assert np.abs(j).max() <= lim[2] + 1e-9


def survivors_stop_clear_of(sc, sim, dead):
    """Positions (T, N, D), times; asserts no two vehicles closer than 2 r after the death
    and every vehicle at rest at the end."""
    t, P, V = np.array(sim.log['t']), np.array(sim.log['p']), np.array(sim.log['v'])
    N = P.shape[1]
    gaps = np.linalg.norm(P[:, :, None] - P[:, None], axis=3)
    gaps[:, np.arange(N), np.arange(N)] = np.inf
    assert gaps.min() >= 2 * sc.agent_radius, f'{gaps.min():.3f} m apart'
    assert sc.world.clearance(P.reshape(-1, sc.dimension)).min() >= sc.agent_radius
    assert np.linalg.norm(V[-1], axis=1).max() < 1e-3, 'not every vehicle came to rest'
    return t, P


def test_a_dead_planner_stops_the_swarm_and_its_vehicle_brakes_on_its_slot():
    """A planner dies (``MissionSim(planner_dies=...)``, as the nodes behave: from its next
    cycle it sends and receives nothing; its follower tracks the last reference for
    ``reference_timeout`` = ``peer_timeout`` + one cycle, then brakes it at the leader's
    limits). The survivors find it lost after ``peer_timeout``, agree on a stop and come to
    rest in formation; nobody comes within 2 r. Scenario 2, agent 1 at 16 s: before the stop
    rule the survivors flew on and came to 0.048 m of the orphaned vehicle. (Measured over 20
    deaths, docs/swarm.md: 2 still come below 2 r.)"""
    from zeppelin_swarm.sim.mission import MissionSim
    sc = load_mission('config/scenarios/paper_scenario2.yaml')
    sim = MissionSim(sc, planner_dies=(1, 16.0))
    metrics = sim.run()
    dead = sim.agents[0]
    assert dead.machine.run.cycle == int(round(16.0 * sc.planner_rate)) - 1   # its last cycle
    survivors = [a.machine for a in sim.agents[1:]]
    assert all(p.liveness.lost == {1} and p.outcome.stopped for p in survivors)
    assert sim.head is survivors[0] and len(metrics['targets_reached_at_s']) < len(sc.targets)
    survivors_stop_clear_of(sc, sim, dead)
    # the orphaned vehicle came to rest near its slot of the plan it was last given
    t, P = np.array(sim.log['t']), np.array(sim.log['p'])
    ref = dead.tracker.reference
    assert ref.start_time == pytest.approx(15.75 + sim.reference_timeout, abs=0.01)
    rest = dead.tracker.traj.end[0] + ref.offset
    assert np.linalg.norm(P[-1, 0] - rest) < 0.05


_DRAWN = np.random.default_rng(20261224)
#: the cases found (agent 1's planner dead at 18 s; the deadlocks of agent 2 at 6 s and agent
#: 4 at 12 s) and three drawn: (agent, time of death)
RESTARTS = [(1, 18.0), (2, 6.0), (4, 12.0)] + [
    (int(_DRAWN.integers(1, 5)), round(float(_DRAWN.uniform(4, 22)), 2)) for _ in range(3)]


@pytest.mark.parametrize('who, at', RESTARTS)
def test_a_restarted_planner_rejoins_on_its_slot_without_a_collision(who, at):
    """Scenario 1, a planner dead at ``at`` and a new one started 2 s later
    (``MissionSim(planner_dies=..., planner_back=...)``, as a restarted process joins): the swarm
    stops, the new planner flies its vehicle back to its slot and the swarm flies on in
    formation to every target; no two discs ever overlap, no disc touches an obstacle. Agent 1
    at 18 s, before (session 17): its way back circled the slot (+-0.05 m, +-0.1 m/s), it
    entered FORMATION moving 0.2 m/s against the slot, strayed 0.17 m from it and its disc
    went 0.028 m into an obstacle; with the bound of the deployed loop (session 18) it
    deadlocked: the joiner waited for a proposal from a peer not joining, and the peer whose
    proposal won was flying back to its slot too (so it flags joining); adopting from it, the
    joiner entered its resting slot at 0.13 m/s, strayed 0.08 m and its disc went 2 mm into
    an obstacle. Agent 2 at 6 s and agent 4 at 12 s deadlocked alike (session 17)."""
    from zeppelin_swarm.sim.mission import MissionSim
    sc = load_mission('config/scenarios/paper_scenario1.yaml')
    sim = MissionSim(sc, planner_dies=(who, at), planner_back=at + 2.0)
    m = sim.run()
    assert m['min_inter_agent_distance'] >= 2 * sc.agent_radius, m['min_inter_agent_distance']
    assert m['min_obstacle_clearance'] >= sc.agent_radius, m['min_obstacle_clearance']
    assert m['reached_all_targets'], m['targets_reached_at_s']
    assert all(a.machine.mode == Mode.FORMATION for a in sim.agents)
    # the swarm did stop for the fault and start again
    modes = [c[1] for c in sim.log['cycles'] if at < c[0] < at + 6]
    assert any(m_ != [0, 0, 0, 0] for m_ in modes), 'the fault left no trace'


_LOST = np.random.default_rng(20261225)
#: drawn: (scenario, agent whose vehicle link is lost for 3 s, time of the loss)
VEHICLE_LOSSES = [(f'paper_scenario{int(_LOST.integers(1, 3))}', int(_LOST.integers(1, 5)),
                   round(float(_LOST.uniform(4, 16)), 2)) for _ in range(4)]


@pytest.mark.parametrize('name, who, at', VEHICLE_LOSSES)
def test_a_vehicle_with_its_link_lost_stops_the_swarm_clear_of_it_then_rejoins(name, who, at):
    """A vehicle's link lost for 3 s (``MissionSim(vehicle_lost=...)``: the vehicle stops dead,
    as the MAVLink stand-in paused and PX4 holding position do; its planner gets the state
    stale 0.5 s later): its planner holds on that brake and stops the swarm, and rejoins once
    the link is back. Whenever the other agents could stop 2 r clear of it by braking once the
    loss can be known (``brake_gaps`` at ``loss_known_at``: 0.5 s of stale link, a cycle for
    its planner, one for theirs), nobody comes within 2 r or within r of an obstacle and the
    mission completes; a dead stop inside another agent's braking distance by then (no brake
    avoids it) is reported as the xfail it is (README, Limits)."""
    from zeppelin_swarm.sim.mission import MissionSim
    from zeppelin_swarm.tools.faults import brake_gaps_when_known
    sc = load_mission(f'config/scenarios/{name}.yaml')
    sim = MissionSim(sc, vehicle_lost=(who, at, at + 3.0))
    m = sim.run()
    k = sc.ids.index(who)
    t, P = np.array(sim.log['t']), np.array(sim.log['p'])
    during = (t > at + 0.01) & (t < at + 3.0)
    assert np.ptp(P[during, k], axis=0).max() < 1e-9, 'the lost vehicle moved'
    held = [c[1][k] for c in sim.log['cycles'] if at + 0.75 <= c[0] < at + 3.0]
    assert held and all(mode == int(Mode.HOLD) for mode in held), held
    gaps = brake_gaps_when_known(sc, sim.log, at, who, sim.link_timeout)
    if min(gaps.values()) < 2 * sc.agent_radius:
        pytest.xfail(f'beyond braking: braking once the loss can be known, agents {gaps} (m) of the stopped '
                     f'vehicle; the flight came to {m["min_inter_agent_distance"]:.3f} m')
    assert m['min_inter_agent_distance'] >= 2 * sc.agent_radius, (m['min_inter_agent_distance'],
                                                                  gaps)
    assert m['min_obstacle_clearance'] >= sc.agent_radius, m['min_obstacle_clearance']
    assert m['reached_all_targets'], m['targets_reached_at_s']
    assert all(a.machine.mode == Mode.FORMATION for a in sim.agents)
