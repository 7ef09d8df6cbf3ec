"""ros/cdr.py: the hot-path encoders and decoders against rclpy's own serializer."""
import math
import struct

from geometry_msgs.msg import Point32, PolygonStamped, Twist
from hypothesis import given, settings, strategies as st
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState

from trampoline_quadruped.core.legs import JOINT_NAMES, LEGS
from trampoline_quadruped.ros import cdr
from trampoline_quadruped.ros.conversions import (contacts_from_raw, imu_from_raw,
                                                  polygon_from_raw, RawDecoders)

FRAMES = ['', 'a', 'ab', 'abc', 'imu_link', 'base_link', 'abcdefgh']


def _same(buf: bytes, msg) -> bool:
    # Padding bytes are unspecified in CDR (rclpy leaves whatever was in its buffer), so the
    # encoders are checked by what rclpy decodes from them (float32 fields rounded alike).
    return deserialize_message(buf, type(msg)) == deserialize_message(
        serialize_message(msg), type(msg))


@pytest.mark.parametrize('frame', FRAMES)
def test_imu_encoder_and_decoder_match_rclpy(frame):
    m = Imu()
    m.header.stamp.sec, m.header.stamp.nanosec = 12, 345
    m.header.frame_id = frame
    m.orientation.x, m.orientation.y, m.orientation.z, m.orientation.w = 0.1, -0.2, 0.3, 0.9
    m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z = 1.5, -2.5, 0.25
    m.linear_acceleration.x, m.linear_acceleration.z = 0.5, 9.81
    cov = ([0.01, 0, 0, 0, 0.01, 0, 0, 0, 0.01], [0.0] * 9, [0.2] + [0.0] * 8)
    m.orientation_covariance, m.angular_velocity_covariance = cov[0], cov[1]
    m.linear_acceleration_covariance = cov[2]
    enc = cdr.ImuEncoder(frame, cov).encode(12, 345, (0.1, -0.2, 0.3, 0.9), (1.5, -2.5, 0.25),
                                            (0.5, 0.0, 9.81))
    assert _same(enc, m)
    sec, nsec, q, w, a = cdr.decode_imu(serialize_message(m))
    assert (sec, nsec, q, w, a) == (12, 345, (0.1, -0.2, 0.3, 0.9), (1.5, -2.5, 0.25),
                                    (0.5, 0.0, 9.81))


@pytest.mark.parametrize('frame', FRAMES)
def test_polygon_encoder_and_decoder_match_rclpy(frame):
    xyz = [0.225, 0.1, -0.1875, 0.225, -0.1, -0.18, -0.225, 0.1, -0.17, -0.225, -0.1, -0.16]
    p = PolygonStamped()
    p.header.stamp.sec, p.header.stamp.nanosec = 3, 999
    p.header.frame_id = frame
    p.polygon.points = [Point32(x=xyz[3 * i], y=xyz[3 * i + 1], z=xyz[3 * i + 2])
                        for i in range(4)]
    assert _same(cdr.PolygonEncoder(frame).encode(3, 999, xyz), p)
    sec, nsec, got_frame, vals = cdr.decode_polygon(serialize_message(p))
    assert (sec, nsec, got_frame) == (3, 999, frame)
    np.testing.assert_allclose(vals, xyz, rtol=1e-6)   # float32 on the wire
    stamp_ns, f, arr = polygon_from_raw(serialize_message(p))
    assert stamp_ns == 3_000_000_999 and f == frame and arr.shape == (4, 3)


@pytest.mark.parametrize('names', [list(LEGS), list(JOINT_NAMES), ['a', 'bb', 'ccc']])
@pytest.mark.parametrize('arrays', ['none', 'position', 'position+effort', 'all'])
@pytest.mark.parametrize('frame', ['', 'abc'])
def test_joint_state_encoder_and_decoder_match_rclpy(names, arrays, frame):
    n = len(names)
    pos = [0.5 + i for i in range(n)] if arrays != 'none' else []
    vel = [-1.0 * i for i in range(n)] if arrays == 'all' else []
    eff = [2.0 * i for i in range(n)] if arrays in ('position+effort', 'all') else []
    j = JointState()
    j.header.stamp.sec = 7
    j.header.frame_id = frame
    j.name, j.position, j.velocity, j.effort = names, pos, vel, eff
    assert _same(cdr.JointStateEncoder(names, frame).encode(7, 0, pos, vel, eff), j)
    sec, _, got_names, p, v, e = cdr.decode_joint_state(serialize_message(j))
    assert sec == 7 and got_names == names and list(p) == pos and list(v) == vel
    assert list(e) == eff


