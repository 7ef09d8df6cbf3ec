"""
``trampoline servo``: servo bus bring-up without ROS.

Examples::

    trampoline servo --port /dev/ttyUSB1 scan --ids 1-20
    trampoline servo --port /dev/ttyUSB1 state
    trampoline servo --port /dev/ttyUSB1 move --joint LF_KFE --to 0.8 --speed 0.3
    trampoline servo --port /dev/ttyUSB1 set-id --id 1 --new-id 7
    trampoline servo --port /dev/ttyUSB1 set-return-delay --id 7 --us 0
    trampoline servo --port /dev/ttyUSB1 set-baud --id 7 --baud 3000000
    trampoline servo budget --baud 1000000 --decimation 4
    trampoline servo simulate            # a simulated 12-servo bus on a pty, for trying these
"""
import argparse
import math
import sys
import time
from typing import List

from ..core.legs import JOINT_NAMES
from ..core.robot import load_robot_config
from ..hw import servo_bus
from ..hw.bus_client import ECHO_MODES, ServoBusClient


def _ids(text: str) -> List[int]:
    out = []
    for part in text.split(','):
        if '-' in part:
            a, b = part.split('-', 1)
            out.extend(range(int(a), int(b) + 1))
        elif part:
            out.append(int(part))
    if not out or any(not 0 <= i <= 252 for i in out):
        raise argparse.ArgumentTypeError(f'ids must be in 0..252, got {text!r}')
    return out


def _open(args) -> ServoBusClient:
    bus = ServoBusClient(args.port, args.baud, args.protocol, name='trampoline-servo',
                         echo=args.echo).start()
    if not bus.wait_connected(args.open_timeout):
        err = bus.transport.last_error or f'cannot open {args.port}: timeout'
        bus.close()
        raise OSError(err)
    return bus


def _scan(args, bus) -> int:
    found = bus.scan(args.ids, args.timeout)
    for sid, model in found:
        print(f'id {sid:3d}  model {model}')
    print(f'{len(found)} servo(s) answered of {len(args.ids)} probed at {args.baud} bit/s')
    return 0 if found else 1


def _state(args, bus) -> int:
    robot = load_robot_config(args.robot_config or None)
    smap = servo_bus.ServoMap(robot, bus.table)
    t = bus.table
    names = dict(zip(smap.ids, JOINT_NAMES))
    ids = args.ids or smap.ids
    print(f'{"id":>3} {"joint":8} {"ticks":>6} {"q [rad]":>8} {"load":>6} {"V":>5} '
          f'{"degC":>5} {"torque":>6} err')
    bad = 0
    for sid in ids:
        r = bus.read(sid, t.present_addr, t.present_size, args.timeout)
        tq = bus.read(sid, t.torque_addr, 1, args.timeout)
        if r is None:
            print(f'{sid:3d} {names.get(sid, "?"):8} no answer')
            bad += 1
            continue
        s = t.decode_present(r[1])
        q = ''
        if sid in names:
            i = smap.ids.index(sid)
            q_rad = float(smap.ticks_to_q(_one_hot(smap, i, s.position)).reshape(-1)[i])
            q = f'{q_rad:8.3f}'
        print(f'{sid:3d} {names.get(sid, "?"):8} {s.position:6d} {q:>8} {s.load:6.2f} '
              f'{s.voltage:5.1f} {s.temperature:5.0f} {"on" if tq and tq[1][0] else "off":>6} '
              f'0x{r[0]:02x}')
    return 1 if bad else 0


def _one_hot(smap, i: int, ticks: int):
    """Return 12 ticks: ``ticks`` at ``i``, the others at their centers."""
    t = smap.center.copy()
    t[i] = ticks
    return t


