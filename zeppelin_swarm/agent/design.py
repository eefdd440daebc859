"""What a follower is, designed: the low-gain law (6) and observer gain of every follower of a
consensus scenario (:func:`design`, Assumptions 1-4 checked), and of one mission agent
(:func:`agent_design`, models (18)/(19)); :func:`agent_model` gives either kind's agent as the
vehicle a plant simulates. The simulators and the nodes both build from here.
"""
from dataclasses import dataclass, field, replace

import numpy as np

from ..core import lowgain
from ..core.graph import check_mu, choose_mu
from ..core.lowgain import design_follower
from ..core.models import uav_follower, uav_leader
from ..core.steppers import Observer
from ..errors import ScenarioError
from ..scenario.consensus import Scenario

__all__ = ['Design', 'design', 'leader_trajectory', 'agent_design', 'AgentModel', 'agent_model']


@dataclass(frozen=True, eq=False)
class Design:
    """A scenario with every follower designed at one eps and the observer gain mu."""
    scenario: Scenario
    followers: tuple          # FollowerDesign per follower, in id order
    eps: float
    mu: float
    warnings: tuple = field(default=())
    margins: tuple = field(default=())     # (delta_p, delta_r) of Assumption 4 per follower


def leader_trajectory(scenario):
    """The leader state (1) every ``record_dt`` over the run, (K, s) (exact, e^{S record_dt})."""
    sc = scenario
    E = Observer(sc.S, 1.0, sc.record_dt).E
    steps = int(round(sc.duration / sc.record_dt)) + 1
    w_traj = np.empty((steps, sc.S.shape[0]))
    w_traj[0] = sc.w0
    for k in range(1, steps):
        w_traj[k] = E @ w_traj[k - 1]
    return w_traj


def design(scenario, eps=None):
    """Check Assumptions 1-4 and design every follower at ``eps`` (default: the scenario's).

    Raises AssumptionError (naming the follower and assumption) when the design is impossible;
    returns Assumption 4 margin problems, which depend on w(0), as warnings.
    """
    sc = scenario
    eps = sc.epsilon if eps is None else eps
    if eps == 'auto':
        # the semi-global search runs the closed loop (zeppelin_swarm.sim.consensus.tune)
        raise ScenarioError(sc.source, 'control.epsilon', 'a number here; epsilon: auto is '
                            'chosen by the simulator (zeppelin-swarm tune FILE), then written '
                            'into the file')
    cache = {}                          # followers of one model share one design

    def one(f):
        key = tuple(m.tobytes() + bytes(str(m.shape), 'ascii') for m in (f.A, f.B, f.C, f.W))
        key += (f.p, f.r)
        if key not in cache:
            cache[key] = lowgain.design_follower(f.A, f.B, f.C, f.W, sc.S, sc.Q, eps, f.p, f.r,
                                                 f.id)
        return replace(cache[key], id=f.id)

    designs = tuple(one(f) for f in sc.followers)
    demands = [lowgain.leader_demand(d.Gamma, sc.S) for d in designs]
    lowgain.check_leader_spectrum(sc.S, sc.w0, demands, [d.id for d in designs])
    mu = choose_mu(sc.S, sc.graph, sc.observer_rate) if sc.mu == 'auto' else sc.mu
    check_mu(sc.S, sc.graph, mu)
    warnings, margins = [], []
    w_traj = leader_trajectory(sc)
    for d, H in zip(designs, demands):
        dp, dr = lowgain.demand_margins(H, d.q, w_traj, d.p, d.r)
        margins.append((dp, dr))
        if dp <= 0 or dr <= 0:
            warnings.append(
                f'follower {d.id}: the leader demand is not strictly inside the actuator limits '
                f'over the run (Assumption 4): margin p - |Gamma w| = {dp:.4g}, '
                f'r - |Gamma S w| = {dr:.4g}')
    if sc.dt > 2 * eps ** 2:
        warnings.append(f'sim.dt = {sc.dt:g} s exceeds 2 eps^2 = {2 * eps ** 2:.3g}: the sampled '
                        'actuator loop of (6) (gain 1/eps^2) chatters at the rate limit; '
                        'use dt < 2 eps^2')
    return Design(sc, designs, float(eps), float(mu), tuple(warnings), tuple(margins))


def agent_design(sc, agent_id):
    """``(S, Q, FollowerDesign)`` of agent ``agent_id``: models (18)/(19), law (6) with the
    scenario's epsilon, p = a_max and r = j_max (the follower node's and the simulator's)."""
    D = sc.dimension
    S, Q = uav_leader(D)
    A, B, C, W = uav_follower(D)
    return S, Q, design_follower(A, B, C, W, S, Q, sc.epsilon, sc.a_max, sc.j_max,
                                 id=int(agent_id))


@dataclass(frozen=True, eq=False)
class AgentModel:
    """One agent as a vehicle (what a plant simulates and a bridge checks), of either kind.

    Attributes
    ----------
    design : zeppelin_swarm.core.lowgain.FollowerDesign
        Model (2) (A, B, C, W), limits p and r, law (6).
    x0 : (n,) array
        Initial state (a mission agent: its ``start`` at rest).
    s0 : (q,) array
        Initial actuator state.
    warnings : tuple of str
        The design's warnings (Assumption 4 margins) for the node to log.
    """
    design: object
    x0: np.ndarray
    s0: np.ndarray
    warnings: tuple = ()


def agent_model(scenario, agent_id):
    """The :class:`AgentModel` of agent ``agent_id`` of a consensus or mission scenario
    (``ValueError`` when it has no such agent)."""
    sc, i = scenario, int(agent_id)
    if sc.kind == 'mission':
        if i not in sc.ids:
            raise ValueError(f'{i} is not an agent of {sc.source} (ids {sc.ids})')
        D = sc.dimension
        x0 = np.concatenate([sc.starts[sc.ids.index(i)], np.zeros(D)])
        return AgentModel(agent_design(sc, i)[2], x0, np.zeros(D))
    if not 1 <= i <= sc.N:
        raise ValueError(f'{i} is not a follower of {sc.source} (ids 1..{sc.N})')
    des = design(sc)
    spec = sc.followers[i - 1]
    return AgentModel(des.followers[i - 1], spec.x0, spec.s0, des.warnings)
