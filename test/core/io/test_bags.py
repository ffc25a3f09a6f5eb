"""Bags: round trips (mcap, sqlite3), pairing, foreign raw-ADC types, ROS 1, and every BagError."""

from pathlib import Path

import numpy as np
import pytest

from radarsfd_core import cli
from radarsfd_core.io.bags import (
    COLORADAR_CUBE_MSG,
    COLORADAR_CUBE_TYPE,
    XWR_RADAR_FRAME_FULL_MSG,
    XWR_RADAR_FRAME_FULL_TYPE,
    SimBagWriter,
    bag_typestore,
    image_message,
    iter_radar_lidar_pairs,
    pointcloud2_message,
)
from radarsfd_core.errors import BagError
from radarsfd_core.radar.config import default_radar_config

CFG = default_radar_config()
STAMP0 = 1_700_000_000_000_000_000


def _frames(n=3, seed=0):
    rng = np.random.default_rng(seed)
    shape = (CFG.num_chirps, CFG.num_rx, CFG.samples_per_chirp)
    out = []
    for k in range(n):
        cube = (rng.integers(-2000, 2000, shape) + 1j * rng.integers(-2000, 2000, shape)).astype(np.complex64)
        pts = rng.normal(0, 3, (50 + k, 3)).astype(np.float32)
        out.append((STAMP0 + k * 50_000_000, cube, pts, rng.uniform(0, 100, len(pts)).astype(np.float32)))
    return out


def _write(path, frames, storage="mcap"):
    with SimBagWriter(path, CFG, storage=storage) as w:
        for stamp, cube, pts, inten in frames:
            w.write_frame(stamp, cube, pts, inten, (1.0, 2.0), 0.3, (0.5, 0.1), 0.05)
    return path


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_written_bag_reads_back_bit_identical(tmp_path, storage):
    from rosbags.rosbag2 import Reader

    frames = _frames()
    bag = _write(tmp_path / "bag", frames, storage)
    assert (bag / "radar_config.yaml").is_file()
    pairs = list(iter_radar_lidar_pairs(bag))
    assert len(pairs) == len(frames)
    for pair, (stamp, cube, pts, _) in zip(pairs, frames):
        assert pair.stamp_ns == pair.lidar_stamp_ns == stamp
        np.testing.assert_array_equal(pair.cube, cube)
        np.testing.assert_array_equal(pair.lidar_points, pts)
        assert pair.radar_config == CFG and pair.radar_frame_id == "radar" and pair.lidar_frame_id == "lidar"
    # raw messages are exactly what serialising the intended messages gives
    store = bag_typestore()
    with Reader(bag) as reader:
        topics = {c.topic: c for c in reader.connections}
        assert set(topics) == {"/radar/adc", "/lidar/points", "/tf_static", "/tf", "/odom", "/radar/config"}
        raws = [raw for _, _, raw in reader.messages(connections=[topics["/radar/adc"]])]
        clouds = [raw for _, _, raw in reader.messages(connections=[topics["/lidar/points"]])]
        assert [t for _, t, _ in reader.messages(connections=[topics["/radar/adc"]])] == [f[0] for f in frames]
        statics = [store.deserialize_cdr(raw, c.msgtype) for c, _, raw in reader.messages(connections=[topics["/tf_static"]])]
    for raw, raw_c, (stamp, cube, pts, inten) in zip(raws, clouds, frames):
        assert bytes(raw) == bytes(store.serialize_cdr(image_message(store, cube, stamp, "radar"), "sensor_msgs/msg/Image"))
        expected = pointcloud2_message(store, pts, inten, stamp, "lidar")
        assert bytes(raw_c) == bytes(store.serialize_cdr(expected, "sensor_msgs/msg/PointCloud2"))
        msg = store.deserialize_cdr(raw, "sensor_msgs/msg/Image")
        assert (msg.height, msg.width, msg.step, msg.encoding) == (CFG.num_chirps * CFG.num_rx, 512, 2048, "16SC2")
    assert len(statics) == 1 and [t.child_frame_id for t in statics[0].transforms] == ["radar", "lidar"]


def test_writer_refuses_existing_output(tmp_path):
    (tmp_path / "bag").mkdir()
    with pytest.raises(BagError, match="exists already"):
        SimBagWriter(tmp_path / "bag", CFG)


