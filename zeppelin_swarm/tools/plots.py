"""Drawings of runs: a consensus study (:func:`plot_consensus`) and a mission, in-process or
replayed from a recording (:func:`plot_mission`, the paper's Figs. 3-4).

matplotlib is imported inside the drawing functions (a heavy optional dependency that the
commands which draw nothing never load).
"""
import numpy as np

from ..core.graph import observer_abscissa
from ..planning.intersection import polygon_vertices

__all__ = ['plot_consensus', 'plot_mission', 'draw_map', 'draw_polytope']


def draw_map(ax, world):
    for obs in world.obstacles:
        v = obs.vertices[:, :2]
        ax.fill(v[:, 0], v[:, 1], color='0.6')
    ax.set_xlim(world.lo[0], world.hi[0])
    ax.set_ylim(world.lo[1], world.hi[1])
    ax.set_aspect('equal')


def draw_polytope(ax, A, b, world, **kw):
    """Fill the 2-D polytope A x <= b (vertices from pairwise face intersections)."""
    pts = polygon_vertices(A, b)
    if len(pts) >= 3:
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
    draw_map(ax, world)
    regions = sim.log['regions']
    for t, region, agents, slots in regions[::max(1, len(regions) // snapshots)]:
        if region is not None and world.dimension == 2:
            draw_polytope(ax, region.A, region.b, world, alpha=0.25)
        ax.plot(agents[:, 0], agents[:, 1], 'r.', ms=6)
        ax.plot(slots[:, 0], slots[:, 1], 'b*', ms=6)
    ax.plot(*sim.sc.targets[:, :2].T, 'gx', ms=10)
    ax.set_title('(a) common regions, agents (red), target slots (blue)')
    ax = axes[1]
    draw_map(ax, world)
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


def plot_consensus(result, path):
    """Draw |e_i| (log), actuator position and rate against their limits, observer error."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    des = result.design
    t = result.t
    fig, ax = plt.subplots(4, 1, figsize=(9, 11), sharex=True)
    floor = 1e-12
    for k, d in enumerate(des.followers):
        line, = ax[0].semilogy(t, np.maximum(result.error[:, k], floor), label=f'follower {d.id}')
        sl = result.channels[k]
        for c, ch in enumerate(range(sl.start, sl.stop)):
            ax[1].plot(t, result.actuator[:, ch], color=line.get_color(),
                       lw=1 if c == 0 else 0.6, label=f'{d.id}' if c == 0 else None)
            ax[2].plot(t, result.rate[:, ch], color=line.get_color(), lw=1 if c == 0 else 0.6)
        if len(des.followers) <= 12:
            for a, lim in ((ax[1], d.p), (ax[2], d.r)):
                a.axhline(lim, color=line.get_color(), ls='--', lw=0.6)
                a.axhline(-lim, color=line.get_color(), ls='--', lw=0.6)
    ax[0].axhline(des.scenario.tolerance, color='k', ls=':', lw=0.8, label='tolerance')
    ax[0].set_ylabel('|e_i|')
    ax[0].set_title(f'{des.scenario.name or des.scenario.source}: eps = {des.eps:g}, '
                    f'mu = {des.mu:.3g}, converged = {result.converged}')
    ax[1].set_ylabel('sigma_p(s_i)  (limit dashed)')
    ax[2].set_ylabel('ds_i/dt  (limit dashed)')
    ax[3].semilogy(t, np.maximum(result.observer_error, floor), 'k')
    rate = -observer_abscissa(des.scenario.S, des.scenario.graph, des.mu)
    ax[3].semilogy(t, max(result.observer_error[0], floor) * np.exp(-rate * t), 'k:', lw=0.8,
                   label=f'exp(-{rate:.3g} t)')
    ax[3].set_ylabel('max_i |eta_i - w|')
    ax[3].set_xlabel('t (s)')
    for a in ax:
        a.grid(True, alpha=0.3)
    if len(des.followers) <= 12:
        ax[0].legend(fontsize=7, loc='upper right')
    ax[3].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
