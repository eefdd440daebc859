"""Planning benchmarks (``zeppelin-swarm bench iris|navigation-function|planner-cycle|mission``)."""
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from ...planning.intersection import _MEMO, remove_redundant
from ...planning.iris import MaxVolumeEllipsoid, iris_region
from ...planning.navigation import NavigationFunction
from ...planning.world import World, box_vertices
from ...scenario.mission import load_mission
from ...sim.mission import MissionSim, run_mission
from ..faults import brake_gaps_when_known

from . import SCENARIOS, mission_file, parse_seeds, summarize

__all__ = ['iris', 'navigation_function', 'planner_cycle', 'mission']


def iris(opts):
    """One IRIS region on a 6 m x 5 m map with 20 random box obstacles (goal: <= 10 ms).

    A fresh seeded map and free seed per sample (the first few calls warm up imports and
    caches). Also reported: one maximum-volume ellipsoid solve (Clarabel called directly) on
    each final polytope, and one redundancy removal of it (Algorithm 2's step).
    """
    rng = np.random.default_rng(0)
    n = 20 if opts.quick else 200
    cases = []
    while len(cases) < n:
        centres = rng.uniform([0, 0], [6, 5], (20, 2))
        half = rng.uniform(0.1, 0.35, (20, 2))
        world = World([0, 0], [6, 5], [box_vertices(c - h, c + h) for c, h in zip(centres, half)])
        seed = rng.uniform([0.1, 0.1], [5.9, 4.9])
        if world.clearance(seed)[0] > 0.05:
            cases.append((seed, world.obstacle_vertices, world.bounds))
    for case in cases[:5]:
        iris_region(*case)                                   # warm-up
    ellipsoid = MaxVolumeEllipsoid(2)
    samples, solves, reductions, iterations, faces = [], [], [], [], []
    for case in cases:
        tic = time.perf_counter()
        region = iris_region(*case)
        samples.append(1e3 * (time.perf_counter() - tic))
        iterations.append(region.iterations)
        faces.append(len(region.b))
        tic = time.perf_counter()
        ellipsoid.solve(region.A, region.b)
        solves.append(1e3 * (time.perf_counter() - tic))
        _MEMO.clear()                                        # time the work, not the memo
        tic = time.perf_counter()
        remove_redundant(region.A, region.b)
        reductions.append(1e3 * (time.perf_counter() - tic))
    return summarize('iris', 'ms', samples, obstacles=20, dimension=2, goal_ms=10.0,
                     iterations_mean=float(np.mean(iterations)),
                     halfspaces_mean=float(np.mean(faces)),
                     ellipsoid_solve_ms_median=float(np.median(solves)),
                     remove_redundant_ms_median=float(np.median(reductions)))


def navigation_function(opts):
    """Algorithm 1 (EDT + graph weights + Dijkstra) on 120 x 100 (2-D, 8-connected) and
    120 x 100 x 40 (3-D, 26-connected, the default; 18 and 6 also timed) grids with random
    boxes, a fresh map object and target per sample (goals: 5 ms and 250 ms). The grid graph
    structure is shared per grid shape, so it is built once before timing (a map change only
    sets the weights)."""
    rng = np.random.default_rng(0)
    out = {}
    cases = (((120, 100), None, 10 if opts.quick else 50),
             ((120, 100, 40), None, 2 if opts.quick else 5),
             ((120, 100, 40), 18, 2 if opts.quick else 5),
             ((120, 100, 40), 6, 2 if opts.quick else 5))
    grids = {}
    for shape, conn, n in cases:
        if shape not in grids:
            grid = np.zeros(shape, bool)
            for _ in range(20):
                lo = rng.integers(0, np.array(shape) - 10)
                grid[tuple(slice(a, a + int(rng.integers(3, 10))) for a in lo)] = True
            grids[shape] = grid
        grid = grids[shape]
        free = np.argwhere(~grid)
        NavigationFunction(grid, 0.05, np.zeros(len(shape)), connectivity=conn)   # structure
        samples = []
        for _ in range(n):
            target = (free[rng.integers(len(free))] + 0.5) * 0.05
            tic = time.perf_counter()
            NavigationFunction(grid, 0.05, np.zeros(len(shape)), target, inflate=0.1,
                               connectivity=conn)
            samples.append(1e3 * (time.perf_counter() - tic))
        key = 'x'.join(map(str, shape)) + ('' if conn is None else f'@{conn}')
        out[key] = summarize(f'navigation-function {key}', 'ms', samples)
    first = out['120x100']
    return dict(first, goal_ms={'120x100': 5.0, '120x100x40': 250.0}, grids=out)


