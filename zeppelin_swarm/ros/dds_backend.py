"""The DDS backend: ROS 2 nodes on bare Cyclone DDS with ROS 2 Jazzy's wire conventions.

What goes on the wire is set out in ``ROS2_WIRE.md``: topic ``/a/b`` is ``rt/a/b``; types are
derived from the ``.msg`` files (:mod:`.idl`); endpoints carry ``typehash=RIHS01_...;`` and the
participant ``enclave=/;`` in USER_DATA; each process announces its nodes with their reader and
writer GIDs on ``ros_discovery_info`` (republished when endpoints change); the participant is
deleted when the last node is destroyed.

Execution is single-threaded like rclpy's executor: :func:`spin` waits on one wait set (all
readers plus a guard condition) until the next timer is due, then runs the callbacks of every
sample taken and of every due timer, in the spinning thread. Nothing runs in DDS threads.

Intra-process delivery: the nodes of one process (a container) share one participant, and a
sample published to a subscription of the same process is handed to it as the message object,
never serialised; it is written to DDS only for readers elsewhere (or a latched writer's late
joiners). Subscriptions' readers ignore the participant's own writers (Cyclone's
``IgnoreLocal.Participant``, as rmw_cyclonedds_cpp sets for rclcpp's intra-process
subscriptions), so no sample comes twice. QoS kept and what differs: ``docs/middleware.md``,
"Containers". A message must not be changed after ``publish`` nor by a subscriber.

Length (~510 lines): the participant's context, its endpoints, timers, wait set and the
intra-process queues share one state and one spin loop; split, each part would reach into it.
"""
import atexit
import collections
import heapq
import math
import os
import signal
import threading
import time
import zlib
from fnmatch import fnmatch

import numpy as np
from cyclonedds.core import DDSException, GuardCondition, InstanceState, Policy, Qos, \
    ReadCondition, SampleState, ViewState, WaitSet
from cyclonedds._clayer import ddspy_write
from cyclonedds.domain import Domain, DomainParticipant
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration

from ..errors import ParameterError
from . import cdr, discovery
from .base import NodeBase, exit_on_parameter_error, ignore_stop_signals
from .dds_matched import matched_count
from .dds_services import Client, Service, valid_samples
from .idl import struct_class
from .msgdefs import MsgDefinitionError
from .qos import profile
from .typehash import user_data

__all__ = ['DdsNode', 'spin', 'spin_once', 'shutdown_all']

_ANY = SampleState.Any | ViewState.Any | InstanceState.Any
ALIGN_S = 0.02          # timers of at most this period share a phase per period (50 Hz and up)


def _dds_qos(qos, type_name, writer):
    p = profile(qos)
    policies = [] if writer else [Policy.IgnoreLocal.Participant]   # local ones: intra-process
    policies += [
        Policy.Reliability.Reliable(duration(infinite=True)) if p.reliable
        else Policy.Reliability.BestEffort,
        Policy.Durability.TransientLocal if p.transient_local else Policy.Durability.Volatile,
        Policy.History.KeepLast(p.history(writer)),
        Policy.DataRepresentation(use_cdrv0_representation=True),
        Policy.Userdata(user_data(type_name)),
    ]
    if writer:
        policies.append(Policy.WriterDataLifecycle(autodispose=False))
        if p.transient_local:
            policies.append(Policy.DurabilityService(0, Policy.History.KeepLast(p.history(True)),
                                                     -1, -1, -1))
    return Qos(*policies)


