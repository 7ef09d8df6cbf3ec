"""The controller node graph with real rclpy: same numbers as core, stamps, params, safety."""
import math
import time

from geometry_msgs.msg import Twist
import numpy as np
import pytest
from rcl_interfaces.msg import Parameter as ParameterMsg, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter
from rosgraph_util import Driver, DT_NS, Graph, wait_matched
from sensor_msgs.msg import Imu
from std_srvs.srv import Trigger

from trampoline_quadruped.core.attitude import rpy_to_quat
from trampoline_quadruped.core.controller import Controller
from trampoline_quadruped.core.robot import config_path, load_robot_config
from trampoline_quadruped.nodes.balance_generator import BalanceGenerator
from trampoline_quadruped.nodes.foot_mux import ARM_DELAY_S, FootMux
from trampoline_quadruped.nodes.gait_generator import GaitGenerator
from trampoline_quadruped.nodes.motion_generator import MotionGenerator
from trampoline_quadruped.ros.conversions import contacts_to_msg, ns_to_stamp
from trampoline_quadruped.ros.qos import CMD_VEL, FOOT_CONTACTS, IMU, RELIABLE

HOPPING = str(config_path('hopping.yaml'))
ROBOT = load_robot_config()


def _graph(ctx, extra_args=(), mux_overrides=(), sim_time=True):
    """
    Start the four controller nodes and a driver on one executor.

    With ``sim_time`` (the default) every node uses /clock and the driver publishes it
    before each tick, so staleness and deadlines follow the test, not a busy machine's
    wall clock (a 30 ms hiccup would otherwise latch the safe stance mid-test).
    """
    args = ['--ros-args', '--params-file', HOPPING, *extra_args]
    if sim_time:
        args += ['-p', 'use_sim_time:=true']
    gait = GaitGenerator(context=ctx, cli_args=args)
    bal = BalanceGenerator(context=ctx, cli_args=args)
    mot = MotionGenerator(context=ctx, cli_args=args)
    mux = FootMux(context=ctx, cli_args=args, parameter_overrides=list(mux_overrides))
    drv = Driver(ctx)
    drv.sim_time = sim_time
    g = Graph(ctx, [gait, bal, mot, mux, drv])
    assert wait_matched(g, drv, n_subs=4)
    # Every link of the graph matched both ways before the first tick.
    assert g.spin_until(lambda: all(n._pub.get_subscription_count() >= 1
                                    for n in (gait, bal, mot, mux)))
    return g, drv, (gait, bal, mot, mux)


def _tick(g, drv, nodes, k, contacts=(1, 1, 1, 1), rpy=(0.0, 0.0, 0.0),
          gyro=(0.0, 0.0, 0.0), alive=None, wait=True):
    """
    One lockstep tick: (the clock,) contacts reach the generators before the IMU sample.

    Under sim time the test owns /clock, so staleness and deadlines are exact instead of
    racing the wall clock of a busy machine. ``alive``: the nodes still in the executor
    (default all four); ``wait=False`` when one is missing: with the clock frozen the mux's
    deadline cannot pass, so the tick goes out when the next sample arrives (as in the twin).
    """
    alive = tuple(nodes) if alive is None else tuple(alive)
    mux = nodes[3]
    stamp = 1_000_000_000 + k * DT_NS
    if drv.sim_time:
        drv.clock(stamp)
        assert g.spin_until(lambda: all(n.get_clock().now().nanoseconds == stamp
                                        for n in alive), 5)
    drv.contacts_pub.publish(contacts_to_msg(contacts, ns_to_stamp(stamp)))
    want = np.array(contacts, dtype=bool)
    assert g.spin_until(lambda: all(np.array_equal(n.contacts, want)
                                    for n in alive if n is not mux), 5)
    drv.send(stamp, contacts, rpy, gyro)
    if wait:
        assert g.spin_until(lambda: stamp in drv.feet, 5), f'no /foot_positions for tick {k}'
    else:
        g.spin_until(lambda: mux.assembler.pending == stamp, 1)
    return stamp


