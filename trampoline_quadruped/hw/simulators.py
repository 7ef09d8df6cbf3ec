"""
Device simulators on a pseudo-terminal, for tests and demos without hardware.

Each simulator owns a pty (``pty.openpty``) and exposes a stable path (a symlink in a
temporary directory, like a udev ``/dev/serial/by-id`` link) that a driver opens as its
port. :meth:`PtyDevice.unplug` closes the pty and removes the link (the driver sees the
device vanish); :meth:`PtyDevice.replug` makes a new pty behind the same path.

- :class:`ImuSimulator`: WitMotion frames 0x51 0x52 0x53 0x59 at 200 Hz; obeys rate
  commands.
- :class:`FootSwitchSimulator`: the foot-switch board, 1 kHz frames, optional bounce.
- :class:`ServoBusSimulator`: 12 servos (Dynamixel 2.0 or Feetech STS) answering ping,
  read, write, Sync Read and Sync Write, with rate-limited motion and fault injection.
"""
import os
import pty
import select
import shutil
import tempfile
import threading
import time
import tty
from typing import Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np

from . import foot_switch_protocol as fsp
from . import witmotion
from .servo_bus import control_table, ServoState
from .threads import name_os_thread


class PtyDevice:
    """
    A device on a pty with a stable path; subclasses implement ``on_rx`` and ``on_tick``.

    :param name: file name of the link inside a fresh temporary directory.
    :param tick_hz: rate of ``on_tick(t_s)`` calls (0 = none).
    """

    #: tick gaps longer than this are kept in :attr:`tick_gaps` (a fifth of the mux's 30 ms
    #: ``stale_timeout`` below it)
    GAP_REPORT_S = 0.02
    MAX_GAPS_KEPT = 1000

    def __init__(self, name: str = 'dev', tick_hz: float = 0.0):
        self._dir = tempfile.mkdtemp(prefix='trampoline_sim_')
        self.path = os.path.join(self._dir, name)
        self._tick_period = 1.0 / tick_hz if tick_hz > 0 else 0.0
        self._lock = threading.Lock()
        self._master: Optional[int] = None
        self._slave: Optional[int] = None
        self._stop = threading.Event()
        self._thread: Optional[threading.Thread] = None
        self.bytes_written = 0
        self.bytes_dropped = 0
        self.plugged = False
        #: the longest time [s] between two ``on_tick`` calls (this simulator's own stall:
        #: a device thread that waited for a core or the GIL sends nothing meanwhile)
        self.max_tick_gap_s = 0.0
        #: (monotonic ns at the end, gap s) of each gap over :attr:`GAP_REPORT_S` (bounded)
        self.tick_gaps: List[Tuple[int, float]] = []
        self._last_tick: Optional[float] = None
        #: (monotonic s due, bytes, called once written or None): writes spread in time
        self._paced: List[Tuple[float, bytes, Optional[Callable[[], None]]]] = []

    # -- pty lifecycle ----------------------------------------------------------------------
    def start(self) -> 'PtyDevice':
        self.replug()
        name = f'sim-{os.path.basename(self.path)}'
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()
        return self

    def replug(self) -> None:
        """(Re)create the pty behind :attr:`path`."""
        with self._lock:
            if self.plugged:
                return
            master, slave = pty.openpty()
            tty.setraw(slave)
            os.set_blocking(master, False)
            tmp = self.path + '.new'
            if os.path.lexists(tmp):
                os.remove(tmp)
            os.symlink(os.ttyname(slave), tmp)
            os.replace(tmp, self.path)
            self._master, self._slave = master, slave
            self.plugged = True
        self.on_plug()

    def unplug(self) -> None:
        """Close the pty and remove the link: the port vanishes under the driver."""
        with self._lock:
            if not self.plugged:
                return
            self.plugged = False
            for fd in (self._master, self._slave):
                try:
                    os.close(fd)
                except OSError:
                    pass
            self._master = self._slave = None
            self._last_tick = None   # no ticks while unplugged: not a stall
            self._paced.clear()
            if os.path.lexists(self.path):
                os.remove(self.path)

    def close(self) -> None:
        """Stop the thread, close the pty, remove the temporary directory."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(1.0)
        self.unplug()
        shutil.rmtree(self._dir, ignore_errors=True)

    def write(self, data: bytes) -> None:
        """Send bytes to the driver; dropped (counted) when nobody reads or unplugged."""
        with self._lock:
            fd = self._master
            if fd is None:
                self.bytes_dropped += len(data)
                return
            try:
                n = os.write(fd, data)
            except (BlockingIOError, OSError):
                n = 0
        self.bytes_written += n
        self.bytes_dropped += len(data) - n

    def _note_tick(self, now: float) -> None:
        last, self._last_tick = self._last_tick, now
        if last is None:
            return
        gap = now - last
        if gap > self.max_tick_gap_s:
            self.max_tick_gap_s = gap
        if gap > self.GAP_REPORT_S and len(self.tick_gaps) < self.MAX_GAPS_KEPT:
            self.tick_gaps.append((int(now * 1e9), gap))

    def timing(self) -> Dict[str, object]:
        """Report this simulator's own timing: its longest tick gap, the gaps over 20 ms."""
        return {'tick_hz': 1.0 / self._tick_period if self._tick_period else 0.0,
                'max_tick_gap_ms': round(self.max_tick_gap_s * 1e3, 2),
                'gaps_over_ms': self.GAP_REPORT_S * 1e3,
                'gaps': [(t, round(g * 1e3, 2)) for t, g in self.tick_gaps]}

    # -- hooks ----------------------------------------------------------------------------
    def on_plug(self) -> None:
        """Run after each (re)plug."""

    def on_rx(self, data: bytes) -> None:
        """Bytes the driver wrote."""

    def on_tick(self, t: float) -> None:
        """Periodic work at ``tick_hz`` (monotonic time ``t`` in s)."""

    def write_paced(self, chunks: Sequence[bytes], spacing_s: float,
                    done: Optional[Callable[[], None]] = None) -> None:
        """
        Write ``chunks`` one after another, ``spacing_s`` apart (the first now).

        As a UART delivers a burst of frames; ``done()`` after the last one (from this
        thread).
        """
        now = time.monotonic()
        last = len(chunks) - 1
        for k, chunk in enumerate(chunks):
            self._paced.append((now + k * spacing_s, chunk, done if k == last else None))
        self._flush_paced(now)

    def _flush_paced(self, now: float) -> None:
        while self._paced and self._paced[0][0] <= now:
            _, chunk, done = self._paced.pop(0)
            self.write(chunk)
            if done is not None:
                done()

    def _run(self) -> None:
        name_os_thread()
        next_tick = time.monotonic()
        while not self._stop.is_set():
            fd = self._master
            timeout = 0.01
            if self._tick_period:
                timeout = max(0.0, min(timeout, next_tick - time.monotonic()))
            if self._paced:
                timeout = max(0.0, min(timeout, self._paced[0][0] - time.monotonic()))
            if fd is None:
                time.sleep(timeout or 0.001)
            else:
                try:
                    ready, _, _ = select.select([fd], [], [], timeout)
                except (OSError, ValueError):
                    ready = []
                if ready:
                    try:
                        data = os.read(fd, 4096)
                    except (BlockingIOError, OSError):
                        data = b''
                    if data:
                        self.on_rx(data)
            if self._paced:
                self._flush_paced(time.monotonic())
            if self._tick_period:
                now = time.monotonic()
                if now >= next_tick:
                    if self.plugged:
                        self._note_tick(now)
                        self.on_tick(now)
                    next_tick += self._tick_period
                    if next_tick < now - 0.1:  # fell far behind (suspended): skip ahead
                        next_tick = now + self._tick_period


