"""``zeppelin-swarm topic list|echo|hz`` and ``node list``: watch ROS 2 topics and nodes over
DDS without ROS 2.

Like ``ros2 topic list -t``, ``ros2 topic echo`` (samples as YAML, ``---`` between them) and
``ros2 topic hz``, for the topics of this project's nodes (types known from the ``.msg`` files).
Uses the same environment as the nodes: ``ROS_DOMAIN_ID`` (or ``--domain``) and, on machines
without multicast, ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``. ``echo`` and ``hz`` pick the
QoS of the topic's publishers (as ``ros2 topic echo`` does) unless ``--qos`` is given.
``node list`` prints the fully qualified name of every node, as ``ros2 node list`` does: the
nodes each live participant announces on ``ros_discovery_info`` (several per process when
nodes are composed in a container; ``ROS2_WIRE.md``).
"""
import argparse
import math
import os
import sys
import time

from . import rosargs
from .msgdefs import load_spec, ros_type_of_dds

__all__ = ['main', 'node_main', 'node_names', 'to_yaml', 'choose_qos']

_HINT = ('(nothing discovered: on a machine without multicast set '
         'ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, as the nodes do)')


def choose_qos(writers):
    """The reader profile that matches every writer (``latched``, ``default`` or ``sensor``)."""
    if writers and all(w.transient_local for w in writers) and all(w.reliable for w in writers):
        return 'latched'
    if writers and all(w.reliable for w in writers):
        return 'default'
    return 'sensor'


def _scalar(value):
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, float):
        if not math.isfinite(value):
            return '.nan' if math.isnan(value) else ('.inf' if value > 0 else '-.inf')
        text = repr(value)
        mantissa, e, exp = text.partition('e')
        return f'{mantissa}.0e{exp}' if e and '.' not in mantissa else text   # YAML 1.1 float
    if isinstance(value, str):
        return "''" if value == '' else ("'" + value.replace("'", "''") + "'"
                                         if any(c in value for c in ":#{}[],&*!|>'\"%@`")
                                         or value.strip() != value else value)
    return str(value)


def to_yaml(msg, type_name, indent=''):
    """``msg`` as the YAML ``ros2 topic echo`` prints (fields in ``.msg`` order)."""
    lines = []
    for f in load_spec(type_name).fields:
        value = getattr(msg, f.name)
        if f.type.array:
            items = list(value)
            if not items:
                lines.append(f'{indent}{f.name}: []')
                continue
            lines.append(f'{indent}{f.name}:')
            for item in items:
                if f.type.is_primitive:
                    lines.append(f'{indent}- {_scalar(item)}')
                else:
                    sub = to_yaml(item, f.type.base, indent + '  ').split('\n')
                    lines.append(f'{indent}- {sub[0].lstrip()}')
                    lines += sub[1:]
        elif f.type.is_primitive:
            lines.append(f'{indent}{f.name}: {_scalar(value)}')
        else:
            lines.append(f'{indent}{f.name}:')
            lines.append(to_yaml(value, f.type.base, indent + '  '))
    return '\n'.join(lines)


def _node(opts):
    if opts.domain is not None:
        os.environ['ROS_DOMAIN_ID'] = str(opts.domain)
    # lazy: cyclonedds, loaded only by the verbs that talk DDS, after ROS_DOMAIN_ID is set
    from .dds_backend import DdsNode
    from .graph import GraphReader
    node = DdsNode('zeppelin_swarm_topic', [])
    return node, GraphReader(node._ctx.participant)


def _discover(node, graph, seconds, done=lambda eps: False):
    from . import dds_backend           # lazy: cyclonedds (see _node)
    deadline = time.monotonic() + seconds
    while True:
        eps = graph.poll()
        if done(eps) or time.monotonic() >= deadline:
            return eps
        dds_backend.spin_once(node, 0.05)


def _ros_topics(eps, own):
    topics = {}
    for ep in eps.values():
        if ep.participant != own and ep.topic.startswith('rt/'):
            topics.setdefault('/' + ep.topic[3:], set()).add(ros_type_of_dds(ep.type_name)
                                                             or ep.type_name)
    return topics


def _list(opts):
    node, graph = _node(opts)
    try:
        eps = _discover(node, graph, opts.wait)
        topics = _ros_topics(eps, node._ctx.gid)
        if not topics:
            print(_HINT, file=sys.stderr)
        for name in sorted(topics):
            print(f'{name} [{", ".join(sorted(topics[name]))}]' if opts.show_types else name)
    finally:
        graph.close()
        node.destroy()
    return 0


def _subscribe(opts, callback):
    """Resolve the topic's type and QoS from its writers, subscribe, spin until done."""
    from . import dds_backend           # lazy: cyclonedds (see _node)
    topic = rosargs.resolve_name(opts.topic, '/', '/zeppelin_swarm_topic')
    node, graph = _node(opts)
    try:
        def writers(eps):
            return [e for e in eps.values() if e.kind == 'writer' and e.topic == 'rt' + topic
                    and e.participant != node._ctx.gid]
        found = writers(_discover(node, graph, opts.wait, lambda eps: bool(writers(eps))))
        type_name = opts.type or next((ros_type_of_dds(w.type_name) for w in found), None)
        if type_name is None:
            print(f'zeppelin-swarm topic: no publisher of {topic} found within {opts.wait:g} s; '
                  'give --type to wait for one ' + _HINT, file=sys.stderr)
            return 1
        qos = opts.qos or choose_qos(found)
        node.subscription(topic, type_name, lambda m: callback(m, type_name), qos)
        dds_backend.spin(node, until=lambda: callback.done)
    finally:
        graph.close()
        node.destroy()
    return 0


