"""numpy <-> ROS 2 message conversions of the densify node, in one module.

Like ``sensor_msgs_py.point_cloud2`` (not available everywhere), but every bad input raises
``ValueError`` (the radarsfd_core errors derive from it) naming the field and the bad value,
and the axis order of every array is stated:

- ADC cube: complex64 ``(chirp, rx, sample)``, chirps TDM loop-major. Carried by a
  ``sensor_msgs/Image`` with encoding ``16SC2``: ``height = num_chirps * num_rx`` (row =
  ``chirp * num_rx + rx``), ``width = samples_per_chirp``, channel 0 = I, 1 = Q, int16
  little-endian, ``step = width * 4``, ``is_bigendian = 0`` (:mod:`radarsfd_core.radar.adc`).
- Polar BEV images: ``(range, azimuth)`` = Image ``(height, width)``; rows = range
  ``linspace(0, 10.8, 256)`` m, columns = azimuth ``linspace(-90, 90, W)`` deg, column 0 = right.
  ``mono8`` is 0..255, ``32FC1`` is 0..1.
- Point clouds: unorganised (``height = 1``), fields x, y, z, intensity float32 at offsets
  0, 4, 8, 12, ``point_step = 16``, little-endian, ``is_dense`` (no NaN). Arrays ``(N, 3)`` xyz
  and ``(N,)`` intensity.
- Occupancy grids: ``OccupancyGridArray.data`` is int8 ``[row = y, col = x]``, row-major as
  ``nav_msgs/OccupancyGrid.data``; ``info.width`` = columns (x), ``info.height`` = rows (y);
  ``info.origin`` is the outer corner of cell (0, 0) (smallest x and y), identity orientation.
"""

from __future__ import annotations

import array
from typing import Any, Iterable, Mapping

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from nav_msgs.msg import OccupancyGrid
from sensor_msgs.msg import Image, PointCloud2, PointField
from std_msgs.msg import Header

from radarsfd_core.radar.adc import cube_from_carrier, cube_to_carrier
from radarsfd_core.errors import BevFormatError
from radarsfd_core.radar.geometry import N_RANGE, RADAR_AZ_BINS, OccupancyGridArray
from radarsfd_core.radar.config import RadarConfig

__all__ = [
    "BEV_ENCODINGS",
    "POINT_FIELDS",
    "POINT_STEP",
    "bev_from_image",
    "cube_from_image",
    "diagnostic_array",
    "image_from_bev",
    "image_from_cube",
    "occupancy_grid_from_array",
    "points_from_pointcloud2",
    "pointcloud2_from_points",
]

#: the heatmap encodings :func:`bev_from_image` reads and their numpy dtype (little-endian)
BEV_ENCODINGS: dict[str, np.dtype] = {"mono8": np.dtype("u1"), "32FC1": np.dtype("<f4")}
#: (name, byte offset) of the published cloud's float32 fields
POINT_FIELDS: tuple[tuple[str, int], ...] = (("x", 0), ("y", 4), ("z", 8), ("intensity", 12))
POINT_STEP = 16
_POINT_DTYPE = np.dtype({"names": [n for n, _ in POINT_FIELDS], "formats": ["<f4"] * 4,
                         "offsets": [o for _, o in POINT_FIELDS], "itemsize": POINT_STEP})


def _header(header: Header | None, frame_id: str | None = None) -> Header:
    """A copy of ``header`` (stamp and frame), with ``frame_id`` replacing the frame when given."""
    out = Header()
    if header is not None:
        out.stamp = Time(sec=header.stamp.sec, nanosec=header.stamp.nanosec)
        out.frame_id = header.frame_id
    if frame_id:
        out.frame_id = frame_id
    return out


# -- ADC frame carrier ------------------------------------------------------------------------
def cube_from_image(msg: Image, config: RadarConfig) -> np.ndarray:
    """16SC2 ``Image`` -> complex64 cube ``(chirp, rx, sample)``; AdcFormatError (a ValueError) on mismatch."""
    return cube_from_carrier(
        msg.data, int(msg.height), int(msg.width), str(msg.encoding), int(msg.step), int(msg.is_bigendian), config
    )


