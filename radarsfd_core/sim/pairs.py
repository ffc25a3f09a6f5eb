"""Simulated radar BEV / lidar label pairs for training and for the unseen-family evaluation.

Each (family, seed) recording becomes one pair file (:mod:`radarsfd_core.io.datasets.pair_files`):
the radar cube through the node's own BEV (:func:`radarsfd_core.radar.preprocess.radar_bev`, RadarHD's
``R_*.png``) and the lidar scan through RadarHD's label binning (``L_*.png``). The default mounts
share x, y and yaw, so the lidar image is the radar's ground truth.

Domain randomisation (``randomize=True``, the default): besides the scene and trajectory the seed
already draws, every recording draws its own simulated device and conditions: thermal noise, gain,
per-channel phase / gain errors (a new ``device_seed``), floor / ceiling clutter, the elevation beam
and the antenna pattern, within ranges around the values calibrated against RadarHD
(``docs/simulator.md``). Everything follows from ``(family, seed)``, so a folder is reproducible.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Iterable, NamedTuple, Sequence

import numpy as np
from tqdm import tqdm

from radarsfd_core.errors import SimulationError
from radarsfd_core.io.datasets.pair_files import write_pair_file
from radarsfd_core.radar.config import RadarConfig, default_radar_config
from radarsfd_core.radar.preprocess import radar_bev
from radarsfd_core.sim.lidar import scan_to_polar_image
from radarsfd_core.sim.radar import RadarSimParams
from radarsfd_core.sim.recording import simulate_frames
from radarsfd_core.sim.scenes import SCENE_FAMILIES, family_split, generate_scene
from radarsfd_core.sim.trajectory import make_trajectory

__all__ = ["MANIFEST", "SimPairsSummary", "randomized_radar_params", "simulate_pairs", "write_sim_pairs"]

MANIFEST = "sim_pairs.json"


class SimPairsSummary(NamedTuple):
    folder: Path
    files: int
    pairs: int


def randomized_radar_params(family: str, seed: int, base: RadarSimParams = RadarSimParams()) -> RadarSimParams:
    """The simulated device and conditions of recording ``(family, seed)``: ``base`` with its noise,
    gain, channel errors, clutter and beam drawn around the calibrated values."""
    rng = np.random.default_rng([int(seed), 31, sorted(SCENE_FAMILIES).index(family)])
    return base._replace(
        noise_std_counts=base.noise_std_counts * float(rng.uniform(0.5, 2.0)),
        gain_counts=base.gain_counts * float(rng.uniform(0.7, 1.4)),
        pattern_exponent=float(rng.uniform(1.0, 2.0)),
        channel_phase_std_deg=float(rng.uniform(10.0, 35.0)),
        channel_gain_std_db=float(rng.uniform(1.0, 3.0)),
        device_seed=int(rng.integers(0, 2**31 - 1)),
        floor_gamma=base.floor_gamma * float(rng.uniform(0.5, 1.5)),
        ceiling_gamma=base.ceiling_gamma * float(rng.uniform(0.5, 1.5)),
        elevation_half_beam_deg=float(rng.uniform(6.0, 10.0)),
        edge_rcs_m2=base.edge_rcs_m2 * float(rng.uniform(0.6, 1.6)),
    )


def simulate_pairs(
    family: str,
    seed: int,
    n_pairs: int,
    stride: int = 10,
    config: RadarConfig | None = None,
    randomize: bool = True,
) -> tuple[np.ndarray, np.ndarray]:
    """``n_pairs`` (radar (N, 256, 64), lidar (N, 256, 512)) uint8 pairs of one recording, one pair every
    ``stride`` 20 Hz frames along the walk (10: every 0.5 s, so neighbouring pairs differ)."""
    if not isinstance(n_pairs, (int, np.integer)) or n_pairs < 1:
        raise SimulationError(f"n_pairs: expected a positive integer, got {n_pairs!r}")
    if not isinstance(stride, (int, np.integer)) or stride < 1:
        raise SimulationError(f"stride: expected a positive integer, got {stride!r}")
    config = default_radar_config() if config is None else config
    scene = generate_scene(family, seed)
    walk = make_trajectory(scene, int(n_pairs) * int(stride), seed, rate_hz=1.0 / config.frame_period_s)
    walk = walk._replace(**{k: v[::stride] for k, v in walk._asdict().items()})
    params = randomized_radar_params(family, seed) if randomize else RadarSimParams()
    radar, lidar = [], []
    for frame in simulate_frames(scene, walk, config, seed, params):
        radar.append(radar_bev(frame.cube, config))
        lidar.append(scan_to_polar_image(frame.lidar_points))
    return np.stack(radar), np.stack(lidar)


def write_sim_pairs(
    out: str | Path,
    families: Sequence[str],
    seeds: Iterable[int],
    n_pairs: int,
    stride: int = 10,
    randomize: bool = True,
    progress: bool = True,
) -> SimPairsSummary:
    """One pair file ``FAMILY_SEED.npz`` per (family, seed) in ``out`` (created; existing files with the
    same name are refused) and ``sim_pairs.json`` recording how they were made."""
    unknown = [f for f in families if f not in SCENE_FAMILIES]
    if unknown:
        raise SimulationError(f"families: unknown {unknown}; choose from {sorted(SCENE_FAMILIES)}")
    seeds = [int(s) for s in seeds]
    if not seeds or min(seeds) < 0:
        raise SimulationError(f"seeds: expected non-negative integers, got {seeds}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    jobs = [(f, s) for f in families for s in seeds]
    clash = [out / f"{f}_{s}.npz" for f, s in jobs if (out / f"{f}_{s}.npz").exists()]
    if clash:
        raise SimulationError(f"{out}: {len(clash)} pair files exist already (first {clash[0].name}); use a new folder")
    total = 0
    for family, seed in tqdm(jobs, desc="simulate pairs", unit="recording", disable=not progress):
        radar, lidar = simulate_pairs(family, seed, n_pairs, stride, randomize=randomize)
        write_pair_file(out / f"{family}_{seed}.npz", radar, lidar)
        total += len(radar)
    manifest = {
        "families": {f: family_split(f) for f in families},
        "seeds": seeds,
        "pairs_per_recording": int(n_pairs),
        "stride_frames": int(stride),
        "randomize": bool(randomize),
        "radar_config": "default (RadarHD AWR1843)",
        "pairs": total,
    }
    (out / MANIFEST).write_text(json.dumps(manifest, indent=2) + "\n")
    return SimPairsSummary(out, len(jobs), total)
