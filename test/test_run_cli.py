"""`trampoline run` end to end: the twin through the real node graph, as a user runs it."""
import json
import os
from pathlib import Path
import signal
import subprocess
import sys
import time

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXE = Path(sys.executable).parent / 'trampoline'
HOPPING = str(ROOT / 'config' / 'hopping.yaml')
SUMMARY_KEYS = ('stance_s', 'flight_s', 'hop_height_m', 'pitch_max_rad', 'pitch_rms_rad',
                'roll_max_rad', 'two_leg_landings', 'tipped', 'rtf', 'missed_ticks', 'hops')


def _run(args, timeout=240, env=None):
    return subprocess.run([str(EXE), *args], capture_output=True, text=True, timeout=timeout,
                          cwd=ROOT, env=dict(os.environ) if env is None else env)


def test_sim_run_in_one_process_records_and_summarises(tmp_path):
    bag = tmp_path / 'hop.mcap'
    summary = tmp_path / 'hop.json'
    png = tmp_path / 'hop.png'
    r = _run(['run', '--mode', 'sim', '--params', HOPPING, '--duration', '3', '--quiet',
              '--record', str(bag), '--summary-json', str(summary), '--plot', str(png)])
    assert r.returncode == 0, r.stdout + r.stderr
    s = json.loads(summary.read_text())
    for key in SUMMARY_KEYS:
        assert key in s, key
    assert s['duration_s'] == pytest.approx(3.0, abs=0.1)
    assert s['samples'] >= 580                      # 200 Hz for ~3 s, nothing lost
    assert s['hops'] >= 2 and s['tipped'] is False
    assert s['missed_ticks'] == 0 and s['late_ticks'] == 0
    # every tick is in the bag, from tick 0 to the last
    assert s['bag_missing_ticks'] == 0 and s['bag_dropped'] == 0, s
    # too short to skip the default 5 s settle: the steady part is the whole run
    assert s['samples_steady'] == s['samples'] and s['late_ticks_steady'] == 0
    assert 'paper' in r.stdout and 'about 0.10 s' in r.stdout
    assert bag.is_file() and bag.stat().st_size > 10_000
    assert png.is_file() and png.stat().st_size > 5_000
    info = _run(['bag', 'info', str(bag)], timeout=60)
    assert info.returncode == 0 and 'complete' in info.stdout, info.stdout + info.stderr
    for topic in ('/imu/data', '/foot_contacts', '/foot_positions', '/clock', '/sim/odom'):
        assert topic in info.stdout
    # the recorder took this process's topics from their publishers (its /diagnostics)
    from trampoline_quadruped.recording.reader import decode_messages
    tapped = [int(v.value) for _, _, _, m in decode_messages(bag, ['/diagnostics'])
              for st in m.status if st.name.startswith('mcap_recorder')
              for v in st.values if v.key == 'tapped_topics']
    assert tapped and min(tapped) >= 10, tapped
    # every node's status at the end of the run is in the bag (publish_final): the last
    # foot_mux status counts every tick, not those of a second before (the 1 Hz timer's)
    last = {}
    for _, _, _, m in decode_messages(bag, ['/diagnostics']):
        for st in m.status:
            last[st.name.split(':')[0]] = {v.key: v.value for v in st.values}
    assert {'gait_generator', 'balance_generator', 'motion_generator', 'foot_mux',
            'sim_bridge', 'mcap_recorder'} <= set(last), sorted(last)
    assert int(last['foot_mux']['published']) >= s['samples'] - 5, (last['foot_mux'], s)


def test_sim_run_records_into_a_new_bag_directory_and_reads_that_bag(tmp_path):
    # `--record bags/` (a directory that need not exist): a rosbag2_<date> bag inside it,
    # and the summary and the plot are made from that bag (they read bags/ itself before)
    summary = tmp_path / 'd.json'
    r = _run(['run', '--mode', 'sim', '--params', HOPPING, '--duration', '2', '--quiet',
              '--record', str(tmp_path / 'bags') + '/', '--summary-json', str(summary),
              '--plot', str(tmp_path / 'd.png')])
    assert r.returncode == 0, r.stdout + r.stderr
    bags = list((tmp_path / 'bags').glob('rosbag2_*'))
    assert len(bags) == 1 and list(bags[0].glob('*.mcap')), bags
    assert (bags[0] / 'metadata.yaml').is_file()
    assert f'bag: {bags[0]}' in r.stdout
    assert json.loads(summary.read_text())['samples'] >= 380
    assert (tmp_path / 'd.png').is_file()


def test_sim_run_separate_processes_exchange_messages(tmp_path):
    summary = tmp_path / 's.json'
    # 5 s: the bridge's missed ticks come on its 1 Hz /diagnostics; a 2 s run on a fast
    # machine ended before this process heard one (KeyError, 2 runs in 3)
    # A user's plain shell: no discovery range and no Fast DDS profile. `trampoline run`
    # sets the LOCALHOST range itself before any participant, and then the package's
    # profile, in its own process too (the monitor, a peer of the node processes).
    env = {k: v for k, v in os.environ.items()
           if k not in ('ROS_AUTOMATIC_DISCOVERY_RANGE', 'FASTRTPS_DEFAULT_PROFILES_FILE',
                        'TRAMPOLINE_DDS_PROFILE_SET')}
    r = _run(['run', '--mode', 'sim', '--params', HOPPING, '--duration', '5', '--quiet',
              '--separate-processes', '--summary-json', str(summary)], env=env)
    assert r.returncode == 0, r.stdout + r.stderr
    s = json.loads(summary.read_text())
    assert s['dds_profile'] == str(ROOT / 'config' / 'fastdds_localhost.xml'), s['dds_profile']
    # The monitor in this process saw the bridge's sensors, and the bridge got answers
    # from the controller processes (few misses), so the twin hopped.
    assert s['samples'] >= 300
    assert s['hops'] >= 1
    assert s['missed_ticks'] < 0.2 * s['samples']
    # the mux's own counters, from its /diagnostics in another process
    assert isinstance(s['mux_stalls'], int) and isinstance(s['mux_stale_averted'], int), s
    # the bridge's last status, sent as it stopped, counts every tick this process saw
    # (its 1 Hz status of up to a second before lacked 177 and 266 of 1004 and 1024)
    assert s['sim_ticks'] >= s['samples'] - 3, (s['sim_ticks'], s['samples'])


