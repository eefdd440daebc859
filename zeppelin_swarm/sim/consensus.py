"""In-process consensus study (Sections 2-3): leader (1), observer (5), law (6), followers (2).

A ``kind: consensus`` scenario (DESIGN.md, docs/consensus.md) is parsed by
:func:`load_scenario`, designed by :func:`design` (every assumption checked) and run by
:func:`simulate`, vectorised over followers with the stacked steppers of
:mod:`zeppelin_swarm.core.steppers` -- the same matrices the follower node uses.
"""
from dataclasses import dataclass, field, replace

import scipy.sparse as sp
from scipy.linalg import block_diag

import numpy as np

from ..config import Section, load_yaml
from ..core import lowgain, tuning
from ..core.graph import Graph, check_mu, choose_mu, observer_abscissa
from ..core.models import uav_follower, uav_leader
from ..core.steppers import StackedLaw, StackedObserver, StackedPlant, Observer
from ..errors import AssumptionError

__all__ = ['FollowerSpec', 'Scenario', 'Design', 'SimResult', 'load_scenario',
           'parse_scenario', 'design', 'simulate', 'metrics', 'plot', 'replicate', 'tune',
           'tune_report']


@dataclass(frozen=True, eq=False)
class FollowerSpec:
    """One follower of a scenario: model (2), initial state and limits."""
    id: int
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    W: np.ndarray
    x0: np.ndarray
    s0: np.ndarray
    eta0: np.ndarray
    p: float
    r: float


@dataclass(frozen=True, eq=False)
class Scenario:
    """A parsed ``kind: consensus`` scenario.

    ``epsilon`` and ``mu`` are floats or the string ``'auto'``; ``initial_set`` is None or a
    dict with ``x``, ``s`` half-widths, ``max_corners`` and ``seed``.
    """
    source: str
    name: str
    S: np.ndarray
    Q: np.ndarray
    w0: np.ndarray
    followers: tuple
    graph: Graph
    epsilon: object
    mu: object
    duration: float
    dt: float
    tail: float
    tolerance: float
    initial_set: dict = None
    epsilon_grid: tuple = ()
    observer_rate: float = 1.0
    record_dt: float = None

    @property
    def N(self):
        return len(self.followers)


def load_scenario(path):
    """Read and check a ``kind: consensus`` YAML file (ScenarioError on any problem)."""
    return parse_scenario(load_yaml(path))


def _uav_axes(sec):
    return sec.number('axes', default=1, lo=1, hi=3, integer=True)


