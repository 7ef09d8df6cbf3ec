"""
sim_bridge: the pybullet twin in place of the three hardware drivers; owns /clock.

Same topics as imu_driver, foot_switch_driver and servo_bus_driver (SPEC section 4).

Lockstep (default), a state machine that never blocks in a callback:

1. tick k: publish ``/clock`` = t_k, then ``/foot_contacts`` and ``/imu/data`` stamped t_k
   (contacts first: the generators use the latest contacts on each IMU sample), then
   ``/joint_states`` and ``/sim/odom``; wait.
2. a ``/foot_positions`` whose stamp is t_k arrives (subscription callback): inverse
   kinematics (core LegKinematics, as the servo driver) -> servo targets -> 5 x 1 ms of
   physics -> tick k + 1 is published from the same callback.
3. no answer within ``lockstep_deadline`` (steady clock): the last command is held, the tick
   is stepped anyway and counted missed. Before the first answer ever arrives, tick 0 is
   republished without counting (the graph is still connecting) for up to
   ``startup_grace``.

``realtime``: tick k is due at the absolute wall-clock deadline ``t0 + (k + 1) *
control_dt`` (steady clock; no drift, no per-tick sleep error; checked by a steady timer
and on every answer). A due tick whose answer is in is stepped (more than ``TIMER_SLACK``
of a period after its deadline: counted ``late_steps``), and a twin behind the wall clock
catches up as fast as the answers come; a tick still unanswered a whole period after it
was published is stepped with the latest command (``missed_ticks``). A lag beyond
``REALTIME_RESYNC_S`` (a paused process) is dropped and counted in ``overruns``. Same
seed, same commands -> same run (lockstep).

Imperfections: ``sim_config``'s ``imperfections`` are drawn once with ``seed`` (the draw is
logged at start-up and published in the ``/diagnostics`` values ``imperfection.*``, so a
bag records which robot ran); ``ideal`` turns them off (the perfect twin).

Pushes: a ``geometry_msgs/WrenchStamped`` on ``/sim/push`` (force N at the body's mass
centre, torque N m) acts for ``push_duration`` s. ``header.frame_id`` ``base_link``: body
axes at the push's start (then held fixed in the world); ``world`` or ``odom``: the world
(z up). Its stamp: zero or not later than the current tick = start at the next tick; a
later sim time = start then. Any other frame or a non-finite value is rejected and counted
(``pushes_rejected``). ``push_schedule`` holds scripted pushes, ``;``-separated
``T,FX,FY,FZ,TX,TY,TZ,DURATION[,FRAME]`` entries (the closed loop's ``--push`` format).

Scripted commands: ``cmd_schedule`` (``;``-separated ``START,END,VX,VY,WZ`` windows,
``core/command_schedule.py``) makes the twin publish ``/cmd_vel`` itself at each tick of a
window, zeros for 0.1 s after it, as a teleop would. It goes out after ``/clock`` and before
the tick's sensors, so in lockstep the motion generator has it when it computes that tick:
the same seed and schedule give the same run (a separate script node's command reaches
the graph a tick or more late, by the scheduling of the moment). Without a schedule there is
no ``/cmd_vel`` publisher here.
"""
import math
import sys
import time
from typing import Optional

from geometry_msgs.msg import PolygonStamped, Twist, WrenchStamped
from nav_msgs.msg import Odometry
import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import Imu, JointState

from ..core.command_schedule import command_at, parse_cmd_schedule
from ..core.legs import JOINT_NAMES, LEGS
from ..core.robot import load_robot_config
from ..ros import cdr
from ..ros import diagnostics as diag
from ..ros.conversions import RawDecoders
from ..ros.params import ParamBinding
from ..ros.qos import (CLOCK, CMD_VEL, FOOT_CONTACTS, FOOT_POSITIONS, IMU, JOINT_STATES,
                       RELIABLE, SENSOR, SIM_ODOM, SIM_PUSH)
from ..ros.spin import run_node
from ..sim.config import load_sim_config, SimConfig
from ..sim.world import Push, rotation_matrix, World

