"""Radar BEV -> cross-attention tokens, for ``conditioning: cross_attn``.

A small trainable conv stack: ``[B,1,256,64]`` radar BEV (0..1) -> three stride-2 convs ->
``[B,D,32,8]`` -> 256 tokens of width ``D`` (= the U-Net's ``cross_attention_dim``) plus a learned
position embedding (range x azimuth cell), so attention knows where a token came from.
"""

from __future__ import annotations

import torch
from diffusers.configuration_utils import ConfigMixin, register_to_config
from diffusers.models.modeling_utils import ModelMixin
from torch import nn

__all__ = ["RadarTokenEncoder"]


class RadarTokenEncoder(ModelMixin, ConfigMixin):
    """Radar BEV ``[B,1,H,W]`` -> tokens ``[B, (H/8)*(W/8), token_dim]``."""

    @register_to_config
    def __init__(self, token_dim: int = 128, hidden_channels: int = 32, in_height: int = 256, in_width: int = 64):
        super().__init__()
        c = hidden_channels
        self.net = nn.Sequential(
            nn.Conv2d(1, c, 3, padding=1), nn.SiLU(),
            nn.Conv2d(c, c, 3, stride=2, padding=1), nn.SiLU(),
            nn.Conv2d(c, 2 * c, 3, stride=2, padding=1), nn.SiLU(),
            nn.Conv2d(2 * c, token_dim, 3, stride=2, padding=1),
        )
        n_tokens = (in_height // 8) * (in_width // 8)
        self.pos = nn.Parameter(torch.zeros(1, n_tokens, token_dim))
        self.norm = nn.LayerNorm(token_dim)

    def forward(self, radar_bev: torch.Tensor) -> torch.Tensor:
        f = self.net(radar_bev)  # [B,D,H/8,W/8]
        tokens = f.flatten(2).transpose(1, 2)  # [B,N,D]
        return self.norm(tokens + self.pos)
