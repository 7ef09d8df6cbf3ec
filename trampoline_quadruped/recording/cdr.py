"""
CDR (the ROS 2 wire format) without rclpy: header stamps, small readers and writers.

A ROS 2 message on the wire is a 4-byte encapsulation header (``00 01`` little endian or
``00 00`` big endian CDR, then two option bytes) followed by the fields. When the first
field is a ``std_msgs/Header``, its ``builtin_interfaces/Time stamp`` (``int32 sec``,
``uint32 nanosec``) sits at bytes 4..12, aligned from the end of the encapsulation header.
"""
import struct
from typing import Callable, List, Optional, Tuple

_LE = struct.Struct('<iI')
_BE = struct.Struct('>iI')
#: Encapsulation ids: CDR_BE, CDR_LE, PL_CDR_BE, PL_CDR_LE and the XCDR2 variants.
_LITTLE = (0x0001, 0x0003, 0x0007, 0x0009, 0x000b)
_BIG = (0x0000, 0x0002, 0x0006, 0x0008, 0x000a)


def header_stamp_ns(data: bytes) -> Optional[int]:
    """
    Header stamp of a serialized message whose first field is a ``std_msgs/Header``.

    :param data: the CDR bytes as received (with the 4-byte encapsulation header).
    :returns: the stamp in ns since the stamp's epoch, or None if the bytes are too short,
        the encapsulation is unknown, or the stamp is invalid (negative, nanosec >= 1e9).
    """
    if len(data) < 12:
        return None
    kind = (data[0] << 8) | data[1]
    if kind in _LITTLE:
        sec, nsec = _LE.unpack_from(data, 4)
    elif kind in _BIG:
        sec, nsec = _BE.unpack_from(data, 4)
    else:
        return None
    if sec < 0 or nsec >= 1_000_000_000:
        return None
    return sec * 1_000_000_000 + nsec


# -- reading and writing whole messages ----------------------------------------------------
# Plain CDR as rmw writes it: each primitive aligned to its size (8 at most) counted from the
# end of the 4-byte encapsulation header; a string is a uint32 length that includes the
# terminating NUL, the bytes, the NUL; a sequence is a uint32 count, then the elements.
ENCAPSULATION_LE = b'\x00\x01\x00\x00'
_STRUCTS = {}


def align_pad(offset: int, align: int) -> int:
    """Return the padding that brings ``offset`` (counted after the encapsulation) to ``align``."""
    return (-offset) % align


def _struct(fmt: str) -> struct.Struct:
    s = _STRUCTS.get(fmt)
    if s is None:
        s = _STRUCTS[fmt] = struct.Struct(fmt)
    return s


