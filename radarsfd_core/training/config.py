"""Training configs: YAML with ``base:`` inheritance (Marigold style), merged over defaults.

``base`` is a path relative to the including file (or a list of them, applied in order); the
including file's keys override the base's, recursively for mappings. Unknown keys are errors so a
typo never silently falls back to a default.
"""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import yaml

from radarsfd_core.defaults import DEFAULT_MODEL_NAME
from radarsfd_core.errors import ConfigError
from radarsfd_core.model.schedulers import DEFAULT_SCHEDULE

__all__ = ["AE_DEFAULTS", "DECODER_DEFAULTS", "DENOISER_DEFAULTS", "RADAR_ENCODER_DEFAULTS", "UNET_DISTILL_DEFAULTS", "config_reference", "deep_merge", "load_config", "load_yaml_with_base"]

_COMMON_DATA = dict(
    source="radarhd",  # radarhd | npz
    root=None,  # RadarHD root (default: radarsfd_core.io.datasets.radarhd.default_radarhd_root())
    npz_dir=None,  # folder of *.npz with arrays radar (N,256,64) uint8 and lidar (N,256,512) uint8
    val_npz_dir=None,  # source npz: validate on this folder's pair files (a recording's held-out part), train on all of npz_dir
    radarhd_share=None,  # source npz: this share (0 < s < 1) of the training pairs drawn from RadarHD's training trajectories
    val_fraction=0.15,
    split_seed=0,
    every=1,  # keep training frames whose index is divisible by this
    val_every=10,  # same for validation frames
    max_val_frames=200,
    max_train_pairs=None,  # cap (evenly spaced) for debugging
    mirror=False,  # add the left-right mirror of every training pair (azimuth axis flipped)
    teacher_targets=None,  # folder from `radarsfd distill-targets`: training pairs learn the teacher's masks
    sim_pairs=None,  # folder from `radarsfd sim-pairs`: simulated pairs added to the training pairs only
    sim_fraction=0.2,  # share of the training pairs that are simulated when sim_pairs is set (0 < f < 1)
    lidar_target="binary",  # binary: pixel > 0 -> 1.0; intensity: pixel / 255
)

# the teacher a distillation config gets when it names none: the shipped default, the model a user has
# (every recipe under recipes/ names its own teacher, the previous stage's output)
_DEFAULT_TEACHER = f"models/{DEFAULT_MODEL_NAME}"

_COMMON_TRAINING = dict(
    batch_size=8,
    lr=3e-4,
    weight_decay=1e-2,
    betas=[0.9, 0.999],
    warmup_steps=200,
    max_steps=100_000,
    max_minutes=None,
    grad_clip=1.0,
    ema_decay=0.999,
    autocast="auto",  # auto (bf16 on CPU and CUDA) | bf16 | none
    channels_last=True,
    device="auto",  # auto | cpu | cuda
    threads=None,  # torch.set_num_threads on CPU
    num_workers=0,
    log_every=20,
    val_every_steps=500,
    checkpoint_every_steps=500,
    keep_checkpoints=2,
)

DENOISER_DEFAULTS: dict[str, Any] = dict(
    run_dir="runs/denoiser",
    seed=0,
    data=dict(_COMMON_DATA),
    autoencoder=dict(
        path=None,  # local AutoencoderTiny dir (ours from train-autoencoder, or a real TAESD)
        preset=None,  # random-init preset used when path is null or missing: debug / smoke tests only
    ),
    # dir null: RUN_DIR/latent_cache; encoder: torch | onnxruntime (the frozen encoder on ONNX Runtime,
    # CPU float32: several times faster on a CPU, training/cache_encoder.py says why)
    latent_cache=dict(enabled=True, dir="cache/latents", batch_size=16, encoder="torch"),
    model=dict(
        mode="diffusion",  # diffusion | regressor
        conditioning="concat",  # concat | cross_attn
        alignment="resize_latent",  # resize_latent | resize_bev
        unet=dict(preset="cpu_small", init="random", pretrained_path=None, overrides={}),
        cond_encoder=dict(hidden_channels=32),
    ),
    schedule=dict(DEFAULT_SCHEDULE, prediction_type="sample"),
    training=dict(
        _COMMON_TRAINING,
        one_step_fraction=0.5,  # share of each batch trained at t = T with x_T = 0 (Garcia et al.)
        noisy_timesteps=None,  # null: the noisy share draws t ~ U{0..T-1}; a list: only these (the sampler's)
        latent_mse_weight=1.0,
        pixel_crop=[16, 32],  # latent crop [h, w] decoded for the pixel loss; null = full 32x64
    ),
    pixel_loss=dict(weight=1.0, l1=1.0, ssim=0.0, lpips=0.0, bce=0.0, dice=0.0, pos_weight=1.0,
                    lpips_vgg_weights=None, lpips_lin_weights=None),
    inference=dict(num_inference_steps=1, ensemble_size=1, init_noise="zero"),
    validation=dict(thresholds=[0.05, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7], batch_size=8, criterion="cd"),
)

AE_DEFAULTS: dict[str, Any] = dict(
    run_dir="runs/autoencoder",
    seed=0,
    data=dict(_COMMON_DATA, max_val_frames=100),
    model=dict(preset="bev_cpu", overrides={}),
    training=dict(_COMMON_TRAINING, lr=1e-3, ema_decay=0.0, lidar_crop=[128, 256], radar_weight=0.5,
                  latent_l2=1e-4),
    pixel_loss=dict(weight=1.0, l1=1.0, ssim=0.0, lpips=0.0, bce=0.0, dice=0.1, pos_weight=5.0,
                    lpips_vgg_weights=None, lpips_lin_weights=None),
    validation=dict(thresholds=[0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7], batch_size=4, criterion="cd"),
)

