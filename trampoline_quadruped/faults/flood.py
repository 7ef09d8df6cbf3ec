"""
A stray teleop in a process of its own: ``/cmd_vel`` at a high rate, part of it NaN/inf.

``python -m trampoline_quadruped.faults.flood --rate 5000 --seconds 3 --bad 0.5`` prints
one JSON line with what it sent (``sent``, ``bad``, ``seconds``, ``rate_hz``).
"""
import argparse
import json
import math
import sys
import time

BURST_S = 0.001     # the sleep between bursts (s): the rate holds on average, not per message


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    ap.add_argument('--rate', type=float, default=5000.0, help='messages per second')
    ap.add_argument('--seconds', type=float, default=3.0)
    ap.add_argument('--bad', type=float, default=0.5, help='fraction NaN/inf')
    ap.add_argument('--wait-subscribers', type=float, default=20.0, metavar='S')
    args = ap.parse_args(argv)
    import rclpy
    from geometry_msgs.msg import Twist

    from ..ros import dds_profile
    from ..ros.qos import CMD_VEL, RELIABLE
    if not dds_profile.apply_or_report('flood'):
        return 2
    rclpy.init()
    node = rclpy.create_node('faults_cmd_vel_flood')
    pub = node.create_publisher(Twist, CMD_VEL, RELIABLE)
    end = time.monotonic() + args.wait_subscribers
    while pub.get_subscription_count() < 1 and time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
    good, nan, inf = Twist(), Twist(), Twist()
    good.linear.x = 0.05
    nan.linear.x = math.nan
    inf.angular.z = math.inf
    period = 1.0 / args.rate
    sent = bad = 0
    t0 = time.monotonic()
    next_t = t0
    every = round(1.0 / args.bad) if args.bad > 0 else 0
    while True:
        now = time.monotonic()
        if now - t0 >= args.seconds:
            break
        if now < next_t:
            # Sleep, in bursts of ~1 ms (5 messages at 5 kHz), rather than busy-wait: a
            # busy loop takes a whole core, and on a small machine the twin's rate then
            # falls for want of CPU whoever takes the messages (measured: a busy 5 kHz
            # flood on a topic nobody subscribes cost the twin as much as one on /cmd_vel).
            time.sleep(max(next_t - now, BURST_S))
            continue
        next_t += period
        if every and sent % every == 0:
            pub.publish(nan if bad % 2 == 0 else inf)
            bad += 1
        else:
            pub.publish(good)
        sent += 1
    dt = time.monotonic() - t0
    print(json.dumps({'sent': sent, 'bad': bad, 'seconds': dt, 'rate_hz': sent / dt}),
          flush=True)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
