"""
The machine's own scheduling latency, the floor under every timing figure of the bench.

    python -m trampoline_quadruped.cli.bench_sched [--seconds 30] [--period-ms 1]
        [--priority 50] [--json PATH]

(Ctrl-C or SIGTERM ends it early and still writes the result.)

A cyclictest-like probe: on each CPU this process may use, a process of its own pinned
to that CPU wakes on absolute deadlines every ``--period-ms`` and records how late each
wake-up came (``time.monotonic()`` against the deadline). With ``--priority N`` each asks
for ``SCHED_FIFO`` N first, so that no ordinary process on the machine can delay it: what
it still misses is the kernel's or the hypervisor's, not the load's. When the OS refuses,
it runs at the normal policy and says so (``policy``). It does no work between wake-ups,
so a late wake-up is time the machine did not give a ready thread on that CPU; a 5 ms
control loop cannot be held tighter than this.

One probe per CPU, because a virtual machine's CPUs can stall one at a time: the host runs
each on its own schedule, and a thread on a stalled CPU waits while the other CPU runs
on. One unpinned thread sees only the CPU it happens to sleep on. The figures are pooled
over the CPUs (``wakeups``, ``over_*`` and the percentiles over all wake-ups;
``lost_ms_max_window`` of the worst CPU; a stall of both CPUs counts twice in the pooled
counts, so they are not comparable with one thread's of earlier runs), each CPU's own
under ``cpus``, ``sampling_from_ns`` the monotonic time from which every CPU was watched,
and every listed late wake-up carries its CPU. Where pinning is not possible (no CPU
affinity on this OS), one unpinned thread samples, and ``cpus`` is null. The bench runs
it alone (the machine's floor) and beside each timed run (the latency and hardware runs:
to tell a latch or a late sample that the machine caused: :func:`machine_stall_near`).
"""
import argparse
import bisect
import ctypes
import json
import multiprocessing
import os
import signal
import sys
import time
from typing import Dict, List, Optional, Sequence, Tuple

from ..hw.threads import die_with_parent
from ..ros.realtime import PRIORITY_MAX, PRIORITY_MIN

#: a wake-up later than this lost a control tick (the loop's period)
TICK_MS = 5.0
#: the window over which lost time is summed (a stale limit is 30-40 ms)
WINDOW_S = 0.1
#: wake-ups later than this are listed (``gaps``) and count as lost time
LIST_MS = 1.0
#: at most this many late wake-ups are listed
MAX_GAPS = 5000
#: a CPU's probe that has sent nothing this long after its sampling time is killed
ANSWER_GRACE_S = 30.0


def set_fifo(priority: Optional[int]) -> str:
    """Ask for SCHED_FIFO ``priority``; return the policy this process now runs at."""
    if priority is None:
        return 'other'
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(int(priority)))
        return f'fifo {int(priority)}'
    except (PermissionError, OSError, AttributeError) as exc:
        return f'other (SCHED_FIFO {priority} refused: {exc})'


