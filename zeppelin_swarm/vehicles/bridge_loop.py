"""What the ``bridge`` node does every setpoint period, with no middleware in sight.

:class:`BridgeLoop` joins a vehicle link (:class:`~zeppelin_swarm.vehicles.mavlink_link.MavlinkLink`
or :class:`~zeppelin_swarm.vehicles.crazyflie_link.CrazyflieLink`), the actuator model
(:class:`~zeppelin_swarm.vehicles.actuator.SetpointGenerator`) and the engage sequence
(:class:`~zeppelin_swarm.vehicles.mavlink_link.Engager`):

1. while the vehicle is not engaged (armed and in OFFBOARD/GUIDED) the references follow the
   measured state and the actuator state is zero, and that is streamed (PX4 wants a stream before
   it accepts OFFBOARD);
2. once engaged, the newest jerk command drives model (19)'s actuator, and ``(p, v, a)`` goes
   out as the setpoint. When none arrived for the failsafe's ``hold`` after one did (the follower
   died), the references fly the ``failsafe`` brake (a mission's
   :class:`~zeppelin_swarm.agent.ops.CommandLossBrake`, at the leader's limits, as the simulated
   ``plant`` brakes), and once none arrived for ``command_timeout`` the state is reported
   stale, so that the planner stops the swarm; without a failsafe
   :func:`~zeppelin_swarm.vehicles.actuator.brake_command` brings them to rest after
   ``command_timeout``;
3. after the link was stale the references are re-anchored on the measurement.

The references run in real time: a step advances them by as many whole periods as the clock
moved since the last one (a late tick on a loaded computer is caught up, as the simulated
``plant`` does), so a vehicle flies the model's time, not the bridge's tick count. A stall
longer than :data:`~zeppelin_swarm.core.latency.MOTION_CATCH_UP_S` is skipped rather than replayed.

Axes of the model (``axes`` = D, 1 to 3) are the first D world axes (ENU); the others are held
at ``hold_position`` (with the velocity and acceleration feed-forward in ``hold_v``, ``hold_a``:
the take-off or landing of a planar swarm). Outside FLYING the node passes the operations'
reference on the model axes (:meth:`~zeppelin_swarm.agent.ops.VehicleOps.model_reference`) to
:meth:`BridgeLoop.step`: while engaged the setpoints follow it instead of the commands, and the
references continue from it when the commands take over.
"""
from dataclasses import dataclass

import numpy as np

from ..core.latency import MOTION_CATCH_UP_S, catch_up
from ..core.models import uav_follower
from ..errors import ParameterError
from .actuator import SetpointGenerator, brake_command
from .mavlink_link import Engager

__all__ = ['BridgeConfig', 'BridgeState', 'BridgeLoop', 'uav_axes']

def uav_axes(spec, who):
    """D of a follower spec (A, B, C, W attributes) that is the UAV model (19), else ParameterError.

    A vehicle can only fly (19): a bridge or a MAVLink stand-in refuses any other follower.
    """
    D = spec.B.shape[1]
    if D <= 3:
        A, B, C, _ = uav_follower(D)
        if (spec.A.shape == A.shape and spec.C.shape == C.shape and np.array_equal(spec.A, A)
                and np.array_equal(spec.B, B) and np.array_equal(spec.C, C)
                and not np.any(spec.W)):
            return D
    raise ParameterError(f'{who} is not the UAV model (19) in 1-3 axes; a vehicle can only fly (19)')


@dataclass(frozen=True)
class BridgeConfig:
    """Everything the loop needs, read once from the node's parameters.

    Attributes
    ----------
    axes : int
        D of model (19).
    dt : float
        Setpoint period [s].
    p, r : float
        Position (acceleration, m/s^2) and rate (jerk, m/s^3) limits of (2).
    hold_position : tuple of 3 floats
        ENU position [m] of the axes beyond D (e.g. the altitude of a planar swarm).
    yaw : float
        Heading setpoint [rad, ENU].
    arm, offboard : bool
        Request arming / the offboard mode.
    prestream_s : float
        Setpoints streamed before the mode request [s].
    command_timeout : float
        [s] without a command after which the bridge brakes the references itself (with a
        failsafe: after which the state is reported stale; the failsafe's ``hold`` says when
        its brake begins).
    brake_rate : float
        w of :func:`brake_command` [1/s].
    """
    axes: int
    dt: float
    p: float
    r: float
    hold_position: tuple = (0.0, 0.0, 1.0)
    yaw: float = 0.0
    arm: bool = False
    offboard: bool = False
    prestream_s: float = 1.0
    command_timeout: float = 0.5
    brake_rate: float = 1.0


@dataclass(frozen=True)
class BridgeState:
    """One ``state`` sample: measured x = [p, v] (2D,), the bridge's own actuator s (D,)."""
    stamp: float
    x: np.ndarray
    s: np.ndarray
    y: np.ndarray
    stale: bool            # the vehicle's link is stale, or the failsafe brake flies it
    new: bool              # a telemetry sample not published before
    engaged: bool


