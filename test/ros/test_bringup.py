"""bringup.launch.py with the real `ros2 launch` (../shared/ros2) on the colcon-built package, and the RViz config.

One launch: namespace r1, the heatmap input remapped, a static transform, rviz:=true (rviz2 is not
installable here: skipped with a note), a simulated bag played into the node. Checked: the node
answers frames under the namespace and remap, the bag's frames come out, /tf_static carries the
transform (read with `ros2 topic echo`), every process got the large-frame Fast DDS profile, the
RViz config's topics exist in the running graph with their display's type, and SIGINT ends it all
cleanly.
"""

from __future__ import annotations

import ast
import os
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Image, PointCloud2
from std_msgs.msg import Header

from radarsfd_ros.conversions import image_from_bev
from radarsfd_ros.densify_node import POINTS_QOS
from ros_testing import GRAPH_TIMEOUT_S, NODE_START_TIMEOUT_S, REPO, NodeProcess, Probe, echo_static_transform, stamp_key

RVIZ = REPO / "rviz" / "radarsfd.rviz"
LAUNCH = REPO / "launch" / "bringup.launch.py"
#: RViz display class -> the message type its topic must carry
DISPLAY_TYPES = {"rviz_default_plugins/PointCloud2": "sensor_msgs/msg/PointCloud2",
                 "rviz_default_plugins/Map": "nav_msgs/msg/OccupancyGrid",
                 "rviz_default_plugins/Image": "sensor_msgs/msg/Image"}
NS, PARENT, CHILD = "r1", "base_test", "radar_test"


def rviz_topics() -> dict[str, str]:
    """topic -> display class of every display in the shipped RViz config."""
    config = yaml.safe_load(RVIZ.read_text())
    displays = config["Visualization Manager"]["Displays"]
    return {d["Topic"]["Value"]: d["Class"] for d in displays if "Topic" in d}


def launch_arguments() -> dict:
    """The launch file's ARGUMENTS table, read as a literal (importing it needs launch_ros' interfaces)."""
    tree = ast.parse(LAUNCH.read_text())
    node = next(n for n in tree.body if isinstance(n, ast.Assign) and getattr(n.targets[0], "id", "") == "ARGUMENTS")
    return ast.literal_eval(node.value)


def test_rviz_config_parses_and_names_the_launch_frame_and_node_outputs():
    config = yaml.safe_load(RVIZ.read_text())
    manager = config["Visualization Manager"]
    assert manager["Global Options"]["Fixed Frame"] == launch_arguments()["parent_frame"][0]
    topics = rviz_topics()
    assert set(topics) == {"/radarsfd/points", "/radarsfd/occupancy", "/radarsfd/bev"}, topics
    assert set(topics.values()) <= set(DISPLAY_TYPES)
    points = next(d for d in manager["Displays"] if d["Class"] == "rviz_default_plugins/PointCloud2")
    assert (points["Color Transformer"], points["Channel Name"]) == ("Intensity", "intensity")  # confidence
    grid = next(d for d in manager["Displays"] if d["Class"] == "rviz_default_plugins/Map")
    assert grid["Topic"]["Durability Policy"] == "Transient Local"  # the grid is latched


def launch_env(ros2_env: dict[str, str], install: Path) -> dict[str, str]:
    prefix = install / "radarsfd_ros"
    site = next((prefix / "lib").glob("python3*/site-packages"))
    env = dict(ros2_env)
    env["AMENT_PREFIX_PATH"] = f"{prefix}{os.pathsep}{env['AMENT_PREFIX_PATH']}"
    env["PYTHONPATH"] = f"{site}{os.pathsep}{env.get('PYTHONPATH', '')}"
    for var in ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE"):
        env.pop(var, None)
    return env


@pytest.fixture(scope="module")
def bringup(rclpy_context, ros2_env, colcon_install, tiny_model_dir, sim_bag, tmp_path_factory):
    logs = tmp_path_factory.mktemp("bringup")
    params = logs / "params.yaml"
    params.write_text("/**:\n  ros__parameters:\n"
                      f"    model_dir: \"{tiny_model_dir}\"\n    torch_threads: 1\n    diagnostics_period_s: 0.2\n")
    probe = Probe("bringup_probe")
    probe.subscribe(PointCloud2, f"/{NS}/radarsfd/points", POINTS_QOS)
    probe.heatmap = probe.node.create_publisher(Image, "/drv/heatmap", QoSProfile(depth=5, reliability=ReliabilityPolicy.RELIABLE))
    env = launch_env(ros2_env, colcon_install)
    argv = ["ros2", "launch", "radarsfd_ros", "bringup.launch.py", f"namespace:={NS}", "heatmap_topic:=/drv/heatmap",
            f"params_file:={params}", f"parent_frame:={PARENT}", f"radar_frame:={CHILD}", "z:=0.25", "yaw:=1.5708",
            "rviz:=true", "log_level:=info", f"bag:={sim_bag}", "bag_rate:=0.5",
            # looped: the node's best-effort reader can match the player's writer after the first pass
            # on a loaded machine, and a volatile reader never gets what was sent before it matched
            "bag_loop:=true"]
    launch = NodeProcess(argv, logs / "launch.log", env=env)
    yield launch, probe, env
    probe.destroy()
    if launch.alive():
        launch.stop()


