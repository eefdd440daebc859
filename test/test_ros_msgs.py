"""The DDS wire types derived from the .msg files agree with the files and with ROS 2's layout.

- every message's struct has the ``.msg`` fields in order, with the IDL types rosidl generates
  (read here with an independent, naive reading of the ``.msg`` text);
- the XCDR1 bytes of known samples equal a CDR layout computed by hand (encapsulation header
  ``00 01 00 00``, little endian, each primitive aligned to its size from the start of the body);
- the REP 2011 type hashes equal the ones rosidl publishes for standard messages.
"""
import dataclasses
import struct
import typing
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip('cyclonedds')

from cyclonedds.idl import IdlStruct  # noqa: E402

from zeppelin_swarm.ros import idl, msgdefs, typehash  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
OUR = sorted(p.stem for p in (ROOT / 'msg_defs' / 'msg').glob('*.msg'))
STD = sorted(f'{p.parent.parent.name}/msg/{p.stem}' for p in
             (ROOT / 'zeppelin_swarm' / 'ros' / 'interfaces').glob('*/msg/*.msg'))
ALL = [f'zeppelin_swarm_msgs/msg/{n}' for n in OUR] + STD

# IDL element type that rosidl uses for each .msg primitive (as cyclonedds annotations name it).
# Every one-byte integer is an octet ('byte'): see test_ros_octets.py for why.
IDL_NAME = {'bool': bool, 'byte': 'byte', 'char': 'byte', 'int8': 'byte', 'uint8': 'byte',
            'int16': 'int16', 'uint16': 'uint16', 'int32': 'int32', 'uint32': 'uint32',
            'int64': 'int64', 'uint64': 'uint64', 'float32': 'float32', 'float64': 'float64',
            'string': str}


def naive_fields(path):
    """(type text, name) of every field line of a .msg file (constants and comments skipped)."""
    out = []
    for line in Path(path).read_text().splitlines():
        line = line.split('#', 1)[0].strip()
        if line and '=' not in line.split(None, 1)[1]:
            out.append(tuple(line.split()[:2]))
    return out


def element_matches(annotation, base):
    """Does a cyclonedds element annotation stand for the .msg base type ``base``?"""
    if base in IDL_NAME:
        want = IDL_NAME[base]
        if isinstance(want, type):
            return annotation is want
        return typing.get_origin(annotation) is typing.Annotated and annotation.__metadata__[0] == want
    return isinstance(annotation, type) and issubclass(annotation, IdlStruct) and \
        annotation.__idl_typename__ == idl.dds_type_name(base if '/' in base else base)


def test_every_definition_is_found_and_parses():
    assert len(OUR) >= 10 and len(STD) >= 15
    for name in ALL:
        spec = msgdefs.load_spec(name)
        assert spec.fields, name


@pytest.mark.parametrize('type_name', ALL)
def test_struct_fields_equal_the_msg_file(type_name):
    cls = idl.struct_class(type_name)
    package, name = msgdefs.split_type_name(type_name)
    assert cls.__idl_typename__ == f'{package}::msg::dds_::{name}_'
    fields = dataclasses.fields(cls)
    naive = naive_fields(msgdefs.find_msg_file(type_name))
    assert [f.name for f in fields] == [n for _, n in naive]
    for f, (text, _) in zip(fields, naive):
        base, _, arr = text.partition('[')
        bound = None
        if '<=' in base:
            base, bound = base.split('<=')
        if base not in IDL_NAME and '/' not in base:
            base = f'{package}/{base}'
        if '/' in base:
            base = base.replace('/', '/msg/') if base.count('/') == 1 else base
        ann = f.type
        if arr:
            meta = ann.__metadata__[0]
            kind = type(meta).__name__
            size = arr.rstrip(']')
            if size == '':
                assert kind == 'sequence' and meta.max_length is None, f.name
            elif size.startswith('<='):
                assert kind == 'sequence' and meta.max_length == int(size[2:]), f.name
            else:
                assert kind == 'array' and meta.length == int(size), f.name
            ann = meta.subtype
        if bound is not None:
            meta = ann.__metadata__[0]
            assert type(meta).__name__ == 'bounded_str' and meta.max_length == int(bound)
        else:
            assert element_matches(ann, base), (type_name, f.name, ann)


