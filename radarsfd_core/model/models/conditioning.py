"""Latent space and conditioning, shared by the pipeline and the trainer (one copy of the maths).

Shapes (``B`` batch, latents 8x smaller than BEVs):

    radar BEV   [B,1,256,64]   float 0..1
    lidar BEV   [B,1,256,512]  float 0..1
    latent      [B,4,32,64]    scaled by vae.config.scaling_factor (here, and only here)

Alignment of the 256x64 radar BEV with the 32x64 lidar latent:
- ``resize_bev``: bilinear-resize the radar BEV along azimuth to 256x512 (both grids span -90..90 deg
  with end points on the first/last column, hence ``align_corners=True``), then encode -> 4x32x64;
- ``resize_latent``: encode the 256x64 BEV -> 4x32x8, then bilinear-resize the latent to 4x32x64
  (8x cheaper encode).
"""

from __future__ import annotations

from typing import Literal

import torch
import torch.nn.functional as F
from diffusers import AutoencoderTiny, UNet2DConditionModel

from radarsfd_core.errors import ConfigError
from radarsfd_core.model.models.autoencoder import decode_bev, encode_bev
from radarsfd_core.model.pipelines.pipeline_config import ALIGNMENTS  # its one home: the pipeline settings

__all__ = ["ALIGNMENTS", "decode_latent", "denoise", "encode_latent", "radar_latent"]

Alignment = Literal["resize_bev", "resize_latent"]
LIDAR_HW = (256, 512)


def encode_latent(vae: AutoencoderTiny, bev: torch.Tensor, encoder: torch.nn.Module | None = None) -> torch.Tensor:
    """BEV ``[B,1,H,W]`` 0..1 -> scaled latent ``[B,4,H/8,W/8]``.

    ``encoder``: a model with ``AutoencoderTiny.encode``'s contract (a pipeline's ``radar_encoder``
    component, :class:`~radarsfd_core.model.models.pixel_unshuffle_encoder.PixelUnshuffleEncoder`)
    that encodes in place of the vae's own encoder; the latent scaling stays the vae's.
    """
    return encode_bev(vae if encoder is None else encoder, bev) * vae.config.scaling_factor


def decode_latent(vae: AutoencoderTiny, latents: torch.Tensor, decoder: torch.nn.Module | None = None) -> torch.Tensor:
    """Scaled latent ``[B,4,h,w]`` -> BEV ``[B,1,8h,8w]`` (about 0..1, unclamped).

    ``decoder``: a model with ``AutoencoderTiny.decode``'s contract (a pipeline's ``decoder``
    component, :class:`~radarsfd_core.model.models.pixel_shuffle_decoder.PixelShuffleDecoder`) that
    decodes in place of the vae's own decoder; the latent scaling stays the vae's.
    """
    return decode_bev(vae if decoder is None else decoder, latents / vae.config.scaling_factor)


def radar_latent(vae: AutoencoderTiny, radar_bev: torch.Tensor, alignment: Alignment,
                 out_hw: tuple[int, int] = (LIDAR_HW[0] // 8, LIDAR_HW[1] // 8),
                 encoder: torch.nn.Module | None = None) -> torch.Tensor:
    """Radar BEV ``[B,1,256,64]`` -> scaled radar latent aligned with the lidar latent ``[B,4,32,64]``.

    ``encoder``: the pipeline's ``radar_encoder`` component when it has one (see :func:`encode_latent`).
    """
    if alignment == "resize_bev":
        bev = F.interpolate(radar_bev, size=(out_hw[0] * 8, out_hw[1] * 8), mode="bilinear", align_corners=True)
        return encode_latent(vae, bev, encoder)  # [B,4,32,64]
    if alignment == "resize_latent":
        return resize_radar_latent(encode_latent(vae, radar_bev, encoder), out_hw)  # [B,4,32,8] -> [B,4,32,64]
    raise ConfigError(f"alignment: expected one of {ALIGNMENTS}, got {alignment!r}")


def resize_radar_latent(z: torch.Tensor, out_hw: tuple[int, int] = (LIDAR_HW[0] // 8, LIDAR_HW[1] // 8)) -> torch.Tensor:
    """``resize_latent`` alignment: the radar latent ``[B,4,32,8]`` stretched to the lidar latent's ``[B,4,32,64]``."""
    return F.interpolate(z, size=out_hw, mode="bilinear", align_corners=False)


def denoise(unet: UNet2DConditionModel, noisy: torch.Tensor, t: torch.Tensor, radar_z: torch.Tensor | None,
            tokens: torch.Tensor | None) -> torch.Tensor:
    """One U-Net evaluation.

    ``concat``: input ``[radar latent, noisy lidar latent]`` ``[B,8,h,w]`` (Marigold's order);
    ``cross_attn``: input ``noisy`` ``[B,4,h,w]``, ``tokens`` ``[B,N,D]`` as encoder_hidden_states.
    Without tokens a U-Net with cross-attention blocks attends to one all-zero token (the
    "empty prompt"; a fixed constant, so it carries no information).
    """
    x = noisy if radar_z is None else torch.cat([radar_z, noisy], dim=1)  # [B,8,h,w] or [B,4,h,w]
    if tokens is None:
        tokens = noisy.new_zeros(noisy.shape[0], 1, unet.config.cross_attention_dim)  # [B,1,D]
    if t.ndim == 0:
        t = t.expand(noisy.shape[0])
    return unet(x, t, encoder_hidden_states=tokens).sample  # [B,4,h,w]
