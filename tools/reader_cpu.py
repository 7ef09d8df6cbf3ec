"""
Reads per message and the reader thread's CPU of one serial driver against its simulator.

``python tools/reader_cpu.py imu|feet [--per-frame] [--seconds 8]``: the simulated device
runs in a child process (the IMU pacing its frames at 115200 baud, the foot-switch board at
1 kHz with the feet pressed), the driver node in this one, not spun (its reader thread is
what is measured, from ``/proc/self/task/TID/stat``). ``--per-frame`` makes the reader wake
for every frame, as the drivers did before they planned their waits (the IMU's
``BurstWaiter``, the foot switches' ``Debouncer.frames_to_wait``). Prints one line;
asserts nothing. Run before and after in turns: this machine's speed drifts.

``python tools/reader_cpu.py imu|feet --back-to-back [--pressed]``: no device, no thread,
no ROS: what the driver does with each read, called back to back, in microseconds per
frame or sample (best of three). ``feet``: a read of five frames (the 1 kHz board, a read
every 5 ms): parse, advance the board clock, debounce each frame, copy the state, plan the
next read; the contacts toggle every 400 frames. ``--pressed`` feeds the debouncer each
frame's bool array (``SwitchFrame.pressed``) instead of its bit mask, as the driver did
before 2026-12-24 (use it on older trees). ``imu``: a 44-byte burst: parse four frames,
assemble and check the sample (the quaternion against the 0x53 angles), plan the next
read, apply the mounting, serialize. In the graph the same work costs several times this
after each wake-up (docs/PERFORMANCE.md).
"""
import argparse
import math
import multiprocessing as mp
import os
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
    from trampoline_quadruped.cli.bench import cpu_ticks
    return cpu_ticks(os.getpid(), tid) / os.sysconf('SC_CLK_TCK')


def back_to_back_feet(n_reads: int, pressed: bool) -> float:
    from trampoline_quadruped.hw import foot_switch_protocol as fsp
    parser, deb = fsp.Parser(), fsp.Debouncer(0.005)
    frames = [fsp.encode(i, 0b1111 if (i // 400) % 2 else 0) for i in range(n_reads * 5)]
    reads = [b''.join(frames[i:i + 5]) for i in range(0, len(frames), 5)]
    board_ns, period_ns = 0, 1_000_000
    t0 = time.perf_counter()
    for data in reads:
        for f in parser.feed(data):
            if f.repeated:
                continue
            if f.advance is not None:
                board_ns += f.advance * period_ns
            deb.update(f.pressed if pressed else f.bits, board_ns)
        deb.state.copy()
        fsp.read_size(deb.frames_to_wait(board_ns, period_ns), parser.pending)
    return (time.perf_counter() - t0) / len(frames) * 1e6


def _burst(wm, i: int) -> bytes:
    roll = math.radians(2 + i % 5)
    x, y, z, w = wm.rpy_to_quat(roll, 0.01, 0.2)
    rpy = [round(v / math.pi * 32768) for v in (roll, 0.01, 0.2)]
    return (wm.encode_frame(wm.ACC, [0, 0, 2048, 2500])
            + wm.encode_frame(wm.GYRO, [10, -5, 3, 500])
            + wm.encode_frame(wm.ANGLE, [*rpy, 0])
            + wm.encode_frame(wm.QUAT, [round(v * 32767) for v in (w, x, y, z)]))


def back_to_back_imu(n: int) -> float:
    from trampoline_quadruped.hw import witmotion as wm
    from trampoline_quadruped.ros import cdr
    parser, asm = wm.Parser(), wm.BurstAssembler('quaternion')
    waiter, mounting = wm.BurstWaiter(), wm.Mounting()
    enc = cdr.ImuEncoder('imu_link', ([0.0] * 9,) * 3)
    bursts = [_burst(wm, i) for i in range(n)]
    t0 = time.perf_counter()
    for k, data in enumerate(bursts):
        samples, completions = asm.add_frames(parser.feed(data), k * 5_000_000)
        waiter.after_read(parser, asm, completions)
        for s in samples:
            s = mounting.apply(s)
            enc.encode(1, 2, s.quat.tolist(), s.gyro.tolist(), s.accel.tolist())  # the driver's
    if asm.samples != n:
        raise SystemExit(f'only {asm.samples} of {n} samples assembled')
    return (time.perf_counter() - t0) / n * 1e6


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    ap.add_argument('kind', choices=('imu', 'feet'))
    ap.add_argument('--per-frame', action='store_true')
    ap.add_argument('--seconds', type=float, default=8.0)
    ap.add_argument('--back-to-back', action='store_true')
    ap.add_argument('--pressed', action='store_true')
    args = ap.parse_args(argv)
    if args.back_to_back:
        if args.kind == 'feet':
            best = min(back_to_back_feet(20000, args.pressed) for _ in range(3))
            kind = 'bool arrays' if args.pressed else 'bit masks'
            print(f'feet back to back ({kind}): {best:.2f} us a frame')
        else:
            print(f'imu back to back: {min(back_to_back_imu(5000) for _ in range(3)):.1f} '
                  f'us a sample')
        return 0
    ctx = mp.get_context('spawn')
    parent, child = ctx.Pipe()
    proc = ctx.Process(target=_device, args=(child, args.kind, args.seconds))
    proc.start()
    path = parent.recv()
    import rclpy
    from rclpy.parameter import Parameter
    from trampoline_quadruped.hw import foot_switch_protocol as fsp, witmotion
    from trampoline_quadruped.ros import dds_profile
    dds_profile.apply()                 # as the package's executables start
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
