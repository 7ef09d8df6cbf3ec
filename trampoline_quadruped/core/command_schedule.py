"""
Scripted /cmd_vel windows: ``sim_bridge``'s ``cmd_schedule`` and the experiments' commands.

A window is ``(start_s, end_s, (vx, vy, wz))`` in sim time: inside it the command is
published at every tick, and for :data:`ZERO_TAIL_S` after its end (outside any other
window) zeros, so the motion generator stops at once instead of after its
``cmd_timeout``; at other times nothing is published (a user's teleop may drive).
The parameter text is ``;``-separated ``START,END,VX,VY,WZ`` entries. No ROS here.
"""
import math
from typing import Iterable, List, Optional, Sequence, Tuple

#: after a window, publish zeros this long (sim s): the generator stops on the next tick
ZERO_TAIL_S = 0.1

Window = Tuple[float, float, Tuple[float, float, float]]


def parse_cmd_schedule(text) -> List[Window]:
    """
    Parse ``cmd_schedule`` into windows sorted by start.

    :param text: entries separated by ``;`` (blank ones ignored), each
        ``START,END,VX,VY,WZ`` (s, s, m/s, m/s, rad/s); or a list of such entries.
    :raises ValueError: naming the entry (its index and text) that is malformed: not five
        numbers, a non-finite one, a negative start, or an end not after the start.
    """
    entries = text.split(';') if isinstance(text, str) else list(text)
    out = []
    for i, entry in enumerate(e for e in entries if e.strip()):
        parts = [p.strip() for p in entry.split(',')]
        try:
            if len(parts) != 5:
                raise ValueError(f'expected START,END,VX,VY,WZ (5 numbers), got {len(parts)}')
            a, b, vx, vy, wz = (float(p) for p in parts)
            if not all(math.isfinite(v) for v in (a, b, vx, vy, wz)):
                raise ValueError('non-finite value')
            if a < 0.0 or b <= a:
                raise ValueError(f'window {a:g}..{b:g} s: need 0 <= START < END')
        except ValueError as exc:
            raise ValueError(f'cmd_schedule[{i}] {entry.strip()!r}: {exc}') from None
        out.append((a, b, (vx, vy, wz)))
    return sorted(out, key=lambda w: w[0])


def format_cmd_schedule(commands: Iterable) -> str:
    """
    Return the ``cmd_schedule`` text of command windows.

    :param commands: objects or dicts with ``start_s``, ``end_s`` and any of ``vx``, ``vy``,
        ``wz`` (0 when missing), as the experiments' catalog and manifests hold them.
    """
    def get(c, k, default=None):
        v = c.get(k, default) if isinstance(c, dict) else getattr(c, k, default)
        if v is None:
            raise ValueError(f'command window without {k}: {c!r}')
        return float(v)
    fields = (('start_s', None), ('end_s', None), ('vx', 0.0), ('vy', 0.0), ('wz', 0.0))
    return '; '.join(','.join(repr(get(c, k, d)) for k, d in fields) for c in commands)


def command_at(windows: Sequence[Window], t: float
               ) -> Optional[Tuple[float, float, float]]:
    """
    Return the (vx, vy, wz) to publish at sim time ``t``, or None to publish nothing.

    Inside a window its command; within :data:`ZERO_TAIL_S` after a window's end (and in no
    other window) zeros; otherwise None.
    """
    for a, b, cmd in windows:
        if a <= t < b:
            return cmd
    for a, b, _ in windows:
        if b <= t < b + ZERO_TAIL_S:
            return (0.0, 0.0, 0.0)
    return None
