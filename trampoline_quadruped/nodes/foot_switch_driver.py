"""foot_switch_driver: foot-switch board on serial -> /foot_contacts (sensor_msgs/JointState)."""
import threading
import time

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


class FootSwitchDriver(Node):
    """
    Foot-switch driver.

    Frames are debounced on the board's clock (sequence number / ``board_rate``), so USB
    batching does not shorten the debounce. A debounced change is published at once from
    the reader thread; a steady-clock timer republishes the state at ``publish_rate``
    while frames keep coming.
    """

    def __init__(self, **kwargs):
        super().__init__(NAME, **kwargs)
        self.params = ParamBinding(self, NAME, self._on_params)
        p = self.params.values
        self._lock = threading.Lock()
        self.parser = fsp.Parser()
        self.debouncer = fsp.Debouncer(p['debounce'])
        self._board_ns = 0
        self._last_seq = None
        self._last_frame_mono = None
        self.published = 0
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
        with self._lock:
            self.parser.reset()
            self._last_seq = None

    def _on_data(self, data: bytes) -> None:
        period_ns = int(1e9 / self.params.values['board_rate'])
        changed = False
        with self._lock:
            frames = self.parser.feed(data)
            for f in frames:
                if self._last_seq is not None:
                    self._board_ns += ((f.seq - self._last_seq) % 256 or 1) * period_ns
                self._last_seq = f.seq
                changed |= self.debouncer.update(f.pressed, self._board_ns)
            if frames:
                self._last_frame_mono = time.monotonic()
            state = self.debouncer.state.copy()
        if changed:
            self._publish(state)

    def _fresh(self) -> bool:
        last = self._last_frame_mono
        return last is not None and time.monotonic() - last <= self.params.values['stale_timeout']

    def _periodic(self) -> None:
        if self._fresh():
            with self._lock:
                state = self.debouncer.state.copy()
            self._publish(state)

    def _publish(self, state) -> None:
        sec, nsec = cdr.split_ns(self.get_clock().now().nanoseconds)
        self.pub.publish(self._encoder.encode(sec, nsec, [1.0 if c else 0.0 for c in state]))
        self.published += 1

    def _status(self):
        values = dict(self.transport.status())
        values.update(self.parser.stats())
        values.update({'published': self.published, 'debounced_changes': self.debouncer.changes,
                       'contacts': ''.join('1' if s else '0' for s in self.debouncer.state)})
        if not self.transport.connected:
            return ERROR, f'port down: {self.transport.last_error or "connecting"}', values
        if not self._fresh():
            return ERROR, 'no frames from the foot-switch board', values
        return OK, 'streaming', values

    def close(self) -> None:
        """Stop the reader thread and close the port."""
        self.transport.close()


def main(args=None):
    return run_node(FootSwitchDriver, args)


if __name__ == '__main__':
    import sys
    sys.exit(main())
