"""
foot_mux against the faults of issue 12 at node level (real rclpy, the test owns /clock).

/foot_contacts stopping while /imu/data goes on, time going back, a second publisher on
/foot_positions and /cmd_vel. The whole-graph cases (the twin hopping while the fault
hits) are in test_faults.py; these pin the exact sim-time figures.
"""
from geometry_msgs.msg import PolygonStamped, Twist
import numpy as np
import pytest
from rclpy.parameter import Parameter
from std_srvs.srv import Trigger
from test_ros_graph import _graph, _imu_only, _run_until_armed, _tick

from trampoline_quadruped.core.robot import load_robot_config
from trampoline_quadruped.nodes.foot_mux import ARM_DELAY_S, header_stamp_ns
from trampoline_quadruped.ros import cdr
from trampoline_quadruped.ros import diagnostics as diag
from trampoline_quadruped.ros.qos import CMD_VEL, FOOT_POSITIONS, RELIABLE

ROBOT = load_robot_config()


def _armed_from(g, drv, nodes, k):
    """Tick on from ``k`` until the mux's stale checks are armed again; the next k."""
    mux = nodes[3]
    _tick(g, drv, nodes, k)
    k += 1
    while (mux._seen_since_ns is None or mux.get_clock().now().nanoseconds
           - mux._seen_since_ns < (ARM_DELAY_S + 0.05) * 1e9):
        _tick(g, drv, nodes, k)
        k += 1
    return k


def _reset(g, drv):
    cli = drv.create_client(Trigger, '/foot_mux/reset')
    assert g.spin_until(cli.service_is_ready, 5)
    fut = cli.call_async(Trigger.Request())
    assert g.spin_until(fut.done, 5)
    return fut.result()


def test_header_stamp_ns_reads_both_endians():
    buf = cdr.JointStateEncoder(['LF', 'RF', 'LH', 'RH']).encode(12, 345, [1.0] * 4)
    assert header_stamp_ns(buf) == 12_000_000_345
    big = b'\x00\x00\x00\x00' + (7).to_bytes(4, 'big') + (9).to_bytes(4, 'big')
    assert header_stamp_ns(big) == 7_000_000_009
    with pytest.raises(ValueError, match='too short'):
        header_stamp_ns(b'\x00\x01\x00\x00')


def test_foot_contacts_stop_latches_safe_stance_within_timeout_and_reset(ros_context):
    g, drv, nodes = _graph(ros_context)
    gait, bal, mot, mux = nodes
    try:
        k = _run_until_armed(g, drv, nodes)
        assert not mux.core.latched
        last = mux._contacts_ns
        # The foot-switch board dies; IMU samples go on every 5 ms.
        while not mux.core.latched and k < 400:
            stamp = _imu_only(g, drv, nodes, k)
            k += 1
        latency = (stamp - last) * 1e-9
        print(f'/foot_contacts stopped -> safe stance {latency * 1e3:.0f} ms of sim time '
              f'after the last contacts message')
        assert mux.core.latched and '/foot_contacts stale' in mux.core.reason
        # contacts_timeout 40 ms after the first unanswered IMU sample (one tick after the
        # last contacts), checked by the 10 ms watchdog: within 50 ms of the last message
        assert 0.04 < latency <= 0.05 + 1e-9, latency
        level, message, values = mux.status()
        assert level == diag.ERROR and '/foot_contacts' in message
        # Latched: the stance goes out with the next tick, whatever the generators say.
        stamp = _imu_only(g, drv, nodes, k)
        k += 1
        assert g.spin_until(lambda: stamp in drv.feet, 5)
        np.testing.assert_allclose(drv.feet[stamp], ROBOT.nominal_stance)
        # The board comes back; ~/reset releases; the check re-arms on fresh contacts.
        for j in range(k, k + 3):
            _tick(g, drv, nodes, j)
        res = _reset(g, drv)
        assert res.success and '/foot_contacts stale' in res.message
        k = _armed_from(g, drv, nodes, k + 3)
        assert not mux.core.latched
    finally:
        g.close()


