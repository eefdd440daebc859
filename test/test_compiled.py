"""planning/compiled.py: kernels compiled by numba on first call."""
import sys

import numpy as np
import pytest

from zeppelin_swarm.errors import ZeppelinError
from zeppelin_swarm.planning.compiled import kernel


def _cumulative(x):
    out = np.empty_like(x)
    total = 0.0
    for i in range(x.shape[0]):
        total += x[i]
        out[i] = total
    return out


def test_a_kernel_runs_compiled_and_computes_what_its_python_does():
    compiled = kernel(_cumulative)
    x = np.random.default_rng(3).normal(size=50)
    np.testing.assert_array_equal(compiled(x), compiled.py_func(x))
    np.testing.assert_allclose(compiled(x), np.cumsum(x), rtol=1e-12, atol=1e-12)
    assert compiled.__name__ == '_cumulative'


def test_without_numba_a_kernel_is_one_clear_error(monkeypatch):
    """A Python without numba (a ROS 2 machine where requirements.txt was not installed) gets
    the command line's one-line error (a ZeppelinError: exit status 2), not a traceback."""
    monkeypatch.setitem(sys.modules, 'numba', None)
    with pytest.raises(ZeppelinError, match=r'needs numba .*requirements\.txt'):
        kernel(_cumulative)(np.zeros(3))


def test_plants_and_followers_do_not_load_numba():
    """Only planners run kernels: a plant or a follower reads the mission file (its checks
    included), builds its vehicle model and its reference tracker, and numba (its import and
    its cache loads, ~0.3 s of each node's start) stays out of the process."""
    import subprocess
    code = '\n'.join([
        'import sys, numpy as np',
        'import zeppelin_swarm.nodes.plant, zeppelin_swarm.nodes.follower',
        'from zeppelin_swarm.scenario.mission import load_mission',
        'from zeppelin_swarm.agent.design import agent_model',
        'from zeppelin_swarm.agent.tracking import ReferenceTracker',
        'for name in ("paper_scenario1", "paper_scenario2", "bench_8x6_8obstacles"):',
        '    sc = load_mission(f"config/scenarios/{name}.yaml")',
        '    agent_model(sc, sc.ids[0])',
        '    ReferenceTracker(sc, sc.ids[0], 0.01, np.zeros(4 * sc.dimension))',
        'print("numba" in sys.modules)'])
    from pathlib import Path
    root = Path(__file__).resolve().parents[1]
    out = subprocess.run([sys.executable, '-c', code], cwd=root, capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == 'False', out.stdout