def test_pairing_respects_tolerance(tmp_path):
    from rosbags.rosbag2 import Writer

    store = bag_typestore()
    frames = _frames(2)
    path = tmp_path / "offset"
    with Writer(path, version=9) as w:
        cr = w.add_connection("/radar/adc", "sensor_msgs/msg/Image", typestore=store)
        cl = w.add_connection("/lidar/points", "sensor_msgs/msg/PointCloud2", typestore=store)
        for k, ((_, cube, pts, inten), lidar_offset) in enumerate(zip(frames, (0.02, 0.08))):
            stamp = STAMP0 + k * 1_000_000_000  # frames 1 s apart, lidar 20 ms / 80 ms late
            w.write(cr, stamp, store.serialize_cdr(image_message(store, cube, stamp, "radar"), "sensor_msgs/msg/Image"))
            ls = stamp + int(lidar_offset * 1e9)
            w.write(cl, ls, store.serialize_cdr(pointcloud2_message(store, pts, inten, ls, "lidar"), "sensor_msgs/msg/PointCloud2"))
    pairs = list(iter_radar_lidar_pairs(path, tolerance_s=0.05, config=CFG))
    assert [p.stamp_ns for p in pairs] == [STAMP0]  # the second lidar scan is 80 ms late
    assert len(list(iter_radar_lidar_pairs(path, tolerance_s=0.1, config=CFG))) == 2
    with pytest.raises(BagError, match="no radar config"):
        list(iter_radar_lidar_pairs(path))


