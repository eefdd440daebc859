"""Semi-global tuning of eps (Theorem 1 proves a small enough eps exists; this finds one).

The search is pure: it walks a logarithmic grid from the largest eps down and asks an
``evaluate(eps)`` callable (the simulator supplies one that flies the closed loop from every
corner of the initial set) whether eps works; the first eps that works is the answer, and on
request it is refined by bisection against the failing grid point above it.

What "works" means is defined here once (docs/consensus.md, "Converged and diverged"):

* **converged** (:func:`tail_verdict`): over the last ``tail`` seconds of the run every
  follower's error |e_i| stays below the tolerance, and it is not growing there: the largest
  |e_i| over the second half of the tail window is at most ``GROWTH`` times the largest over
  the first half (errors below ``tolerance * NOISE_FLOOR`` count as not growing);
* **diverged** (:class:`DivergenceWatch`): some |e_i(t)| exceeds
  ``D = divergence_factor * max(1, max_i |e_i(0)|)`` (the largest initial error over every
  follower and corner). Once past D the verdict cannot change, so the flight stops there;
* otherwise the run is **not converged** (``slow`` when the error was still shrinking,
  ``growing`` when it grew over the tail, ``bounded`` otherwise).

A flight is stopped early as converged only on a proof (:class:`LinearRegion`): with the
observer converged and no saturation active, the sampled closed loop is linear; when its state
lies in an invariant ellipsoid of that linear loop inside the region where neither saturation
can become active, and the ellipsoid's error bound (plus the discretisation floor) is below
``tolerance * NOISE_FLOOR``, the flight stays linear, its error stays below that bound and so
the converged criterion holds at the end of the stated duration.

The low-gain condition of the proof of Theorem 1 (``|B_i^T P_i x~_i|_inf <= delta_p`` once the
observer has converged, ``x~_i = x_i - Pi_i w``, ``delta_p = p - sup |Gamma_i w|_inf`` of
Assumption 4) is sufficient, not necessary, and the proof needs it only from some time T on;
:func:`low_gain_certificate` reports from what time on it holds in a run. It is reported,
not used to accept or reject an eps.

Length (~500 lines): the three verdicts (tail, divergence, the linear-region proof that stops
a flight early) and the grid search that applies them are one definition of what "works"
means; kept together so that the criteria and the search that uses them cannot drift apart.
"""
from dataclasses import dataclass, field
from itertools import product

import numpy as np
import scipy.linalg as sla

from ..errors import AssumptionError
from .steppers import law_gains, plant_transition

__all__ = ['GROWTH', 'NOISE_FLOOR', 'epsilon_grid', 'box_corners', 'Verdict', 'tail_verdict',
           'DivergenceWatch', 'LinearRegion', 'FlightWatch', 'low_gain_certificate', 'TuneStep',
           'TuneResult', 'search', 'no_eps_message']

#: Tail growth that counts as growing: max |e| over the tail's second half vs its first half.
GROWTH = 2.0
#: Errors below ``tolerance * NOISE_FLOOR`` are never called growing (numerical floor).
NOISE_FLOOR = 0.1


def epsilon_grid(largest=1.0, smallest=1e-3, per_decade=4):
    """Logarithmic grid of eps from ``largest`` down to ``smallest`` (both included)."""
    k = int(round(np.log10(largest / smallest) * per_decade))
    return tuple(float(e) for e in np.logspace(np.log10(largest), np.log10(smallest), k + 1))


