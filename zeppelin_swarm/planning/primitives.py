"""Boundary-state-constrained, jerk-limited motion primitives (Section 4.2) solved by ruckig.

The paper builds these primitives offline with a BVP solver and a neural-network fit; ruckig
solves the same boundary value problem (any (p, v, a) to any terminal (p, v, a) under per-axis
v/a/j limits, axes time-synchronised) exactly and in microseconds. Its per-axis phase
profiles are merged into one list of pieces of constant jerk vector, which is the virtual
leader (18) with j_0 constant on each piece.
"""
import numpy as np
from ruckig import (ControlInterface, InputParameter, Result, Ruckig, RuckigError,
                    Synchronization, Trajectory)

from .compiled import kernel

__all__ = ['JerkTrajectory', 'PrimitiveGenerator', 'clamp_boundary_state', 'knot_states',
           'sample_pieces', 'sample_positions']

_REACHED = (Result.Working, Result.Finished)
_NONE = [0.0, 0.0]              # an empty brake or accel phase pair of ruckig's profiles


class JerkTrajectory:
    """Piecewise-constant-jerk trajectory: model (18) with j constant on each piece.

    Parameters
    ----------
    start : array_like, (3, D)
        Rows p (m), v (m/s), a (m/s^2) at t = 0 (local time), ENU.
    durations : array_like, (m,)
        Piece durations (s), >= 0.
    jerks : array_like, (m, D)
        Jerk (m/s^3) on each piece. After the last piece the jerk is zero (acceleration held).
    """

    def __init__(self, start, durations, jerks):
        self.start = np.array(start, float, ndmin=2)
        dim = self.start.shape[1]
        self.durations = np.asarray(durations, float).reshape(-1)
        self.jerks = np.asarray(jerks, float).reshape(-1, dim)
        # states at the piece boundaries, (3, m + 1, D): (18) integrated in closed form (the
        # expressions of knot_states, on pieces the axes share)
        d, j = self.durations[:, None], self.jerks
        self._knots = np.concatenate([[0.0], np.cumsum(self.durations)])
        st = np.empty((3, len(d) + 1, dim))
        st[:, 0] = self.start
        p, v, a = st
        np.cumsum(j * d, axis=0, out=a[1:])
        a[1:] += self.start[2]
        np.cumsum(a[:-1] * d + j * d ** 2 / 2, axis=0, out=v[1:])
        v[1:] += self.start[1]
        np.cumsum(v[:-1] * d + a[:-1] * d ** 2 / 2 + j * d ** 3 / 6, axis=0, out=p[1:])
        p[1:] += self.start[0]
        self._states = st
        self._jerks_after = np.vstack([j, np.zeros((1, dim))])            # zero after the end

    @classmethod
    def from_axes(cls, start, durations, jerks):
        """Merge independent per-axis pieces ``(D, K)`` into common pieces of a jerk vector."""
        durations, jerks = np.asarray(durations, float), np.asarray(jerks, float)
        ends = np.cumsum(durations, axis=1)
        knots = np.unique(np.concatenate([[0.0], ends.ravel()]))
        knots = knots[knots <= ends[:, -1].max() + 1e-12]
        merged = np.diff(knots)
        keep = merged > 1e-12
        mids = (knots[:-1] + knots[1:])[keep] / 2
        idx = (ends[:, None, :] <= mids[None, :, None]).sum(axis=2)   # (D, m)
        padded = np.concatenate([jerks, np.zeros((len(jerks), 1))], axis=1)
        return cls(start, merged[keep], np.take_along_axis(padded, idx, axis=1).T)

    @property
    def dimension(self):
        return self.start.shape[1]

    @property
    def duration(self):
        return float(self.durations.sum())

    @property
    def end(self):
        """(p, v, a) at the end, (3, D)."""
        return self._states[:, -1].copy()

    @property
    def segments(self):
        """List of ``(duration, jerk (D,))`` pieces, the ``JerkSegment`` list of the topics."""
        return [(float(d), j.copy()) for d, j in zip(self.durations, self.jerks)]

    def sample(self, t):
        """State at local times ``t`` (n,) -> ``(p, v, a, j)``, each (n, D).

        Before 0 the start state is returned; after :attr:`duration` the motion continues
        with zero jerk.
        """
        t = np.maximum(np.atleast_1d(np.asarray(t, float)), 0.0)
        k = np.searchsorted(self._knots[1:], t, side='right')             # piece of each t
        tau = (t - self._knots[k])[:, None]
        p0, v0, a0 = self._states[:, k]                                   # (n, D) each
        j = self._jerks_after[k]
        return (p0 + v0 * tau + a0 * tau ** 2 / 2 + j * tau ** 3 / 6,
                v0 + a0 * tau + j * tau ** 2 / 2, a0 + j * tau, j)

    def leader_state(self, t):
        """w(t) of (18): the blocks [p, v, a, j] concatenated, (4 D,)."""
        return np.concatenate([x[0] for x in self.sample([t])])

    def after(self, t):
        """The same motion from local time ``t`` on, as a new trajectory starting at 0."""
        t = min(max(float(t), 0.0), self.duration)
        p, v, a, _ = self.sample([t])
        ends = np.cumsum(self.durations)
        durations = np.minimum(self.durations, np.maximum(ends - t, 0.0))
        keep = durations > 1e-12
        return JerkTrajectory(np.vstack([p, v, a]), durations[keep], self.jerks[keep])


