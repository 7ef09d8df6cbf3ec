"""Real-rclpy tests of sim_bridge lockstep: a tiny fake controller answers each tick."""
import time

from geometry_msgs.msg import PolygonStamped
import numpy as np
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import Imu, JointState

from trampoline_quadruped.core.robot import load_robot_config
from trampoline_quadruped.nodes.sim_bridge import SimBridge
from trampoline_quadruped.ros.conversions import array_to_polygon, stamp_to_ns
from trampoline_quadruped.ros.qos import (CLOCK, FOOT_CONTACTS, FOOT_POSITIONS, IMU,
                                          JOINT_STATES, RELIABLE, SENSOR)


class FakeController(Node):
    """Answers each /imu/data with the nominal stance stamped like the sample."""

    def __init__(self, skip_every: int = 0, **kwargs):
        super().__init__('fake_controller', **kwargs)
        self.feet = load_robot_config().nominal_stance
        self.skip_every = skip_every
        self.imu_stamps = []
        self.contact_stamps = []
        self.clock_ns = []
        self.joint_msgs = 0
        self.answered = 0
        self.pub = self.create_publisher(PolygonStamped, FOOT_POSITIONS, RELIABLE)
        self.create_subscription(Imu, IMU, self._on_imu, SENSOR)
        self.create_subscription(JointState, FOOT_CONTACTS,
                                 lambda m: self.contact_stamps.append(
                                     stamp_to_ns(m.header.stamp)), SENSOR)
        self.create_subscription(JointState, JOINT_STATES, self._on_joints, RELIABLE)
        self.create_subscription(ClockMsg, CLOCK,
                                 lambda m: self.clock_ns.append(stamp_to_ns(m.clock)),
                                 RELIABLE)

    def _on_joints(self, msg):
        assert len(msg.name) == 12 and len(msg.position) == 12
        self.joint_msgs += 1

    def _on_imu(self, msg):
        ns = stamp_to_ns(msg.header.stamp)
        self.imu_stamps.append(ns)
        n = len(self.imu_stamps)
        if self.skip_every and n > 20 and n % self.skip_every == 0:
            return  # pretend to be too slow for this tick
        self.pub.publish(array_to_polygon(self.feet, msg.header.stamp))
        self.answered += 1


def _spin(ctx, nodes, until, timeout_s):
    ex = SingleThreadedExecutor(context=ctx)
    for n in nodes:
        ex.add_node(n)
    t0 = time.monotonic()
    try:
        while not until() and time.monotonic() - t0 < timeout_s:
            ex.spin_once(timeout_sec=0.01)
    finally:
        for n in nodes:
            ex.remove_node(n)
        ex.shutdown()


def _bridge(ctx, **params):
    overrides = [Parameter('trampoline', value='plate'),
                 Parameter('lockstep_deadline', value=params.pop('deadline', 0.2))]
    overrides += [Parameter(k, value=v) for k, v in params.items()]
    return SimBridge(context=ctx, parameter_overrides=overrides)


def test_lockstep_answered_ticks_advance_without_misses(ros_context):
    ctx = ros_context
    bridge = _bridge(ctx)
    fake = FakeController(context=ctx)
    try:
        _spin(ctx, [bridge, fake], lambda: bridge.ticks >= 100, timeout_s=60.0)
        assert bridge.ticks >= 100
        assert bridge.missed_ticks == 0
        assert bridge.answered_ticks == bridge.ticks
        # every tick k was published once with stamp k * 5 ms, clock first
        stamps = np.array(fake.imu_stamps[:100])
        np.testing.assert_array_equal(stamps, np.arange(100) * 5_000_000)
        assert fake.contact_stamps[:100] == fake.imu_stamps[:100]
        assert fake.clock_ns[:100] == fake.imu_stamps[:100]
        assert fake.joint_msgs >= 100
        assert abs(bridge.sim_time_s - bridge.ticks * 0.005) < 1e-9
        assert bridge.rtf > 0.0
        assert not bridge.tipped  # the stance holds on the plate
        level, _, values = bridge.status()
        assert values['missed_ticks'] == 0 and values['model'] == 'plate'
    finally:
        bridge.close()
        bridge.destroy_node()
        fake.destroy_node()


def test_lockstep_counts_misses_when_the_controller_does_not_answer(ros_context):
    ctx = ros_context
    bridge = _bridge(ctx, deadline=0.02)
    fake = FakeController(skip_every=10, context=ctx)
    try:
        _spin(ctx, [bridge, fake], lambda: bridge.ticks >= 120, timeout_s=60.0)
        assert bridge.ticks >= 120
        skipped = len(fake.imu_stamps) - fake.answered
        assert skipped >= 5
        # each unanswered tick is stepped anyway (held command) and counted; an answer that
        # came after the deadline is a miss too (and counted as a stale answer); the last
        # published tick may still be pending
        late = bridge.stale_answers
        assert bridge.missed_ticks in (skipped + late, skipped + late - 1)
        assert bridge.answered_ticks + bridge.missed_ticks == bridge.ticks
        # time still advances one tick per step, never repeats after the start
        stamps = np.array(fake.imu_stamps)
        assert np.all(np.diff(stamps) == 5_000_000)
    finally:
        bridge.close()
        bridge.destroy_node()
        fake.destroy_node()


