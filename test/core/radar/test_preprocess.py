"""Cube -> radar BEV: point targets land where the geometry says, RadarHD reference agreement, thresholds."""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import numpy as np
import pytest

from radarsfd_core.errors import AdcFormatError, ConfigError, SimulationError
from radarsfd_core.radar.geometry import polar_axes
from radarsfd_core.radar.preprocess import (
    heatmap_axes,
    light_threshold,
    polar_binning,
    radar_bev,
    radar_bev_float,
    range_azimuth_magnitude,
    select_virtual_array,
)
from radarsfd_core.radar.config import RadarConfig, default_radar_config
from radarsfd_core.sim.point_targets import point_target_cube

RADARHD = Path(os.environ.get("RADARSFD_RADARHD", Path(__file__).resolve().parents[4] / "shared" / "radarhd"))
RADAR_PNGS = RADARHD / "dataset_5" / "train" / "radar"


@pytest.fixture(scope="module")
def config() -> RadarConfig:
    return default_radar_config()


def _expected_pixel(config: RadarConfig, range_m: float, azimuth_deg: float) -> tuple[int, int]:
    """BEV pixel of a target: nearest range bin's axis value and the azimuth, binned 'first index >='."""
    ranges, _ = heatmap_axes(config)
    r_grid, az_grid = polar_axes(256, 64)
    k = int(round(range_m / config.range_resolution_m))
    return int(np.searchsorted(r_grid, ranges[k])), int(np.searchsorted(np.rad2deg(az_grid), azimuth_deg))


def _radarhd_reference(cube: np.ndarray, threshold: float = 0.05, max_range: float = 21.59) -> np.ndarray:
    """Independent, loop-based transcription of RadarHD's fft_2d -> threshold -> create_image_polar."""
    tx0, tx2 = cube[0].astype(np.complex128), cube[2].astype(np.complex128)  # loop 0
    elements = np.concatenate([tx0, tx2], axis=0)  # (8, 512)
    spec = np.abs(np.fft.fftshift(np.fft.fft(np.fft.fft(elements, n=512, axis=1), n=64, axis=0), axes=0))  # (64, 512)
    sin_t = -2 * np.linspace(-0.5, 0.5, 64)
    cos_t = np.sqrt(1 - sin_t**2)
    rng = np.linspace(0, max_range, 512)
    keep = np.zeros_like(spec, dtype=bool)
    keep[:, 6:] = spec[:, 6:] >= threshold * spec[:, 6:].max()
    points = []
    for a_i, r_i in zip(*np.nonzero(keep)):
        x, y = rng[r_i] * cos_t[a_i], rng[r_i] * sin_t[a_i]
        r, az = np.sqrt(x**2 + y**2 + 0.0**2), np.rad2deg(np.arctan2(y, x))
        if 0 < r <= 10.8 and -70 <= az <= 70:
            points.append((r, az, 10 * np.log10(spec[a_i, r_i])))
    pts = np.array(points)
    value = (pts[:, 2] - pts[:, 2].min()) / (pts[:, 2].max() - pts[:, 2].min())
    image = np.zeros((256, 64))
    r_grid, a_grid = np.linspace(0, 10.8, 256), np.linspace(-90, 90, 64)
    for (r, az, _), v in zip(pts, value):
        i, j = np.argmax(r_grid >= r), np.argmax(a_grid >= az)
        if image[i, j] == 0 or v > image[i, j]:
            image[i, j] = v
    return (image * 255).astype(np.uint8)


def test_synthetic_phase_model(config: RadarConfig) -> None:
    """Beat tone at +S*tau; a left target delays the higher-index (left-most) virtual elements less."""
    cube = point_target_cube(config, [(3.0, np.deg2rad(20.0), 1000.0)], quantize=False)
    virtual = select_virtual_array(cube, config).astype(np.complex128)  # (8, 512)
    tone = np.angle(np.mean(virtual[0, 1:] * np.conj(virtual[0, :-1])))
    expected_tone = 2 * np.pi * config.slope_hz_per_s * (2 * 3.0 / 299_792_458) / config.sample_rate_hz
    assert tone == pytest.approx(expected_tone, rel=2e-3)
    step = np.angle(np.mean(virtual[1:, 0] * np.conj(virtual[:-1, 0])))
    assert step == pytest.approx(-np.pi * np.sin(np.deg2rad(20.0)), rel=0.03)
    with pytest.raises(SimulationError, match=r"targets\[0\]: range 30.0 m outside"):
        point_target_cube(config, [(30.0, 0.0, 1.0)])


