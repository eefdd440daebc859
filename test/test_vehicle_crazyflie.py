"""Crazyflie link without hardware: cflib's own Crazyflie and Commander over a fake CRTP driver."""
import queue
import struct

import numpy as np
import pytest

from cflib.crazyflie import Crazyflie
from cflib.crazyflie.commander import TYPE_FULL_STATE
from cflib.crtp.crtpdriver import CRTPDriver
from cflib.crtp.crtpstack import CRTPPort
from cflib.utils.encoding import decompress_quaternion

from zeppelin_swarm.vehicles.crazyflie_link import (INT16_MM_LIMIT, LOG_VARIABLES, CrazyflieLink,
                                                    is_crazyflie_uri)
from zeppelin_swarm.vehicles.frames import euler_from_quat

URI = 'radio://0/80/2M/E7E7E7E701'


class FakeDriver(CRTPDriver):
    """A CRTP driver that records what cflib sends and never answers."""

    def __init__(self):
        super().__init__()
        self.needs_resending = False
        self.sent = []
        self._rx = queue.Queue()

    def send_packet(self, pk):
        self.sent.append((pk.port, bytes(pk.data)))

    def receive_packet(self, wait=0):
        try:
            return self._rx.get(timeout=min(wait, 0.05) if wait else 0.0001)
        except queue.Empty:
            return None

    def close(self):
        pass


@pytest.fixture
def rig():
    now = [0.0]
    driver = FakeDriver()
    cf = Crazyflie(link=driver)
    link = CrazyflieLink(URI, crazyflie=cf, clock=lambda: now[0], stamp_clock=lambda: 1000.0 + now[0])
    link.start()
    cf.connected.call(URI)             # what cflib calls once the TOCs are in
    yield link, driver, now
    link.close()


def full_state_packets(driver):
    out = []
    for port, data in driver.sent:
        if port == CRTPPort.COMMANDER_GENERIC and data[0] == TYPE_FULL_STATE:
            out.append(struct.unpack('<BhhhhhhhhhIhhh', data))
    return out


def test_uri_kinds():
    assert is_crazyflie_uri(URI) and is_crazyflie_uri('usb://0')
    assert not is_crazyflie_uri('udpin:127.0.0.1:14540')


def test_full_state_setpoints_carry_position_velocity_acceleration_and_yaw(rig):
    link, driver, _ = rig
    rng = np.random.default_rng(5)
    sent = []
    for _ in range(100):                      # one second of setpoints at 100 Hz
        p, v, a = rng.uniform(-3, 3, size=(3, 3))
        yaw = rng.uniform(-np.pi, np.pi)
        link.send_setpoint(p, v, a, yaw)
        sent.append((p, v, a, yaw))
    packets = full_state_packets(driver)
    assert len(packets) == len(sent) == link.counts['setpoints']
    for (p, v, a, yaw), pk in zip(sent, packets):
        mm = np.array(pk[1:10], dtype=float) / 1000.0
        np.testing.assert_allclose(mm, np.concatenate([p, v, a]), atol=1e-3)   # int16 mm
        x, y, z, w = decompress_quaternion(pk[10])
        _, _, yaw_back = euler_from_quat([w, x, y, z])
        assert abs(np.angle(np.exp(1j * (yaw_back - yaw)))) < 5e-3   # compressed quaternion
        assert pk[11:] == (0, 0, 0)                                  # no body rates


def test_out_of_range_setpoints_are_clipped_not_wrapped(rig):
    link, driver, _ = rig
    link.send_setpoint([40.0, -50.0, 1.0], [0, 0, 0], [0, 0, 0])
    (pk,) = full_state_packets(driver)
    assert pk[1:4] == (int(INT16_MM_LIMIT * 1000), -int(INT16_MM_LIMIT * 1000), 1000)
    assert link.counts['clipped'] == 1


@pytest.mark.parametrize('rate_hz, period_ms', [(100.0, 10), (50.0, 20), (30.0, 30), (500.0, 10)])
def test_log_period_follows_the_rate_in_10_ms_steps(rate_hz, period_ms):
    conf = CrazyflieLink(URI, log_rate_hz=rate_hz).make_log_config()
    assert conf.period_in_ms == period_ms and conf.period == period_ms // 10
    assert [v.name for v in conf.variables] == list(LOG_VARIABLES)


def test_log_samples_become_telemetry_and_silence_makes_the_link_stale(rig):
    link, _, now = rig
    assert link.is_stale()                         # connected but no sample yet
    conf = link.make_log_config()                  # cflib's LogConfig calls back as the radio does
    for k in range(50):
        now[0] = 0.01 * k
        data = dict(zip(LOG_VARIABLES, [1.0, 2.0, 0.5 + 0.01 * k, 0.0, 0.0, 1.0]))
        conf.data_received_cb.call(10 * k, data, conf)
    t = link.telemetry
    np.testing.assert_allclose(t.position, [1.0, 2.0, 0.99])
    np.testing.assert_allclose(t.velocity, [0.0, 0.0, 1.0])
    assert t.seq == 50 and abs(t.stamp - (1000.0 + 0.49)) < 1e-9
    assert not link.is_stale(0.49 + 0.5) and link.is_stale(0.49 + 0.5001)
    conf.data_received_cb.call(500, {'stateEstimate.x': 'nan'}, conf)     # malformed: dropped
    assert link.counts['bad_log'] == 1 and link.telemetry.seq == 50
    link._cf.connection_lost.call(URI, 'radio gone')
    assert link.is_stale(0.5) and link.counts['link_lost'] == 1
