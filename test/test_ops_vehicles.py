"""Vehicle operations (docs/operations.md): the state machine's primitives and refusals, the
landing held in place (generated cases; the bridge's loop), and as OS processes: take-off and
landing through the MAVLink bridge against the stand-in, a planar and a 3-D model (it arms,
climbs, descends and disarms; the emergency stop force-disarms it with param2 21196 and the
bridge stops its setpoints), the emergency stop of four plants in mixed states through
``/all/emergency_stop``. Domains 131..133, UDP ports 47350..47359.
"""
import re
import time

import numpy as np
import pytest

pytest.importorskip('cyclonedds')

from procs import ROOT, Probe, Swarm  # noqa: E402

from zeppelin_swarm import processes  # noqa: E402
from zeppelin_swarm.agent.ops import HoldLimits, OpsState, VehicleOps, VerticalLimits  # noqa: E402
from zeppelin_swarm.processes import node_env  # noqa: E402
from zeppelin_swarm.ros import convert  # noqa: E402

OPS = 'zeppelin_swarm_msgs/msg/OpsState'
TAKEOFF, LAND = 'zeppelin_swarm_msgs/srv/Takeoff', 'zeppelin_swarm_msgs/srv/Land'
TRIGGER = 'std_srvs/srv/Trigger'
SCENARIO = str(ROOT / 'config' / 'scenarios' / 'paper_scenario1.yaml')


# -- the state machine alone -------------------------------------------------------------------
@pytest.mark.parametrize('seed', range(5))
def test_primitives_stay_inside_the_limits_and_end_at_rest(seed):
    """Generated requests: every climb and descent keeps |v|, |a| within the limits, ends at
    rest on its target, and takes at least the requested duration."""
    rng = np.random.default_rng(seed)
    lim = VerticalLimits(*rng.uniform([0.3, 0.3, 0.2], [3.0, 4.0, 5.0]))
    ops = VehicleOps(lim)
    height, duration = rng.uniform(0.2, 3.0), rng.choice([0.0, rng.uniform(1.0, 8.0)])
    t, dt = 0.0, 0.005
    assert ops.takeoff(t, height, duration)[0]
    zs = []
    while ops.state != OpsState.FLYING:
        t += dt
        zs.append(ops.step(t))
        assert t < 100
    t_climb = t
    assert ops.land(t, duration)[0]
    while ops.state != OpsState.LANDED:
        t += dt
        zs.append(ops.step(t))
    z, v, a = np.array(zs).T
    assert np.abs(v).max() <= lim.v_max * (1 + 1e-9) and np.abs(a).max() <= lim.a_max * (1 + 1e-9)
    assert z.max() <= height + 1e-9 and z.min() >= -1e-9
    assert t_climb >= duration - dt and ops.z == 0.0 and not ops.armed


