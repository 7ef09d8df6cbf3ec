"""
Servo bus tests: logic, Feetech status bits and the half-duplex echo.

Calibration, torque latch, scheduling and budget are pure; the echo filter is tested pure
and against the simulated bus on a pty.
"""
import dataclasses
import time

import numpy as np
import pytest

from trampoline_quadruped.core.kinematics import LegKinematics
from trampoline_quadruped.core.robot import load_robot_config, ServoCalibration
from trampoline_quadruped.hw import servo_bus as sb

MS = 1_000_000


@pytest.fixture(scope='module')
def robot():
    return load_robot_config()


def test_calibration_formula_and_round_trip(robot):
    m = sb.ServoMap(robot)
    assert m.ids == list(range(1, 13))
    q = LegKinematics(robot).inverse(robot.nominal_stance).q
    ticks = m.q_to_ticks(q)
    # ticks = center + direction * ticks_per_rad * (q - zero_offset), e.g. RF_HFE (dir -1)
    cal = robot.servo_by_joint()['RF_HFE']
    assert ticks[4] == round(cal.center + cal.direction * cal.ticks_per_rad
                             * (q[1, 1] - cal.zero_offset))
    np.testing.assert_allclose(m.ticks_to_q(ticks), q, atol=1.0 / 651.0)


def test_zero_offset_and_direction_respected(robot):
    servos = list(robot.servos)
    servos[0] = dataclasses.replace(servos[0], zero_offset=0.1, direction=-1)
    m = sb.ServoMap(dataclasses.replace(robot, servos=tuple(servos)))
    q = np.zeros((4, 3))
    q[:, 2] = [-0.5, -0.5, 0.5, 0.5]
    q[0, 0] = 0.3
    assert m.q_to_ticks(q)[0] == round(2048 - 651.8986 * (0.3 - 0.1))


def test_joint_limits_applied_before_ticks(robot):
    m = sb.ServoMap(robot)
    q = np.zeros((4, 3))
    q[:, 2] = [-0.5, -0.5, 0.5, 0.5]
    q[0, 0] = 5.0  # far beyond the HAA limit 0.6
    assert m.q_to_ticks(q)[0] == round(2048 + 651.8986 * 0.6)


def test_feet_to_ticks_rejects_non_finite(robot):
    m = sb.ServoMap(robot)
    feet = robot.nominal_stance.copy()
    feet[2, 1] = np.nan
    with pytest.raises(ValueError, match='non-finite'):
        m.feet_to_ticks(feet)
    with pytest.raises(ValueError, match='shape'):
        m.feet_to_ticks(np.zeros((3, 3)))


def test_missing_calibration_is_a_clear_error(robot):
    with pytest.raises(ValueError, match='no servo calibration'):
        sb.ServoMap(dataclasses.replace(robot, servos=(ServoCalibration('LF_HAA', 1, 0.0, 1,
                                                                        650.0, 2048),)))


def test_torque_supervisor_timeout_latch_and_enable():
    s = sb.TorqueSupervisor(0.1)
    assert s.state == sb.ARMED and not s.tick(0) and s.first_latch_mono_ns is None
    s.command(0)
    assert s.tick(100 * MS)  # exactly at the timeout: still on
    before = time.monotonic_ns()
    assert not s.tick(101 * MS) and s.state == sb.LATCHED and s.reason == 'command timeout'
    # when it latched, on this host's monotonic clock (a run tells its stop's latch by it)
    first = s.first_latch_mono_ns
    assert before <= first <= time.monotonic_ns()
    s.command(102 * MS)  # commands do not clear a latch
    assert not s.tick(103 * MS)
    ok, msg = s.enable()
    assert ok and 'command timeout' in msg and s.state == sb.ARMED
    s.command(200 * MS)
    assert s.tick(250 * MS)
    s.latch('estop')
    s.latch('hardware error on id 3')
    assert s.reason == 'estop; hardware error on id 3' and s.latches == 2
    assert s.first_latch_mono_ns == first   # the first latch's time, kept


