"""Kernels compiled by numba on first call.

The planner's inner loops (the PSO's sampling, region test, cost and search step, the NF's
lookup) run on arrays of a few thousand numbers, where numpy's per-call overhead, not the
arithmetic, sets the time: as plain loops compiled by numba they are several times cheaper.
numba is imported, and a kernel compiled (or loaded from its on-disk cache, ``__pycache__``),
only when a kernel is first called, so the nodes that never plan (followers, plants) never
load it.
"""
import functools

from ..errors import ZeppelinError

__all__ = ['kernel', 'MissingNumba']


class MissingNumba(ZeppelinError):
    """numba, which the planner's kernels need, cannot be imported."""


def kernel(function):
    """Decorate a function of numbers and numpy arrays to run compiled (``numba.njit``,
    cached on disk); the plain Python function stays at ``.py_func``."""
    compiled = None

    @functools.wraps(function)
    def call(*args):
        nonlocal compiled
        if compiled is None:
            try:
                from numba import njit
            except ImportError as exc:
                raise MissingNumba(
                    f'the planner needs numba ({exc}): install the dependencies of '
                    'requirements.txt into this Python, e.g. python3 -m pip install '
                    '"numba>=0.59" (README, "On a ROS 2 Jazzy machine")') from None
            compiled = njit(cache=True)(function)
        return compiled(*args)

    call.py_func = function
    return call