class BridgeLoop:
    """One step per setpoint period: telemetry in, setpoint out (module docstring).

    Parameters
    ----------
    cfg : BridgeConfig
    link : MavlinkLink or CrazyflieLink
    failsafe : CommandLossBrake, optional
        The brake flown once the commands stopped (``flies(age, timeout)``, ``begin(t, pva)``,
        ``state(t)``, ``end()``, ``active``); None: :func:`brake_command`.
    """

    def __init__(self, cfg, link, failsafe=None):
        self.cfg, self.link, self.failsafe = cfg, link, failsafe
        self.gen = SetpointGenerator(cfg.axes, cfg.dt, cfg.p, cfg.r)
        self.engager = Engager(cfg.offboard, cfg.arm, cfg.prestream_s)
        self.hold = np.array(cfg.hold_position, dtype=float).reshape(3)
        self.hold_v, self.hold_a = np.zeros(3), np.zeros(3)
        self.u = np.zeros(cfg.axes)
        self.t_command = -np.inf
        self.stream_start = None
        self.was_stale = True
        self.last_seq = 0
        self.brakes = 0
        self.t_ref = None          # time [s, monotonic] at which the references hold
        self._over = False         # no command for command_timeout (the last step's verdict)
        self.skipped = 0           # stalls longer than MOTION_CATCH_UP_S
        self.stopped = False       # emergency stop: no setpoint, no request from now on

    def emergency_stop(self):
        """Cut the setpoints at once and force the vehicle to disarm (``link.force_disarm``)."""
        self.stopped = True
        self.engager.arm = self.engager.offboard = False
        self.link.force_disarm()

    def set_armed(self, arm):
        """Take-off / landed: let the engage sequence arm (and switch the mode), or disarm."""
        self.engager.arm = self.engager.offboard = bool(arm)
        if not arm:
            self.link.request_arm(False)

    def command(self, u, t):
        """Store the newest jerk command ``u`` (D,) received at ``t`` [s, monotonic]."""
        self.u, self.t_command = np.asarray(u, dtype=float).reshape(self.cfg.axes), t

    def _full(self, vec, hold):
        out = hold.copy()
        out[:self.cfg.axes] = vec
        return out

    def step(self, now, reference=None):
        """Advance one period at monotonic time ``now``; the state to publish, or None before
        the first telemetry. ``reference`` (3, D) p, v, a: fly it instead of the commands."""
        link, D, gen = self.link, self.cfg.axes, self.gen
        tel = link.telemetry
        stale = link.is_stale(now)
        if tel is None:
            return None
        if self.stopped:            # emergency stop: setpoints cut, telemetry still reported
            new, self.last_seq = tel.seq != self.last_seq, tel.seq
            return BridgeState(tel.stamp, np.concatenate([tel.position[:D], tel.velocity[:D]]),
                               gen.s.copy(), tel.position[:D].copy(), stale, new, False)
        engaged = bool(link.armed and link.in_offboard)
        if not engaged:
            gen.reset(tel.position, tel.velocity, np.zeros(D))
        elif self.was_stale and not stale:
            gen.reset(tel.position, tel.velocity)
        if self.failsafe is not None and self.failsafe.active and (
                not engaged or reference is not None):
            self.failsafe.end()                # the operations (or nobody) fly it now
        if engaged and reference is not None:
            ref = np.asarray(reference, float).reshape(3, D)
            gen.reset(ref[0], ref[1], ref[2])
            self.t_ref = now
        elif engaged and self.t_ref is not None:
            dt = self.cfg.dt
            steps, skipped = catch_up(self.t_ref, now, dt, MOTION_CATCH_UP_S)
            if skipped:
                self.skipped += 1
                self.t_ref, steps = now - dt, 1
            for _ in range(steps):
                self._step_references(dt)
        else:
            self.t_ref = now
        p, v, a = gen.setpoint()
        link.send_setpoint(self._full(p, self.hold), self._full(v, self.hold_v),
                           self._full(a, self.hold_a), self.cfg.yaw, t=self.t_ref)
        if self.stream_start is None:
            self.stream_start = now
        for action in self.engager.step(now, now - self.stream_start, link.in_offboard,
                                        link.armed, stale):
            (link.request_offboard if action == 'mode' else link.request_arm)()
        self.was_stale = stale
        new, self.last_seq = tel.seq != self.last_seq, tel.seq
        return BridgeState(tel.stamp, np.concatenate([tel.position[:D], tel.velocity[:D]]),
                           gen.s.copy(), tel.position[:D].copy(), stale or self.failing, new,
                           engaged)

    @property
    def failing(self):
        """The failsafe brake flies the vehicle and the commands are over (state reported
        stale)."""
        return self.failsafe is not None and self.failsafe.active and self._over

    def _step_references(self, dt):
        """One period of the references from ``t_ref``: the newest command, else the failsafe
        brake (once a command came) or :func:`brake_command`."""
        gen, D, fs, cfg = self.gen, self.cfg.axes, self.failsafe, self.cfg
        age = self.t_ref - self.t_command
        fresh = age <= cfg.command_timeout
        held = fresh and (fs is None or fs.flies(age, cfg.command_timeout))
        self._over = not fresh
        if held or fs is None or not np.isfinite(self.t_command):
            if fs is not None and fs.active:
                fs.end()
            gen.step(self.u if held else brake_command(gen.x[D:], gen.s, cfg.r, cfg.brake_rate))
        else:
            if not fs.active:
                fs.begin(self.t_ref, np.vstack(gen.setpoint()))
            p, v, a = fs.state(self.t_ref + dt)
            gen.reset(p, v, a)
        self.brakes += not fresh
        self.t_ref += dt
