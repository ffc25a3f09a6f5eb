"""A model `radarsfd finetune` made runs in the live node as the shipped one does (``-p model_dir:=...``):
the node loads its exported graphs, and its cloud for held-out frames of the user's recording is exactly
what ``FrameProcessor`` computes with that model in this process, carrying the input's stamp and frame."""

from __future__ import annotations

import contextlib
import time

import numpy as np
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Image, PointCloud2
from std_msgs.msg import Header

from radarsfd_core.frame_processing import FrameProcessor
from radarsfd_core.io.datasets.bag_pairs import HELDOUT_DIR
from radarsfd_core.io.datasets.pair_files import list_pair_files, read_pair_file
from radarsfd_ros.densify_node import POINTS_QOS
from ros_testing import NODE_START_TIMEOUT_S, NodeProcess, Probe, node_argv, params, read_cloud, stamp_key

POSITION_TOLERANCE_M = 1e-4
FRAMES = 3


def test_tuned_model_round_trips_through_the_node(rclpy_context, finetuned_model, user_pairs, tmp_path):
    model_dir = finetuned_model.model_dir
    radars = read_pair_file(list_pair_files(user_pairs / HELDOUT_DIR)[0])[0][:FRAMES]
    local = FrameProcessor(model_dir, torch_threads=1)  # the node's defaults: backend auto
    assert local.backend.name == "onnxruntime", local.backend.name  # the exported graphs load
    node = NodeProcess(node_argv(*params(model_dir=model_dir, torch_threads=1, **{
        "qos_overrides./radar/heatmap.subscription.reliability": "reliable"})), tmp_path / "node.log")
    probe = Probe("tuned_probe")
    try:
        probe.subscribe(PointCloud2, "radarsfd/points", POINTS_QOS)
        pub = probe.node.create_publisher(Image, "radar/heatmap", QoSProfile(depth=5, reliability=ReliabilityPolicy.RELIABLE))
        probe.spin_until(lambda: pub.get_subscription_count() > 0, NODE_START_TIMEOUT_S * 2, "the node", node)
        for i, radar in enumerate(radars):
            header = Header(frame_id="user_radar")
            header.stamp.sec = 900 + i
            key = stamp_key(header.stamp)

            def arrived():
                return next((m for m in probe.messages("radarsfd/points") if stamp_key(m.header.stamp) == key), None)

            deadline = time.monotonic() + 120  # resent until answered: the node may still be loading
            while arrived() is None and time.monotonic() < deadline:
                assert node.alive(), f"the node exited\n{node.log()[-3000:]}"
                pub.publish(Image(header=header, height=256, width=64, encoding="mono8", is_bigendian=0, step=64,
                                  data=radar.tobytes()))
                with contextlib.suppress(AssertionError):
                    probe.spin_until(lambda: arrived() is not None, 10, f"frame {i}", node)
            cloud = arrived()
            assert cloud is not None, f"no cloud for frame {i}\n{node.log()[-3000:]}"
            assert cloud.header.frame_id == "user_radar" and stamp_key(cloud.header.stamp) == key
            fields = read_cloud(cloud)
            expected = local.densify_bev(radar).points
            got = np.stack([fields["x"], fields["y"]], axis=1)
            assert len(got) == len(expected) > 0, (len(got), len(expected))
            np.testing.assert_allclose(got, expected[:, :2], rtol=0, atol=POSITION_TOLERANCE_M)
    finally:
        probe.destroy()
        node.stop()
