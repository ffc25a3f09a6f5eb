"""Train the latent denoiser (``radarsfd train``) on frozen-autoencoder latents.

Per step, for a batch of cached latents z0 = E(lidar) and radar latents c = E(radar) (aligned):

1. timesteps: a share ``one_step_fraction`` of the batch at t = T-1 with x_T = 0 (the
   deterministic single-step input, Garcia et al. 2024; ``mode: regressor`` = the whole batch),
   the rest t ~ U{0..T-1} with gaussian noise eps;
2. x_t = sqrt(ab_t) z0 + sqrt(1 - ab_t) eps                              # [B,4,32,64]
3. f = U-Net([c, x_t], t)  (concat)  or  U-Net(x_t, t, tokens(radar))     # [B,4,32,64]
4. L_latent = ||f - target||^2, target = eps / v / z0 by prediction type
5. x-hat_0 from f (no clipping); decode a random latent crop through the frozen decoder
   (gradients flow through it) and add lambda_p * PixelLoss against the lidar crop
6. AdamW step (warm-up, grad clipping), EMA update.

Validation runs the real :class:`RadarSFDPipeline` (EMA weights) on held-out training trajectories,
sweeps the point threshold, and writes the best pipeline (by CD) to ``RUN_DIR/best/``.
"""

from __future__ import annotations

import copy
import json
import logging
import math
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn
from torch.utils.data import DataLoader, DistributedSampler
from tqdm import tqdm

from radarsfd_core.errors import ConfigError
from radarsfd_core.model.losses import PixelLoss, PixelLossConfig
from radarsfd_core.model.models.autoencoder import build_autoencoder, freeze_module, load_autoencoder
from radarsfd_core.model.models.cond_encoder import RadarTokenEncoder
from radarsfd_core.model.models.conditioning import decode_latent, denoise, encode_latent, radar_latent
from radarsfd_core.model.models.unet import build_unet
from radarsfd_core.model.pipelines.radarsfd_pipeline import PipelineConfig, RadarSFDPipeline
from radarsfd_core.model.schedulers import make_ddim, make_ddpm, predicted_x0, training_target
from radarsfd_core.training.checkpoint import latest_checkpoint, load_checkpoint, save_checkpoint
from radarsfd_core.training.config import DENOISER_DEFAULTS
from radarsfd_core.training.data import BevDataset, LatentPairDataset, make_sources
from radarsfd_core.training.latent_cache import CacheInterrupted, build_latent_cache
from radarsfd_core.training.loop import (
    CsvLog, Ema, StopFlag, autocast_for, optimizer_step, set_warmup_lr, start_run, training_batches,
)
from radarsfd_core.training.validation import validate

__all__ = ["DenoiserNet", "DenoiserObjective", "build_components", "train_denoiser"]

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
                 fmt=torch.contiguous_format):
        mc, tc = cfg["model"], cfg["training"]
        self.ddpm, self.vae, self.pixel, self.autocast, self.fmt = ddpm, vae, pixel, autocast, fmt
        regressor = mc["mode"] == "regressor"
        self.one_step_fraction = 1.0 if regressor else float(tc["one_step_fraction"])
        self.zero_one_step = regressor or cfg["inference"]["init_noise"] == "zero"
        self.crop = tc["pixel_crop"]
        self.mse_weight = float(tc["latent_mse_weight"])
        visited = tc.get("noisy_timesteps")
        self.noisy_timesteps = None if visited is None else torch.tensor([int(v) for v in visited])
        if self.noisy_timesteps is not None and (len(self.noisy_timesteps) == 0 or
                                                 int(self.noisy_timesteps.min()) < 0 or
                                                 int(self.noisy_timesteps.max()) >= ddpm.config.num_train_timesteps):
            raise ConfigError(f"training.noisy_timesteps: expected timesteps in 0..{ddpm.config.num_train_timesteps - 1}, "
                              f"got {visited!r}")

    def __call__(self, model: nn.Module, z0: torch.Tensor, rz: torch.Tensor | None, radar_bev: torch.Tensor | None,
                 lidar: torch.Tensor | None, gen: torch.Generator) -> tuple[torch.Tensor, dict[str, float]]:
        ddpm, fmt = self.ddpm, self.fmt
        b, T, device = z0.shape[0], ddpm.config.num_train_timesteps, z0.device
        # 1. timesteps and noise: the one-step share sits at t = T-1 with x_T = 0 (or gaussian)
        n1 = int(round(self.one_step_fraction * b))
        if self.noisy_timesteps is None:
            t = torch.randint(0, T, (b,), generator=gen).to(device)
        else:  # only the timesteps the few-step sampler visits
            t = self.noisy_timesteps[torch.randint(0, len(self.noisy_timesteps), (b,), generator=gen)].to(device)
        t[:n1] = T - 1
        noise = torch.randn(z0.shape, generator=gen).to(device)  # [B,4,32,64]
        if self.zero_one_step:
            noise[:n1] = 0.0
        # 2. forward diffusion
        x_t = ddpm.add_noise(z0, noise, t)  # [B,4,32,64]
        # 3. denoiser
        with self.autocast():
            out = model(x_t.contiguous(memory_format=fmt), t, rz, radar_bev)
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
                img = decode_latent(self.vae, x0[:, :, top:top + h, left:left + w].contiguous(memory_format=fmt))
            tgt = lidar[..., 8 * top:8 * (top + h), 8 * left:8 * (left + w)].to(device)  # [B,1,8h,8w]
            p_loss, terms = self.pixel(img, tgt)
            loss = loss + p_loss
            logs.update(terms, pixel=float(p_loss.detach()))
        logs["loss"] = float(loss.detach())
        return loss, logs


