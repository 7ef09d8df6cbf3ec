"""
state_publisher: the robot model and its transforms, as robot_state_publisher publishes them.

- ``/robot_description`` (``std_msgs/String``, transient local): the URDF generated from
  ``robot.yaml`` by the twin's own generator (sim/urdf.py), so the view, the twin and the IK
  share one model. Sent again whenever a new subscriber appears (``republish_period``), for
  subscribers that are not transient local.
- ``/tf``: every moving joint's parent -> child transform from ``/joint_states``, and
  ``odom -> base_link`` from ``/sim/odom`` (the twin); each stamped with its source message.
- ``/tf_static``: the fixed joints and ``base_link -> imu_link``, made on the first
  ``/joint_states`` and stamped with it.
- ``/viz/attitude_deg`` (``geometry_msgs/Vector3Stamped``: roll, pitch, yaw in degrees of
  the ``/imu/data`` orientation, its stamp) and ``/viz/on_ground`` (``sensor_msgs/
  JointState``: ``name = [fore, hind]``, position 1.0 while a foot of the pair is down):
  the scalar series of the Foxglove layout's Fig. 10 plots.

``/tf`` and ``/tf_static`` need tf2_msgs (a colcon install). The PyPI wheels have none, so
there the node publishes the rest and reports it; the recorder and ``foxglove_server``
make the transforms themselves from the same topics (ros/tf_source.py).

Everything is raw CDR in and out (recording/cdr.py): no message objects per tick.
"""
import math
import sys

from geometry_msgs.msg import Vector3Stamped
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import String

from ..core.attitude import quat_to_rpy
from ..core.legs import FORE, HIND, LEGS
from ..core.robot import load_robot_config
from ..recording.cdr import (decode_imu_orientation, joint_positions, JointStateDecoder,
                             StampedTemplate)
from ..ros import diagnostics as diag
from ..ros import qos
from ..ros.params import ParamBinding
from ..ros.spin import run_node
from ..ros.tf_source import IMU_STATIC, tf_message_class, TfSource
from ..sim.urdf import robot_urdf

NAME = 'state_publisher'
DEG = 180.0 / math.pi


#: /viz/attitude_deg: Vector3Stamped, frame base_link
ATTITUDE = StampedTemplate.build(lambda w: w.string('base_link'), 3)
#: /viz/on_ground: JointState [fore, hind], positions, no velocity or effort
ON_GROUND = StampedTemplate.build(lambda w: w.string('').strings(('fore', 'hind')).uint32(2),
                                  2, lambda w: w.uint32(0).uint32(0))


def attitude_cdr(stamp_ns: int, q) -> bytes:
    """``/viz/attitude_deg``: Vector3Stamped (frame base_link) of roll, pitch, yaw in deg."""
    roll, pitch, yaw = quat_to_rpy(q)
    return ATTITUDE.encode(stamp_ns, roll * DEG, pitch * DEG, yaw * DEG)


def on_ground_cdr(stamp_ns: int, names, positions) -> bytes:
    """
    ``/viz/on_ground`` from ``/foot_contacts``: JointState ``[fore, hind]``, 1.0 = pair down.

    :raises ValueError: a leg is missing or a value is not finite.
    """
    by_name = dict(zip(names, positions))
    flags = []
    for pair in (FORE, HIND):
        down = 0.0
        for leg in pair:
            name = LEGS[leg]
            if name not in by_name:
                raise ValueError(f'leg {name} missing from /foot_contacts')
            v = by_name[name]
            if not math.isfinite(v):
                raise ValueError(f'non-finite contact value for {name}')
            if v > 0.5:
                down = 1.0
        flags.append(down)
    return ON_GROUND.encode(stamp_ns, *flags)


