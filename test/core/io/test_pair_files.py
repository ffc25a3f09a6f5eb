"""Pair files: the npz format shared by simulated pairs, training and `radarsfd evaluate --pairs`."""

import numpy as np
import pytest

from radarsfd_core.errors import DatasetError
from radarsfd_core.io.datasets.pair_files import list_pair_frames, read_pair_file, write_pair_file


def _stacks(n, seed=0):
    rng = np.random.default_rng(seed)
    return (rng.integers(0, 256, (n, 256, 64), dtype=np.uint8), rng.integers(0, 256, (n, 256, 512), dtype=np.uint8))


def test_round_trip_and_frame_listing(tmp_path):
    radar, lidar = _stacks(3)
    write_pair_file(tmp_path / "b.npz", radar, lidar)
    write_pair_file(tmp_path / "a.npz", radar[:2], lidar[:2])
    r, l = read_pair_file(tmp_path / "b.npz")
    assert np.array_equal(r, radar) and np.array_equal(l, lidar)
    frames = list_pair_frames(tmp_path)
    assert [(f.traj, f.index) for f in frames] == [("a", 0), ("a", 1), ("b", 0), ("b", 1), ("b", 2)]
    assert [(f.traj, f.index) for f in list_pair_frames(tmp_path, every=2)] == [("a", 0), ("b", 0), ("b", 2)]


def test_single_2d_pair_reads_as_one(tmp_path):
    radar, lidar = _stacks(1)
    np.savez(tmp_path / "one.npz", radar=radar[0], lidar=lidar[0])
    r, l = read_pair_file(tmp_path / "one.npz")
    assert r.shape == (1, 256, 64) and l.shape == (1, 256, 512)


@pytest.mark.parametrize("arrays, message", [
    (dict(radar=np.zeros((2, 256, 64), np.float32), lidar=np.zeros((2, 256, 512), np.uint8)), "radar must be uint8"),
    (dict(radar=np.zeros((2, 256, 64), np.uint8), lidar=np.zeros((2, 256, 256), np.uint8)), "lidar must be uint8"),
    (dict(radar=np.zeros((2, 256, 64), np.uint8), lidar=np.zeros((3, 256, 512), np.uint8)), "counts differ"),
    (dict(radar=np.zeros((2, 256, 64), np.uint8)), "needs arrays 'radar' and 'lidar'"),
    (dict(radar=np.array([{"x": 1}], dtype=object), lidar=np.zeros((1, 256, 512), np.uint8)), "cannot read npz"),
])
def test_bad_files_are_refused_naming_the_problem(tmp_path, arrays, message):
    np.savez(tmp_path / "bad.npz", **arrays)
    with pytest.raises(DatasetError, match=message):
        read_pair_file(tmp_path / "bad.npz")


def test_writer_refuses_mismatched_stacks_and_empty_folders(tmp_path):
    radar, lidar = _stacks(2)
    with pytest.raises(DatasetError, match="2 radar images but 1 lidar"):
        write_pair_file(tmp_path / "x.npz", radar, lidar[:1])
    with pytest.raises(DatasetError, match="no \\*.npz files"):
        list_pair_frames(tmp_path)
    with pytest.raises(DatasetError, match="not a directory"):
        list_pair_frames(tmp_path / "missing")
