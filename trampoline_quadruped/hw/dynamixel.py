"""
Dynamixel Protocol 2.0 codec: CRC-16, byte stuffing, packets, an incremental parser.

Wire format (ROBOTIS e-manual, "Protocol 2.0")::

    FF FF FD 00 | ID | LEN_L LEN_H | INST | PARAM... | CRC_L CRC_H

``LEN`` counts INST + the (stuffed) parameters + the 2 CRC bytes. A status packet has
INST = 0x55 followed by an ERROR byte. The CRC is CRC-16/BUYPASS (polynomial 0x8005,
initial value 0, no reflection) over every byte from the header to the last parameter,
after stuffing. Stuffing: inside INST..PARAM, every ``FF FF FD`` is followed by an extra
``FD`` so a header can never appear inside a packet.

The parser accepts both instruction and status packets (the simulated bus decodes
instructions with it), never raises, and counts bad CRCs and resyncs. No I/O here.
"""
from dataclasses import dataclass
import struct
from typing import Dict, Iterable, List, Mapping, Sequence, Tuple

from .stream import StreamParser


HEADER = b'\xff\xff\xfd\x00'
BROADCAST_ID = 0xFE

PING = 0x01
READ = 0x02
WRITE = 0x03
REBOOT = 0x08
STATUS = 0x55
SYNC_READ = 0x82
SYNC_WRITE = 0x83

#: Status error byte: bit 7 = hardware alert (check Hardware Error Status), low 7 bits =
#: result (1 result fail, 2 instruction, 3 CRC, 4 data range, 5 data length, 6 data limit,
#: 7 access).
ERROR_ALERT = 0x80

#: Longest LEN accepted: anything larger is treated as a corrupted header (resync).
MAX_LENGTH = 1024


def _make_table() -> Tuple[int, ...]:
    table = []
    for i in range(256):
        crc = i << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x8005) if crc & 0x8000 else (crc << 1)
        table.append(crc & 0xFFFF)
    return tuple(table)


_TABLE = _make_table()


#: what stuffing looks for, and what it leaves (the run and the stuffed FD)
_HEADER_TAIL = b'\xff\xff\xfd'
_STUFFED = b'\xff\xff\xfd\xfd'


def crc16(data: bytes, crc: int = 0) -> int:
    """CRC-16 of Protocol 2.0 (poly 0x8005, init 0, MSB first) of ``data``; 0..0xFFFF."""
    for b in data:
        crc = ((crc << 8) & 0xFFFF) ^ _TABLE[((crc >> 8) ^ b) & 0xFF]
    return crc


def stuff(payload: bytes) -> bytes:
    """Insert an ``FD`` after every ``FF FF FD`` in INST..PARAM bytes."""
    if _HEADER_TAIL not in payload:
        return bytes(payload)           # nothing to stuff: nearly every packet
    out = bytearray()
    for b in payload:
        out.append(b)
        if b == 0xFD and len(out) >= 3 and out[-3] == 0xFF and out[-2] == 0xFF:
            # Only a run that is itself not the result of stuffing counts.
            out.append(0xFD)
    return bytes(out)


def unstuff(payload: bytes) -> bytes:
    """Remove the stuffing ``FD`` after every ``FF FF FD``; inverse of :func:`stuff`."""
    if _STUFFED not in payload:
        return bytes(payload)           # no FF FF FD FD: nothing was stuffed
    out = bytearray()
    i = 0
    n = len(payload)
    while i < n:
        b = payload[i]
        out.append(b)
        i += 1
        if (b == 0xFD and len(out) >= 3 and out[-3] == 0xFF and out[-2] == 0xFF
                and i < n and payload[i] == 0xFD):
            i += 1  # the stuffing byte
    return bytes(out)


def encode(servo_id: int, instruction: int, params: bytes = b'') -> bytes:
    """
    One instruction (or status) packet.

    :param servo_id: 0..252, or 0xFE for broadcast.
    :param instruction: instruction byte (0x55 for a status packet, then ERROR in params).
    :raises ValueError: on an id or instruction out of range.
    """
    if not 0 <= servo_id <= 0xFE or servo_id == 0xFD:
        raise ValueError(f'dynamixel: id {servo_id} out of range 0..252 (0xFE broadcast)')
    if not 0 <= instruction <= 0xFF:
        raise ValueError(f'dynamixel: instruction {instruction} out of range')
    body = stuff(bytes([instruction]) + bytes(params))
    length = len(body) + 2
    pkt = HEADER + bytes([servo_id]) + struct.pack('<H', length) + body
    return pkt + struct.pack('<H', crc16(pkt))


def encode_status(servo_id: int, error: int, params: bytes = b'') -> bytes:
    """Build a status packet (what a servo answers)."""
    return encode(servo_id, STATUS, bytes([error & 0xFF]) + bytes(params))


def ping(servo_id: int) -> bytes:
    """PING instruction."""
    return encode(servo_id, PING)


def read(servo_id: int, address: int, size: int) -> bytes:
    """READ ``size`` bytes at ``address``."""
    return encode(servo_id, READ, struct.pack('<HH', address, size))


def write(servo_id: int, address: int, data: bytes) -> bytes:
    """WRITE ``data`` at ``address``."""
    return encode(servo_id, WRITE, struct.pack('<H', address) + bytes(data))


