"""2-D cell-averaging CFAR: the classical baseline the RadarSFD paper compares against.

Conventions:

- Input: the range-azimuth power averaged non-coherently over the first ``loops`` TDM loops
  (default 8). One chirp per TX, as RadarHD images use, leaves Rayleigh-distributed noise
  whose log spreads so widely that a 5 dB log-CFAR flags ~0.4 % of pure-noise cells;
  averaging 8 loops (a few ms) steadies the floor; ``loops=1`` is the single-chirp variant.
- Works in "RadarHD dB", ``10 log10(magnitude)`` of the range-azimuth heatmap (magnitude, not
  power: RadarHD's own CFAR option and its images use this unit, and the paper's 5 dB
  threshold is quoted in it). A cell is a detection when it exceeds the mean of its training
  cells by ``threshold_db`` (log-domain CA-CFAR, as RadarHD's range-only CFAR does).
- Windows are ``(range, azimuth)`` half-widths: ``guard`` cells either side are excluded,
  ``training`` cells beyond them are averaged. Computed with two separable box filters
  (``scipy.ndimage.uniform_filter``), so the cost does not grow with the window.
- Edges: on the heatmap the azimuth FFT is periodic in sin(az), so azimuth wraps; range
  reflects. On a BEV image both axes reflect.
- Outputs are polar BEVs ``(256, 64)`` uint8 with 255 at detections (RadarHD evaluation turns
  every pixel > 1 into a point).
"""

from __future__ import annotations

import math

import numpy as np
from scipy import ndimage

from radarsfd_core.radar.adc import validate_cube
from radarsfd_core.errors import AdcFormatError, BevFormatError, ConfigError
from radarsfd_core.radar.geometry import N_RANGE, RADAR_AZ_BINS, check_polar_image
from radarsfd_core.radar.preprocess import (
    LIGHT_THRESHOLD,
    SKIP_RANGE_BINS,
    angle_fft,
    bin_to_polar,
    range_fft,
    select_virtual_arrays,
)
from radarsfd_core.radar.config import RadarConfig

__all__ = [
    "CFAR_THRESHOLD_DB",
    "DEFAULT_GUARD_CELLS",
    "DEFAULT_LOOPS",
    "DEFAULT_TRAINING_CELLS",
    "RADARHD_BEV_DB_SPAN",
    "ca_cfar_2d",
    "cfar_bev",
    "cfar_detections",
    "cfar_from_bev",
    "integrated_magnitude",
]

#: detection threshold above the local mean, RadarHD dB (RadarSFD paper: 5 dB)
CFAR_THRESHOLD_DB = 5.0
#: guard half-widths (range, azimuth) in cells
DEFAULT_GUARD_CELLS = (2, 2)
#: training half-widths (range, azimuth) beyond the guard cells
DEFAULT_TRAINING_CELLS = (8, 4)
#: dB spread of one RadarHD image: kept cells lie within 0.05..1 x the frame maximum, so
#: 255 grey levels span at most 10 log10(1 / 0.05) = 13.01 dB
#: TDM loops integrated non-coherently before CFAR
DEFAULT_LOOPS = 8
RADARHD_BEV_DB_SPAN = 10.0 * math.log10(1.0 / LIGHT_THRESHOLD)
_DETECTION = 255


def _check_window(name: str, value: tuple[int, int]) -> tuple[int, int]:
    """Half-widths must be two non-negative integers."""
    try:
        pair = tuple(int(v) for v in value)
    except (TypeError, ValueError):
        raise ConfigError(f"{name}: expected (range, azimuth) cell counts, got {value!r}") from None
    if len(pair) != 2 or min(pair) < 0 or any(int(v) != v for v in value):
        raise ConfigError(f"{name}: expected two non-negative integers, got {value!r}")
    return pair  # type: ignore[return-value]


def ca_cfar_2d(
    level_db: np.ndarray,
    guard: tuple[int, int] = DEFAULT_GUARD_CELLS,
    training: tuple[int, int] = DEFAULT_TRAINING_CELLS,
    threshold_db: float = CFAR_THRESHOLD_DB,
    mode: tuple[str, str] = ("reflect", "wrap"),
) -> np.ndarray:
    """Boolean detections of a 2-D array of dB levels: cell - mean(training ring) > threshold_db."""
    g, t = _check_window("guard", guard), _check_window("training", training)
    if t == (0, 0):
        raise ConfigError(f"training: needs at least one training cell, got {training!r}")
    if not math.isfinite(threshold_db):
        raise ConfigError(f"threshold_db: expected a finite number, got {threshold_db!r}")
    x = np.asarray(level_db, dtype=np.float64)
    if x.ndim != 2:
        raise ConfigError(f"level_db: expected a 2-D array, got shape {x.shape}")
    inner = tuple(2 * gi + 1 for gi in g)
    outer = tuple(2 * (gi + ti) + 1 for gi, ti in zip(g, t))
    n_inner, n_outer = math.prod(inner), math.prod(outer)
    sum_outer = ndimage.uniform_filter(x, size=outer, mode=mode) * n_outer
    sum_inner = ndimage.uniform_filter(x, size=inner, mode=mode) * n_inner
    noise = (sum_outer - sum_inner) / (n_outer - n_inner)
    return x - noise > threshold_db


