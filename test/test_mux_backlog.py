"""
foot_mux's stale check against an executor that is behind (node level, the test owns time).

The node's callbacks are called in the order one events executor would run them, on a
fake node clock: the IMU sample the mux takes, the generators' answers, the contacts and
the watchdog. In one process an answer is queued when the generator computes it, before
the mux takes the sample, and the queue runs in order; an executor some samples behind
delivers each answer that much after the mux took the sample and runs the watchdog that
much after it was due. That latched "gait stale" in the hardware graph with every answer
sent (docs/PERFORMANCE.md, "A gait stale latch, followed message by message").
"""
import itertools

import pytest
from rclpy.parameter import Parameter

from trampoline_quadruped.core.legs import LEGS
from trampoline_quadruped.core.robot import load_robot_config
from trampoline_quadruped.nodes.foot_mux import ARM_DELAY_S, FootMux, INPUTS, WATCHDOG_PERIOD_S
from trampoline_quadruped.ros import cdr

ROBOT = load_robot_config()
MS = 1_000_000
TICK = 5 * MS
PERIOD = int(WATCHDOG_PERIOD_S * 1e9)
T0 = 1_000_000_000


class Backlogged:
    """A FootMux fed on a fake clock, with each answer and watchdog call ``lag`` late."""

    def __init__(self, ctx):
        self.mux = FootMux(context=ctx, parameter_overrides=[
            Parameter('contacts_timeout', value=5.0)])   # the generators are under test
        self.now = T0
        self.mux._now_ns = lambda: self.now
        # the timer's next call after a call at ``now`` (rcl skips the periods it missed)
        self.mux._next_watchdog_ns = lambda now: (now // PERIOD + 1) * PERIOD
        self._imu = cdr.ImuEncoder('imu_link')
        self._poly = cdr.PolygonEncoder('base_link')
        self._contacts = cdr.JointStateEncoder(LEGS)
        self._values = {'gait': ROBOT.nominal_stance.reshape(-1).tolist(),
                        'balance': [0.0] * 12, 'motion': [0.0] * 12}
        self.events = []
        self._order = itertools.count()           # ties at one time: in the order queued
        self.lag = 0
        self.k = 0
        self.latched_at = None                    # the fake clock at the latch
        latch = self.mux.core.latch

        def _latch(reason):
            if self.latched_at is None:
                self.latched_at = self.now
            latch(reason)
        self.mux.core.latch = _latch

    def _at(self, t, fn, *args):
        self.events.append((t, next(self._order), fn, args))

    def _watchdog(self):
        """Run the watchdog as rcl times it: next due at the first period after this call."""
        self.mux._watchdog()
        self._at((self.now // PERIOD + 1) * PERIOD + self.lag, self._watchdog)

    def run(self, samples: int, lag: int, dead=()):
        """
        Run ``samples`` ticks of 5 ms with the executor ``lag`` ns behind.

        Each answer comes that long after the mux took its sample, each watchdog call that
        long after it was due.
        """
        if not any(fn == self._watchdog for _, _, fn, _ in self.events):
            self._at(T0 + PERIOD, self._watchdog)
        self.lag = lag
        for _ in range(samples):
            stamp = T0 + self.k * TICK
            self._at(stamp, self._contacts_in, stamp)
            self._at(stamp, self._imu_in, stamp)
            for name in INPUTS:
                if name not in dead:
                    self._at(stamp + lag, self._answer, name, stamp)
            self.k += 1
        self._drain(T0 + self.k * TICK)

    def _drain(self, until):
        while True:
            self.events.sort()
            if not self.events or self.events[0][0] >= until:
                return
            t, _, fn, args = self.events.pop(0)
            self.now = max(self.now, t)
            fn(*args)

    def _split(self, stamp):
        return stamp // 1_000_000_000, stamp % 1_000_000_000

    def _imu_in(self, stamp):
        self.mux._on_imu(self._imu.encode(*self._split(stamp), (0.0, 0.0, 0.0, 1.0),
                                          (0.0, 0.0, 0.0), (0.0, 0.0, 9.81)))

    def _answer(self, name, stamp):
        self.mux._on_input(name, self._poly.encode(*self._split(stamp), self._values[name]))

    def _contacts_in(self, stamp):
        self.mux._on_contacts(self._contacts.encode(*self._split(stamp), [1.0] * 4))


@pytest.fixture
def backlogged(ros_context):
    b = Backlogged(ros_context)
    yield b
    b.mux.destroy_node()


def test_an_executor_samples_behind_does_not_latch(backlogged):
    b = backlogged
    b.run(int((ARM_DELAY_S + 0.2) * 1e9 / TICK), lag=0)       # armed, on time
    assert b.mux._seen_since_ns is not None and not b.mux.core.latched
    # 35 ms behind for a second: every answer comes, each 35 ms after the mux took its
    # sample, and the watchdog runs 35 ms after it was due. Before: "gait stale (35 ms)".
    b.run(200, lag=35 * MS)
    assert not b.mux.core.latched, b.mux.core.reason
    b.run(40, lag=0)
    assert not b.mux.core.latched, b.mux.core.reason
    assert b.mux.counters['published'] >= b.k - 3          # one a tick


def test_a_dead_generator_behind_a_backlog_still_latches(backlogged):
    b = backlogged
    b.run(int((ARM_DELAY_S + 0.2) * 1e9 / TICK), lag=0)
    b.run(20, lag=35 * MS)                                     # behind, all answering
    assert not b.mux.core.latched, b.mux.core.reason
    died = T0 + b.k * TICK                                     # the next sample's receipt
    b.run(40, lag=35 * MS, dead=('balance',))
    assert b.mux.core.latched and 'balance stale' in b.mux.core.reason, b.mux.core.reason
    # caught within stale_timeout + 2 watchdog periods + the backlog (and a tick)
    latency = b.latched_at - died
    print(f'dead balance behind a 35 ms backlog: latched {latency / MS:.0f} ms after it died')
    assert latency <= (30 + 20 + 35 + 5) * MS, latency / MS


def test_a_dead_generator_on_time_latches_within_stale_timeout_and_two_periods(backlogged):
    b = backlogged
    b.run(int((ARM_DELAY_S + 0.2) * 1e9 / TICK), lag=0)
    died = T0 + b.k * TICK
    for _ in range(20):
        b.run(1, lag=0, dead=('gait',))
        if b.mux.core.latched:
            break
    assert b.mux.core.latched and 'gait stale' in b.mux.core.reason, b.mux.core.reason
    print(f'dead gait, on time: latched {(b.latched_at - died) / MS:.0f} ms after it died')
    assert b.latched_at - died <= (30 + 20) * MS, (b.latched_at - died) / MS
