"""``planner`` node: the Section 4.4 cycle of one agent over DDS topics, around
:class:`~zeppelin_swarm.planning.cycle.CycleMachine` (built by
:class:`~zeppelin_swarm.agent.planning.PlanningAssembly`, exactly as the mission simulator
builds it). What is not ROS lives in :mod:`zeppelin_swarm.agent`: the round scheduler, target
sequencing, the cycle records (:mod:`~zeppelin_swarm.agent.cycle_log`) and the marker and path
geometry (:mod:`~zeppelin_swarm.agent.display`).

Cycle c starts at ``epoch + c / rate_hz`` on the shared clock, so all agents agree on cycle
numbers without talking once they agree on ``epoch``. It is either given (``-p epoch:=T``, the
same T for every planner) or agreed on the latched topic ``/mission_starts``
(``zeppelin_swarm_msgs/MissionStart``): every planner sends its own start time there, and the
swarm flies by the earliest of them once every agent's is in (an operator's MissionStart with
``agent_id`` 0 there wins; :func:`~zeppelin_swarm.planning.protocol.agreed_epoch`). With
``wait_for_start`` the planner instead takes the epoch from the operator's ``/mission_start``
(``builtin_interfaces/Time``, the ``/all/start`` service). So agents started by hand, on one machine or many, in any order, fly together. Within a cycle
the rounds (Algorithm 2 hyperplanes, leader proposals, formation votes on every
``formation_every``-th cycle) each carry their cycle and round numbers; a round closes when every
in-neighbour's payload has arrived or at its deadline, whichever comes first (the deadline: the
end of the round's slot of ``cycle_budget`` x the period, weighted towards the rounds that
follow IRIS and the PSO, and at least ``round_timeout`` after the round opened). A
peer that missed the deadline is left out of that round and logged (never waited for). A cycle
still undecided when the next one is due is a *deadline miss*: it is abandoned (counted,
logged; no late PSO, no decision on partial information), the previously agreed reference stays
in force, and the new cycle starts on time.

Subscribes: ``/mission_starts`` (latched); own ``state`` (sensor QoS); own ``command`` (sensor
QoS: the start waits for the follower's first, then unsubscribes); ``/uav<j>/hyperplanes``,
``/uav<j>/leader_proposal``, ``/uav<j>/formation_vote`` of its in-neighbours j and ``/uav<j>/plan`` of every other agent.
Publishes: its start on ``/mission_starts`` (latched); ``reference`` (what the follower tracks), ``hyperplanes``, ``leader_proposal``,
``formation_vote``, ``plan``; for people ``pose`` (geometry_msgs/PoseStamped), ``plan_path`` and
``leader_path`` (nav_msgs/Path), ``markers`` (visualization_msgs/MarkerArray: common region, own
region, formation slots, targets).

Targets: at each cycle start the agent checks the agreed virtual leader against the current
target, as the simulator does, and aims the navigation function at the next one once within
``target_radius``.
"""
import json
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from ..agent.cycle_log import CycleLog
from ..agent.planning import PlanningAssembly, RestartWatch, measured_pva
from ..agent.rounds import RoundScheduler, slot_end
from ..agent.targets import TargetSequence, leader_position
from ..errors import ZeppelinError
from ..planning.protocol import StartData, agreed_epoch
from ..ros import convert
from ..ros.topics import MISSION_PAUSED, MISSION_START, QOS, TYPES
from ..scenario.mission import load_mission
from .common import Latest, declare_agent_id, fail, rejected_summary, run_node
from .planner_messages import (PATH_SAMPLES, PHASE_TOPIC, POSE_HZ, payload_message,
                               pose_message, result_messages)

__all__ = ['PlannerParams', 'PlannerNode', 'PUBLISHES', 'build', 'main']

#: The planner's own topics (relative; peers' under /uav<j>/); types in ``ros.topics.TYPES``.
PUBLISHES = ('reference', 'hyperplanes', 'leader_proposal', 'formation_vote', 'plan', 'pose',
             'plan_path', 'leader_path', 'markers')
START_TYPE = TYPES['mission_starts']


