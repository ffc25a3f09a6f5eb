"""Train the latent denoiser (``radarsfd train``) on frozen-autoencoder latents.

Per step, for a batch of cached latents z0 = E(lidar) and radar latents c = E(radar) (aligned):

1. timesteps: a share ``one_step_fraction`` of the batch at t = T-1 with x_T = 0 (the
   deterministic single-step input, Garcia et al. 2024; ``mode: regressor`` = the whole batch),
   the rest t ~ U{0..T-1} (or uniform over ``training.noisy_timesteps``) with gaussian noise eps;
2. x_t = sqrt(ab_t) z0 + sqrt(1 - ab_t) eps                              # [B,4,32,64]
3. f = U-Net([c, x_t], t)  (concat)  or  U-Net(x_t, t, tokens(radar))     # [B,4,32,64]
4. L_latent = ||f - target||^2, target = eps / v / z0 by prediction type
5. x-hat_0 from f (no clipping); decode a random latent crop through the frozen decoder
   (gradients flow through it) and add lambda_p * PixelLoss against the lidar crop
6. AdamW step (warm-up, grad clipping), EMA update: the shared :class:`~.trainer.Trainer` loop,
   which also owns resume, checkpoints, SIGTERM / ``max_minutes`` stops and DDP.

Validation runs the real :class:`RadarSFDPipeline` (EMA weights) on held-out training trajectories,
sweeps the point threshold, and writes the best pipeline (by CD) to ``RUN_DIR/best/``.
"""

from __future__ import annotations

import copy
import json
import logging
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn
from torch.utils.data import Dataset

from radarsfd_core.errors import ConfigError
from radarsfd_core.model.losses import PixelLoss, PixelLossConfig
from radarsfd_core.model.models.autoencoder import build_autoencoder, freeze_module, load_autoencoder
from radarsfd_core.model.models.cond_encoder import RadarTokenEncoder
from radarsfd_core.model.models.conditioning import decode_latent, denoise, encode_latent, radar_latent
from radarsfd_core.model.models.unet import build_unet
from radarsfd_core.model.pipelines.radarsfd_pipeline import PipelineConfig, RadarSFDPipeline
from radarsfd_core.model.schedulers import make_ddim, make_ddpm, predicted_x0, training_target
from radarsfd_core.training.config import DENOISER_DEFAULTS, config_reference
from radarsfd_core.training.data import BevDataset, LatentPairDataset, make_sources
from radarsfd_core.training.latent_cache import CacheInterrupted, build_latent_cache
from radarsfd_core.training.trainer import Trainer
from radarsfd_core.training.validation import ValResult, validate

__all__ = ["DenoiserNet", "DenoiserObjective", "DenoiserTrainer", "build_components", "train_denoiser"]

log = logging.getLogger("radarsfd.train")


class DenoiserNet(nn.Module):
    """The trainable part (U-Net + optional radar token encoder) as one forward, for DDP."""

    def __init__(self, unet: nn.Module, cond_encoder: nn.Module | None):
        super().__init__()
        self.unet = unet
        self.cond_encoder = cond_encoder

    def forward(self, noisy, t, radar_z, radar_bev):
        tokens = self.cond_encoder(radar_bev) if self.cond_encoder is not None else None
        return denoise(self.unet, noisy, t, radar_z, tokens)


