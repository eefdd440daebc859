"""A whole Section 4/5 mission in one process, with the objects the planner and follower nodes use.

Per agent: one :class:`~zeppelin_swarm.planning.cycle.AgentPlanner` (IRIS, Algorithm 2, PSO
leader proposal, formation vote, own MPC) at the planner rate, and a follower running observer
(5) and law (6) on the shifted output (20) against the :class:`ReferenceData` its planner gives,
on a plant (19) with both saturations at the control rate. Between agents a simulated network on
the scenario graph carries the cycle's plain payloads (the same fields the topics carry), with
optional seeded loss and delay. Everything random comes from the scenario's seeds.
"""
import time
from collections import deque
from dataclasses import dataclass, field, replace

import numpy as np

from ..config import Section, load_yaml
from ..core.graph import Graph
from ..core.lowgain import design_follower
from ..core.models import formation_shift, uav_follower, uav_leader
from ..core.steppers import ConsensusLaw, Observer, Plant, sigma_p, sigma_r
from ..core.tracking_bound import tracking_bound
from ..errors import ScenarioError
from ..planning.cycle import (AgentPlanner, CycleSettings, Mode, Plan, as_segments,
                              trajectory_of)
from ..planning.formations import Formations, Template
from ..planning.navigation import FormationNavigation, NavigationFunction
from ..planning.primitives import PrimitiveGenerator
from ..planning.pso import PSOPlanner, distance_to
from ..planning.world import Obstacle, World, box_vertices
from .outcome import flight_outcome

__all__ = ['MissionScenario', 'load_mission', 'parse_mission', 'MissionSim', 'mission_metrics',
           'run_mission', 'formation_sequence',
           'AgentPlanning', 'ReferenceTracker', 'agent_design', 'navigation_function',
           'formation_navigation', 'leader_start', 'reference_timeout_of', 'tracking_tolerance',
           'tracking_bounds']


