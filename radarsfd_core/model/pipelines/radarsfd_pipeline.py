"""RadarSFDPipeline: radar polar BEV -> lidar-like polar BEV by latent diffusion (inference only).

Directory layout written by :meth:`RadarSFDPipeline.save_pretrained` (the analogue of diffusers'
``model_index.json`` + component folders; safetensors only, never pickle)::

    DIR/pipeline_config.json       steps, samples, point_threshold, alignment, conditioning, ...
    DIR/vae/                       AutoencoderTiny        (config.json + diffusion_pytorch_model.safetensors)
    DIR/unet/                      UNet2DConditionModel   (idem)
    DIR/cond_encoder/              RadarTokenEncoder      (only for conditioning 'cross_attn')
    DIR/decoder/                   PixelShuffleDecoder    (optional: a cheaper decoder of the vae's latent,
                                                           used in place of the vae's own; see pixel_shuffle_decoder)
    DIR/scheduler/                 DDIMScheduler          (scheduler_config.json)

Procedure of :meth:`__call__` (Marigold's, with Garcia et al.'s single-step fix):

1. check and normalise the radar BEV to ``[B,1,256,64]`` float 0..1;
2. encode the condition: radar latent ``[B,4,32,64]`` (concat) or radar tokens (cross_attn);
3. replicate for the ensemble: ``[B*K,...]``;
4. initial latent x_T: gaussian from the seeded generator, or zeros (``init_noise: zero``, for a
   single sample only: an ensemble of zero-started deterministic samples would be K copies of one,
   so K > 1 always draws x_T from the generator; the regressor always starts from zeros)
   the deterministic single-step / regressor mode);
5. DDIM over ``steps`` trailing timesteps (1 step = t = 999, x0 predicted in one go);
6. decode ``[B*K,1,256,512]`` (the ``decoder`` component when the directory has one, else the
   vae's decoder), clamp to [0, 1];
7. ensemble mean and per-pixel standard deviation (spread).
"""

from __future__ import annotations

import json
from contextlib import nullcontext
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any, Literal, NamedTuple

import numpy as np
import torch
from diffusers import AutoencoderTiny, DDIMScheduler, UNet2DConditionModel

from radarsfd_core.errors import BevFormatError, CheckpointError, ConfigError
from radarsfd_core.model.models.autoencoder import freeze_module
from radarsfd_core.model.models.conditioning import ALIGNMENTS, decode_latent, denoise, radar_latent
from radarsfd_core.model.models.cond_encoder import RadarTokenEncoder
from radarsfd_core.model.models._loading import load_diffusers_dir
from radarsfd_core.model.models.pixel_shuffle_decoder import PixelShuffleDecoder, check_decoder_fits
from radarsfd_core.radar.bev_input import check_radar_bev

__all__ = [
    "PIPELINE_CONFIG_NAME",
    "PipelineConfig",
    "RadarSFDOutput",
    "RadarSFDPipeline",
    "initial_latents",
    "load_pipeline_config",
    "load_scheduler",
    "parse_setting_key",
    "resolve_sampling",
    "setting_key",
    "write_pipeline_config",
]

