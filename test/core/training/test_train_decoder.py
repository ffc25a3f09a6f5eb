"""Decoder distillation on a tiny teacher: latents computed once, the folded start, training, resume,
the best decoder, and a model directory assembled from it (decoder component, exported graphs)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Callable

import numpy as np
import pytest
import torch

from radarsfd_core.errors import CheckpointError, ConfigError
from radarsfd_core.model.models._loading import load_diffusers_dir
from radarsfd_core.model.models.pixel_shuffle_decoder import PixelShuffleDecoder
from radarsfd_core.training.train_decoder import (
    DecoderTrainer, assemble_from_run, train_decoder, weighted_l1,
)

REPO = Path(__file__).resolve().parents[3]
CONFIG = REPO / "recipes" / "default" / "03_decoder.yaml"


@pytest.fixture(scope="module")
def teacher_dir(tmp_path_factory, tiny_teacher) -> Path:
    """A tiny single-step teacher, no distilled components."""
    return tiny_teacher(tmp_path_factory.mktemp("teacher"))


@pytest.fixture
def overrides(tmp_path, distill_overrides) -> Callable[..., dict]:
    """``overrides(pairs, teacher, **training)``: this config's test overrides."""
    def make(pairs: Path, teacher: Path, **training) -> dict:
        return distill_overrides(tmp_path, pairs, teacher, {"preset": "tiny", "init": "fold"},
                                 sections={"decoder_latents": {"dir": str(tmp_path / "cache")}},
                                 **dict({"latent_crop": [8, 16]}, **training))
    return make


def test_distil_resume_and_assemble(tmp_path, make_npz_pairs, teacher_dir, check_assembled, overrides):
    pairs = make_npz_pairs(tmp_path / "pairs", n_files=3, n=2)
    over = overrides(pairs, teacher_dir)
    first = train_decoder(CONFIG, progress=False, overrides=dict(over, training=dict(over["training"], max_steps=2)))
    assert first["step"] == 2
    resumed = train_decoder(CONFIG, resume=True, progress=False, overrides=over)
    assert resumed["step"] == 3 and resumed["resumed_from"].endswith("step_0000002")
    run = tmp_path / "run"
    # the latents were computed once and read back on resume (one cache per pair list: train, validation)
    caches = sorted(p for p in (tmp_path / "cache").iterdir() if p.is_dir())
    assert len(caches) == 2 and all(json.loads((c / "meta.json").read_text())["n_done"] > 0 for c in caches)
    teacher_val = json.loads((run / "teacher_val.json").read_text())
    best = json.loads((run / "best" / "val_scores.json").read_text())
    assert best["n_frames"] == teacher_val["n_frames"] == 2 and best["teacher"]["cd_mean"] == teacher_val["cd_mean"]
    log = (run / "log.csv").read_text()
    header = log.splitlines()[0].split(",")
    train_rows = [row.split(",") for row in log.splitlines()[1:] if ",train," in row]
    assert train_rows and all(float(row[header.index("l1")]) >= 0 for row in train_rows) and ",val," in log
    student = load_diffusers_dir(PixelShuffleDecoder, run / "best", "decoder")
    assert student.upscale == 8

    out = assemble_from_run(CONFIG, tmp_path / "fastdec", overrides=over)
    check_assembled(out, "decoder", best)
    with pytest.raises(ConfigError, match="exists"):
        assemble_from_run(CONFIG, out, overrides=over)


def test_folded_start_matches_the_teacher_away_from_the_crop_border(tmp_path, make_npz_pairs, teacher_dir, overrides):
    """Step 0 of the distillation: the folded student already gives the teacher's output inside the crop."""
    pairs = make_npz_pairs(tmp_path / "pairs", n_files=2, n=2)
    trainer = DecoderTrainer(CONFIG, progress=False, overrides=overrides(pairs, teacher_dir))
    trainer.prepare()
    modules, student = trainer.build_model()
    z = torch.from_numpy(np.asarray(trainer.train_latents["pred_z"][:2], dtype=np.float32))
    from radarsfd_core.model.models.conditioning import decode_latent

    with torch.no_grad():
        ref = decode_latent(trainer.teacher.vae, z)
        got = decode_latent(trainer.teacher.vae, z, student.eval())
    assert ref.std() > 1e-3
    torch.testing.assert_close(got[..., 1:-1, 1:-1], ref[..., 1:-1, 1:-1], rtol=0, atol=2e-5)


def test_assemble_without_a_trained_decoder_is_a_clear_error(tmp_path, make_npz_pairs, teacher_dir, overrides):
    pairs = make_npz_pairs(tmp_path / "pairs", n_files=2, n=2)
    with pytest.raises(CheckpointError, match="train first"):
        assemble_from_run(CONFIG, tmp_path / "out", overrides=overrides(pairs, teacher_dir))