def test_bringup_answers_under_namespace_and_remap_with_tf_profile_and_bag(bringup, sim_frames):
    launch, probe, env = bringup
    # the bag's frames (recorded /radar/adc, played into /r1/radar/adc) come out first
    stamps = {divmod(f.stamp_ns, 10**9) for f in sim_frames}
    probe.spin_until(lambda: any(stamp_key(m.header.stamp) in stamps for m in probe.messages(f"/{NS}/radarsfd/points")),
                     NODE_START_TIMEOUT_S + 60, "points from the played bag", launch)
    # the graph can lag the data path: points from /r1 may arrive before the node list names it
    probe.spin_until(lambda: ("densify_node", f"/{NS}") in probe.node.get_node_names_and_namespaces(),
                     GRAPH_TIMEOUT_S, f"densify_node under /{NS} in the graph", launch)

    # a live frame on the remapped input
    header = Header(frame_id="driver_frame")
    header.stamp.sec = 4321
    bev = np.random.default_rng(2).integers(0, 256, (256, 64)).astype(np.uint8)
    probe.spin_until(lambda: (probe.heatmap.publish(image_from_bev(bev, header)), probe.spin_for(0.2),
                              any(m.header.stamp.sec == 4321 for m in probe.messages(f"/{NS}/radarsfd/points")))[-1],
                     30, "points for a frame on /drv/heatmap", launch)
    cloud = next(m for m in probe.messages(f"/{NS}/radarsfd/points") if m.header.stamp.sec == 4321)
    assert cloud.header.frame_id == CHILD  # outputs stamped with the transform's child frame

    # /tf_static has two latched publishers here, the launch's transform and the played bag's own
    # (base_link -> radar): take the launch's
    tf = echo_static_transform(env, CHILD, timeout=60)
    assert (tf["header"]["frame_id"], tf["child_frame_id"]) == (PARENT, CHILD)
    assert tf["transform"]["translation"]["z"] == pytest.approx(0.25)
    assert tf["transform"]["rotation"]["z"] == pytest.approx(np.sin(1.5708 / 2), abs=1e-6)

    log = launch.log()
    assert "rviz2 is not installed here" in log
    import psutil

    children = psutil.Process(launch.pid).children(recursive=True)
    names = " ".join(" ".join(c.cmdline()) for c in children if c.is_running())
    assert "densify_node" in names and "static_transform" in names, names
    checked = 0
    for child in children:
        try:
            cmdline, profile = child.cmdline(), child.environ().get("FASTRTPS_DEFAULT_PROFILES_FILE", "")
        except psutil.Error:  # the bag player may have finished meanwhile
            continue
        assert profile.endswith("config/fastdds_large_frames.xml") and Path(profile).is_file(), (cmdline, profile)
        checked += 1
    assert checked >= 2


def test_rviz_topics_exist_in_the_running_graph(bringup):
    launch, probe, _ = bringup
    expected = {f"/{NS}{topic}": DISPLAY_TYPES[display] for topic, display in rviz_topics().items()}

    def listed() -> bool:
        graph = dict(probe.node.get_topic_names_and_types())
        return all(kind in graph.get(topic, []) for topic, kind in expected.items())

    # poll: a topic's entry can lag behind discovery (checked once, a slow machine failed it)
    try:
        probe.spin_until(listed, GRAPH_TIMEOUT_S, "the RViz topics in the graph", launch)
    except AssertionError:
        pass  # the loop below names the missing topic
    graph = dict(probe.node.get_topic_names_and_types())
    for topic, display in rviz_topics().items():
        resolved = f"/{NS}{topic}"  # the launch remaps RViz's topics into the namespace
        assert DISPLAY_TYPES[display] in graph.get(resolved, []), (resolved, graph.get(resolved))


def test_sigint_shuts_everything_down_cleanly(bringup):
    launch, _, _ = bringup
    import psutil

    children = psutil.Process(launch.pid).children(recursive=True)
    t0 = time.monotonic()
    assert launch.stop(timeout=60) == 0, launch.log()[-3000:]
    assert time.monotonic() - t0 < 60
    gone, alive = psutil.wait_procs(children, timeout=10)
    assert not alive, [p.cmdline() for p in alive]
    log = launch.log()
    assert "Traceback" not in log, log[-3000:]
    assert "densify_node" in log and "process has finished cleanly" in log, log[-3000:]
