"""OccupancyFusion: placement of each radar's grid in the target frame, per-cell maxima, log-odds fusion.

The expected grids are computed here from the documented rules with plain numpy (the 4 x 4 inverse
applied to every fused cell centre at the source's height, every source cell centre solved back into
the target, a per-cell maximum with ``np.maximum.at``, the inverse sensor model written out here from
its documented rule, the log-odds sum in float64), not with the module's helpers or constants.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from radarsfd_core.errors import BevFormatError, ConfigError, RadarSFDError
from radarsfd_core.io.transforms import transform_from_xyz_rpy
from radarsfd_core.radar import fusion as fusion_module
from radarsfd_core.radar.fusion import FusedGridSpec, OccupancyFusion, UnknownSourceError
from radarsfd_core.radar.geometry import OccupancyGridArray


def _pose(x: float = 0.0, y: float = 0.0, z: float = 0.0, yaw_deg: float = 0.0, roll_deg: float = 0.0,
          pitch_deg: float = 0.0) -> np.ndarray:
    return transform_from_xyz_rpy((x, y, z), np.deg2rad([roll_deg, pitch_deg, yaw_deg]))


def _geometry(spec: FusedGridSpec) -> tuple[tuple[int, int], tuple[float, float], float]:
    """(rows, cols), origin and resolution of a spec whose sizes are whole numbers of cells."""
    cols, rows = round(spec.size_x_m / spec.resolution_m), round(spec.size_y_m / spec.resolution_m)
    centred = (-cols * spec.resolution_m / 2, -rows * spec.resolution_m / 2)
    origin = spec.origin_xy if spec.origin_xy is not None else centred
    return (rows, cols), origin, spec.resolution_m


#: the documented defaults (octomap's prob_miss, prob_hit, clamping_thres_max), written out, not imported
MODEL = (0.4, 0.7, 0.97)


def _logit(p: float) -> float:
    return math.log(p / (1.0 - p))


def _percent(log_odds: float) -> int:
    """What a fused cell publishes for a log-odds sum: rint(100 * sigmoid(l))."""
    return round(100.0 / (1.0 + math.exp(-log_odds)))


def _probability(values: np.ndarray, model: tuple[float, float, float] = MODEL) -> np.ndarray:
    """The inverse sensor model: a miss (v <= 50) -> clip(v / 100, miss, 0.5), a hit -> clip(v / 100, hit, p_max)."""
    miss, hit, p_max = model
    values = np.asarray(values, dtype=np.int64)
    p = values / 100.0
    return np.where(values <= 50, np.minimum(np.maximum(p, miss), 0.5), np.minimum(np.maximum(p, hit), p_max))


def _grid(data: np.ndarray, resolution: float = 0.05, origin: tuple[float, float] = (0.0, 0.0)) -> OccupancyGridArray:
    return OccupancyGridArray(np.asarray(data, dtype=np.int8), resolution, origin)


def _reference_values(spec: FusedGridSpec, transform: np.ndarray, grid: OccupancyGridArray,
                      centres: bool = True, members: bool = True) -> np.ndarray:
    """Per fused cell (flat), the largest value of the source cells it overlaps (-1: none known)."""
    (rows, cols), (ox, oy), res = _geometry(spec)
    src = np.asarray(grid.data, dtype=np.int64)
    s_rows, s_cols = src.shape
    (sox, soy), sres = grid.origin_xy, grid.resolution_m
    inverse, height = np.linalg.inv(transform), transform[2, 3]
    out = np.full(rows * cols, -1, dtype=np.int64)
    if centres:  # the source cell under each fused cell centre, the centre taken at the source's height
        jj, ii = np.meshgrid(np.arange(cols), np.arange(rows))
        centre = np.stack([ox + (jj + 0.5) * res, oy + (ii + 0.5) * res, np.full(jj.shape, height),
                           np.ones(jj.shape)], axis=-1).reshape(-1, 4)
        in_source = centre @ inverse.T
        sc = np.floor((in_source[:, 0] - sox) / sres).astype(np.int64)
        sr = np.floor((in_source[:, 1] - soy) / sres).astype(np.int64)
        ok = (sc >= 0) & (sc < s_cols) & (sr >= 0) & (sr < s_rows)
        out[ok] = src[sr[ok], sc[ok]]
    if members:  # every source cell centre: the target (x, y) at the source's height that maps onto it
        a, b = inverse[:2, :2], inverse[:2, 2] * height + inverse[:2, 3]
        sj, si = np.meshgrid(np.arange(s_cols), np.arange(s_rows))
        xy_s = np.stack([sox + (sj + 0.5) * sres, soy + (si + 0.5) * sres], axis=-1).reshape(-1, 2)
        xy = np.linalg.solve(a, (xy_s - b).T).T
        fc = np.floor((xy[:, 0] - ox) / res).astype(np.int64)
        fr = np.floor((xy[:, 1] - oy) / res).astype(np.int64)
        ok = (fc >= 0) & (fc < cols) & (fr >= 0) & (fr < rows)
        np.maximum.at(out, fr[ok] * cols + fc[ok], src.reshape(-1)[ok])
    return out


def _reference_fused(spec: FusedGridSpec, sources: list[tuple[np.ndarray, OccupancyGridArray]],
                     model: tuple[float, float, float] = MODEL) -> np.ndarray:
    """The fused grid (rows, cols) of (transform, grid) sources: log-odds sum, 0.5 prior, -1 unknown."""
    (rows, cols), _, _ = _geometry(spec)
    total, known = np.zeros(rows * cols), np.zeros(rows * cols, dtype=bool)
    for transform, grid in sources:
        values = _reference_values(spec, transform, grid)
        k = values >= 0
        p = _probability(values[k], model)
        total[k] += np.log(p / (1 - p))
        known |= k
    out = np.rint(100.0 / (1.0 + np.exp(-total))).astype(np.int64)
    out[~known] = -1
    return out.reshape(rows, cols)


def _fusion(spec: FusedGridSpec, sources: dict[str, tuple[np.ndarray, OccupancyGridArray]], **kw) -> OccupancyFusion:
    fusion = OccupancyFusion(spec, **kw)
    for name, (transform, grid) in sources.items():
        assert fusion.set_transform(name, transform)
        fusion.update(name, grid)
    return fusion


def _cell_of(spec: FusedGridSpec, xy: np.ndarray) -> tuple[int, int]:
    """(row, col) of the fused cell holding target point ``xy``."""
    _, (ox, oy), res = _geometry(spec)
    return int(math.floor((xy[1] - oy) / res)), int(math.floor((xy[0] - ox) / res))


def _alone(values: np.ndarray, model: tuple[float, float, float] = MODEL) -> np.ndarray:
    """What one source's values read after the log-odds round trip: rint(100 * p(v)), -1 kept."""
    values = np.asarray(values, dtype=np.int64)
    return np.where(values < 0, -1, np.rint(100 * _probability(values, model)).astype(np.int64))


