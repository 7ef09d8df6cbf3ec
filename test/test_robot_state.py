"""Joint transforms and TF CDR against independent tools: yourdfpy (FK), rosbags (CDR)."""
import math

import numpy as np
import pytest
from rosbags.typesys import get_typestore, Stores

from trampoline_quadruped.core.robot import load_robot_config
from trampoline_quadruped.core.robot_state import JointTransforms, parse_urdf, rpy_quat
from trampoline_quadruped.recording.cdr import (CdrReader, CdrWriter, decode_imu_orientation,
                                                decode_joint_state, decode_odometry_pose,
                                                joint_positions, tf_first_stamp_ns, TfEncoder)
from trampoline_quadruped.recording.msgdefs import MessageDefinitionCache
from trampoline_quadruped.recording.tf_messages import TF_TYPE, TfBuilder
from trampoline_quadruped.sim.urdf import joint_names, robot_urdf

STORE = get_typestore(Stores.ROS2_JAZZY)
URDF = robot_urdf(load_robot_config())


def _yourdfpy(text, tmp_path):
    yourdfpy = pytest.importorskip('yourdfpy')
    path = tmp_path / 'robot.urdf'
    path.write_text(text)
    return yourdfpy.URDF.load(str(path), build_scene_graph=True, load_meshes=False)


def _matrix(t, q):
    x, y, z, w = q
    r = np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    m = np.eye(4)
    m[:3, :3], m[:3, 3] = r, t
    return m


def _joint_state_cdr(stamp_ns, names, positions):
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState
    m = JointState()
    m.header.stamp.sec, m.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
    m.header.frame_id = 'base_link'
    m.name = list(names)
    m.position = [float(v) for v in positions]
    m.velocity = [0.5] * len(positions)
    return serialize_message(m)


def _random_positions(rng):
    robot = load_robot_config()
    lim = robot.joint_limits
    out = []
    for leg in range(4):
        ks = robot.knee_signs[leg]
        out += [rng.uniform(*lim['HAA']), rng.uniform(*lim['HFE']),
                ks * rng.uniform(*lim['KFE'])]
    return out


def test_link_poses_match_yourdfpy_forward_kinematics(tmp_path):
    model = _yourdfpy(URDF, tmp_path)
    jt = JointTransforms(URDF)
    assert set(jt.moving_names) == set(joint_names())
    rng = np.random.default_rng(4)
    for _ in range(5):
        q = _random_positions(rng)
        cfg = dict(zip(joint_names(), q))
        model.update_cfg(cfg)
        poses = jt.link_poses(cfg)
        assert set(poses) == set(model.link_map)
        for link, (t, r) in poses.items():
            np.testing.assert_allclose(_matrix(t, r), model.get_transform(link, 'base_link'),
                                       atol=1e-9, err_msg=link)


def test_general_joints_origin_rpy_prismatic_continuous(tmp_path):
    text = """<robot name="r"><link name="a"/><link name="b"/><link name="c"/><link name="d"/>
    <joint name="j1" type="revolute"><parent link="a"/><child link="b"/>
      <origin xyz="0.1 0.2 0.3" rpy="0.3 -0.4 1.1"/><axis xyz="0 1 1"/>
      <limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
    <joint name="j2" type="prismatic"><parent link="b"/><child link="c"/>
      <origin xyz="0 0 0.5" rpy="0.2 0.1 0"/><axis xyz="1 0 0"/>
      <limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
    <joint name="j3" type="continuous"><parent link="c"/><child link="d"/>
      <origin rpy="0 1.5 0"/><axis xyz="0 0 1"/></joint></robot>"""
    model = _yourdfpy(text, tmp_path)
    jt = JointTransforms(text)
    cfg = {'j1': 0.7, 'j2': -0.25, 'j3': 2.5}
    model.update_cfg(cfg)
    for link, (t, r) in jt.link_poses(cfg).items():
        np.testing.assert_allclose(_matrix(t, r), model.get_transform(link, 'a'), atol=1e-9)


