"""
When each sensor message was published and when the mux took it, in the running graph.

    TRACE_OUT=trace.json .venv/bin/python tools/path_trace.py run --mode hardware \
        --params config/hardware.yaml --params PORTS --params config/hopping.yaml \
        --duration 40 --summary-json run.json --quiet

takes ``trampoline run``'s own arguments (one process only). It wraps, before the nodes
are built: the IMU driver's publication (monotonic time, the sample's stamp); each
generator's receipt of the sample and its answer (after the publication); the foot-switch
driver's publications (and whether from the main thread, the executor's, or the reader
thread) and its executor timer; ``foot_mux``'s receipt of ``/imu/data`` (with the stamp),
of each answer and of ``/foot_contacts``, and its watchdog timer. At the end it writes
them to ``TRACE_OUT`` (``time.monotonic_ns()``, the clock of ``trampoline run``'s
``safe_since_mono_ns`` and ``late_tick_mono_ns``) and prints, per path, publication to
receipt p50 / p99 / max and the timers' gaps. A wrapper adds about a microsecond a call.
Asserts nothing. docs/PERFORMANCE.md ("The scheduler's view of the latches") has what it
showed.
"""
import atexit
import collections
import json
import os
import sys
import threading
import time

from trampoline_quadruped.nodes import foot_mux, foot_switch_driver, imu_driver
from trampoline_quadruped.ros.tick_node import TickNode

_trace: dict = collections.defaultdict(list)
_now = time.monotonic_ns


def _wrap(cls, name, record, after=False):
    fn = getattr(cls, name)

    def wrapped(self, *args):
        if not after:
            record(self, *args)
        out = fn(self, *args)
        if after:
            record(self, *args)
        return out
    setattr(cls, name, wrapped)


def _install() -> None:
    _wrap(imu_driver.ImuDriver, '_publish',
          lambda self, sample, stamp: _trace['imu_pub'].append((_now(), stamp)))
    _wrap(foot_mux.FootMux, '_on_imu', lambda self, buf: _trace['mux_imu'].append(
        (_now(), foot_mux.header_stamp_ns(buf))))
    _wrap(foot_mux.FootMux, '_on_contacts',
          lambda self, buf: _trace['mux_contacts'].append(_now()))
    _wrap(foot_mux.FootMux, '_watchdog', lambda self: _trace['mux_watchdog'].append(_now()))
    # each stale check: monotonic and node-clock time (the mux judges ages on the latter)
    _wrap(foot_mux.FootMux, '_check_stale', lambda self: _trace['mux_check'].append(
        (_now(), self._now_ns())))
    stamp = foot_mux.header_stamp_ns
    _wrap(TickNode, '_on_imu', lambda self, buf: _trace['gen_imu'].append(
        (self.node_name, _now(), stamp(buf))))
    _wrap(TickNode, '_tick', lambda self, t, rpy, gyro: _trace['gen_out'].append(
        (self.node_name, _now(), t)), after=True)
    _wrap(foot_mux.FootMux, '_on_input', lambda self, name, buf: _trace['mux_input'].append(
        (name, _now(), stamp(buf))))
    fs = foot_switch_driver.FootSwitchDriver
    _wrap(fs, '_periodic', lambda self: _trace['contacts_timer'].append(_now()))
    _wrap(fs, '_publish', lambda self, state: _trace['contacts_pub'].append(
        (_now(), threading.current_thread() is threading.main_thread())))


def _quantiles(values):
    v = sorted(values)
    if not v:
        return 'none'
    return (f'p50 {v[len(v) // 2]:.2f} p99 {v[int(0.99 * (len(v) - 1))]:.2f} '
            f'max {v[-1]:.1f} ms (n {len(v)})')


def _gaps(times):
    return [(b - a) * 1e-6 for a, b in zip(times, times[1:])]


def _report() -> None:
    pub = {stamp: t for t, stamp in _trace['imu_pub']}
    imu = [(t - pub[s]) * 1e-6 for t, s in _trace['mux_imu'] if s in pub]
    # each contacts publication to the mux's next receipt (a lower bound on its latency)
    rx, contacts = _trace['mux_contacts'], {True: [], False: []}
    i = 0
    for t, main in _trace['contacts_pub']:
        while i < len(rx) and rx[i] < t:
            i += 1
        if i < len(rx):
            contacts[main].append((rx[i] - t) * 1e-6)
    print('path_trace: /imu/data publication -> foot_mux: ' + _quantiles(imu), file=sys.stderr)
    names = {'gait_generator': 'gait', 'balance_generator': 'balance',
             'motion_generator': 'motion'}
    out = {(names.get(n, n), st): t for n, t, st in _trace['gen_out']}
    for node, short in names.items():
        taken = [(t - pub[st]) * 1e-6 for n, t, st in _trace['gen_imu'] if n == node and st in pub]
        sent = [(t - out[(name, st)]) * 1e-6 for name, t, st in _trace['mux_input']
                if name == short and (name, st) in out]
        print(f'path_trace: /imu/data publication -> {node}: {_quantiles(taken)}; its '
              f'answer -> foot_mux: {_quantiles(sent)}', file=sys.stderr)
    for main, name in ((False, 'reader thread'), (True, 'main thread')):
        print(f'path_trace: /foot_contacts from the {name} -> foot_mux (next receipt): '
              + _quantiles(contacts[main]), file=sys.stderr)
    for key in ('mux_contacts', 'contacts_timer', 'mux_watchdog'):
        print(f'path_trace: {key} gaps: ' + _quantiles(_gaps(_trace[key])), file=sys.stderr)


def _dump() -> None:
    out = os.environ.get('TRACE_OUT')
    if out and _trace:
        with open(out, 'w') as f:
            json.dump(_trace, f)


def main() -> int:
    if '--separate-processes' in sys.argv:
        print('path_trace: one process only', file=sys.stderr)
        return 2
    _install()
    atexit.register(_dump)
    from trampoline_quadruped.cli.main import main as trampoline
    sys.argv = ['trampoline'] + sys.argv[1:]
    rc = trampoline()
    _dump()
    _report()
    return rc


if __name__ == '__main__':
    sys.exit(main())
