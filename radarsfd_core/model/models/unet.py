"""The denoiser: ``diffusers.UNet2DConditionModel`` presets and Marigold's conv_in widening.

Input channels: ``concat`` conditioning feeds ``[radar latent (4), noisy lidar latent (4)]`` = 8
channels (Marigold's order); ``cross_attn`` feeds the 4-channel noisy lidar latent and attends to
radar tokens (:class:`~radarsfd_core.model.models.cond_encoder.RadarTokenEncoder`).

Presets:
- ``marigold``: the SD2 / Marigold U-Net (865 M), 8 in channels; init from a local
  ``prs-eth/marigold-depth-v1-1`` ``unet/`` dir when given;
- ``sd2``: the SD2 U-Net (4 in channels) loaded from a local dir, widened 4 -> 8 by Marigold's
  rule (:func:`widen_conv_in`: repeat the conv_in weights and halve them);
- ``cpu_small`` (3.75 M), ``cpu_lite`` (2.1 M: half the width at the two finest levels, where a
  CPU spends most of the U-Net's time; the distilled student of ``radarsfd distill-unet``),
  ``cpu_medium`` (~9 M), ``tiny`` (tests): plain ResNet levels, attention only where
  cross-attention conditioning needs it.
"""

from __future__ import annotations

import copy
import logging
from pathlib import Path
from typing import Any, Literal

import torch
from diffusers import UNet2DConditionModel

from radarsfd_core.errors import CheckpointError, ConfigError
from radarsfd_core.model.models._loading import load_diffusers_dir

__all__ = ["UNET_PRESETS", "build_unet", "load_unet", "unet_uses_cross_attention", "widen_conv_in"]

log = logging.getLogger(__name__)

LATENT_CHANNELS = 4
Conditioning = Literal["concat", "cross_attn"]

_SD2 = dict(
    sample_size=96, out_channels=4, layers_per_block=2, block_out_channels=(320, 640, 1280, 1280),
    down_block_types=("CrossAttnDownBlock2D", "CrossAttnDownBlock2D", "CrossAttnDownBlock2D", "DownBlock2D"),
    up_block_types=("UpBlock2D", "CrossAttnUpBlock2D", "CrossAttnUpBlock2D", "CrossAttnUpBlock2D"),
    mid_block_type="UNetMidBlock2DCrossAttn", attention_head_dim=(5, 10, 20, 20), cross_attention_dim=1024,
    use_linear_projection=True, norm_num_groups=32, act_fn="silu", flip_sin_to_cos=True, freq_shift=0,
)

#: preset -> UNet2DConditionModel kwargs (without in_channels, which the conditioning decides)
UNET_PRESETS: dict[str, dict[str, Any]] = {
    "marigold": _SD2,
    "sd2": _SD2,
    "cpu_small": dict(
        sample_size=(32, 64), out_channels=4, layers_per_block=1, block_out_channels=(32, 64, 128, 128),
        down_block_types=("DownBlock2D",) * 4, up_block_types=("UpBlock2D",) * 4, mid_block_type="UNetMidBlock2D",
        attention_head_dim=32, cross_attention_dim=128, norm_num_groups=16,
    ),
    "cpu_lite": dict(
        sample_size=(32, 64), out_channels=4, layers_per_block=1, block_out_channels=(16, 32, 64, 128),
        down_block_types=("DownBlock2D",) * 4, up_block_types=("UpBlock2D",) * 4, mid_block_type="UNetMidBlock2D",
        attention_head_dim=32, cross_attention_dim=128, norm_num_groups=8,
    ),
    "cpu_medium": dict(
        sample_size=(32, 64), out_channels=4, layers_per_block=1, block_out_channels=(64, 128, 256),
        down_block_types=("DownBlock2D", "DownBlock2D", "AttnDownBlock2D"),
        up_block_types=("AttnUpBlock2D", "UpBlock2D", "UpBlock2D"), mid_block_type="UNetMidBlock2D",
        attention_head_dim=32, cross_attention_dim=128, norm_num_groups=32,
    ),
    "tiny": dict(
        sample_size=(32, 64), out_channels=4, layers_per_block=1, block_out_channels=(16, 32),
        down_block_types=("DownBlock2D", "DownBlock2D"), up_block_types=("UpBlock2D", "UpBlock2D"),
        mid_block_type="UNetMidBlock2D", attention_head_dim=8, cross_attention_dim=16, norm_num_groups=8,
    ),
}


def _with_cross_attention(kwargs: dict[str, Any]) -> dict[str, Any]:
    """Swap the lowest-resolution levels of a plain preset to cross-attention blocks (and the mid block)."""
    down = list(kwargs["down_block_types"])
    up = list(kwargs["up_block_types"])
    if any("CrossAttn" in b for b in down):
        return kwargs
    n = len(down)
    for i in range(max(1, n - 2), n):  # the two lowest-resolution levels (one if only two levels)
        down[i] = "CrossAttnDownBlock2D"
        up[n - 1 - i] = "CrossAttnUpBlock2D"
    return dict(kwargs, down_block_types=tuple(down), up_block_types=tuple(up), mid_block_type="UNetMidBlock2DCrossAttn")


