"""IRIS: a large obstacle-free convex region around a seed point (Deits & Tedrake 2014).

Section 4.3 of the paper computes each agent's region ``C_i`` (26) this way. Starting from a
small ball at the seed, two steps alternate:

1. *Separating hyperplanes.* In the frame of the current ellipsoid ``E = {C u + d : |u| <= 1}``
   (whitened coordinates ``u = C^-1 (x - d)``, where E is the unit ball) find each obstacle's
   point closest to the origin — exactly, by Wolfe's minimum-norm-point algorithm on the
   whitened vertices — and take the plane through it normal to it, which is the tangent plane of
   the inflated ellipsoid. Obstacles are handled nearest first and skipped once an earlier
   plane already excludes them (IRIS's ordering heuristic, fewer faces).
2. *Maximum-volume inscribed ellipsoid* of the polytope: ``max log det C`` subject to
   ``|C a_k| + a_k . d <= b_k``, assembled directly for Clarabel (:class:`MaxVolumeEllipsoid`),
   a fresh solver per polytope, so a region is a function of its inputs only.

The loop stops when det C grows by less than ``tolerance`` (2 %). Because every ellipsoid is
disjoint from every obstacle, the next planes never cut it and the volume is non-decreasing.
Only obstacles within ``sensing_radius`` of the sensing centre are considered; the area box
bounds the region. The region always contains the seed, and optionally a set of required
points (a formation's footprint, a path ahead): should a tangent plane cut one off, the plane
through the obstacle's point closest to their hull (Euclidean, normal to the gap) replaces it;
such a plane may cut the ellipsoid, and when the next ellipsoid comes out smaller the previous
polytope and ellipsoid are returned (both valid), so ``volumes`` is non-decreasing.

Length (~560 lines): IRIS is two alternating optimisations (the separating hyperplanes of
the nearest points, the maximum-volume ellipsoid) plus the region cache that skips them;
they share the region type and its tolerances, so they stay in one module.
"""
from dataclasses import dataclass, field, replace

import clarabel
import numpy as np

from ..errors import ZeppelinError
from .conic import SOLVED, Pattern, settings, solve_conic
from .intersection import Polytope, normalise

__all__ = ['Region', 'SeedInObstacle', 'iris_region', 'min_norm_point', 'min_norm_points',
           'stack_points', 'hull_distance', 'hulls_within', 'MaxVolumeEllipsoid', 'RegionCache']


class SeedInObstacle(ZeppelinError):
    """The IRIS seed lies inside (or on) an obstacle; no region can contain it."""


@dataclass(frozen=True)
class Region:
    """An obstacle-free convex region and its inscribed ellipsoid (world frame, m).

    Attributes
    ----------
    A : ndarray (m, D)
        Unit-norm halfspace normals: the region is ``{x : A x <= b}`` ((26)).
    b : ndarray (m,)
    C : ndarray (D, D)
        Symmetric positive definite ellipsoid shape: ``E = {C u + d : |u| <= 1}``.
    d : ndarray (D,)
        Ellipsoid centre.
    iterations : int
        Hyperplane/ellipsoid iterations run.
    volumes : tuple of float
        ``det C`` after each iteration (proportional to the ellipsoid volume).
    seed : ndarray (D,)
    """
    A: np.ndarray
    b: np.ndarray
    C: np.ndarray
    d: np.ndarray
    iterations: int
    volumes: tuple = field(default=())
    seed: np.ndarray = None

    @property
    def polytope(self):
        return Polytope(self.A, self.b)

    def contains(self, points, margin=0.0):
        """True where the ``margin`` ball around each of ``points`` (n, D) lies in the region."""
        return self.polytope.contains(points, margin)


