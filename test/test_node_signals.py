"""Ctrl-C reaches every node, however it was started.

A shell without job control starts background jobs (``node &``) with SIGINT ignored, and Python
keeps an inherited SIG_IGN; the DDS backend's ``spin`` installs its own SIGINT and SIGTERM
handlers, which override it. And ``scripts/run_agent.sh`` forwards Ctrl-C to its nodes.

ROS_DOMAIN_ID 59-60 belong to this file.
"""
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from procs import ROOT, Probe, node_env, wait_until
from zeppelin_swarm import processes
from zeppelin_swarm.ros.topics import TYPES

pytestmark = [pytest.mark.multiprocess]

SCENARIO = ROOT / 'config' / 'scenarios' / 'uav4.yaml'
STATE, COMMAND = TYPES['state'], TYPES['command']
# Runs argv[1:] with SIGINT ignored, as `cmd &` in a non-interactive shell does.
IGNORING_SIGINT = ('import os, signal, sys; signal.signal(signal.SIGINT, signal.SIG_IGN); '
                   'os.execv(sys.argv[1], sys.argv[1:])')


def signal_masks(pid):
    """(ignored, caught) signal bit masks of process ``pid`` from /proc."""
    fields = dict(line.split(':\t', 1) for line in Path(f'/proc/{pid}/status').read_text().splitlines()
                  if ':\t' in line)
    return int(fields['SigIgn'], 16), int(fields['SigCgt'], 16)


def sigint_bit():
    return 1 << (signal.SIGINT - 1)


def start(cmd, domain, log):
    return processes.start(cmd, node_env(domain), log, cwd=ROOT)


def finish(proc, timeout=20.0):
    """The exit status of ``proc``, which has been sent SIGINT (SIGKILL after ``timeout``)."""
    return processes.wait_or_kill(proc, timeout)


def test_node_started_with_sigint_ignored_still_stops_on_sigint(tmp_path):
    # The wrapper really leaves SIGINT ignored in what it executes (control).
    control = start([sys.executable, '-c', IGNORING_SIGINT, sys.executable, '-c',
                     'import time; time.sleep(60)'], 59, subprocess.DEVNULL)
    try:
        wait_until(lambda: signal_masks(control.pid)[0] & sigint_bit(), 20,
                   'the control process running with SIGINT ignored')
    finally:
        control.kill()
        control.wait()
    probe = Probe(59)
    try:
        probe.record('/uav1/state', STATE, 'sensor')
        with open(tmp_path / 'plant.log', 'wb') as log:
            node = start([sys.executable, '-c', IGNORING_SIGINT, sys.executable, '-m',
                          'zeppelin_swarm.nodes.plant', '--ros-args', '-r', '__ns:=/uav1',
                          '-p', f'scenario:={SCENARIO}', '-p', 'agent_id:=1'], 59, log)
            probe.spin_until(lambda: probe.samples['/uav1/state'], 60, 'the first state message')
            ignored, caught = signal_masks(node.pid)
            assert caught & sigint_bit() and not ignored & sigint_bit()   # spin took SIGINT over
            node.send_signal(signal.SIGINT)
            rc = finish(node)
        assert rc == 0, (tmp_path / 'plant.log').read_text()[-2000:]
    finally:
        probe.close()


def children(pid):
    """PIDs whose parent is ``pid`` (from /proc)."""
    out = []
    for entry in Path('/proc').iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / 'stat').read_text()
            except OSError:
                continue
            if int(stat.rsplit(')', 1)[1].split()[1]) == pid:
                out.append(int(entry.name))
    return out


def running(pid):
    try:
        state = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()[0]
    except OSError:
        return False
    return state != 'Z'


def test_run_agent_stops_every_node_on_ctrl_c(tmp_path):
    """SIGINT to run_agent.sh's process group (what Ctrl-C in its terminal does): the script
    forwards it to its nodes (each in its own group), every node exits and the script returns 0."""
    probe = Probe(60)
    try:
        probe.record('/uav1/state', STATE, 'sensor')
        probe.record('/uav1/command', COMMAND)
        with open(tmp_path / 'run_agent.log', 'wb') as log:
            script = start([str(ROOT / 'scripts' / 'run_agent.sh'), '1', '--link', 'plant',
                            f'scenario:={SCENARIO}'], 60, log)
            probe.spin_until(lambda: probe.samples['/uav1/state'] and probe.samples['/uav1/command'],
                             90, 'state from the plant and a command from the follower')
            nodes = children(script.pid)
            assert len(nodes) == 2, nodes
            os.killpg(script.pid, signal.SIGINT)
            rc = finish(script, 30.0)
        wait_until(lambda: not any(running(p) for p in nodes), 10, 'every node gone')
        assert rc == 0, (tmp_path / 'run_agent.log').read_text()[-3000:]
    finally:
        probe.close()