def test_a_stall_of_the_caller_is_named_in_the_latch():
    # the caller's own tick came this late: the servos went without a goal as long, so
    # torque goes off all the same, but the reason says the driver stalled, not the
    # controller; a gap shorter than the timeout is the commands' own timeout
    s = sb.TorqueSupervisor(0.1)
    s.command(0)
    assert s.tick(5 * MS, 5 * MS) and s.tick(100 * MS, 95 * MS)
    assert not s.tick(433 * MS, 333 * MS)
    assert s.reason == 'command timeout (the bus thread itself stalled 333 ms)'
    s = sb.TorqueSupervisor(0.1)
    s.command(0)
    assert not s.tick(150 * MS, 5 * MS) and s.reason == 'command timeout'
    s = sb.TorqueSupervisor(0.1)
    s.command(300 * MS)                     # a fresh command after the stall: no latch
    assert s.tick(333 * MS, 333 * MS) and s.state == sb.ACTIVE


def test_supervisor_without_auto_enable_waits():
    s = sb.TorqueSupervisor(0.1, auto_enable=False)
    s.command(0)
    assert not s.tick(1) and s.reason == 'waiting for enable'


def test_read_groups_cover_every_id_once():
    for d in range(1, 13):
        groups = sb.read_groups(list(range(1, 13)), d)
        assert sorted(sum(groups, [])) == list(range(1, 13)) and len(groups) == d
    sched = sb.ReadScheduler([1, 2, 3, 4], 2)
    assert [sched.next_group() for _ in range(3)] == [[1, 3], [2, 4], [1, 3]]


def test_bus_budget_numbers():
    b = sb.bus_budget(1_000_000, read_decimation=4)
    # Sync Write: 10 + 4 + 12 * (1 + 4) = 74 bytes = 0.74 ms at 1 Mbps.
    assert b['write_bytes'] == 74 and b['t_write_ms'] == pytest.approx(0.74)
    # Status of the 21-byte present block: 11 + 21 = 32 bytes; 3 servos per tick.
    assert b['status_bytes'] == 32 and b['servos_per_read'] == 3
    assert b['t_total_ms'] == pytest.approx(0.74 + 0.17 + 0.96 + 1.0)
    assert b['fits'] and b['full_state_rate_hz'] == pytest.approx(50.0)
    # Reading all 12 every tick at 1 Mbps does not fit with a 1 ms USB round trip ...
    assert not sb.bus_budget(1_000_000, read_decimation=1)['fits']
    # ... at 4 Mbps it does.
    assert sb.bus_budget(4_000_000, read_decimation=1)['fits']
    assert sb.bus_budget(1_000_000, 'feetech_sts', read_decimation=2)['fits']


def test_present_block_codecs_round_trip():
    for table in (sb.DYNAMIXEL_X, sb.FEETECH_STS):
        s = sb.ServoState(3000, -120.0, -0.25, 12.1, 41.0)
        out = table.decode_present(table.encode_present(s))
        assert out.position == 3000 and out.voltage == pytest.approx(12.1)
        assert out.temperature == 41.0 and out.load == pytest.approx(-0.25)
        with pytest.raises(ValueError, match='present block'):
            table.decode_present(b'\x00')


def test_watchdog_value():
    assert sb.watchdog_value(0.0) == 0
    assert sb.watchdog_value(0.1) == 5
    assert sb.watchdog_value(100.0) == 127


def test_hardware_yaml_validates_for_every_driver():
    from trampoline_quadruped.core import params
    from trampoline_quadruped.core.robot import config_path
    path = config_path('hardware.yaml')
    ports = {'imu_driver': '/dev/ttyUSB0', 'foot_switch_driver': '/dev/ttyACM0',
             'servo_bus_driver': '/dev/ttyUSB1'}
    for node, port in ports.items():
        assert params.load_params([path], node)['port'] == port
    assert params.load_params([path], 'servo_bus_driver')['command_timeout'] == 0.1
    assert params.load_params([path], 'imu_driver')['configure_device'] is True


def test_bad_driver_params_are_rejected(tmp_path):
    from trampoline_quadruped.core import params
    bad = tmp_path / 'bad.yaml'
    bad.write_text('servo_bus_driver:\n  ros__parameters: {command_timeout: 0.0}\n')
    with pytest.raises(ValueError, match='command_timeout.*below the minimum'):
        params.load_params([bad], 'servo_bus_driver')
    bad.write_text('imu_driver:\n  ros__parameters: {orientation_source: magic}\n')
    with pytest.raises(ValueError, match='orientation_source'):
        params.load_params([bad], 'imu_driver')
    bad.write_text('servo_bus_driver:\n  ros__parameters: {echo: sometimes}\n')
    with pytest.raises(ValueError, match='echo.*one of auto, on, off'):
        params.load_params([bad], 'servo_bus_driver')
    bad.write_text('foot_switch_driver:\n  ros__parameters: {freeze_timeout: 0.0}\n')
    with pytest.raises(ValueError, match='freeze_timeout.*below the minimum'):
        params.load_params([bad], 'foot_switch_driver')
    bad.write_text('foot_switch_driver:\n  ros__parameters: {freeze_timeout: 1}\n')
    with pytest.raises(ValueError, match='freeze_timeout.*floating-point'):
        params.load_params([bad], 'foot_switch_driver')