def test_a_latch_of_the_stop_is_not_a_latch_of_the_run():
    # separate processes: the sources stop first, so the mux's last status may report the
    # stale IMU it saw then (a hardware run summarised "imu stale (38 ms)" without this)
    from trampoline_quadruped.cli.run import _latched_in_run
    stop = 5_000_000_000
    assert _latched_in_run(True, stop - 1, stop)           # latched during the run
    assert not _latched_in_run(True, stop, stop)           # by the stop itself
    assert not _latched_in_run(True, stop + 40_000_000, stop)
    assert not _latched_in_run(False, None, stop)
    assert _latched_in_run(True, None, stop)               # no time given: kept


def test_ctrl_c_stops_everything_and_finishes_the_bag(tmp_path):
    bag = tmp_path / 'int.mcap'
    p = subprocess.Popen([str(EXE), 'run', '--mode', 'sim', '--params', HOPPING,
                          '--record', str(bag)], cwd=ROOT, stdout=subprocess.PIPE,
                         stderr=subprocess.STDOUT, text=True)
    time.sleep(8.0)
    assert p.poll() is None
    p.send_signal(signal.SIGINT)
    out, _ = p.communicate(timeout=60)
    assert p.returncode == 0, out
    assert 'hops' in out
    data = bag.read_bytes()
    assert data[:8] == b'\x89MCAP0\r\n' and data[-8:] == b'\x89MCAP0\r\n'  # finished file
    from trampoline_quadruped.recording.reader import bag_info
    info = bag_info(bag)
    assert info is not None


@pytest.mark.parametrize('args, match', [
    (['--params', 'no/such.yaml'], 'no such file'),
    (['--params', HOPPING, '--duration', '-1'], 'positive'),
    (['--params', HOPPING, '--plot', 'x.png'], '--plot needs --record'),
])
def test_bad_arguments_are_clear_errors(args, match):
    r = _run(['run', '--mode', 'sim', *args], timeout=60)
    assert r.returncode == 2
    assert match in r.stderr and 'Traceback' not in r.stderr


def test_bad_yaml_is_refused_before_starting(tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('balance_generator:\n  ros__parameters: {k_py: 99.0}\n')
    r = _run(['run', '--mode', 'sim', '--params', HOPPING, '--params', str(bad)], timeout=60)
    assert r.returncode == 2
    assert 'bad.yaml' in r.stderr and 'k_py' in r.stderr


def test_ctrl_c_stops_every_child_in_separate_processes(tmp_path):
    p = subprocess.Popen([str(EXE), 'run', '--mode', 'sim', '--params', HOPPING,
                          '--separate-processes', '--quiet'], cwd=ROOT,
                         stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        end = time.monotonic() + 60
        children = []
        while time.monotonic() < end and len(children) < 5:
            time.sleep(0.5)
            children = _children(p.pid)
        assert len(children) >= 5, children     # 4 controller nodes + the bridge
        time.sleep(3.0)
        p.send_signal(signal.SIGINT)
        out, _ = p.communicate(timeout=60)
        assert p.returncode == 0, out
        assert 'hops' in out
        assert not [c for c in children if _alive(c)], 'children left running'
    finally:
        if p.poll() is None:
            p.kill()


def _children(pid):
    out = subprocess.run(['ps', '-o', 'pid=', '--ppid', str(pid)], capture_output=True,
                         text=True).stdout.split()
    return [int(x) for x in out]


def _alive(pid):
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    stat = Path(f'/proc/{pid}/stat')
    return stat.exists() and stat.read_text().split()[2] != 'Z'


def test_a_latch_in_separate_processes_is_summarised_with_its_reason(tmp_path):
    # the lowest tilt limit and a 10 N m nose-down push: the mux (its own process) latches;
    # the summary of this process says so with foot_mux's reason, as in one process (the
    # reason travels on foot_mux's 1 Hz /diagnostics: 4.5 s of sim time after the push
    # leave it more than one period; 1.5 s failed one run in four)
    tilt = tmp_path / 'tilt.yaml'
    tilt.write_text('foot_mux:\n  ros__parameters:\n    tilt_limit: 0.05\n'
                    'sim_bridge:\n  ros__parameters:\n'
                    "    push_schedule: '1.5,0,0,0,0,10.0,0,0.1,base_link'\n")
    summary = tmp_path / 's.json'
    r = _run(['run', '--mode', 'sim', '--params', HOPPING, '--params', str(tilt),
              '--duration', '6', '--quiet', '--separate-processes',
              '--summary-json', str(summary)])
    s = json.loads(summary.read_text())
    assert s['safe_stance'] is True, r.stdout + r.stderr
    assert 'tilt' in s['safe_reason'] and 'over the limit' in s['safe_reason'], s['safe_reason']
