"""The consensus swarm flown through bridges and MAVLink stand-in vehicles (issue 6's evidence).

uav4.yaml (hetero4's leader, graph and gains with four UAVs (19)) as 13 OS processes: the leader
and, per follower, its ``follower`` node, its ``bridge`` node and its ``plant`` in MAVLink mode
(the stand-in vehicle) in place of the simulated plant. Bridge and vehicle talk MAVLink 2 over UDP
loopback; the rest is DDS. Everything is measured from the test's own subscriber (the probe) and
from the setpoints the vehicles received (their log, written at exit).

ROS_DOMAIN_ID 57 and UDP ports 47400-47403 belong to this file.
"""
import time

import numpy as np
import pytest

from procs import ROOT, Probe, Swarm, check_samples, report_figures
from test_nodes_swarm import last_mode_is, leader_output, modes, states
from zeppelin_swarm.agent.design import design as design_of
from zeppelin_swarm.ros.topics import TYPES
from zeppelin_swarm.scenario.consensus import load_scenario
from zeppelin_swarm.sim import consensus

pytestmark = [pytest.mark.multiprocess, pytest.mark.slow]

DOMAIN = 57
PORT0 = 47400
SCENARIO = ROOT / 'config' / 'scenarios' / 'uav4.yaml'
T = dict(state=TYPES['state'], command=TYPES['command'], leader=TYPES['leader_state'])
SETPOINT_HZ = 100.0      # the bridge's default setpoint rate
TELEMETRY_HZ = 100.0     # LOCAL_POSITION_NED rate the bridges ask for
HOLD = (0.0, 0.0, 1.0)   # the bridge's and stand-in's default hold_position (axes beyond D = 1)
#: |tail error through the vehicles - the simulator's| allowed [m]: the loop-delay floor (1.3-2.8e-2
#: measured) with margin; see test_swarm_converges_to_the_simulated_tail_error.
TOLERANCE = 0.05


@pytest.fixture(scope='module')
def design():
    return design_of(load_scenario(SCENARIO))


@pytest.fixture(scope='module')
def simulated(design):
    """The in-process simulation, run before the processes start (not competing with them)."""
    return consensus.simulate(design)


@pytest.fixture(scope='module')
def fleet(tmp_path_factory, design, simulated):
    """The whole flight, run once for the module so that no test depends on another's order:
    all 13 processes started at once; once every bridge has engaged its vehicle and every
    follower tracks the leader, the scenario's duration is flown (from ``t_start``), then every
    process is stopped with SIGINT (``codes``; the vehicles write their setpoint logs then).
    The tests read what the probe recorded."""
    log_dir = tmp_path_factory.mktemp('vehicle_swarm')
    probe = Probe(DOMAIN)
    N = design.scenario.N
    for i in range(1, N + 1):
        probe.record(f'/uav{i}/state', T['state'], 'sensor')
        probe.record(f'/uav{i}/command', T['command'])
    probe.record('/leader_state', T['leader'])
    swarm = Swarm(DOMAIN, log_dir)
    common = ('-p', f'scenario:={SCENARIO}')
    swarm.start('leader', 'leader', *common, '-p', f'epoch:={time.time()}')
    for i in range(1, N + 1):
        ns, port = ('-r', f'__ns:=/uav{i}', '-p', f'agent_id:={i}'), PORT0 + i - 1
        swarm.start(f'vehicle{i}', 'plant', *ns, *common, '-p', f'mavlink:=udpout:127.0.0.1:{port}',
                    '-p', f'mavlink_setpoint_log:={log_dir / f"setpoints{i}.npz"}')
        swarm.start(f'bridge{i}', 'bridge', *ns, *common, '-p', f'link:=udpin:127.0.0.1:{port}',
                    '-p', 'arm_on_start:=true', '-p', 'offboard_on_start:=true',
                    '-p', 'prestream_s:=0.3', '-p', f'telemetry_rate_hz:={TELEMETRY_HZ}')
        swarm.start(f'follower{i}', 'follower', *ns, *common)
    try:
        # Ready: every bridge has armed its vehicle in OFFBOARD (its own log line; until then it
        # ignores commands) and every follower tracks the leader. Generous deadline: 13
        # interpreters start on a shared 2-core machine.
        probe.spin_until(lambda: all('vehicle engaged (' in swarm.procs[f'bridge{i}'].output()
                                     for i in range(1, N + 1)) and last_mode_is(probe, N, 0),
                         180, 'every bridge engaging its vehicle and every follower tracking '
                         '(MODE_TRACK)', swarm)
        t_start = time.time()
        probe.spin_for(design.scenario.duration, swarm)
    except BaseException:
        swarm.stop()
        probe.close()
        raise
    codes = swarm.stop()
    yield dict(swarm=swarm, probe=probe, N=N, log_dir=log_dir, t_start=t_start, codes=codes)
    probe.close()


