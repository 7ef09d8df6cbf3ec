"""
WitMotion WT901-family IMU serial protocol: 11-byte 0x55 frames, bursts, config commands.

Each frame is ``55 TYPE D0..D7 SUM`` with ``SUM = (0x55 + TYPE + D0 + ... + D7) & 0xFF`` and
four little-endian int16 values in D0..D7:

- 0x51 acceleration: a = v / 32768 * 16 g, then temperature / 100 (deg C)
- 0x52 angular rate: w = v / 32768 * 2000 deg/s, then voltage / 100 (V)
- 0x53 angles: roll, pitch, yaw = v / 32768 * 180 deg (X, Y, Z), then version
- 0x59 quaternion: q0 (w), q1 (x), q2 (y), q3 (z) = v / 32768

All in the sensor frame (right-handed, z up when the sensor lies flat). The device sends a
burst (e.g. 0x51 0x52 0x53 0x59) per sample; :class:`BurstAssembler` emits one
:class:`ImuSample` when every required frame type of a burst has arrived, stamped with the
arrival time of the frame that completed it. Config commands are ``FF AA REG LOW HIGH``.
No I/O here.

The 8-bit sum is the protocol's only check: two byte errors in one frame cancel in 1 of
256 cases. The quaternion, the orientation the driver publishes, is checked once more: a
raw quaternion whose norm is off by more than :data:`QUAT_NORM_TOL` is rejected (the
device sends unit quaternions; a clean frame is off by int16 rounding only, < 2e-4), and
so is one that differs by more than :data:`ANGLE_TOL_RAD` from the 0x53 angles of the
same burst, when the burst has them. A rejected sample is dropped and counted, never
published.
"""
from dataclasses import dataclass
import math
import struct
from typing import Dict, FrozenSet, Iterable, List, NamedTuple, Optional, Tuple

import numpy as np

from .stream import StreamParser
from ..core.attitude import rpy_to_quat

G = 9.80665
ACC = 0x51
GYRO = 0x52
ANGLE = 0x53
QUAT = 0x59
KNOWN_TYPES = frozenset(range(0x50, 0x5B))
FRAME_LEN = 11
#: largest accepted | |q_raw| - 1 | of a 0x59 frame (raw / 32768). A clean frame is off by
#: int16 rounding only (< 2e-4); a corrupt high byte changes the norm by far more.
QUAT_NORM_TOL = 0.02
#: largest accepted rotation between the 0x59 quaternion and the 0x53 angles of one burst
#: (rad). Both are the same filter state and agree to the angle resolution (0.0055 deg);
#: 1 deg leaves room for a device that samples them a step apart (500 deg/s x 2 ms). A
#: corrupt low byte with a cancelling second error can still pass: at most 255 / 32768 per
#: component, under 1 deg.
ANGLE_TOL_RAD = math.radians(1.0)

#: Output rate register values (RRATE, register 0x03).
RATE_CODES = {0.2: 0x01, 0.5: 0x02, 1.0: 0x03, 2.0: 0x04, 5.0: 0x05, 10.0: 0x06,
              20.0: 0x07, 50.0: 0x08, 100.0: 0x09, 125.0: 0x0A, 200.0: 0x0B}
#: Baud register values (BAUD, register 0x04).
BAUD_CODES = {4800: 0x01, 9600: 0x02, 19200: 0x03, 38400: 0x04, 57600: 0x05, 115200: 0x06,
              230400: 0x07, 460800: 0x08, 921600: 0x09}
#: Output content bits (RSW, register 0x02), by frame type.
RSW_BITS = {0x50: 0x001, ACC: 0x002, GYRO: 0x004, ANGLE: 0x008, 0x54: 0x010, QUAT: 0x200}


class Frame(NamedTuple):
    """One decoded frame: ``kind`` (0x50..0x5A) and its four int16 values."""

    kind: int
    values: Tuple[int, int, int, int]


def encode_frame(kind: int, values: Iterable[int]) -> bytes:
    """Build one frame from four int16 values (clipped to int16)."""
    vals = [max(-32768, min(32767, int(v))) for v in values]
    body = bytes([0x55, kind & 0xFF]) + struct.pack('<4h', *vals)
    return body + bytes([sum(body) & 0xFF])


