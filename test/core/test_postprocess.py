"""The table-driven post-processing equals the straightforward implementation it replaced.

``_reference`` below is the per-frame code FrameProcessor ran before the precomputed lookups
(threshold, np.nonzero + cos/sin points, full-image probability map, np.maximum.reduceat over
the polar nodes of each occupancy cell); every output must match it bit for bit.

The reference is independent of the code it checks: its polar axes and its occupied level are its
own numbers, written down from the documented conventions (RadarHD's polar BEV, the geometry
module docstring and the radar's 140 deg field of view), not imported from ``geometry`` or
``postprocess``. Importing them would let one wrong table -- say a mirrored azimuth -- pass on
both sides of every comparison.
"""

from __future__ import annotations

from functools import lru_cache
from typing import NamedTuple

import numpy as np
import pytest

from radarsfd_core.errors import BevFormatError
from radarsfd_core.frame_processing import FrameProcessor
from radarsfd_core.io.datasets.radarhd import list_pairs, load_png
from radarsfd_core.model.pipelines.testing import make_tiny_pipeline
from radarsfd_core.postprocess import _positive_pixels, postprocess
from radarsfd_core.radar.geometry import (
    occupancy_cell_max,
    occupancy_cell_max_positive,
    occupancy_from_polar,
    occupancy_lookup,
    point_threshold_rows,
    polar_uint8,
)
from radarsfd_core.radar.preprocess import AZIMUTH_LIMIT_DEG

# ---------------------------------------------------------------- the reference's own numbers
#: polar BEV rows are range ``linspace(0, 10.8, 256)`` m (RadarHD's images, the radar's 10.8 m)
REF_RANGE_MAX_M = 10.8
#: polar BEV columns are azimuth ``linspace(-90, 90, W)`` deg: column 0 is -90 deg, the right-hand
#: side (y < 0) in REP-103 (x forward, y left); the last column is +90 deg (y > 0)
REF_AZ_FIRST_DEG, REF_AZ_LAST_DEG = -90.0, 90.0
#: a point pixel's cell reads at least 51 %: occupied under the ``> 50`` convention of nav2's maps
REF_OCCUPIED_MIN = 0.51
#: the radar keeps |azimuth| <= 70 deg (RadarHD's preprocessing): a 140 deg field of view
REF_FOV_DEG = 140.0

GRIDS = [(0.05, REF_RANGE_MAX_M, 180.0), (0.05, REF_RANGE_MAX_M, REF_FOV_DEG), (0.1, 5.0, 90.0), (0.02, 3.0, 140.0)]


def _ref_axes(n_range: int, n_az: int) -> tuple[np.ndarray, np.ndarray]:
    """The reference's own range (m) and azimuth (rad) of each polar row / column."""
    return (np.linspace(0.0, REF_RANGE_MAX_M, n_range),
            np.deg2rad(np.linspace(REF_AZ_FIRST_DEG, REF_AZ_LAST_DEG, n_az)))


# ---------------------------------------------------------------- reference (the replaced code)
class _RefLookup(NamedTuple):
    shape: tuple[int, int]
    origin_xy: tuple[float, float]
    inside: np.ndarray
    cell_ri: np.ndarray
    cell_ai: np.ndarray
    node_flat: np.ndarray
    cells: np.ndarray
    starts: np.ndarray


@lru_cache(maxsize=8)
def _ref_lookup(n_range: int, n_az: int, resolution_m: float, extent_m: float, fov_deg: float) -> _RefLookup:
    n_x = int(np.ceil(extent_m / resolution_m))
    n_y = 2 * n_x
    origin = (0.0, -n_x * resolution_m)
    cx = origin[0] + (np.arange(n_x) + 0.5) * resolution_m
    cy = origin[1] + (np.arange(n_y) + 0.5) * resolution_m
    gx, gy = np.meshgrid(cx, cy)
    r = np.hypot(gx, gy)
    az = np.arctan2(gy, gx)
    inside = (r <= min(extent_m, REF_RANGE_MAX_M)) & (np.abs(az) <= np.deg2rad(fov_deg) / 2)
    ranges, azimuths = _ref_axes(n_range, n_az)
    cell_ri = np.clip(np.searchsorted(ranges, r, side="left"), 0, n_range - 1)
    cell_ai = np.clip(np.searchsorted(azimuths, az, side="left"), 0, n_az - 1)
    rr, aa = np.meshgrid(ranges, azimuths, indexing="ij")
    col = np.floor((rr * np.cos(aa) - origin[0]) / resolution_m).astype(np.int64).ravel()
    row = np.floor((rr * np.sin(aa) - origin[1]) / resolution_m).astype(np.int64).ravel()
    ok = np.flatnonzero((col >= 0) & (col < n_x) & (row >= 0) & (row < n_y))
    node_cell = row[ok] * n_x + col[ok]
    order = np.argsort(node_cell, kind="stable")
    cells, starts = np.unique(node_cell[order], return_index=True)
    return _RefLookup((n_y, n_x), origin, inside, cell_ri, cell_ai, ok[order], cells, starts)


