"""RadarHD dataset_5 reader: pairing, filters, validation split, broken files."""

import numpy as np
import pytest
from PIL import Image

from radarsfd_core.io.datasets.radarhd import list_pairs, load_png, train_val_trajectories
from radarsfd_core.errors import DatasetError


def _fake_root(tmp_path, trajs=(1, 2, 3, 4, 5, 6, 7), n=12):
    for split in ("train", "test"):
        for kind in ("radar", "lidar"):
            (tmp_path / "dataset_5" / split / kind).mkdir(parents=True)
    for t in trajs:
        for i in range(n):
            Image.fromarray(np.full((256, 64), i, np.uint8)).save(tmp_path / f"dataset_5/train/radar/R_{t}_{i}.png")
            Image.fromarray(np.zeros((256, 512), np.uint8)).save(tmp_path / f"dataset_5/train/lidar/L_{t}_{i}.png")
    return tmp_path


def test_pairs_sorted_filtered_and_every(tmp_path):
    root = _fake_root(tmp_path)
    pairs = list_pairs(root, "train", trajs=[2, 5], every=5)
    assert [(p.traj, p.index) for p in pairs] == [(2, 0), (2, 5), (2, 10), (5, 0), (5, 5), (5, 10)]
    assert load_png(pairs[1].radar_path, (256, 64))[0, 0] == 5


def test_validation_split_is_whole_trajectories_and_seeded(tmp_path):
    root = _fake_root(tmp_path)
    train, val = train_val_trajectories(root, 0.3, seed=1)
    assert set(train).isdisjoint(val) and sorted(train + val) == [1, 2, 3, 4, 5, 6, 7]
    assert len(val) == 2
    assert train_val_trajectories(root, 0.3, seed=1) == (train, val)


def test_errors_name_the_problem(tmp_path):
    with pytest.raises(DatasetError, match="missing directory"):
        list_pairs(tmp_path, "train")
    root = _fake_root(tmp_path)
    with pytest.raises(DatasetError, match="split"):
        list_pairs(root, "val")
    with pytest.raises(DatasetError, match=r"\[99\] not found"):
        list_pairs(root, "train", trajs=[99])
    (root / "dataset_5/train/lidar/L_3_4.png").unlink()
    with pytest.raises(DatasetError, match="no lidar partner"):
        list_pairs(root, "train", trajs=[3])
    bad = root / "dataset_5/train/radar/R_1_0.png"
    bad.write_bytes(b"\x89PNG\r\n\x1a\n truncated")
    with pytest.raises(DatasetError, match="cannot read image"):
        load_png(bad)
    with pytest.raises(DatasetError, match="expected shape"):
        load_png(root / "dataset_5/train/radar/R_2_0.png", (256, 512))


def test_real_dataset_counts(radarhd_root):
    pairs = list_pairs(radarhd_root, "train")
    assert len(pairs) == 22781
    assert len({p.traj for p in pairs}) == 25
    train, val = train_val_trajectories(radarhd_root)
    assert len(val) == 4 and not set(val) & {117, 132, 227}
