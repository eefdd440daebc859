"""Navigation function, Algorithm 1: Dijkstra from the target with an obstacle cost from the EDT.

The grid graph links every free cell to its 8 (2-D) or 26 (3-D) neighbours; the edge u -> v
costs ``length(u, v) + obsCost(v)`` as in Algorithm 1, line 11, and the target starts at
``obsCost(target)`` (line 5). ``obsCost`` comes from the Euclidean distance transform of the
occupancy grid (:func:`scipy.ndimage.distance_transform_edt`), the search is
:func:`scipy.sparse.csgraph.dijkstra`. Cells closer to an obstacle than the agent radius are
blocked; cells that cannot reach the target are ``inf``. A navigation function has no local
minimum: from every finite cell a neighbour with a smaller value leads to the target.
"""
import functools
import itertools

import numpy as np
from scipy.ndimage import distance_transform_edt
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra
from scipy.spatial import Delaunay, QhullError

from .compiled import kernel

__all__ = ['NavigationFunction', 'FormationNavigation', 'footprint_grid', 'neighbour_offsets']


def neighbour_offsets(dimension, connectivity=None):
    """Integer neighbour offsets ``(m, D)`` in lexicographic order: all ``3**D - 1`` (default),
    the ``2 D`` axis ones, or in 3-D the 18 that change at most two coordinates."""
    offs = np.array([o for o in itertools.product((-1, 0, 1), repeat=dimension) if any(o)])
    if connectivity is None or connectivity == len(offs):
        return offs
    steps = np.abs(offs).sum(axis=1)
    for most in range(1, dimension):
        if connectivity == int((steps <= most).sum()):
            return offs[steps <= most]
    allowed = sorted({int((steps <= m).sum()) for m in range(1, dimension + 1)})
    raise ValueError(f'connectivity must be one of {allowed}, got {connectivity}')


@functools.lru_cache(maxsize=8)
def _grid_graph(padded_shape, connectivity, resolution):
    """CSR structure of the grid graph on a padded grid: ``indptr``, the neighbour columns of
    every inner cell (rows in increasing order, the padding rows empty) and the edge lengths
    (m) in the same order. Shared read-only by every navigation function of that shape."""
    dim = len(padded_shape)
    offs = neighbour_offsets(dim, connectivity)                     # lexicographic order
    strides = np.cumprod((1,) + padded_shape[:0:-1])[::-1]
    inner = np.zeros(padded_shape, bool)
    inner[(slice(1, -1),) * dim] = True
    rows = np.flatnonzero(inner).astype(np.int32)
    cols = (rows[:, None] + (offs @ strides).astype(np.int32)).ravel()
    counts = np.zeros(inner.size, np.int64)
    counts[rows] = len(offs)
    indptr = np.concatenate([[0], np.cumsum(counts)])
    length = np.tile(np.linalg.norm(offs, axis=1) * resolution, len(rows))
    for a in (indptr, cols, length):
        a.flags.writeable = False
    return indptr, cols, length


