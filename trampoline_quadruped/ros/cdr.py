"""
CDR (XCDR1) encoders and decoders for the control loop's hot messages.

The 200 Hz loop publishes and takes its messages as serialized bytes (``publish(bytes)``
and ``raw=True`` subscriptions): rclpy's generic path converts every message between C
and Python objects field by field (for ``sensor_msgs/Imu`` that is three numpy covariance
arrays per sample), which measured about half of the graph's per-tick CPU. The bytes on
the wire are exactly what rclpy would send (tests compare every encoder with
``rclpy.serialization.serialize_message`` and every decoder with ``deserialize_message``),
so any ROS node sees ordinary standard messages.

Layout rules (OMG CDR, as Fast DDS writes it): a 4-byte encapsulation header (``00 01``
little endian, ``00 00`` big endian, then two option bytes), then the fields with each
primitive aligned to its size (8 at most) counted from the end of that header; strings are
a uint32 length that includes the terminating NUL, the bytes and the NUL; sequences are a
uint32 count and the elements. The decoders read with ``recording.cdr.CdrReader`` (plain
CDR either byte order, bounds checked). Pure Python (struct); imports nothing from ROS.
"""
import math
import struct
from typing import List, Sequence, Tuple

from ..recording.cdr import (align_pad as _pad, CdrReader, decode_joint_state,  # noqa: F401
                             ENCAPSULATION_LE as ENCAP_LE, JointStateDecoder)

_U32 = struct.Struct('<I')
_STAMP = struct.Struct('<iI')
_IMU_DOUBLES = 37           # orientation 4 + 9 cov, angular velocity 3 + 9, accel 3 + 9
_IMU_BODY = struct.Struct('<37d')
_POINTS4 = struct.Struct('<12f')
_ZERO9 = (0.0,) * 9


def _cdr_string(text: str) -> bytes:
    """Encode ``text`` as a CDR string (the caller has aligned the offset to 4)."""
    data = text.encode('utf-8') + b'\x00'
    return _U32.pack(len(data)) + data


def stamp_ns(sec: int, nanosec: int) -> int:
    """builtin_interfaces/Time fields -> integer nanoseconds."""
    return sec * 1_000_000_000 + nanosec


def split_ns(ns: int) -> Tuple[int, int]:
    """Integer nanoseconds -> (sec, nanosec)."""
    return ns // 1_000_000_000, ns % 1_000_000_000


class _HeaderEncoder:
    """A std_msgs/Header with a fixed frame_id: the string part is packed once."""

    def __init__(self, frame_id: str):
        self.frame = _cdr_string(frame_id)
        self.end = 4 + 8 + len(self.frame)       # offset in the buffer after the header

    def body_pad(self, align: int) -> bytes:
        return b'\x00' * _pad(self.end - 4, align)


# -- sensor_msgs/Imu ------------------------------------------------------------------------
class ImuEncoder:
    """
    sensor_msgs/Imu with a fixed frame and covariances.

    :param cov: (orientation, angular velocity, linear acceleration) covariances, 9 each.
    """

    def __init__(self, frame_id: str, cov: Sequence[Sequence[float]] = (_ZERO9,) * 3):
        self._head = _HeaderEncoder(frame_id)
        self._pad = self._head.body_pad(8)
        self._cov = [tuple(float(v) for v in c) for c in cov]
        if len(self._cov) != 3 or any(len(c) != 9 for c in self._cov):
            raise ValueError('Imu covariances: three sequences of 9 values')

    def encode(self, sec: int, nanosec: int, quat: Sequence[float], gyro: Sequence[float],
               accel: Sequence[float]) -> bytes:
        """Serialize one sample (quaternion x, y, z, w; rad/s; m/s^2, all in the frame)."""
        c0, c1, c2 = self._cov
        body = _IMU_BODY.pack(quat[0], quat[1], quat[2], quat[3], *c0,
                              gyro[0], gyro[1], gyro[2], *c1,
                              accel[0], accel[1], accel[2], *c2)
        return ENCAP_LE + _STAMP.pack(sec, nanosec) + self._head.frame + self._pad + body


