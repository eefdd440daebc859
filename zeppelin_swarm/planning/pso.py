"""PSO over terminal boundary states of jerk-limited primitives: the MPC (21)-(25) of Section 4.2.

A particle is a terminal boundary state ``(p_f, v_f)`` (``a_f = 0``) reached from the current
state by a ruckig primitive (:mod:`.primitives`), so the limits (23) hold by construction. Its
cost (21) is the cost-to-go (the navigation function of Algorithm 1, or any callable) at the
samples and at the end of the primitive, plus jerk (smoothness) and duration (time) terms.
Constraints are penalties large enough that any feasible particle beats every infeasible one:
samples at least ``agent_radius`` clear of every obstacle (24) (implied by the region when one
is given: IRIS regions are obstacle-free) and inside the area; samples,
the rest of the primitive past the horizon and its terminal stop point (see
:meth:`TrajectoryPSO.stop_points`) inside the common convex region
``A x <= b``, with a formation's slots around each sample when given (the leader); and at
least ``separation`` from every peer's planned positions at the same times (25).
"""
import time
from dataclasses import dataclass

import numpy as np

from .compiled import kernel
from .primitives import JerkTrajectory, sample_positions

__all__ = ['TrajectoryPSO', 'PSOResult', 'distance_to']

INFEASIBLE = 1e3            # added to the cost of any particle that breaks a constraint
_EMPTY_PEERS, _EMPTY_TRACK = np.zeros((0, 1, 1)), np.zeros((0, 1))   # "none" for the kernels


def distance_to(goal):
    """Cost-to-go ``|p - goal|`` (m): the plain distance cost Fig. 1 compares against."""
    goal = np.asarray(goal, float)
    return lambda points: np.linalg.norm(np.atleast_2d(points) - goal, axis=1)


@dataclass
class PSOResult:
    """Best primitive found.

    Attributes
    ----------
    trajectory : JerkTrajectory
        From the start state to the best terminal state.
    cost : float
        Its cost (21), including penalties when infeasible.
    feasible : bool
        No constraint (24)-(25) or region bound broken at the samples.
    terminal : ndarray, (3, D)
        The terminal boundary state (p, v, a).
    violation : float
        Sum of constraint violations (m), 0 when feasible.
    """
    trajectory: JerkTrajectory
    cost: float
    feasible: bool
    terminal: np.ndarray
    violation: float


