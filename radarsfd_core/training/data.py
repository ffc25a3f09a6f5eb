"""Pair sources and torch datasets for training.

A *pair source* is an indexable list of (radar uint8 (256,64), lidar uint8 (256,512)) pairs with a
stable ``key`` (names every pair; the latent cache hashes it). Two sources:

- RadarHD ``dataset_5`` train split via :mod:`radarsfd_core.io.datasets.radarhd`; validation is whole
  held-out *training* trajectories (``train_val_trajectories``), never the test split;
- a folder of ``*.npz`` pair files (:mod:`radarsfd_core.io.datasets.pair_files`: simulator or
  bag-derived pairs); validation holds out whole files.

``data.sim_pairs`` adds simulated pair files (``radarsfd sim-pairs``) to the *training* pairs of
either source, as ``data.sim_fraction`` of them; validation stays real.
"""

from __future__ import annotations

import hashlib
import math
from pathlib import Path
from typing import Any, NamedTuple, Sequence

import numpy as np
import torch
from torch.utils.data import Dataset

from radarsfd_core.errors import ConfigError, DatasetError
from radarsfd_core.io.datasets.pair_files import LIDAR_SHAPE, RADAR_SHAPE, count_pairs, list_pair_files, read_pair_file

__all__ = ["BevDataset", "LatentPairDataset", "PairSource", "lidar_to_target", "make_sources", "with_mirrors",
           "with_radarhd_pairs", "with_sim_pairs", "with_teacher_targets"]


class PairRef(NamedTuple):
    """Where one pair lives: RadarHD PNGs (radar_path, lidar_path) or a pair file (file, file, index)."""

    name: str
    radar: str
    lidar: str
    index: int
    mirror: bool = False  # left-right mirror: the polar BEV's azimuth axis flipped, radar and lidar together


