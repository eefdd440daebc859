"""A MAVLink vehicle stand-in: what the ``plant`` node runs in MAVLink mode.

It behaves, on the wire, like a PX4 (or ArduPilot copter) autopilot seen from a companion
computer: it sends HEARTBEAT and LOCAL_POSITION_NED (and ATTITUDE, SYS_STATUS) at ``rate_hz``,
at the intervals a MAV_CMD_SET_MESSAGE_INTERVAL asks for (as PX4 and ArduPilot do); it accepts MAV_CMD_COMPONENT_ARM_DISARM and MAV_CMD_DO_SET_MODE (answering COMMAND_ACK); with
PX4 conventions it refuses OFFBOARD unless setpoints already stream; armed in OFFBOARD/GUIDED it
tracks SET_POSITION_TARGET_LOCAL_NED (position, velocity, acceleration) with its own dynamics; and
when setpoints stop for ``setpoint_timeout`` (0.5 s, like PX4's offboard loss) it holds position
(PX4: leaves OFFBOARD for AUTO.LOITER, so the companion must ask again). With a signing key it
signs everything and drops unsigned or wrongly signed input.

Arming: like the autopilots it refuses a plain disarm in the air (more than ``AIRBORNE_M`` above
the height it started at, its ground) and disarms at once on the emergency force-disarm
(MAV_CMD_COMPONENT_ARM_DISARM, param2 = 21196), recording when (``forced_disarm_at``).

Dynamics (:class:`TrackingDynamics`): a point mass ``p'' = a`` per axis, with
``a = sat_amax(a_sp + kv (v_sp - v) + kp (p_sp - p))``, integrated exactly for piecewise constant
``a`` at the physics rate. With a consistent setpoint stream (p_sp' = v_sp, v_sp' = a_sp) the
tracking error obeys ``e'' + kv e' + kp e = 0`` and vanishes.
"""
import threading
import time

import numpy as np

from . import frames
from .mavlink_link import (AUTOPILOTS, FORCE_DISARM, MavlinkEndpoint, _ARDUCOPTER_GUIDED,
                           _PX4_CUSTOM_MAIN_MODE_OFFBOARD, load_signing_key, mavutil)
from ..errors import ParameterError

__all__ = ['TrackingDynamics', 'StandinVehicle', 'serve', 'main']

_PX4_AUTO, _PX4_AUTO_LOITER = 4, 3        # PX4 hold: main mode AUTO, sub mode LOITER
_PX4_POSCTL = 3                           # PX4 main mode at power-up of the stand-in
_ARDUCOPTER_LOITER = 5


#: above its start height by more than this [m] the stand-in refuses a plain disarm (in flight)
AIRBORNE_M = 0.2


class TrackingDynamics:
    """Point mass tracking position/velocity/acceleration setpoints (ENU world frame).

    Parameters
    ----------
    p0, v0 : array_like (3,)
        Initial position [m] and velocity [m/s], ENU.
    dt : float
        Physics step [s].
    kp, kv : float
        Position [1/s^2] and velocity [1/s] gains of the tracking loop.
    a_max : float
        Acceleration magnitude limit [m/s^2] of the vehicle (per axis).
    """

    def __init__(self, p0, v0, dt, kp=25.0, kv=10.0, a_max=20.0):
        self.p = np.array(p0, dtype=float).reshape(3)
        self.v = np.array(v0, dtype=float).reshape(3)
        self.dt, self.kp, self.kv, self.a_max = float(dt), float(kp), float(kv), float(a_max)
        self.a = np.zeros(3)

    def step(self, p_sp, v_sp, a_sp):
        """Advance one ``dt`` toward the setpoint; returns the acceleration used [m/s^2]."""
        a = a_sp + self.kv * (v_sp - self.v) + self.kp * (p_sp - self.p)
        self.a = np.clip(a, -self.a_max, self.a_max)
        self.p += self.v * self.dt + 0.5 * self.a * self.dt ** 2
        self.v += self.a * self.dt
        return self.a


