"""A region is free of every obstacle, not only the seen ones (issue 11, item 2b): IRIS sees
only obstacles within sensing_radius, so the planner cuts every region to the polytope
inscribed in the sensing ball; an obstacle beyond the range can then not lie in it."""
import numpy as np
import pytest

from zeppelin_swarm.planning.intersection import Polytope
from zeppelin_swarm.planning.iris import iris_region
from zeppelin_swarm.planning.safety import sensed_bounds
from zeppelin_swarm.planning.world import World, box_vertices


def sensed(world, own, R):
    return sensed_bounds(world.bounds, own, R)


def points_in(poly, world, n=60):
    xs = [np.linspace(world.lo[k], world.hi[k], n) for k in range(world.dimension)]
    pts = np.stack(np.meshgrid(*xs, indexing='ij'), -1).reshape(-1, world.dimension)
    return pts[poly.contains(pts)]


@pytest.mark.parametrize('seed', range(6))
def test_a_region_cut_to_the_sensing_range_holds_no_unseen_obstacle(seed):
    rng = np.random.default_rng([seed, 11])
    R = 2.0
    own = np.array([1.0, 3.0])
    # a wall across the way, 2.2-2.8 m ahead (unseen), and a few boxes beyond it
    wall = box_vertices([own[0] + rng.uniform(2.2, 2.8), 0.0], [own[0] + 3.3, 6.0])
    boxes = []
    while len(boxes) < 3:
        c = rng.uniform([4.8, 0.5], [7.5, 5.5])
        boxes.append(box_vertices(c - 0.2, c + 0.2))
    world = World([0.0, 0.0], [8.0, 6.0], [wall] + boxes)
    plain = iris_region(own, world.obstacle_vertices, world.bounds, sensing_radius=R,
                        sensing_centre=own)
    cut = iris_region(own, world.obstacle_vertices, sensed(world, own, R), sensing_radius=R,
                      sensing_centre=own)
    inside_plain = points_in(plain.polytope, world)
    inside_cut = points_in(cut.polytope, world)
    # the area-bounded region reaches into the unseen wall (what the cut is for) ...
    assert (world.clearance(inside_plain) < 0).any()
    # ... the cut one holds no point of any obstacle, and lies within R of the agent
    assert len(inside_cut) and (world.clearance(inside_cut) > 0).all()
    assert np.linalg.norm(inside_cut - own, axis=1).max() <= R


def test_the_sensing_polytope_is_inscribed_in_the_ball():
    world = World([0.0, 0.0], [20.0, 20.0])
    A, b = sensed(world, np.array([10.0, 10.0]), 2.0)
    poly = Polytope(A, b)
    ang = np.linspace(0, 2 * np.pi, 721)
    ring = np.array([10.0, 10.0]) + 2.0001 * np.stack([np.cos(ang), np.sin(ang)], 1)
    assert not poly.contains(ring).any()                     # nothing beyond R
    assert poly.contains(np.array([10.0, 10.0]) + 1.84 * np.stack(
        [np.cos(ang), np.sin(ang)], 1)).all()                # everything within R cos(pi/8)


@pytest.mark.parametrize('seed', range(40))
def test_sensing_shortfall_says_exactly_when_the_sensed_areas_can_hold_a_template(seed):
    """With every agent at its slot, the intersection of the agents' sensed areas holds the
    slots widened by r (the real fit test) if and only if the shortfall is 0; and the least
    radius it names is the threshold."""
    from zeppelin_swarm.planning.formations import fits
    from zeppelin_swarm.planning.safety import sensing_shortfall
    rng = np.random.default_rng(1000 + seed)
    D = 2 if seed % 4 else 3
    offsets = rng.uniform(-1.5, 1.5, (int(rng.integers(2, 9)), D))
    r = float(rng.uniform(0.05, 0.3))
    world = World([-50.0] * D, [50.0] * D)
    p = rng.uniform(-5, 5, D)

    def holds(R):
        rows = [sensed_bounds(world.bounds, p + o, R) for o in offsets]
        poly = Polytope(np.vstack([A for A, _ in rows]), np.concatenate([b for _, b in rows]))
        return fits(offsets, poly, p, r)

    R = float(rng.uniform(0.5, 6.0))
    short, normal, width, least = sensing_shortfall(offsets, R, r)
    assert holds(R) == (short == 0.0)
    assert np.isclose(np.linalg.norm(normal), 1.0) and width > 0
    assert holds(least * (1 + 1e-6)) and not holds(least * (1 - 1e-3))


def test_a_mission_template_no_sensed_area_can_hold_is_refused_naming_it(tmp_path):
    import yaml
    from pathlib import Path
    from zeppelin_swarm.errors import ScenarioError
    from zeppelin_swarm.scenario.mission import load_mission
    doc = yaml.safe_load((Path(__file__).resolve().parents[1]
                          / 'config/scenarios/paper_scenario2.yaml').read_text())
    doc['formations'][1]['offsets'] = [[-1.2, 0.0], [0.4, 0.0], [1.2, 0.0], [-0.4, 0.0]]
    path = tmp_path / 'wide_line.yaml'
    path.write_text(yaml.safe_dump(doc))
    with pytest.raises(ScenarioError) as err:
        load_mission(path)
    text = str(err.value)
    assert 'formations[1].offsets' in text and "'line'" in text and 'sensing_radius >= 2.7' in text
    doc['sensing_radius'] = 2.8
    path.write_text(yaml.safe_dump(doc))
    assert load_mission(path).sensing_radius == 2.8
