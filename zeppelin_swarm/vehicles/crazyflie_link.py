"""Crazyflie link for the bridge (cflib): full-state setpoints out, log-subsystem position in.

The Crazyflie's world frame is right-handed with z up, like ROS ENU (REP 103) once the
positioning system is set up that way, so positions, velocities and accelerations go through
unchanged (no NED here). Setpoints use cflib's
:meth:`~cflib.crazyflie.commander.Commander.send_full_state_setpoint`, which packs position,
velocity and acceleration as int16 millimetres (and the attitude as a compressed quaternion):
values are therefore limited to +-32.767 m, m/s, m/s^2 and are clipped there (counted).

Telemetry comes from a :class:`~cflib.crazyflie.log.LogConfig` on ``stateEstimate.{x,y,z,vx,vy,vz}``
at ``log_rate_hz`` (the log period is a multiple of 10 ms). The link is stale when the radio link
is down or no log sample arrived for ``stale_timeout`` seconds (0.5 s, as the MAVLink heartbeat
failsafe). cflib runs its own radio threads; nothing here blocks the caller except
:meth:`CrazyflieLink.close`.

The class offers the same surface as :class:`~zeppelin_swarm.vehicles.mavlink_link.MavlinkLink`
that the bridge uses: ``start``, ``close``, ``is_stale``, ``telemetry``, ``in_offboard``,
``armed``, ``request_offboard``, ``request_arm``, ``send_setpoint``, ``counts``.
"""
import logging
import time
from collections import Counter

import numpy as np

from .frames import quat_from_euler
from .mavlink_link import ClockSync, Telemetry

__all__ = ['CrazyflieLink', 'is_crazyflie_uri', 'LOG_VARIABLES', 'INT16_MM_LIMIT']

LOG_VARIABLES = ('stateEstimate.x', 'stateEstimate.y', 'stateEstimate.z',
                 'stateEstimate.vx', 'stateEstimate.vy', 'stateEstimate.vz')
INT16_MM_LIMIT = 32.767          # largest magnitude the full-state packet carries [m, m/s, m/s^2]
_URI_SCHEMES = ('radio://', 'usb://', 'debug://')


def is_crazyflie_uri(link):
    """True for cflib URIs such as ``radio://0/80/2M/E7E7E7E701``."""
    return link.startswith(_URI_SCHEMES)