def _imu_only(g, drv, nodes, k):
    """Run a tick whose /foot_contacts has not come: the clock and the IMU sample only."""
    stamp = 1_000_000_000 + k * DT_NS
    drv.clock(stamp)
    assert g.spin_until(lambda: all(n.get_clock().now().nanoseconds == stamp
                                    for n in nodes), 5)
    msg = Imu()
    msg.header.stamp = ns_to_stamp(stamp)
    msg.header.frame_id = 'imu_link'
    msg.orientation.w = 1.0
    drv.imu_pub.publish(msg)
    mux = nodes[3]
    g.spin_until(lambda: mux._imu_stamp_ns == stamp, 2)
    return stamp


def _timeline(n):
    """Stand 0.6 s, then hop: 0.1 s stance / 0.25 s flight, with a pitch wobble."""
    out = []
    for k in range(n):
        t = k * 0.005
        if t < 0.6:
            c = [1, 1, 1, 1]
        else:
            ph = (t - 0.6) % 0.35
            c = [1, 1, 1, 1] if ph < 0.1 else [0, 0, 0, 0]
            if 0.1 <= ph < 0.11:
                c = [1, 1, 0, 0]                  # staggered liftoff
        pitch = 0.05 * math.sin(2 * math.pi * t / 0.35)
        rate = 0.05 * 2 * math.pi / 0.35 * math.cos(2 * math.pi * t / 0.35)
        out.append((c, (0.01, pitch, 0.2), (0.0, rate, 0.0)))
    return out


def test_graph_output_equals_core_and_stamps_propagate(ros_context):
    g, drv, nodes = _graph(ros_context)
    try:
        ref = Controller.from_files(ROBOT, [HOPPING])
        n = 260
        for k, (c, rpy, gyro) in enumerate(_timeline(n)):
            stamp = _tick(g, drv, nodes, k, c, rpy, gyro)
            q = rpy_to_quat(*rpy)
            expect = ref.tick(stamp * 1e-9, q, gyro, c).feet
            np.testing.assert_allclose(drv.feet[stamp], expect, atol=1e-6,
                                       err_msg=f'tick {k}')
        assert nodes[0].core.mode == 'hop'
        assert nodes[0].core.events['td_all'] >= 1 and nodes[0].core.events['lo_all'] >= 1
        assert nodes[3].assembler.counters['complete'] == n
        assert not nodes[3].core.latched
    finally:
        g.close()


def _set_param(g, node, client_node, name, value, ptype):
    client = client_node.create_client(SetParameters, f'/{node.get_name()}/set_parameters')
    assert g.spin_until(client.service_is_ready, 5)
    req = SetParameters.Request()
    pv = ParameterValue(type=ptype)
    if ptype == ParameterType.PARAMETER_DOUBLE:
        pv.double_value = value
    else:
        pv.string_value = value
    req.parameters = [ParameterMsg(name=name, value=pv)]
    fut = client.call_async(req)
    assert g.spin_until(fut.done, 5)
    return fut.result().results[0]