def _random_grid(rng: np.random.Generator, shape: tuple[int, int], unknown: float = 0.2) -> np.ndarray:
    data = rng.integers(0, 101, size=shape)
    data[rng.random(shape) < unknown] = -1
    return data


# --- the grid spec --------------------------------------------------------------------------------

def test_default_spec_is_a_robot_centred_20_m_square_at_5_cm():
    fused = OccupancyFusion(FusedGridSpec()).fused()
    assert fused.data.shape == (400, 400) and fused.data.dtype == np.int8
    assert fused.resolution_m == 0.05 and fused.origin_xy == pytest.approx((-10.0, -10.0))
    assert np.all(fused.data == -1)  # no source: nothing known
    spec = FusedGridSpec(0.1, 3.0, 2.0, (1.0, -4.0))
    fused = OccupancyFusion(spec).fused()
    assert fused.data.shape == (20, 30) and fused.origin_xy == (1.0, -4.0)
    assert OccupancyFusion(spec).spec == spec


# --- one source: the log-odds round trip ----------------------------------------------------------

def test_identity_same_geometry_gives_the_source_grid_through_the_sensor_model():
    rng = np.random.default_rng(0)
    data = _random_grid(rng, (40, 60))
    data[0, :10] = (0, 30, 40, 45, 50, 51, 60, 70, 85, 100)
    spec = FusedGridSpec(0.05, 3.0, 2.0, (-1.0, -0.5))
    fused = _fusion(spec, {"a": (np.eye(4), _grid(data, 0.05, (-1.0, -0.5)))}).fused()
    # one source: sigmoid(logit(p)) = p; a miss (<= 50) is floored at 40, a hit (> 50) floored at 70, capped at 97
    np.testing.assert_array_equal(fused.data, _alone(data))
    assert tuple(fused.data[0, :10]) == (40, 40, 40, 45, 50, 70, 70, 70, 85, 97)
    kept = ((data >= 40) & (data <= 50)) | ((data >= 70) & (data <= 97))
    np.testing.assert_array_equal(fused.data[kept], data[kept])
    known = fused.data[data >= 0]
    assert np.all(((known >= 40) & (known <= 50)) | ((known >= 70) & (known <= 97)))  # nothing in 0..39, 51..69
    assert np.array_equal(fused.data == -1, data == -1)
    # other parameters are applied the same way: misses in [0.2, 0.5], hits in [0.6, 0.9]
    model = (0.2, 0.6, 0.9)
    fused = _fusion(spec, {"a": (np.eye(4), _grid(data, 0.05, (-1.0, -0.5)))}, miss=0.2, hit=0.6, p_max=0.9).fused()
    np.testing.assert_array_equal(fused.data, _alone(data, model))
    assert tuple(fused.data[0, :10]) == (20, 30, 40, 45, 50, 60, 60, 70, 85, 90)