class CdrReader:
    """
    Sequential reader of one CDR message (either byte order).

    :param data: the serialized message with its encapsulation header.
    :raises ValueError: (from every method) on truncated data, an unknown encapsulation, a
        string without its NUL or that is not UTF-8, or an implausible sequence length.
    """

    def __init__(self, data: bytes):
        if len(data) < 4:
            raise ValueError(f'CDR message of {len(data)} bytes has no encapsulation header')
        kind = (data[0] << 8) | data[1]
        # Plain CDR only: parameter-list and XCDR2 bodies align differently (XCDR2 aligns
        # 8-byte values to 4), so reading them with these rules would give wrong values.
        if kind == 0x0001:
            self._e = '<'
        elif kind == 0x0000:
            self._e = '>'
        else:
            raise ValueError(f'unsupported CDR encapsulation 0x{kind:04x} (plain CDR only)')
        self._data = data
        self._pos = 4

    def _take(self, fmt: str, size: int, align: int):
        pos = self._pos
        pad = (-(pos - 4)) % align
        pos += pad
        end = pos + size
        if end > len(self._data):
            raise ValueError(f'CDR message truncated at byte {pos} ({len(self._data)} bytes)')
        self._pos = end
        return _struct(self._e + fmt).unpack_from(self._data, pos)

    def tell(self) -> int:
        """Return the byte offset of the next field (encapsulation header included)."""
        return self._pos

    @property
    def little_endian(self) -> bool:
        return self._e == '<'

    def uint32(self) -> int:
        return self._take('I', 4, 4)[0]

    def int32(self) -> int:
        return self._take('i', 4, 4)[0]

    def float64s(self, n: int) -> Tuple[float, ...]:
        """Return ``n`` consecutive float64 values."""
        if n == 0:
            return ()
        return self._take(f'{n}d', 8 * n, 8)

    def stamp(self) -> Tuple[int, int]:
        """Return a builtin_interfaces/Time as (sec, nanosec); ValueError if nanosec >= 1e9."""
        sec, nsec = self._take('iI', 8, 4)
        if nsec >= 1_000_000_000:
            raise ValueError(f'invalid stamp: nanosec {nsec} >= 1e9')
        return sec, nsec

    def stamp_ns(self) -> int:
        """Return a builtin_interfaces/Time as ns; ValueError if nanosec >= 1e9."""
        sec, nsec = self.stamp()
        return sec * 1_000_000_000 + nsec

    def unpack(self, fmt: str, size: int, align: int) -> tuple:
        """Read ``size`` bytes of the struct format ``fmt`` (no byte order), aligned."""
        return self._take(fmt, size, align)

    def string(self) -> str:
        n = self.uint32()
        pos = self._pos
        if n == 0 or pos + n > len(self._data) or self._data[pos + n - 1] != 0:
            raise ValueError(f'CDR string of length {n} at byte {pos} is malformed')
        self._pos = pos + n
        try:
            return bytes(self._data[pos:pos + n - 1]).decode('utf-8')
        except UnicodeDecodeError:
            raise ValueError(f'CDR string at byte {pos} is not UTF-8') from None

    def sequence_length(self, min_element_bytes: int = 1) -> int:
        n = self.uint32()
        if n * min_element_bytes > len(self._data) - self._pos:
            raise ValueError(f'CDR sequence of {n} elements exceeds the message')
        return n

    def strings(self) -> Tuple[str, ...]:
        return tuple(self.string() for _ in range(self.sequence_length(5)))

    def float64_sequence(self) -> Tuple[float, ...]:
        return self.float64s(self.sequence_length(8))


class CdrWriter:
    """Sequential little-endian CDR writer (for messages built once or rarely)."""

    def __init__(self):
        self._buf = bytearray(ENCAPSULATION_LE)

    def align(self, n: int) -> 'CdrWriter':
        """Pad to a multiple of ``n`` bytes from the end of the encapsulation header."""
        self._buf += b'\x00' * ((-(len(self._buf) - 4)) % n)
        return self

    _align = align

    def uint32(self, v: int) -> 'CdrWriter':
        self._align(4)
        self._buf += _struct('<I').pack(v)
        return self

    def int32(self, v: int) -> 'CdrWriter':
        self._align(4)
        self._buf += _struct('<i').pack(v)
        return self

    def float64s(self, values) -> 'CdrWriter':
        values = tuple(float(v) for v in values)
        if values:
            self._align(8)
            self._buf += _struct(f'<{len(values)}d').pack(*values)
        return self

    def stamp(self, ns: int) -> 'CdrWriter':
        sec, nsec = divmod(int(ns), 1_000_000_000)
        return self.int32(sec).uint32(nsec)

    def string(self, text: str) -> 'CdrWriter':
        raw = text.encode('utf-8')
        if b'\x00' in raw:
            raise ValueError('a CDR string cannot contain NUL')
        self.uint32(len(raw) + 1)
        self._buf += raw + b'\x00'
        return self

    def strings(self, texts) -> 'CdrWriter':
        texts = list(texts)
        self.uint32(len(texts))
        for t in texts:
            self.string(t)
        return self

    def float64_sequence(self, values) -> 'CdrWriter':
        values = list(values)
        self.uint32(len(values))
        return self.float64s(values)

    def getvalue(self) -> bytes:
        return bytes(self._buf)


