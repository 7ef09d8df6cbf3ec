"""
Opt-in real-time scheduling for the control processes: SCHED_FIFO and CPU affinity.

``--rt-priority N`` (1-99) asks the kernel for the FIFO real-time policy at priority N for
the calling thread before rclpy starts, so every thread made afterwards (DDS, executor,
serial readers, the servo bus loop) inherits it; ``--cpus LIST`` (e.g. ``1`` or ``0,1``)
pins the process to those cores. Where the OS refuses (no CAP_SYS_NICE, an RLIMIT_RTPRIO
of 0, a container), a one-line warning says so and how to allow it, and the process runs
on as it would have, like ros2_control's controller manager does. Linux only; elsewhere
the options are refused with the same warning. No ROS here.
"""
import os
import sys
from typing import List, Optional, Sequence, Tuple

PRIORITY_MIN, PRIORITY_MAX = 1, 99


def parse_cpus(text: str) -> List[int]:
    """
    Parse a CPU list such as ``1``, ``0,1`` or ``0-3``.

    :raises ValueError: on anything else, or a CPU this machine does not have.
    """
    cpus = set()
    n = os.cpu_count() or 1
    for part in str(text).split(','):
        part = part.strip()
        if not part:
            continue
        try:
            if '-' in part:
                lo, hi = (int(x) for x in part.split('-', 1))
                cpus.update(range(lo, hi + 1))
            else:
                cpus.add(int(part))
        except ValueError:
            raise ValueError(f'--cpus {text!r}: expected a list like 1 or 0,1 or 0-3') from None
    if not cpus or min(cpus) < 0 or max(cpus) >= n:
        raise ValueError(f'--cpus {text!r}: this machine has CPUs 0-{n - 1}')
    return sorted(cpus)


def check_priority(value) -> int:
    """Validate an ``--rt-priority`` value (1-99)."""
    try:
        prio = int(value)
    except (TypeError, ValueError):
        raise ValueError(f'--rt-priority {value!r}: expected an integer '
                         f'{PRIORITY_MIN}-{PRIORITY_MAX}') from None
    if not PRIORITY_MIN <= prio <= PRIORITY_MAX:
        raise ValueError(f'--rt-priority {prio}: must be {PRIORITY_MIN}-{PRIORITY_MAX}')
    return prio


def apply(priority: Optional[int] = None, cpus: Optional[Sequence[int]] = None) -> List[str]:
    """
    Ask for SCHED_FIFO at ``priority`` and the affinity ``cpus`` for this process.

    :returns: one line per request saying what was granted or why not (never raises for a
        refusal; the caller prints them).
    """
    lines = []
    if priority is not None:
        if not hasattr(os, 'sched_setscheduler'):
            lines.append('warning: --rt-priority: SCHED_FIFO is not available on this OS; '
                         'running with the default scheduler')
        else:
            try:
                os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
                lines.append(f'real-time: SCHED_FIFO priority {priority}')
            except (PermissionError, OSError) as exc:
                lines.append(
                    f'warning: --rt-priority {priority}: the OS refused SCHED_FIFO ({exc}); '
                    'running with the default scheduler. Allow it with a "- rtprio 99" line '
                    'for your user in /etc/security/limits.conf (or run with CAP_SYS_NICE)')
    if cpus:
        if not hasattr(os, 'sched_setaffinity'):
            lines.append('warning: --cpus: CPU affinity is not available on this OS')
        else:
            try:
                os.sched_setaffinity(0, cpus)
                lines.append(f'real-time: pinned to CPU {",".join(map(str, cpus))}')
            except OSError as exc:
                lines.append(f'warning: --cpus: the OS refused the affinity ({exc})')
    return lines


def pop_args(argv: Sequence[str]) -> Tuple[List[str], Optional[int], Optional[List[int]]]:
    """
    Take ``--rt-priority N`` and ``--cpus LIST`` out of a node's command line.

    Only before ``--ros-args`` (what follows belongs to ROS).

    :returns: (the remaining arguments, priority or None, cpus or None).
    :raises ValueError: on a missing or malformed value.
    """
    argv = list(argv)
    end = argv.index('--ros-args') if '--ros-args' in argv else len(argv)
    head, tail = argv[:end], argv[end:]
    out, prio, cpus = [], None, None
    i = 0
    while i < len(head):
        a = head[i]
        name, _, inline = a.partition('=')
        if name in ('--rt-priority', '--cpus'):
            if inline:
                value = inline
            elif i + 1 < len(head):
                i += 1
                value = head[i]
            else:
                raise ValueError(f'{name} needs a value')
            if name == '--rt-priority':
                prio = check_priority(value)
            else:
                cpus = parse_cpus(value)
        else:
            out.append(a)
        i += 1
    return out + tail, prio, cpus


def apply_and_report(priority: Optional[int], cpus: Optional[Sequence[int]],
                     prefix: str = '') -> None:
    """:func:`apply`, printing each line on stderr."""
    for line in apply(priority, cpus):
        print(f'{prefix}{line}', file=sys.stderr)