# --- Feetech status bits -------------------------------------------------------------------

@pytest.mark.parametrize('bit, name', [
    (0x01, 'voltage'), (0x02, 'angle sensor'), (0x04, 'overheat'), (0x08, 'overcurrent'),
    (0x20, 'overload')])
def test_feetech_each_status_bit_is_named_and_a_hardware_fault(bit, name):
    from trampoline_quadruped.hw import feetech
    assert feetech.error_names(bit) == [name]
    assert bit & feetech.ERROR_HARDWARE
    assert sb.FEETECH_STS.hw_error_mask & bit


def test_feetech_undefined_status_bits_are_named_but_no_fault():
    from trampoline_quadruped.hw import feetech
    assert feetech.error_names(0x10 | 0x40 | 0x80) == ['bit 4 (0x10)', 'bit 6 (0x40)',
                                                       'bit 7 (0x80)']
    assert not (0x10 | 0x40 | 0x80) & feetech.ERROR_HARDWARE
    assert feetech.error_names(0x28) == ['overcurrent', 'overload']
    assert feetech.error_names(0) == []


# --- echo of a half-duplex adapter (pure) ---------------------------------------------------

def _feetech_exchange():
    from trampoline_quadruped.hw import feetech
    req = feetech.read(3, 56, 8)
    reply = feetech.encode_status(3, 0, bytes(range(8)))
    return req, reply


@pytest.mark.parametrize('mode', ['on', 'auto'])
def test_echo_filter_removes_the_exact_echo_split_anywhere(mode):
    from trampoline_quadruped.hw.bus_client import EchoFilter
    req, reply = _feetech_exchange()
    stream = req + reply
    for cut in range(len(stream) + 1):
        f = EchoFilter(mode)
        assert f.expect(req, 0.0)
        out = f.feed(stream[:cut], 0.001) + f.feed(stream[cut:], 0.002)
        assert out == reply, cut
        assert f.echoes == 1 and f.echo_missing == 0 and f.detected is True


def test_echo_filter_passes_late_answers_before_the_echo_and_finds_later_echoes():
    from trampoline_quadruped.hw import feetech
    from trampoline_quadruped.hw.bus_client import EchoFilter
    req, reply = _feetech_exchange()
    late = feetech.encode_status(7, 0, b'\x01\x02')
    sync = feetech.sync_write(42, 2, {1: b'\x00\x08'})
    f = EchoFilter('on')
    f.expect(sync, 0.0)
    f.expect(req, 0.0)
    # a late answer, then both echoes, then the reply: only the two answers come out
    assert f.feed(late + sync + req + reply, 0.001) == late + reply
    # the Sync Write echo got lost on the wire: found the Read echo, counted one missing
    f.expect(sync, 0.01)
    f.expect(req, 0.01)
    assert f.feed(req + reply, 0.011) == reply
    assert f.echoes == 3 and f.echo_missing == 1


def test_echo_filter_off_passes_everything_and_on_counts_missing_echoes():
    from trampoline_quadruped.hw.bus_client import ECHO_TIMEOUT_S, EchoFilter
    req, reply = _feetech_exchange()
    off = EchoFilter('off')
    assert not off.expect(req, 0.0) and off.feed(req + reply, 0.0) == req + reply
    on = EchoFilter('on')
    on.expect(req, 0.0)
    # No echo comes (wrong setting): the reply still passes, all but a tail that could
    # start an echo, which the client gives up while it waits for answers.
    out = on.feed(reply, 0.001)
    assert reply.startswith(out)
    out += on.release(0.002 + on.hold_s)
    assert out == reply and on.echo_missing == 0
    assert on.feed(b'', ECHO_TIMEOUT_S + 0.01) == b''   # judged when bytes arrive
    assert on.echo_missing == 1 and on.detected is True
    with pytest.raises(ValueError, match='echo must be one of'):
        EchoFilter('maybe')


