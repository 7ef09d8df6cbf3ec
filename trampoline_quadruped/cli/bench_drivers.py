"""
Rates and latencies of the real driver nodes against simulated devices.

``python -m trampoline_quadruped.cli.bench_drivers [--seconds 5]``. The simulators run in a child
process (so they do not share the GIL with the drivers), the drivers and a listener in
this one; both use CLOCK_MONOTONIC, so latencies compare across the processes. Prints
numbers; asserts nothing.
"""
import argparse
import json
import multiprocessing as mp
import time


def _devices(conn, seconds):
    from ..hw.simulators import ImuSimulator, ServoBusSimulator
    imu = ImuSimulator(200.0)
    imu.baud = 115200.0           # frame by frame, as the serial line delivers a burst
    imu.start()
    imu.counter_in_gyro_z = True
    bus = ServoBusSimulator().start()
    writes = []
    bus.on_goal = lambda t, g: writes.append((t, g[3]))
    conn.send((imu.path, bus.path))
    time.sleep(seconds + 3.0)
    conn.send(json.dumps({'imu_sent': imu.sent, 'writes': writes,
                          'sync_reads': bus.sync_reads}))
    imu.close()
    bus.close()


def _pct(values, q):
    import numpy as np
    return float(np.percentile(values, q)) if len(values) else float('nan')


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    ap.add_argument('--seconds', type=float, default=5.0)
    args = ap.parse_args(argv)
    from ..ros import dds_profile
    if not dds_profile.apply_or_report('bench_drivers'):
        return 2
    ctx = mp.get_context('spawn')
    parent, child = ctx.Pipe()
    proc = ctx.Process(target=_devices, args=(child, args.seconds), daemon=True)
    proc.start()
    imu_path, bus_path = parent.recv()

    import threading
    from geometry_msgs.msg import PolygonStamped
    import numpy as np
    import rclpy
    from rclpy.parameter import Parameter
    from sensor_msgs.msg import Imu, JointState
    from ..core.robot import load_robot_config
    from ..nodes.imu_driver import ImuDriver
    from ..nodes.servo_bus_driver import ServoBusDriver
    from ..ros.conversions import array_to_polygon
    from ..ros.qos import RELIABLE, SENSOR
    from ..ros.spin import spin_nodes
    from ..hw.servo_bus import ServoMap

    rclpy.init()
    imu = ImuDriver(parameter_overrides=[Parameter('port', value=imu_path)])
    servo = ServoBusDriver(parameter_overrides=[Parameter('port', value=bus_path)])
    lis = rclpy.create_node('bench_listener')
    got_imu, got_js = [], []
    lsb = np.radians(2000.0 / 32768.0)
    lis.create_subscription(Imu, '/imu/data', lambda m: got_imu.append(
        (time.monotonic_ns(), int(round(m.angular_velocity.z / lsb)))), SENSOR)
    lis.create_subscription(JointState, '/joint_states',
                            lambda m: got_js.append(time.monotonic_ns()), RELIABLE)
    pub = lis.create_publisher(PolygonStamped, '/foot_positions', RELIABLE)
    stop = threading.Event()
    th = threading.Thread(target=spin_nodes, args=([imu, servo, lis], None, stop),
                          kwargs={'kind': 'single', 'timeout_sec': 0.01})
    th.start()
    robot = load_robot_config()
    smap = ServoMap(robot)
    poses = [robot.nominal_stance, robot.nominal_stance + np.array([0.0, 0.0, 0.02])]
    goal3 = [int(smap.feet_to_ticks(p)[0][2]) for p in poses]
    pubs = []
    time.sleep(1.0)
    t_end = time.monotonic() + args.seconds
    k = 0
    while time.monotonic() < t_end:
        pose = k // 20 % 2  # switch pose every 20 commands (100 ms)
        t = time.monotonic_ns()
        pub.publish(array_to_polygon(poses[pose], lis.get_clock().now().to_msg()))
        if k % 20 == 0:
            pubs.append((t, goal3[pose]))
        k += 1
        time.sleep(0.005)
    time.sleep(0.5)
    stop.set()
    th.join()
    status = servo._status()[2]
    for n in (imu, servo):
        n.close()
        n.destroy_node()
    lis.destroy_node()
    rclpy.shutdown()
    dev = json.loads(parent.recv())
    proc.join(5.0)

    sent = {idx % 32768: t for t, idx in dev['imu_sent']}
    lat = [(t - sent[c]) / 1e6 for t, c in got_imu if c in sent]
    ti = [t for t, _ in got_imu]
    print(f'imu: {len(ti)} samples, rate {(len(ti) - 1) / ((ti[-1] - ti[0]) / 1e9):.1f} Hz, '
          f'latency device write -> /imu/data received: p50 {_pct(lat, 50):.2f} ms, '
          f'p99 {_pct(lat, 99):.2f} ms, max {max(lat):.2f} ms')
    writes = dev['writes']
    step_lat = []
    for t_pub, g in pubs:
        t_w = next((tw for tw, gw in writes if tw >= t_pub and gw == g), None)
        if t_w is not None:
            step_lat.append((t_w - t_pub) / 1e6)
    wt = [t for t, _ in writes]
    print(f'servo: {len(writes)} Sync Writes, rate '
          f'{(len(wt) - 1) / ((wt[-1] - wt[0]) / 1e9):.1f} Hz; /foot_positions publish -> '
          f'Sync Write on the bus: p50 {_pct(step_lat, 50):.2f} ms, max '
          f'{max(step_lat):.2f} ms ({len(step_lat)} steps)')
    print(f'servo: /joint_states rate {(len(got_js) - 1) / ((got_js[-1] - got_js[0]) / 1e9):.1f}'
          f' Hz; Sync Read round trip p50 {status.get("sync_read_ms_p50", float("nan")):.2f} '
          f'ms, max {status.get("sync_read_ms_max", float("nan")):.2f} ms; missing answers '
          f'{status["missing_answers"]} of {3 * status["sync_reads"]}; overruns '
          f'{status["overruns"]} of {status["ticks"]} ticks')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