class _Context:
    """One DDS participant per process and domain, shared by the nodes of the process."""

    def __init__(self, domain_id):
        self.domain_id = domain_id
        xml = discovery.cyclone_config()
        self.domain = Domain(domain_id, xml) if xml else None
        self.participant = DomainParticipant(domain_id, qos=Qos(Policy.Userdata(b'enclave=/;')))
        self.gid = self.participant.guid.bytes
        self.nodes = []
        self.topics = {}
        self.waitset = WaitSet(self.participant)
        self.guard = GuardCondition(self.participant)
        self.waitset.attach(self.guard)
        self.timers = []            # heap of (due, seq, Timer)
        self.phases = {}            # period -> the due time of its first timer (the grid)
        self.subscriptions = []
        self.local = {}             # (topic, type) -> local Subscriptions (intra-process)
        self.local_pubs = {}        # (topic, type) -> local Publishers
        self.local_gen = 0          # bumped when a local subscription comes or goes
        self.local_ready = False    # a local sample waits for a waking subscription
        self.spin_thread = None     # ident of the thread in spin (None: not spinning)
        self.stop = self.closed = False
        self._seq = 0
        info = 'rmw_dds_common/msg/ParticipantEntitiesInfo'
        self._info_cls = struct_class(info)
        self._gid_cls = struct_class('rmw_dds_common/msg/Gid')
        self._node_info_cls = struct_class('rmw_dds_common/msg/NodeEntitiesInfo')
        self._info_writer = DataWriter(self.participant, self.topic('ros_discovery_info', info),
                                       qos=_dds_qos('latched', info, writer=True))

    def topic(self, dds_name, type_name):
        key = (dds_name, type_name)
        if key not in self.topics:
            self.topics[key] = Topic(self.participant, dds_name, struct_class(type_name))
        return self.topics[key]

    def announce(self):
        """Publish the ParticipantEntitiesInfo of every live node of this process."""
        gid = self._gid_cls
        nodes = [self._node_info_cls(
            node_namespace=n.namespace, node_name=n.name,
            reader_gid_seq=[gid(data=s.gid) for s in n.subscriptions]
            + [gid(data=g) for e in n.services + n.clients for g in e.reader_gids],
            writer_gid_seq=[gid(data=p.gid) for p in n.publishers]
            + [gid(data=g) for e in n.services + n.clients for g in e.writer_gids])
            for n in self.nodes]
        self._info_writer.write(self._info_cls(gid=gid(data=self.gid),
                                               node_entities_info_seq=nodes))

    def first_due(self, period):
        """The first due time of a new timer of ``period``: one period from now; for a fast
        timer (period <= ``ALIGN_S``) the first point at least one period away on the grid of
        the process's first timer of that period, so that the control loops of one rate in a
        container (every plant, every follower) fire in one wake-up instead of one each
        (``docs/middleware.md``, "Containers")."""
        now = time.monotonic()
        if period > ALIGN_S:
            return now + period
        anchor = self.phases.setdefault(period, now + period)
        return anchor + period * max(0, math.ceil((now + period - anchor) / period - 1e-9))

    def add_timer(self, timer, wake=True):
        self._seq += 1
        heapq.heappush(self.timers, (timer.due, self._seq, timer))
        if wake:                # a new timer may be due before the wait under way ends
            self.wake()

    def wake(self):
        if not self.closed:
            self.guard.set(True)

    def spin_once(self, timeout_s):
        """Wait up to ``timeout_s`` for data or a timer, run what is ready; False when stopped."""
        if self.stop:
            return False
        self.spin_thread = threading.get_ident()
        while self.timers and self.timers[0][2].cancelled:
            heapq.heappop(self.timers)
        now = time.monotonic()
        wait = timeout_s
        if self.timers:
            wait = min(wait, max(0.0, self.timers[0][0] - now))
        if wait > 0 and not self.local_ready:
            self.waitset.wait(int(wait * 1e9))
        self.guard.set(False)
        self.local_ready = False
        for sub in list(self.subscriptions):
            sub.take_all()
        now = time.monotonic()
        while self.timers and self.timers[0][0] <= now and not self.stop:
            _, _, timer = heapq.heappop(self.timers)
            if timer.cancelled:
                continue
            timer.fire(now)
            self.add_timer(timer, wake=False)
        return not self.stop

    def add_local(self, sub):
        self.local.setdefault((sub.topic, sub.type_name), []).append(sub)
        self.local_gen += 1

    def remove_local(self, sub):
        subs = self.local.get((sub.topic, sub.type_name), [])
        if sub in subs:
            subs.remove(sub)
            self.local_gen += 1

    def local_wake(self):
        """A local sample for a waking subscription: the next wait does not block (and a wait
        under way in the spinning thread ends, when the sample came from another thread)."""
        self.local_ready = True
        if self.spin_thread is not None and threading.get_ident() != self.spin_thread:
            self.wake()

    def close(self):
        """Delete the participant (and with it every entity), so peers forget us at once."""
        self.stop = self.closed = True
        for sub in self.subscriptions:
            try:
                if sub.wakes:
                    self.waitset.detach(sub.condition)
            except Exception:       # noqa: BLE001 - best effort during teardown
                pass
        self.subscriptions.clear()
        self.participant.__del__()
        if self.domain is not None:
            self.domain.__del__()