def parse_scenario(doc):
    """Check a ``kind: consensus`` document (a :class:`~zeppelin_swarm.config.Section`)."""
    doc.check_keys(['kind', 'leader', 'followers', 'graph'],
                   ['name', 'actuator', 'control', 'sim'])
    doc.string('kind', choices=['consensus'])
    lead = doc.section('leader')
    if 'model' in lead:
        lead.check_keys(['model', 'w0'], ['axes'])
        lead.string('model', choices=['uav'])
        S, Q = uav_leader(_uav_axes(lead))
    else:
        lead.check_keys(['S', 'Q', 'w0'])
        S = lead.matrix('S')
        if S.shape[0] != S.shape[1]:
            raise lead.error('S', f'expected a square matrix, got {S.shape[0]}x{S.shape[1]}')
        Q = lead.matrix('Q', (None, S.shape[0]))
    s_dim, m = S.shape[0], Q.shape[0]
    w0 = lead.vector('w0', s_dim)

    act = doc.section('actuator', {})
    act.check_keys([], ['position_limit', 'rate_limit'])
    p_all = act.number('position_limit', default=1.0, lo=0, lo_open=True)
    r_all = act.number('rate_limit', default=1.0, lo=0, lo_open=True)

    followers = []
    for f in doc.sections('followers', min_len=1):
        common = ['x0', 's0', 'eta0', 'position_limit', 'rate_limit', 'W']
        if 'model' in f:
            f.check_keys(['id', 'model', 'x0'], common + ['axes'])
            f.string('model', choices=['uav'])
            A, B, C, W = uav_follower(_uav_axes(f))
            if C.shape[0] != m:
                raise f.error('axes', f'expected the leader output size {m}, got {C.shape[0]}')
        else:
            f.check_keys(['id', 'A', 'B', 'C', 'x0'], common)
            A = f.matrix('A')
            if A.shape[0] != A.shape[1]:
                raise f.error('A', f'expected a square matrix, got {A.shape[0]}x{A.shape[1]}')
            B = f.matrix('B', (A.shape[0], None))
            C = f.matrix('C', (m, A.shape[0]))
            W = None
        n, q = B.shape
        W = f.matrix('W', (n, s_dim), default=np.zeros((n, s_dim)) if W is None else W)
        followers.append(FollowerSpec(
            id=f.number('id', lo=1, integer=True), A=A, B=B, C=C, W=W,
            x0=f.vector('x0', n), s0=f.vector('s0', q, default=np.zeros(q)),
            eta0=f.vector('eta0', s_dim, default=np.zeros(s_dim)),
            p=f.number('position_limit', default=p_all, lo=0, lo_open=True),
            r=f.number('rate_limit', default=r_all, lo=0, lo_open=True)))
    ids = sorted(f.id for f in followers)
    if ids != list(range(1, len(ids) + 1)):
        raise doc.error('followers', f'expected ids 1..{len(ids)}, each once, got {ids}')
    followers.sort(key=lambda f: f.id)
    N = len(followers)

    gsec = doc.section('graph')
    gsec.check_keys(['edges'])
    edges = gsec.list('edges', min_len=1)
    for k, e in enumerate(edges):
        if (not isinstance(e, list) or len(e) != 2
                or any(isinstance(v, bool) or not isinstance(v, int) for v in e)):
            raise gsec.error('edges', f'item {k}: expected a pair [j, i] of integers, got {e!r}')
    try:
        graph = Graph(edges, N)
        graph.check_leader_reachable()
    except (ValueError, AssumptionError) as exc:
        raise gsec.error('edges', str(exc)) from None

    ctl = doc.section('control', {})
    ctl.check_keys([], ['epsilon', 'mu', 'initial_set', 'epsilon_grid', 'observer_rate'])
    eps = _number_or_auto(ctl, 'epsilon', 0.1, hi=1.0)
    mu = _number_or_auto(ctl, 'mu', 'auto')
    grid = ()
    if 'epsilon_grid' in ctl:
        grid = tuple(sorted(ctl.vector('epsilon_grid'), reverse=True))
        if any(not 0 < g <= 1 for g in grid):
            raise ctl.error('epsilon_grid', 'expected numbers in (0, 1]')
    init = None
    if 'initial_set' in ctl:
        box = ctl.section('initial_set')
        box.check_keys([], ['x', 's', 'max_corners', 'seed'])
        init = dict(x=box.number('x', default=0.0, lo=0), s=box.number('s', default=0.0, lo=0),
                    max_corners=box.number('max_corners', default=64, lo=1, integer=True),
                    seed=box.number('seed', default=0, lo=0, integer=True))

    sim = doc.section('sim', {})
    sim.check_keys([], ['duration', 'dt', 'tail', 'tolerance', 'record_dt'])
    duration = sim.number('duration', default=60.0, lo=0, lo_open=True)
    dt = sim.number('dt', default=1e-3, lo=0, lo_open=True, hi=duration)
    tail = sim.number('tail', default=min(5.0, duration), lo=0, lo_open=True, hi=duration)
    return Scenario(
        source=doc.source, name=doc.string('name', default=''), S=S, Q=Q, w0=w0,
        followers=tuple(followers), graph=graph, epsilon=eps, mu=mu, duration=duration, dt=dt,
        tail=tail, tolerance=sim.number('tolerance', default=1e-2, lo=0, lo_open=True),
        initial_set=init, epsilon_grid=grid,
        observer_rate=ctl.number('observer_rate', default=1.0, lo=0, lo_open=True),
        record_dt=sim.number('record_dt', default=max(dt, duration / 2000), lo=dt))


def _number_or_auto(sec, key, default, hi=None):
    if sec.raw(key) == 'auto' or (key not in sec and default == 'auto'):
        return 'auto'
    return sec.number(key, default=default, lo=0, lo_open=True, hi=hi)