def _ref_occupancy(prob: np.ndarray, resolution_m: float, extent_m: float, fov_deg: float):
    lookup = _ref_lookup(prob.shape[0], prob.shape[1], resolution_m, extent_m, fov_deg)
    cell = prob[lookup.cell_ri, lookup.cell_ai]
    node_max = np.zeros(lookup.shape, dtype=np.float32)
    node_max.ravel()[lookup.cells] = np.maximum.reduceat(prob.ravel()[lookup.node_flat], lookup.starts)
    cell = np.maximum(cell, node_max)
    return np.where(lookup.inside, np.rint(cell * 100.0), -1).astype(np.int8), lookup.origin_xy


def confidence_from_ensemble(bev: np.ndarray, spread: np.ndarray) -> np.ndarray:
    conf = np.asarray(bev, dtype=np.float32) * (1.0 - np.asarray(spread, dtype=np.float32) / 0.5)
    return np.clip(conf, 0.0, 1.0).astype(np.float32, copy=False)


def occupancy_probability(bev: np.ndarray, threshold: float) -> np.ndarray:
    bev = np.asarray(bev, dtype=np.float32)
    above = bev > threshold
    low = 0.5 * bev / threshold if threshold > 0 else np.zeros_like(bev)
    high = np.maximum(0.5 + 0.5 * (bev - threshold) / (1.0 - threshold), REF_OCCUPIED_MIN)
    return np.clip(np.where(above, high, low), 0.0, 1.0).astype(np.float32)


def _reference(bev: np.ndarray, spread: np.ndarray, thr: float, resolution_m: float, extent_m: float, fov_deg: float):
    ranges, azimuths = _ref_axes(256, 512)
    mask = bev > thr
    polar = np.where(mask, 255, 0).astype(np.uint8)
    ri, ai = np.nonzero(mask)
    r, a = ranges[ri], azimuths[ai]
    points = np.zeros((len(ri), 3), dtype=np.float32)
    points[:, 0] = r * np.cos(a)
    points[:, 1] = r * np.sin(a)
    intensity = confidence_from_ensemble(bev[ri, ai], spread[ri, ai])
    occ, origin = _ref_occupancy(occupancy_probability(bev, thr), resolution_m, extent_m, fov_deg)
    return polar, points, intensity, occ, origin


def test_the_reference_axes_are_the_documented_corners():
    """The conventions the reference encodes, as single pixels through the code under test: the far
    row's first column lies on the right (y = -10.8 m), its last on the left (+10.8 m), and a point
    pixel's cell is occupied (> 50) even just above the threshold."""
    bev = np.zeros((256, 512), np.float32)
    bev[255, 0] = bev[255, 511] = bev[128, 256] = 0.41
    out = postprocess(bev, np.zeros_like(bev), 0.4, 0.05, REF_RANGE_MAX_M, 180.0)
    az_256 = np.deg2rad(-90.0 + 180.0 * 256 / 511)  # just left of straight ahead
    expected = [[10.8 / 255 * 128 * np.cos(az_256), 10.8 / 255 * 128 * np.sin(az_256), 0.0],  # polar row-major order
                [0.0, -10.8, 0.0], [0.0, 10.8, 0.0]]
    np.testing.assert_allclose(out.points, expected, atol=1e-5)
    assert out.points[0, 1] > 0  # column 256 is +0.18 deg: left of the x axis
    assert (out.occupancy.data == 51).sum() >= 3 and out.occupancy.data.max() == 51