def planner_cycle(opts):
    """One planner cycle of one agent on the Scenario 2 map, or on ``--mission FILE`` (IRIS +
    Algorithm 2 merge + PSO 20 x 20 + formation test), timed per agent while the swarm flies
    the mission in-process (goal p95 <= 25 ms); ``pso_ms_mean`` is the PSO's part (leader
    proposal and own MPC, with its navigation-function lookups) per agent cycle. ``--clock cpu``
    times each cycle by the process's CPU time instead of the wall clock (the figure a loaded
    shared host does not inflate by waiting; the PSO figures stay wall time)."""
    path = mission_file(opts)
    sc = replace(load_mission(path), duration=4.0 if opts.quick else 30.0)
    cpu = getattr(opts, 'clock', 'wall') == 'cpu'
    sim = MissionSim(sc, cycle_clock=time.process_time if cpu else time.perf_counter)
    sim.run()
    cycles = len(sim.log['cycle_ms'])
    pso_ms = 1e3 * sum(a.planning.leader_pso.seconds + a.planning.own_pso.seconds
                       for a in sim.agents) / cycles
    return summarize('planner-cycle', 'ms', sim.log['cycle_ms'], goal_p95_ms=25.0,
                     clock='cpu (process time)' if cpu else 'wall',
                     mission=Path(path).name, obstacles=len(sc.world.obstacles),
                     agents=len(sc.ids), particles=sc.particles, iterations=sc.iterations,
                     pso_ms_mean=pso_ms,
                     pso_share=pso_ms / max(float(np.mean(sim.log['cycle_ms'])), 1e-12))


def mission(opts):
    """A whole mission in one process (Scenario 2, or ``--mission`` / ``--agents``): real-time
    factor sim time / wall time (goal >= 5), and what the swarm did (its outcome: targets,
    separation, clearance)."""
    path = mission_file(opts)
    sc = load_mission(path)
    if opts.quick:
        sc = replace(sc, duration=3.0)
    metrics, _ = run_mission(sc)
    factor = metrics['sim_time_s'] / metrics['wall_time_s']
    outcome = metrics['outcome']
    return summarize('mission', 'x real time', [factor], goal=5.0, mission=Path(path).name,
                     agents=len(sc.ids), sim_time_s=metrics['sim_time_s'],
                     wall_time_s=metrics['wall_time_s'],
                     reached_all_targets=metrics['reached_all_targets'],
                     mission_time_s=metrics['mission_time_s'], safe=outcome['safe'],
                     min_separation_m=outcome['separation']['value'],
                     min_clearance_m=outcome['clearance']['value'],
                     planner_cycle_ms=metrics['planner_cycle_ms'])


def _random_faults(opts, default_seeds, window):
    """``(mission name, scenario, seed, agent, time [s])`` per seed (``--seeds`` or
    ``default_seeds``) for Scenario 1 then 2 (``--quick``: the first seed, Scenario 1 only, a
    check that the bench runs): the agent drawn from the mission's, the time uniform in
    ``window``, from ``default_rng(seed)``."""
    seeds = parse_seeds(opts.seeds) if getattr(opts, 'seeds', None) else list(default_seeds)
    names = ('paper_scenario1.yaml', 'paper_scenario2.yaml')
    if opts.quick:
        seeds, names = seeds[:1], names[:1]
    for name in names:
        base = load_mission(SCENARIOS / name)
        for seed in seeds:
            rng = np.random.default_rng(seed)
            yield name, base, seed, int(rng.choice(base.ids)), float(rng.uniform(*window))


def planner_deaths(opts):
    """A planner that dies at a random time (in-process, ``MissionSim(planner_dies=...)``):
    for each seed, a random agent of Scenario 1 and of Scenario 2 loses its planner at a time
    drawn in [2, 14] s (its follower flies the last reference, then brakes); the flight runs
    8 s more. Reports each flight's least separation and clearance and how many kept 2 r
    (goal: all). Seeds 100-111 by default (``--seeds``); ``--quick`` flies one (Scenario 1)."""
    flights = []
    for name, base, seed, who, when in _random_faults(opts, range(100, 112), (2.0, 14.0)):
        m = MissionSim(replace(base, duration=when + 8.0), planner_dies=(who, when)).run()
        flights.append(dict(mission=name, seed=seed, agent=who, dies_at_s=round(when, 2),
                            min_separation=m['min_inter_agent_distance'],
                            min_clearance=m['min_obstacle_clearance'],
                            safe=bool(m['outcome']['safe'])))
    safe = [f['safe'] for f in flights]
    return summarize('planner-deaths', 'm', [f['min_separation'] for f in flights],
                     separation_required=2 * base.agent_radius, flights=len(flights),
                     safe=int(sum(safe)), unsafe=[f for f in flights if not f['safe']],
                     goal='every flight safe')