@pytest.mark.parametrize('text, match', [
    ('<robot', 'well-formed'),
    ('<model/>', 'expected <robot>'),
    ('<robot name="r"><link name="a"/><link name="b"/><joint name="j" type="floating">'
     '<parent link="a"/><child link="b"/></joint></robot>', 'not supported'),
    ('<robot name="r"><link name="a"/><link name="b"/><joint name="j" type="revolute">'
     '<parent link="a"/><child link="b"/><axis xyz="0 0 0"/></joint></robot>', 'zero axis'),
    ('<robot name="r"><link name="a"/><link name="b"/><joint name="j" type="fixed">'
     '<parent link="a"/><child link="b"/><origin xyz="1 nan 0"/></joint></robot>', 'finite'),
    ('<robot name="r"><link name="a"/><joint name="j" type="fixed"><parent link="a"/>'
     '<child link="x"/></joint></robot>', 'undefined links'),
    ('<robot name="r"><link name="a"/><link name="b"/></robot>', 'one root'),
])
def test_bad_urdf_is_a_clear_error(text, match):
    with pytest.raises(ValueError, match=match):
        parse_urdf(text)


def test_tf_encoder_bytes_equal_rosbags_serializer():
    pairs = [('base_link', 'LF_hip'), ('odom', 'base_link'), ('a', 'bcdefgh')]
    rng = np.random.default_rng(1)
    values = [float(v) for v in rng.normal(size=7 * len(pairs))]
    stamp = 1_734_000_123_456_789_012
    ours = TfEncoder(pairs).encode(stamp, values)
    T = STORE.types
    msg = T['tf2_msgs/msg/TFMessage'](transforms=[
        T['geometry_msgs/msg/TransformStamped'](
            header=T['std_msgs/msg/Header'](
                stamp=T['builtin_interfaces/msg/Time'](sec=stamp // 10 ** 9,
                                                       nanosec=stamp % 10 ** 9),
                frame_id=p),
            child_frame_id=c,
            transform=T['geometry_msgs/msg/Transform'](
                translation=T['geometry_msgs/msg/Vector3'](*values[7 * k:7 * k + 3]),
                rotation=T['geometry_msgs/msg/Quaternion'](*values[7 * k + 3:7 * k + 7])))
        for k, (p, c) in enumerate(pairs)])
    assert bytes(STORE.serialize_cdr(msg, TF_TYPE)) == ours
    assert tf_first_stamp_ns(ours) == stamp
    with pytest.raises(ValueError, match='expected 21 values'):
        TfEncoder(pairs).encode(stamp, values[:-1])


def test_tf_schema_text_is_the_jazzy_definition():
    text = MessageDefinitionCache().full_text(TF_TYPE)
    assert text.startswith('geometry_msgs/TransformStamped[] transforms\n')
    # Foxglove resolves each qualified field type by its exact MSG: name.
    for dep in ('geometry_msgs/TransformStamped', 'std_msgs/Header', 'geometry_msgs/Transform',
                'geometry_msgs/Vector3', 'geometry_msgs/Quaternion', 'builtin_interfaces/Time'):
        assert f'\nMSG: {dep}\n' in text
    # rosbags builds the same type from the text alone.
    from rosbags.typesys import get_types_from_msg
    fresh = get_typestore(Stores.EMPTY)
    fresh.register(get_types_from_msg(text, TF_TYPE))
    stamp = 5_000_000_000
    data = TfEncoder([('base_link', 'imu_link')]).encode(stamp, (1., 2., 3., 0., 0., 0., 1.))
    msg = fresh.deserialize_cdr(data, TF_TYPE)
    assert msg.transforms[0].child_frame_id == 'imu_link'
    assert msg.transforms[0].transform.translation.z == 3.0


