"""A fast XCDR1 codec for the DDS backend's message classes: the same bytes as the binding's.

The cyclonedds Python binding serialises a sample by walking its type's *machines* (one
object per member, one Python call per member and per alignment), ~40 us for an
``AgentState`` and ~33 us back on this VM: most of a follower tick when nodes are separate
processes. :func:`codec` compiles the same machines (``cls.__idl__.v1_machine``, the
XCDR1 plain layout our final structs use) once per class into a flat list of steps on a
``bytearray`` with precompiled :class:`struct.Struct` objects, ~5x faster both ways. The
layout is not restated here: every step takes its struct code, size and alignment from the
binding's machine (alignment relative to the end of the 4-byte encapsulation header, at most
8; a sequence aligns its elements only when it has any; strings carry their NUL), so the bytes
are those of ``msg.serialize(use_version_2=False)`` (``test_ros_msgs`` checks every message
type both ways). A class with a machine the codec does not know (unions, enums, optionals,
appendable or mutable structs) has no codec (None): the caller uses the binding.
"""
import struct
import sys

from cyclonedds.idl._machinery import (ArrayMachine, ByteArrayMachine, BytesMachine,
                                       InstanceMachine, PlainCdrV2ArrayOfPrimitiveMachine,
                                       PlainCdrV2SequenceOfPrimitiveMachine, PrimitiveMachine,
                                       SequenceMachine, StringMachine, StructMachine)

__all__ = ['Codec', 'codec', 'sample_bytes']

_U32 = struct.Struct('<I')
_MAX_ALIGN = 8                  # XCDR1
_ZEROS = bytes(8)


class _Unsupported(Exception):
    pass


def _resolved(m):
    """A nested struct's machine (the binding refers to it through an InstanceMachine)."""
    while isinstance(m, InstanceMachine):
        idl = m.type.__idl__
        idl.populate()
        m = idl.v2_machine if m.use_version_2 else idl.v1_machine
    return m


_FIXED = (PrimitiveMachine, PlainCdrV2ArrayOfPrimitiveMachine)


def _fixed(m):
    """``(Struct, alignment, is_array)`` of a primitive or a fixed array of primitives."""
    return (struct.Struct('<' + m.code), min(m.alignment, _MAX_ALIGN),
            isinstance(m, PlainCdrV2ArrayOfPrimitiveMachine))


def _align(out, align):
    """Pad ``out`` to a multiple of ``align`` counted from the end of the 4-byte header."""
    pad = -(len(out) - 4) % align
    if pad:
        out += _ZEROS[:pad]


def _count(out, n, bound, what):
    """The uint32 length of a string, sequence or octet sequence, at 4-byte alignment."""
    if bound and n > bound:
        raise ValueError(f'{what} longer than bound.')
    _align(out, 4)
    out += _U32.pack(n)


def _encoder(m):
    """``enc(out, value)`` appending ``value`` as machine ``m`` would (``out`` holds the
    4-byte header first)."""
    m = _resolved(m)
    if isinstance(m, StructMachine):
        members = [(name, _encoder(sub)) for name, sub in m.members_machines.items()]

        def enc(out, value):
            for name, sub in members:
                sub(out, getattr(value, name))
        return enc
    if isinstance(m, _FIXED):
        code, align, many = _fixed(m)

        def enc(out, value):
            _align(out, align)
            out += code.pack(*value) if many else code.pack(value)
        return enc
    if isinstance(m, StringMachine):
        bound = m.bound

        def enc(out, value):
            if bound and len(value) > bound:
                raise ValueError('String longer than bound.')
            data = value.encode('utf-8')
            _count(out, len(data) + 1, None, 'String')
            out += data
            out += b'\0'
        return enc
    if isinstance(m, PlainCdrV2SequenceOfPrimitiveMachine):
        code, bound = m.code, m.max_length
        align = min(m.alignment, _MAX_ALIGN)

        def enc(out, value):
            n = len(value)
            _count(out, n, bound, 'Sequence')
            if n:
                _align(out, align)
                out += struct.pack(f'<{n}{code}', *value)
        return enc
    if isinstance(m, BytesMachine):
        bound = m.bound

        def enc(out, value):
            _count(out, len(value), bound, 'Bytes')
            out += value
        return enc
    if isinstance(m, ByteArrayMachine):
        size = m.size

        def enc(out, value):
            if len(value) != size:
                raise ValueError('Incorrectly sized array.')
            out += value
        return enc
    if isinstance(m, (SequenceMachine, ArrayMachine)) and not m.add_size_header:
        sub = _encoder(m.submachine)
        fixed = m.size if isinstance(m, ArrayMachine) else None
        bound = None if fixed is not None else m.maxlen

        def enc(out, value):
            if fixed is not None and len(value) != fixed:
                raise ValueError('Incorrectly sized array.')
            if fixed is None:
                _count(out, len(value), bound, 'Sequence')
            for v in value:
                sub(out, v)
        return enc
    raise _Unsupported(type(m).__name__)