def test_the_defaults_are_octomaps_and_reported():
    assert (fusion_module.DEFAULT_MISS, fusion_module.DEFAULT_HIT, fusion_module.DEFAULT_P_MAX) == MODEL
    assert OccupancyFusion(FusedGridSpec()).sensor_model == MODEL
    assert OccupancyFusion(FusedGridSpec(), miss=0.3, hit=0.8, p_max=0.95).sensor_model == (0.3, 0.8, 0.95)


def test_source_inside_a_larger_grid_is_placed_by_its_origin_and_unknown_elsewhere():
    rng = np.random.default_rng(1)
    data = _random_grid(rng, (20, 30), unknown=0.0)
    spec = FusedGridSpec(0.05, 4.0, 4.0, (0.0, 0.0))
    fused = _fusion(spec, {"a": (np.eye(4), _grid(data, 0.05, (0.5, 1.0)))}).fused().data
    expected = np.full((80, 80), -1)
    expected[20:40, 10:40] = _alone(data)  # 1.0 / 0.05 rows up, 0.5 / 0.05 columns right
    np.testing.assert_array_equal(fused, expected)


# --- placement: yaw and translation ---------------------------------------------------------------

# poses off exact ties (a cell centre on a source cell edge, where float rounding decides either way)
@pytest.mark.parametrize("pose", [dict(x=1.013, y=-0.527, yaw_deg=90.0), dict(x=0.71, y=1.93, yaw_deg=30.0),
                                  dict(x=-2.213, y=0.4137, yaw_deg=-135.0)])
def test_an_occupied_cell_lands_where_its_transformed_centre_is(pose):
    spec = FusedGridSpec(0.05, 12.0, 12.0)
    data = np.zeros((60, 80), dtype=np.int64)
    r, c = 23, 57
    data[r, c] = 90
    origin = (0.0, -1.5)
    transform = _pose(**pose)
    fused = _fusion(spec, {"radar": (transform, _grid(data, 0.05, origin))}).fused().data
    centre = transform @ np.array([origin[0] + (c + 0.5) * 0.05, origin[1] + (r + 0.5) * 0.05, 0.0, 1.0])
    expected = _cell_of(spec, centre[:2])
    occupied = np.argwhere(fused > 50)
    assert len(occupied) >= 1
    assert np.max(np.abs(occupied - expected)) <= 1  # every occupied cell within one cell of the true place
    assert fused[expected] == 90
    np.testing.assert_array_equal(fused, _reference_fused(spec, [(transform, _grid(data, 0.05, origin))]))


def test_rotated_random_grid_matches_the_reference_cell_for_cell():
    rng = np.random.default_rng(2)
    data = _random_grid(rng, (50, 70))
    grid, transform = _grid(data, 0.05, (0.0, -1.25)), _pose(0.37, -0.81, 0.3, yaw_deg=33.0)
    spec = FusedGridSpec(0.05, 9.0, 9.0)
    fused = _fusion(spec, {"r": (transform, grid)}).fused().data
    np.testing.assert_array_equal(fused, _reference_fused(spec, [(transform, grid)]))


def test_random_poses_of_small_grids_match_the_reference_to_the_edge_cells():
    """Small grids make the footprint's edge cells a large share: none may be lost or invented."""
    rng = np.random.default_rng(7)
    spec = FusedGridSpec(0.05, 1.0, 1.0)
    for _ in range(60):
        shape = tuple(int(n) for n in rng.integers(1, 5, size=2))
        grid = _grid(rng.integers(0, 101, size=shape), float(rng.choice([0.03, 0.05, 0.08])), (0.0, 0.0))
        transform = _pose(*rng.uniform(-0.3, 0.3, size=2), yaw_deg=float(rng.uniform(-180, 180)))
        fused = _fusion(spec, {"r": (transform, grid)}).fused().data
        np.testing.assert_array_equal(fused, _reference_fused(spec, [(transform, grid)]))


# --- several sources: the same wall, log-odds -----------------------------------------------------

def _wall_grid(transform: np.ndarray, wall_xy: np.ndarray, value: int, shape=(200, 200), origin=(-5.0, -5.0),
               res: float = 0.05) -> OccupancyGridArray:
    """A free grid (0) in the source frame with ``value`` on every cell a target-frame wall point falls in."""
    pts = np.c_[wall_xy, np.zeros(len(wall_xy)), np.ones(len(wall_xy))] @ np.linalg.inv(transform).T
    data = np.zeros(shape, dtype=np.int64)
    c = np.floor((pts[:, 0] - origin[0]) / res).astype(int)
    r = np.floor((pts[:, 1] - origin[1]) / res).astype(int)
    data[r, c] = value
    return _grid(data, res, origin)


