"""
The floor of the hardware path in Python and rclpy: the same devices, the same topology, no work.

``python -m trampoline_quadruped.cli.bench_hw_bare --ports-yaml PORTS [--seconds 20]
[--json PATH]`` runs against the simulated devices (``python -m
trampoline_quadruped.hw.simulators --ports-yaml PORTS``) what ``trampoline run --mode
hardware`` runs in one process, with everything but the plumbing taken out:

- three reader threads, one per port, each blocking in ``os.read`` on a raw tty whose VMIN
  is a whole message (the IMU's 44-byte burst; five 5-byte foot-switch frames, 5 ms), so
  each read returns once a sample (the kernel still wakes the thread for each chunk that
  arrives, as for the real drivers); no parsing, no checks, no debouncing;
- a servo bus thread on absolute 5 ms deadlines: one write of a Sync Write and a Sync Read
  of three servos (packets made once), then a wait for the three answers' bytes (VMIN);
- each reader and the bus thread publish their topic (``Imu``, ``JointState`` x 2) as bytes
  serialized once, only the stamp patched;
- the controller's shape on one events executor: three relays (IMU and contacts in, a
  ``PolygonStamped`` out per IMU sample), a mux (the three and the IMU and contacts in,
  ``/foot_positions`` out once the three are in), the bus's ``/foot_positions``
  subscription and the run monitor's two; no inverse kinematics, no control.

The topics live under ``/bench_hw``. Prints (or writes) one JSON object: the process's CPU %
of one core over the window and per thread, messages per second, the longest gap between
two ``/foot_positions``. ``trampoline bench`` runs it beside the real graph (section c);
nothing here is what a robot should run.
"""
import argparse
import json
import os
import select
import struct
import sys
import termios
import threading
import time
import tty
from typing import Dict, List, Optional

from .bench import thread_stats
from ..hw.simulators import read_ports_yaml

NS = '/bench_hw'
RATE_HZ = 200.0
#: WitMotion: four 11-byte frames a sample (0x51 0x52 0x53 0x59)
IMU_BURST = 44
#: foot-switch board: 5-byte frames at 1 kHz, five of them a tick
FEET_WAKE = 25
#: the servos answering each Sync Read (read_decimation 4 of 12 servos)
READ_IDS = 3
BUS_ANSWER_WAIT_MS = 3
_STAMP = struct.Struct('<iI')


def _open_raw(path: str, vmin: int) -> int:
    fd = os.open(path, os.O_RDWR | os.O_NOCTTY)
    tty.setraw(fd)
    attrs = termios.tcgetattr(fd)
    attrs[6][termios.VMIN] = vmin
    attrs[6][termios.VTIME] = 0
    termios.tcsetattr(fd, termios.TCSANOW, attrs)
    return fd


def _template(msg) -> bytearray:
    from rclpy.serialization import serialize_message
    return bytearray(serialize_message(msg))


