"""Record DDS topics to MCAP the way ``ros2 bag record -s mcap`` does, without ROS 2.

What the file holds (the MCAP ``ros2`` profile, as ``rosbag2_storage_mcap`` of Jazzy writes it):

- header profile ``ros2``;
- one Schema per message type: name ``pkg/msg/Name``, encoding ``ros2msg``, data = the ``.msg``
  text followed, for each nested type in first-seen depth-first order (the dependencies of one
  file sorted by name), by a line of 80 ``=``, a line ``MSG: pkg/Name`` and that type's ``.msg``
  text — the concatenated form rosbag2's local message definition source produces;
- one Channel per topic: the ROS name (``/uav1/state``), message encoding ``cdr``, metadata
  ``offered_qos_profiles`` (the publishers' QoS in rosbag2's YAML, metadata version 8 as Jazzy
  writes it) and ``topic_type_hash`` (``RIHS01_...``);
- one Message per sample: the CDR bytes exactly as received (with the 4-byte encapsulation
  header), ``log_time`` = the DDS source timestamp (ns since the epoch: when the publisher wrote
  it; samples are taken in batches, so the recorder's own clock would be up to 50 ms late;
  the drain time when the source stamp is missing or ahead of it), ``publish_time`` = the message's
  ``header.stamp`` when its first field is a ``std_msgs/Header`` with a stamp set, else the DDS
  source timestamp (what rosbag2 stores), ``sequence`` = per-channel count;
- a Metadata record ``rosbag2`` with ``serialized_metadata`` (the bag metadata YAML), so
  ``ros2 bag info`` / ``ros2 bag play`` show the distro, topics and QoS.

Which topics: DDS built-in discovery (``DCPSPublication``, read by :class:`.graph.GraphReader`)
reports every writer on the domain;
each ``rt/...`` topic whose type is ``pkg::msg::dds_::Name_`` with a ``.msg`` this package can
find (:mod:`.msgdefs`) and whose ROS name matches one of the requested names or fnmatch patterns
(default: all) gets a reader whose QoS is adapted to the offers as rosbag2 does (reliable only
if every publisher is, transient local only if every publisher is; a later, weaker offer makes
the reader re-subscribe weaker). Topics of unknown types are listed once and skipped.

Use it in-process::

    rec = Recorder('run.mcap', ['/uav*/state', '/uav1/reference']).start()
    ...                                   # the recorder drains DDS on its own thread
    summary = rec.stop()                  # {'path', 'duration_s', 'topics': {name: (type, n)}}

or as ``zeppelin-swarm record [-o FILE.mcap] [--duration S] [TOPIC ...]``.
The recorder is a DDS-backend node named ``recorder`` (it shows in ``ros2 node list``); on a
ROS 2 machine ``ros2 bag record -s mcap`` does the same job.
"""
import argparse
import fnmatch
import os
import signal
import struct
import threading
import time
from dataclasses import dataclass, field
from datetime import datetime
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

import yaml
from cyclonedds.core import GuardCondition, InstanceState, Policy, Qos, \
    SampleState, ViewState, WaitSet
from cyclonedds.sub import DataReader
from cyclonedds.util import duration
from cyclonedds._clayer import ddspy_take
from mcap.well_known import MessageEncoding, Profile, SchemaEncoding
from mcap.writer import CompressionType, Writer

from ..errors import ParameterError
from .dds_backend import DdsNode
from .graph import INFINITE_NS, GraphReader
from .msgdefs import MsgDefinitionError, find_msg_file, load_spec, ros_type_of_dds, split_type_name
from .topics import SCENARIO_ATTACHMENT
from .typehash import type_hash, user_data

__all__ = ['Recorder', 'full_definition', 'record_main']

_ANY = SampleState.Any | ViewState.Any | InstanceState.Any
_TAKE_MAX = 256
_DEPTH = 1000                           # reader history: room for bursts between two drains
# Samples are taken in batches every _DRAIN_S s, not one wake-up per sample (~1,000 samples/s
# in a 4-agent flight; a wake-up costs ~0.2 ms CPU on this VM): the recorder's CPU share falls
# from ~0.2 to a few % of a core.
_DRAIN_S = 0.05
_RMW_INF = {'sec': 9223372036, 'nsec': 854775807}   # RMW_DURATION_INFINITE as rosbag2 writes it
_SEPARATOR = '=' * 80 + '\n'
_HEADER = 'std_msgs/msg/Header'
_ROS_DISTRO = 'jazzy'
_BAG_VERSION = 8                        # rosbag2 metadata version of Jazzy (integer QoS enums)


