"""
``/diagnostics`` publishing without diagnostic_updater (not on PyPI).

Each node owns one :class:`Diagnostics`; it calls a status function once a second (on the
steady clock, so a stopped ``/clock`` still gets reported) and publishes one
``DiagnosticStatus`` named ``<node name>: <task>`` with OK / WARN / ERROR, a message and
key/value counters. :func:`publish_final` sends one more at the end of a run, so a bag
or a summary has every node's last counters even when the run was shorter than a second.
"""
from typing import Callable, Dict, Iterable, Tuple

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from .qos import DIAGNOSTICS, RELIABLE

# Levels as ints (the message constants are 1-byte ``bytes``).
OK = 0
WARN = 1
ERROR = 2
STALE = 3

#: status function -> (level, message, {key: value})
StatusFn = Callable[[], Tuple[int, str, Dict[str, object]]]


class Diagnostics:
    """Publish a node's status on /diagnostics at ``period_s`` (steady clock)."""

    def __init__(self, node: Node, task: str, status_fn: StatusFn, period_s: float = 1.0,
                 hardware_id: str = ''):
        self._node = node
        self._task = task
        self._fn = status_fn
        self._hw = hardware_id
        self._pub = node.create_publisher(DiagnosticArray, DIAGNOSTICS, RELIABLE)
        self._timer = node.create_timer(period_s, self.publish,
                                        clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.last_level = OK

    def publish(self) -> None:
        """Build and publish one DiagnosticArray now."""
        try:
            level, message, values = self._fn()
        except Exception as exc:  # noqa: BLE001 - a diagnostics bug must not kill the node
            level, message, values = ERROR, f'status function failed: {exc!r}', {}
        self.last_level = level
        msg = DiagnosticArray()
        msg.header.stamp = self._node.get_clock().now().to_msg()
        status = DiagnosticStatus(
            level=bytes([level]), name=f'{self._node.get_name()}: {self._task}',
            message=str(message), hardware_id=self._hw,
            values=[KeyValue(key=str(k), value=_fmt(v)) for k, v in values.items()])
        msg.status = [status]
        self._pub.publish(msg)


def publish_final(nodes: Iterable[Node]) -> int:
    """
    Publish each node's status once more now (the end of a run); the number published.

    A run shorter than the 1 s period (a lockstep twin runs 3 s of sim time in half a
    second on a fast machine) otherwise leaves no status at all in the bag. Nodes without
    a :class:`Diagnostics` (``node.diagnostics``) are skipped; a failure (a context
    already shut down) is not an error at the end of a run.
    """
    n = 0
    for node in nodes:
        d = getattr(node, 'diagnostics', None)
        if not isinstance(d, Diagnostics):
            continue
        try:
            d.publish()
            n += 1
        except Exception:  # noqa: BLE001 - the end of a run; nothing left to report to
            pass
    return n


def _fmt(v) -> str:
    if isinstance(v, float):
        return f'{v:.6g}'
    return str(v)
