"""The live view's aggregation (tools/view_model.py), in-process: what the page and Foxglove show
must be what the topics said — positions, slot errors, separation, clearance, lost agents,
reached targets, cycle times — and a restarted flight must start afresh."""
import json
import math
from pathlib import Path

import numpy as np
import pytest

from zeppelin_swarm.agent.tracking import tracking_tolerance
from zeppelin_swarm.planning.protocol import Mode, ReferenceData, StartData
from zeppelin_swarm.scenario.mission import load_mission
from zeppelin_swarm.tools.view import request_fields, scene_update
from zeppelin_swarm.tools.view_model import ViewModel

ROOT = Path(__file__).resolve().parents[1]
S2 = ROOT / 'config' / 'scenarios' / 'paper_scenario2.yaml'
EPOCH = 1_000_000.0


def _model(**kw):
    sc = load_mission(S2)
    m = ViewModel.of_scenario(sc, tracking_tolerance(sc), **kw)
    for i in sc.ids:
        m.on_start(StartData(i, 'paper_scenario2', EPOCH + 0.1 * i))
    return sc, m


def _ref(i, t, lead, v, offset, cycle=1):
    w = np.vstack([lead, v, np.zeros(2), np.zeros(2)])
    return ReferenceData(i, cycle, Mode.FORMATION, 'square', np.asarray(offset, float), t, w, ())


def test_epoch_is_the_agreed_one_and_positions_are_the_newest():
    sc, m = _model()
    assert m.epoch == pytest.approx(EPOCH + 0.1)       # the earliest once every agent's is in
    rng = np.random.default_rng(3)
    truth = {}
    for k in range(30):
        t = EPOCH + 1 + 0.05 * k
        for i in sc.ids:
            truth[i] = rng.uniform([0.5, 0.5], [5.5, 4.5])
            m.on_state(i, t, truth[i], now=t)
    snap = m.snapshot(EPOCH + 2.5)
    json.dumps(snap)                                    # plain JSON all through
    got = {a['id']: a['p'] for a in snap['agents']}
    for i in sc.ids:
        assert got[i] == pytest.approx(truth[i], abs=1e-4)
    assert snap['t'] == pytest.approx(2.5 - 0.1)
    assert not snap['lost'] and not snap['stale']


def test_trail_keeps_only_the_last_trail_seconds():
    _, m = _model(trail_s=2.0)
    for k in range(100):
        m.on_state(1, EPOCH + 0.1 * k, [0.01 * k, 1.0])
    a = m.agents[1]
    assert a.trail[-1][0] - a.trail[0][0] <= 2.0 + 1e-9
    assert a.trail[0][0] >= EPOCH + 9.9 - 2.0 - 1e-9
    # the snapshot's trail is decimated, in order, from the stored one and ends where the agent is
    _, m = _model(trail_s=60.0)
    for k in range(500):
        m.on_state(1, EPOCH + 0.1 * k, [0.01 * k, 1.0])
    drawn = next(a for a in m.snapshot(EPOCH + 49.9)['agents'] if a['id'] == 1)
    xs = [p[0] for p in drawn['trail']]
    assert 30 <= len(xs) <= 130 and xs == sorted(xs)
    assert drawn['trail'][-1] == pytest.approx(drawn['p'])
    assert drawn['p'] == pytest.approx([4.99, 1.0], abs=1e-4)


