"""Geometry: polar <-> cartesian binning, points, occupancy."""

import numpy as np
import pytest

from radarsfd_core.radar import geometry as g
from radarsfd_core.errors import BevFormatError


def test_polar_axes_match_radarhd_grid():
    r, a = g.polar_axes(256, 64)
    assert r[0] == 0 and r[-1] == pytest.approx(10.8) and len(r) == 256
    assert np.rad2deg(a[0]) == pytest.approx(-90) and np.rad2deg(a[-1]) == pytest.approx(90)


def test_points_to_polar_uses_first_index_ge_binning():
    # a point exactly on a grid node lands on that node; slightly beyond it goes to the next
    r, a = g.polar_axes(256, 512)
    node = r[100]
    img = g.points_to_polar_image(np.array([[node, 0.0], [r[50] + 1e-6, 0.0]]))
    col0 = np.searchsorted(a, 0.0, side="left")
    assert img[100, col0] == 255
    assert img[51, col0] == 255 and img[50, col0] == 0


def test_left_point_has_positive_azimuth_column():
    img = g.points_to_polar_image(np.array([[3.0, 2.0]]))
    _, cols = np.nonzero(img)
    assert cols[0] > 256
    img = g.points_to_polar_image(np.array([[3.0, -2.0]]))
    assert np.nonzero(img)[1][0] < 256


def test_points_behind_or_beyond_range_are_dropped():
    img = g.points_to_polar_image(np.array([[-1.0, 0.5], [11.0, 0.0], [0.0, 12.0]]))
    assert img.sum() == 0


def test_polar_points_round_trip_within_a_cell():
    rng = np.random.default_rng(0)
    pts = np.stack([rng.uniform(0.5, 10, 200), rng.uniform(-5, 5, 200)], 1)
    pts = pts[np.hypot(*pts.T) < 10.7]
    img = g.points_to_polar_image(pts)
    back = g.polar_image_to_points(img, threshold=0)
    from scipy.spatial import cKDTree

    d, _ = cKDTree(back).query(pts)
    # one range bin is 4.2 cm; one azimuth bin at 10.8 m is 6.6 cm
    assert d.max() < 0.08


def test_polar_to_cartesian_zero_pixels_do_not_erase_returns():
    img = np.zeros((256, 64), np.uint8)
    img[0, :] = 200  # range 0: all columns map to the origin cell
    img[0, 10] = 0
    cart = g.polar_to_cartesian_image(img)
    assert cart[0].max() == 200
    pts = g.cartesian_image_to_points(cart)
    assert len(pts) >= 1 and np.allclose(pts[:, 0], 0)


def test_polar_image_validation():
    with pytest.raises(BevFormatError, match="expected a \\(256, W\\)"):
        g.polar_to_cartesian_image(np.zeros((10, 10), np.uint8))
    bad = np.zeros((256, 64), np.float32)
    bad[3, 3] = np.nan
    with pytest.raises(BevFormatError, match="NaN"):
        g.check_polar_image(bad)
    with pytest.raises(BevFormatError, match="NaN"):
        g.points_to_polar_image(np.array([[np.nan, 1.0]]))


def test_occupancy_marks_target_cell_and_unknown_outside_fov():
    prob = np.zeros((256, 512), np.float32)
    pts = np.array([[4.0, 1.0]])
    prob[g.points_to_polar_image(pts) > 0] = 0.9
    grid = g.occupancy_from_polar(prob, resolution_m=0.1, extent_m=10.8, field_of_view_deg=140)
    data = grid.data
    assert data.dtype == np.int8 and data.shape == (216, 108)
    col = int((4.0 - grid.origin_xy[0]) / 0.1)
    row = int((1.0 - grid.origin_xy[1]) / 0.1)
    assert data[row - 1 : row + 2, col - 1 : col + 2].max() == 90
    # directly to the side (az = 90 deg) is outside a 140 deg field of view
    side_row = int((5.0 - grid.origin_xy[1]) / 0.1)
    assert data[side_row, 0] == -1
    # far corner is beyond 10.8 m range
    assert data[-1, -1] == -1
    # free space in view is 0
    assert data[108, 20] == 0
    with pytest.raises(BevFormatError, match=r"\[0, 1\]"):
        g.occupancy_from_polar(prob * 2)