# -- design ------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class Design:
    """A scenario with every follower designed at one eps and the observer gain mu."""
    scenario: Scenario
    followers: tuple          # FollowerDesign per follower, in id order
    eps: float
    mu: float
    warnings: tuple = field(default=())
    margins: tuple = field(default=())     # (delta_p, delta_r) of Assumption 4 per follower


def design(scenario, eps=None):
    """Check Assumptions 1-4 and design every follower at ``eps`` (default: the scenario's).

    Raises AssumptionError (naming the follower and assumption) when the design is impossible;
    returns Assumption 4 margin problems, which depend on w(0), as warnings.
    """
    sc = scenario
    eps = sc.epsilon if eps is None else eps
    if eps == 'auto':
        return tune(sc).design
    cache = {}                          # followers of one model share one design

    def one(f):
        key = tuple(m.tobytes() + bytes(str(m.shape), 'ascii') for m in (f.A, f.B, f.C, f.W))
        key += (f.p, f.r)
        if key not in cache:
            cache[key] = lowgain.design_follower(f.A, f.B, f.C, f.W, sc.S, sc.Q, eps, f.p, f.r,
                                                 f.id)
        return replace(cache[key], id=f.id)

    designs = tuple(one(f) for f in sc.followers)
    demands = [lowgain.leader_demand(d.Gamma, sc.S) for d in designs]
    lowgain.check_leader_spectrum(sc.S, sc.w0, demands, [d.id for d in designs])
    mu = choose_mu(sc.S, sc.graph, sc.observer_rate) if sc.mu == 'auto' else sc.mu
    check_mu(sc.S, sc.graph, mu)
    warnings, margins = [], []
    obs = Observer(sc.S, mu, sc.record_dt)
    steps = int(round(sc.duration / sc.record_dt)) + 1
    w_traj = np.empty((steps, sc.S.shape[0]))
    w_traj[0] = sc.w0
    for k in range(1, steps):
        w_traj[k] = obs.E @ w_traj[k - 1]
    for d, H in zip(designs, demands):
        dp, dr = lowgain.demand_margins(H, d.q, w_traj, d.p, d.r)
        margins.append((dp, dr))
        if dp <= 0 or dr <= 0:
            warnings.append(
                f'follower {d.id}: the leader demand is not strictly inside the actuator limits '
                f'over the run (Assumption 4): margin p - |Gamma w| = {dp:.4g}, '
                f'r - |Gamma S w| = {dr:.4g}')
    if sc.dt > 2 * eps ** 2:
        warnings.append(f'sim.dt = {sc.dt:g} s exceeds 2 eps^2 = {2 * eps ** 2:.3g}: the sampled '
                        'actuator loop of (6) (gain 1/eps^2) chatters at the rate limit; '
                        'use dt < 2 eps^2')
    return Design(sc, designs, float(eps), float(mu), tuple(warnings), tuple(margins))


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
    x: np.ndarray = None
    s: np.ndarray = None
    x_tilde: np.ndarray = None


def _offsets(sizes):
    edges = np.concatenate([[0], np.cumsum(sizes)])
    return [slice(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:])]