def test_slot_error_is_the_distance_to_leader_plus_offset():
    """(20): the slot is the agreed leader w(t) plus the offset; an agent displaced by d from
    its moving slot shows error |d|, one on its slot shows 0."""
    sc, m = _model()
    v = np.array([0.3, -0.1])
    lead0 = np.array([2.0, 2.5])
    offsets = {1: [-0.4, -0.4], 2: [-0.4, 0.4], 3: [0.4, -0.4], 4: [0.4, 0.4]}
    bias = {1: [0, 0], 2: [0.05, 0], 3: [0, -0.12], 4: [0.03, 0.04]}
    t_ref = EPOCH + 5.0
    for i in sc.ids:
        m.on_reference(i, t_ref, _ref(i, t_ref, lead0, v, offsets[i]), now=t_ref)
    for k in range(20):
        t = t_ref + 0.1 * k
        for i in sc.ids:
            m.on_state(i, t, lead0 + v * (t - t_ref) + offsets[i] + bias[i], now=t)
        m.sample(t)
    err = {i: [e for _, e in q] for i, q in m.series['ref_error'].items()}
    for i in sc.ids:
        assert np.allclose(err[i], np.linalg.norm(bias[i]), atol=1e-9)

    # a reference that begins after the newest state (it came in before the view's tick took
    # that state) does not judge it: the one in force at the state's stamp does
    for k in range(20, 30):
        t = t_ref + 0.1 * k
        for i in sc.ids:
            m.on_reference(i, t + 0.05, _ref(i, t + 0.05, lead0 + v * (t + 0.05 - t_ref), v,
                                             offsets[i], cycle=k), now=t + 0.05)
            m.on_state(i, t, lead0 + v * (t - t_ref) + offsets[i] + bias[i], now=t + 0.05)
        m.sample(t + 0.05)
    err = {i: [e for _, e in q] for i, q in m.series['ref_error'].items()}
    for i in sc.ids:
        assert np.allclose(err[i], np.linalg.norm(bias[i]), atol=1e-9)


def test_separation_and_clearance_are_the_least_over_agents():
    sc, m = _model()
    rng = np.random.default_rng(11)
    world = sc.world
    for k in range(15):
        t = EPOCH + k
        P = rng.uniform(world.lo, world.hi, size=(4, 2))
        for i, p in zip(sc.ids, P):
            m.on_state(i, t, p, now=t)
        m.sample(t)
        d = min(np.linalg.norm(P[a] - P[b]) for a in range(4) for b in range(a + 1, 4))
        assert m.series['separation'][-1][1] == pytest.approx(d, abs=1e-12)
        # clearance by an independent point-to-polygon distance (convex obstacles, outside:
        # the distance to the nearest edge; inside: negative)
        def to_poly(p, V):
            best = math.inf
            for a, b in zip(V, np.roll(V, -1, axis=0)):
                s = np.clip(np.dot(p - a, b - a) / np.dot(b - a, b - a), 0, 1)
                best = min(best, np.linalg.norm(p - (a + s * (b - a))))
            def cross(u, w):
                return u[0] * w[1] - u[1] * w[0]
            turn = np.sign(cross(V[1] - V[0], V[2] - V[0]))
            inside = all(cross(b - a, p - a) * turn >= 0
                         for a, b in zip(V, np.roll(V, -1, axis=0)))
            return -best if inside else best
        c = min(to_poly(p, np.asarray(V, float)) for p in P for V in world.obstacle_vertices)
        assert m.series['clearance'][-1][1] == pytest.approx(c - sc.agent_radius, abs=1e-9)


def test_a_silent_agent_is_lost_and_a_stale_one_is_flagged():
    sc, m = _model()
    t = EPOCH + 10
    for i in sc.ids:
        m.on_state(i, t, [1.0 * i, 1.0], stale=(i == 2), now=t)
    later = t + sc.peer_timeout + 0.2
    for i in (1, 2, 3):
        m.on_state(i, later, [1.0 * i, 1.0], stale=(i == 2), now=later)
    snap = m.snapshot(later)
    assert snap['lost'] == [4]                      # silent for longer than peer_timeout
    assert set(snap['stale']) == {2, 4}             # its own flag; too old
    assert {a['id']: a['lost'] for a in snap['agents']} == {1: False, 2: False, 3: False, 4: True}


def test_targets_are_reached_in_order_by_the_centroid():
    sc, m = _model()
    T = sc.targets
    offsets = np.array([[-0.3, -0.3], [-0.3, 0.3], [0.3, -0.3], [0.3, 0.3]])
    # the centroid passes target 2 first (does not count), then 1, then 2
    path = [T[1], T[0], T[1]]
    t = EPOCH
    for c in path:
        t += 1.0
        for i, o in zip(sc.ids, offsets):
            m.on_state(i, t, c + o, now=t)
        m.sample(t)
    reached = m.snapshot(t)['reached']
    assert reached[0] == pytest.approx(2.0 - 0.1) and reached[1] == pytest.approx(3.0 - 0.1)
    assert reached[2:] == [None, None]


