"""radarsfd finetune: a model directory the product loads, calibrated on the held-out part, its card's
figures reproducible; SIGTERM checkpoints and the same command resumes to the same weights; bad input
is named."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from radarsfd_core.defaults import default_model_dir
from radarsfd_core.errors import ConfigError, DatasetError
from radarsfd_core.hashing import file_sha256
from radarsfd_core.io.datasets.bag_pairs import HELDOUT_DIR

FROZEN_PARTS = ("vae", "radar_encoder", "decoder", "scheduler")
WEIGHTS = "diffusion_pytorch_model.safetensors"


def test_tuned_model_is_a_calibrated_exported_model_of_the_base_parts(finetuned_model, user_pairs, finetune_test_steps):
    from radarsfd_core.eval.evaluate import evaluate_pair_files, model_method
    from radarsfd_core.frame_processing import FrameProcessor
    from radarsfd_core.model.backends.graphs import verify_graphs

    out, report = finetuned_model.model_dir, finetuned_model.report
    base = default_model_dir()
    verify_graphs(out)  # exported after calibration, hashes match the files
    for part in FROZEN_PARTS:  # the frozen parts are the base model's, byte for byte
        for f in (base / part).iterdir():
            assert file_sha256(out / part / f.name) == file_sha256(f), (part, f.name)
    assert file_sha256(out / "unet" / WEIGHTS) != file_sha256(base / "unet" / WEIGHTS)  # the U-Net was trained
    cfg = json.loads((out / "pipeline_config.json").read_text())
    sweep = cfg["info"]["threshold_sweep"]
    assert sweep["pairs"] == HELDOUT_DIR and sweep["criterion"] == "cd+mhd"  # chosen on the held-out part
    assert cfg["point_thresholds"] == {} and set(cfg["confidence_maps"]) <= {"1x1"}  # no calibration of the base's
    assert (cfg["num_inference_steps"], cfg["ensemble_size"]) == (1, 1)
    assert report["training"]["steps"] == finetune_test_steps
    # the report's held-out figures are what an evaluation of the directory gives, and the card shows them
    again = evaluate_pair_files(user_pairs / HELDOUT_DIR, {"after": model_method(FrameProcessor(out, backend="onnxruntime"))},
                                every=report["heldout"]["every"], progress=False)
    for key, value in again.summary["after"].items():
        assert report["heldout"]["methods"]["after"][key] == pytest.approx(value, abs=1e-6), key
    card = (out / "README.md").read_text()
    for method in ("after", "before", "radar_input", "cfar"):
        assert f"{report['heldout']['methods'][method]['cd_mean']:.3f}" in card, method
    assert json.loads((out / "finetune.json").read_text()) == report


def test_sigterm_checkpoints_and_the_same_command_resumes_to_the_same_weights(finetuned_model, user_pairs,
                                                                                finetune_test_recipe, finetune_test_steps,
                                                                                tmp_path):
    out = tmp_path / "tuned"
    cmd = [sys.executable, "-m", "radarsfd_core.cli", "finetune", "--pairs", str(user_pairs), "--out", str(out),
           "--recipe", str(finetune_test_recipe), "--max-steps", str(finetune_test_steps), "--threads", "1",
           "--no-progress"]
    env = dict(os.environ, OMP_NUM_THREADS="1")
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)
    latest = out.with_name("tuned.work") / "checkpoints" / "latest"
    deadline = time.monotonic() + 240
    while not latest.is_file() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    assert latest.is_file(), "no checkpoint was written"
    proc.send_signal(signal.SIGTERM)
    log, _ = proc.communicate(timeout=120)
    assert proc.returncode == 0, log[-3000:]
    assert "run the same command again to resume" in log, log[-3000:]
    assert not out.exists()  # nothing that looks finished
    resumed = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=600)
    assert resumed.returncode == 0, resumed.stdout[-3000:] + resumed.stderr[-3000:]
    report = json.loads((out / "finetune.json").read_text())
    assert report["training"]["resumed_from"] and report["training"]["steps"] == finetune_test_steps
    # seeded and step-wise deterministic: interrupted + resumed = straight through
    assert report["training"]["weights_sha256"] == finetuned_model.report["training"]["weights_sha256"]


def test_bad_inputs_are_named(user_pairs, finetune_test_recipe, tmp_path):
    from radarsfd_core.training.finetune import finetune

    with pytest.raises(DatasetError, match="no pairs.json; make the folder with radarsfd pairs-from-bag"):
        finetune(tmp_path, tmp_path / "m", recipe=finetune_test_recipe, progress=False)
    (tmp_path / "exists").mkdir()
    with pytest.raises(ConfigError, match="exists; choose a new model directory"):
        finetune(user_pairs, tmp_path / "exists", recipe=finetune_test_recipe, progress=False)
    with pytest.raises(ConfigError, match="--minutes"):
        finetune(user_pairs, tmp_path / "m", minutes=0, recipe=finetune_test_recipe, progress=False)
