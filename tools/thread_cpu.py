r"""
CPU time and wake-ups of each thread of a running process, from ``/proc``.

    .venv/bin/python tools/thread_cpu.py PID [--seconds 14]

Reads ``/proc/PID/task/*/stat`` (utime + stime) and ``status`` (voluntary context
switches) and ``schedstat`` (time spent ready on a run queue) at the start and the end of
the window and prints, per thread, its % of one core (of it, in the kernel: system calls,
futex waits and wakes of locks and the GIL), its voluntary switches a second (each wait
for a read, a lock, the GIL or a timer counts one) and how long it waited, ready, for a
core: on average per time it was put on one (``ready wait``, the scheduler's delay, not
the GIL's: a thread waiting for the GIL sleeps on a futex), largest CPU first. The
drivers' and the recorder's threads carry their names (``imu-rx``, ``servo_bus-bus``,
``mcap_writer``, ``sim-imu``: hw/threads.py); rclpy's, DDS's and the main thread show as
``python`` or their own names, the main thread marked. For a hardware run:

    .venv/bin/python -m trampoline_quadruped.hw.simulators --ports-yaml PORTS &
    .venv/bin/trampoline run --mode hardware --params config/hardware.yaml \
        --params PORTS --params config/hopping.yaml --duration 30 --quiet &
    sleep 8; .venv/bin/python tools/thread_cpu.py $(pgrep -f "run --mode hardware" | tail -1)

(``tail -1``: the ROS wheels re-execute the interpreter once, the second pid is the run.)
A thread born in the window counts from its start; one that ended in it is not seen.
Asserts nothing; compare runs made one after the other, this machine's speed drifts.
"""
import argparse
import os
import sys
import time

from trampoline_quadruped.cli.bench import thread_stats


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    ap.add_argument('pid', type=int)
    ap.add_argument('--seconds', type=float, default=14.0)
    args = ap.parse_args(argv)
    hz = os.sysconf('SC_CLK_TCK')
    try:
        a, t0 = thread_stats(args.pid), time.monotonic()
        time.sleep(args.seconds)
        b, t1 = thread_stats(args.pid), time.monotonic()
    except FileNotFoundError:
        print(f'no process {args.pid}', file=sys.stderr)
        return 1
    dt = t1 - t0
    rows = []
    for tid, (name, user, system, sw, wait, runs) in b.items():
        # born in the window: all of it counts
        _, user0, system0, sw0, wait0, runs0 = a.get(tid, (name, 0, 0, 0, 0, 0))
        label = f'{name} (main)' if tid == args.pid else name
        k = 100.0 / hz / dt
        per_run_us = (wait - wait0) / (runs - runs0) * 1e-3 if runs > runs0 else 0.0
        rows.append(((user - user0 + system - system0) * k, (system - system0) * k,
                     (sw - sw0) / dt, per_run_us, (wait - wait0) * 1e-7 / dt, label, tid))
    rows.sort(reverse=True)
    print(f'pid {args.pid}, {dt:.1f} s: {sum(r[0] for r in rows):.1f} % of one core '
          f'({sum(r[1] for r in rows):.1f} % in the kernel), ready but waiting for a core '
          f'{sum(r[4] for r in rows):.1f} % of the window summed over the threads')
    for pct, kernel, sw, per_run, _, label, tid in rows:
        if pct >= 0.05 or sw >= 1:
            print(f'  {pct:5.1f} % ({kernel:4.1f} kernel)  {sw:7.0f} switches/s  '
                  f'ready wait {per_run:6.1f} us  {label} [{tid}]')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
