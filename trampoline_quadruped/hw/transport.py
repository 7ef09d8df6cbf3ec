"""
A pyserial transport in its own thread that survives unplugging.

The thread opens ``url`` (any pyserial URL: ``/dev/ttyUSB0``, ``/dev/serial/by-id/...``,
``loop://``, ``socket://host:port``), hands every chunk it reads to ``on_data(bytes)`` as
soon as it arrives, and on any error (device gone, port missing, bad URL) closes the port,
reports ``state = 'error'`` with the reason, waits with exponential backoff and reopens,
calling ``on_connect()`` after each (re)open so a driver can re-send its configuration.
No ROS here; drivers turn :meth:`status` into ``/diagnostics``.

On a POSIX port (a tty: USB serial, a pty) the reader thread blocks in ``poll()`` on the
port's file descriptor and reads whatever is there in one ``os.read``: no ``in_waiting``
ioctl, no per-byte ``read(1)``, no pyserial ``Timeout`` objects (measured: the old
in_waiting/read loop was a tenth of a core per port at 1 kHz of frames). With
``min_read`` > 1 the tty's VMIN is set so that the kernel wakes the thread only once that
many bytes are waiting (a whole frame), not once per byte or USB packet; a driver may
change it between reads (:meth:`SerialTransport.set_min_read`) to wait for the rest of a
burst of frames. Ports without a
file descriptor (``loop://``, ``socket://``) use pyserial's own reads.
"""
import os
import select
import termios
import threading
import time
from typing import Callable, Dict, Optional

import serial

from .threads import name_os_thread

#: the longest ``poll()`` wait: bounds the reaction to :meth:`SerialTransport.close`
POLL_TIMEOUT_MS = 100
_READ_SIZE = 4096

CONNECTING = 'connecting'
CONNECTED = 'connected'
ERROR = 'error'
CLOSED = 'closed'