def test_two_sources_see_one_wall_in_the_same_cells_and_agreement_raises_it():
    spec = FusedGridSpec(0.05, 10.0, 10.0)
    wall = np.stack([np.full(301, 3.0), np.linspace(-1.5, 1.5, 301)], axis=1)  # x = 3 m, y in [-1.5, 1.5]
    pose_a, pose_b = _pose(), _pose(1.0, 2.5, yaw_deg=-50.0)
    grid_a, grid_b = _wall_grid(pose_a, wall, 80), _wall_grid(pose_b, wall, 80)
    alone_a = _fusion(spec, {"a": (pose_a, grid_a)}).fused().data
    alone_b = _fusion(spec, {"b": (pose_b, grid_b)}).fused().data
    wall_a, wall_b = np.argwhere(alone_a > 50), np.argwhere(alone_b > 50)
    assert 30 <= len(wall_a) <= 500 and 30 <= len(wall_b) <= 500  # a wall, not the grid (and the pairs below stay few)
    # the same cells within one cell, both ways
    for mine, other in ((wall_a, wall_b), (wall_b, wall_a)):
        assert np.max(np.min(np.abs(mine[:, None, :] - other[None, :, :]).max(axis=2), axis=1)) <= 1
    # and on the true wall: every occupied cell's centre within 1.5 cells of x = 3 m
    _, (ox, _), res = _geometry(spec)
    for cells in (wall_a, wall_b):
        assert np.max(np.abs(ox + (cells[:, 1] + 0.5) * res - 3.0)) <= 1.5 * res
    both = _fusion(spec, {"a": (pose_a, grid_a), "b": (pose_b, grid_b)}).fused().data
    agree = (alone_a > 50) & (alone_b > 50)
    assert agree.sum() >= 30
    assert np.all(both[agree] > np.maximum(alone_a[agree], alone_b[agree]))  # two occupied views: more sure
    assert np.all(both[agree] == 94)  # 2 logit(0.8) = 2.77 -> 94
    free_both = (alone_a == 40) & (alone_b == 40)  # 0 is a miss: p = 0.4
    assert free_both.sum() > 1000
    assert np.all(both[free_both] == 31)  # two free views, more sure it is free: 2 logit(0.4) = -0.81 -> 31
    np.testing.assert_array_equal(both, _reference_fused(spec, [(pose_a, grid_a), (pose_b, grid_b)]))


def test_one_free_and_one_occupied_view_are_weighed_not_overwritten():
    spec = FusedGridSpec(0.05, 4.0, 4.0, (0.0, 0.0))
    free = np.zeros((80, 80), dtype=np.int64)
    occupied = np.full((80, 80), 90, dtype=np.int64)
    for order in (("free", "occupied"), ("occupied", "free")):
        fusion = OccupancyFusion(spec)
        grids = {"free": free, "occupied": occupied}
        for name in order:
            fusion.set_transform(name, np.eye(4))
            fusion.update(name, _grid(grids[name]))
        value = fusion.fused().data
        # logit(0.4) + logit(0.9) = -0.41 + 2.20 = 1.79 -> 86: between the two views (40 and 90), equal to neither
        assert _percent(_logit(0.4) + _logit(0.9)) == 86 and np.all(value == 86)
    # a miss as strong as the cap on a hit makes a certain free and a certain occupied view exactly even
    fusion = _fusion(spec, {"f": (np.eye(4), _grid(free)), "o": (np.eye(4), _grid(np.full((80, 80), 100)))},
                     miss=0.03)
    assert np.all(fusion.fused().data == 50)  # logit(0.03) + logit(0.97) = 0


def _one_cell_views(values: list[int], model: dict | None = None) -> int:
    """The fused value of one cell that each of ``values`` is one source's view of (identity mounts)."""
    spec = FusedGridSpec(0.05, 0.05, 0.05, (0.0, 0.0))
    fusion = _fusion(spec, {f"radar_{i}": (np.eye(4), _grid(np.full((1, 1), v))) for i, v in enumerate(values)},
                     **(model or {}))
    return int(fusion.fused().data[0, 0])


def test_a_wall_one_radar_sees_survives_another_radar_calling_it_free():
    """The reason for the sensor model: a weak return (60) against a miss (0) of the same cell stays occupied."""
    # 60 is a hit: p = 0.7; 0 a miss: p = 0.4; logit(0.7) + logit(0.4) = 0.85 - 0.41 = 0.44 -> 61
    assert _percent(_logit(0.7) + _logit(0.4)) == 61
    assert _one_cell_views([60, 0]) == 61 and _one_cell_views([0, 60]) == 61
    assert _one_cell_views([51, 0]) == 61  # the weakest hit the model's grid has (OCCUPIED_MIN: 51), the same
    # the same cell on a 2-cell wall of radar a, radar b seeing the wall one cell off: the wall stays in both cells
    spec = FusedGridSpec(0.05, 0.5, 0.5, (0.0, 0.0))
    a, b = np.zeros((10, 10), dtype=np.int64), np.zeros((10, 10), dtype=np.int64)
    a[:, 4] = 60
    b[:, 5] = 60
    fused = _fusion(spec, {"a": (np.eye(4), _grid(a)), "b": (np.eye(4), _grid(b))}).fused().data
    assert np.all(fused[:, 4:6] == 61) and np.all(fused[:, :4] == 31) and np.all(fused[:, 6:] == 31)
    np.testing.assert_array_equal(fused, _reference_fused(spec, [(np.eye(4), _grid(a)), (np.eye(4), _grid(b))]))