def simulate(des, x0=None, s0=None, eta0=None, chunk=256, keep_states=False):
    """Run the closed loop (1), (2), (5), (6) of ``des`` (a :class:`Design`) for the duration.

    Parameters
    ----------
    des : Design
    x0, s0 : stacked (n total,), (q total,) arrays, optional
        Initial plant and actuator states (default: the scenario's).
    eta0 : (N, s) array, optional
    chunk : int
        Steps between metric updates (memory is O(chunk x states)).
    keep_states : bool
        Also record x, s and x_tilde = x - Pi w at the sample times (for V of the proof).

    Returns
    -------
    SimResult
    """
    sc, fd = des.scenario, des.followers
    dt, N, s_dim = sc.dt, sc.N, sc.S.shape[0]
    steps = int(round(sc.duration / dt))
    every = max(1, int(round(sc.record_dt / dt)))
    law, plant = StackedLaw(fd), StackedPlant(fd, dt)
    obs = StackedObserver(sc.S, des.mu, dt, sc.graph)
    E = obs.single.E
    xs, qs = _offsets([d.n for d in fd]), _offsets([d.q for d in fd])
    ms = _offsets([d.C.shape[0] for d in fd])
    Cb = (sp.block_diag([d.C for d in fd], format='csr') if N > 50
          else block_diag(*[d.C for d in fd]))
    Qs = np.vstack([sc.Q] * N)
    Pis = np.vstack([d.Pi for d in fd])
    f_of_m = np.concatenate([np.full(d.C.shape[0], k) for k, d in enumerate(fd)])
    p_ch, r_ch = plant.p, plant.r

    x = np.concatenate([f.x0 for f in sc.followers]) if x0 is None else np.array(x0, float)
    s = np.concatenate([f.s0 for f in sc.followers]) if s0 is None else np.array(s0, float)
    eta = (np.array([f.eta0 for f in sc.followers]) if eta0 is None
           else np.array(eta0, float).reshape(N, s_dim))
    w = sc.w0.copy()

    n_rec = steps // every + 1
    rec = dict(t=np.empty(n_rec), error=np.empty((n_rec, N)), actuator=np.empty((n_rec, s.size)),
               rate=np.zeros((n_rec, s.size)), observer_error=np.empty(n_rec))
    if keep_states:
        rec.update(x=np.empty((n_rec, x.size)), s=np.empty((n_rec, s.size)),
                   x_tilde=np.empty((n_rec, x.size)))
    tail_start = steps - int(round(sc.tail / dt))
    tail_max = np.zeros(N)
    psat_count, rsat_count = np.zeros(N), np.zeros(N)
    max_act, max_rate = np.zeros(N), np.zeros(N)

    buf_x = np.empty((chunk, x.size))
    buf_w = np.empty((chunk, s_dim))
    buf_s = np.empty((chunk, s.size))
    buf_u = np.empty((chunk, s.size))
    buf_eta_err = np.empty(chunk)

    def record(k, x, s, rate, w, eta):
        j = k // every
        rec['t'][j] = k * dt
        e = Cb @ x + Qs @ w
        rec['error'][j] = np.sqrt(np.bincount(f_of_m, e * e, N))
        rec['actuator'][j] = np.clip(s, -p_ch, p_ch)
        rec['rate'][j] = rate
        rec['observer_error'][j] = np.sqrt(((eta - w) ** 2).sum(axis=1)).max()
        if keep_states:
            rec['x'][j], rec['s'][j], rec['x_tilde'][j] = x, s, x - Pis @ w

    def flush(k0, n):
        """Metrics of steps k0..k0+n-1 from the buffers (vectorised over the chunk)."""
        bx, bw = buf_x[:n], buf_w[:n]
        e = (Cb @ bx.T).T + bw @ Qs.T
        en = np.sqrt(np.add.reduceat(e * e, [sl.start for sl in ms], axis=1))
        lo = max(0, tail_start - k0)
        if lo < n:
            np.maximum(tail_max, en[lo:].max(axis=0), out=tail_max)
        sat_p = np.abs(buf_s[:n]) > p_ch
        act = np.minimum(np.abs(buf_s[:n]), p_ch)
        ra = np.minimum(np.abs(buf_u[:n]), r_ch)
        sat_r = np.abs(buf_u[:n]) > r_ch
        starts = [sl.start for sl in qs]
        psat_count[:] += np.add.reduceat(sat_p, starts, axis=1).astype(bool).sum(axis=0)
        rsat_count[:] += np.add.reduceat(sat_r, starts, axis=1).astype(bool).sum(axis=0)
        np.maximum(max_act, np.maximum.reduceat(act, starts, axis=1).max(axis=0), out=max_act)
        np.maximum(max_rate, np.maximum.reduceat(ra, starts, axis=1).max(axis=0), out=max_rate)

    record(0, x, s, np.zeros(s.size), w, eta)
    b = 0
    for k in range(steps):
        u = law.command(x, s, eta)
        buf_x[b], buf_w[b], buf_s[b], buf_u[b] = x, w, s, u
        x_next, s_next = plant.step(x, s, u, w)
        eta = obs.step(eta, w)
        x, s, w = x_next, s_next, E @ w
        b += 1
        if b == chunk:
            flush(k + 1 - b, b)
            b = 0
        if (k + 1) % every == 0:
            record(k + 1, x, s, np.clip(u, -r_ch, r_ch), w, eta)
    if b:
        flush(steps - b, b)
    e_final = Cb @ x + Qs @ w
    final = np.sqrt(np.bincount(f_of_m, e_final * e_final, N))
    np.maximum(tail_max, final, out=tail_max)

    per = [dict(id=d.id, tail_error_max=float(tail_max[k]), final_error=float(final[k]),
                position_saturation_fraction=float(psat_count[k] / steps),
                rate_saturation_fraction=float(rsat_count[k] / steps),
                max_abs_actuator=float(max_act[k]), max_abs_rate=float(max_rate[k]))
           for k, d in enumerate(fd)]
    converged = bool(np.all(np.isfinite(tail_max)) and np.all(tail_max < sc.tolerance))
    j = steps // every + 1
    return SimResult(design=des, per_follower=per, channels=qs, converged=converged,
                     **{k: v[:j] for k, v in rec.items()})