def _move(args, bus) -> int:
    robot = load_robot_config(args.robot_config or None)
    smap = servo_bus.ServoMap(robot, bus.table)
    if args.joint not in JOINT_NAMES:
        print(f'error: unknown joint {args.joint}; joints: {", ".join(JOINT_NAMES)}',
              file=sys.stderr)
        return 2
    i = JOINT_NAMES.index(args.joint)
    sid = smap.ids[i]
    lo, hi = smap.q_low[i], smap.q_high[i]
    if not lo <= args.to <= hi:
        print(f'error: {args.to} rad outside the joint limits [{lo:.3f}, {hi:.3f}] of '
              f'{args.joint}', file=sys.stderr)
        return 2
    t = bus.table
    r = bus.read(sid, t.present_addr, t.present_size, args.timeout)
    if r is None:
        print(f'error: servo {sid} ({args.joint}) does not answer', file=sys.stderr)
        return 1
    start = t.decode_present(r[1]).position
    q0 = float(smap.ticks_to_q(_one_hot(smap, i, start)).reshape(-1)[i])
    goal = smap.center[i] + smap.direction[i] * smap.tpr[i] * (args.to - smap.zero[i])
    duration = max(abs(args.to - q0) / args.speed, 0.05)
    print(f'{args.joint} (id {sid}): {q0:.3f} -> {args.to:.3f} rad over {duration:.1f} s')
    # Goal = present first, so enabling torque does not jump.
    bus.write(sid, t.goal_addr, t.encode_goal(start), args.timeout)
    if bus.write(sid, t.torque_addr, b'\x01', args.timeout) is None:
        print('error: torque enable not acknowledged', file=sys.stderr)
        return 1
    t0 = time.monotonic()
    try:
        while True:
            a = min(1.0, (time.monotonic() - t0) / duration)
            ticks = int(round(start + (goal - start) * (0.5 - 0.5 * math.cos(math.pi * a))))
            bus.sync_write(t.goal_addr, t.goal_size, {sid: t.encode_goal(ticks)})
            if a >= 1.0:
                break
            time.sleep(0.01)
        time.sleep(0.3)
        r = bus.read(sid, t.present_addr, t.present_size, args.timeout)
        if r is not None:
            print(f'reached {t.decode_present(r[1]).position} ticks (goal {round(goal)})')
    finally:
        if not args.hold:
            bus.write(sid, t.torque_addr, b'\x00', args.timeout)
    return 0


def _eeprom_write(args, bus, addr: int, value: bytes, what: str, answer_ids=None) -> int:
    t = bus.table
    bus.write(args.id, t.torque_addr, b'\x00', args.timeout)  # EEPROM needs torque off
    if t.lock_addr is not None:
        bus.write(args.id, t.lock_addr, b'\x00', args.timeout)
    # After an id change the status may come from the old or the new id.
    answer_ids = answer_ids or [args.id]
    got = bus.transact(bus.codec.write(args.id, addr, value), answer_ids, args.timeout)
    err = next((p.error for p in got.values()), None)
    if err is None:
        print(f'error: servo {args.id} did not acknowledge the {what} write', file=sys.stderr)
        return 1
    if err & 0x7F:
        print(f'error: servo {args.id} refused the {what} write (error 0x{err:02x})',
              file=sys.stderr)
        return 1
    print(f'servo {args.id}: {what} written')
    return 0


def _set_id(args, bus) -> int:
    if bus.ping(args.new_id, args.timeout) is not None:
        print(f'error: id {args.new_id} is already on the bus', file=sys.stderr)
        return 1
    rc = _eeprom_write(args, bus, bus.table.id_addr, bytes([args.new_id]), 'id',
                       [args.id, args.new_id])
    if rc == 0 and bus.table.lock_addr is not None:
        bus.write(args.new_id, bus.table.lock_addr, b'\x01', args.timeout)
    if rc == 0 and bus.ping(args.new_id, args.timeout) is None:
        print(f'error: no answer from the new id {args.new_id}', file=sys.stderr)
        return 1
    return rc


def _set_return_delay(args, bus) -> int:
    unit = bus.table.return_delay_unit_us
    value = int(round(args.us / unit))
    if not 0 <= value <= 254:
        print(f'error: return delay must be 0..{254 * unit:.0f} us', file=sys.stderr)
        return 2
    return _eeprom_write(args, bus, bus.table.return_delay_addr, bytes([value]),
                         f'return delay {value * unit:.0f} us')


def _set_baud(args, bus) -> int:
    code = bus.table.baud_codes.get(args.new_baud)
    if code is None:
        print(f'error: {bus.table.name} supports {", ".join(map(str, bus.table.baud_codes))}',
              file=sys.stderr)
        return 2
    rc = _eeprom_write(args, bus, bus.table.baud_addr, bytes([code]), f'baud {args.new_baud}')
    if rc == 0:
        print(f'reconnect with --baud {args.new_baud}')
    return rc


