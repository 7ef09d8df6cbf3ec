"""
Parameter table of ``sim_bridge`` (the pybullet twin standing in for the three drivers).

The physical model (trampoline, servo, IMU noise) lives in ``config/sim.yaml`` (the
``sim_config`` file); the numeric parameters below marked "< 0 = sim.yaml" override one
value of that file when set to 0 or more. ``core/params.py`` adds :data:`TABLES` to ``NODE_SPECS``.
"""
from typing import Tuple

from .param_spec import ParamSpec

MODEL_CHOICES = ('', 'pair', 'plate', 'tilt', 'quad')

SIM_BRIDGE: Tuple[ParamSpec, ...] = (
    ParamSpec('sim_config', '', 'path of sim.yaml (trampoline models, servo and IMU model); '
              'empty = the shipped config/sim.yaml', kind='string'),
    ParamSpec('robot_config', '', 'path of robot.yaml (geometry for the URDF and the IK); '
              'empty = the shipped config/robot.yaml', kind='string'),
    ParamSpec('trampoline', '', 'trampoline model: pair, plate, tilt, quad; empty = '
              'sim.trampoline of sim_config', kind='string', choices=MODEL_CHOICES),
    ParamSpec('seed', 0, 'seed of the imperfection draw and the sensor noise (same seed, '
              'same run)', '', 0, 2 ** 31 - 1, kind='int'),
    ParamSpec('ideal', False, "the perfect twin: no imperfections (sim.yaml's "
              '`imperfections` ignored, as with its `ideal: true`)', kind='bool'),
    ParamSpec('push_duration', 0.1, 'how long a /sim/push wrench acts on the body', 's',
              0.001, 10.0),
    ParamSpec('push_schedule', '', "scripted pushes separated by ';', each 'T,FX,FY,FZ,TX,TY,"
              "TZ,DURATION[,FRAME]' (sim time s, N, N m, s; FRAME world (default) or "
              'base_link); empty = none', kind='string'),
    ParamSpec('cmd_schedule', '', "scripted /cmd_vel windows separated by ';', each "
              "'START,END,VX,VY,WZ' (sim time s, m/s, rad/s): published by the twin at each "
              'tick inside a window, before the sensors (deterministic in lockstep), zeros '
              'for 0.1 s after; empty = none (no /cmd_vel publisher)', kind='string',
              read_only=True),
    ParamSpec('realtime', False, 'pace the simulation to the wall clock and apply the latest '
              '/foot_positions (no lockstep)', kind='bool'),
    ParamSpec('gui', False, 'open the pybullet GUI where a display exists (DIRECT otherwise)',
              kind='bool'),
    ParamSpec('lockstep_deadline', 0.2, 'lockstep: wall time to wait for the /foot_positions '
              'of a tick; then the last command is held, the tick stepped and counted missed',
              's', 0.001, 60.0),
    ParamSpec('startup_grace', 10.0, 'lockstep: before the first answer, republish tick 0 '
              'without counting misses for up to this long (wall) while the graph connects',
              's', 0.0, 600.0),
    ParamSpec('min_imu_subscribers', 1, 'lockstep: wait (within startup_grace) until this '
              'many /imu/data subscriptions are matched before the first tick, so observers '
              'in other processes (a recorder, `trampoline run`) see the run from t = 0 (in '
              'one `trampoline run` process the three generators share one)', '',
              0, 100, kind='int'),
    ParamSpec('max_duration', 0.0, 'stop stepping at this simulated time (0 = never)', 's',
              0.0, 1e6),
    ParamSpec('contact_threshold', -1.0, 'foot switch: normal force above this is contact; '
              '< 0 = sim.yaml', 'N', -1.0, 1000.0),
    ParamSpec('contact_debounce', -1.0, 'foot switch debounce; < 0 = sim.yaml', 's', -1.0,
              0.1),
    ParamSpec('gyro_noise', -1.0, 'IMU gyro white noise std; < 0 = sim.yaml', 'rad/s', -1.0,
              10.0),
    ParamSpec('accel_noise', -1.0, 'IMU accelerometer white noise std; < 0 = sim.yaml',
              'm/s^2', -1.0, 100.0),
    ParamSpec('orientation_noise', -1.0, 'IMU orientation noise std (small-angle); < 0 = '
              'sim.yaml', 'rad', -1.0, 1.0),
    ParamSpec('servo_position_gain', -1.0, 'servo model position gain (pybullet '
              'POSITION_CONTROL Kp); < 0 = sim.yaml', '', -1.0, 10.0),
    ParamSpec('servo_max_torque', -1.0, 'servo torque limit; < 0 = sim.yaml (0 there = '
              'robot.yaml)', 'N m', -1.0, 1000.0),
    ParamSpec('servo_max_speed', -1.0, 'servo speed limit; < 0 = sim.yaml (0 there = '
              'robot.yaml)', 'rad/s', -1.0, 1000.0),
    ParamSpec('imu_frame_id', 'imu_link', 'frame_id of /imu/data', kind='string'),
)

TABLES = {'sim_bridge': SIM_BRIDGE}
