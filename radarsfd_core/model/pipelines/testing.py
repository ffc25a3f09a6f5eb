"""Seeded tiny pipelines for tests (random weights, built in well under a second).

Other packages' tests (the ROS node, the replay tool) use :func:`make_tiny_pipeline` instead of a
trained checkpoint; outputs are meaningless but shaped, typed and reproducible like the real thing.
"""

from __future__ import annotations

from typing import Literal

import torch

from radarsfd_core.model.models.autoencoder import build_autoencoder
from radarsfd_core.model.models.cond_encoder import RadarTokenEncoder
from radarsfd_core.model.models.unet import UNET_PRESETS, build_unet
from radarsfd_core.model.pipelines.radarsfd_pipeline import PipelineConfig, RadarSFDPipeline
from radarsfd_core.model.schedulers import make_ddim

__all__ = ["make_tiny_pipeline"]


def make_tiny_pipeline(
    seed: int = 0,
    conditioning: Literal["concat", "cross_attn"] = "concat",
    alignment: Literal["resize_bev", "resize_latent"] = "resize_latent",
    prediction_type: str = "v_prediction",
    **config: object,
) -> RadarSFDPipeline:
    """A random tiny :class:`RadarSFDPipeline` (``tiny`` AE and U-Net presets), seeded by ``seed``.

    Extra keyword arguments go to :class:`PipelineConfig` (e.g. ``num_inference_steps=2``).
    """
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        vae = build_autoencoder("tiny")
        cond = None
        if conditioning == "cross_attn":
            cond = RadarTokenEncoder(token_dim=UNET_PRESETS["tiny"]["cross_attention_dim"], hidden_channels=8)
        unet = build_unet("tiny", conditioning=conditioning, init="random", seed=seed)
    scheduler = make_ddim({"prediction_type": prediction_type})
    cfg = PipelineConfig(conditioning=conditioning, alignment=alignment, prediction_type=prediction_type, **config)
    return RadarSFDPipeline(vae, unet, scheduler, cfg, cond)
