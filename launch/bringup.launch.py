"""Bring up RadarSFD: the densify node, the radar's static transform, and optionally RViz, a bag, a driver.

    ros2 launch radarsfd_ros bringup.launch.py
    ros2 launch radarsfd_ros bringup.launch.py namespace:=r1 radar_topic:=/xwr/adc z:=0.2 rviz:=true
    ros2 launch radarsfd_ros bringup.launch.py bag:=/tmp/corridor_bag bag_rate:=0.2
    ros2 launch radarsfd_ros bringup.launch.py driver_launch:=/path/to/driver.launch.py

Every process started here (node, transform, bag player, RViz and the processes of an included
``driver_launch``) gets ``FASTRTPS_DEFAULT_PROFILES_FILE`` = the shipped large-frame Fast DDS profile
(``fastdds_profile``; an exported variable wins; ``fastdds_profile:=''`` sets none): without it a
publisher of 1.5 MB raw frames loses a large part of them (docs/ros.md, "Frame delivery").

Arguments (``ros2 launch radarsfd_ros bringup.launch.py --show-args``): ``namespace``, ``params_file``,
``log_level``, ``use_sim_time`` (``auto``: true when a bag plays), ``radar_topic`` / ``heatmap_topic``
(the node's inputs), ``publish_bev``, ``lifecycle`` (start the managed node, unconfigured), ``parent_frame`` ->
``radar_frame`` with ``x y z`` (m) and ``roll pitch yaw`` (rad) for the static transform (the node's
outputs are stamped ``radar_frame``), ``rviz`` / ``rviz_config``, ``bag`` / ``bag_rate`` /
``bag_loop``, ``driver_launch``, ``fastdds_profile``.

The static transform comes from ``tf2_ros static_transform_publisher`` when tf2_ros is installed,
else from this package's ``static_transform`` (needs only tf2_msgs), else it is skipped with a note.
RViz is skipped with a note when rviz2 is not installed.
"""

import importlib.util
import os
import shutil

from ament_index_python.packages import PackageNotFoundError, get_package_prefix, get_package_share_directory
from launch import LaunchContext, LaunchDescription
from launch.actions import (DeclareLaunchArgument, IncludeLaunchDescription, LogInfo, OpaqueFunction,
                            SetEnvironmentVariable)
from launch.launch_description_sources import AnyLaunchDescriptionSource
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

PACKAGE = "radarsfd_ros"
PROFILE_VARS = ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE")
TRUE = ("true", "1", "yes", "on")

ARGUMENTS = {  # name: (default, description); "{share}" is the package's share directory
    "namespace": ("", "namespace of the node (its topics resolve under it)"),
    "params_file": ("{share}/config/densify.yaml", "densify_node parameters file"),
    "log_level": ("info", "log level of the nodes started here (debug, info, warn, error, fatal)"),
    "use_sim_time": ("auto", "follow /clock: true, false, or auto (true when a bag plays)"),
    "radar_topic": ("radar/adc", "16SC2 raw ADC frame input (relative names resolve in the namespace)"),
    "heatmap_topic": ("radar/heatmap", "polar heatmap input"),
    "publish_bev": ("true", "publish the densified BEV image (radarsfd/bev, shown by the RViz config)"),
    "lifecycle": ("false", "start densify_lifecycle_node (unconfigured; drive it with ros2 lifecycle set)"),
    "parent_frame": ("base_link", "parent of the radar's static transform; RViz's fixed frame"),
    "radar_frame": ("radar", "the radar's frame: child of the transform and frame_id of the outputs"),
    "x": ("0.0", "radar position in parent_frame, m"), "y": ("0.0", "m"), "z": ("0.0", "m"),
    "roll": ("0.0", "radar orientation, rad (fixed axes x, y, z)"), "pitch": ("0.0", "rad"), "yaw": ("0.0", "rad"),
    "rviz": ("false", "start rviz2 with rviz_config"),
    "rviz_config": ("{share}/rviz/radarsfd.rviz", "RViz configuration"),
    "bag": ("", "a bag to play into the node with bag_player (recorded /radar/adc and /radar/heatmap "
                "go to the node's inputs); empty = none"),
    "bag_rate": ("1.0", "bag playback speed factor"),
    "bag_loop": ("false", "play the bag again and again"),
    "driver_launch": ("", "a radar driver's launch file to include (its processes get the Fast DDS profile)"),
    "fastdds_profile": ("", "Fast DDS profile for every process started here; default: an exported "
                            "FASTRTPS_DEFAULT_PROFILES_FILE, else {share}/config/fastdds_large_frames.xml; "
                            "'none' = leave Fast DDS at its defaults"),
}


