"""Steppers: observer (5), law (6), saturated follower (2); per-follower == stacked."""
import numpy as np
import pytest
import scipy.linalg as sla

from zeppelin_swarm.core import lowgain, steppers
from zeppelin_swarm.core.graph import Graph, observer_abscissa
from zeppelin_swarm.core.models import formation_shift, uav_follower, uav_leader, uav_leader_state

OSC = np.array([[0.0, 0.5], [-0.5, 0.0]])


def _uav_design(D=1, eps=0.1, p=2.0, r=1.0):
    S, Q = uav_leader(D)
    return lowgain.design_follower(*uav_follower(D), S, Q, eps, p, r, id=1)


def test_saturations_bound():
    z = np.linspace(-5, 5, 101)
    assert np.abs(steppers.sigma_p(z, 2.0)).max() == 2.0
    assert np.array_equal(steppers.sigma_r(z, 1.0)[np.abs(z) <= 1], z[np.abs(z) <= 1])


def test_propagate_is_leader_flow():
    S, _ = uav_leader(2)
    w = uav_leader_state([1, 2], [0.5, -1], [0.2, 0], [0, 0.1])
    p, v, a, j = np.split(steppers.propagate(S, w, 2.0), 4)
    assert np.allclose(p, [1 + 1 + 0.4, 2 - 2 + 0 + 0.1 * 8 / 6])
    assert np.allclose(steppers.propagate(S, steppers.propagate(S, w, 0.3), -0.3), w)


def test_observer_keeps_consensus_on_a_moving_leader():
    """Once eta_i = w for all i, the discrete observer stays exactly on the leader."""
    S, _ = uav_leader(1)
    obs = steppers.Observer(S, 2.0, 0.01)
    w = uav_leader_state([0.0], [1.0], [0.3], [0.0])
    eta = w.copy()
    for _ in range(500):
        eta = obs.step(eta, [w, w], None)        # two in-neighbours that sit on the leader
        w = obs.E @ w
    assert np.allclose(eta, w, atol=1e-10)


def test_stacked_observer_matches_per_follower():
    g = Graph([[0, 1], [1, 2], [2, 3], [3, 1], [0, 3]], 3)
    single = steppers.Observer(OSC, 1.3, 0.01)
    stacked = steppers.StackedObserver(OSC, 1.3, 0.01, g)
    rng = np.random.default_rng(0)
    eta, w = rng.normal(size=(3, 2)), np.array([1.0, 0.0])
    for _ in range(50):
        expect = np.array([single.step(eta[i - 1], [eta[j - 1] for j in g.in_neighbors(i)],
                                       w if g.hears_leader(i) else None) for i in (1, 2, 3)])
        eta = stacked.step(eta, w)
        assert np.allclose(eta, expect)
        w = single.E @ w


def test_observer_error_decays_at_predicted_rate():
    """The error of (5) decays like exp(alpha t), alpha the abscissa of I x S - mu L_ff x I."""
    # L_ff triangular with distinct eigenvalues 1, 2, 3 (no Jordan block)
    g = Graph([[0, 1], [0, 2], [1, 2], [0, 3], [1, 3], [2, 3]], 3)
    mu, dt = 0.8, 1e-3
    alpha = observer_abscissa(OSC, g, mu)
    assert alpha == pytest.approx(-0.8)
    obs = steppers.StackedObserver(OSC, mu, dt, g)
    eta, w = np.random.default_rng(1).normal(size=(3, 2)), np.array([1.0, 0.0])
    t_a, t_b, err = 6.0, 10.0, {}
    for k in range(int(t_b / dt) + 1):
        if k in (int(t_a / dt), int(t_b / dt)):
            err[k] = np.linalg.norm(eta - w)
        eta = obs.step(eta, w)
        w = obs.single.E @ w
    rate = np.log(err[int(t_b / dt)] / err[int(t_a / dt)]) / (t_b - t_a)
    assert rate == pytest.approx(alpha, rel=0.03)


def test_law_gains_are_equation_6():
    d = _uav_design(3)
    law = steppers.ConsensusLaw(d)
    rng = np.random.default_rng(2)
    x, s, eta = rng.normal(size=6), rng.normal(size=3), rng.normal(size=12)
    u6 = (-(d.B.T @ d.P @ (x - d.Pi @ eta) + (s - d.Gamma @ eta)) / d.eps ** 2
          + d.Gamma @ d.S @ eta)
    assert np.allclose(law.command(x, s, eta), u6)
    stacked = steppers.StackedLaw([d, d])
    u = stacked.command(np.r_[x, 2 * x], np.r_[s, -s], np.vstack([eta, eta]))
    assert np.allclose(u[:3], u6) and np.allclose(u[3:], law.command(2 * x, -s, eta))


def test_plant_step_matches_fine_integration_and_respects_limits():
    d = _uav_design(1)
    dt = 0.01
    plant = steppers.Plant.from_design(d, dt)
    x, s = np.array([0.0, 1.0]), np.array([1.95])
    u = np.array([5.0])                         # saturates the rate; s crosses p mid-step
    x1, s1 = plant.step(x, s, u)
    assert s1[0] == pytest.approx(1.95 + dt * 1.0)          # |ds/dt| = r
    # fine Euler integration of (2)
    xf, sf, h = x.copy(), s.copy(), dt / 20000
    for _ in range(20000):
        xf = xf + h * (d.A @ xf + d.B @ steppers.sigma_p(sf, d.p))
        sf = sf + h * steppers.sigma_r(u, d.r)
    assert np.allclose(x1, xf, atol=1e-6)


