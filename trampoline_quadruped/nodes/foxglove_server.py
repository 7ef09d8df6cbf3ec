"""
foxglove_server: the running graph over the Foxglove WebSocket protocol, without foxglove_bridge.

Serves the contract topics (SPEC section 4: the robot model, transforms, the layout's helper
series and ``/diagnostics`` included) with ``foxglove-sdk``'s server: one channel per topic,
message encoding ``cdr``, schema ``ros2msg`` (the full definition, as in our bags), the CDR
bytes forwarded as received (raw subscriptions, never re-encoded). Open
``ws://127.0.0.1:8765`` in Foxglove, with ``foxglove/trampoline.json`` as the layout.

- A ROS subscription exists only while a Foxglove client subscribes to its channel, so an
  idle server costs the graph nothing; latched topics (every publisher transient local:
  ``/robot_description``, ``/tf_static``) are always subscribed, kept, and sent again to
  each new subscriber (the protocol has no latching).
- Log time (the time Foxglove shows and poses transforms at) is the message's header stamp,
  the first transform's stamp for a TFMessage, else this node's clock (``use_sim_time``
  under the twin), so live TF and plots line up as they do in a bag.
- No tf2_msgs (the PyPI wheels): nothing on the graph can carry ``/tf``; with
  ``derive_tf: auto`` the server computes ``/tf`` and ``/tf_static`` itself from
  ``/joint_states``, ``/sim/odom`` and ``/robot_description`` (ros/tf_source.py, the code
  state_publisher runs) once a client subscribes to them.

Binds to ``address`` (127.0.0.1 by default) and ``port`` (0 = a free one, logged).
"""
import sys
import threading
from typing import Dict, Optional, Set

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from ..recording.cdr import header_stamp_ns, tf_first_stamp_ns
from ..recording.msgdefs import DefinitionNotFoundError, MessageDefinitionCache
from ..recording.tf_messages import TF_TYPE
from ..ros import diagnostics as diag
from ..ros import qos
from ..ros.params import ParamBinding
from ..ros.spin import run_node
from ..ros.tf_source import IMU_STATIC, tf_definition, tf_message_class, TfSource

NAME = 'foxglove_server'
#: how often subscription changes requested by clients are applied (ROS thread)
APPLY_PERIOD_S = 0.05
SDK_HINT = 'pip install foxglove-sdk==0.30.3'


def _import_sdk():
    try:
        import foxglove
        from foxglove.websocket import ServerListener  # noqa: F401 - checks the API is there
    except ImportError as exc:
        raise ValueError(f'{NAME}: foxglove-sdk is not installed ({exc}); {SDK_HINT}') \
            from None
    return foxglove


def message_class(type_name: str):
    """``'pkg/msg/Type'`` -> the generated class; ValueError if it cannot be imported."""
    parts = type_name.split('/')
    if len(parts) != 3:
        raise ValueError(f'message type {type_name!r} is not pkg/msg/Type')
    try:
        return getattr(__import__(f'{parts[0]}.{parts[1]}', fromlist=[parts[2]]), parts[2])
    except (ImportError, AttributeError) as exc:
        raise ValueError(f'cannot import {type_name}: {exc}') from None


class _Listener:
    """foxglove-sdk ServerListener: called on the server's threads; only records requests."""

    def __init__(self):
        self.lock = threading.Lock()
        self.subscribers: Dict[int, Set[int]] = {}    # channel id -> client ids
        self.new_subscriptions: Set[int] = set()      # channel ids to (re)send latched data
        self.changed = False

    def on_subscribe(self, client, channel) -> None:
        with self.lock:
            self.subscribers.setdefault(channel.id, set()).add(client.id)
            self.new_subscriptions.add(channel.id)
            self.changed = True

    def on_unsubscribe(self, client, channel) -> None:
        with self.lock:
            self.subscribers.get(channel.id, set()).discard(client.id)
            self.changed = True