#: /sim/push header.frame_id -> the twin's push frame
PUSH_FRAMES = {'base_link': 'base_link', 'world': 'world', 'odom': 'world'}


def parse_push_schedule(text) -> list:
    """
    Parse ``push_schedule`` into pushes, sorted by time.

    :param text: entries separated by ``;`` (blank ones ignored), each
        ``T,FX,FY,FZ,TX,TY,TZ,DURATION[,FRAME]``; or a list of such entries.
    :raises ValueError: naming the entry (its index and text) that is malformed.
    """
    entries = text.split(';') if isinstance(text, str) else list(text)
    entries = [e for e in entries if e.strip()]
    out = []
    for i, text in enumerate(entries):
        try:
            out.append(Push.parse(text))
        except ValueError as exc:
            raise ValueError(f'sim_bridge: push_schedule[{i}]: {exc}') from None
    return sorted(out, key=lambda p: p.t_s)


def push_from_msg(msg, duration_s: float, now_s: float) -> Push:
    """
    Return a /sim/push message as a :class:`Push` (starting at its stamp, or ``now_s``).

    :raises ValueError: on an unknown frame_id or a non-finite value.
    """
    frame = PUSH_FRAMES.get(msg.header.frame_id)
    if frame is None:
        raise ValueError(f'frame_id {msg.header.frame_id!r}: expected base_link, world or '
                         'odom')
    f, m = msg.wrench.force, msg.wrench.torque
    vals = (f.x, f.y, f.z, m.x, m.y, m.z)
    if not all(math.isfinite(v) for v in vals):
        raise ValueError(f'non-finite wrench {vals}')
    stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
    return Push(max(stamp, now_s), vals[:3], vals[3:], float(duration_s), frame)


#: how often the steady-clock watchdog checks the lockstep deadline
WATCHDOG_PERIOD_S = 0.005
#: realtime: a lag behind the wall clock beyond this is dropped, not caught up
REALTIME_RESYNC_S = 0.25
#: realtime: a tick within this fraction of a period of its deadline is due
TIMER_SLACK = 0.2


def sim_config_from_values(values) -> SimConfig:
    """Build the twin's settings: ``sim_config`` file, model choice and per-value overrides."""
    cfg = load_sim_config(values['sim_config'] or None, values['trampoline'] or None)
    if values.get('ideal'):
        cfg = cfg.with_ideal(True)
    changes = {}
    for name in ('contact_threshold', 'contact_debounce'):
        if values[name] >= 0.0:
            changes[name] = float(values[name])
    imu = cfg.imu
    for name in ('gyro_noise', 'accel_noise', 'orientation_noise'):
        if values[name] >= 0.0:
            imu = type(imu)(**{**imu.__dict__, name: float(values[name])})
    servo = cfg.servo
    for name, field in (('servo_position_gain', 'position_gain'),
                        ('servo_max_torque', 'max_torque'), ('servo_max_speed', 'max_speed')):
        if values[name] >= 0.0:
            servo = type(servo)(**{**servo.__dict__, field: float(values[name])})
    if servo.position_gain <= 0.0:
        raise ValueError('sim_bridge: servo_position_gain must be > 0')
    return cfg.override(imu=imu, servo=servo, **changes)


