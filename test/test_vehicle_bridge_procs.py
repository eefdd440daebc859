"""bridge node <-> MAVLink stand-in vehicle as separate OS processes over UDP loopback.

ROS_DOMAIN_ID 50-54 and UDP ports 47200-47299 belong to this file.
"""
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from procs import ROOT, Swarm, node_env, report_figures, wait_until
from zeppelin_swarm import processes

pytestmark = [pytest.mark.multiprocess, pytest.mark.slow]


def start_standin(domain, port, log_dir, position=(0.5, 0.0, 1.0), extra=()):
    cmd = processes.module_command('zeppelin_swarm.vehicles.standin_vehicle',
                                   '--link', f'udpout:127.0.0.1:{port}', '--position', *position,
                                   *extra)
    return processes.start(cmd, node_env(domain), open(log_dir / 'standin.log', 'wb'), cwd=ROOT)


def start_engaging_bridge(swarm, port, *params):
    """The bridge of /uav1 on the stand-in at ``port``, arming and switching mode by itself."""
    return swarm.start('bridge', 'bridge', '-r', '__ns:=/uav1', '-p', f'link:=udpin:127.0.0.1:{port}',
                       *params, '-p', 'arm_on_start:=true', '-p', 'offboard_on_start:=true',
                       '-p', 'prestream_s:=0.3')


class Probe:
    """Test-side node: publishes commands to /uav1/command, records /uav1/state."""

    def __init__(self, domain):
        os.environ.update(node_env(domain))
        from zeppelin_swarm.ros import node_api
        self.api = node_api
        self.node = node_api.create_node('probe', [])
        self.Cmd = self.node.message_class('zeppelin_swarm_msgs/msg/InputCommand')
        self.Header = self.node.message_class('std_msgs/msg/Header')
        self.pub = self.node.publisher('/uav1/command', 'zeppelin_swarm_msgs/msg/InputCommand', 'sensor')
        self.states = []
        self.node.subscription('/uav1/state', 'zeppelin_swarm_msgs/msg/AgentState',
                               lambda m: self.states.append((time.monotonic(), m)), 'sensor')

    def spin(self, seconds, u=None):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            if u is not None:
                self.pub.publish(self.Cmd(header=self.Header(stamp=self.node.stamp(), frame_id=''),
                                          agent_id=1, input=list(u), mode=0))
            self.api.spin_once(self.node, 0.005)

    def close(self):
        self.node.destroy()


def test_bridge_flies_the_standin_and_fails_safe(tmp_path):
    domain, port = 50, 47201
    vehicle = start_standin(domain, port, tmp_path)
    probe = Probe(domain)
    try:
        with Swarm(domain, tmp_path) as swarm:
            start_engaging_bridge(swarm, port, '-p', 'axes:=1', '-p', 'position_limit:=2.0',
                                  '-p', 'rate_limit:=1.0')
            wait_until(lambda: (probe.spin(0.02), any(not m.stale for _, m in probe.states))[1],
                       30, 'a fresh state from the bridge', swarm)
            # Engaged once the bridge brakes by itself (no command yet): wait for the log line.
            wait_until(lambda: (probe.spin(0.05), 'link up' in swarm.procs['bridge'].output())[1],
                       10, 'the link', swarm)
            probe.spin(2.0)                                 # mode + arming + settle
            x_start = probe.states[-1][1].state[0]
            n0 = len(probe.states)
            probe.spin(1.0, u=[3.0])                        # jerk beyond r = 1: sigma_r caps it
            probe.spin(1.0, u=[-3.0])
            probe.spin(0.3, u=[0.0])
            seen = [m for _, m in probe.states[n0:]]
            s = np.array([m.actuator[0] for m in seen])
            v = np.array([m.state[1] for m in seen])
            assert s.max() <= 1.0 * 1.0 + 0.05         # s <= r * 1 s: rate limit held
            assert s.max() > 0.8                       # and it did ramp at (about) r
            assert v.max() > 0.6                       # the vehicle followed: v ~ int s = 1 m/s
            assert seen[-1].state[0] - x_start > 0.5   # and moved east
            assert all(not m.stale for m in seen)

            # Freeze the vehicle process: heartbeats stop -> stale; resume -> fresh again.
            vehicle.send_signal(signal.SIGSTOP)
            try:
                wait_until(lambda: (probe.spin(0.02), probe.states[-1][1].stale)[1], 10,
                           'stale state after heartbeat loss', swarm)
            finally:
                vehicle.send_signal(signal.SIGCONT)
            wait_until(lambda: (probe.spin(0.02), not probe.states[-1][1].stale)[1], 10,
                       'fresh state after the vehicle is back', swarm)
            # the log line may come after the stale state it explains
            wait_until(lambda: 'heartbeat lost' in swarm.procs['bridge'].output(), 10,
                       'the bridge logging the heartbeat loss', swarm)
            codes = swarm.stop()
        assert codes == {'bridge': 0}
    finally:
        probe.close()
        assert processes.stop(vehicle) == 0