class ImuSimulator(PtyDevice):
    """
    WitMotion IMU streaming bursts 0x51 0x52 0x53 0x59 at ``rate_hz``.

    Set :attr:`quat` (x, y, z, w), :attr:`gyro` (rad/s), :attr:`accel` (m/s^2), all in
    the sensor frame; :attr:`baud` > 0 writes each burst frame by frame at that UART
    speed, as a real serial line delivers it. :attr:`sent` keeps (monotonic ns when its
    last byte was written, sample index) of the last bursts;
    :attr:`commands` the (register, value) config commands received. Faults:
    :attr:`silent` (no bursts, port still open: a stalled sensor) and :attr:`corrupt_rate`
    (each byte sent is replaced by a random one with this probability, seeded by
    :attr:`corrupt_seed`; :attr:`bytes_corrupted` counts them).
    """

    def __init__(self, rate_hz: float = 200.0, name: str = 'imu'):
        super().__init__(name, tick_hz=rate_hz)
        self.quat = np.array([0.0, 0.0, 0.0, 1.0])
        self.gyro = np.zeros(3)
        self.accel = np.array([0.0, 0.0, witmotion.G])
        self.garbage_every = 0  # insert a garbage byte every N bursts (0 = never)
        self.counter_in_gyro_z = False  # raw gyro z = sample index (latency benchmarks)
        self.silent = False
        #: the UART's speed [bit/s]: a burst is written frame by frame at this pace
        #: (0 = the whole burst in one write)
        self.baud = 0.0
        self.corrupt_rate = 0.0
        self.corrupt_seed = 0
        self.bytes_corrupted = 0
        self._rng: Optional[np.random.Generator] = None
        self.samples = 0
        self.sent: List[Tuple[int, int]] = []
        self.commands: List[Tuple[int, int]] = []
        self._cmd = witmotion.CommandParser()

    def on_rx(self, data: bytes) -> None:
        for reg, value in self._cmd.feed(data):
            self.commands.append((reg, value))
            if reg == 0x03:
                rate = {v: k for k, v in witmotion.RATE_CODES.items()}.get(value)
                if rate:
                    self._tick_period = 1.0 / rate

    def burst(self) -> bytes:
        a = self.accel / (16.0 * witmotion.G) * 32768.0
        g = np.degrees(self.gyro) / 2000.0 * 32768.0
        if self.counter_in_gyro_z:
            g[2] = self.samples % 32768
        from ..core.attitude import quat_to_rpy
        rpy = np.degrees(quat_to_rpy(self.quat)) / 180.0 * 32768.0
        x, y, z, w = self.quat
        q = np.array([w, x, y, z]) * 32767.0
        return (witmotion.encode_frame(witmotion.ACC, [*a, 2500])
                + witmotion.encode_frame(witmotion.GYRO, [*g, 500])
                + witmotion.encode_frame(witmotion.ANGLE, [*rpy, 0])
                + witmotion.encode_frame(witmotion.QUAT, q))

    def corrupt(self, data: bytes) -> bytes:
        """Replace each byte with a random other value with probability corrupt_rate."""
        if self._rng is None:
            self._rng = np.random.default_rng(self.corrupt_seed)
        hit = np.flatnonzero(self._rng.random(len(data)) < self.corrupt_rate)
        if not hit.size:
            return data
        buf = bytearray(data)
        for i in hit:
            buf[i] = (buf[i] + int(self._rng.integers(1, 256))) & 0xFF
        self.bytes_corrupted += int(hit.size)
        return bytes(buf)

    def on_tick(self, t: float) -> None:
        if self.silent:
            return
        data = self.burst()
        if self.garbage_every and self.samples % self.garbage_every == 0:
            data = b'\x55\x13' + data
        if self.corrupt_rate > 0.0:
            data = self.corrupt(data)
        index = self.samples
        self.samples += 1
        if self.baud > 0:
            # frame by frame at the UART's pace (10 bits a byte): a 115200 baud burst of
            # four frames takes 3.8 ms on the wire, and a reader sees it in pieces
            frames = [data[i:i + witmotion.FRAME_LEN]
                      for i in range(0, len(data), witmotion.FRAME_LEN)]
            self.write_paced(frames, witmotion.FRAME_LEN * 10.0 / self.baud,
                             lambda: self._note_sent(index))
        else:
            self.write(data)
            self._note_sent(index)

    def _note_sent(self, index: int) -> None:
        # when the burst's last byte went out (the sample is complete from then on)
        self.sent.append((time.monotonic_ns(), index))
        if len(self.sent) > 5000:
            del self.sent[:1000]


