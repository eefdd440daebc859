"""Bad mission files end with one line naming the key, exit status 2."""
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
GOOD = yaml.safe_load((ROOT / 'config/scenarios/paper_scenario1.yaml').read_text())


def _edit(**changes):
    doc = yaml.safe_load(yaml.safe_dump(GOOD))
    for key, value in changes.items():
        doc[key] = value
    return doc


CASES = [
    ('obstacle outside', _edit(obstacles=[{'box': {'min': [5.5, 0.0], 'max': [6.5, 1.0]}}]),
     'obstacles[0].box'),
    ('non-convex', _edit(obstacles=[{'polygon': [[1, 1], [2, 1], [1.5, 1.2], [2, 2], [1, 2]]}]),
     'obstacles[0].polygon'),
    ('start in obstacle', _edit(agents=GOOD['agents'][:3] + [{'id': 4, 'start': [1.9, 2.5]}]),
     'agents[3].start'),
    ('target in obstacle', _edit(targets=[[5.0, 1.4], [3.7, 2.7]]), 'targets[1]'),
    ('target unreachable', _edit(obstacles=[{'box': {'min': [4.0, 0.0], 'max': [4.2, 5.0]}}]),
     'targets[0]'),
    ('wrong slot count', _edit(formations=[{'name': 'square', 'offsets': [[0, 0], [0.3, 0]]}]),
     'formations[0].offsets'),
]


@pytest.mark.parametrize('name,doc,key', CASES, ids=[c[0] for c in CASES])
def test_bad_file_one_line_exit_2(tmp_path, name, doc, key):
    path = tmp_path / 'bad.yaml'
    path.write_text(yaml.safe_dump(doc))
    proc = subprocess.run([sys.executable, '-m', 'zeppelin_swarm.cli', 'mission', str(path)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and key in lines[0] and str(path) in lines[0]
    assert 'Traceback' not in proc.stderr


def test_region_command_contains_seed_and_no_obstacle(tmp_path):
    import json
    import numpy as np
    from zeppelin_swarm.scenario.mission import load_mission
    path = ROOT / 'config/scenarios/paper_scenario2.yaml'
    out = subprocess.run([sys.executable, '-m', 'zeppelin_swarm.cli', 'region', str(path),
                          '--at', '1.5,2.5', '--json'], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    r = json.loads(out.stdout)
    A, b = np.array(r['A']), np.array(r['b'])
    assert np.all(A @ [1.5, 2.5] <= b)
    world = load_mission(path).world
    grid = np.stack(np.meshgrid(np.linspace(0, 6, 121), np.linspace(0, 5, 101)), -1).reshape(-1, 2)
    inside = np.all(grid @ A.T <= b, axis=1)
    assert inside.any() and not world.in_obstacle(grid[inside]).any()


def test_formation_sequence_merges_a_switch_with_the_formation_after_it():
    from zeppelin_swarm.sim.mission import formation_sequence
    timeline = [[0.0, 'square', 'formation'], [4.5, 'line', 'transition'],
                [7.0, 'line', 'formation'], [9.0, '', 'individual'], [13.0, 'square', 'transition']]
    assert formation_sequence(timeline) == ['square', 'line', 'individual', 'square']


@pytest.mark.parametrize('arg', ['3', '3@x', '9@5', '2@-1'])
def test_bad_planner_fault_exits_2(arg):
    """``mission --planner-dies`` names the option and what it expects; exit 2, no traceback."""
    path = ROOT / 'config/scenarios/paper_scenario1.yaml'
    proc = subprocess.run([sys.executable, '-m', 'zeppelin_swarm.cli', 'mission', str(path),
                           '--planner-dies', arg], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and '--planner-dies: expected' in proc.stderr
    assert 'Traceback' not in proc.stderr
