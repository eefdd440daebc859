"""What both backends' nodes share: logger, once-only warnings, bad-message counting, and
(for the DDS backend) ``--ros-args`` handling, declared parameters and name resolution.
"""
import math
import signal
import sys
import threading
import time

from ..errors import ParameterError
from . import rosargs
from .params import check_value, kind_of

__all__ = ['Logger', 'OnceMixin', 'NodeBase', 'exit_on_parameter_error', 'declared',
           'checked_set', 'checked_override', 'node_names', 'ignore_stop_signals', 'interrupted',
           'time_parts']

_LEVELS = {name: i for i, name in enumerate(rosargs.LOG_LEVELS)}
_TIME = 'builtin_interfaces/msg/Time'


class Logger:
    """ROS-style console logger: ``[WARN] [1700000000.123456789] [uav1.follower]: text``."""

    def __init__(self, name, level='info', stream=None):
        self.name, self.stream = name, stream
        self._sites = {}            # (file, line) of a caller -> the severity it logs at
        self.set_level(level)

    def set_level(self, level):
        self.level = _LEVELS[level.lower()]

    def _log(self, level, text):
        # rclpy (7.1.3) raises this when one line of code logs at two severities (its logger
        # keeps a context per call site); refused here too, so the pip-only tests catch it
        caller = sys._getframe(2)
        site = (caller.f_code.co_filename, caller.f_lineno)
        severity = 'warn' if level == 'warning' else level
        if self._sites.setdefault(site, severity) != severity:
            raise ValueError('Logger severity cannot be changed between calls.')
        if _LEVELS[level] >= self.level:
            t = time.time_ns()
            print(f'[{level.upper()}] [{t // 10**9}.{t % 10**9:09d}] [{self.name}]: {text}',
                  file=self.stream or sys.stderr, flush=True)

    def debug(self, text):
        self._log('debug', text)

    def info(self, text):
        self._log('info', text)

    def warn(self, text):
        self._log('warn', text)

    warning = warn

    def error(self, text):
        self._log('error', text)

    def fatal(self, text):
        self._log('fatal', text)


class OnceMixin:
    """``warn_once`` and ``reject``; needs ``self.logger``."""

    def _once_state(self):
        if not hasattr(self, '_warned'):
            self._warned, self.rejected = set(), {}
        return self._warned

    def warn_once(self, key, text):
        """Log ``text`` as a warning the first time ``key`` is seen; True when it was logged."""
        warned = self._once_state()
        if key in warned:
            return False
        warned.add(key)
        self.logger.warn(text)
        return True

    def reject(self, topic, reason):
        """Count a dropped incoming message and log the first one of each (topic, reason).

        Nodes call it for samples they refuse (NaN, wrong length ...); the DDS backend calls it
        for samples it cannot decode. ``node.rejected[(topic, reason)]`` holds the counts.
        """
        self._once_state()
        key = (topic, reason)
        self.rejected[key] = self.rejected.get(key, 0) + 1
        self.warn_once(('reject',) + key,
                       f'dropping a bad message on {topic}: {reason} (further ones are counted '
                       'silently)')

    def rejected_count(self, topic=None):
        """Total rejected messages (on ``topic`` only when given)."""
        self._once_state()
        return sum(n for (t, _), n in self.rejected.items() if topic in (None, t))


def time_parts(t):
    """``(sec, nanosec)`` of a ``builtin_interfaces/Time`` for ``t`` seconds (float), the
    fraction rounded to the nanosecond on its own (``t * 1e9`` as one float would lose
    ~100 ns at today's epoch)."""
    sec = math.floor(t)
    nanosec = int(round((t - sec) * 1e9))
    if nanosec >= 10**9:
        sec, nanosec = sec + 1, nanosec - 10**9
    return int(sec), nanosec


def exit_on_parameter_error(where, exc, logger=None):
    """Print a ParameterError as one line and leave with status 2 (``SystemExit(2)``)."""
    print(f'{where}: error: {exc}', file=sys.stderr, flush=True)
    raise SystemExit(2)


def ignore_stop_signals():
    """Ignore SIGINT and SIGTERM for the rest of the process (main thread only; else a no-op).

    Called once a stop signal has ended ``spin``: the shutdown under way (node destruction,
    exit report, interpreter exit) must end with status 0 when a second Ctrl-C arrives (a
    terminal and a launching script often both send one). A Python-level handler would not
    do: interpreter finalization restores SIG_DFL before the process is gone, and a signal in
    that window kills it (status -2). SIG_IGN survives finalization.
    """
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, signal.SIG_IGN)


