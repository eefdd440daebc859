"""``zeppelin-swarm maps`` (write a random feasible mission map) and ``zeppelin-swarm bench maps``
(fly K seeds per layout, in one process, and score them with the honest outcome).

The map comes from :func:`zeppelin_swarm.planning.maps.generate_map`; everything else in the
file written (agents, formations, graph, limits, control and planner keys) from a *base*: by
default the paper's Section 5 settings as a new user would take them — Scenario 2's file with
only the map changed and the planner's hand tuning (``leader_limits``) left at its default —
or the non-map keys of any mission file (``--base FILE``). The agents start in the base's first
template around the map's start point.
"""
import argparse
import copy
import json
import sys
import time
from pathlib import Path

import numpy as np
import yaml

from ..config import Section, load_yaml
from ..planning.maps import LAYOUTS, generate_map
from ..planning.navigation import NavigationFunction
from ..scenario.mission import leader_start, parse_mission
from ..sim.mission import MissionSim
from .bench import parse_seeds, summarize

__all__ = ['PAPER_SETTINGS', 'mission_document', 'maps_main', 'bench_maps']

#: The paper's settings (Section 5; ``config/scenarios/paper_scenario2.yaml`` without its
#: ``leader_limits`` tuning): eps 0.1, vehicle limits v 2 / a 2 / j 1, PSO 20 x 20, four agents
#: in a square (0.6 m) that may switch to a line, on a ring.
PAPER_SETTINGS = {
    'kind': 'mission', 'resolution': 0.05, 'target_radius': 0.2,
    'limits': {'v_max': 2.0, 'a_max': 2.0, 'j_max': 1.0},
    'agent_radius': 0.1, 'sensing_radius': 2.0,
    'formations': [
        {'name': 'square', 'offsets': [[-0.3, -0.3], [0.3, -0.3], [0.3, 0.3], [-0.3, 0.3]]},
        {'name': 'line', 'offsets': [[-0.45, 0.0], [0.15, 0.0], [0.45, 0.0], [-0.15, 0.0]]}],
    'graph': {'edges': [[0, 1], [1, 2], [2, 3], [3, 4], [4, 1]]},
    'control': {'epsilon': 0.1, 'mu': 8.0, 'rate_hz': 100},
    'planner': {'rate_hz': 4, 'formation_rate_hz': 2, 'horizon_s': 2.0, 'particles': 20,
                'iterations': 20, 'seed': 0},
    'sim': {'duration': 60.0, 'settle_s': 2.0},
}
_MAP_KEYS = ('area', 'obstacles', 'targets', 'agents')


def mission_document(mission_map, base=None):
    """A ``kind: mission`` document (dict) of a generated map and the non-map keys of ``base``.

    Parameters
    ----------
    mission_map : MissionMap
    base : dict, optional
        A mission document; its ``area``, ``obstacles``, ``targets`` and the agents' starts
        are replaced. Default :data:`PAPER_SETTINGS`.
    """
    doc = copy.deepcopy(PAPER_SETTINGS if base is None else base)
    for key in _MAP_KEYS:
        doc.pop(key, None)
    first = doc['formations'][0]
    if 'formation' in doc:
        first = next(f for f in doc['formations'] if f['name'] == doc['formation'])
    offsets = np.asarray(first['offsets'], float)
    starts = mission_map.start + offsets - offsets.mean(axis=0)
    W, H = mission_map.size
    doc.update(area={'min': [0.0, 0.0], 'max': [float(W), float(H)]},
               obstacles=mission_map.obstacles,
               targets=[[round(float(v), 3) for v in p] for p in mission_map.targets],
               agents=[{'id': k + 1, 'start': [round(float(v), 3) for v in p]}
                       for k, p in enumerate(starts)])
    return doc


def _base(path):
    if path is None:
        return None
    doc = load_yaml(path)
    if doc.data.get('kind') != 'mission':
        raise doc.error('kind', 'expected a kind: mission file as --base')
    return doc.data


def _size(text):
    try:
        w, h = (float(v) for v in text.lower().split('x'))
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected WxH in metres (e.g. 8x6), got {text!r}')
    return w, h


def _write(doc, header, path):
    text = yaml.safe_dump(doc, sort_keys=False, default_flow_style=None, width=100)
    Path(path).write_text(''.join(f'# {line}\n' for line in header) + text)


def _describe(m):
    f = m.feasibility
    return (f'{m.layout} map, seed {m.seed}, {m.size[0]:g} x {m.size[1]:g} m, '
            f'{len(m.obstacles)} obstacles, {len(m.targets)} targets: feasible '
            f'(a {f["disc"]:g} m disc connects the start and every target: {f["connected"]}; '
            f'least room at a target {f["target_room"]:.2f} m >= {f["room"]:g} m; '
            f'drawn in {m.attempts} attempt{"s" if m.attempts > 1 else ""})')


