"""2-D lidar ground truth: the horizontal ring of an Ouster OS0-64, ray cast against the scene.

Defaults: the forward 180 deg at 0.35 deg steps (the OS0's 1024-column horizontal
resolution; 515 rays), Gaussian range noise of 1.5 cm, returns lost at grazing incidence
(probability rising linearly from 0 at 75 deg to 1 at 88 deg) and on see-through
materials (``Material.lidar_dropout``), cropped to 10.8 m like the RadarHD labels.
Points are ``(x, y, z)`` float32 in the lidar frame (x forward, y left, z up; the ring is
the z = 0 plane), intensity = material reflectivity x cos(incidence) x 100.

:func:`scan_to_polar_image` rasterises a scan with the evaluation's own
:func:`radarsfd_core.radar.geometry.points_to_polar_image` (RadarHD binning).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from radarsfd_core.errors import SimulationError
from radarsfd_core.radar.geometry import LIDAR_AZ_BINS, N_RANGE, RANGE_MAX_M, points_to_polar_image
from radarsfd_core.sim.raycast import cast_rays
from radarsfd_core.sim.scenes import MATERIALS, Scene

__all__ = ["LidarParams", "LidarScan", "lidar_angles", "scan_to_polar_image", "simulate_scan"]

_REFLECT = np.array([m.lidar_reflectivity for m in MATERIALS])
_DROPOUT = np.array([m.lidar_dropout for m in MATERIALS])


class LidarParams(NamedTuple):
    """Scan pattern and error model."""

    fov_deg: float = 180.0
    resolution_deg: float = 0.35
    range_noise_m: float = 0.015
    max_range_m: float = RANGE_MAX_M
    grazing_start_deg: float = 75.0
    grazing_full_deg: float = 88.0


class LidarScan(NamedTuple):
    """One scan in the lidar frame."""

    points: np.ndarray  # float32 [point, xyz]
    intensity: np.ndarray  # float32 [point]


def lidar_angles(params: LidarParams = LidarParams()) -> np.ndarray:
    """Beam azimuths (rad) in the lidar frame, -fov/2 .. +fov/2 inclusive where it divides."""
    if not (0 < params.fov_deg <= 360 and params.resolution_deg > 0):
        raise SimulationError(f"lidar params: need 0 < fov_deg <= 360 and resolution_deg > 0, got {params}")
    n = int(np.floor(params.fov_deg / params.resolution_deg + 1e-9)) + 1
    return np.deg2rad(-params.fov_deg / 2 + params.resolution_deg * np.arange(n))


def simulate_scan(
    scene: Scene,
    lidar_xy,
    lidar_yaw: float,
    rng: np.random.Generator | None = None,
    params: LidarParams = LidarParams(),
) -> LidarScan:
    """Ray cast one scan from ``lidar_xy`` (world, m) facing ``lidar_yaw`` (rad).

    ``rng`` drives noise and dropouts; ``None`` gives the exact noiseless, dropout-free scan.
    """
    ang = lidar_angles(params)
    world = ang + float(lidar_yaw)
    dirs = np.stack([np.cos(world), np.sin(world)], axis=1)
    hits = cast_rays(scene, np.asarray(lidar_xy, float), dirs, max_range=params.max_range_m + 0.1)
    r = hits.distance.copy()
    keep = np.isfinite(r)
    cos_inc = np.abs(np.sum(hits.normal * dirs, axis=1))
    mat = np.where(hits.material >= 0, hits.material, 0)
    if rng is not None:
        r = r + rng.normal(0.0, params.range_noise_m, r.shape)
        inc = np.rad2deg(np.arccos(np.clip(cos_inc, 0, 1)))
        p_drop = np.clip((inc - params.grazing_start_deg) / (params.grazing_full_deg - params.grazing_start_deg), 0, 1)
        p_drop = 1 - (1 - p_drop) * (1 - _DROPOUT[mat])
        keep &= rng.random(r.shape) >= p_drop
    keep &= (r > 0) & (r <= params.max_range_m)
    pts = np.zeros((int(keep.sum()), 3), dtype=np.float32)
    pts[:, 0] = r[keep] * np.cos(ang[keep])
    pts[:, 1] = r[keep] * np.sin(ang[keep])
    intensity = (_REFLECT[mat[keep]] * cos_inc[keep] * 100.0).astype(np.float32)
    return LidarScan(points=pts, intensity=intensity)


def scan_to_polar_image(points: np.ndarray, n_range: int = N_RANGE, n_az: int = LIDAR_AZ_BINS) -> np.ndarray:
    """uint8 ``(256, 512)`` lidar label image of a scan (x, y of the points; RadarHD binning)."""
    pts = np.asarray(points)
    return points_to_polar_image(pts[:, :2], n_range=n_range, n_az=n_az)
