"""Bring up RadarSFD: the densify node, the radar's static transform, and optionally RViz, a bag, a driver.

    ros2 launch radarsfd_ros bringup.launch.py
    ros2 launch radarsfd_ros bringup.launch.py namespace:=r1 radar_topic:=/xwr/adc z:=0.2 rviz:=true
    ros2 launch radarsfd_ros bringup.launch.py bag:=/tmp/corridor_bag bag_rate:=0.2
    ros2 launch radarsfd_ros bringup.launch.py driver_launch:=/path/to/driver.launch.py
    ros2 launch radarsfd_ros bringup.launch.py radars:=$(ros2 pkg prefix radarsfd_ros)/share/radarsfd_ros/config/radars_example.yaml

Every process started here (node, transform, bag player, RViz and the processes of an included
``driver_launch``) gets ``FASTRTPS_DEFAULT_PROFILES_FILE`` = the shipped large-frame Fast DDS profile
(``fastdds_profile``; an exported variable wins; ``fastdds_profile:=''`` sets none): without it a
publisher of 1.5 MB raw frames loses a large part of them (docs/ros.md, "Frame delivery").

Arguments (``ros2 launch radarsfd_ros bringup.launch.py --show-args``): ``namespace``, ``params_file``,
``log_level``, ``use_sim_time`` (``auto``: true when a bag plays), ``radar_topic`` / ``heatmap_topic``
(the node's inputs), ``publish_bev``, ``lifecycle`` (start the managed node, unconfigured), ``parent_frame`` ->
``radar_frame`` with ``x y z`` (m) and ``roll pitch yaw`` (rad) for the static transform (the node's
outputs are stamped ``radar_frame``), ``rviz`` / ``rviz_config``, ``bag`` / ``bag_rate`` /
``bag_loop``, ``driver_launch``, ``fastdds_profile``, ``radars``.

``radars:=FILE`` (a radar list, :mod:`radarsfd_ros.radar_list`; ``config/radars_example.yaml``)
starts one node for several radars: its parameters are ``params_file``, then FILE, then
``use_sim_time`` / ``publish_bev``; each radar reads ``<namespace>/radar/adc`` unless its
``adc_topic`` says otherwise (``radar_topic``, ``heatmap_topic``, ``radar_frame`` and
``x y z roll pitch yaw`` are then unused); every radar with a ``pose`` gets its static transform
``fused_frame -> frame_id``; RViz gets a config generated from ``rviz_config`` with every radar's
outputs and the fused grid (written under the launch's log directory, its path logged). A bag plays
with its recorded topic names (``/radar/adc``): give one radar ``adc_topic: /radar/adc`` to feed it,
and each real radar its own driver. A bad file ends the launch with a message naming the problem.

The static transform comes from ``tf2_ros static_transform_publisher`` when tf2_ros is installed,
else from this package's ``static_transform`` (needs only tf2_msgs), else it is skipped with a note.
RViz is skipped with a note when rviz2 is not installed.
"""

import importlib.util
import os
import shutil
import tempfile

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
    "radars": ("", "a radar list (YAML parameters file, see config/radars_example.yaml): one node for several "
                   "radars, a static transform per radar pose, RViz with every radar; empty = one radar"),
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


def _static_transform(name: str, parent: str, child: str, pose, ros_args: list, sim_time: bool) -> list:
    """``parent -> child`` at ``pose`` (x y z m, roll pitch yaw rad) on /tf_static: tf2_ros, else ours, else a note."""
    tf_args = [*(a for axis, v in zip(("x", "y", "z", "roll", "pitch", "yaw"), pose) for a in (f"--{axis}", str(v))),
               "--frame-id", parent, "--child-frame-id", child]
    if _package_installed("tf2_ros"):
        return [Node(package="tf2_ros", executable="static_transform_publisher", name=name, output="screen",
                     arguments=tf_args, ros_arguments=ros_args, parameters=[{"use_sim_time": sim_time}])]
    if importlib.util.find_spec("tf2_msgs") is not None:
        return [Node(package=PACKAGE, executable="static_transform", name=name, output="screen",
                     arguments=tf_args, ros_arguments=ros_args)]
    return [LogInfo(msg=f"neither tf2_ros nor tf2_msgs is installed: no {parent} -> {child} transform; "
                        f"RViz needs fixed frame {child}")]


def _rviz_available() -> bool:
    return bool(shutil.which("rviz2")) or _package_installed("rviz2")


def _rviz_file(radars_file: str) -> str:
    """Where the generated RViz config goes: the launch's log directory, else a temporary directory."""
    try:
        from launch.logging import launch_config

        folder = launch_config.log_dir
    except Exception:  # no log directory (read-only home): a temporary one
        folder = tempfile.mkdtemp(prefix="radarsfd_rviz_")
    stem = os.path.splitext(os.path.basename(radars_file))[0] or "radars"
    return os.path.join(folder, f"radarsfd_{stem}.rviz")


