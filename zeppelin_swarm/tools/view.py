"""``zeppelin-swarm view``: a live view of a flight, as a local web page and in Foxglove.

One process, one DDS-backend (or rclpy) node named ``view`` that subscribes to the swarm's
topics (``/uavN/state``, ``reference``, ``ops_state``, ``leader_path``, ``markers``,
``/mission_starts``, ``/mission_paused``), aggregates them in a
:class:`~zeppelin_swarm.tools.view_model.ViewModel` and, ``--rate`` times a second, publishes
the scene on a Foxglove WebSocket server (``foxglove-sdk``, ``ws://HOST:FOXGLOVE_PORT``):

- ``/view/state`` (JSON): the whole snapshot, which the page draws;
- ``/view/scene`` (``foxglove.SceneUpdate``): agents, trails, obstacles, common region, leader
  path, slots and targets for Foxglove's 3D panel (``config/foxglove_view.json``);
- ``/view/metrics`` (JSON): the plotted figures, for Foxglove's Plot panel.

The same server offers the operations as services (JSON): ``/all/takeoff`` (``height``,
``duration``, ``agents``), ``/all/land``, ``/all/emergency_stop``, ``/all/start``,
``/all/pause``, ``/all/resume``, ``/all/abort``; each forwards the request to the swarm's
service of that name (``docs/operations.md``) and answers ``{success, message}``. The
emergency stop goes to ``/all/emergency_stop`` when the ``ops`` node serves it, else to every
known ``/uavN/emergency_stop`` directly. A plain HTTP server (standard library) on
``http://HOST:PORT/`` serves the page (``view_static/``: HTML and JavaScript, no build step),
which speaks the Foxglove protocol itself. Both servers bind to ``--host`` (default 127.0.0.1).
"""
import argparse
import functools
import json
import os
import queue
import sys
import threading
import time
from http.server import SimpleHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

from ..agent.ops import agent_mask
from ..agent.tracking import tracking_tolerance
from ..errors import ZeppelinError
from ..ros import convert, node_api
from ..ros.topics import MISSION_PAUSED, SERVICES, TYPES
from ..scenario.mission import load_mission
from .view_model import ViewModel

__all__ = ['view_main', 'ViewNode', 'scene_update', 'STATIC', 'VERBS', 'CHANNELS']

STATIC = Path(__file__).resolve().parent / 'view_static'
#: the page's buttons: service name -> ROS service type
VERBS = {f'/all/{v}': SERVICES[v] for v in ('takeoff', 'start', 'pause', 'resume', 'abort',
                                            'land', 'emergency_stop')}
#: the Foxglove channels the view serves
CHANNELS = ('/view/state', '/view/scene', '/view/metrics')
_CALL_TIMEOUT_S = 10.0


def _parser():
    p = argparse.ArgumentParser(prog='zeppelin-swarm view', description=__doc__.split('\n\n')[0])
    p.add_argument('--domain', type=int, default=None,
                   help='ROS_DOMAIN_ID of the swarm (default: the environment\'s, else 0)')
    p.add_argument('--port', type=int, default=8080, help='HTTP port of the page (default 8080)')
    p.add_argument('--foxglove-port', type=int, default=8765,
                   help='Foxglove WebSocket port (default 8765; the page uses it too)')
    p.add_argument('--host', default='127.0.0.1', help='address both servers bind to '
                   '(default 127.0.0.1)')
    p.add_argument('--scenario', default=None, help='the mission file (kind: mission): map, '
                   'targets, agent radius, ids; without it only what the topics carry is shown')
    p.add_argument('--agents', default=None, help='without --scenario: agent ids, e.g. 1,2,3 '
                   '(default: those announcing a start on /mission_starts)')
    p.add_argument('--rate', type=float, default=10.0, help='scene updates per second '
                   '(default 10)')
    p.add_argument('--trail', type=float, default=10.0, help='trail length [s] (default 10)')
    p.add_argument('--history', type=float, default=60.0, help='plotted history [s] (default 60)')
    p.add_argument('--record', default=None, metavar='FILE.mcap',
                   help='also write the scene channels, as served, to this MCAP file '
                   '(overwritten; Foxglove opens it like the live connection)')
    return p