class FootSwitchSimulator(PtyDevice):
    """
    The foot-switch board: one 5-byte frame per tick at ``rate_hz``.

    :attr:`pressed` bool (4,) is the true switch state; :meth:`bounce` makes a switch
    chatter for a while before settling. Faults: :attr:`frozen` (a stuck board: its last
    good frame is sent again every tick, counter and switches unchanged; with
    :attr:`freeze_ring` = n > 1 it cycles through its last n frames, like a DMA ring),
    :attr:`silent` (no frames, port still open), :meth:`lose` (skip frames: a counter
    jump), and :attr:`corrupt_every` (a bad CRC every N frames).
    """

    def __init__(self, rate_hz: float = 1000.0, name: str = 'feet'):
        super().__init__(name, tick_hz=rate_hz)
        self.pressed = np.zeros(4, dtype=bool)
        self.seq = 0
        self._bounce: Dict[int, float] = {}
        self.corrupt_every = 0
        self.frozen = False
        self.freeze_ring = 1
        self.silent = False
        self._skip = 0
        self._recent: List[bytes] = []   # the last good frames, oldest first
        self._replay = 0
        self.frames_sent = 0

    def bounce(self, leg: int, duration_s: float) -> None:
        """Leg ``leg`` reads random values for ``duration_s`` before :attr:`pressed`."""
        self._bounce[leg] = time.monotonic() + duration_s

    def lose(self, n: int) -> None:
        """Drop the next ``n`` frames (their counter values are used up: a jump of ``n``)."""
        self._skip += int(n)

    def on_tick(self, t: float) -> None:
        if self.silent:
            return
        if self.frozen and self._recent:
            ring = self._recent[-max(1, min(self.freeze_ring, len(self._recent))):]
            self.write(ring[self._replay % len(ring)])
            self._replay += 1
            self.frames_sent += 1
            return
        self._replay = 0
        raw = self.pressed.copy()
        for leg, until in list(self._bounce.items()):
            if t < until:
                raw[leg] = bool(self.seq & 1)  # chatter every frame
            else:
                del self._bounce[leg]
        seq, self.seq = self.seq, (self.seq + 1) & 0xFF
        frame = fsp.encode(seq, raw)
        if self._skip > 0:
            self._skip -= 1
            return
        if self.corrupt_every and seq % self.corrupt_every == 0:
            frame = frame[:-1] + bytes([frame[-1] ^ 0xFF])
        else:
            self._recent = self._recent[-15:] + [frame]
        self.write(frame)
        self.frames_sent += 1


