"""processes.start / stop: a stop reaches every node of a script, whatever the parent inherited.

A script that forwards SIGINT to a child in a process group of its own (as run_swarm.sh does)
is stopped (a) from a parent that itself runs with SIGINT ignored (a background job of a
non-interactive shell: bash could not trap it then), and (b) when it does not exit in time:
then the script and every process below it are killed, so nothing outlives the stop.
"""
import os
import subprocess
import sys
import textwrap
import time

from zeppelin_swarm import processes

FORWARDING = textwrap.dedent('''\
    set -m
    sleep 300 & child=$!
    trap 'kill -INT -- -$child; wait $child; exit 0' INT
    echo "$child" > "$1"
    wait $child
''')

#: Run in a separate interpreter: start the script, stop it, print its status and whether its
#: child is still alive. argv: script, pid file.
RUNNER = textwrap.dedent('''\
    import os, signal, sys, time
    if sys.argv[3] == 'ignore':
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    from zeppelin_swarm import processes
    proc = processes.start(['bash', sys.argv[1], sys.argv[2]], dict(os.environ))
    end = time.monotonic() + 30
    while not (os.path.exists(sys.argv[2]) and open(sys.argv[2]).read().strip()):
        assert time.monotonic() < end and proc.poll() is None, 'script did not start'
        time.sleep(0.05)
    child = int(open(sys.argv[2]).read())
    timeout = float(sys.argv[4])
    below = child in processes.descendants(proc.pid)
    rc = processes.stop(proc, timeout=timeout)
    end = time.monotonic() + 10
    alive = lambda: os.path.exists(f'/proc/{child}') and \\
        open(f'/proc/{child}/stat').read().rsplit(')', 1)[1].split()[0] != 'Z'
    while alive() and time.monotonic() < end:
        time.sleep(0.05)
    print(repr(rc), below, alive())
''')


def _run(tmp_path, script, parent_sigint, timeout):
    (tmp_path / 's.sh').write_text(script)
    out = subprocess.run([sys.executable, '-c', RUNNER, tmp_path / 's.sh', tmp_path / 'pid',
                          parent_sigint, str(timeout)], capture_output=True, text=True,
                         timeout=90)
    assert out.returncode == 0, out.stderr
    return out.stdout.strip()


def test_sigint_reaches_a_scripts_child_when_the_parent_ignores_sigint(tmp_path):
    assert _run(tmp_path, FORWARDING, 'ignore', 30) == '0 True False'


def test_sigint_reaches_a_scripts_child(tmp_path):
    assert _run(tmp_path, FORWARDING, 'default', 30) == '0 True False'


def test_a_script_that_does_not_stop_is_killed_with_everything_below_it(tmp_path):
    stubborn = FORWARDING.replace("trap 'kill -INT -- -$child; wait $child; exit 0' INT",
                                  "trap '' INT")
    assert _run(tmp_path, stubborn, 'default', 1) == "'killed (no exit within 1 s)' True False"