class ViewNode:
    """The view's node: subscriptions into the model, the timer that publishes the scene, and
    the operations forwarded from the WebSocket's service calls."""

    def __init__(self, node, model, dimension, ids=None):
        self.node, self.model, self.D = node, model, dimension
        self.subscribed = set()
        self.plan_sources = []
        self.requests = queue.Queue()       # (service name, fields, answer slot)
        node.subscription('/mission_starts', TYPES['mission_starts'], self._on_start, 'gathered')
        node.subscription(MISSION_PAUSED, TYPES['mission_paused'],
                          lambda m: model.on_paused(m.data), 'latched')
        self.clients = {name: node.client(name, srv) for name, srv in VERBS.items()}
        self.estops = {}
        for i in ids or ():
            self.watch(i)

    # -- subscriptions ---------------------------------------------------------------------
    def watch(self, i):
        """Subscribe to agent ``i``'s topics (once)."""
        if i in self.subscribed:
            return
        self.subscribed.add(i)
        node, m, D = self.node, self.model, self.D
        guarded = self._guarded
        ns = f'/uav{i}'
        node.subscription(f'{ns}/state', TYPES['state'], guarded(
            f'{ns}/state', lambda msg: convert.agent_position_from_msg(msg, D),
            lambda v: m.on_state(i, v[0], v[1], v[2], node.now())), 'newest', wake=False)
        # none of an agent's topics wakes the node (DDS backend): what came in is taken at the
        # next tick or dispatch (<= 50 ms; a reference's cycle time is its stamp's, not its
        # arrival's), and each wake-up takes the newest state of every agent again
        node.subscription(f'{ns}/reference', TYPES['reference'], guarded(
            f'{ns}/reference', lambda msg: convert.reference_from_msg(msg, D),
            lambda v: m.on_reference(i, v[0], v[1], node.now())), wake=False)
        node.subscription(f'{ns}/ops_state', TYPES['ops_state'], guarded(
            f'{ns}/ops_state', convert.ops_state_from_msg,
            lambda v: m.on_ops(i, *v[1:])), 'latched', wake=False)
        self.estops[i] = node.client(f'{ns}/emergency_stop', SERVICES['emergency_stop'])
        if not self.plan_sources:
            self.watch_plan(i)

    def watch_plan(self, i):
        """Subscribe to agent ``i``'s ``leader_path`` and ``markers``: the agreed leader, the
        common region and the slots are the swarm's, so one agent's are drawn (decoding a
        Path and a MarkerArray costs ms each in Python); another's once it is lost."""
        node, m, ns = self.node, self.model, f'/uav{i}'
        self.plan_sources.append(i)
        node.subscription(f'{ns}/leader_path', TYPES['leader_path'], self._guarded(
            f'{ns}/leader_path', convert.path_points, lambda v: m.on_leader_path(i, v[1])),
            wake=False)
        node.subscription(f'{ns}/markers', TYPES['markers'], self._guarded(
            f'{ns}/markers', convert.marker_points, lambda v: m.on_markers(i, v)), wake=False)

    def check_plan_source(self, now):
        """When every agent drawn from is lost, draw from the next one heard."""
        lost = set(self.model.lost(now))
        if self.plan_sources and set(self.plan_sources) <= lost:
            alive = [i for i in sorted(self.subscribed) if i not in lost
                     and i not in self.plan_sources and i in self.model.agents]
            if alive:
                self.watch_plan(alive[0])
                for j in self.plan_sources[:-1]:
                    self.model.forget_plan(j)

    def _guarded(self, topic, parse, use):
        """A callback that parses (a bad message is dropped and counted) and hands on."""
        def cb(msg):
            try:
                value = parse(msg)
            except (convert.BadMessage, ValueError, IndexError) as exc:
                self.node.reject(topic, str(exc))
                return
            use(value)
        return cb

    def _on_start(self, msg):
        try:
            start = convert.start_from_msg(msg)
        except convert.BadMessage as exc:
            self.node.reject('/mission_starts', str(exc))
            return
        self.model.on_start(start)
        if start.agent_id and self.model.ids is None:
            self.watch(start.agent_id)

    # -- operations ------------------------------------------------------------------------
    def request(self, name, fields):
        """From any thread: forward a call of ``name`` and wait for ``{success, message}``."""
        slot = dict(done=threading.Event(), answer=None)
        self.requests.put((name, fields, slot))
        if not slot['done'].wait(_CALL_TIMEOUT_S + 1.0):
            return dict(success=False, message=f'{name}: no answer within {_CALL_TIMEOUT_S:g} s')
        return slot['answer']

    def _dispatch(self):
        """In the node's thread: send the queued calls (``call_async``; the answer arrives as
        the node spins)."""
        while True:
            try:
                name, fields, slot = self.requests.get_nowait()
            except queue.Empty:
                return
            targets = [(name, self.clients[name])]
            if name == '/all/emergency_stop' and not self.clients[name].service_is_ready():
                targets = [(c.name, c) for c in self.estops.values()]   # no ops node: each one
            self._send(targets, fields, slot)

    def _send(self, targets, fields, slot):
        ready = [(n, c) for n, c in targets if c.service_is_ready()]
        if not ready:
            slot['answer'] = dict(success=False, message='no such service: '
                                  + ', '.join(n for n, _ in targets) + ' (is the ops node / '
                                  'are the vehicles running on this ROS_DOMAIN_ID?)')
            slot['done'].set()
            return
        answers = {}

        def done(n, future):
            reply = future.result()
            answers[n] = (bool(reply.success), str(reply.message))
            if len(answers) == len(ready):
                ok = all(a[0] for a in answers.values()) and len(ready) == len(targets)
                text = '; '.join(f'{k}: {"ok" if a[0] else "refused"}: {a[1]}'
                                 for k, a in sorted(answers.items()))
                if len(ready) < len(targets):
                    text += '; not reached: ' + ', '.join(sorted(
                        {n for n, _ in targets} - {n for n, _ in ready}))
                slot['answer'] = dict(success=ok, message=text)
                slot['done'].set()
        for n, c in ready:
            req = c.Request(**{k: v for k, v in fields.items() if hasattr(c.Request(), k)})
            c.call_async(req).add_done_callback(functools.partial(done, n))


