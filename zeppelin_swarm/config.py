"""Reading user YAML files with errors that name the file, the key and what was expected.

All scenario parsers go through :class:`Section`, so that every malformed file ends with one
:class:`~zeppelin_swarm.errors.ScenarioError` line such as::

    config/scenarios/x.yaml: followers[1].A: expected a 2x2 matrix of numbers, got 2x3
"""
import math
from pathlib import Path

import numpy as np
import yaml

from .errors import ScenarioError

__all__ = ['load_yaml', 'Section']


def load_yaml(path):
    """Load a YAML mapping from ``path`` and wrap it in a :class:`Section`.

    Raises
    ------
    ScenarioError
        The file is missing, is not YAML, or its top level is not a mapping.
    """
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ScenarioError(path, '', f'cannot read file ({exc.strerror})') from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, 'problem_mark', None)
        where = f' at line {mark.line + 1}' if mark is not None else ''
        raise ScenarioError(path, '', f'not valid YAML{where}') from None
    if not isinstance(data, dict):
        raise ScenarioError(path, '', 'expected a YAML mapping at the top level')
    return Section(data, str(path))


class Section:
    """A mapping read from a file, remembering where it came from.

    Parameters
    ----------
    data : dict
        The mapping.
    source : str
        File path, used in error messages.
    path : str
        Dotted key path of this mapping inside the file ('' for the top level).
    """

    def __init__(self, data, source, path=''):
        if not isinstance(data, dict):
            raise ScenarioError(source, path, f'expected a mapping, got {_kind(data)}')
        self.data, self.source, self.path = data, source, path

    # -- structure ---------------------------------------------------------------------------
    def key(self, name):
        """Dotted path of ``name`` inside this section, for messages."""
        if isinstance(name, int):
            return f'{self.path}[{name}]'
        return f'{self.path}.{name}' if self.path else str(name)

    def error(self, name, expected):
        """A ScenarioError for key ``name`` of this section."""
        return ScenarioError(self.source, self.key(name) if name is not None else self.path,
                             expected)

    def check_keys(self, required=(), optional=()):
        """Refuse missing required keys and unknown keys."""
        for name in required:
            if name not in self.data:
                raise self.error(name, 'missing required key')
        allowed = set(required) | set(optional)
        for name in self.data:
            if name not in allowed:
                raise self.error(name, 'unknown key (allowed: ' + ', '.join(sorted(allowed)) + ')')
        return self

    def __contains__(self, name):
        return name in self.data

    def raw(self, name, default=None):
        return self.data.get(name, default)

    def section(self, name, default=None):
        """Sub-mapping ``name`` (``default`` mapping when absent, error when absent and None)."""
        if name not in self.data:
            if default is None:
                raise self.error(name, 'missing required key')
            return Section(dict(default), self.source, self.key(name))
        return Section(self.data[name], self.source, self.key(name))

    def sections(self, name, min_len=0):
        """List of sub-mappings under ``name``."""
        items = self.list(name, min_len=min_len)
        return [Section(item, self.source, f'{self.key(name)}[{k}]') for k, item in enumerate(items)]

    def list(self, name, default=None, min_len=0):
        if name not in self.data:
            if default is None:
                raise self.error(name, 'missing required key')
            return list(default)
        value = self.data[name]
        if not isinstance(value, list):
            raise self.error(name, f'expected a list, got {_kind(value)}')
        if len(value) < min_len:
            raise self.error(name, f'expected a list of at least {min_len} items, got {len(value)}')
        return value

    # -- scalars -----------------------------------------------------------------------------
    def number(self, name, default=None, lo=None, hi=None, lo_open=False, integer=False):
        """A finite real (or integer) in ``[lo, hi]`` (``(lo, hi]`` when ``lo_open``)."""
        if name not in self.data:
            if default is None:
                raise self.error(name, 'missing required key')
            return default
        value = self.data[name]
        kind = 'an integer' if integer else 'a number'
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.error(name, f'expected {kind}, got {_kind(value)}')
        if integer and not float(value).is_integer():
            raise self.error(name, f'expected an integer, got {value!r}')
        if not math.isfinite(value):
            raise self.error(name, f'expected a finite number, got {value!r}')
        if lo is not None and (value <= lo if lo_open else value < lo):
            raise self.error(name, f'expected a value {">" if lo_open else ">="} {lo}, got {value!r}')
        if hi is not None and value > hi:
            raise self.error(name, f'expected a value <= {hi}, got {value!r}')
        return int(value) if integer else float(value)

    def string(self, name, default=None, choices=None):
        if name not in self.data:
            if default is None:
                raise self.error(name, 'missing required key')
            return default
        value = self.data[name]
        if not isinstance(value, str):
            raise self.error(name, f'expected a string, got {_kind(value)}')
        if choices is not None and value not in choices:
            raise self.error(name, f'expected one of {", ".join(choices)}, got {value!r}')
        return value

    # -- arrays ------------------------------------------------------------------------------
    def matrix(self, name, shape=None, default=None):
        """A 2-D float array; ``shape`` entries may be None for 'any'."""
        if name not in self.data:
            if default is None:
                raise self.error(name, 'missing required key')
            return np.array(default, dtype=float)
        return as_matrix(self.data[name], shape, self.error, name)

    def vector(self, name, length=None, default=None):
        """A 1-D float array of ``length`` (any when None)."""
        if name not in self.data:
            if default is None:
                raise self.error(name, 'missing required key')
            return np.array(default, dtype=float)
        return as_vector(self.data[name], length, self.error, name)


