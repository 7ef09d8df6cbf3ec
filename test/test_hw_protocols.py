"""Pure tests of the hardware codecs: published vectors, garbage, splits, corruption."""
import struct

from hypothesis import given, settings, strategies as st
import numpy as np
import pytest

from trampoline_quadruped.core.attitude import quat_to_rpy, rpy_to_quat
from trampoline_quadruped.hw import dynamixel as dxl
from trampoline_quadruped.hw import feetech
from trampoline_quadruped.hw import foot_switch_protocol as fsp
from trampoline_quadruped.hw import witmotion as wit

H = bytes.fromhex

# ROBOTIS e-manual, Protocol 2.0 examples (instruction and status packets).
DXL_VECTORS = [
    ('ping id 1', dxl.ping(1), H('FF FF FD 00 01 03 00 01 19 4E')),
    ('read id 1 present position', dxl.read(1, 132, 4),
     H('FF FF FD 00 01 07 00 02 84 00 04 00 1D 15')),
    ('write id 1 goal 512', dxl.write(1, 116, struct.pack('<i', 512)),
     H('FF FF FD 00 01 09 00 03 74 00 00 02 00 00 CA 89')),
    ('sync read ids 1, 2', dxl.sync_read(132, 4, [1, 2]),
     H('FF FF FD 00 FE 09 00 82 84 00 04 00 01 02 CE FA')),
    ('sync write 150, 170',
     dxl.sync_write(116, 4, {1: struct.pack('<i', 150), 2: struct.pack('<i', 170)}),
     H('FF FF FD 00 FE 11 00 83 74 00 04 00 01 96 00 00 00 02 AA 00 00 00 82 87')),
    ('status present position 166', dxl.encode_status(1, 0, struct.pack('<i', 166)),
     H('FF FF FD 00 01 08 00 55 00 A6 00 00 00 8C C0')),
    ('reboot id 1', dxl.reboot(1), H('FF FF FD 00 01 03 00 08 2F 4E')),
]


@pytest.mark.parametrize('name,built,expected', DXL_VECTORS, ids=[v[0] for v in DXL_VECTORS])
def test_dynamixel_emanual_vectors(name, built, expected):
    assert built == expected
    assert dxl.crc16(expected[:-2]) == expected[-2] | (expected[-1] << 8)


def test_crc16_read_example_value():
    # e-manual CRC example: FF FF FD 00 01 07 00 02 84 00 04 00 -> CRC 0x151D (1D 15 LE).
    assert dxl.crc16(H('FF FF FD 00 01 07 00 02 84 00 04 00')) == 0x151D
    assert dxl.crc16(b'') == 0


def test_dynamixel_parses_every_vector_split_at_every_byte():
    for _, _, raw in DXL_VECTORS:
        for cut in range(len(raw) + 1):
            p = dxl.Parser()
            out = p.feed(raw[:cut]) + p.feed(raw[cut:])
            assert len(out) == 1 and p.bad_crc == 0, (raw.hex(), cut)


def test_dynamixel_status_fields():
    pkt, = dxl.Parser().feed(H('FF FF FD 00 01 08 00 55 00 A6 00 00 00 8C C0'))
    assert pkt.is_status and pkt.servo_id == 1 and pkt.error == 0
    assert struct.unpack('<i', pkt.params)[0] == 166


def test_dynamixel_byte_stuffing_round_trip():
    params = H('FF FF FD 00 FF FF FD FD 11')
    raw = dxl.write(3, 0x1234, params)
    body = raw[7:-2]
    assert body.count(H('FF FF FD FD')) == 2  # each FF FF FD got an extra FD
    assert raw[5] | (raw[6] << 8) == len(body) + 2  # LEN counts the stuffed bytes
    assert dxl.unstuff(dxl.stuff(b'\x03' + params)) == b'\x03' + params
    pkt, = dxl.Parser().feed(raw)
    assert pkt.params == struct.pack('<H', 0x1234) + params


@given(st.one_of(st.binary(max_size=64),
                 st.lists(st.sampled_from([0xFF, 0xFD, 0x00]), max_size=40).map(bytes)))
def test_stuffing_inverse_property(data):
    s = dxl.stuff(data)
    assert dxl.unstuff(s) == data
    assert H('FF FF FD 00') not in s


def _stuff_by_byte(payload: bytes) -> bytes:
    out = bytearray()
    for b in payload:
        out.append(b)
        if b == 0xFD and out[-3:-1] == b'\xff\xff':
            out.append(0xFD)
    return bytes(out)


@given(st.lists(st.sampled_from([0xFF, 0xFD, 0x00]), max_size=40).map(bytes))
def test_stuffing_without_a_run_passes_bytes_through_else_stuffs_each(data):
    # stuff/unstuff return the bytes as they are when there is no run (the 200 Hz case):
    # the same bytes as the byte loop, whether or not a run is there
    assert dxl.stuff(data) == _stuff_by_byte(data)
    assert dxl.unstuff(_stuff_by_byte(data)) == data
    if H('FF FF FD') not in data:
        assert dxl.stuff(data) == data