DECODER_DEFAULTS: dict[str, Any] = dict(
    run_dir="runs/decoder",
    seed=0,
    data=dict(_COMMON_DATA),
    teacher=dict(path=_DEFAULT_TEACHER),  # pipeline dir: its vae decoder is distilled, vae + U-Net stay frozen
    decoder_latents=dict(dir="cache/decoder_latents", batch_size=8),
    # init: fold (the teacher's decoder, its full-resolution stage folded) | levels (its levels, head random)
    # | pretrained (a trained student of the same preset, pretrained_path: a decoder dir) | random
    model=dict(preset="shuffle2", init="fold", pretrained_path=None, overrides={}),
    training=dict(_COMMON_TRAINING, lr=2e-4, ema_decay=0.0, autocast="none", latent_crop=[16, 32],
                  lidar_latent_weight=1.0, predicted_latent_weight=1.0, lidar_target_weight=0.0,
                  # the teacher's occupied pixels (output > occupied_level) count occupied_weight times in
                  # the distillation L1; 1 = plain L1 (train_decoder.weighted_l1 says why)
                  occupied_weight=1.0, occupied_level=0.05),
    validation=dict(thresholds=[0.002, 0.005, 0.01, 0.02, 0.03, 0.05, 0.075, 0.1], batch_size=8, criterion="cd"),
)


RADAR_ENCODER_DEFAULTS: dict[str, Any] = dict(
    run_dir="runs/radar_encoder",
    seed=0,
    data=dict(_COMMON_DATA),
    teacher=dict(path=_DEFAULT_TEACHER),  # pipeline dir: its vae encoder is distilled, the rest stays frozen
    # init: levels (the teacher encoder's levels after the first, stem random) | random
    model=dict(preset="unshuffle2_lite", init="levels", overrides={}),
    training=dict(_COMMON_TRAINING, batch_size=16, lr=3e-4, warmup_steps=100, ema_decay=0.0, autocast="none",
                  latent_weight=1.0, predicted_latent_weight=1.0),
    validation=dict(thresholds=[0.001, 0.002, 0.005, 0.01, 0.02], batch_size=8, criterion="cd"),
)

UNET_DISTILL_DEFAULTS: dict[str, Any] = dict(
    run_dir="runs/unet_distill",
    seed=0,
    data=dict(_COMMON_DATA),
    teacher=dict(path=_DEFAULT_TEACHER),  # pipeline dir: its U-Net is distilled, the rest stays frozen
    model=dict(preset="cpu_lite", overrides={}, init="random", pretrained_path=None),  # the student; init random | pretrained
    training=dict(_COMMON_TRAINING, batch_size=16, lr=5e-4, warmup_steps=100, ema_decay=0.995, autocast="none",
                  one_step_fraction=0.5, noisy_timesteps=[999, 749, 499, 249]),
    validation=dict(thresholds=[0.001, 0.002, 0.005, 0.01, 0.02], batch_size=8, criterion="cd"),
)

def deep_merge(base: dict[str, Any], over: dict[str, Any], where: str = "", strict: bool = True) -> dict[str, Any]:
    """``over`` on top of ``base`` (recursive for dicts). With ``strict``, keys absent in base are errors."""
    out = copy.deepcopy(base)
    for key, value in over.items():
        path = f"{where}.{key}" if where else key
        if strict and key not in base:
            raise ConfigError(f"config: unknown key {path!r} (known here: {sorted(base)})")
        if isinstance(value, dict) and isinstance(base.get(key), dict) and key != "overrides":
            out[key] = deep_merge(base[key], value, path, strict)
        else:
            out[key] = copy.deepcopy(value)
    return out


def load_yaml_with_base(path: str | Path, _seen: tuple[Path, ...] = ()) -> dict[str, Any]:
    """Read ``path`` and resolve its ``base`` chain (no defaults, no key checks)."""
    path = Path(path).resolve()
    if path in _seen:
        raise ConfigError(f"config: base cycle through {path}")
    if not path.is_file():
        raise ConfigError(f"config: file {path} does not exist")
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as err:
        raise ConfigError(f"config: {path} is not valid YAML: {err}") from None
    if not isinstance(data, dict):
        raise ConfigError(f"config: {path} must be a mapping, got {type(data).__name__}")
    bases = data.pop("base", None)
    merged: dict[str, Any] = {}
    for b in [bases] if isinstance(bases, str) else (bases or []):
        merged = deep_merge(merged, load_yaml_with_base(path.parent / b, _seen + (path,)), strict=False)
    return deep_merge(merged, data, strict=False)


def load_config(path: str | Path, defaults: dict[str, Any]) -> dict[str, Any]:
    """Full config: defaults <- base chain <- file; records the source file under ``_config_path``."""
    cfg = deep_merge(defaults, load_yaml_with_base(path))
    cfg["_config_path"] = str(Path(path).resolve())
    return cfg


def config_reference(path: str | Path | None) -> str | None:
    """How a model records its training config: relative to the working directory (the repository
    root: ``recipes/default/02_denoiser.yaml``) when under it, else the file name only, never a
    machine's absolute path."""
    if not path:
        return None
    resolved = Path(path).resolve()
    try:
        return resolved.relative_to(Path.cwd().resolve()).as_posix()
    except ValueError:
        return resolved.name
