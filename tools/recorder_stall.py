"""
What a recorder process that gets no CPU for a while loses (docs/recording.md).

``python tools/recorder_stall.py [STOP_S [AFTER_S]] [--profile XML] [--json]``: the lockstep
twin's graph in this process (the fault suite's harness), ``mcap_recorder`` in its own
process recording the contract topics and a reliable 200 Hz counter
(``faults.cases._Sequence``, depth 1000). After 1.5 s of sim time the recorder is
SIGSTOPped for STOP_S wall seconds (0.3), then resumed; AFTER_S sim seconds later (4) it is
stopped with SIGINT, and its bag is compared with what this process saw: the
``/imu/data`` samples missing (best effort), and gaps in the counter (reliable).
``--profile`` gives this process and the recorder a Fast DDS XML profile (deeper
shared-memory buffers, say: docs/recording.md); without it both start as the package's
executables do (``config/fastdds_localhost.xml`` under the LOCALHOST range;
``TRAMPOLINE_DDS_PROFILE=off`` for Fast DDS's defaults). A profile must come before the
first participant, so this tool is a process of its own. Prints one line (``--json``: one
JSON object).
"""
import argparse
import json
import os
from pathlib import Path
import signal
import sys
import tempfile
import time


def measure(stop_s: float, after_s: float) -> dict:
    """Run the graph, stop the recorder for ``stop_s``; what it lost."""
    from trampoline_quadruped.faults import cases as C
    from trampoline_quadruped.faults.harness import Graph
    with tempfile.TemporaryDirectory() as tmp, Graph('sim') as g:
        bag = Path(tmp) / 'run.mcap'
        seq = C._Sequence(g)
        proc = g.start_process('mcap_recorder', overrides={
            'output': str(bag), 'max_duration': 0.0, 'flush_period': 0.5,
            'topics': C._recorder_topics()})
        if not g.wait(lambda: g.observer.count_subscribers('/imu/data') >= 6, 60):
            raise RuntimeError('the recorder did not subscribe')
        g.run_sim(1.5)
        t0 = g.sim_time_ns()
        os.kill(proc.pid, signal.SIGSTOP)
        time.sleep(stop_s)
        os.kill(proc.pid, signal.SIGCONT)
        t1 = g.sim_time_ns()
        g.run_sim(after_s)
        seq.stop()
        g.kill('mcap_recorder', sig=signal.SIGINT)
        done, _ = C._segments(bag)
        stamps, sequence = set(), []
        for f in done:
            stamps |= C._mcap_imu_stamps(f)
            sequence += C._mcap_sequence(f)
        seen = C._observed_imu(g, min(stamps), max(stamps))
        lost = seen - stamps
        return {'stop_s': stop_s, 'stop_sim_s': round((t1 - t0) * 1e-9, 3),
                'imu_seen': len(seen), 'imu_lost': len(lost),
                'imu_lost_runs_ms': C._runs_ms(lost, t0),
                'counter_first': sequence[0] if sequence else None,
                'counter_last': sequence[-1] if sequence else None,
                'counter_sent': seq.sent, 'counter_gaps': C._sequence_gaps(sequence)}


def main(argv) -> int:
    ap = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    ap.add_argument('stop_s', nargs='?', type=float, default=0.3)
    ap.add_argument('after_s', nargs='?', type=float, default=4.0)
    ap.add_argument('--profile', help='a Fast DDS XML profile for this process and the '
                    'recorder (FASTRTPS_/FASTDDS_DEFAULT_PROFILES_FILE)')
    ap.add_argument('--json', action='store_true', help='print one JSON object')
    a = ap.parse_args(argv)
    if a.profile:
        path = str(Path(a.profile).resolve())
        if not Path(path).is_file():
            ap.error(f'no such profile: {a.profile}')
        os.environ['FASTRTPS_DEFAULT_PROFILES_FILE'] = path
        os.environ['FASTDDS_DEFAULT_PROFILES_FILE'] = path
    else:
        # as the package's executables start (TRAMPOLINE_DDS_PROFILE=off: Fast DDS's own)
        from trampoline_quadruped.ros import dds_profile
        dds_profile.apply()
    r = measure(a.stop_s, a.after_s)
    r['profile'] = os.environ.get('FASTRTPS_DEFAULT_PROFILES_FILE', '')
    if a.json:
        print(json.dumps(r))
    else:
        print(f'stopped {r["stop_s"] * 1e3:.0f} ms wall = {r["stop_sim_s"] * 1e3:.0f} ms sim; '
              f'/imu/data lost {r["imu_lost"]} ({r["imu_lost_runs_ms"] or "-"} ms after the '
              f'stop); counter: values {r["counter_first"]}..{r["counter_last"]} recorded '
              f'of 0..{r["counter_sent"] - 1} sent (it starts before the recorder matches '
              f'it), gaps {r["counter_gaps"] or "none"}')
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
