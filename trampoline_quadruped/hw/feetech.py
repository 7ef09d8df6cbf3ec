"""
Feetech STS/SCS serial bus codec (the second servo backend): packets and a parser.

Wire format (Feetech "SCS/STS communication protocol", Dynamixel-1.0 style)::

    FF FF | ID | LEN | INST or ERROR | PARAM... | CHECKSUM

``LEN`` = number of params + 2; ``CHECKSUM = ~(ID + LEN + INST + sum(PARAM)) & 0xFF``.
Status packets have the same shape with the error byte in place of the instruction, so
:class:`Parser` returns a :class:`Packet` whose ``instruction`` field holds that byte; the
caller knows which direction it is listening to. STS multi-byte registers are
little-endian; positions are 12 bit (4096 per turn); speeds and loads use bit 15 (speed)
or bit 10 (load) as the sign. No I/O here.
"""
from dataclasses import dataclass
import struct
from typing import Dict, List, Mapping, Sequence, Tuple

from .stream import StreamParser


HEADER = b'\xff\xff'
BROADCAST_ID = 0xFE

PING = 0x01
READ = 0x02
WRITE = 0x03
SYNC_READ = 0x82
SYNC_WRITE = 0x83

#: Status (error) byte bits of STS/SMS servos: the Feetech magnetic-encoder STS memory
#: table, "servo status" (BIT0 voltage, BIT1 magnetic encoder, BIT2 temperature, BIT3
#: current, BIT5 load; BIT4, BIT6, BIT7 unused) and the SCServo / FTServo SDK
#: (``scservo_sdk/protocol_packet_handler.py``: ``ERRBIT_VOLTAGE = 1``, ``ERRBIT_ANGLE =
#: 2``, ``ERRBIT_OVERHEAT = 4``, ``ERRBIT_OVERELE = 8``, ``ERRBIT_OVERLOAD = 32``). Not the
#: Dynamixel 1.0 meanings (0x08 range, 0x10 checksum, 0x40 instruction) this byte resembles.
ERRBIT_VOLTAGE = 0x01       # input voltage outside its limits (EEPROM 14/15)
ERRBIT_ANGLE = 0x02         # magnetic encoder (angle sensor) fault
ERRBIT_OVERHEAT = 0x04      # temperature above its limit (EEPROM 13)
ERRBIT_OVERCURRENT = 0x08   # the SDK's ERRBIT_OVERELE: current above the protection limit
ERRBIT_OVERLOAD = 0x20      # load above the protection torque for the protection time
ERROR_BITS = {ERRBIT_VOLTAGE: 'voltage', ERRBIT_ANGLE: 'angle sensor',
              ERRBIT_OVERHEAT: 'overheat', ERRBIT_OVERCURRENT: 'overcurrent',
              ERRBIT_OVERLOAD: 'overload'}
#: every defined bit is a fault the servo protects itself against: the driver latches on any
ERROR_HARDWARE = ERRBIT_VOLTAGE | ERRBIT_ANGLE | ERRBIT_OVERHEAT | ERRBIT_OVERCURRENT \
    | ERRBIT_OVERLOAD


def error_names(error: int) -> List[str]:
    """
    Names of the bits set in a status byte, in bit order.

    Undefined bits (0x10, 0x40, 0x80) come out as ``'bit 4 (0x10)'`` and so on; the SDK
    drops a status with bit 7 set as corrupt, so such a byte deserves suspicion.
    """
    out = []
    for bit in range(8):
        mask = 1 << bit
        if error & mask:
            out.append(ERROR_BITS.get(mask, f'bit {bit} (0x{mask:02x})'))
    return out


def checksum(body: bytes) -> int:
    """``~sum(body) & 0xFF`` where ``body`` is ID, LEN, INST and the params."""
    return (~sum(body)) & 0xFF


def encode(servo_id: int, instruction: int, params: bytes = b'') -> bytes:
    """
    One packet (instruction, or status with the error byte as ``instruction``).

    :raises ValueError: on an id out of 0..253 (0xFE broadcast) or too many params.
    """
    if not 0 <= servo_id <= 0xFE:
        raise ValueError(f'feetech: id {servo_id} out of range 0..253 (0xFE broadcast)')
    if len(params) > 250:
        raise ValueError('feetech: too many params for one packet')
    body = bytes([servo_id, len(params) + 2, instruction & 0xFF]) + bytes(params)
    return HEADER + body + bytes([checksum(body)])


def encode_status(servo_id: int, error: int, params: bytes = b'') -> bytes:
    """Build a status packet (what a servo answers)."""
    return encode(servo_id, error, params)


def ping(servo_id: int) -> bytes:
    """PING instruction."""
    return encode(servo_id, PING)


def read(servo_id: int, address: int, size: int) -> bytes:
    """READ ``size`` bytes at ``address``."""
    return encode(servo_id, READ, bytes([address, size]))


