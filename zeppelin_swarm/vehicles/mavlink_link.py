"""MAVLink 2 link to a vehicle (pymavlink), with signing, heartbeats and a heartbeat failsafe.

Two classes share one I/O core, :class:`MavlinkEndpoint`: a reader thread (``select`` on the
connection, robust parsing, counters, a watchdog tick every ``poll_s``) and a writer thread (the
only one that sends: queued messages and the periodic HEARTBEAT). Nothing blocks the caller:
:meth:`MavlinkEndpoint.post` only queues.

* :class:`MavlinkLink` is the companion-computer side used by the ``bridge`` node: it waits for
  the vehicle's heartbeat, requests telemetry, arms and switches to OFFBOARD (PX4, custom main
  mode 6) or GUIDED (ArduPilot copter, custom mode 4), streams SET_POSITION_TARGET_LOCAL_NED
  with position, velocity and acceleration, and turns LOCAL_POSITION_NED, ATTITUDE, HEARTBEAT and
  SYS_STATUS into ENU/FLU :class:`Telemetry`.
* :class:`~zeppelin_swarm.vehicles.standin_vehicle.StandinVehicle` is the vehicle side.

URLs are pymavlink's: ``udpin:HOST:PORT`` (listen; replies go to whoever spoke last),
``udpout:HOST:PORT``, ``tcp:HOST:PORT``, ``tcpin:HOST:PORT`` and serial as
``serial:/dev/ttyACM0:921600`` (or a bare device path; needs ``pyserial``).

Signing (MAVLink 2, 32-byte secret key): when a key is configured every outgoing frame is signed
and every incoming frame that is unsigned or carries a wrong signature is dropped and counted
(``counts['rejected_unsigned']``, ``counts['rejected_bad_signature']``).

Length (~580 lines): the vehicle link and the stand-in vehicle share one I/O core (reader
thread, signing, heartbeats, clock sync); keeping them together keeps one definition of
each MAVLink convention.
"""
import hashlib
import logging
import os
import threading
import time
from collections import Counter, deque
from dataclasses import dataclass, field

import numpy as np

from ..errors import ParameterError
from . import frames

__all__ = ['mavutil', 'load_signing_key', 'open_connection', 'MavlinkEndpoint', 'MavlinkLink',
           'Telemetry', 'ClockSync', 'Engager', 'AUTOPILOTS', 'PVA_TYPE_MASK']

AUTOPILOTS = ('px4', 'ardupilot')
HEARTBEAT_TIMEOUT_S = 0.5          # vehicle heartbeat older than this: state is stale

# SET_POSITION_TARGET_LOCAL_NED type_mask: position, velocity and acceleration used, yaw used,
# yaw rate ignored (POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE = 2048; no *_IGNORE bit for x..az).
PVA_TYPE_MASK = 2048
_PX4_CUSTOM_MAIN_MODE_OFFBOARD = 6     # PX4 px4_custom_mode.h; heartbeat custom_mode = main << 16
_ARDUCOPTER_GUIDED = 4                 # ArduCopter mode number of GUIDED


def mavutil():
    """pymavlink's ``mavutil`` with MAVLink 2 selected (the env var must precede the dialect)."""
    os.environ['MAVLINK20'] = '1'
    from pymavlink import mavutil as mu
    if mu.mavlink.WIRE_PROTOCOL_VERSION != '2.0':
        mu.set_dialect('common')
    return mu


def load_signing_key(path):
    """The 32-byte MAVLink 2 secret key stored in ``path``.

    The file holds either 64 hexadecimal digits (the key itself) or a passphrase, whose SHA-256 is
    the key (the convention of MAVProxy's ``signing setup PASSPHRASE``).

    Raises
    ------
    ParameterError
        The file cannot be read or is empty.
    """
    try:
        text = open(path, 'rb').read().strip()
    except OSError as exc:
        raise ParameterError(f'signing_key_file: cannot read {path!r} ({exc.strerror})') from None
    if not text:
        raise ParameterError(f'signing_key_file: {path!r} is empty (expected 64 hex digits or a '
                             'passphrase)')
    try:
        if len(text) == 64:
            return bytes.fromhex(text.decode('ascii'))
    except (ValueError, UnicodeDecodeError):
        pass
    return hashlib.sha256(text).digest()