def _stamped(buf: bytearray) -> bytes:
    ns = time.time_ns()
    _STAMP.pack_into(buf, 4, ns // 1_000_000_000, ns % 1_000_000_000)
    return bytes(buf)


def _thread_ticks() -> Dict[int, tuple]:
    """Thread id -> (CPU clock ticks, voluntary context switches), from /proc."""
    return {tid: (user + system, vol)
            for tid, (_, user, system, vol, _, _) in thread_stats(os.getpid()).items()}


class BareHardware:
    """The plumbing of the one-process hardware graph, against the simulated devices."""

    def __init__(self, ports: Dict[str, str]):
        import rclpy
        from geometry_msgs.msg import Point32, PolygonStamped
        from sensor_msgs.msg import Imu, JointState

        from ..core.legs import JOINT_NAMES, LEGS
        from ..hw import dynamixel
        from ..hw.servo_bus import DYNAMIXEL_X
        from ..ros.qos import RELIABLE, SENSOR
        from ..ros.spin import make_executor

        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx)
        self.stop = threading.Event()
        self.counts = {'imu': 0, 'feet': 0, 'bus': 0, 'bus_missing': 0, 'foot_positions': 0}
        self.tids: Dict[str, int] = {'main': threading.get_native_id()}
        self.max_gap_ns = 0
        self._last_out_ns: Optional[int] = None
        self._got = 0

        def node(name):
            n = rclpy.create_node(f'bench_hw_{name}', context=self.ctx)
            self.nodes.append(n)
            return n

        self.nodes: list = []
        self._fds: List[int] = []

        imu = Imu()
        imu.header.frame_id = 'imu_link'
        imu.orientation.w = 1.0
        contacts = JointState()
        contacts.name = list(LEGS)
        contacts.position = [0.0] * 4
        joints = JointState()
        joints.name = list(JOINT_NAMES)
        joints.position = joints.velocity = joints.effort = [0.0] * len(JOINT_NAMES)
        poly = PolygonStamped()
        poly.header.frame_id = 'base_link'
        poly.polygon.points = [Point32(x=0.2, y=0.1, z=-0.19) for _ in range(4)]
        self._t = {'imu': _template(imu), 'feet': _template(contacts),
                   'joints': _template(joints), 'poly': bytes(_template(poly))}
        # the drivers: the IMU's and the servo bus's threads publish; the foot-switch
        # driver's reader only reads, its 200 Hz timer publishes (as the real one)
        self.pub_imu = node('imu_driver').create_publisher(Imu, NS + '/imu', SENSOR)
        feet = node('foot_switch_driver')
        self.pub_feet = feet.create_publisher(JointState, NS + '/foot_contacts', SENSOR)
        feet.create_timer(1.0 / RATE_HZ, self._feet_refresh)
        bus = node('servo_bus_driver')
        self.pub_joints = bus.create_publisher(JointState, NS + '/joint_states', RELIABLE)
        self.goal = b''
        bus.create_subscription(PolygonStamped, NS + '/foot_positions', self._on_goal,
                                RELIABLE, raw=True)
        for name in ('gait', 'balance', 'motion'):     # the three generators
            n = node(name)
            pub = n.create_publisher(PolygonStamped, f'{NS}/{name}', RELIABLE)
            n.create_subscription(JointState, NS + '/foot_contacts', lambda _b: None,
                                  SENSOR, raw=True)
            n.create_subscription(Imu, NS + '/imu',
                                  lambda _b, p=pub: p.publish(self._t['poly']), SENSOR,
                                  raw=True)
        mux = node('foot_mux')
        self.pub_out = mux.create_publisher(PolygonStamped, NS + '/foot_positions', RELIABLE)
        for name in ('gait', 'balance', 'motion'):
            mux.create_subscription(PolygonStamped, f'{NS}/{name}', self._on_input,
                                    RELIABLE, raw=True)
        mux.create_timer(0.01, lambda: None)           # its watchdog
        monitor = node('monitor')                      # trampoline run's observer
        for n in (mux, monitor):
            n.create_subscription(Imu, NS + '/imu', lambda _b: None, SENSOR, raw=True)
            n.create_subscription(JointState, NS + '/foot_contacts', lambda _b: None,
                                  SENSOR, raw=True)
        self.executor = make_executor(self.ctx)
        for n in self.nodes:
            self.executor.add_node(n)

        t = DYNAMIXEL_X
        goals = {sid: t.encode_goal(2048) for sid in range(1, 13)}
        groups = [list(range(1 + k * READ_IDS, 1 + (k + 1) * READ_IDS)) for k in range(4)]
        self._bus_packets = [dynamixel.sync_write(t.goal_addr, t.goal_size, goals)
                             + dynamixel.sync_read(t.present_addr, t.present_size, g)
                             for g in groups]
        answer = READ_IDS * dynamixel.status_bytes(t.present_size)
        self._threads = [
            self._reader('imu', ports['imu'], IMU_BURST, self.pub_imu, 'imu'),
            self._reader('feet', ports['feet'], FEET_WAKE, None, 'feet')]
        bus_fd = _open_raw(ports['servos'], answer)
        self._fds.append(bus_fd)
        self._threads.append(threading.Thread(target=self._bus, args=(bus_fd,), name='bus',
                                              daemon=True))

    # -- threads ---------------------------------------------------------------------------
    def _reader(self, name: str, path: str, vmin: int, pub, template: str):
        fd = _open_raw(path, vmin)
        self._fds.append(fd)

        def run():
            self.tids[name] = threading.get_native_id()
            buf = self._t[template]
            while not self.stop.is_set():
                try:
                    os.read(fd, 4096)
                    if pub is not None:
                        pub.publish(_stamped(buf))
                except Exception:  # noqa: BLE001 - the port or the context went away
                    return
                self.counts[name] += 1
        return threading.Thread(target=run, name=name, daemon=True)

    def _bus(self, fd: int) -> None:
        self.tids['bus'] = threading.get_native_id()
        poller = select.poll()
        poller.register(fd, select.POLLIN)
        period = 1.0 / RATE_HZ
        next_t = time.monotonic()
        k = 0
        buf = self._t['joints']
        while not self.stop.is_set():
            next_t += period
            delay = next_t - time.monotonic()
            if delay > 0:
                self.stop.wait(delay)
            try:
                os.write(fd, self._bus_packets[k % 4])
                k += 1
                if poller.poll(BUS_ANSWER_WAIT_MS):
                    os.read(fd, 4096)
                else:
                    self.counts['bus_missing'] += 1
                self.pub_joints.publish(_stamped(buf))
            except Exception:  # noqa: BLE001 - the port or the context went away
                return
            self.counts['bus'] += 1

    # -- callbacks -------------------------------------------------------------------------
    def _on_input(self, _buf: bytes) -> None:
        self._got += 1
        if self._got == 3:
            self._got = 0
            self.pub_out.publish(self._t['poly'])
            now = time.monotonic_ns()
            if self._last_out_ns is not None:
                self.max_gap_ns = max(self.max_gap_ns, now - self._last_out_ns)
            self._last_out_ns = now
            self.counts['foot_positions'] += 1

    def _feet_refresh(self) -> None:
        self.pub_feet.publish(_stamped(self._t['feet']))

    def _on_goal(self, buf: bytes) -> None:
        self.goal = buf

    # -- run -------------------------------------------------------------------------------
    def run(self, seconds: float, warm_s: float = 3.0) -> dict:
        import gc
        from ..ros.spin import Spinner
        from .run import SWITCH_INTERVAL_S
        sys.setswitchinterval(SWITCH_INTERVAL_S)
        gc.collect()
        gc.freeze()
        spinner = Spinner(self.executor, self.nodes[0])
        for th in self._threads:
            th.start()
        try:
            end = time.monotonic() + warm_s
            while time.monotonic() < end:
                spinner.spin()
            hz = os.sysconf('SC_CLK_TCK')
            a, c0, t0 = _thread_ticks(), dict(self.counts), time.monotonic()
            self.max_gap_ns = 0
            end = t0 + seconds
            while time.monotonic() < end:
                spinner.spin()
            b, dt = _thread_ticks(), time.monotonic() - t0
        finally:
            self.stop.set()
            spinner.close()
        names = {tid: name for name, tid in self.tids.items()}
        threads: Dict[str, float] = {}
        wakes: Dict[str, float] = {}
        for tid, (ticks, vol) in b.items():
            if tid in a:
                name = names.get(tid, 'rclpy/DDS')
                threads[name] = threads.get(name, 0.0) + 100.0 * (ticks - a[tid][0]) / hz / dt
                wakes[name] = wakes.get(name, 0.0) + (vol - a[tid][1]) / dt
        rates = {k: round((self.counts[k] - c0[k]) / dt, 1) for k in self.counts}
        return {'seconds': round(dt, 2), 'cpu_pct': round(sum(threads.values()), 1),
                'threads_pct': {k: round(v, 1) for k, v in sorted(threads.items())},
                'voluntary_switches_per_s': {k: round(v) for k, v in sorted(wakes.items())},
                'per_s': rates, 'max_gap_ms': round(self.max_gap_ns * 1e-6, 2)}

    def close(self) -> None:
        import rclpy
        self.stop.set()
        # The readers leave their blocking read() with the device's next message (5 ms);
        # a port is closed only once its thread is out (never under a read in progress).
        for th, fd in zip(self._threads, self._fds):
            if th.ident is not None:
                th.join(0.5)
            if not th.is_alive():
                try:
                    os.close(fd)
                except OSError:
                    pass
        self.executor.shutdown()
        for n in self.nodes:
            n.destroy_node()
        rclpy.try_shutdown(context=self.ctx)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    ap.add_argument('--ports-yaml', required=True, metavar='PATH')
    ap.add_argument('--seconds', type=float, default=20.0)
    ap.add_argument('--warm', type=float, default=3.0, metavar='S')
    ap.add_argument('--json', default='-', metavar='PATH', help="'-' = standard output")
    args = ap.parse_args(argv)
    from ..ros import dds_profile
    if not dds_profile.apply_or_report('bench_hw_bare'):
        return 2
    try:
        ports = read_ports_yaml(args.ports_yaml)
        bare = BareHardware(ports)
    except (OSError, ValueError) as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 2
    try:
        out = bare.run(args.seconds, args.warm)
    finally:
        bare.close()
    text = json.dumps(out, indent=1, sort_keys=True)
    if args.json == '-':
        print(text)
    else:
        with open(args.json, 'w') as f:
            f.write(text + '\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
