"""Cyclone DDS wire types derived at run time from the ``.msg`` files (DDS backend only).

``pkg/msg/Name`` becomes an :class:`cyclonedds.idl.IdlStruct` named ``pkg::msg::dds_::Name_``
(final extensibility, no keys), with the fields in ``.msg`` order and the IDL types rosidl
generates for them (``ROS2_WIRE.md``): ``float64[]`` → ``sequence<double>``, ``T[N]`` → array,
``T[<=N]`` → bounded sequence, ``string<=N`` → bounded string, nested messages by their own
struct. The binding then serialises them as XCDR1 with the ``00 01 00 00`` header, the layout
``rmw_cyclonedds_cpp`` uses.

Every one-byte integer (``uint8``, ``char``, ``byte`` and ``int8``) is declared ``octet``
(``types.byte``): the same single byte on the wire, but the only one-byte member whose XTypes
type object Cyclone DDS 0.10.5 (ROS 2 Jazzy) survives. A type object with a ``uint8`` or ``int8``
member, sent in a type-lookup reply (``cyclonedds typeof``/``subscribe``, or two processes
defining one type name differently), makes every Jazzy process on the domain segfault
(``ROS2_WIRE.md``, "HAZARD"). ``int8`` keeps its sign in Python: its members are read and written
with a signed one-byte code (:func:`_signed_octets`), so ``-5`` goes out as ``0xfb`` and comes
back as ``-5``.

Constants become class attributes (``InputCommand_.MODE_HOLD``); every field has the ROS default
(zero, empty, or the ``.msg`` default), so classes are built with keyword fields like rclpy's.
"""
import dataclasses
import functools

from cyclonedds.idl import IdlMeta, IdlStruct
from cyclonedds.idl import types as t
from cyclonedds.idl._machinery import (ByteArrayMachine, PlainCdrV2ArrayOfPrimitiveMachine,
                                       PlainCdrV2SequenceOfPrimitiveMachine, PrimitiveMachine,
                                       StructMachine)

from .msgdefs import load_spec, split_type_name

__all__ = ['dds_type_name', 'struct_class', 'idl_type', 'service_wire_class', 'PLACEHOLDER']

#: The one member rosidl gives a message (or service half) without fields; an octet, value 0.
PLACEHOLDER = 'structure_needs_at_least_one_member'

_PRIM = {
    'bool': bool, 'byte': t.byte, 'char': t.byte, 'int8': t.byte, 'uint8': t.byte,
    'int16': t.int16, 'uint16': t.uint16, 'int32': t.int32, 'uint32': t.uint32,
    'int64': t.int64, 'uint64': t.uint64, 'float32': t.float32, 'float64': t.float64,
    'string': str,
}
_ZERO = {'bool': False, 'string': '', 'float32': 0.0, 'float64': 0.0}
_UNSIGNED_OCTETS = ('uint8', 'char', 'byte')


def dds_type_name(type_name):
    """``'pkg/msg/Name'`` → ``'pkg::msg::dds_::Name_'`` (the DDS type name ROS 2 uses);
    a service half ``'pkg/srv/Name_Request'`` → ``'pkg::srv::dds_::Name_Request_'``."""
    parts = type_name.split('/')
    if len(parts) == 3 and parts[1] == 'srv':
        load_spec(type_name)                # checks the name (and that the half exists)
        return f'{parts[0]}::srv::dds_::{parts[2]}_'
    package, name = split_type_name(type_name)
    return f'{package}::msg::dds_::{name}_'


def idl_type(ftype):
    """The cyclonedds annotation for a :class:`~zeppelin_swarm.ros.msgdefs.FieldType`."""
    if ftype.is_primitive:
        if ftype.base not in _PRIM:
            raise TypeError(f'{ftype.base} is not supported by the DDS backend')
        elem = t.bounded_str[ftype.string_bound] if ftype.string_bound is not None else _PRIM[ftype.base]
    else:
        elem = struct_class(ftype.base)
    if ftype.array == 'sequence':
        return t.sequence[elem]
    if ftype.array == 'bounded':
        return t.sequence[elem, ftype.size]
    if ftype.array == 'fixed':
        return t.array[elem, ftype.size]
    return elem


