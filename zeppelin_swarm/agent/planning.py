"""The planning half of one mission agent: its navigation functions, its PSO planners and its
:class:`~zeppelin_swarm.planning.cycle.CycleMachine`, composed from a mission scenario the same
way for the mission simulator and the planner node (one per process there).
"""
import math

import numpy as np

from ..core.steppers import sigma_p
from ..planning.cycle import CycleMachine
from ..planning.cycle_state import CycleSettings
from ..planning.trajectories import sum_of, trajectory_of, with_stop
from ..planning.navigation import FormationNavigation, NavigationFunction
from ..planning.primitives import PrimitiveGenerator
from ..planning.protocol import Mode, MPCResult
from ..planning.pso import TrajectoryPSO, distance_to
from ..scenario.mission import leader_start
from .tracking import planner_bounds, reference_timeout_of

__all__ = ['PlanningAssembly', 'RestartWatch', 'formation_navigation', 'navigation_function',
           'measured_pva']


class PlanningAssembly:
    """The planning half of agent ``agent_id``: its PSO wrappers and its CycleMachine.

    Built the same way by the mission simulator and the planner node (one per process there),
    so that both fly the same planners.

    Parameters
    ----------
    sc : MissionScenario
    agent_id : int
        1..N.
    nf : FormationNavigation, optional
        Algorithm 1 for the agent and every template (the leader PSO's cost is the flown
        template's; ``nf.set_target`` aims them all); built from the scenario (aimed at the
        first target) when not given.
    """

    def __init__(self, sc, agent_id, nf=None):
        D = sc.dimension
        self.id, self.sc = int(agent_id), sc
        k = sc.ids.index(self.id)
        self.nf = nf if nf is not None else formation_navigation(sc)
        g = sc.graph
        self.in_neighbors = [j for j in g.in_neighbors(self.id) if j != 0]
        rng = np.random.default_rng([sc.seed, self.id])
        # 10 samples over the 2 s horizon: 0.12 m apart at the leader's 0.6 m/s, inside a
        # convex region the path between two samples leaves their chord by < 1 cm
        common = dict(particles=sc.particles, iterations=sc.iterations, horizon=sc.horizon,
                      samples=sc.samples, agent_radius=sc.agent_radius)
        # the room kept for the followers' tracking error is the bound computed from their
        # design (item 2 of issue 11): in formation at the leader's limits, on own plans and
        # in switches at the own MPC's limits, derated until that bound fits the slot room;
        # the leader's limits stay below the own ones, so a switch has room to move the slots
        self.bounds = b = planner_bounds(sc)
        # Assumption 4: the leader's demand strictly inside the followers' limits
        self.leader_gen = PrimitiveGenerator(D, *b.leader_limits)
        r = sc.agent_radius
        # one room for every mode, the larger bound (the own one): an agent that has just
        # come back to formation from its own plan still carries that plan's error
        kept = r + b.kept
        # the slots keep it from the region faces; a leader that came to rest inside that
        # margin may move out of it (never below r)
        self.leader_pso = TrajectoryPSO(self.leader_gen, sc.world, rng,
                                        **dict(common, agent_radius=kept, min_radius=r))
        # the own MPC keeps it from the faces, and (25) with the bound of both agents:
        # 2 (r + bound) from every peer's plan
        own = b.own_limits
        self.own_pso = TrajectoryPSO(PrimitiveGenerator(D, *own), sc.world, rng,
                                     **dict(common, agent_radius=kept, min_radius=r))
        # a switch moves the slot offsets with what the leader leaves of the own limits
        transition = tuple(o - l for o, l in zip(own, b.leader_limits))
        settings = CycleSettings(dimension=D, bounds=sc.world.bounds,
                                 agent_radius=sc.agent_radius, sensing_radius=sc.sensing_radius,
                                 formation_every=int(round(sc.planner_rate / sc.formation_rate)),
                                 dt3=sc.dt3, horizon=sc.horizon, transition_limits=transition,
                                 slot_margin=kept - r, separation_margin=2 * (kept - r),
                                 peer_timeout=sc.peer_timeout, peer_dead=sc.peer_dead,
                                 follower_brake_after=(reference_timeout_of(sc)
                                                       - 1.0 / sc.planner_rate))
        w0 = np.zeros((4, D))
        w0[0] = leader_start(sc)
        # d rounds per phase reach everyone on a lossless network (Algorithm 2); the slack
        # lets a payload be a round late on the longest path and still reach everyone
        rounds = int(g.follower_diameter) + sc.slack_rounds
        self.machine = CycleMachine(self.id, k, self.in_neighbors, rounds,
                                    sc.formations, settings, self.propose_leader,
                                    self.plan_agent, (0.0, w0), formation=sc.formation,
                                    lookahead=self.lookahead, reachable=self.nf.reachable,
                                    brake=lambda start: self.own_pso.gen.brake(start).segments,
                                    peers=sc.ids, stop=self.leader_gen)
        # the PSO's and the NF's compiled kernels ready before the first cycle (planning/compiled)
        self.leader_pso.warm_up(self.nf.point.value)

    # planner callables (cycle.CycleMachine) ------------------------------------------------
    def propose_leader(self, t0, start, region, formation, offsets, stop=False):
        """Step 3: PSO for the virtual leader inside the common region with the formation's
        slots (moving in a switch) around every sample, on the template's navigation function.
        A ``stop`` (a peer is lost) comes to rest instead: terminal states at rest, the
        cost-to-go the distance to where the leader's brake from w(t0) stops, so the plan is
        that brake when it keeps the slots in the region and the nearest stop that does when
        it does not.

        When nothing is feasible: the rest of the agreed leader plan, braking at the leader's
        limits where its primitive ends -- the plan whose samples and stop point were checked
        inside its region (the PSO's terminal condition), so following it is the receding
        horizon's recursively feasible fallback. (A brake from w(t0) straight along the
        current velocity is checked against nothing: in Scenario 1's 1.2 m passage it carried
        the square out of the region, no template fitted, and agents braked into a box.)
        """
        pso = self.leader_pso
        along = offsets(t0 + pso.times)
        at_stop = np.vstack([along[-1], offsets([np.inf])[0]])
        progress = (distance_to(self.leader_gen.brake(start[:3]).end[0]) if stop
                    else self.nf[formation].value)
        res = pso.plan(start[:3], progress, region=(region.A, region.b),
                       slots=(along, at_stop), at_rest=stop)
        if res.feasible:
            return MPCResult(res.cost, True, res.trajectory.segments)
        return MPCResult(res.cost, False, self._agreed_then_brake(t0, start))

    def _agreed_then_brake(self, t0, start):
        """Segments from t0 of the agreed leader plan followed by the brake from its end."""
        _, pieces = self.machine.leader_from(t0)
        return with_stop(start, pieces, self.leader_gen)

    def lookahead(self, t0, w0, formation):
        """Points 0.5, 1 and 1.5 m down the template's navigation function from the leader."""
        nf = self.nf[formation]
        steps = int(np.ceil(1.5 / nf.resolution)) + 2
        cells = nf.descend(w0[0], max_steps=steps)
        pts = nf.origin + (cells + 0.5) * nf.resolution
        dist = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
        if dist[-1] < 0.5:
            return pts[:0]
        picks = [int(np.searchsorted(dist, x)) for x in (0.5, 1.0, 1.5) if x <= dist[-1]]
        return pts[sorted(set(picks))]

    def plan_agent(self, t0, start, goal, region, peer_plans, stop=False):
        """The own MPC of an individual flight (and the way back to a slot): PSO towards
        ``goal`` following the slot it belongs to along the agreed leader trajectory, clear of
        the peers' plans (25); when nothing is feasible, the nearest stop at the agent's
        limits that keeps (25) and the region (PSO at rest), else the unchecked stop of
        :meth:`_checked_stop` (a HOLD either way). The cost-to-go is the distance to ``goal``
        when the goal lies in ``region`` (convex, so the straight way has no local minimum),
        else the agent's navigation function to the target. With ``stop`` (the swarm rests
        while a planner joins) the plan ends at rest at ``goal``, instead of heading on to the
        target past a slot that does not move."""
        times = t0 + self.own_pso.times
        # each peer's last plan as its vehicle flies it: braked where its pieces end
        flown = [self.machine.peer_commitment(j, p) for j, p in peer_plans.items()]
        peers = [traj.sample(times - t_p)[0] for t_p, traj in flown]
        if stop:
            peers = [_no_closer(start[0], q, traj.sample([t0 - t_p])[0][0],
                                self.own_pso.separation) for q, (t_p, traj) in zip(peers, flown)]
        t_l, w_l, segs = self.machine.leader
        lead = trajectory_of(w_l, segs)
        offset = goal[0] - lead.sample([t0 + self.sc.horizon - t_l])[0][0]
        track = lead.sample(times - t_l)[0] + offset
        reg = None if region is None else (region.A, region.b)
        # towards the slot, not the target: every agent's own MPC aimed at the target point
        # (its slot only tracked along the way) drew agents flying back to their slots to
        # one point, and two of them into each other at Scenario 1's last target (20 % drop,
        # processes: 0.052 m)
        direct = stop or (region is not None
                          and bool(region.contains(goal[0], self.sc.agent_radius)[0]))
        progress = distance_to(goal[0]) if direct else self.nf.point.value
        # in a stop the slot at rest itself, when that plan keeps every constraint: the
        # search's best overshot the slot (its cost counts the mean distance over the
        # horizon) and the next cycle came back, a rejoining agent circling its slot by
        # +-0.05 m at +-0.1 m/s for 10 s
        res = self.own_pso.plan(start, progress, region=reg, peers=peers, track=track,
                                at_rest=stop, exact=goal[0] if stop else None)
        if res.feasible:
            return MPCResult(res.cost, True, res.trajectory.segments)
        if not stop and peers:
            # nothing towards the slot: the nearest stop that keeps (25) and the region, a
            # HOLD the peers get as a plan (the rest of the last plan, or a brake, is checked
            # against no peer: two agents off their slots after Scenario 2's line -> square
            # switch, processes, held 0.135 m apart)
            rest = self.own_pso.plan(start, distance_to(self.own_pso.gen.brake(start).end[0]),
                                     region=reg, peers=peers, at_rest=True, warm=False)
            if rest.feasible:
                return MPCResult(res.cost, False, rest.trajectory.segments)
        return self._checked_stop(t0, start, res.cost)

    def _checked_stop(self, t0, start, cost):
        """The HOLD of an own MPC that found nothing: the plan the agent flew until t0 (its
        own MPC plan, whose tail and stop point the PSO checked inside its region, or its slot
        along the agreed leader, checked by the leader's PSO), continued from t0 and braked at
        its end at the limits it was planned with. A brake straight from the current state is
        checked against nothing (seen carrying agents into a wall); it is the stop only when
        there is no plan of the last cycle to continue."""
        prev, mode = self.machine.plan, self.machine.mode      # of the last decided cycle
        fresh = prev is not None and t0 - prev.start_time <= 1.5 / self.sc.planner_rate
        if not fresh or mode == Mode.HOLD:
            return MPCResult(cost, False, self.own_pso.gen.brake(start).segments)
        w0, pieces = sum_of(t0, [(prev.start_time, trajectory_of(prev.start, prev.segments))])
        gen = self.leader_gen if mode == Mode.FORMATION else self.own_pso.gen
        return MPCResult(cost, False, with_stop(w0, pieces, gen), start=w0[:3])


