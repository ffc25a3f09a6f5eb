"""numpy <-> message conversions: round trips, the exact layouts, and every error by field."""

from __future__ import annotations


import numpy as np
import pytest
from nav_msgs.msg import OccupancyGrid
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import Image
from std_msgs.msg import Header

from radarsfd_core.radar.geometry import OccupancyGridArray
from radarsfd_core.radar.config import default_radar_config
from radarsfd_core.sim.point_targets import point_target_cube
from radarsfd_ros.conversions import (
    bev_from_image,
    cube_from_image,
    diagnostic_array,
    image_from_bev,
    image_from_cube,
    occupancy_grid_from_array,
    pointcloud2_from_points,
)
from radarsfd_core.io.messages import xyzi_from_cloud_msg
from ros_testing import read_cloud


def _header() -> Header:
    h = Header(frame_id="radar")
    h.stamp.sec, h.stamp.nanosec = 12, 345
    return h


def _through_dds_bytes(msg):
    """Serialise and deserialise as the middleware does (array fields come back as array.array)."""
    return deserialize_message(serialize_message(msg), type(msg))


def test_cube_carrier_round_trip_and_layout():
    config = default_radar_config()
    cube = point_target_cube(config, [(2.0, 0.2, 300.0)], noise_std=3.0, seed=0)
    msg = _through_dds_bytes(image_from_cube(cube, _header()))
    assert (msg.encoding, msg.height, msg.width, msg.step, msg.is_bigendian) == ("16SC2", 192 * 4, 512, 2048, 0)
    assert (msg.header.frame_id, msg.header.stamp.sec, msg.header.stamp.nanosec) == ("radar", 12, 345)
    np.testing.assert_array_equal(cube_from_image(msg, config), cube)
    # row = chirp * num_rx + rx, then (I, Q) little-endian int16 per sample
    raw = np.frombuffer(bytes(msg.data), "<i2").reshape(768, 512, 2)
    assert raw[5 * 4 + 3, 7, 0] == cube[5, 3, 7].real and raw[5 * 4 + 3, 7, 1] == cube[5, 3, 7].imag


@pytest.mark.parametrize("field,value,match", [
    ("encoding", "16UC2", "encoding"), ("height", 10, "height x width"), ("step", 2050, "step"),
    ("is_bigendian", 1, "is_bigendian"), ("data", b"\0" * 100, "data: expected"),
])
def test_cube_from_image_rejects(field, value, match):
    config = default_radar_config()
    msg = image_from_cube(point_target_cube(config, [(2.0, 0.2, 300.0)]), _header())
    setattr(msg, field, value)
    with pytest.raises(ValueError, match=match):
        cube_from_image(msg, config)


def test_bev_round_trips_mono8_32fc1_and_padded_rows():
    rng = np.random.default_rng(0)
    u8 = rng.integers(0, 256, (256, 64)).astype(np.uint8)
    f32 = rng.random((256, 64)).astype(np.float32)
    out_u8 = bev_from_image(_through_dds_bytes(image_from_bev(u8, _header())))
    assert out_u8.dtype == np.uint8 and np.array_equal(out_u8, u8)
    out_f = bev_from_image(_through_dds_bytes(image_from_bev(f32, _header())))
    assert out_f.dtype == np.float32 and np.array_equal(out_f, f32)
    padded = Image(height=256, width=64, encoding="mono8", step=80)
    rows = np.zeros((256, 80), np.uint8)
    rows[:, :64] = u8
    padded.data = rows.tobytes()
    assert np.array_equal(bev_from_image(padded), u8)
    big = Image(height=256, width=64, encoding="32FC1", step=256, is_bigendian=1)
    big.data = f32.astype(">f4").tobytes()
    assert np.array_equal(bev_from_image(big), f32)


@pytest.mark.parametrize("spoil,match", [
    (lambda m: setattr(m, "encoding", "bgr8"), "encoding"),
    (lambda m: setattr(m, "width", 65), "height x width"),
    (lambda m: setattr(m, "step", 100), "step"),
    (lambda m: setattr(m, "data", bytes(m.data)[:-4]), "data: expected"),
    (lambda m: setattr(m, "data", np.full((256, 64), np.nan, "<f4").tobytes()), "NaN"),
    (lambda m: setattr(m, "data", np.full((256, 64), -0.5, "<f4").tobytes()), r"\[0, 1\]"),
])
def test_bev_from_image_rejects(spoil, match):
    msg = image_from_bev(np.zeros((256, 64), np.float32), _header())
    spoil(msg)
    with pytest.raises(ValueError, match=match):
        bev_from_image(msg)


