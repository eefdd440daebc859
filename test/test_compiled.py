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
