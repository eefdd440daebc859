"""What the live view shows, aggregated from plain data: no middleware, no web code.

``zeppelin-swarm view`` (:mod:`zeppelin_swarm.tools.view`) feeds a :class:`ViewModel` with what
it hears on the swarm's topics, already converted by :mod:`zeppelin_swarm.ros.convert`, and
sends :meth:`ViewModel.snapshot` to the page and to Foxglove. Everything here is numpy on
positions in metres in the world frame (ENU), times in seconds of ROS time (the system clock
the nodes stamp with):

- per agent: the newest position of ``/uavN/state`` and its trail, the disc radius ``r``, the
  reference's mode and template (``/uavN/reference``), the vehicle's operational state
  (``/uavN/ops_state``); *stale* when the vehicle reported its state stale or no state came for
  ``stale_s``; *lost* when neither state nor reference came for ``lost_s`` (the planner's
  ``peer_timeout``, as the planners judge a silent peer);
- the swarm: the common region, slots and targets of the planners' ``markers``, the agreed
  leader path (``leader_path`` of the lowest agent id heard), the targets the swarm has reached
  (its centroid within ``target_radius`` + the formation tracking bound, in order: the judge
  of :func:`zeppelin_swarm.sim.outcome.swarm_reached`), the mission epoch agreed on
  ``/mission_starts`` (a new epoch: a new flight, the histories start again);
- plots sampled by :meth:`ViewModel.sample`: per agent the reference error ``|p_i(t) - r_i(t)|``
  (in FORMATION the slot error: ``r_i`` = agreed leader + the slot offset of (20)), the least
  pairwise centre distance and the least obstacle clearance of the discs (centre distance minus
  ``r``), and per agent the planner cycle time (the reference's stamp minus its cycle's start
  ``epoch + cycle / planner_rate``: the time from t0 to the decided reference, which
  the planner logs as ``cycle_ms``).
"""
import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from ..planning.cycle import trajectory_of
from ..planning.protocol import Mode, agreed_epoch
from ..sim.outcome import SwarmProgress

__all__ = ['ViewModel', 'AgentView', 'OPS_NAMES']

#: OpsState.msg constants by value (agent.ops.OpsState)
OPS_NAMES = ('idle', 'taking off', 'flying', 'landing', 'landed', 'stopped')


@dataclass
class AgentView:
    """What the view knows of one agent (times: ROS s)."""
    agent_id: int
    p: np.ndarray = None                 # (D,) newest position [m]
    t_state: float = -math.inf           # stamp of the newest state
    heard: float = -math.inf             # newest arrival of a state or a reference (view clock)
    stale_flag: bool = False             # the vehicle's own AgentState.stale
    trail: deque = None                  # (t, p) of the last trail_s
    ref: object = None                   # newest ReferenceData (start_time: ROS s)
    ref_traj: object = None              # its JerkTrajectory (built once per reference)
    refs: deque = None                   # (ReferenceData, JerkTrajectory) of the last few
    ops: dict = None                     # {state, armed, height, message}
    leader_path: np.ndarray = None       # (T, D) the agreed leader's planned path
    markers: dict = field(default_factory=dict)   # ns -> (k, D) points


