"""imu_driver: WitMotion IMU on a serial port -> /imu/data (sensor_msgs/Imu, imu_link)."""
import threading
import time

from rclpy.node import Node
from sensor_msgs.msg import Imu

from ..hw import witmotion
from ..hw.transport import SerialTransport
from ..ros import cdr
from ..ros.diagnostics import Diagnostics, ERROR, OK, WARN
from ..ros.params import ParamBinding
from ..ros.qos import IMU, SENSOR
from ..ros.spin import run_node

NAME = 'imu_driver'


def _cov(variance: float):
    return [variance, 0.0, 0.0, 0.0, variance, 0.0, 0.0, 0.0, variance]


class ImuDriver(Node):
    """
    Serial IMU driver.

    Bytes from the transport thread go through the WitMotion parser and burst assembler
    (which drops, and counts, a quaternion that fails its norm or 0x53 check); once the
    stream is in step the reader wakes once a burst, not once a frame
    (:class:`~..hw.witmotion.BurstWaiter`); each
    complete sample is rotated by the mounting rotation into ``imu_link`` and
    published at once from that thread, stamped with the node clock when its last frame
    arrived.
    """

    def __init__(self, **kwargs):
        super().__init__(NAME, **kwargs)
        self.params = ParamBinding(self, NAME)
        p = self.params.values
        self._lock = threading.Lock()
        self.parser = witmotion.Parser()
        self.assembler = witmotion.BurstAssembler(p['orientation_source'])
        self.waiter = witmotion.BurstWaiter()
        self.mounting = witmotion.Mounting(p['mount_roll'], p['mount_pitch'], p['mount_yaw'])
        if p['configure_device']:
            # Validate before the port opens: a bad rate is a clear start-up error.
            witmotion.configure_commands(p['device_rate'], p['device_baud'] or None,
                                         p['orientation_source'])
        self.pub = self.create_publisher(Imu, IMU, SENSOR)
        self._encoder = cdr.ImuEncoder(p['frame_id'], (
            _cov(p['orientation_variance']), _cov(p['angular_velocity_variance']),
            _cov(p['linear_acceleration_variance'])))
        self.published = 0
        self._last_stamp_ns = 0
        self._last_sample_mono = None
        self._rate_t0 = time.monotonic()
        self._rate_n = 0
        self.rate_hz = 0.0
        # Wake the reader once a whole frame is there (not per byte or USB packet).
        self.transport = SerialTransport(p['port'], p['baud'], self._on_data,
                                         on_connect=self._on_connect, name=NAME,
                                         min_read=witmotion.FRAME_LEN)
        self.diagnostics = Diagnostics(self, 'serial IMU', self._status,
                                       hardware_id=p['port'])
        self.transport.start()

    def _on_connect(self) -> None:
        with self._lock:
            self.parser.reset()
            self.assembler.reset()
            self.waiter.reset()
        self.transport.set_min_read(witmotion.FRAME_LEN)
        p = self.params.values
        if p['configure_device']:
            for cmd in witmotion.configure_commands(p['device_rate'], p['device_baud'] or None,
                                                    p['orientation_source']):
                self.transport.write(cmd)
                time.sleep(0.01)

    def _on_data(self, data: bytes) -> None:
        now_ns = self.get_clock().now().nanoseconds
        with self._lock:
            frames = self.parser.feed(data)
            samples, completions = self.assembler.add_frames(frames, now_ns)
            wait = self.waiter.after_read(self.parser, self.assembler, completions)
            # Several bursts in one read (USB batching, a late thread): the earlier ones
            # are back-dated by the nominal period; stamps always strictly increase.
            period_ns = int(1e9 / self.params.values['device_rate'])
            stamps = []
            for k in range(len(samples)):
                t = now_ns - (len(samples) - 1 - k) * period_ns
                t = max(t, self._last_stamp_ns + 1000)
                self._last_stamp_ns = t
                stamps.append(t)
        if wait != self.transport.min_read:
            self.transport.set_min_read(wait)
        for s, t in zip(samples, stamps):
            self._publish(self.mounting.apply(s), t)

    def _publish(self, s: witmotion.ImuSample, stamp_ns: int) -> None:
        sec, nsec = cdr.split_ns(stamp_ns)
        # Serialized by ros/cdr.py (the same bytes rclpy would send, without its per-field
        # conversion of three covariance arrays per sample).
        self.pub.publish(self._encoder.encode(sec, nsec, s.quat.tolist(), s.gyro.tolist(),
                                              s.accel.tolist()))
        self.published += 1
        self._last_sample_mono = time.monotonic()
        self._rate_n += 1

    def _status(self):
        t = time.monotonic()
        dt = t - self._rate_t0
        if dt > 0:
            self.rate_hz = self._rate_n / dt
        self._rate_t0, self._rate_n = t, 0
        values = dict(self.transport.status())
        values.update(self.parser.stats())
        # incomplete_bursts, rejected_quat_norm, rejected_angle_mismatch, angle_checked
        values.update(self.assembler.stats())
        values.update({'samples': self.published, 'rate_hz': self.rate_hz,
                       'burst_reads': self.waiter.burst_reads})
        if not self.transport.connected:
            return ERROR, f'port down: {self.transport.last_error or "connecting"}', values
        last = self._last_sample_mono
        if last is None or t - last > self.params.values['stale_timeout']:
            return ERROR, 'no IMU samples (device silent or wrong baud)', values
        if self.rate_hz < 0.8 * self.params.values['device_rate']:
            return WARN, f'streaming below the expected rate ({self.rate_hz:.0f} Hz)', values
        return OK, 'streaming', values

    def close(self) -> None:
        """Stop the reader thread and close the port."""
        self.transport.close()


def main(args=None):
    return run_node(ImuDriver, args)


if __name__ == '__main__':
    import sys
    sys.exit(main())
