"""RadarSFDPipeline: radar polar BEV -> lidar-like polar BEV by latent diffusion (inference only).

Directory layout written by :meth:`RadarSFDPipeline.save_pretrained` (the analogue of diffusers'
``model_index.json`` + component folders; safetensors only, never pickle)::

    DIR/pipeline_config.json       steps, samples, point_threshold, alignment, conditioning, ...
    DIR/vae/                       AutoencoderTiny        (config.json + diffusion_pytorch_model.safetensors)
    DIR/unet/                      UNet2DConditionModel   (idem)
    DIR/cond_encoder/              RadarTokenEncoder      (only for conditioning 'cross_attn')
    DIR/decoder/                   PixelShuffleDecoder    (optional: a cheaper decoder of the vae's latent,
                                                           used in place of the vae's own; see pixel_shuffle_decoder)
    DIR/radar_encoder/             PixelUnshuffleEncoder  (optional: a cheaper encoder of the radar BEV into the
                                                           vae's latent; see pixel_unshuffle_encoder)
    DIR/scheduler/                 DDIMScheduler          (scheduler_config.json)

The settings (:class:`PipelineConfig`) and the helpers every backend shares live in
:mod:`.pipeline_config`, which does not import diffusers; they are re-exported here.

Procedure of :meth:`__call__` (Marigold's, with Garcia et al.'s single-step fix):

1. check and normalise the radar BEV to ``[B,1,256,64]`` float 0..1;
2. encode the condition: radar latent ``[B,4,32,64]`` (concat; the ``radar_encoder`` component when
   the directory has one, else the vae's encoder) or radar tokens (cross_attn);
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

from contextlib import nullcontext
from pathlib import Path
from typing import Literal

import numpy as np
import torch
from diffusers import AutoencoderTiny, DDIMScheduler, UNet2DConditionModel

from radarsfd_core.errors import BevFormatError, CheckpointError, ConfigError
from radarsfd_core.model.models.autoencoder import freeze_module
from radarsfd_core.model.models.conditioning import decode_latent, denoise, radar_latent
from radarsfd_core.model.models.cond_encoder import RadarTokenEncoder
from radarsfd_core.model.models._loading import load_diffusers_dir
from radarsfd_core.model.models.pixel_shuffle_decoder import PixelShuffleDecoder, check_decoder_fits
from radarsfd_core.model.models.pixel_unshuffle_encoder import PixelUnshuffleEncoder, check_radar_encoder_fits
from radarsfd_core.model.pipelines.pipeline_config import (  # noqa: F401  (re-exported)
    LIDAR_SHAPE,
    PIPELINE_CONFIG_NAME,
    RADAR_SHAPE,
    PipelineConfig,
    RadarSFDOutput,
    check_radar_input,
    initial_latents,
    load_pipeline_config,
    parse_setting_key,
    read_scheduler_config,
    resolve_sampling,
    setting_key,
    write_pipeline_config,
)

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

def load_scheduler(path: str | Path, config: PipelineConfig) -> DDIMScheduler:
    """``DIR/scheduler`` -> DDIMScheduler, its config read and checked against the pipeline config's
    prediction type by :func:`read_scheduler_config` (the check the ONNX Runtime backend runs too)."""
    scheduler_config = read_scheduler_config(path, config)
    try:
        return DDIMScheduler.from_config(scheduler_config)
    except Exception as err:
        raise CheckpointError(f"scheduler: cannot load {Path(path) / 'scheduler'}: {type(err).__name__}: {err}") from None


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
        radar_encoder: optional :class:`PixelUnshuffleEncoder` that encodes the radar BEV in place of
            the vae's encoder (concat conditioning; the lidar latent stays the vae's).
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
        radar_encoder: PixelUnshuffleEncoder | None = None,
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
        if radar_encoder is not None:
            if config.conditioning != "concat":
                raise ConfigError("radar_encoder: only concat conditioning encodes the radar into the vae's latent")
            check_radar_encoder_fits(radar_encoder, vae)
        self.radar_encoder = radar_encoder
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
        if self.radar_encoder is not None:
            comps["radar_encoder"] = self.radar_encoder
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
        radar_encoder = None
        if (path / "radar_encoder").exists():
            radar_encoder = load_diffusers_dir(PixelUnshuffleEncoder, path / "radar_encoder", "radar_encoder")
        scheduler = load_scheduler(path, config)
        return cls(vae, unet, scheduler, config, cond, device=device, dtype=dtype, channels_last=channels_last,
                   decoder=decoder, radar_encoder=radar_encoder)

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
        """:func:`check_radar_input`: the radar BEV as ``[B,1,256,64]`` float32 and whether it was batched."""
        return check_radar_input(radar_bev)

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
                radar_z = radar_latent(self.vae, radar, cfg.alignment, hw, self.radar_encoder).float()  # [B,4,32,64]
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