def test_constants_are_class_attributes():
    cmd = idl.struct_class('zeppelin_swarm_msgs/msg/InputCommand')
    assert (cmd.MODE_TRACK, cmd.MODE_HOLD) == (0, 1)
    ref = idl.struct_class('zeppelin_swarm_msgs/msg/Reference')
    assert [ref.MODE_FORMATION, ref.MODE_TRANSITION, ref.MODE_INDIVIDUAL, ref.MODE_HOLD] == [0, 1, 2, 3]
    assert 'MODE_HOLD' not in [f.name for f in dataclasses.fields(cmd)]
    q = idl.struct_class('geometry_msgs/msg/Quaternion')()
    assert (q.x, q.y, q.z, q.w) == (0.0, 0.0, 0.0, 1.0)     # .msg default values


# ---- hand-computed CDR ---------------------------------------------------------------------
class Cdr:
    """Little-endian classic CDR writer: every primitive aligned to its size from the body start."""

    def __init__(self):
        self.body = b''

    def _align(self, n):
        self.body += b'\0' * (-len(self.body) % n)

    def put(self, fmt, *values):
        self._align(struct.calcsize(fmt.lstrip('0123456789')))
        self.body += struct.pack('<' + fmt, *values)

    def string(self, s):
        data = s.encode() + b'\0'
        self.put('I', len(data))
        self.body += data

    def doubles(self, xs):
        self.put('I', len(xs))
        if xs:
            self.put('%dd' % len(xs), *xs)

    def bytes(self):
        return b'\x00\x01\x00\x00' + self.body


def Time(sec, nanosec):
    return idl.struct_class('builtin_interfaces/msg/Time')(sec=sec, nanosec=nanosec)


def Header(sec, nanosec, frame):
    return idl.struct_class('std_msgs/msg/Header')(stamp=Time(sec, nanosec), frame_id=frame)


def test_time_and_header_layout():
    c = Cdr()
    c.put('i', -3)
    c.put('I', 123456789)
    assert Time(-3, 123456789).serialize() == c.bytes()
    c.string('world')
    assert Header(-3, 123456789, 'world').serialize() == c.bytes()
    assert len(c.body) == 8 + 4 + 6


@pytest.mark.parametrize('output', [[], [3.5]])
def test_agent_state_layout(output):
    cls = idl.struct_class('zeppelin_swarm_msgs/msg/AgentState')
    msg = cls(header=Header(1700000000, 42, 'world'), agent_id=7, state=[1.0, -2.0],
              actuator=[0.25], output=output, stale=True)
    c = Cdr()
    c.put('i', 1700000000)
    c.put('I', 42)
    c.string('world')                 # body offset 8..17
    c.put('I', 7)                     # agent_id, aligned to 20
    c.doubles([1.0, -2.0])            # length at 24, doubles aligned to 32
    c.doubles([0.25])
    c.doubles(output)
    c.put('?', True)
    assert msg.serialize() == c.bytes()
    assert cls.deserialize(c.bytes()) == msg
    assert c.body[20:24] == struct.pack('<I', 7) and c.body[32:40] == struct.pack('<d', 1.0)


def test_nested_sequences_and_fixed_octet_arrays():
    gid = idl.struct_class('rmw_dds_common/msg/Gid')
    info = idl.struct_class('rmw_dds_common/msg/ParticipantEntitiesInfo')
    node = idl.struct_class('rmw_dds_common/msg/NodeEntitiesInfo')
    g = bytes(range(16))
    msg = info(gid=gid(data=g), node_entities_info_seq=[
        node(node_namespace='/uav1', node_name='plant', reader_gid_seq=[gid(data=g)],
             writer_gid_seq=[])])
    c = Cdr()
    c.body += g
    c.put('I', 1)
    c.string('/uav1')
    c.string('plant')
    c.put('I', 1)
    c.body += g
    c.put('I', 0)
    assert msg.serialize() == c.bytes()