def reboot(servo_id: int) -> bytes:
    """REBOOT instruction (clears a latched hardware error)."""
    return encode(servo_id, REBOOT)


def sync_read(address: int, size: int, ids: Sequence[int]) -> bytes:
    """SYNC READ: each id answers with one status packet of ``size`` bytes, in id order."""
    return encode(BROADCAST_ID, SYNC_READ, struct.pack('<HH', address, size) + bytes(ids))


def sync_write(address: int, size: int, data: Mapping[int, bytes]) -> bytes:
    """
    SYNC WRITE of ``size`` bytes at ``address`` to several servos (no answer).

    :param data: id -> exactly ``size`` bytes.
    :raises ValueError: when a data block has the wrong size.
    """
    params = bytearray(struct.pack('<HH', address, size))
    for sid, block in data.items():
        if len(block) != size:
            raise ValueError(f'dynamixel sync write: id {sid} has {len(block)} bytes, '
                             f'expected {size}')
        params.append(sid)
        params += block
    return encode(BROADCAST_ID, SYNC_WRITE, bytes(params))


@dataclass(frozen=True)
class Packet:
    """
    A decoded packet.

    ``instruction`` is 0x55 for status packets; then ``error`` is the status error byte
    and ``params`` the data after it. For instruction packets ``error`` is 0.
    """

    servo_id: int
    instruction: int
    params: bytes
    error: int = 0

    @property
    def is_status(self) -> bool:
        return self.instruction == STATUS


class Parser(StreamParser):
    """
    Incremental Protocol 2.0 parser.

    ``feed(data)`` returns the complete packets found so far and keeps any partial one.
    It never raises: garbage is skipped (``resyncs`` counts the skips, ``dropped_bytes`` the
    bytes), packets with a wrong CRC are dropped (``bad_crc``), and a header with an
    impossible length is treated as garbage.
    """

    COUNTERS = ('packets', 'bad_crc')

    def __init__(self, max_length: int = MAX_LENGTH):
        super().__init__()
        self._max_length = max_length
        self.packets = 0
        self.bad_crc = 0

    def _parse(self) -> List[Packet]:
        out: List[Packet] = []
        buf = self._buf
        while True:
            if not self._sync(HEADER):
                return out
            if len(buf) < 7:
                return out
            length = buf[5] | (buf[6] << 8)
            if length < 3 or length > self._max_length or buf[4] == 0xFD:
                self.resyncs += 1
                self._skip(1)
                continue
            total = 7 + length
            if len(buf) < total:
                # Stuffing keeps a header out of a real packet: one whole packet is enough.
                later = self._whole_packet_later(HEADER, self._packet_end)
                if later:
                    self.resyncs += 1
                    self._skip(later)
                    continue
                return out
            frame = bytes(buf[:total])
            if crc16(frame[:-2]) != (frame[-2] | (frame[-1] << 8)):
                self.bad_crc += 1
                self._skip(1)  # a real header may start inside the corrupted frame
                continue
            del buf[:total]
            body = unstuff(frame[7:-2])
            inst = body[0]
            if inst == STATUS:
                if len(body) < 2:
                    self.resyncs += 1
                    continue
                pkt = Packet(frame[4], inst, bytes(body[2:]), body[1])
            else:
                pkt = Packet(frame[4], inst, bytes(body[1:]))
            self.packets += 1
            out.append(pkt)

    def _packet_end(self, k: int) -> int:
        """Return the end of a whole packet with a good CRC starting at ``k``, else 0."""
        buf = self._buf
        if len(buf) < k + 7:
            return 0
        length = buf[k + 5] | (buf[k + 6] << 8)
        if length < 3 or length > self._max_length or buf[k + 4] == 0xFD:
            return 0
        end = k + 7 + length
        if (len(buf) >= end
                and crc16(bytes(buf[k:end - 2])) == (buf[end - 2] | (buf[end - 1] << 8))):
            return end
        return 0


def decode_sync_read_params(params: bytes) -> Tuple[int, int, List[int]]:
    """SYNC READ params -> (address, size, ids); raises ValueError if too short."""
    if len(params) < 4:
        raise ValueError('sync read: params too short')
    address, size = struct.unpack_from('<HH', params)
    return address, size, list(params[4:])


def decode_sync_write_params(params: bytes) -> Tuple[int, int, Dict[int, bytes]]:
    """SYNC WRITE params -> (address, size, {id: data}); raises ValueError if malformed."""
    if len(params) < 4:
        raise ValueError('sync write: params too short')
    address, size = struct.unpack_from('<HH', params)
    rest = params[4:]
    if size == 0 or len(rest) % (size + 1):
        raise ValueError('sync write: params not a whole number of (id, data) blocks')
    blocks = {}
    for i in range(0, len(rest), size + 1):
        blocks[rest[i]] = bytes(rest[i + 1:i + 1 + size])
    return address, size, blocks


def packet_bytes(n_params: int) -> int:
    """Unstuffed length on the wire of an instruction packet with ``n_params`` params."""
    return 10 + n_params


def status_bytes(n_data: int) -> int:
    """Length on the wire of a status packet carrying ``n_data`` bytes (plus ERROR)."""
    return 11 + n_data


def ids_of(packets: Iterable[Packet]) -> List[int]:
    """Ids of status packets, in order."""
    return [p.servo_id for p in packets if p.is_status]