def _echo(opts):
    def show(msg, type_name):
        print(to_yaml(msg, type_name) + '\n---', flush=True)
        show.count += 1
        show.done = opts.once and show.count >= 1 or (opts.count and show.count >= opts.count)
    show.count, show.done = 0, False
    return _subscribe(opts, show)


def _hz(opts):
    stamps = []
    last_print = [time.monotonic()]

    def tick(msg, type_name):
        now = time.monotonic()
        stamps.append(now)
        del stamps[:-opts.window]
        if now - last_print[0] >= 1.0 and len(stamps) > 1:
            last_print[0] = now
            d = [b - a for a, b in zip(stamps, stamps[1:])]
            mean = sum(d) / len(d)
            std = math.sqrt(sum((x - mean) ** 2 for x in d) / len(d))
            print(f'average rate: {1.0 / mean:.3f}\n\tmin: {min(d):.3f}s max: {max(d):.3f}s '
                  f'std dev: {std:.5f}s window: {len(stamps)}', flush=True)
            tick.reports += 1
            tick.done = bool(opts.count and tick.reports >= opts.count)
    tick.reports, tick.done = 0, False
    return _subscribe(opts, tick)


def node_names(node, graph, seconds):
    """Fully qualified names of the nodes of every live participant but ``node``'s own, from
    ``ros_discovery_info`` read for ``seconds``, sorted."""
    from cyclonedds.core import Policy, Qos
    from cyclonedds.sub import DataReader
    from . import dds_backend           # lazy: cyclonedds (see _node)
    ctx = node._ctx
    # unkeyed (one instance for every participant's writer): a deep history keeps each one's
    reader = DataReader(ctx.participant, ctx.topic(
        'ros_discovery_info', 'rmw_dds_common/msg/ParticipantEntitiesInfo'),
        qos=Qos(Policy.Reliability.Reliable(10**9), Policy.Durability.TransientLocal,
                Policy.History.KeepLast(256)))
    infos = {}
    try:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            for sample in reader.take(64):
                infos[bytes(sample.gid.data)] = sample      # the newest of each participant
            dds_backend.spin_once(node, 0.05)
        alive = {ep.participant for ep in graph.poll().values()}
    finally:
        reader.__del__()
    return sorted(rosargs._join(e.node_namespace, e.node_name) for gid, info in infos.items()
                  if gid in alive and gid != ctx.gid for e in info.node_entities_info_seq)


def _node_list(opts):
    node, graph = _node(opts)
    try:
        names = node_names(node, graph, opts.wait)
    finally:
        graph.close()
        node.destroy()
    if not names:
        print(_HINT, file=sys.stderr)
    for name in names:
        print(name)
    return 0


def node_main(argv):
    """``zeppelin-swarm node list [--domain N] [--wait S]``."""
    parser = argparse.ArgumentParser(prog='zeppelin-swarm node',
                                     description='List ROS 2 nodes over DDS without ROS 2.')
    parser.add_argument('--domain', type=int, default=None,
                        help='DDS domain (default: ROS_DOMAIN_ID, else 0)')
    sub = parser.add_subparsers(dest='verb', required=True)
    p = sub.add_parser('list', help='list the nodes (fully qualified names), as ros2 node list')
    p.add_argument('--wait', type=float, default=2.0, help='seconds of discovery (default 2)')
    opts = parser.parse_args(argv)
    return _node_list(opts)


def main(argv):
    parser = argparse.ArgumentParser(prog='zeppelin-swarm topic',
                                     description='List, echo and measure ROS 2 topics over DDS '
                                                 'without ROS 2.')
    parser.add_argument('--domain', type=int, default=None,
                        help='DDS domain (default: ROS_DOMAIN_ID, else 0)')
    sub = parser.add_subparsers(dest='verb', required=True)
    p = sub.add_parser('list', help='list the ROS topics published or subscribed')
    p.add_argument('-t', '--show-types', action='store_true', help='print each topic\'s type')
    p.add_argument('--wait', type=float, default=2.0, help='seconds of discovery (default 2)')
    for verb, help_ in (('echo', 'print the samples of a topic as YAML'),
                        ('hz', 'print the publishing rate of a topic')):
        p = sub.add_parser(verb, help=help_)
        p.add_argument('topic', help='topic name, e.g. /uav1/state')
        p.add_argument('--type', help="message type, e.g. zeppelin_swarm_msgs/msg/AgentState "
                                      '(default: the publishers\')')
        p.add_argument('--qos', choices=('default', 'sensor', 'latched', 'gathered'),
                       help="reader QoS (default: one matching the publishers')")
        p.add_argument('--wait', type=float, default=5.0,
                       help='seconds to wait for a publisher (default 5)')
        p.add_argument('-n', '--count', type=int, default=0,
                       help='stop after N samples (echo) or N reports (hz)')
        if verb == 'echo':
            p.add_argument('--once', action='store_true', help='print one sample and exit')
        else:
            p.add_argument('--window', type=int, default=10000,
                           help='number of samples in the rate window')
    opts = parser.parse_args(argv)
    return {'list': _list, 'echo': _echo, 'hz': _hz}[opts.verb](opts)
