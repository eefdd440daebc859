"""Low-gain design: ARE (4) and regulator (3) residuals, every assumption check."""
import numpy as np
import pytest

from zeppelin_swarm.core import lowgain
from zeppelin_swarm.core.models import uav_follower, uav_leader, uav_leader_state
from zeppelin_swarm.errors import AssumptionError

DI = (np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([[0.0], [1.0]]), np.array([[1.0, 0.0]]))
OSC_S, OSC_Q = np.array([[0.0, 0.5], [-0.5, 0.0]]), np.array([[-1.0, 0.0]])


@pytest.mark.parametrize('eps', [1.0, 0.1, 0.01, 1e-3])
@pytest.mark.parametrize('model', ['double', 'oscillator', 'uav3', 'two_input'])
def test_are_residual_and_low_gain_limit(model, eps):
    A, B = {'double': DI[:2], 'oscillator': (np.array([[0.0, 1.0], [-1.0, 0.0]]), DI[1]),
            'uav3': uav_follower(3)[:2],
            'two_input': (np.array([[0, 1, 0], [0, 0, 1], [0, 0, -1.0]]),
                          np.array([[0, 0], [0, 1], [1, 0.0]]))}[model]
    P = lowgain.solve_are(A, B, eps)
    res = A.T @ P + P @ A - 2 * P @ B @ B.T @ P + eps * np.eye(len(A))
    assert np.linalg.norm(res) <= 1e-8 * max(1.0, np.linalg.norm(A.T @ P))
    assert np.all(np.linalg.eigvalsh(P) > 0)
    assert np.all(np.linalg.eigvals(A - 2 * B @ B.T @ P).real < 0)   # stabilizing solution


def test_P_tends_to_zero_as_eps_tends_to_zero():
    norms = [np.linalg.norm(lowgain.solve_are(*DI[:2], e)) for e in (1.0, 0.1, 0.01, 0.001)]
    assert all(a > b for a, b in zip(norms, norms[1:])) and norms[-1] < 0.1 * norms[0]


@pytest.mark.parametrize('D', [1, 2, 3])
def test_regulator_residual_uav(D):
    S, Q = uav_leader(D)
    A, B, C, W = uav_follower(D)
    Pi, Gamma = lowgain.solve_regulator(A, B, C, W, S, Q)
    assert np.linalg.norm(Pi @ S - A @ Pi - B @ Gamma - W) < 1e-10
    assert np.linalg.norm(C @ Pi + Q) < 1e-10
    # (18)-(19): the follower reproduces p, v and its actuator the leader's acceleration
    w = uav_leader_state(np.arange(D) + 1.0, -np.arange(D), 0.5 * np.ones(D), np.zeros(D))
    assert np.allclose(Pi @ w, w[:2 * D]) and np.allclose(Gamma @ w, w[2 * D:3 * D])


def test_regulator_with_disturbance_and_resonance():
    S = np.array([[0, 0.4, 0], [-0.4, 0, 0], [0, 0, 0.0]])
    Q = np.array([[-1.0, 0, -1]])
    A, B, C = np.array([[0, 0.4], [-0.4, 0.0]]), DI[1], DI[2]
    W = np.array([[0, 0, 0], [0.3, 0, 0.2]])
    Pi, Gamma = lowgain.solve_regulator(A, B, C, W, S, Q)
    assert lowgain.regulator_residual(A, B, C, W, S, Q, Pi, Gamma) < 1e-12


def test_regulator_unsolvable_names_follower_and_assumption():
    # a stable, controllable plant with a transmission zero at s = 0 (zero DC gain) cannot
    # track the constant leader y_0 = w: (3) has no solution
    A = np.array([[-1.0, 0.0], [0.0, -2.0]])
    B = np.array([[1.0], [1.0]])
    C = np.array([[1.0, -2.0]])            # 1/(s+1) - 2/(s+2) = s / ((s+1)(s+2))
    S, Q = np.array([[0.0]]), np.array([[-1.0]])
    with pytest.raises(AssumptionError, match=r'follower 7: regulator equations \(3\).*Assumption 2.*residual'):
        lowgain.design_follower(A, B, C, None, S, Q, 0.1, 1, 1, id=7)


def test_unstable_follower_refused():
    A = np.array([[0.5, 1.0], [0.0, 0.0]])
    with pytest.raises(AssumptionError, match=r'follower 2: A has an eigenvalue 0.5.*Assumption 3'):
        lowgain.design_follower(A, DI[1], DI[2], None, OSC_S, OSC_Q, 0.1, 1, 1, id=2)


def test_not_stabilizable_refused():
    A = np.array([[0.0, 0.0], [0.0, 0.0]])
    B = np.array([[0.0], [1.0]])
    with pytest.raises(AssumptionError, match=r'follower 3: \(A, B\) is not stabilizable.*Assumption 3'):
        lowgain.design_follower(A, B, DI[2], None, OSC_S, OSC_Q, 0.1, 1, 1, id=3)


def test_unstable_leader_refused():
    with pytest.raises(AssumptionError, match='positive real part.*Assumption 4 cannot hold'):
        lowgain.check_leader_spectrum(np.array([[0.1]]))


def test_non_semisimple_imaginary_leader_refused():
    # a repeated oscillation (Jordan block at +-i): w grows like t sin t
    S = np.array([[0, 1, 1, 0], [-1, 0, 0, 1], [0, 0, 0, 1], [0, 0, -1, 0.0]])
    with pytest.raises(AssumptionError, match='non-semisimple.*Assumption 4 cannot hold'):
        lowgain.check_leader_spectrum(S)
    A, B, C = DI
    Q = np.array([[-1.0, 0, 0, 0]])
    d = lowgain.design_follower(A, B, C, None, S, Q, 0.1, 5, 5, id=4)
    with pytest.raises(AssumptionError, match='follower 4: the leader demand'):
        lowgain.check_leader_spectrum(S, np.array([0, 0, 1.0, 0]),
                                      [lowgain.leader_demand(d.Gamma, S)], [4])


def test_uav_leader_with_constant_velocity_or_acceleration_is_accepted_but_not_with_jerk():
    S, Q = uav_leader(2)
    A, B, C, W = uav_follower(2)
    d = lowgain.design_follower(A, B, C, W, S, Q, 0.1, 2, 1, id=1)
    H = [lowgain.leader_demand(d.Gamma, S)]
    lowgain.check_leader_spectrum(S, uav_leader_state([1, 2], [0.5, 0], [0.1, 0]), H, [1])
    with pytest.raises(AssumptionError, match='follower 1'):
        lowgain.check_leader_spectrum(S, uav_leader_state([1, 2], [0, 0], [0, 0], [0.1, 0]), H, [1])


def test_demand_margins():
    H = np.array([[1.0, 0.0], [0.0, 0.5]])              # Gamma = [1, 0], Gamma S = [0, 0.5]
    traj = np.array([[0.5, 1.0], [-0.8, 0.0]])
    dp, dr = lowgain.demand_margins(H, 1, traj, 1.0, 1.0)
    assert dp == pytest.approx(0.2) and dr == pytest.approx(0.5)
