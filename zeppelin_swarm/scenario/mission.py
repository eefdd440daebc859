"""The ``kind: mission`` scenario file (Sections 4/5): its schema and parser.

:func:`load_mission` reads a file (DESIGN.md, docs/planning.md: area, obstacles, targets,
limits, templates, agents, graph, control, planner, network and simulation settings) into a
frozen :class:`MissionScenario`; every problem is a :class:`~zeppelin_swarm.errors.ScenarioError`
naming the file and key (a target the navigation function cannot reach included).
"""
from dataclasses import dataclass, field

import numpy as np

from ..config import Section, as_vector, load_yaml
from ..core.graph import Graph
from ..errors import ScenarioError
from ..planning.formations import Formations, Template
from ..planning.navigation import NavigationFunction
from ..planning.safety import sensing_shortfall
from ..planning.world import Obstacle, World, box_vertices

__all__ = ['MissionScenario', 'load_mission', 'parse_mission', 'leader_start']


@dataclass(frozen=True, eq=False)
class MissionScenario:
    """A parsed ``kind: mission`` file (see docs/planning.md for every key)."""
    kind = 'mission'            # the file's ``kind`` (a class attribute, not a field)
    source: str
    world: World
    resolution: float
    targets: np.ndarray              # (T, D)
    target_radius: float
    v_max: float
    a_max: float
    j_max: float
    agent_radius: float
    sensing_radius: float
    formations: Formations
    formation: str                   # initial template
    ids: list
    starts: np.ndarray               # (N, D)
    graph: Graph
    epsilon: float
    mu: float
    control_rate: float
    planner_rate: float
    formation_rate: float
    horizon: float
    dt3: float
    particles: int
    iterations: int
    seed: int
    leader_limits: tuple = None      # (v, a, j) of the virtual leader's PSO
    agent_fraction: float = 0.9
    tracking_margin: float = 0.0
    samples: int = 10
    slack_rounds: int = 0            # rounds per phase beyond the graph diameter
    peer_timeout: float = 1.0        # s without a word from a peer: lost, the swarm stops
    peer_dead: float = 3.0           # s lost: dead, the swarm stays stopped
    network: dict = field(default_factory=dict)
    duration: float = 60.0
    settle: float = 2.0

    @property
    def dimension(self):
        return self.world.dimension


def load_mission(path):
    """Read and check a mission file (raises ScenarioError naming the key)."""
    return parse_mission(load_yaml(path))