class DenoiserObjective:
    """Steps 1-5 of the module docstring: the training loss of one batch (no optimiser)."""

    def __init__(self, cfg: dict[str, Any], ddpm, vae: nn.Module, pixel: PixelLoss | None, autocast,
                 memory_format=torch.contiguous_format, decoder: nn.Module | None = None):
        model_settings, settings = cfg["model"], cfg["training"]
        self.ddpm, self.vae, self.pixel, self.autocast, self.memory_format = ddpm, vae, pixel, autocast, memory_format
        self.decoder = decoder  # the pixel loss decodes with it (a model's cheaper decoder), else with the vae's
        self.num_train_timesteps = int(ddpm.config.num_train_timesteps)
        regressor = model_settings["mode"] == "regressor"
        self.one_step_fraction = 1.0 if regressor else float(settings["one_step_fraction"])
        self.zero_one_step = regressor or cfg["inference"]["init_noise"] == "zero"
        self.crop = settings["pixel_crop"]
        self.mse_weight = float(settings["latent_mse_weight"])
        listed = settings.get("noisy_timesteps")
        self.noisy_timesteps = None if listed is None else torch.tensor([int(v) for v in listed])
        if self.noisy_timesteps is not None and (len(self.noisy_timesteps) == 0 or
                                                 int(self.noisy_timesteps.min()) < 0 or
                                                 int(self.noisy_timesteps.max()) >= self.num_train_timesteps):
            raise ConfigError(f"training.noisy_timesteps: expected timesteps in 0..{self.num_train_timesteps - 1}, "
                              f"got {listed!r}")

    def draw_timesteps(self, batch_size: int, gen: torch.Generator) -> tuple[torch.Tensor, int]:
        """(timesteps [B], size of the one-step share): the first ``one_step_fraction`` of the batch at
        t = T-1, the rest t ~ U{0..T-1}, or uniform over ``training.noisy_timesteps`` when listed."""
        n_one_step = int(round(self.one_step_fraction * batch_size))
        if self.noisy_timesteps is None:
            t = torch.randint(0, self.num_train_timesteps, (batch_size,), generator=gen)
        else:  # only the timesteps the few-step sampler visits
            t = self.noisy_timesteps[torch.randint(0, len(self.noisy_timesteps), (batch_size,), generator=gen)]
        t[:n_one_step] = self.num_train_timesteps - 1
        return t, n_one_step

    def __call__(self, model: nn.Module, z0: torch.Tensor, radar_z: torch.Tensor | None,
                 radar_bev: torch.Tensor | None, lidar: torch.Tensor | None,
                 gen: torch.Generator) -> tuple[torch.Tensor, dict[str, float]]:
        ddpm, memory_format, device = self.ddpm, self.memory_format, z0.device
        # 1. timesteps and noise: the one-step share sits at t = T-1 with x_T = 0 (or gaussian)
        t, n_one_step = self.draw_timesteps(z0.shape[0], gen)
        t = t.to(device)
        noise = torch.randn(z0.shape, generator=gen).to(device)  # [B,4,32,64]
        if self.zero_one_step:
            noise[:n_one_step] = 0.0
        # 2. forward diffusion
        x_t = ddpm.add_noise(z0, noise, t)  # [B,4,32,64]
        # 3. denoiser
        with self.autocast():
            out = model(x_t.contiguous(memory_format=memory_format), t, radar_z, radar_bev)
        out = out.float()  # [B,4,32,64]
        # 4. latent loss
        mse = F.mse_loss(out, training_target(ddpm, z0, noise, t))
        loss = self.mse_weight * mse
        logs: dict[str, float] = {"latent_mse": float(mse.detach()), "pixel": 0.0}
        # 5. pixel loss on x-hat_0 through the frozen decoder, on a random latent crop
        if self.pixel is not None:
            if lidar is None:
                raise ConfigError("pixel_loss: the batch carries no lidar images")
            x0 = predicted_x0(ddpm, out, x_t, t)  # [B,4,32,64]
            if self.crop:
                h, w = int(self.crop[0]), int(self.crop[1])
                top = int(torch.randint(0, x0.shape[2] - h + 1, (1,), generator=gen))
                left = int(torch.randint(0, x0.shape[3] - w + 1, (1,), generator=gen))
            else:
                h, w, top, left = x0.shape[2], x0.shape[3], 0, 0
            with self.autocast():
                image = decode_latent(self.vae, x0[:, :, top:top + h, left:left + w].contiguous(memory_format=memory_format),
                                      self.decoder)
            target = lidar[..., 8 * top:8 * (top + h), 8 * left:8 * (left + w)].to(device)  # [B,1,8h,8w]
            pixel_loss, terms = self.pixel(image, target)
            loss = loss + pixel_loss
            logs.update(terms, pixel=float(pixel_loss.detach()))
        logs["loss"] = float(loss.detach())
        return loss, logs


def load_frozen_vae(autoencoder_settings: dict[str, Any]) -> nn.Module:
    """``path`` when it exists; else a RANDOM ``preset`` (loud warning) when one is named; else an error."""
    path, preset = autoencoder_settings.get("path"), autoencoder_settings.get("preset")
    if path and (Path(path).is_dir() or not preset):
        return load_autoencoder(path)
    if preset:
        log.warning("autoencoder: %s, RANDOM %r autoencoder (smoke tests / recipe checks only)",
                    f"no local dir {path}" if path else "no path", preset)
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(0)
            return freeze_module(build_autoencoder(preset))
    raise ConfigError("autoencoder.path: required (a dir from `radarsfd train-autoencoder` or a TAESD dir)")


