"""The shipped model through the live node: the points match the frame's lidar truth (skips without it)."""

from __future__ import annotations

import numpy as np
import pytest
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Image, PointCloud2

from radarsfd_core.defaults import default_model_dir
from radarsfd_core.eval.metrics import chamfer_mhd
from radarsfd_core.eval.replay import crop_lidar_radarhd
from radarsfd_ros.conversions import image_from_cube
from radarsfd_ros.densify_node import POINTS_QOS
from ros_testing import NODE_START_TIMEOUT_S, NodeProcess, Probe, node_argv, params, read_cloud, stamp_key
from std_msgs.msg import Header

#: accuracy bound on simulated frames, metres; the RadarSFD paper reaches CD 0.35 on real data,
#: the radar input itself scores about 0.55 (RadarHD) - a working model must stay well inside 1 m
MAX_CD_M = 1.0

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(default_model_dir() is None, reason="no shipped model (models/radarsfd-cpu-s) installed yet"),
]


def test_shipped_model_points_match_lidar_truth(rclpy_context, sim_frames, tmp_path):
    node = NodeProcess(node_argv(*params(torch_threads=1, **{
        "qos_overrides./radar/adc.subscription.reliability": "reliable"})), tmp_path / "node.log")
    probe = Probe("shipped_probe")
    try:
        probe.subscribe(PointCloud2, "radarsfd/points", POINTS_QOS)
        pub = probe.node.create_publisher(Image, "radar/adc", QoSProfile(depth=5, reliability=ReliabilityPolicy.RELIABLE))
        probe.spin_until(lambda: pub.get_subscription_count() > 0, NODE_START_TIMEOUT_S * 2, "the node", node)
        scores = []
        for i, frame in enumerate(sim_frames):
            header = Header(frame_id="radar")
            header.stamp.sec = 500 + i
            pub.publish(image_from_cube(frame.cube, header))
            key = stamp_key(header.stamp)
            probe.spin_until(lambda: any(stamp_key(m.header.stamp) == key for m in probe.messages("radarsfd/points")),
                             120, f"frame {i}", node)
            cloud = next(m for m in probe.messages("radarsfd/points") if stamp_key(m.header.stamp) == key)
            c = read_cloud(cloud)
            pred = np.stack([c["x"], c["y"]], 1)
            scores.append(chamfer_mhd(pred, crop_lidar_radarhd(frame.lidar_points)))
        cd = float(np.mean([s[0] for s in scores]))
        assert cd < MAX_CD_M, f"shipped model: mean CD {cd:.3f} m over {len(scores)} simulated frames"
    finally:
        probe.destroy()
        node.stop()