PIPELINE_CONFIG_NAME = "pipeline_config.json"
RADAR_SHAPE = (256, 64)
LIDAR_SHAPE = (256, 512)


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
    #: thresholds chosen on validation for other sampling settings, keyed ``"STEPSxK"`` (``"1x4"``):
    #: a K-sample mean is not near-binary like one sample, so its best cut differs
    point_thresholds: dict[str, float] = field(default_factory=dict)
    #: per sampling setting (``"STEPSxK"``), the validated map raw point confidence -> observed
    #: frequency of a lidar return within ``radius_m``: ``{"x": [...], "y": [...], "radius_m": 0.1}``
    #: (``radarsfd calibrate-confidence``); a setting without one publishes the raw confidence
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
        if not isinstance(self.point_thresholds, dict):
            raise ConfigError(f"point_thresholds: expected a mapping 'STEPSxK' -> threshold, got {self.point_thresholds!r}")
        for key, value in self.point_thresholds.items():
            parse_setting_key(key)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0.0 <= float(value) < 1.0:
                raise ConfigError(f"point_thresholds[{key!r}]: expected a number in [0, 1), got {value!r}")
        if not isinstance(self.confidence_maps, dict):
            raise ConfigError(f"confidence_maps: expected a mapping 'STEPSxK' -> map, got {self.confidence_maps!r}")
        for key, cmap in self.confidence_maps.items():
            parse_setting_key(key)
            _check_confidence_map(key, cmap)
        return self

    def confidence_map_for(self, steps: int, samples: int) -> tuple[np.ndarray, np.ndarray] | None:
        """The knots ``(x, y)`` of ``steps`` x ``samples``' confidence map, or None without one."""
        cmap = self.confidence_maps.get(setting_key(steps, samples))
        if cmap is None:
            return None
        return np.asarray(cmap["x"], dtype=np.float64), np.asarray(cmap["y"], dtype=np.float64)

    def threshold_for(self, steps: int, samples: int) -> float:
        """The threshold chosen for ``steps`` x ``samples``: its own entry, else :attr:`point_threshold`."""
        return float(self.point_thresholds.get(setting_key(steps, samples), self.point_threshold))

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "PipelineConfig":
        known = {f.name for f in fields(cls)}
        d = {k: v for k, v in d.items() if not k.startswith("_")}
        unknown = set(d) - known
        if unknown:
            raise ConfigError(f"pipeline config: unknown keys {sorted(unknown)}")
        return cls(**d).validate()


def _check_confidence_map(key: str, cmap: Any) -> None:
    """A confidence map: knots x strictly increasing and y non-decreasing, both in [0, 1], same length."""
    where = f"confidence_maps[{key!r}]"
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


def load_scheduler(path: str | Path, config: PipelineConfig) -> DDIMScheduler:
    """``DIR/scheduler`` -> DDIMScheduler, checked against the pipeline config's prediction type."""
    sched_dir = Path(path) / "scheduler"
    try:
        scheduler = DDIMScheduler.from_pretrained(str(sched_dir), local_files_only=True)
    except Exception as err:
        raise CheckpointError(f"scheduler: cannot load {sched_dir}: {type(err).__name__}: {err}") from None
    if scheduler.config.prediction_type != config.prediction_type:
        raise CheckpointError(
            f"scheduler: prediction_type {scheduler.config.prediction_type!r} != pipeline config "
            f"{config.prediction_type!r} in {path}"
        )
    return scheduler


def initial_latents(config: PipelineConfig, shape: tuple[int, ...], generator: torch.Generator | None,
                    samples: int = 1, device: str | torch.device = "cpu") -> torch.Tensor:
    """Initial x_T of ``shape`` ``[B*K,4,h,w]``: zeros (regressor, or init_noise zero with one sample
    per frame) or seeded gaussian (ensembles, so their members differ). Every backend draws here,
    so the same seed gives the same x_T whichever backend runs the network."""
    if config.mode == "regressor" or (config.init_noise == "zero" and samples == 1):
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
        generator = torch.Generator("cpu").manual_seed(int(seed))
    return steps, k, generator


class RadarSFDOutput(NamedTuple):
    """Densified BEV(s): ``bev`` and ``spread`` float32 ``(256,512)`` or ``(B,256,512)`` in [0, 1]."""

    bev: np.ndarray
    spread: np.ndarray