def test_bad_parameter_refused_with_reason_and_changes_nothing(ros_context):
    g, drv, nodes = _graph(ros_context)
    gait, bal = nodes[0], nodes[1]
    try:
        r = _set_param(g, bal, drv, 'k_py', 9.0, ParameterType.PARAMETER_DOUBLE)
        assert not r.successful and r.reason
        assert bal.core.params.k_py == pytest.approx(0.2865)
        r = _set_param(g, gait, drv, 'gait', 'trot', ParameterType.PARAMETER_STRING)
        assert not r.successful and 'must be one of' in r.reason
        assert gait.core.params.gait == 'hop'
        r = _set_param(g, gait, drv, 'bound_trigger_rate_min', 0.9,
                       ParameterType.PARAMETER_DOUBLE)
        assert not r.successful and 'must be below' in r.reason
        # Timer periods follow their parameters too.
        mux, gait_node = nodes[3], nodes[0]
        assert _set_param(g, mux, drv, 'input_deadline', 0.02,
                          ParameterType.PARAMETER_DOUBLE).successful
        assert mux._deadline.timer_period_ns == 20_000_000
        assert _set_param(g, gait_node, drv, 'contacts_wait', 0.01,
                          ParameterType.PARAMETER_DOUBLE).successful
        assert gait_node._contacts_timer.timer_period_ns == 10_000_000
        # A good value takes effect on the next tick.
        r = _set_param(g, bal, drv, 'k_py', 0.15, ParameterType.PARAMETER_DOUBLE)
        assert r.successful
        assert bal.core.params.k_py == pytest.approx(0.15)
        _tick(g, drv, nodes, 0, [1, 1, 1, 1], (0.0, 0.02, 0.0))
        assert bal.get_parameter('k_py').value == pytest.approx(0.15)
    finally:
        g.close()


def test_live_gait_switch_goes_through_stand(ros_context):
    g, drv, nodes = _graph(ros_context)
    gait = nodes[0]
    try:
        for k in range(130):
            _tick(g, drv, nodes, k, [1, 1, 1, 1])
        assert gait.core.mode == 'hop'
        r = _set_param(g, gait, drv, 'gait', 'bound', ParameterType.PARAMETER_STRING)
        assert r.successful
        assert gait.core.mode == 'stand'
        stamp = _tick(g, drv, nodes, 130, [1, 1, 1, 1])
        np.testing.assert_allclose(drv.feet[stamp][:, 2], ROBOT.stance_z, atol=1e-9)
        for k in range(131, 250):
            _tick(g, drv, nodes, k, [1, 1, 1, 1])
        assert gait.core.mode == 'bound'
    finally:
        g.close()


def _run_until_armed(g, drv, nodes) -> int:
    """Tick until the mux's stale check is armed (ARM_DELAY_S after every input spoke)."""
    mux = nodes[3]
    k = 0
    while k < 20 or (mux.get_clock().now().nanoseconds - mux._seen_since_ns
                     < (ARM_DELAY_S + 0.05) * 1e9):
        _tick(g, drv, nodes, k)
        k += 1
    return k


def test_a_stall_of_the_controller_itself_does_not_latch(ros_context):
    # The process stops running for 60 ms (the clock moves on, the watchdog runs late),
    # then the queued tick arrives and is answered: no input died, so no safe stance.
    g, drv, nodes = _graph(ros_context)
    mux = nodes[3]
    try:
        k = _run_until_armed(g, drv, nodes)
        for _ in range(3):
            stamp = 1_000_000_000 + (k + 12) * DT_NS      # 60 ms later
            drv.clock(stamp)
            g.spin_for(0.05)                              # the late watchdog runs first
            k += 12
            for _ in range(4):
                _tick(g, drv, nodes, k)
                k += 1
            assert not mux.core.latched, mux.core.reason
        assert mux.counters['stalls'] >= 1 and mux.max_stall_ms >= 50.0
    finally:
        g.close()