def _default_factory(field):
    ft = field.type
    if not ft.is_primitive:
        cls = struct_class(ft.base)
        if ft.array == 'fixed':
            return lambda: [cls() for _ in range(ft.size)]
        return list if ft.array else cls
    zero = field.default if field.default is not None else _ZERO.get(ft.base, 0)
    if ft.array == 'fixed':
        if ft.base in _UNSIGNED_OCTETS and field.default is None:
            return lambda: bytes(ft.size)       # what the binding decodes octet arrays to
        value = zero if isinstance(zero, list) else [zero] * ft.size
        return lambda: list(value)
    if ft.array:
        value = zero if isinstance(zero, list) else []
        return lambda: list(value)
    return lambda: zero


@functools.lru_cache(maxsize=None)
def struct_class(type_name):
    """The IdlStruct class of ``type_name`` (built once from its ``.msg``, nested types first)."""
    return _build(load_spec(type_name))


@functools.lru_cache(maxsize=None)
def service_wire_class(half_type):
    """The sample type of one half of a service on the wire (``ROS2_WIRE.md``, "Services").

    ``half_type`` is ``pkg/srv/Name_Request`` or ``pkg/srv/Name_Response``. The struct is named
    like the half (``pkg::srv::dds_::Name_Request_``) and is flat and final: ``client_guid``
    (uint64) and ``seq`` (int64) — rmw_cyclonedds's ``cdds_request_header_t``, first in the CDR
    body — then the half's fields in ``.srv`` order, or the one octet
    ``structure_needs_at_least_one_member`` when the half has none.
    """
    return _build(load_spec(half_type), head=(('client_guid', t.uint64), ('seq', t.int64)))


def _build(spec, head=()):
    cls_name = spec.name + '_'
    namespace = IdlMeta.__prepare__(cls_name, (IdlStruct,), typename=dds_type_name(spec.type_name))
    for name, annotation in head:
        namespace['__annotations__'][name] = annotation
        namespace[name] = 0
    for f in spec.fields:
        namespace['__annotations__'][f.name] = idl_type(f.type)
        namespace[f.name] = dataclasses.field(default_factory=_default_factory(f))
    if not spec.fields:
        # octet (types.byte), never types.uint8: ROS2_WIRE.md "HAZARD"
        namespace['__annotations__'][PLACEHOLDER] = t.byte
        namespace[PLACEHOLDER] = 0
    for c in spec.constants:
        namespace[c.name] = c.value
    namespace['__ros_type__'] = spec.type_name
    namespace['__doc__'] = f'{spec.type_name} (from {spec.path})'
    cls = dataclasses.dataclass(IdlMeta(cls_name, (IdlStruct,), namespace))
    signed = [f for f in spec.fields if f.type.base == 'int8']
    if signed:
        _signed_octets(cls, signed)
    return cls


def _signed_octets(cls, fields):
    """Read and write the ``int8`` ``fields`` of ``cls`` (declared octet) as signed bytes.

    The binding picks a struct code per member from its annotation (``B`` for octet); this
    swaps in the signed code ``b`` for those members (scalars, sequences, fixed arrays), in
    every serialisation machine of the class. The annotations, and so the XTypes type object
    peers see, stay octet. Nested structs have their own machines, so each class is patched
    where it is built.
    """
    cls.__idl__.populate()
    for machine in {id(m): m for m in (cls.__idl__.v1_machine, cls.__idl__.v2_machine)}.values():
        if not isinstance(machine, StructMachine):
            raise TypeError(f'{cls.__ros_type__}: int8 members need a final struct')
        for f in fields:
            old = machine.members_machines[f.name]
            if isinstance(old, PrimitiveMachine):
                new = PrimitiveMachine(t.byte)
                new.code = 'b'
            elif isinstance(old, PlainCdrV2SequenceOfPrimitiveMachine):
                new = PlainCdrV2SequenceOfPrimitiveMachine(t.int8, old.max_length)
            elif isinstance(old, ByteArrayMachine):
                new = PlainCdrV2ArrayOfPrimitiveMachine(t.int8, old.size)
            else:
                raise TypeError(f'{cls.__ros_type__}.{f.name}: int8 in a '
                                f'{type(old).__name__} is not supported by the DDS backend')
            machine.members_machines[f.name] = new