def test_targets_judged_tick_by_tick_are_those_of_the_whole_history():
    """The view judges only the samples since its last snapshot: on a seeded random walk past
    the targets, snapshot by snapshot, it says what swarm_reached says of the whole history."""
    from zeppelin_swarm.sim.outcome import swarm_reached
    sc, m = _model()
    T = np.asarray(sc.targets, float)
    rng = np.random.default_rng(7)
    ts, cs = [], []
    c = T[0] + [1.0, 0.0]
    for k in range(600):
        t = EPOCH + 0.1 * k
        goal = T[min(k // 120, len(T) - 1)]           # drift to each target in turn, noisily
        c = c + 0.08 * (goal - c) + rng.normal(0, 0.05, 2)
        for i in sc.ids:
            m.on_state(i, t, c, now=t)
        m.sample(t)
        ts.append(t)
        cs.append(c)
        if k % int(rng.integers(1, 12)) == 0:
            assert m.reached() == swarm_reached(ts, cs, T, m.reach_radius), k
    assert m.reached() == swarm_reached(ts, cs, T, m.reach_radius)
    assert None not in m.reached()                    # the walk reached every one, in turn


def test_cycle_time_is_reference_stamp_minus_the_cycle_start():
    sc, m = _model()
    c = 40
    start = m.epoch + c / sc.planner_rate
    m.on_reference(1, start + 0.125, _ref(1, start, [1, 1], [0, 0], [0, 0], cycle=c))
    assert m.cycles[1][-1][1] == pytest.approx(125.0, abs=1e-6)
    assert m.snapshot(start + 0.2)['plots']['cycle_limit_ms'] == pytest.approx(
        1e3 / sc.planner_rate)


def test_a_new_epoch_is_a_new_flight_and_the_old_one_is_forgotten():
    sc, m = _model()
    t = EPOCH + 3
    for i in sc.ids:
        m.on_state(i, t, [1.0, 1.0 + i], now=t)
    m.sample(t)
    assert m.series['separation']
    m.on_start(StartData(2, 'paper_scenario2', EPOCH + 50))   # one planner restarted alone
    assert m.epoch == pytest.approx(EPOCH + 0.1) and m.flights == 0 and m.agents
    for i in sc.ids:                                # the swarm restarted: new starts
        m.on_start(StartData(i, 'paper_scenario2', EPOCH + 100 + i))
    assert m.epoch == pytest.approx(EPOCH + 101)
    assert m.flights == 1 and not m.agents and not m.series['separation']


def test_plotted_series_are_thinned_but_keep_the_newest_point():
    _, m = _model(plot_points=50)
    for k in range(600):
        t = EPOCH + 0.1 * k
        m.on_state(1, t, [1, 1], now=t)
        m.on_state(2, t, [1, 1 + 0.001 * k], now=t)
        m.sample(t)
    sep = m.snapshot(EPOCH + 60)['plots']['separation']
    assert 50 <= len(sep) <= 101
    assert sep[-1][1] == pytest.approx(0.001 * 599, abs=1e-4)
    # thinning keeps each bucket's worst sample: a one-sample dip in separation, at seeded
    # random places, is still in the plotted series at its time and value
    rng = np.random.default_rng(5)
    for k_dip in rng.integers(0, 599, size=5):
        _, m2 = _model(plot_points=50)
        for k in range(600):
            t = EPOCH + 0.1 * k
            m2.on_state(1, t, [1, 1], now=t)
            m2.on_state(2, t, [1, 1.5 if k != k_dip else 1.05], now=t)
            m2.sample(t)
        sep2 = m2.snapshot(EPOCH + 60)['plots']['separation']
        assert 50 <= len(sep2) <= 101
        assert min(v for _, v in sep2) == pytest.approx(0.05, abs=1e-4)
        assert [t for t, v in sep2 if v < 0.1] == [pytest.approx(0.1 * k_dip - 0.1, abs=1e-3)]
    # between full snapshots only the newest point of each series is sent (the page appends it)
    full, tail = m.snapshot(EPOCH + 60), m.snapshot(EPOCH + 60, full_plots=False)
    assert full['plots_full'] and not tail['plots_full']
    for key in ('separation', 'clearance'):
        assert tail['plots'][key] == full['plots'][key][-1:]
    assert tail['plots']['ref_error'].keys() == full['plots']['ref_error'].keys()
    assert {k: v for k, v in tail.items() if k not in ('plots', 'plots_full')} == \
        {k: v for k, v in full.items() if k not in ('plots', 'plots_full')}


def test_scene_update_carries_every_agent_and_the_map():
    fm = pytest.importorskip('foxglove.messages')
    sc, m = _model()
    t = EPOCH + 5
    for i in sc.ids:
        m.on_state(i, t, [1.0 * i, 2.0], now=t)
        m.on_reference(i, t, _ref(i, t, [2.5, 2.0], [0.1, 0], [0, 0]), now=t)
    m.on_markers(1, {'common_region': np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0.]]),
                     'slots': np.array([[1, 2, 0.]])})
    m.on_leader_path(1, np.array([[1, 1, 0], [2, 2, 0.]]))
    data = scene_update(m.snapshot(t), fm).encode()      # protobuf: the ids are plain strings
    for name in ('uav1', 'uav2', 'uav3', 'uav4', 'obstacles', 'common_region', 'leader_path',
                 'slots', 'targets', 'uav3 formation square'):
        assert name.encode() in data