def test_echo_filter_late_reader_finds_the_echo_in_its_buffer():
    from trampoline_quadruped.hw.bus_client import ECHO_TIMEOUT_S, EchoFilter
    req, reply = _feetech_exchange()
    for mode in ('on', 'auto'):
        f = EchoFilter(mode)
        f.expect(req, 0.0)
        # The reader thread was held up (GIL, GC) far beyond the echo timeout: the echo
        # is in the buffer it reads now, so it is removed, not counted missing.
        assert f.feed(req + reply, 10 * ECHO_TIMEOUT_S) == reply
        assert f.echoes == 1 and f.echo_missing == 0 and f.detected is True


def test_echo_filter_auto_learns_no_echo_only_from_answers_without_echo():
    from trampoline_quadruped.hw.bus_client import ECHO_MISSES_TO_OFF, ECHO_TIMEOUT_S, \
        EchoFilter
    req, reply = _feetech_exchange()
    step = ECHO_TIMEOUT_S + 0.01
    silent = EchoFilter('auto')
    for k in range(2 * ECHO_MISSES_TO_OFF):     # writes into silence: no evidence
        silent.expect(req, k * step)
        silent.feed(b'', k * step + 0.001)
    assert silent.echo_missing >= ECHO_MISSES_TO_OFF and silent.detected is None
    f = EchoFilter('auto')
    t = 0.0
    for _ in range(ECHO_MISSES_TO_OFF + 1):     # answers, never an echo
        assert f.expect(req, t)
        out = f.feed(reply, t + 0.001)
        out += f.release(t + 0.002 + f.hold_s)
        assert out == reply
        t += step
    assert f.detected is False and not f.expect(req, t)     # no echo here: stop expecting
    assert f.feed(req + reply, t) == req + reply            # (as 'off' would)
    f.reset()                                               # reconnect: maybe echo now
    assert f.detected is None and f.expect(req, t)
    assert f.feed(req + reply, t + 0.001) == reply and f.detected is True


def test_echo_filter_never_raises_on_random_streams():
    import random
    from trampoline_quadruped.hw.bus_client import EchoFilter
    rng = random.Random(12)
    req, reply = _feetech_exchange()
    for mode in ('on', 'auto', 'off'):
        f = EchoFilter(mode)
        t = 0.0
        for _ in range(300):
            t += rng.random() * 0.03
            if rng.random() < 0.3:
                f.expect(req, t)
            junk = bytes(rng.randrange(256) for _ in range(rng.randrange(20)))
            pick = rng.choice([junk, req, reply, req[:3], b'\xff\xff'])
            assert isinstance(f.feed(pick, t), bytes)
            assert isinstance(f.release(t), bytes)


# --- echo against the simulated bus on a pty ------------------------------------------------

@pytest.fixture(params=[True, False], ids=['echoing-adapter', 'plain-adapter'])
def sts_bus(request):
    from trampoline_quadruped.hw.simulators import ServoBusSimulator
    sim = ServoBusSimulator(protocol='feetech_sts', ids=(1, 2, 3)).start()
    sim.echo = request.param
    yield sim
    sim.close()


def _client(sim, echo):
    from trampoline_quadruped.hw.bus_client import ServoBusClient
    bus = ServoBusClient(sim.path, 1000000, 'feetech_sts', echo=echo).start()
    assert bus.wait_connected(3.0)
    return bus


def _exercise(bus):
    """Read, write and Sync Read as the driver does; what came back (None = no answer)."""
    t = bus.table
    read = bus.read(2, t.present_addr, t.present_size, 0.1)
    write = bus.write(2, t.torque_addr, b'\x00', 0.1)
    sync = bus.sync_read(t.present_addr, t.present_size, [1, 2, 3], 0.1)
    return read, write, sync


