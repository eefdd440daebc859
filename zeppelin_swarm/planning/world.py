"""The mission map: a box-shaped area and convex polytope obstacles (2-D or 3-D). Pure numpy/scipy.

Every obstacle is held twice, as its vertices ``(k, D)`` (what IRIS needs to find the closest
point) and as its halfspaces ``{x : A x <= b}`` with unit-norm rows (what point tests and
clearances need). Positions are metres in the world frame (ENU).
"""
import itertools

import numpy as np
from scipy.spatial import ConvexHull, QhullError

__all__ = ['Obstacle', 'World', 'box_vertices']


def box_vertices(lo, hi):
    """The ``2**D`` corner points ``(2**D, D)`` of the axis-aligned box ``[lo, hi]``."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    return np.array([np.where(c, hi, lo) for c in itertools.product((0, 1), repeat=lo.size)])


class Obstacle:
    """A convex polytope obstacle.

    Parameters
    ----------
    vertices : array_like, (k, D)
        Points whose convex hull is the obstacle (m). Redundant interior points are dropped.

    Attributes
    ----------
    vertices : ndarray, (k, D)
        Hull vertices (2-D: counter-clockwise).
    A, b : ndarray, (l, D), (l,)
        Halfspaces ``A x <= b`` of the hull, rows of ``A`` of unit norm.

    Raises
    ------
    ValueError
        The points do not span a D-dimensional polytope.
    """

    def __init__(self, vertices):
        pts = np.array(vertices, dtype=float, ndmin=2)
        try:
            hull = ConvexHull(pts)
        except (QhullError, ValueError) as exc:
            raise ValueError('obstacle points do not span a polytope of full dimension') from exc
        self.vertices = pts[hull.vertices]          # 2-D: counter-clockwise order
        eq = _unique_rows(hull.equations)           # n . x + c <= 0 inside, |n| = 1
        self.A, self.b = eq[:, :-1], -eq[:, -1]
        self.lo, self.hi = self.vertices.min(axis=0), self.vertices.max(axis=0)
        self.is_box = len(self.vertices) == 2 ** pts.shape[1] and np.allclose(
            np.sort(np.abs(self.A), axis=1)[:, :-1], 0.0)

    @property
    def dimension(self):
        return self.vertices.shape[1]

    def signed_distance(self, points):
        """Euclidean distance from ``points`` (n, D) to the obstacle, negative inside (depth).

        Exact in 2-D and for boxes; for other 3-D polytopes outside distances are the largest
        face distance, a lower bound (conservative for clearance checks).
        """
        p = np.atleast_2d(points)
        face = p @ self.A.T - self.b                 # (n, l): > 0 outside that face
        depth = face.max(axis=1)
        out = depth > 0
        if not np.any(out):
            return depth
        if self.is_box:
            gap = np.maximum(self.lo - p[out], 0.0) + np.maximum(p[out] - self.hi, 0.0)
            depth[out] = np.linalg.norm(gap, axis=1)
        elif self.dimension == 2:
            depth[out] = _segments_distance(p[out], self.vertices,
                                            np.roll(self.vertices, -1, axis=0))
        return depth


class World:
    """A mission map: the area ``[lo, hi]`` and convex obstacles.

    Parameters
    ----------
    lo, hi : array_like, (D,)
        Corners of the flight area (m), D = 2 or 3.
    obstacles : sequence of Obstacle or array_like (k, D)
        The obstacles (vertex arrays are wrapped in :class:`Obstacle`).
    """

    def __init__(self, lo, hi, obstacles=()):
        self.lo, self.hi = np.asarray(lo, float), np.asarray(hi, float)
        self.obstacles = [o if isinstance(o, Obstacle) else Obstacle(o) for o in obstacles]

    @property
    def dimension(self):
        return self.lo.size

    @property
    def obstacle_vertices(self):
        """Obstacles as a list of vertex arrays ``(k, D)`` (the form IRIS takes)."""
        return [o.vertices for o in self.obstacles]

    @property
    def bounds(self):
        """The area as halfspaces ``(A, b)``: ``A = [I; -I]``, ``b = [hi; -lo]``."""
        eye = np.eye(self.dimension)
        return np.vstack([eye, -eye]), np.concatenate([self.hi, -self.lo])

    def in_area(self, points, margin=0.0):
        """True where ``points`` (n, D) lie in the area shrunk by ``margin``."""
        p = np.atleast_2d(points)
        return np.all((p >= self.lo + margin) & (p <= self.hi - margin), axis=1)

    def clearance(self, points):
        """Distance (m) from each of ``points`` (n, D) to the nearest obstacle, negative inside.

        ``inf`` when the map has no obstacle. The area walls are not obstacles here (see
        :meth:`in_area`).
        """
        p = np.atleast_2d(np.asarray(points, float))
        out = np.full(len(p), np.inf)
        for obs in self.obstacles:
            np.minimum(out, obs.signed_distance(p), out=out)
        return out

    def in_obstacle(self, points, margin=0.0):
        """True where ``points`` (n, D) are within ``margin`` of (or inside) an obstacle."""
        return self.clearance(points) <= margin

    def free(self, points, margin=0.0):
        """True where ``points`` are in the area (shrunk by ``margin``) and ``margin`` clear."""
        return self.in_area(points, margin) & ~self.in_obstacle(points, margin)

    def grid_shape(self, resolution):
        """Cells per axis of the raster of the area at ``resolution`` (m)."""
        return tuple(int(n) for n in np.maximum(np.round((self.hi - self.lo) / resolution), 1))

    def cell_centres(self, resolution):
        """Centres ``(*shape, D)`` of the raster cells (cell i spans lo + [i, i+1] * res)."""
        axes = [self.lo[k] + (np.arange(n) + 0.5) * resolution
                for k, n in enumerate(self.grid_shape(resolution))]
        return np.stack(np.meshgrid(*axes, indexing='ij'), axis=-1)

    def rasterise(self, resolution):
        """Occupancy grid: True where a cell centre lies inside an obstacle.

        Returns
        -------
        ndarray of bool, shape ``grid_shape(resolution)``; index ``[i, j(, k)]`` is the cell of
        centre ``lo + ([i, j(, k)] + 0.5) * resolution``.
        """
        centres = self.cell_centres(resolution)
        flat = centres.reshape(-1, self.dimension)
        occ = np.zeros(len(flat), bool)
        for obs in self.obstacles:
            inside = np.all((obs.lo <= flat) & (flat <= obs.hi), axis=1)   # cheap pre-test
            idx = np.flatnonzero(inside)
            occ[idx] |= np.all(flat[idx] @ obs.A.T <= obs.b, axis=1)
        return occ.reshape(centres.shape[:-1])


def _unique_rows(eq, tol=1e-9):
    """Qhull splits a face into simplices; keep one equation per face."""
    keep = []
    for row in eq:
        if not any(np.allclose(row, k, atol=tol) for k in keep):
            keep.append(row)
    return np.array(keep)


def _segments_distance(p, a, b):
    """Distance from points ``p`` (n, 2) to the nearest of segments ``a[m] -> b[m]``."""
    ab = b - a                                                   # (m, 2)
    ap = p[:, None, :] - a[None, :, :]                           # (n, m, 2)
    t = np.clip(np.einsum('nmk,mk->nm', ap, ab) / np.einsum('mk,mk->m', ab, ab), 0.0, 1.0)
    d = ap - t[..., None] * ab
    return np.sqrt(np.einsum('nmk,nmk->nm', d, d).min(axis=1))
