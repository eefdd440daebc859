"""``zeppelin-swarm simulate`` / ``tune``: JSON output, plot, and bad files -> one line, exit 2."""
import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
GOOD = """kind: consensus
leader: {S: [[0, 1], [-1, 0]], Q: [[-1, 0]], w0: [0.5, 0.0]}
followers:
  - {id: 1, A: [[0, 1], [0, 0]], B: [[0], [1]], C: [[1, 0]], x0: [1.0, 0.0], s0: [0.0]}
  - {id: 2, A: [[0, 1], [-2, 0]], B: [[0], [1]], C: [[1, 0]], x0: [-1.0, 0.5], s0: [0.3]}
graph: {edges: [[0, 1], [1, 2]]}
actuator: {position_limit: 1.0, rate_limit: 1.0}
control: {epsilon: 0.5, mu: 2.0}
sim: {duration: 30.0, dt: 0.002, tail: 3.0}
"""


def run(*args):
    return subprocess.run([sys.executable, '-m', 'zeppelin_swarm.cli', *map(str, args)],
                          capture_output=True, text=True, cwd=ROOT, timeout=300)


def test_simulate_json_and_plot(tmp_path):
    f = tmp_path / 'good.yaml'
    f.write_text(GOOD)
    png = tmp_path / 'run.png'
    out = run('simulate', f, '--json', '--plot', png)
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout)
    assert data['converged'] is True and data['epsilon'] == 0.5 and data['mu'] == 2.0
    keys = {'id', 'tail_error_max', 'final_error', 'position_saturation_fraction',
            'rate_saturation_fraction', 'max_abs_actuator', 'max_abs_rate'}
    assert [f['id'] for f in data['followers']] == [1, 2]
    assert all(keys <= set(f) for f in data['followers'])
    assert data['observer_error_final'] < 1e-6
    assert png.stat().st_size > 10_000 and png.read_bytes()[:4] == b'\x89PNG'


def test_tune_prints_search(tmp_path):
    f = tmp_path / 'good.yaml'
    f.write_text(GOOD.replace('epsilon: 0.5', 'epsilon: auto, epsilon_grid: [0.5, 0.3, 0.2]'))
    out = run('tune', f, '--json')
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout)
    assert data['steps'][-1]['ok'] and data['epsilon'] == data['steps'][-1]['eps']
    assert all(not s['ok'] and s['reason'] for s in data['steps'][:-1])
    assert all(s['seconds'] > 0 and s['verdict'] for s in data['steps'])
    assert data['certificate'] == data['steps'][-1]['certificate']
    assert isinstance(data['certificate']['holds'], bool) and data['certificate_text']


BAD = [
    ('missing key', lambda t: t.replace('graph: {edges: [[0, 1], [1, 2]]}\n', ''),
     'graph: missing required key'),
    ('unknown key', lambda t: t + 'colour: blue\n', 'colour: unknown key'),
    ('wrong shape', lambda t: t.replace('A: [[0, 1], [-2, 0]]', 'A: [[0, 1, 0], [-2, 0, 1]]'),
     'followers[1].A: expected a square matrix'),
    ('B rows', lambda t: t.replace('B: [[0], [1]], C: [[1, 0]], x0: [1.0',
                                   'B: [[0], [1], [2]], C: [[1, 0]], x0: [1.0'),
     'followers[0].B: expected a 2xm matrix'),
    ('not a number', lambda t: t.replace('position_limit: 1.0', 'position_limit: fast'),
     "actuator.position_limit: expected a number, got string 'fast'"),
    ('x0 length', lambda t: t.replace('x0: [1.0, 0.0]', 'x0: [1.0]'),
     'followers[0].x0: expected a list of 2 numbers'),
    ('unreachable', lambda t: t.replace('[[0, 1], [1, 2]]', '[[0, 1], [2, 2]]'),
     'graph.edges: edge 1 [2, 2]: a self-loop'),
    ('unreachable2', lambda t: t.replace('[[0, 1], [1, 2]]', '[[0, 1]]'),
     'graph.edges: Assumption 1 violated: no directed path from the leader 0 to follower 2'),
    ('bad edge', lambda t: t.replace('[[0, 1], [1, 2]]', '[[0, 1], [1, "two"]]'),
     'graph.edges: item 1: expected a pair [j, i] of integers'),
    ('eps range', lambda t: t.replace('epsilon: 0.5', 'epsilon: 2.0'),
     'control.epsilon: expected a value <= 1.0'),
    ('ids', lambda t: t.replace('id: 2', 'id: 5'), 'followers: expected ids 1..2'),
    ('kind', lambda t: t.replace('kind: consensus', 'kind: mission'),
     'kind: expected one of consensus'),
    ('unstable', lambda t: t.replace('A: [[0, 1], [-2, 0]]', 'A: [[0.3, 1], [-2, 0.3]]'),
     'follower 2: A has an eigenvalue 0.3'),
    ('yaml', lambda t: t + 'x: [1, 2\n', 'not valid YAML'),
]


@pytest.mark.parametrize('name,edit,message', BAD, ids=[b[0] for b in BAD])
def test_bad_file_one_line_exit_2(tmp_path, name, edit, message):
    f = tmp_path / 'bad.yaml'
    f.write_text(edit(GOOD))
    out = run('simulate', f, '--json')
    assert out.returncode == 2
    assert out.stdout == ''
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and 'Traceback' not in out.stderr
    assert message in lines[0]
    if 'follower 2: A' not in message:
        assert str(f) in lines[0]


def test_missing_file_exit_2(tmp_path):
    out = run('tune', tmp_path / 'nope.yaml')
    assert out.returncode == 2 and 'nope.yaml' in out.stderr and 'Traceback' not in out.stderr