class ServoBusSimulator(PtyDevice):
    """
    A bus of servos answering like real ones (no electrical timing).

    :param ids: servo ids on the bus.
    :param protocol: ``'dynamixel2'`` or ``'feetech_sts'``.
    :param max_speed_ticks: position slew limit in ticks/s while torque is on.
    Records :attr:`goal_writes` (monotonic ns, {id: goal ticks}) of every Sync Write of
    goal positions, :attr:`sync_reads`, :attr:`torque` {id: bool}. :attr:`echo` True makes
    it a half-duplex adapter without echo cancellation: every byte the host writes comes
    back on RX, before the servos' answers.
    """

    def __init__(self, ids: Sequence[int] = tuple(range(1, 13)), protocol: str = 'dynamixel2',
                 name: str = 'servos', max_speed_ticks: float = 4000.0, model: int = 1060):
        super().__init__(name, tick_hz=500.0)
        self.table = control_table(protocol)
        self.codec = self.table.codec
        self.parser = self.codec.Parser()
        self.max_speed = max_speed_ticks
        self.regs: Dict[int, bytearray] = {}
        for sid in ids:
            self._add(sid, model)
        self.goal_writes: List[Tuple[int, Dict[int, int]]] = []
        self.sync_reads = 0
        self.instructions = 0
        self.mute: set = set()  # ids that do not answer
        self.hw_error: Dict[int, int] = {}
        self.echo = False
        self.echoed_bytes = 0
        self.on_goal: Optional[Callable[[int, Dict[int, int]], None]] = None
        self._last_t = None
        self._lk = threading.RLock()

    def _add(self, sid: int, model: int) -> None:
        r = bytearray(256)
        r[self.table.model_addr:self.table.model_addr + 2] = model.to_bytes(2, 'little')
        r[self.table.id_addr] = sid
        r[self.table.return_delay_addr] = 250
        self.regs[sid] = r
        self._set_present(sid, 2048)
        r[self.table.goal_addr:self.table.goal_addr + self.table.goal_size] = \
            self.table.encode_goal(2048)

    def _state(self, sid: int) -> ServoState:
        t = self.table
        block = self.regs[sid][t.present_addr:t.present_addr + t.present_size]
        return t.decode_present(bytes(block))

    def _set_present(self, sid: int, pos: float, vel: float = 0.0) -> None:
        t = self.table
        s = ServoState(int(round(pos)), vel, 0.05, 12.0, 35.0)
        self.regs[sid][t.present_addr:t.present_addr + t.present_size] = t.encode_present(s)

    def position(self, sid: int) -> int:
        """Present position of ``sid`` in ticks."""
        with self._lk:
            return self._state(sid).position

    def goal(self, sid: int) -> int:
        t = self.table
        raw = bytes(self.regs[sid][t.goal_addr:t.goal_addr + t.goal_size])
        return int.from_bytes(raw, 'little', signed=t.goal_size == 4)

    @property
    def torque(self) -> Dict[int, bool]:
        with self._lk:
            return {sid: bool(r[self.table.torque_addr]) for sid, r in self.regs.items()}

    def on_tick(self, t: float) -> None:
        with self._lk:
            dt = 0.0 if self._last_t is None else t - self._last_t
            self._last_t = t
            lim = self.max_speed * dt
            torque = self.table.torque_addr
            for sid, r in self.regs.items():
                if not r[torque]:
                    continue
                pos = self._state(sid).position
                err = self.goal(sid) - pos
                # plain min/max: numpy's clip on one number was most of this 500 Hz loop
                step = float(min(max(err, -lim), lim))
                self._set_present(sid, pos + step, step / dt if dt > 0 else 0.0)

    def _status(self, sid: int, params: bytes = b'') -> None:
        if sid in self.mute:
            return
        err = 0
        if sid in self.hw_error:
            # Dynamixel: the alert bit (the code is in Hardware Error Status); Feetech STS:
            # the fault bits themselves are the status byte.
            err = self.hw_error[sid] if self.table.name == 'feetech_sts' \
                else self.table.hw_error_mask
        self.write(self.codec.encode_status(sid, err, params))

    def _write_regs(self, sid: int, addr: int, data: bytes) -> None:
        r = self.regs.get(sid)
        if r is None or addr + len(data) > 256:
            return
        if addr == self.table.torque_addr and sid in self.hw_error and data[:1] != b'\x00':
            return  # a faulted servo refuses torque until rebooted
        r[addr:addr + len(data)] = data
        if addr == self.table.id_addr and len(data) == 1 and data[0] != sid:
            self.regs[data[0]] = self.regs.pop(sid)

    def on_rx(self, data: bytes) -> None:
        if self.echo:  # TX and RX on one wire: the host hears itself first
            self.write(data)
            self.echoed_bytes += len(data)
        for p in self.parser.feed(data):
            with self._lk:
                self._handle(p)

    def _handle(self, p) -> None:
        c = self.codec
        if getattr(p, 'instruction', None) is None:
            return
        self.instructions += 1
        inst, sid = p.instruction, p.servo_id
        try:
            if inst == c.PING and sid in self.regs:
                model = bytes(self.regs[sid][self.table.model_addr:self.table.model_addr + 2])
                self._status(sid, model + b'\x2e' if self.table.name == 'dynamixel2' else b'')
            elif inst == c.READ and sid in self.regs:
                if self.table.name == 'dynamixel2':
                    addr, size = int.from_bytes(p.params[0:2], 'little'), \
                        int.from_bytes(p.params[2:4], 'little')
                else:
                    addr, size = p.params[0], p.params[1]
                self._status(sid, bytes(self.regs[sid][addr:addr + size]))
            elif inst == c.WRITE and (sid in self.regs or sid == c.BROADCAST_ID):
                na = 2 if self.table.name == 'dynamixel2' else 1
                addr = int.from_bytes(p.params[:na], 'little')
                targets = list(self.regs) if sid == c.BROADCAST_ID else [sid]
                for t in targets:
                    self._write_regs(t, addr, p.params[na:])
                if sid != c.BROADCAST_ID:
                    self._status(sid if sid in self.regs else p.params[na])
            elif inst == c.SYNC_WRITE:
                addr, size, blocks = c.decode_sync_write_params(p.params)
                for t, blk in blocks.items():
                    self._write_regs(t, addr, blk)
                if addr == self.table.goal_addr and size == self.table.goal_size:
                    goals = {t: int.from_bytes(b, 'little', signed=size == 4)
                             for t, b in blocks.items()}
                    self.goal_writes.append((time.monotonic_ns(), goals))
                    if len(self.goal_writes) > 20000:
                        del self.goal_writes[:5000]
                    if self.on_goal is not None:
                        self.on_goal(time.monotonic_ns(), goals)
            elif inst == c.SYNC_READ:
                addr, size, ids = c.decode_sync_read_params(p.params)
                self.sync_reads += 1
                for t in ids:
                    if t in self.regs:
                        self._status(t, bytes(self.regs[t][addr:addr + size]))
            elif self.table.name == 'dynamixel2' and inst == 0x08 and sid in self.regs:
                self.hw_error.pop(sid, None)  # reboot clears the fault
                self.regs[sid][self.table.torque_addr] = 0
                self._status(sid)
        except (ValueError, IndexError):
            pass  # a malformed instruction: a real servo ignores it too

    def fault(self, sid: int, code: int = 0x04) -> None:
        """
        Inject a hardware error: torque off, reported in every status of ``sid``.

        :param code: Dynamixel Hardware Error Status bits (0x04 overheating; statuses carry
            the alert bit), or the Feetech STS status bits (0x04 overheat, 0x08
            overcurrent, ...; sent as the status byte).
        """
        with self._lk:
            self.hw_error[sid] = code
            self.regs[sid][self.table.torque_addr] = 0
            if self.table.hw_error_addr is not None:
                self.regs[sid][self.table.hw_error_addr] = code


