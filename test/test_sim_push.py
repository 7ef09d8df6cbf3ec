"""Pushes on the twin: World.start_push, the schedule format, /sim/push through the graph."""
import math
import os
from pathlib import Path
import subprocess
import sys
import time

from geometry_msgs.msg import WrenchStamped
import numpy as np
import pytest
from rclpy.parameter import Parameter

from trampoline_quadruped.cli.push import bridge_subscribed
from trampoline_quadruped.core.attitude import quat_to_rpy
from trampoline_quadruped.core.robot import load_robot_config
from trampoline_quadruped.nodes.sim_bridge import parse_push_schedule, SimBridge
from trampoline_quadruped.ros.qos import RELIABLE, SIM_PUSH
from trampoline_quadruped.sim import closed_loop
from trampoline_quadruped.sim.config import load_sim_config
from trampoline_quadruped.sim.world import Push, World

ROOT = Path(__file__).resolve().parents[1]
HOPPING = str(ROOT / 'config' / 'hopping.yaml')
#: the push starts late in a stance (seed 0, the imperfect twin): it meets the take-off, so
#: the pitch kick shows (pushed at 2.5 s it meets a landing and the bed absorbs most of it:
#: 1.5 deg instead of 6 deg, measured)
T_PUSH = 2.6


def test_push_format_parses_and_refuses_clearly():
    p = Push.parse('2.5, 0, 0, 0, 0, 1.5, 0, 0.1, base_link')
    assert (p.t_s, p.torque, p.duration_s, p.frame) == (2.5, (0.0, 1.5, 0.0), 0.1,
                                                        'base_link')
    assert Push.parse('1,10,0,0,0,0,0,0.05').frame == 'world'
    for bad in ('1,2,3', '1,0,0,0,0,0,0,0', '-1,0,0,0,0,0,0,0.1', '1,nan,0,0,0,0,0,0.1',
                '1,0,0,0,0,0,0,0.1,map'):
        with pytest.raises(ValueError, match='push'):
            Push.parse(bad)
    with pytest.raises(ValueError, match=r'push_schedule\[1\]'):
        parse_push_schedule('1,0,0,0,0,0,0,0.1; oops')
    assert [p.t_s for p in parse_push_schedule('2,0,0,0,0,0,0,0.1;1,0,0,0,0,0,0,0.1;')] == \
        [1.0, 2.0]
    assert parse_push_schedule('') == []


def test_base_link_push_is_rotated_into_the_world():
    robot = load_robot_config()
    w = World(robot, load_sim_config().with_ideal(True))
    try:
        yaw = math.pi / 2
        w.set_base_state(quat=[0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)])
        w.start_push(Push(0.0, (10.0, 0.0, 0.0), (0.0, 1.0, 0.0), 0.05, 'base_link'))
        np.testing.assert_allclose(w._push_force, [0.0, 10.0, 0.0], atol=1e-9)
        np.testing.assert_allclose(w._push_torque, [-1.0, 0.0, 0.0], atol=1e-9)
        assert w.push_active
        w.step_ticks(10)
        assert not w.push_active
    finally:
        w.close()


def test_closed_loop_recovers_from_a_pitch_push_with_balance_on():
    """The imperfect twin (defaults), 1 N m nose-down for 0.1 s while hopping: it recovers."""
    params = closed_loop.controller_params([HOPPING])
    rec = closed_loop.run_with_pushes(
        4.5, params, pushes=[Push(T_PUSH, (0.0, 0.0, 0.0), (0.0, 1.0, 0.0), 0.1, 'base_link')])
    pitch = np.abs(np.degrees(rec.rpy[:, 1]))
    before = pitch[(rec.t > T_PUSH - 1.0) & (rec.t < T_PUSH)].max()
    after = pitch[(rec.t >= T_PUSH) & (rec.t < T_PUSH + 1.0)].max()
    assert not rec.tipped
    assert after > max(3.0, 2.0 * before)           # the push shows
    assert pitch[rec.t > T_PUSH + 1.0].max() < 0.7 * after    # and dies down


def _wrench(frame, torque_y=0.0, force_x=0.0, sec=0):
    m = WrenchStamped()
    m.header.frame_id = frame
    m.header.stamp.sec = sec
    m.wrench.torque.y = torque_y
    m.wrench.force.x = force_x
    return m


