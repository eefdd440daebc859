"""MAVLink link and stand-in vehicle over UDP loopback (threads in this process).

Ports 47100-47199 belong to this file.
"""
import socket
import time

import numpy as np
import pytest

from procs import report_figures
from zeppelin_swarm.errors import ParameterError
from zeppelin_swarm.vehicles.actuator import SetpointGenerator
from zeppelin_swarm.vehicles.mavlink_link import (ClockSync, Engager, MavlinkLink,
                                                  load_signing_key, mavutil)
from zeppelin_swarm.vehicles.standin_vehicle import StandinVehicle, TrackingDynamics

KEY = bytes(range(32))
OTHER_KEY = bytes(range(1, 33))


def wait_for(predicate, timeout=5.0, step=0.01):
    """Poll ``predicate`` until true (readiness by observation, never a fixed sleep)."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(step)
    return bool(predicate())


@pytest.fixture
def pair(request):
    """A link listening on a port and a stand-in vehicle sending to it; both closed after."""
    made = []

    def make(port, link_key=None, vehicle_key=None, autopilot='px4', **vehicle_kw):
        link = MavlinkLink(f'udpin:127.0.0.1:{port}', signing_key=link_key, autopilot=autopilot)
        vehicle = StandinVehicle(f'udpout:127.0.0.1:{port}', p0=[1.0, 2.0, 3.0],
                                 signing_key=vehicle_key, autopilot=autopilot, **vehicle_kw)
        made.extend([link, vehicle])
        return link.start(), vehicle.start()
    yield make
    for endpoint in made:
        endpoint.close()


def stream(link, seconds, p=(1.0, 2.0, 3.0), v=(0, 0, 0), a=(0, 0, 0), until=None):
    end = time.monotonic() + seconds
    while time.monotonic() < end and not (until and until()):
        link.send_setpoint(p, v, a)
        time.sleep(0.01)


# -- actuator model of (2) ---------------------------------------------------------------------
def test_setpoint_generator_respects_both_saturations_and_integrates_the_references():
    rng = np.random.default_rng(0)
    dt, p_lim, r_lim = 0.01, 1.5, 2.0
    gen = SetpointGenerator(3, dt, p_lim, r_lim)
    gen.reset([0.0, 0.0, 1.0], [0.0, 0.0, 0.0])
    s_prev, (_, v_prev, a_prev) = gen.s.copy(), gen.setpoint()
    for _ in range(2000):
        u = rng.normal(scale=5.0, size=3)
        p, v, a = gen.step(u)
        assert np.all(np.abs(a) <= p_lim + 1e-12)                       # sigma_p
        assert np.all(np.abs(gen.s - s_prev) <= r_lim * dt + 1e-12)     # sigma_r
        inside = (np.abs(gen.s) < p_lim) & (np.abs(s_prev) < p_lim)
        # v' = sigma_p(s), with s ramping linearly over the step: trapezoid rule is exact.
        np.testing.assert_allclose((v - v_prev)[inside], (0.5 * dt * (a + a_prev))[inside],
                                   atol=1e-12)
        s_prev, v_prev, a_prev = gen.s.copy(), v, a
    assert np.any(np.abs(gen.s) > p_lim)          # the position limit was exercised


# -- pure pieces --------------------------------------------------------------------------------
def test_engager_streams_before_offboard_then_arms_and_retries():
    e = Engager(offboard=True, arm=True, prestream_s=1.0, retry_s=1.0)
    assert e.step(0.0, streaming_for=0.5, in_mode=False, armed=False, stale=False) == []
    assert e.step(1.0, 1.0, False, False, False) == ['mode']
    assert e.step(1.5, 1.5, False, False, False) == []                 # waits for the retry
    assert e.step(2.0, 2.0, False, False, False) == ['mode']
    assert e.step(2.1, 2.1, True, False, False) == ['arm']
    assert e.step(2.2, 2.2, True, True, False) == []
    assert e.step(9.0, 9.0, False, True, True) == []                   # stale: ask nothing
    assert e.step(9.5, 9.5, False, True, False) == ['mode']            # dropped out: ask again


def test_clock_sync_stamps_within_the_smallest_latency():
    rng = np.random.default_rng(4)
    sync, offset, base_latency = ClockSync(), 1000.0, 0.002
    errors = []
    for k in range(500):
        boot = 0.02 * k
        latency = base_latency + rng.exponential(0.003)
        errors.append(sync.stamp(boot, boot + offset + latency) - (boot + offset))
    errors = np.array(errors[50:])
    assert np.all(errors >= -1e-9) and np.all(errors <= base_latency + 0.003)
    # A reboot (boot time back to 0) re-anchors at once.
    assert abs(sync.stamp(0.0, 5000.0 + base_latency) - 5000.0) <= base_latency + 1e-9


def test_stale_is_decided_by_the_half_second_timeout():
    """Deterministic: a fake clock fed to the watchdog; stale exactly when older than 0.5 s."""
    now = [100.0]
    link = MavlinkLink('udpin:127.0.0.1:47199', clock=lambda: now[0])
    link.mavlink = mavutil().mavlink
    hb = link.mavlink.MAVLink_heartbeat_message(2, 12, 0, 0, 4, 3)
    hb._header = type('H', (), {'srcSystem': 1, 'srcComponent': 1})()
    link.handle(hb, now[0])
    assert not link.is_stale() and not link.stale
    for dt, stale in ((0.3, False), (0.5, False), (0.5001, True), (3.0, True)):
        assert link.is_stale(100.0 + dt) is stale
    now[0] = 100.49
    link.tick(now[0])
    assert not link.stale
    now[0] = 100.51
    link.tick(now[0])
    assert link.stale and link.stale_events[-1] == (100.51, 'lost')
    link.handle(hb, 100.6)
    assert not link.stale and link.stale_events[-1] == (100.6, 'back')


def test_a_heartbeat_gap_no_watchdog_tick_saw_is_still_a_loss():
    """On a loaded host the beat that ends a gap may be read before the watchdog's next tick:
    the gap is still logged and counted as a loss (then the link is back)."""
    link = MavlinkLink('udpin:127.0.0.1:47199', clock=lambda: 0.0)
    link.mavlink = mavutil().mavlink
    hb = link.mavlink.MAVLink_heartbeat_message(2, 12, 0, 0, 4, 3)
    hb._header = type('H', (), {'srcSystem': 1, 'srcComponent': 1})()
    link.handle(hb, 100.0)
    link.handle(hb, 100.4)                    # within the timeout: nothing
    assert link.stale_events == [(100.0, 'back')]
    link.handle(hb, 101.0)                    # 0.6 s without a beat, no tick in between
    assert link.stale_events[1:] == [(101.0, 'lost'), (101.0, 'back')] and not link.stale


def test_tracking_dynamics_error_vanishes_on_a_consistent_setpoint_stream():
    dt = 1 / 400
    dyn = TrackingDynamics([0.3, -0.2, 1.0], [0, 0, 0], dt)
    errs = []
    for k in range(4000):
        t = k * dt
        p = np.array([np.sin(t), np.cos(t), 1.0])
        v = np.array([np.cos(t), -np.sin(t), 0.0])
        a = np.array([-np.sin(t), -np.cos(t), 0.0])
        dyn.step(p, v, a)
        errs.append(np.linalg.norm(dyn.p - np.array([np.sin(t + dt), np.cos(t + dt), 1.0])))
    assert errs[-1] < 1e-3 * errs[0]


def test_signing_key_file_forms(tmp_path):
    hexfile = tmp_path / 'k.hex'
    hexfile.write_text(KEY.hex() + '\n')
    assert load_signing_key(hexfile) == KEY
    phrase = tmp_path / 'k.txt'
    phrase.write_text('correct horse battery staple')
    assert len(load_signing_key(phrase)) == 32 and load_signing_key(phrase) != KEY
    with pytest.raises(ParameterError, match='signing_key_file'):
        load_signing_key(tmp_path / 'missing')


@pytest.mark.parametrize('url, says', [
    ('serial::921600', 'expected serial:DEVICE:BAUD'),          # no device
    ('serial:/dev/ttyACM0', 'expected serial:DEVICE:BAUD'),     # no baud rate
    ('serial:/dev/zeppelin-no-such-tty:921600', 'cannot open'),
])
def test_bridge_with_a_bad_serial_link_exits_2_with_one_line(url, says):
    import subprocess
    import sys
    from procs import ROOT, node_env
    out = subprocess.run([sys.executable, '-m', 'zeppelin_swarm.nodes.bridge', '--ros-args',
                          '-p', f'link:={url}'], cwd=ROOT, env=node_env(58), capture_output=True,
                         text=True, timeout=120, stdin=subprocess.DEVNULL)
    lines = out.stderr.strip().splitlines()
    assert out.returncode == 2 and len(lines) == 1, out.stderr
    assert says in lines[0] and 'link' in lines[0] and 'Traceback' not in out.stderr


def test_bad_url_is_a_parameter_error():
    with pytest.raises(ParameterError, match='link'):
        MavlinkLink('http://nowhere').start()


class FakeLink:
    """The link attributes BridgeLoop reads: an engaged vehicle at rest, setpoints recorded."""
    armed = in_offboard = True

    def __init__(self):
        from zeppelin_swarm.vehicles.mavlink_link import Telemetry
        self.telemetry = Telemetry(0.0, np.zeros(3), np.zeros(3), seq=1)
        self.sent = []

    def is_stale(self, now):
        return False

    def send_setpoint(self, p, v, a, yaw, t):
        self.sent.append((t, np.array(p), np.array(v), np.array(a)))


def test_bridge_references_run_in_real_time_whatever_the_tick_pattern():
    """Late, bunched and early ticks advance the references by the clock, in whole periods:
    after the same time they equal those of a bridge ticking exactly every period; a stall
    beyond MOTION_CATCH_UP_S is skipped, not replayed."""
    from zeppelin_swarm.core.latency import MOTION_CATCH_UP_S
    from zeppelin_swarm.vehicles.bridge_loop import BridgeConfig, BridgeLoop
    cfg = BridgeConfig(axes=1, dt=0.01, p=2.0, r=1.0, command_timeout=10.0)
    rng = np.random.default_rng(3)
    ragged = np.cumsum(rng.choice([0.004, 0.01, 0.01, 0.03, 0.07], size=200))
    ragged = ragged[ragged < 1.5]
    steady = np.arange(1, 151) * 0.01
    finals = []
    for times in (steady, ragged):
        loop = BridgeLoop(cfg, FakeLink())
        loop.step(0.0)                               # first tick: anchored at rest
        loop.command([0.6], 0.0)
        for t in times:
            loop.step(t)
        loop.step(1.5)
        finals.append((loop.gen.x.copy(), loop.gen.s.copy(), loop.t_ref))
        # each setpoint is stamped with the time its references hold at: |delta a| <= r delta t
        t_sp, a_sp = (np.array([e[k] for e in loop.link.sent]) for k in (0, 3))
        assert np.all(np.abs(np.diff(a_sp[:, 0])) <= cfg.r * np.diff(t_sp) + 1e-12)
    (x_a, s_a, t_a), (x_b, s_b, t_b) = finals
    assert t_a == pytest.approx(1.5) and t_b == pytest.approx(1.5)
    np.testing.assert_allclose(s_b, s_a, atol=1e-12)
    np.testing.assert_allclose(s_a, [0.6 * 1.5], atol=1e-9)      # s' = u for 1.5 s
    np.testing.assert_allclose(x_b, x_a, atol=1e-12)
    s_before = loop.gen.s.copy()
    loop.step(1.5 + MOTION_CATCH_UP_S + 0.2)         # a stall: one step, counted
    assert loop.skipped == 1 and loop.gen.s[0] - s_before[0] == pytest.approx(0.6 * cfg.dt)


# -- over UDP loopback --------------------------------------------------------------------------
def test_telemetry_frames_arming_offboard_and_tracking(pair):
    link, vehicle = pair(47101)
    assert link.wait_heartbeat(5.0)
    assert wait_for(lambda: link.telemetry is not None)
    np.testing.assert_allclose(link.telemetry.position, [1.0, 2.0, 3.0], atol=1e-6)  # ENU back
    # PX4 refuses OFFBOARD without a setpoint stream.
    link.request_offboard()
    assert wait_for(lambda: 176 in link.acks)
    assert link.acks[176] == link.mavlink.MAV_RESULT_DENIED and not link.in_offboard
    stream(link, 0.3)
    link.request_offboard()
    stream(link, 3.0, until=lambda: link.in_offboard)
    assert link.in_offboard
    link.request_arm()
    stream(link, 3.0, until=lambda: link.armed)
    assert link.armed
    stream(link, 1.5, p=(1.0, 2.5, 3.5))                  # 0.5 m north and up, in ENU
    np.testing.assert_allclose(link.telemetry.position, [1.0, 2.5, 3.5], atol=0.02)
    np.testing.assert_allclose(vehicle.dynamics.p, [1.0, 2.5, 3.5], atol=0.02)
    # Setpoints stop: after 0.5 s the vehicle holds and (PX4) leaves OFFBOARD.
    assert wait_for(lambda: vehicle.holding and not link.in_offboard, timeout=3.0)
    held = vehicle.dynamics.p.copy()
    assert wait_for(lambda: link.telemetry.seq > 0, 1.0)
    np.testing.assert_allclose(vehicle.dynamics.p, held, atol=0.01)


def test_standin_streams_at_the_intervals_asked_for():
    """The stand-in's telemetry scheduler on a simulated clock (400 Hz physics steps): after
    SET_MESSAGE_INTERVAL asks for LOCAL_POSITION_NED and ATTITUDE every 20 ms, 2 s carry 100 of
    each and 2 SYS_STATUS (its 1 s default); after a 0.3 s stall one of each goes out, not the
    15 position samples that fell due meanwhile (no burst), and the 20 ms grid goes on from
    there."""
    vehicle = StandinVehicle('udpout:127.0.0.1:47198', rate_hz=20.0)
    ml = vehicle.mavlink = mavutil().mavlink
    pos, att, sys_status = (ml.MAVLINK_MSG_ID_LOCAL_POSITION_NED, ml.MAVLINK_MSG_ID_ATTITUDE,
                            ml.MAVLINK_MSG_ID_SYS_STATUS)
    for msg_id in (pos, att):
        assert vehicle.set_interval(msg_id, 20000) == ml.MAV_RESULT_ACCEPTED
    sent = []
    vehicle._send_stream = lambda msg_id, now: sent.append((now, msg_id))
    period, due = 1.0 / vehicle.physics_hz, {}
    for k in range(800):                                  # 2 s of physics steps
        vehicle._send_due(k * period, due, period)
    kinds = [m for _, m in sent]
    assert (kinds.count(pos), kinds.count(att), kinds.count(sys_status)) == (100, 100, 2)
    sent.clear()
    t_back = 800 * period + 0.3                           # the physics thread stalled 0.3 s
    vehicle._send_due(t_back, due, period)
    assert sorted(m for _, m in sent) == sorted([pos, att, sys_status])
    for k in range(1, 81):                                # 0.2 s more: 10 of each
        vehicle._send_due(t_back + k * period, due, period)
    stamps = np.array([t for t, m in sent if m == pos])
    assert stamps.size == 11
    np.testing.assert_allclose(np.diff(stamps), 0.02, atol=0.5 * period)


def test_link_asks_for_fast_streams_on_connect_and_the_standin_honours_them(pair):
    """On link-up the link sends MAV_CMD_SET_MESSAGE_INTERVAL for HEARTBEAT (id 0, 10 Hz: five
    per 0.5 s timeout) and LOCAL_POSITION_NED / ATTITUDE (50 Hz); the stand-in, started at 20 Hz
    for everything, answers ACCEPTED and changes its intervals (what it then sends at those
    intervals: test_standin_streams_at_the_intervals_asked_for, on a simulated clock). The
    position samples per heartbeat over the wire (about 50 / 10 = 5; an ignored request leaves
    20 / 20 = 1) are reported, not asserted: threads starved by the host's load shift them."""
    link, vehicle = pair(47103, rate_hz=20.0)
    assert link.wait_heartbeat(5.0)
    ml = link.mavlink
    cmd = ml.MAV_CMD_SET_MESSAGE_INTERVAL
    assert wait_for(lambda: vehicle.counts[f'command_{cmd}'] >= 3 and cmd in link.acks)
    assert link.acks[cmd] == ml.MAV_RESULT_ACCEPTED
    assert vehicle.heartbeat_period == pytest.approx(0.1)
    assert vehicle.intervals[ml.MAVLINK_MSG_ID_LOCAL_POSITION_NED] == pytest.approx(0.02)
    assert vehicle.intervals[ml.MAVLINK_MSG_ID_ATTITUDE] == pytest.approx(0.02)
    assert wait_for(lambda: link.telemetry is not None)
    h0, p0 = link.counts['vehicle_heartbeats'], link.telemetry.seq
    assert wait_for(lambda: link.counts['vehicle_heartbeats'] - h0 >= 20, timeout=15.0)
    ratio = (link.telemetry.seq - p0) / (link.counts['vehicle_heartbeats'] - h0)
    report_figures('test_vehicle_mavlink: position samples per heartbeat (about 5)',
                   ratio=round(ratio, 3))
    # A message the stand-in does not stream: UNSUPPORTED, over the wire.
    link.request_interval(ml.MAVLINK_MSG_ID_STATUSTEXT, 10.0)
    assert wait_for(lambda: link.acks[cmd] == ml.MAV_RESULT_UNSUPPORTED)
    # 0 restores the default, -1 disables a stream but never the heartbeat.
    pos = ml.MAVLINK_MSG_ID_LOCAL_POSITION_NED
    assert vehicle.set_interval(pos, 0) == ml.MAV_RESULT_ACCEPTED
    assert vehicle.intervals[pos] == pytest.approx(0.05)
    assert vehicle.set_interval(pos, -1) == ml.MAV_RESULT_ACCEPTED and vehicle.intervals[pos] is None
    assert vehicle.set_interval(ml.MAVLINK_MSG_ID_HEARTBEAT, -1) == ml.MAV_RESULT_DENIED
    assert vehicle.heartbeat_period == pytest.approx(0.1)


