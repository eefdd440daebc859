"""The rclpy backend: the same node API as plain rclpy, for ROS 2 Jazzy machines.

Messages are the classes colcon builds from ``msg_defs`` (package ``zeppelin_swarm_msgs``);
``--ros-args`` are handled by rcl itself; the QoS profiles are those of :mod:`.qos`. Parameter
values are checked with the same rules as on the DDS backend (:mod:`.params`) on top of rclpy's
own descriptor ranges, and undeclared names are refused the same way, so a command line means
the same on both backends. This module imports rclpy at import time: only
:func:`zeppelin_swarm.ros.node_api.create_node` imports it, and only when rclpy is there.
"""
import math
import sys

import rclpy
import rclpy.exceptions
from builtin_interfaces.msg import Time
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.callback_groups import CallbackGroup
from rclpy.exceptions import InvalidHandle
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node as _RosNode
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from ..errors import ParameterError
from . import rosargs
from .base import (OnceMixin, checked_override, checked_set, declared, exit_on_parameter_error,
                   ignore_stop_signals, interrupted, node_names, time_parts)
from .messages import message_class as _message_class
from .params import kind_of
from .qos import profile
from .services import ServiceTimeout, guarded, service_classes, srv_class

__all__ = ['RclpyNode', 'spin', 'spin_once']

_PARAM_TYPE = {'bool': Parameter.Type.BOOL, 'int': Parameter.Type.INTEGER,
               'float': Parameter.Type.DOUBLE, 'str': Parameter.Type.STRING,
               'bool[]': Parameter.Type.BOOL_ARRAY, 'int[]': Parameter.Type.INTEGER_ARRAY,
               'float[]': Parameter.Type.DOUBLE_ARRAY, 'str[]': Parameter.Type.STRING_ARRAY}
_INT_LIMIT = 2**63 - 1


def _rclpy_qos(qos, writer):
    p = profile(qos)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=p.history(writer),
        reliability=ReliabilityPolicy.RELIABLE if p.reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=(DurabilityPolicy.TRANSIENT_LOCAL if p.transient_local
                    else DurabilityPolicy.VOLATILE))


def message_class(type_name):
    """The rclpy class of ``type_name``; a package that is not built (not sourced) is a
    configuration error: one line saying what to build, exit status 2."""
    try:
        return _message_class(type_name)
    except ModuleNotFoundError as exc:
        exit_on_parameter_error(type_name, ParameterError(
            f'{exc.name} cannot be imported: build and source the workspace '
            '(colcon build --base-paths src src/zeppelin_swarm/msg_defs; source '
            'install/setup.bash; README, "On a ROS 2 Jazzy machine")'))
    except AttributeError:          # a package built before this type was added to it
        exit_on_parameter_error(type_name, ParameterError(
            'not in the built message package: rebuild the workspace (colcon build '
            '--base-paths src src/zeppelin_swarm/msg_defs) and source install/setup.bash'))
    except ImportError as exc:      # e.g. message modules built against another numpy
        first = (str(exc).strip().splitlines() or [''])[0]
        exit_on_parameter_error(type_name, ParameterError(
            f'cannot be imported ({first}): run the nodes with the Python ROS was built with, '
            'with its numpy (README, "On a ROS 2 Jazzy machine"), or set ZEPPELIN_BACKEND=dds'))


def _name_error(exc):
    """rclpy's name exceptions (InvalidTopicNameException ...) as the node API's ValueError."""
    return ValueError(str(exc).strip().splitlines()[0] if str(exc).strip() else repr(exc))


class _Publisher:
    def __init__(self, node, topic, type_name, qos):
        try:
            self._pub = node.create_publisher(message_class(type_name), topic,
                                              _rclpy_qos(qos, writer=True))
        except rclpy.exceptions.NameValidationException as exc:
            raise _name_error(exc) from None
        self.topic, self.type_name = self._pub.topic_name, type_name

    def publish(self, msg):
        self._pub.publish(msg)

    def subscription_count(self):
        return self._pub.get_subscription_count()