def test_dynamixel_garbage_prefix_and_resync():
    raw = DXL_VECTORS[1][2]
    p = dxl.Parser()
    out = p.feed(H('00 FF 13 FF FF FD FF FF') + raw + H('FF FF FD 00 01 FF FF') + raw)
    assert [q.params for q in out] == [H('84 00 04 00')] * 2
    assert p.resyncs >= 1


def test_dynamixel_flipped_crc_and_every_flipped_byte_rejected():
    raw = DXL_VECTORS[1][2]
    for i in range(len(raw)):
        bad = bytearray(raw)
        bad[i] ^= 0x01
        p = dxl.Parser()
        # A corrupted LEN may make the parser wait for up to 1 kB; the good copies after
        # it are all recovered once the bytes are there, the corrupted one never.
        out = p.feed(bytes(bad) + raw * 25)
        assert out == dxl.Parser().feed(raw) * 25, i
    p = dxl.Parser()
    assert p.feed(raw[:-1] + bytes([raw[-1] ^ 0xFF])) == [] and p.bad_crc == 1


def test_dynamixel_truncation_waits_then_recovers():
    raw = DXL_VECTORS[3][2]
    p = dxl.Parser()
    for n in range(len(raw)):
        assert p.feed(raw[:n]) == [] or n == 0
        p.reset()
    assert p.feed(raw[:9]) == []
    assert len(p.feed(raw)) == 1  # the truncated start is skipped as garbage (CRC fails)


FEETECH_PING = H('FF FF 01 02 01 FB')  # Feetech manual: ping id 1, checksum ~(1+2+1)


def test_feetech_vectors_and_split():
    assert feetech.ping(1) == FEETECH_PING
    raw = feetech.read(1, 56, 2)
    assert raw == H('FF FF 01 04 02 38 02 BE')
    for cut in range(len(raw) + 1):
        p = feetech.Parser()
        assert len(p.feed(raw[:cut]) + p.feed(raw[cut:])) == 1
    p = feetech.Parser()
    assert p.feed(raw[:-1] + b'\x00') == [] and p.bad_crc == 1
    assert len(p.feed(b'\x13\xff' + raw)) == 1


def test_feetech_sign_magnitude():
    for v in (-4000, -1, 0, 1, 4000):
        assert feetech.sign_magnitude(feetech.to_sign_magnitude(v, 15), 15) == v


def test_witmotion_frames_decode_to_si():
    acc = wit.encode_frame(wit.ACC, [0, 0, 2048, 2512])  # 2048/32768*16 g = 1 g
    gyro = wit.encode_frame(wit.GYRO, [0, 16384, 0, 0])  # 1000 deg/s
    f_acc, f_gyro = wit.Parser().feed(acc + gyro)
    np.testing.assert_allclose(wit.frame_accel(f_acc), [0, 0, wit.G])
    np.testing.assert_allclose(wit.frame_gyro(f_gyro), [0, np.radians(1000.0), 0])
    assert acc[-1] == sum(acc[:10]) & 0xFF


def test_witmotion_published_example_checksum():
    # A level sensor at rest (datasheet layout): 55 51 00 00 00 00 00 08 00 00 SUM
    frame = H('55 51 00 00 00 00 00 08 00 00')
    assert wit.Parser().feed(frame + bytes([sum(frame) & 0xFF]))[0].values == (0, 0, 2048, 0)


def _burst(q=(0.0, 0.0, 0.0, 1.0)):
    x, y, z, w = q
    return (wit.encode_frame(wit.ACC, [0, 0, 2048, 0])
            + wit.encode_frame(wit.GYRO, [0, 0, 0, 0])
            + wit.encode_frame(wit.ANGLE, [0, 0, 0, 0])
            + wit.encode_frame(wit.QUAT, [w * 32767, x * 32767, y * 32767, z * 32767]))


def test_witmotion_burst_split_at_every_byte_gives_one_sample():
    raw = _burst()
    for cut in range(len(raw) + 1):
        p, a = wit.Parser(), wit.BurstAssembler()
        samples = [a.add(f, 5) for f in p.feed(raw[:cut]) + p.feed(raw[cut:])]
        assert len([s for s in samples if s is not None]) == 1


