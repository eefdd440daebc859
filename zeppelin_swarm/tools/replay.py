"""A recorded multi-process flight replayed into the mission simulator's log: its plot and metrics.

The MCAP file of ``zeppelin-swarm record`` (or of ``./scripts/demo.sh``) holds, per agent under
``/uav<id>``: ``state`` (AgentState), ``command`` (InputCommand), ``reference`` (Reference),
``hyperplanes`` and ``leader_proposal`` of every cycle. :func:`read_recording` turns them into
the ``log`` that :class:`~zeppelin_swarm.sim.mission.MissionSim` keeps while it flies, so that
the simulator's own :func:`~zeppelin_swarm.tools.plots.plot_mission` and
:func:`~zeppelin_swarm.sim.mission.mission_metrics` draw and measure the recorded flight (the
one reader of recordings: ``zeppelin-swarm plot`` and ``zeppelin-swarm swarm`` both use it):

- the shared epoch of the planners is recovered as the least ``stamp − cycle / rate_hz`` over
  the round-0 hyperplanes (each cycle's first message, sent when the cycle opens at
  ``epoch + cycle / rate_hz``); mission time t = ROS time − epoch − c0 / rate_hz, zero when the
  first cycle c0 recorded opens (as the simulator's first cycle does);
- positions, velocities (``state``) and accelerations ``sigma_p(actuator)`` of every agent are
  interpolated onto the first agent's state times; jerk is ``sigma_r(command input)`` of the
  latest command at each time (zero before the first);
- the virtual leader of cycle c is the agreed proposal — least ``ProposalData.key()`` among the
  cycle's ``leader_proposal`` messages, adopted when feasible or carrying a fallback, else the
  previous one (the rule of :mod:`zeppelin_swarm.planning.cycle`) — from ``c / rate_hz``;
- the common region of cycle c is the polytope of every hyperplane sent in it (Algorithm 2 sends
  each agent's rows, so with no loss this is the intersection of all regions); formation and
  mode per cycle from the ``reference`` messages, the mode being the agents' majority;
- ``planner_cycle_ms`` is, per agent and cycle, the time from the cycle's opening to its
  ``reference`` (compute and communication rounds); the leader's target times as in the
  simulator, when the agreed leader is within ``target_radius`` at a cycle start
  (:func:`zeppelin_swarm.agent.targets.targets_reached`); whether the swarm reached them, and
  every safety figure, from the agents' recorded states
  (:func:`~zeppelin_swarm.sim.outcome.flight_outcome`, as the simulator's metrics).

Reading the file needs only ``mcap`` and ``mcap-ros2-support`` (no DDS).
"""
import argparse
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from ..agent.targets import leader_position, targets_reached
from ..config import Section
from ..core.steppers import sigma_p, sigma_r
from ..errors import ScenarioError
from ..planning.trajectories import trajectory_of
from ..planning.intersection import Polytope
from ..planning.protocol import Mode, agreed_proposal
from ..ros import convert
from ..ros.topics import SCENARIO_ATTACHMENT
from ..scenario.mission import leader_start, load_mission, parse_mission
from ..sim.mission import formation_sequence, log_timeline, mission_metrics
from .mission_cli import report_outcome
from .plots import plot_mission

__all__ = ['RecordedMission', 'read_recording', 'recording_metrics',
           'plot_main', 'SCENARIO_ATTACHMENT']

_TOPICS = ('state', 'command', 'reference', 'hyperplanes', 'leader_proposal')
_PEER = ('hyperplanes', 'leader_proposal', 'formation_vote', 'plan')