def sample(seconds: float, period_s: float, stop=None) -> List[tuple]:
    """
    Wake every ``period_s`` for ``seconds`` (or until ``stop``, an event, is set).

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


def _probe_cpu(cpu: int, seconds: float, period_s: float, priority: Optional[int],
               stop, conn, parent_pid: int) -> None:
    """In a forked probe: pin to ``cpu``, ask for the policy, sample, send the result back."""
    die_with_parent(parent_pid)
    try:
        os.sched_setaffinity(0, {cpu})
        pinned = os.sched_getaffinity(0) == {cpu}
    except OSError:
        pinned = False
    policy = set_fifo(priority)
    conn.send((policy, pinned, sample(seconds, period_s, stop)))
    conn.close()


def probe(seconds: float, period_s: float, priority: Optional[int] = None,
          cpus: Optional[Sequence[int]] = None, stop=None) -> Dict:
    """
    Sample every CPU of ``cpus`` (default: this process's affinity) in a process pinned to it.

    ``stop`` must be a :func:`stop_event` to reach the probes. Without CPU affinity (or
    with no CPU given) one unpinned thread of this process samples. A probe that sends
    nothing by ``seconds`` + 30 s is killed and counts with no wake-up. Returns
    :func:`merge` of the CPUs' samples.
    """
    if cpus is None:
        cpus = sorted(os.sched_getaffinity(0)) if hasattr(os, 'sched_getaffinity') else []
    if not cpus or not hasattr(os, 'sched_setaffinity'):
        policy = set_fifo(priority)
        wakes = sample(seconds, period_s, stop)
        out = summarise(wakes, period_s, policy)
        out['cpus'] = None
        out['sampling_from_ns'] = int(wakes[0][0] * 1e9) if wakes else None
        return out
    ctx = multiprocessing.get_context('fork')
    runs = []
    for cpu in cpus:
        recv, send = ctx.Pipe(duplex=False)
        proc = ctx.Process(target=_probe_cpu, args=(cpu, seconds, period_s, priority, stop,
                                                    send, os.getpid()), daemon=True)
        proc.start()
        send.close()
        runs.append((cpu, proc, recv))
    per_cpu = {}
    deadline = time.monotonic() + seconds + ANSWER_GRACE_S
    for cpu, proc, recv in runs:
        try:
            if recv.poll(max(0.0, deadline - time.monotonic())):
                per_cpu[cpu] = recv.recv()
                proc.join(5.0)
                continue
            why = 'sent nothing in time'
            proc.kill()
        except EOFError:                  # it died before it could send
            why = 'died'
        proc.join(5.0)
        per_cpu[cpu] = (f'other (the probe of CPU {cpu} {why}, exit {proc.exitcode})',
                        False, [])
    return merge(per_cpu, period_s)


class _Flag:
    """A stop flag shared with forked processes; a signal handler may set it (no lock)."""

    def __init__(self, ctx):
        self._value = ctx.RawValue(ctypes.c_bool, False)

    def set(self) -> None:  # noqa: A003 - the threading.Event interface
        self._value.value = True

    def is_set(self) -> bool:
        return bool(self._value.value)


def stop_event() -> _Flag:
    """Return a flag that ends :func:`probe`'s processes as well as its caller's loop."""
    return _Flag(multiprocessing.get_context('fork'))


def merge(per_cpu: Dict[int, Tuple[str, bool, List[tuple]]], period_s: float) -> Dict:
    """Pool the CPUs' (policy, pinned, wake-ups) into one result (the module's docstring)."""
    pooled = sorted(w for _, _, wakes in per_cpu.values() for w in wakes)
    policies = sorted({policy for policy, _, _ in per_cpu.values()})
    out = summarise(pooled, period_s, '; '.join(policies))
    # from when every CPU was watched (monotonic ns; null if one never was)
    firsts = [wakes[0][0] for _, _, wakes in per_cpu.values() if wakes]
    out['sampling_from_ns'] = (int(max(firsts) * 1e9) if firsts and
                               len(firsts) == len(per_cpu) else None)
    if not pooled:
        out['cpus'] = {}
        return out
    cpus, gaps = {}, []
    for cpu, (policy, pinned, wakes) in sorted(per_cpu.items()):
        one = summarise(wakes, period_s, policy)
        gaps += [[end, late, cpu] for end, late in one.pop('gaps', [])]
        one['pinned'] = pinned
        cpus[str(cpu)] = one
    out['lost_ms_max_window'] = max(c.get('lost_ms_max_window', 0.0) for c in cpus.values())
    out['gaps'] = sorted(gaps)[:MAX_GAPS]
    out['cpus'] = cpus
    return out


def machine_stall_near(probe: Optional[Dict], since_ns: int, age_ms: float) -> float:
    """
    Return the lateness (ms) the probe saw in the ``age_ms`` before ``since_ns`` (+5 ms).

    Sums the listed wake-ups (later than ``LIST_MS``) of each CPU and returns the worst
    CPU's sum: the time the machine held a ready SCHED_FIFO thread off that CPU while the
    input went stale (two CPUs stalled together are not counted twice).
    """
    if not probe or not probe.get('gaps'):
        return 0.0
    lo_ns, hi_ns = since_ns - age_ms * 1e6, since_ns + 5e6
    lost: Dict[int, float] = {}
    for gap in probe['gaps']:
        if lo_ns <= gap[0] <= hi_ns:
            cpu = gap[2] if len(gap) > 2 else -1
            lost[cpu] = lost.get(cpu, 0.0) + min(gap[1], age_ms)
    return round(max(lost.values(), default=0.0), 1)


def after_stall(probe: Optional[Dict], times_ns: Sequence[int],
                window_ms: float = 100.0) -> Optional[int]:
    """
    Count the ``times_ns`` that fall in a probe stall or within ``window_ms`` after it.

    A stall is a wake-up later than a tick (``TICK_MS``) on any CPU: from its deadline (the wake-up
    time less its lateness) to ``window_ms`` after the wake-up (what queued up meanwhile takes
    that long to work off). None without the probe's result.
    """
    if probe is None or 'gaps' not in probe:
        return None
    merged: List[List[float]] = []          # the stalls' spans, overlapping ones joined
    for lo, hi in sorted((g[0] - g[1] * 1e6, g[0] + window_ms * 1e6) for g in probe['gaps']
                         if g[1] > TICK_MS):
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
    # SIGINT / SIGTERM (to this process or its group) end the sampling early; the result
    # is still written. The forked probes inherit the handler and share the event.
    stop = stop_event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    # the same when whoever started it dies without stopping it (a killed bench): no
    # SCHED_FIFO probe runs on to its bound
    die_with_parent(os.getppid(), signal.SIGTERM)
    period = a.period_ms * 1e-3
    out = probe(a.seconds, period, a.priority, stop=stop)
    text = json.dumps(out)
    if a.json:
        with open(a.json, 'w') as f:
            f.write(text)
    else:
        print(text)
    return 0


if __name__ == '__main__':
    sys.exit(main())