def open_connection(url, source_system, source_component):
    """Open a pymavlink connection (MAVLink 2, ``common`` dialect) from a URL.

    Raises
    ------
    ParameterError
        The URL has an unknown scheme or the connection cannot be opened.
    """
    mu = mavutil()
    schemes = ('udpin:', 'udpout:', 'tcp:', 'tcpin:', 'serial:')
    device, baud = url, 115200
    if url.startswith('serial:'):
        device, _, rate = url[len('serial:'):].rpartition(':')
        if not device or not rate.isdigit():
            raise ParameterError(f'link: expected serial:DEVICE:BAUD (e.g. '
                                 f'serial:/dev/ttyACM0:921600), got {url!r}')
        baud = int(rate)
    elif not url.startswith(schemes) and not url.startswith('/dev/'):
        raise ParameterError(f'link: expected a MAVLink URL starting with one of '
                             f'{", ".join(schemes)} or /dev/, got {url!r}')
    if url.startswith(('serial:', '/dev/')):
        try:
            import serial  # noqa: F401  (pymavlink opens serial ports with pyserial)
        except ImportError:
            raise ParameterError(f'link: {url!r} is a serial port, which needs pyserial '
                                 '(pip install pyserial)') from None
    try:
        conn = mu.mavlink_connection(device, baud=baud, source_system=source_system,
                                     source_component=source_component, dialect='common',
                                     autoreconnect=True)
    except Exception as exc:      # socket, serial and value errors alike: one clear line
        raise ParameterError(f'link: cannot open {url!r}: {exc}') from None
    conn.robust_parsing = conn.mav.robust_parsing = True
    return conn


def _refuse_unsigned(mav, msg_id):
    """Signing callback: accept no unsigned or wrongly signed message."""
    return False