class Parser(StreamParser):
    """
    Incremental frame parser; ``feed`` never raises.

    A frame needs the 0x55 header, a known type byte and a matching sum. Counters:
    ``bad_checksum``, ``resyncs`` (garbage skips), ``dropped_bytes``, ``frames``.
    """

    COUNTERS = ('frames', 'bad_checksum')

    def __init__(self):
        super().__init__()
        self.frames = 0
        self.bad_checksum = 0

    def _parse(self) -> List[Frame]:
        out = []
        buf = self._buf
        while True:
            if not self._sync(b'\x55'):
                return out
            if len(buf) < 2:
                return out
            if buf[1] not in KNOWN_TYPES:
                self.resyncs += 1
                self._skip(1)
                continue
            if len(buf) < FRAME_LEN:
                return out
            if sum(buf[:10]) & 0xFF != buf[10]:
                self.bad_checksum += 1
                self._skip(1)
                continue
            values = struct.unpack_from('<4h', buf, 2)
            kind = buf[1]
            del buf[:FRAME_LEN]
            self.frames += 1
            out.append(Frame(kind, values))


@dataclass(frozen=True)
class ImuSample:
    """
    One IMU sample in the sensor frame.

    ``accel`` m/s^2 (3,), ``gyro`` rad/s (3,), ``quat`` (x, y, z, w) of the sensor in its
    reference frame, ``stamp_ns`` arrival time of the completing frame, ``temperature``
    deg C (nan when unknown).
    """

    accel: np.ndarray
    gyro: np.ndarray
    quat: np.ndarray
    stamp_ns: int
    temperature: float = float('nan')


# The frame decoders run for every sample in the reader thread: per-element float maths
# and one array each (the same IEEE operations, in the same order, as the array forms).
def frame_accel(f: Frame) -> np.ndarray:
    """0x51 frame -> acceleration in m/s^2, shape (3,)."""
    return np.array([v / 32768.0 * 16.0 * G for v in f.values[:3]])


def frame_gyro(f: Frame) -> np.ndarray:
    """0x52 frame -> angular rate in rad/s, shape (3,)."""
    return np.array([math.radians(v / 32768.0 * 2000.0) for v in f.values[:3]])


def frame_angles(f: Frame) -> np.ndarray:
    """0x53 frame -> roll, pitch, yaw in rad, shape (3,)."""
    return np.array(_angles_rad(f))


def _angles_rad(f: Frame) -> Tuple[float, float, float]:
    """0x53 frame -> (roll, pitch, yaw) in rad, as floats (no array for a check)."""
    roll, pitch, yaw = (math.radians(v / 32768.0 * 180.0) for v in f.values[:3])
    return roll, pitch, yaw


def frame_quat_raw(f: Frame) -> np.ndarray:
    """0x59 frame -> quaternion (x, y, z, w) as sent (raw / 32768), not normalised."""
    w, x, y, z = (v / 32768.0 for v in f.values)
    return np.array([x, y, z, w])


def frame_quat(f: Frame) -> np.ndarray:
    """0x59 frame -> unit quaternion (x, y, z, w); identity if the frame holds zeros."""
    q = frame_quat_raw(f)
    n = float(np.linalg.norm(q))
    return q / n if n > 1e-6 else np.array([0.0, 0.0, 0.0, 1.0])


def quat_angle(a: np.ndarray, b: np.ndarray) -> float:
    """Rotation angle (rad, 0..pi) between two unit (x, y, z, w) quaternions."""
    d = abs(sum(x * y for x, y in zip(a, b)))
    return 2.0 * math.acos(min(1.0, d))


