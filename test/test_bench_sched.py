"""The machine's scheduling-latency probe (cli/bench_sched.py) and what the bench does with it."""
import json
import os
import signal
import subprocess
import sys
import threading
import time

from trampoline_quadruped.cli import bench, bench_sched
from trampoline_quadruped.cli.run import _SteadyLate


def _wakes(late_ms_at):
    """1 ms wake-ups over 1 s, on time except {index: lateness ms}."""
    return [(k * 1e-3, late_ms_at.get(k, 0.05) * 1e-3) for k in range(1000)]


def test_the_summary_counts_lost_ticks_and_the_worst_window():
    s = bench_sched.summarise(_wakes({100: 12.0, 150: 6.0, 600: 2.0}), 1e-3, 'fifo 50')
    assert s['policy'] == 'fifo 50' and s['wakeups'] == 1000
    assert s['p50_ms'] == 0.05 and s['max_ms'] == 12.0
    assert s['over_1ms'] == 3 and s['over_5ms'] == 2
    assert s['over_5ms_per_min'] == 120.0                  # 2 in one second
    # 12 + 6 ms fall in one 100 ms window; on-time jitter is not lost time
    assert s['lost_ms_max_window'] == 18.0
    assert [g[1] for g in s['gaps']] == [12.0, 6.0, 2.0]      # every one over 1 ms
    assert s['gaps'][0][0] == int((0.1 + 0.012) * 1e9)     # when the late wake-up came
    quiet = bench_sched.summarise(_wakes({}), 1e-3)
    assert quiet['over_5ms'] == 0 and quiet['lost_ms_max_window'] == 0.0 and not quiet['gaps']
    assert bench_sched.summarise([], 1e-3) == {'policy': 'other', 'wakeups': 0}


class _FakeTime:
    """A steady clock that sleeps exactly, except for stalls {sleep number: extra s}."""

    def __init__(self, stalls):
        self.now, self.sleeps, self.stalls = 1000.0, 0, stalls

    def monotonic(self):
        return self.now

    def sleep(self, s):
        self.sleeps += 1
        self.now += s + self.stalls.get(self.sleeps, 0.0)


def test_sampling_wakes_on_absolute_deadlines_and_skips_those_a_stall_passed(monkeypatch):
    clock = _FakeTime({3: 0.0125})                 # the third sleep oversleeps 12.5 ms
    monkeypatch.setattr(bench_sched, 'time', clock)
    wakes = bench_sched.sample(0.02, 1e-3)
    late_ms = [round(lt * 1e3, 3) for _, lt in wakes]
    # on time, on time, 12.5 ms late; the deadlines that stall passed are not sampled
    # (no burst of catch-up wake-ups), then on time again up to the 20th deadline
    assert late_ms[:3] == [0.0, 0.0, 12.5] and set(late_ms[3:]) == {0.0}
    deadlines = [round((d - 1000.0) * 1e3, 3) for d, _ in wakes]
    assert deadlines == [1.0, 2.0, 3.0] + [float(k) for k in range(16, 21)]
    stop = threading.Event()
    stop.set()
    assert bench_sched.sample(10.0, 1e-3, stop) == []     # a set stop: nothing sampled


def test_sampling_on_the_real_clock_and_a_refused_policy_is_said():
    wakes = bench_sched.sample(0.05, 1e-3)
    deadlines = [d for d, _ in wakes]
    # deadlines are whole periods apart; Linux never wakes a sleeper early
    assert all(abs(round((b - a) * 1e3) - (b - a) * 1e3) < 1e-6
               for a, b in zip(deadlines, deadlines[1:]))
    assert all(lt > -1e-4 for _, lt in wakes) and wakes
    # priority 0 is not a SCHED_FIFO priority: refused, and the result says so
    assert bench_sched.set_fifo(0).startswith('other (SCHED_FIFO 0 refused')
    assert bench_sched.set_fifo(None) == 'other'


def test_the_probe_ends_on_sigint_and_still_writes_its_result(tmp_path):
    out = tmp_path / 'p.json'
    p = subprocess.Popen([sys.executable, '-m', 'trampoline_quadruped.cli.bench_sched',
                          '--seconds', '60', '--json', str(out)])
    _wait_until_forked(p.pid)               # its handler is in place once it has forked
    p.send_signal(signal.SIGINT)
    assert p.wait(20) == 0
    r = json.loads(out.read_text())
    assert r['policy'] == 'other' and r['wakeups'] > 0 and r['seconds'] < 30
    bad = subprocess.run([sys.executable, '-m', 'trampoline_quadruped.cli.bench_sched',
                          '--seconds', '0'], capture_output=True, text=True)
    assert bad.returncode == 2 and 'must be > 0' in bad.stderr


def _wait_until_forked(pid: int) -> int:
    """Wait (at most 60 s) until the probe ``pid`` has forked one process per CPU."""
    n = len(os.sched_getaffinity(0))
    end = time.monotonic() + 60.0
    while len(bench._descendants(pid)) < 1 + n and time.monotonic() < end:
        time.sleep(0.1)
    time.sleep(0.5)
    return n