def test_heartbeat_loss_marks_stale_and_recovers(pair):
    link, vehicle = pair(47102)
    assert link.wait_heartbeat(5.0) and wait_for(lambda: not link.stale)
    vehicle.send_heartbeats = False
    assert wait_for(lambda: link.stale, timeout=3.0)
    t_lost = link.stale_events[-1][0]
    assert link.stale_events[-1][1] == 'lost' and t_lost - link.last_heartbeat > 0.5
    assert link.is_stale()
    vehicle.send_heartbeats = True
    assert wait_for(lambda: not link.stale, timeout=3.0)
    assert [e for _, e in link.stale_events][-2:] == ['lost', 'back']


@pytest.mark.parametrize('link_key, vehicle_key, accepted', [
    (KEY, KEY, True),            # right key
    (KEY, None, False),          # vehicle does not sign: rejected as unsigned
    (KEY, OTHER_KEY, False),     # wrong key: rejected as badly signed
])
def test_signing(pair, link_key, vehicle_key, accepted):
    port = {True: 47111, False: 47112 if vehicle_key is None else 47113}[accepted]
    link, vehicle = pair(port, link_key=link_key, vehicle_key=vehicle_key)
    if accepted:
        assert link.wait_heartbeat(5.0) and wait_for(lambda: link.telemetry is not None)
        assert link.counts['rejected_unsigned'] == link.counts['rejected_bad_signature'] == 0
        # ...and the vehicle accepts the link's signed setpoints.
        stream(link, 2.0, until=lambda: vehicle.counts['setpoints'] > 5)
        assert vehicle.counts['setpoints'] > 5
    else:
        key = 'rejected_unsigned' if vehicle_key is None else 'rejected_bad_signature'
        assert wait_for(lambda: link.counts[key] >= 20, timeout=5.0)
        assert link.telemetry is None and link.last_heartbeat is None and link.is_stale()