def test_bridge_applies_and_rejects_pushes(ros_context):
    ctx = ros_context
    bridge = SimBridge(context=ctx, parameter_overrides=[
        Parameter('trampoline', value='plate'), Parameter('ideal', value=True),
        Parameter('lockstep_deadline', value=0.005), Parameter('startup_grace', value=0.0),
        Parameter('push_duration', value=0.05),
        Parameter('push_schedule', value='0.5,0,0,0,0,0.5,0,0.05')])
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    node = Node('pusher', context=ctx)
    pub = node.create_publisher(WrenchStamped, SIM_PUSH, RELIABLE)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(bridge)
    ex.add_node(node)
    try:
        assert bridge.world.ideal
        level, _, values = bridge.status()
        assert values['ideal'] is True and values['pushes_pending'] == 1
        t0 = time.monotonic()
        while pub.get_subscription_count() == 0 and time.monotonic() - t0 < 10:
            ex.spin_once(timeout_sec=0.01)
        pub.publish(_wrench('map', 1.0))                     # unknown frame
        pub.publish(_wrench('base_link', float('nan')))      # non-finite
        pub.publish(_wrench('odom', force_x=5.0))            # applied at the next tick
        pub.publish(_wrench('base_link', 0.5, sec=1))        # at t = 1 s
        t0 = time.monotonic()
        while (bridge.sim_time_s < 1.2 or bridge.pushes_rejected < 2) \
                and time.monotonic() - t0 < 60:
            ex.spin_once(timeout_sec=0.01)
        assert bridge.pushes_rejected == 2
        assert bridge.pushes_applied == 3                    # schedule + 2 from the topic
        assert 'rejected' in bridge.last_error
        _, _, values = bridge.status()
        assert values['pushes_applied'] == 3 and 'base_link' in values['last_push']
    finally:
        ex.shutdown()
        bridge.close()
        bridge.destroy_node()
        node.destroy_node()


def test_bridge_refuses_a_bad_schedule(ros_context):
    with pytest.raises(ValueError, match='push_schedule'):
        SimBridge(context=ros_context, parameter_overrides=[
            Parameter('trampoline', value='plate'),
            Parameter('push_schedule', value='1,2,3')])
    with pytest.raises(ValueError, match=r"cmd_schedule\[1\] '3,2,0,0,0'"):
        SimBridge(context=ros_context, parameter_overrides=[
            Parameter('trampoline', value='plate'),
            Parameter('cmd_schedule', value='1,2,0,0.3,0; 3,2,0,0,0')])


def test_push_on_sim_push_through_the_graph_shows_and_recovers(tmp_path, ros_context):
    """`trampoline run` (imperfections on, balance on, lockstep); a 1 N m pitch push."""
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rosgraph_msgs.msg import Clock as ClockMsg

    from trampoline_quadruped.recording.reader import decode_messages
    bag = tmp_path / 'push.mcap'
    # the twin holds tick 0 for 3 s (wall) so this test's node is connected before it runs
    hold = tmp_path / 'hold.yaml'
    hold.write_text('sim_bridge:\n  ros__parameters:\n    min_imu_subscribers: 99\n'
                    '    startup_grace: 3.0\n')
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get('PYTHONPATH', ''))
    proc = subprocess.Popen(
        [sys.executable, '-m', 'trampoline_quadruped.cli.main', 'run', '--mode', 'sim',
         '--params', HOPPING, '--params', str(hold), '--duration', '4.5', '--quiet',
         '--record', str(bag)],
        cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    node = Node('test_pusher', context=ros_context)
    clock = []
    try:
        pub = node.create_publisher(WrenchStamped, SIM_PUSH, RELIABLE)
        node.create_subscription(ClockMsg, '/clock', lambda m: clock.append(
            m.clock.sec + m.clock.nanosec * 1e-9), RELIABLE)
        ex = SingleThreadedExecutor(context=ros_context)
        ex.add_node(node)
        t0 = time.monotonic()
        # the recorder subscribes too: wait for sim_bridge's own subscription and its clock
        while not (bridge_subscribed(node) and pub.get_subscription_count() >= 2 and clock) \
                and time.monotonic() - t0 < 60:
            ex.spin_once(timeout_sec=0.02)
        assert bridge_subscribed(node) and clock, 'sim_bridge never subscribed to /sim/push'
        # stamped ahead of the twin's clock: it starts at that sim time, whenever it arrives
        t_push = T_PUSH
        assert clock[-1] < 2.0, f'the twin ran ahead of the test ({clock[-1]:.2f} s)'
        pub.publish(_stamped(t_push))
        t1 = time.monotonic()
        while time.monotonic() - t1 < 0.5:
            ex.spin_once(timeout_sec=0.05)
        out, _ = proc.communicate(timeout=240)
        ex.shutdown()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        node.destroy_node()
    assert proc.returncode == 0, out
    pushes = [m for topic, _, _, m in decode_messages(bag, ['/sim/push'])]
    assert len(pushes) == 1 and pushes[0].wrench.torque.y == 1.0
    t, pitch = [], []
    for _, _, _, m in decode_messages(bag, ['/sim/odom']):
        t.append(m.header.stamp.sec + m.header.stamp.nanosec * 1e-9)
        o = m.pose.pose.orientation
        pitch.append(abs(math.degrees(quat_to_rpy((o.x, o.y, o.z, o.w))[1])))
    t, pitch = np.array(t), np.array(pitch)
    before = pitch[(t > t_push - 1.0) & (t < t_push)].max()
    after = pitch[(t >= t_push) & (t < t_push + 1.0)].max()
    assert after > max(3.0, 2.0 * before), (t_push, before, after)
    assert pitch[t > t_push + 1.0].max() < 0.7 * after, (after, pitch[t > t_push + 1.0].max())
    assert pitch.max() < math.degrees(0.6)                # no tip


def _stamped(t_s):
    m = _wrench('base_link', 1.0)
    m.header.stamp.sec = int(t_s)
    m.header.stamp.nanosec = int(round((t_s - int(t_s)) * 1e9))
    return m
