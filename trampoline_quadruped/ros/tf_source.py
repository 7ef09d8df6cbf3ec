"""
``/tf`` and ``/tf_static`` computed on a node from ``/joint_states`` and ``/sim/odom``.

:class:`TfSource` is the one place the transforms are made: ``state_publisher`` feeds its
output to real ``tf2_msgs/msg/TFMessage`` publishers where tf2_msgs is installed (colcon).
The PyPI wheels have no tf2_msgs, so no rclpy node can publish that type there; a consumer
(``foxglove_server``, the recorder through :func:`record_derived_tf`) then runs its own
:class:`TfSource` on the URDF from ``/robot_description`` and gets the same bytes.

Subscriptions are raw (CDR in, CDR out; recording/tf_messages.py), so a message costs one
decode and one ``struct.pack``. Every transform carries the stamp of its source message;
``/tf_static`` is made on the first ``/joint_states`` and stamped with it.
"""
from typing import Callable, Iterable, List, Optional

from rclpy.node import Node
from rclpy.qos import QoSProfile
from std_msgs.msg import String

from . import qos
from ..recording.cdr import CdrReader
from ..recording.msgdefs import MessageDefinitionCache
from ..recording.tf_messages import TF_TYPE, TfBuilder

#: base_link -> imu_link, identity: the IMU axes are the body axes (state_publisher's
#: ``imu_frame_id`` default; the URDF has no IMU link).
IMU_STATIC = ('base_link', 'imu_link', (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))
#: the topics a TfSource reads
INPUTS = (qos.ROBOT_DESCRIPTION, qos.JOINT_STATES, qos.SIM_ODOM)
#: sink(topic, stamp ns, TFMessage CDR)
Sink = Callable[[str, int, bytes], None]


def tf_message_class():
    """Return ``tf2_msgs.msg.TFMessage``, or None where tf2_msgs is not installed."""
    try:
        from tf2_msgs.msg import TFMessage
    except ImportError:
        return None
    return TFMessage


def decode_string(data: bytes) -> str:
    """Return the text of a ``std_msgs/msg/String`` CDR message (ValueError if malformed)."""
    return CdrReader(data).string()


class TfSource:
    """
    Transforms from joint states on ``node``; results go to ``sink``.

    :param node: the node that owns the subscriptions.
    :param sink: called as ``sink('/tf' or '/tf_static', stamp_ns, cdr_bytes)``.
    :param urdf: the URDF; None = take it from ``/robot_description`` (transient local).
    :param extra_static: static transforms beyond the URDF's fixed joints.
    :param rate_divider: use every n-th ``/joint_states`` and ``/sim/odom`` message.
    :param odom: also publish ``odom -> base_link`` from ``/sim/odom``.
    :param depth: KEEP_LAST depth of the input subscriptions (a recorder wants every sample
        even when its executor lags: give it its own deep history).
    :param subscribe: input topics to subscribe to here; the others are handed in with
        :meth:`feed` by a node that receives them anyway (a recorder).
    :raises ValueError: ``urdf`` is malformed.
    """

    def __init__(self, node: Node, sink: Sink, urdf: Optional[str] = None,
                 extra_static: Iterable = (), rate_divider: int = 1, odom: bool = True,
                 depth: int = 100, subscribe: Iterable[str] = INPUTS, lock=None):
        self._node = node
        self._lock = lock
        self._sink = sink
        self._extra = list(extra_static)
        self._divider = max(1, int(rate_divider))
        self.builder: Optional[TfBuilder] = None
        self.static_bytes: Optional[bytes] = None
        self.counters = {'joint_states': 0, 'odom': 0, 'tf_published': 0, 'rejected': 0,
                         'robot_descriptions': 0}
        self.last_error = ''
        self._n_joint = 0
        self._n_odom = 0
        self._urdf = urdf
        self._fixed_urdf = urdf is not None
        self._odom_enabled = bool(odom)
        subscribe = set(subscribe)
        inputs = QoSProfile(depth=max(1, int(depth)), reliability=qos.RELIABLE.reliability)
        if urdf is not None:
            self.builder = TfBuilder(urdf, self._extra)
        elif qos.ROBOT_DESCRIPTION in subscribe:
            node.create_subscription(String, qos.ROBOT_DESCRIPTION,
                                     self._guarded(self._on_description), qos.LATCHED,
                                     raw=True)
        if qos.JOINT_STATES in subscribe:
            node.create_subscription(self._raw_type('sensor_msgs.msg', 'JointState'),
                                     qos.JOINT_STATES, self._guarded(self._on_joints), inputs,
                                     raw=True)
        if odom and qos.SIM_ODOM in subscribe:
            node.create_subscription(self._raw_type('nav_msgs.msg', 'Odometry'),
                                     qos.SIM_ODOM, self._guarded(self._on_odom), inputs,
                                     raw=True)
        self._feeds = {qos.ROBOT_DESCRIPTION: self._on_description,
                       qos.JOINT_STATES: self._on_joints, qos.SIM_ODOM: self._on_odom}

    def _guarded(self, handler):
        """Return ``handler`` run under :attr:`_lock` (its owner feeds it from other threads)."""
        lock = self._lock
        if lock is None:
            return handler

        def locked(data) -> None:
            with lock:
                handler(data)
        return locked

    @staticmethod
    def _raw_type(module: str, name: str):
        return getattr(__import__(module, fromlist=[name]), name)

    def feed(self, topic: str, data: bytes) -> None:
        """Hand in one raw message of an input topic received elsewhere (others: ignored)."""
        handler = self._feeds.get(topic)
        if handler is None or (topic == qos.SIM_ODOM and not self._odom_enabled):
            return
        if topic == qos.ROBOT_DESCRIPTION and self._fixed_urdf:
            return
        handler(data)

    def _reject(self, what: str, exc: Exception) -> None:
        self.counters['rejected'] += 1
        self.last_error = f'{what} rejected: {exc}'
        self._node.get_logger().warning(self.last_error, throttle_duration_sec=5.0)

    def _on_description(self, data: bytes) -> None:
        try:
            urdf = decode_string(data)
            if urdf == self._urdf:
                return                  # the same model sent again (latched + republished)
            builder = TfBuilder(urdf, self._extra)
        except ValueError as exc:
            self._reject('/robot_description', exc)
            return
        self.counters['robot_descriptions'] += 1
        self._urdf = urdf
        self.builder = builder
        self.static_bytes = None        # re-made (and re-sent) with the next joint state

    def _on_joints(self, data: bytes) -> None:
        self.counters['joint_states'] += 1
        builder = self.builder
        if builder is None:
            return
        self._n_joint += 1
        if self.static_bytes is not None and self._n_joint % self._divider:
            return
        try:
            stamp, tf = builder.joint_message(data)
        except ValueError as exc:
            self._reject('/joint_states', exc)
            return
        if self.static_bytes is None:
            self.static_bytes = builder.static_message(stamp)
            self._sink(qos.TF_STATIC, stamp, self.static_bytes)
        if tf is not None:
            self.counters['tf_published'] += 1
            self._sink(qos.TF, stamp, tf)

    def _on_odom(self, data: bytes) -> None:
        self.counters['odom'] += 1
        builder = self.builder
        if builder is None:
            return
        self._n_odom += 1
        if self._n_odom % self._divider and self._n_odom > 1:
            return
        try:
            stamp, tf = builder.odom_message(data)
        except ValueError as exc:
            self._reject('/sim/odom', exc)
            return
        self._sink(qos.TF, stamp, tf)