def test_no_controller_holds_tick_zero_during_grace_then_runs_open_loop(ros_context):
    ctx = ros_context
    bridge = _bridge(ctx, deadline=0.01, startup_grace=0.3)
    try:
        _spin(ctx, [bridge], lambda: bridge.ticks >= 10, timeout_s=30.0)
        assert bridge.ticks >= 10
        assert bridge.answered_ticks == 0
        assert bridge.missed_ticks == bridge.ticks
    finally:
        bridge.close()
        bridge.destroy_node()


def test_bad_foot_positions_rejected_and_counted(ros_context):
    ctx = ros_context
    bridge = _bridge(ctx, deadline=0.05, startup_grace=0.0)
    node = Node('bad_publisher', context=ctx)
    pub = node.create_publisher(PolygonStamped, FOOT_POSITIONS, RELIABLE)
    try:
        msg = array_to_polygon(np.zeros((4, 3)), bridge.get_clock().now().to_msg())
        msg.polygon.points = msg.polygon.points[:3]  # 3 points: malformed
        t0 = time.monotonic()

        def until():
            if time.monotonic() - t0 > 0.2:
                pub.publish(msg)
            return bridge.rejected >= 1
        _spin(ctx, [bridge, node], until, timeout_s=20.0)
        assert bridge.rejected >= 1
        assert 'rejected' in bridge.last_error
    finally:
        bridge.close()
        bridge.destroy_node()
        node.destroy_node()


def test_the_imperfection_draw_is_logged_in_diagnostics_and_follows_the_seed(ros_context):
    bridges = [SimBridge(context=ros_context, parameter_overrides=[
        Parameter('seed', value=s), Parameter('startup_grace', value=0.0)]) for s in (5, 5, 6)]
    try:
        values = [b.status()[2] for b in bridges]
        keys = [k for k in values[0] if k.startswith('imperfection.')]
        assert 'imperfection.com_offset' in keys and 'imperfection.joint_zero' in keys
        assert values[0]['ideal'] is False and values[0]['imperfection.seed'] == '5'
        assert all(values[0][k] == values[1][k] for k in keys)
        assert values[0]['imperfection.joint_zero'] != values[2]['imperfection.joint_zero']
    finally:
        for b in bridges:
            b.close()
            b.destroy_node()


def test_realtime_counts_a_step_late_only_well_after_its_deadline(ros_context):
    # Synthetic wall-clock times: the steady timer wakes just after a deadline (on time),
    # or the answer comes 2 ms after it (late: counted), or never (missed after a period).
    bridge = _bridge(ros_context, realtime=True)
    try:
        dt = bridge.dt_ns * 1e-9
        # in the past of the real steady clock, which each step's publish stamps
        # (_sent_at): the ticks after the last one asserted here wait for their answers
        t0 = time.monotonic() - 1000.0
        bridge._wall_first, bridge._sent_at = t0, t0
        bridge._latest_cmd_ns = bridge._t_ns()           # tick 0 answered
        bridge._realtime_advance(t0 + dt + 0.0001)       # 0.1 ms after its deadline
        assert (bridge.ticks, bridge.late_steps, bridge.missed_ticks) == (1, 0, 0)
        bridge._latest_cmd_ns = bridge._t_ns()           # tick 1 answered late
        bridge._realtime_advance(t0 + 2 * dt + 0.002)    # 2 ms after its deadline
        assert (bridge.ticks, bridge.late_steps, bridge.missed_ticks) == (2, 1, 0)
        bridge._sent_at = t0 + 2 * dt + 0.002            # tick 2 never answered
        bridge._realtime_advance(t0 + 3 * dt + 0.001)    # due, but waits for its answer
        assert bridge.ticks == 2
        bridge._realtime_advance(t0 + 3 * dt + 0.002 + dt)   # a period unanswered
        assert (bridge.ticks, bridge.late_steps, bridge.missed_ticks) == (3, 1, 1)

        # The deadlines lie on the steady timer's schedule: a callback 2 ms late (3 ms
        # to its next call) anchors them 2 ms earlier, where the timer was due.
        class _Timer:
            def time_until_next_call(self):
                return 3_000_000
        real, bridge._timer = bridge._timer, _Timer()
        try:
            assert abs(bridge._timer_phase(50.0) - (50.0 - 0.002)) < 1e-12
        finally:
            bridge._timer = real
    finally:
        bridge.close()
        bridge.destroy_node()