def partitions(opts):
    """An agent cut off from the others for 3 s at a random time, under 10 % loss (in-process,
    ``MissionSim(partition=...)``, the fault flight of ``test_hosts.py`` in one process): per
    seed a random agent of Scenario 1 and of Scenario 2 hears no peer and is heard by none
    from a time drawn in [4, 16] s, every other peer message lost with probability 0.1
    (seeded by the seed), ``peer_dead`` 6 s (a 3 s silence is no death); the whole mission is
    flown. Per flight: the least separation and clearance, whether it is safe and complete.
    Goal: every flight safe and complete. Seeds 300-311 by default (``--seeds``); ``--quick``
    flies one (Scenario 1) and 8 s past the cut."""
    flights = []
    for name, base, seed, who, when in _random_faults(opts, range(300, 312), (4.0, 16.0)):
        sc = replace(base, network=dict(base.network, loss=0.1, seed=seed),
                     peer_dead=max(6.0, base.peer_timeout))
        if opts.quick:
            sc = replace(sc, duration=min(sc.duration, when + 8.0))
        m = MissionSim(sc, partition=([who], when, when + 3.0)).run()
        flights.append(_flight(name, seed, who, m, cut_at_s=round(when, 2)))
    return _safe_and_complete('partitions', flights, base)


def _flight(name, seed, who, m, **when):
    """One flight's row of a fault bench: the mission, seed, agent, the fault's time
    (``when``), least separation and clearance [m], safe, complete."""
    return dict(mission=name, seed=seed, agent=who, **when,
                min_separation=m['min_inter_agent_distance'],
                min_clearance=m['min_obstacle_clearance'], safe=bool(m['outcome']['safe']),
                complete=bool(m['reached_all_targets']))


def _safe_and_complete(bench, flights, base):
    """The JSON of a fault bench whose goal is every flight safe and complete."""
    return summarize(bench, 'm', [f['min_separation'] for f in flights],
                     separation_required=2 * base.agent_radius, flights=len(flights),
                     safe=sum(f['safe'] for f in flights),
                     complete=sum(f['complete'] for f in flights),
                     unsafe=[f for f in flights if not f['safe']],
                     incomplete=[f for f in flights if not f['complete']],
                     goal='every flight safe and complete')


def follower_deaths(opts):
    """A follower that dies at a random time and is restarted 2 s later (in-process,
    ``MissionSim(follower_dies=...)``, the follower kill of ``test_restarts.py`` at any moment):
    per seed a random agent of Scenario 1 and of Scenario 2 loses its follower at a time drawn
    in [2, 16] s; its vehicle flies the last command for the failsafe's hold, then brakes to
    rest by itself at the leader's limits, its planner gets the state stale 0.25 s after the
    death (the plant's ``command_timeout``), holds and stops the swarm, and rejoins once the
    new follower flies the vehicle. The whole mission is flown. Per flight: the least
    separation and clearance, whether it is safe and complete. Goal: every flight safe and
    complete. Seeds 400-411 by default (``--seeds``); ``--quick`` flies one (Scenario 1) and
    8 s past the death."""
    flights = []
    for name, base, seed, who, when in _random_faults(opts, range(400, 412), (2.0, 16.0)):
        sc = replace(base, duration=min(base.duration, when + 8.0)) if opts.quick else base
        m = MissionSim(sc, follower_dies=(who, when, when + 2.0)).run()
        flights.append(_flight(name, seed, who, m, dies_at_s=round(when, 2)))
    return _safe_and_complete('follower-deaths', flights, base)


def vehicle_lost(opts):
    """A vehicle whose link is lost for 3 s at a random time (in-process, ``MissionSim(
    vehicle_lost=...)``): per seed a random agent of Scenario 1 and of Scenario 2 stops dead
    at a time drawn in [4, 16] s (its planner gets its state stale 0.5 s later, holds and stops
    the swarm; back after 3 s, it rejoins); the whole mission is flown. Per flight: the least
    separation, whether the mission completed, and :func:`~zeppelin_swarm.tools.faults.
    brake_gaps` once the loss can be known (:func:`~zeppelin_swarm.tools.faults.
    loss_known_at`): ``avoidable`` when every other agent, braking then at its own limits,
    stops 2 r clear of the stopped vehicle. Goal: every avoidable flight safe (a
    dead stop within another agent's braking distance is beyond any brake). Seeds 200-211
    by default (``--seeds``); ``--quick`` flies one (Scenario 1)."""
    flights = []
    for name, base, seed, who, when in _random_faults(opts, range(200, 212), (4.0, 16.0)):
        sep = 2 * base.agent_radius
        sc = replace(base, duration=min(base.duration, when + 8.0)) if opts.quick else base
        sim = MissionSim(sc, vehicle_lost=(who, when, when + 3.0))
        m = sim.run()
        gaps = brake_gaps_when_known(sc, sim.log, when, who, sim.link_timeout)
        flights.append(_flight(name, seed, who, m, lost_at_s=round(when, 2),
                               brake_gap=min(gaps.values()),
                               avoidable=min(gaps.values()) >= sep))
    avoidable = [f for f in flights if f['avoidable']]
    return summarize('vehicle-lost', 'm', [f['min_separation'] for f in flights],
                     separation_required=sep, flights=len(flights),
                     safe=sum(f['safe'] for f in flights),
                     complete=sum(f['complete'] for f in flights),
                     avoidable=len(avoidable), avoidable_safe=sum(f['safe'] for f in avoidable),
                     unsafe=[f for f in flights if not f['safe']],
                     goal='every avoidable flight safe')