def test_teacher_fingerprint_follows_the_latent_not_the_threshold(tmp_path, teacher_dir):
    import shutil
    from dataclasses import replace

    from radarsfd_core.model.pipelines.radarsfd_pipeline import load_pipeline_config, write_pipeline_config
    from radarsfd_core.training.decoder_latents import teacher_fingerprint

    model = Path(shutil.copytree(teacher_dir, tmp_path / "t"))
    before = teacher_fingerprint(model)
    config = load_pipeline_config(model)
    write_pipeline_config(model, replace(config, point_threshold=0.123, info={"note": "recalibrated"}))
    assert teacher_fingerprint(model) == before  # a new threshold does not change a latent
    write_pipeline_config(model, replace(config, alignment="resize_bev"))
    assert teacher_fingerprint(model) != before
    write_pipeline_config(model, config)
    weights = model / "unet" / "diffusion_pytorch_model.safetensors"
    data = bytearray(weights.read_bytes())
    data[-3] ^= 0x01
    weights.write_bytes(bytes(data))
    assert teacher_fingerprint(model) != before


def test_weighted_l1_counts_the_teachers_occupied_pixels_more():
    """A student that outputs an empty BEV loses little under plain L1 on a mostly empty target, and
    much more once the occupied pixels are weighted: that is what keeps a random head from collapsing."""
    target = torch.zeros(1, 1, 10, 10)
    target[0, 0, 0, :2] = 1.0  # 2 % of the pixels occupied
    empty = torch.zeros_like(target)
    assert float(weighted_l1(empty, target)) == pytest.approx(0.02)  # 1 = plain L1: the mean
    assert float(weighted_l1(empty, target, 20.0)) == pytest.approx(40 / (98 + 40))
    off_empty = target.clone()
    off_empty[0, 0, 5, 5] = 0.5  # an error on an empty pixel weighs 1
    assert float(weighted_l1(off_empty, target, 20.0)) == pytest.approx(0.5 / 138)
    with pytest.raises(ConfigError, match="occupied_weight"):
        weighted_l1(empty, target, 0.5)


def test_the_occupied_weight_reaches_the_training_loss(tmp_path, make_npz_pairs, teacher_dir, overrides):
    pairs = make_npz_pairs(tmp_path / "pairs", n_files=2, n=2)
    losses = {}
    for w in (1.0, 50.0):
        # occupied_level 0.5: the tiny teacher's BEV sits at 0.47-0.52, so part of it counts as occupied
        over = overrides(pairs, teacher_dir, occupied_weight=w, occupied_level=0.5)
        trainer = DecoderTrainer(CONFIG, progress=False, overrides=over)
        trainer.prepare()
        modules, trainer.model = trainer.build_model()
        batch = next(iter(torch.utils.data.DataLoader(trainer.build_dataset(), batch_size=2)))
        losses[w] = trainer.training_loss(batch, torch.Generator().manual_seed(0))[1]["l1_lidar"]
    assert losses[1.0] != pytest.approx(losses[50.0], rel=1e-3)
    with pytest.raises(ConfigError, match="occupied_weight"):  # named when the trainer starts
        DecoderTrainer(CONFIG, progress=False, overrides=overrides(pairs, teacher_dir, occupied_weight=0.5))


def test_a_run_continues_from_a_trained_student_of_the_same_preset(tmp_path, make_npz_pairs, teacher_dir, overrides):
    """``init: pretrained`` starts a new run (new loss weight, new lr) from another run's best student."""
    pairs = make_npz_pairs(tmp_path / "pairs", n_files=2, n=2)
    over = overrides(pairs, teacher_dir)
    train_decoder(CONFIG, progress=False, overrides=dict(over, training=dict(over["training"], max_steps=2)))
    best = tmp_path / "run" / "best"
    trained = load_diffusers_dir(PixelShuffleDecoder, best, "decoder").state_dict()
    folded = DecoderTrainer(CONFIG, progress=False, overrides=over).build_model()[1].state_dict()
    assert any(not torch.equal(trained[k], folded[k]) for k in trained)  # two steps moved the weights

    cont = dict(over, run_dir=str(tmp_path / "run2"), model=dict(over["model"], init="pretrained", pretrained_path=str(best)))
    started = DecoderTrainer(CONFIG, progress=False, overrides=cont).build_model()[1].state_dict()
    assert all(torch.equal(started[k], trained[k]) for k in trained)

    other = dict(cont, model=dict(cont["model"], overrides={"num_blocks": [1, 1]}))
    with pytest.raises(ConfigError, match="num_blocks"):
        DecoderTrainer(CONFIG, progress=False, overrides=other).build_model()
    missing = dict(cont, model=dict(cont["model"], pretrained_path=str(tmp_path / "nowhere")))
    with pytest.raises(ConfigError, match="not a decoder directory"):
        DecoderTrainer(CONFIG, progress=False, overrides=missing).build_model()


