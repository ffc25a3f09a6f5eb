"""Weight-space interpolation of two U-Nets of one model family (``radarsfd interpolate-unet``).

A U-Net fine-tuned from another one (the same architecture, the same frozen autoencoder) fits
its fine-tuning data better and may lose what the base model did well on recordings unlike that
data. Interpolating the weights, ``(1 - alpha) * base + alpha * finetuned`` (WiSE-FT, Wortsman et
al., CVPR 2022), keeps much of the fine-tuning gain while keeping more of the base's behaviour on
shifted data; it costs no training and the result is the shipped architecture, so its frame costs
what either end's does. Only two U-Nets on one fine-tuning path interpolate meaningfully: the
finetuned one must have started from the base (or from a common ancestor).
"""

from __future__ import annotations

import json
from pathlib import Path

import torch

from radarsfd_core.errors import ConfigError

__all__ = ["interpolate_state_dicts", "interpolate_unet_dirs"]


def interpolate_state_dicts(base: dict[str, torch.Tensor], finetuned: dict[str, torch.Tensor],
                            alpha: float) -> dict[str, torch.Tensor]:
    """``(1 - alpha) * base + alpha * finetuned`` tensor by tensor, in float32, cast back to each
    tensor's dtype. Integer tensors (counters, indices) must agree and are kept. ``alpha`` in [0, 1]:
    0 is the base, 1 the fine-tuned weights exactly."""
    if not 0.0 <= alpha <= 1.0:
        raise ConfigError(f"interpolate: alpha must be in [0, 1], got {alpha}")
    if base.keys() != finetuned.keys():
        missing = sorted(base.keys() ^ finetuned.keys())[:3]
        raise ConfigError(f"interpolate: the two U-Nets hold different tensors (e.g. {missing}); "
                          "they are not one architecture")
    out: dict[str, torch.Tensor] = {}
    for name, a in base.items():
        b = finetuned[name]
        if a.shape != b.shape:
            raise ConfigError(f"interpolate: tensor {name} has shape {tuple(a.shape)} in the base and "
                              f"{tuple(b.shape)} in the fine-tuned U-Net")
        if not a.is_floating_point():
            if not torch.equal(a, b):
                raise ConfigError(f"interpolate: integer tensor {name} differs between the U-Nets")
            out[name] = a.clone()
        elif alpha == 0.0 or alpha == 1.0:
            out[name] = (a if alpha == 0.0 else b).clone()
        else:
            out[name] = ((1.0 - alpha) * a.float() + alpha * b.float()).to(a.dtype)
    return out


def _unet_config(model_dir: Path) -> dict:
    """The U-Net's architecture config without diffusers' bookkeeping keys (``_name_or_path``...)."""
    path = model_dir / "unet" / "config.json"
    if not path.is_file():
        raise ConfigError(f"interpolate: {model_dir} has no unet/config.json (not a model directory)")
    return {k: v for k, v in json.loads(path.read_text()).items() if not k.startswith("_")}


def _unet_provenance(info: dict) -> tuple[str | None, dict | None]:
    """The training config and validation of a model's U-Net: an assembled model records them under
    ``info["unet"]``, a training run's ``best`` directory at the top level of ``info``. A model with an
    ``info["unet"]`` never falls back to the top level, which names the config of its other parts."""
    source = info["unet"] if isinstance(info.get("unet"), dict) else info
    return source.get("config"), source.get("val")


def interpolate_unet_dirs(base_dir: str | Path, finetuned_dir: str | Path, alpha: float,
                          out_dir: str | Path, export: bool = True) -> Path:
    """A model directory = ``base_dir``'s parts with the U-Net interpolated towards
    ``finetuned_dir``'s by ``alpha``. Both must be one architecture in one latent space: the same
    U-Net config, frozen autoencoder (same tensors), scheduler and pipeline settings, else a named
    error and nothing written. Calibrations do not carry over (new outputs): re-run
    ``calibrate-threshold`` / ``calibrate-confidence`` on the result."""
    from radarsfd_core.model.models.unet import load_unet
    from radarsfd_core.model.pipelines.radarsfd_pipeline import load_pipeline_config
    from radarsfd_core.training.assemble import assemble_with_component, check_same_denoiser_setting, check_same_vae

    base_dir, finetuned_dir = Path(base_dir), Path(finetuned_dir)
    if _unet_config(base_dir) != _unet_config(finetuned_dir):
        raise ConfigError(f"interpolate: the U-Nets of {base_dir} and {finetuned_dir} are different architectures")
    check_same_vae(base_dir, finetuned_dir, f"the base {base_dir}")
    check_same_denoiser_setting(base_dir, finetuned_dir)
    base_cfg, tuned_cfg = load_pipeline_config(base_dir), load_pipeline_config(finetuned_dir)
    if base_cfg.mode != tuned_cfg.mode:
        raise ConfigError(f"interpolate: {base_dir} is a {base_cfg.mode} U-Net and {finetuned_dir} a {tuned_cfg.mode} one")
    unet, tuned = load_unet(base_dir / "unet"), load_unet(finetuned_dir / "unet")
    unet.load_state_dict(interpolate_state_dicts(unet.state_dict(), tuned.state_dict(), alpha))
    # assemble_with_component records the base as ``teacher`` and the fine-tuned model as ``source``;
    # the blend's top-level info.config stays the base's (its other parts'), so the U-Net's own
    # training config is named here
    (base_config, base_val), (tuned_config, tuned_val) = _unet_provenance(base_cfg.info), _unet_provenance(tuned_cfg.info)
    info = dict(method="weight interpolation (1 - alpha) * base + alpha * finetuned", alpha=float(alpha),
                base_config=base_config, base_val=base_val, finetuned_config=tuned_config, finetuned_val=tuned_val)
    return assemble_with_component(base_dir, "unet", unet, finetuned_dir, out_dir, base_cfg.point_threshold, info, export)
