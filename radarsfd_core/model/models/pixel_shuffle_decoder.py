"""A cheaper BEV decoder for the frozen TAESD latent: the full-resolution stage as a pixel-shuffle head.

The shipped decoder (``AutoencoderTiny``'s ``DecoderTiny``, blocks ``[2,2,2,0]``) ends with
``nearest upsample x2 -> conv3x3 16->16 (no bias) -> conv3x3 16->1`` at 256x512, with no activation
in between: a linear map, and the most expensive part of the decoder (two 3x3 convs over 131 k pixels).
:class:`PixelShuffleDecoder` keeps the levels before it and replaces that stage with one
``conv3x3 16 -> out_channels * r^2`` at the lower resolution followed by ``PixelShuffle(r)``
(depth-to-space, ONNX ``DepthToSpace``). For ``r = 2`` that head can hold exactly the shipped
stage's linear map (:func:`fold_full_resolution_stage`; the two differ only in the outermost
pixel ring, where the shipped stage zero-pads between its two convs), so a decoder built by
:meth:`PixelShuffleDecoder.from_tiny_decoder` starts as a copy of the shipped one and distillation
(``radarsfd train-decoder``) only has to fix that ring, or to make up for fewer blocks.

Conventions are the shipped decoder's: latents enter unscaled (the pipeline divides by the vae's
``scaling_factor``), are soft-clamped with ``tanh(z / 3) * 3``, and :meth:`decode` returns
``DecoderOutput(sample)`` in about [-1, 1] (``2 * y - 1``), which ``decode_bev`` maps to 0..1.
"""

from __future__ import annotations

from typing import Sequence

import torch
from diffusers.configuration_utils import ConfigMixin, register_to_config
from diffusers.models.activations import get_activation
from diffusers.models.autoencoders.vae import DecoderOutput
from diffusers.models.unets.unet_2d_blocks import AutoencoderTinyBlock
from diffusers.models.modeling_utils import ModelMixin
from torch import nn

from radarsfd_core.errors import CheckpointError, ConfigError
from radarsfd_core.model.models._loading import copy_layer_weights

__all__ = ["DECODER_PRESETS", "PixelShuffleDecoder", "build_decoder", "fold_full_resolution_stage"]

#: preset name -> PixelShuffleDecoder kwargs
DECODER_PRESETS: dict[str, dict] = {
    # the shipped decoder's three lower levels, full-resolution stage folded into a pixel-shuffle head
    "shuffle2": dict(block_out_channels=(16, 16, 16), num_blocks=(2, 2, 2), shuffle_factor=2),
    # the same with one block instead of two at 128x256 (the next most expensive stage)
    "shuffle2_lite": dict(block_out_channels=(16, 16, 16), num_blocks=(2, 2, 1), shuffle_factor=2),
    # two levels, then conv 16 -> 16 at 64x128 and PixelShuffle(4): no 128x256 level at all (init: levels)
    "shuffle4": dict(block_out_channels=(16, 16), num_blocks=(2, 2), shuffle_factor=4),
    # seconds-fast tests (matches the "tiny" autoencoder preset's decoder levels)
    "tiny": dict(block_out_channels=(8, 8, 8), num_blocks=(1, 1, 1), shuffle_factor=2),
}