def image_from_cube(cube: np.ndarray, header: Header | None = None, frame_id: str | None = None) -> Image:
    """complex cube ``(chirp, rx, sample)`` with int16-valued parts -> 16SC2 ``Image``."""
    c = cube_to_carrier(cube)
    msg = Image(header=_header(header, frame_id), height=c.height, width=c.width, encoding=c.encoding,
                is_bigendian=c.is_bigendian, step=c.step)
    msg.data = c.data  # bytes assign fast (an ndarray goes element by element)
    return msg


# -- polar BEV heatmaps -----------------------------------------------------------------------
def bev_from_image(msg: Image, shape: tuple[int, int] = (N_RANGE, RADAR_AZ_BINS)) -> np.ndarray:
    """``mono8`` / ``32FC1`` Image -> polar BEV ``(range, azimuth)``: uint8 0..255 or float32 0..1.

    Rows may be padded (``step`` > width x bytes per pixel). BevFormatError (a ValueError) for a
    wrong size, encoding, step, byte count, or non-finite / out-of-range float values.
    """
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
    raw = np.frombuffer(msg.data, dtype=np.uint8)
    if raw.size != height * step:
        raise BevFormatError(f"data: expected {height * step} bytes (height x step), got {raw.size}")
    rows = raw.reshape(height, step)[:, :row_bytes]
    bev = np.ascontiguousarray(rows).view(dtype).reshape(height, width)
    if dtype.kind == "u":
        return bev.copy()
    bev = bev.astype(np.float32)
    bad = ~np.isfinite(bev)
    if bad.any():
        raise BevFormatError(f"data: {int(bad.sum())} NaN or infinite pixels in a 32FC1 heatmap")
    if bev.min() < 0.0 or bev.max() > 1.0:
        raise BevFormatError(f"data: 32FC1 heatmap values must lie in [0, 1], got [{bev.min():.3g}, {bev.max():.3g}]")
    return bev


def image_from_bev(bev: np.ndarray, header: Header | None = None, frame_id: str | None = None) -> Image:
    """Polar BEV ``(range, azimuth)`` -> Image: uint8 as ``mono8``, float (0..1) as ``32FC1``."""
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
    msg = Image(header=_header(header, frame_id), height=arr.shape[0], width=arr.shape[1], encoding=encoding,
                is_bigendian=0, step=arr.shape[1] * data.itemsize)
    msg.data = data.tobytes()
    return msg


# -- point clouds -----------------------------------------------------------------------------
def pointcloud2_from_points(
    points: np.ndarray, intensity: np.ndarray | None = None, header: Header | None = None, frame_id: str | None = None
) -> PointCloud2:
    """``(N, 3)`` xyz metres and ``(N,)`` intensity -> unorganised PointCloud2 (x y z intensity float32)."""
    pts = np.asarray(points)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"points: expected an (N, 3) array of x, y, z, got shape {pts.shape}")
    n = pts.shape[0]
    inten = np.zeros(n, np.float32) if intensity is None else np.asarray(intensity).reshape(-1)
    if inten.shape[0] != n:
        raise ValueError(f"intensity: expected {n} values (one per point), got {inten.shape[0]}")
    if not (np.all(np.isfinite(pts)) and np.all(np.isfinite(inten))):
        raise ValueError("points / intensity: contain NaN or infinite values (the cloud is published dense)")
    rec = np.empty(n, dtype=_POINT_DTYPE)
    rec["x"], rec["y"], rec["z"], rec["intensity"] = pts[:, 0], pts[:, 1], pts[:, 2], inten
    msg = PointCloud2(
        header=_header(header, frame_id), height=1, width=n,
        fields=[PointField(name=name, offset=off, datatype=PointField.FLOAT32, count=1) for name, off in POINT_FIELDS],
        is_bigendian=False, point_step=POINT_STEP, row_step=POINT_STEP * n, is_dense=True,
    )
    msg.data = rec.tobytes()
    return msg