# -- semi-global tuning ------------------------------------------------------------------------
def replicate(scenario, x0s, s0s):
    """K disjoint copies of the scenario's network, copy c starting from ``x0s[c], s0s[c]``.

    The copies share the leader, so one stacked run simulates every corner of the initial set
    at once (follower ``i`` of copy ``c`` gets id ``c N + i``).
    """
    sc, N = scenario, scenario.N
    followers, edges = [], []
    for c, (x0, s0) in enumerate(zip(x0s, s0s)):
        xo, so = _offsets([f.A.shape[0] for f in sc.followers]), _offsets(
            [f.B.shape[1] for f in sc.followers])
        for f, xsl, ssl in zip(sc.followers, xo, so):
            followers.append(FollowerSpec(**{**f.__dict__, 'id': c * N + f.id,
                                             'x0': x0[xsl], 's0': s0[ssl]}))
        edges += [(j + c * N if j else 0, i + c * N) for j, i in sc.graph.edges]
    return Scenario(**{**sc.__dict__, 'followers': tuple(followers),
                       'graph': Graph(edges, len(followers))})


def tune(scenario, grid=None):
    """``control: {epsilon: auto}``: the largest eps of the grid for which the closed loop
    converges from every corner of the initial set and the low-gain condition of the proof,
    ``|B_i^T P_i(eps) x~_i| <= delta_p`` once the observer has converged, holds.

    Returns
    -------
    zeppelin_swarm.core.tuning.TuneResult
        ``.design`` is the :class:`Design` of the scenario at the chosen eps.
    """
    sc = scenario
    grid = grid or sc.epsilon_grid or tuning.epsilon_grid()
    box = sc.initial_set or dict(x=0.0, s=0.0, max_corners=1, seed=0)
    rng = np.random.default_rng(box['seed'])
    x0 = np.concatenate([f.x0 for f in sc.followers])
    s0 = np.concatenate([f.s0 for f in sc.followers])
    half = np.concatenate([np.full(x0.size, box['x']), np.full(s0.size, box['s'])])
    corners = tuning.box_corners(np.concatenate([x0, s0]), half, box['max_corners'], rng)
    big = replicate(sc, corners[:, :x0.size], corners[:, x0.size:])
    N = sc.N

    def evaluate(eps):
        des = design(big, eps)
        res = simulate(des, keep_states=True)
        tails = np.array([f['tail_error_max'] for f in res.per_follower])
        worst = int(np.argmax(np.where(np.isfinite(tails), tails, np.inf)))
        info = dict(tail_error_max=float(tails[worst]) if np.isfinite(tails[worst]) else None,
                    corners=len(corners))
        if not res.converged:
            return tuning.TuneStep(eps, False, f'follower {worst % N + 1} from corner '
                                   f'{worst // N} does not converge: tail error '
                                   f'{tails[worst]:.3g} >= tolerance {sc.tolerance:g}', info)
        conv = np.flatnonzero(res.observer_error < sc.tolerance)
        start = conv[0] if conv.size else len(res.t)
        xs = _offsets([d.n for d in des.followers])
        excess = [tuning.low_gain_excess(d.B.T @ d.P, res.x_tilde[start:, sl], m[0])
                  for d, sl, m in zip(des.followers, xs, des.margins)]
        k = int(np.argmax(excess))
        info['low_gain_excess'] = excess[k]
        if excess[k] > 0:
            return tuning.TuneStep(eps, False, f'follower {k % N + 1} from corner {k // N}: '
                                   f'|B^T P x~| exceeds delta_p = {des.margins[k][0]:.3g} by '
                                   f'{excess[k]:.3g} after the observer converged '
                                   f'(t >= {res.t[min(start, len(res.t) - 1)]:.3g} s)', info)
        info['design'] = design(sc, eps)
        return tuning.TuneStep(eps, True, '', info)

    return tuning.search(grid, evaluate)