def test_witmotion_a_lost_acceleration_frame_costs_one_sample_not_the_pairing():
    bursts = []
    for k in range(5):
        b = (wit.encode_frame(wit.ACC, [k, 0, 2048, 2500])
             + wit.encode_frame(wit.GYRO, [k, 0, 0, 500])
             + wit.encode_frame(wit.QUAT, [32767, 0, 0, 0]))
        bursts.append(b if k != 1 else b[11:])        # burst 1 lost its 0x51 frame
    p, a = wit.Parser(), wit.BurstAssembler()
    out = [a.add(f, i) for i, f in enumerate(p.feed(b''.join(bursts)))]
    samples = [s for s in out if s is not None]
    assert len(samples) == 4 and a.incomplete == 1
    # Each sample's acceleration and rate come from the same burst.
    for s in samples:
        assert s.accel[0] / (16 * wit.G) * 32768 == pytest.approx(
            np.degrees(s.gyro[0]) / 2000 * 32768, abs=0.01)


def test_witmotion_bad_checksum_counted_and_garbage_skipped():
    raw = _burst()
    bad = bytearray(raw)
    bad[10] ^= 0xFF
    p = wit.Parser()
    frames = p.feed(b'\x55\x55\x00garbage' + bytes(bad) + raw)
    assert p.bad_checksum >= 1 and p.resyncs >= 1
    assert [f.kind for f in frames][-4:] == [wit.ACC, wit.GYRO, wit.ANGLE, wit.QUAT]


def _crafted(frame: bytes, changes) -> bytes:
    """``frame`` with bytes changed by ``{index: delta}``: the 8-bit sum must still match."""
    out = bytearray(frame)
    for i, d in changes.items():
        out[i] = (out[i] + d) & 0xFF
    assert sum(out[:10]) & 0xFF == out[10], 'the crafted frame must pass the checksum'
    return bytes(out)


LEVEL = np.array([0.0, 0.0, 0.0, 1.0])


def _samples(raw: bytes, a=None):
    p = wit.Parser()
    a = a or wit.BurstAssembler()
    out = [s for s in (a.add(f, i) for i, f in enumerate(p.feed(raw))) if s is not None]
    assert p.bad_checksum == 0
    return out, a


def test_witmotion_corrupt_quaternion_with_matching_sum_is_rejected_by_its_norm():
    raw = _burst()
    # x high byte +0x20 (x = 0.25), w high byte -0x20 (w = 0.75): the sum is unchanged.
    # Normalised that is 37 deg from the level attitude sent.
    quat = _crafted(raw[33:], {5: +0x20, 3: -0x20})
    f = wit.Parser().feed(quat)[0]
    assert abs(np.linalg.norm(wit.frame_quat_raw(f)) - 1.0) > 0.2
    assert np.degrees(wit.quat_angle(wit.frame_quat(f), LEVEL)) > 30.0
    samples, a = _samples(raw + raw[:33] + quat + raw)
    assert len(samples) == 2 and a.rejected_norm == 1 and a.rejected_angles == 0
    for s in samples:
        np.testing.assert_allclose(s.quat, LEVEL, atol=1e-4)
    assert a.stats()['rejected_quat_norm'] == 1


def test_witmotion_corrupt_quaternion_with_a_plausible_norm_is_rejected_by_the_angles():
    raw = _burst()
    # x high byte +0x10 (x = 0.125), sum byte +0x10: norm 1.008 (passes the norm check),
    # 14 deg from the level attitude; the 0x53 frame of the burst says level.
    quat = _crafted(raw[33:], {5: +0x10, 10: +0x10})
    f = wit.Parser().feed(quat)[0]
    assert abs(np.linalg.norm(wit.frame_quat_raw(f)) - 1.0) < wit.QUAT_NORM_TOL
    assert np.degrees(wit.quat_angle(wit.frame_quat(f), LEVEL)) > 10.0
    samples, a = _samples(raw + raw[:33] + quat + raw)
    assert len(samples) == 2 and a.rejected_angles == 1 and a.rejected_norm == 0
    assert a.compared == 3
    for s in samples:
        np.testing.assert_allclose(s.quat, LEVEL, atol=1e-4)
    # Once the stream has carried 0x53 frames, a burst that lost its 0x53 frame cannot be
    # checked: it is dropped as incomplete, not published unchecked.
    no_angles = raw[:22] + quat
    samples, a = _samples(raw + no_angles + raw)
    assert len(samples) == 2 and a.incomplete == 1
    for s in samples:
        np.testing.assert_allclose(s.quat, LEVEL, atol=1e-4)


def test_witmotion_device_without_angle_frames_gets_the_norm_check_only():
    raw = _burst()
    no_angles = raw[:22] + raw[33:]
    bad = raw[:22] + _crafted(raw[33:], {5: +0x20, 3: -0x20})
    samples, a = _samples(no_angles + bad + no_angles)
    assert len(samples) == 2 and a.rejected_norm == 1 and a.incomplete == 0
    assert a.compared == 0
    # ... and reset() (a reconnect) forgets that a device sent 0x53 frames.
    a = wit.BurstAssembler()
    assert len(_samples(raw + no_angles, a)[0]) == 1
    a.reset()
    assert len(_samples(no_angles, a)[0]) == 1