def test_builder_joint_message_matches_fk_and_keeps_the_stamp(tmp_path):
    model = _yourdfpy(URDF, tmp_path)
    builder = TfBuilder(URDF, [('base_link', 'imu_link', (0.0, 0.0, 0.0),
                                (0.0, 0.0, 0.0, 1.0))])
    rng = np.random.default_rng(7)
    q = _random_positions(rng)
    names = list(joint_names())
    order = rng.permutation(12)            # any name order, plus a joint the URDF lacks
    js_names = [names[i] for i in order] + ['not_a_joint']
    js_pos = [q[i] for i in order] + [float('nan')]
    stamp = 12_345_000_000
    got_stamp, data = builder.joint_message(_joint_state_cdr(stamp, js_names, js_pos))
    assert got_stamp == stamp
    msg = STORE.deserialize_cdr(data, TF_TYPE)
    assert len(msg.transforms) == 12
    model.update_cfg(dict(zip(names, q)))
    for tf in msg.transforms:
        assert tf.header.stamp.sec * 10 ** 9 + tf.header.stamp.nanosec == stamp
        t, r = tf.transform.translation, tf.transform.rotation
        expect = model.get_transform(tf.child_frame_id, tf.header.frame_id)
        np.testing.assert_allclose(_matrix((t.x, t.y, t.z), (r.x, r.y, r.z, r.w)), expect,
                                   atol=1e-9)
    static = STORE.deserialize_cdr(builder.static_message(stamp), TF_TYPE)
    children = {t.child_frame_id for t in static.transforms}
    assert children == {'LF_foot', 'RF_foot', 'LH_foot', 'RH_foot', 'imu_link'}


def test_builder_rejects_bad_joint_states():
    builder = TfBuilder(URDF)
    good = _joint_state_cdr(1, joint_names(), [0.0] * 12)
    with pytest.raises(ValueError, match='truncated|malformed|exceeds'):
        builder.joint_message(good[:40])
    with pytest.raises(ValueError, match='non-finite'):
        builder.joint_message(_joint_state_cdr(1, joint_names(), [0.0] * 11 + [math.inf]))
    with pytest.raises(ValueError, match='encapsulation'):
        builder.joint_message(b'\x07\x07\x00\x00' + good[4:])
    positions_only = CdrWriter().stamp(1).string('').strings(['LF_HAA', 'LF_HFE']) \
        .float64_sequence([0.1, 0.2])
    with pytest.raises(ValueError, match='truncated'):   # no velocity, effort sequences
        builder.joint_message(positions_only.getvalue())
    bad_len = CdrWriter().stamp(1).string('').strings(['LF_HAA', 'LF_HFE']) \
        .float64_sequence([0.1]).float64_sequence([]).float64_sequence([]).getvalue()
    with pytest.raises(ValueError, match='2 names but 1 positions'):
        builder.joint_message(bad_len)
    huge = CdrWriter().stamp(1).string('').uint32(10 ** 9).getvalue()
    with pytest.raises(ValueError, match='exceeds'):
        builder.joint_message(huge)
    assert builder.joint_message(_joint_state_cdr(1, ['x'], [1.0])) == (1, None)


def test_decoders_read_rclpy_bytes():
    from nav_msgs.msg import Odometry
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import Imu
    stamp, names, pos = joint_positions(decode_joint_state(
        _joint_state_cdr(7_000_000_001, ['a', 'b'], [1.5, -2.0])))
    assert (stamp, names, pos) == (7_000_000_001, ('a', 'b'), (1.5, -2.0))
    imu = Imu()
    imu.header.stamp.sec, imu.header.frame_id = 3, 'imu_link'
    imu.orientation.x, imu.orientation.w = 0.6, 0.8
    assert decode_imu_orientation(serialize_message(imu)) == (3_000_000_000,
                                                              (0.6, 0.0, 0.0, 0.8))
    odom = Odometry()
    odom.header.stamp.nanosec, odom.header.frame_id, odom.child_frame_id = 9, 'odom', 'base_link'
    odom.pose.pose.position.z = 0.25
    odom.pose.pose.orientation.w = 1.0
    assert decode_odometry_pose(serialize_message(odom)) == (
        9, 'odom', 'base_link', (0.0, 0.0, 0.25), (0.0, 0.0, 0.0, 1.0))
    with pytest.raises(ValueError, match='nanosec'):
        CdrReader(CdrWriter().int32(0).uint32(2_000_000_000).getvalue()).stamp_ns()


