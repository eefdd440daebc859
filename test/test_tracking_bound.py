"""The tracking bound of a mission follower (issue 11, item 2a): computed by a worst-case
simulation over reference motions within the limits, it must hold for motions within the same
limits that its family does not contain (sinusoids at the limits, seeded random point-to-point
moves), and grow with the limits it is asked for."""
import numpy as np
import pytest
from ruckig import InputParameter, OutputParameter, Result, Ruckig

from zeppelin_swarm.core.lowgain import design_follower
from zeppelin_swarm.core.models import uav_follower, uav_leader
from zeppelin_swarm.core.tracking_bound import (_motions, reference_motions, tracking_bound,
                                                tracking_errors)

EPS, MU, DT, A_MAX, J_MAX = 0.1, 8.0, 0.01, 2.0, 1.0


def design():
    S, Q = uav_leader(1)
    A, B, C, W = uav_follower(1)
    return design_follower(A, B, C, W, S, Q, EPS, A_MAX, J_MAX)


def sinusoids(limits, T=1600):
    """p = c sin(w t) with each of |v|, |a|, |j| at most its limit, the largest c for w."""
    v, a, j = limits
    t = DT * np.arange(T)
    out = []
    for w in np.geomspace(0.2, 4.0, 9):
        c = min(v / w, a / w ** 2, j / w ** 3)
        out.append(np.stack([c * np.sin(w * t), c * w * np.cos(w * t),
                             -c * w ** 2 * np.sin(w * t), -c * w ** 3 * np.cos(w * t)], 1))
    w_ = np.stack(out, 1)
    w_[:, :, 0] -= w_[0, :, 0]                      # start on the slot
    return w_


def point_to_point(limits, seed, T=1600, moves=6):
    """Seeded random rest-to-rest moves (ruckig's position interface) within the limits."""
    rng = np.random.default_rng(seed)
    otg, inp, res = Ruckig(1, DT), InputParameter(1), OutputParameter(1)
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = [limits[0]], [limits[1]], [limits[2]]
    inp.current_position = inp.current_velocity = inp.current_acceleration = [0.0]
    out, every = np.zeros((T, 4)), T // moves
    for n in range(T):
        if n % every == 0:
            inp.target_position = [float(rng.uniform(-3, 3))]
        a0 = inp.current_acceleration[0]
        assert otg.update(inp, res) in (Result.Working, Result.Finished)
        res.pass_to_input(inp)
        out[n] = (inp.current_position[0], inp.current_velocity[0], inp.current_acceleration[0],
                  (inp.current_acceleration[0] - a0) / DT)
    return out


@pytest.mark.parametrize('limits', [(0.6, 0.35, 0.22), (1.0, 1.0, 0.5), (1.4, 1.4, 0.7)])
def test_the_bound_holds_for_motions_outside_its_family(limits):
    per_axis = tracking_bound(EPS, MU, DT, A_MAX, J_MAX, limits, dimension=1)
    w = np.concatenate([sinusoids(limits),
                        np.stack([point_to_point(limits, s) for s in range(6)], 1)], 1)
    errors = tracking_errors(design(), MU, DT, w)
    assert errors.max() <= per_axis
    # and it is not vacuous: some motion comes within a third of it
    assert errors.max() >= per_axis / 3
    assert tracking_bound(EPS, MU, DT, A_MAX, J_MAX, limits, dimension=2) == \
        pytest.approx(np.sqrt(2) * per_axis)


@pytest.mark.parametrize('limits', [(0.6, 0.35, 0.22), (1.0164, 1.0164, 0.5082), (1.8, 1.2, 0.4)])
def test_the_scaled_motions_are_ruckigs_motions_at_those_limits(limits):
    """reference_motions computes the family once at v = 1 and scales it by v (homogeneity of
    time-optimal jerk-limited motion): ruckig run at the limits themselves gives the same
    states, and every motion keeps the limits."""
    w = reference_motions(limits, DT)
    direct = _motions(limits, DT, 12.0, None, 6, 0)
    assert w.shape == direct.shape
    scale = np.array([1.0, *limits])                  # p is compared on the v scale per second
    assert np.abs(w - direct).max(axis=(0, 1)) == pytest.approx(0.0, abs=1e-9 * scale.max())
    for k, lim in enumerate(limits, start=1):
        assert np.abs(w[:, :, k]).max() <= lim * (1 + 1e-9) + (1e-9 if k == 3 else 0.0)
    assert reference_motions(limits, DT) is not w     # the cached family is not handed out
    assert not np.shares_memory(reference_motions(limits, DT), w)


