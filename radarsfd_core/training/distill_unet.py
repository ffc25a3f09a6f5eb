"""Distil a smaller denoiser U-Net against a model's frozen U-Net (``radarsfd distill-unet``).

With a cheap decoder and radar encoder shipped, the U-Net is most of a frame's model time. The
student is a narrower ``UNet2DConditionModel`` (``model.preset``, e.g. ``cpu_lite``) trained from a
random start (``model.init: random``) or from an earlier student of the same preset (``model.init:
pretrained`` + ``model.pretrained_path``, e.g. a shipped model's ``unet/`` when its teacher improved)
to reproduce the teacher's x0 prediction on the inputs the samplers give it:

- a share ``one_step_fraction`` of each batch at the deterministic single step (x_T = 0, t = T), the
  shipped default setting;
- the rest at a timestep drawn from the trailing sampler's timesteps of 1, 2 and 4 steps
  (``training.noisy_timesteps``; t = T with gaussian x_T is what the K-sample ensemble feeds), with
  x_t = the scheduler's noising of the teacher's own single-step latent, so multi-step sampling and
  the ensemble keep working with the student.

    L = MSE(x0_student(x_t, t, z), x0_teacher(x_t, t, z)),  z = the teacher's radar latent

The radar latent ``z`` comes from the teacher's radar path (its ``radar_encoder`` component when it
has one), so the student learns on exactly what inference feeds it. Data: the radar BEVs of the
training frames (no lidar, no cache: the teacher runs in the loop). Validation runs the teacher
pipeline with the student as its U-Net (1 step, K = 1, seed 0); the teacher is scored once on the
same frames (``RUN_DIR/teacher_val.json``). ``RUN_DIR/best/`` is the best student by validation CD;
:func:`assemble_from_run` turns teacher + student into a model directory.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import torch
from diffusers import UNet2DConditionModel
from torch import nn

from radarsfd_core.errors import ConfigError
from radarsfd_core.model.models.conditioning import denoise, radar_latent
from radarsfd_core.model.models.unet import UNET_PRESETS, build_unet, load_unet, unet_uses_cross_attention
from radarsfd_core.model.schedulers import predicted_x0
from radarsfd_core.training.assemble import assemble_from_run as assemble_run
from radarsfd_core.training.config import UNET_DISTILL_DEFAULTS
from radarsfd_core.training.distillation import ComponentDistiller, load_pretrained_student

__all__ = ["UNetDistiller", "assemble_from_run", "distill_unet"]

LATENT_HW = (32, 64)


class UNetDistiller(ComponentDistiller):
    """A smaller U-Net distilled from a pipeline's frozen U-Net."""

    defaults = UNET_DISTILL_DEFAULTS
    component = "unet"
    progress_label = "U-Net"
    progress_fields = ("loss", "mse_one_step", "mse_noisy")

    def __init__(self, config_path: str | Path, resume: bool = False, progress: bool = True,
                 overrides: dict[str, Any] | None = None):
        super().__init__(config_path, resume, progress, overrides)
        s = self.settings
        cfg = self.teacher.config
        if cfg.conditioning != "concat":
            raise ConfigError(f"teacher {self.teacher_dir}: U-Net distillation needs concat conditioning, "
                              f"got {cfg.conditioning!r}")
        self.require_zero_init_noise()
        self.one_step_fraction = 1.0 if cfg.mode == "regressor" else float(s["one_step_fraction"])
        if not 0.0 < self.one_step_fraction <= 1.0:
            raise ConfigError(f"training.one_step_fraction: expected 0 < f <= 1, got {self.one_step_fraction}")
        scheduler = self.teacher.scheduler
        scheduler.set_timesteps(1)
        self.t_single = int(scheduler.timesteps[0])  # the trailing single step's t = T
        t_max = int(scheduler.config.num_train_timesteps) - 1
        self.noisy_timesteps = torch.tensor([int(v) for v in s["noisy_timesteps"]])
        if len(self.noisy_timesteps) == 0 or int(self.noisy_timesteps.min()) < 0 or int(self.noisy_timesteps.max()) > t_max:
            raise ConfigError(f"training.noisy_timesteps: expected timesteps in 0..{t_max}, got {s['noisy_timesteps']}")
        for module in (self.teacher.vae, self.teacher.unet, self.teacher.radar_encoder):
            if module is not None:
                module.requires_grad_(False)

    # -- model ---------------------------------------------------------------------------------
    def build_model(self) -> tuple[dict[str, nn.Module], nn.Module]:
        mcfg = self.config["model"]
        if mcfg["preset"] not in UNET_PRESETS:
            raise ConfigError(f"model.preset: expected one of {sorted(UNET_PRESETS)}, got {mcfg['preset']!r}")
        if mcfg["init"] not in ("random", "pretrained"):
            raise ConfigError(f"model.init: expected 'random' or 'pretrained', got {mcfg['init']!r}")
        student = build_unet(mcfg["preset"], "concat", init="random", seed=int(self.config["seed"]),
                             **mcfg["overrides"])
        if mcfg["init"] == "pretrained":
            student = load_pretrained_student(mcfg["pretrained_path"], load_unet, student.config, "U-Net")
        if unet_uses_cross_attention(student):
            raise ConfigError(f"model.preset {mcfg['preset']!r}: a concat-conditioned student has no cross-attention")
        teacher_cfg = self.teacher.unet.config
        if (student.config.in_channels, student.config.out_channels) != (teacher_cfg.in_channels, teacher_cfg.out_channels):
            raise ConfigError(f"model: student in/out channels {student.config.in_channels}/{student.config.out_channels} "
                              f"differ from the teacher's {teacher_cfg.in_channels}/{teacher_cfg.out_channels}")
        student.to(self.device, memory_format=self.memory_format).train()
        return {"unet": student}, student

    # -- objective -----------------------------------------------------------------------------
    def inputs(self, radar: torch.Tensor, generator: torch.Generator
               ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, int, torch.Tensor | None]:
        """(radar latent z [B,4,32,64], x_t [B,4,32,64], t [B], n_one_step, x0 [B,4,32,64] or None) of a
        radar batch: the first ``n_one_step`` at (x_T = 0, t = T), the rest at a listed timestep noised
        from the teacher's single-step latent ``x0`` (computed only when there is a rest; it is also
        the one-step share's target). All from the frozen teacher."""
        t = self.teacher
        z = radar_latent(t.vae, radar, t.config.alignment, LATENT_HW, t.radar_encoder).float()
        b = z.shape[0]
        n_one = b if t.config.mode == "regressor" else max(1, round(self.one_step_fraction * b))
        timesteps = torch.full((b,), self.t_single, dtype=torch.long)
        x_t = torch.zeros_like(z)
        x0 = None
        if n_one < b:
            x0 = predicted_x0(t.scheduler, self._call(t.unet, x_t, timesteps, z), x_t, timesteps)
            pick = torch.randint(len(self.noisy_timesteps), (b - n_one,), generator=generator)
            timesteps[n_one:] = self.noisy_timesteps[pick]
            noise = torch.randn(x0[n_one:].shape, generator=generator).to(self.device)
            x_t[n_one:] = t.scheduler.add_noise(x0[n_one:], noise, timesteps[n_one:].to(self.device))
        return z, x_t, timesteps, n_one, x0

    def _call(self, unet: nn.Module, x_t: torch.Tensor, timesteps: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
        fmt = self.memory_format
        return denoise(unet, x_t.contiguous(memory_format=fmt), timesteps.to(self.device),
                       z.contiguous(memory_format=fmt), None).float()

    def training_loss(self, batch: dict[str, torch.Tensor], generator: torch.Generator):
        radar = batch["radar"].to(self.device).contiguous(memory_format=self.memory_format)
        scheduler = self.teacher.scheduler
        with torch.no_grad():
            z, x_t, timesteps, n_one, x0 = self.inputs(radar, generator)
            if x0 is None:  # every sample at the single step
                target = predicted_x0(scheduler, self._call(self.teacher.unet, x_t, timesteps, z), x_t, timesteps)
            else:  # the single step's x0 is its share's target; the teacher runs again on the noised rest only
                rest = slice(n_one, None)
                noisy = self._call(self.teacher.unet, x_t[rest], timesteps[rest], z[rest])
                target = torch.cat([x0[:n_one], predicted_x0(scheduler, noisy, x_t[rest], timesteps[rest])])
        pred = predicted_x0(scheduler, self._call(self.model, x_t, timesteps, z), x_t, timesteps)
        err = (pred - target).square().mean(dim=(1, 2, 3))  # [B]
        loss = err.mean()
        terms = {"loss": float(loss.detach()), "latent_mse": float(loss.detach()),
                 "mse_one_step": float(err[:n_one].mean().detach())}
        if n_one < err.shape[0]:
            terms["mse_noisy"] = float(err[n_one:].mean().detach())
        return loss, terms


def distill_unet(config_path: str | Path, resume: bool = False, progress: bool = True,
                 overrides: dict[str, Any] | None = None) -> dict[str, Any]:
    """Run (or resume) U-Net distillation; returns a summary dict (best validation scores, paths)."""
    return UNetDistiller(config_path, resume, progress, overrides).run()


def assemble_from_run(config_path: str | Path, out_dir: str | Path, threshold: float | None = None,
                      overrides: dict[str, Any] | None = None, export: bool = True,
                      parts_from: str | Path | None = None) -> Path:
    """A model directory = the config's teacher with ``RUN_DIR/best`` as its ``unet/`` (the best
    validation threshold unless ``threshold`` is given), its ONNX graphs exported."""
    return assemble_run(config_path, UNET_DISTILL_DEFAULTS, "unet", UNet2DConditionModel, "distill-unet",
                        out_dir, threshold, overrides, export, parts_from=parts_from)