def box_corners(center, half_width, max_corners, rng):
    """Corners of the box ``center +- half_width`` (componentwise).

    Parameters
    ----------
    center : (k,) array
    half_width : float or (k,) array
        Zero components do not multiply the corners.
    max_corners : int
        When the box has more corners, a random subset of this many (always including the two
        opposite corners ``center +- half_width``).
    rng : np.random.Generator

    Returns
    -------
    (K, k) array
    """
    center = np.asarray(center, float)
    half = np.broadcast_to(np.asarray(half_width, float), center.shape)
    free = np.flatnonzero(half > 0)
    if free.size == 0:
        return center[None, :].copy()
    if 2 ** free.size <= max_corners:
        signs = np.array(list(product((-1.0, 1.0), repeat=free.size)))
    else:
        signs = rng.choice((-1.0, 1.0), size=(max(max_corners - 2, 0), free.size))
        signs = np.vstack([np.ones(free.size), -np.ones(free.size), signs])[:max_corners]
    out = np.repeat(center[None, :], len(signs), axis=0)
    out[:, free] += signs * half[free]
    return out


@dataclass(frozen=True)
class Verdict:
    """How one run ended.

    Attributes
    ----------
    kind : str
        ``'converged'``, ``'diverged'``, ``'slow'`` (above the tolerance but still shrinking),
        ``'growing'`` (grew over the tail), ``'bounded'`` (neither) or ``'stopped'`` (ended by a
        caller's rule).
    reason : str
        One sentence of what was seen, with numbers.
    t : float
        Time (s) the verdict was reached (the end of the run, or of an early stop).
    follower : int or None
        Index (0-based, in the run) of the follower that decided it (the worst one).
    details : dict
        Numbers behind the reason (JSON-able).
    """
    kind: str
    reason: str
    t: float
    follower: int = None
    details: dict = field(default_factory=dict)

    @property
    def converged(self):
        return self.kind == 'converged'


def _window_max(t, error, lo, hi):
    sel = (t >= lo) & (t <= hi)
    return error[sel].max(axis=0) if sel.any() else np.full(error.shape[1], np.nan)


def tail_verdict(t, error, tail_max, tolerance, tail, growth=GROWTH):
    """The converged criterion on a run that reached its end.

    Parameters
    ----------
    t : (K,) array
        Sample times, s.
    error : (K, N) array
        |e_i| at the samples.
    tail_max : (N,) array
        max |e_i| over every step of the last ``tail`` seconds (the simulator's exact tail).
    tolerance : float
    tail : float
        s.
    growth : float
        See :data:`GROWTH`.

    Returns
    -------
    Verdict
        ``converged`` when every ``tail_max`` is finite and below the tolerance and no
        follower grows over the tail (the sampled max over the tail's second half at most
        ``growth`` times the max over its first half, or below ``tolerance * NOISE_FLOOR``).
        Otherwise ``growing``, ``slow`` (the worst follower's error over the tail is below
        half its max over the same-length window ending at half the run) or ``bounded``.
    """
    t = np.asarray(t, float)
    error = np.asarray(error, float).reshape(len(t), -1)
    tail_max = np.asarray(tail_max, float)
    t_end = float(t[-1])
    first = _window_max(t, error, t_end - tail, t_end - tail / 2)
    second = _window_max(t, error, t_end - tail / 2, t_end)
    with np.errstate(invalid='ignore'):
        grows = (second > growth * first) & (second > tolerance * NOISE_FLOOR)
    bad = ~np.isfinite(tail_max) | (tail_max >= tolerance) | grows
    if not bad.any():
        k = int(np.argmax(tail_max))
        return Verdict('converged', f'converged: tail error {tail_max[k]:.3g} (the largest) '
                       f'below {tolerance:g}, none growing over the last {tail:g} s',
                       t_end, k, dict(tail_error_max=float(tail_max[k])))
    score = np.where(np.isfinite(tail_max), tail_max, np.inf)
    k = int(np.argmax(np.where(bad, score, -1.0)))
    det = dict(tail_error_max=float(tail_max[k]) if np.isfinite(tail_max[k]) else None)
    if grows[k] and tail_max[k] < tolerance:
        return Verdict('growing', f'tail error {tail_max[k]:.3g} is below {tolerance:g} but grew '
                       f'{second[k] / first[k]:.3g}x over the last {tail:g} s', t_end, k, det)
    mid = _window_max(t, error, t_end / 2 - tail, t_end / 2)[k]
    det.update(error_at_half=float(mid), t_half=t_end / 2, t_end=t_end)
    if np.isfinite(tail_max[k]) and np.isfinite(mid) and tail_max[k] < 0.5 * mid:
        rate = np.log(mid / tail_max[k]) / (t_end / 2)           # 1/s, fitted exponential
        need = t_end + np.log(tail_max[k] / tolerance) / rate
        det.update(decay_rate=float(rate), t_to_tolerance=float(need))
        return Verdict('slow', f'tail error {tail_max[k]:.3g} >= tolerance {tolerance:g}, '
                       f'still shrinking (max |e| {mid:.3g} near t = {t_end / 2:.3g} s); at that '
                       f'rate it is below the tolerance near t = {need:.3g} s', t_end, k, det)
    if grows[k]:
        return Verdict('growing', f'tail error {tail_max[k]:.3g} >= tolerance {tolerance:g}, '
                       f'growing {second[k] / first[k]:.3g}x over the last {tail:g} s',
                       t_end, k, det)
    return Verdict('bounded', f'tail error {tail_max[k]:.3g} >= tolerance {tolerance:g}, not '
                   f'shrinking (max |e| {mid:.3g} near t = {t_end / 2:.3g} s)', t_end, k, det)


