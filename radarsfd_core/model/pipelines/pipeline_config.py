"""The pipeline's settings as data, and the helpers every backend shares — without diffusers.

:class:`PipelineConfig` (``DIR/pipeline_config.json``), the sampling resolution, x_T, the radar input
check and the output type live here rather than in :mod:`.radarsfd_pipeline`, so the ONNX Runtime
backend (the default on CPUs) loads a model without importing diffusers and its models, which cost
about 5 CPU seconds at every start of a node, ``radarsfd evaluate`` or ``make demo``
(docs/evaluation.md). :mod:`.radarsfd_pipeline` re-exports the names it held before.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal, NamedTuple

import numpy as np

from radarsfd_core.errors import CheckpointError, ConfigError
from radarsfd_core.radar.bev_input import check_radar_bev
from radarsfd_core.radar.geometry import LIDAR_AZ_BINS, N_RANGE, RADAR_AZ_BINS, RANGE_MAX_M

if TYPE_CHECKING:
    import torch

    from radarsfd_core.postprocess import ConfidenceMap

__all__ = [
    "ALIGNMENTS",
    "LIDAR_SHAPE",
    "PIPELINE_CONFIG_NAME",
    "PipelineConfig",
    "RADAR_SHAPE",
    "RadarSFDOutput",
    "SCHEDULER_CONFIG_NAME",
    "check_radar_input",
    "confidence_map_from_entry",
    "initial_latents",
    "load_pipeline_config",
    "parse_setting_key",
    "radar_input_array",
    "read_scheduler_config",
    "resolve_sampling",
    "setting_key",
    "single_step_timestep",
    "write_pipeline_config",
    "zero_initial_latents",
]

#: radar alignment to the lidar latent grid (:mod:`radarsfd_core.model.models.conditioning`)
ALIGNMENTS = ("resize_bev", "resize_latent")
SCHEDULER_CONFIG_NAME = "scheduler_config.json"

PIPELINE_CONFIG_NAME = "pipeline_config.json"
RADAR_SHAPE = (N_RANGE, RADAR_AZ_BINS)
LIDAR_SHAPE = (N_RANGE, LIDAR_AZ_BINS)


@dataclass(frozen=True)
class PipelineConfig:
    """Recommended inference settings, stored as ``pipeline_config.json``.

    Frozen: a loaded model's settings cannot drift in memory; derive a changed copy with
    ``dataclasses.replace(config, point_threshold=...)`` and store it with :func:`write_pipeline_config`.
    """

    conditioning: Literal["concat", "cross_attn"] = "concat"
    alignment: Literal["resize_bev", "resize_latent"] = "resize_latent"
    #: DDIM steps (1 = single step at t = T)
    num_inference_steps: int = 1
    #: ensemble size K
    ensemble_size: int = 1
    #: ``gaussian`` x_T (sampling) or ``zero`` (deterministic single-step / regressor)
    init_noise: Literal["gaussian", "zero"] = "gaussian"
    #: a BEV pixel > point_threshold (0..1) becomes a point; chosen on validation by the trainer
    point_threshold: float = 0.5
    #: the threshold at 10.8 m of a ramp from ``point_threshold`` at 0 m (linear in range,
    #: ``geometry.point_threshold_rows``); None = constant. It belongs to ``point_threshold``: a
    #: setting with its own ``point_thresholds`` entry has its own far end (``point_thresholds_far``)
    point_threshold_far: float | None = None
    #: thresholds chosen on validation for other sampling settings, keyed ``"STEPSxK"`` (``"1x4"``):
    #: a K-sample mean is not near-binary like one sample, so its best cut differs
    point_thresholds: dict[str, float] = field(default_factory=dict)
    #: the far ends of those settings' ramps, keyed like ``point_thresholds`` (each key must have a
    #: ``point_thresholds`` entry, its threshold at 0 m); a setting without one keeps a constant
    point_thresholds_far: dict[str, float] = field(default_factory=dict)
    #: per sampling setting (``"STEPSxK"``), the validated map raw point confidence -> observed
    #: frequency of a lidar return within ``radius_m``: ``{"x": [...], "y": [...], "radius_m": 0.1}``,
    #: optionally one map per range band, ``"range_edges_m": [0, ..., 10.8]`` and ``"range_maps":
    #: [{"x": [...], "y": [...]}, ...]`` (``radarsfd calibrate-confidence``); a setting without one
    #: publishes the raw confidence
    confidence_maps: dict[str, dict[str, Any]] = field(default_factory=dict)
    #: ``diffusion`` or ``regressor`` (how the U-Net was trained; regressor forces 1 step, zero x_T)
    mode: Literal["diffusion", "regressor"] = "diffusion"
    prediction_type: str = "v_prediction"
    #: free-form provenance (training config name, step, validation scores)
    info: dict[str, Any] = field(default_factory=dict)

    def validate(self) -> "PipelineConfig":
        if self.conditioning not in ("concat", "cross_attn"):
            raise ConfigError(f"conditioning: expected 'concat' or 'cross_attn', got {self.conditioning!r}")
        if self.alignment not in ALIGNMENTS:
            raise ConfigError(f"alignment: expected one of {ALIGNMENTS}, got {self.alignment!r}")
        if self.init_noise not in ("gaussian", "zero"):
            raise ConfigError(f"init_noise: expected 'gaussian' or 'zero', got {self.init_noise!r}")
        if self.mode not in ("diffusion", "regressor"):
            raise ConfigError(f"mode: expected 'diffusion' or 'regressor', got {self.mode!r}")
        if int(self.num_inference_steps) < 1 or int(self.ensemble_size) < 1:
            raise ConfigError(
                f"num_inference_steps / ensemble_size: expected >= 1, got {self.num_inference_steps} / {self.ensemble_size}"
            )
        if not 0.0 <= float(self.point_threshold) < 1.0:
            raise ConfigError(f"point_threshold: expected in [0, 1), got {self.point_threshold}")
        far = self.point_threshold_far
        if far is not None and not _is_threshold(far):
            raise ConfigError(f"point_threshold_far: expected None or a number in [0, 1), got {far!r}")
        if not isinstance(self.point_thresholds, dict):
            raise ConfigError(f"point_thresholds: expected a mapping 'STEPSxK' -> threshold, got {self.point_thresholds!r}")
        for key, value in self.point_thresholds.items():
            parse_setting_key(key)
            if not _is_threshold(value):
                raise ConfigError(f"point_thresholds[{key!r}]: expected a number in [0, 1), got {value!r}")
        if not isinstance(self.point_thresholds_far, dict):
            raise ConfigError(f"point_thresholds_far: expected a mapping 'STEPSxK' -> far threshold, "
                              f"got {self.point_thresholds_far!r}")
        for key, value in self.point_thresholds_far.items():
            parse_setting_key(key)
            if key not in self.point_thresholds:
                raise ConfigError(f"point_thresholds_far[{key!r}]: the setting has no point_thresholds entry "
                                  f"(its threshold at 0 m)")
            if not _is_threshold(value):
                raise ConfigError(f"point_thresholds_far[{key!r}]: expected a number in [0, 1), got {value!r}")
        if not isinstance(self.confidence_maps, dict):
            raise ConfigError(f"confidence_maps: expected a mapping 'STEPSxK' -> map, got {self.confidence_maps!r}")
        for key, cmap in self.confidence_maps.items():
            parse_setting_key(key)
            _check_confidence_map(key, cmap)
        return self

    def confidence_map_for(self, steps: int, samples: int) -> "ConfidenceMap | None":
        """``steps`` x ``samples``' confidence map (per range band where it has bands), or None without one."""
        cmap = self.confidence_maps.get(setting_key(steps, samples))
        return None if cmap is None else confidence_map_from_entry(cmap)

    def threshold_for(self, steps: int, samples: int) -> float:
        """The threshold chosen for ``steps`` x ``samples``: its own entry, else :attr:`point_threshold`."""
        return float(self.point_thresholds.get(setting_key(steps, samples), self.point_threshold))

    def threshold_far_for(self, steps: int, samples: int) -> float | None:
        """The far end of ``steps`` x ``samples``' threshold ramp (None: constant): its own
        :attr:`point_thresholds_far` entry where it has its own threshold, else :attr:`point_threshold_far`."""
        key = setting_key(steps, samples)
        far = self.point_thresholds_far.get(key) if key in self.point_thresholds else self.point_threshold_far
        return None if far is None else float(far)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "PipelineConfig":
        known = {f.name for f in fields(cls)}
        d = {k: v for k, v in d.items() if not k.startswith("_")}
        unknown = set(d) - known
        if unknown:
            raise ConfigError(f"pipeline config: unknown keys {sorted(unknown)}")
        return cls(**d).validate()


