"""Semi-global tuning of eps (Theorem 1 proves a small enough eps exists; this finds one).

The search is pure: it walks a logarithmic grid from the largest eps down and asks an
``evaluate(eps)`` callable (the simulator supplies one that runs the closed loop from every
corner of the initial set) whether eps works. The first eps that works is the answer.
"""
from dataclasses import dataclass, field
from itertools import product

import numpy as np

from ..errors import AssumptionError

__all__ = ['epsilon_grid', 'box_corners', 'low_gain_excess', 'TuneStep', 'TuneResult', 'search']


def epsilon_grid(largest=1.0, smallest=1e-3, per_decade=4):
    """Logarithmic grid of eps from ``largest`` down to ``smallest`` (both included)."""
    k = int(round(np.log10(largest / smallest) * per_decade))
    return tuple(float(e) for e in np.logspace(np.log10(largest), np.log10(smallest), k + 1))


def box_corners(center, half_width, max_corners, rng):
    """Corners of the box ``center +- half_width`` (componentwise).

    Parameters
    ----------
    center : (k,) array
    half_width : float or (k,) array
        Zero components do not multiply the corners.
    max_corners : int
        When the box has more corners, a random subset of this many (always including the two
        opposite corners ``center +- half_width``).
    rng : np.random.Generator

    Returns
    -------
    (K, k) array
    """
    center = np.asarray(center, float)
    half = np.broadcast_to(np.asarray(half_width, float), center.shape)
    free = np.flatnonzero(half > 0)
    if free.size == 0:
        return center[None, :].copy()
    if 2 ** free.size <= max_corners:
        signs = np.array(list(product((-1.0, 1.0), repeat=free.size)))
    else:
        signs = rng.choice((-1.0, 1.0), size=(max(max_corners - 2, 0), free.size))
        signs = np.vstack([np.ones(free.size), -np.ones(free.size), signs])[:max_corners]
    out = np.repeat(center[None, :], len(signs), axis=0)
    out[:, free] += signs * half[free]
    return out


def low_gain_excess(BtP, x_tilde, delta_p):
    """How far the low-gain condition of the proof fails: ``max_t |B^T P x~(t)|_inf - delta_p``.

    Parameters
    ----------
    BtP : (q, n) array
    x_tilde : (T, n) array
        ``x - Pi w`` after the observer has converged.
    delta_p : float
        Position margin ``p - sup |Gamma w|`` (Assumption 4).

    Returns
    -------
    float
        Negative or zero when the condition holds.
    """
    if x_tilde.shape[0] == 0:
        return -delta_p
    return float(np.abs(x_tilde @ BtP.T).max() - delta_p)


@dataclass
class TuneStep:
    """One eps tried: ``ok`` and, when not, ``reason``."""
    eps: float
    ok: bool
    reason: str = ''
    details: dict = field(default_factory=dict)


@dataclass
class TuneResult:
    """The search: every step tried (largest eps first) and the eps chosen."""
    eps: float
    steps: list
    design: object = None

    @property
    def rejected_larger(self):
        """The step just above the chosen eps (why the next larger eps failed), or None."""
        return self.steps[-2] if len(self.steps) > 1 else None


def search(grid, evaluate):
    """The largest eps of ``grid`` for which ``evaluate(eps)`` returns an ok :class:`TuneStep`.

    Raises
    ------
    AssumptionError
        No eps on the grid works (with the reason for the smallest).
    """
    steps = []
    for eps in sorted(grid, reverse=True):
        step = evaluate(eps)
        steps.append(step)
        if step.ok:
            return TuneResult(eps=step.eps, steps=steps, design=step.details.get('design'))
    raise AssumptionError(f'epsilon: auto found no eps on the grid down to {min(grid):g} for '
                          f'which every corner of the initial set converges ({steps[-1].reason});'
                          ' a longer sim.duration gives small eps time to converge')
