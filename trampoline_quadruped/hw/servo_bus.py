"""
Servo bus logic, pure (no I/O, no clock).

Control tables, calibration, torque latch, Sync Write / Sync Read scheduling and the bus
time budget.

Pipeline for one command: foot positions (4, 3) in base_link (m) -> core inverse kinematics
-> joint limits -> per-servo calibration from ``robot.yaml``
(``ticks = center + direction * ticks_per_rad * (q - zero_offset)``) -> ticks clipped to
the servo's range. Joint order is ``JOINT_NAMES`` (LF_HAA, LF_HFE, LF_KFE, RF_..., ...).
"""
from dataclasses import dataclass, field
import math
import struct
import time
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

from . import dynamixel, feetech
from ..core.kinematics import IKResult, LegKinematics
from ..core.legs import as_leg_array, JOINT_NAMES
from ..core.robot import RobotConfig

PROTOCOLS = ('dynamixel2', 'feetech_sts')


@dataclass(frozen=True)
class ServoState:
    """Decoded present state: ticks, ticks/s, load (fraction of max, signed), V, deg C."""

    position: int
    velocity: float
    load: float
    voltage: float
    temperature: float


@dataclass(frozen=True)
class ControlTable:
    """Register addresses and units of one servo family (defaults: Dynamixel X series)."""

    name: str
    codec: object
    model_addr: int
    id_addr: int
    baud_addr: int
    return_delay_addr: int
    torque_addr: int
    goal_addr: int
    goal_size: int
    present_addr: int
    present_size: int
    watchdog_addr: Optional[int]
    hw_error_addr: Optional[int]
    lock_addr: Optional[int]
    max_ticks: int
    baud_codes: Dict[int, int] = field(default_factory=dict)
    return_delay_unit_us: float = 2.0
    #: status error bits that mean a hardware fault (torque is off on the servo)
    hw_error_mask: int = 0

    def encode_goal(self, ticks: int) -> bytes:
        if self.goal_size == 4:
            return struct.pack('<i', int(ticks))
        return struct.pack('<H', int(ticks) & 0xFFFF)

    def decode_present(self, data: bytes) -> ServoState:
        """Present-state block (``present_size`` bytes from ``present_addr``)."""
        if len(data) != self.present_size:
            raise ValueError(f'{self.name}: present block has {len(data)} bytes, expected '
                             f'{self.present_size}')
        if self.name == 'dynamixel2':
            load, vel, pos = struct.unpack_from('<hii', data, 0)
            volt, = struct.unpack_from('<H', data, 18)
            temp = data[20]
            # velocity unit 0.229 rev/min; 4096 ticks per rev
            return ServoState(pos, vel * 0.229 / 60.0 * 4096.0, load / 1000.0, volt / 10.0,
                              float(temp))
        pos, vel, load = struct.unpack_from('<HHH', data, 0)
        return ServoState(feetech.sign_magnitude(pos, 15), float(feetech.sign_magnitude(vel, 15)),
                          feetech.sign_magnitude(load, 10) / 1000.0, data[6] / 10.0,
                          float(data[7]))

    def encode_present(self, s: ServoState) -> bytes:
        """Inverse of :meth:`decode_present` (the simulated bus uses it)."""
        if self.name == 'dynamixel2':
            vel = int(round(s.velocity / 4096.0 * 60.0 / 0.229))
            return (struct.pack('<hii', int(s.load * 1000), vel, int(s.position))
                    + bytes(8) + struct.pack('<H', int(s.voltage * 10))
                    + bytes([int(s.temperature) & 0xFF]))
        return (struct.pack('<HHH', feetech.to_sign_magnitude(s.position, 15),
                            feetech.to_sign_magnitude(int(s.velocity), 15),
                            feetech.to_sign_magnitude(int(s.load * 1000), 10))
                + bytes([int(s.voltage * 10) & 0xFF, int(s.temperature) & 0xFF]))


