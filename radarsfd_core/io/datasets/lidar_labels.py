"""The lidar label image, made exactly as RadarHD makes its ``L_*.png``: the one home of that recipe.

Points already in the radar frame (x forward, y left, z up, metres) are cropped to what RadarHD
keeps - x > 0, ``|z| <= 0.3`` m, planar range ``<= 10.8`` m - and rasterised onto the 256 x 512
polar grid of :func:`radarsfd_core.radar.geometry.points_to_polar_image` (255 at returns, 0
elsewhere). RadarHD crops the height band in the lidar's own frame, around its scan plane; with a
lidar mounted apart from the radar (:func:`lidar_image_in_radar_frame`) the band stays the lidar's
and the kept points are then placed in the radar's frame and projected onto its plane, so a 2-D
scanner mounted half a metre above the radar still labels the walls the radar sees. The bag replay scores against it and ``radarsfd pairs-from-bag`` trains on it, so a
model is trained and scored on the same label.
"""

from __future__ import annotations

import numpy as np

from radarsfd_core.errors import BagError
from radarsfd_core.radar.geometry import LIDAR_AZ_BINS, N_RANGE, RANGE_MAX_M, points_to_polar_image

__all__ = ["LIDAR_Z_LIMIT_M", "crop_lidar_radarhd", "lidar_image_in_radar_frame", "lidar_polar_image"]

#: RadarHD keeps lidar points within this height of the sensor, metres
LIDAR_Z_LIMIT_M = 0.3


def crop_lidar_radarhd(points_xyz: np.ndarray) -> np.ndarray:
    """``(N, 3)`` lidar points -> the ``(M, 2)`` xy RadarHD keeps: x > 0, |z| <= 0.3 m, range <= 10.8 m."""
    pts = np.asarray(points_xyz, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] < 3:
        raise BagError(f"lidar points: expected an (N, 3) array, got shape {pts.shape}")
    keep = (pts[:, 0] > 0) & (np.abs(pts[:, 2]) <= LIDAR_Z_LIMIT_M) & (np.hypot(pts[:, 0], pts[:, 1]) <= RANGE_MAX_M)
    return pts[keep, :2]


def lidar_polar_image(points_xyz: np.ndarray) -> np.ndarray:
    """The lidar ground-truth polar image (uint8 256 x 512, 255 at returns) of one scan."""
    return points_to_polar_image(crop_lidar_radarhd(points_xyz), N_RANGE, LIDAR_AZ_BINS)


def lidar_image_in_radar_frame(points_lidar: np.ndarray, radar_from_lidar: np.ndarray) -> np.ndarray:
    """The label image of a scan in its lidar's frame, for a radar at ``radar_from_lidar`` (4 x 4, points
    lidar -> radar): RadarHD's height band in the lidar frame, then x > 0 and range in the radar's plane."""
    pts = np.asarray(points_lidar, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] < 3:
        raise BagError(f"lidar points: expected an (N, 3) array, got shape {pts.shape}")
    band = pts[np.abs(pts[:, 2]) <= LIDAR_Z_LIMIT_M, :3]
    in_radar = band @ np.asarray(radar_from_lidar, dtype=np.float64)[:3, :3].T + np.asarray(radar_from_lidar)[:3, 3]
    in_radar[:, 2] = 0.0  # projected onto the radar's plane
    return lidar_polar_image(in_radar)