def build_components(cfg: dict[str, Any]) -> dict[str, Any]:
    """vae (frozen), unet, cond_encoder (or None), ddpm, ddim from a full config."""
    model_settings = cfg["model"]
    if model_settings["mode"] not in ("diffusion", "regressor"):
        raise ConfigError(f"model.mode: expected 'diffusion' or 'regressor', got {model_settings['mode']!r}")
    vae = load_frozen_vae(cfg["autoencoder"])
    unet_settings = model_settings["unet"]
    unet = build_unet(unet_settings["preset"], model_settings["conditioning"], unet_settings["init"],
                      unet_settings["pretrained_path"], cfg["seed"], **unet_settings.get("overrides", {}))
    cond_encoder = None
    if model_settings["conditioning"] == "cross_attn":
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(cfg["seed"] + 1)
            cond_encoder = RadarTokenEncoder(token_dim=unet.config.cross_attention_dim, **model_settings["cond_encoder"])
    return dict(vae=vae, unet=unet, cond_encoder=cond_encoder, ddpm=make_ddpm(cfg["schedule"]),
                ddim=make_ddim(cfg["schedule"]))


def pipeline_config(cfg: dict[str, Any], ddim, threshold: float = 0.5, info: dict | None = None) -> PipelineConfig:
    """The inference settings a trained denoiser ships with (regressors: one step from zero)."""
    model_settings, inference = cfg["model"], cfg["inference"]
    regressor = model_settings["mode"] == "regressor"
    return PipelineConfig(
        conditioning=model_settings["conditioning"], alignment=model_settings["alignment"], mode=model_settings["mode"],
        num_inference_steps=1 if regressor else int(inference["num_inference_steps"]),
        ensemble_size=int(inference["ensemble_size"]), init_noise="zero" if regressor else inference["init_noise"],
        point_threshold=float(threshold), prediction_type=ddim.config.prediction_type,
        info=dict(info or {}, lidar_target=cfg["data"]["lidar_target"],
                  config=config_reference(cfg.get("_config_path"))),
    )