def write_ports_yaml(path, imu: 'ImuSimulator', feet: 'FootSwitchSimulator',
                     bus: 'ServoBusSimulator') -> None:
    """Write a ROS params file pointing the three drivers at these simulated devices."""
    with open(path, 'w') as f:
        f.write(f'imu_driver:\n  ros__parameters: {{port: "{imu.path}", '
                'configure_device: false}\n'
                f'foot_switch_driver:\n  ros__parameters: {{port: "{feet.path}"}}\n'
                f'servo_bus_driver:\n  ros__parameters: {{port: "{bus.path}"}}\n')


def read_ports_yaml(path) -> Dict[str, str]:
    """
    Read the device paths of a :func:`write_ports_yaml` file: ``imu``, ``feet``, ``servos``.

    :raises ValueError: naming the driver whose port is missing.
    """
    import yaml
    with open(path) as f:
        doc = yaml.safe_load(f) or {}
    try:
        return {dev: doc[node]['ros__parameters']['port'] for dev, node in
                (('imu', 'imu_driver'), ('feet', 'foot_switch_driver'),
                 ('servos', 'servo_bus_driver'))}
    except (KeyError, TypeError) as exc:
        raise ValueError(f'{path}: no port for {exc} (a simulators --ports-yaml file?)') \
            from None


