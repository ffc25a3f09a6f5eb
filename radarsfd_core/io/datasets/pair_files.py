"""Pair files: radar BEV / lidar label image pairs stored as ``.npz``, outside the RadarHD layout.

One file holds ``radar`` uint8 ``(N, 256, 64)`` and ``lidar`` uint8 ``(N, 256, 512)`` (or single
2-D images), the same images RadarHD writes as ``R_*.png`` / ``L_*.png``: simulated recordings
(:mod:`radarsfd_core.sim.pairs`) and bag-derived pairs (:mod:`radarsfd_core.io.datasets.bag_pairs`)
use it, for training (``data.source: npz``, ``data.sim_pairs``) and for ``radarsfd evaluate --pairs``.
Optionally ``stamps_ns`` int64 ``(N,)``: each pair's radar stamp (bag-derived pairs carry it, so a
pair can be traced back to its moment in the recording); files without it read the same.
Arrays are read with ``allow_pickle=False``, so a file can hold nothing but arrays.
"""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

import numpy as np

from radarsfd_core.errors import DatasetError
from radarsfd_core.radar.geometry import LIDAR_AZ_BINS, N_RANGE, RADAR_AZ_BINS

__all__ = ["LIDAR_SHAPE", "RADAR_SHAPE", "PairFrame", "count_pairs", "list_pair_files", "list_pair_frames",
           "read_pair_file", "read_pair_stamps", "write_pair_file"]

RADAR_SHAPE = (N_RANGE, RADAR_AZ_BINS)
LIDAR_SHAPE = (N_RANGE, LIDAR_AZ_BINS)


class PairFrame(NamedTuple):
    """One pair of a pair file: ``traj`` is the file's stem (it names the recording), ``index`` the pair."""

    traj: str
    index: int
    path: Path


def write_pair_file(path: str | Path, radar: np.ndarray, lidar: np.ndarray, stamps_ns: np.ndarray | None = None) -> Path:
    """Write ``radar`` (N, 256, 64) and ``lidar`` (N, 256, 512) uint8 stacks, checked, compressed;
    ``stamps_ns`` (N,) integer stamps are stored as int64 when given."""
    radar, lidar = np.asarray(radar), np.asarray(lidar)
    _check_stack(radar, RADAR_SHAPE, "radar", path)
    _check_stack(lidar, LIDAR_SHAPE, "lidar", path)
    if len(radar) != len(lidar):
        raise DatasetError(f"{path}: {len(radar)} radar images but {len(lidar)} lidar images")
    arrays = {"radar": radar, "lidar": lidar}
    if stamps_ns is not None:
        stamps = np.asarray(stamps_ns)
        if stamps.shape != (len(radar),) or (stamps.size and stamps.dtype.kind not in "iu"):
            raise DatasetError(f"{path}: stamps_ns must be {len(radar)} integers (one per pair), got {stamps.dtype} {stamps.shape}")
        arrays["stamps_ns"] = stamps.astype(np.int64)
    path = Path(path)
    np.savez_compressed(path, **arrays)
    return path


def read_pair_stamps(path: str | Path) -> np.ndarray | None:
    """The int64 ``stamps_ns`` of a pair file, or None when the file has none (simulated pairs, older files)."""
    try:
        with np.load(path, allow_pickle=False) as z:
            return z["stamps_ns"].astype(np.int64) if "stamps_ns" in z.files else None
    except (OSError, ValueError) as err:
        raise DatasetError(f"{path}: cannot read npz ({err})") from None


def read_pair_file(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """``(radar (N, 256, 64), lidar (N, 256, 512))`` uint8 of a pair file; a 2-D pair reads as N = 1."""
    try:
        with np.load(path, allow_pickle=False) as z:
            if "radar" not in z.files or "lidar" not in z.files:
                raise DatasetError(f"{path}: needs arrays 'radar' and 'lidar', has {sorted(z.files)}")
            radar, lidar = z["radar"], z["lidar"]
    except (OSError, ValueError) as err:
        raise DatasetError(f"{path}: cannot read npz ({err})") from None
    radar = radar[None] if radar.ndim == 2 else radar
    lidar = lidar[None] if lidar.ndim == 2 else lidar
    _check_stack(radar, RADAR_SHAPE, "radar", path)
    _check_stack(lidar, LIDAR_SHAPE, "lidar", path)
    if len(radar) != len(lidar):
        raise DatasetError(f"{path}: radar and lidar counts differ ({len(radar)} vs {len(lidar)})")
    return radar, lidar


def count_pairs(path: str | Path) -> int:
    """How many pairs a file holds; reads and checks the whole file (pair files are tens of kB)."""
    return len(read_pair_file(path)[0])


def list_pair_files(folder: str | Path, what: str = "pair folder") -> list[Path]:
    """The ``*.npz`` files of ``folder``, sorted; DatasetError naming ``what`` when there are none."""
    folder = Path(folder)
    if not folder.is_dir():
        raise DatasetError(f"{what}: {folder} is not a directory")
    files = sorted(folder.glob("*.npz"))
    if not files:
        raise DatasetError(f"{what}: no *.npz files in {folder}")
    return files


def list_pair_frames(folder: str | Path, every: int = 1) -> list[PairFrame]:
    """Every ``every``-th pair of every file of ``folder``, in file order."""
    if every < 1:
        raise DatasetError(f"every: expected an integer >= 1, got {every}")
    return [PairFrame(f.stem, i, f) for f in list_pair_files(folder) for i in range(count_pairs(f)) if i % every == 0]


def _check_stack(a: np.ndarray, shape: tuple[int, int], name: str, where: str | Path) -> None:
    if a.dtype != np.uint8 or a.ndim != 3 or a.shape[1:] != shape:
        raise DatasetError(f"{where}: {name} must be uint8 (N, {shape[0]}, {shape[1]}), got {a.dtype} {a.shape}")
