"""The DDS graph (who publishes and subscribes what), read from the DCPS built-in topics.

The cyclonedds 11.0.1 Python binding's own built-in topic readers
(``DataReader(dp, BuiltinTopicDcpsPublication)``) corrupt memory on ``take`` on these machines
(``realloc(): invalid pointer``), so this module reads the same built-in topics through the C
API with loaned samples (``dds_take`` / ``dds_return_loan`` on ``dds_builtintopic_endpoint_t``).
Used by ``zeppelin-swarm topic list|echo|hz`` and the MCAP recorder (which also needs the
offered deadline, lifespan and lease duration, and wakes its wait set on discovery:
:meth:`GraphReader.attach`).
"""
import ctypes as ct
from dataclasses import dataclass

from cyclonedds.builtin import BuiltinTopicDcpsPublication, BuiltinTopicDcpsSubscription
from cyclonedds.core import InstanceState, SampleState, ViewState
from cyclonedds.internal import dds_c_t, load_cyclonedds

from .qos import INFINITE_NS

__all__ = ['Endpoint', 'GraphReader', 'INFINITE_NS']

_lib = load_cyclonedds()


class _CEndpoint(ct.Structure):
    _fields_ = [('key', ct.c_uint8 * 16), ('participant_key', ct.c_uint8 * 16),
                ('participant_instance_handle', ct.c_uint64), ('topic_name', ct.c_char_p),
                ('type_name', ct.c_char_p), ('qos', ct.c_void_p)]


_lib.dds_create_reader.restype = ct.c_int32
_lib.dds_create_reader.argtypes = [ct.c_int32, ct.c_int32, ct.c_void_p, ct.c_void_p]
_lib.dds_take.restype = ct.c_int32
_lib.dds_take.argtypes = [ct.c_int32, ct.POINTER(ct.c_void_p), ct.POINTER(dds_c_t.sample_info),
                          ct.c_size_t, ct.c_uint32]
_lib.dds_return_loan.restype = ct.c_int32
_lib.dds_return_loan.argtypes = [ct.c_int32, ct.POINTER(ct.c_void_p), ct.c_int32]
_lib.dds_qget_userdata.restype = ct.c_bool
_lib.dds_qget_userdata.argtypes = [ct.c_void_p, ct.POINTER(ct.c_void_p), ct.POINTER(ct.c_size_t)]
_lib.dds_qget_reliability.restype = ct.c_bool
_lib.dds_qget_reliability.argtypes = [ct.c_void_p, ct.POINTER(ct.c_int), ct.POINTER(ct.c_int64)]
_lib.dds_qget_durability.restype = ct.c_bool
_lib.dds_qget_durability.argtypes = [ct.c_void_p, ct.POINTER(ct.c_int)]
for _name in ('dds_qget_deadline', 'dds_qget_lifespan'):
    getattr(_lib, _name).restype = ct.c_bool
    getattr(_lib, _name).argtypes = [ct.c_void_p, ct.POINTER(ct.c_int64)]
_lib.dds_qget_liveliness.restype = ct.c_bool
_lib.dds_qget_liveliness.argtypes = [ct.c_void_p, ct.POINTER(ct.c_int), ct.POINTER(ct.c_int64)]
_lib.dds_create_readcondition.restype = ct.c_int32
_lib.dds_create_readcondition.argtypes = [ct.c_int32, ct.c_uint32]
_lib.dds_waitset_attach.restype = ct.c_int32
_lib.dds_waitset_attach.argtypes = [ct.c_int32, ct.c_int32, ct.c_int64]
_lib.dds_free.argtypes = [ct.c_void_p]
_lib.dds_delete.argtypes = [ct.c_int32]

_ALIVE = int(InstanceState.Alive)
_ANY_STATE = int(SampleState.Any | ViewState.Any | InstanceState.Any)
_BATCH = 64


