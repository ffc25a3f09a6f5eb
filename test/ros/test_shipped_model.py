"""The shipped model through the live node on real radar: the node's outputs for the shipped RadarHD sample hold
the model card's figures and beat RadarHD and the radar input on the same frames.

The 20 sample frames with a RadarHD prediction go in on ``radar/heatmap`` (mono8, as RadarHD's ``R_*.png``);
the node's ``radarsfd/bev`` (32FC1) is thresholded at the model's ``point_threshold``, or its ramp up to
``point_threshold_far`` (the rule restated here, independently of the product code) and scored with the RadarHD protocol; ``radarsfd/points`` must carry exactly
those pixels. Recorded figures: the default model's ``demo_sample_metrics.json`` (``defaults.DEFAULT_MODEL_NAME``).

The cloud is checked by content, not only by count: its points are those pixels' positions (polar
axes restated here: rows ``linspace(0, 10.8, 256)`` m, columns ``linspace(-90, 90, 512)`` deg, column 0 on
the right, y < 0), z = 0, in polar row-major order; the node's BEV is what ``FrameProcessor`` computes
for the same frame in this process; each cloud lies near the frame's real lidar (a Chamfer bound);
stamps and frame ids are the input's.
"""

from __future__ import annotations

import contextlib
import json
import time

import numpy as np
import pytest
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Image, PointCloud2
from std_msgs.msg import Header

from radarsfd_core.defaults import default_model_dir
from radarsfd_core.frame_processing import FrameProcessor
from radarsfd_core.eval.metrics import chamfer_mhd, score_polar_pair, summarize
from radarsfd_core.eval.real_sample import sample_pairs
from radarsfd_core.io.datasets.radarhd import load_png
from radarsfd_ros.densify_node import BEV_QOS, POINTS_QOS
from ros_testing import NODE_START_TIMEOUT_S, NodeProcess, Probe, node_argv, params, read_cloud, stamp_key

#: as the core gate (test/core/eval/test_shipped_model_on_demo_sample.py): precision / backend spread is below it
MEAN_TOLERANCE_M = 0.01
KEYS = ("cd_mean", "cd_median", "mhd_mean", "mhd_median")
#: a published point's position against the restated geometry (float32 cos / sin of float64 axes)
POSITION_TOLERANCE_M = 1e-4
#: the node's BEV against FrameProcessor's in this process (same backend and precision; thread counts may differ)
BEV_TOLERANCE = 1e-4
#: per-frame symmetric Chamfer distance (m) of a cloud to its frame's lidar: the model card's CD mean on
#: these frames is ~0.2 m; a cloud mirrored, shifted or scaled lands metres away
CHAMFER_BOUND_M = 0.6
#: the restated polar axes (module docstring)
RANGES_M = np.linspace(0.0, 10.8, 256)
AZIMUTHS_RAD = np.deg2rad(np.linspace(-90.0, 90.0, 512))


def _pixel_points(polar: np.ndarray) -> np.ndarray:
    """(N, 2) x, y of a polar image's nonzero pixels, polar row-major order, from the restated axes."""
    ri, ai = np.nonzero(polar)
    return np.stack([RANGES_M[ri] * np.cos(AZIMUTHS_RAD[ai]), RANGES_M[ri] * np.sin(AZIMUTHS_RAD[ai])], axis=1)


pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(default_model_dir() is None, reason="no shipped default model installed (models/)"),
]


def _mono8(radar: np.ndarray, header: Header) -> Image:
    """A RadarHD radar image as a sensor_msgs/Image, built field by field."""
    return Image(header=header, height=radar.shape[0], width=radar.shape[1], encoding="mono8", is_bigendian=0,
                 step=radar.shape[1], data=radar.astype(np.uint8).tobytes())


