"""Simulated pairs: reproducible per (family, seed), domain-randomised devices, the CLI's checks."""

import json

import numpy as np
import pytest

from radarsfd_core.cli import main
from radarsfd_core.commands.sim_pairs import parse_seed_range
from radarsfd_core.errors import SimulationError
from radarsfd_core.io.datasets.pair_files import read_pair_file
from radarsfd_core.sim.pairs import randomized_radar_params, simulate_pairs, write_sim_pairs
from radarsfd_core.sim.radar import RadarSimParams


def test_pairs_are_reproducible_and_look_like_radarhd_images():
    radar, lidar = simulate_pairs("corridor", 3, n_pairs=2, stride=10)
    again_radar, again_lidar = simulate_pairs("corridor", 3, n_pairs=2, stride=10)
    assert np.array_equal(radar, again_radar) and np.array_equal(lidar, again_lidar)
    assert radar.shape == (2, 256, 64) and lidar.shape == (2, 256, 512)
    assert radar.dtype == lidar.dtype == np.uint8
    # the corridor's walls are in view: both images hold returns, the lidar a thin set of cells
    assert all(np.count_nonzero(r) > 200 for r in radar)
    assert all(100 < np.count_nonzero(l) < 5000 for l in lidar)
    other, _ = simulate_pairs("corridor", 4, n_pairs=2, stride=10)
    assert not np.array_equal(other, radar)


def test_domain_randomisation_draws_a_device_per_recording():
    a, b = randomized_radar_params("corridor", 0), randomized_radar_params("corridor", 1)
    assert a == randomized_radar_params("corridor", 0)
    assert a.device_seed != b.device_seed and a.noise_std_counts != b.noise_std_counts
    base = RadarSimParams()
    for p in (a, b, randomized_radar_params("hall", 0)):
        assert 0.5 * base.noise_std_counts <= p.noise_std_counts <= 2 * base.noise_std_counts
        assert 10 <= p.channel_phase_std_deg <= 35
    randomized, _ = simulate_pairs("room", 1, n_pairs=1)
    calibrated, _ = simulate_pairs("room", 1, n_pairs=1, randomize=False)
    assert not np.array_equal(randomized, calibrated)


def test_cli_writes_files_and_manifest_and_refuses_overwrites(tmp_path):
    out = tmp_path / "pairs"
    assert main(["sim-pairs", "--out", str(out), "--families", "corridor", "--seeds", "0:2", "--pairs", "1",
                 "--no-progress"]) == 0
    assert sorted(p.name for p in out.glob("*.npz")) == ["corridor_0.npz", "corridor_1.npz"]
    manifest = json.loads((out / "sim_pairs.json").read_text())
    assert manifest["families"] == {"corridor": "train"} and manifest["pairs"] == 2 and manifest["randomize"]
    assert read_pair_file(out / "corridor_1.npz")[0].shape == (1, 256, 64)
    with pytest.raises(SimulationError, match="exist already"):
        write_sim_pairs(out, ["corridor"], [1], 1, progress=False)
    with pytest.raises(SimulationError, match="unknown \\['atrium'\\]"):
        write_sim_pairs(out, ["atrium"], [0], 1, progress=False)


@pytest.mark.parametrize("text", ["5", "a:b", "4:2", "-1:3"])
def test_bad_seed_ranges_name_the_option(text):
    with pytest.raises(SimulationError, match="--seeds"):
        parse_seed_range(text)
