"""Message <-> numpy conversions for the topic contract (no math beyond repacking)."""
import math
import threading
from typing import Dict, List, NamedTuple, Optional, Sequence, Tuple

from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point32, PolygonStamped
import numpy as np
from sensor_msgs.msg import JointState

from . import cdr
from ..core.attitude import quat_to_rpy
from ..core.legs import LEGS


def stamp_to_ns(stamp: Time) -> int:
    """builtin_interfaces/Time -> integer nanoseconds."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def ns_to_stamp(ns: int) -> Time:
    """Integer nanoseconds -> builtin_interfaces/Time."""
    return Time(sec=int(ns // 1_000_000_000), nanosec=int(ns % 1_000_000_000))


def polygon_to_array(msg: PolygonStamped) -> np.ndarray:
    """
    Convert a PolygonStamped with 4 points in leg order to a (4, 3) float array.

    :raises ValueError: on a wrong number of points or non-finite values.
    """
    pts = msg.polygon.points
    if len(pts) != 4:
        raise ValueError(f'expected 4 points (LF, RF, LH, RH), got {len(pts)}')
    arr = np.array([[p.x, p.y, p.z] for p in pts], dtype=float)
    if not np.isfinite(arr).all():
        raise ValueError('non-finite foot position')
    return arr


def array_to_polygon(arr: np.ndarray, stamp: Time, frame_id: str = 'base_link'
                     ) -> PolygonStamped:
    """(4, 3) array -> PolygonStamped (points in leg order)."""
    msg = PolygonStamped()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.polygon.points = [Point32(x=float(r[0]), y=float(r[1]), z=float(r[2])) for r in arr]
    return msg


def contacts_from_msg(msg: JointState) -> np.ndarray:
    """
    /foot_contacts JointState -> bool (4,) in leg order (matched by name).

    :raises ValueError: when a leg is missing or a value is not finite.
    """
    return contacts_by_name(msg.name, msg.position)


def contacts_by_name(names: Sequence[str], position: Sequence[float]) -> np.ndarray:
    """
    Foot contacts from a JointState's names and positions: bool (4,) in leg order.

    :raises ValueError: on different lengths, a missing leg or a non-finite value.
    """
    if len(names) != len(position):
        raise ValueError('name and position lengths differ')
    by_name = dict(zip(names, position))
    out = np.zeros(4, dtype=bool)
    for i, leg in enumerate(LEGS):
        v = by_name.get(leg)
        if v is None:
            raise ValueError(f'leg {leg} missing from foot contacts')
        if not math.isfinite(v):
            raise ValueError(f'non-finite contact value for {leg}')
        out[i] = v > 0.5
    return out


def contacts_to_msg(contacts: Sequence[bool], stamp: Time,
                    forces: Optional[Sequence[float]] = None) -> JointState:
    """Convert bool (4,) contacts (+ normal forces in N) to a /foot_contacts JointState."""
    msg = JointState()
    msg.header.stamp = stamp
    msg.name = list(LEGS)
    msg.position = [1.0 if c else 0.0 for c in contacts]
    msg.effort = [float(f) for f in forces] if forces is not None else []
    return msg


def imu_orientation(msg) -> np.ndarray:
    """sensor_msgs/Imu orientation as (x, y, z, w)."""
    o = msg.orientation
    return np.array([o.x, o.y, o.z, o.w], dtype=float)


def imu_angular_velocity(msg) -> np.ndarray:
    """sensor_msgs/Imu body-frame angular velocity (rad/s), shape (3,)."""
    w = msg.angular_velocity
    return np.array([w.x, w.y, w.z], dtype=float)


# -- serialized (raw) messages: the control loop's fast path (see ros/cdr.py) -------------
def imu_from_raw(buf) -> Tuple[int, tuple, tuple]:
    """
    Decode a serialized Imu: (stamp ns, orientation (x, y, z, w), angular velocity).

    :raises ValueError: on a malformed message or a non-finite angular velocity.
    """
    sec, nsec, quat, gyro, _ = cdr.decode_imu(buf)
    if not (math.isfinite(gyro[0]) and math.isfinite(gyro[1]) and math.isfinite(gyro[2])):
        raise ValueError('non-finite angular velocity')
    return cdr.stamp_ns(sec, nsec), quat, gyro


def contacts_from_raw(buf) -> Tuple[int, np.ndarray]:
    """
    Decode a serialized /foot_contacts JointState: (stamp ns, bool (4,) in leg order).

    :raises ValueError: as :func:`contacts_from_msg`, or on a malformed message.
    """
    sec, nsec, names, position, _, _ = cdr.decode_joint_state(buf)
    return cdr.stamp_ns(sec, nsec), contacts_by_name(names, position)


def polygon_from_raw(buf) -> Tuple[int, str, np.ndarray]:
    """
    Decode a serialized PolygonStamped of 4 points: (stamp ns, frame_id, (4, 3) array).

    :raises ValueError: on a malformed message, a wrong point count or a non-finite value.
    """
    sec, nsec, frame, xyz = cdr.decode_polygon(buf)
    return cdr.stamp_ns(sec, nsec), frame, np.array(xyz, dtype=float).reshape(4, 3)


class RawDecoders:
    """
    :func:`imu_from_raw`, :func:`contacts_from_raw` and :func:`polygon_from_raw` for one node.

    Same results and errors, faster for publishers that repeat their layout (every tick of
    the control loop): the frame_id and joint names of the last message are kept and a
    message with the same bytes there is read with one precompiled ``struct``
    (``ros/cdr.py``). One instance per node and thread: the decoders keep state.
    """

    def __init__(self):
        self._imu = cdr.ImuDecoder()
        self._polygons: Dict[str, cdr.PolygonDecoder] = {}
        self._joints = cdr.JointStateDecoder()
        self._names: Optional[Tuple[str, ...]] = None     # the names _index was made for
        self._index: Tuple[int, ...] = ()

    def imu(self, buf) -> Tuple[int, tuple, tuple]:
        """As :func:`imu_from_raw`."""
        sec, nsec, quat, gyro, _ = self._imu.decode(buf)
        if not (math.isfinite(gyro[0]) and math.isfinite(gyro[1]) and math.isfinite(gyro[2])):
            raise ValueError('non-finite angular velocity')
        return cdr.stamp_ns(sec, nsec), quat, gyro

    def imu_message(self, buf) -> Tuple[int, int, tuple, tuple, tuple]:
        """As :func:`ros.cdr.decode_imu` (no check of the values)."""
        return self._imu.decode(buf)

    def contacts(self, buf) -> Tuple[int, np.ndarray]:
        """As :func:`contacts_from_raw`."""
        sec, nsec, names, position, _, _ = self._joints.decode(buf)
        stamp = cdr.stamp_ns(sec, nsec)
        if len(names) != len(position):   # first, as contacts_by_name (and no IndexError)
            raise ValueError('name and position lengths differ')
        if names is not self._names:
            self._index = tuple(_leg_positions(names))
            self._names = names
        values = [position[i] for i in self._index]
        for leg, v in zip(LEGS, values):
            if not math.isfinite(v):
                raise ValueError(f'non-finite contact value for {leg}')
        return stamp, np.array([v > 0.5 for v in values], dtype=bool)

    def polygon(self, buf, source: str = '') -> Tuple[int, str, np.ndarray]:
        """As :func:`polygon_from_raw`; ``source`` keeps one layout per publisher."""
        dec = self._polygons.get(source)
        if dec is None:
            dec = self._polygons[source] = cdr.PolygonDecoder()
        sec, nsec, frame, xyz = dec.decode(buf)
        return cdr.stamp_ns(sec, nsec), frame, np.array(xyz, dtype=float).reshape(4, 3)


def _leg_positions(names: Sequence[str]) -> List[int]:
    """
    Index of each leg (LEGS order) in ``names``; ValueError when one is missing.

    A repeated name counts by its last place, as in :func:`contacts_by_name`.
    """
    where = {n: i for i, n in enumerate(names)}
    out = []
    for leg in LEGS:
        if leg not in where:
            raise ValueError(f'leg {leg} missing from foot contacts')
        out.append(where[leg])
    return out


class ImuTick(NamedTuple):
    """One serialized ``/imu/data`` sample, decoded, with its attitude (:func:`imu_tick`)."""

    stamp_ns: int
    quat: tuple
    gyro: tuple
    gyro_finite: bool
    #: (roll, pitch, yaw) rad, or None with ``rpy_error`` (a non-finite or zero quaternion)
    rpy: Optional[Tuple[float, float, float]]
    rpy_error: str


#: per thread: the last message of each kind and what decoding it gave (:func:`_once`)
_shared = threading.local()


def _once(kind: str, buf, decode):
    """
    ``decode(decoders, buf)`` once per message for every node of the thread that asks.

    The nodes of one process get the same sample on one executor (the same bytes, one
    bytes object each): the first call decodes it, the others get its result, or its
    ValueError raised again. ``decoders`` is the thread's own :class:`RawDecoders`.
    """
    cache = _shared.__dict__
    slot = cache.get(kind)
    if slot is not None and slot[0] == buf:
        out = slot[1]
    else:
        dec = cache.get('decoders')
        if dec is None:
            dec = cache['decoders'] = RawDecoders()
        try:
            out = decode(dec, buf)
        except ValueError as exc:
            out = exc
        cache[kind] = (buf, out)
    if isinstance(out, ValueError):
        raise ValueError(str(out))
    return out


def _imu_tick(dec: 'RawDecoders', buf) -> 'ImuTick':
    sec, nsec, quat, gyro, _ = dec.imu_message(buf)
    try:
        rpy, why = quat_to_rpy(quat), ''
    except ValueError as exc:
        rpy, why = None, str(exc)
    return ImuTick(cdr.stamp_ns(sec, nsec), quat, gyro,
                   math.isfinite(gyro[0]) and math.isfinite(gyro[1]) and math.isfinite(gyro[2]),
                   rpy, why)


def imu_tick(buf) -> ImuTick:
    """
    Decode a serialized Imu and its roll, pitch, yaw once for all the nodes of a thread.

    The four controller nodes of one process receive the same sample on one executor: the
    first decodes it (``ros/cdr.py``'s fast path) and converts the attitude, the others get
    the same result for the same bytes. The checks stay the callers' (``gyro_finite``,
    ``rpy`` None with ``rpy_error``), so each node rejects what it rejected before.

    :raises ValueError: on a malformed message (every time it is asked).
    """
    return _once('imu', buf, _imu_tick)


def contacts_tick(buf) -> Tuple[int, np.ndarray]:
    """
    :meth:`RawDecoders.contacts` once per ``/foot_contacts`` message for a thread's nodes.

    Each caller gets its own copy of the contacts array (the generators and the run
    monitor keep theirs).

    :raises ValueError: as :func:`contacts_from_raw` (every time it is asked).
    """
    stamp_ns, contacts = _once('contacts', buf, RawDecoders.contacts)
    return stamp_ns, contacts.copy()
