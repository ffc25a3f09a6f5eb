"""Polar point image -> laser scan: nearest return per bearing, field of view, range interval, intensities.

Hand-built polar images against the grid restated here (rows ``linspace(0, 10.8, 256)`` m, columns
``linspace(-90, 90, 512)`` deg, column 0 on the right), not the package's geometry.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from radarsfd_core.errors import BevFormatError, ConfigError
from radarsfd_core.radar.config import default_radar_config
from radarsfd_core.radar.scan import ScanArray, first_kept_range_m, scan_from_polar

RANGES_M = np.linspace(0.0, 10.8, 256)
AZIMUTHS_DEG = np.linspace(-90.0, 90.0, 512)
#: 140 deg keeps the columns with |az| <= 70 deg: 57..454 (az(57) = -69.92 deg, az(56) = -70.27 deg)
FOV_COL_LO, FOV_COL_HI = 57, 454
RANGE_MIN_M = 0.25  # between rows 5 (0.212 m) and 6 (0.254 m)


def _image(*pixels: tuple[int, int]) -> np.ndarray:
    img = np.zeros((256, 512), dtype=np.uint8)
    for row, col in pixels:
        img[row, col] = 255
    return img


def _scan(img: np.ndarray, intensity: np.ndarray | None = None, fov: float = 140.0,
          range_min: float = RANGE_MIN_M, range_max: float = 10.8) -> ScanArray:
    if intensity is None:
        intensity = np.linspace(0.1, 0.9, np.count_nonzero(img)).astype(np.float32)
    return scan_from_polar(img, intensity, fov, range_min, range_max)


def _beam(col: int) -> int:
    """The scan index of polar column ``col`` at the default 140 deg."""
    return col - FOV_COL_LO


def test_a_bearing_reads_its_nearest_return_and_that_points_intensity():
    col = 300
    img = _image((200, col), (40, col), (120, col))  # three returns on one bearing
    # intensities in polar row-major order: row 40 first, then 120, then 200
    scan = _scan(img, np.array([0.7, 0.2, 0.3], dtype=np.float32))
    assert scan.ranges[_beam(col)] == np.float32(RANGES_M[40])
    assert scan.intensities[_beam(col)] == np.float32(0.7)
    assert scan.ranges.dtype == scan.intensities.dtype == np.float32


def test_pixels_nearer_than_range_min_are_not_returns():
    img = _image((3, 250), (10, 250), (5, 260))
    scan = _scan(img, np.array([0.9, 0.8, 0.5], dtype=np.float32))  # row-major: (3, 250), (5, 260), (10, 250)
    assert scan.ranges[_beam(250)] == np.float32(RANGES_M[10])  # row 3 (0.127 m) skipped for row 10
    assert scan.intensities[_beam(250)] == np.float32(0.5)
    assert np.isinf(scan.ranges[_beam(260)]) and scan.intensities[_beam(260)] == 0  # only a pixel below range_min
    assert scan.range_min == RANGE_MIN_M
    # a row exactly on range_min is a return
    on_edge = _scan(_image((6, 250)), range_min=float(RANGES_M[6]))
    assert on_edge.ranges[_beam(250)] == np.float32(RANGES_M[6])


def test_pixels_beyond_range_max_are_not_returns():
    img = _image((250, 100), (100, 101))
    scan = _scan(img, range_max=8.0)
    assert np.isinf(scan.ranges[_beam(100)])  # 10.59 m > 8 m
    assert scan.ranges[_beam(101)] == np.float32(RANGES_M[100])
    assert scan.range_max == 8.0
    assert _scan(_image((255, 100))).ranges[_beam(100)] == np.float32(10.8)  # the last row is in at 10.8 m


def test_the_angle_span_is_the_field_of_view_on_the_polar_grid():
    img = _image((50, 20), (60, FOV_COL_LO), (70, FOV_COL_HI), (80, 500))  # 20 and 500 lie outside +-70 deg
    scan = _scan(img)
    assert len(scan.ranges) == len(scan.intensities) == FOV_COL_HI - FOV_COL_LO + 1 == 398
    assert scan.angle_min == pytest.approx(np.deg2rad(AZIMUTHS_DEG[FOV_COL_LO]), abs=1e-12)
    assert scan.angle_max == pytest.approx(np.deg2rad(AZIMUTHS_DEG[FOV_COL_HI]), abs=1e-12)
    assert scan.angle_increment == pytest.approx(np.deg2rad(180.0 / 511), abs=1e-12)
    assert scan.angle_min + (len(scan.ranges) - 1) * scan.angle_increment == pytest.approx(scan.angle_max, abs=1e-9)
    # the first and last bearings are the edge columns; the columns outside are in no bearing
    assert scan.ranges[0] == np.float32(RANGES_M[60]) and scan.ranges[-1] == np.float32(RANGES_M[70])
    assert np.isfinite(scan.ranges).sum() == 2
    # the whole grid at 180 deg: every column, -90..90 deg
    full = _scan(img, fov=180.0)
    assert len(full.ranges) == 512
    assert full.angle_min == pytest.approx(-np.pi / 2) and full.angle_max == pytest.approx(np.pi / 2)
    assert full.ranges[20] == np.float32(RANGES_M[50]) and full.ranges[500] == np.float32(RANGES_M[80])
    # symmetric about 0 whatever the field of view
    for fov in (1.0, 60.0, 139.9, 140.0, 179.0):
        s = _scan(img, fov=fov)
        assert s.angle_min == pytest.approx(-s.angle_max, abs=1e-12)
        assert np.rad2deg(s.angle_max) <= fov / 2 + 1e-6 < np.rad2deg(s.angle_max + s.angle_increment)


def test_a_bearing_without_a_return_is_inf_with_intensity_zero():
    scan = _scan(_image((100, 300)))
    others = np.arange(len(scan.ranges)) != _beam(300)
    assert np.all(np.isposinf(scan.ranges[others])) and np.all(scan.intensities[others] == 0)
    empty = _scan(_image())
    assert np.all(np.isposinf(empty.ranges)) and np.all(empty.intensities == 0)


def test_intensities_follow_polar_row_major_order_across_columns():
    rng = np.random.default_rng(3)
    img = (rng.random((256, 512)) < 0.03).astype(np.uint8) * 255
    rows, cols = np.nonzero(img)  # polar row-major: the order of the points and their intensities
    intensity = rng.random(rows.size).astype(np.float32)
    scan = _scan(img, intensity)
    for col in range(FOV_COL_LO, FOV_COL_HI + 1):
        at = np.flatnonzero((cols == col) & (RANGES_M[rows] >= RANGE_MIN_M))
        if at.size:
            assert scan.ranges[_beam(col)] == np.float32(RANGES_M[rows[at[0]]]), col
            assert scan.intensities[_beam(col)] == intensity[at[0]], col
        else:
            assert np.isposinf(scan.ranges[_beam(col)]) and scan.intensities[_beam(col)] == 0, col


def test_any_nonzero_value_and_a_bool_image_are_points():
    img = _image((30, 200))
    img[30, 200] = 1
    assert _scan(img).ranges[_beam(200)] == np.float32(RANGES_M[30])
    assert _scan(img.astype(bool)).ranges[_beam(200)] == np.float32(RANGES_M[30])


@pytest.mark.parametrize("kwargs, error, words", [
    (dict(img=np.zeros((256, 64), np.uint8)), BevFormatError, "polar_uint8: expected shape (256, 512)"),
    (dict(img=np.zeros((256, 512), np.float32)), BevFormatError, "dtype float32"),
    (dict(intensity=np.zeros(3, np.float32)), BevFormatError, "one value per point pixel (2"),
    (dict(intensity=np.zeros((2, 1), np.float32)), BevFormatError, "got shape (2, 1)"),
    (dict(fov=0.0), ConfigError, "field_of_view_deg: expected a number in (0, 180], got 0.0"),
    (dict(fov=200.0), ConfigError, "field_of_view_deg: expected a number in (0, 180]"),
    (dict(fov=float("nan")), ConfigError, "field_of_view_deg: expected a finite number"),
    (dict(fov=0.2), ConfigError, "keeps no bearing"),
    (dict(range_min=5.0, range_max=5.0), ConfigError, "need range_min_m < range_max_m, got 5.0 >= 5.0"),
    (dict(range_min=6.0, range_max=5.0), ConfigError, "need range_min_m < range_max_m"),
    (dict(range_min=-0.1), ConfigError, "range_min_m: expected a range >= 0 m"),
    (dict(range_max=12.0), ConfigError, "range_max_m: the polar image reaches 10.8 m"),
    (dict(range_min=1.0, range_max=1.01), ConfigError, "holds no row"),  # rows 23, 24: 0.974, 1.016 m
])
def test_bad_inputs_raise_naming_the_problem(kwargs, error, words):
    args = dict(img=_image((10, 100), (20, 300)), intensity=np.array([0.5, 0.6], np.float32), fov=140.0,
                range_min=RANGE_MIN_M, range_max=10.8)
    args.update(kwargs)
    with pytest.raises(error) as info:
        scan_from_polar(args["img"], args["intensity"], args["fov"], args["range_min"], args["range_max"])
    assert words in str(info.value)


def test_first_kept_range_is_preprocessings_first_kept_bin():
    config = default_radar_config()
    # RadarHD's config bins on linspace(0, 21.59, 512): bin 6 of that axis
    assert config.range_axis_max_m == 21.59 and config.samples_per_chirp == 512
    assert first_kept_range_m(config) == pytest.approx(6 * 21.59 / 511, abs=1e-12)
    # without that axis, the physical bins k * range_resolution_m
    physical = dataclasses.replace(config, range_axis_max_m=None)
    assert first_kept_range_m(physical) == pytest.approx(6 * physical.range_resolution_m, abs=1e-12)
    # the default keeps the polar rows from 6 (0.254 m) on
    scan = scan_from_polar(_image((5, 200), (6, 201)), np.array([0.5, 0.6], np.float32), 140.0,
                           first_kept_range_m(config))
    assert np.isinf(scan.ranges[_beam(200)]) and scan.ranges[_beam(201)] == np.float32(RANGES_M[6])
