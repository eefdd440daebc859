"""scripts/run_swarm.sh and run_agent.sh: every node its own process; Ctrl-C stops them all."""
import subprocess

import pytest

from procs import ROOT, Probe, node_env
from zeppelin_swarm import processes

DOMAIN = 35
SCENARIO = 'config/scenarios/hetero4.yaml'


def test_run_agent_usage_errors_exit_2():
    for args in ([], ['x'], ['1', 'rate_hz']):
        res = subprocess.run([str(ROOT / 'scripts' / 'run_agent.sh'), *args], cwd=ROOT,
                             env=node_env(DOMAIN), capture_output=True, text=True, timeout=30)
        assert res.returncode == 2 and res.stderr.strip(), (args, res.stderr)


@pytest.mark.multiprocess
@pytest.mark.slow
def test_run_swarm_starts_every_agent_and_stops_all_on_ctrl_c(tmp_path):
    probe = Probe(DOMAIN)
    for i in range(1, 5):
        probe.record(f'/uav{i}/command', 'zeppelin_swarm_msgs/msg/InputCommand')
    log = open(tmp_path / 'run_swarm.log', 'w')
    script = processes.start([ROOT / 'scripts' / 'run_swarm.sh', SCENARIO], node_env(DOMAIN),
                             log, cwd=ROOT)
    try:
        probe.spin_until(lambda: all(probe.samples[f'/uav{i}/command'] for i in range(1, 5))
                         or script.poll() is not None, 90, 'a command from every follower')
        assert script.poll() is None, (tmp_path / 'run_swarm.log').read_text()
    finally:
        rc = processes.stop(script, timeout=30)     # SIGINT: what Ctrl-C sends to the script
        probe.close()
    out = (tmp_path / 'run_swarm.log').read_text()
    # the script waits for every node and exits 0 only when each of them exited 0
    assert rc == 0, out
    assert out.count('loop:') == 4 and out.count('rejected messages: 0') == 8, out
