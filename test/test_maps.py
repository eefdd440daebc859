"""The map generator (issue 11, item 4): every map it writes is feasible as the issue defines it,
checked here independently of the generator's own test (a disc of 0.15 m moved cell by cell
from the start to every target; 0.55 m of room at every target), and its command's bad
arguments exit 2 with one line."""
import subprocess
import sys
from collections import deque

import numpy as np
import pytest

from zeppelin_swarm.config import Section, load_yaml
from zeppelin_swarm.planning.maps import LAYOUTS, feasibility, generate_map, map_world
from zeppelin_swarm.planning.world import World, box_vertices
from zeppelin_swarm.scenario.mission import parse_mission
from zeppelin_swarm.tools.maps_cli import mission_document

from procs import ROOT

SEEDS = range(1, 6)


def disc_reachable(world, start, goals, disc, step=0.05):
    """Whether a disc's centre can move from ``start`` to every goal on a lattice of ``step``:
    a move to a 4-neighbour is allowed when the disc stays in the area and clear of every
    obstacle (exact clearances of :meth:`World.clearance`) at both lattice points and at the
    midpoint between them. Components by scipy's labelling of the allowed-move graph."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    lo, hi = world.lo + disc, world.hi - disc
    shape = tuple(np.floor((hi - lo) / step).astype(int) + 1)
    xs = [lo[k] + step * np.arange(shape[k]) for k in range(2)]
    grid = np.stack(np.meshgrid(*xs, indexing='ij'), -1)
    ok = world.clearance(grid.reshape(-1, 2)).reshape(shape) >= disc
    index = np.arange(ok.size).reshape(shape)
    rows, cols = [], []
    for a, b in ((np.s_[:-1, :], np.s_[1:, :]), (np.s_[:, :-1], np.s_[:, 1:])):
        mid = 0.5 * (grid[a] + grid[b])
        move = ok[a] & ok[b] & (world.clearance(mid.reshape(-1, 2)).reshape(mid.shape[:2])
                                >= disc)
        rows.append(index[a][move])
        cols.append(index[b][move])
    r, c = np.concatenate(rows), np.concatenate(cols)
    _, label = connected_components(coo_matrix((np.ones(r.size), (r, c)), shape=(ok.size,) * 2),
                                    directed=False)

    def cell(p):
        return tuple(np.clip(np.round((p - lo) / step).astype(int), 0, np.array(shape) - 1))
    if not ok[cell(start)]:
        return False
    home = label[index[cell(start)]]
    return all(ok[cell(g)] and label[index[cell(g)]] == home
               and np.linalg.norm(grid[cell(g)] - g) <= step for g in goals)


@pytest.mark.parametrize('layout', LAYOUTS)
def test_generated_maps_are_feasible_and_parse(layout):
    for seed in SEEDS:
        m = generate_map(layout, seed)
        world = map_world(m.size, m.obstacles)
        assert m.feasibility['feasible']
        # a 0.15 m disc connects the start and every target (checked independently)
        assert disc_reachable(world, m.start, m.targets, 0.15), (layout, seed)
        # every target has 0.55 m of room to obstacles and area walls
        walls = np.minimum(m.targets - world.lo, world.hi - m.targets).min(axis=1)
        assert np.all(np.minimum(world.clearance(m.targets), walls) >= 0.55)
        # the mission file parses (convex CCW polygons, starts and targets free, reachable)
        sc = parse_mission(Section(mission_document(m), f'{layout}:{seed}'))
        assert len(sc.targets) == 2 and sc.world.clearance(sc.starts).min() >= sc.agent_radius
        # the same seed gives the same map, another seed another
        again = generate_map(layout, seed)
        assert again.obstacles == m.obstacles and np.array_equal(again.targets, m.targets)
        assert generate_map(layout, seed + 100).obstacles != m.obstacles


def test_layouts_have_their_shape():
    for seed in SEEDS:
        wall = generate_map('wall', seed)
        assert len(wall.obstacles) == 2                       # one wall, one corridor
        lo, hi = (np.array(wall.obstacles[k]['box'][e]) for k, e in ((0, 'max'), (1, 'min')))
        assert 0.6 <= hi[1] - lo[1] <= 1.0 + 1e-3                # the corridor's width
        zig = generate_map('zigzag', seed)
        gaps = [zig.obstacles[k + 1]['box']['min'][1] - zig.obstacles[k]['box']['max'][1]
                for k in (0, 2)]
        assert all(1.1 - 1e-3 <= g <= 1.5 + 1e-3 for g in gaps)
        mids = [zig.obstacles[k]['box']['max'][1] + 0.5 * g for k, g in zip((0, 2), gaps)]
        assert (mids[0] - 3.0) * (mids[1] - 3.0) < 0               # one gap up, one down
        assert 4 <= len(generate_map('clutter', seed).obstacles) <= 7


def test_feasibility_finds_a_blocked_corridor_and_a_cramped_target():
    open_wall = World([0, 0], [8, 6], [box_vertices([3, 0], [3.5, 2.5]),
                                       box_vertices([3, 2.9], [3.5, 6])])   # 0.4 m corridor
    f = feasibility(open_wall, [1, 1], [[6, 3]])
    assert f['connected'] and f['feasible']
    narrow = World([0, 0], [8, 6], [box_vertices([3, 0], [3.5, 2.5]),
                                    box_vertices([3, 2.78], [3.5, 6])])     # 0.28 m < 2 x 0.15
    assert not feasibility(narrow, [1, 1], [[6, 3]])['connected']
    cramped = feasibility(open_wall, [1, 1], [[3.9, 3]])                    # 0.4 m from the wall
    assert cramped['connected'] and not cramped['feasible']
    assert cramped['target_room'] == pytest.approx(0.4)


@pytest.mark.parametrize('args, word', [
    (['--layout', 'maze', '--seed', '1'], '--layout'),
    (['--layout', 'wall', '--seed', '-3'], '--seed'),
    (['--layout', 'wall', '--seed', 'x'], '--seed'),
    (['--layout', 'wall', '--seed', '1', '--size', '2x6'], '--size'),
    (['--layout', 'wall', '--seed', '1', '--targets', '0'], '--targets')])
def test_maps_bad_arguments_exit_2_with_one_line(args, word, tmp_path):
    res = subprocess.run([sys.executable, '-m', 'zeppelin_swarm.cli', 'maps', *args, '-o',
                          str(tmp_path / 'm.yaml')], cwd=ROOT, capture_output=True, text=True,
                         timeout=60)
    assert res.returncode == 2
    assert word in res.stderr.strip().splitlines()[-1] and 'Traceback' not in res.stderr


def test_maps_command_writes_a_mission_file(tmp_path):
    out = tmp_path / 'wall.yaml'
    res = subprocess.run([sys.executable, '-m', 'zeppelin_swarm.cli', 'maps', '--layout', 'wall',
                          '--seed', '3', '-o', str(out)], cwd=ROOT, capture_output=True,
                         text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    assert 'feasible' in res.stdout
    sc = parse_mission(load_yaml(out))
    m = generate_map('wall', 3)
    np.testing.assert_allclose(sc.targets, np.round(m.targets, 3))
    assert sc.v_max == 2.0 and sc.particles == 20 and sc.epsilon == 0.1
