"""``zeppelin-swarm mission`` and ``zeppelin-swarm region``: fly a mission file, debug its map."""
import argparse
import json
import sys

import numpy as np

from ..planning.iris import iris_region
from ..scenario.mission import load_mission
from ..sim.mission import MissionSim
from ..sim.outcome import failure_line
from .plots import draw_map, draw_polytope, plot_mission

__all__ = ['mission_main', 'region_main', 'report_outcome']


def _who_at_span(text):
    """``'WHO@T1-T2'`` (a fault's agents and its time span [s]) -> ``(WHO, T1, T2)``;
    ValueError when the text is not of that form."""
    who, span = text.split('@')
    t1, t2 = span.split('-')
    return who, float(t1), float(t2)


def _agent_span(ap, text, option, ids):
    """``(agent id, T1, T2)`` of an option's ``ID@T1-T2`` (one agent of ``ids``, 0 <= T1 < T2);
    anything else exits 2 naming the option (``ap.error``)."""
    try:
        who, t1, t2 = _who_at_span(text)
        span = (int(who), t1, t2)
    except ValueError:
        ap.error(f'{option}: expected ID@T1-T2 (e.g. 3@12-15), got {text!r}')
    if span[0] not in ids or not 0 <= span[1] < span[2]:
        ap.error(f'{option}: expected an agent id in {ids} and 0 <= T1 < T2, got {text!r}')
    return span


def mission_main(argv):
    """Fly a ``kind: mission`` scenario in one process; print metrics, draw the run."""
    ap = argparse.ArgumentParser(prog='zeppelin-swarm mission', description=mission_main.__doc__)
    ap.add_argument('file', help='mission scenario YAML')
    ap.add_argument('--json', action='store_true', help='print the metrics as one JSON object')
    ap.add_argument('--plot', metavar='FILE.png', help='draw regions, slots, trajectories, modes')
    ap.add_argument('--record', metavar='FILE.mcap',
                    help='write the flight as a multi-process flight records it (the nodes\' '
                         'topics, types and QoS, the scenario attached): zeppelin-swarm plot, '
                         'Foxglove and ros2 bag open it')
    ap.add_argument('--planner-dies', metavar='ID@T',
                    help='fault: agent ID\'s planner dies at T s (its follower brakes its last '
                         'reference after the follower node\'s reference_timeout); the metrics '
                         'include it')
    ap.add_argument('--vehicle-lost', metavar='ID@T1-T2',
                    help='fault: agent ID\'s vehicle link is down from T1 to T2 s (the vehicle '
                         'stops dead where it is; its planner gets the state stale 0.5 s '
                         'later); the metrics include it')
    ap.add_argument('--follower-dies', metavar='ID@T1-T2',
                    help='fault: agent ID\'s follower process dies at T1 s and a new one starts '
                         'at T2 s (the vehicle brakes to rest by itself, as the plant does; its '
                         'planner gets the state stale 0.25 s later); the metrics include it')
    ap.add_argument('--partition', metavar='ID[,ID...]@T1-T2',
                    help='fault: those agents are cut off from the others from T1 to T2 s (no '
                         'peer message crosses either way, as a host whose link is down); '
                         'the metrics include it')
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
    lost, follower = (None if text is None else _agent_span(ap, text, option, scenario.ids)
                      for text, option in ((opts.vehicle_lost, '--vehicle-lost'),
                                           (opts.follower_dies, '--follower-dies')))
    cut = None
    if opts.partition is not None:
        try:
            who, t1, t2 = _who_at_span(opts.partition)
            cut = ([int(i) for i in who.split(',')], t1, t2)
        except ValueError:
            ap.error(f'--partition: expected ID[,ID...]@T1-T2 (e.g. 4@9-12), got '
                     f'{opts.partition!r}')
        if (not set(cut[0]) <= set(scenario.ids) or set(cut[0]) == set(scenario.ids)
                or not 0 <= cut[1] < cut[2]):
            ap.error(f'--partition: expected some (not all) agent ids of {scenario.ids} and '
                     f'0 <= T1 < T2, got {opts.partition!r}')
    bag = None
    if opts.record is not None:
        # lazy: the DDS message classes (cyclonedds), which plot (replay) imports this module
        # without and must not load
        from .flight_bag import FlightBag
        bag = FlightBag(opts.record, scenario, opts.file)
    sim = MissionSim(scenario, planner_dies=dies, recorder=bag, vehicle_lost=lost,
                     partition=cut, follower_dies=follower)
    # the room the planner keeps for the followers' tracking error, computed (issue 11)
    print(sim.agents[0].planning.bounds.line(), file=sys.stderr)
    try:
        metrics = sim.run()
    finally:
        if bag is not None:
            counts = bag.close()
            print(f'{opts.record}: {sum(counts.values())} messages on {len(counts)} topics',
                  file=sys.stderr)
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
        draw_map(ax, world)
        draw_polytope(ax, region.A, region.b, world)
        u = np.linspace(0, 2 * np.pi, 100)
        ell = region.C @ np.vstack([np.cos(u), np.sin(u)]) + region.d[:, None]
        ax.plot(*ell, 'b-', lw=1)
        ax.plot(*seed[:2], 'k+')
        fig.savefig(opts.plot, dpi=120)
        plt.close(fig)
    return 0
