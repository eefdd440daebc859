"""Template formations (Section 4.1): priority, the transform (20), feasibility and agreement.

A template f is a list of slot offsets ``Δp_i^f`` from the reference point (the virtual leader
p_0): agent i's slot is ``p_0 + Δp_i^f``. Law (6) then runs on the shifted output
``ŷ_i = p_i − Δp_i^f`` of (20), which turns formation keeping into output consensus with p_0.
Templates are listed in priority order (index 0 is preferred, e.g. square before line).
"""
from dataclasses import dataclass

import numpy as np

__all__ = ['Template', 'Formations', 'slot_positions', 'shifted_output', 'fits', 'choose']


@dataclass(frozen=True)
class Template:
    """One template formation.

    Attributes
    ----------
    name : str
    offsets : ndarray (N, D)
        ``Δp_i^f`` per slot (m, world frame), slot k for the k-th agent.
    """
    name: str
    offsets: np.ndarray


def slot_positions(offsets, leader_p):
    """Slot positions ``p_0 + Δp_i^f`` (m): ``(N, D)`` for ``offsets (N, D)``, ``leader_p (D,)``."""
    return np.asarray(leader_p, float)[None, :] + np.asarray(offsets, float)


def shifted_output(p_i, offset):
    """The transform (20): ``ŷ_i = p_i − Δp_i^f`` (also the position block of ``x̂_i``)."""
    return np.asarray(p_i, float) - np.asarray(offset, float)


def fits(offsets, polytope, leader_p, agent_radius):
    """True when every slot's disc/ball of radius ``agent_radius`` lies inside ``polytope``.

    Parameters
    ----------
    offsets : array_like (N, D)
    polytope : Polytope
        The common obstacle-free region (unit-norm rows).
    leader_p : array_like (D,)
        The virtual leader's predicted position at t0 + dt3 (m).
    agent_radius : float (m)
    """
    return bool(np.all(polytope.contains(slot_positions(offsets, leader_p), agent_radius)))


class Formations:
    """The templates of a mission in priority order.

    Parameters
    ----------
    templates : sequence of Template
        Index 0 has the highest priority. Names must be unique and non-empty; every template has
        the same number of slots and dimension.
    """

    def __init__(self, templates):
        self.templates = tuple(templates)
        names = [t.name for t in self.templates]
        if len(set(names)) != len(names) or not all(names):
            raise ValueError(f'template names must be unique and non-empty, got {names}')
        shapes = {np.shape(t.offsets) for t in self.templates}
        if len(shapes) > 1:
            raise ValueError(f'templates have different slot arrays {sorted(shapes)}')
        self._index = {n: k for k, n in enumerate(names)}

    @property
    def names(self):
        return tuple(t.name for t in self.templates)

    def index(self, name):
        return self._index[name]

    def __getitem__(self, name):
        return self.templates[self._index[name]]

    def __len__(self):
        return len(self.templates)

    def fits_all(self, polytope, leader_p, agent_radius):
        """:func:`fits` for every template, in priority order (a tuple of bool)."""
        return tuple(fits(t.offsets, polytope, leader_p, agent_radius) for t in self.templates)


def choose(formations, current, fits_, streak=None, upgrade_hold=2):
    """The agreement rule of Section 4.4 step (5).

    Keep the ``current`` template while it fits, else take the highest-priority template that
    fits, else None (individual navigation). A template of higher priority than ``current``
    replaces it once it has fitted in ``upgrade_hold`` consecutive decisions (``streak``), which
    is how the swarm returns to the square after a corridor (paper, Scenario 2) without
    flickering at the corridor's mouth.

    Parameters
    ----------
    formations : Formations
    current : str or None
    fits_ : sequence of bool
        Agreed fits, one per template in priority order.
    streak : sequence of int, optional
        Consecutive decisions (including this one) each template has fitted.
    upgrade_hold : int

    Returns
    -------
    str or None
    """
    fitting = [k for k, ok in enumerate(fits_) if ok]
    if not fitting:
        return None
    best = fitting[0]
    if current is None or current not in formations.names:
        return formations.templates[best].name
    cur = formations.index(current)
    if best < cur and (streak is None or streak[best] >= upgrade_hold):
        return formations.templates[best].name
    if fits_[cur]:
        return current
    return formations.templates[best].name