@pytest.mark.parametrize('rpy_deg', [(0, 0, 0), (5, -20, 170), (-179, 30, -90), (10, 89.9, 45),
                                     (0, -89.99, 0), (179.99, 0, 179.99)])
def test_witmotion_clean_frames_pass_the_quaternion_checks(rpy_deg):
    from trampoline_quadruped.hw.simulators import ImuSimulator
    sim = ImuSimulator()                      # not started: only its burst encoder
    q = np.asarray(rpy_to_quat(*np.radians(rpy_deg)))
    sim.quat = q if q[3] >= 0 else -q
    raw = sim.burst()
    f = wit.Parser().feed(raw)[-1]
    # what fixes the norm threshold: a clean frame is off by int16 rounding only
    assert abs(np.linalg.norm(wit.frame_quat_raw(f)) - 1.0) < 2e-4
    samples, a = _samples(raw * 3)
    assert len(samples) == 3 and a.rejected_norm == a.rejected_angles == 0 and a.compared == 3
    assert np.degrees(wit.quat_angle(samples[0].quat, sim.quat)) < 0.01


@pytest.mark.parametrize('rate', [0.01, 0.1])
def test_witmotion_corrupted_stream_never_gives_a_wrong_attitude(rate):
    from trampoline_quadruped.hw.simulators import ImuSimulator
    sim = ImuSimulator()
    sim.quat = np.asarray(rpy_to_quat(0.1, -0.3, 1.0))
    sim.corrupt_rate = rate
    p, a = wit.Parser(), wit.BurstAssembler()
    errors = []
    for i in range(10000):  # seed 0: at 10 % a 32 deg error passes the sum (burst 7694)
        for f in p.feed(sim.corrupt(sim.burst())):
            s = a.add(f, i)
            if s is not None:
                errors.append(np.degrees(wit.quat_angle(s.quat, sim.quat)))
    assert len(errors) > (5000 if rate < 0.05 else 200)
    assert max(errors) < np.degrees(wit.ANGLE_TOL_RAD), a.stats()
    if rate > 0.05:
        assert a.rejected_norm + a.rejected_angles > 0


def test_witmotion_assembler_rejects_bad_tolerances():
    with pytest.raises(ValueError, match='quat_norm_tol'):
        wit.BurstAssembler(quat_norm_tol=0.0)
    with pytest.raises(ValueError, match='angle_tol_rad'):
        wit.BurstAssembler(angle_tol_rad=-1.0)


def test_witmotion_mounting_rotation_rep103():
    # Sensor mounted yawed +90 deg: its x axis points along base y (left).
    m = wit.Mounting(0.0, 0.0, np.pi / 2)
    # The body pitches nose down by 0.2 rad: a rotation about base +y, which is the
    # sensor's +x axis for this mounting (sensor y points to base -x).
    q_body = rpy_to_quat(0.0, 0.2, 0.0)
    q_sensor = wit.quat_mul(q_body, m.q)
    gyro_sensor = np.array([0.5, 0.0, 0.0])  # body pitching at +0.5 rad/s about +y
    s = wit.ImuSample(np.array([0.0, 0.0, wit.G]), gyro_sensor, q_sensor, 0)
    out = m.apply(s)
    np.testing.assert_allclose(out.gyro, [0.0, 0.5, 0.0], atol=1e-12)
    np.testing.assert_allclose(quat_to_rpy(out.quat), [0.0, 0.2, 0.0], atol=1e-9)
    # Gravity (reaction, +z up) stays +z; a forward acceleration along base x is sensor -y.
    s2 = wit.ImuSample(np.array([0.0, -1.0, wit.G]), np.zeros(3), m.q, 0)
    np.testing.assert_allclose(m.apply(s2).accel, [1.0, 0.0, wit.G], atol=1e-12)
    np.testing.assert_allclose(m.apply(s2).quat, [0.0, 0.0, 0.0, 1.0], atol=1e-12)


def test_witmotion_default_mounting_gives_what_the_rotation_would():
    # The default (no rotation) takes a shortcut; it must agree with the general path.
    fast = wit.Mounting()
    general = wit.Mounting()
    general.identity = False
    assert fast.identity
    rng = np.random.default_rng(3)
    for _ in range(200):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)                        # either sign of w
        s = wit.ImuSample(rng.normal(size=3), rng.normal(size=3), q, 7, 21.5)
        a, b = fast.apply(s), general.apply(s)
        np.testing.assert_allclose(a.quat, b.quat, rtol=0, atol=1e-15)
        assert a.quat[3] >= 0
        np.testing.assert_array_equal(a.accel, b.accel)
        np.testing.assert_array_equal(a.gyro, b.gyro)
        assert (a.stamp_ns, a.temperature) == (7, 21.5)