class RestartWatch:
    """What tells a planner node that a peer's planner restarted, or that it itself started
    while the swarm flies (``CycleMachine.peer_restarted`` and ``CycleMachine.join``).

    Parameters
    ----------
    agent_id : int
        This agent.
    ids : iterable of int
        The agents of the mission.
    grace : int
        Cycles a planner may start after its peers and still start with them, not join: those
        within which the peers do not find a silent peer lost (``peer_timeout`` in cycles). In
        them the swarm has barely left the start (from rest at the leader's jerk limit, 2 cm
        in 1 s), and this planner's machine holds that start; as a joiner it would listen at
        rest while its peers' slots flew past it (seen on three hosts, one planner a cycle
        late: the trailing slot came to 0.24 m of it, and the swarm to 0.135 m).
    homes : dict[int, array_like (D,)], optional
        Each agent's start position [m]: a peer whose plan starts farther than ``moved``
        from its own has left the start, so the swarm flies, however few cycles the plans
        heard are old (a planner restarted in 1 s heard plans one or two cycles before its
        first and started as if with the swarm, at target 0, as 12 processes).
    moved : float
        That distance [m].
    """

    def __init__(self, agent_id, ids, grace=0, homes=None, moved=np.inf):
        self.id, self.ids = int(agent_id), frozenset(int(i) for i in ids)
        self.grace = max(0, int(grace))
        self._stamps = {}
        self.peer_cycle = None        # the first peer plan's cycle heard
        self.homes = {int(i): np.asarray(p, float) for i, p in (homes or {}).items()}
        self.moved, self.farthest = float(moved), 0.0

    @classmethod
    def of(cls, agent_id, sc):
        """The watch of ``agent_id`` in mission ``sc``: ``grace`` is ``peer_timeout`` in cycles
        (none when the timeout is off); ``moved`` what the leader can fly from rest in that
        time at its jerk limit, ``j t^3 / 6``, plus the room kept for the tracking error (a
        peer at its start before the swarm has left it is within that)."""
        grace = (math.ceil(sc.peer_timeout * sc.planner_rate - 1e-9)
                 if math.isfinite(sc.peer_timeout) else 0)
        b = planner_bounds(sc)
        moved = (b.leader_limits[2] * (grace / sc.planner_rate) ** 3 / 6
                 + b.kept)
        return cls(agent_id, sc.ids, grace, dict(zip(sc.ids, sc.starts)), moved)

    def start_heard(self, agent, stamp, machine):
        """A start of ``agent`` (``MissionStart``) stamped ``stamp`` [s] arrived: when it is
        stamped later than one it sent before, its planner is a new process (a planner that
        only stalled never sends another): ``machine.peer_restarted`` (returns True)."""
        before = self._stamps.get(agent)
        self._stamps[agent] = stamp if before is None else max(stamp, before)
        restarted = (before is not None and stamp > before and agent != self.id
                     and agent in self.ids)
        if restarted:
            machine.peer_restarted(agent)
        return restarted

    def plan_heard(self, cycle, sender=None, position=None):
        """A peer's plan of ``cycle`` arrived (from ``sender``, starting at ``position``)."""
        if self.peer_cycle is None:
            self.peer_cycle = int(cycle)
        if position is not None and sender in self.homes:
            gap = float(np.linalg.norm(np.asarray(position, float) - self.homes[sender]))
            self.farthest = max(self.farthest, gap)

    def cycle_starts(self, planning, cycle, first, targets):
        """Cycle ``cycle`` starts (``first``: this planner's first) for the agent of
        ``planning`` (a :class:`PlanningAssembly`): it joins the swarm when the swarm flies
        without it (``CycleMachine.join``), and the target its machine holds -- a joiner's,
        adopted from the peers -- becomes current in ``targets`` (a ``TargetSequence``), its
        navigation functions aimed there."""
        if first and self.flying(cycle):
            planning.machine.join()
        targets.skip_to(planning.machine.target, planning.nf.set_target)

    def flying(self, first_cycle):
        """Whether the swarm was flying before this planner's ``first_cycle``: the first peer
        plan heard is of a cycle more than ``grace`` cycles earlier (at a start together, the
        peers' first plans are of the first cycle or a few before; after a restart, of
        whatever cycle the swarm is in, seconds later), or a peer's plan started more than
        ``moved`` from that peer's start."""
        return self.peer_cycle is not None and (self.peer_cycle < int(first_cycle) - self.grace
                                                or self.farthest > self.moved)


