"""In-process consensus study (Sections 2-3): leader (1), observer (5), law (6), followers (2).

A ``kind: consensus`` scenario (parsed by :mod:`zeppelin_swarm.scenario.consensus`) is
designed by :func:`designed` (every assumption checked, epsilon searched when ``auto``) and run by
:func:`simulate`, vectorised over followers with the stacked steppers of
:mod:`zeppelin_swarm.core.steppers` -- the same matrices the follower node uses.

Length (~520 lines): :func:`simulate` is one vectorised loop (~210 lines: the block plan, the
observer network, the follower blocks, recording and the early stop share its buffers), and
:func:`tune` beside it flies that loop from every corner of the initial set; the rules of the
search are :mod:`zeppelin_swarm.core.tuning`'s, only the flying is here.
"""
import time
from dataclasses import dataclass

from scipy.linalg import block_diag

import numpy as np

from ..agent.design import Design, design, leader_trajectory
from ..core import tuning
from ..core.graph import Graph, observer_abscissa
from ..core.steppers import (FollowerBlock, NetworkObserver, StackedLaw, StackedObserver,
                             StackedPlant)
from ..errors import AssumptionError
from ..scenario.consensus import FollowerSpec, Scenario

__all__ = ['SimResult', 'designed', 'simulate', 'reference_steps', 'metrics', 'replicate',
           'initial_corners', 'flight_watch', 'tune', 'tune_report', 'certificate_text']


def designed(scenario, eps=None):
    """The scenario's :class:`~zeppelin_swarm.agent.design.Design` at ``eps`` (default: the
    scenario's epsilon), or at the one :func:`tune` chooses when that is ``'auto'``."""
    eps = scenario.epsilon if eps is None else eps
    if eps == 'auto':
        return tune(scenario).design
    return design(scenario, eps)


# -- simulation --------------------------------------------------------------------------------
@dataclass(eq=False)
class SimResult:
    """Recorded run: samples every ``record_dt`` plus per-step metrics.

    Arrays: ``t`` (K,), ``error`` (K, N) |e_i|, ``actuator`` (K, q) sigma_p(s), ``rate``
    (K, q) ds/dt, ``observer_error`` (K,) max_i |eta_i - w|; ``per_follower`` a list of metric
    dicts, ``channels`` the actuator channel slice of every follower.
    """
    design: Design
    t: np.ndarray
    error: np.ndarray
    actuator: np.ndarray
    rate: np.ndarray
    observer_error: np.ndarray
    per_follower: list
    channels: list
    converged: bool
    verdict: object = None        # tuning.Verdict: why converged is what it is
    t_end: float = None           # s: where the run ended (< duration when stopped)
    stopped: str = None           # the reason ``stop`` gave, when it ended the run early
    x: np.ndarray = None
    s: np.ndarray = None
    x_tilde: np.ndarray = None


def _offsets(sizes):
    edges = np.concatenate([[0], np.cumsum(sizes)])
    return [slice(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:])]


def _design_key(d):
    mats = (d.A, d.B, d.C, d.W, d.P, d.Pi, d.Gamma)
    return tuple(np.asarray(m).tobytes() + bytes(str(np.shape(m)), 'ascii') for m in mats) + (
        float(d.p), float(d.r), float(d.eps))


def _block_plan(designs, merge_states=64):
    """Followers grouped for :class:`~zeppelin_swarm.core.steppers.FollowerBlock`.

    Followers of one design form a block of rows; one-of-a-kind followers sit side by side in
    one-row blocks of at most ``merge_states`` states. Returns ``(members, row_designs, rows)``
    per block, ``members`` the follower indices in row-major order.
    """
    groups = {}
    for k, d in enumerate(designs):
        groups.setdefault(_design_key(d), []).append(k)
    plan = [(idx, [designs[idx[0]]], len(idx)) for idx in groups.values() if len(idx) > 1]
    row = []
    for k in [idx[0] for idx in groups.values() if len(idx) == 1] + [None]:
        if row and (k is None or sum(designs[j].n for j in row) + designs[k].n > merge_states):
            plan.append((row, [designs[j] for j in row], 1))
            row = []
        if k is not None:
            row.append(k)
    return plan


