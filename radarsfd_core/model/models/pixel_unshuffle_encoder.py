"""A cheaper radar encoder for the frozen TAESD latent: the full-resolution level as a pixel-unshuffle stem.

The shipped encoder (``AutoencoderTiny``'s ``EncoderTiny``, blocks ``[1,2,2,2]``, 32 channels) spends
most of its multiply-adds at the input resolution: ``conv3x3 1->32`` and one AutoencoderTinyBlock
(three 3x3 convs 32->32) over every BEV pixel, then a stride-2 conv. On the radar BEV (256x64) that
level is about 57 % of the encoder's work. :class:`PixelUnshuffleEncoder` replaces it with
``PixelUnshuffle(2)`` (space-to-depth, ONNX ``SpaceToDepth``: 1 channel at 256x64 -> 4 at 128x32)
and a stem ``conv3x3 4->c, act, conv3x3 c->c`` at half resolution, and keeps the vae encoder's
later levels (copied by :meth:`PixelUnshuffleEncoder.from_tiny_encoder`, optionally with fewer
blocks). It encodes the *radar* BEV only: the lidar latent, the one the U-Net denoises and the
decoder reads, stays the frozen vae's, so the student is distilled (``radarsfd train-radar-encoder``)
to reproduce the vae's radar latent and the U-Net's single-step output on it.

Conventions are ``EncoderTiny``'s: :meth:`encode` takes the image in [-1, 1] and returns the raw
(unscaled) latent as ``AutoencoderTinyOutput(latents)``, so ``encode_bev`` takes either.
"""

from __future__ import annotations

from typing import Sequence

import torch
from diffusers.configuration_utils import ConfigMixin, register_to_config
from diffusers.models.activations import get_activation
from diffusers.models.autoencoders.autoencoder_tiny import AutoencoderTinyOutput
from diffusers.models.modeling_utils import ModelMixin
from diffusers.models.unets.unet_2d_blocks import AutoencoderTinyBlock
from torch import nn

from radarsfd_core.errors import CheckpointError, ConfigError
from radarsfd_core.model.models._loading import copy_layer_weights

__all__ = ["ENCODER_PRESETS", "PixelUnshuffleEncoder", "build_radar_encoder", "check_radar_encoder_fits"]

#: preset name -> PixelUnshuffleEncoder kwargs
ENCODER_PRESETS: dict[str, dict] = {
    # the shipped encoder's levels 1-3 (blocks 2, 2, 2) after a pixel-unshuffle stem
    "unshuffle2": dict(block_out_channels=(32, 32, 32), num_blocks=(2, 2, 2), unshuffle_factor=2),
    # the same with one block at 128x32, the most expensive level left
    "unshuffle2_lite": dict(block_out_channels=(32, 32, 32), num_blocks=(1, 2, 2), unshuffle_factor=2),
    # no block at 128x32: the stem is that level's only work
    "unshuffle2_stem": dict(block_out_channels=(32, 32, 32), num_blocks=(0, 2, 2), unshuffle_factor=2),
    # seconds-fast tests (matches the "tiny" autoencoder preset's encoder from its second level)
    "tiny": dict(block_out_channels=(8, 8, 8), num_blocks=(1, 1, 1), unshuffle_factor=2),
}


