"""densify_node end to end: a node process with the tiny model, this process publishing frames over DDS.

The tiny random model cannot be accurate, so these tests check structure and consistency: the
published cloud decodes (independent reader) to exactly the points :class:`FrameProcessor` computes
for the same frame, the grid marks those cells occupied, stamps and frames carry through, bad input
is counted and survived, and overload drops frames instead of queueing them.
"""

from __future__ import annotations

import sys
import time
from typing import Callable

import numpy as np
import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import OccupancyGrid
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Image, PointCloud2
from std_msgs.msg import Header

from radarsfd_core.frame_processing import FrameProcessor
from radarsfd_core.radar.preprocess import radar_bev
from radarsfd_core.radar.config import default_radar_config
from radarsfd_core.sim.point_targets import point_target_cube
from radarsfd_ros.conversions import image_from_bev, image_from_cube
from radarsfd_ros.densify_node import BEV_QOS, DIAGNOSTICS_QOS, OCCUPANCY_QOS, POINTS_QOS
from ros_testing import (
    NODE_START_TIMEOUT_S, NodeProcess, Probe, diagnostics_values, far_end_that_drops_some, node_argv, params, read_cloud,
    stamp_key,
)

#: the tiny model's BEV lies around 0.05..0.12; this threshold keeps a few thousand points
THRESHOLD = 0.1
SAMPLES = 2  # K > 1 so the confidence uses the spread
RELIABLE = QoSProfile(depth=5, reliability=ReliabilityPolicy.RELIABLE)
POINTS, OCCUPANCY, BEV, DIAG = "radarsfd/points", "radarsfd/occupancy", "radarsfd/bev", "/diagnostics"


@pytest.fixture(scope="module")
def node(rclpy_context, tiny_model_dir, tmp_path_factory):
    """The node under test, inputs made reliable through the standard QoS override parameters."""
    argv = node_argv(*params(
        model_dir=tiny_model_dir, point_threshold=THRESHOLD, samples=SAMPLES, torch_threads=1, publish_bev=True,
        diagnostics_period_s=0.2,
        **{"qos_overrides./radar/adc.subscription.reliability": "reliable",
           "qos_overrides./radar/heatmap.subscription.reliability": "reliable"},
    ))
    proc = NodeProcess(argv, tmp_path_factory.mktemp("logs") / "densify_node.log")
    yield proc
    rc = proc.stop()
    assert rc == 0, f"node exited with {rc} on SIGINT\n{proc.log()[-2000:]}"


@pytest.fixture(scope="module")
def probe(node):
    p = Probe("densify_probe")
    p.subscribe(PointCloud2, POINTS, POINTS_QOS)
    p.subscribe(OccupancyGrid, OCCUPANCY, OCCUPANCY_QOS)
    p.subscribe(Image, BEV, BEV_QOS)
    p.subscribe(DiagnosticArray, DIAG, DIAGNOSTICS_QOS)
    p.adc = p.node.create_publisher(Image, "radar/adc", RELIABLE)
    p.heatmap = p.node.create_publisher(Image, "radar/heatmap", RELIABLE)
    p.clock = p.node.create_publisher(Clock, "/clock", 10)
    p.spin_until(lambda: any(diagnostics_values(m) for m in p.messages(DIAG)), NODE_START_TIMEOUT_S,
                 "the node's first /diagnostics", node)
    p.spin_until(lambda: p.adc.get_subscription_count() and p.heatmap.get_subscription_count()
                 and p.node.count_publishers(POINTS), 10, "discovery", node)
    p.params = AsyncParameterClient(p.node, "densify_node")
    assert p.params.wait_for_services(timeout_sec=10.0)
    yield p
    p.destroy()


@pytest.fixture(scope="module")
def local(tiny_model_dir):
    """The same per-frame core in this process, for the consistency checks."""
    return FrameProcessor(tiny_model_dir, point_threshold=THRESHOLD, samples=SAMPLES, torch_threads=1)


_next_stamp = [1000]