def _read_count(data, pos):
    """``(n, pos)``: a uint32 length at 4-byte alignment (as :func:`_count` wrote it)."""
    pos += -(pos - 4) % 4
    return _U32.unpack_from(data, pos)[0], pos + 4


def _decoder(m):
    """``dec(data, pos) -> (value, pos)`` reading machine ``m``'s layout from ``data``
    (header included: positions align on ``pos - 4``)."""
    m = _resolved(m)
    if isinstance(m, StructMachine):
        members = [(name, _decoder(sub)) for name, sub in m.members_machines.items()]
        cls = m.type

        def dec(data, pos):
            values = {}
            for name, sub in members:
                values[name], pos = sub(data, pos)
            return cls(**values), pos
        return dec
    if isinstance(m, _FIXED):
        code, align, many = _fixed(m)

        def dec(data, pos):
            pos += -(pos - 4) % align
            values = code.unpack_from(data, pos)
            return (list(values) if many else values[0]), pos + code.size
        return dec
    if isinstance(m, StringMachine):
        def dec(data, pos):
            n, pos = _read_count(data, pos)
            return data[pos:pos + n - 1].decode('utf-8'), pos + n
        return dec
    if isinstance(m, PlainCdrV2SequenceOfPrimitiveMachine):
        code, size = m.code, m.size
        align = min(m.alignment, _MAX_ALIGN)

        def dec(data, pos):
            n, pos = _read_count(data, pos)
            if not n:
                return [], pos
            pos += -(pos - 4) % align
            return list(struct.unpack_from(f'<{n}{code}', data, pos)), pos + n * size
        return dec
    if isinstance(m, BytesMachine):
        def dec(data, pos):
            n, pos = _read_count(data, pos)
            return bytes(data[pos:pos + n]), pos + n
        return dec
    if isinstance(m, ByteArrayMachine):
        size = m.size

        def dec(data, pos):
            return bytes(data[pos:pos + size]), pos + size
        return dec
    if isinstance(m, (SequenceMachine, ArrayMachine)) and not m.add_size_header:
        sub = _decoder(m.submachine)
        fixed = m.size if isinstance(m, ArrayMachine) else None

        def dec(data, pos):
            n, pos = _read_count(data, pos) if fixed is None else (fixed, pos)
            out = []
            for _ in range(n):
                value, pos = sub(data, pos)
                out.append(value)
            return out, pos
        return dec
    raise _Unsupported(type(m).__name__)


class Codec:
    """``encode(msg) -> bytes`` and ``decode(data) -> msg`` of one message class, XCDR1
    little-endian with its encapsulation header (what our writers send)."""

    def __init__(self, cls):
        cls.__idl__.populate()
        machine = cls.__idl__.v1_machine
        self.cls = cls
        self.header = bytes(cls().serialize(use_version_2=False)[:4])
        self._enc, self._dec = _encoder(machine), _decoder(machine)

    def encode(self, msg):
        out = bytearray(self.header)
        self._enc(out, msg)
        return bytes(out)

    def sample(self, msg):
        """The bytes a DDS writer sends for ``msg``: :meth:`encode` padded with zeros to a
        multiple of 4, as the binding's ``DataWriter.write`` pads a sample."""
        data = self.encode(msg)
        pad = -len(data) % 4
        return data + _ZEROS[:pad] if pad else data

    def decode(self, data):
        """The message of ``data``; None when ``data`` is not in this codec's encoding (another
        endianness or XCDR2 from a foreign writer: the binding then decodes it)."""
        if data[:4] != self.header:
            return None
        return self._dec(data, 4)[0]


_codecs = {}


def codec(cls):
    """The :class:`Codec` of message class ``cls`` (built once), or None when a member's
    machine is not one the codec compiles or the host is big-endian."""
    if cls not in _codecs:
        try:
            _codecs[cls] = Codec(cls) if sys.byteorder == 'little' else None
        except _Unsupported:
            _codecs[cls] = None
    return _codecs[cls]


def sample_bytes(msg):
    """The bytes a writer of the DDS backend sends for ``msg`` (XCDR1 with its encapsulation
    header, padded to 4 bytes): the codec's, or the binding's where there is no codec."""
    c = codec(type(msg))
    if c is not None:
        return c.sample(msg)
    data = bytes(msg.serialize(use_version_2=False))
    return data + _ZEROS[:-len(data) % 4]
