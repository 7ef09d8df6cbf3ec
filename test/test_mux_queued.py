"""
foot_mux takes its own queued inputs before it latches on a stale one (real rclpy queues).

The mux runs on a fake node clock and its watchdog is called by the test; the messages go
through real publishers into the mux's real subscriptions. "Behind" is an executor that
has taken one IMU sample and not yet reached what came after it: the generators' answers
to it and the next samples, all sent and received, waiting in the mux's queues. That
latched "imu stale" or "gait stale" on the hardware graph with every input alive
(docs/PERFORMANCE.md, "A gait stale latch, followed message by message").
"""
import time

from geometry_msgs.msg import PolygonStamped
import pytest
import rclpy
from rosgraph_util import Graph
from sensor_msgs.msg import Imu, JointState

from trampoline_quadruped.core.legs import LEGS
from trampoline_quadruped.core.robot import load_robot_config
from trampoline_quadruped.nodes.foot_mux import (ARM_DELAY_S, FootMux, TOPICS,
                                                 WATCHDOG_PERIOD_S)
from trampoline_quadruped.ros import cdr
from trampoline_quadruped.ros.qos import FOOT_CONTACTS, IMU, RELIABLE, SENSOR

ROBOT = load_robot_config()
MS = 1_000_000
TICK = 5 * MS
PERIOD = int(WATCHDOG_PERIOD_S * 1e9)
T0 = 1_000_000_000


