"""``--ros-args`` parsing, parameter files and name resolution, as ROS 2 (rcl) does them.

Used by the DDS backend; the rclpy backend leaves all of this to rcl. Supported::

    node [args] --ros-args [-p NAME:=VALUE | --param NAME:=VALUE       (VALUE read as YAML)
                            | --params-file FILE
                            | -r __ns:=/uav1 | -r __node:=NAME | -r FROM:=TO   (also --remap)
                            | --log-level LEVEL | --log-level NAME:=LEVEL
                            | -e ENCLAVE | --enclave ENCLAVE | --disable-rosout-logs ...] [--] [args]

``NAME`` and remap rules may be prefixed with a node name (``follower:rate_hz:=500``) to apply to
that node only, as in rcl. Parameter files use the ROS 2 format::

    /**:                      # every node
      ros__parameters: {rate_hz: 200}
    /uav1/follower:           # that node ("uav1: follower:" nested keys mean the same)
      ros__parameters: {agent_id: 1, control: {epsilon: 0.1}}   # nested → control.epsilon

Keys are matched against the node's fully qualified name with rcl's wildcards: ``/**`` any
number of name tokens (zero included), ``/*`` exactly one.

Precedence is rcl's (measured on Jazzy, test_backend_conformance.py): every value belongs to a
*section* keyed by a node name or pattern, sections keep the position where they first appear
(on the command line, and in a file in file order), and a later value in the same section
replaces an earlier one. ``-p name:=value`` belongs to section ``/**``; ``-p node:name:=value``
to ``/node`` (so it reaches a node of that name in the root namespace only). A node takes the
sections that match its name in that order, later sections winning. Hence a ``-p`` does *not*
win over a file's ``/uav1/plant`` section when the file has a ``/**`` section before it (the
``-p`` joins that earlier section), but does when the file has none.
"""
import re
from dataclasses import dataclass, field

import yaml

from ..errors import ParameterError

__all__ = ['RosArgs', 'parse_ros_args', 'resolve_name', 'validate_fqn', 'LOG_LEVELS',
           'load_params_file', 'node_key_matches', 'params_file_sections']

LOG_LEVELS = ('debug', 'info', 'warn', 'error', 'fatal')
_IGNORED_FLAGS = {'--disable-rosout-logs', '--enable-rosout-logs', '--disable-stdout-logs',
                  '--enable-stdout-logs', '--disable-external-lib-logs',
                  '--enable-external-lib-logs'}
_IGNORED_WITH_VALUE = {'-e', '--enclave', '--log-file-name', '--log-config-file'}
_TOKEN = r'[A-Za-z_][A-Za-z0-9_]*'


@dataclass
class Override:
    """One parameter value from ``-p`` or a params file."""
    name: str
    value: object
    source: str             # '-p' or the params file path
    exact: bool             # addressed to this node (not through a wildcard key)


@dataclass
class RosArgs:
    """The parsed ``--ros-args`` of a process (before they are applied to one node)."""
    user_args: list = field(default_factory=list)
    params: list = field(default_factory=list)       # (node_prefix or None, name, value) / files
    remaps: list = field(default_factory=list)       # (node_prefix or None, from, to)
    log_levels: list = field(default_factory=list)   # (logger name or None, level)

    def node_remap(self, node_name, key, default):
        """Value of ``__ns`` / ``__node`` remapping for a node originally called ``node_name``."""
        value = default
        for prefix, src, dst in self.remaps:
            if src == key and prefix in (None, node_name):
                value = dst
        return value

    def overrides(self, node_name, fqn):
        """Parameter values for the node ``fqn`` in application order (list of Override; the
        last one of a name wins), by rcl's precedence (module docstring)."""
        sections = {}               # key -> {name: Override}, in order of first appearance
        for item in self.params:
            if item[0] == 'file':
                for key, values in params_file_sections(item[1]):
                    section = sections.setdefault(key, {})
                    for name, value in values:
                        section[name] = Override(name, value, item[1], '*' not in key)
            else:
                _, prefix, name, value = item
                key = '/**' if prefix is None else '/' + prefix
                sections.setdefault(key, {})[name] = Override(name, value, '-p', True)
        return [ov for key, section in sections.items() if node_key_matches(key, fqn)
                for ov in section.values()]

    def topic_remaps(self, node_name, namespace):
        """``{resolved_from: resolved_to}`` for topic names, for this node."""
        rules = {}
        fqn = _join(namespace, node_name)
        for prefix, src, dst in self.remaps:
            if src.startswith('__') or prefix not in (None, node_name):
                continue
            rules[resolve_name(src, namespace, fqn)] = resolve_name(dst, namespace, fqn)
        return rules

    def log_level(self, logger_name):
        level = 'info'
        for name, lvl in self.log_levels:
            if name in (None, logger_name):
                level = lvl
        return level


