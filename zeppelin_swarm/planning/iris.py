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
   ``|C a_k| + a_k . d <= b_k``; one cvxpy problem per row budget, built once with Parameters
   (DPP) and solved with Clarabel; unused rows are padded with the inactive ``0 . x <= 1``.

The loop stops when det C grows by less than ``tolerance`` (2 %). Because every ellipsoid is
disjoint from every obstacle, the next planes never cut it and the volume is non-decreasing.
Only obstacles within ``sensing_radius`` of the sensing centre are considered; the area box
bounds the region. The region always contains the seed, and optionally a set of required
points (a formation's footprint, a path ahead): should a tangent plane cut one off, the plane
through the obstacle's point closest to their hull (Euclidean, normal to the gap) replaces it;
such a plane may cut the ellipsoid, and when the next ellipsoid comes out smaller the previous
polytope and ellipsoid are returned (both valid), so ``volumes`` is non-decreasing.
"""
from dataclasses import dataclass, field

import cvxpy as cp
import numpy as np

from ..errors import ZeppelinError
from .intersection import Polytope, normalise

__all__ = ['Region', 'SeedInObstacle', 'iris_region', 'min_norm_point', 'hull_distance',
           'MaxVolumeEllipsoid']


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


def min_norm_point(P, tol=1e-12, max_iter=200):
    """The point of ``conv(P)`` closest to the origin, by Wolfe's algorithm (exact, finite).

    Parameters
    ----------
    P : ndarray (k, D)
        Points.

    Returns
    -------
    ndarray (D,)
    """
    P = np.asarray(P, dtype=float)
    scale = max(float(np.max(np.einsum('ij,ij->i', P, P))), 1e-300)
    i0 = int(np.argmin(np.einsum('ij,ij->i', P, P)))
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
            alpha = np.linalg.lstsq(kkt, rhs, rcond=None)[0][:k]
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
    """Maximum-volume ellipsoid ``{C u + d : |u| <= 1}`` inside ``{A x <= b}``.

    One DPP problem per row budget (multiples of 8), built on first use and re-solved.

    Parameters
    ----------
    dimension : int
        D (2 or 3).
    """

    def __init__(self, dimension):
        self.dimension = dimension
        self._problems = {}

    def _problem(self, rows):
        size = 8 * (-(-rows // 8))
        if size not in self._problems:
            D = self.dimension
            A = cp.Parameter((size, D))
            b = cp.Parameter(size)
            d = cp.Variable(D)
            if D == 2:
                # C = [[x0, x2], [x2, x1]]; |(2 x2, 2 t, x0 - x1)| <= x0 + x1 <=> det C >= t^2,
                # C PSD: second-order cones only (half the canonicalisation cost of log det).
                x, t = cp.Variable(3), cp.Variable()
                C = cp.bmat([[x[0], x[2]], [x[2], x[1]]])
                objective = cp.Maximize(t)
                extra = [cp.norm(cp.hstack([2 * x[2], 2 * t, x[0] - x[1]])) <= x[0] + x[1]]
            else:
                C = cp.Variable((D, D), PSD=True)
                objective = cp.Maximize(cp.log_det(C))
                extra = []
            cons = [cp.norm(A @ C, axis=1) + A @ d <= b] + extra
            self._problems[size] = (cp.Problem(objective, cons), A, b, C, d)
        return self._problems[size]

    def solve(self, A, b):
        """Return ``(C, d)`` for the polytope ``{A x <= b}`` (bounded, with an interior)."""
        prob, Ap, bp, C, d = self._problem(len(A))
        size = Ap.shape[0]
        Apad = np.zeros((size, self.dimension))
        bpad = np.ones(size)
        Apad[:len(A)], bpad[:len(A)] = A, b
        Ap.value, bp.value = Apad, bpad
        prob.solve(solver=cp.CLARABEL)
        if C.value is None or prob.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
            raise RuntimeError(f'max-volume ellipsoid: solver status {prob.status}')
        Cv = 0.5 * (C.value + C.value.T)
        return Cv, np.array(d.value)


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


def _separating_planes(obstacles, C, d, keep, margin):
    """Step 1: unit-normal planes ``(A, b)`` that put every obstacle outside, nearest first.

    A tangent plane that would leave a point of ``keep`` (k, D) closer than ``margin`` to it is
    replaced by the plane through the obstacle's point nearest to the hull of ``keep``
    (Euclidean), normal to the gap, which holds the whole hull.
    """
    Cinv = np.linalg.inv(C)
    whitened = [(V - d) @ Cinv.T for V in obstacles]          # u = C^-1 (x - d)
    # Order by the nearest whitened vertex (a cheap proxy of the distance; the order only
    # changes how many planes are needed, never whether they separate).
    proxy = [float(np.min(np.einsum('ij,ij->i', U, U))) for U in whitened]
    rows, offs = [], []
    for k in np.argsort(proxy):
        V = obstacles[k]
        if rows and np.any(np.all(V @ np.array(rows).T >= np.array(offs), axis=0)):
            continue                                          # already excluded by one plane
        u = min_norm_point(whitened[k])
        a = Cinv.T @ u                                        # normal in world coordinates
        n = np.linalg.norm(a)
        a, off = a / max(n, 1e-300), a @ (C @ u + d) / max(n, 1e-300)
        if n <= 1e-12 or np.any(keep @ a > off - margin):     # would cut a kept point off
            gap = min_norm_point((V[:, None] - keep[None]).reshape(-1, V.shape[1]))
            n = np.linalg.norm(gap)
            if n <= 1e-12:
                raise SeedInObstacle('a point the region must hold lies inside an obstacle')
            a = gap / n
            off = float(np.min(V @ a))
        rows.append(a)
        offs.append(off)
    D = C.shape[0]
    return np.array(rows).reshape(-1, D), np.array(offs)


def iris_region(seed, obstacles, bounds, *, sensing_radius=np.inf, sensing_centre=None,
                max_iterations=20, tolerance=0.02, initial_radius=None, required=None,
                margin=0.0):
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
    seen = []
    gap = np.inf
    for V in obstacles:
        V = np.asarray(V, dtype=float).reshape(-1, D)
        dist_seed = np.linalg.norm(min_norm_point(V - seed))
        dist_seen = dist_seed if sensing_centre is None else np.linalg.norm(
            min_norm_point(V - centre))
        if dist_seen < sensing_radius:
            if dist_seed <= 1e-9:
                raise SeedInObstacle(f'the seed {seed.tolist()} lies inside an obstacle')
            seen.append(V)
            gap = min(gap, dist_seed)
    gap = min(gap, float(np.min(bb - Ab @ seed)))
    C = np.eye(D) * (0.99 * gap if initial_radius is None else min(initial_radius, 0.99 * gap))
    d = seed.copy()
    keep = seed[None] if required is None else np.vstack(
        [seed[None], np.asarray(required, float).reshape(-1, D)])
    margin = 0.0 if required is None else float(margin)
    solver = _ellipsoid_solver(D)
    volumes = []
    A, b = Ab, bb
    for _ in range(max_iterations):
        if seen:
            Ao, bo = _separating_planes(seen, C, d, keep, margin)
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
        if not seen or (len(volumes) > 1 and vol < (1.0 + tolerance) * volumes[-2]):
            break
    return Region(A=A, b=b, C=C, d=d, iterations=len(volumes), volumes=tuple(volumes), seed=seed)