class StandinVehicle(MavlinkEndpoint):
    """The vehicle side of a MAVLink link (see the module docstring).

    Parameters
    ----------
    url : str
        Connection URL, usually ``udpout:127.0.0.1:PORT`` toward a bridge listening with
        ``udpin:`` (as PX4 SITL sends to its offboard port).
    p0, v0 : array_like (3,)
        Initial position [m] and velocity [m/s], ENU.
    system_id, component_id : int
        Our MAVLink address (1, 1 like an autopilot).
    autopilot : {'px4', 'ardupilot'}
        Which mode conventions to follow.
    rate_hz : float
        Default HEARTBEAT, LOCAL_POSITION_NED and ATTITUDE rate (50; SYS_STATUS at 1 Hz), until
        a MAV_CMD_SET_MESSAGE_INTERVAL changes it (:meth:`set_interval`).
    physics_hz : float
        Integration rate of :class:`TrackingDynamics`; telemetry goes out on physics steps, so
        this is also the fastest stream rate.
    setpoint_timeout : float
        [s] without setpoints after which the vehicle holds position (default 0.5).
    signing_key : bytes or None
        32-byte key; None disables signing.
    kp, kv, a_max : float
        :class:`TrackingDynamics` gains and limit.
    log, clock
        As :class:`~zeppelin_swarm.vehicles.mavlink_link.MavlinkEndpoint`.
    """

    def __init__(self, url, p0=(0.0, 0.0, 0.0), v0=(0.0, 0.0, 0.0), *, system_id=1,
                 component_id=1, autopilot='px4', rate_hz=50.0, physics_hz=400.0,
                 setpoint_timeout=0.5, signing_key=None, kp=25.0, kv=10.0, a_max=20.0,
                 log=None, clock=time.monotonic):
        if autopilot not in AUTOPILOTS:
            raise ParameterError(f'autopilot: expected one of {", ".join(AUTOPILOTS)}, got {autopilot!r}')
        mu = mavutil()
        super().__init__(url, source_system=system_id, source_component=component_id,
                         mav_type=mu.mavlink.MAV_TYPE_QUADROTOR,
                         autopilot=(mu.mavlink.MAV_AUTOPILOT_PX4 if autopilot == 'px4'
                                    else mu.mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA),
                         heartbeat_rate_hz=rate_hz, signing_key=signing_key, log=log, clock=clock)
        self.autopilot = autopilot
        self.rate_hz, self.physics_hz = float(rate_hz), float(physics_hz)
        self.setpoint_timeout = float(setpoint_timeout)
        self.dynamics = TrackingDynamics(p0, v0, 1.0 / physics_hz, kp, kv, a_max)
        self.armed = False
        self.ground = float(p0[2])              # the vehicle starts on its ground (ENU z)
        self.forced_disarm_at = None            # clock() of a force disarm (emergency stop)
        self.forced_disarm_times = None         # a list: time.time() of every one (a bench)
        self.custom_mode = (_PX4_POSCTL << 16) if autopilot == 'px4' else 0
        self.holding = False
        self.setpoint = None                    # (p, v, a) ENU of the newest setpoint
        self.last_setpoint = -np.inf            # monotonic receipt time
        self.setpoint_log = None                # list of (receipt time, p, v, a, seq, time_boot_ms)
        #                                         when enabled (seq: the MAVLink packet sequence)
        self.send_telemetry = True              # a test switch, like send_heartbeats
        self._hold = self.dynamics.p.copy()
        self._lock = threading.Lock()
        ml = mu.mavlink
        #: default interval [s] of each stream (HEARTBEAT goes out from the writer thread)
        self.default_intervals = {ml.MAVLINK_MSG_ID_HEARTBEAT: 1.0 / rate_hz,
                                  ml.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 1.0 / rate_hz,
                                  ml.MAVLINK_MSG_ID_ATTITUDE: 1.0 / rate_hz,
                                  ml.MAVLINK_MSG_ID_SYS_STATUS: 1.0}
        self.intervals = dict(self.default_intervals)     # None: stream disabled

    # -- modes -------------------------------------------------------------------------------
    @property
    def in_offboard(self):
        if self.autopilot == 'px4':
            return (self.custom_mode >> 16) & 0xFF == _PX4_CUSTOM_MAIN_MODE_OFFBOARD
        return self.custom_mode == _ARDUCOPTER_GUIDED

    def heartbeat_fields(self):
        ml = self.mavlink
        base = ml.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (ml.MAV_MODE_FLAG_SAFETY_ARMED if self.armed else 0)
        return base, self.custom_mode, ml.MAV_STATE_ACTIVE if self.armed else ml.MAV_STATE_STANDBY

    def _enter_hold(self):
        self.holding = True
        self._hold = self.dynamics.p.copy()
        if self.autopilot == 'px4' and self.in_offboard:
            self.custom_mode = (_PX4_AUTO << 16) | (_PX4_AUTO_LOITER << 24)
            self.log.info('stand-in: offboard setpoints lost; holding (AUTO.LOITER)')

    # -- receiving ---------------------------------------------------------------------------
    def _for_me(self, msg):
        return (msg.target_system in (0, self.source_system)
                and msg.target_component in (0, self.source_component))

    def handle(self, msg, t):
        kind = msg.get_type()
        if kind == 'SET_POSITION_TARGET_LOCAL_NED' and self._for_me(msg):
            if msg.coordinate_frame != self.mavlink.MAV_FRAME_LOCAL_NED:
                self.counts['setpoints_ignored'] += 1
                self.warn_once('frame', f'stand-in: ignoring setpoints in frame {msg.coordinate_frame} '
                                        '(only MAV_FRAME_LOCAL_NED)')
                return
            m = msg.type_mask
            p = frames.enu_from_ned([msg.x, msg.y, msg.z]) if not m & 0b111 else None
            v = frames.enu_from_ned([msg.vx, msg.vy, msg.vz]) if not m & 0b111000 else np.zeros(3)
            a = frames.enu_from_ned([msg.afx, msg.afy, msg.afz]) if not m & 0b111000000 else np.zeros(3)
            with self._lock:
                if p is None:     # velocity-only setpoints: integrate the position target
                    p = self.dynamics.p.copy()
                self.setpoint, self.last_setpoint = (p, v, a), t
                if self.autopilot == 'ardupilot':
                    self.holding = False
            self.counts['setpoints'] += 1
            if self.setpoint_log is not None:
                self.setpoint_log.append((t, p, v, a, msg.get_seq(), msg.time_boot_ms))
        elif kind == 'COMMAND_LONG' and self._for_me(msg):
            self._command(msg, t)

    def _command(self, msg, t):
        ml = self.mavlink
        result = ml.MAV_RESULT_ACCEPTED
        if msg.command == ml.MAV_CMD_COMPONENT_ARM_DISARM:
            arm, forced = msg.param1 > 0.5, msg.param2 == FORCE_DISARM
            airborne = self.dynamics.p[2] - self.ground > AIRBORNE_M
            if not arm and forced:
                self.forced_disarm_at = self.clock()
                if self.forced_disarm_times is not None:
                    self.forced_disarm_times.append(time.time())
                self.log.warning(f'stand-in: FORCE DISARM (param2 {FORCE_DISARM:g}) at height '
                              f'{self.dynamics.p[2] - self.ground:.2f} m')
                self.armed = False
            elif not arm and self.armed and airborne:
                result = ml.MAV_RESULT_DENIED           # as the autopilots: no disarm in flight
                self.log.warning('stand-in: disarm refused: in the air')
            else:
                if arm != self.armed:
                    self.log.info(f'stand-in: {"armed" if arm else "disarmed"} at height '
                                  f'{self.dynamics.p[2] - self.ground:.2f} m')
                self.armed = arm
            if self.armed:
                self._hold = self.dynamics.p.copy()
        elif msg.command == ml.MAV_CMD_DO_SET_MODE:
            mode = int(msg.param2)
            fresh = t - self.last_setpoint <= self.setpoint_timeout
            if self.autopilot == 'px4':
                if mode == _PX4_CUSTOM_MAIN_MODE_OFFBOARD and not fresh:
                    result = ml.MAV_RESULT_DENIED       # PX4: no offboard without a setpoint stream
                else:
                    self.custom_mode = (mode << 16) | (int(msg.param3) << 24)
                    self.holding = mode != _PX4_CUSTOM_MAIN_MODE_OFFBOARD
                    self._hold = self.dynamics.p.copy()
            else:
                self.custom_mode = mode
                self.holding = mode != _ARDUCOPTER_GUIDED or not fresh
                self._hold = self.dynamics.p.copy()
        elif msg.command == ml.MAV_CMD_SET_MESSAGE_INTERVAL:
            result = self.set_interval(int(msg.param1), msg.param2)
        else:
            result = ml.MAV_RESULT_UNSUPPORTED
        self.counts[f'command_{msg.command}'] += 1
        sysid, compid, cmd = msg.get_srcSystem(), msg.get_srcComponent(), msg.command
        self.post(lambda mav: mav.command_ack_send(cmd, result, 0, 0, sysid, compid))

    def set_interval(self, msg_id, interval_us):
        """MAV_CMD_SET_MESSAGE_INTERVAL (param1 = message id, param2 = interval [us]; 0: the
        default, -1: disabled); returns the MAV_RESULT. Intervals shorter than the physics step
        are served at the physics rate; HEARTBEAT cannot be disabled."""
        ml = self.mavlink
        if msg_id not in self.intervals:
            return ml.MAV_RESULT_UNSUPPORTED
        if interval_us == 0:
            interval = self.default_intervals[msg_id]
        elif interval_us < 0:
            if msg_id == ml.MAVLINK_MSG_ID_HEARTBEAT:
                return ml.MAV_RESULT_DENIED
            interval = None
        else:
            interval = max(interval_us * 1e-6, 1.0 / self.physics_hz)
        self.intervals[msg_id] = interval
        if msg_id == ml.MAVLINK_MSG_ID_HEARTBEAT:
            self.heartbeat_period = interval
        return ml.MAV_RESULT_ACCEPTED

    # -- physics and telemetry -----------------------------------------------------------------
    def start(self):
        super().start()
        t = threading.Thread(target=self._physics, name='standin-physics', daemon=True)
        self._threads.append(t)
        t.start()
        return self

    def step_physics(self, t):
        """One physics step at monotonic time ``t`` (tracking, holding or standing still)."""
        d = self.dynamics
        with self._lock:
            if (self.in_offboard and not self.holding and self.setpoint is not None
                    and t - self.last_setpoint > self.setpoint_timeout):
                self._enter_hold()
            tracking = self.armed and self.in_offboard and not self.holding and self.setpoint is not None
            if tracking:
                d.step(*self.setpoint)
            elif self.armed:
                d.step(self._hold, np.zeros(3), np.zeros(3))
            else:
                d.v[:], d.a[:] = 0.0, 0.0           # on the ground / disarmed: at rest

    def _physics(self):
        period = 1.0 / self.physics_hz
        next_t, due = self.clock(), {}
        while not self._stop.is_set():
            now = self.clock()
            if now < next_t:
                self._stop.wait(next_t - now)
                continue
            self.step_physics(now)
            next_t += period
            if next_t < now - 0.1:                  # fell far behind (suspended): resynchronise
                next_t = now + period
            if self.send_telemetry:
                self._send_due(now, due, period)

    def _send_due(self, now, due, period):
        """Send every telemetry stream whose interval has elapsed (``due``: id -> next time)."""
        ml = self.mavlink
        for msg_id, interval in list(self.intervals.items()):
            if interval is None or msg_id == ml.MAVLINK_MSG_ID_HEARTBEAT:
                continue
            t_next = due.get(msg_id, now)
            if now + 0.5 * period < t_next:
                continue
            # next slot on the interval grid; after a stall, restart from now (no burst)
            due[msg_id] = t_next + interval if t_next + interval > now else now + interval
            self._send_stream(msg_id, now)

    def _send_stream(self, msg_id, now):
        ml, d = self.mavlink, self.dynamics
        boot_ms = int((now - self.t_start) * 1000) & 0xFFFFFFFF
        if msg_id == ml.MAVLINK_MSG_ID_LOCAL_POSITION_NED:
            p, v = frames.ned_from_enu(d.p), frames.ned_from_enu(d.v)
            self.post(lambda mav: mav.local_position_ned_send(boot_ms, *p, *v))
        elif msg_id == ml.MAVLINK_MSG_ID_ATTITUDE:
            self.post(lambda mav: mav.attitude_send(boot_ms, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
        elif msg_id == ml.MAVLINK_MSG_ID_SYS_STATUS:
            self.post(lambda mav: mav.sys_status_send(0, 0, 0, 0, 12600, -1, 90, 0, 0, 0, 0, 0, 0))


def serve(vehicle, log=None):
    """Run a started ``vehicle`` until SIGINT/SIGTERM; close it and log its counters."""
    import signal
    stop = threading.Event()
    previous = {s: signal.signal(s, lambda *_: stop.set()) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        while not stop.wait(0.2):
            if not vehicle.alive:
                raise RuntimeError('stand-in vehicle: I/O thread ended')
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
        vehicle.close()
        (log or vehicle.log).info(f'stand-in vehicle: counts {dict(vehicle.counts)}')


def main(argv=None):
    """``python -m zeppelin_swarm.vehicles.standin_vehicle --link URL [...]``: a stand-in alone
    (the ``plant`` node's MAVLink mode runs the same object)."""
    import argparse
    import logging
    import sys
    parser = argparse.ArgumentParser(prog='standin_vehicle', description=main.__doc__.split('\n')[0])
    parser.add_argument('--link', required=True, help='MAVLink URL, e.g. udpout:127.0.0.1:14540')
    parser.add_argument('--position', type=float, nargs=3, default=[0.0, 0.0, 1.0],
                        metavar=('E', 'N', 'U'), help='initial ENU position [m]')
    parser.add_argument('--velocity', type=float, nargs=3, default=[0.0, 0.0, 0.0],
                        metavar=('E', 'N', 'U'), help='initial ENU velocity [m/s]')
    parser.add_argument('--autopilot', choices=AUTOPILOTS, default='px4')
    parser.add_argument('--system-id', type=int, default=1)
    parser.add_argument('--rate', type=float, default=50.0, help='telemetry rate [Hz]')
    parser.add_argument('--signing-key-file', default='', help='enforce MAVLink 2 signing')
    opts = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format='[%(levelname)s] %(message)s', stream=sys.stderr)
    try:
        key = load_signing_key(opts.signing_key_file) if opts.signing_key_file else None
        vehicle = StandinVehicle(opts.link, opts.position, opts.velocity, system_id=opts.system_id,
                                 autopilot=opts.autopilot, rate_hz=opts.rate, signing_key=key)
        vehicle.start()
    except ParameterError as exc:
        print(f'standin_vehicle: error: {exc}', file=sys.stderr)
        return 2
    vehicle.log.info(f'stand-in vehicle: {opts.link} at {opts.position} ({opts.autopilot})')
    serve(vehicle)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
