"""``container``: several of the package's nodes in one process (ROS 2 composition).

Usage::

    container [--ros-args COMMON...] --node NAME [--ros-args ARGS...] [--node NAME ...]

Each ``--node NAME`` (one of ``leader``, ``follower``, ``plant``, ``planner``, ``bridge``,
``ops``) starts a node as its own console script would; it takes the ``--ros-args`` given
before the first ``--node`` (``COMMON``: e.g. ``-r __ns:=/uav1 --params-file F -p
scenario:=S``) and then its own (``ARGS``), so each node keeps its own name, namespace,
parameters and remaps, and the graph (``ros2 node list``, ``zeppelin-swarm node list``, topic
echo) looks as with one process per node. All of them run in one spin loop: on the DDS
backend one wait set, and messages between them are handed over without serialisation
(intra-process; ``docs/middleware.md``, "Containers"); on rclpy one executor (rclpy has no
intra-process delivery: between nodes of the process, rmw_cyclonedds_cpp still serialises).

Examples, one agent (``scripts/run_agent.sh --container`` starts this) and two followers::

    container --ros-args -r __ns:=/uav1 -p scenario:=config/scenarios/hetero4.yaml \\
        --node plant --node follower
    container --ros-args -p scenario:=config/scenarios/hetero4.yaml \\
        --node follower --ros-args -r __ns:=/uav1 --node follower --ros-args -r __ns:=/uav2

Arguments outside ``--ros-args``, an unknown node, no node at all, or two nodes with one fully
qualified name are refused in one line (exit status 2), as a bad parameter of any node is.
SIGINT or SIGTERM stops every node (each writes its exit report), exit status 0.
"""
import importlib
import sys

from ..errors import ParameterError
from ..ros import node_api, rosargs
from ..ros.base import exit_on_parameter_error
from .common import run_nodes

__all__ = ['NODES', 'parse', 'main']

NODES = ('leader', 'follower', 'plant', 'planner', 'bridge', 'ops')
_USAGE = ('usage: container [--ros-args COMMON...] --node NAME [--ros-args ARGS...] '
          '[--node NAME [--ros-args ARGS...] ...]')


def _refuse(text):
    exit_on_parameter_error('container', ParameterError(text))


def _outside_ros_args(args):
    """The arguments of ``args`` that are not inside a ``--ros-args`` block."""
    try:
        return rosargs.parse_ros_args(args).user_args
    except ParameterError:          # reported, naming the node, when the node parses them
        return []


def parse(argv):
    """``[(node, args), ...]`` of a container's command line (``argv`` without the program
    name); each ``args`` is the common ``--ros-args`` followed by the node's own. A
    ParameterError names what is wrong."""
    argv = list(argv)
    cuts = [k for k, a in enumerate(argv) if a == '--node']
    common = argv[:cuts[0]] if cuts else argv
    stray = _outside_ros_args(common)
    if stray:
        raise ParameterError(f'expected --ros-args or --node before the first node, got '
                             f'{" ".join(stray)!r}')
    if not cuts:
        raise ParameterError('no node given (--node NAME; NAME one of ' + ', '.join(NODES) + ')')
    nodes = []
    for k, start in enumerate(cuts):
        part = argv[start + 1:cuts[k + 1] if k + 1 < len(cuts) else len(argv)]
        if not part or part[0].startswith('-'):
            raise ParameterError(f'--node needs a node name (one of {", ".join(NODES)})')
        name, own = part[0], part[1:]
        if name not in NODES:
            raise ParameterError(f'--node {name}: no such node; one of {", ".join(NODES)}')
        stray = _outside_ros_args(own)
        if stray:
            raise ParameterError(f'--node {name}: expected --ros-args, got {" ".join(stray)!r}')
        nodes.append((name, common + own))
    return nodes


def main(args=None):
    argv = list(sys.argv[1:] if args is None else args)
    head = argv[:argv.index('--node')] if '--node' in argv else argv
    if {'-h', '--help'} & set(head[:head.index('--ros-args')] if '--ros-args' in head
                              else head):
        body = __doc__.split('Each ``--node NAME``', 1)[1]
        print(_USAGE + '\n\n' + node_api._plain('Each --node NAME' + body).strip())
        return 0
    try:
        nodes = parse(argv)
    except ParameterError as exc:
        _refuse(f'{exc}\n{_USAGE}')
    taken = {}

    def check(node, name):          # one fully qualified name, one node (rcl only warns)
        if node.fqn in taken:
            _refuse(f'two nodes named {node.fqn} (--node {taken[node.fqn]} and --node {name}); '
                    'give one another namespace or -r __node:=NAME')
        taken[node.fqn] = name

    specs = []
    for name, node_args in nodes:
        module = importlib.import_module(f'{__package__}.{name}')
        specs.append((name, node_args, module.__doc__, module.build))
    return run_nodes(specs, check=check)

if __name__ == '__main__':
    sys.exit(main())