class MavlinkEndpoint:
    """One MAVLink connection served by a reader and a writer thread.

    Subclasses override :meth:`handle` (a parsed message), :meth:`tick` (periodic watchdog, reader
    thread) and :meth:`heartbeat_fields`.

    Parameters
    ----------
    url : str
        Connection URL (module docstring).
    source_system, source_component : int
        Our MAVLink address.
    mav_type, autopilot : int
        HEARTBEAT ``type`` and ``autopilot`` fields we announce.
    heartbeat_rate_hz : float
        Rate of our HEARTBEAT.
    signing_key : bytes or None
        32-byte secret key; None disables signing.
    log : logging.Logger-like or None
        Needs ``info``, ``warning`` (or ``warn``) methods.
    poll_s : float
        Longest wait of the reader thread between watchdog ticks.
    clock : callable
        Monotonic clock [s] for receipt times and timeouts.
    """

    def __init__(self, url, *, source_system, source_component, mav_type, autopilot,
                 heartbeat_rate_hz=10.0, signing_key=None, log=None, poll_s=0.01,
                 clock=time.monotonic):
        if signing_key is not None and len(signing_key) != 32:
            raise ParameterError('signing key: expected 32 bytes')
        self.url, self.source_system, self.source_component = url, source_system, source_component
        self.mav_type, self.autopilot_id = mav_type, autopilot
        self.heartbeat_period = 1.0 / heartbeat_rate_hz
        self.signing_key, self.poll_s, self.clock = signing_key, poll_s, clock
        self.log = log or logging.getLogger('zeppelin_swarm.mavlink')
        # A node logger has warn(), a logging.Logger warning(): accept both.
        self.warn = getattr(self.log, 'warning', None) or self.log.warn
        self.counts = Counter()
        self.send_heartbeats = True            # a test switch: stop announcing ourselves
        self.conn = None
        self._outbox = deque(maxlen=512)
        self._wake = threading.Condition()
        self._stop = threading.Event()
        self._warned = set()
        self._threads = []
        self.t_start = clock()

    # -- lifecycle ---------------------------------------------------------------------------
    def start(self):
        """Open the connection and start the threads (returns at once)."""
        mu = mavutil()
        self.mavlink = mu.mavlink
        self.conn = open_connection(self.url, self.source_system, self.source_component)
        if self.signing_key is not None:
            self.conn.setup_signing(self.signing_key, sign_outgoing=True,
                                    allow_unsigned_callback=_refuse_unsigned)
        self._threads = [threading.Thread(target=self._reader, name='mavlink-rx', daemon=True),
                         threading.Thread(target=self._writer, name='mavlink-tx', daemon=True)]
        for t in self._threads:
            t.start()
        return self

    def close(self):
        """Stop the threads and close the connection."""
        self._stop.set()
        with self._wake:
            self._wake.notify_all()
        for t in self._threads:
            t.join(timeout=2.0)
        if self.conn is not None:
            try:
                self.conn.close()
            except Exception:
                pass

    @property
    def alive(self):
        """Both I/O threads are running."""
        return bool(self._threads) and all(t.is_alive() for t in self._threads)

    # -- overridables ------------------------------------------------------------------------
    def handle(self, msg, t):
        """A valid message ``msg`` received at monotonic time ``t`` (reader thread)."""

    def tick(self, t):
        """Called by the reader thread at least every ``poll_s``."""

    def heartbeat_fields(self):
        """(base_mode, custom_mode, system_status) of our HEARTBEAT."""
        return 0, 0, self.mavlink.MAV_STATE_ACTIVE

    # -- sending -----------------------------------------------------------------------------
    def post(self, send):
        """Queue ``send(mav)`` for the writer thread (never blocks)."""
        with self._wake:
            self._outbox.append(send)
            self._wake.notify()

    def warn_once(self, key, text):
        if key not in self._warned:
            self._warned.add(key)
            self.warn(text)

    def _writer(self):
        next_heartbeat = self.clock()
        while not self._stop.is_set():
            with self._wake:
                if not self._outbox:
                    self._wake.wait(max(0.0, next_heartbeat - self.clock()))
                jobs = list(self._outbox)
                self._outbox.clear()
            for send in jobs:
                try:
                    send(self.conn.mav)
                    self.counts['sent'] += 1
                except Exception as exc:
                    self.counts['send_errors'] += 1
                    self.warn_once('send', f'MAVLink send failed on {self.url}: {exc}')
            now = self.clock()
            if now >= next_heartbeat:
                next_heartbeat = now + self.heartbeat_period
                if self.send_heartbeats:
                    base, custom, status = self.heartbeat_fields()
                    try:
                        self.conn.mav.heartbeat_send(self.mav_type, self.autopilot_id, base,
                                                     custom, status)
                        self.counts['heartbeats_sent'] += 1
                    except Exception as exc:
                        self.counts['send_errors'] += 1
                        self.warn_once('send', f'MAVLink send failed on {self.url}: {exc}')

    # -- receiving ---------------------------------------------------------------------------
    def _reader(self):
        while not self._stop.is_set():
            try:
                self.conn.select(self.poll_s)
                while not self._stop.is_set():
                    msg = self.conn.recv_msg()
                    if msg is None:
                        break
                    self._dispatch(msg, self.clock())
            except Exception as exc:
                # Malformed input must never end the link: count it, drop the parser's buffer.
                self.counts['malformed'] += 1
                self.warn_once('malformed', f'MAVLink: dropped undecodable input on {self.url} '
                                            f'({type(exc).__name__}: {exc}); link continues')
                self._reset_parser()
                self._stop.wait(self.poll_s)
            try:
                self.tick(self.clock())
            except Exception as exc:
                self.counts['tick_errors'] += 1
                self.warn_once('tick', f'MAVLink watchdog error: {exc}')

    def _reset_parser(self):
        mav = getattr(self.conn, 'mav', None)
        if mav is not None:
            mav.buf, mav.buf_index = bytearray(), 0
            mav.expected_length = self.mavlink.HEADER_LEN_V1 + 2

    def _dispatch(self, msg, t):
        kind = msg.get_type()
        if kind == 'BAD_DATA':
            reason = str(getattr(msg, 'reason', ''))
            if 'signature' in reason:
                data = bytes(getattr(msg, 'data', b''))
                signed = len(data) > 2 and data[0] == 0xFD and data[2] & 0x01
                key = 'rejected_bad_signature' if signed else 'rejected_unsigned'
                self.counts[key] += 1
                self.warn_once(key, f'MAVLink signing: rejected {"a wrongly signed" if signed else "an unsigned"} '
                                    f'message on {self.url} (counted in {key})')
            else:
                self.counts['bad_data'] += 1
                self.warn_once('bad_data', f'MAVLink: dropped bad bytes on {self.url} ({reason})')
            return
        if kind.startswith('UNKNOWN'):
            self.counts['unknown'] += 1
            return
        self.counts['received'] += 1
        self.handle(msg, t)


