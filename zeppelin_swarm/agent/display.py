"""What people see of one agent's planning, as plain geometry: the paths over the planning
horizon and the marker shapes (common region, own region, formation slots, targets).

The planner node turns these into ``nav_msgs/Path`` and ``visualization_msgs/MarkerArray``
(:mod:`zeppelin_swarm.ros.convert`); nothing here knows a message.
"""
from dataclasses import dataclass

import numpy as np

from ..planning.formations import slot_positions
from ..planning.intersection import polygon_vertices
from ..planning.trajectories import trajectory_of
from .targets import leader_position

__all__ = ['Shape', 'horizon_path', 'plan_path', 'leader_path', 'planning_shapes']

COMMON_RGBA = (0.55, 0.35, 0.8, 0.9)
OWN_RGBA = (0.3, 0.6, 0.9, 0.5)
SLOTS_RGBA = (0.2, 0.4, 1.0, 0.6)
TARGETS_RGBA = (0.1, 0.8, 0.2, 1.0)


@dataclass(frozen=True)
class Shape:
    """One marker: ``kind`` ``'line_strip'``, ``'sphere_list'`` or ``'points'`` through
    ``points`` (k, D) [m, ENU world], ``scale`` [m], colour ``rgba`` (4 numbers in [0, 1])."""
    name: str
    kind: str
    points: np.ndarray
    scale: float
    rgba: tuple


def horizon_path(t_from, t_ref, start, segments, horizon, samples):
    """Samples of a jerk trajectory (``start`` (3+, D) at ``t_ref`` [s], ``segments``) over
    ``horizon`` [s] from ``t_from``: ``(times (samples,), points (samples, D))``."""
    times = t_from + np.linspace(0.0, horizon, samples)
    return times, trajectory_of(start, segments).sample(times - t_ref)[0]


def plan_path(plan, horizon, samples):
    """A :class:`~zeppelin_swarm.planning.protocol.PlanData` over the horizon from its start."""
    return horizon_path(plan.start_time, plan.start_time, plan.start, plan.segments, horizon,
                        samples)


def leader_path(leader, t0, horizon, samples):
    """The agreed leader ``(start_time, w (4, D), segments)`` over the horizon from the later
    of its start and ``t0`` (the cycle start) [s]."""
    t, w, segs = leader
    return horizon_path(max(t, t0), t, w, segs, horizon, samples)


def _outline(poly):
    if poly is None:
        return None
    v = polygon_vertices(poly.A, poly.b)
    return np.vstack([v, v[:1]]) if len(v) else None


def planning_shapes(outcome, leader, formations, formation, t0, targets, agent_radius,
                    dimension):
    """The marker shapes of a decided cycle.

    Parameters
    ----------
    outcome : CycleOutcome
        Its common and own regions are drawn as closed outlines (2-D only).
    leader : (start_time, w (4, D), segments)
        The agreed virtual leader; the slots of ``formation`` are drawn around it at ``t0``.
    formations : Formations
    formation : str or None
        The template flown (None or '': no slots).
    t0 : float
        The cycle start [s].
    targets : (T, D) array
        The mission's targets [m].
    agent_radius : float
        m (slot spheres are 2 r across).
    dimension : int

    Returns
    -------
    list of Shape
    """
    shapes = []
    if dimension == 2:
        for name, poly, rgba in (('common_region', outcome.common, COMMON_RGBA),
                                 ('own_region', outcome.region, OWN_RGBA)):
            line = _outline(poly)
            if line is not None:
                shapes.append(Shape(name, 'line_strip', line, 0.02, rgba))
    if formation:
        slots = slot_positions(formations[formation].offsets, leader_position(leader, t0))
        shapes.append(Shape('slots', 'sphere_list', slots, 2 * agent_radius, SLOTS_RGBA))
    shapes.append(Shape('targets', 'points', np.asarray(targets, float), 0.1, TARGETS_RGBA))
    return shapes