def test_misses_against_one_hit_and_hits_together():
    # two misses against one hit are about even: 0.85 - 2 x 0.41 = 0.04 -> 51
    assert _percent(_logit(0.7) + 2 * _logit(0.4)) == 51 and _one_cell_views([60, 0, 0]) == 51
    # three misses outvote one hit: 0.85 - 3 x 0.41 = -0.37 -> 41
    assert _percent(_logit(0.7) + 3 * _logit(0.4)) == 41 and _one_cell_views([0, 60, 0, 0]) == 41
    # two hits: 2 x 0.85 = 1.69 -> 84; two misses: -0.81 -> 31; three misses: -1.22 -> 23
    assert _one_cell_views([60, 55]) == 84 and _one_cell_views([0, 30]) == 31 and _one_cell_views([0, 0, 0]) == 23
    # 50 is no evidence: it leaves the other view as it is
    assert _one_cell_views([50, 60]) == 70 and _one_cell_views([50, 0]) == 40 and _one_cell_views([50]) == 50
    # a strong hit of 90 against a miss: 2.20 - 0.41 = 1.79 -> 86; no radar alone reaches 100 (p_max 0.97)
    assert _one_cell_views([90, 0]) == 86 and _one_cell_views([100]) == 97
    # the parameters move it: with miss = 0.2 one miss outvotes one hit (logit(0.7) + logit(0.2) = -0.54 -> 37)
    assert _one_cell_views([60, 0], dict(miss=0.2)) == 37


def test_unknown_source_cells_contribute_nothing():
    spec = FusedGridSpec(0.1, 2.0, 2.0, (0.0, 0.0))
    blind = np.full((40, 40), -1, dtype=np.int64)
    blind[:, :20] = 0  # knows the left half (free), not the right
    seen = np.full((40, 40), 80, dtype=np.int64)
    seen[::2, ::2] = -1  # a quarter unknown: each 0.1 m fused cell still holds known 0.05 m cells
    fused = _fusion(spec, {"blind": (np.eye(4), _grid(blind)), "seen": (np.eye(4), _grid(seen))}).fused().data
    assert np.all(fused[:, 10:] == 80)  # the unknown half of "blind" leaves "seen" alone
    both = _percent(_logit(0.4) + _logit(0.8))  # free 0 (p = 0.4) and 80: -0.41 + 1.39 = 0.98 -> 73
    assert both == 73 and np.all(fused[:, :10] == both)


def test_three_sources_match_the_reference_and_the_order_of_calls_does_not_matter():
    rng = np.random.default_rng(3)
    spec = FusedGridSpec(0.05, 6.0, 6.0)
    sources = {name: (_pose(x, y, 0.4, yaw_deg=yaw), _grid(_random_grid(rng, (60, 60)), 0.05, (0.0, -1.5)))
               for name, x, y, yaw in (("front", 0.3, 0.0, 0.0), ("left", 0.0, 0.25, 90.0), ("rear", -0.3, 0.1, 170.0))}
    expected = _reference_fused(spec, list(sources.values()))
    forward = _fusion(spec, sources).fused().data
    backward = _fusion(spec, dict(reversed(list(sources.items())))).fused().data
    np.testing.assert_array_equal(forward, expected)
    np.testing.assert_array_equal(backward, forward)


# --- thin walls on coarser and rotated grids ------------------------------------------------------

def test_coarser_fused_grid_keeps_a_one_cell_thin_wall():
    origin = (0.01, -4.99)  # off the fused grid's edges: no centre lies on a cell edge
    data = np.zeros((200, 200), dtype=np.int64)
    data[:, 40] = 85  # x in [2.01, 2.06]: no fused cell centre (x = 0.1 + 0.2 k) falls in this column
    spec = FusedGridSpec(0.2, 10.0, 10.0, (0.0, -5.0))
    grid = _grid(data, 0.05, origin)
    fused = _fusion(spec, {"r": (np.eye(4), grid)}).fused().data
    centre_only = _reference_values(spec, np.eye(4), grid, members=False).reshape(50, 50)
    assert np.all(centre_only <= 0)  # sampling centres alone would lose the wall
    assert np.all(fused[:, 10] == 85)  # x in [2.0, 2.2], every row
    assert np.all(fused[:, 9] == 40) and np.all(fused[:, 11] == 40)  # one fused cell thick (0 is a miss: 40)