class PairSource:
    """An indexable list of radar / lidar uint8 pairs."""

    def __init__(self, refs: Sequence[PairRef], kind: str):
        self.refs = list(refs)
        self.kind = kind
        self._npz_cache: dict[str, Any] = {}

    def __len__(self) -> int:
        return len(self.refs)

    @property
    def key(self) -> str:
        """sha256 (first 16 hex) of every pair's name, in order."""
        h = hashlib.sha256(self.kind.encode())
        for r in self.refs:
            h.update(r.name.encode() + b"\0")
        return h.hexdigest()[:16]

    def names(self) -> list[str]:
        return [r.name for r in self.refs]

    def load(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """(radar uint8 (256,64), lidar uint8 (256,512)) of pair ``i`` (mirrored when its ref says so)."""
        radar, lidar = self._load_unmirrored(self.refs[i])
        if self.refs[i].mirror:
            return np.ascontiguousarray(radar[:, ::-1]), np.ascontiguousarray(lidar[:, ::-1])
        return radar, lidar

    def _load_unmirrored(self, ref: PairRef) -> tuple[np.ndarray, np.ndarray]:
        if not ref.radar.endswith(".npz"):
            from radarsfd_core.io.datasets.radarhd import load_png

            return load_png(ref.radar, RADAR_SHAPE), load_png(ref.lidar, LIDAR_SHAPE)
        data = self._npz_cache.get(ref.radar)
        if data is None:
            data = read_pair_file(ref.radar)
            self._npz_cache = {ref.radar: data}  # keep one file open
        radar, lidar = data[0][ref.index], data[1][ref.index]
        return _check(radar, RADAR_SHAPE, ref.radar), _check(lidar, LIDAR_SHAPE, ref.radar)

    def subset(self, idx: Sequence[int]) -> "PairSource":
        return PairSource([self.refs[i] for i in idx], self.kind)


def _check(a: np.ndarray, shape: tuple[int, int], where: str) -> np.ndarray:
    if a.shape != shape or a.dtype != np.uint8:
        raise DatasetError(f"{where}: expected uint8 {shape}, got {a.dtype} {a.shape}")
    return a


def _evenly(n: int, cap: int | None) -> list[int]:
    if cap is None or cap >= n:
        return list(range(n))
    return sorted({int(round(x)) for x in np.linspace(0, n - 1, int(cap))})


def _npz_refs(folder: Path, what: str = "data.npz_dir", prefix: str = "") -> dict[str, list[PairRef]]:
    """Pair refs of every pair file in ``folder``, per file name (names gain ``prefix``)."""
    out: dict[str, list[PairRef]] = {}
    for f in list_pair_files(folder, what):
        out[f.name] = [PairRef(f"{prefix}{f.name}:{i}", str(f), str(f), i) for i in range(count_pairs(f))]
    return out


def make_sources(data_cfg: dict[str, Any]) -> tuple[PairSource, PairSource]:
    """(train, validation) pair sources from a config's ``data`` section."""
    source = data_cfg["source"]
    every, val_every = int(data_cfg["every"]), int(data_cfg["val_every"])
    if source == "radarhd":
        from radarsfd_core.io.datasets import radarhd

        root = Path(data_cfg["root"]) if data_cfg.get("root") else radarhd.default_radarhd_root()
        train_t, val_t = radarhd.train_val_trajectories(root, data_cfg["val_fraction"], data_cfg["split_seed"])
        tr = radarhd.list_pairs(root, "train", trajs=train_t, every=every)
        va = radarhd.list_pairs(root, "train", trajs=val_t, every=val_every)
        to_ref = lambda p: PairRef(f"{p.traj}_{p.index}", str(p.radar_path), str(p.lidar_path), p.index)  # noqa: E731
        train, val = PairSource([to_ref(p) for p in tr], "radarhd"), PairSource([to_ref(p) for p in va], "radarhd")
    elif source == "npz":
        if not data_cfg.get("npz_dir"):
            raise ConfigError("data.npz_dir: required when data.source is 'npz'")
        per_file = _npz_refs(Path(data_cfg["npz_dir"]))
        names = sorted(per_file)
        if data_cfg.get("val_npz_dir"):  # a held-out part of its own (radarsfd pairs-from-bag's heldout/)
            held = _npz_refs(Path(data_cfg["val_npz_dir"]), "data.val_npz_dir", prefix="heldout/")
            tr = [r for n in names for r in per_file[n] if r.index % every == 0]
            va = [r for n in sorted(held) for r in held[n] if r.index % val_every == 0]
        else:
            rng = np.random.default_rng(int(data_cfg["split_seed"]))
            n_val = max(1, math.ceil(data_cfg["val_fraction"] * len(names))) if len(names) > 1 else 0
            val_names = set(rng.choice(names, size=n_val, replace=False).tolist()) if n_val else set()
            tr = [r for n in names if n not in val_names for r in per_file[n] if r.index % every == 0]
            va = [r for n in names if n in val_names for r in per_file[n] if r.index % val_every == 0]
            if not va:  # a single file: hold out its last 15 %
                cut = int(len(tr) * (1 - data_cfg["val_fraction"]))
                tr, va = tr[:cut], tr[cut:]
        train, val = PairSource(tr, "npz"), PairSource(va, "npz")
    else:
        raise ConfigError(f"data.source: expected 'radarhd' or 'npz', got {source!r}")
    train = train.subset(_evenly(len(train), data_cfg.get("max_train_pairs")))
    val = val.subset(_evenly(len(val), data_cfg.get("max_val_frames")))
    if data_cfg.get("radarhd_share"):
        if source != "npz":
            raise ConfigError("data.radarhd_share: mixes RadarHD pairs into data.source 'npz' only")
        train = with_radarhd_pairs(train, data_cfg.get("root"), data_cfg["radarhd_share"], data_cfg["split_seed"])
    if data_cfg.get("teacher_targets"):
        train = with_teacher_targets(train, Path(data_cfg["teacher_targets"]))
    if data_cfg.get("sim_pairs"):
        train = with_sim_pairs(train, Path(data_cfg["sim_pairs"]), data_cfg.get("sim_fraction", 0.2))
    if data_cfg.get("mirror"):
        train = with_mirrors(train)
    if len(train) == 0 or len(val) == 0:
        raise DatasetError(f"data: empty split (train {len(train)}, validation {len(val)} pairs)")
    return train, val


def with_teacher_targets(source: PairSource, folder: Path) -> PairSource:
    """``source`` with each pair's lidar replaced by the teacher's mask in ``folder``
    (:mod:`radarsfd_core.training.distill_targets`); the names gain the teacher's digest, so a latent
    cache of the real lidar is never reused for them."""
    from radarsfd_core.training.distill_targets import TEACHER_MANIFEST, check_teacher_targets

    if source.kind != "radarhd":
        raise ConfigError("data.teacher_targets: supported for data.source 'radarhd' only")
    check_teacher_targets(folder, source)
    digest = hashlib.sha256((folder / TEACHER_MANIFEST).read_bytes()).hexdigest()[:12]
    refs = [ref._replace(name=f"{ref.name}@teacher-{digest}", lidar=str(folder / f"{ref.name}.png"))
            for ref in source.refs]
    return PairSource(refs, source.kind)


def with_sim_pairs(source: PairSource, folder: Path, fraction: float) -> PairSource:
    """``source`` plus simulated pairs from ``folder`` making up ``fraction`` of the result, spread
    evenly over the folder's files (so every recording contributes). Names gain ``sim/``, so the
    latent cache and the pair key tell a mixed source from the real one."""
    if isinstance(fraction, bool) or not isinstance(fraction, (int, float)) or not 0 < fraction < 1:
        raise ConfigError(f"data.sim_fraction: expected a number strictly between 0 and 1, got {fraction!r}")
    sim = [ref for refs in _npz_refs(folder, "data.sim_pairs", prefix="sim/").values() for ref in refs]
    wanted = int(round(len(source) * fraction / (1.0 - fraction)))
    if wanted > len(sim):
        raise DatasetError(f"data.sim_pairs: sim_fraction {fraction} of {len(source)} real pairs needs {wanted} "
                           f"simulated pairs, {folder} has {len(sim)}; write more with radarsfd sim-pairs")
    picked = [sim[i] for i in _evenly(len(sim), wanted)]
    return PairSource(source.refs + picked, f"{source.kind}+sim")


def with_radarhd_pairs(source: PairSource, root: str | Path | None, share: float, split_seed: int = 0) -> PairSource:
    """``source`` plus RadarHD training pairs making up ``share`` of the result, evenly spaced over
    RadarHD's training trajectories (never its validation or test ones): a fine-tune on a user's
    recording keeps seeing the data the model was made on, so it does not forget it. Names gain
    ``radarhd/``."""
    from radarsfd_core.io.datasets import radarhd

    if isinstance(share, bool) or not isinstance(share, (int, float)) or not 0 < share < 1:
        raise ConfigError(f"data.radarhd_share: expected a number strictly between 0 and 1, got {share!r}")
    root = Path(root) if root else radarhd.default_radarhd_root()
    train_trajs, _ = radarhd.train_val_trajectories(root, seed=split_seed)
    pairs = radarhd.list_pairs(root, "train", trajs=train_trajs)
    wanted = int(round(len(source) * share / (1.0 - share)))
    if wanted > len(pairs):
        raise DatasetError(f"data.radarhd_share: {share} of {len(source)} pairs needs {wanted} RadarHD pairs, "
                           f"{root} has {len(pairs)}")
    picked = [pairs[i] for i in _evenly(len(pairs), wanted)]
    refs = [PairRef(f"radarhd/{p.traj}_{p.index}", str(p.radar_path), str(p.lidar_path), p.index) for p in picked]
    return PairSource(source.refs + refs, f"{source.kind}+radarhd")


def with_mirrors(source: PairSource) -> PairSource:
    """``source`` followed by the left-right mirror of every pair (azimuth is symmetric about 0 deg in
    both RadarHD grids, so flipping the column axis is an exact mirror of the scene)."""
    mirrored = [ref._replace(name=ref.name + "~mirror", mirror=True) for ref in source.refs]
    return PairSource(source.refs + mirrored, source.kind)


def lidar_to_target(lidar: np.ndarray, mode: str) -> np.ndarray:
    """uint8 lidar BEV -> float32 training target 0..1 (``binary``: pixel > 0; ``intensity``: /255)."""
    if mode == "binary":
        return (lidar > 0).astype(np.float32)
    if mode == "intensity":
        return lidar.astype(np.float32) / 255.0
    raise ConfigError(f"data.lidar_target: expected 'binary' or 'intensity', got {mode!r}")


class BevDataset(Dataset):
    """Pairs as float tensors: radar ``[1,256,64]`` (0..1), lidar target ``[1,256,512]``, lidar uint8."""

    def __init__(self, source: PairSource, lidar_target: str = "binary"):
        self.source = source
        self.lidar_target = lidar_target

    def __len__(self) -> int:
        return len(self.source)

    def __getitem__(self, i: int) -> dict[str, torch.Tensor]:
        radar, lidar = self.source.load(i)
        return {
            "index": torch.tensor(i),
            "radar": torch.from_numpy(radar.astype(np.float32) / 255.0)[None],
            "lidar": torch.from_numpy(lidar_to_target(lidar, self.lidar_target))[None],
        }


class LatentPairDataset(Dataset):
    """Cached latents (+ the lidar target image for the pixel loss, + radar BEV for cross_attn)."""

    def __init__(self, source: PairSource, radar_z: np.ndarray, lidar_z: np.ndarray, lidar_target: str,
                 need_images: bool = True):
        if len(radar_z) != len(source) or len(lidar_z) != len(source):
            raise DatasetError(f"latent cache: {len(lidar_z)} latents for {len(source)} pairs")
        self.source, self.radar_z, self.lidar_z = source, radar_z, lidar_z
        self.lidar_target, self.need_images = lidar_target, need_images

    def __len__(self) -> int:
        return len(self.source)

    def __getitem__(self, i: int) -> dict[str, torch.Tensor]:
        item = {
            "index": torch.tensor(i),
            "radar_z": torch.from_numpy(np.asarray(self.radar_z[i], dtype=np.float32)),
            "lidar_z": torch.from_numpy(np.asarray(self.lidar_z[i], dtype=np.float32)),
        }
        if self.need_images:
            radar, lidar = self.source.load(i)
            item["radar"] = torch.from_numpy(radar.astype(np.float32) / 255.0)[None]
            item["lidar"] = torch.from_numpy(lidar_to_target(lidar, self.lidar_target))[None]
        return item
