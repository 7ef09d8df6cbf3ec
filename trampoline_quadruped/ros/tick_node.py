"""
Base of the three generator nodes: one control tick per ``/imu/data`` sample.

Subscribes ``/imu/data`` and ``/foot_contacts`` (sensor QoS) as serialized messages
(``raw=True``: decoded by ``ros/cdr.py``, see there why), validates and converts them,
and on each IMU sample (with the contacts of the same stamp when ``contacts_match`` says so,
else the latest) calls :meth:`TickNode.compute` with the
tick time (the IMU stamp) and publishes its (4, 3) result as a PolygonStamped carrying the
same stamp. Rejected messages are counted and reported on /diagnostics.
"""
from typing import Dict, Iterable, Optional, Sequence, Tuple

from geometry_msgs.msg import PolygonStamped
import numpy as np
from rclpy.node import Node
from sensor_msgs.msg import Imu, JointState

from . import cdr
from . import diagnostics as diag
from .conversions import contacts_tick, imu_tick
from .params import ParamBinding
from .qos import FOOT_CONTACTS, IMU, RELIABLE, SENSOR


class TickNode(Node):
    """
    A node that computes one (4, 3) output per IMU tick.

    Subclasses set ``node_name`` and ``output_topic`` and define ``setup(values)`` (build
    the core object from validated parameters), ``apply_params(values)`` (hand it new
    ones; raise ValueError to refuse) and ``compute(t, rpy, gyro) -> (4, 3) array``.
    """

    #: set by subclasses
    node_name = ''
    output_topic = ''
    frame_id = 'base_link'

    def __init__(self, **kwargs):
        super().__init__(self.node_name, **kwargs)
        self.binding = ParamBinding(self, self.node_name, self._params_changed)
        self.contacts = np.zeros(4, dtype=bool)
        self.contacts_seen = False
        self.contacts_stamp_ns = -1
        self._pending: Optional[tuple] = None      # an IMU tick waiting for its contacts
        self.counters: Dict[str, int] = {'ticks': 0, 'imu_rejected': 0,
                                         'contacts_rejected': 0, 'compute_errors': 0,
                                         'no_contacts_yet': 0, 'contacts_late': 0}
        self.last_error = ''
        self.setup(self.binding.values)
        self._pub = self.create_publisher(PolygonStamped, self.output_topic, RELIABLE)
        self._encoder = cdr.PolygonEncoder(self.frame_id)
        self.create_subscription(JointState, FOOT_CONTACTS, self._on_contacts, SENSOR, raw=True)
        self.create_subscription(Imu, IMU, self._on_imu, SENSOR, raw=True)
        self._contacts_timer = self._make_contacts_timer(self.binding.values['contacts_wait'])
        self.diagnostics = diag.Diagnostics(self, 'controller', self.status)

    def extra_status(self) -> Dict[str, object]:
        """Extra key/values for /diagnostics (subclasses add theirs)."""
        return {}

    # -- plumbing ----------------------------------------------------------------------
    def _params_changed(self, values: Dict) -> None:
        self.apply_params(values)
        if values['contacts_wait'] != self.binding.values['contacts_wait']:
            self._contacts_timer.destroy()
            self._contacts_timer = self._make_contacts_timer(values['contacts_wait'])

    def _make_contacts_timer(self, wait_s: float):
        timer = self.create_timer(max(wait_s, 1e-4), self._contacts_deadline)
        timer.cancel()
        return timer

    def _match_by_stamp(self) -> bool:
        mode = self.binding.values['contacts_match']
        if mode == 'auto':
            return bool(self.get_parameter('use_sim_time').value)
        return mode == 'stamp'

    def _on_contacts(self, buf: bytes) -> None:
        try:
            self.contacts_stamp_ns, self.contacts = contacts_tick(buf)   # once per process
            self.contacts_seen = True
        except ValueError as exc:
            self.counters['contacts_rejected'] += 1
            self.last_error = f'foot contacts rejected: {exc}'
            self.get_logger().warn(self.last_error, throttle_duration_sec=1.0)
            return
        if self._pending is not None and self.contacts_stamp_ns >= self._pending[0]:
            self._run_pending()

    def _contacts_deadline(self) -> None:
        self._contacts_timer.cancel()
        if self._pending is not None:
            self.counters['contacts_late'] += 1
            self._run_pending()

    def _run_pending(self) -> None:
        self._contacts_timer.cancel()
        stamp_ns, rpy, gyro = self._pending
        self._pending = None
        self._tick(stamp_ns, rpy, gyro)

    def _on_imu(self, buf: bytes) -> None:
        try:
            t = imu_tick(buf)         # decoded once for the controller nodes of a process
            if not t.gyro_finite:
                raise ValueError('non-finite angular velocity')
            if t.rpy is None:
                raise ValueError(t.rpy_error)
            stamp_ns, rpy, gyro = t.stamp_ns, t.rpy, t.gyro
        except ValueError as exc:
            self.counters['imu_rejected'] += 1
            self.last_error = f'IMU sample rejected: {exc}'
            self.get_logger().warn(self.last_error, throttle_duration_sec=1.0)
            return
        if self._pending is not None:              # its contacts never came: use the latest
            self.counters['contacts_late'] += 1
            self._run_pending()
        if self._match_by_stamp() and self.contacts_stamp_ns < stamp_ns:
            self._pending = (stamp_ns, rpy, gyro)
            self._contacts_timer.reset()
            return
        self._tick(stamp_ns, rpy, gyro)

    def _tick(self, stamp_ns: int, rpy, gyro) -> None:
        if not self.contacts_seen:
            self.counters['no_contacts_yet'] += 1
        try:
            out = self.compute(stamp_ns * 1e-9, rpy, gyro)
        except ValueError as exc:
            self.counters['compute_errors'] += 1
            self.last_error = f'tick rejected: {exc}'
            self.get_logger().error(self.last_error, throttle_duration_sec=1.0)
            return
        self.counters['ticks'] += 1
        sec, nsec = cdr.split_ns(stamp_ns)
        self._pub.publish(self._encoder.encode(sec, nsec, out.reshape(-1).tolist()))

    def status(self) -> Tuple[int, str, Dict[str, object]]:
        """Diagnostics: OK; WARN before the first tick and after rejected inputs."""
        values = dict(self.counters)
        values.update(self.extra_status())
        rejected = (self.counters['imu_rejected'] + self.counters['contacts_rejected']
                    + self.counters['compute_errors'])
        if self.counters['ticks'] == 0:
            return diag.WARN, 'waiting for /imu/data', values
        if rejected:
            return diag.WARN, self.last_error or 'inputs rejected', values
        return diag.OK, 'running', values


