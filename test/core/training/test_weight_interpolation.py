"""``radarsfd interpolate-unet``: the U-Net between a base and a fine-tuned U-Net, among the base's
parts, only for one architecture in one latent space; the weights are the exact blend."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch
from safetensors.torch import load_file

from radarsfd_core.cli import main
from radarsfd_core.errors import CheckpointError, ConfigError
from radarsfd_core.model.pipelines.radarsfd_pipeline import RadarSFDPipeline
from radarsfd_core.model.pipelines.testing import make_tiny_pipeline
from radarsfd_core.training.weight_interpolation import interpolate_state_dicts, interpolate_unet_dirs

UNET = Path("unet") / "diffusion_pytorch_model.safetensors"


@pytest.fixture
def base(tmp_path, tiny_teacher) -> Path:
    """A tiny single-step model with a decoder and a radar encoder (the shipped default's parts)."""
    return tiny_teacher(tmp_path / "base", decoder=True, radar_encoder=True)


def _finetuned(base: Path, out: Path, vae_seed: int | None = None, **config) -> Path:
    """``base`` with its U-Net weights moved (a stand-in for fine-tuning), optionally over another vae."""
    pipe = RadarSFDPipeline.from_pretrained(base)
    with torch.no_grad():
        for p in pipe.unet.parameters():
            p.add_(0.01)
    vae = make_tiny_pipeline(seed=vae_seed).vae if vae_seed is not None else pipe.vae
    cfg = replace(pipe.config, **config)
    RadarSFDPipeline(vae, pipe.unet, pipe.scheduler, cfg, decoder=pipe.decoder,
                     radar_encoder=pipe.radar_encoder).save_pretrained(out)
    return out


def test_the_blend_is_exact_and_its_ends_are_the_two_unets(tmp_path, base):
    tuned = _finetuned(base, tmp_path / "tuned")
    a, b = load_file(str(base / UNET)), load_file(str(tuned / UNET))
    for alpha in (0.0, 0.3, 1.0):
        out = interpolate_unet_dirs(base, tuned, alpha, tmp_path / f"out{alpha}", export=False)
        got = load_file(str(out / UNET))
        for k in a:
            assert torch.allclose(got[k], (1 - alpha) * a[k] + alpha * b[k], atol=1e-7), k
        if alpha in (0.0, 1.0):
            assert all(torch.equal(got[k], (a if alpha == 0.0 else b)[k]) for k in a)
    info = json.loads((tmp_path / "out0.3" / "pipeline_config.json").read_text())["info"]["unet"]
    assert info["alpha"] == 0.3 and info["teacher"] == base.name and info["source"] == tuned.name
    pipe = RadarSFDPipeline.from_pretrained(tmp_path / "out0.3")
    assert pipe.decoder is not None and pipe.radar_encoder is not None
    radar = np.random.default_rng(0).integers(0, 256, (256, 64), dtype=np.uint8)
    assert np.isfinite(pipe(radar).bev).all()


def test_the_command_writes_an_exported_model(tmp_path, base, capsys):
    tuned = _finetuned(base, tmp_path / "tuned")
    assert main(["interpolate-unet", str(base), str(tuned), "--alpha", "0.5", "--out", str(tmp_path / "m")]) == 0
    assert (tmp_path / "m" / "onnx_manifest.json").is_file() and "calibrate" in capsys.readouterr().out


def test_unets_of_another_latent_space_setting_or_shape_are_refused(tmp_path, base):
    with pytest.raises(CheckpointError, match="latent space"):
        interpolate_unet_dirs(base, _finetuned(base, tmp_path / "v", vae_seed=3), 0.5, tmp_path / "a", export=False)
    with pytest.raises(ConfigError, match="alignment"):
        interpolate_unet_dirs(base, _finetuned(base, tmp_path / "s", alignment="resize_bev"), 0.5, tmp_path / "b",
                              export=False)
    with pytest.raises(ConfigError, match=r"alpha must be in \[0, 1\]"):
        interpolate_unet_dirs(base, _finetuned(base, tmp_path / "t"), 1.5, tmp_path / "c", export=False)
    assert not any((tmp_path / d).exists() for d in ("a", "b", "c"))
    good = load_file(str(base / UNET))
    other = dict(good)
    name = next(iter(other))
    other[name] = torch.zeros(3)
    with pytest.raises(ConfigError, match="shape"):
        interpolate_state_dicts(good, other, 0.5)
    with pytest.raises(ConfigError, match="different tensors"):
        interpolate_state_dicts(good, {k: v for k, v in good.items() if k != name}, 0.5)


def test_the_blend_names_the_training_config_and_validation_of_each_unet(tmp_path, base):
    """A fine-tuned U-Net usually comes from a training run's ``best`` (config and validation at the
    top of ``info``), the base from an assembled model (under ``info["unet"]``): both are recorded."""
    run_val = {"cd_mean": 0.15, "mhd_mean": 0.12}
    tuned = _finetuned(base, tmp_path / "tuned", info={"config": "config/finetune.yaml", "val": run_val})
    pipe = RadarSFDPipeline.from_pretrained(base)
    assembled_base = tmp_path / "assembled"
    RadarSFDPipeline(pipe.vae, pipe.unet, pipe.scheduler,
                     replace(pipe.config, info={"config": "config/parts.yaml",
                                                "unet": {"config": "config/base_unet.yaml", "val": {"cd_mean": 0.2}}}),
                     decoder=pipe.decoder, radar_encoder=pipe.radar_encoder).save_pretrained(assembled_base)
    out = interpolate_unet_dirs(assembled_base, tuned, 0.5, tmp_path / "blend", export=False)
    info = json.loads((out / "pipeline_config.json").read_text())["info"]
    assert info["unet"]["finetuned_config"] == "config/finetune.yaml" and info["unet"]["finetuned_val"] == run_val
    assert info["unet"]["base_config"] == "config/base_unet.yaml" and info["unet"]["base_val"] == {"cd_mean": 0.2}
    assert info["config"] == "config/parts.yaml"
    # a blend as the base has no single training config: nothing is named, not its parts' config
    again = json.loads((interpolate_unet_dirs(out, tuned, 0.5, tmp_path / "blend2", export=False)
                        / "pipeline_config.json").read_text())["info"]["unet"]
    assert again["base_config"] is None and again["base_val"] is None