def knot_states(start, durations, jerks):
    """States at the piece boundaries of independent piecewise-constant-jerk axes.

    Parameters
    ----------
    start : ndarray, (..., 3, D)
        p, v, a at t = 0.
    durations, jerks : ndarray, (..., D, K)
        Pieces per axis.

    Returns
    -------
    knots : ndarray, (..., D, K + 1)
        Times of the boundaries (s).
    states : ndarray, (..., 3, D, K + 1)
        p, v, a at the boundaries (closed-form integration of (18), three cumulative sums).
    """
    d, j = durations, jerks
    p0, v0, a0 = (start[..., r, :, None] for r in range(3))
    zero = np.zeros(d.shape[:-1] + (1,))
    a = a0 + np.concatenate([zero, np.cumsum(j * d, axis=-1)], axis=-1)
    ak = a[..., :-1]
    v = v0 + np.concatenate([zero, np.cumsum(ak * d + j * d ** 2 / 2, axis=-1)], axis=-1)
    vk = v[..., :-1]
    p = p0 + np.concatenate([zero, np.cumsum(vk * d + ak * d ** 2 / 2 + j * d ** 3 / 6,
                                             axis=-1)], axis=-1)
    knots = np.concatenate([zero, np.cumsum(d, axis=-1)], axis=-1)
    return knots, np.stack([p, v, a], axis=-3)


def sample_pieces(knots, states, jerks, t):
    """Sample independent piecewise-constant-jerk axes at times ``t`` (T,).

    ``knots`` (..., D, K+1) and ``states`` (..., 3, D, K+1) from :func:`knot_states`,
    ``jerks`` (..., D, K). Returns p, v, a, j, each (..., D, T); zero jerk after the end.
    """
    t = np.maximum(t, 0.0)
    k = (knots[..., None, 1:] <= t[:, None]).sum(axis=-1)                      # (..., D, T)
    jp = np.concatenate([jerks, np.zeros(jerks.shape[:-1] + (1,))], axis=-1)
    j = np.take_along_axis(jp, k, axis=-1)
    tau = t - np.take_along_axis(knots, k, axis=-1)
    p0, v0, a0 = (np.take_along_axis(states[..., r, :, :], k, axis=-1) for r in range(3))
    return (p0 + v0 * tau + a0 * tau ** 2 / 2 + j * tau ** 3 / 6,
            v0 + a0 * tau + j * tau ** 2 / 2, a0 + j * tau, j)


def sample_positions(start, durations, jerks, t):
    """Positions of many piecewise-constant-jerk primitives at common times (compiled).

    With ``T_k`` the piece starts and ``dj_k = j_k - j_(k-1)`` the jerk steps (the jerk
    returns to zero at the end), integrating (18) three times gives
    ``p(t) = p0 + v0 t + a0 t^2 / 2 + sum_k dj_k max(0, t - T_k)^3 / 6``.

    Parameters
    ----------
    start : ndarray, (3, D)
        p, v, a at t = 0 shared by all primitives.
    durations, jerks : ndarray, (P, D, K)
        Pieces per primitive and axis (:meth:`PrimitiveGenerator.plan_batch`).
    t : ndarray, (T,) or (P, T)
        Times (s), >= 0: common to all primitives, or per primitive.

    Returns
    -------
    p : ndarray, (P, T, D)
    ends : ndarray, (P,)
        Duration of each primitive (its longest axis) (s).
    """
    durations = np.ascontiguousarray(durations, float)
    t = np.asarray(t, float)
    t = np.ascontiguousarray(np.broadcast_to(t, (len(durations), t.shape[-1])))
    return _truncated_powers(np.ascontiguousarray(start, float), durations,
                             np.ascontiguousarray(jerks, float), t)