@pytest.mark.parametrize("resolution", [0.05, 0.1])
def test_a_thin_wall_rotated_45_deg_has_no_gaps(resolution):
    data = np.zeros((100, 160), dtype=np.int64)
    data[50, 10:150] = 80  # a one-cell-thin wall along the source's x axis
    origin = (0.0, -2.5)
    transform = _pose(0.13, -0.07, yaw_deg=45.0)
    spec = FusedGridSpec(resolution, 14.0, 14.0)
    grid = _grid(data, 0.05, origin)
    fused = _fusion(spec, {"r": (transform, grid)}).fused().data
    for c in range(10, 150):
        centre = transform @ np.array([origin[0] + (c + 0.5) * 0.05, origin[1] + 50.5 * 0.05, 0.0, 1.0])
        assert fused[_cell_of(spec, centre[:2])] == 80, f"source cell (50, {c}) lost"
    centre_only = _reference_values(spec, transform, grid, members=False).reshape(fused.shape)
    if resolution == 0.05:
        assert fused[centre_only == 80].size < np.count_nonzero(fused == 80)  # centres alone leave gaps


# --- coverage, unknown cells, forget --------------------------------------------------------------

def test_cells_no_source_knows_are_unknown_and_coverage_counts_known_cells():
    rng = np.random.default_rng(4)
    data = _random_grid(rng, (40, 40), unknown=0.3)
    spec = FusedGridSpec(0.05, 4.0, 4.0, (0.0, 0.0))
    shifted = _pose(3.0, 1.0)  # half of its 2 m x 2 m grid lies beyond the fused grid's x = 4 m edge
    fusion = _fusion(spec, {"in": (np.eye(4), _grid(data)), "half_out": (shifted, _grid(data))})
    fused = fusion.fused().data
    ref_in = _reference_values(spec, np.eye(4), _grid(data))
    ref_out = _reference_values(spec, shifted, _grid(data))
    assert fusion.coverage() == {"half_out": int(np.sum(ref_out >= 0)), "in": int(np.sum(ref_in >= 0))}
    assert fusion.coverage()["in"] == int(np.sum(data >= 0))
    assert fusion.coverage()["half_out"] == int(np.sum(data[:, :20] >= 0))
    nobody = (ref_in < 0) & (ref_out < 0)
    assert nobody.sum() > 0 and np.all(fused.reshape(-1)[nobody] == -1)
    assert np.all(fused.reshape(-1)[~nobody] >= 0)
    fusion.set_transform("half_out", _pose(-30.0, 0.0, yaw_deg=10.0))  # now wholly off the fused grid
    assert fusion.coverage()["half_out"] == 0
    np.testing.assert_array_equal(fusion.fused().data, _reference_fused(spec, [(np.eye(4), _grid(data))]))


def test_forget_removes_a_source_contribution_and_keeps_its_transform():
    spec = FusedGridSpec(0.05, 4.0, 4.0, (0.0, 0.0))
    a, b = np.zeros((40, 40), dtype=np.int64), np.full((40, 40), 80, dtype=np.int64)
    pose_b = _pose(1.0, 1.0, yaw_deg=20.0)
    fusion = _fusion(spec, {"a": (np.eye(4), _grid(a)), "b": (pose_b, _grid(b))})
    with_b = fusion.fused().data
    fusion.forget("b")
    np.testing.assert_array_equal(fusion.fused().data, _reference_fused(spec, [(np.eye(4), _grid(a))]))
    assert not np.array_equal(fusion.fused().data, with_b)
    assert fusion.coverage()["b"] == 0 and fusion.has_transform("b")
    fusion.forget("b")  # forgetting twice is fine
    fusion.update("b", _grid(b))
    np.testing.assert_array_equal(fusion.fused().data, with_b)


def test_a_grid_before_its_transform_waits_for_it():
    spec = FusedGridSpec(0.05, 2.0, 2.0, (0.0, 0.0))
    data = np.full((40, 40), 70, dtype=np.int64)
    fusion = OccupancyFusion(spec)
    fusion.update("late", _grid(data))
    assert not fusion.has_transform("late") and not fusion.has_transform("never_seen")
    assert np.all(fusion.fused().data == -1) and fusion.coverage() == {"late": 0}
    fusion.set_transform("late", np.eye(4))
    assert np.all(fusion.fused().data == 70) and fusion.coverage() == {"late": 1600}


def test_fused_returns_a_new_array_and_update_copies_the_grid():
    spec = FusedGridSpec(0.05, 2.0, 2.0, (0.0, 0.0))
    data = np.full((40, 40), 70, dtype=np.int8)
    fusion = _fusion(spec, {"r": (np.eye(4), _grid(data))})
    data[:] = 0  # the caller reusing its buffer (before any fused()) changes nothing until it calls update
    first = fusion.fused()
    assert np.all(first.data == 70)
    first.data[:] = 0
    assert np.all(fusion.fused().data == 70)


# --- transforms that change; roll, pitch and height -----------------------------------------------

