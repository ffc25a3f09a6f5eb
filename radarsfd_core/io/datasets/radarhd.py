"""Reader for a RadarHD clone's ``dataset_5`` (and its published predictions).

Layout (the public RadarHD repository's own)::

    ROOT/dataset_5/{train,test}/radar/R_<traj>_<idx>.png   uint8 256 x 64 polar radar BEV
    ROOT/dataset_5/{train,test}/lidar/L_<traj>_<idx>.png   uint8 256 x 512 polar lidar BEV
    ROOT/logs/13_1_20220320-034822/test_imgs/120_<traj>_<idx>_pred.png   RadarHD predictions

Validation data is always whole held-out *training* trajectories: frames of one trajectory
are 50 ms apart and nearly identical, so a random frame split would leak.
"""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import Iterable, Literal, NamedTuple, Sequence

import numpy as np
from PIL import Image, UnidentifiedImageError

from radarsfd_core.errors import DatasetError

__all__ = [
    "RADARHD_PREDICTION_DIR",
    "RadarHDPair",
    "default_radarhd_root",
    "list_pairs",
    "load_png",
    "radarhd_prediction_path",
    "train_val_trajectories",
]

Split = Literal["train", "test"]
#: where RadarHD's published epoch-120 predictions live inside a clone
RADARHD_PREDICTION_DIR = Path("logs/13_1_20220320-034822/test_imgs")
_RADAR_NAME = re.compile(r"^R_(\d+)_(\d+)\.png$")


class RadarHDPair(NamedTuple):
    """One radar / lidar image pair of a trajectory."""

    traj: int
    index: int
    radar_path: Path
    lidar_path: Path


def default_radarhd_root() -> Path:
    """``$RADARSFD_RADARHD``, else ``../shared/radarhd`` next to the repository."""
    env = os.environ.get("RADARSFD_RADARHD")
    if env:
        return Path(env)
    return Path(__file__).resolve().parents[3].parent / "shared" / "radarhd"


def list_pairs(
    root: str | Path,
    split: Split = "train",
    trajs: Iterable[int] | None = None,
    every: int = 1,
) -> list[RadarHDPair]:
    """All pairs of ``split`` sorted by (trajectory, index), optionally filtered.

    ``every`` keeps frame indices divisible by it (the protocol's "every 5th frame").
    A radar image without its lidar partner is an error, not a silent skip.
    """
    if split not in ("train", "test"):
        raise DatasetError(f"split: expected 'train' or 'test', got {split!r}")
    if every < 1:
        raise DatasetError(f"every: expected >= 1, got {every}")
    base = Path(root) / "dataset_5" / split
    radar_dir, lidar_dir = base / "radar", base / "lidar"
    for d in (radar_dir, lidar_dir):
        if not d.is_dir():
            raise DatasetError(f"RadarHD root {root}: missing directory {d}")
    wanted = None if trajs is None else {int(t) for t in trajs}
    pairs = []
    for name in os.listdir(radar_dir):
        m = _RADAR_NAME.match(name)
        if not m:
            continue
        traj, idx = int(m.group(1)), int(m.group(2))
        if (wanted is not None and traj not in wanted) or idx % every:
            continue
        lidar = lidar_dir / f"L_{traj}_{idx}.png"
        if not lidar.is_file():
            raise DatasetError(f"{radar_dir / name}: no lidar partner {lidar}")
        pairs.append(RadarHDPair(traj, idx, radar_dir / name, lidar))
    if wanted is not None:
        missing = wanted - {p.traj for p in pairs}
        if missing:
            raise DatasetError(f"trajs: {sorted(missing)} not found in {base}")
    pairs.sort(key=lambda p: (p.traj, p.index))
    return pairs


def train_val_trajectories(
    root: str | Path, val_fraction: float = 0.15, seed: int = 0
) -> tuple[list[int], list[int]]:
    """Split the *training* trajectories into train / validation, whole trajectories, seeded."""
    if not 0.0 < val_fraction < 1.0:
        raise DatasetError(f"val_fraction: expected in (0, 1), got {val_fraction}")
    trajs = sorted({p.traj for p in list_pairs(root, "train")})
    n_val = max(1, round(val_fraction * len(trajs)))
    rng = np.random.default_rng(seed)
    val = sorted(int(t) for t in rng.choice(trajs, size=n_val, replace=False))
    return [t for t in trajs if t not in val], val


def radarhd_prediction_path(root: str | Path, traj: int, index: int) -> Path:
    """Path of RadarHD's published prediction for one test frame (may not exist)."""
    return Path(root) / RADARHD_PREDICTION_DIR / f"120_{traj}_{index}_pred.png"


def load_png(path: str | Path, shape: Sequence[int] | None = None) -> np.ndarray:
    """Read an 8-bit grayscale PNG as uint8; a corrupt file or wrong shape is a DatasetError."""
    try:
        with Image.open(path) as im:
            if im.mode not in ("L", "P", "I;16", "RGB", "RGBA"):
                raise DatasetError(f"{path}: unsupported PNG mode {im.mode}")
            arr = np.asarray(im.convert("L") if im.mode != "L" else im, dtype=np.uint8)
    except (OSError, UnidentifiedImageError) as err:
        raise DatasetError(f"{path}: cannot read image ({err})") from None
    if shape is not None and tuple(arr.shape) != tuple(shape):
        raise DatasetError(f"{path}: expected shape {tuple(shape)}, got {arr.shape}")
    return arr