def _is_threshold(value: Any) -> bool:
    """A stored threshold: a number (not a bool) in [0, 1)."""
    return not isinstance(value, bool) and isinstance(value, (int, float)) and 0.0 <= float(value) < 1.0


def confidence_map_from_entry(entry: dict[str, Any]) -> "ConfidenceMap":
    """The :class:`~radarsfd_core.postprocess.ConfidenceMap` of one ``confidence_maps`` entry (its
    value map, and its range bands where it has them)."""
    from radarsfd_core.postprocess import ConfidenceMap

    def knots(m: dict[str, Any]) -> tuple[np.ndarray, np.ndarray]:
        return np.asarray(m["x"], dtype=np.float64), np.asarray(m["y"], dtype=np.float64)

    if "range_maps" not in entry:
        return ConfidenceMap(*knots(entry))
    return ConfidenceMap(*knots(entry), np.asarray(entry["range_edges_m"], dtype=np.float64),
                         tuple(knots(m) for m in entry["range_maps"]))


def _check_confidence_map(key: str, cmap: Any) -> None:
    """A confidence map: knots x strictly increasing and y non-decreasing, both in [0, 1], same length;
    range bands, where given, as edges from 0 m past the last range row and one such map per band."""
    _check_knots(f"confidence_maps[{key!r}]", cmap)
    has_edges, has_maps = "range_edges_m" in cmap, "range_maps" in cmap
    if has_edges != has_maps:
        raise ConfigError(f"confidence_maps[{key!r}]: range_edges_m and range_maps come together")
    if not has_edges:
        return
    try:
        edges = np.asarray(cmap["range_edges_m"], dtype=np.float64)
    except (TypeError, ValueError):
        raise ConfigError(f"confidence_maps[{key!r}].range_edges_m: expected a list of numbers") from None
    if edges.ndim != 1 or len(edges) < 2 or edges[0] != 0.0 or edges[-1] < RANGE_MAX_M or np.any(np.diff(edges) <= 0):
        raise ConfigError(f"confidence_maps[{key!r}].range_edges_m: expected increasing edges from 0 to >= "
                          f"{RANGE_MAX_M} m, got {cmap['range_edges_m']!r}")
    maps = cmap["range_maps"]
    if not isinstance(maps, list) or len(maps) != len(edges) - 1:
        raise ConfigError(f"confidence_maps[{key!r}].range_maps: expected {len(edges) - 1} maps, one per band")
    for band, band_map in enumerate(maps):
        _check_knots(f"confidence_maps[{key!r}].range_maps[{band}]", band_map)


