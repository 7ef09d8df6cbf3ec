"""Test-wide setup: DDS stays on loopback, each test run gets its own ROS domain."""
import os

# Before anything imports rclpy: discovery never leaves this machine, and a run that was
# not given a domain by make/CI picks one of its own so parallel runs never hear each other.
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('ROS_DOMAIN_ID', str(os.getpid() % 100 + 1))
os.environ.setdefault('MPLBACKEND', 'Agg')

import pytest  # noqa: E402

# The package's Fast DDS profile, as each of its executables applies it before rclpy starts
# (trampoline_quadruped/ros/dds_profile.py): the test process is a peer of their graphs.
from trampoline_quadruped.ros import dds_profile  # noqa: E402

dds_profile.apply()


@pytest.fixture
def ros_context():
    """Yield a private, initialised rclpy Context; shut it down after the test."""
    import rclpy
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        yield ctx
    finally:
        rclpy.try_shutdown(context=ctx)
