"""Train our BEV autoencoder (TAESD family, ``AutoencoderTiny``) on radar and lidar BEVs.

Each step reconstructs a batch of lidar BEVs (a random ``lidar_crop``, the net is fully
convolutional) and the same pairs' radar BEVs (full 256x64):

    L = PixelLoss(D(E(lidar)), lidar) + radar_weight * L1(D(E(radar)), radar) + latent_l2 * mean(z^2)

Validation reconstructs full held-out lidar BEVs and scores them with the RadarHD protocol
(threshold sweep). ``RUN_DIR/best/`` is the best AutoencoderTiny by validation CD, in diffusers
format (config.json + safetensors): point a denoiser config's ``autoencoder.path`` at it.
"""

from __future__ import annotations

import json
import logging
import math
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn
from torch.utils.data import DataLoader, DistributedSampler
from tqdm import tqdm

from radarsfd_core.errors import ConfigError
from radarsfd_core.model.losses import PixelLoss, PixelLossConfig
from radarsfd_core.model.models.autoencoder import build_autoencoder, decode_bev, encode_bev
from radarsfd_core.training.checkpoint import latest_checkpoint, load_checkpoint, save_checkpoint
from radarsfd_core.training.config import AE_DEFAULTS
from radarsfd_core.training.data import BevDataset, lidar_to_target, make_sources
from radarsfd_core.training.loop import (
    CsvLog, Ema, StopFlag, autocast_for, optimizer_step, set_warmup_lr, start_run, training_batches,
)
from radarsfd_core.training.validation import validate

__all__ = ["train_autoencoder"]

log = logging.getLogger("radarsfd.train")


