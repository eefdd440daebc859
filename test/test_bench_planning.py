"""The benches find their scenario files and can shorten a (frozen) mission: both broke
silently when the benches moved to tools/bench/ and the scenario became frozen (the swarm and
control-loop benches still looked two levels up, in the package), and no test runs the
multi-process benches themselves (they cost minutes)."""
import dataclasses
import os
from types import SimpleNamespace

import pytest

from zeppelin_swarm.scenario.mission import load_mission
from zeppelin_swarm.tools.bench import SCENARIOS, mission_file
from zeppelin_swarm.tools.bench import middleware, ops, view


def test_the_benches_default_mission_is_the_repositorys_scenario_2_and_can_be_shortened():
    path = mission_file(SimpleNamespace())
    assert path.name == 'paper_scenario2.yaml' and os.path.isfile(path), path
    sc = dataclasses.replace(load_mission(path), duration=4.0)
    assert sc.duration == 4.0 and sc.targets is not None


def test_every_bench_scenario_file_exists():
    for path in (SCENARIOS / middleware._LOOP_SCENARIO, ops._SCENARIO, view.SCENARIO,
                 mission_file(SimpleNamespace(), 'paper_scenario1.yaml')):
        assert os.path.isfile(path), path


def test_agents_picks_the_shipped_mission_of_that_size_and_refuses_others():
    for n in (4, 8):
        assert len(load_mission(mission_file(SimpleNamespace(agents=n))).ids) == n
    with pytest.raises(ValueError, match='--agents'):
        mission_file(SimpleNamespace(agents=5))
    with pytest.raises(ValueError, match='not both'):
        mission_file(SimpleNamespace(agents=8, mission='x.yaml'))


def test_the_8_obstacle_bench_map_is_8_m_by_6_m_with_8_obstacles():
    sc = load_mission(SCENARIOS / 'bench_8x6_8obstacles.yaml')
    assert list(sc.world.hi - sc.world.lo) == [8.0, 6.0]
    assert len(sc.world.obstacles) == 8