class DivergenceWatch:
    """The diverged criterion, checked while a run goes (a ``stop`` rule of the simulator).

    Parameters
    ----------
    initial_errors : array
        |e_i(0)| of every follower (every corner).
    factor : float
        ``D = factor * max(1, max |e_i(0)|)``.

    Calling it with ``(t, errors)`` returns ``'diverged'`` the first time some error exceeds
    ``D`` (and remembers which follower, when and how large in :attr:`verdict`), else None.
    """

    def __init__(self, initial_errors, factor):
        self.e0 = np.asarray(initial_errors, float).ravel()
        self.bound = float(factor) * max(1.0, float(np.max(self.e0)))
        self.verdict = None

    def __call__(self, t, errors, states=None):
        errors = np.asarray(errors, float)
        over = ~(errors <= self.bound)                  # NaN counts as over
        if not over.any():
            return None
        k = int(np.argmax(np.where(np.isfinite(errors), errors, np.inf)))
        e = float(errors[k])
        self.verdict = Verdict('diverged', f'|e| grew from {self.e0[k]:.3g} at t = 0 to '
                               f'{e:.3g} by t = {t:.3g} s, past the divergence bound '
                               f'{self.bound:.3g}', float(t), k,
                               dict(error=e, initial_error=float(self.e0[k]),
                                    bound=self.bound, t_diverged=float(t)))
        return 'diverged'