def interrupted(exc):
    """Whether ``exc`` is, or was caused by, a KeyboardInterrupt: a SIGINT that arrived in
    native code comes out wrapped (numba's kernels raise SystemError from it; seen on Jazzy
    as a planner's stop at the end of a flight, exit 1 with a traceback)."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, KeyboardInterrupt):
            return True
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return False


def declared(node, name, value, kind, description, lo, hi, read_only, source=''):
    """The value of a parameter being declared on ``node`` (either backend): checked against
    ``kind`` and ``[lo, hi]`` (exit 2 when bad) and entered in ``node.parameters``."""
    try:
        value = check_value(node.fqn, name, value, kind, lo, hi, source)
    except ParameterError as exc:
        exit_on_parameter_error(node.fqn, exc)
    node.parameters[name] = dict(value=value, description=description, lo=lo, hi=hi,
                                 read_only=read_only, kind=kind)
    return value


def checked_set(node, name, value):
    """``(ok, reason, value)`` of setting declared parameter ``name`` of ``node`` to ``value``
    at run time (either backend), by the rules rclpy applies to ``ros2 param set``: the name
    must be declared, not read-only, and the value of the declared type and in range."""
    p = node.parameters.get(name)
    if p is None:
        return False, f'parameter {name!r} is not declared', None
    if p['read_only']:
        return False, f'parameter {name!r} is read-only', None
    try:
        value = check_value(node.fqn, name, value, p['kind'], p['lo'], p['hi'])
    except ParameterError as exc:
        return False, str(exc), None
    return True, '', value


def node_names(args, name):
    """``(name, namespace, fqn)`` of node ``name`` after the ``__node``/``__ns`` rules of the
    parsed ``--ros-args`` ``args``; a ParameterError naming an invalid node name or namespace."""
    node = args.node_remap(name, '__node', args.node_remap(name, '__name', name))
    rosargs.validate_fqn('/' + node, 'node name')
    ns = args.node_remap(name, '__ns', '/')
    namespace = rosargs.validate_fqn('/' + ns.strip('/') if ns.strip('/') else '/', 'namespace')
    return node, namespace, rosargs._join(namespace, node)


def override_of(overrides, name, default):
    """``(value, source)`` of the last of ``overrides`` (rosargs Override list) setting
    ``name``, else ``(default, '')``; tuples become lists."""
    value, source = default, ''
    for ov in overrides:
        if ov.name == name:
            value, source = ov.value, ov.source
    return (list(value) if isinstance(value, tuple) else value), source


def checked_override(node, name, default, kind, lo, hi):
    """The value of ``-p``/params-file override of ``name`` checked by the node API's rules
    (exit 2 with one line when it is bad), or ``default`` when none is given."""
    value, source = override_of(node._args.overrides(node.name, node.fqn), name, default)
    if value is None:
        return None
    try:
        return check_value(node.fqn, name, value, kind, lo, hi, source)
    except ParameterError as exc:
        exit_on_parameter_error(node.fqn, exc)


class NodeBase(OnceMixin):
    """Name, namespace, parameters and logger from ``--ros-args`` (rcl semantics)."""

    def __init__(self, name, argv=None):
        try:
            self._args = rosargs.parse_ros_args(sys.argv[1:] if argv is None else argv)
            self.name, self.namespace, self.fqn = node_names(self._args, name)
            self._overrides = self._args.overrides(self.name, self.fqn)
            self._remaps = self._args.topic_remaps(self.name, self.namespace)
        except ParameterError as exc:
            exit_on_parameter_error(name, exc)
        self.logger = Logger(self.fqn.strip('/').replace('/', '.'),
                             self._args.log_level(self.fqn.strip('/').replace('/', '.')))
        self.parameters = {}
        self._once_state()

    @property
    def user_args(self):
        """The non-ROS command-line arguments."""
        return list(self._args.user_args)

    def resolve(self, topic):
        """Fully qualified name of ``topic`` (relative to the namespace, ``~`` private), remapped."""
        try:
            full = rosargs.resolve_name(topic, self.namespace, self.fqn)
        except ParameterError as exc:
            raise ValueError(str(exc)) from None
        return self._remaps.get(full, full)

    def declare(self, name, default, description='', lo=None, hi=None, read_only=True,
                kind=None):
        """Declare parameter ``name`` and return its value (override or default).

        Exits with status 2 (one line on stderr) when the given value has the wrong type or is
        out of ``[lo, hi]``, when a required parameter (``default=None``) is not given, or when
        ``name`` is declared already (rclpy's ``ParameterAlreadyDeclaredException``, worded as
        rclpy words it).
        """
        if name in self.parameters:
            exit_on_parameter_error(self.fqn, ParameterError(
                f'parameter {name!r}: Parameter(s) already declared: [{name!r}]'))
        kind = kind_of(name, default, kind)
        value, source = override_of(self._overrides, name, default)
        return declared(self, name, value, kind, description, lo, hi, read_only, source)

    def set_parameter(self, name, value):
        """Set a declared parameter at run time; ``(True, '')``, or ``(False, reason)`` when
        rclpy would refuse it too (undeclared, read-only, wrong type, out of range)."""
        ok, reason, value = checked_set(self, name, value)
        if ok:
            self.parameters[name]['value'] = value
        return ok, reason

    def check_overrides(self):
        """Exit 2 when ``-p`` or a node-specific params-file section sets an undeclared name.

        Wildcard sections (``/**``) may hold values for other nodes and are not checked.
        """
        unknown = sorted({ov.name for ov in self._overrides
                          if ov.exact and ov.name not in self.parameters})
        if unknown:
            src = {ov.name: ov.source for ov in self._overrides}
            exit_on_parameter_error(self.fqn, ParameterError(
                ', '.join(f'{n!r} (from {src[n]})' for n in unknown)
                + f': unknown parameter{"s" if len(unknown) > 1 else ""}; this node declares: '
                + ', '.join(sorted(self.parameters))))

    def now(self):
        """ROS time (system clock) in seconds."""
        return time.time()

    def stamp(self, t=None):
        """A ``builtin_interfaces/msg/Time`` of ``t`` (seconds; default now)."""
        if t is None:
            ns = time.time_ns()
            sec, nanosec = ns // 10**9, ns % 10**9
        else:
            sec, nanosec = time_parts(t)
        return self.message_class(_TIME)(sec=sec, nanosec=nanosec)

    def message_class(self, type_name):
        raise NotImplementedError
