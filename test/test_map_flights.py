"""Flights on generated maps (issue 11): safety by construction, not by tuning.

Five seeds per layout, on small maps (5 m x 4 m, one target) so that the twenty flights fit
the test budget, with the paper's settings except a lighter PSO (10 x 10) and 50 Hz control.
Every flight must be safe by the honest outcome (separation >= 2 r, disc clearance >= 0, in
the area, limits kept), from the agents' own trajectories. The seeds (1-5) are not the ones
the planner was developed on (1000-1019).
"""
import copy

import pytest

from zeppelin_swarm.config import Section
from zeppelin_swarm.planning.maps import LAYOUTS, generate_map
from zeppelin_swarm.scenario.mission import parse_mission
from zeppelin_swarm.sim.mission import MissionSim
from zeppelin_swarm.tools.maps_cli import PAPER_SETTINGS, mission_document

pytestmark = pytest.mark.slow

SEEDS = range(1, 6)
QUICK = copy.deepcopy(PAPER_SETTINGS)
QUICK['planner'].update(particles=10, iterations=10)
QUICK['control']['rate_hz'] = 50
QUICK['sim'] = {'duration': 25.0, 'settle_s': 1.0}


def fly(layout, seed):
    m = generate_map(layout, seed, size=(5.0, 4.0), targets=1)
    sc = parse_mission(Section(mission_document(m, QUICK), f'<{layout} {seed}>'))
    return MissionSim(sc).run()['outcome']


@pytest.mark.parametrize('layout', LAYOUTS)
def test_flights_on_generated_maps_are_safe(layout):
    bad = []
    for seed in SEEDS:
        o = fly(layout, seed)
        if not o['safe']:
            bad.append((seed, {k: round(o[k]['value'], 3) for k in
                               ('separation', 'clearance', 'area') if not o[k]['ok']}))
    assert not bad, f'{layout}: unsafe flights (seed, broken figure): {bad}'
