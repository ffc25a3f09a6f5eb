"""Wire layout of the messages RadarSFD reads and writes, packed and unpacked with numpy only.

One home for the byte layouts, shared by the rosbags bag writer (:mod:`radarsfd_core.io.bag_writer`),
the bag reader (:mod:`radarsfd_core.io.bags`) and the rclpy node (:mod:`radarsfd_ros.conversions`).
No rclpy and no rosbags here: packing returns plain payload tuples whose fields are named as in the
ROS message, which each side copies into its own message class; unpacking reads any object with
the ROS field names (an rclpy message and a rosbags message both qualify).

Layouts (ROS 2 Jazzy ``sensor_msgs`` / ``nav_msgs``):

- ``PointCloud2`` written by RadarSFD: unorganised (``height = 1``), fields x, y, z, intensity
  float32 at offsets 0, 4, 8, 12, ``point_step = 16``, little-endian, ``is_dense`` (no NaN); z = 0,
  intensity = confidence. Reading accepts any layout (lidar drivers differ): every datatype of
  ``sensor_msgs/PointField``, either byte order, padded and organised clouds.
- ``Image`` ADC carrier: encoding ``16SC2``, the layout of :mod:`radarsfd_core.radar.adc`.
- ``Image`` polar BEV: ``(range, azimuth)`` = ``(height, width)``, ``mono8`` 0..255 or ``32FC1``
  0..1; rows may be padded (``step`` > width x bytes per pixel) when reading.
- ``OccupancyGrid``: ``data`` int8 row-major ``[row = y, col = x]``, -1 unknown, 0..100;
  ``info.width`` = columns, ``info.height`` = rows, ``info.origin`` the outer corner of cell (0, 0)
  with identity orientation.
- ``LaserScan``: a :class:`~radarsfd_core.radar.scan.ScanArray` (radians, metres): ``ranges`` float32,
  ``+inf`` where a bearing has no return, ``intensities`` float32 (0 there), one per bearing
  ``angle_min + i * angle_increment`` up to ``angle_max``; ``scan_time`` the radar's frame period,
  ``time_increment`` 0 (a radar frame measures every bearing at once, nothing to de-skew).

Every malformed payload raises :class:`~radarsfd_core.errors.MessageFormatError` (clouds, grids, scans),
:class:`~radarsfd_core.errors.BevFormatError` (BEV images) or
:class:`~radarsfd_core.errors.AdcFormatError` (ADC images), all ``ValueError``, naming the field.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from radarsfd_core.errors import BevFormatError, MessageFormatError
from radarsfd_core.radar.adc import cube_from_carrier, cube_to_carrier
from radarsfd_core.radar.bev_input import RADAR_BEV_SHAPE, check_radar_bev
from radarsfd_core.radar.config import RadarConfig
from radarsfd_core.radar.geometry import OccupancyGridArray

if TYPE_CHECKING:
    from radarsfd_core.radar.scan import ScanArray

__all__ = [
    "BEV_ENCODINGS",
    "POINTFIELD_FLOAT32",
    "XYZI_FIELDS",
    "XYZI_POINT_STEP",
    "CloudPayload",
    "GridPayload",
    "ImagePayload",
    "PointFieldSpec",
    "ScanPayload",
    "adc_image_payload",
    "bev_from_image_msg",
    "bev_image_payload",
    "cloud_fields_from_msg",
    "cube_from_adc_image_msg",
    "laser_scan_payload",
    "lidar_xyz_from_cloud_msg",
    "occupancy_grid_payload",
    "xyzi_cloud_payload",
    "xyzi_from_cloud_msg",
]

#: ``sensor_msgs/PointField`` datatype constants -> numpy type code (byte order added when reading)
POINTFIELD_DTYPES: dict[int, str] = {1: "i1", 2: "u1", 3: "i2", 4: "u2", 5: "i4", 6: "u4", 7: "f4", 8: "f8"}
POINTFIELD_FLOAT32 = 7
#: the BEV encodings read and written, and their little-endian numpy dtype
BEV_ENCODINGS: dict[str, np.dtype] = {"mono8": np.dtype("u1"), "32FC1": np.dtype("<f4")}


class PointFieldSpec(NamedTuple):
    """One ``sensor_msgs/PointField``."""

    name: str
    offset: int
    datatype: int
    count: int


#: the published cloud's fields
XYZI_FIELDS: tuple[PointFieldSpec, ...] = tuple(
    PointFieldSpec(name, 4 * i, POINTFIELD_FLOAT32, 1) for i, name in enumerate(("x", "y", "z", "intensity"))
)
XYZI_POINT_STEP = 16
_XYZI_DTYPE = np.dtype({"names": [f.name for f in XYZI_FIELDS], "formats": ["<f4"] * 4,
                        "offsets": [f.offset for f in XYZI_FIELDS], "itemsize": XYZI_POINT_STEP})


class CloudPayload(NamedTuple):
    """The fields of a ``sensor_msgs/PointCloud2`` (header aside)."""

    height: int
    width: int
    fields: tuple[PointFieldSpec, ...]
    is_bigendian: bool
    point_step: int
    row_step: int
    data: bytes
    is_dense: bool


class ImagePayload(NamedTuple):
    """The fields of a ``sensor_msgs/Image`` (header aside)."""

    height: int
    width: int
    encoding: str
    is_bigendian: int
    step: int
    data: bytes


class GridPayload(NamedTuple):
    """The fields of a ``nav_msgs/OccupancyGrid`` (header aside; ``map_load_time`` = the stamp)."""

    resolution: float
    width: int  # columns (x)
    height: int  # rows (y)
    origin_x: float
    origin_y: float
    data: bytes  # int8, row-major [row = y, col = x]


class ScanPayload(NamedTuple):
    """The fields of a ``sensor_msgs/LaserScan`` (header aside)."""

    angle_min: float
    angle_max: float
    angle_increment: float
    time_increment: float
    scan_time: float
    range_min: float
    range_max: float
    ranges: np.ndarray  # float32 (n,), +inf = no return
    intensities: np.ndarray  # float32 (n,)


# -- point clouds -----------------------------------------------------------------------------
def xyzi_cloud_payload(points: np.ndarray, intensity: np.ndarray | None = None) -> CloudPayload:
    """``(N, 3)`` xyz metres and ``(N,)`` intensity (default 0) -> the published cloud layout."""
    pts = np.asarray(points)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise MessageFormatError(f"points: expected an (N, 3) array of x, y, z, got shape {pts.shape}")
    n = pts.shape[0]
    inten = np.zeros(n, np.float32) if intensity is None else np.asarray(intensity).reshape(-1)
    if inten.shape[0] != n:
        raise MessageFormatError(f"intensity: expected {n} values (one per point), got {inten.shape[0]}")
    if not (np.all(np.isfinite(pts)) and np.all(np.isfinite(inten))):
        raise MessageFormatError("points / intensity: contain NaN or infinite values (the cloud is published dense)")
    rec = np.empty(n, dtype=_XYZI_DTYPE)
    rec["x"], rec["y"], rec["z"], rec["intensity"] = pts[:, 0], pts[:, 1], pts[:, 2], inten
    return CloudPayload(height=1, width=n, fields=XYZI_FIELDS, is_bigendian=False, point_step=XYZI_POINT_STEP,
                        row_step=XYZI_POINT_STEP * n, data=rec.tobytes(), is_dense=True)


def cloud_fields_from_msg(msg: Any, names: tuple[str, ...]) -> dict[str, np.ndarray]:
    """The named scalar fields of any ``PointCloud2`` layout, one ``(height * width,)`` array each."""
    fields = {f.name: f for f in msg.fields}
    missing = [n for n in names if n not in fields]
    if missing:
        raise MessageFormatError(f"PointCloud2: missing field(s) {missing}; has {sorted(fields)}")
    height, width, step, row_step = int(msg.height), int(msg.width), int(msg.point_step), int(msg.row_step)
    order = ">" if msg.is_bigendian else "<"
    formats, offsets = [], []
    for name in names:
        f = fields[name]
        if int(f.datatype) not in POINTFIELD_DTYPES:
            raise MessageFormatError(f"PointCloud2: field {name!r} has unknown datatype {f.datatype}")
        size = int(POINTFIELD_DTYPES[int(f.datatype)][1])
        if int(f.offset) < 0 or int(f.offset) + size > step:
            raise MessageFormatError(f"PointCloud2: field {name!r} at offset {f.offset} does not fit point_step {step}")
        formats.append(order + POINTFIELD_DTYPES[int(f.datatype)])
        offsets.append(int(f.offset))
    if height and width and row_step < width * step:
        raise MessageFormatError(f"PointCloud2: row_step {row_step} < width x point_step ({width} x {step})")
    data = np.frombuffer(bytes(msg.data), dtype=np.uint8)
    needed = (height - 1) * row_step + width * step if height and width else 0
    if data.size < needed:
        raise MessageFormatError(f"PointCloud2: {data.size} data bytes cannot hold {height} rows of {width} points "
                                 f"({step} bytes each, row_step {row_step})")
    if height == 0 or width == 0:
        return {name: np.zeros(0, np.dtype(fmt)) for name, fmt in zip(names, formats)}
    dtype = np.dtype({"names": list(names), "formats": formats, "offsets": offsets, "itemsize": step})
    rows = [data[r * row_step: r * row_step + width * step] for r in range(height)]
    rec = np.concatenate(rows).view(dtype) if height > 1 else rows[0].view(dtype)
    return {name: rec[name].astype(rec[name].dtype.newbyteorder("="), copy=True) for name in names}


def lidar_xyz_from_cloud_msg(msg: Any) -> np.ndarray:
    """``(N, 3)`` float32 x, y, z of any ``PointCloud2`` layout; non-finite points dropped."""
    cols = cloud_fields_from_msg(msg, ("x", "y", "z"))
    pts = np.stack([cols["x"], cols["y"], cols["z"]], axis=1).astype(np.float32)
    return pts[np.all(np.isfinite(pts), axis=1)]


def xyzi_from_cloud_msg(msg: Any) -> tuple[np.ndarray, np.ndarray]:
    """``(N, 3)`` float32 xyz and ``(N,)`` float32 intensity of a cloud with those four fields (any layout)."""
    cols = cloud_fields_from_msg(msg, ("x", "y", "z", "intensity"))
    xyz = np.stack([cols["x"], cols["y"], cols["z"]], axis=1).astype(np.float32)
    return xyz, cols["intensity"].astype(np.float32)


# -- images -----------------------------------------------------------------------------------
def adc_image_payload(cube: np.ndarray) -> ImagePayload:
    """complex cube ``(chirp, rx, sample)`` with int16-valued parts -> the 16SC2 carrier image."""
    c = cube_to_carrier(cube)
    return ImagePayload(height=c.height, width=c.width, encoding=c.encoding, is_bigendian=c.is_bigendian,
                        step=c.step, data=c.data)


def cube_from_adc_image_msg(msg: Any, config: RadarConfig) -> np.ndarray:
    """16SC2 ``Image`` -> complex64 cube ``(chirp, rx, sample)``, checked against ``config`` (AdcFormatError)."""
    return cube_from_carrier(msg.data, int(msg.height), int(msg.width), str(msg.encoding), int(msg.step),
                             int(msg.is_bigendian), config)


def bev_image_payload(bev: np.ndarray) -> ImagePayload:
    """Polar BEV ``(range, azimuth)`` -> Image: uint8 as ``mono8``, float (finite) as little-endian ``32FC1``."""
    arr = np.asarray(bev)
    if arr.ndim != 2:
        raise BevFormatError(f"bev: expected a 2-D (range, azimuth) image, got shape {arr.shape}")
    if arr.dtype == np.uint8:
        encoding, data = "mono8", np.ascontiguousarray(arr)
    elif arr.dtype.kind == "f":
        if not np.all(np.isfinite(arr)):
            raise BevFormatError("bev: contains NaN or infinite values")
        encoding, data = "32FC1", np.ascontiguousarray(arr, dtype="<f4")
    else:
        raise BevFormatError(f"bev: expected uint8 or float, got dtype {arr.dtype}")
    return ImagePayload(height=arr.shape[0], width=arr.shape[1], encoding=encoding, is_bigendian=0,
                        step=arr.shape[1] * data.itemsize, data=data.tobytes())


def bev_from_image_msg(msg: Any, shape: tuple[int, int] = RADAR_BEV_SHAPE) -> np.ndarray:
    """``mono8`` / ``32FC1`` Image -> polar BEV ``shape``: uint8 0..255 or float32 0..1 (BevFormatError)."""
    if msg.encoding not in BEV_ENCODINGS:
        raise BevFormatError(f"encoding: expected one of {sorted(BEV_ENCODINGS)}, got {msg.encoding!r}")
    height, width, step = int(msg.height), int(msg.width), int(msg.step)
    if (height, width) != tuple(shape):
        raise BevFormatError(f"height x width: expected {shape[0]} x {shape[1]} (range x azimuth), got {height} x {width}")
    dtype = BEV_ENCODINGS[msg.encoding]
    if msg.is_bigendian and dtype.itemsize > 1:
        dtype = dtype.newbyteorder(">")
    row_bytes = width * dtype.itemsize
    if step < row_bytes:
        raise BevFormatError(f"step: expected >= {row_bytes} bytes per row (width x {dtype.itemsize}), got {step}")
    raw = np.frombuffer(bytes(msg.data), dtype=np.uint8)
    if raw.size != height * step:
        raise BevFormatError(f"data: expected {height * step} bytes (height x step), got {raw.size}")
    bev = np.ascontiguousarray(raw.reshape(height, step)[:, :row_bytes]).view(dtype).reshape(height, width)
    return check_radar_bev(bev.astype(dtype.newbyteorder("=")), name="data", shape=shape)


# -- occupancy --------------------------------------------------------------------------------
def occupancy_grid_payload(grid: OccupancyGridArray) -> GridPayload:
    """``OccupancyGridArray`` (int8 ``[row = y, col = x]``, -1 / 0..100) -> ``OccupancyGrid`` fields."""
    data = np.asarray(grid.data)
    if data.ndim != 2 or data.dtype != np.int8:
        raise MessageFormatError(f"grid.data: expected a 2-D int8 array [row = y, col = x], got {data.dtype} {data.shape}")
    if data.size and (data.min() < -1 or data.max() > 100):
        raise MessageFormatError(f"grid.data: values must be -1 (unknown) or 0..100, got {data.min()}..{data.max()}")
    if not (np.isfinite(grid.resolution_m) and grid.resolution_m > 0):
        raise MessageFormatError(f"grid.resolution_m: expected > 0, got {grid.resolution_m}")
    return GridPayload(resolution=float(grid.resolution_m), width=int(data.shape[1]), height=int(data.shape[0]),
                       origin_x=float(grid.origin_xy[0]), origin_y=float(grid.origin_xy[1]),
                       data=np.ascontiguousarray(data).tobytes())


# -- laser scans ------------------------------------------------------------------------------
def laser_scan_payload(scan: ScanArray, scan_time_s: float = 0.0) -> ScanPayload:
    """``ScanArray`` -> ``LaserScan`` fields; MessageFormatError when its arrays do not fit its angles.

    ``scan_time_s``: seconds between scans (the radar's frame period). ``time_increment`` is 0: a
    radar frame measures every bearing at once, nothing to de-skew.
    """
    ranges = np.ascontiguousarray(scan.ranges, dtype=np.float32)
    intensities = np.ascontiguousarray(scan.intensities, dtype=np.float32)
    n = 1 if scan.angle_max == scan.angle_min else round((scan.angle_max - scan.angle_min) / scan.angle_increment) + 1
    if ranges.ndim != 1 or intensities.shape != ranges.shape or ranges.shape[0] != n:
        raise MessageFormatError(
            f"scan: expected {n} ranges and intensities (angle_min..angle_max by angle_increment), got shapes "
            f"{ranges.shape} / {intensities.shape}"
        )
    if not (math.isfinite(scan_time_s) and scan_time_s >= 0):
        raise MessageFormatError(f"scan_time_s: expected a finite number of seconds >= 0, got {scan_time_s!r}")
    return ScanPayload(angle_min=float(scan.angle_min), angle_max=float(scan.angle_max),
                       angle_increment=float(scan.angle_increment), time_increment=0.0, scan_time=float(scan_time_s),
                       range_min=float(scan.range_min), range_max=float(scan.range_max),
                       ranges=ranges, intensities=intensities)
