"""The fault options of the device simulators (hw/simulators.py): corruption and control()."""
import numpy as np

from trampoline_quadruped.hw import witmotion
from trampoline_quadruped.hw.simulators import (control, FootSwitchSimulator, ImuSimulator,
                                                ServoBusSimulator)


def _devices():
    return {'imu': ImuSimulator(200.0), 'feet': FootSwitchSimulator(1000.0),
            'bus': ServoBusSimulator()}


def test_imu_corruption_replaces_bytes_at_the_rate_seeded_and_counts_them():
    imu = ImuSimulator(200.0)
    try:
        clean = imu.burst() * 500
        imu.corrupt_rate = 0.1
        bad = imu.corrupt(clean)
        diff = sum(a != b for a, b in zip(clean, bad))
        assert diff == imu.bytes_corrupted        # a replacement is never the same byte
        assert 0.08 < diff / len(clean) < 0.12
        again = ImuSimulator(200.0)
        again.corrupt_rate = 0.1
        assert again.corrupt(clean) == bad        # same seed, same corruption
        again.close()
        # the parser drops what fails the sum and counts it
        parser = witmotion.Parser()
        parser.feed(bad)
        stats = parser.stats()
        assert stats['bad_checksum'] > 0 and stats['resyncs'] > 0
    finally:
        imu.close()


def test_control_sets_calls_and_reads_device_state():
    devs = _devices()
    try:
        assert control(devs, 'feet frozen 1') == 'ok' and devs['feet'].frozen is True
        assert control(devs, 'feet frozen 0') == 'ok' and devs['feet'].frozen is False
        assert control(devs, 'imu corrupt_rate 0.01') == 'ok'
        assert devs['imu'].corrupt_rate == 0.01
        assert control(devs, 'imu silent true') == 'ok' and devs['imu'].silent is True
        assert control(devs, 'feet pressed 1 0 1 0') == 'ok'
        np.testing.assert_array_equal(devs['feet'].pressed, [True, False, True, False])
        assert control(devs, 'bus fault 5 4') == 'ok' and devs['bus'].hw_error[5] == 4
        assert control(devs, '? bus torque').startswith('ok {')
        assert control(devs, '? imu samples') == 'ok 0'
        assert control(devs, 'camera frozen 1').startswith('error')
        assert control(devs, 'feet nothing 1').startswith('error')
        assert control(devs, '').startswith('error')
    finally:
        for d in devs.values():
            d.close()


def test_silent_imu_sends_nothing():
    imu = ImuSimulator(200.0)
    try:
        imu.silent = True
        imu.on_tick(0.0)
        assert imu.samples == 0 and imu.bytes_written == 0 and imu.bytes_dropped == 0
        imu.silent = False
        imu.on_tick(0.005)
        assert imu.samples == 1
    finally:
        imu.close()


def test_a_simulator_keeps_its_own_tick_gaps_and_an_unplug_is_not_one():
    dev = ImuSimulator(200.0)
    dev.replug()   # a pty, no thread: the ticks below are the only ones
    try:
        for t in (1.000, 1.005, 1.010, 1.048, 1.053):   # one 38 ms stall of its own
            dev._note_tick(t)
        assert abs(dev.max_tick_gap_s - 0.038) < 1e-9
        assert [(t, round(g, 3)) for t, g in dev.tick_gaps] == [(1_048_000_000, 0.038)]
        timing = dev.timing()
        assert timing['max_tick_gap_ms'] == 38.0 and timing['gaps'] == [(1_048_000_000, 38.0)]
        dev.unplug()
        dev._note_tick(9.0)    # the first tick after a replug starts afresh
        assert len(dev.tick_gaps) == 1
    finally:
        dev.close()


def test_the_simulators_write_their_timing_on_exit(tmp_path):
    import json
    import signal
    import subprocess
    import sys
    import time
    ports, stats = tmp_path / 'ports.yaml', tmp_path / 'stats.json'
    proc = subprocess.Popen([sys.executable, '-m', 'trampoline_quadruped.hw.simulators',
                             '--ports-yaml', str(ports), '--stats-json', str(stats)],
                            stdout=subprocess.PIPE, text=True)
    try:
        assert 'ports in' in proc.stdout.readline()
        time.sleep(0.5)
        proc.send_signal(signal.SIGINT)
        assert proc.wait(10) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
    got = json.loads(stats.read_text())
    assert set(got) == {'imu', 'feet', 'bus'}
    assert got['imu']['tick_hz'] == 200.0 and got['feet']['tick_hz'] == 1000.0
    assert all(0.0 < d['max_tick_gap_ms'] < 1000.0 for d in got.values())
