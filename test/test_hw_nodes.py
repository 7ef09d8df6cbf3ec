"""The real driver nodes against simulated devices on ptys (real rclpy, private contexts)."""
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Point32, PolygonStamped
import numpy as np
import pytest
import rclpy
from rclpy.parameter import Parameter
from sensor_msgs.msg import Imu, JointState
from std_srvs.srv import Trigger

from trampoline_quadruped.core.attitude import quat_to_rpy, rpy_to_quat
from trampoline_quadruped.core.kinematics import LegKinematics
from trampoline_quadruped.core.robot import load_robot_config
from trampoline_quadruped.hw import witmotion
from trampoline_quadruped.hw.servo_bus import ServoMap
from trampoline_quadruped.hw.simulators import (FootSwitchSimulator, ImuSimulator,
                                                ServoBusSimulator)
from trampoline_quadruped.nodes.foot_switch_driver import FootSwitchDriver
from trampoline_quadruped.nodes.imu_driver import ImuDriver
from trampoline_quadruped.nodes.servo_bus_driver import ServoBusDriver
from trampoline_quadruped.ros.conversions import array_to_polygon, stamp_to_ns
from trampoline_quadruped.ros.qos import RELIABLE, SENSOR
from trampoline_quadruped.ros.spin import spin_nodes

ERROR = 2


class Graph:
    """Spin driver + listener in a thread; collect messages."""

    def __init__(self, ctx, driver):
        self.ctx = ctx
        self.driver = driver
        self.node = rclpy.create_node('hw_test_listener', context=ctx)
        self.msgs = {}
        self._stop = threading.Event()
        self.sub('/diagnostics', DiagnosticArray, RELIABLE)

    def sub(self, topic, typ, qos):
        self.msgs[topic] = []
        self.node.create_subscription(
            typ, topic, lambda m: self.msgs[topic].append((time.monotonic(), m)), qos)

    def start(self):
        self._thread = threading.Thread(target=spin_nodes, args=(
            [self.driver, self.node], self.ctx, self._stop), kwargs={'kind': 'single',
                                                                     'timeout_sec': 0.01})
        self._thread.start()
        return self

    def wait(self, cond, timeout):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if cond():
                return True
            time.sleep(0.01)
        return cond()

    def diag_levels(self, since=0.0):
        name = self.driver.get_name()
        return [m.status[0].level[0] for t, m in self.msgs['/diagnostics']
                if t >= since and m.status and m.status[0].name.startswith(name)]

    def stop(self):
        self._stop.set()
        self._thread.join(5.0)
        self.driver.close()
        self.driver.destroy_node()
        self.node.destroy_node()


@pytest.fixture
def imu_graph(ros_context):
    sim = ImuSimulator(200.0).start()
    mount = (0.0, 0.0, np.pi / 2)  # sensor yawed +90 deg in imu_link
    drv = ImuDriver(context=ros_context, parameter_overrides=[
        Parameter('port', value=sim.path), Parameter('mount_yaw', value=mount[2]),
        Parameter('angular_velocity_variance', value=1e-4),
        Parameter('configure_device', value=True)])
    g = Graph(ros_context, drv)
    g.sub('/imu/data', Imu, SENSOR)
    g.start()
    yield sim, g
    g.stop()
    sim.close()