class StatePublisher(Node):
    """URDF, transforms and the layout's helper series (see the module doc)."""

    def __init__(self, **kwargs):
        super().__init__(NAME, **kwargs)
        self.params = ParamBinding(self, NAME)
        p = self.params.values
        self.urdf = robot_urdf(load_robot_config(p['robot_config'] or None))
        self._divider = int(p['rate_divider'])
        self.counters = {'imu': 0, 'contacts': 0, 'rejected': 0, 'description_sent': 0,
                         'static_sent': 0}
        self.last_error = ''
        self._n_imu = 0
        self._n_contacts = 0
        self._contacts_decoder = JointStateDecoder()
        self._pub_description = self.create_publisher(String, qos.ROBOT_DESCRIPTION,
                                                      qos.LATCHED)
        self._description_subs = 0
        self._description_repeats = 0
        self._static_repeats = 0
        self._publish_description()

        tf_type = tf_message_class()
        self.tf_available = tf_type is not None
        self.tf = None
        self._pub_tf = self._pub_static = None
        self._static_subs = 0
        if self.tf_available:
            self._pub_tf = self.create_publisher(tf_type, qos.TF, qos.RELIABLE)
            self._pub_static = self.create_publisher(tf_type, qos.TF_STATIC, qos.LATCHED)
            imu = ((*IMU_STATIC[:1], p['imu_frame_id'], *IMU_STATIC[2:]),)
            self.tf = TfSource(self, self._emit_tf, urdf=self.urdf, extra_static=imu,
                               rate_divider=self._divider, odom=bool(p['odom']))
        else:
            self.get_logger().info(
                'tf2_msgs is not installed (PyPI wheels): /tf and /tf_static are not '
                'published; mcap_recorder and foxglove_server compute them from '
                '/robot_description and /joint_states')
        if p['viz_topics']:
            self._pub_att = self.create_publisher(Vector3Stamped, qos.VIZ_ATTITUDE,
                                                  qos.RELIABLE)
            self._pub_ground = self.create_publisher(JointState, qos.VIZ_ON_GROUND,
                                                     qos.RELIABLE)
            self.create_subscription(Imu, qos.IMU, self._on_imu, qos.SENSOR, raw=True)
            self.create_subscription(JointState, qos.FOOT_CONTACTS, self._on_contacts,
                                     qos.SENSOR, raw=True)
        self._timer = self.create_timer(p['republish_period'], self._check_subscribers,
                                        clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.diagnostics = diag.Diagnostics(self, 'robot state', self._status)

    # -- latched topics ---------------------------------------------------------------------
    def _publish_description(self) -> None:
        self._pub_description.publish(String(data=self.urdf))
        self.counters['description_sent'] += 1

    def _check_subscribers(self) -> None:
        """
        Send the latched messages again after a new subscriber has appeared.

        A volatile subscriber that matched a moment ago may not have matched this publisher
        on its side yet and would miss a sample sent at once, so each new subscriber gets
        the message on the next two checks.
        """
        n = self._pub_description.get_subscription_count()
        if n > self._description_subs:
            self._description_repeats = 2
        self._description_subs = n
        if self._description_repeats:
            self._description_repeats -= 1
            self._publish_description()
        if self._pub_static is None:
            return
        n = self._pub_static.get_subscription_count()
        if n > self._static_subs:
            self._static_repeats = 2
        self._static_subs = n
        if self._static_repeats and self.tf is not None and self.tf.static_bytes is not None:
            self._static_repeats -= 1
            self._pub_static.publish(self.tf.static_bytes)
            self.counters['static_sent'] += 1

    def _emit_tf(self, topic: str, stamp_ns: int, data: bytes) -> None:
        if topic == qos.TF_STATIC:
            self._pub_static.publish(data)
            self.counters['static_sent'] += 1
        else:
            self._pub_tf.publish(data)

    # -- helper series ----------------------------------------------------------------------
    def _reject(self, what: str, exc: Exception) -> None:
        self.counters['rejected'] += 1
        self.last_error = f'{what} rejected: {exc}'
        self.get_logger().warning(self.last_error, throttle_duration_sec=5.0)

    def _on_imu(self, data: bytes) -> None:
        self.counters['imu'] += 1
        self._n_imu += 1
        if self._n_imu % self._divider:
            return
        try:
            stamp, q = decode_imu_orientation(data)
            out = attitude_cdr(stamp, q)
        except ValueError as exc:
            self._reject('/imu/data', exc)
            return
        self._pub_att.publish(out)

    def _on_contacts(self, data: bytes) -> None:
        self.counters['contacts'] += 1
        self._n_contacts += 1
        if self._n_contacts % self._divider:
            return
        try:
            stamp, names, positions = joint_positions(self._contacts_decoder.decode(data))
            out = on_ground_cdr(stamp, names, positions)
        except ValueError as exc:
            self._reject('/foot_contacts', exc)
            return
        self._pub_ground.publish(out)

    def _status(self):
        values = dict(self.counters)
        level, msg = diag.OK, 'publishing'
        if self.tf is not None:
            values.update({f'tf_{k}': v for k, v in self.tf.counters.items()})
            if self.tf.counters['joint_states'] == 0:
                level, msg = diag.WARN, 'no /joint_states yet'
            if self.tf.last_error:
                values['tf_last_error'] = self.tf.last_error
        else:
            msg = 'publishing /robot_description; no tf2_msgs here, /tf is made downstream'
        values['last_error'] = self.last_error
        return level, msg, values


def main(args=None):
    return run_node(StatePublisher, args)


if __name__ == '__main__':
    sys.exit(main())
