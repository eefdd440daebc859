"""``plant`` node: the simulated vehicle, follower (2) with both actuator saturations.

Integrates (2) (for the UAV case, (19)) at ``rate_hz`` with the core :class:`~zeppelin_swarm.
core.steppers.Plant`, applying the newest ``command``; a command older than
``command_timeout`` counts as zero input: the actuator winds down to zero at its rate limit
(the applied sigma_p(s) -> 0) and the vehicle coasts under its own dynamics (2), decelerating
where they are damped (bringing it to rest is the follower's hold mode); a mission vehicle that
loses its commands in flight brakes to rest by itself instead (the failsafe,
:class:`~zeppelin_swarm.agent.ops.CommandLossBrake`), from ``command_hold`` after the last
command (not the last jerk flown on for ``command_timeout``), and publishes its state stale
once ``command_timeout`` has passed, so that its planner stops the swarm and rejoins when
commands return. Publishes ``state``
(sensor-data QoS) stamped with the time at which it holds. The plant's own time advances in
whole steps locked to the ROS clock, so a late tick is caught up with several steps instead of
stretching time.

Operations (``docs/operations.md``): the plant is the vehicle side of its agent and serves
``takeoff``, ``land`` and ``emergency_stop`` and publishes ``ops_state`` (latched)
(:mod:`~zeppelin_swarm.nodes.vehicle_ops`). With ``on_ground:=true`` it starts idle on the
ground: the follower's commands move it only while it is FLYING. A UAV model (19) flies
:meth:`~zeppelin_swarm.agent.ops.VehicleOps.model_reference` otherwise (an ideal loop): at rest
at the take-off point on the ground and while climbing, held at the point where a landing began
while it descends; its height follows the take-off and landing primitives (a 3-D model: its z
axis, the ground being its start). Any other model is frozen outside FLYING. An emergency stop
freezes the simulated vehicle where it is (a real one would drop) and ignores every command
from then on.
"""
import sys
import time
from dataclasses import dataclass

import numpy as np

from ..core.latency import MOTION_CATCH_UP_S, Propagator, catch_up
from ..core.steppers import Plant as PlantStepper, sigma_p
from ..errors import ParameterError, ZeppelinError
from ..ros import convert
from ..ros.topics import QOS, TYPES
from ..agent.ops import CommandLossBrake
from .common import (Latest, LoopClock, declare_agent_id, declare_scenario, fail, load_agent_model,
                     load_scenario_file, rejected_summary, run_node)
from .vehicle_ops import HoldLimits, OpsServer, declare_ops
from ..vehicles.bridge_loop import uav_axes

__all__ = ['PlantParams', 'PlantNode', 'build', 'main']


@dataclass(frozen=True)
class PlantParams:
    """Parameters of the plant node (read once at start)."""
    scenario: str
    agent_id: int
    rate_hz: float
    command_timeout: float
    command_hold: float
    leader_topic: str
    frame_id: str
    timing_file: str

    @classmethod
    def declare(cls, node):
        return cls(
            scenario=declare_scenario(node),
            agent_id=declare_agent_id(node),
            rate_hz=node.declare('rate_hz', 400.0, 'integration (and state publication) rate '
                                 '[Hz]', lo=1.0, hi=5000.0),
            command_timeout=node.declare('command_timeout', 0.25, 'a command older than this '
                                         '[s] is treated as zero input (the actuator winds down '
                                         'to zero at its rate limit)', lo=1e-3, hi=60.0),
            command_hold=node.declare('command_hold', 0.05, 'a mission vehicle flies the '
                                      'newest command this long [s], then brakes by itself '
                                      '(its state stale after command_timeout)', lo=1e-3,
                                      hi=60.0),
            leader_topic=node.declare('leader_topic', '/leader_state', 'leader state, heard '
                                      'only for the disturbance W w when W is not zero',
                                      kind='str'),
            frame_id=node.declare('frame_id', 'world', 'frame_id of the state header',
                                  kind='str'),
            timing_file=node.declare('timing_file', '', 'when set, [start, end, cpu] of every '
                                     'tick (s) are saved there as .npy at exit', kind='str'))