def test_imu_200hz_mounting_stamps_and_config(imu_graph):
    sim, g = imu_graph
    q_body = rpy_to_quat(0.05, 0.2, 0.3)  # roll, pitch (nose down), yaw of the body
    q_mount = np.asarray(rpy_to_quat(0.0, 0.0, np.pi / 2))
    sim.quat = witmotion.quat_mul(q_body, q_mount)  # sensor orientation
    sim.gyro = np.array([0.5, 0.0, 0.0])  # sensor +x = imu_link +y: pitching at 0.5 rad/s
    assert g.wait(lambda: len(g.msgs['/imu/data']) >= 300, 5.0)
    msgs = [m for _, m in g.msgs['/imu/data'][-200:]]
    last = msgs[-1]
    assert last.header.frame_id == 'imu_link'
    rpy = quat_to_rpy([last.orientation.x, last.orientation.y, last.orientation.z,
                       last.orientation.w])
    np.testing.assert_allclose(rpy, [0.05, 0.2, 0.3], atol=2e-3)  # int16 quantisation
    assert last.angular_velocity.y == pytest.approx(0.5, abs=2e-3)
    assert abs(last.angular_velocity.x) < 2e-3
    assert last.angular_velocity_covariance[0] == pytest.approx(1e-4)
    assert list(last.orientation_covariance) == [0.0] * 9  # unknown per Imu.msg
    stamps = [stamp_to_ns(m.header.stamp) for m in msgs]
    assert all(b > a for a, b in zip(stamps, stamps[1:]))
    # Configuration sent on connect: rate 200 Hz (0x0B) and output content.
    assert (0x03, 0x0B) in sim.commands and (0x02, 0x20E) in sim.commands
    span = (stamps[-1] - stamps[0]) / 1e9
    print(f'imu rate {(len(stamps) - 1) / span:.1f} Hz')
    # Every quaternion was checked against the 0x53 angles of its burst, none rejected
    # (a tilted, yawed sensor: the two conventions agree); the counters are on /diagnostics.

    def diag_values():
        for _, m in reversed(g.msgs['/diagnostics']):
            if m.status and m.status[0].name.startswith('imu_driver'):
                return {kv.key: kv.value for kv in m.status[0].values}
        return {}
    assert g.wait(lambda: int(diag_values().get('angle_checked', 0)) > 100, 3.0), diag_values()
    v = diag_values()
    assert v['rejected_quat_norm'] == '0' and v['rejected_angle_mismatch'] == '0', v


def test_imu_reader_wakes_once_a_burst_on_a_paced_line(ros_context):
    # 115200 baud: the four frames of a burst come 0.95 ms apart, as on the real line
    sim = ImuSimulator(200.0)
    sim.baud = 115200.0
    sim.start()
    drv = ImuDriver(context=ros_context, parameter_overrides=[
        Parameter('port', value=sim.path), Parameter('configure_device', value=False)])
    g = Graph(ros_context, drv)
    g.sub('/imu/data', Imu, SENSOR)
    g.start()
    try:
        assert g.wait(lambda: drv.published >= 100, 5.0)
        r0, n0 = drv.transport.reads, drv.published
        assert g.wait(lambda: drv.published >= n0 + 200, 5.0)
        reads = (drv.transport.reads - r0) / (drv.published - n0)
        print(f'reads per sample {reads:.2f}')
        assert reads < 1.5                      # frame by frame it is 4
        assert drv.waiter.burst_reads > 150
        # nothing lost: at most the burst the port opened in was incomplete
        assert drv.parser.bad_checksum == 0 and drv.assembler.incomplete <= 1
    finally:
        g.stop()
        sim.close()


def test_imu_garbage_then_unplug_replug_reports_error_then_recovers(imu_graph):
    sim, g = imu_graph
    sim.garbage_every = 3
    assert g.wait(lambda: len(g.msgs['/imu/data']) >= 100, 5.0)
    assert g.driver.parser.resyncs > 0 or g.driver.parser.bad_checksum > 0
    sim.unplug()
    t_unplug = time.monotonic()
    assert g.wait(lambda: ERROR in g.diag_levels(t_unplug), 4.0)
    n = len(g.msgs['/imu/data'])
    sim.replug()
    t_replug = time.monotonic()
    assert g.wait(lambda: len(g.msgs['/imu/data']) > n + 100, 5.0)
    assert g.wait(lambda: 0 in g.diag_levels(t_replug + 0.5), 4.0)
    assert g.driver.transport.connects >= 2
    # Parsing during garbage never crashed the reader thread.
    assert g.driver.transport.callback_errors == 0


@pytest.fixture
def feet_graph(ros_context):
    sim = FootSwitchSimulator(1000.0).start()
    drv = FootSwitchDriver(context=ros_context, parameter_overrides=[
        Parameter('port', value=sim.path), Parameter('debounce', value=0.01)])
    g = Graph(ros_context, drv)
    g.sub('/foot_contacts', JointState, SENSOR)
    g.start()
    yield sim, g
    g.stop()
    sim.close()


def _contacts(g):
    return [(t, list(m.position)) for t, m in g.msgs['/foot_contacts']]