def _assert_identical(bev: np.ndarray, spread: np.ndarray, thr: float, grid: tuple[float, float, float]) -> None:
    bev, spread = bev.astype(np.float32), spread.astype(np.float32)
    polar, points, intensity, occ, origin = _reference(bev, spread, thr, *grid)
    out = postprocess(bev, spread, thr, *grid)
    np.testing.assert_array_equal(out.polar_uint8, polar)
    assert out.polar_uint8.dtype == np.uint8
    np.testing.assert_array_equal(out.points, points)
    assert out.points.dtype == np.float32 and out.points.shape == points.shape
    np.testing.assert_array_equal(out.intensity, intensity)
    np.testing.assert_array_equal(out.occupancy.data, occ)
    assert out.occupancy.data.dtype == np.int8
    assert out.occupancy.origin_xy == origin and out.occupancy.resolution_m == grid[0]


# ---------------------------------------------------------------- inputs
@pytest.fixture(scope="module")
def real_bevs(radarhd_root):
    """Float BEVs with real structure: RadarHD validation lidar frames, blurred to a continuum of values,
    and the frame's upsampled radar image as a stand-in spread."""
    from scipy.ndimage import gaussian_filter

    pairs = list_pairs(radarhd_root, "train", trajs=[119, 133], every=200)[:4]
    out = []
    for p in pairs:
        lidar = load_png(p.lidar_path, (256, 512)).astype(np.float32) / 255.0
        radar = load_png(p.radar_path, (256, 64)).astype(np.float32) / 255.0
        bev = np.clip(gaussian_filter(lidar, 1.0) * 4.0, 0.0, 1.0)
        spread = np.repeat(radar, 8, axis=1) * 0.5
        out.append((bev, spread))
    return out


def test_identical_on_real_radarhd_frames(real_bevs):
    for bev, spread in real_bevs:
        for thr in (0.05, 0.3, 0.6):
            assert (bev > thr).any()
            for grid in GRIDS:
                _assert_identical(bev, spread, thr, grid)


def test_identical_on_a_k4_ensemble_of_a_model():
    pipe = make_tiny_pipeline(0)
    radar = np.random.default_rng(3).integers(0, 256, (256, 64)).astype(np.uint8)
    out = pipe(radar, samples=4, seed=7)
    assert out.spread.max() > 0
    thr = float(np.quantile(out.bev, 0.9))  # a tenth of the pixels become points
    for grid in GRIDS:
        _assert_identical(out.bev, out.spread, thr, grid)


@pytest.mark.parametrize("case", ["empty", "ones", "ties", "uniform", "zero_threshold"])
def test_identical_on_edge_cases(case):
    rng = np.random.default_rng(0)
    thr = 0.4
    if case == "empty":
        bev = np.zeros((256, 512))
    elif case == "ones":
        bev = np.ones((256, 512))
    elif case == "ties":  # many pixels exactly at the threshold and just around it
        bev = rng.choice(np.array([0.0, np.nextafter(np.float32(thr), 0), thr, np.nextafter(np.float32(thr), 1), 1.0]),
                         size=(256, 512))
    elif case == "uniform":
        bev = rng.random((256, 512))
    else:
        bev, thr = rng.random((256, 512)) * (rng.random((256, 512)) > 0.5), 0.0
    spread = rng.random((256, 512)) * 0.5
    for grid in GRIDS:
        _assert_identical(bev, spread, thr, grid)


@pytest.mark.parametrize("positive_fraction", [0.0, 0.02, 0.2, 0.3])
@pytest.mark.parametrize("thr", [-0.05, 0.0, 0.3])
def test_sparse_and_dense_forms_equal_the_reference(positive_fraction, thr):
    """BEVs mostly exact zeros (the shipped model's are ~96 %) take the positive-pixel form, others
    the dense one; both sides of the switch, a negative background and every threshold sign agree."""
    rng = np.random.default_rng(int(positive_fraction * 100))
    bev = np.where(rng.random((256, 512)) < positive_fraction, rng.random((256, 512)), 0.0).astype(np.float32)
    bev[rng.random((256, 512)) < 0.01] = -0.2  # clamp-free outputs can go below 0
    spread = (rng.random((256, 512)) * 0.5).astype(np.float32)
    sparse = _positive_pixels(bev.reshape(-1)) is not None
    assert sparse == (positive_fraction < 0.25)
    for grid in GRIDS:
        _assert_identical(bev, spread, thr, grid)