def _check_knots(where: str, cmap: Any) -> None:
    """Knots ``{"x": [...], "y": [...]}``: x strictly increasing, y non-decreasing, in [0, 1], same length."""
    if not isinstance(cmap, dict) or "x" not in cmap or "y" not in cmap:
        raise ConfigError(f"{where}: expected {{'x': [...], 'y': [...]}}, got {cmap!r}")
    try:
        x = np.asarray(cmap["x"], dtype=np.float64)
        y = np.asarray(cmap["y"], dtype=np.float64)
    except (TypeError, ValueError):
        raise ConfigError(f"{where}: x and y must be lists of numbers") from None
    if x.ndim != 1 or x.shape != y.shape or len(x) < 2:
        raise ConfigError(f"{where}: x and y must be lists of the same length >= 2, got {x.shape} / {y.shape}")
    if not (np.isfinite(x).all() and np.isfinite(y).all()) or x.min() < 0 or x.max() > 1 or y.min() < 0 or y.max() > 1:
        raise ConfigError(f"{where}: knots must lie in [0, 1]")
    if np.any(np.diff(x) <= 0) or np.any(np.diff(y) < 0):
        raise ConfigError(f"{where}: x must increase strictly and y must not decrease (the map keeps the order)")


def setting_key(steps: int, samples: int) -> str:
    """The ``point_thresholds`` key of a sampling setting: ``"STEPSxK"``."""
    return f"{int(steps)}x{int(samples)}"