class BurstAssembler:
    """
    Group frames into samples.

    :param orientation: ``'quaternion'`` (needs 0x59) or ``'angles'`` (needs 0x53).
    :param quat_norm_tol: largest accepted | |q_raw| - 1 | of a 0x59 frame.
    :param angle_tol_rad: largest accepted rotation (rad) between the 0x59 quaternion and
        a 0x53 frame of the same burst (quaternion mode; None = no comparison).
    A sample is emitted when acceleration, angular rate and the orientation frame have all
    arrived since the last sample; ``incomplete`` counts bursts that restarted before
    completing (an acceleration frame or a repeated type came first), i.e. lost frames.
    In quaternion mode, once the stream has carried a 0x53 frame (since the start or
    :meth:`reset`), every burst needs one too, and the quaternion is compared with it: a
    burst whose 0x53 frame was lost counts as incomplete, since its quaternion cannot be
    checked. A device that sends no 0x53 frames gets the norm check only. Rejected
    samples (not emitted) are counted: ``rejected_norm`` (the quaternion's norm),
    ``rejected_angles`` (quaternion and angles disagree).
    """

    def __init__(self, orientation: str = 'quaternion', quat_norm_tol: float = QUAT_NORM_TOL,
                 angle_tol_rad: Optional[float] = ANGLE_TOL_RAD):
        if orientation not in ('quaternion', 'angles'):
            raise ValueError(f'witmotion: orientation must be quaternion or angles, got '
                             f'{orientation!r}')
        if not quat_norm_tol > 0:
            raise ValueError(f'witmotion: quat_norm_tol must be > 0, got {quat_norm_tol!r}')
        if angle_tol_rad is not None and not angle_tol_rad > 0:
            raise ValueError(f'witmotion: angle_tol_rad must be > 0, got {angle_tol_rad!r}')
        self._orient = QUAT if orientation == 'quaternion' else ANGLE
        self._base: FrozenSet[int] = frozenset((ACC, GYRO, self._orient))
        self.required: FrozenSet[int] = self._base
        self._with_angles: FrozenSet[int] = self._base | {ANGLE}
        # 0x53 in quaternion mode: kept for the comparison, required once seen
        self._check_angles = self._orient == QUAT and angle_tol_rad is not None
        self.quat_norm_tol = float(quat_norm_tol)
        self.angle_tol_rad = angle_tol_rad
        self._have: Dict[int, Frame] = {}
        self.samples = 0
        #: bursts completed, emitted or rejected (a frame that raised it ended a burst)
        self.completed = 0
        self.incomplete = 0
        self.rejected_norm = 0
        self.rejected_angles = 0
        self.compared = 0

    def stats(self) -> Dict[str, int]:
        """Counters: incomplete bursts, rejected samples, samples checked against 0x53."""
        return {'incomplete_bursts': self.incomplete, 'rejected_quat_norm': self.rejected_norm,
                'rejected_angle_mismatch': self.rejected_angles,
                'angle_checked': self.compared}

    def reset(self) -> None:
        """Forget a partial burst and whether the device sends 0x53 (after a reconnect)."""
        self._have.clear()
        self.required = self._base

    def add(self, frame: Frame, stamp_ns: int) -> Optional[ImuSample]:
        """Add one frame received at ``stamp_ns``; return a sample if it completes one."""
        if frame.kind == ANGLE and self._check_angles:
            self.required = self._with_angles
        if frame.kind not in self.required:
            return None
        # The device sends acceleration first in every burst: a new 0x51 (or any repeated
        # type) starts a new sample, so one lost frame costs one sample, not the pairing
        # of every later one.
        if (frame.kind == ACC or frame.kind in self._have) and self._have:
            self.incomplete += 1
            self._have.clear()
        self._have[frame.kind] = frame
        if not self.required <= self._have.keys():
            return None
        have, self._have = self._have, {}
        self.completed += 1
        acc = have[ACC]
        o = have[self._orient]
        if self._orient == QUAT:
            quat = self._checked_quat(o, have.get(ANGLE))
            if quat is None:
                return None
        else:
            quat = rpy_to_quat(*frame_angles(o))
        sample = ImuSample(accel=frame_accel(acc), gyro=frame_gyro(have[GYRO]),
                           quat=np.asarray(quat, dtype=float), stamp_ns=int(stamp_ns),
                           temperature=acc.values[3] / 100.0)
        self.samples += 1
        return sample

    def add_frames(self, frames: Iterable[Frame], stamp_ns: int
                   ) -> Tuple[List[ImuSample], List[bool]]:
        """
        :meth:`add` each frame; the samples, and per frame whether it ended a burst.

        A burst ends with an emitted sample or a rejected one (:attr:`completed`), which is
        what :class:`BurstWaiter` needs to know where the stream stands.
        """
        samples, completions = [], []
        for f in frames:
            done = self.completed
            s = self.add(f, stamp_ns)
            completions.append(self.completed != done)
            if s is not None:
                samples.append(s)
        return samples, completions

    def _checked_quat(self, f: Frame, angles: Optional[Frame]) -> Optional[np.ndarray]:
        """Return the unit quaternion of a 0x59 frame, or None (counted) if implausible."""
        w, x, y, z = (v / 32768.0 for v in f.values)
        n = math.sqrt(x * x + y * y + z * z + w * w)
        if not abs(n - 1.0) <= self.quat_norm_tol:
            self.rejected_norm += 1
            return None
        q = (x / n, y / n, z / n, w / n)
        if angles is not None:
            self.compared += 1
            if not quat_angle(q, rpy_to_quat(*_angles_rad(angles)).tolist()) \
                    <= self.angle_tol_rad:
                self.rejected_angles += 1
                return None
        return np.array(q)