def test_positive_cell_max_is_the_cell_max_clipped_at_zero():
    rng = np.random.default_rng(5)
    values = np.where(rng.random(256 * 512) < 0.1, rng.random(256 * 512) - 0.3, 0.0).astype(np.float32)
    positive = np.flatnonzero(values > 0)
    for grid in GRIDS:
        lookup = occupancy_lookup(256, 512, *grid)
        np.testing.assert_array_equal(occupancy_cell_max_positive(values, positive, lookup),
                                      np.maximum(occupancy_cell_max(values, lookup), 0.0))
    with pytest.raises(BevFormatError, match="pixels"):
        occupancy_cell_max(values[:1000], lookup)
    with pytest.raises(BevFormatError, match="pixels"):
        occupancy_cell_max_positive(values[:1000], positive[:10], lookup)


def test_frame_processor_publishes_the_postprocess_outputs():
    fp = FrameProcessor(make_tiny_pipeline(0), point_threshold=0.1, samples=2)
    r = fp.densify_bev(np.random.default_rng(1).integers(0, 256, (256, 64)).astype(np.uint8))
    s = r.settings
    polar, points, intensity, occ, origin = _reference(
        r.bev, r.spread, s.point_threshold, s.occupancy_resolution_m, s.occupancy_extent_m, s.field_of_view_deg)
    np.testing.assert_array_equal(r.polar_uint8, polar)
    np.testing.assert_array_equal(r.points, points)
    np.testing.assert_array_equal(r.intensity, intensity)
    np.testing.assert_array_equal(r.occupancy.data, occ)


def test_public_occupancy_from_polar_matches_the_reference():
    prob = np.random.default_rng(2).random((256, 512)).astype(np.float32)
    for grid in GRIDS:
        occ, origin = _ref_occupancy(prob, *grid)
        got = occupancy_from_polar(prob, *grid)
        np.testing.assert_array_equal(got.data, occ)
        assert got.origin_xy == origin


def test_polar_uint8_is_255_strictly_above_the_threshold():
    bev = np.array([[0.0, 0.5, 0.50001, 1.0]], np.float32)
    np.testing.assert_array_equal(polar_uint8(bev, 0.5), [[0, 0, 255, 255]])
    assert polar_uint8(np.zeros((2, 256, 512), np.float32), 0.1).shape == (2, 256, 512)  # batches too


def test_non_finite_model_output_is_a_bev_format_error():
    bev = np.zeros((256, 512), np.float32)
    bev[5, 5] = np.nan
    with pytest.raises(BevFormatError, match="NaN"):
        postprocess(bev, np.zeros_like(bev), 0.1, *GRIDS[0])
    with pytest.raises(BevFormatError, match="shape"):
        postprocess(np.zeros((256, 64), np.float32), np.zeros((256, 64), np.float32), 0.1, *GRIDS[0])


# ---------------------------------------------------------------- field of view default
def test_occupancy_defaults_to_what_the_radar_sees():
    """Preprocessing keeps |az| <= 70 deg: cells beyond are unknown (-1), not free, by default."""
    fp = FrameProcessor(make_tiny_pipeline(0), point_threshold=0.1)
    assert fp.settings.field_of_view_deg == 2 * AZIMUTH_LIMIT_DEG
    occ = fp.densify_bev(np.zeros((256, 64), np.uint8)).occupancy
    res, (ox, oy) = occ.resolution_m, occ.origin_xy
    rows, cols = np.indices(occ.data.shape)
    az = np.degrees(np.arctan2(oy + (rows + 0.5) * res, ox + (cols + 0.5) * res))
    rng = np.hypot(oy + (rows + 0.5) * res, ox + (cols + 0.5) * res)
    near = rng < 9.0
    assert (occ.data[near & (np.abs(az) > AZIMUTH_LIMIT_DEG + 1)] == -1).all()
    assert (occ.data[near & (np.abs(az) < AZIMUTH_LIMIT_DEG - 1)] >= 0).all()
    default = occupancy_from_polar(np.zeros((256, 512), np.float32))
    np.testing.assert_array_equal(default.data, occupancy_from_polar(
        np.zeros((256, 512), np.float32), field_of_view_deg=2 * AZIMUTH_LIMIT_DEG).data)