class StampedTemplate:
    """
    Fast CDR of a message that is a header stamp, constant bytes, ``n`` float64, constant bytes.

    Built once from ``head`` (what follows the stamp up to the 8-aligned doubles, written by
    :class:`CdrWriter`) and ``tail``; :meth:`encode` is then one ``struct.pack``.
    """

    def __init__(self, head: bytes, n: int, tail: bytes = b''):
        self._struct = struct.Struct(f'<4siI{len(head)}s{n}d{len(tail)}s')
        self._head, self._tail, self._n = head, tail, n

    @classmethod
    def build(cls, fields: Callable[[CdrWriter], None], n: int,
              tail: Callable[[CdrWriter], None] = None) -> 'StampedTemplate':
        """Template whose constant part is what ``fields`` writes after the stamp."""
        w = CdrWriter().stamp(0)
        fields(w)
        w.align(8)
        head = w.getvalue()[12:]
        t = CdrWriter().float64s([0.0] * n)         # 8-aligned, like the real position
        if tail is not None:
            tail(t)
        return cls(head, n, t.getvalue()[4 + 8 * n:] if n else t.getvalue()[4:])

    def encode(self, stamp_ns: int, *values: float) -> bytes:
        sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
        return self._struct.pack(ENCAPSULATION_LE, sec, nsec, self._head, *values, self._tail)


def decode_joint_state(buf) -> Tuple[int, int, List[str], tuple, tuple, tuple]:
    """
    Return (sec, nanosec, names, position, velocity, effort) of a serialized JointState.

    :raises ValueError: on a malformed buffer.
    """
    r = CdrReader(buf)
    sec, nsec = r.stamp()
    r.string()
    names = list(r.strings())
    return (sec, nsec, names, r.float64_sequence(), r.float64_sequence(),
            r.float64_sequence())


class JointStateDecoder:
    """
    :func:`decode_joint_state` with a fast path for a publisher that repeats its layout.

    The whole layout of the last message is kept (frame_id and names as bytes, the three
    array lengths, the size); a message at least that long with the same frame_id and names
    and the same three lengths is read with one precompiled ``struct``. The names are
    compared as one block first (the project's encoders write zero padding), else string by
    string without the alignment padding between them, which Fast CDR leaves undefined
    (rclpy's serialized JointState also carries 8 bytes past its end). Anything else takes
    the full decoder (same results, same errors), which learns the new layout. The names
    list of the fast path is the same object each time: do not change it.
    """

    def __init__(self):
        self._key = b''
        self._segments: Tuple[Tuple[int, bytes], ...] = ()   # the key without its padding
        self._size = 0
        self._off = 0
        self._body: Optional[struct.Struct] = None
        self._counts: Tuple[int, int, int] = (0, 0, 0)
        self._names: List[str] = []

    def decode(self, buf) -> Tuple[int, int, List[str], tuple, tuple, tuple]:
        key = self._key
        if (key and len(buf) >= self._size and buf[0] == 0 and buf[1] == 1
                and (buf[12:12 + len(key)] == key
                     or all(buf[o:o + len(k)] == k for o, k in self._segments))):
            sec, nsec = _LE.unpack_from(buf, 4)
            v = self._body.unpack_from(buf, self._off)
            n0, n1, n2 = self._counts
            if nsec < 1_000_000_000 and v[0] == n0 and v[1 + n0] == n1 \
                    and v[2 + n0 + n1] == n2:
                return (sec, nsec, self._names, v[1:1 + n0], v[2 + n0:2 + n0 + n1],
                        v[3 + n0 + n1:])
        out = decode_joint_state(buf)
        if buf[0] == 0 and buf[1] == 1:
            self._learn(buf, out)
        return out

    def _learn(self, buf, out) -> None:
        r = CdrReader(buf)
        r.stamp()
        r.string()
        segments = [[12, r.tell()]]                  # frame_id: length, characters, NUL

        def read(field):                             # a field's bytes, without the padding
            start = r.tell() + align_pad(r.tell() - 4, 4)
            value = field()
            if start == segments[-1][1]:
                segments[-1][1] = r.tell()
            else:
                segments.append([start, r.tell()])
            return value

        for _ in range(read(lambda: r.sequence_length(5))):   # the names' count, each name
            read(r.string)
        names_end = r.tell()
        start = names_end + align_pad(names_end - 4, 4)       # the struct starts at a count
        fmt, off = ['<'], start
        for arr in out[3:]:
            pad = align_pad(off - 4, 4)
            fmt.append(f'{pad}xI' if pad else 'I')
            off += pad + 4
            if arr:
                pad = align_pad(off - 4, 8)
                fmt.append((f'{pad}x' if pad else '') + f'{len(arr)}d')
                off += pad + 8 * len(arr)
        self._key, self._size = bytes(buf[12:names_end]), off
        self._segments = tuple((a, bytes(buf[a:e])) for a, e in segments)
        self._off = start
        self._body = struct.Struct(''.join(fmt))
        self._counts = tuple(len(a) for a in out[3:])
        self._names = out[2]