def test_witmotion_frame_decoders_equal_the_array_formulas():
    for values in ((0, 0, 0, 0), (32767, -32768, 1234, 2500), (-1, 1, -7, 0)):
        f = wit.Frame(wit.ACC, values)
        raw = np.array(values[:3], dtype=float)
        np.testing.assert_array_equal(wit.frame_accel(f), raw / 32768.0 * 16.0 * wit.G)
        np.testing.assert_array_equal(wit.frame_gyro(f), np.radians(raw / 32768.0 * 2000.0))
        np.testing.assert_array_equal(wit.frame_angles(f), np.radians(raw / 32768.0 * 180.0))


def test_witmotion_config_commands():
    cmds = wit.configure_commands(200.0, 921600)
    assert cmds[0] == H('FF AA 69 88 B5')
    # output content: acc, gyro, angles (to check the quaternion against), quaternion
    assert cmds[1] == H('FF AA 02 0E 02')
    assert wit.configure_commands(orientation='angles')[1] == H('FF AA 02 0E 00')
    assert H('FF AA 03 0B 00') in cmds and H('FF AA 04 09 00') in cmds
    assert cmds[-1] == H('FF AA 00 00 00')
    with pytest.raises(ValueError, match='unsupported rate'):
        wit.configure_commands(300.0)


def test_crc8_test_vector_and_frame():
    assert fsp.crc8(b'123456789') == 0xF4  # CRC-8/SMBUS check value
    frame = fsp.encode(7, [True, False, True, False])
    assert frame[:2] == H('A5 5A') and frame[2] == 7 and frame[3] == 0b0101
    assert frame[4] == fsp.crc8(frame[2:4])


def test_foot_switch_parser_split_garbage_crc_and_seq_gaps():
    frames = b''.join(fsp.encode(s, s & 0x0F) for s in (250, 251, 252, 0, 1))
    for cut in range(len(frames) + 1):
        p = fsp.Parser()
        assert len(p.feed(frames[:cut]) + p.feed(frames[cut:])) == 5
    p = fsp.Parser()
    out = p.feed(b'\xa5\xa5\x00' + frames)
    assert [f.seq for f in out] == [250, 251, 252, 0, 1]
    assert p.lost_frames == 3 and p.seq_jumps == 1  # 253, 254, 255 missing
    bad = bytearray(fsp.encode(3, 1))
    bad[3] |= 0x10  # a reserved bit set: rejected
    bad[4] = fsp.crc8(bytes(bad[2:4]))
    assert p.feed(bytes(bad)) == [] and p.bad_crc == 1


def _frames(seqs, bits=0b0011):
    return b''.join(fsp.encode(q, bits) for q in seqs)


def test_foot_switch_counter_advance_repeats_and_jumps():
    p = fsp.Parser()
    out = p.feed(_frames([5, 6, 6, 6, 7, 10]))
    assert [f.seq for f in out] == [5, 6, 6, 6, 7, 10]
    assert [f.advance for f in out] == [None, 1, 0, 0, 1, 3]
    assert [f.repeated for f in out] == [False, False, True, True, False, False]
    assert p.repeated_frames == 2 and p.lost_frames == 2 and p.seq_jumps == 1
    assert p.last_seq == 10 and p.frames == 6
    stats = p.stats()
    assert stats['repeated_frames'] == 2 and stats['seq_jumps'] == 1
    # A frozen board: the very same 5 bytes again and again.
    frozen = fsp.encode(11, 0b1000)
    out = p.feed(frozen * 50)
    assert [f.advance for f in out] == [1] + [0] * 49
    assert p.repeated_frames == 51 and p.lost_frames == 2  # repeats are not lost frames
    p.reset()
    assert p.last_seq is None and p.feed(frozen)[0].advance is None


@pytest.mark.parametrize('seqs, advances, lost', [
    ([254, 255, 0, 1], [None, 1, 1, 1], 0),        # wraps without a gap
    ([255, 2], [None, 3], 2),                      # 0 and 1 lost across the wrap
    ([0, 240], [None, 240], 239),                  # the longest jump that is a jump
    ([0, 241], [None, 0], 0),                      # 15 behind: a replay, not 240 lost
    ([200, 200], [None, 0], 0),                    # repeat at any value
    ([1, 2, 3, 1, 2, 3, 1, 4], [None, 1, 1, 0, 0, 0, 0, 1], 0),  # a ring of 3 replayed
    ([254, 255, 0, 254, 255, 0, 1], [None, 1, 1, 0, 0, 0, 1], 0),  # ... across the wrap
])
def test_foot_switch_counter_wraparound(seqs, advances, lost):
    p = fsp.Parser()
    assert [f.advance for f in p.feed(_frames(seqs))] == advances
    assert p.lost_frames == lost


