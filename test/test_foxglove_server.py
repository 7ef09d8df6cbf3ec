"""
foxglove_server against a WebSocket client speaking the Foxglove protocol (``websockets``).

serverInfo, advertise (cdr channels with ros2msg schemas), subscribe, and binary message
frames whose payload decodes to the right type with the right log time: a forwarded
``/joint_states``, the latched ``/robot_description``, and ``/tf`` (forwarded, or computed
by the server where tf2_msgs is absent), decoded with rosbags from the advertised schema.
"""
import json
import struct
import threading
import time

import pytest
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message
from rosbags.typesys import get_types_from_msg, get_typestore, Stores
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from trampoline_quadruped.nodes.foxglove_server import FoxgloveServer
from trampoline_quadruped.nodes.state_publisher import StatePublisher
from trampoline_quadruped.ros import qos
from trampoline_quadruped.ros.spin import make_executor
from trampoline_quadruped.sim.urdf import joint_names

websockets_sync = pytest.importorskip('websockets.sync.client')
pytest.importorskip('foxglove')

STAMP_NS = 12_000_000_000


class Spinner:
    """Spin nodes on a background thread while the test talks WebSocket."""

    def __init__(self, context, nodes):
        self.executor = make_executor(context)
        self.nodes = nodes
        for n in nodes:
            self.executor.add_node(n)
        self.stop = threading.Event()
        self.lock = threading.Lock()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self):
        while not self.stop.is_set():
            with self.lock:
                self.executor.spin_once(timeout_sec=0.01)

    def close(self):
        self.stop.set()
        self.thread.join(5.0)
        for n in self.nodes:
            self.executor.remove_node(n)
            close = getattr(n, 'close', None)
            if close is not None:
                close()
            n.destroy_node()
        self.executor.shutdown()


class Client:
    """A minimal Foxglove WebSocket client."""

    def __init__(self, port, subprotocol):
        self.ws = websockets_sync.connect(f'ws://127.0.0.1:{port}',
                                          subprotocols=[subprotocol], open_timeout=10)
        self.channels = {}
        self.server_info = None

    def recv(self, timeout=1.0):
        try:
            return self.ws.recv(timeout=timeout)
        except TimeoutError:
            return None

    def handle_text(self, raw):
        msg = json.loads(raw)
        if msg['op'] == 'serverInfo':
            self.server_info = msg
        elif msg['op'] == 'advertise':
            for ch in msg['channels']:
                self.channels[ch['topic']] = ch
        elif msg['op'] == 'unadvertise':
            for cid in msg['channelIds']:
                self.channels = {t: c for t, c in self.channels.items() if c['id'] != cid}
        return msg

    def wait_channels(self, topics, timeout_s=15.0):
        end = time.monotonic() + timeout_s
        while not set(topics) <= set(self.channels) and time.monotonic() < end:
            raw = self.recv()
            if isinstance(raw, str):
                self.handle_text(raw)
        return set(topics) <= set(self.channels)

    def subscribe(self, subs):
        self.ws.send(json.dumps({'op': 'subscribe', 'subscriptions': [
            {'id': sid, 'channelId': self.channels[topic]['id']}
            for sid, topic in subs.items()]}))

    def messages(self, want, timeout_s=15.0):
        """Collect binary message frames until ``want(frames)`` is true."""
        frames = []
        end = time.monotonic() + timeout_s
        while not want(frames) and time.monotonic() < end:
            raw = self.recv(0.5)
            if isinstance(raw, str):
                self.handle_text(raw)
            elif raw is not None:
                assert raw[0] == 0x01, f'unexpected binary opcode {raw[0]}'
                sid, log_time = struct.unpack_from('<IQ', raw, 1)
                frames.append((sid, log_time, raw[13:]))
        return frames

    def close(self):
        self.ws.close()


