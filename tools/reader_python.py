"""
The serial readers' Python per message, back to back (no port, no thread, no ROS).

    .venv/bin/python tools/reader_python.py feet [--pressed] [--n 20000]
    .venv/bin/python tools/reader_python.py imu [--n 5000]

``feet``: what ``foot_switch_driver`` does with each read of five frames (the 1 kHz board,
a read every 5 ms): parse, advance the board clock, debounce each frame, copy the state,
plan the next read; the contacts toggle every 400 frames. ``--pressed`` feeds the
debouncer each frame's bool array (``SwitchFrame.pressed``) instead of its bit mask, as
the driver did before 2026-12-24 (run that on older trees). ``imu``: what ``imu_driver``
does with each 44-byte burst: parse four frames, assemble and check the sample (the
quaternion against the 0x53 angles), plan the next read, apply the mounting, serialize.
Prints microseconds per frame or sample, best of three; asserts nothing. In the graph the
same work costs several times this after each wake-up (docs/PERFORMANCE.md).
"""
import argparse
import math
import time


def feet(n_reads: int, pressed: bool) -> float:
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


def imu(n: int) -> float:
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
            enc.encode(1, 2, list(map(float, s.quat)), list(map(float, s.gyro)),
                       list(map(float, s.accel)))
    if asm.samples != n:
        raise SystemExit(f'only {asm.samples} of {n} samples assembled')
    return (time.perf_counter() - t0) / n * 1e6


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    ap.add_argument('kind', choices=('feet', 'imu'))
    ap.add_argument('--pressed', action='store_true')
    ap.add_argument('--n', type=int, default=0)
    args = ap.parse_args(argv)
    if args.kind == 'feet':
        best = min(feet(args.n or 20000, args.pressed) for _ in range(3))
        print(f'feet ({"bool arrays" if args.pressed else "bit masks"}): {best:.2f} us a frame')
    else:
        best = min(imu(args.n or 5000) for _ in range(3))
        print(f'imu: {best:.1f} us a sample')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
