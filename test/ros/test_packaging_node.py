"""The colcon-built executables: densify_node runs from lib/radarsfd_ros, reads --params-file and -p, talks."""

from __future__ import annotations

import os

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Image, PointCloud2
from std_msgs.msg import Header

from radarsfd_ros.conversions import image_from_bev
from radarsfd_ros.densify_node import DIAGNOSTICS_QOS, POINTS_QOS
from ros_testing import NODE_START_TIMEOUT_S, NodeProcess, Probe, diagnostics_values, installed_env, read_cloud

# colcon_install (test/packaging's build fixture) comes from conftest.py: one build a run for all ROS tests

EXECUTABLES = ("densify_node", "densify_lifecycle_node", "static_transform", "bag_replay", "bag_player", "radarsfd")
SHARE_FILES = ("config/densify.yaml", "config/fastdds_large_frames.xml", "launch/densify.launch.py",
               "launch/bringup.launch.py", "rviz/radarsfd.rviz", "package.xml")


def test_installed_executables_and_share_files(colcon_install):
    lib = colcon_install / "radarsfd_ros" / "lib" / "radarsfd_ros"
    for exe in EXECUTABLES:
        assert (lib / exe).is_file() and os.access(lib / exe, os.X_OK), exe
    share = colcon_install / "radarsfd_ros" / "share" / "radarsfd_ros"
    for rel in SHARE_FILES:
        assert (share / rel).is_file(), rel


def test_installed_node_takes_params_files_p_and_remaps(colcon_install, rclpy_context, tiny_model_dir, tmp_path):
    share = colcon_install / "radarsfd_ros" / "share" / "radarsfd_ros"
    overrides = tmp_path / "test_params.yaml"
    overrides.write_text(
        "/**:\n  ros__parameters:\n"
        f"    model_dir: \"{tiny_model_dir}\"\n    frame_id: from_params_file\n"
        "    diagnostics_period_s: 0.2\n    torch_threads: 1\n    point_threshold: 0.3\n"
    )
    exe = colcon_install / "radarsfd_ros" / "lib" / "radarsfd_ros" / "densify_node"
    argv = [str(exe), "--ros-args", "--params-file", str(share / "config" / "densify.yaml"), "--params-file",
            str(overrides), "-p", "point_threshold:=0.1", "-r", "radar/heatmap:=/pkg_test/heatmap",
            "-r", "__node:=densify_pkg"]
    node = NodeProcess(argv, tmp_path / "node.log", env=installed_env(colcon_install))
    probe = Probe("packaging_probe")
    try:
        probe.subscribe(PointCloud2, "radarsfd/points", POINTS_QOS)
        probe.subscribe(DiagnosticArray, "/diagnostics", DIAGNOSTICS_QOS)
        pub = probe.node.create_publisher(Image, "/pkg_test/heatmap", QoSProfile(depth=5, reliability=ReliabilityPolicy.RELIABLE))
        probe.spin_until(lambda: pub.get_subscription_count() > 0, NODE_START_TIMEOUT_S, "the node's remapped input", node)
        bev = np.random.default_rng(0).integers(0, 256, (256, 64)).astype(np.uint8)
        header = Header(frame_id="input_frame")
        header.stamp.sec = 77
        probe.spin_until(lambda: (pub.publish(image_from_bev(bev, header)), bool(probe.messages("radarsfd/points")))[1],
                         30, "points from the installed node", node)
        cloud = probe.messages("radarsfd/points")[-1]
        assert cloud.header.frame_id == "from_params_file" and cloud.header.stamp.sec == 77
        assert len(read_cloud(cloud)["x"]) == cloud.width
        probe.spin_until(lambda: any(diagnostics_values(m) for m in probe.messages("/diagnostics")), 10, "diagnostics", node)
        values = next(diagnostics_values(m) for m in reversed(probe.messages("/diagnostics")) if diagnostics_values(m))
        assert float(values["point_threshold"]) == pytest.approx(0.1)  # -p wins over both files
        assert values["model"] == tiny_model_dir.name
        status = next(s for m in probe.messages("/diagnostics") for s in m.status if "densif" in s.name)
        assert status.name.startswith("densify_pkg")
    finally:
        probe.destroy()
        assert node.stop() == 0, node.log()[-2000:]