@dataclass
class RecordedMission:
    """A recorded flight: ``sc``, ``log`` (keys ``t``, ``p``, ``v``, ``a``, ``j``, ``leader``,
    ``regions``, ``timeline``, ``cycle_ms``, as the simulator keeps them) and ``sim_s`` are what
    :func:`~zeppelin_swarm.tools.plots.plot_mission` draws; :meth:`metrics` measures it.

    ``reached`` are the target times [s], ``sent`` the peer protocol messages recorded,
    ``wall_s`` the recording's span [s], ``epoch`` (ROS s) the planners' epoch, ``origin``
    (ROS s) mission time 0, ``counts`` the messages per topic, ``dropped`` the bad messages left
    out per topic, ``references`` ``{cycle: {agent: (t, ReferenceData)}}`` (t mission time
    of the message, ``start_time`` seconds after the epoch).
    """
    sc: object
    log: dict
    reached: list
    sent: int
    sim_s: float
    wall_s: float
    epoch: float
    origin: float
    counts: dict
    dropped: dict = field(default_factory=dict)
    references: dict = field(default_factory=dict)

    def leader_spread(self, reference_timeout=1.0):
        """How far apart the virtual leaders the agents fly are [m]: per cycle c, every agent's
        latest reference of a cycle <= c (a missed or abandoned cycle leaves the previous one
        in force) that is FORMATION-mode and fresh (not older than ``reference_timeout``, the
        follower's: beyond it the follower holds), sampled over the cycle's period; the
        largest pairwise distance over all cycles (0 when every agent flies the agreed
        leader; cycles where fewer than two agents fly one are left out)."""
        period = 1.0 / self.sc.planner_rate
        shift = self.origin - self.epoch              # mission time 0, s after the epoch
        latest, worst = {}, 0.0
        for c in range(min(self.references, default=0), max(self.references, default=-1) + 1):
            for i, entry in self.references.get(c, {}).items():
                latest[i] = entry
            t0 = c * period - shift                   # mission time of the cycle's start
            flown = [r for t, r in latest.values()
                     if r.mode == Mode.FORMATION and t0 - t <= reference_timeout]
            if len(flown) < 2:
                continue
            times = c * period + np.linspace(0.0, period, 6)
            pos = np.stack([trajectory_of(r.start, r.segments).sample(times - r.start_time)[0]
                            for r in flown])
            gaps = np.linalg.norm(pos[:, None] - pos[None], axis=-1)
            worst = max(worst, float(gaps.max()))
        return worst

    def slot_errors(self, reference_timeout=1.0, every=4):
        """Per agent id the largest distance [m] of its vehicle from the FORMATION reference it
        tracks (slot = leader + offset (20)): at every ``every``-th recorded state time, the
        agent's latest ``reference`` received by then, if FORMATION and not older than
        ``reference_timeout``, at that time. What the formation tracking bound is for (an entry
        into a slot within ``settle_tol`` counts too); 0 for an agent that never flew one."""
        shift = self.origin - self.epoch              # mission time 0, s after the epoch
        t = np.asarray(self.log['t'])[::every]
        P = np.asarray(self.log['p'])[::every]
        out = {}
        for k, i in enumerate(self.sc.ids):
            got = sorted(((tm, c) for c, refs in self.references.items()
                          for a, (tm, _) in refs.items() if a == i))
            at = np.searchsorted(np.array([tm for tm, _ in got]), t, side='right') - 1
            worst = 0.0
            for j in np.unique(at[at >= 0]):
                tm, c = got[j]
                ref = self.references[c][i][1]
                sel = (at == j) & (t - tm <= reference_timeout)
                if ref.mode != Mode.FORMATION or not sel.any():
                    continue
                slot = trajectory_of(ref.start, ref.segments).sample(
                    t[sel] + shift - ref.start_time)[0] + ref.offset
                worst = max(worst, float(np.linalg.norm(P[sel, k] - slot, axis=1).max()))
            out[i] = worst
        return out

    def metrics(self):
        """The ``zeppelin-swarm mission --json`` metrics (messages lost: unknown, None)."""
        return mission_metrics(self.sc, self.log, self.reached, self.sent, None, self.sim_s,
                               self.wall_s)

def _open(path):
    try:
        return open(path, 'rb')
    except OSError as exc:
        raise ScenarioError(path, '', f'cannot read the recording ({exc.strerror})') from None


def _scenario(path, scenario):
    """The scenario given, else the one attached to the recording."""
    if scenario is not None:
        return load_mission(scenario) if isinstance(scenario, (str, Path)) else scenario
    with _open(path) as f:
        try:
            for att in make_reader(f).iter_attachments():
                if att.name == SCENARIO_ATTACHMENT:
                    source = f'{path}:{SCENARIO_ATTACHMENT}'
                    try:
                        data = yaml.safe_load(att.data.decode())
                    except (yaml.YAMLError, UnicodeDecodeError):
                        raise ScenarioError(source, '', 'not valid YAML') from None
                    if not isinstance(data, dict):
                        raise ScenarioError(source, '', 'expected a YAML mapping')
                    return parse_mission(Section(data, source))
        except McapError as exc:
            raise ScenarioError(path, '', f'not a readable MCAP file ({exc})') from None
    raise ScenarioError(path, '', f'the recording has no {SCENARIO_ATTACHMENT} attachment: '
                                  'give the mission file with --scenario')


