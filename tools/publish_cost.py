"""
What one publish costs in one process: its thread's CPU, and the process's.

    .venv/bin/python tools/publish_cost.py [SUBSCRIBERS] [--seconds 10]

A node publishes a serialized ``/foot_contacts``-shaped ``JointState`` at 200 Hz on two
topics, one from a timer on the events executor and one from a thread of its own (as a
driver's reader does); ``SUBSCRIBERS`` nodes (default 3) subscribe both, on the same
executor. Prints, for each, the microseconds of thread CPU a publish took, the messages
delivered and the process's CPU % of one core. Run it with
``FASTRTPS_DEFAULT_PROFILES_FILE`` pointing at a Fast DDS profile to compare middleware
settings, e.g. ``<dds><library_settings><intraprocess_delivery>OFF</intraprocess_delivery>
</library_settings></dds>`` (FULL is the default). Set ``ROS_AUTOMATIC_DISCOVERY_RANGE=
LOCALHOST`` and a ``ROS_DOMAIN_ID`` of your own; asserts nothing.
"""
import argparse
import threading
import time


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    ap.add_argument('subscribers', type=int, nargs='?', default=3)
    ap.add_argument('--seconds', type=float, default=10.0)
    args = ap.parse_args(argv)
    import rclpy
    from rclpy.clock import Clock, ClockType
    from rclpy.experimental import EventsExecutor
    from sensor_msgs.msg import JointState

    from trampoline_quadruped.core.legs import LEGS
    from trampoline_quadruped.ros import cdr
    from trampoline_quadruped.ros.qos import SENSOR
    from trampoline_quadruped.ros.spin import Spinner

    from trampoline_quadruped.ros import dds_profile
    dds_profile.apply()                 # as the package's executables start
    rclpy.init()
    source = rclpy.create_node('publish_cost_source')
    subs = [rclpy.create_node(f'publish_cost_sub{i}') for i in range(args.subscribers)]
    pubs = {kind: source.create_publisher(JointState, f'/publish_cost/{kind}', SENSOR)
            for kind in ('timer', 'thread')}
    delivered = [0]

    def on_msg(_buf):
        delivered[0] += 1

    for node in subs:
        for kind in pubs:
            node.create_subscription(JointState, f'/publish_cost/{kind}', on_msg, SENSOR,
                                     raw=True)
    data = cdr.JointStateEncoder(LEGS).encode(1, 2, [1.0, 0.0, 0.0, 1.0])
    cost = {kind: [0, 0] for kind in pubs}

    def publish(kind):
        t0 = time.thread_time_ns()
        pubs[kind].publish(data)
        c = cost[kind]
        c[0] += time.thread_time_ns() - t0
        c[1] += 1

    source.create_timer(0.005, lambda: publish('timer'),
                        clock=Clock(clock_type=ClockType.STEADY_TIME))
    stop = threading.Event()

    def paced():
        next_t = time.monotonic()
        while not stop.is_set():
            next_t += 0.005
            delay = next_t - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            publish('thread')

    executor = EventsExecutor()
    for node in [source] + subs:
        executor.add_node(node)
    spinner = Spinner(executor, source)
    th = threading.Thread(target=paced, daemon=True)
    th.start()
    c0, w0 = time.process_time(), time.monotonic()
    while time.monotonic() - w0 < args.seconds:
        spinner.spin()
    stop.set()
    th.join()
    cpu = (time.process_time() - c0) / (time.monotonic() - w0) * 100.0
    for kind, (ns, n) in cost.items():
        print(f'from a {kind}: {n} publishes, {ns / max(n, 1) / 1e3:.1f} us of thread CPU each')
    print(f'{args.subscribers} subscribers: {delivered[0]} delivered; process {cpu:.1f} % '
          f'of one core')
    spinner.close()
    for node in [source] + subs:
        executor.remove_node(node)
        node.destroy_node()
    rclpy.shutdown()
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
