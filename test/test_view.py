"""``zeppelin-swarm view`` as a process against a stand-in swarm on DDS (FakeSwarm of the bench:
4 agents on straight lines, agent 4 off its slot by 0.1 m), watched through the Foxglove
WebSocket by a Python client (no browser: CI tests the view this way) and, where Debian's
``chromium`` is installed, through the page itself in headless Chromium.

What is asserted is what the view shows against what was published: each streamed/drawn agent
position is the published position at its stamp; the positions move; the slot error is the
published displacement; a silenced agent is shown lost; the emergency stop reaches every
vehicle's ``emergency_stop``; the Foxglove scene channels carry the agents; the page (and the
stream) survive the flight ending and a new flight starting.
"""
import json
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest
from mcap.reader import make_reader

from zeppelin_swarm import processes
from zeppelin_swarm.ros import node_api
from zeppelin_swarm.tools.bench.view import SCENARIO, FakeSwarm, free_port, view_command
from zeppelin_swarm.tools.view import CHANNELS
from zeppelin_swarm.tools.ws_client import FoxgloveClient

from browser import CHROMIUM, MISSING, Chromium
from procs import ROOT, node_env

pytestmark = pytest.mark.multiprocess

DOMAIN = 91
STARTS = [[0.5, 2.0], [0.5, 3.0], [1.5, 2.0], [1.5, 3.0]]
BIAS = [[0, 0], [0, 0], [0, 0], [0.1, 0]]


@pytest.fixture
def rig(tmp_path, monkeypatch):
    """The view process and, in this process, the stand-in swarm (one DDS participant).

    Function-scoped: the tests silence and stop agents, start a second flight and stop the view
    to read its recording, so each starts its own view and swarm (any order, any one alone)."""
    env = node_env(DOMAIN)
    for k, v in env.items():
        monkeypatch.setenv(k, v)
    port, fg_port = free_port(), free_port()
    log_path = tmp_path / 'view.log'
    record = log_path.parent / 'view.mcap'
    log = open(log_path, 'wb')
    proc = processes.start(view_command(SCENARIO, port, fg_port, '--record', str(record)), env,
                           log, cwd=ROOT)
    node = node_api.create_node('fake_swarm', [])
    swarm = FakeSwarm(node, STARTS, bias=BIAS)
    rig = dict(port=port, fg_port=fg_port, swarm=swarm, proc=proc, log=log_path, record=record)

    def stop():
        if 'rc' not in rig:
            rig['rc'] = processes.stop(proc, 15)
            log.close()
        return rig['rc']
    rig['stop'] = stop
    try:
        end = time.monotonic() + 60
        while b'zeppelin-swarm view: page' not in log_path.read_bytes():
            assert proc.poll() is None, log_path.read_text()
            assert time.monotonic() < end, 'the view did not come up'
            swarm.run(0.1)
    except BaseException:               # the view never outlives a failed start
        node.destroy()
        stop()
        raise
    yield rig
    node.destroy()
    assert stop() == 0, log_path.read_text()[-2000:]


def _snapshots(client, swarm, seconds, at_least=0, until=None, timeout=30.0):
    """The view's state snapshots (and scene messages) streamed over at least ``seconds``, and
    on until ``at_least`` of them came and ``until(newest)`` holds: a deadline (``timeout`` s),
    not a window, since how fast the view streams drifts with the host's load. The caller
    asserts what it waited for."""
    out, scene = [], []
    start = time.monotonic()
    while True:
        swarm.run(0.05)
        for topic, _, data in client.poll(0.0):
            if topic == '/view/state':
                out.append(json.loads(data))
            elif topic == '/view/scene':
                scene.append(data)
        elapsed = time.monotonic() - start
        done = (elapsed >= seconds and len(out) >= at_least
                and (until is None or (out and until(out[-1]))))
        if done or elapsed > timeout:
            return out, scene


def _all_stopped(snapshot):
    return all(a['ops']['state'] == 'stopped' for a in snapshot['agents'])


def _call(client, swarm, name, request):
    """A service call through the view while this process's stand-in swarm keeps spinning
    (its emergency_stop services answer in this thread)."""
    with ThreadPoolExecutor(1) as pool:
        future = pool.submit(client.call, name, request)
        while not future.done():
            swarm.run(0.05)
        return future.result()


