"""Planning benchmarks (``zeppelin-swarm bench iris|navigation-function|planner-cycle|mission``)."""
import time

import numpy as np

from . import summarize

__all__ = ['iris']


def iris(opts):
    """One IRIS region on a 6 m x 5 m map with 20 random box obstacles (goal: <= 10 ms).

    A fresh seeded map and free seed per sample; the first solve of each problem size (cvxpy
    compilation) is done before timing.
    """
    from ..planning.iris import iris_region
    from ..planning.world import World, box_vertices
    rng = np.random.default_rng(0)
    n = 20 if opts.quick else 200
    cases = []
    while len(cases) < n:
        centres = rng.uniform([0, 0], [6, 5], (20, 2))
        half = rng.uniform(0.1, 0.35, (20, 2))
        world = World([0, 0], [6, 5], [box_vertices(c - h, c + h) for c, h in zip(centres, half)])
        seed = rng.uniform([0.1, 0.1], [5.9, 4.9])
        if world.clearance(seed)[0] > 0.05:
            cases.append((seed, world.obstacle_vertices, world.bounds))
    for case in cases[:5]:
        iris_region(*case)                                   # warm-up: build the problems
    samples, iterations, faces = [], [], []
    for case in cases:
        tic = time.perf_counter()
        region = iris_region(*case)
        samples.append(1e3 * (time.perf_counter() - tic))
        iterations.append(region.iterations)
        faces.append(len(region.b))
    return summarize('iris', 'ms', samples, obstacles=20, dimension=2, goal_ms=10.0,
                     iterations_mean=float(np.mean(iterations)),
                     halfspaces_mean=float(np.mean(faces)))
