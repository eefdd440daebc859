"""An MCAP file in the form ``ros2 bag record -s mcap`` of Jazzy writes: the one writer of
recordings (the DDS :class:`~.recording.Recorder` and the in-process flight of
``zeppelin-swarm mission --record`` both write through :class:`BagWriter`).

What the file holds (the MCAP ``ros2`` profile, as ``rosbag2_storage_mcap`` writes it):

- header profile ``ros2``;
- one Schema per message type: name ``pkg/msg/Name``, encoding ``ros2msg``, data = the ``.msg``
  text followed, for each nested type in first-seen depth-first order (the dependencies of one
  file sorted by name), by a line of 80 ``=``, a line ``MSG: pkg/Name`` and that type's ``.msg``
  text — the concatenated form rosbag2's local message definition source produces;
- one Channel per topic: the ROS name (``/uav1/state``), message encoding ``cdr``, metadata
  ``offered_qos_profiles`` (the publishers' QoS in rosbag2's YAML, metadata version 8 as Jazzy
  writes it) and ``topic_type_hash`` (``RIHS01_...``);
- one Message per sample: the CDR bytes as a DDS writer sends them (4-byte encapsulation
  header first), ``log_time`` (ns since the epoch, when it was written), ``publish_time`` = the
  message's ``header.stamp`` when its first field is a ``std_msgs/Header`` with a stamp set,
  else ``log_time`` (what rosbag2 stores), ``sequence`` = per-channel count;
- attachments (the mission flown as ``scenario.yaml``, which ``zeppelin-swarm plot`` reads);
- a Metadata record ``rosbag2`` with ``serialized_metadata`` (the bag metadata YAML), so
  ``ros2 bag info`` / ``ros2 bag play`` show the distro, topics and QoS.

Only ``mcap`` and the ``.msg`` files are needed here (no DDS); :func:`.cdr.sample_bytes` encodes a
message of the DDS backend's classes.
"""
import struct
import threading
from dataclasses import dataclass, field
from importlib.metadata import PackageNotFoundError, version

import yaml
from mcap.well_known import MessageEncoding, Profile, SchemaEncoding
from mcap.writer import CompressionType, Writer

from ..errors import ParameterError
from .msgdefs import MsgDefinitionError, find_msg_file, load_spec, split_type_name
from .qos import INFINITE_NS
from .typehash import type_hash

__all__ = ['BagWriter', 'Offer', 'full_definition', 'known_type']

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


def known_type(type_name):
    """Whether a ``.msg`` definition of ``type_name`` can be found here."""
    try:
        load_spec(type_name)
        return True
    except MsgDefinitionError:
        return False