def _check_positions(swarm, agents):
    for a in agents:
        if a['p'] is None:
            continue
        truth = swarm.position(a['id'], a['t_state'])
        assert np.allclose(a['p'], truth, atol=2e-4), (a, truth)


def test_view_streams_the_published_states(rig):
    swarm = rig['swarm']
    swarm.silent.clear()
    with FoxgloveClient(port=rig['fg_port']) as client:
        client.subscribe('/view/state', '/view/scene', '/view/metrics')
        assert {'/all/takeoff', '/all/start', '/all/pause', '/all/resume', '/all/abort',
                '/all/land', '/all/emergency_stop'} <= set(client.services)
        assert client.channels['/view/scene']['schemaName'] == 'foxglove.SceneUpdate'
        swarm.run(1.0)                               # references, markers, first samples
        snaps, scene = _snapshots(client, swarm, 2.0, at_least=5)
        assert len(snaps) >= 5, 'the view streamed (almost) nothing'
        for s in snaps:
            _check_positions(swarm, s['agents'])
        first, last = snaps[0], snaps[-1]
        assert [a['id'] for a in last['agents']] == [1, 2, 3, 4]
        moved = [b['p'][0] - a['p'][0] for a, b in zip(first['agents'], last['agents'])]
        assert min(moved) > 0.1                      # 0.2 m/s for ~2 s: the agents move
        # the plotted history comes whole once a second, the newest points in between
        assert any(s['plots_full'] for s in snaps) and not all(s['plots_full'] for s in snaps)
        assert all(len(v) <= 1 for s in snaps if not s['plots_full']
                   for v in s['plots']['ref_error'].values())
        full = [s for s in snaps if s['plots_full']][-1]
        errs = {int(k): [e for _, e in v if e is not None][-5:]
                for k, v in full['plots']['ref_error'].items()}
        assert np.allclose(errs[4], 0.1, atol=1e-3) and all(
            np.allclose(errs[i], 0.0, atol=1e-3) for i in (1, 2, 3))
        assert last['common_region'] and last['slots'] and last['leader_path']
        assert last['epoch'] == pytest.approx(swarm.epoch)
        assert all(a['mode'] == 'formation' and a['formation'] == 'square'
                   for a in last['agents'])
        assert scene and all(f'uav{i}'.encode() in scene[-1] for i in (1, 2, 3, 4))

        swarm.silent.add(3)                          # agent 3 falls silent: lost
        snaps, _ = _snapshots(client, swarm, 1.8, until=lambda s: s['lost'] == [3])
        assert snaps[-1]['lost'] == [3]
        swarm.silent.clear()

        ok, answer = _call(client, swarm, '/all/emergency_stop', {})
        assert ok and answer['success'], answer
        assert sorted(swarm.stopped) == [1, 2, 3, 4]  # no ops node: each vehicle directly
        snaps, _ = _snapshots(client, swarm, 0.6, until=_all_stopped)
        assert _all_stopped(snaps[-1])
        ok, answer = _call(client, swarm, '/all/start', {})   # nobody serves it here: refused, said so
        assert ok and not answer['success'] and 'no such service' in answer['message']

        # the flight ends (nothing published), then a new one starts: the stream goes on
        swarm.silent.update(swarm.ids)
        snaps, _ = _snapshots(client, swarm, 1.3, until=lambda s: s['lost'] == [1, 2, 3, 4])
        assert snaps and snaps[-1]['lost'] == [1, 2, 3, 4]
        swarm.silent.clear()
        swarm.stopped.clear()
        swarm.epoch = time.time()
        swarm.announce()
        snaps, _ = _snapshots(client, swarm, 1.5,
                              until=lambda s: s['flights'] == 1 and not s['lost'])
        assert snaps[-1]['flights'] == 1 and snaps[-1]['epoch'] == pytest.approx(swarm.epoch)
        assert not snaps[-1]['lost']
        for s in snaps[-3:]:
            _check_positions(swarm, s['agents'])
    assert rig['proc'].poll() is None


