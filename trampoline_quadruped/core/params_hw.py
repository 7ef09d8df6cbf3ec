"""
Parameter tables of the hardware drivers (imu_driver, foot_switch_driver, servo_bus_driver).

``core/params.py`` adds :data:`TABLES` to ``NODE_SPECS``.
"""
from typing import Tuple

from .param_spec import ParamSpec

_PORT_DOC = 'pyserial port or URL (/dev/ttyUSB0, /dev/serial/by-id/..., socket://h:p, loop://)'

IMU_DRIVER: Tuple[ParamSpec, ...] = (
    ParamSpec('port', '/dev/ttyUSB0', f'IMU serial port: {_PORT_DOC}', kind='string'),
    ParamSpec('baud', 115200, 'IMU serial baud rate', 'bit/s', 4800, 921600, kind='int'),
    ParamSpec('configure_device', False, 'on each connect, send the WitMotion unlock, output '
              'content (acc, gyro, quaternion/angles), rate and save commands', kind='bool'),
    ParamSpec('device_rate', 200.0, 'output rate to configure (WitMotion RRATE values: 0.2 '
              '.. 200 Hz)', 'Hz', 0.2, 200.0),
    ParamSpec('device_baud', 0, 'baud to configure on the device (0 = leave it); reconnect '
              'with the new baud afterwards', 'bit/s', 0, 921600, kind='int'),
    ParamSpec('orientation_source', 'quaternion', 'orientation from the 0x59 quaternion or '
              'the 0x53 Euler angles frame', kind='string', choices=('quaternion', 'angles')),
    ParamSpec('mount_roll', 0.0, 'sensor frame in imu_link: roll (intrinsic Z-Y-X), REP-103',
              'rad', -3.15, 3.15),
    ParamSpec('mount_pitch', 0.0, 'sensor frame in imu_link: pitch', 'rad', -3.15, 3.15),
    ParamSpec('mount_yaw', 0.0, 'sensor frame in imu_link: yaw', 'rad', -3.15, 3.15),
    ParamSpec('orientation_variance', 0.0, 'diagonal of orientation_covariance; 0 = unknown '
              '(all zeros, per Imu.msg)', 'rad^2', 0.0, 10.0),
    ParamSpec('angular_velocity_variance', 0.0, 'diagonal of angular_velocity_covariance; '
              '0 = unknown', '(rad/s)^2', 0.0, 10.0),
    ParamSpec('linear_acceleration_variance', 0.0, 'diagonal of '
              'linear_acceleration_covariance; 0 = unknown', '(m/s^2)^2', 0.0, 100.0),
    ParamSpec('frame_id', 'imu_link', 'frame_id of /imu/data', kind='string'),
    ParamSpec('stale_timeout', 0.05, 'no complete sample for this long -> ERROR on '
              '/diagnostics', 's', 0.005, 10.0),
)

FOOT_SWITCH_DRIVER: Tuple[ParamSpec, ...] = (
    ParamSpec('port', '/dev/ttyACM0', f'foot-switch board port: {_PORT_DOC}', kind='string'),
    ParamSpec('baud', 115200, 'board serial baud rate', 'bit/s', 9600, 4000000, kind='int'),
    ParamSpec('board_rate', 1000.0, 'frame rate of the board: the debounce clock is the '
              'sequence number times 1/board_rate, immune to USB batching', 'Hz', 10.0,
              20000.0),
    ParamSpec('debounce', 0.005, 'a switch must read a new state continuously this long '
              'before the contact changes (0 = off)', 's', 0.0, 0.2),
    ParamSpec('publish_rate', 200.0, 'periodic /foot_contacts rate (changes are also '
              'published at once)', 'Hz', 1.0, 2000.0),
    ParamSpec('stale_timeout', 0.05, 'no frame for this long -> stop publishing, ERROR on '
              '/diagnostics', 's', 0.005, 10.0),
    ParamSpec('freeze_timeout', 0.05, 'frames keep coming but their sequence counter has not '
              'advanced for this long (a frozen board resending one frame) -> stop '
              'publishing, ERROR on /diagnostics; the next advancing frame recovers', 's',
              0.002, 10.0),
)

SERVO_BUS_DRIVER: Tuple[ParamSpec, ...] = (
    ParamSpec('port', '/dev/ttyUSB1', f'servo bus port: {_PORT_DOC}', kind='string'),
    ParamSpec('baud', 1000000, 'bus baud rate (1-4 Mbps for a 5 ms tick)', 'bit/s', 9600,
              4500000, kind='int'),
    ParamSpec('protocol', '', 'servo protocol; empty = servos.protocol of robot.yaml',
              kind='string', choices=('', 'dynamixel2', 'feetech_sts')),
    ParamSpec('tick_rate', 200.0, 'bus loop rate: one Sync Write of 12 goals per tick',
              'Hz', 10.0, 1000.0),
    ParamSpec('read_decimation', 4, 'the Sync Read of present state is split into this many '
              'groups, one group per tick (full state at tick_rate / read_decimation); see '
              'docs/hardware.md for the bus budget', '', 1, 12, kind='int'),
    ParamSpec('response_timeout', 0.002, 'extra wait for Sync Read answers beyond their '
              'computed bus time', 's', 0.0002, 0.1),
    ParamSpec('command_timeout', 0.1, 'no valid /foot_positions for this long -> torque '
              'off, latched until ~/enable', 's', 0.01, 10.0),
    ParamSpec('auto_enable', True, 'torque on with the first valid command after start; '
              'false = latched until ~/enable', kind='bool'),
    ParamSpec('bus_watchdog', 0.1, 'Dynamixel Bus Watchdog: servos stop when the bus is '
              'silent this long (20 ms units; 0 = off)', 's', 0.0, 2.5),
    ParamSpec('max_missed_reads', 20, 'consecutive unanswered Sync Reads of a servo before '
              'ERROR on /diagnostics', '', 1, 10000, kind='int'),
    ParamSpec('robot_config', '', 'path of robot.yaml (geometry, servo calibration); empty '
              '= the shipped config/robot.yaml', kind='string'),
    ParamSpec('echo', 'auto', 'half-duplex adapter echo: on = every byte written comes back '
              'before the answers (TX/RX tied, no echo cancellation) and is removed; off = '
              'none (U2D2, auto-direction RS485); auto = expect and remove it, stop expecting it '
              'after 3 writes in a row answered without one (decided again on reconnect)',
              kind='string', choices=('auto', 'on', 'off')),
)

TABLES = {
    'imu_driver': IMU_DRIVER,
    'foot_switch_driver': FOOT_SWITCH_DRIVER,
    'servo_bus_driver': SERVO_BUS_DRIVER,
}