def request_fields(name, body):
    """The ROS request fields of a JSON call ``body`` of service ``name`` (takeoff: height,
    duration, agents; land: duration, agents); ValueError naming a bad field."""
    out = {}
    if name in ('/all/takeoff', '/all/land'):
        agents = body.get('agents') or []
        if not isinstance(agents, list) or not all(isinstance(a, int) and 1 <= a <= 32
                                                   for a in agents):
            raise ValueError('agents: expected a list of agent ids 1..32')
        out['agent_mask'] = agent_mask(agents)
        out['duration'] = float(body.get('duration', 0.0))
        if name == '/all/takeoff':
            out['height'] = float(body.get('height', 1.0))
            if not 0.0 < out['height'] <= 10.0:
                raise ValueError('height: expected 0 < height <= 10 m')
    return out


# -- Foxglove scene ----------------------------------------------------------------------------
def scene_update(snap, fm):
    """A ``foxglove.SceneUpdate`` (module ``fm`` = ``foxglove.messages``) of a snapshot."""
    def pt(p):
        return fm.Point3(x=float(p[0]), y=float(p[1]), z=float(p[2]) if len(p) > 2 else 0.0)

    def vec(p):
        return fm.Vector3(x=float(p[0]), y=float(p[1]), z=float(p[2]) if len(p) > 2 else 0.0)

    def col(r, g, b, a=1.0):
        return fm.Color(r=r, g=g, b=b, a=a)

    def loop(points, rgba, width=0.02):
        pts = [pt(p) for p in points] + [pt(points[0])]
        return fm.LinePrimitive(type=fm.LinePrimitiveLineType.LineStrip, thickness=width,
                                points=pts, color=col(*rgba))

    def sphere(p, d, rgba):
        return fm.SpherePrimitive(pose=fm.Pose(position=vec(p),
                                               orientation=fm.Quaternion(w=1.0)),
                                  size=fm.Vector3(x=d, y=d, z=d), color=col(*rgba))
    ents = []
    ents.append(fm.SceneEntity(frame_id='world', id='obstacles', lines=[
        loop(o, (0.35, 0.35, 0.35)) for o in snap['obstacles'] if o]))
    if snap['common_region']:
        ents.append(fm.SceneEntity(frame_id='world', id='common_region',
                                   lines=[loop(snap['common_region'], (0.55, 0.35, 0.8))]))
    if snap['leader_path']:
        ents.append(fm.SceneEntity(frame_id='world', id='leader_path', lines=[
            fm.LinePrimitive(type=fm.LinePrimitiveLineType.LineStrip, thickness=0.02,
                             points=[pt(p) for p in snap['leader_path']],
                             color=col(0.9, 0.5, 0.1))]))
    if snap['slots']:
        ents.append(fm.SceneEntity(frame_id='world', id='slots', spheres=[
            sphere(p, 2 * snap['agent_radius'], (0.2, 0.4, 1.0, 0.25)) for p in snap['slots']]))
    if snap['targets']:
        reached = snap['reached'] + [None] * len(snap['targets'])
        ents.append(fm.SceneEntity(frame_id='world', id='targets', spheres=[
            sphere(p, 0.12, (0.1, 0.8, 0.2, 1.0) if reached[k] is not None
                   else (0.8, 0.8, 0.1, 1.0)) for k, p in enumerate(snap['targets'])]))
    for a in snap['agents']:
        if a['p'] is None:
            continue
        rgba = (0.9, 0.1, 0.1, 0.9) if a['lost'] or a['stale'] else (0.1, 0.3, 0.9, 0.8)
        label = f"uav{a['id']} {a['mode'] or '-'} {a['formation'] or ''}"
        lines = []
        if a['trail'] and len(a['trail']) > 1:
            lines.append(fm.LinePrimitive(type=fm.LinePrimitiveLineType.LineStrip,
                                          thickness=0.01, points=[pt(p) for p in a['trail']],
                                          color=col(*rgba[:3], 0.5)))
        ents.append(fm.SceneEntity(
            frame_id='world', id=f"uav{a['id']}", spheres=[sphere(a['p'], 2 * a['radius'], rgba)],
            lines=lines, texts=[fm.TextPrimitive(
                pose=fm.Pose(position=vec([a['p'][0], a['p'][1] + a['radius'] + 0.05]),
                             orientation=fm.Quaternion(w=1.0)),
                billboard=True, font_size=14.0, scale_invariant=True,
                color=col(0, 0, 0), text=label)]))
    return fm.SceneUpdate(entities=ents)


