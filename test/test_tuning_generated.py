"""epsilon: auto on generated Section 3 cases: random heterogeneous followers (stabilizable
(A_i, B_i), the regulator equations (3) solvable, Assumption 4 margins drawn), random digraphs
with a spanning tree rooted at the leader, random initial sets. What auto picks converges from
every corner and what it rejects as larger does not, each checked by independent runs (one
flight per corner, no replicas, no early stop)."""
from dataclasses import replace

import numpy as np
import pytest

from zeppelin_swarm.agent.design import design
from zeppelin_swarm.config import Section
from zeppelin_swarm.core import lowgain, tuning
from zeppelin_swarm.errors import AssumptionError
from zeppelin_swarm.scenario.consensus import parse_scenario
from zeppelin_swarm.sim import consensus as cs


def _model(rng):
    """A random follower model of one of the kinds a scenario may hold (eigenvalues of A with
    Re <= 0, Assumption 3), with random input and output maps."""
    kind = rng.integers(4)
    if kind == 0:
        A = [[0, 1], [0, 0]]
    elif kind == 1:
        A = [[0, 1], [-rng.uniform(0.3, 2.0), 0]]
    elif kind == 2:
        A = [[0, 1], [-rng.uniform(0.5, 2.0), -rng.uniform(0.3, 1.5)]]
    else:
        A = [[0, 1, 0], [0, 0, 1], [0, 0, -rng.uniform(0.5, 2.0)]]
    A = np.array(A, float)
    n = len(A)
    q = 2 if n == 3 and rng.random() < 0.5 else 1
    B = np.zeros((n, q))
    B[-1, 0] = rng.uniform(0.5, 1.5)
    if q == 2:
        B[1, 1] = rng.uniform(0.5, 1.5)
    B += rng.normal(0, 0.2, (n, q))
    C = np.zeros((1, n))
    C[0, 0] = 1.0
    C[0, 1:] = rng.normal(0, 0.2, n - 1)
    return A, B, C


def generated_case(seed, n_followers=3, duration=80.0, dt=0.008):
    """A consensus scenario document drawn from ``seed`` (and the Assumption 4 margins)."""
    rng = np.random.default_rng(seed)
    omega, amp = rng.uniform(0.3, 0.7), rng.uniform(0.5, 1.5)
    S, Q, w0 = np.array([[0, omega], [-omega, 0]]), np.array([[-1.0, 0]]), np.array([amp, 0.0])
    t = np.linspace(0, 2 * np.pi / omega, 200)
    orbit = amp * np.stack([np.cos(omega * t), -np.sin(omega * t)], axis=1)
    followers = []
    for i in range(1, n_followers + 1):
        while True:
            A, B, C = _model(rng)
            try:
                Pi, Gamma = lowgain.solve_regulator(A, B, C, np.zeros((len(A), 2)),
                                                    S, Q)
                lowgain.check_stabilizable(A, B)
                break
            except AssumptionError:
                continue
        demand_p = np.abs(orbit @ Gamma.T).max()
        demand_r = np.abs(orbit @ (Gamma @ S).T).max()
        p = demand_p + rng.uniform(0.5, 1.5) * max(demand_p, 0.5)      # Assumption 4 margins
        r = demand_r + rng.uniform(0.5, 1.5) * max(demand_r, 0.5)
        x0 = Pi @ w0 + rng.uniform(-1, 1, len(A)) * rng.uniform(0.5, 5.0)
        followers.append(dict(id=i, A=A.tolist(), B=B.tolist(), C=C.tolist(), x0=x0.tolist(),
                              position_limit=float(p), rate_limit=float(r)))
    order = rng.permutation(n_followers) + 1
    edges = [[0, int(order[0])]]
    for k in range(1, n_followers):                  # a spanning tree rooted at the leader
        edges.append([int(rng.choice(np.r_[0, order[:k]])), int(order[k])])
    for _ in range(rng.integers(0, 3)):               # and a few more edges (maybe cycles)
        j, i = rng.integers(0, n_followers + 1), rng.integers(1, n_followers + 1)
        if j != i and [int(j), int(i)] not in edges:
            edges.append([int(j), int(i)])
    doc = dict(kind='consensus', leader=dict(S=S.tolist(), Q=Q.tolist(), w0=w0.tolist()),
               followers=followers, graph=dict(edges=edges),
               control=dict(epsilon='auto', mu='auto', epsilon_grid=[1.0, 0.3, 0.1],
                            initial_set=dict(x=float(rng.uniform(0.1, 0.5)), max_corners=4,
                                             seed=int(seed))),
               sim=dict(duration=duration, dt=dt, tail=5.0, tolerance=0.01))
    return parse_scenario(Section(doc, f'generated seed {seed}'))


def _independent(sc, eps):
    """Converged per corner, by a run that shares nothing with the search's: every corner
    flown for the whole duration (no early stop) as a disjoint copy with its own observers,
    judged by the converged criterion on that corner's followers."""
    x0s, s0s = cs.initial_corners(sc)
    big = replace(cs.replicate(sc, x0s, s0s), copies=1, base_graph=None)
    res = cs.simulate(design(big, eps))
    tails = np.array([f['tail_error_max'] for f in res.per_follower])
    return [tuning.tail_verdict(res.t, res.error[:, c * sc.N:(c + 1) * sc.N],
                                tails[c * sc.N:(c + 1) * sc.N], sc.tolerance, sc.tail).converged
            for c in range(len(x0s))]


SEEDS = [2024, 4711, 31337]
_picked = {}


@pytest.mark.parametrize('seed', SEEDS)
def test_auto_picks_a_converging_eps_and_rejects_only_failing_larger_ones(seed):
    sc = generated_case(seed)
    try:
        result = cs.tune(sc)
    except AssumptionError as exc:
        smallest = min(sc.epsilon_grid)
        assert not all(_independent(sc, smallest)), str(exc)
        assert 'what would help' in str(exc)
        _picked[seed] = None
        return
    assert all(_independent(sc, result.eps))
    chosen = result.chosen
    assert chosen.certificate is not None and 'holds' in chosen.certificate
    for step in result.steps:
        if step.eps > result.eps:
            assert not step.ok and not all(_independent(sc, step.eps)), step.reason
    _picked[seed] = (result.eps, len(result.steps))


def test_generated_cases_exercise_both_outcomes():
    """Not vacuous: among the seeds some eps was chosen, and some larger eps was rejected."""
    if len(_picked) < len(SEEDS):
        for seed in SEEDS:
            if seed not in _picked:
                test_auto_picks_a_converging_eps_and_rejects_only_failing_larger_ones(seed)
    chosen = [v for v in _picked.values() if v is not None]
    assert chosen and any(n > 1 for _, n in chosen)