_contexts = {}
_lock = threading.Lock()


def _context():
    try:
        domain = discovery.domain_id()
    except ValueError as exc:
        raise ParameterError(str(exc)) from None
    with _lock:
        if domain not in _contexts:
            if not _contexts:
                atexit.register(shutdown_all)
            _contexts[domain] = _Context(domain)
        return _contexts[domain]


class _DropFilter:
    """Test hook: drop a fraction of received samples (``ZEPPELIN_DROP_RATE`` etc.)."""

    def __init__(self, fqn, env=None):
        env = os.environ if env is None else env
        self.rate = float(env.get('ZEPPELIN_DROP_RATE', '0') or 0)
        if not 0.0 <= self.rate <= 1.0:
            raise ParameterError(f'ZEPPELIN_DROP_RATE: expected a number in [0, 1], got {self.rate}')
        self.patterns = [p for p in env.get('ZEPPELIN_DROP_TOPICS', '*').split(',') if p]
        seed = int(env.get('ZEPPELIN_DROP_SEED', '0') or 0)
        self.rng = np.random.default_rng([seed, zlib.crc32(fqn.encode())])

    def applies(self, topic):
        return self.rate > 0 and any(fnmatch(topic, p) for p in self.patterns)

    def drop(self):
        return self.rng.random() < self.rate


def message_class(type_name):
    """The DDS type of ``type_name``; a definition that cannot be found or read is a
    configuration error, as a package not built is on rclpy: one line, exit status 2."""
    try:
        return struct_class(type_name)
    except MsgDefinitionError as exc:
        exit_on_parameter_error(type_name, ParameterError(
            f'{exc} (a colcon workspace: source install/setup.bash; ZEPPELIN_MSG_PATH adds '
            'a directory of <pkg>/msg/<Name>.msg)'))


def _matches(writer, reader):
    """DDS's request-offered rule for the two policies our profiles differ in."""
    return (writer.reliable or not reader.reliable) and (writer.transient_local
                                                         or not reader.transient_local)


class Publisher:
    """A typed writer on one topic; ``publish(msg)`` with an instance of the message class.

    The message is handed to the matched subscriptions of this process as it is (see the
    module's "Intra-process delivery") and written to DDS when something outside them reads the
    topic: it must not be changed after ``publish``.
    """

    def __init__(self, node, topic, type_name, qos):
        self.topic, self.type_name, self.qos = topic, type_name, profile(qos).name
        self.profile = p = profile(qos)
        self.msg_class = message_class(type_name)
        self._ctx = ctx = node._ctx
        self._writer = DataWriter(ctx.participant, ctx.topic('rt' + topic, type_name),
                                  qos=_dds_qos(qos, type_name, writer=True))
        self.gid = self._writer.guid.bytes
        # the same XCDR1 bytes as DataWriter.write, serialised by the fast codec (cdr.py)
        self._codec = cdr.codec(self.msg_class) if self._writer._use_version_2 is False else None
        self._local, self._local_gen = (), -1
        # a transient-local writer's last samples, for local subscriptions that come later
        self.history = collections.deque(maxlen=p.history(True)) if p.transient_local else None
        ctx.local_pubs.setdefault((topic, type_name), []).append(self)

    def _match_local(self):
        subs = self._ctx.local.get((self.topic, self.type_name), ())
        self._local = tuple(s for s in subs if _matches(self.profile, s.profile))
        self._local_gen = self._ctx.local_gen

    def publish(self, msg):
        if type(msg) is not self.msg_class:
            raise TypeError(f'{self.topic}: expected a {self.type_name} message, got '
                            f'{type(msg).__name__}')
        if self._local_gen != self._ctx.local_gen:
            self._match_local()
        for sub in self._local:
            sub.deliver(msg)
        if self.history is not None:
            self.history.append(msg)
            self._write(msg)
        elif matched_count(self._writer):            # remote (or raw local) readers
            self._write(msg)

    def _write(self, msg):
        if self._codec is None:
            self._writer.write(msg)
            return
        ret = ddspy_write(self._writer._ref, self._codec.sample(msg))
        if ret < 0:                         # as DataWriter.write reports it
            raise DDSException(ret, f'Occurred while writing sample in {self._writer!r}')

    def close(self):
        pubs = self._ctx.local_pubs.get((self.topic, self.type_name), [])
        if self in pubs:
            pubs.remove(self)

    def local_count(self):
        """Number of matched subscriptions of this process (delivered intra-process)."""
        if self._local_gen != self._ctx.local_gen:
            self._match_local()
        return len(self._local)

    def subscription_count(self):
        """Number of matched readers (for readiness checks): DDS's and this process's."""
        return matched_count(self._writer) + self.local_count()


