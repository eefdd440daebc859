"""Benchmarks of the consensus core: one follower tick, and whole simulated studies."""
import itertools
import time

import numpy as np

from . import summarize
from ...config import Section
from ...core.lowgain import design_follower
from ...core.models import uav_follower, uav_leader, uav_leader_state
from ...core.steppers import ConsensusLaw, Observer
from ...agent.design import design
from ...scenario.consensus import parse_scenario
from ...sim import consensus as cs

__all__ = ['follower_tick', 'simulate', 'uav_study']


def follower_tick(opts):
    """One follower tick (observer (5) with two in-neighbours + law (6)), 3-axis UAV, in us."""
    S, Q = uav_leader(3)
    design = design_follower(*uav_follower(3), S, Q, 0.1, 2.0, 1.0, id=1)
    obs, law = Observer(S, 2.0, 0.005), ConsensusLaw(design)
    rng = np.random.default_rng(0)
    eta, nbrs = rng.normal(size=12), [rng.normal(size=12), rng.normal(size=12)]
    x, s = rng.normal(size=6), rng.normal(size=3)
    reps, batch = (200, 50) if opts.quick else (2000, 100)
    samples = []
    for _ in range(reps):
        t0 = time.perf_counter()
        for _ in range(batch):
            eta = obs.step(eta, nbrs, None)
            u = law.command(x, s, eta)
        samples.append((time.perf_counter() - t0) / batch * 1e6)
    del u
    return summarize('follower-tick', 'us', samples, goal_median_us=20.0, model='uav D=3',
                     neighbours=2)


def uav_study(n_followers, duration, dt, rng, axes=3, mean_in_degree=2.0):
    """A UAV swarm study: leader (18) cruising, followers (19) on a random digraph.

    Every follower i > 1 hears one earlier follower or the leader (a spanning tree, so
    Assumption 1 holds) plus extra random in-neighbours up to ``mean_in_degree`` on average.
    """
    N = n_followers
    edges = {(0, 1)}
    for i in range(2, N + 1):
        edges.add((int(rng.integers(0, i)), i))
    extra = int(round((mean_in_degree - 1) * N))
    while extra > 0:
        j, i = (int(v) for v in rng.integers(0, N + 1, size=2))
        if i >= 1 and j != i and (j, i) not in edges:
            edges.add((j, i))
            extra -= 1
    followers = [dict(id=i, model='uav', axes=axes,
                      x0=list(np.r_[rng.uniform(-2, 2, axes), np.zeros(axes)]))
                 for i in range(1, N + 1)]
    w0 = uav_leader_state(np.zeros(axes), 0.5 * np.ones(axes) / np.sqrt(axes))
    doc = dict(kind='consensus', name=f'uav{N}',
               leader=dict(model='uav', axes=axes, w0=list(w0)), followers=followers,
               graph=dict(edges=[list(e) for e in sorted(edges)]),
               actuator=dict(position_limit=2.0, rate_limit=1.0),
               control=dict(epsilon=0.1, mu=2.0),
               sim=dict(duration=duration, dt=dt, tail=min(5.0, duration)))
    return parse_scenario(Section(doc, f'<bench uav{N}>'))


def _run(sc):
    t0 = time.perf_counter()
    des = design(sc)
    t1 = time.perf_counter()
    res = cs.simulate(des)
    t2 = time.perf_counter()
    return res, t1 - t0, t2 - t1


def _unfused_step_us(des, steps):
    """Wall time per step of :func:`~zeppelin_swarm.sim.consensus.reference_steps` (the
    unfused stacked steppers, no metrics, built before the clock starts), us: the in-run
    baseline the fused simulator is compared to."""
    run = cs.reference_steps(des)
    next(run)
    t0 = time.perf_counter()
    for _ in itertools.islice(run, steps):
        pass
    return (time.perf_counter() - t0) / steps * 1e6


def simulate(opts):
    """4 UAV followers for 60 s at dt = 1 ms (goal <= 2 s wall) and 1,000 on a random digraph
    (goal real-time factor >= 1); the record's samples are the 4-follower wall times in ms.

    Each study also times the unfused stacked steppers over a shorter span in the same process
    (``unfused_step_us``; no metrics, so ``speedup`` is conservative), a ratio that the load of
    a shared machine affects much less than the wall times.
    """
    rng = np.random.default_rng(0)
    small_duration = 6.0 if opts.quick else 60.0
    sc4 = uav_study(4, small_duration, 1e-3, rng)
    walls, small = [], None
    for _ in range(1 if opts.quick else 3):
        small, _, wall = _run(sc4)
        walls.append(wall * 1e3)
    small_steps = int(round(small_duration / 1e-3))
    small_step_us = min(walls) * 1e3 / small_steps
    small_ref = _unfused_step_us(small.design, 2000 if opts.quick else 10000)
    big_duration = 0.5 if opts.quick else 10.0
    big, design_s, wall = _run(uav_study(1000, big_duration, 1e-3, rng))
    big_step_us = wall * 1e6 / int(round(big_duration / 1e-3))
    big_ref = _unfused_step_us(big.design, 100 if opts.quick else 1000)
    return summarize(
        'simulate', 'ms', walls, goal_small_wall_ms=2000.0,
        small=dict(followers=4, axes=3, duration_s=small_duration, dt_s=1e-3,
                   converged=small.converged, real_time_factor=small_duration / (min(walls) / 1e3),
                   step_us=small_step_us, unfused_step_us=small_ref,
                   speedup=small_ref / small_step_us),
        large=dict(followers=1000, axes=3, duration_s=big_duration, dt_s=1e-3,
                   edges=len(big.design.scenario.graph.edges), design_s=design_s,
                   wall_s=wall, real_time_factor=big_duration / wall, goal_real_time_factor=1.0,
                   step_us=big_step_us, unfused_step_us=big_ref, speedup=big_ref / big_step_us))