class _Quiet(CallbackGroup):
    """The callback group of ``wake=False`` subscriptions: never executable, so rclpy's
    executor leaves them out of its wait set (a sample does not wake the process) and never
    takes them; :func:`_take_quiet` does, before every timer callback (as the DDS backend
    takes them at every wake-up, before its timers)."""

    def can_execute(self, entity):
        return False

    def beginning_execution(self, entity):
        return False

    def ending_execution(self, entity):
        pass


_QUIET = _Quiet()
_quiet = []     # the process's wake=False _Subscriptions, oldest first


def _take_quiet():
    for sub in list(_quiet):
        sub.take_all()


class _Subscription:
    def __init__(self, node, topic, type_name, callback, qos, wake=True):
        self._node, self._callback, self.wakes = node, callback, bool(wake)
        try:
            self._sub = node.create_subscription(
                message_class(type_name), topic, callback, _rclpy_qos(qos, writer=False),
                **({} if wake else {'callback_group': _QUIET}))
        except rclpy.exceptions.NameValidationException as exc:
            raise _name_error(exc) from None
        self.topic, self.type_name = self._sub.topic_name, type_name
        self.closed = False
        if not self.wakes:
            _quiet.append(self)

    def close(self):
        """Leave the quiet takes and destroy rclpy's subscription."""
        if not self.closed:
            self.closed = True
            if self in _quiet:
                _quiet.remove(self)
            self._node.destroy_subscription(self._sub)

    def take_all(self):
        """Run the callback on every sample waiting (a ``wake=False`` subscription), as the
        executor's own take does (``Subscription.handle.take_message``)."""
        sub = self._sub
        while not self.closed:
            try:
                with sub.handle:
                    taken = sub.handle.take_message(sub.msg_type, sub.raw)
            except InvalidHandle:           # destroyed (its node is being destroyed)
                return
            if taken is None:
                return
            self._callback(taken[0])

    def publisher_count(self):
        return self._node.count_publishers(self.topic)


_live = []      # RclpyNodes of this process not yet destroyed (the last one shuts rclpy down)
_executor = []  # the process's one SingleThreadedExecutor (all its nodes), made by the first


def _the_executor():
    if not _executor:
        _executor.append(SingleThreadedExecutor())
    return _executor[0]


class _Client:
    """rclpy's client with the node API's ``call`` (spins until the reply; scripts only)."""

    def __init__(self, node, name, srv_type):
        from rclpy.callback_groups import ReentrantCallbackGroup
        self._node = node
        self.Request, self.Response = service_classes(srv_type)
        # reentrant: an async service handler awaiting this client's future must not hold the
        # group the reply is delivered in
        self._cli = node.create_client(srv_class(srv_type), name,
                                       callback_group=ReentrantCallbackGroup())
        self.name, self.srv_type = self._cli.srv_name, srv_type

    def service_is_ready(self):
        return self._cli.service_is_ready()

    def wait_for_service(self, timeout_s=None):
        return self._cli.wait_for_service(timeout_sec=timeout_s)

    def call_async(self, request):
        return self._cli.call_async(request)

    def call(self, request, timeout_s=5.0):
        future = self._cli.call_async(request)
        # the process's executor (a node is in one executor at a time: rclpy's global one
        # would take it out of ours)
        _the_executor().spin_until_future_complete(future, timeout_sec=timeout_s)
        if not future.done():
            self._cli.remove_pending_request(future)
            raise ServiceTimeout(f'{self.name}: no reply within {timeout_s:g} s')
        return future.result()


