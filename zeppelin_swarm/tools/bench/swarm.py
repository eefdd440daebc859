"""``bench swarm``: the planner cycle in the multi-process flight (4 agents, 13 processes; with
``--container`` the plant and follower of each agent in one process).

Flies Scenario 2 (``--quick``: Scenario 1 for 8 s; ``--agents 8``, ``--mission FILE``) with
:class:`~zeppelin_swarm.tools.swarm_run.SwarmFlight` and reads the planners' timing files: the
wall time of each phase of every cycle (regions = IRIS, rounds = time spent waiting in the
communication rounds, pso = the leader proposal, formation = the decision incl. the own MPC),
the whole cycle (cycle start to decision), deadline misses (goal: 0 at 4 Hz on 2 cores), peers
left out of rounds, the CPU share (CPU s / wall s) of every process (``agent``: a
container of plant and follower), and the swarm's outcome scored from the recording as
``zeppelin-swarm swarm`` scores it (targets reached by the agents' centroid, least separation
against 2 r, least clearance, limits: ``safe`` and ``complete``).
"""
import tempfile

import numpy as np

from ...agent.tracking import planner_bounds
from ..replay import read_recording
from ..swarm_run import SwarmFlight, planner_counts

from . import mission_file, summarize

__all__ = ['swarm']

_PHASES = dict(regions='iris_ms', rounds='wait_ms', pso='proposal_ms', formation='decide_ms')


def swarm(opts):
    quick = getattr(opts, 'quick', False)
    scenario = mission_file(opts, 'paper_scenario1.yaml' if quick else 'paper_scenario2.yaml')
    with tempfile.TemporaryDirectory() as out:
        container = bool(getattr(opts, 'container', False))
        with SwarmFlight(scenario, out, 88, log=lambda text: None,
                         container=container) as flight:
            flight.start()
            watch = flight.fly(time_limit=8.0 if quick else None)
            codes = flight.stop()
        timing = flight.timing()
        rec = read_recording(flight.mcap, flight.sc)
        outcome = rec.metrics()['outcome']
        slot_errors = rec.slot_errors()
    cycles = [c for t in timing.values() for c in t['cycles']]
    counts = {k: v or 0 for k, v in planner_counts(timing).items()}
    phases = {name: summarize(name, 'ms', [c[key] for c in cycles if key in c])
              for name, key in _PHASES.items()}
    cpu = flight.cpu_share()
    by_node = {node: float(np.mean([v for k, v in cpu.items() if k.startswith(node)]))
               for node in ('plant', 'follower', 'planner', 'agent', 'recorder')
               if any(k.startswith(node) for k in cpu)}
    return summarize(
        'swarm', 'ms', [c['cycle_ms'] for c in cycles if 'cycle_ms' in c],
        scenario=scenario.name, agents=len(flight.sc.ids), container=container,
        processes=len(cpu), cycles=len(cycles),
        rate_hz=flight.sc.planner_rate,
        deadline_misses=counts['deadline_misses'], left_out=counts['left_out'],
        late_payloads=counts['late'], merged_late=counts['merged_late'],
        skipped_cycles=counts['skipped'], disagreements=counts['disagreements'],
        phases={k: {x: v[x] for x in ('n', 'median', 'p95', 'p99', 'max')}
                for k, v in phases.items()},
        targets_watched=len(watch['reached']),
        targets_reached=sum(t['reached'] for t in outcome['targets']),
        targets=len(outcome['targets']), safe=outcome['safe'], complete=outcome['complete'],
        slot_error_m={str(i): round(e, 4) for i, e in slot_errors.items()},
        formation_bound_m=planner_bounds(flight.sc).formation,
        min_separation=round(outcome['separation']['value'], 4),
        separation_required=outcome['separation']['limit'],
        min_clearance=round(outcome['clearance']['value'], 4),
        cpu_share_mean={k: round(v, 4) for k, v in by_node.items()},
        cpu_share_total=round(float(sum(cpu.values())), 3),
        exit_codes_ok=all(c == 0 for c in codes.values()))