class CrazyflieLink:
    """One Crazyflie driven by full-state setpoints.

    Parameters
    ----------
    uri : str
        cflib URI, e.g. ``radio://0/80/2M/E7E7E7E701``.
    log_rate_hz : float
        Rate of the position log block (rounded to a 10 ms period, at most 100 Hz).
    stale_timeout : float
        [s] without a log sample (or with the radio link down) after which the link is stale.
    crazyflie : cflib.crazyflie.Crazyflie or None
        An existing Crazyflie object (tests inject one with a fake link); default a new one.
    stamp_clock, clock : callable
        Stamp clock [s] (the node's) and monotonic clock [s].
    log : logger or None
        Needs ``info`` and ``warning`` (or ``warn``).
    """

    def __init__(self, uri, *, log_rate_hz=100.0, stale_timeout=0.5, crazyflie=None,
                 stamp_clock=time.time, clock=time.monotonic, log=None):
        self.uri = uri
        self.period_ms = int(max(10, min(2540, round(1000.0 / log_rate_hz / 10.0) * 10)))
        self.stale_timeout = float(stale_timeout)
        self.stamp_clock, self.clock = stamp_clock, clock
        self.log = log or logging.getLogger('zeppelin_swarm.crazyflie')
        self.warn = getattr(self.log, 'warning', None) or self.log.warn
        self.counts = Counter()
        self.telemetry = None
        self.connected = False
        self.armed = False
        self.last_sample = None
        self.sync = ClockSync()
        self.log_config = None
        self._cf = crazyflie

    # -- lifecycle ---------------------------------------------------------------------------
    def start(self):
        """Open the radio link (cflib connects in its own threads; returns at once)."""
        if self._cf is None:
            import cflib.crtp
            from cflib.crazyflie import Crazyflie
            cflib.crtp.init_drivers()
            self._cf = Crazyflie(rw_cache=None)
        cf = self._cf
        cf.connected.add_callback(self._on_connected)
        cf.disconnected.add_callback(self._on_disconnected)
        cf.connection_lost.add_callback(self._on_lost)
        cf.connection_failed.add_callback(self._on_lost)
        if cf.link is None:
            cf.open_link(self.uri)
        return self

    def close(self):
        """Tell the Crazyflie setpoints end (it falls back to its own hold) and close the link."""
        if self._cf is None:
            return
        try:
            if self._cf.link is not None:
                self._cf.commander.send_notify_setpoint_stop()
            self._cf.close_link()
        except Exception as exc:
            self.warn(f'crazyflie {self.uri}: error while closing ({exc})')

    def make_log_config(self):
        """The cflib LogConfig of the state estimate, its callback wired to :meth:`on_log`."""
        from cflib.crazyflie.log import LogConfig
        conf = LogConfig(name='zeppelin_state', period_in_ms=self.period_ms)
        for name in LOG_VARIABLES:
            conf.add_variable(name, 'float')
        conf.data_received_cb.add_callback(self.on_log)
        return conf

    def _on_connected(self, uri):
        self.connected = True
        self.log.info(f'crazyflie {uri}: connected; logging the state estimate every '
                      f'{self.period_ms} ms')
        try:
            self.log_config = self.make_log_config()
            self._cf.log.add_config(self.log_config)
            self.log_config.start()
        except (KeyError, AttributeError) as exc:
            self.warn(f'crazyflie {uri}: cannot log the state estimate ({exc}); the link stays stale')

    def _on_disconnected(self, uri):
        self.connected = False

    def _on_lost(self, uri, message=''):
        if self.connected:
            self.warn(f'crazyflie {uri}: link lost ({message}); state marked stale')
        self.connected = False
        self.counts['link_lost'] += 1

    # -- telemetry ---------------------------------------------------------------------------
    def on_log(self, timestamp_ms, data, logconf=None):
        """A log sample: Crazyflie time [ms] and ``{name: value}`` of :data:`LOG_VARIABLES`."""
        try:
            values = np.array([float(data[name]) for name in LOG_VARIABLES])
        except (KeyError, TypeError, ValueError):
            self.counts['bad_log'] += 1
            return
        if not np.all(np.isfinite(values)):
            self.counts['bad_log'] += 1
            return
        self.last_sample = self.clock()
        seq = self.telemetry.seq + 1 if self.telemetry is not None else 1
        stamp = self.sync.stamp(timestamp_ms / 1000.0, self.stamp_clock())
        self.telemetry = Telemetry(stamp, values[:3], values[3:], seq=seq)
        self.counts['received'] += 1

    def is_stale(self, now=None):
        now = self.clock() if now is None else now
        return (not self.connected or self.last_sample is None
                or now - self.last_sample > self.stale_timeout)

    # -- control -----------------------------------------------------------------------------
    @property
    def in_offboard(self):
        """Streaming setpoints is the Crazyflie's 'offboard' mode: true while connected."""
        return self.connected

    def request_offboard(self):
        """Nothing to switch on a Crazyflie (setpoints take over as they arrive)."""

    def request_arm(self, arm=True):
        """Arming request through cflib's supervisor (firmware 2023.x and later)."""
        self._cf.supervisor.send_arming_request(arm)
        self.armed = arm

    def force_disarm(self):
        """Emergency stop: cflib's stop setpoint (motors off) and the supervisor's emergency
        stop (the firmware locks until rebooted)."""
        self._cf.commander.send_stop_setpoint()
        self._cf.supervisor.send_emergency_stop()
        self.armed = False

    def send_setpoint(self, position, velocity, acceleration, yaw=0.0, t=None):
        """Send one full-state setpoint.

        Parameters
        ----------
        position, velocity, acceleration : array_like (3,)
            [m], [m/s], [m/s^2] in the world frame (ENU, z up).
        yaw : float
            Heading [rad] (0 = along world x).
        t : float or None
            Time the setpoint holds at; unused (the full-state packet has no stamp).
        """
        pva = [np.asarray(x, dtype=float).reshape(3) for x in (position, velocity, acceleration)]
        clipped = [np.clip(x, -INT16_MM_LIMIT, INT16_MM_LIMIT) for x in pva]
        if any(np.any(c != x) for c, x in zip(clipped, pva)):
            self.counts['clipped'] += 1
            if self.counts['clipped'] == 1:
                self.warn(f'crazyflie {self.uri}: setpoint beyond +-{INT16_MM_LIMIT} clipped')
        w, x, y, z = quat_from_euler(0.0, 0.0, float(yaw))
        self._cf.commander.send_full_state_setpoint(*clipped, [x, y, z, w], 0.0, 0.0, 0.0)
        self.counts['setpoints'] += 1
