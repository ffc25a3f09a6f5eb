"""The lidar label image, made exactly as RadarHD makes its ``L_*.png``: the one home of that recipe.

Points already in the radar frame (x forward, y left, z up, metres) are cropped to what RadarHD
keeps - x > 0, ``|z| <= 0.3`` m, planar range ``<= 10.8`` m - and rasterised onto the 256 x 512
polar grid of :func:`radarsfd_core.radar.geometry.points_to_polar_image` (255 at returns, 0
elsewhere). The bag replay scores against it and ``radarsfd pairs-from-bag`` trains on it, so a
model is trained and scored on the same label.
"""

from __future__ import annotations

import numpy as np

from radarsfd_core.errors import BagError
from radarsfd_core.radar.geometry import LIDAR_AZ_BINS, N_RANGE, RANGE_MAX_M, points_to_polar_image

__all__ = ["LIDAR_Z_LIMIT_M", "crop_lidar_radarhd", "lidar_polar_image"]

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