class RclpyNode(OnceMixin):
    """A ROS 2 node on rclpy. Build it with :func:`zeppelin_swarm.ros.node_api.create_node`.

    Each node takes its own ``--ros-args`` (``cli_args``, global arguments not used), so that
    several nodes of one process are named, remapped and parameterised independently, as on
    the DDS backend; rclpy is initialised by the first node (with that node's arguments, for
    the log level) and shut down when the last one is destroyed.
    """

    backend = 'rclpy'

    def __init__(self, name, argv=None):
        args = sys.argv if argv is None else [sys.argv[0]] + list(argv)
        self._node = None
        try:
            self._args = rosargs.parse_ros_args(args[1:])
            node_names(self._args, name)        # the DDS backend's one-line errors first
            if not rclpy.ok():
                rclpy.init(args=args)
            self._node = _RosNode(name, cli_args=list(args[1:]), use_global_arguments=False)
        except ParameterError as exc:
            exit_on_parameter_error(name, exc)
        except Exception as exc:   # noqa: BLE001 - rcl reports bad --ros-args as RCLError
            exit_on_parameter_error(name, ParameterError(f'--ros-args: {exc}'))
        self.name, self.namespace = self._node.get_name(), self._node.get_namespace()
        self.fqn = self._node.get_fully_qualified_name()
        self.logger = self._node.get_logger()
        self.parameters = {}
        self._stop = False
        self._subs = []
        # wakes a spin that waits without a timeout (see spin) when a shutdown is requested
        self._wake = self._node.create_guard_condition(lambda: None)
        self._once_state()
        _live.append(self)
        # one executor kept for the process, as the DDS backend's one wait set: rclpy.spin_once
        # adds and removes the node on every call, rebuilding the wait set each time (measured
        # on the Jazzy install: follower ticks of ~10 ms instead of < 1 ms)
        _the_executor().add_node(self._node)

    @property
    def user_args(self):
        return list(self._args.user_args)

    def resolve(self, topic):
        try:
            return self._node.resolve_topic_name(topic)
        except (rclpy.exceptions.NameValidationException, RuntimeError) as exc:
            raise _name_error(exc) from None

    def declare(self, name, default, description='', lo=None, hi=None, read_only=True,
                kind=None):
        kind = kind_of(name, default, kind)
        # (a second declaration is refused by rclpy itself: ParameterAlreadyDeclaredException)
        # the override checked by the same rules (and words) as on the DDS backend first
        checked_override(self, name, default, kind, lo, hi)
        desc = ParameterDescriptor(description=description, read_only=read_only)
        if kind == 'float' and (lo is not None or hi is not None):
            desc.floating_point_range = [FloatingPointRange(
                from_value=-math.inf if lo is None else float(lo),
                to_value=math.inf if hi is None else float(hi), step=0.0)]
        elif kind == 'int' and (lo is not None or hi is not None):
            desc.integer_range = [IntegerRange(
                from_value=-_INT_LIMIT if lo is None else int(lo),
                to_value=_INT_LIMIT if hi is None else int(hi), step=0)]
        try:
            param = self._node.declare_parameter(
                name, _PARAM_TYPE[kind] if default is None else default, desc)
            value = param.value
        except Exception as exc:   # noqa: BLE001 - rclpy's Invalid*/Uninitialized exceptions
            exit_on_parameter_error(self.fqn, ParameterError(f'parameter {name!r}: {exc}'))
        return declared(self, name, value, kind, description, lo, hi, read_only)

    def set_parameter(self, name, value):
        """As :meth:`.base.NodeBase.set_parameter`: checked by the node API's rules, then by
        rclpy (its descriptor: read-only, ranges)."""
        ok, reason, value = checked_set(self, name, value)
        if not ok:
            return ok, reason
        result = self._node.set_parameters([Parameter(name, value=value)])[0]
        if not result.successful:
            return False, f'parameter {name!r}: {result.reason}'
        self.parameters[name]['value'] = value
        return True, ''

    def check_overrides(self):
        unknown = sorted({ov.name for ov in self._args.overrides(self.name, self.fqn)
                          if ov.exact and ov.name not in self.parameters})
        if unknown:
            exit_on_parameter_error(self.fqn, ParameterError(
                ', '.join(map(repr, unknown)) + ': unknown parameter(s); this node declares: '
                + ', '.join(sorted(self.parameters))))

    def publisher(self, topic, type_name, qos='default'):
        return _Publisher(self._node, topic, type_name, qos)

    def subscription(self, topic, type_name, callback, qos='default', wake=True):
        """As on the DDS backend: ``wake=False`` (a topic only a timer reads, e.g. a
        controller's state at the plant rate) leaves the subscription out of the executor's
        wait set; its samples are taken just before each timer callback of the process and at
        the end of each :func:`spin_once`. Measured on the Jazzy build here (2 cores, load ~5): a
        node with a 200 Hz timer reading a 400 Hz topic takes 0.25 of a core woken by each
        sample and 0.12 not (the DDS backend: 0.05 / 0.036): an rclpy wake-up costs ~0.3 ms
        (the executor rebuilds its wait set and runs each callback as a task), and follower 1
        of the consensus study was woken ~1,000 times a second by its inputs."""
        sub = _Subscription(self._node, topic, type_name, callback, qos, wake)
        self._subs.append(sub)
        return sub

    def destroy_subscription(self, sub):
        """rclpy's ``Node.destroy_subscription``; also for a ``wake=False`` one. Idempotent."""
        if sub in self._subs:
            self._subs.remove(sub)
            sub.close()

    def service(self, name, srv_type, handler):
        """rclpy's service; ``handler`` as on the DDS backend (guarded, plain or async)."""
        return self._node.create_service(srv_class(srv_type), name,
                                         guarded(self, self.resolve(name), handler))

    def client(self, name, srv_type):
        return _Client(self._node, name, srv_type)

    def timer(self, period_s, callback):
        if not period_s > 0:            # rclpy takes 0 (fires on every spin): the API does not
            raise ValueError(f'timer period must be > 0 s, got {period_s}')

        def fire():
            _take_quiet()               # the samples the timer reads, taken first
            callback()
        return self._node.create_timer(period_s, fire)

    def message_class(self, type_name):
        return message_class(type_name)

    def now(self):
        return self._node.get_clock().now().nanoseconds * 1e-9

    def stamp(self, t=None):
        if t is None:
            return self._node.get_clock().now().to_msg()
        sec, nanosec = time_parts(t)
        return Time(sec=sec, nanosec=nanosec)

    def request_shutdown(self):
        self._stop = True
        if self._node is not None:
            self._wake.trigger()

    def destroy(self):
        if self._node is not None:
            for sub in self._subs:
                if sub in _quiet:
                    _quiet.remove(sub)
            _the_executor().remove_node(self._node)
            self._node.destroy_node()
            self._node = None
            _live.remove(self)
            if not _live:
                _executor.pop().shutdown(timeout_sec=0.0)
                rclpy.try_shutdown()


