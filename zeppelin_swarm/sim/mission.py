"""A whole Section 4/5 mission in one process, with the agents the planner and follower nodes run
(:mod:`zeppelin_swarm.agent`).

Per agent: one :class:`~zeppelin_swarm.planning.cycle.CycleMachine` (IRIS, Algorithm 2, PSO
leader proposal, formation vote, own MPC) at the planner rate, and a follower running observer
(5) and law (6) on the shifted output (20) against the :class:`ReferenceData` its planner gives,
on a plant (19) with both saturations at the control rate. Between agents a simulated network on
the scenario graph carries the cycle's plain payloads (the same fields the topics carry), with
optional seeded loss and delay. Everything random comes from the scenario's seeds.
"""
import time

import numpy as np

from ..agent.ops import CommandLossBrake
from ..agent.planning import PlanningAssembly, formation_navigation, measured_pva
from ..agent.rounds import RoundScheduler, run_cycle
from ..agent.targets import TargetSequence, leader_position
from ..agent.tracking import (ReferenceTracker, reference_timeout_of, tracking_bounds,
                              tracking_tolerance)
from ..core.steppers import Plant, sigma_p, sigma_r
from ..planning.protocol import majority_mode
from .outcome import SwarmProgress, flight_outcome

__all__ = ['MissionSim', 'mission_metrics', 'run_mission', 'formation_sequence', 'log_timeline']


# -- simulation --------------------------------------------------------------------------------
class _Network:
    """Delivery on the scenario graph with seeded loss and delay (a message later than the
    round deadline misses its round)."""

    def __init__(self, params, in_neighbors):
        self.rng = np.random.default_rng(params['seed'])
        self.p = params
        self.in_neighbors = in_neighbors
        self.sent = self.lost = 0

    def delivered(self):
        self.sent += 1
        p = self.p
        late = p['delay_s'] + p['jitter_s'] * self.rng.random() > p['round_s']
        if late or (p['loss'] > 0 and self.rng.random() < p['loss']):
            self.lost += 1
            return False
        return True


class _Agent:
    """One agent: planner objects (:class:`PlanningAssembly`, as in the planner node) and follower
    objects (:class:`ReferenceTracker`, as in the follower node)."""

    def __init__(self, sc, k, nf):
        D = sc.dimension
        self.id, self.sc, self.nf = sc.ids[k], sc, nf
        self.planning = PlanningAssembly(sc, self.id, nf)
        self.machine = self.planning.machine
        self.rounds = RoundScheduler(self.machine)      # closed in lock step by run_cycle
        dt = 1.0 / sc.control_rate
        self.tracker = ReferenceTracker(sc, self.id, dt, self.machine.leader[1])
        self.plant = Plant.from_design(self.tracker.design, dt)
        self.x = np.concatenate([sc.starts[k], np.zeros(D)])
        self.s = np.zeros(D)
        self.u = np.zeros(D)          # the follower's last command (before sigma_r)
        self.brake_at = np.inf        # a dead planner's follower brakes its reference then
        self.braking = False          # ... and has (its commands are MODE_HOLD)
        self.link_lost = False        # its vehicle link is down: the vehicle stands still
        self.follower_dead = None     # [s] when its follower died (None: it runs)
        self.failsafe = CommandLossBrake.of_mission(sc, D)      # the plant's, on its death
        self.restarting = False       # a new follower: it takes the vehicle over where it is

    def restart_planner(self):
        """A new planner process: built afresh (the initial leader, target 0), joining."""
        self.planning = PlanningAssembly(self.sc, self.id, self.nf)
        self.machine = self.planning.machine
        self.rounds = RoundScheduler(self.machine)
        self.machine.join()

    def kill_follower(self, t):
        """The follower process dies at ``t`` [s]: no command reaches the plant from now."""
        self.follower_dead = float(t)

    def restart_follower(self):
        """A new follower process: its tracker built afresh (as the node builds it); it takes
        the vehicle over where it is with the planner's next reference."""
        self.tracker = ReferenceTracker(self.sc, self.id, self.tracker.dt, self.machine.leader[1])
        self.follower_dead = None
        self.restarting = True

    def control_step(self, t):
        """One control tick: observer (5) fed by the reference, law (6) on (20), plant (19);
        at ``brake_at`` the follower node's reaction to a stale reference
        (:meth:`ReferenceTracker.brake`). With its follower dead the plant flies the last
        command for the failsafe's ``hold``, then its failsafe brake
        (:class:`~zeppelin_swarm.agent.ops.CommandLossBrake`, as the ``plant`` node does); a
        restarted follower starts tracking from the vehicle's state (``tracker.restart``)."""
        D = self.sc.dimension
        if self.follower_dead is not None:
            fs = self.failsafe
            if fs.flies(t - self.follower_dead, np.inf):
                self.x, self.s = self.plant.step(self.x, self.s, self.u)
                return sigma_r(self.u, self.sc.j_max)
            if not fs.active:
                fs.begin(t, np.vstack([self.x[:D], self.x[D:], sigma_p(self.s, self.sc.a_max)]))
            p, v, a = fs.state(t + self.tracker.dt)
            self.x, self.s = np.concatenate([p, v]), a.copy()
            return np.zeros(D)
        if self.failsafe.active:
            self.failsafe.end()
        if self.restarting:
            self.tracker.restart(self.x, self.s)
            self.restarting = False
        if t >= self.brake_at:
            self.tracker.brake(t)
            self.brake_at, self.braking = np.inf, True
        self.tracker.step(t)
        self.u = u = self.tracker.command(self.x, self.s)
        if self.link_lost:            # nothing reaches the vehicle: it stays where it stopped
            D = self.sc.dimension
            self.x[D:], self.s[:] = 0.0, 0.0
            return np.zeros(D)
        jerk = sigma_r(u, self.sc.j_max)
        self.x, self.s = self.plant.step(self.x, self.s, u)
        return jerk