class PixelShuffleDecoder(ModelMixin, ConfigMixin):
    """Latent ``[B,C,h,w]`` -> image ``[B,out,h*f,w*f]`` in about [-1, 1], ``f = 2^(levels-1) * shuffle_factor``.

    Layers (``self.layers``, a Sequential whose first entries are named like DecoderTiny's, so the
    shipped weights copy over by index): ``conv3x3 latent->c, act``, then per level ``num_blocks``
    AutoencoderTinyBlocks and, between levels, ``upsample + conv3x3 c->c``; last, the head
    ``conv3x3 c -> out * r^2`` and ``PixelShuffle(r)``.
    """

    @register_to_config
    def __init__(
        self,
        latent_channels: int = 4,
        out_channels: int = 1,
        block_out_channels: Sequence[int] = (16, 16, 16),
        num_blocks: Sequence[int] = (2, 2, 2),
        upsampling_scaling_factor: int = 2,
        shuffle_factor: int = 2,
        act_fn: str = "relu",
        upsample_fn: str = "nearest",
        latent_magnitude: float = 3.0,
    ):
        super().__init__()
        chans, blocks = tuple(block_out_channels), tuple(num_blocks)
        if not chans or len(set(chans)) != 1 or len(blocks) != len(chans):
            raise ConfigError(f"decoder: block_out_channels must be equal per level and match num_blocks, got {chans} / {blocks}")
        if int(shuffle_factor) < 1 or int(upsampling_scaling_factor) < 1:
            raise ConfigError(f"decoder: shuffle_factor / upsampling_scaling_factor must be >= 1, got "
                              f"{shuffle_factor} / {upsampling_scaling_factor}")
        c = chans[0]
        layers: list[nn.Module] = [nn.Conv2d(latent_channels, c, kernel_size=3, padding=1), get_activation(act_fn)]
        for i, n in enumerate(blocks):
            layers.extend(AutoencoderTinyBlock(c, c, act_fn) for _ in range(n))
            if i < len(blocks) - 1:
                layers.append(nn.Upsample(scale_factor=upsampling_scaling_factor, mode=upsample_fn))
                layers.append(nn.Conv2d(c, c, kernel_size=3, padding=1, bias=False))
        r = int(shuffle_factor)
        layers.append(nn.Conv2d(c, out_channels * r * r, kernel_size=3, padding=1))
        layers.append(nn.PixelShuffle(r))
        self.layers = nn.Sequential(*layers)

    @property
    def upscale(self) -> int:
        """Output pixels per latent cell along each side (8 for the BEV latent)."""
        cfg = self.config
        return int(cfg.upsampling_scaling_factor) ** (len(cfg.num_blocks) - 1) * int(cfg.shuffle_factor)

    def forward(self, latents: torch.Tensor) -> torch.Tensor:
        m = float(self.config.latent_magnitude)
        x = torch.tanh(latents / m) * m  # the shipped decoder's soft clamp of the latent
        return self.layers(x).mul(2).sub(1)  # [0,1] -> [-1,1], diffusers' image convention

    def decode(self, latents: torch.Tensor, return_dict: bool = True) -> DecoderOutput | tuple[torch.Tensor]:
        """``AutoencoderTiny.decode``'s contract, so ``decode_bev`` takes either."""
        sample = self.forward(latents)
        return DecoderOutput(sample=sample) if return_dict else (sample,)

    @classmethod
    def from_tiny_decoder(cls, vae: nn.Module, **config) -> "PixelShuffleDecoder":
        """A decoder initialised from an ``AutoencoderTiny``: levels copied, the final stage folded.

        ``config`` (PixelShuffleDecoder kwargs) must keep the vae's channels; a level may have fewer
        blocks than the vae's (the first ones are copied). The vae's last level must be the linear
        full-resolution stage (0 blocks, nearest x2 upsampling) and ``shuffle_factor`` 2.
        """
        vcfg = vae.config
        old_blocks = tuple(vcfg.num_decoder_blocks)
        kwargs = dict(latent_channels=vcfg.latent_channels, out_channels=vcfg.out_channels,
                      block_out_channels=tuple(vcfg.decoder_block_out_channels)[:-1], num_blocks=old_blocks[:-1],
                      upsampling_scaling_factor=vcfg.upsampling_scaling_factor, act_fn=vcfg.act_fn,
                      upsample_fn=vcfg.upsample_fn, latent_magnitude=float(vcfg.latent_magnitude))
        kwargs.update(config)
        new = cls(**kwargs)
        ncfg = new.config
        if (old_blocks[-1] != 0 or vcfg.upsample_fn != "nearest" or int(vcfg.upsampling_scaling_factor) != 2
                or int(ncfg.shuffle_factor) != 2 or len(ncfg.num_blocks) != len(old_blocks) - 1):
            raise ConfigError(
                f"decoder: cannot fold {type(vae).__name__} (num_decoder_blocks {old_blocks}, upsample "
                f"{vcfg.upsample_fn} x{vcfg.upsampling_scaling_factor}) into shuffle_factor {ncfg.shuffle_factor} "
                f"with {len(ncfg.num_blocks)} levels")
        old = list(vae.decoder.layers)
        pos_old, pos_new = _copy_levels(new, vae)
        # old[pos_old] = final upsample, old[pos_old + 1] = conv c->c, old[pos_old + 2] = conv_out c->out
        weight, bias = fold_full_resolution_stage(old[pos_old + 1].weight, old[pos_old + 2].weight, old[pos_old + 2].bias)
        with torch.no_grad():
            new.layers[pos_new].weight.copy_(weight)
            new.layers[pos_new].bias.copy_(bias)
        return new

    @classmethod
    def from_tiny_levels(cls, vae: nn.Module, **config) -> "PixelShuffleDecoder":
        """A decoder whose levels start as the first levels of an ``AutoencoderTiny``'s decoder and
        whose head starts random: for heads that cannot be folded (``shuffle_factor`` 4 after fewer levels)."""
        new = cls(**config)
        if len(new.config.num_blocks) > len(vae.config.num_decoder_blocks) - 1:
            raise ConfigError(f"decoder: {len(new.config.num_blocks)} levels, the vae's decoder has "
                              f"{len(vae.config.num_decoder_blocks) - 1} before its full-resolution stage")
        _copy_levels(new, vae)
        return new