def test_foot_contacts_contract_and_debounce(feet_graph):
    sim, g = feet_graph
    assert g.wait(lambda: len(g.msgs['/foot_contacts']) >= 20, 4.0)
    m = g.msgs['/foot_contacts'][-1][1]
    assert list(m.name) == ['LF', 'RF', 'LH', 'RH'] and list(m.position) == [0.0] * 4
    assert list(m.effort) == []
    # RF chatters for 40 ms (every frame), then settles pressed; LH pressed cleanly.
    t0 = time.monotonic()
    sim.bounce(1, 0.04)
    sim.pressed[:] = [False, True, True, False]
    assert g.wait(lambda: _contacts(g)[-1][1] == [0.0, 1.0, 1.0, 0.0], 2.0)
    seen = [p for t, p in _contacts(g) if t >= t0]
    # While RF chattered it never read as contact (chatter period 1 ms < debounce 10 ms).
    first_rf = next(i for i, p in enumerate(seen) if p[1] == 1.0)
    assert all(p[1] == 1.0 for p in seen[first_rf:])
    t_lh = next(t for t, p in _contacts(g) if t >= t0 and p[2] == 1.0)
    t_rf = next(t for t, p in _contacts(g) if t >= t0 and p[1] == 1.0)
    # RF waited for the chatter to end (+ debounce): after LH. (The debounce time itself
    # runs on the board's clock and is checked in test_hw_protocols; receive times here
    # bunch up on a busy machine.)
    assert t_rf > t_lh
    print(f'foot contact latency (press -> topic, incl. 10 ms debounce) {1e3 * (t_lh - t0):.1f} '
          'ms')


def test_foot_switch_reader_wakes_about_once_a_debounce(feet_graph):
    sim, g = feet_graph                       # 1 kHz frames, debounce 10 ms, nothing moves
    drv = g.driver
    assert g.wait(lambda: drv.parser.frames > 200, 4.0)
    r0, f0 = drv.transport.reads, drv.parser.frames
    assert g.wait(lambda: drv.parser.frames > f0 + 500, 4.0)
    per_frame = (drv.transport.reads - r0) / (drv.parser.frames - f0)
    print(f'foot-switch reads per frame {per_frame:.3f}')
    assert per_frame < 0.3                    # once a frame before (1.0); ideal 0.1
    assert drv.parser.bad_crc == 0 and drv.parser.lost_frames == 0


def test_foot_switch_reader_covers_a_starved_timer(feet_graph):
    # The executor that runs the 200 Hz timer is behind (here: the timer stopped): the
    # reader thread republishes the live state once the last publication is 15 ms old.
    sim, g = feet_graph
    drv = g.driver
    assert g.wait(lambda: len(g.msgs['/foot_contacts']) >= 20, 4.0)
    # the timer on time: the reader hardly ever publishes for it
    print(f'timer on time: {drv.backstop_publishes} of {drv.published} from the reader')
    assert drv.backstop_publishes <= 0.25 * drv.published, (drv.backstop_publishes,
                                                            drv.published)
    drv._timer.cancel()
    time.sleep(0.05)
    n, b0, t0 = len(g.msgs['/foot_contacts']), drv.backstop_publishes, time.monotonic()
    time.sleep(0.5)
    got = [t for t, _ in g.msgs['/foot_contacts'][n:]]
    assert drv.backstop_publishes - b0 >= 15, drv.backstop_publishes - b0
    assert len(got) >= 15 and got[0] - t0 < 0.1
    gaps = [b - a for a, b in zip(got, got[1:])]
    print(f'timer stopped: {len(got)} messages in 0.5 s, longest gap {max(gaps) * 1e3:.0f} ms')
    # A frozen board repeats its last frame: the reader gets frames, none advancing, and
    # publishes nothing for it.
    sim.frozen = True
    time.sleep(0.1)
    n, b0 = len(g.msgs['/foot_contacts']), drv.backstop_publishes
    time.sleep(0.2)
    assert drv.parser.repeated_frames > 50
    assert len(g.msgs['/foot_contacts']) == n and drv.backstop_publishes == b0
    sim.frozen = False
    drv._timer.reset()


def test_foot_switch_corrupt_frames_and_unplug(feet_graph):
    sim, g = feet_graph
    sim.corrupt_every = 7
    assert g.wait(lambda: g.driver.parser.bad_crc > 10, 3.0)
    sim.unplug()
    t_unplug = time.monotonic()
    assert g.wait(lambda: ERROR in g.diag_levels(t_unplug), 4.0)
    time.sleep(0.2)
    n = len(g.msgs['/foot_contacts'])
    time.sleep(0.3)
    assert len(g.msgs['/foot_contacts']) == n  # stale: no more publishing
    sim.replug()
    sim.pressed[:] = True
    assert g.wait(lambda: _contacts(g)[-1][1] == [1.0] * 4, 5.0)