DYNAMIXEL_X = ControlTable(
    name='dynamixel2', codec=dynamixel, model_addr=0, id_addr=7, baud_addr=8,
    return_delay_addr=9, torque_addr=64, goal_addr=116, goal_size=4,
    # 126 Present Load (2), 128 Present Velocity (4), 132 Present Position (4),
    # 136/140 trajectories (8), 144 Present Input Voltage (2), 146 Present Temperature (1)
    present_addr=126, present_size=21, watchdog_addr=98, hw_error_addr=70, lock_addr=None,
    max_ticks=4095,
    baud_codes={9600: 0, 57600: 1, 115200: 2, 1000000: 3, 2000000: 4, 3000000: 5,
                4000000: 6, 4500000: 7},
    hw_error_mask=dynamixel.ERROR_ALERT)

FEETECH_STS = ControlTable(
    name='feetech_sts', codec=feetech, model_addr=3, id_addr=5, baud_addr=6,
    return_delay_addr=7, torque_addr=40, goal_addr=42, goal_size=2,
    # 56 Present Position (2), 58 Present Speed (2), 60 Present Load (2),
    # 62 Present Voltage (1), 63 Present Temperature (1)
    present_addr=56, present_size=8, watchdog_addr=None, hw_error_addr=None, lock_addr=55,
    max_ticks=4095,
    baud_codes={1000000: 0, 500000: 1, 250000: 2, 128000: 3, 115200: 4, 76800: 5,
                57600: 6, 38400: 7},
    hw_error_mask=feetech.ERROR_HARDWARE)


def control_table(protocol: str) -> ControlTable:
    """Control table for ``'dynamixel2'`` or ``'feetech_sts'``."""
    if protocol == 'dynamixel2':
        return DYNAMIXEL_X
    if protocol == 'feetech_sts':
        return FEETECH_STS
    raise ValueError(f'unknown servo protocol {protocol!r}; choose {", ".join(PROTOCOLS)}')


class ServoMap:
    """
    Calibration of the 12 servos of one robot.

    ``ids`` (12,) in ``JOINT_NAMES`` order. ``q_to_ticks``/``ticks_to_q`` convert between
    joint angles (4, 3) rad and raw ticks (12,) int.

    :raises ValueError: when ``robot.yaml`` has no ``servos`` section.
    """

    def __init__(self, robot: RobotConfig, table: ControlTable = DYNAMIXEL_X):
        by_joint = robot.servo_by_joint()
        missing = [j for j in JOINT_NAMES if j not in by_joint]
        if missing:
            raise ValueError(f'{robot.source or "robot config"}: no servo calibration for '
                             f'{", ".join(missing)}')
        cal = [by_joint[j] for j in JOINT_NAMES]
        self.robot = robot
        self.table = table
        self.kin = LegKinematics(robot)
        self.ids = [c.servo_id for c in cal]
        self.center = np.array([c.center for c in cal], dtype=float)
        self.direction = np.array([c.direction for c in cal], dtype=float)
        self.tpr = np.array([c.ticks_per_rad for c in cal], dtype=float)
        self.zero = np.array([c.zero_offset for c in cal], dtype=float)
        self.q_low = self.kin.q_low.reshape(-1)
        self.q_high = self.kin.q_high.reshape(-1)
        # The same per joint as plain floats: the 200 Hz paths (q_to_ticks here, the
        # driver's joint states) do 12 scalar operations each, cheaper than numpy's calls.
        self.scale = (self.direction * self.tpr).tolist()      # ticks per rad, signed
        self._per_joint = list(zip(self.q_low.tolist(), self.q_high.tolist(),
                                   self.center.tolist(), self.scale, self.zero.tolist()))
        self._direction = self.direction.tolist()

    def q_to_ticks(self, q) -> np.ndarray:
        """Joint angles (4, 3) rad -> ticks (12,) int64, after the joint limits."""
        return self._ticks(as_leg_array(q, 'joint angles').reshape(-1).tolist())

    def _ticks(self, flat: List[float]) -> np.ndarray:
        top = self.table.max_ticks
        # clip to the joint limits, calibrate, round half to even (as numpy's rint), clip
        return np.array([min(max(round(c + k * (min(max(v, lo), hi) - z)), 0), top)
                         for v, (lo, hi, c, k, z) in zip(flat, self._per_joint)],
                        dtype=np.int64)

    def joint_states(self, present: Sequence[float], velocity: Sequence[float],
                     effort: Sequence[float]) -> Tuple[Tuple[bool, ...], List[float],
                                                       List[float], List[float]]:
        """
        Convert the servos read so far to ``/joint_states`` values (plain floats, per joint).

        :param present: ticks per joint (NaN: not read yet); :param velocity: ticks/s;
            :param effort: N m in the servo's sense.
        :returns: (known per joint, then for the known ones only: angle rad as
            :meth:`ticks_to_q`, rate rad/s as :meth:`ticks_per_s_to_rad`, effort N m with
            the joint's direction sign).
        """
        known = tuple(not math.isnan(p) for p in present)
        q, qd, eff = [], [], []
        for p, v, e, d, (_, _, c, k, z), ok in zip(present, velocity, effort, self._direction,
                                                   self._per_joint, known):
            if ok:
                q.append(z + (p - c) / k)
                qd.append(v / k)
                eff.append(e * d)
        return known, q, qd, eff

    def ticks_to_q(self, ticks) -> np.ndarray:
        """Ticks (12,) -> joint angles (4, 3) rad."""
        t = np.asarray(ticks, dtype=float).reshape(12)
        return (self.zero + (t - self.center) / (self.direction * self.tpr)).reshape(4, 3)

    def ticks_per_s_to_rad(self, v) -> np.ndarray:
        """Velocities (12,) ticks/s -> rad/s (with the direction sign)."""
        return np.asarray(v, dtype=float) / (self.direction * self.tpr)

    def feet_to_ticks(self, feet) -> Tuple[np.ndarray, IKResult]:
        """
        Foot positions (4, 3) base_link m -> ticks (12,).

        :raises ValueError: on a wrong shape or non-finite input.
        """
        ik = self.kin.inverse(feet)               # validates the feet; its angles are finite
        return self._ticks(ik.q.reshape(-1).tolist()), ik