class TrajectoryPSO:
    """Particle swarm over terminal boundary states (Section 4.2 (d), with constraint (25)).

    Parameters
    ----------
    generator : PrimitiveGenerator
        Builds the primitives (limits (23)).
    world : World
        Obstacles and area (24).
    rng : numpy.random.Generator
        The only source of randomness.
    particles, iterations : int
        Swarm size and iterations (the paper: 20 x 20).
    horizon : float
        Planning horizon T of (21) (s); the samples cover ``[0, T]``.
    samples : int
        Sample times in ``(0, T]``.
    tail_samples : int
        With a region: samples of a primitive that lasts beyond T, evenly in ``(T, end]``; they
        (with the slots at their end-of-horizon and final offsets) and the stop point must lie
        in the region too, so the whole plan a fallback may fly was checked.
    agent_radius : float
        Clearance from obstacles and region faces (m).
    min_radius : float, optional
        The clearance from region faces that is never given up (m, <= ``agent_radius``).
        When given and the start (its slots at the first sample) already lies closer than
        ``agent_radius`` to a face, that face's margin is relaxed to what the start keeps, down
        to ``min_radius``: a plan that gets no closer to it stays feasible, so a leader that
        came to rest inside the margin (a region that changed under it) can move out of it
        instead of holding for ever. Default: ``agent_radius`` (no relaxation).
    separation : float, optional
        Minimum distance to peers' planned positions (m), default ``2 * agent_radius``.
    w_end, w_path, w_jerk, w_time : float
        Weights of cost-to-go at the end, mean cost-to-go over the samples, integral of |j|^2
        and primitive duration.
    inertia, c_own, c_swarm : float
        PSO coefficients.
    """

    def __init__(self, generator, world, rng, particles=20, iterations=20, horizon=2.0,
                 samples=20, tail_samples=8, agent_radius=0.1, min_radius=None,
                 separation=None, w_end=1.0, w_path=1.0, w_jerk=0.01, w_time=0.01,
                 inertia=0.6, c_own=1.5, c_swarm=1.5):
        if not isinstance(rng, np.random.Generator):
            raise TypeError('rng must be a numpy.random.Generator')
        self.gen, self.world, self.rng = generator, world, rng
        self.particles, self.iterations = int(particles), int(iterations)
        self.horizon = float(horizon)
        self.times = np.linspace(0.0, self.horizon, int(samples) + 1)[1:]
        self._tail = np.linspace(0.0, 1.0, int(tail_samples) + 1)[1:]
        self.agent_radius = float(agent_radius)
        self.min_radius = self.agent_radius if min_radius is None else float(min_radius)
        if not 0.0 <= self.min_radius <= self.agent_radius:
            raise ValueError(f'min_radius {self.min_radius} must be in [0, agent_radius '
                             f'{self.agent_radius}]')
        self.separation = 2 * self.agent_radius if separation is None else float(separation)
        self.w = (w_end, w_path, w_jerk, w_time)
        self.inertia, self.c_own, self.c_swarm = inertia, c_own, c_swarm
        self.dim = generator.dimension
        self._warm = None           # last best terminal (p_f, v_f), for warm starting
        self.evaluations = 0
        self.seconds = 0.0          # wall time spent in plan() so far (s)

    # -- decision variables ------------------------------------------------------------------
    def _bounds(self, start, at_rest=False):
        reach = self.gen.v_max * self.horizon
        v_max = 0.0 * self.gen.v_max if at_rest else self.gen.v_max
        lo = np.concatenate([np.maximum(start[0] - reach, self.world.lo), -v_max])
        hi = np.concatenate([np.minimum(start[0] + reach, self.world.hi), v_max])
        return lo, hi

    def _targets(self, x):
        """Decision vectors (P, 2 D) -> terminal states (P, 3, D) with a_f = 0."""
        p, v = x[:, :self.dim], x[:, self.dim:]
        return np.stack([p, v, np.zeros_like(p)], axis=1)

    # -- cost --------------------------------------------------------------------------------
    def stop_points(self, p, v):
        """Where each terminal state ``(p, v, a = 0)`` (n, D) comes to rest at the limits.

        Per axis a jerk-limited brake from speed ``|v|`` with zero acceleration covers
        ``|v| sqrt(|v| / j)`` (triangular acceleration) or ``|v| (|v| / a + a / j) / 2``
        (trapezoidal, once ``|v| > a^2 / j``). The stop point in the region is the terminal
        condition that keeps the receding horizon recursively feasible: the next cycle can
        always brake inside the region it had.
        """
        p, v = np.broadcast_arrays(np.asarray(p, float), np.asarray(v, float))
        return _stop_points(np.ascontiguousarray(p), np.ascontiguousarray(v), self.gen.a_max,
                            self.gen.j_max)

    def _constraints(self, region, peers, slots, track, start=None):
        """Per-plan constants of :meth:`evaluate`: the region shrunk by ``agent_radius`` (less
        what the ``start`` lacks of it, down to ``min_radius``) and the slot offsets of every
        checked point, the peers stacked ``(Q, T, D)``, the track."""
        r = self.agent_radius
        if region is not None:
            A, b = region
            A = np.atleast_2d(np.asarray(A, float))
            norms = np.linalg.norm(A, axis=1)
            if slots is None:                          # the point itself
                along, at_stop = np.zeros((len(self.times), 1, self.dim)), np.zeros((1, self.dim))
            else:
                along, at_stop = (np.asarray(x_, float) for x_ in slots)
                along = np.broadcast_to(along, (len(self.times),) + along.shape[-2:])
                at_stop = np.unique(at_stop, axis=0)    # outside a switch: the same slots twice
            b = np.asarray(b, float).reshape(-1)
            margin = np.full(len(b), r)
            if start is not None and self.min_radius < r:
                # per face, the margin the start's slots keep (m; unit normals)
                kept = ((b[:, None] - A @ (start[0] + along[0]).T) / norms[:, None]).min(axis=1)
                margin = np.clip(kept - 1e-6, self.min_radius, r)
            b = b - margin * norms
            # the room each slot offset leaves on each face, b - A o: (T, K, m) and (L, m)
            region = (np.array(A, order='C'), np.ascontiguousarray(b - along @ A.T),
                      np.ascontiguousarray(b - at_stop @ A.T))
        peers = (np.ascontiguousarray(np.stack([np.asarray(q, float) for q in peers]))
                 if len(peers) else None)
        track = None if track is None else np.ascontiguousarray(track, float)
        return region, peers, track

    def evaluate(self, start, x, progress, region=None, peers=(), slots=None, track=None):
        """Cost (21) and constraint violation of decision vectors ``x`` (P, 2 D), all particles
        in one batch: one call to ``progress`` for every sample and end point, the region test
        in one pass of the compiled region test over the slot points.

        Parameters
        ----------
        start, x, progress, region, peers
            See :meth:`plan`.
        slots, track : optional
            See :meth:`plan`.

        Returns
        -------
        cost, violation : ndarray, (P,)
        """
        return self._evaluate(start, x, progress, self._constraints(region, peers, slots, track,
                                                                      start))

    def _evaluate(self, start, x, progress, constants):
        """:meth:`evaluate` with the constants of :meth:`_constraints`."""
        region, peers, track = constants
        st, dur, jerk = self.gen.plan_batch(start, self._targets(x))
        n, D, T = len(x), self.dim, len(self.times)
        if region is None:
            samples, ends = sample_positions(st, dur, jerk, self.times)      # (P, T, D)
            pos = samples
        else:
            # the primitive past the horizon up to its terminal state is sampled too (its
            # tail, M points), in the same call as the horizon's samples
            ends = np.cumsum(dur, axis=-1)[..., -1].max(axis=1)
            past = np.maximum(ends - self.horizon, 0.0)
            times = np.empty((n, T + len(self._tail)))
            times[:, :T] = self.times
            times[:, T:] = self.horizon + past[:, None] * self._tail
            samples, _ = sample_positions(st, dur, jerk, times)              # (P, T + M, D)
            pos = samples[:, :T]
        end_pos = x[:, :D]
        togo = progress(np.concatenate([pos.reshape(-1, D), end_pos]))
        r = self.agent_radius
        # inside a region (obstacle-free by construction, IRIS) the clearance (24) holds with
        # the margin; without one it is checked against the map
        if region is None:
            viol = np.maximum(r - self.world.clearance(pos.reshape(-1, D)), 0.0)
            viol = viol.reshape(n, T).sum(axis=1)
        else:
            # the tail (the last sample again if the primitive ends within the horizon) and
            # the stop point in the region too (slots at their end-of-horizon and final
            # offsets): a fallback flies them (the agreed plan, then the brake) when later
            # cycles find nothing
            viol = _region_excess(samples, T, self.stop_points(end_pos, x[:, D:]), *region)
        self.evaluations += n
        return _score(samples, T, np.ascontiguousarray(togo, float), viol, self.world.lo,
                      self.world.hi, r, _EMPTY_PEERS if peers is None else peers,
                      self.separation, _EMPTY_TRACK if track is None else track, jerk,
                      dur, ends, np.array(self.w, float))

    def warm_up(self, progress=None):
        """Run the compiled kernels once, so that numba compiles them (or loads them from its
        cache) now and not in a first planning cycle, which it would delay by seconds: two
        particles at rest at the area's centre, in a box region with a slot, beside a peer,
        following a track, costed by ``progress`` (default: the distance to the centre), and
        one step of the search on copies. Leaves no trace (the random generator, the warm
        start and the counters unchanged)."""
        D, T = self.dim, len(self.times)
        centre, rest = (self.world.lo + self.world.hi) / 2, np.zeros(self.dim)
        start = np.vstack([centre, rest, rest])
        box = (np.vstack([np.eye(D), -np.eye(D)]), np.concatenate([centre + 1, 1 - centre]))
        x = np.tile(np.concatenate([centre, rest]), (2, 1))
        cost, viol = self.evaluate(start, x, progress or distance_to(centre), region=box,
                                   peers=[np.tile(centre + 1, (T, 1))],
                                   slots=(np.zeros((T, 1, D)), np.zeros((1, D))),
                                   track=np.tile(centre, (T, 1)))
        self.evaluations -= 2
        lo, hi = self._bounds(start)
        zeros = np.zeros_like(x)
        _move(x, zeros.copy(), x.copy(), 0, zeros, zeros, 0.0, 0.0, 0.0, hi - lo, lo, hi)
        _keep_better(x, cost, viol, x.copy(), cost.copy(), viol.copy())

    # -- search ------------------------------------------------------------------------------
    def plan(self, start, progress, region=None, peers=(), warm=True, slots=None, track=None,
             at_rest=False, exact=None):
        """Best terminal boundary state from ``start`` by PSO.

        Parameters
        ----------
        start : array_like, (3, D)
            Rows p, v, a at t0.
        progress : callable
            Cost-to-go of points ``(n, D) -> (n,)`` (m), e.g. ``NavigationFunction.value``
            or :func:`distance_to`; ``inf`` marks unreachable points.
        region : tuple (A (m, D), b (m,)), optional
            The common convex region the samples must stay in.
        peers : sequence of ndarray (T, D)
            Peers' planned positions at ``t0 + self.times`` (constraint (25)).
        warm : bool
            Seed one particle with the last best terminal state.
        slots : (ndarray (T, K, D), ndarray (L, D)), optional
            Slot offsets of the formation around the point at each sample time (they may
            change along the horizon, as in a transition) and around the terminal stop point:
            every slot, widened by ``agent_radius``, must lie in ``region``. Default: the
            point itself.
        track : array_like (T, D), optional
            Positions to follow at ``t0 + self.times`` (a transition's moving slot): their
            distance is added to the cost-to-go at every sample.
        at_rest : bool
            Terminal states at rest only (v_f = 0): a stop.
        exact : array_like (D,), optional
            With ``at_rest``: a terminal position taken as it is, without a search, when the
            stop there keeps every constraint (a slot at rest the own MPC flies back to).

        Returns
        -------
        PSOResult
        """
        tic = time.perf_counter()
        start = np.array(start, float)
        if region is not None:
            region = (np.atleast_2d(np.asarray(region[0], float)),
                      np.asarray(region[1], float).reshape(-1))
        lo, hi = self._bounds(start, at_rest)
        span = hi - lo
        x = lo + self.rng.random((self.particles, lo.size)) * span
        x[0] = np.concatenate([self.gen.brake(start).end[0], np.zeros(self.dim)])   # stop
        if warm and self._warm is not None:
            x[1] = np.clip(self._warm, lo, hi)
        consts = self._constraints(region, peers, slots, track, start)
        if exact is not None and at_rest:
            there = np.concatenate([np.asarray(exact, float), np.zeros(self.dim)])[None]
            cost, viol = self._evaluate(start, there, progress, consts)
            if viol[0] == 0:
                traj = self.gen.plan(start, self._targets(there)[0])
                self.seconds += time.perf_counter() - tic
                return PSOResult(traj, float(cost[0]), True, traj.end, 0.0)
        vel = (self.rng.random(x.shape) - 0.5) * span * 0.2
        cost, viol = self._evaluate(start, x, progress, consts)
        best_x, best_c, best_v = x.copy(), cost.copy(), viol.copy()
        g = int(np.argmin(best_c))
        for _ in range(self.iterations - 1):
            r1, r2 = self.rng.random(x.shape), self.rng.random(x.shape)
            _move(x, vel, best_x, g, r1, r2, self.inertia, self.c_own, self.c_swarm, span, lo, hi)
            cost, viol = self._evaluate(start, x, progress, consts)
            g = _keep_better(x, cost, viol, best_x, best_c, best_v)
        self._warm = best_x[g].copy()
        terminal = self._targets(best_x[g:g + 1])[0]
        traj = self.gen.plan(start, terminal)
        self.seconds += time.perf_counter() - tic
        return PSOResult(traj, float(best_c[g]), bool(best_v[g] == 0), traj.end, float(best_v[g]))