def _package_installed(name: str) -> bool:
    try:
        get_package_prefix(name)
        return True
    except PackageNotFoundError:
        return False


def _resolved(topic: str, namespace: str) -> str:
    """The absolute name a relative topic of the node gets in ``namespace``."""
    if topic.startswith("/"):
        return topic
    ns = namespace.strip("/")
    return f"/{ns}/{topic}" if ns else f"/{topic}"


def _bringup(context: LaunchContext, share: str) -> list:
    a = {name: context.perform_substitution(LaunchConfiguration(name)) for name in ARGUMENTS}
    ns, actions = a["namespace"].strip("/"), []
    ros_args = ["--log-level", a["log_level"]]

    profile = a["fastdds_profile"] or next((os.environ[v] for v in PROFILE_VARS if os.environ.get(v)), "") \
        or os.path.join(share, "config", "fastdds_large_frames.xml")
    if profile != "none":
        actions += [SetEnvironmentVariable(var, profile) for var in PROFILE_VARS]
        actions.append(LogInfo(msg=f"Fast DDS profile for the processes started here: {profile}"))

    sim_time = a["use_sim_time"].lower() in TRUE or (a["use_sim_time"].lower() == "auto" and bool(a["bag"]))
    adc, heatmap = _resolved(a["radar_topic"], ns), _resolved(a["heatmap_topic"], ns)
    managed = a["lifecycle"].lower() in TRUE
    actions.append(Node(
        package=PACKAGE, executable="densify_lifecycle_node" if managed else "densify_node",
        name="densify_node", namespace=ns, output="screen", emulate_tty=True, ros_arguments=ros_args,
        parameters=[a["params_file"], {"use_sim_time": sim_time, "frame_id": a["radar_frame"],
                                        "publish_bev": a["publish_bev"].lower() in TRUE}],
        remappings=[("radar/adc", adc), ("radar/heatmap", heatmap)],
    ))

    tf_args = ["--x", a["x"], "--y", a["y"], "--z", a["z"], "--roll", a["roll"], "--pitch", a["pitch"],
               "--yaw", a["yaw"], "--frame-id", a["parent_frame"], "--child-frame-id", a["radar_frame"]]
    if _package_installed("tf2_ros"):
        actions.append(Node(package="tf2_ros", executable="static_transform_publisher", name="radar_static_tf",
                            output="screen", arguments=tf_args, ros_arguments=ros_args,
                            parameters=[{"use_sim_time": sim_time}]))
    elif importlib.util.find_spec("tf2_msgs") is not None:
        actions.append(Node(package=PACKAGE, executable="static_transform", name="radar_static_tf",
                            output="screen", arguments=tf_args, ros_arguments=ros_args))
    else:
        actions.append(LogInfo(msg=f"neither tf2_ros nor tf2_msgs is installed: no {a['parent_frame']} -> "
                                   f"{a['radar_frame']} transform; RViz needs fixed frame {a['radar_frame']}"))

    if a["bag"]:
        bag_args = [a["bag"], "--rate", a["bag_rate"], "--wait-subscribers", "300"]
        if a["bag_loop"].lower() in TRUE:
            bag_args.append("--loop")
        actions.append(Node(package=PACKAGE, executable="bag_player", name="bag_player", output="screen",
                            arguments=bag_args, ros_arguments=ros_args,
                            remappings=[("/radar/adc", adc), ("/radar/heatmap", heatmap)]))

    if a["rviz"].lower() in TRUE:
        if shutil.which("rviz2") or _package_installed("rviz2"):
            outputs = ("radarsfd/points", "radarsfd/occupancy", "radarsfd/bev")
            actions.append(Node(package="rviz2", executable="rviz2", name="rviz2", output="screen",
                                arguments=["-d", a["rviz_config"], "-f", a["parent_frame"]],
                                remappings=[(f"/{t}", _resolved(t, ns)) for t in outputs if ns]))
        else:
            actions.append(LogInfo(msg="rviz:=true but rviz2 is not installed here: RViz not started "
                                       "(apt install ros-jazzy-rviz2)"))

    if a["driver_launch"]:
        actions.append(IncludeLaunchDescription(AnyLaunchDescriptionSource(a["driver_launch"])))
    return actions


def generate_launch_description() -> LaunchDescription:
    share = get_package_share_directory(PACKAGE)
    declared = [DeclareLaunchArgument(name, default_value=default.format(share=share), description=text.format(share=share))
                for name, (default, text) in ARGUMENTS.items()]
    return LaunchDescription([*declared, OpaqueFunction(function=_bringup, args=[share])])