def as_vector(value, length, error, name):
    """Convert ``value`` to a finite 1-D float array or raise ``error(name, expected)``."""
    want = f'a list of {length} numbers' if length is not None else 'a list of numbers'
    if not isinstance(value, (list, tuple)) or any(
            isinstance(v, bool) or not isinstance(v, (int, float)) for v in value):
        raise error(name, f'expected {want}, got {_kind(value)}')
    arr = np.array(value, dtype=float)
    if length is not None and arr.shape != (length,):
        raise error(name, f'expected {want}, got {arr.size}')
    if not np.all(np.isfinite(arr)):
        raise error(name, f'expected {want} (finite), got a NaN or infinity')
    return arr


def as_matrix(value, shape, error, name):
    """Convert ``value`` (list of rows) to a finite 2-D float array of ``shape``."""
    rows, cols = shape if shape is not None else (None, None)
    want = f'a {rows if rows is not None else "n"}x{cols if cols is not None else "m"} matrix of numbers'
    if (not isinstance(value, (list, tuple)) or not value
            or not all(isinstance(r, (list, tuple)) for r in value)
            or any(isinstance(v, bool) or not isinstance(v, (int, float)) for r in value for v in r)):
        raise error(name, f'expected {want} (a list of rows), got {_kind(value)}')
    if len({len(r) for r in value}) != 1:
        raise error(name, f'expected {want}, got rows of different lengths')
    arr = np.array(value, dtype=float)
    if (rows is not None and arr.shape[0] != rows) or (cols is not None and arr.shape[1] != cols):
        raise error(name, f'expected {want}, got {arr.shape[0]}x{arr.shape[1]}')
    if not np.all(np.isfinite(arr)):
        raise error(name, f'expected {want} (finite), got a NaN or infinity')
    return arr


def _kind(value):
    if value is None:
        return 'nothing'
    if isinstance(value, bool):
        return f'boolean {value}'
    if isinstance(value, (int, float)):
        return f'number {value!r}'
    if isinstance(value, str):
        return f'string {value!r}'
    if isinstance(value, (list, tuple)):
        return f'a list of {len(value)} items'
    if isinstance(value, dict):
        return 'a mapping'
    return type(value).__name__