@dataclass(eq=False)
class _BlockRun:
    """One FollowerBlock with its chunk buffers and where its members sit in the stacked run
    (block order: the blocks' members one after the other, see :func:`_block_plan`)."""
    blk: FollowerBlock
    members: slice                # block-order positions of the members (column-major)
    x_pos: slice                  # block-order positions of their stacked x
    q_pos: slice                  # block-order positions of their stacked channels
    Z: np.ndarray                 # (chunk + 1, n + 2q, cols) column states [x; v; s]
    U: np.ndarray                 # (chunk, q, cols) commands before sigma_r
    CT: np.ndarray                # block-diagonal C of a column
    Qs: np.ndarray                # Q of every member of a column, stacked
    m_starts: np.ndarray          # where each member's output starts in a column
    q_starts: np.ndarray          # where each member's channels start in a column

    def per_member(self, ufunc, a, starts=None):
        """``ufunc`` reduced over each member's rows: (T, k, cols) -> (T, members)."""
        starts = self.q_starts if starts is None else starts
        red = (ufunc.reduce(a, axis=1, keepdims=True) if len(starts) == 1
               else ufunc.reduceat(a, starts, axis=1))
        return red.reshape(len(a), -1)

    def errors(self, X, W):
        """|e_i| = |C_i x_i + Q w| of every member, (T, members), from X (T, n, cols), W (T, s)."""
        e = self.CT @ X + (W @ self.Qs.T)[:, :, None]
        return np.sqrt(self.per_member(np.add, e * e, self.m_starts))

    @staticmethod
    def stacked(a):
        """(T, k, cols) column quantities -> (T, cols k), each follower's entries together."""
        return a.transpose(0, 2, 1).reshape(len(a), -1)