def control(devices: Dict[str, PtyDevice], line: str) -> str:
    """
    Apply one fault command to the simulated devices; the answer line.

    ``<device> <attribute> <value>`` sets an attribute (``feet frozen 1``, ``imu silent 1``,
    ``imu corrupt_rate 0.1``, ``feet pressed 1 1 0 0``), ``<device> <method> [int ...]``
    calls one (``bus unplug``, ``bus replug``, ``bus fault 5 4``), ``? <device>
    <attribute>`` reads one (``? imu samples``, ``? bus torque``). Answers ``ok [value]``
    or ``error <why>``.
    """
    words = line.split()
    try:
        if not words:
            return 'error empty command'
        if words[0] == '?':
            value = getattr(devices[words[1]], words[2])
            if callable(value):
                value = value()
            if isinstance(value, np.ndarray):
                value = value.tolist()
            return f'ok {value!r}'
        dev = devices[words[0]]
        attr = getattr(dev, words[1])
        if callable(attr):
            result = attr(*[int(w, 0) for w in words[2:]])
            return 'ok' if result is None else f'ok {result!r}'
        if isinstance(attr, np.ndarray):
            attr[:] = [float(w) for w in words[2:]]
        elif isinstance(attr, bool):
            setattr(dev, words[1], words[2] not in ('0', 'false', 'False'))
        else:
            setattr(dev, words[1], type(attr)(float(words[2])) if isinstance(attr, (int, float))
                    else words[2])
        return 'ok'
    except (KeyError, AttributeError, IndexError, ValueError, TypeError) as exc:
        return f'error {exc!r}'