class PlantNode:
    """State and wiring of one simulated vehicle."""

    def report(self):
        """The exit line: the messages refused (and the tick timing saved, when asked)."""
        self.clock.save()
        self.node.logger.info(rejected_summary(self.node))

    def __init__(self, node):
        self.node = node
        self.params = prm = PlantParams.declare(node)
        spec = load_agent_model(node, prm.scenario, prm.agent_id)
        self.design = d = spec.design
        self.dt = 1.0 / prm.rate_hz
        self.stepper = PlantStepper.from_design(d, self.dt)
        self.x, self.s = spec.x0.copy(), spec.s0.copy()
        self.t = None                      # plant time: the time at which (x, s) holds
        self.command = Latest(node, 'command', TYPES['command'],
                              lambda m: convert.command_from_msg(m, d.q), wake=False)
        self.leader = None
        if self.stepper.has_w:
            self.leader = Latest(node, prm.leader_topic, TYPES['leader_state'],
                                 lambda m: convert.leader_state_from_msg(m, d.S.shape[0]),
                                 wake=False)
            self.propagate = Propagator(d.S)
        self.commanded = self.published = self.ever_commanded = self.warned = False
        self.cls = node.message_class(TYPES['state'])
        self.pub = node.publisher('state', TYPES['state'], QOS['state'])
        sc = load_scenario_file(node, prm.scenario)
        vmax = sc.v_max if sc.kind == 'mission' else 1.0
        limits, on_ground, height = declare_ops(
            node, (vmax, sc.a_max, sc.j_max) if sc.kind == 'mission' else (vmax, d.p, d.r))
        try:                      # a UAV (19) is held in place outside FLYING, else frozen
            self.D = uav_axes(d, 'plant')
        except ParameterError:
            self.D = 0
        vertical = 2 if self.D == 3 else None
        self.ops = OpsServer(node, prm.agent_id, limits, on_ground, height,
                             on_stop=self._rest, frame_id=prm.frame_id,
                             pva_of=self._pva if self.D else None, axes=self.D,
                             hold_limits=HoldLimits(vmax, d.p, d.r), vertical_axis=vertical,
                             height_of=(lambda: self.x[2] - self.ops.ops.ground)
                             if vertical else None)
        if vertical:              # the ground is under the start (its z, or start_height below)
            self.ops.ops.set_ground(self.x[2] - (0.0 if on_ground else height))
        # a mission vehicle whose follower's commands stop brakes to rest by itself (and says
        # so: state.stale), at the swarm's leader limits, as its peers' slots stop for it
        self.failsafe = (CommandLossBrake.of_mission(sc, self.D, prm.command_hold)
                         if sc.kind == 'mission' and self.D else None)
        self.clock = LoopClock(prm.rate_hz, prm.timing_file)
        node.timer(self.dt, self.clock.timed(self.tick))
        node.logger.info(f'plant {prm.agent_id} of {prm.scenario}: n = {d.n}, q = {d.q}, '
                         f'p = {d.p:g}, r = {d.r:g}, {prm.rate_hz:g} Hz, x0 = '
                         f'{np.round(self.x, 4).tolist()}')

    def _rest(self):
        """At rest where it is (emergency stop, on the ground, climbing): a UAV model (19),
        x = [p, v], has its velocity zeroed; any other model keeps its state, frozen."""
        d = self.design
        if d.n == 2 * d.q:
            self.x[d.q:] = 0.0
        self.s[:] = 0.0

    def _pva(self):
        """(3, D) position, velocity and applied acceleration of a UAV model (19)."""
        D = self.D
        return np.vstack([self.x[:D], self.x[D:], sigma_p(self.s, self.design.p)])

    def _input(self, now):
        fresh = self.command.fresh(now, self.params.command_timeout)
        if fresh != self.commanded:
            self.commanded = fresh
            self.node.logger.info('command received: applying it' if fresh else
                                  f'no command for {self.params.command_timeout:g} s: zero input '
                                  '(actuator winding down)')
        self.ever_commanded = self.ever_commanded or fresh
        if self.failsafe is not None:         # a mission vehicle: its failsafe takes over
            fresh = self.failsafe.flies(self.command.age(now), self.params.command_timeout)
        return self.command.value[1] if fresh else None

    def _leader(self, t):
        if self.leader is None or self.leader.value is None:
            return None
        t_w, w = self.leader.value
        return self.propagate(w, t - t_w)

    def tick(self):
        now = self.node.now()
        if self.t is None:
            self.t = now
        steps, skipped = catch_up(self.t, now, self.dt, MOTION_CATCH_UP_S)
        if skipped:
            self.node.logger.warn(f'stalled {now - self.t:.3f} s: skipping the lost time')
            self.t, steps = now - self.dt, 1
        if steps == 0 and self.published:
            return
        self.published = True
        mono = time.monotonic()
        self.ops.step(mono)
        u = self._input(now)
        if not self.ops.ops.follower_drives:
            # on the ground, climbing, landing (held in place) or stopped (frozen)
            ref = self.ops.ops.model_reference(mono) if self.D else None
            if ref is None:
                self._rest()
            else:
                self.x[:self.D], self.x[self.D:], self.s[:] = ref
            self.t += steps * self.dt
            steps = 0
        fs = self.failsafe
        if (fs is not None and u is None and self.ever_commanded
                and self.ops.ops.follower_drives):
            if not fs.active:
                fs.begin(self.t, self._pva())
            if not (self.commanded or self.warned):
                self.warned = True
                self.node.logger.warn('no command: the vehicle brakes to rest by itself '
                                      '(failsafe; its state is published stale)')
            self.t += steps * self.dt
            self.x[:self.D], self.x[self.D:], self.s[:] = fs.state(self.t)
            steps = 0
        elif fs is not None and fs.active:
            fs.end()
        self.warned = self.warned and not self.commanded
        for _ in range(steps):
            # no fresh command: wind the actuator down to zero (sigma_r limits the rate)
            u_k = -self.s / self.dt if u is None else u
            self.x, self.s = self.stepper.step(self.x, self.s, u_k, self._leader(self.t))
            self.t += self.dt
        d = self.design
        self.pub.publish(convert.agent_state_msg(
            self.cls, convert.header(self.node, self.t, self.params.frame_id),
            self.params.agent_id, self.x, self.s, d.C @ self.x,
            stale=fs is not None and fs.active and not self.commanded))


