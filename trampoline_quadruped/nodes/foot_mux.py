"""
foot_mux: gait + balance + motion -> workspace clamp -> safety -> /foot_positions.

Publishes once per IMU tick: as soon as the three generator outputs carrying that tick's
stamp are in, or ``input_deadline`` after the IMU sample with the latest ones (counted as
late). Up to three ticks may wait at once (IMU samples that arrive back to back), served
oldest first. A stale input, a non-finite value or too much tilt latches the safe stance
(reported as ERROR on /diagnostics) until ``~/reset`` (std_srvs/Trigger).

Staleness is judged by a watchdog timer every ``WATCHDOG_PERIOD_S``. The IMU is stale
when none was received for ``stale_timeout``. A generator is stale when an IMU sample
that this node received ``stale_timeout`` ago is still unanswered by it (its outputs carry
the stamps of the samples they answer), so a backlog in the executor, where the IMU
sample and the generator's answer wait in the same queue, is not taken for a dead
generator; a generator silent for ``RX_BACKSTOP`` x ``stale_timeout`` is stale whatever
its stamps say. When the watchdog itself ran late (this process did not run for more than
``STALL_PERIODS`` periods: the OS scheduler, a busy core) or right after such a run (a
queued repeat), the inputs that arrived meanwhile are still queued behind it: that check
is skipped (counted as a stall, with the longest one, on /diagnostics) and the next
regular one decides; a run of late checks is judged every other time. A dead input is
still caught within ``stale_timeout`` + 2 periods; a stalled controller alone does not
latch the stance (measured before: a 35 ms garbage collection did, mid-hop).

Before it latches on a stale input (IMU, generator or contacts), the mux takes what is
already received but still queued on its own subscriptions, runs those callbacks in the
order the messages were received (each as received then), and judges again
(``_take_queued``): in one busy
executor an answer can wait in this node's queue behind other callbacks while the watchdog
runs on time. A dead input has nothing queued. Counted on /diagnostics as
``stale_rechecks``, ``stale_averted`` and ``queued_taken``.

``/foot_contacts`` is judged the same way, by the same watchdog: the contacts are stale
when the oldest IMU sample received since the newest contacts message was received more
than ``contacts_timeout`` ago (``/foot_contacts stale``), so a dead foot-switch board or
driver (the driver goes silent when its board stops or freezes) is caught within
``contacts_timeout`` + one IMU period of the last contacts message (each IMU sample checks
too, unless the watchdog has seen this process stall), in sim time as in wall time. A
backlog that holds IMU samples and contacts alike (a stall of this process) is not taken
for a dead board; comparing stamps at each IMU sample did that on the hardware path. A
driver whose own 200 Hz refresh is starved does go silent and is caught (measured on a
shared 2-core machine with the whole hardware graph in one process: docs/RELIABILITY.md).
Contacts silent for ``RX_BACKSTOP`` x ``contacts_timeout`` are stale whatever. The callback
decodes no more than the stamp (the generators read the contacts).

An IMU stamp older than the previous one (time went back: a ``/clock`` restart, an IMU
driver whose clock jumped) latches the stance (``time jumped back``, counted in
``time_jumps``) and forgets the stamp and receive history, so the staleness checks start
over on the new time line once ``~/reset`` has released the latch and every input has
spoken again.

A second publisher on ``/foot_positions`` (a stray teleop or a second mux) is reported as
WARN with the publisher count, checked when /diagnostics is published (1 Hz), never per
tick.
"""
import collections
import struct
import sys
import time
from typing import Dict, Optional

from geometry_msgs.msg import PolygonStamped
from rclpy.node import Node
from sensor_msgs.msg import Imu, JointState
from std_srvs.srv import Trigger

from ..core.mux import FootMux as CoreMux, INPUTS, MuxParams, TickAssembler
from ..ros import cdr
from ..ros import diagnostics as diag
from ..ros.conversions import imu_tick, RawDecoders
from ..ros.params import ParamBinding
from ..ros.qos import (BALANCE_OFFSETS, FOOT_CONTACTS, FOOT_POSITIONS, GAIT_FEET, IMU,
                       MOTION_OFFSETS, RELIABLE, SENSOR)
from ..ros.spin import run_node, take_queued
from ..ros.tick_node import robot_from_values