def fresh_header(frame_id: str = "radar_link") -> Header:
    _next_stamp[0] += 1
    h = Header(frame_id=frame_id)
    h.stamp.sec, h.stamp.nanosec = _next_stamp[0], 123_456_789
    return h


def output_for(probe: Probe, topic: str, stamp) -> object | None:
    key = stamp_key(stamp)
    return next((m for m in reversed(probe.messages(topic)) if stamp_key(m.header.stamp) == key), None)


def send(probe: Probe, pub, msg, node: NodeProcess, timeout: float = 20.0, bev: bool = False):
    """Publish one frame and wait for its cloud and grid (and BEV); returns them."""
    pub.publish(msg)
    topics = [POINTS, OCCUPANCY] + ([BEV] if bev else [])
    probe.spin_until(lambda: all(output_for(probe, t, msg.header.stamp) for t in topics), timeout,
                     f"outputs stamped {stamp_key(msg.header.stamp)}", node)
    return [output_for(probe, t, msg.header.stamp) for t in topics]


def newest_diagnostics(probe: Probe, newer_than: float = 0.0) -> dict[str, str] | None:
    """The values of the newest /diagnostics the probe received after ``newer_than``, or None."""
    for t, m in reversed(probe.received[DIAG]):
        if t <= newer_than:
            return None
        if values := diagnostics_values(m):
            return values
    return None


def latest_diagnostics(probe: Probe, newer_than: float = 0.0) -> dict[str, str]:
    probe.spin_until(lambda: newest_diagnostics(probe, newer_than) is not None, 5, "a fresh /diagnostics")
    return newest_diagnostics(probe, newer_than)


def settled_diagnostics(probe: Probe, ready: Callable[[dict[str, str]], bool], timeout: float = 10.0) -> dict[str, str]:
    """The newest fresh /diagnostics once ``ready`` holds for it (AssertionError after ``timeout``).

    Input topics are SensorDataQoS and the probe stamps a message when it spins, not when it was
    sent: a frame can reach the node's callback after the output of a later frame on another topic
    has reached the probe, so counts are read once they have settled, then checked exactly.
    """
    start = time.monotonic()
    probe.spin_until(lambda: (v := newest_diagnostics(probe, start)) is not None and ready(v), timeout,
                     "the frame counts to settle")
    return newest_diagnostics(probe, start)


def set_params(probe: Probe, **values):
    fut = probe.params.set_parameters([Parameter(k, value=v) for k, v in values.items()])
    rclpy.spin_until_future_complete(probe.node, fut, timeout_sec=10.0)
    return fut.result().results


def assert_cloud_matches(cloud, expected, frame_id: str, stamp) -> None:
    """Layout, header and content of a published cloud against the local FrameProcessor result."""
    assert cloud.header.frame_id == frame_id and stamp_key(cloud.header.stamp) == stamp_key(stamp)
    assert [(f.name, f.offset, f.datatype, f.count) for f in cloud.fields] == [
        ("x", 0, 7, 1), ("y", 4, 7, 1), ("z", 8, 7, 1), ("intensity", 12, 7, 1)]
    assert (cloud.point_step, cloud.height, cloud.is_bigendian, cloud.is_dense) == (16, 1, False, True)
    assert cloud.row_step == 16 * cloud.width
    decoded = read_cloud(cloud)
    xyz = np.stack([decoded["x"], decoded["y"], decoded["z"]], axis=1)
    assert len(expected.points) > 100, "threshold leaves too few points for a meaningful check"
    np.testing.assert_array_equal(xyz.astype(np.float32), expected.points)
    np.testing.assert_allclose(decoded["intensity"], expected.intensity, rtol=0, atol=1e-6)
    assert np.all(xyz[:, 2] == 0) and np.all(xyz[:, 0] >= 0) and np.all(np.hypot(xyz[:, 0], xyz[:, 1]) <= 10.8 + 1e-4)
    assert 0.0 <= decoded["intensity"].min() and decoded["intensity"].max() <= 1.0


