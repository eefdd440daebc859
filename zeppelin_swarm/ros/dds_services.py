"""ROS 2 services on bare Cyclone DDS, as Jazzy's ``rmw_cyclonedds_cpp`` puts them on the wire.

The facts (``ROS2_WIRE.md``, "Services"; ``docs/middleware.md``, "Services"):

- service ``/a/b`` is a request topic ``rq/a/bRequest`` and a reply topic ``rr/a/bReply``;
  types ``pkg::srv::dds_::Name_Request_`` / ``Name_Response_``, each a flat final struct
  ``{client_guid: uint64, seq: int64, <fields>}`` (:func:`~zeppelin_swarm.ros.idl.
  service_wire_class`), XCDR1;
- all four endpoints use the services QoS: reliable (infinite blocking), volatile, keep-last
  10, automatic liveliness with an infinite lease, writers not auto-disposing, XCDR1 only;
- USER_DATA ``serviceid=<id>;typehash=<hash of the half>;`` on the service's request reader and
  reply writer, ``clientid=<id>;typehash=...;`` on a client's request writer and reply reader,
  the same id on both endpoints of one service or client;
- a client puts its request writer's instance handle in ``client_guid`` and a process-wide
  counter (from 1) in ``seq``; the service copies both into the reply; every client of a
  service receives every reply and keeps those with its own ``client_guid`` and a pending seq;
- before its first reply to a request writer the service waits (up to ``CLIENT_MATCH_S``) until
  its reply writer has matched a reader with that writer's ``clientid`` (cached per
  publication handle), so that a volatile reply is not sent before the client can hear it;
- a client is ready when a request reader and a reply writer are matched and, if any matched
  request reader carries a ``serviceid``, a matched reply writer carries the same one.

Requests and replies are taken in the spinning thread, like subscriptions (they sit in the
process's wait set). Handlers run there too; a coroutine handler is driven by the futures it
awaits (the futures of :meth:`Client.call_async`), so a service may call other services.
"""
import itertools
import threading
import time

from cyclonedds.core import InstanceState, Policy, Qos, ReadCondition, SampleState, ViewState
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration
from cyclonedds._clayer import ddspy_take

from .dds_matched import matched_handles
from .idl import service_wire_class
from .msgdefs import split_service_name
from .services import ServiceTimeout, guarded
from .typehash import type_hash

__all__ = ['Service', 'Client', 'Future', 'service_qos', 'endpoint_id', 'id_text', 'next_seq',
           'valid_samples', 'CLIENT_MATCH_S']

_ANY = SampleState.Any | ViewState.Any | InstanceState.Any
_TAKE_MAX = 64
_MASK64 = 2**64 - 1

#: How long a service waits for its reply writer to match a new requester's reply reader (rmw
#: waits 100 ms and then drops the reply; here the reply is written anyway after the wait).
CLIENT_MATCH_S = 0.1

_seq = itertools.count(1)
_seq_lock = threading.Lock()


def valid_samples(reader):
    """``(data, info)`` of every valid sample the reader holds now (serialized bytes; taken in
    batches of ``_TAKE_MAX``); subscriptions and services alike."""
    while True:
        samples = ddspy_take(reader._ref, _ANY, _TAKE_MAX)
        if isinstance(samples, int) or not samples:
            return
        for data, info in samples:
            if info.valid_data:
                yield data, info
        if len(samples) < _TAKE_MAX:
            return


def next_seq():
    """The next request sequence number of this process (shared by every client, from 1)."""
    with _seq_lock:
        return next(_seq)


def id_text(gid16):
    """An endpoint id as rmw prints it: hex bytes joined by ``.``, the first padded to 2."""
    return '.'.join([f'{gid16[0]:2x}'] + [f'{b:x}' for b in gid16[1:]])


def endpoint_id(ctx):
    """A new 16-byte service/client id: the participant's GUID prefix and a big-endian counter."""
    ctx.endpoint_ids = getattr(ctx, 'endpoint_ids', 0) + 1
    return id_text(ctx.gid[:12] + ctx.endpoint_ids.to_bytes(4, 'big'))


def service_qos(user_data, writer):
    """``rmw_qos_profile_services_default`` as Cyclone policies, with ``user_data``."""
    policies = [
        Policy.Reliability.Reliable(duration(infinite=True)),
        Policy.Durability.Volatile,
        Policy.History.KeepLast(10),
        Policy.Liveliness.Automatic(duration(infinite=True)),
        Policy.DataRepresentation(use_cdrv0_representation=True),
        Policy.Userdata(user_data),
    ]
    if writer:
        policies.append(Policy.WriterDataLifecycle(autodispose=False))
    return Qos(*policies)