class PixelUnshuffleEncoder(ModelMixin, ConfigMixin):
    """Image ``[B,in,H,W]`` in [-1, 1] -> raw latent ``[B,latent,H/f,W/f]``, ``f = unshuffle_factor * 2^(levels-1)``.

    Layers (``self.layers``): ``PixelUnshuffle(r)``, the stem ``conv3x3 in*r^2 -> c, act, conv3x3 c -> c``,
    then per level ``num_blocks`` AutoencoderTinyBlocks preceded (from the second level) by a
    stride-2 ``conv3x3 c -> c`` without bias, last ``conv3x3 c -> latent``: from the first block on,
    the layout of ``EncoderTiny`` after its first level, so the vae's weights copy over.
    """

    @register_to_config
    def __init__(
        self,
        in_channels: int = 1,
        latent_channels: int = 4,
        block_out_channels: Sequence[int] = (32, 32, 32),
        num_blocks: Sequence[int] = (2, 2, 2),
        unshuffle_factor: int = 2,
        act_fn: str = "relu",
    ):
        super().__init__()
        chans, blocks = tuple(block_out_channels), tuple(num_blocks)
        if not chans or len(set(chans)) != 1 or len(blocks) != len(chans):
            raise ConfigError(f"radar encoder: block_out_channels must be equal per level and match num_blocks, "
                              f"got {chans} / {blocks}")
        r = int(unshuffle_factor)
        if r < 1:
            raise ConfigError(f"radar encoder: unshuffle_factor must be >= 1, got {unshuffle_factor}")
        c = chans[0]
        layers: list[nn.Module] = [nn.PixelUnshuffle(r), nn.Conv2d(in_channels * r * r, c, kernel_size=3, padding=1),
                                   get_activation(act_fn), nn.Conv2d(c, c, kernel_size=3, padding=1)]
        for i, n in enumerate(blocks):
            if i > 0:
                layers.append(nn.Conv2d(c, c, kernel_size=3, padding=1, stride=2, bias=False))
            layers.extend(AutoencoderTinyBlock(c, c, act_fn) for _ in range(n))
        layers.append(nn.Conv2d(c, latent_channels, kernel_size=3, padding=1))
        self.layers = nn.Sequential(*layers)

    @property
    def downscale(self) -> int:
        """Input pixels per latent cell along each side (8 for the BEV latent)."""
        return int(self.config.unshuffle_factor) * 2 ** (len(self.config.num_blocks) - 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.layers(x.add(1).div(2))  # [-1,1] -> [0,1], EncoderTiny's convention

    def encode(self, x: torch.Tensor, return_dict: bool = True) -> AutoencoderTinyOutput | tuple[torch.Tensor]:
        """``AutoencoderTiny.encode``'s contract, so ``encode_bev`` takes either."""
        latents = self.forward(x)
        return AutoencoderTinyOutput(latents=latents) if return_dict else (latents,)

    @classmethod
    def from_tiny_encoder(cls, vae: nn.Module, **config) -> "PixelUnshuffleEncoder":
        """An encoder whose levels start as the vae encoder's levels 1.. (first blocks of each) and whose
        stem starts random: the vae's first level (full resolution) has no counterpart to copy.

        ``config`` must keep the vae's channels and have one level fewer than the vae's encoder.
        """
        vcfg = vae.config
        old_blocks = tuple(int(b) for b in vcfg.num_encoder_blocks)
        kwargs = dict(in_channels=int(vcfg.in_channels), latent_channels=int(vcfg.latent_channels),
                      block_out_channels=tuple(vcfg.encoder_block_out_channels)[1:], num_blocks=old_blocks[1:],
                      act_fn=vcfg.act_fn)
        kwargs.update(config)
        new = cls(**kwargs)
        new_blocks = tuple(int(b) for b in new.config.num_blocks)
        if len(new_blocks) != len(old_blocks) - 1 or any(b > a for a, b in zip(old_blocks[1:], new_blocks)):
            raise ConfigError(f"radar encoder: num_blocks {new_blocks} does not fit the vae encoder's levels "
                              f"after the first, {old_blocks[1:]}")
        old = list(vae.encoder.layers)
        starts, pos = [], 0  # each vae level's first layer (conv_in, then the stride-2 convs)
        for n in old_blocks:
            starts.append(pos)
            pos += 1 + n
        pos_new = 4  # after unshuffle + stem
        for level, n_new in enumerate(new_blocks):
            first = starts[level + 1]
            if level > 0:  # the vae's level-1 stride conv has no counterpart: the stem replaces it
                _copy(new.layers[pos_new], old[first])
                pos_new += 1
            for j in range(n_new):
                _copy(new.layers[pos_new + j], old[first + 1 + j])
            pos_new += n_new
        _copy(new.layers[pos_new], old[pos])  # conv_out
        return new


def _copy(dst: nn.Module, src: nn.Module) -> None:
    copy_layer_weights(dst, src, "radar encoder")


def build_radar_encoder(preset: str, **overrides) -> PixelUnshuffleEncoder:
    """A randomly initialised :class:`PixelUnshuffleEncoder` of ``preset``."""
    if preset not in ENCODER_PRESETS:
        raise ConfigError(f"radar encoder preset: expected one of {sorted(ENCODER_PRESETS)}, got {preset!r}")
    return PixelUnshuffleEncoder(**dict(ENCODER_PRESETS[preset], **overrides))


def check_radar_encoder_fits(encoder: nn.Module, vae: nn.Module) -> None:
    """A radar-encoder component must read the vae's input channels and give its latent channels and size."""
    vcfg, ecfg = vae.config, encoder.config
    vae_downscale = 2 ** (len(vcfg.num_encoder_blocks) - 1)
    if (int(ecfg.in_channels) != int(vcfg.in_channels) or int(ecfg.latent_channels) != int(vcfg.latent_channels)
            or encoder.downscale != vae_downscale):
        raise CheckpointError(
            f"radar encoder: {ecfg.in_channels} ch -> latent {ecfg.latent_channels} ch /{encoder.downscale} does not "
            f"fit the vae ({vcfg.in_channels} ch -> latent {vcfg.latent_channels} ch /{vae_downscale})")