class _Topic:
    """One served topic: its channel, type, how log times are found, its ROS subscription."""

    def __init__(self, channel, msg_type: str, has_header: bool):
        self.channel = channel
        self.msg_type = msg_type
        self.has_header = has_header
        self.is_tf = msg_type == TF_TYPE
        self.latched = False
        self.derived = False
        self.subscription = None
        self.last: Optional[tuple] = None         # latched: (data, log time)
        self.forwarded = 0


class FoxgloveServer(Node):
    """Forwards raw CDR from the graph to Foxglove WebSocket clients (see the module doc)."""

    def __init__(self, **kwargs):
        super().__init__(NAME, **kwargs)
        self.params = ParamBinding(self, NAME)
        p = self.params.values
        foxglove = _import_sdk()
        self._fox = foxglove
        topics = [t if t.startswith('/') else '/' + t for t in p['topics'] if t]
        self._all = 'all' in p['topics']
        self._wanted = set(topics)
        mode = p['derive_tf']
        self.derive_tf = mode == 'always' or (mode == 'auto' and tf_message_class() is None)
        self._defs = MessageDefinitionCache()
        self._topics: Dict[str, _Topic] = {}
        self._by_channel: Dict[int, _Topic] = {}
        self._skipped: Dict[str, str] = {}
        self._tf_source: Optional[TfSource] = None
        self.counters = {'forwarded': 0, 'derived_tf': 0, 'resent_latched': 0}
        self._listener = _Listener()
        self._fox_context = foxglove.Context()
        try:
            self.server = foxglove.start_server(
                name='trampoline_quadruped', host=p['address'], port=int(p['port']),
                server_listener=self._listener, context=self._fox_context)
        except Exception as exc:  # noqa: BLE001 - the SDK raises its own error types
            raise ValueError(f'{NAME}: cannot serve on {p["address"]}:{p["port"]}: {exc}') \
                from None
        self.port = int(self.server.port)
        self.address = p['address']
        if self.derive_tf:
            definition = tf_definition()
            for topic in (qos.TF, qos.TF_STATIC):
                if self._all or topic in self._wanted:
                    t = self._add_channel(topic, TF_TYPE, definition, False)
                    t.derived = True
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._discover()
        self._steady_timers = [
            self.create_timer(p['discovery_period'], self._discover, clock=steady),
            self.create_timer(APPLY_PERIOD_S, self._apply, clock=steady)]
        self.diagnostics = diag.Diagnostics(self, 'foxglove', self._status)
        self.get_logger().info(
            f'Foxglove WebSocket server on ws://{self.address}:{self.port} '
            f'({"all topics" if self._all else f"{len(self._wanted)} topics"}'
            f'{", /tf computed here" if self.derive_tf else ""})')

    # -- channels -----------------------------------------------------------------------
    def _add_channel(self, topic: str, msg_type: str, definition: str,
                     has_header: bool) -> _Topic:
        schema = self._fox.Schema(name=msg_type, encoding='ros2msg',
                                  data=definition.encode('utf-8'))
        channel = self._fox.Channel(topic, schema=schema, message_encoding='cdr',
                                    context=self._fox_context)
        t = _Topic(channel, msg_type, has_header)
        self._topics[topic] = t
        self._by_channel[channel.id()] = t
        return t

    def _publisher_infos(self, topic: str):
        try:
            return self.get_publishers_info_by_topic(topic)
        except Exception:  # noqa: BLE001 - a graph query must not kill the server
            return []

    def _discover(self) -> None:
        try:
            graph = self.get_topic_names_and_types()
        except Exception:  # noqa: BLE001
            return
        for topic, types in graph:
            if not types or topic in self._topics or topic in self._skipped:
                continue
            if not (self._all or topic in self._wanted):
                continue
            if self._all and any(part.startswith('_') for part in topic.split('/')):
                continue
            msg_type = types[0]
            try:
                message_class(msg_type)
                definition = self._defs.full_text(msg_type)
            except (ValueError, DefinitionNotFoundError) as exc:
                self._skipped[topic] = str(exc)
                self.get_logger().warning(f'not serving {topic}: {exc}')
                continue
            t = self._add_channel(topic, msg_type, definition, self._defs.has_header(msg_type))
            pubs = self._publisher_infos(topic)
            t.latched = bool(pubs) and all(
                i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for i in pubs)
            if t.latched:
                self._subscribe(topic, t)

    def _subscribe(self, topic: str, t: _Topic) -> None:
        pubs = self._publisher_infos(topic)
        reliable = all(i.qos_profile.reliability == ReliabilityPolicy.RELIABLE for i in pubs)
        durability = DurabilityPolicy.TRANSIENT_LOCAL if t.latched else DurabilityPolicy.VOLATILE
        profile = QoSProfile(
            history=HistoryPolicy.KEEP_LAST, depth=1 if t.latched else 10,
            reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
            durability=durability)
        t.subscription = self.create_subscription(
            message_class(t.msg_type), topic, lambda data, t=t: self._forward(t, data), profile,
            raw=True)

    # -- client requests (applied on the ROS thread) ---------------------------------------
    def _apply(self) -> None:
        lst = self._listener
        with lst.lock:
            if not lst.changed:
                return
            lst.changed = False
            wanted = {cid for cid, clients in lst.subscribers.items() if clients}
            fresh, lst.new_subscriptions = lst.new_subscriptions, set()
        for cid, t in self._by_channel.items():
            topic = t.channel.topic()
            if t.derived:
                if cid in wanted and self._tf_source is None:
                    self._tf_source = TfSource(self, self._on_derived,
                                               extra_static=[IMU_STATIC])
                continue
            if t.latched:
                continue
            if cid in wanted and t.subscription is None:
                self._subscribe(topic, t)
            elif cid not in wanted and t.subscription is not None:
                self.destroy_subscription(t.subscription)
                t.subscription = None
        for cid in fresh:
            t = self._by_channel.get(cid)
            if t is not None and t.last is not None:
                t.channel.log(t.last[0], log_time=t.last[1])
                self.counters['resent_latched'] += 1

    # -- forwarding ---------------------------------------------------------------------
    def _log_time(self, t: _Topic, data: bytes) -> int:
        stamp = None
        if t.has_header:
            stamp = header_stamp_ns(data)
        elif t.is_tf:
            stamp = tf_first_stamp_ns(data)
        if stamp is None:
            stamp = self.get_clock().now().nanoseconds
        return stamp

    def _forward(self, t: _Topic, data: bytes) -> None:
        log_time = self._log_time(t, data)
        if t.latched or (t.derived and t.channel.topic() == qos.TF_STATIC):
            t.last = (bytes(data), log_time)
        t.channel.log(bytes(data), log_time=log_time)
        t.forwarded += 1
        self.counters['forwarded'] += 1

    def _on_derived(self, topic: str, stamp_ns: int, data: bytes) -> None:
        t = self._topics.get(topic)
        if t is None:
            return
        self.counters['derived_tf'] += 1
        self._forward(t, data)

    # -- status / shutdown ----------------------------------------------------------------
    def _status(self):
        with self._listener.lock:
            clients = set().union(*self._listener.subscribers.values()) \
                if self._listener.subscribers else set()
        values = {'address': self.address, 'port': self.port, 'channels': len(self._topics),
                  'subscribed_topics': sum(1 for t in self._topics.values()
                                           if t.subscription is not None),
                  'clients_subscribed': len(clients), 'skipped_topics': len(self._skipped),
                  **self.counters}
        if self._tf_source is not None:
            values.update({f'tf_{k}': v for k, v in self._tf_source.counters.items()})
        return diag.OK, f'serving ws://{self.address}:{self.port}', values

    def close(self) -> None:
        """Stop the WebSocket server (idempotent)."""
        server, self.server = getattr(self, 'server', None), None
        if server is not None:
            server.stop()


def main(args=None):
    return run_node(FoxgloveServer, args)


if __name__ == '__main__':
    sys.exit(main())