def integrated_magnitude(cube: np.ndarray, config: RadarConfig, loops: int = DEFAULT_LOOPS) -> np.ndarray:
    """float64 ``(range_bins, 64)`` sqrt of the range-azimuth power averaged over the first ``loops`` loops.

    Same stages as :func:`radarsfd_core.radar.preprocess.range_azimuth_magnitude`, which is the ``loops=1`` case.
    """
    if isinstance(loops, bool) or not isinstance(loops, int) or not 1 <= loops <= config.num_loops:
        raise ConfigError(f"loops: expected an integer in 1..{config.num_loops}, got {loops!r}")
    cube = validate_cube(cube, config, check_finite=False)
    virtual = select_virtual_arrays(cube, config, range(loops))  # [L, 8, S]
    if not np.all(np.isfinite(virtual)):
        raise AdcFormatError("cube: the azimuth chirps contain NaN or infinite values")
    spectrum = angle_fft(range_fft(virtual))  # [L, S, 64]
    power = (spectrum.real.astype(np.float64) ** 2 + spectrum.imag.astype(np.float64) ** 2).mean(axis=0)
    return np.sqrt(power)


def cfar_detections(
    cube: np.ndarray,
    config: RadarConfig,
    guard: tuple[int, int] = DEFAULT_GUARD_CELLS,
    training: tuple[int, int] = DEFAULT_TRAINING_CELLS,
    threshold_db: float = CFAR_THRESHOLD_DB,
    loops: int = DEFAULT_LOOPS,
) -> np.ndarray:
    """Boolean ``(range_bins, 64)`` CA-CFAR detections on the heatmap; the first 6 range bins never detect."""
    magnitude = integrated_magnitude(cube, config, min(loops, config.num_loops))  # [R, 64]
    level_db = 10.0 * np.log10(np.maximum(magnitude, np.finfo(np.float32).tiny))
    hits = ca_cfar_2d(level_db, guard, training, threshold_db, mode=("reflect", "wrap"))
    hits[:SKIP_RANGE_BINS] = False
    return hits


def cfar_bev(
    cube: np.ndarray,
    config: RadarConfig,
    guard: tuple[int, int] = DEFAULT_GUARD_CELLS,
    training: tuple[int, int] = DEFAULT_TRAINING_CELLS,
    threshold_db: float = CFAR_THRESHOLD_DB,
    loops: int = DEFAULT_LOOPS,
) -> np.ndarray:
    """uint8 ``(256, 64)`` BEV, 255 where a CFAR detection bins (same table as :func:`radar_bev`).

    ``loops`` is capped at the config's loop count.
    """
    hits = cfar_detections(cube, config, guard, training, threshold_db, loops)
    return (bin_to_polar(hits.astype(np.float64), config) * _DETECTION).astype(np.uint8)


def cfar_from_bev(
    bev: np.ndarray,
    guard: tuple[int, int] = DEFAULT_GUARD_CELLS,
    training: tuple[int, int] = DEFAULT_TRAINING_CELLS,
    threshold_db: float = CFAR_THRESHOLD_DB,
    db_span: float = RADARHD_BEV_DB_SPAN,
) -> np.ndarray:
    """CA-CFAR on a radar BEV that is already an image (RadarHD ``R_*.png`` or :func:`radar_bev`).

    A pixel ``v`` is ``(dB - dB_min) / (dB_max - dB_min) * 255`` of its frame; that span is
    unknown per frame but at most ``db_span`` (13.01 dB for threshold 0.05), and reaches it
    whenever the frame maximum is in the image and some kept cell sits at the threshold, which
    holds for ordinary frames. So ``v * db_span / 255`` is used as dB above the threshold level;
    empty pixels (cells below the light threshold) count as 0 dB, the most they can be.
    """
    img = check_polar_image(bev, "bev", n_az=RADAR_AZ_BINS)
    if img.dtype != np.uint8:
        raise BevFormatError(f"bev: expected a uint8 image (0..255), got dtype {img.dtype}")
    if not (math.isfinite(db_span) and db_span > 0):
        raise ConfigError(f"db_span: expected a positive number of dB, got {db_span!r}")
    level_db = img.astype(np.float64) * (db_span / 255.0)
    hits = ca_cfar_2d(level_db, guard, training, threshold_db, mode=("reflect", "reflect"))
    hits &= img > 0
    out = np.zeros((N_RANGE, RADAR_AZ_BINS), dtype=np.uint8)
    out[hits] = _DETECTION
    return out
