"""Distillation targets: the teacher's published masks replace the training lidar, never validation's."""

from __future__ import annotations

import json

import numpy as np
import pytest
import yaml

from radarsfd_core.cli import main
from radarsfd_core.errors import DatasetError
from radarsfd_core.frame_processing import FrameProcessor
from radarsfd_core.io.datasets.radarhd import load_png
from radarsfd_core.model.pipelines.testing import make_tiny_pipeline
from radarsfd_core.training.config import DENOISER_DEFAULTS, load_config
from radarsfd_core.training.data import make_sources


@pytest.fixture()
def setup(tmp_path, radarhd_root):
    teacher = tmp_path / "teacher"
    make_tiny_pipeline(0, point_threshold=0.4, info={"name": "tiny"}).save_pretrained(teacher)
    targets = tmp_path / "targets"
    config = tmp_path / "distill.yaml"
    config.write_text(yaml.safe_dump({"data": {"root": str(radarhd_root), "every": 50, "max_train_pairs": 3,
                                               "max_val_frames": 2, "teacher_targets": str(targets)}}))
    return teacher, targets, config


def _write(teacher, targets, config, *extra):
    return main(["distill-targets", "--teacher", str(teacher), "--config", str(config), "--out", str(targets),
                 "--samples", "2", "--backend", "torch", "--no-progress", *extra])


def test_training_pairs_read_the_teachers_masks_and_validation_keeps_lidar(setup):
    teacher, targets, config = setup
    data = load_config(str(config), DENOISER_DEFAULTS)["data"]
    with pytest.raises(DatasetError, match="has no teacher.json"):   # before the masks exist
        make_sources(data)
    assert _write(teacher, targets, config) == 0
    manifest = json.loads((targets / "teacher.json").read_text())
    assert manifest["samples"] == 2 and manifest["threshold"] == 0.4 and manifest["pairs"] == 3
    plain_train, plain_val = make_sources(dict(data, teacher_targets=None))
    train, val = make_sources(data)
    proc = FrameProcessor(teacher, samples=2, backend="torch")
    for i in range(len(train)):
        radar, target = train.load(i)
        assert np.array_equal(radar, plain_train.load(i)[0])
        assert np.array_equal(target, proc.densify_bev(radar).polar_uint8)   # what the teacher publishes
    assert train.key != plain_train.key                                      # a lidar latent cache never serves it
    assert val.refs == plain_val.refs                                        # validation: the real lidar
    assert np.array_equal(val.load(0)[1], load_png(plain_val.refs[0].lidar))


def test_incomplete_or_foreign_targets_are_refused(setup):
    teacher, targets, config = setup
    assert _write(teacher, targets, config) == 0
    data = load_config(str(config), DENOISER_DEFAULTS)["data"]
    name = make_sources(dict(data, teacher_targets=None))[0].refs[1].name
    (targets / f"{name}.png").unlink()
    with pytest.raises(DatasetError, match="1 of 3 masks missing"):
        make_sources(data)
    assert _write(teacher, targets, config) == 0                             # resumes: writes the missing one
    make_sources(data)
    with pytest.raises(DatasetError, match="written for other training pairs"):
        make_sources(dict(data, max_train_pairs=2))
    # the same folder for another setting is refused rather than mixed
    assert _write(teacher, targets, config, "--samples", "3") == 2


def test_only_masks_are_written_and_a_folder_of_soft_targets_is_refused(setup):
    """The teacher's masks are the one kind of target: a folder an earlier version wrote with the
    teacher's soft mean BEV (manifest ``target: mean_bev``) is read by no training run and written
    into by no mask run, and ``--target`` is not an option."""
    teacher, targets, config = setup
    assert _write(teacher, targets, config) == 0
    manifest_path = targets / "teacher.json"
    manifest = json.loads(manifest_path.read_text())
    assert "target" not in manifest                                          # the manifest (cache digest) of a mask folder
    manifest_path.write_text(json.dumps(dict(manifest, target="mean_bev")))
    data = load_config(str(config), DENOISER_DEFAULTS)["data"]
    with pytest.raises(DatasetError, match="'mean_bev' targets, not the teacher's masks"):
        make_sources(data)
    assert _write(teacher, targets, config) == 2                             # not mixed with masks
    with pytest.raises(SystemExit):
        _write(teacher, targets.parent / "other", config, "--target", "mean_bev")


def test_a_settings_ramp_makes_the_masks_and_is_recorded(setup, tmp_path):
    """A teacher setting with its own ramp (point_thresholds_far) writes the masks that ramp publishes,
    the manifest records its far end, and a folder of the constant's masks is refused for it."""
    from dataclasses import replace

    from radarsfd_core.model.pipelines.radarsfd_pipeline import load_pipeline_config, write_pipeline_config

    teacher, targets, config = setup
    assert _write(teacher, targets, config) == 0                             # the constant 0.4's masks
    cfg = load_pipeline_config(teacher)
    write_pipeline_config(teacher, replace(cfg, point_thresholds={"1x2": 0.05}, point_thresholds_far={"1x2": 0.6}))
    assert _write(teacher, targets, config) == 2                             # not mixed with the constant's
    ramp_targets = tmp_path / "ramp_targets"
    assert _write(teacher, ramp_targets, config) == 0
    manifest = json.loads((ramp_targets / "teacher.json").read_text())
    assert (manifest["threshold"], manifest["threshold_far"]) == (0.05, 0.6)
    data = load_config(str(config), DENOISER_DEFAULTS)["data"]
    train, _ = make_sources(dict(data, teacher_targets=str(ramp_targets)))
    proc = FrameProcessor(teacher, samples=2, backend="torch")
    assert (proc.settings.point_threshold, proc.settings.point_threshold_far) == (0.05, 0.6)
    constant = FrameProcessor(teacher, samples=2, backend="torch", point_threshold=0.05)
    differs = False
    for i in range(len(train)):
        radar, target = train.load(i)
        assert np.array_equal(target, proc.densify_bev(radar).polar_uint8)  # the ramp's mask
        differs |= not np.array_equal(target, constant.densify_bev(radar).polar_uint8)
    assert differs, "the ramp must change some mask for this test to mean anything"
