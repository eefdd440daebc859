"""Convex polytopes and Algorithm 2, the distributed intersection of convex regions (Section 4.3).

A region is a halfspace set ``{x : A x <= b}`` in the world frame (m, ENU). Every agent starts
from its own IRIS region ``C_i(0)``; in round k it sends only the rows that are new since round
k - 1, merges what its in-neighbours sent and drops redundant rows, giving

    C_i(k+1) = C_i(k) ∩ ⋂_{j ∈ V_i} C_j(k)          (Algorithm 2, line 5; (27) in the limit)

Claim (checked by ``test/test_intersection.py``): every row of ``C_j(k)`` has been sent by j in
some round <= k, so after k rounds agent i holds exactly the intersection of the regions of all
agents with a directed path of at most k edges to i. On a strongly connected digraph of diameter
d, after d rounds *every* agent holds the exact intersection of *all* regions; on a graph that is
not strongly connected an agent only ever learns the regions of the agents that reach it.

Redundancy removal is exact for bounded polytopes with an interior: one LP gives the Chebyshev
centre c, and a row is irredundant exactly when its polar point ``a_i / (b_i - a_i . c)`` is a
vertex of the convex hull of all polar points (polar duality). Flat or empty polytopes keep all
their rows (nothing is dropped, so the set stays exact).
"""
from collections import OrderedDict
from dataclasses import dataclass

import clarabel
import numpy as np
from scipy.optimize import linprog
from scipy.spatial import ConvexHull, QhullError

from .conic import DUAL_INFEASIBLE, PRIMAL_INFEASIBLE, SOLVED, Pattern, solve_conic

__all__ = ['Polytope', 'normalise', 'remove_redundant', 'chebyshev', 'Intersector',
           'distributed_intersection', 'polygon_vertices']

_KEY_DECIMALS = 9            # rows equal to 1e-9 after normalisation are the same hyperplane
_LP_LAYOUTS = {}             # (rows, D) -> the Chebyshev LP's pattern, objective and cones


def normalise(A, b):
    """Scale rows to unit-norm normals. Zero rows are dropped (``0 <= b`` with b >= 0 is void).

    Returns
    -------
    A : ndarray (m, D), b : ndarray (m,)
    """
    A = np.array(A, dtype=float, ndmin=2)
    b = np.asarray(b, dtype=float).reshape(-1)
    if A.shape[0] != b.shape[0]:
        raise ValueError(f'A has {A.shape[0]} rows but b has {b.shape[0]} entries')
    n = np.linalg.norm(A, axis=1)
    keep = n > 1e-12
    return A[keep] / n[keep, None], b[keep] / n[keep]


def chebyshev(A, b):
    """Centre and radius of the largest ball in ``{A x <= b}`` (unit rows), by one LP.

    Returns
    -------
    centre : ndarray (D,) or None
        None when the polytope is empty (radius then is ``-inf``).
    radius : float
        ``inf`` when unbounded with no rows.
    """
    D = A.shape[1]
    m = len(A)
    if m == 0:
        return np.zeros(D), np.inf
    # min -r  s.t.  A x + r <= b,  -r <= 0: Clarabel directly (rows m of A, then r >= 0)
    if (m, D) not in _LP_LAYOUTS:
        rows = np.concatenate([np.repeat(np.arange(m), D + 1), [m]])
        cols = np.concatenate([np.tile(np.arange(D + 1), m), [D]])
        q = np.zeros(D + 1)
        q[-1] = -1.0
        _LP_LAYOUTS[m, D] = (Pattern(rows, cols, (m + 1, D + 1)), q,
                             [clarabel.NonnegativeConeT(m + 1)])
    pattern, q, cones = _LP_LAYOUTS[m, D]
    vals = np.concatenate([np.hstack([A, np.ones((m, 1))]).reshape(-1), [-1.0]])
    status, x = solve_conic(q, pattern.matrix(vals), np.append(b, 0.0), cones)
    if status in PRIMAL_INFEASIBLE:
        return None, -np.inf
    if status in DUAL_INFEASIBLE:           # unbounded: some direction is free
        return np.zeros(D), np.inf
    if status not in SOLVED:                # numerically hard (near-flat): the simplex decides
        return _chebyshev_simplex(A, b)
    return x[:D], float(x[-1])


