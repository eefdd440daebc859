"""Parameter typing and range checks shared by both backends (ROS 2 semantics).

A parameter's type is fixed by its default (or by ``kind`` when the default is ``None`` or an
empty list): ``bool``, ``int``, ``float``, ``str`` or a list of one of them. As in ROS 2 an
integer is not accepted for a ``float`` parameter (write ``1.0``); ``lo``/``hi`` are an inclusive
range (for lists: every element). A ``None`` default makes the parameter required.
"""
from ..errors import ParameterError

__all__ = ['KINDS', 'kind_of', 'check_value']

KINDS = ('bool', 'int', 'float', 'str', 'bool[]', 'int[]', 'float[]', 'str[]')
_SCALAR = {'bool': bool, 'int': int, 'float': float, 'str': str}


def kind_of(name, default, kind=None):
    """The kind of a parameter from ``kind`` or its default."""
    if kind is not None:
        if kind not in KINDS:
            raise ValueError(f'parameter {name}: kind must be one of {KINDS}, got {kind!r}')
        return kind
    if isinstance(default, (list, tuple)):
        if not default:
            raise ValueError(f'parameter {name}: an empty list default needs kind=...')
        return _scalar_kind(name, default[0]) + '[]'
    if default is None:
        raise ValueError(f'parameter {name}: a required parameter (default None) needs kind=...')
    return _scalar_kind(name, default)


def _scalar_kind(name, value):
    for kind, typ in _SCALAR.items():
        if type(value) is typ:
            return kind
    raise ValueError(f'parameter {name}: unsupported default {value!r}')


def _describe(value):
    if isinstance(value, (list, tuple)):
        return f'a list {list(value)!r}'
    return f'{type(value).__name__} {value!r}'


def check_value(node, name, value, kind, lo=None, hi=None, source=''):
    """Return ``value`` checked against ``kind`` and ``[lo, hi]``.

    Raises
    ------
    ParameterError
        Naming the node, the parameter, where the value came from and what was expected.
    """
    where = f'parameter {name!r}' + (f' (from {source})' if source else '')
    if value is None:
        raise ParameterError(f'{where}: is required ({kind}); give it with -p {name}:=VALUE '
                             'or in a --params-file')
    elem = kind.rstrip('[]')
    items = value if kind.endswith('[]') else [value]
    if kind.endswith('[]') != isinstance(value, (list, tuple)) or any(
            type(v) is not _SCALAR[elem] for v in items):
        raise ParameterError(f'{where}: expected {"a list of " + elem if kind.endswith("[]") else elem}'
                             f'{" (integers are not floats: write 1.0)" if elem == "float" else ""}'
                             f', got {_describe(value)}')
    if elem in ('int', 'float'):
        for v in items:
            if (lo is not None and v < lo) or (hi is not None and v > hi):
                raise ParameterError(f'{where}: {v!r} is out of range [{lo}, {hi}]')
    return list(value) if kind.endswith('[]') else value
