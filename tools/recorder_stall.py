"""
What a recorder process that gets no CPU for a while loses (docs/recording.md).

``python tools/recorder_stall.py [STOP_S [AFTER_S]]``: the lockstep twin's graph in this
process (the fault suite's harness), ``mcap_recorder`` in its own process recording the
contract topics and a reliable 200 Hz counter (``faults.cases._Sequence``, depth 1000).
After 1.5 s of sim time the recorder is SIGSTOPped for STOP_S wall seconds (0.3), then
resumed; AFTER_S sim seconds later (4) it is stopped with SIGINT, and its bag is compared
with what this process saw: the ``/imu/data`` samples missing (best effort), and gaps in
the counter (reliable). Prints one line.
"""
import os
from pathlib import Path
import signal
import sys
import tempfile
import time


def main(argv) -> int:
    from trampoline_quadruped.faults import cases as C
    from trampoline_quadruped.faults.harness import Graph
    stop_s = float(argv[0]) if argv else 0.3
    after_s = float(argv[1]) if len(argv) > 1 else 4.0
    with tempfile.TemporaryDirectory() as tmp, Graph('sim') as g:
        bag = Path(tmp) / 'run.mcap'
        seq = C._Sequence(g)
        proc = g.start_process('mcap_recorder', overrides={
            'output': str(bag), 'max_duration': 0.0, 'flush_period': 0.5,
            'topics': C._recorder_topics()})
        if not g.wait(lambda: g.observer.count_subscribers('/imu/data') >= 6, 60):
            print('the recorder did not subscribe', file=sys.stderr)
            return 1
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
        lost = C._observed_imu(g, min(stamps), max(stamps)) - stamps
        print(f'stopped {stop_s * 1e3:.0f} ms wall = {(t1 - t0) * 1e-6:.0f} ms sim; '
              f'/imu/data lost {len(lost)} ({C._runs_ms(lost, t0) or "-"} ms after the stop); '
              f'counter: values {sequence[0]}..{sequence[-1]} recorded of 0..{seq.sent - 1} '
              f'sent (it starts before the recorder matches it), gaps '
              f'{C._sequence_gaps(sequence) or "none"}')
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