@pytest.mark.parametrize('frame, child', [('odom', 'base_link'), ('', ''), ('o', 'ab')])
def test_odometry_and_clock_encoders_match_rclpy(frame, child):
    o = Odometry()
    o.header.stamp.sec, o.header.frame_id, o.child_frame_id = 4, frame, child
    o.pose.pose.position.x, o.pose.pose.position.z = 1.0, 0.3
    o.pose.pose.orientation.z, o.pose.pose.orientation.w = 0.6, 0.8
    o.twist.twist.linear.y, o.twist.twist.angular.z = -0.5, 2.0
    assert _same(cdr.OdometryEncoder(frame, child).encode(
        4, 0, (1.0, 0.0, 0.3), (0.0, 0.0, 0.6, 0.8), (0.0, -0.5, 0.0), (0.0, 0.0, 2.0)), o)
    c = Clock()
    c.clock.sec, c.clock.nanosec = 9, 10
    assert _same(cdr.encode_clock(9, 10), c)


@pytest.mark.parametrize('values', [(0.1, -0.2, 0.3, -0.4, 0.5, -0.6), (0.0,) * 6,
                                    (math.nan, 0.0, 0.0, 0.0, 0.0, math.inf),
                                    (1e300, -1e-300, 0.0, 0.0, -math.inf, 5.0)])
def test_twist_decoder_matches_rclpy(values):
    t = Twist()
    (t.linear.x, t.linear.y, t.linear.z, t.angular.x, t.angular.y, t.angular.z) = values
    got = cdr.decode_twist(serialize_message(t))
    assert len(got) == 6
    for a, b in zip(got, values):   # NaN != NaN: compare the bits
        assert struct.pack('<d', a) == struct.pack('<d', b)
    be = b'\x00\x00\x00\x00' + struct.pack('>6d', *values)
    assert [struct.pack('<d', v) for v in cdr.decode_twist(be)] == [
        struct.pack('<d', v) for v in values]
    with pytest.raises(ValueError, match='truncated'):
        cdr.decode_twist(serialize_message(t)[:-1])
    assert cdr.encode_twist(*values) == serialize_message(t)      # what sim_bridge sends


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=80))
def test_any_bytes_are_a_value_error_or_a_twist(data):
    good = serialize_message(Twist())
    for buf in (data, good[:len(data) % (len(good) + 1)] + data):
        try:
            got = cdr.decode_twist(buf)
        except ValueError:
            continue
        assert len(got) == 6 and all(isinstance(v, float) for v in got)


def test_raw_conversions_validate_like_the_typed_ones():
    j = JointState()
    j.name, j.position = ['LF', 'RF', 'LH', 'RH'], [1.0, 0.0, 1.0, 0.0]
    stamp, c = contacts_from_raw(serialize_message(j))
    assert stamp == 0 and c.tolist() == [True, False, True, False]
    j.name = ['LF', 'RF', 'LH']
    j.position = [1.0, 0.0, 1.0]
    with pytest.raises(ValueError, match='RH missing'):
        contacts_from_raw(serialize_message(j))
    j.name, j.position = ['LF', 'RF', 'LH', 'RH'], [1.0, math.nan, 1.0, 0.0]
    with pytest.raises(ValueError, match='non-finite'):
        contacts_from_raw(serialize_message(j))
    m = Imu()
    m.orientation.w = 1.0
    m.angular_velocity.y = math.inf
    with pytest.raises(ValueError, match='angular velocity'):
        imu_from_raw(serialize_message(m))
    p = PolygonStamped()
    p.polygon.points = [Point32() for _ in range(3)]
    with pytest.raises(ValueError, match='expected 4 points'):
        polygon_from_raw(serialize_message(p))
    p.polygon.points = [Point32(x=math.nan)] + [Point32() for _ in range(3)]
    with pytest.raises(ValueError, match='non-finite'):
        polygon_from_raw(serialize_message(p))


def test_big_endian_cdr_is_read():
    body = cdr.PolygonEncoder('base_link').encode(1, 2, [float(i) for i in range(12)])
    # The same message as a big-endian writer would send it.
    be = (b'\x00\x00\x00\x00' + struct.pack('>iI', 1, 2) + struct.pack('>I', 10)
          + b'base_link\x00' + b'\x00\x00' + struct.pack('>I', 4)
          + struct.pack('>12f', *[float(i) for i in range(12)]))
    assert cdr.decode_polygon(be) == cdr.decode_polygon(body)


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=400))
def test_any_bytes_are_a_value_error_or_a_message(data):
    valid = [cdr.ImuEncoder('imu_link').encode(1, 2, (0, 0, 0, 1.0), (0, 0, 0), (0, 0, 9.8)),
             cdr.JointStateEncoder(LEGS).encode(1, 2, [1.0] * 4),
             cdr.PolygonEncoder().encode(1, 2, [0.0] * 12)]
    for buf in [data] + [v[:len(data) % (len(v) + 1)] + data for v in valid]:
        for decode in (cdr.decode_imu, cdr.decode_joint_state, cdr.decode_polygon,
                       contacts_from_raw, imu_from_raw, polygon_from_raw):
            try:
                decode(buf)
            except ValueError:
                pass


