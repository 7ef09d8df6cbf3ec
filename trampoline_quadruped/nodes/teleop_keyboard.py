"""teleop_keyboard: a terminal teleop publishing /cmd_vel (teleop_twist_keyboard layout)."""
import os
import select
import signal
import sys
import termios
import threading
import tty

from geometry_msgs.msg import Twist
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from ..core.teleop_keys import HELP, TeleopState
from ..ros import dds_profile
from ..ros.params import ParamBinding
from ..ros.qos import CMD_VEL, RELIABLE


class TeleopKeyboard(Node):
    """Publishes the current command at ``repeat_rate`` (so cmd_timeout never bites)."""

    def __init__(self, **kwargs):
        super().__init__('teleop_keyboard', **kwargs)
        self.binding = ParamBinding(self, 'teleop_keyboard', self._params_changed)
        v = self.binding.values
        self.state = TeleopState(speed=v['speed'], turn=v['turn'], step=v['speed_step'])
        self.pub = self.create_publisher(Twist, CMD_VEL, RELIABLE)
        self._timer = self.create_timer(1.0 / v['repeat_rate'], self.publish)

    def _params_changed(self, values) -> None:
        self.state.speed, self.state.turn = values['speed'], values['turn']
        self.state.step = values['speed_step']
        if values['repeat_rate'] != self.binding.values['repeat_rate']:
            self._timer.destroy()
            self._timer = self.create_timer(1.0 / values['repeat_rate'], self.publish)

    def publish(self) -> None:
        vx, vy, wz = self.state.twist()
        msg = Twist()
        msg.linear.x, msg.linear.y, msg.angular.z = float(vx), float(vy), float(wz)
        self.pub.publish(msg)

    def stop(self) -> None:
        self.state.key('k')
        self.publish()


def main(args=None):
    if not os.isatty(sys.stdin.fileno()):
        print('teleop_keyboard: stdin is not a terminal; run it in a terminal '
              '(or publish geometry_msgs/Twist on /cmd_vel yourself)', file=sys.stderr)
        return 2
    if not dds_profile.apply_or_report('teleop_keyboard'):
        return 2
    # Our own SIGINT handler: the context must outlive Ctrl-C so the zero Twist goes out.
    stop = threading.Event()
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    node = TeleopKeyboard()
    old = termios.tcgetattr(sys.stdin)
    print(HELP + '\nCTRL-C to quit\r')
    try:
        tty.setcbreak(sys.stdin.fileno())
        while rclpy.ok() and not stop.is_set():
            rclpy.spin_once(node, timeout_sec=0.02)
            ready, _, _ = select.select([sys.stdin], [], [], 0.0)
            if ready:
                ch = sys.stdin.read(1)
                if ch == '\x03':
                    break
                line = node.state.key(ch)
                if line:
                    print(line + '\r')
                node.publish()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        termios.tcsetattr(sys.stdin, termios.TCSADRAIN, old)
        node.stop()                               # zero Twist, so the robot stops now
        rclpy.spin_once(node, timeout_sec=0.1)    # let it go out before we leave
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