def test_bench_bridge_quick_runs():
    """The bench runs; every flip of the command reaches the vehicle, the setpoints arrive in
    the order of the time they hold at and never jerk beyond r in the vehicle's units, though
    the command asks for 2 r. The setpoint rate and the latency are the bench's figures
    (reported, not asserted: they drift with the host's load)."""
    out = subprocess.run([sys.executable, '-m', 'zeppelin_swarm.cli', 'bench', 'bridge', '--quick'],
                         cwd=ROOT, env=node_env(69), capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    result = json.loads(out.stdout)
    assert result['name'] == 'bridge' and result['flips_seen'] == result['flips'] > 0
    assert result['setpoints_in_order']
    assert result['jerk_max_mps3'] <= result['jerk_limit_mps3'] + 1e-6, result
    report_figures('test_vehicle_bridge_procs: bench bridge --quick',
                   **{k: result[k] for k in ('setpoint_rate_hz', 'setpoint_interval_ms', 'median',
                                             'p99', 'max', 'jerk_max_mps3')})


def test_bridge_flies_a_mission_agent_with_the_mission_limits(tmp_path):
    """A bridge given a kind: mission file takes D (2 for Scenario 2), a_max (p) and j_max (r)
    from it: state carries the D axes, a command of another length is dropped, and a jerk
    command beyond j_max ramps the actuator at no more than r (domain 145, UDP 47290)."""
    from zeppelin_swarm.scenario import load
    path = ROOT / 'config/scenarios/paper_scenario2.yaml'
    sc = load(path)
    domain, port = 145, 47290
    vehicle = start_standin(domain, port, tmp_path)
    probe = Probe(domain)
    try:
        with Swarm(domain, tmp_path) as swarm:
            start_engaging_bridge(swarm, port, '-p', f'scenario:={path}', '-p', 'agent_id:=1')
            wait_until(lambda: (probe.spin(0.02), any(not m.stale for _, m in probe.states))[1],
                       30, 'a fresh state from the bridge', swarm)
            out = swarm.procs['bridge'].output()
            assert f'D={sc.dimension}, p={sc.a_max}, r={sc.j_max}' in out, out
            wait_until(lambda: (probe.spin(0.05), 'link up' in swarm.procs['bridge'].output())[1],
                       10, 'the link', swarm)
            probe.spin(2.0)
            probe.spin(0.3, u=[0.0, 0.0, 0.0])              # wrong length for D = 2: dropped
            n0 = len(probe.states)
            probe.spin(1.0, u=[5.0 * sc.j_max, 0.0])        # beyond r: sigma_r caps the ramp
            seen = [m for _, m in probe.states[n0:]]
            assert all(len(m.state) == 2 * sc.dimension and len(m.actuator) == sc.dimension
                       for m in seen)
            s = np.array([m.actuator[0] for m in seen])
            assert s.max() <= sc.j_max * 1.0 + 0.05          # s <= r * 1 s
            assert s.max() > 0.8 * sc.j_max * 0.9            # and it ramped at (about) r
            probe.spin(0.3, u=[0.0, 0.0])
            codes = swarm.stop()
            assert codes == {'bridge': 0}
            log = (tmp_path / 'bridge.log').read_text()
            assert 'dropping a bad message on /uav1/command: input: 3 values, expected 2' in log, log
    finally:
        probe.close()
        assert processes.stop(vehicle) == 0