def test_shipped_model_through_the_node_on_real_frames(rclpy_context, tmp_path):
    model_dir = default_model_dir()
    recorded = json.loads((model_dir / "demo_sample_metrics.json").read_text())["methods"]
    config = json.loads((model_dir / "pipeline_config.json").read_text())
    # the rule restated: linear in the row from point_threshold at 0 m to point_threshold_far at 10.8 m
    far = config.get("point_threshold_far")
    near = config["point_threshold"]
    threshold = near if far is None else (near + (far - near) * np.linspace(0.0, 1.0, 256)[:, None]).astype(np.float32)
    pairs = [p for p in sample_pairs() if p.index % 5 == 0]
    local = FrameProcessor(model_dir, torch_threads=1)  # the node's defaults: backend auto, dtype auto
    chamfers = []
    node = NodeProcess(node_argv(*params(torch_threads=1, publish_bev=True, **{
        "qos_overrides./radar/heatmap.subscription.reliability": "reliable"})), tmp_path / "node.log")
    probe = Probe("shipped_probe")
    try:
        probe.subscribe(PointCloud2, "radarsfd/points", POINTS_QOS)
        probe.subscribe(Image, "radarsfd/bev", BEV_QOS)
        pub = probe.node.create_publisher(Image, "radar/heatmap", QoSProfile(depth=5, reliability=ReliabilityPolicy.RELIABLE))
        probe.spin_until(lambda: pub.get_subscription_count() > 0, NODE_START_TIMEOUT_S * 2, "the node", node)
        ours, radar_input = [], []
        for i, pair in enumerate(pairs):
            radar, lidar = load_png(pair.radar_path), load_png(pair.lidar_path)
            header = Header(frame_id="radar")
            header.stamp.sec = 700 + i
            key = stamp_key(header.stamp)

            def arrived(topic: str):
                return next((m for m in probe.messages(topic) if stamp_key(m.header.stamp) == key), None)

            def both() -> bool:
                return arrived("radarsfd/points") is not None and arrived("radarsfd/bev") is not None

            # resent until answered: a frame that arrives while the node still loads its model is dropped
            deadline = time.monotonic() + 180
            while not both() and time.monotonic() < deadline:
                assert node.alive(), f"the node exited\n{node.log()[-3000:]}"
                pub.publish(_mono8(radar, header))
                with contextlib.suppress(AssertionError):
                    probe.spin_until(both, 10, f"frame {pair.index}", node)
            assert both(), f"no output for frame {pair.index} within 180 s\n{node.log()[-3000:]}"
            bev_msg, cloud = arrived("radarsfd/bev"), arrived("radarsfd/points")
            assert (bev_msg.encoding, bev_msg.height, bev_msg.width) == ("32FC1", 256, 512)
            bev = np.frombuffer(bytes(bev_msg.data), dtype="<f4").reshape(256, 512)
            polar = np.where(bev > threshold, 255, 0).astype(np.uint8)
            # stamps and frames carry through
            assert stamp_key(cloud.header.stamp) == stamp_key(bev_msg.header.stamp) == key
            assert cloud.header.frame_id == bev_msg.header.frame_id == "radar"
            # the BEV is the core's for this frame
            expected = local.densify_bev(radar)
            assert np.abs(bev - expected.bev).max() <= BEV_TOLERANCE, f"frame {pair.index}: the node's BEV is not FrameProcessor's"
            # the cloud's content: exactly the pixels above the threshold, each at its own position
            fields = read_cloud(cloud)
            assert len(fields["x"]) == int((polar > 0).sum()), "points must be the BEV pixels above the threshold"
            got = np.stack([fields["x"], fields["y"]], axis=1)
            np.testing.assert_allclose(got, _pixel_points(polar), rtol=0, atol=POSITION_TOLERANCE_M,
                                       err_msg=f"frame {pair.index}: points are not the pixels' positions")
            np.testing.assert_array_equal(fields["z"], 0.0)
            np.testing.assert_allclose(got, expected.points[:, :2], rtol=0, atol=POSITION_TOLERANCE_M,
                                       err_msg=f"frame {pair.index}: points are not FrameProcessor's")
            # ... and they lie near the real lidar of this real frame
            chamfers.append(chamfer_mhd(got, _pixel_points(lidar))[0])
            assert chamfers[-1] <= CHAMFER_BOUND_M, (pair.index, chamfers)
            ours.append(score_polar_pair(polar, lidar))
            radar_input.append(score_polar_pair(radar, lidar))
        ours_s, radar_s = summarize(ours), summarize(radar_input)
        for k in KEYS:
            assert radar_s[k] == pytest.approx(recorded["radar_input"][k], abs=1e-9), k  # the same frames as recorded
        for k in ("cd_mean", "mhd_mean"):
            assert abs(ours_s[k] - recorded["radarsfd"][k]) <= MEAN_TOLERANCE_M, (k, ours_s[k], recorded["radarsfd"][k])
        for k in KEYS:
            assert ours_s[k] < recorded["radarhd"][k] and ours_s[k] < radar_s[k], (k, ours_s, recorded["radarhd"], radar_s)
    finally:
        probe.destroy()
        node.stop()