# -- MAVLink mode (issue 6): the plant is the vehicle a ``bridge`` flies ---------------------
def mavlink_mode(node, url):
    """Start a MAVLink stand-in vehicle (:mod:`zeppelin_swarm.vehicles.standin_vehicle`) at this
    follower's x0 instead of publishing ``state`` (the ``bridge`` does that); returns what closes
    it at exit."""
    # lazy: pymavlink, which only the MAVLink mode of the plant needs
    from ..vehicles.mavlink_link import load_signing_key
    from ..vehicles.standin_vehicle import StandinVehicle
    prm = PlantParams.declare(node)
    key_file = node.declare('mavlink_signing_key_file', '', 'MAVLink mode: enforce MAVLink 2 '
                            'signing with this key file ("" = none)', kind='str')
    autopilot = node.declare('mavlink_autopilot', 'px4', 'MAVLink mode: px4 or ardupilot '
                             'conventions', kind='str')
    hold = node.declare('hold_position', [0.0, 0.0, 1.0], 'MAVLink mode: ENU position [m] of '
                        'the axes beyond the model\'s D (as the bridge\'s hold_position)')
    setpoint_log = node.declare('mavlink_setpoint_log', '', 'MAVLink mode: at exit, write every '
                                'setpoint received to this .npz file (t, p, v, a ENU, seq, '
                                'time_boot_ms) ("" = none)', kind='str')
    spec = load_agent_model(node, prm.scenario, prm.agent_id)
    try:
        D = uav_axes(spec.design, f'follower {prm.agent_id} of {prm.scenario}')
        p0, v0 = np.array(hold, float), np.zeros(3)
        p0[:D], v0[:D] = spec.x0[:D], spec.x0[D:]
        vehicle = StandinVehicle(url, p0, v0, system_id=1, autopilot=autopilot,
                                 physics_hz=prm.rate_hz,
                                 signing_key=load_signing_key(key_file) if key_file else None,
                                 log=node.logger)
        vehicle.setpoint_log = [] if setpoint_log else None
        vehicle.start()
    except ZeppelinError as exc:
        fail(node, exc)
    node.logger.info(f'plant {prm.agent_id}: MAVLink mode on {url} at {p0.tolist()} ({autopilot})')

    def close():
        vehicle.close()
        node.logger.info(f'plant {prm.agent_id}: MAVLink counts {dict(vehicle.counts)}')
        if setpoint_log:
            _save_setpoints(setpoint_log, vehicle.setpoint_log)
    return close


def _save_setpoints(path, log):
    """The stand-in's setpoint log as arrays: t (K,) receipt [s, monotonic], p, v, a (K, 3) ENU,
    seq (K,) MAVLink packet sequence, time_boot_ms (K,) the sender's stamp."""
    rows = list(log)
    vec = lambda k: np.array([r[k] for r in rows], float).reshape(-1, 3)  # noqa: E731
    np.savez(path, t=np.array([r[0] for r in rows], float), p=vec(1), v=vec(2), a=vec(3),
             seq=np.array([r[4] for r in rows], int), time_boot_ms=np.array([r[5] for r in rows], int))


def build(node):
    """Set up the plant on ``node`` (simulated, or a MAVLink stand-in); returns its exit
    report."""
    url = node.declare('mavlink', '', 'MAVLink mode: a URL (e.g. udpout:127.0.0.1:14540) '
                       'on which this plant is the vehicle a bridge flies; "" = simulated '
                       'plant publishing state', kind='str')
    return mavlink_mode(node, url) if url else PlantNode(node).report


def main(args=None):
    return run_node('plant', args, __doc__, build)


if __name__ == '__main__':
    sys.exit(main())
