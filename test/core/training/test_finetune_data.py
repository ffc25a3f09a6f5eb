"""The fine-tune's data options: a held-out folder of its own (data.val_npz_dir) and a RadarHD share
(data.radarhd_share) mixed into the training pairs only."""

import pytest

from radarsfd_core.errors import ConfigError
from radarsfd_core.training.config import DENOISER_DEFAULTS, deep_merge
from radarsfd_core.training.data import make_sources


def _data_cfg(train, **over):
    cfg = deep_merge(DENOISER_DEFAULTS["data"], {"source": "npz", "npz_dir": str(train), "every": 1, "val_every": 1,
                                                 "max_val_frames": None})
    cfg.update(over)
    return cfg


def test_val_npz_dir_validates_on_its_folder_and_trains_on_all_of_npz_dir(tmp_path, make_npz_pairs):
    train_dir = make_npz_pairs(tmp_path / "train", n_files=3, n=4, seed=0)
    held_dir = make_npz_pairs(tmp_path / "heldout", n_files=2, n=3, seed=1)
    train, val = make_sources(_data_cfg(train_dir, val_npz_dir=str(held_dir)))
    assert len(train) == 12 and {r.radar for r in train.refs} == {str(p) for p in sorted(train_dir.glob("*.npz"))}
    assert len(val) == 6 and {r.radar for r in val.refs} == {str(p) for p in sorted(held_dir.glob("*.npz"))}
    assert all(r.name.startswith("heldout/") for r in val.refs)


def test_radarhd_share_adds_training_pairs_of_radarhd_training_trajectories_only(tmp_path, make_npz_pairs, radarhd_root):
    from radarsfd_core.io.datasets.radarhd import train_val_trajectories

    train_dir = make_npz_pairs(tmp_path / "train", n_files=6, n=10, seed=0)
    held_dir = make_npz_pairs(tmp_path / "heldout", n_files=1, n=3, seed=1)
    base, val0 = make_sources(_data_cfg(train_dir, val_npz_dir=str(held_dir)))
    train, val = make_sources(_data_cfg(train_dir, val_npz_dir=str(held_dir), radarhd_share=0.8,
                                        root=str(radarhd_root)))
    added = [r for r in train.refs if r.name.startswith("radarhd/")]
    assert train.refs[:len(base)] == base.refs and len(added) == 240  # 60 own pairs are 1/5 of the result
    assert val.refs == val0.refs  # validation stays the user's
    train_trajs, val_trajs = train_val_trajectories(radarhd_root)
    trajs = {int(r.name.split("/")[1].split("_")[0]) for r in added}
    assert trajs == set(train_trajs)  # spread over every training trajectory, none of validation
    assert train.key != base.key
    radar, lidar = train.load(len(train) - 1)
    assert radar.shape == (256, 64) and lidar.shape == (256, 512)


@pytest.mark.parametrize("share", [0, 1, -0.5, True])
def test_bad_radarhd_shares_are_config_errors(tmp_path, make_npz_pairs, share):
    train_dir = make_npz_pairs(tmp_path / "train", n_files=2, n=4, seed=0)
    if share == 0:  # zero means none, as null does
        assert len(make_sources(_data_cfg(train_dir, radarhd_share=share))[0]) > 0
        return
    with pytest.raises(ConfigError, match="data.radarhd_share"):
        make_sources(_data_cfg(train_dir, radarhd_share=share))