def parse_mission(doc: Section):
    """Build a :class:`MissionScenario` from a loaded YAML :class:`Section`."""
    doc.check_keys(required=('kind', 'area', 'obstacles', 'targets', 'limits', 'formations',
                             'agents', 'graph'),
                   optional=('resolution', 'target_radius', 'agent_radius', 'sensing_radius',
                             'control', 'planner', 'network', 'sim', 'formation'))
    doc.string('kind', choices=('mission',))
    area = doc.section('area').check_keys(required=('min', 'max'))
    lo = area.vector('min')
    if lo.size not in (2, 3):
        raise area.error('min', f'expected 2 or 3 numbers (2-D or 3-D), got {lo.size}')
    hi = area.vector('max', lo.size)
    if np.any(hi <= lo):
        raise area.error('max', 'expected every coordinate above area.min')
    D = lo.size
    res = doc.number('resolution', 0.05, lo=0, lo_open=True)
    radius = doc.number('agent_radius', 0.1, lo=0, lo_open=True)
    obstacles = [_obstacle(o, lo, hi, D) for o in doc.sections('obstacles')]
    world = World(lo, hi, obstacles)

    limits = doc.section('limits').check_keys(required=('v_max', 'a_max', 'j_max'))
    v_max, a_max, j_max = (limits.number(k, lo=0, lo_open=True) for k in ('v_max', 'a_max', 'j_max'))

    agents = doc.sections('agents', min_len=1)
    ids, starts = [], []
    for k, ag in enumerate(agents):
        ag.check_keys(required=('id', 'start'))
        ids.append(ag.number('id', integer=True, lo=1))
        starts.append(_free_point(ag, 'start', world, radius, D))
    if sorted(ids) != list(range(1, len(ids) + 1)):
        raise doc.error('agents', f'expected ids 1..{len(ids)} once each, got {ids}')
    order = np.argsort(ids)
    ids, starts = [ids[k] for k in order], np.array(starts)[order]
    N = len(ids)

    templates = []
    for k, f in enumerate(doc.sections('formations', min_len=1)):
        f.check_keys(required=('name', 'offsets'))
        offsets = f.matrix('offsets')
        if offsets.shape != (N, D):
            raise f.error('offsets', f'expected {N} slots of {D} numbers (one per agent), '
                                     f'got {offsets.shape[0]}x{offsets.shape[1]}')
        templates.append(Template(f.string('name'), offsets))
    names = [t.name for t in templates]
    if len(set(names)) != len(names):
        raise doc.error('formations', f'template names must be unique, got {names}')
    formations = Formations(templates)
    formation = doc.string('formation', names[0], choices=names)
    sensing = doc.number('sensing_radius', float('inf'), lo=0, lo_open=True)
    for f, t in zip(doc.sections('formations'), templates):
        short, normal, width, least = sensing_shortfall(t.offsets, sensing, radius)
        if short > 0:
            raise f.error('offsets', (
                f"template '{t.name}' is {width:.2f} m wide along {np.round(normal, 3).tolist()};"
                f" flown in it, the area all its agents sense (within sensing_radius "
                f"{sensing:g} m of each) is too narrow there to hold it with agent_radius "
                f"{radius:g} m, so no region could ever fit it: expected sensing_radius >= "
                f"{least:.2f} m or a narrower template"))

    graph_sec = doc.section('graph').check_keys(required=('edges',))
    edges = graph_sec.matrix('edges', (None, 2)) if graph_sec.list('edges') else np.zeros((0, 2))
    try:
        graph = Graph([tuple(int(v) for v in e) for e in edges], N)
    except ValueError as exc:
        raise graph_sec.error('edges', str(exc)) from None
    if not np.isfinite(graph.follower_diameter):
        raise graph_sec.error('edges', 'the agents must form a strongly connected digraph '
                                       '(Algorithm 2 needs every agent to reach every other)')

    control = doc.section('control', {}).check_keys(optional=('epsilon', 'mu', 'rate_hz'))
    planner = doc.section('planner', {}).check_keys(optional=(
        'rate_hz', 'formation_rate_hz', 'horizon_s', 'dt3_s', 'particles', 'iterations', 'seed',
        'leader_limits', 'agent_fraction', 'tracking_margin', 'samples', 'slack_rounds',
        'peer_timeout_s', 'peer_dead_s'))
    network = doc.section('network', {}).check_keys(optional=('loss', 'delay_s', 'jitter_s',
                                                              'round_s', 'seed'))
    sim = doc.section('sim', {}).check_keys(optional=('duration', 'settle_s'))
    rate = planner.number('rate_hz', 4.0, lo=0, lo_open=True)
    frate = planner.number('formation_rate_hz', rate / 2, lo=0, lo_open=True, hi=rate)
    if not float(rate / frate).is_integer():
        raise planner.error('formation_rate_hz', f'expected rate_hz / formation_rate_hz to be an '
                                                 f'integer, got {rate} / {frate}')
    target_radius = doc.number('target_radius', 0.2, lo=0, lo_open=True)
    peer_timeout = planner.number('peer_timeout_s', 1.0, lo=2.0 / rate)
    peer_dead = planner.number('peer_dead_s', 3.0, lo=peer_timeout)
    targets = [_free_point(doc, ('targets', k), world, radius, D)
               for k in range(len(doc.list('targets', min_len=1)))]
    scenario = MissionScenario(
        source=doc.source, world=world, resolution=res, targets=np.array(targets),
        target_radius=target_radius, v_max=v_max, a_max=a_max, j_max=j_max,
        agent_radius=radius, sensing_radius=sensing,
        formations=formations, formation=formation, ids=ids, starts=starts, graph=graph,
        epsilon=control.number('epsilon', 0.1, lo=0, lo_open=True, hi=1.0),
        mu=control.number('mu', 8.0, lo=0, lo_open=True),
        control_rate=control.number('rate_hz', 200.0, lo=0, lo_open=True),
        planner_rate=rate, formation_rate=frate,
        horizon=planner.number('horizon_s', 2.0, lo=0, lo_open=True),
        dt3=planner.number('dt3_s', 1.0 / frate, lo=0),
        particles=planner.number('particles', 20, lo=2, integer=True),
        iterations=planner.number('iterations', 20, lo=1, integer=True),
        seed=planner.number('seed', 0, lo=0, integer=True),
        leader_limits=_leader_limits(planner, v_max, a_max, j_max),
        agent_fraction=planner.number('agent_fraction', 0.9, lo=0, lo_open=True, hi=1),
        tracking_margin=planner.number('tracking_margin', 0.0, lo=0),
        samples=planner.number('samples', 10, lo=2, integer=True),
        slack_rounds=planner.number('slack_rounds', 0, lo=0, hi=10, integer=True),
        peer_timeout=peer_timeout, peer_dead=peer_dead,
        network=dict(loss=network.number('loss', 0.0, lo=0, hi=1),
                     delay_s=network.number('delay_s', 0.0, lo=0),
                     jitter_s=network.number('jitter_s', 0.0, lo=0),
                     round_s=network.number('round_s', 0.02, lo=0, lo_open=True),
                     seed=network.number('seed', 0, lo=0, integer=True)),
        duration=sim.number('duration', 60.0, lo=0, lo_open=True),
        settle=sim.number('settle_s', 2.0, lo=0))
    _check_reachable(doc, scenario)
    return scenario