class ViewModel:
    """The aggregated scene of a flight.

    Parameters
    ----------
    dimension : int
        D, 2 or 3 (positions beyond D are cut).
    agent_radius : float
        r [m]: the disc drawn round each agent; separation is judged against 2 r.
    ids : sequence of int or None
        The swarm's agent ids (from the scenario); None: every id heard.
    obstacles : list of (k, D) arrays
        Obstacle vertices (from the scenario; empty: none known).
    world : object or None
        Something with ``clearance(points) -> (n,)`` (``planning.world.World``) for the
        clearance plot; None: no clearance.
    targets : (K, D) array or None
        The mission's targets (None: those of the planners' markers).
    reach_radius : float or None
        A target counts as reached when the centroid is this close [m] (``target_radius`` +
        the formation tracking bound); None: reached targets are not judged.
    planner_rate : float or None
        Cycles per second (for the cycle time); None: no cycle time.
    trail_s, history_s : float
        Length of the trails and of the plotted series [s].
    stale_s, lost_s : float
        State older than ``stale_s`` is stale; an agent silent for ``lost_s`` is lost [s].
    area : [lo, hi] or None
        The area's corners [m] (the map's frame on the page); None: fitted to what is drawn.
    plot_points : int
        At most about this many points per plotted series in a snapshot (older ones thinned).
    """

    def __init__(self, dimension=2, agent_radius=0.1, ids=None, obstacles=(), world=None,
                 targets=None, reach_radius=None, planner_rate=None, trail_s=10.0,
                 history_s=60.0, stale_s=0.5, lost_s=1.0, area=None, plot_points=100):
        self.D = int(dimension)
        self.r = float(agent_radius)
        self.ids = None if ids is None else sorted(int(i) for i in ids)
        self.obstacles = [np.asarray(o, float)[:, :self.D] for o in obstacles]
        self.world = world
        self.targets = None if targets is None else np.asarray(targets, float)[:, :self.D]
        self.reach_radius = reach_radius
        self.planner_rate = planner_rate
        self.area = area
        self.trail_s, self.history_s = float(trail_s), float(history_s)
        self.stale_s, self.lost_s = float(stale_s), float(lost_s)
        self.plot_points = int(plot_points)
        self.reset()

    def reset(self):
        """Forget the flight (a new epoch: the flight restarted)."""
        self.agents = {}
        self.starts = {}                     # sender id -> its newest StartData
        self.epoch = None
        self.paused = False
        self.centroids = deque()            # (t, centroid) not yet judged against the targets
        self._progress = None                  # the targets reached so far (SwarmProgress)
        self.series = dict(t=deque(), ref_error={}, separation=deque(), clearance=deque())
        self.cycles = {}                     # id -> deque of (t, cycle_ms)
        self.flights = getattr(self, 'flights', 0)

    def _agent(self, i):
        i = int(i)
        if i not in self.agents:
            self.agents[i] = AgentView(i, trail=deque())
        return self.agents[i]

    # -- inputs ------------------------------------------------------------------------------
    def on_state(self, i, t, p, stale=False, now=None):
        """``/uavN/state``: position ``p`` [m] stamped ``t``; ``now`` the arrival (view clock)."""
        a = self._agent(i)
        a.p = np.asarray(p, float)[:self.D].copy()
        a.t_state, a.stale_flag = float(t), bool(stale)
        a.heard = float(t if now is None else now)
        a.trail.append((a.t_state, a.p))
        while a.trail and a.trail[0][0] < a.t_state - self.trail_s:
            a.trail.popleft()

    def on_reference(self, i, t, ref, now=None):
        """``/uavN/reference`` stamped ``t`` (its :class:`ReferenceData`, ``start_time`` in ROS
        s): mode, template and the reference the error is measured against; with the epoch and
        the planner rate, the cycle time ``t - (epoch + cycle / rate)`` [ms]."""
        a = self._agent(i)
        a.ref, a.ref_traj = ref, trajectory_of(ref.start, ref.segments)
        if a.refs is None:
            a.refs = deque(maxlen=4)
        a.refs.append((ref, a.ref_traj))
        a.heard = max(a.heard, float(t if now is None else now))
        if self.epoch is not None and self.planner_rate:
            ms = 1e3 * (float(t) - (self.epoch + ref.cycle / self.planner_rate))
            if -1e3 < ms < 60e3:            # a reference of another flight's epoch: ignored
                q = self.cycles.setdefault(a.agent_id, deque())
                q.append((float(t), ms))
                self._trim(q, float(t))

    def on_ops(self, i, state, armed, height, message):
        """``/uavN/ops_state``: the vehicle's operational state (OpsState.msg constants)."""
        name = OPS_NAMES[state] if 0 <= int(state) < len(OPS_NAMES) else f'state {state}'
        self._agent(i).ops = dict(state=name, armed=bool(armed), height=float(height),
                                  message=str(message))

    def on_leader_path(self, i, points):
        """``/uavN/leader_path``: the agreed leader's planned positions (T, 2 or 3)."""
        self._agent(i).leader_path = np.asarray(points, float)[:, :self.D]

    def on_markers(self, i, markers):
        """``/uavN/markers``: ``{ns: (k, 3) points}`` (common_region, own_region, slots,
        targets)."""
        a = self._agent(i)
        a.markers = {ns: np.asarray(p, float)[:, :self.D] for ns, p in markers.items()}

    def forget_plan(self, i):
        """Drop agent ``i``'s leader path and markers (it is no longer drawn from)."""
        if i in self.agents:
            self.agents[i].leader_path, self.agents[i].markers = None, {}

    def on_start(self, start):
        """``/mission_starts``: a :class:`StartData`. The newest start of each sender counts
        (a restarted planner sends a new one); the swarm's epoch is what
        :func:`~zeppelin_swarm.planning.protocol.agreed_epoch` makes of them. Once every agent
        has sent a start later than every start of the flight flown, a new flight began: the histories start
        again (one agent restarted alone does not end the flight)."""
        self.starts[start.agent_id] = start
        ids = self.ids or sorted(i for i in self.starts if i)
        if self.epoch is None:
            self.epoch = agreed_epoch(list(self.starts.values()), ids)
            self._flown = max(s.epoch for s in self.starts.values())
            return
        # a new flight once every agent (or an operator) has sent a start later than all the
        # starts of the flight flown
        newer = [s for s in self.starts.values() if s.epoch > self._flown + 1e-6]
        epoch = agreed_epoch(newer, ids)
        if epoch is not None:
            starts = self.starts
            self.flights += 1
            self.reset()
            self.starts, self.epoch = starts, epoch
            self._flown = max(s.epoch for s in newer)

    def on_paused(self, paused):
        """``/mission_paused``."""
        self.paused = bool(paused)

    # -- derived -----------------------------------------------------------------------------
    def _trim(self, q, t):
        while q and q[0][0] < t - self.history_s:
            q.popleft()

    def lost(self, now):
        """Ids heard before but silent for longer than ``lost_s``."""
        return sorted(i for i, a in self.agents.items() if now - a.heard > self.lost_s)

    def stale(self, now):
        """Ids whose vehicle reported stale state or whose state is older than ``stale_s``."""
        return sorted(i for i, a in self.agents.items()
                      if a.p is not None and (a.stale_flag or now - a.heard > self.stale_s))

    def reference_position(self, a, t):
        """Where agent ``a``'s reference puts it at ``t`` (ROS s): leader + offset (20), of
        the newest reference that began by ``t`` (a reference is not defined before its
        start: the state taken once per tick can be older than a reference that came after
        it); None when none of the last few did."""
        for ref, traj in reversed(a.refs or ()):
            if ref.start_time <= t + 1e-9:
                p = traj.sample([t - ref.start_time])[0][0]
                return p[:self.D] + np.asarray(ref.offset, float)[:self.D]
        return None

    def positions(self, now=None):
        """``(ids, (N, D) positions)`` of the agents with a position (lost ones included)."""
        ids = sorted(i for i, a in self.agents.items() if a.p is not None)
        return ids, np.array([self.agents[i].p for i in ids]).reshape(len(ids), self.D)

    def sample(self, t):
        """Add one point at ``t`` (ROS s) to the plotted series and the targets judge."""
        ids, P = self.positions()
        if not ids:
            return
        s = self.series
        s['t'].append(float(t))
        for i in ids:
            a = self.agents[i]
            r = self.reference_position(a, a.t_state) if a.ref is not None else None
            err = float(np.linalg.norm(a.p - r)) if r is not None else None
            s['ref_error'].setdefault(i, deque()).append((float(t), err))
        if len(ids) > 1:
            iu = np.triu_indices(len(ids), 1)
            s['separation'].append((float(t), float(np.linalg.norm(P[iu[0]] - P[iu[1]],
                                                                   axis=1).min())))
        if self.world is not None:
            c = float(np.min(self.world.clearance(P))) - self.r
            s['clearance'].append((float(t), c if math.isfinite(c) else None))
        self.centroids.append((float(t), P.mean(axis=0)))
        for q in [s['separation'], s['clearance'], *s['ref_error'].values()]:
            self._trim(q, t)
        while s['t'] and s['t'][0] < t - self.history_s:
            s['t'].popleft()

    def common_region(self):
        """The common region's polygon (k, D) from the planners' markers (the lowest id's)."""
        for i in sorted(self.agents):
            poly = self.agents[i].markers.get('common_region')
            if poly is not None and len(poly):
                return poly
        return None

    def _first(self, what):
        for i in sorted(self.agents):
            v = getattr(self.agents[i], what) if what != 'slots' else \
                self.agents[i].markers.get('slots')
            if v is not None and len(v):
                return v
        return None

    def mission_targets(self):
        """(K, D) targets: the scenario's, else those of the markers, else None."""
        if self.targets is not None:
            return self.targets
        for i in sorted(self.agents):
            t = self.agents[i].markers.get('targets')
            if t is not None and len(t):
                return t
        return None

    def reached(self):
        """Per target: ROS s at which the swarm reached it, or None (swarm_reached).

        Judged incrementally by a :class:`~zeppelin_swarm.sim.outcome.SwarmProgress` (the rule
        is sequential, so a sample judged is never needed again): the samples since the last
        call are fed to it and dropped (the cost per tick does not grow with the flight's
        length). Targets that change (from markers) start the judgement again from the next
        sample."""
        targets = self.mission_targets()
        if targets is None:
            return []
        targets = np.asarray(targets, float)
        if self.reach_radius is None:
            self.centroids.clear()
            return [None] * len(targets)
        if self._progress is None or not np.array_equal(self._progress.targets,
                                                        targets.reshape(len(targets), -1)):
            self._progress = SwarmProgress(targets, self.reach_radius)
        for t, c in self.centroids:
            if self._progress.update(t, c):
                break
        self.centroids.clear()
        done = self._progress.reached
        return done + [None] * (len(targets) - len(done))

    def snapshot(self, now, full_plots=True):
        """The scene at ``now`` (ROS s) as plain JSON-ready data (lists, floats, str).

        ``full_plots=False``: each plotted series carries only its newest point (a page
        appends it to the history of the last full snapshot; ``plots_full`` says which):
        the history is most of a snapshot's size and of its cost."""
        lost, stale = set(self.lost(now)), set(self.stale(now))
        # times on the page: s after the mission epoch, or after the first sample without one
        t0 = self.epoch if self.epoch is not None else (self.series['t'][0] if self.series['t']
                                                        else None)

        def rel(t):
            return None if t0 is None else round(t - t0, 3)

        def pts(a):
            return None if a is None else np.round(np.asarray(a, float), 4).tolist()

        agents = []
        for i in sorted(self.agents):
            a = self.agents[i]
            ref = a.ref
            agents.append(dict(
                id=i, p=pts(a.p), radius=self.r,
                trail=pts([p for _, p in a.trail][::-1][::max(1, len(a.trail) // 60)][::-1]),
                mode=Mode(ref.mode).name.lower() if ref is not None else None,
                formation=(ref.formation or None) if ref is not None else None,
                cycle=int(ref.cycle) if ref is not None else None,
                ops=a.ops, stale=i in stale, lost=i in lost,
                slot=pts(self.reference_position(a, now)) if ref is not None else None,
                t_state=a.t_state if a.p is not None else None,
                state_age_s=round(now - a.t_state, 3) if a.p is not None else None))
        s = self.series

        def series(q, worst):
            # thinned to ~plot_points: buckets of `step` samples from the newest end, each
            # drawn as its worst sample (``worst`` = np.argmin for separation and clearance,
            # np.argmax for errors and cycle times), so that no excursion is thinned away;
            # the newest sample is always the last point
            pts = list(q) if full_plots else list(q)[-1:]
            step = max(1, len(pts) // self.plot_points)
            if step > 1:
                v = np.array([math.nan if p[1] is None else p[1] for p in pts])
                v = np.where(np.isnan(v), np.inf if worst is np.argmin else -np.inf, v)
                body, r = len(pts) - 1, (len(pts) - 1) % step
                starts = [0] * (r > 0) + list(range(r, body, step))
                keep = [a + int(worst(v[a:b])) for a, b in zip(starts, starts[1:] + [body])]
                pts = [pts[k] for k in keep] + pts[-1:]
            if not pts:
                return []
            # rounded as rel() and round(v, 4) would, in numpy (a per-point round() was
            # the largest cost of a snapshot); None stays None
            t = (np.round(np.array([p[0] for p in pts]) - t0, 3).tolist() if t0 is not None
                 else [None] * len(pts))
            v = np.round(np.array([math.nan if p[1] is None else p[1] for p in pts]), 4)
            return [[a, None if b != b else b] for a, b in zip(t, v.tolist())]
        targets = self.mission_targets()
        reached = self.reached()
        return dict(
            t=rel(now), now=round(now, 3), epoch=self.epoch, flights=self.flights, paused=self.paused,
            dimension=self.D, agent_radius=self.r, area=self.area,
            obstacles=[pts(o) for o in self.obstacles],
            agents=agents, lost=sorted(lost), stale=sorted(stale),
            missing=sorted(set(self.ids or ()) - set(self.agents)),
            common_region=pts(self.common_region()),
            leader_path=pts(self._first('leader_path')),
            slots=pts(self._first('slots')),
            targets=pts(targets), reached=[None if x is None else rel(x) for x in reached],
            plots_full=bool(full_plots), history_s=self.history_s,
            plots=dict(
                ref_error={str(i): series(q, np.argmax) for i, q in s['ref_error'].items()},
                separation=series(s['separation'], np.argmin), separation_limit=2 * self.r,
                clearance=series(s['clearance'], np.argmin),
                cycle_ms={str(i): series(q, np.argmax) for i, q in self.cycles.items()},
                cycle_limit_ms=None if not self.planner_rate else 1e3 / self.planner_rate))

    @classmethod
    def of_scenario(cls, sc, tolerance, **kw):
        """A model for mission scenario ``sc`` (``scenario.mission.MissionScenario``);
        ``tolerance`` the formation tracking bound [m] (``agent.tracking.tracking_tolerance``)."""
        w = sc.world
        return cls(dimension=sc.dimension, agent_radius=sc.agent_radius, ids=sc.ids,
                   obstacles=w.obstacle_vertices, world=w, targets=sc.targets,
                   reach_radius=sc.target_radius + tolerance, planner_rate=sc.planner_rate,
                   lost_s=sc.peer_timeout,
                   area=[np.asarray(w.lo, float).tolist(), np.asarray(w.hi, float).tolist()],
                   **kw)
