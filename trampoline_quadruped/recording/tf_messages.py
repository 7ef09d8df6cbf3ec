"""
``/tf`` and ``/tf_static`` as CDR bytes, from ``/joint_states`` and ``/sim/odom`` bytes.

What robot_state_publisher publishes, without rclpy, KDL or tf2_msgs: every moving joint's
parent -> child transform from a ``sensor_msgs/JointState`` (the joints the message names;
others are left out, as robot_state_publisher does), the fixed joints (plus any extra static
frames) once as ``/tf_static``, and ``odom -> base_link`` from a ``nav_msgs/Odometry``. Every
transform carries the stamp of the message it comes from, so a bag whose log time is that
stamp (the twin under sim time) poses the robot at the right playback time in Foxglove.

Schema: ``tf2_msgs/msg/TFMessage`` (text in :data:`.msgdefs.BUILTIN_MSG_TEXTS` where the
package is absent); bytes from :class:`.cdr.TfEncoder`.
"""
import math
from typing import Dict, Iterable, List, Optional, Tuple

from .cdr import decode_odometry_pose, joint_positions, JointStateDecoder, TfEncoder
from ..core.robot_state import JointTransforms, quat_multiply, Transform

TF_TYPE = 'tf2_msgs/msg/TFMessage'
IDENTITY = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))


class TfBuilder:
    """
    Turns JointState / Odometry CDR into TFMessage CDR for one URDF.

    :param urdf: URDF text (see :func:`..core.robot_state.parse_urdf`).
    :param extra_static: more static transforms ``(parent, child, xyz, xyzw)``, e.g.
        ``base_link -> imu_link``.
    :raises ValueError: the URDF is malformed.
    """

    def __init__(self, urdf: str, extra_static: Iterable[Transform] = ()):
        self.joints = JointTransforms(urdf)
        self._static: List[Transform] = self.joints.fixed_transforms() + list(extra_static)
        self._static_encoder = TfEncoder([(p, c) for p, c, _, _ in self._static])
        self._static_values: List[float] = []
        for _, _, t, r in self._static:
            self._static_values += (*t, *r)
        #: JointState names tuple -> (selection, encoder)
        self._by_names: Dict[Tuple[str, ...], tuple] = {}
        self._decoder = JointStateDecoder()
        self._odom: Dict[Tuple[str, str], TfEncoder] = {}

    @property
    def static_transforms(self) -> List[Transform]:
        """Return the fixed joints' transforms and the extra static ones."""
        return list(self._static)

    def static_message(self, stamp_ns: int) -> bytes:
        """Return the ``/tf_static`` message, every transform stamped ``stamp_ns``."""
        return self._static_encoder.encode(stamp_ns, self._static_values)

    def _layout(self, names: Tuple[str, ...]):
        layout = self._by_names.get(names)
        if layout is None:
            if len(self._by_names) > 64:      # a publisher cycling names: do not grow forever
                self._by_names.clear()
            selection = self.joints.select(names)
            moving = self.joints.moving
            encoder = TfEncoder([(moving[i].parent, moving[i].child) for i, _ in selection])
            steps = []
            for i, k in selection:
                prismatic, xyz, q0, axis, axis_parent = self.joints.precomputed[i]
                identity = q0 == (0.0, 0.0, 0.0, 1.0)
                steps.append((k, moving[i].name, prismatic, xyz, None if identity else q0,
                              axis_parent if prismatic else axis))
            layout = self._by_names[names] = (encoder, steps)
        return layout

    def joint_message(self, data: bytes) -> Tuple[int, Optional[bytes]]:
        """
        ``/joint_states`` CDR -> ``(stamp ns, /tf CDR)``.

        The bytes are None when the message names none of the URDF's moving joints. Same
        transforms as :meth:`..core.robot_state.JointTransforms.joint_transform`, inlined:
        this runs on every tick.

        :raises ValueError: malformed bytes, or a non-finite position of a URDF joint.
        """
        stamp, names, positions = joint_positions(self._decoder.decode(data))
        encoder, steps = self._layout(names)
        if not steps:
            return stamp, None
        values: List[float] = []
        sin, cos, isfinite = math.sin, math.cos, math.isfinite
        for k, name, prismatic, xyz, q0, axis in steps:
            q = positions[k]
            if not isfinite(q):
                raise ValueError(f'non-finite position {q} for joint {name}')
            if prismatic:
                values += (xyz[0] + axis[0] * q, xyz[1] + axis[1] * q, xyz[2] + axis[2] * q)
                values += q0 or (0.0, 0.0, 0.0, 1.0)
                continue
            s, c = sin(0.5 * q), cos(0.5 * q)
            values += xyz
            if q0 is None:
                values += (axis[0] * s, axis[1] * s, axis[2] * s, c)
            else:
                values += quat_multiply(q0, (axis[0] * s, axis[1] * s, axis[2] * s, c))
        return stamp, encoder.encode(stamp, values)

    def odom_message(self, data: bytes) -> Tuple[int, bytes]:
        """
        ``nav_msgs/Odometry`` CDR -> ``(stamp ns, /tf CDR of frame_id -> child_frame_id)``.

        :raises ValueError: malformed bytes, empty frame names or a non-finite pose.
        """
        stamp, frame, child, xyz, q = decode_odometry_pose(data)
        if not frame or not child:
            raise ValueError('Odometry without frame_id or child_frame_id')
        values = (*xyz, *q)
        if not all(v == v and abs(v) != float('inf') for v in values):
            raise ValueError('Odometry pose is not finite')
        encoder = self._odom.get((frame, child))
        if encoder is None:
            if len(self._odom) > 16:
                self._odom.clear()
            encoder = self._odom[(frame, child)] = TfEncoder([(frame, child)])
        return stamp, encoder.encode(stamp, values)