def _leader_limits(planner, v_max, a_max, j_max):
    """``planner.leader_limits`` (v, a, j) of the virtual leader, each at most the
    vehicle's (default: half of each), so law (6) keeps a margin to correct x̃."""
    sec = planner.section('leader_limits', {}).check_keys(optional=('v_max', 'a_max', 'j_max'))
    return tuple(sec.number(k, 0.5 * lim, lo=0, lo_open=True, hi=lim)
                 for k, lim in (('v_max', v_max), ('a_max', a_max), ('j_max', j_max)))


def _obstacle(sec, lo, hi, D):
    sec.check_keys(optional=('box', 'polygon'))
    if ('box' in sec) == ('polygon' in sec):
        raise sec.error(None, 'expected exactly one of box or polygon')
    if 'box' in sec:
        box = sec.section('box').check_keys(required=('min', 'max'))
        bmin, bmax = box.vector('min', D), box.vector('max', D)
        if np.any(bmax <= bmin):
            raise box.error('max', 'expected every coordinate above box.min')
        verts, key = box_vertices(bmin, bmax), sec.key('box')
    else:
        if D != 2:
            raise sec.error('polygon', 'polygons are 2-D; use box obstacles in 3-D')
        verts, key = sec.matrix('polygon', (None, 2)), sec.key('polygon')
        if len(verts) < 3:
            raise sec.error('polygon', f'expected at least 3 vertices, got {len(verts)}')
        edges = np.roll(verts, -1, axis=0) - verts
        cross = edges[:, 0] * np.roll(edges, -1, axis=0)[:, 1] - edges[:, 1] * np.roll(edges, -1, axis=0)[:, 0]
        if np.any(cross <= 0):
            raise sec.error('polygon', 'expected a convex polygon with counter-clockwise '
                                       'vertices (the turn at every vertex must be to the left)')
    if np.any(verts < lo - 1e-12) or np.any(verts > hi + 1e-12):
        raise ScenarioError(sec.source, key, 'obstacle lies (partly) outside the area')
    return Obstacle(verts)


def _free_point(sec, name, world, radius, D):
    """A point that lies in the area and at least ``radius`` from every obstacle."""
    if isinstance(name, tuple):                     # element of a list
        lst, k = name
        p = _as_point(sec, lst, k, D)
        key = f'{sec.key(lst)}[{k}]'
    else:
        p, key = sec.vector(name, D), sec.key(name)
    if not world.in_area(p[None])[0]:
        raise ScenarioError(sec.source, key, f'point {p.tolist()} is outside the area')
    if world.clearance(p[None])[0] < radius:
        raise ScenarioError(sec.source, key, f'point {p.tolist()} is inside an obstacle or '
                                             f'closer than agent_radius {radius} to one')
    return p


def _as_point(sec, lst, k, D):
    return as_vector(sec.list(lst)[k], D, lambda _n, exp: ScenarioError(
        sec.source, f'{sec.key(lst)}[{k}]', exp), k)


def _check_reachable(doc, sc):
    """Every target must be reachable (navigation function finite) from the previous one.

    The NF is finite at a point exactly where it is finite in the point's own cell
    (:meth:`NavigationFunction.value`), so the cell's value is read: the check needs no compiled
    kernel, and the nodes that only read the file (plants, followers) do not load numba."""
    nf = NavigationFunction(sc.world.rasterise(sc.resolution), sc.resolution, sc.world.lo,
                            inflate=sc.agent_radius)
    here = leader_start(sc)
    for k, target in enumerate(sc.targets):
        nf.set_target(target)
        if not np.isfinite(nf.cell_values(nf.cell_of(here))[0]):
            raise ScenarioError(doc.source, f'targets[{k}]', 'target unreachable from '
                                + ('the start' if k == 0 else f'targets[{k - 1}]')
                                + ' for an agent of agent_radius')
        here = target


def leader_start(sc):
    """Virtual-leader position at the start: the agents' centroid minus the slots' centroid."""
    return sc.starts.mean(axis=0) - sc.formations[sc.formation].offsets.mean(axis=0)
