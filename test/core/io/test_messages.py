"""Message payloads against the ROS layouts written out here (struct / numpy), and every bad input by field."""

from __future__ import annotations

import struct
from types import SimpleNamespace

import numpy as np
import pytest

from radarsfd_core.errors import BevFormatError, MessageFormatError
from radarsfd_core.io.messages import (
    bev_from_image_msg,
    bev_image_payload,
    cloud_fields_from_msg,
    lidar_xyz_from_cloud_msg,
    occupancy_grid_payload,
    xyzi_cloud_payload,
    xyzi_from_cloud_msg,
)
from radarsfd_core.radar.geometry import OccupancyGridArray


def _field(name, offset, datatype, count=1):
    return SimpleNamespace(name=name, offset=offset, datatype=datatype, count=count)


def _cloud(payload):
    """A duck-typed message from a payload, as rosbags and rclpy messages look."""
    d = payload._asdict()
    d["fields"] = [_field(*f) for f in payload.fields]
    return SimpleNamespace(**d)


def test_xyzi_payload_is_the_ros_layout():
    pts = np.array([[1.0, -2.0, 0.0], [0.125, 3.5, 0.25]], np.float64)
    inten = np.array([0.5, 1.0])
    p = xyzi_cloud_payload(pts, inten)
    assert [tuple(f) for f in p.fields] == [("x", 0, 7, 1), ("y", 4, 7, 1), ("z", 8, 7, 1), ("intensity", 12, 7, 1)]
    assert (p.height, p.width, p.point_step, p.row_step, p.is_bigendian, p.is_dense) == (1, 2, 16, 32, False, True)
    assert list(struct.iter_unpack("<ffff", p.data)) == [(1.0, -2.0, 0.0, 0.5), (0.125, 3.5, 0.25, 1.0)]
    xyz, i = xyzi_from_cloud_msg(_cloud(p))
    np.testing.assert_array_equal(xyz, pts.astype(np.float32))
    np.testing.assert_array_equal(i, inten.astype(np.float32))
    assert xyzi_cloud_payload(np.zeros((0, 3))).data == b""


def test_any_layout_is_read_by_field():
    # little-endian: intensity uint16 @0, x float64 @2, y int32 @10, z float32 @14, step 20, one padded row of 2
    rec = struct.Struct("<Hdif2x")
    data = rec.pack(9, 1.5, -3, 0.25) + rec.pack(10, float("nan"), 4, 1.0) + b"\0" * 4
    msg = SimpleNamespace(height=1, width=2, point_step=20, row_step=44, is_bigendian=False, data=data,
                          fields=[_field("intensity", 0, 4), _field("x", 2, 8), _field("y", 10, 5), _field("z", 14, 7)])
    cols = cloud_fields_from_msg(msg, ("x", "y", "intensity"))
    assert cols["x"][0] == 1.5 and np.isnan(cols["x"][1]) and list(cols["y"]) == [-3, 4] and list(cols["intensity"]) == [9, 10]
    np.testing.assert_array_equal(lidar_xyz_from_cloud_msg(msg), [[1.5, -3.0, 0.25]])  # the NaN point dropped


@pytest.mark.parametrize("change, match", [
    (lambda m: m.fields.pop(), r"missing field\(s\) \['intensity'\]"),
    (lambda m: setattr(m.fields[1], "datatype", 9), "field 'y' has unknown datatype 9"),
    (lambda m: setattr(m.fields[3], "offset", 14), "field 'intensity' at offset 14 does not fit point_step 16"),
    (lambda m: setattr(m, "row_step", 8), r"row_step 8 < width x point_step \(2 x 16\)"),
    (lambda m: setattr(m, "data", m.data[:-1]), "31 data bytes cannot hold 1 rows of 2 points"),
])
def test_malformed_clouds_are_named(change, match):
    msg = _cloud(xyzi_cloud_payload(np.ones((2, 3)), np.ones(2)))
    change(msg)
    with pytest.raises(MessageFormatError, match=match):
        xyzi_from_cloud_msg(msg)


def test_bad_points_are_refused():
    with pytest.raises(MessageFormatError, match=r"points: expected an \(N, 3\)"):
        xyzi_cloud_payload(np.zeros((4, 2)))
    with pytest.raises(MessageFormatError, match="intensity: expected 4 values"):
        xyzi_cloud_payload(np.zeros((4, 3)), np.zeros(3))
    with pytest.raises(MessageFormatError, match="NaN or infinite"):
        xyzi_cloud_payload(np.array([[0.0, np.inf, 0.0]]))


def test_bev_image_round_trip_and_layout():
    bev = np.linspace(0, 1, 256 * 512, dtype=np.float32).reshape(256, 512)
    p = bev_image_payload(bev)
    assert (p.encoding, p.height, p.width, p.step, p.is_bigendian) == ("32FC1", 256, 512, 2048, 0)
    np.testing.assert_array_equal(np.frombuffer(p.data, "<f4").reshape(256, 512), bev)
    np.testing.assert_array_equal(bev_from_image_msg(SimpleNamespace(**p._asdict()), shape=(256, 512)), bev)
    u8 = bev_image_payload(np.full((256, 64), 7, np.uint8))
    assert (u8.encoding, u8.step, u8.data[:2]) == ("mono8", 64, b"\x07\x07")
    with pytest.raises(BevFormatError, match="uint8 or float"):
        bev_image_payload(np.zeros((256, 64), np.int16))


def test_occupancy_payload_layout_and_refusals():
    data = np.full((3, 2), -1, np.int8)
    data[2, 1] = 100
    p = occupancy_grid_payload(OccupancyGridArray(data, 0.25, (0.0, -0.5)))
    assert (p.width, p.height, p.resolution, p.origin_x, p.origin_y) == (2, 3, 0.25, 0.0, -0.5)
    assert struct.unpack("6b", p.data) == (-1, -1, -1, -1, -1, 100)  # row-major [row = y, col = x]
    with pytest.raises(MessageFormatError, match="values must be -1"):
        occupancy_grid_payload(OccupancyGridArray(np.full((2, 2), 101, np.int8), 0.1, (0, 0)))
    with pytest.raises(MessageFormatError, match="int8"):
        occupancy_grid_payload(OccupancyGridArray(np.zeros((2, 2)), 0.1, (0, 0)))
    with pytest.raises(MessageFormatError, match="resolution_m: expected > 0"):
        occupancy_grid_payload(OccupancyGridArray(np.zeros((2, 2), np.int8), 0.0, (0, 0)))