def unet_uses_cross_attention(unet: UNet2DConditionModel) -> bool:
    """True when any block of ``unet`` attends to ``encoder_hidden_states``."""
    blocks = list(unet.config.down_block_types) + list(unet.config.up_block_types) + [unet.config.mid_block_type or ""]
    return any("CrossAttn" in str(b) for b in blocks)


def widen_conv_in(unet: UNet2DConditionModel, in_channels: int = 2 * LATENT_CHANNELS) -> UNet2DConditionModel:
    """Marigold's rule: repeat conv_in's weights ``in_channels / old`` times and divide by that factor.

    On an input whose channel groups are identical copies the widened conv gives the original
    response, so the pretrained prior survives. Updates ``unet.config.in_channels``. In place.
    """
    old = unet.conv_in
    if in_channels % old.in_channels:
        raise ConfigError(f"in_channels: {in_channels} is not a multiple of conv_in's {old.in_channels}")
    factor = in_channels // old.in_channels
    if factor == 1:
        return unet
    new = torch.nn.Conv2d(in_channels, old.out_channels, old.kernel_size, old.stride, old.padding,
                          bias=old.bias is not None, dtype=old.weight.dtype, device=old.weight.device)
    with torch.no_grad():
        new.weight.copy_(old.weight.repeat(1, factor, 1, 1) / factor)  # [C_out, factor*C_in, k, k]
        if old.bias is not None:
            new.bias.copy_(old.bias)
    unet.conv_in = new
    unet.register_to_config(in_channels=in_channels)
    return unet


def load_unet(path: str | Path) -> UNet2DConditionModel:
    """Load a local ``UNet2DConditionModel`` directory (safetensors only); errors are CheckpointError."""
    return load_diffusers_dir(UNet2DConditionModel, path, "unet")


def build_unet(
    preset: str = "cpu_small",
    conditioning: Conditioning = "concat",
    init: Literal["random", "pretrained", "auto"] = "random",
    pretrained_path: str | Path | None = None,
    seed: int = 0,
    **overrides: Any,
) -> UNet2DConditionModel:
    """Build the denoiser.

    Args:
        preset: key of :data:`UNET_PRESETS`.
        conditioning: ``concat`` (8 in channels) or ``cross_attn`` (4 in channels, cross-attention
            blocks swapped into the plain CPU presets).
        init: ``random`` (explicit random init), ``pretrained`` (load ``pretrained_path``: a
            Marigold ``unet/`` dir for ``marigold``, an SD2 ``unet/`` dir for ``sd2``, else any
            compatible dir), ``auto`` (pretrained when the path exists, else random with a warning).
        seed: seeds the random init.
        overrides: UNet2DConditionModel kwargs replacing the preset's.
    """
    if preset not in UNET_PRESETS:
        raise ConfigError(f"unet preset: expected one of {sorted(UNET_PRESETS)}, got {preset!r}")
    if conditioning not in ("concat", "cross_attn"):
        raise ConfigError(f"conditioning: expected 'concat' or 'cross_attn', got {conditioning!r}")
    if init not in ("random", "pretrained", "auto"):
        raise ConfigError(f"unet init: expected 'random', 'pretrained' or 'auto', got {init!r}")
    in_channels = 2 * LATENT_CHANNELS if conditioning == "concat" else LATENT_CHANNELS
    if init == "auto":
        if pretrained_path is not None and Path(pretrained_path).is_dir():
            init = "pretrained"
        else:
            log.warning("unet: no local pretrained dir (%s); using RANDOM init for preset %s", pretrained_path, preset)
            init = "random"
    if init == "pretrained":
        if pretrained_path is None:
            raise ConfigError("unet pretrained_path: required when init is 'pretrained'")
        unet = load_unet(pretrained_path)
        if unet.config.in_channels != in_channels:
            if unet.config.in_channels == LATENT_CHANNELS and in_channels == 2 * LATENT_CHANNELS:
                widen_conv_in(unet, in_channels)
            else:
                raise CheckpointError(
                    f"unet: {pretrained_path} has in_channels {unet.config.in_channels}, conditioning "
                    f"{conditioning!r} needs {in_channels}"
                )
        return unet
    kwargs = copy.deepcopy(UNET_PRESETS[preset])
    if conditioning == "cross_attn":
        kwargs = _with_cross_attention(kwargs)
    for key, value in overrides.items():
        kwargs[key] = tuple(value) if isinstance(value, list) else value
    kwargs["in_channels"] = in_channels
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        try:
            return UNet2DConditionModel(**kwargs)
        except (ValueError, TypeError) as err:
            raise ConfigError(f"unet: preset {preset!r} with overrides {overrides}: {err}") from None