@pytest.mark.skipif(CHROMIUM is None, reason=MISSING)
def test_page_draws_the_agents_and_its_emergency_stop_stops_them(rig, tmp_path):
    swarm = rig['swarm']
    swarm.silent.clear()
    swarm.stopped.clear()
    with Chromium(f'http://127.0.0.1:{rig["port"]}/') as page:
        end = time.monotonic() + 30
        drew = "typeof zsView !== 'undefined' && Object.keys(zsView.drawn).length === 4"
        while not page.evaluate(drew):
            assert time.monotonic() < end, 'the page drew no agents'
            swarm.run(0.2)
        drawn = []
        for _ in range(6):
            swarm.run(0.3)
            drawn.append(page.evaluate('JSON.stringify({d: zsView.drawn, T: zsView.transform})'))
        drawn = [json.loads(d) for d in drawn]
        for frame in drawn:
            T = frame['T']
            for i, a in frame['d'].items():
                truth = swarm.position(int(i), a['t'])
                assert np.allclose([a['x'], a['y']], truth, atol=2e-4)
                # drawn where the map puts that point (20 px margin, y up)
                assert a['px'] == pytest.approx(20 + (a['x'] - T['lo'][0]) * T['k'], abs=1e-6)
                assert a['py'] == pytest.approx(T['height'] - 20 - (a['y'] - T['lo'][1])
                                                * T['k'], abs=1e-6)
        assert all(drawn[-1]['d'][i]['px'] > drawn[0]['d'][i]['px'] + 5 for i in '1234')
        # the page's plots: the last full history plus the newest points after it, up to now
        plots = page.evaluate('JSON.stringify({sep: zsView.plots.separation, '
                              't: zsView.snapshot.t, full: zsView.snapshot.plots_full})')
        plots = json.loads(plots)
        assert len(plots['sep']) >= 10 and plots['sep'][-1][0] == pytest.approx(plots['t'])
        assert [q[0] for q in plots['sep']] == sorted(q[0] for q in plots['sep'])
        page.screenshot(tmp_path / 'page.png')
        page.evaluate("document.getElementById('estop').click()")
        end = time.monotonic() + 15
        while len(swarm.stopped) < 4:
            assert time.monotonic() < end, f'emergency stop reached only {sorted(swarm.stopped)}'
            swarm.run(0.1)
        swarm.run(0.5)
        text = page.evaluate("document.getElementById('answer').textContent")
        assert text.startswith('/all/emergency_stop: ok') and text.count('stopped') == 4


def test_the_recording_carries_the_served_scene_channels(rig):
    """``--record``: the MCAP file has every channel the live server advertises (same topic,
    encoding, schema) and the very messages a live client received (payload and log time)."""
    swarm = rig['swarm']
    swarm.silent.clear()
    with FoxgloveClient(port=rig['fg_port']) as client:
        client.subscribe(*CHANNELS)
        live = {ch['topic']: ch for ch in client.channels.values()}
        got = []
        start = time.monotonic()             # 1.5 s at least, and until every channel spoke
        while time.monotonic() < start + 1.5 or ({t for t, _, _ in got} != set(CHANNELS)
                                                  and time.monotonic() < start + 30):
            swarm.run(0.05)
            got += client.poll(0.0)
    assert {t for t, _, _ in got} == set(CHANNELS)
    assert rig['stop']() == 0, rig['log'].read_text()[-2000:]      # the file is complete
    with open(rig['record'], 'rb') as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        recorded = {(ch.topic, m.log_time): m.data for _, ch, m in reader.iter_messages()}
    channels = {ch.topic: ch for ch in summary.channels.values()}
    assert set(channels) == set(CHANNELS)
    for topic, ch in channels.items():
        assert ch.message_encoding == live[topic]['encoding']
        schema = summary.schemas.get(ch.schema_id)
        assert (schema.name if schema else '') == live[topic].get('schemaName', '')
    assert channels['/view/scene'].message_encoding == 'protobuf'
    missing = [(t, ts) for t, ts, data in got if recorded.get((t, ts)) != data]
    assert not missing, f'{len(missing)} of {len(got)} live messages not in the recording'
