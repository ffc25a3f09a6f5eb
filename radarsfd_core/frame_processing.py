"""The one per-frame core: radar frame -> densified BEV -> points, confidence, occupancy.

The ROS node (``radarsfd_ros.densify_node``), the bag replay (:mod:`radarsfd_core.eval.replay`)
and ``radarsfd evaluate`` all call :class:`FrameProcessor`; only the frame source differs.

Stages of :meth:`FrameProcessor.process_adc` (each timed, milliseconds, in :class:`FrameTimings`)::

    cube (chirp, rx, sample) complex64
      -> preprocess   radar_bev()                       uint8 (256, 64)  RadarHD R_*.png
      -> inference    InferenceBackend.__call__()       float (256, 512) bev, spread in [0, 1]  (ONNX Runtime or torch)
      -> postprocess  postprocess.postprocess()          threshold -> polar_uint8, points, intensity, occupancy

:meth:`FrameProcessor.densify_bev` starts at the radar BEV (a RadarHD PNG or a heatmap topic).

Conventions (geometry's, written once there): polar images have rows = range
``linspace(0, 10.8, 256)`` m and columns = azimuth ``linspace(-90, 90, W)`` deg, column 0 = right
(y < 0); points are REP-103 (x forward, y left, z up) in the sensor frame, metres, z = 0 (the
model sees a 2-D BEV). A BEV pixel strictly above the point threshold is a point.

Confidence (the published ``intensity``) and occupancy are defined in :mod:`radarsfd_core.postprocess`.
The occupancy grid's field of view defaults to the radar's (+-:data:`geometry.AZIMUTH_LIMIT_DEG`,
what preprocessing keeps): cells it cannot see are unknown (-1), not free.
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple, Sequence

import numpy as np

from radarsfd_core.defaults import resolve_model_dir
from radarsfd_core.errors import BevFormatError, ConfigError
from radarsfd_core.model.backends import BACKENDS, InferenceBackend, check_backend, load_backend
from radarsfd_core.model.precision import DEFAULT_PRECISION, PRECISIONS
from radarsfd_core.postprocess import OCCUPIED_MIN, confidence_from_ensemble, occupancy_probability, postprocess
from radarsfd_core.radar.geometry import (
    AZIMUTH_LIMIT_DEG,
    N_RANGE,
    RADAR_AZ_BINS,
    RANGE_MAX_M,
    OccupancyGridArray,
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
    "BatchFrame",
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
    #: the threshold at 10.8 m of a ramp from point_threshold at 0 m; None = constant point_threshold
    point_threshold_far: float | None = None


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


class BatchFrame(NamedTuple):
    """One frame of :meth:`FrameProcessor.process_batch`: an ADC cube (with its radar's config) or a radar BEV."""

    kind: str  # "adc": complex cube (chirp, rx, sample); "bev": radar BEV (256, 64), uint8 or float 0..1
    data: np.ndarray
    radar_config: RadarConfig | None = None  # an ADC cube's radar; None = the processor's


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
        point_threshold_far=None if settings.point_threshold_far is None else _check_float(
            "point_threshold_far", settings.point_threshold_far, 0.0, 1.0, hi_open=True),
    )