class Fed:
    """A FootMux on a fake clock, fed through real topics by a source node."""

    def __init__(self, ctx):
        self.mux = FootMux(context=ctx)
        self.now = T0
        self.mux._now_ns = lambda: self.now
        for timer in list(self.mux.timers):     # the test calls the watchdog itself
            if timer.callback == self.mux._watchdog:
                self.mux.destroy_timer(timer)
        self.src = rclpy.create_node('queued_source', context=ctx)
        self.imu_pub = self.src.create_publisher(Imu, IMU, SENSOR)
        self.contacts_pub = self.src.create_publisher(JointState, FOOT_CONTACTS, SENSOR)
        self.input_pubs = {name: self.src.create_publisher(PolygonStamped, topic, RELIABLE)
                           for name, topic in TOPICS.items()}
        self._imu = cdr.ImuEncoder('imu_link')
        self._poly = cdr.PolygonEncoder('base_link')
        self._contacts = cdr.JointStateEncoder(LEGS)
        self._values = {'gait': ROBOT.nominal_stance.reshape(-1).tolist(),
                        'balance': [0.0] * 12, 'motion': [0.0] * 12}
        self.g = Graph(ctx, [self.mux, self.src])
        assert self.g.spin_until(lambda: all(
            p.get_subscription_count() >= 1
            for p in (self.imu_pub, self.contacts_pub, *self.input_pubs.values())))
        self.k = 0
        self._next_watchdog = T0 + PERIOD
        # The receive times of queued messages are the middleware's (system clock); the
        # test says how long ago they were received by setting the mux's system clock
        # (``wall_age``) instead of relying on how fast this machine runs the test.
        self.wall_age = 0
        self._sent_wall = time.time_ns()
        self.mux._wall_ns = lambda: self._sent_wall + self.wall_age

    def close(self):
        self.g.close()

    @staticmethod
    def _split(stamp):
        return stamp // 1_000_000_000, stamp % 1_000_000_000

    def send_sample(self, stamp):
        self.contacts_pub.publish(self._contacts.encode(*self._split(stamp), [1.0] * 4))
        self.imu_pub.publish(self._imu.encode(*self._split(stamp), (0.0, 0.0, 0.0, 1.0),
                                              (0.0, 0.0, 0.0), (0.0, 0.0, 9.81)))

    def answer(self, stamp, dead=()):
        for name, pub in self.input_pubs.items():
            if name not in dead:
                pub.publish(self._poly.encode(*self._split(stamp), self._values[name]))

    def advance(self, to_ns):
        """Move the fake clock to ``to_ns``, calling the watchdog at each period on the way."""
        while self._next_watchdog <= to_ns:
            self.now = self._next_watchdog
            self.mux._watchdog()
            self._next_watchdog += PERIOD
        self.now = to_ns

    def tick_on_time(self):
        """One sample answered at once: the mux publishes its tick."""
        stamp = T0 + self.k * TICK
        self.advance(stamp)
        published = self.mux.counters['published']
        self.send_sample(stamp)
        assert self.g.spin_until(lambda: self.mux.assembler.pending == stamp, 5)
        self.answer(stamp)
        assert self.g.spin_until(lambda: self.mux.counters['published'] > published, 5)
        self.k += 1

    def arm(self):
        while (self.mux._seen_since_ns is None
               or self.now - self.mux._seen_since_ns < (ARM_DELAY_S + 0.05) * 1e9):
            self.tick_on_time()
        assert not self.mux.core.latched, self.mux.core.reason

    def align(self, odd: bool):
        """Tick on time until the next sample's index is odd (or even)."""
        while self.k % 2 != odd:
            self.tick_on_time()

    def take_one(self) -> int:
        """Let the mux take the next sample, an odd one (its stamp is returned)."""
        self.align(odd=True)
        stamp = T0 + self.k * TICK
        self.advance(stamp)
        self.send_sample(stamp)
        assert self.g.spin_until(lambda: self.mux.assembler.pending == stamp, 5)
        return stamp

    def queued(self):
        """Mark what was just sent as received now and let it reach the queues."""
        self._sent_wall = time.time_ns()
        time.sleep(0.01)

    def fall_behind(self, lag_ns, dead=()):
        """
        Let the mux take sample k and queue the next ``lag_ns`` of samples and answers.

        Everything after sample k is sent and received but waits in the mux's queues; the
        watchdog runs at k + lag. Returns how many samples were queued.

        Sample k is an odd one (stamp 5 ms past a watchdog period): with a 35 ms lag the
        watchdog runs 5, 15, 25 and 35 ms after the mux took it.
        """
        stamp = self.take_one()
        self.answer(stamp, dead)
        queued = int(lag_ns // TICK)
        for j in range(1, queued + 1):
            self.send_sample(stamp + j * TICK)
            self.answer(stamp + j * TICK, dead)
        self.k += queued + 1
        self.queued()
        self.advance(stamp + lag_ns)
        return queued


@pytest.fixture
def fed(ros_context):
    f = Fed(ros_context)
    yield f
    f.close()


def test_inputs_waiting_in_its_own_queue_are_not_stale(fed):
    fed.arm()
    published = fed.mux.counters['published']
    queued = fed.fall_behind(35 * MS)
    assert not fed.mux.core.latched, fed.mux.core.reason
    assert fed.mux.counters['stale_averted'] == 1
    # the answers to the sample taken and three a queued sample; the queued samples'
    # IMU and contacts as far as their keep-last queue holds them
    kept = min(queued, SENSOR.depth)
    assert fed.mux.counters['queued_taken'] == 3 + 3 * queued + 2 * kept
    ticks = 1 + kept                  # the sample taken and each kept one, in order
    assert fed.mux.counters['published'] == published + ticks
    # The executor finds those queues empty later: nothing runs twice.
    fed.g.spin_for(0.1)
    assert fed.mux.counters['published'] == published + ticks
    assert fed.mux.assembler.counters['late_ticks'] == 0
    for _ in range(10):
        fed.tick_on_time()
    assert not fed.mux.core.latched, fed.mux.core.reason


def test_without_taking_the_queue_the_same_backlog_latches(fed):
    # The case above is the false latch: the check alone judges the queued inputs stale.
    fed.arm()
    fed.mux._take_queued = lambda: 0
    fed.fall_behind(35 * MS)
    assert fed.mux.core.latched and 'stale (35 ms' in fed.mux.core.reason, fed.mux.core.reason


def test_a_dead_generator_is_still_caught_behind_a_queue(fed):
    fed.arm()
    fed.fall_behind(35 * MS, dead=('balance',))
    assert fed.mux.core.latched and 'balance stale (35 ms' in fed.mux.core.reason, \
        fed.mux.core.reason
    assert fed.mux.counters['queued_taken'] > 0 and fed.mux.counters['stale_averted'] == 0


def test_a_silent_imu_is_still_caught(fed):
    # The IMU goes silent while the contacts go on (queued): the take runs them, and
    # the IMU is still stale.
    fed.arm()
    fed.align(odd=False)                      # the last sample taken was an odd one
    last = T0 + (fed.k - 1) * TICK
    for j in range(1, 8):
        fed.contacts_pub.publish(fed._contacts.encode(*fed._split(last + j * TICK),
                                                      [1.0] * 4))
    fed.queued()
    fed.advance(last + 35 * MS)
    assert fed.mux.core.latched and 'imu stale (35 ms' in fed.mux.core.reason, \
        fed.mux.core.reason
    assert fed.mux.counters['queued_taken'] >= 1


def test_the_last_sample_of_a_dead_imu_keeps_its_receive_time(fed):
    # The IMU's last sample waited in the queue 40 ms before the check took it: it counts
    # as received 40 ms ago, so the IMU is stale now, not 30 ms later.
    fed.arm()
    stamp = fed.take_one()
    fed.answer(stamp)
    fed.send_sample(stamp + TICK)             # the last one; then nothing
    fed.k += 2
    fed.queued()
    fed.wall_age = 40 * MS
    fed.advance(stamp + 35 * MS)
    assert fed.mux.core.latched and 'imu stale (4' in fed.mux.core.reason, \
        fed.mux.core.reason


def test_time_going_back_in_the_queue_latches_that_and_nothing_breaks(fed):
    # A queued IMU sample stamped before the one the mux took: the take runs it, which
    # latches "time jumped back" and forgets the history; the check then stops there.
    fed.arm()
    stamp = fed.take_one()
    fed.send_sample(stamp - 50 * MS)          # a /clock restart, say
    fed.k += 1
    fed.queued()
    fed.advance(stamp + 35 * MS)
    assert fed.mux.core.latched and 'time jumped back' in fed.mux.core.reason, \
        fed.mux.core.reason
    assert fed.mux.counters['time_jumps'] == 1


def _imu_only_ticks(fed, n):
    """``n`` samples answered on time, with no /foot_contacts."""
    for _ in range(n):
        stamp = T0 + fed.k * TICK
        fed.advance(stamp)
        published = fed.mux.counters['published']
        fed.imu_pub.publish(fed._imu.encode(*fed._split(stamp), (0.0, 0.0, 0.0, 1.0),
                                            (0.0, 0.0, 0.0), (0.0, 0.0, 9.81)))
        assert fed.g.spin_until(lambda: fed.mux.assembler.pending == stamp, 5)
        fed.answer(stamp)
        assert fed.g.spin_until(lambda: fed.mux.counters['published'] > published, 5)
        fed.k += 1


@pytest.mark.parametrize('take', [True, False], ids=['take', 'no-take'])
def test_contacts_queued_behind_an_imu_sample_are_not_stale(fed, take):
    # The executor hands the mux an IMU sample while the contacts sent before it still
    # wait in the queue: the sample's own contacts check (inside the IMU callback) takes
    # them. Without the take, the same order latches "/foot_contacts stale".
    fed.arm()
    fed.align(odd=True)
    fed.tick_on_time()                        # contacts and IMU at t
    t = T0 + (fed.k - 1) * TICK
    _imu_only_ticks(fed, 8)                   # t + 5 .. t + 40 ms, no contacts
    if not take:
        fed.mux._take_queued = lambda: 0
    fed.contacts_pub.publish(fed._contacts.encode(*fed._split(t + 41 * MS), [1.0] * 4))
    fed.queued()
    fed.advance(t + 42 * MS)                  # last watchdog at t + 35 ms: under 40
    assert not fed.mux.core.latched, fed.mux.core.reason
    fed.mux._on_imu(fed._imu.encode(*fed._split(t + 42 * MS), (0.0, 0.0, 0.0, 1.0),
                                    (0.0, 0.0, 0.0), (0.0, 0.0, 9.81)))
    if take:
        assert not fed.mux.core.latched, fed.mux.core.reason
        assert fed.mux.counters['stale_averted'] == 1
        assert fed.mux.counters['queued_taken'] == 1
    else:
        assert fed.mux.core.latched and '/foot_contacts stale (42 ms' in \
            fed.mux.core.reason, fed.mux.core.reason