class SimBridge(Node):
    """The twin as a node: sensors out, foot positions in, /clock owned."""

    def __init__(self, **kwargs):
        super().__init__('sim_bridge', **kwargs)
        self._decode = RawDecoders()
        self.binding = ParamBinding(self, 'sim_bridge', self._params_changed)
        v = self.binding.values
        # the schedules first: a malformed one stops the node before pybullet connects
        self._pushes = parse_push_schedule(v['push_schedule'])
        self._cmd_windows = parse_cmd_schedule(v['cmd_schedule'])
        self.robot = load_robot_config(v['robot_config'] or None)
        self.cfg = sim_config_from_values(v)
        self.world = World(self.robot, self.cfg, seed=v['seed'], gui=v['gui'])
        self.dt_ns = int(round(self.cfg.control_dt * 1e9))
        self.realtime = bool(v['realtime'])
        self.deadline_s = float(v['lockstep_deadline'])
        self.grace_s = float(v['startup_grace'])
        self.min_imu_subscribers = int(v['min_imu_subscribers'])
        self.max_duration = float(v['max_duration'])
        self.frame_imu = v['imu_frame_id']
        self.push_duration = float(v['push_duration'])
        self.cmd_published = 0
        self.pushes_applied = 0
        self.pushes_rejected = 0
        self.last_push = ''
        self._imp_values = self.world.imp.as_values()
        self.ticks = 0              # ticks stepped
        self.missed_ticks = 0
        self.late_steps = 0         # realtime: stepped > TIMER_SLACK after the deadline
        self.overruns = 0           # realtime: lag dropped (the process was suspended)
        self.answered_ticks = 0
        self.rejected = 0
        self.stale_answers = 0
        self.last_error = ''
        self._k = 0                 # index of the tick being served (t_k = k * dt)
        self._waiting = False
        self._sent_at = 0.0         # steady time the current tick was published
        self._connected = False     # the first matching answer has arrived
        self._t_start = time.monotonic()
        self._wall_first: Optional[float] = None
        self._latest_cmd: Optional[np.ndarray] = None
        self._latest_cmd_ns: Optional[int] = None
        self._finished = False
        self._closed = False

        self._pub_clock = self.create_publisher(ClockMsg, CLOCK, RELIABLE)
        self._pub_imu = self.create_publisher(Imu, IMU, SENSOR)
        self._pub_contacts = self.create_publisher(JointState, FOOT_CONTACTS, SENSOR)
        self._pub_joints = self.create_publisher(JointState, JOINT_STATES, RELIABLE)
        self._pub_odom = self.create_publisher(Odometry, SIM_ODOM, RELIABLE)
        self._pub_cmd = (self.create_publisher(Twist, CMD_VEL, RELIABLE)
                         if self._cmd_windows else None)
        # The per-tick messages go out and come in serialized (ros/cdr.py): rclpy's
        # per-field conversion was a large share of each lockstep tick.
        self._enc_imu = cdr.ImuEncoder(self.frame_imu)
        self._enc_contacts = cdr.JointStateEncoder(LEGS)
        self._enc_joints = cdr.JointStateEncoder(JOINT_NAMES)
        self._enc_odom = cdr.OdometryEncoder('odom', 'base_link')
        self.create_subscription(PolygonStamped, FOOT_POSITIONS, self._on_feet, RELIABLE,
                                 raw=True)
        self.create_subscription(WrenchStamped, SIM_PUSH, self._on_push, RELIABLE)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        period = self.cfg.control_dt if self.realtime else WATCHDOG_PERIOD_S
        self._timer = self.create_timer(period, self._on_timer, clock=steady)
        self.diagnostics = diag.Diagnostics(self, 'twin', self.status)
        self.get_logger().info(
            f'twin: trampoline {self.cfg.trampoline.model}, '
            f'{"realtime" if self.realtime else "lockstep"}, '
            f'{"GUI" if self.world.gui else "DIRECT"}, seed {v["seed"]}, '
            f'{len(self._pushes)} scheduled pushes, {len(self._cmd_windows)} scheduled '
            'command windows')
        self.get_logger().info(self.world.imp.summary())

    # -- properties polled by `trampoline run` ---------------------------------------------
    @property
    def sim_time_s(self) -> float:
        """Simulated time of the current tick, s."""
        return self._k * self.dt_ns * 1e-9

    @property
    def tipped(self) -> bool:
        """Ground truth: |roll| or |pitch| over the tip angle, or the body touched down."""
        return bool(self.world.tipped) if self.world is not None else False

    @property
    def rtf(self) -> float:
        """Real-time factor: simulated time / wall time since the first tick."""
        if self._wall_first is None:
            return 0.0
        wall = time.monotonic() - self._wall_first
        return self.sim_time_s / wall if wall > 0 else 0.0

    @property
    def finished(self) -> bool:
        """True once ``max_duration`` of simulated time has been stepped."""
        return self._finished

    def status(self):
        """Diagnostics: (level, message, values)."""
        level = diag.OK
        msg = 'running'
        if self.tipped:
            level, msg = diag.WARN, f'tipped at {self.world.tip_time:.2f} s'
        elif not self._connected and not self.realtime:
            level, msg = diag.WARN, 'waiting for /foot_positions'
        elif self.missed_ticks:
            msg = f'running, {self.missed_ticks} missed ticks'
        return level, msg, {
            'ticks': self.ticks, 'missed_ticks': self.missed_ticks,
            'late_steps': self.late_steps, 'overruns': self.overruns,
            'answered_ticks': self.answered_ticks, 'rejected_commands': self.rejected,
            'stale_answers': self.stale_answers, 'rtf': self.rtf,
            'sim_time_s': self.sim_time_s, 'tipped': self.tipped,
            'model': self.cfg.trampoline.model,
            'mode': 'realtime' if self.realtime else 'lockstep', 'last_error': self.last_error,
            'pushes_applied': self.pushes_applied, 'pushes_rejected': self.pushes_rejected,
            'pushes_pending': len(self._pushes), 'last_push': self.last_push,
            'cmd_published': self.cmd_published,
            'ideal': self.world.ideal, **self._imp_values}

    def _params_changed(self, values):
        raise ValueError('sim_bridge parameters cannot change at run time; restart the node')

    # -- lockstep machine --------------------------------------------------------------------
    def _t_ns(self) -> int:
        return self._k * self.dt_ns

    def _graph_ready(self) -> bool:
        return (self.count_publishers(FOOT_POSITIONS) > 0
                and self._pub_imu.get_subscription_count() >= self.min_imu_subscribers)

    def _on_timer(self) -> None:
        if self._finished or self._closed:
            return
        now = time.monotonic()
        if self.realtime:
            if self._wall_first is None:
                self._wall_first = self._timer_phase(now)
                self._publish_tick()
                return
            self._realtime_advance(now)
            return
        if not self._waiting:
            if not self._connected and not self._graph_ready() \
                    and now - self._t_start < self.grace_s:
                return
            self._publish_tick()
            return
        if now - self._sent_at < self.deadline_s:
            return
        if not self._connected:
            if now - self._t_start < self.grace_s:
                self._publish_tick()  # republish tick 0 while the graph connects
                return
            self._connected = True  # grace over: run open loop, counting misses
        self.missed_ticks += 1
        self._step()
        self._publish_tick()

    def _on_feet(self, buf: bytes) -> None:
        try:
            ns, _, feet = self._decode.polygon(buf)
        except ValueError as exc:
            self.rejected += 1
            self.last_error = f'/foot_positions rejected: {exc}'
            self.get_logger().warn(self.last_error, throttle_duration_sec=1.0)
            return
        if self._finished or self._closed:
            return
        if self.realtime:
            self._latest_cmd, self._latest_cmd_ns = feet, ns
            self.world.command(feet)
            if self._wall_first is not None:
                self._realtime_advance(time.monotonic())
            return
        if not self._waiting or ns != self._t_ns():
            self.stale_answers += 1  # a late answer to a missed tick: ignored
            return
        self._latest_cmd, self._latest_cmd_ns = feet, ns
        self.world.command(feet)
        self._connected = True
        self.answered_ticks += 1
        self._step()
        self._publish_tick()

    def _on_push(self, msg) -> None:
        try:
            push = push_from_msg(msg, self.push_duration, self.sim_time_s)
        except ValueError as exc:
            self.pushes_rejected += 1
            self.last_error = f'/sim/push rejected: {exc}'
            self.get_logger().warn(self.last_error, throttle_duration_sec=1.0)
            return
        self._pushes.append(push)
        self._pushes.sort(key=lambda p: p.t_s)

    def _start_pushes(self) -> None:
        """Start every push due at the current tick (before it is stepped)."""
        t = self.sim_time_s
        while self._pushes and self._pushes[0].t_s <= t + 1e-9:
            p = self._pushes.pop(0)
            self.world.start_push(p)
            self.pushes_applied += 1
            self.last_push = (f't {t:.3f} s {p.frame} force {list(p.force)} N torque '
                              f'{list(p.torque)} N m for {p.duration_s} s')
            self.get_logger().info(f'push: {self.last_push}')

    def _realtime_advance(self, now: float) -> None:
        """Step every tick that is due by the wall clock (see the module docstring)."""
        dt = self.dt_ns * 1e-9
        lag = now - (self._wall_first + (self._k + 1) * dt)     # past the current deadline
        if lag > REALTIME_RESYNC_S:
            self.overruns += 1
            self._wall_first = self._timer_phase(now) - (self._k + 1) * dt   # drop the lag
            lag = now - (self._wall_first + (self._k + 1) * dt)
        while lag > -TIMER_SLACK * dt and not (self._finished or self._closed):
            if self._latest_cmd_ns == self._t_ns():
                if lag > TIMER_SLACK * dt:
                    # the answer came (or this process ran) well after the deadline; the
                    # timer's own wake-up just after it is not late
                    self.late_steps += 1
            elif now - self._sent_at >= dt:
                self.missed_ticks += 1                          # a period unanswered
            else:
                return                                          # wait for the answer
            self._step()
            self._publish_tick()
            lag -= dt

    def _timer_phase(self, now: float) -> float:
        """
        Return when the steady timer was due last (it was due at ``now`` when on time).

        The deadlines are laid on the timer's own schedule: anchored at a callback that
        came late instead, every later callback would come before its deadline by that much,
        and each tick would wait for the next callback, most of a period after it.
        """
        left = self._timer.time_until_next_call()
        if left is None:
            return now
        return now + left * 1e-9 - self.dt_ns * 1e-9

    def _step(self) -> None:
        self._waiting = False
        if self._pushes:
            self._start_pushes()
        self.world.step_tick()
        self.ticks += 1
        self._k += 1
        if self.max_duration > 0 and self.sim_time_s >= self.max_duration - 1e-9:
            self._finished = True

    # -- publishing --------------------------------------------------------------------------
    def _publish_tick(self) -> None:
        if self._finished or self._closed:
            return
        if self._wall_first is None:
            self._wall_first = time.monotonic()
        s = self.world.sense()
        sec, nsec = cdr.split_ns(self._t_ns())
        self._pub_clock.publish(cdr.encode_clock(sec, nsec))
        if self._pub_cmd is not None:
            self._publish_scheduled_cmd()
        self._pub_contacts.publish(self._enc_contacts.encode(
            sec, nsec, [1.0 if c else 0.0 for c in s.contacts],
            (), s.forces.tolist() if s.forces is not None else ()))
        self._pub_imu.publish(self._enc_imu.encode(sec, nsec, s.quat.tolist(), s.gyro.tolist(),
                                                   s.accel.tolist()))
        self._pub_joints.publish(self._enc_joints.encode(sec, nsec, s.q.tolist(),
                                                         s.qd.tolist(), s.tau.tolist()))
        q = s.true_quat
        v_body = rotation_matrix(q).T @ s.vel  # nav_msgs: twist in child_frame_id
        self._pub_odom.publish(self._enc_odom.encode(sec, nsec, s.pos.tolist(), q.tolist(),
                                                     v_body.tolist(), s.true_gyro.tolist()))
        self._waiting = True
        self._sent_at = time.monotonic()

    def _publish_scheduled_cmd(self) -> None:
        """Publish the ``cmd_schedule`` command of the current tick, if any."""
        cmd = command_at(self._cmd_windows, self.sim_time_s)
        if cmd is None:
            return
        vx, vy, wz = cmd
        self._pub_cmd.publish(cdr.encode_twist(vx, vy, 0.0, 0.0, 0.0, wz))
        self.cmd_published += 1

    def close(self) -> None:
        """Stop stepping and disconnect the physics (idempotent)."""
        if self._closed:
            return
        self._closed = True
        try:
            self._timer.cancel()
        except Exception:  # noqa: BLE001 - the node may already be destroyed
            pass
        if self.world is not None:
            self.world.close()


def main(args=None):
    return run_node(lambda: SimBridge(), args)


if __name__ == '__main__':
    sys.exit(main())