def _user_data_id(endpoint, key):
    """The ``key=`` value (``serviceid``/``clientid``) in a discovered endpoint's USER_DATA."""
    try:
        data = endpoint.qos[Policy.Userdata].data.decode('ascii', 'replace')
    except Exception:       # noqa: BLE001 - no USER_DATA, or not text: no id
        return None
    for item in data.split(';'):
        name, _, value = item.partition('=')
        if name == key:
            return value
    return None


def _halves(srv_type):
    package, name = split_service_name(srv_type)
    return f'{package}/srv/{name}_Request', f'{package}/srv/{name}_Response'


def _topic(ctx, dds_name, wire_class):
    """The participant's one Topic of ``dds_name`` with a service half's wire struct."""
    key = (dds_name, wire_class.__ros_type__ + '#wire')
    if key not in ctx.topics:
        ctx.topics[key] = Topic(ctx.participant, dds_name, wire_class)
    return ctx.topics[key]


class _Endpoints:
    """What a Service and a Client share: names, types, the topic pair and the wait-set hookup."""

    def __init__(self, node, name, srv_type, role):
        ctx = node._ctx
        self.node, self.ctx = node, ctx
        self.name = node.resolve(name)
        self.srv_type = srv_type
        req_half, resp_half = _halves(srv_type)
        self.Request, self.Response = service_wire_class(req_half), service_wire_class(resp_half)
        self.id = endpoint_id(ctx)
        rq = _topic(ctx, 'rq' + self.name + 'Request', self.Request)
        rr = _topic(ctx, 'rr' + self.name + 'Reply', self.Response)
        ud = lambda half: f'{role}={self.id};typehash={type_hash(half)};'.encode('ascii')  # noqa: E731
        if role == 'serviceid':
            self._reader = DataReader(ctx.participant, rq, qos=service_qos(ud(req_half), False))
            self._writer = DataWriter(ctx.participant, rr, qos=service_qos(ud(resp_half), True))
        else:
            self._writer = DataWriter(ctx.participant, rq, qos=service_qos(ud(req_half), True))
            self._reader = DataReader(ctx.participant, rr, qos=service_qos(ud(resp_half), False))
        self.reader_gids = [self._reader.guid.bytes]
        self.writer_gids = [self._writer.guid.bytes]
        self.condition = ReadCondition(self._reader, _ANY)
        self.wakes = True
        ctx.waitset.attach(self.condition)
        ctx.subscriptions.append(self)

    def _samples(self, cls):
        """Every valid sample now readable, decoded (bad ones counted with ``node.reject``)."""
        for data, info in valid_samples(self._reader):
            try:
                sample = cls.deserialize(data)
            except Exception as exc:    # noqa: BLE001 - any decoding failure is a bad sample
                half = 'request' if cls is self.Request else 'reply'
                self.node.reject(self.name, f'cannot decode a {self.srv_type} {half} '
                                            f'({type(exc).__name__})')
                continue
            yield sample, info

    def close(self):
        """Leave the wait set and delete both endpoints (the node is being destroyed)."""
        if self in self.ctx.subscriptions:
            self.ctx.subscriptions.remove(self)
            self.ctx.waitset.detach(self.condition)
        if not self.ctx.closed:
            self._reader.__del__()
            self._writer.__del__()


class Service(_Endpoints):
    """A service server: ``handler(request, response) -> response`` (plain or ``async``)."""

    def __init__(self, node, name, srv_type, handler):
        super().__init__(node, name, srv_type, 'serviceid')
        self.handler = guarded(node, self.name, handler)
        self._clients_ok = set()        # publication handles whose reply reader has matched
        self.served = 0

    def take_all(self):
        for request, info in self._samples(self.Request):
            self._serve(request, info.publication_handle)

    def _serve(self, request, handle):
        coro = self.handler(request, self.Response())

        def step(_=None):
            try:
                future = coro.send(None)
            except StopIteration as done:
                self._reply(done.value, request, handle)
                return
            future.add_done_callback(step)      # resumed when the awaited reply is taken

        step()

    def _reply(self, response, request, handle):
        if type(response) is not self.Response:
            self.node.warn_once(('service-type', self.name), f'service {self.name}: the handler '
                                f'returned a {type(response).__name__}, not a {self.srv_type} '
                                'response; answering with a default one')
            response = self.Response()
        response.client_guid, response.seq = request.client_guid, request.seq
        self._await_client(handle)
        self._writer.write(response)
        self.served += 1

    def _await_client(self, handle):
        """Wait (once per request writer) for the reply writer to match its client's reader."""
        if handle in self._clients_ok:
            return
        try:
            cid = _user_data_id(self._reader.get_matched_publication_data(handle), 'clientid')
        except Exception:       # noqa: BLE001 - the writer is gone already: nothing to wait for
            cid = None
        deadline = time.monotonic() + CLIENT_MATCH_S
        while cid is not None:
            for h in matched_handles(self._writer):
                try:
                    if _user_data_id(self._writer.get_matched_subscription_data(h),
                                     'clientid') == cid:
                        cid = None
                        break
                except Exception:   # noqa: BLE001 - a reader that left meanwhile
                    continue
            else:
                if time.monotonic() > deadline:
                    self.node.warn_once(('reply-unmatched', self.name), f'service {self.name}: '
                                        f'the reply reader of client {cid} has not matched '
                                        f'after {CLIENT_MATCH_S:g} s; replying anyway')
                    break
                time.sleep(0.001)
        self._clients_ok.add(handle)