def test_the_bound_grows_with_the_reference_limits():
    b = [tracking_bound(EPS, MU, DT, A_MAX, J_MAX, (k * 2.0, k * 2.0, k * 1.0))
         for k in (0.3, 0.5, 0.7)]
    assert b[0] < b[1] < b[2]


def test_the_planner_keeps_the_computed_bound_and_derates_its_limits_to_fit_the_slot_room():
    """Items 2c and 3 of issue 11 on Scenario 2's templates: the own MPC's limits are derated
    until their bound fits the slot room (the least slot distance of the templates and of the
    square-line switch, less 2 r, halved), so the switch keeps (25) with the bound of both
    agents; the leader stays below the own limits; the planners are built with that room."""
    from zeppelin_swarm.agent.planning import PlanningAssembly
    from zeppelin_swarm.agent.tracking import SWITCH_SHARE, planner_bounds
    from zeppelin_swarm.planning.safety import least_switch_gap
    from zeppelin_swarm.scenario.mission import load_mission
    sc = load_mission('config/scenarios/paper_scenario2.yaml')
    b = planner_bounds(sc)
    r = sc.agent_radius
    square, line = (sc.formations[n].offsets for n in ('square', 'line'))
    gap = least_switch_gap(square, line)
    assert gap < 0.3                                   # the switch is the tightest
    assert b.room == pytest.approx((gap - 2 * r) / 2)
    assert b.own <= b.room and b.formation <= b.own
    # the derating was needed: at agent_fraction the bound would not fit
    vehicle = np.array([sc.v_max, sc.a_max, sc.j_max])
    at_fraction = tracking_bound(sc.epsilon, sc.mu, 1 / sc.control_rate, sc.a_max, sc.j_max,
                                 tuple(sc.agent_fraction * vehicle), sc.dimension)
    assert at_fraction > b.room and b.own_fraction < sc.agent_fraction
    # the bound is what the limits give, and the leader stays below the own MPC
    assert b.own == pytest.approx(tracking_bound(
        sc.epsilon, sc.mu, 1 / sc.control_rate, sc.a_max, sc.j_max, b.own_limits,
        sc.dimension))
    assert (np.array(b.leader_limits) <= np.array(b.own_limits) / SWITCH_SHARE + 1e-12).all()
    pa = PlanningAssembly(sc, 1)
    kept = r + b.own
    assert pa.own_pso.agent_radius == pytest.approx(kept)
    assert pa.own_pso.separation == pytest.approx(2 * kept)          # (25) with the bound
    assert pa.leader_pso.agent_radius == pytest.approx(kept)
    s = pa.machine.settings
    assert gap >= 2 * r + s.separation_margin                         # the switch can start
    gen = pa.own_pso.gen
    assert np.allclose(np.stack([gen.v_max, gen.a_max, gen.j_max]),
                       np.array(b.own_limits)[:, None])


