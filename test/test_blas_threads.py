"""One BLAS thread per process: importing the package before numpy keeps OpenBLAS to its
calling thread (a swarm's dozen processes would otherwise spin extra threads on shared cores),
and a user's own setting of the variable wins."""
import os
import subprocess
import sys

import pytest

#: Import the package, then numpy, do one product large enough for OpenBLAS to thread, and
#: print the interpreter's thread count and the variable.
PROBE = ('import zeppelin_swarm, os, numpy as np; a = np.ones((600, 600)); a @ a; '
         'print(len(os.listdir("/proc/self/task")), os.environ["OPENBLAS_NUM_THREADS"])')

VARIABLES = ('OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS', 'MKL_NUM_THREADS')


def _probe(**extra):
    env = {k: v for k, v in os.environ.items() if k not in VARIABLES}
    env.update(extra)
    out = subprocess.run([sys.executable, '-c', PROBE], env=env, capture_output=True,
                         text=True, timeout=60, check=True).stdout.split()
    return int(out[0]), out[1]


@pytest.mark.skipif(not os.path.isdir('/proc/self/task'), reason='needs /proc to count threads')
def test_a_process_of_the_package_runs_blas_on_one_thread():
    threads, value = _probe()
    assert value == '1'
    assert threads == 1


@pytest.mark.skipif(not os.path.isdir('/proc/self/task') or (os.cpu_count() or 1) < 2,
                    reason='needs /proc and two cores to see a second BLAS thread')
def test_the_users_own_setting_wins():
    threads, value = _probe(OPENBLAS_NUM_THREADS='2')
    assert value == '2'
    assert threads == 2