def test_foot_switch_every_corrupted_byte_is_rejected_never_raises():
    good = [fsp.encode(q, q & 0x0F) for q in (1, 2, 3, 4)]
    stream = b''.join(good)
    originals = {(q, q & 0x0F) for q in (1, 2, 3, 4)}
    for i in range(2 * fsp.FRAME_LEN):                  # every byte of frames 1 and 2
        for v in range(256):
            if v == stream[i]:
                continue
            bad = bytearray(stream)
            bad[i] = v
            p = fsp.Parser()
            out = p.feed(bytes(bad))
            got = [(f.seq, f.bits) for f in out]
            # CRC-8 catches every single-byte error: the hit frame never comes out, and
            # nothing that was not sent does; frames 3 and 4 always do.
            hit = i // fsp.FRAME_LEN + 1
            assert (hit, hit & 0x0F) not in got, (i, v)
            assert set(got) <= originals and got[-2:] == [(3, 3), (4, 4)], (i, v)
            assert p.bad_crc + p.dropped_bytes > 0


def test_debounce_is_time_based():
    d = fsp.Debouncer(0.005)
    ms = 1_000_000
    assert not d.update([1, 0, 0, 0], 0)
    assert not d.update([1, 0, 0, 0], 4 * ms)
    assert d.update([1, 0, 0, 0], 5 * ms) and d.state[0]
    # Chatter shorter than the debounce never changes the state.
    for k in range(20):
        d.update([k % 2 == 0, 0, 0, 0], (10 + k) * ms)
    assert d.state[0] and d.changes == 1
    assert fsp.Debouncer(0.0).update([0, 1, 0, 0], 0)
    with pytest.raises(ValueError, match='debounce'):
        fsp.Debouncer(float('nan'))


def _debounce_reference(readings, debounce_ns):
    """Apply the debounce rule switch by switch: [(state, changed) per reading], flips."""
    state, since, out, flips = [False] * 4, [None] * 4, [], 0
    for raw, t in readings:
        changed = False
        for i in range(4):
            if raw[i] == state[i]:
                since[i] = None
                continue
            since[i] = t if since[i] is None else since[i]
            if t - since[i] >= debounce_ns:
                state[i], since[i], changed = raw[i], None, True
                flips += 1
        out.append((tuple(state), changed))
    return out, flips


@settings(max_examples=150, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 15), st.integers(0, 4)), max_size=120),
       st.sampled_from([0.0, 0.001, 0.003, 0.005]), st.booleans())
def test_debounce_matches_the_rule_switch_by_switch(readings, debounce, as_mask):
    # readings as frames carry them (a bit mask) or as 4 values, at 0-4 ms steps
    t, timed = 0, []
    for bits, step in readings:
        t += step * 1_000_000
        timed.append(([bool((bits >> i) & 1) for i in range(4)], t))
    d = fsp.Debouncer(debounce)
    got = []
    for (raw, t), (bits, _) in zip(timed, readings):
        changed = d.update(bits if as_mask else raw, t)
        got.append((tuple(bool(v) for v in d.state), changed))
    want, flips = _debounce_reference(timed, d.debounce_ns)
    assert got == want and d.changes == flips
    for bad in ([True, False], [[1, 0], [0, 1]], [1, 0, 0, 0, 1], True, 16, -1):
        with pytest.raises(ValueError, match='switch'):
            d.update(bad, t)
    with pytest.raises(ValueError):
        d.state[0] = True                       # read-only: only update() changes it


PARSERS = [dxl.Parser, feetech.Parser, wit.Parser, fsp.Parser]


@pytest.mark.parametrize('make', PARSERS, ids=['dynamixel', 'feetech', 'witmotion', 'feet'])
@settings(max_examples=150, deadline=None)
@given(chunks=st.lists(st.binary(max_size=80), max_size=12))
def test_parsers_never_raise_on_random_streams(make, chunks):
    p = make()
    for c in chunks:
        assert isinstance(p.feed(c), list)


VALID = {
    'dynamixel': (dxl.Parser, DXL_VECTORS[4][2]),
    'feetech': (feetech.Parser, feetech.sync_write(42, 2, {1: b'\x00\x08', 2: b'\x10\x08'})),
    'witmotion': (wit.Parser, _burst()),
    'feet': (fsp.Parser, fsp.encode(9, 0b1010)),
}


@pytest.mark.parametrize('name', sorted(VALID))
@settings(max_examples=100, deadline=None)
@given(garbage=st.binary(max_size=60), split=st.integers(0, 200))
def test_parsers_resync_after_random_garbage(name, garbage, split):
    make, raw = VALID[name]
    ref = make().feed(raw)
    p = make()
    # Garbage, then three copies of a valid packet: at least the last two must come out
    # (the first may be swallowed by a garbage "header" with a long length).
    stream = garbage + raw * 3
    k = split % (len(stream) + 1)
    out = p.feed(stream[:k]) + p.feed(stream[k:])
    assert out[-len(ref) * 2:] == ref * 2