def write(servo_id: int, address: int, data: bytes) -> bytes:
    """WRITE ``data`` at ``address``."""
    return encode(servo_id, WRITE, bytes([address]) + bytes(data))


def sync_read(address: int, size: int, ids: Sequence[int]) -> bytes:
    """SYNC READ: each id answers with one status packet of ``size`` bytes."""
    return encode(BROADCAST_ID, SYNC_READ, bytes([address, size]) + bytes(ids))


def sync_write(address: int, size: int, data: Mapping[int, bytes]) -> bytes:
    """SYNC WRITE of ``size`` bytes at ``address``; ``data`` maps id -> ``size`` bytes."""
    params = bytearray([address, size])
    for sid, block in data.items():
        if len(block) != size:
            raise ValueError(f'feetech sync write: id {sid} has {len(block)} bytes, '
                             f'expected {size}')
        params.append(sid)
        params += block
    return encode(BROADCAST_ID, SYNC_WRITE, bytes(params))


def decode_sync_read_params(params: bytes) -> Tuple[int, int, List[int]]:
    """SYNC READ params -> (address, size, ids)."""
    if len(params) < 2:
        raise ValueError('sync read: params too short')
    return params[0], params[1], list(params[2:])


def decode_sync_write_params(params: bytes) -> Tuple[int, int, Dict[int, bytes]]:
    """SYNC WRITE params -> (address, size, {id: data})."""
    if len(params) < 2:
        raise ValueError('sync write: params too short')
    address, size = params[0], params[1]
    rest = params[2:]
    if size == 0 or len(rest) % (size + 1):
        raise ValueError('sync write: params not a whole number of (id, data) blocks')
    return address, size, {rest[i]: bytes(rest[i + 1:i + 1 + size])
                           for i in range(0, len(rest), size + 1)}


def sign_magnitude(value: int, sign_bit: int) -> int:
    """Feetech sign-magnitude register value -> signed int."""
    mag = value & ((1 << sign_bit) - 1)
    return -mag if value & (1 << sign_bit) else mag


def to_sign_magnitude(value: int, sign_bit: int) -> int:
    """Signed int -> Feetech sign-magnitude register value."""
    mag = min(abs(int(value)), (1 << sign_bit) - 1)
    return mag | (1 << sign_bit) if value < 0 else mag


@dataclass(frozen=True)
class Packet:
    """A decoded packet; ``instruction`` is the error byte for a status packet."""

    servo_id: int
    instruction: int
    params: bytes

    @property
    def error(self) -> int:
        return self.instruction

    @property
    def is_status(self) -> bool:
        return True


class Parser(StreamParser):
    """
    Incremental STS/SCS parser; ``feed`` never raises.

    Counters: ``bad_crc`` (checksum failures), ``resyncs`` (garbage skips),
    ``dropped_bytes``, ``packets``.
    """

    COUNTERS = ('packets', 'bad_crc')

    def __init__(self):
        super().__init__()
        self.packets = 0
        self.bad_crc = 0

    def _parse(self) -> List[Packet]:
        out: List[Packet] = []
        buf = self._buf
        while True:
            if not self._sync(HEADER):
                return out
            if len(buf) < 4:
                return out
            sid, length = buf[2], buf[3]
            if sid == 0xFF or length < 2:
                # FF FF FF ...: the header starts one byte later; LEN < 2 is impossible.
                self.resyncs += 1
                self._skip(1)
                continue
            total = 4 + length
            if len(buf) < total:
                later = self._whole_packet_later(HEADER, self._packet_end, chain=2)
                if later:
                    self.resyncs += 1
                    self._skip(later)
                    continue
                return out
            frame = bytes(buf[:total])
            if checksum(frame[2:-1]) != frame[-1]:
                self.bad_crc += 1
                self._skip(1)
                continue
            del buf[:total]
            self.packets += 1
            out.append(Packet(sid, frame[4], frame[5:-1]))

    def _packet_end(self, k: int) -> int:
        """Return the end of a whole packet with a good checksum starting at ``k``, else 0."""
        buf = self._buf
        if len(buf) < k + 4 or buf[k + 2] == 0xFF or buf[k + 3] < 2:
            return 0
        end = k + 4 + buf[k + 3]
        if len(buf) >= end and checksum(buf[k + 2:end - 1]) == buf[end - 1]:
            return end
        return 0


def packet_bytes(n_params: int) -> int:
    """Length on the wire of a packet with ``n_params`` params."""
    return 6 + n_params


def status_bytes(n_data: int) -> int:
    """Length on the wire of a status packet with ``n_data`` data bytes."""
    return 6 + n_data


def u16(value: int) -> bytes:
    """Little-endian 2 bytes."""
    return struct.pack('<H', value & 0xFFFF)
