"""bag-replay: a simulated bag through the node's per-frame code, scored, re-recorded; the ros2 run executable."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from radarsfd_core.cli import main as radarsfd_main
from radarsfd_core.errors import BagError
from radarsfd_core.eval.replay import crop_lidar_radarhd, latency_summary, lidar_polar_image
from radarsfd_core.frame_processing import FrameProcessor
from radarsfd_core.io.bag_writer import NODE_OUTPUT_TOPICS
from radarsfd_core.io.bags import iter_radar_lidar_pairs
from radarsfd_core.radar.scan import first_kept_range_m, scan_from_polar
from radarsfd_ros import bag_replay
from ros_testing import far_end_that_drops_some

THRESHOLD = 0.1
SUMMARY_KEYS = {"cd_mean", "cd_median", "mhd_mean", "mhd_median"}


def test_crop_lidar_the_radarhd_way():
    pts = np.array([[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0], [1.0, 0.0, 0.31], [1.0, 0.0, -0.3], [10.0, 5.0, 0.0],
                    [10.7, 0.5, 0.1]])
    np.testing.assert_array_equal(crop_lidar_radarhd(pts), [[1.0, 0.0], [1.0, 0.0], [10.7, 0.5]])
    img = lidar_polar_image(pts)
    assert img.shape == (256, 512) and img.dtype == np.uint8 and (img == 255).sum() == 2


def test_the_ros_executable_is_the_same_call(capsys):
    with pytest.raises(SystemExit) as done:
        bag_replay.main(["--help", "--ros-args", "-r", "__node:=x"])
    assert done.value.code == 0 and "radarsfd bag-replay" in capsys.readouterr().out


def test_latency_leaves_out_the_warm_up_frames():
    stages = ("preprocess_ms", "inference_ms", "postprocess_ms", "total_ms")
    timings = [dict.fromkeys(stages, v) for v in (900.0, 10.0, 30.0, 20.0)]
    after = latency_summary(timings, warmup=1)["total_ms"]
    assert (after["median"], after["max"], after["mean"]) == (20.0, 30.0, 20.0)
    assert latency_summary(timings[:1], warmup=1)["total_ms"]["max"] == 900.0  # nothing else left: kept


def test_bag_replay_writes_evaluate_schema_and_output_bag(sim_bag, tiny_model_dir, tmp_path, capsys):
    out, out_bag = tmp_path / "replay", tmp_path / "out_bag"
    # the ros2 run executable: the same library call as `radarsfd bag-replay`, ROS arguments dropped
    rc = bag_replay.main([str(sim_bag), "--out", str(out), "--write-bag", str(out_bag), "--model", str(tiny_model_dir),
                          "--threshold", str(THRESHOLD), "--torch-threads", "1", "--no-progress",
                          "--ros-args", "-p", "use_sim_time:=true"])
    assert rc == 0
    printed = capsys.readouterr().out
    assert "radarsfd" in printed and "cfar" in printed and "radar_input" in printed
    assert "after 1 warm-up frame" in printed and "backend torch" in printed and "median" in printed

    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["frames"] == 4 and set(metrics["methods"]) == {"radarsfd", "cfar", "radar_input"}
    for summary in metrics["methods"].values():
        assert set(summary) == SUMMARY_KEYS and all(np.isfinite(v) and v >= 0 for v in summary.values())
    assert {"preprocess_ms", "inference_ms", "postprocess_ms", "total_ms"} <= set(metrics["latency_ms"])
    assert set(metrics["latency_ms"]["total_ms"]) == {"mean", "median", "p95", "max"}
    assert metrics["latency_warmup_frames"] == 1
    assert metrics["settings"]["point_threshold"] == THRESHOLD and metrics["model"] == tiny_model_dir.name
    with open(out / "per_frame.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 12 and set(rows[0]) == {"traj", "index", "method", "cd", "mhd", "n_pred", "n_gt"}
    for name in ("cdf.png", "frames.png"):
        assert (out / name).stat().st_size > 1000

    # the output bag reads back with rosbags: four topics, one message per frame, input stamps,
    # and the cloud, grid, scan and BEV of each frame are what FrameProcessor computes for it
    from rosbags.highlevel import AnyReader

    pairs = list(iter_radar_lidar_pairs(sim_bag))
    local = FrameProcessor(tiny_model_dir, point_threshold=THRESHOLD)
    with AnyReader([out_bag]) as reader:
        topics = {c.topic: c for c in reader.connections}
        assert set(topics) == set(NODE_OUTPUT_TOPICS.values())
        assert {c.topic: c.msgtype for c in reader.connections} == {
            "/radarsfd/points": "sensor_msgs/msg/PointCloud2", "/radarsfd/occupancy": "nav_msgs/msg/OccupancyGrid",
            "/radarsfd/scan": "sensor_msgs/msg/LaserScan", "/radarsfd/bev": "sensor_msgs/msg/Image"}
        latched = [q.durability.name for q in topics["/radarsfd/occupancy"].ext.offered_qos_profiles]
        # the scan is a stream like the cloud (the node publishes both reliable, keep last 5): no latching
        assert [q.durability.name for q in topics["/radarsfd/scan"].ext.offered_qos_profiles] == [
            q.durability.name for q in topics["/radarsfd/points"].ext.offered_qos_profiles]
        assert "TRANSIENT_LOCAL" not in [q.durability.name for q in topics["/radarsfd/scan"].ext.offered_qos_profiles]
        clouds = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages([topics["/radarsfd/points"]])]
        grids = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages([topics["/radarsfd/occupancy"]])]
        bevs = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages([topics["/radarsfd/bev"]])]
        scans = [(reader.deserialize(raw, c.msgtype), log_ns)
                 for c, log_ns, raw in reader.messages([topics["/radarsfd/scan"]])]
    assert latched == ["TRANSIENT_LOCAL"]
    assert len(clouds) == len(grids) == len(bevs) == len(scans) == len(pairs)
    returns = 0
    # decoded per the ROS message spec, independently of radarsfd_core.io.messages
    for cloud, grid, bev, (scan, scan_log_ns), pair in zip(clouds, grids, bevs, scans, pairs):
        stamp = cloud.header.stamp.sec * 10**9 + cloud.header.stamp.nanosec
        assert stamp == pair.stamp_ns and cloud.header.frame_id == pair.radar_frame_id == grid.header.frame_id
        # the scan: the cloud's header, logged at the input stamp
        assert (scan.header.stamp.sec, scan.header.stamp.nanosec, scan.header.frame_id) == (
            cloud.header.stamp.sec, cloud.header.stamp.nanosec, cloud.header.frame_id)
        assert scan_log_ns == pair.stamp_ns
        assert [(f.name, f.offset, f.datatype, f.count) for f in cloud.fields] == [
            ("x", 0, 7, 1), ("y", 4, 7, 1), ("z", 8, 7, 1), ("intensity", 12, 7, 1)]
        assert (cloud.height, cloud.point_step, cloud.row_step, cloud.is_bigendian) == (1, 16, 16 * cloud.width, False)
        rec = np.frombuffer(cloud.data.tobytes(), dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("i", "<f4")])
        expected = local.process_adc(pair.cube)
        np.testing.assert_array_equal(np.stack([rec["x"], rec["y"], rec["z"]], 1), expected.points)
        np.testing.assert_array_equal(rec["i"], expected.intensity)
        assert (grid.info.width, grid.info.height) == expected.occupancy.data.shape[::-1]
        assert grid.info.resolution == pytest.approx(expected.occupancy.resolution_m)
        assert (grid.info.origin.position.x, grid.info.origin.position.y) == pytest.approx(expected.occupancy.origin_xy)
        assert grid.info.origin.orientation.w == 1.0
        np.testing.assert_array_equal(grid.data.reshape(grid.info.height, grid.info.width), expected.occupancy.data)
        assert (bev.encoding, bev.height, bev.width, bev.step, bev.is_bigendian) == ("32FC1", 256, 512, 2048, 0)
        np.testing.assert_array_equal(np.frombuffer(bev.data.tobytes(), "<f4").reshape(256, 512), expected.bev)
        # the scan is what the node publishes for this frame (RadarChannel.publish): scan_from_polar of the
        # frame's points within its field of view from the radar config's first kept range, scan_time its
        # frame period; float32 message fields, compared exactly against float32 of the expected values
        want = scan_from_polar(expected.polar_uint8, expected.intensity, expected.settings.field_of_view_deg,
                               first_kept_range_m(pair.radar_config))
        for field in ("angle_min", "angle_max", "angle_increment", "range_min", "range_max"):
            assert getattr(scan, field) == np.float32(getattr(want, field)), field
        assert scan.scan_time == np.float32(pair.radar_config.frame_period_s) and scan.scan_time > 0
        assert scan.time_increment == 0.0
        ranges = np.asarray(scan.ranges)
        intensities = np.asarray(scan.intensities)
        assert ranges.dtype == intensities.dtype == np.float32 and ranges.shape == intensities.shape == want.ranges.shape
        np.testing.assert_array_equal(ranges, want.ranges)  # +inf where no return, on the same bearings
        np.testing.assert_array_equal(intensities, want.intensities)
        assert np.all(np.isfinite(ranges) | np.isposinf(ranges)) and np.all(intensities[np.isinf(ranges)] == 0)
        returns += int(np.isfinite(ranges).sum())
        assert np.isinf(ranges).any(), "a frame with a return on every bearing: +inf not exercised"
    assert returns > 0 and np.any([np.asarray(s.intensities).max() > 0 for s, _ in scans]), \
        "the replayed scans hold no return: nothing compared"


def test_bag_replay_frame_range_and_errors(sim_bag, tiny_model_dir, tmp_path, capsys):
    out = tmp_path / "range"
    assert radarsfd_main(["bag-replay", str(sim_bag), "--out", str(out), "--model", str(tiny_model_dir), "--start", "1",
                          "--stop", "3", "--grid-frames", "0", "--no-progress"]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["frames"] == 2 and metrics["frames_skipped"] == 2 and not (out / "frames.png").exists()
    capsys.readouterr()

    replay = ["bag-replay", str(sim_bag), "--out", str(out)]
    assert radarsfd_main(["bag-replay", str(tmp_path / "missing"), "--out", str(out), "--model", str(tiny_model_dir)]) == 2
    assert "radarsfd bag-replay: error: " in (err := capsys.readouterr().err) and "no such file" in err
    assert radarsfd_main([*replay, "--model", str(tmp_path)]) == 2
    assert "pipeline_config.json" in capsys.readouterr().err
    assert radarsfd_main([*replay, "--model", str(tiny_model_dir), "--radar-topic", "/nope"]) == 2
    assert "/nope" in capsys.readouterr().err
    with pytest.raises(BagError, match="exists already"):
        from radarsfd_core.eval.replay import replay_bag

        replay_bag(sim_bag, out, FrameProcessor(tiny_model_dir), write_bag=sim_bag, progress=False)


@pytest.mark.parametrize("precision", ["float32", "bfloat16"])
def test_bag_replay_threshold_far_replays_a_ramp(sim_bag, tiny_model_dir, tmp_path, capsys, precision):
    """--threshold-far makes the replay's threshold the ramp FrameProcessor publishes with it, at the
    precision named (--dtype): the far end is taken from that precision's own BEV, so it drops points in each."""
    cube = next(iter(iter_radar_lidar_pairs(sim_bag))).cube
    constant = FrameProcessor(tiny_model_dir, point_threshold=THRESHOLD, backend="torch", dtype=precision).process_adc(cube)
    assert constant.settings.point_threshold_far is None and FrameProcessor(
        tiny_model_dir, backend="torch", dtype=precision).precision == precision
    far = far_end_that_drops_some(constant.bev, THRESHOLD)
    out = tmp_path / "replay_ramp"
    assert bag_replay.main([str(sim_bag), "--out", str(out), "--model", str(tiny_model_dir), "--backend", "torch",
                            "--dtype", precision, "--threshold", str(THRESHOLD), "--threshold-far", str(far), "--stop",
                            "1", "--grid-frames", "0", "--torch-threads", "1", "--no-progress"]) == 0
    assert f"backend torch, {precision}," in capsys.readouterr().out  # the replay ran the precision named
    metrics = json.loads((out / "metrics.json").read_text())
    assert (metrics["settings"]["point_threshold"], metrics["settings"]["point_threshold_far"]) == (THRESHOLD, far)
    with open(out / "per_frame.csv") as fh:
        ours = [r for r in csv.DictReader(fh) if r["method"] == "radarsfd"]
    ramp = FrameProcessor(tiny_model_dir, point_threshold=THRESHOLD, point_threshold_far=far, backend="torch",
                          dtype=precision).process_adc(cube)
    from radarsfd_core.eval.metrics import polar_to_eval_points

    n_ramp, n_constant = (len(polar_to_eval_points(r.polar_uint8)) for r in (ramp, constant))
    assert len(ours) == 1 and 0 < n_ramp < n_constant and int(ours[0]["n_pred"]) == n_ramp