def tf_definition() -> str:
    """Return the full ``ros2msg`` text of ``tf2_msgs/msg/TFMessage`` (one source: msgdefs)."""
    return MessageDefinitionCache().full_text(TF_TYPE)


def record_derived_tf(node: Node, writer, topics: List[str], all_topics: bool = False,
                      depth: int = 1000, fed: bool = False,
                      lock=None) -> Optional[TfSource]:
    """
    Record ``/tf`` and ``/tf_static`` where no node can publish them (no tf2_msgs).

    For ``mcap_recorder``: with tf2_msgs installed the recorder records the real topics and
    this returns None. Without it, a :class:`TfSource` on ``node`` (URDF from
    ``/robot_description``, plus :data:`IMU_STATIC`) writes them with the hand-written
    schema; each message's log
    time is its stamp, the time Foxglove poses the links at.

    :param writer: a :class:`..recording.writer.BagWriter`.
    :param topics: the recorder's topic list; nothing happens unless it has ``/tf`` or
        ``/tf_static`` (or ``all_topics``).
    :param depth: subscription depth (the recorder's ``subscription_depth``).
    :param fed: the recorder hands every message it receives to :meth:`TfSource.feed`, so
        of ``/joint_states`` and ``/sim/odom`` only those it does not record are subscribed
        here (``/robot_description`` always is, transient local).
    :param lock: held around the source's own subscription callbacks (the recorder's, which
        it holds when it feeds the source, from publishers' threads too).
    :returns: the source (the same one on a second call for the same node), or None.
    """
    existing = getattr(node, '_trampoline_derived_tf', None)
    if existing is not None:
        return existing
    if tf_message_class() is not None:
        return None
    if not all_topics and not ({qos.TF, qos.TF_STATIC} & set(topics)):
        return None
    from ..recording.qos import qos_yaml, QosInfo
    from ..recording.writer import TopicInfo
    definition = tf_definition()
    for topic, durability in ((qos.TF, 'volatile'), (qos.TF_STATIC, 'transient_local')):
        offered = qos_yaml([QosInfo(depth=10 if topic == qos.TF else 1,
                                    durability=durability)])
        writer.add_topic(TopicInfo(topic, TF_TYPE, definition, offered, ''))

    def sink(topic: str, stamp_ns: int, data: bytes) -> None:
        writer.push(topic, stamp_ns, data)
    # /robot_description always on a transient-local subscription of its own: a volatile
    # recorder hears it only when it is sent again, and has no transforms until then.
    own = INPUTS if not fed else [qos.ROBOT_DESCRIPTION] + (
        [] if all_topics else [t for t in INPUTS[1:] if t not in topics])
    source = TfSource(node, sink, extra_static=[IMU_STATIC], depth=depth, subscribe=own,
                      lock=lock)
    node._trampoline_derived_tf = source
    return source