class RadarSFDPipeline:
    """Radar BEV -> lidar-like BEV. Holds the components; owns no weights itself and no training logic.

    Args:
        vae: frozen AutoencoderTiny (scaling factor 1.0).
        unet: denoiser.
        scheduler: DDIMScheduler (zero terminal SNR, trailing spacing).
        config: :class:`PipelineConfig`.
        cond_encoder: radar token encoder, required for ``conditioning: cross_attn``.
        device: torch device for inference.
        dtype: ``float32``, or ``bfloat16`` to run under bf16 autocast (fp32 weights).
        channels_last: NHWC memory format (faster convolutions on CPU).
        decoder: optional :class:`PixelShuffleDecoder` that decodes the vae's latent in place of the
            vae's own decoder (the vae still encodes).
    """

    def __init__(
        self,
        vae: AutoencoderTiny,
        unet: UNet2DConditionModel,
        scheduler: DDIMScheduler,
        config: PipelineConfig,
        cond_encoder: RadarTokenEncoder | None = None,
        device: str | torch.device = "cpu",
        dtype: Literal["float32", "bfloat16"] | torch.dtype = "float32",
        channels_last: bool = True,
        decoder: PixelShuffleDecoder | None = None,
    ):
        self.config = config.validate()
        if config.conditioning == "cross_attn" and cond_encoder is None:
            raise ConfigError("cond_encoder: required for conditioning 'cross_attn'")
        want_in = 8 if config.conditioning == "concat" else 4
        if unet.config.in_channels != want_in:
            raise CheckpointError(
                f"unet: in_channels {unet.config.in_channels} does not match conditioning "
                f"{config.conditioning!r} (needs {want_in})"
            )
        self.vae = vae
        self.unet = unet
        self.scheduler = scheduler
        self.cond_encoder = cond_encoder
        if decoder is not None:
            check_decoder_fits(decoder, vae)
        self.decoder = decoder
        self.channels_last = channels_last
        self.to(device, dtype)

    # ------------------------------------------------------------------ setup
    @property
    def components(self) -> dict[str, torch.nn.Module]:
        comps: dict[str, torch.nn.Module] = {"vae": self.vae, "unet": self.unet}
        if self.cond_encoder is not None:
            comps["cond_encoder"] = self.cond_encoder
        if self.decoder is not None:
            comps["decoder"] = self.decoder
        return comps

    def to(self, device: str | torch.device | None = None,
           dtype: Literal["float32", "bfloat16"] | torch.dtype | None = None) -> "RadarSFDPipeline":
        """Move to ``device``; ``dtype`` bfloat16 selects bf16 autocast (weights stay fp32)."""
        if device is not None:
            self.device = torch.device(device)
        if dtype is not None:
            name = str(dtype).replace("torch.", "")
            if name not in ("float32", "bfloat16"):
                raise ConfigError(f"dtype: expected 'float32' or 'bfloat16', got {dtype!r}")
            self.autocast_dtype = torch.bfloat16 if name == "bfloat16" else None
        fmt = torch.channels_last if self.channels_last else torch.contiguous_format
        for module in self.components.values():
            freeze_module(module)
            module.to(self.device, memory_format=fmt)
        return self

    def _autocast(self):
        if self.autocast_dtype is None:
            return nullcontext()
        return torch.autocast(self.device.type, dtype=self.autocast_dtype)

    # ------------------------------------------------------------------ io
    @classmethod
    def from_pretrained(cls, path: str | Path, device: str | torch.device = "cpu",
                        dtype: Literal["float32", "bfloat16"] = "float32", channels_last: bool = True) -> "RadarSFDPipeline":
        """Load a pipeline directory (layout in the module docstring); any defect is a CheckpointError."""
        path = Path(path)
        config = load_pipeline_config(path)
        vae = load_diffusers_dir(AutoencoderTiny, path / "vae", "vae")
        unet = load_diffusers_dir(UNet2DConditionModel, path / "unet", "unet")
        cond = None
        if config.conditioning == "cross_attn":
            cond = load_diffusers_dir(RadarTokenEncoder, path / "cond_encoder", "cond_encoder")
        decoder = None
        if (path / "decoder").exists():
            decoder = load_diffusers_dir(PixelShuffleDecoder, path / "decoder", "decoder")
        scheduler = load_scheduler(path, config)
        return cls(vae, unet, scheduler, config, cond, device=device, dtype=dtype, channels_last=channels_last,
                   decoder=decoder)

    def save_pretrained(self, path: str | Path) -> Path:
        """Write the pipeline directory (safetensors weights, JSON configs)."""
        path = Path(path)
        path.mkdir(parents=True, exist_ok=True)
        for name, module in self.components.items():
            module.save_pretrained(str(path / name), safe_serialization=True)
        self.scheduler.save_pretrained(str(path / "scheduler"))
        write_pipeline_config(path, self.config)
        return path

    # ------------------------------------------------------------------ inference
    @staticmethod
    def check_inputs(radar_bev: np.ndarray | torch.Tensor) -> tuple[torch.Tensor, bool]:
        """Radar BEV uint8 (0..255) or float (0..1), ``(256,64)`` or ``(B,256,64)`` -> ``[B,1,256,64]`` float32.

        Returns the tensor and whether the input was batched. Wrong shape, dtype, NaN/inf or float
        values outside [0, 1] raise BevFormatError.
        """
        if isinstance(radar_bev, torch.Tensor):
            arr = radar_bev.detach().cpu().numpy()
        else:
            arr = np.asarray(radar_bev)
        arr = check_radar_bev(arr, shape=RADAR_SHAPE, batch=True)
        batched = arr.ndim == 3
        x = arr.astype(np.float32) / 255.0 if arr.dtype == np.uint8 else arr.astype(np.float32)  # a copy
        x = x if batched else x[None]
        return torch.from_numpy(x)[:, None], batched  # [B,1,256,64]

    def prepare_latents(self, n: int, hw: tuple[int, int], generator: torch.Generator | None,
                        latents: torch.Tensor | None = None, samples: int = 1) -> torch.Tensor:
        """Initial x_T ``[n,4,h,w]``: given ``latents``, zeros (regressor, or init_noise zero with one
        sample per frame) or seeded gaussian (ensembles, so their members differ)."""
        shape = (n, 4, *hw)
        if latents is not None:
            if tuple(latents.shape) != shape:
                raise BevFormatError(f"latents: expected shape {shape}, got {tuple(latents.shape)}")
            return latents.to(self.device, torch.float32)
        return initial_latents(self.config, shape, generator, samples, self.device)

    @torch.no_grad()
    def decode(self, latents: torch.Tensor) -> torch.Tensor:
        """Scaled latent ``[N,4,32,64]`` -> BEV ``[N,1,256,512]`` clamped to [0, 1] (the decoder component
        when there is one, else the vae's decoder)."""
        fmt = torch.channels_last if self.channels_last else torch.contiguous_format
        with self._autocast():
            bev = decode_latent(self.vae, latents.contiguous(memory_format=fmt), self.decoder)
        return bev.float().clamp(0, 1)

    @torch.no_grad()
    def __call__(
        self,
        radar_bev: np.ndarray | torch.Tensor,
        steps: int | None = None,
        samples: int | None = None,
        seed: int | None = 0,
        generator: torch.Generator | None = None,
        latents: torch.Tensor | None = None,
    ) -> RadarSFDOutput:
        """Densify radar BEV(s).

        Args:
            radar_bev: uint8 0..255 or float 0..1, ``(256,64)`` or ``(B,256,64)``.
            steps: DDIM steps (default: config ``num_inference_steps``; regressor mode: always 1).
            samples: ensemble size K (default: config ``ensemble_size``).
            seed: seeds a fresh CPU generator (ignored when ``generator`` is given); same seed, same output.
            generator: explicit torch.Generator for every draw.
            latents: explicit x_T ``[B*K,4,32,64]``.
        Returns:
            :class:`RadarSFDOutput`, float32 arrays shaped like the input batch with W = 512.
        """
        x, b, k, batched = self.predict_latents(radar_bev, steps, samples, seed, generator, latents)
        # 6. decode
        bev = self.decode(x)  # [B*K,1,256,512]
        # 7. ensemble statistics
        bev = bev.view(b, k, *LIDAR_SHAPE)  # [B,K,256,512]
        mean = bev.mean(dim=1)
        spread = bev.std(dim=1, unbiased=False) if k > 1 else torch.zeros_like(mean)
        mean_np = mean.cpu().numpy().astype(np.float32)
        spread_np = spread.cpu().numpy().astype(np.float32)
        if not batched:
            mean_np, spread_np = mean_np[0], spread_np[0]
        return RadarSFDOutput(bev=mean_np, spread=spread_np)

    @torch.no_grad()
    def predict_latents(
        self,
        radar_bev: np.ndarray | torch.Tensor,
        steps: int | None = None,
        samples: int | None = None,
        seed: int | None = 0,
        generator: torch.Generator | None = None,
        latents: torch.Tensor | None = None,
    ) -> tuple[torch.Tensor, int, int, bool]:
        """Steps 1-5 of :meth:`__call__`: the latent it decodes, ``(x0 [B*K,4,32,64] float32, B, K, batched)``."""
        cfg = self.config
        steps, k, generator = resolve_sampling(cfg, steps, samples, seed, generator)

        # 1. input
        radar, batched = self.check_inputs(radar_bev)  # [B,1,256,64]
        b = radar.shape[0]
        fmt = torch.channels_last if self.channels_last else torch.contiguous_format
        radar = radar.to(self.device).contiguous(memory_format=fmt)
        hw = (LIDAR_SHAPE[0] // 8, LIDAR_SHAPE[1] // 8)
        with self._autocast():
            # 2. condition
            radar_z, tokens = None, None
            if cfg.conditioning == "concat":
                radar_z = radar_latent(self.vae, radar, cfg.alignment, hw).float()  # [B,4,32,64]
                radar_z = radar_z.repeat_interleave(k, dim=0)  # 3. [B*K,4,32,64]
            else:
                tokens = self.cond_encoder(radar).float().repeat_interleave(k, dim=0)  # [B*K,N,D]
            # 4. x_T
            x = self.prepare_latents(b * k, hw, generator, latents, samples=k)  # [B*K,4,32,64]
            # 5. DDIM, trailing timesteps; the last step returns the predicted x0
            self.scheduler.set_timesteps(steps, device=self.device)
            timesteps = self.scheduler.timesteps
            for i, t in enumerate(timesteps):
                out = denoise(self.unet, x.contiguous(memory_format=fmt), t, radar_z, tokens).float()  # [B*K,4,32,64]
                step = self.scheduler.step(out, t, x, eta=0.0, return_dict=True)
                x = step.pred_original_sample if i == len(timesteps) - 1 else step.prev_sample
        return x.float(), b, k, batched

    # ------------------------------------------------------------------ helpers on top of __call__
    def to_uint8(self, bev: np.ndarray, threshold: float | None = None) -> np.ndarray:
        """BEV float 0..1 -> uint8 polar image: 255 where ``bev > threshold`` (default point_threshold), else 0.

        This is the image scored with the RadarHD protocol (``metrics.score_polar_pair``).
        """
        thr = self.config.point_threshold if threshold is None else float(threshold)
        from radarsfd_core.radar.geometry import polar_uint8

        return polar_uint8(bev, thr)

    def points(self, bev: np.ndarray, threshold: float | None = None) -> np.ndarray:
        """One (x, y) point in metres per polar cell above the threshold, ``(N,2)`` float32 (single BEV)."""
        from radarsfd_core.radar.geometry import polar_image_to_points

        return polar_image_to_points(self.to_uint8(bev, threshold), 127)
