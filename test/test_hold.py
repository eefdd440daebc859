"""Hold mode of a follower that lost every path to the leader: it keeps its own output where
the hold began, for every model kind a scenario may have (Section 3 followers (2))."""
import numpy as np
import pytest

from zeppelin_swarm.core import lowgain, steppers
from zeppelin_swarm.errors import AssumptionError

LEADER = dict(S=np.array([[0, 0.5], [-0.5, 0]]), Q=np.array([[-1.0, 0]]))

# (A, B, C, p): the model kinds of hetero4.yaml
MODELS = {
    'double integrator': ([[0, 1], [0, 0]], [[0], [1]], [[1, 0]], 1.0),
    'oscillator': ([[0, 1], [-1, 0]], [[0], [1]], [[1, 0]], 1.0),
    'damped oscillator': ([[0, 1], [-2, -1]], [[0], [1]], [[1, 0]], 2.5),
    '3-state chain': ([[0, 1, 0], [0, 0, 1], [0, 0, -1]], [[0, 0], [0, 1], [1, 0]],
                      [[1, 0, 0]], 1.0),
}


def _design(A, B, C, p, eps=0.3, r=1.0):
    return lowgain.design_follower(A, B, C, None, LEADER['S'], LEADER['Q'], eps, p, r, id=1)


def _fly_hold(d, x, s, seconds=60.0, dt=0.01):
    """Hold from (x, s): the plant (2) under hold_command; returns the target and the run."""
    plant = steppers.Plant.from_design(d, dt)
    target = lowgain.hold_target(d, x)
    ys, rates, acts = [], [], []
    for _ in range(int(seconds / dt)):
        u = steppers.hold_command(d, x, s, target)
        s_new = s + dt * steppers.sigma_r(u, d.r)
        rates.append(np.abs(s_new - s).max() / dt)
        x, s = plant.step(x, s, u)
        acts.append(np.abs(steppers.sigma_p(s, d.p)).max())
        ys.append(d.C @ x)
    return target, x, s, np.array(ys), max(rates), max(acts)


def _moving_state(d, rng):
    """A state in the middle of tracking: on the regulator manifold of a random leader state
    plus a random offset, the actuator inside its limits."""
    w = rng.uniform(-0.5, 0.5, 2)
    x = d.Pi @ w + rng.uniform(-0.3, 0.3, d.n)
    s = np.clip(d.Gamma @ w + rng.uniform(-0.2, 0.2, d.q), -0.5 * d.p, 0.5 * d.p)
    return x, s


@pytest.mark.parametrize('kind', sorted(MODELS))
def test_hold_keeps_each_model_where_it_stopped(kind):
    """The output settles at C x(hold start) with the plant at rest (A x + B s = 0, so it
    stays), and the actuator never leaves p and r. The old hold (a leader at rest, w = 0 for an
    oscillating leader) drove these models to the origin instead."""
    d = _design(*MODELS[kind])
    rng = np.random.default_rng(11)
    x0, s0 = _moving_state(d, rng)
    target, x, s, ys, max_rate, max_act = _fly_hold(d, x0, s0)
    assert not target.moved and abs((d.C @ x0)[0]) > 0.05
    assert np.allclose(target.y, d.C @ x0)
    assert np.linalg.norm(ys[-1] - d.C @ x0) < 1e-3            # where the hold began
    assert np.linalg.norm(d.A @ x + d.B @ s) < 1e-3             # at rest: it stays
    assert max_rate <= d.r + 1e-9 and max_act <= d.p + 1e-12


def test_hold_moves_in_when_the_spring_needs_more_than_p():
    """An oscillator stopped at |y| = 1.5 would need |s| = 1.5 > p = 1 to stay there: the hold
    settles at the nearest output it can keep, HOLD_MARGIN p on the same side."""
    d = _design(*MODELS['oscillator'])
    target, x, s, ys, max_rate, max_act = _fly_hold(d, np.array([1.5, 0.0]), np.array([0.8]),
                                                    seconds=100)
    assert target.moved and np.isclose(target.y[0], lowgain.HOLD_MARGIN * d.p)
    assert abs(ys[-1][0] - target.y[0]) < 1e-3 and max_act <= d.p + 1e-12


def test_model_without_hold_is_refused_with_a_clear_message():
    """A follower whose output is its velocity (an oscillator read by C = [0 1]) cannot stop
    with a nonzero output: no equilibrium, so no hold mode (the node refuses it at start)."""
    d = _design([[0, 1], [-1, 0]], [[0], [1]], [[0, 1]], 1.0)
    with pytest.raises(AssumptionError, match='follower 1: no hold mode'):
        lowgain.hold_regulator(d)


def test_follower_node_refuses_a_model_without_hold_at_start(tmp_path):
    """The node exits 2 with one line naming the follower, before it ever commands."""
    import subprocess
    import sys

    from procs import ROOT, node_env
    f = tmp_path / 'velocity_output.yaml'
    f.write_text('kind: consensus\n'
                 'leader: {S: [[0, 0.5], [-0.5, 0]], Q: [[-1, 0]], w0: [1.0, 0.0]}\n'
                 'followers:\n'
                 '  - {id: 1, A: [[0, 1], [-1, 0]], B: [[0], [1]], C: [[0, 1]], x0: [0.0, 0.0]}\n'
                 'graph: {edges: [[0, 1]]}\n'
                 'actuator: {position_limit: 2.0}\n'
                 'control: {epsilon: 0.3}\n')
    res = subprocess.run([sys.executable, '-m', 'zeppelin_swarm.nodes.follower', '--ros-args',
                          '-r', '__ns:=/uav1', '-p', f'scenario:={f}', '-p', 'agent_id:=1'],
                         env=node_env(170), cwd=ROOT, capture_output=True, text=True, timeout=60,
                         stdin=subprocess.DEVNULL)
    assert res.returncode == 2, res.stderr
    errors = [ln for ln in res.stderr.splitlines() if 'error' in ln.lower()]
    assert len(errors) == 1 and 'follower 1: no hold mode' in errors[0], res.stderr
    assert 'Traceback' not in res.stderr
