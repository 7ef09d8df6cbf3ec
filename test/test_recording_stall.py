"""
config/fastdds_shm_deep.xml: a recorder process that does not run for 0.3 s loses nothing.

Without the profile, the middleware buffers about 175 ms of the twin's traffic for a
process that waits for a core, and best-effort samples after that are lost (measured, not
asserted here: how much depends on the machine's speed; docs/recording.md). The profile
must be in every process before its first participant, so the measurement
(``tools/recorder_stall.py``) runs as a process of its own.
"""
import json
import os
from pathlib import Path
import subprocess
import sys

ROOT = Path(__file__).resolve().parents[1]
PROFILE = ROOT / 'config' / 'fastdds_shm_deep.xml'


def test_the_deep_shared_memory_profile_keeps_a_stopped_recorders_samples():
    r = subprocess.run([sys.executable, str(ROOT / 'tools' / 'recorder_stall.py'), '0.3',
                        '2.0', '--profile', str(PROFILE), '--json'],
                       capture_output=True, text=True, timeout=180, cwd=ROOT,
                       env=dict(os.environ))
    assert r.returncode == 0, r.stderr[-2000:]
    got = json.loads(r.stdout.strip().splitlines()[-1])
    assert got['imu_seen'] > 400, got          # the recorder ran before and after the stop
    assert got['stop_sim_s'] > 0.2, got        # the twin ran on while the recorder was stopped
    assert got['imu_lost'] == 0, got
    assert got['counter_gaps'] == '', got      # the reliable counter: never a gap
