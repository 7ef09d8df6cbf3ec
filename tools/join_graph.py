r"""
Processes that join a running graph for a while and leave, as ``ros2 topic echo`` does.

    .venv/bin/python tools/join_graph.py [--count 10] [--every 5] [--hold 1.5] [--after 12]
        [--profile fastdds|package]

Each join is a new process (a new DDS participant): a plain rclpy node that subscribes
``/imu/data``, ``/joint_states`` and ``/foot_positions`` with the sensor-data QoS, spins for
``--hold`` seconds and exits, printing how many messages it got. The first join starts
``--after`` seconds from now, the next ones ``--every`` seconds after the one before
started, or as soon as it ended when it took longer (a joiner's own start-up takes about
a second here). A joiner runs with Fast DDS's defaults (``--profile fastdds``, a profile
file in the environment dropped), as a tool from outside the package does; ``--profile
package`` gives it the package's own Fast DDS profile, as ``mcap_recorder`` or
``teleop_keyboard`` have (trampoline_quadruped/ros/dds_profile.py). Beside a hardware run:

    .venv/bin/python -m trampoline_quadruped.hw.simulators --ports-yaml PORTS &
    .venv/bin/trampoline run --mode hardware --params config/hardware.yaml \
        --params PORTS --params config/hopping.yaml --duration 60 \
        [--separate-processes] --summary-json S.json &
    .venv/bin/python tools/join_graph.py

then read ``safe_stance`` / ``safe_reason`` and ``torque_latches`` / ``torque_reason`` in
``S.json`` (docs/PERFORMANCE.md, "The 333 ms publish stall" and the section after it).
Set ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and the run's ``ROS_DOMAIN_ID``. Asserts
nothing.
"""
import argparse
import os
import subprocess
import sys
import time


def join_once(hold_s: float) -> int:
    """Join the graph for ``hold_s`` seconds; returns the messages received."""
    import rclpy
    from geometry_msgs.msg import PolygonStamped
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import Imu, JointState

    rclpy.init()
    node = rclpy.create_node('graph_joiner')
    got = [0]

    def count(_msg) -> None:
        got[0] += 1

    for typ, topic in ((Imu, '/imu/data'), (JointState, '/joint_states'),
                       (PolygonStamped, '/foot_positions')):
        node.create_subscription(typ, topic, count, qos_profile_sensor_data)
    end = time.monotonic() + hold_s
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
    node.destroy_node()
    rclpy.try_shutdown()
    return got[0]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0].strip())
    p.add_argument('--count', type=int, default=10, help='joins (default 10)')
    p.add_argument('--every', type=float, default=5.0, metavar='S',
                   help='seconds from one join to the next (default 5)')
    p.add_argument('--hold', type=float, default=1.5, metavar='S',
                   help='how long each joiner stays (default 1.5)')
    p.add_argument('--after', type=float, default=12.0, metavar='S',
                   help='seconds before the first join (default 12)')
    p.add_argument('--profile', choices=('fastdds', 'package'), default='fastdds',
                   help="the joiners' middleware profile: Fast DDS's defaults, as a tool "
                        "from outside the package (default), or the package's own")
    p.add_argument('--once', action='store_true', help=argparse.SUPPRESS)
    a = p.parse_args(argv)
    if not all(x >= 0 for x in (a.every, a.hold, a.after)) or a.count < 0:
        p.error('--count, --every, --hold and --after must be >= 0')
    if a.once:
        if a.profile == 'package':
            from trampoline_quadruped.ros import dds_profile
            dds_profile.apply()
        print(f'joiner got {join_once(a.hold)} messages', flush=True)
        return 0
    env = dict(os.environ)
    if a.profile == 'fastdds':
        from trampoline_quadruped.ros import dds_profile
        for var in (dds_profile.PROFILE_VAR, dds_profile.MARK_VAR):
            env.pop(var, None)
    t0 = time.monotonic() + a.after
    for k in range(a.count):
        delay = t0 + k * a.every - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        start = time.monotonic_ns()
        try:
            r = subprocess.run([sys.executable, __file__, '--once', '--hold', str(a.hold),
                                '--profile', a.profile], env=env,
                               capture_output=True, text=True, timeout=a.hold + 30.0)
            said = r.stdout.strip() or r.stderr.strip()
        except subprocess.TimeoutExpired:
            said = f'no answer in {a.hold + 30.0:.0f} s (killed)'
        print(f'join {k} at monotonic {start}: {said}', flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