@kernel
def _move(x, vel, best_x, g, r1, r2, inertia, c_own, c_swarm, span, lo, hi):
    """One PSO step, in place: each particle's velocity pulled towards its own best and the
    swarm's best ``best_x[g]`` with the random weights ``r1``, ``r2`` (P, 2 D), clamped to
    half the search span; the position moved by it and clamped to ``[lo, hi]``."""
    for p in range(x.shape[0]):
        for k in range(x.shape[1]):
            v = (inertia * vel[p, k] + c_own * r1[p, k] * (best_x[p, k] - x[p, k])
                 + c_swarm * r2[p, k] * (best_x[g, k] - x[p, k]))
            v = min(max(v, -0.5 * span[k]), 0.5 * span[k])
            vel[p, k] = v
            x[p, k] = min(max(x[p, k] + v, lo[k]), hi[k])


@kernel
def _keep_better(x, cost, viol, best_x, best_c, best_v):
    """Each particle's best so far updated, in place, where its new ``cost`` is lower; returns
    the index of the swarm's best (the first of equal ones)."""
    g = 0
    for p in range(x.shape[0]):
        if cost[p] < best_c[p]:
            best_x[p], best_c[p], best_v[p] = x[p], cost[p], viol[p]
        if best_c[p] < best_c[g]:
            g = p
    return g


