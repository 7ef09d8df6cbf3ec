"""trampoline bench (its figures' plumbing) and the --rt-priority / --cpus options."""
import os
import subprocess
import sys
import time

import pytest

from trampoline_quadruped.cli import bench
from trampoline_quadruped.ros import realtime


def test_rt_options_are_taken_out_before_ros_args_only():
    argv = ['node', '--rt-priority', '40', '--cpus=0', '--ros-args', '-p', 'x:=1',
            '--rt-priority', '9']
    rest, prio, cpus = realtime.pop_args(argv)
    assert rest == ['node', '--ros-args', '-p', 'x:=1', '--rt-priority', '9']
    assert prio == 40 and cpus == [0]
    assert realtime.pop_args(['node']) == (['node'], None, None)
    for bad, match in ((['n', '--rt-priority'], 'needs a value'),
                       (['n', '--rt-priority', '0'], '1-99'),
                       (['n', '--rt-priority', 'high'], 'integer'),
                       (['n', '--cpus', '99'], 'this machine has CPUs'),
                       (['n', '--cpus', 'x'], 'a list like')):
        with pytest.raises(ValueError, match=match):
            realtime.pop_args(bad)
    assert realtime.parse_cpus('0-0') == [0]


def test_affinity_is_applied_and_reported():
    before = os.sched_getaffinity(0)
    try:
        lines = realtime.apply(None, [0])
        assert lines == ['real-time: pinned to CPU 0'] and os.sched_getaffinity(0) == {0}
    finally:
        os.sched_setaffinity(0, before)
    assert realtime.apply(None, None) == []


