"""
Request/response servo bus client over :class:`~.transport.SerialTransport`.

The transport's reader thread feeds the protocol parser; status packets go to a queue
that :meth:`ServoBusClient.transact` drains with a deadline in the sub-millisecond range
(the vendor SDKs' fixed timeouts are far coarser than a 5 ms tick). Used by the
``servo_bus_driver`` node and the ``trampoline servo`` command. No ROS here.
"""
import collections
import struct
import threading
import time
from typing import Dict, List, Mapping, Optional, Sequence, Tuple

from .servo_bus import control_table, ControlTable
from .transport import SerialTransport


ECHO_MODES = ('auto', 'on', 'off')
#: an echo not back this long after its write is missing (well above a 16 ms FTDI latency)
ECHO_TIMEOUT_S = 0.05
#: ``auto`` stops expecting an echo after this many missing ones in a row
ECHO_MISSES_TO_OFF = 3
#: a held-back tail that may start an echo goes to the parser once it is this old while a
#: transaction waits for answers: the rest of a split echo follows within a USB frame or
#: two, while a tail that is really the end of an answer (a 0xFF checksum) must not wait
#: for the next write
ECHO_HOLD_S = 0.002
#: writes whose echo is awaited at most (older ones are dropped as missing)
ECHO_MAX_PENDING = 64


class EchoFilter:
    """
    Remove the echo of our own writes from a half-duplex receive stream (pure: no I/O).

    A half-duplex adapter without echo cancellation (common for Feetech TTL buses: TX and
    RX tied together) returns every byte the host writes before the servos answer. Feetech
    instruction and status packets have the same shape, so an echo would parse as a status
    of the addressed servo (a READ echo as an answer of the wrong size, a WRITE echo as a
    status with error byte 0x03). Each write is registered with :meth:`expect`; :meth:`feed`
    finds the exact echo in the stream, drops it and returns every other byte, in order
    (bytes before the echo are late answers from before the write: on a shared wire the
    echo follows everything already received). A tail that may be the start of an echo is
    held back until it completes or fails to match, or :meth:`release` gives it up.

    An echo is missing when, ``timeout_s`` after its write, it has not been found in the
    bytes received so far; that is judged only when bytes arrive (after matching them), so
    a reader that was held up and finds the echo late in its buffer does not count it
    missing. Modes: ``'off'`` passes everything through; ``'on'`` expects an echo of every
    write (``echo_missing`` counts the ones that did not come); ``'auto'`` expects them too,
    until :data:`ECHO_MISSES_TO_OFF` in a row are missing although other bytes (answers)
    came after their write; then it acts like ``'off'`` until :meth:`reset` (a reconnect:
    maybe another adapter). :attr:`detected`: True once an echo was found, False after
    those misses, None before.

    :param mode: ``'auto'``, ``'on'`` or ``'off'``.
    :param timeout_s: an echo not back this long after its write is missing [s].
    :param hold_s: :meth:`release` gives up a held tail this old [s].
    :raises ValueError: on another mode.
    """

    def __init__(self, mode: str = 'auto', timeout_s: float = ECHO_TIMEOUT_S,
                 hold_s: float = ECHO_HOLD_S):
        if mode not in ECHO_MODES:
            raise ValueError(f'echo must be one of {", ".join(ECHO_MODES)}, got {mode!r}')
        self.mode = mode
        self.timeout_s = float(timeout_s)
        self.hold_s = float(hold_s)
        self.echoes = 0
        self.echo_bytes = 0
        self.echo_missing = 0
        self.released_holds = 0
        self._misses = 0
        # [echo bytes, written at [s], other bytes received since]
        self._pending: collections.deque = collections.deque()
        self._held = bytearray()
        self._held_since = 0.0
        self.detected: Optional[bool] = {'on': True, 'off': False}.get(mode)

    @property
    def expecting(self) -> bool:
        """Writes are being registered (``on``, or ``auto`` not yet decided for no echo)."""
        return self.mode == 'on' or (self.mode == 'auto' and self.detected is not False)

    @property
    def idle(self) -> bool:
        """No echo pending and no bytes held back."""
        return not self._pending and not self._held

    def reset(self) -> None:
        """Forget pending echoes and what ``auto`` learnt (after a reconnect)."""
        self._pending.clear()
        self._held.clear()
        self._misses = 0
        if self.mode == 'auto':
            self.detected = None

    def expect(self, data: bytes, t_s: float) -> bool:
        """Register a write about to go out at ``t_s``; True if its echo will be removed."""
        if not self.expecting or not data:
            return False
        if len(self._pending) >= ECHO_MAX_PENDING:
            self._pending.popleft()
            self.echo_missing += 1
        self._pending.append([bytes(data), t_s, False])
        return True

    def cancel(self, data: bytes) -> None:
        """Forget the registered write ``data``: it was not sent after all."""
        if self._pending and self._pending[-1][0] == bytes(data):
            self._pending.pop()

    def feed(self, data: bytes, t_s: float) -> bytes:
        """Bytes received at ``t_s`` -> the bytes that are not an echo (possibly none)."""
        data = bytes(data)
        if not self._pending and not self._held:
            return data                  # nothing awaited (off, or after the echo came)
        buf, self._held = self._held + data, bytearray()
        out = bytearray(self._match(buf))
        if self._held and len(self._held) <= len(data):
            self._held_since = t_s   # a new tail (else the old one grew: it keeps its age)
        # Overdue echoes, judged after matching what has arrived.
        expired = False
        while self._pending and t_s - self._pending[0][1] > self.timeout_s:
            _, _, other = self._pending.popleft()
            expired = True
            self.echo_missing += 1
            if other:   # answers came, the echo did not: evidence of an adapter without
                self._misses += 1
                if self.mode == 'auto' and self._misses >= ECHO_MISSES_TO_OFF:
                    self.detected = False
                    self._pending.clear()
        if expired and self._held:
            held, self._held = self._held, bytearray()
            out += self._match(held)
        return bytes(out)

    def release(self, t_s: float) -> bytes:
        """Give up a tail held back longer than ``hold_s`` at ``t_s``: bytes for the parser."""
        if not self._held or t_s - self._held_since <= self.hold_s:
            return b''
        held, self._held = bytes(self._held), bytearray()
        self.released_holds += 1
        self._saw_other()
        return held

    def _saw_other(self) -> None:
        for entry in self._pending:
            entry[2] = True

    def _match(self, buf: bytearray) -> bytes:
        out = bytearray()
        while self._pending and buf:
            # The first pending echo found in the stream; any older one never came back.
            hit = None
            for j, (echo, _, _) in enumerate(self._pending):
                i = buf.find(echo)
                if i >= 0:
                    hit = j, i, echo
                    break
            if hit is None:
                # Keep the longest tail that may be the start of the oldest echo.
                echo = self._pending[0][0]
                keep = next((k for k in range(min(len(echo) - 1, len(buf)), 0, -1)
                             if buf[-k:] == echo[:k]), 0)
                if len(buf) > keep:
                    self._saw_other()
                out += buf[:len(buf) - keep]
                self._held = bytearray(buf[len(buf) - keep:])
                return bytes(out)
            j, i, echo = hit
            for _ in range(j + 1):
                self._pending.popleft()
            out += buf[:i]
            del buf[:i + len(echo)]
            self.echoes += 1
            self.echo_bytes += len(echo)
            self.echo_missing += j
            self._misses = 0
            if self.mode == 'auto':
                self.detected = True
        if buf and self._pending:
            self._saw_other()
        out += buf
        return bytes(out)

    def stats(self) -> Dict[str, object]:
        """Mode, detection and counters for diagnostics."""
        return {'echo': self.mode, 'echo_detected': self.detected, 'echoes': self.echoes,
                'echo_missing': self.echo_missing}


