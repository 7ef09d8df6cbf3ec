"""
``mcap_recorder``: record topics into ROS 2 MCAP bags (see recording/writer.py).

Subscriptions are raw (the CDR bytes as received, never re-encoded), KEEP_LAST with a deep
history, and request what the publishers offer: best effort where any publisher is best
effort (the sensor topics), reliable otherwise, as ``ros2 bag record`` does. The callback
only stamps the receive time and queues the bytes; a writer thread does the file work.
``topics: ['all']`` records every topic, also ones that appear later (checked twice a
second). ``/diagnostics`` reports written / dropped counters; SIGINT and SIGTERM finish the
open segment.

In the process of the graph (``trampoline run --record``), :meth:`McapRecorder.tap` records
what the other nodes of the process publish straight from their publishers, instead of
through the middleware: a delivery and a Python callback per message on the control loop's
executor cost the lockstep twin a third of its speed.
"""
import importlib
import inspect
import struct
import threading
import time
from typing import Dict, List, Optional, Tuple

from rclpy.node import Node
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy)
from rclpy.serialization import serialize_message

from trampoline_quadruped.recording.msgdefs import DefinitionNotFoundError, \
    MessageDefinitionCache
from trampoline_quadruped.recording.qos import INFINITE_NS, qos_yaml, QosInfo
from trampoline_quadruped.recording.writer import BagWriter, TopicInfo
from trampoline_quadruped.ros import qos as contract
from trampoline_quadruped.ros.diagnostics import Diagnostics, ERROR, OK, WARN
from trampoline_quadruped.ros.params import ParamBinding
from trampoline_quadruped.ros.spin import run_node, take_queued

NAME = 'mcap_recorder'
DISCOVERY_PERIOD_S = 0.5
CLOCK = '/clock'
#: :meth:`McapRecorder.tap` waits at most this long for what its latched subscriptions
#: have not got yet [s] (a latched sample of this process arrives within milliseconds; a
#: topic published later, /tf_static on its first /joint_states, comes as usual)
LATCHED_WAIT_S = 0.2
#: topics other processes publish too (every node's diagnostics, teleop's commands, the
#: twin's pushes, logs): :meth:`McapRecorder.tap` leaves them to the middleware
SHARED_TOPICS = frozenset({'/diagnostics', '/cmd_vel', '/sim/push', '/rosout',
                           '/parameter_events'})
#: stopping: a round of takes that brought nothing after this wait ends the drain
DRAIN_QUIET_S = 0.02
#: stopping: the drain of the subscriptions' queues takes at most this long
DRAIN_LIMIT_S = 1.0


def _ns(duration) -> int:
    ns = int(duration.nanoseconds)
    return INFINITE_NS if ns >= INFINITE_NS else max(ns, 0)


def qos_info(profile: QoSProfile) -> QosInfo:
    """Convert an rclpy QoSProfile to the ROS-free :class:`QosInfo` that rosbag2 serializes."""
    def name(policy, default):
        text = getattr(policy, 'name', str(policy)).lower()
        return text if text else default
    return QosInfo(history=name(profile.history, 'unknown'), depth=int(profile.depth),
                   reliability=name(profile.reliability, 'unknown'),
                   durability=name(profile.durability, 'unknown'),
                   deadline_ns=_ns(profile.deadline), lifespan_ns=_ns(profile.lifespan),
                   liveliness=name(profile.liveliness, 'unknown'),
                   liveliness_lease_ns=_ns(profile.liveliness_lease_duration),
                   avoid_ros_namespace_conventions=bool(
                       profile.avoid_ros_namespace_conventions))