@dataclass(frozen=True)
class PlannerParams:
    """Parameters of the planner node (read once at start)."""
    scenario: str
    agent_id: int
    wait_for_start: bool
    epoch: float
    start_topic: str
    round_timeout: float
    cycle_budget: float
    state_timeout: float
    start_delay: float
    ready_timeout: float
    peer_topic: str
    tick_hz: float
    pose_hz: float
    path_samples: int
    timing_file: str
    frame_id: str

    @classmethod
    def declare(cls, node):
        return cls(
            scenario=node.declare('scenario', None, 'mission scenario file (kind: mission) '
                                  'that every planner, follower and plant of the swarm reads',
                                  kind='str'),
            agent_id=declare_agent_id(node),
            wait_for_start=(wait := node.declare(
                'wait_for_start', False, 'wait for the mission start: take the epoch from the '
                'first sample on /mission_start (builtin_interfaces/msg/Time, latched; '
                'published by the /all/start service) instead of the epoch parameter')),
            epoch=node.declare('epoch', 0.0, 'shared clock epoch [s, ROS time]: cycle c '
                               'starts at epoch + c / rate_hz; the same value for every agent '
                               '(e.g. the launch time); 0: agreed among the agents on '
                               'start_topic (the earliest agent start); ignored with '
                               'wait_for_start', lo=0.0),
            start_topic=node.declare('start_topic', '/mission_starts', 'latched topic of the '
                                     'agents\' MissionStart messages on which they agree on '
                                     'the epoch (without wait_for_start)', kind='str'),
            round_timeout=node.declare('round_timeout', 0.01, 'a round waits at least this '
                                       'long [s] after it opened for missing in-neighbours',
                                       lo=1e-3, hi=5.0),
            cycle_budget=node.declare('cycle_budget', 0.8, 'fraction of the cycle period the '
                                      'rounds may take: round k waits for missing '
                                      'in-neighbours until its slot of it ends (they are then '
                                      'left out of that round)', lo=0.05, hi=1.0),
            state_timeout=node.declare('state_timeout', 0.5, 'own state older than this [s] '
                                       'is late (the cycle is skipped); none arrived for this '
                                       'long: the vehicle is lost', lo=1e-3, hi=60.0),
            start_delay=node.declare('start_delay', 0.5, 'the first cycle starts at least '
                                     'this long [s] after the peers were discovered', lo=0.0,
                                     hi=60.0),
            ready_timeout=node.declare('ready_timeout', 60.0, 'start cycling after this long '
                                       '[s] even if peers are still missing', lo=0.0,
                                       hi=3600.0),
            peer_topic=node.declare('peer_topic', '/uav{id}/{topic}', 'topic {topic} of peer '
                                    'agent {id}', kind='str'),
            tick_hz=node.declare('tick_hz', 100.0, 'rate at which cycle starts and round '
                                 'deadlines are checked [Hz]', lo=10.0, hi=2000.0),
            pose_hz=node.declare('pose_hz', POSE_HZ, 'rate of the PoseStamped for viewers [Hz]',
                                 lo=0.1, hi=100.0),
            path_samples=node.declare('path_samples', PATH_SAMPLES, 'poses per nav_msgs/Path',
                                      lo=2, hi=1000),
            timing_file=node.declare('timing_file', '', 'when set, one JSON line per cycle '
                                     '(phase times, misses) is written there at exit',
                                     kind='str'),
            frame_id=node.declare('frame_id', 'world', 'frame_id of every header', kind='str'))