def _no_closer(p0, samples, q0, separation):
    """A peer's planned positions ``samples`` (T, D) for (25) on the way back to a slot while
    the swarm rests: when the agent at ``p0`` is already closer than ``separation`` to the peer
    (at ``q0`` now) -- a vehicle that braked by itself stops where it stops -- every sample is
    moved away from the agent by the shortfall, so that a plan is feasible as long as it comes
    no closer to the peer than it is now (instead of no plan at all: a HOLD next to it)."""
    away = np.asarray(q0, float) - np.asarray(p0, float)
    d0 = float(np.linalg.norm(away))
    if d0 >= separation or d0 == 0.0:
        return samples
    return samples + away / d0 * (separation - d0)


def formation_navigation(sc):
    """Algorithm 1 for the agent and for every template (its footprint's configuration space),
    inflated by the agent radius, aimed at targets[0]."""
    return FormationNavigation(sc.world.rasterise(sc.resolution), sc.resolution, sc.world.lo,
                               {t.name: t.offsets for t in sc.formations.templates},
                               sc.targets[0], inflate=sc.agent_radius)


def navigation_function(sc):
    """Algorithm 1 on the scenario map, inflated by the agent radius, aimed at targets[0]."""
    return NavigationFunction(sc.world.rasterise(sc.resolution), sc.resolution, sc.world.lo,
                              sc.targets[0], inflate=sc.agent_radius)


def measured_pva(x, s, a_max, at_rest=False):
    """The planner's input from a follower's state: rows p [m], v [m/s] of ``x`` (2 D,) and
    the acceleration ``sigma_p(s)`` [m/s^2] its saturated actuator state ``s`` (D,) delivers
    ((19): the actuator state is the acceleration), as ``(3, D)``.

    ``at_rest``: the vehicle taken at rest at ``x``'s position: its telemetry stopped (link
    lost), and a vehicle without its offboard setpoints holds position (PX4; the stand-in
    stands still). (Braking on from the last velocity, a failsafe brake restarted every
    cycle from that old state was a reference 0.7 m ahead, flown once the link came back.)"""
    pva = np.vstack([np.asarray(x, float).reshape(2, -1), sigma_p(s, a_max)])
    if at_rest:
        pva[1:] = 0.0
    return pva