def test_each_cpu_is_probed_by_a_process_pinned_to_it():
    cpus = sorted(os.sched_getaffinity(0))
    r = bench_sched.probe(0.2, 1e-3)
    assert sorted(int(c) for c in r['cpus']) == cpus
    for c in r['cpus'].values():
        assert c['pinned'] and c['wakeups'] > 0 and c['policy'] == 'other'
    assert r['sampling_from_ns'] is not None
    assert r['wakeups'] == sum(c['wakeups'] for c in r['cpus'].values())
    assert all(len(g) == 3 and g[2] in cpus for g in r['gaps'])
    # a set stop ends every probe at once; no CPU to pin to: one thread of this process
    stop = bench_sched.stop_event()
    stop.set()
    t0 = time.monotonic()
    assert bench_sched.probe(30.0, 1e-3, stop=stop)['wakeups'] == 0
    assert time.monotonic() - t0 < 10.0
    alone = bench_sched.probe(0.05, 1e-3, cpus=[])
    assert alone['cpus'] is None and alone['wakeups'] > 10


def test_a_sigint_to_the_probes_group_ends_every_cpus_probe_and_leaves_none(tmp_path):
    # the bench's own stop: a new session, SIGINT to the group, once every probe is forked
    out = tmp_path / 'p.json'
    p = subprocess.Popen([sys.executable, '-m', 'trampoline_quadruped.cli.bench_sched',
                          '--seconds', '120', '--period-ms', '2', '--json', str(out)],
                         start_new_session=True)
    n = _wait_until_forked(p.pid)
    os.killpg(p.pid, signal.SIGINT)
    assert p.wait(30) == 0
    r = json.loads(out.read_text())
    assert len(r['cpus']) == n and all(c['wakeups'] > 0 for c in r['cpus'].values())
    time.sleep(0.5)
    assert bench._descendants(p.pid) == [p.pid] or not os.path.exists(f'/proc/{p.pid}')
    try:
        os.killpg(p.pid, 0)
        left = True
    except ProcessLookupError:
        left = False
    assert not left, 'a probe outlived the stop'


def test_the_probe_ends_when_whoever_started_it_is_killed(tmp_path):
    out = tmp_path / 'p.json'
    starter = subprocess.Popen([sys.executable, '-c', (
        'import subprocess, sys, time\n'
        f'p = subprocess.Popen([sys.executable, "-m", "trampoline_quadruped.cli.bench_sched", '
        f'"--seconds", "120", "--period-ms", "2", "--json", {str(out)!r}])\n'
        'print(p.pid, flush=True)\n'
        'time.sleep(120)\n')], stdout=subprocess.PIPE, text=True, start_new_session=True)
    probe_pid = int(starter.stdout.readline())
    n = _wait_until_forked(probe_pid)
    starter.kill()                              # no SIGINT: it just dies
    starter.wait(10)
    end = time.monotonic() + 30.0
    while os.path.exists(f'/proc/{probe_pid}') and time.monotonic() < end:
        time.sleep(0.1)
    gone = not os.path.exists(f'/proc/{probe_pid}') or open(
        f'/proc/{probe_pid}/stat').read().rsplit(')', 1)[1].split()[0] == 'Z'
    assert gone, 'the probe outlived its starter'
    r = json.loads(out.read_text())             # it stopped as on SIGTERM: result written
    assert len(r['cpus']) == n and r['wakeups'] > 0


def test_the_cpus_are_pooled_and_a_stall_of_both_is_not_counted_twice():
    L = 10_000_000_000
    quiet = _wakes({})
    stall = _wakes({500: 20.0})                    # 20 ms late at 0.5 s
    both = bench_sched.merge({0: ('fifo 50', True, stall), 1: ('fifo 50', True, stall)}, 1e-3)
    one = bench_sched.merge({0: ('fifo 50', True, quiet), 1: ('fifo 50', True, stall)}, 1e-3)
    assert one['wakeups'] == 2000 and one['over_5ms'] == 1 and one['policy'] == 'fifo 50'
    assert [g[2] for g in one['gaps']] == [1] and one['cpus']['0']['over_5ms'] == 0
    assert one['cpus']['1']['max_ms'] == 20.0 and 'gaps' not in one['cpus']['1']
    assert both['over_5ms'] == 2 and both['lost_ms_max_window'] == 20.0   # the worst CPU's
    end = both['gaps'][0][0]
    assert bench_sched.machine_stall_near(both, end, 30.0) == 20.0          # not 40
    assert bench_sched.machine_stall_near(one, end, 30.0) == 20.0
    assert bench_sched.machine_stall_near(one, end + L, 30.0) == 0.0
    assert bench_sched.after_stall(one, [end + 50_000_000, end + 200_000_000]) == 1
    mixed = bench_sched.merge({0: ('fifo 50', True, quiet), 1: ('other (refused)', True, [])},
                              1e-3)
    assert mixed['policy'] == 'fifo 50; other (refused)' and mixed['cpus']['1']['wakeups'] == 0
    assert bench_sched.merge({0: ('other', False, [])}, 1e-3)['cpus'] == {}
    # watched from the later first wake-up of the CPUs; never, while one has none
    assert one['sampling_from_ns'] == 0 and mixed['sampling_from_ns'] is None
    late_start = bench_sched.merge({0: ('fifo 50', True, quiet),
                                    1: ('fifo 50', True, quiet[100:])}, 1e-3)
    assert late_start['sampling_from_ns'] == int(quiet[100][0] * 1e9)