class PlannerNode:
    """State and wiring of one agent's planner."""

    def __init__(self, node):
        self.node = node
        self.params = prm = PlannerParams.declare(node)
        try:
            self.sc = sc = load_mission(prm.scenario)
        except (ZeppelinError, OSError) as exc:
            fail(node, exc)
        if prm.agent_id not in sc.ids:
            fail(node, ZeppelinError(f'agent_id: {prm.agent_id} is not an agent of '
                                     f'{prm.scenario} (ids {sc.ids})'))
        self.D = D = sc.dimension
        self.planning = PlanningAssembly(sc, prm.agent_id)
        self.ap = ap = self.planning.machine
        node.logger.info(self.planning.bounds.line())
        self.period, self.wait = 1.0 / sc.planner_rate, prm.wait_for_start
        if prm.wait_for_start:
            node.subscription(MISSION_START, TYPES['mission_start'], self._on_operator_start,
                              'latched')
        # pause / resume / abort of the mission (docs/operations.md): while paused this agent
        # proposes a stop, which wins the agreement (as for a lost peer)
        node.subscription(MISSION_PAUSED, TYPES['mission_paused'], self._on_paused, 'latched')
        self.mc = mc = node.message_class
        i = prm.agent_id

        self.state = Latest(node, 'state', TYPES['state'],
                            lambda m: convert.agent_state_from_msg(m, 2 * D, D), 'sensor',
                            wake=False)
        # its follower drives the vehicle once a command of it is seen: the start waits for it;
        # one is enough (the subscription goes then: the follower sends 100 a second)
        self.commanded, self._heard = False, True
        self._command_sub = node.subscription('command', TYPES['command'], self._on_command,
                                              'sensor', wake=False)
        self.pub = {k: node.publisher(k, TYPES[k]) for k in PUBLISHES}
        readers = dict(
            hyperplanes=lambda m: convert.hyperplanes_from_msg(m, D),
            proposal=lambda m: convert.proposal_from_msg(m, D),
            vote=lambda m: convert.vote_from_msg(m, len(sc.formations)))
        self.peer_subs = []
        for j in sorted(ap.in_neighbors):
            for phase, parse in readers.items():
                topic = prm.peer_topic.format(id=j, topic=PHASE_TOPIC[phase])
                self.peer_subs.append(node.subscription(
                    topic, TYPES[PHASE_TOPIC[phase]],
                    lambda m, j=j, parse=parse, topic=topic: self._on_payload(j, m, parse,
                                                                              topic)))
        plans = {j: prm.peer_topic.format(id=j, topic='plan') for j in sc.ids if j != i}
        self.plan_subs = [node.subscription(t, TYPES['plan'],
                                            lambda m, j=j, t=t: self._on_plan(j, m, t))
                          for j, t in plans.items()]

        # the rounds: buffering, late merges, deadlines on the ROS clock (agent.rounds)
        self.rounds = RoundScheduler(ap, clock=node.now, deadline=self._round_deadline)
        self.next_cycle = self.first_cycle = self._t_created = None
        self.targets = TargetSequence(sc.targets, sc.target_radius)
        self.log = CycleLog(ap.settings)
        self._last_pose = -math.inf
        # the mission start: own proposal sent latched, everyone's collected (agreed_epoch)
        self.mission = Path(prm.scenario).stem
        self.epoch, self.starts = None, []
        self.restarts = RestartWatch.of(i, sc)
        if not self.wait:
            self.starts.append(StartData(i, self.mission,
                                         prm.epoch if prm.epoch > 0 else node.now()))
            self.start_pub = node.publisher(prm.start_topic, START_TYPE, QOS['mission_starts'])
            self.start_pub.publish(convert.start_msg(mc, self._header(), self.starts[0]))
            self.start_sub = node.subscription(prm.start_topic, START_TYPE, self._on_start,
                                               'gathered')
            self._agree()
        node.timer(1.0 / prm.tick_hz, self.tick)
        node.logger.info(
            f'planner {i} of {prm.scenario}: {sc.planner_rate:g} Hz cycle, votes every '
            f'{ap.settings.formation_every} cycles, {ap.d} rounds per phase, hears '
            f'{sorted(ap.in_neighbors)}, epoch '
            + ('from ' + MISSION_START if self.wait else f'{prm.epoch:.3f} (given)'
               if prm.epoch > 0 else f'agreed on {prm.start_topic}'))

    # -- the mission start -----------------------------------------------------------------------
    def _on_start(self, msg):
        try:
            start = convert.start_from_msg(msg)
        except convert.BadMessage as exc:
            self.node.reject(self.start_sub.topic, str(exc))
            return
        if start.mission != self.mission:
            self.node.warn_once(('mission', start.mission), f'{self.start_sub.topic}: ignoring '
                                f'the start of mission {start.mission!r} (flying '
                                f'{self.mission!r})')
            return
        self.restarts.start_heard(start.agent_id, convert.time_of(msg.header.stamp), self.ap)
        if start not in self.starts:
            self.starts.append(start)
            self._agree()

    def _agree(self):
        """Fix the epoch from the starts received, until the first cycle is chosen."""
        epoch = agreed_epoch(self.starts, self.sc.ids)
        if epoch is None or epoch == self.epoch:
            return
        if self.next_cycle is not None:
            self.node.warn_once('late-start', f'{self.start_sub.topic}: a start (epoch '
                                f'{epoch:.3f}) came after cycling began on epoch '
                                f'{self.epoch:.3f}; ignored')
            return
        self.epoch = epoch
        self.node.logger.info(f'mission start agreed: epoch {epoch:.3f} (from '
                              f'{len(self.starts)} start(s) on {self.start_sub.topic})')

    def _on_operator_start(self, msg):
        if self.epoch is None:
            self.epoch = convert.time_of(msg)
            self.node.logger.info(f'mission start: epoch {self.epoch:.3f} (in '
                                  f'{self.epoch - self.node.now():.2f} s)')

    def _on_paused(self, msg):
        if bool(msg.data) != self.ap.paused:
            self.ap.paused = bool(msg.data)
            self.node.logger.info('mission paused: proposing a stop' if msg.data else
                                  'mission resumed')

    # -- clock ---------------------------------------------------------------------------------
    def mission_time(self, now=None):
        """Seconds since the epoch on the shared clock."""
        return (self.node.now() if now is None else now) - self.epoch

    def _start_of(self, c):
        return c * self.period

    # -- incoming --------------------------------------------------------------------------------
    def _on_payload(self, sender, msg, parse, topic):
        try:
            payload = parse(msg)
        except convert.BadMessage as exc:
            self.node.reject(topic, str(exc))
            return
        status = self.rounds.receive(sender, payload)
        if status == 'refused':
            self.node.reject(topic, 'refused by the cycle (wrong phase, duplicate or size)')
        if status in ('taken', 'refused'):
            self._pump()
        elif status == 'late':
            self.node.logger.debug(f'late payload from {sender}: cycle {payload.cycle} round '
                                   f'{payload.round} (now cycle {self.rounds.cycle} round '
                                   f'{self.rounds.round})')

    def _on_plan(self, sender, msg, topic):
        try:
            plan = convert.plan_from_msg(msg, self.D, self.epoch or 0.0)
        except convert.BadMessage as exc:
            self.node.reject(topic, str(exc))
            return
        self.restarts.plan_heard(plan.cycle, sender, plan.start[0])
        if self.epoch is None:          # a peer already cycling; its next plan will do
            return
        self.ap.receive_plan(sender, plan)

    # -- the cycle -------------------------------------------------------------------------------
    def tick(self):
        now = self.node.now()
        if self.wait and self.epoch is None:    # wait_for_start: no /mission_start yet
            return
        if self.next_cycle is None and not self._ready(now):
            return
        t = self.mission_time(now)
        if t >= self._start_of(self.next_cycle):
            if self.rounds.busy:
                self._miss()
            self._start(self.next_cycle, now)
            self.next_cycle = max(self.next_cycle + 1, math.floor(t / self.period) + 1)
        if self.rounds.busy:
            self._pump()
        if now - self._last_pose >= 1.0 / self.params.pose_hz and self.state.value is not None:
            self._last_pose = now
            _, x, _, _ = self.state.value
            topic, msg = pose_message(self.mc, self._header(self.state.t), x, self.D)
            self.pub[topic].publish(msg)

    def _on_command(self, msg):
        self.commanded = True
        self.node.destroy_subscription(self._command_sub)

    def _ready(self, now):
        """Start cycling once the own state, a command of the own follower and every peer are
        there (or ``ready_timeout``): the first cycle is the first one ``start_delay`` after
        that, so that agents that become ready together (discovery is symmetric) begin with
        the same cycle. (Across hosts with 30 % loss two followers got their vehicle's state
        7 s after their planners did; the swarm flew off and one slot ran into a vehicle
        still at rest at its start, 0.04 m. A planner that waits for its follower starts
        later than its peers: they hold at the start for it, ``PeerLiveness``.)"""
        prm = self.params
        if self._t_created is None:
            self._t_created = now
        absent = sorted({sub.topic for sub in self.peer_subs + self.plan_subs
                         if sub.publisher_count() == 0})
        if not self.commanded:
            absent.insert(0, f'{self.node.resolve("command")} (its follower)')
        if self.state.value is None:
            absent.insert(0, self.state.topic)
        if self.epoch is None:
            missing = sorted(set(self.sc.ids) - {s.agent_id for s in self.starts})
            absent.append(f'{self.start_sub.topic} (starts of agents {missing})')
        late = now - self._t_created > prm.ready_timeout
        if absent and not late:
            return False
        if absent:
            self.node.logger.warn(f'starting without {absent} after {prm.ready_timeout:g} s')
        if self.epoch is None:          # late: the earliest start heard
            self.epoch = min(s.epoch for s in self.starts)
        t = self.mission_time(now) + prm.start_delay
        self.next_cycle = max(0, math.ceil(t / self.period - 1e-9))
        self.first_cycle = self.next_cycle
        self.node.logger.info(f'peers discovered: first cycle {self.next_cycle} at t = '
                              f'{self._start_of(self.next_cycle):.2f} s after the epoch')
        return True

    def _pva(self, telemetry, lost):
        """The own state, at rest where last seen without ``telemetry``; ``lost``: failsafe."""
        self.ap.vehicle_lost, self.ap.vehicle_measured = lost, lost and telemetry
        _, x, s, _ = self.state.value
        return measured_pva(x, s, self.sc.a_max, at_rest=not telemetry)

    def _start(self, c, now):
        timeout = self.params.state_timeout
        # a lost link is reported stale (stamped with the last measurement), a dead bridge not at
        # all (PX4 holds): the failsafe hold plans from either; a late state skips the cycle
        fresh, heard = self.state.fresh(now, timeout), self.state.heard(timeout)
        lost = self.state.value is not None and bool(self.state.value[3] or not heard)
        if self.state.value is not None and heard != self._heard:
            self._heard = heard
            self.node.logger.info(f'cycle {c}: ' + ('state again' if heard else f'no state for '
                                  f'{timeout:g} s: its vehicle is lost, at rest where last seen'))
        if not (fresh or lost):
            self.log.skipped()
            self.node.warn_once('no-state', f'cycle {c}: no fresh state on {self.state.topic}: '
                                'cycles are skipped until it arrives')
            return
        self.restarts.cycle_starts(self.planning, c, not self.log.records, self.targets)
        t0 = self._start_of(c)
        self._advance_target(t0)
        out = self.rounds.start(c, t0, self._pva(fresh, lost), self.sc.world.obstacle_vertices)
        self.log.started(c, 1e3 * (self.mission_time(now) - t0))
        self._publish(0, out)

    def _publish(self, k, out):
        """Publish this agent's round-k payload (the round is open: what peers already sent
        for it was taken by the scheduler)."""
        self._publish_payload(k, out)
        self._round_opened = time.perf_counter()

    def _round_deadline(self, cycle, k, opened):
        """When round k of ``cycle`` (opened at ``opened``, ROS time) closes with in-neighbours
        missing: the end of its slot, at least ``round_timeout`` after it opened."""
        return max(opened + self.params.round_timeout,
                   self.epoch + self._start_of(cycle)
                   + slot_end(k, self.ap.rounds(cycle), self.ap.d,
                              self.params.cycle_budget * self.period))

    def _publish_payload(self, k, out):
        topic, msg = payload_message(self.mc, self._header(), self.ap.phase(k), out)
        self.pub[topic].publish(msg)

    def _pump(self):
        """Close rounds that are complete (or past their deadline)."""
        rounds = self.rounds
        while rounds.due():
            c, k = rounds.cycle, rounds.round
            missing = self.ap.missing()
            self.log.round_closed(k, 1e3 * (time.perf_counter() - self._round_opened), missing)
            if missing:
                self.node.logger.info(f'cycle {c} round {k} ({self.ap.phase(k)}): '
                                      f'{sorted(missing)} missed the deadline, left out')
            # closing the last hyperplane round starts the PSO: when it would end after the
            # next cycle start the cycle is a miss anyway, and abandoning it now leaves the
            # CPU to the peers and the followers
            left = self.epoch + self._start_of(c + 1) - self.node.now()
            if k == self.ap.d - 1 and self.log.proposal_too_late(left):
                self._miss('its PSO would end after the next cycle start')
                return
            out = rounds.close()
            if out is None:
                self._decided(c)
            else:
                self._publish(k + 1, out)

    def _miss(self, why='undecided at the next cycle start'):
        """The cycle in progress cannot be decided in its period: abandon it.

        No late PSO and no decision on whatever arrived: the planner state stays as the last
        decided cycle left it, so the previously agreed leader (and reference) stays in force.
        The follower keeps tracking that reference -- continuous, planned over the horizon
        inside the common region it was agreed in, ending in a state the leader can brake
        from -- and brakes it once it is older than its ``reference_timeout``. Peers that did
        decide fly the new leader, which starts from the same agreed ``w(t0)``, so the two
        differ only by what the new jerk pieces add within a cycle (mm), and the next cycle
        every agent hears puts them back on one leader.
        """
        c, k = self.rounds.cycle, self.rounds.round
        self.log.missed(self.ap, k, self.targets.index)
        self.node.logger.warn(f'cycle {c} missed its deadline ({why}, round {k} of '
                              f'{self.ap.rounds(c)}): abandoned, the previous reference stays '
                              'in force')
        self.rounds.abandon()

    def _decided(self, cycle):
        cycle_ms = 1e3 * (self.mission_time() - self._start_of(cycle))
        log = self.node.logger
        for level, text in self.log.decided(self.ap, cycle_ms, self.targets.index):
            # one call site per severity: rclpy refuses a call site whose severity changes
            if level == 'error':
                log.error(text)
            elif level == 'warn':
                log.warn(text)
            else:
                log.info(text)
        self._publish_results()

    # -- outputs -----------------------------------------------------------------------------
    def _header(self, t=None):
        return convert.header(self.node, self.node.now() if t is None else t,
                              self.params.frame_id)

    def _publish_results(self):
        out = self.ap.outcome
        for topic, msg in result_messages(self.mc, self._header, self.ap, self.sc, self.epoch,
                                          self._start_of(out.cycle), self.params.path_samples):
            self.pub[topic].publish(msg)

    def _advance_target(self, t0):
        """Next target once the agreed leader is within target_radius (as the simulator)."""
        seq = self.targets
        if seq.advance(t0, leader_position(self.ap.leader, t0), self.planning.nf.set_target):
            self.node.logger.info(f'target {seq.index - 1} reached at t = {t0:.2f} s')
            if seq.done:
                self.node.logger.info('last target reached: the mission is complete')
        self.ap.target = seq.index

    def report(self):
        """The exit line, and the timing file (one JSON object per cycle)."""
        counts = self.log.counts
        counts['late'], counts['merged_late'] = self.rounds.late, self.ap.merged_late
        if self.params.timing_file:
            with open(self.params.timing_file, 'w') as fh:
                for rec in self.log.records:
                    fh.write(json.dumps(rec) + '\n')
                fh.write(json.dumps(dict(summary=counts, first_cycle=self.first_cycle,
                                         epoch=self.epoch,
                                         rejected_by_cycle=self.ap.rejected,
                                         rejected=self.node.rejected_count())) + '\n')
        self.node.logger.info(f'planner {self.ap.agent_id}: {counts}; targets reached '
                              f'{self.targets.index}/{len(self.sc.targets)}; '
                              + rejected_summary(self.node))


def build(node):
    """Set up the planner on ``node``; returns its exit report."""
    return PlannerNode(node).report


def main(args=None):
    return run_node('planner', args, __doc__, build)


if __name__ == '__main__':
    sys.exit(main())