def assert_grid_marks(grid, points: np.ndarray, frame_id: str, stamp, fov_deg: float = 140.0) -> np.ndarray:
    """Every point's cell > 50, cells outside range / field of view -1; returns the grid array."""
    assert grid.header.frame_id == frame_id and stamp_key(grid.header.stamp) == stamp_key(stamp)
    info = grid.info
    data = np.asarray(grid.data, dtype=np.int8).reshape(info.height, info.width)  # [row = y, col = x]
    res = info.resolution
    assert (info.origin.orientation.w, info.origin.position.x) == (1.0, 0.0)
    # points well inside the known area (a point at the range or azimuth limit may sit in a cell
    # whose centre lies outside it, and that cell is unknown by definition)
    r, az = np.hypot(points[:, 0], points[:, 1]), np.degrees(np.arctan2(points[:, 1], points[:, 0]))
    points = points[(r > 0.3) & (r < 10.8 - 2 * res) & (np.abs(az) < fov_deg / 2 - 2.0)]
    assert len(points) > 50
    col = np.floor((points[:, 0] - info.origin.position.x) / res).astype(int)
    row = np.floor((points[:, 1] - info.origin.position.y) / res).astype(int)
    inside = (col >= 0) & (col < info.width) & (row >= 0) & (row < info.height)
    assert inside.mean() > 0.95
    assert np.all(data[row[inside], col[inside]] > 50), "a cell holding a point is not occupied"
    cx = info.origin.position.x + (np.arange(info.width) + 0.5) * res
    cy = info.origin.position.y + (np.arange(info.height) + 0.5) * res
    gx, gy = np.meshgrid(cx, cy)
    outside = (np.hypot(gx, gy) > 10.8 + res) | (np.abs(np.degrees(np.arctan2(gy, gx))) > fov_deg / 2 + 1.0)
    assert outside.any() and np.all(data[outside] == -1), "cells outside range / field of view must be unknown"
    assert data.min() >= -1 and data.max() <= 100
    return data


def test_adc_frame_gives_cloud_grid_and_bev_of_that_frame(node, probe, local, sim_frames):
    frame = sim_frames[0]
    msg = image_from_cube(frame.cube, fresh_header("radar_link"))
    cloud, grid, bev = send(probe, probe.adc, msg, node, bev=True)
    expected = local.process_adc(frame.cube)
    assert_cloud_matches(cloud, expected, "radar_link", msg.header.stamp)
    data = assert_grid_marks(grid, expected.points, "radar_link", msg.header.stamp)
    np.testing.assert_array_equal(data, expected.occupancy.data)
    assert (bev.encoding, bev.height, bev.width, bev.header.frame_id) == ("32FC1", 256, 512, "radar_link")
    np.testing.assert_array_equal(np.frombuffer(bytes(bev.data), "<f4").reshape(256, 512), expected.bev)


def test_heatmap_input_mono8_and_32fc1(node, probe, local, sim_frames):
    bev_u8 = radar_bev(sim_frames[1].cube, default_radar_config())
    for image in (bev_u8, bev_u8.astype(np.float32) / 255.0):
        msg = image_from_bev(image, fresh_header("radar_heatmap"))
        cloud, grid = send(probe, probe.heatmap, msg, node)
        expected = local.densify_bev(image)
        assert_cloud_matches(cloud, expected, "radar_heatmap", msg.header.stamp)
        assert_grid_marks(grid, expected.points, "radar_heatmap", msg.header.stamp)