def parse_ros_args(argv):
    """Split ``argv`` (without the program name) into user and ROS arguments.

    Raises
    ------
    ParameterError
        An unknown ``--ros-args`` flag, a missing value, an unreadable ``-p`` value or log level.
    """
    out = RosArgs()
    argv = list(argv or [])
    i, in_ros = 0, False
    while i < len(argv):
        arg = argv[i]
        i += 1
        if arg == '--ros-args':
            in_ros = True
            continue
        if not in_ros:
            out.user_args.append(arg)
            continue
        if arg == '--':
            in_ros = False
            continue

        def value():
            nonlocal i
            if i >= len(argv) or argv[i] == '--':
                raise ParameterError(f'--ros-args: {arg} needs a value')
            i += 1
            return argv[i - 1]

        if arg in ('-p', '--param'):
            prefix, name, text = _split_rule(value(), arg)
            try:
                parsed = yaml.safe_load(text) if text != '' else ''
            except yaml.YAMLError:
                raise ParameterError(f'--ros-args: -p {name}: cannot read value {text!r} as YAML') from None
            out.params.append(('p', prefix, name, parsed))
        elif arg == '--params-file':
            out.params.append(('file', value()))
        elif arg in ('-r', '--remap'):
            out.remaps.append(_split_rule(value(), arg))
        elif arg == '--log-level':
            text = value()
            name, _, level = text.rpartition(':=') if ':=' in text else (None, '', text)
            if level.lower() not in LOG_LEVELS:
                raise ParameterError(f'--ros-args: --log-level: expected one of '
                                     f'{", ".join(LOG_LEVELS)}, got {level!r}')
            out.log_levels.append((name or None, level.lower()))
        elif arg in _IGNORED_WITH_VALUE:
            value()
        elif arg not in _IGNORED_FLAGS:
            raise ParameterError(f'--ros-args: unknown argument {arg!r}')
    return out


def _split_rule(text, flag):
    """``[node:]from:=to`` → ``(node or None, from, to)``."""
    if ':=' not in text:
        raise ParameterError(f'--ros-args: {flag} expects NAME:=VALUE, got {text!r}')
    lhs, rhs = text.split(':=', 1)
    prefix = None
    if ':' in lhs:
        prefix, lhs = lhs.split(':', 1)
    if not lhs:
        raise ParameterError(f'--ros-args: {flag} expects NAME:=VALUE, got {text!r}')
    return prefix, lhs, rhs


def _join(namespace, name):
    return namespace.rstrip('/') + '/' + name


def validate_fqn(name, what='name'):
    """Refuse names that ROS 2 would refuse (tokens of letters, digits, underscores)."""
    if not re.fullmatch(rf'(/{_TOKEN})+|/', name) or '//' in name:
        raise ParameterError(f'{what} {name!r} is not a valid ROS name (expected tokens of '
                             'letters, digits and underscores separated by "/")')
    return name


def resolve_name(name, namespace, node_fqn):
    """Fully qualified topic name of ``name`` for a node (rcl rules).

    ``/x`` absolute; ``x`` relative to ``namespace``; ``~`` / ``~/x`` private (under the node's
    own name); ``{node}`` and ``{ns}`` / ``{namespace}`` substitutions.
    """
    node_name = node_fqn.rsplit('/', 1)[1]
    name = (name.replace('{node}', node_name).replace('{namespace}', namespace)
            .replace('{ns}', namespace))
    if name == '~':
        name = node_fqn
    elif name.startswith('~/'):
        name = _join(node_fqn, name[2:])
    elif not name.startswith('/'):
        name = _join(namespace, name)
    return validate_fqn(name, 'topic')


def node_key_matches(key, fqn):
    """Does a params-file node key (``/**``, ``/ns/*``, ``node``) address the node ``fqn``?"""
    if not key.startswith('/'):
        key = '/' + key
    pattern = ''
    for part in re.split(r'(/\*\*|/\*)', key):
        if part == '/**':
            pattern += rf'(/{_TOKEN})*'
        elif part == '/*':
            pattern += rf'/{_TOKEN}'
        else:
            pattern += re.escape(part)
    return re.fullmatch(pattern, fqn) is not None


def params_file_sections(path):
    """The sections of a ROS 2 parameter file in file order: ``[(key, [(name, value)])]``,
    keys with a leading ``/`` (nested node keys joined), names flattened with dots.

    Raises
    ------
    ParameterError
        The file cannot be read or is not in the ROS 2 parameter-file format.
    """
    try:
        with open(path) as f:
            data = yaml.safe_load(f)
    except OSError as exc:
        raise ParameterError(f'--params-file {path}: cannot read file ({exc.strerror})') from None
    except yaml.YAMLError:
        raise ParameterError(f'--params-file {path}: not valid YAML') from None
    if not isinstance(data, dict):
        raise ParameterError(f'{path}: expected a mapping of node names to "ros__parameters:"')
    out = []

    def walk(mapping, prefix):
        for key, value in mapping.items():
            if key == 'ros__parameters':
                if not isinstance(value, dict):
                    raise ParameterError(f'{path}: {prefix}.ros__parameters: expected a mapping')
                out.append(('/' + prefix.lstrip('/'), list(_flatten(value, ''))))
            elif isinstance(value, dict):
                walk(value, f'{prefix.rstrip("/")}/{key.lstrip("/")}' if prefix else str(key))
            else:
                raise ParameterError(f'{path}: {prefix or "/"}: key {key!r} is neither a node '
                                     'name nor ros__parameters')

    walk(data, '')
    return out


def load_params_file(path, fqn):
    """The overrides that a ROS 2 parameter file alone gives the node ``fqn``, in application
    order (see :meth:`RosArgs.overrides` for several sources)."""
    return RosArgs(params=[('file', path)]).overrides(fqn.rsplit('/', 1)[-1], fqn)


def _flatten(mapping, prefix):
    for key, value in mapping.items():
        name = f'{prefix}.{key}' if prefix else str(key)
        if isinstance(value, dict):
            yield from _flatten(value, name)
        else:
            yield name, value