class MissionSim:
    """N agents, the planner cycle, the network and the followers, stepped at the control rate.

    Parameters
    ----------
    scenario : MissionScenario
    planner_dies : (int, float), optional
        ``(agent_id, t)``: that agent's planner process dies at t (s): from its next cycle it
        sends and receives nothing, and its follower tracks the last reference it got for
        ``reference_timeout`` more seconds, then brakes it, as the follower node does.
    planner_back : float, optional
        With ``planner_dies``: a new planner of that agent starts at this time (s), as a
        restarted process does: it joins the flying swarm (``CycleMachine.join``), and its
        peers hear of its new start (``CycleMachine.peer_restarted``).
    reference_timeout : float, optional
        The follower node's ``reference_timeout`` parameter (s); default, as there: the
        scenario's ``peer_timeout`` plus one planner period.
    cycle_clock : callable, optional
        The clock (s) each agent's planner cycle is timed with (``log['cycle_ms']``): default
        ``time.perf_counter`` (wall time, load-sensitive); ``time.process_time`` gives the
        process's CPU time, what a cycle costs whatever else the host runs.
    vehicle_lost : (int, float, float), optional
        ``(agent_id, t_from, t_until)``: that agent's vehicle link is down from ``t_from`` to
        ``t_until`` (s). The vehicle stops dead where it is and stays (the MAVLink stand-in
        paused with SIGSTOP in ``test/test_restarts.py``; PX4 holds position when its offboard
        setpoints stop); its planner gets its state stale from ``t_from + link_timeout`` (the
        bridge's ``heartbeat_timeout``) until ``t_until`` and, as the planner node does
        without telemetry, takes the vehicle at rest where it was last seen.
    link_timeout : float, optional
        [s] see ``vehicle_lost`` (default 0.5, the bridge's).
    follower_dies : (int, float, float), optional
        ``(agent_id, t_dies, t_back)``: that agent's follower process dies at ``t_dies`` and a
        new one starts at ``t_back`` (s; inf: never). The plant flies the last command for its
        failsafe's ``hold`` and then brakes to rest by itself at the leader's limits
        (:class:`~zeppelin_swarm.agent.ops.CommandLossBrake`, the ``plant`` node's failsafe);
        its planner gets the state stale (its vehicle lost, flying its failsafe) from
        ``t_dies + command_timeout`` until the new follower runs, which takes the vehicle over
        where it is with the planner's first reference after ``t_back`` (the follower node:
        it holds until its first reference).
    command_timeout : float, optional
        [s] see ``follower_dies`` (default 0.25, the ``plant`` node's).
    partition : (iterable of int, float, float), optional
        ``(agent_ids, t_from, t_until)``: those agents are cut off from the others from
        ``t_from`` to ``t_until`` (s), as a host whose link is down: no payload or plan
        crosses the cut either way (each side still hears itself; the network's own loss
        applies to what does not cross), and every agent's follower and vehicle fly what its
        own planner decides (``test/test_hosts.py`` cuts a test host with iptables).
    recorder : object, optional
        Sees the flight as the nodes publish it: ``payload(t0, agent, round, payload,
        spent)`` for every round payload an agent sends in the cycle opened at t0 [s] (after
        ``spent`` s of its compute), ``decided(t0, agent, cycle_s)`` for every agent that
        decided it (``cycle_s``: its compute time),
        ``control(t, agent)`` after every agent's control tick at t (the agent's ``x``,
        ``s`` are the plant's state after it, ``u`` the command, ``braking`` its mode);
        e.g. :class:`zeppelin_swarm.tools.flight_bag.FlightBag`.
    """

    def __init__(self, scenario, planner_dies=None, reference_timeout=None,
                 cycle_clock=time.perf_counter, planner_back=None, recorder=None,
                 vehicle_lost=None, link_timeout=0.5, partition=None, follower_dies=None,
                 command_timeout=0.25):
        sc = self.sc = scenario
        self.recorder = recorder
        self.cycle_clock = cycle_clock
        D, N = sc.dimension, len(sc.ids)
        self.nf = formation_navigation(sc)
        g = sc.graph
        in_nb = {i: [j for j in g.in_neighbors(i) if j != 0] for i in sc.ids}
        self.agents = [_Agent(sc, k, self.nf) for k in range(N)]
        self.dies = (None, np.inf) if planner_dies is None else (int(planner_dies[0]),
                                                                   float(planner_dies[1]))
        self.back = np.inf if planner_back is None else float(planner_back)
        self.link = None if vehicle_lost is None else (
            int(vehicle_lost[0]), float(vehicle_lost[1]), float(vehicle_lost[2]))
        self.link_timeout = float(link_timeout)
        self.follower_death = None if follower_dies is None else (
            int(follower_dies[0]), float(follower_dies[1]), float(follower_dies[2]))
        self.command_timeout = float(command_timeout)
        self.partition = None if partition is None else (
            frozenset(int(i) for i in partition[0]), float(partition[1]), float(partition[2]))
        self.reference_timeout = (reference_timeout_of(sc) if reference_timeout is None
                                  else float(reference_timeout))
        self.head = self.agents[0].machine          # a running agent's planner, for the logs
        self.orphan = None                          # the agent whose planner died
        self.net = _Network(sc.network, in_nb)
        self.out_nb = {j: [i for i in sc.ids if j in in_nb[i]] for j in sc.ids}
        self.targets = TargetSequence(sc.targets, sc.target_radius)
        self.log = dict(t=[], p=[], v=[], a=[], j=[], leader=[], regions=[], timeline=[],
                        cycle_ms=[], slots=[], cycles=[])

    # planner cycle ----------------------------------------------------------------------------
    def _linked(self, t0):
        """``(sender, receiver) -> bool``: whether a message between them can cross the
        ``partition`` in the cycle opened at t0 [s] (then the network's loss decides)."""
        if self.partition is None or not self.partition[1] <= t0 < self.partition[2]:
            return lambda j, i: True
        side = self.partition[0]
        return lambda j, i: (j in side) == (i in side)

    def planner_cycle(self, cycle, t0):
        """One cycle for every agent whose planner runs, round by round over the simulated
        network (:func:`~zeppelin_swarm.agent.rounds.run_cycle`)."""
        obstacles = self.sc.world.obstacle_vertices
        dead, t_dies = self.dies
        if self.orphan is not None and t0 >= self.back:     # a new planner for it
            self.orphan.restart_planner()
            for a in self.agents:
                if a is not self.orphan:
                    a.machine.peer_restarted(dead)
            self.orphan, self.back, self.dies = None, np.inf, (None, np.inf)
            dead = None
        running = [a for a in self.agents if a.id != dead or t0 < t_dies]
        if len(running) < len(self.agents) and self.orphan is None:   # it has just died
            self.orphan = self.agents[self.sc.ids.index(dead)]
            # the follower node brakes once its newest reference (stamped at its cycle's t0)
            # is older than reference_timeout
            self.orphan.brake_at = (self.orphan.tracker.reference.start_time
                                    + self.reference_timeout)
        if self.link is not None:
            lost, t_from, t_until = self.link
            for a in running:
                if a.id == lost:      # at rest where last seen: no state while lost
                    a.machine.vehicle_lost = t_from + self.link_timeout <= t0 < t_until
                    a.machine.vehicle_measured = False
        if self.follower_death is not None:
            who, t_dies, t_back = self.follower_death
            for a in running:
                if a.id == who:
                    if a.follower_dead is not None and t0 >= t_back:
                        a.restart_follower()           # its first reference is set below
                    a.machine.vehicle_lost = (a.follower_dead is not None
                                              and t0 >= t_dies + self.command_timeout)
                    a.machine.vehicle_measured = True    # the plant's state, braking
        spent = {}
        # a lost vehicle's planner has it at rest where it was last seen, as the node does
        states = {a.id: measured_pva(a.x, a.s, self.sc.a_max) for a in running}
        rec, by_id = self.recorder, {a.id: a for a in running}
        linked = self._linked(t0)
        run_cycle({a.id: a.rounds for a in running}, cycle, t0, states, obstacles,
                  deliver=lambda k, j, i: linked(j, i) and self.net.delivered(),
                  deliver_plan=lambda i, j: linked(i, j) and self.net.delivered(),
                  clock=self.cycle_clock, spent=spent,
                  sent=None if rec is None else lambda k, i, p: rec.payload(
                      t0, by_id[i], k, p, spent.get(i, 0.0)))
        for a in running:
            a.tracker.set_reference(a.machine.reference)
            a.braking = False
            if rec is not None:
                rec.decided(t0, a, spent[a.id])
        self.log['cycle_ms'] += [1e3 * spent[a.id] for a in running]
        self.head = running[0].machine
        return self.head

    def _advance_target(self, t):
        """Next target once the agreed virtual leader is within target_radius of the current."""
        p = leader_position(self.head.leader, t)
        self.targets.advance(t, p, self.nf.set_target)
        return p

    def run(self):
        """Fly until ``settle_s`` after the swarm reached the last target (its centroid, the
        rule of :func:`~zeppelin_swarm.sim.outcome.swarm_reached`; the virtual leader's arrival
        only hands out the next target) or ``sim.duration``."""
        sc = self.sc
        dt = 1.0 / sc.control_rate
        per_cycle = int(round(sc.control_rate / sc.planner_rate))
        steps = int(round(sc.duration * sc.control_rate))
        cycle, end_at = 0, None
        swarm = SwarmProgress(sc.targets, sc.target_radius + tracking_tolerance(sc))
        wall = time.perf_counter()
        for n in range(steps):
            t = n * dt
            if n % per_cycle == 0:
                lead_p = self._advance_target(t)
                if end_at is None and swarm.done:
                    end_at = t + sc.settle
                if end_at is not None and t >= end_at:
                    break
                head = self.planner_cycle(cycle, t)
                self._log_cycle(t, head, lead_p)
                cycle += 1
            if self.link is not None:
                for a in self.agents:
                    a.link_lost = a.id == self.link[0] and self.link[1] <= t < self.link[2]
            if self.follower_death is not None:
                who, t_dies, t_back = self.follower_death
                a = self.agents[self.sc.ids.index(who)]
                if a.follower_dead is None and t_dies <= t < t_back:
                    a.kill_follower(t)

            jerks = [a.control_step(t) for a in self.agents]
            if self.recorder is not None:
                for a in self.agents:
                    self.recorder.control(t, a)
            self._log_state(t + dt, jerks)
            if not swarm.done:              # (a mean per control step only until then)
                swarm.update(t + dt, np.mean(self.log['p'][-1], axis=0))
        self.wall_s = time.perf_counter() - wall
        self.sim_s = self.log['t'][-1] if self.log['t'] else 0.0      # the last state flown
        return self.metrics()

    # logging and metrics ---------------------------------------------------------------------
    def _log_cycle(self, t, head, lead_p):
        modes = [a.machine.mode for a in self.agents]
        # the template flown or, in a switch, switched to
        self.log['cycles'].append((t, [int(m) for m in modes],
                                   [a.machine.heading or '' for a in self.agents]))
        log_timeline(self.log['timeline'], t, head.heading, modes)
        region = head.outcome.common if head.outcome is not None else None
        offsets = head.offsets_at([t])[0]            # the slots (moving in a switch)
        self.log['regions'].append((t, region, np.array([a.x[:self.sc.dimension] for a in self.agents]),
                                    lead_p + offsets))

    def _log_state(self, t, jerks):
        D = self.sc.dimension
        L = self.log
        L['t'].append(t)
        L['p'].append([a.x[:D].copy() for a in self.agents])
        L['v'].append([a.x[D:].copy() for a in self.agents])
        L['a'].append([sigma_p(a.s, self.sc.a_max) for a in self.agents])
        L['j'].append(jerks)
        L['leader'].append(leader_position(self.head.leader, t))

    def metrics(self):
        return mission_metrics(self.sc, self.log, self.targets.reached, self.net.sent, self.net.lost,
                               self.sim_s, self.wall_s)


