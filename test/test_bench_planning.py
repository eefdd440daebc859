"""The planning benches find their scenario files and can shorten a (frozen) mission: both
broke silently when the benches moved to tools/bench/ and the scenario became frozen, and no
test runs the benches themselves (they cost minutes)."""
import dataclasses
import os

from zeppelin_swarm.scenario.mission import load_mission
from zeppelin_swarm.tools.bench.planning import _scenario


def test_the_benches_default_mission_is_the_repositorys_scenario_2_and_can_be_shortened():
    path = _scenario('paper_scenario2.yaml')
    assert os.path.isfile(path), path
    sc = dataclasses.replace(load_mission(path), duration=4.0)
    assert sc.duration == 4.0 and sc.targets is not None


def test_the_8_obstacle_bench_map_is_8_m_by_6_m_with_8_obstacles():
    sc = load_mission(_scenario('bench_8x6_8obstacles.yaml'))
    assert list(sc.world.hi - sc.world.lo) == [8.0, 6.0]
    assert len(sc.world.obstacles) == 8
