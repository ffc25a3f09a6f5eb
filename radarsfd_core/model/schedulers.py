"""Noise schedule as config: diffusers DDPM (training) / DDIM (sampling) built from one dict.

Defaults follow Marigold + Lin et al. 2024 ("Common Diffusion Noise Schedules and Sample Steps are
Flawed") + Garcia et al. 2024 ("Fine-Tuning Image-Conditional Diffusion Models is Easier than You
Think"): 1000 DDPM steps, scaled-linear betas, zero terminal SNR (``rescale_betas_zero_snr``),
``trailing`` timestep spacing (so a 1-step DDIM run starts at t = T - 1 = 999, the pure-noise step)
and no x0 clipping (latents are not bounded to [-1, 1]).

Symbols: ``alphas_cumprod[t]`` = alpha-bar_t, SNR(t) = alpha-bar_t / (1 - alpha-bar_t).
With zero terminal SNR, epsilon prediction cannot recover x0 at t = T; use ``v_prediction`` or
``sample`` with it.
"""

from __future__ import annotations

from typing import Any, Literal, TypedDict

import torch
from diffusers import DDIMScheduler, DDPMScheduler

from radarsfd_core.errors import ConfigError

__all__ = ["ScheduleConfig", "make_ddim", "make_ddpm", "predicted_x0", "snr", "training_target"]

PredictionType = Literal["epsilon", "v_prediction", "sample"]


class ScheduleConfig(TypedDict, total=False):
    num_train_timesteps: int
    beta_schedule: str
    beta_start: float
    beta_end: float
    prediction_type: PredictionType
    rescale_betas_zero_snr: bool
    timestep_spacing: str


DEFAULT_SCHEDULE: ScheduleConfig = dict(
    num_train_timesteps=1000, beta_schedule="scaled_linear", beta_start=0.00085, beta_end=0.012,
    prediction_type="v_prediction", rescale_betas_zero_snr=True, timestep_spacing="trailing",
)


def _kwargs(cfg: dict[str, Any] | None) -> dict[str, Any]:
    out = dict(DEFAULT_SCHEDULE)
    for key, value in (cfg or {}).items():
        if key not in DEFAULT_SCHEDULE:
            raise ConfigError(f"schedule: unknown key {key!r} (known: {sorted(DEFAULT_SCHEDULE)})")
        out[key] = value
    if out["prediction_type"] not in ("epsilon", "v_prediction", "sample"):
        raise ConfigError(f"schedule prediction_type: expected epsilon, v_prediction or sample, got {out['prediction_type']!r}")
    if out["timestep_spacing"] not in ("leading", "trailing", "linspace"):
        raise ConfigError(f"schedule timestep_spacing: got {out['timestep_spacing']!r}")
    if out["prediction_type"] == "epsilon" and out["rescale_betas_zero_snr"]:
        raise ConfigError(
            "schedule: prediction_type 'epsilon' cannot recover x0 at zero terminal SNR (alpha-bar_T = 0); "
            "use 'v_prediction' or 'sample', or set rescale_betas_zero_snr: false"
        )
    return dict(out, clip_sample=False)


def make_ddpm(cfg: dict[str, Any] | None = None) -> DDPMScheduler:
    """Training scheduler (``add_noise``, ``get_velocity``) from a schedule dict."""
    return DDPMScheduler(**_kwargs(cfg))


def make_ddim(cfg: dict[str, Any] | None = None) -> DDIMScheduler:
    """Sampling scheduler (deterministic DDIM, eta 0) from the same schedule dict."""
    return DDIMScheduler(**_kwargs(cfg), set_alpha_to_one=False)


def snr(scheduler: DDPMScheduler | DDIMScheduler) -> torch.Tensor:
    """SNR(t) = alpha-bar_t / (1 - alpha-bar_t) for t = 0..T-1 (float64)."""
    ab = scheduler.alphas_cumprod.to(torch.float64)
    return ab / (1.0 - ab).clamp_min(1e-30)


def _gather(values: torch.Tensor, t: torch.Tensor, like: torch.Tensor) -> torch.Tensor:
    return values.to(like.device, torch.float32)[t.long()].view(-1, *([1] * (like.ndim - 1)))


def training_target(scheduler: DDPMScheduler, x0: torch.Tensor, noise: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
    """What the network regresses for ``prediction_type``: eps, v = sqrt(ab) eps - sqrt(1-ab) x0, or x0."""
    kind = scheduler.config.prediction_type
    if kind == "epsilon":
        return noise
    if kind == "sample":
        return x0
    ab = _gather(scheduler.alphas_cumprod, t, x0)
    return ab.sqrt() * noise - (1 - ab).sqrt() * x0


def predicted_x0(scheduler: DDPMScheduler | DDIMScheduler, model_output: torch.Tensor, x_t: torch.Tensor,
                 t: torch.Tensor) -> torch.Tensor:
    """x-hat_0 from the network output (DDIM eq. 12 / v-param.), no clipping.

    epsilon: (x_t - sqrt(1-ab) eps) / sqrt(ab), with ab floored at 1e-4 so t = T stays finite;
    v: sqrt(ab) x_t - sqrt(1-ab) v; sample: the output itself.
    """
    kind = scheduler.config.prediction_type
    if kind == "sample":
        return model_output
    ab = _gather(scheduler.alphas_cumprod, t, x_t)
    if kind == "v_prediction":
        return ab.sqrt() * x_t - (1 - ab).sqrt() * model_output
    return (x_t - (1 - ab).sqrt() * model_output) / ab.clamp_min(1e-4).sqrt()