# ---- REP 2011 type hashes --------------------------------------------------------------------
# Published by rosidl in generated C sources (`*__description.c`, `*_EXPECTED_HASH`) of ROS 2
# Iron and later; these three standard types have not changed since.
PUBLISHED = {
    'builtin_interfaces/msg/Time':
        'RIHS01_b106235e25a4c5ed35098aa0a61a3ee9c9b18d197f398b0e4206cea9acf9c197',
    'std_msgs/msg/Header':
        'RIHS01_f49fb3ae2cf070f793645ff749683ac6b06203e41c891e17701b1cb597ce6a01',
    'geometry_msgs/msg/Point':
        'RIHS01_6963084842a9b04494d6b2941d11444708d892da2f4b09843b9c43f42a7f6881',
    # char[16], bounded strings and nested sequences (rmw_dds_common, Jazzy's 16-byte GID)
    'rmw_dds_common/msg/Gid':
        'RIHS01_ab6f21cfbb0a6dbb837161e1110c2051a2850ed9f9c53944d7115d9bcebedf71',
    'rmw_dds_common/msg/NodeEntitiesInfo':
        'RIHS01_8ffef65ee2d088c63b1e8fcd31e800ba9fc8dbe0ee15ca60d1676de5218087a7',
    # service halves, hashed as messages under their own names: share/std_srvs/srv/Trigger.json
    # and Empty.json ("type_hashes") of the Jazzy build of this machine (common_interfaces 5.3.5)
    'std_srvs/srv/Trigger_Request':
        'RIHS01_d010825374ce8918e72bfd826c82603e60f45419e932ea976f807b74a863a199',
    'std_srvs/srv/Trigger_Response':
        'RIHS01_2d946c21e2fc3f1e9ca6986a8191d85fcc70097a8bb7771a053564bc47009cdf',
    'std_srvs/srv/Empty_Request':
        'RIHS01_458eaf200a3f63d9cc53d19436edebc0c140ef4c93ca75d5bd4ce19fd7759e35',
    'std_srvs/srv/Empty_Response':
        'RIHS01_0a2858b3f60df644a61d0fa44cfc923a3d3628e0ad9c8ad8534b1a2c92a413dc',
}


@pytest.mark.parametrize('type_name', sorted(PUBLISHED))
def test_type_hash_equals_rosidl(type_name):
    assert typehash.type_hash(type_name) == PUBLISHED[type_name]


def test_type_hash_sees_layout_changes_not_comments():
    spec_a = 'float64 x  # metres\nuint32 n\n'
    spec_b = '# another comment\nfloat64 x\nuint32 n\n'
    spec_c = 'uint32 n\nfloat64 x\n'
    descs = []
    for text in (spec_a, spec_b, spec_c):
        spec = msgdefs.parse_msg(text, 'demo_msgs/msg/Demo')
        descs.append([(f.name, typehash._field_type(f.type)['type_id']) for f in spec.fields])
    assert descs[0] == descs[1] != descs[2]
    assert typehash.user_data('std_msgs/msg/Header') == \
        f'typehash={PUBLISHED["std_msgs/msg/Header"]};'.encode()


def test_bad_definition_names_file_and_line():
    with pytest.raises(msgdefs.MsgDefinitionError, match=r'x\.msg:2: '):
        msgdefs.parse_msg('float64 a\nfloat64[ b\n', 'demo_msgs/msg/X', 'x.msg')
    with pytest.raises(msgdefs.MsgDefinitionError, match='no Nope.msg'):
        msgdefs.load_spec('zeppelin_swarm_msgs/msg/Nope')


def test_definitions_of_a_sourced_colcon_workspace_are_found(tmp_path, monkeypatch):
    """A colcon install keeps the package's definitions in install/zeppelin_swarm/share/...
    and an interface package's in install/<pkg>/share/<pkg>/msg: both are searched once
    AMENT_PREFIX_PATH (what install/setup.bash sets) names the prefixes."""
    ours, other = tmp_path / 'install' / 'zeppelin_swarm', tmp_path / 'install' / 'demo_msgs'
    (other / 'share' / 'demo_msgs' / 'msg').mkdir(parents=True)
    (other / 'share' / 'demo_msgs' / 'msg' / 'Pair.msg').write_text('float64 a\nint32 b\n')
    monkeypatch.setenv('AMENT_PREFIX_PATH', f'{ours}:{other}')
    msgdefs.load_spec.cache_clear()
    try:
        dirs = msgdefs._search_dirs('zeppelin_swarm_msgs')
        assert ours / 'share' / 'zeppelin_swarm' / 'msg_defs' / 'msg' in dirs
        spec = msgdefs.load_spec('demo_msgs/msg/Pair')
        assert [(f.type.base, f.name) for f in spec.fields] == [('float64', 'a'), ('int32', 'b')]
        # the shipped standard interfaces win over a sourced workspace's copies
        std = msgdefs._search_dirs('std_msgs')
        assert std.index(ROOT / 'zeppelin_swarm' / 'ros' / 'interfaces' / 'std_msgs' / 'msg') \
            < std.index(other / 'share' / 'std_msgs' / 'msg')
    finally:
        msgdefs.load_spec.cache_clear()