def _deployed_errors(sc, w, delay=0, predict=False, plant_steps=1):
    """Per motion the largest |p - slot| of one axis of the follower as the mission simulator
    runs it (``sim.mission._Agent.control_step``: ``ReferenceTracker.step`` then ``.command``,
    on ``Plant``), fed the references ``w`` (T, M, 4) as jerk pieces from their start. With
    ``delay`` k: law (6) gets the vehicle's state of k ticks before (as across processes),
    carried to now by ``StatePredictor`` when ``predict``; ``plant_steps`` plant steps per
    tick (4: the plant node's 400 Hz beside a 100 Hz follower)."""
    from zeppelin_swarm.agent.tracking import ReferenceTracker, StatePredictor
    from zeppelin_swarm.core.steppers import Plant
    from zeppelin_swarm.planning.protocol import Mode, ReferenceData, Segment
    dt = 1.0 / sc.control_rate
    worst = []
    for m in range(w.shape[1]):
        ref = np.zeros((w.shape[0], 4, sc.dimension))
        ref[:, :, 0] = w[:, m]
        segs = tuple(Segment(dt, ref[k + 1, 3].copy()) for k in range(len(ref) - 1))
        tracker = ReferenceTracker(sc, sc.ids[0], dt, ref[0].ravel())
        tracker.set_reference(ReferenceData(sc.ids[0], 0, Mode.FORMATION, '',
                                            np.zeros(sc.dimension), 0.0, ref[0].copy(), segs))
        plant = Plant.from_design(tracker.design, dt / plant_steps)
        predictor = StatePredictor(tracker.design, dt, max_age=0.05)
        x = np.concatenate([ref[0, 0], ref[0, 1]])
        s = ref[0, 2].copy()
        past = [(x, s)] * (delay + 1)           # the states of the last delay + 1 ticks
        e = 0.0
        for n in range(len(ref) - 1):
            e = max(e, abs(x[0] - tracker.traj.sample([n * dt])[0][0][0]))
            tracker.step(n * dt)                 # the order of _Agent.control_step
            seen = past[0]
            if predict:
                seen = predictor.predict(max(n - delay, 0) * dt, *seen, n * dt)
            u = tracker.command(*seen)
            predictor.sent(n * dt, u)
            for _ in range(plant_steps):
                x, s = plant.step(x, s, u)
            past = past[1:] + [(x, s)]
        worst.append(e)
    return np.array(worst)


def test_the_bound_holds_for_the_follower_as_the_simulator_runs_it():
    """Issue 11, item 2a: the computed bound is a bound of the deployed follower: per axis, the
    follower the simulator and the nodes run (``ReferenceTracker`` on ``Plant``) never strays
    from its slot beyond ``tracking_bound / sqrt(D)`` on the bound's own family of motions at
    Scenario 1's leader limits."""
    from pathlib import Path
    from zeppelin_swarm.agent.tracking import planner_bounds
    from zeppelin_swarm.scenario.mission import load_mission
    sc = load_mission(Path(__file__).resolve().parents[1] / 'config/scenarios/paper_scenario1.yaml')
    b = planner_bounds(sc)
    w = reference_motions(b.leader_limits, 1.0 / sc.control_rate, duration=8.0)[:, ::4]
    assert _deployed_errors(sc, w).max() <= b.formation / np.sqrt(sc.dimension)


def test_a_follower_on_a_delayed_state_keeps_the_bound_by_predicting_it():
    """Across processes the state law (6) reads is 1-3 control ticks old; the bound models no
    delay. Per axis, on the bound's family at Scenario 1's leader limits, the plant stepped at
    400 Hz as the plant node does: fed the state k ticks old the follower strays beyond
    ``tracking_bound / sqrt(D)`` (0.020 / 0.026 / 0.033 m against 0.016 m at k = 1 / 2 / 3),
    and carried to now over the commands it sent
    (``StatePredictor``, as the follower node does) it stays within it, as undelayed, for
    k = 1, 2, 3."""
    from pathlib import Path
    from zeppelin_swarm.agent.tracking import planner_bounds
    from zeppelin_swarm.scenario.mission import load_mission
    sc = load_mission(Path(__file__).resolve().parents[1] / 'config/scenarios/paper_scenario1.yaml')
    per_axis = planner_bounds(sc).formation / np.sqrt(sc.dimension)
    w = reference_motions(planner_bounds(sc).leader_limits, 1.0 / sc.control_rate,
                          duration=8.0)[:, ::4]
    undelayed = _deployed_errors(sc, w, plant_steps=4).max()
    assert undelayed <= per_axis
    for k in (1, 2, 3):
        delayed = _deployed_errors(sc, w, delay=k, plant_steps=4).max()
        predicted = _deployed_errors(sc, w, delay=k, predict=True, plant_steps=4).max()
        assert delayed > per_axis, (k, delayed, per_axis)
        assert predicted <= per_axis, (k, predicted, per_axis)
        assert predicted == pytest.approx(undelayed, rel=1e-6), (k, predicted, undelayed)