def joint_positions(decoded) -> Tuple[int, Tuple[str, ...], Tuple[float, ...]]:
    """
    ``(stamp ns, names, positions)`` of a :func:`decode_joint_state` result.

    :raises ValueError: names and positions of different lengths.
    """
    sec, nsec, names, positions = decoded[:4]
    if len(names) != len(positions):
        raise ValueError(f'JointState has {len(names)} names but {len(positions)} positions')
    return sec * 1_000_000_000 + nsec, tuple(names), positions


def decode_imu_orientation(data: bytes) -> Tuple[int, Tuple[float, float, float, float]]:
    """``sensor_msgs/msg/Imu`` CDR -> ``(stamp ns, orientation (x, y, z, w))``."""
    r = CdrReader(data)
    stamp = r.stamp_ns()
    r.string()
    return stamp, r.float64s(4)


def decode_odometry_pose(data: bytes):
    """
    ``nav_msgs/msg/Odometry`` CDR -> ``(stamp ns, frame_id, child_frame_id, xyz, xyzw)``.

    :raises ValueError: malformed bytes.
    """
    r = CdrReader(data)
    stamp = r.stamp_ns()
    frame = r.string()
    child = r.string()
    pose = r.float64s(7)
    return stamp, frame, child, pose[:3], pose[3:]


class TfEncoder:
    """
    ``tf2_msgs/msg/TFMessage`` CDR for a fixed list of (parent, child) frame pairs.

    The layout (string lengths, padding) is fixed by the frame names, so one precompiled
    ``struct`` packs a whole message: per transform the stamp, then the translation and
    rotation, between constant bytes. Every transform of one message gets the same stamp.

    :param pairs: ``[(parent frame, child frame), ...]`` in message order.
    """

    def __init__(self, pairs):
        self.pairs = tuple((str(p), str(c)) for p, c in pairs)
        fmt = ['<4sI']                  # encapsulation, sequence length
        pos = 8                         # bytes so far, encapsulation included
        self._consts = []
        for parent, child in self.pairs:
            items = []
            for name in (parent, child):
                raw = name.encode('utf-8')
                if b'\x00' in raw:
                    raise ValueError(f'frame name {name!r} contains NUL')
                items.append(raw)
            # Header: stamp (int32, uint32; 4-aligned, pos is 4-aligned here), frame_id.
            fmt.append('iI')
            pos += 8
            seg = b''
            for raw in items:
                seg += _struct('<I').pack(len(raw) + 1) + raw + b'\x00'
                pad = (-(pos + len(seg) - 4)) % 4
                seg += b'\x00' * pad
            # Translation and rotation: 7 float64, 8-aligned.
            pad8 = (-(pos + len(seg) - 4)) % 8
            seg += b'\x00' * pad8
            fmt.append(f'{len(seg)}s7d')
            pos += len(seg) + 56
            self._consts.append(seg)
        self._struct = struct.Struct(''.join(fmt))
        self._n = len(self.pairs)

    @property
    def size(self) -> int:
        """Bytes of one message."""
        return self._struct.size

    def encode(self, stamp_ns: int, values) -> bytes:
        """
        One TFMessage.

        :param stamp_ns: the stamp of every transform (ns).
        :param values: per pair, in order, the 7 floats x, y, z, qx, qy, qz, qw,
            concatenated (length 7 * number of pairs).
        """
        sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
        args = [ENCAPSULATION_LE, self._n]
        k = 0
        for seg in self._consts:
            args += (sec, nsec, seg)
            args += values[k:k + 7]
            k += 7
        if k != len(values):
            raise ValueError(f'expected {k} values for {self._n} transforms, got {len(values)}')
        return self._struct.pack(*args)


def tf_first_stamp_ns(data: bytes) -> Optional[int]:
    """Stamp of the first transform of a TFMessage (None if empty or malformed)."""
    try:
        r = CdrReader(data)
        if r.uint32() == 0:
            return None
        return r.stamp_ns()
    except ValueError:
        return None