def _copy_levels(new: PixelShuffleDecoder, vae: nn.Module) -> tuple[int, int]:
    """Copy conv_in, each level's first blocks and the convs between levels from the vae's decoder;
    returns the layer positions after the last copied level (old, new)."""
    old_blocks = tuple(vae.config.num_decoder_blocks)
    new_blocks = tuple(int(b) for b in new.config.num_blocks)
    if any(b > a for a, b in zip(old_blocks, new_blocks)):
        raise ConfigError(f"decoder: num_blocks {new_blocks} exceeds the vae's {old_blocks}")
    old = list(vae.decoder.layers)
    _copy(new.layers[0], old[0])
    pos_old, pos_new = 2, 2
    for level, n_new in enumerate(new_blocks):
        for j in range(n_new):
            _copy(new.layers[pos_new + j], old[pos_old + j])
        pos_old, pos_new = pos_old + old_blocks[level], pos_new + n_new
        if level < len(new_blocks) - 1:  # upsample + conv between levels
            _copy(new.layers[pos_new + 1], old[pos_old + 1])
            pos_old, pos_new = pos_old + 2, pos_new + 2
    return pos_old, pos_new


def _copy(dst: nn.Module, src: nn.Module) -> None:
    copy_layer_weights(dst, src, "decoder")


def fold_full_resolution_stage(w_mid: torch.Tensor, w_out: torch.Tensor,
                               b_out: torch.Tensor | None) -> tuple[torch.Tensor, torch.Tensor]:
    """``nearest x2 -> conv3x3 w_mid (no bias) -> conv3x3 w_out + b_out`` as ``conv3x3 + PixelShuffle(2)``.

    ``w_mid`` ``[M,C,3,3]``, ``w_out`` ``[O,M,3,3]`` -> weight ``[O*4,C,3,3]``, bias ``[O*4]``. The two
    stacked 3x3 convs are one 5x5 conv at full resolution; on a nearest-upsampled input, output
    sub-pixel (py, px) of low-resolution cell (i, j) reads cells i-1..i+1, j-1..j+1 only, so each of
    the 4 phases is a 3x3 conv on the low-resolution map (exact up to the outer pixel ring).
    """
    with torch.no_grad():
        w5 = torch.zeros(w_out.shape[0], w_mid.shape[1], 5, 5, dtype=torch.float64)  # [O,C,5,5], offset -2..2
        wm, wo = w_mid.double(), w_out.double()
        for ay in range(3):
            for ax in range(3):
                for by in range(3):
                    for bx in range(3):
                        w5[:, :, ay + by, ax + bx] += torch.einsum("om,mc->oc", wo[:, :, ay, ax], wm[:, :, by, bx])
        o, c = w5.shape[:2]
        weight = torch.zeros(o, 2, 2, c, 3, 3, dtype=torch.float64)  # PixelShuffle channel = o*4 + py*2 + px
        for p_y in range(2):
            for p_x in range(2):
                for dy in range(5):
                    for dx in range(5):
                        ky, kx = (p_y + dy - 2) // 2 + 1, (p_x + dx - 2) // 2 + 1  # low-res offset -1..1 -> 0..2
                        weight[:, p_y, p_x, :, ky, kx] += w5[:, :, dy, dx]
        bias = torch.zeros(o) if b_out is None else b_out.detach().double()
        return (weight.reshape(o * 4, c, 3, 3).to(w_mid.dtype),
                bias.repeat_interleave(4).to(w_mid.dtype))


def build_decoder(preset: str, **overrides) -> PixelShuffleDecoder:
    """A randomly initialised :class:`PixelShuffleDecoder` of ``preset``."""
    if preset not in DECODER_PRESETS:
        raise ConfigError(f"decoder preset: expected one of {sorted(DECODER_PRESETS)}, got {preset!r}")
    return PixelShuffleDecoder(**dict(DECODER_PRESETS[preset], **overrides))


def check_decoder_fits(decoder: nn.Module, vae: nn.Module) -> None:
    """A decoder component must read the vae's latent and give its image size and channels."""
    vcfg, dcfg = vae.config, decoder.config
    vae_upscale = int(vcfg.upsampling_scaling_factor) ** (len(vcfg.num_decoder_blocks) - 1)
    if (int(dcfg.latent_channels) != int(vcfg.latent_channels) or int(dcfg.out_channels) != int(vcfg.out_channels)
            or decoder.upscale != vae_upscale):
        raise CheckpointError(
            f"decoder: latent {dcfg.latent_channels} ch -> {dcfg.out_channels} ch x{decoder.upscale} does not fit "
            f"the vae (latent {vcfg.latent_channels} ch -> {vcfg.out_channels} ch x{vae_upscale})")