class ServoBusClient:
    """
    One servo bus.

    :param port: pyserial port or URL.
    :param baud: bus baud rate.
    :param protocol: ``'dynamixel2'`` or ``'feetech_sts'``.
    :param on_connect: called after each (re)open of the port.
    :param echo: ``'auto'``, ``'on'`` or ``'off'``: remove the echo of our own writes that
        a half-duplex adapter without echo cancellation returns (:class:`EchoFilter`).
    :raises ValueError: on an unknown protocol or echo mode.
    """

    def __init__(self, port: str, baud: int, protocol: str = 'dynamixel2',
                 on_connect=None, name: str = 'servo_bus', echo: str = 'auto'):
        self.table: ControlTable = control_table(protocol)
        self.codec = self.table.codec
        self.parser = self.codec.Parser()
        # Slow buses need longer: a 256-byte packet takes 44 ms at 57600 bit/s.
        packet_s = 256 * 10.0 / baud if baud > 0 else 0.0
        self.echo = EchoFilter(echo, ECHO_TIMEOUT_S + packet_s, ECHO_HOLD_S + packet_s)
        self._rx_lock = threading.Lock()   # echo filter + parser: reader and bus threads
        self._cv = threading.Condition()
        self._rx: collections.deque = collections.deque(maxlen=256)
        self.late_packets = 0
        self._user_on_connect = on_connect
        self.transport = SerialTransport(port, baud, self._on_data,
                                         on_connect=self._on_connect, name=name)

    def start(self) -> 'ServoBusClient':
        self.transport.start()
        return self

    def close(self) -> None:
        self.transport.close()

    def wait_connected(self, timeout_s: float) -> bool:
        return self.transport.wait_connected(timeout_s)

    def _on_connect(self) -> None:
        with self._rx_lock:
            self.echo.reset()   # maybe another adapter: auto finds out again
        if self._user_on_connect is not None:
            self._user_on_connect()

    def _on_data(self, data: bytes) -> None:
        with self._rx_lock:
            data = self.echo.feed(data, time.monotonic())
            pkts = [p for p in self.parser.feed(data) if p.is_status] if data else []
        self._deliver(pkts)

    def _deliver(self, pkts) -> None:
        if pkts:
            with self._cv:
                self._rx.extend(pkts)
                self._cv.notify_all()

    def _release_echo(self) -> None:
        """Bytes held back as a possible echo start for too long are data: parse them."""
        if self.echo.idle:
            return
        with self._rx_lock:
            data = self.echo.release(time.monotonic())
            pkts = [p for p in self.parser.feed(data) if p.is_status] if data else []
        self._deliver(pkts)

    def _drain(self) -> None:
        self._release_echo()
        with self._cv:
            self.late_packets += len(self._rx)
            self._rx.clear()

    def send(self, data: bytes) -> bool:
        """
        Write raw bytes (one or more packets) with their echo registered; False if down.

        Every write goes through here, so :attr:`echo` knows what to remove.
        """
        with self._rx_lock:
            registered = self.echo.expect(data, time.monotonic())
        ok = self.transport.write(data)
        if not ok and registered:
            with self._rx_lock:
                self.echo.cancel(data)
        return ok

    def transact(self, request: bytes, expect_ids: Sequence[int], timeout_s: float
                 ) -> Dict[int, object]:
        """
        Send ``request`` and collect one status packet per id in ``expect_ids``.

        :returns: id -> packet for the ids that answered before ``timeout_s``.
        """
        self._drain()
        if not self.send(request):
            return {}
        want = set(expect_ids)
        got: Dict[int, object] = {}
        deadline = time.monotonic() + timeout_s
        while want - set(got):
            with self._cv:
                while self._rx:
                    p = self._rx.popleft()
                    if p.servo_id in want:
                        got[p.servo_id] = p
                if not want - set(got):
                    break
                left = deadline - time.monotonic()
                if left <= 0:
                    break
                # Wake now and then while bytes are held back as a possible echo start.
                self._cv.wait(left if self.echo.idle else min(left, self.echo.hold_s))
            self._release_echo()
        return got

    # -- instructions ---------------------------------------------------------------------
    def ping(self, servo_id: int, timeout_s: float = 0.02) -> Optional[object]:
        """Ping one id; the status packet or None."""
        return self.transact(self.codec.ping(servo_id), [servo_id], timeout_s).get(servo_id)

    def read(self, servo_id: int, address: int, size: int, timeout_s: float = 0.02
             ) -> Optional[Tuple[int, bytes]]:
        """Read registers; (error byte, data) or None on no answer."""
        p = self.transact(self.codec.read(servo_id, address, size), [servo_id],
                          timeout_s).get(servo_id)
        if p is None or len(p.params) != size:
            return None
        return p.error, p.params

    def write(self, servo_id: int, address: int, data: bytes, timeout_s: float = 0.02
              ) -> Optional[int]:
        """Write registers and wait for the status; its error byte, or None on no answer."""
        p = self.transact(self.codec.write(servo_id, address, data), [servo_id],
                          timeout_s).get(servo_id)
        return None if p is None else p.error

    def sync_write(self, address: int, size: int, data: Mapping[int, bytes]) -> bool:
        """Sync Write (no answer); False if the port is down."""
        return self.send(self.codec.sync_write(address, size, data))

    def sync_read(self, address: int, size: int, ids: Sequence[int], timeout_s: float
                  ) -> Dict[int, object]:
        """Sync Read; id -> status packet for those that answered in time."""
        return self.transact(self.codec.sync_read(address, size, ids), ids, timeout_s)

    def read_model(self, servo_id: int, timeout_s: float = 0.02) -> Optional[int]:
        """Model number of ``servo_id`` (2 bytes at the model address), or None."""
        r = self.read(servo_id, self.table.model_addr, 2, timeout_s)
        return None if r is None else struct.unpack('<H', r[1])[0]

    def scan(self, ids: Sequence[int], timeout_s: float = 0.01) -> List[Tuple[int, int]]:
        """Ping each id; [(id, model number or -1)] of those that answered."""
        found = []
        for sid in ids:
            if self.ping(sid, timeout_s) is not None:
                model = self.read_model(sid, timeout_s)
                found.append((sid, -1 if model is None else model))
        return found