def metrics_of(snap):
    """The newest plotted figures of a snapshot (``/view/metrics``)."""
    p = snap['plots']

    def last(series):
        return series[-1][1] if series else None
    return dict(t=snap['t'], separation=last(p['separation']), clearance=last(p['clearance']),
                ref_error={k: last(v) for k, v in p['ref_error'].items()},
                cycle_ms={k: last(v) for k, v in p['cycle_ms'].items()})


class _Page(SimpleHTTPRequestHandler):
    """The static page, plus ``/config.json`` (where the page finds the WebSocket)."""
    config = {}

    def __init__(self, *a, **kw):
        super().__init__(*a, directory=str(STATIC), **kw)

    def do_GET(self):
        if self.path.split('?')[0] == '/config.json':
            body = json.dumps(self.config).encode()
            self.send_response(200)
            self.send_header('Content-Type', 'application/json')
            self.send_header('Content-Length', str(len(body)))
            self.send_header('Cache-Control', 'no-store')
            self.end_headers()
            self.wfile.write(body)
            return
        super().do_GET()

    def log_message(self, *args):      # no line per request on the terminal
        pass


def _model(args):
    """``(model, dimension, ids)`` from the arguments (exit 2 with one line when bad)."""
    kw = dict(trail_s=args.trail, history_s=args.history)
    if args.scenario:
        sc = load_mission(args.scenario)
        return ViewModel.of_scenario(sc, tracking_tolerance(sc), **kw), sc.dimension, sc.ids
    ids = None
    if args.agents:
        try:
            ids = sorted({int(x) for x in args.agents.split(',')})
        except ValueError:
            raise ZeppelinError(f'--agents: expected comma-separated ids, got {args.agents!r}')
    return ViewModel(dimension=2, ids=ids, **kw), 2, ids


