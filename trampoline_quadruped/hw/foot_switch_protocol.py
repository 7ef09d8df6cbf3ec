"""
Foot-switch board protocol (our own; see ``docs/hardware.md`` and ``firmware/``) and debounce.

Frame, 5 bytes, streamed by the board at a fixed rate (reference firmware: 1 kHz)::

    0xA5 0x5A | SEQ | SWITCHES | CRC8

- ``SEQ``: 0..255, +1 per frame slot (wraps 255 -> 0); never repeated by a working board.
  A gap counts lost frames; the same SEQ again, or one of the :data:`REPLAY_WINDOW` values
  before it, is a repeated frame (a frozen board or bridge resending its last frame, or
  cycling through the last few of a transmit ring), which :class:`Parser` flags and the
  driver drops.
- ``SWITCHES``: bit 0 LF, bit 1 RF, bit 2 LH, bit 3 RH; 1 = pressed (contact); bits 4..7
  are zero (a frame with any of them set is rejected as corrupt).
- ``CRC8``: CRC-8 (polynomial 0x07, init 0x00, no reflection, no final xor:
  "CRC-8/SMBUS") over SEQ and SWITCHES. Test vector: CRC8(b'123456789') = 0xF4.

The raw switch bits are debounced in the driver by time (:class:`Debouncer`). No I/O here.
"""
from dataclasses import dataclass, field
from typing import List, Optional

import numpy as np

from .stream import StreamParser


HEADER = b'\xa5\x5a'
FRAME_LEN = 5
N_SWITCHES = 4
#: a counter up to this many steps behind the newest one is a replayed frame, not a jump
#: of 256 - n frames (241..255 frames lost in a row would be misread: 241 ms at 1 kHz)
REPLAY_WINDOW = 15


def _table() -> bytes:
    out = bytearray()
    for i in range(256):
        c = i
        for _ in range(8):
            c = ((c << 1) ^ 0x07) & 0xFF if c & 0x80 else (c << 1) & 0xFF
        out.append(c)
    return bytes(out)


_TABLE = _table()


def crc8(data: bytes) -> int:
    """CRC-8/SMBUS (poly 0x07, init 0, no reflection) of ``data``; 0..255."""
    c = 0
    for b in data:
        c = _TABLE[c ^ b]
    return c


def encode(seq: int, switches) -> bytes:
    """
    One frame.

    :param seq: sequence number (taken modulo 256).
    :param switches: 4 truthy values in leg order LF, RF, LH, RH, or an int bit mask.
    """
    if isinstance(switches, (int, np.integer)):
        bits = int(switches) & 0x0F
    else:
        bits = _mask(switches)
    body = bytes([seq & 0xFF, bits])
    return HEADER + body + bytes([crc8(body)])


@dataclass(frozen=True)
class SwitchFrame:
    """
    A decoded frame: ``seq``, the raw switch ``bits`` and ``pressed`` bool (4,) in leg order.

    ``advance`` is how far the counter moved since the newest counter the parser has seen,
    modulo 256: 1 normally, ``1 + lost`` after lost frames, 0 for a repeated or replayed
    counter (the same value, or up to :data:`REPLAY_WINDOW` behind), None for the first
    frame after a (re)start. (A gap of a multiple of 256 frames reads as a repeat or as no
    gap: at 1 kHz that is 256 ms without frames, which the driver reports as a stopped
    stream anyway.)
    """

    seq: int
    bits: int
    advance: Optional[int] = field(default=None, compare=False)  # context, not content

    @property
    def repeated(self) -> bool:
        """The counter did not move: this frame carries no new reading."""
        return self.advance == 0

    @property
    def pressed(self) -> np.ndarray:
        return _pressed(self.bits)


class Parser(StreamParser):
    """
    Incremental parser; ``feed`` never raises.

    Counters: ``frames`` (valid frames, repeats included), ``bad_crc`` (CRC failures and
    reserved bits set), ``lost_frames`` (frames missing in sequence gaps), ``seq_jumps``
    (gaps), ``repeated_frames`` (a counter that did not advance: the same as the newest
    one, or replayed from just before it), ``resyncs``, ``dropped_bytes``.
    :attr:`last_seq` is the newest counter seen.
    """

    COUNTERS = ('frames', 'bad_crc', 'lost_frames', 'seq_jumps', 'repeated_frames')

    def __init__(self):
        super().__init__()
        self._last_seq: Optional[int] = None
        self.frames = 0
        self.bad_crc = 0
        self.lost_frames = 0
        self.seq_jumps = 0
        self.repeated_frames = 0

    @property
    def last_seq(self) -> Optional[int]:
        """Counter of the last valid frame (None before the first or after a reset)."""
        return self._last_seq

    def reset(self) -> None:
        """Forget the partial frame and the sequence (after a reconnect)."""
        super().reset()
        self._last_seq = None

    def _parse(self) -> List[SwitchFrame]:
        out = []
        buf = self._buf
        while True:
            if not self._sync(HEADER):
                return out
            if len(buf) < FRAME_LEN:
                return out
            seq, bits, crc = buf[2], buf[3], buf[4]
            if _TABLE[_TABLE[seq] ^ bits] != crc or bits & 0xF0:   # crc8((seq, bits))
                self.bad_crc += 1
                self._skip(1)
                continue
            del buf[:FRAME_LEN]
            advance = None
            if self._last_seq is not None:
                advance = (seq - self._last_seq) % 256
                if advance == 0 or advance >= 256 - REPLAY_WINDOW:
                    advance = 0          # repeated or replayed: the newest counter stays
                    self.repeated_frames += 1
                elif advance > 1:
                    self.seq_jumps += 1
                    self.lost_frames += advance - 1
            if advance != 0:
                self._last_seq = seq
            self.frames += 1
            out.append(SwitchFrame(seq, bits, advance))