def _chebyshev_simplex(A, b):
    D = A.shape[1]
    c = np.zeros(D + 1)
    c[-1] = -1.0
    res = linprog(c, A_ub=np.hstack([A, np.ones((len(A), 1))]), b_ub=b,
                  bounds=[(None, None)] * D + [(0.0, None)], method='highs')
    if res.status == 2:
        return None, -np.inf
    if res.status == 3:
        return np.zeros(D), np.inf
    return res.x[:D], float(res.x[-1])


def remove_redundant(A, b, tol=1e-9, interior=None):
    """Drop the rows of ``{A x <= b}`` that do not change the set (exact duplicates first).

    Results are memoised on the exact input bytes, ``interior`` included (an LRU of
    :data:`MEMO_SIZE` entries), so an answer is a function of the arguments only.

    Parameters
    ----------
    A : array_like (m, D)
        Normals (normalised here).
    b : array_like (m,)
    tol : float
        Chebyshev radius below which the polytope counts as flat (rows then all kept).
    interior : array_like (D,), optional
        A point believed inside. When every row leaves it at least :data:`INTERIOR_SLACK` and
        the polytope is bounded, it is the centre of the polar duality instead of the Chebyshev
        centre (any strictly interior point gives the same irredundant rows), which saves the
        LP; otherwise the LP runs as without it.

    Returns
    -------
    A, b : ndarrays (read-only)
        An irredundant description of the same set (unit-norm rows), in the input row order.
    """
    return _reduced(A, b, tol, interior)[:2]


MEMO_SIZE = 256
INTERIOR_SLACK = 1e-3        # m: a hint this far inside every row replaces the Chebyshev LP
_MEMO = OrderedDict()


def _reduced(A, b, tol, interior=None):
    """``(A, b, centre)``: :func:`remove_redundant`'s rows and the interior point it used
    (None when none: flat, empty, unbounded or too few rows)."""
    A = np.array(A, dtype=float, ndmin=2)
    b = np.asarray(b, dtype=float).reshape(-1)
    # the hint is part of the key: the interior point returned (the next round's hint) and,
    # in degenerate cases, qhull's answer depend on it
    key = (A.shape, A.tobytes(), b.tobytes(), float(tol),
           None if interior is None else np.asarray(interior, float).tobytes())
    hit = _MEMO.get(key)
    if hit is not None:
        _MEMO.move_to_end(key)
        return hit
    out = _irredundant(A, b, tol, interior)
    for x in out:
        if x is not None:
            x.setflags(write=False)
    _MEMO[key] = out
    if len(_MEMO) > MEMO_SIZE:
        _MEMO.popitem(last=False)
    return out


def _irredundant(A, b, tol, interior):
    A, b = normalise(A, b)
    keys = np.round(np.hstack([A, b[:, None]]), _KEY_DECIMALS)
    order = np.lexsort(keys.T[::-1])                      # stable: first occurrences lead
    same = np.all(keys[order[1:]] == keys[order[:-1]], axis=1)
    first = np.sort(order[np.concatenate([[True], ~same])])
    A, b = A[first], b[first]
    D = A.shape[1]
    if len(A) <= D:
        return A, b, None
    if interior is not None:
        centre = np.asarray(interior, dtype=float).reshape(D)
        slack = b - A @ centre
        if np.min(slack) >= max(INTERIOR_SLACK, tol):
            keep = _polar_vertices(A / slack[:, None], bounded=True)
            if keep is not None:
                return A[keep], b[keep], centre
    centre, radius = chebyshev(A, b)
    if centre is None or not np.isfinite(radius) or radius <= tol:
        return A, b, None
    keep = _polar_vertices(A / (b - A @ centre)[:, None])   # slacks >= radius > 0
    if keep is None:
        return A, b, None
    return A[keep], b[keep], centre


def _polar_vertices(polar, bounded=False):
    """Sorted indices of the polar points that are vertices of their hull (the irredundant
    rows); None when qhull fails or, with ``bounded``, when the origin is not strictly inside
    the hull (the polytope is unbounded)."""
    try:
        hull = ConvexHull(polar)
    except (QhullError, ValueError):
        return None
    if bounded and not np.all(hull.equations[:, -1] < 0.0):
        return None
    return np.sort(hull.vertices)


