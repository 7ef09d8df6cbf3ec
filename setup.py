"""ament_python / pip setup for trampoline_quadruped."""
from glob import glob
import os

from setuptools import find_packages, setup

package_name = 'trampoline_quadruped'

# Every executable is one node (or the `trampoline` CLI); names line up with the modules.
NODES = [
    'gait_generator',
    'balance_generator',
    'motion_generator',
    'foot_mux',
    'teleop_keyboard',
    'sim_bridge',
    'imu_driver',
    'foot_switch_driver',
    'servo_bus_driver',
    'mcap_recorder',
    'state_publisher',
    'foxglove_server',
]

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        (os.path.join('share', package_name, 'config'),
         glob('config/*.yaml') + glob('config/*.xml')),
        (os.path.join('share', package_name, 'launch'), glob('launch/*.launch.py')),
        (os.path.join('share', package_name, 'foxglove'), glob('foxglove/*.json')),
    ],
    install_requires=[
        'setuptools',
        'numpy',
        'PyYAML',
        'pyserial',
        'pybullet',
        'mcap',
        'zstandard',
        'matplotlib',
        'foxglove-sdk',
        'dask[distributed]',
        'cma',
        'tqdm',
    ],
    zip_safe=True,
    maintainer='trampoline_quadruped maintainers',
    maintainer_email='maintainers@trampoline-quadruped.invalid',
    description='Quadruped hopping and bounding on a trampoline: ROS 2 nodes and a pybullet twin.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            f'{name} = {package_name}.nodes.{name}:main' for name in NODES
        ] + [
            f'trampoline = {package_name}.cli.main:main',
        ],
    },
)
