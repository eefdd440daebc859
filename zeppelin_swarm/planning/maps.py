"""Random feasible mission maps, seeded: ``wall``, ``clutter``, ``zigzag`` and ``forest``.

Each map is an area ``[0, W] x [0, H]`` (metres, ENU world), convex obstacles (boxes and
counter-clockwise polygons), a start point for the swarm and targets. The layouts:

- ``wall`` — a wall across the area (0.3-0.8 m thick, between 35 % and 55 % of W) with one
  corridor 0.6-1.0 m wide through it; start left of it, the targets right of it;
- ``clutter`` — 4-7 boxes and triangles (0.3-1.5 m across) anywhere but on the start and
  targets;
- ``zigzag`` — two walls across the area, each with one gap 1.1-1.5 m wide, the first gap in the
  upper half and the second in the lower (or the other way round), to weave through;
- ``forest`` — 12-20 small posts (boxes, triangles and hexagons, 0.1-0.45 m across) over the
  middle.

A map counts as **feasible** (:func:`feasibility`) when a disc of radius ``disc`` (0.15 m)
connects the start and every target inside the area (the free cells of the map, eroded by the
disc through a Euclidean distance transform, in one 8-connected component) and every target
has ``room`` (0.55 m) of free space around it (obstacles and the area walls at least that far).
:func:`generate_map` draws layouts from the seed until one is feasible. Pure numpy/scipy; the
:class:`numpy.random.Generator` is seeded from ``(layout, seed)`` only.
"""
from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage

from .world import World, box_vertices

__all__ = ['LAYOUTS', 'MissionMap', 'feasibility', 'generate_map', 'map_world']

#: The layouts :func:`generate_map` draws.
LAYOUTS = ('wall', 'clutter', 'zigzag', 'forest')
_LAYOUT_SALT = {name: k for k, name in enumerate(LAYOUTS)}


@dataclass
class MissionMap:
    """A generated map.

    Attributes
    ----------
    layout : str
    seed : int
    size : (float, float)
        Area W x H [m]; the area is ``[0, W] x [0, H]``.
    obstacles : list of dict
        ``{'box': {'min': [x, y], 'max': [x, y]}}`` or ``{'polygon': [[x, y], ...]}`` (CCW), as
        a mission file writes them.
    start : ndarray, (2,)
        Where the swarm's formation is centred at the start [m].
    targets : ndarray, (K, 2)
        Targets in order [m].
    feasibility : dict
        :func:`feasibility` of the map.
    attempts : int
        Layouts drawn until this feasible one.
    """
    layout: str
    seed: int
    size: tuple
    obstacles: list
    start: np.ndarray
    targets: np.ndarray
    feasibility: dict = field(default_factory=dict)
    attempts: int = 1


def map_world(size, obstacles):
    """The :class:`World` of an area ``size`` (W, H) [m] and obstacles in file form."""
    verts = []
    for o in obstacles:
        if 'box' in o:
            verts.append(box_vertices(o['box']['min'], o['box']['max']))
        else:
            verts.append(np.asarray(o['polygon'], float))
    return World([0.0, 0.0], list(size), verts)