def min_norm_points(Ps, tol=1e-12):
    """The point of each ``conv(P)`` closest to the origin (exact), for many small P at once.

    The candidate is the nearest point over all segments between two points of P (vectorised
    over every P): when the origin is outside conv(P) the nearest point lies on a boundary
    segment, so the candidate is it whenever it passes the optimality test
    ``min_p p . x >= x . x`` (to ``tol`` of the largest ``|p|^2``, the stopping rule of Wolfe's
    algorithm). Where the test fails (the origin inside, or a nearest point inside a 3-D face)
    :func:`min_norm_point` (Wolfe) decides.

    Parameters
    ----------
    Ps : sequence of array_like (k_i, D), or ndarray (n, k, D)
        The point sets (a 3-D array: n sets of k points, e.g. from :func:`stack_points`).

    Returns
    -------
    ndarray (n, D)
    """
    X = Ps if isinstance(Ps, np.ndarray) and Ps.ndim == 3 else stack_points(Ps)
    n, k, _ = X.shape
    i, j = _pairs(k)
    Pi, E = X[:, i], X[:, j] - X[:, i]                            # (n, s, D)
    ee = np.einsum('nsd,nsd->ns', E, E)
    t = np.clip(-np.einsum('nsd,nsd->ns', Pi, E) / np.where(ee > 0.0, ee, 1.0), 0.0, 1.0)
    Y = Pi + t[..., None] * E
    best = np.argmin(np.einsum('nsd,nsd->ns', Y, Y), axis=1)
    x = Y[np.arange(n), best]                                     # (n, D)
    xx = np.einsum('nd,nd->n', x, x)
    scale = np.maximum(np.max(np.einsum('nkd,nkd->nk', X, X), axis=1), 1e-300)
    ok = np.min(np.einsum('nkd,nd->nk', X, x), axis=1) >= xx - tol * scale
    for m in np.flatnonzero(~ok):
        x[m] = _wolfe(X[m], tol)
    return x


def stack_points(Ps, dimension=None):
    """Point sets ``(k_i, D)`` as one array ``(n, max k_i, D)``, each padded by repeating its
    first point (which leaves its convex hull unchanged)."""
    Ps = [np.asarray(P, dtype=float).reshape(-1, np.shape(P)[-1] if dimension is None
                                              else dimension) for P in Ps]
    if not Ps:
        return np.zeros((0, 1, dimension or 0))
    k = max(len(P) for P in Ps)
    return np.stack([P if len(P) == k else np.vstack([P, np.repeat(P[:1], k - len(P), 0)])
                     for P in Ps])


_PAIRS = {}


def _pairs(k):
    """Index pairs i <= j of k points (cached per k)."""
    if k not in _PAIRS:
        _PAIRS[k] = np.triu_indices(k)
    return _PAIRS[k]


def min_norm_point(P, tol=1e-12):
    """The point of ``conv(P)`` closest to the origin (exact; see :func:`min_norm_points`).

    Parameters
    ----------
    P : ndarray (k, D)
        Points.

    Returns
    -------
    ndarray (D,)
    """
    return min_norm_points([P], tol)[0]


def _wolfe(P, tol=1e-12, max_iter=200):
    """Wolfe's minimum-norm-point algorithm on the points ``P`` (k, D) (exact, finite)."""
    P = np.asarray(P, dtype=float)
    sq = np.einsum('ij,ij->i', P, P)
    scale = max(float(np.max(sq)), 1e-300)
    i0 = int(np.argmin(sq))
    S, lam = [i0], np.array([1.0])
    x = P[i0].copy()
    for _ in range(max_iter):
        j = int(np.argmin(P @ x))
        if x @ x - x @ P[j] <= tol * scale or j in S:
            return x
        S.append(j)
        lam = np.append(lam, 0.0)
        while True:                                   # minor cycle
            Q = P[S]
            k = len(S)
            kkt = np.zeros((k + 1, k + 1))
            kkt[:k, :k] = Q @ Q.T
            kkt[:k, k] = kkt[k, :k] = 1.0
            rhs = np.zeros(k + 1)
            rhs[k] = 1.0
            try:                                      # affinely independent S: regular
                sol = np.linalg.solve(kkt, rhs)
                if not np.allclose(kkt @ sol, rhs, rtol=0.0, atol=1e-10):
                    raise np.linalg.LinAlgError
            except np.linalg.LinAlgError:             # (nearly) dependent: least squares
                sol = np.linalg.lstsq(kkt, rhs, rcond=None)[0]
            alpha = sol[:k]
            if np.all(alpha > tol):
                lam, x = alpha, alpha @ Q
                break
            neg = alpha <= tol
            theta = min(1.0, float(np.min(lam[neg] / np.maximum(lam[neg] - alpha[neg], 1e-300))))
            lam = theta * alpha + (1.0 - theta) * lam
            lam[lam <= tol] = 0.0
            keep = lam > 0.0
            S = [s for s, kp in zip(S, keep) if kp]
            lam = lam[keep] / lam[keep].sum()
            x = lam @ P[S]
    return x