def test_dds_node_without_a_definition_exits_2_in_one_line(capsys):
    """As on rclpy (a package not built): no traceback, one line naming the type, status 2."""
    from zeppelin_swarm.ros import dds_backend
    with pytest.raises(SystemExit) as exc:
        dds_backend.message_class('zeppelin_swarm_msgs/msg/Nope')
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith('zeppelin_swarm_msgs/msg/Nope: error: ') \
        and 'no Nope.msg' in err[0], err


# -- the fast codec (ros/cdr.py) gives the binding's bytes, both ways ----------------------
_INT_RANGE = {'byte': (0, 255), 'char': (0, 255), 'uint8': (0, 255), 'int8': (-128, 127),
              'int16': (-2**15, 2**15 - 1), 'uint16': (0, 2**16 - 1),
              'int32': (-2**31, 2**31 - 1), 'uint32': (0, 2**32 - 1),
              'int64': (-2**63, 2**63 - 1), 'uint64': (0, 2**64 - 1)}


def _random_value(rng, ftype, depth=0):
    """A random value of ``ftype`` as the binding holds it (fixed octet arrays as bytes)."""
    def one(element):
        base = element.base
        if not element.is_primitive:
            return _random_sample(rng, base, depth + 1)
        if base == 'bool':
            return bool(rng.integers(2))
        if base in ('float32', 'float64'):
            x = float(rng.normal() * 10.0 ** rng.integers(-3, 4))
            return float(np.float32(x)) if base == 'float32' else x
        if base == 'string':
            n = int(rng.integers(0, (element.string_bound or 12) + 1))
            return ''.join(rng.choice(list('abcxyz_/ é€'), n))
        lo, hi = _INT_RANGE[base]
        return int(rng.integers(lo, hi, endpoint=True, dtype=np.int64 if lo < 0 else np.uint64))
    if ftype.array is None:
        return one(ftype)
    n = ftype.size if ftype.array == 'fixed' else int(rng.integers(0, min(ftype.size or 5, 5) + 1))
    values = [one(ftype.element()) for _ in range(n)]
    octet = ftype.base in ('byte', 'char', 'uint8') and ftype.array == 'fixed'
    return bytes(values) if octet else values           # the binding's octet arrays: bytes


def _random_sample(rng, type_name, depth=0):
    cls = idl.struct_class(type_name)
    return cls(**{f.name: _random_value(rng, f.type, depth)
                  for f in msgdefs.load_spec(type_name).fields})


@pytest.mark.parametrize('type_name', ALL)
def test_fast_codec_bytes_equal_the_bindings_both_ways(type_name):
    """For 25 random samples of every message type (empty and full sequences, every numeric
    range, multi-byte UTF-8): cdr.codec(cls).encode(msg) == msg.serialize() (XCDR1), and
    decoding the binding's bytes gives the sample back."""
    from zeppelin_swarm.ros import cdr
    cls = idl.struct_class(type_name)
    codec = cdr.codec(cls)
    assert codec is not None, f'{type_name}: no fast codec'
    rng = np.random.default_rng(abs(hash(type_name)) % 2**32)
    for _ in range(25):
        msg = _random_sample(rng, type_name)
        wire = msg.serialize(use_version_2=False)
        assert codec.encode(msg) == wire, msg
        assert codec.decode(wire) == cls.deserialize(wire) == msg
    assert codec.decode(b'\x00\x00\x00\x00' + wire[4:]) is None     # big-endian: the binding's