@pytest.mark.parametrize('seed', range(6))
def test_landing_descends_in_place_continuous_and_inside_the_limits(seed):
    """Generated flights (2-D and 3-D models): a landing requested while the vehicle moves holds
    the horizontal axes at the point where it began -- the reference starts at the vehicle's
    p, v, a (no jump), stays inside the hold limits on every axis, ends at rest exactly there
    no later than the touchdown, and the vertical (a 3-D model's z axis: from the follower's
    own vertical state) ends at rest on the ground. On the ground and climbing it rests at the
    take-off point."""
    rng = np.random.default_rng(100 + seed)
    D = (2, 3)[seed % 2]
    vertical = 2 if D == 3 else None
    vlim = VerticalLimits(*rng.uniform([0.3, 0.3, 0.2], [3.0, 4.0, 5.0]))
    hl = HoldLimits(*rng.uniform([0.3, 0.3, 0.2], [3.0, 4.0, 5.0]))
    ops = VehicleOps(vlim, ground=rng.uniform(-1, 1), axes=D, hold_limits=hl,
                     vertical_axis=vertical)
    ground = np.zeros((3, D))
    ground[0] = rng.uniform(-5, 5, D)
    if vertical is not None:
        ground[0, vertical] = ops.ground
    t, dt = 0.0, 0.005
    assert ops.takeoff(t, rng.uniform(0.3, 3.0), 0.0, ground)[0]
    flat = [k for k in range(D) if k != vertical]
    while (ref := ops.model_reference(t)) is not None:
        assert ops.state == OpsState.TAKING_OFF and np.array_equal(ref[0, flat], ground[0, flat]) and not ref[1:, flat].any()
        t += dt
    assert ops.state == OpsState.FLYING             # FLYING: the follower's (None above)
    def moving(lim, n):
        """A state a vehicle inside ``lim`` can be in: |a| <= a_max and v + a|a| / 2j (where
        it ends if it stops accelerating at the jerk limit) inside +-v_max."""
        a = rng.uniform(-1, 1, n) * min(lim.a_max, np.sqrt(lim.j_max * lim.v_max))
        return rng.uniform(-1, 1, n) * (lim.v_max - a ** 2 / (2 * lim.j_max)), a

    # the follower flew it somewhere, moving
    v, a = moving(hl, D)
    pva = np.vstack([rng.uniform(-5, 5, D), v, a])
    if vertical is not None:
        vz, az = moving(vlim, 1)
        pva[:, vertical] = ops.ground + rng.uniform(0.5, 3.0), vz[0], az[0]
    t += 0.3
    assert ops.land(t, rng.choice([0.0, rng.uniform(1.0, 5.0)]), pva)[0]
    refs = [ops.model_reference(t)]
    np.testing.assert_allclose(refs[0], pva, atol=1e-9)           # continuous at the hand-back
    while ops.state == OpsState.LANDING:
        t += dt
        refs.append(ops.model_reference(t))
    refs = np.array(refs)
    h = refs[:, :, flat]
    assert np.abs(h[:, 1]).max() <= hl.v_max * (1 + 1e-9)
    assert np.abs(h[:, 2]).max() <= hl.a_max * (1 + 1e-9)
    # steps between samples bounded by the jerk limit: no jump
    assert np.abs(np.diff(h[:, 2], axis=0)).max() <= hl.j_max * dt * (1 + 1e-6) + 1e-12
    np.testing.assert_allclose(h[-1, 0], pva[0, flat], atol=1e-9)  # where the landing began
    assert not np.abs(h[-1, 1:]).max() > 1e-9                     # at rest at touchdown
    if vertical is not None:
        z = refs[:, :, vertical]
        assert np.abs(z[:, 1]).max() <= vlim.v_max * (1 + 1e-9)
        assert np.abs(z[:, 2]).max() <= vlim.a_max * (1 + 1e-9)
        assert z[-1, 0] == ops.ground and not z[-1, 1:].any()
    assert ops.state == OpsState.LANDED and not ops.armed


def test_bridge_lands_in_place_with_continuous_setpoints():
    """The bridge's loop (no middleware) flying commands in 2 axes, then a landing: the
    setpoints hand over from the commanded references to the hold without a jump in p, v or a
    (|delta a| <= r delta t), the vertical setpoint carries the descent's v and a, and the
    vehicle touches down at rest where the landing began."""
    from test_vehicle_mavlink import FakeLink
    from zeppelin_swarm.vehicles.bridge_loop import BridgeConfig, BridgeLoop
    cfg = BridgeConfig(axes=2, dt=0.01, p=2.0, r=1.0, command_timeout=10.0,
                       hold_position=(0.0, 0.0, 1.0))
    loop = BridgeLoop(cfg, FakeLink())
    ops = VehicleOps(VerticalLimits(1.0, 1.0, 1.0), ground=0.0, z0=1.0, axes=2,
                     hold_limits=HoldLimits(2.0, cfg.p, cfg.r))
    ops.state = OpsState.FLYING
    loop.step(0.0)
    loop.command([0.8, -0.5], 0.0)                   # the follower accelerates it
    t = 0.0
    for _ in range(150):
        t += cfg.dt
        loop.step(t, ops.model_reference(t))
    begun = np.vstack(loop.gen.setpoint())
    assert np.abs(begun[1:]).min() > 0.1             # moving and accelerating when it lands
    assert ops.land(t, 0.0, begun)[0]
    while ops.state != OpsState.LANDED:
        t += cfg.dt
        z, vz, az = ops.step(t)
        loop.hold[2], loop.hold_v[2], loop.hold_a[2] = z, vz, az
        loop.step(t, ops.model_reference(t))
    t_sp, p_sp, v_sp, a_sp = (np.array([e[k] for e in loop.link.sent]) for k in range(4))
    assert np.all(np.abs(np.diff(a_sp[:, :2], axis=0)) <= cfg.r * np.diff(t_sp)[:, None]
                  + 1e-9)
    assert np.all(np.abs(np.diff(v_sp[:, :2], axis=0)) <= cfg.p * np.diff(t_sp)[:, None]
                  + 1e-9)
    np.testing.assert_allclose(p_sp[-1], [*begun[0], 0.0], atol=1e-9)
    assert not np.abs(v_sp[-1]).max() > 1e-9 and not np.abs(a_sp[-1]).max() > 1e-9
    assert v_sp[:, 2].min() < -0.1                   # the descent's feed-forward went out