def mission_metrics(sc, log, reached, sent, lost, sim_s, wall_s):
    """The metrics of a mission flight (``zeppelin-swarm mission --json``) from its log.

    Parameters
    ----------
    sc : MissionScenario
        The mission flown.
    log : dict
        ``p``, ``v``, ``a``, ``j``: per sample (N, D) positions [m], velocities [m/s],
        accelerations [m/s^2], jerks [m/s^3] (ENU world); ``leader``: per sample (D,) virtual
        leader position [m]; ``cycle_ms``: planner cycle times [ms]; ``timeline``: formation
        entries — as :class:`MissionSim` keeps it, or rebuilt from a recording.
    reached : list of float
        Mission times [s] at which the virtual leader entered each target's radius, in order
        (the paper's rule for the next target; reported as ``leader_reached_at_s``). Whether
        the *swarm* reached a target is judged from the agents' trajectories
        (:func:`~zeppelin_swarm.sim.outcome.flight_outcome`, key ``outcome``):
        ``reached_all_targets``, ``targets_reached_at_s`` and ``mission_time_s`` are its.
    sent, lost : int or None
        Peer messages sent and lost.
    sim_s, wall_s : float
        Mission time flown and wall time taken [s].
    """
    P, V, A, J = (np.array(log[k]) for k in ('p', 'v', 'a', 'j'))      # (T, N, D)
    diff = P[:, :, None, :] - P[:, None, :, :]
    dist = np.linalg.norm(diff, axis=3)
    N = P.shape[1]
    dist[:, np.arange(N), np.arange(N)] = np.inf
    clear = sc.world.clearance(P.reshape(-1, sc.dimension))
    lead = np.array(log['leader'])
    ms = np.array(log['cycle_ms'])

    def vs(x, lim):
        return {'value': float(np.abs(x).max()), 'limit': lim}
    outcome = flight_outcome(
        log['t'], P, V, A, J, targets=sc.targets, target_radius=sc.target_radius,
        tolerance=tracking_tolerance(sc), agent_radius=sc.agent_radius, world=sc.world,
        limits=(sc.v_max, sc.a_max, sc.j_max), leader_reached=reached)
    swarm_at = [tg['swarm_at_s'] for tg in outcome['targets']]
    return {
        'reached_all_targets': outcome['reached_all_targets'],
        'mission_time_s': outcome['mission_time_s'],
        'targets_reached_at_s': [x for x in swarm_at[:swarm_at.index(None)
                                                     if None in swarm_at else None]],
        'leader_reached_at_s': [float(x) for x in reached],
        'outcome': outcome,
        'tracking_bound': tracking_bounds(sc),
        'formation_timeline': log['timeline'],
        'min_inter_agent_distance': float(dist.min()) if N > 1 else None,
        'separation_required': 2 * sc.agent_radius,
        'min_obstacle_clearance': float(clear.min()),
        'agent_radius': sc.agent_radius,
        'max_speed': vs(V, sc.v_max), 'max_accel': vs(A, sc.a_max), 'max_jerk': vs(J, sc.j_max),
        'path_length': {'leader': float(np.linalg.norm(np.diff(lead, axis=0), axis=1).sum()),
                        'agents': [float(x) for x in
                                   np.linalg.norm(np.diff(P, axis=0), axis=2).sum(axis=0)]},
        'planner_cycle_ms': {'p50': float(np.percentile(ms, 50)),
                             'p95': float(np.percentile(ms, 95)), 'max': float(ms.max())},
        'messages': {'sent': sent, 'lost': lost},
        'sim_time_s': float(sim_s), 'wall_time_s': float(wall_s),
    }


def formation_sequence(timeline, individual='individual'):
    """The templates of a ``formation_timeline`` in the order flown, repeats merged (a switch
    and the formation after it are one entry; no template: ``individual``, or left out when
    that is None)."""
    out = []
    for _, name, _ in timeline:
        name = name or individual
        if name is not None and (not out or out[-1] != name):
            out.append(name)
    return out


def log_timeline(timeline, t, heading, modes):
    """Append to a ``formation_timeline`` the entry ``[t, template, mode]`` of a cycle at ``t``
    [s] (``heading``: the template flown or switched to; ``modes``: every agent's
    :class:`~zeppelin_swarm.planning.protocol.Mode`, of which the majority counts), unless it
    repeats the last entry. The simulator's log and the replay of a recording both use it."""
    entry = [round(t, 3), heading or '', majority_mode(modes).name.lower()]
    if not timeline or timeline[-1][1:] != entry[1:]:
        timeline.append(entry)


def run_mission(scenario):
    """Fly ``scenario``; returns ``(metrics dict, MissionSim)``."""
    sim = MissionSim(scenario)
    return sim.run(), sim