def points_from_pointcloud2(msg: PointCloud2) -> tuple[np.ndarray, np.ndarray]:
    """Inverse of :func:`pointcloud2_from_points`: ``(N, 3)`` float32 xyz and ``(N,)`` intensity.

    Reads exactly the layout this module writes and rejects anything else by field.
    """
    fields = [(f.name, int(f.offset), int(f.datatype), int(f.count)) for f in msg.fields]
    expected = [(name, off, PointField.FLOAT32, 1) for name, off in POINT_FIELDS]
    if fields != expected:
        raise ValueError(f"fields: expected {expected} (name, offset, datatype, count), got {fields}")
    if msg.is_bigendian:
        raise ValueError("is_bigendian: expected little-endian data")
    if int(msg.point_step) != POINT_STEP:
        raise ValueError(f"point_step: expected {POINT_STEP}, got {msg.point_step}")
    n = int(msg.width) * int(msg.height)
    if int(msg.row_step) != POINT_STEP * int(msg.width):
        raise ValueError(f"row_step: expected {POINT_STEP * int(msg.width)} (width x point_step), got {msg.row_step}")
    raw = np.frombuffer(msg.data, dtype=np.uint8)
    if raw.size != n * POINT_STEP:
        raise ValueError(f"data: expected {n * POINT_STEP} bytes for {n} points, got {raw.size}")
    rec = raw.view(_POINT_DTYPE)
    xyz = np.stack([rec["x"], rec["y"], rec["z"]], axis=1).astype(np.float32)
    return xyz, rec["intensity"].astype(np.float32)


# -- occupancy --------------------------------------------------------------------------------
def occupancy_grid_from_array(grid: OccupancyGridArray, header: Header | None = None,
                              frame_id: str | None = None) -> OccupancyGrid:
    """``OccupancyGridArray`` (int8 ``[row = y, col = x]``, -1 / 0..100) -> ``nav_msgs/OccupancyGrid``."""
    data = np.asarray(grid.data)
    if data.ndim != 2 or data.dtype != np.int8:
        raise ValueError(f"grid.data: expected a 2-D int8 array [row = y, col = x], got {data.dtype} {data.shape}")
    if data.size and (data.min() < -1 or data.max() > 100):
        raise ValueError(f"grid.data: values must be -1 (unknown) or 0..100, got {data.min()}..{data.max()}")
    if not (np.isfinite(grid.resolution_m) and grid.resolution_m > 0):
        raise ValueError(f"grid.resolution_m: expected > 0, got {grid.resolution_m}")
    msg = OccupancyGrid(header=_header(header, frame_id))
    msg.info.map_load_time = msg.header.stamp
    msg.info.resolution = float(grid.resolution_m)
    msg.info.height, msg.info.width = int(data.shape[0]), int(data.shape[1])
    msg.info.origin.position.x = float(grid.origin_xy[0])
    msg.info.origin.position.y = float(grid.origin_xy[1])
    msg.info.origin.orientation.w = 1.0
    msg.data = array.array("b", np.ascontiguousarray(data).tobytes())
    return msg


# -- diagnostics ------------------------------------------------------------------------------
_LEVELS = {"ok": DiagnosticStatus.OK, "warn": DiagnosticStatus.WARN, "error": DiagnosticStatus.ERROR,
           "stale": DiagnosticStatus.STALE}


def _format_value(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.6g}"
    return str(value)


def diagnostic_array(
    stamp: Time,
    statuses: Iterable[tuple[str, str, str, str, Mapping[str, Any]]],
) -> DiagnosticArray:
    """DiagnosticArray from ``(level, name, hardware_id, message, values)`` tuples.

    ``level`` is one of ``ok``, ``warn``, ``error``, ``stale``; values become KeyValue strings
    (floats with 6 significant digits), in the mapping's order.
    """
    out = DiagnosticArray()
    out.header.stamp = stamp
    for level, name, hardware_id, message, values in statuses:
        if level not in _LEVELS:
            raise ValueError(f"level: expected one of {sorted(_LEVELS)}, got {level!r}")
        out.status.append(DiagnosticStatus(
            level=_LEVELS[level], name=name, hardware_id=hardware_id, message=message,
            values=[KeyValue(key=str(k), value=_format_value(v)) for k, v in values.items()],
        ))
    return out