TOPICS = {'gait': GAIT_FEET, 'balance': BALANCE_OFFSETS, 'motion': MOTION_OFFSETS}
#: how often the stale check runs (node clock)
WATCHDOG_PERIOD_S = 0.01
#: a watchdog run later than this many periods after the previous one is a stall of this
#: process, not evidence about the inputs
STALL_PERIODS = 2.0
#: a generator silent this many stale_timeouts is stale whatever the stamps it answered
RX_BACKSTOP = 4.0
#: IMU samples remembered for the generators' answer check (320 ms at 200 Hz)
IMU_LOG = 64
#: at most this many queued messages are taken from one subscription before a latch
QUEUED_MAX = 64
#: late ticks whose monotonic time is kept (``late_mono_ns``; 20 s of all-late ticks)
LATE_LOG = 4096
#: the stale check arms this long after every input has been heard once (start-up stalls
#: of drivers and discovery are not faults; a stall after that is)
ARM_DELAY_S = 0.5
#: the CDR header stamp (int32 sec, uint32 nanosec after the 4-byte encapsulation header),
#: by the endianness flag of the encapsulation
_STAMP = {0: struct.Struct('>iI'), 1: struct.Struct('<iI')}


def header_stamp_ns(buf: bytes) -> int:
    """
    Read only the header stamp (ns) of a serialized message that starts with a Header.

    :raises ValueError: on a buffer too short to hold one.
    """
    if len(buf) < 12:
        raise ValueError(f'{len(buf)} bytes: too short for a header')
    sec, nsec = _STAMP[buf[1] & 1].unpack_from(buf, 4)
    return sec * 1_000_000_000 + nsec