class NavigationFunction:
    """Navigation function of Algorithm 1 on an occupancy grid.

    Parameters
    ----------
    grid_map : array_like of bool, (nx, ny) or (nx, ny, nz)
        True where a cell is occupied; cell ``i`` has centre ``origin + (i + 0.5) * resolution``
        (the raster of :meth:`zeppelin_swarm.planning.world.World.rasterise`).
    resolution : float
        Cell edge (m).
    origin : array_like, (D,)
        World position of the grid corner (m, ENU).
    target : array_like, (D,), optional
        Goal position (m); :meth:`set_target` may give it later.
    inflate : float
        Agent radius (m): cells whose centre is closer than ``inflate + resolution / 2`` to an
        occupied cell centre are blocked.
    obs_weight : float
        ``obsCost(v) = obs_weight * resolution * max(0, 1 - c(v) / obs_range)`` with ``c(v)``
        the clearance of cell ``v`` beyond the inflation (m): a path hugging an obstacle costs
        ``1 + obs_weight`` per metre. 0 gives the plain shortest path.
    obs_range : float
        Clearance (m) beyond which ``obsCost`` is zero.
    connectivity : int, optional
        8 or 4 in 2-D, 26, 18 or 6 in 3-D (default 8 / 26).

    Attributes
    ----------
    values : ndarray, grid shape
        NF per cell (m-equivalent), ``inf`` where blocked or unreachable.
    blocked : ndarray of bool, grid shape
        The inflated occupancy.
    """

    def __init__(self, grid_map, resolution, origin, target=None, inflate=0.0, obs_weight=2.0,
                 obs_range=0.5, connectivity=None):
        self.resolution = float(resolution)
        self.origin = np.asarray(origin, float)
        self.inflate, self.obs_weight, self.obs_range = float(inflate), float(obs_weight), float(obs_range)
        self.connectivity = connectivity
        self._corners = np.array(list(itertools.product((0, 1), repeat=self.origin.size)))
        self.target = None
        self.values = None
        self._target_cell = None
        self.set_map(grid_map)
        if target is not None:
            self.set_target(target)

    # -- construction ------------------------------------------------------------------------
    @property
    def shape(self):
        return self.blocked.shape

    def set_map(self, grid_map):
        """Replace the occupancy grid; rebuilds the graph and, when a target is set, the NF.

        Returns False (and does nothing) when the grid is unchanged.
        """
        grid = np.asarray(grid_map, bool)
        if getattr(self, 'grid_map', None) is not None and np.array_equal(grid, self.grid_map):
            return False
        if grid.ndim != self.origin.size:
            raise ValueError(f'grid_map has {grid.ndim} axes but origin has {self.origin.size}')
        self.grid_map = grid.copy()
        clear = (distance_transform_edt(~grid) * self.resolution if grid.any()
                 else np.full(grid.shape, np.inf))
        # Centre-to-centre distances exceed the distance to the obstacle surface by up to half a
        # cell, so the inflation adds that half cell.
        margin = self.inflate + 0.5 * self.resolution if self.inflate > 0 else 0.0
        self.blocked = (clear < margin) | grid
        extra = np.maximum(clear - margin, 0.0)
        self.obs_cost = (self.obs_weight * self.resolution
                         * np.maximum(1.0 - extra / self.obs_range, 0.0))
        self._graph = self._build_graph()
        if self.target is not None:
            target, self.target = self.target, None
            self._target_cell = None
            self.set_target(target)
        return True

    def _build_graph(self):
        """Sparse digraph with w(u -> v) = |u - v| + obsCost(v), ``inf`` into blocked cells.

        Nodes are the cells of the grid padded by one blocked cell on every side (so no bounds
        test is needed). The structure (every grid cell to all its neighbours, CSR) depends only
        on the grid shape and connectivity and is shared (:func:`_grid_graph`); a map only
        sets the weights.
        """
        enter = np.pad(np.where(self.blocked, np.inf, self.obs_cost), 1,
                       constant_values=np.inf).ravel()              # obsCost(v), inf if blocked
        self._padded_shape = tuple(n + 2 for n in self.shape)
        indptr, cols, length = _grid_graph(self._padded_shape, self.connectivity, self.resolution)
        data = np.take(enter, cols)
        data += length
        return csr_matrix((data, cols, indptr), shape=(enter.size, enter.size))

    def cell_of(self, points):
        """Integer cell indices ``(n, D)`` of ``points`` (n, D); may fall outside the grid."""
        p = np.atleast_2d(np.asarray(points, float))
        return np.floor((p - self.origin) / self.resolution).astype(int)

    def set_target(self, target):
        """Set the goal (m) and run Algorithm 1; returns False when its cell is unchanged."""
        target = np.asarray(target, float)
        cell = tuple(self.cell_of(target)[0])
        if self._target_cell == cell and self.values is not None:
            self.target = target
            return False
        self.target, self._target_cell = target, cell
        values = np.full(self.shape, np.inf)
        inside = all(0 <= c < n for c, n in zip(cell, self.shape))
        if inside and not self.blocked[cell]:
            src = np.ravel_multi_index(tuple(c + 1 for c in cell), self._padded_shape)
            # Dijkstra runs from the target along u -> v, so the distance to v is NF(v) of
            # Algorithm 1 (line 11 adds obsCost of the cell entered; line 5 starts the target).
            dist = dijkstra(self._graph, directed=True, indices=src, min_only=True)
            inner = (slice(1, -1),) * len(self.shape)
            values = dist.reshape(self._padded_shape)[inner] + self.obs_cost[cell]
        self.values = values
        return True

    # -- lookups -----------------------------------------------------------------------------
    def cell_values(self, cells):
        """NF at integer ``cells`` (n, D); ``inf`` outside the grid."""
        cells = np.atleast_2d(cells)
        inside = np.all((cells >= 0) & (cells < np.array(self.shape)), axis=1)
        out = np.full(len(cells), np.inf)
        out[inside] = self.values[tuple(cells[inside].T)]
        return out

    def _tables(self):
        """Lookup tables of :meth:`value`, rebuilt when :attr:`values` is replaced: the NF padded
        by one cell repeating the edge (interpolation clamped to the grid) and padded by ``inf``
        (outside the grid), flat, with their strides; the edge table holds 0 for ``inf`` and a
        separate mask marks those cells."""
        if getattr(self, '_tables_of', None) is not self.values:
            edge = np.pad(self.values, 1, mode='edge')
            outside = np.pad(self.values, 1, constant_values=np.inf)
            finite = np.isfinite(edge)
            self._lookup = (np.where(finite, edge, 0.0).ravel(), ~finite.ravel(), outside.ravel(),
                            np.array(edge.strides, np.int64) // edge.itemsize,
                            np.array(self.shape, np.int64))
            self._tables_of = self.values
        return self._lookup

    def value(self, points):
        """NF at continuous ``points`` (n, D), multilinear between cell centres (compiled).

        Where a surrounding cell of non-zero weight is ``inf`` the value of the cell holding
        the point is used; ``inf`` outside the grid, in blocked cells, where the target cannot
        be reached (the own cell ``inf``) and at points that are not finite.
        """
        p = np.ascontiguousarray(np.atleast_2d(np.asarray(points, float)))
        edge, infinite, outside, strides, shape = self._tables()
        return _multilinear(p, self.origin, self.resolution, edge, infinite, outside, strides,
                            shape, self._corners)

    def gradient(self, points):
        """Central-difference gradient of :meth:`value` (n, D), zero where the NF is not finite."""
        p = np.atleast_2d(np.asarray(points, float))
        h = 0.5 * self.resolution
        grad = np.zeros_like(p)
        for k in range(p.shape[1]):
            step = np.zeros(p.shape[1])
            step[k] = h
            with np.errstate(invalid='ignore'):
                grad[:, k] = (self.value(p + step) - self.value(p - step)) / (2 * h)
        grad[~np.isfinite(grad)] = 0.0
        return grad

    def descend(self, start, max_steps=None):
        """Cells visited by steepest descent over neighbours from ``start`` (m) to the target.

        Returns the path as cell indices ``(m, D)``; it stops at the target or where no
        neighbour is lower (which a navigation function never has). Off the grid the NF is
        ``inf``; ties go to the first neighbour in :func:`neighbour_offsets` order. Each step
        is one gather from the NF padded by two ``inf`` cells (every neighbour of a cell at
        most one off the grid is in it), flat.
        """
        cell = self.cell_of(start)[0]
        shape = np.array(self.shape)
        if np.any(cell < -1) or np.any(cell > shape):     # no finite neighbour: stays there
            return cell[None]
        table, strides = self._descent_table()
        offs = neighbour_offsets(len(shape), self.connectivity)
        steps = offs @ strides
        here = int((cell + 2) @ strides)
        goal = np.array(self._target_cell)
        target = int((goal + 2) @ strides) if np.all((goal >= -2) & (goal < shape + 2)) else -1
        flat = [here]
        for _ in range(max_steps or self.blocked.size):
            if here == target:
                break
            vals = table[here + steps]
            k = int(np.argmin(vals))
            if not vals[k] < table[here]:
                break
            here += int(steps[k])
            flat.append(here)
        return np.stack(np.unravel_index(flat, shape + 4), axis=1) - 2

    def _descent_table(self):
        """:meth:`descend`'s flat NF padded by two ``inf`` cells, and its strides (rebuilt when
        :attr:`values` is replaced)."""
        if getattr(self, '_descent_of', None) is not self.values:
            padded = np.pad(self.values, 2, constant_values=np.inf)
            self._descent = (padded.ravel(), np.array(padded.strides) // padded.itemsize)
            self._descent_of = self.values
        return self._descent


def _footprint_cells(offsets, resolution):
    """Integer cell offsets ``(m, D)`` covering the convex hull of ``offsets`` (N, D) (m)."""
    offsets = np.atleast_2d(np.asarray(offsets, float)) / resolution
    lo, hi = np.floor(offsets.min(axis=0)) - 1, np.ceil(offsets.max(axis=0)) + 1
    axes = [np.arange(a, b + 1) for a, b in zip(lo, hi)]
    cells = np.stack(np.meshgrid(*axes, indexing='ij'), axis=-1).reshape(-1, offsets.shape[1])
    # the hull's boundary: segments between every pair of slots, sampled finer than a cell
    t = np.linspace(0.0, 1.0, int(np.ceil(2 * np.ptp(offsets, axis=0).max())) + 2)
    pairs = offsets[:, None, None, :] * (1 - t)[None, None, :, None] \
        + offsets[None, :, None, :] * t[None, None, :, None]
    keep = [np.rint(pairs.reshape(-1, offsets.shape[1]))]
    try:                                             # the interior (full-dimensional hulls)
        keep.append(cells[Delaunay(offsets).find_simplex(cells) >= 0])
    except (QhullError, ValueError):                 # flat template (a line): boundary only
        pass
    return np.unique(np.vstack(keep).astype(int), axis=0)


def footprint_grid(grid_map, offsets, resolution):
    """Occupancy of the formation's configuration space: cell c is blocked when the convex hull
    of the slots ``c + offsets`` (the template placed with its reference point at c) covers an
    occupied cell or leaves the grid (a Minkowski sum of the obstacles with the mirrored
    footprint, rasterised).

    Parameters
    ----------
    grid_map : ndarray of bool, grid shape
    offsets : array_like (N, D)
        The template's slot offsets (m).
    resolution : float
        Cell edge (m).
    """
    grid = np.asarray(grid_map, bool)
    out = np.zeros_like(grid)
    padded_shape = np.array(grid.shape)
    for s in _footprint_cells(offsets, resolution):
        # out[x] |= grid[x + s], cells beyond the grid count as occupied
        src = tuple(slice(max(k, 0), n + min(k, 0)) for k, n in zip(s, padded_shape))
        dst = tuple(slice(max(-k, 0), n - max(k, 0)) for k, n in zip(s, padded_shape))
        shifted = np.ones_like(grid)
        shifted[dst] = grid[src]
        out |= shifted
    return out


class FormationNavigation:
    """Algorithm 1 for the virtual leader of every template, plus the plain (point) one.

    The navigation function of template f runs on :func:`footprint_grid` (inflated by the agent
    radius): it is finite exactly where the whole formation f can travel to the target, and its
    descent keeps every slot clear of the obstacles. ``point`` is the NF of one agent (the
    individual mode and the scenario checks).

    Parameters
    ----------
    grid_map, resolution, origin, target, inflate
        As :class:`NavigationFunction`.
    templates : dict[str, array_like (N, D)]
        Slot offsets per template name.
    """

    def __init__(self, grid_map, resolution, origin, templates, target=None, inflate=0.0):
        self.point = NavigationFunction(grid_map, resolution, origin, target, inflate=inflate)
        self.templates = {name: NavigationFunction(footprint_grid(grid_map, off, resolution),
                                                   resolution, origin, target, inflate=inflate)
                          for name, off in templates.items()}

    def __getitem__(self, name):
        """The NF of template ``name`` (None: the point NF)."""
        return self.point if name is None else self.templates[name]

    def set_target(self, target):
        """Aim every navigation function at ``target``; True when any changed."""
        return any([nf.set_target(target) for nf in [self.point, *self.templates.values()]])

    def reachable(self, name, points):
        """True where template ``name`` can travel from ``points`` (n, D) to the target."""
        return np.isfinite(self[name].value(points))

    # the point NF's interface (value, descend, resolution, origin, target, ...)
    def __getattr__(self, attr):
        return getattr(self.__dict__['point'], attr)


@kernel
def _multilinear(points, origin, resolution, edge, infinite, outside, strides, shape, corners):
    """:meth:`NavigationFunction.value` on its tables: per point the ``2**D`` cell centres
    around it (clamped to the grid), weighted by the product over axes of ``1 - frac`` (low
    side) or ``frac`` (high side); the own cell's value where a weighted corner or the own
    cell is ``inf``."""
    n, dim = points.shape
    out = np.empty(n)
    low_frac = np.empty(dim)
    for i in range(n):
        if not np.isfinite(points[i]).all():
            out[i] = np.inf
            continue
        low, own = 0, 0
        for d in range(dim):
            g = (points[i, d] - origin[d]) / resolution
            base = np.floor(g - 0.5)
            low_frac[d] = g - 0.5 - base
            low += int(min(max(base, -1.0), shape[d] - 1.0) + 1.0) * strides[d]
            own += int(min(max(np.floor(g), -1.0), float(shape[d])) + 1.0) * strides[d]
        total, blocked = 0.0, False
        for c in range(corners.shape[0]):
            weight, index = 1.0, low
            for d in range(dim):
                if corners[c, d]:
                    weight *= low_frac[d]
                    index += strides[d]
                else:
                    weight *= 1.0 - low_frac[d]
            total += weight * edge[index]
            blocked = blocked or (infinite[index] and weight > 0.0)
        mine = outside[own]
        out[i] = mine if blocked or not np.isfinite(mine) else total
    return out