def test_runtime_parameters_validate_then_apply(node, probe, local, sim_frames):
    results = set_params(probe, frame_id="radar_override", field_of_view_deg=120.0)
    assert all(r.successful for r in results), [r.reason for r in results]
    try:
        msg = image_from_cube(sim_frames[2].cube, fresh_header("radar_link"))
        cloud, grid = send(probe, probe.adc, msg, node)
        expected = FrameProcessor(local.pipeline, point_threshold=THRESHOLD, samples=SAMPLES,
                                  field_of_view_deg=120.0).process_adc(sim_frames[2].cube)
        assert_cloud_matches(cloud, expected, "radar_override", msg.header.stamp)
        assert_grid_marks(grid, expected.points, "radar_override", msg.header.stamp, fov_deg=120.0)
    finally:
        assert all(r.successful for r in set_params(probe, frame_id="", field_of_view_deg=140.0))

    bad = {"point_threshold": 1.0, "samples": 1000, "model_dir": "/elsewhere", "steps": -3}
    for name, value in bad.items():
        (result,) = set_params(probe, **{name: value})
        assert not result.successful and result.reason, name
    (r_thr,) = set_params(probe, point_threshold=1.0)
    assert "point_threshold" in r_thr.reason
    (r_ro,) = set_params(probe, model_dir="/elsewhere")
    assert "read-only" in r_ro.reason.lower() or "read only" in r_ro.reason.lower()
    # all-or-nothing: one bad value in a batch leaves the good one unapplied
    fut = probe.params.set_parameters_atomically([Parameter("seed", value=7), Parameter("point_threshold", value=2.0)])
    rclpy.spin_until_future_complete(probe.node, fut, timeout_sec=10.0)
    assert not fut.result().result.successful
    assert latest_diagnostics(probe, time.monotonic())["seed"] == "0"


def test_point_threshold_far_makes_the_threshold_a_ramp(node, probe, local, sim_frames):
    """The node's point_threshold_far publishes what FrameProcessor's ramp does; < 0 returns to the constant.

    Precision: the node and ``local`` both run this session's ``auto`` (the CPU's, or RADARSFD_PRECISION's),
    checked below from the node's log. The tiny model's values above THRESHOLD lie within bfloat16's step
    of it, so the far end is taken from that precision's own BEV (``far_end_that_drops_some``)."""
    precision = local.precision
    assert f"backend torch on cpu, {precision}; settings" in node.log(), "the node runs another precision than local"
    cube = sim_frames[2].cube
    constant = local.process_adc(cube)
    far = far_end_that_drops_some(constant.bev, THRESHOLD)
    ramp = FrameProcessor(local.pipeline, point_threshold=THRESHOLD, point_threshold_far=far, samples=SAMPLES).process_adc(cube)
    assert 0 < len(ramp.points) < len(constant.points), precision  # the ramp drops some far points here
    assert all(r.successful for r in set_params(probe, point_threshold_far=far))
    try:
        msg = image_from_cube(cube, fresh_header("radar_link"))
        cloud, grid = send(probe, probe.adc, msg, node)
        assert_cloud_matches(cloud, ramp, "radar_link", msg.header.stamp)
        assert_grid_marks(grid, ramp.points, "radar_link", msg.header.stamp)
        assert latest_diagnostics(probe, time.monotonic())["point_threshold_far"] == str(far)
    finally:
        assert all(r.successful for r in set_params(probe, point_threshold_far=-1.0))
    (bad,) = set_params(probe, point_threshold_far=1.0)
    assert not bad.successful and "point_threshold_far" in bad.reason
    msg = image_from_cube(cube, fresh_header("radar_link"))
    cloud, _ = send(probe, probe.adc, msg, node)
    assert_cloud_matches(cloud, local.process_adc(cube), "radar_link", msg.header.stamp)


BAD_INPUTS = {
    "adc encoding": ("adc", lambda m: setattr(m, "encoding", "16UC2"), "encoding"),
    "adc size": ("adc", lambda m: (setattr(m, "height", 100), setattr(m, "data", bytes(m.data)[: 100 * m.step])), "height x width"),
    "adc truncated": ("adc", lambda m: setattr(m, "data", bytes(m.data)[:-4000]), "data: expected"),
    "adc step": ("adc", lambda m: setattr(m, "step", m.step + 2), "step"),
    "adc big-endian": ("adc", lambda m: setattr(m, "is_bigendian", 1), "is_bigendian"),
    "heatmap encoding": ("heatmap", lambda m: setattr(m, "encoding", "rgb8"), "encoding"),
    "heatmap size": ("heatmap", lambda m: (setattr(m, "height", 128), setattr(m, "data", bytes(m.data)[: 128 * m.step])), "height x width"),
    "heatmap NaN": ("heatmap", lambda m: setattr(m, "data", np.full((256, 64), np.nan, "<f4").tobytes()), "NaN"),
    "heatmap range": ("heatmap", lambda m: setattr(m, "data", np.full((256, 64), 2.0, "<f4").tobytes()), "[0, 1]"),
    "heatmap truncated": ("heatmap", lambda m: setattr(m, "data", bytes(m.data)[:-10]), "data: expected"),
}