def test_serves_contract_topics_to_a_websocket_client(ros_context):
    server = FoxgloveServer(context=ros_context, parameter_overrides=[
        Parameter('port', value=0), Parameter('discovery_period', value=0.1)])
    sp = StatePublisher(context=ros_context)
    talker = Node('fox_talker', context=ros_context)
    joints = talker.create_publisher(JointState, qos.JOINT_STATES, qos.RELIABLE)
    sent = []

    def tick():
        k = len(sent)
        m = JointState()
        ns = STAMP_NS + k * 5_000_000
        m.header.stamp.sec, m.header.stamp.nanosec = divmod(ns, 1_000_000_000)
        m.name = list(joint_names())
        m.position = [0.01 * k] * 12
        joints.publish(m)
        sent.append(ns)

    talker.create_timer(0.02, tick)
    spinner = Spinner(ros_context, [server, sp, talker])
    # foxglove-sdk 0.30 speaks foxglove.sdk.v1 (it refuses the older foxglove.websocket.v1).
    client = Client(server.port, 'foxglove.sdk.v1')
    try:
        assert client.wait_channels([qos.JOINT_STATES, qos.ROBOT_DESCRIPTION, qos.TF,
                                     qos.TF_STATIC]), sorted(client.channels)
        info = client.server_info
        assert info is not None and info['name'] == 'trampoline_quadruped'
        js = client.channels[qos.JOINT_STATES]
        assert (js['encoding'], js['schemaName'], js['schemaEncoding']) == (
            'cdr', 'sensor_msgs/msg/JointState', 'ros2msg')
        assert js['schema'].startswith('# This is a message that holds data')
        client.subscribe({1: qos.JOINT_STATES, 2: qos.ROBOT_DESCRIPTION, 3: qos.TF,
                          4: qos.TF_STATIC})
        frames = client.messages(lambda f: {1, 2, 3, 4} <= {sid for sid, _, _ in f}
                                 and sum(1 for sid, _, _ in f if sid == 3) >= 3)
    finally:
        client.close()
        spinner.close()
    by_sid = {}
    for sid, log_time, payload in frames:
        by_sid.setdefault(sid, []).append((log_time, payload))
    assert {1, 2, 3, 4} <= set(by_sid), sorted(by_sid)
    for log_time, payload in by_sid[1]:
        msg = deserialize_message(payload, JointState)
        stamp = msg.header.stamp.sec * 10 ** 9 + msg.header.stamp.nanosec
        assert stamp in sent and log_time == stamp          # forwarded bytes, stamp time
        assert list(msg.name) == list(joint_names())
        assert msg.position[0] == pytest.approx(0.01 * sent.index(stamp))
    urdf = deserialize_message(by_sid[2][0][1], String).data
    assert urdf == sp.urdf
    # /tf with the advertised schema text, read by rosbags (not our decoder).
    store = get_typestore(Stores.EMPTY)
    store.register(get_types_from_msg(client.channels[qos.TF]['schema'],
                                      'tf2_msgs/msg/TFMessage'))
    for log_time, payload in by_sid[3]:
        tf = store.deserialize_cdr(payload, 'tf2_msgs/msg/TFMessage')
        assert len(tf.transforms) == 12
        stamps = {t.header.stamp.sec * 10 ** 9 + t.header.stamp.nanosec for t in tf.transforms}
        assert stamps == {log_time} and log_time in sent
    static = store.deserialize_cdr(by_sid[4][0][1], 'tf2_msgs/msg/TFMessage')
    assert 'imu_link' in {t.child_frame_id for t in static.transforms}


def test_idle_server_subscribes_nothing_and_bad_port_is_an_error(ros_context):
    server = FoxgloveServer(context=ros_context, parameter_overrides=[
        Parameter('port', value=0), Parameter('discovery_period', value=0.1)])
    talker = Node('fox_idle_talker', context=ros_context)
    pub = talker.create_publisher(JointState, qos.JOINT_STATES, qos.RELIABLE)
    ex = make_executor(ros_context)
    ex.add_node(server)
    ex.add_node(talker)
    try:
        end = time.monotonic() + 10.0
        while qos.JOINT_STATES not in server._topics and time.monotonic() < end:
            ex.spin_once(timeout_sec=0.05)
        assert qos.JOINT_STATES in server._topics          # advertised ...
        assert pub.get_subscription_count() == 0          # ... but not subscribed
        with pytest.raises(ValueError, match='cannot serve'):
            FoxgloveServer(context=ros_context, parameter_overrides=[
                Parameter('port', value=server.port)])
    finally:
        for n in (server, talker):
            ex.remove_node(n)
            if hasattr(n, 'close'):
                n.close()
            n.destroy_node()
        ex.shutdown()


def test_executables_start_and_stop_cleanly(tmp_path, ros_context):
    import os
    import signal
    import subprocess
    import sys
    procs = {name: subprocess.Popen(
        [sys.executable, '-m', f'trampoline_quadruped.nodes.{name}', '--ros-args', *args],
        cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        env=dict(os.environ))
        for name, args in (('state_publisher', []), ('foxglove_server', ['-p', 'port:=0']))}
    observer = Node('viz_observer', context=ros_context)
    try:
        end = time.monotonic() + 60.0
        while time.monotonic() < end and not set(procs) <= set(observer.get_node_names()):
            time.sleep(0.2)
        assert set(procs) <= set(observer.get_node_names())
        for (name, p), sig in zip(procs.items(), (signal.SIGINT, signal.SIGTERM)):
            assert p.poll() is None, f'{name} exited early:\n{p.communicate()[0]}'
            p.send_signal(sig)
        for name, p in procs.items():
            out, _ = p.communicate(timeout=20)
            assert p.returncode == 0 and 'Traceback' not in out, f'{name}:\n{out}'
        bad = subprocess.run(
            [sys.executable, '-m', 'trampoline_quadruped.nodes.foxglove_server', '--ros-args',
             '-p', 'port:=70000'], capture_output=True, text=True, timeout=60, cwd=tmp_path)
        assert bad.returncode == 2 and 'Traceback' not in bad.stderr, bad.stderr
    finally:
        observer.destroy_node()
        for p in procs.values():
            if p.poll() is None:
                p.kill()
