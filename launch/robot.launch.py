"""
The three drivers and the controller, as ``trampoline run --mode hardware`` starts them.

    ros2 launch trampoline_quadruped robot.launch.py
    ros2 launch trampoline_quadruped robot.launch.py params:=/abs/a.yaml,/abs/b.yaml \
        record:=bags/hop.mcap foxglove:=8765

``params``: comma-separated params files, later ones override earlier ones (default: the
installed ``config/hardware.yaml`` and ``config/hopping.yaml``); ``record``: also run
``mcap_recorder`` into this bag; ``foxglove``: also run ``foxglove_server`` on this port.
The node list, the parameter files and the per-node overrides come from
``trampoline_quadruped.cli.graph``, the list ``trampoline run`` uses.
"""
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from trampoline_quadruped.cli.graph import default_params, launch_entries

MODE = 'hardware'


def _nodes(context):
    params = LaunchConfiguration('params').perform(context)
    record = LaunchConfiguration('record').perform(context)
    port = LaunchConfiguration('foxglove').perform(context)
    files = [f for f in params.split(',') if f] or default_params(MODE)
    entries = launch_entries(MODE, files, record or None, int(port) if port else None)
    return [Node(**entry) for entry in entries]


def generate_launch_description():
    return LaunchDescription([
        DeclareLaunchArgument('params', default_value='', description='comma-separated '
                              'params files (default: hardware, hopping)'),
        DeclareLaunchArgument('record', default_value='',
                              description='bag path (x.mcap or dir/); empty = no recorder'),
        DeclareLaunchArgument('foxglove', default_value='',
                              description='foxglove_server port; empty = no server'),
        OpaqueFunction(function=_nodes),
    ])