def test_plant_exact_for_linear_actuator_and_disturbance():
    S = OSC
    A, B, W = np.array([[0.0, 1.0], [-1.0, 0.0]]), np.array([[0.0], [1.0]]), np.array([[0, 0], [0.3, 0]])
    plant = steppers.Plant(A, B, W, S, 0.05, 10.0, 10.0)
    x, s, u, w = np.array([1.0, 0.0]), np.array([0.2]), np.array([0.5]), np.array([1.0, 0.5])
    z0 = np.concatenate([x, s, w])
    M = np.zeros((5, 5))
    M[:2, :2], M[:2, 2:3], M[:2, 3:] = A, B, W
    M[3:, 3:] = S
    # s ramps at u: augment with a constant-rate state
    M6 = np.zeros((6, 6))
    M6[:5, :5] = M
    M6[2, 5] = 1.0
    exact = sla.expm(M6 * 0.05) @ np.r_[z0, u]
    x1, s1 = plant.step(x, s, u, w)
    assert np.allclose(x1, exact[:2], atol=1e-12) and np.allclose(s1, exact[2:3])


def test_hold_command_brings_vehicle_to_rest_within_limits():
    d = _uav_design(3, eps=0.3)
    plant = steppers.Plant.from_design(d, 0.005)
    x, s = np.array([1.0, 2.0, 3.0, 1.5, -1.0, 0.5]), np.array([0.5, 0.0, -0.3])
    target = lowgain.hold_target(d, x)
    assert np.allclose(target.x, np.r_[x[:3], 0, 0, 0]) and np.allclose(target.s, 0)
    for _ in range(int(80 / 0.005)):
        u = steppers.hold_command(d, x, s, target)
        assert np.all(np.abs(u) <= d.r)
        x, s = plant.step(x, s, u)
    assert np.linalg.norm(x[3:]) < 1e-3 and np.linalg.norm(s) < 1e-3      # at rest
    assert np.linalg.norm(x[:3] - target.y) < 1e-2                        # where it began


def test_formation_shift_20():
    x = np.array([1.0, 2.0, 0.5, -0.5])
    assert np.allclose(formation_shift(x, [0.3, -0.3]), [0.7, 2.3, 0.5, -0.5])


def test_network_observer_matches_stacked():
    """One linear map of all estimates and the leader == the per-degree stacked observer, in
    any row order and with either product (Kronecker or sparse)."""
    g = Graph([[0, 1], [1, 2], [2, 3], [3, 1], [0, 3]], 3)
    stacked = steppers.StackedObserver(OSC, 1.3, 0.01, g)
    order = np.array([2, 0, 1])
    fused = [steppers.NetworkObserver(OSC, 1.3, 0.01, g, order, kron_below=k) for k in (256, 0)]
    assert fused[0].K is not None and fused[1].K is None
    rng = np.random.default_rng(3)
    eta, w = rng.normal(size=(3, 2)), np.array([1.0, 0.0])
    H = [np.vstack([eta[order], w]) for _ in fused]
    for _ in range(50):
        eta, w = stacked.step(eta, w), stacked.single.E @ w
        for obs, h in zip(fused, H):
            obs.step(h.copy(), h)
            assert np.allclose(h[:3], eta[order], rtol=0, atol=1e-13) and np.allclose(h[3], w)


@pytest.mark.parametrize('same', [True, False])
def test_follower_block_matches_law_and_plant(same):
    """A block step (followers of one design as columns, or different followers stacked in one
    column) == ConsensusLaw.command + Plant.step per follower, saturated channels included."""
    S = OSC
    designs = [lowgain.design_follower(np.array([[0, 1.0], [-a, 0]]), np.array([[0], [1.0]]),
                                       np.array([[1.0, 0]]), np.array([[0, 0], [0.2, 0]]), S,
                                       np.array([[-1.0, 0]]), 0.4, 1.5, 0.8, id=k + 1)
               for k, a in enumerate([1.0, 1.0] if same else [1.0, 2.0])]
    dt = 0.01
    blk = (steppers.FollowerBlock(designs[:1], dt, cols=2) if same
           else steppers.FollowerBlock(designs, dt))
    rng = np.random.default_rng(4)
    x, s, eta, w = rng.normal(size=(2, 2)), np.array([[1.45], [-3.0]]), rng.normal(size=(2, 2)), \
        np.array([1.0, 0.3])
    shape = (lambda a: a.T) if same else (lambda a: a.reshape(-1, 1))
    Z = blk.initial(shape(x), shape(s))
    out, u = np.empty_like(Z), np.empty((blk.q, blk.cols))
    blk.step(Z, shape(eta), out, u, w)
    for i, d in enumerate(designs):
        ui = steppers.ConsensusLaw(d).command(x[i], s[i], eta[i])
        xi, si = steppers.Plant.from_design(d, dt).step(x[i], s[i], ui, w)
        col, rows = (i, slice(None)) if same else (0, slice(i, i + 1))   # follower i's place
        xrows = slice(None) if same else slice(2 * i, 2 * i + 2)
        assert np.allclose(u[rows, col], ui, rtol=1e-13, atol=1e-13)
        assert np.allclose(out[blk.x][xrows, col], xi, rtol=1e-13, atol=1e-13)
        assert np.allclose(out[blk.s][rows, col], si, rtol=1e-15, atol=1e-15)
    assert np.abs(u).max() > 0.8                 # the rate limit is active in this step
    assert np.array_equal(out[blk.v], np.clip(out[blk.s], -1.5, 1.5))
