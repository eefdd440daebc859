"""Reading ROS 2 ``.msg`` files: the single source of every message layout.

The DDS backend builds its wire types from these specs (:mod:`zeppelin_swarm.ros.idl`), the
REP 2011 type hash is computed from them (:mod:`zeppelin_swarm.ros.typehash`), and the topic tool
prints samples field by field from them. Nothing else restates a message's fields.

Where definitions are found (first hit wins, in this order):

1. any directory listed in ``ZEPPELIN_MSG_PATH`` (``:``-separated) holding ``<pkg>/msg/<Name>.msg``;
2. ``zeppelin_swarm_msgs``: ``msg_defs/msg`` of the source tree (``../../msg_defs`` from this
   package), else ``<prefix>/share/zeppelin_swarm/msg_defs/msg`` as ``setup.py`` installs it
   (the prefix of the running Python, of this installed package, or of ``AMENT_PREFIX_PATH``:
   a colcon install is ``install/zeppelin_swarm``);
3. the standard ROS 2 Jazzy interfaces this project uses (``std_msgs``, ``builtin_interfaces``,
   ``geometry_msgs``, ``nav_msgs``, ``visualization_msgs``, ``rmw_dds_common``):
   ``zeppelin_swarm/ros/interfaces/<pkg>/msg/<Name>.msg`` shipped with this package;
4. any package of ``AMENT_PREFIX_PATH`` (a sourced ROS 2 workspace): ``<prefix>/share/<pkg>/msg``,
   where rosidl installs an interface package's definitions.

Services (``pkg/srv/Name``) are found the same way with ``srv`` for ``msg`` (``msg_defs/srv``,
``interfaces/std_srvs/srv``); a ``.srv`` file is a request and a response definition split by a
``---`` line, and each half is a message of its own, ``pkg/srv/Name_Request`` and
``pkg/srv/Name_Response``, as rosidl generates them: :func:`load_spec` reads those names too.

Grammar (the subset of the ROS 2 interface definition used by ROS 2 message files)::

    # comment
    TYPE NAME [DEFAULT]          field
    TYPE NAME=VALUE              constant (primitive or string TYPE)
    TYPE := BASE | BASE[] | BASE[N] | BASE[<=N]      BASE := primitive | string<=N | pkg/Name | Name
"""
import ast
import functools
import os
import re
import sys
from dataclasses import dataclass
from pathlib import Path

__all__ = ['PRIMITIVES', 'FieldType', 'Field', 'Constant', 'MsgSpec', 'MsgDefinitionError',
           'split_type_name', 'split_service_name', 'ros_type_of_dds', 'find_msg_file',
           'find_srv_file', 'load_spec', 'load_service', 'ServiceSpec', 'parse_msg',
           'dependencies']

#: ROS 2 primitive type names (rosidl_adapter) → their size in bytes (None for strings).
PRIMITIVES = {
    'bool': 1, 'byte': 1, 'char': 1, 'int8': 1, 'uint8': 1, 'int16': 2, 'uint16': 2,
    'int32': 4, 'uint32': 4, 'int64': 8, 'uint64': 8, 'float32': 4, 'float64': 8,
    'string': None, 'wstring': None,
}

_PACKAGE = 'zeppelin_swarm_msgs'
_HERE = Path(__file__).resolve().parent
_NAME_RE = re.compile(r'^[a-z][a-z0-9_]*$')
_CONST_RE = re.compile(r'^[A-Z][A-Z0-9_]*$')
_TYPE_RE = re.compile(
    r'^(?P<base>[A-Za-z][A-Za-z0-9_]*(?:/[A-Za-z][A-Za-z0-9_]*)?)'
    r'(?:<=(?P<strbound>\d+))?'
    r'(?:\[(?P<array>(?:<=)?\d*)\])?$')


class MsgDefinitionError(ValueError):
    """A ``.msg`` file is missing or malformed (names the file and line)."""


