"""
The machine's own scheduling latency, the floor under every timing figure of the bench.

    python -m trampoline_quadruped.cli.bench_sched [--seconds 30] [--period-ms 1]
        [--priority 50] [--json PATH]

(Ctrl-C or SIGTERM ends it early and still writes the result.)

A cyclictest-like probe in a process of its own: one thread wakes on absolute deadlines
every ``--period-ms`` and records how late each wake-up came (``time.monotonic()``
against the deadline). With ``--priority N`` it asks for ``SCHED_FIFO`` N first, so that
no ordinary process on the machine can delay it: what it still misses is the kernel's or
the hypervisor's, not the load's. When the OS refuses, it runs at the normal policy and
says so (``policy``). It does no work between wake-ups, so a late wake-up is time the
machine did not give a ready thread; a 5 ms control loop cannot be held tighter than
this. The bench runs it alone (the machine's floor) and beside each hardware run (to tell
a latch that the machine caused: :func:`machine_stall_near`).
"""
import argparse
import bisect
import json
import os
import signal
import sys
import threading
import time
from typing import Dict, List, Optional, Sequence

from ..ros.realtime import PRIORITY_MAX, PRIORITY_MIN

#: a wake-up later than this lost a control tick (the loop's period)
TICK_MS = 5.0
#: the window over which lost time is summed (a stale limit is 30-40 ms)
WINDOW_S = 0.1
#: wake-ups later than this are listed (``gaps``) and count as lost time
LIST_MS = 1.0
#: at most this many late wake-ups are listed
MAX_GAPS = 5000


def set_fifo(priority: Optional[int]) -> str:
    """Ask for SCHED_FIFO ``priority``; return the policy this process now runs at."""
    if priority is None:
        return 'other'
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(int(priority)))
        return f'fifo {int(priority)}'
    except (PermissionError, OSError, AttributeError) as exc:
        return f'other (SCHED_FIFO {priority} refused: {exc})'


def sample(seconds: float, period_s: float,
           stop: Optional[threading.Event] = None) -> List[tuple]:
    """
    Wake every ``period_s`` for ``seconds`` (or until ``stop`` is set).

    :returns: (deadline s, lateness s) per wake-up.
    """
    if not seconds > 0 or not period_s > 0:
        raise ValueError('bench_sched: seconds and period must be > 0')
    out = []
    t0 = time.monotonic()
    n = int(seconds / period_s)
    k = 0
    while k < n and not (stop is not None and stop.is_set()):
        k += 1
        deadline = t0 + k * period_s
        delay = deadline - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        late = time.monotonic() - deadline
        out.append((deadline, late))
        if late > period_s:
            # do not queue up wake-ups that are already due: skip to the next deadline
            k = max(k, int((time.monotonic() - t0) / period_s))
    return out


def summarise(wakes: Sequence[tuple], period_s: float, policy: str = 'other',
              tick_ms: float = TICK_MS, window_s: float = WINDOW_S) -> Dict:
    """
    Statistics of (deadline s, lateness s) wake-ups.

    ``lost_ms_max_window``: the most lateness summed over the wake-ups more than
    ``LIST_MS`` late of any ``window_s`` window (a burst of short stalls starves a stale
    limit as one long one does). ``gaps``: (wake-up monotonic ns, lateness ms) of the
    wake-ups later than ``LIST_MS``, the first ``MAX_GAPS``; ``over_<tick>ms`` counts those
    later than a tick.
    """
    if not wakes:
        return {'policy': policy, 'wakeups': 0}
    from .bench import _stats_ms
    stats = _stats_ms([lt * 1e9 for _, lt in wakes], (50, 99, 99.9))
    seconds = wakes[-1][0] - wakes[0][0] + period_s
    listed = [(int((d + lt) * 1e9), round(lt * 1e3, 2)) for d, lt in wakes
              if lt * 1e3 > LIST_MS]
    over = [g for g in listed if g[1] > tick_ms]
    # lost time: the lateness of wake-ups more than a millisecond late (the jitter of
    # on-time wake-ups, tens of microseconds each, is not counted)
    lost = [(d, lt if lt * 1e3 > LIST_MS else 0.0) for d, lt in wakes]
    worst, j, acc = 0.0, 0, 0.0
    for d, lt in lost:
        acc += lt
        while lost[j][0] < d - window_s:
            acc -= lost[j][1]
            j += 1
        worst = max(worst, acc)
    return {'policy': policy, 'seconds': round(seconds, 2), 'period_ms': period_s * 1e3,
            'wakeups': stats['n'], 'p50_ms': stats['p50_ms'], 'p99_ms': stats['p99_ms'],
            'p999_ms': stats['p999_ms'], 'max_ms': stats['max_ms'],
            'over_1ms': len(listed),
            f'over_{tick_ms:g}ms': len(over),
            f'over_{tick_ms:g}ms_per_min': round(60.0 * len(over) / seconds, 1),
            'lost_ms_max_window': round(worst * 1e3, 1), 'window_ms': window_s * 1e3,
            'gaps': listed[:MAX_GAPS]}


