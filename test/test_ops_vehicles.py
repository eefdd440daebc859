"""Vehicle operations as OS processes (docs/operations.md): take-off and landing through the
MAVLink bridge against the stand-in (it arms, climbs, descends and disarms; the emergency stop
force-disarms it with param2 21196 and the bridge stops its setpoints), the emergency stop of
four plants in mixed states through ``/all/emergency_stop``, and the state machine's refusals.
Domains 131..133, UDP ports 47350..47359.
"""
import re
import time

import numpy as np
import pytest

pytest.importorskip('cyclonedds')

from procs import ROOT, Probe, Swarm  # noqa: E402

from zeppelin_swarm import processes  # noqa: E402
from zeppelin_swarm.agent.ops import OpsState, VehicleOps, VerticalLimits  # noqa: E402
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
    domain, port = 131, 47351
    vehicle_log = tmp_path / 'standin.log'
    vehicle = processes.start(processes.module_command(
        'zeppelin_swarm.vehicles.standin_vehicle', '--link', f'udpout:127.0.0.1:{port}',
        '--position', '0.5', '0.5', '0.0'), node_env(domain), open(vehicle_log, 'wb'), cwd=ROOT)
    probe = Probe(domain)
    topic = '/uav1/ops_state'
    try:
        probe.record(topic, OPS, 'latched')
        with Swarm(domain, tmp_path) as swarm:
            swarm.start('bridge', 'bridge', '-r', '__ns:=/uav1', '-p',
                        f'link:=udpin:127.0.0.1:{port}', '-p', 'axes:=2', '-p', 'on_ground:=true',
                        '-p', 'prestream_s:=0.2', '-p', 'hold_position:=[0.0, 0.0, 0.0]')
            probe.spin_until(lambda: (m := latest(probe, topic)) is not None and
                             np.isfinite(m.height), 60, 'the bridge hearing the vehicle', swarm)
            node = probe.node
            r = call(node, '/uav1/land', LAND)
            assert not r.success and 'the vehicle is idle' in r.message
            r = call(node, '/uav1/takeoff', TAKEOFF, height=1.0, duration=3.0)
            assert r.success, r.message
            probe.spin_until(lambda: latest(probe, topic).state == OpsState.FLYING, 30,
                             'flying', swarm)
            probe.spin_for(1.0, swarm)
            assert abs(latest(probe, topic).height - 1.0) < 0.05      # measured by the vehicle
            assert re.search(r'stand-in: armed at height 0\.0', vehicle_log.read_text())
            r = call(node, '/uav1/takeoff', TAKEOFF, height=1.0)
            assert not r.success and 'the vehicle is flying' in r.message
            r = call(node, '/uav1/land', LAND, duration=3.0)
            assert r.success, r.message
            r = call(node, '/uav1/takeoff', TAKEOFF, height=1.0)       # take-off while landing
            assert not r.success and 'the vehicle is landing' in r.message, r.message
            probe.spin_until(lambda: latest(probe, topic).state == OpsState.LANDED, 30,
                             'landed', swarm)
            probe.spin_until(lambda: 'stand-in: disarmed' in vehicle_log.read_text(), 10,
                             'the stand-in disarmed', swarm)
            heights = np.array([m.height for _, m in probe.samples[topic] if np.isfinite(m.height)])
            assert heights.max() > 0.95 and abs(heights[-1]) < 0.05
            assert 'disarm refused' not in vehicle_log.read_text()
            # emergency stop while climbing again: force-disarm, setpoints cut
            assert call(node, '/uav1/takeoff', TAKEOFF, height=1.0, duration=4.0).success
            probe.spin_until(lambda: latest(probe, topic).height > 0.3, 30, 'climbing', swarm)
            r = call(node, '/uav1/emergency_stop', TRIGGER)
            assert r.success and 'taking off' in r.message
            probe.spin_until(lambda: 'FORCE DISARM (param2 21196)' in vehicle_log.read_text(),
                             10, 'the force-disarm at the stand-in', swarm)
            probe.spin_until(lambda: 'offboard setpoints lost' in vehicle_log.read_text(), 10,
                             'the stand-in noticing the setpoints stopped', swarm)
            assert latest(probe, topic).state == OpsState.STOPPED
            r = call(node, '/uav1/takeoff', TAKEOFF, height=1.0)
            assert not r.success and 'the vehicle is stopped' in r.message
            codes = swarm.stop()
        assert codes == {'bridge': 0}, codes
    finally:
        probe.close()
        processes.stop(vehicle)


@pytest.mark.multiprocess
@pytest.mark.slow
def test_emergency_stop_from_any_state_reaches_every_plant(tmp_path):
    """Agent 1 flying, 2 taking off, 3 and 4 idle: one /all/emergency_stop stops all four."""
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
            assert call(node, '/all/takeoff', TAKEOFF, height=1.0, agent_mask=1).success
            probe.spin_until(lambda: state(1).state == OpsState.FLYING, 30, 'uav1 flying', swarm)
            assert call(node, '/all/takeoff', TAKEOFF, height=1.0, duration=5.0,
                        agent_mask=2).success
            probe.spin_until(lambda: state(2).height > 0.05, 30, 'uav2 climbing', swarm)
            before = [OpsState(state(i).state) for i in range(1, 5)]
            assert before == [OpsState.FLYING, OpsState.TAKING_OFF, OpsState.IDLE, OpsState.IDLE]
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
