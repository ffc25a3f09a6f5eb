"""Bags: round trips (mcap, sqlite3), pairing, foreign raw-ADC types, ROS 1, and every BagError.

Written messages are checked against an independent decoder: rosbags' CDR deserialiser and the
ROS field layouts written out here (``struct`` / numpy on the raw bytes), never the library's own
packing helpers. Input bags for the reader tests are built here the same way.
"""

import struct

import numpy as np
import pytest

from radarsfd_core import cli
from radarsfd_core.errors import BagError
from radarsfd_core.io.bag_writer import SimBagWriter
from radarsfd_core.io.bags import (
    COLORADAR_CUBE_MSG,
    COLORADAR_CUBE_TYPE,
    XWR_RADAR_FRAME_FULL_MSG,
    XWR_RADAR_FRAME_FULL_TYPE,
    bag_typestore,
    iter_radar_lidar_pairs,
)
from radarsfd_core.radar.config import default_radar_config

CFG = default_radar_config()
STAMP0 = 1_700_000_000_000_000_000
#: sensor_msgs/PointField of the clouds we write: (name, offset, datatype FLOAT32 = 7, count)
XYZI_SPEC = [("x", 0, 7, 1), ("y", 4, 7, 1), ("z", 8, 7, 1), ("intensity", 12, 7, 1)]