@dataclass(frozen=True)
class FieldType:
    """The type of one field.

    Attributes
    ----------
    base : str
        A primitive name (``float64``, ``string`` ...) or a full type ``pkg/msg/Name``.
    string_bound : int or None
        N of ``string<=N`` (None: unbounded or not a string).
    array : str or None
        None (scalar), ``'sequence'`` (``T[]``), ``'bounded'`` (``T[<=N]``) or ``'fixed'`` (``T[N]``).
    size : int or None
        N of ``T[N]`` or ``T[<=N]``.
    """
    base: str
    string_bound: int | None = None
    array: str | None = None
    size: int | None = None

    @property
    def is_primitive(self):
        return self.base in PRIMITIVES

    @property
    def is_string(self):
        return self.base in ('string', 'wstring')

    def element(self):
        """The same type without its array part."""
        return FieldType(self.base, self.string_bound)

    def __str__(self):
        base = self.base if self.is_primitive else self.base.replace('/msg/', '/')
        if self.string_bound is not None:
            base += f'<={self.string_bound}'
        suffix = {None: '', 'sequence': '[]', 'bounded': f'[<={self.size}]',
                  'fixed': f'[{self.size}]'}[self.array]
        return base + suffix


@dataclass(frozen=True)
class Field:
    name: str
    type: FieldType
    default: object = None          # the parsed default value, or None


@dataclass(frozen=True)
class Constant:
    name: str
    type: FieldType
    value: object


@dataclass(frozen=True)
class MsgSpec:
    """A parsed message: ``type_name`` ``pkg/msg/Name``, ordered fields and constants."""
    type_name: str
    fields: tuple
    constants: tuple
    path: str = ''

    @property
    def package(self):
        return self.type_name.split('/')[0]

    @property
    def name(self):
        return self.type_name.split('/')[-1]


@dataclass(frozen=True)
class ServiceSpec:
    """A parsed service ``pkg/srv/Name``: its ``request`` and ``response`` :class:`MsgSpec`
    (type names ``pkg/srv/Name_Request`` / ``pkg/srv/Name_Response``)."""
    type_name: str
    request: MsgSpec
    response: MsgSpec
    path: str = ''


def ros_type_of_dds(dds_type):
    """``'pkg::msg::dds_::Name_'`` → ``'pkg/msg/Name'`` (the inverse of
    :func:`~zeppelin_swarm.ros.idl.dds_type_name`); None for a DDS type of another form."""
    parts = dds_type.split('::')
    if (len(parts) == 4 and parts[1] in ('msg', 'srv') and parts[2] == 'dds_'
            and parts[3].endswith('_')):
        return f'{parts[0]}/{parts[1]}/{parts[3][:-1]}'
    return None


def _split(type_name, kind, example):
    parts = type_name.split('/')
    if len(parts) == 2:
        parts = [parts[0], kind, parts[1]]
    if len(parts) != 3 or parts[1] != kind or not all(parts):
        raise MsgDefinitionError(f'{type_name!r}: expected a '
                                 f'{"message" if kind == "msg" else "service"} type name like '
                                 f"'{example}'")
    return parts[0], parts[2]


def split_type_name(type_name):
    """``'pkg/msg/Name'`` or ``'pkg/Name'`` → ``('pkg', 'Name')``; anything else is an error."""
    return _split(type_name, 'msg', f'{_PACKAGE}/msg/AgentState')


def split_service_name(type_name):
    """``'pkg/srv/Name'`` or ``'pkg/Name'`` → ``('pkg', 'Name')``; anything else is an error."""
    return _split(type_name, 'srv', 'std_srvs/srv/Trigger')


