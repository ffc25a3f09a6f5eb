"""U-Net distillation on a tiny teacher (with a decoder and a radar encoder, as the shipped default
has): the one-step targets are inference's single step on inference's radar latent, the rest sit at
the sampler's timesteps; training and resume, the best student, and a model directory assembled
from it (the smaller U-Net beside the teacher's other parts, exported graphs equal to torch)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Callable

import numpy as np
import pytest
import torch

from radarsfd_core.errors import CheckpointError, ConfigError
from radarsfd_core.model.pipelines.radarsfd_pipeline import RadarSFDPipeline
from radarsfd_core.model.pipelines.testing import make_tiny_pipeline
from radarsfd_core.training.distill_unet import UNetDistiller, assemble_from_run, distill_unet

REPO = Path(__file__).resolve().parents[3]
CONFIG = REPO / "recipes" / "default" / "05_unet_lite.yaml"
STUDENT = {"block_out_channels": [8, 16], "norm_num_groups": 4}  # narrower than the tiny teacher's (16, 32)


@pytest.fixture(scope="module")
def teacher_dir(tmp_path_factory, tiny_teacher) -> Path:
    """A tiny single-step teacher with decoder and radar-encoder components."""
    return tiny_teacher(tmp_path_factory.mktemp("teacher"), decoder=True, radar_encoder=True)


@pytest.fixture
def overrides(tmp_path, distill_overrides) -> Callable[..., dict]:
    """``overrides(pairs, teacher, **training)``: this config's test overrides."""
    def make(pairs: Path, teacher: Path, **training) -> dict:
        return distill_overrides(tmp_path, pairs, teacher, {"preset": "tiny", "overrides": STUDENT}, batch_size=4,
                                 **training)
    return make


def test_one_step_targets_are_inferences_single_step_and_the_rest_the_samplers_timesteps(
        tmp_path, make_npz_pairs, teacher_dir, overrides):
    pairs = make_npz_pairs(tmp_path / "pairs", n_files=2, n=2)
    trainer = UNetDistiller(CONFIG, progress=False, overrides=overrides(pairs, teacher_dir))
    radar = np.random.default_rng(0).integers(0, 256, (4, 256, 64), dtype=np.uint8)
    x = torch.from_numpy(radar.astype(np.float32) / 255)[:, None]
    with torch.no_grad():
        z, x_t, timesteps, n_one, x0 = trainer.inputs(x, torch.Generator().manual_seed(0))
        target = trainer._call(trainer.teacher.unet, x_t, timesteps, z)  # prediction_type sample: x0
    assert n_one == 2  # one_step_fraction 0.5 of 4
    inferred, _, _, _ = trainer.teacher.predict_latents(radar, steps=1, samples=1, seed=0)
    torch.testing.assert_close(target[:n_one], inferred[:n_one], rtol=0, atol=1e-6)
    torch.testing.assert_close(x0[:n_one], inferred[:n_one], rtol=0, atol=1e-6)  # the loss's one-step targets
    assert torch.all(x_t[:n_one] == 0) and torch.all(timesteps[:n_one] == 999)
    assert set(timesteps[n_one:].tolist()) <= {999, 749, 499, 249}
    assert float(x_t[n_one:].abs().mean()) > 0.1  # noised inputs, not zeros


def test_distil_resume_and_assemble(tmp_path, make_npz_pairs, teacher_dir, check_assembled, overrides):
    pairs = make_npz_pairs(tmp_path / "pairs", n_files=3, n=2)
    over = overrides(pairs, teacher_dir)
    first = distill_unet(CONFIG, progress=False, overrides=dict(over, training=dict(over["training"], max_steps=2)))
    assert first["step"] == 2
    resumed = distill_unet(CONFIG, resume=True, progress=False, overrides=over)
    assert resumed["step"] == 3 and resumed["resumed_from"].endswith("step_0000002")
    run = tmp_path / "run"
    teacher_val = json.loads((run / "teacher_val.json").read_text())
    best = json.loads((run / "best" / "val_scores.json").read_text())
    assert best["n_frames"] == teacher_val["n_frames"] == 2 and best["teacher"]["cd_mean"] == teacher_val["cd_mean"]
    log = (run / "log.csv").read_text()
    assert ",val," in log and ",train," in log

    out = assemble_from_run(CONFIG, tmp_path / "lite", overrides=over)
    for part in ("decoder", "radar_encoder", "vae"):  # the teacher's other parts came along
        assert (out / part).is_dir()
    assert json.loads((out / "unet" / "config.json").read_text())["block_out_channels"] == STUDENT["block_out_channels"]
    check_assembled(out, "unet", best)
    pipe = RadarSFDPipeline.from_pretrained(out)
    radar = np.random.default_rng(1).integers(0, 256, (256, 64), dtype=np.uint8)
    assert np.isfinite(pipe(radar, steps=2, samples=2, seed=0).bev).all()  # multi-step and ensembles still run
    with pytest.raises(ConfigError, match="exists"):
        assemble_from_run(CONFIG, out, overrides=over)


