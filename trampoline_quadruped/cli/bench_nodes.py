"""
The nodes of ``trampoline bench``: a 200 Hz source, a latency sink, the baseline relays.

The baseline is a bare rclpy relay graph with the controller graph's topology.

Plain rclpy, the way a user would write it: typed messages built per tick, one callback
per message. The baseline is what rclpy itself costs for this topology on this machine;
``trampoline bench`` puts the real controller graph next to it.

``python -m trampoline_quadruped.cli.bench_nodes relay NAME`` (or ``mux``) runs one
baseline node in its own process (the separate-processes layout).
"""
import sys
import time
from typing import Dict, List

from geometry_msgs.msg import Point32, PolygonStamped
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import Imu, JointState

from ..core.legs import LEGS
from ..ros.qos import FOOT_CONTACTS, FOOT_POSITIONS, IMU, RELIABLE, SENSOR

#: baseline topics (a namespace of their own)
B_IMU = '/bench/imu'
B_CONTACTS = '/bench/contacts'
B_OUT = '/bench/out'
RELAYS = ('gait', 'balance', 'motion')
RATE_HZ = 200.0
#: the contact pattern the source plays (s): 0.1 s stance, 0.25 s flight, like Table 1
STANCE_S, PERIOD_S = 0.10, 0.35


def _relay_topic(name: str) -> str:
    return f'/bench/{name}'


def _now_stamp(msg) -> int:
    ns = time.time_ns()
    msg.header.stamp.sec, msg.header.stamp.nanosec = ns // 1_000_000_000, ns % 1_000_000_000
    return ns


class Source(Node):
    """Publishes contacts then an IMU sample (same wall-clock stamp) at ``RATE_HZ``."""

    def __init__(self, imu_topic: str = IMU, contacts_topic: str = FOOT_CONTACTS, **kwargs):
        super().__init__('bench_source', **kwargs)
        self.pub_imu = self.create_publisher(Imu, imu_topic, SENSOR)
        self.pub_contacts = self.create_publisher(JointState, contacts_topic, SENSOR)
        self.sent: Dict[int, int] = {}          # stamp ns -> publish time ns
        self.active = False
        self._t0 = time.monotonic()
        self.create_timer(1.0 / RATE_HZ, self._tick, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _tick(self) -> None:
        phase = (time.monotonic() - self._t0) % PERIOD_S
        down = 1.0 if phase < STANCE_S else 0.0
        c = JointState()
        c.name = list(LEGS)
        c.position = [down] * 4
        m = Imu()
        m.header.frame_id = 'imu_link'
        m.orientation.w = 1.0
        m.linear_acceleration.z = 9.81
        ns = _now_stamp(m)
        c.header.stamp = m.header.stamp
        self.pub_contacts.publish(c)
        self.pub_imu.publish(m)
        if self.active:
            self.sent[ns] = ns


class Sink(Node):
    """Latency from the stamp (the source's wall clock) to arrival, per received stamp."""

    def __init__(self, topic: str = FOOT_POSITIONS, **kwargs):
        super().__init__('bench_sink', **kwargs)
        self.latency_ns: Dict[int, int] = {}
        self.active = False
        self.create_subscription(PolygonStamped, topic, self._on_msg, RELIABLE)

    def _on_msg(self, msg: PolygonStamped) -> None:
        now = time.time_ns()
        if self.active:
            stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
            self.latency_ns.setdefault(stamp, now - stamp)


class Relay(Node):
    """A generator's shape: IMU + contacts in, one PolygonStamped per IMU sample out."""

    def __init__(self, name: str, **kwargs):
        super().__init__(f'bench_relay_{name}', **kwargs)
        self.contacts: List[float] = [0.0] * 4
        self.pub = self.create_publisher(PolygonStamped, _relay_topic(name), RELIABLE)
        self.create_subscription(JointState, B_CONTACTS, self._on_contacts, SENSOR)
        self.create_subscription(Imu, B_IMU, self._on_imu, SENSOR)

    def _on_contacts(self, msg: JointState) -> None:
        self.contacts = list(msg.position)

    def _on_imu(self, msg: Imu) -> None:
        out = PolygonStamped()
        out.header.stamp = msg.header.stamp
        out.header.frame_id = 'base_link'
        z = -0.1875 + 0.01 * self.contacts[0]
        out.polygon.points = [Point32(x=0.2, y=0.1, z=z) for _ in range(4)]
        self.pub.publish(out)


class MuxRelay(Node):
    """The mux's shape: publishes once the three relays' outputs of an IMU stamp are in."""

    def __init__(self, **kwargs):
        super().__init__('bench_mux', **kwargs)
        self._got: Dict[int, int] = {}
        self.last_imu_ns = 0
        self.pub = self.create_publisher(PolygonStamped, B_OUT, RELIABLE)
        for name in RELAYS:
            self.create_subscription(PolygonStamped, _relay_topic(name), self._on_input,
                                     RELIABLE)
        self.create_subscription(Imu, B_IMU, self._on_imu, SENSOR)

    def _on_imu(self, msg: Imu) -> None:
        self.last_imu_ns = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec

    def _on_input(self, msg: PolygonStamped) -> None:
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        n = self._got.get(stamp, 0) + 1
        if n < len(RELAYS):
            self._got[stamp] = n
            return
        self._got.pop(stamp, None)
        for old in [s for s in self._got if s < stamp]:
            del self._got[old]
        out = PolygonStamped()
        out.header.stamp = msg.header.stamp
        out.header.frame_id = 'base_link'
        out.polygon.points = [Point32(x=p.x, y=p.y, z=p.z) for p in msg.polygon.points]
        self.pub.publish(out)


def baseline_nodes(context) -> List[Node]:
    """Build the four relays of the baseline graph (without source and sink)."""
    return [Relay(n, context=context) for n in RELAYS] + [MuxRelay(context=context)]


def main(argv=None) -> int:
    """Run one baseline node in this process until SIGINT/SIGTERM."""
    from ..ros.spin import run_node
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ['relay'] and len(argv) >= 2 and argv[1] in RELAYS:
        name = argv[1]
        return run_node(lambda: Relay(name))
    if argv[:1] == ['mux']:
        return run_node(MuxRelay)
    print('usage: python -m trampoline_quadruped.cli.bench_nodes relay gait|balance|motion'
          ' | mux', file=sys.stderr)
    return 2


if __name__ == '__main__':
    sys.exit(main())