def feasibility(world, start, targets, disc=0.15, room=0.55, resolution=0.05):
    """Whether a disc connects ``start`` and every target, and every target has room.

    Parameters
    ----------
    world : World
        2-D map; the area walls count as obstacles here.
    start : array_like, (2,)
        Start point [m].
    targets : array_like, (K, 2)
        Targets [m].
    disc : float
        Radius [m] of the disc that must pass from the start to every target.
    room : float
        Free space [m] every target needs around it (to obstacles and to the area walls).
    resolution : float
        Grid cell [m] of the connectivity test (the disc is tested at cell centres, the
        distance transform is exact on the grid; cells within half a cell of the disc's
        boundary are counted as blocked, so the test errs towards infeasible).

    Returns
    -------
    dict
        ``feasible`` (bool), ``connected`` (bool: start and every target in one component of
        the eroded free space), ``target_room`` (least free distance at a target [m]),
        ``start_room`` [m], ``disc``, ``room``.
    """
    start, targets = np.asarray(start, float), np.atleast_2d(np.asarray(targets, float))
    occupied = world.rasterise(resolution)
    padded = np.pad(occupied, 1, constant_values=True)          # the area walls block too
    edt = ndimage.distance_transform_edt(~padded) * resolution
    # a cell centre's distance to the nearest blocked cell centre, minus half a cell: a lower
    # bound on its distance to the blocked region
    passable = edt - 0.5 * resolution * np.sqrt(2) >= disc
    labels, _ = ndimage.label(passable, structure=np.ones((3, 3), bool))

    def label_of(p):
        idx = np.floor((p - world.lo) / resolution).astype(int) + 1
        idx = np.clip(idx, 0, np.array(labels.shape) - 1)
        return labels[tuple(idx)]
    ids = [label_of(p) for p in np.vstack([start, targets])]
    connected = bool(ids[0] != 0 and all(k == ids[0] for k in ids))

    def free_room(p):
        walls = np.minimum(p - world.lo, world.hi - p).min(axis=1)
        return np.minimum(world.clearance(p), walls)
    target_room = float(free_room(targets).min())
    start_room = float(free_room(start[None])[0])
    return dict(feasible=bool(connected and target_room >= room), connected=connected,
                target_room=target_room, start_room=start_room, disc=float(disc),
                room=float(room))


def generate_map(layout, seed, size=(8.0, 6.0), targets=2, start_room=0.75, disc=0.15,
                 room=0.55, max_attempts=200):
    """A random feasible map of ``layout`` from ``seed``.

    Parameters
    ----------
    layout : {'wall', 'clutter', 'zigzag', 'forest'}
    seed : int
        >= 0; the same (layout, seed, size, targets) gives the same map.
    size : (float, float)
        Area W x H [m], each at least 3 m.
    targets : int
        Number of targets, >= 1.
    start_room : float
        Free space [m] kept around the start for the formation.
    disc, room : float
        The feasibility test's disc radius and target room [m] (:func:`feasibility`).
    max_attempts : int
        Layouts drawn before giving up.

    Returns
    -------
    MissionMap

    Raises
    ------
    ValueError
        Unknown layout, bad size or count, or no feasible map within ``max_attempts``.
    """
    if layout not in LAYOUTS:
        raise ValueError(f'layout: expected one of {", ".join(LAYOUTS)}, got {layout!r}')
    W, H = (float(v) for v in size)
    if W < 3.0 or H < 3.0:
        raise ValueError(f'size: expected W and H of at least 3 m, got {W:g} x {H:g}')
    if int(targets) < 1:
        raise ValueError(f'targets: expected at least 1, got {targets}')
    if int(seed) < 0:
        raise ValueError(f'seed: expected an integer >= 0, got {seed}')
    rng = np.random.default_rng([int(seed), _LAYOUT_SALT[layout], 11])
    draw = _DRAW[layout]
    for attempt in range(1, max_attempts + 1):
        start, goals, obstacles = draw(rng, W, H, int(targets), start_room, room)
        if goals is None:
            continue
        world = map_world((W, H), obstacles)
        if world.clearance(start[None])[0] < start_room:
            continue
        report = feasibility(world, start, goals, disc, room)
        if report['feasible']:
            return MissionMap(layout, int(seed), (W, H), obstacles, start, goals, report,
                              attempt)
    raise ValueError(f'no feasible {layout} map of {W:g} x {H:g} m in {max_attempts} '
                     f'attempts (seed {seed})')


# -- layouts -------------------------------------------------------------------------------------
def _box(lo, hi):
    return {'box': {'min': [round(float(v), 3) for v in lo], 'max': [round(float(v), 3) for v in hi]}}


def _polygon(points):
    return {'polygon': [[round(float(x), 3), round(float(y), 3)] for x, y in points]}


def _points(rng, n, lo, hi, keep_from, apart, far=0.0, tries=200):
    """``n`` points uniform in the box [lo, hi], each ``apart`` from the others and from the
    points ``keep_from`` and, for the first, ``far`` from ``keep_from[0]``; None if it fails."""
    out = []
    for _ in range(tries):
        p = rng.uniform(lo, hi)
        others = list(keep_from) + out
        if all(np.linalg.norm(p - q) >= apart for q in others) and (
                out or np.linalg.norm(p - keep_from[0]) >= far):
            out.append(p)
            if len(out) == n:
                return np.array(out)
    return None