@pytest.mark.parametrize('kind', [b'\x00\x03', b'\x00\x07', b'\x00\x0b', b'\x01\x01'])
def test_only_plain_cdr_is_decoded(kind):
    # XCDR2 aligns 8-byte values to 4 and parameter lists carry member ids: read with the
    # plain-CDR rules their doubles would be wrong numbers, so they are refused.
    buf = cdr.ImuEncoder('imu_link').encode(1, 2, (0, 0, 0, 1.0), (0, 0, 0), (0, 0, 9.8))
    with pytest.raises(ValueError, match='encapsulation'):
        cdr.decode_imu(kind + buf[2:])
    assert cdr.decode_imu(buf)[:2] == (1, 2)
    with pytest.raises(ValueError, match='nanosec'):
        cdr.decode_imu(buf[:8] + struct.pack('<I', 1_000_000_000) + buf[12:])


def _outcome(fn, buf):
    try:
        out = fn(buf)
    except ValueError as exc:
        return 'ValueError', str(exc).split(' at byte')[0]
    # repr: a NaN read twice is two NaN objects, equal in repr only
    return repr(tuple(x.tolist() if isinstance(x, np.ndarray) else x for x in out))


def _fast_and_full():
    """(fast decoder, full decoder) pairs: one RawDecoders per stream, as the nodes hold."""
    d = RawDecoders()
    return [(d.imu, imu_from_raw), (d.contacts, contacts_from_raw),
            (lambda b: d.polygon(b, 'gait'), polygon_from_raw),
            (d.imu_message, cdr.decode_imu), (cdr.ImuDecoder().decode, cdr.decode_imu),
            (cdr.PolygonDecoder().decode, cdr.decode_polygon),
            (cdr.JointStateDecoder().decode, cdr.decode_joint_state)]


def test_the_repeating_layout_fast_path_gives_what_the_full_decoders_give():
    imu = cdr.ImuEncoder('imu_link')
    msgs = []
    for k in range(5):
        msgs += [imu.encode(k, 7, (0.1 * k, 0, 0, 1.0), (k, -k, 0.5), (0, 0, 9.8)),
                 cdr.JointStateEncoder(LEGS).encode(k, 3, [float(k % 2)] * 4),
                 cdr.PolygonEncoder().encode(k, 9, [0.01 * i * k for i in range(12)])]
    # another frame (another layout), a rename of the legs, values the full path refuses
    msgs += [cdr.ImuEncoder('imu').encode(9, 1, (0, 0, 0, 1.0), (1, 2, 3), (0, 0, 9.8)),
             imu.encode(9, 2, (0, 0, 0, 1.0), (math.nan, 0, 0), (0, 0, 9.8)),
             cdr.JointStateEncoder(['RH', 'LH', 'RF', 'LF']).encode(9, 3, [1.0, 0, 0, 1.0]),
             cdr.JointStateEncoder(['LF', 'RF', 'LH', 'XX']).encode(9, 4, [1.0] * 4),
             cdr.JointStateEncoder(LEGS).encode(9, 5, [1.0, math.inf, 0, 0]),
             cdr.PolygonEncoder('odom').encode(9, 6, [0.5] * 12),
             cdr.PolygonEncoder().encode(9, 7, [0.0] * 11 + [math.nan]),
             imu.encode(10, 1_000_000_000 - 1, (0, 0, 0, 1.0), (0, 0, 0), (0, 0, 9.8))]
    bad_nsec = msgs[0][:8] + struct.pack('<I', 1_000_000_000) + msgs[0][12:]
    wrong_count = bytearray(msgs[2])
    count_at = 16 + len(b'base_link\x00') + 2               # the 4-aligned point count
    assert struct.unpack_from('<I', wrong_count, count_at)[0] == 4
    wrong_count[count_at:count_at + 4] = struct.pack('<I', 5)
    msgs += [bad_nsec, bytes(wrong_count), msgs[0][:-1], msgs[1][:-8], msgs[2][:-4]]
    for fast, full in _fast_and_full():
        for buf in msgs + msgs[::-1]:
            assert _outcome(fast, buf) == _outcome(full, buf), (fast, buf)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 2), st.integers(0, 60), st.binary(max_size=8)),
                max_size=6))