def test_missing_topic_and_missing_bag(tmp_path):
    bag = _write(tmp_path / "bag", _frames(1))
    with pytest.raises(BagError, match="no lidar topic '/velodyne_points'"):
        list(iter_radar_lidar_pairs(bag, lidar_topic="/velodyne_points"))
    with pytest.raises(BagError, match="no radar topic '/mmwave/adc'"):
        list(iter_radar_lidar_pairs(bag, radar_topic="/mmwave/adc"))
    with pytest.raises(BagError, match="no such file"):
        list(iter_radar_lidar_pairs(tmp_path / "nothing"))
    with pytest.raises(BagError, match="has type 'nav_msgs/msg/Odometry'"):
        list(iter_radar_lidar_pairs(bag, radar_topic="/odom"))


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_truncated_bag_raises_bag_error(tmp_path, storage):
    bag = _write(tmp_path / "bag", _frames(3), storage)
    data_file = next(p for p in bag.iterdir() if p.suffix in (".mcap", ".db3"))
    data_file.write_bytes(data_file.read_bytes()[: data_file.stat().st_size // 2])
    with pytest.raises(BagError, match=r"bag .*: cannot (open|read)"):
        list(iter_radar_lidar_pairs(bag))


def test_wrong_encoding_and_config_mismatch(tmp_path):
    from rosbags.rosbag2 import Writer

    store = bag_typestore()
    stamp, cube, pts, inten = _frames(1)[0]
    path = tmp_path / "mono"
    with Writer(path, version=9) as w:
        cr = w.add_connection("/radar/adc", "sensor_msgs/msg/Image", typestore=store)
        cl = w.add_connection("/lidar/points", "sensor_msgs/msg/PointCloud2", typestore=store)
        img = image_message(store, cube, stamp, "radar")
        img.encoding = "mono16"
        w.write(cr, stamp, store.serialize_cdr(img, "sensor_msgs/msg/Image"))
        w.write(cl, stamp, store.serialize_cdr(pointcloud2_message(store, pts, inten, stamp, "lidar"), "sensor_msgs/msg/PointCloud2"))
    with pytest.raises(BagError, match="encoding: expected '16SC2', got 'mono16'"):
        list(iter_radar_lidar_pairs(path, config=CFG))
    bag = _write(tmp_path / "bag", _frames(1))
    other = CFG.__class__(**{**CFG.__dict__, "num_loops": 32, "name": "half"})
    with pytest.raises(BagError, match="height x width: expected 384 x 512"):
        list(iter_radar_lidar_pairs(bag, config=other))


def _foreign_messages(store, cube, stamp):
    """The same cube as an xwr_raw_ros RadarFrameFull and a ColoRadar RadarCubeMsg."""
    t = store.types
    header = t["std_msgs/msg/Header"](stamp=t["builtin_interfaces/msg/Time"](sec=stamp // 10**9, nanosec=stamp % 10**9), frame_id="radar")
    re, im = cube.real.astype(np.int16).reshape(-1, 2), cube.imag.astype(np.int16).reshape(-1, 2)
    xwr_data = np.concatenate([im, re], axis=1).reshape(-1)  # (Q0, Q1, I0, I1)
    xwr = t[XWR_RADAR_FRAME_FULL_TYPE](
        header=header, platform="xWR18xx", adc_output_fmt=1, range_bias=0.0, rx_phase_bias=np.zeros(24, np.float32),
        chirp_time=73.14, chirp_slope=63.343e12, frame_time=50.0, velocity_max=1.0, velocity_res=0.1,
        sample_rate=9.121e6, range_max=21.6, range_res=0.042, rx=np.ones(4, np.uint8), tx=np.ones(3, np.uint8),
        shape=np.array(cube.shape, np.uint32), data=xwr_data,
    )
    per_tx = cube.reshape(CFG.num_loops, CFG.num_tx, CFG.num_rx, -1).transpose(1, 2, 0, 3)  # [tx, rx, loop, sample]
    iq = np.stack([per_tx.real, per_tx.imag], axis=-1).astype(np.int16).reshape(-1)
    colo = t[COLORADAR_CUBE_TYPE](
        header=header, num_rx=4, num_tx=3, tx_order=np.array([0, 1, 2], np.int8), num_adc_samples_per_chirp=512,
        num_chirps_per_frame=CFG.num_loops, adc_sample_frequency=9_121_000, start_frequency=77e9, idle_time=10e-6,
        adc_start_time=6e-6, ramp_end_time=63.14e-6, frequency_slope=63.343e12, samples=iq,
    )
    return {XWR_RADAR_FRAME_FULL_TYPE: xwr, COLORADAR_CUBE_TYPE: colo}


@pytest.mark.parametrize("msgtype", [XWR_RADAR_FRAME_FULL_TYPE, COLORADAR_CUBE_TYPE])
def test_foreign_raw_adc_types_decode_to_the_same_cube(tmp_path, msgtype):
    from rosbags.rosbag2 import Writer

    store = bag_typestore()
    stamp, cube, pts, inten = _frames(1)[0]
    path = tmp_path / "foreign"
    with Writer(path, version=9) as w:
        cr = w.add_connection("/radar_data", msgtype, typestore=store)
        cl = w.add_connection("/os_cloud_node/points", "sensor_msgs/msg/PointCloud2", typestore=store)
        w.write(cr, stamp, store.serialize_cdr(_foreign_messages(store, cube, stamp)[msgtype], msgtype))
        w.write(cl, stamp, store.serialize_cdr(pointcloud2_message(store, pts, inten, stamp, "os"), "sensor_msgs/msg/PointCloud2"))
    (pair,) = iter_radar_lidar_pairs(path, radar_topic="/radar_data", lidar_topic="/os_cloud_node/points", config=CFG)
    np.testing.assert_array_equal(pair.cube, cube)
    np.testing.assert_array_equal(pair.lidar_points, pts)


def test_ros1_bag_with_xwr_frames(tmp_path):
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    ros1 = get_typestore(Stores.ROS1_NOETIC)
    ros1.register(get_types_from_msg(XWR_RADAR_FRAME_FULL_MSG, XWR_RADAR_FRAME_FULL_TYPE))
    ros1.register(get_types_from_msg(COLORADAR_CUBE_MSG, COLORADAR_CUBE_TYPE))
    stamp, cube, pts, inten = _frames(1)[0]
    t = ros1.types
    msg = _foreign_messages(bag_typestore(), cube, stamp)[XWR_RADAR_FRAME_FULL_TYPE]
    header = t["std_msgs/msg/Header"](seq=0, stamp=t["builtin_interfaces/msg/Time"](sec=stamp // 10**9, nanosec=stamp % 10**9), frame_id="radar")
    msg1 = t[XWR_RADAR_FRAME_FULL_TYPE](**{**msg.__dict__, "header": header})
    cloud = pointcloud2_message(bag_typestore(), pts, inten, stamp, "lidar")
    cloud1 = t["sensor_msgs/msg/PointCloud2"](**{**cloud.__dict__, "header": header,
                                                 "fields": [t["sensor_msgs/msg/PointField"](**f.__dict__) for f in cloud.fields]})
    path = tmp_path / "xwr.bag"
    with Writer(path) as w:
        cr = w.add_connection("/radar_data", XWR_RADAR_FRAME_FULL_TYPE, typestore=ros1)
        cl = w.add_connection("/lidar/points", "sensor_msgs/msg/PointCloud2", typestore=ros1)
        w.write(cr, stamp, ros1.serialize_ros1(msg1, XWR_RADAR_FRAME_FULL_TYPE))
        w.write(cl, stamp, ros1.serialize_ros1(cloud1, "sensor_msgs/msg/PointCloud2"))
    (pair,) = iter_radar_lidar_pairs(path, radar_topic="/radar_data", config=CFG)
    np.testing.assert_array_equal(pair.cube, cube)


def test_simulate_command_writes_a_readable_bag(tmp_path, capsys):
    out = tmp_path / "sim"
    assert cli.main(["simulate", "--out", str(out), "--frames", "3", "--seed", "1", "--storage", "sqlite3"]) == 0
    assert "wrote 3 frames" in capsys.readouterr().out
    pairs = list(iter_radar_lidar_pairs(out))
    assert len(pairs) == 3 and pairs[0].lidar_points.shape[1] == 3
    assert pairs[1].stamp_ns - pairs[0].stamp_ns == 50_000_000
    assert cli.main(["simulate", "--out", str(out), "--frames", "3"]) == 2
    assert "exists already" in capsys.readouterr().err
    # same seed, same frames
    again = tmp_path / "sim2"
    assert cli.main(["simulate", "--out", str(again), "--frames", "3", "--seed", "1", "--storage", "sqlite3"]) == 0
    for a, b in zip(pairs, iter_radar_lidar_pairs(again)):
        np.testing.assert_array_equal(a.cube, b.cube)
        np.testing.assert_array_equal(a.lidar_points, b.lidar_points)