class Subscription:
    """A typed reader; every sample taken is passed to ``callback(msg)`` by :func:`spin`.

    ``wake=False``: the reader is not in the wait set, so an arriving sample does not wake
    the process; its samples are taken at the next wake-up for any other reason (a timer, a
    woken subscription), before the timers run. For topics a periodic loop only reads the
    newest of (a controller's state, a plant's command): one wake-up per tick instead of two.
    """

    def __init__(self, node, topic, type_name, callback, qos, wake=True):
        self.topic, self.type_name, self.qos = topic, type_name, profile(qos).name
        self.profile = profile(qos)
        self.msg_class = message_class(type_name)
        self._codec = cdr.codec(self.msg_class)
        self.node, self.callback = node, callback
        self._ctx = ctx = node._ctx
        self._queue = collections.deque(maxlen=self.profile.history(False))   # local samples
        self._reader = DataReader(ctx.participant, ctx.topic('rt' + topic, type_name),
                                  qos=_dds_qos(qos, type_name, writer=False))
        self.gid = self._reader.guid.bytes
        self.condition = ReadCondition(self._reader, _ANY)
        self._drop = node._drop.applies(topic)
        self.wakes, self.closed = bool(wake), False
        if self.wakes:
            ctx.waitset.attach(self.condition)
        ctx.subscriptions.append(self)
        ctx.add_local(self)
        if self.profile.transient_local:        # local writers' history, as DDS gives it
            for pub in ctx.local_pubs.get((topic, type_name), ()):
                if pub.history and _matches(pub.profile, self.profile):
                    for msg in pub.history:
                        self.deliver(msg)

    def deliver(self, msg):
        """A sample of a publisher of this process (intra-process, not serialised)."""
        self._queue.append(msg)
        if self.wakes:
            self._ctx.local_wake()

    def take_all(self):
        codec = self._codec
        queue = self._queue
        while queue and not self.closed:
            msg = queue.popleft()
            if self._drop and self.node._drop.drop():
                continue
            self.callback(msg)
        for data, _ in ([] if self.closed else valid_samples(self._reader)):
            if self.closed:                 # its callback destroyed it
                return
            if self._drop and self.node._drop.drop():
                continue
            try:
                msg = codec.decode(data) if codec is not None else None
                if msg is None:
                    msg = self.msg_class.deserialize(data)
            except Exception as exc:    # noqa: BLE001 - any decoding failure is a bad sample
                self.node.reject(self.topic, f'cannot decode a {self.type_name} '
                                             f'({type(exc).__name__})')
                continue
            self.callback(msg)

    def close(self, delete=True):
        """Leave the process's wait set and local delivery; ``delete``: delete the reader."""
        if self.closed:
            return
        self.closed = True
        ctx = self._ctx
        ctx.remove_local(self)
        if self in ctx.subscriptions:
            ctx.subscriptions.remove(self)
            if self.wakes:
                ctx.waitset.detach(self.condition)
        self._queue.clear()
        if delete:
            self._reader.__del__()

    def publisher_count(self):
        """Number of matched writers (for readiness checks): DDS's and this process's."""
        local = sum(_matches(p.profile, self.profile)
                    for p in self._ctx.local_pubs.get((self.topic, self.type_name), ()))
        return matched_count(self._reader) + local


class Timer:
    """A periodic callback on the monotonic clock; missed periods are skipped, not queued."""

    def __init__(self, ctx, period_s, callback):
        if not period_s > 0:
            raise ValueError(f'timer period must be > 0 s, got {period_s}')
        self.period, self.callback, self.cancelled = float(period_s), callback, False
        self.due = ctx.first_due(self.period)
        ctx.add_timer(self)

    def fire(self, now):
        self.callback()
        self.due += self.period
        if self.due <= now:
            self.due += self.period * math.ceil((now - self.due) / self.period + 1e-12)

    def cancel(self):
        self.cancelled = True


