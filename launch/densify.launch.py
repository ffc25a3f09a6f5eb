"""Launch densify_node with the shipped parameters file.

    ros2 launch radarsfd_ros densify.launch.py
    ros2 launch radarsfd_ros densify.launch.py params_file:=/path/my.yaml radar_topic:=/my_radar/adc use_sim_time:=true

Arguments: ``params_file`` (default: share/radarsfd_ros/config/densify.yaml), ``radar_topic`` and
``heatmap_topic`` (remap the inputs), ``namespace``, ``use_sim_time`` (true when replaying a bag
with /clock).
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue


def generate_launch_description() -> LaunchDescription:
    share = get_package_share_directory("radarsfd_ros")
    args = [
        DeclareLaunchArgument("params_file", default_value=os.path.join(share, "config", "densify.yaml"),
                              description="densify_node parameters file"),
        DeclareLaunchArgument("radar_topic", default_value="radar/adc", description="16SC2 ADC frame input topic"),
        DeclareLaunchArgument("heatmap_topic", default_value="radar/heatmap", description="polar heatmap input topic"),
        DeclareLaunchArgument("namespace", default_value="", description="node namespace"),
        DeclareLaunchArgument("use_sim_time", default_value="false", description="follow /clock (bag replay)"),
    ]
    node = Node(
        package="radarsfd_ros",
        executable="densify_node",
        name="densify_node",
        namespace=LaunchConfiguration("namespace"),
        output="screen",
        emulate_tty=True,
        parameters=[
            LaunchConfiguration("params_file"),
            {"use_sim_time": ParameterValue(LaunchConfiguration("use_sim_time"), value_type=bool)},
        ],
        remappings=[
            ("radar/adc", LaunchConfiguration("radar_topic")),
            ("radar/heatmap", LaunchConfiguration("heatmap_topic")),
        ],
    )
    return LaunchDescription([*args, node])