class SerialTransport:
    """
    Reconnecting serial port with a reader thread.

    :param url: pyserial port name or URL.
    :param baudrate: bits per second (ignored by ``socket://``).
    :param on_data: called from the reader thread with each chunk of received bytes.
    :param on_connect: called from the reader thread after each successful open.
    :param read_timeout_s: longest blocking read on ports without a file descriptor.
    :param backoff_min_s, backoff_max_s: retry delays after a failure (doubling).
    :param min_read: bytes the kernel collects before it wakes the reader (tty VMIN, at
        most 255): the length of the device's smallest complete message.
    """

    def __init__(self, url: str, baudrate: int, on_data: Callable[[bytes], None],
                 on_connect: Optional[Callable[[], None]] = None, name: str = 'serial',
                 read_timeout_s: float = 0.01, backoff_min_s: float = 0.05,
                 backoff_max_s: float = 2.0, opener: Callable = serial.serial_for_url,
                 min_read: int = 1):
        if not url:
            raise ValueError(f'{name}: empty port')
        if not 1 <= int(min_read) <= 255:
            raise ValueError(f'{name}: min_read must be 1..255 bytes, got {min_read}')
        self.min_read = int(min_read)
        self._vmin_applied: Optional[int] = None   # the VMIN the open tty has now
        self._wake_r, self._wake_w = os.pipe()   # close() wakes a reader blocked in poll()
        self.url = url
        self.baudrate = int(baudrate)
        self.name = name
        self._on_data = on_data
        self._on_connect = on_connect
        self._read_timeout = read_timeout_s
        self._backoff_min = backoff_min_s
        self._backoff_max = backoff_max_s
        self._opener = opener
        self._port = None
        self._wlock = threading.Lock()
        self._stop = threading.Event()
        self._connected = threading.Event()
        self._thread: Optional[threading.Thread] = None
        self.state = CONNECTING
        self.last_error = ''
        self.connects = 0
        self.disconnects = 0
        self.open_failures = 0
        self.callback_errors = 0
        self.write_errors = 0
        self.bytes_in = 0
        self.reads = 0
        self.bytes_out = 0
        self.connected_since = None

    # -- lifecycle ------------------------------------------------------------------------
    def start(self) -> 'SerialTransport':
        """Start the reader thread (returns self)."""
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name=f'{self.name}-rx',
                                            daemon=True)
            self._thread.start()
        return self

    def close(self, timeout_s: float = 1.0) -> None:
        """Stop the thread and close the port (idempotent)."""
        if self.state == CLOSED:
            return
        self._stop.set()
        try:
            os.write(self._wake_w, b'x')
        except OSError:
            pass
        if self._thread is not None:
            self._thread.join(timeout_s)
        self._close_port()
        self.state = CLOSED
        for fd in (self._wake_r, self._wake_w):
            try:
                os.close(fd)
            except OSError:
                pass

    @property
    def connected(self) -> bool:
        return self._connected.is_set()

    def wait_connected(self, timeout_s: float) -> bool:
        """Block until the port is open or ``timeout_s`` passes; returns ``connected``."""
        return self._connected.wait(timeout_s)

    # -- I/O ------------------------------------------------------------------------------
    def write(self, data: bytes) -> bool:
        """Write ``data``; False (and counted) when the port is not open or the write fails."""
        with self._wlock:
            port = self._port
            if port is None or not self._connected.is_set():
                self.write_errors += 1
                return False
            try:
                port.write(data)
                self.bytes_out += len(data)
                return True
            except (serial.SerialException, OSError, ValueError) as exc:
                self.write_errors += 1
                self.last_error = f'write failed: {exc}'
                return False

    def reset_input(self) -> None:
        """Drop bytes waiting in the OS input buffer (best effort)."""
        port = self._port
        if port is not None:
            try:
                port.reset_input_buffer()
            except (serial.SerialException, OSError, ValueError):
                pass

    def status(self) -> Dict[str, object]:
        """Counters and state for diagnostics."""
        return {'state': self.state, 'port': self.url, 'baud': self.baudrate,
                'connects': self.connects, 'disconnects': self.disconnects,
                'open_failures': self.open_failures, 'bytes_in': self.bytes_in,
                'reads': self.reads, 'min_read': self.min_read,
                'bytes_out': self.bytes_out, 'write_errors': self.write_errors,
                'callback_errors': self.callback_errors, 'last_error': self.last_error}

    # -- thread ---------------------------------------------------------------------------
    def _close_port(self) -> None:
        self._connected.clear()
        with self._wlock:
            port, self._port = self._port, None
        if port is not None:
            try:
                port.close()
            except Exception:  # noqa: BLE001 - closing a dead port may fail any way
                pass

    def _run(self) -> None:
        name_os_thread()
        backoff = self._backoff_min
        while not self._stop.is_set():
            try:
                port = self._opener(self.url, baudrate=self.baudrate,
                                    timeout=self._read_timeout, write_timeout=0.2)
            except (serial.SerialException, OSError, ValueError) as exc:
                self.open_failures += 1
                self.state = ERROR
                self.last_error = f'cannot open {self.url}: {exc}'
                self._stop.wait(backoff)
                backoff = min(2.0 * backoff, self._backoff_max)
                continue
            with self._wlock:
                self._port = port
            self.connects += 1
            self.connected_since = time.monotonic()
            self._connected.set()
            self.state = CONNECTED
            self.last_error = ''
            backoff = self._backoff_min
            if self._on_connect is not None:
                try:
                    self._on_connect()
                except Exception as exc:  # noqa: BLE001 - a driver bug must not kill I/O
                    self.callback_errors += 1
                    self.last_error = f'on_connect failed: {exc!r}'
            self._read_loop(port)
            if self._stop.is_set():
                break
            self.disconnects += 1
            self.state = ERROR
            self._close_port()
            self._stop.wait(backoff)

    def set_min_read(self, n: int) -> None:
        """
        Wake the reader once ``n`` bytes wait (1..255), from the next read on.

        For a driver that knows how much its next complete message needs (call it from
        ``on_data``): the reader thread applies it (tty VMIN) before it waits again.
        """
        if not 1 <= int(n) <= 255:
            raise ValueError(f'{self.name}: min_read must be 1..255 bytes, got {n}')
        self.min_read = int(n)

    def _deliver(self, data: bytes) -> None:
        self.reads += 1
        self.bytes_in += len(data)
        try:
            self._on_data(data)
        except Exception as exc:  # noqa: BLE001 - count, keep reading
            self.callback_errors += 1
            self.last_error = f'on_data failed: {exc!r}'

    def _read_loop(self, port) -> None:
        try:
            fd = port.fileno()
        except (AttributeError, OSError, ValueError):
            fd = None          # loop://, socket://: io.UnsupportedOperation (OSError, ValueError)
        if fd is None:
            self._read_loop_generic(port)
        else:
            self._read_loop_fd(fd)

    def _set_vmin(self, fd: int) -> None:
        want, fresh = self.min_read, self._vmin_applied is None
        self._vmin_applied = want
        if fresh and want <= 1:
            return                        # a fresh port already wakes on every byte
        try:
            attrs = termios.tcgetattr(fd)
            attrs[6][termios.VMIN] = want
            attrs[6][termios.VTIME] = 0   # VTIME 0: poll() waits for VMIN bytes
            termios.tcsetattr(fd, termios.TCSANOW, attrs)
        except (termios.error, OSError):
            pass                          # not a tty: wake on every byte

    def _read_loop_fd(self, fd: int) -> None:
        self._vmin_applied = None         # a fresh port: the tty's own VMIN
        self._set_vmin(fd)
        poller = select.poll()
        poller.register(fd, select.POLLIN | select.POLLERR | select.POLLHUP)
        poller.register(self._wake_r, select.POLLIN)
        while not self._stop.is_set():
            try:
                events = poller.poll(POLL_TIMEOUT_MS)
            except InterruptedError:
                continue
            if not events:
                continue
            data = None
            for efd, _ in events:
                if efd != fd:
                    continue
                try:
                    data = os.read(fd, _READ_SIZE)
                except BlockingIOError:
                    data = None
                except OSError as exc:
                    if not self._stop.is_set():
                        self.last_error = f'read failed: {exc}'
                    return
                if data == b'':
                    # readable but no data: the device went away (pyserial says the same)
                    if not self._stop.is_set():
                        self.last_error = 'read failed: device disconnected or gone'
                    return
            if data:
                self._deliver(data)
                if self.min_read != self._vmin_applied:
                    self._set_vmin(fd)

    def _read_loop_generic(self, port) -> None:
        while not self._stop.is_set():
            try:
                waiting = port.in_waiting
                data = port.read(waiting if waiting > 0 else 1)
            except (serial.SerialException, OSError, TypeError, ValueError,
                    AttributeError) as exc:
                # AttributeError/TypeError: pyserial after a concurrent close().
                if not self._stop.is_set():
                    self.last_error = f'read failed: {exc}'
                return
            if data:
                self._deliver(bytes(data))