class DdsNode(NodeBase):
    """A ROS 2 node on Cyclone DDS. Build it with :func:`zeppelin_swarm.ros.node_api.create_node`."""

    backend = 'dds'

    def __init__(self, name, argv=None):
        super().__init__(name, argv)
        self._ctx = _context()
        self._drop = _DropFilter(self.fqn)
        self.publishers, self.subscriptions, self.timers = [], [], []
        self.services, self.clients = [], []
        self._classes = {}
        self._ctx.nodes.append(self)
        self._ctx.announce()

    # -- endpoints ------------------------------------------------------------------------
    def publisher(self, topic, type_name, qos='default'):
        pub = Publisher(self, self.resolve(topic), type_name, qos)
        self.publishers.append(pub)
        self._ctx.announce()
        return pub

    def subscription(self, topic, type_name, callback, qos='default', wake=True):
        sub = Subscription(self, self.resolve(topic), type_name, callback, qos, wake)
        self.subscriptions.append(sub)
        self._ctx.announce()
        return sub

    def destroy_subscription(self, sub):
        """Remove ``sub`` (as rclpy's ``Node.destroy_subscription``): its callback is not called
        again, also when it is the callback that destroys it. Idempotent."""
        if sub in self.subscriptions:
            self.subscriptions.remove(sub)
            sub.close()
            self._ctx.announce()

    def service(self, name, srv_type, handler):
        """Serve ``name`` (``pkg/srv/Name``): ``handler(request, response) -> response``
        (plain or ``async``) runs in the spinning thread (:mod:`.dds_services`)."""
        srv = Service(self, name, srv_type, handler)
        self.services.append(srv)
        self._ctx.announce()
        return srv

    def client(self, name, srv_type):
        """A client of service ``name`` (:class:`.dds_services.Client`)."""
        cli = Client(self, name, srv_type)
        self.clients.append(cli)
        self._ctx.announce()
        return cli

    def timer(self, period_s, callback):
        t = Timer(self._ctx, period_s, callback)
        self.timers.append(t)
        return t

    def message_class(self, type_name):
        cls = self._classes.get(type_name)      # every stamp and header asks (~2 us saved)
        if cls is None:
            cls = self._classes[type_name] = message_class(type_name)
        return cls

    def request_shutdown(self):
        self._ctx.stop = True
        self._ctx.wake()

    def destroy(self):
        """Remove the node; the last node of the process deletes the DDS participant."""
        ctx = self._ctx
        if self not in ctx.nodes:
            return
        for t in self.timers:
            t.cancel()
        for sub in self.subscriptions:
            sub.close(delete=False)
        for pub in self.publishers:
            pub.close()
        ctx.nodes.remove(self)
        for endpoint in self.services + self.clients:
            endpoint.close()
        if ctx.nodes:
            for ent in [s._reader for s in self.subscriptions] + [p._writer for p in self.publishers]:
                ent.__del__()
            ctx.announce()
        else:
            ctx.close()
            with _lock:
                _contexts.pop(ctx.domain_id, None)


def spin_once(node, timeout_s=0.1):
    """Run ready callbacks of every node of the process (waits up to ``timeout_s``)."""
    return node._ctx.spin_once(timeout_s)


def spin(node, until=None):
    """Run callbacks until SIGINT/SIGTERM, :meth:`DdsNode.request_shutdown` or ``until()``.

    ``node`` may be a list of nodes (a container): the process's one wait set serves them all
    and each has its overrides checked. In the main thread SIGINT and SIGTERM are handled while
    spinning (they stop the loop); after a stop by signal both stay ignored until the process
    ends (:func:`.base.ignore_stop_signals`), otherwise the previous handlers are restored.
    """
    nodes = list(node) if isinstance(node, (list, tuple)) else [node]
    ctx = nodes[0]._ctx
    previous, signalled = {}, []

    def handler(signum, frame):
        signalled.append(signum)
        ctx.stop = True
        ctx.wake()

    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            previous[sig] = signal.signal(sig, handler)
    try:
        for n in nodes:
            n.check_overrides()
        ctx.spinning = True         # a blocking service call inside a callback is refused
        while ctx.spin_once(0.5 if until is None else 0.05):
            if until is not None and until():
                break
    finally:
        ctx.spinning = False
        if signalled:
            ignore_stop_signals()
        else:
            for sig, h in previous.items():
                signal.signal(sig, h)


def shutdown_all():
    """Destroy every node of the process (used at interpreter exit)."""
    for ctx in list(_contexts.values()):
        for n in list(ctx.nodes):
            n.destroy()