@pytest.mark.parametrize("azimuth_deg", [-45.0, -30.0, -10.0, 10.0, 30.0, 45.0])
@pytest.mark.parametrize("range_m", [2.5, 7.3])
def test_point_target_lands_in_expected_pixel(config: RadarConfig, range_m: float, azimuth_deg: float) -> None:
    cube = point_target_cube(config, [(range_m, np.deg2rad(azimuth_deg), 2000.0)], noise_std=3.0, seed=1)
    heat = range_azimuth_magnitude(cube, config)
    ranges, sin_az = heatmap_axes(config)
    k, j = np.unravel_index(np.argmax(heat), heat.shape)
    assert abs(ranges[k] - range_m) <= 1.5 * config.range_resolution_m
    assert abs(j - np.argmin(np.abs(sin_az - np.sin(np.deg2rad(azimuth_deg))))) <= 1

    bev = radar_bev(cube, config)
    row, col = np.unravel_index(np.argmax(bev), bev.shape)
    exp_row, exp_col = _expected_pixel(config, range_m, azimuth_deg)
    assert bev[row, col] == 255
    assert abs(row - exp_row) <= 1 and abs(col - exp_col) <= 1
    assert (col > 32) == (azimuth_deg > 0)  # left (y > 0) is the right half of the image


def test_two_targets_merge_below_and_separate_above_resolution(config: RadarConfig) -> None:
    res = config.range_resolution_m
    base = 120 * res

    def peaks(second_m: float) -> int:
        cube = point_target_cube(config, [(base, 0.0, 1000.0), (second_m, 0.0, 1000.0)], quantize=False)
        profile = range_azimuth_magnitude(cube, config)[:, 32]
        inner = profile[1:-1]
        local_max = (inner > profile[:-2]) & (inner >= profile[2:]) & (inner > 0.5 * profile.max())
        return int(local_max.sum())

    assert peaks(base + 0.4 * res) == 1
    assert peaks(base + 3.0 * res) == 2


def test_light_threshold_keeps_and_drops(config: RadarConfig) -> None:
    res = config.range_resolution_m
    strong, weak = (80 * res, 0.0, 2000.0), (200 * res, 0.0, 2000.0 * 0.03)
    cube = point_target_cube(config, [strong, weak], quantize=False)
    weak_pixel = _expected_pixel(config, weak[0], 0.0)
    assert radar_bev(cube, config, threshold=0.05)[weak_pixel] == 0
    assert radar_bev(cube, config, threshold=0.02)[weak_pixel] > 0
    mask = light_threshold(range_azimuth_magnitude(cube, config), 0.05)
    assert not mask[:6].any() and mask[80, 31:34].all() and not mask[200].any()


def test_threshold_zero_keeps_every_in_image_cell(config: RadarConfig) -> None:
    cube = point_target_cube(config, [(4.0, 0.2, 500.0)], noise_std=20.0, seed=2)
    bev = radar_bev(cube, config, threshold=0.0)
    populated = np.zeros(256 * 64, dtype=bool)
    populated[polar_binning(config).pixels] = True
    populated = populated.reshape(256, 64)
    populated[:6] = False  # range bins 0..5 are dropped and bin into rows 0..5
    assert (bev > 0).sum() >= populated.sum() - 5  # the minimum cell maps to 0
    assert not bev[~populated].any()
    with pytest.raises(ConfigError, match="threshold: expected a fraction in"):
        radar_bev(cube, config, threshold=1.5)


def test_matches_an_independent_radarhd_transcription(config: RadarConfig) -> None:
    targets = [(1.7, -0.6, 800.0), (4.2, 0.1, 3000.0), (6.6, 0.7, 900.0), (9.9, -0.2, 1500.0), (15.0, 0.0, 5000.0)]
    cube = point_target_cube(config, targets, noise_std=30.0, seed=3)
    np.testing.assert_array_equal(radar_bev(cube, config), _radarhd_reference(cube))
    np.testing.assert_array_equal(radar_bev(cube, config, threshold=0.2), _radarhd_reference(cube, threshold=0.2))


