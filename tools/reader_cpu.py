"""
Reads per message and the reader thread's CPU of one serial driver against its simulator.

``python tools/reader_cpu.py imu|feet [--per-frame] [--seconds 8]``: the simulated device
runs in a child process (the IMU pacing its frames at 115200 baud, the foot-switch board at
1 kHz with the feet pressed), the driver node in this one, not spun (its reader thread is
what is measured, from ``/proc/self/task/TID/stat``). ``--per-frame`` makes the reader wake
for every frame, as the drivers did before they planned their waits (the IMU's
``BurstWaiter``, the foot switches' ``Debouncer.frames_to_wait``). Prints one line;
asserts nothing. Run before and after in turns: this machine's speed drifts.
"""
import argparse
import multiprocessing as mp
import threading
import time


def _device(conn, kind: str, seconds: float) -> None:
    from trampoline_quadruped.hw.simulators import FootSwitchSimulator, ImuSimulator
    if kind == 'imu':
        dev = ImuSimulator(200.0)
        dev.baud = 115200.0
    else:
        dev = FootSwitchSimulator(1000.0)
        dev.pressed[:] = True
    dev.start()
    conn.send(dev.path)
    time.sleep(seconds + 4.0)
    dev.close()


def _thread_cpu_s(tid: int) -> float:
    with open(f'/proc/self/task/{tid}/stat') as f:
        fields = f.read().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / 100.0     # utime + stime, clock ticks


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    ap.add_argument('kind', choices=('imu', 'feet'))
    ap.add_argument('--per-frame', action='store_true')
    ap.add_argument('--seconds', type=float, default=8.0)
    args = ap.parse_args(argv)
    ctx = mp.get_context('spawn')
    parent, child = ctx.Pipe()
    proc = ctx.Process(target=_device, args=(child, args.kind, args.seconds))
    proc.start()
    path = parent.recv()
    import rclpy
    from rclpy.parameter import Parameter
    from trampoline_quadruped.hw import foot_switch_protocol as fsp, witmotion
    rclpy.init()
    if args.kind == 'imu':
        from trampoline_quadruped.nodes.imu_driver import ImuDriver
        node = ImuDriver(parameter_overrides=[Parameter('port', value=path),
                                              Parameter('configure_device', value=False)])
        if args.per_frame:
            node.waiter.after_read = lambda *a: witmotion.FRAME_LEN
        count = lambda: node.published                      # noqa: E731
    else:
        from trampoline_quadruped.nodes.foot_switch_driver import FootSwitchDriver
        if args.per_frame:
            fsp.Debouncer.frames_to_wait = lambda self, t_ns, period_ns: 1
        node = FootSwitchDriver(parameter_overrides=[Parameter('port', value=path),
                                                     Parameter('debounce', value=0.005)])
        count = lambda: node.parser.frames                  # noqa: E731
    try:
        time.sleep(2.0)
        tid = next(t for t in threading.enumerate() if t.name.endswith('-rx')).native_id
        r0, n0, c0, t0 = node.transport.reads, count(), _thread_cpu_s(tid), time.monotonic()
        time.sleep(args.seconds)
        r1, n1, c1, t1 = node.transport.reads, count(), _thread_cpu_s(tid), time.monotonic()
        unit = 'sample' if args.kind == 'imu' else 'frame'
        print(f'{args.kind} ({"per frame" if args.per_frame else "planned"}): '
              f'{(r1 - r0) / max(1, n1 - n0):.2f} reads a {unit} over {n1 - n0} {unit}s, '
              f'reader thread {100.0 * (c1 - c0) / (t1 - t0):.1f} % of a core')
    finally:
        node.close()
        node.destroy_node()
        rclpy.shutdown()
        proc.join()
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