def test_assemble_puts_the_decoder_into_another_models_parts(tmp_path, make_npz_pairs, teacher_dir, overrides):
    """``--parts-from MODEL``: the decoder distilled against the teacher ships with MODEL's radar encoder and
    U-Net, which share the teacher's vae; a model with another vae is refused and nothing is written."""
    from radarsfd_core.model.pipelines.radarsfd_pipeline import RadarSFDPipeline
    from radarsfd_core.model.pipelines.testing import make_tiny_pipeline

    pairs = make_npz_pairs(tmp_path / "pairs", n_files=2, n=2)
    over = overrides(pairs, teacher_dir)
    train_decoder(CONFIG, progress=False, overrides=dict(over, training=dict(over["training"], max_steps=2)))
    from radarsfd_core.model.models.pixel_unshuffle_encoder import ENCODER_PRESETS, PixelUnshuffleEncoder
    from radarsfd_core.model.models.unet import build_unet

    teacher = RadarSFDPipeline.from_pretrained(teacher_dir)  # another U-Net and a radar encoder on the same vae
    parts = RadarSFDPipeline(teacher.vae, build_unet("tiny", init="random", seed=9), teacher.scheduler, teacher.config,
                             radar_encoder=PixelUnshuffleEncoder.from_tiny_encoder(teacher.vae, **ENCODER_PRESETS["tiny"]),
                             ).save_pretrained(tmp_path / "parts")
    out = assemble_from_run(CONFIG, tmp_path / "out", overrides=over, parts_from=parts)
    pipe = RadarSFDPipeline.from_pretrained(out)
    assert pipe.radar_encoder is not None and (out / "single_step.onnx").is_file()
    for comp in ("radar_encoder", "unet"):
        assert (out / comp / "diffusion_pytorch_model.safetensors").read_bytes() == \
            (parts / comp / "diffusion_pytorch_model.safetensors").read_bytes()
    assert (out / "decoder" / "diffusion_pytorch_model.safetensors").read_bytes() == \
        (tmp_path / "run" / "best" / "diffusion_pytorch_model.safetensors").read_bytes()
    info = json.loads((out / "pipeline_config.json").read_text())["info"]["decoder"]
    assert info["parts_from"].endswith("parts") and info["teacher"].endswith(teacher_dir.name)

    other_vae = make_tiny_pipeline(seed=3, prediction_type="sample", init_noise="zero").save_pretrained(tmp_path / "other")
    with pytest.raises(CheckpointError, match="vae is not the teacher"):
        assemble_from_run(CONFIG, tmp_path / "out2", overrides=over, parts_from=other_vae)
    assert not (tmp_path / "out2").exists()


def test_the_best_student_is_chosen_by_the_validation_criterion(tmp_path, make_npz_pairs, teacher_dir, overrides):
    """``validation.criterion: cd+mhd``: the kept student and its threshold minimise CD + MHD, not CD alone."""
    from radarsfd_core.eval.threshold_calibration import choose_threshold

    pairs = make_npz_pairs(tmp_path / "pairs", n_files=2, n=2)
    over = overrides(pairs, teacher_dir, max_steps=6, val_every_steps=1, lr=3e-2, warmup_steps=0)
    over["validation"] = dict(over.get("validation", {}), criterion="cd+mhd", thresholds=[0.3, 0.45, 0.5, 0.55, 0.7])
    train_decoder(CONFIG, progress=False, overrides=over)
    run = tmp_path / "run"
    lines = (run / "log.csv").read_text().splitlines()
    header = lines[0].split(",")
    rows = [dict(zip(header, line.split(","))) for line in lines[1:] if ",val," in line]
    sums = {int(r["step"]): float(r["cd_mean"]) + float(r["mhd_mean"]) for r in rows}
    best = json.loads((run / "best" / "val_scores.json").read_text())
    assert best["step"] == min(sums, key=sums.get)
    assert best["threshold"] == choose_threshold({float(k): v for k, v in best["per_threshold"].items()}, "cd+mhd")
    with pytest.raises(ConfigError, match="validation.criterion"):
        DecoderTrainer(CONFIG, progress=False, overrides=dict(over, validation={"criterion": "mhd"}))
    # a resume may not change the criterion: the kept best score is in the old one's units
    by_cd = dict(over, validation=dict(over["validation"], criterion="cd"))
    with pytest.raises(ConfigError, match="kept by 'cd\\+mhd'"):
        train_decoder(CONFIG, resume=True, progress=False, overrides=by_cd)
