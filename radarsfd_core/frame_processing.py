"""The one per-frame core: radar frame -> densified BEV -> points, confidence, occupancy.

The ROS node (``radarsfd_ros.densify_node``), the bag replay (:mod:`radarsfd_core.eval.replay`)
and ``radarsfd evaluate`` all call :class:`FrameProcessor`; only the frame source differs.

Stages of :meth:`FrameProcessor.process_adc` (each timed, milliseconds, in :class:`FrameTimings`)::

    cube (chirp, rx, sample) complex64
      -> preprocess   radar_bev()                       uint8 (256, 64)  RadarHD R_*.png
      -> inference    InferenceBackend.__call__()       float (256, 512) bev, spread in [0, 1]  (ONNX Runtime or torch)
      -> postprocess  threshold -> polar_uint8, points, intensity, occupancy

:meth:`FrameProcessor.densify_bev` starts at the radar BEV (a RadarHD PNG or a heatmap topic).

Conventions (geometry's, written once there): polar images have rows = range
``linspace(0, 10.8, 256)`` m and columns = azimuth ``linspace(-90, 90, W)`` deg, column 0 = right
(y < 0); points are REP-103 (x forward, y left, z up) in the sensor frame, metres, z = 0 (the
model sees a 2-D BEV). A BEV pixel strictly above the point threshold is a point.

Confidence (the published ``intensity``): the ensemble mean times one minus the normalised
ensemble spread, ``bev * (1 - spread / 0.5)`` clipped to [0, 1]. 0.5 is the largest standard
deviation values in [0, 1] can have (half the samples 0, half 1), so a pixel the K samples
agree on keeps its value and one they split on evenly gets 0. With K = 1 it is the BEV value.

Occupancy: the BEV is mapped to a probability whose 0.5 sits at the point threshold
(``0.5 * bev / thr`` below it, ``0.5 + 0.5 * (bev - thr) / (1 - thr)`` above, and at least
:data:`OCCUPIED_MIN` on every point cell), then :func:`geometry.occupancy_from_polar` rasterises
it: every cell holding a point reads occupied (> 50), every other cell in the field of view and
range reads free-ish (<= 50), everything outside is unknown (-1).
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from radarsfd_core.defaults import resolve_model_dir
from radarsfd_core.errors import ConfigError
from radarsfd_core.model.backends import BACKENDS, InferenceBackend, check_backend, load_backend
from radarsfd_core.model.precision import DEFAULT_PRECISION, PRECISIONS
from radarsfd_core.radar.geometry import (
    LIDAR_AZ_BINS,
    N_RANGE,
    RADAR_AZ_BINS,
    RANGE_MAX_M,
    OccupancyGridArray,
    occupancy_from_polar,
    polar_axes,
)
from radarsfd_core.radar.bev_input import check_radar_bev
from radarsfd_core.radar.preprocess import LIGHT_THRESHOLD, radar_bev
from radarsfd_core.radar.config import RadarConfig, default_radar_config

if TYPE_CHECKING:  # torch is imported only when a model is loaded
    from radarsfd_core.model.pipelines.radarsfd_pipeline import RadarSFDPipeline

__all__ = [
    "BACKENDS",
    "DTYPES",
    "MAX_SAMPLES",
    "MAX_STEPS",
    "MAX_TORCH_THREADS",
    "OCCUPIED_MIN",
    "FrameProcessor",
    "FrameResult",
    "FrameSettings",
    "FrameTimings",
    "confidence_from_ensemble",
    "occupancy_probability",
]

#: inference precisions (``auto``: bf16 only where the hardware has it, :mod:`radarsfd_core.model.precision`)
DTYPES = PRECISIONS
#: upper bounds of the runtime settings (a DDIM run of more steps only costs time)
MAX_STEPS = 100
MAX_SAMPLES = 32
MAX_TORCH_THREADS = 64
#: occupancy probability given at least to a cell holding a point (reads as 51 %, "occupied")
OCCUPIED_MIN = 0.51
#: the largest standard deviation of values in [0, 1]
_MAX_SPREAD = 0.5


class FrameSettings(NamedTuple):
    """Per-frame settings; all runtime-changeable through :meth:`FrameProcessor.update`."""

    steps: int  # DDIM steps
    samples: int  # ensemble size K
    seed: int  # seeds every frame's draws (same frame, same seed -> same output)
    point_threshold: float  # BEV value (0..1) a pixel must exceed to become a point
    light_threshold: float  # preprocessing: keep radar cells >= this fraction of the frame maximum
    occupancy_resolution_m: float
    occupancy_extent_m: float
    field_of_view_deg: float  # occupancy: cells outside +-fov/2 are unknown
    torch_threads: int  # intra-op threads of the calling thread; 0 leaves torch's default


class FrameTimings(NamedTuple):
    """Wall time of each stage, milliseconds (preprocess is 0 when starting from a BEV)."""

    preprocess_ms: float
    inference_ms: float
    postprocess_ms: float
    total_ms: float


class FrameResult(NamedTuple):
    """Everything one frame produces; arrays are polar ``(range, azimuth)`` unless noted."""

    radar_bev: np.ndarray  # uint8 (256, 64), the model's input as a RadarHD image
    bev: np.ndarray  # float32 (256, 512), ensemble mean in [0, 1]
    spread: np.ndarray  # float32 (256, 512), ensemble standard deviation (0 for K = 1)
    polar_uint8: np.ndarray  # uint8 (256, 512): 255 where bev > threshold, else 0 (what the metric scores)
    points: np.ndarray  # float32 (N, 3) x, y, z metres, sensor frame, z = 0, polar row-major order
    intensity: np.ndarray  # float32 (N,) confidence in [0, 1] of each point
    occupancy: OccupancyGridArray  # int8 [rows = y, cols = x], origin = corner of cell (0, 0)
    timings: FrameTimings
    settings: FrameSettings  # what this frame was computed with


def confidence_from_ensemble(bev: np.ndarray, spread: np.ndarray) -> np.ndarray:
    """``bev * (1 - spread / 0.5)`` clipped to [0, 1], float32 (module docstring)."""
    conf = np.asarray(bev, dtype=np.float32) * (1.0 - np.asarray(spread, dtype=np.float32) / _MAX_SPREAD)
    return np.clip(conf, 0.0, 1.0).astype(np.float32, copy=False)


def occupancy_probability(bev: np.ndarray, threshold: float) -> np.ndarray:
    """Map BEV values to occupancy probability with 0.5 at ``threshold`` (module docstring)."""
    bev = np.asarray(bev, dtype=np.float32)
    above = bev > threshold
    low = 0.5 * bev / threshold if threshold > 0 else np.zeros_like(bev)
    high = np.maximum(0.5 + 0.5 * (bev - threshold) / (1.0 - threshold), OCCUPIED_MIN)
    return np.clip(np.where(above, high, low), 0.0, 1.0).astype(np.float32)


def _check_int(name: str, value: Any, lo: int, hi: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise ConfigError(f"{name}: expected an integer in [{lo}, {hi}], got {value!r}")
    if not lo <= int(value) <= hi:
        raise ConfigError(f"{name}: expected an integer in [{lo}, {hi}], got {value}")
    return int(value)


def _check_float(name: str, value: Any, lo: float, hi: float, lo_open: bool = False, hi_open: bool = False) -> float:
    interval = f"{'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ConfigError(f"{name}: expected a number in {interval}, got {value!r}")
    v = float(value)
    ok = math.isfinite(v) and (v > lo if lo_open else v >= lo) and (v < hi if hi_open else v <= hi)
    if not ok:
        raise ConfigError(f"{name}: expected a number in {interval}, got {value}")
    return v


def _validated(settings: FrameSettings) -> FrameSettings:
    """Check every field; returns the settings with normalised types."""
    return FrameSettings(
        steps=_check_int("steps", settings.steps, 1, MAX_STEPS),
        samples=_check_int("samples", settings.samples, 1, MAX_SAMPLES),
        seed=_check_int("seed", settings.seed, 0, 2**31 - 1),
        point_threshold=_check_float("point_threshold", settings.point_threshold, 0.0, 1.0, hi_open=True),
        light_threshold=_check_float("light_threshold", settings.light_threshold, 0.0, 1.0),
        occupancy_resolution_m=_check_float("occupancy_resolution_m", settings.occupancy_resolution_m, 0.0, 1.0, lo_open=True),
        occupancy_extent_m=_check_float("occupancy_extent_m", settings.occupancy_extent_m, 0.0, RANGE_MAX_M, lo_open=True),
        field_of_view_deg=_check_float("field_of_view_deg", settings.field_of_view_deg, 0.0, 180.0, lo_open=True),
        torch_threads=_check_int("torch_threads", settings.torch_threads, 0, MAX_TORCH_THREADS),
    )


class FrameProcessor:
    """Densify radar frames with one loaded RadarSFD pipeline.

    Args:
        model: a model directory (``RadarSFDPipeline.save_pretrained`` layout), an already built
            pipeline, or None for the shipped model (:func:`defaults.default_model_dir`).
        radar_config: the radar whose ADC cubes :meth:`process_adc` receives (default: RadarHD's
            AWR1843BOOST).
        steps, samples: DDIM steps and ensemble size; None = the model's recommendation.
        seed: seeds each frame's sampling; the same frame and seed give the same output.
        backend: ``auto`` (ONNX Runtime graphs when present and valid, else torch with one warning),
            ``torch`` or ``onnxruntime`` (:mod:`radarsfd_core.model.backends`), when loading from a directory.
        device: ``cpu``, ``cuda``, ``cuda:1`` when loading from a directory.
        dtype: ``auto`` (bf16 only on hardware with native bf16, else float32), ``float32``, or
            ``bfloat16`` (torch bf16 autocast, fp32 weights).
        torch_threads: intra-op threads, set in the thread that processes (0 / None: the engine's
            default); ONNX Runtime takes the value given here at start-up.
        point_threshold: BEV value a pixel must exceed to be a point; None = the model's.
        light_threshold: preprocessing threshold (fraction of the frame maximum, RadarHD 0.05).
        occupancy_resolution_m, occupancy_extent_m, field_of_view_deg: the occupancy grid.

    Raises:
        CheckpointError: the model directory is missing or corrupt.
        ConfigError: a setting is out of range or the device is unavailable.
    """

    def __init__(
        self,
        model: str | Path | RadarSFDPipeline | InferenceBackend | None = None,
        radar_config: RadarConfig | None = None,
        *,
        steps: int | None = None,
        samples: int | None = None,
        seed: int = 0,
        backend: str = "auto",
        device: str = "cpu",
        dtype: str = DEFAULT_PRECISION,
        torch_threads: int | None = None,
        point_threshold: float | None = None,
        light_threshold: float = LIGHT_THRESHOLD,
        occupancy_resolution_m: float = 0.05,
        occupancy_extent_m: float = RANGE_MAX_M,
        field_of_view_deg: float = 180.0,
    ):
        self.radar_config = radar_config if radar_config is not None else default_radar_config()
        if not isinstance(self.radar_config, RadarConfig):
            raise ConfigError(f"radar_config: expected a RadarConfig, got {type(self.radar_config).__name__}")
        # check the explicit settings before minutes of loading (None ones come from the model)
        _validated(FrameSettings(
            steps=1 if steps is None else steps, samples=1 if samples is None else samples, seed=seed,
            point_threshold=0.5 if point_threshold is None else point_threshold, light_threshold=light_threshold,
            occupancy_resolution_m=occupancy_resolution_m, occupancy_extent_m=occupancy_extent_m,
            field_of_view_deg=field_of_view_deg, torch_threads=0 if torch_threads is None else torch_threads,
        ))
        check_backend(backend)
        if dtype not in DTYPES:
            raise ConfigError(f"dtype: expected one of {list(DTYPES)}, got {dtype!r}")
        if model is None or isinstance(model, (str, Path)):
            self.model_dir: Path | None = resolve_model_dir(model)
            #: the inference backend (:class:`InferenceBackend`: ``.name``, ``.precision``, ``.config``)
            self.pipeline: InferenceBackend = load_backend(self.model_dir, backend, device, dtype, threads=torch_threads)
        elif isinstance(model, InferenceBackend):
            self.model_dir = None
            self.pipeline = model
        else:  # an in-memory RadarSFDPipeline
            from radarsfd_core.model.backends.torch_backend import TorchBackend

            self.model_dir = None
            self.pipeline = TorchBackend(model)
        cfg = self.pipeline.config
        self._settings = _validated(FrameSettings(
            steps=cfg.num_inference_steps if steps is None else steps,
            samples=cfg.ensemble_size if samples is None else samples,
            seed=seed,
            point_threshold=cfg.point_threshold if point_threshold is None else point_threshold,
            light_threshold=light_threshold,
            occupancy_resolution_m=occupancy_resolution_m,
            occupancy_extent_m=occupancy_extent_m,
            field_of_view_deg=field_of_view_deg,
            torch_threads=0 if torch_threads is None else torch_threads,
        ))
        self._ranges, self._azimuths = polar_axes(N_RANGE, LIDAR_AZ_BINS)

    # ------------------------------------------------------------------ settings
    @property
    def settings(self) -> FrameSettings:
        """The settings the next frame uses."""
        return self._settings

    @property
    def backend(self) -> InferenceBackend:
        """The loaded backend: ``.name`` is what ``backend`` resolved to (``torch`` / ``onnxruntime``)."""
        return self.pipeline

    @property
    def precision(self) -> str:
        """``float32`` or ``bfloat16``: what ``dtype`` resolved to."""
        return self.pipeline.precision

    @property
    def model_name(self) -> str:
        """The model directory's name, or the pipeline's class name for an in-memory pipeline."""
        if self.model_dir is not None:
            return self.model_dir.name
        return str(self.pipeline.config.info.get("name", type(self.pipeline).__name__))

    def validate(self, **changes: Any) -> FrameSettings:
        """The settings ``changes`` would give, checked but not applied (ConfigError on a bad one)."""
        unknown = sorted(set(changes) - set(FrameSettings._fields))
        if unknown:
            raise ConfigError(f"settings: unknown {unknown}; known: {list(FrameSettings._fields)}")
        return _validated(self._settings._replace(**changes))

    def update(self, **changes: Any) -> FrameSettings:
        """Validate all ``changes``, then apply them together (a frame in flight keeps its settings)."""
        self._settings = self.validate(**changes)
        return self._settings

    # ------------------------------------------------------------------ frames
    def process_adc(self, cube: np.ndarray) -> FrameResult:
        """One ADC cube ``(chirp, rx, sample)`` -> :class:`FrameResult`.

        The cube is checked once, by the preprocessing that reads it (``radar_bev``: dtype, shape,
        finite azimuth chirps), raising AdcFormatError.
        """
        s = self._settings
        t0 = time.perf_counter()
        bev = radar_bev(cube, self.radar_config, threshold=s.light_threshold)
        return self._densify(bev, bev, s, t0, (time.perf_counter() - t0) * 1e3)

    def densify_bev(self, radar: np.ndarray) -> FrameResult:
        """One radar BEV ``(256, 64)``, uint8 0..255 or float 0..1 -> :class:`FrameResult`.

        A float input goes to the model unchanged; ``FrameResult.radar_bev`` holds it rounded to uint8.
        """
        s = self._settings
        t0 = time.perf_counter()
        arr = check_radar_bev(radar)
        as_uint8 = arr if arr.dtype == np.uint8 else np.rint(arr * 255.0).astype(np.uint8)
        return self._densify(arr, as_uint8, s, t0, 0.0)

    def _densify(self, model_input: np.ndarray, radar_uint8: np.ndarray, s: FrameSettings, t0: float,
                 preprocess_ms: float) -> FrameResult:
        t1 = time.perf_counter()
        if s.torch_threads:
            import torch

            if torch.get_num_threads() != s.torch_threads:
                torch.set_num_threads(s.torch_threads)
        out = self.pipeline(model_input, steps=s.steps, samples=s.samples, seed=s.seed)
        bev = np.asarray(out.bev, dtype=np.float32)
        spread = np.asarray(out.spread, dtype=np.float32)
        t2 = time.perf_counter()

        mask = bev > s.point_threshold  # [256, 512]
        polar_uint8 = np.where(mask, 255, 0).astype(np.uint8)
        ri, ai = np.nonzero(mask)  # polar row-major order
        r, a = self._ranges[ri], self._azimuths[ai]
        points = np.zeros((len(ri), 3), dtype=np.float32)
        points[:, 0] = r * np.cos(a)
        points[:, 1] = r * np.sin(a)
        intensity = confidence_from_ensemble(bev[ri, ai], spread[ri, ai])
        occupancy = occupancy_from_polar(
            occupancy_probability(bev, s.point_threshold),
            resolution_m=s.occupancy_resolution_m,
            extent_m=s.occupancy_extent_m,
            field_of_view_deg=s.field_of_view_deg,
        )
        t3 = time.perf_counter()
        timings = FrameTimings(
            preprocess_ms=preprocess_ms,
            inference_ms=(t2 - t1) * 1e3,
            postprocess_ms=(t3 - t2) * 1e3,
            total_ms=(t3 - t0) * 1e3,
        )
        return FrameResult(
            radar_bev=radar_uint8, bev=bev, spread=spread, polar_uint8=polar_uint8, points=points,
            intensity=intensity, occupancy=occupancy, timings=timings, settings=s,
        )
