"""
The twin's world: the generated robot on a trampoline model, stepped at 1 kHz.

One :class:`World` owns one pybullet client (DIRECT, or GUI on request). A control tick is
``sim.substeps`` physics steps (5 x 1 ms): :meth:`World.sense` returns the sensors at the
current time t_k, :meth:`World.command` sets the 12 servo targets from base_link foot
positions (the same :class:`~trampoline_quadruped.core.kinematics.LegKinematics` the servo
driver uses), :meth:`World.step_tick` advances to t_k + control_dt. Same seed and the same
command sequence -> the same trajectory.

Sensor conventions (SPEC section 2): orientation (x, y, z, w) of base_link in the world
(z up); ``gyro`` body-frame angular velocity (rad/s); ``accel`` body-frame specific force
(m/s^2, +g on z at rest); ``forces`` (4,) contact normal force per foot (N, mean over the
tick's physics steps) and ``contacts`` the foot switches: force > ``contact_threshold`` at
each physics step, a change reported once it has lasted ``contact_debounce``.
"""
from dataclasses import dataclass
import math
import os
import tempfile
from typing import Optional, Sequence

import numpy as np
import pybullet
from pybullet_utils import bullet_client

from .config import ServoConfig, SimConfig
from .trampoline import Bed
from .urdf import joint_names, robot_urdf
from ..core.attitude import quat_to_rpy
from ..core.kinematics import LegKinematics
from ..core.robot import RobotConfig


class _CachedClient(bullet_client.BulletClient):
    """
    A BulletClient that binds each pybullet function to its client once.

    ``BulletClient.__getattr__`` builds a new ``functools.partial`` (and calls
    ``inspect.isbuiltin``) on every attribute access: about 45 accesses per control tick,
    a tenth of the physics tick's time measured with cProfile. The bound partials (and the
    module's constants) never change for one client, so they are cached on the instance.
    """

    def __getattr__(self, name):
        attr = super().__getattr__(name)
        if not name.startswith('_'):
            self.__dict__[name] = attr
        return attr


@dataclass(frozen=True)
class Sensors:
    """
    Everything the twin measures at one instant.

    ``t`` s; ``quat`` (4,) x, y, z, w; ``gyro`` (3,) rad/s body frame; ``accel`` (3,) m/s^2
    body frame; ``contacts`` (4,) bool and ``forces`` (4,) N in leg order; ``q``, ``qd``,
    ``tau`` (12,) joint angles rad, rates rad/s, motor torques N m in JOINT_NAMES order;
    ``pos`` (3,) m and ``vel`` (3,) m/s of base_link in the world (ground truth);
    ``rpy`` (3,) rad of the true orientation.
    """

    t: float
    quat: np.ndarray
    gyro: np.ndarray
    accel: np.ndarray
    contacts: np.ndarray
    forces: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    tau: np.ndarray
    pos: np.ndarray
    vel: np.ndarray
    rpy: np.ndarray
    true_quat: np.ndarray
    true_gyro: np.ndarray


def rotation_matrix(quat) -> np.ndarray:
    """Rotation matrix (3, 3) of a quaternion (x, y, z, w): body -> world."""
    x, y, z, w = quat
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def _quat_mul(a, b) -> np.ndarray:
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return np.array([aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw,
                     aw * bw - ax * bx - ay * by - az * bz])