@kernel
def _truncated_powers(start, durations, jerks, t):
    """:func:`sample_positions` for per-primitive times ``t`` (P, T), C-contiguous float64."""
    n, dim, pieces = durations.shape
    pos = np.empty((n, t.shape[1], dim))
    ends = np.zeros(n)
    knots, steps = np.empty(pieces + 1), np.empty(pieces + 1)
    for p in range(n):
        for d in range(dim):
            clock, jerk = 0.0, 0.0
            for k in range(pieces):
                knots[k] = clock
                steps[k] = jerks[p, d, k] - jerk
                jerk = jerks[p, d, k]
                clock += durations[p, d, k]
            knots[pieces], steps[pieces] = clock, -jerk
            ends[p] = max(ends[p], clock)
            p0, v0, a0 = start[0, d], start[1, d], start[2, d]
            for i in range(t.shape[1]):
                ti = t[p, i]
                cubes = 0.0
                for k in range(pieces + 1):
                    late = ti - knots[k]
                    if late <= 0.0:         # the knots ascend: none later has begun
                        break
                    cubes += steps[k] * late * late * late
                pos[p, i, d] = p0 + v0 * ti + a0 * ti * ti / 2.0 + cubes / 6.0
    return pos, ends


def clamp_boundary_state(v, a, v_max, a_max, j_max, terminal=True):
    """Clamp a boundary (v, a) per axis into the set a jerk-limited motion can pass through.

    ``|a| <= a_max``, ``a^2 / (2 j_max) <= v_max``, and the velocity before ``a`` was built up
    from zero at ``j_max`` (terminal state; for a start state: the velocity after ``a`` is
    brought back to zero), ``v -+ a |a| / (2 j_max)``, within ``[-v_max, v_max]``.

    Returns
    -------
    v, a : ndarray, (D,)
    changed : bool
    """
    v, a = np.asarray(v, float), np.asarray(a, float)
    if not a.any():                     # at rest in acceleration (the PSO's terminal states)
        v2 = np.minimum(np.maximum(v, -v_max), v_max)
        return v2, a, bool((v2 != v).any())
    a_lim = np.minimum(a_max, np.sqrt(2.0 * j_max * v_max))
    a2 = np.minimum(np.maximum(a, -a_lim), a_lim)
    shift = a2 * np.abs(a2) / (2.0 * j_max) * (1.0 if terminal else -1.0)
    v2 = np.minimum(np.maximum(v, np.maximum(-v_max, -v_max + shift)),
                    np.minimum(v_max, v_max + shift))
    return v2, a2, bool(np.any(v2 != v) or np.any(a2 != a))