def _read(path, names):
    """``{topic: [decoded messages]}`` of the topics in ``names`` (log-time order), the span of
    the recording [s] and ``{topic: message count}`` of every topic recorded."""
    out = {n: [] for n in names}
    with _open(path) as f:
        try:
            reader = make_reader(f, decoder_factories=[DecoderFactory()])
            for _, channel, _, msg in reader.iter_decoded_messages(topics=list(names)):
                out[channel.topic].append(msg)
            summary = reader.get_summary()
        except McapError as exc:
            raise ScenarioError(path, '', f'not a readable MCAP file ({exc})') from None
    counts = {n: len(v) for n, v in out.items()}
    stats = summary.statistics if summary else None
    if stats is None:
        return out, 0.0, counts
    for cid, n in stats.channel_message_counts.items():
        counts[summary.channels[cid].topic] = n
    return out, (stats.message_end_time - stats.message_start_time) / 1e9, counts


def read_recording(path, scenario=None, namespace='/uav{id}'):
    """Replay a mission recording into a :class:`RecordedMission`.

    Parameters
    ----------
    path : str or Path
        The ``.mcap`` file.
    scenario : str, Path or MissionScenario, optional
        The mission flown; default the ``scenario.yaml`` attached to the recording.
    namespace : str
        Namespace of agent ``{id}``'s topics.

    Raises
    ------
    ScenarioError
        Unreadable file, no scenario, or no state / hyperplanes of an agent in the recording.
    """
    path = str(path)
    sc = _scenario(path, scenario)
    D, ids, rate = sc.dimension, sc.ids, sc.planner_rate
    topic = {(i, k): f'{namespace.format(id=i)}/{k}' for i in ids for k in _TOPICS}
    msgs, wall, counts = _read(path, topic.values())

    def of(i, kind):
        return msgs[topic[(i, kind)]]

    def parsed(i, kind, read):
        """``read(msg)`` of each message; bad ones (``convert.BadMessage``) left out, counted."""
        out = []
        for m in of(i, kind):
            try:
                out.append(read(m))
            except convert.BadMessage:
                dropped[topic[(i, kind)]] = dropped.get(topic[(i, kind)], 0) + 1
        return out
    dropped = {}

    for i in ids:
        if not of(i, 'state'):
            raise ScenarioError(path, topic[(i, 'state')], 'no messages recorded on this topic '
                                '(is this a recording of this mission?)')
    hyper = [h for i in ids for h in parsed(i, 'hyperplanes',
                                            lambda m: convert.hyperplanes_from_msg(m, D))]
    opened = [(convert.time_of(m.header.stamp), m.cycle)
              for i in ids for m in of(i, 'hyperplanes') if m.round == 0]
    if not opened:
        raise ScenarioError(path, topic[(ids[0], 'hyperplanes')], 'no round-0 hyperplanes '
                            'recorded: the planners never ran a cycle')
    epoch = min(t - c / rate for t, c in opened)
    first_cycle = min(c for _, c in opened)
    origin = epoch + first_cycle / rate

    # states on the first agent's times -----------------------------------------------------
    n = 2 * D
    series = {}
    for i in ids:
        rows = parsed(i, 'state', lambda m: convert.agent_state_from_msg(m, n, D))
        if not rows:
            raise ScenarioError(path, topic[(i, 'state')], f'no AgentState with {n} states and '
                                f'{D} actuators (a {D}-D mission)')
        t = np.array([r[0] for r in rows]) - origin
        series[i] = (t, np.array([r[1] for r in rows]), np.array([r[2] for r in rows]))
    t_grid = series[ids[0]][0]
    t_grid = t_grid[t_grid >= 0.0]

    def interp(t, values):
        return np.stack([np.interp(t_grid, t, values[:, k]) for k in range(values.shape[1])], 1)
    X = np.stack([interp(t, x) for t, x, _ in series.values()], 1)          # (T, N, 2D)
    S = np.stack([interp(t, s) for t, _, s in series.values()], 1)
    J = np.zeros((len(t_grid), len(ids), D))
    for k, i in enumerate(ids):             # the latest command at each time, zero before any
        cmds = parsed(i, 'command', lambda m: convert.command_from_msg(m, D))
        if cmds:
            t_cmd = np.array([c[0] for c in cmds]) - origin
            u = sigma_r(np.array([c[1] for c in cmds]), sc.j_max)
            latest = np.searchsorted(t_cmd, t_grid, side='right') - 1
            J[latest >= 0, k] = u[latest[latest >= 0]]

    # cycles: leader, region, formation and mode ----------------------------------------------
    refs = {}
    for i in ids:
        for t, ref in parsed(i, 'reference', lambda m: convert.reference_from_msg(m, D, epoch)):
            refs.setdefault(ref.cycle, {})[i] = (t - origin, ref)
    proposals = {}
    for i in ids:
        for p in parsed(i, 'leader_proposal', lambda m: convert.proposal_from_msg(m, D)):
            proposals.setdefault(p.cycle, []).append(p)
    rows = {}
    for h in hyper:
        rows.setdefault(h.cycle, []).append((h.normals, h.offsets))

    leaders = []                           # (from time, start, segments) per cycle
    w0 = np.zeros((4, D))
    w0[0] = leader_start(sc)                  # as every planner starts
    leader = (0.0, w0, ())
    cycles = sorted(set(rows) | set(refs))
    log = dict(t=list(t_grid), regions=[], timeline=[], cycle_ms=[])
    starts, at_start = [], []                 # each cycle's opening time and leader position
    for c in cycles:
        t0 = (c - first_cycle) / rate
        p_lead = leader_position(leader, t0)
        starts.append(t0)
        at_start.append(p_lead)
        best = agreed_proposal(proposals.get(c, []))
        if best is not None and best.adopted:
            leader = (t0, best.start, best.segments)
        leaders.append(leader)
        decided = refs.get(c, {})
        log['cycle_ms'] += [1e3 * (t - t0) for t, _ in decided.values()]
        if decided:
            head = decided[min(decided)][1]
            log_timeline(log['timeline'], t0, head.formation,
                         [r.mode for _, r in decided.values()])
            offsets = (sc.formations[head.formation].offsets if head.formation
                       else np.zeros((len(ids), D)))
            region = None
            if c in rows:
                region = Polytope(np.vstack([a for a, _ in rows[c]]),
                                  np.concatenate([b for _, b in rows[c]]))
            k = min(np.searchsorted(t_grid, t0), len(t_grid) - 1)
            log['regions'].append((t0, region, X[k, :, :D], p_lead + offsets))

    # leader position on the grid: the leader decided at the latest cycle start ---------------
    L = np.zeros((len(t_grid), D))
    if leaders:
        which = np.clip(np.searchsorted(starts, t_grid, side='right') - 1, 0, None)
        for k in np.unique(which):
            sel = which == k
            t_from, start, segments = leaders[k]
            L[sel] = trajectory_of(start, segments).sample(t_grid[sel] - t_from)[0]
    log.update(p=list(X[:, :, :D]), v=list(X[:, :, D:]), a=list(sigma_p(S, sc.a_max)),
               j=list(J), leader=list(L))
    if not log['cycle_ms']:
        log['cycle_ms'] = [float('nan')]
    peer = sum(counts.get(f'{namespace.format(id=i)}/{k}', 0) for i in ids for k in _PEER)
    reached = targets_reached(starts, at_start, sc.targets, sc.target_radius)
    return RecordedMission(sc, log, reached, peer, float(t_grid[-1]) if len(t_grid) else 0.0,
                           wall, epoch, origin, counts, dropped, refs)


