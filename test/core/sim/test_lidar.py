"""Lidar ray casting: geometry to 1 cm, 0.35 deg beams, grazing dropouts, label image."""

import numpy as np

from radarsfd_core.radar.geometry import RANGE_MAX_M
from radarsfd_core.sim.lidar import LidarParams, lidar_angles, scan_to_polar_image, simulate_scan
from radarsfd_core.sim.scenes import room_scene


def _wall_distance(points_xy, origin, width, depth):
    """Distance of world points to the nearest wall of room_scene(width, depth)."""
    p = points_xy + origin
    h = width / 2
    return np.min(np.abs(np.stack([p[:, 0], depth - p[:, 0], p[:, 1] + h, h - p[:, 1]])), axis=0)


def test_beams_cover_forward_half_at_ouster_resolution():
    a = np.rad2deg(lidar_angles())
    assert a[0] == -90 and np.allclose(np.diff(a), 0.35) and a[-1] <= 90 and len(a) == 515


def test_room_scan_matches_geometry_to_1cm():
    origin = np.array([1.0, 0.5])
    scene = room_scene(width=6.0, depth=4.0)
    exact = simulate_scan(scene, origin, 0.0, rng=None)
    assert exact.points.dtype == np.float32 and exact.points.shape[1] == 3
    assert np.all(exact.points[:, 2] == 0)
    assert _wall_distance(exact.points[:, :2].astype(float), origin, 6.0, 4.0).max() < 1e-5
    noisy = simulate_scan(scene, origin, 0.0, rng=np.random.default_rng(0))
    err = _wall_distance(noisy.points[:, :2].astype(float), origin, 6.0, 4.0)
    assert np.median(err) < 0.01 and err.max() < 0.08
    # the far wall straight ahead at x = 4 is 3 m away
    ahead = exact.points[np.abs(exact.points[:, 1]) < 0.01]
    assert np.allclose(ahead[:, 0], 3.0, atol=1e-5)


def test_grazing_returns_drop_out_and_range_is_cropped():
    scene = room_scene(width=2.0, depth=30.0)  # a long corridor: side walls seen at grazing incidence
    exact = simulate_scan(scene, (0.5, 0.0), 0.0, rng=None)
    noisy = simulate_scan(scene, (0.5, 0.0), 0.0, rng=np.random.default_rng(1))
    assert np.linalg.norm(exact.points[:, :2], axis=1).max() <= RANGE_MAX_M
    def n_grazing(points):  # side-wall returns seen at more than 80 deg incidence (|az| < 10 deg)
        az = np.abs(np.rad2deg(np.arctan2(points[:, 1], points[:, 0])))
        return int(np.sum(az < 10))

    def n_steep(points):  # incidence below 60 deg: never dropped
        az = np.abs(np.rad2deg(np.arctan2(points[:, 1], points[:, 0])))
        return int(np.sum(az > 30))

    assert n_grazing(noisy.points) < 0.7 * n_grazing(exact.points)
    assert n_steep(noisy.points) == n_steep(exact.points)

def test_scan_converts_to_radarhd_label_image():
    scan = simulate_scan(room_scene(6.0, 4.0), (1.0, 0.0), 0.0, rng=None)
    img = scan_to_polar_image(scan.points)
    assert img.shape == (256, 512) and img.dtype == np.uint8
    rows, cols = np.nonzero(img)
    assert len(rows) > 300
    # the wall ahead (3 m) at column ~256, left wall (y = +3) at columns > 256
    assert img[np.searchsorted(np.linspace(0, 10.8, 256), 3.0), 256] == 255 or img[:, 255:258].any()
    # the side walls (y = +-3 m in the sensor frame, exact ray casting) are seen from 90 deg to the
    # corners at 45 deg, as many returns on each, left wall left of the image centre (columns > 256)
    left = scan.points[np.abs(scan.points[:, 1] - 3.0) < 1e-4]
    right = scan.points[np.abs(scan.points[:, 1] + 3.0) < 1e-4]
    assert len(left) > 100 and len(left) == len(right)
    for wall in (left, right):  # the whole visible stretch x = 0 .. 3 m, nothing beyond the front corner
        assert wall[:, 0].min() < 0.1 and wall[:, 0].max() > 2.9 and np.all(wall[:, 0] <= 3.0 + 1e-4)
    assert np.nonzero(scan_to_polar_image(left))[1].min() > 256
    assert np.nonzero(scan_to_polar_image(right))[1].max() < 256


def test_custom_params():
    scan = simulate_scan(room_scene(), (1.0, 0.0), 0.0, params=LidarParams(fov_deg=90.0, resolution_deg=1.0))
    assert len(scan.points) == 91