@pytest.mark.parametrize('echo', ['on', 'auto'])
def test_echo_on_and_auto_read_write_sync_read(sts_bus, echo):
    from trampoline_quadruped.hw.bus_client import ECHO_TIMEOUT_S
    bus = _client(sts_bus, echo)
    try:
        for k in range(10):
            if k == 5:
                time.sleep(2 * ECHO_TIMEOUT_S)     # missing echoes are overdue from here
            read, write, sync = _exercise(bus)
            assert read is not None and read[0] == 0 and len(read[1]) == 8
            assert bus.table.decode_present(read[1]).position == 2048
            assert write == 0                      # status error byte of a clean servo
            assert sorted(sync) == [1, 2, 3] and all(p.error == 0 for p in sync.values())
        assert bus.late_packets == 0
        if sts_bus.echo:
            assert sts_bus.echoed_bytes > 0 and bus.echo.echoes >= 15
            assert bus.echo.detected is True and bus.echo.echo_missing == 0
        else:
            assert bus.echo.echoes == 0 and bus.echo.echo_missing >= 3
            assert bus.echo.detected is (echo == 'on')   # auto found out: no echo
    finally:
        bus.close()


def test_feetech_echoes_parse_as_statuses_so_off_sees_them(sts_bus):
    from trampoline_quadruped.hw import feetech
    # Why the echo must go: instruction and status packets look alike.
    p = feetech.Parser()
    (read_echo,) = p.feed(feetech.read(2, 56, 8))
    (write_echo,) = p.feed(feetech.write(2, 40, b'\x00'))
    assert (read_echo.servo_id, read_echo.error, len(read_echo.params)) == (2, 0x02, 2)
    assert write_echo.error == 0x03 and write_echo.error & sb.FEETECH_STS.hw_error_mask
    assert feetech.error_names(write_echo.error) == ['voltage', 'angle sensor']
    # On the bus with echo off: each echo reaches the parser as one more "status".
    bus = _client(sts_bus, 'off')
    try:
        _exercise(bus)
        answers = 1 + 1 + 3                    # read, write, Sync Read of three
        assert bus.parser.packets == answers + (3 if sts_bus.echo else 0)
        assert bus.echo.echoes == 0 and bus.echo.detected is False
    finally:
        bus.close()


@pytest.mark.parametrize('bit, name', [
    (0x01, 'voltage'), (0x02, 'angle sensor'), (0x04, 'overheat'), (0x08, 'overcurrent'),
    (0x20, 'overload')])
def test_each_feetech_error_bit_decoded_from_the_bus(bit, name):
    from trampoline_quadruped.hw import feetech
    from trampoline_quadruped.hw.simulators import ServoBusSimulator
    sim = ServoBusSimulator(protocol='feetech_sts', ids=(1, 2, 3)).start()
    sim.echo = True
    bus = _client(sim, 'auto')
    try:
        sim.fault(3, bit)
        t = bus.table
        got = bus.sync_read(t.present_addr, t.present_size, [1, 2, 3], 0.1)
        assert sorted(got) == [1, 2, 3]
        assert got[3].error == bit and got[1].error == got[2].error == 0
        assert got[3].error & t.hw_error_mask
        assert feetech.error_names(got[3].error) == [name]
    finally:
        bus.close()
        sim.close()


def test_q_to_ticks_is_the_array_formula_rounded_half_to_even():
    m = sb.ServoMap(load_robot_config())
    rng = np.random.default_rng(1)
    qs = [rng.uniform(-4.0, 4.0, (4, 3)) for _ in range(500)]
    # exact halves: rint and round() both go to the even tick
    qs.append((m.zero + (np.arange(12) + 0.5) / (m.direction * m.tpr)).reshape(4, 3))
    for q in qs:
        qc = np.clip(q.reshape(-1), m.q_low, m.q_high)
        ref = np.clip(np.rint(m.center + m.direction * m.tpr * (qc - m.zero)), 0,
                      m.table.max_ticks).astype(np.int64)
        np.testing.assert_array_equal(m.q_to_ticks(q), ref)


def test_joint_states_are_ticks_to_q_and_rate_of_the_servos_read():
    m = sb.ServoMap(load_robot_config())
    rng = np.random.default_rng(2)
    present = rng.integers(1000, 3000, 12).astype(float)
    present[[3, 7]] = np.nan                               # not read yet
    vel, eff = rng.normal(0, 300, 12), rng.normal(0, 1, 12)
    known, q, qd, effort = m.joint_states(present.tolist(), vel.tolist(), eff.tolist())
    ok = ~np.isnan(present)
    assert known == tuple(ok)
    np.testing.assert_array_equal(q, m.ticks_to_q(np.nan_to_num(present)).reshape(-1)[ok])
    np.testing.assert_array_equal(qd, m.ticks_per_s_to_rad(vel)[ok])
    np.testing.assert_array_equal(effort, (eff * m.direction)[ok])
