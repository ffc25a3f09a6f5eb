"""rclpy messages of the densify node from numpy arrays, and back, in one module.

The byte layouts (and every check of them) live in :mod:`radarsfd_core.io.messages`, shared with
the bag writer and reader; this module only copies those payloads into and out of rclpy message
classes. Every bad input raises a ``ValueError`` subclass (``AdcFormatError``, ``BevFormatError``,
``MessageFormatError``) naming the field and the bad value. Axis order:

- ADC cube: complex64 ``(chirp, rx, sample)``, carried by a 16SC2 ``sensor_msgs/Image``.
- Polar BEV images: ``(range, azimuth)`` = Image ``(height, width)``; ``mono8`` 0..255, ``32FC1`` 0..1.
- Point clouds: ``(N, 3)`` xyz and ``(N,)`` intensity; x, y, z, intensity float32, 16-byte points.
- Occupancy grids: ``OccupancyGridArray.data`` int8 ``[row = y, col = x]``, row-major as
  ``nav_msgs/OccupancyGrid.data``.
- Laser scans: ``ScanArray`` (radians, metres; float32 ranges, +inf = no return) as ``sensor_msgs/LaserScan``.
"""

from __future__ import annotations

import array
from typing import Any, Iterable, Mapping

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from nav_msgs.msg import OccupancyGrid
from sensor_msgs.msg import Image, LaserScan, PointCloud2, PointField
from std_msgs.msg import Header

from radarsfd_core.io.messages import (
    ImagePayload,
    adc_image_payload,
    bev_from_image_msg,
    bev_image_payload,
    cube_from_adc_image_msg,
    laser_scan_payload,
    occupancy_grid_payload,
    xyzi_cloud_payload,
)
from radarsfd_core.radar.bev_input import RADAR_BEV_SHAPE
from radarsfd_core.radar.config import RadarConfig
from radarsfd_core.radar.geometry import OccupancyGridArray
from radarsfd_core.radar.scan import ScanArray

__all__ = [
    "bev_from_image",
    "cube_from_image",
    "diagnostic_array",
    "image_from_bev",
    "image_from_cube",
    "laser_scan_from_array",
    "occupancy_grid_from_array",
    "pointcloud2_from_points",
]


def _header(header: Header | None, frame_id: str | None = None) -> Header:
    """A copy of ``header`` (stamp and frame), with ``frame_id`` replacing the frame when given."""
    out = Header()
    if header is not None:
        out.stamp = Time(sec=header.stamp.sec, nanosec=header.stamp.nanosec)
        out.frame_id = header.frame_id
    if frame_id:
        out.frame_id = frame_id
    return out


def _image(payload: ImagePayload, header: Header | None, frame_id: str | None) -> Image:
    msg = Image(header=_header(header, frame_id), height=payload.height, width=payload.width,
                encoding=payload.encoding, is_bigendian=payload.is_bigendian, step=payload.step)
    msg.data = payload.data  # bytes assign fast (an ndarray goes element by element)
    return msg


# -- images -----------------------------------------------------------------------------------
def cube_from_image(msg: Image, config: RadarConfig) -> np.ndarray:
    """16SC2 ``Image`` -> complex64 cube ``(chirp, rx, sample)``; AdcFormatError on mismatch."""
    return cube_from_adc_image_msg(msg, config)


def image_from_cube(cube: np.ndarray, header: Header | None = None, frame_id: str | None = None) -> Image:
    """complex cube ``(chirp, rx, sample)`` with int16-valued parts -> 16SC2 ``Image``."""
    return _image(adc_image_payload(cube), header, frame_id)


def bev_from_image(msg: Image, shape: tuple[int, int] = RADAR_BEV_SHAPE) -> np.ndarray:
    """``mono8`` / ``32FC1`` Image -> polar BEV: uint8 0..255 or float32 0..1; BevFormatError when malformed."""
    return bev_from_image_msg(msg, shape)


def image_from_bev(bev: np.ndarray, header: Header | None = None, frame_id: str | None = None) -> Image:
    """Polar BEV ``(range, azimuth)`` -> Image: uint8 as ``mono8``, float (0..1) as ``32FC1``."""
    return _image(bev_image_payload(bev), header, frame_id)


# -- point clouds -----------------------------------------------------------------------------
def pointcloud2_from_points(
    points: np.ndarray, intensity: np.ndarray | None = None, header: Header | None = None, frame_id: str | None = None
) -> PointCloud2:
    """``(N, 3)`` xyz metres and ``(N,)`` intensity -> unorganised PointCloud2 (x y z intensity float32)."""
    payload = xyzi_cloud_payload(points, intensity)
    msg = PointCloud2(
        header=_header(header, frame_id), height=payload.height, width=payload.width,
        fields=[PointField(**f._asdict()) for f in payload.fields], is_bigendian=payload.is_bigendian,
        point_step=payload.point_step, row_step=payload.row_step, is_dense=payload.is_dense,
    )
    msg.data = payload.data
    return msg


# -- occupancy --------------------------------------------------------------------------------
def occupancy_grid_from_array(grid: OccupancyGridArray, header: Header | None = None,
                              frame_id: str | None = None) -> OccupancyGrid:
    """``OccupancyGridArray`` (int8 ``[row = y, col = x]``, -1 / 0..100) -> ``nav_msgs/OccupancyGrid``."""
    payload = occupancy_grid_payload(grid)
    msg = OccupancyGrid(header=_header(header, frame_id))
    msg.info.map_load_time = msg.header.stamp
    msg.info.resolution = payload.resolution
    msg.info.height, msg.info.width = payload.height, payload.width
    msg.info.origin.position.x = payload.origin_x
    msg.info.origin.position.y = payload.origin_y
    msg.info.origin.orientation.w = 1.0
    msg.data = array.array("b", payload.data)
    return msg


# -- laser scans ------------------------------------------------------------------------------
def laser_scan_from_array(scan: ScanArray, header: Header | None = None, scan_time_s: float = 0.0,
                          frame_id: str | None = None) -> LaserScan:
    """``ScanArray`` -> ``sensor_msgs/LaserScan``; MessageFormatError when its arrays do not fit its angles.

    ``scan_time_s``: seconds between scans (the radar's frame period). ``time_increment`` is 0: a
    radar frame measures every bearing at once, nothing to de-skew (:func:`laser_scan_payload`).
    """
    payload = laser_scan_payload(scan, scan_time_s)
    msg = LaserScan(header=_header(header, frame_id), angle_min=payload.angle_min, angle_max=payload.angle_max,
                    angle_increment=payload.angle_increment, time_increment=payload.time_increment,
                    scan_time=payload.scan_time, range_min=payload.range_min, range_max=payload.range_max)
    msg.ranges = array.array("f", payload.ranges.tobytes())  # bytes copy fast (an ndarray goes element by element)
    msg.intensities = array.array("f", payload.intensities.tobytes())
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