@dataclass(frozen=True)
class Polytope:
    """The set ``{x : A x <= b}`` (m, ENU).

    Attributes
    ----------
    A : ndarray (m, D)
    b : ndarray (m,)
    """
    A: np.ndarray
    b: np.ndarray

    @property
    def dimension(self):
        return self.A.shape[1]

    def contains(self, points, margin=0.0):
        """True where the ball of radius ``margin`` around each of ``points`` (n, D) is inside.

        Rows are assumed of unit norm (as every constructor here makes them).
        """
        p = np.atleast_2d(np.asarray(points, dtype=float))
        return np.all(p @ self.A.T <= self.b - margin + 1e-12, axis=1)

    def chebyshev(self):
        """Largest inscribed ball: ``(centre (D,) or None when empty, radius)``."""
        return chebyshev(self.A, self.b)

    def is_empty(self):
        return self.chebyshev()[0] is None

    def intersect(self, other):
        """The intersection with ``other`` (redundant rows removed)."""
        return Polytope(*remove_redundant(np.vstack([self.A, other.A]),
                                          np.concatenate([self.b, other.b])))


def _keys(A, b):
    return [tuple(r) for r in np.round(np.hstack([A, b[:, None]]), _KEY_DECIMALS)]


class Intersector:
    """One agent's side of Algorithm 2.

    Parameters
    ----------
    A0, b0 : array_like (m, D), (m,)
        The agent's own region ``C_i(0)`` (line 1 of Algorithm 2).

    Use per round k: ``normals, offsets = outgoing()`` (send to the out-neighbours), then
    ``merge(...)`` each in-neighbour's round-k rows; :attr:`polytope` is ``C_i(k+1)``.
    """

    def __init__(self, A0, b0):
        self._A, self._b, self._centre = _reduced(A0, b0, 1e-9)
        self._pending = []
        self._sent = set()

    def _settle(self):
        # the last interior point, when still well inside the merged rows, spares the LP
        if self._pending:
            self._A, self._b, centre = _reduced(
                np.vstack([self._A] + [n for n, _ in self._pending]),
                np.concatenate([self._b] + [o for _, o in self._pending]), 1e-9, self._centre)
            self._centre = centre if centre is not None else self._centre
            self._pending = []

    @property
    def polytope(self):
        """The current region ``C_i(k)`` (irredundant)."""
        self._settle()
        return Polytope(self._A, self._b)

    def outgoing(self):
        """Rows of the current region not sent before: ``Ā_i(k) = A_i(k) \\ A_i(k-1)``."""
        self._settle()
        keys = _keys(self._A, self._b)
        new = np.array([k not in self._sent for k in keys], dtype=bool)
        self._sent.update(keys)
        return self._A[new].copy(), self._b[new].copy()

    def merge(self, normals, offsets):
        """Add a neighbour's rows (line 5); redundant rows are dropped before the next use."""
        normals = np.asarray(normals, dtype=float).reshape(-1, self._A.shape[1])
        offsets = np.asarray(offsets, dtype=float).reshape(-1)
        if len(normals):
            self._pending.append((normals, offsets))


def distributed_intersection(regions, in_neighbors, rounds):
    """Run Algorithm 2 in one process.

    Parameters
    ----------
    regions : dict[int, (A, b)]
        Each agent's own region.
    in_neighbors : dict[int, iterable of int]
        ``in_neighbors[i]``: the agents whose messages i receives.
    rounds : int
        Number of rounds (the graph diameter d for the exact intersection everywhere).

    Returns
    -------
    dict[int, Polytope]
        ``C_i(rounds)`` per agent.
    """
    agents = {i: Intersector(*ab) for i, ab in regions.items()}
    for _ in range(rounds):
        sent = {i: a.outgoing() for i, a in agents.items()}
        for i, a in agents.items():
            for j in in_neighbors.get(i, ()):
                if j in sent:
                    a.merge(*sent[j])
    return {i: a.polytope for i, a in agents.items()}


def polygon_vertices(A, b):
    """Vertices (k, 2), counter-clockwise, of a bounded 2-D polytope ``A x <= b`` (first two
    coordinates; empty: (0, 2)), from the pairwise intersections of its faces (for drawing)."""
    A, b = np.asarray(A, float), np.asarray(b, float)
    pts = []
    for i in range(len(A)):
        for j in range(i + 1, len(A)):
            M = A[[i, j], :2]
            if abs(np.linalg.det(M)) > 1e-12:
                x = np.linalg.solve(M, b[[i, j]])
                if np.all(A[:, :2] @ x <= b + 1e-9):
                    pts.append(x)
    if len(pts) < 3:
        return np.zeros((0, 2))
    pts = np.array(pts)
    c = pts.mean(axis=0)
    return pts[np.argsort(np.arctan2(pts[:, 1] - c[1], pts[:, 0] - c[0]))]