def _budget(args) -> int:
    b = servo_bus.bus_budget(args.baud, args.protocol, 12, args.decimation,
                             args.return_delay_us, args.host_latency_us, 1.0 / args.tick_rate)
    for k, v in b.items():
        print(f'{k:20s} {v:.3f}')
    return 0 if b['fits'] else 1


def _simulate(args) -> int:
    from ..hw.simulators import ServoBusSimulator
    sim = ServoBusSimulator(protocol=args.protocol).start()
    sim.echo = args.echo_adapter
    print(f'simulated {args.protocol} bus with ids 1..12 on {sim.path}'
          + (' (adapter echoes every write)' if sim.echo else ''), flush=True)
    end = time.monotonic() + args.duration
    try:
        while args.duration <= 0 or time.monotonic() < end:
            time.sleep(0.2)
    except KeyboardInterrupt:
        pass
    finally:
        sim.close()
    return 0


def _run(args) -> int:
    if args.action == 'budget':
        return _budget(args)
    if args.action == 'simulate':
        return _simulate(args)
    if not args.port:
        print('error: --port is required', file=sys.stderr)
        return 2
    try:
        bus = _open(args)
    except (OSError, ValueError) as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 1
    try:
        return {'scan': _scan, 'state': _state, 'move': _move, 'set-id': _set_id,
                'set-return-delay': _set_return_delay, 'set-baud': _set_baud}[args.action](
                    args, bus)
    except ValueError as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 2
    finally:
        bus.close()


def register(subparsers) -> None:
    p = subparsers.add_parser('servo', help='servo bus bring-up: scan, state, move, set ids',
                              description=__doc__,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('--port', default='', help='serial port or pyserial URL (a pty path too)')
    p.add_argument('--baud', type=int, default=1000000, help='bus baud rate')
    p.add_argument('--protocol', default='dynamixel2', choices=servo_bus.PROTOCOLS)
    p.add_argument('--echo', default='auto', choices=ECHO_MODES,
                   help='half-duplex adapter echo of our writes: removed (on), none (off), '
                   'detected (auto, default); see docs/hardware.md')
    p.add_argument('--timeout', type=float, default=0.02, help='answer timeout per request [s]')
    p.add_argument('--open-timeout', type=float, default=2.0, help='port open timeout [s]')
    p.add_argument('--robot-config', default='', help='robot.yaml (default: shipped)')
    sub = p.add_subparsers(dest='action', metavar='ACTION', required=True)
    s = sub.add_parser('scan', help='ping ids and print model numbers')
    s.add_argument('--ids', type=_ids, default=list(range(0, 21)), help='e.g. 1-12 or 1,3,5')
    s = sub.add_parser('state', help='position, load, voltage, temperature, torque per servo')
    s.add_argument('--ids', type=_ids, default=None)
    s = sub.add_parser('move', help='move one joint slowly (raised-cosine profile)')
    s.add_argument('--joint', required=True, help='e.g. LF_KFE')
    s.add_argument('--to', type=float, required=True, help='target joint angle [rad]')
    s.add_argument('--speed', type=float, default=0.3, help='mean speed [rad/s]')
    s.add_argument('--hold', action='store_true', help='keep torque on afterwards')
    s = sub.add_parser('set-id', help='change a servo id (EEPROM)')
    s.add_argument('--id', type=int, required=True)
    s.add_argument('--new-id', type=int, required=True)
    s = sub.add_parser('set-return-delay', help='set the status return delay (EEPROM)')
    s.add_argument('--id', type=int, required=True)
    s.add_argument('--us', type=float, required=True, help='delay [us]; 0 for a 5 ms tick')
    s = sub.add_parser('set-baud', help='set a servo baud rate (EEPROM)')
    s.add_argument('--id', type=int, required=True)
    s.add_argument('--baud', dest='new_baud', type=int, required=True)
    s = sub.add_parser('budget', help='bus time of one control tick (uses --baud, '
                       '--protocol)')
    s.add_argument('--decimation', type=int, default=4)
    s.add_argument('--return-delay-us', type=float, default=0.0)
    s.add_argument('--host-latency-us', type=float, default=1000.0)
    s.add_argument('--tick-rate', type=float, default=200.0)
    s = sub.add_parser('simulate', help='run a simulated 12-servo bus on a pty')
    s.add_argument('--echo-adapter', action='store_true',
                   help='behave like a half-duplex adapter without echo cancellation')
    s.add_argument('--duration', type=float, default=0.0, help='seconds (0 = until Ctrl-C)')
    p.set_defaults(func=_run)
