"""radarsfd/scan (sensor_msgs/LaserScan) from the live node on real radar frames, checked against its own cloud.

The shipped model runs in a real ``densify_node`` process; 10 real RadarHD frames of the shipped sample go in on
``radar/heatmap``. For each frame the scan is projected back to points (``angle_min + i * angle_increment``,
inf skipped) and compared with the nearest return per bearing computed here from the same frame's
``radarsfd/points`` (``ros_testing.read_cloud``: atan2 / hypot, binned to the scan's bearings), independently
of the package's scan and geometry code: the same bearings have returns, the ranges agree within one polar
range bin, and each return carries the confidence of that point. Stamps and frames are the cloud's;
range_min is the first range preprocessing keeps (bin 6 of the radar's range axis), range_max 10.8 m,
scan_time the radar's frame period. ``publish_scan:=false`` turns the scan off and leaves the cloud;
set true while the node runs, the next frame has its scan.
"""

from __future__ import annotations

import contextlib
import math
import time

import numpy as np
import pytest
import rclpy
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import Image, LaserScan, PointCloud2
from std_msgs.msg import Header

from radarsfd_core.defaults import default_model_dir
from radarsfd_core.errors import MessageFormatError
from radarsfd_core.eval.real_sample import sample_pairs
from radarsfd_core.io.datasets.radarhd import load_png
from radarsfd_core.radar.config import default_radar_config
from radarsfd_core.radar.preprocess import SKIP_RANGE_BINS
from radarsfd_core.radar.scan import ScanArray
from radarsfd_ros.conversions import laser_scan_from_array
from radarsfd_ros.densify_node import POINTS_QOS
from ros_testing import NODE_START_TIMEOUT_S, NodeProcess, Probe, node_argv, params, read_cloud, stamp_key

#: one polar range bin: rows linspace(0, 10.8, 256)
RANGE_BIN_M = 10.8 / 255
#: the polar grid's bearing step, linspace(-90, 90, 512) deg, and the default 140 deg field of view on it:
#: columns 57..454, the last at 90 - 57 * 180 / 511 = 69.92 deg
GRID_STEP_RAD = math.radians(180.0 / 511)
FOV_EDGE_RAD = math.radians(90.0 - 57 * 180.0 / 511)
FOV_BEAMS = 398
#: float32 message fields against float64 values
FLOAT32_TOL = 1e-6
#: a cloud point's range / bearing against the interval edges (float32 x, y of float64 nodes)
EDGE_TOL = 1e-4

pytestmark = pytest.mark.skipif(default_model_dir() is None, reason="no shipped default model installed (models/)")


def _mono8(radar: np.ndarray, header: Header) -> Image:
    return Image(header=header, height=radar.shape[0], width=radar.shape[1], encoding="mono8", is_bigendian=0,
                 step=radar.shape[1], data=radar.astype(np.uint8).tobytes())


@contextlib.contextmanager
def _node_session(tmp_path, **extra):
    """A densify_node process with the shipped model (one torch thread) and a probe that feeds it real frames."""
    node = NodeProcess(node_argv(*params(torch_threads=1, **extra, **{
        "qos_overrides./radar/heatmap.subscription.reliability": "reliable"})), tmp_path / "node.log")
    probe = Probe("laser_scan_probe")
    try:
        probe.subscribe(PointCloud2, "radarsfd/points", POINTS_QOS)
        probe.subscribe(LaserScan, "radarsfd/scan", POINTS_QOS)
        probe.pub = probe.node.create_publisher(Image, "radar/heatmap",
                                                QoSProfile(depth=5, reliability=ReliabilityPolicy.RELIABLE))
        probe.spin_until(lambda: probe.pub.get_subscription_count() > 0, NODE_START_TIMEOUT_S, "the node", node)
        probe.process = node
        yield probe
    finally:
        probe.destroy()
        node.stop()


def _send(probe, pair, sec: int, wait_for_scan: bool):
    """Send one real frame stamped ``sec`` until its cloud (and scan) arrive; (cloud, scan or None)."""
    header = Header(frame_id="radar")
    header.stamp.sec, header.stamp.nanosec = sec, 1234
    key = stamp_key(header.stamp)

    def arrived(topic: str):
        return next((m for m in probe.messages(topic) if stamp_key(m.header.stamp) == key), None)

    def done() -> bool:
        return arrived("radarsfd/points") is not None and (not wait_for_scan or arrived("radarsfd/scan") is not None)

    radar = load_png(pair.radar_path)
    deadline = time.monotonic() + 120
    while not done() and time.monotonic() < deadline:  # resent: a frame sent while the model loads is dropped
        assert probe.process.alive(), f"the node exited\n{probe.process.log()[-3000:]}"
        probe.pub.publish(_mono8(radar, header))
        with contextlib.suppress(AssertionError):
            probe.spin_until(done, 5, f"frame {pair.index}", probe.process)
    assert done(), f"no output for frame {pair.index} within 120 s\n{probe.process.log()[-3000:]}"
    return arrived("radarsfd/points"), arrived("radarsfd/scan")


