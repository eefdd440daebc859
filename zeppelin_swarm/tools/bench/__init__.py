"""``zeppelin-swarm bench NAME``: benchmarks that print one JSON object each.

Every result has at least ``name, unit, n, median, p95, p99, max`` (DESIGN.md) and a ``machine``
block. Benchmarks live beside the code they measure and are registered here as
``'module:function'``; the function takes parsed options and returns the result dict
(use :func:`summarize`).
"""
import argparse
import json
import os
import platform
import sys
from pathlib import Path

import numpy as np

from ...cli import load

__all__ = ['BENCHES', 'summarize', 'parse_seeds', 'machine', 'main']

BENCHES = {
    'follower-tick': 'zeppelin_swarm.tools.bench.core:follower_tick',
    'simulate': 'zeppelin_swarm.tools.bench.core:simulate',
    'dds-latency': 'zeppelin_swarm.tools.bench.middleware:dds_latency',
    'control-loop': 'zeppelin_swarm.tools.bench.middleware:control_loop',
    'navigation-function': 'zeppelin_swarm.tools.bench.planning:navigation_function',
    'iris': 'zeppelin_swarm.tools.bench.planning:iris',
    'planner-cycle': 'zeppelin_swarm.tools.bench.planning:planner_cycle',
    'mission': 'zeppelin_swarm.tools.bench.planning:mission',
    'planner-deaths': 'zeppelin_swarm.tools.bench.planning:planner_deaths',
    'vehicle-lost': 'zeppelin_swarm.tools.bench.planning:vehicle_lost',
    'follower-deaths': 'zeppelin_swarm.tools.bench.planning:follower_deaths',
    'partitions': 'zeppelin_swarm.tools.bench.planning:partitions',
    'swarm': 'zeppelin_swarm.tools.bench.swarm:swarm',
    'bridge': 'zeppelin_swarm.tools.bench.vehicle:bridge',
    'maps': 'zeppelin_swarm.tools.maps_cli:bench_maps',
    'estop': 'zeppelin_swarm.tools.bench.ops:estop',
    'view': 'zeppelin_swarm.tools.bench.view:view',
}


def summarize(name, unit, samples, **extra):
    """The common result record for ``samples`` (a sequence of numbers in ``unit``)."""
    x = np.asarray(samples, dtype=float)
    if x.size == 0:
        stats = dict(n=0, median=None, p95=None, p99=None, max=None)
    else:
        stats = dict(n=int(x.size), median=float(np.median(x)), p95=float(np.percentile(x, 95)),
                     p99=float(np.percentile(x, 99)), max=float(x.max()))
    return dict(name=name, unit=unit, **stats, **extra)


def parse_seeds(text):
    """``'1-20'`` or ``'3,5,8'`` (or both, comma-separated) -> list of seeds (ints >= 0)."""
    out = []
    for part in str(text).split(','):
        lo, _, hi = part.strip().partition('-')
        a, b = int(lo), int(hi) if hi else int(lo)
        if a < 0 or b < a:
            raise ValueError(part)
        out += list(range(a, b + 1))
    return out


def _scenarios():
    """The shipped mission and study files: the source tree's ``config/scenarios`` (this file
    is ``zeppelin_swarm/tools/bench/__init__.py``), else the installed share directory."""
    here = Path(__file__).resolve().parents[3] / 'config' / 'scenarios'
    return here if here.is_dir() else Path(sys.prefix) / 'share/zeppelin_swarm/config/scenarios'


SCENARIOS = _scenarios()
AGENTS = {4: 'paper_scenario2.yaml', 8: 'eight_agents.yaml'}


def mission_file(opts, default='paper_scenario2.yaml'):
    """The mission a benchmark flies: ``--mission FILE``, else the shipped one of ``--agents N``
    (:data:`AGENTS`), else ``config/scenarios/DEFAULT``."""
    path, agents = getattr(opts, 'mission', None), getattr(opts, 'agents', None)
    if path and agents:
        raise ValueError('give --mission or --agents, not both')
    if path:
        return Path(path)
    if agents is not None and agents not in AGENTS:
        raise ValueError(f'--agents: expected one of {sorted(AGENTS)} (a shipped mission), got '
                         f'{agents}; fly another with --mission FILE')
    return SCENARIOS / (AGENTS[agents] if agents is not None else default)


def machine():
    """What the benchmark ran on (goes in the README table beside the figures)."""
    model = ''
    try:
        with open('/proc/cpuinfo') as f:
            model = next((ln.split(':', 1)[1].strip() for ln in f if ln.startswith('model name')), '')
    except OSError:
        pass
    return dict(cpu=model or platform.processor(), cores=os.cpu_count(),
                python=platform.python_version(), system=platform.platform())


def main(argv):
    parser = argparse.ArgumentParser(prog='zeppelin-swarm bench',
                                     description='Run one benchmark and print its result as one '
                                                 'JSON object.')
    parser.add_argument('name', nargs='?', metavar='NAME', help='benchmark to run (see --list)')
    parser.add_argument('--list', action='store_true', help='name every benchmark and exit')
    parser.add_argument('--json', action='store_true',
                        help='accepted for symmetry; the output is always JSON')
    parser.add_argument('--quick', action='store_true',
                        help='fewer repetitions (used by the tests to check the command works)')
    parser.add_argument('--mission', metavar='MISSION.yaml',
                        help='planner-cycle, mission, swarm: fly this mission file (default: '
                             'Scenario 2)')
    parser.add_argument('--agents', type=int, metavar='N',
                        help='planner-cycle, mission, swarm: fly the shipped mission of N agents '
                             '(4: Scenario 2, 8: config/scenarios/eight_agents.yaml)')
    parser.add_argument('--container', action='store_true',
                        help="swarm: each agent's plant and follower in one process (the "
                             'container node), its planner apart, instead of one process per '
                             'node')
    parser.add_argument('--clock', choices=('wall', 'cpu'), default='wall',
                        help='planner-cycle: time each cycle by the wall clock (default) or by '
                             'the process\'s CPU time')
    maps = parser.add_argument_group('maps', 'options of bench maps')
    maps.add_argument('--seeds', metavar='A-B[,C...]', help='seeds per layout (default 1-20); planner-deaths: seeds (default 100-111); vehicle-lost: seeds (default 200-211); partitions: seeds (default 300-311)')
    maps.add_argument('--layouts', metavar='L[,L...]', help='layouts (default: all four)')
    maps.add_argument('--base', metavar='MISSION.yaml', help='non-map keys from this mission '
                      'file (default: the paper\'s settings)')
    maps.add_argument('--keep', metavar='DIR', help='also write each map flown there')
    maps.add_argument('--verbose', action='store_true', help='one JSON line per flight on stderr')
    opts = parser.parse_args(argv)
    if opts.list:
        print('\n'.join(BENCHES))
        return 0
    if not opts.name:
        parser.error('name a benchmark: ' + ', '.join(BENCHES))
    if opts.name not in BENCHES:
        print(f'zeppelin-swarm bench: unknown benchmark {opts.name!r}; one of: '
              + ', '.join(BENCHES), file=sys.stderr)
        return 2
    try:
        result = load(BENCHES[opts.name])(opts)
    except ValueError as exc:
        print(f'zeppelin-swarm bench {opts.name}: error: {exc}', file=sys.stderr)
        return 2
    result['machine'] = machine()
    print(json.dumps(result))
    return 0
