"""One-byte integers are declared octet (``types.byte``) in every DDS wire type.

Why: a Cyclone DDS 0.10.5 process (every ROS 2 Jazzy rclpy/ros2 process) that receives, in an
XTypes type-lookup reply, the type object of a struct with a ``uint8`` or ``int8`` member
segfaults (``ROS2_WIRE.md``, "HAZARD"); ``octet`` is the same byte on the wire and is safe. The
tests check the declarations *and* the XTypes type objects the binding would send (what a
lookup reply carries), the bytes on the wire, and that ``int8`` keeps its sign in Python.
"""
import dataclasses
import struct
import typing

import pytest

pytest.importorskip('cyclonedds')

from cyclonedds.idl import IdlStruct, IdlUnion  # noqa: E402
from cyclonedds.idl._typesupport.DDS import XTypes as xt  # noqa: E402

from zeppelin_swarm.ros import idl, msgdefs  # noqa: E402

from test_ros_msgs import ALL  # noqa: E402

FORBIDDEN_TK = {xt.TK_UINT8: 'TK_UINT8', xt.TK_INT8: 'TK_INT8'}


def annotations_of(cls):
    """Every leaf annotation of ``cls``'s members (arrays/sequences unwrapped), with its path."""
    out = []
    for name, ann in typing.get_type_hints(cls, include_extras=True).items():
        while typing.get_origin(ann) is typing.Annotated and hasattr(ann.__metadata__[0], 'subtype'):
            ann = ann.__metadata__[0].subtype
        out.append((f'{cls.__name__}.{name}', ann))
    return out


def type_identifiers(obj, seen=None):
    """Every XTypes TypeIdentifier discriminator reachable from ``obj`` (a TypeMapping)."""
    seen = set() if seen is None else seen
    if id(obj) in seen:
        return
    seen.add(id(obj))
    if isinstance(obj, xt.TypeIdentifier):
        yield obj.discriminator
    if isinstance(obj, (IdlStruct, IdlUnion)):
        children = [getattr(obj, f) for f in obj.__annotations__ if hasattr(obj, f)] \
            if isinstance(obj, IdlStruct) else [obj.value]
    elif isinstance(obj, (list, tuple)):
        children = obj
    else:
        return
    for child in children:
        yield from type_identifiers(child, seen)


@pytest.mark.parametrize('type_name', ALL)
def test_no_uint8_or_int8_member_anywhere(type_name):
    cls = idl.struct_class(type_name)
    for path, ann in annotations_of(cls):
        if typing.get_origin(ann) is typing.Annotated:
            assert ann.__metadata__[0] not in ('uint8', 'int8'), path
    kinds = set(type_identifiers(cls.__idl__.get_type_mapping()))
    assert kinds, f'{type_name}: no type identifiers found (the walk is broken)'
    assert not kinds & set(FORBIDDEN_TK), \
        f'{type_name}: type object has {[FORBIDDEN_TK[k] for k in kinds & set(FORBIDDEN_TK)]}'


def test_the_walk_would_see_a_uint8_member():
    """The type-object check above can fail: a struct declared with types.uint8 trips it."""
    from cyclonedds.idl import types as t

    @dataclasses.dataclass
    class Bad(IdlStruct, typename='zs_test::Bad_'):
        mode: t.uint8
    assert xt.TK_UINT8 in set(type_identifiers(Bad.__idl__.get_type_mapping()))


def test_octet_messages_round_trip():
    cmd = idl.struct_class('zeppelin_swarm_msgs/msg/InputCommand')
    msg = cmd(agent_id=3, input=[0.5], mode=cmd.MODE_HOLD)
    assert cmd.deserialize(msg.serialize()) == msg
    assert msg.serialize()[-1:] == b'\x01'          # mode: the last byte of the body
    msg.mode = 255
    assert cmd.deserialize(msg.serialize()).mode == 255
    gid = idl.struct_class('rmw_dds_common/msg/Gid')
    g = gid(data=bytes(range(240, 256)))
    assert g.serialize() == b'\x00\x01\x00\x00' + bytes(range(240, 256))
    assert gid.deserialize(g.serialize()) == g


SIGNED_MSG = """# every kind of one-byte integer, signed ones among them
int8 a
uint8 b
int8[] c
int8[3] d
char e
byte f
int8[<=4] g
int8 h -7
"""


@pytest.fixture
def signed_type(tmp_path, monkeypatch):
    d = tmp_path / 'zs_octet_test' / 'msg'
    d.mkdir(parents=True)
    (d / 'Octets.msg').write_text(SIGNED_MSG)
    (d / 'Outer.msg').write_text('float64 x\nOctets inner\nOctets[] many\n')
    monkeypatch.setenv('ZEPPELIN_MSG_PATH', str(tmp_path))
    msgdefs.load_spec.cache_clear()
    idl.struct_class.cache_clear()
    yield idl.struct_class('zs_octet_test/msg/Octets'), idl.struct_class('zs_octet_test/msg/Outer')
    msgdefs.load_spec.cache_clear()
    idl.struct_class.cache_clear()


def test_int8_keeps_its_sign_on_an_octet_wire(signed_type):
    Octets, Outer = signed_type
    assert Octets().h == -7 and Octets().d == [0, 0, 0]
    m = Octets(a=-128, b=200, c=[-1, 127, -2], d=[-3, 0, 3], e=65, f=255, g=[-4])
    body = struct.pack('<bB', -128, 200) + b'\0\0' + struct.pack('<I3b', 3, -1, 127, -2) \
        + struct.pack('<3bBB', -3, 0, 3, 65, 255) + struct.pack('<Ib', 1, -4) \
        + struct.pack('<b', -7)
    assert m.serialize() == b'\x00\x01\x00\x00' + body
    assert Octets.deserialize(m.serialize()) == m
    # nested: the inner struct's own machine carries the sign
    o = Outer(x=1.5, inner=m, many=[m, Octets(a=-1)])
    back = Outer.deserialize(o.serialize())
    assert back == o and back.many[1].a == -1
    # and the peers' view stays octet
    for cls in (Octets, Outer):
        assert not set(type_identifiers(cls.__idl__.get_type_mapping())) & set(FORBIDDEN_TK)
    with pytest.raises(Exception):
        Octets(a=128).serialize()                   # outside int8: refused, not wrapped