def test_signing_vehicle_rejects_an_unsigned_link(pair):
    link, vehicle = pair(47114, link_key=None, vehicle_key=KEY)
    # The link hears nothing valid (signed frames pass an unsigning receiver), so send blind.
    assert wait_for(lambda: link.counts['received'] > 0, timeout=5.0)
    stream(link, 1.0)
    assert vehicle.counts['setpoints'] == 0 and vehicle.counts['rejected_unsigned'] > 10


def test_fuzzed_byte_stream_never_breaks_the_link(pair):
    link, vehicle = pair(47120)
    assert link.wait_heartbeat(5.0) and wait_for(lambda: link.telemetry is not None)
    rng = np.random.default_rng(12345)
    mav = mavutil().mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    good = mav.local_position_ned_encode(0, 9.0, 9.0, 9.0, 0, 0, 0).pack(mav)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        for k in range(3000):
            kind = k % 3
            if kind == 0:                                    # pure noise
                data = rng.integers(0, 256, size=rng.integers(1, 300), dtype=np.uint8).tobytes()
            elif kind == 1:                                  # a real frame with bit flips
                buf = bytearray(good)
                for i in rng.integers(0, len(buf), size=rng.integers(1, 4)):
                    buf[i] ^= 1 << int(rng.integers(0, 8))
                data = bytes(buf)
            else:                                            # MAVLink 2 magic then noise
                data = b'\xfd' + rng.integers(0, 256, size=rng.integers(1, 60),
                                               dtype=np.uint8).tobytes()
            sock.sendto(data, ('127.0.0.1', 47120))
    finally:
        sock.close()
    seq = link.telemetry.seq
    assert wait_for(lambda: link.telemetry.seq > seq + 10, timeout=5.0)
    assert link.alive and not link.is_stale()
    assert link.counts['bad_data'] > 100
    # None of the corrupted frames was taken for telemetry (CRC or prefix rejected them).
    assert np.linalg.norm(link.telemetry.position - [1.0, 2.0, 3.0]) < 0.01