def spin_once(node, timeout_s=0.1):
    """Run a ready callback of any node of the process (one executor, as the DDS backend's one
    wait set), waiting up to ``timeout_s`` (None: until one is ready) for it, then take the
    ``wake=False`` subscriptions' samples (as the DDS backend does at every wake-up); False
    once shut down (``node`` may be a list: False once any of them asked for it)."""
    _the_executor().spin_once(timeout_sec=timeout_s)
    _take_quiet()
    nodes = node if isinstance(node, (list, tuple)) else (node,)
    return rclpy.ok() and not any(n._stop for n in nodes)


def spin(node, until=None):
    """Spin until shut down (a signal, :meth:`RclpyNode.request_shutdown`) or ``until()``;
    ``node`` may be a list of nodes (a container: all are in the process's one executor, each
    has its overrides checked). Without ``until`` the executor waits without a timeout: its
    spin_once builds an rcl timer for every timed wait (measured here: a node with a 200 Hz
    timer reading a 400 Hz topic, wake=False, took 0.16-0.17 of a core spinning with a 0.5 s
    timeout, 0.09-0.13 without); signals and request_shutdown wake it through guard
    conditions."""
    nodes = list(node) if isinstance(node, (list, tuple)) else [node]
    for n in nodes:
        n.check_overrides()
    try:
        while spin_once(nodes, 0.1 if until is not None else None):
            if until is not None and until():
                break
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception as exc:       # noqa: BLE001
        # a signal's shutdown between the executor's check of the context and its next wait
        # set raises RCLError ("the given context is not valid"): seen on Jazzy, once in ~25
        # SIGTERMs of the conformance case; a SIGINT inside native code comes out wrapped
        # (base.interrupted); either is the stop asked for, not a failure
        if rclpy.ok() and not interrupted(exc):
            raise
    if not rclpy.ok():          # shut down by a signal: keep the exit clean on a second one
        ignore_stop_signals()
