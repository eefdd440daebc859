"""The node API every zeppelin_swarm node is written against (``docs/INTERFACES.md``, "ros").

A node's ``main`` looks the same on both backends::

    from zeppelin_swarm.ros import node_api

    def main(args=None):
        node = node_api.create_node('follower', args)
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


def create_node(name, argv=None):
    """A node called ``name`` (before ``-r __node:=`` remapping) on the chosen backend."""
    mod = _backend()
    return (mod.RclpyNode if backend_name() == 'rclpy' else mod.DdsNode)(name, argv)


def spin(node, until=None):
    """Run the node's callbacks until SIGINT/SIGTERM (or ``node.request_shutdown()``, or
    ``until()`` returning true), then destroy the node. Returns normally (exit status 0); after
    a stop by signal, further SIGINT/SIGTERM are ignored so that the exit stays clean."""
    try:
        importlib.import_module(type(node).__module__).spin(node, until)
    except KeyboardInterrupt:       # a SIGINT before the backend had its handler in place
        ignore_stop_signals()
    finally:
        node.destroy()


def spin_once(node, timeout_s=0.1):
    """Run the callbacks that are ready, waiting up to ``timeout_s``; False once shut down."""
    return importlib.import_module(type(node).__module__).spin_once(node, timeout_s)
