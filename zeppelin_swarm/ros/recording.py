"""Record DDS topics to MCAP the way ``ros2 bag record -s mcap`` does, without ROS 2.

The file is written by :class:`.bag.BagWriter` (its docstring says what it holds); per sample,
the CDR bytes exactly as received, ``log_time`` = the DDS source timestamp (ns since the epoch:
when the publisher wrote it; samples are taken in batches, so the recorder's own clock would be
up to 50 ms late; the drain time when the source stamp is missing or ahead of it) and
``publish_time`` the header stamp, else that source timestamp (what rosbag2 stores).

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
import threading
import time
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path

from cyclonedds.core import GuardCondition, InstanceState, Policy, Qos, \
    SampleState, ViewState, WaitSet
from cyclonedds.sub import DataReader
from cyclonedds.util import duration
from cyclonedds._clayer import ddspy_take

from ..errors import ParameterError
from .bag import BagWriter, Offer, full_definition, known_type
from .dds_backend import DdsNode
from .graph import GraphReader
from .msgdefs import ros_type_of_dds
from .topics import SCENARIO_ATTACHMENT
from .typehash import user_data

__all__ = ['Recorder', 'full_definition', 'record_main']

_ANY = SampleState.Any | ViewState.Any | InstanceState.Any
_TAKE_MAX = 256
_DEPTH = 1000                           # reader history: room for bursts between two drains
# Samples are taken in batches every _DRAIN_S s, not one wake-up per sample (~1,000 samples/s
# in a 4-agent flight; a wake-up costs ~0.2 ms CPU on this VM): the recorder's CPU share falls
# from ~0.2 to a few % of a core.
_DRAIN_S = 0.05


@dataclass
class _Topic:
    """One recorded topic: the publishers' offers and the reader adapted to them."""
    name: str                          # ROS name, /uav1/state
    type_name: str                     # pkg/msg/Name
    offers: dict = field(default_factory=dict)     # writer key -> Offer
    reader: object = None
    qos: tuple = None                  # (reliable, transient_local) of the reader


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
        self._stop = threading.Event()
        self._thread = None
        self._bag = self.node = None
        self._channels = {}                # ROS name -> the file's channel (counts), kept after stop
        self.started_ns = self.stopped_ns = None

    # -- life cycle -------------------------------------------------------------------------
    def start(self, thread=True):
        """Open the file, join the domain and start recording (on a thread when ``thread``).

        Raises
        ------
        ParameterError
            The output file cannot be created (the message names it).
        """
        self._bag = BagWriter(self.path, 'recorder')
        self._channels = self._bag.channels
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
        self._bag.attach(name, data, time.time_ns(), media_type)

    def run(self, until=None):
        """Record in the calling thread until :meth:`request_stop` or ``until()`` is true."""
        self._loop(until)

    def request_stop(self):
        """Make the recording loop return (safe from a signal handler or another thread)."""
        self._stop.set()
        if self._bag is not None:
            self._guard.set(True)

    def stop(self):
        """Stop, write the summary and close the file; returns :meth:`summary`."""
        self.request_stop()
        if self._thread is not None:
            self._thread.join()
            self._thread = None
        if self._bag is None:
            return self.summary()
        self.stopped_ns = time.time_ns()
        for t in self.topics.values():             # the offers as they are now, for the metadata
            if t.name in self._bag.channels:
                self._bag.channel(t.name, t.type_name, list(t.offers.values()))
        self._bag.finish(self.started_ns)
        self._bag = None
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
        return {name: self._count(name) for name in sorted(self.topics)}

    def _count(self, name):
        channel = self._channels.get(name)         # (the file's count: one per sample written)
        return 0 if channel is None else channel.count

    def summary(self):
        """``{'path', 'duration_s', 'messages', 'topics': {name: {'type', 'count'}}, 'skipped'}``."""
        end = self.stopped_ns or time.time_ns()
        return {
            'path': self.path,
            'duration_s': (end - self.started_ns) / 1e9 if self.started_ns else 0.0,
            'messages': sum(self._count(n) for n in self.topics),
            'topics': {n: {'type': t.type_name, 'count': self._count(n)}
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
                if tname is None or not known_type(tname):
                    self._skip(ros, f'type {writer.type_name} has no .msg definition here')
                    continue
                topic = self.topics[ros] = _Topic(ros, tname)
            elif tname != topic.type_name:
                self._skip(ros + f' [{tname}]', f'published with a second type besides '
                                                f'{topic.type_name}; only that one is recorded')
                continue
            topic.offers[writer.key] = Offer.of(writer)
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
        self._bag.channel(topic.name, topic.type_name, list(offers))

    def _drop_reader(self, topic):
        if topic.reader is None:
            return
        topic.reader.__del__()
        topic.reader = None

    def _drain(self, topic):
        if topic.reader is None:
            return
        while True:
            samples = ddspy_take(topic.reader._ref, _ANY, _TAKE_MAX)
            if isinstance(samples, int) or not samples:
                return
            now = time.time_ns()
            for data, info in samples:
                if info.valid_data:
                    sent = info.source_timestamp if 0 < info.source_timestamp <= now else now
                    self._bag.write(topic.name, data, sent)
            if len(samples) < _TAKE_MAX:
                return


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
