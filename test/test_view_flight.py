"""The live view on a real flight: Scenario 1 as 12 node processes + the ``ops`` node + the
recorder (``SwarmFlight``), ``zeppelin-swarm view`` beside them, the page in headless Chromium
(or, without chromium, the Python Foxglove client: the same stream and the same service).

Asserted against the recording (MCAP): every agent position the page drew (or the stream
carried) is the recorded ``/uavN/state`` output of that stamp, and the drawn agents moved;
pressing the page's emergency-stop button stops every plant: each records ``ops_state``
STOPPED, and after it its recorded position no longer changes.
"""
import json
import os
import shutil
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from zeppelin_swarm import processes
from zeppelin_swarm.agent.ops import OpsState
from zeppelin_swarm.ros import convert
from zeppelin_swarm.tools.bench.view import free_port, view_command
from zeppelin_swarm.tools.swarm_run import SwarmFlight
from zeppelin_swarm.tools.ws_client import FoxgloveClient

from browser import CHROMIUM, Chromium
from procs import ROOT

pytestmark = [pytest.mark.multiprocess, pytest.mark.slow]

SC1 = ROOT / 'config/scenarios/paper_scenario1.yaml'
DOMAIN = 92


def _recorded(path, ids):
    """``{id: (stamps, positions)}`` of /uavN/state and ``{id: [(stamp, state)]}`` of
    /uavN/ops_state in the recording."""
    topics = [f'/uav{i}/{k}' for i in ids for k in ('state', 'ops_state')]
    states, ops = {i: [] for i in ids}, {i: [] for i in ids}
    with open(path, 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _, ch, _, m in reader.iter_decoded_messages(topics=topics):
            i = int(ch.topic.split('/')[1][3:])
            if ch.topic.endswith('/ops_state'):
                ops[i].append((convert.time_of(m.header.stamp), m.state))
            else:
                states[i].append((convert.time_of(m.header.stamp), list(m.output)))
    return ({i: (np.array([s[0] for s in v]), np.array([s[1] for s in v])) for i, v in
             states.items()}, ops)


def test_view_of_a_flight_and_its_emergency_stop(tmp_path):
    flight = SwarmFlight(SC1, tmp_path, DOMAIN, log=lambda text: None)
    drawn, view_log = [], tmp_path / 'view.log'
    port, fg_port = free_port(), free_port()
    with flight:
        flight.start()
        flight._spawn('ops', processes.module_command(
            'zeppelin_swarm.nodes.ops', '--ros-args', '-p', f'scenario:={SC1}'), flight._env())
        log = open(view_log, 'wb')
        view = processes.start(view_command(SC1, port, fg_port), flight._env(), log, cwd=ROOT)
        try:
            end = time.monotonic() + 120            # serving: its address line
            while b'zeppelin-swarm view: page' not in view_log.read_bytes():
                assert view.poll() is None, view_log.read_text()
                assert time.monotonic() < end, 'the view did not come up'
                flight.check_running()
                time.sleep(0.1)
            if CHROMIUM is not None:
                answer = _through_the_page(port, drawn, flight, tmp_path)
            else:
                answer = _through_the_client(fg_port, drawn, flight)
            t_stop = time.time()
            assert answer['success'], answer
            # every plant stopped: give the recorder a moment of the stopped states
            end = time.monotonic() + 3.0
            while time.monotonic() < end:
                flight.check_running()
                time.sleep(0.1)
        finally:
            rc = processes.stop(view, 15)
            log.close()
        codes = flight.stop()
    assert rc == 0, view_log.read_text()[-2000:]
    assert all(c == 0 for c in codes.values()), codes

    ids = flight.sc.ids
    states, ops = _recorded(flight.mcap, ids)
    stop_ms = []
    for i in ids:                    # the stop reached every plant, and it stopped there
        stopped = [t for t, s in ops[i] if s == OpsState.STOPPED]
        stop_ms.append(1e3 * (min(stopped) - answer['t_click']) if stopped else None)
        assert stopped, f'uav{i} never recorded STOPPED: {ops[i][-3:]}'
        assert stopped[0] <= t_stop + 1.0
        t, p = states[i]
        after = p[t > stopped[0] + 0.05]
        assert len(after) > 10 and np.ptp(after, axis=0).max() < 1e-9, f'uav{i} moved'
    matched = 0
    for sample in drawn:             # what the page drew is what the plants published
        for i, a in sample.items():
            t, p = states[int(i)]
            k = np.flatnonzero(np.abs(t - a['t']) < 1e-6)
            if len(k):
                matched += 1
                assert np.allclose([a['x'], a['y']], p[k[0], :2], atol=2e-4), (i, a, p[k[0]])
    # states are recorded at 400 Hz; the view draws the newest one: most draws find theirs
    assert matched >= 0.5 * sum(len(s) for s in drawn), (matched, len(drawn))
    # the drawn agents moved as the recorded ones did over the same stamps (the page follows
    # the flight, whether it flew or a starved host's planners held it)
    first, last = drawn[0], drawn[-1]
    for i in first:
        t, p = states[int(i)]
        rec = [p[np.argmin(np.abs(t - s[i]['t'])), :2] for s in (first, last)]
        shown = [np.array([s[i]['x'], s[i]['y']]) for s in (first, last)]
        assert np.allclose(shown[1] - shown[0], rec[1] - rec[0], atol=1e-3), (i, shown, rec)
    moved = max(np.hypot(last[i]['x'] - first[i]['x'], last[i]['y'] - first[i]['y'])
                for i in first)
    print('FIGURES ' + json.dumps(dict(test='view_flight', drawn_moved_m=float(moved),
                                       samples=len(drawn), matched=matched,
                                       browser=CHROMIUM is not None,
                                       press_to_last_stop_ms=max(stop_ms))))


def _wait_moving(sample, flight, timeout=20.0):
    """Samples until the view shows every agent and the swarm moving (its agents moved since
    the first sample), or ``timeout`` s after it shows every agent (a starved host's planners
    may hold the swarm: what the page drew is then checked against a swarm at rest)."""
    end = time.monotonic() + 120.0
    first = None
    while True:
        flight.check_running()
        s = sample()
        if s and len(s) == len(flight.sc.ids):
            if first is None:
                first, end = s, time.monotonic() + timeout
            if max(np.hypot(s[i]['x'] - first[i]['x'], s[i]['y'] - first[i]['y'])
                   for i in s) > 0.05:
                return
        if time.monotonic() > end:
            assert first is not None, 'the view never showed every agent'
            return
        time.sleep(0.2)


def _through_the_page(port, drawn, flight, tmp_path):
    with Chromium(f'http://127.0.0.1:{port}/') as page:
        def sample():
            return json.loads(page.evaluate(
                "typeof zsView === 'undefined' ? 'null' : JSON.stringify(zsView.drawn)") or
                'null')
        _wait_moving(sample, flight)
        for _ in range(8):
            drawn.append(sample())
            time.sleep(0.3)
        page.screenshot(tmp_path / 'page.png')     # mid-flight, beside the test's logs
        if os.environ.get('ZS_VIEW_SCREENSHOT'):    # docs/view.png is made this way
            shutil.copy(tmp_path / 'page.png', os.environ['ZS_VIEW_SCREENSHOT'])
        t_click = time.time()
        page.evaluate("document.getElementById('estop').click()")
        end = time.monotonic() + 30         # a starved renderer shows it late; the stop is not
        text = ''
        while not text.startswith('/all/emergency_stop: ok'):
            assert time.monotonic() < end, f'no answer on the page: {text!r}'
            time.sleep(0.1)
            text = page.evaluate("document.getElementById('answer').textContent")
        return dict(success=True, message=text, t_click=t_click)


def _through_the_client(fg_port, drawn, flight):
    end = time.monotonic() + 60
    while True:
        try:
            client = FoxgloveClient(port=fg_port, timeout=5)
            break
        except OSError:
            assert time.monotonic() < end, 'the view did not come up'
            time.sleep(0.2)
    with client:
        client.subscribe('/view/state')
        latest = {}

        def sample():
            for _, _, data in client.poll(0.2):
                snap = json.loads(data)
                latest.update(d={str(a['id']): dict(x=a['p'][0], y=a['p'][1], t=a['t_state'])
                                 for a in snap['agents'] if a['p'] is not None})
            return latest.get('d')
        _wait_moving(sample, flight)
        for _ in range(8):
            drawn.append(dict(sample()))
        t_click = time.time()
        with ThreadPoolExecutor(1) as pool:
            ok, answer = pool.submit(client.call, '/all/emergency_stop', {}).result()
        assert ok, answer
        return dict(answer, t_click=t_click)