# --- torque latch --------------------------------------------------------------------------

ARMED = 'armed'       # torque off, goes on with the next valid command
ACTIVE = 'active'     # torque on, commands flowing
LATCHED = 'latched'   # torque off until enable()


class TorqueSupervisor:
    """
    Torque state machine; time is passed in (ns, any monotonic origin).

    ``armed`` -> first valid command -> ``active`` -> (no command for ``command_timeout_s``,
    estop, hardware error) -> ``latched`` -> ``enable()`` -> ``armed``. Starts ``armed``
    with ``auto_enable``, else latched ("waiting for enable").
    """

    def __init__(self, command_timeout_s: float, auto_enable: bool = True):
        if not (command_timeout_s > 0 and math.isfinite(command_timeout_s)):
            raise ValueError(f'command_timeout must be > 0 s, got {command_timeout_s!r}')
        self.timeout_ns = int(command_timeout_s * 1e9)
        self.state = ARMED if auto_enable else LATCHED
        self.reason = '' if auto_enable else 'waiting for enable'
        self.last_command_ns: Optional[int] = None
        self.latches = 0
        #: when the first latch came, on this host's ``time.monotonic_ns()`` (whatever the
        #: clock passed in): a run tells a latch of its own from one of its stop by it
        self.first_latch_mono_ns: Optional[int] = None

    @property
    def torque_on(self) -> bool:
        return self.state == ACTIVE

    def command(self, t_ns: int) -> None:
        """Record a valid command that arrived at ``t_ns``."""
        if self.state == LATCHED:
            return
        self.last_command_ns = t_ns
        self.state = ACTIVE

    def tick(self, t_ns: int, gap_ns: int = 0) -> bool:
        """
        Check the command timeout at ``t_ns``; returns ``torque_on``.

        ``gap_ns``: how long since the caller's previous tick. A gap longer than the timeout
        is a stall of the caller itself (its process or thread did not run): torque still
        goes off, as the servos went that long without a goal and a Bus Watchdog as long as
        the timeout tripped, but the reason says whose stall it was, not the controller's.
        """
        if (self.state == ACTIVE and self.last_command_ns is not None
                and t_ns - self.last_command_ns > self.timeout_ns):
            if gap_ns > self.timeout_ns:
                self.latch(f'command timeout (the bus thread itself stalled '
                           f'{gap_ns * 1e-6:.0f} ms)')
            else:
                self.latch('command timeout')
        return self.torque_on

    def latch(self, reason: str) -> None:
        """Torque off until :meth:`enable`."""
        if self.state != LATCHED:
            self.latches += 1
            self.reason = reason
            if self.first_latch_mono_ns is None:
                self.first_latch_mono_ns = time.monotonic_ns()
        elif reason not in self.reason:
            self.reason = f'{self.reason}; {reason}'
        self.state = LATCHED
        self.last_command_ns = None

    def enable(self) -> Tuple[bool, str]:
        """Clear the latch: torque comes on with the next valid command."""
        if self.state == LATCHED:
            was = self.reason
            self.state = ARMED
            self.reason = ''
            self.last_command_ns = None
            return True, f'enabled (was latched: {was}); torque on with the next command'
        return True, f'already {self.state}'