def load_frozen_vae(ac: dict[str, Any]) -> nn.Module:
    """``path`` when it exists; else a RANDOM ``preset`` (loud warning) when one is named; else an error."""
    path = ac.get("path")
    if path and (Path(path).is_dir() or not ac.get("preset")):
        return load_autoencoder(path)
    if ac.get("preset"):
        log.warning("autoencoder: %s, RANDOM %r autoencoder (smoke tests / recipe checks only)",
                    f"no local dir {path}" if path else "no path", ac["preset"])
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(0)
            return freeze_module(build_autoencoder(ac["preset"]))
    raise ConfigError("autoencoder.path: required (a dir from `radarsfd train-autoencoder` or a TAESD dir)")


def build_components(cfg: dict[str, Any]) -> dict[str, Any]:
    """vae (frozen), unet, cond_encoder (or None), ddpm, ddim from a full config."""
    mc = cfg["model"]
    if mc["mode"] not in ("diffusion", "regressor"):
        raise ConfigError(f"model.mode: expected 'diffusion' or 'regressor', got {mc['mode']!r}")
    vae = load_frozen_vae(cfg["autoencoder"])
    uc = mc["unet"]
    unet = build_unet(uc["preset"], mc["conditioning"], uc["init"], uc["pretrained_path"], cfg["seed"],
                      **uc.get("overrides", {}))
    cond = None
    if mc["conditioning"] == "cross_attn":
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(cfg["seed"] + 1)
            cond = RadarTokenEncoder(token_dim=unet.config.cross_attention_dim, **mc["cond_encoder"])
    return dict(vae=vae, unet=unet, cond_encoder=cond, ddpm=make_ddpm(cfg["schedule"]), ddim=make_ddim(cfg["schedule"]))


def pipeline_config(cfg: dict[str, Any], ddim, threshold: float = 0.5, info: dict | None = None) -> PipelineConfig:
    mc, ic = cfg["model"], cfg["inference"]
    return PipelineConfig(
        conditioning=mc["conditioning"], alignment=mc["alignment"], mode=mc["mode"],
        num_inference_steps=1 if mc["mode"] == "regressor" else int(ic["num_inference_steps"]),
        ensemble_size=int(ic["ensemble_size"]), init_noise="zero" if mc["mode"] == "regressor" else ic["init_noise"],
        point_threshold=float(threshold), prediction_type=ddim.config.prediction_type,
        info=dict(info or {}, lidar_target=cfg["data"]["lidar_target"], config=cfg.get("_config_path")),
    )