def _diag_messages(g, since):
    name = g.driver.get_name()
    return [(m.status[0].level[0], m.status[0].message) for t, m in g.msgs['/diagnostics']
            if t >= since and m.status and m.status[0].name.startswith(name)]


@pytest.mark.parametrize('ring', [1, 4], ids=['same-frame', 'ring-of-4'])
def test_foot_switch_frozen_or_stopped_board_stops_contacts_then_recovers(ros_context, ring):
    freeze_timeout = 0.1
    sim = FootSwitchSimulator(1000.0).start()
    sim.freeze_ring = ring
    drv = FootSwitchDriver(context=ros_context, parameter_overrides=[
        Parameter('port', value=sim.path), Parameter('debounce', value=0.005),
        Parameter('freeze_timeout', value=freeze_timeout)])
    g = Graph(ros_context, drv)
    g.sub('/foot_contacts', JointState, SENSOR)
    g.start()
    try:
        sim.pressed[:] = [True, False, False, True]
        assert g.wait(lambda: g.msgs['/foot_contacts']
                      and _contacts(g)[-1][1] == [1.0, 0.0, 0.0, 1.0], 4.0)
        # Frozen board: the same frame (or the last 4 in a loop), counter and switches,
        # while the feet really lift. Before, the driver took it for a still robot.
        repeats_before = drv.parser.repeated_frames
        t_freeze = time.monotonic()
        sim.frozen = True
        sim.pressed[:] = False
        assert g.wait(lambda: drv.last_transition[0] == 'frozen', 3.0)
        assert g.wait(lambda: any(lvl == ERROR and 'frozen' in text and 'not past' in text
                                  for lvl, text in _diag_messages(g, t_freeze)), 3.0)
        detected = drv.last_transition[1] - drv.last_advance_mono
        # Never a publication more than freeze_timeout after the last advancing frame.
        assert drv.last_publish_mono - drv.last_advance_mono <= freeze_timeout
        n = len(g.msgs['/foot_contacts'])
        frames = drv.parser.frames
        time.sleep(0.5)
        assert len(g.msgs['/foot_contacts']) == n            # silent while frozen ...
        assert drv.parser.frames > frames + 100              # ... though frames kept coming
        assert drv.parser.repeated_frames > repeats_before + 100
        assert drv.transport.connected
        assert all(p == [1.0, 0.0, 0.0, 1.0] for t, p in _contacts(g) if t >= t_freeze)
        # The counter advances again: the real state comes through, ERROR clears.
        t_thaw = time.monotonic()
        sim.frozen = False
        assert g.wait(lambda: _contacts(g)[-1][1] == [0.0] * 4, 3.0)
        assert g.wait(lambda: any(lvl == 0 for lvl, _ in _diag_messages(g, t_thaw)), 3.0)
        assert drv.freezes == 1 and drv.last_transition[0] is None
        # A counter jump: 25 frames lost on the board side, counted, still live.
        lost, jumps = drv.parser.lost_frames, drv.parser.seq_jumps
        sim.lose(25)
        assert g.wait(lambda: drv.parser.lost_frames >= lost + 25, 3.0)
        assert drv.parser.seq_jumps == jumps + 1 and drv.freezes == 1
        # The board stops sending (port still open): stopped, silent, then back.
        t_quiet = time.monotonic()
        sim.silent = True
        assert g.wait(lambda: any(lvl == ERROR and 'no frames' in text
                                  for lvl, text in _diag_messages(g, t_quiet)), 3.0)
        n = len(g.msgs['/foot_contacts'])
        time.sleep(0.3)
        assert len(g.msgs['/foot_contacts']) == n and drv.stops >= 1  # (+ any load stall)
        sim.silent = False
        sim.pressed[:] = True
        assert g.wait(lambda: _contacts(g)[-1][1] == [1.0] * 4, 3.0)
        print(f'frozen board detected {1e3 * detected:.1f} ms after the last advancing '
              f'frame (freeze_timeout {1e3 * freeze_timeout:.0f} ms)')
    finally:
        g.stop()
        sim.close()


def _servo_graph(ctx, *overrides):
    sim = ServoBusSimulator().start()
    drv = ServoBusDriver(context=ctx, parameter_overrides=[
        Parameter('port', value=sim.path), Parameter('response_timeout', value=0.01),
        Parameter('command_timeout', value=0.1), *overrides])
    g = Graph(ctx, drv)
    g.sub('/joint_states', JointState, RELIABLE)
    g.pub = g.node.create_publisher(PolygonStamped, '/foot_positions', RELIABLE)
    g.start()
    return sim, g