class World:
    """
    Robot + trampoline + physics of one twin run.

    :param robot: geometry (``robot.yaml``); the URDF is generated from it.
    :param cfg: twin settings (``sim.yaml``).
    :param seed: seeds the IMU noise (physics itself is deterministic).
    :param gui: open the pybullet GUI (falls back to DIRECT without a display).
    """

    def __init__(self, robot: RobotConfig, cfg: SimConfig, seed: int = 0, gui: bool = False):
        self.robot = robot
        self.cfg = cfg
        self.kin = LegKinematics(robot)
        self.rng = np.random.default_rng(seed)
        mode = pybullet.DIRECT
        self.gui = bool(gui and os.environ.get('DISPLAY'))
        if self.gui:
            mode = pybullet.GUI
        self.pb = _CachedClient(connection_mode=mode)
        pb = self.pb
        pb.resetSimulation()
        pb.setTimeStep(cfg.physics_dt)
        pb.setGravity(0.0, 0.0, -cfg.gravity)
        pb.setPhysicsEngineParameter(numSolverIterations=cfg.solver_iterations,
                                     deterministicOverlappingPairs=1)
        floor = pb.createCollisionShape(pb.GEOM_PLANE)
        self.floor = pb.createMultiBody(0.0, floor, -1, [0.0, 0.0, cfg.floor_z])
        self.bed = Bed(pb, cfg, robot.hips[:, :2])
        self._load_robot()
        self.servo = cfg.servo
        self.max_torque = cfg.servo.max_torque or robot.servo_max_torque
        self.max_speed = cfg.servo.max_speed or robot.servo_max_speed
        self.ticks = 0
        self.t = 0.0
        self._t_phys = 0.0
        self._push_until = 0.0
        self._push_torque = (0.0, 0.0, 0.0)
        self._push_force = [0.0, 0.0, 0.0]
        self._push_force_steps = 0
        self.switch = np.zeros(4, bool)
        self._pending = np.full(4, -1.0)
        self.forces = np.zeros(4)
        self.q_target = self.kin.inverse(robot.nominal_stance).q.reshape(-1)
        self.clamped = np.zeros(4, bool)
        self._body_contact = False
        self._prev_vel = np.zeros(3)
        self._accel_world = np.zeros(3)
        self.tipped = False
        self.tip_time: Optional[float] = None
        self._stand_pose()

    # -- construction ------------------------------------------------------------------------
    def _load_robot(self) -> None:
        pb = self.pb
        text = robot_urdf(self.robot)
        fd, path = tempfile.mkstemp(suffix='.urdf', prefix='trampoline_quadruped_')
        try:
            with os.fdopen(fd, 'w') as f:
                f.write(text)
            self.body = pb.loadURDF(path, [0, 0, 0.3], flags=pb.URDF_USE_INERTIA_FROM_FILE)
        finally:
            os.unlink(path)
        index = {}
        for j in range(pb.getNumJoints(self.body)):
            info = pb.getJointInfo(self.body, j)
            index[info[1].decode()] = j
            index['link:' + info[12].decode()] = j
        self.joint_ids = [index[n] for n in joint_names()]
        self.foot_links = [index[f'link:{leg}_foot'] for leg in ('LF', 'RF', 'LH', 'RH')]
        self._foot_of_link = {link: i for i, link in enumerate(self.foot_links)}
        pb.changeDynamics(self.body, -1, linearDamping=0.0, angularDamping=0.0)
        for j in range(pb.getNumJoints(self.body)):
            pb.changeDynamics(self.body, j, linearDamping=0.0, angularDamping=0.0,
                              jointDamping=0.0)
        for link in self.foot_links:
            pb.changeDynamics(self.body, link, lateralFriction=self.cfg.friction)

    def _stand_pose(self) -> None:
        """Put the robot standing on the unloaded bed (feet start_clearance above it)."""
        pb = self.pb
        q = self.q_target
        for jid, qi in zip(self.joint_ids, q):
            pb.resetJointState(self.body, jid, float(qi), 0.0)
        z = self.robot.foot_radius - self.robot.stance_z + self.cfg.start_clearance
        pb.resetBasePositionAndOrientation(self.body, [0.0, 0.0, z], [0, 0, 0, 1])
        pb.resetBaseVelocity(self.body, [0, 0, 0], [0, 0, 0])
        self._apply_servos()

    # -- servos ------------------------------------------------------------------------------
    def set_servo(self, servo: ServoConfig) -> None:
        """Replace the servo model (gains and limits; 0 limits = robot.yaml)."""
        self.servo = servo
        self.max_torque = servo.max_torque or self.robot.servo_max_torque
        self.max_speed = servo.max_speed or self.robot.servo_max_speed
        self._apply_servos()

    def _apply_servos(self) -> None:
        pb = self.pb
        for jid, qi in zip(self.joint_ids, self.q_target):
            pb.setJointMotorControl2(
                self.body, jid, pb.POSITION_CONTROL, targetPosition=float(qi),
                targetVelocity=0.0, force=self.max_torque,
                positionGain=self.servo.position_gain, velocityGain=self.servo.velocity_gain,
                maxVelocity=self.max_speed)

    def command(self, feet) -> np.ndarray:
        """
        Servo targets from foot positions through the inverse kinematics.

        :param feet: (4, 3) foot-sphere centres in base_link, m.
        :returns: the (4, 3) joint targets, rad (clamped legs flagged in ``self.clamped``).
        :raises ValueError: on a wrong shape or non-finite input (targets unchanged).
        """
        ik = self.kin.inverse(feet)
        self.q_target = ik.q.reshape(-1)
        self.clamped = ik.clamped
        self._apply_servos()
        return ik.q

    def command_joints(self, q) -> None:
        """Set the 12 servo targets directly (rad, JOINT_NAMES order)."""
        q = np.asarray(q, dtype=float).reshape(-1)
        if q.shape != (12,) or not np.all(np.isfinite(q)):
            raise ValueError('joint targets: expected 12 finite angles')
        self.q_target = q
        self._apply_servos()

    # -- stepping ----------------------------------------------------------------------------
    def step_tick(self) -> None:
        """Advance one control tick (``cfg.substeps`` physics steps)."""
        pb = self.pb
        n = self.cfg.substeps
        acc = [0.0, 0.0, 0.0, 0.0]
        body_contact = False
        v0 = np.array(pb.getBaseVelocity(self.body)[0])
        thr = self.cfg.contact_threshold
        hold = self.cfg.contact_debounce - 1e-9
        dt = self.cfg.physics_dt
        # Plain lists inside the substep loop (numpy scalar indexing was most of its
        # Python time); the arrays are written back once per tick.
        switch, pending = self.switch.tolist(), self._pending.tolist()
        foot_of_link = self._foot_of_link
        t_phys = self._t_phys
        body = self.body
        for _ in range(n):
            if self._push_force_steps > 0:  # cleared by each stepSimulation: every step
                self._push_force_steps -= 1
                pb.applyExternalForce(self.body, -1, self._push_force,
                                      pb.getBasePositionAndOrientation(self.body)[0],
                                      pb.WORLD_FRAME)
            self.bed.apply_springs()
            if self._push_until > t_phys:
                pb.applyExternalTorque(body, -1, list(self._push_torque), pb.WORLD_FRAME)
            pb.stepSimulation()
            t_phys += dt
            step_f = [0.0, 0.0, 0.0, 0.0]
            for pt in pb.getContactPoints(bodyA=body):
                leg = foot_of_link.get(pt[3])
                if leg is not None:
                    step_f[leg] += pt[9]
                elif pt[3] == -1:
                    body_contact = True
            for i in range(4):
                f = step_f[i]
                acc[i] += f
                # the switch: raw = force over the threshold; a change is reported once the
                # new raw state has lasted ``contact_debounce``
                raw = f > thr
                if raw == switch[i]:
                    pending[i] = -1.0
                elif pending[i] < 0.0:
                    pending[i] = t_phys
                if pending[i] >= 0.0 and t_phys - pending[i] >= hold:
                    switch[i] = raw
                    pending[i] = -1.0
        self._t_phys = t_phys
        self.switch[:] = switch
        self._pending[:] = pending
        self.forces = np.array(acc) / n
        self._body_contact = body_contact
        v1 = np.array(pb.getBaseVelocity(self.body)[0])
        self._accel_world = (v1 - v0) / (n * self.cfg.physics_dt)
        self.ticks += 1
        self.t = self.ticks * self.cfg.control_dt
        pos, quat = pb.getBasePositionAndOrientation(self.body)
        roll, pitch, yaw = quat_to_rpy(quat)
        if not self.tipped and (abs(roll) > self.cfg.tip_angle or abs(pitch) > self.cfg.tip_angle
                                or body_contact):
            self.tipped = True
            self.tip_time = self.t
        self.bed.recentre(self.body, pos[:2], yaw)

    def step_ticks(self, n: int) -> None:
        """Advance ``n`` control ticks with the current servo targets."""
        for _ in range(int(n)):
            self.step_tick()

    # -- sensing -----------------------------------------------------------------------------
    def sense(self) -> Sensors:
        """Read the sensors at the current time (IMU with noise, contacts, joints, truth)."""
        pb = self.pb
        pos, quat = pb.getBasePositionAndOrientation(self.body)
        lin, ang = pb.getBaseVelocity(self.body)
        quat = np.array(quat)
        r = rotation_matrix(quat)
        gyro_true = r.T @ np.array(ang)
        accel = r.T @ (self._accel_world + np.array([0.0, 0.0, self.cfg.gravity]))
        imu = self.cfg.imu
        gyro = gyro_true + np.array(imu.gyro_bias)
        if imu.gyro_noise > 0:
            gyro = gyro + self.rng.normal(0.0, imu.gyro_noise, 3)
        if imu.accel_noise > 0:
            accel = accel + self.rng.normal(0.0, imu.accel_noise, 3)
        q_meas = quat
        if imu.orientation_noise > 0:
            d = self.rng.normal(0.0, imu.orientation_noise, 3)
            dq = np.array([d[0] / 2, d[1] / 2, d[2] / 2, 1.0])
            q_meas = _quat_mul(quat, dq / np.linalg.norm(dq))
        states = pb.getJointStates(self.body, self.joint_ids)
        return Sensors(
            t=self.t, quat=q_meas, gyro=gyro, accel=accel,
            contacts=self.switch.copy(), forces=self.forces.copy(),
            q=np.array([s[0] for s in states]), qd=np.array([s[1] for s in states]),
            tau=np.array([s[3] for s in states]), pos=np.array(pos), vel=np.array(lin),
            rpy=np.array(quat_to_rpy(quat)), true_quat=quat, true_gyro=gyro_true)

    # -- test helpers ------------------------------------------------------------------------
    def set_base_state(self, pos: Optional[Sequence[float]] = None,
                       quat: Optional[Sequence[float]] = None,
                       vel: Optional[Sequence[float]] = None,
                       ang_vel: Optional[Sequence[float]] = None) -> None:
        """Teleport the base (world frame position m, quat xyzw, velocities m/s, rad/s)."""
        pb = self.pb
        p0, q0 = pb.getBasePositionAndOrientation(self.body)
        v0, w0 = pb.getBaseVelocity(self.body)
        pb.resetBasePositionAndOrientation(self.body, list(pos if pos is not None else p0),
                                           list(quat if quat is not None else q0))
        pb.resetBaseVelocity(self.body, list(vel if vel is not None else v0),
                             list(ang_vel if ang_vel is not None else w0))

    def push(self, torque_xyz: Sequence[float], duration_s: float,
             force_xyz: Sequence[float] = (0.0, 0.0, 0.0)) -> None:
        """
        Apply a world-frame wrench to the base at every physics step of the next ``duration_s``.

        :param torque_xyz: torque, N m, world frame.
        :param duration_s: s; a push replaces one still running.
        :param force_xyz: force, N, world frame, at the base's centre of mass.
        """
        self._push_torque = tuple(float(v) for v in torque_xyz)
        self._push_until = self._t_phys + float(duration_s)
        self._push_force = [float(v) for v in force_xyz]
        steps = int(math.ceil(float(duration_s) / self.cfg.physics_dt - 1e-9))
        self._push_force_steps = steps if any(self._push_force) else 0

    def kick_pitch(self, dpitch: float) -> None:
        """Rotate the base by ``dpitch`` rad about its body y axis (a pitch disturbance)."""
        pos, quat = self.pb.getBasePositionAndOrientation(self.body)
        dq = np.array([0.0, math.sin(dpitch / 2), 0.0, math.cos(dpitch / 2)])
        self.set_base_state(quat=_quat_mul(np.array(quat), dq))

    def close(self) -> None:
        """Disconnect the physics client (idempotent)."""
        pb = getattr(self, 'pb', None)
        if pb is not None:
            try:
                pb.disconnect()
            except pybullet.error:
                pass
            self.pb = None

    def __del__(self):
        self.close()
