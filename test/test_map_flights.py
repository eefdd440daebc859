"""Flights on generated maps (issue 11): safety by construction, not by tuning.

Five seeds per layout (1-5, fixed before any of their flights was looked at; the planner was
developed on seeds 1000-1019), on small maps (5 m x 4 m, one target) so that the twenty flights
cost what they must, with the paper's settings except a lighter PSO (10 x 10) and 50 Hz control.
Every flight must be safe by the honest outcome (separation >= 2 r, disc clearance >= 0, in the
area, limits kept), from the agents' own trajectories: a hard assert on every seed. Every flight
must also be complete (the swarm's centroid at the target); a seed that is safe but not complete
is marked ``xfail(strict=True)`` with what it does, and named in docs/planning.md.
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

#: (layout, seed) flown safely but not to the end, with what was seen; strict: a fix shows
INCOMPLETE = {
    # first run of this test, 2026-12-22 (code of the issue 11 merge): every flight safe; these
    # four did not bring the swarm to the target in the 25 s of the quick settings
    ('zigzag', 2): 'safe; the swarm short of its one target after 25 s (quick settings)',
    ('zigzag', 4): 'safe; the swarm short of its one target after 25 s (quick settings)',
    ('forest', 2): 'safe; the swarm short of its one target after 25 s (quick settings)',
    ('forest', 5): 'safe; the swarm short of its one target after 25 s (quick settings)',
}


def fly(layout, seed):
    m = generate_map(layout, seed, size=(5.0, 4.0), targets=1)
    sc = parse_mission(Section(mission_document(m, QUICK), f'<{layout} {seed}>'))
    return MissionSim(sc).run()['outcome']


def cases():
    for layout in LAYOUTS:
        for seed in SEEDS:
            why = INCOMPLETE.get((layout, seed))
            marks = ([pytest.mark.xfail(strict=True, raises=AssertionError,
                                        reason=f'issue 11: {why}')] if why else [])
            yield pytest.param(layout, seed, marks=marks, id=f'{layout}-{seed}')


@pytest.mark.parametrize('layout, seed', list(cases()))
def test_a_flight_on_a_generated_map_is_safe_and_complete(layout, seed):
    o = fly(layout, seed)
    broken = {k: round(o[k]['value'], 3) for k in
              ('separation', 'clearance', 'area', 'speed', 'accel', 'jerk') if not o[k]['ok']}
    # safety is never expected to fail: pytest.fail is no AssertionError, so no xfail covers it
    if broken:
        pytest.fail(f'{layout} {seed}: unsafe flight, broken figures {broken}', pytrace=False)
    missed = [k for k, tg in enumerate(o['targets']) if not tg['reached']]
    assert o['complete'], f'{layout} {seed}: safe, but targets {missed} missed by the swarm'
