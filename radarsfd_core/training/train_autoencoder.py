"""Train our BEV autoencoder (TAESD family, ``AutoencoderTiny``) on radar and lidar BEVs.

Each step reconstructs a batch of lidar BEVs (a random ``lidar_crop``, the net is fully
convolutional) and the same pairs' radar BEVs (full 256x64):

    L = PixelLoss(D(E(lidar)), lidar) + radar_weight * L1(D(E(radar)), radar) + latent_l2 * mean(z^2)

Validation reconstructs full held-out lidar BEVs and scores them with the RadarHD protocol
(threshold sweep). ``RUN_DIR/best/`` is the best AutoencoderTiny by validation CD, in diffusers
format (config.json + safetensors): point a denoiser config's ``autoencoder.path`` at it. The loop,
resume, checkpoints and DDP are the shared :class:`~.trainer.Trainer`'s.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn
from torch.utils.data import Dataset

from radarsfd_core.model.losses import PixelLoss, PixelLossConfig
from radarsfd_core.model.models.autoencoder import build_autoencoder, decode_bev, encode_bev
from radarsfd_core.training.config import AE_DEFAULTS
from radarsfd_core.training.data import BevDataset, lidar_to_target, make_sources
from radarsfd_core.training.trainer import Trainer
from radarsfd_core.training.validation import ValResult, validate

__all__ = ["AutoencoderTrainer", "EncodeDecode", "random_crop", "train_autoencoder"]


class EncodeDecode(nn.Module):
    """encode -> decode as one forward (what DDP wraps)."""

    def __init__(self, vae: nn.Module):
        super().__init__()
        self.vae = vae

    def forward(self, bev: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        latent = encode_bev(self.vae, bev)
        return decode_bev(self.vae, latent), latent


def random_crop(images: torch.Tensor, crop_hw: list[int] | None, gen: torch.Generator) -> torch.Tensor:
    """A random ``crop_hw`` window (corner on the 8-pixel latent grid) of every image; None: the whole image."""
    if not crop_hw:
        return images
    h, w = int(crop_hw[0]), int(crop_hw[1])
    top = int(torch.randint(0, images.shape[-2] - h + 1, (1,), generator=gen)) // 8 * 8
    left = int(torch.randint(0, images.shape[-1] - w + 1, (1,), generator=gen)) // 8 * 8
    return images[..., top:top + h, left:left + w]


class AutoencoderTrainer(Trainer):
    """The autoencoder on :class:`Trainer`: reconstruction loss, lidar-reconstruction validation."""

    defaults = AE_DEFAULTS
    progress_label = "autoencoder"

    def __init__(self, config_path: str | Path, resume: bool = False, progress: bool = True,
                 overrides: dict[str, Any] | None = None):
        super().__init__(config_path, resume, progress, overrides)
        self.train_pairs, self.val_pairs = make_sources(self.config["data"])
        self.vae = build_autoencoder(self.config["model"]["preset"], **self.config["model"]["overrides"])
        self.pixel_loss = PixelLoss(PixelLossConfig.from_dict(self.config["pixel_loss"])).to(self.device)

    def build_model(self) -> tuple[dict[str, nn.Module], nn.Module]:
        self.vae.to(self.device, memory_format=self.memory_format).train()
        return {"vae": self.vae}, EncodeDecode(self.vae)

    def build_dataset(self) -> Dataset:
        return BevDataset(self.train_pairs, self.config["data"]["lidar_target"])

    def training_loss(self, batch: dict[str, torch.Tensor], generator: torch.Generator):
        settings = self.settings
        lidar = random_crop(batch["lidar"], settings["lidar_crop"], generator)
        lidar = lidar.to(self.device).contiguous(memory_format=self.memory_format)
        radar = batch["radar"].to(self.device).contiguous(memory_format=self.memory_format)
        with self.autocast():
            lidar_recon, lidar_latent = self.model(lidar)
            radar_recon = self.model(radar)[0] if settings["radar_weight"] > 0 else None
        pixel_loss, terms = self.pixel_loss(lidar_recon, lidar)
        loss = pixel_loss
        if radar_recon is not None:
            loss = loss + settings["radar_weight"] * (radar_recon.float() - radar).abs().mean()
        if settings["latent_l2"] > 0:
            loss = loss + settings["latent_l2"] * lidar_latent.float().pow(2).mean()
        return loss, dict(terms, loss=float(loss.detach()), pixel=float(pixel_loss.detach()))

    def run_validation(self) -> tuple[ValResult, nn.Module]:
        vae = self.ema_copies()["vae"]
        lidar_target = self.config["data"]["lidar_target"]

        @torch.no_grad()
        def reconstruct(lidar_u8: np.ndarray) -> np.ndarray:
            x = torch.from_numpy(np.stack([lidar_to_target(image, lidar_target) for image in lidar_u8]))[:, None]
            with self.autocast():
                y = decode_bev(vae, encode_bev(vae, x.to(self.device).contiguous(memory_format=self.memory_format)))
            return y.float().clamp(0, 1)[:, 0].cpu().numpy()

        result = validate(reconstruct, self.val_pairs, self.config["validation"]["thresholds"],
                          self.config["validation"]["batch_size"], target="lidar_recon",
                          criterion=self.config["validation"]["criterion"])
        return result, vae

    def save_best(self, vae: nn.Module, result: ValResult) -> None:
        best = self.run_dir / "best"
        vae.save_pretrained(str(best), safe_serialization=True)
        scores = {k: v for k, v in result.items() if k != "per_threshold"}
        (best / "val_scores.json").write_text(json.dumps(dict(scores, step=self.step), indent=2))

    def save_final(self) -> None:
        self.ema_copies()["vae"].save_pretrained(str(self.run_dir / "final"), safe_serialization=True)
        self.summary["final"] = str(self.run_dir / "final")
        best_scores = self.run_dir / "best" / "val_scores.json"
        if best_scores.is_file():
            self.summary["best_val"] = json.loads(best_scores.read_text())


def train_autoencoder(config_path: str | Path, resume: bool = False, progress: bool = True,
                      overrides: dict[str, Any] | None = None) -> dict[str, Any]:
    """Run (or resume) autoencoder training; returns a summary dict (best validation scores, paths)."""
    return AutoencoderTrainer(config_path, resume, progress, overrides).run()