@pytest.fixture
def servo_graph(ros_context):
    sim, g = _servo_graph(ros_context)
    yield sim, g
    g.stop()
    sim.close()


def _stream(g, feet, duration):
    end = time.monotonic() + duration
    while time.monotonic() < end:
        g.pub.publish(array_to_polygon(feet, g.node.get_clock().now().to_msg()))
        time.sleep(0.005)


def _call(g, name):
    cli = g.node.create_client(Trigger, f'/servo_bus_driver/{name}')
    assert cli.wait_for_service(timeout_sec=3.0)
    fut = cli.call_async(Trigger.Request())
    assert g.wait(fut.done, 3.0)
    return fut.result()


def test_servo_feet_to_sync_write_and_joint_states(servo_graph):
    sim, g = servo_graph
    robot = load_robot_config()
    smap = ServoMap(robot)
    feet = robot.nominal_stance + np.array([0.02, -0.01, 0.03])
    _stream(g, feet, 0.8)
    expected = smap.feet_to_ticks(feet)[0]
    assert sim.goal_writes, 'no Sync Write reached the bus'
    goals = sim.goal_writes[-1][1]
    assert [goals[i] for i in smap.ids] == list(expected)
    assert all(sim.torque.values())
    # /joint_states: 12 joints, positions converge to the IK solution.
    q_ref = LegKinematics(robot).inverse(feet).q.reshape(-1)
    assert g.wait(lambda: g.msgs['/joint_states']
                  and len(g.msgs['/joint_states'][-1][1].name) == 12, 2.0)
    _stream(g, feet, 0.3)
    js = g.msgs['/joint_states'][-1][1]
    assert list(js.name)[:3] == ['LF_HAA', 'LF_HFE', 'LF_KFE']
    np.testing.assert_allclose(js.position, q_ref, atol=3e-3)


def test_a_stall_of_the_bus_thread_is_counted(servo_graph):
    # the bus thread held off its lock for 0.25 s (as a stalled process holds it off the
    # CPU): its next tick comes that late, counted in stalls / max_stall_ms on the status
    sim, g = servo_graph
    robot = load_robot_config()
    _stream(g, robot.nominal_stance, 0.3)
    before = g.driver.counters['stalls']
    with g.driver._lock:                    # noqa: SLF001 - the stall, from outside
        time.sleep(0.25)
    _stream(g, robot.nominal_stance, 0.2)
    _level, _msg, values = g.driver._status()  # noqa: SLF001
    assert values['stalls'] > before and values['max_stall_ms'] >= 200.0, values
    # a latch it caused names the stall: the servos' Bus Watchdog (0.1 s) tripped ("bus
    # silent"), or the command timeout saw it first (test_hw_servo_bus); the commands were
    # held up behind the same lock
    reason = g.driver.supervisor.reason
    assert reason == '' or reason.startswith(('command timeout', 'bus silent')), reason


def test_a_command_timeout_after_a_stall_of_the_bus_thread_names_it(servo_graph):
    # the bus thread stopped, then one tick of it 300 ms after its last, with the last
    # command as old: torque off, and the reason says the driver itself stalled
    sim, g = servo_graph
    robot = load_robot_config()
    _stream(g, robot.nominal_stance, 0.3)
    drv = g.driver
    drv._stop.set()                         # noqa: SLF001 - the bus thread, stopped
    drv._thread.join(2.0)                   # noqa: SLF001
    assert not drv._thread.is_alive()       # noqa: SLF001
    assert drv.supervisor.torque_on
    before = drv.counters['stalls']
    now = time.monotonic_ns()
    drv._last_tick_ns = now - 300_000_000   # noqa: SLF001
    drv.supervisor.last_command_ns = now - 300_000_000
    drv._tick()                             # noqa: SLF001
    assert drv.supervisor.reason.startswith(
        'command timeout (the bus thread itself stalled 30'), drv.supervisor.reason
    assert drv.counters['stalls'] == before + 1 and drv.max_stall_ms >= 300.0