def test_a_changed_transform_moves_the_contribution():
    spec = FusedGridSpec(0.05, 4.0, 4.0, (0.0, 0.0))
    data = np.zeros((20, 20), dtype=np.int64)
    data[5, 7] = 95
    fusion = OccupancyFusion(spec)
    assert fusion.set_transform("r", _pose(1.0, 1.0))
    fusion.update("r", _grid(data))
    before = fusion.fused().data
    assert not fusion.set_transform("r", _pose(1.0, 1.0))  # the same transform: nothing to recompute
    assert fusion.set_transform("r", _pose(1.5, 0.75))
    after = fusion.fused().data
    assert tuple(np.argwhere(before == 95)[0]) == (20 + 5, 20 + 7)
    assert tuple(np.argwhere(after == 95)[0]) == (15 + 5, 30 + 7)
    np.testing.assert_array_equal(after, _reference_fused(spec, [(_pose(1.5, 0.75), _grid(data))]))
    # a new grid geometry (another resolution) is placed with new tables too
    fusion.update("r", _grid(data, 0.1, (0.0, 0.0)))
    np.testing.assert_array_equal(fusion.fused().data, _reference_fused(spec, [(_pose(1.5, 0.75), _grid(data, 0.1))]))


def test_height_does_not_move_the_grid():
    rng = np.random.default_rng(5)
    grid = _grid(_random_grid(rng, (40, 60)), 0.05, (0.0, -1.0))
    spec = FusedGridSpec(0.05, 8.0, 8.0)
    ground = _fusion(spec, {"r": (_pose(0.2, 0.1, 0.0, yaw_deg=15.0), grid)}).fused().data
    mounted = _fusion(spec, {"r": (_pose(0.2, 0.1, 0.85, yaw_deg=15.0), grid)}).fused().data
    np.testing.assert_array_equal(mounted, ground)


def test_pitch_and_roll_project_the_grid_plane_as_documented():
    """A fused cell centre at the radar's height maps to the source's x_s = x cos(pitch), y_s = y cos(roll)."""
    spec = FusedGridSpec(0.05, 20.0, 20.0)
    origin = (0.0, -7.5)
    across = np.zeros((300, 200), dtype=np.int64)
    across[:, 160] = 90  # a wall across the source's x axis at x_s = 8.025 m
    along = np.zeros((300, 200), dtype=np.int64)
    along[250, :] = 90  # a wall along it at y_s = 5.025 m
    _, (ox, oy), res = _geometry(spec)
    for data, pose, axis, at, angle in ((across, dict(pitch_deg=10.0), 1, 8.025, 10.0),
                                        (along, dict(roll_deg=-12.0), 0, 5.025, 12.0)):
        grid, tilted = _grid(data, 0.05, origin), _pose(0.0, 0.0, 0.5, **pose)
        fused = _fusion(spec, {"r": (tilted, grid)}).fused().data
        np.testing.assert_array_equal(fused, _reference_fused(spec, [(tilted, grid)]))
        index = np.argwhere(fused == 90)[:, axis]
        place = (ox if axis == 1 else oy) + (index + 0.5) * res
        expected = at / math.cos(math.radians(angle))
        assert expected - at > 2 * res  # ignoring the tilt would put the wall elsewhere
        assert np.all(np.abs(place - expected) <= 1.5 * res)
    # roll, pitch, yaw and height together: the reference cell for cell
    rng = np.random.default_rng(6)
    grid = _grid(_random_grid(rng, (120, 100)), 0.05, (0.0, -3.0))
    mount = _pose(0.21, -0.34, 0.62, roll_deg=4.0, pitch_deg=-7.0, yaw_deg=-62.0)
    fused = _fusion(spec, {"r": (mount, grid)}).fused().data
    np.testing.assert_array_equal(fused, _reference_fused(spec, [(mount, grid)]))


def test_an_upside_down_radar_mirrors_its_y_axis():
    data = np.zeros((40, 40), dtype=np.int64)
    data[30, 10] = 90  # y_s > 0: the radar's left
    grid = _grid(data, 0.05, (0.0, -1.0))
    spec = FusedGridSpec(0.05, 4.0, 4.0)
    flipped = _pose(0.0, 0.0, 1.2, roll_deg=180.0)
    fused = _fusion(spec, {"r": (flipped, grid)}).fused().data
    row, col = np.argwhere(fused == 90)[0]
    _, (ox, oy), res = _geometry(spec)
    assert oy + (row + 0.5) * res == pytest.approx(-(-1.0 + 30.5 * 0.05))
    assert ox + (col + 0.5) * res == pytest.approx(10.5 * 0.05)


# --- bad input ------------------------------------------------------------------------------------

@pytest.mark.parametrize("spec, words", [
    (FusedGridSpec(resolution_m=0.0), "resolution_m"),
    (FusedGridSpec(resolution_m=float("nan")), "resolution_m"),
    (FusedGridSpec(size_x_m=-1.0), "size_x_m"),
    (FusedGridSpec(size_y_m=0.0), "size_y_m"),
    (FusedGridSpec(size_x_m="wide"), "size_x_m"),
    (FusedGridSpec(origin_xy=(0.0, float("inf"))), "origin_xy"),
    (FusedGridSpec(origin_xy=(1.0,)), "origin_xy"),
    (FusedGridSpec(resolution_m=0.001, size_x_m=100.0, size_y_m=100.0), "MAX_CELLS"),
    ((0.05, 20.0, 20.0), "FusedGridSpec"),
])
def test_a_bad_spec_is_named(spec, words):
    with pytest.raises(ConfigError, match=words):
        OccupancyFusion(spec)