def recording_metrics(path, scenario=None, namespace='/uav{id}'):
    """The ``zeppelin-swarm mission --json`` metrics of a recorded flight (same keys)."""
    return read_recording(path, scenario, namespace).metrics()


def plot_main(argv):
    """Draw a mission recording (MCAP) with the mission simulator's plot; print its metrics."""
    ap = argparse.ArgumentParser(prog='zeppelin-swarm plot', description=plot_main.__doc__)
    ap.add_argument('file', metavar='FILE.mcap', help='a recording of a mission flight')
    ap.add_argument('-o', '--output', metavar='FILE.png',
                    help='picture to write (default: FILE.png beside the recording)')
    ap.add_argument('--scenario', metavar='MISSION.yaml',
                    help=f'the mission flown (default: the {SCENARIO_ATTACHMENT} attached to '
                         'the recording)')
    ap.add_argument('--namespace', default='/uav{id}', help='namespace of agent {id} '
                    '(default /uav{id})')
    ap.add_argument('--json', metavar='FILE.json', help='also write the metrics there '
                    '(the keys of zeppelin-swarm mission --json)')
    opts = ap.parse_args(argv)
    rec = read_recording(opts.file, opts.scenario, opts.namespace)
    out = opts.output or str(Path(opts.file).with_suffix('.png'))
    plot_mission(rec, out)
    metrics = rec.metrics()
    if opts.json:
        Path(opts.json).write_text(json.dumps(metrics) + '\n')
    print(f'{out}: {len(rec.log["t"])} samples of {len(rec.sc.ids)} agents, '
          f'{len(rec.log["regions"])} cycles; reached all targets: '
          f'{metrics["reached_all_targets"]}, formations: '
          + ' -> '.join(formation_sequence(metrics['formation_timeline'])))
    return report_outcome(metrics['outcome'], 'zeppelin-swarm plot')