def test_servo_command_timeout_latches_until_enable(servo_graph):
    sim, g = servo_graph
    robot = load_robot_config()
    _stream(g, robot.nominal_stance, 0.4)
    assert all(sim.torque.values())
    t_stop = time.monotonic()
    assert g.wait(lambda: not any(sim.torque.values()), 1.0)
    print(f'torque off {1e3 * (time.monotonic() - t_stop):.0f} ms after the last command '
          '(command_timeout 100 ms)')
    _stream(g, robot.nominal_stance, 0.3)  # commands alone do not re-enable
    assert not any(sim.torque.values())
    # (plain, or naming a stall of the bus thread itself on a loaded machine)
    assert g.driver.supervisor.reason.startswith('command timeout')
    res = _call(g, 'enable')
    assert res.success and 'command timeout' in res.message
    _stream(g, robot.nominal_stance, 0.3)
    assert all(sim.torque.values())
    res = _call(g, 'estop')
    assert res.success
    assert g.wait(lambda: not any(sim.torque.values()), 1.0)
    _stream(g, robot.nominal_stance, 0.2)
    assert not any(sim.torque.values())


def test_servo_rejects_malformed_commands_and_latches_on_fault(servo_graph):
    sim, g = servo_graph
    robot = load_robot_config()
    _stream(g, robot.nominal_stance, 0.3)
    n_writes = len(sim.goal_writes)
    last_goal = dict(sim.goal_writes[-1][1])
    bad = array_to_polygon(robot.nominal_stance, g.node.get_clock().now().to_msg())
    bad.polygon.points[1] = Point32(x=float('nan'), y=0.0, z=-0.18)
    three = array_to_polygon(robot.nominal_stance[:3], bad.header.stamp)
    wrong_frame = array_to_polygon(robot.nominal_stance, bad.header.stamp, 'odom')
    for msg in (bad, three, wrong_frame) * 5:
        g.pub.publish(msg)
        time.sleep(0.005)
    assert g.wait(lambda: g.driver.counters['rejected'] >= 15, 2.0)
    assert all(w[1] == last_goal for w in sim.goal_writes[n_writes:])
    # Hardware error on servo 5 (e.g. overheating): torque off everywhere, latched, ERROR.
    sim.fault(5)
    t_fault = time.monotonic()
    _stream(g, robot.nominal_stance, 0.5)
    assert not any(sim.torque.values())
    assert 'hardware error on id 5' in g.driver.supervisor.reason
    assert g.wait(lambda: ERROR in g.diag_levels(t_fault), 3.0)
    # ~/enable reboots the faulted servo (the only way to clear a Dynamixel hardware
    # error), sets the bus up again, and torque comes back with the next commands.
    res = _call(g, 'enable')
    assert res.success and 'rebooting servo(s) [5]' in res.message
    _stream(g, robot.nominal_stance, 1.2)
    assert g.driver.counters['reboots'] == 1
    assert all(sim.torque.values()), sim.torque


def test_servo_brownout_torque_is_sent_again(servo_graph):
    sim, g = servo_graph
    robot = load_robot_config()
    _stream(g, robot.nominal_stance, 0.3)
    assert all(sim.torque.values())
    # The servos brown out and come back with torque off, the USB link stays up.
    t = g.driver.table
    with sim._lk:
        for sid in sim.torque:
            sim.regs[sid][t.torque_addr] = 0
    assert not any(sim.torque.values())
    _stream(g, robot.nominal_stance, 0.5)       # 40 ticks = 0.2 s: repeated by then
    assert all(sim.torque.values())


@pytest.mark.parametrize('auto_enable', [True, False], ids=['auto_enable', 'no-auto_enable'])
def test_servo_bus_unplug_latches_torque_off_until_enable(ros_context, auto_enable):
    sim, g = _servo_graph(ros_context, Parameter('auto_enable', value=auto_enable))
    try:
        robot = load_robot_config()
        if not auto_enable:
            assert _call(g, 'enable').success
        _stream(g, robot.nominal_stance, 0.3)
        assert all(sim.torque.values())
        sim.unplug()
        t_unplug = time.monotonic()
        _stream(g, robot.nominal_stance, 0.3)         # the mux keeps sending the hop
        assert g.wait(lambda: ERROR in g.diag_levels(t_unplug), 3.0)
        assert g.driver.supervisor.state == 'latched'
        assert g.driver.supervisor.reason == 'port down'
        sim.replug()
        assert g.wait(lambda: g.driver.bus.transport.connected, 5.0)
        n = len(sim.goal_writes)
        _stream(g, robot.nominal_stance, 0.5)
        # Replugged: the bus is set up again (torque off on every servo), and commands
        # alone bring neither torque nor goals back, with auto_enable or without.
        assert not any(sim.torque.values()), sim.torque
        assert len(sim.goal_writes) == n
        assert g.driver.supervisor.state == 'latched'
        res = _call(g, 'enable')
        assert res.success and 'port down' in res.message
        _stream(g, robot.nominal_stance, 0.5)
        assert all(sim.torque.values())
        assert len(sim.goal_writes) > n + 20  # commands reach the new bus without a restart
    finally:
        g.stop()
        sim.close()


