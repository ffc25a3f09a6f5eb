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