def test_assemble_without_a_trained_student_is_a_clear_error(tmp_path, make_npz_pairs, teacher_dir, overrides):
    pairs = make_npz_pairs(tmp_path / "pairs", n_files=2, n=2)
    with pytest.raises(CheckpointError, match="train first"):
        assemble_from_run(CONFIG, tmp_path / "out", overrides=overrides(pairs, teacher_dir))


def test_teachers_and_settings_it_cannot_use_are_named(tmp_path, make_npz_pairs, teacher_dir, overrides):
    pairs = make_npz_pairs(tmp_path / "pairs", n_files=2, n=2)
    gaussian = make_tiny_pipeline(seed=1, prediction_type="sample", init_noise="gaussian")
    with pytest.raises(ConfigError, match="init_noise"):
        UNetDistiller(CONFIG, progress=False, overrides=overrides(pairs, gaussian.save_pretrained(tmp_path / "g")))
    cross = make_tiny_pipeline(seed=1, conditioning="cross_attn").save_pretrained(tmp_path / "cross")
    with pytest.raises(ConfigError, match="concat conditioning"):
        UNetDistiller(CONFIG, progress=False, overrides=overrides(pairs, cross))
    with pytest.raises(ConfigError, match="noisy_timesteps"):
        UNetDistiller(CONFIG, progress=False, overrides=overrides(pairs, teacher_dir, noisy_timesteps=[1000]))


def test_a_distillation_continues_from_an_earlier_student_of_the_same_preset(
        tmp_path, make_npz_pairs, teacher_dir, overrides):
    """``model.init: pretrained``: a new distillation (a better teacher) starts from an earlier student's
    weights; a student of another architecture or a path without one is named."""
    from radarsfd_core.model.models.unet import load_unet

    pairs = make_npz_pairs(tmp_path / "pairs", n_files=3, n=2)
    over = overrides(pairs, teacher_dir)
    distill_unet(CONFIG, progress=False, overrides=dict(over, training=dict(over["training"], max_steps=2)))
    best = tmp_path / "run" / "best"
    trained = load_unet(best).state_dict()
    fresh = UNetDistiller(CONFIG, progress=False, overrides=over).build_model()[1].state_dict()
    assert any(not torch.equal(trained[k], fresh[k]) for k in trained)  # two steps moved the weights

    cont = dict(over, run_dir=str(tmp_path / "run2"), model=dict(over["model"], init="pretrained", pretrained_path=str(best)))
    started = UNetDistiller(CONFIG, progress=False, overrides=cont).build_model()[1].state_dict()
    assert started.keys() == trained.keys() and all(torch.equal(started[k], trained[k]) for k in trained)

    wider = dict(cont, model=dict(cont["model"], overrides=dict(STUDENT, block_out_channels=[16, 32])))
    with pytest.raises(ConfigError, match="block_out_channels"):
        UNetDistiller(CONFIG, progress=False, overrides=wider).build_model()
    missing = dict(cont, model=dict(cont["model"], pretrained_path=str(tmp_path / "nowhere")))
    with pytest.raises(ConfigError, match="not a U-Net directory"):
        UNetDistiller(CONFIG, progress=False, overrides=missing).build_model()
    with pytest.raises(ConfigError, match="model.init"):
        UNetDistiller(CONFIG, progress=False, overrides=dict(cont, model=dict(cont["model"], init="fold"))).build_model()