@dataclass
class MissionScenario:
    """A parsed ``kind: mission`` file (see docs/planning.md for every key)."""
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
    tracking_margin: float = 0.05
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
    scenario = MissionScenario(
        source=doc.source, world=world, resolution=res, targets=None,
        target_radius=target_radius, v_max=v_max, a_max=a_max, j_max=j_max,
        agent_radius=radius, sensing_radius=doc.number('sensing_radius', float('inf'), lo=0,
                                                       lo_open=True),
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
        tracking_margin=planner.number('tracking_margin', 0.05, lo=0),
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
    targets = [_free_point(doc, ('targets', k), world, radius, D)
               for k in range(len(doc.list('targets', min_len=1)))]
    scenario.targets = np.array(targets)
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
    from ..config import as_vector
    return as_vector(sec.list(lst)[k], D, lambda _n, exp: ScenarioError(
        sec.source, f'{sec.key(lst)}[{k}]', exp), k)


def _check_reachable(doc, sc):
    """Every target must be reachable (navigation function finite) from the previous one."""
    nf = NavigationFunction(sc.world.rasterise(sc.resolution), sc.resolution, sc.world.lo,
                            inflate=sc.agent_radius)
    here = leader_start(sc)
    for k, target in enumerate(sc.targets):
        nf.set_target(target)
        if not np.isfinite(nf.value(here[None])[0]):
            raise ScenarioError(doc.source, f'targets[{k}]', 'target unreachable from '
                                + ('the start' if k == 0 else f'targets[{k - 1}]')
                                + ' for an agent of agent_radius')
        here = target


def leader_start(sc):
    """Virtual-leader position at the start: the agents' centroid minus the slots' centroid."""
    return sc.starts.mean(axis=0) - sc.formations[sc.formation].offsets.mean(axis=0)


# -- simulation --------------------------------------------------------------------------------
class _Network:
    """Delivery on the scenario graph with seeded loss and delay (a message later than the
    round deadline misses its round)."""

    def __init__(self, params, in_neighbors):
        self.rng = np.random.default_rng(params['seed'])
        self.p = params
        self.in_neighbors = in_neighbors
        self.sent = self.lost = 0

    def delivered(self):
        self.sent += 1
        p = self.p
        late = p['delay_s'] + p['jitter_s'] * self.rng.random() > p['round_s']
        if late or (p['loss'] > 0 and self.rng.random() < p['loss']):
            self.lost += 1
            return False
        return True


class AgentPlanning:
    """The planning half of agent ``agent_id``: its PSO wrappers and its AgentPlanner.

    Built the same way by the mission simulator and the planner node (one per process there),
    so that both fly the same planners.

    Parameters
    ----------
    sc : MissionScenario
    agent_id : int
        1..N.
    nf : FormationNavigation, optional
        Algorithm 1 for the agent and every template (the leader PSO's cost is the flown
        template's; ``nf.set_target`` aims them all); built from the scenario (aimed at the
        first target) when not given.
    """

    def __init__(self, sc, agent_id, nf=None):
        D = sc.dimension
        self.id, self.sc = int(agent_id), sc
        k = sc.ids.index(self.id)
        self.nf = nf if nf is not None else formation_navigation(sc)
        g = sc.graph
        self.in_neighbors = [j for j in g.in_neighbors(self.id) if j != 0]
        rng = np.random.default_rng([sc.seed, self.id])
        # 10 samples over the 2 s horizon: 0.12 m apart at the leader's 0.6 m/s, inside a
        # convex region the path between two samples leaves their chord by < 1 cm
        common = dict(particles=sc.particles, iterations=sc.iterations, horizon=sc.horizon,
                      samples=sc.samples, agent_radius=sc.agent_radius)
        # Assumption 4: the leader's demand strictly inside the followers' limits
        self.leader_gen = PrimitiveGenerator(D, *sc.leader_limits)
        # the slots keep the agent radius plus the followers' tracking error from the faces
        # a leader that came to rest inside that margin may move out of it (never below r)
        self.leader_pso = PSOPlanner(self.leader_gen, sc.world, rng,
                                     **dict(common, agent_radius=sc.agent_radius
                                            + sc.tracking_margin,
                                            min_radius=sc.agent_radius))
        k_own = sc.agent_fraction
        own = (k_own * sc.v_max, k_own * sc.a_max, k_own * sc.j_max)
        self.own_pso = PSOPlanner(PrimitiveGenerator(D, *own), sc.world, rng, **common)
        # a switch moves the slot offsets with what the leader leaves of the own limits
        transition = tuple(o - l for o, l in zip(own, sc.leader_limits))
        settings = CycleSettings(dimension=D, bounds=sc.world.bounds,
                                 agent_radius=sc.agent_radius, sensing_radius=sc.sensing_radius,
                                 formation_every=int(round(sc.planner_rate / sc.formation_rate)),
                                 dt3=sc.dt3, horizon=sc.horizon, transition_limits=transition,
                                 slot_margin=sc.tracking_margin, peer_timeout=sc.peer_timeout,
                                 peer_dead=sc.peer_dead)
        w0 = np.zeros((4, D))
        w0[0] = leader_start(sc)
        # d rounds per phase reach everyone on a lossless network (Algorithm 2); the slack
        # lets a payload be a round late on the longest path and still reach everyone
        rounds = int(g.follower_diameter) + sc.slack_rounds
        self.planner = AgentPlanner(self.id, k, self.in_neighbors, rounds,
                                    sc.formations, settings, self.propose_leader,
                                    self.plan_agent, (0.0, w0), formation=sc.formation,
                                    lookahead=self.lookahead, reachable=self.nf.reachable,
                                    brake=lambda start: self.own_pso.gen.brake(start).segments,
                                    peers=sc.ids)

    # planner callables (cycle.AgentPlanner) ------------------------------------------------
    def propose_leader(self, t0, start, region, formation, offsets, stop=False):
        """Step 3: PSO for the virtual leader inside the common region with the formation's
        slots (moving in a switch) around every sample, on the template's navigation function.
        A ``stop`` (a peer is lost) comes to rest instead: terminal states at rest, the
        cost-to-go the distance to where the leader's brake from w(t0) stops, so the plan is
        that brake when it keeps the slots in the region and the nearest stop that does when
        it does not.

        When nothing is feasible: the rest of the agreed leader plan, braking at the leader's
        limits where its primitive ends -- the plan whose samples and stop point were checked
        inside its region (the PSO's terminal condition), so following it is the receding
        horizon's recursively feasible fallback. (A brake from w(t0) straight along the
        current velocity is checked against nothing: in Scenario 1's 1.2 m passage it carried
        the square out of the region, no template fitted, and agents braked into a box.)
        """
        pso = self.leader_pso
        along = offsets(t0 + pso.times)
        at_stop = np.vstack([along[-1], offsets([np.inf])[0]])
        progress = (distance_to(self.leader_gen.brake(start[:3]).end[0]) if stop
                    else self.nf[formation].value)
        res = pso.plan(start[:3], progress, region=(region.A, region.b),
                       slots=(along, at_stop), at_rest=stop)
        if res.feasible:
            return Plan(res.cost, True, res.trajectory.segments)
        return Plan(res.cost, False, self._agreed_then_brake(t0, start))

    def _agreed_then_brake(self, t0, start):
        """Segments from t0 of the agreed leader plan followed by the brake from its end."""
        _, pieces = self.planner.leader_from(t0)
        return pieces + tuple(self.leader_gen.brake(trajectory_of(start, pieces).end).segments)

    def lookahead(self, t0, w0, formation):
        """Points 0.5, 1 and 1.5 m down the template's navigation function from the leader."""
        nf = self.nf[formation]
        steps = int(np.ceil(1.5 / nf.resolution)) + 2
        cells = nf.descend(w0[0], max_steps=steps)
        pts = nf.origin + (cells + 0.5) * nf.resolution
        dist = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
        if dist[-1] < 0.5:
            return pts[:0]
        picks = [int(np.searchsorted(dist, x)) for x in (0.5, 1.0, 1.5) if x <= dist[-1]]
        return pts[sorted(set(picks))]

    def plan_agent(self, t0, start, goal, region, peer_plans):
        """The own MPC of an individual flight (and the way back to a slot): PSO towards
        ``goal`` following the slot it belongs to along the agreed leader trajectory, clear of
        the peers' plans (25); when nothing is feasible, the stop at the agent's limits (a
        HOLD)."""
        times = t0 + self.own_pso.times
        peers = [trajectory_of(p.start, p.segments).sample(times - p.start_time)[0]
                 for p in peer_plans.values()]
        t_l, w_l, segs = self.planner.leader
        lead = trajectory_of(w_l, segs)
        offset = goal[0] - lead.sample([t0 + self.sc.horizon - t_l])[0][0]
        track = lead.sample(times - t_l)[0] + offset
        reg = None if region is None else (region.A, region.b)
        res = self.own_pso.plan(start, self.nf.point.value, region=reg, peers=peers,
                                track=track)
        if res.feasible:
            return Plan(res.cost, True, res.trajectory.segments)
        return Plan(res.cost, False, self.own_pso.gen.brake(start).segments)


def formation_navigation(sc):
    """Algorithm 1 for the agent and for every template (its footprint's configuration space),
    inflated by the agent radius, aimed at targets[0]."""
    return FormationNavigation(sc.world.rasterise(sc.resolution), sc.resolution, sc.world.lo,
                               {t.name: t.offsets for t in sc.formations.templates},
                               sc.targets[0], inflate=sc.agent_radius)


def navigation_function(sc):
    """Algorithm 1 on the scenario map, inflated by the agent radius, aimed at targets[0]."""
    return NavigationFunction(sc.world.rasterise(sc.resolution), sc.resolution, sc.world.lo,
                              sc.targets[0], inflate=sc.agent_radius)


def agent_design(sc, agent_id):
    """``(S, Q, FollowerDesign)`` of agent ``agent_id``: models (18)/(19), law (6) with the
    scenario's epsilon, p = a_max and r = j_max (the follower node's and the simulator's)."""
    D = sc.dimension
    S, Q = uav_leader(D)
    A, B, C, W = uav_follower(D)
    return S, Q, design_follower(A, B, C, W, S, Q, sc.epsilon, sc.a_max, sc.j_max,
                                 id=int(agent_id))


class ReferenceTracker:
    """Observer (5) fed by the planner's reference and law (6) on the shifted output (20): the
    follower of one mission agent, as the simulator and the follower node both run it.

    A reference is defined from its ``start_time`` on; one that arrives later (in the node:
    the cycle's compute and communication time after t0, ~0.2 s at 4 Hz) is applied as if it
    had been there from ``start_time``: the observer is rewound to its state at ``start_time``
    (kept for the last ``memory`` seconds) and re-run over the reference. Feeding (5) the
    superseded reference over that lag instead triples the tracking error (Scenario 1: mean
    slot error 0.06 m with the rewind, 0.16 m without, at a 0.2 s lag).

    Parameters
    ----------
    sc : MissionScenario
    agent_id : int
    dt : float
        Control step [s].
    eta0 : (4 D,) or (4, D) array
        Initial estimate of w (p, v, a, j blocks).
    memory : float
        How far back [s] a late reference may still rewind the observer.
    """

    def __init__(self, sc, agent_id, dt, eta0, memory=1.0):
        S, _, self.design = agent_design(sc, agent_id)
        self.D, self.dt = sc.dimension, float(dt)
        self.observer, self.law = Observer(S, sc.mu, dt), ConsensusLaw(self.design)
        self.eta = np.asarray(eta0, float).ravel().copy()
        self.reference = self.traj = None
        self._past = deque(maxlen=int(np.ceil(memory / dt)) + 1)    # (t, eta before step t)
        self._leader_limits, self._stop_gen = sc.leader_limits, None

    def set_reference(self, ref):
        """Take a new :class:`~zeppelin_swarm.planning.cycle.ReferenceData`: the estimate moves
        by the change of slot offset (so that (20) and eta stay consistent, x̃ of (7) does not
        jump), then (5) is re-run from ``ref.start_time`` over the steps already taken."""
        moved = np.zeros_like(self.eta)
        if self.reference is not None:
            moved[:self.D] = self.reference.offset - ref.offset
        self.reference, self.traj = ref, trajectory_of(ref.start, ref.segments)
        past = [t for t, _ in self._past if t >= ref.start_time - 0.5 * self.dt]
        if past:
            self.eta = self._past[len(self._past) - len(past)][1]
            self._past.clear()
        self.eta = self.eta + moved
        for t in past:
            self.step(t)

    def w(self, t):
        """w(t) of (18) the follower tracks: the reference at time t (HOLD without pieces: rest
        at the position where the hold began)."""
        ref = self.reference
        if ref.mode == Mode.HOLD and not ref.segments:
            w = np.zeros_like(ref.start)
            w[0] = ref.start[0]
            return w.ravel()
        return self.traj.leader_state(t - ref.start_time)

    def brake(self, t):
        """The reference has gone stale (its planner died): from ``t`` on, track the
        reference's own state at ``t`` brought to rest at the leader's limits. A planner that
        loses a peer stops the swarm with the leader's brake (``peer_timeout`` after it last
        heard the peer; ``reference_timeout_of`` is that plus one cycle), so the orphaned
        vehicle's slot brakes alike, at about the same time, instead of stopping on its own."""
        ref = self.reference
        if ref.mode == Mode.HOLD and not ref.segments:
            return                                    # already at rest
        w = np.vstack([x[0] for x in self.traj.sample([t - ref.start_time])])
        if self._stop_gen is None:
            self._stop_gen = PrimitiveGenerator(self.D, *self._leader_limits)
        segments = as_segments(self._stop_gen.brake(w[:3]).segments)
        self.set_reference(replace(ref, start_time=t, start=w, segments=segments))

    def step(self, t):
        """Observer (5) from t to t + dt, fed w(t)."""
        self._past.append((t, self.eta))
        self.eta = self.observer.step(self.eta, (), self.w(t))

    def restart(self, x, s):
        """Start the estimate afresh where the vehicle is (when the follower begins tracking, or
        resumes after a hold): eta = (p - offset, v, sigma_p(s), 0) of the state x (2 D,) and
        actuator s (D,), so x̃ of (7) is zero and (5) carries eta to the reference from there.
        (Starting at the reference's w(t) instead, with the vehicle at rest and the leader
        already accelerating, makes law (6) ask for 10x the jerk limit: saturated for ~1 s,
        the slots overshot by 0.3 m in Scenario 1.)"""
        D = self.D
        eta = np.zeros((4, D))
        eta[0] = np.asarray(x[:D], float) - self.reference.offset
        eta[1] = x[D:2 * D]
        eta[2] = sigma_p(np.asarray(s, float), self.design.p)
        self._past.clear()
        self.eta = eta.ravel()

    def command(self, x, s):
        """Law (6) on the shifted output (20): u (D,) from the state x (2 D,), actuator s (D,)."""
        return self.law.command(formation_shift(x, self.reference.offset), s, self.eta)


class _Agent:
    """One agent: planner objects (:class:`AgentPlanning`, as in the planner node) and follower
    objects (:class:`ReferenceTracker`, as in the follower node)."""

    def __init__(self, sc, k, nf):
        D = sc.dimension
        self.id, self.sc, self.nf = sc.ids[k], sc, nf
        self.planning = AgentPlanning(sc, self.id, nf)
        self.planner = self.planning.planner
        dt = 1.0 / sc.control_rate
        self.follower = ReferenceTracker(sc, self.id, dt, self.planner.leader[1])
        self.plant = Plant.from_design(self.follower.design, dt)
        self.x = np.concatenate([sc.starts[k], np.zeros(D)])
        self.s = np.zeros(D)
        self.brake_at = np.inf        # a dead planner's follower brakes its reference then

    def control_step(self, t):
        """One control tick: observer (5) fed by the reference, law (6) on (20), plant (19);
        at ``brake_at`` the follower node's reaction to a stale reference
        (:meth:`ReferenceTracker.brake`)."""
        if t >= self.brake_at:
            self.follower.brake(t)
            self.brake_at = np.inf
        self.follower.step(t)
        u = self.follower.command(self.x, self.s)
        jerk = sigma_r(u, self.sc.j_max)
        self.x, self.s = self.plant.step(self.x, self.s, u)
        return jerk


class MissionSim:
    """N agents, the planner cycle, the network and the followers, stepped at the control rate.

    Parameters
    ----------
    scenario : MissionScenario
    planner_dies : (int, float), optional
        ``(agent_id, t)``: that agent's planner process dies at t (s): from its next cycle it
        sends and receives nothing, and its follower tracks the last reference it got for
        ``reference_timeout`` more seconds, then brakes it, as the follower node does.
    reference_timeout : float, optional
        The follower node's ``reference_timeout`` parameter (s); default, as there: the
        scenario's ``peer_timeout`` plus one planner period.
    """

    def __init__(self, scenario, planner_dies=None, reference_timeout=None):
        sc = self.sc = scenario
        D, N = sc.dimension, len(sc.ids)
        self.nf = formation_navigation(sc)
        g = sc.graph
        in_nb = {i: [j for j in g.in_neighbors(i) if j != 0] for i in sc.ids}
        self.agents = [_Agent(sc, k, self.nf) for k in range(N)]
        self.dies = (None, np.inf) if planner_dies is None else (int(planner_dies[0]),
                                                                   float(planner_dies[1]))
        self.reference_timeout = (reference_timeout_of(sc) if reference_timeout is None
                                  else float(reference_timeout))
        self.head = self.agents[0].planner          # a running agent's planner, for the logs
        self.orphan = None                          # the agent whose planner died
        self.net = _Network(sc.network, in_nb)
        self.out_nb = {j: [i for i in sc.ids if j in in_nb[i]] for j in sc.ids}
        self.target_index = 0
        self.log = dict(t=[], p=[], v=[], a=[], j=[], leader=[], regions=[], timeline=[],
                        cycle_ms=[], slots=[], cycles=[])
        self.reached = []

    # planner cycle ----------------------------------------------------------------------------
    def planner_cycle(self, cycle, t0):
        """One cycle for every agent whose planner runs, round by round over the simulated
        network."""
        obstacles = self.sc.world.obstacle_vertices
        dead, t_dies = self.dies
        running = [a for a in self.agents if a.id != dead or t0 < t_dies]
        if len(running) < len(self.agents) and self.orphan is None:   # it has just died
            self.orphan = self.agents[self.sc.ids.index(dead)]
            # the follower node brakes once its newest reference (stamped at its cycle's t0)
            # is older than reference_timeout
            self.orphan.brake_at = (self.orphan.follower.reference.start_time
                                    + self.reference_timeout)
        outbox, spent = dict.fromkeys(self.sc.ids), {}
        for a in running:
            tic = time.perf_counter()
            pva = np.vstack([a.x.reshape(2, -1), sigma_p(a.s, self.sc.a_max)])
            outbox[a.id] = a.planner.start_cycle(cycle, t0, pva, obstacles)
            spent[a.id] = time.perf_counter() - tic
        for k in range(running[0].planner.rounds(cycle)):
            for a in running:
                tic = time.perf_counter()
                for j in a.planner.in_neighbors:
                    if outbox[j] is not None and self.net.delivered():
                        a.planner.receive(k, j, outbox[j])
                spent[a.id] += time.perf_counter() - tic
            new = dict.fromkeys(self.sc.ids)
            for a in running:
                tic = time.perf_counter()
                new[a.id] = a.planner.finish_round(k)
                spent[a.id] += time.perf_counter() - tic
            outbox = new
        for a in running:                            # plans go to every peer (constraint (25))
            if a.planner.plan is not None:
                for b in running:
                    if b is not a and self.net.delivered():
                        b.planner.receive_plan(a.id, a.planner.plan)
            a.follower.set_reference(a.planner.reference)
        self.log['cycle_ms'] += [1e3 * spent[a.id] for a in running]
        self.head = running[0].planner
        return self.head

    def _advance_target(self, t):
        """Next target once the agreed virtual leader is within target_radius of the current."""
        lead = self.head.leader
        p = trajectory_of(lead[1], lead[2]).sample([t - lead[0]])[0][0]
        if self.target_index < len(self.sc.targets) and \
                np.linalg.norm(p - self.sc.targets[self.target_index]) <= self.sc.target_radius:
            self.reached.append(t)
            self.target_index += 1
            if self.target_index < len(self.sc.targets):
                self.nf.set_target(self.sc.targets[self.target_index])
        return p

    def run(self):
        """Fly until the last target is reached (plus ``settle_s``) or ``sim.duration``."""
        sc = self.sc
        dt = 1.0 / sc.control_rate
        per_cycle = int(round(sc.control_rate / sc.planner_rate))
        steps = int(round(sc.duration * sc.control_rate))
        cycle, end_at = 0, None
        wall = time.perf_counter()
        for n in range(steps):
            t = n * dt
            if n % per_cycle == 0:
                lead_p = self._advance_target(t)
                if end_at is None and self.target_index >= len(sc.targets):
                    end_at = t + sc.settle
                if end_at is not None and t >= end_at:
                    break
                head = self.planner_cycle(cycle, t)
                self._log_cycle(t, head, lead_p)
                cycle += 1
            jerks = [a.control_step(t) for a in self.agents]
            self._log_state(t + dt, jerks)
        self.wall_s = time.perf_counter() - wall
        self.sim_s = t
        return self.metrics()

    # logging and metrics ---------------------------------------------------------------------
    def _log_cycle(self, t, head, lead_p):
        modes = [a.planner.mode for a in self.agents]
        # the template flown or, in a switch, switched to
        self.log['cycles'].append((t, [int(m) for m in modes],
                                   [a.planner.heading or '' for a in self.agents]))
        mode = max(set(modes), key=lambda m: (modes.count(m), -int(m)))
        entry = [round(t, 3), head.heading or '', Mode(mode).name.lower()]
        if not self.log['timeline'] or self.log['timeline'][-1][1:] != entry[1:]:
            self.log['timeline'].append(entry)
        region = getattr(head, 'common', None)
        offsets = head.offsets_at([t])[0]            # the slots (moving in a switch)
        self.log['regions'].append((t, region, np.array([a.x[:self.sc.dimension] for a in self.agents]),
                                    lead_p + offsets))

    def _log_state(self, t, jerks):
        D = self.sc.dimension
        L = self.log
        L['t'].append(t)
        L['p'].append([a.x[:D].copy() for a in self.agents])
        L['v'].append([a.x[D:].copy() for a in self.agents])
        L['a'].append([sigma_p(a.s, self.sc.a_max) for a in self.agents])
        L['j'].append(jerks)
        lead = self.head.leader
        L['leader'].append(trajectory_of(lead[1], lead[2]).sample([t - lead[0]])[0][0])

    def metrics(self):
        return mission_metrics(self.sc, self.log, self.reached, self.net.sent, self.net.lost,
                               self.sim_s, self.wall_s)


def mission_metrics(sc, log, reached, sent, lost, sim_s, wall_s):
    """The metrics of a mission flight (``zeppelin-swarm mission --json``) from its log.

    Parameters
    ----------
    sc : MissionScenario
        The mission flown.
    log : dict
        ``p``, ``v``, ``a``, ``j``: per sample (N, D) positions [m], velocities [m/s],
        accelerations [m/s^2], jerks [m/s^3] (ENU world); ``leader``: per sample (D,) virtual
        leader position [m]; ``cycle_ms``: planner cycle times [ms]; ``timeline``: formation
        entries — as :class:`MissionSim` keeps it, or rebuilt from a recording.
    reached : list of float
        Mission times [s] at which the virtual leader entered each target's radius, in order
        (the paper's rule for the next target; reported as ``leader_reached_at_s``). Whether
        the *swarm* reached a target is judged from the agents' trajectories
        (:func:`~zeppelin_swarm.sim.outcome.flight_outcome`, key ``outcome``):
        ``reached_all_targets``, ``targets_reached_at_s`` and ``mission_time_s`` are its.
    sent, lost : int or None
        Peer messages sent and lost.
    sim_s, wall_s : float
        Mission time flown and wall time taken [s].
    """
    P, V, A, J = (np.array(log[k]) for k in ('p', 'v', 'a', 'j'))      # (T, N, D)
    diff = P[:, :, None, :] - P[:, None, :, :]
    dist = np.linalg.norm(diff, axis=3)
    N = P.shape[1]
    dist[:, np.arange(N), np.arange(N)] = np.inf
    clear = sc.world.clearance(P.reshape(-1, sc.dimension))
    lead = np.array(log['leader'])
    ms = np.array(log['cycle_ms'])

    def vs(x, lim):
        return {'value': float(np.abs(x).max()), 'limit': lim}
    outcome = flight_outcome(
        log['t'], P, V, A, J, targets=sc.targets, target_radius=sc.target_radius,
        tolerance=tracking_tolerance(sc), agent_radius=sc.agent_radius, world=sc.world,
        limits=(sc.v_max, sc.a_max, sc.j_max), leader_reached=reached)
    swarm_at = [tg['swarm_at_s'] for tg in outcome['targets']]
    return {
        'reached_all_targets': outcome['reached_all_targets'],
        'mission_time_s': outcome['mission_time_s'],
        'targets_reached_at_s': [x for x in swarm_at[:swarm_at.index(None)
                                                     if None in swarm_at else None]],
        'leader_reached_at_s': [float(x) for x in reached],
        'outcome': outcome,
        'tracking_bound': tracking_bounds(sc),
        'formation_timeline': log['timeline'],
        'min_inter_agent_distance': float(dist.min()) if N > 1 else None,
        'separation_required': 2 * sc.agent_radius,
        'min_obstacle_clearance': float(clear.min()),
        'agent_radius': sc.agent_radius,
        'max_speed': vs(V, sc.v_max), 'max_accel': vs(A, sc.a_max), 'max_jerk': vs(J, sc.j_max),
        'path_length': {'leader': float(np.linalg.norm(np.diff(lead, axis=0), axis=1).sum()),
                        'agents': [float(x) for x in
                                   np.linalg.norm(np.diff(P, axis=0), axis=2).sum(axis=0)]},
        'planner_cycle_ms': {'p50': float(np.percentile(ms, 50)),
                             'p95': float(np.percentile(ms, 95)), 'max': float(ms.max())},
        'messages': {'sent': sent, 'lost': lost},
        'sim_time_s': float(sim_s), 'wall_time_s': float(wall_s),
    }


def formation_sequence(timeline):
    """The templates of a ``formation_timeline`` in the order flown, repeats merged (a switch
    and the formation after it are one entry; no template: ``'individual'``)."""
    out = []
    for _, name, _ in timeline:
        name = name or 'individual'
        if not out or out[-1] != name:
            out.append(name)
    return out


def tracking_bounds(sc):
    """The tracking bounds [m] of the scenario's followers (item 2a of issue 11), computed from
    their design by :func:`~zeppelin_swarm.core.tracking_bound.tracking_bound` (every agent
    has the same model (19), epsilon, mu and limits, so one design stands for all):

    ``formation``: how far an agent can be from its slot while the virtual leader moves within
    ``leader_limits`` (FORMATION mode); ``own``: while its own MPC plan moves within
    ``agent_fraction`` of the vehicle limits (TRANSITION and INDIVIDUAL modes, the moving slots
    of a switch); ``margin``: the ``tracking_margin`` the planner keeps (hand-set; it covers
    the formation bound but not the own-mode bound when that is larger: then agents flying
    their own plans near an obstacle may come that much closer than the plan)."""
    dt = 1.0 / sc.control_rate
    own = tuple(sc.agent_fraction * x for x in (sc.v_max, sc.a_max, sc.j_max))
    args = (sc.epsilon, sc.mu, dt, sc.a_max, sc.j_max)
    return dict(formation=tracking_bound(*args, sc.leader_limits, sc.dimension),
                own=tracking_bound(*args, own, sc.dimension), margin=sc.tracking_margin)


def tracking_tolerance(sc):
    """How far [m] the agents' centroid may be from the leader's target when the swarm is
    there: the formation tracking bound (:func:`tracking_bounds`). The outcome counts the swarm
    at a target within ``target_radius`` plus this."""
    return tracking_bounds(sc)['formation']


def reference_timeout_of(sc):
    """The follower's default ``reference_timeout`` (s): the peers' ``peer_timeout`` plus one
    planner period, when they stop the swarm for a planner that went silent."""
    return sc.peer_timeout + 1.0 / sc.planner_rate


def run_mission(scenario):
    """Fly ``scenario``; returns ``(metrics dict, MissionSim)``."""
    sim = MissionSim(scenario)
    return sim.run(), sim