# -- what goes in the schema --------------------------------------------------------------------
def _short(type_name):
    package, name = split_type_name(type_name)
    return f'{package}/{name}'


def full_definition(type_name):
    """The ``ros2msg`` schema text of ``type_name``: its ``.msg`` plus every nested definition.

    The root file's text, then for each dependency not yet included — depth first, each file's
    dependencies in sorted ``pkg/Name`` order — ``'\\n'``, 80 ``=``, ``MSG: pkg/Name`` and the
    dependency's own text (with its dependencies after it), as ``ros2 bag record`` stores it.
    """
    seen = set()

    def text_of(tname):
        text = find_msg_file(tname).read_text()
        deps = sorted({_short(f.type.base) for f in load_spec(tname).fields
                       if not f.type.is_primitive})
        for dep in deps:
            if dep not in seen:
                seen.add(dep)
                text += '\n' + _SEPARATOR + f'MSG: {dep}\n' + text_of(dep)
        return text
    return text_of(type_name)


def _known(type_name):
    try:
        load_spec(type_name)
        return True
    except MsgDefinitionError:
        return False


# -- QoS as rosbag2 writes it ---------------------------------------------------------------------
def _rmw_time(ns):
    return dict(_RMW_INF) if ns >= INFINITE_NS else {'sec': ns // 10**9, 'nsec': ns % 10**9}


@dataclass(frozen=True)
class _Offer:
    """The QoS a publisher offers, in the terms rosbag2 stores (rmw enum values)."""
    reliable: bool
    transient_local: bool
    deadline_ns: int = INFINITE_NS
    lifespan_ns: int = INFINITE_NS
    lease_ns: int = INFINITE_NS

    @classmethod
    def of(cls, writer):
        """The offer of a discovered writer (a :class:`.graph.Endpoint`)."""
        return cls(writer.reliable, writer.transient_local, writer.deadline_ns,
                   writer.lifespan_ns, writer.lease_ns)

    def as_rosbag2(self):
        # rmw enums: history UNKNOWN=3 (not discoverable; rmw reports depth 0), reliability
        # RELIABLE=1 / BEST_EFFORT=2, durability TRANSIENT_LOCAL=1 / VOLATILE=2, liveliness
        # AUTOMATIC=1.
        return {'history': 3, 'depth': 0, 'reliability': 1 if self.reliable else 2,
                'durability': 1 if self.transient_local else 2,
                'deadline': _rmw_time(self.deadline_ns), 'lifespan': _rmw_time(self.lifespan_ns),
                'liveliness': 1, 'liveliness_lease_duration': _rmw_time(self.lease_ns),
                'avoid_ros_namespace_conventions': False}


def _qos_yaml(offers):
    return yaml.safe_dump([o.as_rosbag2() for o in offers], sort_keys=False)


# -- one recorded topic ---------------------------------------------------------------------------
@dataclass
class _Topic:
    name: str                          # ROS name, /uav1/state
    type_name: str                     # pkg/msg/Name
    offers: dict = field(default_factory=dict)     # writer key -> _Offer
    reader: object = None
    qos: tuple = None                  # (reliable, transient_local) of the reader
    channel: int = None
    count: int = 0
    stamped: bool = False              # first field is a std_msgs/Header
    first_ns: int = None
    last_ns: int = None


def _stamp_ns(data):
    """``header.stamp`` (ns) of a CDR sample whose first field is a Header; 0 when unset."""
    if len(data) < 12:
        return 0
    fmt = '<iI' if data[1] & 1 else '>iI'         # encapsulation 00 01: little endian
    sec, nsec = struct.unpack_from(fmt, data, 4)
    return sec * 10**9 + nsec if sec > 0 or nsec > 0 else 0


class Recorder:
    """Record topics of the DDS domain (``ROS_DOMAIN_ID``) into an MCAP file.

    Parameters
    ----------
    path : str or os.PathLike
        Output ``.mcap`` file (created or overwritten by :meth:`start`).
    topics : list of str, optional
        ROS topic names or fnmatch patterns of them (``/uav*/state``); a name without a leading
        ``/`` is taken from the root. Default: every topic discovered.
    node_name : str
        Name of the recorder's node.
    argv : list of str, optional
        ``--ros-args`` for the node (namespace, log level); default none.
    """

    def __init__(self, path, topics=None, node_name='recorder', argv=None):
        self.path = str(path)
        self.patterns = ['/' + t.lstrip('/') for t in (topics or ['*'])]
        self._node_name, self._argv = node_name, list(argv or [])
        self.topics = {}                   # ROS name -> _Topic
        self.skipped = {}                  # ROS name -> why not recorded
        self._schemas = {}                 # type -> schema id
        self._stop = threading.Event()
        self._lock = threading.Lock()         # the MCAP writer is used by two threads
        self._thread = None
        self._writer = self._file = self.node = None
        self.started_ns = self.stopped_ns = None

    # -- life cycle -------------------------------------------------------------------------
    def start(self, thread=True):
        """Open the file, join the domain and start recording (on a thread when ``thread``).

        Raises
        ------
        ParameterError
            The output file cannot be created (the message names it).
        """
        try:
            self._file = open(self.path, 'wb')
        except OSError as exc:
            raise ParameterError(f'{self.path}: cannot write the recording '
                                 f'({exc.strerror or exc})') from None
        self._writer = Writer(self._file, compression=CompressionType.ZSTD)
        self._writer.start(profile=Profile.ROS2, library=_library())
        self.node = DdsNode(self._node_name, self._argv)
        participant = self.node._ctx.participant
        self._participant = participant
        self._waitset = WaitSet(participant)
        self._guard = GuardCondition(participant)
        self._waitset.attach(self._guard)
        self._graph = GraphReader(participant)
        self._graph.attach(self._waitset)
        self._writers = {}                 # GUID -> Endpoint of the writers handled so far
        self.started_ns = time.time_ns()
        if thread:
            self._thread = threading.Thread(target=self._loop, name='recorder', daemon=True)
            self._thread.start()
        return self

    def attach(self, name, data, media_type='application/yaml'):
        """Store a file in the recording as an MCAP attachment (e.g. the mission scenario as
        ``scenario.yaml``, which ``zeppelin-swarm plot`` reads). Call between start and stop."""
        now = time.time_ns()
        with self._lock:
            self._writer.add_attachment(now, now, name, media_type,
                                        data.encode() if isinstance(data, str) else bytes(data))

    def run(self, until=None):
        """Record in the calling thread until :meth:`request_stop` or ``until()`` is true."""
        self._loop(until)

    def request_stop(self):
        """Make the recording loop return (safe from a signal handler or another thread)."""
        self._stop.set()
        if self._writer is not None:
            self._guard.set(True)

    def stop(self):
        """Stop, write the summary and close the file; returns :meth:`summary`."""
        self.request_stop()
        if self._thread is not None:
            self._thread.join()
            self._thread = None
        if self._writer is None:
            return self.summary()
        self.stopped_ns = time.time_ns()
        with self._lock:
            self._writer.add_metadata('rosbag2', {'serialized_metadata': self._bag_metadata()})
            self._writer.finish()
            self._file.close()
            self._writer = None
        for t in self.topics.values():
            self._drop_reader(t)
        self._graph.close()
        self._waitset.detach(self._guard)
        self.node.destroy()
        return self.summary()

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()

    # -- results ----------------------------------------------------------------------------
    @property
    def counts(self):
        """Messages recorded so far per topic (read from another thread: a snapshot)."""
        return {name: t.count for name, t in sorted(self.topics.items())}

    def summary(self):
        """``{'path', 'duration_s', 'messages', 'topics': {name: {'type', 'count'}}, 'skipped'}``."""
        end = self.stopped_ns or time.time_ns()
        return {
            'path': self.path,
            'duration_s': (end - self.started_ns) / 1e9 if self.started_ns else 0.0,
            'messages': sum(t.count for t in self.topics.values()),
            'topics': {n: {'type': t.type_name, 'count': t.count}
                       for n, t in sorted(self.topics.items())},
            'skipped': dict(sorted(self.skipped.items())),
        }

    # -- the loop ---------------------------------------------------------------------------
    def _loop(self, until=None):
        while not self._stop.is_set():
            self._waitset.wait(duration(seconds=_DRAIN_S))
            self._guard.set(False)
            self._discover()
            for t in list(self.topics.values()):
                self._drain(t)
            if until is not None and until():
                break
        for t in list(self.topics.values()):       # what arrived before the stop
            self._drain(t)

    def _discover(self):
        writers = {k: e for k, e in self._graph.poll().items() if e.kind == 'writer'}
        if writers.keys() == self._writers.keys():
            return
        for key in self._writers.keys() - writers.keys():
            for topic in self.topics.values():         # a writer left
                topic.offers.pop(key, None)
        new = [e for k, e in writers.items() if k not in self._writers]
        self._writers = writers
        for writer in new:
            name, tname = writer.topic, ros_type_of_dds(writer.type_name)
            if not name.startswith('rt/'):
                continue
            ros = '/' + name[3:]
            if not any(fnmatch.fnmatchcase(ros, p) for p in self.patterns):
                continue
            topic = self.topics.get(ros)
            if topic is None:
                if tname is None or not _known(tname):
                    self._skip(ros, f'type {writer.type_name} has no .msg definition here')
                    continue
                topic = self.topics[ros] = _Topic(ros, tname)
                topic.stamped = bool(load_spec(tname).fields) and \
                    load_spec(tname).fields[0].type.base == _HEADER
            elif tname != topic.type_name:
                self._skip(ros + f' [{tname}]', f'published with a second type besides '
                                                f'{topic.type_name}; only that one is recorded')
                continue
            topic.offers[writer.key] = _Offer.of(writer)
            self._subscribe(topic)

    def _skip(self, ros, why):
        if ros not in self.skipped:
            self.skipped[ros] = why
            self.node.logger.warn(f'not recording {ros}: {why}')

    def _subscribe(self, topic):
        """(Re)create the reader when the offers call for weaker QoS than it has."""
        offers = topic.offers.values()
        want = (all(o.reliable for o in offers), all(o.transient_local for o in offers))
        if topic.qos is not None and (topic.qos[0] <= want[0] and topic.qos[1] <= want[1]):
            return
        if topic.reader is not None:
            self._drain(topic)
            self._drop_reader(topic)
        reliable, tl = want
        qos = Qos(Policy.Reliability.Reliable(duration(infinite=True)) if reliable
                  else Policy.Reliability.BestEffort,
                  Policy.Durability.TransientLocal if tl else Policy.Durability.Volatile,
                  Policy.History.KeepLast(_DEPTH),
                  Policy.DataRepresentation(use_cdrv0_representation=True),
                  Policy.Userdata(user_data(topic.type_name)))
        dds_topic = self.node._ctx.topic('rt' + topic.name, topic.type_name)
        topic.reader = DataReader(self._participant, dds_topic, qos=qos)
        topic.qos = want
        if topic.channel is None:
            with self._lock:
                topic.channel = self._writer.register_channel(
                    topic=topic.name, message_encoding=MessageEncoding.CDR,
                    schema_id=self._schema(topic.type_name),
                    metadata={'offered_qos_profiles': _qos_yaml(offers),
                              'topic_type_hash': type_hash(topic.type_name)})

    def _drop_reader(self, topic):
        if topic.reader is None:
            return
        topic.reader.__del__()
        topic.reader = None

    def _schema(self, type_name):
        if type_name not in self._schemas:
            self._schemas[type_name] = self._writer.register_schema(
                type_name, SchemaEncoding.ROS2, full_definition(type_name).encode())
        return self._schemas[type_name]

    def _drain(self, topic):
        if topic.reader is None:
            return
        while True:
            samples = ddspy_take(topic.reader._ref, _ANY, _TAKE_MAX)
            if isinstance(samples, int) or not samples:
                return
            now = time.time_ns()
            with self._lock:
                for data, info in samples:
                    if not info.valid_data:
                        continue
                    sent = info.source_timestamp if 0 < info.source_timestamp <= now else now
                    published = (_stamp_ns(data) if topic.stamped else 0) or sent
                    self._writer.add_message(channel_id=topic.channel, log_time=sent,
                                             publish_time=published, data=bytes(data),
                                             sequence=topic.count)
                    topic.count += 1
                    topic.first_ns = topic.first_ns or now
                    topic.last_ns = now
            if len(samples) < _TAKE_MAX:
                return

    # -- rosbag2 metadata -------------------------------------------------------------------
    def _bag_metadata(self):
        firsts = [t.first_ns for t in self.topics.values() if t.first_ns]
        lasts = [t.last_ns for t in self.topics.values() if t.last_ns]
        start = min(firsts) if firsts else self.started_ns
        dur = (max(lasts) - start) if lasts else 0
        total = sum(t.count for t in self.topics.values())
        rel = self.path.rsplit('/', 1)[-1]
        meta = {
            'version': _BAG_VERSION, 'storage_identifier': 'mcap',
            'duration': {'nanoseconds': dur}, 'starting_time': {'nanoseconds_since_epoch': start},
            'message_count': total,
            'topics_with_message_count': [
                {'topic_metadata': {'name': t.name, 'type': t.type_name,
                                    'serialization_format': 'cdr',
                                    'offered_qos_profiles': _qos_yaml(t.offers.values()),
                                    'type_description_hash': type_hash(t.type_name)},
                 'message_count': t.count}
                for _, t in sorted(self.topics.items()) if t.channel is not None],
            'compression_format': '', 'compression_mode': '',
            'relative_file_paths': [rel],
            'files': [{'path': rel, 'starting_time': {'nanoseconds_since_epoch': start},
                       'duration': {'nanoseconds': dur}, 'message_count': total}],
            'custom_data': {}, 'ros_distro': _ROS_DISTRO,
        }
        return yaml.safe_dump(meta, sort_keys=False)


def _library():
    try:
        mine = version('zeppelin_swarm')
    except PackageNotFoundError:
        mine = 'dev'
    return f'zeppelin_swarm-recorder/{mine}; mcap-python/{version("mcap")}'


# -- command --------------------------------------------------------------------------------------
def record_main(argv):
    """Record topics of the DDS domain (ROS_DOMAIN_ID) to MCAP until Ctrl-C or --duration."""
    ap = argparse.ArgumentParser(prog='zeppelin-swarm record', description=record_main.__doc__)
    ap.add_argument('topics', nargs='*', metavar='TOPIC',
                    help='topic names or fnmatch patterns, e.g. /uav1/state "/uav*/reference" '
                         '(default: every topic discovered)')
    ap.add_argument('-o', '--output', metavar='FILE.mcap',
                    help='output file (default: recording_YYYYmmdd_HHMMSS.mcap here)')
    ap.add_argument('--duration', type=float, metavar='S',
                    help='stop after S seconds (default: run until Ctrl-C)')
    ap.add_argument('--scenario', metavar='FILE.yaml', help='the scenario flown, attached as '
                    f'{SCENARIO_ATTACHMENT} (what `zeppelin-swarm plot` reads)')
    ap.add_argument('--attach', action='append', default=[], metavar='FILE',
                    help='store FILE as an attachment under its base name; repeatable')
    opts = ap.parse_args(argv)
    if opts.duration is not None and not opts.duration > 0:
        ap.error(f'--duration: expected a number of seconds > 0, got {opts.duration}')
    path = opts.output or datetime.now().strftime('recording_%Y%m%d_%H%M%S.mcap')
    attachments = []
    given = [('--scenario', opts.scenario, SCENARIO_ATTACHMENT)] if opts.scenario else []
    for flag, name, stored in given + [('--attach', n, os.path.basename(n)) for n in opts.attach]:
        try:
            attachments.append((stored, Path(name).read_bytes()))
        except OSError as exc:
            raise ParameterError(f'{flag} {name}: cannot read ({exc.strerror or exc})') from None
    rec = Recorder(path, opts.topics)
    rec.start(thread=False)
    for name, data in attachments:
        rec.attach(name, data, 'application/yaml' if name.endswith(('.yaml', '.yml'))
                   else 'application/octet-stream')
    previous = {sig: signal.signal(sig, lambda *_: rec.request_stop())
                for sig in (signal.SIGINT, signal.SIGTERM)}
    deadline = None if opts.duration is None else time.monotonic() + opts.duration
    print(f'recording to {path} (Ctrl-C stops)', flush=True)
    try:
        rec.run(until=None if deadline is None else (lambda: time.monotonic() >= deadline))
    finally:
        summary = rec.stop()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    _print_summary(summary)
    return 0


def _print_summary(s):
    print(f'{s["path"]}: {s["messages"]} messages on {len(s["topics"])} topics '
          f'in {s["duration_s"]:.1f} s')
    width = max((len(n) for n in s['topics']), default=0)
    for name, t in s['topics'].items():
        print(f'  {name:<{width}}  {t["count"]:>7}  {t["type"]}')
    for name, why in s['skipped'].items():
        print(f'  not recorded: {name}: {why}')
