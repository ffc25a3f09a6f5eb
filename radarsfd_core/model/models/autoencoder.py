"""The frozen BEV autoencoder: TAESD architecture (``diffusers.AutoencoderTiny``).

Conventions:
- images enter ``encode`` in [-1, 1] (diffusers convention; TAESD shifts to [0, 1] inside) and
  leave ``decode`` in [-1, 1]; BEVs are float 0..1 in the model, so ``x_ae = 2 * bev - 1``;
- latents are 8x smaller per side: a 256x512 lidar BEV is a 4x32x64 latent, a 256x64 radar BEV
  4x32x8;
- ``scaling_factor`` is 1.0 (TAESD latents are already unit-scale; SD's 0.18215 is for the
  KL-VAE). The pipeline multiplies by ``vae.config.scaling_factor`` in one place anyway;
- call ``encode`` / ``decode``, never ``forward``: TAESD's forward quantizes latents through uint8.

Two sources: a real TAESD diffusers directory (3-channel; a 1-channel BEV is repeated to 3 channels
and the decoded channels averaged, see :func:`ae_in_channels`) or our own BEV autoencoder of the same
family trained by ``radarsfd train-autoencoder``.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

import torch
from diffusers import AutoencoderTiny

from radarsfd_core.errors import ConfigError
from radarsfd_core.model.models._loading import load_diffusers_dir

__all__ = [
    "AE_PRESETS",
    "autoencoder_fingerprint",
    "build_autoencoder",
    "decode_bev",
    "encode_bev",
    "load_autoencoder",
]

#: preset name -> AutoencoderTiny kwargs. Encoder and decoder channels must each be uniform
#: across levels (EncoderTiny / DecoderTiny wire level i's conv as c_i -> c_i).
AE_PRESETS: dict[str, dict[str, Any]] = {
    # the real TAESD layout (random init; load weights from a local dir instead when you have them)
    "taesd": dict(
        in_channels=3, out_channels=3,
        encoder_block_out_channels=(64, 64, 64, 64), decoder_block_out_channels=(64, 64, 64, 64),
        num_encoder_blocks=(1, 3, 3, 3), num_decoder_blocks=(3, 3, 3, 1),
    ),
    # shipped CPU autoencoder: 1-channel; the decoder's full-resolution stage is a single conv
    # (decode ~30 ms bf16 on 2 cores), the encoder sees the 256x64 radar BEV (8x fewer pixels)
    "bev_cpu": dict(
        in_channels=1, out_channels=1,
        encoder_block_out_channels=(32, 32, 32, 32), decoder_block_out_channels=(16, 16, 16, 16),
        num_encoder_blocks=(1, 2, 2, 2), num_decoder_blocks=(2, 2, 2, 0),
    ),
    # a 0.6 M-parameter 1-channel TAESD (calibration: CD 0.007 m on lidar after 20 min)
    "bev_032": dict(
        in_channels=1, out_channels=1,
        encoder_block_out_channels=(32, 32, 32, 32), decoder_block_out_channels=(32, 32, 32, 32),
        num_encoder_blocks=(1, 3, 3, 3), num_decoder_blocks=(3, 3, 3, 1),
    ),
    # seconds-fast tests
    "tiny": dict(
        in_channels=1, out_channels=1,
        encoder_block_out_channels=(8, 8, 8, 8), decoder_block_out_channels=(8, 8, 8, 8),
        num_encoder_blocks=(1, 1, 1, 1), num_decoder_blocks=(1, 1, 1, 0),
    ),
}


def build_autoencoder(preset: str = "bev_cpu", **overrides: Any) -> AutoencoderTiny:
    """A randomly initialised AutoencoderTiny of ``preset`` (scaling factor 1.0), kwargs override it."""
    if preset not in AE_PRESETS:
        raise ConfigError(f"autoencoder preset: expected one of {sorted(AE_PRESETS)}, got {preset!r}")
    kwargs = dict(AE_PRESETS[preset], latent_channels=4, scaling_factor=1.0, act_fn="relu")
    for key, value in overrides.items():
        kwargs[key] = tuple(value) if isinstance(value, list) else value
    for side in ("encoder", "decoder"):
        chans = tuple(kwargs[f"{side}_block_out_channels"])
        if len(set(chans)) != 1:
            raise ConfigError(f"{side}_block_out_channels: AutoencoderTiny needs equal channels per level, got {chans}")
        if len(chans) != len(kwargs[f"num_{side}_blocks"]):
            raise ConfigError(f"num_{side}_blocks: expected {len(chans)} entries, got {kwargs[f'num_{side}_blocks']}")
    if kwargs["in_channels"] not in (1, 3) or kwargs["out_channels"] != kwargs["in_channels"]:
        raise ConfigError(f"in_channels/out_channels: expected 1 or 3 and equal, got {kwargs['in_channels']}/{kwargs['out_channels']}")
    return AutoencoderTiny(**kwargs)


def load_autoencoder(path: str | Path, freeze: bool = True) -> AutoencoderTiny:
    """Load a local AutoencoderTiny directory (TAESD or ours); frozen (eval, no grad) by default.

    A real TAESD dir carries ``scaling_factor`` 1.0 already; any other value is refused because
    this project treats TAESD latents as unit-scale.
    """
    vae = load_diffusers_dir(AutoencoderTiny, path, "vae")
    if float(vae.config.scaling_factor) != 1.0:
        from radarsfd_core.errors import CheckpointError

        raise CheckpointError(f"vae: {path} has scaling_factor {vae.config.scaling_factor}, expected 1.0 (TAESD)")
    if freeze:
        freeze_module(vae)
    return vae


def freeze_module(module: torch.nn.Module) -> torch.nn.Module:
    """eval() and requires_grad False (gradients may still flow *through* it to its inputs)."""
    module.eval()
    module.requires_grad_(False)
    return module


def ae_in_channels(vae: AutoencoderTiny) -> int:
    """1 for our BEV autoencoder, 3 for a real TAESD."""
    return int(vae.config.in_channels)


def encode_bev(vae: AutoencoderTiny, bev: torch.Tensor) -> torch.Tensor:
    """BEV float 0..1 ``[B,1,H,W]`` -> raw latent ``[B,4,H/8,W/8]`` (unscaled; the pipeline scales)."""
    x = bev * 2.0 - 1.0  # [B,1,H,W] in [-1,1]
    if ae_in_channels(vae) == 3:
        x = x.expand(-1, 3, -1, -1)  # a 1-channel BEV as a gray RGB image
    return vae.encode(x).latents


def decode_bev(vae: AutoencoderTiny, latents: torch.Tensor) -> torch.Tensor:
    """Raw latent ``[B,4,h,w]`` -> BEV float ``[B,1,8h,8w]`` (about 0..1, not clamped: losses see the raw value)."""
    x = vae.decode(latents).sample  # [B,C,8h,8w] in about [-1,1]
    if x.shape[1] == 3:
        x = x.mean(dim=1, keepdim=True)
    return (x + 1.0) * 0.5


def autoencoder_fingerprint(vae: torch.nn.Module) -> str:
    """sha256 (first 16 hex) over config and weights: the latent cache key."""
    h = hashlib.sha256()
    cfg = {k: v for k, v in dict(getattr(vae, "config", {})).items() if not k.startswith("_")}
    h.update(json.dumps(cfg, sort_keys=True, default=list).encode())  # tuples and lists hash alike
    for name, tensor in sorted(vae.state_dict().items()):
        h.update(name.encode())
        h.update(tensor.detach().to(torch.float32).cpu().contiguous().numpy().tobytes())
    return h.hexdigest()[:16]