class FootMux(Node):
    """Summing mux with the latched safe stance."""

    def __init__(self, **kwargs):
        super().__init__('foot_mux', **kwargs)
        self.binding = ParamBinding(self, 'foot_mux', self._params_changed)
        self._clock_handle = self.get_clock().handle
        self.robot = robot_from_values(self.binding.values)
        self.core = CoreMux(MuxParams.from_dict(self.binding.values), self.robot)
        self.assembler = TickAssembler()
        self.rpy = None
        self.last_rx_ns: Dict[str, Optional[int]] = {'imu': None, 'contacts': None,
                                                     **dict.fromkeys(INPUTS)}
        self._contacts_ns: Optional[int] = None      # newest /foot_contacts stamp
        self._imu_stamp_ns: Optional[int] = None     # newest IMU stamp
        # receive time of the first IMU sample after the newest contacts (None: none yet)
        self._imu_after_contacts_rx: Optional[int] = None
        self._imu_log: collections.deque = collections.deque(maxlen=IMU_LOG)  # (stamp, rx)
        self._answered: Dict[str, int] = dict.fromkeys(INPUTS, -1)   # newest stamp seen
        self._seen_since_ns: Optional[int] = None
        self.counters = {'published': 0, 'imu_rejected': 0, 'inputs_rejected': 0,
                         'waiting_ticks': 0, 'safe_ticks': 0, 'stalls': 0,
                         'contacts_rejected': 0, 'time_jumps': 0,
                         'stale_rechecks': 0, 'stale_averted': 0, 'queued_taken': 0}
        self.max_stall_ms = 0.0
        #: monotonic ns of the latest LATE_LOG late ticks (what the bench holds against the
        #: machine's own stalls)
        self.late_mono_ns: collections.deque = collections.deque(maxlen=LATE_LOG)
        self._last_watchdog_ns: Optional[int] = None
        self._skipped_check = False
        self.last_error = ''
        self._pub = self.create_publisher(PolygonStamped, FOOT_POSITIONS, RELIABLE)
        self._encoder = cdr.PolygonEncoder('base_link')
        self._decode = RawDecoders()
        # Serialized messages in and out (ros/cdr.py): the 200 Hz path skips rclpy's
        # per-field message conversion.
        # (kept for _take_queued, which without receive times runs them in this order)
        self._inputs = [
            self.create_subscription(Imu, IMU, self._on_imu, SENSOR, raw=True),
            self.create_subscription(JointState, FOOT_CONTACTS, self._on_contacts, SENSOR,
                                     raw=True)]
        self._inputs += [self.create_subscription(
            PolygonStamped, topic, lambda buf, n=name: self._on_input(n, buf), RELIABLE,
            raw=True) for name, topic in TOPICS.items()]
        #: receive time of the message being taken (None: not taking the queue)
        self._taken_rx_ns: Optional[int] = None
        self._wall_ns = time.time_ns              # the clock of the receive times
        self.foot_positions_publishers = 1
        self.create_service(Trigger, '~/reset', self._on_reset)
        self._deadline = self._make_deadline(self.core.params.input_deadline)
        self.create_timer(WATCHDOG_PERIOD_S, self._watchdog)
        self.diagnostics = diag.Diagnostics(self, 'safety', self.status)

    def _params_changed(self, values):
        if values['robot_config'] != self.binding.values['robot_config']:
            raise ValueError('robot_config cannot change at run time; restart the node')
        self.core.set_params(MuxParams.from_dict(values))
        if values['input_deadline'] != self.binding.values['input_deadline']:
            self._deadline.destroy()
            self._deadline = self._make_deadline(values['input_deadline'])

    def _make_deadline(self, deadline_s: float):
        timer = self.create_timer(deadline_s or 1e-4, self._on_deadline)
        timer.cancel()
        return timer

    def _now_ns(self) -> int:
        # The node clock's own reading (sim time too), without rclpy's Time object: this
        # runs five or six times a tick (measured 2.3 against 1.0 us a call).
        h = self._clock_handle
        with h:
            return h.get_now().nanoseconds

    def _rx_ns(self) -> int:
        """When the message being handled was received (node clock): now, or when taken."""
        rx = self._taken_rx_ns
        return self._now_ns() if rx is None else rx

    def _all_seen(self) -> bool:
        seen = all(v is not None for v in self.last_rx_ns.values())
        if seen and self._seen_since_ns is None:
            self._seen_since_ns = self._now_ns()
        return seen

    def _check_stale(self) -> None:
        if not self._all_seen():
            return
        now = self._now_ns()
        if now - self._seen_since_ns < ARM_DELAY_S * 1e9:
            return
        ages = self._ages(now)
        limit = self.core.params.stale_timeout
        if not self.core.latched and max(ages.values()) > limit:
            now = self._now_after_take(now)
            if now is None:
                return
            ages = self._ages(now)
            if max(ages.values()) <= limit:
                self.counters['stale_averted'] += 1
        self.core.check_ages(ages)
        if not self.core.latched:
            self._check_contacts(now)

    def _ages(self, now: int) -> Dict[str, float]:
        """Each input's age by the stale rule (s): the IMU's since it was last received."""
        limit_ns = self.core.params.stale_timeout * 1e9
        ages = {'imu': (now - self.last_rx_ns['imu']) * 1e-9}
        for name in INPUTS:
            answered = self._answered[name]
            # the oldest IMU sample this generator has not answered yet, when we got it
            waiting = next((rx for stamp, rx in self._imu_log if stamp > answered), None)
            age = 0 if waiting is None else now - waiting
            silent = now - self.last_rx_ns[name]
            if silent > RX_BACKSTOP * limit_ns:
                age = max(age, silent)
            ages[name] = age * 1e-9
        return ages

    def _check_contacts(self, now: int) -> None:
        contacts_ns = self.core.params.contacts_timeout * 1e9
        age = self._contacts_age(now)
        if age > contacts_ns:
            now = self._now_after_take(now)
            if now is None:
                return
            age = self._contacts_age(now)
            if age <= contacts_ns:
                self.counters['stale_averted'] += 1
        if age > contacts_ns:
            self._contacts_stale(age)

    def _contacts_age(self, now: int) -> int:
        # the oldest IMU sample received since the newest contacts message, when we got it
        contacts_ns = self.core.params.contacts_timeout * 1e9
        waiting = self._imu_after_contacts_rx
        age = 0 if waiting is None else now - waiting
        silent = now - self.last_rx_ns['contacts']
        if silent > RX_BACKSTOP * contacts_ns:
            age = max(age, silent)
        return age

    def _now_after_take(self, now: int) -> Optional[int]:
        """
        Take the queue after a stale verdict at ``now``; the node clock to judge again at.

        ``now`` itself when nothing was queued (the verdict stands), None when a message
        taken latched or forgot the history (time went back): nothing left to judge.
        """
        if not self._take_queued():
            return now
        if self.core.latched or not self._all_seen():
            return None
        return self._now_ns()

    def _take_queued(self) -> int:
        """
        Run the input callbacks on every message already received but not yet delivered.

        Called only when an input looks stale, before latching: in one busy executor an
        answer or a sample can wait in this node's own queue behind other callbacks, and
        an input that was sent and received is not a dead one. Messages are taken from
        each subscription (at most its queue) and run in the order they were received;
        the executor later finds those queues empty. A dead input has nothing queued.
        Each message counts as received when the middleware received it (its age in the
        queue, by the system clock, taken off the node clock), so the last message of an
        input that then died keeps its true age and latches on time.

        :returns: how many messages were taken (0 while already taking them).
        """
        if self._taken_rx_ns is not None:
            return 0
        self.counters['stale_rechecks'] += 1
        got = []
        for order, sub in enumerate(self._inputs):
            for msg, info in take_queued(sub, QUEUED_MAX):
                try:
                    stamp = header_stamp_ns(msg)
                except ValueError:
                    stamp = 0                         # the callback counts it as rejected
                # receive order; without receive times, stamp order with each sample
                # before the answers to it
                got.append((info.get('received_timestamp') or 0, stamp, order, len(got),
                            sub.callback, msg))
        got.sort(key=lambda g: g[:4])
        now, wall = self._now_ns(), self._wall_ns()
        try:
            for received, _, _, _, callback, msg in got:
                self._taken_rx_ns = now - max(0, wall - received) if received else now
                callback(msg)
        finally:
            self._taken_rx_ns = None
        self.counters['queued_taken'] += len(got)
        return len(got)

    def _contacts_check_now(self, now: int) -> bool:
        """Tell whether an IMU sample may judge the contacts (armed, no stall of ours)."""
        seen, last = self._seen_since_ns, self._last_watchdog_ns
        return (seen is not None and now - seen >= ARM_DELAY_S * 1e9
                and last is not None and not self._skipped_check
                and now - last <= STALL_PERIODS * WATCHDOG_PERIOD_S * 1e9)

    def _contacts_stale(self, age_ns: int) -> None:
        limit = self.core.params.contacts_timeout
        self.core.counters['stale'] += 1
        self.core.latch(f'/foot_contacts stale ({age_ns * 1e-6:.0f} ms > '
                        f'{limit * 1e3:.0f} ms contacts_timeout)')

    def _forget_history(self) -> None:
        """Drop every stamp and receive time (a reset, or time went back)."""
        self.last_rx_ns = {k: (v if k == 'imu' else None) for k, v in self.last_rx_ns.items()}
        self._seen_since_ns = None
        self._contacts_ns = None
        self._imu_after_contacts_rx = None
        self._imu_log.clear()
        self._answered = dict.fromkeys(INPUTS, -1)

    def _on_contacts(self, buf: bytes) -> None:
        try:
            stamp_ns = header_stamp_ns(buf)
        except ValueError:
            self.counters['contacts_rejected'] += 1
            return
        self.last_rx_ns['contacts'] = self._rx_ns()
        self._contacts_ns = stamp_ns
        self._imu_after_contacts_rx = None

    def _send(self, feet, stamp_ns: int) -> None:
        sec, nsec = cdr.split_ns(stamp_ns)
        self._pub.publish(self._encoder.encode(sec, nsec, feet.reshape(-1).tolist()))
        self.counters['published'] += 1

    def _on_input(self, name: str, buf: bytes) -> None:
        self.last_rx_ns[name] = self._rx_ns()
        try:
            stamp_ns, _, arr = self._decode.polygon(buf, name)
        except ValueError as exc:
            # A non-finite or malformed input is a safety event, not just a dropped message.
            self.counters['inputs_rejected'] += 1
            self.last_error = f'{name}: {exc}'
            self.core.latch(f'{name} input rejected: {exc}')
            return
        if stamp_ns > self._answered[name]:
            self._answered[name] = stamp_ns
        self.assembler.add(name, stamp_ns, arr)
        while self.assembler.ready():
            self._publish()

    def _on_imu(self, buf: bytes) -> None:
        self.last_rx_ns['imu'] = self._rx_ns()
        stamp_ns = None
        judge_contacts = False
        try:
            t = imu_tick(buf)         # decoded once for the controller nodes of a process
            stamp_ns = t.stamp_ns
            if t.rpy is None:
                raise ValueError(t.rpy_error)
            self.rpy = t.rpy
        except ValueError as exc:
            self.counters['imu_rejected'] += 1
            self.rpy = (float('nan'),) * 3
            self.last_error = f'IMU: {exc}'
            # Latch now: the generators drop this sample, so no tick would carry it.
            self.core.counters['non_finite'] += 1
            self.core.latch(f'attitude non-finite or malformed ({exc})')
        if stamp_ns is None:
            stamp_ns = self._now_ns()                # malformed: no stamp to echo
        else:
            prev, self._imu_stamp_ns = self._imu_stamp_ns, stamp_ns
            if prev is not None and stamp_ns < prev:
                self.counters['time_jumps'] += 1
                self.core.latch(f'time jumped back {(prev - stamp_ns) * 1e-9:.3f} s (IMU '
                                f'stamps; a /clock restart?)')
                self._forget_history()
                self.last_rx_ns['imu'] = self._now_ns()
            else:
                rx = self.last_rx_ns['imu']
                if self._imu_after_contacts_rx is None:
                    self._imu_after_contacts_rx = rx
                elif not self.core.latched and self._taken_rx_ns is None:
                    judge_contacts = self._contacts_check_now(rx)
            self._imu_log.append((stamp_ns, self.last_rx_ns['imu']))
        if self.assembler.full():
            self._publish()                          # the oldest tick never completed
        self.assembler.imu(stamp_ns)
        if judge_contacts:
            self._check_contacts(rx)                 # a tick sooner than the watchdog
        if self.core.latched:
            while self.assembler.pending is not None:
                self._publish()
        elif self.assembler.ready():
            self._publish()
        elif self.assembler.n_pending == 1:
            self._deadline.reset()                   # else it runs for an older tick

    def _on_deadline(self) -> None:
        self._deadline.cancel()
        if self.assembler.pending is not None:
            self._publish()

    def _watchdog(self) -> None:
        now = self._now_ns()
        last, self._last_watchdog_ns = self._last_watchdog_ns, now
        gap_ns = now - last if last is not None else WATCHDOG_PERIOD_S * 1e9
        period_ns = WATCHDOG_PERIOD_S * 1e9
        stalled = gap_ns > STALL_PERIODS * period_ns
        repeat = gap_ns < 0.5 * period_ns and self._skipped_check
        if (stalled and not self._skipped_check) or repeat:
            # This process did not run for a while (or this is a queued repeat right after
            # such a run): what arrived meanwhile is still queued behind this check.
            self._skipped_check = True
            if stalled:
                self.counters['stalls'] += 1
                self.max_stall_ms = max(self.max_stall_ms, gap_ns * 1e-6)
            return
        self._skipped_check = False
        was = self.core.latched
        self._check_stale()
        if self.core.latched and not was and self.rpy is not None:
            # Inputs stopped: command the safe stance now, stamped with the node clock.
            self._send(self.core.safe_stance, self._now_ns())

    def _publish(self) -> None:
        self._deadline.cancel()
        # In the safe stance the inputs do not matter: publish at once, count nothing late.
        late = self.assembler.counters['late_ticks']
        stamp_ns, inputs = self.assembler.take(count=not self.core.latched)
        if self.assembler.counters['late_ticks'] != late:
            self.late_mono_ns.append(time.monotonic_ns())
        if not self._all_seen() and not self.core.latched:
            # Start-up: not every input has spoken yet; hold the stance, do not latch.
            self.counters['waiting_ticks'] += 1
            feet = self.core.safe_stance
        else:
            roll, pitch, _ = self.rpy
            out = self.core.step(inputs['gait'], inputs['balance'], inputs['motion'],
                                 roll, pitch)
            feet = out.feet
            if out.safe:
                self.counters['safe_ticks'] += 1
        self._send(feet, stamp_ns)
        if self.assembler.pending is not None:
            self._deadline.reset()                   # the next waiting tick's deadline

    def _on_reset(self, request, response):
        was, why = self.core.reset()
        # Reset forgets input history so a dead input must speak again before it counts.
        self._forget_history()
        response.success = True
        response.message = (f'released the safe stance (was: {why})' if was
                            else 'not latched')
        self.get_logger().info(response.message)
        return response

    def status(self):
        values = dict(self.counters)
        values.update(self.core.counters)
        values.update({f'assembler_{k}': v for k, v in self.assembler.counters.items()})
        values['latched'] = self.core.latched
        values['latched_mono_ns'] = self.core.latched_mono_ns or 0
        values['max_stall_ms'] = round(self.max_stall_ms, 1)
        # Here, at the diagnostics rate: count_publishers asks the graph (not per tick).
        self.foot_positions_publishers = self.count_publishers(FOOT_POSITIONS)
        values['foot_positions_publishers'] = self.foot_positions_publishers
        if self.core.latched:
            return diag.ERROR, f'SAFE STANCE: {self.core.reason}', values
        if not self._all_seen():
            missing = [k for k, v in self.last_rx_ns.items() if v is None]
            return diag.WARN, 'waiting for ' + ', '.join(missing), values
        if self.foot_positions_publishers > 1:
            return diag.WARN, (f'{self.foot_positions_publishers} publishers on '
                               f'{FOOT_POSITIONS} (a stray teleop or a second mux?)'), values
        if self.assembler.counters['late_ticks'] or self.counters['inputs_rejected']:
            return diag.WARN, 'running, with late ticks or rejected inputs', values
        return diag.OK, 'running', values


def main(args=None):
    return run_node(FootMux, args)


if __name__ == '__main__':
    sys.exit(main())
