"""``radarsfd train --assemble DIR --parts-from MODEL``: a denoiser run's U-Net beside another
model's cheaper parts, only when both share the frozen autoencoder, scheduler and settings; the
parts model's calibrations (fitted on its own outputs) are not carried over."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from safetensors.torch import load_file

from radarsfd_core.errors import CheckpointError, ConfigError
from radarsfd_core.model.pipelines.radarsfd_pipeline import RadarSFDPipeline
from radarsfd_core.model.pipelines.testing import make_tiny_pipeline
from radarsfd_core.training.assemble import assemble_denoiser_run
from radarsfd_core.training.config import DENOISER_DEFAULTS

REPO = Path(__file__).resolve().parents[3]
CONFIG = REPO / "recipes" / "debug.yaml"
RUN_VAL = {"cd_mean": 0.3, "cd_median": 0.25, "mhd_mean": 0.2, "mhd_median": 0.15, "n_frames": 2, "threshold": 0.3}


@pytest.fixture
def parts(tmp_path, tiny_teacher) -> Path:
    """A tiny single-step model with a decoder and a radar encoder, and calibrations of its own."""
    return tiny_teacher(tmp_path / "parts", decoder=True, radar_encoder=True, point_thresholds={"1x4": 0.2})


def _run(tmp_path: Path, vae_seed: int = 2, **config) -> dict:
    """RUN_DIR/best of a denoiser run: another U-Net (seed 7) over the vae of seed ``vae_seed``."""
    vae = make_tiny_pipeline(seed=vae_seed).vae
    pipe = make_tiny_pipeline(seed=7, **dict(dict(prediction_type="sample", init_noise="zero", point_threshold=0.3,
                                                  info={"step": 5, "val": RUN_VAL}), **config))
    RadarSFDPipeline(vae, pipe.unet, pipe.scheduler, pipe.config).save_pretrained(tmp_path / "run" / "best")
    return {"run_dir": str(tmp_path / "run")}


def test_the_runs_unet_goes_in_beside_the_parts(tmp_path, parts, check_assembled):
    out = assemble_denoiser_run(CONFIG, DENOISER_DEFAULTS, parts, tmp_path / "out", overrides=_run(tmp_path))
    run_unet = load_file(str(tmp_path / "run" / "best" / "unet" / "diffusion_pytorch_model.safetensors"))
    got_unet = load_file(str(out / "unet" / "diffusion_pytorch_model.safetensors"))
    assert run_unet.keys() == got_unet.keys() and all(torch.equal(run_unet[k], got_unet[k]) for k in run_unet)
    for part in ("decoder", "radar_encoder"):
        assert (out / part).is_dir()
    cfg = json.loads((out / "pipeline_config.json").read_text())
    assert cfg["point_thresholds"] == {} and cfg["confidence_maps"] == {}  # the parts model's own calibrations
    check_assembled(out, "unet", RUN_VAL)
    pipe = RadarSFDPipeline.from_pretrained(out)
    assert pipe.decoder is not None and pipe.radar_encoder is not None
    radar = np.random.default_rng(0).integers(0, 256, (256, 64), dtype=np.uint8)
    assert np.isfinite(pipe(radar).bev).all()


def test_a_regressor_run_keeps_its_mode_beside_a_diffusion_models_parts(tmp_path, parts):
    """The same-budget regressor control gets the same parts as the diffusion run it is compared with."""
    out = assemble_denoiser_run(CONFIG, DENOISER_DEFAULTS, parts, tmp_path / "out",
                                overrides=_run(tmp_path, mode="regressor"))
    assert json.loads((out / "pipeline_config.json").read_text())["mode"] == "regressor"
    assert json.loads((parts / "pipeline_config.json").read_text())["mode"] == "diffusion"
    pipe = RadarSFDPipeline.from_pretrained(out)
    assert pipe.config.mode == "regressor" and pipe.radar_encoder is not None


def test_parts_from_another_latent_space_or_setting_are_refused(tmp_path, parts):
    with pytest.raises(CheckpointError, match="latent space"):
        assemble_denoiser_run(CONFIG, DENOISER_DEFAULTS, parts, tmp_path / "a", overrides=_run(tmp_path, vae_seed=3))
    with pytest.raises(ConfigError, match="alignment"):
        assemble_denoiser_run(CONFIG, DENOISER_DEFAULTS, parts, tmp_path / "b",
                              overrides=_run(tmp_path, alignment="resize_bev"))
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()


def test_assembling_before_training_is_a_clear_error(tmp_path, parts):
    with pytest.raises(CheckpointError, match="train first"):
        assemble_denoiser_run(CONFIG, DENOISER_DEFAULTS, parts, tmp_path / "out",
                              overrides={"run_dir": str(tmp_path / "nothing")})