class LinearRegion:
    """Proof that a flight of one follower has converged: the unsaturated loop's invariant set.

    With the observer converged (``eta_i = w``) and neither saturation active, a step of the
    simulator (law (6), the actuator held over the step, plant (2) integrated exactly) is the
    linear map ``z+ = F z + F_w w`` on ``z = [x; s]``, with ``w+ = e^{S dt} w``. When F is
    Schur stable, ``z~ = z - T w`` with ``T e^{S dt} = F T + F_w`` (a Sylvester equation, the
    sampled regulator manifold) obeys ``z~+ = F z~``, and ``V = z~^T X z~`` with
    ``F^T X F - X = -I`` decreases. Along the leader's orbit the actuator ``s = e_j^T (z~ + T w)``
    and the command ``u = L (z~ + T w) + K_eta w`` stay inside p and r for every z~ of the
    ellipsoid ``V <= c`` (c from the row margins over the orbit), so a flight inside it never
    saturates again and its error ``e = C x~ + (C T_x + Q) w`` stays below
    ``|C| sqrt(V / lambda_min(X)) + floor``.

    Parameters
    ----------
    design : FollowerDesign
    dt : float
        Step, s.
    w_traj : (K, s) array
        The leader's states over the rest of the run (sampled; bounds get a 2 % margin).

    Attributes
    ----------
    ok : bool
        False when no certificate exists (F not Schur stable, e.g. ``dt >= 2 eps^2``, or no
        margin left along the orbit); then :meth:`converged` is always False.
    """

    def __init__(self, design, dt, w_traj):
        d = design
        n, q = d.n, d.q
        Kx, Keta, ks = law_gains(d)
        Ad, G0, G1, Gw = plant_transition(d.A, d.B, d.W, d.S, dt)
        G1 = G1 / dt
        F = np.block([[Ad - dt * G1 @ Kx, G0 - dt * ks * G1],
                      [-dt * Kx, (1 - dt * ks) * np.eye(q)]])
        Fw = np.vstack([dt * G1 @ Keta + Gw, dt * Keta])
        self.ok = bool(np.abs(np.linalg.eigvals(F)).max() < 1 - 1e-9)
        if not self.ok:
            return
        E = sla.expm(np.asarray(d.S, float) * dt)
        self.T = sla.solve_sylvester(-F, E, Fw)
        X = sla.solve_discrete_lyapunov(F.T, np.eye(n + q))
        X = 0.5 * (X + X.T)
        L = np.hstack([-Kx, -ks * np.eye(q)])
        w_traj = np.asarray(w_traj, float)
        rows = np.vstack([np.eye(n + q)[n:], L])                      # s_j and u_j
        lim = np.concatenate([np.full(q, d.p), np.full(q, d.r)])
        orbit = np.abs(w_traj @ np.vstack([self.T[n:], L @ self.T + Keta]).T).max(axis=0)
        margin = lim - 1.02 * orbit
        if np.any(margin <= 0):
            self.ok = False
            return
        Xinv = np.linalg.inv(X)
        self.c = float(np.min(margin ** 2 / np.einsum('ij,jk,ik->i', rows, Xinv, rows)))
        self.X = X
        C = np.asarray(d.C, float)
        self.err_gain = float(np.linalg.norm(C, 2) / np.sqrt(np.linalg.eigvalsh(X).min()))
        self.floor = 1.02 * float(np.linalg.norm(w_traj @ (C @ self.T[:n] + d.Q).T,
                                                 axis=1).max())
        self.n = n

    def converged(self, x, s, w, bound):
        """Whether each flight (rows of ``x`` (K, n), ``s`` (K, q), leader state ``w`` (s,)) is
        inside the invariant set with every future error below ``bound``."""
        if not self.ok:
            return np.zeros(len(x), bool)
        z = np.hstack([x, s]) - self.T @ w
        V = np.einsum('ki,ij,kj->k', z, self.X, z)
        return (V <= self.c / 4) & (self.err_gain * np.sqrt(V) + self.floor < bound)


