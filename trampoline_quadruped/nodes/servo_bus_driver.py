"""
servo_bus_driver: /foot_positions -> IK -> calibration -> 12 servos; /joint_states out.

Services: ``~/enable`` and ``~/estop`` (std_srvs/Trigger). Torque goes off and stays off
(latched) on command timeout, estop, a servo hardware error or the loss of the port (an
unplugged adapter: whatever ``auto_enable`` says, which is about the start only);
``~/enable`` re-arms it.
"""
import threading
import time

from geometry_msgs.msg import PolygonStamped
import numpy as np
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from ..core.legs import JOINT_NAMES
from ..core.robot import load_robot_config
from ..hw import servo_bus
from ..hw.bus_client import ServoBusClient
from ..hw.threads import name_os_thread
from ..ros import cdr
from ..ros.conversions import RawDecoders
from ..ros.diagnostics import Diagnostics, ERROR, OK, WARN
from ..ros.params import ParamBinding
from ..ros.qos import FOOT_POSITIONS, JOINT_STATES, RELIABLE
from ..ros.spin import run_node

NAME = 'servo_bus_driver'
#: a rebooting Dynamixel answers again after about this long (e-manual: REBOOT)
REBOOT_WAIT_S = 0.5
#: a bus tick later than this many periods after the previous one is a stall of this
#: thread (counted in ``stalls``, the longest in ``max_stall_ms``), as foot_mux counts its own
STALL_PERIODS = 2.0