class MaxVolumeEllipsoid:
    """Maximum-volume ellipsoid ``{C u + d : |u| <= 1}`` inside ``{A x <= b}``, by Clarabel.

    The conic program is handed to Clarabel directly: its sparsity pattern is kept per number of
    halfspaces, the values are filled in with numpy, no modelling layer runs per call. Every row
    k constrains ``|C a_k| + a_k . d <= b_k`` (the ellipsoid inside the halfspace):

    * D = 2: ``max t`` with ``(c00 + c11, 2 c01, 2 t, c00 - c11)`` in a second-order cone, i.e.
      ``det C >= t^2`` and C PSD (t: the geometric mean of the eigenvalues). The layout is the
      one cvxpy built for this model before (rows padded to a multiple of 8 with the inactive
      ``0 . x <= 1``; an epigraph variable per row; the same variable and row order and the same
      explicit zeros), each solved by a fresh Clarabel solver (no warm state: the answer is
      a function of ``(A, b)`` alone);
    * D >= 3: ``max sum_i u_i`` with ``[[C, Z], [Z^T, diag Z]]`` PSD (Z lower triangular) and
      ``(u_i, 1, Z_ii)`` in the exponential cone (``u_i <= log Z_ii``), which is
      ``sum u_i <= log det C`` (the usual log-det representation).

    Both have the optimum of ``max log det C``.

    Parameters
    ----------
    dimension : int
        D (2 or more).
    tolerance : float, optional
        Clarabel's gap and feasibility tolerances (default its own, 1e-8: log det C to about
        1e-8, C itself to about 1e-5, the square root, since the optimum is flat).
    """

    def __init__(self, dimension, tolerance=None):
        self.dimension = int(dimension)
        self._options = settings(tolerance)
        self._layouts = {}

    def solve(self, A, b):
        """Return ``(C, d)`` for the polytope ``{A x <= b}`` (bounded, with an interior)."""
        A = np.asarray(A, float)
        m = len(A)
        rows = 8 * (-(-m // 8)) if self.dimension == 2 else m
        if rows not in self._layouts:
            build = self._layout_2d if self.dimension == 2 else self._layout_log_det
            self._layouts[rows] = build(rows)
        q, pattern, h, rows_b, fill, pick_C, pick_d, cones = self._layouts[rows]
        Apad = np.zeros((rows, self.dimension))
        bpad = np.ones(rows)
        Apad[:m], bpad[:m] = A, b
        h = h.copy()
        h[rows_b] = bpad
        status, z = solve_conic(q, pattern.matrix(fill(Apad)), h, cones, self._options)
        if status not in SOLVED:
            raise RuntimeError(f'max-volume ellipsoid: solver status {status}')
        C = z[pick_C]
        return 0.5 * (C + C.T), z[pick_d]

    @staticmethod
    def _layout_2d(P):
        """Variables ``(t, s_1..s_P, c00, c11, c01, d0, d1, w)``; rows: ``s_k + a_k . d <= b_k``
        and ``w <= c00 + c11`` (nonnegative), ``(s_k, C a_k)`` (SOC 3 each),
        ``(w, 2 c01, 2 t, c00 - c11)`` (SOC 4)."""
        k = np.arange(P)
        s, x0, x1, x2, d0, d1, w = 1 + k, P + 1, P + 2, P + 3, P + 4, P + 5, P + 6
        soc = P + 1 + 3 * k                                   # first row of each row's cone
        det = P + 1 + 3 * P
        z = np.zeros(P, int)
        # the halfspace-dependent entries first (6 per row, explicit even when 0) ...
        r_var = np.concatenate([k, k, soc + 1, soc + 1, soc + 2, soc + 2])
        c_var = np.concatenate([z + d0, z + d1, z + x0, z + x2, z + x2, z + x1])
        # ... then the constant ones
        r_fix = np.concatenate([k, soc, [P, P, P, det, det + 1, det + 2, det + 3, det + 3]])
        c_fix = np.concatenate([s, s, [x0, x1, w, w, x2, 0, x0, x1]])
        v_fix = np.concatenate([np.ones(P), -np.ones(P), [-1, -1, 1, -1, -2, -2, -1, 1]])
        pattern = Pattern(np.concatenate([r_var, r_fix]), np.concatenate([c_var, c_fix]),
                          (det + 4, P + 7))

        def fill(A):
            a0, a1 = A[:, 0], A[:, 1]
            return np.concatenate([a0, a1, -a0, -a1, -a0, -a1, v_fix])

        q = np.zeros(P + 7)
        q[0] = -1.0
        cones = ([clarabel.NonnegativeConeT(P + 1)] + [clarabel.SecondOrderConeT(3)] * P
                 + [clarabel.SecondOrderConeT(4)])
        pick_C = np.array([[x0, x2], [x2, x1]])
        return q, pattern, np.zeros(det + 4), k, fill, pick_C, np.array([d0, d1]), cones

    def _layout_log_det(self, m):
        """Variables ``(c, d, Z, u)`` (c: C's upper triangle, Z: lower triangle); rows: the cone
        ``(b_k - a_k . d, C a_k)`` per halfspace, then the PSD and exponential cones."""
        D = self.dimension
        iu, ju = np.triu_indices(D)
        cidx = np.zeros((D, D), int)
        cidx[iu, ju] = cidx[ju, iu] = np.arange(len(iu))
        dvar = len(iu) + np.arange(D)
        il, jl = np.tril_indices(D)
        zidx = np.full((D, D), -1)
        zidx[il, jl] = len(iu) + D + np.arange(len(il))
        u = len(iu) + D + len(il) + np.arange(D)
        n = u[-1] + 1
        # [[C, Z], [Z^T, diag Z]] as Clarabel's PSD triangle: the upper triangle by columns,
        # off-diagonal entries scaled by sqrt 2
        M = np.full((2 * D, 2 * D), -1)
        M[:D, :D] = cidx
        M[:D, D:] = zidx
        M[D:, :D] = zidx.T
        M[np.arange(D, 2 * D), np.arange(D, 2 * D)] = zidx[np.arange(D), np.arange(D)]
        pairs = [(i, j) for j in range(2 * D) for i in range(j + 1)]
        cone_rows = (D + 1) * m
        rf, cf, vf = [], [], []
        for r, (i, j) in enumerate(pairs):
            if M[i, j] >= 0:
                rf.append(cone_rows + r)
                cf.append(M[i, j])
                vf.append(-1.0 if i == j else -np.sqrt(2.0))
        exp0 = cone_rows + len(pairs)
        for i in range(D):                                    # (u_i, 1, Z_ii)
            rf += [exp0 + 3 * i, exp0 + 3 * i + 2]
            cf += [u[i], zidx[i, i]]
            vf += [-1.0, -1.0]
        vf = np.array(vf)
        block = (D + 1) * np.arange(m)
        # row (D+1) k: b_k - a_k . d; rows (D+1) k + 1 + i: (C a_k)_i = sum_j C_ij a_kj
        rows = np.concatenate([np.repeat(block, D),
                               np.repeat(block[:, None] + 1 + np.arange(D), D, axis=1).ravel(),
                               rf])
        cols = np.concatenate([np.tile(dvar, m), np.tile(cidx.ravel(), m), cf])
        pattern = Pattern(rows, cols, (exp0 + 3 * D, n))

        def fill(A):
            return np.concatenate([A.ravel(), -np.repeat(A[:, None, :], D, axis=1).ravel(), vf])

        h = np.zeros(exp0 + 3 * D)
        h[exp0 + 1::3] = 1.0
        q = np.zeros(n)
        q[u] = -1.0
        cones = ([clarabel.SecondOrderConeT(D + 1)] * m + [clarabel.PSDTriangleConeT(2 * D)]
                 + [clarabel.ExponentialConeT()] * D)
        return q, pattern, h, block, fill, cidx, dvar, cones


_ELLIPSOIDS = {}


def _ellipsoid_solver(dimension):
    if dimension not in _ELLIPSOIDS:
        _ELLIPSOIDS[dimension] = MaxVolumeEllipsoid(dimension)
    return _ELLIPSOIDS[dimension]


def hull_distance(P, Q):
    """Euclidean distance between the convex hulls of points ``P`` (k, D) and ``Q`` (l, D)
    (Wolfe's algorithm on the Minkowski difference; 0 when they intersect)."""
    P, Q = np.atleast_2d(P), np.atleast_2d(Q)
    return float(np.linalg.norm(min_norm_point((P[:, None] - Q[None]).reshape(-1, P.shape[1]))))


def hulls_within(obstacles, Q, limit):
    """Which obstacles' hulls (vertex arrays (k, D)) lie closer than ``limit`` (m) to the hull
    of ``Q`` (l, D): a bool per obstacle. The gap between bounding boxes is a lower bound of the
    hull distance, so :func:`hull_distance` runs only where the boxes are closer than ``limit``."""
    Q = np.atleast_2d(Q)
    q_lo, q_hi = Q.min(axis=0), Q.max(axis=0)
    near = np.zeros(len(obstacles), bool)
    for n, V in enumerate(obstacles):
        gap = np.maximum(np.maximum(V.min(axis=0) - q_hi, q_lo - V.max(axis=0)), 0.0)
        near[n] = gap @ gap < limit * limit and hull_distance(V, Q) < limit
    return near


def _separating_planes(obstacles, C, d, keep, margin, gaps):
    """Step 1: unit-normal planes ``(A, b)`` that put every obstacle (``obstacles``: (n, k, D)
    from :func:`stack_points`) outside, nearest first.

    A tangent plane that would leave a point of ``keep`` (k, D) closer than ``margin`` to it is
    replaced by the plane through the obstacle's point nearest to the hull of ``keep``
    (Euclidean), normal to the gap, which holds the whole hull; ``gaps`` (dict, obstacle index
    -> plane) keeps those planes across the iterations of one region.
    """
    Cinv = np.linalg.inv(C)
    whitened = (obstacles - d) @ Cinv.T                       # u = C^-1 (x - d), (n, k, D)
    # Order by the nearest whitened vertex (a cheap proxy of the distance; the order only
    # changes how many planes are needed, never whether they separate).
    proxy = np.min(np.einsum('nkd,nkd->nk', whitened, whitened), axis=1)
    nearest = min_norm_points(whitened)                       # all at once, exact
    # every obstacle's tangent plane at once: normal C^-T u, through C u + d, unit length
    normals = nearest @ Cinv
    norms = np.linalg.norm(normals, axis=1)
    safe = np.maximum(norms, 1e-300)
    offsets = np.einsum('nd,nd->n', normals, nearest @ C.T + d) / safe
    normals = normals / safe[:, None]
    cuts = (norms <= 1e-12) | np.any(keep @ normals.T > offsets - margin, axis=0)
    excluded = np.zeros(len(obstacles), dtype=bool)           # wholly beyond one plane so far
    rows, offs = [], []
    for k in np.argsort(proxy, kind='stable'):
        if excluded[k]:
            continue                                          # already excluded by one plane
        a, off = normals[k], offsets[k]
        if cuts[k]:                                           # would cut a kept point off
            if k not in gaps:                                 # independent of the ellipsoid
                V = obstacles[k]
                gap = min_norm_point((V[:, None] - keep[None]).reshape(-1, V.shape[1]))
                n = np.linalg.norm(gap)
                if n <= 1e-12:
                    raise SeedInObstacle('a point the region must hold lies inside an obstacle')
                gaps[k] = (gap / n, float(np.min(V @ (gap / n))))
            a, off = gaps[k]
        rows.append(a)
        offs.append(off)
        excluded |= np.all(obstacles @ a >= off, axis=1)
    D = C.shape[0]
    return np.array(rows).reshape(-1, D), np.array(offs)


def iris_region(seed, obstacles, bounds, *, sensing_radius=np.inf, sensing_centre=None,
                max_iterations=20, tolerance=0.02, initial_radius=None, required=None,
                margin=0.0, cache=None):
    """Compute an obstacle-free convex region containing ``seed`` (IRIS, Section 4.3).

    Parameters
    ----------
    seed : array_like (D,)
        Point the region must contain (m, world frame).
    obstacles : sequence of array_like (k, D)
        Convex obstacles as vertex arrays (``World.obstacle_vertices``).
    bounds : (A, b)
        Halfspaces of the area (``World.bounds``); the region lies inside them.
    sensing_radius : float
        Only obstacles closer than this to ``sensing_centre`` are seen (m).
    sensing_centre : array_like (D,), optional
        Where the agent senses from (default: the seed).
    max_iterations : int
    tolerance : float
        Stop when ``det C`` grows by less than this fraction (IRIS: 2 %).
    initial_radius : float, optional
        Radius of the starting ball (m). Default: the largest ball around the seed that is clear
        of the seen obstacles and the area walls (shrunk by 1 %), which saves iterations.
    required : array_like (k, D), optional
        Points the region must also hold, at least ``margin`` inside every obstacle face (e.g.
        a formation's slots around the seed, a path ahead); their hull must be at least
        ``margin`` clear of every seen obstacle (see :func:`hull_distance`). The area walls
        are not moved for them.
    margin : float
        Clearance (m) of the required points from the obstacle faces (the seed needs none).
    cache : RegionCache, optional
        The caller's (one agent's) cache: its last region is returned instead of a new one when
        it is still a valid answer (see :class:`RegionCache`).

    Returns
    -------
    Region

    Raises
    ------
    SeedInObstacle
        The seed is inside an obstacle or outside the area.
    """
    seed = np.asarray(seed, dtype=float).reshape(-1)
    D = seed.size
    Ab, bb = normalise(*bounds)
    if Ab.shape[1] != D:
        raise ValueError(f'bounds are {Ab.shape[1]}-D but the seed has {D} coordinates')
    if np.any(Ab @ seed >= bb):
        raise SeedInObstacle(f'the seed {seed.tolist()} is not inside the area')
    centre = seed if sensing_centre is None else np.asarray(sensing_centre, float).reshape(D)
    X = stack_points(obstacles, D)
    if sensing_centre is None:
        to_seed = to_centre = np.linalg.norm(min_norm_points(X - seed), axis=1)
    else:                                                     # both in one batch
        to_seed, to_centre = np.linalg.norm(min_norm_points(
            np.concatenate([X - seed, X - centre])), axis=1).reshape(2, -1)
    in_sight = to_centre < sensing_radius
    if np.any(to_seed[in_sight] <= 1e-9):
        raise SeedInObstacle(f'the seed {seed.tolist()} lies inside an obstacle')
    seen = X[in_sight]
    gap = float(np.min(to_seed[in_sight], initial=np.inf))
    gap = min(gap, float(np.min(bb - Ab @ seed)))
    keep = seed[None] if required is None else np.vstack(
        [seed[None], np.asarray(required, float).reshape(-1, D)])
    margin = 0.0 if required is None else float(margin)
    params = (max_iterations, tolerance, initial_radius)
    if cache is not None:
        region = cache.lookup(seed, seen, (Ab, bb), keep, margin, params)
        if region is not None:
            return region
    region = _grow(seed, seen, Ab, bb, keep, margin, gap, *params)
    if cache is not None:
        cache.store(region, seen, (Ab, bb), keep, margin, params)
    return region


def _grow(seed, seen, Ab, bb, keep, margin, gap, max_iterations, tolerance, initial_radius):
    """The IRIS iteration proper (see :func:`iris_region`), from the ball of radius ``gap``."""
    D = seed.size
    C = np.eye(D) * (0.99 * gap if initial_radius is None else min(initial_radius, 0.99 * gap))
    d = seed.copy()
    solver = _ellipsoid_solver(D)
    volumes, gaps = [], {}
    A, b = Ab, bb
    for _ in range(max_iterations):
        if len(seen):
            Ao, bo = _separating_planes(seen, C, d, keep, margin, gaps)
            A, b = np.vstack([Ab, Ao]), np.concatenate([bb, bo])
        Cn, dn = solver.solve(A, b)
        vol = float(np.linalg.det(Cn))
        if volumes and vol < volumes[-1]:
            # Only a seed-keeping plane (see the module notes) can shrink the ellipsoid: keep
            # the previous polytope and ellipsoid, which are valid, and stop.
            A, b = prev
            break
        C, d, prev = Cn, dn, (A, b)
        volumes.append(vol)
        if not len(seen) or (len(volumes) > 1 and vol < (1.0 + tolerance) * volumes[-2]):
            break
    return Region(A=A, b=b, C=C, d=d, iterations=len(volumes), volumes=tuple(volumes), seed=seed)


class RegionCache:
    """One agent's last IRIS region, reused while it is still a valid answer.

    :func:`iris_region` asks the cache first (``cache=`` argument). The last region is returned

    * **exactly** when every input is bit-identical (seed, required points, margin, the seen
      obstacles, the area, the iteration settings): IRIS is deterministic, so this is the region
      it would compute; or
    * **as still valid** (only with ``contained=True``) when the area and settings are the
      same, every obstacle seen now was seen (bit-identical) when the region was computed — so
      the region still contains no seen obstacle — and the region holds the new seed and the
      new required points (those ``margin`` inside every obstacle face and inside the area).
      The region then is not the one a fresh IRIS would grow around the new seed, but it has
      every property :func:`iris_region` promises. Its ``seed`` is the new seed.

    Otherwise IRIS runs and its region replaces the cached one.

    Parameters
    ----------
    contained : bool
        Allow the second kind of reuse.

    Attributes
    ----------
    hits_exact, hits_contained, misses : int
        Counters.
    """

    def __init__(self, contained=False):
        self.contained = bool(contained)
        self.hits_exact = self.hits_contained = self.misses = 0
        self._last = None

    def clear(self):
        self._last = None

    @staticmethod
    def _key(arrays):
        return tuple((a.shape, a.tobytes()) for a in arrays)

    def lookup(self, seed, seen, bounds, keep, margin, params):
        """The cached region if it may be returned for these inputs, else None (a miss)."""
        last = self._last
        if last is not None and last['area'] == (self._key(bounds), params):
            obstacles = self._key(seen)
            if (self._key([keep]), margin, obstacles) == last['inputs']:
                self.hits_exact += 1
                return last['region']
            if self.contained and set(obstacles) <= last['seen']:
                region, walls = last['region'], last['walls']
                slack = region.b - keep @ region.A.T               # (k, m)
                slack[1:, walls:] -= margin                        # required points: margin
                if np.all(slack >= 0.0) and np.all(slack[0] > 0.0):
                    self.hits_contained += 1
                    return replace(region, seed=seed.copy())
        self.misses += 1
        return None

    def store(self, region, seen, bounds, keep, margin, params):
        obstacles = self._key(seen)
        self._last = dict(region=region, area=(self._key(bounds), params), seen=set(obstacles),
                          inputs=(self._key([keep]), margin, obstacles), walls=len(bounds[1]))
