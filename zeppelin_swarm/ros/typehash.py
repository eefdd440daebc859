"""REP 2011 type hashes (``RIHS01_<sha256 hex>``) computed from the ``.msg`` specs.

The hash is what ``rosidl_generator_type_description`` computes (ROS 2 Iron and later): the
SHA-256 of the JSON text of the type description ``{"type_description": T,
"referenced_type_descriptions": [R...]}`` where each description is ``{"type_name":
"pkg/msg/Name", "fields": [{"name": ..., "type": {"type_id": ..., "capacity": ...,
"string_capacity": ..., "nested_type_name": ...}}]}`` (default values and comments left out),
the referenced types are every nested type reachable, sorted by name, and the JSON is written
with ``", "`` / ``": "`` separators, ASCII only, keys in that order. Type ids are the constants of
``type_description_interfaces/msg/FieldType``: the element type's id, plus 48 for a fixed array,
96 for a bounded sequence, 144 for an unbounded sequence. ``char`` in a ``.msg`` is ``uint8``
in the IDL that rosidl hashes, ``byte`` is ``octet``.

The hash goes in every endpoint's USER_DATA as ``typehash=RIHS01_<hex>;`` (``ROS2_WIRE.md``).
A service's endpoints carry the hash of their half, ``pkg/srv/Name_Request`` or
``pkg/srv/Name_Response``: each is hashed as the message it is (type name ``pkg/srv/Name_...``),
not the hash of ``pkg/srv/Name`` (which also covers the event message).
"""
import functools
import hashlib
import json

from .msgdefs import load_spec

__all__ = ['type_description', 'type_hash', 'user_data']

_TYPE_ID = {
    'nested': 1, 'int8': 2, 'uint8': 3, 'char': 3, 'int16': 4, 'uint16': 5, 'int32': 6,
    'uint32': 7, 'int64': 8, 'uint64': 9, 'float32': 10, 'float64': 11, 'bool': 15,
    'byte': 16, 'string': 17, 'wstring': 18,
}
_BOUNDED_STRING = {'string': 21, 'wstring': 22}
_ARRAY_OFFSET = {None: 0, 'fixed': 48, 'bounded': 96, 'sequence': 144}


def _field_type(ftype):
    if ftype.is_primitive:
        base = (_BOUNDED_STRING[ftype.base] if ftype.string_bound is not None
                else _TYPE_ID[ftype.base])
    else:
        base = _TYPE_ID['nested']
    return {
        'type_id': base + _ARRAY_OFFSET[ftype.array],
        'capacity': ftype.size if ftype.array == 'fixed' else 0,
        'string_capacity': ftype.string_bound or 0,
        'nested_type_name': '' if ftype.is_primitive else ftype.base,
    }


def _individual(type_name):
    spec = load_spec(type_name)
    fields = [{'name': f.name, 'type': _field_type(f.type)} for f in spec.fields]
    if not fields:      # rosidl gives an empty message one placeholder member
        fields = [{'name': 'structure_needs_at_least_one_member',
                   'type': {'type_id': 3, 'capacity': 0, 'string_capacity': 0,
                            'nested_type_name': ''}}]
    return {'type_name': spec.type_name, 'fields': fields}


def type_description(type_name):
    """The hashed form of the type description of ``type_name`` (a dict, JSON key order)."""
    top = _individual(load_spec(type_name).type_name)
    refs, todo = {}, [f['type']['nested_type_name'] for f in top['fields']]
    while todo:
        nested = todo.pop()
        if nested and nested not in refs:
            refs[nested] = _individual(nested)
            todo += [f['type']['nested_type_name'] for f in refs[nested]['fields']]
    return {'type_description': top,
            'referenced_type_descriptions': [refs[k] for k in sorted(refs)]}


@functools.lru_cache(maxsize=None)
def type_hash(type_name):
    """``'RIHS01_<64 hex>'`` of ``type_name`` (REP 2011)."""
    text = json.dumps(type_description(type_name), ensure_ascii=True, allow_nan=False,
                      indent=None, separators=(', ', ': '), sort_keys=False)
    return 'RIHS01_' + hashlib.sha256(text.encode('utf-8')).hexdigest()


def user_data(type_name):
    """Endpoint USER_DATA bytes as rmw sets them: ``b'typehash=RIHS01_...;'``."""
    return f'typehash={type_hash(type_name)};'.encode('ascii')