class ServoBusDriver(Node):
    """
    Servo bus driver: a bus thread runs the tick loop (Sync Write + one Sync Read group).

    Callbacks only validate and convert: a command that is malformed, non-finite or in the
    wrong frame is counted and dropped, never sent.
    """

    def __init__(self, **kwargs):
        super().__init__(NAME, **kwargs)
        self._decode = RawDecoders()
        self.params = ParamBinding(self, NAME)
        p = self.params.values
        robot = load_robot_config(p['robot_config'] or None)
        protocol = p['protocol'] or robot.servo_protocol
        self.table = servo_bus.control_table(protocol)
        self.map = servo_bus.ServoMap(robot, self.table)
        self.supervisor = servo_bus.TorqueSupervisor(p['command_timeout'], p['auto_enable'])
        self.scheduler = servo_bus.ReadScheduler(self.map.ids, p['read_decimation'])
        self.budget = servo_bus.bus_budget(p['baud'], protocol, len(self.map.ids),
                                           p['read_decimation'], host_latency_us=0.0,
                                           tick_s=1.0 / p['tick_rate'])
        self._lock = threading.Lock()
        self._goal = None          # latest goal ticks (12,)
        self._goal_new = False
        self._torque_sent = None   # last torque state written (None = unknown)
        self._torque_repeat = 0
        self._need_setup = True
        self._faulted = set()      # ids that reported a hardware error since the last enable
        self._reboot_ids = set()   # ids to REBOOT on the bus thread (asked for by ~/enable)
        self._setup_at = 0         # monotonic ns: setup waits for rebooting servos
        self._last_bus_io = None   # monotonic s of the last tick's bus traffic
        self._connects = 0         # successful opens of the port (the first is the start)
        self.counters = {'commands': 0, 'rejected': 0, 'clamped': 0, 'sync_writes': 0,
                         'sync_reads': 0, 'missing_answers': 0, 'hw_errors': 0,
                         'overruns': 0, 'ticks': 0, 'reboots': 0, 'bus_stalls': 0,
                         'stalls': 0}
        self.max_stall_ms = 0.0     # the bus thread's longest gap between two ticks
        self._last_tick_ns = None
        # the bus loop's period is read once, as _loop does
        self._stall_ns = STALL_PERIODS * 1e9 / p['tick_rate']
        self.last_reject = ''
        self.last_hw_error = ''
        n = len(self.map.ids)
        self.present = np.full(n, np.nan)
        self.velocity = np.zeros(n)
        self.effort = np.zeros(n)
        self.temperature = np.full(n, np.nan)
        self.voltage = np.full(n, np.nan)
        self.missed = np.zeros(n, dtype=int)
        self._idx = {sid: i for i, sid in enumerate(self.map.ids)}
        self.rtt_ms = []

        self.pub = self.create_publisher(JointState, JOINT_STATES, RELIABLE)
        self.create_subscription(PolygonStamped, FOOT_POSITIONS, self._on_feet, RELIABLE,
                                 raw=True)
        self._js_encoders = {}     # names present -> cdr.JointStateEncoder
        self.create_service(Trigger, '~/enable', self._on_enable)
        self.create_service(Trigger, '~/estop', self._on_estop)
        self.bus = ServoBusClient(p['port'], p['baud'], protocol, on_connect=self._on_connect,
                                  name=NAME, echo=p['echo'])
        self.diagnostics = Diagnostics(self, 'servo bus', self._status, hardware_id=p['port'])
        self._stop = threading.Event()
        self.bus.start()
        self._thread = threading.Thread(target=self._loop, name=f'{NAME}-bus', daemon=True)
        self._thread.start()

    # -- ROS callbacks ------------------------------------------------------------------
    def _reject(self, why: str) -> None:
        with self._lock:
            self.counters['rejected'] += 1
            self.last_reject = why
        self.get_logger().warning(f'/foot_positions rejected: {why}',
                                  throttle_duration_sec=1.0)

    def _on_feet(self, buf: bytes) -> None:
        try:
            _, frame, feet = self._decode.polygon(buf)
        except ValueError as exc:
            self._reject(str(exc))
            return
        if frame not in ('', 'base_link'):
            self._reject(f'frame {frame!r} is not base_link')
            return
        try:
            ticks, ik = self.map.feet_to_ticks(feet)
        except (ValueError, OverflowError) as exc:
            self._reject(str(exc))
            return
        now = time.monotonic_ns()
        with self._lock:
            self.counters['commands'] += 1
            self.counters['clamped'] += int(np.count_nonzero(ik.clamped))
            self._goal = ticks
            self._goal_new = True
            self.supervisor.command(now)

    def _on_enable(self, request, response):
        with self._lock:
            ok, message = self.supervisor.enable()
            # A Dynamixel hardware error stays until a REBOOT; then torque and the bus
            # watchdog must be set up again (also after a brown-out that reset them).
            if self._faulted and hasattr(self.table.codec, 'reboot'):
                self._reboot_ids = set(self._faulted)
                message += f'; rebooting servo(s) {sorted(self._faulted)}'
            self._faulted.clear()
            self._need_setup = True
            self._torque_sent = None
        response.success, response.message = ok, message
        self.get_logger().info(f'enable: {message}')
        return response

    def _on_estop(self, request, response):
        with self._lock:
            self.supervisor.latch('estop')
        response.success, response.message = True, 'torque off (latched) until ~/enable'
        self.get_logger().warning('estop: torque off (latched)')
        return response

    # -- bus thread -----------------------------------------------------------------------
    def _on_connect(self) -> None:
        with self._lock:
            self._need_setup = True
            self._torque_sent = None
            self._connects += 1
            if self._connects > 1:
                # A reconnect the bus thread did not see go down (it came back within a
                # tick) latches all the same.
                self._latch_port_lost()

    def _latch_port_lost(self) -> None:
        """
        Latch torque off after the port was lost (call with the lock held).

        The robot may have fallen or been caught while the bus was gone, and the mux keeps
        sending the hop: torque must not come back with the next command, with or without
        ``auto_enable`` (the issue: "torque off latched; replugged: recovers through
        ~/enable"). On the reconnect the setup writes torque off to every servo.
        """
        self.supervisor.latch('port down')

    def _check_watchdog(self, torque: bool) -> bool:
        """
        Latch when the bus was silent for longer than the servos' Bus Watchdog.

        Every tick sends at least a Sync Read, and any instruction packet feeds the
        watchdog; a gap longer than ``bus_watchdog`` (a stalled bus thread) means it has
        tripped and the servos ignore goal positions until it is cleared: torque off
        (latched), and the bus is set up again. Only while torque is on: with torque off
        the setup that ``~/enable`` runs clears a tripped watchdog anyway.
        """
        wd = self.params.values['bus_watchdog']
        now = time.monotonic()
        last, self._last_bus_io = self._last_bus_io, now
        if not (torque and self._torque_sent) or last is None:
            return torque
        if wd > 0 and self.table.watchdog_addr is not None and now - last > wd:
            self.counters['bus_stalls'] += 1
            with self._lock:
                self.supervisor.latch(f'bus silent for {(now - last) * 1e3:.0f} ms > bus '
                                      f'watchdog {wd * 1e3:.0f} ms')
                self._need_setup = True
            return False
        return torque

    def _write_torque(self, on: bool) -> None:
        t = self.table
        data = {sid: bytes([1 if on else 0]) for sid in self.map.ids}
        self.bus.sync_write(t.torque_addr, 1, data)

    def _setup(self) -> None:
        """After (re)connecting: torque off, and arm the Dynamixel bus watchdog."""
        self._write_torque(False)
        wd = servo_bus.watchdog_value(self.params.values['bus_watchdog'])
        if self.table.watchdog_addr is not None:
            addr = self.table.watchdog_addr
            # 0 first: clears a tripped watchdog (-1), then the period.
            self.bus.sync_write(addr, 1, dict.fromkeys(self.map.ids, b'\x00'))
            if wd:
                self.bus.sync_write(addr, 1, {sid: bytes([wd]) for sid in self.map.ids})

    def _loop(self) -> None:
        name_os_thread()
        period = 1.0 / self.params.values['tick_rate']
        next_t = time.monotonic()
        while not self._stop.is_set():
            next_t += period
            delay = next_t - time.monotonic()
            if delay > 0:
                self._stop.wait(delay)
            else:
                self.counters['overruns'] += 1
                if delay < -10 * period:
                    next_t = time.monotonic()
            if self._stop.is_set():
                break
            try:
                self._tick()
            except Exception as exc:  # noqa: BLE001 - the bus thread must keep running
                self.get_logger().error(f'bus tick failed: {exc!r}',
                                        throttle_duration_sec=1.0)

    def _tick(self) -> None:
        now = time.monotonic_ns()
        last, self._last_tick_ns = self._last_tick_ns, now
        gap = now - last if last is not None else 0
        if gap > self._stall_ns:
            # this thread did not run for a while (its process stalled, or the machine):
            # counted, and a command timeout it causes says so
            self.counters['stalls'] += 1
            self.max_stall_ms = max(self.max_stall_ms, gap * 1e-6)
        if not self.bus.transport.connected:
            if self._connects:
                with self._lock:
                    self._latch_port_lost()
            return
        with self._lock:
            # the clock again: a callback may have held the lock, with a newer command
            torque = self.supervisor.tick(time.monotonic_ns(), gap)
            goal = self._goal if self._goal_new else None
            self._goal_new = False
            reboot, self._reboot_ids = self._reboot_ids, set()
            if reboot:
                self._setup_at = now + int(REBOOT_WAIT_S * 1e9)
            setup = self._need_setup and now >= self._setup_at
            if setup:
                self._need_setup = False
        self.counters['ticks'] += 1
        t = self.table
        for sid in sorted(reboot):
            self.bus.send(t.codec.reboot(sid))
            self.counters['reboots'] += 1
        if self._need_setup:
            return                              # servos rebooting: leave the bus alone
        if setup:
            self._setup()
            self._torque_sent = False
        torque = self._check_watchdog(torque)
        if torque and goal is not None:
            blocks = {sid: t.encode_goal(goal[i]) for i, sid in enumerate(self.map.ids)}
            self.bus.sync_write(t.goal_addr, t.goal_size, blocks)
            self.counters['sync_writes'] += 1
        if torque != self._torque_sent:
            if not torque or goal is not None:  # torque on only after a goal was written
                self._write_torque(torque)
                self._torque_sent = torque
                self._torque_repeat = 0
        elif self._torque_sent is not None:
            # Repeat the torque state now and then: a servo that missed it, or rebooted
            # after a brown-out (torque off), gets it again within 40 ticks.
            self._torque_repeat += 1
            if self._torque_repeat >= 40:
                self._write_torque(self._torque_sent)
                self._torque_repeat = 0
        self._read_group()

    def _read_group(self) -> None:
        t = self.table
        ids = self.scheduler.next_group()
        per = self.table.codec.status_bytes(t.present_size) * 10.0 / self.bus.transport.baudrate
        timeout = len(ids) * per + self.params.values['response_timeout']
        t0 = time.perf_counter()
        got = self.bus.sync_read(t.present_addr, t.present_size, ids, timeout)
        self.rtt_ms.append((time.perf_counter() - t0) * 1e3)
        if len(self.rtt_ms) > 1000:
            del self.rtt_ms[:500]
        self.counters['sync_reads'] += 1
        faulted, fault_text = [], []
        for sid in ids:
            i = self._idx[sid]
            pkt = got.get(sid)
            if pkt is None:
                self.missed[i] += 1
                self.counters['missing_answers'] += 1
                continue
            self.missed[i] = 0
            if pkt.error & t.hw_error_mask:
                faulted.append(sid)
                fault_text.append(f'{sid} ({self._error_text(pkt.error)})')
            try:
                s = t.decode_present(pkt.params)
            except ValueError:
                continue
            self.present[i] = s.position
            self.velocity[i] = s.velocity
            self.effort[i] = s.load * self.map.robot.servo_max_torque
            self.temperature[i] = s.temperature
            self.voltage[i] = s.voltage
        if faulted:
            self.counters['hw_errors'] += 1
            self.last_hw_error = ', '.join(fault_text)
            with self._lock:
                # An answer read while ~/enable was rebooting and re-arming is from before
                # the reboot: the fault counts again once the bus is set up.
                if not self._need_setup:
                    self._faulted.update(faulted)
                    self.supervisor.latch('hardware error on id ' + ', '.join(fault_text))
        self._publish_joint_states()

    def _error_text(self, error: int) -> str:
        """Put a status error byte in words (Feetech: its bits; Dynamixel: the alert bit)."""
        names = getattr(self.table.codec, 'error_names', None)
        if names is not None:
            return ', '.join(names(error))
        return f'hardware alert, status 0x{error:02x}'

    def _publish_joint_states(self) -> None:
        known, q, qd, effort = self.map.joint_states(
            self.present.tolist(), self.velocity.tolist(), self.effort.tolist())
        if not any(known):
            return
        enc = self._js_encoders.get(known)
        if enc is None:
            enc = self._js_encoders[known] = cdr.JointStateEncoder(
                [n for n, k in zip(JOINT_NAMES, known) if k])
        sec, nsec = cdr.split_ns(self.get_clock().now().nanoseconds)
        self.pub.publish(enc.encode(sec, nsec, q, qd, effort))

    # -- diagnostics ---------------------------------------------------------------------
    def _status(self):
        with self._lock:
            state, reason = self.supervisor.state, self.supervisor.reason
            values = dict(self.counters)
            values['max_stall_ms'] = round(self.max_stall_ms, 1)
            values['torque_latches'] = self.supervisor.latches
            values['torque_first_latch_mono_ns'] = self.supervisor.first_latch_mono_ns or 0
            values['last_reject'] = self.last_reject
            values['last_hw_error'] = self.last_hw_error
        values.update({'torque': state, 'latch_reason': reason})
        values.update({f'bus_{k}': v for k, v in self.bus.transport.status().items()})
        values.update({f'parser_{k}': v for k, v in self.bus.parser.stats().items()})
        values.update(self.bus.echo.stats())

        # At the diagnostics rate (1 Hz): count_publishers asks the graph.
        publishers = self.count_publishers(FOOT_POSITIONS)
        values['foot_positions_publishers'] = publishers
        values['budget_ms'] = self.budget['t_total_ms']
        if self.rtt_ms:
            values['sync_read_ms_p50'] = float(np.percentile(self.rtt_ms, 50))
            values['sync_read_ms_max'] = float(np.max(self.rtt_ms))
        temps = self.temperature[~np.isnan(self.temperature)]
        if temps.size:
            values['temperature_max_c'] = float(temps.max())
        max_missed = self.params.values['max_missed_reads']
        silent = [sid for sid, m in zip(self.map.ids, self.missed) if m >= max_missed]
        if not self.bus.transport.connected:
            return ERROR, f'port down: {self.bus.transport.last_error or "connecting"}', values
        if 'hardware error' in reason:
            return ERROR, f'torque off (latched): {reason}', values
        if silent:
            return ERROR, f'servo(s) not answering: {", ".join(map(str, silent))}', values
        if state == servo_bus.LATCHED:
            return WARN, f'torque off (latched): {reason}', values
        if publishers > 1:
            return WARN, (f'{publishers} publishers on {FOOT_POSITIONS} (a stray teleop or a '
                          f'second mux?); torque {state}'), values
        return OK, f'torque {state}', values

    def close(self) -> None:
        """Stop the bus thread, turn torque off (best effort), close the port."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(1.0)
        if self.bus.transport.connected:
            for _ in range(2):
                self._write_torque(False)
            time.sleep(0.01)
        self.bus.close()


def main(args=None):
    return run_node(ServoBusDriver, args)


if __name__ == '__main__':
    import sys
    sys.exit(main())