def parse_setting_key(key: str) -> tuple[int, int]:
    """``"1x4"`` -> (1, 4); ConfigError naming the key otherwise."""
    parts = str(key).split("x")
    if len(parts) != 2 or not all(p.isdigit() and int(p) >= 1 for p in parts):
        raise ConfigError(f"point_thresholds: key {key!r} is not 'STEPSxK' with STEPS, K >= 1 (e.g. '1x4')")
    return int(parts[0]), int(parts[1])


def load_pipeline_config(path: str | Path) -> PipelineConfig:
    """``DIR/pipeline_config.json`` -> :class:`PipelineConfig`; any defect is a CheckpointError."""
    path = Path(path)
    cfg_file = path / PIPELINE_CONFIG_NAME
    if not cfg_file.is_file():
        raise CheckpointError(f"pipeline: {path} has no {PIPELINE_CONFIG_NAME} (not a RadarSFD pipeline dir)")
    try:
        return PipelineConfig.from_dict(json.loads(cfg_file.read_text()))
    except (OSError, ValueError, TypeError) as err:
        raise CheckpointError(f"pipeline: {cfg_file} is invalid: {err}") from None


def write_pipeline_config(path: str | Path, config: PipelineConfig) -> Path:
    """Store ``config`` (validated) as ``DIR/pipeline_config.json``, the one writer of that file."""
    cfg_file = Path(path) / PIPELINE_CONFIG_NAME
    data = dict(asdict(config.validate()), _class_name="RadarSFDPipeline")
    cfg_file.write_text(json.dumps(data, indent=2, sort_keys=True) + "\n")
    return cfg_file


def zero_initial_latents(config: PipelineConfig, samples: int) -> bool:
    """Whether x_T is zeros (a regressor, or ``init_noise: zero`` with one sample per frame) rather
    than seeded gaussian: the one rule every backend's x_T follows."""
    return config.mode == "regressor" or (config.init_noise == "zero" and samples == 1)


def initial_latents(config: PipelineConfig, shape: tuple[int, ...], generator: torch.Generator | None,
                    samples: int = 1, device: str | torch.device = "cpu") -> torch.Tensor:
    """Initial x_T of ``shape`` ``[B*K,4,h,w]``: zeros (regressor, or init_noise zero with one sample
    per frame) or seeded gaussian (ensembles, so their members differ). Every backend draws here,
    so the same seed gives the same x_T whichever backend runs the network."""
    import torch  # here, not at module level: the ONNX Runtime backend reads this module without torch

    if zero_initial_latents(config, samples):
        return torch.zeros(shape, device=device)
    return torch.randn(shape, generator=generator, device=generator.device if generator else "cpu").to(device)


