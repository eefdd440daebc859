"""The consensus simulator: Theorem 1 on the shipped scenarios, saturation bounds, V of the
proof, and the semi-global effect of eps."""
import itertools
from pathlib import Path

import numpy as np
import pytest

from zeppelin_swarm.config import Section
from zeppelin_swarm.agent.design import Design
from zeppelin_swarm.scenario.consensus import Scenario, load_scenario, parse_scenario
from zeppelin_swarm.sim import consensus as cs

SCENARIOS = Path(__file__).resolve().parents[1] / 'config' / 'scenarios'
UAV_S = [[0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1], [0, 0, 0, 0]]


def _uav_doc(followers, edges, eps=0.1, duration=60.0, dt=0.002, p=2.0, **control):
    return Section(dict(
        kind='consensus', leader=dict(S=UAV_S, Q=[[-1, 0, 0, 0]], w0=[0, 0.5, 0, 0]),
        followers=[dict(id=k + 1, A=[[0, 1], [0, 0]], B=[[0], [1]], C=[[1, 0]], **f)
                   for k, f in enumerate(followers)],
        graph=dict(edges=edges), actuator=dict(position_limit=p, rate_limit=1.0),
        control=dict(epsilon=eps, mu=2.0, **control), sim=dict(duration=duration, dt=dt, tail=5.0)),
        'test')


@pytest.fixture(scope='module', params=['uav_chain', 'hetero4', 'hetero_disturbance'])
def shipped(request):
    sc = load_scenario(SCENARIOS / f'{request.param}.yaml')
    return cs.simulate(cs.designed(sc))


def test_shipped_scenarios_converge(shipped):
    """Theorem 1: e_i -> 0 for every follower (tail error below tolerance, and shrinking)."""
    assert shipped.converged
    tol = shipped.design.scenario.tolerance
    for k, f in enumerate(shipped.per_follower):
        assert f['tail_error_max'] < tol
        assert f['final_error'] < 0.05 * max(shipped.error[0, k], tol)
    assert shipped.observer_error[-1] < 1e-6
    assert not shipped.design.warnings


def test_actuator_limits_hold(shipped):
    """|ds_i/dt| <= r at every step and the applied actuator sigma_p(s_i) <= p."""
    des = shipped.design
    for k, d in enumerate(des.followers):
        sl = shipped.channels[k]
        f = shipped.per_follower[k]
        assert f['max_abs_rate'] <= d.r + 1e-12 and f['max_abs_actuator'] <= d.p + 1e-12
        assert np.abs(shipped.rate[:, sl]).max() <= d.r + 1e-12
        assert np.abs(shipped.actuator[:, sl]).max() <= d.p + 1e-12


def test_rate_bound_from_state_differences():
    """Independent of the metrics: finite differences of s never exceed r, and the rate
    saturation is really active in this run (so the bound is not vacuous)."""
    des = cs.designed(parse_scenario(_uav_doc([dict(x0=[-3.0, 0.0])], [[0, 1]], duration=20,
                                               dt=0.001, )))
    res = cs.simulate(des, keep_states=True)
    ds = np.diff(res.s[:, 0]) / np.diff(res.t)
    assert np.abs(ds).max() <= 1.0 + 1e-9
    assert res.per_follower[0]['rate_saturation_fraction'] > 0.01
    assert np.abs(ds).max() > 0.99


def test_lyapunov_V_decreases_unsaturated():
    """V = x~'P x~ + |B'P x~ + s - Gamma w|^2 decreases along an unsaturated run with the
    observer converged (eta_i(0) = w(0))."""
    doc = _uav_doc([dict(x0=[0.2, 0.5], s0=[0.0], eta0=[0, 0.5, 0, 0])], [[0, 1]], eps=0.3,
                   duration=20, dt=0.001)
    res = cs.simulate(cs.designed(parse_scenario(doc)), keep_states=True)
    f = res.per_follower[0]
    assert f['position_saturation_fraction'] == 0 and f['rate_saturation_fraction'] == 0
    d = res.design.followers[0]
    w = np.array([[0.0, 0.5, 0, 0]]) + np.outer(res.t, [0.5, 0, 0, 0])
    xt = res.x_tilde
    z = xt @ (d.B.T @ d.P).T + res.s - w @ d.Gamma.T
    V = np.einsum('ti,ij,tj->t', xt, d.P, xt) + (z ** 2).sum(axis=1)
    assert V[0] > 0 and np.all(np.diff(V) < 0) and V[-1] < 1e-3 * V[0]