def _radar_uint8(radar: np.ndarray) -> np.ndarray:
    """A checked radar BEV as the uint8 image ``FrameResult.radar_bev`` holds (floats 0..1 rounded)."""
    return radar if radar.dtype == np.uint8 else np.rint(radar * 255.0).astype(np.uint8)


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
        point_threshold: BEV value a pixel must exceed to be a point; None = the model's, for the
            setting in use (``PipelineConfig.threshold_for``: a K-sample mean has its own).
        point_threshold_far: the threshold at 10.8 m of a ramp from ``point_threshold`` at 0 m
            (linear in range); None = the model's ramp while the threshold is the model's
            (``PipelineConfig.threshold_far_for``), else a constant ``point_threshold``.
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
        point_threshold_far: float | None = None,
        light_threshold: float = LIGHT_THRESHOLD,
        occupancy_resolution_m: float = 0.05,
        occupancy_extent_m: float = RANGE_MAX_M,
        field_of_view_deg: float = 2 * AZIMUTH_LIMIT_DEG,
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
            point_threshold_far=point_threshold_far,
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
        steps = cfg.num_inference_steps if steps is None else steps
        samples = cfg.ensemble_size if samples is None else samples
        #: True while the threshold is the model's: it then follows steps / samples (``threshold_for``)
        self._threshold_from_model = point_threshold is None
        #: True while a far threshold was given: it then stays until set to None
        self._far_given = point_threshold_far is not None
        if point_threshold_far is None and point_threshold is None:
            point_threshold_far = cfg.threshold_far_for(steps, samples)
        self._settings = _validated(FrameSettings(
            steps=steps,
            samples=samples,
            seed=seed,
            point_threshold=cfg.threshold_for(steps, samples) if point_threshold is None else point_threshold,
            light_threshold=light_threshold,
            occupancy_resolution_m=occupancy_resolution_m,
            occupancy_extent_m=occupancy_extent_m,
            field_of_view_deg=field_of_view_deg,
            torch_threads=0 if torch_threads is None else torch_threads,
            point_threshold_far=point_threshold_far,
        ))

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
        return self._resolve(changes)[0]

    def update(self, **changes: Any) -> FrameSettings:
        """Validate all ``changes``, then apply them together (a frame in flight keeps its settings).

        ``point_threshold=None`` returns to the model's threshold, which then follows ``steps`` /
        ``samples`` (the model's per-setting threshold where it has one), its ramp with it;
        ``point_threshold_far=None`` returns to the model's ramp while the threshold is the
        model's, else to a constant threshold.
        """
        self._settings, self._threshold_from_model, self._far_given = self._resolve(changes)
        return self._settings

    def _resolve(self, changes: dict[str, Any]) -> tuple[FrameSettings, bool, bool]:
        unknown = sorted(set(changes) - set(FrameSettings._fields))
        if unknown:
            raise ConfigError(f"settings: unknown {unknown}; known: {list(FrameSettings._fields)}")
        changes = dict(changes)
        from_model, far_given = self._threshold_from_model, self._far_given
        if "point_threshold" in changes:
            from_model = changes["point_threshold"] is None
        if "point_threshold_far" in changes:
            far_given = changes["point_threshold_far"] is not None
        if from_model or not far_given:
            merged = self._settings._replace(**{k: v for k, v in changes.items()
                                                if k not in ("point_threshold", "point_threshold_far")})
            _check_int("steps", merged.steps, 1, MAX_STEPS)
            _check_int("samples", merged.samples, 1, MAX_SAMPLES)
            cfg = self.pipeline.config
            if from_model:
                changes["point_threshold"] = cfg.threshold_for(merged.steps, merged.samples)
            if not far_given:
                changes["point_threshold_far"] = cfg.threshold_far_for(merged.steps, merged.samples) if from_model else None
        return _validated(self._settings._replace(**changes)), from_model, far_given

    # ------------------------------------------------------------------ frames
    def process_adc(self, cube: np.ndarray) -> FrameResult:
        """One ADC cube ``(chirp, rx, sample)`` -> :class:`FrameResult`.

        The cube is checked once, by the preprocessing that reads it (``radar_bev``: dtype, shape,
        finite azimuth chirps), raising AdcFormatError.
        """
        return self._densify_one(BatchFrame("adc", cube))

    def densify_bev(self, radar: np.ndarray) -> FrameResult:
        """One radar BEV ``(256, 64)``, uint8 0..255 or float 0..1 -> :class:`FrameResult`.

        A float input goes to the model unchanged; ``FrameResult.radar_bev`` holds it rounded to uint8.
        """
        return self._densify_one(BatchFrame("bev", radar))

    def densify_bev_batch(self, radars: np.ndarray) -> list[FrameResult]:
        """Radar BEVs ``(B, 256, 64)`` -> one :class:`FrameResult` each, in one model call where it can.

        :meth:`process_batch` of BEV frames (its rules on when one call is made).
        """
        arr = np.asarray(radars)
        if arr.ndim != 3 or len(arr) == 0:
            raise BevFormatError(f"radars: expected a non-empty batch (B, {N_RANGE}, {RADAR_AZ_BINS}), got shape {arr.shape}")
        return self.process_batch([BatchFrame("bev", radar) for radar in arr])

    def can_batch(self) -> bool:
        """Whether several frames go through the model in one call with the current settings.

        Only when sampling draws no noise (K = 1 from x_T = 0, or a regressor): every frame then
        gets what it gets alone (bit for bit with ONNX Runtime; torch's batched convolutions may
        differ by ~1e-6). An ensemble seeds every frame's draws with ``seed``, which one batched
        draw cannot.
        """
        cfg = self.pipeline.config
        return cfg.mode == "regressor" or (cfg.init_noise == "zero" and self._settings.samples == 1)

    def process_batch(self, frames: Sequence[BatchFrame], *, return_errors: bool = False
                      ) -> list[FrameResult | ValueError]:
        """Frames of one or several radars -> one :class:`FrameResult` each, in one model call where it can.

        Each frame is preprocessed on its own (an ADC cube with its own radar config, default the
        processor's), then all go through the model together when :meth:`can_batch`, else one by
        one. A frame's ``inference_ms`` is its share of the batch call. A malformed frame raises
        (AdcFormatError / BevFormatError naming it); with ``return_errors`` its slot holds that
        error instead and the other frames still go through (several radars: one radar's bad
        frame costs the others nothing).
        """
        if not frames:
            raise BevFormatError("frames: expected at least one frame")
        s = self._settings
        prepared: list[tuple[np.ndarray, np.ndarray, float] | ValueError] = []
        for frame in frames:
            try:
                prepared.append(self.preprocess(frame, s))
            except ValueError as exc:
                if not return_errors:
                    raise
                prepared.append(exc)
        good = [p for p in prepared if not isinstance(p, ValueError)]
        if len(good) <= 1 or not self.can_batch():
            results = iter([self._densify(*p, s) for p in good])
        else:
            t1 = time.perf_counter()
            bev, spread, t2 = self._infer(np.stack([m for m, _, _ in good]), s)
            share_ms = (t2 - t1) * 1e3 / len(good)
            results = iter([self._publish(u8, b, sp, s, pre_ms, share_ms, time.perf_counter(), pre_ms + share_ms)
                            for (_, u8, pre_ms), b, sp in zip(good, bev, spread)])
        return [p if isinstance(p, ValueError) else next(results) for p in prepared]

    def preprocess(self, frame: BatchFrame, settings: FrameSettings | None = None) -> tuple[np.ndarray, np.ndarray, float]:
        """``(model input, radar BEV as uint8, preprocess ms)`` of one frame; raises on a malformed one."""
        s = self._settings if settings is None else settings
        t0 = time.perf_counter()
        if frame.kind == "adc":
            bev = radar_bev(frame.data, frame.radar_config or self.radar_config, threshold=s.light_threshold)
            return bev, bev, (time.perf_counter() - t0) * 1e3
        if frame.kind != "bev":
            raise BevFormatError(f"frame kind: expected 'adc' or 'bev', got {frame.kind!r}")
        arr = check_radar_bev(frame.data)
        return arr, _radar_uint8(arr), 0.0

    def _infer(self, model_input: np.ndarray, s: FrameSettings) -> tuple[np.ndarray, np.ndarray, float]:
        """The model call in the configured threads: float32 bev, spread and the time it ended."""
        if s.torch_threads and self.pipeline.name == "torch":  # ONNX Runtime got its threads at load; no torch there
            import torch

            if torch.get_num_threads() != s.torch_threads:
                torch.set_num_threads(s.torch_threads)
        out = self.pipeline(model_input, steps=s.steps, samples=s.samples, seed=s.seed)
        bev = np.asarray(out.bev, dtype=np.float32)
        spread = np.asarray(out.spread, dtype=np.float32)
        return bev, spread, time.perf_counter()

    def _densify_one(self, frame: BatchFrame) -> FrameResult:
        """One frame alone: preprocess, model, post-process (the path of process_adc / densify_bev)."""
        s = self._settings
        t0 = time.perf_counter()
        return self._densify(*self.preprocess(frame, s), s, t0)

    def _densify(self, model_input: np.ndarray, radar_uint8: np.ndarray, preprocess_ms: float, s: FrameSettings,
                 t0: float | None = None) -> FrameResult:
        """Model and post-processing of one preprocessed frame (``t0``: when its preprocessing began)."""
        t1 = time.perf_counter()
        t0 = t1 - preprocess_ms / 1e3 if t0 is None else t0
        bev, spread, t2 = self._infer(model_input, s)
        return self._publish(radar_uint8, bev, spread, s, preprocess_ms, (t2 - t1) * 1e3, t2, (t2 - t0) * 1e3)

    def _publish(self, radar_uint8: np.ndarray, bev: np.ndarray, spread: np.ndarray, s: FrameSettings,
                 preprocess_ms: float, inference_ms: float, t_post: float, before_post_ms: float) -> FrameResult:
        """Post-process one BEV into the :class:`FrameResult` (``t_post``: when post-processing began)."""
        post = postprocess(bev, spread, s.point_threshold, s.occupancy_resolution_m, s.occupancy_extent_m,
                           s.field_of_view_deg, self.pipeline.config.confidence_map_for(s.steps, s.samples),
                           threshold_far=s.point_threshold_far)
        postprocess_ms = (time.perf_counter() - t_post) * 1e3
        timings = FrameTimings(
            preprocess_ms=preprocess_ms,
            inference_ms=inference_ms,
            postprocess_ms=postprocess_ms,
            total_ms=before_post_ms + postprocess_ms,
        )
        return FrameResult(
            radar_bev=radar_uint8, bev=bev, spread=spread, polar_uint8=post.polar_uint8, points=post.points,
            intensity=post.intensity, occupancy=post.occupancy, timings=timings, settings=s,
        )