def _frames(n: int):
    """``n`` real frames spread over the shipped sample (10: indices 40, 50, ..., 130)."""
    pairs = sample_pairs()
    return pairs[::len(pairs) // n][:n]


def _nearest_per_bearing(x, y, angle_min, increment, n, range_min, range_max):
    """Per bearing i (angle_min + i * increment), the smallest range of the points on it within
    [range_min, range_max] and that point's position in (x, y); inf / -1 where none."""
    rng = np.hypot(x, y)
    in_range = (rng >= range_min - EDGE_TOL) & (rng <= range_max + EDGE_TOL)  # (0, 0) has no bearing: range first
    bearing = np.arctan2(y, x)
    beam = np.rint((bearing - angle_min) / increment).astype(np.int64)
    on_grid = np.abs(bearing - (angle_min + beam * increment)) < increment / 4  # points lie on the grid's bearings
    assert on_grid[in_range].all(), "a point off the polar grid's bearings"
    keep = in_range & (beam >= 0) & (beam < n)
    nearest = np.full(n, np.inf)
    which = np.full(n, -1)
    for k in np.flatnonzero(keep):
        if rng[k] < nearest[beam[k]]:
            nearest[beam[k]], which[beam[k]] = rng[k], k
    return nearest, which


def test_scan_is_the_nearest_return_of_each_bearing_of_the_cloud(rclpy_context, tmp_path):
    config = default_radar_config()
    # preprocessing's range axis: linspace(0, range_axis_max_m, samples_per_chirp) (RadarHD's 21.59 m) when set
    step = (config.range_axis_max_m / (config.samples_per_chirp - 1) if config.range_axis_max_m is not None
            else config.range_resolution_m)
    range_min = SKIP_RANGE_BINS * step
    with _node_session(tmp_path) as probe:
        frames = [(pair.index, 900 + i, *_send(probe, pair, 900 + i, wait_for_scan=True))
                  for i, pair in enumerate(_frames(10))]
    returns = []
    for index, sec, cloud, scan in frames:
        what = f"frame {index}"
        key = (sec, 1234)
        # header, the fixed fields
        assert stamp_key(scan.header.stamp) == stamp_key(cloud.header.stamp) == key, what
        assert scan.header.frame_id == cloud.header.frame_id == "radar", what
        assert scan.range_min == pytest.approx(range_min, abs=FLOAT32_TOL), what
        assert scan.range_max == pytest.approx(10.8, abs=FLOAT32_TOL), what
        assert scan.scan_time == pytest.approx(config.frame_period_s, abs=FLOAT32_TOL), what
        assert scan.time_increment == 0.0, what
        # the bearings: the polar grid's, within the default 140 deg field of view
        n = len(scan.ranges)
        assert n == len(scan.intensities) == FOV_BEAMS, what
        assert scan.angle_increment == pytest.approx(GRID_STEP_RAD, abs=FLOAT32_TOL), what
        assert scan.angle_min == pytest.approx(-FOV_EDGE_RAD, abs=FLOAT32_TOL), what
        assert scan.angle_max == pytest.approx(FOV_EDGE_RAD, abs=FLOAT32_TOL), what
        assert scan.angle_min + (n - 1) * scan.angle_increment == pytest.approx(scan.angle_max, abs=1e-5), what
        ranges = np.asarray(scan.ranges, dtype=np.float64)
        intensities = np.asarray(scan.intensities, dtype=np.float64)
        assert not np.isnan(ranges).any() and not np.isneginf(ranges).any(), what
        # the scan as points, and the nearest return per bearing of the scan's points and of the cloud
        finite = np.isfinite(ranges)
        theta = scan.angle_min + np.arange(n) * scan.angle_increment
        sx, sy = ranges[finite] * np.cos(theta[finite]), ranges[finite] * np.sin(theta[finite])
        fields = read_cloud(cloud)
        cx, cy = fields["x"].astype(np.float64), fields["y"].astype(np.float64)
        grid = (scan.angle_min, scan.angle_increment, n, scan.range_min, scan.range_max)
        scan_nearest, _ = _nearest_per_bearing(sx, sy, *grid)
        cloud_nearest, which = _nearest_per_bearing(cx, cy, *grid)
        np.testing.assert_array_equal(np.isfinite(scan_nearest), finite,
                                      err_msg=f"{what}: a scan point off its bearing")
        np.testing.assert_array_equal(finite, np.isfinite(cloud_nearest),
                                      err_msg=f"{what}: bearings with a return differ from the cloud's")
        np.testing.assert_allclose(scan_nearest[finite], cloud_nearest[finite], rtol=0, atol=RANGE_BIN_M,
                                   err_msg=f"{what}: ranges are not the cloud's nearest returns")
        # the return's confidence is that point's published intensity; 0 where there is none
        np.testing.assert_array_equal(intensities[finite], fields["intensity"][which[finite]].astype(np.float64),
                                      err_msg=f"{what}: intensities are not the nearest points'")
        np.testing.assert_array_equal(intensities[~finite], 0.0, err_msg=what)
        returns.append(int(finite.sum()))
    assert min(returns) >= 100, f"real frames with too few returns to test anything: {returns}"


def test_publish_scan_false_publishes_no_scan_and_the_cloud_still_comes(rclpy_context, tmp_path):
    first, second, third = _frames(3)
    with _node_session(tmp_path, publish_scan=False) as probe:
        for sec, pair in ((950, first), (951, second)):
            cloud, _ = _send(probe, pair, sec, wait_for_scan=False)
            assert cloud is not None and cloud.width > 0
        probe.spin_for(1.0)  # a scan sent with the last cloud has time to arrive
        assert probe.messages("radarsfd/scan") == [], "LaserScan messages with publish_scan:=false"
        # a runtime parameter: turned on, the next frame has its scan
        client = AsyncParameterClient(probe.node, "densify_node")
        assert client.wait_for_services(timeout_sec=10.0)
        future = client.set_parameters([Parameter("publish_scan", value=True)])
        rclpy.spin_until_future_complete(probe.node, future, timeout_sec=10.0)
        assert future.result().results[0].successful, future.result().results[0].reason
        _, scan = _send(probe, third, 952, wait_for_scan=True)
        assert scan is not None and len(scan.ranges) == FOV_BEAMS


def _scan_array() -> ScanArray:
    return ScanArray(-0.5, 0.5, 0.25, 0.25, 10.8, np.array([1.0, np.inf, 2.5, np.inf, 10.8], np.float32),
                     np.array([0.6, 0.0, 0.3, 0.0, 0.9], np.float32))


def test_laser_scan_from_array_fields_through_dds_bytes():
    header = Header(frame_id="radar")
    header.stamp.sec, header.stamp.nanosec = 12, 345
    scan = _scan_array()
    msg = deserialize_message(serialize_message(laser_scan_from_array(scan, header, 0.05)), LaserScan)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec, msg.header.frame_id) == (12, 345, "radar")
    for field in ("angle_min", "angle_max", "angle_increment", "range_min", "range_max"):
        assert getattr(msg, field) == pytest.approx(getattr(scan, field), abs=FLOAT32_TOL), field
    assert msg.scan_time == pytest.approx(0.05, abs=FLOAT32_TOL) and msg.time_increment == 0.0
    np.testing.assert_array_equal(np.asarray(msg.ranges, np.float32), scan.ranges)
    np.testing.assert_array_equal(np.asarray(msg.intensities, np.float32), scan.intensities)
    assert laser_scan_from_array(scan, header, frame_id="base_radar").header.frame_id == "base_radar"
    assert laser_scan_from_array(scan).header.frame_id == ""


@pytest.mark.parametrize("change, words", [
    (dict(ranges=np.ones(4, np.float32)), "expected 5 ranges and intensities"),
    (dict(intensities=np.ones(6, np.float32)), "expected 5 ranges and intensities"),
    (dict(angle_max=1.0), "expected 7 ranges"),
])
def test_laser_scan_from_array_refuses_arrays_that_do_not_fit_the_angles(change, words):
    with pytest.raises(MessageFormatError, match=words):
        laser_scan_from_array(_scan_array()._replace(**change))
    with pytest.raises(MessageFormatError, match="scan_time_s"):
        laser_scan_from_array(_scan_array(), scan_time_s=-1.0)