def test_bad_input_rejected_counted_and_good_frames_flow(node, probe, sim_frames):
    good_cube = sim_frames[0].cube
    probe.spin_for(0.3)  # drain queued /diagnostics, so the next one is fresh
    before = latest_diagnostics(probe, time.monotonic())
    for name, (kind, spoil, _) in BAD_INPUTS.items():
        if kind == "adc":
            bad = image_from_cube(good_cube, fresh_header())
        else:
            bad = image_from_bev(np.full((256, 64), 0.5, np.float32), fresh_header())
        spoil(bad)
        (probe.adc if kind == "adc" else probe.heatmap).publish(bad)
        good = image_from_cube(good_cube, fresh_header())
        send(probe, probe.adc, good, node)  # the next good frame still comes out
        assert output_for(probe, POINTS, bad.header.stamp) is None, f"{name}: a rejected frame was published"
    assert node.alive()
    n_bad = {kind: sum(1 for k, _, _ in BAD_INPUTS.values() if k == kind) for kind in ("adc", "heatmap")}
    key = {kind: f"frames_rejected.radar/{kind}" for kind in n_bad}
    after = settled_diagnostics(probe, lambda v: all(
        int(v.get(key[k], 0)) - int(before.get(key[k], 0)) >= n_bad[k] for k in n_bad))
    for kind in n_bad:  # each bad frame rejected exactly once
        assert int(after[key[kind]]) - int(before.get(key[kind], 0)) == n_bad[kind], (key[kind], before, after)
    log = node.log()
    for name, (_, _, words) in BAD_INPUTS.items():
        assert words in log, f"{name}: no error naming {words!r} in the node log"


