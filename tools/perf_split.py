"""
A ``perf record`` profile of one process, split into where the CPU went.

    perf record -o perf.data -F 999 -p PID -- sleep 10
    .venv/bin/python tools/perf_split.py perf.data 10 [999]

Attach to the running pid (the ROS wheels re-execute the interpreter at start). Prints
the process's CPU % of one core over the SECONDS recorded at HZ samples a second, split
into the Python interpreter, numpy, rclpy / rmw / Fast DDS, the kernel's context switches
(``finish_task_switch``, the unlock that re-enables interrupts after one, the return to
user space) and the rest of the kernel, and libc and the rest; then the same per thread.
Python 3.11 has no perf trampolines, so Python functions show as the interpreter:
use py-spy for those. Needs ``perf`` (linux-perf); asserts nothing.
"""
import collections
import subprocess
import sys

_SWITCH = ('finish_task_switch', 'spin_unlock_irqrestore', 'irqentry_exit_to_user_mode')
_ROS = ('fastrtps', 'fastdds', 'rmw', 'rcl', 'rcutils', 'fastcdr', 'rclpy', 'tracetools',
        'rosidl', 'libstdc++')


def kind(dso: str, sym: str) -> str:
    """Name the part of the stack a sample in ``sym`` of ``dso`` belongs to."""
    if 'kernel' in dso:
        return 'kernel: context switches' if any(k in sym for k in _SWITCH) \
            else 'kernel: other'
    if 'libpython' in dso:
        return 'Python interpreter'
    if '_multiarray' in dso or 'umath' in dso or 'openblas' in dso:
        return 'numpy'
    if any(k in dso for k in _ROS):
        return 'rclpy / rmw / Fast DDS'
    return 'libc and other'


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) < 2:
        print(__doc__, file=sys.stderr)
        return 2
    data, seconds = argv[0], float(argv[1])
    hz = float(argv[2]) if len(argv) > 2 else 999.0
    out = subprocess.run(['perf', 'script', '-i', data, '-F', 'tid,ip,sym,dso'],
                         capture_output=True, text=True, check=True).stdout
    total: collections.Counter = collections.Counter()
    per_tid = collections.defaultdict(collections.Counter)
    for line in out.splitlines():
        p = line.split()
        if len(p) < 3:
            continue
        k = kind(p[-1], ' '.join(p[2:-1]))
        total[k] += 1
        per_tid[p[0]][k] += 1
    scale = 100.0 / hz / seconds
    n = sum(total.values())
    print(f'process {n * scale:.1f} % of a core')
    for k, v in total.most_common():
        print(f'  {k:28s} {v * scale:5.1f} % ({100 * v / n:.0f} % of the samples)')
    for tid, c in sorted(per_tid.items(), key=lambda kv: -sum(kv[1].values()))[:8]:
        m = sum(c.values())
        print(f'thread {tid}: {m * scale:.1f} % - ' + ', '.join(
            f'{k} {v * scale:.1f}' for k, v in c.most_common()))
    return 0


if __name__ == '__main__':
    sys.exit(main())