@pytest.mark.parametrize('name, body, expect', [
    ('/all/takeoff', {'height': 1.5, 'agents': [1, 3]}, dict(height=1.5, agent_mask=0b101,
                                                             duration=0.0)),
    ('/all/land', {}, dict(agent_mask=0, duration=0.0)),
    ('/all/start', {'anything': 1}, {}),
])
def test_request_fields(name, body, expect):
    assert request_fields(name, body) == expect


@pytest.mark.parametrize('body', [{'height': -1}, {'height': 30}, {'agents': [0]},
                                  {'agents': 'all'}])
def test_bad_request_fields_name_the_field(body):
    with pytest.raises(ValueError, match='height|agents'):
        request_fields('/all/takeoff', body)


@pytest.mark.parametrize('args, says', [
    (['--scenario', 'no/such/file.yaml'], 'no/such/file.yaml'),
    (['--port', '0'], '--port'),
    (['--foxglove-port', '70000'], '--foxglove-port'),
    (['--rate', '500'], '--rate'),
    (['--domain', '300'], '--domain'),
    (['--agents', '1,x'], '--agents'),
])
def test_bad_arguments_exit_2_with_one_line(args, says, capsys):
    from zeppelin_swarm import cli
    assert cli.main(['view', *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and says in err[0], err


def test_the_foxglove_layout_shows_what_the_view_serves():
    """config/foxglove_view.json: every panel of the layout tree is configured, its topics are
    channels the view serves, its plot paths are fields of /view/metrics, its button a service."""
    from zeppelin_swarm.tools.view import CHANNELS, VERBS, metrics_of
    layout = json.loads((ROOT / 'config' / 'foxglove_view.json').read_text())
    panels = layout['configById']

    def leaves(node):
        return [node] if isinstance(node, str) else leaves(node['first']) + leaves(node['second'])
    assert sorted(leaves(layout['layout'])) == sorted(panels)
    sc, m = _model()
    for i in sc.ids:
        m.on_state(i, EPOCH + 1, [1.0 + i, 1.0], now=EPOCH + 1)
        m.on_reference(i, EPOCH + 1, _ref(i, EPOCH + 1, [1.0, 1.0], [0, 0], [i, 0]),
                       now=EPOCH + 1)
    m.sample(EPOCH + 1)
    metrics = json.loads(json.dumps(metrics_of(m.snapshot(EPOCH + 1))))
    for name, cfg in panels.items():
        for topic in cfg.get('topics', {}):
            assert topic in CHANNELS, (name, topic)
        for path in cfg.get('paths', []):
            topic, _, field = path['value'].partition('.')
            assert topic == '/view/metrics', (name, path)
            value = metrics
            for key in field.split('.'):
                assert key in value, (name, path, sorted(value))
                value = value[key]
        if 'topicPath' in cfg:
            assert cfg['topicPath'].split('.')[0] in CHANNELS
        if 'serviceName' in cfg:
            assert cfg['serviceName'] in VERBS