class DenoiserTrainer(Trainer):
    """The latent denoiser on :class:`Trainer`: latent cache, U-Net (+ token encoder), pipeline validation."""

    defaults = DENOISER_DEFAULTS
    progress_label = "denoiser"
    progress_fields = ("loss", "latent_mse", "pixel")

    def __init__(self, config_path: str | Path, resume: bool = False, progress: bool = True,
                 overrides: dict[str, Any] | None = None, build_cache_only: bool = False):
        super().__init__(config_path, resume, progress, overrides)
        self.build_cache_only = build_cache_only
        self.train_pairs, self.val_pairs = make_sources(self.config["data"])
        components = build_components(self.config)
        self.vae: nn.Module = components["vae"].to(self.device, memory_format=self.memory_format)
        self.unet: nn.Module = components["unet"]
        self.cond_encoder: nn.Module | None = components["cond_encoder"]
        self.ddim = components["ddim"]
        self.amp_dtype = None if self.settings["autocast"] == "none" else torch.bfloat16
        pixel_settings = PixelLossConfig.from_dict(self.config["pixel_loss"])
        pixel_loss = PixelLoss(pixel_settings).to(self.device) if pixel_settings.active else None
        self.objective = DenoiserObjective(self.config, components["ddpm"], self.vae, pixel_loss, self.autocast,
                                           self.memory_format)
        self.needs_images = pixel_loss is not None or self.cond_encoder is not None
        self.latent_cache: dict[str, Any] | None = None

    def prepare(self) -> bool:
        """Build (or finish) the latent cache: rank 0 encodes, the other ranks wait and open it."""
        cache_settings = self.config["latent_cache"]
        if cache_settings["enabled"]:
            root = Path(cache_settings["dir"]) if cache_settings["dir"] else self.run_dir / "latent_cache"

            def build(should_stop, progress: bool):
                return build_latent_cache(self.vae, self.train_pairs, root, self.config["model"]["alignment"],
                                          self.config["data"]["lidar_target"], cache_settings["batch_size"],
                                          self.device, self.amp_dtype, progress, should_stop=should_stop,
                                          encoder=cache_settings["encoder"], threads=self.settings["threads"])

            complete = True
            if self.ranks.is_main:
                try:
                    self.latent_cache = build(self.stop, self.show_progress)
                except CacheInterrupted as err:
                    log.warning("%s", err)
                    complete = False
            if self.ranks.enabled:  # rank 0 tells the waiting ranks whether the cache is there to open
                flag = torch.tensor([1.0 if complete else 0.0], device=self.device)
                torch.distributed.broadcast(flag, src=0)
                complete = bool(flag.item() > 0)
            if not complete:
                self.summary.update(stopped_by=self.stop.requested or "peer", latent_cache="incomplete")
                return False
            if not self.ranks.is_main:
                self.latent_cache = build(None, False)
            self.summary["latent_cache"] = str(self.latent_cache["dir"])
        return not self.build_cache_only

    def build_model(self) -> tuple[dict[str, nn.Module], nn.Module]:
        self.unet.to(self.device, memory_format=self.memory_format).train()
        trainable = {"unet": self.unet}
        if self.cond_encoder is not None:
            trainable["cond_encoder"] = self.cond_encoder.to(self.device).train()
        return trainable, DenoiserNet(self.unet, self.cond_encoder)

    def build_dataset(self) -> Dataset:
        lidar_target = self.config["data"]["lidar_target"]
        if self.latent_cache is not None:
            return LatentPairDataset(self.train_pairs, self.latent_cache["radar_z"], self.latent_cache["lidar_z"],
                                     lidar_target, self.needs_images)
        return BevDataset(self.train_pairs, lidar_target)

    def training_loss(self, batch: dict[str, torch.Tensor], generator: torch.Generator):
        """Latents of the batch (cached, or encoded now by the frozen autoencoder), then the objective."""
        concat = self.config["model"]["conditioning"] == "concat"
        radar_bev = batch["radar"].to(self.device) if "radar" in batch else None
        if self.latent_cache is not None:
            lidar_z = batch["lidar_z"].to(self.device)  # [B,4,32,64]
            radar_z = batch["radar_z"].to(self.device) if concat else None
        else:
            with torch.no_grad(), self.autocast():
                lidar_z = encode_latent(self.vae, batch["lidar"].to(self.device).contiguous(memory_format=self.memory_format)).float()
                radar_z = (radar_latent(self.vae, radar_bev.contiguous(memory_format=self.memory_format),
                                        self.config["model"]["alignment"]).float() if concat else None)
        return self.objective(self.model, lidar_z, radar_z, radar_bev, batch.get("lidar"), generator)

    def ema_pipeline(self) -> RadarSFDPipeline:
        """The inference pipeline with the EMA weights (copies; training continues on the originals)."""
        modules = self.ema_copies()
        return RadarSFDPipeline(self.vae, modules["unet"], copy.deepcopy(self.ddim), pipeline_config(self.config, self.ddim),
                                modules.get("cond_encoder"), device=self.device,
                                dtype="bfloat16" if self.amp_dtype else "float32",
                                channels_last=self.settings["channels_last"])

    def run_validation(self) -> tuple[ValResult, RadarSFDPipeline]:
        pipeline = self.ema_pipeline()
        steps = self.config["inference"]["num_inference_steps"]
        result = validate(lambda radar: np.atleast_3d(pipeline(radar, steps=steps, samples=1, seed=0).bev).reshape(-1, 256, 512),
                          self.val_pairs, self.config["validation"]["thresholds"], self.config["validation"]["batch_size"],
                          criterion=self.config["validation"]["criterion"])
        return result, pipeline

    def save_best(self, pipeline: RadarSFDPipeline, result: ValResult) -> None:
        scores = {k: v for k, v in result.items() if k != "per_threshold"}
        pipeline.config = replace(pipeline.config, point_threshold=float(result["threshold"]),
                                  info={**pipeline.config.info, "step": self.step, "val": scores})
        pipeline.save_pretrained(self.run_dir / "best")

    def save_final(self) -> None:
        """``RUN_DIR/final``: the EMA pipeline at the last step with the best validated threshold."""
        final = self.ema_pipeline()
        final.config = replace(final.config, info={**final.config.info, "step": self.step})
        best_config = self.run_dir / "best" / "pipeline_config.json"
        if best_config.is_file():
            best = json.loads(best_config.read_text())
            final.config = replace(final.config, point_threshold=best["point_threshold"])
            self.summary["best_val"] = best["info"].get("val")
        final.save_pretrained(self.run_dir / "final")
        self.summary["final"] = str(self.run_dir / "final")


def train_denoiser(config_path: str | Path, resume: bool = False, progress: bool = True,
                   overrides: dict[str, Any] | None = None, build_cache_only: bool = False) -> dict[str, Any]:
    """Run (or resume) denoiser training; returns a summary (best validation scores, paths)."""
    return DenoiserTrainer(config_path, resume, progress, overrides, build_cache_only).run()