def simulate(des, x0=None, s0=None, eta0=None, chunk=None, keep_states=False, stop=None):
    """Run the closed loop (1), (2), (5), (6) of ``des`` (a :class:`Design`) for the duration.

    The followers are stepped in blocks of one design
    (:class:`~zeppelin_swarm.core.steppers.FollowerBlock`), the observers and the leader as one
    linear map (:class:`~zeppelin_swarm.core.steppers.NetworkObserver`); states are written
    into chunk buffers in place and the per-step metrics computed once per chunk.

    Parameters
    ----------
    des : Design
    x0, s0 : stacked (n total,), (q total,) arrays, optional
        Initial plant and actuator states (default: the scenario's).
    eta0 : (N, s) array, optional
    chunk : int, optional
        Steps between metric updates (memory is O(chunk x states)); default: about 1 MB of
        states, between 16 and 256 steps.
    keep_states : bool
        Also record x, s and x_tilde = x - Pi w at the sample times (for V of the proof).
    stop : callable, optional
        ``stop(t, errors, states)`` is called at the end of every chunk with the time t (s),
        |e_i(t)| of every follower ((N,) array, id order) and a callable returning
        ``(x, s, observer_error, w)`` now (stacked, id order); a true return value (a short
        reason, e.g. ``'diverged'``) ends the run there (``SimResult.stopped``, ``t_end``).

    When the scenario is ``copies`` copies of a base network (:func:`replicate`), the observer
    network (5), which does not depend on the followers' states, runs once for the base network
    and its estimates are copied to every copy once per chunk.

    Returns
    -------
    SimResult
    """
    sc, fd = des.scenario, des.followers
    dt, N, s_dim = sc.dt, sc.N, sc.S.shape[0]
    steps = int(round(sc.duration / dt))
    every = max(1, int(round(sc.record_dt / dt)))
    xs, qs = _offsets([d.n for d in fd]), _offsets([d.q for d in fd])
    x = np.concatenate([f.x0 for f in sc.followers]) if x0 is None else np.array(x0, float)
    s = np.concatenate([f.s0 for f in sc.followers]) if s0 is None else np.array(s0, float)
    eta = (np.array([f.eta0 for f in sc.followers]) if eta0 is None
           else np.array(eta0, float).reshape(N, s_dim))
    plan = _block_plan(fd)
    order = np.concatenate([members for members, _, _ in plan])
    x_order = np.concatenate([np.arange(xs[k].start, xs[k].stop) for k in order])
    q_order = np.concatenate([np.arange(qs[k].start, qs[k].stop) for k in order])
    K = sc.copies if sc.base_graph is not None else 1
    if K > 1:                       # one observer network for all copies (same graph, eta0)
        Nb = N // K
        obs = NetworkObserver(sc.S, des.mu, dt, sc.base_graph)
        rowmap = np.r_[order % Nb, Nb]
    else:
        obs = NetworkObserver(sc.S, des.mu, dt, sc.graph, order)
    if chunk is None:
        floats = (N + 1) * s_dim + x.size + 3 * s.size
        chunk = int(np.clip(2 ** 17 // floats, 16, 256))

    H = np.empty((chunk + 1, N + 1, s_dim))     # estimates (block order), the leader last
    H[0, :N], H[0, N] = eta[order], sc.w0
    Hb = H if K == 1 else np.empty((chunk + 1, Nb + 1, s_dim))      # the observer's rows
    if K > 1:
        Hb[0, :Nb], Hb[0, Nb] = eta[:Nb], sc.w0
    runs, jobs = [], [[] for _ in range(chunk)]
    first = xfirst = qfirst = 0
    for members, row_designs, cols in plan:
        blk = FollowerBlock(row_designs, dt, cols)
        k = len(members)
        pos = slice(first, first + k)
        xpos = slice(xfirst, xfirst + cols * blk.n)
        qpos = slice(qfirst, qfirst + cols * blk.q)
        Z = np.empty((chunk + 1, blk.height, cols))
        Z[0] = blk.initial(x[x_order[xpos]].reshape(cols, -1).T,
                           s[q_order[qpos]].reshape(cols, -1).T)
        U = np.empty((chunk, blk.q, cols))
        run = _BlockRun(blk, pos, xpos, qpos, Z, U, block_diag(*[d.C for d in row_designs]),
                        np.vstack([sc.Q] * len(row_designs)),
                        np.cumsum([0] + [d.C.shape[0] for d in row_designs[:-1]]),
                        np.cumsum([0] + [d.q for d in row_designs[:-1]]))
        runs.append(run)
        for j in range(chunk):
            # (s, cols) for followers of one design; (k s, 1) for k followers in one column
            eta_j = H[j, pos].T if cols > 1 else H[j, pos].reshape(-1, 1)
            jobs[j].append((blk.advance, blk.bind(Z[j], eta_j, Z[j + 1], U[j], H[j, N])))
        first, xfirst, qfirst = first + k, xfirst + cols * blk.n, qfirst + cols * blk.q
    obs_jobs = [(H[j], H[j + 1]) if K == 1 else (Hb[j], Hb[j + 1]) for j in range(chunk)]

    def follower_order(a, where):                  # block order -> follower order (last axis)
        if np.array_equal(where, np.arange(where.size)):
            return a
        return a.take(np.argsort(where), axis=-1)

    n_rec = steps // every + 1
    rec = dict(t=np.empty(n_rec), error=np.empty((n_rec, N)), actuator=np.empty((n_rec, s.size)),
               rate=np.zeros((n_rec, s.size)), observer_error=np.empty(n_rec))
    if keep_states:
        rec.update(x=np.empty((n_rec, x.size)), s=np.empty((n_rec, s.size)))
        w_rec = np.empty((n_rec, s_dim))
    tail_start = steps - int(round(sc.tail / dt))
    tail_max, final = np.zeros(N), np.zeros(N)          # per follower in block order
    psat_count, rsat_count = np.zeros(N), np.zeros(N)
    max_act, max_rate = np.zeros(N), np.zeros(N)

    def record(k0, j0, j1):
        """Samples among the states ``k0 + j0, k0 + j0 + every, ... <= k0 + j1`` of the chunk
        (``j0 >= 1``: the rate is that of the step before)."""
        js = slice(j0, j1 + 1, every)
        ri = slice((k0 + j0) // every, (k0 + j1) // every + 1)
        W = H[js, N]
        rec['t'][ri] = (k0 + np.arange(j0, j1 + 1, every)) * dt
        e = H[js, :N] - W[:, None, :]
        rec['observer_error'][ri] = np.sqrt(np.einsum('tij,tij->ti', e, e)).max(axis=1)
        for r in runs:
            b, Zj = r.blk, r.Z[js]
            rec['error'][ri, r.members] = r.errors(Zj[:, b.x], W)
            rec['actuator'][ri, r.q_pos] = r.stacked(Zj[:, b.v])
            if j0 > 0:
                rec['rate'][ri, r.q_pos] = r.stacked(np.clip(r.U[j0 - 1:j1:every],
                                                             -b.r[:, None], b.r[:, None]))
            if keep_states:
                rec['x'][ri, r.x_pos] = r.stacked(Zj[:, b.x])
                rec['s'][ri, r.q_pos] = r.stacked(Zj[:, b.s])
        if keep_states:
            w_rec[ri] = W

    def flush(k0, T):
        """Metrics of steps k0..k0+T-1 and the samples among states k0+1..k0+T."""
        W = H[:T, N]
        lo = max(0, tail_start - k0)
        for r in runs:
            b, Zs, U, m = r.blk, r.Z[:T], r.U[:T], r.members
            if lo < T:
                np.maximum(tail_max[m], r.errors(Zs[lo:, b.x], W[lo:]).max(axis=0),
                           out=tail_max[m])
            psat_count[m] += r.per_member(np.logical_or,
                                          np.abs(Zs[:, b.s]) > b.p[:, None]).sum(axis=0)
            rsat_count[m] += r.per_member(np.logical_or, np.abs(U) > b.r[:, None]).sum(axis=0)
            np.maximum(max_act[m], r.per_member(np.maximum, np.abs(Zs[:, b.v])).max(axis=0),
                       out=max_act[m])
            np.maximum(max_rate[m], r.per_member(
                np.maximum, np.minimum(np.abs(U), b.r[:, None])).max(axis=0), out=max_rate[m])
        j0 = (-k0) % every or every
        if j0 <= T:
            record(k0, j0, j0 + (T - j0) // every * every)

    def states(j):
        """x, s (follower order), max_i |eta_i - w| and w at state j of the chunk."""
        xb, sb = np.empty(x.size), np.empty(s.size)
        for r in runs:
            xb[x_order[r.x_pos]] = r.stacked(r.Z[j:j + 1, r.blk.x])[0]
            sb[q_order[r.q_pos]] = r.stacked(r.Z[j:j + 1, r.blk.s])[0]
        e = H[j, :N] - H[j, N]
        return xb, sb, float(np.sqrt((e * e).sum(axis=1)).max()), H[j, N].copy()

    record(0, 0, 0)
    k0 = T = 0
    stopped = None
    while k0 < steps:
        if k0:
            H[0] = H[T]
            if K > 1:
                Hb[0] = Hb[T]
            for r in runs:
                r.Z[0] = r.Z[T]
        T = min(chunk, steps - k0)
        for j in range(T):                     # the observer does not depend on the followers
            obs.step(*obs_jobs[j])
        if K > 1:
            np.take(Hb[:T + 1], rowmap, axis=1, out=H[:T + 1])
        for j in range(T):
            for step, args in jobs[j]:
                step(*args)
        flush(k0, T)
        k0 += T
        if stop is not None and k0 < steps:
            for r in runs:
                final[r.members] = r.errors(r.Z[T:T + 1, r.blk.x], H[T:T + 1, N])[0]
            stopped = stop(k0 * dt, follower_order(final, order), lambda: states(T)) or None
            if stopped:
                break
    for r in runs:
        final[r.members] = r.errors(r.Z[T:T + 1, r.blk.x], H[T:T + 1, N])[0]
    np.maximum(tail_max, final, out=tail_max)
    done = k0
    n_done = done // every + 1
    for key in rec:
        rec[key] = rec[key][:n_done]
    if keep_states:
        w_rec = w_rec[:n_done]

    for key in ('error',):
        rec[key] = follower_order(rec[key], order)
    for key in ('actuator', 'rate', 's') if keep_states else ('actuator', 'rate'):
        rec[key] = follower_order(rec[key], q_order)
    if keep_states:
        rec['x'] = follower_order(rec['x'], x_order)
        rec['x_tilde'] = rec['x'] - w_rec @ np.vstack([d.Pi for d in fd]).T
    tail_max, final, psat_count, rsat_count, max_act, max_rate = (
        follower_order(a, order) for a in (tail_max, final, psat_count, rsat_count, max_act,
                                            max_rate))

    per = [dict(id=d.id, tail_error_max=float(tail_max[k]), final_error=float(final[k]),
                position_saturation_fraction=float(psat_count[k] / done),
                rate_saturation_fraction=float(rsat_count[k] / done),
                max_abs_actuator=float(max_act[k]), max_abs_rate=float(max_rate[k]))
           for k, d in enumerate(fd)]
    if stopped:         # the rule's own verdict when it has one (FlightWatch: diverged, converged)
        verdict = getattr(stop, 'verdict', None) or tuning.Verdict('stopped', stopped, done * dt)
    else:
        verdict = tuning.tail_verdict(rec['t'], rec['error'], tail_max, sc.tolerance, sc.tail)
    return SimResult(design=des, per_follower=per, channels=qs, converged=verdict.converged,
                     verdict=verdict, t_end=done * dt, stopped=stopped, **rec)


def reference_steps(des):
    """The closed loop stepped with the unfused stacked steppers (:class:`~zeppelin_swarm.core.
    steppers.StackedLaw`, ``StackedPlant``, ``StackedObserver``): the simulator before its
    steps were fused, kept as the reference :func:`simulate` is tested and benchmarked against.

    Yields
    ------
    x : (n total,), s : (q total,), eta : (N, s), w : (s,) arrays
        The states from the scenario's initial state on, one step apart, without end.
    """
    sc, fd = des.scenario, des.followers
    law, plant = StackedLaw(fd), StackedPlant(fd, sc.dt)
    obs = StackedObserver(sc.S, des.mu, sc.dt, sc.graph)
    x = np.concatenate([f.x0 for f in sc.followers])
    s = np.concatenate([f.s0 for f in sc.followers])
    eta, w = np.array([f.eta0 for f in sc.followers]), sc.w0
    while True:
        yield x, s, eta, w
        u = law.command(x, s, eta)
        x, s = plant.step(x, s, u, w)
        eta, w = obs.step(eta, w), obs.single.E @ w


# -- semi-global tuning ------------------------------------------------------------------------
def replicate(scenario, x0s, s0s):
    """K disjoint copies of the scenario's network, copy c starting from ``x0s[c], s0s[c]``.

    The copies share the leader and start from the scenario's observer states, so one stacked
    run simulates every corner of the initial set at once (follower ``i`` of copy ``c`` gets id
    ``c N + i``) and :func:`simulate` runs the observer network once for all of them.
    """
    sc, N = scenario, scenario.N
    followers, edges = [], []
    xo = _offsets([f.A.shape[0] for f in sc.followers])
    so = _offsets([f.B.shape[1] for f in sc.followers])
    for c, (x0, s0) in enumerate(zip(x0s, s0s)):
        for f, xsl, ssl in zip(sc.followers, xo, so):
            followers.append(FollowerSpec(**{**f.__dict__, 'id': c * N + f.id,
                                             'x0': x0[xsl], 's0': s0[ssl]}))
        edges += [(j + c * N if j else 0, i + c * N) for j, i in sc.graph.edges]
    return Scenario(**{**sc.__dict__, 'followers': tuple(followers),
                       'graph': Graph(edges, len(followers)), 'copies': len(x0s),
                       'base_graph': sc.graph})


def initial_corners(scenario):
    """The corners of ``control.initial_set`` around the scenario's x0, s0: ``(x0s, s0s)``,
    (K, n total) and (K, q total) (just the scenario's start without an initial set)."""
    sc = scenario
    box = sc.initial_set or dict(x=0.0, s=0.0, max_corners=1, seed=0)
    rng = np.random.default_rng(box['seed'])
    x0 = np.concatenate([f.x0 for f in sc.followers])
    s0 = np.concatenate([f.s0 for f in sc.followers])
    half = np.concatenate([np.full(x0.size, box['x']), np.full(s0.size, box['s'])])
    corners = tuning.box_corners(np.concatenate([x0, s0]), half, box['max_corners'], rng)
    return corners[:, :x0.size], corners[:, x0.size:]


def flight_watch(des):
    """The early-stop rule (:class:`~zeppelin_swarm.core.tuning.FlightWatch`: diverged, or
    converged by proof) for a run of ``des``, whose scenario may be :func:`replicate` copies."""
    sc = des.scenario
    base = des.followers[:sc.N // (sc.copies if sc.base_graph is not None else 1)]
    e0 = [np.linalg.norm(f.C @ f.x0 + sc.Q @ sc.w0) for f in sc.followers]
    w_traj = leader_trajectory(sc)
    return tuning.FlightWatch(e0, sc.divergence_factor,
                              [tuning.LinearRegion(d, sc.dt, w_traj) for d in base],
                              [(d.n, d.q) for d in base], sc.tolerance)


def tune(scenario, grid=None, refine=None, rtol=None):
    """``control: {epsilon: auto}``: the largest eps of the grid for which the closed loop
    converges from every corner of the initial set (:func:`~zeppelin_swarm.core.tuning.
    tail_verdict`; a flight past the divergence bound stops there,
    :class:`~zeppelin_swarm.core.tuning.DivergenceWatch`), refined by bisection when
    ``control.epsilon_refine`` (or ``refine``) is true.

    Every eps tried carries, when it converged, the low-gain certificate of the proof
    (:func:`~zeppelin_swarm.core.tuning.low_gain_certificate`) of its worst follower and
    corner: whether ``|B_i^T P_i x~_i| <= delta_p`` holds with the observer converged, and from
    what time on. It is reported, not used to accept or reject.

    Returns
    -------
    zeppelin_swarm.core.tuning.TuneResult
        ``.design`` is the :class:`Design` of the scenario at the chosen eps.
    """
    sc = scenario
    grid = grid or sc.epsilon_grid or tuning.epsilon_grid()
    refine = sc.epsilon_refine if refine is None else refine
    x0s, s0s = initial_corners(sc)
    big = replicate(sc, x0s, s0s)
    N = sc.N

    def who(k):
        return f'follower {k % N + 1} from corner {k // N}'

    def evaluate(eps):
        t0 = time.perf_counter()
        des = design(big, eps)
        watch = flight_watch(des)
        res = simulate(des, keep_states=True, stop=watch)
        v = watch.verdict if res.stopped else res.verdict
        tails = np.array([f['tail_error_max'] for f in res.per_follower])
        info = dict(verdict=v.kind, t_end=res.t_end, corners=len(x0s),
                    tail_error_max=(float(tails[v.follower]) if res.stopped is None
                                    and np.isfinite(tails[v.follower]) else None),
                    **{k: val for k, val in v.details.items()
                       if k not in ('tail_error_max', 't_end')})
        cert = None
        if v.converged:
            xs = _offsets([d.n for d in des.followers])
            certs = [tuning.low_gain_certificate(res.t, res.x_tilde[:, sl] @ (d.B.T @ d.P).T,
                                                 res.observer_error, m[0], sc.tolerance)
                     for d, sl, m in zip(des.followers, xs, des.margins)]
            k = max(range(len(certs)), key=lambda j: (not certs[j]['holds'],
                                                     certs[j]['t_from'] or 0.0))
            cert = dict(certs[k], follower=k % N + 1, corner=k // N,
                        delta_p=float(des.margins[k][0]), t_end=res.t_end,
                        stopped_early=res.stopped is not None)
            info['design'] = design(sc, eps)
        return tuning.TuneStep(eps, v.converged, f'{who(v.follower)}: {v.reason}', info, v,
                               cert, time.perf_counter() - t0)

    try:
        return tuning.search(grid, evaluate, refine=refine,
                             rtol=sc.epsilon_rtol if rtol is None else rtol)
    except AssumptionError as exc:                 # name the file and the key it concerns
        raise AssumptionError(f'{sc.source}: control.epsilon: {exc}') from None


def certificate_text(cert):
    """One line for a :func:`tune` certificate."""
    if cert is None:
        return 'no certificate (did not converge)'
    who = f"follower {cert['follower']} from corner {cert['corner']}"
    if cert['holds']:
        late = (f", {cert['t_from'] - cert['t_observer']:.3g} s after the observer converged"
                if cert['t_observer'] is not None and cert['t_from'] > cert['t_observer'] else '')
        until = (f" to the early stop at t = {cert['t_end']:.3g} s" if cert.get('stopped_early')
                 else '')
        return (f"low-gain condition |B^T P x~| <= delta_p = {cert['delta_p']:.3g} holds from "
                f"t = {cert['t_from']:.3g} s on{until} (worst: {who}{late})")
    return (f"low-gain condition does not hold by the end of the run (worst: {who}, "
            f"|B^T P x~| - delta_p up to {cert['excess_last']:.3g})")


def tune_report(result):
    """The search as a JSON-able dict (what ``zeppelin-swarm tune`` prints)."""
    larger = result.rejected_larger

    def step(s):
        return dict(eps=s.eps, ok=s.ok, converged=s.ok, refine=s.refine, reason=s.reason,
                    seconds=s.seconds, certificate=s.certificate,
                    **{k: v for k, v in s.details.items() if k != 'design'})

    chosen = result.chosen
    return dict(epsilon=result.eps, certificate=chosen.certificate,
                certificate_text=certificate_text(chosen.certificate),
                next_larger=None if larger is None else dict(eps=larger.eps,
                                                             reason=larger.reason),
                seconds=sum(s.seconds for s in result.steps),
                steps=[step(s) for s in result.steps])


def metrics(result):
    """The JSON object of ``zeppelin-swarm simulate --json``."""
    des = result.design
    return dict(scenario=des.scenario.source, converged=result.converged, epsilon=des.eps,
                mu=des.mu, observer_error_final=float(result.observer_error[-1]),
                observer_rate_predicted=-observer_abscissa(des.scenario.S, des.scenario.graph,
                                                           des.mu),
                followers=result.per_follower, warnings=list(des.warnings))