def _header(store, stamp, frame_id):
    t = store.types
    return t["std_msgs/msg/Header"](stamp=t["builtin_interfaces/msg/Time"](sec=stamp // 10**9, nanosec=stamp % 10**9),
                                    frame_id=frame_id)


def image_message(store, cube, stamp, frame_id):
    """A 16SC2 carrier Image built by hand: row = chirp * num_rx + rx, (I, Q) little-endian int16."""
    chirps, rx, samples = cube.shape
    iq = np.stack([cube.real, cube.imag], axis=-1).astype("<i2")  # [chirp, rx, sample, 2]
    return store.types["sensor_msgs/msg/Image"](
        header=_header(store, stamp, frame_id), height=chirps * rx, width=samples, encoding="16SC2",
        is_bigendian=0, step=samples * 4, data=np.frombuffer(iq.tobytes(), np.uint8))


def pointcloud2_message(store, pts, inten, stamp, frame_id):
    """An x, y, z, intensity float32 cloud packed with ``struct``."""
    t = store.types
    data = b"".join(struct.pack("<ffff", *p, i) for p, i in zip(pts.tolist(), inten.tolist()))
    return t["sensor_msgs/msg/PointCloud2"](
        header=_header(store, stamp, frame_id), height=1, width=len(pts),
        fields=[t["sensor_msgs/msg/PointField"](name=n, offset=o, datatype=d, count=c) for n, o, d, c in XYZI_SPEC],
        is_bigendian=False, point_step=16, row_step=16 * len(pts), data=np.frombuffer(data, np.uint8), is_dense=True)


def decode_xyzi_cloud(msg):
    """The written cloud read per the ROS spec: fields as XYZI_SPEC, 16-byte little-endian points."""
    assert [(f.name, f.offset, f.datatype, f.count) for f in msg.fields] == XYZI_SPEC
    assert (msg.height, msg.point_step, msg.row_step, msg.is_bigendian) == (1, 16, 16 * msg.width, False)
    rows = list(struct.iter_unpack("<ffff", bytes(msg.data)))
    assert len(rows) == msg.width
    arr = np.array(rows, np.float32).reshape(-1, 4)
    return arr[:, :3], arr[:, 3]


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
    # the raw CDR, deserialised by rosbags and decoded here per the ROS message spec
    store = bag_typestore()
    with Reader(bag) as reader:
        topics = {c.topic: c for c in reader.connections}
        assert set(topics) == {"/radar/adc", "/lidar/points", "/tf_static", "/tf", "/odom", "/radar/config"}
        assert [q.durability.name for q in topics["/tf_static"].ext.offered_qos_profiles] == ["TRANSIENT_LOCAL"]
        radar = [(t, store.deserialize_cdr(raw, "sensor_msgs/msg/Image"))
                 for _, t, raw in reader.messages(connections=[topics["/radar/adc"]])]
        clouds = [store.deserialize_cdr(raw, "sensor_msgs/msg/PointCloud2")
                  for _, _, raw in reader.messages(connections=[topics["/lidar/points"]])]
        statics = [store.deserialize_cdr(raw, c.msgtype) for c, _, raw in reader.messages(connections=[topics["/tf_static"]])]
    assert [t for t, _ in radar] == [f[0] for f in frames]
    for (_, img), cloud, (stamp, cube, pts, inten) in zip(radar, clouds, frames):
        assert (img.height, img.width, img.step, img.encoding, img.is_bigendian) == (CFG.num_chirps * CFG.num_rx, 512, 2048, "16SC2", 0)
        assert (img.header.stamp.sec, img.header.stamp.nanosec, img.header.frame_id) == (stamp // 10**9, stamp % 10**9, "radar")
        iq = np.frombuffer(bytes(img.data), "<i2").reshape(CFG.num_chirps, CFG.num_rx, 512, 2)
        np.testing.assert_array_equal(iq[..., 0], cube.real)
        np.testing.assert_array_equal(iq[..., 1], cube.imag)
        xyz, got_inten = decode_xyzi_cloud(cloud)
        assert cloud.header.frame_id == "lidar" and cloud.is_dense
        np.testing.assert_array_equal(xyz, pts)
        np.testing.assert_array_equal(got_inten, inten)
    assert len(statics) == 1 and [t.child_frame_id for t in statics[0].transforms] == ["radar", "lidar"]


def test_writer_refuses_existing_output(tmp_path):
    (tmp_path / "bag").mkdir()
    with pytest.raises(BagError, match="exists already"):
        SimBagWriter(tmp_path / "bag", CFG)


def test_pairing_respects_tolerance(tmp_path, caplog):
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
    with caplog.at_level("WARNING"):  # a bag without a config reads with the node's default one, and says so
        assert [p.radar_config for p in iter_radar_lidar_pairs(path)] == [default_radar_config()]
    assert "no radar config recorded" in caplog.text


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


def _bag_of_one_frame(path, store, cube, cloud, stamp):
    """A rosbag2 with one radar frame on /radar/adc and ``cloud`` on /lidar/points, both at ``stamp``."""
    from rosbags.rosbag2 import Writer

    with Writer(path, version=9) as w:
        cr = w.add_connection("/radar/adc", "sensor_msgs/msg/Image", typestore=store)
        cl = w.add_connection("/lidar/points", "sensor_msgs/msg/PointCloud2", typestore=store)
        w.write(cr, stamp, store.serialize_cdr(image_message(store, cube, stamp, "radar"), "sensor_msgs/msg/Image"))
        w.write(cl, stamp, store.serialize_cdr(cloud, "sensor_msgs/msg/PointCloud2"))
    return path


def test_reader_takes_any_lidar_cloud_layout(tmp_path):
    """An organised, big-endian, padded cloud with extra fields (as lidar drivers publish): xyz read, NaN dropped."""
    store = bag_typestore()
    t = store.types
    stamp, cube, _, _ = _frames(1)[0]
    pts = np.array([[1.0, 2.0, 0.1], [np.nan, np.nan, np.nan], [3.0, -4.0, 0.2], [5.0, 0.5, -0.1]], np.float32)
    # per point, big-endian: ring uint16 @0, pad, x float64 @8, y float32 @16, z float32 @20, 4 pad bytes: 28 -> step 28
    point = struct.Struct(">H6xdff4x")
    rows = [b"".join(point.pack(7, *p) for p in pts[r * 2:(r + 1) * 2].tolist()) + b"\0" * 8 for r in range(2)]
    spec = [("ring", 0, 4, 1), ("x", 8, 8, 1), ("y", 16, 7, 1), ("z", 20, 7, 1)]
    cloud = t["sensor_msgs/msg/PointCloud2"](
        header=_header(store, stamp, "os"), height=2, width=2,
        fields=[t["sensor_msgs/msg/PointField"](name=n, offset=o, datatype=d, count=c) for n, o, d, c in spec],
        is_bigendian=True, point_step=point.size, row_step=2 * point.size + 8,
        data=np.frombuffer(b"".join(rows), np.uint8), is_dense=False)
    (pair,) = iter_radar_lidar_pairs(_bag_of_one_frame(tmp_path / "organised", store, cube, cloud, stamp), config=CFG)
    np.testing.assert_array_equal(pair.lidar_points, pts[[0, 2, 3]])
    assert pair.lidar_points.dtype == np.float32


def test_reader_names_a_broken_lidar_cloud(tmp_path):
    store = bag_typestore()
    stamp, cube, pts, inten = _frames(1)[0]
    cloud = pointcloud2_message(store, pts, inten, stamp, "lidar")
    cloud.fields = [f for f in cloud.fields if f.name != "z"]
    path = _bag_of_one_frame(tmp_path / "noz", store, cube, cloud, stamp)
    with pytest.raises(BagError, match=r"lidar message on '/lidar/points': PointCloud2: missing field\(s\) \['z'\]"):
        list(iter_radar_lidar_pairs(path, config=CFG))
