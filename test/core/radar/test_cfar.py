"""2-D CA-CFAR: detects targets over noise, stays quiet on noise, BEV-only variant, parameter checks."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from radarsfd_core.radar.cfar import (
    RADARHD_BEV_DB_SPAN,
    ca_cfar_2d,
    cfar_bev,
    cfar_detections,
    cfar_from_bev,
    integrated_magnitude,
)
from radarsfd_core.errors import BevFormatError, ConfigError
from radarsfd_core.radar.geometry import polar_axes
from radarsfd_core.radar.preprocess import heatmap_axes, radar_bev, range_azimuth_magnitude
from radarsfd_core.radar.config import RadarConfig, default_radar_config
from radarsfd_core.sim.point_targets import point_target_cube

RADARHD = Path(os.environ.get("RADARSFD_RADARHD", Path(__file__).resolve().parents[4] / "shared" / "radarhd"))
RADAR_PNGS = RADARHD / "dataset_5" / "test" / "radar"
TARGET = (5.0 + 0.0, np.deg2rad(25.0), 300.0)


@pytest.fixture(scope="module")
def config() -> RadarConfig:
    return default_radar_config()


@pytest.fixture(scope="module")
def noise(config: RadarConfig) -> np.ndarray:
    return point_target_cube(config, [], noise_std=20.0, seed=11)


@pytest.fixture(scope="module")
def target(config: RadarConfig) -> np.ndarray:
    return point_target_cube(config, [TARGET], noise_std=20.0, seed=12)


def test_ca_cfar_on_synthetic_levels() -> None:
    flat = np.full((64, 32), 10.0)
    assert not ca_cfar_2d(flat).any()
    spike = flat.copy()
    spike[30, 7] += 6.0
    assert np.argwhere(ca_cfar_2d(spike)).tolist() == [[30, 7]]
    spike[30, 7] = 14.0  # 4 dB over the floor: below the 5 dB threshold
    assert not ca_cfar_2d(spike).any()
    assert ca_cfar_2d(spike, threshold_db=3.0)[30, 7]


def test_detects_target_over_noise(config: RadarConfig, target: np.ndarray) -> None:
    hits = cfar_detections(target, config)
    ranges, sin_az = heatmap_axes(config)
    k = int(round(TARGET[0] / config.range_resolution_m))
    j = int(np.argmin(np.abs(sin_az - np.sin(TARGET[1]))))
    assert hits[k - 1 : k + 2, j - 1 : j + 2].any()
    heat = range_azimuth_magnitude(target, config)
    assert hits[np.unravel_index(np.argmax(heat), heat.shape)]
    # detections are confined to the target's range (its azimuth sidelobes), not spread over the map
    rows = np.flatnonzero(hits.any(axis=1))
    assert rows.min() >= k - 4 and rows.max() <= k + 4

    bev = cfar_bev(target, config)
    assert bev.dtype == np.uint8 and bev.shape == (256, 64) and set(np.unique(bev)) == {0, 255}
    r_grid, az_grid = polar_axes(256, 64)
    row = int(np.searchsorted(r_grid, ranges[k]))
    col = int(np.searchsorted(np.rad2deg(az_grid), np.rad2deg(TARGET[1])))
    assert bev[row - 1 : row + 2, col - 1 : col + 2].any()


def test_quiet_on_noise_alone(config: RadarConfig, noise: np.ndarray) -> None:
    assert not cfar_detections(noise, config).any()
    assert not cfar_bev(noise, config).any()
    # a single chirp per TX (RadarHD's input) false-alarms on a small fraction of cells
    single = cfar_detections(noise, config, loops=1)
    assert 0 < single.mean() < 0.01


def test_integration_of_one_loop_is_the_bev_heatmap(config: RadarConfig, target: np.ndarray) -> None:
    heat = range_azimuth_magnitude(target, config)  # float64 FFTs; the CFAR path runs complex64
    np.testing.assert_allclose(integrated_magnitude(target, config, loops=1), heat, atol=1e-5 * heat.max())
    with pytest.raises(ConfigError, match=r"loops: expected an integer in 1..64, got 0"):
        integrated_magnitude(target, config, loops=0)


def test_cfar_from_bev_on_images() -> None:
    background = np.zeros((256, 64), dtype=np.uint8)
    background[:, 8:57] = 60
    assert not cfar_from_bev(background).any()  # flat image: nothing stands out
    blob = background.copy()
    blob[100:102, 30:32] = 255
    out = cfar_from_bev(blob)
    assert out.dtype == np.uint8 and out.shape == (256, 64)
    assert np.argwhere(out).tolist() == [[100, 30], [100, 31], [101, 30], [101, 31]]
    # 5 dB of the 13.01 dB span is ~98 grey levels: a step of 90 stays, 110 is detected
    step = background.copy()
    step[50, 20] = 60 + 90
    assert not cfar_from_bev(step).any()
    step[50, 20] = 60 + 110
    assert cfar_from_bev(step)[50, 20] == 255
    assert RADARHD_BEV_DB_SPAN == pytest.approx(13.0103, abs=1e-4)


def test_cfar_from_bev_finds_a_synthetic_target(config: RadarConfig, target: np.ndarray) -> None:
    out = cfar_from_bev(radar_bev(target, config))
    ranges, _ = heatmap_axes(config)
    r_grid, az_grid = polar_axes(256, 64)
    row = int(np.searchsorted(r_grid, ranges[int(round(TARGET[0] / config.range_resolution_m))]))
    col = int(np.searchsorted(np.rad2deg(az_grid), np.rad2deg(TARGET[1])))
    assert out[row - 1 : row + 2, col - 1 : col + 2].any()


@pytest.mark.skipif(not RADAR_PNGS.is_dir(), reason=f"RadarHD radar images not found at {RADAR_PNGS}")
def test_cfar_from_bev_on_real_radarhd_images() -> None:
    from PIL import Image

    for path in sorted(RADAR_PNGS.glob("R_117_*.png"))[:5]:
        image = np.asarray(Image.open(path))
        out = cfar_from_bev(image)
        assert out.any() and not (out.astype(bool) & (image == 0)).any()
        assert out.astype(bool).sum() < (image > 0).sum()  # a subset of the lit pixels


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"guard": (1, -1)}, r"guard: expected two non-negative integers, got \(1, -1\)"),
        ({"guard": (1,)}, r"guard: expected two non-negative integers, got \(1,\)"),
        ({"training": (0, 0)}, "training: needs at least one training cell"),
        ({"training": "ab"}, "training: expected \\(range, azimuth\\) cell counts"),
        ({"threshold_db": float("nan")}, "threshold_db: expected a finite number"),
    ],
)
def test_invalid_windows(kwargs: dict, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        ca_cfar_2d(np.zeros((16, 16)), **kwargs)


def test_invalid_bev_inputs() -> None:
    with pytest.raises(BevFormatError, match="expected a uint8 image"):
        cfar_from_bev(np.zeros((256, 64), dtype=np.float32))
    with pytest.raises(BevFormatError, match="expected 64 azimuth columns, got 512"):
        cfar_from_bev(np.zeros((256, 512), dtype=np.uint8))
    with pytest.raises(ConfigError, match="db_span: expected a positive number of dB"):
        cfar_from_bev(np.zeros((256, 64), dtype=np.uint8), db_span=0.0)