def test_stale_generator_latches_safe_stance_within_50ms_and_reset(ros_context):
    # Under sim time the test owns the clock, so "within 50 ms" is exact, not a race.
    g, drv, nodes = _graph(ros_context)
    gait, bal, mot, mux = nodes
    try:
        k = _run_until_armed(g, drv, nodes)
        assert not mux.core.latched
        # The balance generator dies; IMU ticks go on every 5 ms.
        g.executor.remove_node(bal)
        last_balance = mux.last_rx_ns['balance']
        alive = (gait, mot, mux)
        while not mux.core.latched and k < 400:
            stamp = _tick(g, drv, nodes, k, alive=alive, wait=False)
            k += 1
        latency = (stamp - last_balance) * 1e-9
        assert mux.core.latched and 'balance stale' in mux.core.reason
        print(f'stale balance -> safe stance after {latency * 1e3:.0f} ms of sim time')
        assert latency <= 0.05, latency            # stale_timeout 30 ms + one tick
        stamp = _tick(g, drv, nodes, k, alive=alive)  # latched: the stance goes at once
        k += 1
        np.testing.assert_allclose(drv.feet[stamp], ROBOT.nominal_stance)
        # Bring it back and release with ~/reset.
        g.executor.add_node(bal)
        cli = drv.create_client(Trigger, '/foot_mux/reset')
        assert g.spin_until(cli.service_is_ready, 5)
        fut = cli.call_async(Trigger.Request())
        assert g.spin_until(fut.done, 5)
        assert fut.result().success and 'balance stale' in fut.result().message
        for j in range(k, k + 10):
            _tick(g, drv, nodes, j)
        assert not mux.core.latched
    finally:
        if bal not in g.executor.get_nodes():
            g.executor.add_node(bal)
        g.close()


def test_tilt_and_nan_imu_latch(ros_context):
    g, drv, nodes = _graph(ros_context)
    mux = nodes[3]
    try:
        for k in range(10):
            _tick(g, drv, nodes, k, [1, 1, 1, 1])
        _tick(g, drv, nodes, 10, [1, 1, 1, 1], (0.0, 0.7, 0.0))
        assert mux.core.latched and 'tilt' in mux.core.reason
        mux.core.reset()
        _tick(g, drv, nodes, 11)
        assert not mux.core.latched
        # A NaN orientation: the generators reject the sample, the mux latches.
        stamp = _tick(g, drv, nodes, 12, rpy=(float('nan'), 0.0, 0.0))
        assert mux.core.latched and 'non-finite' in mux.core.reason
        np.testing.assert_allclose(drv.feet[stamp], ROBOT.nominal_stance)
        assert nodes[0].counters['imu_rejected'] == 1
    finally:
        g.close()


def test_nan_twist_rejected_and_counted_timeout_zeroes(ros_context):
    g, drv, nodes = _graph(ros_context)
    mot = nodes[2]
    try:
        pub = drv.create_publisher(Twist, CMD_VEL, RELIABLE)
        assert g.spin_until(lambda: pub.get_subscription_count() >= 1, 5)
        bad = Twist()
        bad.linear.x = float('nan')
        good = Twist()
        good.linear.x = 0.1
        inf = Twist()
        inf.angular.z = float('inf')
        # one at a time: /cmd_vel is keep last 1, a command superseded unseen is not taken
        for k, msg in enumerate((bad, good, inf), 1):
            pub.publish(msg)
            assert g.spin_until(lambda: mot.counters['cmd_received'] == k, 5)
        assert mot.core.rejected_commands == 2
        now = mot.get_clock().now().nanoseconds * 1e-9
        assert mot.core.command_at(now)[0] == pytest.approx(0.1)
        assert mot.core.command_at(now + 0.6) == (0.0, 0.0, 0.0)   # cmd_timeout 0.5 s
        level, msg, values = mot.status()
        assert values['cmd_rejected'] == 2
    finally:
        g.close()


def test_missing_generator_publishes_at_deadline_counted_late(ros_context):
    # Wall clock: the deadline must pass while the motion generator is silent.
    g, drv, nodes = _graph(ros_context, mux_overrides=[
        Parameter('stale_timeout', value=5.0), Parameter('input_deadline', value=0.004)],
        sim_time=False)
    gait, bal, mot, mux = nodes
    try:
        for k in range(5):
            _tick(g, drv, nodes, k, [1, 1, 1, 1])
        g.executor.remove_node(mot)
        stamp = 1_000_000_000 + 5 * DT_NS
        drv.send(stamp, [1, 1, 1, 1])
        assert g.spin_until(lambda: stamp in drv.feet, 5)
        assert mux.assembler.counters['late_ticks'] == 1
        assert len(mux.late_mono_ns) == 1            # when it happened, for the bench
        assert mux.assembler.counters['late_inputs'] == 1
        g.executor.add_node(mot)
    finally:
        g.close()


