"""``zeppelin-swarm mission`` and ``zeppelin-swarm region``: fly a mission file, debug its map."""
import argparse
import json
import sys

import numpy as np

from ..planning.iris import iris_region
from .mission import MissionSim, load_mission
from .outcome import failure_line

__all__ = ['mission_main', 'region_main', 'report_outcome']


def mission_main(argv):
    """Fly a ``kind: mission`` scenario in one process; print metrics, draw the run."""
    ap = argparse.ArgumentParser(prog='zeppelin-swarm mission', description=mission_main.__doc__)
    ap.add_argument('file', help='mission scenario YAML')
    ap.add_argument('--json', action='store_true', help='print the metrics as one JSON object')
    ap.add_argument('--plot', metavar='FILE.png', help='draw regions, slots, trajectories, modes')
    ap.add_argument('--planner-dies', metavar='ID@T',
                    help='fault: agent ID\'s planner dies at T s (its follower brakes its last '
                         'reference after the follower node\'s reference_timeout); the metrics '
                         'include it')
    opts = ap.parse_args(argv)
    scenario = load_mission(opts.file)
    dies = None
    if opts.planner_dies is not None:
        try:
            who, at = opts.planner_dies.split('@')
            dies = (int(who), float(at))
        except ValueError:
            ap.error(f'--planner-dies: expected ID@T (e.g. 3@12.5), got {opts.planner_dies!r}')
        if dies[0] not in scenario.ids or not dies[1] >= 0:
            ap.error(f'--planner-dies: expected an agent id in {scenario.ids} and T >= 0, '
                     f'got {opts.planner_dies!r}')
    sim = MissionSim(scenario, planner_dies=dies)
    metrics = sim.run()
    if opts.json:
        print(json.dumps(metrics))
    else:
        for key, value in metrics.items():
            print(f'{key}: {value}')
    if opts.plot:
        plot_mission(sim, opts.plot)
    return report_outcome(metrics['outcome'], 'zeppelin-swarm mission')


def report_outcome(outcome, prog):
    """Exit status of a flown mission: 0 when every target was reached by the swarm and every
    safety figure kept, else 1 after one line on stderr naming what failed."""
    line = failure_line(outcome, prog)
    if line is None:
        return 0
    print(line, file=sys.stderr)
    return 1


def region_main(argv):
    """One IRIS region of a mission map from a seed point, every obstacle visible."""
    ap = argparse.ArgumentParser(prog='zeppelin-swarm region', description=region_main.__doc__)
    ap.add_argument('file', help='mission scenario YAML')
    ap.add_argument('--at', required=True, help='seed point X,Y[,Z] (m)')
    ap.add_argument('--json', action='store_true', help='print the region as one JSON object')
    ap.add_argument('--plot', metavar='FILE.png', help='draw the map and the region')
    opts = ap.parse_args(argv)
    scenario = load_mission(opts.file)
    world = scenario.world
    try:
        seed = np.array([float(v) for v in opts.at.split(',')])
    except ValueError:
        ap.error(f'--at: expected {world.dimension} comma-separated numbers, got {opts.at!r}')
    if seed.size != world.dimension:
        ap.error(f'--at: expected {world.dimension} numbers, got {seed.size}')
    region = iris_region(seed, world.obstacle_vertices, world.bounds)
    out = dict(A=region.A.tolist(), b=region.b.tolist(), C=region.C.tolist(), d=region.d.tolist(),
               iterations=int(region.iterations), volumes=[float(v) for v in region.volumes])
    print(json.dumps(out) if opts.json else '\n'.join(f'{k}: {v}' for k, v in out.items()))
    if opts.plot:
        import matplotlib
        matplotlib.use('Agg')
        import matplotlib.pyplot as plt
        fig, ax = plt.subplots(figsize=(6, 5))
        _draw_map(ax, world)
        _draw_polytope(ax, region.A, region.b, world)
        u = np.linspace(0, 2 * np.pi, 100)
        ell = region.C @ np.vstack([np.cos(u), np.sin(u)]) + region.d[:, None]
        ax.plot(*ell, 'b-', lw=1)
        ax.plot(*seed[:2], 'k+')
        fig.savefig(opts.plot, dpi=120)
        plt.close(fig)
    return 0


def _draw_map(ax, world):
    for obs in world.obstacles:
        v = obs.vertices[:, :2]
        ax.fill(v[:, 0], v[:, 1], color='0.6')
    ax.set_xlim(world.lo[0], world.hi[0])
    ax.set_ylim(world.lo[1], world.hi[1])
    ax.set_aspect('equal')


def _draw_polytope(ax, A, b, world, **kw):
    """Fill the 2-D polytope A x <= b (vertices from pairwise face intersections)."""
    pts = []
    for i in range(len(A)):
        for j in range(i + 1, len(A)):
            M = A[[i, j], :2]
            if abs(np.linalg.det(M)) < 1e-12:
                continue
            x = np.linalg.solve(M, b[[i, j]])
            if np.all(A[:, :2] @ x <= b + 1e-9):
                pts.append(x)
    if len(pts) >= 3:
        pts = np.array(pts)
        c = pts.mean(axis=0)
        pts = pts[np.argsort(np.arctan2(pts[:, 1] - c[1], pts[:, 0] - c[0]))]
        ax.fill(pts[:, 0], pts[:, 1], color=kw.get('color', '#c9b3e6'), alpha=kw.get('alpha', 0.5),
                lw=0)


def plot_mission(sim, path, snapshots=6):
    """Figs. 3-4: (a) snapshots of the common region, agents and target slots; (b) agent and
    virtual-leader trajectories; (c) formation and mode over time."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    world = sim.sc.world
    fig, axes = plt.subplots(1, 3, figsize=(17, 5))
    ax = axes[0]
    _draw_map(ax, world)
    regions = sim.log['regions']
    for t, region, agents, slots in regions[::max(1, len(regions) // snapshots)]:
        if region is not None and world.dimension == 2:
            _draw_polytope(ax, region.A, region.b, world, alpha=0.25)
        ax.plot(agents[:, 0], agents[:, 1], 'r.', ms=6)
        ax.plot(slots[:, 0], slots[:, 1], 'b*', ms=6)
    ax.plot(*sim.sc.targets[:, :2].T, 'gx', ms=10)
    ax.set_title('(a) common regions, agents (red), target slots (blue)')
    ax = axes[1]
    _draw_map(ax, world)
    P = np.array(sim.log['p'])
    for k in range(P.shape[1]):
        ax.plot(P[:, k, 0], P[:, k, 1], 'r-', lw=0.8)
    lead = np.array(sim.log['leader'])
    ax.plot(lead[:, 0], lead[:, 1], 'b-', lw=1.2)
    ax.set_title('(b) agents (red) and virtual leader (blue)')
    ax = axes[2]
    tl = sim.log['timeline']
    names = list(sim.sc.formations.names) + ['']
    modes = ['formation', 'transition', 'individual', 'hold']
    ts = [e[0] for e in tl] + [sim.sim_s]
    ax.step(ts, [names.index(e[1]) for e in tl] + [names.index(tl[-1][1])], where='post',
            label='formation')
    ax.step(ts, [len(names) + 1 + modes.index(e[2]) for e in tl]
            + [len(names) + 1 + modes.index(tl[-1][2])], where='post', label='mode')
    ax.set_yticks(range(len(names) + 1 + len(modes)))
    ax.set_yticklabels([n or 'none' for n in names] + [''] + modes)
    ax.set_xlabel('t (s)')
    ax.set_title('(c) formation and mode')
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
