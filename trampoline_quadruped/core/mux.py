"""
Summing mux and safety (SPEC section 3.4).

``P = gait + balance + motion`` per leg, clamped to the foot workspace box (vertical stroke
55 mm: ``stance_z - 0.0125 .. stance_z + 0.0425``, plus x/y limits). Safety: an input older
than ``stale_timeout``, a non-finite value, or |roll| / |pitch| above ``tilt_limit`` latches
a safe stance (legs stretched at the nominal stance, offsets zero) until :meth:`reset`.

:class:`TickAssembler` matches the three generator outputs to the IMU tick (by stamp) so
the node publishes once per tick, when all three are in or at a deadline with the latest.
"""
from dataclasses import dataclass
import math
import time
from typing import Any, Dict, Mapping, Optional, Tuple

import numpy as np

from . import params as core_params
from .robot import RobotConfig

INPUTS = ('gait', 'balance', 'motion')


@dataclass(frozen=True)
class MuxParams:
    """foot_mux parameters (SI; see core/params.py FOOT_MUX)."""

    tilt_limit: float = 0.6
    stale_timeout: float = 0.03
    contacts_timeout: float = 0.04
    input_deadline: float = 0.004

    @classmethod
    def from_dict(cls, values: Dict[str, Any]) -> 'MuxParams':
        """Build from a parameter dict (extra keys ignored), validated against the spec."""
        return core_params.config_from_values(cls, 'foot_mux', values)


@dataclass
class MuxOutput:
    """``feet`` (4, 3) final command in base_link (m); ``safe`` True in the safe stance."""

    feet: np.ndarray
    safe: bool
    clamped: np.ndarray
    reason: str = ''


class FootMux:
    """Sum, clamp and guard the foot commands."""

    def __init__(self, params: MuxParams, robot: RobotConfig):
        self.params = params
        self.robot = robot
        self.low = robot.workspace_low
        self.high = robot.workspace_high
        # per coordinate as plain floats, leg by leg: step() runs every tick
        self._bounds = list(zip(self.low.reshape(-1).tolist(), self.high.reshape(-1).tolist()))
        self.latched = False
        self.reason = ''
        #: ``time.monotonic_ns()`` of the latch (None: not latched): the host's steady
        #: clock, one for every process, so a latch can be set beside other timings
        self.latched_mono_ns: Optional[int] = None
        self.counters = {'ticks': 0, 'clamped': 0, 'latches': 0, 'non_finite': 0,
                         'stale': 0, 'tilt': 0, 'resets': 0}

    def set_params(self, params: MuxParams) -> None:
        """Use new parameters from the next tick."""
        self.params = params

    @property
    def safe_stance(self) -> np.ndarray:
        """Legs stretched at the nominal stance, (4, 3) base_link, m."""
        return self.robot.nominal_stance.copy()

    def latch(self, reason: str) -> None:
        """Enter the safe stance (idempotent; the first reason is kept)."""
        if not self.latched:
            self.latched = True
            self.reason = reason
            self.latched_mono_ns = time.monotonic_ns()
            self.counters['latches'] += 1

    def reset(self) -> Tuple[bool, str]:
        """Release the latch. Returns (was latched, the reason it had)."""
        was, why = self.latched, self.reason
        self.latched = False
        self.reason = ''
        self.latched_mono_ns = None
        self.counters['resets'] += 1
        return was, why

    def check_ages(self, ages_s: Mapping[str, Optional[float]]) -> None:
        """
        Latch when an input is stale.

        :param ages_s: input name -> seconds since its last message (None = never seen,
            which is not stale before the first message arrives).
        """
        limit = self.params.stale_timeout
        for name, age in ages_s.items():
            if age is not None and age > limit:
                self.counters['stale'] += 1
                self.latch(f'{name} stale ({age * 1e3:.0f} ms > {limit * 1e3:.0f} ms)')
                return

    def step(self, gait, balance, motion, roll: float, pitch: float) -> MuxOutput:
        """
        Combine one tick's inputs.

        :param gait: (4, 3) absolute foot positions from the gait generator, base_link, m.
        :param balance: (4, 3) balance offsets, m. :param motion: (4, 3) motion offsets, m.
        :param roll: body roll, rad. :param pitch: body pitch, rad.
        :returns: :class:`MuxOutput`; never raises on bad values (they latch the safe stance).
        """
        self.counters['ticks'] += 1
        rows = []      # the inputs as 12 plain floats each (numpy's calls cost more here)
        for name, value in (('gait', gait), ('balance', balance), ('motion', motion)):
            flat = None
            if value is not None:
                arr = np.asarray(value, dtype=float)
                if arr.shape == (4, 3):
                    flat = arr.reshape(-1).tolist()
                    if not all(map(math.isfinite, flat)):
                        flat = None
            if flat is None:
                self.counters['non_finite'] += 1
                self.latch(f'{name} input missing, malformed or non-finite')
                flat = [0.0] * 12
            rows.append(flat)
        if not (math.isfinite(roll) and math.isfinite(pitch)):
            self.counters['non_finite'] += 1
            self.latch('attitude non-finite')
        elif max(abs(roll), abs(pitch)) > self.params.tilt_limit:
            self.counters['tilt'] += 1
            self.latch(f'tilt {math.degrees(max(abs(roll), abs(pitch))):.1f} deg over the '
                       f'limit {math.degrees(self.params.tilt_limit):.1f} deg')
        if self.latched:
            return MuxOutput(self.safe_stance, True, np.zeros(4, dtype=bool), self.reason)
        feet, clamped = [], []
        for k, (g, b, m, (lo, hi)) in enumerate(zip(*rows, self._bounds)):
            total = g + b + m
            f = min(max(total, lo), hi)        # np.clip: maximum(low) then minimum(high)
            feet.append(f)
            if k % 3 == 0:
                clamped.append(False)
            if abs(f - total) > 1e-12:
                clamped[-1] = True
        if any(clamped):
            self.counters['clamped'] += 1
        return MuxOutput(np.array(feet).reshape(4, 3), False, np.array(clamped, dtype=bool))