def test_a_bridge_without_commands_flies_the_failsafe_brake_and_reports_stale():
    """BridgeLoop with a mission's failsafe (CommandLossBrake at the leader's limits, as the
    plant): no stale report before the first command or while commands come; once they stop
    the setpoints brake to rest within the leader's limits from ``command_hold`` (the failsafe's ``hold``) on (the last
    jerk is not flown on), continuous with the commanded ones, and the state is stale from
    ``command_timeout`` until a command comes again, when the command drives the references
    from where the brake left them."""
    from zeppelin_swarm.agent.ops import CommandLossBrake
    from zeppelin_swarm.vehicles.bridge_loop import BridgeConfig, BridgeLoop
    limits = (0.6, 0.35, 0.22)
    cfg = BridgeConfig(axes=2, dt=0.01, p=2.0, r=1.0, command_timeout=0.5)
    loop = BridgeLoop(cfg, FakeLink(), CommandLossBrake(limits, 2))
    t = 0.0
    assert not loop.step(t).stale                 # anchored, never commanded: no failsafe
    for _ in range(100):
        t += 0.01
        assert not loop.step(t).stale
    rng = np.random.default_rng(7)
    for k in range(200):                          # 2 s of commands: the vehicle speeds up
        t += 0.01
        if k % 10 == 0:
            loop.command(rng.uniform([0.1, -0.3], [0.3, -0.1]), t)
        assert not loop.step(t).stale
    t_last = loop.t_command
    speed = np.abs(loop.gen.x[2:]).copy()
    assert speed.min() > 0.05
    sent_before = len(loop.link.sent)
    stale = []
    for _ in range(1200):                         # 12 s without a command
        t += 0.01
        stale.append(loop.step(t).stale)
    stale = np.array(stale)
    t_stale = 0.01 * (np.argmax(stale) + 1)
    assert t_last + cfg.command_timeout <= t - 12.0 + t_stale <= t_last + cfg.command_timeout + 0.02
    assert stale[np.argmax(stale):].all()         # stale until commands come again
    ts, p, v, a = (np.array([e[k] for e in loop.link.sent[sent_before:]]) for k in range(4))
    v, a = v[:, :2], a[:, :2]
    assert np.abs(v).max() <= max(limits[0], speed.max()) + 1e-9
    # the brake from command_hold on, not the last jerk flown on until the timeout
    braking = ts >= t_last + loop.failsafe.hold + 2 * cfg.dt
    assert np.abs(a[braking]).max() <= limits[1] + 1e-9
    jerk = np.diff(a[braking], axis=0) / np.diff(ts[braking])[:, None]
    assert np.abs(jerk).max() <= limits[2] * (1 + 1e-6) + 1e-9
    assert np.all(v[-1] == 0) and np.all(a[-1] == 0)          # at rest
    rest = p[-1, :2].copy()
    loop.command([0.2, 0.0], t)                   # commands again: not stale, flown from rest
    t += 0.01
    st = loop.step(t)
    assert not st.stale and not loop.failsafe.active
    assert np.linalg.norm(loop.link.sent[-1][1][:2] - rest) < 1e-3