def test_a_node_refuses_a_bad_rt_priority_in_one_line():
    r = subprocess.run([sys.executable, '-m', 'trampoline_quadruped.nodes.gait_generator',
                        '--rt-priority', '500'], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and 'must be 1-99' in r.stderr and 'Traceback' not in r.stderr


def test_targets_table_reads_every_figure():
    r = {'hardware': {'one': {'latches': 0, 'late_pct': 0.05, 'cpu_graph_pct': 55.0},
                      'separate': {'latches': 1, 'late_pct': 0.0, 'cpu_graph_pct': 90.0}},
         'twin': {'realtime': {'rtf': 0.995, 'missed_pct': 0.0, 'two_leg_landings': 0,
                               'flight_s': 0.25},
                  'lockstep_one': {'rtf': 3.2, 'flight_s': 0.24},
                  'lockstep_recorder': {'rtf': 2.4}, 'lockstep_separate': {'rtf': 1.6},
                  'closed_loop': {'rtf': 5.0}},
         'controller': {'one': {'p99_ms': 2.0}}, 'baseline': {'one': {'p99_ms': 1.6}}}
    t = bench._targets(r)
    assert set(t) == set(bench.TARGETS)
    assert t['hardware_one_latches']['met'] and not t['hardware_separate_latches']['met']
    assert t['hardware_one_late_pct']['met'] and not t['hardware_one_cpu_pct']['met']
    assert t['realtime_flight_diff_pct']['value'] == pytest.approx(4.17, abs=0.01)
    assert t['realtime_flight_diff_pct']['met']
    assert t['controller_p99_ratio_one']['value'] == 1.25
    assert t['lockstep_one_rtf']['met'] and not t['lockstep_recorder_rtf']['met']
    assert not t['closed_loop_rtf']['met']
    assert bench._targets({})['lockstep_one_rtf']['met'] is None     # not measured


def test_bench_refuses_an_unknown_section():
    r = subprocess.run([sys.executable, '-m', 'trampoline_quadruped.cli.main', 'bench',
                        '--only', 'twin,warp'], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and 'unknown section(s) warp' in r.stderr


def test_baseline_latency_is_measured(tmp_path):
    out = bench._latency('baseline', 'one', 1.0, tmp_path, bench.Progress(1))
    assert out['sent'] > 100 and out['received'] == out['sent']
    assert 0.0 < out['p50_ms'] <= out['p99_ms'] <= out['max_ms']
    # the probe ran beside it on every CPU, and the worst sample is placed
    assert out['machine']['wakeups'] > 100 and out['machine']['cpus']
    assert 0.0 <= out['max_at_s'] <= 1.5 and out['source_max_gap_ms'] > 0.0
    assert out['machine_lost_ms_at_max'] is not None
    assert 'node_processes_cpu_pct' not in out            # the probe is not a node


def test_the_cpu_sampler_leaves_out_the_processes_it_is_told_to():
    busy = [sys.executable, '-c', 'import time\nt = time.monotonic()\n'
            'while time.monotonic() - t < 1.5: pass']
    kept = subprocess.Popen(busy + ['kept'])
    left = subprocess.Popen(busy + ['left'])
    try:
        time.sleep(0.2)
        cpu = bench.CpuSampler(os.getpid(), exclude=[left.pid])
        cpu.start()
        time.sleep(0.8)
        pct = cpu.stop()
    finally:
        kept.wait(10)
        left.wait(10)
    # both go by the interpreter's name: the one left out must not add to the sum
    total = sum(v for k, v in pct.items() if k != 'bench (source, sink)')
    assert 40.0 < total < 160.0, pct            # one busy process, not two


def test_the_worst_sample_is_put_down_to_the_source_or_the_machine():
    ms = 1_000_000
    wall0 = 1_700_000_000_000 * ms
    sent = {wall0 + k * 5 * ms: 0 for k in range(10)}
    stamps = list(sent)
    del sent[stamps[4]], sent[stamps[5]]               # the source stopped for 15 ms
    latency = {s: 1 * ms for s in sent}
    latency[stamps[6]] = 9 * ms                        # and what it sent next came late
    offset = wall0 - 50_000 * ms                       # wall minus monotonic
    arrival_mono = stamps[6] + 9 * ms - offset
    probe = {'gaps': [[arrival_mono - 2 * ms, 6.0, 1], [arrival_mono - 60 * ms, 30.0, 0]],
             'sampling_from_ns': 0}
    out = bench.outlier(sent, latency, probe, offset)
    assert out == {'max_at_s': 0.03, 'source_max_gap_ms': 15.0,
                   'source_gap_before_max_ms': 15.0, 'machine_lost_ms_at_max': 6.0}
    assert bench.outlier(sent, latency, None, offset)['machine_lost_ms_at_max'] is None
    # a probe not yet watching every CPU when the worst sample set out says nothing
    late = dict(probe, sampling_from_ns=arrival_mono - 5 * ms)
    assert bench.outlier(sent, latency, late, offset)['machine_lost_ms_at_max'] is None
    assert bench.outlier({}, {}, probe, offset) == {}
    r = {'schema': 1, 'quick': True, 'date': '2026-12-16T00:00:00', 'command': 'x',
         'machine': {'cpu_model': 'cpu', 'cores': 2, 'python': '3.11',
                     'load_avg_1min_at_start': 0.0},
         'controller': {'separate': {'p50_ms': 1.0, 'p99_ms': 2.0, 'max_ms': 9.0,
                                     'received': 8, 'sent': 8, **out}},
         'ratios': {}, 'targets': {}}
    assert ("controller separate 9.0 ms at 0.03 s (the source's gap before it 15.0 ms, its "
            "longest 15.0 ms; a CPU's probe held off 6.0 ms on its way)") in bench.markdown(r)
    r['controller']['separate'] = {'layout': 'separate', 'mux_latched': True, 'error': 'x'}
    assert '| controller | separate | x |' in bench.markdown(r)
    assert bench._targets(r)['controller_p99_ratio_one']['met'] is None


def test_the_recorder_section_says_what_was_lost_where(tmp_path, monkeypatch):
    # the real recorder process, one for two low rates in turn: each rate's window is
    # counted apart in the one bag, every loss is put on its topic, and the recorder's own
    # dropped count (its last log line) tells its writer from the middleware
    monkeypatch.setattr(bench, 'RECORDER_RATES_HZ', (50.0, 100.0))
    out = bench._recorder(1.0, tmp_path, bench.Progress(1))
    assert len(out['runs']) == 2, out
    slow, fast = out['runs']
    assert slow['published'] == 50 * slow['topics'] and slow['topics'] >= 10
    assert fast['published'] == 100 * fast['topics']
    # 1500 msg/s for a second: far below what it keeps (12000 msg/s on the machines here)
    for row in (slow, fast):
        assert row['lost'] == 0 and row['lost_by_topic'] == {}, row
        assert row['recorded'] == row['published'], row
        # the recorder took the window's last message after its last publish, not before
        assert row['recorder_lag_s'] is not None and row['recorder_lag_s'] > -0.05, row
    assert fast['recorder_dropped'] == 0 and out['recorder_dropped'] == 0, (
        (tmp_path / 'rec.log').read_text())
    assert out['max_lossless_msgs_per_s'] == fast['msgs_per_s']
    assert bench._recorder_dropped(tmp_path / 'no.log') is None


def test_a_recorder_that_does_not_start_is_an_error_not_a_loss(tmp_path, monkeypatch):
    # the recorder process exits at once: the section says so (and where its log is)
    # instead of publishing every rate into nothing and reporting it all lost
    real = bench._spawn
    monkeypatch.setattr(bench, '_spawn', lambda cmd, log, env=None: real(
        [sys.executable, '-c', 'import sys; sys.exit(3)'], log, env))
    out = bench._recorder(1.0, tmp_path, bench.Progress(1))
    assert out['runs'] == [] and out['max_lossless_msgs_per_s'] is None
    assert 'mcap_recorder exited (code 3)' in out['error'] and 'rec.log' in out['error']


def test_the_recorder_counts_only_what_was_published_in_the_window(tmp_path):
    # the warm-up before the first window and the gaps between them are recorded too;
    # only what was published in a window counts for it (the publish time; the log time
    # where there is none), per topic, and a missing bag is nothing recorded
    from geometry_msgs.msg import Twist
    from rclpy.serialization import serialize_message

    from trampoline_quadruped.recording.msgdefs import MessageDefinitionCache
    from trampoline_quadruped.recording.writer import BagWriter, TopicInfo

    defs = MessageDefinitionCache()
    w = BagWriter(str(tmp_path / 'r.mcap'))
    for topic in ('/cmd_vel', '/sim/push'):
        w.add_topic(TopicInfo(topic, 'geometry_msgs/msg/Twist',
                              defs.full_text('geometry_msgs/msg/Twist')))
    data = serialize_message(Twist())
    for t in range(10):                     # log times 0..9 s, no publish time given
        w.push('/cmd_vel', t * 1_000_000_000, data)
        if t % 2:
            w.push('/sim/push', t * 1_000_000_000, data)
    # a warm-up sample sent at 3 s that reached the recorder at 5 s (transient-local
    # history to a late match, a repair) is not the window's
    w.push('/sim/push', 5_000_000_000, data, send_ns=3_000_000_000)
    w.close()
    got, last = bench.logged_in_windows(tmp_path / 'r.mcap', ['/cmd_vel', '/sim/push', '/x'],
                                        [(4_000_000_000, 6_000_000_000),
                                         (8_000_000_000, 20_000_000_000)])
    assert got == [{'/cmd_vel': 3, '/sim/push': 1, '/x': 0},
                   {'/cmd_vel': 2, '/sim/push': 1, '/x': 0}]
    # each window's latest log time: the recorder's lag behind the window's end
    assert last == [6_000_000_000, 9_000_000_000]
    assert bench.logged_in_windows(tmp_path / 'none.mcap', ['/cmd_vel'],
                                   [(0, 1)]) == ([{'/cmd_vel': 0}], [None])


def test_the_machine_names_its_cpu_generation():
    # two VMs both called "AMD EPYC" differed 2x in speed: the family and model tell them
    m = bench._machine()
    assert m['cores'] >= 1 and m['cpu_model']
    info = open('/proc/cpuinfo').read() if os.path.exists('/proc/cpuinfo') else ''
    if 'cpu family' in info:
        assert m['cpu_family'].isdigit() and 'family' in bench._cpu_name(m), m
    assert bench._cpu_name({'cpu_model': 'Some CPU', 'cores': 2}) == 'Some CPU'


def test_the_bare_lockstep_loop_runs_one_answer_per_tick():
    from trampoline_quadruped.cli.bench_nodes import lockstep_bare
    out = lockstep_bare(0.5)
    assert out['ticks'] > 100, out
    assert out['rtf'] == pytest.approx(out['ticks'] * 0.005 / out['seconds'], rel=0.05)
    # a loop that lost its answers would live on the 50 ms re-sends: a handful at most
    assert out['resent'] <= 2, out


def test_the_lockstep_ceiling_combines_physics_and_the_bare_loop():
    r = {'twin': {'lockstep_one': {'rtf': 2.0}, 'physics': {'rtf': 6.0},
                  'lockstep_bare': {'rtf': 30.0}}}
    ratios = bench._ratios(r)
    assert ratios['lockstep_ceiling_rtf'] == 5.0          # 1 / (1/6 + 1/30)
    assert ratios['lockstep_over_ceiling'] == 0.4


def _hw(reason, since_ns):
    return {'latches': 1, 'latch_reason': reason, 'latch_mono_ns': since_ns}


def test_a_latch_is_the_simulators_only_when_the_device_itself_went_silent():
    L = 10_000_000_000
    stats = {'imu': {'gaps': [(L - 2_000_000, 36.0)]}, 'feet': {'gaps': []}}
    imu = bench.latch_cause(_hw('imu stale (39 ms > 30 ms)', L), stats)
    assert imu['latches_graph'] == 0 and 'simulated imu' in imu['latch_cause']
    # the same gap an hour earlier, a gap too short, another input, no timing: the graph's
    far = {'imu': {'gaps': [(L - 3_600_000_000_000, 36.0)]}}
    short = {'imu': {'gaps': [(L - 2_000_000, 12.0)]}}
    for result, st in ((_hw('imu stale (39 ms > 30 ms)', L), far),
                       (_hw('imu stale (39 ms > 30 ms)', L), short),
                       (_hw('gait stale (45 ms > 30 ms)', L), stats),
                       (_hw('/foot_contacts stale (50 ms > 40 ms contacts_timeout)', L), stats),
                       (_hw('imu stale (39 ms > 30 ms)', L), None),
                       (_hw('imu stale (39 ms > 30 ms)', None), stats)):
        cause = bench.latch_cause(result, st)
        assert cause['latch_cause'].startswith('graph') and cause['latches_graph'] == 1, (
            result, st, cause)
    # the evidence is kept: the simulators' gaps within a second of the latch
    assert bench.latch_cause(_hw('imu stale (39 ms > 30 ms)', L), short)[
        'simulator_gaps_near_latch'] == {'imu': [(-2.0, 12.0)]}
    assert 'no latch time' in bench.latch_cause(_hw('imu stale (39 ms > 30 ms)', None),
                                                stats)['latch_cause']
    assert bench.latch_cause({'latches': 0, 'latch_reason': ''}, stats) == {
        'latch_cause': None, 'latches_graph': 0}
    # the servo driver's latch alone is judged at its own time, over its command timeout
    torque = {'latches': 1, 'latch_reason': 'torque off: command timeout',
              'latch_mono_ns': None, 'torque_latch_mono_ns': L}
    held = {'gaps': [(L - 20_000_000, 60.0, 0)]}
    assert bench.latch_cause(torque, stats, held)['latch_cause'].startswith('machine')
    assert bench.latch_cause(torque, stats, {'gaps': [(L - 20_000_000, 20.0, 0)]})[
        'latch_cause'] == 'graph'
    feet = bench.latch_cause(_hw('/foot_contacts stale (50 ms > 40 ms contacts_timeout)', L),
                             {'feet': {'gaps': [(L, 48.0)]}})
    assert feet['latches_graph'] == 0 and 'feet' in feet['latch_cause']


def test_figures_go_to_a_file_or_to_standard_output_for_a_dash(tmp_path, capsys):
    bench.write_output('-', '| a |\n', 'markdown')
    assert capsys.readouterr().out == '| a |\n'
    assert not (tmp_path / '-').exists()
    out = tmp_path / 'sub' / 'bench.md'
    bench.write_output(str(out), '| b |\n', 'markdown')
    assert out.read_text() == '| b |\n' and f'markdown: {out}' in capsys.readouterr().out


def test_the_bare_hardware_floor_moves_every_stream_against_the_simulated_devices():
    from trampoline_quadruped.cli.bench_hw_bare import BareHardware
    from trampoline_quadruped.hw.simulators import (FootSwitchSimulator, ImuSimulator,
                                                    ServoBusSimulator)
    sims = [ImuSimulator(200.0), FootSwitchSimulator(1000.0), ServoBusSimulator()]
    for s in sims:
        s.start()
    bare = None

    def open_ports():
        ports = {os.path.realpath(s.path) for s in sims}
        return [fd for fd in os.listdir('/proc/self/fd')
                if os.path.realpath(f'/proc/self/fd/{fd}') in ports]

    before = open_ports()                  # the simulators' own (each keeps its slave open)
    try:
        bare = BareHardware({'imu': sims[0].path, 'feet': sims[1].path,
                             'servos': sims[2].path})
        out = bare.run(1.5, warm_s=0.5)
    finally:
        if bare is not None:
            bare.close()
        left_open = set(open_ports()) - set(before)
        for s in sims:
            s.close()
    assert not left_open                   # close() closed its three ports
    rates = out['per_s']
    # one IMU sample, one foot-switch read of five frames and one bus tick every 5 ms, and
    # the mux's answer to each IMU sample (halved: a busy test machine)
    for key in ('imu', 'feet', 'bus', 'foot_positions'):
        assert rates[key] > 100, out
    assert rates['bus_missing'] < rates['bus'] / 2, out        # the servos answered
    assert {'main', 'imu', 'feet', 'bus'} <= set(out['threads_pct']), out
    assert out['cpu_pct'] == pytest.approx(sum(out['threads_pct'].values()), abs=0.2)
    assert out['cpu_pct'] <= 100.0 * os.cpu_count()            # per thread, not per process


def test_the_bare_floor_names_a_ports_file_without_ports(tmp_path):
    from trampoline_quadruped.hw.simulators import read_ports_yaml
    p = tmp_path / 'ports.yaml'
    p.write_text('imu_driver:\n  ros__parameters: {port: /dev/null}\n')
    with pytest.raises(ValueError, match='foot_switch_driver'):
        read_ports_yaml(str(p))
    r = subprocess.run([sys.executable, '-m', 'trampoline_quadruped.cli.bench_hw_bare',
                        '--ports-yaml', str(p)], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and 'no port for' in r.stderr


def test_the_hardware_cpu_is_put_over_its_bare_floor():
    r = {'hardware': {'one': {'cpu_graph_pct': 52.0, 'bare': {'cpu_pct': 13.0}}}}
    assert bench._ratios(r)['hardware_one_cpu_over_bare'] == 4.0


def test_a_latch_is_timed_from_the_graphs_launch():
    # the first of the mux's and the servo driver's latch, in seconds from the launch: a
    # start-up latch is told from one while hopping
    launched = 10 ** 9
    assert bench._latch_at_s(launched, None, None) is None
    assert bench._latch_at_s(launched, 3 * 10 ** 9, 2_500_000_000) == 1.5
    assert bench._latch_at_s(launched, None, 8 * 10 ** 9) == 7.0