class BurstWaiter:
    """
    How many bytes the reader should wait for: a whole burst once the stream is in step.

    The device sends its frames in bursts (0x51 0x52 0x53 0x59 at 200 Hz: four 11-byte
    frames), and a sample is complete only with the burst's last frame. Waking the reader
    per frame costs a thread wake-up and the GIL four times a sample. :meth:`after_read`
    returns the tty wake-up size for the next read: the rest of the burst once its length
    is known (frames from one completed burst to the next, the same twice in a row, no bad
    checksum, resync or incomplete burst between): a whole burst right after one; else
    the rest of the frame begun, or one frame. Waiting for the rest of the frame matters:
    a reader that waits for a fixed 11 bytes after opening the port mid-frame stays that
    many bytes out of step for good, and sees every burst's last frame only when the next
    burst begins (a sample period late). A wrong guess (a byte lost on the wire while
    waiting for a whole burst) costs one late sample, then the reader goes frame by frame
    until two clean bursts agree again.
    """

    MAX_WAIT = 255  # tty VMIN

    def __init__(self):
        self.reset()
        #: reads that waited for a whole burst (diagnostics)
        self.burst_reads = 0

    def reset(self) -> None:
        """Back to frame by frame (a reconnect)."""
        self._frames = 0              # frames since the last completed burst
        self._clean = False           # no error since it
        self._last: Optional[int] = None   # frames between the two latest clean bursts
        self._agreed: Optional[int] = None
        self._errors = None

    def after_read(self, parser: 'Parser', assembler: 'BurstAssembler',
                   completions: List[bool]) -> int:
        """
        Account for one read; return the bytes to wait for next.

        ``completions`` has one flag per frame parsed: did it complete a burst.
        """
        errors = (parser.bad_checksum, parser.resyncs, assembler.incomplete)
        if errors != self._errors:
            self._errors = errors
            self._clean = False
            self._last = self._agreed = None
        for done in completions:
            self._frames += 1
            if done:
                if self._clean:
                    self._agreed = self._frames if self._frames == self._last else None
                    self._last = self._frames
                self._frames, self._clean = 0, True
        pending = parser.pending
        if self._agreed and self._clean and self._frames < self._agreed:
            # in step: the rest of this burst (a whole one right after its last frame)
            need = (self._agreed - self._frames) * FRAME_LEN - pending
            if need > 0:
                if self._frames == 0 and pending == 0:
                    self.burst_reads += 1
                return min(self.MAX_WAIT, need)
        # the rest of the frame begun, so that a reader out of step with the frames does
        # not stay a frame behind (with a fixed frame-sized wait it would, for good)
        return FRAME_LEN - pending if 0 < pending < FRAME_LEN else FRAME_LEN


def command(register: int, value: int) -> bytes:
    """Config command ``FF AA REG LOW HIGH``."""
    return bytes([0xFF, 0xAA, register & 0xFF, value & 0xFF, (value >> 8) & 0xFF])


UNLOCK = bytes([0xFF, 0xAA, 0x69, 0x88, 0xB5])
SAVE = command(0x00, 0x0000)