def main(argv=None) -> int:
    """
    Run the three simulated devices until Ctrl-C and write a params file with their ports.

    ``python -m trampoline_quadruped.hw.simulators --ports-yaml /tmp/ports.yaml`` then, in
    another terminal, ``trampoline run --mode hardware --params config/hardware.yaml
    --params /tmp/ports.yaml --params config/hopping.yaml``: the hardware path without
    hardware (the robot stands still; the feet are pressed).
    """
    import argparse
    import signal

    ap = argparse.ArgumentParser(description='simulated IMU, foot-switch board and servo bus '
                                 'on ptys, for the hardware path without hardware')
    ap.add_argument('--ports-yaml', required=True, help='write the driver ports here')
    ap.add_argument('--imu-corrupt', type=float, default=0.0, metavar='P',
                    help='replace each IMU byte by a random one with probability P (faults)')
    ap.add_argument('--feet-corrupt-every', type=int, default=0, metavar='N',
                    help='a bad CRC every N foot-switch frames (faults)')
    ap.add_argument('--imu-baud', type=float, default=115200.0, metavar='B',
                    help='write each IMU burst frame by frame at this UART speed (the '
                    "imu_driver's baud in config/hardware.yaml; 0 = the whole burst at once)")
    ap.add_argument('--protocol', default='dynamixel2', choices=('dynamixel2', 'feetech_sts'),
                    help='servo bus protocol')
    ap.add_argument('--stats-json', metavar='PATH',
                    help="on exit, write each simulator's own timing here (its longest tick "
                    'gap and the gaps over 20 ms, monotonic ns): a stall of the simulator, '
                    'not of the graph, when the two are told apart')
    ap.add_argument('--control', action='store_true',
                    help='read fault commands from stdin, one a line (see control()); stop at '
                    'end of input')
    args = ap.parse_args(argv)
    if not 0.0 <= args.imu_corrupt <= 1.0:
        ap.error('--imu-corrupt must be in 0..1')
    devices = [ImuSimulator(200.0), FootSwitchSimulator(1000.0),
               ServoBusSimulator(protocol=args.protocol)]
    imu, feet, bus = devices
    imu.corrupt_rate = args.imu_corrupt
    if args.imu_baud < 0:
        ap.error('--imu-baud must be >= 0')
    imu.baud = args.imu_baud
    feet.corrupt_every = args.feet_corrupt_every
    for dev in devices:
        dev.start()
    # As the graph does (ros/spin.freeze_startup_objects): a full collection walking every
    # object alive since start-up would stall all three device threads at once.
    import gc
    gc.collect()
    gc.freeze()
    feet.pressed[:] = True
    write_ports_yaml(args.ports_yaml, imu, feet, bus)
    print(f'IMU {imu.path}, feet {feet.path}, servo bus {bus.path}; ports in '
          f'{args.ports_yaml}; Ctrl-C to stop', flush=True)
    stop = threading.Event()
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    if args.control:
        import sys

        def serve():
            for line in sys.stdin:
                print(control({'imu': imu, 'feet': feet, 'bus': bus}, line), flush=True)
            stop.set()
        threading.Thread(target=serve, daemon=True).start()
    stop.wait()
    for dev in devices:
        dev.close()
    if args.stats_json:
        import json
        with open(args.stats_json, 'w') as f:
            json.dump({'imu': imu.timing(), 'feet': feet.timing(), 'bus': bus.timing()}, f)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
