"""Radar-encoder distillation on a tiny teacher: the training target is inference's single step,
training and resume, the best encoder, and a model directory assembled from it (radar_encoder
component next to the teacher's decoder, exported graphs equal to torch)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Callable

import numpy as np
import pytest
import torch

from radarsfd_core.errors import CheckpointError, ConfigError
from radarsfd_core.model.models.conditioning import encode_latent
from radarsfd_core.model.pipelines.testing import make_tiny_pipeline
from radarsfd_core.training.train_radar_encoder import RadarEncoderTrainer, assemble_from_run, train_radar_encoder

REPO = Path(__file__).resolve().parents[3]
CONFIG = REPO / "recipes" / "default" / "04_radar_encoder.yaml"


@pytest.fixture(scope="module")
def teacher_dir(tmp_path_factory, tiny_teacher) -> Path:
    """A tiny single-step teacher with a decoder component (as the shipped default has)."""
    return tiny_teacher(tmp_path_factory.mktemp("teacher"), decoder=True)


@pytest.fixture
def overrides(tmp_path, distill_overrides) -> Callable[..., dict]:
    """``overrides(pairs, teacher, **training)``: this config's test overrides."""
    def make(pairs: Path, teacher: Path, **training) -> dict:
        return distill_overrides(tmp_path, pairs, teacher, {"preset": "tiny", "init": "levels"}, **training)
    return make


def test_the_training_target_is_inferences_single_step(tmp_path, make_npz_pairs, teacher_dir, overrides):
    pairs = make_npz_pairs(tmp_path / "pairs", n_files=2, n=2)
    trainer = RadarEncoderTrainer(CONFIG, progress=False, overrides=overrides(pairs, teacher_dir))
    radar = np.random.default_rng(0).integers(0, 256, (2, 256, 64), dtype=np.uint8)
    x = torch.from_numpy(radar.astype(np.float32) / 255)[:, None]
    with torch.no_grad():
        target = trainer._single_step(encode_latent(trainer.teacher.vae, x))
    inferred, _, _, _ = trainer.teacher.predict_latents(radar, steps=1, samples=1, seed=0)
    torch.testing.assert_close(target, inferred, rtol=0, atol=1e-6)


def test_distil_resume_and_assemble(tmp_path, make_npz_pairs, teacher_dir, check_assembled, overrides):
    pairs = make_npz_pairs(tmp_path / "pairs", n_files=3, n=2)
    over = overrides(pairs, teacher_dir)
    first = train_radar_encoder(CONFIG, progress=False, overrides=dict(over, training=dict(over["training"], max_steps=2)))
    assert first["step"] == 2
    resumed = train_radar_encoder(CONFIG, resume=True, progress=False, overrides=over)
    assert resumed["step"] == 3 and resumed["resumed_from"].endswith("step_0000002")
    run = tmp_path / "run"
    teacher_val = json.loads((run / "teacher_val.json").read_text())
    best = json.loads((run / "best" / "val_scores.json").read_text())
    assert best["n_frames"] == teacher_val["n_frames"] == 2 and best["teacher"]["cd_mean"] == teacher_val["cd_mean"]
    log = (run / "log.csv").read_text()
    assert ",val," in log and ",train," in log

    out = assemble_from_run(CONFIG, tmp_path / "fastenc", overrides=over)
    assert (out / "radar_encoder").is_dir() and (out / "decoder").is_dir()  # the teacher's decoder came along
    check_assembled(out, "radar_encoder", best)
    with pytest.raises(ConfigError, match="exists"):
        assemble_from_run(CONFIG, out, overrides=over)


def test_assemble_without_a_trained_encoder_is_a_clear_error(tmp_path, make_npz_pairs, teacher_dir, overrides):
    pairs = make_npz_pairs(tmp_path / "pairs", n_files=2, n=2)
    with pytest.raises(CheckpointError, match="train first"):
        assemble_from_run(CONFIG, tmp_path / "out", overrides=overrides(pairs, teacher_dir))


def test_teachers_it_cannot_distil_are_named(tmp_path, make_npz_pairs, overrides):
    pairs = make_npz_pairs(tmp_path / "pairs", n_files=2, n=2)
    gaussian = make_tiny_pipeline(seed=1, prediction_type="sample", init_noise="gaussian")
    path = gaussian.save_pretrained(tmp_path / "gaussian")
    with pytest.raises(ConfigError, match="init_noise"):
        RadarEncoderTrainer(CONFIG, progress=False, overrides=overrides(pairs, path))
    cross = make_tiny_pipeline(seed=1, conditioning="cross_attn").save_pretrained(tmp_path / "cross")
    with pytest.raises(ConfigError, match="concat conditioning"):
        RadarEncoderTrainer(CONFIG, progress=False, overrides=overrides(pairs, cross))