@pytest.mark.parametrize('name, garbage', [
    ('feetech', b'\xff\xff\x00'),                       # LEN = the next header's FF
    ('feetech', b'\xff\xff\x01\x64'),                   # LEN 100
    ('dynamixel', b'\xff\xff\xfd\x00\x01\x00\x02'),     # LEN 512
])
def test_a_garbage_header_does_not_hold_back_the_packets_behind_it(name, garbage):
    # The packets after a bogus header's declared length come out at once, not once that
    # many bytes have arrived (found by hypothesis: all three swallowed); a packet that is
    # only incomplete still waits for its bytes.
    make, raw = VALID[name]
    ref = make().feed(raw)
    p = make()
    assert p.feed(garbage + raw * 3) == ref * 3 and p.resyncs >= 1
    p = make()
    assert p.feed(raw[:-1]) == [] and p.feed(raw[-1:]) == ref and p.resyncs == 0


def test_a_real_feetech_packet_holding_a_packet_in_its_params_is_not_split():
    # Feetech has no byte stuffing: params can hold FF FF id len .. with a good checksum.
    # One such packet after an incomplete head is no evidence of garbage (found in review:
    # the head was skipped and the inner "packet" of id 2 came out instead).
    raw = feetech.encode_status(1, 0, bytes([0xFF, 0xFF, 0x02, 0x02, 0x00, 0xFB, 0x00, 0x00]))
    whole = feetech.Parser().feed(raw)
    assert len(whole) == 1 and whole[0].servo_id == 1
    for k in range(1, len(raw)):
        p = feetech.Parser()
        assert p.feed(raw[:k]) + p.feed(raw[k:]) == whole, k


_PARAM_BYTES = st.one_of(st.sampled_from([0xFF, 0xFD, 0x00]), st.integers(0, 255))


@pytest.mark.parametrize('proto', [dxl, feetech], ids=['dynamixel', 'feetech'])
@settings(max_examples=200, deadline=None)
@given(packets=st.lists(st.tuples(st.sampled_from([1, 2, 3, 0xFE]), st.booleans(),
                                  st.lists(_PARAM_BYTES, max_size=40).map(bytes)),
                        min_size=1, max_size=4),
       chunks=st.lists(st.integers(1, 12), min_size=1, max_size=40))
def test_packets_come_out_the_same_whatever_the_reads(proto, packets, chunks):
    # params heavy in FF / FD / 00 (headers, stuffing) fed in reads of any size: the same
    # packets as the stream read whole (a resync must never split a real packet)
    stream = b''.join(proto.encode_status(sid, 0, params) if status
                      else proto.encode(sid, 3, params) for sid, status, params in packets)
    whole = proto.Parser().feed(stream)
    p, got, i, k = proto.Parser(), [], 0, 0
    while i < len(stream):
        n = chunks[k % len(chunks)]
        got += p.feed(stream[i:i + n])
        i, k = i + n, k + 1
    assert got == whole and len(whole) == len(packets)


def test_parsers_ignore_non_bytes():
    for make in PARSERS:
        assert make().feed(None) == []


def _tty_reader(bursts, fixed=False):
    """
    Model the IMU reader on a tty, byte by byte.

    Bursts arrive one after another, the reader wakes once VMIN bytes wait (BurstWaiter's
    answer) and reads them all. Returns, per sample, the burst it came from and the burst
    being received when the reader got it, and the number of reads.
    """
    p, a, w = wit.Parser(), wit.BurstAssembler(), wit.BurstWaiter()
    vmin, waiting, reads, got = wit.FRAME_LEN, bytearray(), 0, []
    for k, burst in enumerate(bursts):
        for byte in burst:
            waiting.append(byte)
            if len(waiting) < vmin:
                continue
            reads += 1
            samples, completions = a.add_frames(p.feed(bytes(waiting)), k)
            got += [(int(round(s.accel[0] / (16 * wit.G) * 32768)), k) for s in samples]
            waiting.clear()
            vmin = w.after_read(p, a, completions)
            if fixed:
                vmin = wit.FRAME_LEN            # the reader before BurstWaiter
    return got, reads


def _numbered_bursts(n):
    return [wit.encode_frame(wit.ACC, [k, 0, 2048, 2500]) + wit.encode_frame(wit.GYRO, [0] * 4)
            + wit.encode_frame(wit.ANGLE, [0] * 4)
            + wit.encode_frame(wit.QUAT, [32767, 0, 0, 0]) for k in range(n)]