def configure_commands(rate_hz: Optional[float] = None, baud: Optional[int] = None,
                       orientation: str = 'quaternion', save: bool = True) -> List[bytes]:
    """
    Build the command sequence that sets output content, rate and baud.

    Newer firmware needs the unlock first and a save after; older firmware ignores the
    unlock.

    :raises ValueError: on a rate or baud the device does not support.
    """
    cmds = [UNLOCK]
    # Quaternion mode asks for the 0x53 angles too: the assembler checks the quaternion
    # against them (4 frames x 11 bytes at 200 Hz = 8.8 kB/s, 76 % of 115200 baud).
    kinds = (ACC, GYRO, ANGLE, QUAT) if orientation == 'quaternion' else (ACC, GYRO, ANGLE)
    cmds.append(command(0x02, sum(RSW_BITS[k] for k in kinds)))
    if rate_hz is not None:
        code = RATE_CODES.get(float(rate_hz))
        if code is None:
            raise ValueError(f'witmotion: unsupported rate {rate_hz} Hz; supported: '
                             f'{", ".join(str(r) for r in sorted(RATE_CODES))}')
        cmds.append(command(0x03, code))
    if baud is not None:
        code = BAUD_CODES.get(int(baud))
        if code is None:
            raise ValueError(f'witmotion: unsupported baud {baud}; supported: '
                             f'{", ".join(str(b) for b in sorted(BAUD_CODES))}')
        cmds.append(command(0x04, code))
    if save:
        cmds.append(SAVE)
    return cmds


class CommandParser:
    """Parse ``FF AA REG LOW HIGH`` config commands (used by the simulated IMU)."""

    def __init__(self):
        self._buf = bytearray()

    def feed(self, data: bytes) -> List[Tuple[int, int]]:
        """Return (register, value) pairs; never raises."""
        self._buf += bytes(data)
        out = []
        while True:
            i = self._buf.find(b'\xff\xaa')
            if i < 0:
                del self._buf[:max(0, len(self._buf) - 1)]
                return out
            del self._buf[:i]
            if len(self._buf) < 5:
                return out
            out.append((self._buf[2], self._buf[3] | (self._buf[4] << 8)))
            del self._buf[:5]


# --- mounting rotation -------------------------------------------------------------------

def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of (x, y, z, w) quaternions."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return np.array([aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw,
                     aw * bw - ax * bx - ay * by - az * bz])


def quat_conj(q: np.ndarray) -> np.ndarray:
    """Conjugate of an (x, y, z, w) quaternion."""
    return np.array([-q[0], -q[1], -q[2], q[3]])


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """(x, y, z, w) unit quaternion -> 3x3 rotation matrix."""
    x, y, z, w = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


class Mounting:
    """
    The sensor's mounting on the body: rotation from the sensor frame to ``imu_link``.

    :param roll, pitch, yaw: intrinsic Z-Y-X angles (rad) of the sensor frame expressed in
        imu_link (i.e. ``v_imu = R v_sensor``).
    ``apply`` rotates a sample: vectors by R, orientation ``q_world_imu = q_world_sensor *
    conj(q_imu_sensor)``, so a level body reads roll = pitch = 0 whatever the mounting.
    """

    def __init__(self, roll: float = 0.0, pitch: float = 0.0, yaw: float = 0.0):
        for v in (roll, pitch, yaw):
            if not math.isfinite(v):
                raise ValueError('mounting angles must be finite')
        self.q = np.asarray(rpy_to_quat(roll, pitch, yaw), dtype=float)
        self.R = quat_to_matrix(self.q)
        #: no rotation (the default mounting): only the orientation's sign and norm change
        self.identity = roll == 0.0 and pitch == 0.0 and yaw == 0.0

    def apply(self, s: ImuSample) -> ImuSample:
        if self.identity:
            x, y, z, w = s.quat.tolist()
            n = math.sqrt(x * x + y * y + z * z + w * w)
            if w < 0:
                n = -n
            return ImuSample(accel=s.accel, gyro=s.gyro,
                             quat=np.array([x / n, y / n, z / n, w / n]),
                             stamp_ns=s.stamp_ns, temperature=s.temperature)
        q = quat_mul(s.quat, quat_conj(self.q))
        if q[3] < 0:
            q = -q
        return ImuSample(accel=self.R @ s.accel, gyro=self.R @ s.gyro,
                         quat=q / np.linalg.norm(q), stamp_ns=s.stamp_ns,
                         temperature=s.temperature)
