"""Losses of the denoiser and the autoencoder: latent MSE + pixel terms on decoded BEVs.

Total denoiser loss (RadarSFD, eq. "L = L_latent + lambda_p L_pixel"):

    L = ||f_theta - target||^2 + lambda_p * (l1 * L1 + ssim * (1 - SSIM) + lpips * LPIPS + bce * BCE + dice * Dice)

evaluated on ``x-hat_0`` decoded through the frozen decoder (gradients flow through it). Every term
with a positive weight is computed; a term that cannot be computed (LPIPS without local weights) is
a :class:`ConfigError` at construction, never a silent drop.

SSIM is implemented here (gaussian window 11, sigma 1.5, Wang et al. 2004) to avoid a dependency.
LPIPS (Zhang et al. 2018) uses a VGG16 trunk whose weights come from a local file (torchvision
``vgg16`` state dict, ``features.*`` keys) and the LPIPS linear heads from a second local file (the
``lpips`` package's ``vgg.pth``, ``lin{0..4}.model.1.weight`` keys); both ``.safetensors`` or ``.pth``
(read with ``weights_only=True``).
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import torch
import torch.nn.functional as F
from torch import nn

from radarsfd_core.errors import CheckpointError, ConfigError

__all__ = ["LPIPS", "PixelLoss", "PixelLossConfig", "dice_loss", "gaussian_window", "ssim"]


def gaussian_window(size: int = 11, sigma: float = 1.5, device=None, dtype=torch.float32) -> torch.Tensor:
    """Normalised 1-D gaussian ``[size]``."""
    x = torch.arange(size, device=device, dtype=dtype) - (size - 1) / 2
    g = torch.exp(-(x**2) / (2 * sigma**2))
    return g / g.sum()


def ssim(x: torch.Tensor, y: torch.Tensor, window: int = 11, sigma: float = 1.5, data_range: float = 1.0) -> torch.Tensor:
    """Mean SSIM of ``[B,C,H,W]`` images (separable gaussian window, 'valid' borders as Wang et al.)."""
    if x.shape != y.shape or x.ndim != 4:
        raise ValueError(f"ssim: expected two equal [B,C,H,W] tensors, got {tuple(x.shape)} and {tuple(y.shape)}")
    c = x.shape[1]
    g = gaussian_window(window, sigma, x.device, torch.float32)
    kh = g.view(1, 1, window, 1).expand(c, 1, window, 1)
    kw = g.view(1, 1, 1, window).expand(c, 1, 1, window)
    x, y = x.float(), y.float()

    def blur(t: torch.Tensor) -> torch.Tensor:
        return F.conv2d(F.conv2d(t, kh, groups=c), kw, groups=c)

    c1, c2 = (0.01 * data_range) ** 2, (0.03 * data_range) ** 2
    mu_x, mu_y = blur(x), blur(y)
    sxx = blur(x * x) - mu_x**2
    syy = blur(y * y) - mu_y**2
    sxy = blur(x * y) - mu_x * mu_y
    num = (2 * mu_x * mu_y + c1) * (2 * sxy + c2)
    den = (mu_x**2 + mu_y**2 + c1) * (sxx + syy + c2)
    return (num / den).mean()


def dice_loss(pred: torch.Tensor, target: torch.Tensor, eps: float = 1.0) -> torch.Tensor:
    """Soft Dice loss 1 - 2|P.T| / (|P| + |T|) per image, averaged (pred clamped to [0, 1])."""
    p = pred.float().clamp(0, 1).flatten(1)
    t = target.float().flatten(1)
    return (1 - (2 * (p * t).sum(1) + eps) / (p.sum(1) + t.sum(1) + eps)).mean()


def _load_state(path: str | Path) -> dict[str, torch.Tensor]:
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"lpips weights: {path} does not exist")
    try:
        if path.suffix == ".safetensors":
            from safetensors.torch import load_file

            return load_file(str(path))
        return torch.load(str(path), map_location="cpu", weights_only=True)
    except Exception as err:
        raise CheckpointError(f"lpips weights: cannot read {path}: {type(err).__name__}: {err}") from None


class LPIPS(nn.Module):
    """LPIPS-VGG16 distance; frozen; input images in [0, 1], 1 or 3 channels."""

    _VGG_CFG = (64, 64, "M", 128, 128, "M", 256, 256, 256, "M", 512, 512, 512, "M", 512, 512, 512)
    _TAPS = (3, 8, 15, 22, 29)  # relu1_2, relu2_2, relu3_3, relu4_3, relu5_3 in torchvision's features

    def __init__(self, vgg_weights: str | Path, lin_weights: str | Path):
        super().__init__()
        layers: list[nn.Module] = []
        c_in = 3
        for v in self._VGG_CFG:
            if v == "M":
                layers.append(nn.MaxPool2d(2, 2))
            else:
                layers += [nn.Conv2d(c_in, v, 3, padding=1), nn.ReLU(inplace=False)]
                c_in = v
        self.features = nn.Sequential(*layers)
        chans = (64, 128, 256, 512, 512)
        self.lins = nn.ModuleList(nn.Conv2d(c, 1, 1, bias=False) for c in chans)
        vgg = {k[len("features."):]: v for k, v in _load_state(vgg_weights).items() if k.startswith("features.")}
        lin = _load_state(lin_weights)
        try:
            self.features.load_state_dict(vgg, strict=True)
            for i, conv in enumerate(self.lins):
                conv.weight.data.copy_(lin[f"lin{i}.model.1.weight"])
        except (RuntimeError, KeyError) as err:
            raise CheckpointError(f"lpips weights: {vgg_weights} / {lin_weights} do not match LPIPS-VGG16: {err}") from None
        self.register_buffer("shift", torch.tensor([-0.030, -0.088, -0.188]).view(1, 3, 1, 1))
        self.register_buffer("scale", torch.tensor([0.458, 0.448, 0.450]).view(1, 3, 1, 1))
        self.requires_grad_(False)
        self.eval()

    def _feats(self, x: torch.Tensor) -> list[torch.Tensor]:
        x = (x * 2 - 1).expand(-1, 3, -1, -1)
        x = (x - self.shift) / self.scale
        out = []
        for i, layer in enumerate(self.features):
            x = layer(x)
            if i in self._TAPS:
                out.append(x / (x.norm(dim=1, keepdim=True) + 1e-10))
        return out

    def forward(self, x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
        total = x.new_zeros(())
        for lin, fx, fy in zip(self.lins, self._feats(x), self._feats(y)):
            total = total + lin((fx - fy) ** 2).mean()
        return total


@dataclass
class PixelLossConfig:
    """Weights of the pixel terms (all on decoded BEVs in [0, 1]). ``weight`` is lambda_p."""

    weight: float = 1.0
    l1: float = 1.0
    ssim: float = 0.0
    lpips: float = 0.0
    bce: float = 0.0
    dice: float = 0.0
    #: L1 weight of target-positive pixels (lidar BEVs are ~1 % occupied); 1 = plain L1
    pos_weight: float = 1.0
    lpips_vgg_weights: str | None = None
    lpips_lin_weights: str | None = None

    @classmethod
    def from_dict(cls, d: dict[str, Any] | None) -> "PixelLossConfig":
        d = dict(d or {})
        known = {f.name for f in fields(cls)}
        unknown = set(d) - known
        if unknown:
            raise ConfigError(f"pixel_loss: unknown keys {sorted(unknown)} (known: {sorted(known)})")
        return cls(**d)

    @property
    def active(self) -> bool:
        return self.weight > 0 and any(w > 0 for w in (self.l1, self.ssim, self.lpips, self.bce, self.dice))


class PixelLoss(nn.Module):
    """Weighted sum of the configured pixel terms; returns (total, {term: value})."""

    def __init__(self, cfg: PixelLossConfig):
        super().__init__()
        self.cfg = cfg
        self.lpips: LPIPS | None = None
        if cfg.lpips > 0:
            if not cfg.lpips_vgg_weights or not cfg.lpips_lin_weights:
                raise ConfigError(
                    "pixel_loss.lpips > 0 needs local weights: set pixel_loss.lpips_vgg_weights (torchvision vgg16 "
                    "state dict) and pixel_loss.lpips_lin_weights (lpips vgg.pth), or set lpips: 0"
                )
            self.lpips = LPIPS(cfg.lpips_vgg_weights, cfg.lpips_lin_weights)

    def forward(self, pred: torch.Tensor, target: torch.Tensor) -> tuple[torch.Tensor, dict[str, float]]:
        """``pred`` / ``target`` ``[B,1,H,W]`` in about [0, 1]."""
        cfg = self.cfg
        pred = pred.float()
        target = target.float()
        terms: dict[str, torch.Tensor] = {}
        if cfg.l1 > 0:
            w = 1.0 + (cfg.pos_weight - 1.0) * (target > 0).float()
            terms["l1"] = (w * (pred - target).abs()).sum() / w.sum()
        if cfg.ssim > 0:
            terms["ssim"] = 1.0 - ssim(pred, target)
        if cfg.lpips > 0:
            terms["lpips"] = self.lpips(pred.clamp(0, 1), target)
        if cfg.bce > 0:
            p = pred.clamp(1e-4, 1 - 1e-4)
            w = 1.0 + (cfg.pos_weight - 1.0) * (target > 0).float()
            terms["bce"] = F.binary_cross_entropy(p, (target > 0).float(), weight=w)
        if cfg.dice > 0:
            terms["dice"] = dice_loss(pred, (target > 0).float())
        total = pred.new_zeros(())
        for name, value in terms.items():
            total = total + getattr(cfg, name) * value
        return cfg.weight * total, {k: float(v.detach()) for k, v in terms.items()}