def read_size(frames: int, pending: int) -> int:
    """
    Bytes a reader should wait for to get ``frames`` more whole frames (tty VMIN 1..255).

    :param pending: bytes of a frame already begun (the parser's :attr:`pending`).
    """
    return max(1, min(255 // FRAME_LEN, frames) * FRAME_LEN - pending)


class Debouncer:
    """
    Time-based debounce of the 4 switches.

    A switch's debounced state changes only after its raw reading has differed from the
    debounced state continuously for ``debounce_s`` seconds; any reading equal to the
    debounced state restarts the wait. ``debounce_s = 0`` passes readings through.

    The state is kept as a frame's bit mask; :attr:`state` gives it as bool (4,) in leg
    order (read-only; it changes only through :meth:`update`). The driver feeds a frame's
    bit mask (``SwitchFrame.bits``): a reading equal to the state, nearly every one of a
    1 kHz stream, is one comparison.
    """

    def __init__(self, debounce_s: float, initial=(False,) * N_SWITCHES):
        if not (debounce_s >= 0.0 and np.isfinite(debounce_s)):
            raise ValueError(f'debounce must be a finite time >= 0 s, got {debounce_s!r}')
        self.debounce_ns = int(round(debounce_s * 1e9))
        self._bits = _mask(initial)
        self._since: List[Optional[int]] = [None] * N_SWITCHES
        self._pending = False                   # some entry of _since is set
        self.changes = 0

    @property
    def state(self) -> np.ndarray:
        """Return the debounced state, bool (4,) in leg order (a read-only array)."""
        out = _pressed(self._bits)
        out.flags.writeable = False
        return out

    def next_change_ns(self) -> Optional[int]:
        """Return the earliest time a pending change can complete, or None."""
        if not self._pending:
            return None
        return min(t for t in self._since if t is not None) + self.debounce_ns

    def frames_to_wait(self, t_ns: int, period_ns: int) -> int:
        """
        Count the frames a reader may sleep after the reading at ``t_ns``, seeing no change late.

        A change can complete no earlier than ``debounce`` after the first reading that
        differs: with nothing pending, that is one debounce past the next frame, so a
        reader waking every ``debounce / period`` frames still sees it begin in time; with
        a change pending, the frame at which it completes. Never less than one frame
        (``debounce 0``: every frame).
        """
        if period_ns <= 0:
            return 1
        deadline = self.next_change_ns()
        if deadline is None:
            return max(1, self.debounce_ns // period_ns)
        return max(1, -(-(deadline - t_ns) // period_ns))

    def update(self, raw, t_ns: int) -> bool:
        """
        Feed one raw reading taken at ``t_ns``.

        :param raw: a bit mask (bit i: switch i pressed, as in a frame) or 4 truthy values
            in leg order.

        :returns: True when the debounced state changed.
        """
        bits = raw if type(raw) is int and 0 <= raw <= 0x0F else _mask(raw)
        differ = bits ^ self._bits
        if not differ:
            if self._pending:                   # every switch agrees: no wait goes on
                self._since = [None] * N_SWITCHES
                self._pending = False
            return False
        changed = False
        since = self._since
        for i in range(N_SWITCHES):
            if not (differ >> i) & 1:
                since[i] = None
                continue
            if since[i] is None:
                since[i] = t_ns
            if t_ns - since[i] >= self.debounce_ns:
                self._bits ^= 1 << i
                since[i] = None
                self.changes += 1
                changed = True
        self._pending = any(t is not None for t in since)
        return changed


def _pressed(bits: int) -> np.ndarray:
    """Return a frame's bit mask as bool (4,) in leg order."""
    return np.array([(bits >> i) & 1 for i in range(N_SWITCHES)], dtype=bool)


def _mask(raw) -> int:
    """
    Return the frame's bit mask of a reading: an int mask 0..15, or 4 truthy values.

    :raises ValueError: on a bool, an int out of 0..15, or not 4 values.
    """
    if isinstance(raw, (bool, np.bool_)):
        raise ValueError(f'a switch reading is a bit mask or {N_SWITCHES} values, got {raw!r}')
    if isinstance(raw, (int, np.integer)):
        if not 0 <= raw <= 0x0F:
            raise ValueError(f'a switch bit mask is 0..15, got {raw}')
        return int(raw)
    raw = np.asarray(raw, dtype=bool)
    if raw.shape != (N_SWITCHES,):
        raise ValueError(f'a switch reading needs {N_SWITCHES} values, got shape {raw.shape}')
    return sum(1 << i for i in range(N_SWITCHES) if raw[i])