def share_inputs(nodes: Iterable, topics: Sequence[str] = (IMU, FOOT_CONTACTS)) -> int:
    """
    One subscription per sensor topic for the generator nodes of one process.

    Each generator subscribes ``/imu/data`` and ``/foot_contacts`` itself: in one process
    that is three deliveries of each message and three dispatches by the executor, each
    about as dear as the callback it runs. Here the first generator's subscription of a
    topic calls every generator's handler in turn (the order the nodes are given) and the
    others' subscriptions are destroyed. Each handler does what it did (its own checks,
    counters, pending tick); one message, one dispatch. ``foot_mux`` keeps its own
    subscriptions (it takes its own queues before it latches), as do other nodes. Only
    for nodes that live and die together (one ``trampoline run`` process; the fault
    harness removes single nodes, so it keeps a subscription each); ``ros2 node info``
    then lists the topic under the first generator only. Returns how many subscriptions
    were removed.
    """
    gens = [n for n in nodes if isinstance(n, TickNode)]
    removed = 0
    for topic in topics:
        subs = [(n, s) for n in gens for s in n.subscriptions if s.topic_name == topic]
        if len(subs) < 2:
            continue
        owner = subs[0][1]
        if any(s.raw != owner.raw or s.qos_profile != owner.qos_profile for _, s in subs):
            continue                            # not the same stream: leave them alone
        handlers = tuple(s.callback for _, s in subs)

        def fan_out(buf, handlers=handlers):
            error = None
            for handler in handlers:       # each one runs, as with its own subscription
                try:
                    handler(buf)
                except Exception as exc:  # noqa: BLE001 - raised below, after the rest
                    error = error or exc
            if error is not None:
                raise error

        owner.callback = fan_out
        for node, sub in subs[1:]:
            node.destroy_subscription(sub)
            removed += 1
    return removed


def robot_from_values(values: Dict):
    """Load the robot config a node's ``robot_config`` names (empty = the shipped one)."""
    from ..core.robot import load_robot_config
    path: Optional[str] = values.get('robot_config') or None
    return load_robot_config(path)