def decode_imu(buf) -> Tuple[int, int, tuple, tuple, tuple]:
    """
    Return (sec, nanosec, quat (x, y, z, w), gyro (3,), accel (3,)) of a serialized Imu.

    :raises ValueError: on a malformed buffer.
    """
    r = CdrReader(buf)
    sec, nsec = r.stamp()
    r.string()
    v = r.float64s(_IMU_DOUBLES)
    return sec, nsec, v[0:4], v[13:16], v[25:28]


class _RepeatingFrame:
    """
    A decoder's fast path for a publisher that repeats its header's frame_id.

    The bytes of the last message's frame_id (its length and characters) are kept; a
    message with the same bytes at the same place has the same layout after it, so its body
    is one precompiled ``struct`` read at a known offset. Anything else (another frame, big
    endian, a short buffer) takes the full decoder, which also learns the new layout.
    """

    def __init__(self, body: struct.Struct, align: int, lead: int = 0):
        self._body, self._align, self._lead = body, align, lead
        self._key = b''
        self._off = self._end = 0

    def fast(self, buf):
        """Return (sec, nsec, body values) on the fast path, else None."""
        key = self._key
        if (key and len(buf) >= self._end and buf[0] == 0 and buf[1] == 1
                and buf[12:12 + len(key)] == key):
            sec, nsec = _STAMP.unpack_from(buf, 4)
            if nsec < 1_000_000_000:
                return sec, nsec, self._body.unpack_from(buf, self._off)
        return None

    def learn(self, buf) -> None:
        """Keep the layout of ``buf`` (already decoded without error by the full decoder)."""
        if buf[0] != 0 or buf[1] != 1:
            return
        end = 16 + _U32.unpack_from(buf, 12)[0]              # after the frame_id
        off = end + _pad(end - 4, 4) + self._lead           # e.g. a 4-aligned count
        off += _pad(off - 4, self._align)
        self._key, self._off, self._end = bytes(buf[12:end]), off, off + self._body.size


class ImuDecoder:
    """:func:`decode_imu` with the repeating-frame fast path (same results, same errors)."""

    def __init__(self):
        self._rep = _RepeatingFrame(_IMU_BODY, 8)

    def decode(self, buf) -> Tuple[int, int, tuple, tuple, tuple]:
        got = self._rep.fast(buf)
        if got is None:
            out = decode_imu(buf)
            self._rep.learn(buf)
            return out
        sec, nsec, v = got
        return sec, nsec, v[0:4], v[13:16], v[25:28]


# -- geometry_msgs/PolygonStamped (4 points) -------------------------------------------------
class PolygonEncoder:
    """geometry_msgs/PolygonStamped of the four feet (leg order) with a fixed frame."""

    def __init__(self, frame_id: str = 'base_link'):
        self._head = _HeaderEncoder(frame_id)
        self._count = self._head.body_pad(4) + _U32.pack(4)

    def encode(self, sec: int, nanosec: int, xyz12: Sequence[float]) -> bytes:
        """Serialize 4 points given as 12 floats (x, y, z per leg, m)."""
        return (ENCAP_LE + _STAMP.pack(sec, nanosec) + self._head.frame + self._count
                + _POINTS4.pack(*xyz12))


def decode_polygon(buf) -> Tuple[int, int, str, List[float]]:
    """
    Return (sec, nanosec, frame_id, 12 floats) of a PolygonStamped with 4 finite points.

    :raises ValueError: on a malformed buffer, a point count other than 4 or a non-finite
        value.
    """
    r = CdrReader(buf)
    sec, nsec = r.stamp()
    frame = r.string()
    n = r.uint32()
    if n != 4:
        raise ValueError(f'expected 4 points (LF, RF, LH, RH), got {n}')
    v = r.unpack('12f', 48, 4)
    for x in v:
        if not math.isfinite(x):
            raise ValueError('non-finite foot position')
    return sec, nsec, frame, list(v)


_COUNT_POINTS4 = struct.Struct('<I12f')


class PolygonDecoder:
    """:func:`decode_polygon` with the repeating-frame fast path (same results and errors)."""

    def __init__(self):
        self._rep = _RepeatingFrame(_COUNT_POINTS4, 4)
        self._frame = ''

    def decode(self, buf) -> Tuple[int, int, str, List[float]]:
        got = self._rep.fast(buf)
        if got is not None:
            sec, nsec, v = got
            if v[0] == 4:
                pts = list(v[1:])
                for x in pts:
                    if not math.isfinite(x):
                        raise ValueError('non-finite foot position')
                return sec, nsec, self._frame, pts
        out = decode_polygon(buf)
        self._rep.learn(buf)
        self._frame = out[2]
        return out