def test_overload_keeps_latest_frame_bounded_latency_and_memory(node, probe, sim_frames):
    cube = point_target_cube(default_radar_config(), [(3.0, 0.4, 800.0), (6.0, -0.3, 500.0)], noise_std=4.0, seed=1)
    assert all(r.successful for r in set_params(probe, steps=12, samples=4))  # ~10x slower inference
    base = image_from_cube(cube, fresh_header())
    send(probe, probe.adc, base, node, timeout=30)  # warm up at the slow settings
    before = latest_diagnostics(probe, time.monotonic())
    rss_before = node.rss_mb()
    published: dict[tuple[int, int], float] = {}
    burst_start = time.monotonic()
    t_end = burst_start + 4.0
    next_t = time.monotonic()
    while time.monotonic() < t_end:  # 20 Hz
        msg = image_from_cube(cube, fresh_header())
        probe.adc.publish(msg)
        published[stamp_key(msg.header.stamp)] = time.monotonic()
        next_t += 0.05
        probe.spin_for(max(0.0, next_t - time.monotonic()))
    last = max(published)
    probe.spin_until(lambda: any(stamp_key(m.header.stamp) == last for m in probe.messages(POINTS)), 30,
                     "the last frame of the burst (latest frame wins)", node)
    rss_after = node.rss_mb()
    after = latest_diagnostics(probe, time.monotonic() + 0.3)
    outputs = {stamp_key(m.header.stamp): t for t, m in probe.received[POINTS] if stamp_key(m.header.stamp) in published}
    received = int(after["frames_received"]) - int(before["frames_received"])
    processed = int(after["frames_processed"]) - int(before["frames_processed"])
    dropped = int(after["frames_dropped"]) - int(before["frames_dropped"])
    # a late frame of an earlier test (a rejected one) may arrive during the burst: count it apart
    rejected = int(after["frames_rejected"]) - int(before["frames_rejected"])
    assert received == processed + dropped + rejected, (received, len(published), processed, dropped, rejected)  # every frame accounted
    accepted = received - rejected  # the burst's frames that reached the worker's slot
    assert accepted >= 0.9 * len(published), (accepted, len(published))  # reliable, yet a starved reader may miss a few
    assert dropped > len(published) / 2 and processed == len(outputs)
    latencies = [outputs[k] - published[k] for k in outputs]
    # latest frame wins: a frame waits at most for the one in hand, then its own run, so latency is
    # bounded by about two frame times; a frame time here is the slowest the diagnostics reported
    # during the burst (one frame's time alone understates a shared CPU's spread)
    burst_totals = [float(v["last_total_ms"]) / 1e3 for t, m in probe.received[DIAG]
                    if t >= burst_start and "last_total_ms" in (v := diagnostics_values(m))]
    inference_s = float(after["last_total_ms"]) / 1e3
    frame_s = max([inference_s, *burst_totals])
    assert max(latencies) < 2.5 * frame_s + 1.0, (latencies, frame_s, burst_totals)
    assert rss_after - rss_before < 100.0, f"memory grew {rss_before:.0f} -> {rss_after:.0f} MiB"

    # recovery: back to fast settings; no backlog of slow-setting frames: while the three fresh frames
    # go through, nothing else is processed (exact), and each comes out well within a slow frame's time
    assert all(r.successful for r in set_params(probe, steps=0, samples=SAMPLES))
    waits = []
    for _ in range(3):
        msg = image_from_cube(cube, fresh_header())
        t0 = time.monotonic()
        send(probe, probe.adc, msg, node, timeout=10)
        waits.append(time.monotonic() - t0)
    recovered = latest_diagnostics(probe, time.monotonic() + 0.3)
    assert int(recovered["frames_processed"]) - int(after["frames_processed"]) == 3, (recovered, after)
    assert float(recovered["last_total_ms"]) / 1e3 < inference_s, (recovered["last_total_ms"], inference_s)
    assert min(waits) < inference_s + 1.0, waits  # a time bound only on the best of three: a shared CPU stalls


def test_use_sim_time_stamps_diagnostics_from_clock(node, probe):
    assert all(r.successful for r in set_params(probe, use_sim_time=True))
    try:
        msg = Clock()
        msg.clock.sec = 4242
        t0 = time.monotonic()

        def sim_stamped() -> bool:
            probe.clock.publish(msg)
            return any(t > t0 and m.header.stamp.sec == 4242 for t, m in probe.received[DIAG])

        probe.spin_until(sim_stamped, 10, "/diagnostics stamped with /clock", node)
    finally:
        assert all(r.successful for r in set_params(probe, use_sim_time=False))


def test_bag_player_feeds_the_live_node(node, probe, sim_bag, sim_frames, tmp_path):
    """The documented second command: the live node fed by a replayed bag (with /clock)."""
    stamps = {divmod(f.stamp_ns, 10**9) for f in sim_frames}
    t0 = time.monotonic()
    player = NodeProcess([sys.executable, "-m", "radarsfd_ros.bag_player", str(sim_bag), "--rate", "0.1",
                          "--topics", "/radar/adc"], tmp_path / "player.log")
    def played_out() -> set:
        return {stamp_key(m.header.stamp) for t, m in probe.received[POINTS] if t > t0}

    try:
        probe.spin_until(lambda: not player.alive(), 60, "the player to finish", node)
        # the last frames may still be in the node's worker: wait for them rather than a fixed time
        end = time.monotonic() + 15.0
        while len(played_out()) < len(stamps) and time.monotonic() < end:
            probe.spin_for(0.2)
    finally:
        assert player.stop() == 0, player.log()
    got = played_out()
    assert got and got <= stamps, (got, stamps)
    health = newest_diagnostics(probe, t0) or {}
    assert len(got) >= 2, (f"only {len(got)} of {len(stamps)} played frames came out (node: received "
                           f"{health.get('frames_received')}, dropped {health.get('frames_dropped')})\n{player.log()}"
                           f"\nnode log:\n{node.log()[-2000:]}")
