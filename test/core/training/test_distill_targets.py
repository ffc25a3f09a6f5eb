"""Distillation targets: the teacher's published masks replace the training lidar, never validation's."""

from __future__ import annotations

import json

import numpy as np
import pytest
import yaml

from radarsfd_core.cli import main
from radarsfd_core.errors import ConfigError, DatasetError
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


def test_mean_bev_targets_hold_the_teachers_soft_output_and_need_intensity_targets(setup):
    teacher, targets, config = setup
    assert _write(teacher, targets, config, "--target", "mean_bev") == 0
    data = dict(load_config(str(config), DENOISER_DEFAULTS)["data"], lidar_target="intensity")
    assert json.loads((targets / "teacher.json").read_text())["target"] == "mean_bev"
    train, _ = make_sources(data)
    proc = FrameProcessor(teacher, samples=2, backend="torch")
    for i in range(len(train)):
        radar, target = train.load(i)
        bev = proc.densify_bev(radar).bev
        assert np.array_equal(target, np.round(np.clip(bev, 0, 1) * 255).astype(np.uint8))
    assert len(np.unique(target)) > 2                                        # graded, not a mask
    with pytest.raises(ConfigError, match="would binarise"):                 # pixel > 0 would make every faint pixel a point
        make_sources(dict(data, lidar_target="binary"))
    # a mask run into the soft folder (or the reverse) is refused rather than mixed
    assert _write(teacher, targets, config) == 2
    mask_only = targets.parent / "mask_targets"
    assert _write(teacher, mask_only, config) == 0
    assert "target" not in json.loads((mask_only / "teacher.json").read_text())   # digest as before soft targets
    assert _write(teacher, mask_only, config, "--target", "mean_bev") == 2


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