@kernel
def _score(samples, horizon, togo, violation, lo, hi, r, peers, separation, track, jerk, dur,
           ends, weights):
    """Cost (21) with penalties, and violation, per particle, from its first ``horizon``
    samples (of ``samples`` (P, >= T, D)) and their cost-to-go ``togo`` (P T + P: the
    samples', then the end points').

    Violation: ``violation`` (P,) (region or obstacles) plus how far samples lie outside the
    area shrunk by ``r``, plus how much closer than ``separation`` they come to the peers'
    positions at the same times (25), plus 1 for a particle with an unreachable point (whose
    cost-to-go is then the batch's largest finite one + 10 m). Cost: ``w_end`` cost-to-go at
    the end + ``w_path`` its mean over the samples (plus the distance to ``track`` (T, D) at
    each, unless it has no rows) + ``w_jerk`` integral of |j|^2 + ``w_time`` duration; ``INFEASIBLE`` + 10
    per metre of violation is added where the violation is not zero."""
    n, dim = samples.shape[0], samples.shape[2]
    w_end, w_path, w_jerk, w_time = weights[0], weights[1], weights[2], weights[3]
    path = togo[:n * horizon].copy().reshape(n, horizon)
    end = togo[n * horizon:].copy()
    viol = violation.copy()
    for p in range(n):
        for i in range(horizon):
            for d in range(dim):
                over = max(lo[d] + r - samples[p, i, d], samples[p, i, d] - hi[d] + r)
                if over > 0.0:
                    viol[p] += over
            for q in range(peers.shape[0]):
                gap = 0.0
                for d in range(dim):
                    gap += (samples[p, i, d] - peers[q, i, d]) ** 2
                gap = np.sqrt(gap)
                if gap < separation:
                    viol[p] += separation - gap
            if track.shape[0]:                       # follow a moving goal (a slot)
                off = 0.0
                for d in range(dim):
                    off += (samples[p, i, d] - track[i, d]) ** 2
                path[p, i] += np.sqrt(off)
    finite = np.isfinite(path)
    if not (finite.all() and np.isfinite(end).all()):   # unreachable points: a stand-in cost
        big = 10.0
        for p in range(n):
            for i in range(horizon):
                if finite[p, i]:
                    big = max(big, path[p, i] + 10.0)
        for p in range(n):
            unreachable = not np.isfinite(end[p])
            if unreachable:
                end[p] = big
            for i in range(horizon):
                if not finite[p, i]:
                    unreachable, path[p, i] = True, big
            if unreachable:
                viol[p] += 1.0
    cost = np.empty(n)
    for p in range(n):
        effort = 0.0
        for d in range(jerk.shape[1]):
            for k in range(jerk.shape[2]):
                effort += jerk[p, d, k] * jerk[p, d, k] * dur[p, d, k]
        cost[p] = (w_end * end[p] + w_path * path[p].mean() + w_jerk * effort + w_time * ends[p]
                   + (INFEASIBLE + 10.0 * viol[p] if viol[p] > 0.0 else 0.0))
    return cost, viol