class RawWithInfo:
    """
    Subscription callback that gets the CDR bytes and the rmw message info on any executor.

    rclpy's executors call a callback with two parameters as ``callback(msg, msg_info)``,
    but the EventsExecutor of the rclpy 7.1 wheels (Jazzy) calls it as
    ``callback((msg, msg_info))``, the tuple as one argument, which a plain two-argument
    function cannot take (spin_once then raises ``SystemError: null argument to internal
    routine``). The declared two-parameter signature makes rclpy take the message info;
    :meth:`__call__` accepts both forms and calls ``fn(topic, data, msg_info)``.
    """

    __signature__ = inspect.Signature([
        inspect.Parameter('msg', inspect.Parameter.POSITIONAL_ONLY),
        inspect.Parameter('msg_info', inspect.Parameter.POSITIONAL_ONLY)])

    def __init__(self, fn, topic: str):
        self._fn = fn
        self._topic = topic

    def __call__(self, *args) -> None:
        if len(args) == 1 and isinstance(args[0], tuple) and len(args[0]) == 2:
            args = args[0]                          # the EventsExecutor's form
        data = args[0] if args else b''
        msg_info = args[1] if len(args) > 1 else None
        self._fn(self._topic, data, msg_info)


def clock_ns(data: bytes) -> int:
    """Return the time [ns] in a ``rosgraph_msgs/Clock``'s CDR bytes (0 if too short)."""
    if len(data) < 12:
        return 0
    sec, nsec = struct.unpack_from('<iI' if data[1] & 1 else '>iI', data, 4)
    return sec * 1_000_000_000 + nsec


def hidden(topic: str) -> bool:
    """Return True for a hidden topic (a name part starting with ``_``)."""
    return any(part.startswith('_') for part in topic.split('/'))


def type_name_of(cls) -> str:
    """Return ``'pkg/msg/Type'`` of a generated message class."""
    return f'{cls.__module__.split(".")[0]}/msg/{cls.__name__}'


def message_class(type_name: str):
    """``'pkg/msg/Type'`` -> the generated Python class; ValueError if not importable."""
    parts = type_name.split('/')
    if len(parts) != 3:
        raise ValueError(f'message type {type_name!r} is not pkg/msg/Type')
    try:
        return getattr(importlib.import_module(f'{parts[0]}.{parts[1]}'), parts[2])
    except (ImportError, AttributeError) as exc:
        raise ValueError(f'cannot import {type_name}: {exc}') from None