def test_refusals_say_why():
    ops = VehicleOps(VerticalLimits(1.0, 1.0, 1.0, max_height=5.0))
    assert ops.land(0.0) == (False, 'landing refused: the vehicle is idle')
    for h in (-1.0, 0.0, 6.0, float('nan')):
        ok, why = ops.takeoff(0.0, h)
        assert not ok and 'height must be in (0, 5] m' in why
    assert ops.takeoff(0.0, 1.0, -2.0) == (False, 'take-off refused: duration must be a finite '
                                                  'number >= 0 s, got -2')
    assert ops.takeoff(0.0, 1.0)[0]
    assert ops.takeoff(0.1, 1.0) == (False, 'take-off refused: the vehicle is taking off')
    assert ops.land(0.5)[0]                                      # a climb may be cut short
    assert ops.takeoff(0.6, 1.0) == (False, 'take-off refused: the vehicle is landing')
    assert ops.emergency_stop(0.7)[0] and ops.state == OpsState.STOPPED
    assert not ops.armed and ops.step(5.0) == (ops.z, 0.0, 0.0)  # frozen where it was cut
    assert ops.takeoff(1.0, 1.0) == (False, 'take-off refused: the vehicle is stopped')


# -- processes ---------------------------------------------------------------------------------
def call(node, name, srv, **fields):
    cli = node.client(name, srv)
    assert cli.wait_for_service(60), name
    return cli.call(cli.Request(**fields), timeout_s=20)


def latest(probe, topic):
    return probe.samples[topic][-1][1] if probe.samples.get(topic) else None


