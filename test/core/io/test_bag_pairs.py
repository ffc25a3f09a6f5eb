"""``radarsfd pairs-from-bag``: bags of radar + lidar -> train / held-out pair files, split by time.

Bags are built here with rosbags writers from synthetic cubes, heatmaps and points. The expected
lidar label is computed independently of the library: RadarHD's crop and polar grid written out
below (``reference_lidar_image``), never ``points_to_polar_image`` / ``lidar_labels``; the expected
transform is written out by hand (a 90 degree yaw is a swap of axes), never through
``io.transforms``.
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
import struct

import numpy as np
import pytest

from radarsfd_core import cli
from radarsfd_core.errors import BagError, DatasetError
from radarsfd_core.io.bags import COLORADAR_CUBE_TYPE, XWR_RADAR_FRAME_FULL_TYPE, bag_typestore
from radarsfd_core.io.datasets.bag_pairs import (
    HELDOUT_DIR,
    MANIFEST,
    TRAIN_DIR,
    heldout_blocks,
    pairs_from_bags,
    read_bag_pairs_manifest,
    split_parts,
)
from radarsfd_core.io.datasets.pair_files import read_pair_file, read_pair_stamps, write_pair_file
from radarsfd_core.radar.config import default_radar_config, radar_config_to_yaml
from radarsfd_core.radar.preprocess import radar_bev

#: a small AWR1843 frame: 3 TX x 2 loops x 4 RX x 16 samples (cheap cubes, same preprocessing)
SMALL = dataclasses.replace(default_radar_config(), num_loops=2, samples_per_chirp=16, name="small")
STAMP0 = 1_700_000_000_000_000_000
MS = 1_000_000
S = 1_000_000_000


# -- the independent reference ----------------------------------------------------------------
def reference_lidar_image(points_radar: np.ndarray) -> np.ndarray:
    """RadarHD's L_*.png from points with x, y in the radar frame and z their height in the LIDAR's
    frame (RadarHD's height band is the lidar's own), written out here.

    Keep x > 0, |z| <= 0.3 m, planar range <= 10.8 m. Grid: 256 range rows at linspace(0, 10.8),
    512 azimuth columns at linspace(-90, 90) degrees; a value goes to the first grid line that is
    >= it (the number of grid lines strictly below it), clipped to the last row / column.
    """
    p = np.asarray(points_radar, dtype=np.float64)
    r = np.sqrt(p[:, 0] ** 2 + p[:, 1] ** 2)
    kept = (p[:, 0] > 0) & (np.abs(p[:, 2]) <= 0.3) & (r <= 10.8)
    p, r = p[kept], r[kept]
    az = np.arctan2(p[:, 1], p[:, 0])
    range_lines = np.array([10.8 * k / 255 for k in range(256)])
    az_lines = np.array([math.radians(-90.0 + 180.0 * k / 511) for k in range(512)])
    img = np.zeros((256, 512), np.uint8)
    for ri, ai in zip((range_lines[None, :] < r[:, None]).sum(1), (az_lines[None, :] < az[:, None]).sum(1)):
        img[min(ri, 255), min(ai, 511)] = 255
    return img


# -- messages and bags ------------------------------------------------------------------------
def header(store, stamp, frame_id):
    t = store.types
    return t["std_msgs/msg/Header"](stamp=t["builtin_interfaces/msg/Time"](sec=stamp // S, nanosec=stamp % S), frame_id=frame_id)


def adc_image(store, cube, stamp, frame_id="radar"):
    """16SC2 carrier by hand: row = chirp * num_rx + rx, (I, Q) little-endian int16."""
    chirps, rx, samples = cube.shape
    iq = np.stack([cube.real, cube.imag], axis=-1).astype("<i2")
    return store.types["sensor_msgs/msg/Image"](header=header(store, stamp, frame_id), height=chirps * rx, width=samples,
                                                encoding="16SC2", is_bigendian=0, step=samples * 4,
                                                data=np.frombuffer(iq.tobytes(), np.uint8))


def heatmap_image(store, bev, stamp, frame_id="radar", encoding="mono8", jitter=None):
    """mono8 as is; 32FC1 as bev / 255 (plus ``jitter``, under half a level: the stored uint8 is the nearest level)."""
    if encoding == "mono8":
        data = bev.astype(np.uint8)
    else:
        data = np.clip(bev / 255.0 + (0.0 if jitter is None else jitter), 0.0, 1.0).astype("<f4")
    return store.types["sensor_msgs/msg/Image"](header=header(store, stamp, frame_id), height=256, width=64,
                                                encoding=encoding, is_bigendian=0, step=64 * data.itemsize,
                                                data=np.frombuffer(data.tobytes(), np.uint8))


def cloud(store, pts, stamp, frame_id="lidar"):
    t = store.types
    data = b"".join(struct.pack("<fff", *p) for p in np.asarray(pts, np.float32).tolist())
    return t["sensor_msgs/msg/PointCloud2"](
        header=header(store, stamp, frame_id), height=1, width=len(pts), is_bigendian=False, point_step=12,
        row_step=12 * len(pts), is_dense=True, data=np.frombuffer(data, np.uint8),
        fields=[t["sensor_msgs/msg/PointField"](name=n, offset=4 * i, datatype=7, count=1) for i, n in enumerate("xyz")])


def laser_scan(store, ranges, stamp, frame_id="laser", angle_min=-2.0, increment=0.01, range_min=0.2, range_max=12.0):
    return store.types["sensor_msgs/msg/LaserScan"](
        header=header(store, stamp, frame_id), angle_min=angle_min, angle_max=angle_min + increment * (len(ranges) - 1),
        angle_increment=increment, time_increment=0.0, scan_time=0.1, range_min=range_min, range_max=range_max,
        ranges=np.asarray(ranges, np.float32), intensities=np.zeros(len(ranges), np.float32))


def tf_static(store, stamp, edges):
    """TFMessage of (parent, child, xyz, yaw) edges."""
    t = store.types
    return t["tf2_msgs/msg/TFMessage"](transforms=[t["geometry_msgs/msg/TransformStamped"](
        header=header(store, stamp, parent), child_frame_id=child,
        transform=t["geometry_msgs/msg/Transform"](
            translation=t["geometry_msgs/msg/Vector3"](x=xyz[0], y=xyz[1], z=xyz[2]),
            rotation=t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))))
        for parent, child, xyz, yaw in edges])


def write_bag(path, topics):
    """A rosbag2 of ``{topic: (msgtype, [(log_ns, msg), ...])}``."""
    from rosbags.rosbag2 import Writer

    store = bag_typestore()
    with Writer(path, version=Writer.VERSION_LATEST) as w:
        conns = {topic: w.add_connection(topic, msgtype, typestore=store) for topic, (msgtype, _) in topics.items()}
        stream = sorted((log, topic, msg) for topic, (_, msgs) in topics.items() for log, msg in msgs)
        for log, topic, msg in stream:
            w.write(conns[topic], log, store.serialize_cdr(msg, topics[topic][0]))
    return path


def random_cube(rng, config=SMALL):
    shape = (config.num_chirps, config.num_rx, config.samples_per_chirp)
    return (rng.integers(-2000, 2000, shape) + 1j * rng.integers(-2000, 2000, shape)).astype(np.complex64)


def random_points(rng, n=300):
    """Points around the sensor, some above / below the kept band, some beyond 10.8 m."""
    return np.column_stack([rng.uniform(-12, 12, n), rng.uniform(-12, 12, n), rng.uniform(-0.6, 0.6, n)]).astype(np.float32)


def heatmap_bag(path, stamps, lidar_stamps=None, radar_frame="radar", lidar_frame="radar", seed=0, extra=None,
                points=None, radar_logs=None, lidar_logs=None):
    """Cheap bag: sparse mono8 heatmaps and small clouds (a wall 3 m ahead) at the given header stamps,
    logged at the stamps or at ``radar_logs`` / ``lidar_logs``."""
    store = bag_typestore()
    rng = np.random.default_rng(seed)
    lidar_stamps = stamps if lidar_stamps is None else lidar_stamps
    wall = np.column_stack([np.full(20, 3.0), np.linspace(-1, 1, 20), np.zeros(20)]) if points is None else points
    bev = np.zeros((256, 64), np.uint8)
    bev[rng.integers(0, 256, 30), rng.integers(0, 64, 30)] = 200
    radar_logs = stamps if radar_logs is None else radar_logs
    lidar_logs = lidar_stamps if lidar_logs is None else lidar_logs
    topics = {"/radar/heatmap": ("sensor_msgs/msg/Image",
                                 [(g, heatmap_image(store, bev, s, radar_frame)) for g, s in zip(radar_logs, stamps)]),
              "/lidar/points": ("sensor_msgs/msg/PointCloud2",
                                [(g, cloud(store, wall, s, lidar_frame)) for g, s in zip(lidar_logs, lidar_stamps)])}
    topics.update(extra or {})
    return write_bag(path, topics)


def read_outputs(out):
    """{stamp: (part, radar, lidar)} over every pair file, and the manifest."""
    found = {}
    for part in (TRAIN_DIR, HELDOUT_DIR):
        for f in sorted((out / part).glob("*.npz")):
            radar, lidar = read_pair_file(f)
            for s, r, l in zip(read_pair_stamps(f), radar, lidar):
                found[int(s)] = (part, r, l)
    return found, read_bag_pairs_manifest(out)


def no_output_left(tmp_path, out):
    return not out.exists() and not [p for p in tmp_path.iterdir() if p.name.startswith(f".{out.name}")]


# -- labels, radar images, transforms -----------------------------------------------------------
def test_adc_bag_through_a_tf_static_chain_gives_radarhd_images(tmp_path):
    """Lidar at yaw +90 deg and offset in base_link; radar elsewhere on base_link: the labels are the
    cropped points moved into the radar frame, the radar images radar_bev of the written cubes."""
    store = bag_typestore()
    rng = np.random.default_rng(1)
    stamps = [STAMP0 + k * 100 * MS for k in range(12)]
    cubes = [random_cube(rng) for _ in stamps]
    clouds = [random_points(rng) for _ in stamps]
    clouds[5] = np.array([[0.5, 5.0, 0.0]], np.float32)  # at yaw +90 this lands behind the radar: empty label
    lidar_stamps = [s + 10 * MS for s in stamps[:-1]]  # the last radar frame has no scan within 50 ms
    edges = [("base_link", "radar", (0.1, 0.0, 0.2), 0.0), ("base_link", "velodyne", (0.3, 0.5, 0.25), math.pi / 2)]
    bag = write_bag(tmp_path / "room", {
        "/radar/adc": ("sensor_msgs/msg/Image", [(s, adc_image(store, c, s)) for s, c in zip(stamps, cubes)]),
        "/velodyne_points": ("sensor_msgs/msg/PointCloud2",
                             [(s, cloud(store, p, s, "velodyne")) for s, p in zip(lidar_stamps, clouds)]),
        "/tf_static": ("tf2_msgs/msg/TFMessage", [(stamps[0], tf_static(store, stamps[0], edges))]),
        "/radar/config": ("std_msgs/msg/String", [(stamps[0], store.types["std_msgs/msg/String"](data=radar_config_to_yaml(SMALL)))]),
    })
    summary = pairs_from_bags([bag], tmp_path / "out", heldout_fraction=0.0, progress=False)
    found, manifest = read_outputs(tmp_path / "out")
    assert summary.radar_frames == 12 and summary.paired == 11 and summary.train == 10
    assert summary.dropped == {"no_lidar_within_tolerance": 1, "lidar_empty": 1, "guard_gap": 0}
    assert sorted(found) == [s for k, s in enumerate(stamps) if k not in (5, 11)]
    for k, (stamp, cube, pts) in enumerate(zip(stamps, cubes, clouds)):
        if stamp not in found:
            continue
        # velodyne -> base_link: yaw +90 (x, y) -> (-y, x), then + (0.3, 0.5, 0.25); base_link -> radar: - (0.1, 0, 0.2)
        p = pts.astype(np.float64)
        # the height band stays the lidar's: z is the lidar-frame height
        in_radar = np.column_stack([-p[:, 1] + 0.2, p[:, 0] + 0.5, p[:, 2]])
        part, radar, lidar = found[stamp]
        np.testing.assert_array_equal(lidar, reference_lidar_image(in_radar))
        np.testing.assert_array_equal(radar, radar_bev(cube, SMALL))
        assert lidar.any()
    t = manifest["transform"]
    assert t["source"] == "tf_static" and t["frames"] == {"radar": "radar", "lidar": "velodyne"}
    np.testing.assert_allclose(t["xyz"], [0.2, 0.5, 0.05], atol=1e-9)
    np.testing.assert_allclose(t["rpy"], [0.0, 0.0, math.pi / 2], atol=1e-9)
    assert manifest["radar"] == {"topic": "/radar/adc", "type": "sensor_msgs/msg/Image", "input": "adc"}
    assert manifest["lidar"] == {"topic": "/velodyne_points", "type": "sensor_msgs/msg/PointCloud2"}
    assert manifest["radar_config"] == {"name": "small", "yaml": radar_config_to_yaml(SMALL)}
    assert manifest["bags"][0]["radar_config_source"] == "topic /radar/config"


@pytest.mark.parametrize("encoding", ["mono8", "32FC1"])
def test_laser_scan_and_heatmap_bag_with_the_pose_given_as_arguments(tmp_path, encoding):
    """LaserScan ranges (with inf, NaN, below range_min, above range_max) -> points, rotated and moved by
    --lidar-xyz / --lidar-rpy; the heatmap stored as recorded (32FC1 to its nearest 0..255 level)."""
    store = bag_typestore()
    rng = np.random.default_rng(2)
    stamps = [STAMP0 + k * 100 * MS for k in range(8)]
    bevs = [rng.integers(0, 256, (256, 64)).astype(np.uint8) for _ in stamps]
    scans = []
    for _ in stamps:
        ranges = rng.uniform(0.1, 13.0, 400)
        ranges[rng.integers(0, 400, 30)] = np.inf
        ranges[rng.integers(0, 400, 10)] = np.nan
        scans.append(ranges)
    bag = write_bag(tmp_path / "scan_bag", {
        "/radar/heatmap": ("sensor_msgs/msg/Image", [(s, heatmap_image(store, b, s, "radar", encoding, rng.uniform(-0.4, 0.4, b.shape) / 255))
                                                     for s, b in zip(stamps, bevs)]),
        "/scan": ("sensor_msgs/msg/LaserScan", [(s + 5 * MS, laser_scan(store, r, s + 5 * MS, range_max=8.0))
                                                for s, r in zip(stamps, scans)]),
    })
    yaw, xyz = -0.3, (0.05, -0.1, 0.15)
    pairs_from_bags([bag], tmp_path / "out", lidar_xyz=xyz, lidar_rpy=(0.0, 0.0, yaw), heldout_fraction=0, progress=False)
    found, manifest = read_outputs(tmp_path / "out")
    assert sorted(found) == stamps
    for stamp, bev, ranges in zip(stamps, bevs, scans):
        r32 = ranges.astype(np.float32).astype(np.float64)  # the bag stores float32 ranges
        ok = np.isfinite(r32) & (r32 >= np.float32(0.2)) & (r32 <= np.float32(8.0))
        a = -2.0 + 0.01 * np.arange(400)[ok]
        lx, ly = r32[ok] * np.cos(a), r32[ok] * np.sin(a)
        in_radar = np.column_stack([math.cos(yaw) * lx - math.sin(yaw) * ly + xyz[0],
                                    math.sin(yaw) * lx + math.cos(yaw) * ly + xyz[1], np.full(lx.size, xyz[2])])
        _, radar, lidar = found[stamp]
        np.testing.assert_array_equal(radar, bev)
        np.testing.assert_array_equal(lidar, reference_lidar_image(in_radar))
    assert manifest["transform"]["source"] == "arguments" and manifest["radar"]["input"] == "heatmap"
    assert manifest["lidar"]["type"] == "sensor_msgs/msg/LaserScan" and manifest["radar_config"] is None


def _foreign_bag(path, msgtype, n=3):
    """xwr_raw_ros RadarFrameFull / ColoRadar RadarCubeMsg frames of the full default config, built as test_bags does."""
    from test_bags import _foreign_messages

    store = bag_typestore()
    rng = np.random.default_rng(3)
    cfg = default_radar_config()
    stamps = [STAMP0 + k * 50 * MS for k in range(n)]
    cubes = [random_cube(rng, cfg) for _ in stamps]
    wall = np.column_stack([np.full(20, 3.0), np.linspace(-1, 1, 20), np.zeros(20)])
    write_bag(path, {"/radar_data": (msgtype, [(s, _foreign_messages(store, c, s)[msgtype]) for s, c in zip(stamps, cubes)]),
                     "/os_cloud_node/points": ("sensor_msgs/msg/PointCloud2", [(s, cloud(store, wall, s, "radar")) for s in stamps])})
    return stamps, cubes, cfg


@pytest.mark.parametrize("msgtype", [XWR_RADAR_FRAME_FULL_TYPE, COLORADAR_CUBE_TYPE])
def test_foreign_adc_types_give_radar_bev_of_the_cube(tmp_path, msgtype):
    stamps, cubes, cfg = _foreign_bag(tmp_path / "foreign", msgtype)
    pairs_from_bags([tmp_path / "foreign"], tmp_path / "out", config=cfg, heldout_fraction=0, progress=False)
    found, manifest = read_outputs(tmp_path / "out")
    for stamp, cube in zip(stamps, cubes):
        np.testing.assert_array_equal(found[stamp][1], radar_bev(cube, cfg))
    assert manifest["transform"]["source"] == "identity" and manifest["radar"]["type"] == msgtype
    assert manifest["bags"][0]["radar_config_source"] == "argument"


def test_xwr_iq_bag_gives_radar_bev_of_the_cube(tmp_path):
    from test_raw_formats import CFG, random_frame, write_iq_bag

    frames = [random_frame(10 + k) for k in range(3)]
    logs = write_iq_bag(tmp_path / "iq", frames)
    pairs_from_bags([tmp_path / "iq"], tmp_path / "out", config=CFG, lidar_xyz=(0, 0, 0), heldout_fraction=0, progress=False)
    found, _ = read_outputs(tmp_path / "out")
    for log, frame in zip(logs, frames):
        cube = np.zeros((CFG.num_chirps, CFG.num_rx, CFG.samples_per_chirp), np.complex64)
        for lp in range(CFG.num_loops):
            for t in range(CFG.num_tx):
                cube[CFG.chirp_index(CFG.tx_order[t], lp)] = frame[lp, t]
        np.testing.assert_array_equal(found[log][1], radar_bev(cube, CFG))


def test_simulated_recording_pairs_with_its_own_lidar(tmp_path):
    """A realistic recording (the simulator's bag: /tf_static base_link -> radar, lidar; config on /radar/config)."""
    from radarsfd_core.io.bags import iter_radar_lidar_pairs
    from radarsfd_core.sim.recording import write_simulated_bag

    bag = write_simulated_bag(tmp_path / "sim", 6, 0, "corridor", "mcap", None).path
    summary = pairs_from_bags([bag], tmp_path / "out", heldout_fraction=0, progress=False)
    found, manifest = read_outputs(tmp_path / "out")
    assert summary.train == 6 and manifest["transform"]["source"] == "tf_static"
    np.testing.assert_allclose(manifest["transform"]["xyz"], [0.0, 0.0, 0.1], atol=1e-9)
    for pair in iter_radar_lidar_pairs(bag):
        _, radar, lidar = found[pair.stamp_ns]
        np.testing.assert_array_equal(radar, radar_bev(pair.cube, pair.radar_config))
        np.testing.assert_array_equal(lidar, reference_lidar_image(pair.lidar_points.astype(np.float64) + [0.0, 0.0, 0.1]))
        assert (lidar > 0).sum() > 50


# -- the split ----------------------------------------------------------------------------------
def test_heldout_blocks_rule():
    assert heldout_blocks(13, 5) == {2, 7, 12}
    assert heldout_blocks(6, 5) == {2}
    assert heldout_blocks(4, 5) == {3} and heldout_blocks(1, 5) == {0}  # fewer blocks than the period: the last
    assert heldout_blocks(6, None) == set()
    assert heldout_blocks(6, 2) == {2, 4}


def test_split_holds_out_whole_stretches_separated_by_the_gap(tmp_path):
    """Two bags, 60 s and 130 s at 4 Hz: held out are 10 s blocks 2 (and 7, 12), never within 1 s of a training frame."""
    bags = [heatmap_bag(tmp_path / "a" / "walk", [STAMP0 + k * 250 * MS for k in range(240)]),
            heatmap_bag(tmp_path / "b" / "walk", [STAMP0 + 500 * S + k * 250 * MS for k in range(520)], seed=1)]
    summary = pairs_from_bags(bags, tmp_path / "out", progress=False)
    found, manifest = read_outputs(tmp_path / "out")
    for bag_start, n, held_blocks, guard in ((STAMP0, 240, {2}, 8), (STAMP0 + 500 * S, 520, {2, 7, 12}, 20)):
        stamps = [s for s in found if bag_start <= s < bag_start + n * 250 * MS]
        train = np.array(sorted(s for s in stamps if found[s][0] == TRAIN_DIR))
        held = np.array(sorted(s for s in stamps if found[s][0] == HELDOUT_DIR))
        assert not set(train) & set(held)
        assert np.abs(train[:, None] - held[None, :]).min() > 1 * S  # at least gap_s apart
        assert {int((s - bag_start) // (10 * S)) for s in held} == held_blocks
        assert len(held) == 40 * len(held_blocks)  # whole blocks: 10 s at 4 Hz each
        assert len(train) + len(held) + guard == n  # 4 guard frames on each side of a held-out block
    assert summary.dropped["guard_gap"] == 28 and summary.heldout == 160 and summary.train == 760 - 160 - 28
    names = [(f["file"], f["pairs"]) for f in manifest["files"]]
    assert names[:3] == [("train/walk_s00.npz", 76), ("heldout/walk_s01.npz", 40), ("train/walk_s02.npz", 116)]
    assert [f["file"] for f in manifest["files"][3:]][:2] == ["train/walk_2_s00.npz", "heldout/walk_2_s01.npz"]
    for f in manifest["files"]:
        stamps = read_pair_stamps(tmp_path / "out" / f["file"])
        assert (f["start_ns"], f["end_ns"], f["pairs"]) == (stamps[0], stamps[-1], len(stamps))
    assert manifest["counts"] == {"radar_frames": 760, "paired": 760, "train": summary.train, "heldout": 160,
                                  "dropped": {"no_lidar_within_tolerance": 0, "lidar_empty": 0, "guard_gap": 28}}
    assert manifest["split"] == {"heldout_fraction": 0.2, "block_period": 5, "stretch_s": 10.0, "gap_s": 1.0}
    assert manifest["duration_s"] == pytest.approx(59.75 + 129.75)


def test_split_parts_guard_is_inclusive_of_gap():
    stamps = np.arange(0, 60 * S, 250 * MS, dtype=np.int64)
    parts = split_parts(stamps, 10.0, 5, 1.0)
    assert set(stamps[parts == 1] // S) == set(range(20, 30))
    assert list(stamps[parts == -1] / S) == [19.0, 19.25, 19.5, 19.75, 30.0, 30.25, 30.5, 30.75]


# -- bad bags -----------------------------------------------------------------------------------
def _stamps(n=8, step_ms=100):
    return [STAMP0 + k * step_ms * MS for k in range(n)]


def _bad_bag(tmp_path, case):
    """Build one bad bag; return (bag path, keyword arguments)."""
    store = bag_typestore()
    path = tmp_path / case
    wall = np.column_stack([np.full(5, 3.0), np.linspace(-1, 1, 5), np.zeros(5)])
    if case == "no_radar":
        write_bag(path, {"/lidar/points": ("sensor_msgs/msg/PointCloud2", [(s, cloud(store, wall, s)) for s in _stamps()]),
                         "/camera": ("sensor_msgs/msg/Image", [(STAMP0, store.types["sensor_msgs/msg/Image"](
                             header=header(store, STAMP0, "cam"), height=2, width=2, encoding="rgb8", is_bigendian=0,
                             step=6, data=np.zeros(12, np.uint8)))])})
        return path, {}
    if case == "two_lidars":
        extra = {"/scan": ("sensor_msgs/msg/LaserScan", [(s, laser_scan(store, np.full(10, 3.0), s, "radar")) for s in _stamps()])}
        return heatmap_bag(path, _stamps(), extra=extra), {}
    if case == "wrong_type":
        extra = {"/odom": ("std_msgs/msg/String", [(STAMP0, store.types["std_msgs/msg/String"](data="x"))])}
        return heatmap_bag(path, _stamps(), extra=extra), {"radar_topic": "/odom"}
    if case == "radar_clock_jump":
        stamps = _stamps()
        radar = stamps[:5] + [s - 2 * S for s in stamps[5:]]
        return heatmap_bag(path, radar, lidar_stamps=sorted(set(stamps + radar)), radar_logs=stamps), {}
    if case == "lidar_clock_jump":
        stamps = _stamps()
        return heatmap_bag(path, stamps, lidar_stamps=stamps[:4] + [s - 3 * S for s in stamps[4:]], lidar_logs=stamps), {}
    if case == "clocks_differ":
        return heatmap_bag(path, _stamps(), lidar_stamps=[s + 100 * S for s in _stamps()]), {}
    if case == "beyond_tolerance":
        return heatmap_bag(path, _stamps(step_ms=500), lidar_stamps=[s + 200 * MS for s in _stamps(step_ms=500)]), {}
    if case == "far_lidar_arguments":
        return heatmap_bag(path, _stamps(), lidar_frame="velodyne"), {"lidar_xyz": (50.0, 0.0, 0.0)}
    if case == "far_lidar_tf":
        tf = {"/tf_static": ("tf2_msgs/msg/TFMessage", [(STAMP0, tf_static(store, STAMP0, [
            ("base_link", "radar", (0.0, 0.0, 0.2), 0.0), ("base_link", "velodyne", (0.0, 50.0, 0.3), 0.0)]))])}
        return heatmap_bag(path, _stamps(), lidar_frame="velodyne", extra=tf), {}
    if case == "no_transform":
        return heatmap_bag(path, _stamps(), lidar_frame="velodyne"), {}
    if case == "lidar_all_empty":
        return heatmap_bag(path, _stamps(), points=np.array([[-3.0, 0.0, 0.0], [3.0, 0.0, 1.0]])), {}
    raise AssertionError(case)


BAD_BAGS = {
    "no_radar": r"no radar topic of a supported type .*topics: /camera \(sensor_msgs/msg/Image\), /lidar/points \(sensor_msgs/msg/PointCloud2\)",
    "two_lidars": r"several lidar topics: /lidar/points \(sensor_msgs/msg/PointCloud2\), /scan \(sensor_msgs/msg/LaserScan\); choose one with --lidar-topic",
    "wrong_type": r"radar topic '/odom' has type 'std_msgs/msg/String'; supported",
    "radar_clock_jump": r"radar stamps on '/radar/heatmap' go back by 1\.900 s at message 5 .*clock jumped",
    "lidar_clock_jump": r"lidar stamps on '/lidar/points' go back by 2\.900 s at message 4",
    "clocks_differ": r"nearest is 99\.300 s away .*the two clocks likely differ",
    "beyond_tolerance": r"no radar frame has a lidar scan within 0\.05 s; the nearest is 0\.200 s away",
    "far_lidar_arguments": r"the lidar would be 50\.0 m from the radar .*check --lidar-xyz \(metres\)$",
    "far_lidar_tf": r"the lidar would be 50\.0 m from the radar .*check --lidar-xyz \(metres\) or the bag's /tf_static",
    "no_transform": r"radar frame 'radar' and lidar frame 'velodyne' differ .*--lidar-xyz .*/tf_static",
    "lidar_all_empty": r"all 8 paired frames have an empty lidar label",
}


@pytest.mark.parametrize("case", sorted(BAD_BAGS))
def test_bad_bag_is_one_bag_error_and_leaves_nothing(tmp_path, case):
    bag, kwargs = _bad_bag(tmp_path, case)
    out = tmp_path / "pairs"
    with pytest.raises(BagError, match=BAD_BAGS[case]) as err:
        pairs_from_bags([bag], out, progress=False, **kwargs)
    assert str(bag) in str(err.value) and "\n" not in str(err.value)
    assert no_output_left(tmp_path, out)


def test_existing_output_and_a_write_failure_leave_no_partial_directory(tmp_path, monkeypatch):
    bag = heatmap_bag(tmp_path / "ok", _stamps())
    (tmp_path / "taken").mkdir()
    with pytest.raises(BagError, match="exists already"):
        pairs_from_bags([bag], tmp_path / "taken", progress=False)
    import radarsfd_core.io.datasets.bag_pairs as bag_pairs

    def broken(path, *a, **k):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(bag_pairs, "write_pair_file", broken)
    with pytest.raises(BagError, match="cannot write: .*No space left"):
        pairs_from_bags([bag], tmp_path / "pairs", progress=False)
    assert no_output_left(tmp_path, tmp_path / "pairs")


# -- files, manifest, command --------------------------------------------------------------------
def test_pair_file_stamps_are_optional(tmp_path):
    radar, lidar = np.zeros((2, 256, 64), np.uint8), np.zeros((2, 256, 512), np.uint8)
    write_pair_file(tmp_path / "with.npz", radar, lidar, stamps_ns=[5, 7])
    write_pair_file(tmp_path / "without.npz", radar, lidar)
    assert read_pair_stamps(tmp_path / "with.npz").tolist() == [5, 7] and read_pair_stamps(tmp_path / "with.npz").dtype == np.int64
    assert read_pair_stamps(tmp_path / "without.npz") is None and len(read_pair_file(tmp_path / "without.npz")[0]) == 2
    with pytest.raises(DatasetError, match="stamps_ns must be 2 integers"):
        write_pair_file(tmp_path / "bad.npz", radar, lidar, stamps_ns=[5])
    with pytest.raises(DatasetError, match="no pairs.json"):
        read_bag_pairs_manifest(tmp_path)


def test_command_end_to_end_and_one_line_on_a_bad_bag(tmp_path, capsys):
    bag = heatmap_bag(tmp_path / "walk", [STAMP0 + k * 250 * MS for k in range(120)], lidar_frame="laser")
    out = tmp_path / "pairs"
    assert cli.main(["pairs-from-bag", str(bag), "--out", str(out), "--lidar-xyz=-0.05,0,0.1", "--no-progress"]) == 0
    report = capsys.readouterr().out
    for line in (r"radar frames read +120 +29\.8 s of recording in 1 bag", r"paired +120 ", r"train +76 +18\.8 s in 1 file",
                 r"held out +40 +9\.8 s in 1 file", r"dropped +4 +guard_gap 4", f"wrote {out}"):
        assert re.search(line, report), (line, report)
    manifest = json.loads((out / MANIFEST).read_text())
    assert manifest["transform"]["xyz"] == [-0.05, 0.0, 0.1] and manifest["counts"]["train"] == 76
    assert cli.main(["pairs-from-bag", str(bag), "--out", str(tmp_path / "again"), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"radarsfd pairs-from-bag: error: bag {bag}: radar frame 'radar'")
    assert not (tmp_path / "again").exists()