def test_a_latch_is_the_machines_when_the_probe_was_held_off_too():
    L = 10_000_000_000
    reason = 'imu stale (34 ms > 30 ms)'
    result = {'latches': 1, 'latch_reason': reason, 'latch_mono_ns': L}
    held = {'gaps': [(L - 20_000_000, 9.7), (L - 10_000_000, 8.2), (L - 1_000_000, 7.4)]}
    cause = bench.latch_cause(result, None, held)
    assert cause['latch_cause'].startswith('machine') and cause['latches_graph'] == 0
    assert cause['machine_lost_ms_near_latch'] == 25.3
    # a burst of short stalls (each under a tick) counts as well
    burst = {'gaps': [(L - k * 2_000_000, 2.0) for k in range(10)]}
    assert bench.latch_cause(result, None, burst)['machine_lost_ms_near_latch'] == 20.0
    # lateness too small, or long before the latch: not the machine
    for machine in ({'gaps': [(L - 1_000_000, 6.0)]}, {'gaps': [(L - 2_000_000_000, 40.0)]},
                    {'gaps': []}, None):
        assert bench.latch_cause(result, None, machine)['latches_graph'] == 1, machine
    assert bench_sched.machine_stall_near(held, L, 34.0) == 25.3
    assert bench_sched.machine_stall_near(held, L, 5.0) == 5.0    # within 5 ms before L


class _Monitor:
    """The run monitor's IMU samples seen (stamp ns, ...) and foot_mux's diagnostics."""

    def __init__(self):
        self.imu = []

    def diag_value(self, node, key):
        return '4.0' if (node, key) == ('foot_mux', 'assembler_late_ticks') else None


def test_the_steady_late_count_starts_at_the_settle_time_of_the_imu_stamps():
    s = _SteadyLate(5.0)

    class _Mux:
        class assembler:
            counters = {'late_ticks': 3}
    nodes = {'foot_mux': _Mux()}
    m = _Monitor()
    s.poll(m, nodes)                                      # no sample yet
    m.imu = [(2_000_000_000,), (6_900_000_000,)]          # stamps span 4.9 s
    s.poll(m, nodes)
    assert s.base is None and s.steady(7) is None
    m.imu.append((7_000_000_000,))                        # 5.0 s: the steady part begins
    s.poll(m, nodes)
    _Mux.assembler.counters['late_ticks'] = 9
    m.imu.append((8_000_000_000,))
    s.poll(m, nodes)                                      # read once
    assert s.base == 3 and s.steady(9) == 6 and s.base_mono_ns is not None
    other = _SteadyLate(1.0)                              # separate processes: diagnostics
    m.imu = [(0,), (1_500_000_000,)]
    other.poll(m, {})
    assert other.base == 4 and other.steady(None) is None


def test_late_ticks_in_or_just_after_a_machine_stall_are_counted():
    ms = 1_000_000
    # a 10 ms stall ending at 1000 ms: [990 ms, 1000 ms + 100 ms] explains a late tick
    probe = {'gaps': [(1000 * ms, 10.0), (5000 * ms, 6.0), (9001 * ms, 2.0)]}  # 2 ms: no stall
    lates = [985 * ms, 995 * ms, 1050 * ms, 1099 * ms, 1200 * ms, 5003 * ms, 9000 * ms]
    assert bench_sched.after_stall(probe, lates) == 4
    assert bench_sched.after_stall(probe, lates, window_ms=10.0) == 2      # 995, 5003 ms
    assert bench_sched.after_stall({'gaps': []}, lates) == 0
    assert bench_sched.after_stall(None, lates) is None
    assert bench_sched.after_stall(probe, []) == 0


def test_the_probe_lines_say_when_nothing_was_recorded():
    empty = bench_sched.summarise([], 1e-3)
    assert bench._sched_line(empty) == 'other: no wake-up recorded'
    r = {'schema': 1, 'quick': True, 'date': '2026-12-16T00:00:00', 'command': 'x',
         'machine': {'cpu_model': 'cpu', 'cores': 2, 'python': '3.11',
                     'load_avg_1min_at_start': 0.0},
         'hardware': {'machine': empty}, 'ratios': {}, 'targets': {}}
    assert 'no wake-up recorded' in bench.markdown(r)
    full = bench_sched.summarise(_wakes({100: 12.0}), 1e-3, 'fifo 50')
    assert '1 wake-ups over 5 ms' in bench._sched_line(full)
    two = bench_sched.merge({0: ('fifo 50', True, _wakes({})),
                             1: ('fifo 50', True, _wakes({100: 12.0}))}, 1e-3)
    assert 'pinned to each of 2 CPUs (max 0.05 / 12.0 ms)' in bench._sched_line(two)