def test_rpy_quat_is_urdf_fixed_axis_order():
    q = rpy_quat(0.1, 0.2, 0.3)
    rz = _matrix((0, 0, 0), (0, 0, math.sin(0.15), math.cos(0.15)))
    ry = _matrix((0, 0, 0), (0, math.sin(0.1), 0, math.cos(0.1)))
    rx = _matrix((0, 0, 0), (math.sin(0.05), 0, 0, math.cos(0.05)))
    np.testing.assert_allclose(_matrix((0, 0, 0), q), rz @ ry @ rx, atol=1e-12)


def test_joint_state_decoder_fast_path_equals_full_decode():
    from trampoline_quadruped.recording.cdr import JointStateDecoder
    dec = JointStateDecoder()
    rng = np.random.default_rng(3)
    for names in (['a'], ['LF_HAA', 'x', 'long_joint_name_7'], ['a'], []):
        for k in range(3):
            pos = [float(v) for v in rng.normal(size=len(names))]
            data = _joint_state_cdr(1_000_000_000 * k + 7, names, pos)
            assert dec.decode(data) == decode_joint_state(data)
            assert joint_positions(dec.decode(data)) == (
                1_000_000_000 * k + 7, tuple(names), tuple(pos))
    data = _joint_state_cdr(5, ['a', 'b'], [1.0, 2.0])
    dec.decode(data)
    with pytest.raises(ValueError):
        dec.decode(data[:-40])             # same names bytes, positions cut off


def test_joint_state_decoder_fast_path_takes_rclpys_own_bytes():
    # Fast CDR leaves the padding between strings undefined and rclpy's serialized
    # JointState has 8 bytes past its end: the same layout must still be read fast.
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState
    from trampoline_quadruped.recording.cdr import JointStateDecoder
    dec = JointStateDecoder()
    learned = []
    learn = dec._learn
    dec._learn = lambda *a: (learned.append(1), learn(*a))
    msg = JointState()
    msg.name = ['LF', 'RF', 'LH', 'RH']
    for k in range(20):
        msg.header.stamp.sec = k
        msg.position = [float(k % 2), 0.0, 1.0, 0.5 * k]
        data = serialize_message(msg)
        assert dec.decode(data) == decode_joint_state(data)
    assert len(learned) == 1
    msg.name = ['LF', 'RF', 'LH', 'XX']              # another layout: learned anew
    assert dec.decode(serialize_message(msg))[2] == msg.name and len(learned) == 2


def test_builder_inlined_math_equals_joint_transforms_for_general_joints():
    text = """<robot name="r"><link name="a"/><link name="b"/><link name="c"/>
    <joint name="j1" type="revolute"><parent link="a"/><child link="b"/>
      <origin xyz="0.1 0.2 0.3" rpy="0.3 -0.4 1.1"/><axis xyz="0 1 1"/></joint>
    <joint name="j2" type="prismatic"><parent link="b"/><child link="c"/>
      <origin xyz="0 0 0.5" rpy="0.2 0.1 0"/><axis xyz="1 0 0"/></joint></robot>"""
    builder = TfBuilder(text)
    _, data = builder.joint_message(_joint_state_cdr(1, ['j2', 'j1'], [-0.25, 0.7]))
    msg = STORE.deserialize_cdr(data, TF_TYPE)
    jt = JointTransforms(text)
    for tf, (i, q) in zip(msg.transforms, ((0, 0.7), (1, -0.25))):
        t, r = jt.joint_transform(i, q)
        got_t, got_r = tf.transform.translation, tf.transform.rotation
        np.testing.assert_allclose((got_t.x, got_t.y, got_t.z), t, atol=1e-12)
        np.testing.assert_allclose((got_r.x, got_r.y, got_r.z, got_r.w), r, atol=1e-12)