def test_bev_format_and_populated_columns(config: RadarConfig) -> None:
    cube = point_target_cube(config, [(5.0, 0.3, 1000.0)], noise_std=10.0, seed=4)
    bev = radar_bev(cube, config)
    assert bev.shape == (256, 64) and bev.dtype == np.uint8 and bev.max() == 255
    flt = radar_bev_float(cube, config)
    assert flt.dtype == np.float32 and np.array_equal(flt, bev.astype(np.float32) / 255)
    cols = np.unique(polar_binning(config).pixels % 64)
    az = np.rad2deg(polar_axes(256, 64)[1])
    assert np.abs(az[cols]).max() <= 72 and 10 not in cols and 54 not in cols  # |az| <= 70 deg, sin-grid gaps
    assert not radar_bev(cube, config, threshold=0)[:6].any()
    assert polar_binning(config) is polar_binning(dataclasses.replace(config, name="same axis"))


@pytest.mark.skipif(not RADAR_PNGS.is_dir(), reason=f"RadarHD radar images not found at {RADAR_PNGS}")
def test_populated_pixels_match_real_radarhd_images(config: RadarConfig) -> None:
    from PIL import Image

    files = sorted(RADAR_PNGS.glob("R_*.png"))[:4000:40]
    seen = np.zeros((256, 64), dtype=bool)
    for path in files:
        seen |= np.asarray(Image.open(path)) > 0
    ours = np.zeros(256 * 64, dtype=bool)
    ours[polar_binning(config).pixels] = True
    ours = ours.reshape(256, 64)
    assert not (seen & ~ours).any()  # real images never light a pixel our table cannot reach
    assert set(np.flatnonzero(seen.any(axis=0))) == set(np.flatnonzero(ours.any(axis=0)))


def test_degenerate_frames(config: RadarConfig) -> None:
    zeros = np.zeros((192, 4, 512), dtype=np.complex64)
    assert not radar_bev(zeros, config).any()
    far_only = point_target_cube(config, [(18.0, 0.0, 3000.0)], quantize=False)
    assert not radar_bev(far_only, config, threshold=0.5).any()  # kept cells all beyond 10.8 m


def test_invalid_inputs(config: RadarConfig) -> None:
    cube = np.zeros((192, 4, 512), dtype=np.complex64)
    with pytest.raises(AdcFormatError, match=r"expected shape \(192, 4, 512\)"):
        radar_bev(cube[:, :3], config)
    bad = cube.copy()
    bad[2, 1, 0] = np.inf
    with pytest.raises(AdcFormatError, match="azimuth chirps contain NaN or infinite values"):
        radar_bev(bad, config)
    with pytest.raises(ConfigError, match="do not form one uniform 0.5 wl line"):
        radar_bev(cube, dataclasses.replace(config, azimuth_tx=(0, 1)))


def test_other_configs_use_physical_range_bins() -> None:
    config = dataclasses.replace(default_radar_config(), range_axis_max_m=None, num_loops=4)
    ranges, _ = heatmap_axes(config)
    assert ranges[100] == pytest.approx(100 * config.range_resolution_m)
    cube = point_target_cube(config, [(6.0, -0.4, 1500.0)], noise_std=2.0, seed=5)
    row, col = np.unravel_index(np.argmax(radar_bev(cube, config)), (256, 64))
    exp_row, exp_col = _expected_pixel(config, 6.0, np.rad2deg(-0.4))
    assert abs(row - exp_row) <= 1 and abs(col - exp_col) <= 1


REAL_ADC = Path(os.environ.get("RADARSFD_REAL_ADC", Path(__file__).resolve().parents[4] / "shared" / "real_adc"))


@pytest.mark.skipif(not (REAL_ADC / "iwr6843_dca1000" / "adc_data.bin").is_file(), reason=f"no capture at {REAL_ADC}")
def test_real_iwr6843_frame_to_bev() -> None:
    from radarsfd_core.radar.adc import cube_from_dca1000
    from radarsfd_core.radar.config import radar_config_from_mmwave_json

    capture = REAL_ADC / "iwr6843_dca1000"
    config = radar_config_from_mmwave_json(capture / "mmwaveDevice.mmwave.json")
    bev = radar_bev(cube_from_dca1000((capture / "adc_data.bin").read_bytes(), config), config)
    reachable = np.zeros(256 * 64, dtype=bool)
    reachable[polar_binning(config).pixels] = True
    assert bev.max() == 255 and (bev > 0).sum() > 100
    assert not bev.reshape(-1)[~reachable].any()