# -- sensor_msgs/JointState ------------------------------------------------------------------
class JointStateEncoder:
    """sensor_msgs/JointState with fixed names (and frame)."""

    def __init__(self, names: Sequence[str], frame_id: str = ''):
        self._head = _HeaderEncoder(frame_id)
        self.n = len(names)
        parts = [self._head.body_pad(4), _U32.pack(self.n)]
        off = self._head.end + len(parts[0]) + 4
        for name in names:
            pad = b'\x00' * _pad(off - 4, 4)
            s = _cdr_string(name)
            parts += [pad, s]
            off += len(pad) + len(s)
        self._names = b''.join(parts)
        self._off = off                           # buffer offset after the names
        self._seq = struct.Struct(f'<{self.n}d')

    def encode(self, sec: int, nanosec: int, position: Sequence[float],
               velocity: Sequence[float] = (), effort: Sequence[float] = ()) -> bytes:
        """Serialize one message; each array is empty or has one value per name."""
        out = [ENCAP_LE, _STAMP.pack(sec, nanosec), self._head.frame, self._names]
        off = self._off
        for arr in (position, velocity, effort):
            n = len(arr)
            if n not in (0, self.n):
                raise ValueError(f'JointState array of {n} values for {self.n} names')
            pad = _pad(off - 4, 4)
            out.append(b'\x00' * pad + _U32.pack(n))
            off += pad + 4
            if n:
                pad = _pad(off - 4, 8)
                out.append(b'\x00' * pad + self._seq.pack(*arr))
                off += pad + 8 * n
        return b''.join(out)


# -- geometry_msgs/Twist ---------------------------------------------------------------------
_TWIST = struct.Struct('<6d')


def encode_twist(vx: float, vy: float, vz: float, wx: float, wy: float, wz: float) -> bytes:
    """Serialize a geometry_msgs/Twist (linear x, y, z, angular x, y, z)."""
    return ENCAP_LE + _TWIST.pack(vx, vy, vz, wx, wy, wz)


def decode_twist(buf) -> Tuple[float, float, float, float, float, float]:
    """
    Return (linear x, y, z, angular x, y, z) of a serialized geometry_msgs/Twist.

    The values are as sent (m/s, rad/s), non-finite ones included: the caller validates.

    :raises ValueError: on a malformed buffer.
    """
    return CdrReader(buf).float64s(6)


# -- rosgraph_msgs/Clock, nav_msgs/Odometry -------------------------------------------------
def encode_clock(sec: int, nanosec: int) -> bytes:
    """Serialize a rosgraph_msgs/Clock."""
    return ENCAP_LE + _STAMP.pack(sec, nanosec)


class OdometryEncoder:
    """nav_msgs/Odometry with fixed frames and zero covariances."""

    _TWIST = struct.Struct('<6d')

    def __init__(self, frame_id: str = 'odom', child_frame_id: str = 'base_link'):
        self._head = _HeaderEncoder(frame_id)
        off = self._head.end
        pad4 = self._head.body_pad(4)
        child = _cdr_string(child_frame_id)
        off += len(pad4) + len(child)
        self._mid = self._head.frame + pad4 + child + b'\x00' * _pad(off - 4, 8)
        self._zeros36 = b'\x00' * (36 * 8)

    def encode(self, sec: int, nanosec: int, pos: Sequence[float], quat: Sequence[float],
               lin: Sequence[float], ang: Sequence[float]) -> bytes:
        """Serialize pose (m, quaternion x y z w) and twist (m/s, rad/s; child frame)."""
        return b''.join((
            ENCAP_LE, _STAMP.pack(sec, nanosec), self._mid,
            struct.pack('<7d', pos[0], pos[1], pos[2], quat[0], quat[1], quat[2], quat[3]),
            self._zeros36,
            self._TWIST.pack(lin[0], lin[1], lin[2], ang[0], ang[1], ang[2]),
            self._zeros36))
