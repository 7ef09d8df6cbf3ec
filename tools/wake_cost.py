"""
The CPU cost of the same work done hot and after a sleep (a reader thread's wake-up).

``python tools/wake_cost.py``: ``ImuDriver._on_data`` on one simulated 200 Hz burst (its
port is never opened), thread CPU time (``time.thread_time()``) per call over 400 calls,
back to back and after ``time.sleep`` of 0.5 ms and 5 ms. Prints one line per gap.
"""
import time


def main() -> int:
    import rclpy
    from rclpy.parameter import Parameter
    from trampoline_quadruped.hw.simulators import ImuSimulator
    from trampoline_quadruped.nodes.imu_driver import ImuDriver
    burst = ImuSimulator(200.0).burst()
    from trampoline_quadruped.ros import dds_profile
    dds_profile.apply()                 # as the package's executables start
    rclpy.init()
    node = ImuDriver(parameter_overrides=[Parameter('port', value='/nonexistent'),
                                          Parameter('configure_device', value=False)])
    try:
        for _ in range(100):
            node._on_data(burst)                   # warm up
        for gap in (0.0, 0.0005, 0.005):
            total = 0.0
            for _ in range(400):
                if gap:
                    time.sleep(gap)
                t = time.thread_time()
                node._on_data(burst)
                total += time.thread_time() - t
            print(f'after a {gap * 1e3:.1f} ms sleep: {total / 400 * 1e6:.0f} us of CPU a call')
    finally:
        node.close()
        node.destroy_node()
        rclpy.shutdown()
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
