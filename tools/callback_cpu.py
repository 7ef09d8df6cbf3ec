"""
Thread CPU time of every callback of ``trampoline run``, in the running graph.

    .venv/bin/python tools/callback_cpu.py run --mode hardware --params config/hardware.yaml \
        --params PORTS --params config/hopping.yaml --duration 20 --quiet

takes ``trampoline run``'s own arguments (one process only). Each subscription's and
timer's callback is wrapped as the nodes are added to the executor; from ``WARM`` seconds
after the start (environment, default 6) to the end it sums ``time.thread_time()`` per
callback, then prints the main thread's CPU % of one core, the callbacks' share, and per
callback its % of a core, CPU per call and calls per second. This is the callbacks' cost
*in the graph* (after each wake-up, beside the reader threads), to hold against the same
callbacks called back to back (``tools/tick_split.py callbacks``). The wrapper itself adds
about a microsecond a call. Asserts nothing; compare runs made one after the other.
"""
import collections
import os
import sys
import threading
import time

import trampoline_quadruped.ros.spin as spin

_cpu: collections.Counter = collections.Counter()
_calls: collections.Counter = collections.Counter()
_t0: dict = {}


def _wrap(name, fn):
    def wrapped(*args, **kwargs):
        t = time.thread_time()
        try:
            return fn(*args, **kwargs)
        finally:
            _cpu[name] += time.thread_time() - t
            _calls[name] += 1
    return wrapped


class _Executor:
    """The project's executor, with each added node's callbacks wrapped first."""

    def __init__(self, executor):
        self._ex = executor

    def __getattr__(self, name):
        return getattr(self._ex, name)

    def add_node(self, node):
        for s in node.subscriptions:
            s.callback = _wrap(f'{node.get_name()} sub {s.topic_name}', s.callback)
        for t in node.timers:
            t.callback = _wrap(f'{node.get_name()} timer {t.timer_period_ns / 1e6:.1f} ms',
                               t.callback)
        return self._ex.add_node(node)


def _mark() -> None:
    _t0['cpu'], _t0['wall'] = time.thread_time(), time.monotonic()
    _cpu.clear()
    _calls.clear()


def _report() -> None:
    if not _t0:
        print('callback_cpu: the run ended before the measurement began', file=sys.stderr)
        return
    dt = time.monotonic() - _t0['wall']
    cpu = time.thread_time() - _t0['cpu']
    print(f'main thread {100 * cpu / dt:.1f} % of a core over {dt:.1f} s; callbacks '
          f'{100 * sum(_cpu.values()) / dt:.1f} %', file=sys.stderr)
    for name, v in _cpu.most_common():
        n = max(_calls[name], 1)
        print(f'  {100 * v / dt:5.2f} %  {1e6 * v / n:7.1f} us x {n / dt:6.1f}/s  {name}',
              file=sys.stderr)


def main() -> int:
    make = spin.make_executor
    spin.make_executor = lambda context=None, kind='events': _Executor(make(context, kind))
    timer = threading.Timer(float(os.environ.get('WARM', '6')), _mark)
    timer.daemon = True
    timer.start()
    from trampoline_quadruped.cli.main import main as trampoline
    sys.argv = ['trampoline'] + sys.argv[1:]
    if '--separate-processes' in sys.argv:
        print('callback_cpu: one process only', file=sys.stderr)
        return 2
    rc = trampoline()
    _report()
    return rc


if __name__ == '__main__':
    sys.exit(main())