class Future:
    """The reply to one request: ``done()``, ``result()``, ``add_done_callback(fn(future))``,
    and ``await future`` inside an ``async`` handler (as rclpy's ``Future``)."""

    def __init__(self):
        self._done, self._result, self._callbacks = False, None, []

    def done(self):
        return self._done

    def result(self):
        """The response, or None while not done."""
        return self._result

    def set_result(self, value):
        if self._done:
            return                      # e.g. a reply after a timeout that resolved it
        self._result, self._done = value, True
        callbacks, self._callbacks = self._callbacks, []
        for fn in callbacks:
            fn(self)

    def add_done_callback(self, fn):
        if self._done:
            fn(self)
        else:
            self._callbacks.append(fn)

    def __await__(self):
        while not self._done:
            yield self
        return self._result


class Client(_Endpoints):
    """A service client. ``Request``/``Response`` are the classes of the service's halves."""

    def __init__(self, node, name, srv_type):
        super().__init__(node, name, srv_type, 'clientid')
        self.guid = self._writer.instance_handle & _MASK64
        self._pending = {}

    def service_is_ready(self):
        """rmw's rule: a request reader and a reply writer matched, with the same serviceid
        when the request readers carry one."""
        readers = matched_handles(self._writer)
        writers = matched_handles(self._reader)
        if not readers or not writers:
            return False
        sids = {_user_data_id(self._writer.get_matched_subscription_data(h), 'serviceid')
                for h in readers} - {None}
        if not sids:
            return True
        return any(_user_data_id(self._reader.get_matched_publication_data(h), 'serviceid')
                   in sids for h in writers)

    def wait_for_service(self, timeout_s=None):
        """True once :meth:`service_is_ready` (polled; matching runs in DDS threads)."""
        deadline = None if timeout_s is None else time.monotonic() + timeout_s
        while not self.service_is_ready():
            if deadline is not None and time.monotonic() > deadline:
                return False
            time.sleep(0.005)
        return True

    def call_async(self, request):
        """Send ``request``; the :class:`Future` is done when its reply is taken by spin."""
        if type(request) is not self.Request:
            raise TypeError(f'{self.name}: expected a {self.srv_type} request, got '
                            f'{type(request).__name__}')
        request.client_guid, request.seq = self.guid, next_seq()
        future = Future()
        self._pending[request.seq] = future
        self._writer.write(request)
        return future

    def take_all(self):
        for reply, _ in self._samples(self.Response):
            if reply.client_guid != self.guid:
                continue                    # another client's reply (every client gets all)
            future = self._pending.pop(reply.seq, None)
            if future is not None:
                future.set_result(reply)

    def call(self, request, timeout_s=5.0):
        """Send ``request`` and spin the process's nodes until its reply (scripts and tests;
        inside a callback use ``await client.call_async(...)``). Raises ServiceTimeout."""
        if getattr(self.ctx, 'spinning', False):
            raise RuntimeError(f'{self.name}: call() inside a callback would block the spin; '
                               'use "await client.call_async(request)" in an async handler')
        future = self.call_async(request)
        deadline = time.monotonic() + timeout_s
        self.ctx.spinning = True
        try:
            while not future.done():
                left = deadline - time.monotonic()
                if left <= 0:
                    self._pending.pop(request.seq, None)
                    raise ServiceTimeout(f'{self.name}: no reply within {timeout_s:g} s')
                if not self.ctx.spin_once(min(left, 0.05)):
                    raise ServiceTimeout(f'{self.name}: the node shut down before the reply')
        finally:
            self.ctx.spinning = False
        return future.result()