def machine_stall_near(probe: Optional[Dict], since_ns: int, age_ms: float) -> float:
    """
    Return the lateness (ms) the probe saw in the ``age_ms`` before ``since_ns`` (+5 ms).

    Sums the listed wake-ups (later than ``LIST_MS``): the time the machine held a ready
    SCHED_FIFO thread off every core while the input went stale.
    """
    if not probe or not probe.get('gaps'):
        return 0.0
    gaps = probe['gaps']
    ends = [g[0] for g in gaps]
    lo = bisect.bisect_left(ends, since_ns - age_ms * 1e6)
    hi = bisect.bisect_right(ends, since_ns + 5e6)
    return round(sum(min(g[1], age_ms) for g in gaps[lo:hi]), 1)


def after_stall(probe: Optional[Dict], times_ns: Sequence[int],
                window_ms: float = 100.0) -> Optional[int]:
    """
    Count the ``times_ns`` that fall in a probe stall or within ``window_ms`` after it.

    A stall is a wake-up later than a tick (``TICK_MS``): from its deadline (the wake-up
    time less its lateness) to ``window_ms`` after the wake-up (what queued up meanwhile takes
    that long to work off). None without the probe's result.
    """
    if probe is None or 'gaps' not in probe:
        return None
    merged: List[List[float]] = []          # the stalls' spans, overlapping ones joined
    for lo, hi in sorted((end - lt * 1e6, end + window_ms * 1e6) for end, lt in probe['gaps']
                         if lt > TICK_MS):
        if merged and lo <= merged[-1][1]:
            merged[-1][1] = max(merged[-1][1], hi)
        else:
            merged.append([lo, hi])
    starts = [lo for lo, _ in merged]
    n = 0
    for t in times_ns:
        i = bisect.bisect_right(starts, t) - 1
        if i >= 0 and t <= merged[i][1]:
            n += 1
    return n


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog='python -m trampoline_quadruped.cli.bench_sched',
                                description=__doc__.split('\n\n')[0].strip())
    p.add_argument('--seconds', type=float, default=30.0)
    p.add_argument('--period-ms', type=float, default=1.0)
    p.add_argument('--priority', type=int, default=None, metavar='N',
                   help='ask for SCHED_FIFO N (1-99) first')
    p.add_argument('--json', metavar='PATH', help='write the result as JSON')
    a = p.parse_args(argv)
    if not (a.seconds > 0 and a.period_ms > 0):
        print('bench_sched: --seconds and --period-ms must be > 0', file=sys.stderr)
        return 2
    if a.priority is not None and not PRIORITY_MIN <= a.priority <= PRIORITY_MAX:
        print(f'bench_sched: --priority must be {PRIORITY_MIN}-{PRIORITY_MAX}', file=sys.stderr)
        return 2
    # SIGINT / SIGTERM end the sampling early; the result is still written
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    policy = set_fifo(a.priority)
    period = a.period_ms * 1e-3
    out = summarise(sample(a.seconds, period, stop), period, policy)
    text = json.dumps(out)
    if a.json:
        with open(a.json, 'w') as f:
            f.write(text)
    else:
        print(text)
    return 0


if __name__ == '__main__':
    sys.exit(main())