@dataclass(frozen=True)
class Telemetry:
    """The newest vehicle telemetry in ROS frames.

    Attributes
    ----------
    stamp : float
        Measurement time of the position [s, stamp clock], from the vehicle's ``time_boot_ms``.
    position, velocity : ndarray (3,)
        [m], [m/s], ENU world frame (from LOCAL_POSITION_NED).
    attitude : ndarray (3,)
        (roll, pitch, yaw) [rad] of FLU in ENU (from ATTITUDE); zeros until received.
    rates : ndarray (3,)
        Body rates [rad/s], FLU.
    battery_voltage : float
        [V] from SYS_STATUS (nan until received).
    seq : int
        Count of position samples received so far.
    """
    stamp: float
    position: np.ndarray
    velocity: np.ndarray
    attitude: np.ndarray = field(default_factory=lambda: np.zeros(3))
    rates: np.ndarray = field(default_factory=lambda: np.zeros(3))
    battery_voltage: float = float('nan')
    seq: int = 0


class ClockSync:
    """Map the vehicle's boot time to the local stamp clock.

    The offset ``local - boot`` is the smallest seen (least delayed sample), allowed to grow by
    ``drift`` seconds per second so that clock skew is followed; a reboot (boot time going
    backwards) resets it.
    """

    def __init__(self, drift=1e-4):
        self.drift, self.offset, self._last_boot, self._last_local = drift, None, None, None

    def stamp(self, boot_s, local_s):
        """Local-clock time [s] at which the vehicle measured at ``boot_s`` (received at ``local_s``)."""
        sample = local_s - boot_s
        if self.offset is None or boot_s < self._last_boot:
            self.offset = sample
        else:
            self.offset = min(sample, self.offset + self.drift * (local_s - self._last_local))
        self._last_boot, self._last_local = boot_s, local_s
        return boot_s + self.offset


class Engager:
    """When to request the flight mode and arming (pure logic, fed by the link's state).

    PX4 refuses OFFBOARD unless setpoints already stream, so the mode is requested only after
    ``prestream_s`` of continuous setpoints; arming follows the mode. Requests repeat every
    ``retry_s`` until the vehicle's heartbeat confirms them (or it drops out of the mode again,
    e.g. after a setpoint timeout).

    Parameters
    ----------
    offboard, arm : bool
        What to obtain.
    prestream_s, retry_s : float
        [s].
    """

    def __init__(self, offboard, arm, prestream_s=1.0, retry_s=1.0):
        self.offboard, self.arm = offboard, arm
        self.prestream_s, self.retry_s = prestream_s, retry_s
        self._last = {'mode': -np.inf, 'arm': -np.inf}

    def step(self, now, streaming_for, in_mode, armed, stale):
        """Actions due now: a list of ``'mode'`` and/or ``'arm'``."""
        if stale:
            return []
        actions = []
        if self.offboard and not in_mode and streaming_for >= self.prestream_s:
            if now - self._last['mode'] >= self.retry_s:
                self._last['mode'] = now
                actions.append('mode')
        mode_ready = in_mode or not self.offboard
        if self.arm and not armed and mode_ready and now - self._last['arm'] >= self.retry_s:
            self._last['arm'] = now
            actions.append('arm')
        return actions


#: param2 of MAV_CMD_COMPONENT_ARM_DISARM that forces the disarm (PX4, ArduPilot)
FORCE_DISARM = 21196.0


