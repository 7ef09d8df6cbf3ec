"""
The kernel scheduler's view of a hardware run: the main thread before late ticks, and freezes.

    perf record -e sched:sched_switch -e sched:sched_waking -a -k CLOCK_MONOTONIC \
        -o sched.data -- sleep 26          # beside a `trampoline run --summary-json run.json`
    perf script -i sched.data -F tid,cpu,time,event,trace > sched.txt
    .venv/bin/python tools/sched_trace.py sched.txt PID run.json [WINDOW_MS] [FREEZE_MS]

PID is the graph process (its main thread runs the executor; the ROS wheels re-execute
the interpreter, so take the running child's pid). ``-k CLOCK_MONOTONIC`` puts perf's
times on the clock of the summary's ``late_tick_mono_ns`` and ``safe_since_mono_ns``.
Prints the main thread's share running / runnable (woken or preempted, waiting for a
core) / asleep over the recording and in the WINDOW_MS (8) before each late tick, who
held the cores while it waited, and the freezes: stretches of more than FREEZE_MS (2)
with no context switch on any CPU while a task waited and a CPU was idle, which a
running kernel does not do (a virtual machine whose vCPUs the host did not run), with
those in the 100 ms before the latch. Asserts nothing. docs/PERFORMANCE.md ("The
scheduler's view of the latches") has what it showed.
"""
import collections
import json
import re
import sys

_EVENT = re.compile(r'^\s*(\d+)\s+\[(\d+)\]\s+([\d.]+):\s+sched:(\w+):\s+(.*)$')
_PREV = re.compile(r'prev_pid=(\d+) prev_prio=\d+ prev_state=(\S+)')
_NEXT = re.compile(r'next_comm=(.*?) next_pid=(\d+)')
_WAKE = re.compile(r'(?:^| )pid=(\d+)')


def parse(path: str, freeze_s: float):
    """State segments per task, who ran on each CPU, and the freezes."""
    state, segs, comm = {}, collections.defaultdict(list), {}
    cpu_segs, on_cpu = collections.defaultdict(list), {}
    freezes, last_switch = [], None

    def set_state(tid, st, t):
        old = state.get(tid)
        if old:
            segs[tid].append((old[1], t, old[0]))
        state[tid] = (st, t)
    with open(path) as f:
        for line in f:
            m = _EVENT.match(line)
            if not m:
                continue
            cpu, t, ev, text = int(m.group(2)), float(m.group(3)), m.group(4), m.group(5)
            if ev == 'sched_switch':
                (prev, pstate), (ncomm, nxt) = _PREV.search(text).groups(), \
                    _NEXT.search(text).groups()
                prev, nxt = int(prev), int(nxt)
                if last_switch is not None and t - last_switch > freeze_s:
                    waiting = [p for p, (s, _) in state.items() if s == 'runnable' and p]
                    if waiting and any(tid == 0 for tid, _ in on_cpu.values()):
                        freezes.append((last_switch, t - last_switch))
                last_switch = t
                comm[nxt] = ncomm
                set_state(prev, 'runnable' if pstate.startswith('R') else 'asleep', t)
                set_state(nxt, 'running', t)
                if cpu in on_cpu:
                    cpu_segs[cpu].append((on_cpu[cpu][1], t, on_cpu[cpu][0]))
                on_cpu[cpu] = (nxt, t)
            elif ev in ('sched_waking', 'sched_wakeup'):
                tid = int(_WAKE.search(text).group(1))
                if state.get(tid, ('asleep',))[0] == 'asleep':
                    set_state(tid, 'runnable', t)
    return segs, cpu_segs, comm, freezes


def _tally(lo, hi, segments):
    out = collections.Counter()
    for a, b, s in segments:
        if b > lo and a < hi:
            out[s] += min(b, hi) - max(a, lo)
    return out


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) < 3:
        print(__doc__, file=sys.stderr)
        return 2
    window = (float(argv[3]) if len(argv) > 3 else 8.0) * 1e-3
    freeze = (float(argv[4]) if len(argv) > 4 else 2.0) * 1e-3
    main_tid = int(argv[1])
    with open(argv[2]) as f:
        summary = json.load(f)
    segs, cpu_segs, comm, freezes = parse(argv[0], freeze)
    own = segs.get(main_tid)
    if not own:
        print(f'no scheduler events of thread {main_tid}', file=sys.stderr)
        return 1
    t0, t1 = own[0][0], own[-1][1]

    def shares(c, span):
        return ', '.join(f'{k} {100 * v / span:.1f} %' for k, v in sorted(c.items()))
    print(f'main thread over {t1 - t0:.1f} s: {shares(_tally(t0, t1, own), t1 - t0)}')
    late = [t * 1e-9 for t in summary.get('late_tick_mono_ns') or []]
    late = [t for t in late if t0 + window < t < t1]
    if late:
        before, holders = collections.Counter(), collections.Counter()
        for t in late:
            before.update(_tally(t - window, t, own))
            for a, b, s in own:
                if s != 'runnable' or b <= t - window or a >= t:
                    continue
                lo, hi = max(a, t - window), min(b, t)
                for cs in cpu_segs.values():
                    for x, y, tid in cs:
                        if y > lo and x < hi:
                            holders[(tid, comm.get(tid, '?'))] += min(y, hi) - max(x, lo)
        print(f'in the {window * 1e3:.0f} ms before each of {len(late)} late ticks: '
              f'{shares(before, len(late) * window)}')
        print('  on the CPUs while it waited: ' + ', '.join(
            f'{name} {tid} {v * 1e3:.1f} ms' for (tid, name), v in holders.most_common(6)))
    total = sum(d for _, d in freezes)
    print(f'freezes over {freeze * 1e3:.0f} ms: {len(freezes)}, {total * 1e3:.1f} ms in all, '
          f'longest {max((d for _, d in freezes), default=0) * 1e3:.2f} ms')
    latch = summary.get('safe_since_mono_ns')
    if latch:
        at = latch * 1e-9
        near = [(round((a - at) * 1e3, 1), round(d * 1e3, 2)) for a, d in freezes
                if at - 0.1 <= a <= at]
        print(f'latch "{summary.get("safe_reason")}": freezes in the 100 ms before it '
              f'(ms before, length ms): {near}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