def test_shared_inputs_give_the_ticks_the_generators_own_subscriptions_gave(ros_context):
    # trampoline run in one process: one /imu/data and one /foot_contacts subscription for
    # the three generators (tick_node.share_inputs); the same feet, tick for tick, as with
    # a subscription each, and the mux keeps its own two
    from trampoline_quadruped.ros.tick_node import share_inputs
    runs = []
    for shared in (False, True):
        g, drv, nodes = _graph(ros_context)
        try:
            if shared:
                assert share_inputs(nodes) == 4
                subs = sorted((n.get_name(), s.topic_name) for n in nodes
                              for s in n.subscriptions if s.topic_name in (IMU, FOOT_CONTACTS))
                assert subs == [('foot_mux', FOOT_CONTACTS), ('foot_mux', IMU),
                                ('gait_generator', FOOT_CONTACTS), ('gait_generator', IMU)]
            for k in range(60):
                contacts = (1, 1, 1, 1) if k % 20 < 8 else (0, 0, 0, 0)
                _tick(g, drv, nodes, k, contacts=contacts, rpy=(0.002 * (k % 7), 0.01, 0.0),
                      gyro=(0.0, 0.05 * (k % 3), 0.0))
            for k in range(60, 66):
                # the IMU sample before its contacts: each generator holds its tick
                # (contacts_match by stamp under sim time) until they come
                stamp = _imu_only(g, drv, nodes, k)
                assert g.spin_until(lambda: all(n._pending is not None for n in nodes[:3]), 5)
                drv.contacts_pub.publish(contacts_to_msg((0, 1, 1, 0), ns_to_stamp(stamp)))
                assert g.spin_until(lambda: stamp in drv.feet, 5)
            runs.append((dict(drv.feet), [(n.counters['ticks'], n.counters['contacts_late'])
                                          for n in nodes[:3]]))
        finally:
            g.close()
    (feet0, ticks0), (feet1, ticks1) = runs
    assert ticks0 == ticks1 == [(66, 0)] * 3
    assert sorted(feet0) == sorted(feet1) and len(feet0) == 66
    for stamp in feet0:
        np.testing.assert_allclose(feet1[stamp], feet0[stamp], atol=1e-12)


def test_every_node_publishes_diagnostics_and_mux_reports_error_when_latched(ros_context):
    from diagnostic_msgs.msg import DiagnosticArray
    g, drv, nodes = _graph(ros_context)
    seen = {}
    drv.create_subscription(DiagnosticArray, '/diagnostics',
                            lambda m: seen.update({s.name: s for s in m.status}), RELIABLE)
    try:
        names = ('gait_generator', 'balance_generator', 'motion_generator', 'foot_mux')
        k = 0
        # Diagnostics run on the steady clock (1 Hz wall); sim time keeps inputs fresh. The
        # bound is wall time, not ticks: a fast machine runs 2000 ticks in under a second.
        deadline = time.monotonic() + 10.0
        while (not all(any(n.startswith(x) for n in seen) for x in names)
               and time.monotonic() < deadline):
            _tick(g, drv, nodes, k)
            k += 1
        assert all(any(n.startswith(x) for n in seen) for x in names), list(seen)
        mux_status = next(s for n, s in seen.items() if n.startswith('foot_mux'))
        assert mux_status.level == b'\x00', mux_status.message
        keys = {kv.key for kv in mux_status.values}
        assert {'published', 'latches', 'assembler_late_ticks'} <= keys
        _tick(g, drv, nodes, k, rpy=(0.8, 0.0, 0.0))              # roll over the limit
        seen.clear()
        assert g.spin_until(lambda: any(n.startswith('foot_mux') for n in seen), 5)
        mux_status = next(s for n, s in seen.items() if n.startswith('foot_mux'))
        assert mux_status.level == b'\x02' and 'SAFE STANCE' in mux_status.message
    finally:
        g.close()