# ---------------------------------------------------------------- a threshold that rises with range
def _reference_ramp(bev: np.ndarray, spread: np.ndarray, near: float, far: float, resolution_m: float,
                    extent_m: float, fov_deg: float):
    """Row by row with the constant-threshold reference: each range row has its own threshold and map."""
    rows = near + (far - near) * np.linspace(0.0, 1.0, bev.shape[0])
    thr = rows.astype(np.float32)
    mask = np.stack([bev[i] > thr[i] for i in range(bev.shape[0])])
    prob = np.stack([occupancy_probability(bev[i], float(thr[i])) for i in range(bev.shape[0])])
    ranges, azimuths = _ref_axes(256, 512)
    ri, ai = np.nonzero(mask)
    points = np.zeros((len(ri), 3), dtype=np.float32)
    points[:, 0] = ranges[ri] * np.cos(azimuths[ai])
    points[:, 1] = ranges[ri] * np.sin(azimuths[ai])
    intensity = confidence_from_ensemble(bev[ri, ai], spread[ri, ai])
    occ, origin = _ref_occupancy(prob, resolution_m, extent_m, fov_deg)
    return np.where(mask, 255, 0).astype(np.uint8), points, intensity, occ, origin


def _assert_ramp_identical(bev: np.ndarray, spread: np.ndarray, near: float, far: float, grid) -> None:
    bev, spread = bev.astype(np.float32), spread.astype(np.float32)
    polar, points, intensity, occ, origin = _reference_ramp(bev, spread, near, far, *grid)
    out = postprocess(bev, spread, near, *grid, threshold_far=far)
    np.testing.assert_array_equal(out.polar_uint8, polar)
    np.testing.assert_array_equal(out.points, points)
    np.testing.assert_array_equal(out.intensity, intensity)
    np.testing.assert_array_equal(out.occupancy.data, occ)
    assert out.occupancy.origin_xy == origin


RAMPS = [(0.02, 0.7), (0.0, 0.5), (0.3, 0.6), (0.6, 0.2)]


def test_ramp_threshold_rows_run_from_near_to_far():
    rows = point_threshold_rows(0.02, 0.7)
    assert rows.shape == (256, 1) and rows.dtype == np.float32
    assert rows[0, 0] == np.float32(0.02) and rows[-1, 0] == np.float32(0.7)
    assert np.all(np.diff(rows[:, 0]) > 0)
    # no far end, or the same one, is the constant threshold itself (the scalar comparison)
    assert point_threshold_rows(0.4, None) == 0.4 and point_threshold_rows(0.4, 0.4) == 0.4


def test_ramp_equals_the_row_by_row_reference_on_real_frames(real_bevs):
    for bev, spread in real_bevs:
        for near, far in RAMPS:
            for grid in GRIDS[:2]:
                _assert_ramp_identical(bev, spread, near, far, grid)


@pytest.mark.parametrize("positive_fraction", [0.02, 0.3])
def test_ramp_sparse_and_dense_forms_equal_the_reference(positive_fraction):
    rng = np.random.default_rng(11)
    bev = np.where(rng.random((256, 512)) < positive_fraction, rng.random((256, 512)), 0.0).astype(np.float32)
    bev[rng.random((256, 512)) < 0.01] = -0.2
    spread = (rng.random((256, 512)) * 0.5).astype(np.float32)
    assert (_positive_pixels(bev.reshape(-1)) is not None) == (positive_fraction < 0.25)
    for near, far in RAMPS:
        for grid in GRIDS:
            _assert_ramp_identical(bev, spread, near, far, grid)


def test_a_ramp_keeps_a_near_value_that_it_drops_far_away():
    bev = np.zeros((256, 512), dtype=np.float32)
    bev[10, 256] = bev[250, 256] = 0.5  # the same value near (0.4 m) and far (10.6 m)
    spread = np.zeros_like(bev)
    constant = postprocess(bev, spread, 0.4, 0.05, REF_RANGE_MAX_M, 140.0)
    ramp = postprocess(bev, spread, 0.02, 0.05, REF_RANGE_MAX_M, 140.0, threshold_far=0.7)
    assert len(constant.points) == 2
    assert len(ramp.points) == 1 and ramp.points[0, 0] < 1.0
    occupied_ramp, occupied_constant = ramp.occupancy.data > 50, constant.occupancy.data > 50
    # the near pixel's cells stay occupied; the far one's are no longer
    assert occupied_ramp.any() and np.all(occupied_constant[occupied_ramp])
    assert occupied_constant.sum() > occupied_ramp.sum()
