#!/usr/bin/env python3
"""Figures of the deterministic in-process simulators, to show a refactor changed no behaviour.

    python scripts/behaviour_figures.py -o before.json CASE...      # record
    python scripts/behaviour_figures.py --compare before.json -o after.json CASE...

A CASE is ``mission:FILE``, ``map:LAYOUT:SEED`` (the map ``zeppelin-swarm maps --layout LAYOUT
--seed SEED`` writes, with the paper's settings), either with ``@ID@T`` (agent ID's planner
dies at T s), or ``consensus:FILE``. Per case it keeps the simulator's metrics without the
wall-clock ones (``wall_time_s``, ``planner_cycle_ms``, ...; the CPU seconds of each case are
written under ``cpu_s``, never compared) and SHA-256 digests of the raw float64 bytes of every
logged sample (positions, velocities, accelerations, jerks, the leader, each cycle's modes and
templates), so "identical" means bit for bit. ``--compare`` exits 1 and names every
case and key that differs.

To measure another commit, export its tree and run this script there with it first on the path
(``git archive C | tar -x -C /tmp/tree-C; cd /tmp/tree-C; PYTHONPATH=$PWD python
/path/to/behaviour_figures.py ...``); it reads the package from before the issue-12 layers
too (scenario parsers in ``sim/``), so the parent of the refactor can be measured.
"""
import argparse
import hashlib
import json
import sys
import time
from pathlib import Path

import numpy as np

WALL_CLOCK = {'wall_time_s', 'planner_cycle_ms', 'wall_s', 'time_s', 'elapsed_s'}


def _digest(values):
    return hashlib.sha256(np.ascontiguousarray(np.asarray(values, float)).tobytes()).hexdigest()


def _strip(obj):
    if isinstance(obj, dict):
        return {k: _strip(v) for k, v in obj.items() if k not in WALL_CLOCK}
    if isinstance(obj, (list, tuple)):
        return [_strip(v) for v in obj]
    return obj


def mission_case(source, dies=None):
    from zeppelin_swarm.config import Section
    try:
        from zeppelin_swarm.scenario.mission import load_mission, parse_mission
    except ImportError:             # a tree from before the scenario/ layer (issue 12)
        from zeppelin_swarm.sim.mission import load_mission, parse_mission
    from zeppelin_swarm.sim.mission import MissionSim
    if source.startswith('map:'):
        from zeppelin_swarm.planning.maps import generate_map
        from zeppelin_swarm.tools.maps_cli import mission_document
        _, layout, seed = source.split(':')
        doc = mission_document(generate_map(layout, int(seed)))
        scenario = parse_mission(Section(doc, f'<{layout} seed {seed}>'))
    else:
        scenario = load_mission(source)
    sim = MissionSim(scenario, planner_dies=dies)
    metrics = sim.run()
    log = sim.log
    cycles = [[t] + list(modes) + [hash_name(h) for h in heads]
              for t, modes, heads in log['cycles']]
    digests = {k: _digest(log[k]) for k in ('t', 'p', 'v', 'a', 'j', 'leader')}
    digests['cycles'] = _digest(cycles)
    return dict(metrics=_strip(metrics), digests=digests)


def hash_name(name):
    """A template name as a number (for the digest of the per-cycle log)."""
    return int(hashlib.sha256(name.encode()).hexdigest()[:8], 16)


def consensus_case(path):
    try:
        from zeppelin_swarm.scenario.consensus import load_scenario
    except ImportError:             # a tree from before the scenario/ layer (issue 12)
        from zeppelin_swarm.sim.consensus import load_scenario
    from zeppelin_swarm.sim import consensus
    from zeppelin_swarm.sim.consensus import metrics, simulate
    sc = load_scenario(path)
    # designed() tunes an 'auto' epsilon; before issue 12, design() did
    des = (consensus.designed if hasattr(consensus, 'designed') else consensus.design)(sc)
    res = simulate(des)
    digests = {k: _digest(getattr(res, k)) for k in vars(res)
               if isinstance(getattr(res, k), np.ndarray)}
    return dict(metrics=_strip(json.loads(json.dumps(metrics(res), default=float))),
                digests=digests)


def run(case):
    kind, _, rest = case.partition(':')
    if kind in ('mission', 'map'):
        source, *dies = (rest if kind == 'mission' else case).split('@')
        return mission_case(source, (int(dies[0]), float(dies[1])) if dies else None)
    if kind == 'consensus':
        return consensus_case(rest)
    raise SystemExit(f'behaviour_figures: case {case!r}: expected mission:FILE[@ID@T], '
                     'map:LAYOUT:SEED[@ID@T] or consensus:FILE')


def differences(a, b, where=''):
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for k in sorted(set(a) | set(b)):
            out += differences(a.get(k), b.get(k), f'{where}.{k}' if where else k)
        return out
    return [] if a == b else [where]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('cases', nargs='+')
    ap.add_argument('-o', '--output', required=True)
    ap.add_argument('--compare', metavar='BEFORE.json')
    opts = ap.parse_args(argv)
    import zeppelin_swarm
    print('measuring', Path(zeppelin_swarm.__file__).parent, file=sys.stderr)
    figures = {}
    cpu = {}
    for case in opts.cases:
        tic = time.process_time()
        figures[case] = run(case)
        cpu[case] = time.process_time() - tic
        print(case, f'{cpu[case]:.1f} s CPU', json.dumps(figures[case]['digests']), flush=True)
        with open(opts.output, 'w') as fh:       # CPU seconds: reported, never compared
            json.dump(dict(figures, cpu_s=cpu), fh, indent=1, sort_keys=True)
    if opts.compare:
        with open(opts.compare) as fh:
            before = json.load(fh)
        diff = [f'{case}: {key}' for case in opts.cases
                for key in differences(before.get(case), figures[case])]
        for line in diff:
            print('differs:', line)
        print(f'{len(opts.cases)} case(s), {len(diff)} difference(s)')
        return 1 if diff else 0
    return 0


if __name__ == '__main__':
    sys.exit(main())