class FlightWatch(DivergenceWatch):
    """The early-stop rule of a stacked run of K copies of an N-follower network: diverged as
    :class:`DivergenceWatch`; converged when, with the observer error below ``observer_tol``,
    every follower of every copy is inside its :class:`LinearRegion` with every future error
    below ``tolerance * NOISE_FLOOR`` (so :func:`tail_verdict` would say converged at the end).

    Parameters
    ----------
    initial_errors, factor
        As :class:`DivergenceWatch`.
    regions : sequence of LinearRegion
        One per follower of the base network.
    sizes : sequence of (n_i, q_i)
        Their state and channel counts.
    tolerance : float
    observer_tol : float
        Largest observer error max_i |eta_i - w| treated as converged (default 1e-9 x
        tolerance: its effect on the ellipsoid is then negligible against the c/4 margin).
    """

    def __init__(self, initial_errors, factor, regions, sizes, tolerance, observer_tol=None):
        super().__init__(initial_errors, factor)
        self.regions, self.tol = list(regions), float(tolerance)
        self.observer_tol = 1e-9 * tolerance if observer_tol is None else observer_tol
        nx = np.cumsum([0] + [n for n, _ in sizes])
        nq = np.cumsum([0] + [q for _, q in sizes])
        self.xs = [slice(a, b) for a, b in zip(nx[:-1], nx[1:])]
        self.qs = [slice(a, b) for a, b in zip(nq[:-1], nq[1:])]
        self.nx, self.nq = int(nx[-1]), int(nq[-1])
        self.usable = all(r.ok for r in self.regions)

    def __call__(self, t, errors, states=None):
        why = super().__call__(t, errors)
        if why or not self.usable or states is None:
            return why
        bound = self.tol * NOISE_FLOOR
        if not np.max(errors) < bound:
            return None
        x, s, obs_err, w = states()
        if not obs_err <= self.observer_tol:
            return None
        X, Sx = x.reshape(-1, self.nx), s.reshape(-1, self.nq)
        if all(r.converged(X[:, xs], Sx[:, qs], w, bound).all()
               for r, xs, qs in zip(self.regions, self.xs, self.qs)):
            k = int(np.argmax(errors))
            self.verdict = Verdict('converged', f'converged: at t = {t:.3g} s every flight is '
                                   'inside the invariant set of its unsaturated linear loop, so '
                                   f'every error stays below {bound:.3g} (largest now '
                                   f'{errors[k]:.3g}); stopped early', float(t), k,
                                   dict(stopped_early=True, error_now=float(errors[k])))
            return 'converged'
        return None


def low_gain_certificate(t, BtPx, observer_error, delta_p, tolerance):
    """From what time on the proof's low-gain condition holds in a run (a certificate).

    The condition, for one follower: the observer has converged (``max_i |eta_i - w| <
    tolerance``) and ``|B^T P x~(t)|_inf <= delta_p``. Theorem 1's proof needs it from some time
    T on, not from the moment the observer converges.

    Parameters
    ----------
    t : (K,) array
        Sample times, s.
    BtPx : (K, q) array
        ``B_i^T P_i(eps) x~_i`` at the samples.
    observer_error : (K,) array
    delta_p : float
        ``p - sup |Gamma_i w|_inf`` (Assumption 4).
    tolerance : float

    Returns
    -------
    dict
        ``holds`` (it holds at the last sample and after some time), ``t_from`` (s, the first
        sample from which it holds to the end, or None), ``t_observer`` (s, from when the
        observer stays converged, or None) and ``excess_last`` (max over the samples since
        the observer converged of ``|B^T P x~|_inf - delta_p``, > 0 when it was violated then).
    """
    t = np.asarray(t, float)
    mag = np.abs(np.asarray(BtPx, float).reshape(len(t), -1)).max(axis=1)
    obs_ok = np.asarray(observer_error) < tolerance
    ok = obs_ok & (mag <= delta_p)

    def held_from(mask):
        bad = np.flatnonzero(~mask)
        if bad.size == 0:
            return float(t[0])
        return None if bad[-1] == len(t) - 1 else float(t[bad[-1] + 1])

    t_obs = held_from(obs_ok)
    since = mag[t >= t_obs] if t_obs is not None else mag[-1:]
    return dict(holds=bool(ok[-1]) and held_from(ok) is not None, t_from=held_from(ok),
                t_observer=t_obs, excess_last=float(since.max() - delta_p))


@dataclass
class TuneStep:
    """One eps tried.

    ``ok``: every corner converged; ``reason``: what was seen (the worst flight);
    ``verdict``: its :class:`Verdict`; ``certificate``: :func:`low_gain_certificate` of the
    worst follower (latest ``t_from``) when it converged; ``seconds``: wall time of the
    evaluation; ``refine``: a bisection point between grid points.
    """
    eps: float
    ok: bool
    reason: str = ''
    details: dict = field(default_factory=dict)
    verdict: Verdict = None
    certificate: dict = None
    seconds: float = 0.0
    refine: bool = False