def train_denoiser(config_path: str | Path, resume: bool = False, progress: bool = True,
                   overrides: dict[str, Any] | None = None, build_cache_only: bool = False) -> dict[str, Any]:
    """Run (or resume) denoiser training; returns a summary (best validation scores, paths)."""
    cfg, d, device, run_dir = start_run(config_path, DENOISER_DEFAULTS, overrides)
    tc, dc, mc = cfg["training"], cfg["data"], cfg["model"]
    train_src, val_src = make_sources(dc)
    comps = build_components(cfg)
    fmt = torch.channels_last if tc["channels_last"] else torch.contiguous_format
    vae, unet, cond, ddpm, ddim = (comps[k] for k in ("vae", "unet", "cond_encoder", "ddpm", "ddim"))
    vae.to(device, memory_format=fmt)
    autocast = autocast_for(device, tc["autocast"])
    amp_dtype = None if tc["autocast"] == "none" else torch.bfloat16
    summary: dict[str, Any] = {"run_dir": str(run_dir)}

    with StopFlag(tc["max_minutes"]) as stop:
        # -- latent cache (rank 0 builds, the others wait)
        cache = None
        lc = cfg["latent_cache"]
        cache_root = Path(lc["dir"]) if lc["dir"] else run_dir / "latent_cache"
        if lc["enabled"]:
            if d.is_main:
                try:
                    cache = build_latent_cache(vae, train_src, cache_root, mc["alignment"], dc["lidar_target"],
                                               lc["batch_size"], device, amp_dtype, progress, should_stop=stop)
                except CacheInterrupted as err:
                    log.warning("%s", err)
                    return dict(summary, stopped_by=stop.requested, latent_cache="incomplete")
            if d.enabled:
                torch.distributed.barrier()
                if not d.is_main:
                    cache = build_latent_cache(vae, train_src, cache_root, mc["alignment"], dc["lidar_target"],
                                               lc["batch_size"], device, amp_dtype, False)
            summary["latent_cache"] = str(cache["dir"])
        if build_cache_only:
            return summary

        unet.to(device, memory_format=fmt).train()
        if cond is not None:
            cond.to(device).train()
        trainable = {"unet": unet} | ({"cond_encoder": cond} if cond is not None else {})
        net = DenoiserNet(unet, cond)
        model: nn.Module = net
        if d.enabled:
            model = nn.parallel.DistributedDataParallel(net, device_ids=[device.index] if device.type == "cuda" else None)
        params = [p for m in trainable.values() for p in m.parameters()]
        opt = torch.optim.AdamW(params, lr=tc["lr"], weight_decay=tc["weight_decay"], betas=tuple(tc["betas"]))
        ema = Ema(trainable, tc["ema_decay"]) if tc["ema_decay"] > 0 else None
        pixel_cfg = PixelLossConfig.from_dict(cfg["pixel_loss"])
        pixel = PixelLoss(pixel_cfg).to(device) if pixel_cfg.active else None

        step, best_cd, state = 0, math.inf, {}
        if resume:
            ck = latest_checkpoint(run_dir)
            if ck is None:
                log.warning("--resume: no checkpoint in %s, starting fresh", run_dir)
            else:
                state, ema_t = load_checkpoint(ck, trainable, opt)
                step, best_cd = int(state["step"]), float(state.get("best_cd", math.inf))
                if ema is not None and ema_t is not None:
                    ema.load(ema_t, int(state.get("ema_updates", step)))
                log.info("resumed from %s at step %d", ck, step)
        csv_log = CsvLog(run_dir / "log.csv", d.is_main)
        need_images = pixel is not None or cond is not None
        if cache is not None:
            ds = LatentPairDataset(train_src, cache["radar_z"], cache["lidar_z"], dc["lidar_target"], need_images)
        else:
            ds = BevDataset(train_src, dc["lidar_target"])
        gen = torch.Generator().manual_seed(cfg["seed"] * 1000 + step)
        sampler = DistributedSampler(ds, seed=cfg["seed"]) if d.enabled else None
        loader = DataLoader(ds, batch_size=tc["batch_size"], shuffle=sampler is None, sampler=sampler, generator=gen,
                            num_workers=tc["num_workers"], drop_last=True)
        if len(loader) == 0:
            raise ConfigError(f"training.batch_size: {tc['batch_size']} exceeds the {len(ds)} training pairs "
                              f"(per process); lower it or use more data (data.every, data.max_train_pairs)")

        def eval_pipeline() -> RadarSFDPipeline:
            mods = {k: copy.deepcopy(m) for k, m in trainable.items()}
            if ema is not None:
                ema.copy_to(mods)
            p = RadarSFDPipeline(vae, mods["unet"], copy.deepcopy(ddim), pipeline_config(cfg, ddim),
                                 mods.get("cond_encoder"), device=device,
                                 dtype="bfloat16" if amp_dtype else "float32", channels_last=tc["channels_last"])
            return p

        def run_validation():
            pipe = eval_pipeline()
            steps = cfg["inference"]["num_inference_steps"]
            res = validate(lambda r: np.atleast_3d(pipe(r, steps=steps, samples=1, seed=0).bev).reshape(-1, 256, 512),
                           val_src, cfg["validation"]["thresholds"], cfg["validation"]["batch_size"])
            vae.to(device)  # the pipeline froze shared vae; keep it frozen (it is)
            return res, pipe

        def checkpoint() -> Path:
            st = dict(best_cd=best_cd, ema_updates=ema.num_updates if ema else 0, config=cfg,
                      elapsed_s=state.get("elapsed_s", 0.0) + stop.elapsed_s)
            return save_checkpoint(run_dir, step, trainable, ema.shadow if ema else None, opt, st, tc["keep_checkpoints"])

        def val_and_save(bar) -> None:
            nonlocal best_cd
            res, pipe = run_validation()
            for m in trainable.values():
                m.train()
            csv_log.write(step=step, elapsed_s=state.get("elapsed_s", 0.0) + stop.elapsed_s, kind="val", cd_mean=res["cd_mean"],
                          cd_median=res["cd_median"], mhd_mean=res["mhd_mean"], mhd_median=res["mhd_median"],
                          threshold=res["threshold"])
            msg = (f"val step {step}: CD {res['cd_mean']:.4f} MHD {res['mhd_mean']:.4f} "
                   f"(median {res['cd_median']:.4f}/{res['mhd_median']:.4f}, thr {res['threshold']}, {res['n_frames']} frames)")
            (bar.write if bar is not None else log.info)(msg)
            if res["cd_mean"] < best_cd:
                best_cd = res["cd_mean"]
                scores = {k: v for k, v in res.items() if k != "per_threshold"}
                pipe.config.point_threshold = float(res["threshold"])
                pipe.config.info.update(step=step, val=scores)
                pipe.save_pretrained(run_dir / "best")

        objective = DenoiserObjective(cfg, ddpm, vae, pixel, autocast, fmt)
        bar = tqdm(total=tc["max_steps"], initial=step, desc="denoiser", disable=not (progress and d.is_main),
                   dynamic_ncols=True)
        for batch in training_batches(loader, sampler, step, tc["max_steps"], stop, d, device):
            set_warmup_lr(opt, tc["lr"], step, tc["warmup_steps"])
            radar_bev = batch["radar"].to(device) if "radar" in batch else None
            if cache is not None:
                z0 = batch["lidar_z"].to(device)  # [B,4,32,64]
                rz = batch["radar_z"].to(device) if mc["conditioning"] == "concat" else None
            else:
                with torch.no_grad(), autocast():
                    z0 = encode_latent(vae, batch["lidar"].to(device).contiguous(memory_format=fmt)).float()
                    rz = (radar_latent(vae, radar_bev.contiguous(memory_format=fmt), mc["alignment"]).float()
                          if mc["conditioning"] == "concat" else None)
            loss, logs = objective(model, z0, rz, radar_bev, batch.get("lidar"), gen)
            # 6. optimiser
            optimizer_step(opt, loss, params, tc["grad_clip"], ema)
            step += 1
            bar.update(1)
            if step % tc["log_every"] == 0 or step == 1:
                bar.set_postfix(loss=f"{logs['loss']:.4f}", mse=f"{logs['latent_mse']:.4f}", pix=f"{logs['pixel']:.4f}",
                                **({"left": f"{(stop.max_s - stop.elapsed_s) / 60:.0f}min"} if stop.max_s else {}))
                csv_log.write(step=step, elapsed_s=state.get("elapsed_s", 0.0) + stop.elapsed_s, kind="train",
                              lr=opt.param_groups[0]["lr"], **logs)
            if d.is_main and step % tc["val_every_steps"] == 0:
                val_and_save(bar)
            if d.is_main and step % tc["checkpoint_every_steps"] == 0:
                checkpoint()
        bar.close()
        if d.is_main:
            if step % tc["val_every_steps"] != 0 or not (run_dir / "best").is_dir():
                val_and_save(None)
            ck = checkpoint()
            final = eval_pipeline()
            final.config.info.update(step=step)
            best_cfg = run_dir / "best" / "pipeline_config.json"
            if best_cfg.is_file():  # carry the validated threshold over
                final.config.point_threshold = json.loads(best_cfg.read_text())["point_threshold"]
            final.save_pretrained(run_dir / "final")
            summary.update(step=step, best_cd=best_cd, checkpoint=str(ck), best=str(run_dir / "best"),
                           final=str(run_dir / "final"), stopped_by=stop.requested)
            if best_cfg.is_file():
                summary["best_val"] = json.loads(best_cfg.read_text())["info"].get("val")
    return summary
