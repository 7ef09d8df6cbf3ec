"""foot_switch_driver: foot-switch board on serial -> /foot_contacts (sensor_msgs/JointState)."""
import threading
import time
from typing import Optional, Tuple

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import JointState

from ..core.legs import LEGS
from ..hw import foot_switch_protocol as fsp
from ..hw.transport import SerialTransport
from ..ros import cdr
from ..ros.diagnostics import Diagnostics, ERROR, OK
from ..ros.params import ParamBinding
from ..ros.qos import FOOT_CONTACTS, SENSOR
from ..ros.spin import run_node

NAME = 'foot_switch_driver'
#: the reader thread republishes the state itself when the timer's last publication is
#: this many publish periods old (the executor that runs the timer is behind)
BACKSTOP_PERIODS = 3.0
STOPPED = 'stopped'
FROZEN = 'frozen'


class FootSwitchDriver(Node):
    """
    Foot-switch driver.

    Frames are debounced on the board's clock (sequence number / ``board_rate``), so USB
    batching does not shorten the debounce. The reader sleeps until the next frame that
    can complete a change (``Debouncer.frames_to_wait``: a debounce's worth of frames
    while none is pending), so it wakes about 200 times a second at 1 kHz and 5 ms, and
    sees every change at the frame it completes, as reading each frame would. A debounced
    change is published at once from the reader thread; a steady-clock timer republishes
    the state at ``publish_rate`` while the board is live. Live means: a frame within
    ``stale_timeout`` and a frame whose sequence counter advanced within
    ``freeze_timeout``. A frame whose counter did not
    advance (the same again, or replayed from just before) carries no new reading: it is
    counted (``repeated_frames``) and dropped, so a frozen board that resends its last
    frame, or cycles through its last few, is told from a still robot. While
    not live nothing is published (the mux's contacts timeout fires), ``/diagnostics``
    is ERROR with the reason (sent at once on the transition), and the next advancing frame
    recovers.

    The timer runs on the executor, which in one busy process can fall tens of ms behind
    (measured: two timer calls in 80 ms, and "/foot_contacts stale" at the mux with the
    board live). So while the board is live, a read with an advancing frame republishes
    the state from the reader thread when the last publication is ``BACKSTOP_PERIODS``
    publish periods old (counted as ``backstop_publishes``). Publishing from the reader
    on every read instead cost CPU and latched more (docs/PERFORMANCE.md).
    """

    def __init__(self, **kwargs):
        super().__init__(NAME, **kwargs)
        self.params = ParamBinding(self, NAME, self._on_params)
        p = self.params.values
        self._lock = threading.Lock()
        self.parser = fsp.Parser()
        self.debouncer = fsp.Debouncer(p['debounce'])
        self._board_ns = 0
        self._last_frame_mono: Optional[float] = None
        #: monotonic time [s] of the last frame whose counter advanced
        self.last_advance_mono: Optional[float] = None
        self._repeats_at_advance = 0
        self._problem_kind: Optional[str] = STOPPED   # nothing received yet
        #: monotonic time [s] of the last /foot_contacts publication
        self.last_publish_mono: Optional[float] = None
        self.published = 0
        #: publications of the reader thread because the timer was late
        self.backstop_publishes = 0
        self.freezes = 0
        self.stops = 0
        #: (``None`` / ``'stopped'`` / ``'frozen'``, monotonic s) of the last state change
        self.last_transition: Tuple[Optional[str], Optional[float]] = (STOPPED, None)
        self.pub = self.create_publisher(JointState, FOOT_CONTACTS, SENSOR)
        self._encoder = cdr.JointStateEncoder(LEGS)
        # Wake the reader once a whole frame is there (not per byte or USB packet).
        self.transport = SerialTransport(p['port'], p['baud'], self._on_data,
                                         on_connect=self._on_connect, name=NAME,
                                         min_read=fsp.FRAME_LEN)
        self._timer = self.create_timer(1.0 / p['publish_rate'], self._periodic,
                                        clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.diagnostics = Diagnostics(self, 'foot switches', self._status,
                                       hardware_id=p['port'])
        self.transport.start()

    def _on_params(self, new) -> None:
        with self._lock:
            state = self.debouncer.state.copy()
            self.debouncer = fsp.Debouncer(new['debounce'], state)

    def _on_connect(self) -> None:
        self.transport.set_min_read(fsp.FRAME_LEN)
        with self._lock:
            self.parser.reset()

    def _on_data(self, data: bytes) -> None:
        period_ns = int(1e9 / self.params.values['board_rate'])
        changed = advanced = False
        now = time.monotonic()
        with self._lock:
            frames = self.parser.feed(data)
            for f in frames:
                if f.repeated:
                    continue  # no new reading: neither the board clock nor the state moves
                if f.advance is not None:
                    self._board_ns += f.advance * period_ns
                changed |= self.debouncer.update(f.bits, self._board_ns)
                advanced = True
                self.last_advance_mono = now
                self._repeats_at_advance = self.parser.repeated_frames
            if frames:
                self._last_frame_mono = now
            state = self.debouncer.state.copy()
            # Sleep until the next frame that can complete a change (a debounce's worth
            # when none is pending), not once a frame: no change is seen later for it.
            want = fsp.read_size(self.debouncer.frames_to_wait(self._board_ns, period_ns),
                                 self.parser.pending)
        if want != self.transport.min_read:
            self.transport.set_min_read(want)
        last = self.last_publish_mono
        backstop = (not changed and advanced and self._problem_kind is None
                    and last is not None
                    and now - last > BACKSTOP_PERIODS / self.params.values['publish_rate'])
        if changed or backstop:
            self.backstop_publishes += backstop
            self.last_publish_mono = now
            self._publish(state)

    def problem(self, now: Optional[float] = None) -> Optional[Tuple[str, str]]:
        """
        Why ``/foot_contacts`` is silent: (``'stopped'`` or ``'frozen'``, reason), or None.

        :param now: monotonic time [s]; default now.
        """
        now = time.monotonic() if now is None else now
        p = self.params.values
        last = self._last_frame_mono
        if last is None:
            return STOPPED, 'no frames from the foot-switch board yet'
        if now - last > p['stale_timeout']:
            return STOPPED, (f'no frames from the foot-switch board for {now - last:.3f} s '
                             f'(> stale_timeout {p["stale_timeout"]:g} s)')
        adv = self.last_advance_mono
        if adv is None or now - adv > p['freeze_timeout']:
            since = now - (adv if adv is not None else last)
            repeats = self.parser.repeated_frames - self._repeats_at_advance
            return FROZEN, (f'foot-switch board frozen: sequence counter not past '
                            f'{self.parser.last_seq} for {since:.3f} s (> freeze_timeout '
                            f'{p["freeze_timeout"]:g} s, {repeats} repeated frames)')
        return None

    def _periodic(self) -> None:
        now = time.monotonic()
        problem = self.problem(now)
        kind = problem[0] if problem else None
        if kind != self._problem_kind:
            self._transition(kind, problem, now)
        if problem is None:
            with self._lock:
                state = self.debouncer.state.copy()
            self.last_publish_mono = now
            self._publish(state)

    def _publish(self, state) -> None:
        sec, nsec = cdr.split_ns(self.get_clock().now().nanoseconds)
        self.pub.publish(self._encoder.encode(sec, nsec, [1.0 if c else 0.0 for c in state]))
        self.published += 1

    def _status(self):
        values = dict(self.transport.status())
        values.update(self.parser.stats())
        now = time.monotonic()
        adv = self.last_advance_mono
        values.update({'published': self.published,
                       'backstop_publishes': self.backstop_publishes,
                       'debounced_changes': self.debouncer.changes,
                       'contacts': ''.join('1' if s else '0' for s in self.debouncer.state),
                       'last_seq': self.parser.last_seq, 'freezes': self.freezes,
                       'stops': self.stops,
                       'since_advance_ms': -1.0 if adv is None else (now - adv) * 1e3})
        if not self.transport.connected:
            return ERROR, f'port down: {self.transport.last_error or "connecting"}', values
        problem = self.problem(now)
        if problem is not None:
            return ERROR, problem[1], values
        return OK, 'streaming', values

    def _transition(self, kind: Optional[str], problem, now: float) -> None:
        was, self._problem_kind = self._problem_kind, kind
        self.last_transition = (kind, now)
        log = self.get_logger()
        if kind is None:
            log.info(f'foot-switch board live (was {was}); publishing /foot_contacts')
        else:
            if kind == FROZEN:
                self.freezes += 1
            else:
                self.stops += 1
            log.error(f'{problem[1]}: /foot_contacts stopped')
        # Report the transition at once, not at the next 1 s diagnostics period.
        self.diagnostics.publish()

    def close(self) -> None:
        """Stop the reader thread and close the port."""
        self.transport.close()


def main(args=None):
    return run_node(FootSwitchDriver, args)


if __name__ == '__main__':
    import sys
    sys.exit(main())