@pytest.mark.slow
def test_semi_global_far_follower_needs_auto_eps():
    """A follower 40 m away diverges with eps = 0.1 but converges with the eps of auto."""
    far = [dict(x0=[-0.5, 0.0]), dict(x0=[-40.0, 0.0])]
    edges = [[0, 1], [1, 2]]
    res = cs.simulate(cs.designed(parse_scenario(_uav_doc(far, edges, duration=200, p=4.0))))
    assert not res.converged
    assert res.per_follower[1]['tail_error_max'] > 1.0
    sc = parse_scenario(_uav_doc(far, edges, eps='auto', duration=200, p=4.0,
                                    epsilon_grid=[0.1, 0.05, 0.03, 0.02]))
    tuned = cs.tune(sc)
    assert tuned.eps < 0.1
    assert not tuned.steps[0].ok and tuned.rejected_larger.reason
    res = cs.simulate(tuned.design)
    assert res.converged and res.per_follower[1]['tail_error_max'] < sc.tolerance


def test_auto_keeps_large_eps_when_it_works():
    sc = parse_scenario(_uav_doc([dict(x0=[0.5, 0.0])], [[0, 1]], eps='auto', duration=40,
                                    epsilon_grid=[1.0, 0.3, 0.1]))
    tuned = cs.tune(sc)
    assert tuned.eps == 1.0 and len(tuned.steps) == 1 and tuned.design.eps == 1.0


def test_tuning_corners_and_replicas():
    doc = _uav_doc([dict(x0=[0.5, 0.0]), dict(x0=[0.0, 0.1])], [[0, 1], [1, 2]])
    sc = parse_scenario(doc)
    big = cs.replicate(sc, np.array([[0, 0, 0, 0], [1, 1, 1, 1.0]]), np.zeros((2, 2)))
    assert big.N == 4 and sorted(big.graph.edges) == [(0, 1), (0, 3), (1, 2), (3, 4)]
    assert np.allclose(big.followers[2].x0, [1, 1])


def test_assumption4_warning_carries_margin():
    doc = _uav_doc([dict(x0=[0.0, 0.0])], [[0, 1]], duration=5)
    doc.data['leader']['w0'] = [0, 0, 2.5, 0]            # leader accelerates beyond p = 2
    des = cs.designed(parse_scenario(doc))
    assert len(des.warnings) == 1
    assert 'follower 1' in des.warnings[0] and 'Assumption 4' in des.warnings[0]
    assert 'margin p - |Gamma w| = -0.5' in des.warnings[0]


def test_vectorised_matches_per_follower_objects():
    """The stacked simulator and a loop of per-follower node objects give the same run."""
    from zeppelin_swarm.core.steppers import ConsensusLaw, Observer, Plant
    sc = load_scenario(SCENARIOS / 'hetero4.yaml')
    des = cs.designed(sc)
    short = Scenario(**{**sc.__dict__, 'duration': 0.5, 'record_dt': 0.5})
    res = cs.simulate(Design(short, des.followers, des.eps, des.mu), keep_states=True)
    obs = Observer(sc.S, des.mu, sc.dt)
    laws = [ConsensusLaw(d) for d in des.followers]
    plants = [Plant.from_design(d, sc.dt) for d in des.followers]
    x = [f.x0 for f in sc.followers]
    s = [f.s0 for f in sc.followers]
    eta = [f.eta0 for f in sc.followers]
    w = sc.w0
    for _ in range(500):
        u = [law.command(xi, si, ei) for law, xi, si, ei in zip(laws, x, s, eta)]
        eta = [obs.step(eta[i - 1], [eta[j - 1] for j in sc.graph.in_neighbors(i)],
                        w if sc.graph.hears_leader(i) else None) for i in range(1, 5)]
        x, s = zip(*[pl.step(xi, si, ui, w) for pl, xi, si, ui in zip(plants, x, s, u)])
        w = obs.E @ w
    assert np.allclose(res.x[-1], np.concatenate(x)) and np.allclose(res.s[-1], np.concatenate(s))