class TickAssembler:
    """
    Collect the three generator outputs belonging to each IMU tick (matched by stamp).

    The node calls :meth:`imu` for each tick, :meth:`add` for each generator message and
    :meth:`ready` / :meth:`take` to publish, oldest tick first; after ``deadline`` it takes
    what it has, the missing inputs filled with their latest value (counted as late, or
    missing when there was never one). A tick is ``late_ticks`` when an input that had
    spoken before is missing; a tick missing only inputs never heard yet (the start-up:
    the mux holds the stance then) is ``startup_ticks``.

    Up to ``max_pending`` ticks wait at once: two IMU samples that arrive back to back (a
    serial read that held two bursts, a late device thread) are both served with their own
    generator outputs, which are queued behind the second sample, instead of the first
    being published with the previous tick's inputs. A tick pushed out by a newer one
    beyond ``max_pending`` is ``superseded`` and must be taken first (:meth:`full`).
    """

    def __init__(self, max_pending: int = 3):
        if max_pending < 1:
            raise ValueError('TickAssembler: max_pending must be >= 1')
        self.max_pending = int(max_pending)
        self.latest: Dict[str, Optional[np.ndarray]] = dict.fromkeys(INPUTS)
        self._ticks: Dict[int, Dict[str, np.ndarray]] = {}   # stamp -> outputs, in order
        self._early: Dict[str, Tuple[int, np.ndarray]] = {}
        self.counters = {'complete': 0, 'late_ticks': 0, 'startup_ticks': 0, 'late_inputs': 0,
                         'missing_inputs': 0, 'stray': 0, 'superseded': 0}

    @property
    def pending(self) -> Optional[int]:
        """Stamp (ns) of the oldest tick being assembled, or None."""
        return next(iter(self._ticks), None)

    @property
    def n_pending(self) -> int:
        """How many ticks are waiting for outputs."""
        return len(self._ticks)

    def full(self) -> bool:
        """Tell whether a new :meth:`imu` would exceed ``max_pending`` (take the oldest)."""
        return len(self._ticks) >= self.max_pending

    def imu(self, stamp_ns: int) -> None:
        """Start a new tick (the oldest is dropped and counted when over ``max_pending``)."""
        newest = next(reversed(self._ticks), None) if self._ticks else None
        if newest is not None and stamp_ns <= newest:
            # Time went back (a /clock restart) or the sample repeats: start over.
            self.counters['superseded'] += len(self._ticks)
            self._ticks.clear()
        while len(self._ticks) >= self.max_pending:
            self._ticks.pop(next(iter(self._ticks)))
            self.counters['superseded'] += 1
        got: Dict[str, np.ndarray] = {}
        for name, (stamp, arr) in list(self._early.items()):
            if stamp == stamp_ns:
                got[name] = arr
                del self._early[name]
            elif stamp < stamp_ns:
                del self._early[name]
        self._ticks[stamp_ns] = got

    def add(self, name: str, stamp_ns: int, arr: np.ndarray) -> None:
        """Add a generator output for ``stamp_ns``."""
        self.latest[name] = arr
        got = self._ticks.get(stamp_ns)
        if got is not None:
            got[name] = arr
        elif not self._ticks or stamp_ns > next(reversed(self._ticks)):
            self._early[name] = (stamp_ns, arr)  # generator ran before the mux saw the IMU
        else:
            self.counters['stray'] += 1

    def ready(self) -> bool:
        """All three outputs of the oldest pending tick are in."""
        if not self._ticks:
            return False
        return len(self._ticks[next(iter(self._ticks))]) == len(INPUTS)

    def take(self, count: bool = True) -> Tuple[int, Dict[str, Optional[np.ndarray]]]:
        """
        Return the oldest pending tick's inputs (latest for missing ones); end that tick.

        :param count: False when the inputs will not be used (the safe stance): nothing is
            counted as late or missing.
        """
        stamp = next(iter(self._ticks))
        got = self._ticks.pop(stamp)
        if count:
            if len(got) == len(INPUTS):
                self.counters['complete'] += 1
            elif any(self.latest[n] is not None for n in INPUTS if n not in got):
                self.counters['late_ticks'] += 1
            else:
                # only inputs that never spoke are missing: the start-up, not a slow tick
                self.counters['startup_ticks'] += 1
        out = {}
        for name in INPUTS:
            if name in got:
                out[name] = got[name]
                continue
            if count:
                late = self.latest[name] is not None
                self.counters['late_inputs' if late else 'missing_inputs'] += 1
            out[name] = self.latest[name]
        return stamp, out
