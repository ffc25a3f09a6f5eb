"""Simulated pairs in the training mix (data.sim_pairs): the share, the names, validation stays real."""

import numpy as np
import pytest

from radarsfd_core.errors import ConfigError, DatasetError
from radarsfd_core.training.config import DENOISER_DEFAULTS, deep_merge
from radarsfd_core.training.data import make_sources


def _data_cfg(real, sim=None, **over):
    cfg = deep_merge(DENOISER_DEFAULTS["data"], {"source": "npz", "npz_dir": str(real), "every": 1, "val_every": 1,
                                                 "max_val_frames": None})
    if sim is not None:
        cfg["sim_pairs"] = str(sim)
    cfg.update(over)
    return cfg


def test_sim_pairs_make_up_the_fraction_of_training_only(tmp_path, make_npz_pairs):
    real = make_npz_pairs(tmp_path / "real", n_files=6, n=4, seed=0)
    sim = make_npz_pairs(tmp_path / "sim", n_files=5, n=4, seed=1)
    train0, val0 = make_sources(_data_cfg(real))
    train, val = make_sources(_data_cfg(real, sim, sim_fraction=0.25))
    n_real = len(train0)
    sim_refs = [r for r in train.refs if r.name.startswith("sim/")]
    assert len(train) == n_real + len(sim_refs) and len(sim_refs) == round(n_real / 3)
    assert len({r.radar for r in sim_refs}) == 5  # spread over every simulated recording
    assert train.refs[:n_real] == train0.refs
    assert val.refs == val0.refs  # validation stays real
    assert train.key != train0.key  # the latent cache never mixes the two
    radar, lidar = train.load(len(train) - 1)
    ref = sim_refs[-1]
    stored = np.load(ref.radar)
    assert np.array_equal(radar, stored["radar"][ref.index]) and np.array_equal(lidar, stored["lidar"][ref.index])


def test_mirrors_cover_the_simulated_pairs(tmp_path, make_npz_pairs):
    real = make_npz_pairs(tmp_path / "real", n_files=6, n=4, seed=0)
    sim = make_npz_pairs(tmp_path / "sim", n_files=5, n=4, seed=1)
    train, _ = make_sources(_data_cfg(real, sim, sim_fraction=0.2, mirror=True))
    mirrored = [r for r in train.refs if r.mirror]
    assert any(r.name.startswith("sim/") for r in mirrored) and len(mirrored) * 2 == len(train)


@pytest.mark.parametrize("fraction", [0, 1, 1.5, -0.1, True, "0.2"])
def test_bad_fractions_are_config_errors(tmp_path, make_npz_pairs, fraction):
    real = make_npz_pairs(tmp_path / "real", n_files=3, n=4, seed=0)
    sim = make_npz_pairs(tmp_path / "sim", n_files=2, n=4, seed=1)
    with pytest.raises(ConfigError, match="data.sim_fraction"):
        make_sources(_data_cfg(real, sim, sim_fraction=fraction))


def test_too_few_simulated_pairs_and_missing_folder_are_named(tmp_path, make_npz_pairs):
    real = make_npz_pairs(tmp_path / "real", n_files=6, n=4, seed=0)
    sim = make_npz_pairs(tmp_path / "sim", n_files=1, n=2, seed=1)
    with pytest.raises(DatasetError, match="needs 20 simulated pairs.*has 2"):
        make_sources(_data_cfg(real, sim, sim_fraction=0.5))
    with pytest.raises(DatasetError, match="data.sim_pairs: .* is not a directory"):
        make_sources(_data_cfg(real, tmp_path / "nowhere"))