# -- QoS as rosbag2 writes it ---------------------------------------------------------------------
def _rmw_time(ns):
    return dict(_RMW_INF) if ns >= INFINITE_NS else {'sec': ns // 10**9, 'nsec': ns % 10**9}


@dataclass(frozen=True)
class Offer:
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

    @classmethod
    def of_profile(cls, profile):
        """The offer of a writer with a :class:`.qos.QosProfile` of this package."""
        return cls(profile.reliable, profile.transient_local)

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


def _stamp_ns(data):
    """``header.stamp`` (ns) of a CDR sample whose first field is a Header; 0 when unset."""
    if len(data) < 12:
        return 0
    fmt = '<iI' if data[1] & 1 else '>iI'         # encapsulation 00 01: little endian
    sec, nsec = struct.unpack_from(fmt, data, 4)
    return sec * 10**9 + nsec if sec > 0 or nsec > 0 else 0


# -- the file -------------------------------------------------------------------------------------
@dataclass
class _Channel:
    name: str                          # ROS name, /uav1/state
    type_name: str                     # pkg/msg/Name
    offers: list
    id: int
    stamped: bool                      # first field is a std_msgs/Header
    count: int = 0
    first_ns: int = None
    last_ns: int = None


@dataclass
class BagWriter:
    """Write one recording: channels, messages, attachments, then :meth:`finish`.

    Parameters
    ----------
    path : str or os.PathLike
        The ``.mcap`` file, created or overwritten.
    library : str
        What wrote it (the MCAP header's ``library``), after ``zeppelin_swarm-``.

    Raises
    ------
    ParameterError
        The file cannot be created (the message names it).

    Safe to use from two threads (a recorder's drain and its attachments).
    """
    path: str
    library: str = 'recorder'
    channels: dict = field(default_factory=dict)      # ROS name -> _Channel

    def __post_init__(self):
        self.path = str(self.path)
        try:
            self._file = open(self.path, 'wb')
        except OSError as exc:
            raise ParameterError(f'{self.path}: cannot write the recording '
                                 f'({exc.strerror or exc})') from None
        self._lock = threading.Lock()
        self._schemas = {}
        self._writer = Writer(self._file, compression=CompressionType.ZSTD)
        self._writer.start(profile=Profile.ROS2, library=_library(self.library))
        self.started_ns = None

    def channel(self, name, type_name, offers):
        """Register topic ``name`` of ``type_name`` with the publishers' ``offers`` (a list of
        :class:`Offer`) once; later calls only update the offers (the bag metadata's)."""
        with self._lock:
            if name in self.channels:
                self.channels[name].offers = list(offers)
                return self.channels[name]
            if type_name not in self._schemas:
                self._schemas[type_name] = self._writer.register_schema(
                    type_name, SchemaEncoding.ROS2, full_definition(type_name).encode())
            spec = load_spec(type_name)
            cid = self._writer.register_channel(
                topic=name, message_encoding=MessageEncoding.CDR,
                schema_id=self._schemas[type_name],
                metadata={'offered_qos_profiles': _qos_yaml(offers),
                          'topic_type_hash': type_hash(type_name)})
            ch = self.channels[name] = _Channel(
                name, type_name, list(offers), cid,
                bool(spec.fields) and spec.fields[0].type.base == _HEADER)
            return ch

    def write(self, name, data, log_ns, publish_ns=None):
        """One sample of the registered topic ``name``: CDR ``data`` written at ``log_ns``
        (ns since the epoch); ``publish_ns`` default: its header stamp, else ``log_ns``."""
        ch = self.channels[name]
        if publish_ns is None:
            publish_ns = (_stamp_ns(data) if ch.stamped else 0) or log_ns
        with self._lock:
            self._writer.add_message(channel_id=ch.id, log_time=log_ns, publish_time=publish_ns,
                                     data=bytes(data), sequence=ch.count)
            ch.count += 1
            ch.first_ns = log_ns if ch.first_ns is None else min(ch.first_ns, log_ns)
            ch.last_ns = log_ns if ch.last_ns is None else max(ch.last_ns, log_ns)

    def attach(self, name, data, t_ns, media_type='application/yaml'):
        """Store a file as an MCAP attachment (``scenario.yaml``), dated ``t_ns``."""
        with self._lock:
            self._writer.add_attachment(t_ns, t_ns, name, media_type,
                                        data.encode() if isinstance(data, str) else bytes(data))

    def finish(self, started_ns=None):
        """Write the rosbag2 metadata (start: the first message, else ``started_ns``) and close."""
        with self._lock:
            self._writer.add_metadata('rosbag2', {'serialized_metadata':
                                                  self._bag_metadata(started_ns)})
            self._writer.finish()
            self._file.close()

    def counts(self):
        """Messages written per topic."""
        return {name: ch.count for name, ch in sorted(self.channels.items())}

    def _bag_metadata(self, started_ns):
        chans = [c for _, c in sorted(self.channels.items())]
        firsts = [c.first_ns for c in chans if c.first_ns is not None]
        lasts = [c.last_ns for c in chans if c.last_ns is not None]
        start = min(firsts) if firsts else (started_ns or 0)
        dur = (max(lasts) - start) if lasts else 0
        total = sum(c.count for c in chans)
        rel = self.path.rsplit('/', 1)[-1]
        meta = {
            'version': _BAG_VERSION, 'storage_identifier': 'mcap',
            'duration': {'nanoseconds': dur}, 'starting_time': {'nanoseconds_since_epoch': start},
            'message_count': total,
            'topics_with_message_count': [
                {'topic_metadata': {'name': c.name, 'type': c.type_name,
                                    'serialization_format': 'cdr',
                                    'offered_qos_profiles': _qos_yaml(c.offers),
                                    'type_description_hash': type_hash(c.type_name)},
                 'message_count': c.count}
                for c in chans],
            'compression_format': '', 'compression_mode': '',
            'relative_file_paths': [rel],
            'files': [{'path': rel, 'starting_time': {'nanoseconds_since_epoch': start},
                       'duration': {'nanoseconds': dur}, 'message_count': total}],
            'custom_data': {}, 'ros_distro': _ROS_DISTRO,
        }
        return yaml.safe_dump(meta, sort_keys=False)


def _library(what):
    try:
        mine = version('zeppelin_swarm')
    except PackageNotFoundError:
        mine = 'dev'
    return f'zeppelin_swarm-{what}/{mine}; mcap-python/{version("mcap")}'