def _search_dirs(package, kind='msg'):
    """Directories that may hold ``<Name>.msg`` (``kind='srv'``: ``<Name>.srv``) of ``package``,
    in search order."""
    dirs = []
    for entry in filter(None, os.environ.get('ZEPPELIN_MSG_PATH', '').split(os.pathsep)):
        dirs.append(Path(entry) / package / kind)
    ament = [Path(p) for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    if package == _PACKAGE:
        dirs.append(_HERE.parents[1] / 'msg_defs' / kind)
        # pip: <prefix>/lib/pythonX.Y/site-packages/zeppelin_swarm/ros; colcon: its install
        # prefix install/zeppelin_swarm is one of AMENT_PREFIX_PATH once setup.bash is sourced
        installed = [_HERE.parents[4]] if _HERE.parents[1].name == 'site-packages' else []
        prefixes = [Path(sys.prefix), Path(sys.base_prefix), *installed, *ament]
        dirs += [p / 'share' / 'zeppelin_swarm' / 'msg_defs' / kind
                 for p in dict.fromkeys(prefixes)]
    dirs.append(_HERE / 'interfaces' / package / kind)
    # an interface package built by colcon (rosidl installs its definitions in share/<pkg>/)
    dirs += [p / 'share' / package / kind for p in ament]
    return list(dict.fromkeys(dirs))


def find_msg_file(type_name):
    """Path of the ``.msg`` file defining ``type_name``.

    Raises
    ------
    MsgDefinitionError
        No searched directory has it (the message names the directories).
    """
    package, name = split_type_name(type_name)
    dirs = _search_dirs(package)
    for d in dirs:
        path = d / f'{name}.msg'
        if path.is_file():
            return path
    raise MsgDefinitionError(f'{type_name}: no {name}.msg in ' + ', '.join(map(str, dirs)))


def find_srv_file(type_name):
    """Path of the ``.srv`` file defining service ``type_name`` (``pkg/srv/Name``)."""
    package, name = split_service_name(type_name)
    dirs = _search_dirs(package, 'srv')
    for d in dirs:
        path = d / f'{name}.srv'
        if path.is_file():
            return path
    raise MsgDefinitionError(f'{type_name}: no {name}.srv in ' + ', '.join(map(str, dirs)))


@functools.lru_cache(maxsize=None)
def load_service(type_name):
    """Parse the ``.srv`` file of service ``type_name`` (cached) into a :class:`ServiceSpec`."""
    package, name = split_service_name(type_name)
    path = find_srv_file(type_name)
    lines = path.read_text().splitlines()
    cut = [i for i, line in enumerate(lines) if _strip_comment(line).strip() == '---']
    if len(cut) != 1:
        raise MsgDefinitionError(f'{path}: expected one "---" line between the request and the '
                                 f'response, found {len(cut)}')
    halves = []
    for suffix, text in (('Request', lines[:cut[0]]),
                         ('Response', [''] * (cut[0] + 1) + lines[cut[0] + 1:])):
        # parsed as a message of the package (nested names resolve there), then renamed
        spec = parse_msg('\n'.join(text), f'{package}/msg/{name}_{suffix}', str(path))
        halves.append(MsgSpec(f'{package}/srv/{name}_{suffix}', spec.fields, spec.constants,
                              str(path)))
    return ServiceSpec(f'{package}/srv/{name}', halves[0], halves[1], str(path))


@functools.lru_cache(maxsize=None)
def load_spec(type_name):
    """Parse the ``.msg`` file of ``type_name`` (cached). Type names are normalised.

    ``pkg/srv/Name_Request`` and ``pkg/srv/Name_Response`` are the halves of ``Name.srv``.
    """
    parts = type_name.split('/')
    if len(parts) == 3 and parts[1] == 'srv':
        for suffix in ('_Request', '_Response'):
            if parts[2].endswith(suffix) and len(parts[2]) > len(suffix):
                srv = load_service(f'{parts[0]}/srv/{parts[2][:-len(suffix)]}')
                return srv.request if suffix == '_Request' else srv.response
        raise MsgDefinitionError(f'{type_name!r}: a service half is pkg/srv/Name_Request or '
                                 'pkg/srv/Name_Response')
    package, name = split_type_name(type_name)
    path = find_msg_file(type_name)
    return parse_msg(path.read_text(), f'{package}/msg/{name}', str(path))


def parse_msg(text, type_name, source='<string>'):
    """Parse the text of a ``.msg`` file into a :class:`MsgSpec`.

    Parameters
    ----------
    text : str
        File contents.
    type_name : str
        ``pkg/msg/Name`` of the message (unqualified nested types resolve to ``pkg``).
    source : str
        File name for error messages.
    """
    package, _ = split_type_name(type_name)
    fields, constants, names = [], [], set()
    for lineno, raw in enumerate(text.splitlines(), 1):
        line = _strip_comment(raw).strip()
        if not line:
            continue

        def fail(what):
            raise MsgDefinitionError(f'{source}:{lineno}: {what}: {raw.strip()!r}')

        parts = line.split(None, 1)
        if len(parts) != 2:
            fail('expected "TYPE NAME"')
        ftype = _parse_type(parts[0], package) or fail('not a valid type')
        rest = parts[1].strip()
        const = re.match(r'^([A-Za-z_][A-Za-z0-9_]*)\s*=(.*)$', rest)
        if const:
            cname, value = const.group(1), const.group(2).strip()
            if not _CONST_RE.match(cname):
                fail('constant names are UPPER_CASE')
            if not ftype.is_primitive or ftype.array:
                fail('constants must be of a primitive non-array type')
            constants.append(Constant(cname, ftype, _parse_value(ftype, value, fail)))
            names.add(cname)
            continue
        fparts = rest.split(None, 1)
        fname = fparts[0]
        if not _NAME_RE.match(fname) or '__' in fname or fname.endswith('_'):
            fail('field names are lower_snake_case')
        if fname in names:
            fail('duplicate name')
        default = None
        if len(fparts) == 2:
            if not ftype.is_primitive:
                fail('only primitive fields may have a default value')
            default = _parse_value(ftype, fparts[1].strip(), fail)
        fields.append(Field(fname, ftype, default))
        names.add(fname)
    return MsgSpec(type_name, tuple(fields), tuple(constants), source)


def dependencies(type_name):
    """Every nested message type reachable from ``type_name`` (sorted, excluding itself)."""
    seen, todo = set(), [type_name]
    while todo:
        for f in load_spec(todo.pop()).fields:
            if not f.type.is_primitive and f.type.base not in seen:
                seen.add(f.type.base)
                todo.append(f.type.base)
    return sorted(seen)


def _strip_comment(line):
    """Remove a ``#`` comment that is not inside a quoted string value."""
    quote = None
    for i, ch in enumerate(line):
        if quote:
            if ch == quote:
                quote = None
        elif ch in '"\'':
            quote = ch
        elif ch == '#':
            return line[:i]
    return line


def _parse_type(text, package):
    m = _TYPE_RE.match(text)
    if not m:
        return None
    base, strbound, array = m.group('base'), m.group('strbound'), m.group('array')
    if strbound is not None and base not in ('string', 'wstring'):
        return None
    if base not in PRIMITIVES:
        if '/' in base:
            pkg, name = base.split('/')
        else:
            pkg, name = package, base
        if not name[0].isupper():
            return None
        base = f'{pkg}/msg/{name}'
    kind = size = None
    if array is not None:
        if array == '':
            kind = 'sequence'
        elif array.startswith('<='):
            kind, size = 'bounded', int(array[2:])
        else:
            kind, size = 'fixed', int(array)
    return FieldType(base, int(strbound) if strbound is not None else None, kind, size)


def _parse_value(ftype, text, fail):
    """A constant or default value of ``ftype`` written as in a ``.msg`` file."""
    def scalar(v):
        b = ftype.base
        if b == 'bool':
            if isinstance(v, bool) or v in (0, 1):
                return bool(v)
        elif b in ('string', 'wstring'):
            if isinstance(v, str):
                return v
        elif b.startswith('float'):
            if isinstance(v, (int, float)) and not isinstance(v, bool):
                return float(v)
        elif isinstance(v, int) and not isinstance(v, bool):
            return v
        fail(f'value {v!r} is not a {b}')

    if ftype.is_string and not ftype.array:
        t = text.strip()
        if len(t) >= 2 and t[0] == t[-1] and t[0] in '"\'':
            return ast.literal_eval(t)
        return t
    t = {'true': 'True', 'false': 'False'}.get(text.strip().lower(), text.strip())
    try:
        value = ast.literal_eval(t)
    except (ValueError, SyntaxError):
        fail('cannot read the value')
    if ftype.array:
        if not isinstance(value, (list, tuple)):
            fail('expected a [list] value for an array')
        return [scalar(v) for v in value]
    return scalar(value)