@kernel
def _stop_points(p, v, a_max, j_max):
    """:meth:`TrajectoryPSO.stop_points` for ``p``, ``v`` (n, D), limits (D,)."""
    out = np.empty(p.shape)
    for i in range(p.shape[0]):
        for d in range(p.shape[1]):
            s, a, j = abs(v[i, d]), a_max[d], j_max[d]
            dist = s * np.sqrt(s / j) if s <= a * a / j else s * (s / a + a / j) / 2
            out[i, d] = p[i, d] + np.sign(v[i, d]) * dist
    return out


@kernel
def _region_excess(samples, horizon, stops, A, room_along, room_stop):
    """Per particle, the sum over checked points of how far each lies outside the region
    ``A x <= b`` (in units of ``A x``: m for unit normals): the slots around the first ``horizon`` samples, and the
    slots around the later (tail) samples and around the stop point ``stops`` (P, D). The
    slot offsets ``o`` enter as the room they leave on each face, ``b - A o``: ``room_along``
    (T, K, F) per horizon sample, ``room_stop`` (L, F) after it."""
    n, total, dim = samples.shape
    faces = A.shape[0]
    excess = np.zeros(n)
    side = np.empty(faces)
    for p in range(n):
        for i in range(total + 1):
            point = stops[p] if i == total else samples[p, i]
            for f in range(faces):
                side[f] = 0.0
                for d in range(dim):
                    side[f] += A[f, d] * point[d]
            room = room_along[i] if i < horizon else room_stop
            for k in range(room.shape[0]):
                worst = side[0] - room[k, 0]
                for f in range(1, faces):
                    worst = max(worst, side[f] - room[k, f])
                if worst > 0.0:
                    excess[p] += worst
    return excess