@pytest.mark.multiprocess
@pytest.mark.slow
def test_mavlink_takeoff_land_and_force_disarm(tmp_path):
    """Two bridges at once, each on its own stand-in: uav1 a planar model (D = 2: the altitude
    beyond the model), uav2 a 3-D one (D = 3: the vertical is the model's z axis, the
    follower's once flying). Each arms, climbs to 1 m (measured by the vehicle), holds its
    horizontal position while climbing and landing, disarms on the ground; an emergency stop
    while climbing again force-disarms it (param2 21196) and its setpoints stop."""
    domain, ports = 131, {1: 47351, 2: 47352}
    axes = {1: 2, 2: 3}
    start = {1: (0.5, 0.5, 0.0), 2: (1.5, 0.5, 0.0)}
    logs = {i: tmp_path / f'standin{i}.log' for i in ports}
    vehicles = {i: processes.start(processes.module_command(
        'zeppelin_swarm.vehicles.standin_vehicle', '--link', f'udpout:127.0.0.1:{ports[i]}',
        '--position', *map(str, start[i])), node_env(domain), open(logs[i], 'wb'), cwd=ROOT)
        for i in ports}
    probe = Probe(domain)
    topic = {i: f'/uav{i}/ops_state' for i in ports}
    text = lambda i: logs[i].read_text()  # noqa: E731
    try:
        for i in ports:
            probe.record(topic[i], OPS, 'latched')
            probe.record(f'/uav{i}/state', 'zeppelin_swarm_msgs/msg/AgentState', 'sensor')
        with Swarm(domain, tmp_path) as swarm:
            for i in ports:
                swarm.start(f'bridge{i}', 'bridge', '-r', f'__ns:=/uav{i}', '-p', f'agent_id:={i}',
                            '-p', f'link:=udpin:127.0.0.1:{ports[i]}', '-p', f'axes:={axes[i]}',
                            '-p', 'on_ground:=true', '-p', 'prestream_s:=0.2',
                            '-p', 'hold_position:=[0.0, 0.0, 0.0]')
            state = lambda i: latest(probe, topic[i])  # noqa: E731
            probe.spin_until(lambda: all((m := state(i)) is not None and np.isfinite(m.height)
                                         for i in ports), 60, 'the bridges hearing the vehicles',
                             swarm)
            node = probe.node

            def each(name, srv, ok, needle='', **fields):
                for i in ports:
                    r = call(node, f'/uav{i}/{name}', srv, **fields)
                    assert r.success == ok and needle in r.message, (i, r.message)

            each('land', LAND, False, 'the vehicle is idle')
            t_up = time.time()
            each('takeoff', TAKEOFF, True, height=1.0, duration=3.0)
            probe.spin_until(lambda: all(state(i).state == OpsState.FLYING for i in ports), 30,
                             'flying', swarm)
            probe.spin_for(1.0, swarm)
            for i in ports:
                assert abs(state(i).height - 1.0) < 0.05, (i, state(i).height)   # measured
                assert re.search(r'stand-in: armed at height 0\.0', text(i)), i
            each('takeoff', TAKEOFF, False, 'the vehicle is flying', height=1.0)
            t_down = time.time()
            each('land', LAND, True, duration=3.0)
            each('takeoff', TAKEOFF, False, 'the vehicle is landing', height=1.0)
            probe.spin_until(lambda: all(state(i).state == OpsState.LANDED for i in ports), 30,
                             'landed', swarm)
            probe.spin_until(lambda: all('stand-in: disarmed' in text(i) for i in ports), 10,
                             'the stand-ins disarmed', swarm)
            for i in ports:
                heights = np.array([m.height for _, m in probe.samples[topic[i]]
                                    if np.isfinite(m.height)])
                assert heights.max() > 0.95 and abs(heights[-1]) < 0.05, i
                assert 'disarm refused' not in text(i), i
                # horizontally in place (measured) while climbing and while landing
                rows = [(convert.time_of(m.header.stamp), list(m.output)[:2])
                        for _, m in probe.samples[f'/uav{i}/state']]
                for t_from in (t_up, t_down):
                    p = np.array([q for t, q in rows if t_from <= t <= t_from + 3.0])
                    assert len(p) > 10 and np.abs(p - start[i][:2]).max() < 0.02, (i, p)
            # emergency stop while climbing again: force-disarm, setpoints cut
            each('takeoff', TAKEOFF, True, height=1.0, duration=4.0)
            probe.spin_until(lambda: all(state(i).height > 0.3 for i in ports), 30, 'climbing',
                             swarm)
            each('emergency_stop', TRIGGER, True, 'taking off')
            for i in ports:
                probe.spin_until(lambda: 'FORCE DISARM (param2 21196)' in text(i), 10,
                                 'the force-disarm at the stand-in', swarm)
                probe.spin_until(lambda: 'offboard setpoints lost' in text(i), 10,
                                 'the stand-in noticing the setpoints stopped', swarm)
                assert state(i).state == OpsState.STOPPED
            each('takeoff', TAKEOFF, False, 'the vehicle is stopped', height=1.0)
            codes = swarm.stop()
        assert codes == {'bridge1': 0, 'bridge2': 0}, codes
    finally:
        probe.close()
        for v in vehicles.values():
            processes.stop(v)


@pytest.mark.multiprocess
@pytest.mark.slow
def test_emergency_stop_from_any_state_reaches_every_plant(tmp_path):
    """Agent 1 flying, 2 taking off, 3 landing, 4 idle: one /all/emergency_stop stops all
    four."""
    domain = 132
    probe = Probe(domain)
    try:
        for i in range(1, 5):
            probe.record(f'/uav{i}/ops_state', OPS, 'latched')
        with Swarm(domain, tmp_path) as swarm:
            for i in range(1, 5):
                swarm.start(f'plant{i}', 'plant', '-r', f'__ns:=/uav{i}',
                            '-p', f'scenario:={SCENARIO}', '-p', 'on_ground:=true')
            swarm.start('ops', 'ops', '-p', f'scenario:={SCENARIO}')
            node = probe.node
            state = lambda i: latest(probe, f'/uav{i}/ops_state')  # noqa: E731
            probe.spin_until(lambda: all(state(i) for i in range(1, 5)), 60, 'four plants',
                             swarm)
            assert call(node, '/all/takeoff', TAKEOFF, height=1.0, agent_mask=0b101).success
            probe.spin_until(lambda: state(1).state == state(3).state == OpsState.FLYING, 30,
                             'uav1 and uav3 flying', swarm)
            assert call(node, '/all/land', LAND, duration=8.0, agent_mask=0b100).success
            assert call(node, '/all/takeoff', TAKEOFF, height=1.0, duration=5.0,
                        agent_mask=2).success
            probe.spin_until(lambda: state(2).height > 0.05, 30, 'uav2 climbing', swarm)
            before = [OpsState(state(i).state) for i in range(1, 5)]
            assert before == [OpsState.FLYING, OpsState.TAKING_OFF, OpsState.LANDING,
                              OpsState.IDLE]
            t0 = time.time()
            r = call(node, '/all/emergency_stop', TRIGGER)
            assert r.success, r.message
            probe.spin_until(lambda: all(state(i).state == OpsState.STOPPED for i in range(1, 5)),
                             10, 'every plant stopped', swarm)
            for i in range(1, 5):
                m = state(i)
                assert convert.time_of(m.header.stamp) >= t0 and not m.armed
                assert 'EMERGENCY STOP' in swarm.procs[f'plant{i}'].output()
            r = call(node, '/all/takeoff', TAKEOFF, height=1.0)
            assert not r.success and 'emergency stopped' in r.message
            codes = swarm.stop()
        assert all(c == 0 for c in codes.values()), codes
    finally:
        probe.close()