class MavlinkLink(MavlinkEndpoint):
    """Companion-computer side of the link: setpoints out, telemetry in, heartbeat failsafe.

    Parameters
    ----------
    url : str
        Connection URL.
    target_system, target_component : int
        The vehicle's MAVLink address (its autopilot component, usually 1, 1).
    autopilot : {'px4', 'ardupilot'}
        Mode conventions: PX4 OFFBOARD or ArduPilot (copter) GUIDED.
    signing_key : bytes or None
        Secret key (32 bytes) or None.
    heartbeat_timeout : float
        [s] without a vehicle heartbeat after which the link is stale (default 0.5).
    heartbeat_rate_hz : float
        Rate of our own heartbeat.
    telemetry_rate_hz : float
        LOCAL_POSITION_NED and ATTITUDE rate asked for on connect (see :meth:`request_streams`).
    source_system, source_component : int
        Our address (default 1, 191 = MAV_COMP_ID_ONBOARD_COMPUTER).
    stamp_clock : callable
        Clock [s] for telemetry stamps (the node's clock).
    log, clock, poll_s
        As :class:`MavlinkEndpoint`.
    """

    def __init__(self, url, *, target_system=1, target_component=1, autopilot='px4',
                 signing_key=None, heartbeat_timeout=HEARTBEAT_TIMEOUT_S, heartbeat_rate_hz=10.0,
                 telemetry_rate_hz=50.0, source_system=1, source_component=191,
                 stamp_clock=time.time, log=None, clock=time.monotonic, poll_s=0.01):
        if autopilot not in AUTOPILOTS:
            raise ParameterError(f'autopilot: expected one of {", ".join(AUTOPILOTS)}, got {autopilot!r}')
        mu = mavutil()
        super().__init__(url, source_system=source_system, source_component=source_component,
                         mav_type=mu.mavlink.MAV_TYPE_ONBOARD_CONTROLLER,
                         autopilot=mu.mavlink.MAV_AUTOPILOT_INVALID,
                         heartbeat_rate_hz=heartbeat_rate_hz, signing_key=signing_key, log=log,
                         poll_s=poll_s, clock=clock)
        self.target_system, self.target_component = target_system, target_component
        self.autopilot = autopilot
        self.heartbeat_timeout = heartbeat_timeout
        self.telemetry_rate_hz = telemetry_rate_hz
        self.stamp_clock = stamp_clock
        self.sync = ClockSync()
        self.telemetry = None              # Telemetry, replaced whole (atomic for readers)
        self.last_heartbeat = None         # monotonic receipt time
        self.armed = False
        self.custom_mode = None
        self.stale = True                  # the watchdog's view; is_stale() is the exact test
        self.stale_events = []             # (monotonic time, 'lost' | 'back')
        self.acks = {}                     # command id -> result
        self._attitude = (np.zeros(3), np.zeros(3))
        self._battery = float('nan')
        self._heard = threading.Event()

    # -- state -------------------------------------------------------------------------------
    def is_stale(self, now=None):
        """True until a heartbeat arrives and whenever the last one is older than the timeout."""
        now = self.clock() if now is None else now
        return self.last_heartbeat is None or now - self.last_heartbeat > self.heartbeat_timeout

    def wait_heartbeat(self, timeout):
        """Block until the first vehicle heartbeat (True) or ``timeout`` seconds (False)."""
        return self._heard.wait(timeout)

    @property
    def in_offboard(self):
        """The vehicle's heartbeat reports OFFBOARD (PX4) or GUIDED (ArduPilot)."""
        if self.custom_mode is None:
            return False
        if self.autopilot == 'px4':
            return (self.custom_mode >> 16) & 0xFF == _PX4_CUSTOM_MAIN_MODE_OFFBOARD
        return self.custom_mode == _ARDUCOPTER_GUIDED

    # -- requests ----------------------------------------------------------------------------
    def _command(self, command, *params):
        p = list(params) + [0.0] * (7 - len(params))
        ts, tc = self.target_system, self.target_component
        self.post(lambda mav: mav.command_long_send(ts, tc, command, 0, *p))

    def request_arm(self, arm=True):
        """MAV_CMD_COMPONENT_ARM_DISARM."""
        self._command(self.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0 if arm else 0.0)

    def force_disarm(self):
        """Emergency stop: MAV_CMD_COMPONENT_ARM_DISARM with param1 0 and param2 21196, the
        magic number with which PX4 and ArduPilot disarm at once, also in flight."""
        self._command(self.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0.0, FORCE_DISARM)

    def request_offboard(self):
        """MAV_CMD_DO_SET_MODE to OFFBOARD (PX4) or GUIDED (ArduPilot copter)."""
        mode = _PX4_CUSTOM_MAIN_MODE_OFFBOARD if self.autopilot == 'px4' else _ARDUCOPTER_GUIDED
        self._command(self.mavlink.MAV_CMD_DO_SET_MODE,
                      float(self.mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float(mode))

    def request_interval(self, msg_id, rate_hz):
        """MAV_CMD_SET_MESSAGE_INTERVAL: message ``msg_id`` every ``1 / rate_hz`` s (param2 in us)."""
        self._command(self.mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, float(msg_id), 1e6 / rate_hz)

    def request_streams(self):
        """Sent on every link-up: HEARTBEAT (message id 0) five times per ``heartbeat_timeout``
        (10 Hz for 0.5 s; PX4 and ArduPilot default to 1 Hz, which would trip the failsafe), and
        LOCAL_POSITION_NED and ATTITUDE at ``telemetry_rate_hz``."""
        ml = self.mavlink
        self.request_interval(ml.MAVLINK_MSG_ID_HEARTBEAT, 5.0 / self.heartbeat_timeout)
        for msg_id in (ml.MAVLINK_MSG_ID_LOCAL_POSITION_NED, ml.MAVLINK_MSG_ID_ATTITUDE):
            self.request_interval(msg_id, self.telemetry_rate_hz)

    def send_setpoint(self, position, velocity, acceleration, yaw=np.pi / 2, t=None):
        """Queue one SET_POSITION_TARGET_LOCAL_NED.

        Parameters
        ----------
        position, velocity, acceleration : array_like (3,)
            [m], [m/s], [m/s^2] in ENU; sent as NED.
        yaw : float
            Heading [rad] in ENU (pi/2 = north, NED yaw 0).
        t : float or None
            Time [s, ``clock``] the setpoint holds at, sent as its ``time_boot_ms`` (our boot
            time); None: now.
        """
        p, v, a = (frames.ned_from_enu(np.asarray(x, dtype=float)) for x in
                   (position, velocity, acceleration))
        yaw_ned = float(frames.wrap_angle(np.pi / 2 - yaw))
        ts, tc = self.target_system, self.target_component
        t = self.clock() if t is None else t
        boot_ms = int((t - self.t_start) * 1000) & 0xFFFFFFFF
        frame = self.mavlink.MAV_FRAME_LOCAL_NED

        def send(mav):
            mav.set_position_target_local_ned_send(boot_ms, ts, tc, frame, PVA_TYPE_MASK,
                                                   *p, *v, *a, yaw_ned, 0.0)
            self.counts['setpoints'] += 1
        self.post(send)

    # -- receiving ---------------------------------------------------------------------------
    def _from_vehicle(self, msg):
        return msg.get_srcSystem() == self.target_system and (
            self.target_component == 0 or msg.get_srcComponent() == self.target_component)

    def handle(self, msg, t):
        if not self._from_vehicle(msg):
            self.counts['other_sources'] += 1
            return
        kind = msg.get_type()
        if kind == 'HEARTBEAT':
            if msg.type == self.mavlink.MAV_TYPE_GCS:
                return
            # a gap the watchdog thread did not get to see (a loaded host: the beat that ends
            # it may be read before the next tick) is still a loss, logged and counted
            self.tick(t)
            self.last_heartbeat = t
            self.armed = bool(msg.base_mode & self.mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
            self.custom_mode = msg.custom_mode
            self.counts['vehicle_heartbeats'] += 1
            if self.stale:
                self.stale = False
                self.stale_events.append((t, 'back'))
                self.log.info(f'vehicle {self.target_system} heartbeat on {self.url}: link up')
                self.request_streams()          # (again: a rebooted vehicle forgets intervals)
            self._heard.set()
        elif kind == 'LOCAL_POSITION_NED':
            att, rates = self._attitude
            seq = self.telemetry.seq + 1 if self.telemetry is not None else 1
            stamp = self.sync.stamp(msg.time_boot_ms / 1000.0, self.stamp_clock())
            self.telemetry = Telemetry(
                stamp, frames.enu_from_ned([msg.x, msg.y, msg.z]),
                frames.enu_from_ned([msg.vx, msg.vy, msg.vz]), att, rates, self._battery, seq)
        elif kind == 'ATTITUDE':
            self._attitude = (np.array(frames.euler_enu_flu_from_ned_frd(msg.roll, msg.pitch, msg.yaw)),
                              frames.flu_from_frd([msg.rollspeed, msg.pitchspeed, msg.yawspeed]))
        elif kind == 'SYS_STATUS':
            self._battery = msg.voltage_battery / 1000.0 if msg.voltage_battery != 0xFFFF else float('nan')
        elif kind == 'COMMAND_ACK':
            self.acks[msg.command] = msg.result
            if (msg.command == self.mavlink.MAV_CMD_SET_MESSAGE_INTERVAL
                    and msg.result != self.mavlink.MAV_RESULT_ACCEPTED):
                self.warn_once('interval', f'vehicle {self.target_system} refused '
                               f'SET_MESSAGE_INTERVAL (MAV_RESULT {msg.result}): if its HEARTBEAT '
                               f'stays slower than heartbeat_timeout ({self.heartbeat_timeout} s) '
                               'the state goes stale between beats; raise heartbeat_timeout')

    def tick(self, t):
        if not self.stale and self.is_stale(t):
            self.stale = True
            self.stale_events.append((t, 'lost'))
            self.warn(f'vehicle {self.target_system} heartbeat lost on {self.url} '
                      f'(none for {t - self.last_heartbeat:.2f} s > {self.heartbeat_timeout} s): '
                      'state marked stale (if this repeats every second, the autopilot ignores '
                      'SET_MESSAGE_INTERVAL for HEARTBEAT: raise heartbeat_timeout above its period)')
