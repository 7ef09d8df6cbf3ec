"""
The recorder as its own process: SIGTERM / SIGINT finish the file, SIGKILL loses little.

SIGKILL costs at most the open segment (and that one keeps its flushed chunks).

The ROS wheels' bootstrapper re-executes the interpreter with ``execve`` at start, which keeps
the PID, so the Popen PID is the recorder's; the test waits until the recorder has matched
the publisher (it is past start-up and has its signal handlers, and its /diagnostics count a
received sentinel message) before signalling.
"""
import os
import signal
import subprocess
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Twist
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rosbags.highlevel import AnyReader

from trampoline_quadruped.cli import main as cli_main
from trampoline_quadruped.recording import reader
from trampoline_quadruped.ros import qos as contract


@pytest.fixture
def ctx():
    context = rclpy.Context()
    rclpy.init(context=context)
    yield context
    rclpy.shutdown(context=context)


def start_recorder(out, *extra):
    cmd = [sys.executable, '-m', 'trampoline_quadruped.nodes.mcap_recorder', '--ros-args',
           '-p', f'output:={out}', '-p', 'topics:=[/cmd_vel]', '-p', 'flush_period:=0.2',
           '-p', 'max_duration:=1.0', *extra]
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            env=dict(os.environ))


def publish_until_signal(ctx, proc, sig, seconds=2.6):
    """Publish Twist(linear.x = i) at 200 Hz, send ``sig`` after ``seconds``; return count."""
    node = Node('signal_publisher', context=ctx)
    pub = node.create_publisher(Twist, '/cmd_vel', contract.RELIABLE)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    end = time.monotonic() + 30.0
    while pub.get_subscription_count() < 1 and time.monotonic() < end:
        assert proc.poll() is None, proc.stdout.read().decode()
        ex.spin_once(timeout_sec=0.05)
    assert pub.get_subscription_count() >= 1, 'recorder never subscribed'
    # Matched on our side is not matched on the recorder's (DDS matches per side), and a
    # volatile reader misses what is sent in between. Sentinels (linear.x = -1) until the
    # recorder's /diagnostics count one received: the link is up both ways.
    received = []

    def on_diag(msg):
        for st in msg.status:
            if st.name.startswith('mcap_recorder'):
                received.extend(int(kv.value) for kv in st.values if kv.key == 'received')
    node.create_subscription(DiagnosticArray, '/diagnostics', on_diag, 10)
    while not any(received) and time.monotonic() < end:
        assert proc.poll() is None, proc.stdout.read().decode()
        msg = Twist()
        msg.linear.x = -1.0
        pub.publish(msg)
        ex.spin_once(timeout_sec=0.005)
    assert any(received), 'the recorder never reported a received message'
    n = 0
    stop_at = time.monotonic() + seconds
    while time.monotonic() < stop_at:
        msg = Twist()
        msg.linear.x = float(n)
        pub.publish(msg)
        n += 1
        ex.spin_once(timeout_sec=0.005)
    proc.send_signal(sig)
    try:
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    ex.remove_node(node)
    node.destroy_node()
    return n


def recorded_values(paths):
    values = []
    for p in paths:
        with AnyReader([p]) as r:
            values += [r.deserialize(raw, c.msgtype).linear.x for c, _, raw in r.messages()]
    return [v for v in values if v >= 0.0]  # without the sentinels


@pytest.mark.parametrize('sig', [signal.SIGTERM, signal.SIGINT])
def test_sigterm_and_sigint_finish_the_file(ctx, tmp_path, sig):
    out = tmp_path / 'term.mcap'
    proc = start_recorder(out)
    sent = publish_until_signal(ctx, proc, sig)
    log = proc.stdout.read().decode()
    assert proc.returncode == 0, log
    assert 'finished' in log and '0 dropped' in log
    assert not list(tmp_path.glob('*.part')), 'a segment was left unfinished'
    info = reader.bag_info(out)
    assert len(info.segments) >= 2, 'expected rotation by duration (1 s)'
    assert all(s.complete and not s.problem for s in info.segments)
    values = recorded_values(reader.segment_paths(out))
    # reliable and matched before the first message: nothing lost up to the signal
    assert values[0] == 0.0 and values == [float(i) for i in range(len(values))]
    assert len(values) >= 0.9 * sent


def test_sigkill_costs_at_most_the_open_segment(ctx, tmp_path, capsys):
    out = tmp_path / 'kill.mcap'
    proc = start_recorder(out)
    sent = publish_until_signal(ctx, proc, signal.SIGKILL)
    assert proc.returncode == -signal.SIGKILL
    files = reader.segment_paths(out)
    finished = [p for p in files if p.name.endswith('.mcap')]
    parts = [p for p in files if p.name.endswith('.part')]
    assert len(finished) >= 1 and len(parts) == 1
    info = reader.bag_info(out)
    for seg in info.segments:
        if seg.path in finished:
            assert seg.complete and not seg.problem
        else:
            assert seg.unfinished and seg.problem.startswith('unfinished')
    assert cli_main.main(['bag', 'info', str(out)]) == 1
    assert 'UNFINISHED' in capsys.readouterr().out
    values = recorded_values(finished)
    assert values == [float(i) for i in range(len(values))]
    total = [s.message_count for s in info.segments]
    # the open segment keeps what was flushed (every 0.2 s): at most ~1.2 s is lost
    assert sum(total) >= sent - 1.3 * 200
