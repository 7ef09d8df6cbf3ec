"""`trampoline run --mode hardware` against simulated devices on ptys (IMU, feet, servo bus)."""
import json
import os
from pathlib import Path
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from trampoline_quadruped.core.kinematics import LegKinematics
from trampoline_quadruped.core.robot import load_robot_config
from trampoline_quadruped.hw.simulators import (FootSwitchSimulator, ImuSimulator,
                                                ServoBusSimulator, write_ports_yaml)

ROOT = Path(__file__).resolve().parents[1]
EXE = Path(sys.executable).parent / 'trampoline'


def _standing_devices(tmp_path):
    """
    Start the simulated devices, the feet pressed (standing on the bed).

    :returns: ``(imu, feet, bus, ports, stand, summary)``: the ports file, a parameter
        file that stands still with lenient timeouts, and where the summary goes.
    """
    imu = ImuSimulator(200.0).start()
    feet = FootSwitchSimulator(1000.0).start()
    bus = ServoBusSimulator().start()
    feet.pressed[:] = True
    ports = tmp_path / 'ports.yaml'
    write_ports_yaml(ports, imu, feet, bus)
    stand = tmp_path / 'stand.yaml'
    # Standing still; lenient stale timeouts (the generators', /foot_contacts' and the
    # servo driver's command timeout): these tests check the wiring, not the timing of a
    # 2-core machine that also runs the three device simulators in this process (CI once
    # saw /foot_contacts 160 ms late here).
    stand.write_text('/**:\n  ros__parameters: {gait: stand}\n'
                     'foot_mux:\n  ros__parameters: {stale_timeout: 0.5, '
                     'contacts_timeout: 0.5}\n'
                     'servo_bus_driver:\n  ros__parameters: {command_timeout: 0.5}\n')
    return imu, feet, bus, ports, stand, tmp_path / 'hw.json'


def test_hardware_graph_from_one_yaml_drives_the_servo_bus(tmp_path):
    imu, feet, bus, ports, stand, summary = _standing_devices(tmp_path)
    try:
        r = subprocess.run(
            [str(EXE), 'run', '--mode', 'hardware', '--params', str(ROOT / 'config' /
             'hardware.yaml'), '--params', str(ports), '--params',
             str(ROOT / 'config' / 'hopping.yaml'), '--params', str(stand),
             '--duration', '4', '--quiet', '--summary-json', str(summary),
             '--record', str(tmp_path / 'hw.mcap')],
            cwd=ROOT, capture_output=True, text=True, timeout=120, env=dict(os.environ))
        assert r.returncode == 0, r.stdout + r.stderr
        s = json.loads(summary.read_text())
        # The controller ran on the IMU's ticks and the feet's contacts...
        assert s['samples'] > 200, s
        assert s['safe_stance'] is False, s['safe_reason']
        # ...and the servo driver never turned the torque off while it ran
        assert s['torque_latches'] == 0, s['torque_reason']
        assert s['torque_latch_mono_ns'] is None, s
        assert isinstance(s['mux_stalls'], int) and isinstance(s['mux_stale_averted'], int)
        # ...and its stance command reached every servo as goal ticks via IK + calibration.
        robot = load_robot_config()
        q = LegKinematics(robot).inverse(robot.nominal_stance).q.reshape(-1)
        cal = robot.servos
        for joint, cal_j in zip(range(12), cal):
            want = cal_j.center + cal_j.direction * cal_j.ticks_per_rad * (
                q[joint] - cal_j.zero_offset)
            assert abs(bus.goal(cal_j.servo_id) - want) <= 2, (cal_j.joint, bus.goal(
                cal_j.servo_id), want)
        # On shutdown the driver turned the torque off.
        assert not any(bus.torque.values())
        assert np.isfinite(s['pitch_max_rad'])
        # The bag has what the drivers' threads published, taken from their publishers in
        # this process (the summary's samples are the IMU samples its monitor received).
        from trampoline_quadruped.recording.reader import bag_info, decode_messages
        info = bag_info(tmp_path / 'hw.mcap')
        assert s['bag_dropped'] == 0 and not info.problems, info.problems
        topics = ('/imu/data', '/joint_states', '/foot_contacts', '/foot_positions')
        counts = {t: info.topics[t].count for t in topics}
        assert counts['/imu/data'] >= s['samples'], (counts, s['samples'])
        assert min(counts.values()) > 200, counts
        tapped = [int(v.value) for _, _, _, m in decode_messages(tmp_path / 'hw.mcap',
                                                                 ['/diagnostics'])
                  for st in m.status if st.name.startswith('mcap_recorder')
                  for v in st.values if v.key == 'tapped_topics']
        assert tapped and min(tapped) >= 8, tapped
    finally:
        for dev in (imu, feet, bus):
            dev.close()


@pytest.mark.parametrize('layout', [[], ['--separate-processes']], ids=['one', 'separate'])
def test_a_torque_latch_during_the_run_is_in_its_summary(tmp_path, ros_context, layout):
    # The servo driver's own latch (torque off until ~/enable) stops the robot as the
    # mux's safe stance does: the summary reports it (the bench counts it as a latch).
    # Here an estop, called on the driver's service while the run goes on.
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from std_srvs.srv import Trigger

    imu, feet, bus, ports, stand, summary = _standing_devices(tmp_path)
    node = rclpy.create_node('estop_caller', context=ros_context)
    run = subprocess.Popen(
        [str(EXE), 'run', '--mode', 'hardware', '--params',
         str(ROOT / 'config' / 'hardware.yaml'), '--params', str(ports), '--params',
         str(ROOT / 'config' / 'hopping.yaml'), '--params', str(stand), '--duration', '60',
         '--quiet', '--summary-json', str(summary), *layout],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        env=dict(os.environ))
    try:
        client = node.create_client(Trigger, '/servo_bus_driver/estop')
        end = time.monotonic() + 60.0
        while not client.service_is_ready() and time.monotonic() < end:
            time.sleep(0.1)
        assert client.service_is_ready(), 'no /servo_bus_driver/estop'
        executor = SingleThreadedExecutor(context=ros_context)
        executor.add_node(node)
        asked = time.monotonic_ns()
        future = client.call_async(Trigger.Request())
        executor.spin_until_future_complete(future, timeout_sec=10.0)
        assert future.result() is not None and future.result().success
        answered = time.monotonic_ns()
        time.sleep(1.5)                     # its status after the latch, then the stop
        run.send_signal(signal.SIGINT)      # Ctrl-C: a clean stop and the summary
        out, _ = run.communicate(timeout=120)
        assert run.returncode == 0, out
        s = json.loads(summary.read_text())
        assert s['torque_latches'] == 1 and s['torque_reason'] == 'estop', s
        # when it latched, on this host's monotonic clock: while the service was called
        assert asked <= s['torque_latch_mono_ns'] <= answered, s
        assert s['safe_stance'] is False, s['safe_reason']
    finally:
        if run.poll() is None:
            run.kill()
            run.wait()
        node.destroy_node()
        for dev in (imu, feet, bus):
            dev.close()
