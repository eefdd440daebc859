"""The ``kind: consensus`` scenario file (Sections 2-3): its schema and parser.

:func:`load_scenario` reads a file (DESIGN.md, docs/consensus.md: leader (1), heterogeneous
followers (2), graph, actuator limits, control and simulation settings) into a frozen
:class:`Scenario`; every problem is a :class:`~zeppelin_swarm.errors.ScenarioError` naming the
file and key. The design of the followers is :mod:`zeppelin_swarm.agent.design`'s.
"""
from dataclasses import dataclass

import numpy as np

from ..config import load_yaml
from ..core.graph import Graph
from ..core.models import uav_follower, uav_leader
from ..errors import AssumptionError

__all__ = ['FollowerSpec', 'Scenario', 'load_scenario', 'parse_scenario']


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
    epsilon_refine: bool = False  # epsilon: auto bisects to epsilon_rtol (relative)
    epsilon_rtol: float = 0.05
    divergence_factor: float = 10.0   # diverged: |e_i| > this x max(1, max |e_i(0)|)
    copies: int = 1               # followers are ``copies`` copies of a base network ...
    base_graph: Graph = None      # ... whose graph this is (set by sim.consensus.replicate)

    @property
    def N(self):
        return len(self.followers)

    kind = 'consensus'          # the file's ``kind`` (a class attribute, not a field)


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
    ctl.check_keys([], ['epsilon', 'mu', 'initial_set', 'epsilon_grid', 'observer_rate',
                        'epsilon_refine', 'epsilon_rtol'])
    refine = ctl.raw('epsilon_refine', False)
    if not isinstance(refine, bool):
        raise ctl.error('epsilon_refine', f'expected true or false, got {refine!r}')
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
    sim.check_keys([], ['duration', 'dt', 'tail', 'tolerance', 'record_dt', 'divergence_factor'])
    duration = sim.number('duration', default=60.0, lo=0, lo_open=True)
    dt = sim.number('dt', default=1e-3, lo=0, lo_open=True, hi=duration)
    tail = sim.number('tail', default=min(5.0, duration), lo=0, lo_open=True, hi=duration)
    return Scenario(
        source=doc.source, name=doc.string('name', default=''), S=S, Q=Q, w0=w0,
        followers=tuple(followers), graph=graph, epsilon=eps, mu=mu, duration=duration, dt=dt,
        tail=tail, tolerance=sim.number('tolerance', default=1e-2, lo=0, lo_open=True),
        initial_set=init, epsilon_grid=grid,
        observer_rate=ctl.number('observer_rate', default=1.0, lo=0, lo_open=True),
        record_dt=sim.number('record_dt', default=max(dt, duration / 2000), lo=dt),
        epsilon_refine=refine,
        epsilon_rtol=ctl.number('epsilon_rtol', default=0.05, lo=0, lo_open=True, hi=1.0),
        divergence_factor=sim.number('divergence_factor', default=10.0, lo=1, lo_open=True))


def _number_or_auto(sec, key, default, hi=None):
    if sec.raw(key) == 'auto' or (key not in sec and default == 'auto'):
        return 'auto'
    return sec.number(key, default=default, lo=0, lo_open=True, hi=hi)