def maps_main(argv):
    """Write a random feasible mission map (checked and described on stdout)."""
    ap = argparse.ArgumentParser(prog='zeppelin-swarm maps', description=maps_main.__doc__)
    ap.add_argument('--layout', required=True, choices=LAYOUTS, help='kind of map')
    ap.add_argument('--seed', type=int, required=True, help='seed (integer >= 0)')
    ap.add_argument('-o', '--output', metavar='FILE.yaml', required=True,
                    help='mission file to write')
    ap.add_argument('--size', type=_size, default=(8.0, 6.0), metavar='WxH',
                    help='area in metres (default 8x6; each at least 3)')
    ap.add_argument('--targets', type=int, default=2, metavar='K', help='targets (default 2)')
    ap.add_argument('--base', metavar='MISSION.yaml',
                    help='take agents, formations, graph, limits, control and planner keys from '
                         'this mission file (default: the paper\'s settings)')
    opts = ap.parse_args(argv)
    if opts.seed < 0:
        ap.error(f'--seed: expected an integer >= 0, got {opts.seed}')
    if opts.targets < 1:
        ap.error(f'--targets: expected at least 1, got {opts.targets}')
    if min(opts.size) < 3.0:
        ap.error(f'--size: expected W and H of at least 3 m, got {opts.size[0]:g}x{opts.size[1]:g}')
    base = _base(opts.base)
    try:
        m = generate_map(opts.layout, opts.seed, opts.size, opts.targets)
    except ValueError as exc:
        print(f'zeppelin-swarm maps: error: {exc}', file=sys.stderr)
        return 1
    doc = mission_document(m, base)
    line = _describe(m)
    _write(doc, [f'zeppelin-swarm maps --layout {opts.layout} --seed {opts.seed}', line],
           opts.output)
    print(f'{opts.output}: {line}')
    return 0


def fly_map(layout, seed, size=(8.0, 6.0), targets=2, base=None, out_dir=None):
    """Generate one map, fly it in-process; returns a summary dict of its honest outcome."""
    m = generate_map(layout, seed, size, targets)
    doc = mission_document(m, base)
    source = f'<{layout} seed {seed}>'
    if out_dir is not None:
        path = Path(out_dir) / f'{layout}_{seed}.yaml'
        _write(doc, [_describe(m)], path)
        source = str(path)
    sc = parse_mission(Section(doc, source))
    sim = MissionSim(sc)
    metrics = sim.run()
    o = metrics['outcome']
    bound = lower_bound_time(sc)
    return dict(layout=layout, seed=seed, safe=o['safe'], complete=o['complete'],
                targets_reached=sum(tg['reached'] for tg in o['targets']),
                targets=len(o['targets']),
                min_separation=o['separation']['value'],
                separation_required=o['separation']['limit'],
                min_clearance=o['clearance']['value'],
                limits_ok=all(o[k]['ok'] for k in ('speed', 'accel', 'jerk')),
                mission_time_s=o['mission_time_s'], lower_bound_s=bound,
                time_ratio=(o['mission_time_s'] / bound if o['mission_time_s'] else None),
                leader_reached=len(metrics['leader_reached_at_s']),
                cycle_ms_p95=metrics['planner_cycle_ms']['p95'],
                wall_s=metrics['wall_time_s'])


def lower_bound_time(sc):
    """A lower bound on the mission time [s]: the shortest path of the virtual leader from its
    start through the targets in order, at the vehicle's ``v_max``. The path is Algorithm 1's
    navigation function without its obstacle cost (``obs_weight = 0``: the 8-connected grid
    shortest path, obstacles inflated by the agent radius), divided by 1/cos(22.5 deg) = 1.0824,
    the most an 8-connected grid path can exceed the Euclidean one, so that it is a bound."""
    nf = NavigationFunction(sc.world.rasterise(sc.resolution), sc.resolution, sc.world.lo,
                            inflate=sc.agent_radius, obs_weight=0.0)
    here, length = leader_start(sc), 0.0
    for target in sc.targets:
        nf.set_target(target)
        length += float(nf.value(here[None])[0])
        here = target
    return length / 1.0824 / sc.v_max


def bench_maps(opts):
    """``zeppelin-swarm bench maps``: K seeds per layout flown in-process, success and safety."""
    layouts = opts.layouts.split(',') if opts.layouts else list(LAYOUTS)
    bad = [x for x in layouts if x not in LAYOUTS]
    if bad:
        raise ValueError(f'--layouts: expected some of {",".join(LAYOUTS)}, got {bad}')
    seeds = parse_seeds(opts.seeds or ('1-2' if opts.quick else '1-20'))
    base = _base(opts.base)
    if opts.keep:
        Path(opts.keep).mkdir(parents=True, exist_ok=True)
    rows = []
    for layout in layouts:
        for seed in seeds:
            tic = time.perf_counter()
            row = fly_map(layout, seed, base=base, out_dir=opts.keep)
            row['wall_s'] = time.perf_counter() - tic
            rows.append(row)
            if opts.verbose:
                print(json.dumps(row), file=sys.stderr)
    ratios = [r['time_ratio'] for r in rows if r['time_ratio'] is not None]
    per_layout = {}
    for layout in layouts:
        sel = [r for r in rows if r['layout'] == layout]
        per_layout[layout] = dict(
            flights=len(sel), safe=sum(r['safe'] for r in sel),
            complete=sum(r['complete'] for r in sel),
            min_separation=min(r['min_separation'] for r in sel),
            min_clearance=min(r['min_clearance'] for r in sel))
    return summarize(
        'maps', 'x', ratios, what='mission time / lower bound (shortest leader path at v_max)',
        flights=len(rows), seeds=seeds, layouts=layouts,
        safe=sum(r['safe'] for r in rows), complete=sum(r['complete'] for r in rows),
        success_rate=sum(r['complete'] for r in rows) / max(len(rows), 1),
        min_separation=min(r['min_separation'] for r in rows),
        separation_required=min(r['separation_required'] for r in rows),
        min_clearance=min(r['min_clearance'] for r in rows),
        per_layout=per_layout, runs=rows)