class McapRecorder(Node):
    """
    Raw subscriptions -> :class:`BagWriter`.

    Readable counters: :attr:`written`, :attr:`dropped`, :attr:`received`,
    :attr:`segments` (finished segment paths); :meth:`close` finishes the file.
    """

    def __init__(self, **kwargs):
        super().__init__(NAME, **kwargs)
        self._params = ParamBinding(self, NAME)
        p = self._params.values
        topics = [t for t in p['topics'] if t]
        self._all = 'all' in topics
        self._wanted = [] if self._all else [t if t.startswith('/') else '/' + t
                                             for t in topics]
        if not self._all and not self._wanted:
            raise ValueError(f"{NAME}: 'topics' is empty; give topics or ['all']")
        self._depth = int(p['subscription_depth'])
        self._defs = MessageDefinitionCache()
        self._writer = BagWriter(
            p['output'], max_bytes=int(p['max_bytes']), max_duration_s=float(p['max_duration']),
            queue_size=int(p['queue_size']), compression=p['compression'],
            chunk_bytes=int(p['chunk_bytes']), flush_period_s=float(p['flush_period']))
        self._subs: Dict[str, object] = {}
        self._sub_reliable: Dict[str, bool] = {}
        self._fresh_qos: Dict[str, bool] = {}
        self._skipped: Dict[str, str] = {}
        self._closed = False
        #: topics recorded from this process's publishers (:meth:`tap`): topic -> the node
        #: of each publisher tapped
        self._tapped: Dict[str, List[str]] = {}
        self._foreign_warned: set = set()
        #: the latest /clock [ns] recorded without the node clock's own callback (tapped
        #: here, or taken by drain()); see _sim_log_ns
        self._clock_seen_ns = 0
        #: recording failures inside a tapped publish (counted, never raised to the node)
        self.tap_errors = 0
        self.last_tap_error = ''
        # DDS callbacks (executor) and tapped publishers (any thread) record through one lock
        self._lock = threading.Lock()
        #: messages taken from the subscriptions' queues at the stop (:meth:`drain`)
        self.drained = 0
        self._rx_clock = self.get_clock()
        self._sim_time = bool(self.get_parameter('use_sim_time').value)
        self.diagnostics = Diagnostics(self, 'recording', self._status)
        for topic in self._wanted:
            if topic in contract.CONTRACT:
                self._subscribe(topic, contract.CONTRACT[topic][0])
        self._discover()
        from trampoline_quadruped.ros.tf_source import record_derived_tf
        self._derived_tf = record_derived_tf(self, self._writer, self._wanted, self._all,
                                             self._depth, fed=True, lock=self._lock)
        self._timer = self.create_timer(DISCOVERY_PERIOD_S, self._discover)
        self.get_logger().info(
            f'recording {"all topics" if self._all else ", ".join(self._wanted)} to '
            f'{self._writer.base}')

    # -- counters -----------------------------------------------------------------------
    @property
    def written(self) -> int:
        """Count the messages written; lost ones are not counted."""
        return self._writer.written

    @property
    def dropped(self) -> int:
        """Messages lost (queue full, write errors), never silent."""
        return self._writer.dropped

    @property
    def received(self) -> int:
        return self._writer.received

    @property
    def segments(self) -> List:
        """Finished segment files (pathlib.Path), in order."""
        return list(self._writer.segments)

    @property
    def error(self) -> Optional[str]:
        return self._writer.error

    @property
    def output(self):
        """Bag directory or first segment file."""
        return self._writer.base

    @property
    def subscribed_topics(self) -> List[str]:
        return sorted(self._subs)

    @property
    def tapped_topics(self) -> List[str]:
        """Topics recorded from this process's publishers (:meth:`tap`)."""
        return sorted(self._tapped)

    # -- the in-process tap -----------------------------------------------------------------
    def tap(self, nodes) -> List[str]:
        """
        Record what ``nodes`` (of this process) publish straight from their publishers.

        Each publisher of a topic this recorder records gets a ``publish`` that also queues
        the message's CDR bytes here (serialized once where the node publishes a message
        object), and the recorder drops its own subscription to that topic: no middleware
        delivery, no callback on the executor. The publish time is the publish's; the log
        time too, or under ``use_sim_time`` the ``/clock`` last published in this process
        (the node clock where none is), as a subscriber here would log it. Not tapped, so still
        recorded through the middleware: :data:`SHARED_TOPICS` (also published by other
        processes) and transient-local topics (published before the tap, sent again to
        each late subscriber). A publisher of a tapped topic in another process is not
        recorded: the recorder warns once (:meth:`_discover`). Returns the tapped topics.
        """
        by_topic: Dict[str, list] = {}
        for node in nodes:
            if node is self:
                continue
            for pub in list(node.publishers):
                by_topic.setdefault(pub.topic_name, []).append((node, pub))
        latched = {t for t, pubs in by_topic.items() if any(
            p.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for _, p in pubs)}
        # what those nodes have already sent on a latched topic comes first (the URDF
        # before the tapped /joint_states it turns into /tf)
        self._take_latched(latched)
        for topic, pubs in sorted(by_topic.items()):
            if (topic in self._tapped or topic in SHARED_TOPICS or topic in self._skipped
                    or topic in latched or hidden(topic)
                    or not (self._all or topic in self._wanted)):
                continue
            type_name = type_name_of(pubs[0][1].msg_type)
            try:
                definition = self._defs.full_text(type_name)
            except DefinitionNotFoundError as exc:
                self._skipped[topic] = str(exc)
                self.get_logger().warning(f'not recording {topic}: {exc}')
                continue
            old = self._subs.pop(topic, None)
            if old is not None:
                for data, info in take_queued(old, self._depth):  # before the tap: first
                    self._on_message(topic, data, info)
                self.destroy_subscription(old)
            self._writer.add_topic(TopicInfo(
                topic, type_name, definition,
                qos_yaml([qos_info(p.qos_profile) for _, p in pubs]), self._type_hash(topic)))
            self._fresh_qos[topic] = True
            for _, pub in pubs:
                self._wrap(pub, topic)
            self._tapped[topic] = [n.get_name() for n, _ in pubs]
        return self.tapped_topics

    def _take_latched(self, topics, timeout_s: float = LATCHED_WAIT_S) -> None:
        """Run the first queued message of each subscription of this node on ``topics``."""
        pending = [sub for sub in self.subscriptions if sub.topic_name in topics]
        end = time.monotonic() + timeout_s
        while pending and time.monotonic() < end:
            for sub in list(pending):
                one = next(take_queued(sub, 1), None)
                if one is None:
                    continue
                pending.remove(sub)
                if isinstance(sub.callback, RawWithInfo):
                    sub.callback(*one)
                else:
                    sub.callback(one[0])
            if pending:
                time.sleep(0.005)

    def _wrap(self, pub, topic: str) -> None:
        publish, record, msg_type = pub.publish, self._record_local, pub.msg_type

        def tapped_publish(msg) -> None:
            if isinstance(msg, msg_type):
                msg = serialize_message(msg)    # once: the middleware takes the bytes too
            publish(msg)        # anything but the type or bytes: rclpy's TypeError, as before
            try:
                record(topic, msg)
            except Exception as exc:  # noqa: BLE001 - the recorder never fails a publisher
                self.tap_errors += 1
                self.last_tap_error = f'{topic}: {type(exc).__name__}: {exc}'

        pub.publish = tapped_publish

    def _record_local(self, topic: str, data: bytes) -> None:
        with self._lock:
            if self._closed:
                return
            sent = time.time_ns()
            self._write(topic, self._sim_log_ns(topic, data) if self._sim_time else sent,
                        data, sent)

    def _sim_log_ns(self, topic: str, data: bytes) -> int:
        """
        Return the sim-time log time of a message the node clock's /clock has not caught up with.

        A tapped message, or one taken by :meth:`drain`: the node clock, or the latest
        /clock recorded that way when it is ahead (a subscriber records the twin's sensors
        of tick k at tick k's time, after that tick's /clock). With /clock published in
        this process that is always the one (no node clock read: 2-3 us a call).
        """
        if topic == CLOCK:
            self._clock_seen_ns = max(self._clock_seen_ns, clock_ns(data))
        if CLOCK in self._tapped:
            return self._clock_seen_ns
        return max(self._rx_clock.now().nanoseconds, self._clock_seen_ns)

    # -- subscriptions --------------------------------------------------------------------
    def _pub_infos(self, topic: str):
        try:
            return self.get_publishers_info_by_topic(topic)
        except Exception:  # noqa: BLE001 - a graph query must not kill the recorder
            return []

    def _offered(self, topic: str, fallback: Optional[QoSProfile]) -> str:
        pubs = self._pub_infos(topic)
        profiles = [qos_info(p.qos_profile) for p in pubs]
        if not profiles and fallback is not None:
            profiles = [qos_info(fallback)]
        return qos_yaml(profiles)

    def _type_hash(self, topic: str) -> str:
        for info in self._pub_infos(topic):
            h = getattr(info, 'topic_type_hash', None)
            if h is not None and getattr(h, 'version', 0) > 0:
                return str(h)
        return ''

    def _request_reliable(self, topic: str) -> bool:
        pubs = self._pub_infos(topic)
        if pubs:
            return all(p.qos_profile.reliability == ReliabilityPolicy.RELIABLE for p in pubs)
        if topic in contract.CONTRACT:
            return contract.CONTRACT[topic][1].reliability == ReliabilityPolicy.RELIABLE
        return True

    def _subscribe(self, topic: str, type_name: str) -> None:
        try:
            cls = message_class(type_name)
            definition = self._defs.full_text(type_name)
        except (ValueError, DefinitionNotFoundError) as exc:
            if topic not in self._skipped:
                self.get_logger().warning(f'not recording {topic}: {exc}')
            self._skipped[topic] = str(exc)
            return
        fallback = contract.CONTRACT[topic][1] if topic in contract.CONTRACT else None
        self._writer.add_topic(TopicInfo(
            topic, type_name, definition, self._offered(topic, fallback),
            self._type_hash(topic)))
        self._fresh_qos[topic] = False
        reliable = self._request_reliable(topic)
        pubs = self._pub_infos(topic)
        latched = bool(pubs) and all(
            p.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in pubs)
        qos = QoSProfile(
            history=HistoryPolicy.KEEP_LAST, depth=self._depth,
            reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
            durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)
        old = self._subs.pop(topic, None)
        if old is not None:
            self.destroy_subscription(old)
        self._subs[topic] = self.create_subscription(
            cls, topic, RawWithInfo(self._on_message, topic), qos, raw=True)
        self._sub_reliable[topic] = reliable

    def _times(self, msg_info) -> Tuple[int, Optional[int]]:
        """
        (log time, publish time) in ns as rosbag2's recorder takes them (Jazzy).

        ``msg_info`` is rclpy's message info dict (``source_timestamp``, ``received_timestamp``:
        system time, ns). With ``use_sim_time`` the log time is the node clock, so a bag of a
        simulation is on the simulation's time line; the publish time stays the send time.
        An rmw that gives no time (0 or missing) falls back to the node clock / receive time.
        """
        info = msg_info if isinstance(msg_info, dict) else {}
        sent = info.get('source_timestamp') or None
        received = None if self._sim_time else info.get('received_timestamp') or None
        if received is None:
            received = self._rx_clock.now().nanoseconds
        return int(received), None if sent is None else int(sent)

    def _on_message(self, topic: str, data: bytes, msg_info=None) -> None:
        now, sent = self._times(msg_info)
        if self._tapped:                # publishers in other threads record here too
            with self._lock:
                self._write(topic, now, data, sent)
        else:
            self._write(topic, now, data, sent)

    def _write(self, topic: str, now: int, data: bytes, sent: Optional[int]) -> None:
        if not self._fresh_qos.get(topic, True):
            # First message: the publisher is matched, so its offered QoS is known now.
            self._fresh_qos[topic] = True
            info = self._writer.known_topics().get(topic)
            if info is not None:
                fallback = contract.CONTRACT[topic][1] if topic in contract.CONTRACT else None
                self._writer.add_topic(TopicInfo(
                    info.topic, info.msg_type, info.definition, self._offered(topic, fallback),
                    info.type_hash or self._type_hash(topic)))
        self._writer.push(topic, now, data, sent)
        if self._derived_tf is not None:
            self._derived_tf.feed(topic, data)

    def _discover(self) -> None:
        if self._closed:
            return
        try:
            graph = self.get_topic_names_and_types()
        except Exception:  # noqa: BLE001
            return
        for topic, types in graph:
            if not types:
                continue
            if topic in self._tapped:
                self._warn_foreign(topic)
                continue
            if topic in self._subs:
                # A best-effort publisher appeared: a reliable request would not match it.
                if self._sub_reliable.get(topic) and not self._request_reliable(topic):
                    self.get_logger().info(f'{topic}: a publisher is best effort, '
                                           'resubscribing best effort')
                    self._subscribe(topic, self._writer.known_topics()[topic].msg_type)
                continue
            if topic in self._skipped:
                continue
            if self._all:
                if hidden(topic):
                    continue  # hidden topics, as ros2 bag record -a
            elif topic not in self._wanted:
                continue
            self._subscribe(topic, types[0])

    def _warn_foreign(self, topic: str) -> None:
        """Warn once when a tapped topic also has a publisher this tap does not see."""
        if topic in self._foreign_warned or \
                self.count_publishers(topic) <= len(self._tapped[topic]):
            return
        here = set(self._tapped[topic])
        others = sorted({p.node_name for p in self._pub_infos(topic)} - here)
        if others:
            self._foreign_warned.add(topic)
            self.get_logger().warning(
                f'{topic} is recorded from the publishers of this process '
                f'({", ".join(here)}); what {", ".join(others)} publishes on it is not')

    # -- diagnostics / shutdown -------------------------------------------------------------
    def _status(self):
        w = self._writer
        values = {'written': w.written, 'dropped': w.dropped,
                  'dropped_queue_full': w.dropped_queue,
                  'dropped_write_error': w.dropped_error, 'received': w.received,
                  'drained_at_stop': self.drained,
                  'queue_depth': w.queue_depth, 'segments_finished': len(w.segments),
                  'current_file': str(w.current_path or ''),
                  'topics': len(self._subs) + len(self._tapped),
                  'tapped_topics': len(self._tapped),
                  'tapped_topics_published_elsewhere': len(self._foreign_warned),
                  'tap_errors': self.tap_errors,
                  'skipped_topics': len(self._skipped)}
        if w.error:
            return ERROR, w.error, values
        if self.tap_errors:
            return WARN, f'{self.tap_errors} messages not recorded: {self.last_tap_error}', values
        if w.dropped:
            return WARN, f'{w.dropped} messages dropped', values
        return OK, f'recording {len(self._subs) + len(self._tapped)} topics', values

    def drain(self, quiet_s: float = DRAIN_QUIET_S, limit_s: float = DRAIN_LIMIT_S) -> int:
        """
        Record what the middleware has received and the executor not yet delivered.

        When the recorder stops, its subscriptions' queues can still hold messages: a
        recorder in its own process lags its publishers by a few callbacks. Every queue is
        taken, the messages recorded in the order they were received (under
        ``use_sim_time`` each at the latest ``/clock`` taken before it, as the node clock
        would have moved), again until a round of ``quiet_s`` brings nothing (messages
        still on their way through loopback), for at most ``limit_s``. Returns how many.
        """
        taken, quiet = 0, False
        end = time.monotonic() + limit_s
        while time.monotonic() < end:
            got = [(topic, data, info) for topic, sub in list(self._subs.items())
                   for data, info in take_queued(sub, self._depth)]
            if got:
                got.sort(key=lambda m: (m[2] or {}).get('received_timestamp') or 0)
                for topic, data, info in got:
                    self._record_drained(topic, data, info)
                taken += len(got)
                quiet = False
                continue
            if quiet:
                break            # two empty rounds, ``quiet_s`` apart
            quiet = True
            time.sleep(quiet_s)
        self.drained += taken
        return taken

    def _record_drained(self, topic: str, data: bytes, info) -> None:
        now, sent = self._times(info)
        with self._lock:
            self._write(topic, self._sim_log_ns(topic, data) if self._sim_time else now,
                        data, sent)

    def close(self) -> List:
        """Stop subscribing, drain the queue, finish the open segment; the segment paths."""
        with self._lock:                # a tapped publish in another thread sees it
            if self._closed:
                return self.segments
            self._closed = True
        self.drain()
        for sub in list(self._subs.values()):
            try:
                self.destroy_subscription(sub)
            except Exception:  # noqa: BLE001 - the context may already be shut down
                pass
        self._subs.clear()
        segments = self._writer.close()
        w = self._writer
        msg = (f'finished {len(segments)} segment(s) in {w.base}: {w.written} messages '
               f'written, {w.dropped} dropped')
        try:
            if w.error or w.dropped:
                self.get_logger().warning(msg + (f'; {w.error}' if w.error else ''))
            else:
                self.get_logger().info(msg)
        except Exception:  # noqa: BLE001 - logging after rclpy shutdown
            print(msg)
        return segments


def main(args=None):
    return run_node(McapRecorder, args)


if __name__ == '__main__':
    import sys
    sys.exit(main())
