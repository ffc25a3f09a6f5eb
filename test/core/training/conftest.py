"""Training test data: folders of small npz pairs, so the trainers run without ../shared."""

from __future__ import annotations

from pathlib import Path
from typing import Callable

import numpy as np
import pytest


def write_npz_pairs(folder: Path, n_files: int = 3, n: int = 4, seed: int = 0) -> Path:
    """``n_files`` npz files of ``n`` random radar (256,64) / sparse lidar (256,512) uint8 pairs."""
    rng = np.random.default_rng(seed)
    folder.mkdir(parents=True)
    for i in range(n_files):
        radar = rng.integers(0, 256, (n, 256, 64), dtype=np.uint8)
        lidar = np.where(rng.random((n, 256, 512)) > 0.99, 255, 0).astype(np.uint8)
        np.savez(folder / f"seq{i}.npz", radar=radar, lidar=lidar)
    return folder


@pytest.fixture
def make_npz_pairs() -> Callable[..., Path]:
    return write_npz_pairs


def npz_overrides(run_dir: Path, pairs: Path, **training) -> dict:
    """Overrides of recipes/debug.yaml: npz data, every frame, fp32 (bf16 is emulated on this CPU)."""
    return {"run_dir": str(run_dir),
            "data": {"source": "npz", "npz_dir": str(pairs), "every": 1, "val_every": 1, "max_val_frames": 2},
            "training": dict({"autocast": "none"}, **training)}


@pytest.fixture
def debug_overrides() -> Callable[..., dict]:
    return npz_overrides


def check_assembled_model(out: Path, component: str, best: dict) -> None:
    """What a model directory assembled from a distillation run must hold: verified graphs, the run's
    best threshold and validation figures, the distilled ``component`` in use, ONNX Runtime equal to torch."""
    import json

    from radarsfd_core.model.backends import load_backend
    from radarsfd_core.model.backends.graphs import verify_graphs

    verify_graphs(out)
    cfg = json.loads((out / "pipeline_config.json").read_text())
    assert cfg["point_threshold"] == best["threshold"]
    assert cfg["info"][component]["val"]["cd_mean"] == best["cd_mean"]
    radar = np.random.default_rng(0).integers(0, 256, (1, 256, 64), dtype=np.uint8)
    torch_backend = load_backend(out, "torch", precision="float32")
    assert getattr(torch_backend.pipeline, component) is not None  # the assembled directory runs the student
    ref = torch_backend(radar)
    got = load_backend(out, "onnxruntime")(radar)
    assert np.abs(ref.bev - got.bev).max() < 1e-4


@pytest.fixture
def check_assembled() -> Callable[[Path, str, dict], None]:
    return check_assembled_model


def save_tiny_teacher(folder: Path, *, decoder: bool = False, radar_encoder: bool = False, **pipeline) -> Path:
    """A tiny single-step teacher in ``folder/teacher``, optionally with the distilled decoder and radar
    encoder components the shipped default carries; ``pipeline``: further settings of its pipeline
    config (calibrations). Its BEV sits mid-range, so thresholds pick points and distillation targets vary."""
    import torch

    from radarsfd_core.model.models.pixel_shuffle_decoder import build_decoder
    from radarsfd_core.model.models.pixel_unshuffle_encoder import ENCODER_PRESETS, PixelUnshuffleEncoder
    from radarsfd_core.model.pipelines.radarsfd_pipeline import RadarSFDPipeline
    from radarsfd_core.model.pipelines.testing import make_tiny_pipeline

    pipe = make_tiny_pipeline(seed=2, prediction_type="sample", init_noise="zero", **pipeline)
    if not (decoder or radar_encoder):
        with torch.no_grad():
            pipe.vae.decoder.layers[-1].bias.fill_(0.5)
        return pipe.save_pretrained(folder / "teacher")
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(5)
        student_decoder = build_decoder("tiny")
        encoder = (PixelUnshuffleEncoder.from_tiny_encoder(pipe.vae, **ENCODER_PRESETS["tiny"])
                   if radar_encoder else None)
    with torch.no_grad():
        student_decoder.layers[-2].bias.fill_(0.3)
    pipe = RadarSFDPipeline(pipe.vae, pipe.unet, pipe.scheduler, pipe.config, decoder=student_decoder,
                            radar_encoder=encoder)
    return pipe.save_pretrained(folder / "teacher")


def distillation_overrides(tmp_path: Path, pairs: Path, teacher: Path, model: dict, batch_size: int = 2,
                           sections: dict | None = None, **training) -> dict:
    """Overrides a distillation config takes in tests: npz pairs, every frame, no mirror, 3 steps
    (validated and checkpointed at step 2), two thresholds; ``training`` on top of that, ``sections``
    as further top-level overrides (a cache folder)."""
    return {
        "run_dir": str(tmp_path / "run"),
        "teacher": {"path": str(teacher)},
        "data": {"source": "npz", "npz_dir": str(pairs), "every": 1, "val_every": 1, "max_val_frames": 2,
                 "mirror": False},
        "model": model,
        "training": dict(dict(batch_size=batch_size, max_steps=3, warmup_steps=1, val_every_steps=2,
                              checkpoint_every_steps=2, log_every=1, threads=1, max_minutes=None), **training),
        "validation": {"thresholds": [0.3, 0.5], "batch_size": 2},
        **(sections or {}),
    }


@pytest.fixture(scope="session")
def tiny_teacher() -> Callable[..., Path]:
    return save_tiny_teacher


@pytest.fixture(scope="session")
def distill_overrides() -> Callable[..., dict]:
    return distillation_overrides