def test_pointcloud2_layout_read_independently():
    pts = np.array([[1.0, 2.0, 0.0], [3.5, -1.25, 0.0], [0.1, 0.2, 0.3]], np.float32)
    inten = np.array([0.5, 1.0, 0.0], np.float32)
    msg = _through_dds_bytes(pointcloud2_from_points(pts, inten, _header(), frame_id="other"))
    assert msg.header.frame_id == "other" and msg.header.stamp.sec == 12
    assert (msg.height, msg.width, msg.point_step, msg.row_step, msg.is_dense, msg.is_bigendian) == (1, 3, 16, 48, True, False)
    assert [(f.name, f.offset, f.datatype, f.count) for f in msg.fields] == [
        ("x", 0, 7, 1), ("y", 4, 7, 1), ("z", 8, 7, 1), ("intensity", 12, 7, 1)]
    cols = read_cloud(msg)
    np.testing.assert_array_equal(np.stack([cols["x"], cols["y"], cols["z"]], 1), pts)
    np.testing.assert_array_equal(cols["intensity"], inten)
    xyz, i = xyzi_from_cloud_msg(msg)  # the core's reader works on rclpy messages too
    np.testing.assert_array_equal(xyz, pts)
    np.testing.assert_array_equal(i, inten)
    empty = pointcloud2_from_points(np.zeros((0, 3)), None, _header())
    assert empty.width == 0 and xyzi_from_cloud_msg(empty)[0].shape == (0, 3)


def test_pointcloud2_rejects():
    # every check lives in radarsfd_core.io.messages (test/core/io/test_messages.py); here: they reach the node
    with pytest.raises(ValueError, match="NaN"):
        pointcloud2_from_points(np.full((1, 3), np.nan))
    msg = pointcloud2_from_points(np.zeros((2, 3)))
    msg.point_step = 20
    with pytest.raises(ValueError, match=r"row_step 32 < width x point_step \(2 x 20\)"):
        xyzi_from_cloud_msg(msg)


def test_occupancy_grid_axes_and_origin():
    data = np.full((4, 2), -1, np.int8)  # 4 rows (y) x 2 cols (x)
    data[3, 1] = 100  # largest y, largest x
    data[0, 0] = 0
    msg = _through_dds_bytes(occupancy_grid_from_array(OccupancyGridArray(data, 0.5, (0.0, -1.0)), _header()))
    assert (msg.info.width, msg.info.height, msg.info.resolution) == (2, 4, 0.5)
    assert (msg.info.origin.position.x, msg.info.origin.position.y, msg.info.origin.orientation.w) == (0.0, -1.0, 1.0)
    assert msg.info.map_load_time.sec == 12 and isinstance(msg, OccupancyGrid)
    flat = np.asarray(msg.data, np.int8)
    assert flat[3 * 2 + 1] == 100 and flat[0] == 0 and flat.size == 8  # row-major [row = y, col = x]
    with pytest.raises(ValueError, match="values must be"):
        occupancy_grid_from_array(OccupancyGridArray(np.full((2, 2), -5, np.int8), 0.1, (0, 0)))
    with pytest.raises(ValueError, match="int8"):
        occupancy_grid_from_array(OccupancyGridArray(np.zeros((2, 2), np.float32), 0.1, (0, 0)))


def test_diagnostic_array():
    msg = diagnostic_array(_header().stamp, [("warn", "densify", "awr1843", "dropped", {"rate": 19.987654321, "n": 3})])
    (status,) = msg.status
    assert status.level == b"\x01" and status.name == "densify" and status.hardware_id == "awr1843"
    assert [(kv.key, kv.value) for kv in status.values] == [("rate", "19.9877"), ("n", "3")]
    with pytest.raises(ValueError, match="level"):
        diagnostic_array(_header().stamp, [("bad", "n", "h", "m", {})])