def tune_report(result):
    """The search as a JSON-able dict (what ``zeppelin-swarm tune`` prints)."""
    larger = result.rejected_larger
    return dict(epsilon=result.eps,
                next_larger=None if larger is None else dict(eps=larger.eps,
                                                             reason=larger.reason),
                steps=[dict(eps=s.eps, ok=s.ok, reason=s.reason,
                            **{k: v for k, v in s.details.items() if k != 'design'})
                       for s in result.steps])


def metrics(result):
    """The JSON object of ``zeppelin-swarm simulate --json``."""
    des = result.design
    return dict(scenario=des.scenario.source, converged=result.converged, epsilon=des.eps,
                mu=des.mu, observer_error_final=float(result.observer_error[-1]),
                observer_rate_predicted=-observer_abscissa(des.scenario.S, des.scenario.graph,
                                                           des.mu),
                followers=result.per_follower, warnings=list(des.warnings))


def plot(result, path):
    """Draw |e_i| (log), actuator position and rate against their limits, observer error."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    des = result.design
    t = result.t
    fig, ax = plt.subplots(4, 1, figsize=(9, 11), sharex=True)
    floor = 1e-12
    for k, d in enumerate(des.followers):
        line, = ax[0].semilogy(t, np.maximum(result.error[:, k], floor), label=f'follower {d.id}')
        sl = result.channels[k]
        for c, ch in enumerate(range(sl.start, sl.stop)):
            ax[1].plot(t, result.actuator[:, ch], color=line.get_color(),
                       lw=1 if c == 0 else 0.6, label=f'{d.id}' if c == 0 else None)
            ax[2].plot(t, result.rate[:, ch], color=line.get_color(), lw=1 if c == 0 else 0.6)
        if len(des.followers) <= 12:
            for a, lim in ((ax[1], d.p), (ax[2], d.r)):
                a.axhline(lim, color=line.get_color(), ls='--', lw=0.6)
                a.axhline(-lim, color=line.get_color(), ls='--', lw=0.6)
    ax[0].axhline(des.scenario.tolerance, color='k', ls=':', lw=0.8, label='tolerance')
    ax[0].set_ylabel('|e_i|')
    ax[0].set_title(f'{des.scenario.name or des.scenario.source}: eps = {des.eps:g}, '
                    f'mu = {des.mu:.3g}, converged = {result.converged}')
    ax[1].set_ylabel('sigma_p(s_i)  (limit dashed)')
    ax[2].set_ylabel('ds_i/dt  (limit dashed)')
    ax[3].semilogy(t, np.maximum(result.observer_error, floor), 'k')
    rate = -observer_abscissa(des.scenario.S, des.scenario.graph, des.mu)
    ax[3].semilogy(t, max(result.observer_error[0], floor) * np.exp(-rate * t), 'k:', lw=0.8,
                   label=f'exp(-{rate:.3g} t)')
    ax[3].set_ylabel('max_i |eta_i - w|')
    ax[3].set_xlabel('t (s)')
    for a in ax:
        a.grid(True, alpha=0.3)
    if len(des.followers) <= 12:
        ax[0].legend(fontsize=7, loc='upper right')
    ax[3].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