def test_servo_bus_silence_beyond_the_bus_watchdog_latches(servo_graph):
    sim, g = servo_graph
    robot = load_robot_config()
    _stream(g, robot.nominal_stance, 0.3)
    assert all(sim.torque.values()) and g.driver.counters['bus_stalls'] == 0
    # As if the bus thread had stalled for 0.3 s (> bus_watchdog 0.1 s): the servos'
    # watchdog has tripped, so the driver must not believe its goals still act.
    with g.driver._lock:
        g.driver._last_bus_io = time.monotonic() - 0.3
    _stream(g, robot.nominal_stance, 0.3)
    assert g.driver.counters['bus_stalls'] == 1
    assert 'bus silent' in g.driver.supervisor.reason
    assert not any(sim.torque.values())
    res = _call(g, 'enable')
    assert res.success
    _stream(g, robot.nominal_stance, 0.5)
    assert all(sim.torque.values())


@pytest.mark.parametrize('adapter_echo', [True, False], ids=['echoing-adapter', 'plain-adapter'])
def test_servo_feetech_echo_auto_then_overcurrent_latches(ros_context, adapter_echo):
    sim = ServoBusSimulator(protocol='feetech_sts').start()
    sim.echo = adapter_echo
    drv = ServoBusDriver(context=ros_context, parameter_overrides=[
        Parameter('port', value=sim.path), Parameter('protocol', value='feetech_sts'),
        # (a long command timeout: a loaded machine starving the test's publisher must not
        # latch torque off; the timeout has its own test)
        Parameter('response_timeout', value=0.01), Parameter('command_timeout', value=1.0)])
    g = Graph(ros_context, drv)
    g.sub('/joint_states', JointState, RELIABLE)
    g.pub = g.node.create_publisher(PolygonStamped, '/foot_positions', RELIABLE)
    g.start()
    try:
        robot = load_robot_config()
        smap = ServoMap(robot, drv.table)
        feet = robot.nominal_stance + np.array([0.01, 0.0, 0.02])
        end = time.monotonic() + 10.0
        while time.monotonic() < end and not (len(sim.goal_writes) > 20
                                              and all(sim.torque.values())):
            _stream(g, feet, 0.1)
        _stream(g, feet, 0.3)
        assert sim.goal_writes and all(sim.torque.values()), (
            drv.supervisor.reason, drv.counters, drv.bus.echo.stats())
        goals = sim.goal_writes[-1][1]
        assert [goals[i] for i in smap.ids] == list(smap.feet_to_ticks(feet)[0])
        assert g.wait(lambda: g.msgs['/joint_states']
                      and len(g.msgs['/joint_states'][-1][1].name) == 12, 2.0)
        # No echo was taken for an answer or a fault; auto found out which adapter it is.
        assert drv.counters['hw_errors'] == 0 and drv.supervisor.state == 'active'
        assert drv.bus.echo.detected is adapter_echo
        # every Sync Write and Sync Read was echoed (> 20 goal writes above): all removed
        if adapter_echo:
            assert drv.bus.echo.echoes >= 20 and sim.echoed_bytes > 0
        else:
            assert drv.bus.echo.echoes == 0 and sim.echoed_bytes == 0
        # Over-current (status bit 3) on servo 5: torque off everywhere, latched, named.
        sim.fault(5, 0x08)
        t_fault = time.monotonic()
        while time.monotonic() < t_fault + 5.0 and 'hardware' not in drv.supervisor.reason:
            _stream(g, robot.nominal_stance, 0.1)
        _stream(g, robot.nominal_stance, 0.2)
        assert not any(sim.torque.values())
        assert 'hardware error on id 5 (overcurrent)' in drv.supervisor.reason
        assert g.wait(lambda: ERROR in g.diag_levels(t_fault), 3.0)
    finally:
        g.stop()
        sim.close()