def test_fast_decoders_agree_with_the_full_ones_on_damaged_streams(edits):
    valid = [cdr.ImuEncoder('imu_link').encode(1, 2, (0, 0, 0, 1.0), (0, 0, 0), (0, 0, 9.8)),
             cdr.JointStateEncoder(LEGS).encode(1, 2, [1.0] * 4),
             cdr.PolygonEncoder().encode(1, 2, [0.0] * 12)]
    pairs = _fast_and_full()
    for which, at, junk in edits:
        good = valid[which]
        bad = good[:at] + junk + good[at + len(junk):]
        for buf in (good, bad, good):            # learn, a damaged one, the layout again
            for fast, full in pairs:
                assert _outcome(fast, buf) == _outcome(full, buf)


def test_a_damaged_stream_that_hypothesis_found_gives_the_full_decoders_errors():
    # an IMU sample with byte 32 set to 1, read as foot contacts: the fast path named a
    # missing leg where the full one says the lengths differ; and a known layout whose
    # position array is shorter than its names must not raise IndexError
    imu = cdr.ImuEncoder('imu_link').encode(1, 2, (0, 0, 0, 1.0), (0, 0, 0), (0, 0, 9.8))
    bad = imu[:32] + b'\x01' + imu[33:]
    for fast, full in _fast_and_full():
        assert _outcome(fast, bad) == _outcome(full, bad)
    d = RawDecoders()
    good = cdr.JointStateEncoder(LEGS).encode(1, 2, [1.0] * 4)
    d.contacts(good)
    short = serialize_message(JointState(name=list(LEGS), position=[1.0] * 3))
    for dec in (d.contacts, contacts_from_raw):
        with pytest.raises(ValueError, match='lengths differ'):
            dec(short)


def test_imu_tick_decodes_a_sample_once_for_the_nodes_of_a_thread(monkeypatch):
    import threading

    from trampoline_quadruped.core.attitude import quat_to_rpy
    from trampoline_quadruped.ros import conversions
    calls = []
    real = conversions.quat_to_rpy
    monkeypatch.setattr(conversions, 'quat_to_rpy', lambda q: (calls.append(q), real(q))[1])
    enc = cdr.ImuEncoder('imu_link')
    q = (0.0, 0.0998, 0.0, 0.995)
    a = enc.encode(1, 2, q, (0.1, 0.2, 0.3), (0.0, 0.0, 9.8))
    for _ in range(4):                       # the four controller nodes, equal bytes
        t = conversions.imu_tick(bytes(a))
    assert len(calls) == 1
    assert t.stamp_ns == 1_000_000_002 and t.gyro == (0.1, 0.2, 0.3) and t.gyro_finite
    assert t.rpy == quat_to_rpy(q) and t.rpy_error == ''
    b = enc.encode(1, 7, q, (float('nan'), 0.0, 0.0), (0.0, 0.0, 9.8))
    assert not conversions.imu_tick(b).gyro_finite and len(calls) == 2
    bad = conversions.imu_tick(enc.encode(1, 8, (0.0, 0.0, 0.0, 0.0), (0.0,) * 3, (0.0,) * 3))
    assert bad.rpy is None and 'zero norm' in bad.rpy_error
    for _ in range(2):                       # malformed: raised to every node that asks
        with pytest.raises(ValueError):
            conversions.imu_tick(a[:20])
    seen = []                                # another thread decodes for itself
    th = threading.Thread(target=lambda: seen.append(conversions.imu_tick(a)))
    th.start()
    th.join()
    assert seen[0] == t and len(calls) == 4


def test_contacts_tick_decodes_once_and_gives_each_node_its_own_array(monkeypatch):
    from trampoline_quadruped.core.legs import LEGS
    from trampoline_quadruped.ros import conversions
    calls = []
    real = conversions.RawDecoders.contacts
    monkeypatch.setattr(conversions.RawDecoders, 'contacts',
                        lambda self, b: (calls.append(1), real(self, b))[1])
    buf = cdr.JointStateEncoder(LEGS).encode(3, 4, [1.0, 0.0, 1.0, 0.0])
    (s1, a1), (s2, a2) = conversions.contacts_tick(buf), conversions.contacts_tick(bytes(buf))
    assert len(calls) == 1 and s1 == s2 == 3_000_000_004
    assert a1.tolist() == a2.tolist() == [True, False, True, False] and a1 is not a2
    a1[0] = False                                   # one node's copy is its own
    assert conversions.contacts_tick(buf)[1][0]
    missing = cdr.JointStateEncoder(('LF', 'RF', 'LH')).encode(3, 5, [1.0, 0.0, 1.0])
    for _ in range(2):                              # the same error for every node
        with pytest.raises(ValueError, match='RH missing'):
            conversions.contacts_tick(missing)
    assert len(calls) == 2