def _radars(a: dict, ns: str, ros_args: list, sim_time: bool, managed: bool) -> list:
    """The several-radar bringup of ``radars:=FILE``: the node, a transform per pose, the bag, RViz."""
    from radarsfd_ros.radar_list import RadarListError, load_radar_list, resolve
    from radarsfd_ros.rviz_config import build_rviz_config, display_topics, load_template, write_rviz_config

    radars = load_radar_list(a["radars"])  # RadarListError: ros2 launch prints the message and exits 1
    if not radars.radars:
        raise RadarListError(f"radars:={a['radars']}: the file lists no radars (radars: [front, left] under "
                             f"ros__parameters); leave radars empty for one radar")
    actions = [LogInfo(msg=f"radars from {a['radars']}: " + "; ".join(
        f"{r.name}: {resolve(r.adc_topic, ns)} -> {resolve(r.namespace, ns)}/radarsfd/*"
        f"{f' in {r.frame_id}' if r.frame_id else ''}" for r in radars.radars)
        + (f"; fused grid {resolve(radars.fused_topic, ns)} in {radars.fused_frame}" if radars.publish_fused else ""))]
    actions.append(Node(
        package=PACKAGE, executable="densify_lifecycle_node" if managed else "densify_node",
        name="densify_node", namespace=ns, output="screen", emulate_tty=True, ros_arguments=ros_args,
        parameters=[a["params_file"], a["radars"], {"use_sim_time": sim_time,
                                                    "publish_bev": a["publish_bev"].lower() in TRUE}],
    ))
    for r in radars.radars:
        if r.pose is None:
            actions.append(LogInfo(msg=f"radar {r.name} has no pose: no static transform started for it; "
                                       f"{radars.fused_frame} -> {r.frame_id or 'its frame'} must come from /tf_static"))
            continue
        actions += _static_transform(f"{r.name}_static_tf", radars.fused_frame, r.frame_id, r.pose, ros_args, sim_time)

    if a["bag"]:
        actions.append(_bag_player(a, ros_args, remappings=[]))

    config = build_rviz_config(radars, load_template(a["rviz_config"]), ns)
    rviz = write_rviz_config(config, _rviz_file(a["radars"]),
                             header=f"RViz for the radars of {a['radars']} (bringup.launch.py), from {a['rviz_config']}")
    actions.append(LogInfo(msg=f"RViz config for {len(radars.radars)} radars ({len(display_topics(config))} topics): "
                               f"{rviz}  (rviz2 -d {rviz})"))
    if a["rviz"].lower() in TRUE:
        actions += _rviz(str(rviz), radars.fused_frame, remappings=[])
    return actions


def _bag_player(a: dict, ros_args: list, remappings: list) -> Node:
    bag_args = [a["bag"], "--rate", a["bag_rate"], "--wait-subscribers", "300"]
    if a["bag_loop"].lower() in TRUE:
        bag_args.append("--loop")
    return Node(package=PACKAGE, executable="bag_player", name="bag_player", output="screen",
                arguments=bag_args, ros_arguments=ros_args, remappings=remappings)


def _rviz(config: str, fixed_frame: str, remappings: list) -> list:
    if _rviz_available():
        return [Node(package="rviz2", executable="rviz2", name="rviz2", output="screen",
                     arguments=["-d", config, "-f", fixed_frame], remappings=remappings)]
    return [LogInfo(msg="rviz:=true but rviz2 is not installed here: RViz not started (apt install ros-jazzy-rviz2)")]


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
    managed = a["lifecycle"].lower() in TRUE
    if a["radars"]:
        actions += _radars(a, ns, ros_args, sim_time, managed)
    else:
        actions += _one_radar(a, ns, ros_args, sim_time, managed)

    if a["driver_launch"]:
        actions.append(IncludeLaunchDescription(AnyLaunchDescriptionSource(a["driver_launch"])))
    return actions


def _one_radar(a: dict, ns: str, ros_args: list, sim_time: bool, managed: bool) -> list:
    """The single-radar bringup: the node on radar_topic / heatmap_topic, parent_frame -> radar_frame, bag, RViz."""
    adc, heatmap = _resolved(a["radar_topic"], ns), _resolved(a["heatmap_topic"], ns)
    actions = [Node(
        package=PACKAGE, executable="densify_lifecycle_node" if managed else "densify_node",
        name="densify_node", namespace=ns, output="screen", emulate_tty=True, ros_arguments=ros_args,
        parameters=[a["params_file"], {"use_sim_time": sim_time, "frame_id": a["radar_frame"],
                                        "publish_bev": a["publish_bev"].lower() in TRUE}],
        remappings=[("radar/adc", adc), ("radar/heatmap", heatmap)],
    )]
    pose = [a[k] for k in ("x", "y", "z", "roll", "pitch", "yaw")]
    actions += _static_transform("radar_static_tf", a["parent_frame"], a["radar_frame"], pose, ros_args, sim_time)
    if a["bag"]:
        actions.append(_bag_player(a, ros_args, remappings=[("/radar/adc", adc), ("/radar/heatmap", heatmap)]))
    if a["rviz"].lower() in TRUE:
        outputs = ("radarsfd/points", "radarsfd/occupancy", "radarsfd/bev")
        actions += _rviz(a["rviz_config"], a["parent_frame"],
                         remappings=[(f"/{t}", _resolved(t, ns)) for t in outputs if ns])
    return actions


def generate_launch_description() -> LaunchDescription:
    share = get_package_share_directory(PACKAGE)
    declared = [DeclareLaunchArgument(name, default_value=default.format(share=share), description=text.format(share=share))
                for name, (default, text) in ARGUMENTS.items()]
    return LaunchDescription([*declared, OpaqueFunction(function=_bringup, args=[share])])
