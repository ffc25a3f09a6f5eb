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
    """Overrides of config/train_debug.yaml: npz data, every frame, fp32 (bf16 is emulated on this CPU)."""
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