def test_witmotion_reader_waits_for_whole_bursts_once_in_step():
    got, reads = _tty_reader(_numbered_bursts(100))
    assert [k for k, _ in got] == list(range(100))
    assert all(own == at for own, at in got)          # no sample waited for the next burst
    assert reads <= 100 + 3 * 3                       # 4 reads a burst only until in step


def test_witmotion_reader_a_lost_byte_costs_at_most_one_late_sample():
    bursts = _numbered_bursts(60)
    bursts[20] = bursts[20][:30] + bursts[20][31:]    # one byte lost on the wire
    got, reads = _tty_reader(bursts)
    assert [k for k, _ in got] == [k for k in range(60) if k != 20]
    late = [(own, at) for own, at in got if at != own]
    assert len(late) <= 1 and all(at == own + 1 for own, at in late)
    assert all(own == at for own, at in got if own >= 25)   # in step again after it
    assert reads < 60 * 2


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 59), st.integers(0, 43), st.integers(1, 255)),
                max_size=6))
def test_witmotion_reader_in_bursts_loses_no_sample_frame_by_frame_reading_gets(edits):
    bursts = [bytearray(b) for b in _numbered_bursts(60)]
    for k, i, delta in edits:
        bursts[k][i] = (bursts[k][i] + delta) & 0xFF       # corrupted bytes
    bursts = [bytes(b) for b in bursts]
    got, _ = _tty_reader(bursts)
    p, a = wit.Parser(), wit.BurstAssembler()
    every = [int(round(s.accel[0] / (16 * wit.G) * 32768)) for s in
             (a.add(f, 0) for b in bursts for f in p.feed(b)) if s is not None]
    assert [k for k, _ in got] == every
    # a wrong guess costs one burst at most, only around a damaged burst
    damaged = {k for k, _, _ in edits}
    for own, at in got:
        assert at == own or (at == own + 1 and {own, own + 1} & damaged), (own, at)


def test_witmotion_reader_opened_mid_frame_gets_in_step():
    bursts = _numbered_bursts(40)
    bursts[0] = bursts[0][5:]                      # the port opened in the first frame
    got, _ = _tty_reader(bursts)
    assert [own for own, at in got if at != own] == []
    assert len(got) == 39
    # a fixed 11-byte wait stays 6 bytes out of step: every sample a burst late
    old, _ = _tty_reader(bursts, fixed=True)
    assert all(at == own + 1 for own, at in old)


def _switch_reader(raws, debounce_s=0.005, wait=True, period_ns=1_000_000):
    """
    Model the foot-switch reader on a tty, byte by byte, as foot_switch_driver plans it.

    One frame a millisecond; the reader wakes once the bytes it asked for wait (the frames
    ``Debouncer.frames_to_wait`` allows, or one frame with ``wait=False``). Returns the
    (frame index of each debounced change, frame index of the read that saw it) and the
    number of reads.
    """
    p, d = fsp.Parser(), fsp.Debouncer(debounce_s)
    board_ns, want, waiting, reads, seen, k = 0, fsp.FRAME_LEN, bytearray(), 0, [], 0
    for i, raw in enumerate(raws):
        for byte in fsp.encode(i % 256, raw):
            waiting.append(byte)
            if len(waiting) < want:
                continue
            reads += 1
            for f in p.feed(bytes(waiting)):
                if f.repeated:
                    continue
                if f.advance is not None:
                    board_ns += f.advance * period_ns
                if d.update(f.pressed, board_ns):
                    seen.append((k, i))
                k += 1
            waiting.clear()
            want = fsp.read_size(d.frames_to_wait(board_ns, period_ns) if wait else 1,
                                 p.pending)
    return seen, reads


@settings(max_examples=80, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 3), st.integers(1, 12)), min_size=1, max_size=40),
       st.sampled_from([0.0, 0.001, 0.005, 0.010]))
def test_foot_switch_reader_sleeping_between_changes_sees_each_at_its_frame(runs, debounce):
    # runs of raw readings: switch i held for n frames, then toggled (bounces when short)
    raws, state = [], [False] * 4
    for switch, n in runs:
        state = list(state)
        state[switch] = not state[switch]
        raws += [tuple(state)] * n
    raws += [tuple(state)] * 20
    each, each_reads = _switch_reader(raws, debounce, wait=False)
    sleepy, reads = _switch_reader(raws, debounce)
    assert [c for c, _ in sleepy] == [c for c, _ in each]     # the same changes
    assert all(at == c for c, at in sleepy)                  # each seen at its own frame
    assert all(at == c for c, at in each)
    assert reads <= each_reads


def test_foot_switch_reader_wakes_once_a_debounce_when_nothing_changes():
    raws = [(True, True, False, False)] * 1000
    _, reads = _switch_reader(raws, 0.005)
    assert 195 <= reads <= 205                     # 1000 frames, a read every 5
    _, reads = _switch_reader(raws, 0.0)
    assert reads == 1000