# --- scheduling and budget -----------------------------------------------------------------

def read_groups(ids: Sequence[int], decimation: int) -> List[List[int]]:
    """Split ``ids`` into ``decimation`` interleaved Sync Read groups (one per tick)."""
    if decimation < 1:
        raise ValueError(f'read decimation must be >= 1, got {decimation}')
    d = min(decimation, len(ids))
    return [list(ids[i::d]) for i in range(d)]


class ReadScheduler:
    """Round-robin over :func:`read_groups`: :meth:`next_group` gives this tick's ids."""

    def __init__(self, ids: Sequence[int], decimation: int):
        self.groups = read_groups(ids, decimation)
        self._i = 0

    def next_group(self) -> List[int]:
        g = self.groups[self._i]
        self._i = (self._i + 1) % len(self.groups)
        return g


def byte_time_s(baud: int) -> float:
    """Time of one 8N1 byte (10 bits) at ``baud``."""
    return 10.0 / float(baud)


def bus_budget(baud: int, protocol: str = 'dynamixel2', n_servos: int = 12,
               read_decimation: int = 4, return_delay_us: float = 0.0,
               host_latency_us: float = 1000.0, tick_s: float = 0.005) -> Dict[str, float]:
    """
    Worst-case bus time of one control tick (all times in ms).

    One tick = Sync Write of every goal position + one Sync Read group of
    ``ceil(n / decimation)`` servos (request, then per servo its return delay and status
    packet). ``host_latency_us`` is one USB round trip (FTDI latency timer 1 ms; a U2D2 or
    CDC adapter is faster). 8N1: 10 bits per byte.
    """
    table = control_table(protocol)
    codec = table.codec
    per = n_servos if read_decimation < 1 else math.ceil(n_servos / min(read_decimation,
                                                                        n_servos))
    params_hdr = 4 if protocol == 'dynamixel2' else 2
    write_bytes = codec.packet_bytes(params_hdr + n_servos * (1 + table.goal_size))
    req_bytes = codec.packet_bytes(params_hdr + per)
    status = codec.status_bytes(table.present_size)
    tb = byte_time_s(baud) * 1e3
    t_write = write_bytes * tb
    t_req = req_bytes * tb
    t_status = per * (status * tb + return_delay_us / 1e3)
    total = t_write + t_req + t_status + host_latency_us / 1e3
    return {'baud': float(baud), 'servos_per_read': float(per), 'write_bytes': float(write_bytes),
            'read_request_bytes': float(req_bytes), 'status_bytes': float(status),
            't_write_ms': t_write, 't_read_ms': t_req + t_status,
            't_host_ms': host_latency_us / 1e3,
            't_total_ms': total, 'tick_ms': tick_s * 1e3, 'fits': float(total <= tick_s * 1e3),
            'full_state_rate_hz': 1.0 / (tick_s * math.ceil(n_servos / per))}


def watchdog_value(period_s: float) -> int:
    """Dynamixel Bus Watchdog register value (20 ms units, 1..127; 0 = off)."""
    if period_s <= 0:
        return 0
    return max(1, min(127, int(round(period_s / 0.02))))