class PrimitiveGenerator:
    """Jerk-limited boundary-value primitives under per-axis limits (constraints (23)).

    Built once for D axes (one ruckig instance and parameter set); :meth:`plan` solves one
    boundary value problem.

    Parameters
    ----------
    dimension : int
        D, 2 or 3.
    v_max, a_max, j_max : float or array_like (D,)
        Limits (m/s, m/s^2, m/s^3), symmetric.
    """

    def __init__(self, dimension, v_max, a_max, j_max):
        self.dimension = int(dimension)
        self.v_max, self.a_max, self.j_max = (np.broadcast_to(np.asarray(x, float), (dimension,)).copy()
                                              for x in (v_max, a_max, j_max))
        self._otg = Ruckig(self.dimension)
        self._inp = InputParameter(self.dimension)
        self._inp.max_velocity = self.v_max.tolist()
        self._inp.max_acceleration = self.a_max.tolist()
        self._inp.max_jerk = self.j_max.tolist()
        self._traj = Trajectory(self.dimension)
        self.clamped = 0            # how many boundary states had to be clamped so far
        self._start_key = self._start_clamped = None    # last start of plan_batch, clamped

    def clamp(self, v, a, terminal=True):
        """Terminal or start (v, a) clamped into the reachable set (see clamp_boundary_state)."""
        v, a, changed = clamp_boundary_state(v, a, self.v_max, self.a_max, self.j_max, terminal)
        self.clamped += changed
        return v, a

    def plan(self, start, target):
        """Time-optimal jerk-limited trajectory from ``start`` to ``target`` (rows p, v, a).

        Velocities and accelerations outside the limits are clamped first; never raises for
        finite input (if ruckig cannot reach the target it brakes to rest). Returns a
        :class:`JerkTrajectory`.
        """
        start, durations, jerks = self.plan_batch(start, np.asarray(target, float)[None])
        return JerkTrajectory.from_axes(start, durations[0], jerks[0])

    def brake(self, start):
        """Time-optimal jerk-limited stop from ``start`` (rows p, v, a): zero velocity and
        acceleration as soon as the limits allow (ruckig's velocity interface), every axis on
        its own (not time-synchronised: a slow axis stretched to a fast one's duration would
        travel farther than the per-axis stop distance the PSO checks,
        :meth:`~zeppelin_swarm.planning.pso.TrajectoryPSO.stop_points`); a
        :class:`JerkTrajectory` whose :attr:`~JerkTrajectory.end` is the rest point."""
        start = np.array(start, float)
        start[1], start[2] = self.clamp(start[1], start[2], terminal=False)
        inp, dim = self._inp, self.dimension
        inp.current_position, inp.current_velocity, inp.current_acceleration = start.tolist()
        inp.control_interface = ControlInterface.Velocity
        inp.synchronization = Synchronization.No
        inp.target_velocity = inp.target_acceleration = [0.0] * dim
        self._otg.calculate(inp, self._traj)
        prof = self._traj.profiles[0]
        durations = np.array([[p.brake.t + p.t + p.accel.t for p in prof]]).reshape(dim, -1)
        jerks = np.array([[p.brake.j + p.j + p.accel.j for p in prof]]).reshape(dim, -1)
        inp.control_interface = ControlInterface.Position
        inp.synchronization = Synchronization.Time
        return JerkTrajectory.from_axes(start, durations, jerks)

    def plan_batch(self, start, targets):
        """Primitives from one start to many targets, as per-axis pieces (the PSO's form).

        Parameters
        ----------
        start : array_like, (3, D)
            Rows p, v, a.
        targets : array_like, (P, 3, D)
            Terminal states.

        Returns
        -------
        start : ndarray, (3, D)
            The clamped start state.
        durations, jerks : ndarray, (P, D, 11)
            Per target and axis: ruckig's brake (2), seven phases and post (2) pieces.
        """
        start = np.array(start, float)
        targets = np.array(targets, float)
        key = start.tobytes()
        if key != self._start_key:      # the PSO plans many batches from one start
            self._start_key = key
            start[1], start[2] = self.clamp(start[1], start[2], terminal=False)
            self._start_clamped = start
        start = self._start_clamped.copy()
        vf, af, changed = clamp_boundary_state(targets[:, 1], targets[:, 2], self.v_max,
                                               self.a_max, self.j_max)
        self.clamped += int(changed)
        inp, otg, traj, dim = self._inp, self._otg, self._traj, self.dimension
        inp.current_position, inp.current_velocity, inp.current_acceleration = start.tolist()
        inp.control_interface = ControlInterface.Position
        rest = [0.0] * dim
        durations, jerks = [], []           # 11 pieces per target and axis, flat
        calculate = otg.calculate
        for pf, v, a in zip(targets[:, 0].tolist(), vf.tolist(), af.tolist()):
            inp.target_position, inp.target_velocity, inp.target_acceleration = pf, v, a
            try:
                ok = calculate(inp, traj) in _REACHED
            except RuckigError:          # rare numerical failures (e.g. |v_f| at the limit)
                ok = False
            if not ok:
                inp.control_interface = ControlInterface.Velocity       # brake to rest
                inp.target_velocity = inp.target_acceleration = rest
                calculate(inp, traj)
                inp.control_interface = ControlInterface.Position
            total = traj.duration
            for prof in traj.profiles[0]:
                t = prof.t
                if abs(sum(t) - total) < 1e-12:       # no brake or accel phase (the rule)
                    durations += _NONE + t + _NONE
                    jerks += _NONE + prof.j + _NONE
                else:
                    brake, accel = prof.brake, prof.accel
                    durations += brake.t + t + accel.t
                    jerks += brake.j + prof.j + accel.j
        shape = (len(targets), dim, 11)
        return (start, np.fromiter(durations, float, len(durations)).reshape(shape),
                np.fromiter(jerks, float, len(jerks)).reshape(shape))
