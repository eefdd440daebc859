"""``zeppelin-swarm swarm FILE [--out DIR] [--domain N] [--drop-rate R] [--host ID=NETNS ...]
[--backend rclpy|dds] [--container] [--time-limit S] [--json FILE] [--plot PNG]``: fly a mission
as node processes over DDS (:class:`~.swarm_run.SwarmFlight`), record it, score the recording
and print the metrics as one JSON line; exit 0 only when the swarm reached every target safely
and every node exited 0.
"""
import argparse
import importlib.util
import json
import sys
from pathlib import Path

from ..ros.discovery import domain_id
from ..sim.mission import formation_sequence
from .faults import fault_summary
from .mission_cli import report_outcome
from .plots import plot_mission
from .replay import read_recording
from .swarm_run import SwarmFlight, planner_counts

__all__ = ['swarm_main']


def swarm_main(argv):
    """Fly a kind: mission scenario as separate processes over DDS; record, score and plot it."""
    ap = argparse.ArgumentParser(prog='zeppelin-swarm swarm', description=swarm_main.__doc__)
    ap.add_argument('file', help='mission scenario YAML')
    ap.add_argument('--out', metavar='DIR', default='results',
                    help='output folder (default: results)')
    ap.add_argument('--domain', metavar='N', type=int,
                    help='ROS_DOMAIN_ID 0..232 of the flight (default: $ROS_DOMAIN_ID or 0)')
    ap.add_argument('--drop-rate', metavar='R', type=float, default=0.0,
                    help='fraction of peer protocol messages each planner drops (test hook)')
    ap.add_argument('--time-limit', metavar='S', type=float, help='seconds of flight at most '
                    '(default: the scenario\'s sim.duration)')
    ap.add_argument('--json', metavar='FILE.json', help='write the metrics there (always '
                    'printed as one JSON line too)')
    ap.add_argument('--plot', metavar='FILE.png', help='draw the flight from the recording')
    ap.add_argument('--host', metavar='ID=NETNS', action='append', default=[],
                    help="run agent ID's processes on a test host, the network namespace NETNS "
                    '(scripts/hosts.sh); repeatable; discovery is then by multicast on the '
                    "hosts' segment")
    ap.add_argument('--standin', metavar='ID', type=int, action='append', default=[],
                    help="agent ID's vehicle is the MAVLink stand-in flown by a bridge over UDP "
                    'loopback (plant in MAVLink mode + bridge, as a PX4-class vehicle is '
                    'flown); repeatable')
    ap.add_argument('--container', action='store_true', help="each agent's plant and "
                    'follower in one process (the container node), its planner apart')
    ap.add_argument('--backend', choices=('rclpy', 'dds'), help='middleware of the node '
                    'processes (default: rclpy when it imports, as on a sourced ROS 2 Jazzy, '
                    'else dds); the recorder and the watcher are DDS either way')
    opts = ap.parse_args(argv)
    if not 0.0 <= opts.drop_rate <= 1.0:
        ap.error(f'--drop-rate: expected a number in [0, 1], got {opts.drop_rate}')
    try:
        domain = domain_id(None if opts.domain is None else {'ROS_DOMAIN_ID': str(opts.domain)})
    except ValueError as exc:
        ap.error(f'--domain: {exc}')
    hosts = {}
    for item in opts.host:
        agent, _, netns = item.partition('=')
        if not agent.isdigit() or not netns:
            ap.error(f'--host: expected ID=NETNS (e.g. 3=zhost-2), got {item!r}')
        if not Path('/var/run/netns', netns).exists():
            ap.error(f'--host {item}: no network namespace {netns!r} on this machine '
                     '(make test hosts with scripts/hosts.sh up N)')
        hosts[int(agent)] = netns
    backend = opts.backend or ('rclpy' if importlib.util.find_spec('rclpy') else 'dds')
    try:
        flight = SwarmFlight(opts.file, opts.out, domain, drop_rate=opts.drop_rate,
                             backend=backend, hosts=hosts, container=opts.container,
                             standins=opts.standin)
    except ValueError as exc:
        flag = {'standins': '--standin'}.get(str(exc).split(':')[0], '--host')
        ap.error(f'{flag}: {exc}')
    interrupted, watched = False, None
    try:
        with flight:
            flight.start()
            try:
                watched = flight.fly(opts.time_limit)
            except KeyboardInterrupt:
                interrupted = True
            codes = flight.stop()
    except RuntimeError as exc:
        print(f'zeppelin-swarm swarm: error: {exc}', file=sys.stderr)
        return 1
    rec = read_recording(flight.mcap, flight.sc)
    metrics = rec.metrics()
    metrics.update(planner_counts(flight.timing()), exit_codes=codes,
                   faults=fault_summary(rec, flight.timing(), flight.faults),
                   cpu_share={k: round(v, 3) for k, v in flight.cpu_share().items()},
                   watched=watched, recording=str(flight.mcap))
    print(json.dumps(metrics))
    if opts.json:
        Path(opts.json).write_text(json.dumps(metrics, indent=1) + '\n')
    if opts.plot:
        plot_mission(rec, opts.plot)
    bad = {k: v for k, v in codes.items() if v != 0}
    print(f'[swarm] targets {len(metrics["targets_reached_at_s"])}/{len(flight.sc.targets)} '
          f'reached by the swarm (leader {len(rec.reached)}; mission time '
          f'{metrics["mission_time_s"]}), formations '
          f'{" -> ".join(formation_sequence(metrics["formation_timeline"]))}, '
          f'min distance {metrics["min_inter_agent_distance"]:.3f} m (need '
          f'{metrics["separation_required"]:.2f}), min clearance '
          f'{metrics["min_obstacle_clearance"]:.3f} m, deadline misses '
          f'{metrics["deadline_misses"]}, exit codes ' + ('all 0' if not bad else str(bad)),
          file=sys.stderr)
    flown = report_outcome(metrics['outcome'], 'zeppelin-swarm swarm') == 0
    return 0 if flown and not bad and not interrupted else 1