def _study(name):
    if name == 'hetero4x2':             # 4 blocks of 2 followers, not in id order
        sc = load_scenario(SCENARIOS / 'hetero4.yaml')
        x0 = np.concatenate([f.x0 for f in sc.followers])
        s0 = np.concatenate([f.s0 for f in sc.followers])
        return cs.replicate(sc, [x0, -2 * x0], [s0, s0 + 0.3])
    if name == 'mixed':                 # a block of 2 identical followers + 2 one-of-a-kind
        return parse_scenario(_uav_doc(
            [dict(x0=[-3.0, 0.0]), dict(x0=[1.0, 0.5]), dict(x0=[2.0, 0.0], position_limit=3.0),
             dict(x0=[0.5, -1.0], rate_limit=2.0)], [[0, 1], [1, 2], [0, 3], [2, 4], [3, 4]],
            dt=0.001))
    return load_scenario(SCENARIOS / f'{name}.yaml')


@pytest.mark.parametrize('name', ['uav_chain', 'hetero4', 'hetero_disturbance', 'hetero4x2',
                                  'mixed'])
def test_fused_simulator_equals_unfused_steps(name):
    """simulate (followers in dense blocks, the observer network as one linear map, metrics
    per chunk) gives the trajectories of the unfused stacked steppers to ~1e-12 at every step,
    through the saturated start, across chunk boundaries; its per-step metrics are those of
    the reference trajectories."""
    sc = _study(name)
    des = cs.designed(sc)
    steps = 2000
    short = Scenario(**{**sc.__dict__, 'duration': steps * sc.dt, 'record_dt': sc.dt,
                           'tail': 500 * sc.dt})
    des = Design(short, des.followers, des.eps, des.mu)
    res = cs.simulate(des, keep_states=True, chunk=97)
    x, s, eta, w = (np.array(a) for a in zip(*itertools.islice(cs.reference_steps(des),
                                                                 steps + 1)))
    for got, ref in ((res.x, x), (res.s, s)):
        assert got.shape == ref.shape
        assert np.abs(got - ref).max() <= 1e-12 * max(1.0, np.abs(ref).max())
    obs_err = np.linalg.norm(eta - w[:, None, :], axis=2).max(axis=1)
    assert np.allclose(res.observer_error, obs_err, rtol=1e-9, atol=1e-12)
    fd = des.followers
    xs, qs = cs._offsets([d.n for d in fd]), cs._offsets([d.q for d in fd])
    sat_any = False
    for k, (d, f) in enumerate(zip(fd, res.per_follower)):
        e = x[:, xs[k]] @ d.C.T + w @ sc.Q.T
        en = np.linalg.norm(e, axis=1)
        assert np.allclose(res.error[:, k], en, rtol=1e-9, atol=1e-12)
        assert f['tail_error_max'] == pytest.approx(en[steps - 500:].max(), rel=1e-9)
        sk = s[:-1, qs[k]]                       # the actuator state at the start of each step
        psat = (np.abs(sk) > d.p).any(axis=1).mean()
        assert f['position_saturation_fraction'] == pytest.approx(psat, abs=1.5 / steps)
        assert f['max_abs_actuator'] == pytest.approx(np.minimum(np.abs(sk), d.p).max(),
                                                      rel=1e-9)
        rate = np.diff(s[:, qs[k]], axis=0) / sc.dt          # sigma_r(u) of every step
        assert f['max_abs_rate'] == pytest.approx(np.abs(rate).max(), rel=1e-6)
        assert np.allclose(res.rate[1:, qs[k]], rate, atol=1e-6)
        sat_any |= f['rate_saturation_fraction'] > 0 or psat > 0
    if name in ('uav_chain', 'mixed'):
        assert sat_any                           # the clipped branch of the step is exercised


@pytest.mark.slow
def test_bench_simulate_quick_runs():
    """`zeppelin-swarm bench simulate --quick` runs both studies and reports the in-run ratio."""
    import json
    import subprocess
    import sys
    out = subprocess.run([sys.executable, '-m', 'zeppelin_swarm.cli', 'bench', 'simulate',
                          '--quick'], capture_output=True, text=True, timeout=300, check=True)
    rec = json.loads(out.stdout.strip().splitlines()[-1])
    assert rec['name'] == 'simulate' and rec['large']['followers'] == 1000
    for study in (rec['small'], rec['large']):
        assert study['step_us'] > 0 and study['unfused_step_us'] > 0 and study['speedup'] > 0
