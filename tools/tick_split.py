"""
Where a lockstep tick's time goes, part by part, without the twin's physics.

    .venv/bin/python tools/tick_split.py callbacks [TICKS]
    .venv/bin/python tools/tick_split.py lockstep [sim] [monitor] [SECONDS]

``callbacks``: the four controller nodes' callbacks called directly with the serialized
messages of TICKS ticks (no transport, no executor): CPU time per tick, then a cProfile of
the same ticks sorted by own time.

``lockstep``: the four controller nodes on one executor, fed in lockstep by a bare source
(the next tick's /clock, /foot_contacts and /imu/data as soon as /foot_positions answers):
wall and CPU time per tick. ``sim`` runs them on sim time as ``trampoline run --mode sim``
does (one /clock subscription per process), ``monitor`` adds the run monitor.

Set ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and a ``ROS_DOMAIN_ID`` of your own. The
machine's speed drifts: compare figures of back-to-back runs (docs/PERFORMANCE.md).
"""
import cProfile
import pstats
import sys
import time

from geometry_msgs.msg import PolygonStamped
import rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import Imu, JointState

from trampoline_quadruped.core.legs import LEGS
from trampoline_quadruped.core.robot import config_path
from trampoline_quadruped.nodes.balance_generator import BalanceGenerator
from trampoline_quadruped.nodes.foot_mux import FootMux
from trampoline_quadruped.nodes.gait_generator import GaitGenerator
from trampoline_quadruped.nodes.motion_generator import MotionGenerator
from trampoline_quadruped.ros import cdr
from trampoline_quadruped.ros.qos import (CLOCK, FOOT_CONTACTS, FOOT_POSITIONS, IMU, RELIABLE,
                                          SENSOR)
from trampoline_quadruped.ros.spin import make_executor, share_sim_clock, Spinner

DT_NS = 5_000_000


def _down(k: int) -> float:
    return 1.0 if k % 70 < 20 else 0.0          # 0.1 s stance in 0.35 s, like Table 1


def _controller(sim: bool):
    args = ['--ros-args', '--params-file', str(config_path('hopping.yaml'))]
    over = [Parameter('use_sim_time', value=sim)]
    return [GaitGenerator(cli_args=args, parameter_overrides=over),
            BalanceGenerator(cli_args=args, parameter_overrides=over),
            MotionGenerator(cli_args=args, parameter_overrides=over),
            FootMux(cli_args=args, parameter_overrides=over + [
                Parameter('stale_timeout', value=5.0)])]


def callbacks(ticks: int) -> None:
    nodes = _controller(False)
    mux = nodes[3]
    # The bytes the drivers, sim_bridge and the generators send (ros/cdr.py encoders): an
    # rclpy-serialized JointState leaves its padding bytes undefined, which the decoders'
    # fast path does not take for the same layout, so it would measure the slow path.
    enc_c, enc_i = cdr.JointStateEncoder(LEGS), cdr.ImuEncoder('imu_link')
    enc_p = cdr.PolygonEncoder('base_link')
    msgs = []
    for k in range(ticks):
        sec, nsec = cdr.split_ns(10**9 + k * DT_NS)
        msgs.append((enc_c.encode(sec, nsec, [_down(k)] * 4),
                     enc_i.encode(sec, nsec, (0.0, 0.0, 0.0, 1.0), (0.0, 0.0, 0.0),
                                  (0.0, 0.0, 9.81)),
                     enc_p.encode(sec, nsec, [0.2, 0.1, -0.19] * 4)))

    def run():
        for c, m, p in msgs:
            for n in nodes[:3]:
                n._on_contacts(c)   # noqa: SLF001 - the subscription callbacks themselves
                n._on_imu(m)        # noqa: SLF001
            mux._on_contacts(c)     # noqa: SLF001
            mux._on_imu(m)          # noqa: SLF001
            for name in ('gait', 'balance', 'motion'):
                mux._on_input(name, p)  # noqa: SLF001
    run()
    t = time.process_time()
    run()
    print(f'controller callbacks: {(time.process_time() - t) / ticks * 1e6:.1f} us CPU per tick')
    prof = cProfile.Profile()
    prof.enable()
    run()
    prof.disable()
    pstats.Stats(prof).sort_stats('tottime').print_stats(25)


class _Source(Node):
    def __init__(self):
        super().__init__('tick_split_source')
        self.pubs = (self.create_publisher(ClockMsg, CLOCK, RELIABLE),
                     self.create_publisher(JointState, FOOT_CONTACTS, SENSOR),
                     self.create_publisher(Imu, IMU, SENSOR))
        self.enc_imu, self.enc_contacts = cdr.ImuEncoder('imu_link'), cdr.JointStateEncoder(LEGS)
        self.k = self.answers = 0
        self.running = False
        self.create_subscription(PolygonStamped, FOOT_POSITIONS, self._on_answer, RELIABLE,
                                 raw=True)

    def tick(self) -> None:
        sec, nsec = cdr.split_ns(10**9 + self.k * DT_NS)
        self.k += 1
        clock, contacts, imu = self.pubs
        clock.publish(cdr.encode_clock(sec, nsec))
        contacts.publish(self.enc_contacts.encode(sec, nsec, [_down(self.k)] * 4, (), [0.0] * 4))
        imu.publish(self.enc_imu.encode(sec, nsec, (0, 0, 0, 1.0), (0, 0, 0), (0, 0, 9.8)))

    def _on_answer(self, _buf) -> None:
        self.answers += 1
        if self.running:
            self.tick()


def lockstep(sim: bool, monitor: bool, seconds: float) -> None:
    nodes = _controller(sim)
    if monitor:
        from trampoline_quadruped.ros.monitor import RunMonitor
        nodes.append(RunMonitor(parameter_overrides=[Parameter('use_sim_time', value=sim)]))
    src = _Source()
    if sim:
        share_sim_clock(nodes)
    executor = make_executor()
    for n in nodes + [src]:
        executor.add_node(n)
    spinner = Spinner(executor, src)
    end = time.monotonic() + 5.0                      # discovery, parameters
    while time.monotonic() < end:
        spinner.spin()
    src.running = True
    src.tick()
    for _ in range(20):
        spinner.spin()
    n0, t0, c0 = src.answers, time.perf_counter(), time.process_time()
    while time.perf_counter() < t0 + seconds:
        spinner.spin()
    n = src.answers - n0
    print(f'lockstep sim={sim} monitor={monitor}: {(time.perf_counter() - t0) / n * 1e3:.3f} ms '
          f'wall, {(time.process_time() - c0) / n * 1e3:.3f} ms CPU per tick ({n} ticks)')


def main(argv) -> int:
    if not argv or argv[0] not in ('callbacks', 'lockstep'):
        print(__doc__, file=sys.stderr)
        return 2
    from trampoline_quadruped.ros import dds_profile
    dds_profile.apply()                 # as the package's executables start
    rclpy.init()
    numbers = [a for a in argv[1:] if a.replace('.', '', 1).isdigit()]
    if argv[0] == 'callbacks':
        callbacks(int(numbers[0]) if numbers else 3000)
    else:
        lockstep('sim' in argv, 'monitor' in argv, float(numbers[0]) if numbers else 4.0)
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