@dataclass(frozen=True)
class Endpoint:
    """One reader or writer seen on the DDS graph."""
    kind: str               # 'writer' | 'reader'
    key: bytes              # its 16-byte GUID (the ROS 2 GID)
    participant: bytes
    topic: str              # DDS topic name, e.g. 'rt/uav1/state'
    type_name: str          # DDS type name, e.g. 'zeppelin_swarm_msgs::msg::dds_::AgentState_'
    user_data: bytes
    reliable: bool
    transient_local: bool
    deadline_ns: int = INFINITE_NS
    lifespan_ns: int = INFINITE_NS
    lease_ns: int = INFINITE_NS         # liveliness lease duration


def _reliable(qos):
    kind, blocking = ct.c_int(), ct.c_int64()
    return bool(qos) and _lib.dds_qget_reliability(qos, ct.byref(kind), ct.byref(blocking)) \
        and kind.value == 1                      # DDS_RELIABILITY_RELIABLE


def _transient_local(qos):
    kind = ct.c_int()
    return bool(qos) and _lib.dds_qget_durability(qos, ct.byref(kind)) and kind.value >= 1


def _duration_ns(qos, getter):
    value = ct.c_int64()
    return value.value if qos and getter(qos, ct.byref(value)) else INFINITE_NS


def _lease_ns(qos):
    kind, lease = ct.c_int(), ct.c_int64()
    return lease.value if qos and _lib.dds_qget_liveliness(qos, ct.byref(kind), ct.byref(lease)) \
        else INFINITE_NS


def _user_data(qos):
    value, size = ct.c_void_p(), ct.c_size_t()
    if not qos or not _lib.dds_qget_userdata(qos, ct.byref(value), ct.byref(size)):
        return b''
    try:
        return ct.string_at(value, size.value) if value.value else b''
    finally:
        if value.value:
            _lib.dds_free(value)


class GraphReader:
    """Keeps the set of live endpoints of a domain up to date (call :meth:`poll`)."""

    def __init__(self, participant):
        self._readers = []
        for kind, topic in (('writer', BuiltinTopicDcpsPublication),
                            ('reader', BuiltinTopicDcpsSubscription)):
            handle = _lib.dds_create_reader(participant._ref, topic._ref, None, None)
            if handle < 0:
                raise RuntimeError(f'cannot read the DDS built-in topics (error {handle})')
            self._readers.append((kind, handle))
        self.endpoints = {}

    def poll(self):
        """Take every pending discovery sample; returns ``self.endpoints`` (GUID → Endpoint)."""
        buf = (ct.c_void_p * _BATCH)()
        info = (dds_c_t.sample_info * _BATCH)()
        for kind, handle in self._readers:
            while True:
                buf[0] = None
                n = _lib.dds_take(handle, buf, info, _BATCH, _BATCH)
                if n <= 0:
                    break
                try:
                    for k in range(n):
                        ep = ct.cast(buf[k], ct.POINTER(_CEndpoint)).contents
                        key = bytes(ep.key)
                        if info[k].valid_data and info[k].instance_state == _ALIVE:
                            self.endpoints[key] = Endpoint(
                                kind, key, bytes(ep.participant_key),
                                (ep.topic_name or b'').decode(), (ep.type_name or b'').decode(),
                                _user_data(ep.qos), _reliable(ep.qos), _transient_local(ep.qos),
                                _duration_ns(ep.qos, _lib.dds_qget_deadline),
                                _duration_ns(ep.qos, _lib.dds_qget_lifespan),
                                _lease_ns(ep.qos))
                        elif info[k].instance_state != _ALIVE:
                            self.endpoints.pop(key, None)
                finally:
                    _lib.dds_return_loan(handle, buf, n)
                if n < _BATCH:
                    break
        return self.endpoints

    def attach(self, waitset):
        """Make ``waitset`` (a ``cyclonedds.core.WaitSet``) wake up when discovery data arrives.

        The read conditions belong to the built-in readers and go with them in :meth:`close`.
        """
        for _, handle in self._readers:
            cond = _lib.dds_create_readcondition(handle, _ANY_STATE)
            if cond < 0 or _lib.dds_waitset_attach(waitset._ref, cond, cond) < 0:
                raise RuntimeError(f'cannot wait on the DDS built-in topics (error {cond})')

    def close(self):
        for _, handle in self._readers:
            _lib.dds_delete(handle)
        self._readers = []