def resolve_sampling(config: PipelineConfig, steps: int | None, samples: int | None, seed: int | None,
                     generator: torch.Generator | None) -> tuple[int, int, torch.Generator | None]:
    """(steps, K, generator) of one call: the config's defaults, 1 step for a regressor, a fresh CPU
    generator from ``seed`` unless one is given. Every backend resolves here, so they agree on a call."""
    steps = int(steps or config.num_inference_steps)
    k = int(samples or config.ensemble_size)
    if steps < 1 or k < 1:
        raise ConfigError(f"steps / samples: expected >= 1, got {steps} / {k}")
    if config.mode == "regressor":
        steps = 1
    if generator is None and seed is not None:
        import torch  # only the torch pipeline asks for a generator (see initial_latents)

        generator = torch.Generator("cpu").manual_seed(int(seed))
    return steps, k, generator


class RadarSFDOutput(NamedTuple):
    """Densified BEV(s): ``bev`` and ``spread`` float32 ``(256,512)`` or ``(B,256,512)`` in [0, 1]."""

    bev: np.ndarray
    spread: np.ndarray


def radar_input_array(radar_bev: Any) -> tuple[np.ndarray, bool]:
    """Radar BEV uint8 (0..255) or float (0..1), ``(256,64)`` or ``(B,256,64)`` (numpy or a torch
    tensor) -> ``[B,1,256,64]`` float32 numpy, without importing torch (the ONNX Runtime backend).

    Returns the array and whether the input was batched. Wrong shape, dtype, NaN/inf or float
    values outside [0, 1] raise BevFormatError.
    """
    if hasattr(radar_bev, "detach"):  # a torch tensor: the caller has torch
        radar_bev = radar_bev.detach().cpu().numpy()
    arr = check_radar_bev(np.asarray(radar_bev), shape=RADAR_SHAPE, batch=True)
    batched = arr.ndim == 3
    x = arr.astype(np.float32) / 255.0 if arr.dtype == np.uint8 else arr.astype(np.float32)  # a copy
    x = x if batched else x[None]
    return x[:, None], batched  # [B,1,256,64]


def check_radar_input(radar_bev: np.ndarray | torch.Tensor) -> tuple[torch.Tensor, bool]:
    """:func:`radar_input_array` as a torch tensor (the torch pipeline's input check)."""
    import torch  # the torch pipeline only (see initial_latents)

    x, batched = radar_input_array(radar_bev)
    return torch.from_numpy(x), batched


def read_scheduler_config(path: str | Path, config: PipelineConfig) -> dict[str, Any]:
    """``DIR/scheduler/scheduler_config.json`` as a dict, checked against the pipeline config's
    prediction type (CheckpointError otherwise), without building a diffusers scheduler."""
    cfg_file = Path(path) / "scheduler" / SCHEDULER_CONFIG_NAME
    try:
        sched = json.loads(cfg_file.read_text())
    except (OSError, ValueError) as err:
        raise CheckpointError(f"scheduler: cannot load {cfg_file}: {type(err).__name__}: {err}") from None
    if not isinstance(sched, dict):
        raise CheckpointError(f"scheduler: {cfg_file} must hold a mapping")
    if sched.get("prediction_type", "epsilon") != config.prediction_type:
        raise CheckpointError(
            f"scheduler: prediction_type {sched.get('prediction_type', 'epsilon')!r} != pipeline config "
            f"{config.prediction_type!r} in {path}"
        )
    return sched


def single_step_timestep(scheduler_config: dict[str, Any]) -> int:
    """The timestep diffusers' DDIMScheduler runs for ``set_timesteps(1)``, from its config: the same
    rule for the three spacings (a test holds it to diffusers'), so a model's stale single-step graph
    is caught at start-up without importing diffusers."""
    n_train = int(scheduler_config.get("num_train_timesteps", 1000))
    spacing = scheduler_config.get("timestep_spacing", "leading")
    if spacing == "trailing":
        return n_train - 1
    if spacing == "leading":
        return int(scheduler_config.get("steps_offset", 0))
    if spacing == "linspace":
        return 0
    raise CheckpointError(f"scheduler: timestep_spacing {spacing!r} is not one of 'leading', 'linspace', 'trailing'")