# -- the command line ---------------------------------------------------------------------------
@pytest.mark.parametrize('args, status, needle', [
    (['start', '--agents', '1'], 2, '--agents does not apply to start'),
    (['takeoff', '--agents', '1,x'], 2, "'x' is not an agent id"),
    (['fly'], 2, 'invalid choice'),
    (['pause', '--timeout', '0.3'], 3, '/all/pause: no such service'),
])
def test_ops_cli_bad_arguments_and_no_service(args, status, needle):
    import subprocess
    import sys
    out = subprocess.run([sys.executable, '-m', 'zeppelin_swarm.cli', 'ops', *args],
                         env=node_env(133), cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert out.returncode == status and needle in out.stdout + out.stderr, out
    assert 'Traceback' not in out.stderr


# -- pause and resume on the planning side (in-process, the planners the nodes run) -------------
@pytest.mark.slow
def test_pause_brings_the_swarm_to_rest_and_resume_flies_on():
    """Scenario 1 in the mission simulator (the same CycleMachine cycle as the planner node):
    while every planner is paused (``CycleMachine.paused``, what /mission_paused sets) the agreed
    proposals are stops, the vehicles come to rest and hold, clear of each other and of the
    obstacles; after the resume the swarm moves on."""
    from zeppelin_swarm.scenario.mission import load_mission
    from zeppelin_swarm.sim.mission import MissionSim
    sc = load_mission(SCENARIO)
    sim = MissionSim(sc)
    dt, per_cycle = 1.0 / sc.control_rate, int(round(sc.control_rate / sc.planner_rate))
    t_pause, t_resume, t_end = 4.0, 12.5, 15.5
    speeds, cycle = [], 0
    for n in range(int(round(t_end * sc.control_rate))):
        t = n * dt
        if n % per_cycle == 0:
            for a in sim.agents:
                a.machine.paused = t_pause <= t < t_resume
            sim._advance_target(t)
            sim.planner_cycle(cycle, t)
            cycle += 1
        sim._log_state(t + dt, [a.control_step(t) for a in sim.agents])
        speeds.append((t + dt, max(np.linalg.norm(a.x[sc.dimension:]) for a in sim.agents)))
    t, v = np.array(speeds).T
    p = np.array(sim.log['p'])                                  # (T, N, D)
    assert v[(t > 3.0) & (t < t_pause)].max() > 0.1             # it was flying
    held = (t > t_pause + 6.0) & (t < t_resume)                 # braked to rest, holding
    assert v[held].max() < 0.01, v[held].max()
    assert np.abs(p[held] - p[held][0]).max() < 0.01
    after = t > t_resume + 2.5
    assert np.linalg.norm(p[after][-1] - p[held][-1], axis=1).min() > 0.1   # flies on
    d = np.linalg.norm(p[:, :, None] - p[:, None], axis=-1)
    d[:, np.arange(p.shape[1]), np.arange(p.shape[1])] = np.inf
    assert d.min() >= 2 * sc.agent_radius
    assert np.min(sc.world.clearance(p.reshape(-1, sc.dimension))) >= sc.agent_radius