def view_main(argv):
    """Serve the live view until SIGINT/SIGTERM (exit 0); 2 on bad arguments."""
    args = _parser().parse_args(argv)
    for name in ('port', 'foxglove_port'):
        if not 1 <= getattr(args, name) <= 65535:
            print(f'zeppelin-swarm view: error: --{name.replace("_", "-")}: expected a port '
                  f'1..65535, got {getattr(args, name)}', file=sys.stderr)
            return 2
    if not 0.5 <= args.rate <= 50.0:
        print(f'zeppelin-swarm view: error: --rate: expected 0.5..50 Hz, got {args.rate:g}',
              file=sys.stderr)
        return 2
    if args.domain is not None:
        if not 0 <= args.domain <= 232:
            print(f'zeppelin-swarm view: error: --domain: expected 0..232, got {args.domain}',
                  file=sys.stderr)
            return 2
        os.environ['ROS_DOMAIN_ID'] = str(args.domain)
    model, D, ids = _model(args)        # a ZeppelinError: one line, exit 2 (cli.main)

    import foxglove                     # lazy: the view's only user of foxglove-sdk
    from foxglove import messages as fm  # lazy: as above
    from foxglove.channels import SceneUpdateChannel  # lazy: as above

    node = node_api.create_node('view', ['--ros-args'])
    view = ViewNode(node, model, D, ids)

    def handler(req):
        name = req.service_name
        try:
            body = json.loads(req.payload or b'{}')
            fields = request_fields(name, body if isinstance(body, dict) else {})
        except (ValueError, TypeError) as exc:
            return json.dumps(dict(success=False, message=f'{name}: bad request: {exc}')).encode()
        answer = view.request(name, fields)
        node.logger.info(f'{name}: {answer["message"]}')
        return json.dumps(answer).encode()

    ctx = foxglove.Context()
    services = [foxglove.Service(name, schema=foxglove.ServiceSchema(srv), handler=handler)
                for name, srv in VERBS.items()]
    try:
        fg = foxglove.start_server(name='zeppelin-swarm view', host=args.host,
                                   port=args.foxglove_port, context=ctx,
                                   capabilities=[foxglove.Capability.Services],
                                   supported_encodings=['json'], services=services)
    except Exception as exc:            # noqa: BLE001 - the SDK raises its own error types
        print(f'zeppelin-swarm view: error: --foxglove-port {args.foxglove_port}: cannot serve '
              f'the WebSocket ({exc})', file=sys.stderr)
        node.destroy()
        return 2
    writer = None
    if args.record:
        # the SDK's MCAP sink on the server's context: every message logged on the channels
        # below goes to the WebSocket's subscribers and to the file alike (same schemas,
        # encodings, payloads and log times)
        try:
            writer = foxglove.open_mcap(args.record, allow_overwrite=True, context=ctx)
        except Exception as exc:        # noqa: BLE001 - the SDK raises its own error types
            print(f'zeppelin-swarm view: error: --record {args.record}: cannot write it '
                  f'({exc})', file=sys.stderr)
            fg.stop()
            node.destroy()
            return 2
    ch_state = foxglove.Channel(CHANNELS[0], message_encoding='json', context=ctx)
    ch_scene = SceneUpdateChannel(CHANNELS[1], context=ctx)
    ch_metrics = foxglove.Channel(CHANNELS[2], message_encoding='json', context=ctx)
    _Page.config = dict(foxglove_port=fg.port, rate_hz=args.rate)
    try:
        httpd = ThreadingHTTPServer((args.host, args.port), _Page)
    except OSError as exc:
        print(f'zeppelin-swarm view: error: --port {args.port}: {exc.strerror}', file=sys.stderr)
        fg.stop()
        if writer is not None:
            writer.close()
        node.destroy()
        return 2
    httpd.daemon_threads = True
    threading.Thread(target=httpd.serve_forever, name='view-http', daemon=True).start()

    def tick():
        try:
            publish()
        except Exception as exc:        # noqa: BLE001 - a drawing bug must not end the view
            node.warn_once(('tick', type(exc).__name__), f'scene update failed: '
                           f'{type(exc).__name__}: {exc} (further ones are not logged)')

    def publish():
        view._dispatch()
        now = node.now()
        view.check_plan_source(now)
        model.sample(now)
        if not (ch_state.has_sinks() or ch_scene.has_sinks() or ch_metrics.has_sinks()):
            return                      # nobody looks: aggregate, but build nothing
        # the plotted history whole once a second (a page that just connected has it within
        # 1 s), else only the newest points: the page appends them
        ticks[0] += 1
        snap = model.snapshot(now, full_plots=(ticks[0] - 1) % full_every == 0)
        t_ns = time.time_ns()
        if ch_state.has_sinks():
            ch_state.log(json.dumps(snap, separators=(',', ':')), log_time=t_ns)
        if ch_scene.has_sinks():
            ch_scene.log(scene_update(snap, fm), log_time=t_ns)
        if ch_metrics.has_sinks():
            ch_metrics.log(json.dumps(metrics_of(snap)), log_time=t_ns)
    ticks, full_every = [0], max(1, round(args.rate))
    node.timer(1.0 / args.rate, tick)
    node.timer(0.05, view._dispatch)    # service calls go out within 50 ms
    print(f'zeppelin-swarm view: page http://{args.host}:{args.port}/  Foxglove '
          f'ws://{args.host}:{fg.port}  (ROS_DOMAIN_ID={os.environ.get("ROS_DOMAIN_ID", "0")})',
          flush=True)
    try:
        node_api.spin(node)
    finally:
        httpd.shutdown()
        fg.stop()
        if writer is not None:
            writer.close()              # the MCAP's summary and footer: a complete file
    return 0