def test_contacts_timeout_is_a_live_parameter_and_out_of_range_is_refused(ros_context):
    g, drv, nodes = _graph(ros_context, mux_overrides=[Parameter('contacts_timeout',
                                                                 value=0.02)])
    mux = nodes[3]
    try:
        assert mux.core.params.contacts_timeout == 0.02
        res = mux.set_parameters([Parameter('contacts_timeout', value=0.001)])[0]
        assert not res.successful and res.reason
        assert mux.core.params.contacts_timeout == 0.02
        k = _run_until_armed(g, drv, nodes)
        last = mux._contacts_ns
        while not mux.core.latched and k < 400:
            stamp = _imu_only(g, drv, nodes, k)
            k += 1
        assert (stamp - last) * 1e-9 <= 0.02 + 0.015 + 1e-9
    finally:
        g.close()


def test_time_going_back_latches_forgets_history_and_reset_restarts(ros_context):
    g, drv, nodes = _graph(ros_context)
    gait, bal, mot, mux = nodes
    try:
        k = _run_until_armed(g, drv, nodes)
        jumps_before = gait.core.events['time_jumps'] if hasattr(gait.core, 'events') else 0
        # A /clock restart: the twin starts over 1 s earlier (stamps of k - 200 ticks).
        k -= 200
        for _ in range(3):
            _tick(g, drv, nodes, k)            # no crash; each tick still answered
            k += 1
        assert mux.core.latched and 'time jumped back' in mux.core.reason, mux.core.reason
        assert mux.counters['time_jumps'] == 1
        if hasattr(gait.core, 'events'):
            assert gait.core.events['time_jumps'] > jumps_before
        res = _reset(g, drv)
        assert res.success and 'time jumped back' in res.message
        k = _armed_from(g, drv, nodes, k)
        assert not mux.core.latched, mux.core.reason
        # The stale checks work on the new time line: a dead generator is caught again.
        g.executor.remove_node(bal)
        last = mux.last_rx_ns['balance']
        alive = (gait, mot, mux)
        while not mux.core.latched and k < 2000:
            stamp = _tick(g, drv, nodes, k, alive=alive, wait=False)
            k += 1
        assert 'balance stale' in mux.core.reason
        # stale_timeout 30 ms + the 10 ms watchdog, whose phase after the jump is rcl's (it
        # resets a timer when the clock goes back) + a tick of the frozen-clock stepping
        assert (stamp - last) * 1e-9 <= 0.06
    finally:
        if bal not in g.executor.get_nodes():
            g.executor.add_node(bal)
        g.close()


def test_a_second_publisher_on_foot_positions_and_cmd_vel_is_a_warning(ros_context):
    g, drv, nodes = _graph(ros_context)
    gait, bal, mot, mux = nodes
    try:
        _run_until_armed(g, drv, nodes)
        assert mux.status()[0] == diag.OK
        assert mot.status()[0] == diag.OK
        stray = drv.create_publisher(PolygonStamped, FOOT_POSITIONS, RELIABLE)
        teleop1 = drv.create_publisher(Twist, CMD_VEL, RELIABLE)
        teleop2 = drv.create_publisher(Twist, CMD_VEL, RELIABLE)
        assert g.spin_until(lambda: mux.count_publishers(FOOT_POSITIONS) == 2
                            and mot.count_publishers(CMD_VEL) == 2, 5)
        level, message, values = mux.status()
        assert level == diag.WARN and f'2 publishers on {FOOT_POSITIONS}' in message
        assert values['foot_positions_publishers'] == 2
        level, message, values = mot.status()
        assert level == diag.WARN and f'2 publishers on {CMD_VEL}' in message
        drv.destroy_publisher(stray)
        drv.destroy_publisher(teleop2)
        assert g.spin_until(lambda: mux.count_publishers(FOOT_POSITIONS) == 1
                            and mot.count_publishers(CMD_VEL) == 1, 5)
        assert mux.status()[0] == diag.OK
        assert mot.status()[0] == diag.OK        # one teleop is the normal case
        del teleop1
    finally:
        g.close()