class _Recon(nn.Module):
    """encode -> decode as one forward (what DDP wraps)."""

    def __init__(self, vae: nn.Module):
        super().__init__()
        self.vae = vae

    def forward(self, bev: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        z = encode_bev(self.vae, bev)
        return decode_bev(self.vae, z), z


def _random_crop(x: torch.Tensor, hw: list[int] | None, gen: torch.Generator) -> torch.Tensor:
    if not hw:
        return x
    h, w = int(hw[0]), int(hw[1])
    top = int(torch.randint(0, x.shape[-2] - h + 1, (1,), generator=gen)) // 8 * 8
    left = int(torch.randint(0, x.shape[-1] - w + 1, (1,), generator=gen)) // 8 * 8
    return x[..., top:top + h, left:left + w]


def train_autoencoder(config_path: str | Path, resume: bool = False, progress: bool = True,
                      overrides: dict[str, Any] | None = None) -> dict[str, Any]:
    """Run (or resume) autoencoder training; returns a summary dict (best validation scores, paths)."""
    cfg, d, device, run_dir = start_run(config_path, AE_DEFAULTS, overrides)
    tc, dc = cfg["training"], cfg["data"]
    train_src, val_src = make_sources(dc)
    fmt = torch.channels_last if tc["channels_last"] else torch.contiguous_format
    vae = build_autoencoder(cfg["model"]["preset"], **cfg["model"]["overrides"]).to(device, memory_format=fmt)
    vae.train()
    recon = _Recon(vae)
    model: nn.Module = recon
    if d.enabled:
        model = nn.parallel.DistributedDataParallel(recon, device_ids=[device.index] if device.type == "cuda" else None)
    opt = torch.optim.AdamW(vae.parameters(), lr=tc["lr"], weight_decay=tc["weight_decay"], betas=tuple(tc["betas"]))
    ema = Ema({"vae": vae}, tc["ema_decay"]) if tc["ema_decay"] > 0 else None
    pixel = PixelLoss(PixelLossConfig.from_dict(cfg["pixel_loss"])).to(device)
    autocast = autocast_for(device, tc["autocast"])

    step, best_cd, state = 0, math.inf, {}
    if resume:
        ck = latest_checkpoint(run_dir)
        if ck is None:
            log.warning("--resume: no checkpoint in %s, starting fresh", run_dir)
        else:
            state, ema_t = load_checkpoint(ck, {"vae": vae}, opt)
            step, best_cd = int(state["step"]), float(state.get("best_cd", math.inf))
            if ema is not None and ema_t is not None:
                ema.load(ema_t, int(state.get("ema_updates", step)))
            log.info("resumed from %s at step %d", ck, step)
    csv_log = CsvLog(run_dir / "log.csv", d.is_main)
    ds = BevDataset(train_src, dc["lidar_target"])
    gen = torch.Generator().manual_seed(cfg["seed"] * 1000 + step)
    sampler = DistributedSampler(ds, seed=cfg["seed"]) if d.enabled else None
    loader = DataLoader(ds, batch_size=tc["batch_size"], shuffle=sampler is None, sampler=sampler, generator=gen,
                        num_workers=tc["num_workers"], drop_last=True, persistent_workers=False)
    if len(loader) == 0:
        raise ConfigError(f"training.batch_size: {tc['batch_size']} exceeds the {len(ds)} training pairs "
                          f"(per process); lower it or use more data (data.every, data.max_train_pairs)")

    def eval_copy() -> nn.Module:
        import copy

        m = copy.deepcopy(vae).eval()
        if ema is not None:
            ema.copy_to({"vae": m})
        return m

    def run_validation() -> tuple[dict[str, Any], nn.Module]:
        m = eval_copy()

        @torch.no_grad()
        def predict(lidar_u8: np.ndarray) -> np.ndarray:
            x = torch.from_numpy(np.stack([lidar_to_target(a, dc["lidar_target"]) for a in lidar_u8]))[:, None]
            with autocast():
                y = decode_bev(m, encode_bev(m, x.to(device).contiguous(memory_format=fmt)))
            return y.float().clamp(0, 1)[:, 0].cpu().numpy()

        res = validate(predict, val_src, cfg["validation"]["thresholds"], cfg["validation"]["batch_size"],
                       target="lidar_recon")
        return res, m

    def checkpoint() -> Path:
        st = dict(best_cd=best_cd, ema_updates=ema.num_updates if ema else 0, config=cfg,
                  elapsed_s=state.get("elapsed_s", 0.0) + stop.elapsed_s)
        return save_checkpoint(run_dir, step, {"vae": vae}, ema.shadow if ema else None, opt, st, tc["keep_checkpoints"])

    summary: dict[str, Any] = {"run_dir": str(run_dir)}
    with StopFlag(tc["max_minutes"]) as stop:
        bar = tqdm(total=tc["max_steps"], initial=step, desc="autoencoder", disable=not (progress and d.is_main),
                   dynamic_ncols=True)
        for batch in training_batches(loader, sampler, step, tc["max_steps"], stop, d, device):
            set_warmup_lr(opt, tc["lr"], step, tc["warmup_steps"])
            lidar = _random_crop(batch["lidar"], tc["lidar_crop"], gen).to(device).contiguous(memory_format=fmt)
            radar = batch["radar"].to(device).contiguous(memory_format=fmt)
            with autocast():
                lid_hat, lz = model(lidar)
                rad_hat, rz = model(radar) if tc["radar_weight"] > 0 else (None, None)
            loss, terms = pixel(lid_hat, lidar)
            if rad_hat is not None:
                loss = loss + tc["radar_weight"] * (rad_hat.float() - radar).abs().mean()
            if tc["latent_l2"] > 0:
                loss = loss + tc["latent_l2"] * lz.float().pow(2).mean()
            optimizer_step(opt, loss, vae.parameters(), tc["grad_clip"], ema)
            step += 1
            bar.update(1)
            if step % tc["log_every"] == 0 or step == 1:
                bar.set_postfix(loss=f"{float(loss.detach()):.4f}",
                                **({"left": f"{(stop.max_s - stop.elapsed_s) / 60:.0f}min"} if stop.max_s else {}))
                csv_log.write(step=step, elapsed_s=state.get("elapsed_s", 0.0) + stop.elapsed_s, kind="train", loss=float(loss.detach()),
                              lr=opt.param_groups[0]["lr"], pixel=float(loss.detach()), **terms)
            if d.is_main and step % tc["val_every_steps"] == 0:
                best_cd = _val_and_save(run_validation, step, best_cd, run_dir, csv_log, stop, bar, state)
            if d.is_main and step % tc["checkpoint_every_steps"] == 0:
                checkpoint()
        bar.close()
        if d.is_main:
            if step % tc["val_every_steps"] != 0 or not (run_dir / "best").is_dir():
                best_cd = _val_and_save(run_validation, step, best_cd, run_dir, csv_log, stop, None, state)
            ck = checkpoint()
            eval_copy().save_pretrained(str(run_dir / "final"), safe_serialization=True)
            summary.update(step=step, best_cd=best_cd, checkpoint=str(ck), best=str(run_dir / "best"),
                           stopped_by=stop.requested)
            best_json = run_dir / "best" / "val_scores.json"
            if best_json.is_file():
                summary["best_val"] = json.loads(best_json.read_text())
    return summary


def _val_and_save(run_validation, step, best_cd, run_dir, csv_log, stop, bar, state) -> float:
    res, m = run_validation()
    csv_log.write(step=step, elapsed_s=state.get("elapsed_s", 0.0) + stop.elapsed_s, kind="val", cd_mean=res["cd_mean"], cd_median=res["cd_median"],
                  mhd_mean=res["mhd_mean"], mhd_median=res["mhd_median"], threshold=res["threshold"])
    msg = f"val step {step}: CD {res['cd_mean']:.4f} MHD {res['mhd_mean']:.4f} (thr {res['threshold']})"
    (bar.write if bar is not None else log.info)(msg)
    if res["cd_mean"] < best_cd:
        best_cd = res["cd_mean"]
        m.save_pretrained(str(run_dir / "best"), safe_serialization=True)
        scores = {k: v for k, v in res.items() if k != "per_threshold"}
        (run_dir / "best" / "val_scores.json").write_text(json.dumps(dict(scores, step=step), indent=2))
    return best_cd