@dataclass
class TuneResult:
    """The search: every step tried (in order) and the eps chosen."""
    eps: float
    steps: list
    design: object = None

    @property
    def chosen(self):
        """The step of the chosen eps."""
        return next(s for s in self.steps if s.ok and s.eps == self.eps)

    @property
    def rejected_larger(self):
        """The failing step with the smallest eps above the chosen one, or None."""
        above = [s for s in self.steps if not s.ok and s.eps > self.eps]
        return min(above, key=lambda s: s.eps) if above else None


def search(grid, evaluate, refine=False, rtol=0.05):
    """The largest eps of ``grid`` for which ``evaluate(eps)`` returns an ok :class:`TuneStep`.

    Parameters
    ----------
    grid : sequence of float
        Tried from the largest down; the first ok one is chosen.
    evaluate : callable
        ``evaluate(eps) -> TuneStep``.
    refine : bool
        Then bisect (geometric mean) between the chosen grid point and the failing grid
        point above it until ``hi / lo - 1 <= rtol``; the chosen eps is the largest ok point.
    rtol : float
        Relative precision of the refined eps (the true boundary, assumed a single crossing
        between the two grid points, is within a factor ``1 + rtol`` above the result).

    Raises
    ------
    AssumptionError
        No eps on the grid works (:func:`no_eps_message`: what was seen, what would help).
    """
    steps, above = [], None
    for eps in sorted(grid, reverse=True):
        step = evaluate(eps)
        steps.append(step)
        if not step.ok:
            above = step
            continue
        best = step
        if refine and above is not None:
            lo, hi = step.eps, above.eps
            while hi / lo - 1 > rtol:
                probe = evaluate(float(np.sqrt(lo * hi)))
                probe.refine = True
                steps.append(probe)
                if probe.ok:
                    lo, best = probe.eps, probe
                else:
                    hi = probe.eps
        return TuneResult(eps=best.eps, steps=steps, design=best.details.get('design'))
    raise AssumptionError(no_eps_message(grid, steps))


def no_eps_message(grid, steps):
    """Why no eps worked and what would help, each backed by what the runs saw."""
    last = min(steps, key=lambda s: s.eps)
    v = last.verdict
    head = (f'epsilon: auto found no eps on the grid ({max(grid):g} down to {min(grid):g}) for '
            f'which every corner of the initial set converges; at eps = {last.eps:g}: '
            f'{last.reason}')
    if v is None:
        return head
    help_ = []
    if v.kind == 'diverged':
        div = sorted([s for s in steps if s.verdict is not None and s.verdict.kind == 'diverged'],
                     key=lambda s: -s.eps)
        later = [s.verdict.t for s in div]
        if len(div) >= 2 and later[-1] > later[0]:
            help_.append(f'a smaller grid floor (control.epsilon_grid): divergence came later as '
                         f'eps shrank (t = {later[0]:.3g} s at eps = {div[0].eps:g}, '
                         f'{later[-1]:.3g} s at eps = {div[-1].eps:g})')
        else:
            help_.append('a smaller grid floor (control.epsilon_grid): every eps tried diverged, '
                         'and Theorem 1 needs eps small enough for the initial set')
        help_.append('a smaller initial set (control.initial_set) or starts nearer the leader')
    elif v.kind == 'slow':
        help_.append(f'a longer sim.duration: the error was still shrinking '
                     f'({v.details["error_at_half"]:.3g} near t = {v.details["t_half"]:.3g} s, '
                     f'{v.details["tail_error_max"]:.3g} at the end; below the tolerance near '
                     f't = {v.details["t_to_tolerance"]:.3g} s at that rate)')
    else:
        help_.append('neither a smaller eps nor a longer run is indicated by this run (the '
                     'error neither diverged nor shrank); check the Assumption 4 margins and the '
                     'dt < 2 eps^2 warning')
    return head + '; what would help: ' + '; '.join(help_)
