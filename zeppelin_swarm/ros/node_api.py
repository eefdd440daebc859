"""The node API every zeppelin_swarm node is written against (``docs/INTERFACES.md``, "ros").

A node's ``main`` looks the same on both backends::

    from zeppelin_swarm.ros import node_api

    def main(args=None):
        node = node_api.create_node('follower', args, doc=__doc__)
        rate = node.declare('rate_hz', 200.0, 'control loop rate [Hz]', lo=1.0, hi=2000.0)
        pub = node.publisher('command', 'zeppelin_swarm_msgs/msg/InputCommand')
        node.subscription('state', 'zeppelin_swarm_msgs/msg/AgentState', on_state, 'sensor')
        node.timer(1.0 / rate, tick)
        node_api.spin(node)          # returns on SIGINT/SIGTERM; the node is destroyed

Backend choice: ``ZEPPELIN_BACKEND=dds`` or ``rclpy`` forces one; otherwise rclpy when it
imports, else DDS. ``argv`` is the process argument list without the program name (default
``sys.argv[1:]``); its ``--ros-args`` are parsed as ROS 2 does. A bad parameter, an unknown one,
or a malformed ``--ros-args`` prints one line and exits with status 2.
"""
import importlib
import os
import re
import sys

from .base import ignore_stop_signals

__all__ = ['backend_name', 'create_node', 'spin', 'spin_once']


def backend_name():
    """``'rclpy'`` or ``'dds'``: the backend :func:`create_node` uses in this process."""
    forced = os.environ.get('ZEPPELIN_BACKEND', '').strip().lower()
    if forced in ('dds', 'rclpy'):
        return forced
    if forced:
        raise ValueError(f'ZEPPELIN_BACKEND: expected dds or rclpy, got {forced!r}')
    try:
        importlib.import_module('rclpy')
    except ImportError:
        return 'dds'
    return 'rclpy'


def _backend():
    return importlib.import_module('.rclpy_backend' if backend_name() == 'rclpy' else '.dds_backend',
                                   __package__)


def _plain(doc):
    """``doc`` without reST markup (``x``, :class:`~a.b.C`), for a terminal."""
    doc = re.sub(r':\w+:`~?([^`]*)`', lambda m: re.split(r'[.\s]', m.group(1).strip())[-1], doc)
    return doc.replace('``', '')


def _print_help(name, doc):
    print(f'usage: {name} [--ros-args [-r __ns:=/uavN] [-p NAME:=VALUE ...] '
          '[--params-file FILE] [--log-level LEVEL]]\n')
    if doc:
        print(_plain(doc).strip() + '\n')
    print('Parameters are given after --ros-args as -p NAME:=VALUE or in a --params-file; a bad '
          'or unknown one\nis reported in one line (exit status 2). Each node\'s parameters: '
          'docs/nodes.md, docs/swarm.md\n(planner), docs/vehicles.md (bridge). SIGINT or SIGTERM '
          'stops the node (exit status 0).')


def create_node(name, argv=None, doc=None):
    """A node called ``name`` (before ``-r __node:=`` remapping) on the chosen backend.

    ``-h`` or ``--help`` before ``--ros-args`` prints a usage line and ``doc`` (the node
    module's docstring) and exits with status 0.
    """
    args = list(sys.argv[1:] if argv is None else argv)
    if {'-h', '--help'} & set(args[:args.index('--ros-args')] if '--ros-args' in args else args):
        _print_help(name, doc)
        raise SystemExit(0)
    mod = _backend()
    return (mod.RclpyNode if backend_name() == 'rclpy' else mod.DdsNode)(name, argv)


def spin(node, until=None):
    """Run the node's callbacks until SIGINT/SIGTERM (or ``node.request_shutdown()``, or
    ``until()`` returning true), then destroy the node. Returns normally (exit status 0); after
    a stop by signal, further SIGINT/SIGTERM are ignored so that the exit stays clean.

    ``node`` may be a list of the process's nodes (a container): one wait set (DDS) or one
    executor (rclpy) runs them all; they are destroyed last first."""
    nodes = list(node) if isinstance(node, (list, tuple)) else [node]
    try:
        importlib.import_module(type(nodes[0]).__module__).spin(node, until)
    except KeyboardInterrupt:       # a SIGINT before the backend had its handler in place
        ignore_stop_signals()
    finally:
        for n in reversed(nodes):
            n.destroy()


def spin_once(node, timeout_s=0.1):
    """Run the callbacks that are ready, waiting up to ``timeout_s``; False once shut down."""
    return importlib.import_module(type(node).__module__).spin_once(node, timeout_s)