@pytest.mark.parametrize("model, words", [
    (dict(miss=0.0), "^miss: expected 0 < miss <= 0.5"),
    (dict(miss=-0.1), "^miss:"),
    (dict(miss=0.55), "^miss: .*got 0.55"),
    (dict(miss=float("nan")), "^miss: expected a finite number"),
    (dict(miss="low"), "^miss: expected a number"),
    (dict(hit=0.5), "^hit: expected 0.5 < hit < 1"),
    (dict(hit=0.3), "^hit: .*got 0.3"),
    (dict(hit=1.0), "^hit:"),
    (dict(hit=None), "^hit: expected a number"),
    (dict(p_max=1.0), "^p_max: expected p_max < 1"),
    (dict(p_max=float("inf")), "^p_max: expected a finite number"),
    (dict(hit=0.98), "^hit = 0.98 is above p_max = 0.97"),
    (dict(hit=0.8, p_max=0.75), "^hit = 0.8 is above p_max = 0.75"),
])
def test_a_bad_sensor_model_parameter_is_named(model, words):
    with pytest.raises(ConfigError, match=words):
        OccupancyFusion(FusedGridSpec(), **model)


def test_the_bounds_of_the_sensor_model_are_accepted():
    for model in (dict(miss=0.5), dict(miss=1e-6), dict(hit=0.97), dict(hit=0.51, p_max=0.51), dict(p_max=0.999)):
        OccupancyFusion(FusedGridSpec(), **model)
    with pytest.raises(TypeError):
        OccupancyFusion(FusedGridSpec(), clamp=(0.12, 0.97))  # the old parameter is gone


def _scaled() -> np.ndarray:
    t = np.eye(4)
    t[0, 0] = 1.1
    return t


def _reflected() -> np.ndarray:
    t = np.eye(4)
    t[1, 1] = -1.0
    return t


def _nan() -> np.ndarray:
    t = np.eye(4)
    t[0, 3] = np.nan
    return t


def _projective() -> np.ndarray:
    t = np.eye(4)
    t[3, 0] = 0.1
    return t


@pytest.mark.parametrize("transform, words", [
    (np.eye(3), "4 x 4"),
    (_nan(), "NaN or infinite"),
    (_scaled(), "not rigid"),
    (_reflected(), "reflection"),
    (_projective(), "bottom row"),
    (_pose(pitch_deg=75.0), "tilted 75.0 deg"),
    ("eye", "4 x 4"),
])
def test_a_bad_transform_is_named(transform, words):
    fusion = OccupancyFusion(FusedGridSpec())
    with pytest.raises(ConfigError, match=words) as err:
        fusion.set_transform("radar_left", transform)
    assert "radar_left" in str(err.value)
    assert not fusion.has_transform("radar_left")


@pytest.mark.parametrize("grid, words", [
    (np.zeros((4, 4), dtype=np.int8), "OccupancyGridArray"),
    (OccupancyGridArray(np.zeros(16, dtype=np.int8), 0.05, (0.0, 0.0)), "2-D"),
    (OccupancyGridArray(np.zeros((0, 4), dtype=np.int8), 0.05, (0.0, 0.0)), "non-empty"),
    (OccupancyGridArray(np.zeros((4, 4), dtype=np.float32), 0.05, (0.0, 0.0)), "dtype float32"),
    (OccupancyGridArray(np.full((4, 4), 101, dtype=np.int16), 0.05, (0.0, 0.0)), "16 values outside"),
    (OccupancyGridArray(np.full((4, 4), -2, dtype=np.int8), 0.05, (0.0, 0.0)), "outside -1"),
    (OccupancyGridArray(np.zeros((4, 4), dtype=np.int8), 0.0, (0.0, 0.0)), "resolution_m"),
    (OccupancyGridArray(np.zeros((4, 4), dtype=np.int8), 0.05, (0.0, float("nan"))), "origin_xy"),
])
def test_a_malformed_grid_is_named(grid, words):
    fusion = OccupancyFusion(FusedGridSpec())
    with pytest.raises(BevFormatError, match=words) as err:
        fusion.update("radar_rear", grid)
    assert "radar_rear" in str(err.value)
    assert fusion.coverage() == {}


def test_forgetting_an_unknown_source_names_the_known_ones():
    fusion = OccupancyFusion(FusedGridSpec())
    fusion.set_transform("radar_front", np.eye(4))
    fusion.update("radar_rear", _grid(np.zeros((4, 4))))
    with pytest.raises(UnknownSourceError) as err:
        fusion.forget("radar_frnt")
    assert isinstance(err.value, KeyError) and isinstance(err.value, RadarSFDError)
    assert str(err.value) == "unknown source 'radar_frnt'; known sources: ['radar_front', 'radar_rear']"
    with pytest.raises(ConfigError, match="source"):
        fusion.update("", _grid(np.zeros((4, 4))))