def _start(rng, W, H, margin):
    return np.array([rng.uniform(margin, min(1.2, 0.25 * W)), rng.uniform(margin, H - margin)])


def _wall(rng, W, H, k, start_room, room):
    start = _start(rng, W, H, start_room + 0.05)
    x0 = rng.uniform(0.35, 0.55) * W
    thick = rng.uniform(0.3, 0.8)
    width = rng.uniform(0.6, 1.0)
    y0 = rng.uniform(0.8, H - 0.8 - width)
    obstacles = [_box([x0, 0.0], [x0 + thick, y0]), _box([x0, y0 + width], [x0 + thick, H])]
    margin = room + 0.05
    goals = _points(rng, k, [x0 + thick + margin, margin], [W - margin, H - margin], [start],
                    apart=1.5)
    return start, goals, obstacles


def _zigzag(rng, W, H, k, start_room, room):
    start = _start(rng, W, H, start_room + 0.05)
    thick = rng.uniform(0.25, 0.5)
    x1 = rng.uniform(0.28, 0.36) * W
    x2 = rng.uniform(0.58, 0.66) * W
    upper_first = rng.random() < 0.5
    obstacles = []
    for x, upper in ((x1, upper_first), (x2, not upper_first)):
        gap = rng.uniform(1.1, 1.5)
        stub = rng.uniform(0.25, 0.5)                # a piece of wall between gap and area wall
        y0 = H - stub - gap if upper else stub
        obstacles += [_box([x, 0.0], [x + thick, y0]), _box([x, y0 + gap], [x + thick, H])]
    margin = room + 0.05
    goals = _points(rng, k, [x2 + thick + margin, margin], [W - margin, H - margin], [start],
                    apart=1.5)
    return start, goals, obstacles


def _scatter(rng, W, H, k, start_room, room, count, sizes, x_range, kinds):
    """Convex obstacles (boxes, triangles or hexagons) kept off the start and the targets."""
    start = _start(rng, W, H, start_room + 0.05)
    margin = room + 0.05
    goals = _points(rng, k, [margin, margin], [W - margin, H - margin], [start], apart=1.5,
                    far=0.5 * W)
    if goals is None:
        return start, None, []
    keep = np.vstack([start, goals])
    keep_r = np.array([start_room] + [room] * len(goals))
    obstacles, n = [], int(rng.integers(count[0], count[1] + 1))
    for _ in range(60 * n):
        if len(obstacles) == n:
            break
        c = rng.uniform([x_range[0] * W, 0.3], [x_range[1] * W, H - 0.3])
        s = rng.uniform(*sizes)
        kind = kinds[int(rng.integers(len(kinds)))]
        if kind == 0:
            half = 0.5 * s * rng.uniform(0.5, 1.0, 2)
            verts = box_vertices(c - half, c + half)
            ob = _box(c - half, c + half)
        else:
            m = 3 if kind == 1 else 6
            ang = rng.uniform(0, 2 * np.pi) + np.arange(m) * 2 * np.pi / m
            ang += rng.uniform(-0.3, 0.3, m) * (np.pi / m)
            verts = c + 0.5 * s * np.stack([np.cos(ang), np.sin(ang)], 1)
            ob = _polygon(verts)
            verts = np.array(ob['polygon'])
        if np.any(verts < 0.0) or np.any(verts > [W, H]):
            continue
        world = World([0.0, 0.0], [W, H], [verts])
        if np.any(world.clearance(keep) < keep_r):
            continue
        obstacles.append(ob)
    return start, goals, obstacles


def _clutter(rng, W, H, k, start_room, room):
    return _scatter(rng, W, H, k, start_room, room, (4, 7), (0.6, 1.5), (0.15, 0.95), (0, 1))


def _forest(rng, W, H, k, start_room, room):
    return _scatter(rng, W, H, k, start_room, room, (12, 20), (0.2, 0.45), (0.2, 0.9),
                    (0, 1, 2))


_DRAW = dict(wall=_wall, clutter=_clutter, zigzag=_zigzag, forest=_forest)
