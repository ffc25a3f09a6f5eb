"""Distil a cheaper radar encoder (:class:`PixelUnshuffleEncoder`) against a model's frozen vae encoder.

The teacher is a pipeline directory (``teacher.path``, concat conditioning, deterministic single
step): its vae, U-Net, scheduler and decoder stay frozen. Only the *radar* path changes, so the
student learns, on the training radar BEVs (no cache: the teacher's encoder is cheap to run), to
reproduce two things of the teacher's:

- the radar latent ``z = E(radar)`` ``[B,4,32,8]`` (before alignment), and
- the single-step latent the U-Net predicts from it, ``x0(z)`` ``[B,4,32,64]`` (what inference decodes):

    L = w_latent * MSE(S(radar), E(radar)) + w_pred * MSE(x0(S(radar)), x0(E(radar)))

The second term is what validation scores: the U-Net is frozen but differentiable, so the student is
pushed towards the radar-latent errors the U-Net does not care about. Validation runs the teacher
pipeline with the student as its ``radar_encoder`` (1 step, K = 1, seed 0) on the validation frames
and scores it with the RadarHD protocol and a threshold sweep; the teacher is scored once on the
same frames (``RUN_DIR/teacher_val.json``). ``RUN_DIR/best/`` is the best student by validation CD;
:func:`assemble_from_run` turns teacher + student into a model directory with ``radar_encoder/``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import torch
from torch import nn

from radarsfd_core.errors import CheckpointError, ConfigError
from radarsfd_core.model.models.conditioning import denoise, encode_latent, resize_radar_latent
from radarsfd_core.model.models.pixel_unshuffle_encoder import (
    ENCODER_PRESETS, PixelUnshuffleEncoder, build_radar_encoder, check_radar_encoder_fits,
)
from radarsfd_core.training.assemble import assemble_from_run as assemble_run
from radarsfd_core.training.config import RADAR_ENCODER_DEFAULTS
from radarsfd_core.training.distillation import ComponentDistiller

__all__ = ["RadarEncoderTrainer", "assemble_from_run", "train_radar_encoder"]


class RadarEncoderTrainer(ComponentDistiller):
    """A :class:`PixelUnshuffleEncoder` distilled from a pipeline's frozen radar path."""

    defaults = RADAR_ENCODER_DEFAULTS
    component = "radar_encoder"
    progress_label = "radar encoder"
    progress_fields = ("loss", "mse_latent", "mse_pred")

    def __init__(self, config_path: str | Path, resume: bool = False, progress: bool = True,
                 overrides: dict[str, Any] | None = None):
        super().__init__(config_path, resume, progress, overrides)
        cfg = self.teacher.config
        if cfg.conditioning != "concat" or cfg.alignment != "resize_latent":
            raise ConfigError(f"teacher {self.teacher_dir}: radar-encoder distillation needs concat conditioning with "
                              f"resize_latent alignment, got {cfg.conditioning!r} / {cfg.alignment!r}")
        self.require_zero_init_noise()
        if float(self.settings["latent_weight"]) <= 0 and float(self.settings["predicted_latent_weight"]) <= 0:
            raise ConfigError("training: latent_weight and predicted_latent_weight are both 0; nothing to learn")
        self.teacher.scheduler.set_timesteps(1)
        self.t_single = self.teacher.scheduler.timesteps[0]

    # -- model ---------------------------------------------------------------------------------
    def build_model(self) -> tuple[dict[str, nn.Module], nn.Module]:
        mcfg = self.config["model"]
        if mcfg["preset"] not in ENCODER_PRESETS:
            raise ConfigError(f"model.preset: expected one of {sorted(ENCODER_PRESETS)}, got {mcfg['preset']!r}")
        if mcfg["init"] == "levels":
            kwargs = dict(ENCODER_PRESETS[mcfg["preset"]], **mcfg["overrides"])
            student = PixelUnshuffleEncoder.from_tiny_encoder(self.teacher.vae, **kwargs)
        elif mcfg["init"] == "random":
            student = build_radar_encoder(mcfg["preset"], **mcfg["overrides"])
        else:
            raise ConfigError(f"model.init: expected 'levels' or 'random', got {mcfg['init']!r}")
        try:
            check_radar_encoder_fits(student, self.teacher.vae)
        except CheckpointError as err:
            raise ConfigError(f"model: {err}") from None
        student.to(self.device, memory_format=self.memory_format).train()
        return {"radar_encoder": student}, student

    # -- objective -----------------------------------------------------------------------------
    def _single_step(self, radar_z_small: torch.Tensor) -> torch.Tensor:
        """The teacher's deterministic single step from a radar latent ``[B,4,32,8]``: x0 ``[B,4,32,64]``."""
        rz = resize_radar_latent(radar_z_small)
        x = torch.zeros_like(rz)
        out = denoise(self.teacher.unet, x.contiguous(memory_format=self.memory_format), self.t_single,
                      rz.contiguous(memory_format=self.memory_format), None)
        return self.teacher.scheduler.step(out, self.t_single, x, eta=0.0).pred_original_sample

    def training_loss(self, batch: dict[str, torch.Tensor], generator: torch.Generator):
        s = self.settings
        radar = batch["radar"].to(self.device).contiguous(memory_format=self.memory_format)
        with torch.no_grad():
            target_z = encode_latent(self.teacher.vae, radar)  # [B,4,32,8]
            target_x0 = self._single_step(target_z) if float(s["predicted_latent_weight"]) > 0 else None
        z = encode_latent(self.teacher.vae, radar, self.model)
        terms: dict[str, float] = {}
        loss = torch.zeros((), device=self.device)
        if float(s["latent_weight"]) > 0:
            mse = (z - target_z).square().mean()
            loss = loss + float(s["latent_weight"]) * mse
            terms["mse_latent"] = float(mse.detach())
        if target_x0 is not None:
            mse = (self._single_step(z) - target_x0).square().mean()
            loss = loss + float(s["predicted_latent_weight"]) * mse
            terms["mse_pred"] = float(mse.detach())
        # log.csv has one fixed header: its ``latent_mse`` column holds the radar-latent term
        return loss, dict(terms, loss=float(loss.detach()), latent_mse=terms.get("mse_latent", float("nan")))


def train_radar_encoder(config_path: str | Path, resume: bool = False, progress: bool = True,
                        overrides: dict[str, Any] | None = None) -> dict[str, Any]:
    """Run (or resume) radar-encoder distillation; returns a summary dict (best validation scores, paths)."""
    return RadarEncoderTrainer(config_path, resume, progress, overrides).run()


def assemble_from_run(config_path: str | Path, out_dir: str | Path, threshold: float | None = None,
                      overrides: dict[str, Any] | None = None, export: bool = True,
                      parts_from: str | Path | None = None) -> Path:
    """A model directory = the config's teacher + ``RUN_DIR/best`` as ``radar_encoder/`` (the best
    validation threshold unless ``threshold`` is given), its ONNX graphs exported."""
    return assemble_run(config_path, RADAR_ENCODER_DEFAULTS, "radar_encoder", PixelUnshuffleEncoder,
                        "train-radar-encoder", out_dir, threshold, overrides, export, parts_from=parts_from)