def test_swarm_converges_to_the_simulated_tail_error(fleet, design, simulated):
    """max |y_i - y_0| over the last ``tail`` s, measured on the wire, is the simulator's within
    TOLERANCE, and no state is stale meanwhile.

    y_i is the vehicle's measured east position (LOCAL_POSITION_NED through the bridge), stamped
    with its measurement time; y_0 is the leader's output at that time; the window starts when
    every bridge flies the command and every follower tracks. The simulator's tail error is
    < 3e-4; through the vehicles it is a floor set by the loop delay: the vehicle's position
    reaches the follower up to one telemetry period (10 ms) plus the bridge's tick and the DDS
    hop old and is used as is, the command waits for the bridge's next tick, and the stand-in
    tracks each held setpoint with its own kp = 25, kv = 10 loop. A least-squares fit of the
    tail error gives e = tau dy_0/dt - c d2y_0/dt2 with tau = 31-34 ms and c = 0.017-0.020 s^2
    for all four followers, i.e. at the leader's 0.5 m/s a floor of 1.3-2.8e-2 (measured over
    4 runs on the shared 2-core machine at load 9-24). TOLERANCE = 0.05 allows a loop delay of
    about 0.1 s (three times the one measured) and is what the simulation's error still is at
    t = 7-8 s: a swarm that has not converged, or flies the model at the wrong speed (the bridge
    before its references ran in real time: 0.6), fails.
    """
    probe, N, sc, t_start = fleet['probe'], fleet['N'], design.scenario, fleet['t_start']
    tail_from, tail_to = t_start + sc.duration - sc.tail, t_start + sc.duration
    coverage = {}
    for i in range(1, N + 1):
        t, _, _, y = states(probe, i, tail_from, tail_to)
        coverage[i] = check_samples(t, tail_from, tail_to, 0.2 * sc.tail * TELEMETRY_HZ,
                                    f'follower {i}')
        e = np.linalg.norm(y - leader_output(probe, sc.S, sc.Q, t), axis=1)
        tail_proc, tail_sim = float(e.max()), simulated.per_follower[i - 1]['tail_error_max']
        print(f'follower {i}: tail error {tail_proc:.3g} (bridges + MAVLink stand-ins; rms '
              f'{np.sqrt(np.mean(e ** 2)):.3g}), {tail_sim:.3g} (simulator)')
        assert abs(tail_proc - tail_sim) <= TOLERANCE, (
            f'follower {i}: tail error {tail_proc:.4g} through the vehicles, {tail_sim:.4g} simulated')
        tail = modes(probe, i, tail_from, tail_to)
        assert 0 in tail and 1 not in tail
        stale = [m.stale for t_rx, m in probe.samples[f'/uav{i}/state']
                 if t_start <= t_rx <= tail_to]
        assert stale and not any(stale), f'follower {i}: stale states while flying'
    report_figures('test_vehicle_consensus: tail sample coverage', followers=coverage)


def test_every_process_exits_0_on_sigint(fleet):
    codes = fleet['codes']
    assert len(codes) == 3 * fleet['N'] + 1
    assert codes == {label: 0 for label in codes}, codes


def test_saturation_bounds_hold_on_the_wire(fleet, design):
    """Every setpoint a vehicle received: |a| <= p on the model axis, |delta a| <= r delta t
    between any two of them, the other axes held at hold_position.

    The bridge stamps each setpoint (time_boot_ms) with the time its references hold at, and
    advances them in whole periods, each moving a by at most r dt (sigma_r, then sigma_p, which
    is 1-Lipschitz); so the bound holds between received setpoints whatever was lost or late.
    Allowed: 2 ms for the two stamps' truncation to milliseconds, 1e-6 for MAVLink's float32.
    """
    N = fleet['N']
    for i in range(1, N + 1):
        d = design.followers[i - 1]
        log = np.load(fleet['log_dir'] / f'setpoints{i}.npz')
        a, p, v = log['a'], log['p'], log['v']
        assert a.shape[0] > 10 * SETPOINT_HZ, f'vehicle {i}: only {a.shape[0]} setpoints'
        assert np.abs(a[:, 0]).max() <= d.p + 1e-6, f'vehicle {i}: |a| = {np.abs(a[:, 0]).max()} > p'
        order = np.argsort(log['time_boot_ms'], kind='stable')
        t_ms, a0 = log['time_boot_ms'][order], a[order, 0]
        bound = d.r * (np.diff(t_ms) + 2.0) / 1000.0 + 1e-6
        ratio = np.abs(np.diff(a0)) / bound
        assert ratio.max() <= 1.0, f'vehicle {i}: |delta a| reaches {ratio.max():.4g} x r delta t'
        assert np.allclose(p[:, 1:], HOLD[1:], atol=1e-6) and not np.any(v[:, 1:]) and not np.any(a[:, 1:])
